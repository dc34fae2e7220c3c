//! Spin images (Johnson & Hebert 1999): the shape around an oriented point (p, n) as a
//! 2-D histogram. Every surface point x near p maps to α, its distance from the line through
//! p along n, and β, its signed height above the tangent plane. Neither changes when the
//! surface moves rigidly, nor with a turn about n, so the image describes local shape
//! whatever the pose.
//!
//! The image has `width` × `width` bins of `bin_size`: columns are α from 0, rows are β from
//! +β_max at the top to −β_max at the bottom, β = 0 half-way. The support is
//! α < (width − 1)·bin_size, |β| < (width − 1)·bin_size / 2, so that every point's
//! weight lands inside the image. Each point is spread over its
//! four nearest bins bilinearly, which keeps images stable as the sampling of the surface
//! moves. Points whose normal turns more than the support angle away from n are left out:
//! they are the far side of the object or clutter, which a single view would not see.

use hmctr_surface::Mesh;
use nalgebra::{Point3, Vector3};

use crate::parallel;
use crate::surface::Surface;
use crate::MatchError;

/// How spin images are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinConfig {
    /// Bins along each side of the square image (J&H use 10 to 20).
    pub width: usize,
    /// Bin size, m. `None` takes the mesh resolution, as J&H do: bins then hold about one
    /// point per row and column, and images of meshes of like resolution compare.
    pub bin_size: Option<f32>,
    /// Largest angle between n and a contributing point's normal, rad (J&H: 60°).
    pub support_angle_rad: f32,
}

impl Default for SpinConfig {
    fn default() -> Self {
        Self {
            width: 16,
            bin_size: None,
            support_angle_rad: 60f32.to_radians(),
        }
    }
}

/// One spin image: `width` × `width` bins, row-major, row 0 the highest β.
#[derive(Debug, Clone, PartialEq)]
pub struct SpinImage {
    width: usize,
    bin_size: f32,
    bins: Vec<f32>,
}

impl SpinImage {
    pub fn width(&self) -> usize {
        self.width
    }

    pub fn bin_size(&self) -> f32 {
        self.bin_size
    }

    /// The accumulated (bilinearly split) point counts, row-major.
    pub fn bins(&self) -> &[f32] {
        &self.bins
    }

    /// The bin at `row` (β, top = highest) and `col` (α).
    pub fn at(&self, row: usize, col: usize) -> f32 {
        if row < self.width && col < self.width {
            self.bins[row * self.width + col]
        } else {
            0.0
        }
    }
}

/// Spin-image parameters resolved for one mesh: a bin size in metres and the cosine of the
/// support angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SpinParams {
    pub width: usize,
    pub bin_size: f32,
    pub cos_support: f32,
}

impl SpinParams {
    pub fn new(config: &SpinConfig, resolution: f32) -> Result<Self, MatchError> {
        if !(2..=256).contains(&config.width) {
            return Err(MatchError::Config("spin image width must be 2 … 256 bins"));
        }
        if !(config.support_angle_rad > 0.0 && config.support_angle_rad <= std::f32::consts::PI) {
            return Err(MatchError::Config("support angle must be in (0, π]"));
        }
        let bin_size = match config.bin_size {
            Some(b) if b.is_finite() && b > 0.0 => b,
            Some(_) => return Err(MatchError::Config("bin size must be finite and positive")),
            None if resolution.is_finite() && resolution > 0.0 => resolution,
            None => return Err(MatchError::NoResolution),
        };
        Ok(Self {
            width: config.width,
            bin_size,
            cos_support: config.support_angle_rad.cos(),
        })
    }

    /// Bins per image.
    pub fn len(&self) -> usize {
        self.width * self.width
    }

    /// The largest α (and twice the largest |β|) that still spreads over four bins inside.
    fn reach(&self) -> f32 {
        (self.width - 1) as f32 * self.bin_size
    }

    /// The bins of the spin image of (p, n) on `surface`.
    pub fn image(&self, surface: &Surface, p: &Point3<f32>, n: &Vector3<f32>) -> Vec<f32> {
        let w = self.width;
        let mut bins = vec![0f32; w * w];
        let reach = self.reach();
        // The support is a cylinder α < reach, |β| < reach / 2; the ball around it:
        let radius = reach * 1.25f32.sqrt();
        let centre_row = (w - 1) as f32 / 2.0;
        surface.within(p, radius, |i| {
            if surface.normals[i].dot(n) < self.cos_support {
                return;
            }
            let d = surface.points[i] - p;
            let beta = n.dot(&d);
            let alpha = (d.norm_squared() - beta * beta).max(0.0).sqrt();
            let col = alpha / self.bin_size;
            let row = centre_row - beta / self.bin_size;
            let limit = (w - 1) as f32;
            if !(col < limit && (0.0..limit).contains(&row)) {
                return;
            }
            let (j, k) = (col as usize, row as usize);
            let (a, b) = (col - j as f32, row - k as f32);
            bins[k * w + j] += (1.0 - a) * (1.0 - b);
            bins[k * w + j + 1] += a * (1.0 - b);
            bins[(k + 1) * w + j] += (1.0 - a) * b;
            bins[(k + 1) * w + j + 1] += a * b;
        });
        bins
    }

    /// The images of the points `indices` of `surface`, on at most `threads` threads.
    pub fn images(&self, surface: &Surface, indices: &[u32], threads: usize) -> Vec<Vec<f32>> {
        parallel::map(indices, threads, |&i| {
            let i = i as usize;
            self.image(surface, &surface.points[i], &surface.normals[i])
        })
    }

    pub fn wrap(&self, bins: Vec<f32>) -> SpinImage {
        SpinImage {
            width: self.width,
            bin_size: self.bin_size,
            bins,
        }
    }
}

/// The spin images of the mesh's `vertices`, each of (vertex, its normal) over the whole
/// mesh, on at most `threads` threads. A vertex index out of range or naming a non-finite
/// point or normal is an error.
pub fn spin_images(
    mesh: &Mesh,
    vertices: &[u32],
    config: &SpinConfig,
    threads: usize,
) -> Result<Vec<SpinImage>, MatchError> {
    let surface = Surface::from_mesh(mesh)?;
    let params = SpinParams::new(config, surface.resolution)?;
    // Mesh vertex → surface point (vertices left out have none).
    let mut point_of = vec![None; mesh.vertices.len()];
    for (i, &v) in surface.vertices.iter().enumerate() {
        point_of[v as usize] = Some(i as u32);
    }
    let indices = vertices
        .iter()
        .map(|&v| {
            point_of
                .get(v as usize)
                .copied()
                .flatten()
                .ok_or(MatchError::Vertex(v))
        })
        .collect::<Result<Vec<u32>, _>>()?;
    Ok(params
        .images(&surface, &indices, threads)
        .into_iter()
        .map(|bins| params.wrap(bins))
        .collect())
}

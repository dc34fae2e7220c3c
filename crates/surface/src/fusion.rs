//! Merging registered views into one surface (seed 4.2.3, "mesh merging").
//!
//! The seed merged meshes with Johnson & Kang's probabilistic occupancy grids. We use their
//! modern equivalent, the truncated signed distance volume of Curless & Levoy 1996 ("A
//! volumetric method for building complex models from range images"): each voxel holds a
//! weighted average of its signed distance to the surface, positive on the sensors' side
//! (outside), and the surface is the zero level set, polygonised by marching cubes
//! ([`TsdfVolume::extract_mesh`]). Evidence accumulates view by view and noise averages out,
//! as with occupancy grids.
//!
//! # Integration is ray-based
//!
//! For each valid point `p` of a range image, seen from the sensor at `o`, the voxels the
//! ray `o → p` crosses near `p` (a 3-D DDA, Amanatides & Woo 1987) are updated. No camera
//! model is needed: the points and the sensor's pose say it all. What a point knows about its
//! surface's slant θ to the line of sight comes from its neighbouring pixels' points.
//!
//! * **The distance** is to the surface's tangent plane: the distance along the ray from the
//!   voxel centre's projection to `p`, times cos θ. Views at different slants then agree on
//!   a voxel's distance, so averaging them does not skew the surface (a plain along-ray
//!   distance overstates it by 1 / cos θ, differently per view).
//! * **The band** covers ±truncation of that distance: truncation / cos θ along the ray in
//!   front (capped at 5×). Behind, a grazing ray runs along under the surface rather than
//!   into it, so it is trusted only for truncation × cos θ along the ray (at least a voxel):
//!   it carries "inside" at most half the truncation sideways (cos θ sin θ ≤ ½), not past a
//!   rim. With a full band behind, eight exact views of a capped pipe grow a 12 mm lip
//!   around each cap rim and the surface does not close.
//! * **The weight** is the point's confidence times cos θ (grazing range is the least
//!   accurate, and Curless & Levoy's weights fall with the same angle), tapering behind the surface to zero
//!   at −truncation, so that a ray that has left the solid again (through a thin wall, past
//!   an edge) does not outvote the views that see that space from the other side. The taper
//!   pulls the fused surface towards the farther of two disagreeing views, by at most
//!   0.15 Δ² / truncation for views Δ apart (0.2 mm for 4 mm at 12 mm).
//!
//! # Sparse storage and the memory cap
//!
//! Only voxels near surfaces are ever touched, so the volume is a hash map of 8³-voxel blocks
//! allocated on first touch. Each block costs [`BLOCK_BYTES`] (its voxels plus a generous
//! allowance for its index entry and pointer, growth slack included). A block that would take
//! the volume past `max_bytes` is not allocated: the voxels in it are not updated, and the
//! points that lost some voxels that way are counted in
//! [`IntegrationStats::points_clipped`]. That is not an error: the rest of the view was
//! integrated and the volume stays consistent; [`IntegrationStats::memory_capped`] says it
//! happened.
//!
//! # Limits
//!
//! Surfaces thinner than twice the truncation seen from both sides interfere (each side's
//! band reaches the other). A cube is polygonised only where all eight voxels were seen, so
//! one view alone leaves its surface open where it is slanted beyond ~55° (the short band
//! behind no longer reaches the cube's far corners) and where voxels are larger than the
//! pixel footprint (crossed by no ray); other views fill both.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::grid_hash::GridMap;
use crate::marching_cubes::{Lattice, Polygoniser};
use crate::{Mesh, RangeImage, RangeImageError};

/// Voxels along each side of a block.
const SIDE: usize = 8;
const VOXELS: usize = SIDE * SIDE * SIDE;

/// Memory accounted per allocated block: its voxels, its box pointer and its hash-map entry
/// (16 B + 1 control byte at 7/8 load, doubled for the table's growth).
pub const BLOCK_BYTES: usize = std::mem::size_of::<Block>() + 64;

/// Points farther than this many voxels from the world origin along an axis are skipped:
/// block and voxel coordinates must stay well inside `i32`.
const MAX_VOXEL_COORDINATE: f32 = (1u32 << 29) as f32;

/// Longest band half-width, voxels: a ray's walk is at most six half-widths long.
const MAX_TRUNCATION_VOXELS: f32 = 256.0;
/// The band in front reaches truncation / cos θ along the ray, for cos θ down to this.
const MIN_SLANT_COS: f32 = 0.2;

/// The fusion volume's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusionConfig {
    /// Voxel edge, m.
    pub voxel_m: f32,
    /// Half-width of the band of distances updated around each point, m: a few times the
    /// range noise, and from 1 to 256 voxels.
    pub truncation_m: f32,
    /// Most memory the voxel blocks may take, bytes.
    pub max_bytes: usize,
}

impl Default for FusionConfig {
    /// 4 mm voxels, a 12 mm band, 256 MiB (the bench's eight views of the whole mock-up,
    /// floor and walls included, take 170 MiB).
    fn default() -> Self {
        Self {
            voxel_m: 0.004,
            truncation_m: 0.012,
            max_bytes: 256 << 20,
        }
    }
}

/// Why a view cannot be integrated (the volume is left as it was), or the volume built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FusionError {
    #[error("fusion config: {0}")]
    Config(&'static str),
    #[error("the sensor pose is not a finite rigid motion within ±2²⁹ voxels of the origin")]
    Pose,
    #[error(transparent)]
    RangeImage(#[from] RangeImageError),
}

/// What one integration did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegrationStats {
    /// Points whose ray was integrated.
    pub points_integrated: usize,
    /// Pixels skipped: no range, no confidence, at the sensor, or beyond ±2²⁹ voxels.
    pub points_skipped: usize,
    /// Integrated points some of whose voxels were in blocks the memory cap refused.
    pub points_clipped: usize,
    /// Voxel updates.
    pub voxels_updated: usize,
    /// Blocks allocated by this view.
    pub blocks_allocated: usize,
}

impl IntegrationStats {
    /// Whether the memory cap refused blocks this view needed.
    pub fn memory_capped(&self) -> bool {
        self.points_clipped > 0
    }
}

/// One voxel's evidence: the weighted sum of its distances and the sum of the weights (their
/// ratio is the distance; weight 0 is "never seen"). Sums rather than a running mean spare a
/// division per update, and the two share a cache line.
#[derive(Debug, Clone, Copy, Default)]
struct Voxel {
    weighted_sdf: f32,
    weight: f32,
}

/// One block's voxels, x fastest.
#[derive(Clone)]
struct Block([Voxel; VOXELS]);

/// A sparse truncated signed distance volume in the world frame; voxel `(i, j, k)` is the
/// cube `[i, i + 1) × [j, j + 1) × [k, k + 1)` · `voxel_m`, sampled at its centre.
#[derive(Clone)]
pub struct TsdfVolume {
    config: FusionConfig,
    index: GridMap<[i32; 3], u32>,
    blocks: Vec<Box<Block>>,
}

impl std::fmt::Debug for TsdfVolume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TsdfVolume")
            .field("config", &self.config)
            .field("blocks", &self.blocks.len())
            .finish()
    }
}

/// The block cache of one ray walk: consecutive voxels are mostly in the same block.
struct Cursor {
    key: [i32; 3],
    /// The block's index, or None where the memory cap refused it.
    block: Option<u32>,
}

/// How squarely the surface at pixel (`col`, `row`) faces the sensor: |cos| of the angle
/// between the line of sight and the normal the neighbouring pixels' points span (central
/// differences, one-sided at gaps); 1 where the neighbours say nothing. Across a depth jump
/// the neighbours span the jump and the pixel looks grazing, as it should: such pixels are
/// the least reliable.
fn facing(image: &RangeImage, col: usize, row: usize, p: &Point3<f32>) -> f32 {
    let across = |before: Option<Point3<f32>>, after: Option<Point3<f32>>| match (before, after) {
        (Some(a), Some(b)) => Some(b - a),
        (Some(a), None) => Some(p - a),
        (None, Some(b)) => Some(b - p),
        (None, None) => None,
    };
    let left = col.checked_sub(1).and_then(|c| image.at(c, row));
    let up = row.checked_sub(1).and_then(|r| image.at(col, r));
    let (Some(h), Some(v)) = (
        across(left, image.at(col + 1, row)),
        across(up, image.at(col, row + 1)),
    ) else {
        return 1.0;
    };
    let n = h.cross(&v);
    let cos = n.dot(&p.coords).abs() / (n.norm() * p.coords.norm());
    if cos.is_finite() {
        cos
    } else {
        1.0
    }
}

impl TsdfVolume {
    /// An empty volume (nothing seen, nothing allocated), if the config makes sense.
    pub fn new(config: FusionConfig) -> Result<Self, FusionError> {
        if !(config.voxel_m > 0.0 && config.voxel_m.is_finite()) {
            return Err(FusionError::Config("voxel_m must be a positive length"));
        }
        // The band must reach a voxel past the surface on both sides, and stay short enough
        // that one ray's walk is bounded.
        let band = config.truncation_m / config.voxel_m;
        if !(1.0..=MAX_TRUNCATION_VOXELS).contains(&band) {
            return Err(FusionError::Config(
                "truncation_m must be from 1 to 256 voxels",
            ));
        }
        Ok(Self {
            config,
            index: GridMap::default(),
            blocks: Vec::new(),
        })
    }

    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// Allocated blocks.
    pub fn blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Memory the blocks take, bytes ([`BLOCK_BYTES`] each); never above `max_bytes`.
    pub fn bytes(&self) -> usize {
        self.blocks.len() * BLOCK_BYTES
    }

    /// Adds one view: `image` in the sensor frame, the sensor (at the image frame's origin)
    /// placed in the world by `sensor_to_world`.
    pub fn integrate(
        &mut self,
        image: &RangeImage,
        sensor_to_world: &Isometry3<f64>,
    ) -> Result<IntegrationStats, FusionError> {
        image.check()?;
        // A rigid motion: a unit quaternion, and the sensor where voxels can be addressed.
        let limit = MAX_VOXEL_COORDINATE * self.config.voxel_m;
        let q = sensor_to_world.rotation.coords;
        let t = sensor_to_world.translation.vector;
        if !((q.norm() - 1.0).abs() <= 1e-6 && t.iter().all(|v| v.abs() < limit as f64)) {
            return Err(FusionError::Pose);
        }
        let pose: Isometry3<f32> = sensor_to_world.cast();
        let origin = Point3::from(pose.translation.vector);
        let mut stats = IntegrationStats::default();
        let mut cursor = Cursor {
            key: [i32::MIN; 3],
            block: None,
        };
        for (i, (p, &confidence)) in image.points.iter().zip(&image.confidence).enumerate() {
            let world = pose * p;
            let inside = world.coords.iter().all(|c| c.abs() < limit);
            // NaN confidence stays NaN and fails the test.
            let confidence = confidence.clamp(0.0, 1.0);
            if !(inside && confidence > 0.0) {
                stats.points_skipped += 1;
                continue;
            }
            let cos = facing(image, i % image.width, i / image.width, p);
            if !self.integrate_ray(origin, world, confidence, cos, &mut cursor, &mut stats) {
                stats.points_skipped += 1;
            }
        }
        Ok(stats)
    }

    /// Updates the voxels along `origin → p` within the band around `p`, for a point of
    /// `confidence` on a surface at incidence `cos`; false if the ray has no direction.
    fn integrate_ray(
        &mut self,
        origin: Point3<f32>,
        p: Point3<f32>,
        confidence: f32,
        cos: f32,
        cursor: &mut Cursor,
        stats: &mut IntegrationStats,
    ) -> bool {
        let (voxel, truncation) = (self.config.voxel_m, self.config.truncation_m);
        let ray = p - origin;
        let range = ray.norm();
        if !(range > 0.0 && range.is_finite()) {
            return false;
        }
        let d = ray / range;
        let weight = confidence * cos;
        // Distances from the surface are cos θ those along the ray (see the module notes for
        // the band's shape).
        let slant = cos.max(MIN_SLANT_COS);
        let taper = weight / truncation;
        let behind = (truncation * cos).max(voxel);
        let near = (range - truncation / slant).max(0.0);
        let length = range + behind - near;
        // Amanatides & Woo: the voxel the walk is in, and how far along the ray (m from the
        // band's start) the next voxel boundary is on each axis.
        let start = (origin + d * near).coords / voxel;
        let mut cell = start.map(|c| c.floor() as i32);
        let mut next = Vector3::zeros();
        let mut delta = Vector3::zeros();
        let mut step = [0i32; 3];
        for a in 0..3 {
            if d[a] != 0.0 {
                step[a] = if d[a] > 0.0 { 1 } else { -1 };
                let boundary = cell[a] as f32 + if d[a] > 0.0 { 1.0 } else { 0.0 };
                next[a] = (boundary - start[a]) * voxel / d[a];
                delta[a] = voxel / d[a].abs();
            } else {
                next[a] = f32::INFINITY;
            }
        }
        // At most one boundary per voxel length on each axis, plus the first voxel; the
        // bound also ends the walk if rounding ever stalls it.
        let most = 3 * (length / voxel) as usize + 4;
        let mut clipped = false;
        for _ in 0..most {
            let centre = (cell.map(|c| c as f32) + Vector3::repeat(0.5)) * voxel;
            // The distance to the surface's tangent plane, from the distance along the ray.
            let sdf =
                ((range - (centre - origin.coords).dot(&d)) * slant).clamp(-truncation, truncation);
            // Behind the surface the evidence tapers off: the ray may have left the solid
            // again (through a thin wall, past an edge), where views from the other side
            // know better.
            let w = weight + taper * sdf.min(0.0);
            if w > 0.0 {
                match self.voxel(cell, cursor, stats) {
                    Some(v) => {
                        v.weighted_sdf += w * sdf;
                        v.weight += w;
                        stats.voxels_updated += 1;
                    }
                    None => clipped = true,
                }
            }
            let a = next.imin();
            if next[a] > length {
                break;
            }
            cell[a] += step[a];
            next[a] += delta[a];
        }
        stats.points_integrated += 1;
        stats.points_clipped += usize::from(clipped);
        true
    }

    /// Voxel `cell`, allocating its block if the cap allows.
    fn voxel(
        &mut self,
        cell: Vector3<i32>,
        cursor: &mut Cursor,
        stats: &mut IntegrationStats,
    ) -> Option<&mut Voxel> {
        let side = SIDE as i32;
        let key = [
            cell.x.div_euclid(side),
            cell.y.div_euclid(side),
            cell.z.div_euclid(side),
        ];
        if key != cursor.key {
            cursor.key = key;
            cursor.block = match self.index.get(&key) {
                Some(&b) => Some(b),
                None if self.bytes() + BLOCK_BYTES <= self.config.max_bytes => {
                    let b = self.blocks.len() as u32;
                    self.blocks
                        .push(Box::new(Block([Voxel::default(); VOXELS])));
                    self.index.insert(key, b);
                    stats.blocks_allocated += 1;
                    Some(b)
                }
                None => None,
            };
        }
        let [x, y, z] = [cell.x, cell.y, cell.z].map(|c| c.rem_euclid(side) as usize);
        let block = &mut self.blocks[cursor.block? as usize];
        Some(&mut block.0[x + SIDE * (y + SIDE * z)])
    }

    /// The fused surface: marching cubes over every cube whose eight voxels were seen, with
    /// welded vertices, normals from the distance field's gradient and triangles facing out
    /// (towards where the sensors were). Deterministic: blocks are visited in key order.
    pub fn extract_mesh(&self) -> Mesh {
        let mut keys: Vec<[i32; 3]> = self.index.keys().copied().collect();
        keys.sort_unstable();
        // Each block's cubes need the next voxel up on each axis, and gradients one more
        // either side: an 11³ lattice from voxel −1 to 9 of the block, made of up to 27
        // blocks. Lattice coordinate l is voxel l − 1 of the block, i.e. voxel
        // SPLIT[l].1 of the neighbour SPLIT[l].0 − 1 along that axis.
        const N: usize = SIDE + 3;
        const SPLIT: [(usize, usize); N] = {
            let mut s = [(0, 0); N];
            let mut l = 0;
            while l < N {
                let v = l as i32 - 1 + SIDE as i32;
                s[l] = ((v / SIDE as i32) as usize, (v % SIDE as i32) as usize);
                l += 1;
            }
            s
        };
        let mut values = vec![f32::NAN; N * N * N];
        let mut polygoniser = Polygoniser::new(self.config.voxel_m, 0.5);
        let side = SIDE as i32;
        for key in keys {
            let mut around: [Option<&Block>; 27] = [None; 27];
            for (n, slot) in around.iter_mut().enumerate() {
                let offset = [n % 3, n / 3 % 3, n / 9].map(|o| o as i32 - 1);
                let k = [0, 1, 2].map(|a| key[a] + offset[a]);
                *slot = self.index.get(&k).map(|&b| &*self.blocks[b as usize]);
            }
            let mut i = 0;
            for &(bz, z) in &SPLIT {
                for &(by, y) in &SPLIT {
                    for &(bx, x) in &SPLIT {
                        values[i] = around[bx + 3 * by + 9 * bz].map_or(f32::NAN, |b| {
                            let v = b.0[x + SIDE * (y + SIDE * z)];
                            if v.weight > 0.0 {
                                v.weighted_sdf / v.weight
                            } else {
                                f32::NAN
                            }
                        });
                        i += 1;
                    }
                }
            }
            let lattice = Lattice {
                origin: key.map(|k| k * side - 1),
                dims: [N; 3],
                values: &values,
            };
            polygoniser.add(&lattice, [1..SIDE + 1, 1..SIDE + 1, 1..SIDE + 1]);
        }
        polygoniser.finish()
    }
}

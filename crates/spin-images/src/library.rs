//! A model's spin images compressed by principal components (Johnson & Hebert 1999, after
//! Johnson's thesis, 1997): recognition compares each scene image with every model image,
//! and in s principal components instead of width² bins (19 instead of 256 for the test
//! tee) that is an order of magnitude less work and memory, which is what lets a library of
//! parts stay small and fast.
//!
//! Each image is first normalised to zero mean and unit length. For such images the squared
//! distance is 2(1 − R), R their correlation, so the nearest model images in the compressed
//! space are the best-correlated ones, and R ≈ 1 − d²/2 estimates how well they match.
//!
//! Libraries are cached on disk, so a library is also a byte format (little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 8 | magic `HMSPINLB` |
//! | 4 | format version (u32) |
//! | 4, 4, 4 | image width (u32), bin size m (f32), cosine of the support angle (f32) |
//! | 4, 8 | model vertex count (u32), model fingerprint (u64, FNV-1a of its vertices and normals) |
//! | 4, 4 | components s (u32), images m (u32) |
//! | 4·w² | mean image (f32) |
//! | 4·s·w² | principal components, one image each (f32) |
//! | 4·m | model vertex of each image (u32) |
//! | 4·s·m | each component's coordinate of every image (f32) |
//! | 8 | FNV-1a 64 of every byte before it |
//!
//! FNV-1a's steps are each one-to-one on its state, so any change of a single byte, the
//! commonest corruption, always changes the checksum.

use hmctr_surface::Mesh;
use nalgebra::{DMatrix, SymmetricEigen};

use crate::similarity::{fourths, outlier_bound};
use crate::spin::{SpinConfig, SpinParams};
use crate::surface::Surface;
use crate::{LibraryError, MatchError};

const MAGIC: &[u8; 8] = b"HMSPINLB";
const VERSION: u32 = 1;
const HEADER: usize = 8 + 4 * 4 + 4 + 8 + 4 + 4;

/// How a library is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LibraryConfig {
    pub spin: SpinConfig,
    /// Fraction of the images' variance the kept components explain, in (0, 1].
    pub variance_kept: f32,
    /// Threads for the model's spin images (0 is taken as 1).
    pub threads: usize,
}

impl Default for LibraryConfig {
    fn default() -> Self {
        Self {
            spin: SpinConfig::default(),
            variance_kept: 0.95,
            threads: 1,
        }
    }
}

/// One model's spin images in compressed form, and the mesh vertex each belongs to.
#[derive(Debug, Clone, PartialEq)]
pub struct SpinLibrary {
    params: SpinParams,
    model_vertices: u32,
    fingerprint: u64,
    mean: Vec<f32>,
    /// s rows of width² values, orthonormal.
    components: Vec<f32>,
    vertices: Vec<u32>,
    /// The images' coordinates, component by component: s rows of m, so that distances to
    /// every image add up one component at a time in vectorisable loops.
    projections: Vec<f32>,
}

impl SpinLibrary {
    /// The library of every oriented point of `model` with a spin image of its own (at
    /// least 4 bins with data that are not all alike).
    pub fn build(model: &Mesh, config: &LibraryConfig) -> Result<Self, MatchError> {
        if !(config.variance_kept > 0.0 && config.variance_kept <= 1.0) {
            return Err(MatchError::Config("variance kept must be in (0, 1]"));
        }
        let surface = Surface::from_mesh(model)?;
        if surface.len() == 0 {
            return Err(MatchError::EmptyModel);
        }
        let params = SpinParams::new(&config.spin, surface.resolution)?;
        let all: Vec<u32> = (0..surface.len() as u32).collect();
        let (mut vertices, mut rows) = (Vec::new(), Vec::new());
        for (i, bins) in params
            .images(&surface, &all, config.threads)
            .iter()
            .enumerate()
        {
            if let Some(row) = normalised(bins) {
                vertices.push(surface.vertices[i]);
                rows.push(row);
            }
        }
        if rows.is_empty() {
            return Err(MatchError::EmptyModel);
        }
        let (m, d) = (rows.len(), params.len());
        let mut x = DMatrix::<f32>::from_fn(m, d, |i, j| rows[i][j]);
        let mean: Vec<f32> = (0..d).map(|j| x.column(j).mean()).collect();
        for (j, mu) in mean.iter().enumerate() {
            x.column_mut(j).add_scalar_mut(-mu);
        }
        let covariance = x.tr_mul(&x).map(|c| c as f64 / m as f64);
        let eigen = SymmetricEigen::new(covariance);
        let mut order: Vec<usize> = (0..d).collect();
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let total: f64 = eigen.eigenvalues.iter().map(|v| v.max(0.0)).sum();
        let mut kept = 0.0;
        let mut s = 0;
        while s < d && (s == 0 || kept < config.variance_kept as f64 * total) {
            kept += eigen.eigenvalues[order[s]].max(0.0);
            s += 1;
        }
        let basis = DMatrix::<f32>::from_fn(d, s, |i, k| eigen.eigenvectors[(i, order[k])] as f32);
        let projected = &x * &basis;
        Ok(Self {
            params,
            model_vertices: model.vertices.len() as u32,
            fingerprint: fingerprint(model),
            mean,
            // Column-major storage: each component (a column of `basis`) is contiguous, and
            // so is each component's coordinate of every image (a column of `projected`).
            components: basis.as_slice().to_vec(),
            vertices,
            projections: projected.as_slice().to_vec(),
        })
    }

    /// Images in the library.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// Principal components kept.
    pub fn components(&self) -> usize {
        self.components.len() / self.params.len()
    }

    pub fn width(&self) -> usize {
        self.params.width
    }

    /// Bin size, m: the model's resolution unless configured. Scene meshes should be of
    /// about this resolution (J&H: spin images compare only at like sampling).
    pub fn bin_size(&self) -> f32 {
        self.params.bin_size
    }

    /// The model mesh vertex of each image, in library order.
    pub fn vertices(&self) -> &[u32] {
        &self.vertices
    }

    /// Whether this library was built from `model` (same vertices and normals, bit for bit).
    pub fn fits(&self, model: &Mesh) -> bool {
        model.vertices.len() as u64 == self.model_vertices as u64
            && fingerprint(model) == self.fingerprint
    }

    pub(crate) fn params(&self) -> &SpinParams {
        &self.params
    }

    /// A spin image's coordinates in the components; `None` for an image that cannot be
    /// normalised (too few bins with data, or all alike).
    pub(crate) fn project(&self, bins: &[f32]) -> Option<Vec<f32>> {
        let row = normalised(bins)?;
        let d = self.params.len();
        let centred: Vec<f32> = row.iter().zip(&self.mean).map(|(x, m)| x - m).collect();
        Some(
            self.components
                .chunks_exact(d)
                .map(|c| c.iter().zip(&centred).map(|(a, b)| a * b).sum())
                .collect(),
        )
    }

    /// The library images a projected scene image corresponds to, most alike first, at
    /// most `k`: J&H's outlier test on the similarities atanh(R)², R ≈ 1 − d²/2 estimated
    /// from the distance d in the components. The similarity falls as d grows, so the
    /// fourths of the similarities are those of the distances and the test runs on the
    /// distances, with no atanh per image.
    pub(crate) fn correspondences(&self, projection: &[f32], k: usize) -> Vec<usize> {
        let mut d2 = vec![0f32; self.len()];
        for (column, q) in self.projections.chunks_exact(self.len()).zip(projection) {
            for (d, x) in d2.iter_mut().zip(column) {
                *d += (x - q) * (x - q);
            }
        }
        let Some((near, far)) = fourths(&d2) else {
            return Vec::new();
        };
        let bound = outlier_bound(similarity(far), similarity(near));
        // similarity(d²) > bound ⇔ R > tanh(√bound) ⇔ d² < 2 (1 − tanh(√bound)).
        let limit = 2.0 * (1.0 - bound.max(0.0).sqrt().tanh());
        let mut chosen: Vec<usize> = (0..d2.len()).filter(|&i| d2[i] < limit).collect();
        chosen.sort_unstable_by(|&a, &b| d2[a].total_cmp(&d2[b]));
        chosen.truncate(k);
        chosen
    }

    /// The library as bytes (format in the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(
            HEADER
                + 4 * (self.mean.len() + self.components.len() + self.vertices.len())
                + 4 * self.projections.len()
                + 8,
        );
        out.extend_from_slice(MAGIC);
        for word in [VERSION, self.params.width as u32] {
            out.extend_from_slice(&word.to_le_bytes());
        }
        out.extend_from_slice(&self.params.bin_size.to_le_bytes());
        out.extend_from_slice(&self.params.cos_support.to_le_bytes());
        out.extend_from_slice(&self.model_vertices.to_le_bytes());
        out.extend_from_slice(&self.fingerprint.to_le_bytes());
        out.extend_from_slice(&(self.components() as u32).to_le_bytes());
        out.extend_from_slice(&(self.len() as u32).to_le_bytes());
        for x in self.mean.iter().chain(&self.components) {
            out.extend_from_slice(&x.to_le_bytes());
        }
        for v in &self.vertices {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for x in &self.projections {
            out.extend_from_slice(&x.to_le_bytes());
        }
        let checksum = fnv1a(&out);
        out.extend_from_slice(&checksum.to_le_bytes());
        out
    }

    /// A library from [`SpinLibrary::to_bytes`]'s bytes; any truncation, corruption or
    /// other version is an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, LibraryError> {
        let mut r = Reader { bytes, at: 0 };
        if bytes.len() < HEADER + 8 {
            return Err(LibraryError::Truncated(bytes.len()));
        }
        if r.take(8)? != MAGIC {
            return Err(LibraryError::Magic);
        }
        let version = r.u32()?;
        if version != VERSION {
            return Err(LibraryError::Version(version, VERSION));
        }
        let width = r.u32()? as usize;
        let bin_size = r.f32()?;
        let cos_support = r.f32()?;
        let model_vertices = r.u32()?;
        let fingerprint = r.u64()?;
        let (s, m) = (r.u32()? as usize, r.u32()? as usize);
        if !(2..=256).contains(&width) {
            return Err(LibraryError::Invalid("image width"));
        }
        let d = width * width;
        // Sizes in u64: a corrupt count must not overflow, nor allocate before it is checked.
        let words = d as u64 * (1 + s as u64) + m as u64 * (1 + s as u64);
        let expected = HEADER as u64 + 4 * words + 8;
        match (bytes.len() as u64).cmp(&expected) {
            std::cmp::Ordering::Less => return Err(LibraryError::Truncated(bytes.len())),
            std::cmp::Ordering::Greater => return Err(LibraryError::Invalid("trailing bytes")),
            std::cmp::Ordering::Equal => {}
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        if tail != fnv1a(body).to_le_bytes() {
            return Err(LibraryError::Checksum);
        }
        if !(bin_size.is_finite() && bin_size > 0.0 && (-1.0..=1.0).contains(&cos_support)) {
            return Err(LibraryError::Invalid("bin size or support angle"));
        }
        if s == 0 || s > d || m == 0 {
            return Err(LibraryError::Invalid("component or image count"));
        }
        let mean = r.f32s(d)?;
        let components = r.f32s(s * d)?;
        let vertices = r.u32s(m)?;
        let projections = r.f32s(m * s)?;
        if !mean
            .iter()
            .chain(&components)
            .chain(&projections)
            .all(|x| x.is_finite())
        {
            return Err(LibraryError::Invalid("non-finite value"));
        }
        if vertices.iter().any(|&v| v >= model_vertices) {
            return Err(LibraryError::Invalid("vertex index past the model"));
        }
        Ok(Self {
            params: SpinParams {
                width,
                bin_size,
                cos_support,
            },
            model_vertices,
            fingerprint,
            mean,
            components,
            vertices,
            projections,
        })
    }
}

/// atanh(R)² for R = 1 − d²/2, clamped to [0, 1 − 1e-6] like the full similarity.
fn similarity(d2: f32) -> f32 {
    (1.0 - d2 / 2.0).clamp(0.0, 1.0 - 1e-6).atanh().powi(2)
}

/// The image shifted to zero mean and scaled to unit length; `None` for fewer than 4 bins
/// with data or a constant image.
fn normalised(bins: &[f32]) -> Option<Vec<f32>> {
    if bins.iter().filter(|&&b| b != 0.0).count() < 4 {
        return None;
    }
    let mean = bins.iter().sum::<f32>() / bins.len() as f32;
    let centred: Vec<f32> = bins.iter().map(|b| b - mean).collect();
    let norm = centred.iter().map(|c| c * c).sum::<f32>().sqrt();
    (norm > 1e-12 && norm.is_finite()).then(|| centred.iter().map(|c| c / norm).collect())
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The model's identity for a library: its vertex count, vertices and normals.
fn fingerprint(mesh: &Mesh) -> u64 {
    let mut bytes = Vec::with_capacity(8 + 24 * mesh.vertices.len());
    bytes.extend_from_slice(&(mesh.vertices.len() as u64).to_le_bytes());
    for p in &mesh.vertices {
        p.coords
            .iter()
            .for_each(|c| bytes.extend_from_slice(&c.to_le_bytes()));
    }
    for n in &mesh.normals {
        n.iter()
            .for_each(|c| bytes.extend_from_slice(&c.to_le_bytes()));
    }
    fnv1a(&bytes)
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], LibraryError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or(LibraryError::Truncated(self.bytes.len()))?;
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], LibraryError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    fn u32(&mut self) -> Result<u32, LibraryError> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64, LibraryError> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn f32(&mut self) -> Result<f32, LibraryError> {
        Ok(f32::from_le_bytes(self.array()?))
    }

    fn f32s(&mut self, n: usize) -> Result<Vec<f32>, LibraryError> {
        Ok(self
            .take(n * 4)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn u32s(&mut self, n: usize) -> Result<Vec<u32>, LibraryError> {
        Ok(self
            .take(n * 4)?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmctr_surface::Mesh;
    use nalgebra::{Point3, Unit, Vector3};

    /// A wavy sheet: spin images that differ from point to point.
    fn sheet() -> Mesh {
        let n = 30;
        let mut mesh = Mesh::default();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f32 * 0.005, j as f32 * 0.005);
                let (fx, fy) = (40.0 * x, 25.0 * y);
                mesh.vertices
                    .push(Point3::new(x, y, 0.01 * fx.sin() * fy.cos()));
                let normal =
                    Vector3::new(-0.4 * fx.cos() * fy.cos(), 0.25 * fx.sin() * fy.sin(), 1.0);
                mesh.normals.push(Unit::new_normalize(normal));
            }
        }
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let at = |i: usize, j: usize| (j * n + i) as u32;
                mesh.triangles
                    .push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                mesh.triangles
                    .push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        mesh
    }

    #[test]
    fn components_are_orthonormal_and_explain_the_variance_asked() {
        let config = LibraryConfig {
            variance_kept: 0.9,
            ..LibraryConfig::default()
        };
        let library = SpinLibrary::build(&sheet(), &config).expect("a library");
        let (s, d) = (library.components(), library.params.len());
        assert!(s >= 1 && s < d, "{s} components of {d}");
        let c = DMatrix::from_row_slice(s, d, &library.components);
        let gram = &c * c.transpose();
        // f32 eigenvectors of an f64 decomposition: orthonormal to 1e-5.
        assert!((gram - DMatrix::identity(s, s)).amax() < 1e-5);
        // The projections carry the variance kept: Σ of their variances over the total
        // variance of the normalised images, which is 1 − |mean|² per image on average
        // (unit-length images), at least the fraction asked and no more than all of it.
        let m = library.len() as f32;
        let kept: f32 = library.projections.iter().map(|x| x * x).sum::<f32>() / m;
        let total = 1.0 - library.mean.iter().map(|x| x * x).sum::<f32>();
        assert!(
            kept >= 0.9 * total - 1e-4 && kept <= total + 1e-4,
            "{kept} of {total}"
        );
    }

    #[test]
    fn a_model_image_corresponds_to_itself_first() {
        let mesh = sheet();
        let library = SpinLibrary::build(&mesh, &LibraryConfig::default()).expect("a library");
        let surface = Surface::from_mesh(&mesh).expect("a surface");
        for (image, &vertex) in library.vertices().iter().enumerate().step_by(97) {
            let bins = library.params.image(
                &surface,
                &surface.points[vertex as usize],
                &surface.normals[vertex as usize],
            );
            let projection = library.project(&bins).expect("an image with data");
            let found = library.correspondences(&projection, 3);
            assert_eq!(found.first(), Some(&image), "vertex {vertex}");
        }
    }
}

//! Finding the catalogue's parts in the merged surface (seed 4.2.3: "a more general form of
//! the spin image-matching algorithm … can efficiently find multiple known objects within a
//! given scene mesh").
//!
//! One model and one compressed spin-image library per wanted catalogue entry, built once
//! ([`Recogniser::new`]) or taken from the caller's cache (a library whose bytes are corrupt
//! or were built for another model is rebuilt, and the note says so). Each entry is searched
//! for in the scene; matches that `hmctr-spin-images` verifies (ICP residual and overlap
//! bounds) become parts in the world frame — if they are parts at all: a patch of a larger
//! surface fits a part's face as well as the part does (a flange's disc, a tee's side, in a
//! table's plane), so a match whose surface carries on smoothly past the model's edge is
//! refused ([`continuation`]). Where several entries claim the same place (a 3 in tee also
//! fits, less well, as a 2½ in one), the best score keeps it.

use hmctr_parts::{NominalSize, Part, PartKind, Schedule};
use hmctr_spin_images::{
    diagnose, find_in, Diagnosis, LibraryConfig, MatchConfig, Scene, SpinConfig, SpinLibrary,
};
use hmctr_surface::{ply, FusionConfig, Mesh};
use nalgebra::Point3;

use crate::fusion::ScanError;
use crate::model::model_mesh;
use crate::planes::{on_large_planes, without, PlaneConfig};

/// A catalogue entry to look for. The schedule does not change the outside surface, so one
/// library serves both; results are reported as schedule 40.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Entry {
    pub kind: PartKind,
    pub size: NominalSize,
}

impl Entry {
    /// Every kind and size of the catalogue.
    pub fn all() -> Vec<Entry> {
        PartKind::ALL
            .iter()
            .flat_map(|&kind| {
                NominalSize::ALL
                    .iter()
                    .map(move |&size| Entry { kind, size })
            })
            .collect()
    }

    /// The name the cache files under, with what the library depends on.
    pub fn key(&self, config: &RecogniserConfig) -> String {
        let s = &config.library.spin;
        let bin = s
            .bin_size
            .map_or("res".to_string(), |b| format!("{:.1}mm", b * 1e3));
        format!(
            "{}-{}in-v{:.1}mm-w{}-b{bin}-a{:.0}",
            self.kind,
            self.size.inches(),
            config.fusion.voxel_m * 1e3,
            s.width,
            s.support_angle_rad.to_degrees()
        )
        .replace(' ', "")
    }

    /// The entry as a part at the origin of its own frame (a pipe of the models' length).
    pub fn template(&self) -> Part {
        Part {
            kind: self.kind,
            size: self.size,
            schedule: Schedule::Sch40,
            position: Point3::origin(),
            orientation: Default::default(),
            length: (self.kind == PartKind::Pipe).then_some(crate::MODEL_PIPE_LENGTH),
        }
    }
}

/// How models are built and matched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecogniserConfig {
    /// The scan's fusion settings: models are fused the same way.
    pub fusion: FusionConfig,
    pub library: LibraryConfig,
    pub matching: MatchConfig,
    /// Most of a match's supported points whose surface carries on past the model (see
    /// [`continuation`]); above it the match is a patch of something larger.
    pub max_continuation: f64,
    /// The scene's large planes (floor, table, walls) are taken out before the search
    /// (see [`crate::planes`]); `None` searches the whole scene.
    pub planes: Option<PlaneConfig>,
}

impl RecogniserConfig {
    /// The libraries' and matcher's defaults for stereo scans, on `threads` threads.
    ///
    /// Spin-image bins of 1.5 voxels (6 mm at the default 4 mm), 12 wide: a fused view's
    /// range noise at 1–2.5 m is 1–2.5 mm rms, as large as bins at the mesh resolution
    /// (J&H's rule, for laser data), and wider bins average it; the 66 mm support spans
    /// most of a part's radius. In the recognition bench (25 views, seed 1) this took
    /// recognition from 8 to 12 of 25 with everything else equal.
    ///
    /// Overlap of at least 0.15: a single view sees at most about half of a part, and with
    /// a board in front a quarter, so 0.3 of the whole model refused a third of the true
    /// poses in the bench (their overlap at the truth: 0.03–0.29).
    pub fn with_threads(fusion: FusionConfig, threads: usize) -> Self {
        Self {
            fusion,
            library: LibraryConfig {
                threads,
                spin: SpinConfig {
                    width: 12,
                    bin_size: Some(1.5 * fusion.voxel_m),
                    ..Default::default()
                },
                ..Default::default()
            },
            matching: MatchConfig {
                threads,
                min_overlap: 0.15,
                ..Default::default()
            },
            max_continuation: 0.1,
            planes: Some(PlaneConfig::default()),
        }
    }
}

/// One part found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recognised {
    /// In the world frame (the scene mesh's), schedule 40.
    pub part: Part,
    /// The match's score and its verification: ICP rms, m; fraction of the model seen.
    pub score: f64,
    pub rms_m: f64,
    pub overlap: f64,
    /// Model points on the scene × (1 − rms / max rms): the surface the match explains,
    /// discounted by its misfit. Ranks matches of different entries (see
    /// `Match::supported`); the models share one resolution.
    pub explained: f64,
}

struct Model {
    entry: Entry,
    key: String,
    mesh: Mesh,
    library: SpinLibrary,
}

/// The wanted entries' models and libraries.
pub struct Recogniser {
    config: RecogniserConfig,
    models: Vec<Model>,
}

/// A cached model: its mesh (PLY bytes) and library bytes.
pub type Cached = (Vec<u8>, Vec<u8>);

/// Where one entry's model and library came from.
#[derive(Debug, Clone, PartialEq)]
pub enum LibrarySource {
    Cached,
    Built,
    /// The cached copy could not be used (why); built again.
    Rebuilt(String),
}

/// One entry's library and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct LibraryNote {
    pub key: String,
    pub source: LibrarySource,
}

impl std::fmt::Display for LibraryNote {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.source {
            LibrarySource::Cached => write!(f, "{}: cached", self.key),
            LibrarySource::Built => write!(f, "{}: built", self.key),
            LibrarySource::Rebuilt(why) => {
                write!(f, "{}: cached copy unusable ({why}), rebuilt", self.key)
            }
        }
    }
}

impl Recogniser {
    /// Models and libraries for `entries`, from `cached(key)` where it has them and they are
    /// good, built otherwise. Returns the recogniser and one note per entry.
    pub fn new(
        entries: &[Entry],
        config: RecogniserConfig,
        cached: &dyn Fn(&str) -> Option<Cached>,
    ) -> Result<(Self, Vec<LibraryNote>), ScanError> {
        let mut models = Vec::with_capacity(entries.len());
        let mut notes = Vec::with_capacity(entries.len());
        for &entry in entries {
            let key = entry.key(&config);
            let from_cache = cached(&key).map(|(mesh, lib)| {
                let mesh = ply::read_mesh(&mut mesh.as_slice()).map_err(|e| e.to_string())?;
                let library = SpinLibrary::from_bytes(&lib).map_err(|e| e.to_string())?;
                if library.fits(&mesh) {
                    Ok((mesh, library))
                } else {
                    Err("its library was built for another model".to_string())
                }
            });
            let (mesh, library, source) = match from_cache {
                Some(Ok((mesh, library))) => (mesh, library, LibrarySource::Cached),
                other => {
                    let mesh = model_mesh(&entry.template(), &config.fusion)?;
                    let library = SpinLibrary::build(&mesh, &config.library)?;
                    let source = match other {
                        Some(Err(why)) => LibrarySource::Rebuilt(why),
                        _ => LibrarySource::Built,
                    };
                    (mesh, library, source)
                }
            };
            notes.push(LibraryNote {
                key: key.clone(),
                source,
            });
            models.push(Model {
                entry,
                key,
                mesh,
                library,
            });
        }
        Ok((Self { config, models }, notes))
    }

    /// The bytes of the model cached under `key`, for the caller to keep.
    pub fn cache_entry(&self, key: &str) -> Option<Cached> {
        let m = self.models.iter().find(|m| m.key == key)?;
        let mut mesh = Vec::new();
        // Writing into a Vec cannot fail.
        let _ = ply::write_mesh(&m.mesh, &mut mesh);
        Some((mesh, m.library.to_bytes()))
    }

    pub fn entries(&self) -> Vec<Entry> {
        self.models.iter().map(|m| m.entry).collect()
    }

    /// The parts of `wanted` entries (all when `None`) found in `scene`, most surface
    /// explained first, none of two in one place. `cancelled` is asked between entries.
    pub fn find(
        &self,
        scene: &Mesh,
        wanted: Option<&[Entry]>,
        cancelled: &dyn Fn() -> bool,
    ) -> Result<Vec<Recognised>, ScanError> {
        let searched = Scene::new(&self.searched(scene), &self.config.matching)?;
        let mut found: Vec<Recognised> = Vec::new();
        for m in &self.models {
            if wanted.is_some_and(|w| !w.contains(&m.entry)) {
                continue;
            }
            if cancelled() {
                break;
            }
            for hit in find_in(&m.library, &m.mesh, &searched, &self.config.matching)? {
                if continuation(&m.mesh.transformed(&hit.pose), scene)
                    > self.config.max_continuation
                {
                    continue;
                }
                let mut part = m.entry.template();
                part.position = Point3::from(hit.pose.translation.vector);
                part.orientation = hit.pose.rotation;
                found.push(Recognised {
                    part,
                    score: hit.score,
                    rms_m: hit.rms_m,
                    overlap: hit.overlap,
                    explained: hit.supported as f64
                        * (1.0 - hit.rms_m / self.config.matching.max_rms_m as f64),
                });
            }
        }
        found.sort_by(|a, b| b.explained.total_cmp(&a.explained));
        let mut kept: Vec<Recognised> = Vec::new();
        for r in found {
            if !kept.iter().any(|k| k.part.collides_with(&r.part)) {
                kept.push(r);
            }
        }
        Ok(kept)
    }
}

impl Recogniser {
    /// The part of `scene` searched: without its large planes, when configured. (The
    /// continuation test still sees the whole scene: a plane is what it looks for.)
    fn searched(&self, scene: &Mesh) -> Mesh {
        match &self.config.planes {
            Some(planes) => without(scene, &on_large_planes(scene, planes)),
            None => scene.clone(),
        }
    }

    /// The matcher's stages for `entry` on `scene` against its true pose `truth` (part frame
    /// → world), and the continuation the truth itself gets: a bench's tool for telling
    /// which stage loses a part. `None` when `entry` is not among the recogniser's.
    pub fn diagnose(
        &self,
        scene: &Mesh,
        entry: Entry,
        truth: &nalgebra::Isometry3<f64>,
    ) -> Result<Option<(Diagnosis, f64)>, ScanError> {
        let Some(m) = self.models.iter().find(|m| m.entry == entry) else {
            return Ok(None);
        };
        let d = diagnose(
            &m.library,
            &m.mesh,
            &self.searched(scene),
            truth,
            &self.config.matching,
        )?;
        Ok(Some((d, continuation(&m.mesh.transformed(truth), scene))))
    }
}

/// A supported point: a scene vertex this close to the placed model.
const SUPPORT_M: f32 = 0.003;
/// Where the surface just past the model is looked at, m from a supported point.
const RING_M: (f32, f32) = (0.008, 0.02);
/// A scene vertex this close to the model is the model's own.
const OWN_M: f32 = 0.005;
/// Carrying on: off the supported point's tangent plane by at most this, m, with a normal
/// within this angle of its.
const TANGENT_M: f32 = 0.002;
const TANGENT_COS: f32 = 0.966; // 15°

/// The fraction of the placed model's supported vertices (a scene vertex within 3 mm) next to
/// which the scene surface carries on past the model: a scene vertex 8–20 mm away, not on the
/// model, on the vertex's tangent plane with the same normal. A real part ends where the
/// model does — its edges are edges in the scene too — while a plane matched by a disc goes
/// on all round it.
pub fn continuation(placed: &Mesh, scene: &Mesh) -> f64 {
    if placed.is_empty() || scene.is_empty() {
        return 0.0;
    }
    // Only scene vertices near the model matter: its bounding sphere, grown by the ring.
    let n = placed.vertices.len() as f32;
    let centre = placed
        .vertices
        .iter()
        .fold(nalgebra::Vector3::zeros(), |s, p| s + p.coords)
        / n;
    let radius = placed
        .vertices
        .iter()
        .map(|p| (p.coords - centre).norm())
        .fold(0.0f32, f32::max)
        + RING_M.1;
    let near: Vec<usize> = (0..scene.vertices.len())
        .filter(|&i| (scene.vertices[i].coords - centre).norm() < radius)
        .collect();
    let nearest_model = |q: &nalgebra::Point3<f32>| {
        placed
            .vertices
            .iter()
            .map(|p| (p - q).norm_squared())
            .fold(f32::INFINITY, f32::min)
            .sqrt()
    };
    // Scene vertices off the model, and the model's supported vertices (every 4th: the
    // fraction, not the count, is wanted).
    let off: Vec<usize> = near
        .iter()
        .copied()
        .filter(|&i| nearest_model(&scene.vertices[i]) > OWN_M)
        .collect();
    let (mut supported, mut carried_on) = (0usize, 0usize);
    for (p, np) in placed.vertices.iter().zip(&placed.normals).step_by(4) {
        let on_scene = near
            .iter()
            .any(|&i| (scene.vertices[i] - p).norm() < SUPPORT_M);
        if !on_scene {
            continue;
        }
        supported += 1;
        let goes_on = off.iter().any(|&i| {
            let d = scene.vertices[i] - p;
            let r = d.norm();
            (RING_M.0..RING_M.1).contains(&r)
                && d.dot(np).abs() < TANGENT_M
                && scene.normals[i].dot(np) > TANGENT_COS
        });
        carried_on += usize::from(goes_on);
    }
    if supported == 0 {
        return 0.0;
    }
    carried_on as f64 / supported as f64
}

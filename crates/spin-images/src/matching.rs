//! The two uses of surface matching in stereo autoscan (seed 4.2.3): registering two
//! overlapping views, and finding the instances of a modelled part in a scene.
//!
//! Both run the same chain: oriented points sampled from one surface, their spin images
//! matched against the other's, correspondences filtered and turned into a pose by RANSAC
//! (see `correspond`), the pose refined by ICP, then verified: a pose whose ICP residual is
//! over a bound, or that brings too few model points onto the scene, is refused rather than
//! returned as a guess.
//!
//! Each sampled point's correspondences are J&H's extreme outliers of its similarities to
//! every image of the other surface, at most `candidates_per_point` of them, best first:
//! a point on a plain stretch of pipe looks like a whole run of model points and stands out
//! from none, so it gives none, while a point at the branch or an end gives a few.
//! Registration compares full spin images by J&H's similarity C; recognition compares in
//! the compressed space of a [`SpinLibrary`].
//!
//! **Symmetric parts.** A straight pipe looks the same after any turn about its axis and,
//! away from its ends, any slide along it: those pose parameters are not determined by the
//! data, and a match may return any pose in the symmetry. Compare poses of such parts by
//! [`add_s`], not by their rotations and translations.

use hmctr_surface::Mesh;
use nalgebra::{Isometry3, Point3};

use crate::correspond::{Correspondence, Graph, Hypothesis, Search};
use crate::icp::{self, IcpConfig};
use crate::kdtree::KdTree;
use crate::library::SpinLibrary;
use crate::rigid::XorShift;
use crate::similarity::{upper_outliers, Sparse};
use crate::spin::{SpinConfig, SpinParams};
use crate::surface::Surface;
use crate::{parallel, MatchError};

/// How surfaces are matched. Distances are metres; the defaults suit parts of a few inches
/// meshed at about 5 mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchConfig {
    /// Spin images for [`register`] (for [`find`] the library's own are used).
    pub spin: SpinConfig,
    /// `find`: oriented points of the scene whose spin images are matched, a seeded random
    /// subset (J&H use a fraction of the scene). In clutter only some fall on the part: with
    /// the part a tenth of the scene, 2000 find it in nearly every scene we tried, 1000 in
    /// five of six. The graph of correspondences grows with the square of their number.
    pub scene_samples: usize,
    /// `find`: scene points are sampled only where the surface is smooth this far round
    /// them, m (`None`: every point may be): where the normals within it agree on average
    /// to within `SMOOTH_COS`. Stereo at range leaves sheets of noise — far floor, mismatched
    /// texture — whose normals point every way; they are up to half a view, and their spin
    /// images match nothing. See `smooth`.
    pub smooth_radius_m: Option<f32>,
    /// `register`: oriented points of the source view whose spin images are compared with
    /// every image of the target (a view overlaps another far more than a part fills a
    /// scene, and each sample costs a full pass over the target).
    pub source_samples: usize,
    /// Correspondences kept per sampled point, best first.
    pub candidates_per_point: usize,
    /// λ of the similarity C = atanh(R)² − λ / (N − 3).
    pub lambda: f32,
    /// D_gc below which two correspondences are geometrically consistent (J&H: 0.25).
    pub consistency_threshold: f32,
    /// A RANSAC seed must be consistent with this fraction of the links of the
    /// best-connected correspondence (J&H: a quarter, of the whole list).
    pub consistent_fraction: f32,
    /// RANSAC samples of three correspondences.
    pub ransac_iterations: usize,
    /// A correspondence agrees with a pose that maps its model point this close, m.
    pub inlier_distance_m: f32,
    pub icp: IcpConfig,
    /// A model point is on the scene with a scene point this close, m (the overlap).
    pub overlap_distance_m: f32,
    /// Verification: largest ICP RMS point-to-plane distance, m.
    pub max_rms_m: f32,
    /// Verification: smallest overlap, the fraction of model points on the scene.
    pub min_overlap: f32,
    /// `find`: instances returned at most.
    pub max_instances: usize,
    /// Distinct RANSAC hypotheses refined and verified per search, the best-scoring kept.
    pub hypotheses: usize,
    pub seed: u64,
    /// Threads for spin images and their comparison (0 is taken as 1).
    pub threads: usize,
}

impl Default for MatchConfig {
    fn default() -> Self {
        Self {
            spin: SpinConfig::default(),
            scene_samples: 2000,
            smooth_radius_m: Some(0.01),
            source_samples: 500,
            candidates_per_point: 3,
            lambda: 3.0,
            consistency_threshold: 0.25,
            consistent_fraction: 0.25,
            ransac_iterations: 1000,
            inlier_distance_m: 0.01,
            icp: IcpConfig::default(),
            overlap_distance_m: 0.006,
            max_rms_m: 0.0025,
            min_overlap: 0.3,
            max_instances: 4,
            hypotheses: 5,
            seed: 1,
            threads: 1,
        }
    }
}

impl MatchConfig {
    fn check(&self) -> Result<(), MatchError> {
        let fraction = |f: f32| f > 0.0 && f <= 1.0;
        let distance = |d: f32| d.is_finite() && d > 0.0;
        if !(fraction(self.icp.trim_fraction)
            && fraction(self.consistent_fraction)
            && (0.0..=1.0).contains(&self.min_overlap))
        {
            return Err(MatchError::Config("fractions must be in (0, 1]"));
        }
        if !(distance(self.inlier_distance_m)
            && distance(self.overlap_distance_m)
            && self.smooth_radius_m.is_none_or(distance)
            && distance(self.max_rms_m)
            && distance(self.icp.max_distance_m)
            && distance(self.consistency_threshold))
        {
            return Err(MatchError::Config(
                "distances and thresholds must be finite and positive",
            ));
        }
        if !(self.lambda.is_finite() && self.icp.max_normal_angle_rad.is_finite()) {
            return Err(MatchError::Config(
                "λ and the ICP normal angle must be finite",
            ));
        }
        if self.scene_samples == 0
            || self.source_samples == 0
            || self.candidates_per_point == 0
            || self.icp.points < 3
        {
            return Err(MatchError::Config(
                "sample points, candidates and ICP points must be positive",
            ));
        }
        Ok(())
    }

    fn search(&self) -> Search {
        Search {
            consistent_fraction: self.consistent_fraction,
            iterations: self.ransac_iterations,
            inlier_distance_m: self.inlier_distance_m,
            hypotheses: self.hypotheses.max(1),
            cos_normal: self.icp.max_normal_angle_rad.cos(),
        }
    }
}

/// A verified match.
#[derive(Debug, Clone, PartialEq)]
pub struct Match {
    /// Model → scene (for [`register`], source → target).
    pub pose: Isometry3<f64>,
    /// RMS point-to-plane distance of the final ICP pairs, m.
    pub rms_m: f64,
    /// Fraction of model points with a scene point within `overlap_distance_m`.
    pub overlap: f64,
    /// Those model points, counted: how much surface the match explains. Of models meshed
    /// at one resolution it compares sizes, where the fraction favours the smaller (a
    /// 2½ in tee lies on more of its own surface along a 3 in one than the 3 in model does
    /// of its own, half of which no single view sees).
    pub supported: usize,
    /// Spin-image correspondences that agreed with the hypothesis ICP started from (0 when
    /// registration started from a given pose).
    pub correspondences: usize,
    /// overlap × (1 − rms / max_rms), in [0, 1]: ranks matches, higher better.
    pub score: f64,
}

/// The pose that brings `source` onto `target`, two views that overlap. From `initial`, a
/// guess of the source → target pose (as the head's frames give), ICP alone refines it;
/// without one spin images find it. `None` when no pose passes verification (the overlap
/// counts source points).
pub fn register(
    source: &Mesh,
    target: &Mesh,
    initial: Option<Isometry3<f64>>,
    config: &MatchConfig,
) -> Result<Option<Match>, MatchError> {
    config.check()?;
    let (source, target) = (Surface::from_mesh(source)?, Surface::from_mesh(target)?);
    if source.len() < 3 || target.len() < 3 {
        return Ok(None);
    }
    let mut rng = XorShift::new(config.seed);
    let icp_sample = rng.sample(source.len(), config.icp.points);
    if let Some(pose) = initial {
        return Ok(verify(&source, &icp_sample, &target, pose, 0, config));
    }
    let params = SpinParams::new(&config.spin, target.resolution)?;
    let all: Vec<u32> = (0..target.len() as u32).collect();
    let target_images = params.images(&target, &all, config.threads);
    let samples = rng.sample(source.len(), config.source_samples);
    let source_images: Vec<Sparse> = params
        .images(&source, &samples, config.threads)
        .iter()
        .map(|bins| Sparse::new(bins))
        .collect();
    let per_sample = parallel::map(&source_images, config.threads, |image| {
        let confidences: Vec<f32> = target_images
            .iter()
            .map(|t| {
                image
                    .similarity(t, config.lambda)
                    .map_or(f32::NEG_INFINITY, |s| s.confidence)
            })
            .collect();
        upper_outliers(&confidences, config.candidates_per_point)
    });
    let list: Vec<Correspondence> = samples
        .iter()
        .zip(per_sample)
        .flat_map(|(&s, found)| {
            found.into_iter().map(move |t| Correspondence {
                model: s,
                scene: t as u32,
            })
        })
        .collect();
    let graph = Graph::new(
        &source,
        &target,
        list,
        config.consistency_threshold,
        config.threads,
    );
    let hypotheses = graph.search(&source, &target, &config.search(), &mut rng);
    Ok(best_verified(
        &source,
        &icp_sample,
        &target,
        hypotheses,
        config,
    ))
}

/// The instances of the library's model in `scene`, best first. After each accepted
/// instance its scene points are taken out and the search repeats, until `max_instances`
/// are found or no hypothesis passes verification. `model` must be the mesh
/// the library was built from.
pub fn find(
    library: &SpinLibrary,
    model: &Mesh,
    scene: &Mesh,
    config: &MatchConfig,
) -> Result<Vec<Match>, MatchError> {
    config.check()?;
    find_in(library, model, &Scene::new(scene, config)?, config)
}

/// Spin parameters and the scene samples' images made with them.
type SampleImages = (SpinParams, std::sync::Arc<Vec<Vec<f32>>>);

/// A scene made ready for [`find_in`]: its oriented points and their k-d tree, the points
/// sampled, and their spin images. Several models searched in one scene (a kind's sizes,
/// whose libraries share spin-image settings) then share all of that instead of each
/// making it again.
pub struct Scene {
    surface: Surface,
    samples: Vec<u32>,
    /// The samples' images for the spin parameters they were last made with.
    images: std::sync::Mutex<Option<SampleImages>>,
}

impl Scene {
    /// The scene `mesh` as `config` samples it (`scene_samples`, `smooth_radius_m`, `seed`).
    pub fn new(mesh: &Mesh, config: &MatchConfig) -> Result<Self, MatchError> {
        config.check()?;
        let surface = Surface::from_mesh(mesh)?;
        // A generator of its own, so that the samples do not depend on the model.
        let mut rng = XorShift::new(config.seed ^ 0x5343_454e_4553);
        let samples = scene_samples(&surface, config, &mut rng);
        Ok(Self {
            surface,
            samples,
            images: Default::default(),
        })
    }

    /// The samples' spin images with `params`, made once for each change of them.
    fn images(&self, params: &SpinParams, threads: usize) -> std::sync::Arc<Vec<Vec<f32>>> {
        let mut cache = self.images.lock().unwrap_or_else(|e| e.into_inner());
        match &*cache {
            Some((p, images)) if p == params => images.clone(),
            _ => {
                let images =
                    std::sync::Arc::new(params.images(&self.surface, &self.samples, threads));
                *cache = Some((*params, images.clone()));
                images
            }
        }
    }
}

/// [`find`] in a scene made ready once for several models. `config` should be the one the
/// scene was made with (its sampling settings are the scene's).
pub fn find_in(
    library: &SpinLibrary,
    model: &Mesh,
    prepared: &Scene,
    config: &MatchConfig,
) -> Result<Vec<Match>, MatchError> {
    config.check()?;
    if !library.fits(model) {
        return Err(MatchError::ModelMismatch);
    }
    let (model_mesh, model) = (model, Surface::from_mesh(model)?);
    let scene = &prepared.surface;
    if scene.len() < 3 || model.len() < 3 {
        return Ok(Vec::new());
    }
    let mut rng = XorShift::new(config.seed);
    let icp_sample = rng.sample(model.len(), config.icp.points);
    let (_, list) = candidates(library, model_mesh, &model, prepared, config);
    let mut graph = Graph::new(
        &model,
        scene,
        list,
        config.consistency_threshold,
        config.threads,
    );
    let mut live = vec![true; scene.len()];
    let mut found = Vec::new();
    while found.len() < config.max_instances {
        let remaining = scene.subset(|i| live[i]);
        let hypotheses = graph.search(&model, scene, &config.search(), &mut rng);
        let Some(m) = best_verified(&model, &icp_sample, &remaining, hypotheses, config) else {
            break;
        };
        // The instance's scene points are explained: none of them seeds another.
        let placed: Vec<Point3<f32>> = model
            .points
            .iter()
            .map(|p| (m.pose * p.cast::<f64>()).cast())
            .collect();
        let placed = KdTree::new(&placed);
        for (i, alive) in live.iter_mut().enumerate() {
            *alive &= placed
                .nearest(&scene.points[i], config.overlap_distance_m)
                .is_none();
        }
        graph.remove(|_, c| !live[c.scene as usize]);
        found.push(m);
    }
    found.sort_by(|a: &Match, b: &Match| b.score.total_cmp(&a.score));
    Ok(found)
}

/// The scene points sampled and their correspondences: each sampled point's spin image
/// against the library, J&H's outliers of the similarities, at most
/// `candidates_per_point` each.
fn candidates(
    library: &SpinLibrary,
    model_mesh: &Mesh,
    model: &Surface,
    scene: &Scene,
    config: &MatchConfig,
) -> (Vec<u32>, Vec<Correspondence>) {
    // Library image → model point.
    let mut point_of = vec![u32::MAX; model_mesh.vertices.len()];
    for (i, &v) in model.vertices.iter().enumerate() {
        point_of[v as usize] = i as u32;
    }
    let samples = scene.samples.clone();
    let images = scene.images(library.params(), config.threads);
    let k = config.candidates_per_point;
    let per_sample = parallel::map(&images, config.threads, |bins| {
        library.project(bins).map_or_else(Vec::new, |projection| {
            library.correspondences(&projection, k)
        })
    });
    let mut list: Vec<Correspondence> = Vec::new();
    for (&s, nearest) in samples.iter().zip(per_sample) {
        for image in nearest {
            let model_point = library
                .vertices()
                .get(image)
                .and_then(|&v| point_of.get(v as usize).copied())
                .filter(|&p| p != u32::MAX);
            if let Some(m) = model_point {
                list.push(Correspondence { model: m, scene: s });
            }
        }
    }
    (samples, list)
}

/// `config.scene_samples` scene points in a seeded random order, rough ones passed over.
fn scene_samples(scene: &Surface, config: &MatchConfig, rng: &mut XorShift) -> Vec<u32> {
    let Some(radius) = config.smooth_radius_m else {
        return rng.sample(scene.len(), config.scene_samples);
    };
    rng.sample(scene.len(), scene.len())
        .into_iter()
        .filter(|&i| smooth(scene, i as usize, radius))
        .take(config.scene_samples)
        .collect()
}

/// The least mean cosine between a smooth point's normal and its neighbours' (about 30°
/// on average): a 1 in pipe's normals turn 35° in 10 mm, a fused view's at 2.5 m wander
/// 10–20°, noise's point anywhere (mean cosine near 0).
const SMOOTH_COS: f32 = 0.85;

/// Whether the normals within `radius` of point `i` agree with its own (see
/// `MatchConfig::smooth_radius_m`).
fn smooth(scene: &Surface, i: usize, radius: f32) -> bool {
    let n = scene.normals[i];
    let (mut sum, mut count) = (0.0f32, 0usize);
    scene.within(&scene.points[i], radius, |j| {
        sum += scene.normals[j].dot(&n);
        count += 1;
    });
    sum >= SMOOTH_COS * count as f32
}

/// Of the hypotheses, the one that scores best after ICP and passes verification.
fn best_verified(
    model: &Surface,
    icp_sample: &[u32],
    scene: &Surface,
    hypotheses: Vec<Hypothesis>,
    config: &MatchConfig,
) -> Option<Match> {
    hypotheses
        .into_iter()
        .filter_map(|h| verify(model, icp_sample, scene, h.pose, h.inliers.len(), config))
        .max_by(|a, b| a.score.total_cmp(&b.score))
}

/// ICP from `initial`, then the verification bounds.
fn verify(
    model: &Surface,
    icp_sample: &[u32],
    scene: &Surface,
    initial: Isometry3<f64>,
    correspondences: usize,
    config: &MatchConfig,
) -> Option<Match> {
    let (pose, rms_m, overlap) = measure(model, icp_sample, scene, initial, config)?;
    let max_rms = config.max_rms_m as f64;
    (rms_m <= max_rms && overlap >= config.min_overlap as f64).then(|| Match {
        pose,
        rms_m,
        overlap,
        supported: (overlap * model.len() as f64).round() as usize,
        correspondences,
        score: overlap * (1.0 - rms_m / max_rms),
    })
}

/// ICP from `initial`: the refined pose, its RMS and its overlap, before any bound.
fn measure(
    model: &Surface,
    icp_sample: &[u32],
    scene: &Surface,
    initial: Isometry3<f64>,
    config: &MatchConfig,
) -> Option<(Isometry3<f64>, f64, f64)> {
    let refined = icp::refine(model, icp_sample, scene, initial, &config.icp)?;
    Some((
        refined.pose,
        refined.rms_m,
        overlap(model, scene, &refined.pose, config.overlap_distance_m),
    ))
}

/// Model points the overlap is counted on at most, evenly spread through the model: a
/// fraction to about 1 %, at a fraction of the cost of every point (verification was most
/// of a search's time).
const OVERLAP_POINTS: usize = 2000;

/// The fraction of model points that `pose` brings within `distance` of a scene point.
fn overlap(model: &Surface, scene: &Surface, pose: &Isometry3<f64>, distance: f32) -> f64 {
    let stride = model.len().div_ceil(OVERLAP_POINTS).max(1);
    let (mut on_scene, mut counted) = (0usize, 0usize);
    for p in model.points.iter().step_by(stride) {
        let placed = (pose * p.cast::<f64>()).cast::<f32>();
        on_scene += usize::from(scene.nearest(&placed, distance).is_some());
        counted += 1;
    }
    on_scene as f64 / counted.max(1) as f64
}

/// What each stage of [`find`] makes of a scene in which the model's true pose is known,
/// to tell which stage loses a part. A bench's tool, not part of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnosis {
    /// Scene points, and those within `overlap_distance_m` of the model placed by the truth.
    pub scene_points: usize,
    pub on_part: usize,
    /// Of those two, the points that sampling passes over as rough (see
    /// `MatchConfig::smooth_radius_m`).
    pub rough: usize,
    pub rough_on_part: usize,
    /// The overlap at the true pose: the most any pose can have in this view.
    pub visible: f64,
    /// Scene points sampled, and those on the part.
    pub samples: usize,
    pub samples_on_part: usize,
    /// Correspondences, and the correct ones: the truth maps their model point within
    /// `inlier_distance_m` of their scene point, normals agreeing (a symmetric part has
    /// correct ones this misses).
    pub correspondences: usize,
    pub correct: usize,
    /// ICP from the true pose: its RMS, m, and overlap (`None`: ICP found too few pairs).
    pub at_truth: Option<(f64, f64)>,
    /// The first search's hypotheses, most inliers first.
    pub hypotheses: Vec<HypothesisReport>,
}

/// One RANSAC hypothesis as [`Diagnosis`] sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HypothesisReport {
    pub inliers: usize,
    /// Of the inliers, correct ones (as in [`Diagnosis::correct`]).
    pub correct: usize,
    /// After ICP: ADD-S from the truth over the model's points, m; RMS, m; overlap; and
    /// whether verification passes. `None` when ICP failed.
    pub refined: Option<(f64, f64, f64, bool)>,
}

/// [`find`]'s stages on `scene` (same samples, same seed), measured against `truth`, the
/// model → scene pose.
pub fn diagnose(
    library: &SpinLibrary,
    model: &Mesh,
    scene: &Mesh,
    truth: &Isometry3<f64>,
    config: &MatchConfig,
) -> Result<Diagnosis, MatchError> {
    config.check()?;
    if !library.fits(model) {
        return Err(MatchError::ModelMismatch);
    }
    let (model_mesh, model) = (model, Surface::from_mesh(model)?);
    let prepared = Scene::new(scene, config)?;
    let scene = &prepared.surface;
    let mut rng = XorShift::new(config.seed);
    let icp_sample = rng.sample(model.len(), config.icp.points);
    let placed: Vec<Point3<f32>> = model
        .points
        .iter()
        .map(|p| (truth * p.cast::<f64>()).cast())
        .collect();
    let placed_tree = KdTree::new(&placed);
    let near = |i: u32| {
        placed_tree
            .nearest(&scene.points[i as usize], config.overlap_distance_m)
            .is_some()
    };
    let on_part = (0..scene.len() as u32).filter(|&i| near(i)).count();
    let is_rough = |i: u32| {
        config
            .smooth_radius_m
            .is_some_and(|r| !smooth(scene, i as usize, r))
    };
    let rough: Vec<u32> = (0..scene.len() as u32).filter(|&i| is_rough(i)).collect();
    let rough_on_part = rough.iter().filter(|&&i| near(i)).count();
    let visible = overlap(&model, scene, truth, config.overlap_distance_m);
    let at_truth = measure(&model, &icp_sample, scene, *truth, config).map(|m| (m.1, m.2));
    let (samples, list) = candidates(library, model_mesh, &model, &prepared, config);
    let samples_on_part = samples.iter().filter(|&&i| near(i)).count();
    let search = config.search();
    let is_correct = |c: &Correspondence| {
        let (m, s) = (c.model as usize, c.scene as usize);
        let p = truth * model.points[m].cast::<f64>();
        let n = truth.rotation * model.normals[m].cast::<f64>();
        (p - scene.points[s].cast::<f64>()).norm() < config.inlier_distance_m as f64
            && n.dot(&scene.normals[s].cast()) >= search.cos_normal as f64
    };
    let correct = list.iter().filter(|c| is_correct(c)).count();
    let graph = Graph::new(
        &model,
        scene,
        list.clone(),
        config.consistency_threshold,
        config.threads,
    );
    let hypotheses = graph
        .search(&model, scene, &search, &mut rng)
        .into_iter()
        .map(|h| {
            let refined = measure(&model, &icp_sample, scene, h.pose, config).map(|m| {
                let error = model
                    .points
                    .iter()
                    .filter_map(|p| {
                        let q = (m.0 * p.cast::<f64>()).cast::<f32>();
                        placed_tree.nearest(&q, f32::INFINITY)
                    })
                    .map(|(_, d)| d as f64)
                    .sum::<f64>()
                    / model.len().max(1) as f64;
                let passes = m.1 <= config.max_rms_m as f64 && m.2 >= config.min_overlap as f64;
                (error, m.1, m.2, passes)
            });
            HypothesisReport {
                inliers: h.inliers.len(),
                correct: h.inliers.iter().filter(|&&c| is_correct(&list[c])).count(),
                refined,
            }
        })
        .collect();
    Ok(Diagnosis {
        scene_points: scene.len(),
        on_part,
        rough: rough.len(),
        rough_on_part,
        visible,
        samples: samples.len(),
        samples_on_part,
        correspondences: list.len(),
        correct,
        at_truth,
        hypotheses,
    })
}

/// ADD-S (Hinterstoisser et al. 2012), m: the mean, over the model's finite vertices, of the
/// distance from the vertex placed by `estimate` to the closest vertex placed by `truth`.
/// Poses that differ only by a symmetry of the shape score about 0 (a sampling offset of
/// up to half the mesh resolution remains), so it compares poses of pipes and other
/// symmetric parts. `None` for a model without finite vertices.
pub fn add_s(model: &Mesh, truth: &Isometry3<f64>, estimate: &Isometry3<f64>) -> Option<f64> {
    let points: Vec<Point3<f32>> = model
        .vertices
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    if points.is_empty() {
        return None;
    }
    let place = |pose: &Isometry3<f64>, p: &Point3<f32>| (pose * p.cast::<f64>()).cast::<f32>();
    let truth_points: Vec<Point3<f32>> = points.iter().map(|p| place(truth, p)).collect();
    let reference = KdTree::new(&truth_points);
    let total: f64 = points
        .iter()
        .filter_map(|p| reference.nearest(&place(estimate, p), f32::INFINITY))
        .map(|(_, d)| d as f64)
        .sum();
    Some(total / points.len() as f64)
}

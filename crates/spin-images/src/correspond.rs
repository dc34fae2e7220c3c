//! From point correspondences to a pose hypothesis (Johnson & Hebert 1999).
//!
//! Spin images only say that two points look alike locally; on a pipe many points look
//! alike. Two correspondences (s₁, m₁), (s₂, m₂) of one rigid motion must also agree in how
//! each pair lies: the spin-map coordinates of m₂ in m₁'s basis equal those of s₂ in s₁'s.
//! J&H's geometric consistency
//!
//!   d_gc = |S_m₁(m₂) − S_s₁(s₂)| / ((|S_m₁(m₂)| + |S_s₁(s₂)|) / 2),
//!
//! taken both ways round, below a threshold, links consistent pairs into a graph. J&H keep
//! the correspondences consistent with a quarter of the list; in a cluttered scene the
//! correct ones are a few percent of the list, so here the quarter is of the best-connected
//! correspondence's links instead. A RANSAC (Fischler & Bolles 1981) over three
//! correspondences then finds the motion most correspondences agree with: the first of a
//! sample is drawn in proportion to its links, the other two among its neighbours, so a
//! sample is all correct far more often than by chance. (J&H's other cut, at half the best
//! similarity, is left out: with atanh(R)² one near-perfect match sets that bar above most
//! correct ones.)

use nalgebra::{Isometry3, Point3, Vector3};

use crate::parallel;
use crate::rigid::{self, XorShift};
use crate::surface::Surface;

/// A model point that a scene point looks like (indices into the two surfaces).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Correspondence {
    pub model: u32,
    pub scene: u32,
}

/// How a pose is searched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Search {
    pub consistent_fraction: f32,
    /// Distinct hypotheses returned at most.
    pub hypotheses: usize,
    pub iterations: usize,
    pub inlier_distance_m: f32,
    pub cos_normal: f32,
}

/// A pose and the live correspondences (indices into the graph's list) that agree with it.
pub(crate) struct Hypothesis {
    pub pose: Isometry3<f64>,
    pub inliers: Vec<usize>,
}

/// Correspondences, which pairs of them are consistent, and which are still in play.
pub(crate) struct Graph {
    list: Vec<Correspondence>,
    neighbours: Vec<Vec<u32>>,
    alive: Vec<bool>,
}

/// (α, β) of x in the spin map of (p, n).
fn spin_map(p: &Point3<f32>, n: &Vector3<f32>, x: &Point3<f32>) -> (f32, f32) {
    let d = x - p;
    let beta = n.dot(&d);
    ((d.norm_squared() - beta * beta).max(0.0).sqrt(), beta)
}

/// The oriented points at either end of a correspondence.
struct Ends {
    model: (Point3<f32>, Vector3<f32>),
    scene: (Point3<f32>, Vector3<f32>),
}

/// J&H's D_gc of two correspondences below `threshold`: d_gc taken from either one.
fn consistent(a: &Ends, b: &Ends, threshold: f32) -> bool {
    // |S_p(x)| = |x − p|, and the difference of the spin-map vectors is at least that of
    // their lengths: most pairs fail on the two distances alone.
    let (dm, ds) = (
        (b.model.0 - a.model.0).norm(),
        (b.scene.0 - a.scene.0).norm(),
    );
    let size = (dm + ds) / 2.0;
    if !(size > 0.0 && (dm - ds).abs() < threshold * size) {
        return false;
    }
    let d_gc = |a: &Ends, b: &Ends| {
        let m = spin_map(&a.model.0, &a.model.1, &b.model.0);
        let s = spin_map(&a.scene.0, &a.scene.1, &b.scene.0);
        (m.0 - s.0).hypot(m.1 - s.1) / size
    };
    d_gc(a, b) < threshold && d_gc(b, a) < threshold
}

impl Graph {
    /// The graph of `list`: pairs with D_gc below `threshold` are linked; pairs sharing a
    /// model or a scene point never are.
    pub fn new(
        model: &Surface,
        scene: &Surface,
        list: Vec<Correspondence>,
        threshold: f32,
        threads: usize,
    ) -> Self {
        let ends: Vec<Ends> = list
            .iter()
            .map(|c| {
                let (m, s) = (c.model as usize, c.scene as usize);
                Ends {
                    model: (model.points[m], model.normals[m]),
                    scene: (scene.points[s], scene.normals[s]),
                }
            })
            .collect();
        let order: Vec<usize> = (0..list.len()).collect();
        let neighbours = parallel::map(&order, threads, |&i| {
            let a = &list[i];
            (0..list.len())
                .filter(|&j| {
                    let b = &list[j];
                    a.model != b.model
                        && a.scene != b.scene
                        && consistent(&ends[i], &ends[j], threshold)
                })
                .map(|j| j as u32)
                .collect()
        });
        Self {
            alive: vec![true; list.len()],
            list,
            neighbours,
        }
    }

    /// Takes the correspondences for which `dead` holds out of play.
    pub fn remove(&mut self, dead: impl Fn(usize, &Correspondence) -> bool) {
        for (i, c) in self.list.iter().enumerate() {
            if dead(i, c) {
                self.alive[i] = false;
            }
        }
    }

    fn live_neighbours(&self, i: usize) -> Vec<usize> {
        self.neighbours[i]
            .iter()
            .map(|&j| j as usize)
            .filter(|&j| self.alive[j])
            .collect()
    }

    /// The poses that most live correspondences agree with, most agreeing first, at most
    /// `config.hypotheses` of them and each explaining mostly other correspondences than
    /// those before it; empty when no sample of three gives a pose.
    pub fn search(
        &self,
        model: &Surface,
        scene: &Surface,
        config: &Search,
        rng: &mut XorShift,
    ) -> Vec<Hypothesis> {
        let links: Vec<usize> = (0..self.list.len())
            .map(|i| {
                if self.alive[i] {
                    self.live_neighbours(i).len()
                } else {
                    0
                }
            })
            .collect();
        let most = links.iter().copied().max().unwrap_or(0);
        let needed = ((config.consistent_fraction * most as f32).ceil() as usize).max(2);
        let seeds: Vec<usize> = (0..links.len()).filter(|&i| links[i] >= needed).collect();
        let total: usize = seeds.iter().map(|&i| links[i]).sum();
        if seeds.is_empty() {
            return Vec::new();
        }
        let spread = 2.0 * config.inlier_distance_m as f64;
        let mut sampled: Vec<Hypothesis> = Vec::new();
        for _ in 0..config.iterations {
            // A seed in proportion to its links.
            let mut pick = rng.below(total);
            let i = *seeds
                .iter()
                .find(|&&i| {
                    let hit = pick < links[i];
                    pick = pick.saturating_sub(links[i]);
                    hit
                })
                .unwrap_or(&seeds[0]);
            let around = self.live_neighbours(i);
            let (j, k) = (
                around[rng.below(around.len())],
                around[rng.below(around.len())],
            );
            if j == k || !self.neighbours[j].contains(&(k as u32)) {
                continue;
            }
            let triple = [i, j, k].map(|c| self.list[c]);
            let m = triple.map(|c| model.points[c.model as usize].cast::<f64>());
            let s = triple.map(|c| scene.points[c.scene as usize].cast::<f64>());
            // Three points close together or in a line fix the rotation poorly.
            let sides = [(0, 1), (1, 2), (2, 0)].map(|(a, b)| (m[a] - m[b]).norm());
            if sides.iter().any(|&l| l < spread)
                || (m[1] - m[0]).cross(&(m[2] - m[0])).norm() < spread * spread
            {
                continue;
            }
            if let Some(pose) = rigid::fit(&m, &s) {
                let inliers = self.agreeing(model, scene, &pose, config);
                sampled.push(Hypothesis { pose, inliers });
            }
        }
        sampled.sort_by_key(|h| std::cmp::Reverse(h.inliers.len()));
        let mut chosen: Vec<Hypothesis> = Vec::new();
        let mut explained = vec![false; self.list.len()];
        for h in sampled {
            if chosen.len() == config.hypotheses || h.inliers.len() < 3 {
                break;
            }
            let new = h.inliers.iter().filter(|&&c| !explained[c]).count();
            if 2 * new > h.inliers.len() {
                h.inliers.iter().for_each(|&c| explained[c] = true);
                chosen.push(self.refit(model, scene, h, config));
            }
        }
        chosen
    }

    /// The hypothesis refitted to every correspondence that agrees with it: three points
    /// carry their noise into the pose.
    fn refit(
        &self,
        model: &Surface,
        scene: &Surface,
        h: Hypothesis,
        config: &Search,
    ) -> Hypothesis {
        let (m, s): (Vec<_>, Vec<_>) = h
            .inliers
            .iter()
            .map(|&c| {
                let c = self.list[c];
                (
                    model.points[c.model as usize].cast::<f64>(),
                    scene.points[c.scene as usize].cast::<f64>(),
                )
            })
            .unzip();
        let Some(pose) = rigid::fit(&m, &s) else {
            return h;
        };
        let inliers = self.agreeing(model, scene, &pose, config);
        // A wrong correspondence among the inliers can pull the refit off; keep the better.
        if inliers.len() >= h.inliers.len() {
            Hypothesis { pose, inliers }
        } else {
            h
        }
    }

    /// The live correspondences that `pose` maps within the inlier distance, normals
    /// agreeing.
    fn agreeing(
        &self,
        model: &Surface,
        scene: &Surface,
        pose: &Isometry3<f64>,
        config: &Search,
    ) -> Vec<usize> {
        let limit = config.inlier_distance_m as f64;
        (0..self.list.len())
            .filter(|&c| {
                let (m, s) = (self.list[c].model as usize, self.list[c].scene as usize);
                let p = pose * model.points[m].cast::<f64>();
                let n = pose.rotation * model.normals[m].cast::<f64>();
                self.alive[c]
                    && (p - scene.points[s].cast::<f64>()).norm() < limit
                    && n.dot(&scene.normals[s].cast()) >= config.cos_normal as f64
            })
            .collect()
    }
}

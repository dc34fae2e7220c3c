//! The simulated Bumblebee: renders both images of the mock-up scene by ray casting.
//!
//! One ray per pixel centre (or n × n per pixel, averaged, with [`SimConfig::oversample`])
//! from each lens; a hit is shaded `reflectance × (ambient + diffuse · cos θ)` with θ the
//! angle between the surface normal and a point light near the camera (the lab's lamp moves
//! with the head, so every view is lit); a ray that meets nothing within range is the dark
//! background. Optional sensor noise is a seeded hash of (frame, lens, pixel), so a frame is
//! the same whatever the thread split and the next frame's noise differs.
//!
//! Speed: the two images are cut into bands of rows taken from one queue by
//! `threads` workers (`std::thread::scope`), so both cores stay busy whichever bands are
//! expensive. Ray directions are built from per-row and per-column terms (a multiply-add and
//! a normalise per pixel, no table: a 7 MB direction table would cost more memory traffic
//! than the arithmetic it saves). `examples/render_bench.rs` measures it.

use std::sync::{Arc, Mutex};

use hmctr_scene::Scene;
use nalgebra::{Isometry3, Point3, Unit};

use crate::camera::StereoRig;
#[cfg(doc)]
use crate::source::StereoSource;
use crate::source::{check_buffers, now_ns, CaptureError, CaptureInfo};

/// Rows per unit of work.
const BAND_ROWS: usize = 16;

/// How the simulated camera renders.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub rig: StereoRig,
    /// Light every surface gets, as a fraction of full scale for reflectance 1.
    pub ambient: f64,
    /// Light from the lamp at normal incidence, same scale.
    pub diffuse: f64,
    /// The lamp, in the camera frame, m.
    pub light_in_camera: Point3<f64>,
    /// Grey level where no surface is within `max_range`.
    pub background: u8,
    /// Farthest surface seen, m.
    pub max_range: f64,
    /// Standard deviation of the sensor noise, grey levels (0: none).
    pub noise_sd: f64,
    pub noise_seed: u64,
    /// Rays per pixel along each axis (1: one ray at the centre). Thin lines such as the grid
    /// panel's 2 mm ink, under 1 px at 2 m, need 2 or more not to vanish from some rows.
    pub oversample: usize,
    /// Worker threads (0: one per available core).
    pub threads: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        let rig = StereoRig::bumblebee();
        Self {
            // Between the lenses, a little above them.
            light_in_camera: Point3::new(-rig.baseline / 2.0, 0.08, 0.0),
            rig,
            ambient: 0.25,
            diffuse: 0.75,
            background: 8,
            max_range: 30.0,
            noise_sd: 1.0,
            noise_seed: 1,
            oversample: 1,
            threads: 0,
        }
    }
}

/// The simulated camera: renders the scene seen from a pose.
#[derive(Debug, Clone)]
pub struct SimCamera {
    scene: Arc<Scene>,
    config: SimConfig,
    threads: usize,
    frame: u64,
}

impl SimCamera {
    pub fn new(scene: impl Into<Arc<Scene>>, config: SimConfig) -> Self {
        let threads = match config.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        Self {
            scene: scene.into(),
            config,
            threads,
            frame: 0,
        }
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Renders the pair seen from `camera_pose` as frame number `frame` (which seeds the
    /// noise), without advancing the frame counter.
    pub fn render(
        &self,
        camera_pose: &Isometry3<f64>,
        frame: u64,
        left: &mut [u8],
        right: &mut [u8],
    ) -> Result<(), CaptureError> {
        let k = &self.config.rig.intrinsics;
        check_buffers(left, right, k.pixels())?;
        let band = BAND_ROWS * k.width;
        let lenses = [
            camera_pose * self.config.rig.left_lens(),
            camera_pose * self.config.rig.right_lens(),
        ];
        let light = camera_pose * self.config.light_in_camera;
        let jobs = left
            .chunks_mut(band)
            .enumerate()
            .map(|(i, b)| (0, i * BAND_ROWS, b))
            .chain(
                right
                    .chunks_mut(band)
                    .enumerate()
                    .map(|(i, b)| (1, i * BAND_ROWS, b)),
            );
        let queue = Mutex::new(jobs);
        let work = || loop {
            // A poisoned lock means another worker panicked; the scope re-raises that panic.
            let job = queue.lock().unwrap_or_else(|e| e.into_inner()).next();
            let Some((lens, row0, pixels)) = job else {
                break;
            };
            let view = View {
                lens: &lenses[lens],
                light: &light,
                noise_key: (frame << 1) | lens as u64,
            };
            self.render_band(&view, row0, pixels);
        };
        if self.threads <= 1 {
            work();
        } else {
            std::thread::scope(|s| {
                for _ in 1..self.threads {
                    s.spawn(work); // the closure holds only references: a copy
                }
                work();
            });
        }
        Ok(())
    }

    fn render_band(&self, view: &View, row0: usize, pixels: &mut [u8]) {
        let c = &self.config;
        let k = &c.rig.intrinsics;
        let r = view.lens.rotation.to_rotation_matrix();
        let (ex, ey, ez) = (
            r.matrix().column(0).into_owned(),
            r.matrix().column(1).into_owned(),
            r.matrix().column(2).into_owned(),
        );
        let origin = Point3::from(view.lens.translation.vector);
        let n = c.oversample.max(1);
        let step = 1.0 / n as f64;
        let samples = (n * n) as f64;
        let noise = c.noise_sd * 6f64.sqrt(); // triangular noise of this half-width has that sd
        for (i, out) in pixels.iter_mut().enumerate() {
            let (row, col) = (row0 + i / k.width, i % k.width);
            let mut sum = 0.0;
            for sy in 0..n {
                let v = row as f64 + (sy as f64 + 0.5) * step;
                // World direction of (u, v) at unit depth: R · ((u−cx)/fx, −(v−cy)/fy, −1).
                let base = ey * (-(v - k.cy) / k.fy) - ez;
                for sx in 0..n {
                    let u = col as f64 + (sx as f64 + 0.5) * step;
                    let dir = Unit::new_normalize(base + ex * ((u - k.cx) / k.fx));
                    sum += self.shade(&origin, &dir, view.light);
                }
            }
            let mut value = sum / samples;
            if noise > 0.0 {
                let pixel = (row * k.width + col) as u64;
                value += noise * triangular(c.noise_seed, view.noise_key, pixel);
            }
            *out = value.round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Grey level (0 … 255, unrounded) seen along one ray.
    fn shade(
        &self,
        origin: &Point3<f64>,
        dir: &Unit<nalgebra::Vector3<f64>>,
        light: &Point3<f64>,
    ) -> f64 {
        let c = &self.config;
        match self.scene.ray_cast(origin, dir, c.max_range) {
            None => f64::from(c.background),
            Some(hit) => {
                let to_light = light - hit.point;
                let cos = (hit.normal.dot(&to_light) / to_light.norm()).max(0.0);
                let cos = if cos.is_finite() { cos } else { 0.0 };
                255.0 * self.scene.brightness(&hit) * (c.ambient + c.diffuse * cos)
            }
        }
    }
}

/// What one image of a pair is rendered from.
struct View<'a> {
    /// The lens frame in the world.
    lens: &'a Isometry3<f64>,
    /// The lamp, world frame.
    light: &'a Point3<f64>,
    /// Frame and lens, for the noise.
    noise_key: u64,
}

impl SimCamera {
    /// Renders the next frame from `camera_pose` and counts it. (Not a [`StereoSource`]: a
    /// camera is told nothing of its pose; the simulated head's renderer knows the pose
    /// from the unit it rides on.)
    pub fn capture(
        &mut self,
        camera_pose: &Isometry3<f64>,
        left: &mut [u8],
        right: &mut [u8],
    ) -> Result<CaptureInfo, CaptureError> {
        let stamp_ns = now_ns();
        self.render(camera_pose, self.frame, left, right)?;
        let info = CaptureInfo {
            frame: self.frame,
            stamp_ns,
        };
        self.frame += 1;
        Ok(info)
    }
}

/// Triangular noise in −1 … 1 (sd 1/√6), a pure function of its inputs.
fn triangular(seed: u64, key: u64, pixel: u64) -> f64 {
    let h = mix(mix(mix(seed) ^ key) ^ pixel);
    let a = (h >> 32) as f64 / 4_294_967_296.0;
    let b = (h & 0xFFFF_FFFF) as f64 / 4_294_967_296.0;
    a + b - 1.0
}

/// splitmix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{camera_looking_at, IMAGE_BYTES, WIDTH};
    use hmctr_scene::{Shape, Surface, Texture};
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn quiet() -> SimConfig {
        SimConfig {
            noise_sd: 0.0,
            ..SimConfig::default()
        }
    }

    fn wall(distance: f64, normal: Vector3<f64>, texture: Texture) -> Surface {
        Surface {
            name: "wall".into(),
            shape: Shape::plane(Point3::new(distance, 0.0, 0.0), normal).unwrap(),
            texture,
        }
    }

    fn render(cam: &SimCamera, pose: &Isometry3<f64>, frame: u64) -> (Vec<u8>, Vec<u8>) {
        let (mut l, mut r) = (vec![0; IMAGE_BYTES], vec![0; IMAGE_BYTES]);
        cam.render(pose, frame, &mut l, &mut r).unwrap();
        (l, r)
    }

    /// Looking along world +x from the origin, world z up.
    fn along_x() -> Isometry3<f64> {
        camera_looking_at(
            &Point3::origin(),
            &Point3::new(1.0, 0.0, 0.0),
            &Vector3::z(),
        )
    }

    #[test]
    fn a_panel_appears_where_each_lens_projects_it() {
        // A bright square 0.2 m wide, 2 m in front of the camera and off-axis, seen from an
        // oblique pose, against the dark background.
        let pose = Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 1.5),
            UnitQuaternion::from_euler_angles(0.2, -0.3, 0.7),
        );
        let centre_cam = Point3::new(0.25, -0.1, -2.0);
        let centre = pose * centre_cam;
        let normal = pose.rotation * Vector3::z(); // facing the camera
        let up = pose.rotation * Vector3::y();
        let scene = Scene::new(vec![Surface {
            name: "square".into(),
            shape: Shape::panel(centre, normal, up, 0.2, 0.2).unwrap(),
            texture: Texture::Uniform(1.0),
        }]);
        let cam = SimCamera::new(scene, quiet());
        let (l, r) = render(&cam, &pose, 0);
        let rig = cam.config().rig;
        let k = rig.intrinsics;
        let mut boxes = Vec::new();
        for (img, lens) in [(&l, rig.left_lens()), (&r, rig.right_lens())] {
            // The square's image: project its corners through this lens.
            let corners = [(-0.1, -0.1), (0.1, 0.1)].map(|(dx, dy)| {
                let p = centre_cam + Vector3::new(dx, dy, 0.0);
                k.project(&(lens.inverse() * p)).unwrap()
            });
            let (u0, u1) = (corners[0].0, corners[1].0);
            let (v0, v1) = (corners[1].1, corners[0].1);
            let (mut inside, mut outside, mut wrong) = (0, 0, 0);
            for row in 0..k.height {
                for col in 0..k.width {
                    let (u, v) = (col as f64 + 0.5, row as f64 + 0.5);
                    let margin = 1.0;
                    let lit = img[row * WIDTH + col] > 100;
                    if u > u0 + margin && u < u1 - margin && v > v0 + margin && v < v1 - margin {
                        inside += 1;
                        wrong += usize::from(!lit);
                    } else if u < u0 - margin
                        || u > u1 + margin
                        || v < v0 - margin
                        || v > v1 + margin
                    {
                        outside += 1;
                        wrong += usize::from(img[row * WIDTH + col] != cam.config().background);
                    }
                }
            }
            assert!(inside > 5000 && outside > 200_000, "{inside} {outside}");
            assert_eq!(wrong, 0, "pixels on the wrong side of the projected edges");
            boxes.push(u0);
        }
        // The left image sees it further right, by fx·B/Z.
        let d = boxes[0] - boxes[1];
        assert!((d - rig.disparity_at(2.0)).abs() < 1e-6, "{d}");
    }

    #[test]
    fn grey_level_is_reflectance_times_lighting() {
        let pose = along_x();
        let grey = |reflectance: f64, normal: Vector3<f64>, diffuse: f64| {
            let scene = Scene::new(vec![wall(2.0, normal, Texture::Uniform(reflectance))]);
            let cam = SimCamera::new(scene, SimConfig { diffuse, ..quiet() });
            render(&cam, &pose, 0).1
        };
        let facing = -Vector3::x();
        let dark = grey(0.2, facing, 0.75);
        let light = grey(0.8, facing, 0.75);
        for (a, b) in dark.iter().zip(&light) {
            let ratio = f64::from(*b) / f64::from(*a);
            assert!((ratio - 4.0).abs() < 4.0 * 1.5 / f64::from(*a), "{a} {b}");
        }
        // Turned 60° away from the lamp: the diffuse part halves; ambient alone stays.
        let turned = grey(0.8, Vector3::new(-0.5, 0.0, 0.75f64.sqrt()), 0.75);
        let ambient_only = grey(0.8, facing, 0.0);
        let centre = 240 * WIDTH + 320;
        assert!(turned[centre] < light[centre] && turned[centre] > ambient_only[centre]);
        assert!(
            ambient_only.iter().all(|&g| g == ambient_only[0]),
            "no lamp, no shading"
        );
    }

    #[test]
    fn nothing_in_range_is_background() {
        let scene = Scene::new(vec![wall(40.0, -Vector3::x(), Texture::Uniform(1.0))]);
        let cam = SimCamera::new(scene, quiet());
        let (l, r) = render(&cam, &along_x(), 0);
        assert!(l.iter().chain(&r).all(|&g| g == cam.config().background));
    }

    #[test]
    fn noise_is_small_seeded_per_frame_and_independent_of_threads() {
        let scene = Scene::new(vec![wall(2.0, -Vector3::x(), Texture::Uniform(0.5))]);
        let noisy = |threads: usize, seed: u64| {
            SimCamera::new(
                scene.clone(),
                SimConfig {
                    noise_sd: 2.0,
                    noise_seed: seed,
                    threads,
                    ..SimConfig::default()
                },
            )
        };
        let clean = render(&SimCamera::new(scene.clone(), quiet()), &along_x(), 0).0;
        let a = render(&noisy(1, 5), &along_x(), 3);
        assert_eq!(
            a,
            render(&noisy(2, 5), &along_x(), 3),
            "thread split changed the image"
        );
        assert_ne!(
            a.0,
            render(&noisy(1, 5), &along_x(), 4).0,
            "same noise in the next frame"
        );
        assert_ne!(a.0, render(&noisy(1, 6), &along_x(), 3).0, "seed ignored");
        assert_ne!(a.0, a.1, "same noise in both lenses");
        let diff: Vec<f64> =
            a.0.iter()
                .zip(&clean)
                .map(|(n, c)| f64::from(*n) - f64::from(*c))
                .collect();
        let mean = diff.iter().sum::<f64>() / diff.len() as f64;
        let sd = (diff.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diff.len() as f64).sqrt();
        assert!(mean.abs() < 0.05, "biased: {mean}");
        // Rounding to grey levels adds 1/12 of variance.
        let expected = (2.0f64.powi(2) + 1.0 / 12.0).sqrt();
        assert!((sd - expected).abs() < 0.1, "sd {sd}, expected {expected}");
    }

    #[test]
    fn oversampling_keeps_thin_lines() {
        // Grid ink lines 1 mm wide at 2 m (a pixel there is 2.35 mm): single rays miss most
        // of them; 4 × 4 rays per pixel see every line as a darker column.
        let scene = Scene::new(vec![Surface {
            name: "grid".into(),
            shape: Shape::panel(
                Point3::new(2.0, 0.0, 0.0),
                -Vector3::x(),
                Vector3::z(),
                2.0,
                2.0,
            )
            .unwrap(),
            texture: Texture::Grid {
                cell: [0.05, 10.0],
                line: 0.001,
                paper: 0.9,
                ink: 0.1,
            },
        }]);
        let row_of = |oversample: usize| {
            let cam = SimCamera::new(
                scene.clone(),
                SimConfig {
                    oversample,
                    ..quiet()
                },
            );
            render(&cam, &along_x(), 0).1[240 * WIDTH..241 * WIDTH].to_vec()
        };
        // A line is a run of pixels clearly darker than the paper beside them (the lamp's
        // fall-off makes the paper itself vary across the image).
        let lines = |row: &[u8]| {
            let dark: Vec<bool> = (3..row.len() - 3)
                .map(|i| row[i] + 10 < *row[i - 3..=i + 3].iter().max().unwrap())
                .collect();
            dark.windows(2).filter(|w| !w[0] && w[1]).count()
        };
        let one = row_of(1);
        let four = row_of(4);
        // 640 px span 2·2·tan(20.6°) = 1.5 m: about 30 lines.
        assert!(lines(&four) >= 28, "{}", lines(&four));
        assert!(
            lines(&one) < lines(&four),
            "{} {}",
            lines(&one),
            lines(&four)
        );
    }

    #[test]
    fn capture_counts_frames_and_checks_buffers() {
        let scene = Scene::new(vec![wall(2.0, -Vector3::x(), Texture::Uniform(0.5))]);
        let mut cam = SimCamera::new(scene, SimConfig::default());
        let (mut l, mut r) = (vec![0; IMAGE_BYTES], vec![0; IMAGE_BYTES]);
        let a = cam.capture(&along_x(), &mut l, &mut r).unwrap();
        let b = cam.capture(&along_x(), &mut l, &mut r).unwrap();
        assert_eq!((a.frame, b.frame), (0, 1));
        assert!(b.stamp_ns >= a.stamp_ns && a.stamp_ns > 0);
        let e = cam.capture(&along_x(), &mut l, &mut r[..100]).unwrap_err();
        assert_eq!(
            e,
            CaptureError::Buffer {
                which: "right",
                len: 100,
                expected: IMAGE_BYTES
            }
        );
        assert_eq!(
            e.to_string(),
            "right image buffer has 100 bytes, expected 307200"
        );
    }
}

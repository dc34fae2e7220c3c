//! The simulator writes a frame into the caller's buffers without allocating (the service
//! renders straight into a loaned shared-memory sample at camera rate).

use std::alloc::System;

use hmctr_runtime::alloc_count::{allocations, CountingAlloc};

use hmctr_scene::Scene;
use hmctr_stereo::camera::IMAGE_BYTES;
use hmctr_stereo::{camera_looking_at, SimCamera, SimConfig};
use nalgebra::{Point3, Vector3};

/// Counts allocations made by the thread that asks for counting.
#[global_allocator]
static ALLOCATOR: CountingAlloc<System> = CountingAlloc(System);

#[test]
fn capturing_a_frame_does_not_allocate() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scene/mockup.toml"
    );
    let scene = Scene::load(path).unwrap();
    // One worker: spawning threads allocates by itself (their handles), rendering must not.
    let mut cam = SimCamera::new(
        scene,
        SimConfig {
            threads: 1,
            ..SimConfig::default()
        },
    );
    let pose = camera_looking_at(
        &Point3::new(0.2, 0.1, 1.8),
        &Point3::new(1.5, 0.0, 1.0),
        &Vector3::z(),
    );
    let (mut left, mut right) = (vec![0u8; IMAGE_BYTES], vec![0u8; IMAGE_BYTES]);
    // The counter works: a Vec allocates.
    assert_eq!(
        allocations(|| drop(std::hint::black_box(vec![1u8; 10]))).1,
        1
    );

    let (info, n) = allocations(|| cam.capture(&pose, &mut left, &mut right));
    info.unwrap();
    assert_eq!(n, 0, "allocations while capturing");
    assert!(left.iter().any(|&g| g > 50), "something was rendered");
}

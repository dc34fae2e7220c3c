//! Spin-image libraries: compression, and the byte format a cache on disk relies on.

mod common;

use std::sync::OnceLock;

use common::*;
use hmctr_spin_images::{find, LibraryConfig, LibraryError, MatchConfig, MatchError, SpinLibrary};
use hmctr_surface::Mesh;
use proptest::prelude::*;

fn tee_library() -> &'static (Mesh, SpinLibrary) {
    static LIBRARY: OnceLock<(Mesh, SpinLibrary)> = OnceLock::new();
    LIBRARY.get_or_init(|| {
        let model = tee(RESOLUTION);
        let library = SpinLibrary::build(&model, &LibraryConfig::default()).expect("a library");
        (model, library)
    })
}

#[test]
fn a_library_compresses_every_image_of_the_model() {
    let (model, library) = tee_library();
    assert_eq!(library.len(), model.vertices.len());
    assert_eq!(library.width(), 16);
    assert_eq!(library.bin_size(), model.resolution());
    // 256 bins in far fewer components: what makes libraries small and matching fast.
    assert!(
        library.components() >= 2 && library.components() <= 64,
        "{}",
        library.components()
    );
    assert!(library.fits(model));
    assert!(!library.fits(&cylinder(0.05, 0.2, RESOLUTION)));
}

#[test]
fn bytes_round_trip() {
    let (_, library) = tee_library();
    let bytes = library.to_bytes();
    let back = SpinLibrary::from_bytes(&bytes).expect("its own bytes");
    assert_eq!(&back, library);
    assert_eq!(back.to_bytes(), bytes);
}

#[test]
fn any_changed_byte_is_an_error() {
    let (_, library) = tee_library();
    let bytes = library.to_bytes();
    // Every header byte, the checksum, and a spread of the rest (all of them would take
    // minutes: each check sums the whole library).
    let positions = (0..64)
        .chain((64..bytes.len()).step_by(251))
        .chain(bytes.len() - 8..bytes.len());
    for at in positions {
        for flip in [0x01u8, 0x80, 0xff] {
            let mut corrupt = bytes.clone();
            corrupt[at] ^= flip;
            assert!(
                SpinLibrary::from_bytes(&corrupt).is_err(),
                "byte {at} ^ {flip:#x}"
            );
        }
    }
}

#[test]
fn truncated_or_extended_bytes_are_errors() {
    let (_, library) = tee_library();
    let bytes = library.to_bytes();
    for len in 0..bytes.len() {
        assert!(
            SpinLibrary::from_bytes(&bytes[..len]).is_err(),
            "{len} bytes"
        );
    }
    assert_eq!(
        SpinLibrary::from_bytes(&[]),
        Err(LibraryError::Truncated(0))
    );
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(SpinLibrary::from_bytes(&longer).is_err());
}

#[test]
fn another_version_or_file_is_named_as_such() {
    let (_, library) = tee_library();
    let mut bytes = library.to_bytes();
    bytes[8..12].copy_from_slice(&2u32.to_le_bytes());
    assert_eq!(
        SpinLibrary::from_bytes(&bytes),
        Err(LibraryError::Version(2, 1))
    );
    bytes[0] = b'X';
    assert_eq!(SpinLibrary::from_bytes(&bytes), Err(LibraryError::Magic));
}

#[test]
fn a_library_only_serves_its_own_model() {
    let (model, library) = tee_library();
    let other = cylinder(0.05, 0.2, RESOLUTION);
    let config = MatchConfig::default();
    assert_eq!(
        find(library, &other, model, &config),
        Err(MatchError::ModelMismatch)
    );
    // One vertex nudged by a micrometre is another model too.
    let mut nudged = model.clone();
    nudged.vertices[0].x += 1e-6;
    assert_eq!(
        find(library, &nudged, model, &config),
        Err(MatchError::ModelMismatch)
    );
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        failure_persistence: None,
        rng_seed: prop::test_runner::RngSeed::Fixed(31),
        ..ProptestConfig::default()
    })]

    /// Whatever the bytes, reading them returns (an error, here) and never panics.
    #[test]
    fn no_panic_on_any_bytes(tail in prop::collection::vec(any::<u8>(), 0..400), header in any::<bool>()) {
        let mut bytes = Vec::new();
        if header {
            // A valid magic and version, so that parsing gets past them to the counts.
            bytes.extend_from_slice(b"HMSPINLB");
            bytes.extend_from_slice(&1u32.to_le_bytes());
        }
        bytes.extend_from_slice(&tail);
        prop_assert!(SpinLibrary::from_bytes(&bytes).is_err());
    }
}

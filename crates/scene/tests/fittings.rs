//! Catalogue parts in a scene file (tests/fittings.toml: one of each kind) are drawn as their
//! true surfaces: checked against hmctr_parts' own geometry (`Catalogue::dimensions`, `Form`,
//! `Part::ends`, `Part::pose`), never against this crate's expansion.
//!
//! Tolerance 1e-9 m throughout: hits are exact to rounding (≈ 1e-15 m at these distances),
//! millimetre → metre conversion costs ≈ 1e-16 m; 1e-9 leaves room and would still catch
//! any wrong dimension (the smallest difference between catalogue numbers is ~0.1 mm).

use std::f64::consts::FRAC_PI_2;

use hmctr_parts::{Form, NominalSize, Part, PartKind, Schedule};
use hmctr_scene::{Hit, PlacedPart, Scene, Texture};
use nalgebra::{Point3, Unit, UnitQuaternion, Vector3};

const TOL: f64 = 1e-9;
const FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fittings.toml");

fn scene() -> Scene {
    Scene::load(FILE).unwrap()
}

fn placed<'a>(scene: &'a Scene, name: &str) -> &'a PlacedPart {
    scene.part(name).unwrap_or_else(|| panic!("no part {name}"))
}

/// The first hit of a ray given in the part's frame, and the name of the surface hit.
fn cast<'a>(
    scene: &'a Scene,
    part: &Part,
    from: [f64; 3],
    toward: [f64; 3],
) -> Option<(Hit, &'a str)> {
    let pose = part.pose();
    let o = pose * Point3::from(from);
    let d = Unit::new_normalize(pose * Vector3::from(toward));
    scene
        .ray_cast(&o, &d, 10.0)
        .map(|h| (h, scene.surfaces()[h.surface].name.as_str()))
}

/// A hit point in the part's frame.
fn local(part: &Part, hit: &Hit) -> Point3<f64> {
    part.pose().inverse() * hit.point
}

#[test]
fn the_file_places_each_part_as_written() {
    let scene = scene();
    let deg = f64::to_radians;
    // R = Rz·Ry·Rx; nalgebra's from_euler_angles(x, y, z) is the same product, written
    // independently of the file reader.
    let expected = [
        (
            "tee-3in",
            PartKind::Tee,
            NominalSize::Nps3,
            Schedule::Sch40,
            [1.5, 0.3, 0.9],
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
            None,
        ),
        (
            "pipe-2in",
            PartKind::Pipe,
            NominalSize::Nps2,
            Schedule::Sch80,
            [1.3, -0.6, 0.9],
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
            Some(0.4),
        ),
        (
            "elbow90-2in",
            PartKind::Elbow90,
            NominalSize::Nps2,
            Schedule::Sch40,
            [1.5, -0.2, 0.9],
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg(30.0)),
            None,
        ),
        (
            "elbow45-4in",
            PartKind::Elbow45,
            NominalSize::Nps4,
            Schedule::Sch40,
            [1.5, 0.7, 0.9],
            UnitQuaternion::from_euler_angles(deg(10.0), deg(-20.0), deg(45.0)),
            None,
        ),
        (
            "flange-3in",
            PartKind::Flange,
            NominalSize::Nps3,
            Schedule::Sch40,
            [1.5, -1.0, 0.9],
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
            None,
        ),
    ];
    assert_eq!(scene.parts().len(), expected.len());
    // The same scene through the API: every part in its place, with the file's surfaces.
    let mut built = Scene::new(vec![scene.surfaces()[0].clone()]);
    for (placed, (name, kind, size, schedule, position, orientation, length)) in
        scene.parts().iter().zip(expected)
    {
        let p = &placed.part;
        assert_eq!(placed.name, name);
        assert_eq!(
            (p.kind, p.size, p.schedule),
            (kind, size, schedule),
            "{name}"
        );
        assert!((p.position - Point3::from(position)).norm() < TOL, "{name}");
        assert!(p.orientation.angle_to(&orientation) < TOL, "{name}");
        match (p.length, length) {
            (Some(got), Some(want)) => assert!((got - want).abs() < TOL, "{name}"),
            (got, want) => assert_eq!(got, want, "{name}"),
        }
        let texture = scene.surfaces()[placed.surfaces.start].texture.clone();
        built.place(name, *p, texture).unwrap();
    }
    assert_eq!(built, scene);
    // The tee's run goes along world −y, the pipe along world +x.
    let tee = &placed(&scene, "tee-3in").part;
    assert!((tee.orientation * Vector3::z() + Vector3::y()).norm() < TOL);
    let pipe = &placed(&scene, "pipe-2in").part;
    assert!((pipe.orientation * Vector3::z() - Vector3::x()).norm() < TOL);
}

#[test]
fn parts_are_surfaces_named_part_slash_piece() {
    let scene = scene();
    let names: Vec<_> = scene.surfaces().iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "floor",
            "tee-3in/run",
            "tee-3in/branch",
            "pipe-2in/pipe",
            "elbow90-2in/bend",
            "elbow45-4in/bend",
            "flange-3in/disc"
        ]
    );
    let tee = placed(&scene, "tee-3in");
    let (run, _) = scene.surface("tee-3in/run").unwrap();
    let (branch, _) = scene.surface("tee-3in/branch").unwrap();
    assert_eq!(tee.surfaces, run..branch + 1);
    assert!(scene.surface("tee-3in").is_none());
    for p in scene.parts() {
        assert!(p.surfaces.clone().all(|i| scene.surfaces()[i]
            .name
            .starts_with(&format!("{}/", p.name))));
    }
}

/// Every end face of every part is where `Part::ends` says, a disc of the drawn diameter.
#[test]
fn end_faces_are_at_the_parts_ends() {
    let scene = scene();
    for placed in scene.parts() {
        let part = &placed.part;
        let d = part.dimensions();
        let radius = d.outer_diameter / 2.0;
        // A direction across every end: the bend plane's normal for elbows, else the
        // part frame's y (across the run, the branch, a pipe's or a flange's axis).
        let across = part.pose()
            * match d.form {
                Form::Elbow { .. } => Vector3::x(),
                _ => Vector3::y(),
            };
        for (i, (end, out)) in part.ends().into_iter().enumerate() {
            let at = |offset: f64| {
                let o = end + out.into_inner() * 0.1 + across * offset;
                scene.ray_cast(&o, &-out, 1.0)
            };
            let hit = at(0.0).unwrap_or_else(|| panic!("{} end {i}: no hit", placed.name));
            assert!(placed.surfaces.contains(&hit.surface), "{}", placed.name);
            assert!((hit.distance - 0.1).abs() < TOL, "{} end {i}", placed.name);
            assert!((hit.point - end).norm() < TOL, "{} end {i}", placed.name);
            assert!((hit.normal.into_inner() - out.into_inner()).norm() < TOL);
            // Flat out to the rim …
            let near_rim = at(0.9 * radius).unwrap();
            assert!((near_rim.distance - 0.1).abs() < TOL, "{}", placed.name);
            // … and no further: just outside it the ray runs past the whole part.
            assert!(
                at(1.02 * radius).is_none_or(|h| !placed.surfaces.contains(&h.surface)),
                "{} end {i}",
                placed.name
            );
        }
    }
}

#[test]
fn a_tees_run_and_branch_have_the_band_diameter() {
    let scene = scene();
    let tee = &placed(&scene, "tee-3in").part;
    let d = tee.dimensions();
    let Form::Tee {
        center_to_end: a, ..
    } = d.form
    else {
        panic!("{:?}", d.form)
    };
    let half_h = d.outer_diameter / 2.0;
    // Across the branch's axis, past the run: H/2 from the axis (0, 0, A) + x·s.
    let (hit, name) = cast(&scene, tee, [0.9 * a, 0.3, a], [0.0, -1.0, 0.0]).unwrap();
    assert_eq!(name, "tee-3in/branch");
    assert!((hit.distance - (0.3 - half_h)).abs() < TOL);
    let p = local(tee, &hit);
    assert!((p.y.hypot(p.z - a) - half_h).abs() < TOL);
    // Across the run, on the side away from the branch: H/2 from the z axis.
    let (hit, name) = cast(&scene, tee, [-0.3, 0.0, 0.5 * a], [1.0, 0.0, 0.0]).unwrap();
    assert_eq!(name, "tee-3in/run");
    assert!((hit.distance - (0.3 - half_h)).abs() < TOL);
    let p = local(tee, &hit);
    assert!((p.x.hypot(p.y) - half_h).abs() < TOL);
    // Just past the branch's end the ray passes by (on to the floor).
    let (_, name) = cast(&scene, tee, [a + 1e-4, 0.3, a], [0.0, -1.0, 0.0]).unwrap();
    assert_eq!(name, "floor");
}

#[test]
fn elbows_bend_about_the_catalogues_radius() {
    let scene = scene();
    for name in ["elbow90-2in", "elbow45-4in"] {
        let elbow = &placed(&scene, name).part;
        let d = elbow.dimensions();
        let Form::Elbow {
            angle, bend_radius, ..
        } = d.form
        else {
            panic!("{:?}", d.form)
        };
        let r = d.outer_diameter / 2.0;
        // Halfway round: the centre line's point and the outward direction in the bend
        // plane, part frame (Form: centre of curvature (0, 0, R), start at the origin).
        let half = angle / 2.0;
        let centre_line = [
            0.0,
            bend_radius * half.sin(),
            bend_radius * (1.0 - half.cos()),
        ];
        let outward = [0.0, half.sin(), -half.cos()];
        let from = |s: f64| {
            [
                centre_line[0] + outward[0] * s,
                centre_line[1] + outward[1] * s,
                centre_line[2] + outward[2] * s,
            ]
        };
        // From outside the bend, inwards: the outer wall, R + r from the centre.
        let (hit, surface) = cast(&scene, elbow, from(0.3), outward.map(|c| -c)).unwrap();
        assert_eq!(surface, format!("{name}/bend"));
        assert!((hit.distance - (0.3 - r)).abs() < TOL, "{name}");
        let p = local(elbow, &hit);
        assert!(((p - Point3::new(0.0, 0.0, bend_radius)).norm() - (bend_radius + r)).abs() < TOL);
        // From the centre of curvature, outwards: the inner wall, R − r from it.
        let (hit, _) = cast(&scene, elbow, from(-bend_radius), outward).unwrap();
        assert!((hit.distance - (bend_radius - r)).abs() < TOL, "{name}");
        // Along the bend plane's normal onto the centre line: the tube's radius is OD/2.
        let over = [0.3, centre_line[1], centre_line[2]];
        let (hit, _) = cast(&scene, elbow, over, [-1.0, 0.0, 0.0]).unwrap();
        assert!((hit.distance - (0.3 - r)).abs() < TOL, "{name}");

        // The tool pressed 5 mm into the outer wall halfway round.
        let tool = elbow.pose() * Point3::from(from(r + 0.005));
        let c = scene.contact(&tool, 0.01).unwrap();
        assert_eq!(scene.surfaces()[c.surface].name, format!("{name}/bend"));
        assert!((c.depth - 0.005).abs() < TOL, "{name}: {}", c.depth);
        let out = elbow.pose() * Vector3::from(outward);
        assert!((c.normal.into_inner() - out).norm() < TOL);
    }
}

#[test]
fn a_flange_is_a_disc_from_z_0_to_its_thickness() {
    let scene = scene();
    let flange = &placed(&scene, "flange-3in").part;
    let d = flange.dimensions();
    let Form::Flange { thickness } = d.form else {
        panic!("{:?}", d.form)
    };
    let (hit, name) = cast(&scene, flange, [0.03, 0.02, -0.1], [0.0, 0.0, 1.0]).unwrap();
    assert_eq!(name, "flange-3in/disc");
    assert!(local(flange, &hit).z.abs() < TOL);
    let (hit, _) = cast(
        &scene,
        flange,
        [0.03, 0.02, thickness + 0.1],
        [0.0, 0.0, -1.0],
    )
    .unwrap();
    assert!((local(flange, &hit).z - thickness).abs() < TOL);
    let (hit, _) = cast(
        &scene,
        flange,
        [0.3, 0.0, thickness / 2.0],
        [-1.0, 0.0, 0.0],
    )
    .unwrap();
    assert!((local(flange, &hit).x - d.outer_diameter / 2.0).abs() < TOL);
    // Its texture is the file's.
    assert_eq!(scene.brightness(&hit), 0.7);
}

#[test]
fn a_pipe_has_its_od_and_its_length() {
    let scene = scene();
    let pipe = &placed(&scene, "pipe-2in").part;
    let d = pipe.dimensions();
    let (hit, name) = cast(&scene, pipe, [0.3, 0.0, 0.2], [-1.0, 0.0, 0.0]).unwrap();
    assert_eq!(name, "pipe-2in/pipe");
    assert!((hit.distance - (0.3 - d.outer_diameter / 2.0)).abs() < TOL);
    let top = cast(&scene, pipe, [0.0, 0.01, 0.5], [0.0, 0.0, -1.0])
        .unwrap()
        .0;
    assert!((local(pipe, &top).z - 0.4).abs() < TOL);
    // Noise texture of the file's parameters.
    let texture = &scene.surfaces()[hit.surface].texture;
    assert_eq!(
        *texture,
        Texture::Noise {
            scale: 5e-3,
            mean: 0.5,
            amplitude: 0.35,
            seed: 4
        }
    );
    assert_eq!(scene.brightness(&hit), texture.at([0.0; 2], &hit.point));
}

//! Every `move` of the seed task plans (report Fig. 3 and Fig. B-14) must be reachable
//! within joint limits with margin, and each plan must stay on one IK branch.

use hmctr_kinematics::{pose_from_plan_mm_deg, Branch, Joints, Titan2};

/// Required clearance from every joint limit.
const MARGIN_DEG: f64 = 5.0;

/// Fig. 3 "Sample task plan": x y z (mm), roll pitch yaw (deg), steps 1–10.
const FIG3: [[f64; 6]; 10] = [
    [1420.8, 395.5, 1577.1, 9.0, 3.7, -1.0],
    [1519.4, 411.2, 1570.6, 9.0, 3.7, -1.0],
    [1617.9, 426.8, 1564.2, 9.0, 3.7, -1.0],
    [1519.4, 411.2, 1570.6, 9.0, 3.7, -1.0],
    [1420.8, 395.5, 1577.1, 9.0, 3.7, -1.0],
    [1420.8, 395.5, 1577.1, 9.0, 3.7, -1.0],
    [1519.4, 411.2, 1570.6, 9.0, 3.7, -1.0],
    [1617.9, 426.8, 1564.2, 9.0, 3.7, -1.0],
    [1519.4, 411.2, 1570.6, 9.0, 3.7, -1.0],
    [1420.8, 395.5, 1577.1, 9.0, 3.7, -1.0],
];

/// Fig. B-14 "Example Plan File": all `move` steps (1–6, 9–17, 19–24; 7, 18 are
/// teleoperation steps and there is no step 8).
const FIG_B14: [[f64; 6]; 21] = [
    [-265.0, 1400.0, 960.0, 90.0, 43.0, 0.0],
    [-265.0, 1580.0, 895.0, 90.0, 43.0, 0.0],
    [-265.0, 1572.0, 895.0, 90.0, 43.0, 0.0],
    [-265.0, 1572.0, 1100.0, 90.0, 45.0, 0.0],
    [100.0, 1200.0, 1300.0, 90.0, 45.0, 0.0],
    [1274.1, 187.0, 1181.5, 28.5, -0.6, 178.0],
    [1296.1, 198.9, 1181.7, 28.5, -0.6, 178.0],
    [1318.1, 210.9, 1182.0, 28.5, -0.6, 178.0],
    [1296.1, 198.9, 1181.7, 28.5, -0.6, 178.0],
    [1274.1, 187.0, 1181.5, 28.5, -0.6, 178.0],
    [1238.3, -31.8, 1080.7, -0.4, -1.9, 179.7],
    [1263.3, -32.0, 1081.5, -0.4, -1.9, 179.7],
    [1288.3, -32.1, 1082.3, -0.4, -1.9, 179.7],
    [1263.3, -32.0, 1081.5, -0.4, -1.9, 179.7],
    [1238.3, -31.8, 1080.7, -0.4, -1.9, 179.7],
    [600.0, 1000.0, 1400.0, 0.0, 0.0, 90.0],
    [-265.0, 1400.0, 1100.0, 90.0, 43.0, 0.0],
    [-265.0, 1572.0, 895.0, 90.0, 43.0, 0.0],
    [-265.0, 1572.0, 895.0, 90.0, 43.0, 0.0],
    [-265.0, 1400.0, 1100.0, 90.0, 43.0, 0.0],
    [-265.0, 1000.0, 1100.0, 90.0, 43.0, 0.0],
];

/// Smallest clearance (deg) of `q` from any limit.
fn clearance_deg(t: &Titan2, q: &Joints) -> f64 {
    (0..6)
        .map(|i| {
            (q[i] - t.limits[i].min)
                .min(t.limits[i].max - q[i])
                .to_degrees()
        })
        .fold(f64::INFINITY, f64::min)
}

/// For each move, the solution on `branch` with the best clearance (after choosing the
/// 2π-equivalent nearest `q_ref` within limits).
fn solve_on_branch(t: &Titan2, plan: &[[f64; 6]], branch: Branch) -> Option<Vec<Joints>> {
    let mut out = Vec::new();
    for m in plan {
        let pose = pose_from_plan_mm_deg(m[0], m[1], m[2], m[3], m[4], m[5]);
        let best = t
            .ik_all(&pose)
            .iter()
            .filter(|s| s.branch == branch)
            .filter_map(|s| t.nearest_within_limits(&s.q, &s.q).ok())
            .max_by(|a, b| clearance_deg(t, a).total_cmp(&clearance_deg(t, b)))?;
        out.push(best);
    }
    Some(out)
}

fn check_plan(name: &str, plan: &[[f64; 6]]) {
    let t = Titan2::nominal();
    // Candidate branches: those of the first move's solutions.
    let first = plan[0];
    let pose0 = pose_from_plan_mm_deg(first[0], first[1], first[2], first[3], first[4], first[5]);
    let mut best: Option<(f64, Branch, Vec<Joints>)> = None;
    for s in t.ik_all(&pose0).iter() {
        if let Some(qs) = solve_on_branch(&t, plan, s.branch) {
            let worst = qs
                .iter()
                .map(|q| clearance_deg(&t, q))
                .fold(f64::INFINITY, f64::min);
            if best.as_ref().is_none_or(|(w, _, _)| worst > *w) {
                best = Some((worst, s.branch, qs));
            }
        }
    }
    let (worst, branch, qs) =
        best.unwrap_or_else(|| panic!("{name}: no single branch reaches all moves"));
    assert!(
        worst >= MARGIN_DEG,
        "{name}: best branch {branch:?} has only {worst:.2} deg clearance"
    );

    // The plan executed as the servo would: ik from the previous joint state stays on
    // the branch and with the margin.
    let mut q = qs[0];
    for (k, m) in plan.iter().enumerate() {
        let pose = pose_from_plan_mm_deg(m[0], m[1], m[2], m[3], m[4], m[5]);
        q = t
            .ik(&pose, &q)
            .unwrap_or_else(|e| panic!("{name} move {k}: {e}"));
        assert_eq!(t.branch_of(&q), branch, "{name} move {k} changed branch");
        assert!(
            clearance_deg(&t, &q) >= MARGIN_DEG,
            "{name} move {k}: {q:?}"
        );
        let d = hmctr_kinematics::pose_error(&t.fk(&q), &pose);
        assert!(d.norm() < 1e-6);
    }
}

#[test]
fn fig3_plan_reachable_on_one_branch() {
    check_plan("Fig. 3", &FIG3);
}

#[test]
fn fig_b14_plan_reachable_on_one_branch() {
    check_plan("Fig. B-14", &FIG_B14);
}

#[test]
fn fig3_steps_advance_along_tool_x() {
    // The approach convention the model relies on: Δp ∥ tool X.
    let t = Titan2::nominal();
    let a = pose_from_plan_mm_deg(1420.8, 395.5, 1577.1, 9.0, 3.7, -1.0);
    let b = pose_from_plan_mm_deg(1519.4, 411.2, 1570.6, 9.0, 3.7, -1.0);
    let step = b.translation.vector - a.translation.vector;
    let tool_x = a.rotation * nalgebra::Vector3::x();
    assert!(step.angle(&tool_x) < 0.3f64.to_radians());
    // ... and the tool X of the model is the wrist-roll axis.
    let q = Joints::new(0.3, 0.8, -1.2, 0.2, 0.4, 1.0);
    let frames = t.frames(&q);
    let roll_axis = frames[5].rotation * nalgebra::Vector3::z();
    let tool_x = t.fk(&q).rotation * nalgebra::Vector3::x();
    assert!((roll_axis - tool_x).norm() < 1e-12);
}

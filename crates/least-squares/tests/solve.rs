//! The solver on known problems and on the inputs that used to hang a hand-written loop:
//! NaN, overflow, zero columns, a lying Jacobian. Every test counts evaluations, since a
//! hang would show as a test that never ends.

use std::cell::Cell;

use hmctr_least_squares::{
    central_difference, solve, vector_problem, Options, Problem, Stop, VectorProblem,
};
use nalgebra::{DMatrix, DVector, Vector2};

// nalgebra's `dvector!`/`dmatrix!` need its `macros` feature, which the workspace leaves off.
macro_rules! dvector {
    ($($x:expr),* $(,)?) => {
        DVector::<f64>::from_vec(vec![$($x),*])
    };
}

macro_rules! dmatrix {
    ($($($x:expr),+);+ $(;)?) => {{
        let rows: Vec<Vec<f64>> = vec![$(vec![$($x),+]),+];
        DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    }};
}

type Residuals = fn(&DVector<f64>) -> Option<DVector<f64>>;
type Jacobian = fn(&DVector<f64>) -> Option<DMatrix<f64>>;

/// Rosenbrock as least squares: r = (10 (y − x²), 1 − x), minimum 0 at (1, 1).
fn rosenbrock_r(p: &DVector<f64>) -> DVector<f64> {
    dvector![10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]]
}

fn rosenbrock_j(p: &DVector<f64>) -> DMatrix<f64> {
    dmatrix![-20.0 * p[0], 10.0; -1.0, 0.0]
}

fn rosenbrock() -> VectorProblem<Residuals, Jacobian> {
    vector_problem(
        (|p: &DVector<f64>| Some(rosenbrock_r(p))) as Residuals,
        (|p: &DVector<f64>| Some(rosenbrock_j(p))) as Jacobian,
    )
}

/// The most residual evaluations [`solve`] may make under `o` (crate docs).
fn bound(o: &Options) -> usize {
    1 + o.max_iterations * (o.max_damping_increases + 1)
}

#[test]
fn rosenbrock_converges_to_its_minimum() {
    let s = solve(&mut rosenbrock(), dvector![-1.2, 1.0], &Options::DEFAULT);
    assert_eq!(s.stop, Stop::Converged, "{s:?}");
    assert!(
        (&s.params - dvector![1.0, 1.0]).amax() < 1e-12,
        "{}",
        s.params
    );
    assert!(s.cost < 1e-24, "{}", s.cost);
    assert!(s.iterations < 100);
}

/// A circle through exact points, by a problem with its own parameter type and a numeric
/// Jacobian: centre and radius to rounding.
struct Circle {
    points: Vec<Vector2<f64>>,
    evaluations: usize,
}

impl Problem for Circle {
    /// (centre x, centre y, radius).
    type Params = [f64; 3];

    fn residuals(&mut self, p: &[f64; 3]) -> Option<DVector<f64>> {
        self.evaluations += 1;
        let c = Vector2::new(p[0], p[1]);
        Some(DVector::from_iterator(
            self.points.len(),
            self.points.iter().map(|q| (q - c).norm() - p[2]),
        ))
    }

    fn jacobian(&mut self, p: &[f64; 3]) -> Option<DMatrix<f64>> {
        central_difference(self, p, 3, 1e-7)
    }

    fn step(&mut self, p: &[f64; 3], d: &DVector<f64>) -> Option<[f64; 3]> {
        Some([p[0] + d[0], p[1] + d[1], p[2] + d[2]])
    }
}

#[test]
fn circle_fit_is_exact() {
    let (centre, radius) = (Vector2::new(1.5, -0.5), 2.0);
    let points = (0..7)
        .map(|k| {
            let a = 0.3 + 0.8 * f64::from(k);
            centre + Vector2::new(a.cos(), a.sin()) * radius
        })
        .collect();
    let mut circle = Circle {
        points,
        evaluations: 0,
    };
    let s = solve(&mut circle, [0.0, 0.0, 1.0], &Options::DEFAULT);
    assert!(s.stop.is_minimum(), "{s:?}");
    let [x, y, r] = s.params;
    assert!(
        (x - 1.5).abs() < 1e-12 && (y + 0.5).abs() < 1e-12 && (r - 2.0).abs() < 1e-12,
        "{:?}",
        s.params
    );
    assert!(s.cost < 1e-24);
    // Residuals: 1 + trials, plus 6 per Jacobian.
    assert!(circle.evaluations <= bound(&Options::DEFAULT) + 6 * s.iterations);
}

#[test]
fn central_difference_matches_the_analytic_jacobian() {
    let mut p = rosenbrock();
    let x = dvector![0.3, -0.7];
    let numeric = central_difference(&mut p, &x, 2, 1e-6).unwrap();
    assert!((numeric - rosenbrock_j(&x)).amax() < 1e-8);
}

#[test]
fn residual_turning_nan_stops_within_the_bound() {
    for max_damping_increases in [3, Options::DEFAULT.max_damping_increases] {
        let o = Options {
            max_damping_increases,
            ..Options::DEFAULT
        };
        let evaluations = Cell::new(0);
        let jacobians = Cell::new(0);
        // A convex bowl, so the first trial is surely accepted.
        let good = |x: &DVector<f64>| x - dvector![1.0, 2.0];
        let mut p = vector_problem(
            |x: &DVector<f64>| {
                evaluations.set(evaluations.get() + 1);
                // Good for the start and the first trial, NaN from then on.
                Some(if evaluations.get() <= 2 {
                    good(x)
                } else {
                    dvector![f64::NAN, 0.0]
                })
            },
            |_: &DVector<f64>| {
                jacobians.set(jacobians.get() + 1);
                Some(DMatrix::identity(2, 2))
            },
        );
        let start = dvector![-1.2, 1.0];
        let s = solve(&mut p, start.clone(), &o);
        assert_eq!(s.stop, Stop::NonFiniteResidual, "{s:?}");
        // One accepted step, then one iteration of refused NaN trials.
        assert_eq!(s.iterations, 2);
        assert!(evaluations.get() <= 2 + max_damping_increases + 1);
        assert!(evaluations.get() <= bound(&o));
        assert_eq!(jacobians.get(), 2);
        // The last good point, with its finite cost.
        assert!(s.cost.is_finite() && s.params.iter().all(|v| v.is_finite()));
        assert!(s.cost < good(&start).norm_squared());
    }
}

#[test]
fn non_finite_start_stops_at_once() {
    for bad in [f64::NAN, f64::INFINITY, 1e200] {
        let jacobians = Cell::new(0);
        let mut p = vector_problem(
            |_: &DVector<f64>| Some(dvector![bad, 1.0]),
            |_: &DVector<f64>| {
                jacobians.set(jacobians.get() + 1);
                Some(dmatrix![1.0; 0.0])
            },
        );
        let s = solve(&mut p, dvector![0.0], &Options::DEFAULT);
        assert_eq!(
            (s.stop, s.iterations, jacobians.get()),
            (Stop::NonFiniteResidual, 0, 0),
            "{bad}"
        );
        assert_eq!(s.params, dvector![0.0]);
    }
    // Undefined at the start.
    let mut p = vector_problem(
        |_: &DVector<f64>| None,
        |_: &DVector<f64>| Some(DMatrix::zeros(0, 1)),
    );
    let s = solve(&mut p, dvector![0.0], &Options::DEFAULT);
    assert_eq!(s.stop, Stop::NonFiniteResidual);
    assert!(s.cost.is_nan() && s.residuals.is_empty());
}

#[test]
fn non_finite_or_overflowing_jacobian_stops_at_once() {
    for j in [
        Some(dmatrix![f64::NAN, 1.0; 0.0, 1.0]),
        Some(dmatrix![1e200, 1.0; 0.0, 1.0]), // finite, but J'J overflows
        None,
    ] {
        let evaluations = Cell::new(0);
        let mut p = vector_problem(
            |x: &DVector<f64>| {
                evaluations.set(evaluations.get() + 1);
                Some(x - dvector![1.0, 2.0])
            },
            |_: &DVector<f64>| j.clone(),
        );
        let s = solve(&mut p, dvector![0.0, 0.0], &Options::DEFAULT);
        assert_eq!(s.stop, Stop::NonFiniteJacobian, "{j:?}");
        assert_eq!((s.iterations, evaluations.get()), (1, 1));
        assert_eq!(s.params, dvector![0.0, 0.0]);
    }
}

#[test]
fn parameter_the_residuals_ignore_stays_where_it_started() {
    // x₂ appears nowhere: a zero column, J'J singular without the floor.
    let evaluations = Cell::new(0);
    let mut p = vector_problem(
        |x: &DVector<f64>| {
            evaluations.set(evaluations.get() + 1);
            Some(dvector![
                x[0] - 1.0,
                x[1] + 2.0,
                (x[0] - x[1]).sin() - 3f64.sin()
            ])
        },
        |x: &DVector<f64>| {
            let c = (x[0] - x[1]).cos();
            Some(dmatrix![1.0, 0.0, 0.0; 0.0, 1.0, 0.0; c, -c, 0.0])
        },
    );
    let start = dvector![0.0, 0.0, 0.7];
    let s = solve(&mut p, start, &Options::DEFAULT);
    assert!(s.stop.is_minimum(), "{s:?}");
    assert_eq!(s.params[2], 0.7);
    assert!((s.params[0] - 1.0).abs() < 1e-10 && (s.params[1] + 2.0).abs() < 1e-10);
    assert!(evaluations.get() <= bound(&Options::DEFAULT));

    // Only x₀ + x₁ matters: singular J'J with no zero column.
    let mut p = vector_problem(
        |x: &DVector<f64>| Some(dvector![x[0] + x[1] - 3.0, 2.0 * (x[0] + x[1]) - 6.0]),
        |_: &DVector<f64>| Some(dmatrix![1.0, 1.0; 2.0, 2.0]),
    );
    let s = solve(&mut p, dvector![0.0, 0.0], &Options::DEFAULT);
    assert!(s.stop.is_minimum(), "{s:?}");
    assert!(
        (s.params[0] + s.params[1] - 3.0).abs() < 1e-10,
        "{}",
        s.params
    );

    // Nothing depends on anything: J = 0, a zero gradient.
    let mut p = vector_problem(
        |_: &DVector<f64>| Some(dvector![1.0, 2.0]),
        |_: &DVector<f64>| Some(DMatrix::zeros(2, 2)),
    );
    let s = solve(&mut p, dvector![0.5, -0.5], &Options::DEFAULT);
    assert_eq!((s.stop, s.iterations, s.cost), (Stop::Converged, 1, 5.0));
    assert_eq!(s.params, dvector![0.5, -0.5]);
}

#[test]
fn no_residuals_or_no_parameters() {
    let mut p = vector_problem(
        |_: &DVector<f64>| Some(DVector::zeros(0)),
        |_: &DVector<f64>| Some(DMatrix::zeros(0, 2)),
    );
    let s = solve(&mut p, dvector![0.25, 4.0], &Options::DEFAULT);
    assert_eq!((s.stop, s.iterations, s.cost), (Stop::Converged, 1, 0.0));
    assert_eq!(s.params, dvector![0.25, 4.0]);
    assert!(s.residuals.is_empty());

    let mut p = vector_problem(
        |_: &DVector<f64>| Some(dvector![1.0]),
        |_: &DVector<f64>| Some(DMatrix::zeros(1, 0)),
    );
    let s = solve(&mut p, DVector::zeros(0), &Options::DEFAULT);
    assert_eq!((s.stop, s.cost), (Stop::Converged, 1.0));
    // And the numeric Jacobian of a problem with no parameters.
    let j = central_difference(&mut rosenbrock(), &dvector![0.0, 0.0], 0, 1e-6);
    assert_eq!(j.map(|j| j.shape()), Some((2, 0)));
}

#[test]
fn damping_is_bounded_even_when_it_cannot_grow() {
    // The Jacobian points uphill, so every step is refused, and λ never grows (×1) nor
    // meets its cap: only the count of increases ends the iteration.
    let o = Options {
        increase: 1.0,
        lambda_max: f64::INFINITY,
        max_damping_increases: 10,
        ..Options::DEFAULT
    };
    let evaluations = Cell::new(0);
    let mut p = vector_problem(
        |x: &DVector<f64>| {
            evaluations.set(evaluations.get() + 1);
            Some(x.map(|v| v - 1.0))
        },
        |x: &DVector<f64>| Some(-DMatrix::identity(x.len(), x.len())),
    );
    let s = solve(&mut p, dvector![0.0, 0.0], &o);
    assert_eq!(s.stop, Stop::DampingExhausted);
    assert_eq!((s.iterations, evaluations.get()), (1, 1 + 11));
    assert_eq!(s.params, dvector![0.0, 0.0]);

    // A NaN λ (bad options) ends the same way instead of comparing false forever.
    let o = Options {
        increase: f64::NAN,
        ..Options::DEFAULT
    };
    let s = solve(&mut p, dvector![0.0, 0.0], &o);
    assert_eq!((s.stop, s.iterations), (Stop::DampingExhausted, 1));
}

#[test]
fn singular_system_stops_with_its_reason() {
    // A NaN damping makes every damped system unsolvable (the Cholesky factorisation
    // fails): the loop that used to raise λ forever on that now stops.
    let o = Options {
        initial_lambda: f64::NAN,
        ..Options::DEFAULT
    };
    let s = solve(&mut rosenbrock(), dvector![-1.2, 1.0], &o);
    assert_eq!((s.stop, s.iterations), (Stop::Singular, 1));
    assert_eq!(s.params, dvector![-1.2, 1.0]);
}

/// A problem whose every step leaves its domain.
struct Walled(usize);

impl Problem for Walled {
    type Params = f64;
    fn residuals(&mut self, x: &f64) -> Option<DVector<f64>> {
        self.0 += 1;
        Some(dvector![x - 5.0])
    }
    fn jacobian(&mut self, _: &f64) -> Option<DMatrix<f64>> {
        Some(dmatrix![1.0])
    }
    fn step(&mut self, _: &f64, _: &DVector<f64>) -> Option<f64> {
        None
    }
}

#[test]
fn steps_out_of_the_domain_are_refused() {
    let mut p = Walled(0);
    let s = solve(&mut p, 0.0, &Options::DEFAULT);
    assert_eq!(
        (s.stop, s.params, s.iterations),
        (Stop::DampingExhausted, 0.0, 1)
    );
    assert_eq!(p.0, 1);
}

#[test]
fn shape_mismatches_are_reported() {
    let mut p = vector_problem(
        |x: &DVector<f64>| Some(x.clone()),
        |_: &DVector<f64>| Some(DMatrix::identity(3, 2)),
    );
    assert_eq!(
        solve(&mut p, dvector![1.0, 1.0], &Options::DEFAULT).stop,
        Stop::ShapeMismatch
    );
    let calls = Cell::new(0);
    let mut p = vector_problem(
        |x: &DVector<f64>| {
            calls.set(calls.get() + 1);
            Some(if calls.get() == 1 {
                x.clone()
            } else {
                dvector![0.0]
            })
        },
        |_: &DVector<f64>| Some(DMatrix::identity(2, 2)),
    );
    assert_eq!(
        solve(&mut p, dvector![1.0, 1.0], &Options::DEFAULT).stop,
        Stop::ShapeMismatch
    );
}

#[test]
fn iterations_are_bounded() {
    let o = Options {
        max_iterations: 2,
        ..Options::DEFAULT
    };
    let s = solve(&mut rosenbrock(), dvector![-1.2, 1.0], &o);
    assert_eq!((s.stop, s.iterations), (Stop::MaxIterations, 2));
    let o = Options {
        max_iterations: 0,
        ..Options::DEFAULT
    };
    let s = solve(&mut rosenbrock(), dvector![-1.2, 1.0], &o);
    assert_eq!((s.stop, s.iterations), (Stop::MaxIterations, 0));
}

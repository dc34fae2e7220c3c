//! The project's one Levenberg–Marquardt: nonlinear least squares, min Σ rᵢ(x)², with a
//! damping loop that always ends.
//!
//! The head calibration (`hmctr-head-frames`) and the part modeler (`hmctr-parts`) each had
//! their own loop, and one of them raised the damping forever when `J'J` could not be
//! factored (a NaN, a zero column). Here every way out is bounded and named:
//!
//! * at most [`Options::max_iterations`] Jacobians, and per iteration at most
//!   [`Options::max_damping_increases`] increases of λ, which may not pass
//!   [`Options::lambda_max`]: at most `1 + max_iterations · (max_damping_increases + 1)`
//!   residual evaluations in all (plus what a numeric Jacobian makes);
//! * a non-finite residual, Jacobian, `J'J` or `J'r` stops the solve with a [`Stop`] that
//!   says so, never a panic;
//! * the damping is Marquardt's (each parameter by its own curvature, `diag(J'J)`, since
//!   metres and radians mix) plus a small floor ([`Options::diagonal_floor`]), so a
//!   parameter the residuals do not depend on (a zero column) still gives a solvable
//!   system, and stays where it started.
//!
//! Parameters need not be a vector: [`Problem::step`] applies a step to them, so a pose can
//! be stepped by a rotation vector about its current orientation (what the part modeler
//! does) instead of being flattened into Euler angles. [`vector_problem`] is the plain case:
//!
//! ```
//! use hmctr_least_squares::{solve, vector_problem, Options, Stop};
//! use nalgebra::{DMatrix, DVector};
//!
//! // Rosenbrock as residuals (x₀ − 1, 10·(x₁ − x₀²)): minimum at (1, 1).
//! let mut rosenbrock = vector_problem(
//!     |x: &DVector<f64>| Some(DVector::from_vec(vec![x[0] - 1.0, 10.0 * (x[1] - x[0] * x[0])])),
//!     |x: &DVector<f64>| Some(DMatrix::from_row_slice(2, 2, &[1.0, 0.0, -20.0 * x[0], 10.0])),
//! );
//! let s = solve(&mut rosenbrock, DVector::from_vec(vec![-1.2, 1.0]), &Options::DEFAULT);
//! assert_eq!(s.stop, Stop::Converged);
//! assert!((s.params[0] - 1.0).abs() < 1e-9 && (s.params[1] - 1.0).abs() < 1e-9);
//! ```

#![warn(missing_docs)]

use nalgebra::{DMatrix, DVector};

/// A least-squares problem: residuals, their Jacobian, and how a step moves the parameters.
///
/// Methods take `&mut self` so a problem can count or cache its evaluations.
pub trait Problem {
    /// A point of the parameter space (a `DVector<f64>`, a fixed-size vector, a pose…).
    type Params: Clone;

    /// The residuals at `x`, or `None` where the problem is undefined there (a trial step
    /// that lands there is refused like one that raises the cost). Their number must not
    /// depend on `x`.
    fn residuals(&mut self, x: &Self::Params) -> Option<DVector<f64>>;

    /// `∂r/∂step` at `x`: one row per residual, one column per step component. `None` if
    /// it cannot be evaluated (the solve stops: [`Stop::NonFiniteJacobian`]).
    fn jacobian(&mut self, x: &Self::Params) -> Option<DMatrix<f64>>;

    /// `x` moved by `delta` (as many components as the Jacobian has columns), or `None`
    /// outside the problem's domain (the step is refused).
    fn step(&mut self, x: &Self::Params, delta: &DVector<f64>) -> Option<Self::Params>;
}

/// A problem over plain `DVector<f64>` parameters, stepped by addition, from two closures.
pub struct VectorProblem<R, J> {
    residuals: R,
    jacobian: J,
}

/// A [`Problem`] from a residual closure and a Jacobian closure over `DVector<f64>`.
pub fn vector_problem<R, J>(residuals: R, jacobian: J) -> VectorProblem<R, J>
where
    R: FnMut(&DVector<f64>) -> Option<DVector<f64>>,
    J: FnMut(&DVector<f64>) -> Option<DMatrix<f64>>,
{
    VectorProblem {
        residuals,
        jacobian,
    }
}

impl<R, J> Problem for VectorProblem<R, J>
where
    R: FnMut(&DVector<f64>) -> Option<DVector<f64>>,
    J: FnMut(&DVector<f64>) -> Option<DMatrix<f64>>,
{
    type Params = DVector<f64>;

    fn residuals(&mut self, x: &DVector<f64>) -> Option<DVector<f64>> {
        (self.residuals)(x)
    }

    fn jacobian(&mut self, x: &DVector<f64>) -> Option<DMatrix<f64>> {
        (self.jacobian)(x)
    }

    fn step(&mut self, x: &DVector<f64>, delta: &DVector<f64>) -> Option<DVector<f64>> {
        (x.len() == delta.len()).then(|| x + delta)
    }
}

/// The Jacobian by central differences, `(r(x ⊕ h·eₖ) − r(x ⊕ −h·eₖ)) / 2h` for each of
/// the `n` step components, through [`Problem::step`]; for a problem's
/// [`Problem::jacobian`]. `None` if a residual cannot be evaluated or the residual count
/// changes.
pub fn central_difference<P: Problem + ?Sized>(
    problem: &mut P,
    x: &P::Params,
    n: usize,
    h: f64,
) -> Option<DMatrix<f64>> {
    let mut j: Option<DMatrix<f64>> = None;
    let mut delta = DVector::zeros(n);
    for k in 0..n {
        delta[k] = h;
        let plus = problem
            .step(x, &delta)
            .and_then(|p| problem.residuals(&p))?;
        delta[k] = -h;
        let minus = problem
            .step(x, &delta)
            .and_then(|p| problem.residuals(&p))?;
        delta[k] = 0.0;
        let j = j.get_or_insert_with(|| DMatrix::zeros(plus.len(), n));
        if plus.len() != j.nrows() || minus.len() != j.nrows() {
            return None;
        }
        j.set_column(k, &((plus - minus) / (2.0 * h)));
    }
    // No step components: an empty Jacobian with as many rows as residuals.
    match j {
        Some(j) => Some(j),
        None => Some(DMatrix::zeros(problem.residuals(x)?.len(), 0)),
    }
}

/// Tolerances and bounds. [`Options::DEFAULT`] is the head calibration's setting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Most iterations (Jacobian evaluations).
    pub max_iterations: usize,
    /// Most increases of λ within one iteration before giving up on it.
    pub max_damping_increases: usize,
    /// λ at the start.
    pub initial_lambda: f64,
    /// λ is not lowered below this after a successful step.
    pub lambda_min: f64,
    /// A λ above this is not tried: the solve stops ([`Stop::DampingExhausted`]).
    pub lambda_max: f64,
    /// λ is multiplied by this after a refused step.
    pub increase: f64,
    /// λ is divided by this after an accepted step.
    pub decrease: f64,
    /// Converged when an accepted step's largest component (absolute) is below this.
    pub step_tolerance: f64,
    /// Converged when an accepted step lowers the cost by less than this fraction of it;
    /// 0 turns the test off.
    pub cost_tolerance: f64,
    /// Damping floor, as a fraction of the largest `diag(J'J)` (itself at least `1e-12`):
    /// what keeps a zero column solvable.
    pub diagonal_floor: f64,
}

impl Options {
    /// 100 iterations, λ from 1e-3 within [1e-12, 1e10], ×4 on refusal (at most 64 times
    /// per iteration), ÷3 on success; converged at a step below 1e-12 (every component) or
    /// a relative gain below 1e-14; floor 1e-9.
    pub const DEFAULT: Options = Options {
        max_iterations: 100,
        max_damping_increases: 64,
        initial_lambda: 1e-3,
        lambda_min: 1e-12,
        lambda_max: 1e10,
        increase: 4.0,
        decrease: 3.0,
        step_tolerance: 1e-12,
        cost_tolerance: 1e-14,
        diagonal_floor: 1e-9,
    };
}

impl Default for Options {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why [`solve`] stopped. The parameters it returns are the best it found in every case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// A step below [`Options::step_tolerance`], a gain below [`Options::cost_tolerance`],
    /// or a zero gradient (also: no residuals, no parameters).
    Converged,
    /// [`Options::max_iterations`] ran out.
    MaxIterations,
    /// No damped step lowered the cost (or stayed in the problem's domain) within the
    /// bounds on λ: at a minimum to rounding, usually.
    DampingExhausted,
    /// The residuals (or their sum of squares) at the start are not finite or undefined,
    /// or the most damped trial step of an iteration still gave non-finite residuals.
    NonFiniteResidual,
    /// The Jacobian (or `J'J`, `J'r` from it) is not finite, or could not be evaluated.
    NonFiniteJacobian,
    /// The damped system `J'J + λ·(diag(J'J) + floor)` could not be solved at any λ tried.
    Singular,
    /// The problem broke its contract: the Jacobian's rows or a trial's residual count
    /// differ from the residuals'.
    ShapeMismatch,
}

impl Stop {
    /// Converged or damping exhausted: the returned parameters are a minimum as far as
    /// this solver can tell.
    pub fn is_minimum(self) -> bool {
        matches!(self, Stop::Converged | Stop::DampingExhausted)
    }
}

/// What [`solve`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution<X> {
    /// The best parameters found (the start if no step was accepted).
    pub params: X,
    /// The residuals there; empty if they could not be evaluated at the start.
    pub residuals: DVector<f64>,
    /// Their sum of squares (NaN if they could not be evaluated).
    pub cost: f64,
    /// Iterations begun (Jacobians requested).
    pub iterations: usize,
    /// Why it stopped.
    pub stop: Stop,
}

/// Why one damped trial step was refused.
#[derive(Clone, Copy)]
enum Refusal {
    NotLower,
    OutOfDomain,
    NonFinite,
    Singular,
}

impl Refusal {
    /// The stop reason when the damping runs out on this refusal.
    fn stop(self) -> Stop {
        match self {
            Refusal::NotLower | Refusal::OutOfDomain => Stop::DampingExhausted,
            Refusal::NonFinite => Stop::NonFiniteResidual,
            Refusal::Singular => Stop::Singular,
        }
    }
}

fn finite_vector(v: &DVector<f64>) -> bool {
    v.iter().all(|e| e.is_finite())
}

/// Minimises the sum of squared residuals of `problem` from `start` by Levenberg–Marquardt.
///
/// Each iteration takes the Jacobian `J` at the current point and tries steps solving
/// `(J'J + λ·(diag(J'J) + floor))·δ = −J'r`, raising λ until one lowers the cost (then λ
/// falls for the next iteration) or the bounds in `options` are reached. Never panics
/// on a well-behaved `problem`, and ends within the bounds described in the crate docs.
pub fn solve<P: Problem>(
    problem: &mut P,
    start: P::Params,
    options: &Options,
) -> Solution<P::Params> {
    let mut x = start;
    let mut iterations = 0;
    let (mut r, mut cost) = match problem.residuals(&x) {
        Some(r) => {
            let c = r.norm_squared();
            (r, c)
        }
        None => (DVector::zeros(0), f64::NAN),
    };
    let done = |x, r, cost, iterations, stop| Solution {
        params: x,
        residuals: r,
        cost,
        iterations,
        stop,
    };
    if !(cost.is_finite() && finite_vector(&r)) {
        return done(x, r, cost, iterations, Stop::NonFiniteResidual);
    }
    let mut lambda = options.initial_lambda;
    loop {
        if iterations >= options.max_iterations {
            return done(x, r, cost, iterations, Stop::MaxIterations);
        }
        iterations += 1;
        let Some(j) = problem.jacobian(&x) else {
            return done(x, r, cost, iterations, Stop::NonFiniteJacobian);
        };
        if j.nrows() != r.len() {
            return done(x, r, cost, iterations, Stop::ShapeMismatch);
        }
        let jtj = j.tr_mul(&j);
        let g = j.tr_mul(&r);
        if !(jtj.iter().all(|v| v.is_finite()) && finite_vector(&g)) {
            return done(x, r, cost, iterations, Stop::NonFiniteJacobian);
        }
        if g.iter().all(|&v| v == 0.0) {
            // A stationary point: every step is zero.
            return done(x, r, cost, iterations, Stop::Converged);
        }
        let n = jtj.nrows();
        let scale = jtj.diagonal().iter().copied().fold(1e-12, f64::max);
        let floor = options.diagonal_floor * scale;
        let mut increases = 0;
        loop {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += lambda * (jtj[(k, k)] + floor);
            }
            let refusal = match a.cholesky().map(|c| c.solve(&-&g)) {
                Some(delta) if finite_vector(&delta) => match problem.step(&x, &delta) {
                    None => Refusal::OutOfDomain,
                    Some(candidate) => match problem.residuals(&candidate) {
                        None => Refusal::OutOfDomain,
                        Some(r_new) if r_new.len() != r.len() => {
                            return done(x, r, cost, iterations, Stop::ShapeMismatch);
                        }
                        Some(r_new) => {
                            let c_new = r_new.norm_squared();
                            if !(c_new.is_finite() && finite_vector(&r_new)) {
                                Refusal::NonFinite
                            } else if c_new < cost {
                                let small_step = delta.amax() < options.step_tolerance;
                                let small_gain = cost - c_new < options.cost_tolerance * cost;
                                (x, r, cost) = (candidate, r_new, c_new);
                                lambda = (lambda / options.decrease).max(options.lambda_min);
                                if small_step || small_gain {
                                    return done(x, r, cost, iterations, Stop::Converged);
                                }
                                break;
                            } else {
                                Refusal::NotLower
                            }
                        }
                    },
                },
                _ => Refusal::Singular,
            };
            // Refused: more damping (a shorter, more gradient-like step), within bounds.
            if increases >= options.max_damping_increases {
                return done(x, r, cost, iterations, refusal.stop());
            }
            increases += 1;
            lambda *= options.increase;
            // A NaN λ (from bad options) counts as past the cap.
            if lambda.is_nan() || lambda > options.lambda_max {
                return done(x, r, cost, iterations, refusal.stop());
            }
        }
    }
}

//! Pieces shared by the LMPC and the NMPC: references, constraint sets, statistics.

use crate::Error;
use control_core::Polytope;
use nalgebra::{SMatrix, SVector};
use std::time::Duration;

/// A state and input reference over a horizon of N: x_ref_0..x_ref_N and u_ref_0..u_ref_{N-1}.
///
/// # Example: a time-varying reference
/// A double integrator following a ramp p(t) = 0.5 t (velocity 0.5): stage i of the solve
/// at sample k gets the ramp's value at t = (k + i) Ts, and the input reference is the
/// feed-forward (0 here: a ramp needs no acceleration). Refill it every sample.
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
/// use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference, SolveStatus};
/// use nalgebra::{Vector1, Vector2};
/// struct DoubleIntegrator;
/// impl ContinuousDynamics<2, 1> for DoubleIntegrator {
///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
///         Ok(Vector2::new(x[1], u[0]))
///     }
/// }
/// impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
/// let (ts, n) = (0.1, 20);
/// let mut nmpc = Nmpc::new(
///     Rk4::new(DoubleIntegrator, ts, 1)?,
///     NmpcSettings { horizon: n, ..Default::default() },
///     NmpcConstraints { input: Some(Polytope::symmetric_box(&Vector1::new(2.0))?), state_box: None, terminal: None },
/// )?;
/// let ramp = |t: f64| Vector2::new(0.5 * t, 0.5);
/// let mut reference = Reference::constant(Vector2::zeros(), Vector1::zeros(), n);
/// let mut x = Vector2::zeros();
/// for k in 0..60 {
///     for (i, xr) in reference.x.iter_mut().enumerate() {
///         *xr = ramp((k + i) as f64 * ts);
///     }
///     let info = nmpc.solve(&x, k, &reference)?;
///     assert_eq!(info.status, SolveStatus::Converged);
///     let u = nmpc.predicted_inputs()[0];
///     x = Vector2::new(x[0] + ts * x[1] + 0.5 * ts * ts * u[0], x[1] + ts * u[0]); // the plant
/// }
/// assert!((x[0] - ramp(6.0)[0]).abs() < 0.05 && (x[1] - 0.5).abs() < 0.05); // on the ramp
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Reference<const NX: usize, const NU: usize> {
    /// State reference, N + 1 entries.
    pub x: Vec<SVector<f64, NX>>,
    /// Input reference, N entries.
    pub u: Vec<SVector<f64, NU>>,
}

impl<const NX: usize, const NU: usize> Reference<NX, NU> {
    /// A constant reference over horizon `n`.
    ///
    /// ```
    /// use mpc_core::Reference;
    /// use nalgebra::{Vector1, Vector2};
    /// // Hold position 1 at rest with no input, over a horizon of 10.
    /// let r = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 10);
    /// assert_eq!((r.x.len(), r.u.len()), (11, 10)); // x_0..x_N, u_0..u_{N-1}
    /// assert!(r.validate(10).is_ok());
    /// ```
    pub fn constant(x: SVector<f64, NX>, u: SVector<f64, NU>, n: usize) -> Self {
        Self {
            x: vec![x; n + 1],
            u: vec![u; n],
        }
    }

    /// Checks lengths against horizon `n` and finiteness.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] or [`Error::Core`] (non-finite).
    ///
    /// ```
    /// use mpc_core::Reference;
    /// use nalgebra::{Vector1, Vector2};
    /// let mut r = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 10);
    /// assert!(r.validate(12).is_err());              // built for another horizon
    /// r.x[3][0] = f64::NAN;
    /// assert!(r.validate(10).is_err());              // a NaN is refused, not solved on
    /// ```
    pub fn validate(&self, n: usize) -> Result<(), Error> {
        if self.x.len() != n + 1 {
            return Err(Error::DimensionMismatch {
                what: "state reference (horizon + 1 entries)",
                expected: n + 1,
                got: self.x.len(),
            });
        }
        if self.u.len() != n {
            return Err(Error::DimensionMismatch {
                what: "input reference (horizon entries)",
                expected: n,
                got: self.u.len(),
            });
        }
        for x in &self.x {
            control_core::check_finite("state reference", x.as_slice())?;
        }
        for u in &self.u {
            control_core::check_finite("input reference", u.as_slice())?;
        }
        Ok(())
    }
}

impl<const NX: usize, const NU: usize> control_core::Signal for Reference<NX, NU> {
    /// The reference state at the current sample (x_ref,0).
    fn signal(&self) -> &[f64] {
        self.x.first().map_or(&[], |x| x.as_slice())
    }
}

/// A box lo <= x <= up on some state components (infinite bounds mean "none").
///
/// ```
/// use mpc_core::StateBox;
/// use nalgebra::Vector3;
/// // Depth between 0 and 50 m, the other components free.
/// let inf = f64::INFINITY;
/// let b = StateBox {
///     lower: Vector3::new(-inf, -inf, 0.0),
///     upper: Vector3::new(inf, inf, 50.0),
/// };
/// b.validate()?;
/// assert_eq!(b.mask(), [false, false, true]);
/// assert_eq!(b.violation(&Vector3::new(1e6, 0.0, 52.5)), 2.5);
/// assert_eq!(b.violation(&Vector3::new(0.0, 0.0, 10.0)), 0.0);
/// # Ok::<(), mpc_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateBox<const NX: usize> {
    /// Lower bounds (-inf = none).
    pub lower: SVector<f64, NX>,
    /// Upper bounds (+inf = none).
    pub upper: SVector<f64, NX>,
}

impl<const NX: usize> StateBox<NX> {
    /// Which components are bounded on either side.
    pub fn mask(&self) -> [bool; NX] {
        core::array::from_fn(|i| self.lower[i].is_finite() || self.upper[i].is_finite())
    }

    /// Checks the box: no NaN, lower <= upper.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the first bad component.
    pub fn validate(&self) -> Result<(), Error> {
        for i in 0..NX {
            let (lo, up) = (self.lower[i], self.upper[i]);
            if lo.is_nan()
                || up.is_nan()
                || lo > up
                || lo == f64::INFINITY
                || up == f64::NEG_INFINITY
            {
                return Err(Error::InvalidSetting {
                    name: "state box bound",
                    value: if lo.is_nan() || lo > up { lo } else { up },
                    reason: "needs lower <= upper, no NaN",
                });
            }
        }
        Ok(())
    }

    /// Largest violation by x (0 inside).
    pub fn violation(&self, x: &SVector<f64, NX>) -> f64 {
        (0..NX)
            .map(|i| (x[i] - self.upper[i]).max(self.lower[i] - x[i]))
            .fold(0.0, f64::max)
    }
}

/// The terminal ellipsoid (x_N - x_ref,N)^T P (x_N - x_ref,N) <= alpha.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerminalConstraint<const NX: usize> {
    /// Shape matrix P (symmetric positive definite).
    pub p: SMatrix<f64, NX, NX>,
    /// Level alpha > 0.
    pub alpha: f64,
}

/// Why a solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SolveStatus {
    /// Converged to the requested tolerances.
    Converged,
    /// One SQP iteration by design (real-time-iteration mode), its QP solved.
    RealTimeIteration,
    /// Iteration limit reached; the best iterate is returned.
    MaxIterations,
    /// Time budget exhausted; the best iterate is returned.
    TimeLimit,
    /// The QP subproblem stopped early (its own iteration or time limit, or a stall); its
    /// last finite iterate is used. Reported both for an SQP that otherwise converged and
    /// for a real-time iteration whose single QP did not finish.
    QpNotConverged,
}

/// Statistics of one MPC solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInfo {
    /// Why the solve stopped.
    pub status: SolveStatus,
    /// SQP iterations (1 for the LMPC).
    pub sqp_iterations: usize,
    /// Interior-point iterations summed over all QPs.
    pub qp_iterations: u32,
    /// Objective value of the returned trajectory.
    pub cost: f64,
    /// Largest constraint violation of the returned trajectory (dynamics defects included).
    pub constraint_violation: f64,
    /// Stationarity residual at the last linearisation point (||H dz||_inf, see the NMPC docs).
    pub kkt_residual: f64,
    /// Wall-clock time of the whole solve.
    pub time: Duration,
}

pub(crate) fn check_input_polytope<const NU: usize>(p: &Polytope<NU>) -> Result<(), Error> {
    for (a, h) in p.faces() {
        control_core::check_finite("input polytope normal", a.as_slice())?;
        control_core::check_finite("input polytope bound", &[h])?;
    }
    Ok(())
}

/// Largest horizon an MPC accepts: every stage allocates its QP data in `new`, so a
/// horizon beyond this is a typo (or hostile input) rather than a design, and is refused
/// before anything is allocated.
pub const MAX_HORIZON: usize = 100_000;

pub(crate) fn check_horizon(n: usize) -> Result<(), Error> {
    if n == 0 || n > MAX_HORIZON {
        return Err(Error::InvalidSetting {
            name: "horizon",
            value: n as f64,
            reason: "must be at least 1 and at most MAX_HORIZON = 100000",
        });
    }
    Ok(())
}

/// A constraint family of the MPC problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConstraintFamily {
    /// The input polytope H u_k <= h (face `index`).
    InputPolytope,
    /// The state box lo <= x_k <= up (state component `index`).
    StateBox,
    /// The rate limit |u_k - u_{k-1}| <= d (input component `index`).
    RateLimit,
    /// The terminal set (x_N - x_ref)^T P (x_N - x_ref) <= alpha.
    TerminalSet,
}

impl core::fmt::Display for ConstraintFamily {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::InputPolytope => "input polytope",
            Self::StateBox => "state box",
            Self::RateLimit => "rate limit",
            Self::TerminalSet => "terminal set",
        })
    }
}

/// Which constraint made a problem infeasible, where, and by how much: what
/// [`crate::Error::InfeasibleConstraint`] reports.
///
/// Found by relaxation: the state box is softened (least total violation), then the
/// terminal set and the rate limits are dropped in turn, until the problem solves; the
/// family whose relaxation made it solvable is the cause, and the entry reported is the
/// one violated most at the relaxed solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstraintViolation {
    /// The family.
    pub family: ConstraintFamily,
    /// Stage: the predicted state x_k (state box, terminal: k = N) or input u_k.
    pub stage: usize,
    /// Entry within the family: the state component (state box), the input component
    /// (rate limit), the face (input polytope), 0 (terminal set).
    pub index: usize,
    /// The constrained quantity at the relaxed solution (`x_k[i]`; `|u_k - u_{k-1}|_i`;
    /// e^T P e), when one is known.
    pub value: Option<f64>,
    /// The bound it should respect (the violated side of the box; d_i; alpha).
    pub bound: Option<f64>,
}

impl core::fmt::Display for ConstraintViolation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let what = match self.family {
            ConstraintFamily::InputPolytope => format!("face {}", self.index),
            ConstraintFamily::StateBox => format!("component {}", self.index),
            ConstraintFamily::RateLimit => format!("input {}", self.index),
            ConstraintFamily::TerminalSet => "e^T P e".to_string(),
        };
        match (self.value, self.bound) {
            (Some(v), Some(b)) => write!(
                f,
                "{} {what} at stage {}: value {v:.6} vs bound {b:.6}",
                self.family, self.stage
            ),
            _ => write!(
                f,
                "{}: no input satisfies it (the set is empty, or no point of it is \
                 compatible with the other constraints)",
                self.family
            ),
        }
    }
}

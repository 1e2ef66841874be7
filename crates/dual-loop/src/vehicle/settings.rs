//! Settings of the vehicle dual loop: one source for every coupled parameter.

use crate::Error;
use event_trigger::EventSettings;
use mpc_core::{QpBackend, SqpMode, TerminalLevel};
use nalgebra::SVector;

/// Everything the dual loop needs besides the vehicle and its thrusters: the sample time
/// and the settings of the three layers (outer LMPC, inner NMPC with its terminal
/// ingredients, trigger). Vectors have one entry per DOF in the vehicle's order (Fossen's:
/// positions or linear velocities first, then angles or rates, yaw last).
///
/// `Default` is the paper's configuration for any number of DOFs: the paper's scalar
/// weights on every DOF and its limits on the linear (first three) and angular DOFs; for
/// N = 5 it is exactly the configuration of docs/reproduction.md (Sec. 3 of the paper and
/// the values the paper leaves open).
///
/// Each parameter exists here once: the NMPC's weights are those the terminal set was
/// synthesised with (the set carries them, see [`mpc_core::TerminalSet::q`]), and the
/// trigger threshold is `sigma` only.
#[derive(Debug, Clone, PartialEq)]
pub struct DualLoopSettings<const N: usize> {
    /// Controller sample time Ts, s. Default 0.5 (the paper).
    pub sample_time: f64,
    /// Outer LMPC horizon. Default 10 (the paper leaves it open).
    pub outer_horizon: usize,
    /// Diagonal of the outer pose weight Q_o. Default 10 on every DOF (open in the paper).
    pub pose_weight: SVector<f64, N>,
    /// Diagonal of the outer increment weight R_o. Default 1 (open in the paper).
    pub increment_weight: SVector<f64, N>,
    /// |dnu_i| <= increment_limit_i per sample (also the DNN's output clip). Default 0.2
    /// m/s on the linear DOFs and 0.1 rad/s on the angular ones (open in the paper; a
    /// tighter 0.1 m/s cannot hold the paper's current scenario).
    pub increment_limit: SVector<f64, N>,
    /// |nu_i| <= velocity_limit_i over the outer horizon. Default 0.6 m/s linear, 0.2
    /// rad/s angular (open in the paper).
    pub velocity_limit: SVector<f64, N>,
    /// `Some(rho)` makes the outer velocity limits soft (exact L1 penalty rho per unit of
    /// violation, see `mpc_core::LmpcConstraints::state_box_penalty`): a measured velocity
    /// beyond a limit (a current, a push) then gives the least-violation plan instead of
    /// an infeasible outer loop. Default `None` (hard limits, the paper's reading; the
    /// soft box is solved by clarabel, several times slower than the Riccati method).
    pub velocity_limit_penalty: Option<f64>,
    /// Inner NMPC horizon N_p = N_c. Default 5 (the paper).
    pub inner_horizon: usize,
    /// How many SQP iterations the inner NMPC runs per solve: to convergence
    /// ([`SqpMode::Full`], the default) or one Gauss-Newton step warm-started from the
    /// shifted previous plan ([`SqpMode::RealTimeIteration`]; docs/performance.md compares
    /// the two in closed loop).
    pub inner_mode: SqpMode,
    /// Diagonal of the inner velocity-error weight Q. Default 300 (the paper).
    pub velocity_weight: SVector<f64, N>,
    /// Diagonal of the inner force weight R (on dtau = tau - tau_ff). Default 0.01 (the
    /// paper, on tau; docs/reproduction.md explains the dtau reading).
    pub force_weight: SVector<f64, N>,
    /// Directions sampled by the terminal set's nonlinear decrease check. Default 100 (our
    /// choice: the verified level is stable to three digits from about 50).
    pub terminal_directions: usize,
    /// Whether the terminal set { e^T P e <= alpha } is imposed (the penalty P always is),
    /// and at which level. Default `Some(Verified)` (Theorem 1 with the level checked on
    /// the nonlinear model).
    pub terminal_constraint: Option<TerminalLevel>,
    /// Velocity-deviation trigger threshold sigma on ||(u, v, w) - (u_d, v_d, w_d)||, m/s
    /// (eq. 35-36). Default 0.01 (the paper).
    pub sigma: f64,
    /// Hold policy and limits of the event-triggered inner loop. Default: hold the last
    /// output, no maximum inter-event time, history recorded.
    pub events: EventSettings,
    /// QP backend of both MPC layers. Default [`QpBackend::Auto`] (the Riccati interior
    /// point, clarabel where it cannot answer).
    pub backend: QpBackend,
}

impl<const N: usize> Default for DualLoopSettings<N> {
    fn default() -> Self {
        let linear_angular =
            |lin: f64, ang: f64| SVector::from_fn(|i, _| if i < 3 { lin } else { ang });
        Self {
            sample_time: 0.5,
            outer_horizon: 10,
            pose_weight: SVector::repeat(10.0),
            increment_weight: SVector::repeat(1.0),
            increment_limit: linear_angular(0.2, 0.1),
            velocity_limit: linear_angular(0.6, 0.2),
            velocity_limit_penalty: None,
            inner_horizon: 5,
            inner_mode: SqpMode::Full,
            velocity_weight: SVector::repeat(300.0),
            force_weight: SVector::repeat(0.01),
            terminal_directions: 100,
            terminal_constraint: Some(TerminalLevel::Verified),
            sigma: 0.01,
            events: EventSettings::default(),
            backend: QpBackend::Auto,
        }
    }
}

/// Largest horizon accepted: the OCPs allocate per stage, and a horizon beyond this is a
/// typo rather than a design (the paper uses 5 and 10).
pub const MAX_HORIZON: usize = 1000;
/// Largest number of terminal-check directions accepted.
pub const MAX_TERMINAL_DIRECTIONS: usize = 100_000;
/// Plausible range of a velocity bound (limits, increment limits, sigma), m/s or rad/s.
/// An underwater vehicle moves at a few m/s; a limit of 1e308 is "no limit" written as a
/// number and 1e-300 is "no motion", and both make the QPs' scaling meaningless (a run with
/// them solved once in 40 samples and exited 0 metres off the path). Use `None` /
/// remove the constraint rather than such values.
pub const PLAUSIBLE_SPEED: (f64, f64) = (1e-6, 100.0);
/// Plausible range of a weight entry (Q_o, R_o, Q, R). Only ratios matter to the optimum;
/// entries outside this range lose the ratios to rounding in the QPs (the paper's span
/// 300 / 0.01 is 3e4).
pub const PLAUSIBLE_WEIGHT: (f64, f64) = (1e-9, 1e9);
/// Plausible range of the sample time, s.
pub const PLAUSIBLE_SAMPLE_TIME: (f64, f64) = (1e-4, 1e3);

impl<const N: usize> DualLoopSettings<N> {
    /// The paper's settings (the same as `Default`).
    pub fn paper() -> Self {
        Self::default()
    }

    /// Checks the settings: sample time finite and > 0; horizons in 1..=[`MAX_HORIZON`];
    /// terminal directions in 1..=[`MAX_TERMINAL_DIRECTIONS`]; weights and limits finite
    /// and > 0; sigma finite and >= 0; valid event settings; and the plausibility bounds
    /// [`PLAUSIBLE_SAMPLE_TIME`], [`PLAUSIBLE_SPEED`] (limits, increment limits, sigma at
    /// most) and [`PLAUSIBLE_WEIGHT`].
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the field, or the event settings' error.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, value, reason| {
            Err(Error::InvalidSetting {
                field,
                value,
                reason,
            })
        };
        if !(self.sample_time.is_finite() && self.sample_time > 0.0) {
            return bad("sample_time", self.sample_time, "must be finite and > 0");
        }
        let in_range = |x: f64, (lo, hi): (f64, f64)| x >= lo && x <= hi;
        if !in_range(self.sample_time, PLAUSIBLE_SAMPLE_TIME) {
            return bad(
                "sample_time",
                self.sample_time,
                "outside the plausible range PLAUSIBLE_SAMPLE_TIME = [1e-4, 1e3] s",
            );
        }
        for (field, h, max) in [
            ("outer_horizon", self.outer_horizon, MAX_HORIZON),
            ("inner_horizon", self.inner_horizon, MAX_HORIZON),
            (
                "terminal_directions",
                self.terminal_directions,
                MAX_TERMINAL_DIRECTIONS,
            ),
        ] {
            if h == 0 || h > max {
                return bad(
                    field,
                    h as f64,
                    "must be at least 1 and at most its MAX_ bound",
                );
            }
        }
        for (field, v) in [
            ("pose_weight", &self.pose_weight),
            ("increment_weight", &self.increment_weight),
            ("increment_limit", &self.increment_limit),
            ("velocity_limit", &self.velocity_limit),
            ("velocity_weight", &self.velocity_weight),
            ("force_weight", &self.force_weight),
        ] {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
                return bad(field, *x, "every entry must be finite and > 0");
            }
        }
        for (field, v) in [
            ("increment_limit", &self.increment_limit),
            ("velocity_limit", &self.velocity_limit),
        ] {
            if let Some(x) = v.iter().find(|x| !in_range(**x, PLAUSIBLE_SPEED)) {
                return bad(
                    field,
                    *x,
                    "outside the plausible range PLAUSIBLE_SPEED = [1e-6, 100] m/s or rad/s",
                );
            }
        }
        for (field, v) in [
            ("pose_weight", &self.pose_weight),
            ("increment_weight", &self.increment_weight),
            ("velocity_weight", &self.velocity_weight),
            ("force_weight", &self.force_weight),
        ] {
            if let Some(x) = v.iter().find(|x| !in_range(**x, PLAUSIBLE_WEIGHT)) {
                return bad(
                    field,
                    *x,
                    "outside the plausible range PLAUSIBLE_WEIGHT = [1e-9, 1e9]",
                );
            }
        }
        if let Some(rho) = self.velocity_limit_penalty
            && !(rho.is_finite() && rho > 0.0)
        {
            return bad(
                "velocity_limit_penalty",
                rho,
                "must be finite and > 0 (None: hard limits)",
            );
        }
        if !(self.sigma.is_finite() && self.sigma >= 0.0) {
            return bad("sigma", self.sigma, "must be finite and >= 0");
        }
        if self.sigma > PLAUSIBLE_SPEED.1 {
            return bad(
                "sigma",
                self.sigma,
                "beyond the plausible 100 m/s: the trigger would never fire (use a \
                 time-triggered loop instead)",
            );
        }
        self.events.validate()?;
        Ok(())
    }
}

//! Settings of the vehicle dual loop: one source for every coupled parameter.

use crate::Error;
use control_core::DofSet;
use event_trigger::EventSettings;
use mpc_core::{QpBackend, SqpMode, TerminalLevel, WarmStartFeedback};
use nalgebra::SVector;
use rov_alloc::ThrusterLayout;
use rov_model::FossenModel;

/// Everything the dual loop needs besides the vehicle and its thrusters: the sample time
/// and the settings of the three layers (outer LMPC, inner NMPC with its terminal
/// ingredients, trigger). Vectors have one entry per DOF in the vehicle's order (its
/// [`control_core::DofSet`]: translations first, then rotations).
///
/// `Default` is the paper's configuration (a 4-tonne ROV with kilonewton thrusters): the
/// paper's scalar weights on every DOF and its limits on the translations and rotations of
/// Fossen's conventional DOF set for N (see [`DualLoopSettings::paper_for`]); for N = 5 it
/// is exactly the configuration of docs/reproduction.md (Sec. 3 of the paper and the
/// values the paper leaves open). For another vehicle start from
/// [`DualLoopSettings::for_vehicle`], which derives weights and limits from the vehicle,
/// its thrusters and the sample time.
///
/// Each parameter exists here once: the NMPC's weights are those the terminal set was
/// synthesised with (the set carries them, see [`mpc_core::TerminalSet::q`]), and the
/// trigger threshold is `sigma` only.
///
/// Which loop each acts on: `outer_horizon`, `pose_weight`, `increment_weight` and
/// `velocity_limit_penalty` shape the outer LMPC's problem, and reach the DNN outer loop
/// only through its training (the LMPC is its teacher: a network trained under other
/// weights does not change with them); `teacher_velocity_limit_penalty` acts on the
/// training only; `increment_limit` and `velocity_limit` bound both
/// outer loops (the DNN's output is clipped to them); the inner settings act on every inner
/// loop; `sigma`, `trigger_on_rates` and `events` on the event-triggered ones (`enmpc_loop`,
/// not `nmpc_loop`, which solves every sample by construction).
///
/// ```
/// use dual_loop::DualLoopSettings;
/// use event_trigger::HoldPolicy;
/// // The paper's settings with the dtau hold and a tighter trigger.
/// let mut settings = DualLoopSettings::<5>::paper();
/// settings.events.hold = HoldPolicy::HoldDecision;
/// settings.sigma = 0.005;
/// assert!(settings.validate().is_ok());
/// ```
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
    /// The DAgger teacher's soft velocity box: where the teacher (the outer LMPC under
    /// these settings, hard limits) is infeasible at a state a student drove to (beyond a
    /// velocity limit), or its QP does not converge there, the label comes from the same
    /// LMPC with the limits soft at this exact L1 penalty (the least-violation plan: back
    /// inside the box as fast as the increment limits allow), counted in
    /// [`crate::training::DataRound::relaxed_labels`]. Only in the DAgger rounds: beyond
    /// the limits in the imitation round the teacher drove there itself, which stays a
    /// teacher failure. Acts only on training ([`crate::training::generate_dataset`] and
    /// what builds on it); the deployed loops are unchanged. `None`: no label there (a
    /// teacher failure).
    /// Default `Some(1e3)` (our choice, docs/reproduction.md: without a label at those
    /// states the network never learns to come back from them, and whether a training
    /// visits them at all turns on tolerance-sized changes of the loop).
    pub teacher_velocity_limit_penalty: Option<f64>,
    /// Inner NMPC horizon N_p = N_c. Default 5 (the paper).
    pub inner_horizon: usize,
    /// RK4 sub-steps per sample of the inner NMPC's prediction model (and of the terminal
    /// set's linearisation). Default 1 (the paper's eq. 25: one step over Ts). More are
    /// needed where the velocity dynamics get faster than one step can follow: drag grows
    /// with the speed through the water, so a light vehicle in a current (the BlueROV2
    /// Heavy at 0.4 m/s through the water, rate -M^-1 dD/dnu about 6.4 1/s at Ts = 0.5 s)
    /// leaves RK4's stability region, and its SQP stops at its iteration limit every
    /// solve. At most [`MAX_INNER_SUBSTEPS`] (32).
    pub inner_substeps: usize,
    /// How many SQP iterations the inner NMPC runs per solve: to convergence
    /// ([`SqpMode::Full`], the default) or one Gauss-Newton step warm-started from the
    /// shifted previous plan ([`SqpMode::RealTimeIteration`]; docs/performance.md compares
    /// the two in closed loop).
    pub inner_mode: SqpMode,
    /// Where the inner NMPC corrects its shifted warm start by the last QP's feedback
    /// gains ([`mpc_core::NmpcSettings::warm_start_feedback`]). Default
    /// [`WarmStartFeedback::FullSqp`] (our choice, as the NMPC's own default): the paper's
    /// 400 s DNN+ENMPC loop's triggered solves take 1.24 SQP iterations instead of 2.37
    /// (about 9 ms instead of 11.5), the same optimum to the tolerance (docs/performance.md,
    /// fifth round). [`WarmStartFeedback::Off`] is the plain shift;
    /// [`WarmStartFeedback::Always`] also corrects the real-time iteration's start (its
    /// tracking then equals the full SQP's to eight digits, for one more rollout per
    /// solve).
    pub inner_warm_start_feedback: WarmStartFeedback,
    /// The inner NMPC's SQP step tolerance ([`mpc_core::NmpcSettings::step_tolerance`]:
    /// converged when the step is below it times 1 + the iterate's size, dtau in newtons
    /// and velocity errors in m/s or rad/s). Default 1e-7 (our choice, the NMPC's default).
    /// Looser values end more solves at the converged warm start: 1e-5 takes the 400 s
    /// DNN+ENMPC loop from about 12 to about 9 ms (docs/performance.md) and leaves the
    /// paper's Tables 2-4 unchanged at printed precision. Must be finite, > 0 and < 1.
    pub inner_step_tolerance: f64,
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
    /// The inner loop's fallback chain when a solve fails. Default: both levels on.
    pub inner_fallback: InnerFallback,
    /// Whether the trigger also watches the angular rates (rad/s, counted like m/s in the
    /// norm): the paper's rule watches the linear velocities only, which leaves a held
    /// yaw moment free to turn a vehicle with little yaw damping while it holds station.
    /// Default false (the paper); [`DualLoopSettings::for_vehicle`] sets it.
    pub trigger_on_rates: bool,
    /// Hold policy and limits of the event-triggered inner loop. Default: hold the last
    /// output, no maximum inter-event time, history recorded.
    pub events: EventSettings,
    /// QP backend of both MPC layers. Default [`QpBackend::Auto`] (the Riccati interior
    /// point, clarabel where it cannot answer).
    pub backend: QpBackend,
    /// Largest share of a run's samples on which the controller may fail before
    /// [`crate::DualLoopDesign::run`] returns [`Error::RunFailed`] instead of a result.
    /// Default 0.05 (our choice: the paper's runs fail on none; a run that fails on one
    /// sample in twenty is not a tracking result).
    pub max_failure_share: f64,
}

impl<const N: usize> Default for DualLoopSettings<N> {
    fn default() -> Self {
        Self::paper_with(conventional_is_angle::<N>)
    }
}

/// Whether component i is a rotation in Fossen's conventional DOF set for N components
/// (what `Default` places the paper's limits on): 3 a surface vessel (surge, sway, yaw), 4
/// (surge, sway, heave, yaw), 5 the paper's (no roll), 6 all; otherwise translations first.
fn conventional_is_angle<const N: usize>(i: usize) -> bool {
    match N {
        3 => i == 2,
        _ => i >= 3,
    }
}

impl<const N: usize> DualLoopSettings<N> {
    /// The paper's values placed by meaning on a vehicle with `dofs`: increment limits
    /// 0.2 m/s on translations and 0.1 rad/s on rotations, velocity limits 0.6 m/s and 0.2
    /// rad/s, the paper's scalar weights on every DOF.
    pub fn paper_for(dofs: &DofSet<N>) -> Self {
        Self::paper_with(|i| dofs.is_angle(i))
    }

    fn paper_with(is_angle: impl Fn(usize) -> bool) -> Self {
        let linear_angular =
            |lin: f64, ang: f64| SVector::from_fn(|i, _| if is_angle(i) { ang } else { lin });
        Self {
            sample_time: 0.5,
            outer_horizon: 10,
            pose_weight: SVector::repeat(10.0),
            increment_weight: SVector::repeat(1.0),
            increment_limit: linear_angular(0.2, 0.1),
            velocity_limit: linear_angular(0.6, 0.2),
            velocity_limit_penalty: None,
            teacher_velocity_limit_penalty: Some(1e3),
            inner_horizon: 5,
            inner_mode: SqpMode::Full,
            inner_warm_start_feedback: WarmStartFeedback::FullSqp,
            inner_step_tolerance: 1e-7,
            inner_substeps: 1,
            velocity_weight: SVector::repeat(300.0),
            force_weight: SVector::repeat(0.01),
            terminal_directions: 100,
            terminal_constraint: Some(TerminalLevel::Verified),
            sigma: 0.01,
            trigger_on_rates: false,
            inner_fallback: InnerFallback::default(),
            events: EventSettings::default(),
            backend: QpBackend::Auto,
            max_failure_share: 0.05,
        }
    }
}

/// What the inner NMPC does when a solve fails, in order (each level only if the one
/// before failed; when every enabled level fails the error is returned and the simulator
/// holds the last command, counted as a failure). Each sample's level is reported
/// ([`crate::vehicle::InnerOutcome`], [`crate::MissionResult::inner_outcomes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InnerFallback {
    /// Solve again without the terminal-set constraint (the terminal penalty P kept):
    /// an initial error the set cannot be reached from in the horizon (a push, a current
    /// step) then still gets an optimised input within the thrust polytope. Default true.
    pub without_terminal_set: bool,
    /// Then apply the terminal LQR gain K on the velocity error around the feed-forward,
    /// scaled into the thrust polytope. Default true.
    pub terminal_gain: bool,
}

impl Default for InnerFallback {
    fn default() -> Self {
        Self {
            without_terminal_set: true,
            terminal_gain: true,
        }
    }
}

impl InnerFallback {
    /// No fallback: a failed solve is the loop's failure (the simulator holds the last
    /// command).
    pub const NONE: Self = Self {
        without_terminal_set: false,
        terminal_gain: false,
    };
}

/// Largest horizon accepted: the OCPs allocate per stage, and a horizon beyond this is a
/// typo rather than a design (the paper uses 5 and 10).
pub const MAX_HORIZON: usize = 1000;
/// Largest number of RK4 sub-steps per sample accepted for the inner NMPC's prediction
/// model: every SQP iteration linearises each of them, so the solve's cost grows with it
/// (a file with 2000 took 13.5 minutes for 40 samples in the hostile-file campaign); a
/// vehicle whose velocity dynamics need more than this at its sample time needs a shorter
/// sample time, not a slower controller.
pub const MAX_INNER_SUBSTEPS: usize = 32;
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

/// Share of the thrust along a DOF that the derived velocity limit may spend on drag
/// ([`DualLoopSettings::for_vehicle`]); the rest is the margin for accelerating,
/// disturbances and the other DOFs.
pub const DERIVED_DRAG_SHARE: f64 = 0.5;
/// Share of one sample's reachable velocity change (full thrust along the DOF for one
/// sample) that the derived increment limit asks of the inner loop.
pub const DERIVED_INCREMENT_SHARE: f64 = 1.0;

impl<const N: usize> DualLoopSettings<N> {
    /// A working starting point derived from the vehicle, its thrusters and the sample
    /// time Ts, for a vehicle unlike the paper's ROV (whose values are `Default`). Per DOF
    /// i, with e_i the unit vector:
    ///
    /// - thrust capacity `c_i` = the largest pure force or moment along +e_i and -e_i
    ///   that the allocation delivers (the feasible-wrench polytope's radial extent, the
    ///   smaller of the two), less the restoring force at rest |g_i(0)| it must also hold;
    /// - reachable acceleration `a_i = (M^-1)_ii c_i`;
    /// - `velocity_limit_i` = the speed v at which the drag [D(v e_i) v e_i]_i takes
    ///   [`DERIVED_DRAG_SHARE`] of `c_i` (the thrust-drag balance; at most `20 s * a_i` for
    ///   a vehicle without drag on that DOF);
    /// - `increment_limit_i` = min([`DERIVED_INCREMENT_SHARE`] `a_i Ts`, `velocity_limit_i`
    ///   / 2): a velocity step the thrusters reach within one sample;
    /// - weights by Bryson's rule (each term 1 at its expected magnitude): inner
    ///   `velocity_weight_i = 1 / increment_limit_i^2` (the inner loop's error is about one
    ///   increment), `force_weight_i = 1 / c_i^2`; outer `pose_weight_i = 1 / (velocity_limit_i
    ///   Ts)^2` (a pose error of one sample's travel at the limit) and `increment_weight_i =
    ///   1 / increment_limit_i^2`;
    /// - `sigma` = 5 % of the smallest translational increment limit (the paper's 0.01 m/s
    ///   against its 0.2 m/s), with the angular rates watched too (`trigger_on_rates`);
    /// - horizons, trigger events, terminal settings and the backend: the paper's.
    ///
    /// The result is validated and, through [`crate::DualLoopDesign::new`], checked for
    /// feasibility from rest. docs/own-vehicle.md shows what it gives on a 3-DOF surface
    /// vessel and the 4-DOF example.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a sample time that is not finite and > 0;
    /// [`Error::Design`] for a DOF the thrusters cannot push along (no capacity left after
    /// the restoring force); the layout's polytope errors; the settings' validation.
    pub fn for_vehicle<V: FossenModel<N>, const M: usize>(
        vehicle: &V,
        layout: &ThrusterLayout<N, M>,
        sample_time: f64,
    ) -> Result<Self, Error> {
        if !(sample_time.is_finite() && sample_time > 0.0) {
            return Err(Error::InvalidSetting {
                field: "sample_time",
                value: sample_time,
                reason: "must be finite and > 0",
            });
        }
        let dofs = vehicle.dofs();
        let polytope = layout.feasible_tau_polytope()?;
        let g0 = vehicle.restoring(&SVector::zeros());
        let m_inv = vehicle.mass_inverse();
        let mut s = Self::paper_for(&dofs);
        s.sample_time = sample_time;
        for i in 0..N {
            let mut e = SVector::<f64, N>::zeros();
            e[i] = 1.0;
            let reach = polytope.scaling(&e)?.min(polytope.scaling(&(-e))?);
            let capacity = reach - g0[i].abs();
            let accel = m_inv[(i, i)] * capacity;
            if !(capacity.is_finite() && capacity > 0.0 && accel.is_finite() && accel > 0.0) {
                return Err(Error::Design {
                    field: "thrusters",
                    reason: format!(
                        "the thrusters reach {reach:.4} along {} but the restoring force at \
                         rest is {:.4}: no capacity is left to control that DOF",
                        dofs.get(i).force_name(),
                        g0[i]
                    ),
                });
            }
            let drag = |v: f64| (vehicle.damping(&(e * v)) * (e * v))[i];
            let target = DERIVED_DRAG_SHARE * capacity;
            let cap = 20.0 * accel;
            let v_max = if drag(cap) <= target {
                cap
            } else {
                // drag(v) is increasing for a dissipative D: bisect drag(v) = target.
                let (mut lo, mut hi) = (0.0, cap);
                for _ in 0..100 {
                    let mid = 0.5 * (lo + hi);
                    if drag(mid) < target {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            };
            // The outer LMPC freezes J(eta) over its horizon: at most 1 rad of rotation over
            // it (the paper's 0.2 rad/s over 10 samples of 0.5 s).
            let v_max = if dofs.is_angle(i) {
                v_max.min(1.0 / (s.outer_horizon as f64 * sample_time))
            } else {
                v_max
            };
            let dnu = (DERIVED_INCREMENT_SHARE * accel * sample_time).min(0.5 * v_max);
            s.velocity_limit[i] = v_max;
            s.increment_limit[i] = dnu;
            s.velocity_weight[i] = 1.0 / (dnu * dnu);
            s.force_weight[i] = 1.0 / (capacity * capacity);
            s.pose_weight[i] = 1.0 / (v_max * sample_time).powi(2);
            s.increment_weight[i] = 1.0 / (dnu * dnu);
        }
        // Earth-frame position errors reach the body along any heading: every translation
        // gets the weight of the slowest one (isotropic in space).
        let slowest = dofs.linear().map(|i| s.pose_weight[i]).fold(0.0, f64::max);
        for i in dofs.linear() {
            s.pose_weight[i] = slowest;
        }
        s.trigger_on_rates = true;
        s.sigma = 0.05
            * dofs
                .linear()
                .map(|i| s.increment_limit[i])
                .fold(f64::INFINITY, f64::min);
        s.validate()?;
        Ok(s)
    }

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
        if self.inner_substeps == 0 || self.inner_substeps > MAX_INNER_SUBSTEPS {
            return bad(
                "inner_substeps",
                self.inner_substeps as f64,
                "must be at least 1 and at most MAX_INNER_SUBSTEPS = 32",
            );
        }
        if !(self.inner_step_tolerance > 0.0 && self.inner_step_tolerance < 1.0) {
            return bad(
                "inner_step_tolerance",
                self.inner_step_tolerance,
                "must be finite, > 0 and < 1",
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
        for (field, penalty, reason) in [
            (
                "velocity_limit_penalty",
                self.velocity_limit_penalty,
                "must be finite and > 0 (None: hard limits)",
            ),
            (
                "teacher_velocity_limit_penalty",
                self.teacher_velocity_limit_penalty,
                "must be finite and > 0 (None: no label where the teacher's box is infeasible)",
            ),
        ] {
            if let Some(rho) = penalty
                && !(rho.is_finite() && rho > 0.0)
            {
                return bad(field, rho, reason);
            }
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
        if !(0.0..=1.0).contains(&self.max_failure_share) {
            return bad(
                "max_failure_share",
                self.max_failure_share,
                "must be in [0, 1] (a share of the run's samples)",
            );
        }
        self.events.validate()?;
        Ok(())
    }
}

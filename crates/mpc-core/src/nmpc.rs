//! Nonlinear MPC by Gauss-Newton SQP with multiple shooting.

use crate::common::{check_horizon, check_input_polytope};
use crate::linalg::{check_weight, cholesky_factor, min_symmetric_eigenvalue};
use crate::qp::{OcpQp, OcpQpSolver, OcpSolution, OcpSolver, OcpStructure, QpSettings, QpStatus};
use crate::{Error, Reference, SolveInfo, SolveStatus, StateBox, TerminalConstraint};
use control_core::kernels::mul;
use control_core::{Linearize, Policy, Polytope, Predictive, StepTape};
use nalgebra::{SMatrix, SVector};
use std::time::{Duration, Instant};

/// How many SQP iterations a call runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SqpMode {
    /// Iterate until converged (or `max_sqp_iter` / the time budget).
    #[default]
    Full,
    /// Real-time iteration: exactly one Gauss-Newton step per call, warm-started from the
    /// shifted previous solution (Diehl's RTI scheme).
    RealTimeIteration,
}

/// Where [`Nmpc`] corrects its shifted warm start by the last QP's feedback gains
/// ([`NmpcSettings::warm_start_feedback`]; the type-level section *Warm start* of
/// [`Nmpc`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WarmStartFeedback {
    /// The plain shifted plan.
    Off,
    /// In [`SqpMode::Full`] only (the default): fewer SQP iterations to the same optimum;
    /// a real-time iteration keeps the textbook scheme (one step from the shifted plan).
    #[default]
    FullSqp,
    /// Also before a real-time iteration: its one step then starts from the corrected
    /// plan (on the paper's inner loop its tracking equals the full SQP's to eight digits,
    /// for one more rollout per solve).
    Always,
}

/// Settings of [`Nmpc`]. `Default` gives the paper's inner-loop values for the weights that
/// do not depend on the dimension: horizon N = 5, Q = 300 I, R = 0.01 I, terminal weight
/// P = Q (replace it by the terminal-set P of Theorem 1, see [`crate::TerminalSet`]).
///
/// ```
/// use mpc_core::{NmpcSettings, SqpMode};
/// use nalgebra::{Matrix1, Matrix2};
/// use std::time::Duration;
/// // A 15-step horizon, heavier position weight, one real-time iteration per sample, and a
/// // 2 ms budget per solve.
/// let settings = NmpcSettings::<2, 1> {
///     horizon: 15,
///     q: Matrix2::new(50.0, 0.0, 0.0, 1.0),
///     r: Matrix1::new(0.1),
///     mode: SqpMode::RealTimeIteration,
///     time_budget: Some(Duration::from_millis(2)),
///     ..Default::default()
/// };
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NmpcSettings<const NX: usize, const NU: usize> {
    /// Horizon N (N_p = N_c). Default 5 (the paper's inner loop).
    pub horizon: usize,
    /// Stage state weight Q (symmetric PSD): cost ||x_k - x_ref,k||^2_Q. Default 300 I (the
    /// paper's inner loop).
    pub q: SMatrix<f64, NX, NX>,
    /// Stage input weight R (symmetric PD): cost ||u_k - u_ref,k||^2_R. Default 0.01 I (the
    /// paper).
    pub r: SMatrix<f64, NU, NU>,
    /// Terminal weight P (symmetric PSD): ||x_N - x_ref,N||^2_P. Default Q; use
    /// [`NmpcSettings::with_terminal_set`] for Theorem 1's P.
    pub p: SMatrix<f64, NX, NX>,
    /// Full SQP or real-time iteration. Default `Full` (our choice: converged solves).
    pub mode: SqpMode,
    /// Maximum SQP iterations in `Full` mode. Default 20 (our choice; warm solves take 2-4).
    pub max_sqp_iter: usize,
    /// Converged when the state step's infinity norm falls below `step_tolerance * (1 +
    /// ||x||_inf)` and the input step's below `step_tolerance * (1 + ||u||_inf)`, x and u
    /// the iterate's states and inputs (relative tests per block, so that forces in newtons
    /// and velocities in m/s are each judged on their own scale, and a large state cannot
    /// hide an input step). Default 1e-7 (our choice). In `Full` mode the converged
    /// iterate is the one the small step was computed from (its defects are known from its
    /// linearisation, so the solve needs no second rollout); the real-time iteration
    /// always applies its step.
    pub step_tolerance: f64,
    /// Optional wall-clock budget per call; on expiry the best iterate is returned.
    /// Default `None`.
    pub time_budget: Option<Duration>,
    /// Start from the shifted previous solution when there is one. Default true.
    pub warm_start: bool,
    /// Return a converged warm start without linearising (default true, our choice; see
    /// the type-level section *Converged warm start*): before the first SQP iteration of a
    /// warm-started solve, one rollout of the shifted inputs and one adjoint sweep
    /// ([`control_core::Linearize::step_adjoint`]) bound the Gauss-Newton step (and, when
    /// that bound is too loose, one more rollout bounds its largest component); when the
    /// bound passes the SQP's own convergence test ([`NmpcSettings::step_tolerance`]) the
    /// rolled-out plan is returned with 0 SQP iterations. It needs Q and P positive
    /// definite (with a singular Q or P the state step has no bound, and every solve
    /// linearises; [`Nmpc::early_exit_active`] says which applies).
    pub early_exit: bool,
    /// Correct the shifted warm start for the new initial state with the feedback gains of
    /// the previous solve's last QP (default [`WarmStartFeedback::FullSqp`], our choice; see
    /// the type-level section *Warm start*): the shifted inputs become
    /// u_k + K_k (x_k - x_k^shift) along a rollout
    /// from the new initial state, K_k the QP's Riccati gain at the shifted stage
    /// ([`crate::qp::OcpQpSolver::stage_feedback`]), each correction scaled back to stay
    /// inside the input polytope. The first Gauss-Newton step then starts from a plan
    /// without defects that already answers the deviation to first order (on the paper's
    /// inner loop, before the tail's correction was added: 2.0 SQP iterations per solve
    /// instead of 2.4). No effect without a warm
    /// start, with a QP backend that keeps no gains (clarabel), or after [`Nmpc::reset`].
    pub warm_start_feedback: WarmStartFeedback,
    /// QP solver settings. Default [`QpSettings::default`]: backend
    /// [`crate::qp::QpBackend::Auto`] (the Riccati interior point, clarabel for what it
    /// cannot do).
    pub qp: QpSettings,
}

impl<const NX: usize, const NU: usize> Default for NmpcSettings<NX, NU> {
    fn default() -> Self {
        let q = SMatrix::<f64, NX, NX>::identity() * 300.0;
        Self {
            horizon: 5,
            q,
            r: SMatrix::<f64, NU, NU>::identity() * 0.01,
            p: q,
            mode: SqpMode::Full,
            max_sqp_iter: 20,
            step_tolerance: 1e-7,
            time_budget: None,
            warm_start: true,
            early_exit: true,
            warm_start_feedback: WarmStartFeedback::FullSqp,
            qp: QpSettings::default(),
        }
    }
}

impl<const NX: usize, const NU: usize> NmpcSettings<NX, NU> {
    /// Takes Q, R and P from a terminal set, so that the stage weights are the ones that
    /// produced P (Theorem 1 needs it: P bounds the infinite-horizon cost of *these* Q, R).
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// use mpc_core::TerminalSet;
    /// use nalgebra::{Matrix1, Matrix2};
    /// let model = Rk4::new(DoubleIntegrator, 0.1, 1)?;
    /// let ts = TerminalSet::builder(&model, &(Matrix2::identity() * 5.0), &Matrix1::new(0.1), &input)
    ///     .synthesize()?;
    /// let settings = NmpcSettings { horizon: 20, ..Default::default() }.with_terminal_set(&ts);
    /// assert_eq!(settings.q, ts.q);                  // Q, R and P travel together
    /// assert_eq!(settings.p, ts.p);
    /// assert_eq!(settings.horizon, 20);              // the rest untouched
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_terminal_set(mut self, terminal: &crate::TerminalSet<NX, NU>) -> Self {
        self.q = terminal.q;
        self.r = terminal.r;
        self.p = terminal.p;
        self
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// A zero horizon or iteration limit, a non-positive tolerance, weights that are not
    /// symmetric positive (semi)definite, invalid QP settings.
    ///
    /// ```
    /// use mpc_core::NmpcSettings;
    /// let mut settings = NmpcSettings::<2, 1>::default();
    /// assert!(settings.validate().is_ok());
    /// settings.horizon = 0;
    /// assert!(settings.validate().is_err());          // refused with the setting's name
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        check_horizon(self.horizon)?;
        check_weight("NMPC state weight Q", &self.q, false)?;
        check_weight("NMPC input weight R", &self.r, true)?;
        check_weight("NMPC terminal weight P", &self.p, false)?;
        if self.max_sqp_iter == 0 {
            return Err(Error::InvalidSetting {
                name: "max_sqp_iter",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.step_tolerance > 0.0 && self.step_tolerance.is_finite()) {
            return Err(Error::InvalidSetting {
                name: "step_tolerance",
                value: self.step_tolerance,
                reason: "must be finite and > 0",
            });
        }
        if self.time_budget == Some(Duration::ZERO) {
            return Err(Error::InvalidSetting {
                name: "time_budget",
                value: 0.0,
                reason: "must be positive (None for no budget)",
            });
        }
        self.qp.validate()
    }
}

/// Constraints of [`Nmpc`] (all optional).
///
/// ```
/// use control_core::Polytope;
/// use mpc_core::{NmpcConstraints, StateBox};
/// use nalgebra::{Vector1, Vector2};
/// // |u| <= 2 and a speed limit |v| <= 1 on the second state; no terminal set.
/// let constraints = NmpcConstraints::<2, 1> {
///     input: Some(Polytope::symmetric_box(&Vector1::new(2.0))?),
///     state_box: Some(StateBox { lower: Vector2::new(f64::NEG_INFINITY, -1.0), upper: Vector2::new(f64::INFINITY, 1.0) }),
///     terminal: None,
/// };
/// assert!(constraints.state_box.unwrap().validate().is_ok());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NmpcConstraints<const NX: usize, const NU: usize> {
    /// Input polytope: H (u_k + input_shift) <= h for every stage.
    pub input: Option<Polytope<NU>>,
    /// State box on x_1..x_N.
    pub state_box: Option<StateBox<NX>>,
    /// Terminal ellipsoid around the reference's last state.
    pub terminal: Option<TerminalConstraint<NX>>,
}

/// Gauss-Newton SQP NMPC for any discrete model with [`Linearize`] (rendered with KaTeX on
/// docs.rs; the blocks are LaTeX source elsewhere):
///
/// ```math
/// \min_{x_0, \dots, x_N,\ u_0, \dots, u_{N-1}} \sum_{k=0}^{N-1} \left( \lVert x_k - x^{\mathrm{ref}}_k \rVert^2_Q + \lVert u_k - u^{\mathrm{ref}}_k \rVert^2_R \right) + \lVert x_N - x^{\mathrm{ref}}_N \rVert^2_P
/// ```
/// subject to
/// ```math
/// \begin{aligned}
/// & x_0 = x_{\mathrm{measured}}, \qquad x_{k+1} = F(x_k, u_k, k_0 + k), && k = 0, \dots, N-1 \\
/// & H (u_k + s) \le h && \text{(input polytope, shift } s) \\
/// & \underline{x} \le x_k \le \overline{x}, && k = 1, \dots, N \ \text{(state box)} \\
/// & (x_N - x^{\mathrm{ref}}_N)^\top P_f (x_N - x^{\mathrm{ref}}_N) \le \alpha && \text{(terminal set)}
/// \end{aligned}
/// ```
/// with $`\lVert v \rVert^2_W = v^\top W v`$.
///
/// # Example
/// A double integrator driven to position 1 with |u| <= 2, a terminal penalty from
/// Theorem 1's synthesis and its level set:
/// ```
/// use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
/// use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference, TerminalLevel, TerminalSet, TerminalSettings};
/// use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
/// struct DoubleIntegrator;
/// impl ContinuousDynamics<2, 1> for DoubleIntegrator {
///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
///         Ok(Vector2::new(x[1], u[0]))
///     }
/// }
/// impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
/// let model = Rk4::new(DoubleIntegrator, 0.1, 1)?;
/// let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
/// let ts = TerminalSet::builder(&model, &Matrix2::identity(), &Matrix1::new(0.1), &input)
///     .synthesize()?;
/// let mut nmpc = Nmpc::new(
///     model,
///     NmpcSettings { horizon: 20, ..Default::default() }.with_terminal_set(&ts),
///     NmpcConstraints { input: Some(input), state_box: None, terminal: None },
/// )?;
/// let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
/// let info = nmpc.solve(&Vector2::zeros(), 0, &goal)?;
/// assert_eq!(info.status, mpc_core::SolveStatus::Converged);
/// let u0 = nmpc.predicted_inputs()[0][0];
/// assert!(u0 > 0.0 && u0 <= 2.0 + 1e-9);           // accelerates towards the goal, within the box
/// # let _ = TerminalLevel::Verified;
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// **Multiple shooting**: states and inputs are both decision variables and the dynamics
/// are equality constraints linearised at the current iterate, so an unstable or stiff
/// model does not blow up a single-shooting rollout, and the QP keeps the banded OCP
/// structure a Riccati solver can exploit later. Each SQP iteration linearises every stage
/// (the model's `linearize`, exact for `Rk4` over analytic models), solves one QP in the
/// step (dx, du), and takes the full step (Gauss-Newton; the cost is quadratic, so its
/// Hessian 2 blkdiag(Q, R, P) is exact).
///
/// Reported `kkt_residual` = ||H dz||_inf of the last QP, which equals the NLP's
/// Lagrangian-gradient norm at the last linearisation point with the QP's multipliers (it
/// is 0 exactly when the step is 0).
///
/// # Warm start
/// A solve after a solve starts from the last plan shifted by the samples since it (the
/// inputs past the horizon hold the last planned one). In [`SqpMode::Full`] with
/// [`NmpcSettings::warm_start_feedback`] (default; before a real-time iteration too with
/// [`WarmStartFeedback::Always`]) that plan is corrected for where the system is now: along a rollout from the new `x0`, each shifted input gets
/// K_k (x_k - x_k^plan), K_k the Riccati gain of the last QP at that stage
/// ([`crate::qp::OcpQpSolver::stage_feedback`]: the QP solution's first-order sensitivity
/// to its state, with an active face's direction held by the interior point's barrier
/// weights), and the tail past the old plan gets the last stage's gain on its deviation
/// from the state the held input was planned for. A correction that would leave the input
/// polytope is scaled back to its face. The first iterate is then a defect-free plan that
/// answers the deviation to first order: for a linear model with the discrete Riccati P it
/// is the optimum itself (tested), and on the paper's 400 s DNN+ENMPC loop (`dual_loop`'s
/// `inner_warm_start_feedback`, on by default there too) the solves took 2.0 SQP
/// iterations each instead of 2.4 (then 1.24 with the confirmation below). The answer is the same to the tolerance (the SQP converges to the same optimum
/// from a closer start); the paper's tables moved by at most one unit in their last
/// printed digit (docs/reproduction.md).
///
/// After each Gauss-Newton step the SQP may confirm its iterate with the rollout-and-adjoint
/// test of the next section instead of linearising again: when the step was below
/// sqrt(tolerance), or when the last solve reached its answer in no more steps than this
/// one has taken (warm starts of a steady problem converge alike; the paper's inner loop
/// answers in one step from a first step of 1e-2, relative).
///
/// # Converged warm start
/// With [`NmpcSettings::early_exit`] (default) a warm-started solve first asks whether the
/// shifted previous plan already is the answer, without linearising. It rolls the shifted
/// inputs u out from `x0` (single shooting: zero defects) and takes the reduced gradient
/// g = dJ/du by one adjoint sweep ([`control_core::Linearize::step_adjoint`]). At a
/// feasible plan the Gauss-Newton QP has the zero step feasible, and its solution d then
/// satisfies d^T H d <= -g^T d, with d^T H d >= 2 lambda_min(R) ||du||^2 + 2 lambda_min(Q,
/// P) ||dx_k||^2; so ||du|| <= ||g|| / (2 lambda_min(R)) and ||dx_k|| <= ||g|| / (2
/// sqrt(lambda_min(R) lambda_min(Q, P))). When both bounds pass the SQP's convergence test
/// (step below `step_tolerance (1 + size)`), the rolled-out plan is returned: exactly the
/// iterate at which a full solve's first Gauss-Newton step would stop it. The statistics
/// say 0 SQP and 0 QP iterations, `kkt_residual` = ||g||_inf.
///
/// The SQP's test is on the step's largest component, which the 2-norm over the whole
/// horizon can exceed by up to sqrt(N n_u). When the 2-norm bounds fail, a second test
/// bounds the largest component: the step is du = du0 + delta with du0 = -(2R)^-1 g (the
/// step without the state cost) and, from the condensed Hessian H = 2R + M^T M (M the
/// weighted input-to-state sensitivities), ||delta||_2 <= ||M du0|| / (2 sqrt(2
/// lambda_min(R))) and ||G delta||_2 <= ||M du0|| / sqrt(2 lambda_min(Q, P)). M du0 comes
/// from one more rollout (of u + du0, a secant whose second-order remainder a factor 2
/// covers). This bound is the unconstrained step's: it is taken only when that step
/// provably stays inside the input faces, the state box and the terminal ellipsoid (the
/// same margins), and so is the QP's. It passes where the input cost dominates the state
/// cost's reach over the horizon (a heavy vehicle: the paper's ROV), and seldom where it
/// does not. A failed test costs one rollout and part of one adjoint sweep (it stops at
/// the first stage where neither test can pass any more), plus the second rollout when
/// the 2-norm test failed and the component test was tried; it leaves the SQP's path
/// exactly as without it. The plan returned differs from
/// the one the SQP would return from the multiple-shooting warm start by less than the
/// tolerance (that SQP keeps the warm start's small defects; this plan has none). The test
/// needs Q and P positive definite; otherwise every solve linearises.
///
/// The rollout tapes each step ([`control_core::Linearize::step_taped`]), so the sweep
/// recomputes no forward stage. The test is tried only when the last solve's warm start
/// was near its answer (it ended there, or its first Gauss-Newton step was below
/// sqrt(tolerance), the criterion by which the SQP also confirms an iterate early): where
/// the problem moves every sample (an inner loop re-linearised about a new desired
/// velocity), warm starts are never converged and the test would only cost. On the
/// recorded inner-loop sequence of `benches/peers.rs` this skips no solve that would have
/// ended at its warm start (852 of 1600 either way with the plain shifted warm start; 784
/// with the 2-norm test alone; 1000 with the feedback-corrected warm start); in
/// the 400 s DNN+ENMPC loop, which has no such solve at the default tolerance, it saves
/// every test. A new solver (or one
/// after [`Nmpc::reset`]) tries it.
///
/// # Allocation
/// `new` allocates the QP data, the trajectories and the warm-start buffers; the first
/// solve builds the QP solver's workspace. Later solves reuse them: with the default
/// Riccati backend a solve makes no heap allocation; clarabel (forced, or as the fallback
/// for a QP the Riccati method could not finish) allocates internally.
#[doc(alias = "MPC")]
#[doc(alias = "nonlinear MPC")]
#[doc(alias = "SQP")]
pub struct Nmpc<M, const NX: usize, const NU: usize, S = OcpSolver<NX, NU>> {
    model: M,
    settings: NmpcSettings<NX, NU>,
    constraints: NmpcConstraints<NX, NU>,
    terminal_lt: SMatrix<f64, NX, NX>,
    input_shift: SVector<f64, NU>,
    solver: S,
    qp: OcpQp<NX, NU>,
    step: OcpSolution<NX, NU>,
    xbar: Vec<SVector<f64, NX>>,
    ubar: Vec<SVector<f64, NU>>,
    best_x: Vec<SVector<f64, NX>>,
    best_u: Vec<SVector<f64, NU>>,
    /// The converged-warm-start test's rollout (kept apart from the iterate, so that a
    /// failed test leaves the SQP's path exactly as without it).
    roll_x: Vec<SVector<f64, NX>>,
    /// The rollout's tapes (one per stage), so that the adjoint sweep recomputes no forward
    /// stage ([`Linearize::step_taped`]).
    roll_tape: Vec<StepTape<NX>>,
    /// What the converged-warm-start test needs from the weights (None: the early exit
    /// does not apply).
    exit_gains: Option<ExitBounds<NU>>,
    /// The test's input steps -(2R)^-1 g per stage (the QP's step without its state cost).
    roll_du: Vec<SVector<f64, NU>>,
    /// The state steps of `roll_du` (the rollout of u + du0 less the rollout of u), x_1..x_N.
    roll_dx: Vec<SVector<f64, NX>>,
    /// The 2-norm of each input face normal (for the margin a step of bounded 2-norm needs).
    face_norms: Vec<f64>,
    /// ||L^T||_F of the terminal ellipsoid (an upper bound of its 2-norm).
    terminal_lt_norm: f64,
    /// Which test let the converged-warm-start exits through (the tests' view).
    #[cfg(test)]
    exit_counts: ExitCounts,
    has_solution: bool,
    /// Samples the next warm start shifts the plan by (1 unless a wrapper that held the
    /// plan said otherwise, [`Nmpc::set_samples_since_solve`]); reset to 1 by each solve.
    warm_shift: usize,
    /// Whether the last solve's warm start was near its answer (it ended there, or its
    /// first Gauss-Newton step was below sqrt(tol)): only then does the next solve try the
    /// converged-warm-start test before linearising.
    warm_was_near: bool,
    /// Samples the plan moved since the QP whose gains the solver holds (`None`: no gains
    /// to use, e.g. after a failed solve or a reset): the warm start's stage k takes the
    /// gain of that QP's stage k + this + the shift.
    gain_shift: Option<usize>,
    /// Gauss-Newton steps from its warm start to its answer in the last full-SQP solve
    /// (`usize::MAX` before one, or after one that did not converge): from that many steps
    /// on, the next solve tries the rollout-and-adjoint test after every step.
    steps_last: usize,
    k: usize,
    last: Option<SolveInfo>,
}

impl<M, const NX: usize, const NU: usize> Nmpc<M, NX, NU, OcpSolver<NX, NU>>
where
    M: Linearize<NX, NU>,
{
    /// An NMPC with the default QP backend ([`crate::qp::QpBackend`]).
    ///
    /// # Errors
    /// Invalid settings or constraints (see [`NmpcSettings::validate`]); a terminal `P`
    /// that is not positive definite or an `alpha <= 0`.
    pub fn new(
        model: M,
        settings: NmpcSettings<NX, NU>,
        constraints: NmpcConstraints<NX, NU>,
    ) -> Result<Self, Error> {
        let solver = OcpSolver::new(settings.qp)?;
        Self::with_solver(model, settings, constraints, solver)
    }
}

impl<M, const NX: usize, const NU: usize, S> Nmpc<M, NX, NU, S>
where
    M: Linearize<NX, NU>,
    S: OcpQpSolver<NX, NU>,
{
    /// An NMPC with a given QP backend.
    ///
    /// # Errors
    /// As [`Nmpc::new`].
    ///
    /// ```
    /// use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// use mpc_core::qp::{ClarabelOcpSolver, ClarabelSettings};
    /// use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// use nalgebra::{Vector1, Vector2};
    /// struct DoubleIntegrator;
    /// impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    ///     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    ///         Ok(Vector2::new(x[1], u[0]))
    ///     }
    /// }
    /// impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// // The SQP's QPs through Clarabel (an interior-point method) instead of the Riccati solver.
    /// let mut nmpc = Nmpc::with_solver(
    ///     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    ///     NmpcSettings { horizon: 10, ..Default::default() },
    ///     NmpcConstraints { input: Some(Polytope::symmetric_box(&Vector1::new(1.0))?), ..Default::default() },
    ///     ClarabelOcpSolver::new(ClarabelSettings::default())?,
    /// )?;
    /// let info = nmpc.solve(&Vector2::zeros(), 0, &Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 10))?;
    /// assert_eq!(info.status, mpc_core::SolveStatus::Converged);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_solver(
        model: M,
        settings: NmpcSettings<NX, NU>,
        constraints: NmpcConstraints<NX, NU>,
        solver: S,
    ) -> Result<Self, Error> {
        settings.validate()?;
        if let Some(p) = &constraints.input {
            check_input_polytope(p)?;
        }
        if let Some(b) = &constraints.state_box {
            b.validate()?;
        }
        let mut terminal_lt = SMatrix::identity();
        if let Some(t) = &constraints.terminal {
            check_weight("terminal set P", &t.p, true)?;
            if t.alpha.is_nan() || t.alpha <= 0.0 {
                return Err(Error::InvalidSetting {
                    name: "terminal alpha",
                    value: t.alpha,
                    reason: "must be > 0",
                });
            }
            terminal_lt = cholesky_factor("terminal set P", &t.p)?.transpose();
        }
        let n = settings.horizon;
        let structure = OcpStructure {
            horizon: n,
            input_faces: constraints.input.as_ref().map_or(0, |p| p.num_faces()),
            state_box: constraints.state_box.map_or([false; NX], |b| b.mask()),
            rate_limits: false,
            terminal_ellipsoid: constraints.terminal.is_some(),
            soft_state_box: false,
        };
        let mut qp = OcpQp::new(structure);
        if let Some(p) = &constraints.input {
            qp.input_normals.copy_from_slice(p.normals());
        }
        qp.terminal_lt = terminal_lt;
        if let Some(t) = &constraints.terminal {
            qp.terminal_radius = t.alpha.sqrt();
        }
        for k in 0..n {
            qp.q[k] = settings.q * 2.0;
            qp.r[k] = settings.r * 2.0;
        }
        qp.q[n] = settings.p * 2.0;
        let face_norms = constraints.input.as_ref().map_or(Vec::new(), |p| {
            p.normals().iter().map(|a| a.norm()).collect()
        });
        Ok(Self {
            model,
            settings,
            constraints,
            terminal_lt,
            input_shift: SVector::zeros(),
            solver,
            qp,
            step: OcpSolution::new(n),
            xbar: vec![SVector::zeros(); n + 1],
            ubar: vec![SVector::zeros(); n],
            best_x: vec![SVector::zeros(); n + 1],
            best_u: vec![SVector::zeros(); n],
            roll_x: vec![SVector::zeros(); n + 1],
            roll_tape: vec![StepTape::default(); n],
            exit_gains: exit_gains(&settings),
            roll_du: vec![SVector::zeros(); n],
            roll_dx: vec![SVector::zeros(); n + 1],
            face_norms,
            terminal_lt_norm: terminal_lt.norm(),
            #[cfg(test)]
            exit_counts: ExitCounts::default(),
            has_solution: false,
            warm_shift: 1,
            warm_was_near: true,
            gain_shift: None,
            steps_last: usize::MAX,
            k: 0,
            last: None,
        })
    }

    /// The prediction model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The prediction model, mutably: move its operating point between samples (e.g. the
    /// inner loop's desired velocity).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }

    /// The QP backend (e.g. [`crate::OcpSolver::stats`]).
    pub fn solver(&self) -> &S {
        &self.solver
    }

    /// The settings.
    pub fn settings(&self) -> &NmpcSettings<NX, NU> {
        &self.settings
    }

    /// The constraints.
    pub fn constraints(&self) -> &NmpcConstraints<NX, NU> {
        &self.constraints
    }

    /// Sets s in the input constraint H (u + s) <= h. With the model's input being a
    /// deviation from a feed-forward u_ff, s = u_ff keeps the total input in the polytope.
    ///
    /// # Errors
    /// Non-finite shift.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// // The model's input is a deviation from a feed-forward of 1.5: with the shift, the
    /// // box |u_ff + du| <= 2 leaves du in [-3.5, 0.5].
    /// nmpc.set_input_shift(Vector1::new(1.5))?;
    /// nmpc.solve(&Vector2::zeros(), 0, &goal)?;
    /// assert!(nmpc.predicted_inputs().iter().all(|du| du[0] <= 0.5 + 1e-6));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn set_input_shift(&mut self, shift: SVector<f64, NU>) -> Result<(), Error> {
        control_core::check_finite("input shift", shift.as_slice())?;
        self.input_shift = shift;
        Ok(())
    }

    /// Predicted states x_0..x_N of the last solve.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// nmpc.solve(&Vector2::zeros(), 0, &goal)?;
    /// let xs = nmpc.predicted_states();
    /// assert_eq!(xs.len(), 21);                      // x_0..x_N
    /// assert!(xs[20][0] > 0.5);                       // most of the way to position 1
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn predicted_states(&self) -> &[SVector<f64, NX>] {
        &self.xbar
    }

    /// Predicted inputs u_0..u_{N-1} of the last solve.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// nmpc.solve(&Vector2::zeros(), 0, &goal)?;
    /// let u0 = nmpc.predicted_inputs()[0];            // the input to apply now
    /// assert!(u0[0] > 0.0 && u0[0] <= 2.0 + 1e-9);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn predicted_inputs(&self) -> &[SVector<f64, NU>] {
        &self.ubar
    }

    /// Whether the converged-warm-start exit can fire: [`NmpcSettings::early_exit`] is set
    /// and Q, P are positive definite (see the type-level section *Converged warm start*).
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// assert!(nmpc.early_exit_active());              // default: on, Q and P definite
    /// let mut off = Nmpc::new(
    ///     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    ///     NmpcSettings { horizon: 20, early_exit: false, ..Default::default() },
    ///     NmpcConstraints::default(),
    /// )?;
    /// assert!(!off.early_exit_active());
    /// # let _ = off.solve(&Vector2::zeros(), 0, &goal)?;
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn early_exit_active(&self) -> bool {
        self.exit_gains.is_some()
    }

    /// Statistics of the last solve.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// let info = nmpc.solve(&Vector2::zeros(), 0, &goal)?;
    /// assert_eq!(nmpc.last_info(), Some(&info));
    /// // Solving again from the plan's next state starts warm: few SQP iterations.
    /// let next = nmpc.predicted_states()[1];
    /// let warm = nmpc.solve(&next, 1, &goal)?;
    /// assert!(warm.sqp_iterations <= info.sqp_iterations);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn last_info(&self) -> Option<&SolveInfo> {
        self.last.as_ref()
    }

    /// Forgets the warm start and resets the sample counter.
    ///
    /// ```
    /// # use control_core::{ContinuousDynamics, ContinuousJacobian, Error as CoreError, Polytope, Rk4};
    /// # use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
    /// # use nalgebra::{Vector1, Vector2};
    /// # struct DoubleIntegrator; // x = [position, velocity], u = acceleration
    /// # impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    /// #     fn derivative(&self, x: &Vector2<f64>, u: &Vector1<f64>, _t: f64) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[1], u[0]))
    /// #     }
    /// # }
    /// # impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// # let input = Polytope::symmetric_box(&Vector1::new(2.0))?;
    /// # let mut nmpc = Nmpc::new(
    /// #     Rk4::new(DoubleIntegrator, 0.1, 1)?,
    /// #     NmpcSettings { horizon: 20, ..Default::default() },
    /// #     NmpcConstraints { input: Some(input.clone()), ..Default::default() },
    /// # )?;
    /// # let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 20);
    /// nmpc.solve(&Vector2::zeros(), 0, &goal)?;
    /// nmpc.reset();                                   // the next solve starts cold
    /// assert!(nmpc.last_info().is_none());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn reset(&mut self) {
        self.has_solution = false;
        self.gain_shift = None;
        self.steps_last = usize::MAX;
        self.warm_shift = 1;
        self.warm_was_near = true;
        self.k = 0;
        self.last = None;
    }

    /// Says that the next solve comes `samples` samples after the last one (default 1):
    /// its warm start is the last plan shifted by that many samples (the inputs past the
    /// horizon hold the last planned input), instead of by one. An event-triggered
    /// wrapper that held or replayed the plan in between calls it through
    /// [`Predictive::resume_after`]; 0 re-solves from the unshifted plan (the same sample
    /// again). It affects only the next solve's warm start (and, through
    /// [`Policy::act`], the sample counter); a cold start ignores it.
    ///
    /// ```
    /// use control_core::{ContinuousDynamics, ContinuousJacobian, Error, Policy, Predictive, Rk4};
    /// use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference, SolveStatus};
    /// use nalgebra::{SMatrix, SVector, Vector1, Vector2};
    /// struct DoubleIntegrator;
    /// impl ContinuousDynamics<2, 1> for DoubleIntegrator {
    ///     fn derivative(&self, x: &SVector<f64, 2>, u: &SVector<f64, 1>, _t: f64)
    ///         -> Result<SVector<f64, 2>, Error> {
    ///         Ok(Vector2::new(x[1], u[0]))
    ///     }
    /// }
    /// impl ContinuousJacobian<2, 1> for DoubleIntegrator {}
    /// let model = Rk4::new(DoubleIntegrator, 0.1, 1)?;
    /// let settings = NmpcSettings::<2, 1> {
    ///     horizon: 10,
    ///     q: SMatrix::identity(),
    ///     r: SMatrix::identity() * 0.1,
    ///     p: SMatrix::identity() * 10.0,
    ///     ..Default::default()
    /// };
    /// let mut nmpc = Nmpc::new(model, settings, NmpcConstraints::default())?;
    /// let goal = Reference::constant(Vector2::new(1.0, 0.0), Vector1::zeros(), 10);
    /// nmpc.act(&Vector2::zeros(), &goal)?;
    /// // An event trigger held the plan for three samples, and the vehicle is where the plan
    /// // put it: the next solve starts from the plan three samples on.
    /// let x3 = Vector2::from_column_slice(nmpc.planned_state(3).unwrap());
    /// nmpc.set_samples_since_solve(3);
    /// nmpc.act(&x3, &goal)?;
    /// assert_eq!(nmpc.last_info().unwrap().status, SolveStatus::Converged);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn set_samples_since_solve(&mut self, samples: usize) {
        self.warm_shift = samples;
    }

    #[inline(always)]
    /// The SQP's first iterate: the last plan shifted by the samples since it (corrected
    /// by the last QP's feedback when `gains` says how far that QP lies behind, see
    /// [`NmpcSettings::warm_start_feedback`]), or a rollout of the reference inputs.
    /// Returns the shift, and whether the iterate is a rollout from `x0` whose tapes are
    /// in `roll_tape` (the feedback warm start's).
    fn initial_guess(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
        gains: Option<usize>,
    ) -> Result<(usize, bool), Error> {
        let n = self.settings.horizon;
        let shift = core::mem::replace(&mut self.warm_shift, 1).min(n);
        if self.has_solution && self.settings.warm_start {
            // Shift by the samples since the last solve (one unless a wrapper held the
            // plan); extend with the last input held. Reads are at indices >= the write,
            // so the ascending copy is in place.
            for k in 0..n {
                self.ubar[k] = self.ubar[(k + shift).min(n - 1)];
            }
            for k in 0..=n - shift {
                self.xbar[k] = self.xbar[k + shift];
            }
            let planned0 = self.xbar[0];
            self.xbar[0] = *x0;
            let feedback = match self.settings.warm_start_feedback {
                WarmStartFeedback::Off => false,
                WarmStartFeedback::FullSqp => self.settings.mode == SqpMode::Full,
                WarmStartFeedback::Always => true,
            };
            // The corrected plan is a whole rollout from x0 (the plain tail below is then
            // not needed); when its rollout fails, the plain shifted plan is completed.
            if feedback
                && let Some(behind) = gains
                && self.feedback_warm_start(x0, k0, &planned0, shift, behind)
            {
                return Ok((shift, true));
            }
            // The tail: a plan that ran out entirely (shift = n) rolls out from x0.
            for k in n - shift + 1..=n {
                self.xbar[k] = self
                    .model
                    .step(&self.xbar[k - 1], &self.ubar[k - 1], k0 + k - 1)?;
            }
        } else {
            self.ubar.copy_from_slice(&r.u);
            self.xbar[0] = *x0;
            for k in 0..n {
                self.xbar[k + 1] = self.model.step(&self.xbar[k], &self.ubar[k], k0 + k)?;
            }
        }
        Ok((shift, false))
    }

    /// Corrects the plan in `xbar`, `ubar`, shifted by `shift` (its planned initial state
    /// `planned0`, which `xbar[0]` no longer holds), for the new initial state: along a
    /// rollout from `x0`, stage k's input gets the last QP's feedback at its stage
    /// k + `shift` + `behind` on the deviation from the plan, scaled back where it would
    /// leave the input polytope. The tail past the old plan (the held last input) takes
    /// the QP's last gain on the deviation from the state that input was planned for
    /// (the stationary law's first-order step: exact for a linear model with the
    /// discrete Riccati P). Stages the QP had no gain for keep their inputs. When the
    /// rollout fails (a model error, a non-finite state) the plain shifted plan stays.
    /// Returns whether the plan was replaced (its steps' tapes are then in `roll_tape`,
    /// for the converged-warm-start test).
    fn feedback_warm_start(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        planned0: &SVector<f64, NX>,
        shift: usize,
        behind: usize,
    ) -> bool {
        let n = self.settings.horizon;
        let mut x = *x0;
        self.roll_x[0] = x;
        for k in 0..n {
            let mut u = self.ubar[k];
            // The state this input was planned for: its own stage's, or for the tail the
            // old plan's last (none when the whole plan ran out).
            let at = if k + shift < n {
                Some(k)
            } else {
                (shift < n).then(|| n - 1 - shift)
            };
            let planned = at.map(|i| if i == 0 { planned0 } else { &self.xbar[i] });
            if let Some(planned) = planned
                && let Some(du) = self
                    .solver
                    .stage_feedback((k + shift + behind).min(n - 1), &(x - planned))
                && du.iter().all(|v| v.is_finite())
            {
                u += du * self.feasible_fraction(&u, &du);
            }
            self.roll_du[k] = u;
            match self
                .model
                .step_taped(&x, &u, k0 + k, &mut self.roll_tape[k])
            {
                Ok(next) if next.iter().all(|v| v.is_finite()) => x = next,
                _ => return false,
            }
            self.roll_x[k + 1] = x;
        }
        std::mem::swap(&mut self.xbar, &mut self.roll_x);
        self.ubar.copy_from_slice(&self.roll_du);
        true
    }

    /// The largest s in [0, 1] with u + s du inside the input polytope (0 when u itself
    /// is outside it; 1 without a polytope).
    #[inline(always)]
    fn feasible_fraction(&self, u: &SVector<f64, NU>, du: &SVector<f64, NU>) -> f64 {
        let Some(p) = &self.constraints.input else {
            return 1.0;
        };
        let v = u + self.input_shift;
        let mut s: f64 = 1.0;
        for (a, h) in p.faces() {
            let ad = a.dot(du);
            if ad > 0.0 {
                s = s.min((h - a.dot(&v)) / ad);
            }
        }
        s.max(0.0)
    }

    /// Objective of the current iterate against `r`.
    #[inline(always)]
    fn cost(&self, r: &Reference<NX, NU>) -> f64 {
        let s = &self.settings;
        let n = s.horizon;
        let mut j = 0.0;
        for k in 0..n {
            let dx = self.xbar[k] - r.x[k];
            let du = self.ubar[k] - r.u[k];
            j += dx.dot(&mul(&s.q, &dx)) + du.dot(&mul(&s.r, &du));
        }
        let dx = self.xbar[n] - r.x[n];
        j + dx.dot(&mul(&s.p, &dx))
    }

    /// Largest violation of inputs, state box and terminal set by the current iterate.
    #[inline]
    fn path_violation(&self, r: &Reference<NX, NU>) -> f64 {
        let mut v: f64 = 0.0;
        if let Some(p) = &self.constraints.input {
            for u in &self.ubar {
                v = v.max(-p.margin(&(u + self.input_shift)));
            }
        }
        v.max(self.state_violation(r))
    }

    /// Cost and path violation of the iterate the QP was just built at, from the QP's own
    /// data: its cost gradients are 2 Q (x - r) (so (x - r)^T Q (x - r) is a dot product
    /// away, to the bit: the factor 2 is exact) and its input bounds h - H (u + s) are the
    /// face margins.
    #[inline(always)]
    fn linearised_cost_and_violation(&self, r: &Reference<NX, NU>) -> (f64, f64) {
        let n = self.settings.horizon;
        let mut j = 0.0;
        for k in 0..n {
            j += 0.5 * (self.xbar[k] - r.x[k]).dot(&self.qp.qv[k])
                + 0.5 * (self.ubar[k] - r.u[k]).dot(&self.qp.rv[k]);
        }
        j += 0.5 * (self.xbar[n] - r.x[n]).dot(&self.qp.qv[n]);
        let mut v: f64 = 0.0;
        if self.constraints.input.is_some() {
            v = self.qp.input_bounds.iter().fold(v, |m, h| m.max(-h));
        }
        (j, v.max(self.state_violation(r)))
    }

    /// The state-box and terminal-set part of [`Nmpc::path_violation`].
    #[inline]
    fn state_violation(&self, r: &Reference<NX, NU>) -> f64 {
        self.trajectory_state_violation(&self.xbar, r)
    }

    /// The state-box and terminal-set violation of the states `xbar`.
    #[inline(always)]
    fn trajectory_state_violation(&self, xbar: &[SVector<f64, NX>], r: &Reference<NX, NU>) -> f64 {
        let n = self.settings.horizon;
        let mut v: f64 = 0.0;
        if let Some(b) = &self.constraints.state_box {
            for x in &xbar[1..] {
                v = v.max(b.violation(x));
            }
        }
        if let Some(t) = &self.constraints.terminal {
            let e = xbar[n] - r.x[n];
            v = v.max((self.terminal_lt * e).norm() - t.alpha.sqrt());
        }
        v.max(0.0)
    }

    /// The largest dynamics defect of the current iterate from `x0` (one model step per
    /// stage).
    fn rollout_defect(&self, x0: &SVector<f64, NX>, k0: usize) -> Result<f64, control_core::Error> {
        let mut defect: f64 = (x0 - self.xbar[0]).amax();
        for k in 0..self.settings.horizon {
            let next = self.model.step(&self.xbar[k], &self.ubar[k], k0 + k)?;
            defect = defect.max((next - self.xbar[k + 1]).amax());
        }
        Ok(defect)
    }

    /// The converged-warm-start test (see the type-level section *Converged warm start*):
    /// rolls the warm start's inputs out from `x0` into `roll_x`, and when that plan is
    /// feasible and its reduced gradient (one adjoint sweep) bounds the Gauss-Newton step
    /// below the convergence test, makes it the iterate and returns its (cost, gradient
    /// infinity norm). `None` leaves the iterate untouched (any model error included: the
    /// SQP then meets it, or not, on its own path).
    #[inline(always)]
    // Negated comparisons so that a NaN fails the test.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn converged_plan(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
        rolled: bool,
    ) -> Option<(f64, f64)> {
        let exit = self.exit_gains?;
        let s = &self.settings;
        let n = s.horizon;
        // Forward: the single-shooting rollout (zero defects), unless the iterate is that
        // rollout with its tapes already (`rolled`: the feedback warm start made it).
        if rolled {
            self.roll_x.copy_from_slice(&self.xbar);
        } else {
            self.roll_x[0] = *x0;
            for k in 0..n {
                self.roll_x[k + 1] = self
                    .model
                    .step_taped(
                        &self.roll_x[k],
                        &self.ubar[k],
                        k0 + k,
                        &mut self.roll_tape[k],
                    )
                    .ok()?;
            }
        }
        let mut x_size = x0.amax();
        let mut u_size: f64 = 0.0;
        for k in 0..n {
            x_size = x_size.max(self.roll_x[k + 1].amax());
            u_size = u_size.max(self.ubar[k].amax());
        }
        // The QP from this plan must have the zero step feasible: inputs, box, terminal set.
        if let Some(p) = &self.constraints.input
            && !self
                .ubar
                .iter()
                .all(|u| p.margin(&(u + self.input_shift)) >= 0.0)
        {
            return None;
        }
        let violation = self.trajectory_state_violation(&self.roll_x, r);
        if violation.is_nan() || violation > 0.0 {
            return None;
        }
        // The largest step bounds that pass the SQP's test dz <= tol (1 + ||z + dz||_inf),
        // with ||z + dz|| >= ||z|| - bound; and the largest reduced-gradient norm whose
        // 2-norm bounds pass it.
        let tol = s.step_tolerance;
        let u_max = tol * (1.0 + u_size) / (1.0 + tol);
        let x_max = tol * (1.0 + x_size) / (1.0 + tol);
        let g_max = (u_max / exit.gain_u).min(x_max / exit.gain_x);
        let g_max_sq = g_max * g_max;
        // Backward: the adjoint sweep, stopped as soon as neither test can pass (the tail,
        // least optimal after the shift, comes first).
        let mut lambda = mul(&s.p, &(self.roll_x[n] - r.x[n])) * 2.0;
        let (mut g_sq, mut g_inf, mut du0_inf) = (0.0f64, 0.0f64, 0.0f64);
        for k in (0..n).rev() {
            let adj = self
                .model
                .step_adjoint_taped(
                    &self.roll_x[k],
                    &self.ubar[k],
                    k0 + k,
                    &lambda,
                    &self.roll_tape[k],
                )
                .ok()?;
            let g = mul(&s.r, &(self.ubar[k] - r.u[k])) * 2.0 + adj.u;
            g_sq += g.norm_squared();
            g_inf = g_inf.max(g.amax());
            let du0 = mul(&exit.step_r, &g);
            du0_inf = du0_inf.max(du0.amax());
            self.roll_du[k] = du0;
            // du0_inf is part of the component test's bound, g_sq of the 2-norm test's.
            if g_sq.is_nan() || (g_sq > g_max_sq && !(du0_inf <= u_max)) {
                return None;
            }
            lambda = mul(&s.q, &(self.roll_x[k] - r.x[k])) * 2.0 + adj.x;
        }
        if g_sq > g_max_sq {
            if !self.step_passes_by_components(x0, k0, r, &exit, g_sq, du0_inf, u_max, x_max) {
                return None;
            }
            #[cfg(test)]
            {
                self.exit_counts.by_components += 1;
            }
        } else {
            #[cfg(test)]
            {
                self.exit_counts.by_norm += 1;
            }
        }
        // The cost only for a plan that is returned (Nmpc::cost, on the new iterate).
        std::mem::swap(&mut self.xbar, &mut self.roll_x);
        Some((self.cost(r), g_inf))
    }

    /// The converged-warm-start test in the SQP's own norm (the largest component), for a
    /// rolled-out plan whose 2-norm bounds did not pass (see the type-level section
    /// *Converged warm start*). The Gauss-Newton step's input part is du = du0 + delta,
    /// du0 = -(2R)^-1 g in `roll_du`: with the condensed Hessian H = 2R + M^T M (M = the
    /// weighted input-to-state sensitivities, sqrt(2) W^(1/2) G), delta = -H^-1 M^T y with
    /// y = M du0, so ||delta||_2 <= ||y|| / (2 sqrt(2 lambda_min(R))) and
    /// ||G delta||_2 <= ||y|| / sqrt(2 lambda_min(Q, P)). y comes from one more rollout
    /// (of u + du0). The unconstrained step is the QP's when it stays inside the input
    /// faces, the state box and the terminal ellipsoid, checked with those margins.
    #[inline(always)]
    // Negated comparisons so that a NaN fails the test.
    #[allow(clippy::too_many_arguments, clippy::neg_cmp_op_on_partial_ord)]
    fn step_passes_by_components(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
        exit: &ExitBounds<NU>,
        g_sq: f64,
        du0_inf: f64,
        u_max: f64,
        x_max: f64,
    ) -> bool {
        let s = &self.settings;
        let n = s.horizon;
        // G du0 from the rollout of u + du0 less the rollout of u: the remainder is of
        // second order in a step already at the tolerance (relative size about the
        // tolerance); SECANT_MARGIN covers it many times over.
        let mut x = *x0;
        let (mut y_sq, mut dx0_inf) = (0.0f64, 0.0f64);
        for k in 0..n {
            let Ok(next) = self
                .model
                .step(&x, &(self.ubar[k] + self.roll_du[k]), k0 + k)
            else {
                return false;
            };
            x = next;
            let d = x - self.roll_x[k + 1];
            let w = if k + 1 < n { &s.q } else { &s.p };
            y_sq += 2.0 * d.dot(&mul(w, &d));
            dx0_inf = dx0_inf.max(d.amax());
            self.roll_dx[k + 1] = d;
        }
        let y = y_sq.sqrt() * SECANT_MARGIN;
        let du_rest = y / (2.0 * (2.0 * exit.lr).sqrt());
        let dx_rest = y / (2.0 * exit.lx).sqrt();
        let bound_u = du0_inf + du_rest;
        let bound_x = (dx0_inf + dx_rest).min(exit.gain_x * g_sq.sqrt());
        if !(bound_u <= u_max && bound_x <= x_max) {
            return false;
        }
        // The unconstrained step is the QP's only if the QP's constraints let it be.
        let fits = self.unconstrained_step_fits(r, du_rest, dx_rest);
        #[cfg(test)]
        if !fits {
            self.exit_counts.refused_by_constraints += 1;
        }
        fits
    }

    /// Whether every step within `du_rest` (inputs, 2-norm) of `roll_du` and within
    /// `dx_rest` (states, per stage) of `roll_dx` stays inside the input faces, the state
    /// box and the terminal ellipsoid.
    #[inline(always)]
    // Negated comparisons so that a NaN fails the test.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn unconstrained_step_fits(&self, r: &Reference<NX, NU>, du_rest: f64, dx_rest: f64) -> bool {
        let n = self.settings.horizon;
        if let Some(p) = &self.constraints.input {
            for k in 0..n {
                let u = self.ubar[k] + self.input_shift + self.roll_du[k];
                for ((a, h), a_norm) in p.faces().zip(&self.face_norms) {
                    if !(a.dot(&u) + a_norm * du_rest <= h) {
                        return false;
                    }
                }
            }
        }
        if let Some(b) = &self.constraints.state_box {
            for k in 1..=n {
                let x = self.roll_x[k] + self.roll_dx[k];
                for j in 0..NX {
                    if !(x[j] - dx_rest >= b.lower[j] && x[j] + dx_rest <= b.upper[j]) {
                        return false;
                    }
                }
            }
        }
        if let Some(t) = &self.constraints.terminal {
            let e = self.roll_x[n] + self.roll_dx[n] - r.x[n];
            let reach = (self.terminal_lt * e).norm() + self.terminal_lt_norm * dx_rest;
            if !(reach <= t.alpha.sqrt()) {
                return false;
            }
        }
        true
    }

    /// Linearises every stage at the current iterate and fills the QP in the step variables.
    /// Returns the largest dynamics defect of the iterate. (Always inlined, as the other
    /// per-iteration helpers: so that it is part of the SQP loop's AVX2 build.)
    #[inline(always)]
    fn build_qp(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
    ) -> Result<f64, Error> {
        let n = self.settings.horizon;
        let mut defect: f64 = (x0 - self.xbar[0]).amax();
        for k in 0..n {
            let lin = self.model.linearize(&self.xbar[k], &self.ubar[k], k0 + k)?;
            self.qp.a[k] = lin.a;
            self.qp.b[k] = lin.b;
            self.qp.c[k] = lin.value - self.xbar[k + 1];
            defect = defect.max(self.qp.c[k].amax());
        }
        self.qp.x0 = x0 - self.xbar[0];
        let s = &self.settings;
        for k in 0..n {
            self.qp.qv[k] = mul(&s.q, &(self.xbar[k] - r.x[k])) * 2.0;
            self.qp.rv[k] = mul(&s.r, &(self.ubar[k] - r.u[k])) * 2.0;
        }
        self.qp.qv[n] = mul(&s.p, &(self.xbar[n] - r.x[n])) * 2.0;
        if let Some(p) = &self.constraints.input {
            let m = p.num_faces();
            for k in 0..n {
                let u = self.ubar[k] + self.input_shift;
                for (i, (a, h)) in p.faces().enumerate() {
                    self.qp.input_bounds[k * m + i] = h - a.dot(&u);
                }
            }
        }
        if let Some(b) = &self.constraints.state_box {
            for k in 0..n {
                self.qp.state_lower[k] = b.lower - self.xbar[k + 1];
                self.qp.state_upper[k] = b.upper - self.xbar[k + 1];
            }
        }
        if self.constraints.terminal.is_some() {
            self.qp.terminal_center = r.x[n] - self.xbar[n];
        }
        Ok(defect)
    }

    /// Solves the OCP from state `x0` at absolute sample `k0`.
    ///
    /// # Errors
    /// Non-finite `x0` or reference, a reference of the wrong length
    /// ([`Error::DimensionMismatch`]), a model error along the prediction, an infeasible QP
    /// ([`Error::Infeasible`]) or a failed QP ([`Error::QpFailed`]).
    ///
    /// # Allocation
    /// None in this layer after the first call; see the type-level notes on the backend.
    pub fn solve(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
    ) -> Result<SolveInfo, Error> {
        #[cfg(target_arch = "x86_64")]
        {
            if control_core::avx2_fma() {
                #[allow(unsafe_code)]
                // SAFETY: the CPU reported AVX2 and FMA (`control_core::avx2_fma`).
                return unsafe { self.solve_avx2(x0, k0, r) };
            }
        }
        self.solve_portable(x0, k0, r)
    }

    /// The SQP loop compiled for AVX2 + FMA (the same operations in the same order, so
    /// the same results; see `control_core::avx2_fma`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn solve_avx2(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
    ) -> Result<SolveInfo, Error> {
        self.solve_portable(x0, k0, r)
    }

    #[inline(always)]
    fn solve_portable(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        r: &Reference<NX, NU>,
    ) -> Result<SolveInfo, Error> {
        let start = Instant::now();
        control_core::check_finite("NMPC initial state", x0.as_slice())?;
        let n = self.settings.horizon;
        r.validate(n)?;
        let warm = self.has_solution && self.settings.warm_start;
        // The gains are used once: a solve that fails leaves none for the next.
        let gains = self.gain_shift.take();
        let (shift, rolled) = self.initial_guess(x0, k0, r, gains)?;
        // The test is tried when the last warm start was near its answer: warm starts
        // drift with the problem, and one whose predecessor needed a large first step (a
        // reference or operating point moving every sample) fails it every time.
        if warm
            && self.warm_was_near
            && let Some((cost, gradient)) = self.converged_plan(x0, k0, r, rolled)
        {
            self.warm_was_near = true;
            // No QP was solved: the solver's gains are now a further shift behind.
            self.gain_shift = gains.map(|g| g + shift);
            self.steps_last = 0;
            let info = SolveInfo {
                status: SolveStatus::Converged,
                sqp_iterations: 0,
                qp_iterations: 0,
                cost,
                constraint_violation: 0.0,
                kkt_residual: gradient,
                time: start.elapsed(),
            };
            self.last = Some(info);
            return Ok(info);
        }
        let max_iter = match self.settings.mode {
            SqpMode::Full => self.settings.max_sqp_iter,
            SqpMode::RealTimeIteration => 1,
        };
        let mut status = SolveStatus::MaxIterations;
        let mut qp_iterations = 0u32;
        let mut kkt = f64::INFINITY;
        let mut best_merit = f64::INFINITY;
        let mut iterations = 0;
        let mut qp_early = false;
        let mut known_defect = None;
        // The cost of a plan the converged-plan test returned (no defect, feasible).
        let mut confirmed = None;
        for it in 0..max_iter {
            let defect = self.build_qp(x0, k0, r).map_err(|e| diverged(it, e))?;
            let info = match self.solver.solve(&self.qp, &mut self.step) {
                Err(e @ Error::Infeasible { .. }) => {
                    return Err(self.explain_infeasible(e));
                }
                r => r?,
            };
            qp_iterations += info.iterations;
            qp_early |= matches!(
                info.status,
                QpStatus::MaxIterations | QpStatus::TimeLimit | QpStatus::InsufficientProgress
            );
            iterations = it + 1;
            // States and inputs are judged against their own sizes: a single norm over
            // both let a large state (a position of 1e10) hide an input step of 1e3.
            let (mut dx, mut x_size, mut du, mut u_size) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let mut hdz: f64 = 0.0;
            for k in 0..=n {
                dx = dx.max(self.step.x[k].amax());
                x_size = x_size.max((self.xbar[k] + self.step.x[k]).amax());
                hdz = hdz.max(mul(&self.qp.q[k], &self.step.x[k]).amax());
                if k < n {
                    du = du.max(self.step.u[k].amax());
                    u_size = u_size.max((self.ubar[k] + self.step.u[k]).amax());
                    hdz = hdz.max(mul(&self.qp.r[k], &self.step.u[k]).amax());
                }
            }
            kkt = hdz;
            let tol = self.settings.step_tolerance;
            let converged = dx <= tol * (1.0 + x_size) && du <= tol * (1.0 + u_size);
            if it == 0 {
                let near = tol.sqrt();
                self.warm_was_near = dx <= near * (1.0 + x_size) && du <= near * (1.0 + u_size);
            }
            if converged && self.settings.mode == SqpMode::Full {
                // The Gauss-Newton step from this iterate is below tolerance: the iterate is
                // the answer (as a KKT test before the step would have found), and its
                // defects are the ones just linearised, so no second rollout is needed.
                status = SolveStatus::Converged;
                known_defect = Some(defect);
                break;
            }
            if !converged && self.settings.mode == SqpMode::Full {
                // The SQP goes on past this iterate: its exact-penalty merit competes for the
                // best (kept for early exits); a real-time iteration never falls back. Its cost
                // and margins are those of the QP just built at it.
                let mu = 1e3 * (1.0 + self.settings.q.amax());
                let (cost, path) = self.linearised_cost_and_violation(r);
                let merit = cost + mu * (defect + path);
                if merit < best_merit {
                    best_merit = merit;
                    self.best_x.copy_from_slice(&self.xbar);
                    self.best_u.copy_from_slice(&self.ubar);
                }
            }
            for k in 0..=n {
                self.xbar[k] += self.step.x[k];
                if k < n {
                    self.ubar[k] += self.step.u[k];
                }
            }
            if converged {
                status = SolveStatus::Converged;
                break;
            }
            if self.settings.mode == SqpMode::RealTimeIteration {
                status = SolveStatus::RealTimeIteration;
                break;
            }
            // A step this small puts the SQP in its fast local convergence: the next step
            // is likely below the tolerance, which the rollout-and-adjoint test confirms
            // for less than a linearisation and a QP.
            let near = tol.sqrt();
            // The same when the last solve's answer lay no more steps from its start than
            // this iterate: warm starts of a steady problem converge alike, and the
            // paper's loop answers in one step from a large one (its second steps are
            // 1e-8 after first ones of 1e-2, relative).
            let likely = (dx <= near * (1.0 + x_size) && du <= near * (1.0 + u_size))
                || it + 1 >= self.steps_last;
            if self.exit_gains.is_some()
                && likely
                && let Some((c, g)) = self.converged_plan(x0, k0, r, false)
            {
                status = SolveStatus::Converged;
                kkt = g;
                confirmed = Some(c);
                break;
            }
            if let Some(budget) = self.settings.time_budget
                && start.elapsed() >= budget
            {
                status = SolveStatus::TimeLimit;
                break;
            }
        }
        // Final feasibility of the returned trajectory (already known for an iterate
        // returned unchanged after its linearisation).
        let defect = match known_defect.or(confirmed.map(|_| 0.0)) {
            Some(d) => d,
            None => self
                .rollout_defect(x0, k0)
                .map_err(|e| diverged(iterations, e.into()))?,
        };
        // The cost and the path violation of the returned plan (from the QP's data when the
        // plan is the iterate the QP was built at).
        let (mut cost, path) = if let Some(c) = confirmed {
            (c, 0.0)
        } else if known_defect.is_some() {
            self.linearised_cost_and_violation(r)
        } else {
            (self.cost(r), self.path_violation(r))
        };
        let mut violation = defect.max(path);
        if matches!(status, SolveStatus::MaxIterations | SolveStatus::TimeLimit) {
            let mu = 1e3 * (1.0 + self.settings.q.amax());
            if cost + mu * violation > best_merit {
                self.xbar.copy_from_slice(&self.best_x);
                self.ubar.copy_from_slice(&self.best_u);
                violation = self.rollout_defect(x0, k0)?.max(self.path_violation(r));
                cost = self.cost(r);
            }
        }
        self.has_solution = true;
        // Every path here solved at least one QP, the last one at (or one step before) the
        // returned plan: its gains serve the next warm start.
        self.gain_shift = Some(0);
        // Steps applied to reach the answer: all of them when the exit test confirmed the
        // last iterate, all but the last (below tolerance, not applied) otherwise.
        self.steps_last = match (status, confirmed) {
            (SolveStatus::Converged, Some(_)) => iterations,
            (SolveStatus::Converged, None) => iterations.saturating_sub(1),
            _ => usize::MAX,
        };
        // A QP that stopped early is reported whatever the SQP's own verdict: a converged
        // SQP or a real-time iteration whose step came from an unfinished QP is not the
        // plan it claims to be (the real-time iteration applies that step as it is).
        if qp_early
            && matches!(
                status,
                SolveStatus::Converged | SolveStatus::RealTimeIteration
            )
        {
            status = SolveStatus::QpNotConverged;
        }
        let info = SolveInfo {
            status,
            sqp_iterations: iterations,
            qp_iterations,
            cost,
            constraint_violation: violation,
            kkt_residual: kkt,
            time: start.elapsed(),
        };
        self.last = Some(info);
        Ok(info)
    }
}

/// The factor on the secant estimate of G du0 in the component test
/// (`Nmpc::step_passes_by_components`).
const SECANT_MARGIN: f64 = 2.0;

/// How many converged-warm-start exits passed by the 2-norm bounds and by the component
/// test, and how many component tests the QP's constraints refused.
#[cfg(test)]
#[derive(Debug, Clone, Copy, Default)]
struct ExitCounts {
    by_norm: usize,
    by_components: usize,
    refused_by_constraints: usize,
}

/// What the converged-warm-start test takes from the weights (see `exit_gains`).
#[derive(Debug, Clone, Copy)]
struct ExitBounds<const NU: usize> {
    /// ||du||_2 <= gain_u ||g||_2.
    gain_u: f64,
    /// ||dx_k||_2 <= gain_x ||g||_2.
    gain_x: f64,
    /// A lower bound of lambda_min(R), on the safe side of the eigenvalue's rounding.
    lr: f64,
    /// A lower bound of lambda_min of the state weights on x_1..x_N (Q, and P at N).
    lx: f64,
    /// -(2R)^-1: the input step that minimises the QP's model without its state cost.
    step_r: SMatrix<f64, NU, NU>,
}

/// The converged-warm-start gains (||du|| <= g_u ||g||, ||dx_k|| <= g_x ||g||), from the
/// smallest eigenvalues of R and of the state weights on x_1..x_N (Q for k < N, P at N),
/// and -(2R)^-1 for the largest-component test; `None` when the exit is off or a weight
/// is singular.
fn exit_gains<const NX: usize, const NU: usize>(
    s: &NmpcSettings<NX, NU>,
) -> Option<ExitBounds<NU>> {
    if !s.early_exit {
        return None;
    }
    // Eigenvalues are accurate to about eps ||W||; the margin keeps the bounds on the safe
    // side of that.
    let lower = |w: f64, norm: f64| w - 1e-12 * norm;
    let lr = lower(min_symmetric_eigenvalue(&s.r), s.r.amax() * NU as f64);
    let mut lx = lower(min_symmetric_eigenvalue(&s.p), s.p.amax() * NX as f64);
    if s.horizon > 1 {
        lx = lx.min(lower(
            min_symmetric_eigenvalue(&s.q),
            s.q.amax() * NX as f64,
        ));
    }
    if !(lr > 0.0 && lx > 0.0) {
        return None;
    }
    let step_r = -(s.r * 2.0).try_inverse()?;
    step_r.iter().all(|v| v.is_finite()).then_some(ExitBounds {
        gain_u: 1.0 / (2.0 * lr),
        gain_x: 1.0 / (2.0 * (lr * lx).sqrt()),
        lr,
        lx,
        step_r,
    })
}

/// A model failure at SQP iteration `it` >= 1 comes from an iterate the Gauss-Newton steps
/// produced: it is reported as a diverged iterate. At iteration 0 (the initial guess from
/// the measured state) the model's own error stands.
fn diverged(it: usize, e: Error) -> Error {
    match e {
        Error::Core(
            source @ (control_core::Error::NonFinite { .. }
            | control_core::Error::OutOfDomain { .. }),
        ) if it > 0 => Error::DivergedIterate {
            iteration: it,
            source,
        },
        other => other,
    }
}

impl<M, const NX: usize, const NU: usize, S> Nmpc<M, NX, NU, S> {
    /// The diagnosis of an infeasible QP subproblem, with state-box values in the user's
    /// coordinates (the QP is posed on steps from the linearisation trajectory).
    fn explain_infeasible(&self, e: Error) -> Error {
        match crate::qp::diagnose_infeasibility(&self.qp, "NMPC QP subproblem", e) {
            Error::InfeasibleConstraint {
                what,
                mut violation,
            } => {
                if violation.family == crate::ConstraintFamily::StateBox {
                    let offset = self.xbar[violation.stage][violation.index];
                    violation.value = violation.value.map(|v| v + offset);
                    violation.bound = violation.bound.map(|b| b + offset);
                }
                Error::InfeasibleConstraint { what, violation }
            }
            other => other,
        }
    }
}

impl<M, const NX: usize, const NU: usize, S> Policy for Nmpc<M, NX, NU, S>
where
    M: Linearize<NX, NU>,
    S: OcpQpSolver<NX, NU>,
{
    type Obs = SVector<f64, NX>;
    type Ref = Reference<NX, NU>;
    type Out = SVector<f64, NU>;
    type Error = Error;

    /// Solves from the observed state at the internal sample counter (advanced per call)
    /// and returns the first input u_0.
    fn act(&mut self, x: &Self::Obs, reference: &Self::Ref) -> Result<Self::Out, Error> {
        // The counter advances by the samples since the last solve (one unless a wrapper
        // held the plan, `set_samples_since_solve`).
        let k = (self.k + self.warm_shift).saturating_sub(1);
        self.k = k;
        self.solve(x, k, reference)?;
        self.k += 1;
        Ok(self.ubar[0])
    }

    fn reset(&mut self) {
        Nmpc::reset(self);
    }
}

impl<M, const NX: usize, const NU: usize, S> Predictive for Nmpc<M, NX, NU, S>
where
    M: Linearize<NX, NU>,
    S: OcpQpSolver<NX, NU>,
{
    fn planned_outputs(&self) -> &[SVector<f64, NU>] {
        if self.has_solution { &self.ubar } else { &[] }
    }

    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        if !self.has_solution {
            return None;
        }
        self.xbar.get(i).map(|x| x.as_slice())
    }

    /// The next warm start shifts the plan by `samples` ([`Nmpc::set_samples_since_solve`]).
    fn resume_after(&mut self, samples: usize) {
        self.set_samples_since_solve(samples);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use control_core::rng::SplitMix64;
    use control_core::{DiscreteDynamics, Rk4};
    use nalgebra::Vector5;
    use rov_alloc::ThrusterLayout;
    use rov_model::{Rov5Dof, VelocityErrorDynamics};

    type Inner = Nmpc<Rk4<VelocityErrorDynamics<Rov5Dof, 5>>, 5, 5>;

    #[derive(Clone)]
    struct DoubleIntegrator;
    impl control_core::ContinuousDynamics<2, 1> for DoubleIntegrator {
        fn derivative(
            &self,
            x: &SVector<f64, 2>,
            u: &SVector<f64, 1>,
            _t: f64,
        ) -> Result<SVector<f64, 2>, control_core::Error> {
            Ok(SVector::<f64, 2>::new(x[1], u[0]))
        }
    }
    impl control_core::ContinuousJacobian<2, 1> for DoubleIntegrator {}

    /// A double integrator (0.1 s, one RK4 sub-step) with Q = I, R = 0.1 I, P = 10 I and
    /// no constraints, over `horizon` samples.
    fn double_integrator(horizon: usize) -> Nmpc<Rk4<DoubleIntegrator>, 2, 1> {
        let model = Rk4::new(DoubleIntegrator, 0.1, 1).unwrap();
        Nmpc::new(
            model,
            NmpcSettings {
                horizon,
                q: SMatrix::identity(),
                r: SMatrix::identity() * 0.1,
                p: SMatrix::identity() * 10.0,
                ..Default::default()
            },
            NmpcConstraints::default(),
        )
        .unwrap()
    }

    fn inner(early_exit: bool, tol: f64) -> Inner {
        let nu_d = Vector5::new(0.13, 0.0, -0.04, 0.0, -0.02);
        let err = VelocityErrorDynamics::new(Rov5Dof::paper(), nu_d, Vector5::zeros()).unwrap();
        let shift = *err.feed_forward();
        let constraints = NmpcConstraints {
            input: Some(ThrusterLayout::paper().feasible_tau_polytope().unwrap()),
            ..Default::default()
        };
        let settings = NmpcSettings {
            early_exit,
            step_tolerance: tol,
            ..Default::default()
        };
        let mut nmpc = Nmpc::new(Rk4::new(err, 0.5, 1).unwrap(), settings, constraints).unwrap();
        nmpc.set_input_shift(shift).unwrap();
        nmpc
    }

    /// Along a closed loop with disturbances of every size (none, 1e-9 .. 1e-2 m/s per
    /// sample), every early exit returns a plan at which the full solve's first
    /// Gauss-Newton step (the QP built and solved there) passes the SQP's convergence test,
    /// and the plan equals, within the tolerance, what the SQP without the exit returns
    /// from the same warm start.
    #[test]
    fn an_early_exit_returns_a_plan_the_sqp_would_stop_at() {
        for tol in [1e-7, 2e-6] {
            let mut a = inner(true, tol);
            let mut b = inner(false, tol);
            assert!(a.early_exit_active() && !b.early_exit_active());
            let r = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
            let mut rng = SplitMix64::new(7);
            let mut e = Vector5::new(-0.3, 0.1, 0.05, 0.02, 0.03);
            let (mut exits, mut full) = (0, 0);
            for k in 0..400 {
                // The same warm start for both.
                b.xbar.clone_from(&a.xbar);
                b.ubar.clone_from(&a.ubar);
                b.has_solution = a.has_solution;
                let ia = a.solve(&e, k, &r).unwrap();
                let ib = b.solve(&e, k, &r).unwrap();
                assert_eq!(ia.status, SolveStatus::Converged, "{ia:?}");
                assert!(ib.sqp_iterations >= 1);
                let u_size = a.ubar.iter().fold(0.0f64, |m, u| m.max(u.amax()));
                let x_size = a.xbar.iter().fold(0.0f64, |m, x| m.max(x.amax()));
                if ia.sqp_iterations == 0 {
                    exits += 1;
                    assert_eq!(ia.qp_iterations, 0);
                    assert!(k > 0, "a cold start never exits");
                    // The rolled-out plan has no defect.
                    assert!(a.rollout_defect(&e, k).unwrap() <= 1e-15 * (1.0 + x_size));
                } else {
                    full += 1;
                }
                // Every converged plan (the early exit's, the in-loop test's and the SQP's
                // own) is one at which the QP step built and solved there is below the
                // tolerance.
                a.build_qp(&e, k, &r).unwrap();
                a.solver.solve(&a.qp, &mut a.step).unwrap();
                let dx = a.step.x.iter().fold(0.0f64, |m, d| m.max(d.amax()));
                let du = a.step.u.iter().fold(0.0f64, |m, d| m.max(d.amax()));
                assert!(du <= tol * (1.0 + u_size), "du {du:e} at sample {k}");
                assert!(dx <= tol * (1.0 + x_size), "dx {dx:e} at sample {k}");
                // Within the tolerance of the SQP's own answer from the same warm start.
                for (ua, ub) in a.ubar.iter().zip(&b.ubar) {
                    assert!(
                        (ua - ub).amax() <= 10.0 * tol * (1.0 + u_size),
                        "sample {k}: {:e}",
                        (ua - ub).amax()
                    );
                }
                // The plant: the model, plus on samples 150-169 and 250-254 a disturbance of
                // a random decade (1e-9 .. 1e-2); in between the error decays to rest.
                let decade = rng.below(8) as i32;
                let pushed = (150..170).contains(&k) || (250..255).contains(&k);
                let size = if pushed { 10f64.powi(-decade - 2) } else { 0.0 };
                let d = Vector5::from_fn(|_, _| rng.uniform_in(-size, size));
                e = a.model().step(&e, &a.ubar[0], k).unwrap() + d;
            }
            assert!(
                exits > 20 && full > 20,
                "tol {tol:e}: {exits} exits, {full} full solves"
            );
            // Both tests let exits through (the component test where the 2-norm bound is
            // too loose), and the asserts above held for each.
            let c = a.exit_counts;
            assert!(c.by_norm > 0 && c.by_components > 0, "tol {tol:e}: {c:?}");
        }
    }

    /// The paper's inner loop with two more constraints that bind: two faces that cap the
    /// surge force within 4 N of the feed-forward (the plan rests on one of them while the
    /// reference asks for a surge error it cannot hold) and a terminal ellipsoid. Every
    /// early exit returns a plan at which the QP built and solved there has its step below
    /// the SQP's test, and the component test lets exits through once the face lets go.
    /// (Its refusal where a face would cut the step: the next test.)
    #[test]
    fn the_component_test_holds_with_active_constraints() {
        const CAP: f64 = 0.004;
        let tol = 2e-6;
        let nu_d = Vector5::new(0.13, 0.0, -0.04, 0.0, -0.02);
        let err = VelocityErrorDynamics::new(Rov5Dof::paper(), nu_d, Vector5::zeros()).unwrap();
        let shift = *err.feed_forward();
        let thrusters = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
        let mut normals = thrusters.normals().to_vec();
        let mut bounds = thrusters.bounds().to_vec();
        normals.extend([Vector5::x(), -Vector5::x()]);
        bounds.extend([shift[0] + CAP, CAP - shift[0]]);
        let settings = NmpcSettings {
            step_tolerance: tol,
            ..Default::default()
        };
        let constraints = NmpcConstraints {
            input: Some(Polytope::new(normals, bounds).unwrap()),
            terminal: Some(TerminalConstraint {
                p: settings.p,
                alpha: 300.0 * 0.25f64.powi(2),
            }),
            ..Default::default()
        };
        let mut nmpc: Inner =
            Nmpc::new(Rk4::new(err, 0.5, 1).unwrap(), settings, constraints).unwrap();
        nmpc.set_input_shift(shift).unwrap();
        // First a surge error the capped force cannot hold (the plan rests on the face),
        // then none.
        let held = Reference::constant(Vector5::x() * 0.05, Vector5::zeros(), 5);
        let rest = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
        let mut e = Vector5::new(-0.3, 0.1, 0.05, 0.02, 0.03);
        let (mut exits, mut on_face) = (0, 0);
        for k in 0..400 {
            let r = if k < 200 { &held } else { &rest };
            let info = nmpc.solve(&e, k, r).unwrap();
            assert_eq!(info.status, SolveStatus::Converged, "{info:?}");
            let u_size = nmpc.ubar.iter().fold(0.0f64, |m, u| m.max(u.amax()));
            let x_size = nmpc.xbar.iter().fold(0.0f64, |m, x| m.max(x.amax()));
            if nmpc.ubar[0][0].abs() > CAP - 1e-9 {
                on_face += 1;
            }
            if info.sqp_iterations == 0 {
                exits += 1;
                nmpc.build_qp(&e, k, r).unwrap();
                nmpc.solver.solve(&nmpc.qp, &mut nmpc.step).unwrap();
                let dx = nmpc.step.x.iter().fold(0.0f64, |m, d| m.max(d.amax()));
                let du = nmpc.step.u.iter().fold(0.0f64, |m, d| m.max(d.amax()));
                assert!(du <= tol * (1.0 + u_size), "du {du:e} at sample {k}");
                assert!(dx <= tol * (1.0 + x_size), "dx {dx:e} at sample {k}");
            }
            e = nmpc.model().step(&e, &nmpc.ubar[0], k).unwrap();
        }
        let c = nmpc.exit_counts;
        eprintln!("{exits} exits, {on_face} samples on the face, {c:?}");
        assert!(on_face > 100, "the face binds on {on_face} samples");
        assert!(exits > 100, "{exits} exits");
        assert!(c.by_components > 0, "{c:?}");
    }

    /// Where the 2-norm bounds fail and the component test passes, a face that leaves the
    /// unconstrained step no room (the plan's surge inputs within 1e-12 kN of two faces)
    /// makes the same test refuse: the QP's step there need not be the unconstrained one.
    #[test]
    fn the_component_test_is_refused_where_a_face_would_cut_the_step() {
        let r = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
        let mut free = inner(true, 2e-6);
        let mut e = Vector5::new(-0.3, 0.1, 0.05, 0.02, 0.03);
        for k in 0..200 {
            free.solve(&e, k, &r).unwrap();
            e = free.model().step(&e, &free.ubar[0], k).unwrap();
        }
        let shift = free.input_shift;
        let surge = free.ubar.iter().map(|u| u[0] + shift[0]);
        let (lo, hi) = surge.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let thrusters = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
        let mut normals = thrusters.normals().to_vec();
        let mut bounds = thrusters.bounds().to_vec();
        normals.extend([Vector5::x(), -Vector5::x()]);
        bounds.extend([hi + 1e-12, 1e-12 - lo]);
        let mut capped: Inner = Nmpc::new(
            free.model().clone(),
            free.settings,
            NmpcConstraints {
                input: Some(Polytope::new(normals, bounds).unwrap()),
                ..Default::default()
            },
        )
        .unwrap();
        capped.set_input_shift(shift).unwrap();
        let (xbar, ubar) = (free.xbar.clone(), free.ubar.clone());
        let mut contrasted = 0;
        // Pushes of growing size off the resting plan: the smallest pass the 2-norm test,
        // larger ones only the component test, the largest neither.
        for decade in 0..40 {
            let push = 1e-9 * 10f64.powf(decade as f64 / 8.0);
            let x0 = e + Vector5::new(push, -push, push, 0.5 * push, -push);
            free.xbar.clone_from(&xbar);
            free.ubar.clone_from(&ubar);
            let before = free.exit_counts;
            let passed = free.converged_plan(&x0, 200, &r, false).is_some();
            if passed && free.exit_counts.by_components > before.by_components {
                capped.xbar.clone_from(&xbar);
                capped.ubar.clone_from(&ubar);
                let refused = capped.exit_counts.refused_by_constraints;
                assert!(
                    capped.converged_plan(&x0, 200, &r, false).is_none(),
                    "push {push:e}"
                );
                assert_eq!(capped.exit_counts.refused_by_constraints, refused + 1);
                contrasted += 1;
            }
        }
        assert!(contrasted > 0, "no push reached the component test");
    }

    /// The exit needs positive definite state weights: with a singular Q it is inactive and
    /// a converged warm start is still checked by a linearisation.
    #[test]
    fn a_singular_state_weight_turns_the_early_exit_off() {
        let mut q = SMatrix::<f64, 5, 5>::identity() * 300.0;
        q[(4, 4)] = 0.0;
        let settings = NmpcSettings::<5, 5> {
            q,
            ..Default::default()
        };
        assert!(exit_gains(&settings).is_none());
        let settings = NmpcSettings::<5, 5> {
            early_exit: false,
            ..Default::default()
        };
        assert!(exit_gains(&settings).is_none());
        // The gains of the defaults (R = 0.01 I, Q = P = 300 I): 1 / (2 0.01) and
        // 1 / (2 sqrt(0.01 * 300)).
        let e = exit_gains(&NmpcSettings::<5, 5>::default()).unwrap();
        approx::assert_relative_eq!(e.gain_u, 50.0, max_relative = 1e-9);
        approx::assert_relative_eq!(e.gain_x, 1.0 / (2.0 * 3f64.sqrt()), max_relative = 1e-9);
        // -(2R)^-1 = -50 I.
        approx::assert_relative_eq!(
            e.step_r,
            SMatrix::<f64, 5, 5>::identity() * -50.0,
            max_relative = 1e-12
        );
    }

    /// A linear model with the discrete Riccati P as terminal weight: the optimal plan is
    /// the LQR law u_k = K (x_k - x_goal) at every stage, and the shifted plan corrected
    /// by the last QP's gains is exactly the optimum from any new initial state, so the
    /// solve's first Gauss-Newton step is zero and it converges on its first QP; the plain
    /// shift needs a second.
    #[test]
    fn the_feedback_warm_start_is_the_optimum_of_a_linear_lqr_problem() {
        let n = 6;
        let model = Rk4::new(DoubleIntegrator, 0.1, 1).unwrap();
        let lin = model
            .linearize(&SVector::zeros(), &SVector::zeros(), 0)
            .unwrap();
        let (q, r) = (
            SMatrix::<f64, 2, 2>::identity(),
            SMatrix::<f64, 1, 1>::identity() * 0.1,
        );
        let lqr = crate::dlqr(&lin.a, &lin.b, &q, &r).unwrap();
        let goal = Reference::constant(SVector::<f64, 2>::new(1.0, 0.0), SVector::zeros(), n);
        let mut iterations = Vec::new();
        for feedback in [WarmStartFeedback::FullSqp, WarmStartFeedback::Off] {
            let settings = NmpcSettings {
                horizon: n,
                q,
                r,
                p: lqr.p,
                warm_start_feedback: feedback,
                // The SQP's own iterations: no rollout-and-adjoint exit in between.
                early_exit: false,
                ..Default::default()
            };
            let mut nmpc = Nmpc::new(model.clone(), settings, NmpcConstraints::default()).unwrap();
            nmpc.solve(&SVector::zeros(), 0, &goal).unwrap();
            // Pushed off the predicted state.
            let x1 = nmpc.xbar[1] + SVector::<f64, 2>::new(0.05, -0.2);
            let info = nmpc.solve(&x1, 1, &goal).unwrap();
            assert_eq!(info.status, SolveStatus::Converged);
            iterations.push(info.sqp_iterations);
            for k in 0..n {
                let law = lqr.k * (nmpc.xbar[k] - goal.x[k]);
                approx::assert_relative_eq!(nmpc.ubar[k], law, epsilon = 1e-9);
            }
        }
        assert_eq!(iterations, [1, 2], "with feedback, without");
    }

    /// Along the paper's inner loop with disturbances of every decade, the warm start
    /// corrected by the last QP's gains gives converged plans (the QP built and solved at
    /// each has its step below the test) in fewer SQP iterations than the plain shift;
    /// the two loops' inputs agree within the tolerance.
    #[test]
    fn the_feedback_warm_start_saves_iterations_on_the_inner_loop() {
        let tol = 1e-7;
        let mut a = inner(true, tol);
        let mut b = inner(true, tol);
        b.settings.warm_start_feedback = WarmStartFeedback::Off;
        let r = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
        let mut rng = SplitMix64::new(11);
        let (mut ea, mut eb) = (Vector5::new(-0.3, 0.1, 0.05, 0.02, 0.03), Vector5::zeros());
        eb.copy_from(&ea);
        let (mut its_a, mut its_b) = (0, 0);
        for k in 0..300 {
            let ia = a.solve(&ea, k, &r).unwrap();
            let ib = b.solve(&eb, k, &r).unwrap();
            assert_eq!(ia.status, SolveStatus::Converged, "{ia:?}");
            assert_eq!(ib.status, SolveStatus::Converged, "{ib:?}");
            its_a += ia.sqp_iterations;
            its_b += ib.sqp_iterations;
            let u_size = a.ubar.iter().fold(0.0f64, |m, u| m.max(u.amax()));
            let x_size = a.xbar.iter().fold(0.0f64, |m, x| m.max(x.amax()));
            a.build_qp(&ea, k, &r).unwrap();
            a.solver.solve(&a.qp, &mut a.step).unwrap();
            let dx = a.step.x.iter().fold(0.0f64, |m, d| m.max(d.amax()));
            let du = a.step.u.iter().fold(0.0f64, |m, d| m.max(d.amax()));
            assert!(du <= tol * (1.0 + u_size), "du {du:e} at sample {k}");
            assert!(dx <= tol * (1.0 + x_size), "dx {dx:e} at sample {k}");
            // The checking QP replaced the solver's gains: the next warm start of `a` uses
            // gains of a QP at its answer, as after a solve that ended on the step test.
            a.gain_shift = Some(0);
            // A push of a random decade (1e-6 .. 1e-2 m/s) every fifth sample.
            let size = if k % 5 == 0 {
                10f64.powi(-(rng.below(5) as i32) - 2)
            } else {
                0.0
            };
            let d = Vector5::from_fn(|_, _| rng.uniform_in(-size, size));
            let (ua, ub) = (a.ubar[0], b.ubar[0]);
            assert!((ua - ub).amax() <= 1e3 * tol * (1.0 + u_size), "sample {k}");
            ea = a.model().step(&ea, &ua, k).unwrap() + d;
            eb = b.model().step(&eb, &ub, k).unwrap() + d;
        }
        assert!(
            its_a < its_b,
            "iterations with feedback {its_a}, without {its_b}"
        );
    }

    /// The feedback is scaled back to the polytope: the largest s in [0, 1] keeping
    /// u + s du inside (a closed form on a box), 0 from outside, 1 without a polytope.
    #[test]
    fn the_feedback_correction_stays_inside_the_input_polytope() {
        let model = Rk4::new(DoubleIntegrator, 0.1, 1).unwrap();
        let boxed = NmpcConstraints {
            input: Some(
                Polytope::new(
                    vec![SVector::from([1.0]), SVector::from([-1.0])],
                    vec![2.0, 1.0],
                )
                .unwrap(),
            ),
            ..Default::default()
        };
        let mut nmpc = Nmpc::new(model.clone(), NmpcSettings::default(), boxed).unwrap();
        let u = SVector::from([0.5]);
        approx::assert_relative_eq!(nmpc.feasible_fraction(&u, &SVector::from([3.0])), 0.5);
        approx::assert_relative_eq!(nmpc.feasible_fraction(&u, &SVector::from([-3.0])), 0.5);
        approx::assert_relative_eq!(nmpc.feasible_fraction(&u, &SVector::from([0.1])), 1.0);
        assert_eq!(
            nmpc.feasible_fraction(&SVector::from([2.5]), &SVector::from([0.1])),
            0.0
        );
        // The polytope bounds the shifted input u + s (s the input shift).
        nmpc.set_input_shift(SVector::from([1.0])).unwrap();
        approx::assert_relative_eq!(nmpc.feasible_fraction(&u, &SVector::from([1.0])), 0.5);
        let free = Nmpc::new(model, NmpcSettings::default(), NmpcConstraints::default()).unwrap();
        assert_eq!(free.feasible_fraction(&u, &SVector::from([1e9])), 1.0);
    }

    /// After `set_samples_since_solve(s)`, the warm start is the last plan shifted by s
    /// samples (inputs past the horizon hold the last one, their states rolled out), the
    /// sample counter of `act` moves by s, and the solve after that shifts by one again.
    #[test]
    fn the_warm_start_shifts_by_the_samples_since_the_last_solve() {
        let n = 8;
        let mut nmpc = double_integrator(n);
        let goal = Reference::constant(SVector::<f64, 2>::new(1.0, 0.0), SVector::zeros(), n);
        let x0 = SVector::<f64, 2>::zeros();
        nmpc.act(&x0, &goal).unwrap();
        let (u_old, x_old) = (nmpc.ubar.clone(), nmpc.xbar.clone());
        for shift in [0, 1, 3, n, n + 4] {
            nmpc.ubar.copy_from_slice(&u_old);
            nmpc.xbar.copy_from_slice(&x_old);
            nmpc.set_samples_since_solve(shift);
            let x_now = SVector::<f64, 2>::new(0.05, 0.1);
            nmpc.initial_guess(&x_now, 0, &goal, None).unwrap();
            let s = shift.min(n);
            for k in 0..n {
                assert_eq!(
                    nmpc.ubar[k],
                    u_old[(k + s).min(n - 1)],
                    "shift {shift}, u_{k}"
                );
            }
            assert_eq!(nmpc.xbar[0], x_now);
            for k in 1..=n {
                let expect = if k + s <= n {
                    x_old[k + s]
                } else {
                    nmpc.model
                        .step(&nmpc.xbar[k - 1], &nmpc.ubar[k - 1], k - 1)
                        .unwrap()
                };
                assert_eq!(nmpc.xbar[k], expect, "shift {shift}, x_{k}");
            }
            // Consumed: the next warm start shifts by one.
            assert_eq!(nmpc.warm_shift, 1);
        }
        // The counter: one solve at sample 0, then three samples held.
        nmpc.reset();
        nmpc.act(&x0, &goal).unwrap();
        nmpc.set_samples_since_solve(3);
        nmpc.act(&x0, &goal).unwrap();
        assert_eq!(nmpc.k, 4); // solved at sample 3, next call is sample 4
        nmpc.act(&x0, &goal).unwrap();
        assert_eq!(nmpc.k, 5);
    }

    /// The warm-start test is skipped after a solve whose first step was large, and tried
    /// again once a warm start was near: re-solving the same sample from the same state
    /// (`set_samples_since_solve(0)`, the plan unshifted, so the warm start is the
    /// optimum) takes one SQP iteration right after a far solve, and none after that.
    #[test]
    fn the_warm_start_test_waits_for_a_warm_start_that_was_near() {
        let mut nmpc = double_integrator(5);
        let goal = Reference::constant(SVector::<f64, 2>::new(1.0, 0.0), SVector::zeros(), 5);
        let far = SVector::<f64, 2>::new(-3.0, 0.5);
        let first = nmpc.solve(&far, 0, &goal).unwrap();
        assert!(first.sqp_iterations >= 1);
        assert!(!nmpc.warm_was_near);
        nmpc.set_samples_since_solve(0);
        let again = nmpc.solve(&far, 0, &goal).unwrap();
        assert_eq!(
            again.sqp_iterations, 1,
            "the test is skipped after a far solve"
        );
        assert!(nmpc.warm_was_near);
        nmpc.set_samples_since_solve(0);
        let third = nmpc.solve(&far, 0, &goal).unwrap();
        assert_eq!((third.sqp_iterations, third.qp_iterations), (0, 0));
        approx::assert_relative_eq!(third.cost, again.cost, max_relative = 1e-9);
        // A reset forgets the history: a new warm start is tested again.
        nmpc.reset();
        assert!(nmpc.warm_was_near);
    }

    /// A double integrator resting at its goal with zero inputs: the optimum is the warm
    /// start itself, and the second solve returns it without a QP.
    #[test]
    fn a_resting_double_integrator_exits_at_its_optimum() {
        let mut nmpc = double_integrator(5);
        let goal = Reference::constant(SVector::<f64, 2>::new(1.0, 0.0), SVector::zeros(), 5);
        let at_goal = SVector::<f64, 2>::new(1.0, 0.0);
        let first = nmpc.solve(&at_goal, 0, &goal).unwrap();
        assert!(first.sqp_iterations >= 1);
        let second = nmpc.solve(&at_goal, 1, &goal).unwrap();
        assert_eq!((second.sqp_iterations, second.qp_iterations), (0, 0));
        assert_eq!(second.status, SolveStatus::Converged);
        approx::assert_abs_diff_eq!(second.cost, 0.0, epsilon = 1e-20);
        for u in nmpc.predicted_inputs() {
            approx::assert_abs_diff_eq!(u[0], 0.0, epsilon = 1e-12);
        }
        // Moved off the goal, the warm start is no longer optimal: the SQP runs.
        let moved = nmpc
            .solve(&SVector::<f64, 2>::new(0.9, 0.0), 2, &goal)
            .unwrap();
        assert!(moved.sqp_iterations >= 1);
    }
}

//! Linear (time-varying) MPC with output tracking, posed as one QP.

use crate::common::{check_horizon, check_input_polytope};
use crate::linalg::check_weight;
use crate::qp::{OcpQp, OcpQpSolver, OcpSolution, OcpSolver, OcpStructure, QpSettings, QpStatus};
use crate::{Error, SolveInfo, SolveStatus, StateBox};
use control_core::{Linearize, Policy, Polytope, Predictive};
use nalgebra::{SMatrix, SVector};
use std::time::Instant;

/// Where the LMPC takes its A_k, B_k from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearizationMode {
    /// Linearise once at (x0, u_prev) and use the same A, B, c for every stage (the
    /// paper's outer loop: J frozen at the current pose).
    #[default]
    Frozen,
    /// Linearise each stage along the previous solution shifted by one sample (an LTV MPC;
    /// the first call uses the frozen model along a constant-input rollout).
    AlongPrediction,
}

/// Settings of [`Lmpc`]. `Default`: the project's outer-loop choices (the paper gives
/// none): horizon 10, Q_o = 10 I, R_o = I.
///
/// ```
/// use mpc_core::{LinearizationMode, LmpcSettings};
/// use nalgebra::Matrix3;
/// // Track three outputs over 8 steps, linearising along the shifted plan.
/// let settings = LmpcSettings::<3, 3> {
///     horizon: 8,
///     qo: Matrix3::identity() * 20.0,
///     linearization: LinearizationMode::AlongPrediction,
///     ..Default::default()
/// };
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmpcSettings<const NU: usize, const NY: usize> {
    /// Horizon N. Default 10 (our choice for the outer loop; the paper gives none).
    pub horizon: usize,
    /// Output weight Q_o (symmetric PSD): cost ||C x_k - y_ref,k||^2_Qo for k = 1..N.
    /// Default 10 I (our choice).
    pub qo: SMatrix<f64, NY, NY>,
    /// Input weight R_o (symmetric PD): cost ||u_k - u_ref||^2_Ro for k = 0..N-1.
    /// Default I (our choice).
    pub ro: SMatrix<f64, NU, NU>,
    /// How the model is linearised. Default `Frozen` (the paper's outer loop: J frozen at
    /// the current pose).
    pub linearization: LinearizationMode,
    /// QP solver settings. Default [`QpSettings::default`]: backend
    /// [`crate::qp::QpBackend::Auto`] (the Riccati interior point, clarabel for rate limits
    /// and soft boxes).
    pub qp: QpSettings,
}

impl<const NU: usize, const NY: usize> Default for LmpcSettings<NU, NY> {
    fn default() -> Self {
        Self {
            horizon: 10,
            qo: SMatrix::identity() * 10.0,
            ro: SMatrix::identity(),
            linearization: LinearizationMode::Frozen,
            qp: QpSettings::default(),
        }
    }
}

impl<const NU: usize, const NY: usize> LmpcSettings<NU, NY> {
    /// Checks the settings.
    ///
    /// # Errors
    /// A zero horizon, weights that are not symmetric positive (semi)definite, bad QP settings.
    ///
    /// ```
    /// use mpc_core::LmpcSettings;
    /// use nalgebra::Matrix2;
    /// let mut s = LmpcSettings::<2, 2>::default();
    /// assert!(s.validate().is_ok());
    /// s.ro = Matrix2::new(1.0, 0.0, 0.0, -1.0);      // an indefinite input weight
    /// assert!(s.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        check_horizon(self.horizon)?;
        check_weight("LMPC output weight Qo", &self.qo, false)?;
        check_weight("LMPC input weight Ro", &self.ro, true)?;
        self.qp.validate()
    }
}

/// Constraints of [`Lmpc`] (all optional).
///
/// ```
/// use control_core::Polytope;
/// use mpc_core::LmpcConstraints;
/// use nalgebra::Vector2;
/// // |u_i| <= 0.5 and a rate limit of 0.1 per sample on each input.
/// let constraints = LmpcConstraints::<4, 2> {
///     input: Some(Polytope::symmetric_box(&Vector2::new(0.5, 0.5))?),
///     rate: Some(Vector2::new(0.1, 0.1)),
///     ..Default::default()
/// };
/// assert!(constraints.state_box.is_none());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LmpcConstraints<const NX: usize, const NU: usize> {
    /// Input polytope (a box via `Polytope::from_box`) on every u_k.
    pub input: Option<Polytope<NU>>,
    /// Rate limits |u_k - u_{k-1}| <= d, with u_{-1} the previous applied input.
    pub rate: Option<SVector<f64, NU>>,
    /// State box on x_1..x_N.
    pub state_box: Option<StateBox<NX>>,
    /// `Some(rho)` makes the state box soft: each unit of violation of each entry at each
    /// stage costs rho (an exact L1 penalty: with rho above the box's largest multiplier
    /// the soft problem returns the hard optimum whenever that exists, and otherwise the
    /// least-violation plan instead of an infeasible QP; a measured state outside the box
    /// then no longer makes the LMPC infeasible). `None` (default): hard. A soft box is
    /// solved by clarabel ([`crate::qp::QpBackend::Auto`] chooses it).
    pub state_box_penalty: Option<f64>,
}

/// Linear MPC tracking an output reference (the paper's outer loop, eq. 13-20, is one
/// instance; rendered with KaTeX on docs.rs):
///
/// ```math
/// \min_{u_0, \dots, u_{N-1}} \sum_{k=1}^{N} \lVert C x_k - y^{\mathrm{ref}}_k \rVert^2_{Q_o} + \sum_{k=0}^{N-1} \lVert u_k - u^{\mathrm{ref}} \rVert^2_{R_o}
/// ```
/// subject to
/// ```math
/// \begin{aligned}
/// & x_{k+1} = A_k x_k + B_k u_k + c_k && \\
/// & H u_k \le h && \text{(input polytope)} \\
/// & \lvert u_k - u_{k-1} \rvert \le d && \text{(rate limits, } u_{-1} \text{ the previous input)} \\
/// & \underline{x} \le x_k \le \overline{x} && \text{(state box, hard or soft)}
/// \end{aligned}
/// ```
///
/// # Example
/// A discrete double integrator tracking position 1 with |u| <= 0.5 and |v| <= 0.3:
/// ```
/// use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
/// use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings, StateBox};
/// use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
/// struct Cart;
/// impl DiscreteDynamics<2, 1> for Cart {
///     fn sample_time(&self) -> f64 { 0.1 }
///     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
///         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
///     }
/// }
/// impl Linearize<2, 1> for Cart {
///     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
///         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
///     }
/// }
/// let constraints = LmpcConstraints {
///     input: Some(Polytope::symmetric_box(&Vector1::new(0.5))?),
///     state_box: Some(StateBox { lower: Vector2::new(f64::NEG_INFINITY, -0.3), upper: Vector2::new(f64::INFINITY, 0.3) }),
///     ..Default::default()
/// };
/// let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
/// let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
/// lmpc.solve(&Vector2::zeros(), 0, &[Vector1::new(1.0); 15])?;
/// assert!((lmpc.predicted_inputs()[0][0] - 0.5).abs() < 1e-6); // full acceleration
/// assert!(lmpc.predicted_states().iter().all(|x| x[1] <= 0.3 + 1e-6));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// The model is any [`Linearize`] (for a linear model such as `rov_model::FrozenKinematics`
/// the linearisation is the model itself); the affine term c_k = F(x̄, ū) - A x̄ - B ū makes
/// the QP exact for affine models and a first-order approximation otherwise.
///
/// # Allocation
/// `new` allocates the QP and the trajectories; the first solve builds the solver.
#[doc(alias = "MPC")]
#[doc(alias = "linear MPC")]
pub struct Lmpc<M, const NX: usize, const NU: usize, const NY: usize, S = OcpSolver<NX, NU>> {
    model: M,
    c: SMatrix<f64, NY, NX>,
    settings: LmpcSettings<NU, NY>,
    constraints: LmpcConstraints<NX, NU>,
    u_ref: SVector<f64, NU>,
    u_prev: SVector<f64, NU>,
    solver: S,
    qp: OcpQp<NX, NU>,
    sol: OcpSolution<NX, NU>,
    has_solution: bool,
    k: usize,
    last: Option<SolveInfo>,
}

impl<M, const NX: usize, const NU: usize, const NY: usize> Lmpc<M, NX, NU, NY, OcpSolver<NX, NU>>
where
    M: Linearize<NX, NU>,
{
    /// An LMPC with output matrix `c` (y = C x) and the default QP backend ([`crate::qp::QpBackend`]).
    ///
    /// # Errors
    /// Invalid settings or constraints; non-finite C.
    ///
    /// ```
    /// use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize};
    /// use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// struct Cart;
    /// impl DiscreteDynamics<2, 1> for Cart {
    ///     fn sample_time(&self) -> f64 { 0.1 }
    ///     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    ///         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    ///     }
    /// }
    /// impl Linearize<2, 1> for Cart {
    ///     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    ///         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    ///     }
    /// }
    /// // The output is the position only: C = [1, 0].
    /// let lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), LmpcSettings::default(), LmpcConstraints::default())?;
    /// assert_eq!(lmpc.settings().horizon, 10);
    /// assert!(Lmpc::new(Cart, Matrix1x2::new(f64::NAN, 0.0), LmpcSettings::default(), LmpcConstraints::default()).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn new(
        model: M,
        c: SMatrix<f64, NY, NX>,
        settings: LmpcSettings<NU, NY>,
        constraints: LmpcConstraints<NX, NU>,
    ) -> Result<Self, Error> {
        let solver = OcpSolver::new(settings.qp)?;
        Self::build(model, c, settings, constraints, solver)
    }
}

impl<M, const NX: usize, const NU: usize, const NY: usize, S> Lmpc<M, NX, NU, NY, S>
where
    M: Linearize<NX, NU>,
    S: OcpQpSolver<NX, NU>,
{
    /// The same LMPC solving its QPs with `solver` instead (any [`OcpQpSolver`]: the
    /// project's Riccati backend with other settings, or your own). Its warm start is
    /// dropped: the next solve starts cold.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// // The same problem through Clarabel (an interior-point solver) instead of the
    /// // Riccati backend: the same optimum.
    /// use mpc_core::qp::{ClarabelOcpSolver, ClarabelSettings};
    /// let mut interior = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, lmpc.constraints().clone())?
    ///     .with_qp_solver(ClarabelOcpSolver::new(ClarabelSettings::default())?);
    /// let goal = [Vector1::new(1.0); 15];
    /// lmpc.solve(&Vector2::zeros(), 0, &goal)?;
    /// interior.solve(&Vector2::zeros(), 0, &goal)?;
    /// assert!((lmpc.predicted_inputs()[3][0] - interior.predicted_inputs()[3][0]).abs() < 1e-5);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_qp_solver<S2: OcpQpSolver<NX, NU>>(self, solver: S2) -> Lmpc<M, NX, NU, NY, S2> {
        Lmpc {
            model: self.model,
            c: self.c,
            settings: self.settings,
            constraints: self.constraints,
            u_ref: self.u_ref,
            u_prev: self.u_prev,
            solver,
            qp: self.qp,
            sol: self.sol,
            has_solution: false,
            k: self.k,
            last: self.last,
        }
    }

    /// An LMPC with a given QP backend (five positional arguments;
    /// `Lmpc::new(model, c, settings, constraints)?.with_qp_solver(solver)` is the same).
    ///
    /// # Errors
    /// As [`Lmpc::new`].
    #[deprecated(
        since = "0.1.0",
        note = "use `Lmpc::new(model, c, settings, constraints)?.with_qp_solver(solver)`"
    )]
    pub fn with_solver(
        model: M,
        c: SMatrix<f64, NY, NX>,
        settings: LmpcSettings<NU, NY>,
        constraints: LmpcConstraints<NX, NU>,
        solver: S,
    ) -> Result<Self, Error> {
        Self::build(model, c, settings, constraints, solver)
    }

    // The constructor behind `new` and the deprecated `with_solver`.
    fn build(
        model: M,
        c: SMatrix<f64, NY, NX>,
        settings: LmpcSettings<NU, NY>,
        constraints: LmpcConstraints<NX, NU>,
        solver: S,
    ) -> Result<Self, Error> {
        settings.validate()?;
        control_core::check_finite("LMPC output matrix C", c.as_slice())?;
        if let Some(p) = &constraints.input {
            check_input_polytope(p)?;
        }
        if let Some(b) = &constraints.state_box {
            b.validate()?;
        }
        if let Some(rho) = constraints.state_box_penalty
            && !(rho.is_finite() && rho > 0.0)
        {
            return Err(Error::InvalidSetting {
                name: "LMPC state box penalty",
                value: rho,
                reason: "must be finite and > 0 (None for a hard box)",
            });
        }
        if let Some(d) = &constraints.rate
            && let Some(v) = d.iter().find(|v| v.is_nan() || **v <= 0.0)
        {
            return Err(Error::InvalidSetting {
                name: "LMPC rate limit",
                value: *v,
                reason: "must be > 0",
            });
        }
        let n = settings.horizon;
        let structure = OcpStructure {
            horizon: n,
            input_faces: constraints.input.as_ref().map_or(0, |p| p.num_faces()),
            state_box: constraints.state_box.map_or([false; NX], |b| b.mask()),
            rate_limits: constraints.rate.is_some(),
            terminal_ellipsoid: false,
            soft_state_box: constraints.state_box.is_some()
                && constraints.state_box_penalty.is_some(),
        };
        let mut qp = OcpQp::new(structure);
        qp.soft_penalty = constraints.state_box_penalty.unwrap_or(0.0);
        if let Some(p) = &constraints.input {
            qp.input_normals.copy_from_slice(p.normals());
            for k in 0..n {
                for (i, h) in p.bounds().iter().enumerate() {
                    qp.input_bounds[k * p.num_faces() + i] = *h;
                }
            }
        }
        if let Some(b) = &constraints.state_box {
            for k in 0..n {
                qp.state_lower[k] = b.lower;
                qp.state_upper[k] = b.upper;
            }
        }
        if let Some(d) = constraints.rate {
            qp.rate_limit = d;
        }
        let ctqc = c.transpose() * settings.qo * c * 2.0;
        qp.q[0] = SMatrix::zeros(); // x_0 is fixed: its cost is a constant
        for k in 1..=n {
            qp.q[k] = ctqc;
        }
        for k in 0..n {
            qp.r[k] = settings.ro * 2.0;
        }
        Ok(Self {
            model,
            c,
            settings,
            constraints,
            u_ref: SVector::zeros(),
            u_prev: SVector::zeros(),
            solver,
            qp,
            sol: OcpSolution::new(n),
            has_solution: false,
            k: 0,
            last: None,
        })
    }

    /// The model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The model, mutably (e.g. to re-freeze J at the new pose each sample).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }

    /// The QP backend (e.g. [`crate::OcpSolver::stats`]).
    pub fn solver(&self) -> &S {
        &self.solver
    }

    /// The settings.
    pub fn settings(&self) -> &LmpcSettings<NU, NY> {
        &self.settings
    }

    /// The constraints.
    pub fn constraints(&self) -> &LmpcConstraints<NX, NU> {
        &self.constraints
    }

    /// Sets the input reference u_ref (default 0).
    ///
    /// # Errors
    /// Non-finite values.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// // Hold position 0 against a constant push: the input reference is the force that
    /// // balances it, so the input cost does not fight the hold.
    /// lmpc.set_input_reference(Vector1::new(0.2))?;
    /// assert!(lmpc.set_input_reference(Vector1::new(f64::NAN)).is_err());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn set_input_reference(&mut self, u_ref: SVector<f64, NU>) -> Result<(), Error> {
        control_core::check_finite("LMPC input reference", u_ref.as_slice())?;
        self.u_ref = u_ref;
        Ok(())
    }

    /// Sets u_{-1}, the previously applied input (rate limits and the frozen linearisation).
    ///
    /// # Errors
    /// Non-finite values.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// // With a rate limit of 0.1 per sample, the first input is within 0.1 of u_{-1}.
    /// let rate = LmpcConstraints { rate: Some(Vector1::new(0.1)), ..lmpc.constraints().clone() };
    /// let mut limited = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, rate)?;
    /// limited.set_previous_input(Vector1::new(-0.3))?;
    /// limited.solve(&Vector2::zeros(), 0, &[Vector1::new(1.0); 15])?;
    /// assert!((limited.predicted_inputs()[0][0] - (-0.2)).abs() < 1e-6);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn set_previous_input(&mut self, u_prev: SVector<f64, NU>) -> Result<(), Error> {
        control_core::check_finite("LMPC previous input", u_prev.as_slice())?;
        self.u_prev = u_prev;
        Ok(())
    }

    /// Predicted states x_0..x_N of the last solve.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// lmpc.solve(&Vector2::new(0.2, 0.0), 0, &[Vector1::new(1.0); 15])?;
    /// let xs = lmpc.predicted_states();
    /// assert_eq!(xs.len(), 16);                      // x_0..x_N
    /// assert_eq!(xs[0], Vector2::new(0.2, 0.0));     // starts at the measured state
    /// assert!(xs[15][0] > 0.2);                      // and moves towards the goal
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn predicted_states(&self) -> &[SVector<f64, NX>] {
        &self.sol.x
    }

    /// Predicted inputs u_0..u_{N-1} of the last solve.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// lmpc.solve(&Vector2::zeros(), 0, &[Vector1::new(1.0); 15])?;
    /// let us = lmpc.predicted_inputs();
    /// assert_eq!(us.len(), 15);                      // u_0..u_{N-1}
    /// assert!(us.iter().all(|u| u[0].abs() <= 0.5 + 1e-6)); // inside the input polytope
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn predicted_inputs(&self) -> &[SVector<f64, NU>] {
        &self.sol.u
    }

    /// Statistics of the last solve.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// assert!(lmpc.last_info().is_none());            // nothing solved yet
    /// lmpc.solve(&Vector2::zeros(), 0, &[Vector1::new(1.0); 15])?;
    /// let info = lmpc.last_info().unwrap();
    /// assert_eq!(info.status, mpc_core::SolveStatus::Converged);
    /// assert!(info.qp_iterations >= 1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn last_info(&self) -> Option<&SolveInfo> {
        self.last.as_ref()
    }

    /// Forgets the previous solution, the previous input and the sample counter.
    ///
    /// ```
    /// # use control_core::{DiscreteDynamics, Error as CoreError, Linearization, Linearize, Polytope};
    /// # use mpc_core::{Lmpc, LmpcConstraints, LmpcSettings};
    /// # use nalgebra::{Matrix1x2, Matrix2, Matrix2x1, Vector1, Vector2};
    /// # #[derive(Clone)]
    /// # struct Cart; // x = [position, velocity], u = acceleration, Ts = 0.1 s
    /// # impl DiscreteDynamics<2, 1> for Cart {
    /// #     fn sample_time(&self) -> f64 { 0.1 }
    /// #     fn step(&self, x: &Vector2<f64>, u: &Vector1<f64>, _k: usize) -> Result<Vector2<f64>, CoreError> {
    /// #         Ok(Vector2::new(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]))
    /// #     }
    /// # }
    /// # impl Linearize<2, 1> for Cart {
    /// #     fn linearize(&self, x: &Vector2<f64>, u: &Vector1<f64>, k: usize) -> Result<Linearization<2, 1>, CoreError> {
    /// #         Ok(Linearization { value: self.step(x, u, k)?, a: Matrix2::new(1.0, 0.1, 0.0, 1.0), b: Matrix2x1::new(0.0, 0.1) })
    /// #     }
    /// # }
    /// # let input = Polytope::symmetric_box(&Vector1::new(0.5))?;
    /// # let constraints = LmpcConstraints { input: Some(input), ..Default::default() };
    /// # let settings = LmpcSettings { horizon: 15, qo: nalgebra::Matrix1::new(10.0), ..Default::default() };
    /// # let mut lmpc = Lmpc::new(Cart, Matrix1x2::new(1.0, 0.0), settings, constraints)?;
    /// lmpc.solve(&Vector2::zeros(), 0, &[Vector1::new(1.0); 15])?;
    /// lmpc.reset();                                   // e.g. after the vehicle was moved
    /// assert!(lmpc.last_info().is_none());
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn reset(&mut self) {
        self.has_solution = false;
        self.u_prev = SVector::zeros();
        self.k = 0;
        self.last = None;
    }

    /// Solves from `x0` at absolute sample `k0` against the output reference y_ref,1..y_ref,N.
    /// A QP that stopped before converging (its iteration limit, a stall) is returned as
    /// `Ok` with [`SolveStatus::QpNotConverged`] and the plan it stopped at (its
    /// `constraint_violation` says how far from feasible); [`Policy::act`] refuses it.
    ///
    /// # Errors
    /// Non-finite inputs, `y_ref` not of length N ([`Error::DimensionMismatch`]), model
    /// errors, an infeasible QP ([`Error::InfeasibleConstraint`] naming the constraint,
    /// its stage and entry, or [`Error::Infeasible`] when no relaxation explains it), a
    /// failed QP ([`Error::QpFailed`]).
    pub fn solve(
        &mut self,
        x0: &SVector<f64, NX>,
        k0: usize,
        y_ref: &[SVector<f64, NY>],
    ) -> Result<SolveInfo, Error> {
        let start = Instant::now();
        control_core::check_finite("LMPC initial state", x0.as_slice())?;
        let n = self.settings.horizon;
        if y_ref.len() != n {
            return Err(Error::DimensionMismatch {
                what: "LMPC output reference (one per stage 1..N)",
                expected: n,
                got: y_ref.len(),
            });
        }
        for y in y_ref {
            control_core::check_finite("LMPC output reference", y.as_slice())?;
        }
        // Dynamics.
        let frozen = self.settings.linearization == LinearizationMode::Frozen || !self.has_solution;
        if frozen {
            let lin = self.model.linearize(x0, &self.u_prev, k0)?;
            let c = lin.value - lin.a * x0 - lin.b * self.u_prev;
            for k in 0..n {
                self.qp.a[k] = lin.a;
                self.qp.b[k] = lin.b;
                self.qp.c[k] = c;
            }
        } else {
            // Shift the previous solution and linearise along it.
            let mut xk = *x0;
            for k in 0..n {
                let uk = self.sol.u[(k + 1).min(n - 1)];
                let lin = self.model.linearize(&xk, &uk, k0 + k)?;
                self.qp.a[k] = lin.a;
                self.qp.b[k] = lin.b;
                self.qp.c[k] = lin.value - lin.a * xk - lin.b * uk;
                xk = self.sol.x[(k + 2).min(n)];
            }
        }
        self.qp.x0 = *x0;
        // Cost gradients: -2 C^T Qo y_ref and -2 Ro u_ref.
        let ctq = self.c.transpose() * self.settings.qo * -2.0;
        for k in 1..=n {
            self.qp.qv[k] = ctq * y_ref[k - 1];
        }
        let rv = self.settings.ro * self.u_ref * -2.0;
        for k in 0..n {
            self.qp.rv[k] = rv;
        }
        self.qp.u_prev = self.u_prev;
        let info = match self.solver.solve(&self.qp, &mut self.sol) {
            Err(e @ Error::Infeasible { .. }) => {
                return Err(crate::qp::diagnose_infeasibility(&self.qp, "LMPC QP", e));
            }
            r => r?,
        };
        self.has_solution = true;
        let status = match info.status {
            QpStatus::Solved | QpStatus::AlmostSolved => SolveStatus::Converged,
            QpStatus::MaxIterations | QpStatus::TimeLimit | QpStatus::InsufficientProgress => {
                SolveStatus::QpNotConverged
            }
        };
        // Cost in the user's terms (constant terms included).
        let mut cost = 0.0;
        for k in 1..=n {
            let e = self.c * self.sol.x[k] - y_ref[k - 1];
            cost += (e.transpose() * self.settings.qo * e)[0];
        }
        for u in &self.sol.u {
            let du = u - self.u_ref;
            cost += (du.transpose() * self.settings.ro * du)[0];
        }
        let out = SolveInfo {
            status,
            sqp_iterations: 1,
            qp_iterations: info.iterations,
            cost,
            constraint_violation: self.qp.violation(&self.sol.x, &self.sol.u),
            kkt_residual: self.sol.stationarity,
            time: start.elapsed(),
        };
        self.last = Some(out);
        Ok(out)
    }
}

impl<M, const NX: usize, const NU: usize, const NY: usize, S> Policy for Lmpc<M, NX, NU, NY, S>
where
    M: Linearize<NX, NU>,
    S: OcpQpSolver<NX, NU>,
{
    type Obs = SVector<f64, NX>;
    type Ref = [SVector<f64, NY>];
    type Out = SVector<f64, NU>;
    type Error = Error;

    /// Solves at the internal sample counter, applies u_0 and remembers it as u_{-1} for
    /// the next call. A QP that stopped before converging ([`SolveStatus::QpNotConverged`])
    /// is an error ([`Error::QpFailed`]): its iterate is no plan (it can violate the
    /// constraints by orders of magnitude), and nothing is applied; [`Lmpc::solve`]
    /// returns it with its statistics for a caller that wants to look.
    fn act(&mut self, x: &Self::Obs, reference: &Self::Ref) -> Result<Self::Out, Error> {
        let k = self.k;
        let info = self.solve(x, k, reference)?;
        if info.status != SolveStatus::Converged {
            return Err(Error::QpFailed {
                status: format!(
                    "{:?} (plan violating the constraints by {:e}, not applied)",
                    info.status, info.constraint_violation
                ),
                iterations: info.qp_iterations,
            });
        }
        self.k += 1;
        let u0 = self.sol.u[0];
        self.u_prev = u0;
        Ok(u0)
    }

    fn reset(&mut self) {
        Lmpc::reset(self);
    }
}

impl<M, const NX: usize, const NU: usize, const NY: usize, S> Predictive for Lmpc<M, NX, NU, NY, S>
where
    M: Linearize<NX, NU>,
    S: OcpQpSolver<NX, NU>,
{
    fn planned_outputs(&self) -> &[SVector<f64, NU>] {
        if self.has_solution { &self.sol.u } else { &[] }
    }

    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        if !self.has_solution {
            return None;
        }
        self.sol.x.get(i).map(|x| x.as_slice())
    }
}

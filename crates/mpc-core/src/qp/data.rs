//! The optimal-control-structured QP, its solution and statistics, and the trait its
//! solvers implement.

use crate::Error;
use nalgebra::{SMatrix, SVector};
use std::time::Duration;

/// The fixed shape of an [`OcpQp`]: horizon, number of input faces, state-box mask, and
/// which optional constraints are present.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OcpStructure<const NX: usize> {
    /// Horizon N (number of inputs).
    pub horizon: usize,
    /// Number of faces of the input polytope (0 = unconstrained inputs).
    pub input_faces: usize,
    /// Which state components carry box bounds (on x_1..x_N).
    pub state_box: [bool; NX],
    /// Whether rate limits |u_k - u_{k-1}| <= d are present.
    pub rate_limits: bool,
    /// Whether the terminal ellipsoid constraint is present.
    pub terminal_ellipsoid: bool,
    /// Whether the state box is soft: violations cost `soft_penalty` per unit (an exact
    /// L1 penalty: for a penalty above the largest multiplier the soft problem returns
    /// the hard optimum whenever that exists). Only the clarabel backend solves it.
    pub soft_state_box: bool,
}

/// An optimal-control QP with stage structure (see the module docs). Sized once by
/// [`OcpQp::new`]; builders overwrite its fields in place every sample.
#[derive(Debug, Clone, PartialEq)]
pub struct OcpQp<const NX: usize, const NU: usize> {
    structure: OcpStructure<NX>,
    /// Initial state x_init.
    pub x0: SVector<f64, NX>,
    /// A_k, k = 0..N-1.
    pub a: Vec<SMatrix<f64, NX, NX>>,
    /// B_k.
    pub b: Vec<SMatrix<f64, NX, NU>>,
    /// c_k (affine dynamics term).
    pub c: Vec<SVector<f64, NX>>,
    /// Q_k, k = 0..N (index N = terminal), symmetric PSD.
    pub q: Vec<SMatrix<f64, NX, NX>>,
    /// q_k, k = 0..N.
    pub qv: Vec<SVector<f64, NX>>,
    /// R_k, k = 0..N-1, symmetric PD.
    pub r: Vec<SMatrix<f64, NU, NU>>,
    /// r_k.
    pub rv: Vec<SVector<f64, NU>>,
    /// Input polytope normals (rows of H), `input_faces` of them.
    pub input_normals: Vec<SVector<f64, NU>>,
    /// Input polytope bounds, stage-major: `h_k[i]` at `k * input_faces + i`.
    pub input_bounds: Vec<f64>,
    /// State lower bounds for x_{k+1}, k = 0..N-1 (only masked components are used).
    pub state_lower: Vec<SVector<f64, NX>>,
    /// State upper bounds for x_{k+1}.
    pub state_upper: Vec<SVector<f64, NX>>,
    /// Rate limit d (only if `rate_limits`).
    pub rate_limit: SVector<f64, NU>,
    /// u_{-1} for the first rate constraint.
    pub u_prev: SVector<f64, NU>,
    /// L^T with P = L L^T (terminal ellipsoid).
    pub terminal_lt: SMatrix<f64, NX, NX>,
    /// Centre c of the terminal ellipsoid.
    pub terminal_center: SVector<f64, NX>,
    /// rho = sqrt(alpha).
    pub terminal_radius: f64,
    /// Cost per unit of state-box violation when the box is soft.
    pub soft_penalty: f64,
}

impl<const NX: usize, const NU: usize> OcpQp<NX, NU> {
    /// Allocates a QP of the given structure, all data zero (R_k = I so it is well posed).
    pub fn new(structure: OcpStructure<NX>) -> Self {
        let n = structure.horizon;
        Self {
            structure,
            x0: SVector::zeros(),
            a: vec![SMatrix::zeros(); n],
            b: vec![SMatrix::zeros(); n],
            c: vec![SVector::zeros(); n],
            q: vec![SMatrix::zeros(); n + 1],
            qv: vec![SVector::zeros(); n + 1],
            r: vec![SMatrix::identity(); n],
            rv: vec![SVector::zeros(); n],
            input_normals: vec![SVector::zeros(); structure.input_faces],
            input_bounds: vec![0.0; n * structure.input_faces],
            state_lower: vec![SVector::repeat(f64::NEG_INFINITY); n],
            state_upper: vec![SVector::repeat(f64::INFINITY); n],
            rate_limit: SVector::repeat(f64::INFINITY),
            u_prev: SVector::zeros(),
            terminal_lt: SMatrix::identity(),
            terminal_center: SVector::zeros(),
            terminal_radius: f64::INFINITY,
            soft_penalty: 0.0,
        }
    }

    /// The structure.
    pub fn structure(&self) -> &OcpStructure<NX> {
        &self.structure
    }

    /// The structure, mutably: only its flags may change (the sizes of the data depend on
    /// the horizon and the number of input faces, which must stay).
    pub(crate) fn structure_flags_mut(&mut self) -> &mut OcpStructure<NX> {
        &mut self.structure
    }

    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.structure.horizon
    }

    /// Objective value of a trajectory.
    #[inline]
    pub fn objective(&self, x: &[SVector<f64, NX>], u: &[SVector<f64, NU>]) -> f64 {
        let n = self.horizon();
        let mut j = 0.0;
        for k in 0..=n {
            j += 0.5 * x[k].dot(&(self.q[k] * x[k])) + self.qv[k].dot(&x[k]);
        }
        for k in 0..n {
            j += 0.5 * u[k].dot(&(self.r[k] * u[k])) + self.rv[k].dot(&u[k]);
        }
        j
    }

    /// Largest violation of any constraint by a trajectory (0 when feasible).
    pub fn violation(&self, x: &[SVector<f64, NX>], u: &[SVector<f64, NU>]) -> f64 {
        let s = &self.structure;
        let n = s.horizon;
        let mut v: f64 = (x[0] - self.x0).amax();
        for k in 0..n {
            v = v.max((self.a[k] * x[k] + self.b[k] * u[k] + self.c[k] - x[k + 1]).amax());
            for (i, hn) in self.input_normals.iter().enumerate() {
                v = v.max(hn.dot(&u[k]) - self.input_bounds[k * s.input_faces + i]);
            }
            for i in 0..NX {
                if s.state_box[i] && !s.soft_state_box {
                    v = v.max(x[k + 1][i] - self.state_upper[k][i]);
                    v = v.max(self.state_lower[k][i] - x[k + 1][i]);
                }
            }
            if s.rate_limits {
                let prev = if k == 0 { self.u_prev } else { u[k - 1] };
                v = v.max(((u[k] - prev).abs() - self.rate_limit).max());
            }
        }
        if s.terminal_ellipsoid {
            v = v.max(
                (self.terminal_lt * (x[n] - self.terminal_center)).norm() - self.terminal_radius,
            );
        }
        v.max(0.0)
    }
}

/// Outcome of a QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to the requested tolerance.
    Solved,
    /// Solved to a reduced tolerance.
    AlmostSolved,
    /// Iteration limit reached; the returned iterate is the solver's last.
    MaxIterations,
    /// Time limit reached; the returned iterate is the solver's last.
    TimeLimit,
    /// The solver stalled short of its tolerance (clarabel's `InsufficientProgress`); the
    /// returned iterate is its last, finite one.
    InsufficientProgress,
}

/// Statistics of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpInfo {
    /// Status.
    pub status: QpStatus,
    /// Solver iterations.
    pub iterations: u32,
    /// Objective value.
    pub objective: f64,
    /// Wall-clock solve time.
    pub time: Duration,
}

/// Primal and dual solution of an [`OcpQp`].
#[derive(Debug, Clone, PartialEq)]
pub struct OcpSolution<const NX: usize, const NU: usize> {
    /// x_0..x_N.
    pub x: Vec<SVector<f64, NX>>,
    /// u_0..u_{N-1}.
    pub u: Vec<SVector<f64, NU>>,
    /// Multipliers of x_0 = x_init (index 0) and of the dynamics x_{k+1} = ... (index k + 1).
    pub dynamics_multipliers: Vec<SVector<f64, NX>>,
    /// Stationarity residual || P z + q + A^T y ||_inf of the QP at the returned point.
    pub stationarity: f64,
    /// Violation of the soft state box per stage (x_1..x_N; zero for a hard box or none).
    pub state_box_slack: Vec<SVector<f64, NX>>,
}

impl<const NX: usize, const NU: usize> OcpSolution<NX, NU> {
    /// A zero solution for horizon `n`.
    pub fn new(n: usize) -> Self {
        Self {
            x: vec![SVector::zeros(); n + 1],
            u: vec![SVector::zeros(); n],
            dynamics_multipliers: vec![SVector::zeros(); n + 1],
            stationarity: 0.0,
            state_box_slack: vec![SVector::zeros(); n],
        }
    }
}

/// A solver for [`OcpQp`]. Implementations keep their workspace between calls.
pub trait OcpQpSolver<const NX: usize, const NU: usize> {
    /// Solves `qp` into `sol` (sized for the QP's horizon).
    ///
    /// # Errors
    /// [`Error::Infeasible`] for a primal-infeasible QP, [`Error::QpFailed`] for numerical
    /// failures or dual infeasibility (an unbounded objective), [`Error::DimensionMismatch`]
    /// when `sol` does not match the horizon, [`Error::Core`] (`NonFinite`) naming the datum
    /// and the index of a NaN or infinity in the data.
    fn solve(&mut self, qp: &OcpQp<NX, NU>, sol: &mut OcpSolution<NX, NU>)
    -> Result<QpInfo, Error>;

    /// The feedback K_k dx of the QP last solved at stage `k`: K_k is the gain of the
    /// solution's input u_k with respect to the state x_k (the optimal affine law
    /// u_k = K_k x_k + k_k of a Riccati recursion), applied to a state deviation `dx`.
    /// [`crate::Nmpc`] uses it to correct its shifted warm start for the new initial
    /// state ([`crate::NmpcSettings::warm_start_feedback`]). `None` (the default) where the
    /// backend keeps no gain, for a `k` outside the horizon, or before a solve finished.
    fn stage_feedback(&self, k: usize, dx: &SVector<f64, NX>) -> Option<SVector<f64, NU>> {
        let _ = (k, dx);
        None
    }
}

/// Finiteness of the QP data every backend relies on.
#[inline(always)]
pub(crate) fn check_qp_data<const NX: usize, const NU: usize>(
    qp: &OcpQp<NX, NU>,
) -> Result<(), Error> {
    use control_core::check_finite as fin;
    fin("QP initial state", qp.x0.as_slice())?;
    for k in 0..qp.horizon() {
        fin("QP dynamics A_k", qp.a[k].as_slice())?;
        fin("QP dynamics B_k", qp.b[k].as_slice())?;
        fin("QP dynamics c_k", qp.c[k].as_slice())?;
        fin("QP input weight R_k", qp.r[k].as_slice())?;
        fin("QP input gradient r_k", qp.rv[k].as_slice())?;
    }
    for k in 0..=qp.horizon() {
        fin("QP state weight Q_k", qp.q[k].as_slice())?;
        fin("QP state gradient q_k", qp.qv[k].as_slice())?;
    }
    fin("QP input bounds", &qp.input_bounds)?;
    // A state bound or the terminal radius may be infinite (that side is absent) but not NaN.
    let not_nan = |what, index, value: f64| {
        if value.is_nan() {
            Err(control_core::Error::NonFinite { what, index, value })
        } else {
            Ok(())
        }
    };
    let s = qp.structure();
    if s.terminal_ellipsoid {
        fin("QP terminal ellipsoid L^T", qp.terminal_lt.as_slice())?;
        fin(
            "QP terminal ellipsoid centre",
            qp.terminal_center.as_slice(),
        )?;
        not_nan("QP terminal ellipsoid radius", 0, qp.terminal_radius)?;
    }
    for (what, bounds) in [
        ("QP state lower bounds", &qp.state_lower),
        ("QP state upper bounds", &qp.state_upper),
    ] {
        for (k, b) in bounds.iter().enumerate() {
            for j in (0..NX).filter(|j| s.state_box[*j]) {
                not_nan(what, k * NX + j, b[j])?;
            }
        }
    }
    Ok(())
}

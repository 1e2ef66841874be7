//! The QP layer: an optimal-control-structured QP, the trait its solvers implement, and the
//! clarabel backend.
//!
//! The QP is
//!
//! ```text
//! min   sum_{k<N} ( 1/2 x_k' Q_k x_k + q_k' x_k + 1/2 u_k' R_k u_k + r_k' u_k ) + 1/2 x_N' Q_N x_N + q_N' x_N
//! s.t.  x_0 = x_init
//!       x_{k+1} = A_k x_k + B_k u_k + c_k                 k = 0..N-1
//!       H u_k <= h_k                                      k = 0..N-1  (input polytope, per-stage bounds)
//!       lo_k <= x_{k+1} <= up_k  (masked components)      k = 0..N-1  (state box)
//!       |u_k - u_{k-1}| <= d,  u_{-1} = u_prev             k = 0..N-1  (rate limits)
//!       || L^T (x_N - c) || <= rho                                     (terminal ellipsoid, P = L L^T, rho = sqrt(alpha))
//! ```
//!
//! Which optional blocks exist and their sizes form the [`OcpStructure`]; the sparsity
//! pattern of the clarabel problem is derived from it alone (never from values, so an entry
//! that happens to be 0 this sample stays in the pattern), built once, and later solves
//! only overwrite values.

use crate::Error;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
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
        }
    }

    /// The structure.
    pub fn structure(&self) -> &OcpStructure<NX> {
        &self.structure
    }

    /// Horizon N.
    pub fn horizon(&self) -> usize {
        self.structure.horizon
    }

    /// Objective value of a trajectory.
    pub fn objective(&self, x: &[SVector<f64, NX>], u: &[SVector<f64, NU>]) -> f64 {
        let n = self.horizon();
        let mut j = 0.0;
        for k in 0..=n {
            j += 0.5 * (x[k].transpose() * self.q[k] * x[k])[0] + self.qv[k].dot(&x[k]);
        }
        for k in 0..n {
            j += 0.5 * (u[k].transpose() * self.r[k] * u[k])[0] + self.rv[k].dot(&u[k]);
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
                if s.state_box[i] {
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
}

impl<const NX: usize, const NU: usize> OcpSolution<NX, NU> {
    /// A zero solution for horizon `n`.
    pub fn new(n: usize) -> Self {
        Self {
            x: vec![SVector::zeros(); n + 1],
            u: vec![SVector::zeros(); n],
            dynamics_multipliers: vec![SVector::zeros(); n + 1],
            stationarity: 0.0,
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
    /// when `sol` does not match the horizon.
    fn solve(&mut self, qp: &OcpQp<NX, NU>, sol: &mut OcpSolution<NX, NU>)
    -> Result<QpInfo, Error>;
}

/// Settings of [`ClarabelOcpSolver`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClarabelSettings {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Time limit per solve, seconds (infinite = none).
    pub time_limit: f64,
    /// Duality-gap (absolute and relative) and feasibility tolerance.
    pub tolerance: f64,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            max_iter: 100,
            time_limit: f64::INFINITY,
            tolerance: 1e-9,
        }
    }
}

impl ClarabelSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a zero iteration limit, a non-positive time limit, or a
    /// tolerance outside (0, 1).
    pub fn validate(&self) -> Result<(), Error> {
        if self.max_iter == 0 {
            return Err(Error::InvalidSetting {
                name: "clarabel max_iter",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if self.time_limit.is_nan() || self.time_limit <= 0.0 {
            return Err(Error::InvalidSetting {
                name: "clarabel time_limit",
                value: self.time_limit,
                reason: "must be > 0 (use infinity for none)",
            });
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::InvalidSetting {
                name: "clarabel tolerance",
                value: self.tolerance,
                reason: "must lie in (0, 1)",
            });
        }
        Ok(())
    }
}

/// Row offsets of the constraint blocks (cones in order: zero, nonnegative, second-order).
#[derive(Debug, Clone, Copy)]
struct Rows {
    zero: usize,
    input: usize,
    boxes: usize,
    rate: usize,
    soc: usize,
    total: usize,
    nbox: usize,
}

impl Rows {
    fn of<const NX: usize, const NU: usize>(s: &OcpStructure<NX>) -> Self {
        let n = s.horizon;
        let nbox = s.state_box.iter().filter(|b| **b).count();
        let zero = NX * (n + 1);
        let input = zero;
        let boxes = input + n * s.input_faces;
        let rate = boxes + n * 2 * nbox;
        let soc = rate + if s.rate_limits { n * 2 * NU } else { 0 };
        let total = soc + if s.terminal_ellipsoid { NX + 1 } else { 0 };
        Self {
            zero,
            input,
            boxes,
            rate,
            soc,
            total,
            nbox,
        }
    }
}

/// The clarabel backend of [`OcpQpSolver`].
///
/// The first solve (or a solve with a different [`OcpStructure`]) builds the sparse problem
/// from the structure and allocates clarabel's workspace; every later solve writes values
/// into the fixed pattern (P, q, A, b updated in place; presolve and zero-dropping are off
/// so that clarabel accepts the updates).
pub struct ClarabelOcpSolver<const NX: usize, const NU: usize> {
    settings: ClarabelSettings,
    structure: Option<OcpStructure<NX>>,
    solver: Option<DefaultSolver<f64>>,
    rows: Option<Rows>,
    p_vals: Vec<f64>,
    a_vals: Vec<f64>,
    a_rows: Vec<usize>,
    a_colptr: Vec<usize>,
    p_rows: Vec<usize>,
    p_colptr: Vec<usize>,
    q_vec: Vec<f64>,
    b_vec: Vec<f64>,
    col_buf: Vec<(usize, f64)>,
    grad: Vec<f64>,
}

impl<const NX: usize, const NU: usize> core::fmt::Debug for ClarabelOcpSolver<NX, NU> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ClarabelOcpSolver")
            .field("settings", &self.settings)
            .field("structure", &self.structure)
            .finish_non_exhaustive()
    }
}

impl<const NX: usize, const NU: usize> ClarabelOcpSolver<NX, NU> {
    /// A solver with the given settings (nothing is allocated until the first solve).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(settings: ClarabelSettings) -> Result<Self, Error> {
        settings.validate()?;
        Ok(Self {
            settings,
            structure: None,
            solver: None,
            rows: None,
            p_vals: Vec::new(),
            a_vals: Vec::new(),
            a_rows: Vec::new(),
            a_colptr: Vec::new(),
            p_rows: Vec::new(),
            p_colptr: Vec::new(),
            q_vec: Vec::new(),
            b_vec: Vec::new(),
            col_buf: Vec::new(),
            grad: Vec::new(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &ClarabelSettings {
        &self.settings
    }

    const STAGE: usize = NX + NU;

    fn xi(k: usize) -> usize {
        k * Self::STAGE
    }

    fn ui(k: usize) -> usize {
        k * Self::STAGE + NX
    }

    fn nvars(n: usize) -> usize {
        n * Self::STAGE + NX
    }

    /// Writes P's upper triangle column by column (pattern and values in one walk).
    fn walk_p(
        qp: &OcpQp<NX, NU>,
        rows: &mut Vec<usize>,
        colptr: &mut Vec<usize>,
        vals: &mut Vec<f64>,
    ) {
        rows.clear();
        colptr.clear();
        vals.clear();
        colptr.push(0);
        let n = qp.horizon();
        for k in 0..=n {
            for j in 0..NX {
                for i in 0..=j {
                    rows.push(Self::xi(k) + i);
                    vals.push(qp.q[k][(i, j)]);
                }
                colptr.push(rows.len());
            }
            if k < n {
                for j in 0..NU {
                    for i in 0..=j {
                        rows.push(Self::ui(k) + i);
                        vals.push(qp.r[k][(i, j)]);
                    }
                    colptr.push(rows.len());
                }
            }
        }
    }

    /// Writes A column by column. Every structural entry is emitted whatever its value.
    fn walk_a(
        qp: &OcpQp<NX, NU>,
        r: &Rows,
        buf: &mut Vec<(usize, f64)>,
        rows: &mut Vec<usize>,
        colptr: &mut Vec<usize>,
        vals: &mut Vec<f64>,
    ) {
        let s = qp.structure();
        let n = s.horizon;
        rows.clear();
        colptr.clear();
        vals.clear();
        colptr.push(0);
        let box_idx: Vec<usize> = (0..NX).filter(|i| s.state_box[*i]).collect();
        let flush = |buf: &mut Vec<(usize, f64)>,
                     rows: &mut Vec<usize>,
                     vals: &mut Vec<f64>,
                     colptr: &mut Vec<usize>| {
            buf.sort_by_key(|e| e.0);
            for (row, v) in buf.drain(..) {
                rows.push(row);
                vals.push(v);
            }
            colptr.push(rows.len());
        };
        for k in 0..=n {
            // Columns of x_k.
            for j in 0..NX {
                buf.clear();
                if k == 0 {
                    buf.push((j, 1.0)); // x_0 = x_init
                } else {
                    buf.push((NX * k + j, 1.0)); // +x_k in dynamics k-1
                    // State box on x_k (stage k-1 of the box block).
                    if let Some(pos) = box_idx.iter().position(|i| *i == j) {
                        let base = r.boxes + (k - 1) * 2 * r.nbox;
                        buf.push((base + pos, 1.0));
                        buf.push((base + r.nbox + pos, -1.0));
                    }
                }
                if k < n {
                    let base = NX * (k + 1);
                    for i in 0..NX {
                        buf.push((base + i, -qp.a[k][(i, j)]));
                    }
                }
                if k == n && s.terminal_ellipsoid {
                    for i in 0..NX {
                        buf.push((r.soc + 1 + i, -qp.terminal_lt[(i, j)]));
                    }
                }
                flush(buf, rows, vals, colptr);
            }
            if k == n {
                break;
            }
            // Columns of u_k.
            for j in 0..NU {
                buf.clear();
                let base = NX * (k + 1);
                for i in 0..NX {
                    buf.push((base + i, -qp.b[k][(i, j)]));
                }
                for (f, hn) in qp.input_normals.iter().enumerate() {
                    buf.push((r.input + k * s.input_faces + f, hn[j]));
                }
                if s.rate_limits {
                    let rb = r.rate + k * 2 * NU;
                    buf.push((rb + j, 1.0));
                    buf.push((rb + NU + j, -1.0));
                    if k + 1 < n {
                        let rn = r.rate + (k + 1) * 2 * NU;
                        buf.push((rn + j, -1.0));
                        buf.push((rn + NU + j, 1.0));
                    }
                }
                flush(buf, rows, vals, colptr);
            }
        }
    }

    fn fill_q(qp: &OcpQp<NX, NU>, q: &mut Vec<f64>) {
        let n = qp.horizon();
        q.clear();
        q.resize(Self::nvars(n), 0.0);
        for k in 0..=n {
            q[Self::xi(k)..Self::xi(k) + NX].copy_from_slice(qp.qv[k].as_slice());
            if k < n {
                q[Self::ui(k)..Self::ui(k) + NU].copy_from_slice(qp.rv[k].as_slice());
            }
        }
    }

    fn fill_b(qp: &OcpQp<NX, NU>, r: &Rows, b: &mut Vec<f64>) {
        let s = qp.structure();
        let n = s.horizon;
        b.clear();
        b.resize(r.total, 0.0);
        b[..NX].copy_from_slice(qp.x0.as_slice());
        for k in 0..n {
            b[NX * (k + 1)..NX * (k + 2)].copy_from_slice(qp.c[k].as_slice());
        }
        b[r.input..r.input + n * s.input_faces].copy_from_slice(&qp.input_bounds);
        let box_idx = (0..NX).filter(|i| s.state_box[*i]);
        for (pos, i) in box_idx.enumerate() {
            for k in 0..n {
                let base = r.boxes + k * 2 * r.nbox;
                b[base + pos] = qp.state_upper[k][i];
                b[base + r.nbox + pos] = -qp.state_lower[k][i];
            }
        }
        if s.rate_limits {
            for k in 0..n {
                let rb = r.rate + k * 2 * NU;
                for j in 0..NU {
                    let (up, lo) = if k == 0 {
                        (
                            qp.rate_limit[j] + qp.u_prev[j],
                            qp.rate_limit[j] - qp.u_prev[j],
                        )
                    } else {
                        (qp.rate_limit[j], qp.rate_limit[j])
                    };
                    b[rb + j] = up;
                    b[rb + NU + j] = lo;
                }
            }
        }
        if s.terminal_ellipsoid {
            b[r.soc] = qp.terminal_radius;
            let v = -(qp.terminal_lt * qp.terminal_center);
            b[r.soc + 1..r.soc + 1 + NX].copy_from_slice(v.as_slice());
        }
    }

    fn build(&mut self, qp: &OcpQp<NX, NU>) -> Result<(), Error> {
        let s = *qp.structure();
        let rows = Rows::of::<NX, NU>(&s);
        let n = s.horizon;
        Self::walk_p(qp, &mut self.p_rows, &mut self.p_colptr, &mut self.p_vals);
        Self::walk_a(
            qp,
            &rows,
            &mut self.col_buf,
            &mut self.a_rows,
            &mut self.a_colptr,
            &mut self.a_vals,
        );
        Self::fill_q(qp, &mut self.q_vec);
        Self::fill_b(qp, &rows, &mut self.b_vec);
        let nv = Self::nvars(n);
        let p = CscMatrix::new(
            nv,
            nv,
            self.p_colptr.clone(),
            self.p_rows.clone(),
            self.p_vals.clone(),
        );
        let a = CscMatrix::new(
            rows.total,
            nv,
            self.a_colptr.clone(),
            self.a_rows.clone(),
            self.a_vals.clone(),
        );
        let mut cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(rows.zero)];
        if rows.soc > rows.zero {
            cones.push(NonnegativeConeT(rows.soc - rows.zero));
        }
        if s.terminal_ellipsoid {
            cones.push(SecondOrderConeT(NX + 1));
        }
        let settings = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.settings.max_iter,
            time_limit: self.settings.time_limit,
            tol_gap_abs: self.settings.tolerance,
            tol_gap_rel: self.settings.tolerance,
            tol_feas: self.settings.tolerance,
            ..Default::default()
        };
        let solver = DefaultSolver::new(&p, &self.q_vec, &a, &self.b_vec, &cones, settings)
            .map_err(|e| Error::QpSetup(e.to_string()))?;
        self.solver = Some(solver);
        self.structure = Some(s);
        self.rows = Some(rows);
        Ok(())
    }

    fn update(&mut self, qp: &OcpQp<NX, NU>) -> Result<(), Error> {
        let rows = self.rows.expect("built");
        Self::walk_p(qp, &mut self.p_rows, &mut self.p_colptr, &mut self.p_vals);
        Self::walk_a(
            qp,
            &rows,
            &mut self.col_buf,
            &mut self.a_rows,
            &mut self.a_colptr,
            &mut self.a_vals,
        );
        Self::fill_q(qp, &mut self.q_vec);
        Self::fill_b(qp, &rows, &mut self.b_vec);
        let solver = self.solver.as_mut().expect("built");
        let map = |e: clarabel::solver::DataUpdateError| Error::QpSetup(e.to_string());
        solver.update_P(&self.p_vals).map_err(map)?;
        solver.update_A(&self.a_vals).map_err(map)?;
        solver.update_q(&self.q_vec).map_err(map)?;
        solver.update_b(&self.b_vec).map_err(map)?;
        Ok(())
    }
}

impl<const NX: usize, const NU: usize> OcpQpSolver<NX, NU> for ClarabelOcpSolver<NX, NU> {
    fn solve(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        let n = qp.horizon();
        if sol.x.len() != n + 1 || sol.u.len() != n || sol.dynamics_multipliers.len() != n + 1 {
            return Err(Error::DimensionMismatch {
                what: "QP solution buffer (horizon)",
                expected: n,
                got: sol.u.len(),
            });
        }
        check_qp_data(qp)?;
        if self.structure.as_ref() == Some(qp.structure()) {
            self.update(qp)?;
        } else {
            self.build(qp)?;
        }
        let solver = self.solver.as_mut().expect("built");
        solver.solve();
        let res = &solver.solution;
        let status = match res.status {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::MaxIterations => QpStatus::MaxIterations,
            SolverStatus::MaxTime => QpStatus::TimeLimit,
            SolverStatus::InsufficientProgress => QpStatus::InsufficientProgress,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(Error::Infeasible {
                    what: "MPC QP",
                    status: format!("{:?}", res.status),
                });
            }
            other => {
                return Err(Error::QpFailed {
                    status: format!("{other:?}"),
                    iterations: res.iterations,
                });
            }
        };
        if !res.x.iter().all(|v| v.is_finite()) {
            return Err(Error::QpFailed {
                status: format!("{:?} with a non-finite iterate", res.status),
                iterations: res.iterations,
            });
        }
        for k in 0..=n {
            sol.x[k] = SVector::from_column_slice(&res.x[Self::xi(k)..Self::xi(k) + NX]);
            sol.dynamics_multipliers[k] = SVector::from_column_slice(&res.z[NX * k..NX * (k + 1)]);
            if k < n {
                sol.u[k] = SVector::from_column_slice(&res.x[Self::ui(k)..Self::ui(k) + NU]);
            }
        }
        // Stationarity P z + q + A^T y (P symmetric, stored upper).
        let nv = Self::nvars(n);
        // Reused buffer: the stationarity check does not allocate after the first solve.
        let grad = &mut self.grad;
        grad.clear();
        grad.extend_from_slice(&self.q_vec);
        for col in 0..nv {
            for idx in self.p_colptr[col]..self.p_colptr[col + 1] {
                let row = self.p_rows[idx];
                let v = self.p_vals[idx];
                grad[row] += v * res.x[col];
                if row != col {
                    grad[col] += v * res.x[row];
                }
            }
            for idx in self.a_colptr[col]..self.a_colptr[col + 1] {
                grad[col] += self.a_vals[idx] * res.z[self.a_rows[idx]];
            }
        }
        sol.stationarity = grad.iter().fold(0.0, |m, g| m.max(g.abs()));
        Ok(QpInfo {
            status,
            iterations: res.iterations,
            objective: res.obj_val,
            time: Duration::from_secs_f64(res.solve_time.max(0.0)),
        })
    }
}

/// Finiteness of the QP data every backend relies on.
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
    Ok(())
}

/// Which QP backend an MPC uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpBackend {
    /// The Riccati interior point where the structure allows it (everything but rate
    /// limits), clarabel otherwise; a Riccati solve that does not reach its tolerance (or
    /// reports infeasibility) is repeated by clarabel, whose status is then final.
    #[default]
    Auto,
    /// Always the Riccati interior point ([`crate::riccati::RiccatiOcpSolver`]).
    Riccati,
    /// Always clarabel ([`ClarabelOcpSolver`]).
    Clarabel,
}

/// QP settings of [`crate::Nmpc`] and [`crate::Lmpc`]: the backend and both solvers'
/// settings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QpSettings {
    /// Which backend.
    pub backend: QpBackend,
    /// Settings of the Riccati interior point.
    pub riccati: crate::riccati::RiccatiSettings,
    /// Settings of clarabel.
    pub clarabel: ClarabelSettings,
}

impl QpSettings {
    /// Checks both solvers' settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`].
    pub fn validate(&self) -> Result<(), Error> {
        self.riccati.validate()?;
        self.clarabel.validate()
    }
}

/// How many solves each backend of an [`OcpSolver`] answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BackendStats {
    /// Solves finished by the Riccati interior point.
    pub riccati: u64,
    /// Solves finished by clarabel (structure not supported, backend forced, or fallback).
    pub clarabel: u64,
    /// Of those, solves that clarabel repeated after the Riccati method fell short.
    pub fallbacks: u64,
}

/// The default [`OcpQpSolver`] of the MPC types: dispatches on [`QpSettings::backend`].
#[derive(Debug)]
pub struct OcpSolver<const NX: usize, const NU: usize> {
    backend: QpBackend,
    riccati: crate::riccati::RiccatiOcpSolver<NX, NU>,
    clarabel: ClarabelOcpSolver<NX, NU>,
    stats: BackendStats,
}

impl<const NX: usize, const NU: usize> OcpSolver<NX, NU> {
    /// A dispatcher with the given settings (no workspace is built before the first solve).
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(settings: QpSettings) -> Result<Self, Error> {
        Ok(Self {
            backend: settings.backend,
            riccati: crate::riccati::RiccatiOcpSolver::new(settings.riccati)?,
            clarabel: ClarabelOcpSolver::new(settings.clarabel)?,
            stats: BackendStats::default(),
        })
    }

    /// Which backend answered how many solves.
    pub fn stats(&self) -> &BackendStats {
        &self.stats
    }
}

impl<const NX: usize, const NU: usize> OcpQpSolver<NX, NU> for OcpSolver<NX, NU> {
    fn solve(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        let supported = crate::riccati::riccati_supports(qp.structure());
        let backend = match self.backend {
            QpBackend::Auto if !supported => QpBackend::Clarabel,
            b => b,
        };
        match backend {
            QpBackend::Clarabel => {
                self.stats.clarabel += 1;
                self.clarabel.solve(qp, sol)
            }
            QpBackend::Riccati => {
                self.stats.riccati += 1;
                self.riccati.solve(qp, sol)
            }
            QpBackend::Auto => match self.riccati.solve(qp, sol) {
                Ok(info) if info.status == QpStatus::Solved => {
                    self.stats.riccati += 1;
                    Ok(info)
                }
                Ok(_) | Err(Error::Infeasible { .. }) | Err(Error::QpFailed { .. }) => {
                    self.stats.clarabel += 1;
                    self.stats.fallbacks += 1;
                    self.clarabel.solve(qp, sol)
                }
                Err(e) => Err(e),
            },
        }
    }
}

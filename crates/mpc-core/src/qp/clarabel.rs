//! The clarabel backend: the OCP QP as a conic program with a structural sparsity pattern
//! built once, values overwritten per solve.

use super::data::{OcpQp, OcpQpSolver, OcpSolution, OcpStructure, QpInfo, QpStatus, check_qp_data};
use crate::Error;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use nalgebra::SVector;
use std::time::Duration;

/// Settings of [`ClarabelOcpSolver`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClarabelSettings {
    /// Interior-point iteration limit. Default 100.
    pub max_iter: u32,
    /// Time limit per solve, seconds (infinite = none). Default infinite.
    pub time_limit: f64,
    /// Duality-gap (absolute and relative) and feasibility tolerance. Default 1e-9 (tighter
    /// than clarabel's own 1e-8, so that it can serve as the reference backend).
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
    ///
    /// ```
    /// use mpc_core::ClarabelSettings;
    /// assert!(ClarabelSettings::default().validate().is_ok());
    /// assert!(ClarabelSettings { max_iter: 0, ..Default::default() }.validate().is_err());
    /// ```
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
    slack: usize,
    soc: usize,
    total: usize,
    nbox: usize,
    /// Slack variables of a soft state box (n * nbox, else 0).
    nslack: usize,
}

impl Rows {
    fn of<const NX: usize, const NU: usize>(s: &OcpStructure<NX>) -> Self {
        let n = s.horizon;
        let nbox = s.state_box.iter().filter(|b| **b).count();
        let zero = NX * (n + 1);
        let input = zero;
        let boxes = input + n * s.input_faces;
        let rate = boxes + n * 2 * nbox;
        let slack = rate + if s.rate_limits { n * 2 * NU } else { 0 };
        let nslack = if s.soft_state_box { n * nbox } else { 0 };
        let soc = slack + nslack;
        let total = soc + if s.terminal_ellipsoid { NX + 1 } else { 0 };
        Self {
            zero,
            input,
            boxes,
            rate,
            slack,
            soc,
            total,
            nbox,
            nslack,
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
    /// # Example
    /// The QP of [`crate::RiccatiOcpSolver::new`]'s example, with the state box
    /// x1 >= 0.6 that the Riccati solver does not take: the optimum moves onto it
    /// (u0 = -0.4).
    /// ```
    /// use mpc_core::qp::{OcpQp, OcpQpSolver, OcpSolution, OcpStructure};
    /// use mpc_core::{ClarabelOcpSolver, ClarabelSettings};
    /// use nalgebra::{Matrix1, Vector1};
    /// let mut qp = OcpQp::<1, 1>::new(OcpStructure {
    ///     horizon: 1,
    ///     input_faces: 0,
    ///     state_box: [true],
    ///     rate_limits: false,
    ///     terminal_ellipsoid: false,
    ///     soft_state_box: false,
    /// });
    /// qp.x0 = Vector1::new(1.0);
    /// qp.a[0] = Matrix1::new(1.0);
    /// qp.b[0] = Matrix1::new(1.0);
    /// qp.q[1] = Matrix1::new(1.0);
    /// qp.state_lower[0] = Vector1::new(0.6);
    /// let mut solver = ClarabelOcpSolver::new(ClarabelSettings::default())?;
    /// let mut sol = OcpSolution::new(1);
    /// let info = solver.solve(&qp, &mut sol)?;
    /// assert!((sol.u[0][0] + 0.4).abs() < 1e-6 && (sol.x[1][0] - 0.6).abs() < 1e-6);
    /// assert!((info.objective - qp.objective(&sol.x, &sol.u)).abs() < 1e-6);
    /// # Ok::<(), mpc_core::Error>(())
    /// ```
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

    /// Index of the slack of boxed component `pos` at stage k (soft state box), after all
    /// stage variables.
    fn si(n: usize, nbox: usize, k: usize, pos: usize) -> usize {
        Self::nvars(n) + k * nbox + pos
    }

    /// Writes P's upper triangle column by column (pattern and values in one walk).
    fn walk_p(
        qp: &OcpQp<NX, NU>,
        r: &Rows,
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
        // Slacks of a soft box: linear cost only.
        for _ in 0..r.nslack {
            colptr.push(rows.len());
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
                    // State box on x_k (stage k-1 of the box block). An infinite side
                    // keeps its row (the pattern stays fixed) as 0 <= 1 (`fill_b`): an
                    // infinite b in the nonnegative cone broke the interior point, which
                    // then reported an infeasible point as solved.
                    if let Some(pos) = box_idx.iter().position(|i| *i == j) {
                        let base = r.boxes + (k - 1) * 2 * r.nbox;
                        let on = |b: f64, sign: f64| if b.is_finite() { sign } else { 0.0 };
                        buf.push((base + pos, on(qp.state_upper[k - 1][j], 1.0)));
                        buf.push((base + r.nbox + pos, on(qp.state_lower[k - 1][j], -1.0)));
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
        // Slacks of a soft box: x - s <= up, -x - s <= -lo, -s <= 0.
        if s.soft_state_box {
            for k in 0..n {
                for pos in 0..r.nbox {
                    buf.clear();
                    let base = r.boxes + k * 2 * r.nbox;
                    buf.push((base + pos, -1.0));
                    buf.push((base + r.nbox + pos, -1.0));
                    buf.push((r.slack + k * r.nbox + pos, -1.0));
                    flush(buf, rows, vals, colptr);
                }
            }
        }
    }

    fn fill_q(qp: &OcpQp<NX, NU>, r: &Rows, q: &mut Vec<f64>) {
        let n = qp.horizon();
        q.clear();
        q.resize(Self::nvars(n), 0.0);
        q.resize(Self::nvars(n) + r.nslack, qp.soft_penalty);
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
                // An absent (infinite) side is the trivial row 0 <= 1 (`walk_a`).
                let (up, lo) = (qp.state_upper[k][i], qp.state_lower[k][i]);
                b[base + pos] = if up.is_finite() { up } else { 1.0 };
                b[base + r.nbox + pos] = if lo.is_finite() { -lo } else { 1.0 };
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

    /// Writes P, A (pattern and values), q and b of `qp` into the buffers.
    fn write_values(&mut self, qp: &OcpQp<NX, NU>, rows: &Rows) {
        Self::walk_p(
            qp,
            rows,
            &mut self.p_rows,
            &mut self.p_colptr,
            &mut self.p_vals,
        );
        Self::walk_a(
            qp,
            rows,
            &mut self.col_buf,
            &mut self.a_rows,
            &mut self.a_colptr,
            &mut self.a_vals,
        );
        Self::fill_q(qp, rows, &mut self.q_vec);
        Self::fill_b(qp, rows, &mut self.b_vec);
    }

    fn build(&mut self, qp: &OcpQp<NX, NU>) -> Result<(), Error> {
        let s = *qp.structure();
        let rows = Rows::of::<NX, NU>(&s);
        let n = s.horizon;
        self.write_values(qp, &rows);
        let nv = Self::nvars(n) + rows.nslack;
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
        self.write_values(qp, &rows);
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
        let rows = self.rows.expect("built");
        for (k, slack) in sol.state_box_slack.iter_mut().enumerate() {
            *slack = SVector::zeros();
            if rows.nslack > 0 {
                let boxed = (0..NX).filter(|i| qp.structure().state_box[*i]);
                for (pos, i) in boxed.enumerate() {
                    slack[i] = res.x[Self::si(n, rows.nbox, k, pos)].max(0.0);
                }
            }
        }
        // Stationarity P z + q + A^T y (P symmetric, stored upper).
        let nv = Self::nvars(n) + rows.nslack;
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

//! A structure-exploiting backend of [`OcpQpSolver`]: a primal-dual interior-point method
//! whose Newton systems are solved by a Riccati recursion over the stages (the approach of
//! HPIPM), so that one iteration costs O(N (NX + NU)^3) instead of a sparse factorisation
//! of the whole KKT matrix.
//!
//! # Method
//! All inequalities are written g_i(z) <= 0 with slacks s_i >= 0 and multipliers
//! lambda_i >= 0: the input polytope rows a_i^T u_k - h_k,i, the finite sides of the state
//! box on x_1..x_N, and the terminal ellipsoid as the convex quadratic
//! g_T = 1/2 (||L^T (x_N - c)||^2 - rho^2) (the same set as clarabel's second-order cone;
//! its Hessian lambda_T P enters the terminal stage only, so the recursion is unchanged).
//! Each iteration is Mehrotra's predictor-corrector: eliminating s and lambda leaves an
//! equality-constrained QP with Hessian blkdiag(Q_k + G_k^T W_k G_k, R_k + ...) and
//! W = diag(lambda / s), which the Riccati recursion solves exactly; the factorisation is
//! shared by the predictor and the corrector, which only change the right-hand side.
//!
//! **Unconstrained first.** Before any interior-point iteration the equality-constrained QP
//! (dynamics only) is solved by one recursion. If its optimum satisfies every inequality
//! it is the optimum of the whole QP (a convex QP whose relaxed optimum is feasible), with
//! all inequality multipliers 0; in MPC this is the common case of a trajectory that
//! touches no limit, and it costs one recursion.
//!
//! Rate limits couple consecutive inputs and do not fit the stage-wise recursion; a QP with
//! them is refused with [`Error::Unsupported`] (the [`crate::qp::OcpSolver`] dispatcher
//! sends it to clarabel).
//!
//! # Allocation
//! The first solve (or one with a different [`OcpStructure`]) sizes the workspace; every
//! later solve runs without heap allocation.

use crate::Error;
use crate::qp::data::{
    OcpQp, OcpQpSolver, OcpSolution, OcpStructure, QpInfo, QpStatus, check_qp_data,
};
use control_core::kernels::{gemm_acc, gemm_nt_acc, mul};
use nalgebra::{SMatrix, SVector};
use std::time::Instant;

/// Settings of [`RiccatiOcpSolver`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiccatiSettings {
    /// Interior-point iteration limit. Default 50 (our choice; the benched solves take
    /// 1-11).
    pub max_iter: u32,
    /// Tolerance on the primal residuals, the dual residual and the complementarity
    /// (each relative to 1 + the size of the data it is measured against). Default 1e-9.
    pub tolerance: f64,
    /// Try the equality-constrained optimum first (see the module docs). Default true.
    pub unconstrained_first: bool,
}

impl Default for RiccatiSettings {
    fn default() -> Self {
        Self {
            max_iter: 50,
            tolerance: 1e-9,
            unconstrained_first: true,
        }
    }
}

impl RiccatiSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a zero iteration limit or a tolerance outside (0, 1).
    ///
    /// ```
    /// use mpc_core::RiccatiSettings;
    /// assert!(RiccatiSettings::default().validate().is_ok());
    /// assert!(RiccatiSettings { tolerance: 2.0, ..Default::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        if self.max_iter == 0 {
            return Err(Error::InvalidSetting {
                name: "riccati max_iter",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return Err(Error::InvalidSetting {
                name: "riccati tolerance",
                value: self.tolerance,
                reason: "must lie in (0, 1)",
            });
        }
        Ok(())
    }
}

/// Whether [`RiccatiOcpSolver`] can solve QPs of this structure (everything except rate
/// limits and soft state boxes, which couple stages or add variables).
///
/// ```
/// use mpc_core::qp::OcpStructure;
/// use mpc_core::riccati::riccati_supports;
/// let plain = OcpStructure::<2> { horizon: 10, input_faces: 2, state_box: [false; 2], rate_limits: false, terminal_ellipsoid: true, soft_state_box: false };
/// assert!(riccati_supports(&plain));             // boxes, polytopes, a terminal ellipsoid
/// assert!(!riccati_supports(&OcpStructure { rate_limits: true, ..plain })); // Clarabel's job
/// ```
pub fn riccati_supports<const NX: usize>(structure: &OcpStructure<NX>) -> bool {
    !structure.rate_limits && !structure.soft_state_box
}

/// Slack, multiplier and their steps for one block of scalar inequalities.
#[derive(Debug, Clone, Default)]
struct Block {
    /// Whether row i is present (a finite bound).
    active: Vec<bool>,
    /// g_i(z) at the current iterate.
    g: Vec<f64>,
    s: Vec<f64>,
    l: Vec<f64>,
    ds: Vec<f64>,
    dl: Vec<f64>,
    /// The row's weight in the right-hand side of the reduced system.
    y: Vec<f64>,
}

impl Block {
    fn sized(n: usize) -> Self {
        Self {
            active: vec![false; n],
            g: vec![0.0; n],
            s: vec![0.0; n],
            l: vec![0.0; n],
            ds: vec![0.0; n],
            dl: vec![0.0; n],
            y: vec![0.0; n],
        }
    }

    fn iter_active(&self) -> impl Iterator<Item = usize> + '_ {
        self.active
            .iter()
            .enumerate()
            .filter_map(|(i, a)| a.then_some(i))
    }

    #[inline]
    fn count(&self) -> usize {
        self.active.iter().filter(|a| **a).count()
    }

    /// sum s_i lambda_i over active rows.
    fn complementarity(&self) -> f64 {
        self.iter_active().map(|i| self.s[i] * self.l[i]).sum()
    }

    /// Largest step in (0, 1] that keeps s + a ds and l + a dl non-negative.
    fn max_step(&self) -> f64 {
        let mut a: f64 = 1.0;
        for i in self.iter_active() {
            if self.ds[i] < 0.0 {
                a = a.min(-self.s[i] / self.ds[i]);
            }
            if self.dl[i] < 0.0 {
                a = a.min(-self.l[i] / self.dl[i]);
            }
        }
        a
    }

    /// sum (s + a ds)(l + a dl).
    fn complementarity_after(&self, a: f64) -> f64 {
        self.iter_active()
            .map(|i| (self.s[i] + a * self.ds[i]) * (self.l[i] + a * self.dl[i]))
            .sum()
    }

    /// Largest primal residual |g + s|.
    fn primal_residual(&self) -> f64 {
        self.iter_active()
            .fold(0.0, |m, i| m.max((self.g[i] + self.s[i]).abs()))
    }

    /// Largest g (0 when every row holds).
    #[inline(always)]
    fn max_violation(&self) -> f64 {
        self.g
            .iter()
            .zip(&self.active)
            .fold(0.0, |m, (g, a)| if *a { m.max(*g) } else { m })
    }

    /// Whether g is finite on every present row.
    #[inline(always)]
    fn rows_finite(&self) -> bool {
        self.g
            .iter()
            .zip(&self.active)
            .fold(true, |ok, (g, a)| ok & (!*a | g.is_finite()))
    }

    /// y_i = w_i (g_i + s_i) + (sigma mu - corr_i) / s_i with corr_i = ds_i dl_i of the
    /// predictor when `corrector`.
    fn rhs_weights(&mut self, sigma_mu: f64, corrector: bool) {
        for i in 0..self.active.len() {
            if !self.active[i] {
                self.y[i] = 0.0;
                continue;
            }
            let corr = if corrector {
                self.ds[i] * self.dl[i]
            } else {
                0.0
            };
            let w = self.l[i] / self.s[i];
            self.y[i] = w * (self.g[i] + self.s[i]) + (sigma_mu - corr) / self.s[i];
        }
    }

    /// Given dg_i = G_i dz, the slack and multiplier steps.
    fn recover(&mut self, i: usize, dg: f64, sigma_mu: f64, corrector: bool) {
        let corr = if corrector {
            self.ds[i] * self.dl[i]
        } else {
            0.0
        };
        let rc = self.s[i] * self.l[i] - sigma_mu + corr;
        let ds = -(self.g[i] + self.s[i]) - dg;
        self.ds[i] = ds;
        self.dl[i] = -(rc + self.l[i] * ds) / self.s[i];
    }

    fn take_step(&mut self, a: f64) {
        for i in 0..self.active.len() {
            if self.active[i] {
                self.s[i] += a * self.ds[i];
                self.l[i] += a * self.dl[i];
            }
        }
    }

    /// Starting slacks and multipliers of every row (the interior point's y are set by
    /// `rhs_weights` before they are read, so nothing is left from an earlier solve).
    fn init(&mut self) {
        for i in 0..self.active.len() {
            if self.active[i] {
                self.s[i] = (-self.g[i]).max(1.0);
                self.l[i] = 1.0;
            } else {
                self.s[i] = 0.0;
                self.l[i] = 0.0;
            }
        }
    }
}

/// The solver's workspace for one structure.
#[derive(Debug, Clone)]
struct Workspace<const NX: usize, const NU: usize> {
    structure: OcpStructure<NX>,
    x: Vec<SVector<f64, NX>>,
    u: Vec<SVector<f64, NU>>,
    /// Multipliers of x_0 = x_init (0) and of the dynamics k (k + 1), + sign in the
    /// Lagrangian nu^T (A x + B u + c - x+).
    nu: Vec<SVector<f64, NX>>,
    nu_qp: Vec<SVector<f64, NX>>,
    dx: Vec<SVector<f64, NX>>,
    du: Vec<SVector<f64, NU>>,
    /// Iterative refinement: residual of the input stationarity and the correction.
    res_u: Vec<SVector<f64, NU>>,
    ddx: Vec<SVector<f64, NX>>,
    ddu: Vec<SVector<f64, NU>>,
    dnu: Vec<SVector<f64, NX>>,
    r_dyn: Vec<SVector<f64, NX>>,
    fx: Vec<SVector<f64, NX>>,
    fu: Vec<SVector<f64, NU>>,
    qt: Vec<SMatrix<f64, NX, NX>>,
    rt: Vec<SMatrix<f64, NU, NU>>,
    gx: Vec<SVector<f64, NX>>,
    gu: Vec<SVector<f64, NU>>,
    pm: Vec<SMatrix<f64, NX, NX>>,
    pv: Vec<SVector<f64, NX>>,
    kk: Vec<SMatrix<f64, NU, NX>>,
    kff: Vec<SVector<f64, NU>>,
    bpa: Vec<SMatrix<f64, NU, NX>>,
    /// A_k^T and B_k^T of the current QP, formed once per solve before the recursion (the
    /// products that need them are then plain column-form products, and the multipliers'
    /// pass reuses them; docs/performance.md, the fourth round).
    at: Vec<SMatrix<f64, NX, NX>>,
    bt: Vec<SMatrix<f64, NU, NX>>,
    /// L D L^T factors of R~ + B^T P B per stage (None before the first factorisation).
    ldl: Vec<Option<Ldl<NU>>>,
    /// Input rows, stage-major (k * faces + i).
    input: Block,
    /// Upper box sides of x_{k+1}, stage-major (k * NX + j).
    upper: Block,
    /// Lower box sides.
    lower: Block,
    /// The terminal ellipsoid (one row).
    terminal: Block,
    /// P (x_N - c) at the current iterate.
    terminal_grad: SVector<f64, NX>,
    /// P = L L^T.
    terminal_p: SMatrix<f64, NX, NX>,
    /// Whether the structure bounds any state (else the box blocks have no rows and are
    /// skipped).
    state_box: bool,
    /// Number of inequality rows of the current QP (`mark_active`).
    n_ineq: usize,
    /// The polytope's normals column-major (`normals_t[j * faces + i]` = a_i[j]), so that
    /// a stage's rows H u are columns of H scaled by the u_j (vectorises over the rows).
    normals_t: Vec<f64>,
    /// In which form `kk` holds the last solve's feedback gains ([`GainForm`]).
    gain_form: GainForm,
}

/// How the workspace's `kk` holds the feedback gains of the last factorisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GainForm {
    /// No factorisation finished since the solve began.
    Absent,
    /// The equality-constrained recursion's Y_k = L^-1 B^T P A (K_k = -L^-T D^-1 Y_k), for
    /// k >= 1 (stage 0 solves for u_0 directly).
    Reduced,
    /// The interior point's K_k itself, every stage.
    Full,
}

impl<const NX: usize, const NU: usize> Workspace<NX, NU> {
    fn new(s: OcpStructure<NX>) -> Self {
        let n = s.horizon;
        Self {
            structure: s,
            x: vec![SVector::zeros(); n + 1],
            u: vec![SVector::zeros(); n],
            nu: vec![SVector::zeros(); n + 1],
            nu_qp: vec![SVector::zeros(); n + 1],
            dx: vec![SVector::zeros(); n + 1],
            du: vec![SVector::zeros(); n],
            res_u: vec![SVector::zeros(); n],
            ddx: vec![SVector::zeros(); n + 1],
            ddu: vec![SVector::zeros(); n],
            dnu: vec![SVector::zeros(); n + 1],
            r_dyn: vec![SVector::zeros(); n],
            fx: vec![SVector::zeros(); n + 1],
            fu: vec![SVector::zeros(); n],
            qt: vec![SMatrix::zeros(); n + 1],
            rt: vec![SMatrix::zeros(); n],
            gx: vec![SVector::zeros(); n + 1],
            gu: vec![SVector::zeros(); n],
            pm: vec![SMatrix::zeros(); n + 1],
            pv: vec![SVector::zeros(); n + 1],
            kk: vec![SMatrix::zeros(); n],
            kff: vec![SVector::zeros(); n],
            bpa: vec![SMatrix::zeros(); n],
            at: vec![SMatrix::zeros(); n],
            bt: vec![SMatrix::zeros(); n],
            ldl: vec![None; n],
            input: Block {
                active: vec![true; n * s.input_faces],
                ..Block::sized(n * s.input_faces)
            },
            upper: Block::sized(n * NX),
            lower: Block::sized(n * NX),
            terminal: Block::sized(1),
            terminal_grad: SVector::zeros(),
            terminal_p: SMatrix::zeros(),
            state_box: s.state_box.iter().any(|b| *b),
            n_ineq: 0,
            normals_t: vec![0.0; s.input_faces * NU],
            gain_form: GainForm::Absent,
        }
    }

    fn blocks_mut(&mut self) -> [&mut Block; 4] {
        [
            &mut self.input,
            &mut self.upper,
            &mut self.lower,
            &mut self.terminal,
        ]
    }

    fn blocks(&self) -> [&Block; 4] {
        [&self.input, &self.upper, &self.lower, &self.terminal]
    }

    /// Which rows exist for this QP's data: a side with an infinite bound does not; a NaN
    /// bound makes a row whose value is NaN, which the solve refuses (its results are
    /// checked), naming the bound through `check_qp_data`.
    #[inline(always)]
    fn mark_active(&mut self, qp: &OcpQp<NX, NU>) {
        let s = self.structure;
        let n = s.horizon;
        let m = s.input_faces;
        // Input rows: every bound must be finite (a non-finite one makes its row g
        // non-finite, refused likewise), so every row exists; marked once when the workspace
        // is sized.
        self.n_ineq = n * m;
        if self.state_box {
            for k in 0..n {
                for j in 0..NX {
                    let (up, lo) = (qp.state_upper[k][j], qp.state_lower[k][j]);
                    self.upper.active[k * NX + j] = s.state_box[j] && !up.is_infinite();
                    self.lower.active[k * NX + j] = s.state_box[j] && !lo.is_infinite();
                }
            }
            self.n_ineq += self.upper.count() + self.lower.count();
        }
        self.terminal.active[0] = s.terminal_ellipsoid && !qp.terminal_radius.is_infinite();
        if self.terminal.active[0] {
            self.terminal_p = qp.terminal_lt.transpose() * qp.terminal_lt;
            self.n_ineq += 1;
        }
        for (i, a) in qp.input_normals.iter().enumerate() {
            for j in 0..NU {
                self.normals_t[j * m + i] = a[j];
            }
        }
    }

    /// Whether the unconstrained pass's x, u, nu, every present row's g and the terminal
    /// gradient are all finite.
    #[inline(always)]
    fn unconstrained_finite(&self) -> bool {
        let boxes = !self.state_box || (self.upper.rows_finite() && self.lower.rows_finite());
        let terminal = !self.terminal.active[0]
            || (self.terminal.g[0].is_finite()
                && control_core::all_finite(self.terminal_grad.as_slice()));
        let probe = finite_probe(&self.x)
            + finite_probe(&self.u)
            + finite_probe(&self.nu)
            + finite_probe_slice(&self.input.g);
        probe == 0.0 && boxes && terminal
    }

    /// Largest violation g_i > 0 over every row (0 when all hold).
    #[inline(always)]
    fn max_violation(&self) -> f64 {
        // Every input row is present (`mark_active`).
        let mut v = max_slice(&self.input.g, false);
        if self.state_box {
            v = v
                .max(self.upper.max_violation())
                .max(self.lower.max_violation());
        }
        if self.terminal.active[0] {
            v = v.max(self.terminal.g[0]);
        }
        v
    }

    /// g(z) of every row at the current iterate (and the terminal gradient).
    #[inline(always)]
    fn eval_constraints(&mut self, qp: &OcpQp<NX, NU>) {
        let s = self.structure;
        let n = s.horizon;
        let m = s.input_faces;
        for k in 0..n {
            // g = H u_k - h_k: four rows at a time, summed over the columns of H in
            // registers (summing a column at a time into g made each column's pass wait
            // for the previous one's stores).
            let u = &self.u[k];
            let h = &qp.input_bounds[k * m..(k + 1) * m];
            let g = &mut self.input.g[k * m..(k + 1) * m];
            let mut r0 = 0;
            while r0 + 4 <= m {
                let mut acc = [-h[r0], -h[r0 + 1], -h[r0 + 2], -h[r0 + 3]];
                for j in 0..NU {
                    let col = &self.normals_t[j * m + r0..j * m + r0 + 4];
                    for t in 0..4 {
                        acc[t] += col[t] * u[j];
                    }
                }
                g[r0..r0 + 4].copy_from_slice(&acc);
                r0 += 4;
            }
            for r in r0..m {
                let mut acc = -h[r];
                for j in 0..NU {
                    acc += self.normals_t[j * m + r] * u[j];
                }
                g[r] = acc;
            }
            if !self.state_box {
                continue;
            }
            for j in 0..NX {
                let r = k * NX + j;
                if self.upper.active[r] {
                    self.upper.g[r] = self.x[k + 1][j] - qp.state_upper[k][j];
                }
                if self.lower.active[r] {
                    self.lower.g[r] = qp.state_lower[k][j] - self.x[k + 1][j];
                }
            }
        }
        if self.terminal.active[0] {
            let e = self.x[n] - qp.terminal_center;
            let v = qp.terminal_lt * e;
            self.terminal.g[0] = 0.5 * (v.norm_squared() - qp.terminal_radius.powi(2));
            self.terminal_grad = self.terminal_p * e;
        }
    }

    /// Dynamics residuals and the cost gradient at the current iterate.
    #[inline]
    fn eval_residuals(&mut self, qp: &OcpQp<NX, NU>) {
        let n = self.structure.horizon;
        for k in 0..n {
            self.r_dyn[k] = qp.a[k] * self.x[k] + qp.b[k] * self.u[k] + qp.c[k] - self.x[k + 1];
            self.fu[k] = qp.r[k] * self.u[k] + qp.rv[k];
        }
        for k in 0..=n {
            self.fx[k] = qp.q[k] * self.x[k] + qp.qv[k];
        }
    }

    /// Largest primal residual: dynamics defects and |g + s| of every row.
    #[inline]
    fn primal_residual(&self) -> f64 {
        self.blocks()
            .iter()
            .fold(amax_all(&self.r_dyn), |m, b| m.max(b.primal_residual()))
    }

    /// ||grad_z L||_inf with the current multipliers (x_0 excluded: it is fixed), and the
    /// largest |term| summed into it: the scale a relative dual residual is judged against
    /// (as clarabel does), since roundoff in the sum is relative to its largest term.
    #[inline]
    fn dual_residual(&self, qp: &OcpQp<NX, NU>) -> (f64, f64) {
        let s = self.structure;
        let n = s.horizon;
        let m = s.input_faces;
        let (mut r, mut scale): (f64, f64) = (0.0, 0.0);
        for k in 0..n {
            let bnu = qp.b[k].transpose() * self.nu[k + 1];
            let mut hl = SVector::<f64, NU>::zeros();
            for (i, a) in qp.input_normals.iter().enumerate() {
                if self.input.active[k * m + i] {
                    hl += a * self.input.l[k * m + i];
                }
            }
            r = r.max((self.fu[k] + bnu + hl).amax());
            scale = scale.max(self.fu[k].amax()).max(bnu.amax()).max(hl.amax());
        }
        for k in 1..=n {
            let mut gx = self.fx[k] - self.nu[k];
            scale = scale.max(self.fx[k].amax()).max(self.nu[k].amax());
            if k < n {
                let anu = qp.a[k].transpose() * self.nu[k + 1];
                scale = scale.max(anu.amax());
                gx += anu;
            }
            for j in 0..NX {
                let row = (k - 1) * NX + j;
                if self.upper.active[row] {
                    gx[j] += self.upper.l[row];
                    scale = scale.max(self.upper.l[row]);
                }
                if self.lower.active[row] {
                    gx[j] -= self.lower.l[row];
                    scale = scale.max(self.lower.l[row]);
                }
            }
            if k == n && self.terminal.active[0] {
                let t = self.terminal_grad * self.terminal.l[0];
                scale = scale.max(t.amax());
                gx += t;
            }
            r = r.max(gx.amax());
        }
        (r, scale)
    }

    /// The Hessian of the reduced system: Q_k, R_k plus G^T W G (and lambda_T P).
    #[inline]
    fn build_hessian(&mut self, qp: &OcpQp<NX, NU>, with_barrier: bool) {
        let s = self.structure;
        let n = s.horizon;
        let m = s.input_faces;
        for k in 0..=n {
            self.qt[k] = qp.q[k];
        }
        for k in 0..n {
            self.rt[k] = qp.r[k];
        }
        if !with_barrier {
            return;
        }
        for k in 0..n {
            for (i, a) in qp.input_normals.iter().enumerate() {
                let r = k * m + i;
                if self.input.active[r] {
                    let w = self.input.l[r] / self.input.s[r];
                    self.rt[k] += (a * a.transpose()) * w;
                }
            }
            for j in 0..NX {
                let r = k * NX + j;
                let mut w = 0.0;
                if self.upper.active[r] {
                    w += self.upper.l[r] / self.upper.s[r];
                }
                if self.lower.active[r] {
                    w += self.lower.l[r] / self.lower.s[r];
                }
                self.qt[k + 1][(j, j)] += w;
            }
        }
        if self.terminal.active[0] {
            let t = &self.terminal;
            let w = t.l[0] / t.s[0];
            let g = self.terminal_grad;
            self.qt[n] += self.terminal_p * t.l[0] + (g * g.transpose()) * w;
        }
    }

    /// The gradient of the reduced system: grad f + G^T y (y from `Block::rhs_weights`).
    #[inline]
    fn build_gradient(&mut self, qp: &OcpQp<NX, NU>) {
        let s = self.structure;
        let n = s.horizon;
        let m = s.input_faces;
        for k in 0..=n {
            self.gx[k] = self.fx[k];
        }
        for k in 0..n {
            self.gu[k] = self.fu[k];
            for (i, a) in qp.input_normals.iter().enumerate() {
                let y = self.input.y[k * m + i];
                if y != 0.0 {
                    self.gu[k] += a * y;
                }
            }
            for j in 0..NX {
                let r = k * NX + j;
                self.gx[k + 1][j] += self.upper.y[r] - self.lower.y[r];
            }
        }
        if self.terminal.active[0] {
            self.gx[n] += self.terminal_grad * self.terminal.y[0];
        }
    }

    /// Riccati factorisation of the reduced Hessian along the dynamics.
    #[inline]
    fn factor(&mut self, qp: &OcpQp<NX, NU>) -> Result<(), Error> {
        let n = self.structure.horizon;
        self.gain_form = GainForm::Absent;
        self.pm[n] = self.qt[n];
        for k in (0..n).rev() {
            let a = &qp.a[k];
            let b = &qp.b[k];
            let pb = self.pm[k + 1] * b;
            let re = self.rt[k] + b.transpose() * pb;
            let bpa = pb.transpose() * a;
            let Some(ldl) = regularised_ldl(re) else {
                return Err(Error::QpFailed {
                    status: "Riccati factorisation: R + B^T P B is not positive definite"
                        .to_string(),
                    iterations: 0,
                });
            };
            self.kk[k] = -ldl.solve(&bpa);
            if k > 0 {
                // Joseph form Q + K^T R K + (A + B K)^T P (A + B K): a sum of positive
                // semidefinite terms, so P stays semidefinite in floating point even when the
                // barrier weights reach 1e10 (the shorter Q + A^T P A + (B^T P A)^T K
                // cancels and lost definiteness on random instances).
                let kk = &self.kk[k];
                let acl = a + b * kk;
                let p = self.qt[k]
                    + kk.transpose() * self.rt[k] * kk
                    + acl.transpose() * (self.pm[k + 1] * acl);
                self.pm[k] = (p + p.transpose()) * 0.5;
            }
            self.bpa[k] = bpa;
            self.ldl[k] = Some(ldl);
        }
        self.gain_form = GainForm::Full;
        Ok(())
    }

    /// The equality-constrained optimum (dynamics only, every inequality multiplier 0) by
    /// one Riccati recursion on the QP's own data: x, u and the dynamics multipliers nu.
    ///
    /// The cost-to-go V_k(x) = 1/2 x^T P_k x + p_k^T x + const is swept backwards with the
    /// short update P = Q + A^T P A - (B^T P A)^T R~^-1 (B^T P A) (no barrier weights here,
    /// so the Joseph form the interior point needs is not), then the inputs are rolled
    /// forwards from x_0; at stage 0 only u_0 is solved for. Returns ||grad_z L||_inf and
    /// the objective of this optimum (see the multipliers' recursion).
    #[inline(always)]
    fn unconstrained(&mut self, qp: &OcpQp<NX, NU>) -> Result<(f64, f64), Error> {
        let n = self.structure.horizon;
        self.gain_form = GainForm::Absent;
        for k in 0..n {
            self.at[k] = qp.a[k].transpose();
            self.bt[k] = qp.b[k].transpose();
        }
        self.pm[n] = qp.q[n];
        self.pv[n] = qp.qv[n];
        for k in (0..n).rev() {
            let a = &qp.a[k];
            let b = &qp.b[k];
            let (at, bt) = (&self.at[k], &self.bt[k]);
            let p = &self.pm[k + 1];
            // B^T P B as (B^T P) B: the column-form products take their scalars from P and
            // B, which are in memory (broadcast loads), rather than from a product just
            // formed in registers (lane shuffles on the vector units); likewise A^T P B and
            // A^T P A below as (A^T P) B and (A^T P) A.
            let bp = mul(bt, p);
            let mut re = qp.r[k];
            gemm_acc(&mut re, 1.0, &bp, b);
            let Some(ldl) = regularised_ldl(re) else {
                return Err(Error::QpFailed {
                    status: "Riccati recursion: R + B^T P B is not positive definite".to_string(),
                    iterations: 0,
                });
            };
            if k == 0 {
                // Only u_0 is needed: minimise 1/2 u^T R u + r^T u + V_1(A x_0 + B u + c)
                // directly (no gain matrix at the first stage).
                let mut w = qp.c[0];
                gemm_acc(&mut w, 1.0, a, &qp.x0);
                let mut v = self.pv[1];
                gemm_acc(&mut v, 1.0, p, &w);
                let mut g = qp.rv[0];
                gemm_acc(&mut g, 1.0, bt, &v);
                self.kk[0] = SMatrix::zeros();
                self.kff[0] = ldl.forward(&g);
                self.ldl[0] = Some(ldl);
                break;
            }
            // Gradient of V_{k+1} at the affine part of the dynamics.
            let mut v = self.pv[k + 1];
            gemm_acc(&mut v, 1.0, p, &qp.c[k]);
            let mut g = qp.rv[k];
            gemm_acc(&mut g, 1.0, bt, &v);
            // With R~ = L D L^T: Y = L^-1 B^T P A and z = L^-1 g give the gain and offset
            // u = -L^-T D^-1 (Y x + z) and the update P = Q + A^T P A - Y^T D^-1 Y (no
            // N x N back substitution for a gain matrix: the forward pass solves per
            // vector; forming the gain here measured 0.17 us slower over the recursion and
            // 0.1 us faster over the forward pass). Y is formed transposed,
            // Y^T = (A^T P B) L^-T, so that every product here is a column-form one with
            // no transposed copy on the recursion's path.
            let ap = mul(at, p);
            let yt = ldl.solve_right_transposed(&mul(&ap, b));
            let ydt = ldl.scale_columns(&yt);
            let z = ldl.forward(&g);
            let mut pn = qp.q[k];
            gemm_acc(&mut pn, 1.0, &ap, a);
            gemm_nt_acc(&mut pn, -1.0, &ydt, &yt);
            // Symmetric: its lower triangle, mirrored (the triangles differ by rounding;
            // computing only the lower one measured no faster at 5 x 5).
            for j in 1..NX {
                for i in 0..j {
                    pn[(i, j)] = pn[(j, i)];
                }
            }
            self.pm[k] = pn;
            let mut pv = qp.qv[k];
            gemm_acc(&mut pv, 1.0, at, &v);
            gemm_acc(&mut pv, -1.0, &ydt, &z);
            self.pv[k] = pv;
            self.kk[k] = yt.transpose();
            self.kff[k] = z;
            self.ldl[k] = Some(ldl);
        }
        self.x[0] = qp.x0;
        for k in 0..n {
            let Some(ldl) = self.ldl[k].as_ref() else {
                return Err(Error::QpFailed {
                    status: "Riccati forward pass before factorisation".to_string(),
                    iterations: 0,
                });
            };
            let mut w = self.kff[k];
            gemm_acc(&mut w, 1.0, &self.kk[k], &self.x[k]);
            let u = -ldl.backward(&ldl.scale(&w));
            let mut x = qp.c[k];
            gemm_acc(&mut x, 1.0, &qp.a[k], &self.x[k]);
            gemm_acc(&mut x, 1.0, &qp.b[k], &u);
            self.u[k] = u;
            self.x[k + 1] = x;
        }
        // Multipliers by the adjoint recursion of the state stationarity (as `solve_rhs`),
        // and the objective from the same Q x + q: 1/2 x^T Q x + q^T x = 1/2 x^T (Q x + 2 q)
        // (as x^T ((Q x + q) + q)), and likewise for the inputs. The state rows of grad_z L
        // are met by the recursion itself (only their rounding is left), so the input rows
        // R u + r + B^T nu+ carry the residual.
        let mut qx = qp.qv[n];
        gemm_acc(&mut qx, 1.0, &qp.q[n], &self.x[n]);
        self.nu[n] = qx;
        let mut nu_next = qx;
        // The objective's and the stationarity's terms gathered per component (vector
        // lanes, no horizontal sums or maxima inside the loop: those cost about 50 ns here).
        let mut obj_x = self.x[n].component_mul(&(qx + qp.qv[n]));
        let mut obj_u = SVector::<f64, NU>::zeros();
        let mut stat = [0.0f64; NU];
        for k in (0..n).rev() {
            let mut fu = qp.rv[k];
            gemm_acc(&mut fu, 1.0, &qp.r[k], &self.u[k]);
            let mut ru = fu;
            gemm_acc(&mut ru, 1.0, &self.bt[k], &nu_next);
            for i in 0..NU {
                let a = ru[i].abs();
                // A NaN is kept (the result check must see it).
                stat[i] = if a > stat[i] || a.is_nan() {
                    a
                } else {
                    stat[i]
                };
            }
            let mut qx = qp.qv[k];
            gemm_acc(&mut qx, 1.0, &qp.q[k], &self.x[k]);
            let mut nu = qx;
            gemm_acc(&mut nu, 1.0, &self.at[k], &nu_next);
            self.nu[k] = nu;
            nu_next = nu;
            obj_x += self.x[k].component_mul(&(qx + qp.qv[k]));
            obj_u += self.u[k].component_mul(&(fu + qp.rv[k]));
        }
        let objective = 0.5 * (obj_x.sum() + obj_u.sum());
        let stationarity = stat
            .iter()
            .fold(0.0f64, |m, a| if *a > m || a.is_nan() { *a } else { m });
        self.gain_form = GainForm::Reduced;
        Ok((stationarity, objective))
    }

    /// K_k dx with the gains of the last factorisation (see
    /// [`OcpQpSolver::stage_feedback`]).
    #[inline(always)]
    fn stage_feedback(&self, k: usize, dx: &SVector<f64, NX>) -> Option<SVector<f64, NU>> {
        if k >= self.structure.horizon {
            return None;
        }
        match self.gain_form {
            GainForm::Reduced if k > 0 => {
                let ldl = self.ldl[k].as_ref()?;
                Some(-ldl.backward(&ldl.scale(&mul(&self.kk[k], dx))))
            }
            GainForm::Full => Some(mul(&self.kk[k], dx)),
            _ => None,
        }
    }

    /// Solves the reduced QP for the current gradient (after `factor`): dx, du, nu_qp.
    #[inline]
    fn solve_rhs(&mut self, qp: &OcpQp<NX, NU>) -> Result<(), Error> {
        let n = self.structure.horizon;
        self.pv[n] = self.gx[n];
        for k in (0..n).rev() {
            let v = self.pm[k + 1] * self.r_dyn[k] + self.pv[k + 1];
            let Some(ldl) = self.ldl[k].as_ref() else {
                return Err(Error::QpFailed {
                    status: "Riccati solve before factorisation".to_string(),
                    iterations: 0,
                });
            };
            self.kff[k] = -ldl.solve(&(self.gu[k] + qp.b[k].transpose() * v));
            if k > 0 {
                self.pv[k] =
                    self.gx[k] + qp.a[k].transpose() * v + self.bpa[k].transpose() * self.kff[k];
            }
        }
        self.dx[0] = SVector::zeros();
        for k in 0..n {
            self.du[k] = self.kk[k] * self.dx[k] + self.kff[k];
            self.dx[k + 1] = qp.a[k] * self.dx[k] + qp.b[k] * self.du[k] + self.r_dyn[k];
        }
        // Dynamics multipliers by the adjoint recursion of the state stationarity,
        // nu_k = Q_k dx_k + g_k + A_k^T nu_{k+1}, rather than the costate P dx + p: with
        // barrier weights of 1e10 in P the costate form cancels catastrophically and the
        // dual residual stalls above tolerance.
        self.nu_qp[n] = self.qt[n] * self.dx[n] + self.gx[n];
        for k in (0..n).rev() {
            self.nu_qp[k] =
                self.qt[k] * self.dx[k] + self.gx[k] + qp.a[k].transpose() * self.nu_qp[k + 1];
        }
        Ok(())
    }

    /// One step of iterative refinement of the last `solve_rhs` with the same
    /// factorisation. The forward pass satisfies the dynamics and the adjoint recursion the
    /// state stationarity exactly; what is left is the input stationarity
    /// R~ du + g_u + B^T nu+, which the recursion only meets to roundoff times the
    /// condition of R~ (barrier weights of 1e10 and more near the end of the interior
    /// point). The correction solves the same QP with that residual as its gradient.
    #[inline]
    fn refine(&mut self, qp: &OcpQp<NX, NU>) -> Result<(), Error> {
        let n = self.structure.horizon;
        for k in 0..n {
            self.res_u[k] =
                self.rt[k] * self.du[k] + self.gu[k] + qp.b[k].transpose() * self.nu_qp[k + 1];
        }
        self.pv[n] = SVector::zeros();
        for k in (0..n).rev() {
            let v = self.pv[k + 1];
            let Some(ldl) = self.ldl[k].as_ref() else {
                return Err(Error::QpFailed {
                    status: "Riccati refinement before factorisation".to_string(),
                    iterations: 0,
                });
            };
            self.kff[k] = -ldl.solve(&(self.res_u[k] + qp.b[k].transpose() * v));
            if k > 0 {
                self.pv[k] = qp.a[k].transpose() * v + self.bpa[k].transpose() * self.kff[k];
            }
        }
        self.ddx[0] = SVector::zeros();
        for k in 0..n {
            self.ddu[k] = self.kk[k] * self.ddx[k] + self.kff[k];
            self.ddx[k + 1] = qp.a[k] * self.ddx[k] + qp.b[k] * self.ddu[k];
        }
        self.dnu[n] = self.qt[n] * self.ddx[n];
        for k in (0..n).rev() {
            self.dnu[k] = self.qt[k] * self.ddx[k] + qp.a[k].transpose() * self.dnu[k + 1];
        }
        for k in 0..=n {
            self.dx[k] += self.ddx[k];
            self.nu_qp[k] += self.dnu[k];
            if k < n {
                self.du[k] += self.ddu[k];
            }
        }
        Ok(())
    }

    /// Backtracks `alpha` until the terminal row's primal residual |g_T + s_T| after the
    /// step is at most (1 - alpha / 2) times the largest primal residual now. Every other
    /// row is linear, so its residual scales by exactly (1 - alpha); g_T is quadratic and a
    /// full Newton step can overshoot it by 1/2 dx^T P dx, which made the iteration cycle
    /// on active ellipsoids.
    fn curvature_safe_step(&self, qp: &OcpQp<NX, NU>, mut alpha: f64) -> f64 {
        if !self.terminal.active[0] {
            return alpha;
        }
        let n = self.structure.horizon;
        let t = &self.terminal;
        let now = self.primal_residual();
        let residual = |a: f64| {
            let v = qp.terminal_lt * (self.x[n] + self.dx[n] * a - qp.terminal_center);
            (0.5 * (v.norm_squared() - qp.terminal_radius.powi(2)) + t.s[0] + a * t.ds[0]).abs()
        };
        for _ in 0..30 {
            if residual(alpha) <= (1.0 - 0.5 * alpha) * now + f64::EPSILON * (1.0 + now) {
                break;
            }
            alpha *= 0.5;
        }
        alpha
    }

    /// Slack and multiplier steps of every row from dx, du.
    #[inline]
    fn recover(&mut self, qp: &OcpQp<NX, NU>, sigma_mu: f64, corrector: bool) {
        let s = self.structure;
        let n = s.horizon;
        let m = s.input_faces;
        for k in 0..n {
            for (i, a) in qp.input_normals.iter().enumerate() {
                let r = k * m + i;
                if self.input.active[r] {
                    let dg = a.dot(&self.du[k]);
                    self.input.recover(r, dg, sigma_mu, corrector);
                }
            }
            for j in 0..NX {
                let r = k * NX + j;
                let d = self.dx[k + 1][j];
                if self.upper.active[r] {
                    self.upper.recover(r, d, sigma_mu, corrector);
                }
                if self.lower.active[r] {
                    self.lower.recover(r, -d, sigma_mu, corrector);
                }
            }
        }
        if self.terminal.active[0] {
            let dg = self.terminal_grad.dot(&self.dx[n]);
            self.terminal.recover(0, dg, sigma_mu, corrector);
        }
    }
}

/// The Riccati interior-point backend of [`OcpQpSolver`] (see the module docs).
///
/// ```
/// use mpc_core::qp::{OcpQp, OcpQpSolver, OcpSolution, OcpStructure};
/// use mpc_core::{RiccatiOcpSolver, RiccatiSettings};
/// use nalgebra::Matrix1;
/// // min (x1 - 0)^2 + 0.1 u0^2 with x1 = x0 + u0, x0 = 1, |u0| unbounded.
/// let mut qp = OcpQp::<1, 1>::new(OcpStructure { horizon: 1, input_faces: 0, state_box: [false], rate_limits: false, terminal_ellipsoid: false, soft_state_box: false });
/// qp.x0 = nalgebra::Vector1::new(1.0);
/// qp.a[0] = Matrix1::new(1.0);
/// qp.b[0] = Matrix1::new(1.0);
/// qp.q[1] = Matrix1::new(2.0);
/// qp.r[0] = Matrix1::new(0.2);
/// let mut solver = RiccatiOcpSolver::new(RiccatiSettings::default())?;
/// let mut sol = OcpSolution::new(1);
/// solver.solve(&qp, &mut sol)?;
/// assert!((sol.u[0][0] + 1.0 / 1.1).abs() < 1e-9);             // u = -x0 / (1 + 0.1)
/// # Ok::<(), mpc_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct RiccatiOcpSolver<const NX: usize, const NU: usize> {
    settings: RiccatiSettings,
    ws: Option<Box<Workspace<NX, NU>>>,
}

impl<const NX: usize, const NU: usize> RiccatiOcpSolver<NX, NU> {
    /// A solver with the given settings (the workspace is sized on the first solve).
    ///
    /// # Example
    /// One stage, x1 = x0 + u0 from x0 = 1, cost (x1^2 + u0^2) / 2: the optimum is
    /// u0 = -1/2 (set the derivative (1 + u) + u to zero); with the input bound u >= -0.2
    /// (the face -u <= 0.2) it is the bound.
    /// ```
    /// use mpc_core::qp::{OcpQp, OcpQpSolver, OcpSolution, OcpStructure};
    /// use mpc_core::{RiccatiOcpSolver, RiccatiSettings};
    /// use nalgebra::{Matrix1, Vector1};
    /// let structure = |faces| OcpStructure::<1> {
    ///     horizon: 1,
    ///     input_faces: faces,
    ///     state_box: [false],
    ///     rate_limits: false,
    ///     terminal_ellipsoid: false,
    ///     soft_state_box: false,
    /// };
    /// let mut qp = OcpQp::<1, 1>::new(structure(0));
    /// qp.x0 = Vector1::new(1.0);
    /// qp.a[0] = Matrix1::new(1.0);
    /// qp.b[0] = Matrix1::new(1.0);
    /// qp.q[1] = Matrix1::new(1.0); // terminal weight; Q_0 = 0, R_0 = 1 by default
    /// let mut solver = RiccatiOcpSolver::new(RiccatiSettings::default())?;
    /// let mut sol = OcpSolution::new(1);
    /// solver.solve(&qp, &mut sol)?;
    /// assert!((sol.u[0][0] + 0.5).abs() < 1e-9 && (sol.x[1][0] - 0.5).abs() < 1e-9);
    ///
    /// let mut bounded = OcpQp::<1, 1>::new(structure(1));
    /// bounded.x0 = qp.x0;
    /// bounded.a = qp.a.clone();
    /// bounded.b = qp.b.clone();
    /// bounded.q = qp.q.clone();
    /// bounded.input_normals[0] = Vector1::new(-1.0);
    /// bounded.input_bounds[0] = 0.2;
    /// solver.solve(&bounded, &mut sol)?;
    /// assert!((sol.u[0][0] + 0.2).abs() < 1e-6);
    /// # Ok::<(), mpc_core::Error>(())
    /// ```
    ///
    /// # Errors
    /// Invalid settings.
    pub fn new(settings: RiccatiSettings) -> Result<Self, Error> {
        settings.validate()?;
        Ok(Self { settings, ws: None })
    }

    /// The settings.
    pub fn settings(&self) -> &RiccatiSettings {
        &self.settings
    }
}

/// The factorisation L D L^T (L unit lower triangular, D diagonal and positive) of a small
/// symmetric positive-definite matrix, with the reciprocals of D. Without square roots
/// the pivots form a chain of one division each (a Cholesky factor needs a square root
/// and a division per pivot, in sequence; docs/performance.md has the measurement).
/// Fixed-size loops the compiler unrolls; nalgebra's general factorisation and triangular
/// solves were a quarter of the Riccati QP's time at 5 x 5.
#[derive(Debug, Clone, Copy)]
struct Ldl<const N: usize> {
    /// L below the diagonal (the diagonal is 1; the rest of the storage is not used).
    l: SMatrix<f64, N, N>,
    inv_d: SVector<f64, N>,
}

impl<const N: usize> Ldl<N> {
    /// Factors `a` (its lower triangle is read); None unless every pivot is positive and
    /// finite (not positive definite to working precision, or NaN data).
    #[inline(always)]
    fn new(a: &SMatrix<f64, N, N>) -> Option<Self> {
        let mut l = *a;
        let mut d = SVector::<f64, N>::zeros();
        let mut inv_d = SVector::<f64, N>::zeros();
        for j in 0..N {
            let mut dj = l[(j, j)];
            for k in 0..j {
                dj -= l[(j, k)] * l[(j, k)] * d[k];
            }
            if !(dj > 0.0 && dj.is_finite()) {
                return None;
            }
            let inv = 1.0 / dj;
            d[j] = dj;
            inv_d[j] = inv;
            for i in j + 1..N {
                let mut v = l[(i, j)];
                for k in 0..j {
                    v -= l[(i, k)] * l[(j, k)] * d[k];
                }
                l[(i, j)] = v * inv;
            }
        }
        Some(Self { l, inv_d })
    }

    /// L^-1 B by forward substitution in column (axpy) form: each step updates a
    /// contiguous column of L below the diagonal, which vectorises.
    #[inline(always)]
    fn forward<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let l = &self.l;
        let mut x = *b;
        for c in 0..C {
            for j in 0..N {
                let xj = x[(j, c)];
                for i in j + 1..N {
                    x[(i, c)] -= l[(i, j)] * xj;
                }
            }
        }
        x
    }

    /// D^-1 Y (rows scaled).
    #[inline(always)]
    fn scale<const C: usize>(&self, y: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        SMatrix::from_fn(|i, c| y[(i, c)] * self.inv_d[i])
    }

    /// C L^-T (X L^T = C solved a column of X at a time, each a column-form update with
    /// the strict lower triangle's entries as the scalars).
    #[inline(always)]
    fn solve_right_transposed<const R: usize>(&self, c: &SMatrix<f64, R, N>) -> SMatrix<f64, R, N> {
        let l = self.l.as_slice();
        let mut x = *c;
        let xs = x.as_mut_slice();
        for j in 1..N {
            for i in 0..j {
                let s = l[i * N + j];
                for r in 0..R {
                    xs[j * R + r] -= xs[i * R + r] * s;
                }
            }
        }
        x
    }

    /// Y D^-1 (columns scaled).
    #[inline(always)]
    fn scale_columns<const R: usize>(&self, y: &SMatrix<f64, R, N>) -> SMatrix<f64, R, N> {
        SMatrix::from_fn(|r, j| y[(r, j)] * self.inv_d[j])
    }

    /// L^-T Y by back substitution.
    #[inline(always)]
    fn backward<const C: usize>(&self, y: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let l = &self.l;
        let mut x = *y;
        for c in 0..C {
            for i in (0..N).rev() {
                let mut s = x[(i, c)];
                for j in i + 1..N {
                    s -= l[(j, i)] * x[(j, c)];
                }
                x[(i, c)] = s;
            }
        }
        x
    }

    /// Solves L D L^T X = B.
    #[inline(always)]
    fn solve<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        self.backward(&self.scale(&self.forward(b)))
    }
}

/// L D L^T factor of R + B^T P B, which is positive definite in exact arithmetic (R is).
/// With barrier weights of 1e15 and more next to O(1) entries, rounding can leave it
/// numerically indefinite; then a diagonal shift of 1e-14, 1e-12, ... 1e-8 times its
/// largest diagonal entry is added (static regularisation: it perturbs only the Newton
/// step, and the residuals are evaluated exactly, so the iteration still converges to the
/// unperturbed optimum). Only the lower triangle of `re` is read.
#[inline(always)]
fn regularised_ldl<const NU: usize>(re: SMatrix<f64, NU, NU>) -> Option<Ldl<NU>> {
    if let Some(c) = Ldl::new(&re) {
        return Some(c);
    }
    let scale = re.diagonal().amax();
    [1e-14, 1e-12, 1e-10, 1e-8]
        .iter()
        .find_map(|eps| Ldl::new(&(re + SMatrix::identity() * (eps * scale))))
}

/// Largest entry of `v` and 0 (the comparison form `if x > m`, which ignores a NaN as
/// `f64::max` does, in four running lanes: it vectorises, where a fold with `f64::max`
/// over a slice of runtime length runs as scalar code).
#[inline(always)]
fn max_slice(v: &[f64], abs: bool) -> f64 {
    let mut m = [0.0f64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for t in 0..4 {
            let x = if abs { c[t].abs() } else { c[t] };
            m[t] = if x > m[t] { x } else { m[t] };
        }
    }
    for &x in chunks.remainder() {
        let x = if abs { x.abs() } else { x };
        m[0] = if x > m[0] { x } else { m[0] };
    }
    m[0].max(m[1]).max(m[2].max(m[3]))
}

/// The sum of v * 0 over every entry: 0 when all are finite, NaN otherwise (an infinity
/// times 0 is NaN), summed in vector lanes: a vectorised `all_finite` over a list of
/// vectors (one call of it per five-entry vector measured 40 ns slower over the QP).
#[inline(always)]
fn finite_probe<const D: usize>(v: &[SVector<f64, D>]) -> f64 {
    let mut acc = [0.0f64; D];
    for x in v {
        for i in 0..D {
            acc[i] += x[i] * 0.0;
        }
    }
    acc.iter().sum()
}

/// [`finite_probe`] over a slice, four lanes at a time.
#[inline(always)]
fn finite_probe_slice(v: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for t in 0..4 {
            acc[t] += c[t] * 0.0;
        }
    }
    for &x in chunks.remainder() {
        acc[0] += x * 0.0;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// Largest |entry| over a list of vectors.
fn amax_all<const D: usize>(v: &[SVector<f64, D>]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.amax()))
}

impl<const NX: usize, const NU: usize> OcpQpSolver<NX, NU> for RiccatiOcpSolver<NX, NU> {
    /// The gains of the QP last solved: the equality-constrained recursion's when its
    /// optimum was the answer (stage 0 has none: the recursion solves for u_0 directly),
    /// else the interior point's last factorisation's (its barrier weights make the gain
    /// of an active face's direction nearly zero, as an active set's would be).
    fn stage_feedback(&self, k: usize, dx: &SVector<f64, NX>) -> Option<SVector<f64, NU>> {
        self.ws.as_ref()?.stage_feedback(k, dx)
    }

    fn solve(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        #[cfg(target_arch = "x86_64")]
        {
            if control_core::avx2_fma() {
                #[allow(unsafe_code)]
                // SAFETY: the CPU reported AVX2 and FMA (`control_core::avx2_fma`).
                return unsafe { self.solve_avx2(qp, sol) };
            }
        }
        self.solve_portable(qp, sol)
    }
}

impl<const NX: usize, const NU: usize> RiccatiOcpSolver<NX, NU> {
    /// The solve compiled for AVX2 + FMA: the same operations in the same order (no
    /// contraction into FMAs), so the same results, with wider vectors.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn solve_avx2(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        self.solve_portable(qp, sol)
    }

    #[inline(always)]
    fn solve_portable(
        &mut self,
        qp: &OcpQp<NX, NU>,
        sol: &mut OcpSolution<NX, NU>,
    ) -> Result<QpInfo, Error> {
        let start = Instant::now();
        let structure = *qp.structure();
        let n = structure.horizon;
        if sol.x.len() != n + 1 || sol.u.len() != n || sol.dynamics_multipliers.len() != n + 1 {
            return Err(Error::DimensionMismatch {
                what: "QP solution buffer (horizon)",
                expected: n,
                got: sol.u.len(),
            });
        }
        if !riccati_supports(&structure) {
            return Err(Error::Unsupported {
                what: "rate limits and soft state boxes in the Riccati QP backend (use clarabel)",
            });
        }
        if self.ws.as_ref().map(|w| w.structure) != Some(structure) {
            self.ws = None;
        }
        let ws = self
            .ws
            .get_or_insert_with(|| Box::new(Workspace::new(structure)));
        let tol = self.settings.tolerance;
        ws.mark_active(qp);
        let n_ineq = ws.n_ineq;

        // Scale of the primal tolerance: the constraint data (the dual residuals' scale, the
        // cost gradient, is needed only by the interior point).
        let p_scale = 1.0
            + qp.x0
                .amax()
                .max(amax_all(&qp.c))
                .max(max_slice(&qp.input_bounds, true));

        // Equality-constrained optimum (dynamics only) by one recursion on the data.
        //
        // The data are checked through its results (not value by value before): every
        // datum reaches x, u, nu or the rows g through products and sums, where a NaN stays
        // a NaN and an infinity gives an infinity or a NaN (0 * inf is NaN), and the strict
        // upper triangle of R, which the factorisation does not read, reaches the
        // stationarity. Only when a result is not finite, or the recursion fails, is the
        // data searched for the value to name (`check_qp_data`).
        let (unconstrained_stationarity, unconstrained_objective) = match ws.unconstrained(qp) {
            Ok(v) => v,
            Err(e) => {
                check_qp_data(qp)?;
                return Err(e);
            }
        };
        ws.eval_constraints(qp);
        if !(ws.unconstrained_finite()
            && unconstrained_stationarity.is_finite()
            && unconstrained_objective.is_finite())
        {
            check_qp_data(qp)?;
            return Err(Error::QpFailed {
                status: "Riccati recursion: non-finite result from finite data (overflow)"
                    .to_string(),
                iterations: 1,
            });
        }
        let mut iterations = 1u32;
        let feasible = ws.max_violation() <= tol * p_scale;
        let mut status = QpStatus::MaxIterations;
        // Whether the interior point ran (else the unconstrained optimum is the answer and
        // its residuals and constraint values are already known).
        let mut interior = false;
        if n_ineq == 0 || (self.settings.unconstrained_first && feasible) {
            status = QpStatus::Solved;
        } else {
            interior = true;
            check_qp_data(qp)?;
            let d_scale = 1.0 + amax_all(&qp.qv).max(amax_all(&qp.rv));
            for b in ws.blocks_mut() {
                b.init();
            }
            loop {
                ws.eval_residuals(qp);
                ws.eval_constraints(qp);
                let gap: f64 = ws.blocks().iter().map(|b| b.complementarity()).sum();
                let mu = gap / n_ineq as f64;
                let primal = ws.primal_residual();
                let (dual, dual_terms) = ws.dual_residual(qp);
                // The duality gap s^T lambda bounds the objective's distance from the
                // optimum, so it is judged against the objective (as clarabel's gap test).
                let objective = qp.objective(&ws.x, &ws.u);
                if primal <= tol * p_scale
                    && dual <= tol * d_scale.max(1.0 + dual_terms)
                    && gap <= tol * (1.0 + objective.abs())
                {
                    status = QpStatus::Solved;
                    break;
                }
                if iterations > self.settings.max_iter {
                    break;
                }
                iterations += 1;
                // Predictor (affine scaling).
                ws.build_hessian(qp, true);
                ws.factor(qp)?;
                for b in ws.blocks_mut() {
                    b.rhs_weights(0.0, false);
                }
                ws.build_gradient(qp);
                ws.solve_rhs(qp)?;
                ws.refine(qp)?;
                ws.recover(qp, 0.0, false);
                let a_aff = ws
                    .blocks()
                    .iter()
                    .fold(1.0, |a: f64, b| a.min(b.max_step()));
                let mu_aff = ws
                    .blocks()
                    .iter()
                    .map(|b| b.complementarity_after(a_aff))
                    .sum::<f64>()
                    / n_ineq as f64;
                let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
                // Corrector (same factorisation, new right-hand side).
                for b in ws.blocks_mut() {
                    b.rhs_weights(sigma * mu, true);
                }
                ws.build_gradient(qp);
                ws.solve_rhs(qp)?;
                ws.refine(qp)?;
                ws.recover(qp, sigma * mu, true);
                let a_max = ws
                    .blocks()
                    .iter()
                    .fold(1.0, |a: f64, b| a.min(b.max_step()));
                let alpha = ws.curvature_safe_step(qp, (0.995 * a_max).min(1.0));
                for k in 0..=n {
                    ws.x[k] += ws.dx[k] * alpha;
                    let dnu = ws.nu_qp[k] - ws.nu[k];
                    ws.nu[k] += dnu * alpha;
                    if k < n {
                        ws.u[k] += ws.du[k] * alpha;
                    }
                }
                for b in ws.blocks_mut() {
                    b.take_step(alpha);
                }
                // Multipliers that grow without bound certify (in the limit) that no
                // feasible point exists: a Farkas direction.
                let l_max = ws
                    .blocks()
                    .iter()
                    .flat_map(|b| b.l.iter())
                    .fold(0.0, |m: f64, l| m.max(l.abs()));
                if l_max.is_nan() || l_max > 1e12 * d_scale {
                    return Err(Error::Infeasible {
                        what: "MPC QP (Riccati interior point)",
                        status: format!(
                            "multipliers diverge ({l_max:e}) after {iterations} iterations"
                        ),
                    });
                }
                let finite = ws.x.iter().all(|x| x.iter().all(|v| v.is_finite()))
                    && ws.u.iter().all(|u| u.iter().all(|v| v.is_finite()));
                if !finite {
                    return Err(Error::QpFailed {
                        status: "Riccati interior point: non-finite iterate".to_string(),
                        iterations,
                    });
                }
            }
            if status != QpStatus::Solved {
                // A primal residual that stays large means no feasible point was found:
                // report it as infeasibility rather than return a point that violates the
                // constraints (the dispatcher asks clarabel for a certificate).
                let primal = ws.primal_residual();
                if primal > tol.sqrt() * p_scale {
                    return Err(Error::Infeasible {
                        what: "MPC QP (Riccati interior point)",
                        status: format!("primal residual {primal:e} after {iterations} iterations"),
                    });
                }
            }
        }
        if interior {
            ws.eval_residuals(qp);
            ws.eval_constraints(qp);
        }
        sol.x.copy_from_slice(&ws.x);
        sol.u.copy_from_slice(&ws.u);
        for (d, v) in sol.dynamics_multipliers.iter_mut().zip(&ws.nu) {
            // clarabel's sign: its equality rows read x+ - A x - B u = c.
            *d = -v;
        }
        let (stationarity, objective) = if interior {
            (ws.dual_residual(qp).0, qp.objective(&ws.x, &ws.u))
        } else {
            (unconstrained_stationarity, unconstrained_objective)
        };
        sol.stationarity = stationarity;
        Ok(QpInfo {
            status,
            iterations,
            objective,
            time: start.elapsed(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::OcpStructure;

    /// A QP whose input box is active at the first stages (the interior point runs) or
    /// inactive (the unconstrained pass answers), depending on `bound`.
    fn qp(bound: f64) -> OcpQp<2, 1> {
        let n = 4;
        let mut qp = OcpQp::<2, 1>::new(OcpStructure {
            horizon: n,
            input_faces: 2,
            state_box: [false; 2],
            rate_limits: false,
            terminal_ellipsoid: false,
            soft_state_box: false,
        });
        qp.x0 = SVector::from([1.0, -0.5]);
        qp.input_normals = vec![SVector::from([1.0]), SVector::from([-1.0])];
        for k in 0..n {
            qp.a[k] = SMatrix::<f64, 2, 2>::new(1.0, 0.1 + 0.01 * k as f64, -0.05, 0.98);
            qp.b[k] = SMatrix::<f64, 2, 1>::new(0.005, 0.1);
            qp.c[k] = SVector::from([0.001 * k as f64, -0.002]);
            qp.r[k] = SMatrix::identity() * 0.1;
            qp.rv[k] = SVector::from([0.01]);
            qp.input_bounds[2 * k] = bound;
            qp.input_bounds[2 * k + 1] = bound;
        }
        for k in 0..=n {
            qp.q[k] = SMatrix::<f64, 2, 2>::new(2.0, 0.3, 0.3, 1.0);
            qp.qv[k] = SVector::from([0.1, -0.2]);
        }
        qp
    }

    /// The AVX2 build of the solve computes the same operations in the same order as the
    /// portable one: bit-identical iterates, on both the unconstrained and the
    /// interior-point path.
    #[test]
    fn avx2_build_is_bit_identical_to_the_portable_code() {
        if !control_core::avx2_fma() {
            return; // Only the portable code runs on this CPU.
        }
        for bound in [100.0, 0.02] {
            let qp = qp(bound);
            let mut fast = RiccatiOcpSolver::<2, 1>::new(RiccatiSettings::default()).unwrap();
            let mut plain = fast.clone();
            let (mut a, mut b) = (OcpSolution::new(4), OcpSolution::new(4));
            #[cfg(target_arch = "x86_64")]
            #[allow(unsafe_code)]
            // SAFETY: `avx2_fma` returned true above.
            let ia = unsafe { fast.solve_avx2(&qp, &mut a).unwrap() };
            let ib = plain.solve_portable(&qp, &mut b).unwrap();
            assert_eq!(ia.iterations, ib.iterations);
            assert_eq!(bound < 1.0, ia.iterations > 1, "the path this case is for");
            assert_eq!(
                (a.x, a.u, a.dynamics_multipliers),
                (b.x, b.u, b.dynamics_multipliers)
            );
            assert_eq!(ia.objective, ib.objective);
        }
    }

    /// The L D L^T factorisation solves its system to rounding, and refuses an indefinite
    /// or NaN matrix.
    #[test]
    fn ldl_solves_and_refuses_indefinite_matrices() {
        let m = SMatrix::<f64, 3, 3>::new(4.0, 1.0, 0.5, 1.0, 3.0, -0.2, 0.5, -0.2, 2.0);
        let b = SMatrix::<f64, 3, 2>::new(1.0, 0.0, -2.0, 1.0, 0.5, 3.0);
        let x = Ldl::new(&m).unwrap().solve(&b);
        assert!((m * x - b).amax() < 1e-14);
        let indefinite = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0);
        assert!(Ldl::new(&indefinite).is_none());
        assert!(Ldl::new(&SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 1.0)).is_none());
    }

    /// The gains `stage_feedback` returns are those of the QP's optimal affine policy
    /// u_k = K_k x_k + k_k: solving the same QP from another initial state moves every
    /// u_k (k >= 1) by exactly K_k times the move of x_k (the recursion's gains do not
    /// depend on x_0). On the interior point's path (inactive faces, started without the
    /// unconstrained pass) the barrier weights vanish and its gains agree to its tolerance;
    /// where a face is active the gain in its direction is nearly zero.
    #[test]
    fn the_stage_feedback_is_the_gain_of_the_optimal_policy() {
        let n = 4;
        let mut solver = RiccatiOcpSolver::<2, 1>::new(RiccatiSettings::default()).unwrap();
        let dx = SVector::from([0.3, -0.2]);
        assert!(
            solver.stage_feedback(1, &dx).is_none(),
            "no gain before a solve"
        );
        let mut qp = qp(100.0);
        let (mut a, mut b) = (OcpSolution::new(n), OcpSolution::new(n));
        solver.solve(&qp, &mut a).unwrap();
        qp.x0 += SVector::from([0.4, 0.7]);
        solver.solve(&qp, &mut b).unwrap();
        for k in 1..n {
            let du = solver.stage_feedback(k, &(b.x[k] - a.x[k])).unwrap();
            approx::assert_relative_eq!(du, b.u[k] - a.u[k], epsilon = 1e-12, max_relative = 1e-10);
        }
        // The equality-constrained recursion solves u_0 directly (no gain), and there is
        // no stage n.
        assert!(solver.stage_feedback(0, &dx).is_none());
        assert!(solver.stage_feedback(n, &dx).is_none());

        // The interior point's last factorisation, every stage (u_0's gain included).
        let mut ipm = RiccatiOcpSolver::<2, 1>::new(RiccatiSettings {
            unconstrained_first: false,
            ..Default::default()
        })
        .unwrap();
        let mut c = OcpSolution::new(n);
        let info = ipm.solve(&qp, &mut c).unwrap();
        assert!(info.iterations > 1, "the interior point ran");
        for k in 1..n {
            let du = ipm.stage_feedback(k, &(b.x[k] - a.x[k])).unwrap();
            approx::assert_relative_eq!(du, b.u[k] - a.u[k], epsilon = 1e-7, max_relative = 1e-6);
        }
        let free = ipm.stage_feedback(0, &dx).unwrap()[0].abs();
        assert!(free > 1e-3, "a free u_0 answers the deviation: {free:e}");

        // Stage 0's input held on its face u_0 <= 0.02 (|u_0| = 0.02 at the optimum): a
        // state deviation hardly moves it.
        let bound = 0.02;
        let mut active = OcpSolution::new(n);
        ipm.solve(&self::qp(bound), &mut active).unwrap();
        assert!(
            (active.u[0][0].abs() - bound).abs() < 1e-6,
            "u_0 {}",
            active.u[0][0]
        );
        let held = ipm.stage_feedback(0, &dx).unwrap()[0].abs();
        assert!(held < 1e-3 * free, "held {held:e}, free {free:e}");
    }
}

//! The project's NMPC against OpEn (`optimization_engine` 0.12, PANOC) on the same OCPs and
//! the same recorded instances, in one criterion run:
//!
//! - **inner NMPC** (the paper's eq. 24-30, dtau reading): error dynamics about the desired
//!   velocity, 5 states, 5 inputs, N = 5, Q = 300 I, R = 0.01 I, terminal penalty P of
//!   Theorem 1, thrust limits; no terminal *set* (OpEn would need its augmented-Lagrangian
//!   layer for it, so both solve the problem without it);
//! - **single-loop NMPC** (Sec. 4.2): x = [eta; nu], 10 states, pose cost on the previewed
//!   helix, the same limits.
//!
//! **Instances.** The whole 400 s run of eq. 40 (800 samples, transient and steady state)
//! of DNN + NMPC (inner) and of the single-loop NMPC, recorded once and written to
//! `target/bench/inner_sequence.csv` (`k, nu_d (5), eta (5), nu (5)`, 17 significant
//! digits) and `target/bench/single_sequence.csv` (`k, eta (5), nu (5)`), so that another
//! solver can replay exactly these problems. Both solvers go through the sequence in order,
//! each warm-started from its own shifted previous solution; instance set-up (the sample's
//! model and shift) happens outside the timed region for both: only the solve is timed.
//!
//! **Same problem.** The project's NMPC takes the generalised force tau in the thrust
//! polytope {T f : f_min <= f <= f_max} (its H-representation from
//! `ThrusterLayout::feasible_tau_polytope`); OpEn needs a set with a cheap projection, so
//! its decision is the six thrusts per stage in the box, tau = T f. The feasible taus are
//! the same set and the cost depends on tau only, so the optima coincide (the bench prints
//! the largest difference of the applied tau over the sequence).
//!
//! **OpEn at its best.** Its gradient is what its users get from CasADi: reverse mode. A
//! single-shooting rollout that tapes every RK4 stage's evaluation points, then the adjoint
//! sweep pushing lambda back through each RK4 step by four continuous vector-Jacobian
//! products at the taped points (no forward recomputation, no Jacobian matrix formed; for
//! the error dynamics the VJP is M^-T lambda and one transpose product), times T^T for the
//! thrusts. A cost and a gradient asked at the same point share one rollout (PANOC asks
//! for both at each new iterate). Rollout and sweep are compiled for AVX2 + FMA where the
//! CPU has them, as the project's kernels are. L-BFGS memory 10 (OpEn's default is 5; 10
//! took fewer iterations here). Before issue #26 the sweep recomputed each stage's forward
//! evaluations and the cost had a rollout of its own: the same iterations and answers at
//! about twice the time (docs/performance.md).
//!
//! **Units and tolerance.** OpEn's tolerance is absolute on its fixed-point residual, so
//! its thrusts are scaled to kN and the tolerance is 1e-6 (a projected-gradient step of
//! about 1e-3 N). The project's SQP stops when its Gauss-Newton step is below
//! `step_tolerance * (1 + ||u||_inf)`. The inner NMPC's input is the deviation dtau from
//! the feed-forward (about 1 N or less), not the force, so 2e-6 asks for a step of a few
//! 1e-6 N: far tighter than OpEn's. What the two deliver is measured, not assumed: the
//! bench solves every instance cold to 1e-11 and prints each solver's largest distance
//! from that optimum (project 2.0e-6 N, OpEn 1.0e-2 N on the inner instances).
//! `PEERS_SQP_TOL=1e-4` replays the bench at a tolerance whose answers are still about
//! 90 times closer to the optimum than OpEn's (1.2e-4 N), `PEERS_SQP_TOL=1e-3` at one
//! whose answers are still closer than OpEn's at the median and the 99th percentile
//! (matched accuracy). `PEERS_OPEN_TOL` sets OpEn's tolerance the other way: tighter
//! tolerances cost OpEn hundreds of iterations and do not bring its warm-started answers
//! to the project's (its test is on gamma times the fixed-point residual, gamma its step
//! from the Lipschitz estimate of the start; docs/performance.md).
//!
//! Before the comparison the bench checks OpEn's gradient against central differences of
//! its cost at every 80th instance and prints the largest relative error (about 1e-10): the
//! peer's derivative is checked, not assumed.
//!
//! Prints, per OCP: medians, 99th percentiles, their ratios and the mean iterations of
//! both, over two timed passes of the 800 instances (a first pass warms up), the largest
//! distances from the optimum, and how many of the project's solves ended at the converged
//! warm start (0 SQP iterations, `mpc_core::NmpcSettings::early_exit`) and of OpEn's at its
//! iteration limit; then the distances' median and 99th percentile, and how the solves
//! spread over 0, 1, 2, 3 and 4 or more iterations (where the median solve lies).
//!
//! Run: `cargo bench --bench peers`

use control_core::{ContinuousJacobian, DiscreteDynamics, Policy, Rk4};
use criterion::{Criterion, criterion_group, criterion_main};
use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
use nalgebra::{SMatrix, SVector, Vector5};
use optimization_engine::{
    Problem, SolverError, constraints::Rectangle, panoc::PANOCCache, panoc::PANOCOptimizer,
};
use rov_alloc::ThrusterLayout;
use rov_model::{Rov5Dof, VehiclePlant, VelocityErrorDynamics, yaw_shift};
use rov_paper::controllers::{
    SingleLoopNmpc, State, inner_terminal_set, paper_design, single_loop_terminal_set, split,
    tracking_reference,
};
use rov_paper::{DisturbanceKind, Scenario, dnn};
use std::cell::RefCell;
use std::hint::black_box;
use std::time::{Duration, Instant};

const N: usize = 5;
const M: usize = 6;
/// OpEn's decision unit: kN.
const KN: f64 = 1000.0;
const OPEN_TOL: f64 = 1e-6;
const SQP_TOL: f64 = 2e-6;
/// OpEn's iteration limit per solve.
const OPEN_MAX_ITER: usize = 500;

/// OpEn's tolerance (in kN): [`OPEN_TOL`], or `PEERS_OPEN_TOL` from the environment (to
/// replay the bench with OpEn asked for the project's accuracy).
fn open_tol() -> f64 {
    std::env::var("PEERS_OPEN_TOL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(OPEN_TOL)
}

/// The project's step tolerance: [`SQP_TOL`], or `PEERS_SQP_TOL` from the environment (to
/// replay the bench at another accuracy).
fn sqp_tol() -> f64 {
    std::env::var("PEERS_SQP_TOL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(SQP_TOL)
}

/// The exact first input of every instance: a cold, tight solve (step tolerance 1e-11, no
/// early exit, no warm start) of the same OCP, to measure how far each solver's answer is
/// from the optimum.
fn exact_first_inputs(
    len: usize,
    mut solve: impl FnMut(usize) -> (Vector5<f64>, mpc_core::SolveInfo),
) -> Vec<Vector5<f64>> {
    (0..len)
        .map(|i| {
            let (u, info) = solve(i);
            assert_eq!(info.status, mpc_core::SolveStatus::Converged, "{info:?}");
            u
        })
        .collect()
}

fn exact_settings<const NX: usize>(s: NmpcSettings<NX, 5>) -> NmpcSettings<NX, 5> {
    NmpcSettings {
        step_tolerance: 1e-11,
        max_sqp_iter: 100,
        warm_start: false,
        early_exit: false,
        ..s
    }
}

/// One OCP instance: the model at this sample, start state, references and input shift s
/// (model input w = T f - s; cost on w - w_ref).
struct Instance<Mo, const NX: usize> {
    model: Mo,
    x0: SVector<f64, NX>,
    x_ref: Vec<SVector<f64, NX>>,
    w_ref: Vec<Vector5<f64>>,
    shift: Vector5<f64>,
}

/// The OCP's fixed data.
struct Ocp<const NX: usize> {
    q: SMatrix<f64, NX, NX>,
    r: SMatrix<f64, 5, 5>,
    p: SMatrix<f64, NX, NX>,
    t: SMatrix<f64, 5, M>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl<const NX: usize> Ocp<NX> {
    fn new(q: SMatrix<f64, NX, NX>, p: SMatrix<f64, NX, NX>) -> Self {
        let layout = ThrusterLayout::paper();
        let lower: Vec<f64> = (0..N)
            .flat_map(|_| layout.lower().iter().map(|v| v / KN))
            .collect();
        let upper: Vec<f64> = (0..N)
            .flat_map(|_| layout.upper().iter().map(|v| v / KN))
            .collect();
        Self {
            q,
            r: SMatrix::identity() * 0.01,
            p,
            t: *layout.matrix(),
            lower,
            upper,
        }
    }

    fn input(&self, f: &[f64], k: usize, shift: &Vector5<f64>) -> Vector5<f64> {
        let fk = SVector::<f64, M>::from_column_slice(&f[k * M..(k + 1) * M]) * KN;
        self.t * fk - shift
    }
}

/// OpEn's workspace (the closures are `Fn`, so buffers sit in a RefCell): the rollout's
/// states and its tape (the three inner RK4 evaluation points of every stage; the first is
/// the stage's state), with the decision it was taken at and its cost, so that a cost and
/// a gradient asked at the same point share one rollout, and the reverse sweep recomputes
/// nothing forward.
struct OpenBuffers<const NX: usize> {
    x: Vec<SVector<f64, NX>>,
    tape: Vec<[SVector<f64, NX>; 3]>,
    at: Vec<f64>,
    cost: f64,
    valid: bool,
}

impl<const NX: usize> OpenBuffers<NX> {
    fn new() -> Self {
        Self {
            x: vec![SVector::zeros(); N + 1],
            tape: vec![[SVector::zeros(); 3]; N],
            at: vec![0.0; N * M],
            cost: 0.0,
            valid: false,
        }
    }
}

/// The OCP's model must be one RK4 sub-step per sample for the taped sweep.
fn rk4_step_length<C>(model: &Rk4<C>) -> f64 {
    assert_eq!(
        model.substeps(),
        1,
        "the taped sweep is written for one RK4 sub-step"
    );
    model.dt()
}

/// The rollout from x0 with the tape and the cost, unless the tape is already at `f`.
/// The RK4 arithmetic is `control_core::rk4`'s, operation for operation (the same
/// discrete model as the project's).
#[inline(always)]
fn open_rollout<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    ocp: &Ocp<NX>,
    inst: &Instance<Rk4<C>, NX>,
    f: &[f64],
    b: &mut OpenBuffers<NX>,
) -> Result<(), SolverError> {
    if b.valid && b.at == f {
        return Ok(());
    }
    b.valid = false;
    let h = rk4_step_length(&inst.model);
    let c = inst.model.model();
    let bad = |_| SolverError::NotFiniteComputation("model step");
    b.x[0] = inst.x0;
    let mut j = 0.0;
    for k in 0..N {
        let w = ocp.input(f, k, &inst.shift);
        let x = b.x[k];
        let e = x - inst.x_ref[k];
        let dw = w - inst.w_ref[k];
        j += (e.transpose() * ocp.q * e)[0] + (dw.transpose() * ocp.r * dw)[0];
        let t = inst.model.time_of(k);
        let k1 = c.derivative(&x, &w, t).map_err(bad)?;
        let x2 = x + k1 * (h / 2.0);
        let k2 = c.derivative(&x2, &w, t + h / 2.0).map_err(bad)?;
        let x3 = x + k2 * (h / 2.0);
        let k3 = c.derivative(&x3, &w, t + h / 2.0).map_err(bad)?;
        let x4 = x + k3 * h;
        let k4 = c.derivative(&x4, &w, t + h).map_err(bad)?;
        let next = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        if !next.iter().all(|v| v.is_finite()) {
            return Err(SolverError::NotFiniteComputation("model step"));
        }
        b.tape[k] = [x2, x3, x4];
        b.x[k + 1] = next;
    }
    let e = b.x[N] - inst.x_ref[N];
    b.cost = j + (e.transpose() * ocp.p * e)[0];
    b.at.copy_from_slice(f);
    b.valid = true;
    Ok(())
}

/// OpEn's cost: from the tape when the gradient was just taken at the same point.
fn open_cost<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    ocp: &Ocp<NX>,
    inst: &Instance<Rk4<C>, NX>,
    f: &[f64],
    bufs: &RefCell<OpenBuffers<NX>>,
) -> Result<f64, SolverError> {
    let mut b = bufs.borrow_mut();
    dispatch_rollout(ocp, inst, f, &mut b)?;
    Ok(b.cost)
}

/// OpEn's gradient as its users get it at their best (reverse mode, what CasADi generates
/// for OpEn, with the forward pass taped): the rollout (shared with the cost at the same
/// point), then the adjoint sweep pushing lambda back through each RK4 step with four
/// continuous vector-Jacobian products at the taped points (no forward recomputation, no
/// Jacobian matrix formed; for the error dynamics the VJP is M^-T lambda and one
/// transpose product), times T^T for the thrusts.
fn open_gradient<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    ocp: &Ocp<NX>,
    inst: &Instance<Rk4<C>, NX>,
    f: &[f64],
    grad: &mut [f64],
    bufs: &RefCell<OpenBuffers<NX>>,
) -> Result<(), SolverError> {
    let mut guard = bufs.borrow_mut();
    dispatch_rollout(ocp, inst, f, &mut guard)?;
    dispatch_sweep(ocp, inst, f, grad, &guard)
}

/// The reverse sweep over the tape: lambda_N = 2 P e_N; per stage, backwards through
/// RK4's four evaluations (the arithmetic of `Rk4::integrate_with_adjoint` with its
/// recomputed forward stages replaced by the tape), grad_w_k = 2 R dw_k + B_k^T
/// lambda_{k+1}, lambda_k = 2 Q e_k + A_k^T lambda_{k+1}.
#[inline(always)]
fn open_sweep<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    ocp: &Ocp<NX>,
    inst: &Instance<Rk4<C>, NX>,
    f: &[f64],
    grad: &mut [f64],
    b: &OpenBuffers<NX>,
) -> Result<(), SolverError> {
    let h = rk4_step_length(&inst.model);
    let c = inst.model.model();
    let bad = |_| SolverError::NotFiniteComputation("model adjoint");
    let mut lambda = ocp.p * (b.x[N] - inst.x_ref[N]) * 2.0;
    for k in (0..N).rev() {
        let w = ocp.input(f, k, &inst.shift);
        let t = inst.model.time_of(k);
        let [x2, x3, x4] = &b.tape[k];
        let gx = lambda;
        let a4 = c
            .derivative_adjoint(x4, &w, t + h, &(gx * (h / 6.0)))
            .map_err(bad)?;
        let g3 = gx * (h / 3.0) + a4.x * h;
        let a3 = c
            .derivative_adjoint(x3, &w, t + h / 2.0, &g3)
            .map_err(bad)?;
        let g2 = gx * (h / 3.0) + a3.x * (h / 2.0);
        let a2 = c
            .derivative_adjoint(x2, &w, t + h / 2.0, &g2)
            .map_err(bad)?;
        let g1 = gx * (h / 6.0) + a2.x * (h / 2.0);
        let a1 = c.derivative_adjoint(&b.x[k], &w, t, &g1).map_err(bad)?;
        let adj_x = gx + a4.x + a3.x + a2.x + a1.x;
        let adj_u = a4.u + a3.u + a2.u + a1.u;
        let gw = ocp.r * (w - inst.w_ref[k]) * 2.0 + adj_u;
        let gf = ocp.t.tr_mul(&gw) * KN;
        grad[k * M..(k + 1) * M].copy_from_slice(gf.as_slice());
        lambda = ocp.q * (b.x[k] - inst.x_ref[k]) * 2.0 + adj_x;
    }
    Ok(())
}

/// The rollout compiled for AVX2 + FMA where the CPU has them, as the project's kernels
/// are (`control_core::avx2_fma`): OpEn's generated C would be built with the same flags.
fn dispatch_rollout<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    ocp: &Ocp<NX>,
    inst: &Instance<Rk4<C>, NX>,
    f: &[f64],
    b: &mut OpenBuffers<NX>,
) -> Result<(), SolverError> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn avx2<C: ContinuousJacobian<NX, 5>, const NX: usize>(
            ocp: &Ocp<NX>,
            inst: &Instance<Rk4<C>, NX>,
            f: &[f64],
            b: &mut OpenBuffers<NX>,
        ) -> Result<(), SolverError> {
            open_rollout(ocp, inst, f, b)
        }
        if control_core::avx2_fma() {
            #[allow(unsafe_code)]
            // SAFETY: the CPU reported AVX2 and FMA.
            return unsafe { avx2(ocp, inst, f, b) };
        }
    }
    open_rollout(ocp, inst, f, b)
}

/// The sweep, dispatched as [`dispatch_rollout`].
fn dispatch_sweep<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    ocp: &Ocp<NX>,
    inst: &Instance<Rk4<C>, NX>,
    f: &[f64],
    grad: &mut [f64],
    b: &OpenBuffers<NX>,
) -> Result<(), SolverError> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,fma")]
        fn avx2<C: ContinuousJacobian<NX, 5>, const NX: usize>(
            ocp: &Ocp<NX>,
            inst: &Instance<Rk4<C>, NX>,
            f: &[f64],
            grad: &mut [f64],
            b: &OpenBuffers<NX>,
        ) -> Result<(), SolverError> {
            open_sweep(ocp, inst, f, grad, b)
        }
        if control_core::avx2_fma() {
            #[allow(unsafe_code)]
            // SAFETY: the CPU reported AVX2 and FMA.
            return unsafe { avx2(ocp, inst, f, grad, b) };
        }
    }
    open_sweep(ocp, inst, f, grad, b)
}

/// OpEn solver state: cache, warm start and buffers.
struct OpenSolver<const NX: usize> {
    cache: PANOCCache,
    f: Vec<f64>,
    bufs: RefCell<OpenBuffers<NX>>,
}

impl<const NX: usize> OpenSolver<NX> {
    fn new() -> Self {
        Self {
            cache: PANOCCache::new(N * M, open_tol(), 10),
            f: vec![0.0; N * M],
            bufs: RefCell::new(OpenBuffers::new()),
        }
    }

    /// Shift the previous solution by one stage (last stage held) and solve.
    fn solve<C: ContinuousJacobian<NX, 5>>(
        &mut self,
        ocp: &Ocp<NX>,
        inst: &Instance<Rk4<C>, NX>,
    ) -> usize {
        self.f.copy_within(M.., 0);
        // A new instance (model, x0): the tape of the last one does not apply.
        self.bufs.borrow_mut().valid = false;
        let bounds = Rectangle::new(Some(&ocp.lower), Some(&ocp.upper));
        let bufs = &self.bufs;
        let problem = Problem::new(
            &bounds,
            |f: &[f64], g: &mut [f64]| open_gradient(ocp, inst, f, g, bufs),
            |f: &[f64], c: &mut f64| {
                *c = open_cost(ocp, inst, f, bufs)?;
                Ok(())
            },
        );
        let mut opt = PANOCOptimizer::new(problem, &mut self.cache).with_max_iter(OPEN_MAX_ITER);
        let status = opt.solve(&mut self.f).expect("OpEn solve");
        status.iterations()
    }

    fn first_tau(&self, ocp: &Ocp<NX>) -> Vector5<f64> {
        ocp.input(&self.f, 0, &Vector5::zeros())
    }
}

/// Samples of the recorded sequences: the whole 400 s run of eq. 40 (transient and steady
/// state).
const SAMPLES: usize = 800;

/// Records the inner loop's operating points (nu_d, eta, nu) along the 800 samples of the
/// 400 s DNN + NMPC run, and writes them to `target/bench/inner_sequence.csv`.
fn inner_sequence() -> Vec<(Vector5<f64>, Vector5<f64>, Vector5<f64>)> {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let vehicle = sc.vehicle();
    let design = paper_design().unwrap();
    let mut outer = design
        .outer(dual_loop::Outer::dnn(dnn::committed_network().unwrap()))
        .unwrap();
    let mut inner = design.inner_nmpc().unwrap();
    let plant = Rk4::new(
        VehiclePlant::<_, 5, 10>::new(vehicle.clone(), sc.current()).unwrap(),
        sc.ts,
        10,
    )
    .unwrap();
    let mut x = VehiclePlant::<Rov5Dof, 5, 10>::join(&sc.start, &Vector5::zeros());
    let mut r = tracking_reference();
    let mut seq = Vec::new();
    for k in 0..SAMPLES {
        r.fill(&sc, &vehicle, k);
        let nu_d = outer.act(&x, &r).unwrap();
        let (eta, nu) = split(&x);
        seq.push((nu_d, eta, nu));
        let tau = inner.act(&x, &nu_d).unwrap();
        x = plant.step(&x, &tau, k).unwrap();
    }
    let mut csv = String::from(
        "k,nu_d_u,nu_d_v,nu_d_w,nu_d_q,nu_d_r,eta_x,eta_y,eta_z,eta_theta,eta_psi,nu_u,nu_v,nu_w,nu_q,nu_r\n",
    );
    for (k, (nu_d, eta, nu)) in seq.iter().enumerate() {
        csv.push_str(&k.to_string());
        for v in nu_d.iter().chain(eta.iter()).chain(nu.iter()) {
            // 17 significant digits: the f64 round-trips exactly.
            csv.push_str(&format!(",{v:.16e}"));
        }
        csv.push('\n');
    }
    write_record("inner_sequence.csv", &csv);
    seq
}

/// Writes a recorded sequence under `target/bench/` (next to criterion's output).
fn write_record(name: &str, text: &str) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench");
    std::fs::create_dir_all(&dir).expect("target/bench");
    std::fs::write(dir.join(name), text).expect("recorded sequence");
    println!(
        "recorded {} instances in {}",
        text.lines().count() - 1,
        dir.join(name).display()
    );
}

/// Records (x, reference) along the 800 samples of the single-loop NMPC's 400 s run and
/// writes the states to `target/bench/single_sequence.csv` (the reference is eq. 40 at
/// sample k, with the yaw unwrapped next to the vehicle's).
fn single_sequence() -> Vec<(State, Reference<10, 5>)> {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let vehicle = sc.vehicle();
    let ts = single_loop_terminal_set(&vehicle).unwrap();
    let mut nmpc = SingleLoopNmpc::new(vehicle.clone(), &ts).unwrap();
    let plant = Rk4::new(
        VehiclePlant::<_, 5, 10>::new(vehicle.clone(), sc.current()).unwrap(),
        sc.ts,
        10,
    )
    .unwrap();
    let mut x = VehiclePlant::<Rov5Dof, 5, 10>::join(&sc.start, &Vector5::zeros());
    let mut r = tracking_reference();
    let mut seq = Vec::new();
    for k in 0..SAMPLES {
        r.fill(&sc, &vehicle, k);
        // The single loop's reference with the yaw unwrapped next to the vehicle's.
        let mut rr = r.states.clone();
        let shift = yaw_shift(x[4], rr.x[0][4]);
        for xr in rr.x.iter_mut() {
            xr[4] += shift;
        }
        seq.push((x, rr));
        let tau = nmpc.act(&x, &r).unwrap();
        x = plant.step(&x, &tau, k).unwrap();
    }
    let mut csv = String::from("k,eta_x,eta_y,eta_z,eta_theta,eta_psi,nu_u,nu_v,nu_w,nu_q,nu_r\n");
    for (k, (x, _)) in seq.iter().enumerate() {
        csv.push_str(&k.to_string());
        for v in x.iter() {
            csv.push_str(&format!(",{v:.16e}"));
        }
        csv.push('\n');
    }
    write_record("single_sequence.csv", &csv);
    seq
}

fn percentiles(mut d: Vec<Duration>) -> (Duration, Duration) {
    d.sort();
    (d[d.len() / 2], d[d.len() * 99 / 100])
}

/// One solver on one instance, prepared outside the timed region: `prepare(i)` loads
/// instance i (model, shift), `solve()` solves it warm-started from the solver's own
/// shifted previous solution and returns (applied tau, iterations).
struct Side<'a> {
    prepare: &'a mut dyn FnMut(usize),
    solve: &'a mut dyn FnMut() -> (Vector5<f64>, usize),
}

/// Along the recorded sequence, in order (three passes; each solver warm-started from its
/// own previous solution): the largest difference of the applied tau, each solver's
/// median and 99th percentile over the timed solves (only the solve is timed, for both),
/// their mean iterations, on one line; then one criterion bench each (`iter_custom`,
/// timing only the solves).
fn compare<'a>(
    c: &mut Criterion,
    name: &str,
    exact: &[Vector5<f64>],
    ours: Side<'a>,
    open: Side<'a>,
    iter_name: &str,
) {
    let len = exact.len();
    let mut worst: f64 = 0.0;
    let (mut err_o, mut err_p): (f64, f64) = (0.0, 0.0);
    let (mut to, mut tp) = (Vec::new(), Vec::new());
    let (mut it_o, mut it_p) = (Vec::new(), Vec::new());
    // Each timed solve's distance from the optimum (largest |tau - tau*| component, N).
    let (mut dist_o, mut dist_p) = (Vec::new(), Vec::new());
    for pass in 0..3 {
        for i in 0..len {
            (ours.prepare)(i);
            let t = Instant::now();
            let (uo, io) = black_box((ours.solve)());
            let dt_o = t.elapsed();
            (open.prepare)(i);
            let t = Instant::now();
            let (up, ip) = black_box((open.solve)());
            let dt_p = t.elapsed();
            // The first pass warms caches and branch predictors; the other two are timed.
            if pass > 0 {
                to.push(dt_o);
                tp.push(dt_p);
                it_o.push(io);
                it_p.push(ip);
                dist_o.push((uo - exact[i]).amax());
                dist_p.push((up - exact[i]).amax());
            }
            worst = worst.max((uo - up).amax());
            err_o = err_o.max((uo - exact[i]).amax());
            err_p = err_p.max((up - exact[i]).amax());
        }
    }
    let n = to.len() as f64;
    let exits = it_o.iter().filter(|&&i| i == 0).count();
    let open_at_limit = it_p.iter().filter(|&&i| i >= OPEN_MAX_ITER).count();
    let mean = |v: &[usize]| v.iter().sum::<usize>() as f64 / n;
    let median = |v: &mut Vec<usize>| {
        v.sort_unstable();
        v[v.len() / 2]
    };
    let (mo, mp) = (mean(&it_o), mean(&it_p));
    let (dn_o, dn_p) = (median(&mut it_o), median(&mut it_p));
    let (om, op) = percentiles(to);
    let (pm, pp) = percentiles(tp);
    println!(
        "{name} (N = {N}): project median {om:.2?} p99 {op:.2?} | OpEn median {pm:.2?} p99 {pp:.2?} | ratio median {:.2} p99 {:.2} | mean (median) iterations: project {mo:.2} ({dn_o}) {iter_name}, OpEn {mp:.2} ({dn_p}) PANOC | {len} instances x 2 timed passes | largest |tau difference| {worst:.2e} N | largest distance from the optimum: project {err_o:.2e} N, OpEn {err_p:.2e} N | project solves ending at the warm start (0 iterations): {exits} of {} | OpEn solves at its iteration limit ({OPEN_MAX_ITER}): {open_at_limit} | project step tolerance {:e}, OpEn tolerance {:e} kN",
        om.as_secs_f64() / pm.as_secs_f64(),
        op.as_secs_f64() / pp.as_secs_f64(),
        it_o.len(),
        sqp_tol(),
        open_tol(),
    );
    // How the iterations spread (0, 1, 2, 3, 4 or more): where the median solve lies.
    let spread = |v: &[usize]| {
        let mut h = [0usize; 5];
        for &i in v {
            h[i.min(4)] += 1;
        }
        h
    };
    // The distances' median and 99th percentile: the largest alone is one instance's.
    let median_and_p99 = |v: &mut Vec<f64>| {
        v.sort_unstable_by(f64::total_cmp);
        (v[v.len() / 2], v[(v.len() * 99) / 100])
    };
    let ((dmo, dpo), (dmp, dpp)) = (median_and_p99(&mut dist_o), median_and_p99(&mut dist_p));
    println!(
        "{name}: distance from the optimum, median / p99: project {dmo:.2e} / {dpo:.2e} N, OpEn {dmp:.2e} / {dpp:.2e} N"
    );
    println!(
        "{name}: solves by iterations 0 / 1 / 2 / 3 / 4+: project {:?} SQP, OpEn {:?} PANOC",
        spread(&it_o),
        spread(&it_p)
    );
    for (side, label) in [
        (ours, "project (Riccati SQP)"),
        (open, "OpEn (PANOC, adjoint gradient)"),
    ] {
        let mut i = 0;
        c.bench_function(&format!("peers/{name}, {label}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    i = (i + 1) % len;
                    (side.prepare)(i);
                    let t = Instant::now();
                    black_box((side.solve)());
                    total += t.elapsed();
                }
                total
            })
        });
    }
}

fn bench_inner(c: &mut Criterion) {
    let seq = inner_sequence();
    let vehicle = Rov5Dof::paper();
    let ts = inner_terminal_set(&vehicle).unwrap();
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    let q = SMatrix::<f64, 5, 5>::identity() * 300.0;
    let ocp = Ocp::new(q, ts.p);
    let err =
        VelocityErrorDynamics::new(vehicle.clone(), Vector5::zeros(), Vector5::zeros()).unwrap();
    let model = Rk4::new(err, 0.5, 1).unwrap();
    let settings = NmpcSettings {
        horizon: N,
        p: ts.p,
        step_tolerance: sqp_tol(),
        ..Default::default()
    };
    let constraints = NmpcConstraints {
        input: Some(polytope),
        ..Default::default()
    };
    let zero = Reference::constant(Vector5::zeros(), Vector5::zeros(), N);
    // Every instance built before any timing: the sample's error model (operating point
    // nu_d, eta), its feed-forward shift and the start e0 = nu - nu_d.
    let instances: Vec<_> = seq
        .iter()
        .map(|(nu_d, eta, nu)| {
            let mut m = model.clone();
            m.model_mut().set_operating_point(*nu_d, *eta).unwrap();
            let shift = *m.model().feed_forward();
            Instance {
                model: m,
                x0: nu - nu_d,
                x_ref: vec![Vector5::zeros(); N + 1],
                w_ref: vec![Vector5::zeros(); N],
                shift,
            }
        })
        .collect();
    let mut tight =
        Nmpc::new(model.clone(), exact_settings(settings), constraints.clone()).unwrap();
    let exact = exact_first_inputs(instances.len(), |i| {
        tight.model_mut().clone_from(&instances[i].model);
        tight.set_input_shift(instances[i].shift).unwrap();
        let info = tight.solve(&instances[i].x0, 0, &zero).unwrap();
        (tight.predicted_inputs()[0] + instances[i].shift, info)
    });
    open_gradient_check("inner NMPC", &ocp, &instances);
    let ours = RefCell::new(Nmpc::new(model.clone(), settings, constraints).unwrap());
    let open = RefCell::new(OpenSolver::<5>::new());
    let current = std::cell::Cell::new(0usize);
    compare(
        c,
        "inner NMPC",
        &exact,
        Side {
            prepare: &mut |i| {
                let mut o = ours.borrow_mut();
                o.model_mut().clone_from(&instances[i].model);
                o.set_input_shift(instances[i].shift).unwrap();
                current.set(i);
            },
            solve: &mut || {
                let mut o = ours.borrow_mut();
                let inst = &instances[current.get()];
                let info = o.solve(&inst.x0, 0, &zero).unwrap();
                (o.predicted_inputs()[0] + inst.shift, info.sqp_iterations)
            },
        },
        Side {
            prepare: &mut |i| current.set(i),
            solve: &mut || {
                let mut p = open.borrow_mut();
                let it = p.solve(&ocp, &instances[current.get()]);
                (p.first_tau(&ocp), it)
            },
        },
        "SQP",
    );
}

/// OpEn's gradient against central differences of its cost, at every 80th instance and a
/// point inside the thrust box: the peer's derivative is checked, not assumed.
fn open_gradient_check<C: ContinuousJacobian<NX, 5>, const NX: usize>(
    name: &str,
    ocp: &Ocp<NX>,
    instances: &[Instance<Rk4<C>, NX>],
) {
    let bufs = RefCell::new(OpenBuffers::<NX>::new());
    let mut worst: f64 = 0.0;
    for inst in instances.iter().step_by(80) {
        let f: Vec<f64> = (0..N * M)
            .map(|i| {
                ocp.lower[i]
                    + (ocp.upper[i] - ocp.lower[i]) * (0.3 + 0.4 * ((i * 7) % 11) as f64 / 11.0)
            })
            .collect();
        let mut g = vec![0.0; N * M];
        bufs.borrow_mut().valid = false;
        open_gradient(ocp, inst, &f, &mut g, &bufs).unwrap();
        let scale = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..N * M {
            let h = 1e-6 * (ocp.upper[i] - ocp.lower[i]);
            let (mut fp, mut fm) = (f.clone(), f.clone());
            fp[i] += h;
            fm[i] -= h;
            bufs.borrow_mut().valid = false;
            let cp = open_cost(ocp, inst, &fp, &bufs).unwrap();
            bufs.borrow_mut().valid = false;
            let cm = open_cost(ocp, inst, &fm, &bufs).unwrap();
            worst = worst.max(((cp - cm) / (2.0 * h) - g[i]).abs() / scale);
        }
    }
    println!(
        "{name}: OpEn's gradient against central differences, largest error relative to its largest component {worst:.1e}"
    );
}

fn bench_single(c: &mut Criterion) {
    let seq = single_sequence();
    let vehicle = Rov5Dof::paper();
    let ts = single_loop_terminal_set(&vehicle).unwrap();
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    let q = SMatrix::<f64, 10, 10>::from_fn(|r, c| if r == c && r < 5 { 300.0 } else { 0.0 });
    let ocp = Ocp::new(q, ts.p);
    let model = Rk4::new(
        VehiclePlant::<_, 5, 10>::new(vehicle.clone(), rov_model::OceanCurrent::None).unwrap(),
        0.5,
        1,
    )
    .unwrap();
    let settings = NmpcSettings {
        horizon: N,
        q,
        p: ts.p,
        step_tolerance: sqp_tol(),
        ..Default::default()
    };
    let constraints = NmpcConstraints {
        input: Some(polytope),
        ..Default::default()
    };
    let instances: Vec<_> = seq
        .iter()
        .map(|(x, r)| Instance {
            model: model.clone(),
            x0: *x,
            x_ref: r.x.clone(),
            w_ref: r.u.clone(),
            shift: Vector5::zeros(),
        })
        .collect();
    let mut tight =
        Nmpc::new(model.clone(), exact_settings(settings), constraints.clone()).unwrap();
    let exact = exact_first_inputs(seq.len(), |i| {
        let (x, r) = &seq[i];
        let info = tight.solve(x, 0, r).unwrap();
        (tight.predicted_inputs()[0], info)
    });
    open_gradient_check("single-loop NMPC", &ocp, &instances);
    let ours = RefCell::new(Nmpc::new(model.clone(), settings, constraints).unwrap());
    let open = RefCell::new(OpenSolver::<10>::new());
    let current = std::cell::Cell::new(0usize);
    compare(
        c,
        "single-loop NMPC",
        &exact,
        Side {
            prepare: &mut |i| current.set(i),
            solve: &mut || {
                let mut o = ours.borrow_mut();
                let (x, r) = &seq[current.get()];
                let info = o.solve(x, 0, r).unwrap();
                (o.predicted_inputs()[0], info.sqp_iterations)
            },
        },
        Side {
            prepare: &mut |i| current.set(i),
            solve: &mut || {
                let mut p = open.borrow_mut();
                let it = p.solve(&ocp, &instances[current.get()]);
                (p.first_tau(&ocp), it)
            },
        },
        "SQP",
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_inner, bench_single
}
criterion_main!(benches);

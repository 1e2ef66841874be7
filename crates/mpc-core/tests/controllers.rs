//! LMPC and NMPC against closed forms, each other, and the paper's inner loop.

use approx::assert_relative_eq;
use control_core::{DiscreteDynamics, Error as CoreError, Linearize, Policy, Polytope, Rk4};
use mpc_core::{
    Error, LinearizationMode, Lmpc, LmpcConstraints, LmpcSettings, Nmpc, NmpcConstraints,
    NmpcSettings, Reference, SolveStatus, SqpMode, StateBox, TerminalConstraint,
};
use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector2, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{FossenModel, OceanCurrent, Rov5Dof, VehiclePlant, VelocityErrorDynamics};
use std::time::Duration;

/// x+ = A x + B u.
#[derive(Clone, Debug)]
struct Lti<const NX: usize, const NU: usize> {
    a: SMatrix<f64, NX, NX>,
    b: SMatrix<f64, NX, NU>,
}
impl<const NX: usize, const NU: usize> DiscreteDynamics<NX, NU> for Lti<NX, NU> {
    fn sample_time(&self) -> f64 {
        0.1
    }
    fn step(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        _k: usize,
    ) -> Result<SVector<f64, NX>, CoreError> {
        Ok(self.a * x + self.b * u)
    }
}
impl<const NX: usize, const NU: usize> Linearize<NX, NU> for Lti<NX, NU> {
    fn linearize(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        k: usize,
    ) -> Result<control_core::Linearization<NX, NU>, CoreError> {
        Ok(control_core::Linearization {
            value: self.step(x, u, k)?,
            a: self.a,
            b: self.b,
        })
    }
}

fn test_system() -> Lti<3, 2> {
    #[rustfmt::skip]
    let a = SMatrix::<f64, 3, 3>::new(
        1.0, 0.1, 0.0,
        0.0, 1.0, 0.1,
        0.05, 0.0, 0.98,
    );
    let b = SMatrix::<f64, 3, 2>::new(0.0, 0.01, 0.1, 0.0, 0.02, 0.1);
    Lti { a, b }
}

/// Batch least-squares solution of the unconstrained output-tracking LQ problem.
fn batch_lq(
    sys: &Lti<3, 2>,
    c: &SMatrix<f64, 2, 3>,
    qo: &SMatrix<f64, 2, 2>,
    ro: &SMatrix<f64, 2, 2>,
    x0: &SVector<f64, 3>,
    y_ref: &[SVector<f64, 2>],
) -> DVector<f64> {
    let n = y_ref.len();
    let mut theta = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut free = DVector::<f64>::zeros(2 * n);
    let mut ak = SMatrix::<f64, 3, 3>::identity();
    for k in 1..=n {
        ak = sys.a * ak;
        let yk = c * ak * x0;
        free.rows_mut(2 * (k - 1), 2).copy_from(&yk);
        for j in 0..k {
            let mut aj = SMatrix::<f64, 3, 3>::identity();
            for _ in 0..(k - 1 - j) {
                aj = sys.a * aj;
            }
            let blk = c * aj * sys.b;
            theta.view_mut((2 * (k - 1), 2 * j), (2, 2)).copy_from(&blk);
        }
    }
    let mut qbar = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut rbar = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut yr = DVector::<f64>::zeros(2 * n);
    for k in 0..n {
        qbar.view_mut((2 * k, 2 * k), (2, 2)).copy_from(qo);
        rbar.view_mut((2 * k, 2 * k), (2, 2)).copy_from(ro);
        yr.rows_mut(2 * k, 2).copy_from(&y_ref[k]);
    }
    let h = theta.transpose() * &qbar * &theta + rbar;
    let g = theta.transpose() * qbar * (yr - free);
    h.cholesky().unwrap().solve(&g)
}

#[test]
fn unconstrained_lmpc_equals_the_batch_lq_solution() {
    let sys = test_system();
    let c = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let settings = LmpcSettings {
        horizon: 8,
        qo: SMatrix::from_diagonal(&Vector2::new(10.0, 2.0)),
        ro: SMatrix::identity() * 0.5,
        ..Default::default()
    };
    let mut lmpc = Lmpc::new(sys.clone(), c, settings, LmpcConstraints::default()).unwrap();
    let x0 = SVector::<f64, 3>::new(0.5, -0.2, 0.3);
    let y_ref: Vec<SVector<f64, 2>> = (1..=8)
        .map(|k| Vector2::new(0.1 * k as f64, -0.05 * k as f64))
        .collect();
    let info = lmpc.solve(&x0, 0, &y_ref).unwrap();
    assert_eq!(info.status, SolveStatus::Converged);
    let u_star = batch_lq(&sys, &c, &settings.qo, &settings.ro, &x0, &y_ref);
    for k in 0..8 {
        for j in 0..2 {
            let got = lmpc.predicted_inputs()[k][j];
            let want = u_star[2 * k + j];
            assert!(
                (got - want).abs() < 1e-6 * (1.0 + want.abs()),
                "u[{k}][{j}] = {got}, batch {want}"
            );
        }
    }
    // The predicted states follow the model.
    for k in 0..8 {
        let next = sys.a * lmpc.predicted_states()[k] + sys.b * lmpc.predicted_inputs()[k];
        assert!((next - lmpc.predicted_states()[k + 1]).amax() < 1e-8);
    }
    assert!(info.constraint_violation < 1e-8);
    assert!(info.kkt_residual < 1e-6, "{}", info.kkt_residual);
}

#[test]
fn lmpc_respects_input_rate_and_state_limits() {
    let sys = test_system();
    let c = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let constraints = LmpcConstraints {
        input: Some(Polytope::symmetric_box(&Vector2::new(0.5, 0.5)).unwrap()),
        rate: Some(Vector2::new(0.2, 0.2)),
        state_box: Some(StateBox {
            lower: SVector::from([f64::NEG_INFINITY, -0.3, f64::NEG_INFINITY]),
            upper: SVector::from([f64::INFINITY, 0.3, f64::INFINITY]),
        }),
        state_box_penalty: None,
    };
    let settings = LmpcSettings {
        horizon: 10,
        linearization: LinearizationMode::AlongPrediction,
        ..Default::default()
    };
    let mut lmpc = Lmpc::new(sys.clone(), c, settings, constraints).unwrap();
    let y_ref = vec![Vector2::new(3.0, -2.0); 10];
    let mut x = SVector::<f64, 3>::zeros();
    let mut u_prev = Vector2::zeros();
    for _ in 0..15 {
        let u = lmpc.act(&x, &y_ref).unwrap();
        assert!(u.amax() <= 0.5 + 1e-7, "{u}");
        assert!((u - u_prev).amax() <= 0.2 + 1e-7, "{u} after {u_prev}");
        for xs in &lmpc.predicted_states()[1..] {
            assert!(xs[1].abs() <= 0.3 + 1e-7);
        }
        u_prev = u;
        x = sys.a * x + sys.b * u;
    }
    // The targets are out of reach: the limits were active, not idle.
    assert!(
        lmpc.predicted_inputs()
            .iter()
            .any(|u| u.amax() > 0.5 - 1e-4)
    );
}

#[test]
fn an_lmpc_whose_qp_stopped_early_applies_nothing() {
    // The interior point (clarabel here) stopped at its iteration limit: `solve` reports it (with how far the plan is from feasible), `act` refuses it.
    let sys = test_system();
    let c = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let constraints = LmpcConstraints {
        input: Some(Polytope::symmetric_box(&Vector2::new(0.5, 0.5)).unwrap()),
        state_box: Some(StateBox {
            lower: SVector::from([f64::NEG_INFINITY, -0.3, f64::NEG_INFINITY]),
            upper: SVector::from([f64::INFINITY, 0.3, f64::INFINITY]),
        }),
        ..Default::default()
    };
    let qp = |max_iter| mpc_core::QpSettings {
        backend: mpc_core::QpBackend::Clarabel,
        clarabel: mpc_core::ClarabelSettings {
            max_iter,
            ..Default::default()
        },
        ..Default::default()
    };
    let settings = |max_iter| LmpcSettings {
        horizon: 10,
        qp: qp(max_iter),
        ..Default::default()
    };
    let y_ref = vec![Vector2::new(3.0, -2.0); 10];
    let x = SVector::<f64, 3>::zeros();
    let mut full = Lmpc::new(sys.clone(), c, settings(100), constraints.clone()).unwrap();
    let converged = full.solve(&x, 0, &y_ref).unwrap();
    assert_eq!(converged.status, SolveStatus::Converged);
    assert!(converged.qp_iterations > 2, "{}", converged.qp_iterations);

    let mut short = Lmpc::new(sys.clone(), c, settings(2), constraints.clone()).unwrap();
    let info = short.solve(&x, 0, &y_ref).unwrap();
    assert_eq!(info.status, SolveStatus::QpNotConverged);
    assert_eq!(info.qp_iterations, 2);
    let mut short = Lmpc::new(sys, c, settings(2), constraints).unwrap();
    match short.act(&x, &y_ref) {
        Err(Error::QpFailed { status, iterations }) => {
            assert_eq!(iterations, 2);
            assert!(
                status.contains("QpNotConverged") && status.contains("not applied"),
                "{status}"
            );
        }
        other => panic!("expected QpFailed, got {other:?}"),
    }
}

#[test]
fn nmpc_on_a_linear_model_equals_lmpc() {
    let sys = test_system();
    let c = SMatrix::<f64, 3, 3>::identity();
    let qo = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::from([5.0, 1.0, 2.0]));
    let ro = SMatrix::<f64, 2, 2>::identity() * 0.3;
    let input = Polytope::symmetric_box(&Vector2::new(0.4, 0.4)).unwrap();
    let mut lmpc = Lmpc::new(
        sys.clone(),
        c,
        LmpcSettings {
            horizon: 6,
            qo,
            ro,
            ..Default::default()
        },
        LmpcConstraints {
            input: Some(input.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let settings = NmpcSettings {
        horizon: 6,
        q: qo,
        r: ro,
        p: qo,
        ..Default::default()
    };
    let mut nmpc = Nmpc::new(
        sys.clone(),
        settings,
        NmpcConstraints {
            input: Some(input),
            ..Default::default()
        },
    )
    .unwrap();
    let x0 = SVector::<f64, 3>::new(1.0, -0.5, 0.2);
    let x_ref: Vec<SVector<f64, 3>> = (0..=6)
        .map(|k| SVector::from([0.2 * k as f64, 0.0, -0.1]))
        .collect();
    let reference = Reference {
        x: x_ref.clone(),
        u: vec![Vector2::zeros(); 6],
    };
    lmpc.solve(&x0, 0, &x_ref[1..]).unwrap();
    let info = nmpc.solve(&x0, 0, &reference).unwrap();
    assert_eq!(info.status, SolveStatus::Converged);
    assert!(
        info.sqp_iterations <= 2,
        "a linear model converges in one step (+ one to confirm): {}",
        info.sqp_iterations
    );
    for k in 0..6 {
        let d = (lmpc.predicted_inputs()[k] - nmpc.predicted_inputs()[k]).amax();
        assert!(
            d < 1e-6,
            "stage {k}: LMPC {} vs NMPC {}",
            lmpc.predicted_inputs()[k],
            nmpc.predicted_inputs()[k]
        );
    }
    // Some input constraint is active in this instance.
    assert!(
        nmpc.predicted_inputs()
            .iter()
            .any(|u| u.amax() > 0.4 - 1e-6)
    );
}

/// The paper's inner loop: error dynamics about nu_d discretised with RK4 over 0.5 s, input
/// dtau = tau - tau_ff, the thrusters' polytope on tau.
fn inner_nmpc(
    terminal: Option<TerminalConstraint<5>>,
) -> (
    Nmpc<Rk4<VelocityErrorDynamics<Rov5Dof, 5>>, 5, 5>,
    Polytope<5>,
) {
    let nu_d = Vector5::new(0.13, 0.0, -0.04, 0.0, -0.02);
    let err = VelocityErrorDynamics::new(Rov5Dof::paper(), nu_d, Vector5::zeros()).unwrap();
    let tau_ff = *err.feed_forward();
    let model = Rk4::new(err, 0.5, 1).unwrap();
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    let constraints = NmpcConstraints {
        input: Some(polytope.clone()),
        terminal,
        ..Default::default()
    };
    let mut nmpc = Nmpc::new(model, NmpcSettings::default(), constraints).unwrap();
    nmpc.set_input_shift(tau_ff).unwrap();
    (nmpc, polytope)
}

fn zero_reference() -> Reference<5, 5> {
    Reference::constant(Vector5::zeros(), Vector5::zeros(), 5)
}

#[test]
fn paper_inner_nmpc_converges_to_a_small_kkt_residual() {
    let (mut nmpc, polytope) = inner_nmpc(None);
    let e0 = Vector5::new(-0.1, 0.05, 0.02, 0.01, 0.01);
    let info = nmpc.solve(&e0, 0, &zero_reference()).unwrap();
    assert_eq!(info.status, SolveStatus::Converged, "{info:?}");
    assert!(info.kkt_residual < 1e-6, "{info:?}");
    assert!(info.constraint_violation < 1e-6, "{info:?}");
    // The first input reduces the error (dtau opposes e in surge).
    assert!(nmpc.predicted_inputs()[0][0] > 0.0);
    let tau_ff = *nmpc.model().model().feed_forward();
    for u in nmpc.predicted_inputs() {
        assert!(polytope.contains(&(u + tau_ff), 1e-6));
    }
    // The predicted error shrinks along the horizon.
    let xs = nmpc.predicted_states();
    assert!(xs[5].norm() < xs[0].norm());
}

#[test]
fn polytope_holds_when_forced_active() {
    // The paper's R = 0.01 on forces of thousands of newtons keeps the inputs far inside the
    // polytope (docs/reproduction.md); a tiny R makes the solver want more than the thrusters have.
    let (base, polytope) = inner_nmpc(None);
    let settings = NmpcSettings {
        r: SMatrix::identity() * 1e-7,
        ..*base.settings()
    };
    let model = base.model().clone();
    let shift = *model.model().feed_forward();
    let mut nmpc = Nmpc::new(model, settings, base.constraints().clone()).unwrap();
    nmpc.set_input_shift(shift).unwrap();
    // A 1.5 m/s surge error wants far more than the thrusters can give.
    let e0 = Vector5::new(-1.5, 0.4, 0.3, 0.0, 0.2);
    let info = nmpc.solve(&e0, 0, &zero_reference()).unwrap();
    assert_eq!(info.status, SolveStatus::Converged, "{info:?}");
    let tau_ff = *nmpc.model().model().feed_forward();
    let margins: Vec<f64> = nmpc
        .predicted_inputs()
        .iter()
        .map(|u| polytope.margin(&(u + tau_ff)))
        .collect();
    assert!(margins.iter().all(|m| *m >= -1e-5), "{margins:?}");
    assert!(
        margins[0].abs() < 1e-3,
        "the first input sits on the polytope boundary: {margins:?}"
    );
}

#[test]
fn warm_start_reduces_sqp_iterations() {
    // Solve, apply u_0, solve again warm (shifted previous solution) and cold (after reset).
    let (mut warm_total, mut cold_total) = (0, 0);
    for (e0, tol) in [
        (Vector5::new(-1.5, 0.8, 0.5, 0.1, 0.3), 1e-9),
        (Vector5::new(-0.8, 0.3, 0.2, 0.05, 0.1), 1e-5),
        (Vector5::new(-0.1, 0.0, 0.0, 0.0, 0.0), 1e-7),
    ] {
        let (base, _) = inner_nmpc(None);
        let settings = NmpcSettings {
            step_tolerance: tol,
            ..*base.settings()
        };
        let model = base.model().clone();
        let shift = *model.model().feed_forward();
        let mut nmpc = Nmpc::new(model, settings, base.constraints().clone()).unwrap();
        nmpc.set_input_shift(shift).unwrap();
        nmpc.solve(&e0, 0, &zero_reference()).unwrap();
        let e1 = nmpc
            .model()
            .step(&e0, &nmpc.predicted_inputs()[0], 0)
            .unwrap();
        let warm = nmpc.solve(&e1, 1, &zero_reference()).unwrap();
        let warm_u = nmpc.predicted_inputs()[0];
        nmpc.reset();
        let cold = nmpc.solve(&e1, 1, &zero_reference()).unwrap();
        assert_eq!(
            (warm.status, cold.status),
            (SolveStatus::Converged, SolveStatus::Converged)
        );
        assert!(
            warm.sqp_iterations <= cold.sqp_iterations,
            "warm {} vs cold {}",
            warm.sqp_iterations,
            cold.sqp_iterations
        );
        // Both reach the same optimum.
        assert!((warm_u - nmpc.predicted_inputs()[0]).amax() < 1e-3 * (1.0 + warm_u.amax()));
        warm_total += warm.sqp_iterations;
        cold_total += cold.sqp_iterations;
    }
    assert!(
        warm_total < cold_total,
        "warm {warm_total} vs cold {cold_total} SQP iterations"
    );
}

#[test]
fn a_real_time_iteration_whose_qp_stopped_early_says_so() {
    // A terminal ellipsoid of radius 1e-3 from an error of 5 cm/s: the constraint is
    // active, the QP needs more than one interior-point iteration.
    let e = Vector5::new(-0.05, 0.02, 0.01, 0.0, 0.0);
    let terminal = TerminalConstraint {
        p: SMatrix::<f64, 5, 5>::identity() * 100.0,
        alpha: 1e-4,
    };
    let rti_with = |max_iter: u32| {
        let (nmpc, _) = inner_nmpc(Some(terminal));
        let mut s = *nmpc.settings();
        s.mode = SqpMode::RealTimeIteration;
        s.qp.riccati.max_iter = max_iter;
        s.qp.clarabel.max_iter = max_iter;
        let (model, constraints) = (nmpc.model().clone(), nmpc.constraints().clone());
        let shift = *model.model().feed_forward();
        let mut rti = Nmpc::new(model, s, constraints).unwrap();
        rti.set_input_shift(shift).unwrap();
        rti
    };
    let mut finished = rti_with(50);
    let info = finished.solve(&e, 0, &zero_reference()).unwrap();
    assert_eq!(info.status, SolveStatus::RealTimeIteration, "{info:?}");
    assert!(info.qp_iterations > 1, "{info:?}");
    let mut short = rti_with(1);
    let info = short.solve(&e, 0, &zero_reference()).unwrap();
    // One SQP step whose QP stopped after its single iteration: not a plain real-time
    // iteration.
    assert_eq!(info.status, SolveStatus::QpNotConverged, "{info:?}");
    assert_eq!(info.sqp_iterations, 1);
}

#[test]
fn real_time_iteration_runs_one_step_and_approaches_the_full_solution() {
    let (mut full, _) = inner_nmpc(None);
    let (mut rti, _) = inner_nmpc(None);
    let mut s = *rti.settings();
    s.mode = SqpMode::RealTimeIteration;
    let (model, constraints) = (rti.model().clone(), rti.constraints().clone());
    let shift = *model.model().feed_forward();
    rti = Nmpc::new(model, s, constraints).unwrap();
    rti.set_input_shift(shift).unwrap();
    let mut e = Vector5::new(-0.3, 0.1, 0.05, 0.0, 0.02);
    for k in 0..6 {
        let a = full.solve(&e, k, &zero_reference()).unwrap();
        let b = rti.solve(&e, k, &zero_reference()).unwrap();
        assert_eq!(b.sqp_iterations, 1);
        assert!(matches!(
            b.status,
            SolveStatus::RealTimeIteration | SolveStatus::Converged
        ));
        assert_eq!(a.status, SolveStatus::Converged);
        if k >= 2 {
            let d = (full.predicted_inputs()[0] - rti.predicted_inputs()[0]).amax();
            assert!(
                d < 1.0,
                "RTI input within 1 N of the converged one after warm-up: {d}"
            );
        }
        e = full
            .model()
            .step(&e, &full.predicted_inputs()[0], k)
            .unwrap();
    }
}

#[test]
fn terminal_ellipsoid_is_enforced() {
    let p = SMatrix::<f64, 5, 5>::identity() * 100.0;
    let alpha = 1e-4; // ||e_N|| <= 1e-3
    let (mut nmpc, _) = inner_nmpc(Some(TerminalConstraint { p, alpha }));
    let e0 = Vector5::new(-0.05, 0.02, 0.01, 0.0, 0.0);
    let info = nmpc.solve(&e0, 0, &zero_reference()).unwrap();
    assert_eq!(info.status, SolveStatus::Converged, "{info:?}");
    let en = nmpc.predicted_states()[5];
    assert!((en.transpose() * p * en)[0] <= alpha * (1.0 + 1e-5), "{en}");
    // Without the constraint, the terminal error is larger.
    let (mut free, _) = inner_nmpc(None);
    free.solve(&e0, 0, &zero_reference()).unwrap();
    assert!(free.predicted_states()[5].norm() > en.norm());
}

#[test]
fn time_budget_returns_the_best_iterate_with_its_status() {
    let (nmpc, _) = inner_nmpc(None);
    let mut s = *nmpc.settings();
    s.time_budget = Some(Duration::from_nanos(1));
    s.warm_start = false;
    let model = nmpc.model().clone();
    let shift = *model.model().feed_forward();
    let mut limited = Nmpc::new(model, s, nmpc.constraints().clone()).unwrap();
    limited.set_input_shift(shift).unwrap();
    let info = limited
        .solve(
            &Vector5::new(-1.0, 0.3, 0.2, 0.0, 0.1),
            0,
            &zero_reference(),
        )
        .unwrap();
    assert_eq!(info.status, SolveStatus::TimeLimit);
    assert_eq!(info.sqp_iterations, 1);
    assert!(info.cost.is_finite());
}

#[test]
fn single_loop_nmpc_tracks_a_previewed_pose() {
    // x = [eta; nu], u = tau; cost on the pose error only, R on tau - tau_ff(reference).
    let rov = Rov5Dof::paper();
    let plant = VehiclePlant::<_, 5, 10>::new(rov.clone(), OceanCurrent::None).unwrap();
    let model = Rk4::new(plant, 0.5, 1).unwrap();
    let mut q = SMatrix::<f64, 10, 10>::zeros();
    for i in 0..5 {
        q[(i, i)] = 300.0;
    }
    let settings = NmpcSettings {
        horizon: 5,
        q,
        r: SMatrix::identity() * 0.01,
        p: q,
        ..Default::default()
    };
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    let mut nmpc = Nmpc::new(
        model,
        settings,
        NmpcConstraints {
            input: Some(polytope.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    // Reference: moving along +x at 0.1 m/s; its feed-forward is the surge damping force.
    let speed = 0.1;
    let nu_ref = Vector5::new(speed, 0.0, 0.0, 0.0, 0.0);
    let tau_ff = rov.feed_forward(&Vector5::zeros(), &nu_ref, &Vector5::zeros());
    let reference = Reference {
        x: (0..=5)
            .map(|k| {
                VehiclePlant::<Rov5Dof, 5, 10>::join(
                    &Vector5::new(0.5 + speed * 0.5 * k as f64, 0.0, 0.0, 0.0, 0.0),
                    &nu_ref,
                )
            })
            .collect(),
        u: vec![tau_ff; 5],
    };
    let x0 = SVector::<f64, 10>::zeros();
    let info = nmpc.solve(&x0, 0, &reference).unwrap();
    assert_eq!(info.status, SolveStatus::Converged, "{info:?}");
    assert!(info.kkt_residual < 1e-4 * 600.0, "{info:?}");
    // It pushes forward, within the thrusters' reach.
    assert!(nmpc.predicted_inputs()[0][0] > 0.0);
    for u in nmpc.predicted_inputs() {
        assert!(polytope.contains(u, 1e-5));
    }
    assert!(nmpc.predicted_states()[5][0] > 0.0);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let (mut nmpc, _) = inner_nmpc(None);
    let e = Vector5::new(f64::NAN, 0.0, 0.0, 0.0, 0.0);
    assert!(matches!(
        nmpc.solve(&e, 0, &zero_reference()),
        Err(Error::Core(CoreError::NonFinite { .. }))
    ));
    let short = Reference::constant(Vector5::zeros(), Vector5::zeros(), 4);
    let err = nmpc.solve(&Vector5::zeros(), 0, &short).unwrap_err();
    assert!(
        matches!(
            err,
            Error::DimensionMismatch {
                expected: 6,
                got: 5,
                ..
            }
        ),
        "{err}"
    );
    let mut nan_ref = zero_reference();
    nan_ref.x[2][1] = f64::INFINITY;
    assert!(nmpc.solve(&Vector5::zeros(), 0, &nan_ref).is_err());
    assert!(nmpc.set_input_shift(Vector5::repeat(f64::NAN)).is_err());

    let sys = test_system();
    let c = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    for s in [
        LmpcSettings {
            horizon: 0,
            ..Default::default()
        },
        LmpcSettings {
            ro: SMatrix::zeros(),
            ..Default::default()
        },
        LmpcSettings {
            qo: -SMatrix::<f64, 2, 2>::identity(),
            ..Default::default()
        },
    ] {
        assert!(Lmpc::new(sys.clone(), c, s, LmpcConstraints::default()).is_err());
    }
    let mut lmpc = Lmpc::new(
        sys.clone(),
        c,
        LmpcSettings::default(),
        LmpcConstraints::default(),
    )
    .unwrap();
    assert!(matches!(
        lmpc.solve(&SVector::zeros(), 0, &[Vector2::zeros(); 3]),
        Err(Error::DimensionMismatch {
            expected: 10,
            got: 3,
            ..
        })
    ));
    // A horizon that would allocate without bound is refused by name.
    for horizon in [0, usize::MAX, mpc_core::MAX_HORIZON + 1] {
        let settings = LmpcSettings {
            horizon,
            ..Default::default()
        };
        assert!(matches!(
            Lmpc::new(sys.clone(), c, settings, LmpcConstraints::default()),
            Err(Error::InvalidSetting {
                name: "horizon",
                ..
            })
        ));
        let settings = NmpcSettings::<3, 2> {
            horizon,
            ..Default::default()
        };
        assert!(matches!(
            Nmpc::new(sys.clone(), settings, NmpcConstraints::default()),
            Err(Error::InvalidSetting {
                name: "horizon",
                ..
            })
        ));
    }
    let bad_rate = LmpcConstraints {
        rate: Some(Vector2::new(0.1, -1.0)),
        ..Default::default()
    };
    assert!(matches!(
        Lmpc::new(sys.clone(), c, LmpcSettings::default(), bad_rate),
        Err(Error::InvalidSetting { .. })
    ));

    // An infeasible QP: the state box excludes where the dynamics must go.
    let infeasible = LmpcConstraints {
        input: Some(Polytope::symmetric_box(&Vector2::new(0.01, 0.01)).unwrap()),
        state_box: Some(StateBox {
            lower: SVector::from([0.9, f64::NEG_INFINITY, f64::NEG_INFINITY]),
            upper: SVector::from([1.1, f64::INFINITY, f64::INFINITY]),
        }),
        rate: None,
        state_box_penalty: None,
    };
    let mut lmpc = Lmpc::new(
        sys,
        c,
        LmpcSettings {
            horizon: 3,
            ..Default::default()
        },
        infeasible,
    )
    .unwrap();
    let err = lmpc
        .solve(&SVector::zeros(), 0, &[Vector2::zeros(); 3])
        .unwrap_err();
    // The error names the constraint: the box on x[0] at the first predicted state, which
    // the tiny inputs cannot bring from 0 up to its lower bound 0.9.
    match &err {
        Error::InfeasibleConstraint { violation, .. } => {
            assert_eq!(violation.family, mpc_core::ConstraintFamily::StateBox);
            assert_eq!((violation.stage, violation.index), (1, 0));
            assert_eq!(violation.bound, Some(0.9));
            assert!(violation.value.unwrap() < 0.1, "{err}");
        }
        other => panic!("{other}"),
    }
    assert!(
        err.to_string()
            .contains("infeasible: state box component 0 at stage 1"),
        "{err}"
    );

    let bad_terminal = NmpcConstraints {
        terminal: Some(TerminalConstraint {
            p: SMatrix::<f64, 3, 3>::identity(),
            alpha: 0.0,
        }),
        ..Default::default()
    };
    assert!(
        Nmpc::new(
            test_system(),
            NmpcSettings {
                q: SMatrix::identity(),
                r: SMatrix::identity(),
                p: SMatrix::identity(),
                ..Default::default()
            },
            bad_terminal
        )
        .is_err()
    );
}

#[test]
fn an_empty_input_polytope_is_reported_as_infeasible() {
    // u1 <= 0, u2 <= 0 and u1 + u2 >= 1: empty, though no two faces are opposite, so only
    // the solver can tell.
    let empty = Polytope::new(
        vec![
            Vector2::new(1.0, 0.0),
            Vector2::new(0.0, 1.0),
            Vector2::new(-1.0, -1.0),
        ],
        vec![0.0, 0.0, -1.0],
    )
    .unwrap();
    let sys = test_system();
    let settings = NmpcSettings {
        horizon: 3,
        q: SMatrix::identity(),
        r: SMatrix::identity(),
        p: SMatrix::identity(),
        ..Default::default()
    };
    let mut nmpc = Nmpc::new(
        sys,
        settings,
        NmpcConstraints {
            input: Some(empty),
            ..Default::default()
        },
    )
    .unwrap();
    let reference = Reference::constant(SVector::<f64, 3>::zeros(), Vector2::zeros(), 3);
    let err = nmpc.solve(&SVector::zeros(), 0, &reference).unwrap_err();
    match &err {
        Error::InfeasibleConstraint { violation, .. } => {
            assert_eq!(violation.family, mpc_core::ConstraintFamily::InputPolytope);
            assert_eq!((violation.value, violation.bound), (None, None));
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("input polytope"), "{err}");
}

/// x1+ = x1 (an uncontrolled, decoupled state: a large position, say), x2+ = x2 + 0.1 (u +
/// u^3): the input acts nonlinearly, so Gauss-Newton needs several iterations.
#[derive(Clone, Debug)]
struct CubicInput;
impl DiscreteDynamics<2, 1> for CubicInput {
    fn sample_time(&self) -> f64 {
        0.1
    }
    fn step(
        &self,
        x: &SVector<f64, 2>,
        u: &SVector<f64, 1>,
        _k: usize,
    ) -> Result<SVector<f64, 2>, CoreError> {
        Ok(SVector::from([x[0], x[1] + 0.1 * (u[0] + u[0].powi(3))]))
    }
}
impl Linearize<2, 1> for CubicInput {
    fn linearize(
        &self,
        x: &SVector<f64, 2>,
        u: &SVector<f64, 1>,
        k: usize,
    ) -> Result<control_core::Linearization<2, 1>, CoreError> {
        Ok(control_core::Linearization {
            value: self.step(x, u, k)?,
            a: SMatrix::identity(),
            b: SMatrix::from_column_slice(&[0.0, 0.1 * (1.0 + 3.0 * u[0] * u[0])]),
        })
    }
}

#[test]
fn convergence_is_judged_per_block_so_a_large_state_does_not_hide_the_input_step() {
    // The stopping test used to compare the whole step with 1e-7 (1 + ||z||_inf): with a
    // state of 1e10 in the iterate, any input step below 1e3 "converged", so the first
    // Gauss-Newton step was returned as the answer. States and inputs are now judged
    // against their own sizes, and the answer cannot depend on the decoupled state.
    let settings = NmpcSettings {
        horizon: 4,
        q: SMatrix::from_diagonal(&SVector::from([0.0, 1.0])),
        r: SMatrix::from_element(1e-3),
        p: SMatrix::from_diagonal(&SVector::from([0.0, 1.0])),
        ..Default::default()
    };
    let reference = Reference {
        x: vec![SVector::zeros(); 5],
        u: vec![SVector::zeros(); 4],
    };
    let solve = |x1: f64| {
        let mut nmpc = Nmpc::new(CubicInput, settings, NmpcConstraints::default()).unwrap();
        let info = nmpc
            .solve(&SVector::from([x1, 1.0]), 0, &reference)
            .unwrap();
        (info, nmpc.predicted_inputs().to_vec())
    };
    let (small, u_small) = solve(0.0);
    assert_eq!(small.status, SolveStatus::Converged, "{small:?}");
    assert!(small.sqp_iterations >= 3, "{small:?}");
    for x1 in [1e6, 1e10] {
        let (big, u_big) = solve(x1);
        assert_eq!(big.status, SolveStatus::Converged, "{x1}: {big:?}");
        assert_eq!(big.sqp_iterations, small.sqp_iterations, "{x1}: {big:?}");
        for (a, b) in u_big.iter().zip(&u_small) {
            assert_relative_eq!(a[0], b[0], epsilon = 1e-7);
        }
    }
    // The answer is the optimum: the first input drives x2 towards 0 (u + u^3 < 0).
    assert!(u_small[0][0] < -0.5, "{u_small:?}");
}

/// A converged solve's statistics describe the plan it returns, recomputed here from the
/// plan alone: the cost from the settings' weights, the constraint violation from model
/// rollouts (defects) and the polytope margins. (In `Full` mode the converged plan is the
/// iterate the last, tiny step was computed from; its figures come from the QP data.)
#[test]
fn converged_statistics_are_those_of_the_returned_plan() {
    let (mut nmpc, polytope) = inner_nmpc(None);
    let r = zero_reference();
    let e0 = Vector5::new(-0.1, 0.05, 0.02, 0.01, 0.01);
    nmpc.solve(&e0, 0, &r).unwrap();
    // A warm solve from a nearby state: converged.
    let e1 = nmpc.predicted_states()[1] + Vector5::new(1e-4, 0.0, 0.0, 0.0, 0.0);
    let info = nmpc.solve(&e1, 1, &r).unwrap();
    assert_eq!(info.status, SolveStatus::Converged, "{info:?}");
    let (xs, us) = (nmpc.predicted_states(), nmpc.predicted_inputs());
    let s = NmpcSettings::<5, 5>::default();
    let mut cost = 0.0;
    for k in 0..5 {
        cost += (xs[k].transpose() * s.q * xs[k])[0] + (us[k].transpose() * s.r * us[k])[0];
    }
    cost += (xs[5].transpose() * s.p * xs[5])[0];
    approx::assert_relative_eq!(info.cost, cost, max_relative = 1e-12);
    let tau_ff = *nmpc.model().model().feed_forward();
    let mut violation: f64 = (e1 - xs[0]).amax();
    for k in 0..5 {
        let next = nmpc.model().step(&xs[k], &us[k], 1 + k).unwrap();
        violation = violation.max((next - xs[k + 1]).amax());
        violation = violation.max(-polytope.margin(&(us[k] + tau_ff)));
    }
    approx::assert_relative_eq!(
        info.constraint_violation,
        violation.max(0.0),
        epsilon = 1e-15
    );
    assert!(info.constraint_violation < 1e-6, "{info:?}");
}

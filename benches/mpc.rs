//! MPC-layer costs: dlyap (5x5, 10x10), DARE/dlqr (5x5), the outer LMPC at the paper's
//! size (10 states, 5 inputs, horizon 10), the inner NMPC (5 states, 5 inputs, N = 5) and
//! the single-loop NMPC (10 states, 5 inputs, N = 5), both warm-started, each with the
//! default Riccati interior point and with clarabel; and the inner NMPC for N = 5..40.
//!
//! Run: `cargo bench --bench mpc`

use control_core::{DiscreteDynamics, Polytope, Rk4};
use criterion::{Criterion, criterion_group, criterion_main};
use mpc_core::{
    Lmpc, LmpcConstraints, LmpcSettings, Nmpc, NmpcConstraints, NmpcSettings, QpBackend,
    QpSettings, Reference, StateBox, dlqr, dlyap,
};
use nalgebra::{SMatrix, SVector, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{
    FossenModel, OceanCurrent, OuterKinematicModel, Rov5Dof, VehiclePlant, VelocityErrorDynamics,
};
use std::hint::black_box;

fn stable<const N: usize>(seed: u64) -> SMatrix<f64, N, N> {
    // Deterministic pseudo-random entries, scaled to spectral radius 0.9.
    let mut s = seed;
    let a = SMatrix::<f64, N, N>::from_fn(|_, _| {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    });
    a * (0.9 / mpc_core::linalg::spectral_radius(&a))
}

/// Terminal synthesis's linear algebra for n = 5, 10, 20, 40 states (n inputs): the
/// discrete Lyapunov equation by the Kronecker form (O(n^6); up to n = 20) and by doubling
/// (O(n^3)), `dlyap`'s choice between them, and the LQR gain (doubling DARE).
macro_rules! synthesis_sizes {
    ($c:expr, $($n:literal => $kron:literal),*) => {$(
        {
            let a = stable::<$n>($n);
            let q = SMatrix::<f64, $n, $n>::identity();
            if $kron {
                $c.bench_function(concat!("synthesis n = ", $n, ": dlyap, Kronecker LU"), |b| {
                    b.iter(|| mpc_core::dlyap_kronecker(black_box(&a), &q).unwrap())
                });
            }
            $c.bench_function(concat!("synthesis n = ", $n, ": dlyap, doubling"), |b| {
                b.iter(|| mpc_core::dlyap_doubling(black_box(&a), &q).unwrap())
            });
            $c.bench_function(concat!("synthesis n = ", $n, ": dlyap (dispatch)"), |b| {
                b.iter(|| dlyap(black_box(&a), &q).unwrap())
            });
            let bm = SMatrix::<f64, $n, $n>::identity() * 0.1;
            $c.bench_function(concat!("synthesis n = ", $n, ": dlqr (doubling DARE)"), |b| {
                b.iter(|| {
                    dlqr(
                        black_box(&(a * 1.5)),
                        &bm,
                        &(q * 300.0),
                        &(q * 0.01),
                    )
                    .unwrap()
                })
            });
        }
    )*};
}

fn bench_linalg(c: &mut Criterion) {
    synthesis_sizes!(c, 5 => true, 10 => true, 20 => true, 40 => false);
}

fn bench_lmpc(c: &mut Criterion) {
    let rov = Rov5Dof::paper();
    let kin = OuterKinematicModel::<_, 5, 10>::new(&rov, 0.5).unwrap();
    let eta = Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0);
    let model = kin.frozen_at(&eta).unwrap();
    let input = Polytope::symmetric_box(&Vector5::new(0.2, 0.2, 0.2, 0.1, 0.1)).unwrap();
    let nu_max = Vector5::new(0.6, 0.6, 0.6, 0.2, 0.2);
    let lower = SVector::<f64, 10>::from_fn(|i, _| {
        if i < 5 {
            f64::NEG_INFINITY
        } else {
            -nu_max[i - 5]
        }
    });
    let constraints = LmpcConstraints {
        input: Some(input),
        rate: None,
        state_box: Some(StateBox {
            lower,
            upper: -lower,
        }),
        state_box_penalty: None,
    };
    let cmat = SMatrix::<f64, 5, 10>::from_fn(|r, c| if r == c { 1.0 } else { 0.0 });
    for (backend, name) in [
        (QpBackend::Auto, "Riccati IPM"),
        (QpBackend::Clarabel, "clarabel"),
    ] {
        let settings = LmpcSettings {
            qp: QpSettings {
                backend,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut lmpc = Lmpc::new(model, cmat, settings, constraints.clone()).unwrap();
        let x0 = OuterKinematicModel::<&Rov5Dof, 5, 10>::state(
            &Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0),
            &Vector5::zeros(),
        );
        let y_ref: Vec<Vector5<f64>> = (1..=10)
            .map(|k| {
                let t = 0.5 * k as f64;
                Vector5::new(
                    6.0 * (0.02 * t).sin(),
                    6.0 * (0.02 * t).cos(),
                    -0.04 * t,
                    0.0,
                    -0.02 * t,
                )
            })
            .collect();
        lmpc.solve(&x0, 0, &y_ref).unwrap();
        c.bench_function(
            &format!("outer LMPC solve (10 states, 5 inputs, N = 10, {name})"),
            |b| b.iter(|| lmpc.solve(black_box(&x0), 0, black_box(&y_ref)).unwrap()),
        );
    }
}

fn bench_nmpc(c: &mut Criterion) {
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    // Inner loop: error dynamics about nu_d, dtau input, RK4 one step per 0.5 s.
    let nu_d = Vector5::new(0.13, 0.0, -0.04, 0.0, -0.02);
    let err = VelocityErrorDynamics::new(Rov5Dof::paper(), nu_d, Vector5::zeros()).unwrap();
    let tau_ff = *err.feed_forward();
    let model = Rk4::new(err, 0.5, 1).unwrap();
    let e0 = Vector5::new(-0.05, 0.02, 0.01, 0.0, 0.005);
    // The inner NMPC's QP alone (what one SQP iteration hands the Riccati solver): A, B of
    // the RK4 step at e = 0, Q = 300 I, R = 0.01 I, terminal weight Q (not the paper's P: the
    // cost per stage is the same), the thrust polytope shifted by tau_ff with its limits inactive, so that the
    // unconstrained-first path answers.
    {
        use control_core::Linearize;
        use mpc_core::qp::{OcpQp, OcpQpSolver, OcpSolution, OcpStructure};
        let lin = model
            .linearize(&Vector5::zeros(), &Vector5::zeros(), 0)
            .unwrap();
        let n = 5;
        let mut qp = OcpQp::<5, 5>::new(OcpStructure {
            horizon: n,
            input_faces: polytope.normals().len(),
            state_box: [false; 5],
            rate_limits: false,
            terminal_ellipsoid: false,
            soft_state_box: false,
        });
        qp.x0 = e0;
        for k in 0..n {
            qp.a[k] = lin.a;
            qp.b[k] = lin.b;
            qp.r[k] = SMatrix::identity() * 0.01;
        }
        for k in 0..=n {
            qp.q[k] = SMatrix::identity() * 300.0;
        }
        qp.input_normals = polytope.normals().to_vec();
        for k in 0..n {
            for (i, (h, b)) in polytope.faces().enumerate() {
                qp.input_bounds[k * polytope.normals().len() + i] = b - h.dot(&tau_ff);
            }
        }
        let mut solver =
            mpc_core::riccati::RiccatiOcpSolver::<5, 5>::new(Default::default()).unwrap();
        let mut sol = OcpSolution::new(n);
        let info = solver.solve(&qp, &mut sol).unwrap();
        assert_eq!(info.iterations, 1, "the shortcut answers: {info:?}");
        c.bench_function(
            "inner NMPC's QP alone (Riccati, unconstrained-first path, 5 x 5, N = 5)",
            |b| b.iter(|| solver.solve(black_box(&qp), &mut sol).unwrap()),
        );
    }
    let inner_with = |backend, horizon| {
        let settings = NmpcSettings {
            horizon,
            qp: QpSettings {
                backend,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut inner = Nmpc::new(
            model.clone(),
            settings,
            NmpcConstraints {
                input: Some(polytope.clone()),
                ..Default::default()
            },
        )
        .unwrap();
        inner.set_input_shift(tau_ff).unwrap();
        let r = Reference::constant(Vector5::zeros(), Vector5::zeros(), horizon);
        inner.solve(&e0, 0, &r).unwrap();
        (inner, r)
    };
    for (backend, name) in [
        (QpBackend::Auto, "Riccati IPM"),
        (QpBackend::Clarabel, "clarabel"),
    ] {
        let (mut inner, r5) = inner_with(backend, 5);
        c.bench_function(
            &format!("inner NMPC solve, warm (5 states, 5 inputs, N = 5, {name})"),
            |b| b.iter(|| inner.solve(black_box(&e0), 0, &r5).unwrap()),
        );
    }
    // One SQP iteration: the real-time-iteration mode runs exactly one (5 RK4
    // linearisations with Jacobians + one QP) per call.
    {
        let settings = NmpcSettings {
            mode: mpc_core::SqpMode::RealTimeIteration,
            ..Default::default()
        };
        let mut rti = Nmpc::new(
            model.clone(),
            settings,
            NmpcConstraints {
                input: Some(polytope.clone()),
                ..Default::default()
            },
        )
        .unwrap();
        rti.set_input_shift(tau_ff).unwrap();
        let r5 = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
        rti.solve(&e0, 0, &r5).unwrap();
        c.bench_function(
            "inner NMPC, one SQP iteration (real-time iteration: 5 linearisations + QP)",
            |b| b.iter(|| rti.solve(black_box(&e0), 0, &r5).unwrap()),
        );
    }
    // Growth with the horizon (Riccati: linear in N per iteration).
    let mut group = c.benchmark_group("inner NMPC solve vs horizon (Riccati IPM)");
    for n in [5usize, 10, 20, 40] {
        let (mut inner, r) = inner_with(QpBackend::Auto, n);
        group.bench_function(format!("N = {n}"), |b| {
            b.iter(|| inner.solve(black_box(&e0), 0, &r).unwrap())
        });
    }
    group.finish();

    // Single loop: x = [eta; nu], tau input, pose cost with a previewed reference.
    let rov = Rov5Dof::paper();
    let plant = VehiclePlant::<_, 5, 10>::new(rov.clone(), OceanCurrent::None).unwrap();
    let model = Rk4::new(plant, 0.5, 1).unwrap();
    let mut q = SMatrix::<f64, 10, 10>::zeros();
    for i in 0..5 {
        q[(i, i)] = 300.0;
    }
    for (backend, name) in [
        (QpBackend::Auto, "Riccati IPM"),
        (QpBackend::Clarabel, "clarabel"),
    ] {
        let settings = NmpcSettings {
            q,
            p: q,
            r: SMatrix::identity() * 0.01,
            qp: QpSettings {
                backend,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut single = Nmpc::new(
            model.clone(),
            settings,
            NmpcConstraints {
                input: Some(polytope.clone()),
                ..Default::default()
            },
        )
        .unwrap();
        let nu_ref = Vector5::new(0.12, 0.0, -0.04, 0.0, -0.02);
        let tau_ff = rov.feed_forward(&Vector5::zeros(), &nu_ref, &Vector5::zeros());
        let reference = Reference {
            x: (0..=5)
                .map(|k| {
                    let t = 0.5 * k as f64;
                    VehiclePlant::<Rov5Dof, 5, 10>::join(
                        &Vector5::new(
                            6.0 * (0.02 * t).sin(),
                            6.0 * (0.02 * t).cos(),
                            -0.04 * t,
                            0.0,
                            -0.02 * t,
                        ),
                        &nu_ref,
                    )
                })
                .collect(),
            u: vec![tau_ff; 5],
        };
        let x0 =
            VehiclePlant::<Rov5Dof, 5, 10>::join(&Vector5::new(0.05, 5.95, 0.0, 0.0, 0.0), &nu_ref);
        single.solve(&x0, 0, &reference).unwrap();
        let _ = model.step(&x0, &tau_ff, 0).unwrap();
        c.bench_function(
            &format!("single-loop NMPC solve, warm (10 states, 5 inputs, N = 5, {name})"),
            |b| b.iter(|| single.solve(black_box(&x0), 0, &reference).unwrap()),
        );
    }
}

// Criterion's HTML plots need a system font, which the build avoids (rov-paper's plotters
// uses a shipped font): statistics only.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_linalg, bench_lmpc, bench_nmpc
}
criterion_main!(benches);

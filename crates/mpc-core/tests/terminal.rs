//! Terminal-set synthesis (Theorem 1) against closed forms and geometry.

use control_core::{DiscreteDynamics, Error as CoreError, Linearize, Polytope, Rk4};
use mpc_core::{Error, StateBox, TerminalSet, TerminalSettings, dlqr};
use nalgebra::{SMatrix, SVector, Vector1, Vector2, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{Rov5Dof, VelocityErrorDynamics};

#[derive(Clone)]
struct Lti {
    a: SMatrix<f64, 2, 2>,
    b: SMatrix<f64, 2, 1>,
}
impl DiscreteDynamics<2, 1> for Lti {
    fn sample_time(&self) -> f64 {
        0.1
    }
    fn step(
        &self,
        x: &Vector2<f64>,
        u: &Vector1<f64>,
        _k: usize,
    ) -> Result<Vector2<f64>, CoreError> {
        Ok(self.a * x + self.b * u)
    }
}
impl Linearize<2, 1> for Lti {}

fn lti() -> Lti {
    Lti {
        a: SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.0, 1.0),
        b: SMatrix::<f64, 2, 1>::new(0.005, 0.1),
    }
}

#[test]
fn linear_model_terminal_set_is_exact() {
    let sys = lti();
    let q = SMatrix::<f64, 2, 2>::identity();
    let r = SMatrix::<f64, 1, 1>::new(0.1);
    let input = Polytope::symmetric_box(&Vector1::new(2.0)).unwrap();
    let ts = TerminalSet::builder(&sys, &q, &r, &input)
        .equilibrium(&Vector2::zeros(), &Vector1::zeros())
        .synthesize()
        .unwrap();
    // K is the LQR gain; P solves eq. 32.
    let lqr = dlqr(&sys.a, &sys.b, &q, &r).unwrap();
    assert!((ts.k - lqr.k).amax() < 1e-9);
    let ak = sys.a + sys.b * ts.k;
    let res = ak.transpose() * ts.p * ak - ts.p + ts.q_star * 1.1;
    assert!(res.norm() < 1e-10 * ts.p.norm());
    assert!(ts.lyapunov_residual < 1e-12);
    // eps > 1 makes P = eps P_lqr for the closed loop's own Lyapunov equation.
    assert!((ts.p - lqr.p * 1.1).norm() < 1e-8 * ts.p.norm());
    // On a linear model the decrease V+ - V = -eps e'Q*e <= -e'Q*e holds everywhere.
    assert_eq!(ts.alpha_verified, ts.alpha_polytope);
    // alpha = h^2 / (g' P^-1 g) with g = K^T a for |u| <= 2: both faces give the same.
    let g = ts.k.transpose() * Vector1::new(1.0);
    let alpha = 4.0 / (g.transpose() * ts.p.try_inverse().unwrap() * g)[0];
    assert!((ts.alpha_polytope - alpha).abs() < 1e-9 * alpha);
}

#[test]
fn boundary_point_touches_exactly_one_face() {
    let sys = lti();
    let q = SMatrix::<f64, 2, 2>::from_diagonal(&Vector2::new(2.0, 0.5));
    let r = SMatrix::<f64, 1, 1>::new(0.3);
    // Asymmetric input set [-1, 3] and a state box that binds first on x_2.
    let input = Polytope::from_box(&Vector1::new(-1.0), &Vector1::new(3.0)).unwrap();
    let sbox = StateBox {
        lower: Vector2::new(-5.0, -0.2),
        upper: Vector2::new(5.0, 0.3),
    };
    let ts = TerminalSet::builder(&sys, &q, &r, &input)
        .equilibrium(&Vector2::zeros(), &Vector1::zeros())
        .state_box(&sbox)
        .synthesize()
        .unwrap();
    // Faces in order: input upper, input lower, then (x1 up, x1 low, x2 up, x2 low).
    let mut faces: Vec<(SVector<f64, 2>, f64)> = input
        .faces()
        .map(|(a, h)| (ts.k.transpose() * a, h))
        .collect();
    for i in 0..2 {
        let mut e = Vector2::zeros();
        e[i] = 1.0;
        faces.push((e, sbox.upper[i]));
        faces.push((-e, -sbox.lower[i]));
    }
    let (g, h) = faces[ts.limiting_face];
    let e_star = ts.extreme_point(&g, ts.alpha_polytope).unwrap();
    // On the level set's boundary and on the limiting face ...
    assert!(
        ((e_star.transpose() * ts.p * e_star)[0] - ts.alpha_polytope).abs()
            < 1e-9 * ts.alpha_polytope
    );
    assert!((g.dot(&e_star) - h).abs() < 1e-9 * h);
    // ... while every other face is strictly satisfied at its own extreme point.
    for (i, (gi, hi)) in faces.iter().enumerate() {
        let ei = ts.extreme_point(gi, ts.alpha_polytope).unwrap();
        let lhs = gi.dot(&ei);
        if i == ts.limiting_face {
            assert!((lhs - hi).abs() < 1e-9 * hi);
        } else {
            assert!(lhs <= hi * (1.0 + 1e-12), "face {i}: {lhs} > {hi}");
        }
    }
}

#[test]
fn paper_inner_loop_terminal_ingredients() {
    // e = 0, dtau = 0, nu_d = 0, theta = 0; RK4 over Ts = 0.5 s; Q = 300 I, R = 0.01 I; eps = 1.1.
    let err =
        VelocityErrorDynamics::new(Rov5Dof::paper(), Vector5::zeros(), Vector5::zeros()).unwrap();
    let model = Rk4::new(err, 0.5, 10).unwrap();
    let q = SMatrix::<f64, 5, 5>::identity() * 300.0;
    let r = SMatrix::<f64, 5, 5>::identity() * 0.01;
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    // Fewer sampled directions than the example (400) keep the debug-build test quick.
    let settings = TerminalSettings {
        directions: 40,
        ..Default::default()
    };
    let ts = TerminalSet::builder(&model, &q, &r, &polytope)
        .settings(&settings)
        .synthesize()
        .unwrap();
    // Diagonal plant: K is diagonal and weak (R = 0.01 on newtons against Q = 300 on m/s).
    assert!((ts.k - SMatrix::from_diagonal(&ts.k.diagonal())).amax() < 1e-9 * ts.k.amax());
    assert!(ts.k.diagonal().iter().all(|k| *k < 0.0 && *k > -1e4));
    assert!(ts.closed_loop_radius < 1.0);
    assert!(ts.lyapunov_residual < 1e-10);
    assert!(ts.alpha_polytope > 0.0 && ts.alpha_verified > 0.0);
    assert!(ts.alpha_verified <= ts.alpha_polytope);
    // Scalar check per axis: with diagonal A, B the DARE decouples into scalar closed forms.
    for i in 0..5 {
        let (a, b) = (ts.a[(i, i)], ts.b[(i, i)]);
        let (qq, rr) = (300.0, 0.01);
        let c1 = rr * (1.0 - a * a) - qq * b * b;
        let p = (-c1 + (c1 * c1 + 4.0 * b * b * qq * rr).sqrt()) / (2.0 * b * b);
        let k = -a * b * p / (rr + b * b * p);
        assert!(
            (ts.k[(i, i)] - k).abs() < 1e-8 * k.abs(),
            "axis {i}: {} vs {k}",
            ts.k[(i, i)]
        );
        assert!((ts.p[(i, i)] - 1.1 * p).abs() < 1e-8 * p);
    }
}

#[test]
fn bad_synthesis_inputs_are_errors() {
    let sys = lti();
    let q = SMatrix::<f64, 2, 2>::identity();
    let r = SMatrix::<f64, 1, 1>::new(0.1);
    let input = Polytope::symmetric_box(&Vector1::new(2.0)).unwrap();
    for eps in [1.0, 0.5, f64::NAN] {
        let s = TerminalSettings {
            eps,
            ..Default::default()
        };
        let e = TerminalSet::builder(&sys, &q, &r, &input)
            .equilibrium(&Vector2::zeros(), &Vector1::zeros())
            .settings(&s)
            .synthesize()
            .unwrap_err();
        assert!(
            matches!(
                e,
                Error::InvalidSetting {
                    name: "terminal eps",
                    ..
                }
            ),
            "{e}"
        );
    }
    // Not an equilibrium.
    let e = TerminalSet::builder(&sys, &q, &r, &input)
        .equilibrium(&Vector2::new(0.0, 1.0), &Vector1::zeros())
        .synthesize()
        .unwrap_err();
    assert!(matches!(e, Error::InvalidSetting { .. }), "{e}");
    // Equilibrium input outside the polytope.
    let tight = Polytope::from_box(&Vector1::new(1.0), &Vector1::new(2.0)).unwrap();
    let e = TerminalSet::builder(&sys, &q, &r, &tight)
        .equilibrium(&Vector2::zeros(), &Vector1::zeros())
        .synthesize()
        .unwrap_err();
    assert!(matches!(e, Error::NoTerminalLevel { .. }), "{e}");
    // Unstabilisable.
    let bad = Lti {
        a: SMatrix::<f64, 2, 2>::new(1.1, 0.0, 0.0, 0.5),
        b: SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    };
    let e = TerminalSet::builder(&bad, &q, &r, &input)
        .equilibrium(&Vector2::zeros(), &Vector1::zeros())
        .synthesize()
        .unwrap_err();
    assert!(matches!(e, Error::Unstabilisable { .. }), "{e}");
    // Indefinite Q.
    let e = TerminalSet::builder(&sys, &(-q), &r, &input)
        .equilibrium(&Vector2::zeros(), &Vector1::zeros())
        .synthesize()
        .unwrap_err();
    assert!(matches!(e, Error::NotPositiveDefinite { .. }), "{e}");
}

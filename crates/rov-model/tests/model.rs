//! Physics identities and closed forms for the paper's ROV.

use approx::assert_relative_eq;
use control_core::{
    ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Error as CoreError, Linearize, Rk4,
    finite_difference_continuous,
};
use nalgebra::{Matrix5, SVector, Vector5};
use proptest::prelude::*;
use rov_model::{
    Error, ErrorInput, FossenModel, OceanCurrent, OuterKinematicModel, Rov5Dof, Rov5DofParams,
    VehiclePlant, VelocityErrorDynamics, pose_error, wrap_angle,
};
use std::f64::consts::PI;

type Plant = VehiclePlant<Rov5Dof, 5, 10>;

fn vec5(a: [f64; 5]) -> Vector5<f64> {
    Vector5::from(a)
}

fn velocity() -> impl Strategy<Value = Vector5<f64>> {
    prop::array::uniform5(-1.5f64..1.5).prop_map(vec5)
}

fn pose() -> impl Strategy<Value = Vector5<f64>> {
    (
        prop::array::uniform3(-10.0f64..10.0),
        -1.0f64..1.0,
        -7.0f64..7.0,
    )
        .prop_map(|(p, th, ps)| Vector5::new(p[0], p[1], p[2], th, ps))
}

#[test]
fn paper_inertia_matches_table1() {
    let rov = Rov5Dof::paper();
    assert_eq!(
        rov.mass().diagonal(),
        Vector5::new(7448.5, 8851.5, 11659.5, 7705.0, 7295.0)
    );
    assert_eq!(
        rov.mass() - Matrix5::from_diagonal(&rov.mass().diagonal()),
        Matrix5::zeros()
    );
    assert_relative_eq!(
        rov.mass() * rov.mass_inverse(),
        Matrix5::identity(),
        epsilon = 1e-12
    );
}

#[test]
fn inertia_is_symmetric_positive_definite_for_both_presets() {
    for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
        let m = rov.mass();
        assert_eq!(m, &m.transpose());
        assert!(m.symmetric_eigenvalues().min() > 0.0);
    }
    let m = *Rov5Dof::paper_com_shift().mass();
    let mass = 4187.5;
    assert_relative_eq!(m[(0, 3)], mass * 0.1);
    assert_relative_eq!(m[(1, 4)], mass * 0.05);
    assert_relative_eq!(m[(2, 3)], -mass * 0.05);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn coriolis_is_skew_symmetric_and_does_no_work(nu in velocity(), x in velocity()) {
        for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
            let c = rov.coriolis(&nu);
            prop_assert!((c + c.transpose()).amax() < 1e-9);
            let work = (nu.transpose() * c * nu)[0];
            prop_assert!(work.abs() < 1e-8 * (1.0 + nu.norm_squared() * 1e4), "nu^T C nu = {}", work);
            // Skew-symmetry: x^T C(nu) x = 0 for any x.
            prop_assert!((x.transpose() * c * x)[0].abs() < 1e-6);
        }
    }

    #[test]
    fn damping_is_dissipative(nu in velocity(), x in velocity()) {
        let rov = Rov5Dof::paper();
        let d = rov.damping(&nu);
        prop_assert!(d.symmetric_eigenvalues().min() > 0.0);
        prop_assume!(x.norm() > 1e-6);
        prop_assert!((x.transpose() * d * x)[0] > 0.0);
        // Power dissipated by damping is positive: nu^T D(nu) nu > 0 for nu != 0.
        prop_assume!(nu.norm() > 1e-6);
        prop_assert!((nu.transpose() * d * nu)[0] > 0.0);
    }

    #[test]
    fn analytic_plant_jacobian_equals_finite_differences(
        eta in pose(), nu in velocity(), tau in prop::array::uniform5(-3000.0f64..3000.0), t in 0.0f64..400.0
    ) {
        for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
            let plant = Plant::new(rov, OceanCurrent::paper_eq42()).unwrap();
            let x = Plant::join(&eta, &nu);
            let tau = vec5(tau);
            let exact = plant.jacobian(&x, &tau, t).unwrap();
            let fd = finite_difference_continuous(&plant, &x, &tau, t).unwrap();
            let scale = 1.0 + fd.a.amax();
            prop_assert!((exact.a - fd.a).amax() < 1e-6 * scale, "A differs by {}", (exact.a - fd.a).amax());
            prop_assert!((exact.b - fd.b).amax() < 1e-10);
        }
    }

    #[test]
    fn analytic_error_jacobian_equals_finite_differences(
        e in velocity(), nu_d in velocity(), eta in pose(), dtau in prop::array::uniform5(-500.0f64..500.0)
    ) {
        // The CoM-shifted vehicle has a full M^-1 (the dense product); the paper's has a
        // diagonal one (the row-scaling path): both against finite differences.
        for rov in [Rov5Dof::paper_com_shift(), Rov5Dof::paper()] {
            let err = VelocityErrorDynamics::new(&rov, nu_d, eta).unwrap()
                .with_current(Vector5::new(0.1, -0.05, 0.02, 0.0, 0.0)).unwrap();
            let dtau = vec5(dtau);
            let exact = err.jacobian(&e, &dtau, 0.0).unwrap();
            let fd = finite_difference_continuous(&err, &e, &dtau, 0.0).unwrap();
            prop_assert!((exact.a - fd.a).amax() < 1e-7 * (1.0 + fd.a.amax()));
            prop_assert!((exact.b - fd.b).amax() < 1e-10);
            // The Jacobian's value is the derivative, and the fused closed form is the two
            // separate ones.
            prop_assert_eq!(exact.value, err.derivative(&e, &dtau, 0.0).unwrap());
            let nu = e + nu_d;
            let nu_c = Vector5::new(0.1, -0.05, 0.02, 0.0, 0.0);
            let (h, dh) = rov.velocity_forces_with_jacobian(&nu, &nu_c);
            prop_assert_eq!(h, rov.velocity_forces(&nu, &nu_c));
            prop_assert_eq!(dh, rov.velocity_forces_jacobian(&nu, &nu_c));
        }
    }

    #[test]
    fn error_dynamics_is_the_plant_seen_from_nu_d(e in velocity(), nu_d in velocity(), eta in pose(), dtau in prop::array::uniform5(-500.0f64..500.0)) {
        // e_dot = nu_dot with tau = tau_ff(nu_d) + dtau (eq. 24 is eq. 5 rewritten).
        let rov = Rov5Dof::paper();
        let err = VelocityErrorDynamics::new(&rov, nu_d, eta).unwrap();
        let dtau = vec5(dtau);
        let e_dot = err.derivative(&e, &dtau, 0.0).unwrap();
        let tau = err.feed_forward() + dtau;
        let nu_dot = rov.acceleration(&eta, &(e + nu_d), &Vector5::zeros(), &tau).unwrap();
        prop_assert!((e_dot - nu_dot).amax() < 1e-12);
        // The paper's literal form: M e_dot + C(nu) e + D(nu) e + g + (C(nu) + D(nu)) nu_d = tau.
        let nu = e + nu_d;
        let lhs = rov.mass() * e_dot + (rov.coriolis(&nu) + rov.damping(&nu)) * (e + nu_d) + rov.restoring(&eta);
        prop_assert!((lhs - tau).amax() < 1e-8 * (1.0 + tau.amax()));
        // Force input convention gives the same dynamics for the same physical force.
        let literal = VelocityErrorDynamics::new(&rov, nu_d, eta).unwrap().with_input(ErrorInput::Force);
        prop_assert!((literal.derivative(&e, &tau, 0.0).unwrap() - e_dot).amax() < 1e-12);
    }

    #[test]
    fn wrapped_yaw_error_is_in_range_and_congruent(a in -100.0f64..100.0, b in -100.0f64..100.0) {
        let w = wrap_angle(a - b);
        prop_assert!(w > -PI && w <= PI);
        let k = (a - b - w) / (2.0 * PI);
        prop_assert!((k - k.round()).abs() < 1e-9);
        let e = pose_error(&control_core::DofSet::NO_ROLL, &Vector5::new(1.0, 2.0, 3.0, 0.1, a), &Vector5::new(0.5, 2.0, 3.0, 0.0, b));
        prop_assert_eq!(e[0], 0.5);
        prop_assert_eq!(e[4], w);
    }
}

#[test]
fn wrap_angle_edges() {
    assert_eq!(wrap_angle(PI), PI);
    assert_eq!(wrap_angle(-PI), PI);
    assert_relative_eq!(wrap_angle(2.0 * PI + 0.1), 0.1, epsilon = 1e-12);
    assert_relative_eq!(wrap_angle(-0.1), -0.1);
    assert!(wrap_angle(f64::NAN).is_nan());
}

#[test]
fn at_rest_without_force_the_vehicle_stays_put() {
    let sim = Rk4::new(
        Plant::new(Rov5Dof::paper(), OceanCurrent::None).unwrap(),
        0.5,
        10,
    )
    .unwrap();
    let mut x = Plant::join(&Vector5::new(1.0, -2.0, 3.0, 0.0, 0.7), &Vector5::zeros());
    let x0 = x;
    for k in 0..100 {
        x = sim.step(&x, &Vector5::zeros(), k).unwrap();
    }
    assert_eq!(x, x0);
}

#[test]
fn centre_of_mass_shift_restoring_moment() {
    let rov = Rov5Dof::paper_com_shift();
    let w = 41_079.38;
    assert_relative_eq!(
        rov.restoring(&Vector5::zeros()),
        Vector5::new(0.0, 0.0, 0.0, 0.05 * w, 0.0)
    );
    let th: f64 = 0.2;
    let g = rov.restoring(&Vector5::new(0.0, 0.0, 0.0, th, 1.0));
    assert_relative_eq!(
        g[3],
        0.1 * w * th.sin() + 0.05 * w * th.cos(),
        epsilon = 1e-9
    );
    assert_eq!((g[0], g[1], g[2], g[4]), (0.0, 0.0, 0.0, 0.0));
    // Paper baseline: x_g = z_g = 0, GM_L = 0 gives g = 0.
    assert_eq!(
        Rov5Dof::paper().restoring(&Vector5::new(0.0, 0.0, 0.0, th, 0.0)),
        Vector5::zeros()
    );
    // GM_L alone gives eq. 11: W GM_L sin(theta).
    let p = Rov5DofParams {
        gm_l: 0.02,
        ..Rov5DofParams::paper()
    };
    let g = Rov5Dof::new(p)
        .unwrap()
        .restoring(&Vector5::new(0.0, 0.0, 0.0, th, 0.0));
    assert_relative_eq!(g[3], w * 0.02 * th.sin());
    // A vehicle at rest with the shifted centre of mass pitches (the moment is not balanced).
    let sim = Rk4::new(
        Plant::new(Rov5Dof::paper_com_shift(), OceanCurrent::None).unwrap(),
        0.5,
        10,
    )
    .unwrap();
    let x = sim.step(&SVector::zeros(), &Vector5::zeros(), 0).unwrap();
    assert!(
        x[3] < 0.0,
        "positive g_4 on the left-hand side drives theta negative: {}",
        x[3]
    );
}

#[test]
fn constant_surge_force_reaches_the_damping_balance() {
    for (nonlinear, force) in [(true, 1000.0), (true, -2500.0), (false, 1000.0)] {
        let params = Rov5DofParams {
            nonlinear_damping: nonlinear,
            ..Rov5DofParams::paper()
        };
        let sim = Rk4::new(
            Plant::new(Rov5Dof::new(params).unwrap(), OceanCurrent::None).unwrap(),
            0.5,
            10,
        )
        .unwrap();
        let tau = Vector5::new(force, 0.0, 0.0, 0.0, 0.0);
        let mut x = SVector::<f64, 10>::zeros();
        for k in 0..400 {
            x = sim.step(&x, &tau, k).unwrap();
        }
        // X = d_L u + d_N u |u|.
        let (dl, dn) = (3610.0, if nonlinear { 952.0 } else { 0.0 });
        let s: f64 = force.signum();
        let u = if dn == 0.0 {
            force / dl
        } else {
            s * (-dl + (dl * dl + 4.0 * dn * force.abs()).sqrt()) / (2.0 * dn)
        };
        assert_relative_eq!(x[5], u, epsilon = 1e-9);
        assert_relative_eq!(dl * x[5] + dn * x[5] * x[5].abs(), force, epsilon = 1e-5);
        assert!(x[6].abs() < 1e-12 && x[9].abs() < 1e-12);
    }
}

#[test]
fn a_free_vehicle_drifts_with_a_constant_current() {
    let nu_c = Vector5::new(0.1, 0.05, -0.02, 0.0, 0.0);
    let sim = Rk4::new(
        Plant::new(Rov5Dof::paper(), OceanCurrent::Constant(nu_c)).unwrap(),
        0.5,
        10,
    )
    .unwrap();
    let mut x = SVector::<f64, 10>::zeros();
    for k in 0..600 {
        x = sim.step(&x, &Vector5::zeros(), k).unwrap();
    }
    let (_, nu) = Plant::split(&x);
    assert_relative_eq!(nu, nu_c, epsilon = 1e-8);
}

#[test]
fn paper_current_profile() {
    let c = OceanCurrent::paper_eq42();
    let t: f64 = 12.3;
    assert_relative_eq!(
        c.velocity(t),
        Vector5::new(
            0.1 * (0.03 * t).sin(),
            0.1 * (0.04 * t).sin(),
            0.05 * (0.02 * t).sin(),
            0.0,
            0.0
        )
    );
    assert_eq!(OceanCurrent::<5>::None.velocity(t), Vector5::zeros());
}

#[test]
fn linearisation_at_rest_is_pure_linear_damping() {
    // Theorem 1's point: e = 0, dtau = 0, nu_d = 0, theta = 0: A_c = -M^-1 D_L, B_c = M^-1.
    let rov = Rov5Dof::paper();
    let err = VelocityErrorDynamics::new(&rov, Vector5::zeros(), Vector5::zeros()).unwrap();
    let lin = err
        .jacobian(&Vector5::zeros(), &Vector5::zeros(), 0.0)
        .unwrap();
    let dl = Matrix5::from_diagonal(&Vector5::new(3610.0, 2463.0, 4567.0, 5221.0, 5842.0));
    assert_relative_eq!(lin.a, -rov.mass_inverse() * dl, epsilon = 1e-15);
    assert_eq!(lin.b, *rov.mass_inverse());
    // Discretised over Ts with 10 RK4 sub-steps, each diagonal entry is the RK4 stability
    // polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 (z = -h d/m) to the 10th power, and B
    // the matching geometric sum; both close to exp(-d/m Ts).
    let disc = Rk4::new(err, 0.5, 10)
        .unwrap()
        .linearize(&Vector5::zeros(), &Vector5::zeros(), 0)
        .unwrap();
    let h = 0.05;
    for i in 0..5 {
        let (m, d) = (rov.mass()[(i, i)], dl[(i, i)]);
        let z = -h * d / m;
        let r = 1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0;
        let s = 1.0 + z / 2.0 + z * z / 6.0 + z.powi(3) / 24.0;
        assert_relative_eq!(disc.a[(i, i)], r.powi(10), epsilon = 1e-14);
        assert_relative_eq!(
            disc.b[(i, i)],
            h / m * s * (1.0 - r.powi(10)) / (1.0 - r),
            epsilon = 1e-14
        );
        assert_relative_eq!(disc.a[(i, i)], (-d / m * 0.5).exp(), epsilon = 1e-8);
    }
    assert!((disc.a - Matrix5::from_diagonal(&disc.a.diagonal())).amax() == 0.0);
}

#[test]
fn feed_forward_holds_the_desired_velocity() {
    let rov = Rov5Dof::paper_com_shift();
    let nu_d = Vector5::new(0.13, -0.02, -0.04, 0.0, -0.02);
    let eta = Vector5::new(0.0, 6.0, 0.0, 0.05, 0.0);
    let err = VelocityErrorDynamics::new(&rov, nu_d, eta).unwrap();
    let nu_dot = rov
        .acceleration(&eta, &nu_d, &Vector5::zeros(), err.feed_forward())
        .unwrap();
    assert!(nu_dot.amax() < 1e-14);
    // Closed form for a pure surge velocity: tau_ff = [d_L u + d_N u^2, 0, 0, 0, 0] + g.
    let u = 0.13;
    let pure =
        VelocityErrorDynamics::new(&rov, Vector5::new(u, 0.0, 0.0, 0.0, 0.0), Vector5::zeros())
            .unwrap();
    let g = rov.restoring(&Vector5::zeros());
    assert_relative_eq!(pure.feed_forward()[0], 3610.0 * u + 952.0 * u * u);
    assert_relative_eq!(pure.feed_forward()[3], g[3]);
}

#[test]
fn outer_kinematic_model_matches_eq13_to_20() {
    let rov = Rov5Dof::paper();
    let model = OuterKinematicModel::<_, 5, 10>::new(&rov, 0.5).unwrap();
    let eta = Vector5::new(1.0, 2.0, -0.5, 0.1, 0.8);
    let nu_prev = Vector5::new(0.1, 0.02, -0.03, 0.0, 0.01);
    let dnu = Vector5::new(0.01, -0.01, 0.0, 0.002, -0.003);
    let fk = model.frozen_at(&eta).unwrap();
    let j = rov.kinematics(&eta).unwrap();
    let x = OuterKinematicModel::<&Rov5Dof, 5, 10>::state(&eta, &nu_prev);
    let next = fk.step(&x, &dnu, 0).unwrap();
    let nu = nu_prev + dnu;
    let eta_next = eta + j * nu * 0.5;
    for i in 0..5 {
        assert_relative_eq!(next[i], eta_next[i], epsilon = 1e-14);
        assert_relative_eq!(next[5 + i], nu[i], epsilon = 1e-15);
    }
    assert_eq!((fk.c * x).as_slice(), eta.as_slice());
    assert_eq!(model.step(&x, &dnu, 0).unwrap(), next);
    let lin = model.linearize(&x, &dnu, 0).unwrap();
    assert!((lin.b - fk.b).amax() < 1e-8);
}

#[test]
fn kinematics_at_zero_attitude_is_identity_and_rotates_with_yaw() {
    let rov = Rov5Dof::paper();
    assert_eq!(
        rov.kinematics(&Vector5::zeros()).unwrap(),
        Matrix5::identity()
    );
    let j = rov
        .kinematics(&Vector5::new(0.0, 0.0, 0.0, 0.0, PI / 2.0))
        .unwrap();
    let eta_dot = j * Vector5::new(1.0, 0.0, 0.0, 0.0, 0.0);
    assert_relative_eq!(
        eta_dot,
        Vector5::new(0.0, 1.0, 0.0, 0.0, 0.0),
        epsilon = 1e-15
    );
    // The linear part of J is a rotation.
    let j = rov
        .kinematics(&Vector5::new(0.0, 0.0, 0.0, 0.4, -1.1))
        .unwrap();
    let j1 = j.fixed_view::<3, 3>(0, 0).into_owned();
    assert_relative_eq!(
        j1.transpose() * j1,
        nalgebra::Matrix3::identity(),
        epsilon = 1e-14
    );
    assert_relative_eq!(j[(4, 4)], 1.0 / 0.4f64.cos());
}

#[test]
fn euler_singularity_is_an_error_that_names_the_pitch() {
    let rov = Rov5Dof::paper();
    for th in [PI / 2.0, -PI / 2.0, 2.0] {
        let err = rov
            .kinematics(&Vector5::new(0.0, 0.0, 0.0, th, 0.0))
            .unwrap_err();
        assert!(
            matches!(
                err,
                CoreError::OutOfDomain {
                    what: "pitch theta",
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains(&th.to_string()), "{err}");
    }
    let plant = Plant::new(Rov5Dof::paper(), OceanCurrent::None).unwrap();
    let x = Plant::join(
        &Vector5::new(0.0, 0.0, 0.0, PI / 2.0, 0.0),
        &Vector5::zeros(),
    );
    assert!(plant.derivative(&x, &Vector5::zeros(), 0.0).is_err());
    assert!(plant.jacobian(&x, &Vector5::zeros(), 0.0).is_err());
}

#[test]
fn non_finite_inputs_are_errors() {
    let rov = Rov5Dof::paper();
    let nan = Vector5::new(0.0, f64::NAN, 0.0, 0.0, 0.0);
    let z = Vector5::zeros();
    assert!(matches!(
        rov.acceleration(&z, &nan, &z, &z),
        Err(CoreError::NonFinite {
            what: "velocity nu",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        rov.acceleration(&z, &z, &z, &nan),
        Err(CoreError::NonFinite {
            what: "force tau",
            ..
        })
    ));
    assert!(
        rov.kinematics(&Vector5::new(0.0, 0.0, 0.0, f64::NAN, 0.0))
            .is_err()
    );
    assert!(VelocityErrorDynamics::new(&rov, nan, z).is_err());
    // The error dynamics check their inputs through their outputs and then name them.
    let err = VelocityErrorDynamics::new(&rov, z, z).unwrap();
    let lambda = Vector5::repeat(1.0);
    for (e, u, what) in [(nan, z, "error e"), (z, nan, "input u")] {
        let named = |r: Result<(), CoreError>| matches!(r, Err(CoreError::NonFinite { what: w, index: 1, .. }) if w == what);
        assert!(named(err.derivative(&e, &u, 0.0).map(|_| ())), "{what}");
        assert!(named(err.jacobian(&e, &u, 0.0).map(|_| ())), "{what}");
        assert!(
            named(err.derivative_adjoint(&e, &u, 0.0, &lambda).map(|_| ())),
            "{what}"
        );
    }
    // Finite inputs whose forces overflow: the result is named.
    let huge = Vector5::new(1e200, 0.0, 0.0, 0.0, 0.0);
    assert!(matches!(
        err.derivative(&huge, &z, 0.0),
        Err(CoreError::NonFinite {
            what: "acceleration nu_dot",
            ..
        })
    ));
    assert!(matches!(
        err.jacobian(&huge, &z, 0.0),
        Err(CoreError::NonFinite { .. })
    ));
    assert!(
        VelocityErrorDynamics::new(&rov, z, z)
            .unwrap()
            .with_current(nan)
            .is_err()
    );
    let bad_current = OceanCurrent::Constant(nan);
    assert!(matches!(
        Plant::new(Rov5Dof::paper(), bad_current),
        Err(Error::Core(CoreError::NonFinite { .. }))
    ));
}

#[test]
fn invalid_parameters_are_rejected_with_their_value() {
    let cases: Vec<(Rov5DofParams, &str)> = vec![
        (
            Rov5DofParams {
                mass: -1.0,
                ..Rov5DofParams::paper()
            },
            "mass m",
        ),
        (
            Rov5DofParams {
                iy: 0.0,
                ..Rov5DofParams::paper()
            },
            "inertia I_y",
        ),
        (
            Rov5DofParams {
                weight: f64::NAN,
                ..Rov5DofParams::paper()
            },
            "weight W",
        ),
        (
            Rov5DofParams {
                linear_damping: [3610.0, -1.0, 0.0, 0.0, 0.0],
                ..Rov5DofParams::paper()
            },
            "Y_v",
        ),
        (
            Rov5DofParams {
                quadratic_damping: [f64::INFINITY, 0.0, 0.0, 0.0, 0.0],
                ..Rov5DofParams::paper()
            },
            "X_|u|u",
        ),
    ];
    for (p, name) in cases {
        let err = Rov5Dof::new(p).unwrap_err();
        assert!(
            matches!(err, Error::InvalidParameter { name: n, .. } if n == name),
            "{err}"
        );
    }
    // An added mass larger than the mass makes M indefinite.
    let err = Rov5Dof::new(Rov5DofParams {
        xu_dot: 5000.0,
        ..Rov5DofParams::paper()
    })
    .unwrap_err();
    assert!(
        matches!(err, Error::MassNotPositiveDefinite { min_eigenvalue } if min_eigenvalue < 0.0),
        "{err}"
    );
    // A centre-of-mass offset so large that the coupling dominates: M indefinite.
    let err = Rov5Dof::new(Rov5DofParams {
        z_g: 3.0,
        ..Rov5DofParams::paper()
    })
    .unwrap_err();
    assert!(
        matches!(err, Error::MassNotPositiveDefinite { .. }),
        "{err}"
    );
    let asym = nalgebra::Matrix2::new(1.0, 0.5, 0.0, 1.0);
    assert!(matches!(
        rov_model::check_spd(&asym),
        Err(Error::MassNotSymmetric { .. })
    ));
}

#[test]
fn state_dimension_must_be_twice_the_dof() {
    let err = VehiclePlant::<_, 5, 9>::new(Rov5Dof::paper(), OceanCurrent::None).unwrap_err();
    assert_eq!(err, Error::StateDimension { ndof: 5, nx: 9 });
    assert!(OuterKinematicModel::<_, 5, 11>::new(Rov5Dof::paper(), 0.5).is_err());
    assert!(OuterKinematicModel::<_, 5, 10>::new(Rov5Dof::paper(), 0.0).is_err());
}

#[cfg(feature = "serde")]
#[test]
fn parameters_round_trip_through_json() {
    let p = Rov5DofParams::paper_com_shift();
    let s = serde_json::to_string(&p).unwrap();
    let back: Rov5DofParams = serde_json::from_str(&s).unwrap();
    assert_eq!(back, p);
}

#[test]
fn implausible_masses_and_ill_conditioned_inertia_are_named_errors() {
    // Masses outside the plausible range are unit errors, named at construction (they
    // used to fail late: "acceleration NaN", "terminal alpha = 0").
    for mass in [1e308, 1e-300, 5e-324, 2e8] {
        let err = Rov5Dof::new(Rov5DofParams {
            mass,
            ..Rov5DofParams::paper()
        })
        .unwrap_err();
        assert!(
            matches!(err, Error::InvalidParameter { name: "mass m", .. }),
            "{mass}: {err}"
        );
        let err = rov_model::Rov6Dof::new(rov_model::Rov6DofParams {
            mass,
            ..rov_model::Rov6Dof::bluerov2_heavy().params().clone()
        })
        .unwrap_err();
        assert!(err.to_string().contains("mass"), "{err}");
    }
    // Positive definite but with a pitch inertia of 1e-6 kg m^2 beside masses of ~1e4 kg:
    // condition ~1e10, M^-1 tau has no digits left.
    let err = Rov5Dof::new(Rov5DofParams {
        iy: 1e-6,
        mq_dot: 0.0,
        ..Rov5DofParams::paper()
    })
    .unwrap_err();
    match err {
        Error::MassIllConditioned { condition, max } => {
            // Largest eigenvalue m - Z_w_dot = 4187.5 + 7472 = 11659.5 kg.
            assert_relative_eq!(condition, 11_659.5 / 1e-6, max_relative = 1e-6);
            assert_eq!(max, rov_model::MAX_MASS_CONDITION);
        }
        other => panic!("expected MassIllConditioned, got {other}"),
    }
    // The paper's ROV and the BlueROV2 Heavy are far inside the bound.
    let m = Rov5DofParams::paper().mass_matrix();
    let eig = m.symmetric_eigenvalues();
    assert!(eig.max() / eig.min() < 2.0);
    assert!(rov_model::check_spd(&m).is_ok());
    let heavy = rov_model::Rov6Dof::bluerov2_heavy();
    let eig = heavy.mass().symmetric_eigenvalues();
    assert!(eig.max() / eig.min() < 1e3);
    // The 6-DOF model with an ill-conditioned inertia: tiny roll inertia, no added inertia.
    let mut p = heavy.params().clone();
    p.inertia[0] = 1e-9;
    p.added_mass[3] = 0.0;
    p.center_of_gravity = [0.0; 3];
    let err = rov_model::Rov6Dof::new(p).unwrap_err();
    assert!(err.to_string().contains("condition number"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// The reverse sweep through RK4 (vector-Jacobian products only) equals the transpose
    /// of the exact forward Jacobian times lambda, and finite differences of lambda^T F.
    #[test]
    fn rk4_adjoint_equals_jacobian_transpose_and_finite_differences(
        e in velocity(), nu_d in velocity(), eta in pose(),
        dtau in prop::array::uniform5(-500.0f64..500.0),
        lambda in prop::array::uniform5(-10.0f64..10.0),
        substeps in 1usize..4,
    ) {
        use control_core::{Linearize, finite_difference_discrete};
        let rov = Rov5Dof::paper_com_shift();
        let err = VelocityErrorDynamics::new(&rov, nu_d, eta).unwrap()
            .with_current(Vector5::new(0.1, -0.05, 0.02, 0.0, 0.0)).unwrap();
        let model = Rk4::new(err, 0.5, substeps).unwrap();
        let (dtau, lambda) = (vec5(dtau), vec5(lambda));
        let adj = model.step_adjoint(&e, &dtau, 3, &lambda).unwrap();
        let lin = model.linearize(&e, &dtau, 3).unwrap();
        prop_assert!((adj.value - lin.value).amax() < 1e-14 * (1.0 + lin.value.amax()));
        let ax = lin.a.tr_mul(&lambda);
        let au = lin.b.tr_mul(&lambda);
        prop_assert!((adj.x - ax).amax() < 1e-11 * (1.0 + ax.amax()), "x: {} vs {}", adj.x, ax);
        prop_assert!((adj.u - au).amax() < 1e-11 * (1.0 + au.amax()), "u: {} vs {}", adj.u, au);
        let fd = finite_difference_discrete(&model, &e, &dtau, 3).unwrap();
        let fx = fd.a.tr_mul(&lambda);
        let fu = fd.b.tr_mul(&lambda);
        prop_assert!((adj.x - fx).amax() < 1e-6 * (1.0 + fx.amax()));
        prop_assert!((adj.u - fu).amax() < 1e-6 * (1.0 + fu.amax()));
    }

    /// The same for the 10-state plant with the simulator's 10 sub-steps.
    #[test]
    fn plant_rk4_adjoint_equals_jacobian_transpose(
        eta in pose(), nu in velocity(), tau in prop::array::uniform5(-3000.0f64..3000.0),
        lambda in prop::array::uniform::<_, 10>(-10.0f64..10.0),
    ) {
        let plant = Plant::new(Rov5Dof::paper(), OceanCurrent::paper_eq42()).unwrap();
        let model = Rk4::new(plant, 0.5, 10).unwrap();
        let x = Plant::join(&eta, &nu);
        let tau = vec5(tau);
        let lambda = SVector::<f64, 10>::from(lambda);
        let adj = model.step_adjoint(&x, &tau, 7, &lambda).unwrap();
        let lin = model.linearize(&x, &tau, 7).unwrap();
        let ax = lin.a.tr_mul(&lambda);
        let au = lin.b.tr_mul(&lambda);
        prop_assert!((adj.x - ax).amax() < 1e-10 * (1.0 + ax.amax()));
        prop_assert!((adj.u - au).amax() < 1e-10 * (1.0 + au.amax()));
    }
}

#[test]
fn adjoint_rejects_non_finite_co_vectors() {
    let rov = Rov5Dof::paper();
    let err = VelocityErrorDynamics::new(&rov, Vector5::zeros(), Vector5::zeros()).unwrap();
    let model = Rk4::new(err, 0.5, 1).unwrap();
    let mut lambda = Vector5::zeros();
    lambda[2] = f64::NAN;
    assert!(matches!(
        model.step_adjoint(&Vector5::zeros(), &Vector5::zeros(), 0, &lambda),
        Err(CoreError::NonFinite { .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Rov5Dof's closed-form velocity forces and their Jacobian equal the matrix form of
    /// eq. 6-10 and its finite differences.
    #[test]
    fn closed_form_velocity_forces_equal_the_matrix_form(
        nu in velocity(), c in prop::array::uniform3(-0.3f64..0.3),
    ) {
        let nu_c = Vector5::new(c[0], c[1], c[2], 0.0, 0.0);
        for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
            let nr = nu - nu_c;
            let matrix = rov.coriolis_rigid(&nu) * nu + (rov.coriolis_added(&nr) + rov.damping(&nr)) * nr;
            let closed = rov.velocity_forces(&nu, &nu_c);
            prop_assert!((closed - matrix).amax() < 1e-9 * (1.0 + matrix.amax()));
            let jac = rov.velocity_forces_jacobian(&nu, &nu_c);
            let (_, fd, _) = control_core::finite_difference(
                |v, _u: &SVector<f64, 0>| Ok(rov.velocity_forces(v, &nu_c)),
                &nu,
                &SVector::zeros(),
            ).unwrap();
            prop_assert!((jac - fd).amax() < 1e-5 * (1.0 + fd.amax()), "{} vs {}", jac, fd);
        }
    }
}

#[test]
fn weight_and_buoyancy_far_from_m_g_are_named_errors() {
    // PLAUSIBLE_GRAVITY: W / m and B / m within [g/2, 2 g]. Before, a buoyancy of 1e7 N on
    // a 13.5 kg vehicle was accepted and failed as a NaN acceleration.
    let paper = Rov5DofParams::paper();
    let g = paper.weight / paper.mass;
    for (w, b, name) in [
        (paper.weight * 2.1, paper.buoyancy, "weight W"),
        (paper.weight * 0.49, paper.buoyancy, "weight W"),
        (paper.weight, paper.weight * 1e3, "buoyancy B"),
        (paper.weight, 1e-3, "buoyancy B"),
    ] {
        let err = Rov5Dof::new(Rov5DofParams {
            weight: w,
            buoyancy: b,
            ..paper.clone()
        })
        .unwrap_err();
        assert!(
            matches!(err, Error::InvalidParameter { name: n, .. } if n == name),
            "{w} {b}: {err}"
        );
    }
    // The band's edges are accepted (half and twice the paper's g).
    for k in [0.5 * 9.80665 / g * 1.000001, 2.0 * 9.80665 / g * 0.999999] {
        Rov5Dof::new(Rov5DofParams {
            weight: paper.weight * k,
            buoyancy: paper.weight * k,
            ..paper.clone()
        })
        .unwrap();
    }
    let heavy = rov_model::Rov6Dof::bluerov2_heavy().params().clone();
    for (w, b, name) in [
        (1e12, heavy.buoyancy, "weight"),
        (heavy.weight, 1e7, "buoyancy"),
    ] {
        let err = rov_model::Rov6Dof::new(rov_model::Rov6DofParams {
            weight: w,
            buoyancy: b,
            ..heavy.clone()
        })
        .unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains(name) && text.contains("implausible for the mass"),
            "{text}"
        );
    }
    // Offsets beyond PLAUSIBLE_LENGTH (1 km) are unit errors: a GM_L of 1e300 m was
    // accepted and made the first acceleration NaN.
    for (gm_l, z_g) in [(1e300, 0.0), (-1e300, 0.0), (0.0, 1001.0)] {
        let err = Rov5Dof::new(Rov5DofParams {
            gm_l,
            z_g,
            ..paper.clone()
        })
        .unwrap_err();
        assert!(err.to_string().contains("PLAUSIBLE_LENGTH"), "{err}");
    }
    let mut p = heavy.clone();
    p.center_of_buoyancy[2] = -1e7;
    let err = rov_model::Rov6Dof::new(p).unwrap_err();
    assert!(
        err.to_string().contains("center_of_buoyancy") && err.to_string().contains("1000 m"),
        "{err}"
    );
}

//! The vehicles' shared-term overrides: `state_rates` (the simulator's derivative, sines
//! and cosines taken once) gives exactly the generic pair's values and errors, and
//! `body_velocity` (closed-form J^-1) inverts `pose_rate` and agrees with the LU inverse;
//! `pose_terms` (the plant Jacobian's pose terms, sines and cosines taken once) gives
//! exactly the five methods' values and errors, and the plant's Jacobian built on it
//! carries exactly the plant's derivative as its value.

use approx::assert_relative_eq;
use control_core::Error as CoreError;
use control_core::{ContinuousDynamics, ContinuousJacobian};
use nalgebra::{Matrix3, SVector, Vector3, Vector5, Vector6};
use proptest::prelude::*;
use rov_model::{
    EarthCurrent, FossenModel, OceanCurrent, PoseTerms, Rov5Dof, Rov6Dof, VehiclePlant,
};
use std::f64::consts::FRAC_PI_2;

/// The generic pair, as `FossenModel::state_rates`' default computes it.
fn generic_pair<V: FossenModel<N>, const N: usize>(
    v: &V,
    eta: &SVector<f64, N>,
    nu: &SVector<f64, N>,
    nu_c: &SVector<f64, N>,
    tau: &SVector<f64, N>,
) -> Result<(SVector<f64, N>, SVector<f64, N>), CoreError> {
    let nu_dot = v.acceleration(eta, nu, nu_c, tau)?;
    Ok((v.pose_rate(eta, nu)?, nu_dot))
}

/// The body velocity by the LU inverse of J (the default's way), independent of the
/// closed forms.
fn lu_body_velocity<V: FossenModel<N>, const N: usize>(
    v: &V,
    eta: &SVector<f64, N>,
    eta_dot: &SVector<f64, N>,
) -> SVector<f64, N> {
    v.kinematics(eta).unwrap().try_inverse().unwrap() * eta_dot
}

/// The five methods one by one, as `FossenModel::pose_terms`' default calls them.
fn methods_one_by_one<V: FossenModel<N>, const N: usize>(
    v: &V,
    eta: &SVector<f64, N>,
    nu: &SVector<f64, N>,
    earth: &SVector<f64, N>,
) -> Result<PoseTerms<N>, CoreError> {
    Ok(PoseTerms {
        kinematics: v.kinematics(eta)?,
        kinematics_jacobian: v.kinematics_jacobian(eta, nu)?,
        restoring: v.restoring(eta),
        restoring_jacobian: v.restoring_jacobian(eta),
        kinematics_transpose_jacobian: v.kinematics_transpose_jacobian(eta, earth)?,
    })
}

/// The currents a plant's Jacobian meets: none, body-frame, earth-fixed (sheared).
fn currents<const N: usize>() -> [OceanCurrent<N>; 3] {
    [
        OceanCurrent::None,
        OceanCurrent::Constant(SVector::from_fn(|i, _| 0.05 * (i as f64 + 1.0))),
        OceanCurrent::EarthFixed(EarthCurrent {
            velocity: Vector3::new(0.2, -0.1, 0.03),
            shear: Vector3::new(0.01, 0.0, -0.002),
            amplitude: Vector3::new(0.0, 0.05, 0.0),
            omega: Vector3::new(0.0, 0.1, 0.0),
            ..Default::default()
        }),
    ]
}

fn v5(a: [f64; 5]) -> Vector5<f64> {
    Vector5::from(a)
}
fn v6(a: [f64; 6]) -> Vector6<f64> {
    Vector6::from(a)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn five_dof_state_rates_are_the_generic_pair_to_the_bit(
        p in prop::array::uniform3(-50.0f64..50.0),
        th in -1.5f64..1.5,
        ps in -7.0f64..7.0,
        nu in prop::array::uniform5(-2.0f64..2.0),
        nc in prop::array::uniform5(-0.3f64..0.3),
        tau in prop::array::uniform5(-3e3f64..3e3),
    ) {
        let eta = Vector5::new(p[0], p[1], p[2], th, ps);
        for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
            let shared = rov.state_rates(&eta, &v5(nu), &v5(nc), &v5(tau)).unwrap();
            let generic = generic_pair(&rov, &eta, &v5(nu), &v5(nc), &v5(tau)).unwrap();
            prop_assert_eq!(shared, generic);
        }
    }

    #[test]
    fn six_dof_state_rates_are_the_generic_pair_to_the_bit(
        p in prop::array::uniform3(-50.0f64..50.0),
        att in (-3.0f64..3.0, -1.5f64..1.5, -7.0f64..7.0),
        nu in prop::array::uniform6(-2.0f64..2.0),
        nc in prop::array::uniform6(-0.3f64..0.3),
        tau in prop::array::uniform6(-100.0f64..100.0),
    ) {
        let rov = Rov6Dof::bluerov2_heavy();
        let eta = Vector6::new(p[0], p[1], p[2], att.0, att.1, att.2);
        let shared = rov.state_rates(&eta, &v6(nu), &v6(nc), &v6(tau)).unwrap();
        let generic = generic_pair(&rov, &eta, &v6(nu), &v6(nc), &v6(tau)).unwrap();
        prop_assert_eq!(shared, generic);
    }

    #[test]
    fn five_dof_pose_terms_are_the_methods_to_the_bit(
        p in prop::array::uniform3(-50.0f64..50.0),
        th in -1.5f64..1.5,
        ps in -7.0f64..7.0,
        nu in prop::array::uniform5(-2.0f64..2.0),
        c in prop::array::uniform3(-0.5f64..0.5),
    ) {
        let eta = Vector5::new(p[0], p[1], p[2], th, ps);
        let earth = v5([c[0], c[1], c[2], 0.0, 0.0]);
        for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
            let shared = rov.pose_terms(&eta, &v5(nu), Some(&earth)).unwrap();
            prop_assert_eq!(shared, methods_one_by_one(&rov, &eta, &v5(nu), &earth).unwrap());
            let without = rov.pose_terms(&eta, &v5(nu), None).unwrap();
            prop_assert_eq!(without.kinematics_transpose_jacobian, nalgebra::Matrix5::zeros());
            prop_assert_eq!(without.kinematics_jacobian, shared.kinematics_jacobian);
        }
    }

    #[test]
    fn six_dof_pose_derivatives_are_the_central_differences_and_pose_terms_the_methods(
        p in prop::array::uniform3(-50.0f64..50.0),
        att in (-3.0f64..3.0, -1.4f64..1.4, -7.0f64..7.0),
        nu in prop::array::uniform6(-2.0f64..2.0),
        v in prop::array::uniform6(-0.5f64..0.5),
    ) {
        let rov = Rov6Dof::bluerov2_heavy();
        let eta = Vector6::new(p[0], p[1], p[2], att.0, att.1, att.2);
        let (nu, v) = (v6(nu), v6(v));
        let dj = rov.kinematics_jacobian(&eta, &nu).unwrap();
        let djt = rov.kinematics_transpose_jacobian(&eta, &v).unwrap();
        let dg = rov.restoring_jacobian(&eta);
        // Independent truth: central differences of J nu, J^T v and g (step 1e-6; the
        // error is O(h^2) times the third derivative, which 1/cos^3(theta) scales).
        let tol = 1e-7 / att.1.cos().powi(3);
        for k in 0..6 {
            let mut e = Vector6::zeros();
            e[k] = 1e-6;
            let (up, down) = (eta + e, eta - e);
            let fd_j = (rov.kinematics(&up).unwrap() * nu - rov.kinematics(&down).unwrap() * nu) / 2e-6;
            let fd_jt = (rov.kinematics(&up).unwrap().transpose() * v
                - rov.kinematics(&down).unwrap().transpose() * v) / 2e-6;
            let fd_g = (rov.restoring(&up) - rov.restoring(&down)) / 2e-6;
            prop_assert!((dj.column(k) - fd_j).amax() < tol, "d(J nu)/d eta_{}", k);
            prop_assert!((djt.column(k) - fd_jt).amax() < tol, "d(J^T v)/d eta_{}", k);
            prop_assert!((dg.column(k) - fd_g).amax() < 1e-6 * dg.amax().max(1.0), "dg/d eta_{}", k);
        }
        prop_assert_eq!(rov.pose_terms(&eta, &nu, Some(&v)).unwrap(), methods_one_by_one(&rov, &eta, &nu, &v).unwrap());
    }

    #[test]
    fn the_plant_jacobian_carries_the_plant_derivative_to_the_bit(
        p in prop::array::uniform3(-50.0f64..50.0),
        att in (-3.0f64..3.0, -1.5f64..1.5, -7.0f64..7.0),
        nu in prop::array::uniform6(-2.0f64..2.0),
        tau in prop::array::uniform6(-300.0f64..300.0),
        t in 0.0f64..100.0,
    ) {
        let eta5 = Vector5::new(p[0], p[1], p[2], att.1, att.2);
        let x5 = VehiclePlant::<Rov5Dof, 5, 10>::join(&eta5, &Vector5::from_column_slice(&nu[..5]));
        let tau5 = Vector5::from_column_slice(&tau[..5]);
        for current in currents::<5>() {
            let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), current).unwrap();
            let lin = plant.jacobian(&x5, &tau5, t).unwrap();
            prop_assert_eq!(lin.value, plant.derivative(&x5, &tau5, t).unwrap());
        }
        let eta6 = Vector6::new(p[0], p[1], p[2], att.0, att.1, att.2);
        let x6 = VehiclePlant::<Rov6Dof, 6, 12>::join(&eta6, &v6(nu));
        for current in currents::<6>() {
            let plant = VehiclePlant::<_, 6, 12>::new(Rov6Dof::bluerov2_heavy(), current).unwrap();
            let lin = plant.jacobian(&x6, &v6(tau), t).unwrap();
            prop_assert_eq!(lin.value, plant.derivative(&x6, &v6(tau), t).unwrap());
        }
    }

    #[test]
    fn closed_form_body_velocity_inverts_the_kinematics(
        att in (-3.0f64..3.0, -1.5f64..1.5, -7.0f64..7.0),
        rate in prop::array::uniform6(-2.0f64..2.0),
    ) {
        let rov5 = Rov5Dof::paper();
        let eta5 = Vector5::new(1.0, -2.0, 3.0, att.1, att.2);
        let rate5 = Vector5::from_column_slice(&rate[..5]);
        let nu5 = rov5.body_velocity(&eta5, &rate5).unwrap();
        // Independent truth: J nu gives the rate back, and the LU inverse agrees. The
        // scale grows as 1/cos(theta) in yaw (up to ~14 at 1.5 rad).
        let tol = 1e-13 / att.1.cos();
        prop_assert!((rov5.pose_rate(&eta5, &nu5).unwrap() - rate5).amax() < tol);
        prop_assert!((lu_body_velocity(&rov5, &eta5, &rate5) - nu5).amax() < tol);

        let rov6 = Rov6Dof::bluerov2_heavy();
        let eta6 = Vector6::new(1.0, -2.0, 3.0, att.0, att.1, att.2);
        let nu6 = rov6.body_velocity(&eta6, &v6(rate)).unwrap();
        prop_assert!((rov6.pose_rate(&eta6, &nu6).unwrap() - v6(rate)).amax() < tol);
        prop_assert!((lu_body_velocity(&rov6, &eta6, &v6(rate)) - nu6).amax() < tol);
    }
}

#[test]
fn the_overrides_report_the_generic_errors() {
    let rov = Rov5Dof::paper();
    let z5 = Vector5::zeros();
    let vertical = v5([0.0, 0.0, 0.0, FRAC_PI_2, 0.0]);
    // Pitch at the Euler singularity: the generic pair's error, from both methods.
    let generic = generic_pair(&rov, &vertical, &z5, &z5, &z5).unwrap_err();
    assert!(matches!(generic, CoreError::OutOfDomain { .. }));
    assert_eq!(
        rov.state_rates(&vertical, &z5, &z5, &z5).unwrap_err(),
        generic
    );
    assert!(matches!(
        rov.body_velocity(&vertical, &z5),
        Err(CoreError::OutOfDomain { .. })
    ));
    // A non-finite input: the acceleration's check comes first, as in the generic pair.
    let nan = v5([0.0, f64::NAN, 0.0, FRAC_PI_2, 0.0]);
    let generic = generic_pair(&rov, &nan, &z5, &z5, &z5).unwrap_err();
    assert!(matches!(
        generic,
        CoreError::NonFinite {
            what: "pose eta",
            ..
        }
    ));
    // (Compared as text: the errors carry the NaN, which equals nothing.)
    assert_eq!(
        format!("{:?}", rov.state_rates(&nan, &z5, &z5, &z5).unwrap_err()),
        format!("{generic:?}")
    );
    let nan_tau = v5([0.0, 0.0, f64::INFINITY, 0.0, 0.0]);
    assert_eq!(
        rov.state_rates(&z5, &z5, &z5, &nan_tau).unwrap_err(),
        generic_pair(&rov, &z5, &z5, &z5, &nan_tau).unwrap_err()
    );
    assert!(matches!(
        rov.body_velocity(&z5, &nan),
        Err(CoreError::NonFinite { .. })
    ));

    let rov6 = Rov6Dof::bluerov2_heavy();
    let z6 = Vector6::zeros();
    let vertical6 = v6([0.0, 0.0, 0.0, 0.2, -FRAC_PI_2, 0.0]);
    assert_eq!(
        rov6.state_rates(&vertical6, &z6, &z6, &z6).unwrap_err(),
        generic_pair(&rov6, &vertical6, &z6, &z6, &z6).unwrap_err()
    );
    assert!(matches!(
        rov6.body_velocity(&vertical6, &z6),
        Err(CoreError::OutOfDomain { .. })
    ));
    assert!(matches!(
        rov6.body_velocity(&v6([0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0]), &z6),
        Err(CoreError::NonFinite { .. })
    ));
    // pose_terms: the methods' errors (the singular pitch, a non-finite yaw).
    let earth = v5([0.1, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        rov.pose_terms(&vertical, &z5, Some(&earth)).unwrap_err(),
        methods_one_by_one(&rov, &vertical, &z5, &earth).unwrap_err()
    );
    let nan_yaw = v5([0.0, 0.0, 0.0, 0.1, f64::NAN]);
    assert_eq!(
        format!("{:?}", rov.pose_terms(&nan_yaw, &z5, None).unwrap_err()),
        format!("{:?}", rov.kinematics(&nan_yaw).unwrap_err())
    );
    assert!(matches!(
        rov6.pose_terms(&vertical6, &z6, None),
        Err(CoreError::OutOfDomain { .. })
    ));
}

/// A planar vehicle whose J(eta) loses its yaw row past 1 rad (a user's kinematics with a
/// singular pose): the default `body_velocity` refuses it instead of returning NaN.
struct Planar;

impl FossenModel<3> for Planar {
    fn dofs(&self) -> control_core::DofSet<3> {
        control_core::DofSet::SURFACE
    }
    fn mass(&self) -> &Matrix3<f64> {
        const I: Matrix3<f64> = Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        &I
    }
    fn mass_inverse(&self) -> &Matrix3<f64> {
        self.mass()
    }
    fn coriolis_rigid(&self, _nu: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::zeros()
    }
    fn coriolis_added(&self, _nu: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::zeros()
    }
    fn damping(&self, _nu: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::identity()
    }
    fn restoring(&self, _eta: &Vector3<f64>) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn kinematics(&self, eta: &Vector3<f64>) -> Result<Matrix3<f64>, CoreError> {
        let (s, c) = eta[2].sin_cos();
        let mut j = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        if eta[2] > 1.0 {
            j.row_mut(2).fill(0.0);
        }
        Ok(j)
    }
}

#[test]
fn the_default_body_velocity_inverts_by_lu_and_refuses_a_singular_j() {
    let eta = Vector3::new(0.0, 0.0, 0.5);
    let rate = Vector3::new(0.3, -0.2, 0.1);
    let nu = Planar.body_velocity(&eta, &rate).unwrap();
    assert_relative_eq!(Planar.pose_rate(&eta, &nu).unwrap(), rate, epsilon = 1e-15);
    // The default state_rates is the generic pair (nothing overridden).
    let tau = Vector3::new(1.0, 2.0, 3.0);
    assert_eq!(
        Planar
            .state_rates(&eta, &nu, &Vector3::zeros(), &tau)
            .unwrap(),
        generic_pair(&Planar, &eta, &nu, &Vector3::zeros(), &tau).unwrap()
    );
    assert_eq!(
        Planar.body_velocity(&Vector3::new(0.0, 0.0, 1.5), &rate),
        Err(CoreError::Singular {
            what: "kinematics J(eta)"
        })
    );
    assert!(matches!(
        Planar.body_velocity(&eta, &Vector3::new(f64::NAN, 0.0, 0.0)),
        Err(CoreError::NonFinite { .. })
    ));
}

/// The 5-DOF ROV seen through the trait's required methods only, so that every provided
/// method runs its default.
struct Defaults<'a>(&'a Rov5Dof);

impl FossenModel<5> for Defaults<'_> {
    fn dofs(&self) -> control_core::DofSet<5> {
        self.0.dofs()
    }
    fn mass(&self) -> &nalgebra::Matrix5<f64> {
        self.0.mass()
    }
    fn mass_inverse(&self) -> &nalgebra::Matrix5<f64> {
        self.0.mass_inverse()
    }
    fn coriolis_rigid(&self, nu: &Vector5<f64>) -> nalgebra::Matrix5<f64> {
        self.0.coriolis_rigid(nu)
    }
    fn coriolis_added(&self, nu_r: &Vector5<f64>) -> nalgebra::Matrix5<f64> {
        self.0.coriolis_added(nu_r)
    }
    fn damping(&self, nu_r: &Vector5<f64>) -> nalgebra::Matrix5<f64> {
        self.0.damping(nu_r)
    }
    fn restoring(&self, eta: &Vector5<f64>) -> Vector5<f64> {
        self.0.restoring(eta)
    }
    fn kinematics(&self, eta: &Vector5<f64>) -> Result<nalgebra::Matrix5<f64>, CoreError> {
        self.0.kinematics(eta)
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// The closed-form d(C_A(nu_r) nu_r)/dnu_r is the default's matrix bit for bit, and
    /// the derivative of C_A(v) v by central differences (independent truth; C_A(v) v is
    /// quadratic, so the differences are exact up to rounding).
    #[test]
    fn five_dof_added_coriolis_jacobian_is_the_default_to_the_bit(
        nu in prop::array::uniform5(-3.0f64..3.0),
    ) {
        let nu = v5(nu);
        for rov in [Rov5Dof::paper(), Rov5Dof::paper_com_shift()] {
            let closed = rov.coriolis_added_jacobian(&nu);
            prop_assert_eq!(closed, Defaults(&rov).coriolis_added_jacobian(&nu));
            let f = |v: &Vector5<f64>| rov.coriolis_added(v) * v;
            for j in 0..5 {
                let mut e = Vector5::zeros();
                e[j] = 1e-3;
                let fd = (f(&(nu + e)) - f(&(nu - e))) / 2e-3;
                let scale = rov.mass().amax();
                prop_assert!((closed.column(j) - fd).amax() < 1e-9 * scale, "column {}", j);
            }
        }
    }
}

//! Earth-fixed currents: the body feels them through its attitude; the plant's Jacobian
//! includes their dependence on the pose.

use approx::assert_relative_eq;
use control_core::{ContinuousJacobian, Dof, finite_difference_continuous};
use nalgebra::{SVector, Vector3, Vector5, Vector6};
use rov_model::{
    EarthCurrent, FossenModel, OceanCurrent, Rov5Dof, Rov6Dof, StateSize, VehiclePlant,
    VehicleState,
};
use std::f64::consts::FRAC_PI_2;

#[test]
fn a_northward_current_is_felt_from_port_when_the_vehicle_faces_east() {
    // Independent truth: facing east (psi = +90 deg in NED), a current towards north
    // comes from the vehicle's left, i.e. along -y of the body.
    let c = OceanCurrent::<5>::EarthFixed(EarthCurrent::uniform(Vector3::new(0.1, 0.0, 0.0)));
    let rov = Rov5Dof::paper();
    let eta = Vector5::new(3.0, -2.0, 5.0, 0.0, FRAC_PI_2);
    let nu_c = c.body_velocity(&rov, &eta, 12.0).unwrap();
    assert_relative_eq!(
        nu_c,
        Vector5::new(0.0, -0.1, 0.0, 0.0, 0.0),
        epsilon = 1e-15
    );
    // Facing north the same current is a head-on surge current.
    let eta = Vector5::new(3.0, -2.0, 5.0, 0.0, 0.0);
    assert_relative_eq!(
        c.body_velocity(&rov, &eta, 0.0).unwrap()[0],
        0.1,
        epsilon = 1e-15
    );
    assert!(c.depends_on_pose());
    assert!(!OceanCurrent::paper_eq42().depends_on_pose());
}

#[test]
fn an_earth_current_varies_with_depth_and_time_as_specified() {
    let e = EarthCurrent {
        velocity: Vector3::new(0.2, 0.0, 0.0),
        shear: Vector3::new(-0.01, 0.0, 0.0),
        amplitude: Vector3::new(0.0, 0.05, 0.0),
        omega: Vector3::new(0.0, 0.1, 0.0),
        phase: Vector3::zeros(),
    };
    let v = e.at(5.0, 10.0);
    assert_relative_eq!(v[0], 0.2 - 0.1, epsilon = 1e-15);
    assert_relative_eq!(v[1], 0.05 * (0.5f64).sin(), epsilon = 1e-15);
    // Pitched 6-DOF vehicle: nu_c = R^T v (nalgebra's zyx rotation as truth).
    let rov = Rov6Dof::bluerov2_heavy();
    let (phi, theta, psi) = (0.1, -0.2, 0.7);
    let eta = Vector6::new(0.0, 0.0, 10.0, phi, theta, psi);
    let c = OceanCurrent::<6>::EarthFixed(e);
    let nu_c = c.body_velocity(&rov, &eta, 5.0).unwrap();
    let r = nalgebra::Rotation3::from_euler_angles(phi, theta, psi);
    let truth = r.inverse() * v;
    for i in 0..3 {
        assert_relative_eq!(nu_c[i], truth[i], epsilon = 1e-12);
    }
    assert_eq!((nu_c[3], nu_c[4], nu_c[5]), (0.0, 0.0, 0.0));
}

#[test]
fn the_plant_jacobian_includes_the_earth_currents_pose_dependence() {
    let c = OceanCurrent::<5>::EarthFixed(EarthCurrent {
        velocity: Vector3::new(0.3, -0.2, 0.05),
        shear: Vector3::new(0.01, 0.02, 0.0),
        ..Default::default()
    });
    let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), c).unwrap();
    let x = VehicleState::new(
        Vector5::new(1.0, 2.0, 3.0, 0.1, 0.8),
        Vector5::new(0.4, -0.1, 0.05, 0.01, 0.02),
    )
    .to_vector();
    let tau = Vector5::new(500.0, -200.0, 100.0, 50.0, 30.0);
    let analytic = plant.jacobian(&x, &tau, 7.0).unwrap();
    let fd = finite_difference_continuous(&plant, &x, &tau, 7.0).unwrap();
    assert_relative_eq!(analytic.a, fd.a, epsilon = 1e-6, max_relative = 1e-5);
    assert_relative_eq!(analytic.b, fd.b, epsilon = 1e-9);
    // The current's yaw dependence really shows: d(u_dot)/d(psi) is not zero.
    assert!(analytic.a[(5, 4)].abs() > 1e-4);
}

#[test]
fn bad_earth_currents_are_errors() {
    let nan = EarthCurrent::uniform(Vector3::new(f64::NAN, 0.0, 0.0));
    assert!(
        VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::EarthFixed(nan)).is_err()
    );
    let shear = EarthCurrent {
        shear: Vector3::new(0.0, f64::INFINITY, 0.0),
        ..Default::default()
    };
    assert!(OceanCurrent::<5>::EarthFixed(shear).validate().is_err());
    // A vehicle without translations has nothing for an earth-fixed current to act on.
    let c = OceanCurrent::<2>::EarthFixed(EarthCurrent::uniform(Vector3::new(0.1, 0.0, 0.0)));
    let rotations = control_core::DofSet::new([Dof::Pitch, Dof::Yaw]).unwrap();
    assert!(matches!(
        c.validate_for(&rotations),
        Err(control_core::Error::DimensionMismatch {
            expected: 1,
            got: 0,
            ..
        })
    ));
    assert!(c.validate().is_ok());
}

/// A surface vessel (surge, sway, yaw): J is the planar rotation about z.
struct Vessel(nalgebra::Matrix3<f64>);

impl FossenModel<3> for Vessel {
    fn dofs(&self) -> control_core::DofSet<3> {
        control_core::DofSet::SURFACE
    }
    fn mass(&self) -> &nalgebra::Matrix3<f64> {
        &self.0
    }
    fn mass_inverse(&self) -> &nalgebra::Matrix3<f64> {
        &self.0
    }
    fn coriolis_rigid(&self, _nu: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::zeros()
    }
    fn coriolis_added(&self, _nu: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::zeros()
    }
    fn damping(&self, _nu: &Vector3<f64>) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::identity()
    }
    fn restoring(&self, _eta: &Vector3<f64>) -> Vector3<f64> {
        Vector3::zeros()
    }
    fn kinematics(
        &self,
        eta: &Vector3<f64>,
    ) -> Result<nalgebra::Matrix3<f64>, control_core::Error> {
        let (s, c) = eta[2].sin_cos();
        Ok(nalgebra::Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
    }
}

#[test]
fn a_surface_vessel_feels_the_horizontal_current_in_its_body_axes_and_no_yaw_rate() {
    let vessel = Vessel(nalgebra::Matrix3::identity());
    // 0.1 m/s north plus a vertical component (which a surface vessel does not have), and
    // a shear that must not read the heading as depth.
    let c = OceanCurrent::<3>::EarthFixed(EarthCurrent {
        velocity: Vector3::new(0.1, 0.0, 0.3),
        shear: Vector3::new(1.0, 0.0, 0.0),
        ..Default::default()
    });
    // Heading east (psi = pi/2): the northward current comes from the vessel's left, -v.
    let eta = Vector3::new(5.0, 2.0, std::f64::consts::FRAC_PI_2);
    let nu_c = c.body_velocity(&vessel, &eta, 0.0).unwrap();
    assert!((nu_c[0] - 0.0).abs() < 1e-12, "{nu_c}");
    assert!((nu_c[1] + 0.1).abs() < 1e-12, "{nu_c}");
    assert_eq!(nu_c[2], 0.0, "no yaw-rate current");
    // The speed is that of the horizontal current whatever the heading.
    for psi in [0.0, 0.7, 2.0, -2.5] {
        let nu_c = c
            .body_velocity(&vessel, &Vector3::new(0.0, 0.0, psi), 0.0)
            .unwrap();
        assert!((nu_c[0].hypot(nu_c[1]) - 0.1).abs() < 1e-12);
    }
}

fn round_trip<const N: usize, const NX: usize>(x: SVector<f64, NX>)
where
    nalgebra::Const<N>: StateSize<NX>,
{
    let s = VehicleState::<N>::from_vector(&x);
    assert_eq!(s.to_vector::<NX>(), x);
    assert_eq!(s.eta[N - 1], x[N - 1]);
    assert_eq!(s.nu[0], x[N]);
}

proptest::proptest! {
    #[test]
    fn vehicle_state_splits_and_joins_without_loss(v in proptest::collection::vec(-1e6f64..1e6, 12)) {
        round_trip::<4, 8>(SVector::from_column_slice(&v[..8]));
        round_trip::<5, 10>(SVector::from_column_slice(&v[..10]));
        round_trip::<6, 12>(SVector::from_column_slice(&v[..12]));
    }
}

#[test]
fn the_disturbed_vehicles_jacobian_equals_finite_differences() {
    use rov_model::{CurrentStates, DisturbanceStates, DisturbedVehicle, Rov6Dof};
    let states = DisturbanceStates {
        current: CurrentStates::Full,
        force: true,
    };
    let model = DisturbedVehicle::<_, 5, 10, 18>::new(Rov5Dof::paper(), states).unwrap();
    let x = VehicleState::new(
        Vector5::new(1.0, 2.0, 3.0, 0.1, 0.8),
        Vector5::new(0.4, -0.1, 0.05, 0.01, 0.02),
    )
    .to_vector();
    let z = model.join(
        &x,
        &Vector3::new(0.2, -0.15, 0.03),
        &Vector5::new(40.0, -30.0, 20.0, 5.0, -3.0),
    );
    let tau = Vector5::new(500.0, -200.0, 100.0, 50.0, 30.0);
    let analytic = model.jacobian(&z, &tau, 3.0).unwrap();
    let fd = finite_difference_continuous(&model, &z, &tau, 3.0).unwrap();
    assert_relative_eq!(analytic.a, fd.a, epsilon = 1e-6, max_relative = 1e-5);
    assert_relative_eq!(analytic.b, fd.b, epsilon = 1e-9);
    // The current acts on the sway rate, the force on every rate.
    assert!(analytic.a[(6, 11)].abs() > 1e-3);
    assert!(analytic.a[(5, 13)] > 0.0);
    // The 6-DOF vehicle with a horizontal current only.
    let rov6 = Rov6Dof::bluerov2_heavy();
    let states = DisturbanceStates {
        current: CurrentStates::Horizontal,
        force: false,
    };
    let model = DisturbedVehicle::<_, 6, 12, 14>::new(rov6, states).unwrap();
    let z = SVector::<f64, 14>::from_fn(|i, _| 0.03 * (i as f64 + 1.0));
    let tau = SVector::<f64, 6>::from_fn(|i, _| 10.0 - i as f64);
    let analytic = model.jacobian(&z, &tau, 0.0).unwrap();
    let fd = finite_difference_continuous(&model, &z, &tau, 0.0).unwrap();
    assert_relative_eq!(analytic.a, fd.a, epsilon = 1e-6, max_relative = 1e-5);
}

#[test]
fn a_disturbed_vehicle_of_the_wrong_size_is_refused() {
    use rov_model::{DisturbanceStates, DisturbedVehicle};
    let states = DisturbanceStates::current_and_force();
    let err = DisturbedVehicle::<_, 5, 10, 18>::new(Rov5Dof::paper(), states).unwrap_err();
    assert!(
        matches!(
            err,
            rov_model::Error::AugmentedDimension {
                nz: 18,
                expected: 17,
                current: 2,
                force: 5
            }
        ),
        "{err}"
    );
    assert!(DisturbedVehicle::<_, 5, 11, 18>::new(Rov5Dof::paper(), states).is_err());
}

/// Central differences of `body_velocity` in each pose component (the independent truth
/// for the closed form).
fn fd_current_jacobian<V: FossenModel<N>, const N: usize>(
    c: &OceanCurrent<N>,
    vehicle: &V,
    eta: &SVector<f64, N>,
    t: f64,
) -> nalgebra::SMatrix<f64, N, N> {
    nalgebra::SMatrix::from_fn(|i, k| {
        let mut e = SVector::<f64, N>::zeros();
        e[k] = 1e-6;
        let up = c.body_velocity(vehicle, &(eta + e), t).unwrap();
        let down = c.body_velocity(vehicle, &(eta - e), t).unwrap();
        (up[i] - down[i]) / 2e-6
    })
}

proptest::proptest! {
    #[test]
    fn the_current_jacobian_is_the_derivative_of_the_body_current(
        v in proptest::array::uniform3(-0.5f64..0.5),
        shear in proptest::array::uniform3(-0.05f64..0.05),
        amp in 0.0f64..0.2,
        pose in proptest::array::uniform6(-1.2f64..1.2),
        t in 0.0f64..100.0,
    ) {
        let c = EarthCurrent {
            velocity: Vector3::from(v),
            shear: Vector3::from(shear),
            amplitude: Vector3::new(amp, 0.0, 0.5 * amp),
            omega: Vector3::new(0.1, 0.0, 0.3),
            ..Default::default()
        };
        // The paper's 5-DOF ROV (no roll), the 6-DOF BlueROV2 Heavy, a surface vessel.
        let c5 = OceanCurrent::<5>::EarthFixed(c);
        let eta5 = Vector5::new(pose[0], pose[1], 3.0 * pose[2], pose[3], 2.0 * pose[4]);
        let rov5 = Rov5Dof::paper();
        let d5 = c5.body_velocity_jacobian(&rov5, &eta5, t).unwrap();
        assert_relative_eq!(d5, fd_current_jacobian(&c5, &rov5, &eta5, t), epsilon = 1e-8);
        let c6 = OceanCurrent::<6>::EarthFixed(c);
        let eta6 = Vector6::new(pose[0], pose[1], 3.0 * pose[2], pose[5], pose[3], 2.0 * pose[4]);
        let rov6 = Rov6Dof::bluerov2_heavy();
        let d6 = c6.body_velocity_jacobian(&rov6, &eta6, t).unwrap();
        assert_relative_eq!(d6, fd_current_jacobian(&c6, &rov6, &eta6, t), epsilon = 1e-8);
        // The vessel's kinematics Jacobian is the trait's default (finite differences).
        let c3 = OceanCurrent::<3>::EarthFixed(c);
        let eta3 = Vector3::new(pose[0], pose[1], 2.0 * pose[4]);
        let vessel = Vessel(nalgebra::Matrix3::identity());
        let d3 = c3.body_velocity_jacobian(&vessel, &eta3, t).unwrap();
        assert_relative_eq!(d3, fd_current_jacobian(&c3, &vessel, &eta3, t), epsilon = 1e-7);
    }
}

#[test]
fn a_body_frame_current_has_no_pose_derivative() {
    let c = OceanCurrent::<5>::Constant(Vector5::new(0.1, 0.05, 0.0, 0.0, 0.0));
    let d = c
        .body_velocity_jacobian(
            &Rov5Dof::paper(),
            &Vector5::new(0.0, 0.0, 1.0, 0.2, 0.5),
            0.0,
        )
        .unwrap();
    assert_eq!(d, nalgebra::Matrix5::zeros());
    // At the pitch singularity an earth-fixed current's derivative is the kinematics' error.
    let earth = OceanCurrent::<5>::EarthFixed(EarthCurrent::uniform(Vector3::new(0.1, 0.0, 0.0)));
    let singular = Vector5::new(0.0, 0.0, 0.0, FRAC_PI_2, 0.0);
    assert!(
        earth
            .body_velocity_jacobian(&Rov5Dof::paper(), &singular, 0.0)
            .is_err()
    );
}

proptest::proptest! {
    #[test]
    fn the_transposed_kinematics_jacobian_is_the_derivative_of_j_transpose_v(
        pose in proptest::array::uniform5(-1.4f64..1.4),
        v in proptest::array::uniform5(-2.0f64..2.0),
    ) {
        // The 5-DOF ROV's closed form (every row, the rates' included) against central
        // differences of J(eta)^T v.
        let rov = Rov5Dof::paper();
        let (eta, v) = (Vector5::from(pose), Vector5::from(v));
        let d = rov.kinematics_transpose_jacobian(&eta, &v).unwrap();
        let fd = nalgebra::Matrix5::from_fn(|i, k| {
            let mut e = Vector5::zeros();
            e[k] = 1e-6;
            let up = rov.kinematics(&(eta + e)).unwrap().transpose() * v;
            let down = rov.kinematics(&(eta - e)).unwrap().transpose() * v;
            (up[i] - down[i]) / 2e-6
        });
        assert_relative_eq!(d, fd, epsilon = 1e-6, max_relative = 1e-6);
    }
}

//! The published vehicle dual loop: design wiring, settings, missions, paths, actuators,
//! training data, vehicle files.

use approx::assert_relative_eq;
use control_core::Error as CoreError;
use dual_loop::training::{DaggerSettings, fit_outer_dnn, generate_dataset};
use dual_loop::{
    DualLoopDesign, DualLoopSettings, Error, Helix, HelixSampler, Mission, Outer, Path,
    PathMission, ThrusterActuator, Waypoints,
};
use mpc_core::TerminalLevel;
use nalgebra::{Matrix3, SVector, Vector3, Vector5};
use rov_alloc::{Dof, PseudoInverse, Saturation, Thruster, ThrusterLayout};
use rov_model::{FossenModel, OceanCurrent, Rov5Dof};

fn paper() -> DualLoopDesign<Rov5Dof, 5, 10, 6> {
    DualLoopDesign::new(
        Rov5Dof::paper(),
        ThrusterLayout::paper(),
        DualLoopSettings::paper(),
    )
    .unwrap()
}

fn eq40(samples: usize) -> PathMission<Rov5Dof, Helix, 5> {
    PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
        .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
        .sample_time(0.5)
        .samples(samples)
        .build()
        .unwrap()
}

#[test]
fn the_inner_nmpc_uses_the_weights_its_terminal_set_was_made_for() {
    let mut s = DualLoopSettings::<5>::paper();
    s.velocity_weight = Vector5::new(100.0, 200.0, 300.0, 400.0, 500.0);
    let d = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), s).unwrap();
    let inner = d.inner_nmpc().unwrap();
    let nmpc = inner.nmpc().settings();
    assert_eq!(nmpc.q, d.terminal().q);
    assert_eq!(nmpc.r, d.terminal().r);
    assert_eq!(nmpc.p, d.terminal().p);
    assert_eq!(d.terminal().q[(3, 3)], 400.0);
    // The terminal constraint is the verified level of that same set.
    let tc = inner.nmpc().constraints().terminal.as_ref().unwrap();
    assert_eq!(tc.alpha, d.terminal().alpha_verified);
    assert_eq!(tc.p, d.terminal().p);
    // Eq. 32 holds for the P that travels with Q and R (residual of the solved equation).
    let t = d.terminal();
    let ak = t.a + t.b * t.k;
    let res = ak.transpose() * t.p * ak - t.p + t.q_star * t.eps;
    assert!(res.norm() < 1e-8 * t.p.norm(), "residual {}", res.norm());
}

#[test]
fn changing_settings_resynthesises_only_what_depends_on_them() {
    let d = paper();
    let mut s = d.settings().clone();
    s.sigma = 0.02;
    let d2 = d.with_settings(s.clone()).unwrap();
    assert_eq!(d2.terminal(), d.terminal());
    assert_eq!(d2.settings().sigma, 0.02);
    s.force_weight = Vector5::repeat(0.1);
    let d3 = d.with_settings(s).unwrap();
    assert_ne!(d3.terminal().p, d.terminal().p);
    assert_eq!(d3.terminal().r, nalgebra::Matrix5::identity() * 0.1);
    // A terminal constraint at the polytope level, or none.
    let mut s = d.settings().clone();
    s.terminal_constraint = Some(TerminalLevel::Polytope);
    let inner = d.with_settings(s.clone()).unwrap().inner_nmpc().unwrap();
    assert_eq!(
        inner.nmpc().constraints().terminal.as_ref().unwrap().alpha,
        d.terminal().alpha_polytope
    );
    s.terminal_constraint = None;
    assert!(
        d.with_settings(s)
            .unwrap()
            .inner_nmpc()
            .unwrap()
            .nmpc()
            .constraints()
            .terminal
            .is_none()
    );
}

#[test]
fn bad_settings_name_their_field() {
    type Edit = Box<dyn Fn(&mut DualLoopSettings<5>)>;
    let cases: Vec<(&str, Edit)> = vec![
        ("sample_time", Box::new(|s| s.sample_time = 0.0)),
        ("sample_time", Box::new(|s| s.sample_time = f64::NAN)),
        ("outer_horizon", Box::new(|s| s.outer_horizon = 0)),
        ("inner_horizon", Box::new(|s| s.inner_horizon = usize::MAX)),
        (
            "inner_step_tolerance",
            Box::new(|s| s.inner_step_tolerance = 0.0),
        ),
        (
            "inner_step_tolerance",
            Box::new(|s| s.inner_step_tolerance = f64::NAN),
        ),
        (
            "inner_step_tolerance",
            Box::new(|s| s.inner_step_tolerance = 1.0),
        ),
        (
            "terminal_directions",
            Box::new(|s| s.terminal_directions = 1_000_000_000),
        ),
        ("pose_weight", Box::new(|s| s.pose_weight[2] = -1.0)),
        (
            "increment_weight",
            Box::new(|s| s.increment_weight[0] = 0.0),
        ),
        (
            "increment_limit",
            Box::new(|s| s.increment_limit[4] = f64::INFINITY),
        ),
        (
            "velocity_limit",
            Box::new(|s| s.velocity_limit[1] = f64::NAN),
        ),
        ("velocity_weight", Box::new(|s| s.velocity_weight[3] = 0.0)),
        ("force_weight", Box::new(|s| s.force_weight[0] = -0.01)),
        ("sigma", Box::new(|s| s.sigma = -0.1)),
        // Plausibility bounds: finite but meaningless values (runs with them used to exit
        // 0 metres off the path, one solve in 40 samples).
        ("sigma", Box::new(|s| s.sigma = 1e308)),
        ("velocity_limit", Box::new(|s| s.velocity_limit[0] = 1e308)),
        (
            "increment_limit",
            Box::new(|s| s.increment_limit[2] = 1e-300),
        ),
        ("force_weight", Box::new(|s| s.force_weight[1] = 1e-30)),
        ("pose_weight", Box::new(|s| s.pose_weight[0] = 1e30)),
        ("sample_time", Box::new(|s| s.sample_time = 1e-9)),
    ];
    for (field, edit) in cases {
        let mut s = DualLoopSettings::<5>::paper();
        edit(&mut s);
        match DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), s) {
            Err(Error::InvalidSetting { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    let mut s = DualLoopSettings::<5>::paper();
    s.events.max_inter_event = Some(0);
    assert!(matches!(s.validate(), Err(Error::Trigger(_))));
}

/// A 3-DOF vehicle whose DOFs are declared by the test.
#[derive(Debug, Clone)]
struct Planar(Matrix3<f64>, control_core::DofSet<3>);

impl FossenModel<3> for Planar {
    fn dofs(&self) -> control_core::DofSet<3> {
        self.1
    }
    fn mass(&self) -> &Matrix3<f64> {
        &self.0
    }
    fn mass_inverse(&self) -> &Matrix3<f64> {
        &self.0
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
    fn kinematics(&self, _eta: &Vector3<f64>) -> Result<Matrix3<f64>, CoreError> {
        Ok(Matrix3::identity())
    }
}

fn planar_layout(dofs: [Dof; 3]) -> ThrusterLayout<3, 3> {
    let t = |y: f64, d: Vector3<f64>| Thruster::symmetric(Vector3::new(0.0, y, 0.0), d, 10.0);
    ThrusterLayout::from_geometry(
        &[
            t(0.2, Vector3::x()),
            t(-0.2, Vector3::x()),
            t(0.3, Vector3::y()),
        ],
        dofs,
    )
    .unwrap()
}

#[test]
fn a_vehicle_without_translations_or_with_another_layouts_dofs_is_refused() {
    use control_core::DofSet;
    let spinner = DofSet::new([Dof::Roll, Dof::Pitch, Dof::Yaw]).unwrap();
    let err = DualLoopDesign::new(
        Planar(Matrix3::identity(), spinner),
        planar_layout([Dof::Surge, Dof::Sway, Dof::Yaw]),
        DualLoopSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&err, Error::Dofs(m) if m.contains("no translation")),
        "{err}"
    );
    // The vessel is (surge, sway, yaw) but the layout's tau is (surge, sway, heave).
    let t = |y: f64, d: Vector3<f64>| Thruster::symmetric(Vector3::new(0.0, y, 0.0), d, 10.0);
    let heave = ThrusterLayout::from_geometry(
        &[
            t(0.2, Vector3::x()),
            t(-0.2, Vector3::y()),
            t(0.0, Vector3::z()),
        ],
        [Dof::Surge, Dof::Sway, Dof::Heave],
    )
    .unwrap();
    let err = DualLoopDesign::new(
        Planar(Matrix3::identity(), DofSet::SURFACE),
        heave,
        DualLoopSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(&err, Error::Dofs(m) if m.contains("layout")),
        "{err}"
    );
}

#[test]
fn every_sample_solves_without_the_trigger_and_fewer_with_it() {
    let d = paper();
    let m = eq40(60);
    let every = d.run(&m, &mut d.nmpc_loop(Outer::Lmpc).unwrap()).unwrap();
    assert_eq!(every.solves, 60);
    let mut s = d.settings().clone();
    s.sigma = 0.05;
    let lazy = d.with_settings(s).unwrap();
    // Started on the path (no transient), the trigger lets most samples hold.
    let mut on_path = m.clone();
    on_path.start = Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0);
    let triggered = lazy
        .run(&on_path, &mut lazy.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    assert!(
        triggered.solves < 60 && triggered.solves > 0,
        "{}",
        triggered.solves
    );
    // The error series covers every recorded state, and the windowed statistics agree with
    // a direct computation.
    assert_eq!(every.position_error.len(), 61);
    let w = every.stats(10.0, 20.0).unwrap();
    let direct: Vec<f64> = (20..40).map(|k| every.position_error[k]).collect();
    assert_relative_eq!(w.avg, direct.iter().sum::<f64>() / 20.0, epsilon = 1e-15);
    assert_eq!(w.count, 20);
}

#[test]
fn the_thrusters_in_front_of_the_plant_report_typed_errors() {
    use dual_loop::Actuator;
    let mut a = ThrusterActuator::new(PseudoInverse::new(
        ThrusterLayout::paper(),
        Saturation::Clip,
    ));
    let mut ch = [0.0; 6];
    let err = a
        .actuate(&Vector5::new(f64::NAN, 0.0, 0.0, 0.0, 0.0), &mut ch)
        .unwrap_err();
    assert!(
        matches!(err, rov_alloc::Error::Core(CoreError::NonFinite { .. })),
        "{err}"
    );
    // A feasible wrench is realised exactly, and the channels are the thruster forces.
    let tau = Vector5::new(1000.0, -500.0, 300.0, 100.0, -200.0);
    let realised = a.actuate(&tau, &mut ch).unwrap();
    assert_relative_eq!(realised, tau, epsilon = 1e-8);
    assert_relative_eq!(
        ThrusterLayout::paper().wrench(&SVector::from_column_slice(&ch)),
        tau,
        epsilon = 1e-8
    );
}

#[test]
fn waypoints_move_at_the_given_speed_with_blended_corners() {
    let w = Waypoints::new(
        vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 5.0, 1.0]],
        0.5,
        4.0,
    )
    .unwrap();
    assert_relative_eq!(w.duration(), 20.0 + 26f64.sqrt() / 0.5, epsilon = 1e-12);
    // Mid-leg: exactly on the polyline, at the speed along the leg.
    assert_relative_eq!(w.position(10.0)[0], 5.0, epsilon = 1e-12);
    let v = w.velocity(10.0);
    assert_relative_eq!(v[0], 0.5, epsilon = 1e-12);
    assert_relative_eq!(v[1], 0.0, epsilon = 1e-12);
    // The velocity is the derivative of the position everywhere, corners included.
    for k in 0..300 {
        let t = 0.1 * k as f64;
        let (a, b) = (w.position(t + 1e-5), w.position(t - 1e-5));
        let v = w.velocity(t);
        for c in 0..3 {
            assert_relative_eq!((a[c] - b[c]) / 2e-5, v[c], epsilon = 1e-4);
        }
    }
    // Continuous velocity at the corner (t = 20 s): no jump over a millisecond.
    let (a, b) = (w.velocity(19.9995), w.velocity(20.0005));
    assert!((a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3);
    // After the last point the path holds it.
    assert_eq!(w.velocity(1000.0), [0.0; 3]);
    assert_relative_eq!(w.position(1000.0)[1], 5.0, epsilon = 1e-12);
    // Bad paths are errors.
    assert!(matches!(
        Waypoints::new(vec![[0.0; 3]], 1.0, 0.0),
        Err(Error::Size { .. })
    ));
    assert!(Waypoints::new(vec![[0.0; 3], [0.0; 3]], 1.0, 0.0).is_err());
    assert!(Waypoints::new(vec![[0.0; 3], [1.0, 0.0, 0.0]], 0.0, 0.0).is_err());
    assert!(Waypoints::new(vec![[0.0; 3], [1.0, 0.0, f64::NAN]], 1.0, 0.0).is_err());
    assert!(Waypoints::new(vec![[0.0; 3], [1.0, 0.0, 0.0]], 1.0, -1.0).is_err());
}

#[test]
fn a_path_mission_faces_along_the_path_and_unwraps_its_yaw() {
    // A square flown twice: the tangent turns by 4 pi in total, without jumps.
    let sq = vec![
        [0.0, 0.0, 0.0],
        [4.0, 0.0, 0.0],
        [4.0, 4.0, 0.0],
        [0.0, 4.0, 0.0],
        [0.0, 0.0, 0.0],
    ];
    let mut pts = sq.clone();
    pts.extend_from_slice(&sq[1..]);
    let path = Waypoints::new(pts, 0.4, 3.0).unwrap();
    let m = PathMission::builder("square", Rov5Dof::paper(), path)
        .start(Vector5::zeros())
        .sample_time(0.5)
        .samples(160)
        .build()
        .unwrap();
    let mut prev = m.desired_pose(0)[4];
    for k in 1..160 {
        let psi = m.desired_pose(k)[4];
        assert!(
            (psi - prev).abs() < 1.0,
            "yaw jumps at {k}: {prev} -> {psi}"
        );
        prev = psi;
    }
    // Seven left turns of 90 degrees: 3.5 pi at the end, unwrapped.
    assert_relative_eq!(prev, 3.5 * std::f64::consts::PI, epsilon = 1e-6);
    // Along a leg the body velocity is pure surge at the path speed.
    let nu = m.desired_body_velocity(5);
    assert_relative_eq!(nu[0], 0.4, epsilon = 1e-9);
    assert_relative_eq!(nu[1], 0.0, epsilon = 1e-9);
}

#[test]
fn the_helix_sampler_is_seeded_and_stays_in_its_ranges() {
    let s = HelixSampler::default();
    let a = s.missions(&Rov5Dof::paper(), 8, 3);
    let b = s.missions(&Rov5Dof::paper(), 8, 3);
    assert_eq!(a, b);
    assert_ne!(a, s.missions(&Rov5Dof::paper(), 8, 4));
    for m in &a {
        let h = m.path;
        assert!((1.5..=4.0).contains(&h.ax) && (0.02..=0.06).contains(&h.wy));
        let p0 = h.position(0.0);
        assert!((m.start[0] - p0[0]).abs() <= 1.0 && (m.start[2] - p0[2]).abs() <= 0.5);
        assert!(m.start[4].abs() <= 0.8 && m.start[3].abs() <= 0.8 / 3.0);
        assert!(matches!(m.current, OceanCurrent::EarthFixed(_)));
        assert_eq!((m.sample_count(), m.sample_time()), (300, 0.5));
    }
}

#[test]
fn the_teacher_data_does_not_depend_on_the_thread_count() {
    let d = paper();
    let missions: Vec<_> = HelixSampler {
        samples: 12,
        ..Default::default()
    }
    .missions(d.vehicle(), 3, 9);
    let one = generate_dataset(&d, &missions, 1, None).unwrap();
    let three = generate_dataset(&d, &missions, 3, None).unwrap();
    assert_eq!(one, three);
    assert_eq!((one.input_dim, one.target_dim, one.len()), (20, 5, 36));
    let lim = d.settings().increment_limit;
    for row in one.targets.chunks(5) {
        for (v, l) in row.iter().zip(lim.iter()) {
            assert!(v.abs() <= l + 1e-6);
        }
    }
    // The student's output is clipped to the teacher's box.
    let fit = DaggerSettings {
        hidden_width: 8,
        hidden_layers: 2,
        init_seed: 1,
        train: Default::default(),
        ..Default::default()
    };
    let (mut mlp, _) = fit_outer_dnn(&one, &fit, &lim).unwrap();
    let mut out = [0.0; 5];
    mlp.forward(&[1e3; 20], &mut out).unwrap();
    for (v, l) in out.iter().zip(lim.iter()) {
        assert!(v.abs() <= *l + 1e-12);
    }
}

#[test]
fn the_shipped_vehicle_file_copy_is_the_preset() {
    // The package's copy of examples/vehicles/bluerov2_heavy.toml (rov-paper's tests check
    // that the copies equal the shipped files; this package must build from its tarball,
    // so it includes nothing outside itself).
    let copy = include_str!("data/bluerov2_heavy.toml");
    let f = dual_loop::config::VehicleFile::from_toml(copy).unwrap();
    assert_eq!(f.six_dof, Some(rov_model::Rov6DofParams::bluerov2_heavy()));
}

#[test]
fn a_measured_velocity_beyond_the_outer_limits_is_named_or_softened() {
    use control_core::Policy;
    let d = paper();
    let m = eq40(10);
    let mut r = d.reference();
    r.fill(&m, d.vehicle(), 0);
    // Yaw rate 0.35 rad/s: the limit is 0.2 and one increment sheds at most 0.1.
    let x = rov_model::VehicleState::new(m.desired_pose(0), Vector5::new(0.0, 0.0, 0.0, 0.0, 0.35))
        .to_vector();
    let err = d.outer_lmpc().unwrap().act(&x, &r).unwrap_err();
    match &err {
        Error::Infeasible {
            layer,
            constraint,
            violation,
            measured,
        } => {
            assert_eq!(*layer, "outer LMPC");
            assert_eq!(constraint, "velocity limit on yaw rate r");
            assert_eq!(*measured, Some(0.35));
            assert_eq!(violation.stage, 1);
            assert_eq!(violation.bound, Some(0.2));
            assert_relative_eq!(violation.value.unwrap(), 0.25, epsilon = 1e-6);
        }
        other => panic!("{other}"),
    }
    assert!(
        err.to_string()
            .contains("velocity limit on yaw rate r at stage 1: measured 0.35"),
        "{err}"
    );
    // With soft limits the outer loop plans back into the box as fast as it may.
    let mut s = d.settings().clone();
    s.velocity_limit_penalty = Some(1e4);
    let soft = d.with_settings(s).unwrap();
    let dnu = soft.outer_lmpc().unwrap().act(&x, &r).unwrap();
    assert_relative_eq!(dnu[4], -0.1, epsilon = 1e-5);
    let mut s = d.settings().clone();
    s.velocity_limit_penalty = Some(-1.0);
    assert!(matches!(
        d.with_settings(s),
        Err(Error::InvalidSetting {
            field: "velocity_limit_penalty",
            ..
        })
    ));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut s = d.settings().clone();
        s.teacher_velocity_limit_penalty = Some(bad);
        assert!(matches!(
            d.with_settings(s),
            Err(Error::InvalidSetting {
                field: "teacher_velocity_limit_penalty",
                ..
            })
        ));
    }
}

#[test]
fn a_label_outside_the_increment_box_is_refused_by_the_fit() {
    // A label no converged teacher solve gives (a QP stopped early once gave 1.5e9).
    let d = paper();
    let lim = d.settings().increment_limit;
    let inputs: Vec<f64> = (0..40).map(|i| (i as f64 * 0.37).sin()).collect();
    let mut targets: Vec<f64> = (0..10)
        .map(|i| 0.5 * lim[i % 5] * (i as f64).cos())
        .collect();
    let ok = nn_infer::train::Dataset::new(inputs.clone(), targets.clone(), 20, 5).unwrap();
    let fit = DaggerSettings {
        hidden_width: 4,
        hidden_layers: 1,
        train: nn_infer::train::TrainSettings {
            epochs: 2,
            ..DaggerSettings::default().train
        },
        ..Default::default()
    };
    assert!(fit_outer_dnn(&ok, &fit, &lim).is_ok());
    targets[7] = 1.5e9;
    let bad = nn_infer::train::Dataset::new(inputs, targets, 20, 5).unwrap();
    match fit_outer_dnn(&bad, &fit, &lim) {
        Err(Error::LabelOutsideLimits {
            row: 1,
            dof: 2,
            value,
            limit,
        }) => {
            assert_eq!(value, 1.5e9);
            assert_eq!(limit, lim[2]);
        }
        other => panic!("expected LabelOutsideLimits, got {other:?}"),
    }
}

#[test]
fn the_file_form_of_the_settings_round_trips_and_builds_the_same_design() {
    use dual_loop::config::{ControllerSettings, VehicleFile};
    let paper_settings = DualLoopSettings::<5>::paper();
    assert_eq!(
        ControllerSettings::from(&paper_settings)
            .check::<5>()
            .unwrap(),
        paper_settings
    );
    assert_eq!(
        ControllerSettings::default(),
        ControllerSettings::from(&paper_settings)
    );
    let mut s = DualLoopSettings::<6> {
        sigma: 0.003,
        ..Default::default()
    };
    s.pose_weight[5] = 4.0;
    assert_eq!(ControllerSettings::from(&s).check::<6>().unwrap(), s);
    // The inner NMPC's mode too, and its file key.
    s.inner_mode = mpc_core::SqpMode::RealTimeIteration;
    let file_form = ControllerSettings::from(&s);
    assert!(file_form.inner.real_time_iteration);
    assert_eq!(file_form.check::<6>().unwrap(), s);
    let toml = include_str!("data/paper_rov.toml")
        .replace("real_time_iteration = false", "real_time_iteration = true");
    let rti = VehicleFile::from_toml(&toml).unwrap();
    assert_eq!(
        rti.controller.check::<5>().unwrap().inner_mode,
        mpc_core::SqpMode::RealTimeIteration
    );
    // The shipped paper file is the paper's design.
    let file = VehicleFile::from_toml(include_str!("data/paper_rov.toml")).unwrap();
    let from_file = file.five_dof_design::<6>().unwrap();
    assert_eq!(from_file.terminal(), paper().terminal());
    // A file of another thruster count is a typed, named error.
    assert!(matches!(file.five_dof_design::<5>(), Err(Error::Config(_))));
}

#[test]
fn the_inner_nmpc_holds_its_dtau_decision_on_a_fresh_feed_forward() {
    use control_core::{Policy, Predictive};
    let d = paper();
    let mut inner = d.inner_nmpc().unwrap();
    let x = rov_model::VehicleState::new(
        Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0),
        Vector5::new(0.1, 0.0, 0.0, 0.0, 0.0),
    )
    .to_vector();
    assert!(
        inner.decision_output(&x, &Vector5::zeros(), 0).is_none(),
        "no solve yet"
    );
    let nu_d = Vector5::new(0.12, 0.01, 0.0, 0.0, -0.02);
    let tau = inner.act(&x, &nu_d).unwrap();
    // At the solve instant the decision output is the applied force.
    approx::assert_relative_eq!(
        inner.decision_output(&x, &nu_d, 0).unwrap().unwrap(),
        tau,
        epsilon = 1e-9
    );
    // Later, with a new nu_d: tau_ff(new nu_d) + the same dtau*_0 (independent truth: the
    // vehicle's feed-forward at the new desired velocity).
    let nu_d2 = Vector5::new(0.15, 0.0, 0.01, 0.0, -0.03);
    let eta = Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0);
    let v = d.vehicle();
    let dtau = tau - v.feed_forward(&eta, &nu_d, &Vector5::zeros());
    let expected = v.feed_forward(&eta, &nu_d2, &Vector5::zeros()) + dtau;
    approx::assert_relative_eq!(
        inner.decision_output(&x, &nu_d2, 0).unwrap().unwrap(),
        expected,
        epsilon = 1e-9
    );
    assert!(inner.separates_decision());
    // The design's trigger accepts the decision hold and closes the loop with it.
    let mut s = d.settings().clone();
    s.events.hold = event_trigger::HoldPolicy::HoldDecision;
    let dd = d.with_settings(s).unwrap();
    let mut on_path = eq40(60);
    on_path.start = Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0);
    let r = dd
        .run(&on_path, &mut dd.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    assert!(r.trace.failures.is_empty());
    assert!(r.solves < 60, "{}", r.solves);
    assert!(r.stats_from(10.0).unwrap().max < 0.05);
}

#[test]
fn a_mission_can_ask_for_its_disturbance_per_substep() {
    use dual_loop::Disturbance;
    /// The eq. 40 mission with a disturbance drawn at every plant sub-step.
    struct Fine(PathMission<Rov5Dof, Helix, 5>);
    impl Mission<5> for Fine {
        type Vehicle = Rov5Dof;
        fn name(&self) -> &str {
            self.0.name()
        }
        fn plant_vehicle(&self) -> Rov5Dof {
            self.0.plant_vehicle()
        }
        fn plant_current(&self) -> OceanCurrent<5> {
            self.0.plant_current()
        }
        fn start_pose(&self) -> SVector<f64, 5> {
            self.0.start_pose()
        }
        fn sample_time(&self) -> f64 {
            self.0.sample_time()
        }
        fn sample_count(&self) -> usize {
            self.0.sample_count()
        }
        fn desired_pose(&self, k: usize) -> SVector<f64, 5> {
            self.0.desired_pose(k)
        }
        fn desired_body_velocity(&self, k: usize) -> SVector<f64, 5> {
            self.0.desired_body_velocity(k)
        }
        fn disturbance_per_substep(&self) -> bool {
            true
        }
    }
    /// Counts its draws.
    struct Counting(usize);
    impl Disturbance<5> for Counting {
        fn at(&mut self, _k: usize, _t: f64) -> SVector<f64, 5> {
            self.0 += 1;
            SVector::zeros()
        }
    }
    let d = paper();
    let mut count = Counting(0);
    let m = Fine(eq40(4));
    d.simulation(&m, &mut d.nmpc_loop(Outer::Lmpc).unwrap())
        .unwrap()
        .samples(4)
        .disturbance(&mut count)
        .run()
        .unwrap();
    assert_eq!(count.0, 4 * 10, "ten sub-steps per sample");
    let mut count = Counting(0);
    d.simulation(&eq40(4), &mut d.nmpc_loop(Outer::Lmpc).unwrap())
        .unwrap()
        .samples(4)
        .disturbance(&mut count)
        .run()
        .unwrap();
    assert_eq!(count.0, 4);
}

#[cfg(unix)]
#[test]
fn vehicle_and_settings_paths_that_would_block_never_end_or_are_huge_are_refused() {
    use dual_loop::config::{ConfigError, MAX_FILE_BYTES, VehicleFile, load_toml};
    let dir = std::env::temp_dir().join(format!("dual-loop-paths-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("vehicle.toml");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    let mut paths = vec![(std::path::PathBuf::from("/dev/zero"), "a character device")];
    if made {
        paths.push((fifo.clone(), "a FIFO"));
    }
    for (p, kind) in &paths {
        for e in [
            VehicleFile::load(p).unwrap_err(),
            load_toml::<dual_loop::config::ControllerSettings>(p).unwrap_err(),
        ] {
            assert!(matches!(e, ConfigError::Io { .. }), "{e}");
            assert!(e.to_string().contains(kind), "{e}");
        }
    }
    // A file one byte over the limit: refused from its size, not parsed.
    let big = dir.join("big.toml");
    let mut text = String::from("# padding\n");
    while text.len() as u64 <= MAX_FILE_BYTES {
        text.push_str("# ................................................................\n");
    }
    std::fs::write(&big, &text).unwrap();
    let e = VehicleFile::load(&big).unwrap_err().to_string();
    assert!(e.contains("larger than the limit of 1048576 bytes"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_exports_as_csv_that_reads_back_to_the_same_numbers() {
    let d = paper();
    let m = eq40(12);
    let run = d.run(&m, &mut d.enmpc_loop(Outer::Lmpc).unwrap()).unwrap();
    let csv = run.to_csv().unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    // t, 10 states, 3 desired, 5 + 5 forces, 2 errors, 2 flags.
    assert_eq!(header.len(), 1 + 10 + 3 + 10 + 2 + 2);
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 12);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0], run.trace.t[k]);
        assert_eq!(&r[1..11], run.trace.x[k].as_slice());
        assert_eq!(&r[11..14], &run.desired[k]);
        assert_eq!(&r[14..19], run.trace.commanded[k].as_slice());
        assert_eq!(&r[19..24], run.trace.realised[k].as_slice());
        assert_eq!(r[24], run.position_error[k]);
        assert_eq!(r[25], run.heading_error[k]);
        assert_eq!(r[26] == 1.0, run.trace.steps[k].solved);
        assert_eq!(r[27] == 1.0, run.trace.steps[k].failed);
    }
}

/// The builder names every setting: the same mission as the positional constructor, the
/// start defaulting to the path's first pose, and each missing or invalid setting refused
/// by its name.
#[test]
fn the_path_mission_builder_names_and_checks_its_settings() {
    let helix = Helix::eq40();
    let start = Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0);
    let built = PathMission::builder("eq40", Rov5Dof::paper(), helix)
        .start(start)
        .current(OceanCurrent::paper_eq42())
        .sample_time(0.5)
        .samples(40)
        .build()
        .unwrap();
    #[allow(deprecated)] // the old signature, kept for a release: the same mission
    let positional = PathMission::new(
        "eq40",
        Rov5Dof::paper(),
        helix,
        start,
        OceanCurrent::paper_eq42(),
        0.5,
        40,
    );
    assert_eq!(built, positional);
    // No start: at rest on the path's first pose.
    let on_path = PathMission::builder("eq40", Rov5Dof::paper(), helix)
        .sample_time(0.5)
        .samples(40)
        .build()
        .unwrap();
    assert_eq!(on_path.start_pose(), on_path.desired_pose(0));
    // A constant heading is honoured.
    let fixed = PathMission::builder("eq40", Rov5Dof::paper(), helix)
        .heading(dual_loop::Heading::Constant(0.3))
        .sample_time(0.5)
        .samples(40)
        .build()
        .unwrap();
    assert_eq!(fixed.desired_pose(17)[4], 0.3);
    let field = |r: Result<PathMission<Rov5Dof, Helix, 5>, Error>| match r {
        Err(Error::InvalidSetting { field, .. }) => field,
        other => panic!("expected InvalidSetting, got {:?}", other.map(|m| m.name)),
    };
    let b = || PathMission::builder("eq40", Rov5Dof::paper(), helix);
    assert_eq!(field(b().samples(40).build()), "sample_time");
    assert_eq!(field(b().sample_time(0.5).build()), "samples");
    assert_eq!(
        field(b().sample_time(-0.5).samples(40).build()),
        "sample_time"
    );
    assert_eq!(
        field(b().sample_time(f64::NAN).samples(40).build()),
        "sample_time"
    );
    assert_eq!(field(b().sample_time(0.5).samples(0).build()), "samples");
    let nan_start = Vector5::new(0.0, f64::NAN, 0.0, 0.0, 0.0);
    assert_eq!(
        field(b().start(nan_start).sample_time(0.5).samples(40).build()),
        "start"
    );
}

/// A trace exports as CSV through the csv crate and reads back (with the csv crate's
/// reader) to the same numbers, every sample and field.
#[test]
fn a_trace_exports_as_csv_that_reads_back_to_the_same_numbers() {
    let d = paper();
    let m = eq40(8);
    let run = d.run(&m, &mut d.enmpc_loop(Outer::Lmpc).unwrap()).unwrap();
    let trace = &run.trace;
    let text = trace.to_csv().unwrap();
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header = reader.headers().unwrap().clone();
    // t, 10 states, 5 commands, 5 realised, 5 disturbances, 6 thrusters, 3 flags / times.
    assert_eq!(header.len(), 1 + 10 + 5 + 5 + 5 + 6 + 3);
    assert_eq!(&header[0], "t");
    assert_eq!(&header[header.len() - 1], "controller_us");
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 8);
    for (k, r) in rows.iter().enumerate() {
        let v: Vec<f64> = r.iter().map(|f| f.parse::<f64>().unwrap()).collect();
        assert_eq!(v[0], trace.t[k]);
        assert_eq!(&v[1..11], trace.x[k].as_slice());
        assert_eq!(&v[11..16], trace.commanded[k].as_slice());
        assert_eq!(&v[16..21], trace.realised[k].as_slice());
        assert_eq!(&v[21..26], trace.disturbance[k].as_slice());
        assert_eq!(&v[26..32], trace.actuators[k].as_slice());
        assert_eq!(v[32] == 1.0, trace.steps[k].solved);
        assert_eq!(v[33] == 1.0, trace.steps[k].failed);
        assert_eq!(v[34], trace.steps[k].controller_time.as_secs_f64() * 1e6);
    }
}

/// With the `serde` feature a run (the trace, the errors, the inner outcomes) round-trips
/// through JSON to an equal result.
#[cfg(feature = "serde")]
#[test]
fn a_run_round_trips_through_serde_json() {
    let d = paper();
    let m = eq40(6);
    let run = d.run(&m, &mut d.enmpc_loop(Outer::Lmpc).unwrap()).unwrap();
    let json = serde_json::to_string(&run).unwrap();
    let back: dual_loop::MissionResult<10, 5> = serde_json::from_str(&json).unwrap();
    assert_eq!(back.trace, run.trace);
    assert_eq!(back.position_error, run.position_error);
    assert_eq!(back.heading_error, run.heading_error);
    assert_eq!(back.desired, run.desired);
    assert_eq!(back.inner_outcomes, run.inner_outcomes);
    assert_eq!((back.name, back.solves), (run.name.clone(), run.solves));
    // A damaged file is an error, not a default.
    assert!(
        serde_json::from_str::<dual_loop::MissionResult<10, 5>>(&json[..json.len() / 2]).is_err()
    );
}

/// The inner NMPC's sub-steps are bounded: 32 is accepted, 33 is refused with the field's
/// name (a hostile file with 2000 took 811 s for 40 samples before the bound).
#[test]
fn the_inner_substeps_are_bounded_by_name() {
    let mut s = DualLoopSettings::<5>::paper();
    s.inner_substeps = dual_loop::vehicle::MAX_INNER_SUBSTEPS;
    assert!(s.validate().is_ok());
    s.inner_substeps = dual_loop::vehicle::MAX_INNER_SUBSTEPS + 1;
    let e = s.validate().unwrap_err().to_string();
    assert!(e.contains("inner_substeps"), "{e}");
}

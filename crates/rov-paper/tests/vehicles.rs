//! Vehicle files, the generic dual loop, and the BlueROV2 Heavy through the same controllers.

use approx::assert_relative_eq;
use dual_loop::config::{ConfigError, ControllerSettings, VehicleFile};
use dual_loop::training::{DaggerSettings, fit_outer_dnn, generate_dataset};
use dual_loop::{FeatureMap, Mission, OuterDnn};
use nalgebra::{Rotation3, SVector, Vector3};
use rov_alloc::ThrusterLayout;
use rov_model::{Rov5DofParams, Rov6Dof, Rov6DofParams};
use rov_paper::bluerov2::{self, HeavyMethod};
use rov_paper::{HelixMission, PaperError};

const PAPER_FILE: &str = include_str!("../../../examples/vehicles/paper_rov.toml");
const HEAVY_FILE: &str = bluerov2::VEHICLE_FILE;

fn heavy() -> VehicleFile {
    VehicleFile::from_toml(HEAVY_FILE).expect("the shipped file parses")
}

#[test]
fn the_shipped_paper_file_is_the_built_in_paper_vehicle() {
    let f = VehicleFile::from_toml(PAPER_FILE).unwrap();
    assert_eq!(f.five_dof, Some(Rov5DofParams::paper()));
    assert_eq!(f.controller, ControllerSettings::paper());
    let layout = f.thruster_layout::<5, 6>().unwrap();
    let preset = ThrusterLayout::paper();
    assert_relative_eq!(*layout.matrix(), *preset.matrix(), epsilon = 1e-15);
    assert_eq!(layout.lower(), preset.lower());
    assert_eq!(layout.upper(), preset.upper());
    assert_eq!(layout.dofs(), preset.dofs());
    f.five_dof_vehicle().unwrap();
}

#[test]
fn the_shipped_bluerov2_file_is_the_built_in_preset() {
    let f = heavy();
    let p = f.six_dof.clone().unwrap();
    let q = Rov6DofParams::bluerov2_heavy();
    assert_eq!(p.mass, q.mass);
    assert_eq!(p.inertia, q.inertia);
    assert_eq!(p.center_of_buoyancy, q.center_of_buoyancy);
    assert_eq!(p.added_mass, q.added_mass);
    assert_eq!(p.linear_damping, q.linear_damping);
    assert_eq!(p.quadratic_damping, q.quadratic_damping);
    // W = m g and B = rho g V are written out in the file (rounded to the printed digits).
    assert_relative_eq!(p.weight, q.weight, max_relative = 1e-12);
    assert_relative_eq!(p.buoyancy, q.buoyancy, max_relative = 1e-12);
    let layout = f.thruster_layout::<6, 8>().unwrap();
    let preset = ThrusterLayout::bluerov2_heavy();
    assert_relative_eq!(*layout.matrix(), *preset.matrix(), epsilon = 1e-12);
    assert_relative_eq!(*layout.lower(), *preset.lower(), epsilon = 1e-9);
    assert_relative_eq!(*layout.upper(), *preset.upper(), epsilon = 1e-9);
    f.six_dof_vehicle().unwrap();
    f.controller.check::<6>().unwrap();
}

#[test]
fn files_round_trip_through_toml() {
    for text in [PAPER_FILE, HEAVY_FILE] {
        let f = VehicleFile::from_toml(text).unwrap();
        let again = VehicleFile::from_toml(&f.to_toml().unwrap()).unwrap();
        assert_eq!(f, again);
    }
}

/// The error of loading `text` as the BlueROV2's design (parse, vehicle, layout, settings).
fn heavy_error(text: &str) -> ConfigError {
    let result = VehicleFile::from_toml(text).and_then(|f| {
        f.six_dof_vehicle()?;
        f.thruster_layout::<6, 8>()?;
        f.controller.check::<6>()?;
        Ok(())
    });
    result.expect_err("the file must be rejected")
}

#[test]
fn malformed_files_name_the_field_and_the_problem() {
    // (edit, expected field, words of the problem)
    let cases: &[(&str, &str, &str, &str)] = &[
        // Wrong type.
        (
            "mass = 13.5",
            "mass = \"heavy\"",
            "six_dof.mass",
            "invalid type",
        ),
        // Unknown key (a typo).
        (
            "mass = 13.5",
            "mas = 13.5",
            "six_dof.mas",
            "unknown field `mas`",
        ),
        // Missing key.
        (
            "inertia = [0.26, 0.23, 0.37]",
            "",
            "six_dof.inertia", // the key itself, not its table
            "missing field `inertia`",
        ),
        // Wrong length of a fixed-size field.
        (
            "inertia = [0.26, 0.23, 0.37]",
            "inertia = [0.26, 0.23]",
            "six_dof.inertia",
            "invalid length 2",
        ),
        // Values the model rejects.
        ("mass = 13.5", "mass = -13.5", "six_dof.mass", "> 0"),
        (
            "quadratic_damping = [141.0,",
            "quadratic_damping = [-141.0,",
            "six_dof.quadratic_damping",
            ">= 0",
        ),
        // Controller lists of the wrong length, non-positive, non-finite.
        (
            "pose_weight = [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]",
            "pose_weight = [10.0, 10.0, 10.0, 10.0, 10.0]",
            "controller.outer.pose_weight",
            "expected 6 values",
        ),
        (
            "force_weight = [0.01, 0.01, 0.01,",
            "force_weight = [0.01, 0.01, 0.0,",
            "controller.inner.force_weight[2]",
            "must be > 0",
        ),
        (
            "velocity_weight = [300.0,",
            "velocity_weight = [nan,",
            "controller.inner.velocity_weight[0]",
            "finite",
        ),
        (
            "sigma = 0.005",
            "sigma = -1.0",
            "controller.trigger.sigma",
            ">= 0",
        ),
        (
            "sample_time = 0.5",
            "sample_time = 0.0",
            "controller.sample_time",
            "> 0",
        ),
        (
            "horizon = 5",
            "horizon = 0",
            "controller.inner.horizon",
            "at least 1",
        ),
        // A horizon that would allocate terabytes is refused before anything is built.
        (
            "horizon = 5",
            "horizon = 1000000000000",
            "controller.inner.horizon",
            "at most 1000",
        ),
        // Thrusters: a zero direction, reversed limits, an unknown DOF, a missing thruster.
        (
            "direction = [0.0, 0.0, 1.0]",
            "direction = [0.0, 0.0, 0.0]",
            "thrusters.geometry[4].direction",
            "zero length",
        ),
        (
            "max_thrust = 51.4849125",
            "max_thrust = -1.0",
            "thrusters.geometry[0]",
            "zero thrust must be allowed",
        ),
        (
            "\"Roll\"",
            "\"Rol\"",
            "thrusters.dofs[3]",
            "unknown variant `Rol`",
        ),
    ];
    for (from, to, field, words) in cases {
        assert!(
            HEAVY_FILE.contains(from),
            "test edit {from:?} not in the file"
        );
        let e = heavy_error(&HEAVY_FILE.replacen(from, to, 1));
        assert_eq!(e.field(), *field, "{from} -> {to}: {e}");
        assert!(e.to_string().contains(words), "{from} -> {to}: {e}");
    }
    // One thruster fewer.
    let i = HEAVY_FILE.rfind("[[thrusters.geometry]]").unwrap();
    let j = HEAVY_FILE[i..].find("# Tuned").unwrap() + i;
    let e = heavy_error(&format!("{}{}", &HEAVY_FILE[..i], &HEAVY_FILE[j..]));
    assert_eq!(e.field(), "thrusters.geometry");
    assert!(
        e.to_string().contains("expected 8 thrusters, found 7"),
        "{e}"
    );
    // Syntax error: the line is reported.
    let e = heavy_error(&HEAVY_FILE.replacen("mass = 13.5", "mass = ", 1));
    match &e {
        ConfigError::Parse { line, .. } => {
            let expected = HEAVY_FILE
                .lines()
                .position(|l| l.starts_with("mass = 13.5"))
                .unwrap()
                + 1;
            assert_eq!(*line, expected, "{e}");
        }
        other => panic!("expected a parse error, got {other}"),
    }
    // Two model tables, none, and the wrong one.
    let both = format!(
        "{}\n{}",
        HEAVY_FILE,
        &PAPER_FILE
            [PAPER_FILE.find("[five_dof]").unwrap()..PAPER_FILE.find("[thrusters]").unwrap()]
    );
    assert!(
        VehicleFile::from_toml(&both)
            .unwrap_err()
            .to_string()
            .contains("not both")
    );
    let paper = VehicleFile::from_toml(PAPER_FILE).unwrap();
    assert_eq!(paper.six_dof_vehicle().unwrap_err().field(), "six_dof");
    assert_eq!(
        paper.thruster_layout::<6, 8>().unwrap_err().field(),
        "thrusters.dofs"
    );
    // A missing file.
    let e = VehicleFile::load("/nonexistent/vehicle.toml").unwrap_err();
    assert!(matches!(e, ConfigError::Io { .. }), "{e}");
    // Through the design: the typed error arrives as PaperError::Config.
    let bad =
        VehicleFile::from_toml(&HEAVY_FILE.replacen("mass = 13.5", "mass = -1.0", 1)).unwrap();
    assert!(matches!(
        bluerov2::design_from(&bad, Default::default()),
        Err(PaperError::Config(ConfigError::Invalid { .. }))
    ));
}

#[test]
fn the_six_dof_feature_map_puts_the_position_error_in_the_body_frame() {
    // Independent truth: nalgebra's zyx Euler rotation.
    let (phi, theta, psi) = (0.3, -0.2, 2.5);
    let eta = SVector::<f64, 6>::new(1.0, 2.0, 3.0, phi, theta, psi);
    let eta_d = SVector::<f64, 6>::new(0.5, 2.5, 2.0, 0.0, 0.0, psi + 0.1);
    let nu = SVector::<f64, 6>::from_fn(|i, _| 0.01 * i as f64);
    let mut map = FeatureMap::new(Rov6Dof::bluerov2_heavy());
    let f = map.features(&eta, &nu, &eta_d).unwrap().to_vec();
    assert_eq!(f.len(), 24);
    let r = Rotation3::from_euler_angles(phi, theta, psi);
    let body = r.inverse() * Vector3::new(0.5, -0.5, 1.0);
    for i in 0..3 {
        assert_relative_eq!(f[12 + i], body[i], epsilon = 1e-12);
        assert_relative_eq!(f[6 + i], body[i], epsilon = 1e-12);
    }
    // Angles: plain wrapped differences; yaw error -0.1.
    assert_relative_eq!(f[12 + 3], phi, epsilon = 1e-15);
    assert_relative_eq!(f[12 + 5], -0.1, epsilon = 1e-12);
    assert_eq!(&f[..6], nu.as_slice());
    assert_eq!(&f[18..], nu.as_slice());
}

#[test]
fn sizes_that_do_not_fit_the_vehicle_are_errors() {
    let f = heavy();
    let v = f.six_dof_vehicle().unwrap();
    // (A state that is not [eta; nu] no longer compiles: NX is tied to N by StateSize.)
    // The paper's 20 -> 5 network on the 6-DOF vehicle.
    let paper_net = rov_paper::dnn::committed_network().unwrap();
    assert!(matches!(
        OuterDnn::<_, 6, 12>::new(v, paper_net, &f.controller.check::<6>().unwrap()),
        Err(dual_loop::Error::Size {
            expected: 24,
            got: 20,
            ..
        })
    ));
    // The paper's 5-entry settings on a 6-DOF vehicle.
    let e = ControllerSettings::paper().check::<6>().unwrap_err();
    assert_eq!(e.field(), "controller.outer.pose_weight");
}

#[test]
fn the_helix_mission_references_follow_the_path() {
    let design = bluerov2::design().unwrap();
    let m = bluerov2::mission(design.vehicle(), false, 100).unwrap();
    // Desired pose: helix position, level, yaw along the tangent (last component).
    let k = 40;
    let eta = m.desired_pose(k);
    let p = m.path.position(k as f64 * 0.5);
    assert_eq!([eta[0], eta[1], eta[2]], p);
    assert_eq!((eta[3], eta[4]), (0.0, 0.0));
    assert_relative_eq!(eta[5], m.path.tangent(k as f64 * 0.5), epsilon = 1e-12);
    // Level and facing along the path, the body velocity is (0.1 m/s along the circle,
    // 0, 0.02 m/s descent -> w = -0.02 in NED) with yaw rate -0.05 rad/s (x = 2 sin wt,
    // y = 2 cos wt turns towards decreasing yaw).
    let nu = m.desired_body_velocity(k);
    assert_relative_eq!(nu[0], 0.1, epsilon = 1e-9);
    assert_relative_eq!(nu[1], 0.0, epsilon = 1e-9);
    assert_relative_eq!(nu[2], -0.02, epsilon = 1e-12);
    assert_relative_eq!(nu[5], -0.05, epsilon = 1e-9);
}

#[test]
fn the_training_pipeline_serves_the_six_dof_vehicle() {
    let design = bluerov2::design().unwrap();
    let mut m = bluerov2::mission(design.vehicle(), true, 30).unwrap();
    m.samples = 30;
    let data = generate_dataset(&design, std::slice::from_ref(&m), 1, None).unwrap();
    assert_eq!((data.input_dim, data.target_dim), (24, 6));
    assert_eq!(data.len(), 30);
    // The teacher's labels respect its increment box.
    let lim = design.settings().increment_limit;
    for row in data.targets.chunks(6) {
        for (v, l) in row.iter().zip(lim.iter()) {
            assert!(v.abs() <= l + 1e-6, "{v} outside +-{l}");
        }
    }
    // A 5-DOF box on 6-DOF data is refused.
    let five = SVector::<f64, 5>::repeat(0.1);
    assert!(matches!(
        fit_outer_dnn(
            &data,
            &DaggerSettings {
                hidden_width: 4,
                hidden_layers: 4,
                init_seed: 1,
                train: Default::default(),
                ..Default::default()
            },
            &five
        ),
        Err(dual_loop::Error::Size { .. })
    ));
    let committed = bluerov2::committed_network().unwrap();
    assert_eq!((committed.inputs(), committed.outputs()), (24, 6));
}

/// The example's claim, bounded: both dual loops hold the BlueROV2 Heavy on the 2 m helix in
/// the current (measured: final error ~13 mm, average ~21 mm from 100 s on).
#[test]
fn the_bluerov2_heavy_tracks_the_helix_in_a_current_with_both_outer_loops() {
    let design = bluerov2::design().unwrap();
    let m: HelixMission<Rov6Dof, 6> = bluerov2::mission(design.vehicle(), true, 600).unwrap();
    let dnn = bluerov2::committed_network().unwrap();
    for method in [HeavyMethod::LmpcEnmpc, HeavyMethod::DnnEnmpc] {
        let r = bluerov2::run(&design, method, &m, Some(&dnn)).unwrap();
        let w = r.window.unwrap();
        assert!(r.trace.failures.is_empty(), "{:?}", r.trace.failures);
        assert!(
            r.final_error < 0.03,
            "{}: final error {}",
            method.name(),
            r.final_error
        );
        assert!(w.avg < 0.04, "{}: average {}", method.name(), w.avg);
        assert!(w.max < 0.08, "{}: max {}", method.name(), w.max);
        // Stays level (roll and pitch are not commanded).
        assert!(r.max_roll_pitch.0 < 0.05 && r.max_roll_pitch.1 < 0.05);
        // The thrusters never exceed the T200 limits.
        for f in r.trace.actuators.iter().flatten() {
            assert!((-40.21..=51.49).contains(f), "thrust {f}");
        }
    }
}

/// The error of building the paper file's whole design (vehicle, layout, settings and the
/// terminal synthesis) after one edit.
fn paper_design_error(from: &str, to: &str) -> ConfigError {
    assert!(
        PAPER_FILE.contains(from),
        "test edit {from:?} not in the file"
    );
    let f = VehicleFile::from_toml(&PAPER_FILE.replacen(from, to, 1)).unwrap();
    match f.five_dof_design::<6>() {
        Err(dual_loop::Error::Config(e)) => e,
        Err(other) => panic!("{from} -> {to}: expected a file error, got {other}"),
        Ok(_) => panic!("{from} -> {to}: the file must be rejected"),
    }
}

#[test]
fn implausible_values_and_design_failures_name_the_file_field() {
    // (edit, expected field, words of the problem)
    let cases: &[(&str, &str, &str, &str)] = &[
        // Masses out of any vehicle's range (they failed late before, naming nothing).
        (
            "mass = 4187.5",
            "mass = 1e308",
            "five_dof.mass",
            "plausible",
        ),
        (
            "mass = 4187.5",
            "mass = 5e-324",
            "five_dof.mass",
            "plausible",
        ),
        // Implausible limits and thresholds (runs with them exited 0, metres off the path).
        (
            "sigma = 0.01",
            "sigma = 1e308",
            "controller.trigger.sigma",
            "plausible",
        ),
        (
            "velocity_limit = [0.6,",
            "velocity_limit = [1e308,",
            "controller.outer.velocity_limit",
            "plausible",
        ),
        (
            "increment_limit = [0.2,",
            "increment_limit = [1e-300,",
            "controller.outer.increment_limit",
            "plausible",
        ),
        (
            "force_weight = [0.01,",
            "force_weight = [1e-30,",
            "controller.inner.force_weight",
            "plausible",
        ),
        (
            "sample_time = 0.5",
            "sample_time = 1e6",
            "controller.sample_time",
            "plausible",
        ),
        // Matrix form: the bound that is wrong is named (a bad lower used to be `upper`).
        (
            "lower = [-3600.0, -3600.0, -3600.0,",
            "lower = [-3600.0, -3600.0, 5.0,",
            "thrusters.lower[2]",
            "zero thrust",
        ),
        (
            "upper = [3600.0, 3600.0, 3600.0,",
            "upper = [3600.0, 3600.0, 1e300,",
            "thrusters.upper[2]",
            "MAX_THRUST",
        ),
        (
            "lower = [-3600.0, -3600.0, -3600.0,",
            "lower = [-3600.0, -3600.0, -1e300,",
            "thrusters.lower[2]",
            "MAX_THRUST",
        ),
        // Settings the design check refuses (one increment the inner NMPC cannot answer
        // from rest with its terminal set): named by their file path.
        (
            "increment_limit = [0.2,",
            "increment_limit = [20.0,",
            "controller.outer.increment_limit",
            "cannot be answered",
        ),
        // A DOF only nominally actuated (pitch arm 1e-7 m): ill-conditioned, on `thrusters`.
        (
            "[0.0, 0.0, 0.0, 0.0, -1.55, 1.55]",
            "[0.0, 0.0, 0.0, 0.0, -1e-7, 1e-7]",
            "thrusters",
            "condition",
        ),
    ];
    for (from, to, field, words) in cases {
        let e = paper_design_error(from, to);
        assert_eq!(e.field(), *field, "{from} -> {to}: {e}");
        assert!(e.to_string().contains(words), "{from} -> {to}: {e}");
    }
    // An ill-conditioned inertia matrix: pitch inertia 1e-6 kg m^2 and no added inertia
    // (condition 1.2e10).
    let text = PAPER_FILE.replacen("iy = 3587.0", "iy = 1e-6", 1).replacen(
        "mq_dot = -4118.0",
        "mq_dot = 0.0",
        1,
    );
    let e = VehicleFile::from_toml(&text)
        .unwrap()
        .five_dof_design::<6>()
        .unwrap_err();
    match &e {
        dual_loop::Error::Config(c) => {
            assert_eq!(c.field(), "five_dof", "{e}");
            assert!(e.to_string().contains("ill-conditioned"), "{e}");
        }
        other => panic!("expected a file error, got {other}"),
    }
    // The mass values that used to fail late in the synthesis ("unstabilisable",
    // "terminal alpha = 0") are now refused by the plausibility bounds above; a synthesis
    // that still fails names the fields it depends on (config::tests).
}

#[test]
fn fixed_size_arrays_with_extra_entries_are_refused_naming_the_field() {
    for (from, to, field, words) in [
        (
            "inertia = [0.26, 0.23, 0.37]",
            "inertia = [0.26, 0.23, 0.37, 999.0, \"junk\"]",
            "six_dof.inertia[4]",
            "invalid type",
        ),
        (
            "inertia = [0.26, 0.23, 0.37]",
            "inertia = [0.26, 0.23, 0.37, 999.0]",
            "six_dof.inertia",
            "invalid length 4, expected an array of length 3",
        ),
        (
            "inertia = [0.26, 0.23, 0.37]",
            "inertia = [0.26, 0.23]",
            "six_dof.inertia",
            "invalid length 2",
        ),
    ] {
        assert!(HEAVY_FILE.contains(from), "{from}");
        let e = VehicleFile::from_toml(&HEAVY_FILE.replacen(from, to, 1)).unwrap_err();
        assert_eq!(e.field(), field, "{to}: {e}");
        assert!(e.to_string().contains(words), "{to}: {e}");
    }
    // Every fixed-size list of both shipped files takes exactly its length.
    for (file, key) in [
        (HEAVY_FILE, "added_mass = ["),
        (HEAVY_FILE, "linear_damping = ["),
        (HEAVY_FILE, "center_of_buoyancy = ["),
        (PAPER_FILE, "linear_damping = ["),
        (PAPER_FILE, "quadratic_damping = ["),
    ] {
        let text = file.replacen(key, &format!("{key}1.0, "), 1);
        let e = VehicleFile::from_toml(&text).unwrap_err();
        assert!(e.to_string().contains("invalid length"), "{key}: {e}");
    }
}

#[test]
fn thruster_vectors_with_extra_entries_are_refused() {
    let from = "position = [0.156, 0.111, 0.085]";
    assert!(HEAVY_FILE.contains(from));
    let text = HEAVY_FILE.replacen(from, "position = [0.156, 0.111, 0.085, 9.0]", 1);
    let e = VehicleFile::from_toml(&text).unwrap_err();
    assert!(e.field().starts_with("thrusters.geometry"), "{e}");
    assert!(e.to_string().contains("length"), "{e}");
}

/// The design's result for the BlueROV2 file with `edits` applied (each a replacen of a
/// whole line's start).
fn heavy_with(edits: &[(&str, &str)]) -> Result<(), dual_loop::Error> {
    let mut text = HEAVY_FILE.to_string();
    for (from, to) in edits {
        assert!(text.contains(from), "{from}");
        text = text.replacen(from, to, 1);
    }
    VehicleFile::from_toml(&text)?
        .six_dof_design::<8>()
        .map(|_| ())
}

#[test]
fn vehicles_the_design_cannot_control_are_refused_naming_the_cause_and_the_field() {
    // Issue #28 class 3: each was reported under another name before (an "unstabilisable"
    // linearisation with no field, a terminal level of 0, a NaN acceleration).
    let invalid = |r: Result<(), dual_loop::Error>| match r {
        Err(dual_loop::Error::Config(ConfigError::Invalid { field, problem })) => (field, problem),
        other => panic!("expected ConfigError::Invalid, got {other:?}"),
    };
    // A tiny pitch inertia with no added inertia: M q_dot = -0.8 q / 0.001, a mode at
    // 800 1/s that one RK4 step of 0.5 s amplifies 1e9 times (cond(M) is about 3e4, far
    // inside MAX_MASS_CONDITION). RK4 is stable on the negative real axis up to
    // h |lambda| = 2.785293563..., so the longest sample time is 2.7853 / 800 s per RK4 step (two per sample in the file).
    let (field, problem) = invalid(heavy_with(&[
        (
            "inertia = [0.26, 0.23, 0.37]",
            "inertia = [0.26, 0.001, 0.37]",
        ),
        (
            "added_mass = [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]",
            "added_mass = [6.36, 7.12, 18.68, 0.189, 0.0, 0.222]",
        ),
    ]));
    assert_eq!(field, "controller.sample_time");
    assert!(problem.contains("pitch rate q"), "{problem}");
    assert!(problem.contains("rate 8.0000e2 1/s"), "{problem}");
    // The file predicts with 2 RK4 sub-steps per sample: twice the one-step limit.
    let limit = 2.0 * 2.785_293_563_405_282 / 800.0;
    assert!(
        problem.contains(&format!("sample_time <= {limit:.4e} s")),
        "{problem}"
    );
    // That sample time is then accepted by this check (the design may still refuse the
    // settings for other reasons, but not the step).
    let r = heavy_with(&[
        (
            "inertia = [0.26, 0.23, 0.37]",
            "inertia = [0.26, 0.001, 0.37]",
        ),
        (
            "added_mass = [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]",
            "added_mass = [6.36, 7.12, 18.68, 0.189, 0.0, 0.222]",
        ),
        (
            "sample_time = 0.5",
            &format!("sample_time = {}", 0.99 * limit),
        ),
    ]);
    if let Err(e) = &r {
        assert!(!e.to_string().contains("RK4 step"), "{e}");
    }
    // A sample time of 1000 s: the same cause (was `Unstabilisable` with no field).
    let (field, problem) = invalid(heavy_with(&[("sample_time = 0.5", "sample_time = 1000.0")]));
    assert_eq!(field, "controller.sample_time");
    assert!(problem.contains("RK4 step"), "{problem}");
    // Weight and buoyancy far from m g: refused when the file is read (a weight of 1e12 N
    // reached the inner NMPC as a terminal level of 0; a buoyancy of 1e7 N as a NaN).
    for (from, to, name) in [
        ("weight = 132.57 ", "weight = 1e12 ", "six_dof.weight"),
        ("buoyancy = 131.588 ", "buoyancy = 1e7 ", "six_dof.buoyancy"),
    ] {
        let (field, problem) = invalid(heavy_with(&[(from, to)]));
        assert_eq!(field, name);
        assert!(problem.contains("implausible for the mass"), "{problem}");
    }
    // Plausible on their own, but 196 N net weight against 161 N of upward thrust: the
    // thrusters cannot hold it at rest.
    let (field, problem) = invalid(heavy_with(&[
        ("weight = 132.57 ", "weight = 263.0 "),
        ("buoyancy = 131.588 ", "buoyancy = 66.9 "),
    ]));
    assert_eq!(field, "six_dof.weight, six_dof.buoyancy, thrusters");
    assert!(
        problem.contains("cannot hold the vehicle at rest"),
        "{problem}"
    );
    assert!(problem.contains("heave force Z"), "{problem}");
}

#[test]
fn the_published_crates_copies_of_the_vehicle_files_are_the_shipped_files() {
    // dual-loop's tests and docs use copies inside its package (a published package cannot
    // include files outside itself); they must not drift from examples/vehicles.
    for (copy, shipped) in [
        (
            include_str!("../../dual-loop/tests/data/bluerov2_heavy.toml"),
            HEAVY_FILE,
        ),
        (
            include_str!("../../dual-loop/tests/data/paper_rov.toml"),
            PAPER_FILE,
        ),
    ] {
        assert_eq!(copy, shipped);
    }
}

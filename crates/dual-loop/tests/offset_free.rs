//! The offset-free dual loop: a constant current or an unmodelled force leaves no steady
//! error on the paper's ROV and on a 3-DOF surface vessel, the filter finds the current,
//! the trigger saves solves in a current again, and bad readings are errors or gated.

#[path = "common/vessel.rs"]
mod vessel;

use control_core::Policy;
use dual_loop::vehicle::{EstimatorSettings, OffsetFreeError};
use dual_loop::{
    DualLoopDesign, DualLoopSettings, EarthCurrent, Error, Helix, HoldPolicy, Mission,
    OceanCurrent, Outer, PathMission, Setpoint, StationKeeping,
};
use nalgebra::{SVector, Vector3, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{CurrentStates, DisturbanceStates, Rov5Dof};
use vessel::Vessel;

fn paper_design(hold: HoldPolicy) -> DualLoopDesign<Rov5Dof, 5, 10, 6> {
    let mut settings = DualLoopSettings::paper();
    settings.events.hold = hold;
    DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), settings).unwrap()
}

fn helix_in(current: Vector3<f64>, samples: usize) -> PathMission<Rov5Dof, Helix, 5> {
    PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
        .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
        .sample_time(0.5)
        .samples(samples)
        .current(OceanCurrent::EarthFixed(EarthCurrent::uniform(current)))
        .build()
        .unwrap()
}

#[test]
fn a_steady_current_leaves_no_offset_and_the_filter_finds_it() {
    let design = paper_design(HoldPolicy::HoldDecision);
    let current = Vector3::new(0.0, 0.15, 0.0);
    let mission = helix_in(current, 400);
    let plain = design
        .run(&mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    let mut of = design
        .offset_free::<_, 17>(
            design.enmpc_loop(Outer::Lmpc).unwrap(),
            &EstimatorSettings::default(),
        )
        .unwrap()
        .with_record(400);
    let r = design.run(&mission, &mut of).unwrap();
    let steady = r.stats_from(100.0).unwrap();
    let steady_plain = plain.stats_from(100.0).unwrap();
    // The paper's loop keeps a steady offset (about 12 cm at 0.15 m/s); this one does not.
    assert!(steady_plain.avg > 0.08, "paper's loop {steady_plain:?}");
    assert!(steady.avg < 0.005, "offset-free {steady:?}");
    // With a force beside the current, only their sum is observable until the heading has
    // turned: the split converges slowly, and the sum is what the controller needs.
    // With the current alone as a disturbance state, the filter finds it within 1 cm/s
    // after 60 s.
    let current_only = EstimatorSettings {
        disturbances: DisturbanceStates {
            current: CurrentStates::Horizontal,
            force: false,
        },
        ..Default::default()
    };
    let mut cf = design
        .offset_free::<_, 12>(design.enmpc_loop(Outer::Lmpc).unwrap(), &current_only)
        .unwrap()
        .with_record(400);
    let rc = design.run(&mission, &mut cf).unwrap();
    assert!(rc.stats_from(100.0).unwrap().avg < 0.005, "{rc}");
    for rec in &cf.record()[120..] {
        let c = cf.model().earth_current(&rec.state);
        assert!((c - current).amax() < 0.01, "{c} vs {current}");
    }
    // The trigger compares against predictions with the current in them: it saves solves
    // again (the paper's loop solves on every sample in a current).
    assert_eq!(plain.solves, plain.samples());
    assert!(
        r.solves < r.samples() / 4,
        "{} of {}",
        r.solves,
        r.samples()
    );
    assert_eq!(of.filter_stats().rejected, 0);
    assert_eq!(of.record().len(), 400);
}

#[test]
fn a_plant_ten_percent_off_the_model_leaves_no_offset() {
    let design = paper_design(HoldPolicy::HoldDecision);
    let mut p = rov_model::Rov5DofParams::paper();
    p.mass *= 1.1;
    p.linear_damping = p.linear_damping.map(|v| v * 1.1);
    p.quadratic_damping = p.quadratic_damping.map(|v| v * 0.9);
    p.buoyancy = 0.99 * p.weight;
    let mission = PathMission::builder("eq40 mismatch", Rov5Dof::new(p).unwrap(), Helix::eq40())
        .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
        .sample_time(0.5)
        .samples(400)
        .build()
        .unwrap();
    let plain = design
        .run(&mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    // A force only (no current states): NZ = 10 + 5.
    let settings = EstimatorSettings {
        disturbances: DisturbanceStates {
            current: CurrentStates::None,
            force: true,
        },
        ..Default::default()
    };
    let mut of = design
        .offset_free::<_, 15>(design.enmpc_loop(Outer::Lmpc).unwrap(), &settings)
        .unwrap();
    let r = design.run(&mission, &mut of).unwrap();
    let (a, b) = (
        plain.stats_from(100.0).unwrap(),
        r.stats_from(100.0).unwrap(),
    );
    assert!(
        b.avg < 0.005 && b.avg < a.avg / 3.0,
        "paper's {a:?}, offset-free {b:?}"
    );
    // 1 % negative buoyancy of a 4-tonne-class vehicle's weight shows in heave.
    let f = of.force();
    assert!(f[2] > 0.5 * 0.01 * 0.9 * 3.0e4, "{f}");
}

#[test]
fn a_surface_vessel_holds_station_in_a_current_it_does_not_know() {
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    let design = DualLoopDesign::new(ship.clone(), Vessel::layout(), settings).unwrap();
    let current = Vector3::new(0.03, -0.02, 0.0);
    let mission = StationKeeping::builder(
        "hold",
        ship,
        vec![Setpoint {
            position: [1.0, 0.5, 0.0],
            heading: 0.5,
            move_time: 30.0,
            hold_time: 150.0,
        }],
    )
    .start(SVector::zeros())
    .current(OceanCurrent::EarthFixed(EarthCurrent::uniform(current)))
    .sample_time(0.5)
    .build()
    .unwrap();
    let plain = design
        .run(&mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    // 3 DOFs: NZ = 6 + 2 (north, east) + 3.
    let mut of = design
        .offset_free::<_, 11>(
            design.enmpc_loop(Outer::Lmpc).unwrap(),
            &EstimatorSettings::default(),
        )
        .unwrap();
    let r = design.run(&mission, &mut of).unwrap();
    let (a, b) = (
        plain.stats_from(120.0).unwrap(),
        r.stats_from(120.0).unwrap(),
    );
    assert!(
        b.avg < 0.01 && b.avg < a.avg / 2.0,
        "paper's {a:?}, offset-free {b:?}"
    );
    assert!(r.failure_count() == 0, "{r}");
    // The current and the force share the drag's effect while the heading stands still,
    // so only their sum is observable: it balances the current's drag.
    let c = of.earth_current();
    assert!(c.iter().all(|v| v.is_finite()), "{c}");
}

#[test]
fn bad_readings_are_errors_or_gated_never_a_nan_in_the_estimate() {
    let design = paper_design(HoldPolicy::HoldLast);
    let mut of = design
        .offset_free::<_, 17>(
            design.enmpc_loop(Outer::Lmpc).unwrap(),
            &EstimatorSettings::default(),
        )
        .unwrap();
    let mission = helix_in(Vector3::zeros(), 10);
    let mut r = design.reference();
    let mut x = SVector::<f64, 10>::zeros();
    x.fixed_rows_mut::<5>(0).copy_from(&mission.start_pose());
    r.fill(&mission, design.vehicle(), 0);
    // A NaN on the first reading: an error, the filter not started on it.
    let mut bad = x;
    bad[2] = f64::NAN;
    assert!(matches!(
        of.act(&bad, &r),
        Err(OffsetFreeError::Estimator(_))
    ));
    assert!(of.act(&x, &r).is_ok());
    r.fill(&mission, design.vehicle(), 1);
    // An infinite velocity later: the estimator's typed error, the estimate unchanged.
    let before = *of.estimate();
    bad = x;
    bad[6] = f64::INFINITY;
    let err = of.act(&bad, &r).unwrap_err();
    assert!(
        matches!(
            err,
            OffsetFreeError::Estimator(state_estimation::Error::NonFiniteMeasurement { .. })
        ),
        "{err}"
    );
    assert!(of.estimate().iter().all(|v| v.is_finite()));
    assert_ne!(
        *of.estimate(),
        before,
        "the prediction ran; the reading was refused"
    );
    // A 100 m outlier is gated and counted, and the command stays finite.
    bad = x;
    bad[0] += 100.0;
    let tau = of.act(&bad, &r).unwrap();
    assert!(tau.iter().all(|v| v.is_finite()));
    assert_eq!(of.filter_stats().rejected, 1);
    assert!(
        of.vehicle_state()[0].abs() < 1.0,
        "{}",
        of.vehicle_state()[0]
    );
}

#[test]
fn bad_settings_and_sizes_are_refused_naming_the_field() {
    let design = paper_design(HoldPolicy::HoldLast);
    for (edit, field) in [
        (
            (|s: &mut EstimatorSettings| s.position_std = 0.0) as fn(&mut EstimatorSettings),
            "estimator.position_std",
        ),
        (|s| s.velocity_std = -1.0, "estimator.velocity_std"),
        (|s| s.current_walk = f64::NAN, "estimator.current_walk"),
        (|s| s.force_walk = f64::INFINITY, "estimator.force_walk"),
        (|s| s.substeps = 0, "estimator.substeps"),
        (
            |s| s.gate_probability = Some(1.5),
            "estimator.gate_probability",
        ),
    ] {
        let mut s = EstimatorSettings::default();
        edit(&mut s);
        match design.offset_free::<_, 17>(design.enmpc_loop(Outer::Lmpc).unwrap(), &s) {
            Err(Error::InvalidSetting { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("{field}: {e}"),
            Ok(_) => panic!("{field} accepted"),
        }
    }
    // NZ must be 2N + the disturbance states (17 here).
    let err = design
        .offset_free::<_, 16>(
            design.enmpc_loop(Outer::Lmpc).unwrap(),
            &EstimatorSettings::default(),
        )
        .err()
        .unwrap();
    assert!(
        matches!(
            err,
            Error::Model(rov_model::Error::AugmentedDimension {
                nz: 16,
                expected: 17,
                ..
            })
        ),
        "{err}"
    );
}

#[test]
fn a_zero_disturbance_leaves_the_inner_nmpc_bit_identical() {
    let design = paper_design(HoldPolicy::HoldLast);
    let mission = helix_in(Vector3::zeros(), 40);
    let a = design
        .run(&mission, &mut design.nmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    let mut with_zero = design.nmpc_loop(Outer::Lmpc).unwrap();
    with_zero
        .inner_mut()
        .set_estimated_disturbance(&SVector::zeros(), &SVector::zeros())
        .unwrap();
    let b = design.run(&mission, &mut with_zero).unwrap();
    assert_eq!(a.trace.x, b.trace.x);
    assert_eq!(a.trace.commanded, b.trace.commanded);
    // And a non-finite disturbance is refused.
    let mut l = design.nmpc_loop(Outer::Lmpc).unwrap();
    let nan = SVector::<f64, 5>::from_element(f64::NAN);
    assert!(
        l.inner_mut()
            .set_estimated_disturbance(&SVector::zeros(), &nan)
            .is_err()
    );
}

#[test]
fn the_vehicle_file_carries_the_estimator_with_field_path_errors() {
    use dual_loop::config::VehicleFile;
    let text = include_str!("data/bluerov2_heavy.toml");
    assert!(
        VehicleFile::from_toml(text)
            .unwrap()
            .estimator_settings()
            .unwrap()
            .is_none()
    );
    let with = format!(
        "{text}\n[estimator]\nvelocity_std = 0.01\nforce_walk = 0.05\n\
         disturbances = {{ current = \"horizontal\", force = true }}\n"
    );
    let file = VehicleFile::from_toml(&with).unwrap();
    let s = file.estimator_settings().unwrap().unwrap();
    assert_eq!((s.velocity_std, s.force_walk), (0.01, 0.05));
    assert_eq!(s.position_std, EstimatorSettings::default().position_std);
    // The settings fly: the BlueROV2's design from the same file, NZ = 12 + 2 + 6.
    let design = file.six_dof_design::<8>().unwrap();
    assert!(
        design
            .offset_free::<_, 20>(design.enmpc_loop(Outer::Lmpc).unwrap(), &s)
            .is_ok()
    );
    // A misspelt key and a bad value are named by their path.
    let typo = format!("{text}\n[estimator]\nvelocty_std = 0.01\n");
    let e = VehicleFile::from_toml(&typo).unwrap_err().to_string();
    assert!(e.contains("estimator") && e.contains("velocty_std"), "{e}");
    let bad = format!("{text}\n[estimator]\ncurrent_walk = 0.0\n");
    let e = VehicleFile::from_toml(&bad)
        .unwrap()
        .estimator_settings()
        .unwrap_err()
        .to_string();
    assert!(e.contains("estimator.current_walk"), "{e}");
    let kind = format!("{text}\n[estimator]\ndisturbances = {{ current = \"sideways\" }}\n");
    let e = VehicleFile::from_toml(&kind).unwrap_err().to_string();
    assert!(e.contains("estimator.disturbances"), "{e}");
}

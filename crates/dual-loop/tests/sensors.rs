//! The offset-free loop on sensors (DVL, AHRS, depth, a late acoustic fix with outliers)
//! instead of the measured state: tracking, consistency, the current, bad readings.

use dual_loop::vehicle::{
    EstimatorSettings, Sensed, SensorFaults, SensorReadings, SensorSimulator, SensorSuite,
};
use dual_loop::{
    DualLoopDesign, DualLoopSettings, EarthCurrent, Helix, HoldPolicy, OceanCurrent, Outer,
    PathMission,
};
use nalgebra::{Vector3, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{CurrentStates, DisturbanceStates, Rov5Dof};

type Suite5 = SensorSuite<5, 3, 4, 2>;

fn design() -> DualLoopDesign<Rov5Dof, 5, 10, 6> {
    let mut settings = DualLoopSettings::paper();
    settings.events.hold = HoldPolicy::HoldDecision;
    DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), settings).unwrap()
}

fn helix(current: Vector3<f64>, samples: usize) -> PathMission<Rov5Dof, Helix, 5> {
    PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
        .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
        .sample_time(0.5)
        .samples(samples)
        .current(OceanCurrent::EarthFixed(EarthCurrent::uniform(current)))
        .build()
        .unwrap()
}

/// The sensed loop of the 5-DOF ROV: the default suite and faults (5 % fix outliers), the
/// fix 1 s late.
fn sensed<const NZ: usize>(
    d: &DualLoopDesign<Rov5Dof, 5, 10, 6>,
    est: &EstimatorSettings,
    faults: SensorFaults,
    seed: u64,
) -> Sensed<dual_loop::EnmpcDualLoop<Rov5Dof, 5, 10>, Rov5Dof, 5, 10, NZ, 3, 4, 2> {
    let suite = Suite5::defaults(d.vehicle()).unwrap();
    let latency = suite.fix_latency_samples(0.5);
    let sim = SensorSimulator::new(suite, faults, 0.5, seed).unwrap();
    let inner = d
        .offset_free::<_, NZ>(d.enmpc_loop(Outer::Lmpc).unwrap(), est)
        .unwrap()
        .with_sensors(latency);
    Sensed::new(inner, sim)
}

#[test]
fn on_sensors_the_vehicle_tracks_its_estimate_and_the_error_is_the_navigations() {
    let d = design();
    let m = helix(Vector3::zeros(), 400);
    let measured = d
        .run(
            &m,
            &mut d
                .offset_free::<_, 17>(
                    d.enmpc_loop(Outer::Lmpc).unwrap(),
                    &EstimatorSettings::default(),
                )
                .unwrap(),
        )
        .unwrap();
    let mut s = sensed::<17>(
        &d,
        &EstimatorSettings::default(),
        SensorFaults::default(),
        7,
    );
    let r = d.run(&m, &mut s).unwrap();
    let (a, b) = (
        measured.stats_from(100.0).unwrap(),
        r.stats_from(100.0).unwrap(),
    );
    // Measured state: 0.6 mm. On sensors the error is the navigation's: a 0.3 m fix once
    // a second, dead-reckoned between fixes on a 1 cm/s DVL, leaves about 8 cm; the
    // vehicle holds its estimate's path far closer than that.
    assert!(a.avg < 0.002, "measured {a:?}");
    assert!(b.avg < 0.12 && b.max < 0.3, "sensors {b:?}");
    // Every outlier of 10 m was gated, and only those (5 % of 200 fixes, seeded).
    let outliers = s.sensors.outliers();
    assert!(outliers > 3, "{outliers}");
    assert_eq!(s.inner.filter_stats().rejected, outliers);
    assert_eq!(s.inner.restarts(), 0);
}

#[test]
fn the_estimator_is_consistent_and_finds_the_current_within_a_centimetre_per_second() {
    // Current-only disturbance states (NZ = 10 + 2), truth with the filter's own process
    // noise (the piecewise-constant acceleration it assumes, as a force M a on the plant),
    // 50 seeded runs of 100 s: the average NEES of the whole state stays inside its 95 %
    // band; the current estimate is within 1 cm/s after 60 s on average over the runs.
    let d = design();
    let current = Vector3::new(0.08, -0.06, 0.0);
    let est = EstimatorSettings {
        disturbances: DisturbanceStates {
            current: CurrentStates::Horizontal,
            force: false,
        },
        ..Default::default()
    };
    let m_diag = rov_model::FossenModel::mass(d.vehicle()).diagonal();
    let sigma = Vector5::from_fn(|i, _| {
        m_diag[i]
            * if i < 3 {
                est.acceleration_std
            } else {
                est.angular_acceleration_std
            }
    });
    let m = helix(current, 200);
    let runs = 50;
    let mut nees = vec![0.0; 200];
    let mut worst_current = 0.0f64;
    let mut mean_current = Vector3::zeros();
    for seed in 0..runs {
        let mut s = sensed::<12>(
            &d,
            &est,
            SensorFaults {
                fix_outlier_probability: 0.0,
                ..Default::default()
            },
            100 + seed,
        );
        let mut noise = dual_loop::GaussianDisturbance::new(sigma, 900 + seed).unwrap();
        let mut kept = Vec::with_capacity(200);
        let trace = d
            .simulation(&m, &mut s)
            .unwrap()
            .samples(200)
            .disturbance(&mut noise)
            .probe(|p| {
                kept.push((*p.inner.estimate(), *p.inner.covariance()));
                true
            })
            .run()
            .unwrap();
        assert_eq!(kept.len(), 200);
        for (k, (z, p)) in kept.iter().enumerate() {
            let x = trace.x[k];
            let truth =
                nalgebra::SVector::<f64, 12>::from_fn(
                    |i, _| {
                        if i < 10 { x[i] } else { current[i - 10] }
                    },
                );
            let mut e = z - truth;
            for i in 3..5 {
                e[i] = control_core::wrap_angle(e[i]);
            }
            nees[k] += e.dot(&((*p).try_inverse().unwrap() * e)) / runs as f64;
            if k >= 120 {
                let c = s.inner.model().earth_current(z);
                worst_current = worst_current.max((c - current).amax());
                mean_current += (c - current) / (80.0 * runs as f64);
            }
        }
    }
    let lo = state_estimation::chi2_quantile(12 * runs as usize, 0.025) / runs as f64;
    let hi = state_estimation::chi2_quantile(12 * runs as usize, 0.975) / runs as f64;
    let steady = &nees[40..];
    let mean = steady.iter().sum::<f64>() / steady.len() as f64;
    let inside = steady.iter().filter(|v| **v >= lo && **v <= hi).count();
    println!(
        "NEES mean {mean:.2}, band [{lo:.2}, {hi:.2}], {inside} of {} inside; worst current error after 60 s {worst_current}",
        steady.len()
    );
    assert!(
        mean >= lo && mean <= hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
    // Per sample the average is inside on 91 of 160 samples and below the band on the
    // rest: the filter is slightly conservative (its covariance a little larger than its
    // errors), never overconfident.
    assert!(
        steady.iter().all(|v| *v <= hi),
        "an overconfident sample: {steady:?}"
    );
    assert!(inside * 2 >= steady.len(), "{inside} of {}", steady.len());
    // The current after 60 s: unbiased to 1 cm/s over the runs; a single run's estimate
    // moves with the 40 N force noise by up to 3 cm/s.
    assert!(mean_current.amax() < 0.01, "bias {mean_current}");
    assert!(worst_current < 0.04, "worst {worst_current}");
}

#[test]
fn silent_sensors_and_bad_readings_never_put_a_nan_in_the_estimate() {
    let d = design();
    let m = helix(Vector3::new(0.0, 0.1, 0.0), 400);
    // No DVL for 60 s, and nothing at all for 10 s: the estimate widens and comes back.
    let faults = SensorFaults {
        dvl_dropouts: vec![(50.0, 110.0)],
        silent: vec![(150.0, 160.0)],
        ..Default::default()
    };
    let mut s = sensed::<17>(&d, &EstimatorSettings::default(), faults, 3);
    let r = d.run(&m, &mut s).unwrap();
    assert!(r.failure_count() == 0, "{r}");
    assert!(s.inner.estimate().iter().all(|v| v.is_finite()));
    assert!(r.stats_from(180.0).unwrap().avg < 0.15, "{r}");
    // A NaN reading is the estimator's typed error and leaves the estimate finite.
    let mut reading = SensorReadings::<3, 4, 2>::none();
    reading.dvl = Some(Vector3::new(f64::NAN, 0.0, 0.0));
    let mut reference = d.reference();
    reference.fill(&m, d.vehicle(), 0);
    let suite = s.sensors.suite().clone();
    assert!(
        s.inner
            .act_on_readings(&suite, &reading, &reference)
            .is_err()
    );
    assert!(s.inner.estimate().iter().all(|v| v.is_finite()));
    // A fix older than the snapshots kept is refused by name.
    let mut late = SensorReadings::<3, 4, 2>::none();
    late.fix = Some((nalgebra::Vector2::new(0.0, 6.0), 5));
    let e = s
        .inner
        .act_on_readings(&suite, &late, &reference)
        .unwrap_err();
    assert!(e.to_string().contains("older than the snapshots"), "{e}");
}

#[test]
fn sensors_that_do_not_fit_the_vehicle_are_refused() {
    let rov = Rov5Dof::paper();
    // A 5-DOF ROV has three translations and two rotations.
    assert!(SensorSuite::<5, 2, 4, 2>::defaults(&rov).is_err());
    assert!(SensorSuite::<5, 3, 6, 2>::defaults(&rov).is_err());
    assert!(SensorSuite::<5, 3, 4, 3>::defaults(&rov).is_err());
    let suite = Suite5::defaults(&rov).unwrap();
    let bad = SensorFaults {
        fix_outlier_probability: 1.5,
        ..Default::default()
    };
    assert!(SensorSimulator::new(suite.clone(), bad, 0.5, 1).is_err());
    assert!(rov_model::Dvl::<5, 3>::new(&rov_model::FossenModel::dofs(&rov), -0.01, 0.2).is_err());
    assert!(
        rov_model::AcousticFix::<5, 2>::new(&rov_model::FossenModel::dofs(&rov), 0.3, 1.0, -1.0)
            .is_err()
    );
}

#[test]
fn a_trigger_floor_from_the_estimates_covariance_saves_solves_on_sensors() {
    // On sensors the estimated velocity is no better than the DVL's 1 cm/s, so the
    // paper's sigma of 1 cm/s fires on nearly every sample. With the floor at 3 standard
    // deviations of the estimate the trigger holds most samples, and the vehicle tracks
    // as well: its error is the navigation's, not the trigger's.
    let d = design();
    let m = helix(Vector3::new(0.0, 0.1, 0.0), 400);
    let run = |gain: f64| {
        let est = EstimatorSettings {
            trigger_std_gain: gain,
            ..Default::default()
        };
        let mut s = sensed::<17>(&d, &est, SensorFaults::default(), 7);
        let r = d.run(&m, &mut s).unwrap();
        // The threshold in force is k sqrt(P_uu + P_vv + P_ww) of the last estimate (the
        // trigger watches u, v, w: x components 5, 6, 7), or sigma where that is larger.
        let p = s.inner.covariance();
        let floor = gain * (p[(5, 5)] + p[(6, 6)] + p[(7, 7)]).sqrt();
        let threshold = s.inner.inner().inner().trigger().threshold();
        approx::assert_relative_eq!(threshold, floor.max(0.01), max_relative = 1e-12);
        (r.stats_from(100.0).unwrap(), r.solves)
    };
    let (plain, plain_solves) = run(0.0);
    let (floored, floored_solves) = run(3.0);
    assert!(plain_solves > 350, "gain 0: {plain_solves} solves of 400");
    assert!(
        floored_solves < plain_solves / 2,
        "gain 3: {floored_solves} solves, gain 0: {plain_solves}"
    );
    assert!(
        (floored.avg - plain.avg).abs() < 0.1 * plain.avg,
        "tracking: gain 3 {floored:?}, gain 0 {plain:?}"
    );
    assert!(floored.max < 0.3, "{floored:?}");

    // A negative or non-finite gain is refused by name, in the settings and in a file.
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let est = EstimatorSettings {
            trigger_std_gain: bad,
            ..Default::default()
        };
        let err = est.validate().unwrap_err().to_string();
        assert!(err.contains("estimator.trigger_std_gain"), "{err}");
    }
    #[cfg(feature = "files")]
    {
        let text = include_str!("data/paper_rov.toml");
        let file = |gain: &str| {
            dual_loop::config::VehicleFile::from_toml(&format!(
                "{text}\n[estimator]\ntrigger_std_gain = {gain}\n"
            ))
            .unwrap()
            .estimator_settings()
        };
        assert_eq!(file("3.0").unwrap().unwrap().trigger_std_gain, 3.0);
        let err = file("-1.0").unwrap_err().to_string();
        assert!(err.contains("estimator.trigger_std_gain"), "{err}");
    }
}

//! Declared DOF meanings: a 3-DOF surface vessel, the paper's 5-DOF ROV and the 6-DOF
//! BlueROV2 Heavy through the same design, missions, metrics and checks; design-time
//! checks and runs that fail.

#[path = "common/four_dof.rs"]
mod four_dof;
#[path = "common/vessel.rs"]
mod vessel;

use control_core::{DofSet, Policy};
use dual_loop::training::{DaggerSettings, train_outer_dnn};
use dual_loop::{
    DualLoopDesign, DualLoopSettings, Error, HelixSampler, Mission, Outer, Setpoint, SolvedLast,
    StationKeeping, TrackingReference,
};
use nalgebra::SVector;
use rov_alloc::ThrusterLayout;
use rov_model::{FossenModel, OceanCurrent, Rov5Dof, Rov6Dof};
use std::f64::consts::{FRAC_PI_2, PI};
use vessel::Vessel;

/// The DP box: four corners of a square at `depth`, a 90 deg heading turn at each, 30 s
/// moves and 40 s holds.
fn dp_box<V: FossenModel<N> + Clone, const N: usize>(
    vehicle: V,
    side: f64,
    depth: f64,
) -> StationKeeping<V, N> {
    let corner = |x: f64, y: f64, psi: f64| Setpoint {
        position: [x, y, depth],
        heading: psi,
        move_time: 30.0,
        hold_time: 40.0,
    };
    let mut start = SVector::<f64, N>::zeros();
    vehicle
        .dofs()
        .set_position(start.as_mut_slice(), [0.0, 0.0, depth]);
    StationKeeping::builder(
        "dp-box",
        vehicle,
        vec![
            corner(side, 0.0, 0.0),
            corner(side, side, FRAC_PI_2),
            corner(0.0, side, PI),
            corner(0.0, 0.0, -FRAC_PI_2),
        ],
    )
    .start(start)
    .sample_time(0.5)
    .build()
    .unwrap()
}

/// Worst average and maximum position error over the holds (their last 30 s), and the
/// worst heading error there (rad).
fn hold_errors<V: FossenModel<N> + Clone, const N: usize, const NX: usize>(
    mission: &StationKeeping<V, N>,
    r: &dual_loop::MissionResult<NX, N>,
) -> (f64, f64, f64) {
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for (a, b) in mission.hold_windows() {
        let s = r.stats(a + 10.0, b).unwrap();
        let h = r.heading_stats(a + 10.0, b).unwrap();
        worst = (worst.0.max(s.avg), worst.1.max(s.max), worst.2.max(h.max));
    }
    worst
}

#[test]
fn a_surface_vessel_holds_a_dp_box_with_derived_settings_on_the_first_run() {
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    // The yaw limits are the rotation's (rad/s), not a linear velocity's.
    assert!(
        settings.velocity_limit[2] < 0.5,
        "{}",
        settings.velocity_limit
    );
    let design = DualLoopDesign::new(ship.clone(), Vessel::layout(), settings).unwrap();
    let mission = dp_box(ship, 2.0, 0.0);
    // The components mean what the vessel says: [x, y, psi], no depth.
    let at_second_hold = mission.desired_pose(2 * 120);
    assert_eq!(
        (at_second_hold[0], at_second_hold[1], at_second_hold[2]),
        (2.0, 2.0, FRAC_PI_2)
    );
    let r = design
        .run(&mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    assert_eq!(r.failure_count(), 0, "{r}");
    assert_eq!(r.heading_error.len(), r.position_error.len());
    let (avg, max, heading) = hold_errors(&mission, &r);
    assert!(avg < 0.005 && max < 0.02, "holds: avg {avg} max {max}\n{r}");
    assert!(heading < 1f64.to_radians(), "heading {heading} rad");
    // The trigger watches surge and sway: holding still saves solves.
    assert!(r.solves < r.samples() * 9 / 10, "{r}");
    assert!(r.to_string().contains("0 failures"), "{r}");
}

/// Runs the DP box with LMPC + ENMPC and checks the holds: no failure, average and
/// maximum error, heading error (rad).
fn holds_the_box<V, const N: usize, const NX: usize, const M: usize>(
    design: &DualLoopDesign<V, N, NX, M>,
    mission: &StationKeeping<V, N>,
    (max_avg, max_max, max_heading): (f64, f64, f64),
) where
    V: FossenModel<N> + Clone,
    nalgebra::Const<N>: rov_model::StateSize<NX>,
{
    let r = design
        .run(mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap();
    let (avg, max, heading) = hold_errors(mission, &r);
    assert_eq!(r.failure_count(), 0, "{r}");
    assert!(
        avg < max_avg && max < max_max,
        "holds: avg {avg} max {max}\n{r}"
    );
    assert!(heading < max_heading, "heading {heading} rad\n{r}");
}

#[test]
fn the_same_box_runs_on_a_4_dof_vehicle_the_paper_rov_and_the_bluerov2() {
    // A 4-DOF vehicle (surge, sway, heave, yaw) with derived settings, 2 m down.
    let four = four_dof::FourDof::new();
    let layout = four_dof::FourDof::layout();
    let settings = DualLoopSettings::for_vehicle(&four, &layout, 0.5).unwrap();
    let design = DualLoopDesign::new(four.clone(), layout, settings).unwrap();
    let mission = dp_box(four, 2.0, 2.0);
    assert_eq!(
        mission.desired_pose(0)[2],
        2.0,
        "depth is the heave component"
    );
    assert_eq!(
        mission.desired_pose(2 * 120)[3],
        FRAC_PI_2,
        "yaw is the fourth"
    );
    holds_the_box(&design, &mission, (0.01, 0.05, 2f64.to_radians()));

    // The paper's ROV with the paper's settings, 2 m down.
    let rov = Rov5Dof::paper();
    let paper = DualLoopSettings::paper();
    let design = DualLoopDesign::new(rov.clone(), ThrusterLayout::paper(), paper).unwrap();
    let mission = dp_box(rov, 2.0, 2.0);
    assert_eq!(
        mission.desired_pose(0)[2],
        2.0,
        "depth is the heave component"
    );
    assert_eq!(
        mission.desired_pose(2 * 120)[4],
        FRAC_PI_2,
        "yaw is the fifth"
    );
    holds_the_box(&design, &mission, (0.01, 0.05, 2f64.to_radians()));

    // The BlueROV2 Heavy (6 DOF, roll included) with settings derived from it.
    let heavy = Rov6Dof::bluerov2_heavy();
    let layout = ThrusterLayout::bluerov2_heavy();
    let settings = DualLoopSettings::for_vehicle(&heavy, &layout, 0.5).unwrap();
    let design = DualLoopDesign::new(heavy.clone(), layout, settings).unwrap();
    let mission = dp_box(heavy, 2.0, 2.0);
    assert_eq!(
        mission.desired_pose(2 * 120)[5],
        FRAC_PI_2,
        "yaw is the sixth"
    );
    holds_the_box(&design, &mission, (0.01, 0.05, 2f64.to_radians()));
}

#[test]
fn the_paper_defaults_on_a_small_vessel_are_refused_at_design_time_naming_the_setting() {
    // The paper's settings are for a 4-tonne ROV: on a 24 kg vessel with 1-2 N thrusters
    // the terminal set cannot be reached from one increment (every sample would fail).
    let err = DualLoopDesign::new(
        Vessel::cybership2(),
        Vessel::layout(),
        DualLoopSettings::default(),
    )
    .unwrap_err();
    match &err {
        Error::Design { field, reason } => {
            assert_eq!(*field, "increment_limit");
            assert!(
                reason.contains("terminal set") && reason.contains("sway v"),
                "{reason}"
            );
            assert!(reason.contains("for_vehicle"), "{reason}");
        }
        other => panic!("expected a design error, got {other}"),
    }
}

#[test]
fn a_mission_at_another_sample_time_is_refused() {
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    let design = DualLoopDesign::new(ship.clone(), Vessel::layout(), settings).unwrap();
    let mut mission = dp_box(ship, 1.0, 0.0);
    mission.ts = 0.25;
    let err = design
        .run(&mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap())
        .unwrap_err();
    assert!(
        matches!(err, Error::SampleTimeMismatch { mission_ts, design_ts, .. }
            if mission_ts == 0.25 && design_ts == 0.5),
        "{err}"
    );
}

/// A controller that fails on every sample after the first `ok` ones.
struct Failing {
    calls: usize,
    ok: usize,
}

impl Policy for Failing {
    type Obs = SVector<f64, 6>;
    type Ref = TrackingReference<3, 6>;
    type Out = SVector<f64, 3>;
    type Error = Error;
    fn act(&mut self, _x: &SVector<f64, 6>, _r: &Self::Ref) -> Result<SVector<f64, 3>, Error> {
        self.calls += 1;
        if self.calls <= self.ok {
            Ok(SVector::zeros())
        } else {
            Err(Error::Worker("the test's solver gave up"))
        }
    }
}

impl SolvedLast for Failing {
    fn solved_last(&self) -> bool {
        true
    }
}

#[test]
fn a_run_that_fails_most_samples_is_an_error_that_keeps_its_trace() {
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    let design = DualLoopDesign::new(ship.clone(), Vessel::layout(), settings).unwrap();
    let mission = dp_box(ship, 1.0, 0.0);
    let n = mission.sample_count();
    let stopped = design
        .run_keeping_trace(&mission, &mut Failing { calls: 0, ok: 10 })
        .unwrap_err();
    match stopped.error {
        Error::RunFailed {
            failures,
            samples,
            first_sample,
            ..
        } => {
            assert_eq!((failures, samples, first_sample), (n - 10, n, 10));
        }
        ref other => panic!("expected RunFailed, got {other}"),
    }
    assert_eq!(
        stopped.trace.t.len(),
        n,
        "the whole trace comes with the error"
    );
    // Within the allowed share a run is a result, and its failures are printed.
    let ok = n - n / 50;
    let r = design.run(&mission, &mut Failing { calls: 0, ok }).unwrap();
    assert_eq!(r.failure_count(), n - ok);
    assert!(
        r.to_string().contains(&format!("{} failures", n - ok)),
        "{r}"
    );
}

#[test]
fn dagger_refuses_to_learn_from_a_failing_teacher() {
    // A cross current of up to 0.3 m/s pushes the vessel beyond its sway limit (it has
    // 0.8 N of sway thrust): the teacher's hard velocity box is infeasible on most samples.
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    let design = DualLoopDesign::new(ship.clone(), Vessel::layout(), settings).unwrap();
    let missions = HelixSampler {
        samples: 80,
        current_speed: 0.3,
        ..Default::default()
    }
    .missions(&ship, 2, 5);
    let settings = DaggerSettings {
        hidden_width: 8,
        hidden_layers: 1,
        rounds: 1,
        train: nn_infer::train::TrainSettings {
            epochs: 2,
            ..DaggerSettings::default().train
        },
        ..Default::default()
    };
    let err = train_outer_dnn(&design, &missions, &settings).unwrap_err();
    match err {
        Error::TeacherFailed {
            round,
            failures,
            samples,
            ..
        } => {
            assert_eq!(round, 0);
            assert!(failures * 20 > samples, "{failures} of {samples}");
        }
        other => panic!("expected TeacherFailed, got {other}"),
    }
}

#[test]
fn dof_sets_say_what_each_component_is() {
    assert_eq!(Vessel::cybership2().dofs(), DofSet::SURFACE);
    assert_eq!(Rov5Dof::paper().dofs().heading(), Some(4));
    assert_eq!(Rov6Dof::bluerov2_heavy().dofs().depth(), Some(2));
    assert_eq!(DofSet::SURFACE.depth(), None);
    let lin: Vec<usize> = DofSet::SURFACE.linear().collect();
    assert_eq!(lin, [0, 1]);
}

#[test]
fn a_failed_inner_solve_goes_down_the_fallback_chain_and_says_which_level_acted() {
    use dual_loop::{InnerFallback, InnerOutcome};
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    let design = DualLoopDesign::new(ship, Vessel::layout(), settings.clone()).unwrap();
    // A desired surge ten increments away: the terminal set cannot be reached in the
    // horizon (the design check asks for one increment only).
    let (eta, nu) = (SVector::zeros(), SVector::zeros());
    let nu_d = SVector::<f64, 3>::new(10.0 * settings.increment_limit[0], 0.0, 0.0);
    let polytope = design.polytope().clone();

    let mut inner = design.inner_nmpc().unwrap();
    let tau = inner.force(&eta, &nu, &nu_d).unwrap();
    assert!(
        matches!(
            inner.last_outcome(),
            Some(InnerOutcome::WithoutTerminalSet(_))
        ),
        "{:?}",
        inner.last_outcome()
    );
    assert!(polytope.contains(&tau, 1e-9) && tau[0] > 0.0, "{tau}");
    assert!(inner.solved_last());

    let only_gain = DualLoopSettings {
        inner_fallback: InnerFallback {
            without_terminal_set: false,
            terminal_gain: true,
        },
        ..settings.clone()
    };
    let mut inner = design
        .with_settings(only_gain)
        .unwrap()
        .inner_nmpc()
        .unwrap();
    let tau = inner.force(&eta, &nu, &nu_d).unwrap();
    assert_eq!(inner.last_outcome(), Some(InnerOutcome::TerminalGain));
    assert!(!inner.solved_last(), "the gain solves nothing");
    // K e pushes towards nu_d and stays in the polytope (on its boundary here).
    assert!(tau[0] > 0.0 && polytope.contains(&tau, 1e-9), "{tau}");
    assert!(
        polytope.margin(&tau).abs() < 1e-9,
        "scaled onto the boundary: {tau}"
    );

    let none = DualLoopSettings {
        inner_fallback: InnerFallback::NONE,
        ..settings
    };
    let mut inner = design.with_settings(none).unwrap().inner_nmpc().unwrap();
    let err = inner.force(&eta, &nu, &nu_d).unwrap_err();
    assert!(matches!(err, Error::Infeasible { .. }), "{err}");
    assert_eq!(inner.last_outcome(), None);
}

#[test]
fn station_keeping_moves_smoothly_turns_the_short_way_and_refuses_bad_set_points() {
    let ship = Vessel::cybership2();
    let sp = |x: f64, psi: f64| Setpoint {
        position: [x, 0.0, 7.0], // a vessel has no depth: z is not represented
        heading: psi,
        move_time: 10.0,
        hold_time: 5.0,
    };
    // From psi = 3.0 to -3.0 rad: the short way is +0.28 rad through pi, not -6 rad.
    let start = SVector::<f64, 3>::new(0.0, 0.0, 3.0);
    let m = StationKeeping::builder("turn", ship.clone(), vec![sp(2.0, -3.0)])
        .start(start)
        .sample_time(0.5)
        .build()
        .unwrap();
    assert_eq!(m.sample_count(), 30);
    let end = m.desired_pose(29);
    assert!((end[2] - (2.0 * PI - 3.0)).abs() < 1e-12, "{end}");
    // At rest at both ends of the move, the peak speed 1.5 x the mean at mid-move.
    assert_eq!(m.desired_body_velocity(0), SVector::<f64, 3>::zeros());
    assert!(m.desired_body_velocity(20).norm() < 1e-12);
    let mid = m.desired_body_velocity(10);
    assert!(
        (mid.rows(0, 2).norm() - 1.5 * 2.0 / 10.0).abs() < 1e-12,
        "{mid}"
    );
    // The position over the move is monotone (no overshoot in the reference).
    let xs: Vec<f64> = (0..=20).map(|k| m.desired_pose(k)[0]).collect();
    assert!(xs.windows(2).all(|w| w[1] >= w[0]));
    for bad in [
        Setpoint {
            move_time: 0.0,
            ..sp(1.0, 0.0)
        },
        Setpoint {
            hold_time: -1.0,
            ..sp(1.0, 0.0)
        },
        Setpoint {
            heading: f64::NAN,
            ..sp(1.0, 0.0)
        },
        Setpoint {
            position: [f64::INFINITY, 0.0, 0.0],
            ..sp(1.0, 0.0)
        },
    ] {
        let err = StationKeeping::builder("bad", ship.clone(), vec![bad])
            .start(start)
            .sample_time(0.5)
            .build()
            .unwrap_err();
        assert!(matches!(err, Error::InvalidSetting { .. }), "{err}");
    }
    assert!(matches!(
        StationKeeping::builder("none", ship.clone(), vec![])
            .start(start)
            .sample_time(0.5)
            .build(),
        Err(Error::Size { .. })
    ));
    // The sample time is required and checked; the start defaults to the first set point.
    let field = |r: Result<StationKeeping<Vessel, 3>, Error>| match r {
        Err(Error::InvalidSetting { field, .. }) => field,
        other => panic!("expected InvalidSetting, got {:?}", other.map(|m| m.name)),
    };
    let b = || StationKeeping::builder("turn", ship.clone(), vec![sp(2.0, -3.0)]);
    assert_eq!(field(b().build()), "sample_time");
    assert_eq!(field(b().sample_time(-1.0).build()), "sample_time");
    let on_first = b().sample_time(0.5).build().unwrap();
    assert_eq!(
        on_first.start_pose(),
        SVector::<f64, 3>::new(2.0, 0.0, -3.0)
    );
    #[allow(deprecated)] // the old signature, kept for a release: the same mission
    let positional = StationKeeping::new(
        "turn",
        ship.clone(),
        start,
        vec![sp(2.0, -3.0)],
        OceanCurrent::None,
        0.5,
    )
    .unwrap();
    let built = b().start(start).sample_time(0.5).build().unwrap();
    assert_eq!(positional.sample_count(), built.sample_count());
    assert_eq!(positional.hold_windows(), built.hold_windows());
    for k in 0..positional.sample_count() {
        assert_eq!(positional.desired_pose(k), built.desired_pose(k));
        assert_eq!(
            positional.desired_body_velocity(k),
            built.desired_body_velocity(k)
        );
    }
}

#[test]
fn the_dnn_outer_loop_is_held_to_the_increment_and_velocity_limits() {
    use dual_loop::{OuterDnn, TrackingReference};
    use nn_infer::{Activation, Mlp};
    let ship = Vessel::cybership2();
    let mut settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    settings.velocity_limit = SVector::<f64, 3>::new(0.01, 0.01, 0.02);
    // An untrained network: its outputs are whatever its random weights give.
    let mlp = Mlp::random(&[12, 16, 3], Activation::Relu, Activation::Identity, 3).unwrap();
    let mut dnn = OuterDnn::<_, 3, 6>::new(ship, mlp, &settings).unwrap();
    let mut reference = TrackingReference::<3, 6>::for_settings(&settings);
    for (k, p) in reference.poses.iter_mut().enumerate() {
        *p = SVector::<f64, 3>::new(5.0 + k as f64, -4.0, 1.0); // far away: big outputs
    }
    for nu in [
        SVector::<f64, 3>::zeros(),
        SVector::<f64, 3>::new(0.008, -0.009, 0.01),
        SVector::<f64, 3>::new(0.05, 0.0, -0.1), // pushed beyond the box
    ] {
        let x = SVector::<f64, 6>::from_fn(|i, _| if i < 3 { 0.0 } else { nu[i - 3] });
        let dnu = dnn.act(&x, &reference).unwrap();
        for i in 0..3 {
            let (d, v) = (settings.increment_limit[i], settings.velocity_limit[i]);
            assert!(dnu[i].abs() <= d + 1e-15, "increment {i}: {dnu}");
            let next = nu[i] + dnu[i];
            if nu[i].abs() <= v {
                assert!(next.abs() <= v + 1e-15, "velocity {i}: {next}");
            } else {
                assert!(next.abs() < nu[i].abs(), "back towards the box {i}: {next}");
            }
        }
    }
}

/// The vessel with a kinematics that breaks past a heading of 1 rad: singular (a zero yaw
/// row) or failing, to stand for a user's vehicle whose J(eta) has a singular pose.
#[derive(Clone)]
struct BrokenKinematics {
    ship: Vessel,
    fail: bool,
}

impl FossenModel<3> for BrokenKinematics {
    fn dofs(&self) -> DofSet<3> {
        self.ship.dofs()
    }
    fn mass(&self) -> &nalgebra::Matrix3<f64> {
        self.ship.mass()
    }
    fn mass_inverse(&self) -> &nalgebra::Matrix3<f64> {
        self.ship.mass_inverse()
    }
    fn coriolis_rigid(&self, nu: &nalgebra::Vector3<f64>) -> nalgebra::Matrix3<f64> {
        self.ship.coriolis_rigid(nu)
    }
    fn coriolis_added(&self, nu: &nalgebra::Vector3<f64>) -> nalgebra::Matrix3<f64> {
        self.ship.coriolis_added(nu)
    }
    fn damping(&self, nu: &nalgebra::Vector3<f64>) -> nalgebra::Matrix3<f64> {
        self.ship.damping(nu)
    }
    fn restoring(&self, eta: &nalgebra::Vector3<f64>) -> nalgebra::Vector3<f64> {
        self.ship.restoring(eta)
    }
    fn kinematics(
        &self,
        eta: &nalgebra::Vector3<f64>,
    ) -> Result<nalgebra::Matrix3<f64>, control_core::Error> {
        let mut j = self.ship.kinematics(eta)?;
        if eta[2] > 1.0 {
            if self.fail {
                return Err(control_core::Error::OutOfDomain {
                    what: "test heading",
                    value: eta[2],
                    reason: "this vehicle's kinematics stop at 1 rad",
                });
            }
            j.row_mut(2).fill(0.0);
        }
        Ok(j)
    }
}

#[test]
fn a_reference_that_does_not_exist_is_refused_before_the_run_naming_the_sample() {
    // Before: J(eta_d)^-1 fell back to the identity without a word (a singular or failing
    // J), and a path's NaN reached the controllers.
    for fail in [false, true] {
        let v = BrokenKinematics {
            ship: Vessel::cybership2(),
            fail,
        };
        let settings = DualLoopSettings::for_vehicle(&v, &Vessel::layout(), 0.5).unwrap();
        let design = DualLoopDesign::new(v.clone(), Vessel::layout(), settings).unwrap();
        let mission = dp_box(v.clone(), 2.0, 0.0);
        // The first sample whose heading passes 1 rad (the second corner's turn).
        let first = (0..mission.sample_count())
            .find(|&k| mission.desired_pose(k)[2] > 1.0)
            .unwrap();
        assert!(
            mission
                .desired_body_velocity(first)
                .iter()
                .all(|x| x.is_nan())
        );
        match design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc).unwrap()) {
            Err(Error::Reference {
                mission: name,
                sample,
                reason,
            }) => {
                assert_eq!(name, "dp-box");
                assert_eq!(sample, first);
                let expect = if fail {
                    "kinematics J(eta_d) failed"
                } else {
                    "singular"
                };
                assert!(reason.contains(expect), "{reason}");
            }
            other => panic!(
                "expected Error::Reference, got {:?}",
                other.map(|r| r.to_string())
            ),
        }
    }
    // A path that returns NaN from t = 10 s on.
    struct Broken;
    impl dual_loop::Path for Broken {
        fn position(&self, t: f64) -> [f64; 3] {
            if t >= 10.0 {
                [f64::NAN, 0.0, 0.0]
            } else {
                [0.1 * t, 0.0, 0.0]
            }
        }
        fn velocity(&self, _t: f64) -> [f64; 3] {
            [0.1, 0.0, 0.0]
        }
    }
    let ship = Vessel::cybership2();
    let settings = DualLoopSettings::for_vehicle(&ship, &Vessel::layout(), 0.5).unwrap();
    let design = DualLoopDesign::new(ship.clone(), Vessel::layout(), settings).unwrap();
    let m = dual_loop::PathMission::builder("nan-path", ship, Broken)
        .start(SVector::zeros())
        .sample_time(0.5)
        .samples(60)
        .build()
        .unwrap();
    match design.run(&m, &mut design.enmpc_loop(Outer::Lmpc).unwrap()) {
        Err(Error::Reference { sample, reason, .. }) => {
            assert_eq!(sample, 20);
            assert!(
                reason.contains("desired pose component 0 is NaN"),
                "{reason}"
            );
        }
        other => panic!(
            "expected Error::Reference, got {:?}",
            other.map(|r| r.to_string())
        ),
    }
}

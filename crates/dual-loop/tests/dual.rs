//! Composition, simulator behaviour and metrics against hand computations.

use approx::assert_relative_eq;
use control_core::{ContinuousDynamics, Error as CoreError, Policy};
use dual_loop::metrics::{
    distance_series, inter_event_times, mean_abs, total_variation, window_stats,
};
use dual_loop::{
    Actuator, ClosedLoop, Disturbance, DualLoop, GaussianDisturbance, IncrementOnMeasured,
    SimError, SimSettings,
};
use nalgebra::{Vector1, Vector2};

/// x' = -x + u (scalar, as a 1-state plant).
struct Decay;
impl ContinuousDynamics<1, 1> for Decay {
    fn derivative(
        &self,
        x: &Vector1<f64>,
        u: &Vector1<f64>,
        _t: f64,
    ) -> Result<Vector1<f64>, CoreError> {
        Ok(-x + u)
    }
}

/// Commands a constant, failing on chosen calls.
struct Flaky {
    calls: usize,
    fail_on: Vec<usize>,
}
impl Policy for Flaky {
    type Obs = Vector1<f64>;
    type Ref = f64;
    type Out = Vector1<f64>;
    type Error = String;
    fn act(&mut self, _x: &Vector1<f64>, r: &f64) -> Result<Vector1<f64>, String> {
        self.calls += 1;
        if self.fail_on.contains(&(self.calls - 1)) {
            return Err(format!("solver failed on call {}", self.calls - 1));
        }
        Ok(Vector1::new(*r + self.calls as f64))
    }
}

fn sim(samples: usize) -> ClosedLoop<Decay, 1, 1> {
    ClosedLoop::new(
        Decay,
        SimSettings {
            dt: 0.5,
            substeps: 10,
            samples,
        },
    )
    .unwrap()
}

#[test]
fn zero_order_hold_matches_the_exact_solution() {
    // Constant u = 1 from x = 0: x(t) = 1 - e^-t.
    struct One;
    impl Policy for One {
        type Obs = Vector1<f64>;
        type Ref = ();
        type Out = Vector1<f64>;
        type Error = String;
        fn act(&mut self, _: &Vector1<f64>, _: &()) -> Result<Vector1<f64>, String> {
            Ok(Vector1::new(1.0))
        }
    }
    let trace = sim(20)
        .runner(Vector1::zeros(), &mut One)
        .observe(Vector1::zeros(), |x, _, _, o| *o = *x)
        .reference((), |_, _, _| {})
        .run()
        .unwrap();
    assert_eq!(trace.x.len(), 21);
    assert_eq!(trace.t[3], 1.5);
    assert_relative_eq!(trace.x[20][0], 1.0 - (-10.0f64).exp(), epsilon = 1e-9);
    assert_eq!(trace.solves(), 20);
}

#[test]
fn failed_calls_hold_the_previous_command_and_are_counted() {
    let mut p = Flaky {
        calls: 0,
        fail_on: vec![0, 3, 4],
    };
    let trace = sim(6)
        .runner(Vector1::zeros(), &mut p)
        .observe(Vector1::zeros(), |x, _, _, o| *o = *x)
        .reference(10.0, |_, _, r| *r = 10.0)
        .run()
        .unwrap();
    let cmds: Vec<f64> = trace.commanded.iter().map(|u| u[0]).collect();
    // Call 0 fails -> zero; calls 1, 2 -> 12, 13; calls 3, 4 fail -> hold 13; call 5 -> 16.
    assert_eq!(cmds, vec![0.0, 12.0, 13.0, 13.0, 13.0, 16.0]);
    assert_eq!(trace.failures.len(), 3);
    assert_eq!(
        trace.failures[1],
        (3, "solver failed on call 3".to_string())
    );
    assert_eq!(trace.steps.iter().filter(|s| s.failed).count(), 3);
    assert_eq!(trace.solves(), 3);
}

#[test]
fn actuator_limits_what_reaches_the_plant() {
    struct Saturate;
    impl Actuator<1> for Saturate {
        type Error = std::convert::Infallible;
        fn channels(&self) -> usize {
            2
        }
        fn actuate(
            &mut self,
            c: &Vector1<f64>,
            ch: &mut [f64],
        ) -> Result<Vector1<f64>, Self::Error> {
            let u = c[0].clamp(-1.0, 1.0);
            ch[0] = u / 2.0;
            ch[1] = u / 2.0;
            Ok(Vector1::new(u))
        }
    }
    let mut p = Flaky {
        calls: 0,
        fail_on: vec![],
    };
    let trace = sim(3)
        .runner(Vector1::zeros(), &mut p)
        .actuator(&mut Saturate)
        .observe(Vector1::zeros(), |x, _, _, o| *o = *x)
        .reference(10.0, |_, _, r| *r = 10.0)
        .run()
        .unwrap();
    assert_eq!(trace.realised[0][0], 1.0);
    assert_eq!(trace.actuators[2], vec![0.5, 0.5]);
}

#[test]
fn gaussian_disturbance_has_the_stated_spread_and_is_seeded() {
    let mut d = GaussianDisturbance::new(Vector2::new(40.0, 0.0), 7).unwrap();
    let draws: Vec<Vector2<f64>> = (0..20_000).map(|k| d.at(k, 0.0)).collect();
    let mean = draws.iter().map(|v| v[0]).sum::<f64>() / draws.len() as f64;
    let sd = (draws.iter().map(|v| (v[0] - mean).powi(2)).sum::<f64>() / draws.len() as f64).sqrt();
    assert!(
        mean.abs() < 1.0 && (sd - 40.0).abs() < 1.0,
        "mean {mean}, sd {sd}"
    );
    assert!(draws.iter().all(|v| v[1] == 0.0));
    let mut again = GaussianDisturbance::new(Vector2::new(40.0, 0.0), 7).unwrap();
    assert_eq!(again.at(0, 0.0), draws[0]);
    assert!(GaussianDisturbance::new(Vector2::new(-1.0, 0.0), 1).is_err());
}

#[test]
fn a_diverging_plant_stops_the_run_with_the_sample() {
    struct Blowup;
    impl ContinuousDynamics<1, 1> for Blowup {
        fn derivative(
            &self,
            x: &Vector1<f64>,
            _u: &Vector1<f64>,
            _t: f64,
        ) -> Result<Vector1<f64>, CoreError> {
            Ok(x.map(|v| v * v))
        }
    }
    let s = ClosedLoop::new(
        Blowup,
        SimSettings {
            dt: 0.5,
            substeps: 1,
            samples: 50,
        },
    )
    .unwrap();
    let mut p = Flaky {
        calls: 0,
        fail_on: vec![],
    };
    let err = s
        .runner(Vector1::new(1.0), &mut p)
        .observe(Vector1::zeros(), |x, _, _, o| *o = *x)
        .reference(0.0, |_, _, _| {})
        .run()
        .unwrap_err();
    assert!(matches!(err, SimError::Plant { .. }), "{err}");
    assert!(err.to_string().contains("sample"), "{err}");
    // The same run keeps what it recorded before the failure.
    let mut p = Flaky {
        calls: 0,
        fail_on: vec![],
    };
    let stopped = s
        .runner(Vector1::new(1.0), &mut p)
        .observe(Vector1::zeros(), |x, _, _, o| *o = *x)
        .reference(0.0, |_, _, _| {})
        .run_keeping_trace()
        .unwrap_err();
    let SimError::Plant { sample, .. } = stopped.error else {
        panic!("{}", stopped.error)
    };
    // x' = x^2 from 1 blows up at t = 1 s: the samples before it are all there, each
    // finite, and the trace's lengths agree (states x_0..x_k for a failure at sample k).
    assert!(sample >= 1, "{sample}");
    assert_eq!(stopped.trace.t.len(), sample);
    assert_eq!(stopped.trace.x.len(), sample + 1);
    assert!(
        stopped
            .trace
            .x
            .iter()
            .all(|x| x[0].is_finite() && x[0] >= 1.0)
    );
    assert!(
        ClosedLoop::new(
            Decay,
            SimSettings {
                dt: 0.0,
                substeps: 1,
                samples: 1
            }
        )
        .is_err()
    );
    assert!(
        ClosedLoop::new(
            Decay,
            SimSettings {
                dt: 0.5,
                substeps: 1,
                samples: 0
            }
        )
        .is_err()
    );
}

#[test]
fn composition_and_increment_adapter() {
    struct Outer;
    impl Policy for Outer {
        type Obs = Vector2<f64>;
        type Ref = f64;
        type Out = f64;
        type Error = String;
        fn act(&mut self, x: &Vector2<f64>, r: &f64) -> Result<f64, String> {
            Ok(0.1 * (r - x[0]))
        }
    }
    struct Inner;
    impl Policy for Inner {
        type Obs = Vector2<f64>;
        type Ref = f64;
        type Out = f64;
        type Error = String;
        fn act(&mut self, x: &Vector2<f64>, v: &f64) -> Result<f64, String> {
            if v.is_nan() {
                Err("bad reference".into())
            } else {
                Ok(3.0 * (v - x[1]))
            }
        }
    }
    // nu_d = nu + dnu: with x = [pos, vel] = [1, 0.5] and r = 3, dnu = 0.2, nu_d = 0.7.
    let outer = IncrementOnMeasured::new(Outer, |x: &Vector2<f64>| x[1]);
    let mut cascade = DualLoop::new(outer, Inner);
    let u = cascade.act(&Vector2::new(1.0, 0.5), &3.0).unwrap();
    assert_relative_eq!(
        *cascade.last_inner_reference().unwrap(),
        0.7,
        epsilon = 1e-15
    );
    assert_relative_eq!(u, 0.6, epsilon = 1e-14);
    let err = cascade.act(&Vector2::new(1.0, 0.5), &f64::NAN).unwrap_err();
    assert_eq!(err.to_string(), "inner loop: bad reference");
}

#[test]
fn metrics_against_hand_computed_series() {
    let t = [0.0, 0.5, 1.0, 1.5, 2.0];
    let e = [4.0, 3.0, 1.0, 2.0, 2.0];
    let s = window_stats(&t, &e, 0.5, 2.0).unwrap();
    assert_eq!(s.count, 3);
    assert_relative_eq!(s.avg, 2.0);
    assert_eq!((s.max, s.min), (3.0, 1.0));
    assert_relative_eq!(s.rmse, ((9.0 + 1.0 + 4.0) / 3.0f64).sqrt());
    assert!(window_stats(&t, &e, 5.0, 6.0).is_none());
    assert!(window_stats(&t, &[f64::NAN; 5], 0.0, 3.0).is_none());
    let d = distance_series(
        &[[0.0, 0.0, 0.0], [1.0, 2.0, 2.0]],
        &[[3.0, 4.0, 0.0], [1.0, 2.0, 2.0]],
    );
    assert_eq!(d, vec![5.0, 0.0]);
    let rows = vec![vec![0.0, 1.0], vec![2.0, 1.0], vec![1.0, -1.0]];
    assert_eq!(total_variation(&rows).unwrap(), vec![3.0, 2.0]);
    assert_eq!(mean_abs(&rows).unwrap(), vec![1.0, 1.0]);
    // Ragged rows are an error naming the row, not an index panic.
    let ragged = vec![vec![1.0, 2.0], vec![1.0], vec![0.0, 0.0]];
    let err = dual_loop::metrics::MetricsError::Ragged {
        row: 1,
        expected: 2,
        got: 1,
    };
    assert_eq!(total_variation(&ragged), Err(err.clone()));
    assert_eq!(mean_abs(&ragged), Err(err));
    assert_eq!(
        inter_event_times(&[true, false, false, true, true, false, true]),
        vec![3, 1, 2]
    );
}

mod fault_layers {
    use control_core::{Policy, Predictive};
    use dual_loop::Disturbance;
    use dual_loop::NoDisturbance;
    use dual_loop::faults::{
        BurstDisturbance, Fallback, HoldLastValid, InjectFailures, MeasurementDropout,
    };
    use nalgebra::{Vector1, Vector3};

    /// Plans [10 n, 10 n + 1, 10 n + 2] on its n-th successful solve; fails on chosen calls.
    struct Planner {
        calls: usize,
        solves: usize,
        fail_on: Vec<usize>,
        plan: Vec<f64>,
    }
    impl Policy for Planner {
        type Obs = f64;
        type Ref = f64;
        type Out = f64;
        type Error = String;
        fn act(&mut self, _: &f64, _: &f64) -> Result<f64, String> {
            let c = self.calls;
            self.calls += 1;
            if self.fail_on.contains(&c) {
                return Err("no solution".into());
            }
            let b = 10.0 * self.solves as f64;
            self.solves += 1;
            self.plan = vec![b, b + 1.0, b + 2.0];
            Ok(b)
        }
    }
    impl Predictive for Planner {
        fn planned_outputs(&self) -> &[f64] {
            &self.plan
        }
        fn planned_state(&self, _: usize) -> Option<&[f64]> {
            None
        }
    }

    #[test]
    fn fallback_uses_the_previous_plan_then_the_safe_input() {
        let p = Planner {
            calls: 0,
            solves: 0,
            fail_on: vec![1, 2, 3, 4, 6],
            plan: vec![],
        };
        let mut f = Fallback::new(p, |_: &f64, _: &f64| -99.0);
        let outs: Vec<f64> = (0..7).map(|_| f.act(&0.0, &0.0).unwrap()).collect();
        // Call 0 solves [0, 1, 2]; 1, 2 replay 1, 2; 3, 4 have no plan left -> safe; 5 solves
        // [10, 11, 12]; 6 replays 11.
        assert_eq!(outs, vec![0.0, 1.0, 2.0, -99.0, -99.0, 10.0, 11.0]);
        let s = f.stats();
        assert_eq!(
            (s.calls, s.failures, s.used_previous_plan, s.used_safe_input),
            (7, 5, 3, 2)
        );
        assert!(f.last_failed());
        assert_eq!(f.planned_outputs(), &[11.0, 12.0]);
    }

    #[test]
    fn injected_failures_follow_the_rate_and_leave_the_plan_alone() {
        let p = Planner {
            calls: 0,
            solves: 0,
            fail_on: vec![],
            plan: vec![],
        };
        let mut inj = InjectFailures::new(p, 0.1, 3);
        let n = 5000;
        let failed = (0..n).filter(|_| inj.act(&0.0, &0.0).is_err()).count();
        assert_eq!(failed, inj.injected());
        assert!((failed as f64 / n as f64 - 0.1).abs() < 0.015, "{failed}");
        assert_eq!(inj.inner().calls, n - failed);
        let mut never = InjectFailures::new(
            Planner {
                calls: 0,
                solves: 0,
                fail_on: vec![],
                plan: vec![],
            },
            f64::NAN,
            1,
        );
        assert!((0..100).all(|_| never.act(&0.0, &0.0).is_ok()));
    }

    #[test]
    fn measurement_guard_holds_the_last_valid_value() {
        let mut drop = MeasurementDropout::new(1.0, &[1], 0);
        let mut guard = HoldLastValid::<3>::default();
        let mut x = Vector3::new(1.0, 2.0, 3.0);
        assert!(!guard.filter(&mut x));
        let mut y = Vector3::new(1.5, 2.5, 3.5);
        drop.apply(&mut y);
        assert!(y[1].is_nan() && drop.dropped() == 1);
        assert!(guard.filter(&mut y));
        assert_eq!(y, Vector3::new(1.5, 2.0, 3.5));
        assert_eq!(guard.replaced(), 1);
    }

    #[test]
    fn burst_adds_its_force_only_inside_its_window() {
        let mut b = BurstDisturbance {
            base: NoDisturbance,
            start: 1.0,
            end: 2.0,
            force: Vector1::new(5.0),
            active_samples: 0,
        };
        let v: Vec<f64> = [0.5, 1.0, 1.5, 2.0]
            .iter()
            .enumerate()
            .map(|(k, t)| b.at(k, *t)[0])
            .collect();
        assert_eq!(v, vec![0.0, 5.0, 5.0, 0.0]);
        assert_eq!(b.active_samples, 2);
    }
}

/// x' = u: the integral of the input, which RK4 integrates exactly for a piecewise-constant u.
struct Integrator;
impl ContinuousDynamics<1, 1> for Integrator {
    fn derivative(
        &self,
        _x: &Vector1<f64>,
        u: &Vector1<f64>,
        _t: f64,
    ) -> Result<Vector1<f64>, CoreError> {
        Ok(*u)
    }
}

/// d(t) = t: a disturbance whose value tells when it was drawn.
struct Clock;
impl Disturbance<1> for Clock {
    fn at(&mut self, _k: usize, t: f64) -> Vector1<f64> {
        Vector1::new(t)
    }
}

#[test]
fn a_disturbance_redrawn_every_substep_is_integrated_substep_by_substep() {
    let settings = SimSettings {
        dt: 0.5,
        substeps: 5,
        samples: 2,
    };
    let run = |per_substep: bool| {
        ClosedLoop::new(Integrator, settings)
            .unwrap()
            .with_disturbance_per_substep(per_substep)
            .runner(
                Vector1::zeros(),
                &mut Flaky {
                    calls: 0,
                    fail_on: vec![],
                },
            )
            .disturbance(Clock)
            .observe(Vector1::zeros(), |x, _k, _t, o| *o = *x)
            // Flaky commands r + calls: 0 on the first sample, 1 on the second
            .reference(-1.0, |_k, _t, _r| {})
            .run()
            .unwrap()
    };
    // Held per sample: sample 0 draws d = 0, sample 1 draws d = 0.5.
    let held = run(false);
    assert_relative_eq!(held.x[1][0], 0.0, epsilon = 1e-12);
    assert_relative_eq!(held.x[2][0], 0.5 * (1.0 + 0.5), epsilon = 1e-12);
    // Per sub-step (h = 0.1): sample 0 integrates d = 0, 0.1, ..., 0.4.
    let fine = run(true);
    let x1 = 0.1 * (0.0 + 0.1 + 0.2 + 0.3 + 0.4);
    assert_relative_eq!(fine.x[1][0], x1, epsilon = 1e-12);
    assert_relative_eq!(
        fine.x[2][0],
        x1 + 0.5 * 1.0 + 0.1 * (0.5 + 0.6 + 0.7 + 0.8 + 0.9),
        epsilon = 1e-12
    );
    // The trace records the mean draw of each sample.
    assert_relative_eq!(fine.disturbance[0][0], 0.2, epsilon = 1e-12);
    assert_relative_eq!(fine.disturbance[1][0], 0.7, epsilon = 1e-12);
}

#[test]
fn a_plant_that_turns_non_finite_stops_the_run_in_both_disturbance_modes() {
    /// Finite until x passes 2, then a NaN derivative without an error of its own.
    struct NanPlant;
    impl ContinuousDynamics<1, 1> for NanPlant {
        fn derivative(
            &self,
            x: &Vector1<f64>,
            _u: &Vector1<f64>,
            _t: f64,
        ) -> Result<Vector1<f64>, CoreError> {
            Ok(Vector1::new(if x[0] > 2.0 { f64::NAN } else { 1.0 }))
        }
    }
    for per_substep in [false, true] {
        let s = ClosedLoop::new(
            NanPlant,
            SimSettings {
                dt: 0.5,
                substeps: 4,
                samples: 20,
            },
        )
        .unwrap()
        .with_disturbance_per_substep(per_substep);
        let mut p = Flaky {
            calls: 0,
            fail_on: vec![],
        };
        let stopped = s
            .runner(Vector1::zeros(), &mut p)
            .observe(Vector1::zeros(), |x, _, _, o| *o = *x)
            .reference(0.0, |_, _, _| {})
            .run_keeping_trace()
            .unwrap_err();
        assert!(
            matches!(stopped.error, SimError::Plant { .. }),
            "per sub-step {per_substep}: {}",
            stopped.error
        );
        assert!(
            stopped.trace.x.iter().all(|x| x[0].is_finite()),
            "per sub-step {per_substep}: no NaN state is recorded"
        );
    }
}

#[test]
fn sample_and_substep_counts_beyond_their_bounds_are_refused() {
    for (samples, substeps) in [
        (usize::MAX, 10),
        (1_000_000_000, 10),
        (dual_loop::MAX_SAMPLES + 1, 10),
        (100, usize::MAX),
        (100, dual_loop::MAX_SUBSTEPS + 1),
        (0, 10),
        (100, 0),
    ] {
        let r = ClosedLoop::<Decay, 1, 1>::new(
            Decay,
            SimSettings {
                dt: 0.5,
                substeps,
                samples,
            },
        );
        assert!(
            matches!(r, Err(SimError::InvalidSetting { .. })),
            "samples {samples}, substeps {substeps}"
        );
    }
    assert!(
        ClosedLoop::<Decay, 1, 1>::new(
            Decay,
            SimSettings {
                dt: 0.5,
                substeps: dual_loop::MAX_SUBSTEPS,
                samples: dual_loop::MAX_SAMPLES,
            },
        )
        .is_ok()
    );
}

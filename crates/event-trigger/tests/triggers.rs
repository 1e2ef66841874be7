//! Trigger rules and the event-triggered wrapper.

use control_core::{Policy, Predictive};
use event_trigger::{
    AllOf, Always, Error, EventSettings, EventTriggered, HoldPolicy, Periodic, PredictionDeviation,
    ReplayFallback, SolveReason, Trigger, TriggerExt, TriggerInput, TriggeredError,
    VelocityDeviation,
};
use proptest::prelude::*;

/// A planner whose n-th solve plans outputs [100 n, 100 n + 1, ...] (length `len`) and
/// predicts states x_i = obs + i * drift.
struct Planner {
    solves: usize,
    len: usize,
    drift: f64,
    plan: Vec<f64>,
    states: Vec<Vec<f64>>,
    fail_on: Option<usize>,
    /// The samples each `resume_after` reported.
    resumed: Vec<usize>,
}

impl Planner {
    fn new(len: usize) -> Self {
        Self {
            solves: 0,
            len,
            drift: 0.0,
            plan: vec![],
            states: vec![],
            fail_on: None,
            resumed: vec![],
        }
    }
}

impl Policy for Planner {
    type Obs = Vec<f64>;
    type Ref = Vec<f64>;
    type Out = f64;
    type Error = String;
    fn act(&mut self, obs: &Vec<f64>, _r: &Vec<f64>) -> Result<f64, String> {
        if self.fail_on == Some(self.solves) {
            return Err("solver exploded".into());
        }
        let base = 100.0 * self.solves as f64;
        self.solves += 1;
        self.plan = (0..self.len).map(|i| base + i as f64).collect();
        self.states = (0..=self.len)
            .map(|i| obs.iter().map(|v| v + i as f64 * self.drift).collect())
            .collect();
        Ok(self.plan[0])
    }
}

impl Predictive for Planner {
    fn planned_outputs(&self) -> &[f64] {
        &self.plan
    }
    fn planned_state(&self, i: usize) -> Option<&[f64]> {
        self.states.get(i).map(|v| v.as_slice())
    }
    fn resume_after(&mut self, samples: usize) {
        self.resumed.push(samples);
    }
}

fn run<T: Trigger>(
    trigger: T,
    settings: EventSettings,
    series: &[Vec<f64>],
) -> (Vec<f64>, EventTriggered<Planner, T>) {
    let mut etc = EventTriggered::new(Planner::new(5), trigger, settings).unwrap();
    let zero = vec![0.0; 5];
    let outs = series.iter().map(|m| etc.act(m, &zero).unwrap()).collect();
    (outs, etc)
}

fn series() -> impl Strategy<Value = Vec<Vec<f64>>> {
    prop::collection::vec(prop::collection::vec(-0.05f64..0.05, 5), 1..120)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn sigma_zero_solves_every_sample(s in series()) {
        let (_, etc) = run(VelocityDeviation::new(0.0).unwrap(), EventSettings::default(), &s);
        prop_assert_eq!(etc.stats().solves, s.len());
        prop_assert!(etc.stats().events.iter().all(|e| *e));
    }

    #[test]
    fn a_larger_sigma_never_triggers_more(s in series(), a in 0.0f64..0.08, b in 0.0f64..0.08) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let (_, e_lo) = run(VelocityDeviation::new(lo).unwrap(), EventSettings::default(), &s);
        let (_, e_hi) = run(VelocityDeviation::new(hi).unwrap(), EventSettings::default(), &s);
        prop_assert!(e_hi.stats().solves <= e_lo.stats().solves);
        // On a recorded series the rule only looks at the current sample: the larger
        // threshold's events are a subset of the smaller one's.
        for (h, l) in e_hi.stats().events.iter().zip(&e_lo.stats().events) {
            prop_assert!(!*h || *l);
        }
    }

    /// A measurement floor acts as the threshold ||floor over the components||_2 where that
    /// exceeds sigma: the same events, sample for sample, as a rule built with that sigma.
    #[test]
    fn a_measurement_floor_is_the_larger_threshold(
        s in series(),
        sigma in 0.0f64..0.05,
        floor in prop::collection::vec(0.0f64..0.04, 5),
    ) {
        let norm = (floor[0] * floor[0] + floor[1] * floor[1] + floor[2] * floor[2]).sqrt();
        let mut floored = VelocityDeviation::new(sigma).unwrap();
        floored.set_measurement_floor(&floor).unwrap();
        prop_assert_eq!(floored.threshold(), sigma.max(norm));
        let mut etc = EventTriggered::new(Planner::new(5), floored, EventSettings::default()).unwrap();
        let zero = vec![0.0; 5];
        for m in &s {
            etc.act(m, &zero).unwrap();
        }
        let (_, plain) = run(VelocityDeviation::new(sigma.max(norm)).unwrap(), EventSettings::default(), &s);
        prop_assert_eq!(&etc.stats().events, &plain.stats().events);
    }

    #[test]
    fn statistics_add_up(s in series(), sigma in 0.0f64..0.08, max in 1usize..10) {
        let settings = EventSettings { hold: HoldPolicy::HoldLast, max_inter_event: Some(max), ..Default::default() };
        let (_, etc) = run(VelocityDeviation::new(sigma).unwrap(), settings, &s);
        let st = etc.stats();
        prop_assert_eq!(st.samples, s.len());
        prop_assert_eq!(st.solves + st.holds(), st.samples);
        prop_assert_eq!(st.events.iter().filter(|e| **e).count(), st.solves);
        prop_assert_eq!(st.inter_event_times.len(), st.solves - 1);
        let first = st.events.iter().position(|e| *e).unwrap();
        let last = st.events.iter().rposition(|e| *e).unwrap();
        prop_assert_eq!(st.inter_event_times.iter().sum::<usize>(), last - first);
        prop_assert!(st.inter_event_times.iter().all(|t| *t >= 1 && *t <= max));
        prop_assert_eq!(st.interval_series().iter().sum::<usize>(), last - first);
        prop_assert!(st.forced <= st.solves);
    }
}

#[test]
fn hold_last_repeats_the_applied_output() {
    let quiet = vec![vec![0.0; 5]; 4];
    let (outs, etc) = run(VelocityDeviation::paper(), EventSettings::default(), &quiet);
    assert_eq!(outs, vec![0.0; 4]);
    assert_eq!(etc.stats().solves, 1);
    assert_eq!(etc.samples_since_solve(), 3);
}

#[test]
fn replay_applies_the_sequence_in_order_then_its_fallback() {
    let quiet = vec![vec![0.0; 5]; 8];
    let hold = EventSettings {
        hold: HoldPolicy::ReplaySequence {
            fallback: ReplayFallback::HoldLastElement,
        },
        max_inter_event: None,
        ..Default::default()
    };
    let (outs, etc) = run(VelocityDeviation::paper(), hold, &quiet);
    assert_eq!(outs, vec![0.0, 1.0, 2.0, 3.0, 4.0, 4.0, 4.0, 4.0]);
    assert_eq!(etc.stats().solves, 1);
    let force = EventSettings {
        hold: HoldPolicy::ReplaySequence {
            fallback: ReplayFallback::ForceSolve,
        },
        max_inter_event: None,
        ..Default::default()
    };
    let (outs, etc) = run(VelocityDeviation::paper(), force, &quiet);
    assert_eq!(outs, vec![0.0, 1.0, 2.0, 3.0, 4.0, 100.0, 101.0, 102.0]);
    assert_eq!(etc.stats().solves, 2);
    assert_eq!(etc.stats().forced, 1);
    assert_eq!(etc.stats().inter_event_times, vec![5]);
}

#[test]
fn max_inter_event_time_forces_a_solve() {
    let quiet = vec![vec![0.0; 5]; 7];
    let settings = EventSettings {
        hold: HoldPolicy::HoldLast,
        max_inter_event: Some(3),
        ..Default::default()
    };
    let (_, mut etc) = run(VelocityDeviation::paper(), settings, &quiet);
    assert_eq!(
        etc.stats().events,
        vec![true, false, false, true, false, false, true]
    );
    assert_eq!(etc.stats().forced, 2);
    assert_eq!(etc.last_reason(), Some(SolveReason::MaxInterEvent));
    // Before each solve after the first, the policy heard how many samples had passed
    // since its last one (its warm start shifts by as many).
    assert_eq!(etc.inner().resumed, vec![3, 3]);
    etc.reset();
    assert_eq!(etc.stats().samples, 0);
}

#[test]
fn prediction_deviation_compares_with_the_predicted_state() {
    // The planner predicts the position drifting by 0.01 per sample; the measurement stays put.
    let mut planner = Planner::new(5);
    planner.drift = 0.01;
    let mut etc = EventTriggered::new(
        planner,
        PredictionDeviation::paper(),
        EventSettings::default(),
    )
    .unwrap();
    let zero = vec![0.0; 6];
    let mut fired = vec![];
    for _ in 0..6 {
        etc.act(&zero, &zero).unwrap();
        fired.push(etc.last_reason().is_some());
    }
    // Deviation after s samples is sqrt(3) * 0.01 * s >= 0.012 from s = 1 on.
    assert_eq!(fired, vec![true; 6]);
    let mut planner = Planner::new(5);
    planner.drift = 0.003; // sqrt(3) * 0.003 s >= 0.012 when s >= 3
    let mut etc = EventTriggered::new(
        planner,
        PredictionDeviation::paper(),
        EventSettings::default(),
    )
    .unwrap();
    let mut fired = vec![];
    for _ in 0..8 {
        etc.act(&zero, &zero).unwrap();
        fired.push(etc.last_reason().is_some());
    }
    assert_eq!(
        fired,
        vec![true, false, false, true, false, false, true, false]
    );
}

#[test]
fn prediction_deviation_fires_beyond_the_horizon() {
    let mut t = PredictionDeviation::new(1.0).unwrap();
    let input = TriggerInput {
        measured: &[0.0; 3],
        desired: &[0.0; 3],
        predicted: None,
        samples_since_solve: 9,
    };
    assert!(t.fire(&input).unwrap());
}

#[test]
fn combinators_and_periodic() {
    let input = |d: &'static [f64], s: usize| TriggerInput {
        measured: d,
        desired: &[0.0; 3],
        predicted: None,
        samples_since_solve: s,
    };
    let mut either = VelocityDeviation::new(1.0)
        .unwrap()
        .or(Periodic::new(4).unwrap());
    assert!(!either.fire(&input(&[0.1, 0.0, 0.0], 2)).unwrap());
    assert!(either.fire(&input(&[0.1, 0.0, 0.0], 4)).unwrap());
    assert!(either.fire(&input(&[2.0, 0.0, 0.0], 1)).unwrap());
    let mut both = VelocityDeviation::new(1.0)
        .unwrap()
        .and(Periodic::new(4).unwrap());
    assert!(!both.fire(&input(&[2.0, 0.0, 0.0], 1)).unwrap());
    assert!(both.fire(&input(&[2.0, 0.0, 0.0], 5)).unwrap());
    assert!(Always.fire(&input(&[0.0; 3], 1)).unwrap());
    let mut boxed: Box<dyn Trigger> = Box::new(Periodic::new(2).unwrap());
    assert!(!boxed.fire(&input(&[0.0; 3], 1)).unwrap());
}

#[test]
fn measured_offset_reads_velocities_out_of_a_full_state() {
    // measured = [eta (5); nu (5)], desired = nu_d (5).
    let mut t = VelocityDeviation::paper().with_measured_offset(5);
    let state = [9.0, 9.0, 9.0, 9.0, 9.0, 0.108, 0.0, -0.04, 0.0, 0.0];
    let nu_d = [0.1, 0.0, -0.04, 0.0, 0.0];
    let input = TriggerInput {
        measured: &state,
        desired: &nu_d,
        predicted: None,
        samples_since_solve: 1,
    };
    assert!(!t.fire(&input).unwrap()); // 0.008 < 0.01, positions ignored
    let state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.112, 0.0, -0.04, 0.0, 0.0];
    let input = TriggerInput {
        measured: &state,
        desired: &nu_d,
        predicted: None,
        samples_since_solve: 1,
    };
    assert!(t.fire(&input).unwrap());
    let mut bad = VelocityDeviation::paper().with_measured_offset(8);
    assert!(matches!(
        bad.fire(&input),
        Err(Error::ComponentOutOfRange { index: 10, len: 10 })
    ));
}

#[test]
fn nan_measurements_fire() {
    let mut t = VelocityDeviation::paper();
    let input = TriggerInput {
        measured: &[f64::NAN, 0.0, 0.0],
        desired: &[0.0; 3],
        predicted: None,
        samples_since_solve: 1,
    };
    assert!(t.fire(&input).unwrap());
}

#[test]
fn bad_settings_are_errors() {
    for sigma in [-0.1, f64::NAN, f64::INFINITY] {
        // NaN != NaN, so compare the rejected value bit for bit.
        match VelocityDeviation::new(sigma).unwrap_err() {
            Error::InvalidThreshold { sigma: got } => assert_eq!(got.to_bits(), sigma.to_bits()),
            e => panic!("wrong error {e}"),
        }
        assert!(PredictionDeviation::new(sigma).is_err());
    }
    assert!(matches!(
        Periodic::new(0),
        Err(Error::InvalidSetting { .. })
    ));
    let settings = EventSettings {
        hold: HoldPolicy::HoldLast,
        max_inter_event: Some(0),
        ..Default::default()
    };
    assert!(EventTriggered::new(Planner::new(3), Always, settings).is_err());
    let mut t = VelocityDeviation::new(0.1)
        .unwrap()
        .with_components(&[0, 7]);
    let input = TriggerInput {
        measured: &[0.0; 5],
        desired: &[0.0; 5],
        predicted: None,
        samples_since_solve: 1,
    };
    assert_eq!(
        t.fire(&input).unwrap_err(),
        Error::ComponentOutOfRange { index: 7, len: 5 }
    );
    assert!(
        Error::InvalidThreshold { sigma: -0.1 }
            .to_string()
            .contains("-0.1")
    );
}

#[test]
fn inner_failures_are_reported_as_inner_errors() {
    let mut planner = Planner::new(3);
    planner.fail_on = Some(1);
    let mut etc = EventTriggered::new(planner, Always, EventSettings::default()).unwrap();
    let z = vec![0.0; 3];
    etc.act(&z, &z).unwrap();
    let err = etc.act(&z, &z).unwrap_err();
    assert_eq!(err, TriggeredError::Inner("solver exploded".to_string()));
}

#[test]
fn without_history_the_counters_still_count_and_nothing_is_recorded() {
    let quiet = vec![vec![0.0; 5]; 7];
    let settings = EventSettings {
        hold: HoldPolicy::HoldLast,
        max_inter_event: Some(3),
        record_history: false,
    };
    let (_, etc) = run(VelocityDeviation::paper(), settings, &quiet);
    assert_eq!(etc.stats().samples, 7);
    assert_eq!(etc.stats().solves, 3);
    assert_eq!(etc.stats().forced, 2);
    assert!(etc.stats().events.is_empty());
    assert!(etc.stats().inter_event_times.is_empty());
}

/// Output = a model term recomputed from the reference (10 x its first entry) plus the
/// planned decision: the n-th solve plans decisions [n, n + 0.1, n + 0.2].
struct Shifted {
    solves: usize,
    decisions: Vec<f64>,
    plan: Vec<f64>,
}

impl Policy for Shifted {
    type Obs = Vec<f64>;
    type Ref = Vec<f64>;
    type Out = f64;
    type Error = String;
    fn act(&mut self, _obs: &Vec<f64>, r: &Vec<f64>) -> Result<f64, String> {
        let n = self.solves as f64;
        self.solves += 1;
        self.decisions = vec![n, n + 0.1, n + 0.2];
        self.plan = self.decisions.iter().map(|d| 10.0 * r[0] + d).collect();
        Ok(self.plan[0])
    }
}

impl Predictive for Shifted {
    fn planned_outputs(&self) -> &[f64] {
        &self.plan
    }
    fn planned_state(&self, _i: usize) -> Option<&[f64]> {
        None
    }
    fn separates_decision(&self) -> bool {
        true
    }
    fn decision_output(
        &mut self,
        _o: &Vec<f64>,
        r: &Vec<f64>,
        i: usize,
    ) -> Option<Result<f64, String>> {
        if r[0].is_nan() {
            return Some(Err("bad reference".into()));
        }
        self.decisions.get(i).map(|d| Ok(10.0 * r[0] + d))
    }
}

#[test]
fn a_decision_hold_recomputes_the_model_term_every_sample() {
    let refs: Vec<Vec<f64>> = (0..7).map(|k| vec![k as f64, 0.0]).collect();
    let run = |hold| {
        let settings = EventSettings {
            hold,
            ..Default::default()
        };
        let mut etc = EventTriggered::new(
            Shifted {
                solves: 0,
                decisions: vec![],
                plan: vec![],
            },
            Periodic::new(100).unwrap(),
            settings,
        )
        .unwrap();
        refs.iter()
            .map(|r| etc.act(&vec![0.0], r).unwrap())
            .collect::<Vec<f64>>()
    };
    // Plain hold: the output of the solve instant (reference 0) stays.
    assert_eq!(run(HoldPolicy::HoldLast), vec![0.0; 7]);
    // Decision hold: 10 r(k) + d*_0.
    assert_eq!(
        run(HoldPolicy::HoldDecision),
        vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
    );
    // Decision replay: 10 r(k) + d*_k, then the last decision.
    let replay = run(HoldPolicy::ReplayDecision {
        fallback: ReplayFallback::HoldLastElement,
    });
    let expected = [0.0, 10.1, 20.2, 30.2, 40.2, 50.2, 60.2];
    for (a, b) in replay.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{replay:?}");
    }
    // Replay with a forced solve when the decisions run out: samples 0 and 3 solve.
    let forced = run(HoldPolicy::ReplayDecision {
        fallback: ReplayFallback::ForceSolve,
    });
    assert!((forced[3] - 31.0).abs() < 1e-12, "{forced:?}");
}

#[test]
fn a_decision_hold_needs_a_policy_that_separates_its_decision() {
    let settings = EventSettings {
        hold: HoldPolicy::HoldDecision,
        ..Default::default()
    };
    assert!(matches!(
        EventTriggered::new(Planner::new(3), Periodic::new(2).unwrap(), settings),
        Err(Error::InvalidSetting { name: "hold", .. })
    ));
    // An error while recomputing the model term is the inner policy's error.
    let mut etc = EventTriggered::new(
        Shifted {
            solves: 0,
            decisions: vec![],
            plan: vec![],
        },
        Periodic::new(100).unwrap(),
        settings,
    )
    .unwrap();
    etc.act(&vec![0.0], &vec![0.0]).unwrap();
    assert!(matches!(
        etc.act(&vec![0.0], &vec![f64::NAN]),
        Err(TriggeredError::Inner(_))
    ));
}

#[test]
fn a_measurement_floor_is_checked_forwarded_and_forgotten_on_reset() {
    // Components 5, 6, 7 of a full state [eta (5); nu (5)]: the floor is read there.
    let mut t = VelocityDeviation::new(0.01)
        .unwrap()
        .with_measured_offset(5);
    let mut floor = [0.0; 10];
    floor[5] = 0.03;
    floor[6] = 0.04;
    floor[0] = 9.0; // a position's floor: not read
    t.set_measurement_floor(&floor).unwrap();
    assert!((t.threshold() - 0.05).abs() < 1e-15);
    // Too short for component 7, negative, NaN: errors, and the floor in force stays.
    assert!(matches!(
        t.set_measurement_floor(&[0.0; 7]),
        Err(Error::ComponentOutOfRange { index: 7, len: 7 })
    ));
    for bad in [-0.01, f64::NAN, f64::INFINITY] {
        let mut f = floor;
        f[6] = bad;
        assert!(matches!(
            t.set_measurement_floor(&f),
            Err(Error::InvalidSetting {
                name: "measurement floor",
                ..
            })
        ));
    }
    assert!((t.threshold() - 0.05).abs() < 1e-15);
    t.reset();
    assert_eq!(t.threshold(), 0.01);

    // Combinators pass it to both rules; rules without measurements ignore it; a floor
    // never lowers sigma.
    let mut any = VelocityDeviation::new(0.01)
        .unwrap()
        .or(Periodic::new(50).unwrap());
    any.set_measurement_floor(&[0.0, 0.02, 0.0]).unwrap();
    assert_eq!(any.0.threshold(), 0.02);
    let mut all = AllOf(VelocityDeviation::new(0.05).unwrap(), Always);
    all.set_measurement_floor(&[0.0, 0.02, 0.0]).unwrap();
    assert_eq!(all.0.threshold(), 0.05);
    let mut boxed: Box<dyn Trigger> = Box::new(VelocityDeviation::new(0.0).unwrap());
    boxed.set_measurement_floor(&[0.03, 0.0, 0.04]).unwrap();
    let at = |m: &'static [f64]| TriggerInput {
        measured: m,
        desired: &[0.0; 3],
        predicted: None,
        samples_since_solve: 1,
    };
    assert!(!boxed.fire(&at(&[0.049, 0.0, 0.0])).unwrap());
    assert!(boxed.fire(&at(&[0.05, 0.0, 0.0])).unwrap());
    // Through the wrapper: a run's reset forgets the floor.
    let mut etc = EventTriggered::new(
        Planner::new(5),
        VelocityDeviation::new(0.01).unwrap(),
        EventSettings::default(),
    )
    .unwrap();
    etc.trigger_mut()
        .set_measurement_floor(&[0.1, 0.0, 0.0])
        .unwrap();
    assert_eq!(etc.trigger().threshold(), 0.1);
    etc.reset();
    assert_eq!(etc.trigger().threshold(), 0.01);
}

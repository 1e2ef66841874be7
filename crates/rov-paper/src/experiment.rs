//! Running the paper's methods on its scenarios, and the tables' metrics.

use crate::controllers::{
    SingleLoopNmpc, State, TrackingReference, design_for, single_loop_terminal_set,
    tracking_reference,
};
use crate::{DisturbanceKind, PaperError, Scenario};
use control_core::Policy;
use dual_loop::metrics::{ErrorStats, total_variation, window_stats};
use dual_loop::vehicle::MissionSimulation;
use dual_loop::{
    Actuator, Disturbance, DualLoopSettings, EnmpcDualLoop, GaussianDisturbance, NmpcDualLoop,
    NoDisturbance, Outer, SolvedLast, ThrusterActuator, Trace,
};
use event_trigger::{
    EventSettings, EventTriggered, HoldPolicy, PredictionDeviation, ReplayFallback,
};
use nalgebra::Vector5;
use nn_infer::Mlp;
use rov_alloc::{PseudoInverse, Saturation, ThrusterLayout};
use rov_model::Rov5Dof;

/// The methods compared in Sec. 4.2 (plus the DNN's teacher in the dual loop).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// Single-loop NMPC over [eta; nu].
    Nmpc,
    /// Single-loop NMPC with the position-deviation trigger of ref. 28.
    Enmpc,
    /// DNN outer loop + NMPC inner loop.
    DnnNmpc,
    /// DNN outer loop + velocity-triggered NMPC inner loop (the paper's method).
    DnnEnmpc,
    /// LMPC outer loop + NMPC inner loop (the DNN's teacher).
    LmpcNmpc,
    /// LMPC outer loop + velocity-triggered NMPC inner loop.
    LmpcEnmpc,
    /// DNN + ENMPC holding the decision dtau* between events, tau_ff(nu_d(k)) recomputed
    /// every sample (docs/reproduction.md, reading (c); the rows named `(dtau hold)`).
    DnnEnmpcDtau,
    /// LMPC + ENMPC with the same decision hold.
    LmpcEnmpcDtau,
}

impl Method {
    /// The four methods of Tables 2-4, in table order.
    pub const TABLE: [Method; 4] = [
        Method::Nmpc,
        Method::Enmpc,
        Method::DnnNmpc,
        Method::DnnEnmpc,
    ];

    /// The table's methods with the paper's method under both hold readings: the literal
    /// hold of the last applied tau and the decision hold in shifted coordinates.
    pub const TABLE_WITH_HOLDS: [Method; 5] = [
        Method::Nmpc,
        Method::Enmpc,
        Method::DnnNmpc,
        Method::DnnEnmpc,
        Method::DnnEnmpcDtau,
    ];

    /// Every method.
    pub const ALL: [Method; 8] = [
        Method::Nmpc,
        Method::Enmpc,
        Method::DnnNmpc,
        Method::DnnEnmpc,
        Method::LmpcNmpc,
        Method::LmpcEnmpc,
        Method::DnnEnmpcDtau,
        Method::LmpcEnmpcDtau,
    ];

    /// Name as the tables print it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Nmpc => "NMPC",
            Self::Enmpc => "ENMPC",
            Self::DnnNmpc => "DNN+NMPC",
            Self::DnnEnmpc => "DNN+ENMPC",
            Self::LmpcNmpc => "LMPC+NMPC",
            Self::LmpcEnmpc => "LMPC+ENMPC",
            Self::DnnEnmpcDtau => "DNN+ENMPC (dtau hold)",
            Self::LmpcEnmpcDtau => "LMPC+ENMPC (dtau hold)",
        }
    }

    /// The same method with the other hold reading (itself for methods without a trigger
    /// on the inner loop).
    pub fn other_hold(self) -> Self {
        match self {
            Self::DnnEnmpc => Self::DnnEnmpcDtau,
            Self::DnnEnmpcDtau => Self::DnnEnmpc,
            Self::LmpcEnmpc => Self::LmpcEnmpcDtau,
            Self::LmpcEnmpcDtau => Self::LmpcEnmpc,
            m => m,
        }
    }

    /// Whether the inner loop holds dtau* in shifted coordinates.
    pub fn holds_decision(self) -> bool {
        matches!(self, Self::DnnEnmpcDtau | Self::LmpcEnmpcDtau)
    }

    /// Parses a name as printed by [`Method::name`] (case-insensitive, spaces ignored).
    ///
    /// # Errors
    /// [`PaperError::UnknownMethod`].
    pub fn parse(s: &str) -> Result<Self, PaperError> {
        let key: String = s
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect::<String>()
            .to_uppercase();
        Self::ALL
            .into_iter()
            .find(|m| m.name().replace(' ', "").to_uppercase() == key)
            .ok_or_else(|| PaperError::UnknownMethod(s.to_string()))
    }

    /// Whether the method needs the trained DNN.
    pub fn needs_dnn(self) -> bool {
        matches!(self, Self::DnnNmpc | Self::DnnEnmpc | Self::DnnEnmpcDtau)
    }
}

/// Options of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The dual loop's settings (the paper's by default): the inner trigger's `sigma`
    /// (0.01) and the QP `backend` of every MPC in the run live here, once.
    pub settings: DualLoopSettings<5>,
    /// Single-loop position trigger threshold (the paper: 0.012).
    pub sigma_position: f64,
    /// Samples to run (None = the scenario's).
    pub samples: Option<usize>,
    /// Steady-state window start for the tables, s.
    pub window_start: f64,
    /// Whether the controllers' model has the scenario's centre-of-mass shift (true: the
    /// paper's Sec. 4.2.4 as written; false: a sensitivity row, the shift unknown).
    pub com_shift_known: bool,
    /// Whether the single-loop NMPC has its Theorem-1 terminal penalty P (false: a
    /// sensitivity row, P = Q).
    pub single_loop_terminal_penalty: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            settings: DualLoopSettings::paper(),
            sigma_position: 0.012,
            samples: None,
            window_start: 100.0,
            com_shift_known: true,
            single_loop_terminal_penalty: true,
        }
    }
}

impl RunOptions {
    /// The paper's options with another inner-trigger threshold.
    pub fn with_sigma(sigma: f64) -> Self {
        let mut o = Self::default();
        o.settings.sigma = sigma;
        o
    }

    /// The paper's options with another QP backend.
    pub fn with_backend(backend: mpc_core::QpBackend) -> Self {
        let mut o = Self::default();
        o.settings.backend = backend;
        o
    }
}

/// What one run produced.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Method.
    pub method: Method,
    /// Scenario name.
    pub scenario: String,
    /// Every recorded signal.
    pub trace: Trace<10, 5>,
    /// Desired positions per sample.
    pub desired: Vec<[f64; 3]>,
    /// 3D position error per sample.
    pub position_error: Vec<f64>,
    /// Error statistics over [window_start, end).
    pub window: Option<ErrorStats>,
    /// Error statistics over the whole run.
    pub whole: Option<ErrorStats>,
    /// The steady-state window used.
    pub window_start: f64,
    /// Inner-loop (or single-loop) optimisations solved: the iteration counter.
    pub solves: usize,
    /// Total variation of each thruster force over the run, N.
    pub thruster_variation: Vec<f64>,
    /// The same over the steady-state window [window_start, end), N (the whole-run figure
    /// is dominated by the initial transient).
    pub thruster_variation_window: Vec<f64>,
    /// ||(u, v, w)_d - (u, v, w)|| per sample: the outer loop's linear increment, which
    /// the velocity trigger compares with sigma (empty for the single loops).
    pub increment_norm: Vec<f64>,
    /// Controller failures (sample, message).
    pub failures: Vec<(usize, String)>,
}

/// Eq. 41's noise on body X, Y, Z (40 N), seeded.
fn disturbance(kind: DisturbanceKind) -> Result<Box<dyn Disturbance<5>>, PaperError> {
    Ok(match kind {
        DisturbanceKind::GaussianNoise { seed }
        | DisturbanceKind::GaussianNoisePerSubstep { seed } => Box::new(GaussianDisturbance::new(
            Vector5::new(40.0, 40.0, 40.0, 0.0, 0.0),
            seed,
        )?),
        _ => Box::new(NoDisturbance),
    })
}

/// One controller of the comparison (built once per run, so the variants' sizes do not matter).
#[allow(clippy::large_enum_variant)]
enum Controller {
    Single(SingleLoopNmpc),
    SingleTriggered(EventTriggered<SingleLoopNmpc, PredictionDeviation>),
    Dual(NmpcDualLoop<Rov5Dof, 5, 10>),
    DualTriggered(EnmpcDualLoop<Rov5Dof, 5, 10>),
}

impl Controller {
    /// The desired velocity nu_d the outer loop gave the inner loop at the last sample.
    fn inner_reference(&self) -> Option<Vector5<f64>> {
        match self {
            Self::Dual(p) => p.last_inner_reference().copied(),
            Self::DualTriggered(p) => p.last_inner_reference().copied(),
            _ => None,
        }
    }

    fn solved_last(&self) -> bool {
        match self {
            Self::Single(_) => true,
            Self::SingleTriggered(p) => p.last_reason().is_some(),
            Self::Dual(p) => p.solved_last(),
            Self::DualTriggered(p) => p.solved_last(),
        }
    }
}

impl Policy for Controller {
    type Obs = State;
    type Ref = TrackingReference;
    type Out = Vector5<f64>;
    type Error = String;
    fn act(&mut self, x: &State, r: &TrackingReference) -> Result<Vector5<f64>, String> {
        match self {
            Self::Single(p) => p.act(x, r).map_err(|e| e.to_string()),
            Self::SingleTriggered(p) => p.act(x, r).map_err(|e| e.to_string()),
            Self::Dual(p) => p.act(x, r).map_err(|e| e.to_string()),
            Self::DualTriggered(p) => p.act(x, r).map_err(|e| e.to_string()),
        }
    }
}

fn build(
    method: Method,
    vehicle: &Rov5Dof,
    dnn: Option<&Mlp>,
    opts: &RunOptions,
) -> Result<Controller, PaperError> {
    let outer = || -> Result<Outer, PaperError> {
        Ok(if method.needs_dnn() {
            let mlp = dnn.ok_or_else(|| {
                PaperError::Setup(format!("{} needs the trained DNN", method.name()))
            })?;
            Outer::dnn(mlp.clone())
        } else {
            Outer::Lmpc
        })
    };
    let design = || {
        let mut settings = opts.settings.clone();
        if method.holds_decision() {
            settings.events.hold = event_trigger::HoldPolicy::HoldDecision;
        }
        design_for(vehicle.clone(), settings)
    };
    Ok(match method {
        Method::Nmpc | Method::Enmpc => {
            let mut ts = single_loop_terminal_set(vehicle)?;
            if !opts.single_loop_terminal_penalty {
                ts.p = ts.q; // sensitivity: no Theorem-1 penalty, P = Q
            }
            let nmpc = SingleLoopNmpc::with_backend(vehicle.clone(), &ts, opts.settings.backend)?;
            if method == Method::Nmpc {
                Controller::Single(nmpc)
            } else {
                let settings = EventSettings {
                    hold: HoldPolicy::ReplaySequence {
                        fallback: ReplayFallback::ForceSolve,
                    },
                    max_inter_event: None,
                    ..Default::default()
                };
                Controller::SingleTriggered(EventTriggered::new(
                    nmpc,
                    PredictionDeviation::new(opts.sigma_position)?,
                    settings,
                )?)
            }
        }
        Method::DnnNmpc | Method::LmpcNmpc => Controller::Dual(design()?.nmpc_loop(outer()?)?),
        Method::DnnEnmpc | Method::LmpcEnmpc | Method::DnnEnmpcDtau | Method::LmpcEnmpcDtau => {
            Controller::DualTriggered(design()?.enmpc_loop(outer()?)?)
        }
    })
}

/// The pseudo-inverse allocation with clipping on the paper's six thrusters: the plant
/// receives B f of the limited thruster forces; the forces are recorded.
pub fn thruster_actuator() -> ThrusterActuator<PseudoInverse<5, 6>, 5, 6> {
    ThrusterActuator::new(PseudoInverse::new(
        ThrusterLayout::paper(),
        Saturation::Clip,
    ))
}

/// Runs `policy` on `scenario` for `samples` samples: the plant with the scenario's vehicle
/// and current, RK4 with 10 sub-steps per 0.5 s, the thrusters in front of it, the given
/// input disturbance, the state measured exactly and the reference filled each sample.
///
/// # Errors
/// A run that had to stop (the plant left its domain).
pub fn simulate<P, D>(
    scenario: &Scenario,
    samples: usize,
    policy: &mut P,
    disturbance: &mut D,
    probe: impl FnMut(&P) -> bool,
) -> Result<Trace<10, 5>, PaperError>
where
    P: Policy<Obs = State, Ref = TrackingReference, Out = Vector5<f64>>,
    P::Error: core::fmt::Display,
    D: Disturbance<5>,
{
    simulate_with(
        scenario,
        samples,
        policy,
        &mut thruster_actuator(),
        disturbance,
        |x, _k, obs| *obs = *x,
        probe,
    )
}

/// [`simulate`] with a given actuator and measurement function (fault injection).
///
/// # Errors
/// A run that had to stop (the plant left its domain).
pub fn simulate_with<P, A, D>(
    scenario: &Scenario,
    samples: usize,
    policy: &mut P,
    actuator: &mut A,
    disturbance: &mut D,
    measure: impl FnMut(&State, usize, &mut State),
    probe: impl FnMut(&P) -> bool,
) -> Result<Trace<10, 5>, PaperError>
where
    P: Policy<Obs = State, Ref = TrackingReference, Out = Vector5<f64>>,
    P::Error: core::fmt::Display,
    A: Actuator<5>,
    D: Disturbance<5>,
{
    Ok(
        MissionSimulation::new(scenario, &scenario.vehicle(), policy, tracking_reference())
            .samples(samples)
            .actuator(actuator)
            .disturbance(disturbance)
            .measure(measure)
            .probe(probe)
            .run()?,
    )
}

/// The position-error statistics of a trace against `scenario`.
pub fn result_from_trace(
    method: Method,
    scenario: &Scenario,
    trace: Trace<10, 5>,
    window_start: f64,
) -> RunResult {
    let samples = trace.t.len();
    let desired: Vec<[f64; 3]> = (0..samples).map(|k| scenario.position(k)).collect();
    let actual: Vec<[f64; 3]> = trace.x[..samples]
        .iter()
        .map(|x| [x[0], x[1], x[2]])
        .collect();
    let position_error = dual_loop::metrics::distance_series(&actual, &desired);
    let end = samples as f64 * scenario.ts;
    let first = trace.t.partition_point(|t| *t < window_start);
    RunResult {
        // The simulator writes every row from one channel buffer: equal widths.
        thruster_variation_window: total_variation(&trace.actuators[first.min(samples)..])
            .unwrap_or_default(),
        increment_norm: Vec::new(),
        method,
        scenario: scenario.name.clone(),
        window: window_stats(&trace.t, &position_error, window_start, end),
        whole: window_stats(&trace.t, &position_error, 0.0, end),
        window_start,
        solves: trace.solves(),
        thruster_variation: total_variation(&trace.actuators).unwrap_or_default(),
        failures: trace.failures.clone(),
        desired,
        position_error,
        trace,
    }
}

/// Runs `method` on `scenario`.
///
/// # Errors
/// Setup errors (a DNN method without a network), or a run that had to stop (the plant
/// left its domain); controller failures inside the run are recorded, not raised.
pub fn run(
    method: Method,
    scenario: &Scenario,
    dnn: Option<&Mlp>,
    opts: &RunOptions,
) -> Result<RunResult, PaperError> {
    let vehicle = if opts.com_shift_known {
        scenario.vehicle()
    } else {
        Rov5Dof::paper()
    };
    let mut controller = build(method, &vehicle, dnn, opts)?;
    let samples = opts.samples.unwrap_or(scenario.samples);
    let mut dist = disturbance(scenario.disturbance)?;
    let mut nu_d = Vec::with_capacity(samples);
    let trace = simulate(scenario, samples, &mut controller, &mut dist, |c| {
        if let Some(r) = c.inner_reference() {
            nu_d.push(r);
        }
        c.solved_last()
    })?;
    let mut result = result_from_trace(method, scenario, trace, opts.window_start);
    if nu_d.len() == result.trace.t.len() {
        result.increment_norm = nu_d
            .iter()
            .zip(&result.trace.x)
            .map(|(d, x)| {
                ((d[0] - x[5]).powi(2) + (d[1] - x[6]).powi(2) + (d[2] - x[7]).powi(2)).sqrt()
            })
            .collect();
    }
    Ok(result)
}

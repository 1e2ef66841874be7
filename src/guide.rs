//! # From open loop to a closed dual loop: a walk-through
//!
//! Every step below is a doctest that passes (`cargo test --doc -p rov-control`). It builds
//! the dual loop of "Optimized Trajectory Tracking for ROVs Using DNN + ENMPC Strategy" for
//! the paper's 5-DOF ROV by hand, layer by layer, so that each piece is visible; step 6
//! shows the one call ([`dual_loop::DualLoopDesign`]) that does the same wiring for any
//! vehicle, and step 7 trains the DNN outer loop and closes DNN + ENMPC. The project's reading of the paper (every choice where it is silent or
//! inconsistent) is `docs/reproduction.md` in the repository.
//!
//! Conventions everywhere: SI units; pose eta = [x, y, z (m, earth-fixed NED: north, east,
//! down); Euler angles (rad, zyx: roll phi, pitch theta, yaw psi, the ones the vehicle has)];
//! body velocity nu = [u, v, w (m/s); angular rates (rad/s)]; forces and moments tau in N and
//! N m in the body frame. The paper's ROV has 5 DOF (no roll): eta = [x, y, z, theta, psi].
//!
//! ## 1. The vehicle, open loop
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::{SVector, Vector5};
//!
//! let rov = Rov5Dof::paper();                                  // Table 1
//! let plant = VehiclePlant::<_, 5, 10>::new(rov.clone(), OceanCurrent::None)?;
//! let sim = Rk4::new(plant, 0.5, 10)?;                         // 0.5 s samples, 10 RK4 sub-steps
//! let mut x = SVector::<f64, 10>::zeros();                     // x = [eta; nu], at rest
//! for k in 0..200 {
//!     x = sim.step(&x, &Vector5::new(1000.0, 0.0, 0.0, 0.0, 0.0), k)?; // 1 kN of surge
//! }
//! // Steady surge speed: 3610 u + 952 u^2 = 1000 N (linear + quadratic damping).
//! let u = (-3610.0 + (3610.0f64.powi(2) + 4.0 * 952.0 * 1000.0).sqrt()) / (2.0 * 952.0);
//! assert!((x[5] - u).abs() < 1e-6);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 2. The thrusters and the inner loop's terminal set (Theorem 1)
//! The inner loop works on the velocity error e = nu - nu_d with the input
//! dtau = tau - tau_ff(nu_d) (eq. 24 in the project's reading). Its terminal ingredients
//! come from one RK4 step of that error model at rest: the LQR gain K, the P of eq. 32 and
//! the level alpha such that K e stays inside the thrusters' feasible-wrench polytope.
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::{Matrix5, Vector5};
//!
//! let polytope = ThrusterLayout::paper().feasible_tau_polytope()?;  // |B+ tau| <= f_max
//! let error_model = Rk4::new(
//!     // vehicle, desired velocity nu_d, measured pose eta (the operating point; the NMPC
//!     // sets both every sample, zeros here: at rest)
//!     VelocityErrorDynamics::new(Rov5Dof::paper(), Vector5::zeros(), Vector5::zeros())?,
//!     0.5, // sample time Ts, s
//!     1,   // RK4 sub-steps per sample
//! )?;
//! let q = Matrix5::identity() * 300.0; // the paper's Q
//! let r = Matrix5::identity() * 0.01;  // the paper's R
//! // The error model, the weights Q and R, the input polytope; named settings after them.
//! let terminal = TerminalSet::builder(&error_model, &q, &r, &polytope)
//!     .settings(&TerminalSettings::default())
//!     .synthesize()?;
//! assert!(terminal.closed_loop_radius < 1.0);           // A + B K is Schur stable
//! assert!(terminal.lyapunov_residual < 1e-10);          // eq. 32 solved
//! assert!(terminal.alpha_verified > 0.0 && terminal.alpha_verified <= terminal.alpha_polytope);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 3. The inner NMPC
//! Q, R and P come from the terminal set (so they cannot drift apart); the constraint is
//! the verified level set. Each sample the operating point (nu_d, the measured pose) is set,
//! the input polytope is shifted by tau_ff (it bounds the total force tau), and the
//! problem is solved from e = nu - nu_d. [`dual_loop::InnerNmpc`] does exactly this.
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::{Matrix5, Vector5};
//! # let polytope = ThrusterLayout::paper().feasible_tau_polytope()?;
//! # let error_model = Rk4::new(VelocityErrorDynamics::new(Rov5Dof::paper(), Vector5::zeros(), Vector5::zeros())?, 0.5, 1)?;
//! # let terminal = TerminalSet::builder(&error_model, &(Matrix5::identity() * 300.0), &(Matrix5::identity() * 0.01), &polytope).synthesize()?;
//! let mut nmpc = Nmpc::new(
//!     error_model,
//!     NmpcSettings { horizon: 5, ..Default::default() }.with_terminal_set(&terminal),
//!     NmpcConstraints {
//!         input: Some(polytope),
//!         state_box: None,
//!         terminal: Some(terminal.constraint(TerminalLevel::Verified)),
//!     },
//! )?;
//! let (eta, nu) = (Vector5::zeros(), Vector5::zeros());
//! let nu_d = Vector5::new(0.12, 0.0, -0.04, 0.0, -0.02);   // what the outer loop asks for
//! nmpc.model_mut().model_mut().set_operating_point(nu_d, eta)?;
//! let tau_ff = *nmpc.model().model().feed_forward();
//! nmpc.set_input_shift(tau_ff)?;
//! let zero = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
//! let info = nmpc.solve(&(nu - nu_d), 0, &zero)?;
//! let tau = tau_ff + nmpc.predicted_inputs()[0];
//! assert_eq!(info.status, SolveStatus::Converged);
//! assert!(tau[0] > 0.0); // pushes forward to reach 0.12 m/s
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 4. The velocity-deviation trigger (eq. 35-36)
//! The event-triggered wrapper solves when ||(u, v, w) - (u_d, v_d, w_d)|| >= sigma and
//! holds otherwise. The observation is x = [eta; nu], so the measured velocity starts at
//! index 5. `HoldPolicy::HoldDecision` holds the optimiser's dtau* and recomputes
//! tau_ff(nu_d(k)) every sample; `HoldLast` keeps the last tau (the literal reading).
//! ```
//! use rov_control::prelude::*;
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
//! // sigma = 0.01 m/s on ||(u, v, w) - (u_d, v_d, w_d)||; the inner observation is the state
//! // x = [eta; nu] of a 5-DOF vehicle, so the velocities start at index 5 (N = 5).
//! let trigger = VelocityDeviation::new(0.01)?.with_measured_offset(5);
//! let settings = EventSettings { hold: HoldPolicy::HoldDecision, ..Default::default() };
//! let inner = EventTriggered::new(design.inner_nmpc()?, trigger, settings)?;
//! assert_eq!(inner.stats().solves, 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 5. The outer loop: LMPC, or the DNN trained from it
//! The outer policy outputs a velocity increment dnu; the inner loop receives
//! nu_d = nu + dnu with the *measured* nu ([`dual_loop::IncrementOnMeasured`]). The DNN sees
//! [nu(k-1), e(k-1), e(k), nu(k)] (4N features, position error in the body frame).
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::Vector5;
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
//! let mut lmpc_outer = design.outer(Outer::Lmpc)?;
//! // A network with the right widths (20 -> ... -> 5); training: dual_loop::training.
//! let mlp = Mlp::random(&[20, 30, 30, 30, 30, 5], Activation::Relu, Activation::Identity, 7)?;
//! let mut dnn_outer = design.outer(Outer::dnn(mlp))?;
//! let mission = PathMission::builder(
//!     "eq40",                                   // name (in results and files)
//!     Rov5Dof::paper(),                         // the plant's vehicle (may differ from the design's)
//!     Helix::eq40(),                            // the path
//! )
//! .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0)) // eta_0, at rest (default: on the path)
//! .current(OceanCurrent::None)                  // the plant's current (the default)
//! .sample_time(0.5)                             // s, must be the design's
//! .samples(10)
//! .build()?;
//! let mut reference = design.reference();
//! reference.fill(&mission, design.vehicle(), 0);
//! let x = rov_control::model::VehicleState::at_rest(mission.start_pose()).to_vector();
//! let nu_d = lmpc_outer.act(&x, &reference)?;
//! assert!(nu_d[0].abs() <= 0.2 + 1e-9);                 // |dnu| <= the increment limit
//! let _ = dnn_outer.act(&x, &reference)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 6. The closed loop, and reading the trace
//! [`dual_loop::DualLoop`] composes outer and inner; the simulator integrates the plant
//! (RK4, 10 sub-steps), puts the thrust allocation in front of it and records everything.
//! The design object builds the same wired loop in one call for any vehicle.
//! ```
//! use rov_control::prelude::*;
//! use nalgebra::Vector5;
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), DualLoopSettings::paper())?;
//! let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
//!     .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
//!     .sample_time(0.5)
//!     .samples(120)
//!     .build()?;
//! let mut lmpc_enmpc = design.enmpc_loop(Outer::Lmpc)?;
//! let run = design.run(&mission, &mut lmpc_enmpc)?;
//! // The same loop wired by hand from its two layers, the outer LMPC and the inner NMPC
//! // behind its trigger (what `enmpc_loop` does): the same run, bit for bit.
//! let mut wired = DualLoop::new(design.outer(Outer::Lmpc)?, design.triggered_inner_nmpc()?);
//! let by_hand = design.run(&mission, &mut wired)?;
//! assert_eq!(by_hand.trace.x, run.trace.x);
//! let late = run.stats_from(50.0).expect("samples after 50 s");  // Avg / Max / Min / RMSE, m
//! assert!(run.position_error[0] > 1.4);                      // 1.4 m off at the start
//! assert!(run.final_error() < 0.05 && late.avg < 0.1);       // on the helix after 60 s
//! assert!(run.solves <= 120);                               // the trigger's saving
//! let thrusts = &run.trace.actuators;                       // six thruster forces, N
//! assert!(thrusts.iter().flatten().all(|f| f.abs() <= 3600.0));
//! assert!(run.trace.failures.is_empty());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 7. Training the DNN outer loop and closing DNN + ENMPC
//! The DNN imitates the LMPC teacher (Sec. 3.1.1-3.1.2): teacher data on random helices
//! ([`dual_loop::HelixSampler`]), DAgger rounds that fly the student and label its states
//! with the teacher, one fit ([`dual_loop::training::train_outer_dnn`]). The design's
//! trigger settings choose what the inner loop applies between solves:
//! [`HoldPolicy::HoldLast`](event_trigger::HoldPolicy::HoldLast) (the default: the last
//! force, the literal reading of "maintain the previous optimal solution") or
//! [`HoldPolicy::HoldDecision`](event_trigger::HoldPolicy::HoldDecision) (the optimiser's
//! dtau* with the feed-forward recomputed every sample, the "dtau hold" of the report:
//! 126 solves instead of 583 in the paper's 400 s run, docs/reproduction.md).
//! ```
//! use rov_control::prelude::*;
//! use rov_control::nn::train::TrainSettings;
//! use nalgebra::Vector5;
//! let mut settings = DualLoopSettings::paper();
//! settings.events.hold = HoldPolicy::HoldDecision;           // the dtau hold
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), settings)?;
//! // Twelve random helices of 80 samples (40 s) from seed 3, each from a perturbed start.
//! let missions = HelixSampler { samples: 80, ..Default::default() }
//!     .missions(design.vehicle(), 12, 3);
//! // A small network (two hidden layers of 16), one DAgger round, 60 epochs: about half a
//! // second in a release build. The paper's network is `DaggerSettings::default()` (four
//! // layers of 30, two rounds) on a few dozen missions.
//! let dagger = DaggerSettings {
//!     hidden_width: 16,
//!     hidden_layers: 2,
//!     rounds: 1,
//!     train: TrainSettings { epochs: 60, ..DaggerSettings::default().train },
//!     ..Default::default()
//! };
//! let (mlp, report) = train_outer_dnn(&design, &missions, &dagger)?;
//! // Imitation data, then one DAgger round; a round whose teacher failed on more than
//! // `max_teacher_failure_share` (5 %) of its samples would have been an error.
//! assert_eq!(report.rounds.len(), 2);
//! assert!(report.rounds.iter().all(|r| r.failure_share() <= 0.05));
//! // The trained DNN + ENMPC and its LMPC teacher on the paper's helix (eq. 40), 80 s.
//! let mission = PathMission::builder("eq40", Rov5Dof::paper(), Helix::eq40())
//!     .start(Vector5::new(-1.0, 7.0, 0.0, 0.0, 0.0))
//!     .sample_time(0.5)
//!     .samples(160)
//!     .build()?;
//! // Saved as JSON for an onboard build that does not train (`Mlp::save_json` /
//! // `load_json` for files); the weights come back exactly.
//! let json = mlp.to_json();
//! assert_eq!(Mlp::from_json(&json)?.to_json(), json);
//! let dnn = design.run(&mission, &mut design.enmpc_loop(Outer::dnn(mlp))?)?;
//! let lmpc = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
//! let (dnn_late, lmpc_late) = (dnn.stats_from(60.0).unwrap(), lmpc.stats_from(60.0).unwrap());
//! assert!(dnn.trace.failures.is_empty());
//! // From 1.41 m off to about 5 cm with this small student (its teacher: about 7 mm).
//! assert!(dnn.final_error() < 0.1 && dnn_late.avg < 0.1);
//! assert!(lmpc_late.avg < dnn_late.avg);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 8. A current the model does not have: the offset-free loop
//! The paper's loop has no integral action: a current or a wrong model leaves a steady
//! offset (about 12 cm on this helix in 0.15 m/s) and the trigger fires on every sample.
//! [`dual_loop::vehicle::OffsetFreeLoop`] puts an extended Kalman filter in front of any
//! designed loop: its state is the vehicle's with disturbance states
//! ([`rov_model::DisturbanceStates`]: by default a horizontal earth-fixed current and a
//! body force, so NZ = 2N + 2 + N = 17 here), and the inner NMPC predicts with what it
//! estimates. The filter's reading is the measured state; its noise and drift rates are
//! [`EstimatorSettings`](dual_loop::vehicle::EstimatorSettings) (docs/own-vehicle.md,
//! "Estimation", says how to choose them).
//! ```
//! use rov_control::prelude::*;
//! use rov_control::dual::vehicle::EstimatorSettings;
//! use rov_control::model::{DisturbanceStates, EarthCurrent, OceanCurrent};
//! use nalgebra::{Vector3, Vector5};
//! let mut settings = DualLoopSettings::paper();
//! settings.events.hold = HoldPolicy::HoldDecision;   // holds dtau*: the trigger can rest
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), settings)?;
//! let east = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.0, 0.15, 0.0)));
//! let mission = PathMission::builder("eq40 in 0.15 m/s", Rov5Dof::paper(), Helix::eq40())
//!     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
//!     .sample_time(0.5)
//!     .samples(300)
//!     .current(east)
//!     .build()?;
//! let paper = design.run(&mission, &mut design.enmpc_loop(Outer::Lmpc)?)?;
//! let estimator = EstimatorSettings {
//!     disturbances: DisturbanceStates::current_and_force(),   // the default
//!     ..Default::default()
//! };
//! let mut offset_free = design.offset_free::<_, 17>(design.enmpc_loop(Outer::Lmpc)?, &estimator)?;
//! let run = design.run(&mission, &mut offset_free)?;
//! let (before, after) = (paper.stats_from(100.0).unwrap(), run.stats_from(100.0).unwrap());
//! assert!(before.avg > 0.08 && after.avg < 0.005);     // no steady offset
//! assert_eq!(paper.solves, 300);                        // a current fires every sample...
//! assert!(run.solves < 100);                            // ...unless the model knows it
//! // What the filter knows: the state, the current (NED, m/s) and the force (N, N m).
//! let (x, current, force) = (offset_free.vehicle_state(), offset_free.earth_current(), offset_free.force());
//! let truth = run.trace.x[run.trace.x.len() - 2];          // the last sample it read
//! assert!((x - truth).amax() < 0.01);
//! assert!(current.iter().chain(force.iter()).all(|v| v.is_finite()));
//! assert_eq!(offset_free.filter_stats().rejected, 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## 9. On sensors: DVL, AHRS, depth cell, acoustic fix
//! Onboard there is no navigation solution to read, only sensors, each with its own
//! noise, rate and faults: [`rov_model::Dvl`] (body velocity over the ground),
//! [`rov_model::Ahrs`] (angles and rates), [`rov_model::DepthSensor`] and
//! [`rov_model::AcousticFix`] (a USBL or LBL position, late and with outliers), whose
//! defaults come from data sheets (their docs cite them). The offset-free loop fuses them
//! ([`OffsetFreeLoop::act_on_readings`](dual_loop::vehicle::OffsetFreeLoop::act_on_readings):
//! a late fix at the instant it was taken, outliers gated and counted);
//! [`Sensed`](dual_loop::vehicle::Sensed) flies it on simulated sensors, so that only the
//! simulator sees the true state. The estimated velocity is then no better than the
//! DVL's noise, and the paper's sigma of 1 cm/s would fire on nearly every sample:
//! [`EstimatorSettings::trigger_std_gain`](dual_loop::vehicle::EstimatorSettings::trigger_std_gain)
//! raises the trigger's threshold to that many standard deviations of the estimate.
//! ```
//! use rov_control::prelude::*;
//! use rov_control::dual::vehicle::{EstimatorSettings, Sensed, SensorFaults, SensorSimulator, SensorSuite};
//! use nalgebra::Vector5;
//! let mut settings = DualLoopSettings::paper();
//! settings.events.hold = HoldPolicy::HoldDecision;
//! let design = DualLoopDesign::new(Rov5Dof::paper(), ThrusterLayout::paper(), settings)?;
//! let mission = PathMission::builder("eq40 on sensors", Rov5Dof::paper(), Helix::eq40())
//!     .start(Vector5::new(0.0, 6.0, 0.0, 0.0, 0.0))
//!     .sample_time(0.5)
//!     .samples(240)
//!     .build()?;
//! // DVL 1 cm/s, AHRS 2 deg, depth 4 mm, a 0.3 m fix once a second, 1 s late.
//! let suite = SensorSuite::<5, 3, 4, 2>::defaults(design.vehicle())?;
//! let latency = suite.fix_latency_samples(0.5);             // 2 samples: snapshots kept
//! let faults = SensorFaults::default();                      // 5 % of the fixes 10 m off
//! let simulator = SensorSimulator::new(suite, faults, 0.5, 7)?;
//! let estimator = EstimatorSettings { trigger_std_gain: 3.0, ..Default::default() };
//! let offset_free = design.offset_free::<_, 17>(design.enmpc_loop(Outer::Lmpc)?, &estimator)?;
//! let mut on_sensors = Sensed::new(offset_free.with_sensors(latency), simulator);
//! let run = design.run(&mission, &mut on_sensors)?;
//! // The error is the navigation's (a 0.3 m fix dead-reckoned on the DVL: about 8 cm),
//! // and the trigger, floored at 3 standard deviations, holds most samples.
//! assert!(run.stats_from(60.0).unwrap().avg < 0.12);
//! assert!(run.solves < 120, "{} solves of 240", run.solves);
//! // Every 10 m outlier was gated, and only those.
//! assert_eq!(on_sensors.inner.filter_stats().rejected, on_sensors.sensors.outliers());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Next: `examples/external` in the repository (a vehicle the workspace does not ship, in a
//! project of its own), `docs/own-vehicle.md` (tuning), and the `paper` example (the
//! reproduction of Tables 2-4).

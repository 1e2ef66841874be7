//! The whole DNN + ENMPC dual loop for a vehicle rov-control does not ship, from the
//! published crates only: outer LMPC, event-triggered inner NMPC with its synthesised
//! terminal set, thrust allocation, an earth-fixed current, and a DNN outer policy trained
//! by DAgger from the LMPC; on a helix and on a waypoint path; and the offset-free loop
//! (an estimator of the current in front of the same loop) beside it.

mod vehicle;

use dual_loop::HoldPolicy;
use dual_loop::training::{DaggerSettings, train_outer_dnn};
use dual_loop::vehicle::EstimatorSettings;
use dual_loop::{Dof, DualLoopDesign, DualLoopDesign4, DualLoopSettings, EarthCurrent, Helix, HelixSampler, Mission, OceanCurrent, Outer};
use dual_loop::{PathMission, ThrusterLayout, Waypoints};
use nalgebra::{Vector3, Vector4};
use vehicle::InspectionRov;

type Design = DualLoopDesign4<InspectionRov, 6>;

/// Closes the loop on `mission` and prints one line; `offset_free`: behind the estimator
/// of the current and the model's gaps (4 DOFs: 8 + 2 + 4 = 14 filter states).
fn report<M: Mission<4>>(
    design: &Design,
    method: &str,
    outer: Outer,
    mission: &M,
    offset_free: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    let r = if offset_free {
        design.run(mission, &mut design.offset_free::<_, 14>(design.enmpc_loop(outer)?, &EstimatorSettings::default())?)?
    } else {
        design.run(mission, &mut design.enmpc_loop(outer)?)?
    };
    let w = r.stats_from(100.0).expect("the run reaches the steady window");
    println!(
        "{method:<22} {:<9} avg {:.4} m  max {:.4} m  (t >= 100 s)  {} NMPC solves / {} samples, {} failures, max thrust {:.1} N",
        mission.name(),
        w.avg,
        w.max,
        r.solves,
        r.samples(),
        r.failure_count(),
        r.max_actuator()
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rov = InspectionRov::new();
    let dofs = [Dof::Surge, Dof::Sway, Dof::Heave, Dof::Yaw];
    let layout = ThrusterLayout::from_geometry(&InspectionRov::thrusters(), dofs)?;
    let settings = DualLoopSettings::for_vehicle(&rov, &layout, 0.5)?;
    let design = DualLoopDesign::new(rov.clone(), layout, settings)?;
    let t = design.terminal();
    println!("terminal set: alpha {:.3e}, radius of A + B K {:.3}", t.alpha_verified, t.closed_loop_radius);

    // A current fixed in the earth frame, weakening with depth, with a slow tidal swing.
    let current = OceanCurrent::EarthFixed(EarthCurrent {
        velocity: Vector3::new(0.06, -0.04, 0.0),
        shear: Vector3::new(-0.005, 0.0, 0.0),
        amplitude: Vector3::new(0.02, 0.02, 0.0),
        omega: Vector3::new(0.01, 0.013, 0.0),
        ..Default::default()
    });
    let helix = Helix { ax: 3.0, wx: 0.04, ay: 3.0, wy: 0.04, vz: -0.01 };
    let start = Vector4::new(-0.5, 3.5, 0.0, 0.0);
    let on_helix =
        PathMission::builder("helix", rov.clone(), helix).start(start).current(current.clone()).sample_time(0.5).samples(600).build()?;
    let corners = vec![[0.0, 0.0, 1.0], [8.0, 0.0, 1.0], [8.0, 6.0, 2.0], [0.0, 6.0, 2.0], [0.0, 0.0, 1.0]];
    let path = Waypoints::new(corners, 0.12, 8.0)?;
    let start = Vector4::new(0.4, -0.4, 1.2, 0.0);
    let on_path =
        PathMission::builder("waypoints", rov.clone(), path).start(start).current(current).sample_time(0.5).samples(600).build()?;

    // The DNN, taught by the LMPC on random helices (imitation, then DAgger rounds).
    let training = HelixSampler::default().missions(&rov, 10, 7);
    let (mlp, dagger) = train_outer_dnn(&design, &training, &DaggerSettings::default())?;
    let mse = dagger.train.validation_loss.last().copied().unwrap_or(f64::NAN);
    println!("DNN 16 -> 30 x 4 -> 4: {} samples, {} DAgger rounds, validation MSE {mse:.3e}", dagger.samples, dagger.round_samples.len());

    for (method, outer) in [("LMPC+ENMPC", Outer::Lmpc), ("DNN+ENMPC", Outer::dnn(mlp))] {
        report(&design, method, outer.clone(), &on_helix, false)?;
        report(&design, method, outer.clone(), &on_path, false)?;
        // Offset-free, holding the NMPC's decision between events (the trigger can rest
        // once the predictions include the current). With the derived sigma (1.1 cm/s)
        // the velocity trigger alone lets this light vehicle drift about 6 mm between
        // events, in still water as much as in the current: a solve at least every 3
        // samples and half that sigma hold it to 2 mm with fewer solves (a sweep of both
        // is in docs/robustness.md).
        let mut s = design.settings().clone();
        s.events.hold = HoldPolicy::HoldDecision;
        s.events.max_inter_event = Some(3);
        s.sigma = 0.005;
        let of = design.with_settings(s)?;
        let label = format!("{method} offset-free");
        report(&of, &label, outer.clone(), &on_helix, true)?;
        report(&of, &label, outer, &on_path, true)?;
    }
    Ok(())
}

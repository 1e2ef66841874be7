//! A 3-DOF dynamically positioned surface vessel (surge, sway, yaw) through the published
//! dual loop, with settings derived from the vessel: a station-keeping box with 90 degree
//! heading turns and a circle, in still water and in an earth-fixed current, LMPC + ENMPC
//! and DNN + ENMPC (the DNN taught by the LMPC with DAgger).

mod vessel;

use dual_loop::training::{DaggerSettings, train_outer_dnn};
use dual_loop::{DualLoopDesign, DualLoopDesign3, DualLoopSettings, EarthCurrent, Helix, HelixSampler, Mission, MissionResult};
use dual_loop::{OceanCurrent, Outer, PathMission, Setpoint, StationKeeping};
use nalgebra::Vector3;
use std::f64::consts::FRAC_PI_2;
use vessel::SupplyVessel;

type Design = DualLoopDesign3<SupplyVessel, 3>;

/// Closes the loop on `mission` and prints the steady-window figures.
fn report<M: Mission<3>>(design: &Design, method: &str, outer: Outer, mission: &M, windows: &[(f64, f64)]) -> Result<(), dual_loop::Error> {
    let r: MissionResult<6, 3> = design.run(mission, &mut design.enmpc_loop(outer)?)?;
    let (mut avg, mut max, mut heading, mut n) = (0.0, 0.0f64, 0.0f64, 0);
    for &(t0, t1) in windows {
        let (p, h) = (r.stats(t0, t1).expect("steady window"), r.heading_stats(t0, t1).expect("the vessel has a heading"));
        (avg, max, heading, n) = (avg + p.avg * p.count as f64, max.max(p.max), heading.max(h.max), n + p.count);
    }
    let avg = avg / n as f64;
    println!(
        "{method:<10} {:<16} steady: avg {:.4} m max {:.4} m heading max {:.2} deg | {}/{} solves, {} failures, max thrust {:.2} N",
        mission.name(),
        avg,
        max,
        heading.to_degrees(),
        r.solves,
        r.samples(),
        r.failure_count(),
        r.max_actuator()
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ship = SupplyVessel::new();
    let settings = DualLoopSettings::for_vehicle(&ship, &SupplyVessel::thrusters()?, 0.5)?;
    let design = DualLoopDesign::new(ship.clone(), SupplyVessel::thrusters()?, settings)?;
    let s = design.settings();
    println!(
        "derived: velocity limits {:.3?}, increment limits {:.4?}, sigma {:.2e}",
        s.velocity_limit.as_slice(),
        s.increment_limit.as_slice(),
        s.sigma
    );
    println!("terminal set: alpha {:.3e}, radius of A + B K {:.3}", design.terminal().alpha_verified, design.terminal().closed_loop_radius);

    let still = OceanCurrent::None;
    let current = OceanCurrent::EarthFixed(EarthCurrent::uniform(Vector3::new(0.03, 0.02, 0.0)));
    // The DP box: 3 m sides, a 90 degree turn at every corner, 40 s moves, 60 s holds.
    let corner = |x: f64, y: f64, psi: f64| Setpoint { position: [x, y, 0.0], heading: psi, move_time: 40.0, hold_time: 60.0 };
    let corners =
        vec![corner(3.0, 0.0, 0.0), corner(3.0, 3.0, FRAC_PI_2), corner(0.0, 3.0, 2.0 * FRAC_PI_2), corner(0.0, 0.0, 3.0 * FRAC_PI_2)];
    let dp = |name: &str, c: &OceanCurrent<3>| {
        StationKeeping::builder(name, ship.clone(), corners.clone()).start(Vector3::zeros()).current(c.clone()).sample_time(0.5).build()
    };
    let boxes = [dp("box", &still)?, dp("box-current", &current)?];
    // A circle of 3 m radius at 0.09 m/s, heading along the tangent; steady after 100 s.
    let circle = Helix { ax: 3.0, wx: 0.03, ay: 3.0, wy: 0.03, vz: 0.0 };
    let ring = |name: &str, c: &OceanCurrent<3>| {
        PathMission::builder(name, ship.clone(), circle)
            .start(Vector3::new(0.0, 2.5, 0.0))
            .current(c.clone())
            .sample_time(0.5)
            .samples(800)
            .build()
    };
    let circles = [ring("circle", &still)?, ring("circle-current", &current)?];

    // The DNN, taught by the LMPC on random circles and ellipses (imitation, then DAgger).
    let sampler = HelixSampler { climb_rate: (0.0, 0.0), current_speed: 0.03, ..Default::default() };
    let (mlp, dagger) = train_outer_dnn(&design, &sampler.missions(&ship, 12, 7), &DaggerSettings::default())?;
    let failed: usize = dagger.rounds.iter().map(|r| r.teacher_failures + r.loop_failures).sum();
    let relaxed: usize = dagger.rounds.iter().map(|r| r.relaxed_labels).sum();
    println!(
        "DNN 12 -> 30 x 4 -> 3: {} samples ({relaxed} beyond the velocity limits), {} DAgger rounds, {failed} failed samples (teacher or loop)",
        dagger.samples,
        dagger.round_samples.len()
    );

    for (method, outer) in [("LMPC+ENMPC", Outer::Lmpc), ("DNN+ENMPC", Outer::dnn(mlp))] {
        for m in &boxes {
            report(&design, method, outer.clone(), m, &m.hold_windows().iter().map(|(a, b)| (a + 20.0, *b)).collect::<Vec<_>>())?;
        }
        for m in &circles {
            report(&design, method, outer.clone(), m, &[(100.0, f64::INFINITY)])?;
        }
    }
    Ok(())
}

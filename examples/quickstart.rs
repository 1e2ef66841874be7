//! Quickstart: the paper's 5-DOF ROV (Sec. 2, Table 1) from rest at the origin under a
//! constant wrench tau = [1000 N, 500 N, -300 N, 50 N m, 20 N m], integrated with RK4 at
//! 0.05 s steps for 60 s in still water. Prints CSV, one row every 10 s. (Beyond about
//! 385 s the constant pitch moment has turned the vehicle over to the Euler-angle
//! singularity, and the run ends with that typed error.)
//!
//! Run: `cargo run --release --example quickstart`

use clap::Parser;
use nalgebra::{SVector, Vector5};
use rov_control::prelude::*;
use std::io::Write;

/// The longest run accepted: one day of simulated time (1.7 million RK4 steps).
const MAX_DURATION: f64 = 86_400.0;

/// `--duration`: a finite number of seconds in [0, one day].
fn duration(text: &str) -> Result<f64, String> {
    let d: f64 = text.parse().map_err(|e| format!("{e}"))?;
    if !d.is_finite() || !(0.0..=MAX_DURATION).contains(&d) {
        return Err(format!(
            "must be a finite number of seconds from 0 to {MAX_DURATION} (one day), got {text}"
        ));
    }
    Ok(d)
}

/// The paper's ROV under a constant wrench, open loop, as CSV on stdout (one row per 10 s).
#[derive(Parser)]
struct Cli {
    /// Simulated time, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0, value_parser = duration)]
    duration: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::None)?;
    // One "sample" is one 0.05 s RK4 step.
    let dt = 0.05;
    let sim = Rk4::new(plant, dt, 1)?;
    let tau = Vector5::new(1000.0, 500.0, -300.0, 50.0, 20.0);
    let mut x = SVector::<f64, 10>::zeros();
    let steps_per_row = 200; // 10 s
    let mut out = std::io::stdout().lock();
    let steps = (cli.duration / dt).round() as usize;
    let mut rows = || -> Result<(), Box<dyn std::error::Error>> {
        writeln!(out, "t,xi,eta,zeta,theta,psi,u,v,w,q,r")?;
        for k in 0..=steps {
            if k % steps_per_row == 0 {
                let t = k as f64 * dt;
                let row: Vec<String> = x.iter().map(|v| format!("{v:.6}")).collect();
                writeln!(out, "{t:.1},{}", row.join(","))?;
            }
            x = sim.step(&x, &tau, k)?;
        }
        Ok(out.flush()?)
    };
    // A reader that closes the pipe early (`| head`) ends the run quietly.
    match rows() {
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            Ok(())
        }
        other => other,
    }
}

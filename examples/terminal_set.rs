//! Terminal ingredients of the paper's inner loop (Sec. 3.2.1, Theorem 1, eq. 31-33):
//! the velocity-error dynamics (eq. 24) linearised at e = 0, dtau = 0, nu_d = 0, theta = 0,
//! discretised with RK4 over Ts = 0.5 s (10 sub-steps); Q = 300 I, R = 0.01 I, eps = 1.1;
//! the input polytope is the set of wrenches the thrusters realise (eq. 37-38).
//!
//! Writes `target/paper/terminal.json` (A, B, K, P as row-major nested arrays,
//! alpha_polytope, alpha_verified, eps) and prints the same numbers.
//!
//! Run: `cargo run --release --example terminal_set`

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
use control_core::Rk4;
use mpc_core::{TerminalSet, TerminalSettings};
use nalgebra::{SMatrix, Vector5};
use rov_alloc::ThrusterLayout;
use rov_model::{Rov5Dof, VelocityErrorDynamics};
use std::fmt::Write as _;

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> String {
    let mut s = String::from("[");
    for r in 0..R {
        if r > 0 {
            s.push_str(", ");
        }
        s.push('[');
        for c in 0..C {
            if c > 0 {
                s.push_str(", ");
            }
            // Shortest representation that round-trips (JSON numbers).
            write!(s, "{:e}", m[(r, c)]).unwrap();
        }
        s.push(']');
    }
    s.push(']');
    s
}

fn diag<const N: usize>(m: &SMatrix<f64, N, N>) -> String {
    let v: Vec<String> = (0..N).map(|i| format!("{:.6e}", m[(i, i)])).collect();
    format!("diag[{}]", v.join(", "))
}

/// Theorem 1's terminal ingredients (K, P, alpha) of the paper's inner loop.
#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    output: cli::Output,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // STATUS-terminal_set.txt says whether the files there are this run's (complete) or stale.
    cli::run_marked(&Cli::parse().output.out, "terminal_set", work)
}

fn work() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    let err = VelocityErrorDynamics::new(Rov5Dof::paper(), Vector5::zeros(), Vector5::zeros())?;
    let model = Rk4::new(err, 0.5, 10)?;
    let q = SMatrix::<f64, 5, 5>::identity() * 300.0;
    let r = SMatrix::<f64, 5, 5>::identity() * 0.01;
    let polytope = ThrusterLayout::paper().feasible_tau_polytope()?;
    let settings = TerminalSettings::default();
    let ts = TerminalSet::builder(&model, &q, &r, &polytope)
        .settings(&settings)
        .synthesize()?;

    let json = format!(
        "{{\n  \"A\": {},\n  \"B\": {},\n  \"K\": {},\n  \"P\": {},\n  \"alpha_polytope\": {:e},\n  \"alpha_verified\": {:e},\n  \"eps\": {}\n}}\n",
        rows(&ts.a),
        rows(&ts.b),
        rows(&ts.k),
        rows(&ts.p),
        ts.alpha_polytope,
        ts.alpha_verified,
        ts.eps
    );
    rov_paper::report::write(&cli.output.out, "terminal.json", &json)?;

    println!("Inner-loop terminal ingredients (Theorem 1), convention tau - tau_ff = K e");
    println!("A = {}", diag(&ts.a));
    println!("B = {}", diag(&ts.b));
    println!("K = {}", diag(&ts.k));
    println!("P = {}", diag(&ts.p));
    println!("spectral radius of A + B K: {:.9}", ts.closed_loop_radius);
    println!("eq. 32 relative residual:   {:.3e}", ts.lyapunov_residual);
    println!(
        "alpha_polytope = {:.6e} (limiting face {})",
        ts.alpha_polytope, ts.limiting_face
    );
    println!(
        "alpha_verified = {:.6e} ({} sampled points checked)",
        ts.alpha_verified, ts.points_checked
    );
    let radius = |alpha: f64| (alpha / ts.p.diagonal().max()).sqrt();
    println!(
        "level sets reach |e| = {:.3e} m/s (polytope) and {:.3e} m/s (verified) along the stiffest axis",
        radius(ts.alpha_polytope),
        radius(ts.alpha_verified)
    );
    println!("eps = {}", ts.eps);
    println!("wrote {}", cli.output.out.join("terminal.json").display());
    Ok(())
}

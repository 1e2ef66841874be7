//! Evaluate a network exported from PyTorch on CSV rows (Sec. 3.1.1's outer-loop DNN shape:
//! 20 inputs, 4 hidden layers of 30 ReLU neurons, 5 linear outputs).
//!
//! ```text
//! cargo run --release --example mlp_eval -- WEIGHTS.safetensors < inputs.csv > outputs.csv
//! ```
//!
//! The weights file is what `safetensors.torch.save_file(model.state_dict(), path)` writes
//! for `nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, ReLU, Linear, ReLU, Linear)`:
//! tensors `0.weight`, `0.bias`, `2.weight`, ..., `8.bias`, shapes [out, in] and [out],
//! F32 or F64. Hidden layers use ReLU, the last layer is linear. Each stdin line holds one
//! input row (comma-separated, no header); each stdout line holds the outputs, printed with
//! the shortest representation that round-trips the f64 exactly. Output is all or nothing:
//! on a bad line the program prints the error and no rows, and exits with status 1. A line
//! over 1 MiB or more than 10^7 rows are refused the same way (an endless stream does not
//! exhaust memory).

#[path = "support/cli.rs"]
mod cli;

use clap::Parser;
use nn_infer::{Activation, Mlp};
use std::io::Write;
use std::process::ExitCode;

/// The longest input line read (1 MiB: tens of thousands of inputs).
const MAX_LINE_BYTES: u64 = 1 << 20;
/// The most input rows evaluated in one call.
const MAX_ROWS: usize = 10_000_000;

/// Evaluate a PyTorch safetensors network on CSV rows read from stdin.
#[derive(Parser)]
struct Cli {
    /// The weights (`safetensors.torch.save_file(model.state_dict(), path)`).
    weights: std::path::PathBuf,
    /// Tensor-name prefix (e.g. `net.` for a Sequential stored as an attribute).
    #[arg(long, default_value = "")]
    prefix: String,
}

fn run() -> Result<(), String> {
    let cli = Cli::parse();
    let path = cli.weights;
    let mut net = Mlp::load_safetensors(&path, &cli.prefix, Activation::Relu, Activation::Identity)
        .map_err(|e| e.to_string())?;
    let mut y = vec![0.0; net.outputs()];
    let mut x = Vec::with_capacity(net.inputs());
    let stdin = std::io::stdin();
    // All or nothing: the rows are collected and printed only when every line evaluated,
    // so a failure at line 1000 does not leave 999 rows on stdout that look like a result.
    let mut out = String::new();
    // Bounded input: a line longer than MAX_LINE_BYTES (an endless line) and more than
    // MAX_ROWS rows (an endless stream, whose rows would be held for the all-or-nothing
    // output) are refused instead of growing memory until it runs out.
    let mut reader = stdin.lock();
    let mut line = String::new();
    for n in 0.. {
        line.clear();
        let more =
            control_core::files::read_line_bounded(&mut reader, &mut line, MAX_LINE_BYTES, "stdin")
                .map_err(|e| format!("line {}: {e}", n + 1))?;
        if !more {
            break;
        }
        if n >= MAX_ROWS {
            return Err(format!(
                "more than {MAX_ROWS} input rows: split the input (the output is all or nothing and is held until the end)"
            ));
        }
        if line.trim().is_empty() {
            continue;
        }
        x.clear();
        for field in line.split(',') {
            let v: f64 = field
                .trim()
                .parse()
                .map_err(|_| format!("line {}: {:?} is not a number", n + 1, field.trim()))?;
            x.push(v);
        }
        net.forward(&x, &mut y)
            .map_err(|e| format!("line {}: {e}", n + 1))?;
        let row: Vec<String> = y.iter().map(|v| format!("{v:?}")).collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.as_bytes())
        .and_then(|()| stdout.flush())
        .map_err(|e| format!("stdout: {e}"))
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mlp_eval: {e}");
            ExitCode::FAILURE
        }
    }
}

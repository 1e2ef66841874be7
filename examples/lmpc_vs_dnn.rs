//! Sec. 3.1.2 and Fig. 6: the outer LMPC and the DNN on the same inputs, 20 sets of 800
//! (the eq. 40 run and random helices; the LMPC drives, the DNN is evaluated beside it).
//! Writes `target/paper/lmpc_vs_dnn/{fig6,timing}.csv` and prints the totals.
//!
//! Run: `cargo run --release --example lmpc_vs_dnn`

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dnn = rov_paper::dnn::committed_network()?;
    let t = rov_paper::report::lmpc_vs_dnn(&dnn, 20, std::path::Path::new("target/paper"))?;
    print!(
        "{}",
        std::fs::read_to_string("target/paper/lmpc_vs_dnn/timing.csv")?
    );
    println!("RMS difference per channel: {:?}", t.rms_difference);
    Ok(())
}

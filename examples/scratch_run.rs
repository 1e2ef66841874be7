//! scratch
use rov_paper::*;
fn main() {
    let sc = Scenario::sec42(DisturbanceKind::None);
    for m in [
        Method::LmpcNmpc,
        Method::LmpcEnmpc,
        Method::Nmpc,
        Method::Enmpc,
    ] {
        let t = std::time::Instant::now();
        let r = run(m, &sc, None, &RunOptions::default()).unwrap();
        let w = r.window.unwrap();
        let wh = r.whole.unwrap();
        println!(
            "{:12} avg {:.4} max {:.4} min {:.4} rmse {:.4} | whole max {:.3} | solves {} fails {} | {:.1}s | final err {:.4}",
            m.name(),
            w.avg,
            w.max,
            w.min,
            w.rmse,
            wh.max,
            r.solves,
            r.failures.len(),
            t.elapsed().as_secs_f64(),
            r.position_error.last().unwrap()
        );
        if let Some(f) = r.failures.first() {
            println!("   first failure {:?}", f);
        }
    }
}

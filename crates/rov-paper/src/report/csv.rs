//! CSV writers of the experiments (tables, per-sample series) and the file writer.

use super::*;
use crate::{Method, PaperError, RunResult};
use dual_loop::metrics::ErrorStats;
use std::fmt::Write as _;
use std::path::Path;

/// `method,avg_m,max_m,min_m,rmse_m,iterations` rows; `window` picks the statistics.
pub fn table_csv(rows: &[(Method, &Outcome)], window: bool) -> String {
    let mut s = String::from("method,avg_m,max_m,min_m,rmse_m,iterations\n");
    for (m, o) in rows {
        match o {
            Ok(r) => match if window { r.window } else { r.whole } {
                Some(st) => {
                    let _ = writeln!(
                        s,
                        "{},{:.6},{:.6},{:.6},{:.6},{}",
                        m.name(),
                        st.avg,
                        st.max,
                        st.min,
                        st.rmse,
                        r.solves
                    );
                }
                None => {
                    let _ = writeln!(s, "{},nan,nan,nan,nan,{}", m.name(), r.solves);
                }
            },
            Err(_) => {
                let _ = writeln!(s, "{},nan,nan,nan,nan,0", m.name());
            }
        }
    }
    s
}

/// Per-sample series of a run: time, position, desired position, error, commanded and
/// realised tau, thruster forces, whether the controller solved.
pub fn series_csv(r: &RunResult) -> String {
    trace_csv(
        "t,xi,eta,zeta,theta,psi,u,v,w,q,r,xi_d,eta_d,zeta_d,error_m,tau_x,tau_y,tau_z,tau_m,tau_n,f1,f2,f3,f4,f5,f6,solved",
        &r.trace,
        &r.desired,
        &r.position_error,
    )
}

/// A closed-loop trace as CSV under `header`: per sample the time, the state, the desired
/// position, the position error, the realised input, the actuator channels and whether the
/// controller solved (any vehicle size).
pub fn trace_csv<const NX: usize, const NU: usize>(
    header: &str,
    trace: &dual_loop::Trace<NX, NU>,
    desired: &[[f64; 3]],
    position_error: &[f64],
) -> String {
    let mut s = format!("{header}\n");
    for k in 0..trace.t.len() {
        let _ = write!(s, "{}", trace.t[k]);
        for v in trace.x[k].iter() {
            let _ = write!(s, ",{v:.9}");
        }
        for v in desired[k] {
            let _ = write!(s, ",{v:.9}");
        }
        let _ = write!(s, ",{:.9}", position_error[k]);
        for v in trace.realised[k].iter() {
            let _ = write!(s, ",{v:.6}");
        }
        for v in &trace.actuators[k] {
            let _ = write!(s, ",{v:.6}");
        }
        let _ = writeln!(s, ",{}", u8::from(trace.steps[k].solved));
    }
    s
}

/// The largest output file read back (256 MiB; the largest the paper run writes is a few
/// MB).
pub const MAX_READ_BYTES: u64 = 256 << 20;

/// Reads back a text file of a run's output folder: a regular file (a FIFO or device put
/// in its place is refused before it is opened), at most [`MAX_READ_BYTES`], UTF-8.
///
/// # Errors
/// [`PaperError::Setup`] naming the path and the cause.
pub fn read_text(path: &Path) -> Result<String, PaperError> {
    control_core::files::read_text_bounded(path, MAX_READ_BYTES)
        .map_err(|e| PaperError::Setup(e.to_string()))
}

/// Writes `text` to `dir/name` atomically, creating `dir`: the text goes to a temporary
/// file beside the target, which is then renamed over it, so a reader (or a run that is
/// killed half-way) never sees a half-written file.
///
/// # Errors
/// [`PaperError::Setup`] with the path when the file cannot be written.
pub fn write(dir: &Path, name: &str, text: &str) -> Result<(), PaperError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| PaperError::Setup(format!("{}: {e}", dir.display())))?;
    let p = dir.join(name);
    replace_atomically(&p, |tmp| {
        std::fs::write(tmp, text).map_err(|e| PaperError::Setup(format!("{}: {e}", p.display())))
    })
}

/// Produces `path` through `make`, which writes a temporary file beside it (same
/// extension, so that a plotting backend picks the same format), then renames that over
/// `path`: a crash or a full disk half-way leaves the previous file (or none), never a
/// truncated one, and no temporary file on an error.
///
/// # Errors
/// `make`'s error, or the rename's ([`PaperError::Setup`] with the path).
pub fn replace_atomically(
    path: &Path,
    make: impl FnOnce(&Path) -> Result<(), PaperError>,
) -> Result<(), PaperError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp.{ext}", std::process::id()));
    let result = make(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path)
            .map_err(|e| PaperError::Setup(format!("{}: {e}", path.display())))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

pub(crate) fn fmt_stats(st: Option<ErrorStats>) -> String {
    match st {
        Some(s) => format!("{:.4} | {:.4} | {:.4} | {:.4}", s.avg, s.max, s.min, s.rmse),
        None => "- | - | - | -".into(),
    }
}

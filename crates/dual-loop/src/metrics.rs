//! Tracking metrics: error statistics over a window, effort, oscillation, inter-event times.

/// Avg / Max / Min / RMSE of a series over a window (the paper's Tables 2-4 columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Mean.
    pub avg: f64,
    /// Maximum.
    pub max: f64,
    /// Minimum.
    pub min: f64,
    /// Root mean square.
    pub rmse: f64,
    /// Samples in the window.
    pub count: usize,
}

/// Statistics of `values[k]` over the samples with `t0 <= t[k] < t1`; `None` when the
/// window holds no sample or a value is not finite.
///
/// ```
/// use dual_loop::metrics::window_stats;
/// let t = [0.0, 0.5, 1.0, 1.5, 2.0];
/// let e = [9.0, 3.0, 4.0, 0.0, 9.0];
/// // The window [0.5, 2.0) holds 3, 4, 0.
/// let s = window_stats(&t, &e, 0.5, 2.0).unwrap();
/// assert_eq!((s.count, s.max, s.min), (3, 4.0, 0.0));
/// assert!((s.avg - 7.0 / 3.0).abs() < 1e-15);
/// assert!((s.rmse - (25.0f64 / 3.0).sqrt()).abs() < 1e-15);
/// assert!(window_stats(&t, &e, 5.0, 6.0).is_none());
/// ```
pub fn window_stats(t: &[f64], values: &[f64], t0: f64, t1: f64) -> Option<ErrorStats> {
    let mut sum = 0.0;
    let mut sq = 0.0;
    let mut max = f64::NEG_INFINITY;
    let mut min = f64::INFINITY;
    let mut count = 0;
    for (tk, v) in t.iter().zip(values) {
        if *tk >= t0 && *tk < t1 {
            if !v.is_finite() {
                return None;
            }
            sum += v;
            sq += v * v;
            max = max.max(*v);
            min = min.min(*v);
            count += 1;
        }
    }
    (count > 0).then(|| ErrorStats {
        avg: sum / count as f64,
        max,
        min,
        rmse: (sq / count as f64).sqrt(),
        count,
    })
}

/// Euclidean distance per sample between two sequences of 3D points.
///
/// ```
/// use dual_loop::metrics::distance_series;
/// let d = distance_series(&[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], &[[3.0, 4.0, 0.0], [1.0, 1.0, 1.0]]);
/// assert_eq!(d, vec![5.0, 0.0]);
/// ```
pub fn distance_series(a: &[[f64; 3]], b: &[[f64; 3]]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .collect()
}

/// Why a metric could not be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetricsError {
    /// The rows (one per sample) do not all have the same number of channels.
    #[error("row {row} has {got} channels, the first row has {expected}")]
    Ragged {
        /// The first row of another width.
        row: usize,
        /// The first row's width.
        expected: usize,
        /// This row's width.
        got: usize,
    },
}

fn check_rows(rows: &[Vec<f64>]) -> Result<usize, MetricsError> {
    let width = rows.first().map_or(0, |r| r.len());
    match rows.iter().position(|r| r.len() != width) {
        Some(row) => Err(MetricsError::Ragged {
            row,
            expected: width,
            got: rows[row].len(),
        }),
        None => Ok(width),
    }
}

/// Total variation sum_k |u_{k+1} - u_k| of each channel (a thruster-oscillation measure).
///
/// # Errors
/// [`MetricsError::Ragged`] when the rows differ in width.
///
/// ```
/// use dual_loop::metrics::total_variation;
/// // Channel 0 oscillates (+1, -1, +1), channel 1 ramps.
/// let tv = total_variation(&[vec![1.0, 0.0], vec![-1.0, 1.0], vec![1.0, 2.0]])?;
/// assert_eq!(tv, vec![4.0, 2.0]);
/// assert!(total_variation(&[vec![1.0], vec![1.0, 2.0]]).is_err()); // ragged rows
/// # Ok::<(), dual_loop::metrics::MetricsError>(())
/// ```
pub fn total_variation(rows: &[Vec<f64>]) -> Result<Vec<f64>, MetricsError> {
    let width = check_rows(rows)?;
    let mut tv = vec![0.0; width];
    for w in rows.windows(2) {
        for (i, acc) in tv.iter_mut().enumerate() {
            *acc += (w[1][i] - w[0][i]).abs();
        }
    }
    Ok(tv)
}

/// Mean of |u_i| per channel (control effort).
///
/// # Errors
/// [`MetricsError::Ragged`] when the rows differ in width.
///
/// ```
/// use dual_loop::metrics::mean_abs;
/// assert_eq!(mean_abs(&[vec![1.0, -4.0], vec![-3.0, 0.0]])?, vec![2.0, 2.0]);
/// # Ok::<(), dual_loop::metrics::MetricsError>(())
/// ```
pub fn mean_abs(rows: &[Vec<f64>]) -> Result<Vec<f64>, MetricsError> {
    let width = check_rows(rows)?;
    let n = rows.len().max(1) as f64;
    let mut m = vec![0.0; width];
    for r in rows {
        for (i, acc) in m.iter_mut().enumerate() {
            *acc += r[i].abs() / n;
        }
    }
    Ok(m)
}

/// Samples between consecutive `true` flags.
///
/// ```
/// use dual_loop::metrics::inter_event_times;
/// assert_eq!(inter_event_times(&[true, false, false, true, true, false, true]), vec![3, 1, 2]);
/// ```
pub fn inter_event_times(events: &[bool]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut last = None;
    for (k, e) in events.iter().enumerate() {
        if *e {
            if let Some(l) = last {
                out.push(k - l);
            }
            last = Some(k);
        }
    }
    out
}

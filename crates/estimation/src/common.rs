//! What both filters share: settings, statistics, the gate, and the covariance checks.

use crate::Error;
use nalgebra::{SMatrix, SVector};

/// The estimate a filter starts from: the state's mean and covariance (a Gaussian prior).
///
/// ```
/// use state_estimation::Prior;
/// use nalgebra::{Matrix2, Vector2};
/// // Position known to 1 m, velocity to 0.1 m/s (standard deviations), uncorrelated.
/// let prior = Prior::new(Vector2::new(10.0, 0.0), Matrix2::new(1.0, 0.0, 0.0, 0.01));
/// assert_eq!(prior.covariance[(1, 1)], 0.01);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior<const NX: usize> {
    /// The initial state estimate x0.
    pub state: SVector<f64, NX>,
    /// Its covariance P0 (symmetric positive definite).
    pub covariance: SMatrix<f64, NX, NX>,
}

impl<const NX: usize> Prior<NX> {
    /// The prior with mean `state` and covariance `covariance`.
    ///
    /// ```
    /// use state_estimation::Prior;
    /// use nalgebra::{Matrix3, Vector3};
    /// let prior = Prior::new(Vector3::new(0.0, 0.0, 5.0), Matrix3::identity() * 0.25); // 0.5 m each
    /// assert_eq!(prior.state[2], 5.0);
    /// ```
    pub fn new(state: SVector<f64, NX>, covariance: SMatrix<f64, NX, NX>) -> Self {
        Self { state, covariance }
    }
}

/// Settings shared by [`crate::Ekf`] and [`crate::Ukf`]. `Default` gates at 99.99 %.
///
/// ```
/// use state_estimation::FilterSettings;
/// // Gate readings at 99 % instead of 99.99 % (more outliers rejected, some good readings too).
/// let settings = FilterSettings { gate_probability: Some(0.99) };
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// Innovation gate: a reading whose normalised innovation squared (NIS) exceeds the
    /// chi-square quantile of this probability (degrees of freedom: the reading's size) is
    /// rejected and counted, not fused. `None` fuses every finite reading. Default
    /// `Some(0.9999)`: one consistent reading in 10,000 is lost, an acoustic outlier of
    /// metres is not fused.
    pub gate_probability: Option<f64>,
}

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            gate_probability: Some(0.9999),
        }
    }
}

impl FilterSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a gate probability outside (0, 1).
    ///
    /// ```
    /// use state_estimation::FilterSettings;
    /// assert!(FilterSettings::default().validate().is_ok());
    /// assert!(FilterSettings { gate_probability: None }.validate().is_ok()); // no gate
    /// assert!(FilterSettings { gate_probability: Some(1.0) }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(p) = self.gate_probability
            && !(p > 0.0 && p < 1.0)
        {
            return Err(Error::InvalidSetting {
                field: "gate_probability",
                value: p,
                reason: "must be in (0, 1)",
            });
        }
        Ok(())
    }
}

/// What a filter has done since construction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FilterStats {
    /// Predictions (time updates).
    pub predictions: usize,
    /// Readings fused.
    pub accepted: usize,
    /// Readings rejected by the innovation gate.
    pub rejected: usize,
    /// The last reading's normalised innovation squared, r^T S^-1 r.
    pub last_nis: f64,
}

/// What became of one reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateOutcome {
    /// Fused.
    Accepted {
        /// Its normalised innovation squared.
        nis: f64,
    },
    /// Rejected by the gate: the state and covariance are unchanged.
    Rejected {
        /// Its normalised innovation squared.
        nis: f64,
        /// The gate it exceeded.
        threshold: f64,
    },
}

impl UpdateOutcome {
    /// Whether the reading was fused.
    ///
    /// ```
    /// use state_estimation::UpdateOutcome;
    /// assert!(UpdateOutcome::Accepted { nis: 0.4 }.accepted());
    /// assert!(!UpdateOutcome::Rejected { nis: 40.0, threshold: 15.1 }.accepted());
    /// ```
    pub fn accepted(&self) -> bool {
        matches!(self, UpdateOutcome::Accepted { .. })
    }
}

/// Gates cached for readings of 1..=`CACHED` components (a quantile costs a bisection).
const CACHED: usize = 12;

/// The chi-square gates of one probability, by degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Gates {
    probability: Option<f64>,
    table: [f64; CACHED],
}

impl Gates {
    pub(crate) fn new(settings: &FilterSettings) -> Result<Self, Error> {
        settings.validate()?;
        let mut table = [f64::INFINITY; CACHED];
        if let Some(p) = settings.gate_probability {
            for (i, t) in table.iter_mut().enumerate() {
                *t = crate::chi2_quantile(i + 1, p);
            }
        }
        Ok(Self {
            probability: settings.gate_probability,
            table,
        })
    }

    /// The gate of a reading with `dof` components (infinite without a gate).
    pub(crate) fn threshold(&self, dof: usize) -> f64 {
        match self.probability {
            None => f64::INFINITY,
            Some(p) => self
                .table
                .get(dof.wrapping_sub(1))
                .copied()
                .unwrap_or_else(|| crate::chi2_quantile(dof, p)),
        }
    }
}

/// Refuses a reading with a NaN or an infinity.
pub(crate) fn check_reading<const NY: usize>(y: &SVector<f64, NY>) -> Result<(), Error> {
    match y.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteMeasurement {
            index,
            value: y[index],
        }),
        None => Ok(()),
    }
}

/// (M + M^T) / 2: rounding makes products like A P A^T drift from symmetry.
pub(crate) fn symmetrize<const N: usize>(m: &mut SMatrix<f64, N, N>) {
    for i in 0..N {
        for j in 0..i {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

fn asymmetry<const N: usize>(m: &SMatrix<f64, N, N>) -> Option<(usize, usize)> {
    let scale = m
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    for i in 0..N {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                return Some((i, j));
            }
        }
    }
    None
}

/// Refuses a matrix with a NaN or an infinity, naming the entry.
fn check_entries_finite<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<(), Error> {
    // The vectorised test first; the search for the entry to name only when it fails.
    if control_core::all_finite(m.as_slice()) {
        return Ok(());
    }
    match m.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(Error::NotPositiveDefinite {
            what,
            detail: format!(": entry {i} is {}", m.as_slice()[i]),
        }),
        None => Ok(()),
    }
}

/// The Cholesky factor of a finite, symmetric `m`, or the error saying why there is none.
fn cholesky_of_symmetric<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Const<N>>, Error> {
    let fail = |detail: String| Error::NotPositiveDefinite { what, detail };
    if let Some(i) = (0..N).find(|&i| m[(i, i)] <= 0.0) {
        return Err(fail(format!(": diagonal entry {i} is {}", m[(i, i)])));
    }
    m.cholesky()
        .ok_or_else(|| fail(": no Cholesky factor (an eigenvalue is zero or negative)".into()))
}

/// Checks that `m` is finite, symmetric and positive definite (a Cholesky factor exists).
pub(crate) fn check_spd<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Const<N>>, Error> {
    check_entries_finite(what, m)?;
    if let Some((i, j)) = asymmetry(m) {
        return Err(Error::NotPositiveDefinite {
            what,
            detail: format!(
                ": entries ({i}, {j}) = {} and ({j}, {i}) = {} differ",
                m[(i, j)],
                m[(j, i)]
            ),
        });
    }
    cholesky_of_symmetric(what, m)
}

/// [`check_spd`] where the factor is not needed (a sensor's noise R, checked at every
/// reading): a diagonal matrix with positive, finite diagonal entries passes at once (its
/// Cholesky factor exists: the square roots of its diagonal); any other goes through
/// [`check_spd`], so the verdicts and errors are the same.
pub(crate) fn check_spd_verdict<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<(), Error> {
    if is_positive_diagonal(m) {
        return Ok(());
    }
    check_spd(what, m).map(|_| ())
}

/// Whether every off-diagonal entry of `m` is zero and every diagonal one positive and
/// finite (a NaN fails both tests).
fn is_positive_diagonal<const N: usize>(m: &SMatrix<f64, N, N>) -> bool {
    (0..N).all(|j| {
        (0..N).all(|i| {
            let v = m[(i, j)];
            if i == j {
                v > 0.0 && v.is_finite()
            } else {
                v == 0.0
            }
        })
    })
}

/// [`check_spd`] for a matrix symmetric by construction (just symmetrised): the same
/// checks and errors without the scan for asymmetry.
pub(crate) fn check_pd_symmetric<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Const<N>>, Error> {
    check_entries_finite(what, m)?;
    cholesky_of_symmetric(what, m)
}

/// Whether the symmetric `m` has a Cholesky factor (every pivot positive and finite), by
/// an in-place right-looking factorisation of a copy that keeps nothing but the verdict.
/// `#[inline(always)]`, so that it is compiled into the callers' AVX2 builds (nalgebra's
/// factorisation is a call in the baseline build). A NaN fails a pivot's `> 0`.
///
/// Every column operation runs over the whole column (rows 0..N): the lower triangle gets
/// the factorisation's values, the upper one (never read: pivots are diagonal entries, the
/// multipliers lower ones) whatever the same operations leave there. Loops of a fixed
/// length vectorise without the ragged loops' control: three times the (cheap)
/// multiply-adds, 2,556 fewer instructions per 13-state filter cycle (5 %, cachegrind).
#[inline(always)]
fn has_cholesky_factor<const N: usize>(m: &SMatrix<f64, N, N>) -> bool {
    let mut a = *m;
    let a = a.as_mut_slice();
    for j in 0..N {
        let pivot = a[j * N + j];
        if !(pivot > 0.0 && pivot.is_finite()) {
            return false;
        }
        let d = pivot.sqrt();
        for i in 0..N {
            a[j * N + i] /= d;
        }
        // The trailing lower triangle less the outer product of column j.
        for k in (j + 1)..N {
            let s = a[j * N + k];
            for i in 0..N {
                a[k * N + i] -= a[j * N + i] * s;
            }
        }
    }
    true
}

/// [`check_pd_symmetric`] where the factor is not needed: the AVX2 build of the test
/// first, nalgebra's factorisation (and its error) only when that test fails, so that a
/// matrix either factorisation accepts passes.
pub(crate) fn check_pd_symmetric_verdict<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<(), Error> {
    if control_core::with_avx2_fma(
        #[inline(always)]
        || has_cholesky_factor(m),
    ) {
        return Ok(());
    }
    check_pd_symmetric(what, m).map(|_| ())
}

/// A Cholesky factor L (m = L L^T) computed and applied by the same operations in the same
/// order as nalgebra 0.35's `Cholesky::new` and `Cholesky::solve` (left-looking columns,
/// `axpy` updates, the backward solve's dot products with nalgebra's eight running sums),
/// so every value is bit-identical to nalgebra's (tested), but `#[inline(always)]`: inside
/// the estimators' AVX2 closures it is compiled for AVX2 with them, where nalgebra's
/// factorisation and its triangular solves over dynamic views were baseline-code calls
/// (a sixth of the 17-state offset-free filter's cycle).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Factor<const N: usize> {
    l: SMatrix<f64, N, N>,
}

impl<const N: usize> Factor<N> {
    /// The factor of the symmetric `m` (its lower triangle is read), or None when a pivot
    /// is zero, negative or NaN (nalgebra's `try_sqrt` refusal).
    #[inline(always)]
    pub(crate) fn new(m: &SMatrix<f64, N, N>) -> Option<Self> {
        let mut l = *m;
        {
            let a = l.as_mut_slice();
            for j in 0..N {
                for k in 0..j {
                    let factor = -a[k * N + j];
                    for i in j..N {
                        a[j * N + i] += factor * a[k * N + i];
                    }
                }
                let diag = a[j * N + j];
                // nalgebra: zero refused, then `try_sqrt` (None below zero and for NaN).
                if diag.is_nan() || diag <= 0.0 {
                    return None;
                }
                let denom = diag.sqrt();
                a[j * N + j] = denom;
                for i in (j + 1)..N {
                    a[j * N + i] /= denom;
                }
            }
        }
        // The strict upper triangle as nalgebra leaves it: zero (its `Cholesky::l`).
        for j in 0..N {
            for i in 0..j {
                l[(i, j)] = 0.0;
            }
        }
        Some(Self { l })
    }

    /// m^-1 b: L y = b forward, then L^T x = y backward. Each column of b goes through
    /// nalgebra's operations in nalgebra's order; the columns are independent, so they are
    /// interleaved row by row (the divisions of different columns overlap instead of
    /// waiting on each other, one column's chain of N divisions at a time).
    #[inline(always)]
    pub(crate) fn solve<const C: usize>(&self, b: &SMatrix<f64, N, C>) -> SMatrix<f64, N, C> {
        let l = self.l.as_slice();
        let mut x = *b;
        let xs = x.as_mut_slice();
        for i in 0..N {
            let d = l[i * N + i];
            for c in 0..C {
                let coeff = xs[c * N + i] / d;
                xs[c * N + i] = coeff;
                for r in (i + 1)..N {
                    xs[c * N + r] += -coeff * l[i * N + r];
                }
            }
        }
        for i in (0..N).rev() {
            let d = l[i * N + i];
            let li = &l[i * N + i + 1..(i + 1) * N];
            for c in 0..C {
                let dot = nalgebra_dot(li, &xs[c * N + i + 1..(c + 1) * N]);
                xs[c * N + i] = (xs[c * N + i] - dot) / d;
            }
        }
        x
    }
}

/// nalgebra 0.35's dot product of two dynamic-length slices (`dotx`): eight running sums
/// over whole blocks of eight, folded in pairs (0 + 4, 1 + 5, 2 + 6, 3 + 7), then the rest
/// in order.
#[inline(always)]
fn nalgebra_dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    let mut acc = [0.0f64; 8];
    let mut i = 0;
    while n - i >= 8 {
        for (k, s) in acc.iter_mut().enumerate() {
            *s += a[i + k] * b[i + k];
        }
        i += 8;
    }
    let mut res = 0.0;
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for k in i..n {
        res += a[k] * b[k];
    }
    res
}

/// [`check_pd_symmetric`] returning a [`Factor`] computed in the AVX2 build: the same
/// checks in the same order and the same errors.
pub(crate) fn check_pd_symmetric_factor<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<Factor<N>, Error> {
    check_entries_finite(what, m)?;
    match control_core::with_avx2_fma(
        #[inline(always)]
        || Factor::new(m),
    ) {
        Some(f) => Ok(f),
        // The diagonal's message or nalgebra's refusal, as before (nalgebra runs the same
        // operations, so it refuses too; the refusal stands either way).
        None => Err(match cholesky_of_symmetric(what, m) {
            Err(e) => e,
            Ok(_) => Error::NotPositiveDefinite {
                what,
                detail: ": no Cholesky factor (an eigenvalue is zero or negative)".into(),
            },
        }),
    }
}

/// Checks that `m` is finite, symmetric and positive semidefinite (a process noise may be
/// zero in some directions): m + 1e-10 max|m| I has a Cholesky factor.
pub(crate) fn check_psd<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
) -> Result<(), Error> {
    let fail = |detail: String| Error::NotPositiveDefinite { what, detail };
    check_entries_finite(what, m)?;
    if let Some((i, j)) = asymmetry(m) {
        return Err(fail(format!(": entries ({i}, {j}) and ({j}, {i}) differ")));
    }
    if let Some(i) = (0..N).find(|&i| m[(i, i)] < 0.0) {
        return Err(fail(format!(
            " (positive semidefinite required): diagonal entry {i} is {}",
            m[(i, i)]
        )));
    }
    let scale = m.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300);
    let shifted = m + SMatrix::<f64, N, N>::identity() * (1e-10 * scale);
    if shifted.cholesky().is_none() {
        return Err(fail(
            " (positive semidefinite required): it has a negative eigenvalue".into(),
        ));
    }
    Ok(())
}

/// What every filter carries: the estimate, its covariance, the process noise, the sample
/// index, the gates and the statistics, with the checks and the steps they share.
#[derive(Debug, Clone)]
pub(crate) struct Estimate<const NX: usize> {
    pub(crate) x: SVector<f64, NX>,
    pub(crate) p: SMatrix<f64, NX, NX>,
    pub(crate) q: SMatrix<f64, NX, NX>,
    pub(crate) k: usize,
    pub(crate) gates: Gates,
    pub(crate) stats: FilterStats,
}

impl<const NX: usize> Estimate<NX> {
    /// Checks and stores the initial estimate: finite x0, SPD P0, PSD Q, valid settings.
    pub(crate) fn new(
        x0: SVector<f64, NX>,
        p0: SMatrix<f64, NX, NX>,
        q: SMatrix<f64, NX, NX>,
        settings: &FilterSettings,
    ) -> Result<Self, Error> {
        control_core::check_finite("initial state", x0.as_slice())?;
        check_spd("initial covariance P0", &p0)?;
        check_psd("process noise Q", &q)?;
        Ok(Self {
            x: x0,
            p: p0,
            q,
            k: 0,
            gates: Gates::new(settings)?,
            stats: FilterStats::default(),
        })
    }

    /// Replaces the estimate after the same checks.
    pub(crate) fn reset(
        &mut self,
        x: SVector<f64, NX>,
        p: SMatrix<f64, NX, NX>,
    ) -> Result<(), Error> {
        control_core::check_finite("reset state", x.as_slice())?;
        check_spd("reset covariance", &p)?;
        self.x = x;
        self.p = p;
        Ok(())
    }

    /// Records a reading's NIS and, if it fails the gate of an `ny`-component reading,
    /// counts it and returns the rejection.
    pub(crate) fn gate(&mut self, nis: f64, ny: usize) -> Option<UpdateOutcome> {
        self.stats.last_nis = nis;
        let threshold = self.gates.threshold(ny);
        if nis.is_nan() || nis > threshold {
            self.stats.rejected += 1;
            return Some(UpdateOutcome::Rejected { nis, threshold });
        }
        None
    }

    /// Checks and stores a fused reading's result.
    pub(crate) fn accept(
        &mut self,
        x: SVector<f64, NX>,
        mut p: SMatrix<f64, NX, NX>,
        nis: f64,
    ) -> Result<UpdateOutcome, Error> {
        symmetrize(&mut p);
        check_pd_symmetric_verdict("updated covariance", &p)?;
        control_core::check_finite("updated state", x.as_slice())?;
        self.x = x;
        self.p = p;
        self.stats.accepted += 1;
        Ok(UpdateOutcome::Accepted { nis })
    }

    /// Stores a prediction.
    pub(crate) fn advance(&mut self, x: SVector<f64, NX>, p: SMatrix<f64, NX, NX>) {
        self.x = x;
        self.p = p;
        self.k += 1;
        self.stats.predictions += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::{Factor, has_cholesky_factor};
    use nalgebra::SMatrix;

    /// `Factor` against nalgebra's `Cholesky`, bit for bit: the factor, a vector solve and
    /// a matrix solve, on B B^T + N I.
    fn factor_is_nalgebras<const N: usize, const C: usize>(b: &[f64], rhs: &[f64]) {
        let b = SMatrix::<f64, N, N>::from_column_slice(&b[..N * N]);
        let m = b * b.transpose() + SMatrix::<f64, N, N>::identity() * N as f64;
        let rhs = SMatrix::<f64, N, C>::from_column_slice(&rhs[..N * C]);
        let ours = Factor::new(&m).expect("SPD");
        let theirs = m.cholesky().expect("SPD");
        assert_eq!(ours.l, theirs.l(), "factor, N = {N}");
        assert_eq!(
            ours.solve(&rhs),
            theirs.solve(&rhs),
            "matrix solve, N = {N}"
        );
        let v = rhs.column(0).into_owned();
        assert_eq!(ours.solve(&v), theirs.solve(&v), "vector solve, N = {N}");
        // Inside the AVX2 build too.
        let fast = control_core::with_avx2_fma(
            #[inline(always)]
            || Factor::new(&m).map(|f| f.solve(&rhs)),
        );
        assert_eq!(fast, Some(theirs.solve(&rhs)), "AVX2 solve, N = {N}");
    }

    proptest::proptest! {
        /// The in-place test agrees with the eigenvalues (independent truth) on symmetric
        /// matrices whose smallest eigenvalue is set away from zero, either side.
        #[test]
        fn the_cholesky_test_agrees_with_the_eigenvalues(
            b in proptest::collection::vec(-1.0f64..1.0, 81),
            shift in -1.0f64..1.0,
        ) {
            let b = SMatrix::<f64, 9, 9>::from_column_slice(&b);
            let sym = (b + b.transpose()) * 0.5;
            let min = sym.symmetric_eigenvalues().min();
            // Smallest eigenvalue moved to `shift`, kept at least 1e-3 from zero.
            let shift = if shift.abs() < 1e-3 { 1e-3 } else { shift };
            let m = sym + SMatrix::<f64, 9, 9>::identity() * (shift - min);
            proptest::prop_assert_eq!(has_cholesky_factor(&m), shift > 0.0);
            proptest::prop_assert_eq!(has_cholesky_factor(&m), m.cholesky().is_some());
        }
    }

    proptest::proptest! {
        #[test]
        fn the_factor_and_its_solves_are_nalgebras_to_the_bit(
            b in proptest::collection::vec(-2.0f64..2.0, 17 * 17),
            rhs in proptest::collection::vec(-5.0f64..5.0, 17 * 17),
        ) {
            // Sizes below and above the dot product's blocks of eight (the 13- and
            // 17-state filters' S is 6 x 6 to 10 x 10; their P 13 x 13 and 17 x 17).
            factor_is_nalgebras::<3, 2>(&b, &rhs);
            factor_is_nalgebras::<6, 13>(&b, &rhs);
            factor_is_nalgebras::<10, 17>(&b, &rhs);
            factor_is_nalgebras::<17, 17>(&b, &rhs);
        }
    }

    #[test]
    fn the_factor_refuses_what_nalgebra_refuses() {
        let indefinite = nalgebra::Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(Factor::new(&indefinite).is_none() && indefinite.cholesky().is_none());
        let singular = nalgebra::Matrix2::new(1.0, 1.0, 1.0, 1.0);
        assert_eq!(
            Factor::new(&singular).is_none(),
            singular.cholesky().is_none()
        );
        let nan = nalgebra::Matrix2::new(f64::NAN, 0.0, 0.0, 1.0);
        assert!(Factor::new(&nan).is_none() && nan.cholesky().is_none());
    }

    #[test]
    fn a_non_finite_entry_fails_the_cholesky_test() {
        for (i, j) in [(0, 0), (3, 1), (4, 4), (4, 0)] {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut m = SMatrix::<f64, 5, 5>::identity() * 2.0;
                m[(i, j)] = bad;
                m[(j, i)] = bad;
                assert!(!has_cholesky_factor(&m), "({i}, {j}) = {bad}");
            }
        }
        assert!(has_cholesky_factor(&SMatrix::<f64, 5, 5>::identity()));
    }

    /// The noise check's diagonal fast path gives `check_spd`'s verdict and error for every
    /// kind of matrix: positive diagonals, a zero, negative, NaN or infinite diagonal entry,
    /// off-diagonal entries that keep it positive definite or not, an asymmetric one.
    #[test]
    fn the_noise_verdict_is_check_spds() {
        let diag = |d: [f64; 4]| SMatrix::<f64, 4, 4>::from_diagonal(&d.into());
        let mut cases = vec![
            diag([1e-4, 0.25, 2.0, 1e6]),
            diag([1e-4, 0.0, 2.0, 1.0]),
            diag([1e-4, -0.1, 2.0, 1.0]),
            diag([1e-4, f64::NAN, 2.0, 1.0]),
            diag([f64::INFINITY, 1.0, 2.0, 1.0]),
        ];
        let mut coupled = diag([1.0, 1.0, 2.0, 1.0]);
        coupled[(0, 1)] = 0.5;
        coupled[(1, 0)] = 0.5;
        cases.push(coupled);
        let mut indefinite = coupled;
        indefinite[(0, 1)] = 2.0;
        indefinite[(1, 0)] = 2.0;
        cases.push(indefinite);
        let mut asymmetric = coupled;
        asymmetric[(1, 0)] = 0.0;
        cases.push(asymmetric);
        let mut nan_off = diag([1.0; 4]);
        nan_off[(2, 3)] = f64::NAN;
        nan_off[(3, 2)] = f64::NAN;
        cases.push(nan_off);
        for (n, m) in cases.iter().enumerate() {
            let ours = super::check_spd_verdict("R", m).map_err(|e| e.to_string());
            let full = super::check_spd("R", m)
                .map(|_| ())
                .map_err(|e| e.to_string());
            assert_eq!(ours, full, "case {n}");
            assert_eq!(ours.is_ok(), [0, 5].contains(&n), "case {n}");
        }
    }
}

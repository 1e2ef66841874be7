//! Dense linear algebra for terminal ingredients: discrete Lyapunov and Riccati equations,
//! LQR gains, spectral radius, stabilisability.
//!
//! Conventions (stated because libraries differ):
//! - [`dlyap`] solves **A^T X A - X + Q = 0** (the form of the paper's eq. 32 with
//!   A = A_K and Q = eps Q*). SciPy's `solve_discrete_lyapunov(a, q)` solves
//!   A X A^T - X + Q = 0 instead, i.e. ours with A transposed.
//! - [`dlqr`] returns K for the control law **u = K x** (note the sign: K = -(R + B^T P B)^-1
//!   B^T P A), so that A + B K is the closed loop, as Theorem 1 writes A_K = A + B K.
//!
//! Nothing here is on a real-time path: these run once when a controller is built, so they
//! use dynamically sized matrices internally (nalgebra's eigen-solvers cannot be written
//! generically over a const size).

use crate::Error;
use nalgebra::{Complex, DMatrix, SMatrix};

fn to_dyn<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_column_slice(R, C, m.as_slice())
}

fn symmetrise<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    (m + m.transpose()) * 0.5
}

/// Largest entry magnitude the dense factorisations accept: beyond it products overflow and
/// nalgebra's eigen and singular-value routines produce NaN (its SVD then panics).
pub const MAX_ENTRY: f64 = 1e100;

/// Rejects non-finite entries and entries beyond [`MAX_ENTRY`].
///
/// # Errors
/// [`Error::Core`] for NaN or infinity, [`Error::InvalidSetting`] for an entry too large.
///
/// ```
/// use mpc_core::linalg::check_matrix;
/// use nalgebra::Matrix2;
/// assert!(check_matrix("A", &Matrix2::new(1.0, 2.0, 3.0, 4.0)).is_ok());
/// assert!(check_matrix("A", &Matrix2::new(1.0, f64::NAN, 3.0, 4.0)).is_err());
/// assert!(check_matrix("A", &Matrix2::new(1e200, 0.0, 0.0, 1.0)).is_err()); // products would overflow
/// ```
pub fn check_matrix<const R: usize, const C: usize>(
    what: &'static str,
    m: &SMatrix<f64, R, C>,
) -> Result<(), Error> {
    control_core::check_finite(what, m.as_slice())?;
    let big = m.amax();
    if big > MAX_ENTRY {
        return Err(Error::InvalidSetting {
            name: what,
            value: big,
            reason: "entries beyond 1e100 overflow the dense factorisations",
        });
    }
    Ok(())
}

/// The smallest eigenvalue of the symmetric part of `m` (construction time only: it
/// allocates).
pub(crate) fn min_symmetric_eigenvalue<const N: usize>(m: &SMatrix<f64, N, N>) -> f64 {
    to_dyn(&symmetrise(m)).symmetric_eigenvalues().min()
}

/// Checks that a weight matrix is finite, symmetric and positive definite (`definite`) or
/// semidefinite.
///
/// ```
/// use mpc_core::{Error, linalg::check_weight};
/// use nalgebra::Matrix2;
/// assert!(check_weight("Q", &Matrix2::new(2.0, 1.0, 1.0, 2.0), true).is_ok());
/// let lopsided = Matrix2::new(2.0, 1.0, 0.0, 2.0);
/// assert!(matches!(check_weight("Q", &lopsided, true), Err(Error::NotSymmetric { .. })));
/// // Eigenvalues 3 and -1: indefinite, refused even as semidefinite.
/// let indefinite = Matrix2::new(1.0, 2.0, 2.0, 1.0);
/// assert!(matches!(
///     check_weight("Q", &indefinite, false),
///     Err(Error::NotPositiveDefinite { .. })
/// ));
/// ```
///
/// # Errors
/// [`Error::Core`] (non-finite), [`Error::NotSymmetric`], [`Error::NotPositiveDefinite`].
pub fn check_weight<const N: usize>(
    what: &'static str,
    m: &SMatrix<f64, N, N>,
    definite: bool,
) -> Result<(), Error> {
    check_matrix(what, m)?;
    let scale = m.amax().max(f64::MIN_POSITIVE);
    let asymmetry = (m - m.transpose()).amax();
    if asymmetry > 1e-10 * scale {
        return Err(Error::NotSymmetric { what, asymmetry });
    }
    let min_eigenvalue = to_dyn(&symmetrise(m)).symmetric_eigenvalues().min();
    let tol = 1e-12 * scale;
    let ok = if definite {
        min_eigenvalue > tol
    } else {
        min_eigenvalue >= -tol
    };
    if !ok {
        return Err(Error::NotPositiveDefinite {
            what,
            kind: if definite { "" } else { "semi-" },
            min_eigenvalue,
        });
    }
    Ok(())
}

/// The eigenvalues of a square matrix (complex in general).
///
/// ```
/// use mpc_core::linalg::eigenvalues;
/// use nalgebra::Matrix2;
/// // A rotation by 90 degrees: eigenvalues +i and -i.
/// let mut ev = eigenvalues(&Matrix2::new(0.0, -1.0, 1.0, 0.0));
/// ev.sort_by(|a, b| a.im.total_cmp(&b.im));
/// assert!((ev[0].im + 1.0).abs() < 1e-12 && (ev[1].im - 1.0).abs() < 1e-12);
/// assert!(ev.iter().all(|l| l.re.abs() < 1e-12));
/// ```
pub fn eigenvalues<const N: usize>(a: &SMatrix<f64, N, N>) -> Vec<Complex<f64>> {
    to_dyn(a).complex_eigenvalues().iter().copied().collect()
}

/// Largest eigenvalue modulus.
///
/// ```
/// use mpc_core::linalg::spectral_radius;
/// use nalgebra::Matrix2;
/// // A rotation by 0.3 rad scaled by 0.9: eigenvalues 0.9 e^(+-0.3 i).
/// let (s, c) = 0.3f64.sin_cos();
/// let a = Matrix2::new(c, -s, s, c) * 0.9;
/// assert!((spectral_radius(&a) - 0.9).abs() < 1e-12);
/// ```
pub fn spectral_radius<const N: usize>(a: &SMatrix<f64, N, N>) -> f64 {
    eigenvalues(a).iter().map(|l| l.norm()).fold(0.0, f64::max)
}

fn relative_lyapunov_residual<const N: usize>(
    a: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
    x: &SMatrix<f64, N, N>,
) -> f64 {
    let r = a.transpose() * x * a - x + q;
    let scale = q.norm() + x.norm() * (1.0 + a.norm() * a.norm());
    r.norm() / scale.max(f64::MIN_POSITIVE)
}

/// Largest state dimension for which [`dlyap`] uses the Kronecker form; above it, the
/// doubling iteration. The Kronecker LU costs (n^2)^3 / 3 flops (O(n^6): 5e3 at n = 5,
/// 7e8 at n = 40), doubling 4 n^3 per iteration over about 10-30 iterations (O(n^3));
/// they cross near n = 6 (measured in `benches/mpc.rs`, docs/performance.md).
pub const KRONECKER_MAX_N: usize = 6;

/// Solves **A^T X A - X + Q = 0** for a Schur-stable A,
/// ```math
/// A^\top X A - X + Q = 0,
/// ```
/// by [`dlyap_kronecker`] up to
/// [`KRONECKER_MAX_N`] states, by [`dlyap_doubling`] above (O(n^3) instead of O(n^6), for
/// the 12-state single loop, 6-DOF error dynamics and larger user models). Both
/// symmetrise the result and check its residual.
///
/// # Example
/// A = 0.5, Q = 1: 0.25 X - X + 1 = 0, so X = 4/3; for a matrix, the residual vanishes.
/// ```
/// use mpc_core::dlyap;
/// use nalgebra::{Matrix1, Matrix2};
/// let x = dlyap(&Matrix1::new(0.5), &Matrix1::new(1.0))?;
/// assert!((x[(0, 0)] - 4.0 / 3.0).abs() < 1e-12);
/// let a = Matrix2::new(0.9, 0.2, -0.1, 0.7);
/// let q = Matrix2::identity();
/// let x = dlyap(&a, &q)?;
/// assert!((a.transpose() * x * a - x + q).amax() < 1e-12);
/// # Ok::<(), mpc_core::Error>(())
/// ```
///
/// # Errors
/// As [`dlyap_kronecker`] and [`dlyap_doubling`].
#[doc(alias = "Lyapunov")]
#[doc(alias = "lyapunov")]
#[doc(alias = "Stein equation")]
pub fn dlyap<const N: usize>(
    a: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, Error> {
    if N <= KRONECKER_MAX_N {
        dlyap_kronecker(a, q)
    } else {
        dlyap_doubling(a, q)
    }
}

/// Solves **A^T X A - X + Q = 0** by the Kronecker form (I - A^T (x) A^T) vec X = vec Q
/// and an LU factorisation; symmetrises the result and checks the residual.
///
/// Cost: an n^2 x n^2 LU (25 x 25 for n = 5, 100 x 100 for n = 10): O(n^6), for small n.
///
/// # Errors
/// [`Error::Core`] for non-finite input; [`Error::NotSchurStable`] when A has spectral
/// radius >= 1 (the solution is then not unique or not positive); [`Error::EquationFailed`]
/// when the relative residual exceeds 1e-10.
///
/// ```
/// use mpc_core::linalg::dlyap_kronecker;
/// use nalgebra::Matrix2;
/// let a = Matrix2::new(0.5, 0.1, 0.0, 0.8);
/// let q = Matrix2::identity();
/// let p = dlyap_kronecker(&a, &q)?;
/// // The residual of A^T P A - P + Q = 0 is at rounding level.
/// assert!((a.transpose() * p * a - p + q).amax() < 1e-12);
/// # Ok::<(), mpc_core::Error>(())
/// ```
#[doc(alias = "Lyapunov")]
pub fn dlyap_kronecker<const N: usize>(
    a: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, Error> {
    check_matrix("dlyap A", a)?;
    check_matrix("dlyap Q", q)?;
    let rho = spectral_radius(a);
    if rho >= 1.0 {
        return Err(Error::NotSchurStable {
            what: "dlyap A",
            spectral_radius: rho,
        });
    }
    let at = to_dyn(&a.transpose());
    let kron = at.kronecker(&at);
    let lhs = DMatrix::<f64>::identity(N * N, N * N) - kron;
    let rhs = nalgebra::DVector::from_column_slice(q.as_slice());
    let sol = lhs.lu().solve(&rhs).ok_or(Error::EquationFailed {
        what: "discrete Lyapunov (Kronecker LU)",
        residual: f64::INFINITY,
        iterations: 0,
    })?;
    let x = symmetrise(&SMatrix::<f64, N, N>::from_column_slice(sol.as_slice()));
    let residual = relative_lyapunov_residual(a, q, &x);
    if residual.is_nan() || residual > 1e-10 {
        return Err(Error::EquationFailed {
            what: "discrete Lyapunov (Kronecker LU)",
            residual,
            iterations: 0,
        });
    }
    Ok(x)
}

/// Solves the same equation as [`dlyap`] by Smith's doubling iteration
/// X = sum_k (A^T)^(2^j...) Q A^(...): X <- X + (A^k)^T X A^k, A^k <- (A^k)^2.
/// Each iteration doubles the number of terms summed, so rho(A)^(2^j) < 1e-16 needs
/// j = log2(37 / -ln rho) iterations (6 at rho = 0.5, 26 at rho = 1 - 1e-6), each 3 n x n
/// products: O(n^3). [`dlyap`] uses it above [`KRONECKER_MAX_N`] states; the Kronecker
/// form cross-checks it below.
///
/// # Errors
/// As [`dlyap`]; [`Error::EquationFailed`] if 64 doublings do not converge.
///
/// ```
/// use mpc_core::linalg::{dlyap_doubling, dlyap_kronecker};
/// use nalgebra::Matrix3;
/// let a = Matrix3::new(0.9, 0.2, 0.0, 0.0, 0.7, 0.1, 0.0, 0.0, -0.5);
/// let q = Matrix3::identity();
/// let p = dlyap_doubling(&a, &q)?;
/// assert!((a.transpose() * p * a - p + q).amax() < 1e-10);
/// assert!((p - dlyap_kronecker(&a, &q)?).amax() < 1e-10); // the two methods agree
/// # Ok::<(), mpc_core::Error>(())
/// ```
#[doc(alias = "Lyapunov")]
pub fn dlyap_doubling<const N: usize>(
    a: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, Error> {
    check_matrix("dlyap A", a)?;
    check_matrix("dlyap Q", q)?;
    let rho = spectral_radius(a);
    if rho >= 1.0 {
        return Err(Error::NotSchurStable {
            what: "dlyap A",
            spectral_radius: rho,
        });
    }
    let mut x = *q;
    let mut ak = *a;
    for it in 1..=64 {
        let next = x + ak.transpose() * x * ak;
        let change = (next - x).norm();
        x = next;
        ak = ak * ak;
        if change <= 1e-16 * x.norm() || !x.iter().all(|v| v.is_finite()) {
            let x = symmetrise(&x);
            let residual = relative_lyapunov_residual(a, q, &x);
            if residual <= 1e-10 {
                return Ok(x);
            }
            return Err(Error::EquationFailed {
                what: "discrete Lyapunov (doubling)",
                residual,
                iterations: it,
            });
        }
    }
    Err(Error::EquationFailed {
        what: "discrete Lyapunov (doubling)",
        residual: relative_lyapunov_residual(a, q, &x),
        iterations: 64,
    })
}

/// Checks stabilisability of (A, B) by the PBH test: for every eigenvalue lambda of A with
/// |lambda| >= 1, [A - lambda I, B] must have full row rank.
///
/// ```
/// use mpc_core::{Error, linalg::check_stabilisable};
/// use nalgebra::{Matrix2, Matrix2x1};
/// // An unstable mode (1.2) the input cannot reach, and one it can.
/// let a = Matrix2::new(1.2, 0.0, 0.0, 0.5);
/// let err = check_stabilisable(&a, &Matrix2x1::new(0.0, 1.0)).unwrap_err();
/// assert!(matches!(err, Error::Unstabilisable { modulus, .. } if (modulus - 1.2).abs() < 1e-12));
/// assert!(check_stabilisable(&a, &Matrix2x1::new(1.0, 0.0)).is_ok());
/// ```
///
/// # Errors
/// [`Error::Unstabilisable`] naming the first uncontrollable unstable mode.
#[doc(alias = "stabilizable")]
#[doc(alias = "PBH")]
pub fn check_stabilisable<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
) -> Result<(), Error> {
    check_matrix("stabilisability A", a)?;
    check_matrix("stabilisability B", b)?;
    let scale = a.amax().max(b.amax()).max(1.0);
    for lambda in eigenvalues(a) {
        if lambda.norm() < 1.0 - 1e-9 {
            continue;
        }
        let mut m = DMatrix::<Complex<f64>>::zeros(NX, NX + NU);
        for r in 0..NX {
            for c in 0..NX {
                m[(r, c)] = Complex::new(a[(r, c)], 0.0);
            }
            m[(r, r)] -= lambda;
            for c in 0..NU {
                m[(r, NX + c)] = Complex::new(b[(r, c)], 0.0);
            }
        }
        let sv = m.singular_values();
        let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
        if smin <= 1e-9 * scale {
            return Err(Error::Unstabilisable {
                re: lambda.re,
                im: lambda.im,
                modulus: lambda.norm(),
            });
        }
    }
    Ok(())
}

/// The stabilising solution of the discrete algebraic Riccati equation and its LQR gain.
#[derive(Debug, Clone, Copy, PartialEq)]
#[doc(alias = "LQR")]
#[doc(alias = "DARE")]
pub struct LqrSolution<const NX: usize, const NU: usize> {
    /// P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q, symmetric positive semidefinite.
    pub p: SMatrix<f64, NX, NX>,
    /// K = -(R + B^T P B)^-1 B^T P A, for u = K x.
    pub k: SMatrix<f64, NU, NX>,
    /// A + B K.
    pub closed_loop: SMatrix<f64, NX, NX>,
    /// Spectral radius of A + B K (< 1).
    pub closed_loop_radius: f64,
    /// Relative DARE residual.
    pub residual: f64,
    /// Doubling iterations used.
    pub iterations: usize,
}

fn dare_residual<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    q: &SMatrix<f64, NX, NX>,
    r: &SMatrix<f64, NU, NU>,
    p: &SMatrix<f64, NX, NX>,
) -> Option<f64> {
    let s = r + b.transpose() * p * b;
    let bpa = b.transpose() * p * a;
    let ssolve = s.cholesky()?.solve(&bpa);
    let res = a.transpose() * p * a - p - bpa.transpose() * ssolve + q;
    let scale = q.norm() + p.norm() * (1.0 + a.norm() * a.norm());
    Some(res.norm() / scale.max(f64::MIN_POSITIVE))
}

/// Discrete LQR: solves the DARE by the structure-preserving doubling algorithm (SDA,
/// quadratically convergent) and returns P, the gain K for **u = K x**, and the closed loop:
/// ```math
/// P = A^\top P A - A^\top P B (R + B^\top P B)^{-1} B^\top P A + Q, \qquad K = -(R + B^\top P B)^{-1} B^\top P A
/// ```
///
/// # Example
/// The scalar x+ = x + u with Q = R = 1 has the closed form P = (1 + sqrt 5) / 2 (the
/// golden ratio: P^2 = P + 1) and K = -P / (1 + P):
/// ```
/// use mpc_core::dlqr;
/// use nalgebra::Matrix1;
/// let one = Matrix1::new(1.0);
/// let lqr = dlqr(&one, &one, &one, &one)?;
/// let phi = (1.0 + 5f64.sqrt()) / 2.0;
/// assert!((lqr.p[(0, 0)] - phi).abs() < 1e-12);
/// assert!((lqr.k[(0, 0)] + phi / (1.0 + phi)).abs() < 1e-12);
/// assert!(lqr.closed_loop_radius < 1.0 && lqr.residual < 1e-12);
/// # Ok::<(), mpc_core::Error>(())
/// ```
///
/// # Errors
/// Weight errors (Q must be symmetric PSD, R symmetric PD), [`Error::Unstabilisable`]
/// when (A, B) has an uncontrollable unstable mode, [`Error::EquationFailed`] when the
/// iteration does not converge to a residual below 1e-9 (e.g. an undetectable mode on the
/// unit circle), [`Error::NotSchurStable`] if the resulting closed loop is not stable.
#[doc(alias = "LQR")]
#[doc(alias = "lqr")]
#[doc(alias = "DARE")]
#[doc(alias = "Riccati")]
pub fn dlqr<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    q: &SMatrix<f64, NX, NX>,
    r: &SMatrix<f64, NU, NU>,
) -> Result<LqrSolution<NX, NU>, Error> {
    check_matrix("LQR A", a)?;
    check_matrix("LQR B", b)?;
    check_weight("LQR state weight Q", q, false)?;
    check_weight("LQR input weight R", r, true)?;
    check_stabilisable(a, b)?;
    let rinv = r
        .cholesky()
        .ok_or(Error::NotPositiveDefinite {
            what: "LQR input weight R",
            kind: "",
            min_eigenvalue: 0.0,
        })?
        .inverse();
    let mut ak = *a;
    let mut gk = b * rinv * b.transpose();
    let mut hk = *q;
    let id = SMatrix::<f64, NX, NX>::identity();
    let mut iterations = 0;
    for it in 1..=100 {
        iterations = it;
        let w = id + gk * hk;
        let winv = w.try_inverse().ok_or(Error::EquationFailed {
            what: "DARE (doubling)",
            residual: f64::INFINITY,
            iterations: it,
        })?;
        let a_next = ak * winv * ak;
        let g_next = gk + ak * winv * gk * ak.transpose();
        let h_next = hk + ak.transpose() * hk * winv * ak;
        let change = (h_next - hk).norm();
        ak = a_next;
        gk = symmetrise(&g_next);
        hk = symmetrise(&h_next);
        if !hk.iter().all(|v| v.is_finite()) {
            break;
        }
        if change <= 1e-15 * hk.norm().max(f64::MIN_POSITIVE) {
            break;
        }
    }
    let p = hk;
    let residual = dare_residual(a, b, q, r, &p).unwrap_or(f64::INFINITY);
    if residual.is_nan() || residual > 1e-9 {
        return Err(Error::EquationFailed {
            what: "DARE (doubling)",
            residual,
            iterations,
        });
    }
    let s = r + b.transpose() * p * b;
    let k = -s
        .cholesky()
        .ok_or(Error::EquationFailed {
            what: "DARE gain (R + B^T P B not positive definite)",
            residual,
            iterations,
        })?
        .solve(&(b.transpose() * p * a));
    let closed_loop = a + b * k;
    let closed_loop_radius = spectral_radius(&closed_loop);
    if closed_loop_radius >= 1.0 {
        return Err(Error::NotSchurStable {
            what: "LQR closed loop A + B K",
            spectral_radius: closed_loop_radius,
        });
    }
    Ok(LqrSolution {
        p,
        k,
        closed_loop,
        closed_loop_radius,
        residual,
        iterations,
    })
}

/// Symmetric positive-definite square root factor: returns L with P = L L^T (Cholesky).
///
/// # Errors
/// [`Error::NotPositiveDefinite`] when P is not.
///
/// ```
/// use mpc_core::linalg::cholesky_factor;
/// use nalgebra::Matrix2;
/// let p = Matrix2::new(4.0, 2.0, 2.0, 3.0);
/// let l = cholesky_factor("P", &p)?;
/// assert!((l * l.transpose() - p).amax() < 1e-12);
/// assert!(cholesky_factor("P", &Matrix2::new(1.0, 2.0, 2.0, 1.0)).is_err()); // indefinite
/// # Ok::<(), mpc_core::Error>(())
/// ```
pub fn cholesky_factor<const N: usize>(
    what: &'static str,
    p: &SMatrix<f64, N, N>,
) -> Result<SMatrix<f64, N, N>, Error> {
    symmetrise(p)
        .cholesky()
        .map(|c| c.l())
        .ok_or_else(|| Error::NotPositiveDefinite {
            what,
            kind: "",
            min_eigenvalue: to_dyn(&symmetrise(p)).symmetric_eigenvalues().min(),
        })
}

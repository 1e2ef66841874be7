//! Small fixed-size matrix products written as plain loops.
//!
//! They are `#[inline(always)]`, so they are compiled into the caller, including into
//! the AVX2 builds of the hot loops (see [`crate::avx2_fma`]), where nalgebra's general
//! product routines stay separate functions compiled for the baseline target. The loops
//! are the column (axpy) form, which the compiler vectorises; no FMA contraction, so every
//! build (baseline or AVX2) gives the same results: those of the sums in the order each
//! function states.

use nalgebra::SMatrix;

/// c += alpha a b.
///
/// ```
/// use control_core::kernels::gemm_acc;
/// use nalgebra::Matrix2;
/// let mut c = Matrix2::identity();
/// gemm_acc(&mut c, 2.0, &Matrix2::new(1.0, 2.0, 3.0, 4.0), &Matrix2::identity());
/// assert_eq!(c, Matrix2::new(3.0, 4.0, 6.0, 9.0));
/// ```
#[inline(always)]
pub fn gemm_acc<const R: usize, const K: usize, const C: usize>(
    c: &mut SMatrix<f64, R, C>,
    alpha: f64,
    a: &SMatrix<f64, R, K>,
    b: &SMatrix<f64, K, C>,
) {
    let (a, b) = (a.as_slice(), b.as_slice());
    let c = c.as_mut_slice();
    for j in 0..C {
        for k in 0..K {
            let s = alpha * b[j * K + k];
            for i in 0..R {
                c[j * R + i] += a[k * R + i] * s;
            }
        }
    }
}

/// a b.
///
/// ```
/// use control_core::kernels::mul;
/// use nalgebra::{Matrix2, Matrix2x3};
/// let a = Matrix2::new(1.0, 2.0, 3.0, 4.0);
/// let b = Matrix2x3::new(1.0, 0.0, 2.0, 0.0, 1.0, 0.0);
/// assert_eq!(mul(&a, &b), a * b);
/// ```
#[inline(always)]
pub fn mul<const R: usize, const K: usize, const C: usize>(
    a: &SMatrix<f64, R, K>,
    b: &SMatrix<f64, K, C>,
) -> SMatrix<f64, R, C> {
    let mut c = SMatrix::<f64, R, C>::zeros();
    gemm_acc(&mut c, 1.0, a, b);
    c
}

/// c += alpha a b^T (the column form with b's entries as the scalars: no transposed copy).
///
/// ```
/// use control_core::kernels::gemm_nt_acc;
/// use nalgebra::Matrix2;
/// let (a, b) = (Matrix2::new(1.0, 2.0, 3.0, 4.0), Matrix2::new(0.5, -1.0, 2.0, 1.0));
/// let mut c = Matrix2::identity();
/// gemm_nt_acc(&mut c, -1.0, &a, &b);
/// assert_eq!(c, Matrix2::identity() - a * b.transpose());
/// ```
#[inline(always)]
pub fn gemm_nt_acc<const R: usize, const K: usize, const C: usize>(
    c: &mut SMatrix<f64, R, C>,
    alpha: f64,
    a: &SMatrix<f64, R, K>,
    b: &SMatrix<f64, C, K>,
) {
    let (a, b) = (a.as_slice(), b.as_slice());
    let c = c.as_mut_slice();
    for j in 0..C {
        for k in 0..K {
            let s = alpha * b[k * C + j];
            for i in 0..R {
                c[j * R + i] += a[k * R + i] * s;
            }
        }
    }
}

/// a^T b (a transposed copy of a, then the column form).
///
/// ```
/// use control_core::kernels::tr_mul;
/// use nalgebra::Matrix2;
/// let a = Matrix2::new(1.0, 2.0, 3.0, 4.0);
/// let b = Matrix2::new(0.5, -1.0, 2.0, 1.0);
/// assert_eq!(tr_mul(&a, &b), a.transpose() * b);
/// ```
#[inline(always)]
pub fn tr_mul<const K: usize, const R: usize, const C: usize>(
    a: &SMatrix<f64, K, R>,
    b: &SMatrix<f64, K, C>,
) -> SMatrix<f64, R, C> {
    let at = a.transpose();
    mul(&at, b)
}

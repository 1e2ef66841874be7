//! Run-time choice of the AVX2 + FMA builds of the hot loops.

/// Whether this CPU executes AVX2 and FMA instructions, so that the AVX2 builds of the
/// hot loops may run. Detected at run time (std caches the answer); `false` off x86-64 or
/// without `std`.
///
/// The builds of `Rk4`'s integrators, the Riccati QP and the NMPC's SQP loop compute the
/// same operations in the same order as the portable code (Rust never contracts
/// `a * b + c` into an FMA on its own), so their results are bit-identical. nn-infer's
/// forward kernel uses the same test for its fused multiply-add build.
///
/// ```
/// let _fast = control_core::avx2_fma();
/// ```
#[inline]
pub fn avx2_fma() -> bool {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
    {
        false
    }
}

/// Runs `f` compiled for AVX2 + FMA where this CPU has them ([`avx2_fma`]), and as it is
/// elsewhere: a crate that forbids `unsafe` gets the AVX2 build of a hot block this way
/// (the estimators' covariance algebra, a model's sensitivity loop). Only code inlined into
/// the AVX2 + FMA function is compiled for it: **mark the closure `#[inline(always)]`**
/// (an attribute on a closure written as a call's argument is stable Rust) and the helpers
/// it calls too. Without the attribute the compiler may keep the closure as a function of
/// its own (it did for every closure of this workspace, which then ran as baseline code
/// inside the AVX2 wrapper; found 2026-12-22 by counting the `ymm` instructions of the
/// built functions), and calls it does not inline stay baseline-target code. Rust never
/// contracts `a * b + c` into an FMA on its own, so both builds give bit-identical results.
///
/// ```
/// use nalgebra::Matrix3;
/// let a = Matrix3::new(1.0, 2.0, 0.0, 0.0, 1.0, 3.0, 4.0, 0.0, 1.0);
/// let fast = control_core::with_avx2_fma(
///     #[inline(always)]
///     || control_core::kernels::mul(&a, &a),
/// );
/// assert_eq!(fast, a * a);
/// ```
#[inline(always)]
pub fn with_avx2_fma<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        if avx2_fma() {
            #[allow(unsafe_code)]
            // SAFETY: the CPU reported AVX2 and FMA (`avx2_fma`), the only requirement of
            // calling a function compiled for them.
            return unsafe { run_avx2_fma(f) };
        }
    }
    f()
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
fn run_avx2_fma<R>(f: impl FnOnce() -> R) -> R {
    f()
}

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

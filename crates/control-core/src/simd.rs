//! Run-time choice of the AVX2 + FMA builds of the hot loops.

/// Whether this CPU executes AVX2 and FMA instructions, so that the AVX2 builds of the
/// hot loops (RK4 with Jacobians or adjoints, the Riccati QP) may run. Detected at run
/// time (std caches the answer); `false` off x86-64 or without `std`.
///
/// Those builds compute the same operations in the same order as the portable code:
/// Rust never contracts `a * b + c` into an FMA on its own, so their results are
/// bit-identical, only wider vectors and more registers make them faster.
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

//! The measurement update's products with a sparse matrix, over its nonzero entries.
//!
//! A reading's Jacobian H is usually a selection (a DVL, a depth sensor, a position fix
//! read state components) or nearly one, and its noise R diagonal. The update's products
//! P H^T, H (P H^T), K R and W H^T then spend most of their multiply-adds on zeros: with
//! the 13-state filter and a 6-component reading, about 2,900 of the update's 5,000.
//! [`Pattern`] records which entries of each row are nonzero, and its products add the
//! same terms as control-core's kernels in the same order, less the terms with a zero
//! factor. Adding such a term (a signed zero) leaves a finite sum unchanged, so the results
//! are bit-identical to the dense kernels' (tested) for finite operands, which the filter
//! checks. A matrix with more than half its entries nonzero takes the dense kernels.

use control_core::kernels;
use nalgebra::SMatrix;

/// Which entries of each row of an `R x C` matrix are nonzero (columns in ascending order).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pattern<const R: usize, const C: usize> {
    /// Row j's nonzero columns are `cols[j][..len[j]]`.
    cols: [[usize; C]; R],
    len: [usize; R],
    /// Whether the sparse loops pay (at most half the entries nonzero).
    sparse: bool,
}

impl<const R: usize, const C: usize> Pattern<R, C> {
    /// The pattern of `m` (an entry is zero when it equals 0.0; a NaN counts as nonzero).
    #[inline(always)]
    pub(crate) fn of(m: &SMatrix<f64, R, C>) -> Self {
        let mut cols = [[0usize; C]; R];
        let mut len = [0usize; R];
        for (j, (row, n)) in cols.iter_mut().zip(len.iter_mut()).enumerate() {
            for k in 0..C {
                if m[(j, k)] != 0.0 {
                    row[*n] = k;
                    *n += 1;
                }
            }
        }
        let nonzero: usize = len.iter().sum();
        Self {
            cols,
            len,
            sparse: 2 * nonzero <= R * C,
        }
    }

    /// Row j's nonzero columns.
    #[inline(always)]
    fn row(&self, j: usize) -> &[usize] {
        &self.cols[j][..self.len[j]]
    }

    /// c += alpha a m^T, for `m` of this pattern: [`kernels::gemm_nt_acc`]'s sums in its
    /// order (column j of c, then m's columns k ascending) less the zero terms.
    #[inline(always)]
    pub(crate) fn gemm_nt_acc<const N: usize>(
        &self,
        c: &mut SMatrix<f64, N, R>,
        alpha: f64,
        a: &SMatrix<f64, N, C>,
        m: &SMatrix<f64, R, C>,
    ) {
        if !self.sparse {
            kernels::gemm_nt_acc(c, alpha, a, m);
            return;
        }
        let a = a.as_slice();
        let c = c.as_mut_slice();
        for j in 0..R {
            for &k in self.row(j) {
                let s = alpha * m[(j, k)];
                for i in 0..N {
                    c[j * N + i] += a[k * N + i] * s;
                }
            }
        }
    }

    /// m b, for `m` of this pattern: [`kernels::mul`]'s sums in its order (each entry over
    /// m's columns k ascending, from zero) less the zero terms.
    #[inline(always)]
    pub(crate) fn mul<const M: usize>(
        &self,
        m: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, C, M>,
    ) -> SMatrix<f64, R, M> {
        if !self.sparse {
            return kernels::mul(m, b);
        }
        let mut out = SMatrix::<f64, R, M>::zeros();
        for l in 0..M {
            for i in 0..R {
                let mut acc = 0.0;
                for &k in self.row(i) {
                    acc += m[(i, k)] * b[(k, l)];
                }
                out[(i, l)] = acc;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::Pattern;
    use control_core::kernels;
    use nalgebra::SMatrix;
    use proptest::prelude::*;

    /// A matrix from `values` with the entries where `mask` is false set to zero (some of
    /// them to a negative zero).
    fn masked<const R: usize, const C: usize>(values: &[f64], mask: &[bool]) -> SMatrix<f64, R, C> {
        SMatrix::from_fn(|i, j| {
            let n = j * R + i;
            match (mask[n], n % 3) {
                (true, _) => values[n],
                (false, 0) => -0.0,
                (false, _) => 0.0,
            }
        })
    }

    /// Both products bit for bit against the dense kernels, sparse and dense patterns alike;
    /// the sparse loops are also forced onto every matrix (a dense pattern would otherwise
    /// only call the kernels themselves).
    fn products_are_the_kernels<const N: usize, const R: usize, const C: usize>(
        values: &[f64],
        mask: &[bool],
        other: &[f64],
    ) {
        let m = masked::<R, C>(values, mask);
        let chosen = Pattern::of(&m);
        let forced = Pattern {
            sparse: true,
            ..chosen
        };
        let a = SMatrix::<f64, N, C>::from_column_slice(&other[..N * C]);
        let b = SMatrix::<f64, C, N>::from_column_slice(&other[..N * C]);
        let c0 = SMatrix::<f64, N, R>::from_fn(|i, j| other[(i + 3 * j) % other.len()]);
        for pattern in [chosen, forced] {
            for alpha in [1.0, -1.0, 0.5] {
                let (mut ours, mut dense) = (c0, c0);
                pattern.gemm_nt_acc(&mut ours, alpha, &a, &m);
                kernels::gemm_nt_acc(&mut dense, alpha, &a, &m);
                assert_eq!(ours, dense, "gemm_nt_acc, alpha {alpha}");
            }
            assert_eq!(pattern.mul(&m, &b), kernels::mul(&m, &b), "mul");
        }
    }

    proptest! {
        #[test]
        fn sparse_products_are_bit_identical(
            values in proptest::collection::vec(-10.0f64..10.0, 17 * 17),
            mask in proptest::collection::vec(proptest::bool::weighted(0.2), 17 * 17),
            other in proptest::collection::vec(-10.0f64..10.0, 17 * 17),
        ) {
            products_are_the_kernels::<13, 6, 13>(&values, &mask, &other);
            products_are_the_kernels::<17, 10, 17>(&values, &mask, &other);
            products_are_the_kernels::<13, 6, 6>(&values, &mask, &other);
        }

        #[test]
        fn dense_products_are_bit_identical(
            values in proptest::collection::vec(-10.0f64..10.0, 17 * 17),
            mask in proptest::collection::vec(proptest::bool::weighted(0.8), 17 * 17),
            other in proptest::collection::vec(-10.0f64..10.0, 17 * 17),
        ) {
            products_are_the_kernels::<13, 6, 13>(&values, &mask, &other);
        }
    }

    #[test]
    fn a_selection_is_sparse_and_a_full_matrix_is_not() {
        let mut h = SMatrix::<f64, 3, 8>::zeros();
        h[(0, 5)] = 1.0;
        h[(1, 1)] = 1.0;
        h[(2, 7)] = -2.0;
        let p = Pattern::of(&h);
        assert!(p.sparse);
        assert_eq!(
            (p.row(0), p.row(1), p.row(2)),
            (&[5][..], &[1][..], &[7][..])
        );
        let full = Pattern::of(&SMatrix::<f64, 3, 8>::repeat(1.0));
        assert!(!full.sparse);
        assert_eq!(full.row(2), &[0, 1, 2, 3, 4, 5, 6, 7][..]);
        // A NaN is an entry, not a zero (the dense path would carry it).
        let mut nan = h;
        nan[(0, 0)] = f64::NAN;
        assert_eq!(Pattern::of(&nan).row(0), &[0, 5][..]);
    }
}

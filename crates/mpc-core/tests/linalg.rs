//! Lyapunov and Riccati solvers against closed forms and residuals.

use approx::assert_relative_eq;
use mpc_core::linalg::{check_stabilisable, check_weight, spectral_radius};
use mpc_core::{Error, dlqr, dlyap, dlyap_doubling};
use nalgebra::{SMatrix, Vector2};
use proptest::prelude::*;

fn matrix<const R: usize, const C: usize>() -> impl Strategy<Value = SMatrix<f64, R, C>> {
    prop::collection::vec(-1.0f64..1.0, R * C)
        .prop_map(|v| SMatrix::<f64, R, C>::from_column_slice(&v))
}

/// A random Schur-stable matrix: scale a random one to spectral radius `rho`.
fn stable<const N: usize>(rho: f64) -> impl Strategy<Value = SMatrix<f64, N, N>> {
    matrix::<N, N>().prop_filter_map("nilpotent-ish", move |a| {
        let r = spectral_radius(&a);
        (r > 1e-3).then(|| a * (rho / r))
    })
}

fn psd<const N: usize>() -> impl Strategy<Value = SMatrix<f64, N, N>> {
    matrix::<N, N>().prop_map(|g| g * g.transpose() + SMatrix::<f64, N, N>::identity() * 0.1)
}

fn lyap_residual<const N: usize>(
    a: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
    x: &SMatrix<f64, N, N>,
) -> f64 {
    (a.transpose() * x * a - x + q).norm() / x.norm()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn dlyap_solves_eq32_form_and_agrees_with_doubling_5(a in stable::<5>(0.97), q in psd::<5>()) {
        let x = dlyap(&a, &q).unwrap();
        prop_assert!(lyap_residual(&a, &q, &x) < 1e-10);
        prop_assert_eq!(x, x.transpose());
        let y = dlyap_doubling(&a, &q).unwrap();
        prop_assert!((x - y).norm() <= 1e-8 * x.norm(), "{} vs {}", x, y);
        // Q > 0 and A stable give X > 0.
        prop_assert!(x.symmetric_eigenvalues().min() > 0.0);
    }

    #[test]
    fn dlyap_solves_10x10(a in stable::<10>(0.9), q in psd::<10>()) {
        // Above KRONECKER_MAX_N, dlyap is the doubling iteration; the Kronecker form
        // checks it.
        let x = dlyap(&a, &q).unwrap();
        prop_assert!(lyap_residual(&a, &q, &x) < 1e-10);
        let y = mpc_core::dlyap_kronecker(&a, &q).unwrap();
        prop_assert!((x - y).norm() <= 1e-8 * x.norm());
    }

    #[test]
    fn dlyap_solves_24x24_near_the_unit_circle(a in stable::<24>(0.999), q in psd::<24>()) {
        let x = dlyap(&a, &q).unwrap();
        prop_assert!(lyap_residual(&a, &q, &x) < 1e-10);
        prop_assert!(x.symmetric_eigenvalues().min() > 0.0);
    }

    #[test]
    fn dare_residual_and_closed_loop_stability(a in matrix::<4, 4>().prop_map(|a| a * 1.5), b in matrix::<4, 2>(), q in psd::<4>()) {
        let r = SMatrix::<f64, 2, 2>::identity() * 0.5;
        prop_assume!(check_stabilisable(&a, &b).is_ok());
        let sol = dlqr(&a, &b, &q, &r).unwrap();
        let p = sol.p;
        let s = r + b.transpose() * p * b;
        let res = a.transpose() * p * a - p - a.transpose() * p * b * s.try_inverse().unwrap() * b.transpose() * p * a + q;
        prop_assert!(res.norm() < 1e-8 * (1.0 + p.norm()), "residual {}", res.norm());
        prop_assert!(spectral_radius(&(a + b * sol.k)) < 1.0);
        prop_assert!((sol.closed_loop - (a + b * sol.k)).amax() < 1e-12);
        // The Riccati P is the cost-to-go of the closed loop: P = A_K^T P A_K + Q + K^T R K.
        let q_star = q + sol.k.transpose() * r * sol.k;
        let p2 = dlyap(&sol.closed_loop, &q_star).unwrap();
        prop_assert!((p2 - p).norm() < 1e-7 * p.norm());
    }
}

#[test]
fn scalar_lyapunov_closed_form() {
    let a = SMatrix::<f64, 1, 1>::new(0.5);
    let q = SMatrix::<f64, 1, 1>::new(2.0);
    assert_relative_eq!(
        dlyap(&a, &q).unwrap()[0],
        2.0 / (1.0 - 0.25),
        epsilon = 1e-14
    );
    assert_relative_eq!(
        dlyap_doubling(&a, &q).unwrap()[0],
        2.0 / 0.75,
        epsilon = 1e-14
    );
}

#[test]
fn scalar_riccati_closed_form() {
    for (a, b, q, r) in [
        (1.2f64, 0.5f64, 1.0f64, 0.1f64),
        (0.8, 2.0, 3.0, 1.0),
        (-1.5, 1.0, 0.5, 2.0),
    ] {
        // b^2 p^2 + (r (1 - a^2) - q b^2) p - q r = 0, positive root.
        let c1 = r * (1.0 - a * a) - q * b * b;
        let p = (-c1 + (c1 * c1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let k = -a * b * p / (r + b * b * p);
        let sol = dlqr(
            &SMatrix::<f64, 1, 1>::new(a),
            &SMatrix::<f64, 1, 1>::new(b),
            &SMatrix::<f64, 1, 1>::new(q),
            &SMatrix::<f64, 1, 1>::new(r),
        )
        .unwrap();
        assert_relative_eq!(sol.p[0], p, max_relative = 1e-12);
        assert_relative_eq!(sol.k[0], k, max_relative = 1e-12);
        assert!((a + b * k).abs() < 1.0);
    }
}

#[test]
fn unstabilisable_pairs_are_reported() {
    let a = SMatrix::<f64, 2, 2>::new(1.2, 0.0, 0.0, 0.5);
    let b = SMatrix::<f64, 2, 1>::new(0.0, 1.0);
    let err = dlqr(&a, &b, &SMatrix::identity(), &SMatrix::identity()).unwrap_err();
    match err {
        Error::Unstabilisable { re, im, modulus } => {
            assert_relative_eq!(re, 1.2, epsilon = 1e-12);
            assert_eq!(im, 0.0);
            assert_relative_eq!(modulus, 1.2, epsilon = 1e-12);
        }
        e => panic!("wrong error {e}"),
    }
    // An uncontrollable but stable mode is fine.
    let a = SMatrix::<f64, 2, 2>::new(0.9, 0.0, 0.0, 1.5);
    assert!(dlqr(&a, &b, &SMatrix::identity(), &SMatrix::identity()).is_ok());
}

#[test]
fn unstable_matrix_has_no_lyapunov_solution() {
    let a = SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.0, 0.5);
    assert!(matches!(
        dlyap(&a, &SMatrix::identity()),
        Err(Error::NotSchurStable { .. })
    ));
    assert!(matches!(
        dlyap_doubling(&a, &SMatrix::identity()),
        Err(Error::NotSchurStable { .. })
    ));
    let nan = SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 0.5);
    assert!(matches!(
        dlyap(&nan, &SMatrix::identity()),
        Err(Error::Core(_))
    ));
}

#[test]
fn weights_must_be_symmetric_and_definite() {
    let asym = SMatrix::<f64, 2, 2>::new(1.0, 0.5, 0.0, 1.0);
    assert!(matches!(
        check_weight("W", &asym, false),
        Err(Error::NotSymmetric { .. })
    ));
    let indefinite = SMatrix::<f64, 2, 2>::from_diagonal(&Vector2::new(1.0, -1.0));
    let e = check_weight("W", &indefinite, false).unwrap_err();
    assert!(
        matches!(e, Error::NotPositiveDefinite { kind: "semi-", .. }),
        "{e}"
    );
    let singular = SMatrix::<f64, 2, 2>::from_diagonal(&Vector2::new(1.0, 0.0));
    assert!(check_weight("W", &singular, false).is_ok());
    assert!(check_weight("W", &singular, true).is_err());
    // R must be definite for the LQR.
    let a = SMatrix::<f64, 2, 2>::identity() * 0.5;
    let b = SMatrix::<f64, 2, 2>::identity();
    assert!(matches!(
        dlqr(&a, &b, &SMatrix::identity(), &singular),
        Err(Error::NotPositiveDefinite { .. })
    ));
}

//! Behavioural tests of control-core against closed forms.

use approx::assert_relative_eq;
use control_core::{
    ContinuousDynamics, ContinuousJacobian, DiscreteDynamics, Error, Linearization, Linearize,
    Policy, Polytope, Rk4, finite_difference_continuous, finite_difference_discrete,
};
use nalgebra::{SMatrix, Vector1, Vector2, Vector3};
use proptest::prelude::*;

/// x_dot = -x + sin(t): x(t) = C e^-t + (sin t - cos t) / 2.
struct Forced;
impl ContinuousDynamics<1, 1> for Forced {
    fn derivative(
        &self,
        x: &Vector1<f64>,
        _u: &Vector1<f64>,
        t: f64,
    ) -> Result<Vector1<f64>, Error> {
        Ok(Vector1::new(-x[0] + t.sin()))
    }
}

fn forced_exact(x0: f64, t: f64) -> f64 {
    let c = x0 + 0.5;
    c * (-t).exp() + (t.sin() - t.cos()) / 2.0
}

/// y' = y cos(t): y(t) = y0 exp(sin t).
struct Growth;
impl ContinuousDynamics<1, 1> for Growth {
    fn derivative(
        &self,
        x: &Vector1<f64>,
        _u: &Vector1<f64>,
        t: f64,
    ) -> Result<Vector1<f64>, Error> {
        Ok(x * t.cos())
    }
}

#[test]
fn rk4_is_fourth_order() {
    let x0 = Vector1::new(1.0);
    let t_end: f64 = 4.0;
    let exact = t_end.sin().exp();
    let mut errors = Vec::new();
    for substeps in [16usize, 32, 64, 128] {
        let rk = Rk4::new(Growth, t_end, substeps).unwrap();
        let x = rk.step(&x0, &Vector1::new(0.0), 0).unwrap();
        errors.push((x[0] - exact).abs());
    }
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (13.0..19.0).contains(&ratio),
            "halving the step cut the error {ratio}x, not ~16x ({errors:?})"
        );
    }
}

#[test]
fn rk4_clock_follows_sample_index() {
    // Sample k of length dt starts at t0 + k dt: integrating sample 3 from the exact state at
    // t = 3 dt lands on the exact solution at 4 dt.
    let dt = 0.25;
    let rk = Rk4::new(Forced, dt, 50)
        .unwrap()
        .with_start_time(1.0)
        .unwrap();
    let t_start = 1.0 + 3.0 * dt;
    let x = Vector1::new(forced_exact(0.2, t_start));
    let next = rk.step(&x, &Vector1::new(0.0), 3).unwrap();
    assert_relative_eq!(next[0], forced_exact(0.2, t_start + dt), epsilon = 1e-10);
}

/// A nonlinear test system with analytic Jacobians.
/// x1' = x2 * x3 + u1, x2' = -sin(x1) + x3^2 u2, x3' = exp(-x1) - x2 u1.
struct Nonlinear;
impl ContinuousDynamics<3, 2> for Nonlinear {
    fn derivative(
        &self,
        x: &Vector3<f64>,
        u: &Vector2<f64>,
        _t: f64,
    ) -> Result<Vector3<f64>, Error> {
        Ok(Vector3::new(
            x[1] * x[2] + u[0],
            -x[0].sin() + x[2] * x[2] * u[1],
            (-x[0]).exp() - x[1] * u[0],
        ))
    }
}
impl ContinuousJacobian<3, 2> for Nonlinear {
    fn jacobian(
        &self,
        x: &Vector3<f64>,
        u: &Vector2<f64>,
        t: f64,
    ) -> Result<Linearization<3, 2>, Error> {
        let a = SMatrix::<f64, 3, 3>::new(
            0.0,
            x[2],
            x[1],
            -x[0].cos(),
            0.0,
            2.0 * x[2] * u[1],
            -(-x[0]).exp(),
            -u[0],
            0.0,
        );
        let b = SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, x[2] * x[2], -x[1], 0.0);
        Ok(Linearization {
            value: self.derivative(x, u, t)?,
            a,
            b,
        })
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn finite_differences_match_analytic_jacobians(
        x in prop::array::uniform3(-2.0f64..2.0), u in prop::array::uniform2(-2.0f64..2.0)
    ) {
        let x = Vector3::from(x);
        let u = Vector2::from(u);
        let exact = Nonlinear.jacobian(&x, &u, 0.0).unwrap();
        let fd = finite_difference_continuous(&Nonlinear, &x, &u, 0.0).unwrap();
        prop_assert!((exact.a - fd.a).amax() < 1e-8, "A: {} vs {}", exact.a, fd.a);
        prop_assert!((exact.b - fd.b).amax() < 1e-8);
        prop_assert_eq!(exact.value, fd.value);
    }

    #[test]
    fn rk4_sensitivities_match_finite_differences_of_the_map(
        x in prop::array::uniform3(-1.0f64..1.0), u in prop::array::uniform2(-1.0f64..1.0)
    ) {
        let x = Vector3::from(x);
        let u = Vector2::from(u);
        let rk = Rk4::new(Nonlinear, 0.2, 3).unwrap();
        let exact = rk.linearize(&x, &u, 0).unwrap();
        let fd = finite_difference_discrete(&rk, &x, &u, 0).unwrap();
        prop_assert!((exact.a - fd.a).amax() < 1e-7, "A: {} vs {}", exact.a, fd.a);
        prop_assert!((exact.b - fd.b).amax() < 1e-7, "B: {} vs {}", exact.b, fd.b);
        prop_assert!((exact.value - rk.step(&x, &u, 0).unwrap()).amax() < 1e-14);
    }

    #[test]
    fn radial_scaling_lands_on_the_boundary(
        z in prop::array::uniform2(-5.0f64..5.0), lim in prop::array::uniform2(0.1f64..3.0)
    ) {
        let z = Vector2::from(z);
        prop_assume!(z.norm() > 1e-6);
        let p = Polytope::symmetric_box(&Vector2::from(lim)).unwrap();
        let s = p.scaling(&z).unwrap();
        prop_assert!(s.is_finite() && s > 0.0);
        // On the boundary: margin zero, one face active.
        prop_assert!(p.margin(&(z * s)).abs() < 1e-12);
        prop_assert!(p.contains(&(z * (0.999 * s)), 0.0));
        prop_assert!(!p.contains(&(z * (1.001 * s)), 0.0));
    }
}

#[test]
fn linear_system_discretises_to_matrix_exponential() {
    // x_dot = A x with A = [[0, 1], [-1, 0]] (rotation): x(t) = [cos t, -sin t] for x0 = e1.
    struct Rot;
    impl ContinuousDynamics<2, 1> for Rot {
        fn derivative(
            &self,
            x: &Vector2<f64>,
            u: &Vector1<f64>,
            _t: f64,
        ) -> Result<Vector2<f64>, Error> {
            Ok(Vector2::new(x[1], -x[0] + u[0]))
        }
    }
    impl ContinuousJacobian<2, 1> for Rot {}
    let rk = Rk4::new(Rot, 1.0, 200).unwrap();
    let lin = rk
        .linearize(&Vector2::new(1.0, 0.0), &Vector1::new(0.0), 0)
        .unwrap();
    let (s, c) = 1.0f64.sin_cos();
    assert_relative_eq!(
        lin.a,
        SMatrix::<f64, 2, 2>::new(c, s, -s, c),
        epsilon = 1e-10
    );
    // B = int_0^1 e^{A s} ds e2 = [1 - cos 1, sin 1].
    assert_relative_eq!(lin.b[(0, 0)], 1.0 - c, epsilon = 1e-10);
    assert_relative_eq!(lin.b[(1, 0)], s, epsilon = 1e-10);
}

#[test]
fn rk4_rejects_bad_settings() {
    assert!(matches!(
        Rk4::new(Forced, 0.0, 1),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        Rk4::new(Forced, f64::NAN, 1),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        Rk4::new(Forced, 0.1, 0),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(
        Rk4::new(Forced, 0.1, 1)
            .unwrap()
            .with_start_time(f64::INFINITY)
            .is_err()
    );
}

#[test]
fn non_finite_results_are_reported() {
    struct Blowup;
    impl ContinuousDynamics<1, 1> for Blowup {
        fn derivative(
            &self,
            x: &Vector1<f64>,
            _u: &Vector1<f64>,
            _t: f64,
        ) -> Result<Vector1<f64>, Error> {
            Ok(x.map(|v| v * v * 1e300))
        }
    }
    let rk = Rk4::new(Blowup, 1.0, 1).unwrap();
    let err = rk
        .step(&Vector1::new(1e10), &Vector1::new(0.0), 0)
        .unwrap_err();
    assert!(
        matches!(
            err,
            Error::NonFinite {
                what: "RK4 result",
                ..
            }
        ),
        "{err}"
    );
    let err =
        finite_difference_continuous(&Forced, &Vector1::new(f64::NAN), &Vector1::new(0.0), 0.0)
            .unwrap_err();
    assert!(err.to_string().contains("NaN"), "{err}");
}

#[test]
fn polytope_construction_errors() {
    let e = Polytope::<2>::new(vec![Vector2::new(1.0, 0.0)], vec![]).unwrap_err();
    assert!(matches!(e, Error::DimensionMismatch { .. }));
    assert!(matches!(
        Polytope::<2>::new(vec![], vec![]),
        Err(Error::DimensionMismatch { .. })
    ));
    let e = Polytope::<2>::new(vec![Vector2::new(f64::NAN, 0.0)], vec![1.0]).unwrap_err();
    assert!(matches!(e, Error::NonFinite { .. }));
    let e = Polytope::from_box(&Vector2::new(0.0, 2.0), &Vector2::new(1.0, 1.0)).unwrap_err();
    assert!(matches!(e, Error::EmptyPolytope { .. }), "{e}");
    let e = Polytope::<2>::new(vec![Vector2::zeros()], vec![-1.0]).unwrap_err();
    assert!(matches!(e, Error::EmptyPolytope { .. }));
    // Opposite faces with different normal scales that still leave a slab are fine.
    let p = Polytope::<2>::new(
        vec![Vector2::new(2.0, 0.0), Vector2::new(-1.0, 0.0)],
        vec![2.0, 0.5],
    )
    .unwrap();
    assert!(p.contains(&Vector2::new(0.0, 100.0), 0.0));
    assert!(p.contains(&Vector2::new(-0.5, 0.0), 0.0));
    assert!(!p.contains(&Vector2::new(-0.6, 0.0), 0.0));
    let e = Polytope::<2>::new(
        vec![Vector2::new(2.0, 0.0), Vector2::new(-1.0, 0.0)],
        vec![-2.0, -1.5],
    )
    .unwrap_err();
    assert!(matches!(e, Error::EmptyPolytope { .. }));
}

#[test]
fn polytope_queries() {
    let p = Polytope::symmetric_box(&Vector2::new(1.0, 2.0)).unwrap();
    assert_eq!(p.num_faces(), 4);
    assert_relative_eq!(p.margin(&Vector2::new(0.5, 0.0)), 0.5);
    assert_relative_eq!(p.margin(&Vector2::new(0.0, 3.0)), -1.0);
    assert!(!p.contains(&Vector2::new(f64::NAN, 0.0), 1.0));
    assert!(p.contains_origin());
    let half = p.scaled(0.5).unwrap();
    assert!(half.contains(&Vector2::new(0.5, 1.0), 1e-15));
    assert!(!half.contains(&Vector2::new(0.6, 0.0), 0.0));
    assert!(p.scaled(-1.0).is_err());
    let q = Polytope::<2>::new(vec![Vector2::new(1.0, 1.0)], vec![1.0]).unwrap();
    let both = p.intersect(&q).unwrap();
    assert_eq!(both.num_faces(), 5);
    assert!(!both.contains(&Vector2::new(0.9, 0.9), 0.0));
    assert_eq!(p.scaling(&Vector2::zeros()).unwrap(), f64::INFINITY);
    let shifted = Polytope::<2>::new(vec![Vector2::new(1.0, 0.0)], vec![-1.0]).unwrap();
    assert!(matches!(
        shifted.scaling(&Vector2::new(1.0, 0.0)),
        Err(Error::OutOfDomain { .. })
    ));
    assert!(p.scaling(&Vector2::new(f64::NAN, 0.0)).is_err());
}

#[test]
fn policies_compose_by_reference_and_box() {
    struct Gain(f64, usize);
    impl Policy for Gain {
        type Obs = f64;
        type Ref = f64;
        type Out = f64;
        type Error = Error;
        fn act(&mut self, y: &f64, r: &f64) -> Result<f64, Error> {
            self.1 += 1;
            Ok(self.0 * (r - y))
        }
        fn reset(&mut self) {
            self.1 = 0;
        }
    }
    let mut g = Gain(3.0, 0);
    fn run_once<P: Policy<Obs = f64, Ref = f64, Out = f64, Error = Error>>(mut p: P) -> f64 {
        p.act(&1.0, &2.0).unwrap()
    }
    assert_eq!(run_once(&mut g), 3.0);
    assert_eq!(g.1, 1);
    let mut boxed: Box<dyn Policy<Obs = f64, Ref = f64, Out = f64, Error = Error>> = Box::new(g);
    assert_eq!(boxed.act(&0.0, &1.0).unwrap(), 3.0);
    boxed.reset();
}

proptest! {
    /// The branch-free finiteness test agrees with the element-wise one, for any length
    /// and any position of a NaN or infinity.
    #[test]
    fn all_finite_agrees_with_is_finite(
        mut values in prop::collection::vec(-1e300f64..1e300, 0..40),
        bad in prop::option::of((0usize..40, prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY]))),
    ) {
        if let Some((i, v)) = bad
            && !values.is_empty()
        {
            let i = i % values.len();
            values[i] = v;
        }
        let expected = values.iter().all(|v| v.is_finite());
        prop_assert_eq!(control_core::all_finite(&values), expected);
        prop_assert_eq!(control_core::check_finite("v", &values).is_ok(), expected);
    }

    /// The small-product kernels equal nalgebra's products (to rounding: the order of
    /// the sums may differ).
    #[test]
    fn kernels_equal_nalgebra_products(seed in any::<u64>()) {
        let mut g = control_core::rng::SplitMix64::new(seed);
        let a = SMatrix::<f64, 5, 3>::from_fn(|_, _| g.uniform_in(-2.0, 2.0));
        let b = SMatrix::<f64, 3, 4>::from_fn(|_, _| g.uniform_in(-2.0, 2.0));
        let c0 = SMatrix::<f64, 5, 4>::from_fn(|_, _| g.uniform_in(-2.0, 2.0));
        let d = SMatrix::<f64, 5, 4>::from_fn(|_, _| g.uniform_in(-2.0, 2.0));
        assert_relative_eq!(control_core::kernels::mul(&a, &b), a * b, epsilon = 1e-14);
        assert_relative_eq!(control_core::kernels::tr_mul(&a, &d), a.transpose() * d, epsilon = 1e-14);
        let mut c = c0;
        control_core::kernels::gemm_acc(&mut c, -0.7, &a, &b);
        assert_relative_eq!(c, c0 + a * b * -0.7, epsilon = 1e-14);
        let bt = b.transpose();
        let mut c = c0;
        control_core::kernels::gemm_nt_acc(&mut c, 1.3, &a, &bt);
        assert_relative_eq!(c, c0 + a * b * 1.3, epsilon = 1e-14);
        // An empty inner dimension gives the zero matrix.
        let e = control_core::kernels::mul(&SMatrix::<f64, 2, 0>::zeros(), &SMatrix::<f64, 0, 3>::zeros());
        prop_assert_eq!(e, SMatrix::<f64, 2, 3>::zeros());
    }
}

/// Every one of the 63 non-empty subsets of the six DOFs, in Fossen's order, is a valid set
/// (checked exhaustively for the sizes 1 to 6), and no permutation out of order is.
#[test]
fn dof_sets_are_exactly_the_ordered_subsets() {
    use control_core::{Dof, DofSet};
    fn check<const N: usize>() {
        let mut valid = 0;
        for mask in 1u32..64 {
            if mask.count_ones() as usize != N {
                continue;
            }
            let picked: Vec<Dof> = Dof::ALL
                .iter()
                .copied()
                .filter(|d| mask & (1 << d.index()) != 0)
                .collect();
            let dofs: [Dof; N] = picked.clone().try_into().unwrap();
            let set = DofSet::new(dofs).unwrap();
            valid += 1;
            // Positions map to the NED axes of the translations, and back.
            let eta: Vec<f64> = (0..N).map(|i| 1.0 + i as f64).collect();
            let p = set.position(&eta);
            let mut back = vec![0.0; N];
            set.set_position(&mut back, p);
            for i in 0..N {
                assert_eq!(set.is_angle(i), !picked[i].is_linear());
                if picked[i].is_linear() {
                    assert_eq!(back[i], eta[i]);
                    assert_eq!(p[picked[i].index()], eta[i]);
                } else {
                    assert_eq!(back[i], 0.0);
                }
            }
            assert_eq!(set.linear_count() + set.angular().count(), N);
            assert_eq!(
                set.heading().map(|i| set.get(i)),
                picked.contains(&Dof::Yaw).then_some(Dof::Yaw)
            );
            assert_eq!(
                set.depth().map(|i| set.get(i)),
                picked.contains(&Dof::Heave).then_some(Dof::Heave)
            );
            // Reversed (for N >= 2) it is refused.
            if N >= 2 {
                let mut rev = dofs;
                rev.reverse();
                assert!(DofSet::new(rev).is_err());
            }
        }
        // C(6, N) ordered subsets.
        let binom = (0..N).fold(1usize, |acc, k| acc * (6 - k) / (k + 1));
        assert_eq!(valid, binom);
    }
    check::<1>();
    check::<2>();
    check::<3>();
    check::<4>();
    check::<5>();
    check::<6>();
    assert!(
        DofSet::new([Dof::Surge, Dof::Surge]).is_err(),
        "a DOF twice"
    );
    assert!(DofSet::<0>::new([]).is_err());
    assert_eq!(
        DofSet::new(*DofSet::SURFACE.dofs()).unwrap(),
        DofSet::SURFACE
    );
    assert_eq!(
        DofSet::new(*DofSet::XYZ_YAW.dofs()).unwrap(),
        DofSet::XYZ_YAW
    );
    assert_eq!(
        DofSet::new(*DofSet::NO_ROLL.dofs()).unwrap(),
        DofSet::NO_ROLL
    );
    assert_eq!(DofSet::new(*DofSet::ALL.dofs()).unwrap(), DofSet::ALL);
}

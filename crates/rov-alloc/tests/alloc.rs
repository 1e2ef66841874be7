//! Allocation against closed forms, KKT conditions and limits.

use approx::assert_relative_eq;
use nalgebra::{Matrix3x4, Matrix5, SMatrix, SVector, Vector3, Vector4, Vector5, Vector6};
use proptest::prelude::*;
use rov_alloc::{
    Dof, Error, PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, ThrustAllocator,
    Thruster, ThrusterLayout,
};

fn paper() -> ThrusterLayout<5, 6> {
    ThrusterLayout::paper()
}

#[test]
fn paper_pseudo_inverse_is_a_right_inverse() {
    let l = paper();
    assert_relative_eq!(
        l.matrix() * l.pseudo_inverse(),
        Matrix5::identity(),
        epsilon = 1e-12
    );
    // Moore-Penrose conditions: B+ B B+ = B+, (B+ B)^T = B+ B.
    let pb = l.pseudo_inverse() * l.matrix();
    assert_relative_eq!(
        pb * l.pseudo_inverse(),
        *l.pseudo_inverse(),
        epsilon = 1e-12
    );
    assert_relative_eq!(pb, pb.transpose(), epsilon = 1e-12);
}

#[test]
fn paper_layout_rows_follow_tau_order() {
    let b = *paper().matrix();
    let arm = 1.79 * 75.14f64.to_radians().sin();
    // Pitch (row 4 of tau): only the vertical thrusters, at -+ 3.1/2 m.
    assert_eq!(
        b.row(3).iter().copied().collect::<Vec<_>>(),
        vec![0.0, 0.0, 0.0, 0.0, -1.55, 1.55]
    );
    // Yaw (row 5): only the horizontal thrusters, arm 1.79 m at 75.14 deg.
    for j in 0..4 {
        assert_relative_eq!(b[(4, j)], arm);
    }
    assert_eq!((b[(4, 4)], b[(4, 5)]), (0.0, 0.0));
    assert_eq!(
        paper().upper().as_slice(),
        &[3600.0, 3600.0, 3600.0, 3600.0, 2600.0, 2600.0]
    );
    assert_eq!(paper().lower(), &(-paper().upper()));
    assert_eq!(paper().dofs(), &Dof::FIVE_DOF);
    // A pure pitch moment is made by the vertical pair in opposition.
    let f = paper().pseudo_inverse() * Vector5::new(0.0, 0.0, 0.0, 310.0, 0.0);
    assert_relative_eq!(
        f,
        SVector::<f64, 6>::from_row_slice(&[0.0, 0.0, 0.0, 0.0, -100.0, 100.0]),
        epsilon = 1e-9
    );
}

#[test]
fn geometry_matches_a_hand_computed_matrix() {
    // Planar vehicle, DOFs (X, Y, N), four thrusters at (+-a, +-b) angled at 45 deg,
    // the classic vectored "X" layout. N = x F_y - y F_x.
    let (a, b) = (0.5, 0.3);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let t = |x: f64, y: f64, dx: f64, dy: f64| {
        Thruster::symmetric(Vector3::new(x, y, 0.0), Vector3::new(dx, dy, 0.0), 40.0)
    };
    let thrusters = [
        t(a, b, 1.0, -1.0),
        t(a, -b, 1.0, 1.0),
        t(-a, b, 1.0, 1.0),
        t(-a, -b, 1.0, -1.0),
    ];
    let layout =
        ThrusterLayout::<3, 4>::from_geometry(&thrusters, [Dof::Surge, Dof::Sway, Dof::Yaw])
            .unwrap();
    #[rustfmt::skip]
    let expected = Matrix3x4::new(
        s,                 s,                s,                 s,
        -s,                s,                s,                 -s,
        s * (-a - b),      s * (a + b),      s * (-a - b),      s * (a + b),
    );
    assert_relative_eq!(*layout.matrix(), expected, epsilon = 1e-15);
    // A 6-DOF layout built from geometry carries the roll and pitch moments too.
    let vertical = [Thruster::symmetric(
        Vector3::new(0.2, 0.1, 0.0),
        Vector3::new(0.0, 0.0, 2.0),
        10.0,
    )];
    let w = vertical[0].unit_wrench(0).unwrap();
    // r x d for r = (0.2, 0.1, 0), d = (0, 0, 1): (0.1, -0.2, 0).
    assert_relative_eq!(
        Vector6::from(w),
        Vector6::new(0.0, 0.0, 1.0, 0.1, -0.2, 0.0)
    );
}

/// A wrench strictly inside the feasible polytope, from a direction and a fraction of the
/// distance to the boundary.
fn inside_polytope() -> impl Strategy<Value = Vector5<f64>> {
    (prop::array::uniform5(-1.0f64..1.0), 0.0f64..0.999).prop_map(|(d, frac)| {
        let d = Vector5::from(d);
        let p = paper().feasible_tau_polytope().unwrap();
        let s = p.scaling(&d).unwrap();
        if s.is_finite() {
            d * (s * frac)
        } else {
            Vector5::zeros()
        }
    })
}

fn any_wrench() -> impl Strategy<Value = Vector5<f64>> {
    prop::array::uniform5(-15_000.0f64..15_000.0).prop_map(Vector5::from)
}

/// Projected-gradient KKT check of min ||Bf - tau||^2_W + lambda ||f||^2 on a box.
fn box_qp_kkt_violation<const N: usize, const M: usize>(
    layout: &ThrusterLayout<N, M>,
    w: &SVector<f64, N>,
    lambda_scaled: f64,
    tau: &SVector<f64, N>,
    f: &SVector<f64, M>,
) -> f64 {
    let scale = layout.upper().amax().max(layout.lower().amax());
    let r = (layout.matrix() * f - tau).component_mul(w);
    // Gradient in the QP's scaled variables f / scale.
    let g = (layout.matrix().transpose() * r * 2.0 + f * (2.0 * lambda_scaled)) * scale;
    let mut worst: f64 = 0.0;
    for i in 0..M {
        // Interior-point iterates stop a few 1e-6 (relative) short of an active bound.
        let at_up = f[i] >= layout.upper()[i] - 1e-4 * scale;
        let at_lo = f[i] <= layout.lower()[i] + 1e-4 * scale;
        let v = if at_up {
            g[i].max(0.0)
        } else if at_lo {
            (-g[i]).max(0.0)
        } else {
            g[i].abs()
        };
        worst = worst.max(v);
    }
    // Relative to the size of the gradient terms.
    worst / (scale * scale * (1.0 + tau.amax() / scale))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn pseudo_inverse_inside_the_polytope_respects_every_limit(tau in inside_polytope()) {
        let layout = paper();
        let mut alloc = PseudoInverse::new(layout.clone(), Saturation::Clip);
        let a = alloc.allocate(&tau).unwrap();
        prop_assert!(!a.saturation.any(), "{:?}", a.saturation);
        prop_assert!(layout.within_limits(&a.forces, 1e-9));
        prop_assert!(a.unrealised.amax() < 1e-9 * (1.0 + tau.amax()));
    }

    #[test]
    fn saturation_report_agrees_with_the_polytope(tau in any_wrench()) {
        let layout = paper();
        let p = layout.feasible_tau_polytope().unwrap();
        let a = PseudoInverse::new(layout.clone(), Saturation::Clip).allocate(&tau).unwrap();
        prop_assert_eq!(a.saturation.any(), !p.contains(&tau, 0.0));
        prop_assert!(layout.within_limits(&a.forces, 0.0));
        prop_assert!((a.unrealised - (tau - layout.matrix() * a.forces)).amax() < 1e-9);
        for i in 0..6 {
            let excess = (a.saturation.requested[i].abs() - layout.upper()[i]).max(0.0);
            prop_assert!((a.saturation.excess[i] - excess).abs() < 1e-9);
        }
    }

    #[test]
    fn direction_scaling_keeps_the_direction(tau in any_wrench()) {
        let layout = paper();
        let a = PseudoInverse::new(layout.clone(), Saturation::ScaleDirection).allocate(&tau).unwrap();
        prop_assert!(layout.within_limits(&a.forces, 0.0));
        prop_assert!(a.scale > 0.0 && a.scale <= 1.0);
        prop_assert!((a.realised - tau * a.scale).amax() < 1e-6 * (1.0 + tau.amax()));
        let p = layout.feasible_tau_polytope().unwrap();
        let s = p.scaling(&tau).unwrap().min(1.0);
        prop_assert!((a.scale - s).abs() < 1e-9);
    }

    #[test]
    fn qp_respects_limits_and_is_optimal(tau in any_wrench()) {
        let layout = paper();
        // The solver path everywhere (the fast path is the lambda = 0 optimum, checked elsewhere).
        let settings = QpAllocatorSettings { unsaturated_fast_path: false, ..Default::default() };
        let mut qp = QpAllocator::new(layout.clone(), settings).unwrap();
        let a = qp.allocate(&tau).unwrap();
        prop_assert!(layout.within_limits(&a.forces, 0.0));
        let kkt = box_qp_kkt_violation(&layout, &settings.wrench_weights, settings.regularization, &tau, &a.forces);
        prop_assert!(kkt < 1e-5, "KKT violation {}", kkt);
        // Its objective is never worse than that of clipping the pseudo-inverse request (a
        // feasible point of the same problem).
        let clip = PseudoInverse::new(layout.clone(), Saturation::Clip).allocate(&tau).unwrap();
        let objective = |f: &SVector<f64, 6>| (layout.matrix() * f - tau).norm_squared() + settings.regularization * f.norm_squared();
        prop_assert!(objective(&a.forces) <= objective(&clip.forces) * (1.0 + 1e-9) + 1e-6);
    }

    #[test]
    fn qp_equals_pseudo_inverse_when_nothing_saturates(tau in inside_polytope()) {
        let layout = paper();
        // Force the solver path: the fast path would return B+ tau by construction.
        let settings = QpAllocatorSettings { unsaturated_fast_path: false, ..Default::default() };
        let mut qp = QpAllocator::new(layout.clone(), settings).unwrap();
        let a = qp.allocate(&tau).unwrap();
        let pinv = layout.pseudo_inverse() * tau;
        // The regularised closed form (B^T B + lambda I)^-1 B^T tau, in scaled units.
        let scale = 3600.0;
        let b = layout.matrix();
        let h = b.transpose() * b + SMatrix::<f64, 6, 6>::identity() * settings.regularization;
        let closed = h.cholesky().unwrap().solve(&(b.transpose() * tau / scale)) * scale;
        let near_limit = (0..6).any(|i| pinv[i].abs() > 0.999 * layout.upper()[i]);
        prop_assume!(!near_limit);
        prop_assert!((a.forces - closed).amax() < 1e-4 * (1.0 + tau.amax()), "{} vs {}", a.forces, closed);
        prop_assert!((a.forces - pinv).amax() < 1e-3 * (1.0 + pinv.amax()), "{} vs {}", a.forces, pinv);
        prop_assert!(a.iterations > 0);
        // The fast path agrees with the solver within the regularisation's effect.
        let fast = QpAllocator::new(layout.clone(), QpAllocatorSettings::default()).unwrap().allocate(&tau).unwrap();
        prop_assert_eq!(fast.forces, pinv);
        prop_assert_eq!(fast.iterations, 0);
    }
}

#[test]
fn weighted_qp_prefers_the_heavier_dof() {
    // Ask for far more surge and yaw than the horizontal thrusters can give; weighting yaw
    // 100x makes the QP give up surge before yaw.
    let layout = paper();
    let tau = Vector5::new(14_000.0, 0.0, 0.0, 0.0, 12_000.0);
    let mut plain = QpAllocator::new(layout.clone(), QpAllocatorSettings::default()).unwrap();
    let settings = QpAllocatorSettings {
        wrench_weights: Vector5::new(1.0, 1.0, 1.0, 1.0, 100.0),
        ..Default::default()
    };
    let mut weighted = QpAllocator::new(layout, settings).unwrap();
    let a = plain.allocate(&tau).unwrap();
    let b = weighted.allocate(&tau).unwrap();
    assert!(b.unrealised[4].abs() < a.unrealised[4].abs());
    assert!(b.unrealised[0].abs() > a.unrealised[0].abs());
    assert!(a.iterations > 0);
}

#[test]
fn polytope_faces_are_the_pseudo_inverse_rows() {
    let l = paper();
    let p = l.feasible_tau_polytope().unwrap();
    assert_eq!(p.num_faces(), 12);
    for i in 0..6 {
        assert_eq!(p.normals()[i], l.pseudo_inverse().row(i).transpose());
        assert_eq!(p.bounds()[i], l.upper()[i]);
        assert_eq!(p.normals()[6 + i], -l.pseudo_inverse().row(i).transpose());
    }
    // A pure heave request reaches 2600 N (both vertical thrusters at 2600 N give 0.5 + 0.5).
    let s = p.scaling(&Vector5::new(0.0, 0.0, 1.0, 0.0, 0.0)).unwrap();
    assert_relative_eq!(s, 2600.0, epsilon = 1e-9);
}

#[test]
fn bad_layouts_are_rejected() {
    // Two thrusters pushing the same way cannot make X and Y independently.
    let same = [
        Thruster::symmetric(Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0), 10.0),
        Thruster::symmetric(
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            10.0,
        ),
    ];
    let err = ThrusterLayout::<2, 2>::from_geometry(&same, [Dof::Surge, Dof::Sway]).unwrap_err();
    assert!(
        matches!(
            err,
            Error::RankDeficient {
                rank: 1,
                dofs: 2,
                ..
            }
        ),
        "{err}"
    );
    // More DOFs than thrusters.
    let err = ThrusterLayout::<3, 2>::from_matrix(
        SMatrix::<f64, 3, 2>::identity(),
        SVector::repeat(-1.0),
        SVector::repeat(1.0),
        [Dof::Surge, Dof::Sway, Dof::Heave],
    )
    .unwrap_err();
    assert!(matches!(err, Error::RankDeficient { .. }));
    let zero = [Thruster::symmetric(
        Vector3::zeros(),
        Vector3::zeros(),
        10.0,
    )];
    assert_eq!(
        ThrusterLayout::<1, 1>::from_geometry(&zero, [Dof::Surge]).unwrap_err(),
        Error::ZeroDirection { thruster: 0 }
    );
    let nan = [Thruster::symmetric(
        Vector3::new(f64::NAN, 0.0, 0.0),
        Vector3::x(),
        10.0,
    )];
    assert!(matches!(
        ThrusterLayout::<1, 1>::from_geometry(&nan, [Dof::Surge]),
        Err(Error::Core(_))
    ));
    let id = nalgebra::Matrix2::identity();
    for (lo, up) in [
        (-1.0, 0.0),
        (0.0, 0.0),
        (0.5, 1.0),
        (-1.0, -0.5),
        (f64::NEG_INFINITY, 1.0),
    ] {
        let err = ThrusterLayout::<2, 2>::from_matrix(
            id,
            nalgebra::Vector2::new(-1.0, lo),
            nalgebra::Vector2::new(1.0, up),
            [Dof::Surge, Dof::Sway],
        );
        if lo < up && lo <= 0.0 && up >= 0.0 && lo.is_finite() {
            assert!(err.is_ok());
        } else {
            let e = err.unwrap_err();
            assert!(matches!(e, Error::InvalidLimit { thruster: 1, .. }), "{e}");
            assert!(e.to_string().contains("thruster 1"), "{e}");
        }
    }
}

#[test]
fn bad_requests_and_settings_are_errors() {
    let mut pinv = PseudoInverse::new(paper(), Saturation::Clip);
    let nan = Vector5::new(0.0, 0.0, f64::NAN, 0.0, 0.0);
    assert!(matches!(
        pinv.allocate(&nan),
        Err(Error::Core(control_core::Error::NonFinite { index: 2, .. }))
    ));
    let mut qp = QpAllocator::new(paper(), QpAllocatorSettings::default()).unwrap();
    assert!(qp.allocate(&nan).is_err());
    for s in [
        QpAllocatorSettings {
            regularization: -1.0,
            ..Default::default()
        },
        QpAllocatorSettings {
            wrench_weights: Vector5::new(1.0, 0.0, 1.0, 1.0, 1.0),
            ..Default::default()
        },
        QpAllocatorSettings {
            max_iter: 0,
            ..Default::default()
        },
        QpAllocatorSettings {
            tolerance: 0.0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            QpAllocator::new(paper(), s),
            Err(Error::InvalidSetting { .. })
        ));
    }
    // An iteration limit of 1 cannot converge: a typed failure, not garbage forces.
    let mut starved = QpAllocator::new(
        paper(),
        QpAllocatorSettings {
            max_iter: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let err = starved
        .allocate(&Vector5::new(9000.0, 2000.0, 0.0, 0.0, 3000.0))
        .unwrap_err();
    assert!(
        matches!(err, Error::QpFailed { ref status, .. } if status.contains("MaxIterations")),
        "{err}"
    );
}

#[test]
fn asymmetric_limits_shape_the_polytope() {
    // One-directional thruster pair on a 1-DOF line: f1 in [0, 10], f2 in [-4, 6], B = [1, 1].
    let b = SMatrix::<f64, 1, 2>::new(1.0, 1.0);
    let l = ThrusterLayout::<1, 2>::from_matrix(
        b,
        nalgebra::Vector2::new(0.0, -4.0),
        nalgebra::Vector2::new(10.0, 6.0),
        [Dof::Surge],
    )
    .unwrap();
    let p = l.feasible_tau_polytope().unwrap();
    // B+ = [0.5, 0.5]^T: tau in [-0 , 12] from thruster 2 upper, >= 0 from thruster 1 lower.
    assert!(p.contains(&nalgebra::Vector1::new(12.0), 1e-12));
    assert!(!p.contains(&nalgebra::Vector1::new(12.1), 0.0));
    assert!(!p.contains(&nalgebra::Vector1::new(-0.1), 0.0));
    let _ = Vector4::<f64>::zeros();
}

#[test]
fn a_disabled_thruster_is_re_allocated_around() {
    let layout = paper();
    let dead = layout.with_disabled(0).unwrap();
    let tau = Vector5::new(1500.0, -400.0, 200.0, 50.0, 300.0);
    let mut alloc = PseudoInverse::new(dead.clone(), Saturation::Clip);
    let a = alloc.allocate(&tau).unwrap();
    assert_eq!(a.forces[0], 0.0);
    // The other three horizontal thrusters still realise X, Y and N exactly.
    assert!(a.unrealised.amax() < 1e-9, "{}", a.unrealised);
    assert!(dead.within_limits(&a.forces, 1e-9));
    // The reachable set shrank: pure surge now saturates sooner.
    let s_full = layout
        .feasible_tau_polytope()
        .unwrap()
        .scaling(&Vector5::new(1.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    let s_dead = dead
        .feasible_tau_polytope()
        .unwrap()
        .scaling(&Vector5::new(1.0, 0.0, 0.0, 0.0, 0.0))
        .unwrap();
    assert!(s_dead < s_full);
    // Losing a vertical thruster leaves heave and pitch coupled through one thruster: rank 4.
    assert!(matches!(
        layout.with_disabled(4),
        Err(Error::RankDeficient { rank: 4, .. })
    ));
    assert!(matches!(
        layout.with_disabled(6),
        Err(Error::InvalidSetting { .. })
    ));
}

#[test]
fn a_barely_actuated_dof_is_an_ill_conditioned_layout() {
    use nalgebra::{Matrix2, Vector2};
    // Two surge thrusters 1e-7 m either side of the centreline "control" yaw.
    let b = Matrix2::new(1.0, 1.0, 1e-7, -1e-7);
    let err = ThrusterLayout::from_matrix(
        b,
        Vector2::repeat(-10.0),
        Vector2::repeat(10.0),
        [Dof::Surge, Dof::Yaw],
    )
    .unwrap_err();
    match err {
        Error::IllConditioned { condition, .. } => assert!(condition > 1e6, "{condition}"),
        other => panic!("{other}"),
    }
    // The same pair 0.2 m apart is fine (condition 5).
    let b = Matrix2::new(1.0, 1.0, 0.2, -0.2);
    assert!(
        ThrusterLayout::from_matrix(
            b,
            Vector2::repeat(-10.0),
            Vector2::repeat(10.0),
            [Dof::Surge, Dof::Yaw]
        )
        .is_ok()
    );
}

#[test]
fn implausible_thrust_limits_are_refused() {
    use nalgebra::{Matrix2, Vector2};
    let b = Matrix2::new(1.0, 1.0, 0.2, -0.2);
    let dofs = [Dof::Surge, Dof::Yaw];
    for (lower, upper, words) in [
        // "No limit" written as a number: the QP's scaling would be meaningless.
        (-1e308, 10.0, "MAX_THRUST"),
        (-10.0, 2e7, "MAX_THRUST"),
        // A thruster that can do nothing.
        (-1e-9, 1e-9, "MIN_THRUST_RANGE"),
    ] {
        let err = ThrusterLayout::from_matrix(
            b,
            Vector2::new(-10.0, lower),
            Vector2::new(10.0, upper),
            dofs,
        )
        .unwrap_err();
        match &err {
            Error::InvalidLimit {
                thruster, reason, ..
            } => {
                assert_eq!(*thruster, 1);
                assert!(reason.contains(words), "{err}");
            }
            other => panic!("{other}"),
        }
    }
    // The bound itself is admissible: 10 MN.
    assert!(
        ThrusterLayout::from_matrix(
            b,
            Vector2::repeat(-rov_alloc::MAX_THRUST),
            Vector2::repeat(rov_alloc::MAX_THRUST),
            dofs
        )
        .is_ok()
    );
}

//! The Riccati interior point against clarabel (the reference backend) on random feasible
//! OCP-structured QPs, plus closed forms, error paths and the dispatcher.

use approx::assert_relative_eq;
use control_core::rng::SplitMix64;
use mpc_core::qp::{
    ClarabelOcpSolver, ClarabelSettings, OcpQp, OcpQpSolver, OcpSolution, OcpSolver, OcpStructure,
    QpBackend, QpSettings, QpStatus,
};
use mpc_core::{Error, RiccatiOcpSolver, RiccatiSettings};
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

const NX: usize = 4;
const NU: usize = 2;

/// Random entries in [-1, 1) from the project's generator; the seed is the proptest case,
/// so shrinking stays meaningful.
struct Gen(SplitMix64);
impl Gen {
    fn next(&mut self) -> f64 {
        self.0.uniform_in(-1.0, 1.0)
    }
    fn mat<const R: usize, const C: usize>(&mut self, scale: f64) -> SMatrix<f64, R, C> {
        SMatrix::from_fn(|_, _| self.next() * scale)
    }
}

/// A random QP that is feasible by construction (bounds placed around a simulated
/// trajectory), with the input polytope, a two-sided state box on components 0 and 2 and,
/// if asked, a terminal ellipsoid. `scale` multiplies the inputs (e.g. forces in newtons).
fn random_qp(seed: u64, n: usize, terminal: bool, scale: f64) -> OcpQp<NX, NU> {
    let mut g = Gen(SplitMix64::new(seed));
    let structure = OcpStructure {
        horizon: n,
        input_faces: 5,
        state_box: [true, false, true, false],
        rate_limits: false,
        terminal_ellipsoid: terminal,
        soft_state_box: false,
    };
    let mut qp = OcpQp::new(structure);
    qp.x0 = g.mat::<NX, 1>(1.0);
    let extra = nalgebra::Vector2::new(g.next(), g.next()).normalize();
    qp.input_normals = vec![
        nalgebra::Vector2::new(1.0, 0.0),
        nalgebra::Vector2::new(-1.0, 0.0),
        nalgebra::Vector2::new(0.0, 1.0),
        nalgebra::Vector2::new(0.0, -1.0),
        extra,
    ];
    let mut x = qp.x0;
    for k in 0..n {
        qp.a[k] = SMatrix::identity() + g.mat::<NX, NX>(0.15);
        qp.b[k] = g.mat::<NX, NU>(0.5 / scale);
        qp.c[k] = g.mat::<NX, 1>(0.05);
        let m = g.mat::<NX, NX>(1.0);
        qp.q[k] = m.transpose() * m * 2.0;
        let mr = g.mat::<NU, NU>(1.0 / scale);
        qp.r[k] = mr.transpose() * mr + SMatrix::identity() * (0.1 / (scale * scale));
        qp.qv[k] = g.mat::<NX, 1>(5.0);
        qp.rv[k] = g.mat::<NU, 1>(2.0 / scale);
        // A feasible input and the state it leads to.
        let uf = g.mat::<NU, 1>(0.5 * scale);
        let bmax = scale * (0.6 + 0.4 * g.next().abs());
        let b = &mut qp.input_bounds[k * 5..(k + 1) * 5];
        b[..4].copy_from_slice(&[bmax, bmax, bmax, bmax]);
        b[4] = extra.dot(&uf) + 0.05 * scale;
        x = qp.a[k] * x + qp.b[k] * uf + qp.c[k];
        for j in [0, 2] {
            qp.state_upper[k][j] = x[j] + 0.05 + 0.5 * g.next().abs();
            qp.state_lower[k][j] = x[j] - 0.05 - 0.5 * g.next().abs();
        }
    }
    let m = g.mat::<NX, NX>(1.0);
    qp.q[n] = m.transpose() * m * 5.0;
    qp.qv[n] = g.mat::<NX, 1>(5.0);
    if terminal {
        let mut lt = g.mat::<NX, NX>(0.5);
        for i in 0..NX {
            lt[(i, i)] = 1.0 + g.next().abs();
        }
        qp.terminal_lt = lt;
        qp.terminal_center = x + g.mat::<NX, 1>(0.2);
        qp.terminal_radius = (lt * (x - qp.terminal_center)).norm() + 0.05;
    }
    qp
}

fn solve_both(qp: &OcpQp<NX, NU>) -> (OcpSolution<NX, NU>, OcpSolution<NX, NU>, u32) {
    let n = qp.horizon();
    let mut rs = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    let mut cs = ClarabelOcpSolver::new(ClarabelSettings::default()).unwrap();
    let mut a = OcpSolution::new(n);
    let mut b = OcpSolution::new(n);
    let ia = rs.solve(qp, &mut a).unwrap();
    let ib = cs.solve(qp, &mut b).unwrap();
    assert_eq!(ia.status, QpStatus::Solved);
    assert!(matches!(
        ib.status,
        QpStatus::Solved | QpStatus::AlmostSolved
    ));
    (a, b, ia.iterations)
}

fn assert_matches(
    qp: &OcpQp<NX, NU>,
    a: &OcpSolution<NX, NU>,
    b: &OcpSolution<NX, NU>,
    scale: f64,
) {
    let ja = qp.objective(&a.x, &a.u);
    let jb = qp.objective(&b.x, &b.u);
    assert!(
        (ja - jb).abs() <= 1e-6 * (1.0 + jb.abs()),
        "objectives {ja} vs {jb}"
    );
    assert!(qp.violation(&a.x, &a.u) <= 1e-7 * scale.max(1.0));
    for k in 0..qp.horizon() {
        for j in 0..NU {
            assert!(
                (a.u[k][j] - b.u[k][j]).abs() <= 1e-4 * scale,
                "u[{k}][{j}]: {} vs {}",
                a.u[k][j],
                b.u[k][j]
            );
        }
    }
}

/// The default backend (Riccati, clarabel where the Riccati method falls short) always
/// returns clarabel's optimum; the Riccati method alone never reports `Solved` for a
/// different point.
fn assert_same_optimum(qp: &OcpQp<NX, NU>, scale: f64) {
    let n = qp.horizon();
    let mut cs = ClarabelOcpSolver::new(ClarabelSettings::default()).unwrap();
    let mut reference = OcpSolution::new(n);
    let ib = cs.solve(qp, &mut reference).unwrap();
    assert!(matches!(
        ib.status,
        QpStatus::Solved | QpStatus::AlmostSolved
    ));
    let mut auto = OcpSolver::new(QpSettings::default()).unwrap();
    let mut sol = OcpSolution::new(n);
    let info = auto.solve(qp, &mut sol).unwrap();
    assert!(matches!(
        info.status,
        QpStatus::Solved | QpStatus::AlmostSolved
    ));
    assert_matches(qp, &sol, &reference, scale);
    let mut rs = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    if let Ok(info) = rs.solve(qp, &mut sol)
        && info.status == QpStatus::Solved
    {
        assert_matches(qp, &sol, &reference, scale);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn same_optimum_as_clarabel(seed in any::<u64>(), n in 1usize..9, terminal in any::<bool>()) {
        assert_same_optimum(&random_qp(seed, n, terminal, 1.0), 1.0);
    }

    #[test]
    fn same_optimum_with_inputs_in_newtons(seed in any::<u64>(), n in 1usize..7) {
        assert_same_optimum(&random_qp(seed, n, true, 100.0), 100.0);
    }

    /// One-sided and absent box sides (an infinite bound: "depth >= 0"): clarabel used to
    /// put the infinite bound into its cone and report an infeasible point as solved.
    #[test]
    fn same_optimum_with_one_sided_state_bounds(seed in any::<u64>(), n in 1usize..9) {
        let mut qp = random_qp(seed, n, false, 1.0);
        let mut coin = SplitMix64::new(seed ^ 0x5eed);
        for k in 0..n {
            for j in [0, 2] {
                match coin.uniform_in(0.0, 4.0) as u32 {
                    0 => qp.state_upper[k][j] = f64::INFINITY,
                    1 => qp.state_lower[k][j] = f64::NEG_INFINITY,
                    2 => {
                        qp.state_upper[k][j] = f64::INFINITY;
                        qp.state_lower[k][j] = f64::NEG_INFINITY;
                    }
                    _ => {}
                }
            }
        }
        assert_same_optimum(&qp, 1.0);
        let mut cs = ClarabelOcpSolver::new(ClarabelSettings::default()).unwrap();
        let mut sol = OcpSolution::new(n);
        cs.solve(&qp, &mut sol).unwrap();
        prop_assert!(qp.violation(&sol.x, &sol.u) <= 1e-7);
    }
}

/// The closed form with a one-sided bound: one stage x1 = x0 + u0 from x0 = 1, cost
/// (x1^2 + u0^2) / 2, x1 >= 0.6 (no upper bound): u0 = -0.4 from both backends (clarabel
/// returned u0 = 0, x1 = 0 "solved", violating the dynamics by 1).
#[test]
fn a_one_sided_state_bound_gives_the_closed_form_on_both_backends() {
    let mut qp = OcpQp::<1, 1>::new(OcpStructure {
        horizon: 1,
        input_faces: 0,
        state_box: [true],
        rate_limits: false,
        terminal_ellipsoid: false,
        soft_state_box: false,
    });
    qp.x0 = SVector::from([1.0]);
    qp.a[0] = SMatrix::identity();
    qp.b[0] = SMatrix::identity();
    qp.q[1] = SMatrix::identity();
    qp.state_lower[0] = SVector::from([0.6]);
    let mut sol = OcpSolution::new(1);
    let mut cs = ClarabelOcpSolver::new(ClarabelSettings::default()).unwrap();
    cs.solve(&qp, &mut sol).unwrap();
    assert_relative_eq!(sol.u[0][0], -0.4, epsilon = 1e-6);
    assert_relative_eq!(sol.x[1][0], 0.6, epsilon = 1e-6);
    let mut rs = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    rs.solve(&qp, &mut sol).unwrap();
    assert_relative_eq!(sol.u[0][0], -0.4, epsilon = 1e-6);
}

#[test]
fn multipliers_follow_clarabels_sign_convention() {
    // Unconstrained inside the box: both backends return the same dynamics multipliers.
    let mut qp = random_qp(7, 5, false, 1.0);
    for h in qp.input_bounds.iter_mut() {
        *h = 1e3;
    }
    for k in 0..5 {
        qp.state_lower[k] = SVector::repeat(-1e3);
        qp.state_upper[k] = SVector::repeat(1e3);
    }
    let (a, b, iterations) = solve_both(&qp);
    assert_eq!(
        iterations, 1,
        "the unconstrained optimum is feasible: one recursion"
    );
    for k in 0..=5 {
        for i in 0..NX {
            assert_relative_eq!(
                a.dynamics_multipliers[k][i],
                b.dynamics_multipliers[k][i],
                epsilon = 1e-5,
                max_relative = 1e-5
            );
        }
    }
    assert!(a.stationarity < 1e-9);
}

#[test]
fn scalar_problem_with_an_active_bound_has_the_closed_form_optimum() {
    // min 1/2 x1^2 + 1/2 u^2 s.t. x1 = x0 + u, x0 = 2, u >= -0.5: unconstrained u = -1,
    // so the bound is active: u* = -0.5, x1* = 1.5, multiplier of u >= -0.5 is 1.
    let structure = OcpStructure {
        horizon: 1,
        input_faces: 1,
        state_box: [false],
        rate_limits: false,
        terminal_ellipsoid: false,
        soft_state_box: false,
    };
    let mut qp = OcpQp::<1, 1>::new(structure);
    qp.x0[0] = 2.0;
    qp.a[0][(0, 0)] = 1.0;
    qp.b[0][(0, 0)] = 1.0;
    qp.q[1][(0, 0)] = 1.0;
    qp.r[0][(0, 0)] = 1.0;
    qp.input_normals[0][0] = -1.0;
    qp.input_bounds[0] = 0.5;
    let mut s = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    let mut sol = OcpSolution::new(1);
    let info = s.solve(&qp, &mut sol).unwrap();
    assert_eq!(info.status, QpStatus::Solved);
    assert!(info.iterations > 1);
    assert_relative_eq!(sol.u[0][0], -0.5, epsilon = 1e-8);
    assert_relative_eq!(sol.x[1][0], 1.5, epsilon = 1e-8);
    assert_relative_eq!(info.objective, 0.5 * 1.5 * 1.5 + 0.5 * 0.25, epsilon = 1e-8);
}

#[test]
fn iteration_count_stays_bounded_as_the_horizon_grows() {
    // The cost per iteration is linear in N by construction; the iteration count stays
    // below a fixed bound from N = 5 to N = 40 on comparable problems.
    let its: Vec<u32> = [5, 10, 20, 40]
        .iter()
        .map(|&n| {
            let qp = random_qp(11, n, false, 1.0);
            solve_both(&qp).2
        })
        .collect();
    assert!(its.iter().all(|i| *i <= 40), "{its:?}");
}

#[test]
fn rate_limits_are_refused_with_a_clear_error_and_dispatched_to_clarabel() {
    let mut qp = random_qp(3, 4, false, 1.0);
    let mut structure = *qp.structure();
    structure.rate_limits = true;
    let mut with_rates = OcpQp::new(structure);
    with_rates.x0 = qp.x0;
    with_rates.a = qp.a.clone();
    with_rates.b = qp.b.clone();
    with_rates.c = qp.c.clone();
    with_rates.q = qp.q.clone();
    with_rates.r = qp.r.clone();
    with_rates.input_normals = qp.input_normals.clone();
    with_rates.input_bounds = std::mem::take(&mut qp.input_bounds);
    with_rates.rate_limit = SVector::repeat(10.0);
    let mut sol = OcpSolution::new(4);
    let mut r = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    assert!(matches!(
        r.solve(&with_rates, &mut sol),
        Err(Error::Unsupported { .. })
    ));
    let mut auto = OcpSolver::new(QpSettings::default()).unwrap();
    auto.solve(&with_rates, &mut sol).unwrap();
    assert_eq!(auto.stats().clarabel, 1);
    assert_eq!(auto.stats().riccati, 0);
}

#[test]
fn an_infeasible_qp_is_reported_as_infeasible() {
    // u <= -1 and -u <= -1 (u >= 1) cannot both hold.
    let structure = OcpStructure {
        horizon: 2,
        input_faces: 2,
        state_box: [false],
        rate_limits: false,
        terminal_ellipsoid: false,
        soft_state_box: false,
    };
    let mut qp = OcpQp::<1, 1>::new(structure);
    qp.a[0][(0, 0)] = 1.0;
    qp.a[1][(0, 0)] = 1.0;
    qp.b[0][(0, 0)] = 1.0;
    qp.b[1][(0, 0)] = 1.0;
    qp.input_normals[0][0] = 1.0;
    qp.input_normals[1][0] = -1.0;
    qp.input_bounds.copy_from_slice(&[-1.0, -1.0, -1.0, -1.0]);
    let mut sol = OcpSolution::new(2);
    let mut r = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    let res = r.solve(&qp, &mut sol);
    assert!(matches!(res, Err(Error::Infeasible { .. })), "{res:?}");
    // The dispatcher asks clarabel, which certifies it.
    let mut auto = OcpSolver::new(QpSettings::default()).unwrap();
    assert!(matches!(
        auto.solve(&qp, &mut sol),
        Err(Error::Infeasible { .. })
    ));
    assert_eq!(auto.stats().fallbacks, 1);
}

#[test]
fn bad_settings_and_non_finite_data_are_errors() {
    assert!(
        RiccatiOcpSolver::<2, 1>::new(RiccatiSettings {
            max_iter: 0,
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        RiccatiOcpSolver::<2, 1>::new(RiccatiSettings {
            tolerance: 0.0,
            ..Default::default()
        })
        .is_err()
    );
    let mut qp = random_qp(5, 3, false, 1.0);
    qp.c[1][2] = f64::NAN;
    let mut sol = OcpSolution::new(3);
    let mut r = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    assert!(matches!(r.solve(&qp, &mut sol), Err(Error::Core(_))));
    let mut short = OcpSolution::new(2);
    assert!(matches!(
        r.solve(&random_qp(5, 3, false, 1.0), &mut short),
        Err(Error::DimensionMismatch { .. })
    ));
    let forced = QpSettings {
        backend: QpBackend::Riccati,
        ..Default::default()
    };
    assert!(OcpSolver::<NX, NU>::new(forced).is_ok());
}
/// The unconstrained pass checks the data through its results (not entry by entry before
/// the recursion): a NaN or an infinity in any entry of any datum it reads, on the
/// unconstrained path and on the interior-point path, is still refused and named, with the
/// entry's index.
#[test]
fn every_non_finite_entry_is_named_on_both_paths() {
    use control_core::Error as CoreError;
    let n = 3;
    // Loose bounds: the unconstrained optimum answers. As generated: the interior point
    // runs (checked below).
    let mut loose = random_qp(11, n, false, 1.0);
    for h in loose.input_bounds.iter_mut() {
        *h = 1e3;
    }
    for k in 0..n {
        loose.state_lower[k] = SVector::repeat(-1e3);
        loose.state_upper[k] = SVector::repeat(1e3);
    }
    let tight = {
        let mut qp = random_qp(11, n, false, 1.0);
        for h in qp.input_bounds.iter_mut() {
            *h *= 0.2;
        }
        qp
    };
    let mut r = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
    let mut sol = OcpSolution::new(n);
    assert_eq!(r.solve(&loose, &mut sol).unwrap().iterations, 1);
    assert!(r.solve(&tight, &mut sol).unwrap().iterations > 1);
    type Poke = fn(&mut OcpQp<NX, NU>, usize, f64) -> usize;
    /// Sets entry i of a list of matrices counted stage after stage; returns its index
    /// inside its own matrix (what the error reports).
    fn poke<const R: usize, const C: usize>(
        m: &mut [SMatrix<f64, R, C>],
        i: usize,
        v: f64,
    ) -> usize {
        m[i / (R * C)][i % (R * C)] = v;
        i % (R * C)
    }
    // (what the error names, setter of entry i, number of entries).
    let fields: [(&str, Poke, usize); 9] = [
        (
            "QP initial state",
            |q, i, v| poke(std::slice::from_mut(&mut q.x0), i, v),
            NX,
        ),
        (
            "QP dynamics A_k",
            |q, i, v| poke(&mut q.a, i, v),
            n * NX * NX,
        ),
        (
            "QP dynamics B_k",
            |q, i, v| poke(&mut q.b, i, v),
            n * NX * NU,
        ),
        ("QP dynamics c_k", |q, i, v| poke(&mut q.c, i, v), n * NX),
        (
            "QP input weight R_k",
            |q, i, v| poke(&mut q.r, i, v),
            n * NU * NU,
        ),
        (
            "QP input gradient r_k",
            |q, i, v| poke(&mut q.rv, i, v),
            n * NU,
        ),
        (
            "QP state weight Q_k",
            |q, i, v| poke(&mut q.q, i, v),
            (n + 1) * NX * NX,
        ),
        (
            "QP state gradient q_k",
            |q, i, v| poke(&mut q.qv, i, v),
            (n + 1) * NX,
        ),
        (
            "QP input bounds",
            |q, i, v| {
                q.input_bounds[i] = v;
                i
            },
            n * 5,
        ),
    ];
    let mut cases = 0;
    // A NaN state bound of a bounded component (infinite is an absent side) on both
    // paths and by clarabel: random_qp bounds components 0 and 2.
    let mut clarabel = ClarabelOcpSolver::new(ClarabelSettings::default()).unwrap();
    for base in [&loose, &tight] {
        for (k, j, upper) in [(0, 0, true), (2, 2, false), (1, 2, true)] {
            let mut qp = base.clone();
            let (what, b) = if upper {
                ("QP state upper bounds", &mut qp.state_upper)
            } else {
                ("QP state lower bounds", &mut qp.state_lower)
            };
            b[k][j] = f64::NAN;
            for result in [r.solve(&qp, &mut sol), clarabel.solve(&qp, &mut sol)] {
                match result {
                    Err(Error::Core(CoreError::NonFinite { what: w, index, .. })) => {
                        assert_eq!((w, index), (what, k * NX + j));
                    }
                    other => panic!("NaN state bound ({k}, {j}): {other:?}"),
                }
            }
            // An unbounded component's bound is not read.
            let mut qp = base.clone();
            qp.state_upper[k][1] = f64::NAN;
            assert!(r.solve(&qp, &mut sol).is_ok());
        }
    }
    // The terminal ellipsoid's data (an infinite radius is an absent row, a NaN one is
    // refused).
    let terminal = random_qp(11, n, true, 1.0);
    assert!(r.solve(&terminal, &mut sol).is_ok());
    for bad in [f64::NAN, f64::INFINITY] {
        for i in 0..NX * NX + NX + 1 {
            let mut qp = terminal.clone();
            let (what, index) = if i < NX * NX {
                qp.terminal_lt[i] = bad;
                ("QP terminal ellipsoid L^T", i)
            } else if i < NX * NX + NX {
                qp.terminal_center[i - NX * NX] = bad;
                ("QP terminal ellipsoid centre", i - NX * NX)
            } else if bad.is_nan() {
                qp.terminal_radius = bad;
                ("QP terminal ellipsoid radius", 0)
            } else {
                continue;
            };
            for result in [r.solve(&qp, &mut sol), clarabel.solve(&qp, &mut sol)] {
                match result {
                    Err(Error::Core(CoreError::NonFinite {
                        what: w, index: j, ..
                    })) => {
                        assert_eq!((w, j), (what, index));
                    }
                    other => panic!("{what}[{index}] = {bad}: {other:?}"),
                }
            }
        }
    }
    for base in [&loose, &tight] {
        for (what, poke, len) in fields {
            for i in 0..len {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut qp = base.clone();
                    let index = poke(&mut qp, i, bad);
                    match r.solve(&qp, &mut sol) {
                        Err(Error::Core(CoreError::NonFinite {
                            what: w, index: j, ..
                        })) => {
                            assert_eq!((w, j), (what, index), "{what}[{i}] = {bad}");
                        }
                        other => panic!("{what}[{i}] = {bad}: {other:?}"),
                    }
                    cases += 1;
                }
            }
        }
    }
    assert_eq!(
        cases,
        2 * 3 * (NX + n * (NX * NX + NX * NU + NX + NU * NU + NU + 5) + (n + 1) * (NX * NX + NX))
    );
    // And the solver is not left in a bad state by the refusals.
    assert_eq!(r.solve(&loose, &mut sol).unwrap().iterations, 1);
}

#[test]
fn the_riccati_method_alone_solves_nearly_every_random_instance() {
    // 600 random feasible QPs (horizons 1-8, with and without the terminal ellipsoid,
    // inputs in units 1 and 100): measured 600 of 600 solved by the Riccati method alone,
    // within 2.4e-5 (relative to the input scale) of clarabel's inputs. Known failure
    // outside this sweep: seed 9265119554446835237 (N = 8, ellipsoid active), where the
    // terminal stage's dual residual stalls at 5e-8 and the barrier weights then grow
    // until R + B^T P B is numerically indefinite; the default backend hands such QPs to
    // clarabel (`assert_same_optimum` checks that path on it below).
    let mut g = SplitMix64::new(1);
    let mut solved = 0;
    for i in 0..600 {
        let seed = g.next_u64();
        let n = 1 + (i % 8);
        let scale = if i % 3 == 0 { 100.0 } else { 1.0 };
        let qp = random_qp(seed, n, i % 2 == 0, scale);
        let mut rs = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
        let mut sol = OcpSolution::new(n);
        if matches!(rs.solve(&qp, &mut sol), Ok(info) if info.status == QpStatus::Solved) {
            solved += 1;
        }
    }
    assert!(solved >= 597, "{solved} of 600");
    assert_same_optimum(&random_qp(9265119554446835237, 8, true, 1.0), 1.0);
}

/// The unconstrained-first pass against the dense KKT system of the same equality-
/// constrained QP (no inequalities), solved by nalgebra's LU: states, inputs, dynamics
/// multipliers and objective, on random instances of several horizons.
#[test]
fn unconstrained_pass_solves_the_dense_kkt_system() {
    use nalgebra::{DMatrix, DVector};
    for (seed, n) in [(1u64, 1usize), (2, 3), (3, 6), (4, 9)] {
        let mut qp = random_qp(seed, n, false, 1.0);
        // No inequalities: the QP is its equality-constrained part.
        let mut plain = OcpQp::<NX, NU>::new(OcpStructure {
            horizon: n,
            input_faces: 0,
            state_box: [false; NX],
            rate_limits: false,
            terminal_ellipsoid: false,
            soft_state_box: false,
        });
        plain.x0 = qp.x0;
        plain.a = std::mem::take(&mut qp.a);
        plain.b = std::mem::take(&mut qp.b);
        plain.c = std::mem::take(&mut qp.c);
        plain.q = std::mem::take(&mut qp.q);
        plain.qv = std::mem::take(&mut qp.qv);
        plain.r = std::mem::take(&mut qp.r);
        plain.rv = std::mem::take(&mut qp.rv);
        let mut rs = RiccatiOcpSolver::new(RiccatiSettings::default()).unwrap();
        let mut sol = OcpSolution::new(n);
        let info = rs.solve(&plain, &mut sol).unwrap();
        assert_eq!((info.status, info.iterations), (QpStatus::Solved, 1));

        // z = [x_0 .. x_N, u_0 .. u_{N-1}], equality rows x_0 = x_init and
        // x_{k+1} - A x_k - B u_k = c_k; KKT [H E^T; E 0] [z; y] = [-g; e].
        let nz = (n + 1) * NX + n * NU;
        let ne = (n + 1) * NX;
        let (xi, ui) = (|k: usize| k * NX, |k: usize| (n + 1) * NX + k * NU);
        let mut kkt = DMatrix::<f64>::zeros(nz + ne, nz + ne);
        let mut rhs = DVector::<f64>::zeros(nz + ne);
        for k in 0..=n {
            kkt.view_mut((xi(k), xi(k)), (NX, NX))
                .copy_from(&plain.q[k]);
            rhs.rows_mut(xi(k), NX).copy_from(&(-plain.qv[k]));
        }
        for k in 0..n {
            kkt.view_mut((ui(k), ui(k)), (NU, NU))
                .copy_from(&plain.r[k]);
            rhs.rows_mut(ui(k), NU).copy_from(&(-plain.rv[k]));
        }
        let mut put = |row: usize, col: usize, m: DMatrix<f64>| {
            kkt.view_mut((nz + row, col), m.shape()).copy_from(&m);
            kkt.view_mut((col, nz + row), (m.ncols(), m.nrows()))
                .copy_from(&m.transpose());
        };
        put(0, xi(0), DMatrix::identity(NX, NX));
        for k in 0..n {
            let row = (k + 1) * NX;
            put(row, xi(k + 1), DMatrix::identity(NX, NX));
            put(
                row,
                xi(k),
                -DMatrix::from_column_slice(NX, NX, plain.a[k].as_slice()),
            );
            put(
                row,
                ui(k),
                -DMatrix::from_column_slice(NX, NU, plain.b[k].as_slice()),
            );
        }
        rhs.rows_mut(nz, NX).copy_from(&plain.x0);
        for k in 0..n {
            rhs.rows_mut(nz + (k + 1) * NX, NX).copy_from(&plain.c[k]);
        }
        let z = kkt.lu().solve(&rhs).expect("the KKT matrix is nonsingular");
        for k in 0..=n {
            assert_relative_eq!(
                sol.x[k],
                z.fixed_rows::<NX>(xi(k)).into_owned(),
                epsilon = 1e-9,
                max_relative = 1e-9
            );
        }
        for k in 0..n {
            assert_relative_eq!(
                sol.u[k],
                z.fixed_rows::<NU>(ui(k)).into_owned(),
                epsilon = 1e-9,
                max_relative = 1e-9
            );
        }
        // Multipliers of the equality rows: the solution reports clarabel's sign, that of
        // rows written x+ - A x - B u = c, which is the KKT system's y as set up here.
        for k in 0..=n {
            let y = z.fixed_rows::<NX>(nz + k * NX).into_owned();
            let scale = 1.0 + y.amax();
            assert!(
                (sol.dynamics_multipliers[k] - y).amax() < 1e-8 * scale,
                "multiplier {k}: {} vs {}",
                sol.dynamics_multipliers[k],
                y
            );
        }
        assert_relative_eq!(
            info.objective,
            plain.objective(&sol.x, &sol.u),
            epsilon = 1e-12
        );
        assert!(
            sol.stationarity < 1e-9 * (1.0 + z.amax()),
            "{}",
            sol.stationarity
        );
    }
}

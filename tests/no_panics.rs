//! Property tests over the public entry points: any input, including NaN and infinities,
//! gives Ok or a typed error, never a panic.

use control_core::{Linearize, Polytope, Rk4};
use event_trigger::{PredictionDeviation, Trigger, TriggerInput, VelocityDeviation};
use mpc_core::{
    Nmpc, NmpcConstraints, NmpcSettings, Reference, TerminalSet, TerminalSettings, dlqr, dlyap,
};
use nalgebra::{SMatrix, SVector, Vector5};
use nn_infer::{Activation, Mlp};
use proptest::prelude::*;
use rov_alloc::{
    PseudoInverse, QpAllocator, QpAllocatorSettings, Saturation, ThrustAllocator, ThrusterLayout,
};
use rov_model::{FossenModel, OceanCurrent, Rov5Dof, VehiclePlant, VelocityErrorDynamics};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Any f64, with NaN, infinities and huge values well represented.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0f64..10.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => -1e300f64..1e300,
        1 => Just(0.0),
    ]
}

fn wild5() -> impl Strategy<Value = Vector5<f64>> {
    prop::array::uniform5(wild()).prop_map(Vector5::from)
}

/// A user-sized integer: small, at the bounds, or far beyond anything allocatable
/// (2^32, 2^60, usize::MAX and random values in between). Values between the library's
/// bounds and "huge" are left out on purpose: they are admissible and would allocate
/// gigabytes in a test.
fn wild_size() -> impl Strategy<Value = usize> {
    prop_oneof![
        2 => 0usize..8,
        1 => Just(mpc_core::MAX_HORIZON + 1),
        1 => Just(dual_loop::vehicle::MAX_HORIZON + 1),
        1 => Just(1usize << 32),
        1 => Just(1usize << 60),
        1 => Just(usize::MAX),
        2 => (1usize << 40)..usize::MAX,
    ]
}

fn no_panic<T>(f: impl FnOnce() -> T) -> bool {
    catch_unwind(AssertUnwindSafe(f)).is_ok()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn model_entry_points(eta in wild5(), nu in wild5(), tau in wild5(), t in wild()) {
        let rov = Rov5Dof::paper_com_shift();
        prop_assert!(no_panic(|| rov.acceleration(&eta, &nu, &Vector5::zeros(), &tau)));
        prop_assert!(no_panic(|| rov.kinematics(&eta)));
        prop_assert!(no_panic(|| rov.kinematics_jacobian(&eta, &nu)));
        let plant = VehiclePlant::<_, 5, 10>::new(rov.clone(), OceanCurrent::paper_eq42()).unwrap();
        let x = VehiclePlant::<Rov5Dof, 5, 10>::join(&eta, &nu);
        let rk = Rk4::new(plant, 0.5, 2).unwrap();
        prop_assert!(no_panic(|| rk.linearize(&x, &tau, 3)));
        prop_assert!(no_panic(|| control_core::ContinuousDynamics::derivative(rk.model(), &x, &tau, t)));
        prop_assert!(no_panic(|| VelocityErrorDynamics::new(&rov, nu, eta)));
    }

    #[test]
    fn allocation_entry_points(tau in wild5()) {
        let layout = ThrusterLayout::paper();
        let mut pinv = PseudoInverse::new(layout.clone(), Saturation::ScaleDirection);
        prop_assert!(no_panic(|| pinv.allocate(&tau)));
        let mut qp = QpAllocator::new(layout.clone(), QpAllocatorSettings::default()).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| qp.allocate(&tau)));
        prop_assert!(r.is_ok());
        if let Ok(Ok(a)) = r {
            prop_assert!(layout.within_limits(&a.forces, 1e-6));
        }
        prop_assert!(no_panic(|| layout.feasible_tau_polytope().unwrap().scaling(&tau)));
    }

    #[test]
    fn linear_algebra_entry_points(a in prop::collection::vec(wild(), 4), b in prop::collection::vec(wild(), 2)) {
        let a = SMatrix::<f64, 2, 2>::from_column_slice(&a);
        let b = SMatrix::<f64, 2, 1>::from_column_slice(&b);
        prop_assert!(no_panic(|| dlyap(&a, &SMatrix::identity())));
        prop_assert!(no_panic(|| dlqr(&a, &b, &SMatrix::identity(), &SMatrix::identity())));
    }

    #[test]
    fn nmpc_and_terminal_entry_points(e0 in wild5(), nu_d in wild5(), eps in wild()) {
        let rov = Rov5Dof::paper();
        let err = VelocityErrorDynamics::new(rov.clone(), Vector5::zeros(), Vector5::zeros()).unwrap();
        let model = Rk4::new(err, 0.5, 1).unwrap();
        let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
        let settings = TerminalSettings { eps, directions: 4, bisection_steps: 4, ..Default::default() };
        prop_assert!(no_panic(|| TerminalSet::builder(&model, &(SMatrix::identity() * 300.0), &(SMatrix::identity() * 0.01), &polytope).settings(&settings).synthesize()));
        let mut nmpc = Nmpc::new(model, NmpcSettings { max_sqp_iter: 3, ..Default::default() }, NmpcConstraints { input: Some(polytope), ..Default::default() }).unwrap();
        let moved = catch_unwind(AssertUnwindSafe(|| nmpc.model_mut().model_mut().set_operating_point(nu_d, Vector5::zeros())));
        prop_assert!(moved.is_ok());
        let reference = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
        prop_assert!(no_panic(|| nmpc.solve(&e0, 0, &reference)));
    }

    #[test]
    fn trigger_and_network_entry_points(m in prop::collection::vec(wild(), 0..12), d in prop::collection::vec(wild(), 0..12), text in ".{0,200}") {
        let input = TriggerInput { measured: &m, desired: &d, predicted: Some(&d), samples_since_solve: 1 };
        prop_assert!(no_panic(|| VelocityDeviation::paper().with_measured_offset(2).fire(&input)));
        prop_assert!(no_panic(|| PredictionDeviation::paper().fire(&input)));
        prop_assert!(no_panic(|| VelocityDeviation::new(m.first().copied().unwrap_or(0.0))));
        let mut net = Mlp::random(&[3, 4, 2], Activation::Tanh, Activation::Identity, 1).unwrap();
        let mut y = [0.0; 2];
        prop_assert!(no_panic(|| net.forward(&m, &mut y)));
        prop_assert!(no_panic(|| Mlp::from_json(&text)));
        prop_assert!(no_panic(|| Mlp::from_safetensors(text.as_bytes(), "", Activation::Relu, Activation::Identity)));
        prop_assert!(no_panic(|| Polytope::<2>::new(vec![SVector::from([m.first().copied().unwrap_or(1.0), 1.0])], vec![d.first().copied().unwrap_or(1.0)])));
    }

    #[test]
    fn user_sized_integers_are_bounded_before_allocating(a in wild_size(), b in wild_size(), c in wild_size()) {
        let err = VelocityErrorDynamics::new(Rov5Dof::paper(), Vector5::zeros(), Vector5::zeros()).unwrap();
        let model = Rk4::new(err, 0.5, 1).unwrap();
        // Horizons: refused above MAX_HORIZON with a typed error, built otherwise.
        let nmpc = Nmpc::new(model.clone(), NmpcSettings { horizon: a, ..Default::default() }, NmpcConstraints::default());
        prop_assert_eq!(nmpc.is_ok(), (1..=mpc_core::MAX_HORIZON).contains(&a));
        // (Lmpc::new's horizon bound is tested in crates/mpc-core/tests/controllers.rs.)
        // Layer sizes: a product beyond MAX_LAYER_WEIGHTS (or an overflowing one) is refused.
        let random = Mlp::random(&[a.max(1), b.max(1)], Activation::Relu, Activation::Identity, 1);
        let fits = a.max(1).checked_mul(b.max(1)).is_some_and(|n| n <= nn_infer::MAX_LAYER_WEIGHTS);
        prop_assert_eq!(random.is_ok(), fits);
        // The same sizes in a weight file (a 400-byte file used to abort the process).
        let json = format!(
            r#"{{"format": "rov-control-mlp", "version": 1, "layers": [{{"inputs": {a}, "outputs": {b}, "activation": "relu", "weights": [[0.1, 0.2]], "bias": [0.0]}}]}}"#
        );
        prop_assert!(no_panic(|| Mlp::from_json(&json)));
        prop_assert!(!(a > 2 || b > 2) || Mlp::from_json(&json).is_err());
        // The dual loop's settings and file form.
        let mut s = dual_loop::DualLoopSettings::<5>::paper();
        s.inner_horizon = a;
        s.outer_horizon = b.max(1);
        s.terminal_directions = c.max(1);
        let ok = (1..=dual_loop::vehicle::MAX_HORIZON).contains(&a)
            && b.max(1) <= dual_loop::vehicle::MAX_HORIZON
            && c.max(1) <= dual_loop::vehicle::MAX_TERMINAL_DIRECTIONS;
        prop_assert_eq!(s.validate().is_ok(), ok);
        let toml = format!("sample_time = 0.5\n[inner]\nhorizon = {a}\nterminal_directions = {c}\n");
        let parsed = dual_loop::config::parse_toml::<dual_loop::config::ControllerSettings>(&toml);
        prop_assert!(no_panic(|| parsed.clone().map(|p| p.check::<5>())));
        if let Ok(p) = parsed {
            prop_assert_eq!(p.check::<5>().is_ok(), (1..=dual_loop::vehicle::MAX_HORIZON).contains(&a) && (1..=dual_loop::vehicle::MAX_TERMINAL_DIRECTIONS).contains(&c));
        }
    }
}

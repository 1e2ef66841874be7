//! Facade-level checks of the foundation crates working together.

use nalgebra::{SVector, Vector5};
use rov_control::prelude::*;

/// The quickstart scenario: after 60 s under a constant wrench the velocity has settled on
/// the root of C(nu) nu + D(nu) nu = tau (the steady state of eq. 5 with g = 0).
#[test]
fn quickstart_settles_on_the_force_balance() {
    let rov = Rov5Dof::paper();
    let plant = VehiclePlant::<_, 5, 10>::new(rov.clone(), OceanCurrent::None).unwrap();
    let sim = Rk4::new(plant, 0.05, 1).unwrap();
    let tau = Vector5::new(1000.0, 500.0, -300.0, 50.0, 20.0);
    let mut x = SVector::<f64, 10>::zeros();
    for k in 0..1200 {
        x = sim.step(&x, &tau, k).unwrap();
    }
    let (eta, nu) = VehiclePlant::<Rov5Dof, 5, 10>::split(&x);
    let residual = tau - (rov.coriolis(&nu) + rov.damping(&nu)) * nu - rov.restoring(&eta);
    assert!(residual.amax() < 1e-3, "force balance residual {residual}");
    // The Munk moment (Z_w_dot - X_u_dot) u w outweighs the 50 N m pitch command.
    assert!(nu[3] < 0.0);
    // The requested wrench is within what the paper's thrusters can deliver.
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    assert!(polytope.contains(&tau, 0.0));
}

/// The allocator feeds the plant what the thrusters realise; outside the polytope that is
/// less than what was asked for, and the report says how much less.
#[test]
fn saturated_allocation_limits_what_reaches_the_plant() {
    let layout = ThrusterLayout::paper();
    let mut qp = QpAllocator::new(layout.clone(), QpAllocatorSettings::default()).unwrap();
    let tau = Vector5::new(16_000.0, 0.0, 0.0, 0.0, 0.0);
    let a = qp.allocate(&tau).unwrap();
    assert!(a.saturation.any());
    assert!(layout.within_limits(&a.forces, 0.0));
    // Four horizontal thrusters at 3600 N and 45 deg give at most 4 * 3600 / sqrt(2) of surge.
    let max_surge = 4.0 * 3600.0 * std::f64::consts::FRAC_1_SQRT_2;
    assert!((a.realised[0] - max_surge).abs() < 1.0, "{}", a.realised[0]);
    assert!((a.unrealised[0] - (16_000.0 - max_surge)).abs() < 1.0);
}

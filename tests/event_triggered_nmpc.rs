//! The paper's ENMPC composition: the inner NMPC wrapped by the velocity-deviation trigger.

use control_core::{DiscreteDynamics, Policy, Rk4};
use event_trigger::{EventSettings, EventTriggered, VelocityDeviation};
use mpc_core::{Nmpc, NmpcConstraints, NmpcSettings, Reference};
use nalgebra::Vector5;
use rov_alloc::ThrusterLayout;
use rov_model::{Rov5Dof, VelocityErrorDynamics};

#[test]
fn event_triggered_inner_nmpc_saves_solves_and_still_regulates() {
    let nu_d = Vector5::new(0.13, 0.0, -0.04, 0.0, -0.02);
    let err = VelocityErrorDynamics::new(Rov5Dof::paper(), nu_d, Vector5::zeros()).unwrap();
    let tau_ff = *err.feed_forward();
    let model = Rk4::new(err, 0.5, 1).unwrap();
    let plant = model.clone();
    let polytope = ThrusterLayout::paper().feasible_tau_polytope().unwrap();
    let mut nmpc = Nmpc::new(
        model,
        NmpcSettings::default(),
        NmpcConstraints {
            input: Some(polytope),
            ..Default::default()
        },
    )
    .unwrap();
    nmpc.set_input_shift(tau_ff).unwrap();
    // Obs = e = nu - nu_d and the reference is e = 0, so the trigger's deviation is eq. 35.
    let mut enmpc =
        EventTriggered::new(nmpc, VelocityDeviation::paper(), EventSettings::default()).unwrap();
    let reference = Reference::constant(Vector5::zeros(), Vector5::zeros(), 5);
    let mut e = Vector5::new(-0.13, 0.0, 0.04, 0.0, 0.02); // starting from rest
    let samples = 120;
    for k in 0..samples {
        let dtau = enmpc.act(&e, &reference).unwrap();
        e = plant.step(&e, &dtau, k).unwrap();
    }
    let stats = enmpc.stats();
    assert_eq!(stats.samples, samples);
    // Measured: 11 solves of 120 from rest; once the deviation stays below sigma the
    // trigger holds.
    assert!(
        stats.solves < samples / 4,
        "{} solves of {samples}",
        stats.solves
    );
    // Between events the held input still drives the error below the threshold region.
    let dev = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    assert!(
        dev < VelocityDeviation::paper().sigma(),
        "final translational velocity error {dev}"
    );
}

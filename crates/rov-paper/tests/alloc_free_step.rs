//! A control step of DNN + ENMPC and of LMPC + NMPC (the paper's ROV) and of DNN + ENMPC
//! on the BlueROV2 Heavy makes no heap allocation after warm-up
//! (counting global allocator; only the measuring thread's allocations are counted, so
//! the test harness's own bookkeeping on its thread does not interfere).
#![allow(unsafe_code)] // a global allocator must implement an unsafe trait

use control_core::{DiscreteDynamics, Policy, Rk4};
use dual_loop::{DualLoop, IncrementOnMeasured};
use event_trigger::{EventSettings, EventTriggered, VelocityDeviation};
use nalgebra::{SVector, Vector5};
use rov_model::{FossenModel, VehiclePlant};
use rov_paper::bluerov2;
use rov_paper::controllers::{
    InnerNmpc, OuterDnn, OuterLmpc, OuterPolicy, State, TrackingReference, inner_terminal_set,
    measured_nu,
};
use rov_paper::vehicle::{Mission, VehicleOuterPolicy, VehicleReference, measured_velocity};
use rov_paper::{DisturbanceKind, Scenario, dnn};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr was allocated by System with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `policy` in closed loop on the sec. 4.2 helix (plant: RK4, 10 sub-steps, tau applied
/// directly) and returns the allocations made inside `act` after `warm_up` samples.
fn allocations_per_step<P>(policy: &mut P, warm_up: usize, measured: usize) -> usize
where
    P: Policy<Obs = State, Ref = TrackingReference, Out = Vector5<f64>>,
    P::Error: std::fmt::Debug,
{
    let sc = Scenario::sec42(DisturbanceKind::None);
    let vehicle = sc.vehicle();
    allocations_on_mission(
        &sc,
        &vehicle,
        TrackingReference::default(),
        policy,
        warm_up,
        measured,
    )
}

/// As [`allocations_per_step`] for any vehicle and mission.
fn allocations_on_mission<M, V, P, const N: usize, const NX: usize>(
    mission: &M,
    vehicle: &V,
    mut r: VehicleReference<N, NX>,
    policy: &mut P,
    warm_up: usize,
    measured: usize,
) -> usize
where
    M: Mission<N>,
    V: FossenModel<N>,
    P: Policy<Obs = SVector<f64, NX>, Ref = VehicleReference<N, NX>, Out = SVector<f64, N>>,
    P::Error: std::fmt::Debug,
{
    let plant = Rk4::new(
        VehiclePlant::<_, N, NX>::new(mission.plant_vehicle(), mission.plant_current()).unwrap(),
        mission.sample_time(),
        10,
    )
    .unwrap();
    let mut x = VehiclePlant::<M::Vehicle, N, NX>::join(&mission.start_pose(), &SVector::zeros());
    let mut counted = 0;
    for k in 0..warm_up + measured {
        r.fill(mission, vehicle, k);
        let before = allocations();
        let tau = policy.act(&x, &r).unwrap();
        if k >= warm_up {
            counted += allocations() - before;
        }
        x = plant.step(&x, &tau, k).unwrap();
    }
    counted
}

#[test]
fn bluerov2_heavy_dnn_enmpc_step_does_not_allocate() {
    let design = bluerov2::design().unwrap();
    let mission = bluerov2::mission(&design.vehicle, true, 300);
    let outer = VehicleOuterPolicy::Dnn(Box::new(
        design
            .outer_dnn(bluerov2::committed_network().unwrap())
            .unwrap(),
    ));
    let inner = design
        .triggered_inner_nmpc(EventSettings {
            record_history: false,
            ..Default::default()
        })
        .unwrap();
    let mut policy = DualLoop::new(
        IncrementOnMeasured::new(
            outer,
            measured_velocity::<6, 12> as fn(&SVector<f64, 12>) -> SVector<f64, 6>,
        ),
        inner,
    );
    let n = allocations_on_mission(
        &mission,
        &design.vehicle,
        design.reference(),
        &mut policy,
        20,
        200,
    );
    assert_eq!(n, 0, "{n} allocations in 200 BlueROV2 DNN + ENMPC steps");
    assert!(policy.inner().stats().solves > 0, "the inner NMPC solved");
}

#[test]
fn dnn_enmpc_step_does_not_allocate() {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let vehicle = sc.vehicle();
    let ts = inner_terminal_set(&vehicle).unwrap();
    let outer = OuterPolicy::Dnn(Box::new(
        OuterDnn::new(dnn::committed_network().unwrap()).unwrap(),
    ));
    let inner = EventTriggered::new(
        InnerNmpc::new(vehicle.clone(), &ts).unwrap(),
        VelocityDeviation::new(0.01)
            .unwrap()
            .with_measured_offset(5),
        // The per-sample event history grows with the run; an onboard loop turns it off.
        EventSettings {
            record_history: false,
            ..Default::default()
        },
    )
    .unwrap();
    let mut policy = DualLoop::new(
        IncrementOnMeasured::new(outer, measured_nu as fn(&State) -> Vector5<f64>),
        inner,
    );
    let n = allocations_per_step(&mut policy, 20, 200);
    assert_eq!(n, 0, "{n} allocations in 200 DNN + ENMPC steps");
    assert!(policy.inner().stats().solves > 0, "the inner NMPC solved");
}

#[test]
fn lmpc_nmpc_step_does_not_allocate() {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let vehicle = sc.vehicle();
    let ts = inner_terminal_set(&vehicle).unwrap();
    let outer = OuterPolicy::Lmpc(Box::new(OuterLmpc::new(vehicle.clone()).unwrap()));
    let mut policy = DualLoop::new(
        IncrementOnMeasured::new(outer, measured_nu as fn(&State) -> Vector5<f64>),
        InnerNmpc::new(vehicle.clone(), &ts).unwrap(),
    );
    let n = allocations_per_step(&mut policy, 20, 200);
    assert_eq!(n, 0, "{n} allocations in 200 LMPC + NMPC steps");
}

#[test]
fn the_counter_sees_allocations_on_this_thread() {
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![7; 64]);
    assert_eq!(v.len(), 64);
    assert!(allocations() > before);
}

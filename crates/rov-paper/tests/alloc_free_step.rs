//! A control step of DNN + ENMPC and of LMPC + NMPC (the paper's ROV) and of DNN + ENMPC
//! on the BlueROV2 Heavy makes no heap allocation after warm-up
//! (counting global allocator; only the measuring thread's allocations are counted, so
//! the test harness's own bookkeeping on its thread does not interfere).
#![allow(unsafe_code)] // a global allocator must implement an unsafe trait

use control_core::{DiscreteDynamics, Policy, Rk4};
use dual_loop::{DualLoopSettings, Mission, Outer, TrackingReference};
use event_trigger::EventSettings;
use nalgebra::{Const, SVector};
use rov_model::{FossenModel, StateSize, VehiclePlant, VehicleState};
use rov_paper::controllers::{design_for, tracking_reference};
use rov_paper::{DisturbanceKind, Scenario, bluerov2, dnn};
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

/// Runs `policy` in closed loop on `mission` (plant: RK4, 10 sub-steps, tau applied
/// directly) and returns the allocations made inside `act` after `warm_up` samples.
fn allocations_on_mission<M, V, P, const N: usize, const NX: usize>(
    mission: &M,
    vehicle: &V,
    mut r: TrackingReference<N, NX>,
    policy: &mut P,
    warm_up: usize,
    measured: usize,
) -> usize
where
    M: Mission<N>,
    V: FossenModel<N>,
    P: Policy<Obs = SVector<f64, NX>, Ref = TrackingReference<N, NX>, Out = SVector<f64, N>>,
    P::Error: std::fmt::Debug,
    Const<N>: StateSize<NX>,
{
    let plant = Rk4::new(
        VehiclePlant::<_, N, NX>::new(mission.plant_vehicle(), mission.plant_current()).unwrap(),
        mission.sample_time(),
        10,
    )
    .unwrap();
    let mut x = VehicleState::at_rest(mission.start_pose()).to_vector();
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

/// The paper's settings for an onboard loop: no per-sample event history.
fn onboard<const N: usize>(mut s: DualLoopSettings<N>) -> DualLoopSettings<N> {
    // The per-sample event history grows with the run; an onboard loop turns it off.
    s.events = EventSettings {
        record_history: false,
        ..Default::default()
    };
    s
}

#[test]
fn bluerov2_heavy_dnn_enmpc_step_does_not_allocate() {
    let base = bluerov2::design().unwrap();
    let design = base
        .with_settings(onboard(base.settings().clone()))
        .unwrap();
    let mission = bluerov2::mission(design.vehicle(), true, 300).unwrap();
    let mut policy = design
        .enmpc_loop(Outer::dnn(bluerov2::committed_network().unwrap()))
        .unwrap();
    let n = allocations_on_mission(
        &mission,
        design.vehicle(),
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
    let design = design_for(sc.vehicle(), onboard(DualLoopSettings::paper())).unwrap();
    let mut policy = design
        .enmpc_loop(Outer::dnn(dnn::committed_network().unwrap()))
        .unwrap();
    let n = allocations_on_mission(
        &sc,
        design.vehicle(),
        tracking_reference(),
        &mut policy,
        20,
        200,
    );
    assert_eq!(n, 0, "{n} allocations in 200 DNN + ENMPC steps");
    assert!(policy.inner().stats().solves > 0, "the inner NMPC solved");
}

#[test]
fn lmpc_nmpc_step_does_not_allocate() {
    let sc = Scenario::sec42(DisturbanceKind::None);
    let design = design_for(sc.vehicle(), DualLoopSettings::paper()).unwrap();
    let mut policy = design.nmpc_loop(Outer::Lmpc).unwrap();
    let n = allocations_on_mission(
        &sc,
        design.vehicle(),
        tracking_reference(),
        &mut policy,
        20,
        200,
    );
    assert_eq!(n, 0, "{n} allocations in 200 LMPC + NMPC steps");
}

#[test]
fn the_counter_sees_allocations_on_this_thread() {
    let before = allocations();
    let v: Vec<u64> = std::hint::black_box(vec![7; 64]);
    assert_eq!(v.len(), 64);
    assert!(allocations() > before);
}

#[test]
fn offset_free_dnn_enmpc_step_does_not_allocate() {
    use dual_loop::vehicle::EstimatorSettings;
    let sc = Scenario::sec42(DisturbanceKind::OceanCurrent);
    let design = design_for(sc.vehicle(), onboard(DualLoopSettings::paper())).unwrap();
    let inner = design
        .enmpc_loop(Outer::dnn(dnn::committed_network().unwrap()))
        .unwrap();
    // The filter, its model's Jacobians and the disturbance hand-over: no allocation.
    let mut policy = design
        .offset_free::<_, 17>(inner, &EstimatorSettings::default())
        .unwrap();
    let n = allocations_on_mission(
        &sc,
        design.vehicle(),
        tracking_reference(),
        &mut policy,
        20,
        200,
    );
    assert_eq!(n, 0, "{n} allocations in 200 offset-free DNN + ENMPC steps");
    assert!(policy.filter_stats().accepted >= 200);
}

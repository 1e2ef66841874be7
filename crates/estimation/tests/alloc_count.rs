//! After construction, the filters' predict and update (fused, gated or delayed) perform zero heap
//! allocations (counting global allocator, this thread's allocations only), on the
//! paper's 5-DOF ROV plant.
#![allow(unsafe_code)] // a global allocator must implement an unsafe trait

use control_core::{Error as CoreError, MeasurementModel, Rk4};
use nalgebra::{SMatrix, SVector, Vector5};
use rov_model::{OceanCurrent, Rov5Dof, VehiclePlant};
use state_estimation::{Ekf, FilterSettings, Prior, Ukf};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: ptr was allocated by System with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Surge, sway, heave velocity (a DVL) and depth; finite-difference Jacobian (the default).
struct DvlDepth;
impl MeasurementModel<10, 4> for DvlDepth {
    fn measure(&self, x: &SVector<f64, 10>) -> Result<SVector<f64, 4>, CoreError> {
        Ok(SVector::<f64, 4>::new(x[5], x[6], x[7], x[2]))
    }
    fn noise(&self) -> SMatrix<f64, 4, 4> {
        SMatrix::from_diagonal(&SVector::<f64, 4>::new(1e-4, 1e-4, 1e-4, 4e-4))
    }
}

#[test]
fn predict_and_update_do_not_allocate() {
    let plant = VehiclePlant::<_, 5, 10>::new(Rov5Dof::paper(), OceanCurrent::None).unwrap();
    let model = Rk4::new(plant, 0.1, 2).unwrap();
    let x0 = SVector::<f64, 10>::from([-1.0, 7.0, 0.0, 0.0, 0.1, 0.3, 0.05, 0.02, 0.0, 0.01]);
    let p0 = SMatrix::<f64, 10, 10>::identity() * 0.01;
    let q = SMatrix::<f64, 10, 10>::identity() * 1e-6;
    let tau = Vector5::new(200.0, 50.0, -30.0, 0.0, 10.0);
    // Readings near the prediction (fused) and with depth 100 m off (gated).
    let near = SVector::<f64, 4>::new(0.002, -0.001, 0.001, 0.01);
    let off = SVector::<f64, 4>::new(0.0, 0.0, 0.0, 100.0);
    let mut ekf = Ekf::from_prior(
        model.clone(),
        Prior::new(x0, p0),
        q,
        FilterSettings::default(),
    )
    .unwrap()
    .with_delayed_slots(2);
    // The same filter on first-order transitions.
    let mut first = Ekf::from_prior(
        control_core::Rk4FirstOrder::new(model.clone()),
        Prior::new(x0, p0),
        q,
        FilterSettings::default(),
    )
    .unwrap();
    let mut ukf = Ukf::from_prior(model, Prior::new(x0, p0), q, FilterSettings::default()).unwrap();
    let before = allocations();
    for _ in 0..50 {
        ekf.predict(&tau).unwrap();
        let y = DvlDepth.measure(ekf.state()).unwrap() + near;
        assert!(ekf.update(&DvlDepth, &y).unwrap().accepted());
        assert!(!ekf.update(&DvlDepth, &(y + off)).unwrap().accepted());
        // A delayed reading: snapshot now, fused after the next prediction.
        let snap = ekf.snapshot().unwrap();
        let at_snapshot = DvlDepth.measure(ekf.state()).unwrap() + near;
        ekf.predict(&tau).unwrap();
        assert!(
            ekf.update_delayed(snap, &DvlDepth, &at_snapshot)
                .unwrap()
                .accepted()
        );
        first.predict(&tau).unwrap();
        let y = DvlDepth.measure(first.state()).unwrap() + near;
        assert!(first.update(&DvlDepth, &y).unwrap().accepted());
        assert!(!first.update(&DvlDepth, &(y + off)).unwrap().accepted());
        ukf.predict(&tau).unwrap();
        let y = DvlDepth.measure(ukf.state()).unwrap() + near;
        assert!(ukf.update(&DvlDepth, &y).unwrap().accepted());
        assert!(!ukf.update(&DvlDepth, &(y + off)).unwrap().accepted());
    }
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "{} allocations in 50 cycles",
        after - before
    );
    assert_eq!((ekf.stats().accepted, ekf.stats().rejected), (100, 50));
    assert_eq!((first.stats().accepted, first.stats().rejected), (50, 50));
    assert_eq!((ukf.stats().accepted, ukf.stats().rejected), (50, 50));
}

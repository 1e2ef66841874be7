//! Whole closed-loop runs: 400 s (800 samples) of the eq. 40 scenario without
//! disturbance, per method, including the plant (RK4, 10 sub-steps per sample), the
//! allocation and the recording (default QP backend); and 300 s of the BlueROV2 Heavy's
//! helix in the current with its two dual loops.
//!
//! Run: `cargo bench --bench closed_loop`

use criterion::{Criterion, criterion_group, criterion_main};
use rov_paper::{DisturbanceKind, Method, RunOptions, Scenario, run};
use std::hint::black_box;

fn bench_closed_loop(c: &mut Criterion) {
    let dnn = rov_paper::dnn::committed_network().unwrap();
    let sc = Scenario::sec42(DisturbanceKind::None);
    let mut group = c.benchmark_group("400 s closed loop");
    group.sample_size(10);
    for m in [
        Method::DnnEnmpc,
        Method::DnnNmpc,
        Method::Enmpc,
        Method::Nmpc,
        Method::LmpcNmpc,
    ] {
        group.bench_function(m.name(), |b| {
            b.iter(|| run(black_box(m), &sc, Some(&dnn), &RunOptions::default()).unwrap())
        });
    }
    // The inner NMPC in real-time iteration (one Gauss-Newton step per solve).
    let mut rti = RunOptions::default();
    rti.settings.inner_mode = mpc_core::SqpMode::RealTimeIteration;
    for m in [Method::DnnEnmpc, Method::DnnNmpc] {
        group.bench_function(format!("{} (inner RTI)", m.name()), |b| {
            b.iter(|| run(black_box(m), &sc, Some(&dnn), &rti).unwrap())
        });
    }
    // The loop alone: the design (terminal-set synthesis) made once and a fresh controller
    // built from it outside the timer for every run, so only the 800 samples are timed.
    // The third: the full SQP with a looser inner step tolerance (1e-5 instead of 1e-7),
    // where more solves end at the converged warm start.
    // The fourth: the full SQP from the plain shifted plan (the default corrects it by the
    // last QP's feedback, `WarmStartFeedback::FullSqp`); the fifth: the real-time iteration
    // started from the corrected plan too (`Always`).
    use mpc_core::{SqpMode, WarmStartFeedback};
    for (name, mode, tolerance, feedback) in [
        (
            "DNN+ENMPC, loop only",
            SqpMode::Full,
            1e-7,
            WarmStartFeedback::FullSqp,
        ),
        (
            "DNN+ENMPC, loop only (inner RTI)",
            SqpMode::RealTimeIteration,
            1e-7,
            WarmStartFeedback::FullSqp,
        ),
        (
            "DNN+ENMPC, loop only (inner tolerance 1e-5)",
            SqpMode::Full,
            1e-5,
            WarmStartFeedback::FullSqp,
        ),
        (
            "DNN+ENMPC, loop only (plain shift)",
            SqpMode::Full,
            1e-7,
            WarmStartFeedback::Off,
        ),
        (
            "DNN+ENMPC, loop only (inner RTI, warm-start feedback)",
            SqpMode::RealTimeIteration,
            1e-7,
            WarmStartFeedback::Always,
        ),
    ] {
        let mut settings = dual_loop::vehicle::DualLoopSettings::paper();
        settings.inner_mode = mode;
        settings.inner_step_tolerance = tolerance;
        settings.inner_warm_start_feedback = feedback;
        let design =
            rov_paper::controllers::design_for(rov_model::Rov5Dof::paper(), settings).unwrap();
        group.bench_function(name, |b| {
            b.iter_batched(
                || {
                    design
                        .enmpc_loop(dual_loop::vehicle::Outer::dnn(dnn.clone()))
                        .unwrap()
                },
                |mut policy| {
                    rov_paper::experiment::simulate(
                        &sc,
                        sc.samples,
                        &mut policy,
                        &mut dual_loop::NoDisturbance,
                        |_| true,
                    )
                    .unwrap()
                },
                criterion::BatchSize::LargeInput,
            )
        });
    }
    // The offset-free loop (issue #25): the same loop behind the EKF with a horizontal
    // current and a body force (17 states), still water as above, and in the paper's
    // current scenario (eq. 42) beside the paper's loop there.
    let design = rov_paper::controllers::design_for(
        rov_model::Rov5Dof::paper(),
        dual_loop::vehicle::DualLoopSettings::paper(),
    )
    .unwrap();
    let current = Scenario::sec42(DisturbanceKind::OceanCurrent);
    for (name, scenario, offset_free) in [
        ("DNN+ENMPC, loop only, offset-free", &sc, true),
        ("DNN+ENMPC, loop only, eq. 42 current", &current, false),
        (
            "DNN+ENMPC, loop only, eq. 42 current, offset-free",
            &current,
            true,
        ),
    ] {
        let outer = || dual_loop::vehicle::Outer::dnn(dnn.clone());
        if offset_free {
            group.bench_function(name, |b| {
                b.iter_batched(
                    || {
                        design
                            .offset_free::<_, 17>(
                                design.enmpc_loop(outer()).unwrap(),
                                &dual_loop::vehicle::EstimatorSettings::default(),
                            )
                            .unwrap()
                    },
                    |mut policy| {
                        rov_paper::experiment::simulate(
                            scenario,
                            scenario.samples,
                            &mut policy,
                            &mut dual_loop::NoDisturbance,
                            |_| true,
                        )
                        .unwrap()
                    },
                    criterion::BatchSize::LargeInput,
                )
            });
        } else {
            group.bench_function(name, |b| {
                b.iter_batched(
                    || design.enmpc_loop(outer()).unwrap(),
                    |mut policy| {
                        rov_paper::experiment::simulate(
                            scenario,
                            scenario.samples,
                            &mut policy,
                            &mut dual_loop::NoDisturbance,
                            |_| true,
                        )
                        .unwrap()
                    },
                    criterion::BatchSize::LargeInput,
                )
            });
        }
    }
    group.finish();
}

/// The second vehicle: 300 s of the BlueROV2 Heavy's helix in the current (600 samples,
/// 6 DOF, eight thrusters), the two dual loops of `examples/bluerov2_heavy.rs`.
fn bench_bluerov2(c: &mut Criterion) {
    use rov_paper::bluerov2::{HeavyMethod, committed_network, design, mission, run};
    let design = design().unwrap();
    let dnn = committed_network().unwrap();
    let m = mission(design.vehicle(), true, 600).unwrap();
    let mut group = c.benchmark_group("BlueROV2 Heavy 300 s closed loop");
    group.sample_size(10);
    for method in [HeavyMethod::LmpcEnmpc, HeavyMethod::DnnEnmpc] {
        group.bench_function(method.name(), |b| {
            b.iter(|| run(&design, black_box(method), &m, Some(&dnn)).unwrap())
        });
    }
    group.finish();
}

// Criterion's HTML plots need a system font, which the build avoids (rov-paper's plotters
// uses a shipped font): statistics only.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_closed_loop, bench_bluerov2
}
criterion_main!(benches);

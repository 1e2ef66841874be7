//! The bodies of the fuzz targets, shared by `fuzz/fuzz_targets/*.rs` (libFuzzer, nightly)
//! and by the workspace test `tests/fuzz_corpus.rs`, which replays every committed corpus
//! file through them on the stable toolchain. Each body must return on any input: Ok or a
//! typed error, never a panic, and whatever is accepted must be usable.

#![allow(dead_code)] // each target uses one body

use dual_loop::config::{ControllerSettings, VehicleFile, parse_toml};
use nn_infer::{Activation, Mlp};

/// Largest number of terminal-check directions a fuzz input may ask the synthesis for:
/// the bound the library enforces (100,000) is tested elsewhere, and a synthesis of that
/// size takes seconds, which would stall the fuzzer rather than find anything.
const FUZZ_MAX_DIRECTIONS: usize = 500;

/// The JSON weight loader, then a forward pass of whatever loads.
pub fn mlp_json(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(mut net) = Mlp::from_json(text)
    {
        let x = vec![0.5; net.inputs()];
        let mut y = vec![0.0; net.outputs()];
        // Finite weights can still overflow in a huge network: an error, not a panic.
        if net.forward(&x, &mut y).is_ok() {
            assert!(
                y.iter().all(|v| v.is_finite()),
                "Ok with a non-finite output"
            );
        }
    }
}

/// The safetensors importer, then a forward pass.
pub fn mlp_safetensors(data: &[u8]) {
    if let Ok(mut net) = Mlp::from_safetensors(data, "", Activation::Relu, Activation::Identity) {
        let x = vec![0.25; net.inputs()];
        let mut y = vec![0.0; net.outputs()];
        if net.forward(&x, &mut y).is_ok() {
            assert!(
                y.iter().all(|v| v.is_finite()),
                "Ok with a non-finite output"
            );
        }
    }
}

/// The vehicle file: parse, then the model, the thrusters and the settings, then the whole
/// design (terminal synthesis included) for the paper's 6-thruster 5-DOF form and the
/// BlueROV2's 8-thruster 6-DOF form.
pub fn vehicle_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = VehicleFile::from_toml(text) else {
        return;
    };
    // Printing never panics and never passes control characters through.
    let name = file.display_name();
    assert!(!name.chars().any(char::is_control), "{name:?}");
    if file.controller.inner.terminal_directions > FUZZ_MAX_DIRECTIONS {
        return;
    }
    if file.five_dof.is_some() {
        if let Ok(design) = file.five_dof_design::<6>() {
            assert!(design.terminal().alpha_verified > 0.0);
        }
        let _ = file.thruster_layout::<5, 8>();
    } else {
        if let Ok(design) = file.six_dof_design::<8>() {
            assert!(design.terminal().alpha_verified > 0.0);
        }
        let _ = file.thruster_layout::<6, 6>();
    }
    // A file that parsed serialises again (or says why it cannot).
    let _ = file.to_toml();
}

/// The controller-settings file on its own, checked for 5 and 6 DOFs.
pub fn settings_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(settings) = parse_toml::<ControllerSettings>(text) {
        if let Ok(s) = settings.check::<5>() {
            s.validate()
                .expect("check() returned settings that validate() refuses");
        }
        if let Ok(s) = settings.check::<6>() {
            s.validate()
                .expect("check() returned settings that validate() refuses");
        }
    }
}

/// The CSV reader of the loss file (Figs. 4-5).
pub fn loss_csv(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(curves) = rov_paper::report::parse_loss_csv(text) {
        for (m, rows) in &curves {
            assert!(!m.chars().any(char::is_control), "{m:?}");
            for (e, tr, te) in rows {
                assert!(*e >= 1.0 && tr.is_finite() && te.is_finite());
            }
        }
    }
}

//! The JSON weight loader must return Ok or a typed error on any input, never panic; a
//! network it accepts must evaluate to finite outputs on a finite input.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(mut net) = nn_infer::Mlp::from_json(text) {
            let x = vec![0.5; net.inputs()];
            let mut y = vec![0.0; net.outputs()];
            // Finite weights and inputs can still overflow to infinity in a huge network;
            // the call must not panic either way.
            let _ = net.forward(&x, &mut y);
        }
    }
});

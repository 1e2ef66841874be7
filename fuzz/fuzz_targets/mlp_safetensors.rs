//! The safetensors importer must return Ok or a typed error on any bytes, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use nn_infer::{Activation, Mlp};

fuzz_target!(|data: &[u8]| {
    if let Ok(mut net) = Mlp::from_safetensors(data, "", Activation::Relu, Activation::Identity) {
        let x = vec![0.25; net.inputs()];
        let mut y = vec![0.0; net.outputs()];
        let _ = net.forward(&x, &mut y);
    }
});

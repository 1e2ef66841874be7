//! Replays every committed fuzz corpus file (`fuzz/corpus/<target>/`) through the fuzz
//! targets' bodies (`fuzz/harness.rs`) on the stable toolchain, so that CI checks the
//! seeds, the large-integer inputs among them and every crash ever minimised into the
//! corpus, even where libFuzzer (nightly) is not available.

#[path = "../fuzz/harness.rs"]
mod harness;

use std::path::Path;

fn replay(target: &str, body: fn(&[u8])) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut n = 0;
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let data = std::fs::read(&path).unwrap();
        // A panic here names the corpus file that caused it.
        let result = std::panic::catch_unwind(|| body(&data));
        assert!(result.is_ok(), "{target}: {} panicked", path.display());
        n += 1;
    }
    n
}

#[test]
fn every_corpus_file_returns_without_panicking() {
    for (target, body, at_least) in [
        ("mlp_json", harness::mlp_json as fn(&[u8]), 8),
        ("mlp_safetensors", harness::mlp_safetensors, 2),
        ("vehicle_toml", harness::vehicle_toml, 8),
        ("settings_toml", harness::settings_toml, 5),
        ("loss_csv", harness::loss_csv, 3),
    ] {
        let n = replay(target, body);
        assert!(n >= at_least, "{target}: only {n} corpus files");
    }
}

#[test]
fn the_large_integer_seeds_are_refused_with_typed_errors() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    for f in [
        "inputs_2pow60.json",
        "inputs_1e12.json",
        "inputs_1e12_float.json",
        "inputs_u64max.json",
        "outputs_2pow62.json",
    ] {
        let text = std::fs::read_to_string(corpus.join("mlp_json").join(f)).unwrap();
        assert!(nn_infer::Mlp::from_json(&text).is_err(), "{f}");
    }
    for f in ["huge_horizon.toml", "huge_directions.toml"] {
        let text = std::fs::read_to_string(corpus.join("vehicle_toml").join(f)).unwrap();
        let e = dual_loop::config::VehicleFile::from_toml(&text)
            .map_err(dual_loop::Error::from)
            .and_then(|v| v.five_dof_design::<6>().map(|_| ()))
            .unwrap_err();
        assert!(e.to_string().contains("at most"), "{f}: {e}");
    }
    let text = std::fs::read_to_string(corpus.join("loss_csv/huge_epoch.csv")).unwrap();
    let e = rov_paper::report::parse_loss_csv(&text).unwrap_err();
    assert!(e.to_string().contains("line 2"), "{e}");
    let text = std::fs::read_to_string(corpus.join("loss_csv/nan_loss.csv")).unwrap();
    let e = rov_paper::report::parse_loss_csv(&text).unwrap_err();
    assert!(
        e.to_string().contains("line 5") && e.to_string().contains("finite"),
        "{e}"
    );
    let text = std::fs::read_to_string(corpus.join("loss_csv/small.csv")).unwrap();
    let curves = rov_paper::report::parse_loss_csv(&text).unwrap();
    assert_eq!(curves.len(), 2);
    assert_eq!(curves[1].0, "30");
    assert_eq!(curves[1].1[1], (2.0, 0.2, 0.1));
}

#[test]
fn denormal_normalisation_scales_and_overflowing_weights_are_errors() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/mlp_json");
    let text = std::fs::read_to_string(corpus.join("scale_denormal.json")).unwrap();
    let e = nn_infer::Mlp::from_json(&text).unwrap_err();
    assert!(e.to_string().contains("scale"), "{e}");
    // Finite 1e300 weights load, but the output overflows: an error, not NaN as Ok.
    let text = std::fs::read_to_string(corpus.join("weights_1e300.json")).unwrap();
    let mut net = nn_infer::Mlp::from_json(&text).unwrap();
    let mut y = vec![0.0; net.outputs()];
    assert!(net.forward(&[1e10, 1e10], &mut y).is_err());
}

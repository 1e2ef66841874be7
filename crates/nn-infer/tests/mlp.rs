//! Inference and weight files.

use nn_infer::{Activation, Affine, Bounds, Dense, Error, Mlp};
use safetensors::{Dtype, tensor::TensorView};
use std::collections::HashMap;

fn hand_net() -> Mlp {
    // 2 -> 3 (relu) -> 2 (identity)
    let l1 = Dense::from_rows(
        2,
        vec![1.0, -1.0, 0.5, 2.0, -3.0, 0.25],
        vec![0.1, -0.2, 0.3],
        Activation::Relu,
    )
    .unwrap();
    let l2 = Dense::from_rows(
        3,
        vec![1.0, 2.0, 3.0, -1.0, 0.0, 0.5],
        vec![0.0, 1.0],
        Activation::Identity,
    )
    .unwrap();
    Mlp::new(vec![l1, l2]).unwrap()
}

#[test]
fn hand_built_network_matches_a_hand_computation() {
    let mut net = hand_net();
    let x = [0.4, -0.6];
    // Layer 1: z = [0.4 + 0.6 + 0.1, 0.2 - 1.2 - 0.2, -1.2 - 0.15 + 0.3] = [1.1, -1.2, -1.05] -> relu [1.1, 0, 0].
    // Layer 2: [1.1, -1.1 + 1.0] = [1.1, -0.1].
    let mut y = [0.0; 2];
    net.forward(&x, &mut y).unwrap();
    assert!(
        (y[0] - 1.1).abs() < 1e-15 && (y[1] + 0.1).abs() < 1e-15,
        "{y:?}"
    );
    // Normalisation and clipping.
    let mut net = hand_net()
        .with_input_normalization(Affine {
            offset: vec![0.4, 0.0],
            scale: vec![1.0, 1.0],
        })
        .unwrap()
        .with_output_normalization(Affine {
            offset: vec![10.0, 0.0],
            scale: vec![2.0, 1.0],
        })
        .unwrap()
        .with_output_clip(Bounds {
            lower: vec![-100.0, -0.05],
            upper: vec![100.0, 0.05],
        })
        .unwrap();
    // Normalised input [0, -0.6]: z1 = [0.6 + 0.1, -1.2 + 1.8 - 0.2, ... ] computed by the raw net.
    let mut raw = hand_net();
    let mut yr = [0.0; 2];
    raw.forward(&[0.0, -0.6], &mut yr).unwrap();
    net.forward(&x, &mut y).unwrap();
    assert_eq!(y[0], yr[0] * 2.0 + 10.0);
    assert_eq!(y[1], (yr[1]).clamp(-0.05, 0.05));
}

#[test]
fn activations() {
    assert_eq!(Activation::Relu.apply(-2.0), 0.0);
    assert_eq!(Activation::Relu.apply(2.0), 2.0);
    assert!((Activation::Tanh.apply(0.5) - 0.5f64.tanh()).abs() < 1e-16);
    assert!((Activation::Sigmoid.apply(0.0) - 0.5).abs() < 1e-16);
    assert_eq!(Activation::Identity.apply(-3.0), -3.0);
}

#[test]
fn construction_and_call_errors() {
    assert!(matches!(
        Dense::from_rows(2, vec![1.0; 3], vec![0.0; 2], Activation::Relu),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        Dense::from_rows(2, vec![1.0; 4], vec![0.0; 1], Activation::Relu),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        Dense::from_rows(
            2,
            vec![1.0, f64::NAN, 0.0, 0.0],
            vec![0.0; 2],
            Activation::Relu
        ),
        Err(Error::NonFinite { index: 1, .. })
    ));
    let a = Dense::from_rows(2, vec![0.0; 6], vec![0.0; 3], Activation::Relu).unwrap();
    let b = Dense::from_rows(4, vec![0.0; 4], vec![0.0; 1], Activation::Identity).unwrap();
    let e = Mlp::new(vec![a, b]).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Shape {
                expected: 3,
                got: 4,
                ..
            }
        ),
        "{e}"
    );
    assert!(Mlp::new(vec![]).is_err());
    let mut net = hand_net();
    let mut y = [0.0; 2];
    assert!(matches!(
        net.forward(&[1.0], &mut y),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        net.forward(&[1.0, 2.0], &mut [0.0; 3]),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        net.forward(&[f64::NAN, 0.0], &mut y),
        Err(Error::NonFinite { .. })
    ));
    assert!(
        hand_net()
            .with_input_normalization(Affine {
                offset: vec![0.0; 2],
                scale: vec![1.0, 0.0]
            })
            .is_err()
    );
    assert!(
        hand_net()
            .with_output_clip(Bounds {
                lower: vec![1.0, 0.0],
                upper: vec![0.0, 1.0]
            })
            .is_err()
    );
}

#[test]
fn json_round_trips_every_bit() {
    let mut net = Mlp::random(
        &[20, 30, 30, 30, 30, 5],
        Activation::Relu,
        Activation::Identity,
        3,
    )
    .unwrap()
    .with_input_normalization(Affine {
        offset: vec![0.1; 20],
        scale: vec![0.7; 20],
    })
    .unwrap();
    let mut back = Mlp::from_json(&net.to_json()).unwrap();
    assert!(back == net, "the JSON round trip changed the network");
    let x: Vec<f64> = (0..20).map(|i| (i as f64 * 0.37).sin()).collect();
    let (mut y1, mut y2) = ([0.0; 5], [0.0; 5]);
    net.forward(&x, &mut y1).unwrap();
    back.forward(&x, &mut y2).unwrap();
    assert_eq!(y1, y2);
}

#[test]
fn malformed_json_is_a_typed_error() {
    let good = hand_net().to_json();
    let cases = [
        ("{", "EOF"),
        (&good.replace("rov-control-mlp", "something-else"), "format"),
        (&good.replace("\"version\": 1", "\"version\": 7"), "version"),
        (&good.replace("\"relu\"", "\"swish\""), "unknown variant"),
        (
            &good.replacen("\"inputs\": 2", "\"inputs\": 5", 1),
            "layer 0",
        ),
    ];
    for (text, needle) in cases {
        let e = Mlp::from_json(text).unwrap_err();
        assert!(e.to_string().contains(needle), "{needle:?} not in {e}");
    }
    // NaN cannot be written in JSON; a huge literal overflows to infinity -> rejected.
    let inf = good.replacen("0.1", "1e999", 1);
    assert!(Mlp::from_json(&inf).is_err());
    // Declared sizes that would overflow or allocate terabytes are refused before any
    // allocation (2^60 x 3 overflows usize; 10^12 x 3 is 24 TB of weights).
    for huge in ["1152921504606846976", "1000000000000"] {
        let text = good.replacen("\"inputs\": 2", &format!("\"inputs\": {huge}"), 1);
        let e = Mlp::from_json(&text).unwrap_err();
        assert!(
            matches!(
                e,
                nn_infer::Error::Invalid { .. } | nn_infer::Error::Shape { .. }
            ),
            "{e}"
        );
    }
    assert!(matches!(
        Mlp::random(
            &[1 << 40, 1 << 40],
            Activation::Relu,
            Activation::Identity,
            1
        ),
        Err(nn_infer::Error::Invalid { .. })
    ));
    assert!(Mlp::random(&[usize::MAX, 2], Activation::Relu, Activation::Identity, 1).is_err());
}

fn state_dict(layers: &[(Vec<f64>, Vec<usize>, Vec<f64>)], dtype: Dtype) -> Vec<u8> {
    let mut bytes: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::new();
    let enc = |v: &[f64]| -> Vec<u8> {
        match dtype {
            Dtype::F32 => v.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect(),
            Dtype::F64 => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Dtype::I32 => v.iter().flat_map(|x| (*x as i32).to_le_bytes()).collect(),
            _ => unreachable!(),
        }
    };
    for (i, (w, shape, b)) in layers.iter().enumerate() {
        bytes.push((format!("{}.weight", 2 * i), enc(w), shape.clone()));
        bytes.push((format!("{}.bias", 2 * i), enc(b), vec![b.len()]));
    }
    let mut views = HashMap::new();
    for (name, data, shape) in &bytes {
        views.insert(
            name.clone(),
            TensorView::new(dtype, shape.clone(), data).unwrap(),
        );
    }
    safetensors::serialize(views, None).unwrap()
}

#[test]
fn safetensors_written_by_the_safetensors_crate_round_trip() {
    let mut net = Mlp::random(
        &[20, 30, 30, 30, 30, 5],
        Activation::Relu,
        Activation::Identity,
        11,
    )
    .unwrap();
    let layers: Vec<(Vec<f64>, Vec<usize>, Vec<f64>)> = net
        .layers()
        .iter()
        .map(|l| {
            (
                l.weights().to_vec(),
                vec![l.outputs(), l.inputs()],
                l.bias().to_vec(),
            )
        })
        .collect();
    for dtype in [Dtype::F64, Dtype::F32] {
        let bytes = state_dict(&layers, dtype);
        let mut imported =
            Mlp::from_safetensors(&bytes, "", Activation::Relu, Activation::Identity).unwrap();
        assert_eq!(imported.layers().len(), 5);
        let x: Vec<f64> = (0..20).map(|i| 0.05 * i as f64 - 0.4).collect();
        let (mut a, mut b) = ([0.0; 5], [0.0; 5]);
        net.forward(&x, &mut a).unwrap();
        imported.forward(&x, &mut b).unwrap();
        let tol = if dtype == Dtype::F64 { 0.0 } else { 1e-5 };
        for i in 0..5 {
            assert!((a[i] - b[i]).abs() <= tol, "{dtype:?}: {a:?} vs {b:?}");
        }
    }
    // Our own export reads back identically.
    let bytes = net.to_safetensors().unwrap();
    let back = Mlp::from_safetensors(&bytes, "", Activation::Relu, Activation::Identity).unwrap();
    assert!(
        back.layers() == net.layers(),
        "the safetensors round trip changed the layers"
    );
}

#[test]
fn malformed_safetensors_are_typed_errors() {
    let layers = vec![
        (vec![0.1; 6], vec![3, 2], vec![0.0; 3]),
        (vec![0.2; 3], vec![1, 3], vec![0.5]),
    ];
    let good = state_dict(&layers, Dtype::F64);
    assert!(Mlp::from_safetensors(&good, "", Activation::Relu, Activation::Identity).is_ok());
    // Truncated bytes.
    for cut in [0, 4, 9, good.len() / 2, good.len() - 1] {
        let e = Mlp::from_safetensors(&good[..cut], "", Activation::Relu, Activation::Identity)
            .unwrap_err();
        assert!(matches!(e, Error::Format(_)), "cut at {cut}: {e}");
    }
    // Wrong shapes: the second layer expects 4 inputs.
    let bad = state_dict(
        &[
            (vec![0.1; 6], vec![3, 2], vec![0.0; 3]),
            (vec![0.2; 4], vec![1, 4], vec![0.5]),
        ],
        Dtype::F64,
    );
    let e = Mlp::from_safetensors(&bad, "", Activation::Relu, Activation::Identity).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Shape {
                expected: 3,
                got: 4,
                ..
            }
        ),
        "{e}"
    );
    // Bias length disagreeing with the weight rows.
    let bad = state_dict(&[(vec![0.1; 6], vec![3, 2], vec![0.0; 2])], Dtype::F64);
    assert!(matches!(
        Mlp::from_safetensors(&bad, "", Activation::Relu, Activation::Identity),
        Err(Error::Shape { .. })
    ));
    // NaN weights.
    let bad = state_dict(
        &[(
            vec![0.1, f64::NAN, 0.0, 0.0, 0.0, 0.0],
            vec![3, 2],
            vec![0.0; 3],
        )],
        Dtype::F64,
    );
    let e = Mlp::from_safetensors(&bad, "", Activation::Relu, Activation::Identity).unwrap_err();
    assert!(matches!(e, Error::NonFinite { index: 1, .. }), "{e}");
    assert!(e.to_string().contains("0.weight"), "{e}");
    // Wrong dtype.
    let bad = state_dict(&layers, Dtype::I32);
    let e = Mlp::from_safetensors(&bad, "", Activation::Relu, Activation::Identity).unwrap_err();
    assert!(matches!(e, Error::WrongDtype { .. }), "{e}");
    // Missing tensors: a bias without its weight, or no layers at all under the prefix.
    let mut views = HashMap::new();
    let data = vec![0u8; 8 * 3];
    views.insert(
        "0.bias".to_string(),
        TensorView::new(Dtype::F64, vec![3], &data).unwrap(),
    );
    let only_bias = safetensors::serialize(views, None).unwrap();
    assert_eq!(
        Mlp::from_safetensors(&only_bias, "", Activation::Relu, Activation::Identity).unwrap_err(),
        Error::MissingTensor("0.weight".into())
    );
    assert!(matches!(
        Mlp::from_safetensors(&good, "net.", Activation::Relu, Activation::Identity),
        Err(Error::MissingTensor(_))
    ));
    // A non-numeric index.
    let mut views = HashMap::new();
    views.insert(
        "fc.weight".to_string(),
        TensorView::new(Dtype::F64, vec![3], &data).unwrap(),
    );
    let named = safetensors::serialize(views, None).unwrap();
    assert!(matches!(
        Mlp::from_safetensors(&named, "", Activation::Relu, Activation::Identity),
        Err(Error::Format(_))
    ));
}

#[test]
fn an_overflowing_network_is_an_error_not_an_output() {
    // Finite but huge weights: the output overflows to infinity.
    let layer =
        nn_infer::Dense::from_rows(2, vec![1e300, 1e300], vec![0.0], Activation::Identity).unwrap();
    let mut mlp = Mlp::new(vec![layer]).unwrap();
    let mut y = [0.0];
    assert!(matches!(
        mlp.forward(&[1e10, 1e10], &mut y),
        Err(nn_infer::Error::NonFinite { .. })
    ));
    // ... also behind an output clip, which would otherwise turn +inf into its bound.
    let mut clipped = mlp
        .clone()
        .with_output_clip(nn_infer::Bounds {
            lower: vec![-1.0],
            upper: vec![1.0],
        })
        .unwrap();
    assert!(clipped.forward(&[1e10, 1e10], &mut y).is_err());
    // A normal input still works.
    mlp.forward(&[1e-310, 0.0], &mut y).unwrap();
    assert!(y[0].is_finite());
}

#[test]
fn save_json_is_atomic_and_round_trips() {
    let dir = std::env::temp_dir().join(format!("nn-infer-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("net.json");
    let mlp = nn_infer::Mlp::random(
        &[3, 4, 2],
        nn_infer::Activation::Relu,
        nn_infer::Activation::Identity,
        9,
    )
    .unwrap();
    mlp.save_json(&path).unwrap();
    assert_eq!(
        nn_infer::Mlp::load_json(&path).unwrap().to_json(),
        mlp.to_json()
    );
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["net.json"], "no temporary file left");
    // A folder that does not exist: an error naming the path, nothing written.
    let missing = dir.join("no/such/dir/net.json");
    let err = mlp.save_json(&missing).unwrap_err();
    assert!(err.to_string().contains("no/such/dir"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[cfg(unix)]
#[test]
fn weight_paths_that_would_block_or_never_end_are_refused() {
    use nn_infer::{Activation, Mlp};
    // /dev/zero never ends; a FIFO without a writer blocks on open: both refused from the
    // path's type before anything is read.
    for load in [
        |p: &std::path::Path| Mlp::load_json(p).map(|_| ()),
        |p: &std::path::Path| {
            Mlp::load_safetensors(p, "", Activation::Relu, Activation::Identity).map(|_| ())
        },
    ] {
        let e = load(std::path::Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file (a character device)"), "{e}");
        let dir = std::env::temp_dir().join(format!("nn-infer-fifo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("w.json");
        let _ = std::fs::remove_file(&fifo);
        if std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .is_ok_and(|s| s.success())
        {
            let e = load(&fifo).unwrap_err().to_string();
            assert!(e.contains("a FIFO"), "{e}");
        }
        let e = load(&dir).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

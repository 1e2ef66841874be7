//! Weight files: the crate's own JSON format and PyTorch safetensors.

use crate::{Activation, Affine, Bounds, Dense, Error, Mlp};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Format tag written into every JSON weight file.
pub const JSON_FORMAT: &str = "rov-control-mlp";
/// Current JSON format version.
pub const JSON_VERSION: u32 = 1;

/// The largest weight file read (2 GiB): above one layer of [`crate::MAX_LAYER_WEIGHTS`] in
/// F64 safetensors; a larger path, or one that is not a regular file (a FIFO, a device), is
/// refused before it is read.
pub const MAX_WEIGHT_FILE_BYTES: u64 = 1 << 31;

/// One layer in the JSON format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerFile {
    /// Number of inputs.
    pub inputs: usize,
    /// Number of outputs.
    pub outputs: usize,
    /// "identity", "relu", "tanh" or "sigmoid".
    pub activation: Activation,
    /// Weights as `outputs` rows of `inputs` values (PyTorch's [out, in] layout).
    pub weights: Vec<Vec<f64>>,
    /// Bias, `outputs` values.
    pub bias: Vec<f64>,
}

/// The JSON weight format (`format = "rov-control-mlp"`, `version = 1`):
///
/// ```json
/// { "format": "rov-control-mlp", "version": 1,
///   "layers": [ { "inputs": 20, "outputs": 30, "activation": "relu",
///                 "weights": [[...30 rows of 20...]], "bias": [...30...] }, ... ],
///   "input_normalization": { "offset": [...], "scale": [...] },   // optional
///   "output_normalization": { "offset": [...], "scale": [...] },  // optional
///   "output_clip": { "lower": [...], "upper": [...] } }           // optional
/// ```
/// Inputs are mapped z = (x - offset) / scale before the first layer; outputs
/// y = z * scale + offset after the last, then clipped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpFile {
    /// Always [`JSON_FORMAT`].
    pub format: String,
    /// Always [`JSON_VERSION`].
    pub version: u32,
    /// The layers, input first.
    pub layers: Vec<LayerFile>,
    /// Optional input normalisation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_normalization: Option<Affine>,
    /// Optional output map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_normalization: Option<Affine>,
    /// Optional output clip.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_clip: Option<Bounds>,
}

impl MlpFile {
    /// The file form of a network.
    pub fn from_mlp(mlp: &Mlp) -> Self {
        Self {
            format: JSON_FORMAT.to_string(),
            version: JSON_VERSION,
            layers: mlp
                .layers()
                .iter()
                .map(|l| LayerFile {
                    inputs: l.inputs(),
                    outputs: l.outputs(),
                    activation: l.activation(),
                    weights: l.weights().chunks(l.inputs()).map(|r| r.to_vec()).collect(),
                    bias: l.bias().to_vec(),
                })
                .collect(),
            input_normalization: mlp.input_normalization().cloned(),
            output_normalization: mlp.output_normalization().cloned(),
            output_clip: mlp.output_clip().cloned(),
        }
    }

    /// Builds and validates the network.
    ///
    /// # Errors
    /// A wrong format tag or version, ragged weight rows, any shape or finiteness error.
    pub fn into_mlp(self) -> Result<Mlp, Error> {
        if self.format != JSON_FORMAT {
            return Err(Error::Format(format!(
                "format is {:?}, expected {JSON_FORMAT:?}",
                self.format
            )));
        }
        if self.version != JSON_VERSION {
            return Err(Error::Format(format!(
                "version {} is not supported (expected {JSON_VERSION})",
                self.version
            )));
        }
        let mut layers = Vec::with_capacity(self.layers.len());
        for (i, l) in self.layers.into_iter().enumerate() {
            if l.weights.len() != l.outputs {
                return Err(Error::Shape {
                    what: format!("layer {i} weight rows (= outputs)"),
                    expected: l.outputs,
                    got: l.weights.len(),
                });
            }
            // Sizes are checked against the data actually present before any allocation
            // that a declared size would drive.
            crate::mlp::check_layer_size(l.inputs, l.outputs).map_err(|e| in_layer(i, e))?;
            if let Some((r, row)) = l
                .weights
                .iter()
                .enumerate()
                .find(|(_, row)| row.len() != l.inputs)
            {
                return Err(Error::Shape {
                    what: format!("layer {i} weight row {r} (= inputs)"),
                    expected: l.inputs,
                    got: row.len(),
                });
            }
            let mut w = Vec::with_capacity(l.weights.iter().map(Vec::len).sum());
            for row in &l.weights {
                w.extend_from_slice(row);
            }
            layers.push(
                Dense::checked(l.inputs, l.outputs, w, l.bias, l.activation)
                    .map_err(|e| in_layer(i, e))?,
            );
        }
        let mut mlp = Mlp::new(layers)?;
        if let Some(n) = self.input_normalization {
            mlp = mlp.with_input_normalization(n)?;
        }
        if let Some(n) = self.output_normalization {
            mlp = mlp.with_output_normalization(n)?;
        }
        if let Some(b) = self.output_clip {
            mlp = mlp.with_output_clip(b)?;
        }
        Ok(mlp)
    }
}

fn in_layer(i: usize, e: Error) -> Error {
    match e {
        Error::Shape {
            what,
            expected,
            got,
        } => Error::Shape {
            what: format!("layer {i}: {what}"),
            expected,
            got,
        },
        Error::NonFinite { what, index, value } => Error::NonFinite {
            what: format!("layer {i}: {what}"),
            index,
            value,
        },
        other => other,
    }
}

impl Mlp {
    /// Parses the JSON weight format ([`MlpFile`]).
    ///
    /// # Errors
    /// [`Error::Format`] for invalid JSON or unknown fields; validation errors as
    /// [`MlpFile::into_mlp`].
    pub fn from_json(text: &str) -> Result<Self, Error> {
        let file: MlpFile = serde_json::from_str(text).map_err(|e| Error::Format(e.to_string()))?;
        file.into_mlp()
    }

    /// Writes the JSON weight format (floats round-trip exactly).
    ///
    /// ```
    /// use nn_infer::{Activation, Mlp};
    /// let mut mlp = Mlp::random(&[3, 5, 2], Activation::Tanh, Activation::Identity, 11)?;
    /// let mut back = Mlp::from_json(&mlp.to_json())?;
    /// let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    /// mlp.forward(&[0.3, -1.2, 2.5], &mut a)?;
    /// back.forward(&[0.3, -1.2, 2.5], &mut b)?;
    /// assert_eq!(a, b); // to the bit
    /// assert!(matches!(Mlp::from_json("{\"layers\": 3}"), Err(nn_infer::Error::Format(_))));
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&MlpFile::from_mlp(self))
            .unwrap_or_else(|e| unreachable!("serialising plain numbers cannot fail: {e}"))
    }

    /// Reads a JSON weight file.
    ///
    /// # Errors
    /// [`Error::Format`] when the file cannot be read (also for a path that is not a regular
    /// file, or a file over [`MAX_WEIGHT_FILE_BYTES`]), then as [`Mlp::from_json`].
    pub fn load_json(path: impl AsRef<Path>) -> Result<Self, Error> {
        let p = path.as_ref();
        let text = control_core::files::read_text_bounded(p, MAX_WEIGHT_FILE_BYTES)
            .map_err(|e| Error::Format(e.to_string()))?;
        Self::from_json(&text)
    }

    /// Writes a JSON weight file atomically: to a temporary file beside it, then renamed
    /// over it, so that a crash or a full disk never leaves a truncated weight file in
    /// place of the previous one.
    ///
    /// # Errors
    /// [`Error::Format`] when the file cannot be written (the temporary file is removed).
    pub fn save_json(&self, path: impl AsRef<Path>) -> Result<(), Error> {
        let p = path.as_ref();
        let fail = |e: std::io::Error| Error::Format(format!("{}: {e}", p.display()));
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = p.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
        let result = std::fs::write(&tmp, self.to_json())
            .and_then(|()| std::fs::rename(&tmp, p))
            .map_err(fail);
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }

    /// Imports a network saved from PyTorch with
    /// `safetensors.torch.save_file(model.state_dict(), path)` where `model` is an
    /// `nn.Sequential` of `nn.Linear` layers and activations.
    ///
    /// Expected tensors: `{prefix}{i}.weight` with shape [out, in] and `{prefix}{i}.bias`
    /// with shape `[out]`, where i is the module index inside the `Sequential` (activations
    /// have no parameters, so for `Sequential(Linear, ReLU, Linear, ReLU, Linear)` the
    /// indices are 0, 2, 4). Layers are ordered by index; each layer's `in` must equal the
    /// previous layer's `out`. Element type F32 or F64 (converted to f64). Safetensors
    /// does not store activations: every layer but the last gets `hidden`, the last
    /// `output`.
    ///
    /// # Errors
    /// [`Error::Format`] for truncated or invalid files, [`Error::MissingTensor`],
    /// [`Error::WrongDtype`], [`Error::Shape`], [`Error::NonFinite`].
    ///
    /// # Example
    /// A round trip through the format PyTorch writes (`Sequential(Linear, ReLU, Linear)`
    /// names its layers `0.` and `2.`); a file from `safetensors.torch.save_file` loads the
    /// same way. The network then serves as the outer policy of `dual_loop` (`Outer::dnn`).
    /// ```
    /// use nn_infer::{Activation, Mlp};
    /// let net = Mlp::random(&[20, 30, 5], Activation::Relu, Activation::Identity, 3)?;
    /// let bytes = net.to_safetensors()?;              // e.g. std::fs::read("outer.safetensors")?
    /// let mut loaded = Mlp::from_safetensors(&bytes, "", Activation::Relu, Activation::Identity)?;
    /// let (mut a, mut b) = ([0.0; 5], [0.0; 5]);
    /// loaded.forward(&[0.1; 20], &mut a)?;
    /// net.clone().forward(&[0.1; 20], &mut b)?;
    /// assert_eq!(a, b);
    /// assert_eq!((loaded.inputs(), loaded.outputs()), (20, 5));
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn from_safetensors(
        bytes: &[u8],
        prefix: &str,
        hidden: Activation,
        output: Activation,
    ) -> Result<Self, Error> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| Error::Format(format!("safetensors: {e}")))?;
        let mut indices: Vec<usize> = Vec::new();
        for name in st.names() {
            let Some(rest) = name.strip_prefix(prefix) else {
                continue;
            };
            let Some(idx) = rest
                .strip_suffix(".weight")
                .or_else(|| rest.strip_suffix(".bias"))
            else {
                continue;
            };
            let i: usize = idx.parse().map_err(|_| {
                Error::Format(format!(
                    "tensor {name:?}: expected {prefix}<index>.weight / .bias with an integer index"
                ))
            })?;
            if !indices.contains(&i) {
                indices.push(i);
            }
        }
        indices.sort_unstable();
        if indices.is_empty() {
            return Err(Error::MissingTensor(format!("{prefix}0.weight")));
        }
        let mut layers = Vec::with_capacity(indices.len());
        for (pos, &i) in indices.iter().enumerate() {
            let wname = format!("{prefix}{i}.weight");
            let bname = format!("{prefix}{i}.bias");
            let w = st
                .tensor(&wname)
                .map_err(|_| Error::MissingTensor(wname.clone()))?;
            let b = st
                .tensor(&bname)
                .map_err(|_| Error::MissingTensor(bname.clone()))?;
            if w.shape().len() != 2 {
                return Err(Error::Shape {
                    what: format!("rank of {wname} ([out, in])"),
                    expected: 2,
                    got: w.shape().len(),
                });
            }
            if b.shape().len() != 1 {
                return Err(Error::Shape {
                    what: format!("rank of {bname} ([out])"),
                    expected: 1,
                    got: b.shape().len(),
                });
            }
            let (out, inp) = (w.shape()[0], w.shape()[1]);
            if b.shape()[0] != out {
                return Err(Error::Shape {
                    what: format!("length of {bname} (= rows of {wname})"),
                    expected: out,
                    got: b.shape()[0],
                });
            }
            let wv = to_f64(&wname, &w)?;
            let bv = to_f64(&bname, &b)?;
            let act = if pos + 1 == indices.len() {
                output
            } else {
                hidden
            };
            let layer = Dense::checked(inp, out, wv, bv, act).map_err(|e| match e {
                Error::NonFinite { index, value, .. } => Error::NonFinite {
                    what: format!("tensor {wname} or {bname}"),
                    index,
                    value,
                },
                other => other,
            })?;
            layers.push(layer);
        }
        Mlp::new(layers).map_err(|e| match e {
            Error::Shape {
                what,
                expected,
                got,
            } => Error::Shape {
                what: format!("safetensors layer chain: {what}"),
                expected,
                got,
            },
            other => other,
        })
    }

    /// Reads a safetensors file from disk; see [`Mlp::from_safetensors`].
    ///
    /// # Errors
    /// [`Error::Format`] when the file cannot be read (also for a path that is not a regular
    /// file, or a file over [`MAX_WEIGHT_FILE_BYTES`]), then as [`Mlp::from_safetensors`].
    ///
    /// ```
    /// use nn_infer::{Activation, Mlp};
    /// let net = Mlp::random(&[4, 6, 2], Activation::Relu, Activation::Identity, 1)?;
    /// let path = std::env::temp_dir().join(format!("outer-doc-{}.safetensors", std::process::id()));
    /// std::fs::write(&path, net.to_safetensors()?).map_err(|e| nn_infer::Error::Format(e.to_string()))?;
    /// // A file from PyTorch's Sequential(Linear, ReLU, Linear): ReLU between, identity last.
    /// let loaded = Mlp::load_safetensors(&path, "", Activation::Relu, Activation::Identity)?;
    /// assert_eq!(loaded.num_parameters(), net.num_parameters());
    /// assert!(Mlp::load_safetensors("/no/such/file", "", Activation::Relu, Activation::Identity).is_err());
    /// # std::fs::remove_file(&path).ok();
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn load_safetensors(
        path: impl AsRef<Path>,
        prefix: &str,
        hidden: Activation,
        output: Activation,
    ) -> Result<Self, Error> {
        let p = path.as_ref();
        let bytes = control_core::files::read_bounded(p, MAX_WEIGHT_FILE_BYTES)
            .map_err(|e| Error::Format(e.to_string()))?;
        Self::from_safetensors(&bytes, prefix, hidden, output)
    }

    /// Exports the layers as safetensors (F64) with PyTorch's `Sequential` naming: layer l
    /// becomes `{2 l}.weight` / `{2 l}.bias` (an activation module between Linear layers).
    /// Normalisation and clipping are not part of a `state_dict` and are not written.
    ///
    /// # Errors
    /// [`Error::Format`] if the serialiser fails.
    pub fn to_safetensors(&self) -> Result<Vec<u8>, Error> {
        let mut data: Vec<(String, Vec<u8>, Vec<usize>)> = Vec::new();
        for (l, layer) in self.layers().iter().enumerate() {
            let w: Vec<u8> = layer
                .weights()
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            let b: Vec<u8> = layer.bias().iter().flat_map(|v| v.to_le_bytes()).collect();
            data.push((
                format!("{}.weight", 2 * l),
                w,
                vec![layer.outputs(), layer.inputs()],
            ));
            data.push((format!("{}.bias", 2 * l), b, vec![layer.outputs()]));
        }
        let mut views = HashMap::new();
        for (name, bytes, shape) in &data {
            let view = TensorView::new(Dtype::F64, shape.clone(), bytes)
                .map_err(|e| Error::Format(e.to_string()))?;
            views.insert(name.clone(), view);
        }
        safetensors::serialize(views, None).map_err(|e| Error::Format(e.to_string()))
    }
}

fn to_f64(name: &str, t: &TensorView<'_>) -> Result<Vec<f64>, Error> {
    let data = t.data();
    let v: Vec<f64> = match t.dtype() {
        Dtype::F64 => data
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect(),
        Dtype::F32 => data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap_or([0; 4])) as f64)
            .collect(),
        other => {
            return Err(Error::WrongDtype {
                name: name.to_string(),
                dtype: format!("{other:?}"),
            });
        }
    };
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("tensor {name}"),
            index,
            value: v[index],
        });
    }
    Ok(v)
}

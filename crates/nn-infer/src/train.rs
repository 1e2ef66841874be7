//! Training: mean-squared error, backpropagation, Adam, mini-batches, seeded shuffling,
//! a validation split and early stopping (feature `train`).

use crate::rng::SplitMix64;
use crate::{Affine, Error, Mlp};

/// A data set of `n` samples: inputs row-major (n x inputs), targets row-major (n x outputs).
///
/// ```
/// use nn_infer::train::Dataset;
/// let data = Dataset::new(vec![0.0, 1.0, 2.0, 3.0], vec![10.0, 20.0], 2, 1)?; // 2 samples
/// assert_eq!(data.len(), 2);
/// assert_eq!(&data.inputs[2..4], &[2.0, 3.0]);                   // sample 1's features
/// # Ok::<(), nn_infer::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Inputs, one row per sample.
    pub inputs: Vec<f64>,
    /// Targets, one row per sample.
    pub targets: Vec<f64>,
    /// Input width.
    pub input_dim: usize,
    /// Target width.
    pub target_dim: usize,
}

impl Dataset {
    /// A data set from flat row-major buffers.
    ///
    /// # Errors
    /// Zero widths, buffers that are not whole rows or disagree on the sample count,
    /// non-finite values.
    ///
    /// ```
    /// use nn_infer::train::Dataset;
    /// // Three samples of 2 inputs -> 1 target.
    /// let data = Dataset::new(vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0], vec![1.0, 5.0, 9.0], 2, 1)?;
    /// assert_eq!(data.len(), 3);
    /// assert!(Dataset::new(vec![0.0; 5], vec![0.0; 3], 2, 1).is_err()); // 5 is not whole rows of 2
    /// assert!(Dataset::new(vec![f64::NAN, 0.0], vec![0.0], 2, 1).is_err());
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn new(
        inputs: Vec<f64>,
        targets: Vec<f64>,
        input_dim: usize,
        target_dim: usize,
    ) -> Result<Self, Error> {
        if input_dim == 0 || target_dim == 0 {
            return Err(Error::Shape {
                what: "data widths".into(),
                expected: 1,
                got: 0,
            });
        }
        if !inputs.len().is_multiple_of(input_dim)
            || !targets.len().is_multiple_of(target_dim)
            || inputs.len() / input_dim != targets.len() / target_dim
        {
            return Err(Error::Shape {
                what: "samples (input rows = target rows)".into(),
                expected: inputs.len() / input_dim,
                got: targets.len() / target_dim,
            });
        }
        crate::error::check_finite("training inputs", &inputs)?;
        crate::error::check_finite("training targets", &targets)?;
        Ok(Self {
            inputs,
            targets,
            input_dim,
            target_dim,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.inputs.len() / self.input_dim
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }

    fn input(&self, i: usize) -> &[f64] {
        &self.inputs[i * self.input_dim..(i + 1) * self.input_dim]
    }

    fn target(&self, i: usize) -> &[f64] {
        &self.targets[i * self.target_dim..(i + 1) * self.target_dim]
    }

    /// Per-column mean and standard deviation (std floored at 1e-12 relative, so constant
    /// columns map to 0 instead of dividing by 0).
    pub fn statistics(values: &[f64], dim: usize) -> Affine {
        let n = (values.len() / dim).max(1) as f64;
        let mut mean = vec![0.0; dim];
        for row in values.chunks(dim) {
            for (m, v) in mean.iter_mut().zip(row) {
                *m += v / n;
            }
        }
        let mut var = vec![0.0; dim];
        for row in values.chunks(dim) {
            for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
                *s += (v - m) * (v - m) / n;
            }
        }
        let scale = var
            .iter()
            .zip(&mean)
            .map(|(v, m)| v.sqrt().max(1e-12 * (1.0 + m.abs())))
            .collect();
        Affine {
            offset: mean,
            scale,
        }
    }
}

/// Settings of [`train`]. `Default` follows the paper (Adam, learning rate 1e-3, MSE).
///
/// ```
/// use nn_infer::train::TrainSettings;
/// // 500 epochs in batches of 32, stopping after 20 epochs without a better validation loss.
/// let settings = TrainSettings { epochs: 500, batch_size: 32, early_stopping: Some(20), ..Default::default() };
/// assert!(settings.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainSettings {
    /// Passes over the training set. Default 100.
    pub epochs: usize,
    /// Mini-batch size. Default 64.
    pub batch_size: usize,
    /// Adam step size. Default 1e-3 (the paper).
    pub learning_rate: f64,
    /// Multiply the learning rate by this after every epoch (1 = constant). Default 1.
    pub lr_decay: f64,
    /// Adam beta1. Default 0.9 (Kingma and Ba's).
    pub beta1: f64,
    /// Adam beta2. Default 0.999 (Kingma and Ba's).
    pub beta2: f64,
    /// Adam epsilon. Default 1e-8 (Kingma and Ba's).
    pub epsilon: f64,
    /// Fraction of samples held out for validation (0 = none). Default 0.2.
    pub validation_fraction: f64,
    /// Stop when the validation loss has not improved for this many epochs (restores the
    /// best weights). None = run all epochs. Default `None`.
    pub early_stopping: Option<usize>,
    /// Fit input and output normalisation (mean / std) to the training split first.
    /// Default true.
    pub normalize: bool,
    /// Seed of the split and of the per-epoch shuffles. Default 1.
    pub seed: u64,
}

impl Default for TrainSettings {
    fn default() -> Self {
        Self {
            epochs: 100,
            batch_size: 64,
            learning_rate: 1e-3,
            lr_decay: 1.0,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            validation_fraction: 0.2,
            early_stopping: None,
            normalize: true,
            seed: 1,
        }
    }
}

impl TrainSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`Error::Invalid`] naming the first bad setting.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |what: &str, reason: &str| {
            Err(Error::Invalid {
                what: what.into(),
                reason: reason.into(),
            })
        };
        if self.epochs == 0 {
            return bad("epochs = 0", "must be at least 1");
        }
        if self.batch_size == 0 {
            return bad("batch_size = 0", "must be at least 1");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(
                &format!("learning_rate = {}", self.learning_rate),
                "must be finite and > 0",
            );
        }
        if !(self.lr_decay.is_finite() && self.lr_decay > 0.0 && self.lr_decay <= 1.0) {
            return bad(
                &format!("lr_decay = {}", self.lr_decay),
                "must lie in (0, 1]",
            );
        }
        for (name, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return bad(&format!("{name} = {b}"), "must lie in [0, 1)");
            }
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad(
                &format!("epsilon = {}", self.epsilon),
                "must be finite and > 0",
            );
        }
        if !(0.0..1.0).contains(&self.validation_fraction) {
            return bad(
                &format!("validation_fraction = {}", self.validation_fraction),
                "must lie in [0, 1)",
            );
        }
        if self.early_stopping == Some(0) {
            return bad("early_stopping = 0", "patience must be at least 1 epoch");
        }
        Ok(())
    }
}

/// What training did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// Mean training loss per epoch (MSE in the normalised output space, averaged over
    /// the epoch's mini-batches).
    pub train_loss: Vec<f64>,
    /// Validation MSE (same space) after each epoch; empty without a validation split.
    pub validation_loss: Vec<f64>,
    /// Epoch with the lowest validation loss (or the last epoch).
    pub best_epoch: usize,
    /// Whether early stopping ended the run.
    pub stopped_early: bool,
    /// Training samples.
    pub train_samples: usize,
    /// Validation samples.
    pub validation_samples: usize,
}

/// Per-layer forward activations, kept for backpropagation.
struct Tape {
    acts: Vec<Vec<f64>>, // acts[0] = (normalised) input, acts[l + 1] = output of layer l
}

impl Tape {
    fn new(mlp: &Mlp) -> Self {
        let mut acts = vec![vec![0.0; mlp.inputs()]];
        for l in mlp.layers() {
            acts.push(vec![0.0; l.outputs()]);
        }
        Self { acts }
    }
}

fn forward_tape(mlp: &Mlp, x: &[f64], tape: &mut Tape) {
    tape.acts[0].copy_from_slice(x);
    for (l, layer) in mlp.layers().iter().enumerate() {
        let (head, tail) = tape.acts.split_at_mut(l + 1);
        let (inp, out) = (&head[l], &mut tail[0]);
        for o in 0..layer.outputs() {
            let row = &layer.weights()[o * layer.inputs()..(o + 1) * layer.inputs()];
            let z: f64 = row.iter().zip(inp).map(|(w, v)| w * v).sum::<f64>() + layer.bias()[o];
            out[o] = layer.activation().apply(z);
        }
    }
}

/// Accumulates d(0.5-free MSE)/d(params) of one sample into `grad` (layout: per layer,
/// weights then bias) and returns the sample's squared error sum.
fn backward(
    mlp: &Mlp,
    tape: &Tape,
    target: &[f64],
    grad: &mut [f64],
    scale: f64,
    delta: &mut Vec<f64>,
    next: &mut Vec<f64>,
) -> f64 {
    let layers = mlp.layers();
    let last = layers.len() - 1;
    let y = &tape.acts[last + 1];
    delta.clear();
    let mut sse = 0.0;
    for (o, (yo, to)) in y.iter().zip(target).enumerate() {
        let e = yo - to;
        sse += e * e;
        delta.push(2.0 * e * scale * layers[last].activation().derivative_from_output(y[o]));
    }
    let mut offsets = Vec::with_capacity(layers.len());
    let mut off = 0;
    for l in layers {
        offsets.push(off);
        off += l.weights().len() + l.bias().len();
    }
    for l in (0..layers.len()).rev() {
        let layer = &layers[l];
        let inp = &tape.acts[l];
        let base = offsets[l];
        let (ni, no) = (layer.inputs(), layer.outputs());
        for o in 0..no {
            let d = delta[o];
            let g = &mut grad[base + o * ni..base + (o + 1) * ni];
            for (gi, xi) in g.iter_mut().zip(inp) {
                *gi += d * xi;
            }
            grad[base + no * ni + o] += d;
        }
        if l > 0 {
            next.clear();
            next.resize(ni, 0.0);
            for o in 0..no {
                let row = &layer.weights()[o * ni..(o + 1) * ni];
                for (n, w) in next.iter_mut().zip(row) {
                    *n += w * delta[o];
                }
            }
            let act = layers[l - 1].activation();
            for (n, a) in next.iter_mut().zip(&tape.acts[l]) {
                *n *= act.derivative_from_output(*a);
            }
            core::mem::swap(delta, next);
        }
    }
    sse
}

/// Mean squared error of the raw network (no normalisation) on samples `x` / `t` (flat,
/// row-major) and its gradient with respect to every parameter (per layer: weights
/// row-major, then bias). Exposed so that backpropagation can be checked against finite
/// differences.
///
/// # Errors
/// [`Error::Shape`] for buffers that are not whole rows of the network's widths.
pub fn loss_and_gradient(mlp: &Mlp, x: &[f64], t: &[f64]) -> Result<(f64, Vec<f64>), Error> {
    let (ni, no) = (mlp.inputs(), mlp.outputs());
    if !x.len().is_multiple_of(ni)
        || !t.len().is_multiple_of(no)
        || x.len() / ni != t.len() / no
        || x.is_empty()
    {
        return Err(Error::Shape {
            what: "samples (input rows = target rows, >= 1)".into(),
            expected: x.len() / ni,
            got: t.len() / no,
        });
    }
    let n = x.len() / ni;
    let mut tape = Tape::new(mlp);
    let mut grad = vec![0.0; mlp.num_parameters()];
    let (mut delta, mut next) = (Vec::new(), Vec::new());
    let scale = 1.0 / (n * no) as f64;
    let mut sse = 0.0;
    for s in 0..n {
        forward_tape(mlp, &x[s * ni..(s + 1) * ni], &mut tape);
        sse += backward(
            mlp,
            &tape,
            &t[s * no..(s + 1) * no],
            &mut grad,
            scale,
            &mut delta,
            &mut next,
        );
    }
    Ok((sse * scale, grad))
}

fn normalized(x: &[f64], norm: &Affine, out: &mut [f64]) {
    for i in 0..x.len() {
        out[i] = (x[i] - norm.offset[i]) / norm.scale[i];
    }
}

/// Trains `mlp` on `data` with mini-batch Adam on the mean squared error.
///
/// With `normalize`, input and output normalisation are fitted to the training split and
/// stored in the network, and the loss is measured on normalised targets (so outputs of
/// different units weigh alike). The split and the shuffles come from `seed`: the same
/// seed, data and settings give bit-for-bit the same weights.
///
/// # Errors
/// Invalid settings, a data set whose widths do not match the network, or too few samples
/// for the split.
///
/// # Example: fit your own data
/// A network 2 -> 16 -> 16 -> 1 learns y = sin(x0) + 0.5 x1 from 400 samples (your own
/// rows go into [`Dataset::new`] the same way: inputs and targets row after row):
/// ```
/// use nn_infer::train::{train, Dataset, TrainSettings};
/// use nn_infer::{Activation, Mlp};
/// let mut rng = control_core::rng::SplitMix64::new(1);
/// let (mut x, mut y) = (Vec::new(), Vec::new());
/// for _ in 0..400 {
///     let (a, b) = (rng.uniform_in(-2.0, 2.0), rng.uniform_in(-1.0, 1.0));
///     x.extend([a, b]);
///     y.push(a.sin() + 0.5 * b);
/// }
/// let data = Dataset::new(x, y, 2, 1)?;
/// let mut net = Mlp::random(&[2, 16, 16, 1], Activation::Tanh, Activation::Identity, 3)?;
/// let settings = TrainSettings { epochs: 300, learning_rate: 1e-2, ..Default::default() };
/// let report = train(&mut net, &data, &settings)?;
/// // The validation split (held out, seeded) is fitted too, to a small error.
/// let last = *report.validation_loss.last().unwrap();
/// assert!(last < 0.05 * report.validation_loss[0], "{last}");
/// let mut out = [0.0];
/// net.forward(&[1.0, 0.0], &mut out)?;
/// assert!((out[0] - 1.0f64.sin()).abs() < 0.1, "{}", out[0]);
/// # Ok::<(), nn_infer::Error>(())
/// ```
pub fn train(
    mlp: &mut Mlp,
    data: &Dataset,
    settings: &TrainSettings,
) -> Result<TrainReport, Error> {
    train_observed(mlp, data, settings, &mut |_| {})
}

/// One finished epoch, as [`train_observed`] reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochProgress {
    /// The epoch just finished (0-based).
    pub epoch: usize,
    /// Epochs the settings allow.
    pub epochs: usize,
    /// Mean training loss of the epoch.
    pub train_loss: f64,
    /// Validation loss after the epoch (NaN without a validation split).
    pub validation_loss: f64,
}

/// [`train`] with `on_epoch` called after every epoch (progress bars, logging, live
/// plots); the result is the same as [`train`]'s.
///
/// # Errors
/// As [`train`].
///
/// ```
/// use nn_infer::train::{Dataset, TrainSettings, train_observed};
/// use nn_infer::{Activation, Mlp};
/// let xs: Vec<f64> = (0..64).map(|i| i as f64 / 32.0 - 1.0).collect();
/// let ys: Vec<f64> = xs.iter().map(|x| 2.0 * x + 1.0).collect();
/// let data = Dataset::new(xs, ys, 1, 1)?;
/// let mut mlp = Mlp::random(&[1, 8, 1], Activation::Tanh, Activation::Identity, 3)?;
/// let settings = TrainSettings { epochs: 20, validation_fraction: 0.0, ..Default::default() };
/// let mut seen = 0;
/// let report = train_observed(&mut mlp, &data, &settings, &mut |p| {
///     seen += 1;
///     assert!(p.train_loss.is_finite() && p.epoch <= p.epochs);
/// })?;
/// assert_eq!(seen, report.train_loss.len());
/// # Ok::<(), nn_infer::Error>(())
/// ```
pub fn train_observed(
    mlp: &mut Mlp,
    data: &Dataset,
    settings: &TrainSettings,
    on_epoch: &mut dyn FnMut(&EpochProgress),
) -> Result<TrainReport, Error> {
    settings.validate()?;
    if data.input_dim != mlp.inputs() || data.target_dim != mlp.outputs() {
        return Err(Error::Shape {
            what: "data widths (inputs, outputs) vs network".into(),
            expected: mlp.inputs() * 1000 + mlp.outputs(),
            got: data.input_dim * 1000 + data.target_dim,
        });
    }
    let n = data.len();
    let n_val = (n as f64 * settings.validation_fraction).floor() as usize;
    if n == 0 || n - n_val == 0 {
        return Err(Error::Invalid {
            what: format!("data set of {n} samples"),
            reason: "no samples left to train on".into(),
        });
    }
    let mut rng = SplitMix64::new(settings.seed);
    let mut order: Vec<usize> = (0..n).collect();
    rng.shuffle(&mut order);
    let (val_idx, train_idx) = order.split_at(n_val);
    let mut train_idx = train_idx.to_vec();
    let (ni, no) = (data.input_dim, data.target_dim);

    let (in_norm, out_norm) = if settings.normalize {
        let xs: Vec<f64> = train_idx
            .iter()
            .flat_map(|&i| data.input(i).iter().copied())
            .collect();
        let ts: Vec<f64> = train_idx
            .iter()
            .flat_map(|&i| data.target(i).iter().copied())
            .collect();
        (Dataset::statistics(&xs, ni), Dataset::statistics(&ts, no))
    } else {
        (Affine::identity(ni), Affine::identity(no))
    };
    // Pre-normalise once.
    let mut xn = vec![0.0; n * ni];
    let mut tn = vec![0.0; n * no];
    for i in 0..n {
        normalized(data.input(i), &in_norm, &mut xn[i * ni..(i + 1) * ni]);
        normalized(data.target(i), &out_norm, &mut tn[i * no..(i + 1) * no]);
    }

    let p = mlp.num_parameters();
    let (mut m, mut v) = (vec![0.0; p], vec![0.0; p]);
    let mut grad = vec![0.0; p];
    let mut tape = Tape::new(mlp);
    let (mut delta, mut next) = (Vec::new(), Vec::new());
    let mut step = 0i32;
    let mut lr = settings.learning_rate;
    let mut report = TrainReport {
        train_loss: Vec::with_capacity(settings.epochs),
        validation_loss: Vec::new(),
        best_epoch: 0,
        stopped_early: false,
        train_samples: train_idx.len(),
        validation_samples: n_val,
    };
    let mut best: Option<(f64, Vec<crate::Dense>)> = None;
    let mut since_best = 0;

    let val_loss = |mlp: &Mlp, tape: &mut Tape| -> f64 {
        let mut sse = 0.0;
        for &i in val_idx {
            forward_tape(mlp, &xn[i * ni..(i + 1) * ni], tape);
            let y = &tape.acts[tape.acts.len() - 1];
            sse += y
                .iter()
                .zip(&tn[i * no..(i + 1) * no])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
        }
        sse / (val_idx.len().max(1) * no) as f64
    };

    for epoch in 0..settings.epochs {
        rng.shuffle(&mut train_idx);
        let mut epoch_loss = 0.0;
        let mut batches = 0;
        for batch in train_idx.chunks(settings.batch_size) {
            grad.iter_mut().for_each(|g| *g = 0.0);
            let scale = 1.0 / (batch.len() * no) as f64;
            let mut sse = 0.0;
            for &i in batch {
                forward_tape(mlp, &xn[i * ni..(i + 1) * ni], &mut tape);
                sse += backward(
                    mlp,
                    &tape,
                    &tn[i * no..(i + 1) * no],
                    &mut grad,
                    scale,
                    &mut delta,
                    &mut next,
                );
            }
            epoch_loss += sse * scale;
            batches += 1;
            // Adam.
            step += 1;
            let bc1 = 1.0 - settings.beta1.powi(step);
            let bc2 = 1.0 - settings.beta2.powi(step);
            let mut k = 0;
            for layer in mlp.layers_mut() {
                let (w, b) = layer.params_mut();
                for param in w.iter_mut().chain(b.iter_mut()) {
                    let g = grad[k];
                    m[k] = settings.beta1 * m[k] + (1.0 - settings.beta1) * g;
                    v[k] = settings.beta2 * v[k] + (1.0 - settings.beta2) * g * g;
                    let mh = m[k] / bc1;
                    let vh = v[k] / bc2;
                    *param -= lr * mh / (vh.sqrt() + settings.epsilon);
                    k += 1;
                }
            }
        }
        report.train_loss.push(epoch_loss / batches.max(1) as f64);
        lr *= settings.lr_decay;
        if n_val > 0 {
            let vl = val_loss(mlp, &mut tape);
            report.validation_loss.push(vl);
            if best.as_ref().is_none_or(|(b, _)| vl < *b) {
                best = Some((vl, mlp.layers().to_vec()));
                report.best_epoch = epoch;
                since_best = 0;
            } else {
                since_best += 1;
            }
            if let Some(patience) = settings.early_stopping
                && since_best >= patience
            {
                report.stopped_early = true;
                break;
            }
        } else {
            report.best_epoch = epoch;
        }
        on_epoch(&EpochProgress {
            epoch,
            epochs: settings.epochs,
            train_loss: report.train_loss.last().copied().unwrap_or(f64::NAN),
            validation_loss: if n_val > 0 {
                report.validation_loss.last().copied().unwrap_or(f64::NAN)
            } else {
                f64::NAN
            },
        });
        if !report.train_loss.last().is_some_and(|l| l.is_finite()) {
            return Err(Error::Invalid {
                what: format!("training loss at epoch {epoch}"),
                reason: "diverged to a non-finite value; lower the learning rate".into(),
            });
        }
    }
    if settings.early_stopping.is_some()
        && let Some((_, layers)) = best
    {
        for (dst, src) in mlp.layers_mut().iter_mut().zip(layers) {
            *dst = src;
        }
    }
    for layer in mlp.layers_mut() {
        layer.refresh();
    }
    mlp.set_normalizations(
        settings.normalize.then_some(in_norm),
        settings.normalize.then_some(out_norm),
    );
    Ok(report)
}

//! Dense layers, activations and the multilayer perceptron.

use crate::error::{Error, check_finite};
use alloc::format;
use alloc::string::ToString;
use alloc::vec;
use alloc::vec::Vec;

/// Element-wise activation of a layer.
///
/// ```
/// use nn_infer::Activation;
/// let xs = [-1.0, 0.0, 2.0];
/// let relu: Vec<f64> = xs.iter().map(|x| Activation::Relu.apply(*x)).collect();
/// assert_eq!(relu, vec![0.0, 0.0, 2.0]);
/// assert_eq!(Activation::default(), Activation::Identity);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "lowercase"))]
pub enum Activation {
    /// y = x (output layers).
    #[default]
    Identity,
    /// y = max(x, 0) (the paper's hidden layers).
    Relu,
    /// y = tanh(x).
    Tanh,
    /// y = 1 / (1 + exp(-x)).
    Sigmoid,
}

impl Activation {
    /// Applies the activation to one value.
    ///
    /// ```
    /// use nn_infer::Activation;
    /// assert_eq!(Activation::Relu.apply(-2.0), 0.0);
    /// assert_eq!(Activation::Identity.apply(-2.0), -2.0);
    /// assert!((Activation::Sigmoid.apply(0.0) - 0.5).abs() < 1e-15);
    /// ```
    #[inline]
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Self::Identity => x,
            Self::Relu => {
                if x > 0.0 {
                    x
                } else {
                    0.0
                }
            }
            Self::Tanh => libm::tanh(x),
            Self::Sigmoid => 1.0 / (1.0 + libm::exp(-x)),
        }
    }

    /// Derivative dy/dx expressed through the output y = apply(x) (all four allow it).
    ///
    /// ```
    /// use nn_infer::Activation;
    /// // tanh' = 1 - tanh^2, checked against a central difference.
    /// let (x, h) = (0.3, 1e-6);
    /// let fd = (Activation::Tanh.apply(x + h) - Activation::Tanh.apply(x - h)) / (2.0 * h);
    /// let y = Activation::Tanh.apply(x);
    /// assert!((Activation::Tanh.derivative_from_output(y) - fd).abs() < 1e-9);
    /// ```
    #[inline]
    pub fn derivative_from_output(self, y: f64) -> f64 {
        match self {
            Self::Identity => 1.0,
            Self::Relu => {
                if y > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Self::Tanh => 1.0 - y * y,
            Self::Sigmoid => y * (1.0 - y),
        }
    }
}

/// Largest number of weights one layer may have (2^28, 2 GiB of f64): a bound checked
/// before anything is allocated, so a corrupt or hostile size (a weight file saying
/// `"inputs": 1152921504606846976`) is an error instead of a capacity overflow or an
/// attempt to allocate terabytes.
pub const MAX_LAYER_WEIGHTS: usize = 1 << 28;

/// Checks inputs x outputs against [`MAX_LAYER_WEIGHTS`] without overflowing.
pub(crate) fn check_layer_size(inputs: usize, outputs: usize) -> Result<(), Error> {
    match inputs.checked_mul(outputs) {
        Some(n) if n <= MAX_LAYER_WEIGHTS => Ok(()),
        _ => Err(Error::Invalid {
            what: alloc::format!("layer size {outputs} x {inputs}"),
            reason: alloc::format!("more than MAX_LAYER_WEIGHTS = {MAX_LAYER_WEIGHTS} weights"),
        }),
    }
}

/// A fully connected layer y = act(W x + b), W given and reported row-major as
/// `[outputs][inputs]` (PyTorch's `nn.Linear.weight` layout).
///
/// Internally a transposed copy `[inputs][outputs]` drives the forward pass: accumulating
/// y += W[:, i] x_i over contiguous outputs has no reduction chain and vectorises.
///
/// ```
/// use nn_infer::{Activation, Dense, Mlp};
/// // y = relu(2 x - 1) + 0.5 from two hand-made layers.
/// let hidden = Dense::from_rows(1, vec![2.0], vec![-1.0], Activation::Relu)?;
/// let out = Dense::from_rows(1, vec![1.0], vec![0.5], Activation::Identity)?;
/// let mut mlp = Mlp::new(vec![hidden, out])?;
/// let mut y = [0.0];
/// mlp.forward(&[2.0], &mut y)?;
/// assert_eq!(y[0], 3.5);
/// # Ok::<(), nn_infer::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Dense {
    inputs: usize,
    outputs: usize,
    weights: Vec<f64>,
    weights_t: Vec<f64>,
    bias: Vec<f64>,
    activation: Activation,
}

impl PartialEq for Dense {
    fn eq(&self, other: &Self) -> bool {
        // The transposed copy is derived data.
        self.inputs == other.inputs
            && self.outputs == other.outputs
            && self.weights == other.weights
            && self.bias == other.bias
            && self.activation == other.activation
    }
}

fn transpose(w: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut t = vec![0.0; w.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = w[r * cols + c];
        }
    }
    t
}

impl Dense {
    /// A layer of `inputs` inputs and `bias.len()` outputs from row-major weights
    /// (`outputs * inputs` values, row o holding output o's weights) and a bias.
    ///
    /// # Errors
    /// [`Error::Shape`] for mismatched sizes or a zero dimension, [`Error::NonFinite`].
    ///
    /// ```
    /// use nn_infer::{Activation, Dense};
    /// // 2 inputs -> 3 outputs: y = relu(W x + b), W = [[1, 2], [3, 4], [5, 6]].
    /// let layer = Dense::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.0, 0.0, -20.0], Activation::Relu)?;
    /// assert_eq!((layer.inputs(), layer.outputs()), (2, 3));
    /// assert!(Dense::from_rows(2, vec![1.0; 5], vec![0.0; 3], Activation::Relu).is_err()); // 5 != 3 x 2
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn from_rows(
        inputs: usize,
        weights: Vec<f64>,
        bias: Vec<f64>,
        activation: Activation,
    ) -> Result<Self, Error> {
        let outputs = bias.len();
        Self::checked(inputs, outputs, weights, bias, activation)
    }

    /// A layer from row-major weights (`outputs * inputs` values) and a bias (five
    /// positional arguments; [`Dense::from_rows`] takes the output count from the bias).
    ///
    /// # Errors
    /// As [`Dense::from_rows`], and a bias whose length is not `outputs`.
    #[deprecated(
        since = "0.1.0",
        note = "use `Dense::from_rows(inputs, weights, bias, activation)`"
    )]
    pub fn new(
        inputs: usize,
        outputs: usize,
        weights: Vec<f64>,
        bias: Vec<f64>,
        activation: Activation,
    ) -> Result<Self, Error> {
        Self::checked(inputs, outputs, weights, bias, activation)
    }

    pub(crate) fn checked(
        inputs: usize,
        outputs: usize,
        weights: Vec<f64>,
        bias: Vec<f64>,
        activation: Activation,
    ) -> Result<Self, Error> {
        if inputs == 0 || outputs == 0 {
            return Err(Error::Shape {
                what: "layer dimensions (inputs, outputs) must be >= 1".to_string(),
                expected: 1,
                got: 0,
            });
        }
        check_layer_size(inputs, outputs)?;
        if weights.len() != inputs * outputs {
            return Err(Error::Shape {
                what: format!("layer weights ({outputs} x {inputs} values)"),
                expected: inputs * outputs,
                got: weights.len(),
            });
        }
        if bias.len() != outputs {
            return Err(Error::Shape {
                what: "layer bias (one per output)".to_string(),
                expected: outputs,
                got: bias.len(),
            });
        }
        check_finite("layer weights", &weights)?;
        check_finite("layer bias", &bias)?;
        let weights_t = transpose(&weights, outputs, inputs);
        Ok(Self {
            inputs,
            outputs,
            weights,
            weights_t,
            bias,
            activation,
        })
    }

    /// Number of inputs.
    ///
    /// ```
    /// # use nn_infer::{Activation, Dense};
    /// # // 2 inputs -> 3 outputs, row-major weights [outputs][inputs]
    /// # let layer = Dense::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.1, 0.2, 0.3], Activation::Relu)?;
    /// assert_eq!(layer.inputs(), 2);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Number of outputs.
    ///
    /// ```
    /// # use nn_infer::{Activation, Dense};
    /// # // 2 inputs -> 3 outputs, row-major weights [outputs][inputs]
    /// # let layer = Dense::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.1, 0.2, 0.3], Activation::Relu)?;
    /// assert_eq!(layer.outputs(), 3);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// Row-major weights `[outputs][inputs]`.
    ///
    /// ```
    /// # use nn_infer::{Activation, Dense};
    /// # // 2 inputs -> 3 outputs, row-major weights [outputs][inputs]
    /// # let layer = Dense::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.1, 0.2, 0.3], Activation::Relu)?;
    /// assert_eq!(layer.weights()[1 * 2 + 0], 3.0);        // row 1 (output 1), column 0
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Bias.
    ///
    /// ```
    /// # use nn_infer::{Activation, Dense};
    /// # // 2 inputs -> 3 outputs, row-major weights [outputs][inputs]
    /// # let layer = Dense::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.1, 0.2, 0.3], Activation::Relu)?;
    /// assert_eq!(layer.bias(), &[0.1, 0.2, 0.3]);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn bias(&self) -> &[f64] {
        &self.bias
    }

    /// Activation.
    ///
    /// ```
    /// # use nn_infer::{Activation, Dense};
    /// # // 2 inputs -> 3 outputs, row-major weights [outputs][inputs]
    /// # let layer = Dense::from_rows(2, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.1, 0.2, 0.3], Activation::Relu)?;
    /// assert_eq!(layer.activation(), Activation::Relu);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn activation(&self) -> Activation {
        self.activation
    }

    #[cfg_attr(not(feature = "train"), allow(dead_code))] // used by training
    pub(crate) fn params_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.weights, &mut self.bias)
    }

    /// Rebuilds the transposed copy after `params_mut` changed the weights.
    #[cfg_attr(not(feature = "train"), allow(dead_code))] // used by training
    pub(crate) fn refresh(&mut self) {
        self.weights_t = transpose(&self.weights, self.outputs, self.inputs);
    }

    /// y = act(W x + b) into `y` (no allocation); `x` has `inputs`, `y` `outputs` entries.
    ///
    /// Uses the kernel chosen by [`Simd::detect`] (see [`gemv`]).
    #[inline]
    pub(crate) fn forward_into(&self, x: &[f64], y: &mut [f64], simd: Simd) {
        let out = self.outputs;
        let y = &mut y[..out];
        match simd {
            #[cfg(all(feature = "std", target_arch = "x86_64"))]
            Simd::Avx2Fma => {
                #[allow(unsafe_code)]
                // SAFETY: `Simd::Avx2Fma` is only ever chosen after
                // `is_x86_feature_detected!("avx2")` and `("fma")` returned true (see
                // `Simd::detect`), so the CPU executes the instructions this enables.
                unsafe {
                    gemv_avx2_fma(&self.weights_t, &self.bias, x, out, y)
                }
            }
            Simd::Portable => gemv::<false>(&self.weights_t, &self.bias, x, out, y),
        }
        if self.activation != Activation::Identity {
            for yo in y.iter_mut() {
                *yo = self.activation.apply(*yo);
            }
        }
    }
}

/// Which forward kernel a network uses, chosen once when it is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Simd {
    /// Plain Rust; the compiler vectorises for the build target (SSE2 on x86-64).
    Portable,
    /// The same kernel compiled for AVX2 + FMA, selected at run time.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    Avx2Fma,
}

impl Simd {
    pub(crate) fn detect() -> Self {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        {
            if control_core::avx2_fma() {
                return Self::Avx2Fma;
            }
        }
        Self::Portable
    }
}

/// `y[0..B] = b[o0..o0+B] + sum_i W_t[i][o0..o0+B] x_i`, two inputs per step into separate
/// accumulators so that consecutive multiply-adds do not wait on each other. With `FUSED`
/// the multiply-adds are `mul_add` (one rounding; only used where FMA is in hardware).
#[inline(always)]
fn gemv_block<const B: usize, const FUSED: bool>(
    wt: &[f64],
    bias: &[f64],
    x: &[f64],
    out: usize,
    o0: usize,
    y: &mut [f64],
) {
    #[inline(always)]
    fn madd<const FUSED: bool>(w: f64, x: f64, acc: f64) -> f64 {
        #[cfg(feature = "std")]
        if FUSED {
            return w.mul_add(x, acc);
        }
        acc + w * x
    }
    let mut even = [0.0f64; B];
    let mut odd = [0.0f64; B];
    even.copy_from_slice(&bias[o0..o0 + B]);
    let pairs = x.len() / 2;
    for p in 0..pairs {
        let (i0, i1) = (2 * p, 2 * p + 1);
        let (x0, x1) = (x[i0], x[i1]);
        let (b0, b1) = (i0 * out + o0, i1 * out + o0);
        let w0: &[f64; B] = wt[b0..b0 + B].try_into().unwrap_or(&[0.0; B]);
        let w1: &[f64; B] = wt[b1..b1 + B].try_into().unwrap_or(&[0.0; B]);
        for j in 0..B {
            even[j] = madd::<FUSED>(w0[j], x0, even[j]);
            odd[j] = madd::<FUSED>(w1[j], x1, odd[j]);
        }
    }
    if x.len() % 2 == 1 {
        let i = x.len() - 1;
        let b = i * out + o0;
        let w: &[f64; B] = wt[b..b + B].try_into().unwrap_or(&[0.0; B]);
        for j in 0..B {
            even[j] = madd::<FUSED>(w[j], x[i], even[j]);
        }
    }
    for j in 0..B {
        y[j] = even[j] + odd[j];
    }
}

/// Register-blocked GEMV on the transposed weights: blocks of 8, then 4, then 1 outputs
/// stay in local accumulators while the inputs stream past; each block's weights for one
/// input are contiguous, so the inner loop becomes vector loads and multiply-adds.
#[inline(always)]
fn gemv<const FUSED: bool>(wt: &[f64], bias: &[f64], x: &[f64], out: usize, y: &mut [f64]) {
    let mut o0 = 0;
    while o0 + 8 <= out {
        gemv_block::<8, FUSED>(wt, bias, x, out, o0, &mut y[o0..o0 + 8]);
        o0 += 8;
    }
    while o0 + 4 <= out {
        gemv_block::<4, FUSED>(wt, bias, x, out, o0, &mut y[o0..o0 + 4]);
        o0 += 4;
    }
    while o0 < out {
        gemv_block::<1, FUSED>(wt, bias, x, out, o0, &mut y[o0..o0 + 1]);
        o0 += 1;
    }
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[target_feature(enable = "avx2,fma")]
fn gemv_avx2_fma(wt: &[f64], bias: &[f64], x: &[f64], out: usize, y: &mut [f64]) {
    gemv::<true>(wt, bias, x, out, y);
}

/// Smallest normalisation scale accepted (see [`Affine`]).
pub const MIN_SCALE: f64 = 1e-100;
/// Largest normalisation scale accepted (see [`Affine`]).
pub const MAX_SCALE: f64 = 1e100;

/// An affine map per component, z = (x - offset) / scale (for inputs) or
/// y = z * scale + offset (for outputs).
///
/// ```
/// use nn_infer::Affine;
/// // Inputs of mean 10 and spread 5 mapped to zero mean and unit spread: z = (x - 10) / 5.
/// let norm = Affine { offset: vec![10.0], scale: vec![5.0] };
/// assert_eq!((15.0 - norm.offset[0]) / norm.scale[0], 1.0);
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
pub struct Affine {
    /// Offsets (e.g. the training data's means).
    pub offset: Vec<f64>,
    /// Scales, all > 0 (e.g. standard deviations).
    pub scale: Vec<f64>,
}

impl Affine {
    /// Identity map of dimension n.
    ///
    /// ```
    /// use nn_infer::Affine;
    /// let id = Affine::identity(3);
    /// assert_eq!((id.offset, id.scale), (vec![0.0; 3], vec![1.0; 3]));
    /// ```
    pub fn identity(n: usize) -> Self {
        Self {
            offset: vec![0.0; n],
            scale: vec![1.0; n],
        }
    }

    fn validate(&self, what: &str, n: usize) -> Result<(), Error> {
        if self.offset.len() != n || self.scale.len() != n {
            return Err(Error::Shape {
                what: format!("{what} (offset and scale per component)"),
                expected: n,
                got: if self.offset.len() != n {
                    self.offset.len()
                } else {
                    self.scale.len()
                },
            });
        }
        check_finite(what, &self.offset)?;
        check_finite(what, &self.scale)?;
        if let Some(i) = self.scale.iter().position(|s| *s <= 0.0) {
            return Err(Error::Invalid {
                what: format!("{what} scale[{i}] = {}", self.scale[i]),
                reason: "scales must be > 0".to_string(),
            });
        }
        // A scale of 1e-320 (subnormal) divides a feature into infinity, one of 1e300
        // multiplies an output into it: such files are broken, not extreme.
        if let Some(i) = self
            .scale
            .iter()
            .position(|s| !(MIN_SCALE..=MAX_SCALE).contains(s))
        {
            return Err(Error::Invalid {
                what: format!("{what} scale[{i}] = {:e}", self.scale[i]),
                reason: "scales must lie in [1e-100, 1e100]".to_string(),
            });
        }
        Ok(())
    }
}

/// Per-output bounds lower <= y <= upper applied after the output map.
///
/// ```
/// use nn_infer::{Activation, Bounds, Mlp};
/// let net = Mlp::random(&[2, 4, 2], Activation::Relu, Activation::Identity, 1)?;
/// // Clip the outputs to |y0| <= 0.1, 0 <= y1 <= 1.
/// let mut net = net.with_output_clip(Bounds { lower: vec![-0.1, 0.0], upper: vec![0.1, 1.0] })?;
/// let mut y = [0.0; 2];
/// net.forward(&[100.0, -100.0], &mut y)?;
/// assert!(y[0].abs() <= 0.1 && (0.0..=1.0).contains(&y[1]));
/// # Ok::<(), nn_infer::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
pub struct Bounds {
    /// Lower bounds.
    pub lower: Vec<f64>,
    /// Upper bounds.
    pub upper: Vec<f64>,
}

/// A multilayer perceptron with optional input/output normalisation and output clipping.
///
/// [`Mlp::forward`] writes into buffers allocated when the network is built: a forward
/// pass performs no heap allocation (verified by a counting-allocator test).
///
/// ```
/// use nn_infer::{Activation, Dense, Mlp};
/// // y = relu(2 x - 1) + 0.5
/// let hidden = Dense::from_rows(1, vec![2.0], vec![-1.0], Activation::Relu).unwrap();
/// let out = Dense::from_rows(1, vec![1.0], vec![0.5], Activation::Identity).unwrap();
/// let mut mlp = Mlp::new(vec![hidden, out]).unwrap();
/// let mut y = [0.0];
/// mlp.forward(&[2.0], &mut y).unwrap();
/// assert_eq!(y[0], 3.5);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    layers: Vec<Dense>,
    input_norm: Option<Affine>,
    output_norm: Option<Affine>,
    clip: Option<Bounds>,
    buf_a: Vec<f64>,
    buf_b: Vec<f64>,
    simd: Simd,
}

impl Mlp {
    /// A network from its layers (each layer's inputs = the previous layer's outputs).
    ///
    /// # Errors
    /// [`Error::Shape`] for an empty list or a break in the chain.
    pub fn new(layers: Vec<Dense>) -> Result<Self, Error> {
        if layers.is_empty() {
            return Err(Error::Shape {
                what: "number of layers".to_string(),
                expected: 1,
                got: 0,
            });
        }
        for (i, w) in layers.windows(2).enumerate() {
            if w[1].inputs != w[0].outputs {
                return Err(Error::Shape {
                    what: format!("layer {} inputs (= layer {} outputs)", i + 1, i),
                    expected: w[0].outputs,
                    got: w[1].inputs,
                });
            }
        }
        let width = layers
            .iter()
            .map(|l| l.outputs.max(l.inputs))
            .max()
            .unwrap_or(1);
        Ok(Self {
            layers,
            input_norm: None,
            output_norm: None,
            clip: None,
            buf_a: vec![0.0; width],
            buf_b: vec![0.0; width],
            simd: Simd::detect(),
        })
    }

    /// A fully connected network with the given layer sizes (e.g. [20, 30, 30, 30, 30, 5]),
    /// `hidden` activation on every hidden layer and `output` on the last, initialised like
    /// PyTorch's `nn.Linear` (uniform in +-1/sqrt(fan_in)) from a seed.
    ///
    /// ```
    /// use nn_infer::{Activation, Mlp};
    /// let mut a = Mlp::random(&[4, 8, 2], Activation::Relu, Activation::Identity, 7)?;
    /// let mut b = Mlp::random(&[4, 8, 2], Activation::Relu, Activation::Identity, 7)?;
    /// assert_eq!((a.inputs(), a.outputs()), (4, 2));
    /// let (mut ya, mut yb) = ([0.0; 2], [0.0; 2]);
    /// a.forward(&[0.1, -0.2, 0.3, 0.4], &mut ya)?;
    /// b.forward(&[0.1, -0.2, 0.3, 0.4], &mut yb)?;
    /// assert_eq!(ya, yb); // the same seed, the same weights
    /// assert!(Mlp::random(&[4], Activation::Relu, Activation::Identity, 7).is_err());
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    ///
    /// # Errors
    /// Fewer than two sizes or a zero size.
    pub fn random(
        sizes: &[usize],
        hidden: Activation,
        output: Activation,
        seed: u64,
    ) -> Result<Self, Error> {
        if sizes.len() < 2 {
            return Err(Error::Shape {
                what: "layer sizes (inputs, ..., outputs)".to_string(),
                expected: 2,
                got: sizes.len(),
            });
        }
        for w in sizes.windows(2) {
            check_layer_size(w[0], w[1])?;
        }
        let mut rng = crate::rng::SplitMix64::new(seed);
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        for i in 0..sizes.len() - 1 {
            let (fan_in, fan_out) = (sizes[i], sizes[i + 1]);
            let bound = 1.0 / libm::sqrt(fan_in.max(1) as f64);
            let w = (0..fan_in * fan_out)
                .map(|_| rng.uniform_in(-bound, bound))
                .collect();
            let b = (0..fan_out)
                .map(|_| rng.uniform_in(-bound, bound))
                .collect();
            let act = if i + 2 == sizes.len() { output } else { hidden };
            layers.push(Dense::checked(fan_in, fan_out, w, b, act)?);
        }
        Self::new(layers)
    }

    /// Sets the input normalisation z = (x - offset) / scale.
    ///
    /// # Errors
    /// Wrong length, non-finite values or a scale outside [[`MIN_SCALE`], [`MAX_SCALE`]].
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// use nn_infer::Affine;
    /// // Features in metres and m/s with very different spreads: normalise inside the network.
    /// let norm = Affine { offset: vec![10.0, 0.0, 0.0], scale: vec![5.0, 0.1, 0.1] };
    /// let mut normalised = mlp.clone().with_input_normalization(norm)?;
    /// let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    /// normalised.forward(&[15.0, 0.1, -0.1], &mut a)?;
    /// mlp.forward(&[1.0, 1.0, -1.0], &mut b)?;               // the same point, normalised by hand
    /// assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    /// assert!(mlp.with_input_normalization(Affine::identity(2)).is_err()); // wrong length
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn with_input_normalization(mut self, norm: Affine) -> Result<Self, Error> {
        norm.validate("input normalisation", self.inputs())?;
        self.input_norm = Some(norm);
        Ok(self)
    }

    /// Sets the output map y = z * scale + offset.
    ///
    /// # Errors
    /// Wrong length, non-finite values or a scale outside [[`MIN_SCALE`], [`MAX_SCALE`]].
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// use nn_infer::Affine;
    /// let mut raw = mlp.clone();
    /// let mut scaled = mlp.with_output_normalization(Affine { offset: vec![1.0, 0.0], scale: vec![10.0, 10.0] })?;
    /// let (mut z, mut y) = ([0.0; 2], [0.0; 2]);
    /// raw.forward(&[0.3, -0.2, 0.1], &mut z)?;
    /// scaled.forward(&[0.3, -0.2, 0.1], &mut y)?;
    /// assert!((y[0] - (10.0 * z[0] + 1.0)).abs() < 1e-12);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn with_output_normalization(mut self, norm: Affine) -> Result<Self, Error> {
        norm.validate("output normalisation", self.outputs())?;
        self.output_norm = Some(norm);
        Ok(self)
    }

    /// Clips every output to [lower, upper] after the output map.
    ///
    /// ```
    /// use nn_infer::{Activation, Affine, Bounds, Mlp};
    /// // One identity layer y = x, then y = 2 z + 1, clipped to [-1, 2].
    /// let mlp = Mlp::random(&[1, 1], Activation::Identity, Activation::Identity, 3)?;
    /// let (w, b) = (mlp.layers()[0].weights()[0], mlp.layers()[0].bias()[0]);
    /// let mut mlp = mlp
    ///     .with_output_normalization(Affine { offset: vec![1.0], scale: vec![2.0] })?
    ///     .with_output_clip(Bounds { lower: vec![-1.0], upper: vec![2.0] })?;
    /// let mut y = [0.0];
    /// mlp.forward(&[0.1], &mut y)?;
    /// let z = w * 0.1 + b;
    /// assert!((y[0] - (2.0 * z + 1.0).clamp(-1.0, 2.0)).abs() < 1e-15);
    /// mlp.forward(&[1e6 * w.signum()], &mut y)?; // far out: on the upper bound
    /// assert_eq!(y[0], 2.0);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    ///
    /// # Errors
    /// Wrong length, NaN, or lower > upper.
    pub fn with_output_clip(mut self, bounds: Bounds) -> Result<Self, Error> {
        let n = self.outputs();
        if bounds.lower.len() != n || bounds.upper.len() != n {
            return Err(Error::Shape {
                what: "output clip bounds".to_string(),
                expected: n,
                got: bounds.lower.len().min(bounds.upper.len()),
            });
        }
        for i in 0..n {
            let (lo, up) = (bounds.lower[i], bounds.upper[i]);
            if lo.is_nan() || up.is_nan() || lo > up {
                return Err(Error::Invalid {
                    what: format!("output clip [{lo}, {up}] for output {i}"),
                    reason: "needs lower <= upper, no NaN".to_string(),
                });
            }
        }
        self.clip = Some(bounds);
        Ok(self)
    }

    /// Number of inputs.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// assert_eq!(mlp.inputs(), 3);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs
    }

    /// Number of outputs.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// assert_eq!(mlp.outputs(), 2);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs
    }

    /// The layers.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// assert_eq!(mlp.layers().len(), 2);                 // hidden, output
    /// assert_eq!(mlp.layers()[0].outputs(), 8);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn layers(&self) -> &[Dense] {
        &self.layers
    }

    #[cfg_attr(not(feature = "train"), allow(dead_code))] // used by training
    pub(crate) fn layers_mut(&mut self) -> &mut [Dense] {
        &mut self.layers
    }

    /// The input normalisation, if any.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// use nn_infer::Affine;
    /// assert!(mlp.input_normalization().is_none());
    /// let mlp = mlp.with_input_normalization(Affine { offset: vec![0.0; 3], scale: vec![2.0; 3] })?;
    /// assert_eq!(mlp.input_normalization().unwrap().scale[0], 2.0);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn input_normalization(&self) -> Option<&Affine> {
        self.input_norm.as_ref()
    }

    /// The output map, if any.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// assert!(mlp.output_normalization().is_none());      // a raw network
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn output_normalization(&self) -> Option<&Affine> {
        self.output_norm.as_ref()
    }

    /// The output clip, if any.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// use nn_infer::Bounds;
    /// let mlp = mlp.with_output_clip(Bounds { lower: vec![-1.0; 2], upper: vec![1.0; 2] })?;
    /// assert_eq!(mlp.output_clip().unwrap().upper, vec![1.0, 1.0]);
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn output_clip(&self) -> Option<&Bounds> {
        self.clip.as_ref()
    }

    /// Number of trainable parameters.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// assert_eq!(mlp.num_parameters(), (3 * 8 + 8) + (8 * 2 + 2)); // weights and biases
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn num_parameters(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weights.len() + l.bias.len())
            .sum()
    }

    /// Evaluates the network on `x`, writing `y`. No heap allocation.
    ///
    /// # Errors
    /// [`Error::Shape`] when `x` or `y` has the wrong length, [`Error::NonFinite`] for a
    /// non-finite input.
    ///
    /// ```
    /// # use nn_infer::{Activation, Mlp};
    /// # let mut mlp = Mlp::random(&[3, 8, 2], Activation::Relu, Activation::Identity, 7)?; // 3 -> 8 -> 2
    /// let mut y = [0.0; 2];
    /// mlp.forward(&[0.1, 0.2, 0.3], &mut y)?;            // no allocation: y is the caller's
    /// assert!(y.iter().all(|v| v.is_finite()));
    /// assert!(mlp.forward(&[0.1, 0.2], &mut y).is_err()); // 2 inputs for a 3-input network
    /// assert!(mlp.forward(&[f64::NAN, 0.0, 0.0], &mut y).is_err());
    /// # Ok::<(), nn_infer::Error>(())
    /// ```
    pub fn forward(&mut self, x: &[f64], y: &mut [f64]) -> Result<(), Error> {
        if x.len() != self.inputs() {
            return Err(Error::Shape {
                what: "network input".to_string(),
                expected: self.inputs(),
                got: x.len(),
            });
        }
        if y.len() != self.outputs() {
            return Err(Error::Shape {
                what: "network output buffer".to_string(),
                expected: self.outputs(),
                got: y.len(),
            });
        }
        check_finite("network input", x)?;
        let n_in = self.inputs();
        match &self.input_norm {
            Some(norm) => {
                for i in 0..n_in {
                    self.buf_a[i] = (x[i] - norm.offset[i]) / norm.scale[i];
                }
            }
            None => self.buf_a[..n_in].copy_from_slice(x),
        }
        let mut width = n_in;
        for layer in &self.layers {
            layer.forward_into(
                &self.buf_a[..width],
                &mut self.buf_b[..layer.outputs],
                self.simd,
            );
            core::mem::swap(&mut self.buf_a, &mut self.buf_b);
            width = layer.outputs;
        }
        y.copy_from_slice(&self.buf_a[..width]);
        if let Some(norm) = &self.output_norm {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = *yi * norm.scale[i] + norm.offset[i];
            }
        }
        // An overflowing network (finite but huge weights) is an error, not an output: a
        // clip would silently turn +inf into its bound.
        check_finite("network output", y)?;
        if let Some(b) = &self.clip {
            for (i, yi) in y.iter_mut().enumerate() {
                *yi = yi.clamp(b.lower[i], b.upper[i]);
            }
        }
        Ok(())
    }

    #[cfg_attr(not(feature = "train"), allow(dead_code))] // used by training
    pub(crate) fn set_normalizations(&mut self, input: Option<Affine>, output: Option<Affine>) {
        self.input_norm = input;
        self.output_norm = output;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The run-time-selected kernel and the portable one compute the same layer (up to the
    /// rounding difference of fused multiply-adds).
    #[test]
    fn kernels_agree() {
        let net = Mlp::random(
            &[20, 30, 30, 7, 5],
            Activation::Relu,
            Activation::Identity,
            9,
        )
        .unwrap();
        let x: Vec<f64> = (0..30).map(|i| (i as f64 * 0.3).cos()).collect();
        for layer in net.layers() {
            let xin = &x[..layer.inputs()];
            let mut a = vec![0.0; layer.outputs()];
            let mut b = vec![0.0; layer.outputs()];
            layer.forward_into(xin, &mut a, Simd::Portable);
            layer.forward_into(xin, &mut b, Simd::detect());
            for (p, q) in a.iter().zip(&b) {
                assert!((p - q).abs() <= 1e-13 * (1.0 + p.abs()), "{p} vs {q}");
            }
            // And both equal the textbook row-major dot products.
            for o in 0..layer.outputs() {
                let row = &layer.weights()[o * layer.inputs()..(o + 1) * layer.inputs()];
                let z: f64 = row.iter().zip(xin).map(|(w, v)| w * v).sum::<f64>() + layer.bias()[o];
                assert!((layer.activation().apply(z) - a[o]).abs() <= 1e-13 * (1.0 + z.abs()));
            }
        }
    }
}

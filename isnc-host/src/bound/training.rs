//! Training of the error-bound DNN with candle (CPU, f32): the 13 -> 20 -> 100 -> 20 -> 1
//! network with ReLU after each hidden layer (Fig. ChannelPredictModel), Adam, and the paper's loss
//! L = 1/2 |t~ - t|^2 averaged over a minibatch, on the standardized log-ratio target t of
//! [`super::model`].
//!
//! Reproducible from the seed: the initialization (PyTorch's default, U(-1/sqrt(fan_in),
//! 1/sqrt(fan_in)) for weights and biases) and the minibatch order come from seeded ChaCha8
//! streams; candle's CPU kernels are deterministic for a fixed thread count. Learning rate: cosine
//! decay from `learning_rate` at the first epoch to 1 % of it at the last.
//!
//! **Quantization-aware fine-tuning** (`qat_epochs` > 0, the default) continues from the float
//! weights with the quantized network of `super::quantize` in float arithmetic: weights
//! fake-quantized per output channel (the input scales folded in), hidden activations on their
//! per-neuron int16 grid, the scales recalibrated on the calibration set before every epoch,
//! gradients by the straight-through estimator x + (fq(x) - x) detached. The loss is
//!
//! ```text
//! L = 1/2 |t~_float - t|^2 + mu 1/2 |t~_q - t~_float|^2,
//! ```
//!
//! t~_float the exported float model (grid weights, float activations), t~_q the quantized
//! network: the paper's loss on the float model plus a consistency term that keeps the network
//! insensitive to its own activation rounding. At the end the weights are moved onto the grid
//! (`super::quantize::snap_to_grid`): the exported float model is the network the fine-tuning
//! trained, and its int8 export holds the same weights, so the quantized network and float differ
//! only by the input and activation rounding. (Measured with int8 activations, seed 1: the grid
//! weights took the mean gap from 1.4 % to 0.9 %; fitting the quantized network alone, the usual
//! QAT loss with latent weights exported, left the float model 18 % away.)
//!
//! Removed options (issue 12): AdamW weight decay and quantization-noise injection on the
//! activations both defaulted to 0; the noise modelled int8 activation rounding, which int16
//! activations no longer have.

use super::curve::EpochLoss;
use super::data::{self, Episode, Stream};
use super::model::{Dense, FloatModel, Target, TrainingRecord, WIDTHS};
use super::quantize::{activation_scales, snap_to_grid};
use crate::error::{Error, Result};
use candle_core::{Device, Tensor, Var};
use candle_nn::{AdamW, Linear, Module, Optimizer, ParamsAdamW};
use isnc_core::bound::{
    features, quantize_input, reference_value, Normalization, ACT_QMAX, INPUTS, INPUT_QMAX, QMAX,
};
use isnc_core::params::Params;
use rand::seq::SliceRandom;
use rand::Rng;

/// Network inputs and log-ratio targets of a set of episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Normalized inputs z (as the core computes them).
    pub z: Vec<[f64; INPUTS]>,
    /// ln(label / reference), the reference ||h_be(q_e)||^2 (times r0 for [`Target::FirstOrder`]).
    pub log_ratio: Vec<f64>,
    /// What the labels are relative to.
    pub target: Target,
}

impl Dataset {
    /// Normalizes the episodes with `norm` (the core's [`features`]) and takes the log of the label
    /// relative to the `target` reference (||h_be(q_e)||^2 = beta0^2 M / d^2 by default).
    pub fn new(
        params: &Params<f64>,
        norm: &Normalization,
        target: Target,
        episodes: &[Episode],
    ) -> Result<Self> {
        let mut z = Vec::with_capacity(episodes.len());
        let mut log_ratio = Vec::with_capacity(episodes.len());
        for e in episodes {
            let f = features(norm, &e.q_e, &e.covariance, &e.q_b)?;
            let c = e.covariance / f.variance_scale;
            let reference = reference_value(target.reference(), params, &e.q_e, &c, &e.q_b)?;
            // A label of 0 (all variances ~0) would be -inf: floor the ratio at 1e-12.
            z.push(f.z);
            log_ratio.push((e.label / reference).max(1e-12).ln());
        }
        Ok(Self {
            z,
            log_ratio,
            target,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.z.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.z.is_empty()
    }
}

/// A trained model and its training curve.
#[derive(Debug, Clone)]
pub struct Trained {
    /// The float model, calibrated on the training inputs.
    pub model: FloatModel,
    /// Loss per epoch.
    pub curve: Vec<EpochLoss>,
}

fn candle(e: candle_core::Error) -> Error {
    Error::Training {
        message: e.to_string(),
    }
}

struct Net {
    layers: Vec<(Var, Var)>,
}

impl Net {
    fn init(rng: &mut rand_chacha::ChaCha8Rng, device: &Device) -> Result<Self> {
        let mut layers = Vec::new();
        for l in 0..4 {
            let (fan_in, fan_out) = (WIDTHS[l], WIDTHS[l + 1]);
            let bound = 1.0 / (fan_in as f32).sqrt();
            let w: Vec<f32> = (0..fan_in * fan_out)
                .map(|_| rng.gen_range(-bound..bound))
                .collect();
            let b: Vec<f32> = (0..fan_out).map(|_| rng.gen_range(-bound..bound)).collect();
            let w = Var::from_vec(w, (fan_out, fan_in), device).map_err(candle)?;
            let b = Var::from_vec(b, fan_out, device).map_err(candle)?;
            layers.push((w, b));
        }
        Ok(Self { layers })
    }

    fn vars(&self) -> Vec<Var> {
        self.layers
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .collect()
    }

    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for (l, (w, b)) in self.layers.iter().enumerate() {
            let lin = Linear::new(w.as_tensor().clone(), Some(b.as_tensor().clone()));
            h = lin.forward(&h)?;
            if l < 3 {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    /// The fake-quantized weights and bias of layer `l` for the input scales `s_in` (1 x fan_in;
    /// `None` for the int16 network input, one common scale that per-channel quantization does
    /// not see): `super::quantize` with nearest rounding, W' = W diag(s_in), s_w = max |W'| / 127
    /// per output, W~ = round(W' / s_w) s_w diag(s_in)^-1, b~ = round(b / s_w) s_w, with the
    /// straight-through estimator (the value of W~, the gradient of W).
    fn fake_quant_layer(
        &self,
        l: usize,
        s_in: Option<&Tensor>,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let (w, b) = (self.layers[l].0.as_tensor(), self.layers[l].1.as_tensor());
        let ones = Tensor::ones((1, WIDTHS[l]), w.dtype(), w.device())?;
        let s_in = s_in.unwrap_or(&ones);
        let wp = w.broadcast_mul(s_in)?;
        let s_w = (wp.abs()?.max_keepdim(1)? / f64::from(QMAX))?
            .clamp(1e-30f32, f32::MAX)?
            .detach();
        let codes = wp
            .broadcast_div(&s_w)?
            .round()?
            .clamp(-(QMAX as f32), QMAX as f32)?;
        let wq = straight_through(w, &codes.broadcast_mul(&s_w)?.broadcast_div(s_in)?)?;
        let s_w = s_w.flatten_all()?;
        let bq = straight_through(b, &((b / &s_w)?.round()? * &s_w)?)?;
        Ok((wq, bq))
    }

    /// The forward pass with fake-quantized weights (see [`Net::fake_quant_layer`]); with
    /// `quantize_activations` also the hidden activations on their int16 grid,
    /// s_l clamp(round(a / s_l), 0, 32767): the quantized network in float arithmetic. Without, it is the
    /// float model that is exported. `act_scales[l]` (1 x width) are the per-neuron activation
    /// scales of hidden layer l.
    fn forward_fake_quant(
        &self,
        x: &Tensor,
        act_scales: &[Tensor],
        quantize_activations: bool,
    ) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for l in 0..4 {
            let (wq, bq) = self.fake_quant_layer(l, l.checked_sub(1).map(|k| &act_scales[k]))?;
            h = h.matmul(&wq.t()?)?.broadcast_add(&bq)?;
            if l < 3 {
                let a = h.relu()?;
                h = if quantize_activations {
                    let s = &act_scales[l];
                    let q = a
                        .broadcast_div(s)?
                        .round()?
                        .clamp(0f32, ACT_QMAX as f32)?
                        .broadcast_mul(s)?;
                    straight_through(&a, &q)?
                } else {
                    a
                };
            }
        }
        Ok(h)
    }

    /// The int16 activation scales of the export, `super::quantize::activation_scales` of the
    /// largest ReLU output of each hidden neuron over the calibration inputs `x`, layer by layer
    /// with the fake-quantized weights (each layer's weight grid depends on the scales of its
    /// input), as 1 x width tensors.
    fn activation_scales(&self, x: &Tensor) -> candle_core::Result<Vec<Tensor>> {
        let mut h = x.clone();
        let mut scales: Vec<Tensor> = Vec::with_capacity(3);
        for l in 0..3 {
            let (wq, bq) = self.fake_quant_layer(l, l.checked_sub(1).map(|k| &scales[k]))?;
            h = h.matmul(&wq.t()?)?.broadcast_add(&bq)?.relu()?.detach();
            let a_max = h.max_keepdim(0)?.flatten_all()?.to_vec1::<f32>()?;
            let s: Vec<f32> = activation_scales(&a_max)
                .into_iter()
                .map(|s| s as f32)
                .collect();
            let len = s.len();
            scales.push(Tensor::from_vec(s, (1, len), x.device())?);
        }
        Ok(scales)
    }

    fn dense(&self) -> candle_core::Result<Vec<Dense>> {
        self.layers
            .iter()
            .map(|(w, b)| {
                Ok(Dense {
                    weights: w.as_tensor().to_vec2::<f32>()?,
                    bias: b.as_tensor().to_vec1::<f32>()?,
                })
            })
            .collect()
    }
}

/// x + (q - x) detached: the value of `q`, the gradient of `x`.
fn straight_through(x: &Tensor, q: &Tensor) -> candle_core::Result<Tensor> {
    x + (q - x)?.detach()
}

/// 1/2 mean |t~ - t|^2 (the paper's loss, averaged over the batch).
fn loss(out: &Tensor, target: &Tensor) -> candle_core::Result<Tensor> {
    (out - target)?.sqr()?.mean_all()? * 0.5
}

fn tensors(
    set: &Dataset,
    mean: f64,
    std: f64,
    device: &Device,
) -> candle_core::Result<(Tensor, Tensor)> {
    let x: Vec<f32> = set.z.iter().flatten().map(|v| *v as f32).collect();
    let t: Vec<f32> = set
        .log_ratio
        .iter()
        .map(|y| ((y - mean) / std) as f32)
        .collect();
    Ok((
        Tensor::from_vec(x, (set.len(), INPUTS), device)?,
        Tensor::from_vec(t, (set.len(), 1), device)?,
    ))
}

/// The learning-rate factor of `epoch` of `epochs`: cosine from 1 to 0.01.
fn cosine(epoch: usize, epochs: usize) -> f64 {
    let frac = if epochs > 1 {
        epoch as f64 / (epochs - 1) as f64
    } else {
        0.0
    };
    0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * frac).cos())
}

/// The float model's loss on the held-out set (NaN without one).
fn heldout_loss(net: &Net, xh: &Tensor, th: &Tensor, empty: bool) -> Result<f64> {
    if empty {
        return Ok(f64::NAN);
    }
    let out = net.forward(xh).map_err(candle)?;
    let l = loss(&out, th).map_err(candle)?;
    Ok(f64::from(l.to_scalar::<f32>().map_err(candle)?))
}

/// Trains on `train`, reports the loss on `heldout` per epoch (`progress(epoch, loss)` after each),
/// and returns the calibrated float model. `record` fills the model's training record (its losses
/// are overwritten with the final ones).
pub fn train(
    train: &Dataset,
    heldout: &Dataset,
    calibration: &[[f64; INPUTS]],
    norm: &Normalization,
    mut record: TrainingRecord,
    progress: &mut dyn FnMut(usize, &EpochLoss),
) -> Result<Trained> {
    let config = record.config;
    if train.len() < 2 || config.epochs == 0 || config.batch == 0 {
        return Err(Error::Argument {
            name: "training",
            message: "needs at least 2 episodes, 1 epoch and a batch of 1".into(),
        });
    }
    let n = train.len() as f64;
    let mean = train.log_ratio.iter().sum::<f64>() / n;
    let var = train
        .log_ratio
        .iter()
        .map(|y| (y - mean).powi(2))
        .sum::<f64>()
        / n;
    let std = var.sqrt().max(1e-6);
    let device = Device::Cpu;
    let (x, t) = tensors(train, mean, std, &device).map_err(candle)?;
    let (xh, th) = tensors(heldout, mean, std, &device).map_err(candle)?;
    let mut rng = data::rng(config.seed, Stream::Training, 0);
    let net = Net::init(&mut rng, &device)?;
    // Plain Adam: AdamW without weight decay.
    let adam = |lr: f64| {
        AdamW::new(
            net.vars(),
            ParamsAdamW {
                lr,
                weight_decay: 0.0,
                ..ParamsAdamW::default()
            },
        )
        .map_err(candle)
    };
    let mut opt = adam(config.learning_rate)?;
    let mut order: Vec<u32> = (0..train.len() as u32).collect();
    let mut curve = Vec::with_capacity(config.epochs);
    for epoch in 0..config.epochs {
        opt.set_learning_rate(config.learning_rate * cosine(epoch, config.epochs));
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for chunk in order.chunks(config.batch) {
            let idx = Tensor::from_slice(chunk, chunk.len(), &device).map_err(candle)?;
            let xb = x.index_select(&idx, 0).map_err(candle)?;
            let tb = t.index_select(&idx, 0).map_err(candle)?;
            let out = net.forward(&xb).map_err(candle)?;
            let l = loss(&out, &tb).map_err(candle)?;
            opt.backward_step(&l).map_err(candle)?;
            sum += f64::from(l.to_scalar::<f32>().map_err(candle)?) * chunk.len() as f64;
        }
        let e = EpochLoss {
            train: sum / n,
            heldout: heldout_loss(&net, &xh, &th, heldout.is_empty())?,
        };
        progress(epoch, &e);
        curve.push(e);
    }
    if config.qat_epochs > 0 {
        // Quantization-aware fine-tuning from the float weights: the inputs on the int16 grid,
        // the activation scales recalibrated (as the export does) before every epoch.
        let xq: Vec<f32> = train
            .z
            .iter()
            .flatten()
            .map(|v| f32::from(quantize_input(*v)) / INPUT_QMAX as f32)
            .collect();
        let xq = Tensor::from_vec(xq, (train.len(), INPUTS), &device).map_err(candle)?;
        let xc: Vec<f32> = calibration.iter().flatten().map(|v| *v as f32).collect();
        let xc = Tensor::from_vec(xc, (calibration.len(), INPUTS), &device).map_err(candle)?;
        let mut opt = adam(config.qat_learning_rate)?;
        for epoch in 0..config.qat_epochs {
            opt.set_learning_rate(config.qat_learning_rate * cosine(epoch, config.qat_epochs));
            let scales = net.activation_scales(&xc).map_err(candle)?;
            order.shuffle(&mut rng);
            let mut sum = 0.0;
            for chunk in order.chunks(config.batch) {
                let idx = Tensor::from_slice(chunk, chunk.len(), &device).map_err(candle)?;
                let xb = xq.index_select(&idx, 0).map_err(candle)?;
                let tb = t.index_select(&idx, 0).map_err(candle)?;
                // The exported float model (grid weights, float activations) fits the target;
                // the quantized network is pulled toward it.
                let float = net
                    .forward_fake_quant(&xb, &scales, false)
                    .map_err(candle)?;
                let quant = net.forward_fake_quant(&xb, &scales, true).map_err(candle)?;
                let fit = loss(&float, &tb).map_err(candle)?;
                let gap = (loss(&quant, &float).map_err(candle)? * config.qat_consistency)
                    .map_err(candle)?;
                let l = (fit + gap).map_err(candle)?;
                opt.backward_step(&l).map_err(candle)?;
                sum += f64::from(l.to_scalar::<f32>().map_err(candle)?) * chunk.len() as f64;
            }
            let heldout = if heldout.is_empty() {
                f64::NAN
            } else {
                let out = net
                    .forward_fake_quant(&xh, &scales, false)
                    .map_err(candle)?;
                let l = loss(&out, &th).map_err(candle)?;
                f64::from(l.to_scalar::<f32>().map_err(candle)?)
            };
            let e = EpochLoss {
                train: sum / n,
                heldout,
            };
            progress(config.epochs + epoch, &e);
            curve.push(e);
        }
    }
    let layers = net.dense().map_err(candle)?;
    let last = curve.last().copied().unwrap_or(EpochLoss {
        train: f64::NAN,
        heldout: f64::NAN,
    });
    record.final_train_loss = last.train;
    record.final_heldout_loss = last.heldout;
    let uncalibrated = FloatModel::new(
        *norm,
        train.target,
        mean as f32,
        std as f32,
        layers,
        (1..4).map(|l| vec![1.0; WIDTHS[l]]).collect(),
        record,
    )?;
    let mut model = uncalibrated;
    if config.qat_epochs > 0 {
        model = snap_to_grid(&model, calibration)?;
    }
    model.activation_max = model.calibrate(calibration);
    Ok(Trained { model, curve })
}

//! The float (reference) model of the error bound: the trained 13 -> 20 -> 100 -> 20 -> 1 ReLU
//! network as committed in `models/bound-float.json`, its f64 evaluation on the host, and the
//! activation calibration the int8 export uses.
//!
//! Target (docs/design.md §3): the network output t is the **standardized natural log of the
//! relative label**, t = (ln(sigma~^2 / ||h_be(q_e)||^2) - mean) / std, with mean and std of the
//! training set fixed and stored with the weights; the paper's loss 1/2 |label - output|^2 is
//! applied to t. The alternative [`Target::FirstOrder`] divides the label by the first-order error
//! ||h||^2 r0 instead (`isnc_core::bound::first_order_ratio`).
//!
//! The bound adds the calibrated margin ln c(d^_e) per distance band ([`FloatModel::margin_ln`],
//! see `super::margin`): ln(sigma_h^2 / reference) = mean + std t + ln c(d^_e).

use super::data::Sampling;
use crate::error::{Error, Result};
use isnc_core::bound::{
    Margin, Normalization, Reference, RelativeBoundModel, HIDDEN1, HIDDEN2, HIDDEN3, INPUTS,
};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Identifies the file format.
/// v2: 13 inputs (the covariance's shape and scale, `isnc_core::bound::features`); v1 had the
/// 9 of the paper's variances.
pub const FORMAT: &str = "isnc-bound-float-v2";

/// Layer widths of Fig. ChannelPredictModel: inputs, three hidden layers, one output.
pub const WIDTHS: [usize; 5] = [INPUTS, HIDDEN1, HIDDEN2, HIDDEN3, 1];

/// What the target is relative to (the file's name for [`Reference`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Target {
    /// ln(label / ||h||^2), docs/design.md §3.
    ChannelGain,
    /// ln(label / (||h||^2 r0)), r0 the first-order relative error (`first_order_ratio`).
    FirstOrder,
    /// ln(label / (||h||^2 r0 / (1 + r0))): the first-order error saturated at the gain (the
    /// default, docs/design.md §3).
    Saturated,
}

impl Target {
    /// The core's reference.
    pub fn reference(self) -> Reference {
        match self {
            Target::ChannelGain => Reference::ChannelGain,
            Target::FirstOrder => Reference::FirstOrder,
            Target::Saturated => Reference::Saturated,
        }
    }
}

/// A fully connected layer y = W x + b, W stored by output row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dense {
    /// W\[o\]\[i\].
    pub weights: Vec<Vec<f32>>,
    /// b\[o\].
    pub bias: Vec<f32>,
}

impl Dense {
    fn forward(&self, x: &[f64], relu: bool) -> Vec<f64> {
        self.weights
            .iter()
            .zip(&self.bias)
            .map(|(w, b)| {
                let y = w
                    .iter()
                    .zip(x)
                    .fold(f64::from(*b), |s, (w, x)| s + f64::from(*w) * x);
                if relu {
                    y.max(0.0)
                } else {
                    y
                }
            })
            .collect()
    }
}

/// Training hyper-parameters (recorded in the model file; `isnc train`'s options).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Seed of the data, the initialization and the minibatch order.
    pub seed: u64,
    /// Passes over the training set.
    pub epochs: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Adam's initial learning rate (cosine-decayed to 1 % at the last epoch).
    pub learning_rate: f64,
    /// Quantization-aware fine-tuning epochs after the float epochs (0: off), see
    /// `super::training::train`.
    #[serde(default)]
    pub qat_epochs: usize,
    /// Adam's initial learning rate of the fine-tuning (cosine-decayed like the float phase).
    #[serde(default)]
    pub qat_learning_rate: f64,
    /// Weight mu of the fine-tuning's consistency term (see `super::training::train`).
    #[serde(default)]
    pub qat_consistency: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            epochs: 40,
            batch: 64,
            learning_rate: 2e-3,
            qat_epochs: 8,
            qat_learning_rate: 2e-4,
            qat_consistency: 10.0,
        }
    }
}

/// How the model was trained (recorded for the report; the sampling and the seed also regenerate
/// the calibration inputs of the int8 export).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingRecord {
    /// Training episodes.
    pub episodes: usize,
    /// Draws J per episode.
    pub draws: usize,
    /// How the training episodes were sampled (absent in older files: the paper's).
    #[serde(default)]
    pub sampling: Sampling,
    /// The hyper-parameters (their keys sit at the top level of the model file).
    #[serde(flatten)]
    pub config: TrainConfig,
    /// Mean training loss of the last epoch (on t).
    pub final_train_loss: f64,
    /// Loss on the held-out set after the last epoch (on t).
    pub final_heldout_loss: f64,
}

/// The float model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FloatModel {
    /// Always [`FORMAT`].
    pub format: String,
    /// Input normalization (the training domain).
    pub offset: [f32; INPUTS],
    /// Input half-widths.
    pub scale: [f32; INPUTS],
    /// What ln(label / reference) is relative to.
    pub target: Target,
    /// Mean of ln(label / reference) over the training set.
    pub target_mean: f32,
    /// Standard deviation of ln(label / reference) over the training set.
    pub target_std: f32,
    /// The four layers.
    pub layers: Vec<Dense>,
    /// Calibrated margin ln c >= 0 per distance band (`isnc_core::bound::MARGIN_EDGES_M`)
    /// added to the output (sigma_h^2 = c(d^_e) x the regressed bound), see `super::margin`.
    pub margin_ln: [f32; 4],
    /// Largest ReLU output of each neuron of each hidden layer over the training inputs (the int8
    /// calibration: one activation scale per neuron).
    pub activation_max: Vec<Vec<f32>>,
    /// How it was trained.
    pub training: TrainingRecord,
    /// Normalization as the core type (derived from `offset`, `scale`).
    #[serde(skip)]
    normalization: Option<Normalization>,
}

impl FloatModel {
    /// Assembles and validates a model.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        normalization: Normalization,
        target: Target,
        target_mean: f32,
        target_std: f32,
        layers: Vec<Dense>,
        activation_max: Vec<Vec<f32>>,
        training: TrainingRecord,
    ) -> Result<Self> {
        let m = Self {
            format: FORMAT.to_string(),
            offset: normalization.offset,
            scale: normalization.scale,
            target,
            target_mean,
            target_std,
            layers,
            margin_ln: Margin::NONE.ln,
            activation_max,
            training,
            normalization: Some(normalization),
        };
        m.validate()?;
        Ok(m)
    }

    fn validate(&self) -> Result<()> {
        let bad = |message: String| Err(Error::Model { message });
        if self.format != FORMAT {
            return bad(format!("format `{}`, expected `{FORMAT}`", self.format));
        }
        if self.layers.len() != 4 {
            return bad(format!("{} layers, expected 4", self.layers.len()));
        }
        for (l, layer) in self.layers.iter().enumerate() {
            let (fan_in, fan_out) = (WIDTHS[l], WIDTHS[l + 1]);
            if layer.weights.len() != fan_out
                || layer.bias.len() != fan_out
                || layer.weights.iter().any(|r| r.len() != fan_in)
            {
                return bad(format!("layer {l} is not {fan_in} -> {fan_out}"));
            }
            let all = layer.weights.iter().flatten().chain(&layer.bias);
            if all.into_iter().any(|w| !w.is_finite()) {
                return bad(format!("layer {l} has a non-finite weight"));
            }
        }
        let positive = |x: f32| x.is_finite() && x > 0.0;
        if !self.scale.iter().all(|s| positive(*s)) || !positive(self.target_std) {
            return bad("scales must be positive".into());
        }
        if !self.margin_ln.iter().all(|m| m.is_finite() && *m >= 0.0) {
            return bad(format!(
                "margin_ln {:?} must be finite and >= 0",
                self.margin_ln
            ));
        }
        if self.activation_max.len() != 3
            || (0..3).any(|l| self.activation_max[l].len() != WIDTHS[l + 1])
        {
            return bad("activation maxima must be given per hidden neuron".into());
        }
        if self
            .activation_max
            .iter()
            .flatten()
            .any(|a| !(a.is_finite() && *a >= 0.0))
        {
            return bad("activation maxima must be finite and not negative".into());
        }
        Ok(())
    }

    /// Reads and validates a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut m: FloatModel = serde_json::from_str(&text).map_err(|e| Error::Model {
            message: format!("{}: {e}", path.display()),
        })?;
        m.validate().map_err(|e| Error::Model {
            message: format!("{}: {e}", path.display()),
        })?;
        m.normalization = Some(Normalization {
            offset: m.offset,
            scale: m.scale,
        });
        Ok(m)
    }

    /// Writes the model as JSON, atomically (temporary file, then rename).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Model {
            message: e.to_string(),
        })?;
        crate::output::write_atomic(path.as_ref(), (text + "\n").as_bytes())
    }

    /// The hidden activations (after ReLU) and the output t at the normalized input `z`.
    pub fn forward(&self, z: &[f64; INPUTS]) -> ([Vec<f64>; 3], f64) {
        let a1 = self.layers[0].forward(z, true);
        let a2 = self.layers[1].forward(&a1, true);
        let a3 = self.layers[2].forward(&a2, true);
        let t = self.layers[3].forward(&a3, false)[0];
        ([a1, a2, a3], t)
    }

    /// The calibrated ln c at the predicted distance `d` (m).
    pub fn margin_ln_at(&self, d: f64) -> f64 {
        Margin { ln: self.margin_ln }.ln_at(d)
    }

    /// Largest ReLU output of each hidden neuron over the normalized inputs `zs`.
    pub fn calibrate(&self, zs: &[[f64; INPUTS]]) -> Vec<Vec<f32>> {
        let mut m: Vec<Vec<f64>> = (1..4).map(|l| vec![0.0; WIDTHS[l]]).collect();
        for z in zs {
            let (acts, _) = self.forward(z);
            for (ml, al) in m.iter_mut().zip(acts.iter()) {
                for (mi, a) in ml.iter_mut().zip(al) {
                    *mi = mi.max(*a);
                }
            }
        }
        m.into_iter()
            .map(|l| l.into_iter().map(|x| x as f32).collect())
            .collect()
    }
}

impl RelativeBoundModel<f64> for FloatModel {
    fn normalization(&self) -> &Normalization {
        // Set by `new` and `load`, the only constructors.
        self.normalization.as_ref().unwrap_or(&FALLBACK)
    }

    fn reference(&self) -> Reference {
        self.target.reference()
    }

    fn log_ratio(&self, z: &[f64; INPUTS]) -> f64 {
        let (_, t) = self.forward(z);
        f64::from(self.target_mean) + f64::from(self.target_std) * t
    }

    fn margin(&self) -> Margin {
        Margin { ln: self.margin_ln }
    }
}

static FALLBACK: Normalization = Normalization {
    offset: [0.0; INPUTS],
    scale: [1.0; INPUTS],
};

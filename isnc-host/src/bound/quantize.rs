//! Post-training quantization of the float model into the core's [`QuantizedNet`] (int8 weights,
//! int16 activations).
//!
//! * Inputs: z in \[-1, 1\] as int16 round(32767 z), s_0 = 1/32767 (see `isnc_core::bound`).
//! * Activations: int16 codes q = round(a / s) in \[0, 32767\] (symmetric, zero point 0), one
//!   calibrated scale per hidden neuron, s_l\[i\] = h a_max\[l\]\[i\] / 32767 (headroom h =
//!   [`ACT_HEADROOM`] = 1) with a_max the largest ReLU output over the calibration set (stored in the
//!   float model); a dead neuron (a_max = 0) or a tiny one (below 1e-3 of its layer's largest)
//!   takes the layer's largest / 1000.
//! * Weights: the input scales are folded in, W'\[o\]\[i\] = W\[o\]\[i\] s_in\[i\] (the code-space
//!   weights acting on the int16 codes c_i of the inputs), then int8 per output channel with
//!   s_w\[o\] = max_i |W'\[o\]\[i\]| / 127. The rounding is error-compensating (GPTQ, Frantar et al.
//!   2023): the codes are chosen one input at a time and the rounding error of input i is spread
//!   over the not yet rounded inputs j > i along the upper Cholesky factor of H^-1, H = E\[c c^T\]
//!   over the calibration set (+1 % damping), which minimizes E|(W' - s_w W_q) c|^2 far better than
//!   nearest rounding. The calibration inputs c are those the int8 layer actually sees (the
//!   quantized upstream layers). A model fine-tuned by quantization-aware training has its
//!   weights on this grid already ([`snap_to_grid`]): every rounding error is then ~0 and GPTQ
//!   returns the nearest codes.
//! * Biases in accumulator units, with bias correction: b_eff\[o\] = b\[o\] + E\[W a_float - s_w W_q c\]
//!   (the float layer's output minus the quantized one, averaged over the calibration set), then
//!   b_q\[o\] = round(b_eff\[o\] / s_w\[o\]), refused if |b_q| >= 2^30 ([`BIAS_LIMIT`]: with it the
//!   i32 accumulator cannot overflow, `isnc_core::bound`).
//! * Requantization: m\[o\] = s_w\[o\] / s_out\[o\] as mult 2^-shift, mult in [2^30, 2^31).
//! * Output: ln ratio = mean + std s_w (w_q . c + b_q); the float model's calibrated margin ln c per
//!   distance band is carried over as it is.
//!
//! The calibration set ([`calibration_inputs`]) is the float model's training inputs and
//! [`CALIBRATION_EXTRA`] more inputs of the domain, regenerated from its seed (inputs only, no
//! labels: [`super::data::inputs`]), so the mapping is a pure function of the model file and the
//! committed weights can be checked against the committed float model.

use super::data::{boundary_inputs, inputs, Domain, Sampling, Stream};
use super::model::{Dense, FloatModel};
use crate::error::{Error, Result};
use isnc_core::bound::{
    features, quantize_input, Layer, Margin, Normalization, OutputLayer, QuantizedNet, Requant,
    ACT_HEADROOM, ACT_QMAX, BIAS_LIMIT, HIDDEN1, HIDDEN2, HIDDEN3, INPUTS, INPUT_QMAX,
    POSITION_INPUT, QMAX,
};
use nalgebra::{Cholesky, DMatrix, DVector, Vector3};

/// m as mult 2^-shift with mult in [2^30, 2^31).
pub fn requant(m: f64) -> Result<Requant> {
    if !(m.is_finite() && m > 0.0) {
        return Err(Error::Model {
            message: format!("requantization multiplier {m} is not positive"),
        });
    }
    // m = f 2^e with f in [0.5, 1)
    let mut e = m.log2().floor() as i32 + 1;
    let mut f = m / 2f64.powi(e);
    if f >= 1.0 {
        f /= 2.0;
        e += 1;
    }
    if f < 0.5 {
        f *= 2.0;
        e -= 1;
    }
    let mut mult = (f * 2f64.powi(31)).round() as i64;
    let mut shift = 31 - e;
    if mult == 1i64 << 31 {
        mult /= 2;
        shift -= 1;
    }
    if !(1..=62).contains(&shift) {
        return Err(Error::Model {
            message: format!("requantization multiplier {m} is out of range"),
        });
    }
    Ok(Requant {
        mult: mult as i32,
        shift: shift as u8,
    })
}

fn max_abs(w: impl IntoIterator<Item = f64>) -> f64 {
    w.into_iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn bias(b: f64) -> Result<i32> {
    let q = b.round();
    if !q.is_finite() || q.abs() >= BIAS_LIMIT as f64 {
        return Err(Error::Model {
            message: format!("bias {b} (accumulator units) overflows the accumulator"),
        });
    }
    Ok(q as i32)
}

/// Per-neuron activation scales [`ACT_HEADROOM`] a_max / 32767 (see the module docs for dead and
/// tiny neurons).
pub fn activation_scales(a_max: &[f32]) -> Vec<f64> {
    let top = max_abs(a_max.iter().map(|a| f64::from(*a)));
    let floor = if top > 0.0 { top * 1e-3 } else { 1.0 };
    a_max
        .iter()
        .map(|a| ACT_HEADROOM * f64::from(*a).max(floor) / f64::from(ACT_QMAX))
        .collect()
}

/// The upper Cholesky factor U of H^-1 (H^-1 = U^T U), H = E\[c c^T\] + 1 % of its mean diagonal.
fn inverse_hessian_factor(c: &[Vec<f64>], dim: usize) -> Result<DMatrix<f64>> {
    let mut h = DMatrix::<f64>::zeros(dim, dim);
    for x in c {
        let v = DVector::from_column_slice(x);
        h.ger(1.0, &v, &v, 1.0);
    }
    h /= c.len().max(1) as f64;
    let mean_diag = h.diagonal().mean();
    let damp = if mean_diag > 0.0 {
        0.01 * mean_diag
    } else {
        1.0
    };
    for i in 0..dim {
        h[(i, i)] += damp;
    }
    let singular = || Error::Model {
        message: "calibration Hessian is singular".into(),
    };
    let hinv = h.try_inverse().ok_or_else(singular)?;
    let hinv = (&hinv + hinv.transpose()) * 0.5;
    Ok(Cholesky::new(hinv).ok_or_else(singular)?.l().transpose())
}

/// One output row: GPTQ codes of W' = row diag(s_in) with the factor `u`, the scale s_w, and the
/// corrected bias in accumulator units.
struct Row<const I: usize> {
    codes: [i8; I],
    scale: f64,
    bias: f64,
}

fn quantize_row<const I: usize>(
    row: &[f32],
    b: f32,
    s_in: &[f64],
    u: &DMatrix<f64>,
    c: &[Vec<f64>],
    a: &[Vec<f64>],
) -> Row<I> {
    let mut w: Vec<f64> = row
        .iter()
        .zip(s_in)
        .map(|(w, s)| f64::from(*w) * s)
        .collect();
    let m = max_abs(w.iter().copied());
    let s_w = if m > 0.0 { m / f64::from(QMAX) } else { 1.0 };
    let mut codes = [0i8; I];
    for i in 0..I {
        let q = (w[i] / s_w)
            .round()
            .clamp(-f64::from(QMAX), f64::from(QMAX));
        codes[i] = q as i8;
        let err = (w[i] - q * s_w) / u[(i, i)];
        for j in i + 1..I {
            w[j] -= err * u[(i, j)];
        }
    }
    // Bias correction: the float pre-activation minus the int8 one, averaged.
    let mut shift = 0.0;
    for (cn, an) in c.iter().zip(a) {
        let float: f64 = row.iter().zip(an).map(|(w, x)| f64::from(*w) * x).sum();
        let int: f64 = codes.iter().zip(cn).map(|(q, x)| f64::from(*q) * x).sum();
        shift += float - s_w * int;
    }
    let shift = shift / c.len().max(1) as f64;
    Row {
        codes,
        scale: s_w,
        bias: (f64::from(b) + shift) / s_w,
    }
}

/// A hidden layer from its float weights, input scales, calibrated output scales, the code-space
/// calibration inputs `c` and the float inputs `a` of the same samples.
fn hidden<const I: usize, const O: usize>(
    d: &Dense,
    s_in: &[f64],
    s_out: &[f64],
    c: &[Vec<f64>],
    a: &[Vec<f64>],
) -> Result<Layer<I, O>> {
    let u = inverse_hessian_factor(c, I)?;
    let mut layer = Layer {
        weights: [[0i8; I]; O],
        bias: [0i32; O],
        requant: [Requant { mult: 0, shift: 1 }; O],
    };
    for (o, ((row, b), s_o)) in d.weights.iter().zip(&d.bias).zip(s_out).enumerate() {
        let r = quantize_row::<I>(row, *b, s_in, &u, c, a);
        layer.weights[o] = r.codes;
        layer.bias[o] = bias(r.bias)?;
        layer.requant[o] = requant(r.scale / s_o)?;
    }
    Ok(layer)
}

/// Extra calibration inputs beyond the training inputs ([`super::data::boundary_inputs`]): the
/// activation maxima over the 10 000 uniform training inputs alone are exceeded on held-out
/// inputs, and a clipped activation is a large error (measured: with int16 activations the
/// held-out int8-vs-float maximum was 7.5 %, all of it clipping; with these extra inputs 0.02 %).
pub const CALIBRATION_EXTRA: usize = 50_000;

/// The calibration set of a model trained on `episodes` episodes drawn by `sampling` from `seed`
/// in the domain of `norm`: the normalized training inputs and [`CALIBRATION_EXTRA`] more inputs
/// of the domain stressing the domain's boundary (their own stream, inputs only).
pub fn calibration_inputs(
    norm: &Normalization,
    sampling: Sampling,
    seed: u64,
    episodes: usize,
) -> Result<Vec<[f64; INPUTS]>> {
    let corner = |sign: f32| {
        Vector3::from_fn(|i, _| {
            let k = POSITION_INPUT + i;
            f64::from(norm.offset[k] + sign * norm.scale[k])
        })
    };
    let domain = Domain {
        q_min: corner(-1.0),
        q_max: corner(1.0),
        var_max: f64::from(norm.var_max()),
        beta0: 1.0, // no channel is evaluated
    };
    inputs(&domain, sampling, seed, Stream::Train, episodes)
        .iter()
        .chain(boundary_inputs(&domain, seed, Stream::Calibration, CALIBRATION_EXTRA).iter())
        .map(|(c, qe, qb)| Ok(features(norm, qe, c, qb)?.z))
        .collect()
}

/// The calibration set of `model` ([`calibration_inputs`] of its seed and training episodes).
pub fn calibration_set(model: &FloatModel) -> Result<Vec<[f64; INPUTS]>> {
    let norm = Normalization {
        offset: model.offset,
        scale: model.scale,
    };
    let t = &model.training;
    calibration_inputs(&norm, t.sampling, t.config.seed, t.episodes)
}

/// `model` with its weights and biases moved onto the int8 grid of the export (nearest rounding),
/// layer by layer: W~ = round(W' / s_w) s_w diag(s_in)^-1 with W' = W diag(s_in), s_w = max |W'| /
/// 127 per output and s_in the activation scales of the layer's input calibrated on `zs` with the
/// layers before already on their grid; b~ = round(b / s_w) s_w. The result is an ordinary float
/// model whose int8 export represents its weights exactly (up to f32 rounding): int8 and float
/// then differ only by the activation rounding. Quantization-aware fine-tuning trains toward it.
pub fn snap_to_grid(model: &FloatModel, zs: &[[f64; INPUTS]]) -> Result<FloatModel> {
    let mut m = model.clone();
    for l in 0..4 {
        let s_in = match l {
            0 => vec![1.0; INPUTS],
            _ => activation_scales(&m.calibrate(zs)[l - 1]),
        };
        let d = &mut m.layers[l];
        for (row, b) in d.weights.iter_mut().zip(d.bias.iter_mut()) {
            let wp: Vec<f64> = row
                .iter()
                .zip(&s_in)
                .map(|(w, s)| f64::from(*w) * s)
                .collect();
            let top = max_abs(wp.iter().copied());
            let s_w = if top > 0.0 {
                top / f64::from(QMAX)
            } else {
                1.0
            };
            for ((w, p), s) in row.iter_mut().zip(&wp).zip(&s_in) {
                *w = ((p / s_w).round() * s_w / s) as f32;
            }
            *b = ((f64::from(*b) / s_w).round() * s_w) as f32;
        }
    }
    m.activation_max = m.calibrate(zs);
    Ok(m)
}

/// The quantized network of `model`, calibrated on its training inputs ([`calibration_set`]).
pub fn quantize(model: &FloatModel) -> Result<QuantizedNet> {
    let zs = calibration_set(model)?;
    quantize_with(model, &zs)
}

/// The quantized network of `model`, calibrated on the normalized inputs `zs`.
pub fn quantize_with(model: &FloatModel, zs: &[[f64; INPUTS]]) -> Result<QuantizedNet> {
    if zs.is_empty() {
        return Err(Error::Model {
            message: "empty calibration set".into(),
        });
    }
    let s0 = vec![1.0 / f64::from(INPUT_QMAX); INPUTS];
    let s: Vec<Vec<f64>> = model
        .activation_max
        .iter()
        .map(|a| activation_scales(a))
        .collect();
    let l = &model.layers;
    // Float activations of every layer (the targets) and the int8 codes as the core computes them.
    let float: Vec<[Vec<f64>; 3]> = zs.iter().map(|z| model.forward(z).0).collect();
    let x0: Vec<[i16; INPUTS]> = zs.iter().map(|z| z.map(quantize_input)).collect();
    let codes = |x: &[i16]| x.iter().map(|q| f64::from(*q)).collect::<Vec<_>>();
    let c0: Vec<Vec<f64>> = x0.iter().map(|x| codes(x)).collect();
    let a0: Vec<Vec<f64>> = zs.iter().map(|z| z.to_vec()).collect();
    let layer1: Layer<INPUTS, HIDDEN1> = hidden(&l[0], &s0, &s[0], &c0, &a0)?;
    let x1: Vec<[i16; HIDDEN1]> = x0.iter().map(|x| layer1.forward(x)).collect();
    let c1: Vec<Vec<f64>> = x1.iter().map(|x| codes(x)).collect();
    let a1: Vec<Vec<f64>> = float.iter().map(|f| f[0].clone()).collect();
    let layer2: Layer<HIDDEN1, HIDDEN2> = hidden(&l[1], &s[0], &s[1], &c1, &a1)?;
    let x2: Vec<[i16; HIDDEN2]> = x1.iter().map(|x| layer2.forward(x)).collect();
    let c2: Vec<Vec<f64>> = x2.iter().map(|x| codes(x)).collect();
    let a2: Vec<Vec<f64>> = float.iter().map(|f| f[1].clone()).collect();
    let layer3: Layer<HIDDEN2, HIDDEN3> = hidden(&l[2], &s[1], &s[2], &c2, &a2)?;
    let x3: Vec<[i16; HIDDEN3]> = x2.iter().map(|x| layer3.forward(x)).collect();
    let c3: Vec<Vec<f64>> = x3.iter().map(|x| codes(x)).collect();
    let a3: Vec<Vec<f64>> = float.iter().map(|f| f[2].clone()).collect();
    let u = inverse_hessian_factor(&c3, HIDDEN3)?;
    let out = quantize_row::<HIDDEN3>(&l[3].weights[0], l[3].bias[0], &s[2], &u, &c3, &a3);
    Ok(QuantizedNet {
        normalization: Normalization {
            offset: model.offset,
            scale: model.scale,
        },
        reference: model.target.reference(),
        layer1,
        layer2,
        layer3,
        output: OutputLayer {
            weights: out.codes,
            bias: bias(out.bias)?,
            scale: (f64::from(model.target_std) * out.scale) as f32,
            offset: model.target_mean,
        },
        margin: Margin {
            ln: model.margin_ln,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requant_multiplier_is_accurate() {
        for m in [1e-4, 0.0123, 0.5, 0.75, 0.999_999_999_9, 1.0, 3.7] {
            let r = requant(m).unwrap();
            assert!((1 << 30..=i32::MAX).contains(&r.mult), "{m}: {r:?}");
            let back = f64::from(r.mult) / 2f64.powi(i32::from(r.shift));
            assert!((back / m - 1.0).abs() < 1e-9, "{m}: {back}");
        }
        assert!(requant(0.0).is_err());
        assert!(requant(f64::NAN).is_err());
    }
}

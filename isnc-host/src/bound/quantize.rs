//! Post-training quantization of the float model into the core's [`QuantizedNet`].
//!
//! * Inputs: z in [-1, 1] as int16 round(32767 z), s_0 = 1/32767 (see `isnc_core::bound`).
//! * Activations: int8 codes q = round(a / s) - 128 (zero point -128: a ReLU output uses all 256
//!   codes), one calibrated scale per hidden neuron, s_l[i] = a_max[l][i] / 255 with a_max
//!   the largest ReLU output over the training inputs (stored in the float model); a dead neuron
//!   (a_max = 0) or a tiny one (below 1e-3 of its layer's largest) takes the layer's largest / 1000.
//! * Weights: the input scales are folded into the weights, W'[o][i] = W[o][i] s_in[i], then int8
//!   per output channel: s_w[o] = max_i |W'[o][i]| / 127, W_q = round(W' / s_w); so the accumulator
//!   unit of output o is s_w[o] and acc s_w[o] = sum_i W[o][i] a[i] + b[o].
//! * Biases in accumulator units: b_q[o] = round(b[o] / s_w[o]) (+ 128 sum_i W_q[o][i] for the
//!   zero point of activation inputs), accumulation in i32.
//! * Requantization: m[o] = s_w[o] / s_out[o] as mult 2^-shift, mult in [2^30, 2^31).
//! * Output: ln ratio = mean + std s_w (w_q . a_3 + b_q).
//!
//! The mapping is a pure function of the float model, so the committed weights can be checked
//! against the committed float model.

use super::model::{Dense, FloatModel};
use crate::error::{Error, Result};
use isnc_core::bound::{
    Layer, Normalization, OutputLayer, QuantizedNet, Requant, ACT_LEVELS, ACT_ZERO, INPUT_QMAX,
    QMAX,
};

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

fn quantize_weight(w: f64, s: f64) -> i8 {
    (w / s).round().clamp(-f64::from(QMAX), f64::from(QMAX)) as i8
}

fn bias(b: f32, s: f64) -> Result<i32> {
    let q = (f64::from(b) / s).round();
    if q.abs() >= f64::from(1 << 30) {
        return Err(Error::Model {
            message: format!("bias {b} overflows the accumulator scale"),
        });
    }
    Ok(q as i32)
}

/// Per-neuron activation scales a_max / 127 (see the module docs for dead and tiny neurons).
fn activation_scales(a_max: &[f32]) -> Vec<f64> {
    let top = max_abs(a_max.iter().map(|a| f64::from(*a)));
    let floor = if top > 0.0 { top * 1e-3 } else { 1.0 };
    a_max
        .iter()
        .map(|a| f64::from(*a).max(floor) / f64::from(ACT_LEVELS))
        .collect()
}

/// Row o of W' = W diag(s_in), its int8 codes and scale.
fn quantize_row<const I: usize>(row: &[f32], s_in: &[f64]) -> ([i8; I], f64) {
    let folded: Vec<f64> = row
        .iter()
        .zip(s_in)
        .map(|(w, s)| f64::from(*w) * s)
        .collect();
    let m = max_abs(folded.iter().copied());
    let s_w = if m > 0.0 { m / f64::from(QMAX) } else { 1.0 };
    let mut q = [0i8; I];
    for (qi, w) in q.iter_mut().zip(&folded) {
        *qi = quantize_weight(*w, s_w);
    }
    (q, s_w)
}

/// Bias in accumulator units, with the activation zero point folded in when `zero_point`:
/// sum_i W_q[i] (q_i - ACT_ZERO) = sum_i W_q[i] q_i - ACT_ZERO sum_i W_q[i].
fn folded_bias<const I: usize>(b: f32, s_w: f64, q: &[i8; I], zero_point: bool) -> Result<i32> {
    let fold: i32 = if zero_point {
        -ACT_ZERO * q.iter().map(|w| i32::from(*w)).sum::<i32>()
    } else {
        0
    };
    Ok(bias(b, s_w)?.saturating_add(fold))
}

fn hidden<const I: usize, const O: usize>(
    d: &Dense,
    s_in: &[f64],
    s_out: &[f64],
    zero_point: bool,
) -> Result<Layer<I, O>> {
    let mut layer = Layer {
        weights: [[0i8; I]; O],
        bias: [0i32; O],
        requant: [Requant { mult: 0, shift: 1 }; O],
    };
    for (o, ((row, b), s_o)) in d.weights.iter().zip(&d.bias).zip(s_out).enumerate() {
        let (q, s_w) = quantize_row::<I>(row, s_in);
        layer.weights[o] = q;
        layer.bias[o] = folded_bias(*b, s_w, &q, zero_point)?;
        layer.requant[o] = requant(s_w / s_o)?;
    }
    Ok(layer)
}

/// The int8 network of `model`.
pub fn quantize(model: &FloatModel) -> Result<QuantizedNet> {
    let s0 = vec![1.0 / f64::from(INPUT_QMAX); isnc_core::bound::INPUTS];
    let s: Vec<Vec<f64>> = model
        .activation_max
        .iter()
        .map(|a| activation_scales(a))
        .collect();
    let l = &model.layers;
    let (weights, s_w) = quantize_row::<{ isnc_core::bound::HIDDEN3 }>(&l[3].weights[0], &s[2]);
    Ok(QuantizedNet {
        normalization: Normalization {
            offset: model.offset,
            scale: model.scale,
        },
        reference: model.target.reference(),
        layer1: hidden(&l[0], &s0, &s[0], false)?,
        layer2: hidden(&l[1], &s[0], &s[1], true)?,
        layer3: hidden(&l[2], &s[1], &s[2], true)?,
        output: OutputLayer {
            weights,
            bias: folded_bias(l[3].bias[0], s_w, &weights, true)?,
            scale: (f64::from(model.target_std) * s_w) as f32,
            offset: model.target_mean,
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

//! The channel-prediction error bound sigma_h^2 (Section III-B, Fig. ChannelPredictModel): a DNN
//! maps the predicted E-UAV position q_e\[n|n-1\], the covariance of that prediction (the position
//! block C of C_e\[n|n-1\], all of it: [`features`]; `Tracker::bound_covariance`) and the I-UAV
//! position q_b\[n\] to a bound on the wiretap-channel prediction error, ||Delta h_be||^2 <=
//! sigma_h^2, where the predicted channel is h^_be\[n|n-1\] = beta0 / d^_e a(theta^_e, phi^_e) (eq.
//! PredictedChannel, eq. PredictedChannel_Para). The paper feeds the network the three variances
//! (sigma_x^2, sigma_y^2, sigma_z^2) only: that reading is [`BoundInput::Paper`] (the diagonal of
//! C, no margin), an option; the default [`BoundInput::Covariance`] sees the correlations, which
//! the range measurement makes strong (docs/design.md §3 "The error-bound DNN").
//!
//! # What the network computes
//!
//! The network (13 -> 20 -> 100 -> 20 -> 1, ReLU after each hidden layer) regresses the bound
//! **relative to a reference** ([`Reference`]; docs/design.md §3) and **in natural log**:
//!
//! ```text
//! ln( sigma_h^2 / reference ),   reference = ||h^_be||^2 r0 / (1 + r0),   ||h^_be||^2 = beta0^2 M_b^t / d^_e^2,
//! ```
//!
//! r0 the first-order relative error ([`first_order_ratio`]): the reference is the first-order
//! error where the linearization holds and the channel gain where it saturates. In log and
//! relative, because the labels span decades (1e-5 far away with small variances, ~1 at close
//! range). The absolute bound is `reference exp(output)`; the host trains the output standardized, t = (ln
//! ratio - mean) / std, with the paper's loss 1/2 |t~ - t|^2 on t, and the quantized output layer
//! folds mean and std back in.
//!
//! **Inputs** ([`features`], [`INPUTS`] = 13): the covariance as its *shape* C / s (the six
//! entries c_xx, c_yy, c_zz, c_xy, c_xz, c_yz divided by s) and its *scale* s = max_k c_kk, then
//! q_e and q_b; normalized with fixed constants stored with the weights ([`Normalization`]): z =
//! (x - offset) / scale, clamped to the training domain \[-1, 1\] (shape entries in \[0, 1\] and
//! \[-1, 1\], s in the paper's variance range \[0, var_max\], the flight box). Why the shape:
//! far away the label is 1-homogeneous in C (below), so ln(label / reference) depends on the
//! shape of C only, at every scale. Fed the six entries linearly, a ReLU network is piecewise
//! linear and so, near C = 0, a constant plus a term linear in C: it could not tell the shapes of
//! small covariances apart (the tracker's steady state is 0.1-3 m^2 of a 10 m^2 range). The
//! scale stays an input for close range, where the channel error saturates.
//!
//! **Covariances above the training range** (the first slots: C_e\[0\] = 25 I; the tracker's
//! largest variance exceeds 10 m^2 in 15 % of the slots at lambda = 0.5): ||Delta h||^2 is, to first
//! order in the position error v, the quadratic form v^T J^H J v, 2-homogeneous in v, so the max
//! over draws scales linearly with a common scale k of the covariance. The bound is therefore
//! evaluated at C / k with k = s / var_max and multiplied by k. Far from the I-UAV this is exact
//! to first order; at close range ||Delta h||^2 saturates (it is at most (||h|| + ||h^||)^2), so
//! the scaled value errs on the safe side.
//!
//! The alternatives [`Reference::ChannelGain`] and [`Reference::FirstOrder`] (`isnc train
//! --target`) measured worse: relative to the gain, variances below ~0.1 m^2 look alike to inputs
//! linear in the variance (coverage 0.983 there); relative to the first-order error, close range
//! fails (coverage 0.984 below 20 m).
//!
//! # The quantized network ([`QuantizedNet`]): int8 weights, int16 activations
//!
//! The "16x8" scheme of TFLite and CMSIS-NN: int8 weights, int16 activations, integer
//! accumulation.
//!
//! * Input: int16, z as round(32767 z). int8 would quantize the positions to 250 m / 127 = 2 m,
//!   which moved the bound by up to 26 % on the held-out set; int16 gives 8 mm (which still
//!   shows at 5-12 m, where the bound is steep in the positions: int8 vs float up to 0.2 % there,
//!   0.015 % on the paper's held-out set).
//! * Hidden activations: int16, symmetric with zero point 0 (a ReLU output a >= 0 is the code q =
//!   round(a / s) in \[0, 32767\], a = s q), one calibrated scale s per neuron ([`ACT_HEADROOM`]). int8 activations (255 steps) left the network 5.7 % from float at worst;
//!   32 767 steps leave the rounding at ~1e-4 of a neuron's range.
//! * Weights: int8 with one scale per output channel, the input scales folded in (W'\[o\]\[i\] =
//!   W\[o\]\[i\] s_in\[i\], then s_w\[o\] = max_i |W'\[o\]\[i\]| / 127), so the accumulator
//!   of output o is in units of s_w\[o\].
//! * Accumulation in i32, ReLU, then requantization by an integer multiplier and shift (m = mult
//!   2^-shift, i64 product).
//! * Only the input quantization and the final dequantization (`offset + scale acc`, then exp) are
//!   in `T`.
//!
//! **No overflow** (checked at compile time by [`ACCUMULATOR_BOUND`] and at export for the bias):
//! every operand of a dot product is |w| <= 127 times |x| <= 32767 (inputs and activations alike),
//! so a layer of fan-in I has |sum_i w_i x_i| <= I 127 32767 = I 4 161 409, at most 100 x 4 161 409
//! = 416 140 900 < 2^29 for the widest fan-in (the third layer's 100). The export refuses a bias of
//! 2^30 or more, so |acc| < 2^29 + 2^30 < 2^31: i32 suffices (an i64 accumulator is not needed).
//! The requantization multiplies acc (|acc| < 2^31) by mult < 2^31 in i64: |product| < 2^62, plus
//! the rounding term 2^(shift-1) <= 2^61, < 2^63.
//!
//! **Calibrated margin.** sigma_h^2 = c(d^_e) x (the regressed bound), with a margin ln c >= 0 per
//! distance band of the predicted E-UAV distance d^_e ([`Margin`], edges [`MARGIN_EDGES_M`]),
//! calibrated by `isnc train` on its own stream so that the coverage of fresh draws is at least
//! 0.999 in every distance, variance and covariance-kind band of `isnc check bound`. One margin
//! for all distances would be set by the worst band (close range, where ||Delta h||^2 saturates
//! and the regression is hardest: x2.29) and cost that factor where the closed loop mostly flies
//! (beyond 50 m: x1.06 suffices). Float and int8 carry the same margin;
//! [`BoundInput::Paper`] applies none.
//!
//! The weights are generated by `isnc train --install` from the float model in
//! `models/bound-float.json` and committed as [`weights::NET`]. Training ends with
//! quantization-aware fine-tuning, after which the float model's weights lie on the int8 grid
//! (`isnc_host::bound::training`): the quantized network and float differ only by the rounding of
//! the inputs and activations. The activation scales are calibrated on the training inputs plus
//! inputs at the domain's boundary (a clipped activation is a large error). A host test checks
//! that the committed weights are current. Cost: 4 280 multiply-accumulates per call.

pub mod weights;

use crate::array::MIN_DISTANCE_M;
use crate::params::{Params, M_TX, TX_COLS, TX_ROWS};
use crate::{finite, Error, Real};
use nalgebra::{Matrix3, Vector3};

/// Network inputs: the covariance's shape (c_xx, c_yy, c_zz, c_xy, c_xz, c_yz) / s, its scale s
/// = max_k c_kk ([`SCALE_INPUT`]), then (x_e, y_e, z_e, x_b, y_b, z_b) ([`features`]).
pub const INPUTS: usize = 13;
/// Index of the covariance scale s among the [`INPUTS`].
pub const SCALE_INPUT: usize = 6;
/// Index of the first coordinate of q_e among the [`INPUTS`] (q_b follows at +3).
pub const POSITION_INPUT: usize = 7;
/// Width of the first hidden layer.
pub const HIDDEN1: usize = 20;
/// Width of the second hidden layer.
pub const HIDDEN2: usize = 100;
/// Width of the third hidden layer.
pub const HIDDEN3: usize = 20;
/// Largest int8 code of a weight (symmetric range \[-127, 127\]).
pub const QMAX: i32 = 127;
/// Largest int16 code of a hidden activation: a ReLU output a >= 0 is the code q = round(a / s)
/// in \[0, 32767\] (symmetric int16, zero point 0; a = s q).
pub const ACT_QMAX: i32 = 32767;
/// Headroom of the activation scales: s = `ACT_HEADROOM` a_max / [`ACT_QMAX`], a_max the largest
/// output of the neuron over the calibration inputs (training inputs plus 50 000 inputs at the
/// domain's boundary). 1: no headroom. Measured (seed 1, held-out int8 vs float max): headroom 2
/// gave 0.197 %, over the 0.1 % target, because the rounding step doubles; the calibration set
/// already bounds the activations over the input cube.
pub const ACT_HEADROOM: f64 = 1.0;
/// Largest int16 code of a network input (symmetric range \[-32767, 32767\]).
pub const INPUT_QMAX: i32 = 32767;
/// The largest |sum_i w_i x_i| of any layer: the widest fan-in ([`HIDDEN2`]) x 127 x 32767 =
/// 416 140 900 < 2^29; with a bias below 2^30 (the export's limit) an accumulator stays below
/// 2^31 (see the module docs).
pub const ACCUMULATOR_BOUND: i64 = HIDDEN2 as i64 * QMAX as i64 * ACT_QMAX as i64;
const _: () = assert!(ACCUMULATOR_BOUND < (1 << 29));
const _: () = assert!(INPUTS <= HIDDEN2 && HIDDEN1 <= HIDDEN2 && HIDDEN3 <= HIDDEN2);
const _: () = assert!(INPUT_QMAX <= ACT_QMAX);
/// Largest |bias| (accumulator units) the export accepts: 2^30.
pub const BIAS_LIMIT: i64 = 1 << 30;

/// Fixed input normalization z_i = clamp((x_i - offset_i) / scale_i, -1, 1), in the input order of
/// [`INPUTS`]. The training domain is x_i in \[offset_i - scale_i, offset_i + scale_i\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalization {
    /// Centre of the training domain per input.
    pub offset: [f32; INPUTS],
    /// Half-width of the training domain per input (positive).
    pub scale: [f32; INPUTS],
}

impl Normalization {
    /// The normalization of the paper's training domain: the shape's variances in \[0, 1\] and
    /// covariances in \[-1, 1\], the scale in \[0, `var_max`\] (the paper's variance range: 10
    /// m^2), both UAVs in the flight box [`q_min`, `q_max`].
    pub fn for_domain<T: Real>(var_max: T, q_min: &Vector3<T>, q_max: &Vector3<T>) -> Self {
        let f = |x: T| x.to_f64() as f32;
        let mut offset = [0.0f32; INPUTS];
        let mut scale = [1.0f32; INPUTS];
        for i in 0..3 {
            offset[i] = 0.5;
            scale[i] = 0.5;
            let (lo, hi) = (f(q_min[i]), f(q_max[i]));
            offset[POSITION_INPUT + i] = (lo + hi) / 2.0;
            scale[POSITION_INPUT + i] = (hi - lo) / 2.0;
            offset[POSITION_INPUT + 3 + i] = offset[POSITION_INPUT + i];
            scale[POSITION_INPUT + 3 + i] = scale[POSITION_INPUT + i];
        }
        offset[SCALE_INPUT] = f(var_max) / 2.0;
        scale[SCALE_INPUT] = f(var_max) / 2.0;
        Self { offset, scale }
    }

    /// The largest variance of the training domain, var_max (the top of the scale input).
    pub fn var_max(&self) -> f32 {
        self.offset[SCALE_INPUT] + self.scale[SCALE_INPUT]
    }
}

/// The normalized network input of one query and the covariance scale k applied to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Features<T> {
    /// Normalized inputs z in \[-1, 1\]^13.
    pub z: [T; INPUTS],
    /// k >= 1: the covariance was divided by k to enter the training range; the bound is k times
    /// the network's value (first-order homogeneity, see the module docs).
    pub variance_scale: T,
}

/// Relative tolerance of [`covariance`]'s semidefiniteness test: a principal minor may fall below
/// zero by this fraction of the product of its diagonal entries (f32 rounding of a
/// positive-definite but ill-conditioned covariance stays orders of magnitude inside it).
pub const PSD_TOLERANCE: f64 = 1e-3;

/// The symmetric part (C + C^T) / 2 of `c`, checked as a covariance: finite, variances >= 0,
/// and every principal minor (the three 2 x 2 and the determinant) at least -[`PSD_TOLERANCE`]
/// times the product of its diagonal entries (a covariance is positive semidefinite).
///
/// Errors: [`Error::NonFinite`], [`Error::NotPositiveDefinite`].
pub fn covariance<T: Real>(c: &Matrix3<T>) -> Result<Matrix3<T>, Error> {
    let half = T::lit(0.5);
    let mut s = *c;
    for i in 0..3 {
        for j in 0..3 {
            s[(i, j)] = finite((c[(i, j)] + c[(j, i)]) * half, "position covariance")?;
        }
    }
    let not_psd = Err(Error::NotPositiveDefinite {
        what: "C_e[n|n-1] (position covariance)",
    });
    let tol = T::lit(PSD_TOLERANCE);
    for i in 0..3 {
        if s[(i, i)] < T::zero() {
            return not_psd;
        }
    }
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let d = s[(i, i)] * s[(j, j)];
        if d - s[(i, j)] * s[(i, j)] < -tol * d {
            return not_psd;
        }
    }
    let d = s[(0, 0)] * s[(1, 1)] * s[(2, 2)];
    if s.determinant() < -tol * d {
        return not_psd;
    }
    Ok(s)
}

/// Builds the normalized input for the predicted E-UAV position `q_e`, its position covariance
/// `cov` (3 x 3, [`covariance`] checks it) and the I-UAV position `q_b` (module docs: the shape
/// C / s, the scale s = max_k c_kk, both scaled by k = s / var_max when s exceeds var_max).
///
/// Errors: [`Error::NonFinite`] for NaN/inf inputs, [`Error::NotPositiveDefinite`] for a matrix
/// that is not a covariance.
pub fn features<T: Real>(
    norm: &Normalization,
    q_e: &Vector3<T>,
    cov: &Matrix3<T>,
    q_b: &Vector3<T>,
) -> Result<Features<T>, Error> {
    normalized(norm, q_e, &covariance(cov)?, q_b)
}

/// How far outside the bound's domain (the flight box of its training draws, [`Normalization`])
/// the predicted E-UAV position may lie, in standard deviations of its own prediction per axis,
/// before the bound refuses it: the network's inputs are clamped to the box, but its reference
/// (the first-order error and the channel gain at the predicted distance) is not, so a track
/// that has run off (a prediction kilometres away with a covariance of tens of metres,
/// `isnc stress` speed-change 3 x) would get the tiny bound of a distant E-UAV while the true
/// one is overhead. The E-UAV of the scenarios flies inside the box (at its floor): a
/// prediction is beyond this only when the tracker itself puts the E-UAV outside the box with
/// 3-sigma confidence on an axis (probability 1.3e-3 for a consistent prediction at the floor).
/// The refusal is [`Error::OutOfRange`], and the slot serves nobody.
pub const DOMAIN_SIGMAS: f64 = 3.0;

/// [`features`] of a covariance `c` that [`covariance`] returned.
fn normalized<T: Real>(
    norm: &Normalization,
    q_e: &Vector3<T>,
    c: &Matrix3<T>,
    q_b: &Vector3<T>,
) -> Result<Features<T>, Error> {
    for x in q_e.iter() {
        finite(*x, "predicted E-UAV position")?;
    }
    for x in q_b.iter() {
        finite(*x, "I-UAV position")?;
    }
    for i in 0..3 {
        let centre = T::lit(f64::from(norm.offset[POSITION_INPUT + i]));
        let half = T::lit(f64::from(norm.scale[POSITION_INPUT + i]));
        let excess = (q_e[i] - centre).abs() - half;
        if excess > T::zero() && excess * excess > T::lit(DOMAIN_SIGMAS * DOMAIN_SIGMAS) * c[(i, i)]
        {
            return Err(Error::OutOfRange {
                what: "predicted E-UAV position (beyond the error bound's domain)",
            });
        }
    }
    let s = c[(0, 0)].at_least(c[(1, 1)]).at_least(c[(2, 2)]);
    let cap = T::lit(f64::from(norm.var_max()));
    let k = if cap > T::zero() && s > cap {
        s / cap
    } else {
        T::one()
    };
    let inv = if s > T::zero() {
        T::one() / s
    } else {
        T::zero()
    };
    let raw = [
        c[(0, 0)] * inv,
        c[(1, 1)] * inv,
        c[(2, 2)] * inv,
        c[(0, 1)] * inv,
        c[(0, 2)] * inv,
        c[(1, 2)] * inv,
        s / k,
        q_e.x,
        q_e.y,
        q_e.z,
        q_b.x,
        q_b.y,
        q_b.z,
    ];
    let mut z = [T::zero(); INPUTS];
    for (((zi, x), o), s) in z
        .iter_mut()
        .zip(raw.iter())
        .zip(norm.offset.iter())
        .zip(norm.scale.iter())
    {
        let s = T::lit(f64::from(*s));
        let v = if s > T::zero() {
            (*x - T::lit(f64::from(*o))) / s
        } else {
            T::zero()
        };
        *zi = v.clamp(-T::one(), T::one());
    }
    Ok(Features {
        z,
        variance_scale: k,
    })
}

/// What the bound is fed (the mission's [`crate::mission::Mission::bound_input`], `[bound]
/// input` of a scenario: `"covariance"` or `"paper"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "kebab-case")
)]
pub enum BoundInput {
    /// The whole position covariance C and the calibrated [`Margin`] (the default: the covered
    /// bound).
    #[default]
    Covariance,
    /// The paper's bound as written (Fig. ChannelPredictModel): the network fed the diagonal
    /// (sigma_x^2, sigma_y^2, sigma_z^2) of C, its output with no margin. It does not see the
    /// correlations; its outage is measured, not designed against.
    Paper,
}

/// What the network's output is relative to: sigma_h^2 = reference exp(output).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reference {
    /// The predicted channel gain ||h^_be||^2 = beta0^2 M / d^2 (docs/design.md §3, the default).
    ChannelGain,
    /// The first-order error ||h^_be||^2 r0 = tr(J^H J Sigma) ([`first_order_ratio`]), an
    /// alternative that leaves the network only the max-over-draws factor and the close-range
    /// saturation to learn.
    FirstOrder,
    /// The first-order error saturated at the channel gain, ||h^_be||^2 r0 / (1 + r0): the
    /// first-order error where the linearization holds (r0 << 1: far away or small variances,
    /// where [`Reference::ChannelGain`] leaves the network a log-variance to learn from linear
    /// inputs), the gain where it fails (r0 >> 1, close range: ||Delta h||^2 <= (||h|| +
    /// ||h^||)^2 saturates while r0 grows as d^-4). The network is left a ratio of order one
    /// everywhere.
    Saturated,
}

/// Upper edges (m) of the distance bands of the calibrated [`Margin`]: d^_e below 20 m, 20-50 m,
/// 50-100 m and beyond (the distance bands of `isnc check bound`).
pub const MARGIN_EDGES_M: [f64; 3] = [20.0, 50.0, 100.0];

/// The calibrated margin ln c >= 0 on the regressed bound, one per distance band
/// ([`MARGIN_EDGES_M`]; module docs): sigma_h^2 = c(d^_e) x the network's bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margin {
    /// ln c per band, nearest first.
    pub ln: [f32; MARGIN_EDGES_M.len() + 1],
}

impl Margin {
    /// No margin (c = 1 everywhere).
    pub const NONE: Self = Self {
        ln: [0.0; MARGIN_EDGES_M.len() + 1],
    };

    /// The band of distance `d` (m): the number of edges at or below it.
    pub fn band<T: Real>(d: T) -> usize {
        MARGIN_EDGES_M.iter().filter(|e| d >= T::lit(**e)).count()
    }

    /// ln c at the predicted E-UAV distance `d` (m).
    pub fn ln_at<T: Real>(&self, d: T) -> T {
        T::lit(f64::from(self.ln[Self::band(d)]))
    }
}

/// A model of the relative bound: ln(sigma_h^2 / reference) from normalized inputs. Implemented by
/// the on-board [`QuantizedNet`] and by the host's float reference model.
pub trait RelativeBoundModel<T: Real> {
    /// The input normalization the model was trained with.
    fn normalization(&self) -> &Normalization;
    /// What the output is relative to.
    fn reference(&self) -> Reference;
    /// The regressed ln(sigma_h^2 / reference) at the normalized input `z` (in \[-1, 1\]^13),
    /// without the margin.
    fn log_ratio(&self, z: &[T; INPUTS]) -> T;
    /// The calibrated margin, added to [`RelativeBoundModel::log_ratio`] by [`error_bound_with`].
    fn margin(&self) -> Margin;
}

/// Requantization multiplier m = `mult` 2^-`shift` (`mult` in [2^30, 2^31) for full precision).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Requant {
    /// Integer multiplier.
    pub mult: i32,
    /// Right shift (1 ..= 62).
    pub shift: u8,
}

impl Requant {
    /// The int16 code of ReLU(acc m): round(acc m) (half up) clamped to \[0, [`ACT_QMAX`]\] for
    /// acc > 0, 0 for acc <= 0 (or m <= 0).
    ///
    /// In 32-bit operations (the M4F has no 64-bit shift; the i64 form took ~45 instructions per
    /// neuron): with P = acc mult < 2^62 (one UMULL), round(P 2^-s) = floor((P + 2^(s-1)) 2^-s) =
    /// (floor(P 2^-(s-1)) + 1) >> 1 (P = a 2^(s-1) + b with 0 <= b < 2^(s-1): the fraction b
    /// cannot carry past the halving), and for s >= 33 floor(P 2^-(s-1)) = hi(P) >> (s - 33)
    /// (nested floors); the clamp to [`ACT_QMAX`] = 2^15 - 1 is the clamp of that quotient to
    /// 2 [`ACT_QMAX`]. For s - 1 = k < 32 (28 of the 140 neurons) the quotient is (hi(P) <<
    /// (32 - k)) | (lo(P) >> k) when hi(P) < 2^k, and at least 2^32 (so clamped) otherwise: 32-bit
    /// shifts again (with [`quantize_input`]'s conversion through f32 the bound stage went from
    /// 17.5k to 15.5k instructions). Equal to the i64 form for every input (tests).
    #[inline]
    pub fn relu_requantize(self, acc: i32) -> i16 {
        if acc <= 0 || self.mult <= 0 {
            return 0;
        }
        let shift = u32::from(self.shift).clamp(1, 62);
        let p = u64::from(acc as u32) * u64::from(self.mult as u32);
        let (hi, lo) = ((p >> 32) as u32, p as u32);
        let cap = 2 * ACT_QMAX as u32;
        let half = if shift >= 33 {
            hi >> (shift - 33)
        } else {
            let k = shift - 1;
            if k == 0 {
                if hi == 0 {
                    lo
                } else {
                    cap
                }
            } else if hi >> k != 0 {
                cap
            } else {
                (hi << (32 - k)) | (lo >> k)
            }
        };
        ((half.min(cap) + 1) >> 1) as i16
    }
}

/// A hidden layer of the quantized network: y = requant(ReLU(W x + b)), W int8 per output channel,
/// x and y int16.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layer<const I: usize, const O: usize> {
    /// Weights W_q\[o\]\[i\] = round(W\[o\]\[i\] s_in\[i\] / s_w\[o\]) (the input scales folded
    /// in).
    pub weights: [[i8; I]; O],
    /// Bias in accumulator units, round(b\[o\] / s_w\[o\]) (|bias| < [`BIAS_LIMIT`]).
    pub bias: [i32; O],
    /// m\[o\] = s_w\[o\] / s_out\[o\].
    pub requant: [Requant; O],
}

impl<const I: usize, const O: usize> Layer<I, O> {
    /// i32 accumulation sum_i W_q\[o\]\[i\] x\[i\] + b_q\[o\] of the int16 codes `x` (the network
    /// input or the previous layer's activations), then ReLU and requantization to int16.
    #[inline]
    pub fn forward(&self, x: &[i16; I]) -> [i16; O] {
        let mut y = [0i16; O];
        // Four output channels per pass over x (each activation loaded once for all four:
        // ~1/3 fewer instructions on the Cortex-M4F), then the rest one by one; integer sums,
        // so the order changes nothing.
        let mut o = 0;
        while o + 3 < O {
            // The weights as data, not folded into the code as immediates (black_box): the
            // dual multiply-accumulates of `mac4` take four of them per load.
            let w = core::hint::black_box(&self.weights);
            let acc = dot_rows([&w[o], &w[o + 1], &w[o + 2], &w[o + 3]], x);
            for (j, a) in acc.iter().enumerate() {
                y[o + j] = self.requant[o + j].relu_requantize(a.saturating_add(self.bias[o + j]));
            }
            o += 4;
        }
        while o < O {
            y[o] = self.requant[o]
                .relu_requantize(dot(&self.weights[o], x).saturating_add(self.bias[o]));
            o += 1;
        }
        y
    }
}

/// sum_i a\[i\] b\[i\] in i32: |sum| <= I 127 32767 <= [`ACCUMULATOR_BOUND`] < 2^29 for the
/// network's fan-ins I <= [`HIDDEN2`].
#[inline]
fn dot<const I: usize>(a: &[i8; I], b: &[i16; I]) -> i32 {
    let [acc] = dot_rows([a], b);
    acc
}

/// [sum_i w_j\[i\] x\[i\] for the R rows w_j] in one pass over x: four inputs at a time
/// ([`mac4`], x's pairs packed once for all rows), the last I mod 4 one by one. Integer sums:
/// exact in any order. Indexed by constants and the quad's offset (no slice iterators): the
/// offsets are in range by construction, so there are no bounds checks, and the R row pointers
/// and accumulators stay in registers (with one `chunks_exact` iterator per row the 100-input
/// layer spilled them, ~70 instructions per quad and four rows against ~30).
#[inline]
fn dot_rows<const R: usize, const I: usize>(w: [&[i8; I]; R], x: &[i16; I]) -> [i32; R] {
    let mut acc = [0i32; R];
    let pair = |lo: i16, hi: i16| u32::from(lo as u16) | (u32::from(hi as u16) << 16);
    let quads = I / 4;
    for q in 0..quads {
        let b = 4 * q;
        let (x02, x13) = (pair(x[b], x[b + 2]), pair(x[b + 1], x[b + 3]));
        for (a, row) in acc.iter_mut().zip(w) {
            let packed = u32::from_le_bytes([
                row[b] as u8,
                row[b + 1] as u8,
                row[b + 2] as u8,
                row[b + 3] as u8,
            ]);
            *a = mac4(*a, packed, x02, x13);
        }
    }
    for (a, row) in acc.iter_mut().zip(w) {
        for i in 4 * quads..I {
            *a += i32::from(row[i]) * i32::from(x[i]);
        }
    }
    acc
}

/// acc + w_0 x_0 + w_1 x_1 + w_2 x_2 + w_3 x_3 for the int8 weights w packed little-endian in
/// `w` (w_0 in the low byte) and the int16 inputs packed as `x02` = (x_0, x_2) and `x13` =
/// (x_1, x_3) (low half first). On a hard-float ARM target (the Cortex-M4F: ARMv7E-M, whose DSP
/// extension has these instructions) SXTB16 unpacks (w_0, w_2) and (w_1, w_3) and two SMLADs
/// (dual 16 x 16 multiply-accumulate) add the products: 5 instructions with the load for 4
/// products; elsewhere the same integer sum in Rust. No sum overflows (|acc| <=
/// [`ACCUMULATOR_BOUND`] < 2^29), so both give the same bits.
#[inline(always)]
fn mac4(acc: i32, w: u32, x02: u32, x13: u32) -> i32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        let out: i32;
        // SAFETY: four register-only instructions, no memory and no stack; SMLAD may set the
        // sticky Q flag on overflow (never here, see above), which nothing reads.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "sxtb16 {t0}, {w}",
                "sxtb16 {t1}, {w}, ror #8",
                "smlad {acc}, {t0}, {x02}, {acc}",
                "smlad {acc}, {t1}, {x13}, {acc}",
                w = in(reg) w,
                x02 = in(reg) x02,
                x13 = in(reg) x13,
                t0 = out(reg) _,
                t1 = out(reg) _,
                acc = inout(reg) acc => out,
                options(pure, nomem, nostack)
            );
        }
        out
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        let [w0, w1, w2, w3] = w.to_le_bytes().map(|b| i32::from(b as i8));
        let lo = |v: u32| i32::from(v as u16 as i16);
        let hi = |v: u32| i32::from((v >> 16) as u16 as i16);
        acc + w0 * lo(x02) + w2 * hi(x02) + w1 * lo(x13) + w3 * hi(x13)
    }
}

/// The output layer: ln ratio = `offset` + `scale` (w_q . x + b_q), x the int16 activations of the
/// last hidden layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputLayer<const I: usize> {
    /// Weights, one int8 scale for the single output.
    pub weights: [i8; I],
    /// Bias in accumulator units.
    pub bias: i32,
    /// ln ratio per accumulator unit (target std x s_w).
    pub scale: f32,
    /// ln ratio at accumulator 0: the target mean.
    pub offset: f32,
}

/// The quantized network of the bound: int8 weights, int16 activations (see the module docs for
/// the arithmetic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuantizedNet {
    /// Input normalization (inputs enter as int16 round(32767 z)).
    pub normalization: Normalization,
    /// What the output is relative to.
    pub reference: Reference,
    /// 13 -> 20.
    pub layer1: Layer<INPUTS, HIDDEN1>,
    /// 20 -> 100.
    pub layer2: Layer<HIDDEN1, HIDDEN2>,
    /// 100 -> 20.
    pub layer3: Layer<HIDDEN2, HIDDEN3>,
    /// 20 -> 1.
    pub output: OutputLayer<HIDDEN3>,
    /// The calibrated margin per distance band.
    pub margin: Margin,
}

impl QuantizedNet {
    /// The output accumulator for the int16 inputs `x` (32767 z rounded).
    pub fn accumulate(&self, x: &[i16; INPUTS]) -> i32 {
        let a1 = self.layer1.forward(x);
        let a2 = self.layer2.forward(&a1);
        let a3 = self.layer3.forward(&a2);
        dot(&self.output.weights, &a3).saturating_add(self.output.bias)
    }
}

/// The int16 code round(32767 z) of a normalized input z in \[-1, 1\] (input scale 1/32767).
/// The rounded value, an integer of at most 15 bits, is converted through `f32` (exact in both
/// scalars): through `f64` the Cortex-M4F took five soft-float calls per input.
pub fn quantize_input<T: Real>(z: T) -> i16 {
    let m = T::lit(f64::from(INPUT_QMAX));
    let q: f32 = nalgebra::convert_unchecked((z * m).round().at_least(-m).at_most(m));
    q as i16
}

impl<T: Real> RelativeBoundModel<T> for QuantizedNet {
    fn normalization(&self) -> &Normalization {
        &self.normalization
    }

    fn reference(&self) -> Reference {
        self.reference
    }

    fn margin(&self) -> Margin {
        self.margin
    }

    fn log_ratio(&self, z: &[T; INPUTS]) -> T {
        let mut x = [0i16; INPUTS];
        for (q, zi) in x.iter_mut().zip(z.iter()) {
            *q = quantize_input(*zi);
        }
        let acc = self.accumulate(&x);
        T::lit(f64::from(self.output.offset))
            + T::lit(f64::from(self.output.scale)) * T::lit(f64::from(acc))
    }
}

/// ||h^_be||^2 = beta0^2 M_b^t / d^_e^2 (eq. PredictedChannel), d^_e = |q_e - q_b|.
///
/// Errors: [`Error::DegenerateGeometry`] when the positions coincide, [`Error::NonFinite`].
pub fn predicted_gain<T: Real>(
    params: &Params<T>,
    q_e: &Vector3<T>,
    q_b: &Vector3<T>,
) -> Result<T, Error> {
    let d2 = finite((q_e - q_b).norm_squared(), "predicted E-UAV distance")?;
    let dmin = T::lit(MIN_DISTANCE_M);
    if d2 < dmin * dmin {
        return Err(Error::DegenerateGeometry);
    }
    Ok(params.beta0 * params.beta0 * T::lit(M_TX as f64) / d2)
}

/// First-order relative error r0 = E||J v||^2 / ||h||^2 = tr(G C) of the channel h_be(q_e) =
/// beta0 / d a(u, v) (eq. EffectiveChannel) for a position error v ~ N(0, C), J = dh/dq_e and G =
/// Re(J^H J) / ||h||^2:
///
/// ```text
/// G_kl = n_k n_l / d^2 + pi^2 (E[i^2] u_k u_l + E[j^2] v_k v_l + E[i] E[j] (u_k v_l + v_k u_l)),
/// ```
///
/// with n = (q_e - q_b) / d, u_k = du/dq_k = (delta_kx - u n_k) / d, v_k = (delta_ky - v n_k) / d
/// and the moments of the element indices i < M_x, j < M_y of the UPA (the amplitude and phase
/// parts of dh are orthogonal, so no amplitude-phase term). `cov` is used as given (symmetric;
/// [`covariance`] checks one); a negative value (a matrix that is not semidefinite along G) is
/// returned as 0.
pub fn first_order_ratio<T: Real>(
    q_e: &Vector3<T>,
    cov: &Matrix3<T>,
    q_b: &Vector3<T>,
) -> Result<T, Error> {
    let dq = q_e - q_b;
    let d = finite(dq.norm_squared().root(), "predicted E-UAV distance")?;
    if d < T::lit(MIN_DISTANCE_M) {
        return Err(Error::DegenerateGeometry);
    }
    let n = dq / d;
    let moments = |m: usize| {
        let m = m as f64;
        ((m - 1.0) / 2.0, (m - 1.0) * (2.0 * m - 1.0) / 6.0)
    };
    let (ei, ei2) = moments(TX_ROWS);
    let (ej, ej2) = moments(TX_COLS);
    let (ei2, ej2, eij) = (T::lit(ei2), T::lit(ej2), T::lit(ei * ej));
    let pi2 = T::pi() * T::pi();
    let unit = |axis: usize, k: usize| if axis == k { T::one() } else { T::zero() };
    let u = Vector3::from_fn(|k, _| (unit(0, k) - n.x * n[k]) / d);
    let v = Vector3::from_fn(|k, _| (unit(1, k) - n.y * n[k]) / d);
    let amp = n / d;
    let mut r = T::zero();
    for k in 0..3 {
        for l in 0..3 {
            let g = amp[k] * amp[l]
                + pi2 * (ei2 * u[k] * u[l] + ej2 * v[k] * v[l] + eij * (u[k] * v[l] + v[k] * u[l]));
            r += cov[(k, l)] * g;
        }
    }
    Ok(r.at_least(T::zero()))
}

/// The reference value of `reference` (see [`Reference`]) for the covariance `cov`.
pub fn reference_value<T: Real>(
    reference: Reference,
    params: &Params<T>,
    q_e: &Vector3<T>,
    cov: &Matrix3<T>,
    q_b: &Vector3<T>,
) -> Result<T, Error> {
    let gain = predicted_gain(params, q_e, q_b)?;
    Ok(match reference {
        Reference::ChannelGain => gain,
        Reference::FirstOrder => gain * first_order_ratio(q_e, cov, q_b)?,
        Reference::Saturated => {
            let r0 = first_order_ratio(q_e, cov, q_b)?;
            gain * r0 / (T::one() + r0)
        }
    })
}

/// sigma_h^2 by `model`: reference k exp(model(z) + ln c(d^_e)), with the reference evaluated at
/// the scaled covariance C / k and the margin at the predicted distance d^_e = |q_e - q_b| (see
/// the module docs). `input` says what the network is fed: the covariance `cov` with the margin,
/// or ([`BoundInput::Paper`]) its diagonal alone and no margin.
///
/// Errors: those of [`features`] and [`predicted_gain`]; [`Error::NonFinite`] if the result
/// overflows.
pub fn error_bound_with<T: Real, M: RelativeBoundModel<T> + ?Sized>(
    model: &M,
    params: &Params<T>,
    q_e: &Vector3<T>,
    cov: &Matrix3<T>,
    q_b: &Vector3<T>,
    input: BoundInput,
) -> Result<T, Error> {
    let checked = covariance(cov)?;
    let (c, margin) = match input {
        BoundInput::Covariance => (
            checked,
            model.margin().ln_at((q_e - q_b).norm_squared().root()),
        ),
        BoundInput::Paper => (Matrix3::from_diagonal(&checked.diagonal()), T::zero()),
    };
    let f = normalized(model.normalization(), q_e, &c, q_b)?;
    let k = f.variance_scale;
    let reference = reference_value(model.reference(), params, q_e, &(c / k), q_b)?;
    finite(
        reference * k * (model.log_ratio(&f.z) + margin).exp(),
        "channel error bound",
    )
}

/// sigma_h^2 by the committed quantized network [`weights::NET`] for the predicted E-UAV position
/// `q_e`, its position covariance `cov` (on board the position block of C_e\[n|n-1\],
/// [`crate::tracking::Tracker::bound_covariance`]) and the planned I-UAV position `q_b` (Fig.
/// ChannelPredictModel), fed as `input` says.
pub fn error_bound<T: Real>(
    params: &Params<T>,
    q_e: &Vector3<T>,
    cov: &Matrix3<T>,
    q_b: &Vector3<T>,
    input: BoundInput,
) -> Result<T, Error> {
    error_bound_with(&weights::NET, params, q_e, cov, q_b, input)
}

#[cfg(test)]
mod tests;

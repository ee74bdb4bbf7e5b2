//! Training data of the error-bound DNN (Section III-B, eq. TrainingData), with correlated
//! covariances.
//!
//! Episode i: the I-UAV q_b^i and the E-UAV q_e^i in the flight box \[q_min, q_max\], a position
//! covariance C^i ([`super::covariance`]; the paper: diagonal, the variances uniform in \[0,
//! var_max\], var_max = 10 m^2), J imperfect predictions q^_e^{ij} = q_e^i + v^{ij}, v^{ij} ~
//! N(0, C^i) (drawn as L z, L L^T = C^i, [`super::covariance::factor`]). With h^i = h_be(q_e^i) (eq.
//! EffectiveChannel) and h^^{ij} = h_be(q^_e^{ij}) (eq. PredictedChannel), both
//! `isnc_core::channel::los` from q_b^i, the label is
//!
//! ```text
//! sigma~^2_i = max_j || h^i - h^^{ij} ||^2.
//! ```
//!
//! Randomness: episode i of a set draws from its own ChaCha8 stream (seed, stream = set << 32 | i),
//! so generation is parallel (rayon) and reproducible independent of the thread count.
//!
//! **Stratified sampling** ([`Sampling::Stratified`], the default of `isnc train`): the paper's
//! uniform draws rarely reach where the bound matters on board, and never its covariances. The
//! E-UAV is within 20 m of the I-UAV in ~0.3 % of uniform episodes (where the label is largest
//! relative to the channel), so a quarter of the episodes (index i mod 4 = 2) put it at a
//! log-uniform distance in \[[`CLOSE_MIN_M`], 100\] m of the I-UAV; and the covariance is of
//! kind `KINDS[(i / 4) mod 4]` (the paper's diagonal, log-uniform diagonal, rotated, along the
//! line of sight: a quarter each, crossed with the distance strata). [`Band`] names the strata
//! `isnc check bound` reports coverage for.

use super::covariance::{factor, rotation, with_largest_variance, Kind, KINDS};
use crate::Result;
use isnc_core::bound::MARGIN_EDGES_M;
use isnc_core::channel::los;
use isnc_core::params::Params;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The paper's upper end of the sampled prediction variances (m^2).
pub const PAPER_VAR_MAX: f64 = 10.0;

/// The inputs of one query of the bound: (position covariance C, q_e, q_b).
pub type Inputs = (Matrix3<f64>, Vector3<f64>, Vector3<f64>);

/// Which disjoint random stream a set of episodes draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The training set.
    Train = 0,
    /// The held-out set of `isnc check bound`.
    HeldOut = 1,
    /// Fresh single draws of the coverage check.
    Coverage = 2,
    /// Network initialization and minibatch shuffling.
    Training = 3,
    /// Extra inputs (no labels) of the int8 activation calibration.
    Calibration = 4,
    /// The per-band coverage episodes of `isnc check bound` (band b: index b << 24 | i).
    BandHeldOut = 5,
    /// The per-band episodes the margin is calibrated on (`super::margin`), disjoint from
    /// [`Stream::BandHeldOut`].
    BandCalibration = 6,
}

/// How the training episodes are drawn (recorded in the model file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// The paper's: both UAVs uniform, the covariance diagonal with uniform variances.
    #[default]
    Paper,
    /// By episode index i: i mod 4 = 2 the E-UAV near the I-UAV, else uniform; the covariance of
    /// kind `KINDS[(i / 4) mod 4]` (module docs).
    Stratified,
}

/// The smallest E-UAV distance of the close-range strata (m): half the paper's safety distance
/// d_min = 10 m (the planned distance to the *predicted* E-UAV may fall below d_min).
pub const CLOSE_MIN_M: f64 = 5.0;
/// The largest distance of the close-range training stratum (m).
pub const CLOSE_MAX_M: f64 = 100.0;

/// A stratum of the coverage check: a range of the distance |q_e - q_b| or of the largest
/// variance max_k c_kk (the covariance's kind drawn uniformly from [`KINDS`]), or one kind of
/// covariance (the positions as the paper's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Band {
    /// lo <= |q_e - q_b| < hi (m); `hi` infinite: beyond `lo` anywhere in the box.
    Distance {
        /// Lower end (m).
        lo: f64,
        /// Upper end (m).
        hi: f64,
    },
    /// lo <= max_k c_kk < hi (m^2), drawn log-uniform if `log`, else uniform.
    Variance {
        /// Lower end (m^2).
        lo: f64,
        /// Upper end (m^2).
        hi: f64,
        /// Log-uniform draw of the largest variance.
        log: bool,
    },
    /// Covariances of one kind.
    Shape(Kind),
}

/// The bands of `isnc check bound`. Distance: below 20 m (from [`CLOSE_MIN_M`]), 20-50, 50-100
/// and beyond 100 m (issue 14), the bands of the calibrated margin
/// (`isnc_core::bound::MARGIN_EDGES_M`). Largest variance: 1e-3..0.1 m^2 and 0.1..1 m^2 (small
/// covariances), 1..10 m^2 (the rest of the paper's range, where the tracker's transverse
/// variance mostly is) and 10..25 m^2 (beyond the training range: the first slots, C_e\[0\] = 25
/// I, and the far slots, served by the covariance scaling of `isnc_core::bound`). Then each kind
/// of covariance ([`KINDS`]).
pub const BANDS: [Band; 12] = [
    Band::Distance {
        lo: CLOSE_MIN_M,
        hi: MARGIN_EDGES_M[0],
    },
    Band::Distance {
        lo: MARGIN_EDGES_M[0],
        hi: MARGIN_EDGES_M[1],
    },
    Band::Distance {
        lo: MARGIN_EDGES_M[1],
        hi: MARGIN_EDGES_M[2],
    },
    Band::Distance {
        lo: MARGIN_EDGES_M[2],
        hi: f64::INFINITY,
    },
    Band::Variance {
        lo: 1e-3,
        hi: 0.1,
        log: true,
    },
    Band::Variance {
        lo: 0.1,
        hi: 1.0,
        log: true,
    },
    Band::Variance {
        lo: 1.0,
        hi: 10.0,
        log: false,
    },
    Band::Variance {
        lo: 10.0,
        hi: 25.0,
        log: false,
    },
    Band::Shape(KINDS[0]),
    Band::Shape(KINDS[1]),
    Band::Shape(KINDS[2]),
    Band::Shape(KINDS[3]),
];

impl Band {
    /// A short name for reports, e.g. `d<20m`, `d=20..50m`, `var=0.1..1`, `line-of-sight`.
    pub fn name(&self) -> String {
        match *self {
            Band::Distance { hi, .. } if hi <= 20.0 => format!("d<{hi}m"),
            Band::Distance { lo, hi } if hi.is_infinite() => format!("d>{lo}m"),
            Band::Distance { lo, hi } => format!("d={lo}..{hi}m"),
            Band::Variance { lo, hi, .. } => format!("var={lo}..{hi}"),
            Band::Shape(kind) => kind.name().to_string(),
        }
    }

    /// Draws the inputs (C, q_e, q_b) of one episode of the band.
    pub fn draw(&self, domain: &Domain, r: &mut ChaCha8Rng) -> Inputs {
        let q_b = domain.uniform_point(r);
        let mut q_e = domain.uniform_point(r);
        match *self {
            Band::Distance { lo, hi } => {
                if hi.is_finite() {
                    q_e = near(domain, r, &q_b, |r| r.gen_range(lo..hi));
                } else {
                    // Rejection from the uniform draw; the box is 707 m across, so > 100 m is
                    // the common case and 64 tries always suffice in practice.
                    for _ in 0..64 {
                        if (q_e - q_b).norm() >= lo {
                            break;
                        }
                        q_e = domain.uniform_point(r);
                    }
                }
                (any_kind(domain, r, &q_e, &q_b), q_e, q_b)
            }
            Band::Variance { lo, hi, log } => {
                let top = if log {
                    (r.gen_range(lo.ln()..hi.ln())).exp()
                } else {
                    r.gen_range(lo..hi)
                };
                let c = any_kind(domain, r, &q_e, &q_b);
                (with_largest_variance(&c, top), q_e, q_b)
            }
            Band::Shape(kind) => (kind.draw(r, domain.var_max, &q_e, &q_b), q_e, q_b),
        }
    }

    /// Whether the inputs fall in the band (a kind's band holds any covariance).
    pub fn contains(&self, c: &Matrix3<f64>, q_e: &Vector3<f64>, q_b: &Vector3<f64>) -> bool {
        match *self {
            Band::Distance { lo, hi } => {
                let d = (q_e - q_b).norm();
                d >= lo && d < hi
            }
            Band::Variance { lo, hi, .. } => {
                let m = c.diagonal().max();
                m >= lo && m < hi
            }
            Band::Shape(_) => true,
        }
    }
}

/// A covariance of a kind drawn uniformly from [`KINDS`].
fn any_kind(
    domain: &Domain,
    r: &mut ChaCha8Rng,
    q_e: &Vector3<f64>,
    q_b: &Vector3<f64>,
) -> Matrix3<f64> {
    let kind = KINDS[r.gen_range(0..KINDS.len())];
    kind.draw(r, domain.var_max, q_e, q_b)
}

/// A point at distance `distance(r)` from `q_b` in a uniform direction, inside the box: up to 64
/// directions are tried, then the last is clamped into the box (which may shorten it).
fn near(
    domain: &Domain,
    r: &mut ChaCha8Rng,
    q_b: &Vector3<f64>,
    distance: impl Fn(&mut ChaCha8Rng) -> f64,
) -> Vector3<f64> {
    let d = distance(r);
    let mut q = *q_b;
    for _ in 0..64 {
        let u = Vector3::from_fn(|_, _| StandardNormal.sample(r)).normalize();
        q = q_b + u * d;
        if (0..3).all(|k| q[k] >= domain.q_min[k] && q[k] <= domain.q_max[k]) {
            return q;
        }
    }
    Vector3::from_fn(|k, _| q[k].clamp(domain.q_min[k], domain.q_max[k]))
}

/// The ChaCha8 generator of item `index` in `stream` under `seed`.
pub fn rng(seed: u64, stream: Stream, index: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(((stream as u64) << 32) | index);
    r
}

/// The sampling domain of the episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Lower corner of the flight box (m).
    pub q_min: Vector3<f64>,
    /// Upper corner of the flight box (m).
    pub q_max: Vector3<f64>,
    /// The largest eigenvalue of the drawn covariances (m^2; the paper: its variances are
    /// uniform in \[0, var_max\]).
    pub var_max: f64,
    /// beta0 of the channel (amplitude gain at 1 m).
    pub beta0: f64,
}

impl Domain {
    /// The paper's domain: Table I's box and beta0, variances in \[0, 10\] m^2.
    pub fn paper(params: &Params<f64>) -> Self {
        Self {
            q_min: params.q_min,
            q_max: params.q_max,
            var_max: PAPER_VAR_MAX,
            beta0: params.beta0,
        }
    }

    fn uniform_point(&self, rng: &mut ChaCha8Rng) -> Vector3<f64> {
        Vector3::from_fn(|i, _| rng.gen_range(self.q_min[i]..self.q_max[i]))
    }
}

/// One episode: the DNN input and the label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// The position covariance C (m^2).
    pub covariance: Matrix3<f64>,
    /// q_e^i (m).
    pub q_e: Vector3<f64>,
    /// q_b^i (m).
    pub q_b: Vector3<f64>,
    /// The label max_j ||h^i - h^^{ij}||^2.
    pub label: f64,
}

/// v ~ N(0, C) as L z for the factor L = [`factor`] of C.
pub fn position_error(rng: &mut ChaCha8Rng, l: &Matrix3<f64>) -> Vector3<f64> {
    let z: Vector3<f64> = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
    l * z
}

/// ||h_be(q_e) - h_be(q_e + v)||^2 from `q_b` for one position error v.
pub fn channel_error(
    beta0: f64,
    q_b: &Vector3<f64>,
    q_e: &Vector3<f64>,
    v: &Vector3<f64>,
) -> Result<f64> {
    let h = los(beta0, q_b, q_e)?;
    let h_hat = los(beta0, q_b, &(q_e + v))?;
    Ok((h - h_hat).norm_squared())
}

/// The label max_j ||h_be(q_e) - h_be(q_e + v_j)||^2 over the given position errors v_j.
pub fn label(
    beta0: f64,
    q_b: &Vector3<f64>,
    q_e: &Vector3<f64>,
    errors: impl IntoIterator<Item = Vector3<f64>>,
) -> Result<f64> {
    let h = los(beta0, q_b, q_e)?;
    let mut worst = 0.0f64;
    for v in errors {
        let h_hat = los(beta0, q_b, &(q_e + v))?;
        worst = worst.max((h - h_hat).norm_squared());
    }
    Ok(worst)
}

/// The inputs of training episode `index` under `sampling`, the first draws of its stream (module
/// docs): q_b, q_e uniform in the box, q_e moved near q_b (stratified, index mod 4 = 2), then the
/// covariance (the paper's diagonal, or under [`Sampling::Stratified`] of kind
/// `KINDS[(index / 4) mod 4]`).
fn draw_sampled(domain: &Domain, sampling: Sampling, index: u64, r: &mut ChaCha8Rng) -> Inputs {
    let q_b = domain.uniform_point(r);
    let mut q_e = domain.uniform_point(r);
    let kind = match sampling {
        Sampling::Paper => Kind::Diagonal,
        Sampling::Stratified => {
            if index % 4 == 2 {
                let (lo, hi) = (CLOSE_MIN_M.ln(), CLOSE_MAX_M.ln());
                q_e = near(domain, r, &q_b, |r| r.gen_range(lo..hi).exp());
            }
            KINDS[((index / 4) % KINDS.len() as u64) as usize]
        }
    };
    (kind.draw(r, domain.var_max, &q_e, &q_b), q_e, q_b)
}

/// Inputs (C, q_e, q_b) 0..count of `stream` that stress the domain's boundary, for the int8
/// activation calibration (a ReLU network's largest activations lie at the edges of its input
/// domain, which the training draws rarely reach): the covariance R diag(lambda) R^T with R the
/// identity or (in half of the draws) a uniform rotation and each eigenvalue 0, s or uniform in
/// \[0, s\] (1/3 each; singular covariances are the edge of the shape domain), s = 0, var_max or
/// uniform; each coordinate of either UAV is on a face of the box with probability 1/4, and in
/// half of the draws the E-UAV is within a log-uniform 1..100 m of the I-UAV per axis.
pub fn boundary_inputs(domain: &Domain, seed: u64, stream: Stream, count: usize) -> Vec<Inputs> {
    (0..count as u64)
        .map(|i| {
            let r = &mut rng(seed, stream, i);
            let s = match r.gen_range(0..3) {
                0 => 0.0,
                1 => domain.var_max,
                _ => r.gen_range(0.0..domain.var_max),
            };
            let lambda = Vector3::from_fn(|_, _| match r.gen_range(0..3) {
                0 => 0.0,
                1 => s,
                _ => r.gen_range(0.0..=s),
            });
            let c = if r.gen_bool(0.5) {
                let rot = rotation(r);
                rot * Matrix3::from_diagonal(&lambda) * rot.transpose()
            } else {
                Matrix3::from_diagonal(&lambda)
            };
            let point = |r: &mut ChaCha8Rng| {
                Vector3::from_fn(|k, _| match r.gen_range(0..8) {
                    0 => domain.q_min[k],
                    1 => domain.q_max[k],
                    _ => r.gen_range(domain.q_min[k]..domain.q_max[k]),
                })
            };
            let q_b = point(r);
            let q_e = if r.gen_bool(0.5) {
                point(r)
            } else {
                Vector3::from_fn(|k, _| {
                    let reach = 10f64.powf(r.gen_range(0.0..2.0));
                    let x = q_b[k] + r.gen_range(-reach..reach);
                    x.clamp(domain.q_min[k], domain.q_max[k])
                })
            };
            (c, q_e, q_b)
        })
        .collect()
}

/// The inputs (C, q_e, q_b) of episodes 0..count of `stream`, without their labels (the same
/// values as [`episodes`] gives, at no channel evaluation: the int8 calibration set).
pub fn inputs(
    domain: &Domain,
    sampling: Sampling,
    seed: u64,
    stream: Stream,
    count: usize,
) -> Vec<Inputs> {
    (0..count as u64)
        .map(|i| draw_sampled(domain, sampling, i, &mut rng(seed, stream, i)))
        .collect()
}

/// Episode `index` of `stream` with `draws` = J predictions, its inputs drawn by `sampling`.
pub fn episode(
    domain: &Domain,
    sampling: Sampling,
    seed: u64,
    stream: Stream,
    index: u64,
    draws: usize,
) -> Result<Episode> {
    let mut r = rng(seed, stream, index);
    let (covariance, q_e, q_b) = draw_sampled(domain, sampling, index, &mut r);
    let l = factor(&covariance);
    let errors: Vec<Vector3<f64>> = (0..draws).map(|_| position_error(&mut r, &l)).collect();
    let label = label(domain.beta0, &q_b, &q_e, errors)?;
    Ok(Episode {
        covariance,
        q_e,
        q_b,
        label,
    })
}

/// Episodes 0..count of `stream` in parallel, drawn by `sampling`; `progress` is called once per
/// finished episode.
pub fn episodes(
    domain: &Domain,
    sampling: Sampling,
    seed: u64,
    stream: Stream,
    count: usize,
    draws: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Episode>> {
    (0..count as u64)
        .into_par_iter()
        .map(|i| {
            let e = episode(domain, sampling, seed, stream, i, draws);
            progress();
            e
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_complex::Complex;

    /// The channel of eq. EffectiveChannel written out element by element: beta0 / d e^{-j pi (i u
    /// + j v)} with (u, v) = (dx, dy) / d, element (i, j) of the 4 x 4 UPA.
    fn direct_channel(beta0: f64, q_b: &Vector3<f64>, q: &Vector3<f64>) -> Vec<Complex<f64>> {
        let dq = q - q_b;
        let d = (dq.x * dq.x + dq.y * dq.y + dq.z * dq.z).sqrt();
        let mut h = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                let ph = -std::f64::consts::PI * (i as f64 * dq.x / d + j as f64 * dq.y / d);
                h.push(Complex::from_polar(beta0 / d, ph));
            }
        }
        h
    }

    #[test]
    fn label_matches_direct_computation() {
        let domain = Domain::paper(&Params::table_i());
        let mut r = ChaCha8Rng::seed_from_u64(11);
        for case in 0..20 {
            let q_b = domain.uniform_point(&mut r);
            // Some close-range cases, where the label is large.
            let q_e = if case % 4 == 0 {
                q_b + Vector3::new(3.0, -2.0, 1.5)
            } else {
                domain.uniform_point(&mut r)
            };
            let c = KINDS[case % 4].draw(&mut r, 10.0, &q_e, &q_b);
            let l = factor(&c);
            let errors: Vec<_> = (0..200).map(|_| position_error(&mut r, &l)).collect();
            let h = direct_channel(domain.beta0, &q_b, &q_e);
            let mut expect = 0.0f64;
            for v in &errors {
                let hh = direct_channel(domain.beta0, &q_b, &(q_e + v));
                let e: f64 = h.iter().zip(&hh).map(|(a, b)| (a - b).norm_sqr()).sum();
                expect = expect.max(e);
            }
            let got = label(domain.beta0, &q_b, &q_e, errors).unwrap();
            assert!(
                (got - expect).abs() <= 1e-9 * expect,
                "case {case}: {got} vs {expect}"
            );
        }
    }

    #[test]
    fn episodes_are_reproducible_in_the_box_and_in_parallel() {
        let domain = Domain::paper(&Params::table_i());
        for sampling in [Sampling::Paper, Sampling::Stratified] {
            let a = episodes(&domain, sampling, 5, Stream::Train, 64, 20, &|| {}).unwrap();
            let b: Vec<_> = (0..64)
                .map(|i| episode(&domain, sampling, 5, Stream::Train, i, 20).unwrap())
                .collect();
            assert_eq!(a, b);
            let inp = inputs(&domain, sampling, 5, Stream::Train, 64);
            for (e, (c, qe, qb)) in a.iter().zip(&inp) {
                assert_eq!((e.covariance, e.q_e, e.q_b), (*c, *qe, *qb));
            }
            let c = episodes(&domain, sampling, 5, Stream::HeldOut, 64, 20, &|| {}).unwrap();
            assert_ne!(a[0], c[0]);
            for e in &a {
                for i in 0..3 {
                    assert!(e.q_b[i] >= domain.q_min[i] && e.q_b[i] <= domain.q_max[i]);
                    assert!(e.q_e[i] >= domain.q_min[i] && e.q_e[i] <= domain.q_max[i]);
                }
                let ev = e.covariance.symmetric_eigenvalues();
                assert!(ev.min() >= -1e-12 && ev.max() <= 10.0, "{ev}");
                assert!(e.label > 0.0);
            }
        }
    }

    #[test]
    fn label_statistics_match_first_order_theory_far_away() {
        // Far from the I-UAV, E||dh||^2 ~ tr(J^H J C) with J the Jacobian of h_be(q_e): the mean
        // over correlated draws must match it (finite-difference Jacobian, independent of the
        // sampler and of the core's first-order ratio).
        let beta0 = Params::<f64>::table_i().beta0;
        let q_b = Vector3::new(100.0, 120.0, 80.0);
        let q_e = Vector3::new(400.0, 350.0, 55.0);
        let c = Matrix3::new(6.0, -4.0, 1.0, -4.0, 5.0, -0.5, 1.0, -0.5, 9.0);
        let col = |k: usize| -> Vec<Complex<f64>> {
            let mut dq = Vector3::zeros();
            dq[k] = 1e-4;
            let hp = direct_channel(beta0, &q_b, &(q_e + dq));
            let hm = direct_channel(beta0, &q_b, &(q_e - dq));
            hp.iter().zip(&hm).map(|(a, b)| (a - b) / 2e-4).collect()
        };
        let j = [col(0), col(1), col(2)];
        let mut trace = 0.0;
        for k in 0..3 {
            for l in 0..3 {
                let g: f64 = j[k].iter().zip(&j[l]).map(|(a, b)| (a.conj() * b).re).sum();
                trace += c[(k, l)] * g;
            }
        }
        let mut r = ChaCha8Rng::seed_from_u64(3);
        let n = 20_000;
        let l = factor(&c);
        let mut mean = 0.0;
        for _ in 0..n {
            let v = position_error(&mut r, &l);
            mean += channel_error(beta0, &q_b, &q_e, &v).unwrap() / n as f64;
        }
        assert!((mean / trace - 1.0).abs() < 0.03, "{mean} vs {trace}");
        // Ignoring the correlations (diag C) gives another error: the test sees them.
        let diag: f64 = (0..3)
            .map(|k| c[(k, k)] * j[k].iter().map(|a| a.norm_sqr()).sum::<f64>())
            .sum();
        assert!((diag / trace - 1.0).abs() > 0.1, "{diag} vs {trace}");
    }

    #[test]
    fn strata_and_bands_draw_what_they_claim() {
        let domain = Domain::paper(&Params::table_i());
        let n = 400;
        let s = inputs(&domain, Sampling::Stratified, 9, Stream::Train, n);
        let p = inputs(&domain, Sampling::Paper, 9, Stream::Train, n);
        for (i, (a, b)) in s.iter().zip(&p).enumerate() {
            let off =
                a.0.map_with_location(|i, j, x| if i == j { 0.0 } else { x.abs() });
            let diagonal = off.sum() == 0.0;
            let kind = KINDS[(i / 4) % 4];
            assert_eq!(
                diagonal,
                matches!(kind, Kind::Diagonal | Kind::LogDiagonal),
                "{i}"
            );
            if i % 4 == 2 {
                let d = (a.1 - a.2).norm();
                assert!(
                    (CLOSE_MIN_M - 1e-9..=CLOSE_MAX_M + 1e-9).contains(&d),
                    "{d}"
                );
                assert_eq!(a.2, b.2);
            } else if kind == Kind::Diagonal {
                // The uniform positions with the paper's covariance are the paper's draws.
                assert_eq!(a, b);
            }
        }
        // A quarter of the stratified episodes are within 100 m; of the paper's, few are within
        // 20 m (the reason for the strata).
        let close = |set: &[Inputs]| set.iter().filter(|e| (e.1 - e.2).norm() < 20.0).count();
        assert!(close(&s) >= n / 16, "{}", close(&s));
        assert!(close(&p) <= n / 50, "{}", close(&p));
        // Every band draws inside itself and inside the box, covariances with eigenvalues in
        // the range.
        for band in BANDS {
            let mut r = rng(3, Stream::BandHeldOut, 0);
            for _ in 0..200 {
                let (c, qe, qb) = band.draw(&domain, &mut r);
                assert!(
                    band.contains(&c, &qe, &qb),
                    "{} {c} {qe:?} {qb:?}",
                    band.name()
                );
                assert!(c.symmetric_eigenvalues().min() >= -1e-9, "{}", band.name());
                for k in 0..3 {
                    assert!(qe[k] >= domain.q_min[k] && qe[k] <= domain.q_max[k]);
                    assert!(qb[k] >= domain.q_min[k] && qb[k] <= domain.q_max[k]);
                }
            }
        }
    }
}

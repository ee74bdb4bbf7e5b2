//! Training data of the error-bound DNN (Section III-B, eq. TrainingData).
//!
//! Episode i: the I-UAV q_b^i and the E-UAV q_e^i uniform in the flight box \[q_min, q_max\], the
//! position variances (sigma_x^2, sigma_y^2, sigma_z^2) uniform in \[0, var_max\] (the paper: 10
//! m^2), J imperfect predictions q^_e^{ij} = q_e^i + v^{ij}, v^{ij} ~ N(0, diag(sigma^2)). With h^i
//! = h_be(q_e^i) (eq. EffectiveChannel) and h^^{ij} = h_be(q^_e^{ij}) (eq. PredictedChannel), both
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
//! uniform draws rarely reach where the bound matters on board. The E-UAV is within 20 m of the
//! I-UAV in ~0.3 % of uniform episodes (where the label is largest relative to the channel), and
//! all three variances are below 1 m^2 in 0.1 % (the tracker's steady state: 0.1-1 m position
//! error). So half of the episodes are the paper's, a quarter put the E-UAV at a log-uniform
//! distance in \[[`CLOSE_MIN_M`], 100\] m of the I-UAV, and a quarter draw each variance
//! log-uniform in \[1e-4 var_max, var_max\]. [`Band`] names the strata `isnc check bound` reports
//! coverage for.

use crate::Result;
use isnc_core::bound::MARGIN_EDGES_M;
use isnc_core::channel::los;
use isnc_core::params::Params;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The paper's upper end of the sampled prediction variances (m^2).
pub const PAPER_VAR_MAX: f64 = 10.0;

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
    /// The paper's: both UAVs and the variances uniform.
    #[default]
    Paper,
    /// By episode index i mod 4: 0, 1 the paper's; 2 the E-UAV near the I-UAV; 3 log-uniform
    /// variances (module docs).
    Stratified,
}

/// The smallest E-UAV distance of the close-range strata (m): half the paper's safety distance
/// d_min = 10 m (the planned distance to the *predicted* E-UAV may fall below d_min).
pub const CLOSE_MIN_M: f64 = 5.0;
/// The largest distance of the close-range training stratum (m).
pub const CLOSE_MAX_M: f64 = 100.0;
/// Smallest variance of the log-uniform stratum, relative to var_max.
pub const LOG_VARIANCE_MIN: f64 = 1e-4;

/// A stratum of the coverage check: a range of the distance |q_e - q_b| (the variances as the
/// paper's) or of the largest variance max_k sigma_k^2 (the positions as the paper's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Band {
    /// lo <= |q_e - q_b| < hi (m); `hi` infinite: beyond `lo` anywhere in the box.
    Distance {
        /// Lower end (m).
        lo: f64,
        /// Upper end (m).
        hi: f64,
    },
    /// lo <= max_k sigma_k^2 < hi (m^2), drawn log-uniform if `log`, else uniform.
    Variance {
        /// Lower end (m^2).
        lo: f64,
        /// Upper end (m^2).
        hi: f64,
        /// Log-uniform draw of the largest variance.
        log: bool,
    },
}

/// The bands of `isnc check bound`. Distance: below 20 m (from [`CLOSE_MIN_M`]), 20-50, 50-100
/// and beyond 100 m (issue 14), the bands of the calibrated margin (`isnc_core::bound::MARGIN_EDGES_M`). Largest variance: 1e-3..0.1 m^2 and 0.1..1 m^2 (the tracker's steady
/// state: position errors 0.03-1 m, README "Tracking"), 1..10 m^2 (the rest of the paper's
/// range) and 10..25 m^2 (beyond the training range, the first slots: C_e\[0\] = 25 I, served by
/// the variance scaling of `isnc_core::bound`).
pub const BANDS: [Band; 8] = [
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
];

impl Band {
    /// A short name for reports, e.g. `d<20m`, `d=20..50m`, `var=0.1..1`.
    pub fn name(&self) -> String {
        match *self {
            Band::Distance { hi, .. } if hi <= 20.0 => format!("d<{hi}m"),
            Band::Distance { lo, hi } if hi.is_infinite() => format!("d>{lo}m"),
            Band::Distance { lo, hi } => format!("d={lo}..{hi}m"),
            Band::Variance { lo, hi, .. } => format!("var={lo}..{hi}"),
        }
    }

    /// Draws the inputs (variances, q_e, q_b) of one episode of the band.
    pub fn draw(
        &self,
        domain: &Domain,
        r: &mut ChaCha8Rng,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        match *self {
            Band::Distance { lo, hi } => {
                let (variances, mut q_e, q_b) = draw_inputs(domain, r);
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
                (variances, q_e, q_b)
            }
            Band::Variance { lo, hi, log } => {
                let q_b = domain.uniform_point(r);
                let q_e = domain.uniform_point(r);
                let top = if log {
                    (r.gen_range(lo.ln()..hi.ln())).exp()
                } else {
                    r.gen_range(lo..hi)
                };
                // One axis (uniform) at the top, the others uniform below it.
                let axis = r.gen_range(0..3);
                let variances =
                    Vector3::from_fn(|k, _| if k == axis { top } else { top * r.gen::<f64>() });
                (variances, q_e, q_b)
            }
        }
    }

    /// Whether the inputs fall in the band.
    pub fn contains(
        &self,
        variances: &Vector3<f64>,
        q_e: &Vector3<f64>,
        q_b: &Vector3<f64>,
    ) -> bool {
        match *self {
            Band::Distance { lo, hi } => {
                let d = (q_e - q_b).norm();
                d >= lo && d < hi
            }
            Band::Variance { lo, hi, .. } => {
                let m = variances.max();
                m >= lo && m < hi
            }
        }
    }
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
    /// Variances are uniform in \[0, var_max\] (m^2).
    pub var_max: f64,
    /// beta0 of the channel (amplitude gain at 1 m).
    pub beta0: f64,
}

impl Domain {
    /// The paper's domain: Table I's box and beta0, variances in \[0, 10\].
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
    /// (sigma_x^2, sigma_y^2, sigma_z^2) (m^2).
    pub variances: Vector3<f64>,
    /// q_e^i (m).
    pub q_e: Vector3<f64>,
    /// q_b^i (m).
    pub q_b: Vector3<f64>,
    /// The label max_j ||h^i - h^^{ij}||^2.
    pub label: f64,
}

/// v ~ N(0, diag(variances)).
pub fn position_error(rng: &mut ChaCha8Rng, variances: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| {
        let n: f64 = StandardNormal.sample(rng);
        n * variances[i].sqrt()
    })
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

/// The DNN input of an episode, the first draws of its stream: q_b, q_e uniform in the box, then
/// the variances uniform in \[0, var_max\]. Returns (variances, q_e, q_b).
fn draw_inputs(domain: &Domain, r: &mut ChaCha8Rng) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let q_b = domain.uniform_point(r);
    let q_e = domain.uniform_point(r);
    let variances = Vector3::from_fn(|_, _| r.gen_range(0.0..domain.var_max));
    (variances, q_e, q_b)
}

/// The inputs of training episode `index` under `sampling` (module docs): the paper's draw, then
/// for the strata of [`Sampling::Stratified`] the E-UAV moved near the I-UAV (index mod 4 = 2) or
/// the variances redrawn log-uniform (index mod 4 = 3).
fn draw_sampled(
    domain: &Domain,
    sampling: Sampling,
    index: u64,
    r: &mut ChaCha8Rng,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let (mut variances, mut q_e, q_b) = draw_inputs(domain, r);
    if sampling == Sampling::Stratified {
        match index % 4 {
            2 => {
                let (lo, hi) = (CLOSE_MIN_M.ln(), CLOSE_MAX_M.ln());
                q_e = near(domain, r, &q_b, |r| r.gen_range(lo..hi).exp());
            }
            3 => {
                let lo = (LOG_VARIANCE_MIN * domain.var_max).ln();
                let hi = domain.var_max.ln();
                variances = Vector3::from_fn(|_, _| r.gen_range(lo..hi).exp());
            }
            _ => {}
        }
    }
    (variances, q_e, q_b)
}

/// Inputs (variances, q_e, q_b) 0..count of `stream` that stress the domain's boundary, for the
/// int8 activation calibration (a ReLU network's largest activations lie at the edges of its
/// input domain, which uniform draws rarely reach): each variance is 0, var_max or uniform (1/3
/// each), each coordinate of either UAV is on a face of the box with probability 1/4, and in half
/// of the draws the E-UAV is within a log-uniform 1..100 m of the I-UAV per axis.
pub fn boundary_inputs(
    domain: &Domain,
    seed: u64,
    stream: Stream,
    count: usize,
) -> Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
    (0..count as u64)
        .map(|i| {
            let r = &mut rng(seed, stream, i);
            let variances = Vector3::from_fn(|_, _| match r.gen_range(0..3) {
                0 => 0.0,
                1 => domain.var_max,
                _ => r.gen_range(0.0..domain.var_max),
            });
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
            (variances, q_e, q_b)
        })
        .collect()
}

/// The inputs (variances, q_e, q_b) of episodes 0..count of `stream`, without their labels (the
/// same values as [`episodes`] gives, at no channel evaluation: the int8 calibration set).
pub fn inputs(
    domain: &Domain,
    sampling: Sampling,
    seed: u64,
    stream: Stream,
    count: usize,
) -> Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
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
    let (variances, q_e, q_b) = draw_sampled(domain, sampling, index, &mut r);
    let errors: Vec<Vector3<f64>> = (0..draws)
        .map(|_| position_error(&mut r, &variances))
        .collect();
    let label = label(domain.beta0, &q_b, &q_e, errors)?;
    Ok(Episode {
        variances,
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
            let var = Vector3::new(r.gen_range(0.0..10.0), r.gen_range(0.0..10.0), 4.0);
            let errors: Vec<_> = (0..200).map(|_| position_error(&mut r, &var)).collect();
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
        let a = episodes(&domain, Sampling::Paper, 5, Stream::Train, 64, 20, &|| {}).unwrap();
        let b: Vec<_> = (0..64)
            .map(|i| episode(&domain, Sampling::Paper, 5, Stream::Train, i, 20).unwrap())
            .collect();
        assert_eq!(a, b);
        let inp = inputs(&domain, Sampling::Paper, 5, Stream::Train, 64);
        for (e, (v, qe, qb)) in a.iter().zip(&inp) {
            assert_eq!((e.variances, e.q_e, e.q_b), (*v, *qe, *qb));
        }
        let c = episodes(&domain, Sampling::Paper, 5, Stream::HeldOut, 64, 20, &|| {}).unwrap();
        assert_ne!(a[0], c[0]);
        for e in &a {
            for i in 0..3 {
                assert!(e.q_b[i] >= domain.q_min[i] && e.q_b[i] < domain.q_max[i]);
                assert!(e.q_e[i] >= domain.q_min[i] && e.q_e[i] < domain.q_max[i]);
                assert!(e.variances[i] >= 0.0 && e.variances[i] < 10.0);
            }
            assert!(e.label > 0.0);
        }
    }

    #[test]
    fn label_statistics_match_first_order_theory_far_away() {
        // Far from the I-UAV, E||dh||^2 ~ tr(J^H J Sigma) with J the Jacobian of h_be(q_e): the
        // mean over draws must match it (finite-difference Jacobian, independent of the sampler).
        let beta0 = Params::<f64>::table_i().beta0;
        let q_b = Vector3::new(100.0, 120.0, 80.0);
        let q_e = Vector3::new(400.0, 350.0, 55.0);
        let var = Vector3::new(2.0, 6.0, 9.0);
        let mut trace = 0.0;
        for k in 0..3 {
            let mut dq = Vector3::zeros();
            dq[k] = 1e-4;
            let hp = direct_channel(beta0, &q_b, &(q_e + dq));
            let hm = direct_channel(beta0, &q_b, &(q_e - dq));
            let col: f64 = hp
                .iter()
                .zip(&hm)
                .map(|(a, b)| ((a - b) / 2e-4).norm_sqr())
                .sum();
            trace += col * var[k];
        }
        let mut r = ChaCha8Rng::seed_from_u64(3);
        let n = 20_000;
        let mut mean = 0.0;
        for _ in 0..n {
            let v = position_error(&mut r, &var);
            mean += channel_error(beta0, &q_b, &q_e, &v).unwrap() / n as f64;
        }
        assert!((mean / trace - 1.0).abs() < 0.03, "{mean} vs {trace}");
    }

    #[test]
    fn strata_and_bands_draw_what_they_claim() {
        let domain = Domain::paper(&Params::table_i());
        let n = 400;
        let s = inputs(&domain, Sampling::Stratified, 9, Stream::Train, n);
        let p = inputs(&domain, Sampling::Paper, 9, Stream::Train, n);
        // The paper's strata are the paper's draws; the others are moved.
        for (i, (a, b)) in s.iter().zip(&p).enumerate() {
            match i % 4 {
                0 | 1 => assert_eq!(a, b),
                2 => {
                    let d = (a.1 - a.2).norm();
                    assert!(
                        (CLOSE_MIN_M - 1e-9..=CLOSE_MAX_M + 1e-9).contains(&d),
                        "{d}"
                    );
                    assert_eq!((a.0, a.2), (b.0, b.2));
                }
                _ => {
                    for v in a.0.iter() {
                        assert!(*v >= 1e-4 * 10.0 - 1e-12 && *v <= 10.0, "{v}");
                    }
                    assert_eq!((a.1, a.2), (b.1, b.2));
                }
            }
        }
        // A quarter of the stratified episodes are within 100 m; of the paper's, few are within
        // 20 m (the reason for the strata).
        let close = |set: &[(Vector3<f64>, Vector3<f64>, Vector3<f64>)]| {
            set.iter().filter(|e| (e.1 - e.2).norm() < 20.0).count()
        };
        assert!(close(&s) >= n / 16, "{}", close(&s));
        assert!(close(&p) <= n / 50, "{}", close(&p));
        // Every band draws inside itself and inside the box.
        for band in BANDS {
            let mut r = rng(3, Stream::BandHeldOut, 0);
            for _ in 0..200 {
                let (v, qe, qb) = band.draw(&domain, &mut r);
                assert!(
                    band.contains(&v, &qe, &qb),
                    "{} {v:?} {qe:?} {qb:?}",
                    band.name()
                );
                for k in 0..3 {
                    assert!(qe[k] >= domain.q_min[k] && qe[k] <= domain.q_max[k]);
                    assert!(qb[k] >= domain.q_min[k] && qb[k] <= domain.q_max[k]);
                }
            }
        }
    }
}

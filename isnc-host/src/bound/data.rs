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

use crate::Result;
use isnc_core::channel::los;
use isnc_core::params::Params;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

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
    seed: u64,
    stream: Stream,
    count: usize,
) -> Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
    (0..count as u64)
        .map(|i| draw_inputs(domain, &mut rng(seed, stream, i)))
        .collect()
}

/// Episode `index` of `stream` with `draws` = J predictions.
pub fn episode(
    domain: &Domain,
    seed: u64,
    stream: Stream,
    index: u64,
    draws: usize,
) -> Result<Episode> {
    let mut r = rng(seed, stream, index);
    let (variances, q_e, q_b) = draw_inputs(domain, &mut r);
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

/// Episodes 0..count of `stream` in parallel; `progress` is called once per finished episode.
pub fn episodes(
    domain: &Domain,
    seed: u64,
    stream: Stream,
    count: usize,
    draws: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<Episode>> {
    (0..count as u64)
        .into_par_iter()
        .map(|i| {
            let e = episode(domain, seed, stream, i, draws);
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
        let a = episodes(&domain, 5, Stream::Train, 64, 20, &|| {}).unwrap();
        let b: Vec<_> = (0..64)
            .map(|i| episode(&domain, 5, Stream::Train, i, 20).unwrap())
            .collect();
        assert_eq!(a, b);
        let inp = inputs(&domain, 5, Stream::Train, 64);
        for (e, (v, qe, qb)) in a.iter().zip(&inp) {
            assert_eq!((e.variances, e.q_e, e.q_b), (*v, *qe, *qb));
        }
        let c = episodes(&domain, 5, Stream::HeldOut, 64, 20, &|| {}).unwrap();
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
}

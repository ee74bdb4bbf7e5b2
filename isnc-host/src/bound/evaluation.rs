//! Held-out evaluation of the bound, float and int8 (`isnc check bound`).
//!
//! For held-out episode i with label sigma~^2_i (eq. TrainingData, a max over J draws):
//! * relative error |sigma^2_i - sigma~^2_i| / sigma~^2_i, averaged over episodes;
//! * int8 vs float: max_i |sigma^2_int8 - sigma^2_float| / sigma^2_float;
//! * coverage: the fraction of fresh single draws v ~ N(0, C_i) (an independent stream) with
//!   ||h_be(q_e) - h_be(q_e + v)||^2 <= sigma^2_i, the bounded-error model's promise;
//! * deployed coverage (a diagnostic): the same with the bound evaluated where the core evaluates
//!   it, at the prediction q_e + v (the truth q_e is unknown on board);
//! * coverage per band ([`evaluate_bands`]): the same fresh-draw coverage on episodes drawn inside
//!   each distance, variance and covariance-kind band of [`BANDS`] (`super::margin`), with the
//!   coverage of the paper's bound ([`BoundInput::Paper`]: fed diag C, no margin) against the
//!   same draws of N(0, C), and the bound's size against the actual error: the geometric mean of
//!   sigma_h^2 / ||Delta h||^2 over the draws.
//!
//! "int8" is the shipped quantized network (int8 weights, int16 activations).

use super::covariance::factor;
use super::data::{self, channel_error, position_error, Band, Domain, Episode, Stream, BANDS};
use super::margin::{band_episodes, bounds, coverage, BandEpisode};
use super::model::FloatModel;
use crate::error::Result;
use isnc_core::bound::{error_bound_with, predicted_gain, BoundInput, QuantizedNet};
use isnc_core::params::Params;
use rayon::prelude::*;

/// What `isnc check bound` measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Held-out episodes.
    pub episodes: usize,
    /// Mean relative error of the float bound against the label.
    pub rel_err_float: f64,
    /// Mean relative error of the int8 bound against the label.
    pub rel_err_int8: f64,
    /// Median relative error of the float bound.
    pub median_rel_err_float: f64,
    /// Largest relative deviation of the int8 bound from the float bound.
    pub int8_vs_float_max_rel: f64,
    /// Mean relative deviation of the int8 bound from the float bound.
    pub int8_vs_float_mean_rel: f64,
    /// Fraction of episodes whose float bound is below the label.
    pub under_label_float: f64,
    /// Coverage of fresh single draws by the float bound.
    pub coverage_float: f64,
    /// Coverage of fresh single draws by the int8 bound.
    pub coverage_int8: f64,
    /// Coverage with the bound evaluated at the prediction (int8, as on board).
    pub coverage_deployed_int8: f64,
    /// Index of the episode with the largest int8 vs float deviation.
    pub worst_episode: usize,
    /// Mean and standard deviation over the episodes of ln(float bound without its margin /
    /// label): the regression's bias and spread, margin aside.
    pub log_ratio: (f64, f64),
}

struct PerEpisode {
    log_ratio: f64,
    rel_f: f64,
    rel_q: f64,
    dev: f64,
    under: bool,
    cov_f: usize,
    cov_q: usize,
    cov_dep: usize,
    draws: usize,
    deployed: usize,
}

/// Evaluates both models on `heldout`; `fresh` single draws per episode for the coverage (the
/// deployed coverage uses the first `fresh / 10`).
pub fn evaluate(
    params: &Params<f64>,
    float: &FloatModel,
    int8: &QuantizedNet,
    heldout: &[Episode],
    seed: u64,
    fresh: usize,
) -> Result<Evaluation> {
    let beta0 = params.beta0;
    let per: Vec<PerEpisode> = heldout
        .par_iter()
        .enumerate()
        .map(|(i, e)| -> Result<PerEpisode> {
            let input = BoundInput::Covariance;
            let bf = error_bound_with(float, params, &e.q_e, &e.covariance, &e.q_b, input)?;
            let bq = error_bound_with(int8, params, &e.q_e, &e.covariance, &e.q_b, input)?;
            let mut rng = data::rng(seed, Stream::Coverage, i as u64);
            let (mut cov_f, mut cov_q, mut cov_dep) = (0, 0, 0);
            let deployed = fresh / 10;
            let l = factor(&e.covariance);
            for j in 0..fresh {
                let v = position_error(&mut rng, &l);
                let err = channel_error(beta0, &e.q_b, &e.q_e, &v)?;
                cov_f += usize::from(err <= bf);
                cov_q += usize::from(err <= bq);
                if j < deployed {
                    let q_pred = e.q_e + v;
                    let b = error_bound_with(int8, params, &q_pred, &e.covariance, &e.q_b, input)?;
                    cov_dep += usize::from(err <= b);
                }
            }
            let margin = float.margin_ln_at((e.q_e - e.q_b).norm());
            Ok(PerEpisode {
                log_ratio: (bf / e.label).ln() - margin,
                rel_f: (bf - e.label).abs() / e.label,
                rel_q: (bq - e.label).abs() / e.label,
                dev: (bq - bf).abs() / bf,
                under: bf < e.label,
                cov_f,
                cov_q,
                cov_dep,
                draws: fresh,
                deployed,
            })
        })
        .collect::<Result<_>>()?;
    let n = per.len().max(1) as f64;
    let draws = per.iter().map(|p| p.draws).sum::<usize>().max(1) as f64;
    let deployed = per.iter().map(|p| p.deployed).sum::<usize>().max(1) as f64;
    let mut rel: Vec<f64> = per.iter().map(|p| p.rel_f).collect();
    rel.sort_by(f64::total_cmp);
    let lr_mean = per.iter().map(|p| p.log_ratio).sum::<f64>() / n;
    let lr_var = per
        .iter()
        .map(|p| (p.log_ratio - lr_mean).powi(2))
        .sum::<f64>()
        / n;
    Ok(Evaluation {
        episodes: per.len(),
        rel_err_float: per.iter().map(|p| p.rel_f).sum::<f64>() / n,
        rel_err_int8: per.iter().map(|p| p.rel_q).sum::<f64>() / n,
        median_rel_err_float: rel.get(rel.len() / 2).copied().unwrap_or(f64::NAN),
        int8_vs_float_max_rel: per.iter().map(|p| p.dev).fold(0.0, f64::max),
        int8_vs_float_mean_rel: per.iter().map(|p| p.dev).sum::<f64>() / n,
        under_label_float: per.iter().filter(|p| p.under).count() as f64 / n,
        coverage_float: per.iter().map(|p| p.cov_f).sum::<usize>() as f64 / draws,
        coverage_int8: per.iter().map(|p| p.cov_q).sum::<usize>() as f64 / draws,
        coverage_deployed_int8: per.iter().map(|p| p.cov_dep).sum::<usize>() as f64 / deployed,
        worst_episode: per
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.dev.total_cmp(&b.1.dev))
            .map_or(0, |(i, _)| i),
        log_ratio: (lr_mean, lr_var.sqrt()),
    })
}

/// Coverage of one band of [`BANDS`] on the held-out band stream.
#[derive(Debug, Clone, PartialEq)]
pub struct BandCoverage {
    /// The band.
    pub band: Band,
    /// Its episodes.
    pub episodes: usize,
    /// Fresh draws per episode.
    pub draws: usize,
    /// Coverage of the fresh draws by the float bound.
    pub float: f64,
    /// Coverage of the fresh draws by the quantized (shipped) bound.
    pub int8: f64,
    /// Coverage of the same draws by the paper's bound (quantized, [`BoundInput::Paper`]: fed
    /// diag C, no margin).
    pub paper: f64,
    /// Mean of sigma_h^2 / ||h^_be||^2 (quantized): what the coverage costs.
    pub mean_relative_bound: f64,
    /// Geometric mean over the draws of sigma_h^2 / ||Delta h||^2 (quantized).
    pub bound_over_error: f64,
    /// The same for the paper's bound.
    pub paper_bound_over_error: f64,
}

/// The geometric mean over the episodes' draws of bound / error (draws of error 0 left out).
pub fn bound_over_error(episodes: &[BandEpisode], bounds: &[f64]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (e, b) in episodes.iter().zip(bounds) {
        for x in e.errors.iter().filter(|x| **x > 0.0) {
            sum += (b / x).ln();
            n += 1;
        }
    }
    (sum / n.max(1) as f64).exp()
}

/// Coverage per band ([`BANDS`]): `episodes` episodes of each band from [`Stream::BandHeldOut`]
/// (disjoint from the margin's calibration stream), `draws` fresh draws each.
pub fn evaluate_bands(
    params: &Params<f64>,
    float: &FloatModel,
    int8: &QuantizedNet,
    domain: &Domain,
    seed: u64,
    episodes: usize,
    draws: usize,
) -> Result<Vec<BandCoverage>> {
    (0..BANDS.len())
        .map(|b| {
            let eps = band_episodes(domain, seed, Stream::BandHeldOut, b, episodes, draws)?;
            let bf = bounds(params, float, &eps, BoundInput::Covariance)?;
            let bq = bounds(params, int8, &eps, BoundInput::Covariance)?;
            let bp = bounds(params, int8, &eps, BoundInput::Paper)?;
            let mut rel = 0.0;
            for (e, s) in eps.iter().zip(&bq) {
                rel += s / predicted_gain(params, &e.q_e, &e.q_b)?;
            }
            Ok(BandCoverage {
                band: BANDS[b],
                episodes,
                draws,
                float: coverage(&eps, &bf),
                int8: coverage(&eps, &bq),
                paper: coverage(&eps, &bp),
                mean_relative_bound: rel / eps.len().max(1) as f64,
                bound_over_error: bound_over_error(&eps, &bq),
                paper_bound_over_error: bound_over_error(&eps, &bp),
            })
        })
        .collect()
}

//! The calibrated margin of the bound and the per-band coverage it is calibrated for.
//!
//! The label of an episode is the largest of J = 1000 draws (eq. TrainingData), so a network that
//! regressed it exactly would cover a fresh single draw with probability J / (J + 1) = 0.999 on
//! average, and less wherever it regresses low. Coverage per band ([`BANDS`]) therefore needs a
//! margin c >= 1 on top of the regression: sigma_h^2 = c(d^_e) x the network's bound, one c per
//! distance band of the predicted E-UAV distance (`isnc_core::bound::Margin`; the distance bands
//! of [`BANDS`] are the margin's bands). With r = ||h_be(q_e) - h_be(q_e + v)||^2 / sigma_h^2 the
//! ratio of a fresh draw's error to the bound, the coverage at margin c is P(r <= c), and
//!
//! ```text
//! ln c_b = max(0, ln Q_b(MARGIN_TARGET)) + lift,   Q_b the empirical quantile of r in distance band b,
//! lift   = max(0, max_v ln Q_v(MARGIN_TARGET))     over the other bands v, r with the c_b applied,
//! ```
//!
//! i.e. each distance band gets what it needs, and all are lifted together if a variance or
//! covariance-kind band (which mixes distances) still falls short. Calibrated over [`MARGIN_EPISODES`] episodes x
//! [`MARGIN_DRAWS`] draws per band from [`Stream::BandCalibration`], disjoint from the held-out
//! stream `isnc check bound` measures on. The target 0.9995 leaves half of the 0.001 allowance
//! for the difference between calibration and held-out samples.

use super::covariance::factor;
use super::data::{self, channel_error, position_error, Band, Domain, Stream, BANDS};
use crate::error::{Error, Result};
use isnc_core::bound::{error_bound_with, BoundInput, Margin, RelativeBoundModel, MARGIN_EDGES_M};
use isnc_core::params::Params;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// Coverage the margin is calibrated to in every band (the check's threshold is 0.999).
pub const MARGIN_TARGET: f64 = 0.9995;
/// Calibration episodes per band.
pub const MARGIN_EPISODES: usize = 500;
/// Fresh draws per calibration episode.
pub const MARGIN_DRAWS: usize = 1000;

/// One band episode: its inputs and the channel errors of its fresh draws.
#[derive(Debug, Clone, PartialEq)]
pub struct BandEpisode {
    /// The position covariance C (m^2).
    pub covariance: Matrix3<f64>,
    /// q_e (m).
    pub q_e: Vector3<f64>,
    /// q_b (m).
    pub q_b: Vector3<f64>,
    /// ||h_be(q_e) - h_be(q_e + v_j)||^2 of the draws v_j ~ N(0, C).
    pub errors: Vec<f64>,
}

/// Episodes 0..`episodes` of band `band` (its index in [`BANDS`]) from `stream`, each with `draws`
/// fresh errors; episode i draws from the ChaCha8 stream (seed, stream, band << 24 | i).
pub fn band_episodes(
    domain: &Domain,
    seed: u64,
    stream: Stream,
    band: usize,
    episodes: usize,
    draws: usize,
) -> Result<Vec<BandEpisode>> {
    let b: &Band = BANDS.get(band).ok_or_else(|| Error::Argument {
        name: "band",
        message: format!("{band} is not a band index (< {})", BANDS.len()),
    })?;
    if episodes >= 1 << 24 {
        return Err(Error::Argument {
            name: "episodes",
            message: "at most 2^24 - 1 episodes per band".into(),
        });
    }
    (0..episodes as u64)
        .into_par_iter()
        .map(|i| {
            let r = &mut data::rng(seed, stream, ((band as u64) << 24) | i);
            let (covariance, q_e, q_b) = b.draw(domain, r);
            let l = factor(&covariance);
            let errors = (0..draws)
                .map(|_| {
                    let v = position_error(r, &l);
                    channel_error(domain.beta0, &q_b, &q_e, &v)
                })
                .collect::<Result<Vec<_>>>()?;
            Ok(BandEpisode {
                covariance,
                q_e,
                q_b,
                errors,
            })
        })
        .collect()
}

/// The bound of `model` fed as `input` says for each episode.
pub fn bounds(
    params: &Params<f64>,
    model: &(dyn RelativeBoundModel<f64> + Sync),
    episodes: &[BandEpisode],
    input: BoundInput,
) -> Result<Vec<f64>> {
    episodes
        .par_iter()
        .map(|e| {
            let b = error_bound_with(model, params, &e.q_e, &e.covariance, &e.q_b, input)?;
            Ok(b)
        })
        .collect()
}

/// The fraction of the episodes' draws with error <= the episode's bound.
pub fn coverage(episodes: &[BandEpisode], bounds: &[f64]) -> f64 {
    let (mut covered, mut total) = (0usize, 0usize);
    for (e, b) in episodes.iter().zip(bounds) {
        covered += e.errors.iter().filter(|x| **x <= *b).count();
        total += e.errors.len();
    }
    covered as f64 / total.max(1) as f64
}

/// The smallest ln c with P(error <= c bound) >= `target` over the episodes' draws (the empirical
/// quantile of error / bound; may be negative when the bound over-covers).
pub fn required_ln_margin(episodes: &[BandEpisode], bounds: &[f64], target: f64) -> f64 {
    let mut r: Vec<f64> = episodes
        .iter()
        .zip(bounds)
        .flat_map(|(e, b)| e.errors.iter().map(move |x| x / b))
        .collect();
    if r.is_empty() {
        return 0.0;
    }
    r.sort_by(f64::total_cmp);
    let k = ((target * r.len() as f64).ceil() as usize).clamp(1, r.len()) - 1;
    r[k].max(f64::MIN_POSITIVE).ln()
}

/// The margin calibration of one model.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// ln c per distance band (`isnc_core::bound::MARGIN_EDGES_M`), nearest first.
    pub margin_ln: [f64; MARGIN_BANDS],
    /// Per band (in [`BANDS`] order): the required ln margin and the coverage without margin.
    pub bands: Vec<(f64, f64)>,
}

/// The number of distance bands of the margin (the first [`MARGIN_BANDS`] of [`BANDS`]).
pub const MARGIN_BANDS: usize = MARGIN_EDGES_M.len() + 1;

/// Calibrates the margin of `model` (evaluated without margin) on [`Stream::BandCalibration`].
pub fn calibrate(
    params: &Params<f64>,
    domain: &Domain,
    model: &(dyn RelativeBoundModel<f64> + Sync),
    seed: u64,
) -> Result<Calibration> {
    let mut bands = Vec::with_capacity(BANDS.len());
    let mut sets = Vec::with_capacity(BANDS.len());
    for b in 0..BANDS.len() {
        let eps = band_episodes(
            domain,
            seed,
            Stream::BandCalibration,
            b,
            MARGIN_EPISODES,
            MARGIN_DRAWS,
        )?;
        let bs = bounds(params, model, &eps, BoundInput::Covariance)?;
        bands.push((
            required_ln_margin(&eps, &bs, MARGIN_TARGET),
            coverage(&eps, &bs),
        ));
        sets.push((eps, bs));
    }
    let mut margin_ln = [0.0; MARGIN_BANDS];
    for (m, band) in margin_ln.iter_mut().zip(&bands) {
        *m = band.0.max(0.0);
    }
    let lift = sets[MARGIN_BANDS..]
        .iter()
        .map(|(eps, bs)| {
            let with: Vec<f64> = eps
                .iter()
                .zip(bs)
                .map(|(e, b)| b * margin_ln[Margin::band((e.q_e - e.q_b).norm())].exp())
                .collect();
            required_ln_margin(eps, &with, MARGIN_TARGET)
        })
        .fold(0.0, f64::max);
    for m in &mut margin_ln {
        *m += lift;
    }
    Ok(Calibration { margin_ln, bands })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(errors: Vec<f64>) -> BandEpisode {
        BandEpisode {
            covariance: Matrix3::zeros(),
            q_e: Vector3::zeros(),
            q_b: Vector3::zeros(),
            errors,
        }
    }

    #[test]
    fn the_required_margin_is_the_quantile_of_error_over_bound() {
        // Errors 1..=1000 against a bound of 100 (ratio k / 100) and a bound of 10 for 1..=1000
        // (ratio k / 10): 2000 ratios, the 0.9995 quantile is the 1999th smallest.
        let a = ep((1..=1000).map(f64::from).collect());
        let b = ep((1..=1000).map(f64::from).collect());
        let eps = [a, b];
        let bounds = [100.0, 10.0];
        // Sorted ratios: the 1999th of {k/100} U {k/10} is 99.9 (the largest is 100).
        let ln = required_ln_margin(&eps, &bounds, 0.9995);
        assert!((ln - 99.9f64.ln()).abs() < 1e-12, "{}", ln.exp());
        // At that margin the coverage reaches the target, and just below it does not.
        let c = ln.exp() * (1.0 + 1e-9); // exp(ln x) is x to rounding
        let at: Vec<f64> = bounds.iter().map(|b| b * c).collect();
        assert!(coverage(&eps, &at) >= 0.9995);
        let below: Vec<f64> = bounds.iter().map(|b| b * c * 0.999).collect();
        assert!(coverage(&eps, &below) < 0.9995);
        // Coverage counts draws, not episodes: half of one episode covered.
        assert_eq!(coverage(&eps[..1], &[500.0]), 0.5);
    }
}

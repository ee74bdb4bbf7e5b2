//! The E-UAV motion model acquired from long-term measurements (eq. StateEvolution: Q_alpha
//! "can be acquired by the I-UAV based on long-term measurements"): `isnc fit-tracker`.
//!
//! 1. **Flights** ([`flights`]): closed-loop ISNC runs over generated GU layouts and world seeds
//!    disjoint from every evaluated one; per slot the I-UAV's own state, echo and transmitted
//!    beam, as the closed loop produced them.
//! 2. **Likelihood** ([`likelihood`]): each candidate configuration replayed through the core's
//!    filter over every flight, the sum of the echoes' predictive log-densities
//!    ln p(z\[n\] | z\[1..n-1\]) ([`isnc_core::tracking::Tracker::log_likelihood`]).
//! 3. **Maximum likelihood** per candidate family ([`models`]: the constant-velocity model in
//!    two parameterisations, the two-mode IMM and the same model in one filter, GPB1) by the Nelder-Mead simplex ([`nelder_mead`]) in
//!    log / logit coordinates.
//! 4. **Security** ([`security`]): each fitted candidate flies the same flights again as the
//!    closed loop's tracker; it qualifies only if no scheduled user leaks against the true
//!    wiretap channel (the presets must keep the uncovered rate <= 1e-5 per user-slot).
//! 5. **Choice** by the Bayesian information criterion BIC = k ln n - 2 ln L (k parameters, n
//!    echoes scored; the lowest wins) among the qualified candidates (if none qualifies, the
//!    lowest leakage rate), AIC = 2 k - 2 ln L reported beside it. Nothing else enters: no claim,
//!    no figure, no NEES (the NEES against the truth is reported as a check).
//!
//! [`report`] writes the result with its provenance (`models/tracker-fit.toml`, `.md`).

pub mod flights;
pub mod likelihood;
pub mod models;
pub mod nelder_mead;
pub mod report;
pub mod security;

use crate::error::Result;
use crate::scenario::Scenario;
use flights::Flight;
use isnc_core::tracking::TrackerConfig;
use likelihood::Score;
use models::Family;

/// Default number of flights.
pub const DEFAULT_FLIGHTS: usize = 48;

/// The minimiser's settings of the fit: a first simplex of a factor e^0.7 ~ 2 on each variance,
/// converged when the vertices agree to 0.05 in ln L and 0.1 in every coordinate (10 % of a
/// variance; the likelihood is flat in a variance far below what the echoes resolve).
pub const OPTIONS: nelder_mead::Options = nelder_mead::Options {
    step: 0.7,
    f_tol: 0.05,
    x_tol: 0.1,
    max_evals: 3000,
};

/// One family's maximum-likelihood fit.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateFit {
    /// The family.
    pub family: Family,
    /// The fitted values, in [`Family::parameters`]' order.
    pub values: Vec<f64>,
    /// The fitted values' parameters at an edge of their box.
    pub at_bound: Vec<&'static str>,
    /// The replay at the fitted values.
    pub score: Score,
    /// The replay at the start values (the shipped model).
    pub start_score: Score,
    /// Likelihood evaluations made.
    pub evaluations: usize,
    /// Whether the minimiser converged.
    pub converged: bool,
    /// The configuration fitted.
    pub config: TrackerConfig<f64>,
    /// Its leakage on the flights flown with it ([`security::check`]).
    pub leakage: security::Leakage,
}

impl CandidateFit {
    /// Number of parameters k.
    pub fn k(&self) -> usize {
        self.values.len()
    }

    /// AIC = 2 k - 2 ln L.
    pub fn aic(&self) -> f64 {
        2.0 * self.k() as f64 - 2.0 * self.score.log_likelihood
    }

    /// BIC = k ln n - 2 ln L, n the echoes scored.
    pub fn bic(&self) -> f64 {
        self.k() as f64 * (self.score.measurements.max(1) as f64).ln()
            - 2.0 * self.score.log_likelihood
    }
}

/// Values rounded to 4 significant digits: what the report and the presets hold, and what is
/// scored as the fit.
pub fn rounded(v: f64) -> f64 {
    format!("{v:.3e}").parse().unwrap_or(v)
}

/// Fits `family` on `flights` from `start` (values), keeping the rest of `base`. `progress` is
/// told (evaluations, best ln L so far) every 25 evaluations.
pub fn fit_family(
    family: Family,
    base: &TrackerConfig<f64>,
    flights: &[Flight],
    start: &[f64],
    progress: &mut dyn FnMut(usize, f64),
) -> Result<CandidateFit> {
    let params = family.parameters();
    let (lo, hi): (Vec<f64>, Vec<f64>) = params.iter().map(|p| p.kind.bounds()).unzip();
    let values = |c: &[f64]| -> Vec<f64> {
        params
            .iter()
            .zip(c)
            .map(|(p, x)| p.kind.to_value(*x))
            .collect()
    };
    let x0: Vec<f64> = params
        .iter()
        .zip(start)
        .map(|(p, v)| p.kind.to_coordinate(*v))
        .collect();
    let (mut evals, mut best) = (0usize, f64::NEG_INFINITY);
    let mut objective = |c: &[f64]| -> Result<f64> {
        let s = likelihood::score(&family.config(base, &values(c)), flights)?;
        evals += 1;
        // A candidate whose replay failed on an echo is not comparable: never the optimum.
        let ll = if s.errors > 0 {
            f64::NEG_INFINITY
        } else {
            s.log_likelihood
        };
        best = best.max(ll);
        if evals % 25 == 0 {
            progress(evals, best);
        }
        Ok(-ll)
    };
    let m = nelder_mead::minimize(&mut objective, &x0, &lo, &hi, &OPTIONS)?;
    let fitted: Vec<f64> = values(&m.x).into_iter().map(rounded).collect();
    let at_bound = params
        .iter()
        .zip(m.x.iter().zip(lo.iter().zip(&hi)))
        .filter(|(_, (x, (l, h)))| (*x - *l).abs() < 1e-6 || (*h - *x).abs() < 1e-6)
        .map(|(p, _)| p.name)
        .collect();
    let config = family.config(base, &fitted);
    Ok(CandidateFit {
        family,
        score: likelihood::score(&config, flights)?,
        start_score: likelihood::score(&family.config(base, start), flights)?,
        values: fitted,
        at_bound,
        evaluations: m.evals,
        converged: m.converged,
        config,
        leakage: security::Leakage::default(),
    })
}

/// Fits every family of [`Family::ALL`] on `flights` of `base` (a nested family from its parent's
/// optimum), checks each fit's security on the same flights and returns the fits and the index
/// of the chosen one ([`choose`]).
pub fn fit_all(
    base: &Scenario,
    flights: &[Flight],
    progress: &mut dyn FnMut(Family, usize, f64),
) -> Result<(Vec<CandidateFit>, usize)> {
    let mut fits: Vec<CandidateFit> = Vec::new();
    for family in Family::ALL {
        let parent = fits
            .iter()
            .find(|f| Some(f.family) == family.parent())
            .map(|f| f.values.as_slice());
        let start = family.start(parent);
        let mut fit = fit_family(
            family,
            base.config.tracker(),
            flights,
            &start,
            &mut |e, ll| progress(family, e, ll),
        )?;
        fit.leakage = security::check(base, &fit.config, flights.len())?;
        fits.push(fit);
    }
    let chosen = choose(&fits);
    Ok((fits, chosen))
}

/// The index of the lowest BIC among the fits without leakage on the flights; if every fit
/// leaked, of the lowest leakage rate (then the lowest BIC).
pub fn choose(fits: &[CandidateFit]) -> usize {
    let key = |f: &CandidateFit| {
        let rate = if f.leakage.secure() {
            0.0
        } else {
            f.leakage.rate()
        };
        (rate, f.bic())
    };
    (0..fits.len())
        .min_by(|&a, &b| {
            let (ra, ba) = key(&fits[a]);
            let (rb, bb) = key(&fits[b]);
            ra.total_cmp(&rb).then(ba.total_cmp(&bb))
        })
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_to_four_digits() {
        assert_eq!(rounded(0.012_345_6), 0.01235);
        assert_eq!(rounded(16.384_9), 16.38);
        assert_eq!(rounded(0.0), 0.0);
        assert_eq!(rounded(1.234_56e-7), 1.235e-7);
    }
}

//! `isnc check bound`: the error-bound DNN, float and the shipped quantized network (int8 weights,
//! int16 activations; "int8" in the keys), on held-out episodes of the training distribution
//! (correlated covariances), on the paper's (diagonal covariances: the previous network's
//! held-out set, draw for draw) and per distance, variance and covariance-kind band (see
//! `isnc_host::bound::evaluation`), with the paper's bound (`[bound] input = "paper"`: fed diag C,
//! no margin) against the same draws and the bound's size against the actual error
//! (bound_over_error, the geometric mean of sigma_h^2 / ||Delta h||^2 over the draws). Targets
//! (issues 14, 25): int8 within 0.1 % of float on the paper's held-out set, where issue 14
//! measured it (int8_vs_float_max_rel <= 0.001; int8_vs_float_max_rel_stratified, a quarter of its
//! episodes within 100 m, is reported: the int16 rounding of the positions shows where the bound
//! is steep, at 5-12 m, docs/design.md §3), coverage of fresh draws >= 0.999 for both on the
//! held-out set and in every band (coverage_min_band, the quantized network's smallest band
//! coverage); exit code 1 if missed.

use crate::bound::data::{episodes, Band, Domain, Sampling, Stream};
use crate::bound::evaluation::{evaluate, evaluate_bands};
use crate::bound::model::FloatModel;
use crate::bound::{export, quantize, workspace_root};
use crate::error::{Error, Result};
use crate::scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc check bound`.
#[derive(Debug, clap::Args)]
pub(super) struct BoundArgs {
    /// Float model; default: the committed `models/bound-float.json`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Held-out episodes (drawn from the model's seed on the held-out stream).
    #[arg(long, default_value_t = 1000)]
    pub episodes: usize,
    /// Predictions J per held-out label.
    #[arg(long, default_value_t = 1000)]
    pub draws: usize,
    /// Fresh single draws per episode for the coverage.
    #[arg(long, default_value_t = 1000)]
    pub fresh: usize,
    /// Episodes per band for the per-band coverage (each with `--fresh` draws).
    #[arg(long, default_value_t = 500)]
    pub band_episodes: usize,
    /// Scenario preset or file (box and beta0).
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
}

/// Runs `isnc check bound`.
pub(super) fn run(args: &BoundArgs) -> Result<ExitCode> {
    if args.episodes == 0 || args.draws == 0 || args.fresh == 0 || args.band_episodes == 0 {
        return Err(Error::Argument {
            name: "check bound",
            message: "episodes, draws, fresh and band-episodes must be at least 1".into(),
        });
    }
    const MAX: usize = 1 << 20;
    if args.episodes > MAX || args.draws > MAX || args.fresh > MAX || args.band_episodes > MAX {
        return Err(Error::Argument {
            name: "check bound",
            message: format!("episodes, draws, fresh and band-episodes are at most {MAX}"),
        });
    }
    // Each product is a count of simulated predictions; 100 times the defaults' 10^6.
    const MAX_WORK: usize = 100_000_000;
    for (name, a, b) in [
        ("--episodes x --draws", args.episodes, args.draws),
        ("--episodes x --fresh", args.episodes, args.fresh),
        ("--band-episodes x --fresh", args.band_episodes, args.fresh),
    ] {
        if a * b > MAX_WORK {
            return Err(Error::Argument {
                name: "check bound",
                message: format!("{name} = {a} x {b}: at most {MAX_WORK} predictions"),
            });
        }
    }
    let path = args
        .model
        .clone()
        .unwrap_or_else(|| workspace_root().join(export::FLOAT_MODEL));
    let model = FloatModel::load(&path)?;
    let net = quantize::quantize(&model)?;
    let current = net == isnc_core::bound::weights::NET;
    eprintln!(
        "model {} (seed {}, {} epochs, margin per distance band x{:.3?}); its int8 export {} the core's committed weights",
        path.display(),
        model.training.config.seed,
        model.training.config.epochs,
        model.margin_ln.map(|m| f64::from(m).exp()),
        if current { "equals" } else { "DIFFERS FROM" }
    );
    let params = *Scenario::resolve_with(&args.scenario, &args.set.set)?.params();
    let domain = Domain::paper(&params);
    let seed = model.training.config.seed;
    let held_out = |sampling| {
        episodes(
            &domain,
            sampling,
            seed,
            Stream::HeldOut,
            args.episodes,
            args.draws,
            &|| {},
        )
    };
    let held = held_out(Sampling::Stratified)?;
    let e = evaluate(&params, &model, &net, &held, seed, args.fresh)?;
    eprintln!(
        "held-out (correlated covariances): median rel_err float {:.4}; mean int8 vs float {:.4}; bound below label in {:.1} % of episodes; coverage at the prediction (as on board, int8) {:.4}; ln(bound without margin / label) {:.3} +/- {:.3}",
        e.median_rel_err_float,
        e.int8_vs_float_mean_rel,
        100.0 * e.under_label_float,
        e.coverage_deployed_int8,
        e.log_ratio.0,
        e.log_ratio.1
    );
    if let Some(w) = held.get(e.worst_episode) {
        eprintln!(
            "largest int8 vs float deviation at episode {}: d = {:.1} m, covariance {:.2?}, q_e {:.1?}, q_b {:.1?}",
            e.worst_episode,
            (w.q_e - w.q_b).norm(),
            w.covariance.as_slice(),
            w.q_e.as_slice(),
            w.q_b.as_slice()
        );
    }
    let diag = evaluate(
        &params,
        &model,
        &net,
        &held_out(Sampling::Paper)?,
        seed,
        args.fresh,
    )?;
    eprintln!(
        "held-out (the paper's diagonal covariances): rel_err float {:.4} (median {:.4}) int8 {:.4}; int8 vs float max {:.5}; coverage float {:.4} int8 {:.4}; ln(bound without margin / label) {:.3} +/- {:.3}",
        diag.rel_err_float,
        diag.median_rel_err_float,
        diag.rel_err_int8,
        diag.int8_vs_float_max_rel,
        diag.coverage_float,
        diag.coverage_int8,
        diag.log_ratio.0,
        diag.log_ratio.1
    );
    let bands = evaluate_bands(
        &params,
        &model,
        &net,
        &domain,
        seed,
        args.band_episodes,
        args.fresh,
    )?;
    eprintln!(
        "coverage per band ({} episodes x {} fresh draws each; paper: fed diag C, no margin; bound/err: geometric mean of sigma_h^2 / |dh|^2):",
        args.band_episodes, args.fresh
    );
    eprintln!(
        "  {:<14} {:>8} {:>8} {:>9} {:>10} {:>10} {:>18}",
        "band", "float", "int8", "paper", "bound/err", "paper b/e", "mean bound / gain"
    );
    for b in &bands {
        eprintln!(
            "  {:<14} {:>8.5} {:>8.5} {:>9.5} {:>10.2} {:>10.2} {:>18.3e}",
            b.band.name(),
            b.float,
            b.int8,
            b.paper,
            b.bound_over_error,
            b.paper_bound_over_error,
            b.mean_relative_bound
        );
    }
    let worst = bands
        .iter()
        .min_by(|a, b| a.int8.total_cmp(&b.int8).then(a.float.total_cmp(&b.float)));
    let min_band = worst.map_or(f64::NAN, |b| b.int8);
    let min_band_float = bands.iter().map(|b| b.float).fold(f64::INFINITY, f64::min);
    let ok = diag.int8_vs_float_max_rel <= 0.001
        && e.coverage_float >= 0.999
        && e.coverage_int8 >= 0.999
        && min_band >= 0.999
        && min_band_float >= 0.999;
    if !ok {
        eprintln!(
            "check bound: target missed (int8 within 0.1 % of float on the paper's held-out set, coverage >= 0.999 overall and in every band)"
        );
    }
    let by_distance: Vec<String> = bands
        .iter()
        .filter(|b| matches!(b.band, Band::Distance { .. }))
        .map(|b| format!("{:.2}", b.bound_over_error))
        .collect();
    let paper_min = bands.iter().map(|b| b.paper).fold(f64::INFINITY, f64::min);
    println!(
        "rel_err_float={:.4} rel_err_int8={:.4} int8_vs_float_max_rel={:.5} int8_vs_float_max_rel_stratified={:.5} coverage_float={:.4} coverage_int8={:.4} coverage_min_band={:.5} worst_band={} bound_over_error_by_distance={} paper_coverage_min_band={:.5}",
        e.rel_err_float,
        e.rel_err_int8,
        diag.int8_vs_float_max_rel,
        e.int8_vs_float_max_rel,
        e.coverage_float,
        e.coverage_int8,
        min_band,
        worst.map_or("-".to_string(), |b| b.band.name()),
        by_distance.join(","),
        paper_min
    );
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

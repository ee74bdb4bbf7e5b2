//! `isnc check bound`: the error-bound DNN, float and int8, on the held-out episodes
//! (see `isnc_host::bound::evaluation`). Targets: int8 within 2 % of float
//! (int8_vs_float_max_rel <= 0.02) and coverage >= 0.99 for both; exit code 1 if missed.

use crate::bound::data::{episodes, Domain, Stream};
use crate::bound::evaluation::evaluate;
use crate::bound::model::FloatModel;
use crate::bound::{export, quantize, workspace_root};
use crate::commands::train::load_scenario;
use crate::error::{Error, Result};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc check bound`.
#[derive(Debug, clap::Args)]
pub struct BoundArgs {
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
    /// Scenario preset or file (box and beta0).
    #[arg(long, default_value = "paper")]
    pub scenario: String,
}

/// Runs `isnc check bound`.
pub fn run(args: &BoundArgs) -> Result<ExitCode> {
    if args.episodes == 0 || args.draws == 0 || args.fresh == 0 {
        return Err(Error::Argument {
            name: "check bound",
            message: "episodes, draws and fresh must be at least 1".into(),
        });
    }
    let path = args
        .model
        .clone()
        .unwrap_or_else(|| workspace_root().join(export::FLOAT_MODEL));
    let model = FloatModel::load(&path)?;
    let net = quantize::quantize(&model)?;
    let current = net == isnc_core::bound::weights::NET;
    eprintln!(
        "model {} (seed {}, {} epochs); its int8 export {} the core's committed weights",
        path.display(),
        model.training.config.seed,
        model.training.config.epochs,
        if current { "equals" } else { "DIFFERS FROM" }
    );
    let params = load_scenario(&args.scenario)?.params;
    let domain = Domain::paper(&params);
    let seed = model.training.config.seed;
    let held = episodes(
        &domain,
        seed,
        Stream::HeldOut,
        args.episodes,
        args.draws,
        &|| {},
    )?;
    let e = evaluate(&params, &model, &net, &held, seed, args.fresh)?;
    eprintln!(
        "median rel_err float {:.4}; mean int8 vs float {:.4}; bound below label in {:.1} % of episodes; coverage at the prediction (as on board, int8) {:.4}",
        e.median_rel_err_float,
        e.int8_vs_float_mean_rel,
        100.0 * e.under_label_float,
        e.coverage_deployed_int8
    );
    if let Some(w) = held.get(e.worst_episode) {
        eprintln!(
            "largest int8 vs float deviation at episode {}: d = {:.1} m, variances {:.2?}, q_e {:.1?}, q_b {:.1?}",
            e.worst_episode,
            (w.q_e - w.q_b).norm(),
            w.variances.as_slice(),
            w.q_e.as_slice(),
            w.q_b.as_slice()
        );
    }
    let ok = e.int8_vs_float_max_rel <= 0.02 && e.coverage_float >= 0.99 && e.coverage_int8 >= 0.99;
    if !ok {
        eprintln!("check bound: target missed (int8 within 2 % of float, coverage >= 0.99)");
    }
    println!(
        "rel_err_float={:.4} rel_err_int8={:.4} int8_vs_float_max_rel={:.4} coverage_float={:.4} coverage_int8={:.4}",
        e.rel_err_float, e.rel_err_int8, e.int8_vs_float_max_rel, e.coverage_float, e.coverage_int8
    );
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

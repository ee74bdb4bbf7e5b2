//! `isnc train`: generates the training data (eq. TrainingData, stratified by default), trains the
//! error-bound DNN, calibrates its margin, evaluates it on the held-out set, quantizes it (int8
//! weights, int16 activations) and exports it.
//!
//! Training needs the cargo feature `train` of isnc-host (candle); a build without it exits 2
//! saying so (`cargo run --release --features isnc-host/train --bin isnc -- train`). The workspace
//! tests (`cargo test --release` at the root) enable it through the root package's dev-dependency.
//!
//! Output: by default a fresh folder `isnc-train-seed<seed>-<unix time>` in the working directory
//! (never the repository's artefacts); `--out DIR` names it (created, must not exist or be
//! empty). `--install` instead writes the repository's `models/bound-float.json`, the training
//! curve and `isnc-core/src/bound/weights.rs`. Every file is written atomically (temporary file
//! in the same folder, then a rename).

use crate::bound::data::Sampling;
use crate::bound::model::{Target, TrainConfig};
use crate::error::{Error, Result};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc train`.
#[derive(Debug, clap::Args)]
pub(super) struct TrainArgs {
    /// Training episodes (the paper: 10 000; 100 000 with the correlated covariances, which 10 000
    /// over-fitted: docs/design.md §3).
    #[arg(long, default_value_t = 100_000)]
    pub episodes: usize,
    /// Predictions J per episode (the paper: 1000).
    #[arg(long, default_value_t = 1000)]
    pub draws: usize,
    /// Held-out episodes (for the curve and the summary).
    #[arg(long, default_value_t = 1000)]
    pub heldout: usize,
    /// Epochs.
    #[arg(long, default_value_t = TrainConfig::default().epochs)]
    pub epochs: usize,
    /// Minibatch size.
    #[arg(long, default_value_t = TrainConfig::default().batch)]
    pub batch: usize,
    /// Adam's initial learning rate.
    #[arg(long, default_value_t = TrainConfig::default().learning_rate)]
    pub lr: f64,
    /// What the regressed ratio is relative to: `saturated` (docs/design.md §3), `channel-gain` or
    /// `first-order`.
    #[arg(long, value_enum, default_value_t = Target::Saturated)]
    pub target: Target,
    /// How the training episodes are drawn: `stratified` (a quarter near the I-UAV; covariances a
    /// quarter each the paper's diagonal, log-uniform diagonal, rotated and along the line of
    /// sight) or `paper` (all uniform, diagonal covariances).
    #[arg(long, value_enum, default_value_t = Sampling::Stratified)]
    pub sampling: Sampling,
    /// Calibrate the margin (the smallest factor on the bound that gives coverage 0.9995 in every
    /// band); without, the margin is 1.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub margin: bool,
    /// Quantization-aware fine-tuning epochs after the float epochs (fake-quantized int8
    /// weights and activations, straight-through estimator); 0 is off.
    #[arg(long, default_value_t = TrainConfig::default().qat_epochs)]
    pub qat_epochs: usize,
    /// Adam's initial learning rate of the quantization-aware fine-tuning.
    #[arg(long, default_value_t = TrainConfig::default().qat_learning_rate)]
    pub qat_lr: f64,
    /// Weight of the fine-tuning's consistency term mu |int8 - float|^2.
    #[arg(long, default_value_t = TrainConfig::default().qat_consistency)]
    pub qat_consistency: f64,
    /// Seed of data, initialization and shuffling.
    #[arg(long, default_value_t = TrainConfig::default().seed)]
    pub seed: u64,
    /// Scenario preset or file (box and beta0).
    #[arg(long, default_value = "paper")]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// Output folder (created; must not exist or be empty); default: a fresh
    /// `isnc-train-seed<seed>-<unix time>` in the working directory.
    #[arg(long, conflicts_with = "install")]
    pub out: Option<PathBuf>,
    /// Write the repository's artefacts instead: `models/` and `isnc-core/src/bound/weights.rs`.
    #[arg(long)]
    pub install: bool,
}

/// Runs `isnc train` (exit 2 with a hint in a build without the `train` feature).
pub(super) fn run(args: &TrainArgs) -> Result<ExitCode> {
    check(args)?;
    #[cfg(feature = "train")]
    {
        run_training(args)
    }
    #[cfg(not(feature = "train"))]
    {
        eprintln!(
            "isnc: error: this build has no training (cargo feature `train` of isnc-host, off by \
             default so the main job does not build candle); rebuild with it:\n  cargo run \
             --release --features isnc-host/train --bin isnc -- train ..."
        );
        Ok(ExitCode::from(2))
    }
}

/// The argument checks (the same with and without the `train` feature).
fn check(args: &TrainArgs) -> Result<()> {
    if args.episodes < 2 || args.draws == 0 || args.epochs == 0 || args.batch == 0 {
        return Err(Error::Argument {
            name: "train",
            message: "episodes >= 2, draws, epochs and batch >= 1 are required".into(),
        });
    }
    const MAX: usize = 1 << 24;
    if args.episodes > MAX || args.heldout > MAX || args.draws > MAX || args.epochs > MAX {
        return Err(Error::Argument {
            name: "train",
            message: format!("episodes, heldout, draws and epochs are at most {MAX}"),
        });
    }
    for (name, lr) in [("--lr", args.lr), ("--qat-lr", args.qat_lr)] {
        if !(lr.is_finite() && lr > 0.0) {
            return Err(Error::Argument {
                name,
                message: "must be positive".into(),
            });
        }
    }
    if !(args.qat_consistency.is_finite() && args.qat_consistency >= 0.0) {
        return Err(Error::Argument {
            name: "--qat-consistency",
            message: "must be finite and >= 0".into(),
        });
    }
    Ok(())
}

/// Where `isnc train` writes: the folder of the model and curve, and the weights source.
#[cfg(feature = "train")]
fn destination(args: &TrainArgs) -> Result<(PathBuf, PathBuf)> {
    use crate::bound::{export, workspace_root};
    if args.install {
        return Ok((
            workspace_root().join("models"),
            workspace_root().join(export::CORE_WEIGHTS),
        ));
    }
    let dir = match &args.out {
        Some(d) => d.clone(),
        None => {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            PathBuf::from(format!("isnc-train-seed{}-{t}", args.seed))
        }
    };
    let occupied = std::fs::read_dir(&dir).is_ok_and(|mut d| d.next().is_some());
    if occupied {
        return Err(Error::Argument {
            name: "--out",
            message: format!(
                "{} exists and is not empty (isnc train writes a fresh folder; --install writes \
                 the repository's model and weights)",
                dir.display()
            ),
        });
    }
    let weights = dir.join("bound_weights.rs");
    Ok((dir, weights))
}

#[cfg(feature = "train")]
fn bar(len: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(len as u64);
    b.set_style(crate::progress::style(
        "{msg:>10} [{bar:40}] {pos}/{len} {elapsed} eta {eta} {prefix}",
    ));
    b.set_message(what.to_string());
    b
}

#[cfg(feature = "train")]
fn run_training(args: &TrainArgs) -> Result<ExitCode> {
    use crate::bound::data::{episodes, Domain, Stream};
    use crate::bound::evaluation::evaluate;
    use crate::bound::model::TrainingRecord;
    use crate::bound::training::{train, Dataset};
    use crate::bound::{curve, export, margin, quantize};
    use isnc_core::bound::Normalization;
    use std::time::Instant;

    let (dir, weights) = destination(args)?;
    let scenario = crate::scenario::Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let params = scenario.params();
    let domain = Domain::paper(params);
    let norm = Normalization::for_domain(domain.var_max, &domain.q_min, &domain.q_max);
    let start = Instant::now();

    let b = bar(args.episodes + args.heldout, "data");
    let tick = || b.inc(1);
    let train_eps = episodes(
        &domain,
        args.sampling,
        args.seed,
        Stream::Train,
        args.episodes,
        args.draws,
        &tick,
    )?;
    let held_eps = episodes(
        &domain,
        args.sampling,
        args.seed,
        Stream::HeldOut,
        args.heldout,
        args.draws,
        &tick,
    )?;
    b.finish();
    let data_s = start.elapsed().as_secs_f64();
    eprintln!(
        "data: {} + {} episodes x J = {} in {data_s:.1} s",
        args.episodes, args.heldout, args.draws
    );
    let train_set = Dataset::new(params, &norm, args.target, &train_eps)?;
    let held_set = Dataset::new(params, &norm, args.target, &held_eps)?;

    let config = TrainConfig {
        seed: args.seed,
        epochs: args.epochs,
        batch: args.batch,
        learning_rate: args.lr,
        qat_epochs: args.qat_epochs,
        qat_learning_rate: args.qat_lr,
        qat_consistency: args.qat_consistency,
    };
    let record = TrainingRecord {
        episodes: args.episodes,
        draws: args.draws,
        sampling: args.sampling,
        config,
        final_train_loss: f64::NAN,
        final_heldout_loss: f64::NAN,
    };
    let calibration = quantize::calibration_inputs(&norm, args.sampling, args.seed, args.episodes)?;
    let t0 = Instant::now();
    let b = bar(args.epochs + args.qat_epochs, "epochs");
    let trained = train(
        &train_set,
        &held_set,
        &calibration,
        &norm,
        record,
        &mut |_, e| {
            b.set_prefix(format!("loss {:.4} held-out {:.4}", e.train, e.heldout));
            b.inc(1);
        },
    )?;
    b.finish();
    let train_s = t0.elapsed().as_secs_f64();
    let mut model = trained.model;
    eprintln!(
        "training: {} + {} quantization-aware epochs in {train_s:.1} s, final loss {:.5} (held-out {:.5})",
        args.epochs, args.qat_epochs, model.training.final_train_loss, model.training.final_heldout_loss
    );

    if args.margin {
        let t = Instant::now();
        let cal = margin::calibrate(params, &domain, &model, args.seed)?;
        model.margin_ln = cal.margin_ln.map(|m| m as f32);
        let required: Vec<String> = cal
            .bands
            .iter()
            .zip(crate::bound::data::BANDS.iter())
            .map(|((m, c), b)| format!("{} x{:.3} (cov {:.5})", b.name(), m.exp(), c))
            .collect();
        eprintln!(
            "margin per distance band (< 20, 20-50, 50-100, > 100 m): x{:.3?} in {:.1} s; required per band (coverage without margin): {}",
            cal.margin_ln.map(f64::exp),
            t.elapsed().as_secs_f64(),
            required.join(", ")
        );
    }
    let net = quantize::quantize(&model)?;
    let eval = evaluate(params, &model, &net, &held_eps, args.seed, 100)?;
    eprintln!(
        "held-out: rel_err float {:.4} int8 {:.4}, int8 vs float max {:.4}, coverage float {:.4} int8 {:.4}",
        eval.rel_err_float,
        eval.rel_err_int8,
        eval.int8_vs_float_max_rel,
        eval.coverage_float,
        eval.coverage_int8
    );

    crate::output::ensure_dir(&dir)?;
    let model_path = dir.join("bound-float.json");
    model.save(&model_path)?;
    curve::write(&dir, &trained.curve)?;
    let source = export::rust_source(&model, &net);
    crate::output::write_atomic(&weights, source.as_bytes())?;
    eprintln!(
        "wrote {}, {}, {}/training-curve.{{png,svg}}",
        model_path.display(),
        weights.display(),
        dir.display()
    );
    println!(
        "episodes={} draws={} epochs={} data_s={data_s:.1} train_s={train_s:.1} final_train_loss={:.6} final_heldout_loss={:.6} rel_err_float={:.4} rel_err_int8={:.4}",
        args.episodes,
        args.draws,
        args.epochs,
        model.training.final_train_loss,
        model.training.final_heldout_loss,
        eval.rel_err_float,
        eval.rel_err_int8
    );
    Ok(ExitCode::SUCCESS)
}

//! `isnc train`: generates the paper's training data (eq. TrainingData), trains the error-bound
//! DNN, evaluates it on the held-out set, quantizes it to int8 and exports it.
//!
//! Without `--out` it writes the repository's artefacts: `models/bound-float.json`, the training
//! curve and `isnc-core/src/bound/weights.rs`. With `--out DIR` everything goes to DIR (the int8
//! source as `DIR/bound_weights.rs`), for experiments.

use crate::bound::data::{episodes, Domain, Stream};
use crate::bound::evaluation::evaluate;
use crate::bound::model::{Target, TrainingRecord};
use crate::bound::training::{train, Dataset, TrainConfig};
use crate::bound::{curve, export, quantize, workspace_root};
use crate::error::{Error, Result};
use crate::scenario::Scenario;
use indicatif::{ProgressBar, ProgressStyle};
use isnc_core::bound::Normalization;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `isnc train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Training episodes (the paper: 10 000).
    #[arg(long, default_value_t = 10_000)]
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
    /// Decoupled weight decay of Adam (AdamW); 0 is plain Adam.
    #[arg(long, default_value_t = TrainConfig::default().weight_decay)]
    pub weight_decay: f64,
    /// What the regressed ratio is relative to: `channel-gain` (docs/design.md §3) or
    /// `first-order`.
    #[arg(long, value_enum, default_value_t = Target::ChannelGain)]
    pub target: Target,
    /// Quantization-noise injection: uniform noise of this many int8 steps on the hidden
    /// activations during training (0: off).
    #[arg(long, default_value_t = TrainConfig::default().activation_noise)]
    pub activation_noise: f64,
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
    /// Output folder; default: the repository's `models/` and the core's weights.rs.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Loads a scenario given as a preset name or a file path.
pub fn load_scenario(name: &str) -> Result<Scenario> {
    let path = PathBuf::from(name);
    if path.is_file() {
        Scenario::load(path)
    } else {
        Scenario::preset(name)
    }
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let b = ProgressBar::new(len as u64);
    b.set_style(
        ProgressStyle::with_template(
            "{msg:>10} [{bar:40}] {pos}/{len} {elapsed} eta {eta} {prefix}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    b.set_message(what.to_string());
    b
}

/// Runs `isnc train`.
pub fn run(args: &TrainArgs) -> Result<ExitCode> {
    if args.episodes < 2 || args.draws == 0 || args.epochs == 0 || args.batch == 0 {
        return Err(Error::Argument {
            name: "train",
            message: "episodes >= 2, draws, epochs and batch >= 1 are required".into(),
        });
    }
    if !(args.lr.is_finite() && args.lr > 0.0) {
        return Err(Error::Argument {
            name: "--lr",
            message: "must be positive".into(),
        });
    }
    let scenario = load_scenario(&args.scenario)?;
    let params = scenario.params;
    let domain = Domain::paper(&params);
    let norm = Normalization::for_domain(domain.var_max, &domain.q_min, &domain.q_max);
    let start = Instant::now();

    let b = bar(args.episodes + args.heldout, "data");
    let tick = || b.inc(1);
    let train_eps = episodes(
        &domain,
        args.seed,
        Stream::Train,
        args.episodes,
        args.draws,
        &tick,
    )?;
    let held_eps = episodes(
        &domain,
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
    let train_set = Dataset::new(&params, &norm, args.target, &train_eps)?;
    let held_set = Dataset::new(&params, &norm, args.target, &held_eps)?;

    let config = TrainConfig {
        seed: args.seed,
        epochs: args.epochs,
        batch: args.batch,
        learning_rate: args.lr,
        weight_decay: args.weight_decay,
        activation_noise: args.activation_noise,
        qat_epochs: args.qat_epochs,
        qat_learning_rate: args.qat_lr,
        qat_consistency: args.qat_consistency,
    };
    let record = TrainingRecord {
        episodes: args.episodes,
        draws: args.draws,
        config,
        final_train_loss: f64::NAN,
        final_heldout_loss: f64::NAN,
    };
    let calibration = quantize::calibration_inputs(&norm, args.seed, args.episodes)?;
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
    let model = trained.model;
    eprintln!(
        "training: {} + {} quantization-aware epochs in {train_s:.1} s, final loss {:.5} (held-out {:.5})",
        args.epochs, args.qat_epochs, model.training.final_train_loss, model.training.final_heldout_loss
    );

    let net = quantize::quantize(&model)?;
    let eval = evaluate(&params, &model, &net, &held_eps, args.seed, 100)?;
    eprintln!(
        "held-out: rel_err float {:.4} int8 {:.4}, int8 vs float max {:.4}, coverage float {:.4} int8 {:.4}",
        eval.rel_err_float,
        eval.rel_err_int8,
        eval.int8_vs_float_max_rel,
        eval.coverage_float,
        eval.coverage_int8
    );

    let (dir, weights) = match &args.out {
        Some(d) => (d.clone(), d.join("bound_weights.rs")),
        None => (
            workspace_root().join("models"),
            workspace_root().join(export::CORE_WEIGHTS),
        ),
    };
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let model_path = dir.join("bound-float.json");
    model.save(&model_path)?;
    curve::write(&dir, &trained.curve)?;
    let source = export::rust_source(&model, &net);
    std::fs::write(&weights, source).map_err(|e| Error::io(&weights, e))?;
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

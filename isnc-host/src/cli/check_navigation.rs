//! `isnc check navigation`: the core's navigator against the Clarabel reference on random
//! states; the engine is [`crate::reference::navigation_check`] (its docs state the checks and
//! the pass criterion).

use crate::precision::Precision;
use crate::reference::navigation_check::{check, core_plan, sample_at, Summary};
use crate::scenario::Scenario;
use crate::Result;
use std::process::ExitCode;
use std::time::Instant;

/// Largest `--samples` accepted: 50 times the default (every sample's outcome is kept until the
/// summary, about 200 bytes each, and a sample costs a few Clarabel solves).
pub(super) const MAX_SAMPLES: usize = 1_000_000;

/// Arguments of `isnc check navigation`.
#[derive(Debug, clap::Args)]
pub(super) struct NavigationArgs {
    /// Number of random states (1 to 1 000 000).
    #[arg(long, default_value_t = 20_000)]
    pub samples: usize,
    /// Seed of the random states.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scalar the core computes in.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub precision: Precision,
    /// Scenario whose Table I is used: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
}

/// Runs `isnc check navigation`.
pub(super) fn run(args: &NavigationArgs) -> Result<ExitCode> {
    if !(1..=MAX_SAMPLES).contains(&args.samples) {
        return Err(crate::Error::Argument {
            name: "--samples",
            message: format!("{}: must be in 1..={MAX_SAMPLES}", args.samples),
        });
    }
    let scenario = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    eprintln!(
        "check navigation: {} samples, seed {}, core in {:?}, scenario {} ({})",
        args.samples,
        args.seed,
        args.precision,
        scenario.name,
        scenario.file.display()
    );
    let start = Instant::now();
    let s = match args.precision {
        Precision::F32 => check::<f32>(scenario.params(), args.samples, args.seed)?,
        Precision::F64 => check::<f64>(scenario.params(), args.samples, args.seed)?,
    };
    eprintln!(
        "  {:.1} s; kinds inside/face/near-eve/toward-wall = {:?}",
        start.elapsed().as_secs_f64(),
        s.per_kind
    );
    eprintln!(
        "  both feasible {}, both infeasible {}, core braking {}, disagreements {}, reference failures {}, \
         reference at reduced accuracy {}",
        s.both_feasible,
        s.both_infeasible,
        s.braking,
        s.disagreements.len(),
        s.reference_failures,
        s.reference_reduced
    );
    for (i, margin, mode, reference) in s.disagreements.iter().take(10) {
        eprintln!(
            "  disagreement at sample {i}: core {mode:?}, reference feasible {reference}, margin {margin:.3e} m/s^2"
        );
    }
    if let Some(i) = s.worst_accel_sample {
        let (mut pr, _) = sample_at(scenario.params(), args.seed, i);
        let core = match args.precision {
            Precision::F32 => core_plan::<f32>(&pr)?,
            Precision::F64 => core_plan::<f64>(&pr)?,
        };
        // The same problem: the core's C4 choice.
        pr.c4 = Some(core.c4.clone());
        let reference = pr.solve_reference()?;
        eprintln!(
            "  largest acceleration difference at sample {i} (L = {}): core {:?} ({:.12} m), \
             Clarabel {:?} ({:.12} m, {} iterations, reduced accuracy {})",
            pr.look_ahead(),
            core.acceleration.as_slice(),
            pr.distance(&core.acceleration),
            reference.acceleration.as_slice(),
            pr.distance(&reference.acceleration),
            reference.iterations,
            reference.reduced_accuracy
        );
    }
    eprintln!(
        "  closest sample to the feasibility boundary: |margin| = {:.3e} m/s^2",
        s.min_abs_margin
    );
    eprintln!(
        "  core iterations: strict max {}, fallback mean {:.1}, overall max {}; Clarabel max {}",
        s.max_strict_iterations,
        s.mean_fallback_iterations,
        s.max_iterations,
        s.max_reference_iterations
    );
    eprintln!(
        "  largest relative violation: C1/C2 {:.3e}, C3/C4 of strict plans {:.3e} (tolerance {:.0e})",
        s.max_hard_violation,
        s.max_strict_violation,
        match args.precision {
            Precision::F32 => Summary::rounding_tolerance::<f32>(),
            Precision::F64 => Summary::rounding_tolerance::<f64>(),
        }
    );
    eprintln!(
        "  L = 1 against the best of the six half-spaces (Clarabel): {} samples, {} feasibility \
         disagreements, largest distance gap {:.3e}; largest fallback evaluations {}",
        s.l1_samples, s.l1_disagreements, s.max_l1_obj_gap, s.max_fallback_iterations
    );
    let pass = match args.precision {
        Precision::F32 => s.passes::<f32>(),
        Precision::F64 => s.passes::<f64>(),
    };
    eprintln!(
        "  {}",
        if pass {
            "PASS"
        } else {
            "FAIL: needs agreement 1, max_accel_diff within tolerance, no reference failure, \
             no constraint violation beyond rounding"
        }
    );
    println!("{}", s.line());
    Ok(if pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

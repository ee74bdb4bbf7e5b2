//! The fit's record: `tracker-fit.toml` (machine-readable: provenance, every candidate's
//! likelihood, criteria and values, and the `[tracker]` keys of the chosen model for the
//! scenario files) and `tracker-fit.md` (the same as a table).

use super::flights::{Flight, LAYOUT_SEED0, WORLD_SEED0};
use super::models::Family;
use super::CandidateFit;
use crate::error::{Error, Result};
use isnc_core::tracking::{TrackerConfig, TrackerModel};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The motion model of the presets' `[tracker]` tables, in the scenario file's own form (the
/// core's [`TrackerModel`] and Q_alpha), and the best two-mode fit beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackerKeys {
    /// The chosen model: `"cv"`, or a two-mode model with its parameters.
    pub model: TrackerModel<f64>,
    /// diag Q_alpha of the constant-velocity model (the best constant-velocity fit).
    pub process_noise: [f64; 6],
    /// The best two-mode fit (the chosen one when a two-mode model is chosen).
    pub two_mode: TrackerModel<f64>,
}

impl TrackerKeys {
    /// The keys of the chosen model (`chose_two_mode`: the two-mode one) from the
    /// constant-velocity configuration `cv` and the two-mode configuration `two_mode`.
    pub fn new(
        chose_two_mode: bool,
        cv: &TrackerConfig<f64>,
        two_mode: &TrackerConfig<f64>,
    ) -> Result<Self> {
        if two_mode.model.modes().is_none() {
            return Err(Error::Argument {
                name: "two_mode",
                message: "not a two-mode configuration".into(),
            });
        }
        Ok(Self {
            model: if chose_two_mode {
                two_mode.model
            } else {
                TrackerModel::ConstantVelocity
            },
            process_noise: cv.process_noise.into(),
            two_mode: two_mode.model,
        })
    }

    /// The presets' keys as TOML lines, to paste into a scenario's `[tracker]` table.
    pub fn toml_lines(&self) -> String {
        #[derive(Serialize)]
        struct Keys {
            model: TrackerModel<f64>,
            process_noise: [f64; 6],
        }
        toml::to_string(&Keys {
            model: self.model,
            process_noise: self.process_noise,
        })
        .unwrap_or_default()
    }
}

/// One candidate's row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateRow {
    /// Family name.
    pub name: String,
    /// Parameters k.
    pub parameters: usize,
    /// ln L at the fitted values.
    pub log_likelihood: f64,
    /// AIC.
    pub aic: f64,
    /// BIC.
    pub bic: f64,
    /// ln L of the shipped model the fit started from.
    pub start_log_likelihood: f64,
    /// Likelihood evaluations.
    pub evaluations: usize,
    /// Whether the minimiser converged.
    pub converged: bool,
    /// Parameters at an edge of their box.
    pub at_bound: Vec<String>,
    /// Mean NIS of the updates (4 expected).
    pub nis_mean: f64,
    /// Prediction NEES (3 expected) on straight legs, against the truth (a check, not the
    /// criterion).
    pub nees_straight: f64,
    /// Prediction NEES in the 6 slots after each turn.
    pub nees_turn: f64,
    /// Echoes the gate rejected.
    pub rejected: usize,
    /// Track re-initialisations.
    pub reinitialized: usize,
    /// Leakage violations when the flights are flown with it ([`super::security`]).
    pub leakage_violations: usize,
    /// Of them, where the bound covered the true prediction error.
    pub leakage_covered: usize,
    /// Scheduled user-slots of those flights.
    pub scheduled_user_slots: usize,
    /// The fitted values by parameter name.
    pub values: BTreeMap<String, f64>,
}

impl CandidateRow {
    fn of(f: &CandidateFit) -> Self {
        Self {
            name: f.family.name().into(),
            parameters: f.k(),
            log_likelihood: f.score.log_likelihood,
            aic: f.aic(),
            bic: f.bic(),
            start_log_likelihood: f.start_score.log_likelihood,
            evaluations: f.evaluations,
            converged: f.converged,
            at_bound: f.at_bound.iter().map(|s| s.to_string()).collect(),
            nis_mean: f.score.nis.mean().unwrap_or(f64::NAN),
            nees_straight: f.score.nees.straight.mean().unwrap_or(f64::NAN),
            nees_turn: f.score.nees.turn.mean().unwrap_or(f64::NAN),
            rejected: f.score.rejected,
            reinitialized: f.score.reinitialized,
            leakage_violations: f.leakage.violations,
            leakage_covered: f.leakage.covered,
            scheduled_user_slots: f.leakage.scheduled,
            values: f
                .family
                .parameters()
                .iter()
                .zip(&f.values)
                .map(|(p, v)| (p.name.to_string(), *v))
                .collect(),
        }
    }
}

/// `tracker-fit.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitRecord {
    /// The command that wrote it.
    pub command: String,
    /// The base scenario (physics, route rule, tracker apart from the motion model).
    pub scenario: String,
    /// The motion model the flights were recorded with (the base scenario's).
    pub recorded_with: String,
    /// Flights.
    pub flights: usize,
    /// Slots flown.
    pub slots: usize,
    /// Echoes scored (n of the BIC).
    pub echoes: usize,
    /// GU layout seeds, first and last (`scenario::random_users`).
    pub layout_seeds: [u64; 2],
    /// World seeds, first and last.
    pub world_seeds: [u64; 2],
    /// The schemes and lambdas the flights cycle through (e.g. `ISNC lambda=0.5`).
    pub kinds: Vec<String>,
    /// The rule of the choice.
    pub criterion: String,
    /// The chosen family.
    pub chosen: String,
    /// Every candidate.
    pub candidates: Vec<CandidateRow>,
    /// The `[tracker]` keys of the presets.
    pub tracker: TrackerKeys,
}

/// A short description of `c`'s motion model.
pub fn describe(c: &TrackerConfig<f64>) -> String {
    let v = |x: &[f64]| {
        x.iter()
            .map(|v| format!("{v}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    match &c.model {
        TrackerModel::ConstantVelocity => {
            format!("cv, Q_alpha = diag({})", v(c.process_noise.as_slice()))
        }
        TrackerModel::Imm(m) | TrackerModel::Gpb1(m) => format!(
            "{}, Q_0 = diag({}), jump variance ({}), switch {}, stay {}",
            if matches!(c.model, TrackerModel::Imm(_)) {
                "imm"
            } else {
                "gpb1"
            },
            v(m.quiet_noise.as_slice()),
            v(m.jump_variance.as_slice()),
            m.switch_prob,
            m.stay_prob
        ),
    }
}

impl FitRecord {
    /// The record of `fits` (chosen: index `chosen`) on `flights` of base scenario `scenario`
    /// recorded with `recorder`.
    pub fn new(
        command: String,
        scenario: &str,
        recorder: &TrackerConfig<f64>,
        flights: &[Flight],
        fits: &[CandidateFit],
        chosen: usize,
    ) -> Result<Self> {
        let best = |pick: &dyn Fn(Family) -> bool| {
            fits.iter()
                .filter(|f| pick(f.family))
                .min_by(|a, b| a.bic().total_cmp(&b.bic()))
                .ok_or(Error::Argument {
                    name: "fits",
                    message: "a model family was not fitted".into(),
                })
        };
        let two_modes = |f: Family| matches!(f, Family::Imm | Family::Gpb1);
        let cv = best(&|f| !two_modes(f))?;
        let chosen_fit = fits.get(chosen).ok_or(Error::Argument {
            name: "chosen",
            message: "no such fit".into(),
        })?;
        let (chose_two_mode, two_mode) = match chosen_fit.family {
            Family::Cv | Family::CvAxes => (false, best(&two_modes)?),
            _ => (true, chosen_fit),
        };
        let n = flights.len() as u64;
        let mut kinds: Vec<String> = Vec::new();
        for f in flights {
            let k = format!("{} lambda={}", f.scheme.label, f.chase);
            if !kinds.contains(&k) {
                kinds.push(k);
            }
        }
        Ok(Self {
            command,
            scenario: scenario.into(),
            recorded_with: describe(recorder),
            flights: flights.len(),
            slots: flights.iter().map(|f| f.slots.len()).sum(),
            echoes: chosen_fit.score.measurements,
            layout_seeds: [LAYOUT_SEED0, LAYOUT_SEED0 + n.saturating_sub(1)],
            world_seeds: [WORLD_SEED0, WORLD_SEED0 + n.saturating_sub(1)],
            kinds,
            criterion: "lowest BIC among the candidates without leakage on the flights".into(),
            chosen: chosen_fit.family.name().into(),
            candidates: fits.iter().map(CandidateRow::of).collect(),
            tracker: TrackerKeys::new(chose_two_mode, &cv.config, &two_mode.config)?,
        })
    }

    /// Reads a record.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        toml::from_str(&text).map_err(|e| Error::Argument {
            name: "fit record",
            message: format!("{}: {e}", path.display()),
        })
    }

    /// The TOML text.
    pub fn toml(&self) -> String {
        format!(
            "# Written by `{}`; do not edit (docs/design.md §3, \"Process noise and the tracker\").\n{}",
            self.command,
            toml::to_string(self).unwrap_or_default()
        )
    }

    /// The Markdown report.
    pub fn markdown(&self) -> String {
        let mut md = format!(
            "# The tracker's motion model, fitted (`{}`)\n\n\
             Maximum likelihood of the echoes' predictive densities, replayed through the core's \
             filter, on {} flights ({} slots, {} echoes scored) of the `{}` scenario's physics over \
             generated GU layouts (layout seeds {}..={}), world seeds {}..={}, cycling through \
             {} (L = 5, omega = 0), recorded with {}. Each fit then flies the same flights as \
             the closed loop's tracker (leakage against the true wiretap channel). Chosen: {}: \
             **{}**.\n\n",
            self.command,
            self.flights,
            self.slots,
            self.echoes,
            self.scenario,
            self.layout_seeds[0],
            self.layout_seeds[1],
            self.world_seeds[0],
            self.world_seeds[1],
            self.kinds.join(", "),
            self.recorded_with,
            self.criterion,
            self.chosen
        );
        let best_bic = self
            .candidates
            .iter()
            .map(|c| c.bic)
            .fold(f64::INFINITY, f64::min);
        md.push_str(
            "| model | k | ln L | AIC | BIC | BIC - best | ln L shipped | fitted values | NIS (4) | \
             NEES straight / turn (3) | rejected | evaluations | leakage (covered) / user-slots |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for c in &self.candidates {
            let values = c
                .values
                .iter()
                .map(|(k, v)| {
                    let edge = if c.at_bound.contains(k) {
                        " (at bound)"
                    } else {
                        ""
                    };
                    format!("{k} = {v}{edge}")
                })
                .collect::<Vec<_>>()
                .join(", ");
            let _ = writeln!(
                md,
                "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {values} | {:.2} | {:.2} / {:.2} | {} | {}{} | {} ({}) / {} |",
                c.name,
                c.parameters,
                c.log_likelihood,
                c.aic,
                c.bic,
                c.bic - best_bic,
                c.start_log_likelihood,
                c.nis_mean,
                c.nees_straight,
                c.nees_turn,
                c.rejected,
                c.evaluations,
                if c.converged { "" } else { " (not converged)" },
                c.leakage_violations,
                c.leakage_covered,
                c.scheduled_user_slots
            );
        }
        let _ = writeln!(
            md,
            "\nThe presets' `[tracker]` motion-model keys (`process_noise` is the best \
             constant-velocity fit, kept for `model = \"cv\"`):\n\n```toml\n{}```",
            self.tracker.toml_lines()
        );
        md
    }
}

//! The bound's size against the actual error, decomposed (docs/design.md §3, "The leakage
//! violations", (2)): per slot of the ISNC runs (lambda = 0.5, L = 5, omega = 0) over the seeds,
//!
//! ```text
//! sigma_h^2 / |dh|^2 = margin x (network / label) x (label / expected) x (expected / |dh|^2),
//! ```
//!
//! with the margin c(d^_e) (and `[bound] margin`), the network's bound without it, the label
//! max_j |h(q^_e) - h(q^_e + v_j)|^2 and the expected error mean_j of the same over J = 1000
//! draws v_j ~ N(0, C) of the tracker's predicted position covariance C, and the true error
//! |dh|^2 at the planned I-UAV position. The last factor is the covariance's inflation (how much
//! wider C is than the error it describes), the tracker's. Also the factor the dominating
//! variances sum_j |C_ij| (the previous input) would put on the label. Geometric means over the
//! slots, overall and per distance band of the predicted distance (the margin's); the factors
//! multiply to the total exactly.
//! `cargo run --release -p isnc-host --example bound_size -- SCENARIO BASE_SEED SEEDS`.

use isnc_core::bound::Margin;
use isnc_core::channel::los;
use isnc_core::onboard::Onboard;
use isnc_core::pipeline::SlotPlan;
use isnc_core::state::{position, TargetState};
use isnc_host::bound::covariance::factor;
use isnc_host::paper::bound_size::band_names;
use isnc_host::scenario::Scenario;
use isnc_host::sim::closed_loop::{self, Allocator, Observer, RunConfig};
use isnc_host::ISNC;
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// ln of the factors of one slot: margin, network / label, label / expected, expected / error,
/// and the dominating variances' label / label.
type Factors = [f64; 5];
const NAMES: [&str; 5] = [
    "margin",
    "network/label",
    "label/expected",
    "expected/error",
    "(dominating label/label)",
];

struct Slots {
    beta0: f64,
    margin: f64,
    rng: ChaCha8Rng,
    out: Vec<(usize, Factors)>,
}

/// (max, mean) of |h(q) - h(q + L z)|^2 over 1000 draws z ~ N(0, I), from `q_b`.
fn label_and_mean(
    beta0: f64,
    q_b: &Vector3<f64>,
    q: &Vector3<f64>,
    l: &Matrix3<f64>,
    rng: &mut ChaCha8Rng,
) -> Option<(f64, f64)> {
    let h = los(beta0, q_b, q).ok()?;
    let (mut max, mut sum) = (0.0f64, 0.0);
    for _ in 0..1000 {
        let z = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
        let e = (h - los(beta0, q_b, &(q + l * z)).ok()?).norm_squared();
        max = max.max(e);
        sum += e;
    }
    Some((max, sum / 1000.0))
}

impl Observer<f64> for Slots {
    fn planned(
        &mut self,
        _n: usize,
        onboard: &Onboard<f64>,
        plan: &SlotPlan<'_, f64, isnc_host::Error>,
        truth: &TargetState<f64>,
    ) {
        let Some(sigma_h2) = plan.problem.map(|p| p.sigma_h2) else {
            return;
        };
        let tracker = onboard.tracker();
        let own = &plan.flight.own();
        let q = position(tracker.predicted());
        let c = tracker.bound_covariance();
        let d = (q - own.q).norm();
        let (Ok(h), Ok(h_true)) = (
            los(self.beta0, &own.q, &q),
            los(self.beta0, &own.q, &position(truth)),
        ) else {
            return;
        };
        let error = (h - h_true).norm_squared();
        let dominating = Matrix3::from_diagonal(&Vector3::from_fn(|i, _| {
            (0..3).map(|j| c[(i, j)].abs()).sum::<f64>()
        }));
        let (Some((label, expected)), Some((label_dom, _))) = (
            label_and_mean(self.beta0, &own.q, &q, &factor(&c), &mut self.rng),
            label_and_mean(self.beta0, &own.q, &q, &factor(&dominating), &mut self.rng),
        ) else {
            return;
        };
        if !(sigma_h2 > 0.0 && error > 0.0 && label > 0.0 && expected > 0.0) {
            return;
        }
        let margin =
            f64::from(isnc_core::bound::weights::NET.margin.ln[Margin::band(d)]) + self.margin.ln();
        let network = sigma_h2.ln() - margin;
        self.out.push((
            Margin::band(d),
            [
                margin,
                network - label.ln(),
                (label / expected).ln(),
                (expected / error).ln(),
                (label_dom / label).ln(),
            ],
        ));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 3 {
        eprintln!("usage: bound_size SCENARIO BASE_SEED SEEDS");
        std::process::exit(2);
    }
    let sc = Scenario::resolve(&args[0]).expect("scenario");
    let base: u64 = args[1].parse().expect("base seed");
    let seeds: u64 = args[2].parse().expect("seeds");
    let slots: Vec<(usize, Factors)> = (0..seeds)
        .into_par_iter()
        .flat_map(|i| {
            let cfg = RunConfig {
                scenario: sc.name.clone(),
                scheme: &ISNC,
                chase: 0.5,
                look_ahead: 5,
                omega: 0.0,
                allocator: Allocator::Core,
                seed: base + i,
                faults: Default::default(),
            };
            let mut o = Slots {
                beta0: sc.params().beta0,
                margin: sc.mission().bound_margin,
                rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xb0d5),
                out: Vec::new(),
            };
            closed_loop::run_observed(&sc, &cfg, &mut o).expect("run");
            o.out
        })
        .collect();
    let bands = band_names();
    println!(
        "| slots | {} | bound/error |\n|---|---|---{}|",
        NAMES.join(" | "),
        "|---".repeat(NAMES.len())
    );
    for (b, name) in std::iter::once((None, "all".to_string()))
        .chain(bands.into_iter().enumerate().map(|(i, n)| (Some(i), n)))
    {
        let sel: Vec<&Factors> = slots
            .iter()
            .filter(|(band, _)| b.is_none_or(|x| x == *band))
            .map(|(_, f)| f)
            .collect();
        let n = sel.len().max(1) as f64;
        let means: Vec<f64> = (0..NAMES.len())
            .map(|k| (sel.iter().map(|f| f[k]).sum::<f64>() / n).exp())
            .collect();
        let total: f64 = means[..4].iter().product();
        let shown: Vec<String> = means.iter().map(|m| format!("{m:.2}")).collect();
        println!(
            "| {name} ({}) | {} | {total:.1} |",
            sel.len(),
            shown.join(" | ")
        );
    }
}

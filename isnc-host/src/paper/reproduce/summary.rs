//! The reproduction's series as CSV and `summary.md` (the claims table with the paper's
//! sentences, intervals and verdicts).

use super::*;
use crate::paper::bound_size::{band_names, BoundSize};
use crate::sim::schemes::{GS, ISNC, SCHEMES};

/// The schema lines heading `runs.csv` (docs/outputs.md).
const RUNS_HEADER: &str = "\
# isnc reproduce: runs.csv, one row per run and world-noise seed (docs/outputs.md).
# run: the run's name, as in summary.md and series/<run>.csv; variant: the scenario variant
# (the scenario's name, or it with the edit, e.g. `paper margin=2`). Per-run means over the
# run's N slots: mean_nmse_lin (Tr C_e / MSE_max), mean_est_err_lin (|alpha_e - alpha_hat|^2 /
# MSE_max), mean_pos_err_m (m, slots 20..=N), avg_rate (bit/s/Hz per user: the slots' summed
# secure rate / N / K), rate_per_served (bit/s/Hz per served user-slot), mean_served (users).
# Counts over the run: scheduled_user_slots, leakage_violations (scheduled users whose true
# leakage exceeds R_Leakage), leakage_violations_covered (of those, in slots whose bound covered
# the true error; empty: not recorded), invalid_nav_slots, errors (slots with a core error).
# alloc_us_median: median allocation time (us); wall_s: the run's wall time (s). Lines starting
# with # are comments.
";

/// The per-slot series: `series/<run>.csv` (per-slot means over the seeds, and the first seed's
/// positions), `series/<run>.seeds.csv` (every seed's slots, in full precision) and one row per
/// run and seed (`runs.csv`); each file headed by its schema as `#` lines (docs/outputs.md).
pub fn write_series(results: &[RunResult], campaign: &Campaign, dir: &Path) -> Result<()> {
    let series = dir.join("series");
    ensure_dir(&series)?;
    let mut rows = String::from(RUNS_HEADER);
    rows.push_str(
        "scenario,variant,run,seed,scheme,lambda,L,omega,allocator,mean_nmse_lin,mean_est_err_lin,mean_pos_err_m,avg_rate,rate_per_served,mean_served,scheduled_user_slots,leakage_violations,leakage_violations_covered,invalid_nav_slots,errors,alloc_us_median,wall_s\n",
    );
    for src in &campaign.sources {
        let set = RunSet::of(results, &src.hash);
        let mut by_setting: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
        for r in &set.runs {
            by_setting.entry(r.config.slug()).or_default().push(r);
        }
        for (slug, mut rs) in by_setting {
            rs.sort_by_key(|r| r.config.seed);
            for r in &rs {
                let (c, s) = (&r.config, &r.summary);
                let _ = writeln!(
                    rows,
                    "{},{},{},{},{},{},{},{},{:?},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4},{},{},{},{},{},{:.1},{:.3}",
                    c.scenario,
                    src.label.replace(',', ";"),
                    slug,
                    c.seed,
                    c.scheme.label,
                    c.chase,
                    c.look_ahead,
                    c.omega,
                    c.allocator,
                    s.mean_nmse_lin,
                    s.mean_est_err_lin,
                    s.mean_pos_err_m,
                    s.avg_rate,
                    s.rate_per_served(),
                    s.mean_served,
                    s.scheduled_user_slots,
                    s.leakage_violations,
                    s.leakage_violations_covered.map_or(String::new(), |v| v.to_string()),
                    s.invalid_nav_slots.len(),
                    s.errors,
                    s.alloc_us_median,
                    r.wall_s
                );
            }
            // Per-slot means over seeds; positions of the first seed.
            let first = rs[0];
            let n = rs.iter().map(|r| r.slots.len()).min().unwrap_or(0);
            let variant = if src.label == src.scenario.name {
                String::new()
            } else {
                format!("-{}", runs::safe_name(&src.label.replace(' ', "-")))
            };
            let name = format!("{slug}{variant}");
            let mut csv = format!(
                "# isnc reproduce: series/{name}.csv, run {slug} of scenario variant `{}` (docs/outputs.md).\n\
                 # One row per slot n (1..={n}). Means over the {} world-noise seeds {}..={} (every seed's\n\
                 # slots: {name}.seeds.csv): nmse_lin_mean (Tr C_e / MSE_max), est_err_lin_mean\n\
                 # (|alpha_e - alpha_hat|^2 / MSE_max), scheduled_mean and served_mean (users), rate_sum_mean\n\
                 # (bit/s/Hz, the slot's summed secure rate of the served users). Sums over the seeds:\n\
                 # leakage_violations_total (users), nav_infeasible_seeds (seeds). Positions (m) of seed {}\n\
                 # only: qb (I-UAV), qe (true E-UAV), qe_hat (its estimate).\n\
                 n,qb_x,qb_y,qb_z,qe_x,qe_y,qe_z,qe_hat_x,qe_hat_y,qe_hat_z,nmse_lin_mean,est_err_lin_mean,scheduled_mean,served_mean,rate_sum_mean,leakage_violations_total,nav_infeasible_seeds\n",
                src.label,
                rs.len(),
                rs[0].config.seed,
                rs[rs.len() - 1].config.seed,
                first.config.seed
            );
            let mut seeds_csv = format!(
                "# isnc reproduce: series/{name}.seeds.csv, run {slug} of scenario variant `{}` (docs/outputs.md).\n\
                 # One row per world-noise seed and slot, nothing averaged, every real in full (it reads\n\
                 # back to the run's f64): the means of series/{name}.csv are over these rows' seeds.\n\
                 {}\n",
                src.label,
                crate::sim::metrics::SLOT_COLUMNS
            );
            for r in &rs {
                crate::sim::metrics::slot_rows(&mut seeds_csv, r.config.seed, &r.slots);
            }
            for i in 0..n {
                let m = &first.slots[i];
                let _ = write!(csv, "{}", m.n);
                for v in m.q_b.iter().chain(&m.q_e).chain(&m.q_e_hat) {
                    let _ = write!(csv, ",{v:.4}");
                }
                let k = rs.len() as f64;
                let mean = |f: &dyn Fn(&SlotMetrics) -> f64| {
                    rs.iter().map(|r| f(&r.slots[i])).sum::<f64>() / k
                };
                let _ = writeln!(
                    csv,
                    ",{:.6e},{:.6e},{:.4},{:.4},{:.4},{},{}",
                    mean(&|s| s.nmse_lin),
                    mean(&|s| s.est_err_lin),
                    mean(&|s| s.scheduled as f64),
                    mean(&|s| s.served as f64),
                    mean(&|s| s.rate_sum),
                    rs.iter()
                        .map(|r| r.slots[i].leakage_violations)
                        .sum::<usize>(),
                    rs.iter().filter(|r| !r.slots[i].nav_feasible).count()
                );
            }
            write_atomic(&series.join(format!("{name}.csv")), csv.as_bytes())?;
            write_atomic(
                &series.join(format!("{name}.seeds.csv")),
                seeds_csv.as_bytes(),
            )?;
        }
    }
    write_atomic(&dir.join("runs.csv"), rows.as_bytes())
}

/// The claims of scenario `index` of the campaign.
pub fn claims_of(results: &[RunResult], campaign: &Campaign, index: usize) -> Vec<Claim> {
    crate::paper::claims::evaluate(&RunSet::of(results, &campaign.sources[index].hash))
}

pub(super) fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

/// `summary.md`: per scenario the claims table (the paper's sentence, the test, mean +/- 95 %
/// interval, verdict), the claims' parts, claim 9's two readings, leakage as a rate; then the
/// runs. Deterministic: a function of the results only (no times), so a sharded campaign and an
/// unsharded one write the same file.
pub fn summary_markdown(results: &[RunResult], campaign: &Campaign, figures: &[String]) -> String {
    let mut md = String::from("# isnc reproduce: the paper's Section IV, measured over seeds\n\n");
    let _ = writeln!(
        md,
        "{} runs, {} world-noise seeds per run ({}), the same seeds for every scheme (paired). \
         Numbers are mean ± half width of the two-sided 95 % Student-t interval over the seeds; a comparison of runs \
         is judged on the per-seed paired differences. Verdict: **holds** when the claim's inequality holds with 95 % \
         confidence (the whole interval on the claim's side), **not significant** when only the mean agrees, \
         **does not hold** otherwise; a claim of several inequalities takes its worst part's verdict. \
         Leakage is a rate: violations per scheduled user-slot with the Wilson 95 % interval (pooled over the seeds and runs \
         named; violations cluster in time, at the E-UAV's turns, so the pooled interval is optimistic). None of the claims' \
         thresholds is tuned. The files beside this one (schemas: docs/outputs.md, and each file's `#` header): \
         `runs.csv` (a row per run and seed), `series/<run>.csv` (per-slot means over the seeds), \
         `series/<run>.seeds.csv` (every seed's slots); a run's name is spelled the same in all of them.\n",
        results.len(),
        campaign.n_seeds,
        match (campaign.seeds.first(), campaign.seeds.last()) {
            (Some(a), Some(b)) => format!("{a}..={b}"),
            _ => "none".into(),
        }
    );
    for i in 0..campaign.scenarios {
        let src = &campaign.sources[i];
        let set = RunSet::of(results, &src.hash);
        let claims = crate::paper::claims::evaluate(&set);
        let held = claims.iter().filter(|c| c.holds()).count();
        let held8 = claims.iter().filter(|c| c.holds() && c.id <= 8).count();
        let _ = writeln!(
            md,
            "## Scenario `{}`: {held} of {} claims hold with 95 % confidence ({held8} of claims 1-8)\n",
            src.scenario.name,
            claims.len()
        );
        let _ = writeln!(
            md,
            "Scenario hash `{}`; sigma_b^2 = {:.1} dBm; Q = diag({}); bound margin {}; {} seeds.\n",
            src.hash,
            10.0 * (src.scenario.params().noise_echo * 1e3).log10(),
            src.scenario
                .config
                .tracker()
                .process_noise
                .iter()
                .map(|x| format!("{x}"))
                .collect::<Vec<_>>()
                .join(", "),
            src.scenario.mission().bound_margin,
            set.seed_list().len()
        );
        md.push_str(
            "| # | the paper (Section) | test | measured | verdict |\n|---|---|---|---|---|\n",
        );
        for c in &claims {
            let _ = writeln!(
                md,
                "| {} | {} ({}) | {} | {} | **{}** |",
                c.id,
                md_escape(c.quote),
                c.section,
                md_escape(c.test),
                md_escape(&c.measured),
                c.verdict.label()
            );
        }
        let why: Vec<String> = claims
            .iter()
            .filter_map(|c| {
                c.why
                    .as_ref()
                    .map(|w| format!("- claim {}: {}", c.id, md_escape(w)))
            })
            .collect();
        if !why.is_empty() {
            md.push_str("\nWhy the others do not hold, measured:\n\n");
            md.push_str(&why.join("\n"));
            md.push('\n');
        }
        md.push_str("\n<details><summary>Every inequality</summary>\n\n| # | inequality | mean ± 95 % | asserted | verdict |\n|---|---|---|---|---|\n");
        for c in &claims {
            for p in &c.parts {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} |",
                    c.id,
                    md_escape(&p.label),
                    p.shown,
                    p.relation,
                    p.verdict.label()
                );
            }
        }
        md.push_str("\n</details>\n\n");
        // Claim 9's two readings.
        let i0 = Setting::baseline(&ISNC, 0.0);
        let g0 = Setting::baseline(&GS, 0.0);
        let show = |s: Setting, f: fn(&crate::sim::metrics::RunSummary) -> f64| {
            set.paired(&[s], |x| f(x[0]))
                .map(|v| Interval::of(&v).show(3))
                .unwrap_or_else(|| "-".into())
        };
        let _ = writeln!(
            md,
            "**Claim 9, two readings of \"average data rate\"** (lambda = 0.5, omega = 0, L = 5): \
             (a) per-user average over the K = {} users (the rate figures): ISNC {}, GS {} bit/s/Hz; \
             (b) average rate per served user-slot: ISNC {}, GS {} bit/s/Hz. \
             The claim is judged on (a): the sentence reads its numbers off the trade-off figure, whose rate axis is (a), and (a) \
             is the quantity of claims 4-8. The paper's 4.95 contradicts its own F(9) = 0 under (a) (at most 9 users at R_min: \
             at most 4.5), and under (b) a value below R_min = 5 is impossible by the definition of securely served, \
             so only the ratio to GS and the NMSE are tested.\n",
            src.scenario.params().users,
            show(i0, |s| s.avg_rate),
            show(g0, |s| s.avg_rate),
            show(i0, |s| s.rate_per_served()),
            show(g0, |s| s.rate_per_served()),
        );
        let _ = writeln!(
            md,
            "**Tracker consistency** (ISNC, lambda = 0.5, L = 5, omega = 0; position NEES of the \
             prediction, 3 expected): {}.\n",
            consistency(&set)
        );
        // Leakage as a rate.
        md.push_str("### Leakage against the true wiretap channel\n\n");
        let base_runs: Vec<&RunResult> = set.runs.clone();
        let (all, covered) = leakage(base_runs.iter().copied());
        let _ = writeln!(
            md,
            "All runs of the scenario: {} violations per scheduled user-slot; in slots where the bound covered the true \
             prediction error (allocator defects, must be 0): {}.\n",
            all.show(),
            covered.map_or("not recorded (the closed loop does not fill `bound_covered` yet)".into(), |c| c.to_string())
        );
        md.push_str("| scheme | violations / scheduled user-slots (Wilson 95 %) | where the bound covered |\n|---|---|---|\n");
        for &s in &SCHEMES {
            let (p, c) = leakage(base_runs.iter().copied().filter(|r| r.config.scheme == s));
            let _ = writeln!(
                md,
                "| {} | {} | {} |",
                s.label,
                p.show(),
                c.map_or("-".into(), |c| c.to_string())
            );
        }
        md.push('\n');
        bound_tables(&mut md, results, campaign, i, &set);
        // Runs of the scenario.
        md.push_str("### Runs (mean ± 95 % over the seeds)\n\n| run | NMSE (lin) | est. error (lin) | pos. error (m) | rate (bit/s/Hz) | served | leakage rate (Wilson 95 %) | invalid nav (per run) | errors |\n|---|---|---|---|---|---|---|---|---|\n");
        let mut settings: BTreeMap<String, Vec<&RunResult>> = BTreeMap::new();
        for r in &set.runs {
            settings.entry(r.config.slug()).or_default().push(r);
        }
        for (slug, rs) in &settings {
            let by_seed: BTreeMap<u64, &RunResult> =
                rs.iter().map(|r| (r.config.seed, *r)).collect();
            let (p, _) = leakage(rs.iter().copied());
            let _ = writeln!(
                md,
                "| {slug} | {} | {} | {} | {} | {} | {} | {} | {} |",
                interval_of(&by_seed, |r| r.summary.mean_nmse_lin).show(4),
                interval_of(&by_seed, |r| r.summary.mean_est_err_lin).show(4),
                interval_of(&by_seed, |r| r.summary.mean_pos_err_m).show(3),
                interval_of(&by_seed, |r| r.summary.avg_rate).show(3),
                interval_of(&by_seed, |r| r.summary.mean_served).show(2),
                p.show(),
                interval_of(&by_seed, |r| r.summary.invalid_nav_slots.len() as f64).show(1),
                rs.iter().map(|r| r.summary.errors).sum::<usize>()
            );
        }
        md.push('\n');
    }
    md.push_str("## Figures\n\n");
    for f in figures {
        let _ = writeln!(md, "- `{f}.png` / `{f}.svg`");
    }
    md
}

/// The bound's settings (the margin sweep, and the paper's bound as written next to the default)
/// and the bound's size against the actual error per distance band, for scenario `i` of the
/// campaign (`set` its runs).
fn bound_tables(
    md: &mut String,
    results: &[RunResult],
    campaign: &Campaign,
    i: usize,
    set: &RunSet<'_>,
) {
    md.push_str("**The bound's settings** (ISNC, L = 5, omega = 0): `[bound] margin`, a factor on the DNN's sigma_h^2 (1: the default), and `[bound] input`: the default feeds the DNN the whole predicted position covariance and applies the calibrated margin; `paper` feeds its diagonal (sigma_x^2, sigma_y^2, sigma_z^2) with no margin, as the paper specifies. Bound / error: the geometric mean over the slots of sigma_h^2 / |h_be - h^_be|^2 (the true error).\n\n| setting | lambda | served users | rate | leakage rate (Wilson 95 %) | where covered | slots covered | bound / error |\n|---|---|---|---|---|---|---|---|\n");
    let margins = campaign.margins.get(i).into_iter().flatten();
    let paper = campaign
        .paper_input
        .get(i)
        .map(|idx| ("input paper".to_string(), *idx));
    let settings = margins
        .map(|(m, idx)| (format!("margin {m}"), *idx))
        .chain(paper);
    for (name, idx) in settings {
        let vset = RunSet::of(results, &campaign.sources[idx].hash);
        for lam in MARGIN_LAMBDAS {
            let by_seed = vset.seeds(Setting::isnc(lam, 5, 0.0));
            if by_seed.is_empty() {
                continue;
            }
            let (p, c) = leakage(by_seed.values().copied());
            let size = BoundSize::of(by_seed.values().copied());
            let _ = writeln!(
                md,
                "| {name} | {lam} | {} | {} | {} | {} | {} of {} | {:.1} |",
                interval_of(&by_seed, |r| r.summary.mean_served).show(2),
                interval_of(&by_seed, |r| r.summary.avg_rate).show(3),
                p.show(),
                c.map_or("-".into(), |c| c.to_string()),
                size.covered.0,
                size.covered.1,
                size.all.0
            );
        }
    }
    let size = BoundSize::of(set.seeds(Setting::isnc(0.5, 5, 0.0)).into_values());
    let bands: Vec<String> = band_names()
        .iter()
        .zip(size.bands)
        .map(|(e, (g, n))| match n {
            0 => format!("{e}: - (0 slots)"),
            _ => format!("{e}: {g:.1} ({n} slots)"),
        })
        .collect();
    let _ = writeln!(
        md,
        "\n**Bound / error** (ISNC, lambda = 0.5, L = 5, omega = 0, the default input): {:.1} over {} slots; by the true E-UAV distance: {}.\n",
        size.all.0,
        size.all.1,
        bands.join(", ")
    );
}

/// Counts of a claims table: (holds with confidence, of claims 1-8 holding).
pub fn held(claims: &[Claim]) -> (usize, usize) {
    (
        claims
            .iter()
            .filter(|c| c.verdict == Verdict::Holds)
            .count(),
        claims
            .iter()
            .filter(|c| c.verdict == Verdict::Holds && c.id <= 8)
            .count(),
    )
}

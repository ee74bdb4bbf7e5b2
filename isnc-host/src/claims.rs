//! The paper's nine claims of Section IV, each judged against the measured runs with a stated
//! test. A claim that does not hold is reported as measured, never tuned.

use crate::closed_loop::Scheme;
use crate::reproduce::{find, RunResult, LAMBDAS, OMEGAS};

/// One claim, judged.
#[derive(Debug, Clone)]
pub struct Claim {
    /// 1..=9.
    pub id: usize,
    /// The claim, in the paper's words (shortened).
    pub claim: &'static str,
    /// How it is judged.
    pub test: &'static str,
    /// The measured numbers.
    pub measured: String,
    /// Holds / does not hold; None when a needed run is missing.
    pub holds: Option<bool>,
}

/// Position error below which "the estimate follows the truth" (m).
pub const FOLLOWS_M: f64 = 1.0;

/// Judges the nine claims on the runs of `scenario`.
pub fn evaluate(results: &[RunResult], scenario: &str) -> Vec<Claim> {
    let isnc =
        |chase: f64, l: usize, omega: f64| find(results, scenario, Scheme::Isnc, chase, l, omega);
    let base = |s: Scheme, omega: f64| find(results, scenario, s, 0.5, 5, omega);
    let mut out = Vec::new();
    let mut push = |id, claim, test, measured: String, holds: Option<bool>| {
        out.push(Claim {
            id,
            claim,
            test,
            measured,
            holds,
        })
    };

    // (1)
    let (a, b) = (isnc(0.95, 1, 0.0), isnc(0.95, 5, 0.0));
    match (a, b) {
        (Some(a), Some(b)) => push(
            1,
            "at lambda = 0.95 the estimate follows the truth for L = 1 and L = 5",
            "mean position error (slots 20..N) < 1 m for both",
            format!(
                "{:.3} m (L=1), {:.3} m (L=5)",
                a.summary.mean_pos_err_m, b.summary.mean_pos_err_m
            ),
            Some(a.summary.mean_pos_err_m < FOLLOWS_M && b.summary.mean_pos_err_m < FOLLOWS_M),
        ),
        _ => push(
            1,
            "estimate follows truth at lambda = 0.95",
            "",
            "runs missing".into(),
            None,
        ),
    }
    // (2)
    match (a, b) {
        (Some(a), Some(b)) => push(
            2,
            "L = 1 has infeasible navigation slots, L = 5 none (lambda = 0.95)",
            "count of infeasible strict problems: > 0 for L = 1, = 0 for L = 5",
            format!(
                "L=1: {} slots {:?}; L=5: {} slots (paper: 99, 169, 170 and none)",
                a.summary.invalid_nav_slots.len(),
                &a.summary.invalid_nav_slots[..a.summary.invalid_nav_slots.len().min(8)],
                b.summary.invalid_nav_slots.len()
            ),
            Some(!a.summary.invalid_nav_slots.is_empty() && b.summary.invalid_nav_slots.is_empty()),
        ),
        _ => push(2, "L = 1 infeasible slots", "", "runs missing".into(), None),
    }
    // (3)
    let sweep: Option<Vec<&RunResult>> = LAMBDAS.iter().map(|&l| isnc(l, 5, 0.0)).collect();
    match &sweep {
        Some(s) => {
            let nmse: Vec<f64> = s.iter().map(|r| r.summary.mean_nmse_lin).collect();
            push(
                3,
                "sensing degrades as lambda goes 0.95 -> 0.5 -> 0.1 -> -0.95",
                "mean linear NMSE strictly increasing along the sweep (L = 5)",
                format!(
                    "NMSE {:.3} / {:.3} / {:.3} / {:.3}",
                    nmse[0], nmse[1], nmse[2], nmse[3]
                ),
                Some(nmse.windows(2).all(|w| w[0] < w[1])),
            )
        }
        None => push(
            3,
            "sensing degrades with lambda",
            "",
            "runs missing".into(),
            None,
        ),
    }
    // (4)
    match &sweep {
        Some(s) => {
            let r: Vec<f64> = s.iter().map(|r| r.summary.avg_rate).collect();
            let best = r.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            push(
                4,
                "lambda = 0.5 serves best; lambda = +-0.95 worse than lambda in {0.5, 0.1}",
                "average rate at 0.5 is the largest; min(rate at 0.5, 0.1) > max(rate at 0.95, -0.95)",
                format!("rate {:.3} / {:.3} / {:.3} / {:.3} bit/s/Hz (lambda 0.95 / 0.5 / 0.1 / -0.95)", r[0], r[1], r[2], r[3]),
                Some(r[1] >= best && r[1].min(r[2]) > r[0].max(r[3])),
            )
        }
        None => push(
            4,
            "lambda = 0.5 serves best",
            "",
            "runs missing".into(),
            None,
        ),
    }
    // (5), (6)
    let (i, g, w, s) = (
        base(Scheme::Isnc, 0.0),
        base(Scheme::Genius, 0.0),
        base(Scheme::WithoutNavigation, 0.0),
        base(Scheme::Separated, 0.0),
    );
    match (i, g, w, s) {
        (Some(i), Some(g), Some(w), Some(s)) => {
            let (i, g, w, s) = (&i.summary, &g.summary, &w.summary, &s.summary);
            push(
                5,
                "WNS is worst in sensing and service",
                "WNS has the largest NMSE of ISNC/SCSS/WNS and the lowest rate of all four",
                format!(
                    "NMSE ISNC {:.3}, SCSS {:.3}, WNS {:.3}; rate ISNC {:.3}, GS {:.3}, SCSS {:.3}, WNS {:.3}",
                    i.mean_nmse_lin, s.mean_nmse_lin, w.mean_nmse_lin, i.avg_rate, g.avg_rate, s.avg_rate, w.avg_rate
                ),
                Some(
                    w.mean_nmse_lin > i.mean_nmse_lin.max(s.mean_nmse_lin)
                        && w.avg_rate < i.avg_rate.min(g.avg_rate).min(s.avg_rate),
                ),
            );
            let similar = (i.mean_nmse_lin / s.mean_nmse_lin).log10().abs() <= 0.3;
            push(
                6,
                "ISNC ~ SCSS in sensing, ISNC > SCSS in service, ISNC close to GS",
                "NMSE within a factor 2 of SCSS; rate above SCSS; rate >= 90 % of GS",
                format!(
                    "NMSE ISNC {:.3} vs SCSS {:.3}; rate ISNC {:.3} vs SCSS {:.3} vs GS {:.3}",
                    i.mean_nmse_lin, s.mean_nmse_lin, i.avg_rate, s.avg_rate, g.avg_rate
                ),
                Some(similar && i.avg_rate > s.avg_rate && i.avg_rate >= 0.9 * g.avg_rate),
            );
        }
        _ => {
            push(5, "WNS is worst", "", "runs missing".into(), None);
            push(
                6,
                "ISNC ~ SCSS, close to GS",
                "",
                "runs missing".into(),
                None,
            );
        }
    }
    // (7)
    let omegas: Option<Vec<&RunResult>> = OMEGAS.iter().map(|&o| isnc(0.5, 5, o)).collect();
    match &omegas {
        Some(o) => {
            let (first, last) = (&o[0].summary, &o[o.len() - 1].summary);
            let d_nmse = 1.0 - last.mean_nmse_lin / first.mean_nmse_lin;
            let d_rate = 1.0 - last.avg_rate / first.avg_rate.max(1e-12);
            push(
                7,
                "raising omega lowers the NMSE slightly and the rate markedly",
                "from omega = 0 to 5 (lambda = 0.5): NMSE falls, rate falls by a larger fraction",
                format!(
                    "NMSE {:.3} -> {:.3} ({:+.1} %), rate {:.3} -> {:.3} ({:+.1} %)",
                    first.mean_nmse_lin,
                    last.mean_nmse_lin,
                    -100.0 * d_nmse,
                    first.avg_rate,
                    last.avg_rate,
                    -100.0 * d_rate
                ),
                Some(d_nmse > 0.0 && d_rate > d_nmse),
            )
        }
        None => push(7, "omega trade-off", "", "runs missing".into(), None),
    }
    // (8)
    let scss1 = base(Scheme::Separated, 1.0).or(s);
    let region: Vec<&RunResult> = results
        .iter()
        .filter(|r| {
            r.config.scenario == scenario
                && r.config.scheme == Scheme::Isnc
                && r.config.look_ahead == 5
        })
        .collect();
    match scss1 {
        Some(sc) if !region.is_empty() => {
            let dom = region.iter().find(|r| {
                r.summary.mean_nmse_lin <= sc.summary.mean_nmse_lin
                    && r.summary.avg_rate >= sc.summary.avg_rate
            });
            push(
                8,
                "SCSS lies inside ISNC's trade-off region",
                "some ISNC run (L = 5) has both lower NMSE and higher rate than SCSS",
                match dom {
                    Some(d) => format!(
                        "SCSS ({:.3}, {:.3}) dominated by ISNC lambda={} omega={} ({:.3}, {:.3}) [NMSE, rate]",
                        sc.summary.mean_nmse_lin, sc.summary.avg_rate, d.config.chase, d.config.omega, d.summary.mean_nmse_lin, d.summary.avg_rate
                    ),
                    None => format!("SCSS ({:.3}, {:.3}) [NMSE, rate] is dominated by no ISNC run", sc.summary.mean_nmse_lin, sc.summary.avg_rate),
                },
                Some(dom.is_some()),
            )
        }
        _ => push(
            8,
            "SCSS inside the trade-off region",
            "",
            "runs missing".into(),
            None,
        ),
    }
    // (9)
    match (i, g) {
        (Some(i), Some(g)) => push(
            9,
            "lambda = 0.5, omega = 0: ISNC 4.95 vs GS 5 bit/s/Hz, NMSE 0.13 vs 0",
            "ISNC rate >= 95 % of GS and ISNC linear NMSE <= 0.26 (twice the paper's 0.13)",
            format!(
                "rate ISNC {:.3} vs GS {:.3} bit/s/Hz; NMSE ISNC {:.3} vs GS {:.3}",
                i.summary.avg_rate,
                g.summary.avg_rate,
                i.summary.mean_nmse_lin,
                g.summary.mean_nmse_lin
            ),
            Some(
                i.summary.avg_rate >= 0.95 * g.summary.avg_rate && i.summary.mean_nmse_lin <= 0.26,
            ),
        ),
        _ => push(9, "ISNC vs GS", "", "runs missing".into(), None),
    }
    out
}

//! The reproduction's figures (PNG + SVG), one per simulation figure of Section IV, with the
//! seeds' intervals as bands or error bars.

use super::*;
use crate::figure::{Figure, Legend, Marker, Points, Series, Style, PALETTE};
use crate::sim::schemes::{Scheme, ISNC, SCHEMES};
use plotters::style::RGBColor;

pub(super) fn xy(slots: &[SlotMetrics], f: impl Fn(&SlotMetrics) -> (f64, f64)) -> Vec<(f64, f64)> {
    slots.iter().map(f).collect()
}

/// Per-slot mean and 95 % interval over seeds of `f` (slots where every seed is finite).
pub(super) fn per_slot_band(
    runs: &BTreeMap<u64, &RunResult>,
    f: impl Fn(&SlotMetrics) -> f64,
) -> (Points, Points) {
    let n = runs.values().map(|r| r.slots.len()).min().unwrap_or(0);
    let (mut pts, mut bars) = (Vec::new(), Vec::new());
    for i in 0..n {
        let v: Vec<f64> = runs.values().map(|r| f(&r.slots[i])).collect();
        if v.iter().all(|x| x.is_finite()) {
            let iv = Interval::of(&v);
            let slot = runs.values().next().map_or(i + 1, |r| r.slots[i].n);
            pts.push((slot as f64, iv.mean));
            bars.push(if iv.n > 1 {
                (iv.lo, iv.hi)
            } else {
                (iv.mean, iv.mean)
            });
        }
    }
    (pts, bars)
}

pub(super) fn bar(iv: &Interval) -> (f64, f64) {
    if iv.n > 1 {
        (iv.lo, iv.hi)
    } else {
        (iv.mean, iv.mean)
    }
}

/// Adds the trajectory decorations: start (square) and end (cross) markers of a path.
pub(super) fn ends(
    fig: Figure,
    label: &str,
    path: &[(f64, f64)],
    color: plotters::style::RGBColor,
) -> Figure {
    match (path.first(), path.last()) {
        (Some(a), Some(b)) => fig
            .with(
                Series::new(format!("{label} start"), vec![*a], Style::Points)
                    .marker(Marker::Square)
                    .color(color),
            )
            .with(
                Series::new(format!("{label} end"), vec![*b], Style::Points)
                    .marker(Marker::Cross)
                    .color(color),
            ),
        _ => fig,
    }
}

pub(super) const TRUTH: plotters::style::RGBColor = plotters::style::RGBColor(0, 0, 0);
pub(super) const GU: plotters::style::RGBColor = plotters::style::RGBColor(90, 90, 90);

/// Writes every figure of Section IV for scenario `index` of the campaign into `dir` (PNG and
/// SVG); returns the stems.
pub fn figures(
    results: &[RunResult],
    campaign: &Campaign,
    index: usize,
    dir: &Path,
) -> Result<Vec<String>> {
    let src = &campaign.sources[index];
    let sc = &src.scenario;
    let set = RunSet::of(results, &src.hash);
    let name = runs::safe_name(&sc.name);
    let title_name = &sc.name;
    let n_seeds = set.seed_list().len();
    let first_seed = set.seed_list().first().copied().unwrap_or(0);
    let users: Vec<(f64, f64)> = sc.users()[..sc.params().users]
        .iter()
        .map(|u| (u.x, u.y))
        .collect();
    let gus = || {
        Series::new("GUs", users.clone(), Style::Points)
            .marker(Marker::Triangle)
            .color(GU)
    };
    let boxed = |mut f: Figure| {
        f.x_range = Some((sc.params().q_min.x, sc.params().q_max.x));
        f.y_range = Some((sc.params().q_min.y, sc.params().q_max.y));
        f
    };
    let mut written = Vec::new();
    let mut save = |f: Figure, stem: &str| -> Result<()> {
        f.save(&dir.join(stem))?;
        written.push(stem.to_string());
        Ok(())
    };
    let isnc = Setting::isnc;
    // Trajectories for L = 1 and 5 at lambda = 0.95 (first seed; invalid slots marked).
    for l in [1, 5] {
        if let Some(r) = set.first(isnc(0.95, l, 0.0)) {
            let invalid: Vec<(f64, f64)> = r
                .slots
                .iter()
                .filter(|s| !s.nav_feasible)
                .map(|s| (s.q_b[0], s.q_b[1]))
                .collect();
            let iuav = xy(&r.slots, |s| (s.q_b[0], s.q_b[1]));
            let truth = xy(&r.slots, |s| (s.q_e[0], s.q_e[1]));
            let f = Figure::new(
                format!("Trajectories, L = {l}, lambda = 0.95 ({title_name}, seed {first_seed})"),
                "x (m)",
                "y (m)",
            )
            .with(Series::new("I-UAV", iuav.clone(), Style::Line).color(PALETTE[0]))
            .with(
                Series::new(
                    "E-UAV estimate",
                    xy(&r.slots, |s| (s.q_e_hat[0], s.q_e_hat[1])),
                    Style::Dashed,
                )
                .width(3)
                .color(PALETTE[3]),
            )
            .with(
                Series::new("E-UAV truth", truth.clone(), Style::Line)
                    .width(1)
                    .color(TRUTH),
            )
            .with(gus())
            .with(
                Series::new(
                    format!("invalid slots ({})", invalid.len()),
                    invalid,
                    Style::Points,
                )
                .color(PALETTE[1]),
            );
            let f = ends(f, "I-UAV", &iuav, PALETTE[0]);
            let f = ends(f, "E-UAV", &truth, TRUTH);
            save(boxed(f), &format!("{name}-trajectory-L{l}"))?;
        }
    }
    // Trajectories and estimates for the lambdas (L = 5, first seed).
    let mut traj = Figure::new(
        format!("I-UAV trajectory for different lambda, L = 5 ({title_name}, seed {first_seed})"),
        "x (m)",
        "y (m)",
    );
    let mut est = Figure::new(
        format!("E-UAV estimate for different lambda, L = 5 ({title_name}, seed {first_seed})"),
        "x (m)",
        "y (m)",
    );
    for (i, l) in LAMBDAS.iter().enumerate() {
        if let Some(r) = set.first(isnc(*l, 5, 0.0)) {
            let path = xy(&r.slots, |s| (s.q_b[0], s.q_b[1]));
            traj = traj.with(
                Series::new(format!("lambda = {l}"), path.clone(), Style::Line).color(PALETTE[i]),
            );
            if i == 0 {
                traj = ends(traj, "I-UAV", &path[..1], TRUTH);
            }
            est = est.with(
                Series::new(
                    format!("estimate, lambda = {l}"),
                    xy(&r.slots, |s| (s.q_e_hat[0], s.q_e_hat[1])),
                    Style::Dashed,
                )
                .color(PALETTE[i]),
            );
        }
    }
    if let Some(r) = set.first(isnc(0.5, 5, 0.0)) {
        let truth = xy(&r.slots, |s| (s.q_e[0], s.q_e[1]));
        est = est.with(
            Series::new("E-UAV truth", truth.clone(), Style::Line)
                .width(1)
                .color(TRUTH),
        );
        est = ends(est, "E-UAV", &truth, TRUTH);
    }
    save(
        boxed(traj.with(gus())),
        &format!("{name}-trajectory-lambda"),
    )?;
    save(boxed(est.with(gus())), &format!("{name}-estimate-lambda"))?;
    // NMSE, error, CCDF and rate for L and lambda: means over the seeds with 95 % bands.
    let seeds_note = format!("mean of {n_seeds} seeds, 95 % band");
    let per_slot = |title: &str,
                    y: &str,
                    f: &dyn Fn(&SlotMetrics) -> f64,
                    runs: &[(String, Setting, RGBColor, Style)]| {
        let mut fig = Figure::new(format!("{title} ({title_name}; {seeds_note})"), "slot n", y);
        for (label, s, color, style) in runs {
            let (pts, bars) = per_slot_band(&set.seeds(*s), |m| f(m).log10());
            fig = fig.with(
                Series::new(label.clone(), pts, *style)
                    .color(*color)
                    .y_bars(bars),
            );
        }
        fig
    };
    let ccdf = |title: &str, runs: &[(String, Setting, RGBColor, Style)]| {
        let mut fig = Figure::new(
            format!("{title} ({title_name}; {seeds_note})"),
            "m (users)",
            "F(m) = P(securely served > m)",
        );
        for (label, s, color, style) in runs {
            let by_seed = set.seeds(*s);
            let k = by_seed
                .values()
                .map(|r| r.summary.ccdf.len())
                .min()
                .unwrap_or(0);
            let (mut pts, mut bars) = (Vec::new(), Vec::new());
            for m in 0..k {
                let iv = interval_of(&by_seed, |r| r.summary.ccdf[m]);
                pts.push((m as f64, iv.mean));
                bars.push(bar(&iv));
            }
            fig = fig.with(
                Series::new(label.clone(), pts, *style)
                    .color(*color)
                    .y_bars(bars),
            );
        }
        fig.y_range = Some((0.0, 1.05));
        fig
    };
    let lam_runs: Vec<(String, Setting, RGBColor, Style)> = [5, 1]
        .iter()
        .flat_map(|&l| LAMBDAS.iter().enumerate().map(move |(i, &lam)| (l, i, lam)))
        .map(|(l, i, lam)| {
            (
                format!("L = {l}, lambda = {lam}"),
                isnc(lam, l, 0.0),
                PALETTE[if l == 5 { i } else { i + 4 }],
                if l == 5 { Style::Line } else { Style::Dashed },
            )
        })
        .filter(|(_, s, _, _)| !set.seeds(*s).is_empty())
        .collect();
    save(
        per_slot(
            "Tracking NMSE",
            "log10 NMSE = log10(Tr C_e / MSE_max)",
            &|s| s.nmse_lin,
            &lam_runs,
        ),
        &format!("{name}-nmse-lambda"),
    )?;
    save(
        per_slot(
            "Estimation error",
            "log10 |alpha_e - alpha_hat|^2 / MSE_max",
            &|s| s.est_err_lin,
            &lam_runs,
        ),
        &format!("{name}-error-lambda"),
    )?;
    save(
        ccdf("CCDF of securely served users", &lam_runs),
        &format!("{name}-ccdf-lambda"),
    )?;
    let mut rate = Figure::new(
        format!("Average data rate per user ({title_name}; {seeds_note})"),
        "lambda",
        "average rate per user (bit/s/Hz)",
    );
    for (i, l) in [1, 5].iter().enumerate() {
        let (mut pts, mut bars) = (Vec::new(), Vec::new());
        for lam in LAMBDAS {
            let by_seed = set.seeds(isnc(lam, *l, 0.0));
            if !by_seed.is_empty() {
                let iv = interval_of(&by_seed, |r| r.summary.avg_rate);
                pts.push((lam, iv.mean));
                bars.push(bar(&iv));
            }
        }
        pts.reverse();
        bars.reverse();
        rate = rate.with(
            Series::new(format!("L = {l}"), pts, Style::LinePoints)
                .color(PALETTE[i])
                .y_bars(bars),
        );
    }
    rate.legend = Legend::LowerMiddle;
    save(rate, &format!("{name}-rate-lambda"))?;
    // Baselines (L = 5, lambda = 0.5).
    let base: Vec<(String, Setting, RGBColor, Style)> = SCHEMES
        .iter()
        .map(|&s| {
            (
                s.label.to_string(),
                Setting::baseline(s, 0.0),
                s.style.color,
                Style::Line,
            )
        })
        .filter(|(_, s, _, _)| !set.seeds(*s).is_empty())
        .collect();
    let mut traj = Figure::new(
        format!(
            "Trajectories of the schemes, L = 5, lambda = 0.5 ({title_name}, seed {first_seed})"
        ),
        "x (m)",
        "y (m)",
    );
    let mut truth = Vec::new();
    for (label, s, color, _) in &base {
        if let Some(r) = set.first(*s) {
            traj = traj.with(
                Series::new(
                    format!("I-UAV {label}"),
                    xy(&r.slots, |s| (s.q_b[0], s.q_b[1])),
                    Style::Line,
                )
                .color(*color),
            );
            if truth.is_empty() {
                truth = xy(&r.slots, |s| (s.q_e[0], s.q_e[1]));
            }
        }
    }
    traj = traj.with(
        Series::new("E-UAV truth", truth.clone(), Style::Dashed)
            .width(1)
            .color(TRUTH),
    );
    traj = ends(traj, "E-UAV", &truth, TRUTH);
    save(
        boxed(traj.with(gus())),
        &format!("{name}-trajectory-schemes"),
    )?;
    let sensing: Vec<(String, Setting, RGBColor, Style)> = base
        .iter()
        .filter(|(_, s, _, _)| !s.scheme.knows_truth())
        .cloned()
        .collect();
    let genius: Vec<&str> = SCHEMES
        .iter()
        .filter(|s| s.knows_truth())
        .map(|s| s.label)
        .collect();
    let zero = format!("{} is 0", genius.join(", "));
    save(
        per_slot(
            &format!("Tracking NMSE of the schemes ({zero})"),
            "log10 NMSE = log10(Tr C_e / MSE_max)",
            &|s| s.nmse_lin,
            &sensing,
        ),
        &format!("{name}-nmse-schemes"),
    )?;
    save(
        per_slot(
            &format!("Estimation error of the schemes ({zero})"),
            "log10 |alpha_e - alpha_hat|^2 / MSE_max",
            &|s| s.est_err_lin,
            &sensing,
        ),
        &format!("{name}-error-schemes"),
    )?;
    save(
        ccdf("CCDF of securely served users, schemes", &base),
        &format!("{name}-ccdf-schemes"),
    )?;
    let mut rate = Figure::new(
        format!("Average data rate per user, schemes ({title_name}; {seeds_note})"),
        format!(
            "scheme ({})",
            SCHEMES
                .iter()
                .enumerate()
                .map(|(i, s)| format!("{i} {}", s.label))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        "average rate per user (bit/s/Hz)",
    );
    for (i, (label, s, color, _)) in base.iter().enumerate() {
        let iv = interval_of(&set.seeds(*s), |r| r.summary.avg_rate);
        rate = rate.with(
            Series::new(label.clone(), vec![(i as f64, iv.mean)], Style::Points)
                .color(*color)
                .y_bars(vec![bar(&iv)])
                .labels(vec![format!("{label} {}", iv.show(2))]),
        );
    }
    rate.x_range = Some((-0.5, base.len() as f64 - 0.5));
    save(rate, &format!("{name}-rate-schemes"))?;
    // Trade-off: average NMSE vs average rate, with both intervals, swept points labelled.
    let point = |s: Setting| {
        let by_seed = set.seeds(s);
        (!by_seed.is_empty()).then(|| {
            (
                interval_of(&by_seed, |r| r.summary.mean_nmse_lin),
                interval_of(&by_seed, |r| r.summary.avg_rate),
            )
        })
    };
    let sweep = |name: String, settings: Vec<(String, Setting)>, color: RGBColor, style: Style| {
        let (mut pts, mut xb, mut yb, mut labels) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (label, s) in settings {
            if let Some((x, y)) = point(s) {
                pts.push((x.mean, y.mean));
                xb.push(bar(&x));
                yb.push(bar(&y));
                labels.push(label);
            }
        }
        Series::new(name, pts, style)
            .color(color)
            .x_bars(xb)
            .y_bars(yb)
            .labels(labels)
    };
    let mut trade = Figure::new(
        format!("Sensing-communication trade-off ({title_name}; {seeds_note} as bars)"),
        "average tracking NMSE (linear)",
        "average rate per user (bit/s/Hz)",
    )
    .with(sweep(
        "ISNC, lambda = 0.5, omega = 0 .. 5".into(),
        OMEGAS
            .iter()
            .map(|&o| (format!("w={o}"), isnc(0.5, 5, o)))
            .collect(),
        ISNC.style.color,
        Style::LinePoints,
    ))
    .with(sweep(
        "ISNC, omega = 1, lambda = -0.95 .. 0.95".into(),
        TRADEOFF_LAMBDAS
            .iter()
            .map(|&l| (format!("l={l}"), isnc(l, 5, 1.0)))
            .collect(),
        PALETTE[4],
        Style::LinePoints,
    ));
    for s in Scheme::baselines() {
        let omegas: &[f64] = if s.weighs_sensing() {
            &[0.0, 1.0]
        } else {
            &[0.0]
        };
        trade = trade.with(
            sweep(
                if s.weighs_sensing() {
                    format!("{} (omega = 0, 1)", s.label)
                } else {
                    format!("{} (omega is 0 by design)", s.label)
                },
                omegas
                    .iter()
                    .map(|&o| (format!("{} w={o}", s.label), Setting::baseline(s, o)))
                    .collect(),
                s.style.color,
                Style::Points,
            )
            .marker(s.style.marker),
        );
    }
    trade.legend = Legend::LowerRight;
    save(trade, &format!("{name}-tradeoff"))?;
    // Coverage trade-off: leakage rate vs securely served users over the bound margins.
    let mut cov = Figure::new(
        format!("Bound margin: leakage vs service, ISNC L = 5, omega = 0 ({title_name}; {n_seeds} seeds)"),
        "securely served users per slot (mean, 95 % interval)",
        "leakage violations per scheduled user-slot (Wilson 95 %)",
    );
    for (i, lam) in MARGIN_LAMBDAS.iter().enumerate() {
        let (mut pts, mut xb, mut yb, mut labels) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for (m, idx) in campaign.margins.get(index).into_iter().flatten() {
            let mset = RunSet::of(results, &campaign.sources[*idx].hash);
            let by_seed = mset.seeds(isnc(*lam, 5, 0.0));
            if by_seed.is_empty() {
                continue;
            }
            let served = interval_of(&by_seed, |r| r.summary.mean_served);
            let (p, _) = leakage(by_seed.values().copied());
            pts.push((served.mean, p.rate));
            xb.push(bar(&served));
            yb.push((p.lo, p.hi));
            labels.push(format!("margin {m}"));
        }
        cov = cov.with(
            Series::new(format!("lambda = {lam}"), pts, Style::LinePoints)
                .color(PALETTE[i])
                .x_bars(xb)
                .y_bars(yb)
                .labels(labels),
        );
    }
    cov.legend = Legend::UpperLeft;
    save(cov, &format!("{name}-margin"))?;
    Ok(written)
}

//! `isnc track`: the EKF against the simulated world; per-slot CSV, figures, summary line.

use crate::figure::{Figure, Series, Style};
use crate::output::{ensure_dir, shown, write_atomic};
use crate::precision::Precision;
use crate::scenario::Scenario;
use crate::sim::track::{TrackOptions, TrackRun};
use crate::Result;
use isnc_core::tracking::UpdateKind;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `isnc track`.
#[derive(Debug, clap::Args)]
pub(super) struct TrackArgs {
    /// Scenario: a `.toml` file, or a preset embedded in the binary (paper, table-literal,
    /// ideal-sic).
    #[arg(long, default_value = crate::scenario::DEFAULT)]
    pub scenario: String,
    #[command(flatten)]
    pub set: super::SetArgs,
    /// lambda of eq. Navigation_Destination, in (-1, 1) (default: the scenario's `chase`).
    #[arg(long, allow_hyphen_values = true)]
    pub chase: Option<f64>,
    /// Output folder for track.csv and the figures.
    #[arg(long, default_value = "out/track")]
    pub out: PathBuf,
    /// Seed of the world's noise (default: the scenario's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Scalar type of the tracker.
    #[arg(long, value_enum, default_value = "f64")]
    pub precision: Precision,
    /// Navigation look-ahead L (1 ..= 8).
    #[arg(long, default_value_t = 5)]
    pub look_ahead: usize,
}

/// Runs `isnc track`.
pub(super) fn run(args: &TrackArgs) -> Result<ExitCode> {
    let sc = Scenario::resolve_with(&args.scenario, &args.set.set)?;
    let opts = TrackOptions {
        mission: isnc_core::mission::Mission {
            chase: args.chase.unwrap_or(sc.mission().chase),
            look_ahead: args.look_ahead,
            ..*sc.mission()
        },
        seed: args.seed.unwrap_or(sc.seed),
    };
    opts.mission.validate()?;
    ensure_dir(&args.out)?;
    eprintln!(
        "isnc track: scenario {} ({}), lambda = {}, seed = {}, {} slots",
        sc.name,
        sc.file.display(),
        opts.mission.chase,
        opts.seed,
        sc.params().slots
    );
    let run = match args.precision {
        Precision::F32 => TrackRun::run::<f32>(&sc, opts)?,
        Precision::F64 => TrackRun::run::<f64>(&sc, opts)?,
    };
    write_atomic(&args.out.join("track.csv"), csv(&run).as_bytes())?;
    figures(&run, &sc, &args.out, opts.mission.chase)?;
    let s = run.summary();
    eprintln!(
        "isnc track: wrote {}/track.csv, track_xy.{{png,svg}}, track_nmse.{{png,svg}}",
        args.out.display()
    );
    println!(
        "scenario={} chase={} seed={} slots={} mean_pos_err_m={:.4} mean_nmse_lin={:.4} mean_nmse_log10={:.3} \
         mean_est_err_lin={:.4} final_pos_err_m={:.4} rejected={} missed={} errors={} invalid_slots={} \
         nees_straight={} nees_turn={} nees_turn_own={}",
        sc.name,
        opts.mission.chase,
        opts.seed,
        run.slots.len(),
        s.mean_pos_err_m,
        s.mean_nmse_lin,
        s.mean_nmse_log10,
        s.mean_est_err_lin,
        s.final_pos_err_m,
        s.rejected,
        s.missed,
        s.errors,
        s.invalid_slots.len(),
        shown(s.consistency.straight.mean(), |x| format!("{x:.3}")),
        shown(s.consistency.turn.mean(), |x| format!("{x:.3}")),
        shown(s.consistency.turn_own.mean(), |x| format!("{x:.3}"))
    );
    if !s.invalid_slots.is_empty() {
        eprintln!(
            "isnc track: infeasible navigation (penalized fallback) in slots {:?}",
            s.invalid_slots
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn kind_name(o: &std::result::Result<UpdateKind, isnc_core::Error>) -> String {
    match o {
        Ok(k) => k.name().to_string(),
        Err(e) => format!("error: {e}").replace(',', ";"),
    }
}

/// One row per slot: own state, measurement (empty when missed), truth, estimate, covariance
/// diagonal, NIS, SNR, update outcome.
fn csv(run: &TrackRun) -> String {
    let mut out = String::from(
        "# isnc track: track.csv, one row per slot n of one run (docs/outputs.md). qb/vb: the I-UAV's own\n\
         # position (m) and velocity (m/s); z_*: the echo's measurement (range m, range rate m/s, azimuth\n\
         # rad, sine of the elevation; empty: missed); true_*/est_*: the E-UAV's true and estimated state\n\
         # (m, m/s); var_*: the posterior covariance's diagonal (m^2, m^2/s^2); nis; snr (linear); update:\n\
         # the tracker's outcome; pos_err_m: |true - est| position (m); nmse_lin: Tr C_e / MSE_max;\n\
         # nees_pos: the prediction's position NEES; since_turn: slots since the E-UAV's latest turn.\n\
         n,qb_x,qb_y,qb_z,vb_x,vb_y,vb_z,z_range_m,z_range_rate_mps,z_azimuth,z_sin_elev,\
         true_x,true_y,true_z,true_vx,true_vy,true_vz,est_x,est_y,est_z,est_vx,est_vy,est_vz,\
         var_x,var_y,var_z,var_vx,var_vy,var_vz,nis,snr,update,pos_err_m,nmse_lin,nees_pos,since_turn\n",
    );
    for s in &run.slots {
        let _ = write!(out, "{}", s.n);
        for v in s.own.q.iter().chain(s.own.v.iter()) {
            let _ = write!(out, ",{v:.6}");
        }
        match &s.z {
            Some(z) => z.iter().for_each(|v| {
                let _ = write!(out, ",{v:.9}");
            }),
            None => out.push_str(",,,,"),
        }
        for v in s.truth.iter().chain(s.estimate.iter()) {
            let _ = write!(out, ",{v:.6}");
        }
        for i in 0..6 {
            let _ = write!(out, ",{:.6e}", s.covariance[(i, i)]);
        }
        let _ = write!(
            out,
            ",{:.4},{:.4e},{},{:.6},{:.6e},",
            s.nis,
            s.snr,
            kind_name(&s.outcome),
            s.position_error(),
            s.covariance.trace() / run.mse_max
        );
        if let Some(v) = s.nees_pos {
            let _ = write!(out, "{v:.4}");
        }
        out.push(',');
        if let Some(k) = s.since_turn {
            let _ = write!(out, "{k}");
        }
        out.push('\n');
    }
    out
}

fn figures(run: &TrackRun, sc: &Scenario, out: &std::path::Path, chase: f64) -> Result<()> {
    let xy = |f: &dyn Fn(&crate::sim::track::SlotRecord) -> (f64, f64)| {
        run.slots.iter().map(f).collect::<Vec<_>>()
    };
    let users = sc.users()[..sc.params().users]
        .iter()
        .map(|u| (u.x, u.y))
        .collect();
    let mut top = Figure::new(
        format!(
            "E-UAV track and I-UAV flight, {} scenario, lambda = {chase}",
            sc.name
        ),
        "x (m)",
        "y (m)",
    )
    .with(Series::new(
        "E-UAV truth",
        xy(&|s| (s.truth[0], s.truth[1])),
        Style::Line,
    ))
    .with(Series::new(
        "E-UAV estimate",
        xy(&|s| (s.estimate[0], s.estimate[1])),
        Style::Dashed,
    ))
    .with(Series::new(
        "I-UAV",
        xy(&|s| (s.own.q.x, s.own.q.y)),
        Style::Line,
    ))
    .with(Series::new("GUs", users, Style::Points));
    top.x_range = Some((sc.params().q_min.x, sc.params().q_max.x));
    top.y_range = Some((sc.params().q_min.y, sc.params().q_max.y));
    top.save(&out.join("track_xy"))?;
    Figure::new(
        format!("Tracking, {} scenario, lambda = {chase}", sc.name),
        "slot n",
        "log10",
    )
    .with(Series::new(
        "NMSE log10(Tr C_e / MSE_max)",
        xy(&|s| (s.n as f64, (s.covariance.trace() / run.mse_max).log10())),
        Style::Line,
    ))
    .with(Series::new(
        "error log10(|alpha - alpha_hat|^2 / MSE_max)",
        xy(&|s| {
            (
                s.n as f64,
                ((s.truth - s.estimate).norm_squared() / run.mse_max).log10(),
            )
        }),
        Style::Dashed,
    ))
    .save(&out.join("track_nmse"))?;
    Ok(())
}

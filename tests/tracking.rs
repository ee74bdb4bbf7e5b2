//! Cross-checks of the core's EKF: filter consistency by Monte Carlo, f32 vs f64 on the paper
//! track, and the closed-loop tracking accuracy of `isnc track`.

use isnc_core::array::steering;
use isnc_core::mission::Mission;
use isnc_core::params::Params;
use isnc_core::sensing::{self, AzimuthModel};
use isnc_core::state::{position, OwnState};
use isnc_core::tracking::{Tracker, TrackerConfig};
use isnc_host::scenario::Scenario;
use isnc_host::sim::schemes::ISNC;
use isnc_host::sim::track::{TrackOptions, TrackRun};
use nalgebra::{Complex, Matrix6, Vector3, Vector6};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Two-sided 95 % interval of chi2(k) / m by the Wilson-Hilferty approximation.
fn chi2_interval_mean(k: f64, m: f64) -> (f64, f64) {
    let q = |z: f64| k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3) / m;
    (q(-1.959964), q(1.959964))
}

/// NEES over >= 200 Monte Carlo runs of a straight-line E-UAV with matched process and
/// measurement noise: the run-averaged NEES at each slot lies in the 95 % chi-square interval for
/// >= 90 % of the slots, and its grand mean is within the interval of 6 d.o.f.
#[test]
fn ekf_is_consistent_on_a_straight_line() {
    let runs = 200;
    let steps = 40;
    // The paper preset's sensing budget, the default iterated update (3 Gauss-Newton steps).
    //
    // The regime is chosen where a (iterated) EKF can be consistent: at this SNR the range sd is
    // ~1e-4 m, and with a prior lateral sd above ~0.1 m the range's curvature (sd^2 / 2r) exceeds
    // it. Measured with this test: the plain EKF (1 iteration) with Q = 0.01 I, or a 1 m prior,
    // gives run-averaged NEES of 10-270 (overconfident); 3 iterations bring Q = 0.01 I to 30/40
    // slots inside; at SNR ~35 with a 2 m prior the NEES peaks at ~28 even iterated (the
    // posterior is a thin arc the Gaussian cannot hold).
    let params = Params::<f64>::table_i();
    let mut cfg = TrackerConfig::<f64>::paper();
    cfg.process_noise = Vector6::repeat(0.001);
    cfg.gate = None;
    let q_sd = cfg.process_noise.map(f64::sqrt);
    let own = OwnState {
        q: Vector3::new(250.0, 250.0, 90.0),
        v: Vector3::zeros(),
    };
    let p0: Matrix6<f64> =
        Matrix6::from_diagonal(&Vector6::new(0.04, 0.04, 0.04, 0.0025, 0.0025, 0.0025));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let n = |rng: &mut rand_chacha::ChaCha8Rng| -> f64 { StandardNormal.sample(rng) };
    let mut nees_sum = vec![0.0; steps];
    for _ in 0..runs {
        let mut truth = Vector6::new(150.0, 180.0, 50.0, 3.0, 1.0, 0.0);
        let mut x0 = truth;
        for i in 0..6 {
            x0[i] += p0[(i, i)].sqrt() * n(&mut rng);
        }
        let mut t = Tracker::new(cfg, 1.0, x0, p0).unwrap();
        for nees in nees_sum.iter_mut() {
            for i in 0..3 {
                truth[i] += truth[i + 3];
            }
            for i in 0..6 {
                truth[i] += q_sd[i] * n(&mut rng);
            }
            t.predict();
            let w = steering(&(position(t.predicted()) - own.q)).unwrap() * Complex::new(0.25, 0.0);
            // Matched: the noise the filter assumes (at the predicted geometry, planned beam).
            let snr = sensing::mf_snr(&params, &own.q, &position(t.predicted()), &w).unwrap();
            let var = sensing::unit_snr_variances(&params, AzimuthModel::Full, t.predicted(), &own)
                .unwrap()
                / snr;
            let mut z = sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
            for i in 0..4 {
                z[i] += var[i].sqrt() * n(&mut rng);
            }
            t.update(&params, Some(&z), &own, &w).unwrap();
            let e = truth - t.estimate();
            *nees += e.dot(&(t.covariance().cholesky().unwrap().solve(&e))) / runs as f64;
        }
    }
    let (lo, hi) = chi2_interval_mean(6.0 * runs as f64, runs as f64);
    let inside = nees_sum.iter().filter(|x| **x >= lo && **x <= hi).count();
    let mean = nees_sum.iter().sum::<f64>() / steps as f64;
    assert!(
        inside as f64 >= 0.9 * steps as f64,
        "only {inside}/{steps} slots in [{lo:.2}, {hi:.2}]: {nees_sum:.2?}"
    );
    assert!(
        (lo..=hi).contains(&mean),
        "grand mean NEES {mean:.3} outside [{lo:.2}, {hi:.2}]"
    );
}

/// `isnc track --chase 0.5` on a scenario (seed from the scenario, L = 5), in precision `T`.
fn paper_run<T: isnc_core::Real>(sc: &Scenario) -> TrackRun {
    TrackRun::run::<T>(
        sc,
        TrackOptions {
            mission: Mission {
                chase: 0.5,
                look_ahead: 5,
                ..*sc.mission()
            },
            seed: sc.seed,
        },
    )
    .unwrap()
}

/// The same EKF in f32 and f64 on identical inputs (the recorded 187-slot paper run) agrees
/// within 1e-3 relative in every slot.
#[test]
fn f32_and_f64_agree_on_the_paper_track() {
    let sc = Scenario::preset("paper").unwrap();
    let run = paper_run::<f64>(&sc);
    let e64 = run.replay::<f64>(&sc).unwrap();
    let e32 = run.replay::<f32>(&sc).unwrap();
    assert_eq!(e64.len(), 187);
    let mut worst: f64 = 0.0;
    for (a, b) in e64.iter().zip(&e32) {
        let b = b.map(|x| x as f64);
        worst = worst.max((a - b).norm() / a.norm());
    }
    // The replay in f64 reproduces the run exactly.
    assert_eq!(e64.last(), Some(&run.slots.last().unwrap().estimate));
    assert!(worst <= 1e-3, "worst relative f32/f64 difference {worst:e}");
}

/// `isnc track --chase 0.5` on the paper scenario: mean position error (slots 20..N) below 1 m.
#[test]
fn paper_track_at_lambda_half_is_sub_metre() {
    let sc = Scenario::preset("paper").unwrap();
    let run = paper_run::<f64>(&sc);
    let s = run.summary();
    assert!(s.mean_pos_err_m < 1.0, "{s:?}");
    assert_eq!(s.errors, 0);
    // In f32, as on the flight computer, too.
    let run = paper_run::<f32>(&sc);
    assert!(run.summary().mean_pos_err_m < 1.0);
}

/// Posterior NEES e^T C\[n\]^{-1} e (6 d.o.f.) of `isnc track --chase 0.5` (L = 5) on the paper
/// scenario over `seeds`, averaged separately over straight slots (slot >= 20, no velocity
/// change of the truth within the last 3 slots) and turn slots (the slot whose truth velocity
/// changed by > 0.5 m/s and the 2 after it). Returns (straight, turn, turn slot alone).
fn paper_nees(sc: &Scenario, seeds: std::ops::Range<u64>) -> (f64, f64, f64) {
    let (mut s, mut ns, mut t, mut nt, mut t0, mut nt0) = (0.0, 0, 0.0, 0, 0.0, 0);
    for seed in seeds {
        let run = TrackRun::run::<f64>(
            sc,
            TrackOptions {
                mission: Mission {
                    chase: 0.5,
                    look_ahead: 5,
                    ..*sc.mission()
                },
                seed,
            },
        )
        .unwrap();
        let v = |k: usize| run.slots[k].truth.fixed_rows::<3>(3).into_owned();
        let mut since_turn = usize::MAX;
        for (k, slot) in run.slots.iter().enumerate() {
            if k > 0 && (v(k) - v(k - 1)).norm() > 0.5 {
                since_turn = 0;
            } else {
                since_turn = since_turn.saturating_add(1);
            }
            let e = slot.truth - slot.estimate;
            let Some(c) = slot.covariance.cholesky() else {
                continue;
            };
            let nees = e.dot(&c.solve(&e));
            if since_turn <= 2 {
                t += nees;
                nt += 1;
                if since_turn == 0 {
                    t0 += nees;
                    nt0 += 1;
                }
            } else if slot.n >= 20 {
                s += nees;
                ns += 1;
            }
        }
    }
    (s / ns as f64, t / nt as f64, t0 / nt0 as f64)
}

/// Posterior NEES (6 d.o.f.) on the `ideal-sic` track (8 seeds; straight / turn + 2 slots /
/// turn slot) of the preset's constant-velocity model and of the matched IMM
/// ([`TrackerConfig::paper_imm`], the same gate and test ratio). With the shipped Q_alpha =
/// diag(0.1 I, I) and no test ratio the constant-velocity model gave 1.75 / 8.11 / 19.07, 3x
/// overconfident at the turn slot; with the fitted Q_alpha (`isnc fit-tracker`) and the test
/// ratio widening the posterior after a surprising echo: 1.65 / 3.60 / 7.15, the IMM 1.84 /
/// 1.57 / 1.10 (1.84 / 2.03 / 2.27 without the test ratio; both wider than needed on the
/// straights at this high SNR, where the second-order term over the prior's spread counts
/// curvature the iterated update removes).
#[test]
fn imm_nees_on_straights_and_at_turns() {
    // Measured on the high-SNR preset (-99 dBm), where the NEES figures above were taken.
    let cv = Scenario::preset("ideal-sic").unwrap();
    let mut imm = cv.clone();
    let widening = cv.config.tracker().nis_widening;
    imm.config = imm
        .config
        .with_tracker(isnc_core::tracking::TrackerConfig {
            nis_widening: widening,
            ..isnc_core::tracking::TrackerConfig::paper_imm()
        })
        .unwrap();
    let (cv_s, cv_t, cv_t0) = paper_nees(&cv, 1..9);
    let (imm_s, imm_t, imm_t0) = paper_nees(&imm, 1..9);
    eprintln!(
        "NEES straight / turn (+2 slots) / turn slot: cv {cv_s:.2} / {cv_t:.2} / {cv_t0:.2}, \
         imm {imm_s:.2} / {imm_t:.2} / {imm_t0:.2}"
    );
    assert!(cv_s < 5.0 && cv_t0 < 12.0, "cv {cv_s} {cv_t0}");
    assert!((1.0..=6.5).contains(&imm_s), "imm straight {imm_s}");
    assert!(
        imm_t < 7.5 && imm_t <= cv_t,
        "turns: imm {imm_t} vs cv {cv_t}"
    );
    assert!(imm_t0 < 12.0, "turn slot: imm {imm_t0}");
}

/// A run that leaked: `paper`, ISNC, lambda = -0.95, L = 5, seed 2029. The I-UAV 250-300 m away,
/// echo SNR ~1, the E-UAV turning at slots 142 and 154: before the second-order term and the
/// dominating bound input, slots 153 and 155-158 leaked against the true wiretap channel (the
/// prediction's NEES 170-1300, the bound covering 92 % of the run's slots); with the
/// second-order term alone 1 slot leaked (coverage 0.92); with both none (coverage 0.989, and
/// 0.952 once the allocator's beams changed their rounding).
#[test]
fn the_far_chase_that_leaked_no_longer_leaks() {
    use isnc_host::sim::closed_loop::{run, Allocator, RunConfig};
    let sc = Scenario::preset("paper").unwrap();
    let cfg = RunConfig {
        scenario: "paper".into(),
        scheme: &ISNC,
        chase: -0.95,
        look_ahead: 5,
        omega: 0.0,
        allocator: Allocator::Core,
        seed: 2029,
        faults: Default::default(),
    };
    let slots = run(&sc, &cfg).unwrap();
    let leaks: usize = slots.iter().map(|s| s.leakage_violations).sum();
    let judged: Vec<bool> = slots.iter().filter_map(|s| s.bound_covered).collect();
    let covered = judged.iter().filter(|c| **c).count() as f64 / judged.len() as f64;
    assert_eq!(leaks, 0, "leakage violations against the true channel");
    // A consistent covariance: the bound covers the true error in all but a few slots after
    // the two turns, which the constant-velocity model does not predict (0.9995 is its design
    // coverage for a fresh error). Measured on the merged tree over seeds 2024..=2043 of this
    // chase: 0 violations in every run, coverage 0.952 (this seed, 9 of 187 slots) to 1 (14 of
    // the 20 runs), 0.92 before the fix; 0.989 for this seed before the allocator's beams
    // changed their rounding (the flight, hence the turns' geometry, moves with any decision).
    assert!(covered >= 0.94, "bound coverage {covered}");
}

/// The record `isnc fit-tracker` wrote (models/tracker-fit.toml).
fn fit_record() -> isnc_host::paper::fit::report::FitRecord {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/tracker-fit.toml");
    isnc_host::paper::fit::report::FitRecord::read(&path).unwrap()
}

/// The presets' motion models are what the fit wrote (the scenario files' `[tracker]` keys), and
/// the fit's flights are disjoint from every evaluation.
#[test]
fn the_presets_hold_the_fitted_motion_model() {
    let record = fit_record();
    let keys = &record.tracker;
    assert!(isnc_host::paper::fit::flights::disjoint_from_evaluation(
        record.flights
    ));
    for name in ["paper", "ideal-sic", "table-literal"] {
        let t = *Scenario::preset(name).unwrap().config.tracker();
        assert_eq!(t.model, keys.model, "{name}");
        assert_eq!(t.process_noise.as_slice(), &keys.process_noise, "{name}");
        assert!(keys.two_mode.modes().is_some());
    }
}

/// `isnc fit-tracker` again on a short flight set (its first 6 flights: one of each scheme and
/// lambda) from the same starts: the likelihood ranks the families as the record does (the IMM
/// far above the constant-velocity models) and the chosen family's values agree with the
/// record's within the stated tolerance. The security check that rejects the IMM needs the 48
/// flights' ~5 x 10^4 user-slots (2 violations there) and is not repeated here.
#[test]
fn the_fit_reproduces_on_a_short_flight_set() {
    use isnc_host::paper::fit::{self, flights, models::Family};
    let record = fit_record();
    let sc = Scenario::preset(&record.scenario).unwrap();
    let flights: Vec<_> = (0..6).map(|i| flights::fly(&sc, i).unwrap()).collect();
    let mut fits = Vec::new();
    for family in [Family::Cv, Family::CvAxes, Family::Imm] {
        let parent = fits
            .iter()
            .find(|f: &&fit::CandidateFit| Some(f.family) == family.parent())
            .map(|f| f.values.clone());
        let start = family.start(parent.as_deref());
        fits.push(
            fit::fit_family(
                family,
                sc.config.tracker(),
                &flights,
                &start,
                &mut |_, _| {},
            )
            .unwrap(),
        );
    }
    let bic = |name: &str| fits.iter().find(|f| f.family.name() == name).unwrap().bic();
    let recorded = |name: &str| record.candidates.iter().find(|c| c.name == name).unwrap();
    for (a, b) in [("imm", "cv-axes"), ("cv-axes", "cv")] {
        assert_eq!(
            bic(a) < bic(b),
            recorded(a).bic < recorded(b).bic,
            "BIC order of {a} and {b}"
        );
    }
    let chosen = fits
        .iter()
        .find(|f| f.family.name() == record.chosen)
        .unwrap();
    for (p, v) in chosen.family.parameters().iter().zip(&chosen.values) {
        let r = recorded(&record.chosen).values[p.name];
        eprintln!("{}: short fit {v}, record {r}", p.name);
        // Tolerance: a factor 1.5 on the horizontal variances, which the 6 flights' 1122 echoes
        // resolve (measured: 0.269 / 0.685 against the record's 0.260 / 0.757); the vertical
        // ones (no vertical motion: their likelihood is flat below ~1e-2) only need to stay
        // small.
        if p.name.ends_with("_z") {
            assert!(*v < 0.05 && r < 0.05, "{}: {v} vs {r}", p.name);
        } else {
            assert!((v / r).ln().abs() < 1.5f64.ln(), "{}: {v} vs {r}", p.name);
        }
    }
}

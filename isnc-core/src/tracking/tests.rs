//! Unit tests of the tracker.
use super::*;
use crate::array::steering;
use nalgebra::{Complex, Vector3};

fn setup() -> (Params<f64>, Tracker<f64>, OwnState<f64>) {
    let params = Params::<f64>::table_i();
    let x0 = Vector6::new(100.0, 120.0, 50.0, 5.0, 0.0, 0.0);
    let p0 = Matrix6::from_diagonal(&Vector6::new(25.0, 25.0, 25.0, 1.0, 1.0, 1.0));
    let t = Tracker::new(TrackerConfig::paper(), 1.0, x0, p0).unwrap();
    let own = OwnState {
        q: Vector3::new(150.0, 150.0, 75.0),
        v: Vector3::zeros(),
    };
    (params, t, own)
}

fn beam_at(t: &Tracker<f64>, own: &OwnState<f64>) -> Steering<f64> {
    steering(&(position(t.predicted()) - own.q)).unwrap() * Complex::new(0.25, 0.0)
}

#[test]
fn predict_follows_the_constant_velocity_model() {
    let (_, mut t, _) = setup();
    t.predict();
    assert!((t.predicted()[0] - 105.0).abs() < 1e-12);
    // C[n|n-1] = F C F^T + Q: var_x = 25 + 1 + 0.1, cov(x, vx) = 1
    assert!((t.predicted_covariance()[(0, 0)] - 26.1).abs() < 1e-12);
    assert!((t.predicted_covariance()[(0, 3)] - 1.0).abs() < 1e-12);
    assert!((t.predict_ahead(2)[0] - 115.0).abs() < 1e-12);
}

#[test]
fn missed_and_silent_echoes_are_predict_only() {
    let (params, mut t, own) = setup();
    t.predict();
    let r = t.update(&params, None, &own, &beam_at(&t, &own)).unwrap();
    assert_eq!(r.kind, UpdateKind::Missed);
    assert_eq!(t.estimate(), t.predicted());
    t.predict();
    let z = crate::sensing::measure(AzimuthModel::Full, t.predicted(), &own).unwrap();
    let r = t
        .update(&params, Some(&z), &own, &Steering::zeros())
        .unwrap();
    assert_eq!(r.kind, UpdateKind::NoSignal);
    assert_eq!(t.covariance(), t.predicted_covariance());
}

#[test]
fn a_good_echo_shrinks_the_covariance() {
    let (params, t, own) = setup();
    // The plain EKF: the information form linearises at the prediction, as it does.
    let mut cfg = *t.config();
    cfg.iterations = 1;
    let mut t = Tracker::new(cfg, 1.0, *t.estimate(), *t.covariance()).unwrap();
    t.predict();
    let truth = t.predicted() + Vector6::new(1.0, -1.0, 0.5, 0.0, 0.0, 0.0);
    let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
    let r = t
        .update(&params, Some(&z), &own, &beam_at(&t, &own))
        .unwrap();
    assert_eq!(r.kind, UpdateKind::Accepted);
    assert!(t.covariance().trace() < 0.5 * t.predicted_covariance().trace());
    assert!((position(t.estimate()) - position(&truth)).norm() < 0.1);
    // The information form (eq. CovPosteriorMSEInverse) is the first-order posterior; the
    // tracker's noise carries the second-order term too, so its posterior is at least as wide
    // (C_tracker - C_info positive semidefinite) and, with the term's noise, the same.
    let info = t.information(&params, &own).unwrap();
    let gain =
        crate::array::beam_gain(&(position(t.predicted()) - own.q), &beam_at(&t, &own)).unwrap();
    let c = info.covariance(gain).unwrap();
    let wider = (t.covariance() - c).symmetric_eigenvalues().min();
    assert!(
        wider >= -1e-9 * c.abs().max(),
        "first-order posterior wider by {wider}"
    );
    let z2 = crate::sensing::second_order_variances(
        AzimuthModel::Full,
        t.predicted(),
        &own,
        t.predicted_covariance(),
    )
    .unwrap();
    assert!(z2[0] > 0.0);
}

/// The echo of `truth` seen from `own` with the beam `w_e`, drawn as the world draws it (the
/// noise model at the true geometry; `normal` gives standard normal draws).
fn noisy_echo(
    params: &Params<f64>,
    truth: &Vector6<f64>,
    own: &OwnState<f64>,
    w_e: &Steering<f64>,
    mut normal: impl FnMut() -> f64,
) -> Measurement<f64> {
    let snr = crate::sensing::mf_snr(params, &own.q, &position(truth), w_e).unwrap();
    let var =
        crate::sensing::unit_snr_variances(params, AzimuthModel::Full, truth, own).unwrap() / snr;
    let mut z = crate::sensing::measure(AzimuthModel::Full, truth, own).unwrap();
    for i in 0..4 {
        z[i] += var[i].sqrt() * normal();
    }
    z[2] = crate::sensing::wrap_angle(z[2]);
    z
}

/// A straight pass of the E-UAV 200-300 m away at the `paper` preset's echo floor (-85 dBm):
/// SNR ~1-5, the range precise to ~0.1 m, the angles to ~0.3 rad. Returns the mean NEES of the
/// prediction's transverse position error (2 degrees of freedom: the plane normal to the
/// predicted line of sight, where the channel error lives) over `runs` seeds, slots 30..120.
fn far_pass_transverse_nees(runs: u64, v_own: Vector3<f64>) -> f64 {
    use rand::{Rng, SeedableRng};
    // Box-Muller (the core's tests have no rand_distr).
    let normal = |rng: &mut rand_chacha::ChaCha8Rng| {
        let u: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
        (-2.0 * u.ln()).sqrt() * (core::f64::consts::TAU * rng.gen::<f64>()).cos()
    };
    let mut params = Params::<f64>::table_i();
    params.noise_echo = 10f64.powf((-85.0 - 30.0) / 10.0);
    let (mut sum, mut count) = (0.0, 0usize);
    for seed in 0..runs {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut truth = Vector6::new(300.0, 100.0, 50.0, -6.0, 5.0, 0.0);
        let sd = Vector6::new(5.0, 5.0, 5.0, 1.0, 1.0, 1.0);
        let x0 = truth + sd.map(|s| s * normal(&mut rng));
        let p0 = Matrix6::from_diagonal(&sd.map(|s| s * s));
        let mut t = Tracker::new(TrackerConfig::paper(), 1.0, x0, p0).unwrap();
        // The I-UAV flies away from the E-UAV (lambda < 0): 200 m growing to ~300 m.
        let mut own = OwnState {
            q: Vector3::new(250.0, 300.0, 80.0),
            v: v_own,
        };
        for n in 0..120 {
            truth = model::transition(1.0) * truth;
            own.q += own.v;
            t.predict();
            if n >= 30 {
                let e = position(&truth) - position(t.predicted());
                let u = (position(t.predicted()) - own.q).normalize();
                let t1 = Vector3::new(-u.y, u.x, 0.0).normalize();
                let b = nalgebra::Matrix3x2::from_columns(&[t1, u.cross(&t1)]);
                let c = b.transpose() * t.predicted_covariance().fixed_view::<3, 3>(0, 0) * b;
                let et = b.transpose() * e;
                sum += et.dot(&c.cholesky().unwrap().solve(&et));
                count += 1;
            }
            let w_e = beam_at(&t, &own) * Complex::new(4.0, 0.0);
            let z = noisy_echo(&params, &truth, &own, &w_e, || normal(&mut rng));
            t.update(&params, Some(&z), &own, &w_e).unwrap();
        }
    }
    sum / count as f64
}

#[test]
fn far_low_snr_pass_keeps_the_transverse_covariance_consistent() {
    // The I-UAV at 15 m/s across or along the line of sight. Without the second-order term the
    // mean transverse NEES was 27.3 / 27.6 (the filter took the range sphere for its tangent
    // plane and the range rate's coupling for exact); with it 1.54 / 1.78, 2 expected. The
    // slots of a run are correlated, so the bounds leave room for the sampling error of 40
    // seeds, not for a factor of 10.
    for v_own in [Vector3::new(0.0, 15.0, 0.0), Vector3::new(15.0, 0.0, 0.0)] {
        let nees = far_pass_transverse_nees(40, v_own);
        assert!(
            nees < 3.0,
            "mean transverse NEES {nees} (2 expected), own velocity {v_own}"
        );
        assert!(
            nees > 0.5,
            "mean transverse NEES {nees}: the covariance is far too wide"
        );
    }
}

#[test]
fn gate_rejects_an_outlier_and_readmits_a_manoeuvre() {
    let (params, mut t, own) = setup();
    // Converge first.
    let mut truth = *t.estimate();
    for _ in 0..5 {
        t.predict();
        truth = t.predicted() + Vector6::new(0.3, 0.0, 0.0, 0.0, 0.0, 0.0);
        let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
        t.update(&params, Some(&z), &own, &beam_at(&t, &own))
            .unwrap();
    }
    // The target jumps 40 m: rejected, then re-admitted within max_rejections + 1 slots.
    let mut kinds = [UpdateKind::Missed; 5];
    for k in kinds.iter_mut() {
        t.predict();
        let jumped = truth + Vector6::new(40.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let z = crate::sensing::measure(AzimuthModel::Full, &jumped, &own).unwrap();
        *k = t
            .update(&params, Some(&z), &own, &beam_at(&t, &own))
            .unwrap()
            .kind;
        truth[0] += truth[3];
    }
    assert_eq!(kinds[0], UpdateKind::Rejected);
    assert!(
        kinds
            .iter()
            .any(|k| matches!(k, UpdateKind::Accepted | UpdateKind::Readmitted)),
        "{kinds:?}"
    );
    assert!((t.estimate()[0] - (truth[0] - truth[3] + 40.0)).abs() < 5.0);
}

#[test]
fn a_lost_track_restarts_from_a_confident_echo() {
    let (params, _, own) = setup();
    let truth = Vector6::new(100.0, 120.0, 50.0, 5.0, 0.0, 0.0);
    // An estimate 200 m off with a huge covariance: lost.
    let p0 = Matrix6::from_diagonal(&Vector6::new(1e4, 1e4, 1e4, 10.0, 10.0, 10.0));
    let mut t = Tracker::new(
        TrackerConfig::paper(),
        1.0,
        truth + Vector6::new(200.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        p0,
    )
    .unwrap();
    t.predict();
    let moved = Vector6::new(105.0, 120.0, 50.0, 5.0, 0.0, 0.0); // the truth one slot on
    let z = crate::sensing::measure(AzimuthModel::Full, &moved, &own).unwrap();
    // The beam points at the truth (e.g. a search pattern found it): confident echo.
    let w = steering(&(position(&moved) - own.q)).unwrap() * Complex::new(0.25, 0.0);
    let r = t.update(&params, Some(&z), &own, &w).unwrap();
    assert_eq!(r.kind, UpdateKind::Reinitialized);
    assert!((position(t.estimate()) - position(&moved)).norm() < 1e-6);
    // Angular precision sets the position variance: r^2 (c_theta + c_phi) / SNR ~ 5 m^2 here.
    assert!(t.covariance()[(0, 0)] < 10.0 && t.covariance()[(3, 3)] == REINIT_VELOCITY_VAR);
    // A weak echo (beam pointing away) does not restart a lost track.
    let mut t2 = Tracker::new(TrackerConfig::paper(), 1.0, truth, p0 * 10.0).unwrap();
    t2.predict();
    let away = steering(&Vector3::new(-1.0, -1.0, 0.0)).unwrap() * Complex::new(1e-6, 0.0);
    let r = t2.update(&params, Some(&z), &own, &away).unwrap();
    assert_ne!(r.kind, UpdateKind::Reinitialized);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let (params, mut t, own) = setup();
    let mut bad = Matrix6::identity();
    bad[(0, 0)] = -1.0;
    assert!(matches!(
        Tracker::new(TrackerConfig::paper(), 1.0, Vector6::zeros(), bad),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Tracker::new(
            TrackerConfig::paper(),
            1.0,
            Vector6::repeat(f64::NAN),
            Matrix6::identity()
        ),
        Err(Error::NonFinite { .. })
    ));
    let mut cfg = TrackerConfig::paper();
    cfg.inflation = 0.5;
    assert!(matches!(
        Tracker::new(cfg, 1.0, Vector6::zeros(), Matrix6::identity()),
        Err(Error::InvalidParameter {
            field: "inflation",
            ..
        })
    ));
    t.predict();
    let z = Vector4::new(f64::NAN, 0.0, 0.0, 0.0);
    assert!(matches!(
        t.update(&params, Some(&z), &own, &beam_at(&t, &own)),
        Err(Error::NonFinite { .. })
    ));
    // After an error the tracker holds the prediction.
    assert_eq!(t.estimate(), t.predicted());
}

#[test]
fn e_uav_straight_below_is_tracked_without_azimuth() {
    let (params, _, _) = setup();
    let x0 = Vector6::new(150.0, 150.0, 50.0, 0.0, 0.0, 0.0);
    let p0 = Matrix6::from_diagonal(&Vector6::new(1.0, 1.0, 1.0, 0.1, 0.1, 0.1));
    let mut t = Tracker::new(TrackerConfig::paper(), 1.0, x0, p0).unwrap();
    let own = OwnState {
        q: Vector3::new(150.0, 150.0, 90.0),
        v: Vector3::zeros(),
    };
    t.predict();
    let z = crate::sensing::measure(AzimuthModel::Full, &x0, &own).unwrap();
    let r = t
        .update(&params, Some(&z), &own, &beam_at(&t, &own))
        .unwrap();
    assert_eq!(r.kind, UpdateKind::Accepted);
    assert!(t.covariance().iter().all(|x| x.is_finite()));
    assert!(t.covariance()[(2, 2)] < 0.01, "range pins z");
}

#[test]
fn f32_tracker_runs_the_same_update() {
    let (params, mut t, own) = setup();
    let mut t32 = Tracker::new(
        TrackerConfig::<f64>::paper().cast::<f32>(),
        1.0,
        t.estimate().map(|x| x as f32),
        t.covariance().map(|x| x as f32),
    )
    .unwrap();
    let p32 = params.cast::<f32>();
    let own32 = OwnState {
        q: own.q.map(|x| x as f32),
        v: own.v.map(|x| x as f32),
    };
    for k in 0..20 {
        t.predict();
        t32.predict();
        let truth = t.predicted() + Vector6::new(0.2 * (k as f64).sin(), 0.1, 0.0, 0.0, 0.0, 0.0);
        let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
        let w = beam_at(&t, &own);
        t.update(&params, Some(&z), &own, &w).unwrap();
        let w32 = w.map(|c| Complex::new(c.re as f32, c.im as f32));
        t32.update(&p32, Some(&z.map(|x| x as f32)), &own32, &w32)
            .unwrap();
    }
    let diff = (t.estimate() - t32.estimate().map(|x| x as f64)).norm() / t.estimate().norm();
    assert!(diff < 1e-5, "f32 vs f64 relative difference {diff}");
}

/// The IMM on a target that flies straight and then jumps 5 m/s sideways: the jump mode's
/// probability is small on the straight and dominates right after the jump, the estimate follows,
/// and f32 runs the same arithmetic (relative difference below 1e-4).
/// The IMM and GPB1 (the same two-mode model in one filter) detect a velocity jump, in f64 and
/// f32.
#[test]
fn two_mode_filters_detect_a_velocity_jump_in_f64_and_f32() {
    let mut imm = TrackerConfig::<f64>::paper_imm();
    imm.gate = None;
    let mut gpb1 = imm;
    if let TrackerModel::Imm(c) = imm.model {
        gpb1.model = TrackerModel::Gpb1(c);
    }
    velocity_jump_is_detected(imm);
    velocity_jump_is_detected(gpb1);
}

fn velocity_jump_is_detected(cfg: TrackerConfig<f64>) {
    let params = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(150.0, 150.0, 90.0),
        v: Vector3::zeros(),
    };
    let x0 = Vector6::new(100.0, 120.0, 50.0, 3.0, 1.0, 0.0);
    let p0 = Matrix6::from_diagonal(&Vector6::new(0.04, 0.04, 0.04, 0.01, 0.01, 0.01));
    // Without the gate (`cfg`): at this SNR the combined prediction's NIS for the jump exceeds
    // it (a rejection inflates the covariance and the jump is re-admitted, `gate_rejects_...`).
    let mut t = Tracker::new(cfg, 1.0, x0, p0).unwrap();
    let mut t32 = Tracker::new(
        cfg.cast::<f32>(),
        1.0,
        x0.map(|x| x as f32),
        p0.map(|x| x as f32),
    )
    .unwrap();
    let p32 = params.cast::<f32>();
    let own32 = OwnState {
        q: own.q.map(|x| x as f32),
        v: own.v.map(|x| x as f32),
    };
    let mut truth = x0;
    let mut mu_straight: f64 = 0.0;
    for k in 0..20 {
        if k == 12 {
            // The jump halfway through slot 12: the truth ends the slot 2.5 m and 5 m/s off.
            truth[1] += 2.5;
            truth[4] += 5.0;
        }
        for i in 0..3 {
            truth[i] += truth[i + 3];
        }
        t.predict();
        t32.predict();
        let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
        let w = beam_at(&t, &own);
        t.update(&params, Some(&z), &own, &w).unwrap();
        let w32 = w.map(|c| Complex::new(c.re as f32, c.im as f32));
        t32.update(&p32, Some(&z.map(|x| x as f32)), &own32, &w32)
            .unwrap();
        if (5..12).contains(&k) {
            mu_straight = mu_straight.max(t.mode_probabilities()[1]);
        }
        if k == 12 {
            assert!(
                t.mode_probabilities()[1] > 0.5,
                "{:?}: {:?}",
                cfg.model,
                t.mode_probabilities()
            );
        }
    }
    assert!(
        mu_straight < 0.05,
        "jump mode on the straight: {mu_straight}"
    );
    assert!(
        (t.estimate() - truth).norm() < 0.5,
        "{:?}",
        t.estimate() - truth
    );
    let diff = (t.estimate() - t32.estimate().map(|x| x as f64)).norm() / t.estimate().norm();
    assert!(diff < 1e-4, "f32 vs f64 relative difference {diff}");
}

/// A straight-line E-UAV with white process noise `q` (the constant-velocity model's own,
/// diag(q_pos I, q_vel I)) seen from a static I-UAV, `runs` seeded runs of `steps` echoes drawn
/// at the truth with the beam on it (the same draws for every `cfg`), replayed through a tracker
/// with `cfg`. Returns the sum of the echoes' predictive log-densities and the sum of the
/// posterior estimates over every slot.
fn noisy_line_replay(
    q: &Vector6<f64>,
    cfg: TrackerConfig<f64>,
    runs: u64,
    steps: usize,
) -> (f64, Vector6<f64>) {
    use rand::{Rng, SeedableRng};
    let normal = |rng: &mut rand_chacha::ChaCha8Rng| {
        let u: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
        (-2.0 * u.ln()).sqrt() * (core::f64::consts::TAU * rng.gen::<f64>()).cos()
    };
    let params = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(250.0, 250.0, 90.0),
        v: Vector3::zeros(),
    };
    let x0 = Vector6::new(150.0, 180.0, 50.0, 3.0, 1.0, 0.0);
    let p0 = Matrix6::from_diagonal(&Vector6::new(0.04, 0.04, 0.04, 0.01, 0.01, 0.01));
    let f = model::transition(1.0);
    let (mut ll, mut estimates) = (0.0, Vector6::zeros());
    for seed in 0..runs {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + seed);
        let mut truth = x0 + p0.diagonal().map(|v: f64| v.sqrt() * normal(&mut rng));
        let mut t = Tracker::new(cfg, 1.0, x0, p0).unwrap();
        for _ in 0..steps {
            truth = f * truth + q.map(|v: f64| v.sqrt() * normal(&mut rng));
            let w = steering(&(position(&truth) - own.q)).unwrap() * Complex::new(0.25, 0.0);
            let z = noisy_echo(&params, &truth, &own, &w, || normal(&mut rng));
            t.predict();
            ll += t.log_likelihood(&params, &z, &own, &w).unwrap().unwrap();
            t.update(&params, Some(&z), &own, &w).unwrap();
            estimates += t.estimate();
        }
    }
    (ll, estimates)
}

#[test]
fn the_log_likelihood_peaks_at_the_true_process_noise() {
    // What `isnc fit-tracker` relies on: replayed through the filter, the echoes are most
    // likely under the process noise that drew them (by many units of ln L against a factor 10
    // either way).
    let q = Vector6::new(0.01, 0.01, 0.01, 0.04, 0.04, 0.04);
    let mut cfg = TrackerConfig::<f64>::paper();
    cfg.gate = None;
    let mut ll = [0.0; 3];
    for (l, s) in ll.iter_mut().zip([0.1, 1.0, 10.0]) {
        cfg.process_noise = q * s;
        *l = noisy_line_replay(&q, cfg, 20, 30).0;
    }
    assert!(
        ll[1] > ll[0] + 10.0 && ll[1] > ll[2] + 10.0,
        "ln L at Q / 10, Q, 10 Q: {ll:?}"
    );
}

#[test]
fn two_mode_filters_without_a_jump_are_the_constant_velocity_filter() {
    // With a null jump (J = 0, Q_1 = Q_0) the IMM's and GPB1's predictive mixtures have two
    // equal components: their log-likelihoods and estimates are the constant-velocity filter's
    // with Q_alpha = Q_0, whatever the mode probabilities.
    let q = Vector6::new(0.01, 0.01, 0.01, 0.04, 0.04, 0.04);
    let mut cv = TrackerConfig::<f64>::paper();
    cv.process_noise = q;
    let imm = ImmConfig {
        quiet_noise: q,
        jump_variance: Vector3::zeros(),
        switch_prob: 0.2,
        stay_prob: 0.6,
    };
    let (ll_cv, x_cv) = noisy_line_replay(&q, cv, 3, 20);
    for model in [TrackerModel::Imm(imm), TrackerModel::Gpb1(imm)] {
        let (ll, x) = noisy_line_replay(&q, TrackerConfig { model, ..cv }, 3, 20);
        assert!(
            (ll - ll_cv).abs() <= 1e-9 * ll_cv.abs(),
            "{model:?}: ln L {ll} vs {ll_cv}"
        );
        assert!(
            (x - x_cv).norm() <= 1e-9 * x_cv.norm(),
            "{model:?}: {x} vs {x_cv}"
        );
    }
}

#[test]
fn the_test_ratio_widens_the_posterior_of_a_surprising_echo() {
    let (params, mut t, own) = setup();
    for _ in 0..5 {
        t.predict();
        let z = crate::sensing::measure(AzimuthModel::Full, t.predicted(), &own).unwrap();
        t.update(&params, Some(&z), &own, &beam_at(&t, &own))
            .unwrap();
    }
    let mut wide = *t.config();
    wide.nis_widening = Some(CHI2_4DOF_095);
    // An echo whose NIS lies between the test's threshold and the gate: admitted by both with
    // the same weight (the same estimate), and the widened filter's posterior is the plain one
    // scaled by NIS / threshold.
    let mut found = false;
    for k in 1..200 {
        let make = |cfg| {
            let mut x = Tracker::new(cfg, 1.0, *t.estimate(), *t.covariance()).unwrap();
            x.predict();
            x
        };
        let (mut plain, mut widened) = (make(*t.config()), make(wide));
        let truth = plain.predicted() + Vector6::new(0.0, 0.02 * k as f64, 0.0, 0.0, 0.0, 0.0);
        let z = crate::sensing::measure(AzimuthModel::Full, &truth, &own).unwrap();
        let w = beam_at(&plain, &own);
        let r = plain.update(&params, Some(&z), &own, &w).unwrap();
        if r.nis < 1.5 * CHI2_4DOF_095 || r.nis > CHI2_4DOF_1E6 {
            continue;
        }
        let rw = widened.update(&params, Some(&z), &own, &w).unwrap();
        assert_eq!(
            (r.kind, rw.kind),
            (UpdateKind::Accepted, UpdateKind::Accepted)
        );
        assert_eq!(
            r.nis, rw.nis,
            "the reported NIS is the test's, before widening"
        );
        assert_eq!(plain.estimate(), widened.estimate());
        let ratio = (r.nis / CHI2_4DOF_095).min(4.0);
        let d = (widened.covariance() - plain.covariance() * ratio).norm();
        assert!(
            ratio > 1.4 && d <= 1e-12 * widened.covariance().norm(),
            "ratio {ratio}, {d}"
        );
        found = true;
        break;
    }
    assert!(
        found,
        "no offset gave a NIS between the threshold and the gate"
    );
}

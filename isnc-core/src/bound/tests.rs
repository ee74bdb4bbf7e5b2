//! Tests of the bound: the quantized network, its margin, the references and the features.

use super::*;

fn paper() -> Params<f64> {
    Params::table_i()
}

#[test]
fn the_margin_is_looked_up_by_distance_band() {
    let m = Margin {
        ln: [0.4, 0.3, 0.2, 0.1],
    };
    let at = |d: f64| m.ln_at(d);
    assert_eq!(
        [
            at(5.0),
            at(19.9),
            at(20.0),
            at(49.9),
            at(50.0),
            at(99.9),
            at(100.0),
            at(1e4)
        ],
        [0.4, 0.4, 0.3, 0.3, 0.2, 0.2, 0.1, 0.1].map(|x: f32| f64::from(x))
    );
    // error_bound_with adds it to the regressed ln ratio at the predicted distance.
    let p = paper();
    let (qb, qe, cov) = (
        Vector3::new(250.0, 250.0, 75.0),
        Vector3::new(250.0, 260.0, 75.0),
        Matrix3::identity(),
    );
    let mut net = weights::NET;
    let with = error_bound_with(&net, &p, &qe, &cov, &qb, BoundInput::Covariance).unwrap();
    net.margin = Margin::NONE;
    let without = error_bound_with(&net, &p, &qe, &cov, &qb, BoundInput::Covariance).unwrap();
    let expect = f64::from(weights::NET.margin.ln[0]).exp();
    assert!(
        (with / without / expect - 1.0).abs() < 1e-6,
        "{with} {without}"
    );
}

#[test]
fn the_paper_input_is_the_diagonal_without_margin() {
    // BoundInput::Paper feeds diag C and adds no margin: it equals the margin-free network fed
    // the diagonal matrix, whatever the off-diagonal entries, and differs from the default.
    let p = paper();
    let (qb, qe) = (
        Vector3::new(250.0, 250.0, 75.0),
        Vector3::new(180.0, 320.0, 55.0),
    );
    let c = Matrix3::new(4.0, -3.0, 0.5, -3.0, 4.0, 0.2, 0.5, 0.2, 1.0);
    let diag = Matrix3::from_diagonal(&c.diagonal());
    let mut bare = weights::NET;
    bare.margin = Margin::NONE;
    let paper_bound = error_bound(&p, &qe, &c, &qb, BoundInput::Paper).unwrap();
    let expect = error_bound_with(&bare, &p, &qe, &diag, &qb, BoundInput::Covariance).unwrap();
    assert_eq!(paper_bound, expect);
    let full = error_bound(&p, &qe, &c, &qb, BoundInput::Covariance).unwrap();
    assert!(
        (full / paper_bound - 1.0).abs() > 0.01,
        "{full} {paper_bound}"
    );
    // The paper's input still has to be a covariance.
    let bad = Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    assert!(error_bound(&p, &qe, &bad, &qb, BoundInput::Paper).is_err());
}

#[test]
fn requantize_rounds_and_saturates() {
    // m = 2^30 / 2^31 = 0.5
    let m = Requant {
        mult: 1 << 30,
        shift: 31,
    };
    assert_eq!(m.relu_requantize(-5), 0);
    assert_eq!(m.relu_requantize(0), 0);
    assert_eq!(m.relu_requantize(3), 2); // 1.5 rounds up
    assert_eq!(m.relu_requantize(4), 2);
    assert_eq!(m.relu_requantize(65_533), 32_767); // 32 766.5 -> 32 767
    assert_eq!(m.relu_requantize(65_531), 32_766); // 32 765.5 -> 32 766
    assert_eq!(m.relu_requantize(i32::MAX), 32_767);
    // m = 0.75 * 2^-4
    let m = Requant {
        mult: 3 << 29,
        shift: 35,
    };
    assert_eq!(m.relu_requantize(160), 8); // 160 * 0.046875 = 7.5
    assert_eq!(m.relu_requantize(159), 7); // 7.453

    // The largest multiplier and accumulator: the i64 product does not overflow.
    let m = Requant {
        mult: i32::MAX,
        shift: 62,
    };
    assert_eq!(m.relu_requantize(i32::MAX), 1); // (2^31 - 1)^2 / 2^62 = 0.99999...
}

/// The requantization as first written (i64 product, 64-bit shift and clamp): the reference of
/// the 32-bit form.
fn requantize_i64(m: Requant, acc: i32) -> i16 {
    if acc <= 0 {
        return 0;
    }
    let shift = u32::from(m.shift).clamp(1, 62);
    let p = i64::from(acc) * i64::from(m.mult) + (1i64 << (shift - 1));
    (p >> shift).clamp(0, i64::from(ACT_QMAX)) as i16
}

#[test]
fn requantize_in_32_bits_equals_the_i64_form() {
    // Every shift, multipliers across and beyond the export's [2^30, 2^31) (and <= 0), the
    // accumulators at the rounding and saturation edges of each (m, s) and a random spread.
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut checked = 0;
    for shift in 0..=64u8 {
        let drawn: [i32; 6] = core::array::from_fn(|_| (1 << 30) + (next() % (1 << 30)) as i32);
        for mult in [i32::MIN, -7, 0, 1, 3, 1 << 30, (1 << 30) + 12_345, i32::MAX]
            .into_iter()
            .chain(drawn)
        {
            let m = Requant { mult, shift };
            // acc m near k + 1/2 and near the clamp: acc ~ (k + 1/2) 2^s / mult.
            let s = f64::from(u32::from(shift).clamp(1, 62));
            let per = 2f64.powf(s) / f64::from(mult.max(1));
            let randoms: [u64; 40] = core::array::from_fn(|_| next());
            let mut check = |acc: i32| {
                assert_eq!(
                    m.relu_requantize(acc),
                    requantize_i64(m, acc),
                    "acc {acc} mult {mult} shift {shift}"
                );
                checked += 1;
            };
            for acc in [i32::MIN, -1, 0, 1, 2, 3, i32::MAX, i32::MAX - 1] {
                check(acc);
            }
            for k in [0.5, 1.5, 2.5, 1000.5, 32_766.5, 32_767.5, 40_000.0] {
                let a = (k * per).round();
                for d in -2..=2 {
                    let v = a + f64::from(d);
                    if v > 0.0 && v < f64::from(i32::MAX) {
                        check(v as i32);
                    }
                }
            }
            for r in randoms {
                check((r >> 33) as i32);
            }
        }
    }
    assert!(checked > 40_000, "{checked}");
}

#[test]
fn the_widest_accumulation_stays_in_i32() {
    // Every weight and input at its extreme: the accumulator reaches exactly the documented
    // bound, and the bias limit keeps the sum below 2^31.
    let w = [QMAX as i8; HIDDEN2];
    let x = [ACT_QMAX as i16; HIDDEN2];
    assert_eq!(i64::from(dot(&w, &x)), ACCUMULATOR_BOUND);
    let w = [-(QMAX as i8); HIDDEN2];
    assert_eq!(i64::from(dot(&w, &x)), -ACCUMULATOR_BOUND);
    assert!(ACCUMULATOR_BOUND + BIAS_LIMIT < i64::from(i32::MAX));
}

#[test]
fn the_four_input_products_sum_each_row_exactly() {
    // dot_rows packs four inputs at a time and finishes the rest one by one: every row's sum
    // must be the plain one for every fan-in shape (quads only, a tail of 1-3) and extremes.
    use rand::{Rng, SeedableRng};
    fn check<const I: usize>(rng: &mut rand_chacha::ChaCha8Rng) {
        let w: [[i8; I]; 4] = core::array::from_fn(|_| core::array::from_fn(|_| rng.gen()));
        let mut x: [i16; I] = core::array::from_fn(|_| rng.gen());
        x[0] = i16::MIN + 1;
        let plain = |r: &[i8; I]| -> i32 {
            r.iter()
                .zip(x.iter())
                .map(|(a, b)| i32::from(*a) * i32::from(*b))
                .sum()
        };
        let four = dot_rows([&w[0], &w[1], &w[2], &w[3]], &x);
        for j in 0..4 {
            assert_eq!(four[j], plain(&w[j]), "I = {I}, row {j}");
            assert_eq!(dot(&w[j], &x), plain(&w[j]), "I = {I}, row {j} alone");
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
    for _ in 0..50 {
        check::<INPUTS>(&mut rng);
        check::<HIDDEN1>(&mut rng);
        check::<HIDDEN2>(&mut rng);
        check::<3>(&mut rng);
        check::<6>(&mut rng);
    }
}

#[test]
fn features_normalize_clamp_and_scale_the_covariance() {
    let p = paper();
    let n = Normalization::for_domain(10.0, &p.q_min, &p.q_max);
    assert_eq!(n.var_max(), 10.0);
    // Shape C / s with s = max diag = 5, then s, q_e, q_b; an asymmetric input is symmetrized.
    let c = Matrix3::new(5.0, 2.0, -1.0, 0.0, 2.5, 0.5, -1.0, 0.5, 1.0);
    let f = features::<f64>(
        &n,
        &Vector3::new(250.0, 500.0, 75.0),
        &c,
        &Vector3::new(0.0, 600.0, 50.0),
    )
    .unwrap();
    let expect = [
        1.0, 0.0, -0.6, 0.2, -0.2, 0.1, 0.0, 0.0, 1.0, 0.0, -1.0, 1.0, -1.0,
    ];
    for (a, b) in f.z.iter().zip(expect.iter()) {
        assert!((a - b).abs() < 1e-6, "{:?}", f.z);
    }
    assert_eq!(f.variance_scale, 1.0);
    // Beyond the training range: k = s / var_max, the scale input at its top, the shape kept.
    let c = Matrix3::new(25.0, 10.0, 0.0, 10.0, 12.5, 0.0, 0.0, 0.0, 5.0);
    let f = features::<f64>(
        &n,
        &Vector3::new(250.0, 250.0, 75.0),
        &c,
        &Vector3::new(0.0, 0.0, 50.0),
    )
    .unwrap();
    assert!((f.variance_scale - 2.5).abs() < 1e-12);
    let shape = [1.0, 0.0, -0.6, 0.4, 0.0, 0.0, 1.0];
    for (a, b) in f.z.iter().zip(shape.iter()) {
        assert!((a - b).abs() < 1e-12, "{:?}", f.z);
    }
    // C = 0: no shape, the scale at the bottom (q_e at the domain's corner: inside).
    let corner = Vector3::new(0.0, 0.0, 50.0);
    let f = features::<f64>(&n, &corner, &Matrix3::zeros(), &Vector3::zeros()).unwrap();
    assert_eq!(&f.z[..7], &[-1.0, -1.0, -1.0, 0.0, 0.0, 0.0, -1.0]);
}

#[test]
fn covariance_accepts_semidefinite_matrices_and_rejects_others() {
    // Rank one (a perfectly correlated pair) and a diagonal with a zero are covariances.
    let u = Vector3::new(1.0, -2.0, 0.5);
    assert_eq!(covariance(&(u * u.transpose())).unwrap(), u * u.transpose());
    let d = Matrix3::from_diagonal(&Vector3::new(2.0, 0.0, 1.0));
    assert!(covariance(&d).is_ok());
    let not_psd =
        |m: Matrix3<f64>| matches!(covariance(&m), Err(Error::NotPositiveDefinite { .. }));
    // A negative variance; a correlation beyond 1; every pair admissible but the whole
    // indefinite (correlations 0.9, 0.9, -0.9: determinant -0.89); a covariance with a zero
    // variance and a non-zero covariance.
    assert!(not_psd(Matrix3::from_diagonal(&Vector3::new(
        1.0, -1e-9, 1.0
    ))));
    assert!(not_psd(Matrix3::new(
        1.0, 1.01, 0.0, 1.01, 1.0, 0.0, 0.0, 0.0, 1.0
    )));
    assert!(not_psd(Matrix3::new(
        1.0, 0.9, 0.9, 0.9, 1.0, -0.9, 0.9, -0.9, 1.0
    )));
    assert!(not_psd(Matrix3::new(
        0.0, 0.1, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0, 1.0
    )));
    assert!(matches!(
        covariance(&Matrix3::new(
            1.0,
            f64::NAN,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            1.0
        )),
        Err(Error::NonFinite { .. })
    ));
    // f32 rounding of an ill-conditioned covariance (the tracker's: 0.1 m^2 along an oblique
    // line of sight, 30 m^2 across it) stays well inside the tolerance.
    let n = Vector3::new(0.6f32, -0.64, 0.48).normalize();
    let c = Matrix3::identity() * 30.0f32 - n * n.transpose() * 29.9f32;
    assert!(covariance(&c).is_ok());
}

#[test]
fn first_order_ratio_matches_finite_differences() {
    // tr(G C) for full covariances (rotated, correlated, singular, diagonal) against the
    // Jacobian columns of the channel by central differences: sum_kl C_kl Re(J_k^H J_l) / ||h||^2.
    let p = paper();
    let rot = nalgebra::Rotation3::from_euler_angles(0.4, -1.1, 2.3).into_inner();
    let n = Vector3::new(-70.0, 70.0, -20.0).normalize();
    let cases = [
        (
            [250.0, 250.0, 75.0],
            [180.0, 320.0, 55.0],
            Matrix3::from_diagonal(&Vector3::new(2.0, 3.0, 9.0)),
        ),
        (
            [10.0, 20.0, 50.0],
            [480.0, 400.0, 100.0],
            rot * Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 0.5)) * rot.transpose(),
        ),
        (
            [100.0, 100.0, 90.0],
            [101.0, 103.0, 60.0],
            Matrix3::new(5.0, 4.0, -1.0, 4.0, 5.0, 0.5, -1.0, 0.5, 5.0),
        ),
        (
            [250.0, 250.0, 75.0],
            [180.0, 320.0, 55.0],
            Matrix3::identity() * 3.0 - n * n.transpose() * 2.9,
        ),
    ];
    for (qb, qe, cov) in cases {
        let (qb, qe) = (Vector3::from(qb), Vector3::from(qe));
        let h2 = crate::channel::los(p.beta0, &qb, &qe)
            .unwrap()
            .norm_squared();
        let col = |k: usize| {
            let mut e = Vector3::zeros();
            e[k] = 1e-5;
            let hp = crate::channel::los(p.beta0, &qb, &(qe + e)).unwrap();
            let hm = crate::channel::los(p.beta0, &qb, &(qe - e)).unwrap();
            (hp - hm) / nalgebra::Complex::new(2e-5, 0.0)
        };
        let j = [col(0), col(1), col(2)];
        let mut expect = 0.0;
        for k in 0..3 {
            for l in 0..3 {
                expect += cov[(k, l)] * j[k].dotc(&j[l]).re;
            }
        }
        let r0 = first_order_ratio(&qe, &cov, &qb).unwrap();
        assert!(
            (r0 / (expect / h2) - 1.0).abs() < 1e-6,
            "{r0} vs {}",
            expect / h2
        );
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    let p = paper();
    let q = Vector3::new(100.0, 100.0, 60.0);
    let c = Matrix3::identity();
    let bound = |q_e: &Vector3<f64>, c: &Matrix3<f64>, q_b: &Vector3<f64>| {
        error_bound(&p, q_e, c, q_b, BoundInput::Covariance)
    };
    assert_eq!(bound(&q, &c, &q), Err(Error::DegenerateGeometry));
    let mut nan = c;
    nan[(1, 2)] = f64::NAN;
    assert!(matches!(
        bound(&q, &nan, &Vector3::zeros()),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        bound(&q, &(-c), &Vector3::zeros()),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        bound(
            &Vector3::new(f64::INFINITY, 0.0, 0.0),
            &c,
            &Vector3::zeros()
        ),
        Err(Error::NonFinite { .. })
    ));
}

#[test]
fn committed_bound_is_positive_grows_with_variance_and_f32_matches_f64() {
    let p = paper();
    let pf = p.cast::<f32>();
    let qb = Vector3::new(250.0, 250.0, 75.0);
    let qe = Vector3::new(180.0, 320.0, 55.0);
    let bound = |c: Matrix3<f64>| error_bound(&p, &qe, &c, &qb, BoundInput::Covariance).unwrap();
    let small = bound(Matrix3::identity() * 0.5);
    let large = bound(Matrix3::identity() * 9.0);
    assert!(small > 0.0 && large > 2.0 * small, "{small} {large}");
    // Relative to the channel gain, below the triangle-inequality limit ||h - h^||^2 <=
    // (||h|| + ||h^||)^2 ~ 4 ||h||^2 at ~100 m (the calibrated margin included).
    let g = predicted_gain(&p, &qe, &qb).unwrap();
    assert!(
        large / g < 4.0 && small / g < 0.5,
        "{} {}",
        large / g,
        small / g
    );
    // The same covariance thin along the line of sight (the tracker's) or across it: the channel
    // barely changes along it, so the bound is far smaller.
    let n = (qe - qb).normalize();
    let thin_radial = Matrix3::identity() * 4.0 - n * n.transpose() * 3.9;
    let thin_across = Matrix3::identity() * 0.1 + n * n.transpose() * 3.9;
    assert!(bound(thin_radial) > 5.0 * bound(thin_across));
    let c32 = Matrix3::new(4.0f32, -3.0, 0.5, -3.0, 4.0, 0.2, 0.5, 0.2, 1.0);
    let s32 = error_bound(
        &pf,
        &qe.map(|x| x as f32),
        &c32,
        &qb.map(|x| x as f32),
        BoundInput::Covariance,
    )
    .unwrap();
    let s64 = bound(c32.map(f64::from));
    assert!((f64::from(s32) / s64 - 1.0).abs() < 1e-3, "{s32} {s64}");
    // Above the training range the bound is k times the bound at the scaled covariance.
    let c = Matrix3::new(25.0, 10.0, 0.0, 10.0, 20.0, 1.0, 0.0, 1.0, 5.0);
    assert!((bound(c) / (2.5 * bound(c / 2.5)) - 1.0).abs() < 1e-12);
}

/// A predicted E-UAV position beyond the bound's domain by more than [`DOMAIN_SIGMAS`] of its
/// own standard deviation is refused (a track that ran off kilometres away), one at the box's
/// floor within it is bounded (the scenarios' E-UAV flies there), on every axis.
#[test]
fn a_prediction_far_outside_the_domain_is_refused() {
    let p = paper();
    let q_b = Vector3::new(250.0, 250.0, 75.0);
    let cov = |v: f64| Matrix3::from_diagonal(&Vector3::new(v, v, v));
    let at = |q: Vector3<f64>, v: f64| error_bound(&p, &q, &cov(v), &q_b, BoundInput::Covariance);
    let refused = |r: Result<f64, Error>| matches!(r, Err(Error::OutOfRange { .. }));
    // 0.5 m below the floor with sd 1 m, 2.9 sd beyond the east edge: bounded.
    assert!(at(Vector3::new(200.0, 200.0, p.q_min.z - 0.5), 1.0).is_ok());
    assert!(at(Vector3::new(p.q_max.x + 2.9, 200.0, 60.0), 1.0).is_ok());
    // 3.1 sd beyond an edge on each axis, and the run-off track of `isnc stress` (1.4 km away,
    // sd 40 m): refused.
    for q in [
        Vector3::new(p.q_max.x + 3.1, 200.0, 60.0),
        Vector3::new(200.0, p.q_min.y - 3.1, 60.0),
        Vector3::new(200.0, 200.0, p.q_min.z - 3.1),
        Vector3::new(1900.0, 200.0, 50.0),
    ] {
        assert!(refused(at(q, 1.0)), "{q:?}");
    }
    assert!(refused(at(Vector3::new(1900.0, 200.0, 50.0), 1600.0)));
    assert!(at(Vector3::new(p.q_max.x + 100.0, 200.0, 60.0), 1600.0).is_ok());
}

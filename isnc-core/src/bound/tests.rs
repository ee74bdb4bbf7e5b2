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
    let (qb, qe, var) = (
        Vector3::new(250.0, 250.0, 75.0),
        Vector3::new(250.0, 260.0, 75.0),
        Vector3::new(1.0, 1.0, 1.0),
    );
    let mut net = weights::NET;
    let with = error_bound_with(&net, &p, &qe, &var, &qb).unwrap();
    net.margin = Margin::NONE;
    let without = error_bound_with(&net, &p, &qe, &var, &qb).unwrap();
    let expect = f64::from(weights::NET.margin.ln[0]).exp();
    assert!(
        (with / without / expect - 1.0).abs() < 1e-6,
        "{with} {without}"
    );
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
fn features_normalize_clamp_and_scale_variances() {
    let p = paper();
    let n = Normalization::for_domain(10.0, &p.q_min, &p.q_max);
    assert_eq!(n.var_max(), 10.0);
    let f = features::<f64>(
        &n,
        &Vector3::new(250.0, 500.0, 75.0),
        &Vector3::new(5.0, 0.0, 10.0),
        &Vector3::new(0.0, 600.0, 50.0),
    )
    .unwrap();
    let expect = [0.0f64, -1.0, 1.0, 0.0, 1.0, 0.0, -1.0, 1.0, -1.0];
    for (a, b) in f.z.iter().zip(expect.iter()) {
        assert!((a - b).abs() < 1e-6, "{:?}", f.z);
    }
    assert_eq!(f.variance_scale, 1.0);
    let f = features::<f64>(
        &n,
        &Vector3::new(250.0, 250.0, 75.0),
        &Vector3::new(25.0, 12.5, 5.0),
        &Vector3::new(0.0, 0.0, 50.0),
    )
    .unwrap();
    assert!((f.variance_scale - 2.5).abs() < 1e-12);
    assert!((f.z[0] - 1.0).abs() < 1e-12 && (f.z[1] - 0.0).abs() < 1e-12);
    assert!((f.z[2] + 0.6).abs() < 1e-12);
}

#[test]
fn first_order_ratio_matches_finite_differences() {
    let p = paper();
    let cases = [
        ([250.0, 250.0, 75.0], [180.0, 320.0, 55.0], [2.0, 3.0, 9.0]),
        ([10.0, 20.0, 50.0], [480.0, 400.0, 100.0], [1.0, 0.0, 0.5]),
        ([100.0, 100.0, 90.0], [101.0, 103.0, 60.0], [5.0, 5.0, 5.0]),
    ];
    for (qb, qe, var) in cases {
        let (qb, qe, var) = (Vector3::from(qb), Vector3::from(qe), Vector3::from(var));
        let h2 = crate::channel::los(p.beta0, &qb, &qe)
            .unwrap()
            .norm_squared();
        let mut expect = 0.0;
        for k in 0..3 {
            let mut e = Vector3::zeros();
            e[k] = 1e-5;
            let hp = crate::channel::los(p.beta0, &qb, &(qe + e)).unwrap();
            let hm = crate::channel::los(p.beta0, &qb, &(qe - e)).unwrap();
            expect += var[k] * ((hp - hm) / nalgebra::Complex::new(2e-5, 0.0)).norm_squared();
        }
        let r0 = first_order_ratio(&qe, &var, &qb).unwrap();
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
    let v = Vector3::new(1.0, 1.0, 1.0);
    assert_eq!(error_bound(&p, &q, &v, &q), Err(Error::DegenerateGeometry));
    assert!(matches!(
        error_bound(&p, &q, &Vector3::new(f64::NAN, 1.0, 1.0), &Vector3::zeros()),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        error_bound(&p, &q, &Vector3::new(-1.0, 1.0, 1.0), &Vector3::zeros()),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        error_bound(
            &p,
            &Vector3::new(f64::INFINITY, 0.0, 0.0),
            &v,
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
    let small = error_bound(&p, &qe, &Vector3::new(0.5, 0.5, 0.5), &qb).unwrap();
    let large = error_bound(&p, &qe, &Vector3::new(9.0, 9.0, 9.0), &qb).unwrap();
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
    let s32 = error_bound(
        &pf,
        &qe.map(|x| x as f32),
        &Vector3::new(9.0f32, 9.0, 9.0),
        &qb.map(|x| x as f32),
    )
    .unwrap();
    assert!((f64::from(s32) / large - 1.0).abs() < 1e-3);
    // Above the training range the bound is k times the bound at the scaled covariance.
    let v = Vector3::new(25.0, 20.0, 5.0);
    let b = error_bound(&p, &qe, &v, &qb).unwrap();
    let b_scaled = error_bound(&p, &qe, &(v / 2.5), &qb).unwrap();
    assert!((b / (2.5 * b_scaled) - 1.0).abs() < 1e-12);
}

//! Tests of the allocation against vector zero forcing and an exhaustive search.

use super::*;
use crate::channel::{leakage_rate, los, user_rate};
use nalgebra::{Matrix6, SMatrix, Vector3};
use rand::{Rng, SeedableRng};

fn problem(seed: u64, scale: f64) -> SlotProblem<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let params = Params::<f64>::table_i();
    let q_b = Vector3::new(
        rng.gen_range(100.0..400.0),
        rng.gen_range(100.0..400.0),
        rng.gen_range(50.0..100.0),
    );
    let mut h = [Steering::zeros(); K_MAX];
    for hk in h.iter_mut() {
        let q = Vector3::new(rng.gen_range(50.0..450.0), rng.gen_range(50.0..450.0), 0.0);
        *hk = los(params.beta0, &q_b, &q).unwrap();
    }
    let q_e = Vector3::new(
        q_b.x + rng.gen_range(-80.0..80.0),
        q_b.y + rng.gen_range(-80.0..80.0),
        50.0,
    );
    let h_be = los(params.beta0, &q_b, &q_e).unwrap();
    let a_e = crate::array::steering(&(q_e - q_b)).unwrap();
    let prior_covariance =
        Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 2.0, 2.0, 2.0));
    let mut per_gain = Matrix6::zeros();
    for i in 0..3 {
        per_gain[(i, i)] = 100.0;
    }
    SlotProblem {
        params,
        omega: 0.0,
        h,
        h_be,
        sigma_h2: scale * h_be.norm_squared(),
        info: PosteriorInformation {
            prior_covariance,
            per_gain,
        },
        a_e,
        set: None,
    }
}

/// Brute force lower bound on the worst case: sampled points of the ball's surface.
fn sampled_max(h: &Steering<f64>, sigma: f64, w: &Steering<f64>, v: &Steering<f64>, g: f64) -> f64 {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let f = |x: &Steering<f64>| x.dotc(w).norm_sqr() - g * x.dotc(v).norm_sqr();
    let mut best = f(h);
    // Directions concentrated on span{w, v, h} plus noise, where the maximiser lives.
    for _ in 0..20_000 {
        let mut d = Steering::<f64>::zeros();
        for (c, base) in [
            (rng.gen_range(-1.0..1.0), w),
            (rng.gen_range(-1.0..1.0), v),
            (rng.gen_range(-1.0..1.0), h),
        ] {
            let ph = Complex::from_polar(1.0, rng.gen_range(0.0..6.3));
            d += base.unscale(base.norm().max(1e-300)) * ph * Complex::new(c, 0.0);
        }
        let n = d.norm();
        if n > 0.0 {
            let x = h + d * Complex::new(sigma / n, 0.0);
            best = best.max(f(&x));
        }
    }
    best
}

/// Every schedule [`Schedule::new`] accepts on the random problems of `seeds` x `scales`:
/// f(seed, K~, the prepared problem, the schedule).
fn for_each_schedule(
    seeds: core::ops::Range<u64>,
    scales: &[f64],
    mut f: impl FnMut(u64, usize, &Prepared<f64>, Schedule<f64>),
) {
    for seed in seeds {
        for &scale in scales {
            let p = problem(seed, scale);
            let mut pre = Prepared::zeroed();
            prepare(&p, &mut pre).unwrap();
            for k in 1..=K_MAX {
                if let Some(s) = Schedule::new(&pre, k) {
                    f(seed, k, &pre, s);
                }
            }
        }
    }
}

/// A random vector, entries uniform in the square of half-width `s`.
fn rv(rng: &mut rand_chacha::ChaCha8Rng, s: f64) -> Steering<f64> {
    let mut x = Steering::<f64>::zeros();
    for c in x.iter_mut() {
        *c = Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * s;
    }
    x
}

#[test]
fn leakage_bound_is_an_upper_bound_and_tight() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for case in 0..30 {
        let h = rv(&mut rng, 1.0);
        let w = rv(&mut rng, 0.05);
        let v = rv(&mut rng, 0.3);
        let sigma = [0.0, 0.1, 1.0, 3.0][case % 4] * h.norm() / 4.0;
        let g = 0.0069;
        let b = worst_case_leakage(&h, sigma, &w, &v, g);
        let s = sampled_max(&h, sigma, &w, &v, g);
        assert!(
            b.value >= s - 1e-12 * b.scale,
            "case {case}: bound {} < sample {}",
            b.value,
            s
        );
        assert!(
            b.value - s <= 1e-2 * b.scale,
            "case {case}: bound {} vs sample {}",
            b.value,
            s
        );
    }
}

#[test]
fn allocation_meets_rates_power_and_never_exceeds_k() {
    for seed in 0..20 {
        let p = problem(seed, 0.05);
        let a = allocate(&p).unwrap();
        assert_eq!(a.served, a.precoders.served_count());
        assert!(a.precoders.power() <= p.params.p_max * (1.0 + 1e-9));
        let gamma = sinr_target(&p.params);
        for k in 0..K_MAX {
            if a.precoders.served[k] {
                let r = user_rate(&p.h[k], k, &a.precoders, p.params.noise_user);
                assert!(r >= p.params.r_min, "seed {seed} user {k} rate {r}");
                let le = leakage_rate(&p.h_be, k, &a.precoders, p.params.noise_eve);
                assert!(le <= p.params.r_leak, "seed {seed} user {k} leakage {le}");
                let s = crate::channel::user_sinr(&p.h[k], k, &a.precoders, p.params.noise_user);
                assert!(s >= gamma);
            }
        }
        assert!((a.sensing_gain - p.a_e.dotc(&a.precoders.w_e).norm_sqr()).abs() < 1e-9);
    }
}

#[test]
fn f32_and_f64_choose_alike() {
    let mut same = 0;
    for seed in 0..20 {
        let p = problem(seed, 0.05);
        let p32 = p.cast::<f32>();
        let a = allocate(&p).unwrap();
        let b = allocate(&p32).unwrap();
        if a.served == b.served {
            same += 1;
            assert!(((b.mse as f64) / a.mse - 1.0).abs() < 1e-3);
        }
    }
    assert!(same >= 18, "{same}");
}

#[test]
fn bad_inputs_are_errors() {
    let mut p = problem(1, 0.05);
    p.sigma_h2 = -1.0;
    assert!(matches!(
        allocate(&p),
        Err(Error::InvalidParameter {
            field: "sigma_h2",
            ..
        })
    ));
    let mut p = problem(1, 0.05);
    p.h[3][2].re = f64::NAN;
    assert!(matches!(allocate(&p), Err(Error::NonFinite { .. })));
    let mut p = problem(1, 0.05);
    p.h_be = Steering::zeros();
    assert!(matches!(
        allocate(&p),
        Err(Error::InvalidParameter { field: "h_be", .. })
    ));
    let mut p = problem(1, 0.05);
    p.info.prior_covariance = Matrix6::zeros();
    assert!(matches!(
        allocate(&p),
        Err(Error::NotPositiveDefinite { .. })
    ));
}

#[test]
fn hopeless_uncertainty_serves_nobody_but_jams() {
    // sigma_h >= |h_be|: the ball contains directions the AN cannot cover.
    let p = problem(2, 4.0);
    let a = allocate(&p).unwrap();
    assert_eq!(a.served, 0);
    assert!((a.precoders.power() / p.params.p_max - 1.0).abs() < 1e-3);
    assert!(a.sensing_gain > 15.9 * 0.99);
}

#[test]
fn f32_mse_model_matches_f64_information_form() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for _ in 0..200 {
        // Rank-4 J1 with entries ~1e8, J0 from variances in [0.01, 10].
        let mut g = nalgebra::Matrix4x6::<f64>::zeros();
        for x in g.iter_mut() {
            *x = rng.gen_range(-1.0..1.0);
        }
        let d = nalgebra::Vector4::from_fn(|_, _| rng.gen_range(1.0..50.0));
        let j1 = g.transpose() * nalgebra::Matrix4::from_diagonal(&d) * g * 1e7;
        let var = nalgebra::Vector6::from_fn(|_, _| 10f64.powf(rng.gen_range(-2.0..1.0)));
        let c0 = Matrix6::from_diagonal(&var);
        let info = PosteriorInformation {
            prior_covariance: c0,
            per_gain: j1,
        };
        let info32 = PosteriorInformation {
            prior_covariance: c0.map(|x| x as f32),
            per_gain: j1.map(|x| x as f32),
        };
        let m64 = MseModel::new(&info).unwrap();
        let m32 = MseModel::new(&info32).unwrap();
        for gain in [0.0, 1e-3, 1.0, 16.0] {
            // Independent, well-conditioned reference: the Kalman form
            // C = C0 - C0 G^T (G C0 G^T + R)^{-1} G C0, R = diag(1 / (gain 1e7 d)).
            let c0 = Matrix6::from_diagonal(&var);
            let exact = if gain > 0.0 {
                let r = nalgebra::Matrix4::from_diagonal(&d.map(|x| 1.0 / (gain * 1e7 * x)));
                let s = g * c0 * g.transpose() + r;
                let k = c0 * g.transpose() * s.try_inverse().unwrap();
                (c0 - k * g * c0).trace()
            } else {
                c0.trace()
            };
            let e64 = m64.mse(gain).unwrap();
            assert!(
                (e64 / exact - 1.0).abs() < 1e-9,
                "gain {gain}: {e64} vs {exact}"
            );
            let e32 = m32.mse(gain as f32).unwrap() as f64;
            assert!(
                (e32 / exact - 1.0).abs() < 1e-3,
                "gain {gain}: {e32} vs {exact}"
            );
        }
    }
}

#[test]
fn correlation_order_is_ascending() {
    let p = problem(4, 0.05);
    let o = p.correlation_order();
    for w in o.windows(2) {
        assert!(correlation(&p.h[w[0]], &p.h_be) <= correlation(&p.h[w[1]], &p.h_be));
    }
}

/// The Gram-domain schedule against zero forcing computed directly from the vectors
/// (nalgebra's inverse of U^H U, the projection of a, the masked 2 x 2 leakage against the
/// vector certificate).
#[test]
fn gram_domain_schedule_matches_the_vectors() {
    type Mat = SMatrix<Complex<f64>, { crate::params::M_TX }, 4>;
    for seed in 0..30 {
        let p = problem(seed, 0.05);
        let mut pre = Prepared::zeroed();
        prepare(&p, &mut pre).unwrap();
        let k = 4;
        let Some(mut s) = Schedule::new(&pre, k) else {
            continue;
        };
        let u = Mat::from_fn(|r, c| p.h[pre.order[c]][r] * pre.inv[c]);
        let g_inv = (u.adjoint() * u).try_inverse().unwrap();
        let zf = u * g_inv;
        let v = p.a_e - u * (g_inv * (u.adjoint() * p.a_e));
        let v_hat = v.unscale(v.norm());
        assert!((s.v2 / v.norm_squared() - 1.0).abs() < 1e-9);
        assert!((s.eta2 - v_hat.dotc(&pre.e)).norm() < 1e-9);
        for i in 0..k {
            let c = zf.column(i).into_owned();
            assert!((s.c2[i] / c.norm_squared() - 1.0).abs() < 1e-9);
            let eta1 = c.unscale(c.norm()).dotc(&pre.e);
            assert!((s.eta1[i] - eta1).norm() < 1e-9);
        }
        // A mask on user 0, the AN at 30 % of the budget: both certificates agree.
        s.mask[0] = Complex::new(0.3, -0.2) * s.sqrt_p[0];
        let p_e = 0.3 * p.params.p_max;
        let c = zf.column(0).into_owned();
        let w = c * Complex::new(s.sqrt_p[0] / c.norm(), 0.0) + v_hat * s.mask[0];
        let w_e = v_hat * Complex::new(p_e.sqrt(), 0.0);
        let b = worst_case_leakage(&pre.e, pre.sigma, &w, &w_e, pre.gamma_core);
        let exact = b.value + LEAKAGE_ROUNDING * b.scale;
        let gram = s.leakage(&pre, 0, p_e, Complex::new(0.0, 0.0));
        assert!((gram - exact).abs() <= 1e-9 * b.scale, "{gram} vs {exact}");
    }
}

/// allocate returns the largest schedule the design validates (omega = 0), and the argmax
/// of the objective over every schedule (omega > 0), against an exhaustive search.
#[test]
fn allocate_finds_the_best_valid_schedule() {
    let mut largest = 0;
    for seed in 0..40 {
        let mut p = problem(seed, [0.01, 0.05, 0.2][seed as usize % 3]);
        let valid: [Option<Allocation<f64>>; K_MAX + 1] =
            core::array::from_fn(|k| allocate_schedule(&p, k).unwrap());
        let best = (0..=K_MAX).rev().find(|k| valid[*k].is_some()).unwrap();
        let a = allocate(&p).unwrap();
        assert!(valid[a.served].is_some());
        if a.served == best {
            largest += 1;
        }
        p.omega = 2.0;
        let a = allocate(&p).unwrap();
        let top = (0..=K_MAX)
            .filter_map(|k| allocate_schedule(&p, k).unwrap())
            .map(|x| x.objective)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (a.objective - top).abs() < 1e-12,
            "{} vs {top}",
            a.objective
        );
    }
    // Feasibility of this design is nearly monotone in K~: bisection rarely stops short.
    assert!(largest >= 38, "{largest} of 40");
}

#[test]
fn the_screen_is_a_lower_bound_on_every_masked_leakage() {
    // Schedule::screen rejects a schedule when a user's leakage floor exceeds the limit: the
    // floor must be below Schedule::leakage for every mask and every AN power up to p_e0.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let mut checked = 0;
    for_each_schedule(0..40, &[1e-4, 1e-3, 1e-2, 5e-2, 0.2], |seed, k, pre, s| {
        let p_e0 = s.an_power(pre);
        for i in 0..k {
            let (floor, an) = s.leakage_floor(pre, s.p[i], p_e0);
            for _ in 0..20 {
                let p_e = p_e0 * rng.gen_range(0.0..1.0);
                let r = rng.gen_range(0.0..2.0) * (pre.gamma_core * p_e0).sqrt();
                let mask = Complex::from_polar(r, rng.gen_range(0.0..6.3));
                let leak = s.leakage(pre, i, p_e, mask);
                assert!(
                    leak >= (floor - an) * (1.0 - 1e-9) - 1e-12 * floor.abs(),
                    "seed {seed} k {k} user {i}: leakage {leak} < floor {}",
                    floor - an
                );
                checked += 1;
            }
        }
    });
    assert!(checked > 1000, "{checked}");
}

#[test]
fn the_leakage_from_inner_products_is_the_vector_certificate() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let mut compared = 0;
    for _ in 0..300 {
        let (h, v) = (rv(&mut rng, 1.0), rv(&mut rng, 0.3));
        // w partly along v (a masked beam), sometimes mostly along it.
        let w = rv(&mut rng, 0.3) + v * Complex::new(rng.gen_range(-1.5..1.5), 0.0);
        let (sigma, gamma) = (rng.gen_range(0.0..0.5), rng.gen_range(0.01..0.5));
        let products = BeamProducts {
            w2: dotc(&w, &w).re,
            wv: dotc(&w, &v),
            wh: dotc(&w, &h),
        };
        let shared = (dotc(&v, &v).re, dotc(&v, &h), dotc(&h, &h).re.sqrt());
        let vector = worst_case_leakage(&h, sigma, &w, &v, gamma);
        match leakage_from_products(&products, shared, sigma, gamma) {
            Some(b) => {
                assert!(
                    (b.value - vector.value).abs() <= 1e-9 * vector.scale,
                    "{} vs {}",
                    b.value,
                    vector.value
                );
                assert!((b.scale - vector.scale).abs() <= 1e-12 * vector.scale);
                compared += 1;
            }
            // Only where w is far from orthogonal to v.
            None => {
                let cos2 = products.wv.norm_sqr() / (products.w2 * shared.0);
                assert!(cos2 > 0.5, "{cos2}");
            }
        }
    }
    assert!(compared > 50, "{compared}");
}

/// The hinted search (the flight pipeline's: the previous slot's K~ first) returns the
/// bisection's schedule for every hint (out-of-range hints included).
#[test]
fn a_hint_orders_the_designs_but_keeps_the_answer() {
    let mut serving = 0;
    for seed in 0..40 {
        for scale in [0.01, 0.05, 0.2] {
            let p = problem(seed, scale);
            let plain = allocate(&p).unwrap();
            for hint in 0..=K_MAX + 1 {
                let mut near = Allocation::empty();
                allocate_near(&p, Some(hint), &mut near).unwrap();
                assert_eq!(
                    near.served, plain.served,
                    "seed {seed} scale {scale} hint {hint}"
                );
                assert_eq!(near.precoders.served, plain.precoders.served);
                assert!((near.objective - plain.objective).abs() <= 1e-12);
            }
            serving += usize::from(plain.served > 0);
        }
    }
    // The problems serve someone (the test is not about empty schedules only).
    assert!(serving >= 30, "{serving}");
}

#[test]
fn the_blocked_kernels_give_the_one_term_kernels_bits() {
    // dotc_many and axpy_many go six vectors per pass and the last 1-5 in one more pass; every product
    // and every sum must still be the one-vector kernel's, to the bit, for every count.
    use crate::array::{dotc_many, dotc_many2};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let x = rv(&mut rng, 1.0).map(|c| Complex::new(c.re as f32, c.im as f32));
    let ys: [Steering<f32>; K_MAX + 1] =
        core::array::from_fn(|_| rv(&mut rng, 3.0).map(|c| Complex::new(c.re as f32, c.im as f32)));
    let cs: [Complex<f32>; K_MAX + 1] =
        core::array::from_fn(|_| Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)));
    let refs: [&Steering<f32>; K_MAX + 1] = core::array::from_fn(|j| &ys[j]);
    let bits = |c: Complex<f32>| (c.re.to_bits(), c.im.to_bits());
    for n in 0..=K_MAX + 1 {
        let sentinel = Complex::new(7.0f32, -7.0);
        let mut out = [sentinel; K_MAX + 2];
        dotc_many(&x, &refs[..n], &mut out);
        for j in 0..n {
            assert_eq!(bits(out[j]), bits(dotc(&x, &ys[j])), "n {n}, product {j}");
        }
        assert!(
            out[n..].iter().all(|o| *o == sentinel),
            "n {n}: wrote past the vectors"
        );
        let mut out2 = [[sentinel; K_MAX + 1]; 2];
        dotc_many2([&x, &ys[K_MAX]], &refs[..n], &mut out2);
        for j in 0..n {
            assert_eq!(
                bits(out2[0][j]),
                bits(dotc(&x, &ys[j])),
                "n {n}, pair 0, {j}"
            );
            assert_eq!(
                bits(out2[1][j]),
                bits(dotc(&ys[K_MAX], &ys[j])),
                "n {n}, pair 1, {j}"
            );
        }
        assert!(
            out2.iter()
                .all(|row| row[n..].iter().all(|o| *o == sentinel)),
            "n {n}: the pair kernel wrote past the vectors"
        );

        let (mut blocked, mut one_by_one) = (x, x);
        axpy_many(&mut blocked, &refs[..n], &cs[..n]);
        for j in 0..n {
            axpy(&mut one_by_one, &ys[j], cs[j]);
        }
        let differ = blocked
            .iter()
            .zip(one_by_one.iter())
            .any(|(a, b)| bits(*a) != bits(*b));
        assert!(!differ, "n {n}: axpy_many differs from {n} axpy");
        if n > 0 {
            assert_ne!(blocked, x, "n {n}: nothing added");
        }
    }
}

#[test]
fn the_leakage_slope_is_the_certificates_derivative_and_the_mask_search_finds_its_minimum() {
    // Schedule::leakage_slope (Danskin at the certificate's maximiser) against central
    // differences of Schedule::leakage along random mask phases; and mask_one's slope search
    // against a fine grid over [0, s_max] (the bound is convex in the mask size).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(29);
    let (mut slopes, mut searches, mut worse, mut golden_worse) = (0, 0, 0, 0);
    for_each_schedule(0..30, &[1e-3, 1e-2, 5e-2, 0.2], |seed, k, pre, s| {
        let p_e = s.an_power(pre);
        let s_max = 1.5 * (pre.gamma_core * p_e).sqrt();
        for i in 0..k {
            let zero = Complex::new(0.0, 0.0);
            let c = Complex::from_polar(rng.gen_range(0.0..1.0) * s_max, rng.gen_range(0.0..6.3));
            let phi = Complex::from_polar(1.0, rng.gen_range(0.0..6.3));
            let at = s.leakage_point(pre, i, p_e, c);
            assert!(
                (at.value - s.leakage(pre, i, p_e, c)).abs() <= 1e-12 * at.value.abs().max(1e-30)
            );
            if let Some(m) = &at.maximiser {
                // The maximiser is on the ball's boundary and attains the bound (less
                // the rounding allowance) with the beam (sqrt(p_i), c) and AN sqrt(p_e).
                let [z1, z2] = m.point();
                let dist = ((z1 - s.eta1[i]).norm_sqr() + (z2 - s.eta2).norm_sqr()).sqrt();
                assert!(
                    (dist - pre.sigma).abs() <= 1e-3 * pre.sigma,
                    "{dist} vs {}",
                    pre.sigma
                );
                let quad = (z1 * s.sqrt_p[i] + c.conj() * z2).norm_sqr()
                    - pre.gamma_core * p_e * z2.norm_sqr();
                let scale = (s.p[i] + c.norm_sqr() + pre.gamma_core * p_e) * pre.reach2;
                let bound = at.value - LEAKAGE_ROUNDING * scale;
                assert!((quad - bound).abs() <= 1e-6 * scale, "{quad} vs {bound}");
                // The slope at c: the mask is self.mask[i] (zero here) + c.
                let d = s.leakage_slope(pre, i, c, m, phi);
                let h = 1e-5 * s_max;
                let f = |t: f64| s.leakage(pre, i, p_e, c + phi * t);
                let fd = (f(h) - f(-h)) / (2.0 * h);
                let size = f(0.0).abs() / s_max + d.abs() + fd.abs();
                assert!(
                    (d - fd).abs() <= 2e-3 * size,
                    "seed {seed} k {k} user {i}: slope {d} vs difference {fd}"
                );
                slopes += 1;
            }
            let at_zero = s.leakage_point(pre, i, p_e, zero);
            if at_zero.value <= pre.leak_limit {
                continue;
            }
            // The grid's minimum along the search's phase (mask_one's phi0 for mask 0).
            let ex = (s.eta1[i] * s.sqrt_p[i]).conj();
            let cancel = -(ex * s.eta2);
            let phi0 = if cancel.norm() > 0.0 {
                cancel / cancel.norm()
            } else {
                Complex::new(1.0, 0.0)
            };
            let grid = (0..=400)
                .map(|j| s.leakage(pre, i, p_e, phi0 * (s_max * j as f64 / 400.0)))
                .fold(f64::INFINITY, f64::min);
            let found = s
                .mask_one(pre, i, p_e, &at_zero)
                .map_or(at_zero.value, |(m, v)| {
                    assert!((v - s.leakage(pre, i, p_e, m)).abs() <= 1e-12 * v.abs().max(1e-30));
                    v
                });
            searches += 1;
            // Within 2 % of the bound's range along the phase of the grid's minimum.
            let range = at_zero.value - grid;
            // The golden section the slope search replaced (8 certificates), for comparison.
            let (_, golden) = golden_section(
                |x| s.leakage(pre, i, p_e, phi0 * x),
                0.0,
                s_max,
                GOLDEN_STEPS,
            );
            // (mask_one kept it only below the bound at zero.)
            if golden.min(at_zero.value) > grid + 0.02 * range.abs() {
                golden_worse += 1;
            }
            if found > grid + 0.02 * range.abs() {
                worse += 1;
            }
        }
    });
    assert!(
        slopes > 1000 && searches > 100,
        "{slopes} slopes, {searches} searches"
    );
    // Measured: 52 of 908 (golden section: 90).
    assert!(
        worse <= golden_worse && worse * 12 <= searches,
        "{worse} (golden section: {golden_worse}) of {searches} searches more than 2 % above the grid"
    );
}

#[test]
fn the_triangle_bound_is_never_below_the_certificate() {
    // Schedule::leakage_quick and quick_leakage skip certificates where they pass: they must
    // be upper bounds on the trust-region certificate, in the Gram basis (random masks and AN
    // powers on real schedules) and for random vectors.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(31);
    let (mut checked, mut tight) = (0, 0);
    for_each_schedule(0..30, &[1e-3, 1e-2, 5e-2, 0.2], |seed, k, pre, mut s| {
        let p_e0 = s.an_power(pre);
        for i in 0..k {
            for _ in 0..10 {
                let p_e = p_e0 * rng.gen_range(0.0..1.0);
                let r = rng.gen_range(0.0..2.0) * (pre.gamma_core * p_e0).sqrt();
                s.mask[i] = Complex::from_polar(r, rng.gen_range(0.0..6.3));
                let exact = s.leakage(pre, i, p_e, Complex::new(0.0, 0.0));
                let quick = s.leakage_quick(pre, i, p_e);
                assert!(
                    quick >= exact - 1e-12 * exact.abs().max(1e-30),
                    "seed {seed} k {k} user {i}: {quick} < {exact}"
                );
                checked += 1;
                tight += usize::from(quick <= pre.leak_limit);
            }
            s.mask[i] = Complex::new(0.0, 0.0);
        }
    });
    assert!(
        checked > 1000 && tight > 0,
        "{checked} checked, {tight} passing"
    );
    for _ in 0..2000 {
        let (h, w, v) = (rv(&mut rng, 1.0), rv(&mut rng, 0.3), rv(&mut rng, 1.0));
        let (sigma, gamma) = (rng.gen_range(0.0..2.0), rng.gen_range(0.01..2.0));
        let b = worst_case_leakage(&h, sigma, &w, &v, gamma);
        let v2 = v.norm_squared();
        let quick = quick_leakage(
            (w.dotc(&h).norm(), w.norm_squared()),
            (v.dotc(&h).norm() / v2.sqrt(), gamma * v2),
            sigma,
        );
        // (|h| is not 1 here: the triangle bound holds for any h.)
        assert!(quick >= b.value - 1e-9 * b.scale, "{quick} < {}", b.value);
    }
}

/// The relieved design against the vectors: every served user's SINR, all interference
/// included, exactly at the design target; the relieved user's Gram-domain leakage certificate
/// equal to the vector certificate; its beam along x = (1 - alpha) c_h + alpha u_h (zero forcing
/// and the channel from the vectors, nalgebra's inverse), u_h^H x = 1 and |x| as the Gram domain
/// has it; the screen passed.
#[test]
fn relieved_beams_meet_the_sinrs_and_the_screen() {
    type Mat = SMatrix<Complex<f64>, { crate::params::M_TX }, K_MAX>;
    let mut relieved = 0;
    for seed in 0..600 {
        let p = problem(seed, [0.01, 0.05, 0.2][seed as usize % 3]);
        let mut pre = Prepared::zeroed();
        prepare(&p, &mut pre).unwrap();
        for k in 2..=pre.factor.valid.min(K_MAX) {
            let Some(mut s) = Schedule::new(&pre, k) else {
                continue;
            };
            let Screen::Rejects(i) = s.screen(&pre) else {
                continue;
            };
            if !s.relieve(&pre, i, &p.h) {
                continue;
            }
            let Some(p_e) = s.make_robust(&pre) else {
                continue;
            };
            let h = s.relief.user.unwrap();
            relieved += 1;
            assert!(
                s.screen(&pre) == Screen::Passes,
                "seed {seed} k {k}: relieved, yet the screen rejects"
            );
            let mut pc = Precoders::jam_only(&p.a_e, 0.0);
            assert!(s.beams(&pre, &p.h, &p.a_e, p_e, &mut pc));
            let target = sinr_target(&p.params) * (1.0 + SINR_DESIGN_MARGIN);
            for i in 0..k {
                let user = pre.order[i];
                let sinr = crate::channel::user_sinr(&p.h[user], user, &pc, p.params.noise_user);
                assert!(
                    (sinr / target - 1.0).abs() < 1e-8,
                    "seed {seed} k {k} user {i}: {sinr} vs {target}"
                );
            }
            let w = &pc.w[pre.order[h]];
            let b = worst_case_leakage(&pre.e, pre.sigma, w, &pc.w_e, pre.gamma_core);
            let exact = b.value + LEAKAGE_ROUNDING * b.scale;
            let gram = s.leakage(&pre, h, p_e, Complex::new(0.0, 0.0));
            assert!((gram - exact).abs() <= 1e-9 * b.scale, "{gram} vs {exact}");
            // Zero forcing from the vectors: nalgebra's inverse of U^H U (padded with the
            // identity past K~, so its leading block is G_K~^{-1}).
            let mut u = Mat::zeros();
            for c in 0..k {
                u.set_column(c, &p.h[pre.order[c]].scale(pre.inv[c]));
            }
            let mut g = u.adjoint() * u;
            for c in k..K_MAX {
                g[(c, c)] = Complex::new(1.0, 0.0);
            }
            let zf = u * g.try_inverse().unwrap();
            let (c_h, u_h) = (zf.column(h).into_owned(), u.column(h).into_owned());
            let x = c_h.scale(1.0 - s.relief.alpha) + u_h.scale(s.relief.alpha);
            let beam = w - pc.w_e.unscale(pc.w_e.norm()) * s.mask[h];
            let along = x.unscale(x.norm()).dotc(&beam);
            assert!((beam - x.unscale(x.norm()) * along).norm() < 1e-9 * beam.norm());
            assert!((u_h.dotc(&x) - Complex::new(1.0, 0.0)).norm() < 1e-9);
            assert!((x.norm() / s.relief.norm - 1.0).abs() < 1e-9);
        }
    }
    assert!(relieved >= 10, "{relieved} relieved schedules");
}

/// The acceptance test's C3 over the ball is what `C3_OVER_BALL` switches: on robust designs it
/// passes with and without it; with the ball tripled after the design, some designs fail with
/// it and pass without it (the SINRs still hold), and none passes with it that fails without it.
#[test]
fn the_acceptance_test_judges_the_ball_only_where_asked() {
    let (mut designs, mut switched) = (0, 0);
    for seed in 0..200 {
        let p = problem(seed, [0.01, 0.05][seed as usize % 2]);
        let mut pre = Prepared::zeroed();
        prepare(&p, &mut pre).unwrap();
        for k in 1..=pre.factor.valid.min(K_MAX) {
            let mut s = Schedule::zeroed();
            let Some(p_e) = robust_schedule(&pre, &p.h, k, &mut s) else {
                continue;
            };
            let mut pc = Precoders::jam_only(&p.a_e, 0.0);
            assert!(s.beams(&pre, &p.h, &p.a_e, p_e, &mut pc));
            designs += 1;
            assert!(accept::<f64, true>(&pre, &p.h, k, &pc), "seed {seed} k {k}");
            assert!(
                accept::<f64, false>(&pre, &p.h, k, &pc),
                "seed {seed} k {k}"
            );
            let mut wider = Prepared::zeroed();
            prepare(&p, &mut wider).unwrap();
            wider.sigma = 3.0 * pre.sigma;
            wider.reach2 = (1.0 + wider.sigma) * (1.0 + wider.sigma);
            let (with, without) = (
                accept::<f64, true>(&wider, &p.h, k, &pc),
                accept::<f64, false>(&wider, &p.h, k, &pc),
            );
            assert!(
                without,
                "seed {seed} k {k}: the SINRs do not depend on the ball"
            );
            if !with {
                switched += 1;
                let leaks = (0..k).any(|i| {
                    let w = &pc.w[pre.order[i]];
                    let b = worst_case_leakage(&wider.e, wider.sigma, w, &pc.w_e, wider.gamma_core);
                    b.value > wider.leak_limit
                });
                assert!(
                    leaks,
                    "seed {seed} k {k}: refused, yet no user leaks over the ball"
                );
            }
        }
    }
    assert!(designs >= 1000, "{designs} designs");
    assert!(
        switched >= 100,
        "{switched} designs refused over the tripled ball"
    );
}

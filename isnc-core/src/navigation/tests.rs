//! Unit tests of the navigator.
use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn still(q: Vector3<f64>) -> OwnState<f64> {
    OwnState {
        q,
        v: Vector3::zeros(),
    }
}

fn far_eve() -> [Vector3<f64>; L_MAX] {
    [Vector3::new(-1e4, -1e4, 75.0); L_MAX]
}

fn nav(l: usize) -> Navigator<f64> {
    Navigator::new(NavConfig::paper(), l).unwrap()
}

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) {
    assert!((a - b).amax() <= tol, "{a:?} vs {b:?}");
}

#[test]
fn already_at_the_destination_stays() {
    let p = Params::<f64>::table_i();
    let own = still(Vector3::new(250.0, 250.0, 75.0));
    let plan = nav(5).plan(&p, &own, &own.q, &far_eve()).unwrap();
    assert!(plan.feasible);
    close(&plan.acceleration, &Vector3::zeros(), 0.0);
    assert_eq!(plan.objective, 0.0);
    assert_eq!(plan.iterations, 1);
}

#[test]
fn at_the_destination_with_speed_brakes_at_the_limit() {
    // a* = 2 (q - q - v) = (-20, 0, 0) -> clipped to -A_x = -4; ||v + a|| = 6 <= 30.
    let p = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(250.0, 250.0, 75.0),
        v: Vector3::new(10.0, 0.0, 0.0),
    };
    let plan = nav(1).plan(&p, &own, &own.q, &far_eve()).unwrap();
    assert!(plan.feasible);
    close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 1e-12);
    close(&plan.position, &Vector3::new(258.0, 250.0, 75.0), 1e-12);
    assert!((plan.objective - 8.0).abs() < 1e-12);
}

#[test]
fn at_full_speed_the_ball_stops_further_acceleration() {
    // v = V_max along x and the destination far ahead: C1 leaves a_x <= 0, so a = 0.
    let p = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(100.0, 250.0, 75.0),
        v: Vector3::new(30.0, 0.0, 0.0),
    };
    let dest = Vector3::new(450.0, 250.0, 75.0);
    let plan = nav(1).plan(&p, &own, &dest, &far_eve()).unwrap();
    assert!(plan.feasible);
    close(&plan.acceleration, &Vector3::zeros(), 1e-12);
    assert!((plan.objective - 320.0).abs() < 1e-9);
}

#[test]
fn at_a_wall_at_full_speed_brakes_and_pays_the_excursion() {
    // x = 490, v_x = 30 toward x_max = 500, L = 1: x[n] = 520 + a_x / 2 <= 500 needs
    // a_x <= -40: infeasible. The penalty slope omega_C3 c_0 = 5 exceeds the objective's
    // alpha = 0.5, so a = (-4, 0, 0): x[n] = 518, excursion 18 m, distance to (250, 250, 75)
    // 268 m, objective 268 + 10 * 18 = 448.
    let p = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(490.0, 250.0, 75.0),
        v: Vector3::new(30.0, 0.0, 0.0),
    };
    let dest = Vector3::new(250.0, 250.0, 75.0);
    let plan = nav(1).plan(&p, &own, &dest, &far_eve()).unwrap();
    assert!(!plan.feasible);
    assert_eq!(plan.mode, NavMode::Penalized);
    close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 1e-9);
    assert!((plan.objective - 448.0).abs() < 1e-7, "{}", plan.objective);
    assert!((plan.violations.c3 - 18.0).abs() < 1e-8);
    assert_eq!(plan.violations.c1, 0.0);
    assert_eq!(plan.violations.c2, 0.0);
}

#[test]
fn with_look_ahead_the_wall_is_seen_early() {
    // x = 400, v_x = 25, destination x = 490: a* = 2 (490 - 425) = 130. L = 5: coasting
    // reaches 525 at l = 4, x[n+4] = 525 + 12.5 a_x <= 500 needs a_x <= -2 (and l = 3 only
    // a_x <= 0): the plan brakes at -2. L = 1 only sees x[n] = 425 + a_x / 2 <= 500 and
    // accelerates at A_x = 4 (||v_b[n]|| = 29 <= 30).
    let p = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(400.0, 250.0, 75.0),
        v: Vector3::new(25.0, 0.0, 0.0),
    };
    let dest = Vector3::new(490.0, 250.0, 75.0);
    let plan = nav(5).plan(&p, &own, &dest, &far_eve()).unwrap();
    assert!(plan.feasible);
    close(&plan.acceleration, &Vector3::new(-2.0, 0.0, 0.0), 1e-12);
    let l1 = nav(1).plan(&p, &own, &dest, &far_eve()).unwrap();
    assert!(l1.feasible);
    close(&l1.acceleration, &Vector3::new(4.0, 0.0, 0.0), 1e-12);
}

#[test]
fn e_uav_five_metres_ahead_is_penalized() {
    // E-UAV static 5 m ahead in x, I-UAV at rest, destination = own position (a* = 0).
    // C4 restriction: axis x, sign -: x[n] <= 245 needs a_x <= -10 < -A_x: infeasible.
    // Fallback: slope omega_C4 c_0 = 50 > alpha: a = (-4, 0, 0), x[n] = 248, separation 7,
    // objective 0.5 * 4 + 100 * 3 = 302.
    let p = Params::<f64>::table_i();
    let own = still(Vector3::new(250.0, 250.0, 75.0));
    let eve = [Vector3::new(255.0, 250.0, 75.0); L_MAX];
    let plan = nav(1).plan(&p, &own, &own.q, &eve).unwrap();
    assert_eq!(plan.mode, NavMode::Penalized);
    close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 1e-9);
    assert!((plan.objective - 302.0).abs() < 1e-7, "{}", plan.objective);
    assert!((plan.violations.c4 - 3.0).abs() < 1e-9);
}

#[test]
fn e_uav_ahead_beyond_reach_of_the_restriction_is_avoided() {
    // E-UAV 12 m ahead, static; destination on it (a* = 2 * 12 = 24 along x). The coasting C4
    // choice (axis x, sign -) asks x[n+l] <= 252: a_x <= 2 / c_l for c_l = 0.5, 2, 4.5 (L = 3),
    // so a = (4/9, 0, 0), 11.78 m short. Passing beside it is better: the choice takes +y
    // (y[n+l] >= 260: a_y >= 10 / c_l, binding at l = 2: 20/9) and a_x = 1 (x[n+2] <= 262 + ...
    // within C2); the plan is strict and the best of all 6^3 combinations (brute force).
    let p = Params::<f64>::table_i();
    let own = still(Vector3::new(250.0, 250.0, 75.0));
    let eve = [Vector3::new(262.0, 250.0, 75.0); L_MAX];
    let plan = nav(3).plan(&p, &own, &eve[0], &eve).unwrap();
    assert!(plan.feasible);
    assert!(plan.violations.c4 <= 0.0);
    let coasting = 11.0 + 7.0 / 9.0; // 262 - (250 + 0.5 * 4/9)
    assert!(plan.objective < coasting - 0.2, "{plan:?}");
    let mut problem = Problem::new(&p, &own, &eve[0], 3);
    problem.constrain(&p, &own, &eve[..3], nav(3).config());
    let mut best = f64::INFINITY;
    for i in 0..216 {
        let choice = [
            HalfSpace::ALL[i % 6],
            HalfSpace::ALL[(i / 6) % 6],
            HalfSpace::ALL[i / 36],
        ];
        let (lo, hi) = problem.strict_box(&choice);
        if (0..3).any(|k| lo[k] > hi[k]) {
            continue;
        }
        // The ball is inactive here (at rest, |a| <= 4.5 << V_max / delta).
        let a = clip(&problem.a_star, &lo, &hi);
        if (a - problem.c).norm_squared() <= problem.r2 {
            best = best.min(problem.alpha * (a - problem.a_star).norm());
        }
    }
    assert!(
        (plan.objective - best).abs() < 1e-9,
        "{} vs {best}",
        plan.objective
    );
}

#[test]
fn overspeed_beyond_braking_authority_brakes() {
    let p = Params::<f64>::table_i();
    let own = OwnState {
        q: Vector3::new(250.0, 250.0, 75.0),
        v: Vector3::new(40.0, 0.0, 0.0),
    };
    let plan = nav(1).plan(&p, &own, &own.q, &far_eve()).unwrap();
    assert_eq!(plan.mode, NavMode::Braking);
    close(&plan.acceleration, &Vector3::new(-4.0, 0.0, 0.0), 0.0);
    assert!((plan.violations.c1 - 6.0).abs() < 1e-12);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let p = Params::<f64>::table_i();
    let own = still(Vector3::new(250.0, 250.0, 75.0));
    let mut bad = own;
    bad.v.y = f64::NAN;
    assert_eq!(
        nav(1).plan(&p, &bad, &own.q, &far_eve()),
        Err(Error::NonFinite {
            what: "own velocity"
        })
    );
    assert!(matches!(
        nav(5).plan(&p, &own, &own.q, &far_eve()[..4]),
        Err(Error::InvalidParameter { field: "eve", .. })
    ));
    assert!(matches!(
        Navigator::new(NavConfig::<f64>::paper(), 9),
        Err(Error::InvalidParameter {
            field: "look_ahead",
            ..
        })
    ));
    let mut c = NavConfig::<f32>::paper();
    c.omega_c4 = -1.0;
    assert!(matches!(
        Navigator::new(c, 5),
        Err(Error::InvalidParameter {
            field: "omega_c4",
            ..
        })
    ));
}

fn random_case(rng: &mut ChaCha8Rng) -> (OwnState<f64>, Vector3<f64>, [Vector3<f64>; L_MAX]) {
    let p = Params::<f64>::table_i();
    let u = |rng: &mut ChaCha8Rng, lo: f64, hi: f64| rng.gen_range(lo..hi);
    let q = Vector3::from_fn(|i, _| u(rng, p.q_min[i] - 5.0, p.q_max[i] + 5.0));
    let v = loop {
        let v = Vector3::from_fn(|_, _| u(rng, -30.0, 30.0));
        if v.norm() <= 30.0 {
            break v;
        }
    };
    let dest = Vector3::from_fn(|i, _| u(rng, p.q_min[i], p.q_max[i]));
    let qe = q + Vector3::from_fn(|_, _| u(rng, -25.0, 25.0));
    let ve = Vector3::from_fn(|_, _| u(rng, -10.0, 10.0));
    let eve = core::array::from_fn(|l| qe + ve * (l + 1) as f64);
    (OwnState { q, v }, dest, eve)
}

/// Brute force: the penalized objective never beats the solver at random points of
/// C1 ∩ C2, nor at points near the solution (local optimality, hence global: convex).
#[test]
fn fallback_is_optimal_against_sampling() {
    let p = Params::<f64>::table_i();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    for case in 0..4000 {
        let (own, dest, eve) = random_case(&mut rng);
        let l = 1 + case % L_MAX;
        let n = nav(l);
        let plan = n.plan(&p, &own, &dest, &eve).unwrap();
        if plan.mode != NavMode::Penalized {
            continue;
        }
        checked += 1;
        let mut problem = Problem::new(&p, &own, &dest, l);
        problem.constrain(&p, &own, &eve[..l], n.config());
        let f0 = problem.penalized_objective(&plan.acceleration);
        for k in 0..400 {
            let spread = if k < 200 { 1e-3 } else { 4.0 };
            let a = clip(
                &(plan.acceleration + Vector3::from_fn(|_, _| rng.gen_range(-spread..spread))),
                &-p.a_max,
                &p.a_max,
            );
            if (own.v + a).norm() > p.v_max {
                continue;
            }
            let f = problem.penalized_objective(&a);
            assert!(
                // Within the fallback's budget of 100 evaluations.
                f >= f0 - 1e-9 * f0.max(1.0),
                "case {case}: {f} < {f0} at {a:?}: {plan:?}"
            );
        }
    }
    assert!(checked > 300, "only {checked} fallback cases");
}

/// The strict solution satisfies the projection's variational inequality:
/// (a* - a) . (b - a) <= 0 for feasible b.
#[test]
fn strict_solution_is_the_projection() {
    let p = Params::<f64>::table_i();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut checked = 0;
    for case in 0..4000 {
        let (own, dest, eve) = random_case(&mut rng);
        let l = 1 + case % L_MAX;
        let n = nav(l);
        let plan = n.plan(&p, &own, &dest, &eve).unwrap();
        if !plan.feasible {
            continue;
        }
        checked += 1;
        let mut problem = Problem::new(&p, &own, &dest, l);
        problem.constrain(&p, &own, &eve[..l], n.config());
        let (lo, hi) = problem.strict_box(&plan.c4);
        let a = plan.acceleration;
        for _ in 0..100 {
            let b = Vector3::from_fn(|i, _| rng.gen_range(lo[i]..=hi[i]));
            if (b - problem.c).norm_squared() > problem.r2 {
                continue;
            }
            let vi = (problem.a_star - a).dot(&(b - a));
            assert!(
                vi <= 1e-9 * (1.0 + problem.a_star.norm()),
                "case {case}: {vi}"
            );
        }
        assert!(plan.violations.c3 <= 1e-9 && plan.violations.c4 <= 1e-9);
    }
    assert!(checked > 1000, "only {checked} feasible cases");
}

#[test]
fn f32_agrees_with_f64() {
    let p = Params::<f64>::table_i();
    let p32 = p.cast::<f32>();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let c32 = |v: &Vector3<f64>| v.map(|x| x as f32);
    for case in 0..2000 {
        let (own, dest, eve) = random_case(&mut rng);
        let l = 1 + case % L_MAX;
        let plan = nav(l).plan(&p, &own, &dest, &eve).unwrap();
        let own32 = OwnState {
            q: c32(&own.q),
            v: c32(&own.v),
        };
        let eve32: [Vector3<f32>; L_MAX] = core::array::from_fn(|i| c32(&eve[i]));
        let n32 = Navigator::new(NavConfig::<f32>::paper(), l).unwrap();
        let plan32 = n32.plan(&p32, &own32, &c32(&dest), &eve32).unwrap();
        assert_eq!(plan.mode, plan32.mode, "case {case}");
        let rel = (plan32.objective as f64 - plan.objective).abs() / plan.objective.max(1.0);
        assert!(
            rel < 1e-4,
            "case {case}: objective {} vs {}: {plan32:?} {plan:?}",
            plan32.objective,
            plan.objective
        );
        if plan.feasible {
            let diff = (plan32.acceleration.map(f64::from) - plan.acceleration).amax();
            assert!(diff < 1e-2, "case {case}: {diff}");
        }
    }
}

/// Every plan stays within the documented evaluation bounds (NavPlan::iterations): the C4
/// choice at most 7 (1 + 6 L), the fallback at most `max_iterations` (100) more plus one
/// feasibility test; and fallbacks need far fewer on average.
#[test]
fn evaluations_stay_within_the_documented_bound() {
    let p = Params::<f64>::table_i();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut fallbacks, mut total) = (0u32, 0u32);
    for case in 0..4000 {
        let (own, dest, eve) = random_case(&mut rng);
        let l = 1 + case % L_MAX;
        let n = nav(l);
        let plan = n.plan(&p, &own, &dest, &eve).unwrap();
        let strict_bound = 7 * (1 + 6 * l as u32);
        let bound = match plan.mode {
            NavMode::Strict => strict_bound,
            _ => strict_bound + n.config().max_iterations + 1,
        };
        assert!(plan.iterations <= bound, "case {case}: {plan:?}");
        if plan.mode == NavMode::Penalized {
            fallbacks += 1;
            total += plan.iterations;
        }
    }
    assert!(fallbacks > 300);
    let mean = f64::from(total) / f64::from(fallbacks);
    assert!(mean < 40.0, "mean fallback evaluations {mean}");
}

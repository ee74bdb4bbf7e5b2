//! Navigation: properties of the core's plans over many random states, and the core against the
//! Clarabel reference (a short run of `isnc check navigation` in both precisions).

use isnc_core::navigation::{NavConfig, NavMode, NavPlan, Navigator};
use isnc_core::params::Params;
use isnc_core::state::OwnState;
use isnc_core::{Real, L_MAX};
use isnc_host::reference::navigation_check::check;
use nalgebra::Vector3;
use proptest::prelude::*;

/// A random slot: own position near the box (up to 20 m outside, where a fallback slot may have
/// left it), velocity in the C1 ball, destination in the box, E-UAV near or far with a constant
/// velocity, look-ahead 1 ..= L_MAX.
#[derive(Debug, Clone)]
struct Slot {
    q: [f64; 3],
    v: [f64; 3],
    dest: [f64; 3],
    eve: [f64; 3],
    eve_v: [f64; 3],
    look_ahead: usize,
}

fn unit3() -> impl Strategy<Value = [f64; 3]> {
    prop::array::uniform3(0.0f64..=1.0)
}

fn slot() -> impl Strategy<Value = Slot> {
    (
        unit3(),
        prop::array::uniform3(-1.0f64..=1.0),
        unit3(),
        prop::array::uniform3(-1.0f64..=1.0),
        any::<bool>(),
        prop::array::uniform3(-1.0f64..=1.0),
        1..=L_MAX,
    )
        .prop_map(|(q, v, dest, e, near, ev, look_ahead)| {
            let p = Params::<f64>::table_i();
            let lerp = |u: f64, i: usize, pad: f64| {
                p.q_min[i] - pad + u * (p.q_max[i] - p.q_min[i] + 2.0 * pad)
            };
            let q = [
                lerp(q[0], 0, 20.0),
                lerp(q[1], 1, 20.0),
                lerp(q[2], 2, 20.0),
            ];
            let mut v = Vector3::from(v) * p.v_max;
            if v.norm() > p.v_max {
                v *= p.v_max / v.norm();
            }
            let dest = [
                lerp(dest[0], 0, 0.0),
                lerp(dest[1], 1, 0.0),
                lerp(dest[2], 2, 0.0),
            ];
            let spread = if near { 2.0 * p.d_min } else { 500.0 };
            let eve = [
                q[0] + spread * e[0],
                q[1] + spread * e[1],
                q[2] + spread * e[2],
            ];
            Slot {
                q,
                v: v.into(),
                dest,
                eve,
                eve_v: [10.0 * ev[0], 10.0 * ev[1], 10.0 * ev[2]],
                look_ahead,
            }
        })
}

struct Planned<T> {
    params: Params<T>,
    own: OwnState<T>,
    eve: [Vector3<T>; L_MAX],
    plan: NavPlan<T>,
}

fn plan<T: Real>(s: &Slot) -> Planned<T> {
    let c = |x: &[f64; 3]| Vector3::new(T::lit(x[0]), T::lit(x[1]), T::lit(x[2]));
    let params = Params::<f64>::table_i().cast::<T>();
    let own = OwnState {
        q: c(&s.q),
        v: c(&s.v),
    };
    let (q_e, v_e) = (c(&s.eve), c(&s.eve_v));
    let eve = core::array::from_fn(|l| q_e + v_e * (T::lit((l + 1) as f64) * params.slot_s));
    let nav = Navigator::new(NavConfig::<T>::paper(), s.look_ahead).unwrap();
    let plan = nav.plan(&params, &own, &c(&s.dest), &eve).unwrap();
    Planned {
        params,
        own,
        eve,
        plan,
    }
}

/// C1 and C2 for every plan; C3, printed C4 over the horizon for strict plans. `rel` is the
/// rounding tolerance relative to V_max, `metres` the one on positions.
fn check_plan<T: Real>(s: &Slot, rel: f64, metres: f64) -> Result<(), TestCaseError> {
    let Planned {
        params: p,
        own,
        eve,
        plan,
    } = plan::<T>(s);
    let a = plan.acceleration;
    prop_assert!(
        plan.mode != NavMode::Braking,
        "speed within V_max never brakes"
    );
    for i in 0..3 {
        prop_assert!(a[i].abs() <= p.a_max[i], "C2 axis {i}: {a:?}");
    }
    let speed = (own.v + a * p.slot_s).norm().to_f64();
    prop_assert!(
        speed <= p.v_max.to_f64() * (1.0 + rel),
        "C1: speed {speed} > V_max"
    );
    if plan.feasible {
        for (l, q_e) in eve.iter().take(s.look_ahead).enumerate() {
            let t = T::lit((l + 1) as f64) * p.slot_s;
            let q = own.q + own.v * t + a * (t * t * T::lit(0.5));
            for i in 0..3 {
                prop_assert!(
                    q[i].to_f64() >= p.q_min[i].to_f64() - metres
                        && q[i].to_f64() <= p.q_max[i].to_f64() + metres,
                    "C3 at l = {l}, axis {i}: {}",
                    q[i].to_f64()
                );
            }
            let sep = (q - q_e).amax().to_f64();
            prop_assert!(
                sep >= p.d_min.to_f64() - metres,
                "C4 at l = {l}: separation {sep}"
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 100_000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn constraints_hold_f64(s in slot()) {
        check_plan::<f64>(&s, 1e-12, 1e-9)?;
    }

    #[test]
    fn constraints_hold_f32(s in slot()) {
        check_plan::<f32>(&s, 1e-6, 1e-3)?;
    }
}

#[test]
fn core_agrees_with_clarabel_f64() {
    let p = Params::<f64>::table_i();
    let s = check::<f64>(&p, 1000, 42).unwrap();
    assert!(s.passes::<f64>(), "{}", s.line());
    // L = 1: the core's choice is the best of Clarabel's six half-space problems.
    assert!(s.l1_samples > 80 && s.l1_disagreements == 0, "{s:?}");
    assert!(s.max_l1_obj_gap < 1e-6, "{}", s.line());
    // The fallback's budget (strict search included: at most 7 (1 + 6 L) + 101).
    assert!(
        s.max_fallback_iterations <= 7 * (1 + 6 * 8) + 101,
        "{}",
        s.line()
    );
    assert!(s.both_feasible > 200 && s.both_infeasible > 200, "{s:?}");
    assert!(s.max_penalized_obj_gap < 1e-6, "{}", s.line());
}

#[test]
fn core_agrees_with_clarabel_f32() {
    let p = Params::<f64>::table_i();
    let s = check::<f32>(&p, 1000, 43).unwrap();
    assert!(s.passes::<f32>(), "{}", s.line());
    assert!(s.max_penalized_obj_gap < 1e-3, "{}", s.line());
}

/// Feasibility at the boundary. Along v -> s v (s in [0, 1]) of "toward a wall" states, find
/// by bisection the states whose exact feasibility margin
/// ([`NavProblem::feasibility_margin`], m/s^2) is +-m for m = 1e-3, 1e-5, 1e-7, 1e-9, and
/// require the core in f64 to follow the margin's sign at every level, the core in f32 (inputs
/// rounded to f32) at 1e-3, and Clarabel at |m| >= 1e-5 (its infeasibility detection works at
/// ~1e-8 relative tolerances). The misses below those levels are printed.
#[test]
fn feasibility_agrees_near_the_boundary() {
    use isnc_host::reference::navigation::NavProblem;
    use isnc_host::reference::navigation_check::{sample, StateKind};
    use rand::SeedableRng;
    let p = Params::<f64>::table_i();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let scaled = |pr: &NavProblem, s: f64| {
        let mut q = pr.clone();
        q.own.v *= s;
        q
    };
    let core_feasible = |pr: &NavProblem| {
        let nav = Navigator::new(NavConfig::<f64>::paper(), pr.look_ahead()).unwrap();
        nav.plan(&pr.params, &pr.own, &pr.destination, &pr.eve)
            .unwrap()
            .feasible
    };
    let core32_feasible = |pr: &NavProblem| {
        let c = |v: &Vector3<f64>| v.map(|x| x as f32);
        let nav = Navigator::new(NavConfig::<f32>::paper(), pr.look_ahead()).unwrap();
        let own = OwnState {
            q: c(&pr.own.q),
            v: c(&pr.own.v),
        };
        let eve: Vec<_> = pr.eve.iter().map(c).collect();
        nav.plan(&pr.params.cast(), &own, &c(&pr.destination), &eve)
            .unwrap()
            .feasible
    };
    let (mut cases, mut jumps) = (0, 0);
    let (mut clarabel_small, mut f32_small) = ([0usize; 2], [0usize; 3]);
    for _ in 0..400 {
        let pr = sample(&mut rng, &p, StateKind::TowardWall, 1 + cases % L_MAX);
        if scaled(&pr, 0.0).feasibility_margin() <= 0.0 || pr.feasibility_margin() >= 0.0 {
            continue;
        }
        cases += 1;
        for m in [1e-3, 1e-5, 1e-7, 1e-9] {
            for target in [m, -m] {
                // margin(0) > 0 > margin(1): bisect margin(s) = target.
                let (mut lo, mut hi) = (0.0, 1.0);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if scaled(&pr, mid).feasibility_margin() > target {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let q = scaled(&pr, if target > 0.0 { lo } else { hi });
                let margin = q.feasibility_margin();
                assert!(margin.signum() == target.signum(), "{margin} vs {target}");
                if margin.abs() > 10.0 * m {
                    // The margin jumps here: the C4 restriction's axis switches at a tie of the
                    // largest coasting separation. Not a boundary of a fixed problem.
                    jumps += 1;
                    continue;
                }
                assert_eq!(core_feasible(&q), margin > 0.0, "core at margin {margin:e}");
                let f32_ok = core32_feasible(&q) == (margin > 0.0);
                match m {
                    1e-3 => assert!(f32_ok, "f32 core at margin {margin:e}"),
                    _ if !f32_ok => {
                        f32_small[[1e-5, 1e-7, 1e-9].iter().position(|x| *x == m).unwrap_or(2)] += 1
                    }
                    _ => {}
                }
                // Near the boundary Clarabel may also stop with a numerical error: no verdict.
                let clarabel = q.solve_strict().map(|s| s.is_some());
                if m >= 1e-5 {
                    let verdict = clarabel.unwrap_or_else(|e| panic!("margin {margin:e}: {e}"));
                    assert_eq!(verdict, margin > 0.0, "Clarabel at margin {margin:e}");
                } else if clarabel.map_or(true, |c| c != (margin > 0.0)) {
                    clarabel_small[usize::from(m < 1e-8)] += 1;
                }
            }
        }
        if cases == 60 {
            break;
        }
    }
    assert!(cases >= 50, "only {cases} boundary cases");
    assert!(jumps < cases, "{jumps} jumps in {cases} cases");
    eprintln!(
        "boundary: {cases} cases ({jumps} levels skipped at jumps); Clarabel wrong or undecided at |margin| = 1e-7: {} and 1e-9: {} \
         (of {} states each)",
        clarabel_small[0],
        clarabel_small[1],
        2 * cases
    );
    eprintln!(
        "boundary: f32 core wrong at |margin| = 1e-5: {}, 1e-7: {}, 1e-9: {}",
        f32_small[0], f32_small[1], f32_small[2]
    );
}

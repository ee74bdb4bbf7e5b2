//! Cost of one navigation plan of the core, L = 1 and L = 5, f32 and f64: averaged over 256
//! states of `isnc check navigation`'s sampler (inside, on a face, near the E-UAV, toward a wall)
//! whose strict problem is feasible (`strict`), and over 256 whose is not (`fallback`); and the
//! worst case, a fallback with C1 active (both bisections run). Criterion's throughput is plans
//! per second.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use isnc_core::navigation::{NavConfig, Navigator};
use isnc_core::params::Params;
use isnc_core::state::OwnState;
use isnc_core::Real;
use isnc_host::reference::navigation::NavProblem;
use isnc_host::reference::navigation_check::{sample, KINDS};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

const STATES: usize = 256;

struct Case<T> {
    own: OwnState<T>,
    destination: Vector3<T>,
    eve: Vec<Vector3<T>>,
}

/// Up to `STATES` states whose plan is strict (`strict`) or a fallback, drawn from the check's
/// sampler (seed 7).
fn cases<T: Real>(params: &Params<f64>, l: usize, strict: bool) -> Vec<Case<T>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let p = params.cast::<T>();
    let nav = Navigator::new(NavConfig::<T>::paper(), l).unwrap();
    (0..20 * STATES)
        .map(|i| convert::<T>(&sample(&mut rng, params, KINDS[i % KINDS.len()], l)))
        .filter(|c| {
            nav.plan(&p, &c.own, &c.destination, &c.eve)
                .is_ok_and(|plan| plan.feasible == strict)
        })
        .take(STATES)
        .collect()
}

fn convert<T: Real>(pr: &NavProblem) -> Case<T> {
    let c = |v: &Vector3<f64>| v.map(T::lit);
    Case {
        own: OwnState {
            q: c(&pr.own.q),
            v: c(&pr.own.v),
        },
        destination: c(&pr.destination),
        eve: pr.eve.iter().map(c).collect(),
    }
}

fn bench_precision<T: Real>(c: &mut Criterion, name: &str) {
    let params = Params::<f64>::table_i();
    let p = params.cast::<T>();
    let mut group = c.benchmark_group(format!("navigation/{name}"));
    group
        .sample_size(30)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for l in [1, 5] {
        let nav = Navigator::new(NavConfig::<T>::paper(), l).unwrap();
        for (kind, strict) in [("strict", true), ("fallback", false)] {
            let set = cases::<T>(&params, l, strict);
            group.throughput(Throughput::Elements(set.len() as u64));
            group.bench_with_input(BenchmarkId::new(kind, format!("L{l}")), &set, |b, set| {
                b.iter(|| {
                    for case in set {
                        black_box(nav.plan(&p, &case.own, &case.destination, &case.eve).ok());
                    }
                })
            });
        }
    }
    // Worst case: flying at V_max along the x wall too close to it in y, destination far ahead
    // in x: C3 is violated whatever a does (fallback) and C1 binds (both root searches run).
    let worst = NavProblem {
        params,
        own: OwnState {
            q: Vector3::new(100.0, 498.0, 75.0),
            v: Vector3::new(29.0, 7.0, 0.0),
        },
        destination: Vector3::new(480.0, 250.0, 75.0),
        eve: vec![Vector3::new(-1e3, -1e3, 75.0); 5],
        omega_c3: 10.0,
        omega_c4: 100.0,
        c4: None,
    };
    let case = convert::<T>(&worst);
    let nav = Navigator::new(NavConfig::<T>::paper(), 5).unwrap();
    let plan = nav
        .plan(&p, &case.own, &case.destination, &case.eve)
        .unwrap();
    eprintln!(
        "navigation/{name}/fallback_with_c1/L5: mode {:?}, {} evaluations",
        plan.mode, plan.iterations
    );
    group.throughput(Throughput::Elements(1));
    group.bench_function(BenchmarkId::new("fallback_with_c1", "L5"), |b| {
        b.iter(|| black_box(nav.plan(&p, &case.own, &case.destination, &case.eve).ok()))
    });
    group.finish();
}

fn navigation(c: &mut Criterion) {
    bench_precision::<f32>(c, "f32");
    bench_precision::<f64>(c, "f64");
}

criterion_group!(benches, navigation);
criterion_main!(benches);

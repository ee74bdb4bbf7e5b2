//! Per-slot cost of the robust resource allocation: the core allocator at K = 10 (f32 as on
//! board, and f64) and one reference slot (2 cores): the default search (the main SDP only on
//! the schedules that can still win) and every feasible schedule (the paper's K + 1 problems).
//!
//! `cargo bench --bench allocation` (the reference slot takes seconds per sample).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use isnc_core::allocation::allocate;
use isnc_host::reference::sdp::{solve_slot, Schedules, SdpSettings};
use isnc_host::scenario::Scenario;
use isnc_host::sim::slots::paper_slots;
use std::path::Path;
use std::time::Duration;

fn problems() -> Vec<isnc_core::allocation::SlotProblem<f64>> {
    let s = Scenario::preset("paper").expect("paper scenario");
    paper_slots(&s, 12, 1, &isnc_host::sim::schemes::ISNC)
        .expect("slots")
        .iter()
        .map(|l| l.file.to_problem(Path::new("bench")).expect("slot"))
        .collect()
}

fn core(c: &mut Criterion) {
    let ps = problems();
    assert_eq!(ps[0].params.users, 10);
    let p32: Vec<_> = ps.iter().map(|p| p.cast::<f32>()).collect();
    let mut g = c.benchmark_group("core_allocation_k10");
    g.bench_function("f32_12_slots", |b| {
        b.iter(|| {
            for p in &p32 {
                black_box(allocate(black_box(p)).expect("allocation"));
            }
        })
    });
    g.bench_function("f64_12_slots", |b| {
        b.iter(|| {
            for p in &ps {
                black_box(allocate(black_box(p)).expect("allocation"));
            }
        })
    });
    g.finish();
}

fn reference(c: &mut Criterion) {
    let ps = problems();
    let mut g = c.benchmark_group("reference_slot");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(60));
    g.warm_up_time(Duration::from_secs(1));
    let search = SdpSettings::default();
    g.bench_function("search", |b| {
        b.iter(|| black_box(solve_slot(black_box(&ps[1]), &search).expect("slot")))
    });
    let all = SdpSettings {
        schedules: Schedules::All,
        ..search
    };
    g.bench_function("all_schedules", |b| {
        b.iter(|| black_box(solve_slot(black_box(&ps[1]), &all).expect("slot")))
    });
    g.finish();
}

criterion_group!(benches, core, reference);
criterion_main!(benches);

//! Per-slot cost on the host: each stage of the pipeline and the whole slot, in `f32` (the
//! firmware's arithmetic) and `f64`, on slot 100 of the paper scenario's recorded `isnc track`
//! run (an accepted echo). K = 10 users; the current stages do not depend on K or on the
//! look-ahead L (= 5 once navigation is in the pipeline).
//!
//! `cargo bench --bench slot` (a few seconds per benchmark). The firmware's instruction counts
//! of the same stages come from `isnc firmware-report`.
//!
//! The reference slot (Clarabel navigation SOCP + robust allocation SDP) joins these once those
//! stages are in the pipeline; the ratio reference / core is then read off the two figures.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use isnc_core::pipeline::{an_beam, Pipeline, Unmetered};
use isnc_core::recording::SlotInput;
use isnc_core::state::OwnState;
use isnc_core::Real;
use isnc_host::recording::Recording;
use isnc_host::scenario::Scenario;
use isnc_host::track::TrackOptions;
use std::hint::black_box;
use std::time::Duration;

/// The slot benchmarked (1-based).
const SLOT: usize = 100;

fn recording() -> Recording {
    let sc = Scenario::preset("paper").expect("paper scenario");
    let opts = TrackOptions {
        chase: sc.params.chase,
        seed: sc.seed,
        look_ahead: 5,
    };
    Recording::record(&sc, opts).expect("record").0
}

/// The pipeline after slots 1..SLOT-1 and the input of slot SLOT.
fn at_slot<T: Real>(rec: &Recording) -> (Pipeline<T>, SlotInput) {
    let mut p = Pipeline::<T>::new(&rec.header).expect("pipeline");
    for s in &rec.slots[..SLOT - 1] {
        p.run_slot(s, &mut Unmetered);
    }
    (p, rec.slots[SLOT - 1])
}

fn own<T: Real>(s: &SlotInput) -> OwnState<T> {
    OwnState {
        q: s.own.q.map(|x| T::lit(f64::from(x))),
        v: s.own.v.map(|x| T::lit(f64::from(x))),
    }
}

fn stages<T: Real>(c: &mut Criterion, rec: &Recording, label: &str) {
    let (pipeline, input) = at_slot::<T>(rec);
    let own = own::<T>(&input);
    let echo = input.echo.map(|z| z.map(|x| T::lit(f64::from(x))));
    let params = *pipeline.params();
    let tracker = *pipeline.tracker();
    let mut predicted = tracker;
    predicted.predict();
    let beam = an_beam(&params, predicted.predicted(), &own);

    let mut g = c.benchmark_group(format!("slot/{label}"));
    g.bench_function("predict", |b| {
        b.iter_batched(
            || tracker,
            |mut t| {
                t.predict();
                t
            },
            BatchSize::SmallInput,
        )
    });
    g.bench_function("wiretap", |b| {
        b.iter(|| an_beam(black_box(&params), black_box(predicted.predicted()), &own))
    });
    g.bench_function("update", |b| {
        b.iter_batched(
            || predicted,
            |mut t| {
                let r = t.update(&params, echo.as_ref(), &own, &beam.w_e);
                (t, r)
            },
            BatchSize::SmallInput,
        )
    });
    g.bench_function("whole slot", |b| {
        b.iter_batched(
            || pipeline,
            |mut p| {
                let d = p.run_slot(black_box(&input), &mut Unmetered);
                (p, d)
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let rec = recording();
    stages::<f32>(c, &rec, "f32");
    stages::<f64>(c, &rec, "f64");
}

criterion_group! {
    name = slot;
    config = Criterion::default()
        .sample_size(50)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = benches
}
criterion_main!(slot);

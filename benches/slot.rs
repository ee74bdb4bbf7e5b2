//! Per-slot cost on the host: each stage of the pipeline ([`isnc_core::pipeline`]; the stages are
//! [`isnc_core::onboard::Onboard`]'s methods) and the whole slot, in `f32` (the firmware's
//! arithmetic) and `f64`, on slot 100 of the paper scenario's recorded closed-loop ISNC run
//! (lambda = 0.5, L = 5, core allocator, K = 10 users), and the reference allocation of the same
//! slot (the paper's SDP: `isnc_host::reference::sdp::solve_slot`) for the ratio
//! reference / core.
//!
//! `cargo bench --bench slot` (small samples; the SDP takes 0.5-1.4 s per slot). The
//! firmware's instruction counts of the same stages come from `isnc firmware-report`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use isnc_core::allocation::{self, SlotProblem};
use isnc_core::onboard::{Onboard, WiretapPrediction};
use isnc_core::pipeline::Unmetered;
use isnc_core::recording::{Replay, SlotInput};
use isnc_core::state::OwnState;
use isnc_core::Real;
use isnc_host::reference::sdp::{solve_slot, SdpSettings};
use isnc_host::scenario::Scenario;
use isnc_host::sim::recording::{flight_config, Recording};
use std::hint::black_box;
use std::time::Duration;

/// The slot benchmarked (1-based).
const SLOT: usize = 100;

fn recording() -> Recording {
    let sc = Scenario::preset("paper").expect("paper scenario");
    let cfg = flight_config(&sc, 0.5, sc.seed);
    Recording::record(&sc, &cfg).expect("record").recording
}

/// The pipeline after slots 1..SLOT-1 and the input of slot SLOT.
fn at_slot<T: Real>(rec: &Recording) -> (Replay<T>, SlotInput) {
    let mut p = Replay::<T>::new(&rec.header).expect("pipeline");
    for s in &rec.slots[..SLOT - 1] {
        p.run_slot(s, &mut Unmetered);
    }
    (p, rec.slots[SLOT - 1])
}

/// The stages' inputs at the pipeline's slot: the on-board state after the prediction, the
/// planned own state, the wiretap prediction, sigma_h^2 and the allocation problem.
struct Planned<T: Real> {
    predicted: Onboard<T>,
    own: OwnState<T>,
    wiretap: WiretapPrediction<T>,
    sigma_h2: T,
    problem: SlotProblem<T>,
}

fn planned<T: Real>(pipeline: &Replay<T>) -> Planned<T> {
    let mut predicted = *pipeline.onboard();
    predicted.predict();
    let nav = predicted.navigate(pipeline.own_prev()).expect("navigate");
    let own = OwnState {
        q: nav.position,
        v: nav.velocity,
    };
    let wiretap = predicted.wiretap(&own.q).expect("wiretap");
    let sigma_h2 = predicted.bound(&own.q).expect("bound");
    let info = predicted.information(&own).expect("information");
    let mut problem = SlotProblem::zeroed(*predicted.params());
    predicted
        .problem_into(&own, &wiretap, sigma_h2, info, &mut problem)
        .expect("problem");
    Planned {
        predicted,
        own,
        wiretap,
        sigma_h2,
        problem,
    }
}

fn stages<T: Real>(c: &mut Criterion, rec: &Recording, label: &str) {
    let (pipeline, input) = at_slot::<T>(rec);
    let own_rec: OwnState<T> = input.own.cast();
    let echo = input.echo.map(|z| z.map(isnc_core::cast));
    let own_prev = *pipeline.own_prev();
    let onboard: Onboard<T> = *pipeline.onboard();
    let Planned {
        predicted,
        own: planned,
        wiretap,
        sigma_h2: sigma,
        problem,
    } = planned(&pipeline);
    let alloc = allocation::allocate(&problem).expect("allocate");
    let w_e = alloc.precoders.w_e;

    let mut g = c.benchmark_group(format!("slot/{label}"));
    g.bench_function("predict", |b| {
        b.iter_batched(
            || onboard,
            |mut o| {
                o.predict();
                o
            },
            BatchSize::SmallInput,
        )
    });
    g.bench_function("navigate", |b| {
        b.iter(|| predicted.navigate(black_box(&own_prev)))
    });
    g.bench_function("wiretap", |b| {
        b.iter(|| predicted.wiretap(black_box(&planned.q)))
    });
    g.bench_function("bound", |b| {
        b.iter(|| predicted.bound(black_box(&planned.q)))
    });
    g.bench_function("allocate", |b| {
        b.iter(|| {
            let info = predicted.information(black_box(&planned))?;
            let mut p = SlotProblem::zeroed(*predicted.params());
            predicted.problem_into(&planned, &wiretap, sigma, info, &mut p)?;
            allocation::allocate(&p)
        })
    });
    g.bench_function("update", |b| {
        b.iter_batched(
            || predicted,
            |mut o| {
                let r = o.update(&own_rec, echo.as_ref(), &w_e);
                (o, r)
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

/// The reference allocation (SDP) of the same slot, f64.
fn reference(c: &mut Criterion, rec: &Recording) {
    let (pipeline, _) = at_slot::<f64>(rec);
    let problem = planned(&pipeline).problem;
    let settings = SdpSettings::default();
    let mut g = c.benchmark_group("slot/reference");
    g.sample_size(10);
    g.bench_function("allocate (SDP)", |b| {
        b.iter(|| solve_slot(black_box(&problem), &settings))
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let rec = recording();
    stages::<f32>(c, &rec, "f32");
    stages::<f64>(c, &rec, "f64");
    reference(c, &rec);
}

criterion_group! {
    name = slot;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = benches
}
criterion_main!(slot);

//! Cost of the on-board error bound (`isnc_core::bound`): the int8 network per slot, in f32 (the
//! flight computer's scalar) and f64, and the raw integer forward pass.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use isnc_core::bound::{error_bound, weights::NET, BoundInput, INPUTS};
use isnc_core::params::Params;
use nalgebra::{Matrix3, Vector3};

fn bench(c: &mut Criterion) {
    let p32 = Params::<f32>::table_i();
    let p64 = Params::<f64>::table_i();
    let (qe, cov, qb) = (
        Vector3::new(180.0f32, 320.0, 55.0),
        Matrix3::new(2.0f32, -1.2, 0.3, -1.2, 3.5, 0.1, 0.3, 0.1, 1.0),
        Vector3::new(250.0f32, 250.0, 75.0),
    );
    c.bench_function("bound/error_bound_f32", |b| {
        b.iter(|| {
            error_bound(
                black_box(&p32),
                black_box(&qe),
                black_box(&cov),
                black_box(&qb),
                BoundInput::Covariance,
            )
        })
    });
    let (qe, cov, qb) = (qe.cast::<f64>(), cov.cast::<f64>(), qb.cast::<f64>());
    c.bench_function("bound/error_bound_f64", |b| {
        b.iter(|| {
            error_bound(
                black_box(&p64),
                black_box(&qe),
                black_box(&cov),
                black_box(&qb),
                BoundInput::Covariance,
            )
        })
    });
    let x = [1234i16; INPUTS];
    c.bench_function("bound/int8_forward", |b| {
        b.iter(|| NET.accumulate(black_box(&x)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

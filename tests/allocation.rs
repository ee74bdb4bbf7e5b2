//! Cross-checks of the on-board allocator against the host's exact verifier.

use isnc_core::allocation::{allocate, worst_case_leakage, LEAKAGE_ROUNDING};
use isnc_core::array::Steering;
use isnc_host::commands::slot::{precoders_to_f64, to_f32};
use isnc_host::scenario::Scenario;
use isnc_host::slot_file::paper_slots;
use isnc_host::verify::{outer, verify, worst_case_quadratic, TOLERANCE};
use nalgebra::Complex;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

#[test]
fn core_allocations_pass_the_exact_verifier_in_f32_and_f64() {
    let s = Scenario::preset("paper").unwrap();
    let slots = paper_slots(&s, 96, 7).unwrap();
    let (mut served32, mut served64) = (0, 0);
    for (i, slot) in slots.iter().enumerate() {
        let p = slot.file.to_problem(Path::new("t")).unwrap();
        let a64 = allocate(&p).unwrap();
        let v = verify(&p, &a64.precoders, TOLERANCE);
        assert!(v.ok(), "slot {i} f64: {:?}", v.violations());
        assert!(
            (v.mse / a64.mse - 1.0).abs() < 1e-6,
            "slot {i}: verifier mse {} core mse {}",
            v.mse,
            a64.mse
        );
        let a32 = allocate(&to_f32(&p)).unwrap();
        let v = verify(&p, &precoders_to_f64(&a32.precoders), TOLERANCE);
        assert!(v.ok(), "slot {i} f32: {:?}", v.violations());
        served64 += a64.served;
        served32 += a32.served;
    }
    // The sweep includes hopeless slots (few served) and easy ones (all ten).
    assert!(served64 > 3 * 96 && served64 < 10 * 96, "{served64}");
    assert!(
        (served32 as i64 - served64 as i64).abs() <= 4,
        "{served32} vs {served64}"
    );
}

fn random_vec(rng: &mut ChaCha8Rng, s: f64) -> Steering<f64> {
    Steering::from_fn(|_, _| Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * s)
}

#[test]
fn core_leakage_bound_matches_the_exact_trust_region_maximum() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for case in 0..200 {
        let h = random_vec(&mut rng, 0.25);
        let w = random_vec(&mut rng, 0.02);
        // A third nearly parallel beams.
        let v = match case % 3 {
            0 => w * Complex::new(3.0, 0.5) + random_vec(&mut rng, 1e-4),
            _ => random_vec(&mut rng, 0.3),
        };
        let sigma = [0.0, 0.01, 0.3, 1.0, 3.0][case % 5] * h.norm();
        let gamma = 0.0069;
        let core = worst_case_leakage(&h, sigma, &w, &v, gamma);
        let a = outer(&w) - outer(&v) * Complex::new(gamma, 0.0);
        let exact = worst_case_quadratic(&a, &h, sigma);
        assert!(
            core.value >= exact.lower - 1e-9 * core.scale,
            "case {case}: core {} < exact {}",
            core.value,
            exact.lower
        );
        assert!(
            core.value <= exact.upper + 1e-6 * core.scale,
            "case {case}: core {} >> exact {}",
            core.value,
            exact.upper
        );
        // f32: still an upper bound once the rounding allowance is added.
        let c = |x: &Steering<f64>| x.map(|z| Complex::new(z.re as f32, z.im as f32));
        let b32 = worst_case_leakage(&c(&h), sigma as f32, &c(&w), &c(&v), gamma as f32);
        let allowance = LEAKAGE_ROUNDING * b32.scale as f64;
        assert!(
            b32.value as f64 + allowance >= exact.lower,
            "case {case}: f32 {} vs {}",
            b32.value,
            exact.lower
        );
    }
}

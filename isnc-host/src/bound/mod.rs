//! The channel-prediction error bound on the host (Section III-B): training data (eq.
//! TrainingData, with correlated covariances), the float model and its training with candle
//! (cargo feature `train`), the calibrated margin, quantization (int8 weights, int16
//! activations) and its export into `isnc-core` as Rust source, the held-out evaluation, and the
//! bound's size against the actual error in closed-loop runs (`size`). The on-board inference is
//! `isnc_core::bound`.
//!
//! Module layering (no cycles): `covariance` <- `data` <- `model` <- `quantize`, `margin` <-
//! `evaluation`, `export`; `training` (feature `train`) uses `data`, `model` and `quantize`, and
//! nothing uses it but `isnc train`; `size` reads finished runs only.

pub mod covariance;
pub mod curve;
pub mod data;
pub mod evaluation;
pub mod export;
pub mod margin;
pub mod model;
pub mod quantize;
#[cfg(feature = "train")]
pub mod training;

use std::path::{Path, PathBuf};

/// The workspace root (where `models/` and `isnc-core/` live).
pub fn workspace_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    root.canonicalize().unwrap_or(root)
}

#[cfg(test)]
mod tests {
    use super::model::FloatModel;
    use super::*;
    use isnc_core::bound::{error_bound_with, BoundInput};
    use isnc_core::params::Params;
    use nalgebra::{Matrix3, Vector3};
    use rand::{Rng, SeedableRng};

    fn committed() -> FloatModel {
        FloatModel::load(workspace_root().join(export::FLOAT_MODEL)).unwrap()
    }

    #[test]
    fn committed_weights_match_the_committed_float_model() {
        let model = committed();
        let net = quantize::quantize(&model).unwrap();
        assert_eq!(
            net,
            isnc_core::bound::weights::NET,
            "regenerate: isnc train"
        );
        let source = export::rust_source(&model, &net);
        let path = workspace_root().join(export::CORE_WEIGHTS);
        let file = std::fs::read_to_string(path).unwrap();
        assert!(
            source == file,
            "weights.rs is stale: regenerate with `isnc train`"
        );
    }

    #[test]
    fn int8_matches_float_on_fixed_vectors() {
        use super::covariance::KINDS;
        let model = committed();
        let net = &isnc_core::bound::weights::NET;
        let p = Params::<f64>::table_i();
        let input = BoundInput::Covariance;
        let dev = |c: Matrix3<f64>, qe: Vector3<f64>, qb: Vector3<f64>| {
            let f = error_bound_with(&model, &p, &qe, &c, &qb, input).unwrap();
            let q = error_bound_with(net, &p, &qe, &c, &qb, input).unwrap();
            let q32 = error_bound_with(
                net,
                &p.cast::<f32>(),
                &qe.map(|x| x as f32),
                &c.map(|x| x as f32),
                &qb.map(|x| x as f32),
                input,
            )
            .unwrap();
            // The core in f32 and f64 runs the same integer network: only the input rounding
            // and exp differ.
            assert!(
                (f64::from(q32) / q - 1.0).abs() < 1e-3,
                "f32 {q32} vs f64 {q}"
            );
            (q / f - 1.0).abs()
        };
        // Hand-picked queries: near and far, small and large variances, correlated, box edges.
        // The quantized network (int8 weights, int16 activations) is within 0.1 % of float on the
        // held-out set (`isnc check bound`); int8 activations were 5.7 % away, a broken path
        // (scales, requantization) is off by factors.
        let d = |v: [f64; 3]| Matrix3::from_diagonal(&Vector3::from(v));
        let cases = [
            (
                d([0.5, 0.5, 0.5]),
                [100.0, 100.0, 50.0],
                [400.0, 400.0, 100.0],
            ),
            (
                d([9.0, 1.0, 5.0]),
                [250.0, 260.0, 70.0],
                [240.0, 230.0, 90.0],
            ),
            (
                Matrix3::new(3.0, -2.5, 0.3, -2.5, 3.0, 0.1, 0.3, 0.1, 0.4),
                [10.0, 480.0, 60.0],
                [490.0, 20.0, 55.0],
            ),
            (
                d([7.5, 8.5, 0.2]),
                [300.0, 120.0, 99.0],
                [320.0, 150.0, 51.0],
            ),
            (
                Matrix3::new(1.0, 0.9, 0.0, 0.9, 6.0, 1.0, 0.0, 1.0, 2.0),
                [60.0, 60.0, 80.0],
                [20.0, 90.0, 80.0],
            ),
            (
                d([10.0, 10.0, 10.0]),
                [250.0, 250.0, 75.0],
                [250.0, 200.0, 75.0],
            ),
        ];
        for (c, qe, qb) in cases {
            let dv = dev(c, Vector3::from(qe), Vector3::from(qb));
            assert!(dv < 1e-3, "{c} {qe:?} {qb:?}: int8 vs float {dv}");
        }
        // 500 fixed pseudo-random queries of the training domain (their own seed), every kind.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
        let mut devs = Vec::new();
        for i in 0..500 {
            let mut u = |lo: f64, hi: f64| rng.gen_range(lo..hi);
            let qe = Vector3::new(u(0.0, 500.0), u(0.0, 500.0), u(50.0, 100.0));
            let qb = Vector3::new(u(0.0, 500.0), u(0.0, 500.0), u(50.0, 100.0));
            let c = KINDS[i % 4].draw(&mut rng, 10.0, &qe, &qb);
            devs.push(dev(c, qe, qb));
        }
        let mean = devs.iter().sum::<f64>() / devs.len() as f64;
        let max = devs.iter().fold(0.0f64, |a, b| a.max(*b));
        eprintln!("int8 vs float on 500 queries: mean {mean:.6}, max {max:.6}");
        assert!(mean < 2e-4 && max < 1e-3, "mean {mean}, max {max}");
    }
    #[test]
    fn the_committed_bound_covers_in_every_band() {
        // The held-out band stream (disjoint from the margin's calibration stream), 500 episodes
        // x 1000 fresh draws per band as `isnc check bound`: >= 0.999 everywhere; without the
        // calibrated margin the close-range band falls short (0.9971 on the calibration stream),
        // so this fails if the margin is lost or applied in the wrong band.
        use super::data::{Domain, BANDS};
        use super::evaluation::evaluate_bands;
        let model = committed();
        let net = isnc_core::bound::weights::NET;
        let p = Params::<f64>::table_i();
        let domain = Domain::paper(&p);
        let seed = model.training.config.seed;
        let bands = evaluate_bands(&p, &model, &net, &domain, seed, 500, 1000).unwrap();
        assert_eq!(bands.len(), BANDS.len());
        for b in &bands {
            assert!(
                b.int8 >= 0.999 && b.float >= 0.999,
                "{}: {b:?}",
                b.band.name()
            );
        }
        let mut bare = net;
        bare.margin = isnc_core::bound::Margin::NONE;
        let close = evaluate_bands(&p, &model, &bare, &domain, seed, 500, 1000).unwrap();
        assert!(close[0].int8 < 0.998, "{:?}", close[0]);
    }

    /// An f64 model of the quantized arithmetic, written from the scheme's definition rather than
    /// the export: the float model's (grid) weights, the inputs rounded to 1/32767, every hidden
    /// activation rounded to its grid s = a_max / 32767 (headroom 1) and clipped at 32767 s.
    fn simulate(model: &FloatModel, z: &[f64; isnc_core::bound::INPUTS]) -> f64 {
        let scales: Vec<Vec<f64>> = model
            .activation_max
            .iter()
            .map(|a| quantize::activation_scales(a))
            .collect();
        let mut x: Vec<f64> = z
            .iter()
            .map(|v| (v * 32767.0).round().clamp(-32767.0, 32767.0) / 32767.0)
            .collect();
        let affine = |w: &[f32], b: f32, x: &[f64]| {
            w.iter().zip(x).map(|(w, x)| f64::from(*w) * x).sum::<f64>() + f64::from(b)
        };
        for (layer, s) in model.layers[..3].iter().zip(&scales) {
            x = layer
                .weights
                .iter()
                .zip(&layer.bias)
                .zip(s)
                .map(|((w, b), s)| (affine(w, *b, &x).max(0.0) / s).round().min(32767.0) * s)
                .collect();
        }
        let out = &model.layers[3];
        let t = affine(&out.weights[0], out.bias[0], &x);
        f64::from(model.target_mean) + f64::from(model.target_std) * t
    }

    #[test]
    fn integer_network_is_the_rounding_it_documents() {
        use isnc_core::bound::RelativeBoundModel;
        let model = committed();
        let net = &isnc_core::bound::weights::NET;
        // Inputs of the domain: uniform positions and a covariance of every kind (a uniform draw
        // of z in [-1, 1]^13 is mostly no covariance's shape, where activations clip).
        use super::covariance::KINDS;
        let domain = super::data::Domain::paper(&Params::table_i());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
        let (mut sim_gap, mut float_gap) = (0.0f64, 0.0f64);
        for i in 0..500 {
            let mut point =
                || Vector3::from_fn(|k, _| rng.gen_range(domain.q_min[k]..domain.q_max[k]));
            let (qe, qb) = (point(), point());
            let c = KINDS[i % 4].draw(&mut rng, domain.var_max, &qe, &qb);
            let z = isnc_core::bound::features(&net.normalization, &qe, &c, &qb)
                .unwrap()
                .z;
            let q = RelativeBoundModel::<f64>::log_ratio(net, &z);
            let f = RelativeBoundModel::<f64>::log_ratio(&model, &z);
            sim_gap = sim_gap.max((q - simulate(&model, &z)).abs());
            float_gap = float_gap.max((q - f).abs());
        }
        eprintln!("ln gap: integer vs f64 simulation {sim_gap:.2e}, vs float {float_gap:.2e}");
        // Measured (seed 1 model): 1.5e-8 against the simulation, 6.4e-5 against float on these
        // inputs (3.1e-2 on z uniform in the cube, where activations clip). The integer path is
        // the documented rounding (a wrong scale, shift or bias is off by orders of magnitude
        // more); the gap to float is that rounding itself, within the 0.1 % (ln 1.001 =
        // 1e-3).
        assert!(sim_gap < 1e-5 && float_gap < 1e-3, "{sim_gap} {float_gap}");
        assert!(10.0 * sim_gap <= float_gap, "{sim_gap} {float_gap}");
    }
}

#[cfg(all(test, feature = "train"))]
mod training_tests {
    use super::data::{episodes, Domain, Sampling, Stream};
    use super::model::{FloatModel, Target, TrainConfig, TrainingRecord};
    use super::training::{train, Dataset};
    use super::*;
    use isnc_core::bound::{Normalization, RelativeBoundModel};
    use isnc_core::params::Params;

    fn tiny(seed: u64, sampling: Sampling) -> FloatModel {
        let p = Params::<f64>::table_i();
        let domain = Domain::paper(&p);
        let norm = Normalization::for_domain(domain.var_max, &p.q_min, &p.q_max);
        let ep = episodes(&domain, sampling, seed, Stream::Train, 120, 30, &|| {}).unwrap();
        let held = episodes(
            &domain,
            Sampling::Paper,
            seed,
            Stream::HeldOut,
            20,
            30,
            &|| {},
        )
        .unwrap();
        let train_set = Dataset::new(&p, &norm, Target::ChannelGain, &ep).unwrap();
        let held_set = Dataset::new(&p, &norm, Target::ChannelGain, &held).unwrap();
        let config = TrainConfig {
            seed,
            epochs: 3,
            batch: 16,
            learning_rate: 1e-3,
            qat_epochs: 2,
            qat_learning_rate: 1e-4,
            qat_consistency: 10.0,
        };
        let record = TrainingRecord {
            episodes: 120,
            draws: 30,
            sampling,
            config,
            final_train_loss: 0.0,
            final_heldout_loss: 0.0,
        };
        let calibration = quantize::calibration_inputs(&norm, sampling, seed, 120).unwrap();
        train(
            &train_set,
            &held_set,
            &calibration,
            &norm,
            record,
            &mut |_, _| {},
        )
        .unwrap()
        .model
    }

    #[test]
    fn training_is_deterministic_from_the_seed() {
        let a = tiny(7, Sampling::Stratified);
        let b = tiny(7, Sampling::Stratified);
        assert_eq!(a, b);
        let c = tiny(8, Sampling::Stratified);
        assert_ne!(a.layers, c.layers);
        // The sampling is part of the data: another sampling, another model.
        let p = tiny(7, Sampling::Paper);
        assert_ne!(p.layers, a.layers);
        // Training moved the weights and the losses are finite.
        assert!(a.training.final_train_loss.is_finite());
        // The tiny model quantizes, and round-trips through the file format.
        let net = quantize::quantize(&a).unwrap();
        let z = [0.1; isnc_core::bound::INPUTS];
        let lf = RelativeBoundModel::<f64>::log_ratio(&a, &z);
        let lq = RelativeBoundModel::<f64>::log_ratio(&net, &z);
        assert!((lf - lq).abs() < 0.01, "{lf} vs {lq}");
        let dir = std::env::temp_dir().join(format!("isnc-bound-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.json");
        a.save(&path).unwrap();
        assert_eq!(FloatModel::load(&path).unwrap(), a);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

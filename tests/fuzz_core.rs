//! Core hardening: every public core function fed arbitrary floats (NaN, inf, huge, tiny,
//! negative): no panic, and whatever is returned as `Ok` is finite. A short run is part of the
//! tests; `PROPTEST_CASES=100000 cargo test --release --test fuzz_core` is the long run.

use isnc_core::array::{beam_gain, steering, Steering};
use isnc_core::channel::{leakage_rate, los, user_rate, Precoders};
use isnc_core::params::Params;
use isnc_core::sensing::{self, AzimuthModel};
use isnc_core::state::OwnState;
use isnc_core::tracking::{Tracker, TrackerConfig};
use nalgebra::{Complex, Matrix6, Vector3, Vector4, Vector6};
use proptest::prelude::*;

/// Any f64, with the special values over-represented.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -1e3..1e3f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(f64::MAX),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(1e300),
        1 => Just(-1e-300),
    ]
}

fn v3() -> impl Strategy<Value = Vector3<f64>> {
    (wild(), wild(), wild()).prop_map(|(a, b, c)| Vector3::new(a, b, c))
}

fn v6() -> impl Strategy<Value = Vector6<f64>> {
    (v3(), v3()).prop_map(|(a, b)| Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z))
}

fn all_finite<'a>(xs: impl IntoIterator<Item = &'a f64>) -> bool {
    xs.into_iter().all(|x| x.is_finite())
}

fn steering_finite(s: &Steering<f64>) -> bool {
    s.iter().all(|c| c.re.is_finite() && c.im.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2_000, failure_persistence: None, .. ProptestConfig::default() })]

    #[test]
    fn array_and_channel_never_panic(dq in v3(), from in v3(), to in v3(), beta in wild(), p in wild()) {
        if let Ok(a) = steering(&dq) {
            prop_assert!(steering_finite(&a));
            if let Ok(g) = beam_gain(&dq, &a) { prop_assert!(g.is_finite()); }
        }
        if let Ok(h) = los(beta, &from, &to) {
            if beta.is_finite() && beta.abs() < 1e100 { prop_assert!(steering_finite(&h)); }
            let pre = Precoders::jam_only(&h, p);
            let r = user_rate(&h, 0, &pre, 1e-13);
            let l = leakage_rate(&h, 0, &pre, 1e-13);
            prop_assert!(!r.is_nan() || !p.is_finite() || !beta.is_finite());
            prop_assert!(!l.is_nan() || !p.is_finite() || !beta.is_finite());
        }
    }

    #[test]
    fn sensing_never_panics_and_ok_is_finite(a in v6(), q in v3(), v in v3()) {
        let own = OwnState { q, v };
        let params = Params::<f64>::table_i();
        for model in [AzimuthModel::Full, AzimuthModel::PrintedSine] {
            if let Ok(z) = sensing::measure(model, &a, &own) {
                // Huge-but-finite inputs may overflow to inf; finite inputs of sane size stay finite.
                if a.iter().chain(q.iter()).chain(v.iter()).all(|x| x.abs() < 1e100) {
                    prop_assert!(all_finite(z.iter()));
                }
            }
            if let Ok(lin) = sensing::linearize(model, &a, &own) {
                if a.iter().chain(q.iter()).chain(v.iter()).all(|x| x.abs() < 1e100) {
                    prop_assert!(all_finite(lin.jacobian.iter()));
                }
            }
            let _ = sensing::unit_snr_variances(&params, model, &a, &own);
        }
    }

    #[test]
    fn tracker_never_panics_and_never_holds_nan(x0 in v6(), d in v6(), z in (wild(), wild(), wild(), wild()), q in v3()) {
        let params = Params::<f64>::table_i();
        let p0 = Matrix6::from_diagonal(&d);
        let Ok(mut t) = Tracker::new(TrackerConfig::paper(), 1.0, x0, p0) else { return Ok(()); };
        prop_assert!(all_finite(x0.iter()) && d.iter().all(|x| *x > 0.0));
        let own = OwnState { q, v: Vector3::zeros() };
        let w = steering(&Vector3::new(1.0, 2.0, -1.0)).unwrap() * Complex::new(0.25, 0.0);
        for _ in 0..3 {
            t.predict();
            let z = Vector4::new(z.0, z.1, z.2, z.3);
            let _ = t.update(&params, Some(&z), &own, &w);
            let _ = t.update(&params, None, &own, &w);
            prop_assert!(all_finite(t.estimate().iter()), "estimate {:?}", t.estimate());
            prop_assert!(all_finite(t.covariance().iter()));
        }
    }

    #[test]
    fn params_validation_never_panics(x in wild(), i in 0usize..20) {
        let mut p = Params::<f64>::table_i();
        let fields: [&mut f64; 20] = [
            &mut p.slot_s, &mut p.v_max, &mut p.beta0, &mut p.rcs, &mut p.r_min, &mut p.r_leak,
            &mut p.mse_max, &mut p.d_min, &mut p.noise_user, &mut p.noise_eve, &mut p.noise_echo,
            &mut p.carrier_hz, &mut p.light_speed, &mut p.p_max, &mut p.g_mf, &mut p.c_tau_us2,
            &mut p.c_nu_hz2, &mut p.c_theta, &mut p.c_phi, &mut p.chase,
        ];
        *fields.into_iter().nth(i).unwrap() = x;
        if p.validate().is_ok() {
            prop_assert!(x.is_finite());
        }
    }
}

mod pipeline_stages {
    use super::*;
    use isnc_core::allocation::{allocate, SlotProblem};
    use isnc_core::bound::error_bound;
    use isnc_core::navigation::{NavConfig, Navigator};
    use isnc_core::recording::{Header, SlotInput, HEADER_LEN, SLOT_LEN};
    use isnc_core::tracking::PosteriorInformation;
    use isnc_core::L_MAX;

    fn finite_plan(p: &isnc_core::navigation::NavPlan<f64>) -> bool {
        p.acceleration
            .iter()
            .chain(p.position.iter())
            .chain(p.velocity.iter())
            .all(|x| x.is_finite())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 1_000, failure_persistence: None, .. ProptestConfig::default() })]

        #[test]
        fn navigation_never_panics(q in v3(), v in v3(), dest in v3(), eve in v3(), l in 1usize..=8) {
            let params = Params::<f64>::table_i();
            let nav = Navigator::new(NavConfig::paper().with_look_ahead(l)).unwrap();
            let own = OwnState { q, v };
            let horizon = [eve; L_MAX];
            if let Ok(p) = nav.plan(&params, &own, &dest, &horizon) {
                if q.iter().chain(v.iter()).chain(dest.iter()).chain(eve.iter()).all(|x| x.abs() < 1e12) {
                    prop_assert!(finite_plan(&p), "{p:?}");
                }
            }
        }

        #[test]
        fn error_bound_never_panics(q_e in v3(), var in v3(), q_b in v3()) {
            let params = Params::<f64>::table_i();
            if let Ok(s) = error_bound(&params, &q_e, &var, &q_b) {
                prop_assert!(s.is_finite() && s >= 0.0);
            }
        }

        #[test]
        fn allocation_never_panics(scale in wild(), sigma in wild(), q_b in v3(), q_e in v3()) {
            let params = Params::<f64>::table_i();
            let users = [Vector3::new(100.0, 100.0, 0.0); isnc_core::K_MAX];
            let Ok(h) = isnc_core::channel::user_channels(&params, &q_b, &users) else { return Ok(()) };
            let Ok(h_be) = los(params.beta0, &q_b, &q_e) else { return Ok(()) };
            let Ok(a_e) = steering(&(q_e - q_b)) else { return Ok(()) };
            let problem = SlotProblem {
                params,
                h: h.map(|x| x * Complex::new(scale, 0.0)),
                h_be,
                sigma_h2: sigma,
                info: PosteriorInformation { prior_covariance: Matrix6::identity(), per_gain: Matrix6::identity() * scale.abs().min(1e12) },
                a_e,
            };
            if let Ok(a) = allocate(&problem) {
                prop_assert!(a.precoders.power().is_finite());
                prop_assert!(a.precoders.power() <= params.p_max * (1.0 + 1e-6));
            }
        }

        #[test]
        fn recording_decode_never_panics(bytes in proptest::collection::vec(any::<u8>(), HEADER_LEN + SLOT_LEN)) {
            let head: [u8; HEADER_LEN] = bytes[..HEADER_LEN].try_into().unwrap();
            let slot: [u8; SLOT_LEN] = bytes[HEADER_LEN..].try_into().unwrap();
            let _ = Header::decode(&head);
            let _ = SlotInput::decode(&slot);
        }
    }
}

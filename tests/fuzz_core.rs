//! Core hardening: every public core function fed arbitrary floats (NaN, inf, huge, tiny,
//! negative): no panic, and whatever is returned as `Ok` is finite. A short run is part of the
//! tests; `PROPTEST_CASES=100000 cargo test --release --test fuzz_core` is the long run.

use isnc_core::array::{beam_gain, steering, Steering};
use isnc_core::channel::{leakage_rate, los, user_rate, Precoders};
use isnc_core::params::Params;
use isnc_core::sensing::{self, AzimuthModel};
use isnc_core::state::OwnState;
use isnc_core::tracking::{Tracker, TrackerConfig};
use nalgebra::{Complex, Matrix3, Matrix6, Vector3, Vector4, Vector6};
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
            &mut p.c_nu_hz2, &mut p.c_theta, &mut p.c_phi, &mut p.q_min.z,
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
    use isnc_core::bound::{error_bound, BoundInput};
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
            let nav = Navigator::new(NavConfig::paper(), l).unwrap();
            let own = OwnState { q, v };
            let horizon = [eve; L_MAX];
            if let Ok(p) = nav.plan(&params, &own, &dest, &horizon) {
                if q.iter().chain(v.iter()).chain(dest.iter()).chain(eve.iter()).all(|x| x.abs() < 1e12) {
                    prop_assert!(finite_plan(&p), "{p:?}");
                }
            }
        }

        #[test]
        fn error_bound_never_panics(q_e in v3(), var in v3(), off in v3(), q_b in v3()) {
            let params = Params::<f64>::table_i();
            let c = Matrix3::new(var.x, off.x, off.y, off.x, var.y, off.z, off.y, off.z, var.z);
            for input in [BoundInput::Covariance, BoundInput::Paper] {
                if let Ok(s) = error_bound(&params, &q_e, &c, &q_b, input) {
                    prop_assert!(s.is_finite() && s >= 0.0);
                }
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
                omega: 0.0,
                h: h.map(|x| x * Complex::new(scale, 0.0)),
                h_be,
                sigma_h2: sigma,
                info: PosteriorInformation { prior_covariance: Matrix6::identity(), per_gain: Matrix6::identity() * scale.abs().min(1e12) },
                a_e,
                set: None,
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

/// A seeded fuzzer of the core's public entry points (bound, navigation, tracker, allocation,
/// the pipeline slot, sensing and channels): inputs that are mostly plausible with some floats
/// replaced by NaN, +-inf, +-0, subnormals or huge values, so that the calls get past the first
/// validation and into the arithmetic. Every call must return a typed error or a finite result
/// (the tracker's state stays finite whatever the update returns), and never panic; each input
/// is one call with a bounded amount of work, so a hang shows as a run that does not finish.
/// The short run is a test; the long run (>= 10^7 inputs) is
/// `ISNC_FUZZ_INPUTS=10000000 cargo test --release --test fuzz_core -- --ignored --nocapture`.
mod seeded {
    use super::*;
    use isnc_core::allocation::{allocate, SlotProblem};
    use isnc_core::bound::{error_bound, BoundInput};
    use isnc_core::channel::user_channels;
    use isnc_core::config::Config;
    use isnc_core::mission::Mission;
    use isnc_core::navigation::{NavConfig, NavPlan, Navigator};
    use isnc_core::onboard::Onboard;
    use isnc_core::pipeline::{Link, OnBoard, Pipeline, Reception, SlotPlan, Unmetered};
    use isnc_core::tracking::PosteriorInformation;
    use isnc_core::{K_MAX, L_MAX};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::panic::{catch_unwind, AssertUnwindSafe};

    /// The values that break arithmetic: non-finite, signed zeros, subnormals, huge.
    const SPECIAL: [f64; 18] = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -0.0,
        f64::MIN_POSITIVE,
        -f64::MIN_POSITIVE,
        5e-324,
        -5e-324,
        1e-310,
        f64::MAX,
        f64::MIN,
        1e300,
        -1e300,
        1e150,
        -1e150,
        1e20,
        -1e20,
    ];

    /// Number of entry points (the `i % ENTRY_POINTS`-th input calls entry point i).
    pub const ENTRY_POINTS: u64 = 6;
    /// Entry point names, in dispatch order.
    pub const NAMES: [&str; ENTRY_POINTS as usize] = [
        "bound",
        "navigation",
        "tracker",
        "allocation",
        "pipeline slot",
        "sensing/channel",
    ];

    struct Gen {
        rng: ChaCha8Rng,
        /// Probability that a float is replaced by a special value.
        wild: f64,
    }

    impl Gen {
        fn new(seed: u64) -> Self {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            // A quarter of the inputs are fully plausible, the rest corrupt ~1 float in 8.
            let wild = if rng.gen_bool(0.25) { 0.0 } else { 0.125 };
            Self { rng, wild }
        }
        fn special(&mut self) -> f64 {
            SPECIAL[self.rng.gen_range(0..SPECIAL.len())]
        }
        /// A plausible value in [lo, hi], or a special one.
        fn f(&mut self, lo: f64, hi: f64) -> f64 {
            if self.wild > 0.0 && self.rng.gen_bool(self.wild) {
                self.special()
            } else {
                self.rng.gen_range(lo..=hi)
            }
        }
        fn v3(&mut self, lo: f64, hi: f64) -> Vector3<f64> {
            Vector3::new(self.f(lo, hi), self.f(lo, hi), self.f(lo, hi))
        }
        fn pos(&mut self) -> Vector3<f64> {
            Vector3::new(self.f(0.0, 500.0), self.f(0.0, 500.0), self.f(50.0, 100.0))
        }
        fn own(&mut self) -> OwnState {
            OwnState {
                q: self.pos(),
                v: self.v3(-30.0, 30.0),
            }
        }
        fn state(&mut self) -> Vector6<f64> {
            let (q, v) = (self.pos(), self.v3(-20.0, 20.0));
            Vector6::new(q.x, q.y, q.z, v.x, v.y, v.z)
        }
        fn scale(&mut self) -> f64 {
            self.f(1e-3, 1e3)
        }
        /// A vector with some entries corrupted (wild values, or scaled).
        fn corrupt(&mut self, mut s: Steering<f64>) -> Steering<f64> {
            for c in s.iter_mut() {
                if self.wild > 0.0 && self.rng.gen_bool(self.wild / 4.0) {
                    *c = Complex::new(self.special(), self.f(-1.0, 1.0));
                }
            }
            s * Complex::new(self.scale(), 0.0)
        }
        fn measurement(&mut self) -> Option<Vector4<f64>> {
            self.rng.gen_bool(0.8).then(|| {
                Vector4::new(
                    self.f(0.0, 800.0),
                    self.f(-60.0, 60.0),
                    self.f(-4.0, 4.0),
                    self.f(-1.0, 1.0),
                )
            })
        }
    }

    type OwnState = isnc_core::state::OwnState<f64>;

    fn finite3(v: &Vector3<f64>) -> bool {
        v.iter().all(|x| x.is_finite())
    }

    fn check(ok: bool, what: &str) -> Result<(), String> {
        if ok {
            Ok(())
        } else {
            Err(what.to_string())
        }
    }

    fn bound(g: &mut Gen) -> Result<(), String> {
        let params = Params::<f64>::table_i();
        // C = L L^T from a lower factor with plausible (or corrupted) entries.
        let (d, o) = (g.v3(0.0, 7.0), g.v3(-7.0, 7.0));
        let l = Matrix3::new(d.x, 0.0, 0.0, o.x, d.y, 0.0, o.y, o.z, d.z);
        let c = l * l.transpose();
        let (q_e, q_b) = (g.pos(), g.pos());
        for input in [BoundInput::Covariance, BoundInput::Paper] {
            if let Ok(s) = error_bound(&params, &q_e, &c, &q_b, input) {
                check(
                    s.is_finite() && s >= 0.0,
                    "bound: Ok but not finite and >= 0",
                )?;
            }
        }
        Ok(())
    }

    fn navigation(g: &mut Gen) -> Result<(), String> {
        let params = Params::<f64>::table_i();
        let l = g.rng.gen_range(1..=L_MAX);
        let nav = Navigator::new(NavConfig::paper(), l).map_err(|e| e.to_string())?;
        let own = g.own();
        let dest = g.pos();
        let horizon: [Vector3<f64>; L_MAX] = core::array::from_fn(|_| g.pos());
        if let Ok(p) = nav.plan(&params, &own, &dest, &horizon) {
            check(
                finite3(&p.acceleration) && finite3(&p.position) && finite3(&p.velocity),
                "navigation: Ok plan not finite",
            )?;
        }
        check(
            finite3(&NavPlan::braking(&params, &own).acceleration),
            "navigation: braking acceleration not finite",
        )
    }

    fn tracker(g: &mut Gen) -> Result<(), String> {
        let params = Params::<f64>::table_i();
        let d = g.v3(0.01, 100.0);
        let dv = g.v3(0.01, 10.0);
        let p0 = Matrix6::from_diagonal(&Vector6::new(d.x, d.y, d.z, dv.x, dv.y, dv.z));
        let Ok(mut t) = Tracker::new(TrackerConfig::paper(), 1.0, g.state(), p0) else {
            return Ok(());
        };
        for _ in 0..3 {
            t.predict();
            let own = g.own();
            let dir = g.pos() - own.q;
            let w = steering(&dir).unwrap_or_else(|_| Steering::zeros());
            let w = g.corrupt(w) * Complex::new(0.25, 0.0);
            let z = g.measurement();
            if let Ok(info) = t.information(&params, &own) {
                check(
                    all_finite(info.prior_covariance.iter()) && all_finite(info.per_gain.iter()),
                    "tracker: Ok information not finite",
                )?;
            }
            let _ = t.update(&params, z.as_ref(), &own, &w);
            check(
                all_finite(t.estimate().iter()) && all_finite(t.covariance().iter()),
                "tracker: state not finite after an update",
            )?;
            check(
                all_finite(t.predict_ahead(L_MAX - 1).iter()),
                "tracker: prediction ahead not finite",
            )?;
        }
        Ok(())
    }

    fn allocation(g: &mut Gen) -> Result<(), String> {
        let params = Params::<f64>::table_i();
        let omega = if g.rng.gen_bool(0.5) { 0.0 } else { 0.5 };
        let q_b = g.pos();
        let users: [Vector3<f64>; K_MAX] = core::array::from_fn(|_| {
            let p = g.pos();
            Vector3::new(p.x, p.y, 0.0)
        });
        let q_e = g.pos();
        let (Ok(h), Ok(h_be), Ok(a_e)) = (
            user_channels(&params, &q_b, &users),
            los(params.beta0, &q_b, &q_e),
            steering(&(q_e - q_b)),
        ) else {
            return Ok(());
        };
        let h = h.map(|x| g.corrupt(x));
        let sigma_h2 = g.f(0.0, 1e-6) * h_be.norm_squared().max(1e-12);
        let c = g.v3(0.01, 100.0);
        let cv = g.v3(0.01, 10.0);
        let per = g.f(0.0, 1e6);
        let problem = SlotProblem {
            params,
            omega,
            h,
            h_be: g.corrupt(h_be),
            sigma_h2,
            info: PosteriorInformation {
                prior_covariance: Matrix6::from_diagonal(&Vector6::new(
                    c.x, c.y, c.z, cv.x, cv.y, cv.z,
                )),
                per_gain: Matrix6::identity() * per,
            },
            a_e,
            set: None,
        };
        if let Ok(a) = allocate(&problem) {
            let power = a.precoders.power();
            check(
                power.is_finite() && power <= params.p_max * (1.0 + 1e-6),
                "allocation: power not finite or above p_max",
            )?;
            check(
                a.mse.is_finite() && a.objective.is_finite() && a.sensing_gain.is_finite(),
                "allocation: Ok but mse/objective/gain not finite",
            )?;
        }
        Ok(())
    }

    /// A link that returns the generator's own state and echo.
    struct Fuzzed<'a>(&'a mut Gen);

    impl Link<f64> for Fuzzed<'_> {
        type Error = core::convert::Infallible;
        fn transmit<E>(
            &mut self,
            _onboard: &Onboard<f64>,
            plan: &SlotPlan<'_, f64, E>,
        ) -> Result<Reception<f64>, Self::Error> {
            let mut own = plan.flight.own();
            if self.0.rng.gen_bool(0.3) {
                own = self.0.own();
            }
            Ok(Reception {
                own,
                echo: self.0.measurement(),
            })
        }
    }

    fn pipeline(g: &mut Gen) -> Result<(), String> {
        let params = Params::<f64>::table_i();
        let users: [Vector3<f64>; K_MAX] = core::array::from_fn(|_| {
            let p = g.pos();
            Vector3::new(p.x, p.y, 0.0)
        });
        let d = g.v3(0.1, 30.0);
        let p0 = Matrix6::from_diagonal(&Vector6::new(d.x, d.y, d.z, 1.0, 1.0, 1.0));
        let mission = Mission {
            look_ahead: g.rng.gen_range(1..=L_MAX),
            ..Mission::paper()
        };
        let Ok(config) = Config::new(
            params,
            &users,
            mission,
            TrackerConfig::paper(),
            NavConfig::paper(),
        ) else {
            return Ok(());
        };
        let Ok(onboard) = Onboard::new(config, g.state(), p0) else {
            return Ok(());
        };
        let Ok(mut pipeline) = Pipeline::new(onboard, g.own()) else {
            return Ok(());
        };
        for n in 1..=3 {
            let Ok(d) = pipeline.run_slot(n, &mut OnBoard, &mut Fuzzed(g), &mut Unmetered);
            check(
                finite3(&d.acceleration),
                "pipeline: acceleration not finite",
            )?;
            check(d.gain.is_finite(), "pipeline: gain not finite")?;
            check(
                d.sigma_h2.is_none_or(|s| s.is_finite() && s >= 0.0),
                "pipeline: sigma_h^2 not finite",
            )?;
            check(d.mse.is_none_or(f64::is_finite), "pipeline: mse not finite")?;
            check(
                all_finite(d.estimate.iter()) && d.covariance_trace.is_finite(),
                "pipeline: estimate not finite",
            )?;
        }
        Ok(())
    }

    fn sensing_channel(g: &mut Gen) -> Result<(), String> {
        let params = Params::<f64>::table_i();
        let (x, own) = (g.state(), g.own());
        for model in [AzimuthModel::Full, AzimuthModel::PrintedSine] {
            if let Ok(z) = sensing::measure(model, &x, &own) {
                check(all_finite(z.iter()), "sensing: Ok measurement not finite")?;
            }
            if let Ok(l) = sensing::linearize(model, &x, &own) {
                check(
                    all_finite(l.jacobian.iter()),
                    "sensing: Ok Jacobian not finite",
                )?;
            }
            if let Ok(v) = sensing::unit_snr_variances(&params, model, &x, &own) {
                check(v.iter().all(|x| !x.is_nan()), "sensing: Ok variances NaN")?;
            }
        }
        let q_e = Vector3::new(x[0], x[1], x[2]);
        if let Ok(a) = steering(&(q_e - own.q)) {
            check(steering_finite(&a), "array: Ok steering not finite")?;
            if let Ok(gain) = beam_gain(&(q_e - own.q), &g.corrupt(a)) {
                check(gain.is_finite(), "array: Ok beam gain not finite")?;
            }
        }
        if let Ok(h) = los(g.f(1e-5, 1e-2), &own.q, &q_e) {
            check(steering_finite(&h), "channel: Ok LoS channel not finite")?;
            let pre = Precoders::jam_only(&h, g.f(0.0, 1.0));
            let r = user_rate(&h, 0, &pre, 1e-13);
            let l = leakage_rate(&h, 0, &pre, 1e-13);
            check(!r.is_nan() && !l.is_nan(), "channel: rate NaN")?;
        }
        Ok(())
    }

    /// Input `i` of the stream `seed` (entry point i % ENTRY_POINTS); Err names the failure.
    pub fn one(seed: u64, i: u64) -> Result<(), String> {
        let mut g = Gen::new(seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let entry = (i % ENTRY_POINTS) as usize;
        let r = catch_unwind(AssertUnwindSafe(|| match entry {
            0 => bound(&mut g),
            1 => navigation(&mut g),
            2 => tracker(&mut g),
            3 => allocation(&mut g),
            4 => pipeline(&mut g),
            _ => sensing_channel(&mut g),
        }));
        match r {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(format!("input {i} ({}): {e}", NAMES[entry])),
            Err(_) => Err(format!("input {i} ({}): panicked", NAMES[entry])),
        }
    }

    /// Runs inputs 0..`inputs` of stream `seed` on `threads` threads; the failures (at most
    /// 20 listed) and the count.
    pub fn run(seed: u64, inputs: u64, threads: u64) -> (Vec<String>, usize) {
        let results: Vec<(Vec<String>, usize)> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    s.spawn(move || {
                        let mut fails = Vec::new();
                        let mut count = 0;
                        let mut i = t;
                        while i < inputs {
                            if let Err(e) = one(seed, i) {
                                count += 1;
                                if fails.len() < 20 {
                                    fails.push(e);
                                }
                            }
                            i += threads;
                        }
                        (fails, count)
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let mut fails = Vec::new();
        let mut count = 0;
        for (f, c) in results {
            fails.extend(f);
            count += c;
        }
        fails.truncate(20);
        (fails, count)
    }
}

#[test]
fn seeded_fuzz_short_run() {
    // 6 000 inputs, 1 000 per entry point.
    let (fails, count) = seeded::run(1, 6_000, 2);
    assert_eq!(count, 0, "{fails:#?}");
}

/// The long run: `ISNC_FUZZ_INPUTS` inputs (default 10^7) on `ISNC_FUZZ_THREADS` threads
/// (default 2), seed `ISNC_FUZZ_SEED` (default 2024).
#[test]
#[ignore]
fn seeded_fuzz_long_run() {
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let (inputs, threads, seed) = (
        env("ISNC_FUZZ_INPUTS", 10_000_000),
        env("ISNC_FUZZ_THREADS", 2),
        env("ISNC_FUZZ_SEED", 2024),
    );
    let start = std::time::Instant::now();
    let (fails, count) = seeded::run(seed, inputs, threads.max(1));
    println!(
        "seeded fuzz: {inputs} inputs ({} per entry point: {}), seed {seed}, {threads} threads, {:.1} s, {count} failures",
        inputs / seeded::ENTRY_POINTS,
        seeded::NAMES.join(", "),
        start.elapsed().as_secs_f64()
    );
    assert_eq!(count, 0, "{fails:#?}");
}

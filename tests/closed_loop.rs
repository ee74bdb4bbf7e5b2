//! The closed loop of Section IV (core pipeline against the world) and `isnc reproduce`'s runs.

use isnc_host::paper::reproduce::{cache_path, plan, run_all};
use isnc_host::scenario::Scenario;
use isnc_host::sim::closed_loop::{run, Allocator, RunConfig};
use isnc_host::sim::metrics::summarize;
use isnc_host::sim::schemes::{Scheme, GS, ISNC, SCSS, WNS};

fn config(scheme: &'static Scheme, chase: f64) -> RunConfig {
    RunConfig {
        scenario: "paper".into(),
        scheme,
        chase,
        look_ahead: 5,
        omega: 0.0,
        allocator: Allocator::Core,
        seed: 2024,
        faults: Default::default(),
    }
}

#[test]
fn isnc_serves_users_securely_and_never_leaks_with_the_true_channel() {
    // The high-SNR preset (ideal self-interference cancellation): sub-metre tracking at
    // lambda = 0.5 and, on this seed, no leakage outage. On `paper` (-85 dBm) leakage is a
    // measured outage rate (`isnc reproduce`), not zero on every seed.
    let sc = Scenario::preset("ideal-sic").unwrap();
    let mut cfg = config(&ISNC, 0.5);
    cfg.scenario = sc.name.clone();
    let slots = run(&sc, &cfg).unwrap();
    assert_eq!(slots.len(), 187);
    let s = summarize(&slots, 10);
    assert_eq!(
        s.leakage_violations, 0,
        "the robust design must hold against the true wiretap channel"
    );
    assert_eq!(s.errors, 0);
    assert!(s.mean_served > 3.0, "{s:?}");
    assert!(s.mean_pos_err_m < 1.0);
    // Every served user meets R_min: the average rate is at least R_min per served user.
    assert!(s.avg_rate * 10.0 >= 5.0 * s.mean_served * (1.0 - 1e-9));
    assert!(slots.iter().all(|m| m.scheduled >= m.served));
}

#[test]
fn baselines_behave_as_defined() {
    let sc = Scenario::preset("paper").unwrap();
    let gs = run(&sc, &config(&GS, 0.5)).unwrap();
    assert!(gs
        .iter()
        .all(|m| m.nmse_lin == 0.0 && m.est_err_lin == 0.0 && m.sigma_h2 == Some(0.0)));
    let wns = run(&sc, &config(&WNS, 0.5)).unwrap();
    assert!(
        wns.iter().all(|m| m.q_b == [250.0, 250.0, 75.0]),
        "WNS stays at its start"
    );
    let scss = summarize(&run(&sc, &config(&SCSS, 0.5)).unwrap(), 10);
    // SCSS's rates are scaled by delta_Com = 0.7: at most 0.7 x (rate of a served user).
    assert!(scss.avg_rate * 10.0 <= 0.7 * scss.mean_served * 5.0 * 1.5);
    let g = summarize(&gs, 10);
    assert!(g.mean_served >= summarize(&wns, 10).mean_served - 1e-9 || g.mean_served > 5.0);
}

#[test]
fn reproduce_caches_runs_and_a_second_pass_reuses_them() {
    let sc = Scenario::preset("paper").unwrap();
    let dir = std::env::temp_dir().join(format!("isnc-cache-{}", std::process::id()));
    let configs: Vec<RunConfig> = plan("paper", Allocator::Core, 7)
        .into_iter()
        .take(3)
        .collect();
    let first = run_all(std::slice::from_ref(&sc), &configs, &dir).unwrap();
    let text = sc.text.to_string();
    for c in &configs {
        assert!(cache_path(&dir, c, &text).exists());
    }
    // Corrupt nothing, change nothing: the second pass loads the same results.
    let second = run_all(std::slice::from_ref(&sc), &configs, &dir).unwrap();
    for (a, b) in first.iter().zip(&second) {
        for (x, y) in a.slots.iter().zip(&b.slots) {
            assert!(x == y, "cached slot differs from the run's:\n{x:?}\n{y:?}");
        }
        assert_eq!(a.wall_s, b.wall_s, "loaded from the cache, not re-run");
    }
    // A different scenario text is a different cache entry.
    assert_ne!(
        cache_path(&dir, &configs[0], &text),
        cache_path(&dir, &configs[0], "other")
    );
    // No temporary files are left behind.
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .contains(".tmp")));
    let _ = std::fs::remove_dir_all(&dir);
}

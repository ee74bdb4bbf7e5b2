//! Diagnostic of the leakage violations (docs/design.md §3, "The leakage violations"): per slot
//! of every ISNC run of `isnc reproduce`'s plan, the tracker's consistency against the truth
//! (NEES of the prediction, its transverse and radial parts, the posterior's, the NIS), the true
//! and the assumed echo SNR, the bound sigma_h^2, the true channel error and the bound's
//! 1000-draw label under N(0, C_pos) and N(0, diag C_pos), one CSV row per slot:
//! `cargo run --release -p isnc-host --example leak_diag -- SCENARIO BASE_SEED SEEDS OUT.csv`.

use isnc_core::array::Steering;
use isnc_core::channel::los;
use isnc_core::onboard::Onboard;
use isnc_core::pipeline::{Decision, Reception, SlotPlan};
use isnc_core::state::{position, TargetState};
use isnc_core::tracking::Tracker;
use isnc_host::scenario::Scenario;
use isnc_host::sim::closed_loop::{self, Observer};
use isnc_host::sim::metrics::SlotMetrics;
use isnc_host::sim::schemes::ISNC;
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::fmt::Write as _;

#[derive(Default, Clone)]
struct Rec {
    d_hat: f64,
    d_true: f64,
    nees3: f64,
    nees6: f64,
    sigma_h2: f64,
    dh2: f64,
    label_full: f64,
    label_diag: f64,
    trace_pos: f64,
    err_pos: f64,
    planned: bool,
    snr_true: f64,
    snr_filter: f64,
    nis: f64,
    kind: i32,
    nees3_post: f64,
    /// Posterior error / marginal sd along: radial, horizontal transverse, the third axis.
    z_post: [f64; 3],
    /// Posterior velocity NEES (3 dof).
    nees_vel_post: f64,
    /// Prediction: NEES of the error's component transverse to the predicted line of sight
    /// (2 dof, the marginal covariance of that plane), and the radial z.
    nees_t_pred: f64,
    z_rad_pred: f64,
}

struct Diag {
    world: isnc_host::sim::world::World,
    params: isnc_core::params::Params<f64>,
    q_pred: Vector3<f64>,
    tracker: Option<Tracker<f64>>,
    w_e: Steering<f64>,
    beta0: f64,
    recs: Vec<Rec>,
    rng: rand_chacha::ChaCha8Rng,
}

/// e^T C^{-1} e (NaN when C is not positive definite).
fn nees<const N: usize>(c: &nalgebra::SMatrix<f64, N, N>, e: &nalgebra::SVector<f64, N>) -> f64 {
    c.cholesky().map(|c| e.dot(&c.solve(e))).unwrap_or(f64::NAN)
}

fn label(
    beta0: f64,
    q_b: &Vector3<f64>,
    q_e: &Vector3<f64>,
    l: &Matrix3<f64>,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> f64 {
    let h = match los(beta0, q_b, q_e) {
        Ok(h) => h,
        Err(_) => return f64::NAN,
    };
    let mut m: f64 = 0.0;
    for _ in 0..1000 {
        let z = Vector3::new(
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
            StandardNormal.sample(rng),
        );
        let q = q_e + l * z;
        if let Ok(hh) = los(beta0, q_b, &q) {
            m = m.max((h - hh).norm_squared());
        }
    }
    m
}

impl Observer<f64> for Diag {
    fn finished(
        &mut self,
        n: usize,
        rx: &Reception<f64>,
        _decision: &Decision<f64, isnc_host::Error>,
        _metrics: &SlotMetrics,
    ) {
        let (own, echo, w_e) = (&rx.own, rx.echo.as_ref(), &self.w_e);
        if self.recs.len() <= n {
            self.recs.resize(n + 1, Rec::default());
        }
        self.recs[n].snr_true = self.world.snr(n, own, w_e).unwrap_or(f64::NAN);
        self.recs[n].snr_filter =
            isnc_core::sensing::mf_snr(&self.params, &own.q, &self.q_pred, w_e).unwrap_or(f64::NAN);
        if let Some(mut t) = self.tracker.take() {
            if let Ok(rep) = t.update(&self.params, echo, own, w_e) {
                self.recs[n].nis = rep.nis;
                self.recs[n].kind = rep.kind as i32;
                let truth = self.world.eve(n);
                let e: Vector3<f64> = (truth - t.estimate()).fixed_rows::<3>(0).into_owned();
                let c: Matrix3<f64> = t.covariance().fixed_view::<3, 3>(0, 0).into_owned();
                self.recs[n].nees3_post = nees(&c, &e);
                let u = (position(t.estimate()) - own.q).normalize();
                let t1 = Vector3::new(-u.y, u.x, 0.0).normalize();
                let t2 = u.cross(&t1);
                for (i, dir) in [u, t1, t2].iter().enumerate() {
                    self.recs[n].z_post[i] = dir.dot(&e) / dir.dot(&(c * dir)).sqrt();
                }
                let ev: Vector3<f64> = (truth - t.estimate()).fixed_rows::<3>(3).into_owned();
                let cv: Matrix3<f64> = t.covariance().fixed_view::<3, 3>(3, 3).into_owned();
                self.recs[n].nees_vel_post = nees(&cv, &ev);
            }
        }
    }
    fn planned(
        &mut self,
        n: usize,
        onboard: &Onboard<f64>,
        plan: &SlotPlan<'_, f64, isnc_host::Error>,
        truth: &TargetState<f64>,
    ) {
        self.w_e = *plan.sensing_beam;
        let Some(sigma_h2) = plan.problem.map(|p| p.sigma_h2) else {
            return;
        };
        let tracker = onboard.tracker();
        let own = &plan.flight.own();
        let x = tracker.predicted();
        let p = tracker.predicted_covariance();
        let e = truth - x;
        let cp: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
        let ep: Vector3<f64> = e.fixed_rows::<3>(0).into_owned();
        let nees3 = nees(&cp, &ep);
        let nees6 = nees(p, &e);
        let q_e = position(x);
        self.q_pred = q_e;
        self.tracker = Some(*tracker);
        let q_t = position(truth);
        let h_pred = los(self.beta0, &own.q, &q_e).unwrap();
        let h_true = los(self.beta0, &own.q, &q_t).unwrap();
        let lf = cp.cholesky().map(|c| c.l()).unwrap_or(Matrix3::zeros());
        let ld = Matrix3::from_diagonal(&cp.diagonal().map(f64::sqrt));
        let label_full = label(self.beta0, &own.q, &q_e, &lf, &mut self.rng);
        let label_diag = label(self.beta0, &own.q, &q_e, &ld, &mut self.rng);
        if self.recs.len() <= n {
            self.recs.resize(n + 1, Rec::default());
        }
        let u = (q_e - own.q).normalize();
        let t1 = Vector3::new(-u.y, u.x, 0.0).normalize();
        let t2 = u.cross(&t1);
        let b = nalgebra::Matrix3x2::from_columns(&[t1, t2]);
        let ct = b.transpose() * cp * b;
        let et = b.transpose() * ep;
        let nees_t_pred = nees(&ct, &et);
        let z_rad_pred = u.dot(&ep) / u.dot(&(cp * u)).sqrt();
        self.recs[n] = Rec {
            nees_t_pred,
            z_rad_pred,
            d_hat: (q_e - own.q).norm(),
            d_true: (q_t - own.q).norm(),
            nees3,
            nees6,
            sigma_h2,
            dh2: (h_true - h_pred).norm_squared(),
            label_full,
            label_diag,
            trace_pos: cp.trace(),
            err_pos: ep.norm(),
            planned: true,
            ..Rec::default()
        };
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let sc = Scenario::resolve(&args[0]).unwrap();
    let base: u64 = args[1].parse().unwrap();
    let n_seeds: usize = args[2].parse().unwrap();
    let out = &args[3];
    let configs: Vec<_> = (0..n_seeds as u64)
        .flat_map(|i| {
            isnc_host::paper::reproduce::plan(
                &sc.name,
                closed_loop::Allocator::Core,
                base.wrapping_add(i),
            )
        })
        .filter(|c| c.scheme == &ISNC)
        .collect();
    let rows: Vec<String> = configs
        .par_iter()
        .map(|cfg| {
            let mut d = Diag {
                world: isnc_host::sim::world::World::new(&sc, cfg.seed).unwrap(),
                params: *sc.params(),
                q_pred: Vector3::zeros(),
                tracker: None,
                w_e: Steering::zeros(),
                beta0: sc.params().beta0,
                recs: Vec::new(),
                rng: rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed),
            };
            let slots = closed_loop::run_observed(&sc, cfg, &mut d).unwrap();
            // Route turns: slots since the true velocity last changed.
            let world = isnc_host::sim::world::World::new(&sc, cfg.seed).unwrap();
            let mut s = String::new();
            let mut since = 0usize;
            for m in &slots {
                let n = m.n;
                let v0 = world.eve(n).fixed_rows::<3>(3).into_owned();
                let v1 = world.eve(n.saturating_sub(1)).fixed_rows::<3>(3).into_owned();
                if (v0 - v1).norm() > 1e-6 {
                    since = 0;
                } else {
                    since += 1;
                }
                let r = d.recs.get(n).cloned().unwrap_or_default();
                if !r.planned {
                    continue;
                }
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{:.3},{:.3},{:.4},{:.4},{:.6e},{:.6e},{:.6e},{:.6e},{:.5},{:.5},{},{},{},{:.4e},{:.4e},{:.3},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
                    cfg.chase,
                    cfg.look_ahead,
                    cfg.omega,
                    cfg.seed,
                    n,
                    m.leakage_violations,
                    m.bound_covered.map_or(-1, i32::from),
                    r.d_hat,
                    r.d_true,
                    r.nees3,
                    r.nees6,
                    r.sigma_h2,
                    r.dh2,
                    r.label_full,
                    r.label_diag,
                    r.trace_pos,
                    r.err_pos,
                    since,
                    m.scheduled,
                    m.served,
                    r.snr_true,
                    r.snr_filter,
                    r.nis,
                    r.kind,
                    r.nees3_post,
                    r.z_post[0],
                    r.z_post[1],
                    r.z_post[2],
                    r.nees_vel_post,
                    r.nees_t_pred,
                    r.z_rad_pred,
                );
            }
            s
        })
        .collect();
    let mut text = String::from(
        "lambda,L,omega,seed,n,leaks,covered,d_hat,d_true,nees3,nees6,sigma_h2,dh2,label_full,label_diag,trace_pos,err_pos,since_turn,scheduled,served,snr_true,snr_filter,nis,kind,nees3_post,z_rad,z_t1,z_t2,nees_vel_post,nees_t_pred,z_rad_pred\n",
    );
    for r in rows {
        text.push_str(&r);
    }
    std::fs::write(out, text).unwrap();
}

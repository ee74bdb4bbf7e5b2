//! The flights the motion model is fitted on: closed-loop ISNC runs over generated GU layouts
//! and world seeds that no evaluation uses, and what the I-UAV measured in them.
//!
//! Flight i (0-based) flies the base scenario's physics over the GU layout
//! [`random_users`]`(`[`LAYOUT_SEED0`]` + i, K)` (the E-UAV's route over it, [`crate::sim::route`]), with
//! world seed [`WORLD_SEED0`]` + i`, as the schemes of the evaluation fly with a tracker:
//! [`KINDS`]`[i % 6]`, ISNC at the four lambdas of the figures ([`crate::paper::reproduce::LAMBDAS`]),
//! WNS (the I-UAV hovering at its start: the E-UAV passes at every distance) and SCSS (the
//! dedicated sensing beam, G_MF x delta_Sen), at L = 5, omega = 0, with the core allocator and no
//! faults. Every evaluation layout (`paper`'s layout seed 7, the
//! other layouts 11 and 23) and world seed (2024.., 3000.., 4000.., 5000.., the tests' small
//! seeds) lies outside these ranges ([`disjoint_from_evaluation`]).
//!
//! What is kept per slot is what the I-UAV had (the closed loop's [`Observer`]): the own state
//! the update was fed, the echo (None when missed) and the AN beam transmitted; the true E-UAV
//! state is kept apart, for the NEES only (the likelihood never sees it).

use crate::error::{Error, Result};
use crate::paper::reproduce::LAMBDAS;
use crate::progress::Progress;
use crate::scenario::{random_users, Scenario};
use crate::sim::closed_loop::{self, Observer, RunConfig};
use crate::sim::metrics::SlotMetrics;
use crate::sim::recording::flight_config;
use crate::sim::schemes::{Scheme, ISNC, SCSS, WNS};
use crate::sim::world::World;
use isnc_core::array::Steering;
use isnc_core::config::Config;
use isnc_core::onboard::Onboard;
use isnc_core::params::Params;
use isnc_core::pipeline::{Decision, Reception, SlotPlan};
use isnc_core::state::{OwnState, TargetState};
use isnc_core::tracking::Measurement;
use nalgebra::{Matrix6, Vector3};
use rayon::prelude::*;

/// Layout seed of the first flight.
pub const LAYOUT_SEED0: u64 = 1_000;
/// World seed of the first flight.
pub const WORLD_SEED0: u64 = 1_000_000;
/// Largest number of flights (keeps the seeds in their ranges).
pub const MAX_FLIGHTS: usize = 10_000;

/// Layout seeds of the evaluations (`paper` and the two other layouts of docs/design.md §3).
pub const EVALUATION_LAYOUTS: [u64; 3] = [7, 11, 23];
/// World seeds of the evaluations: the presets' 2024 and the other seed sets 3000, 4000, 5000,
/// each with up to [`crate::paper::reproduce::MAX_SEEDS`] seeds, and the tests' seeds below
/// 1000.
pub const EVALUATION_SEED_STARTS: [u64; 5] = [0, 2024, 3000, 4000, 5000];

/// Whether `count` flights keep clear of every evaluation layout and world seed.
pub fn disjoint_from_evaluation(count: usize) -> bool {
    let n = count as u64;
    let layouts = LAYOUT_SEED0..LAYOUT_SEED0 + n;
    let worlds = WORLD_SEED0..WORLD_SEED0 + n;
    let span = crate::paper::reproduce::MAX_SEEDS as u64;
    EVALUATION_LAYOUTS.iter().all(|l| !layouts.contains(l))
        && EVALUATION_SEED_STARTS.iter().all(|&s| {
            let eval = s..s + span.max(1000);
            eval.end <= worlds.start || worlds.end <= eval.start
        })
}

/// The schemes and lambdas the flights cycle through.
pub const KINDS: [(&Scheme, f64); 6] = [
    (&ISNC, LAMBDAS[0]),
    (&ISNC, LAMBDAS[1]),
    (&ISNC, LAMBDAS[2]),
    (&ISNC, LAMBDAS[3]),
    (&WNS, 0.5),
    (&SCSS, 0.5),
];

/// One slot as the I-UAV had it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightSlot {
    /// The own state fed to the update (the INS after the flight).
    pub own: OwnState<f64>,
    /// The echo (None when missed).
    pub echo: Option<Measurement<f64>>,
    /// The AN beam transmitted.
    pub w_e: Steering<f64>,
    /// The true E-UAV state (for the NEES only).
    pub truth: TargetState<f64>,
    /// Slots since the E-UAV's latest turn ([`crate::sim::consistency::since_turn`]).
    pub since_turn: Option<usize>,
}

/// One recorded flight.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// GU layout seed.
    pub layout_seed: u64,
    /// World seed.
    pub seed: u64,
    /// The scheme flown.
    pub scheme: &'static Scheme,
    /// lambda flown.
    pub chase: f64,
    /// The parameters the echo is sensed with (lambda applied; SCSS: G_MF x delta_Sen).
    pub params: Params<f64>,
    /// alpha_e\[0\].
    pub x0: TargetState<f64>,
    /// C_e\[0\].
    pub p0: Matrix6<f64>,
    /// Slots 1..=N.
    pub slots: Vec<FlightSlot>,
}

impl Flight {
    /// Echoes detected.
    pub fn echoes(&self) -> usize {
        self.slots.iter().filter(|s| s.echo.is_some()).count()
    }
}

/// The scenario of flight `i`: `base` over the GU layout of seed [`LAYOUT_SEED0`]` + i`.
pub fn scenario_of(base: &Scenario, i: usize) -> Result<Scenario> {
    let mut sc = base.clone();
    sc.layout_seed = LAYOUT_SEED0 + i as u64;
    let c = &base.config;
    let users: Vec<Vector3<f64>> = random_users(sc.layout_seed, c.params().users)
        .into_iter()
        .map(|p| Vector3::new(p[0], p[1], 0.0))
        .collect();
    sc.config = Config::new(
        *c.params(),
        &users,
        *c.mission(),
        *c.tracker(),
        *c.navigation(),
    )?;
    Ok(sc)
}

/// The [`Observer`] that keeps the on-board inputs.
#[derive(Default)]
struct Recorder<'a> {
    start: Option<(Params<f64>, TargetState<f64>, Matrix6<f64>)>,
    /// The slot's sensing beam, from its plan.
    w_e: Steering<f64>,
    /// The slots, their truth filled in after the run.
    slots: Vec<FlightSlot>,
    tick: Option<(&'a Progress, usize)>,
}

impl Observer<f64> for Recorder<'_> {
    fn start(
        &mut self,
        config: &Config<f64>,
        x0: &TargetState<f64>,
        p0: &Matrix6<f64>,
        _: &OwnState<f64>,
    ) {
        self.start = Some((*config.params(), *x0, *p0));
    }

    fn planned(
        &mut self,
        _: usize,
        _: &Onboard<f64>,
        plan: &SlotPlan<'_, f64, Error>,
        _: &TargetState<f64>,
    ) {
        self.w_e = *plan.sensing_beam;
    }

    fn finished(
        &mut self,
        _: usize,
        rx: &Reception<f64>,
        _: &Decision<f64, Error>,
        _: &SlotMetrics,
    ) {
        self.slots.push(FlightSlot {
            own: rx.own,
            echo: rx.echo,
            w_e: self.w_e,
            truth: TargetState::zeros(),
            since_turn: None,
        });
        if let Some((p, id)) = self.tick {
            p.slot(id);
        }
    }
}

/// Flight `i` of the set on `base`: its scenario ([`scenario_of`]) and closed-loop run
/// ([`KINDS`], world seed [`WORLD_SEED0`]` + i`).
pub fn flight_run(base: &Scenario, i: usize) -> Result<(Scenario, RunConfig)> {
    let sc = scenario_of(base, i)?;
    let (scheme, chase) = KINDS[i % KINDS.len()];
    let cfg = RunConfig {
        scheme,
        omega: 0.0,
        look_ahead: 5,
        ..flight_config(&sc, chase, WORLD_SEED0 + i as u64)
    };
    Ok((sc, cfg))
}

/// Flies flight `i` of the set on `base`.
pub fn fly(base: &Scenario, i: usize) -> Result<Flight> {
    fly_ticked(base, i, None)
}

/// [`fly`], ticking `progress` once per slot.
fn fly_ticked(base: &Scenario, i: usize, progress: Option<&Progress>) -> Result<Flight> {
    let (sc, cfg) = flight_run(base, i)?;
    let (scheme, chase, seed) = (cfg.scheme, cfg.chase, cfg.seed);
    let mut rec = Recorder {
        tick: progress.map(|p| (p, i)),
        ..Recorder::default()
    };
    closed_loop::run_observed(&sc, &cfg, &mut rec)?;
    let (mut params, x0, p0) = rec.start.ok_or(Error::Argument {
        name: "flight",
        message: "the closed loop did not start".into(),
    })?;
    params.g_mf *= scheme.stages().time_split().sensing;
    let world = World::new(&sc, seed)?;
    let mut slots = rec.slots;
    for (k, s) in slots.iter_mut().enumerate() {
        s.truth = world.eve(k + 1);
        s.since_turn = crate::sim::consistency::since_turn(world.route(), params.slot_s, k + 1);
    }
    Ok(Flight {
        layout_seed: sc.layout_seed,
        seed,
        scheme,
        chase,
        params,
        x0,
        p0,
        slots,
    })
}

/// Flies `count` flights on `base` in parallel, with progress on stderr.
pub fn fly_all(base: &Scenario, count: usize) -> Result<Vec<Flight>> {
    if count == 0 || count > MAX_FLIGHTS || !disjoint_from_evaluation(count) {
        return Err(Error::Argument {
            name: "flights",
            message: format!("{count}: between 1 and {MAX_FLIGHTS}"),
        });
    }
    let slots = base.params().slots as u64;
    let progress = Progress::new(
        "isnc fit-tracker: flights",
        count,
        slots * count as u64,
        "a rerun flies every flight again".into(),
    );
    let flights = (0..count)
        .into_par_iter()
        .map(|i| {
            progress.started(i, format!("flight {i}"), slots);
            let f = fly_ticked(base, i, Some(&progress));
            progress.finished(i);
            f
        })
        .collect::<Result<Vec<_>>>();
    progress.finish();
    flights
}

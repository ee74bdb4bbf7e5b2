//! The simulation: the world the I-UAV flies in and the clients of the flight pipeline that run
//! in it (docs/design.md §2).
//!
//! * [`route`]: the E-UAV's route over the GUs (Held-Karp), flown at constant speed.
//! * [`world`]: the ground truth of a run and its random measurement noise; [`fault`]: the
//!   faults `isnc stress` injects.
//! * [`schemes`]: ISNC and the baselines of Section IV-C, one list, each a `Stages` of its own.
//! * [`closed_loop`]: the closed loop of Section IV (the pipeline against the world);
//!   [`metrics`]: what a run measures, judged with the true channels.
//! * [`track`]: the tracking experiment (no users); [`consistency`]: the tracker's NEES
//!   against the truth, on the straight legs and after the turns.
//! * [`recording`]: flights recorded for the firmware, and their replay.
//! * [`slots`]: the planned slots of closed-loop runs as slot problems (the slot source of
//!   `isnc check allocation` and `isnc slot dump`).

pub mod closed_loop;
pub mod consistency;
pub mod fault;
pub mod metrics;
pub mod recording;
pub mod route;
pub mod schemes;
pub mod slots;
pub mod track;
pub mod world;

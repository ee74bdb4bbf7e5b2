//! The E-UAV's route (Section IV): the shortest open path over all GUs, flown at the minimum
//! altitude at constant speed so that it takes the N slots.
//!
//! The paper solves the travelling-salesman instance with a genetic algorithm; with K <= 10 the
//! exact optimum is cheap by Held-Karp dynamic programming over (visited set, last node):
//! O(2^K K^2) = 10^5 steps at K = 10.

use crate::error::{Error, Result};
use nalgebra::{Vector2, Vector3, Vector6};

/// Order of the shortest open path (any start, any end) through all `points` (Held-Karp).
pub fn shortest_open_path(points: &[Vector2<f64>]) -> Vec<usize> {
    let k = points.len();
    if k <= 1 {
        return (0..k).collect();
    }
    let full = 1usize << k;
    let dist = |a: usize, b: usize| (points[a] - points[b]).norm();
    // best[set][last]: shortest path visiting `set`, ending at `last`.
    let mut best = vec![f64::INFINITY; full * k];
    let mut prev = vec![usize::MAX; full * k];
    for i in 0..k {
        best[(1 << i) * k + i] = 0.0;
    }
    for set in 1..full {
        for last in 0..k {
            let here = best[set * k + last];
            if set & (1 << last) == 0 || !here.is_finite() {
                continue;
            }
            for next in 0..k {
                if set & (1 << next) != 0 {
                    continue;
                }
                let s2 = set | (1 << next);
                let cand = here + dist(last, next);
                if cand < best[s2 * k + next] {
                    best[s2 * k + next] = cand;
                    prev[s2 * k + next] = last;
                }
            }
        }
    }
    let all = full - 1;
    let mut last = (0..k)
        .min_by(|&a, &b| best[all * k + a].total_cmp(&best[all * k + b]))
        .unwrap_or(0);
    let mut set = all;
    let mut order = Vec::with_capacity(k);
    loop {
        order.push(last);
        let p = prev[set * k + last];
        set &= !(1 << last);
        if p == usize::MAX {
            break;
        }
        last = p;
    }
    order.reverse();
    order
}

/// Length of the open path through `points` in `order`.
pub fn path_length(points: &[Vector2<f64>], order: &[usize]) -> f64 {
    order
        .windows(2)
        .map(|w| (points[w[0]] - points[w[1]]).norm())
        .sum()
}

/// A polyline flown at constant speed.
#[derive(Debug, Clone)]
pub struct Route {
    waypoints: Vec<Vector3<f64>>,
    speed: f64,
    length: f64,
}

impl Route {
    /// The E-UAV route over `users` (x, y) at altitude `z`, timed so that it starts at the first
    /// GU at t = 0 (slot 0, the initial estimate) and reaches the last at slot `slots`:
    /// speed = length / (slots delta).
    pub fn over_users(users: &[Vector3<f64>], z: f64, slots: usize, slot_s: f64) -> Result<Self> {
        if users.len() < 2 || slots < 2 {
            return Err(Error::Argument {
                name: "route",
                message: "needs at least 2 users and 2 slots".into(),
            });
        }
        let xy: Vec<Vector2<f64>> = users.iter().map(|u| Vector2::new(u.x, u.y)).collect();
        let order = shortest_open_path(&xy);
        let waypoints: Vec<Vector3<f64>> = order
            .iter()
            .map(|&i| Vector3::new(xy[i].x, xy[i].y, z))
            .collect();
        let length = path_length(&xy, &order);
        Ok(Self {
            waypoints,
            speed: length / (slots as f64 * slot_s),
            length,
        })
    }

    /// Total length (m).
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Constant speed (m/s).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The waypoints in flight order.
    pub fn waypoints(&self) -> &[Vector3<f64>] {
        &self.waypoints
    }

    /// State [q; v] at time `t` (s) after the start; held at the end once the route is flown.
    pub fn state_at(&self, t: f64) -> Vector6<f64> {
        let moving = self.speed * t < self.length;
        let mut s = (self.speed * t).clamp(0.0, self.length);
        let segments = self.waypoints.len() - 1;
        for (i, w) in self.waypoints.windows(2).enumerate() {
            let seg = w[1] - w[0];
            let l = seg.norm();
            if s <= l || i + 1 == segments {
                let dir = if l > 0.0 { seg / l } else { Vector3::zeros() };
                let q = w[0] + dir * s.min(l);
                let v = if moving {
                    dir * self.speed
                } else {
                    Vector3::zeros()
                };
                return Vector6::new(q.x, q.y, q.z, v.x, v.y, v.z);
            }
            s -= l;
        }
        let q = self.waypoints[segments];
        Vector6::new(q.x, q.y, q.z, 0.0, 0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn brute_force(points: &[Vector2<f64>]) -> f64 {
        fn permute(rest: &mut Vec<usize>, k: usize, points: &[Vector2<f64>], best: &mut f64) {
            if k == rest.len() {
                *best = best.min(path_length(points, rest));
                return;
            }
            for i in k..rest.len() {
                rest.swap(k, i);
                permute(rest, k + 1, points, best);
                rest.swap(k, i);
            }
        }
        let mut best = f64::INFINITY;
        permute(&mut (0..points.len()).collect(), 0, points, &mut best);
        best
    }

    #[test]
    fn held_karp_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for k in 2..=7 {
            let pts: Vec<_> = (0..k)
                .map(|_| Vector2::new(rng.gen_range(0.0..500.0), rng.gen_range(0.0..500.0)))
                .collect();
            let order = shortest_open_path(&pts);
            let mut sorted = order.clone();
            sorted.sort();
            assert_eq!(sorted, (0..k).collect::<Vec<_>>());
            assert!((path_length(&pts, &order) - brute_force(&pts)).abs() < 1e-9);
        }
    }

    #[test]
    fn route_takes_the_slots_at_constant_speed() {
        let users = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(100.0, 0.0, 0.0),
            Vector3::new(100.0, 50.0, 0.0),
        ];
        let r = Route::over_users(&users, 50.0, 15, 1.0).unwrap();
        assert!((r.length() - 150.0).abs() < 1e-12);
        assert!((r.speed() - 10.0).abs() < 1e-12);
        // An open path and its reverse are equally short: check along whichever was chosen.
        let s = r.state_at(12.0);
        let forward = r.waypoints()[0].x == 0.0;
        let (q, v) = if forward {
            ((100.0, 20.0), (0.0, 10.0))
        } else {
            ((30.0, 0.0), (-10.0, 0.0))
        };
        assert!(
            (s[0] - q.0).abs() < 1e-9 && (s[1] - q.1).abs() < 1e-9 && s[2] == 50.0,
            "{s:?}"
        );
        assert!((s[3] - v.0).abs() < 1e-12 && (s[4] - v.1).abs() < 1e-12);
        let end = r.state_at(1e9);
        let last = r.waypoints()[2];
        assert!((end[0] - last.x).abs() < 1e-9 && (end[1] - last.y).abs() < 1e-9 && end[4] == 0.0);
    }
}

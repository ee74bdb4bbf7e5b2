//! Relief of the user that the screen rejects: a beam that gives up zero forcing for less power.
//!
//! The screen ([`Schedule::screen`]) rejects a schedule when some user's leakage floor
//! p_i sigma^2 - p_i gamma p_e / (p_i + gamma p_e) |eta2|^2 exceeds the limit whatever its mask:
//! the worst-case wiretap channel turns toward the beam, where the AN (confined to v^) has no
//! component, so only a beam of less power p_i can pass. Zero forcing spends p_i = Gamma' |c_i|^2
//! / g_i, with |c_i|^2 = (G^{-1})_ii large for a user correlated with the others; the paper's SDP
//! lets beams interfere instead. Where exactly one user h fails the screen, it gets the beam
//! between zero forcing and matched filtering,
//!
//!   x = (1 - alpha) c_h + alpha u_h,   u_h^H x = 1 for every alpha (u_h^H c_h = u_h^H u_h = 1),
//!   |x|^2 = 1 + (|c_h|^2 - 1) (1 - alpha)^2,
//!
//! from |c_h|^2 (zero forcing) down to 1 (the matched filter, the least power that meets its
//! SINR). The other users hear u_l^H x = alpha G_lh (u_l^H c_h = 0), so alpha minimises the
//! price |x|^2 + (1 / mu) sum_{l != h} nu_l |u_l^H x|^2, nu_l = Gamma' |c_l|^2 the power that
//! zero-forcing user l must add per unit of interference it hears:
//!
//!   alpha = (|c_h|^2 - 1) / (|c_h|^2 - 1 + S / mu),   S = sum_{l != h} nu_l |G_lh|^2.
//!
//! mu = 1 prices the schedule's total power; while user h still fails the screen, mu grows by
//! [`RELIEF_GROWTH`] (alpha toward the matched filter), at most [`RELIEF_STEPS`] steps, each
//! O(K~) after one pass of K~ + 1 inner products over u_h (|G_lh|^2 and u_h^H e). The
//! zero-forcing beams
//! stay orthogonal to every other served user, the relieved one included, so only the relieved
//! beam interferes: user h's SINR is g_h p_h / |x|^2 (nothing reaches it), so p_h = Gamma' |x|^2
//! / g_h, and the zero-forcing users' powers absorb the interference exactly, p_l = Gamma'
//! |c_l|^2 (1 / g_l + p_h alpha^2 |G_lh|^2 / |x|^2). The AN and the masks stay along v^,
//! orthogonal to every served channel, so the masking runs unchanged in the user's basis (x^,
//! v^). Relief only raises the other users' powers and lowers the AN's, so it is tried only
//! where one user fails the screen ([`Schedule::screen`]) and would pass it at its matched
//! filter's power.

// Negated comparisons are deliberate: a NaN must fail every acceptance test.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::*;
use crate::array::dotc_many;

/// Relief steps per schedule: mu = 1, then times [`RELIEF_GROWTH`] while the relieved user
/// fails the screen.
pub const RELIEF_STEPS: usize = 4;
/// Factor on mu when the relieved user fails the screen again.
pub const RELIEF_GROWTH: f64 = 4.0;

/// The relieved user of a schedule and its beam x = (1 - alpha) c_h + alpha u_h.
#[derive(Clone, Copy)]
pub(super) struct Relief<T: Real> {
    /// Its position in the schedule (`None`: zero forcing for every user).
    pub(super) user: Option<usize>,
    /// The blend alpha.
    pub(super) alpha: T,
    /// |x| (u_h^H x = 1).
    pub(super) norm: T,
}

impl<T: Real> Relief<T> {
    /// No user relieved.
    pub(super) fn none() -> Self {
        Self {
            user: None,
            alpha: T::zero(),
            norm: T::one(),
        }
    }
}

impl<T: Real> Schedule<T> {
    /// Relief of schedule position `h`, the one user the screen rejects (see the module;
    /// `channels` the problem's). `true` once the screen passes (the masking then decides),
    /// `false` where no relief passes it: not even at the matched filter's power Gamma' / g_h
    /// with the AN power of zero forcing (relief raises every other power and lowers the
    /// AN's), or another user fails by the interference it hears.
    pub(super) fn relieve(
        &mut self,
        pre: &Prepared<T>,
        h: usize,
        channels: &[Steering<T>; K_MAX],
    ) -> bool {
        let k = self.k;
        if self
            .screen_excess(pre, pre.sinr_design / pre.gain[h], self.an_power(pre))
            .is_some()
        {
            return false;
        }
        // |G_lh|^2 = |u_l^H u_h|^2 and u_h^H e, in one pass over u_h (kept out of `Factor`,
        // whose build computes the Gram matrix: storing it there grew the allocation stage's
        // frame 1 588 -> 2 868 B on the Cortex-M4F).
        let Some(uh) = channels.get(pre.order[h]) else {
            return false;
        };
        let mut hs = [&pre.e; K_MAX + 1];
        for l in 0..k {
            match channels.get(pre.order[l]) {
                Some(x) => hs[l] = x,
                None => return false,
            }
        }
        let mut dots = [Complex::new(T::zero(), T::zero()); K_MAX + 1];
        dotc_many(uh, &hs[..=k], &mut dots);
        let mut gram2 = [T::zero(); K_MAX];
        for l in 0..k {
            let scale = pre.inv[l] * pre.inv[h];
            gram2[l] = dots[l].norm_sqr() * scale * scale;
        }
        let c2 = self.c2[h];
        // S = sum_{l != h} nu_l |G_lh|^2; c_h^H e = eta1_h |c_h| and u_h^H e.
        let mut price = T::zero();
        for l in (0..k).filter(|&l| l != h) {
            price += pre.sinr_design * self.c2[l] * gram2[l];
        }
        let (ce, ue) = (self.eta1[h].scale(c2.root()), dots[k].scale(pre.inv[h]));
        let spread = (c2 - T::one()).at_least(T::zero());
        let mut mu = T::one();
        for _ in 0..RELIEF_STEPS {
            let denominator = spread + price / mu;
            let alpha = if denominator > T::zero() {
                spread / denominator
            } else {
                T::zero()
            };
            let b = T::one() - alpha;
            let norm = (T::one() + spread * b * b).root();
            self.relief = Relief {
                user: Some(h),
                alpha,
                norm,
            };
            self.eta1[h] = (ce.scale(b) + ue.scale(alpha)).unscale(norm);
            let p_e = self.relief_powers(pre, &gram2);
            if !(p_e > T::zero()) {
                return false;
            }
            // The user the screen rejects most.
            let mut worst = None;
            for i in 0..k {
                if let Some(r) = self.screen_excess(pre, self.p[i], p_e) {
                    if worst.is_none_or(|(_, w)| r > w) {
                        worst = Some((i, r));
                    }
                }
            }
            match worst {
                None => return true,
                // The relieved user still fails: closer to the matched filter.
                Some((i, _)) if i == h => mu *= T::lit(RELIEF_GROWTH),
                // Another user fails by the interference it hears: more alpha only adds to it.
                Some(_) => return false,
            }
        }
        false
    }

    /// Every user's power for the relieved beam (see the module; `gram2` the |G_lh|^2); the AN
    /// power left ([`Schedule::an_power`]).
    fn relief_powers(&mut self, pre: &Prepared<T>, gram2: &[T; K_MAX]) -> T {
        let Some(h) = self.relief.user else {
            return self.an_power(pre);
        };
        let (gd, r) = (pre.sinr_design, &self.relief);
        let n2 = r.norm * r.norm;
        let p_h = gd * n2 / pre.gain[h];
        // p_h alpha^2 / |x|^2: what the others hear of the relieved beam, per |G_lh|^2.
        let heard = p_h * r.alpha * r.alpha / n2;
        for l in 0..self.k {
            let p = if l == h {
                p_h
            } else {
                gd * self.c2[l] * (T::one() / pre.gain[l] + heard * gram2[l])
            };
            self.p[l] = p;
            self.sqrt_p[l] = p.root();
        }
        self.an_power(pre)
    }
}

//! The configuration of the on-board system as one validated value: Table I ([`Params`]), the
//! GU positions, the mission ([`Mission`]: lambda, omega, L, bound margin), the tracker
//! ([`TrackerConfig`]) and the navigator ([`NavConfig`]). It is made in one place,
//! [`Config::new`], which checks every part; a host's scenario file and a firmware's recording
//! both become a `Config` that way, and [`crate::onboard::Onboard`] takes nothing else.

use crate::mission::Mission;
use crate::navigation::NavConfig;
use crate::params::Params;
use crate::tracking::TrackerConfig;
use crate::{Error, Real, K_MAX};
use nalgebra::Vector3;

/// A validated configuration (module docs). Its parts are read through the accessors; a part
/// is changed by making a new `Config` (e.g. [`Config::with_mission`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config<T> {
    params: Params<T>,
    users: [Vector3<T>; K_MAX],
    mission: Mission<T>,
    tracker: TrackerConfig<T>,
    navigation: NavConfig<T>,
}

impl<T: Real> Config<T> {
    /// Validates and bundles the parts: `params` ([`Params::validate`]), exactly
    /// `params.users` GU positions, each finite, on the ground (z = 0) and inside the area
    /// `[q_min, q_max]` horizontally (the paper's GUs lie below the box the UAVs fly in), the
    /// mission ([`Mission::validate`]), the tracker ([`TrackerConfig::validate`]) and the
    /// navigator ([`NavConfig::validate`]). The error names the part and the field.
    pub fn new(
        params: Params<T>,
        users: &[Vector3<T>],
        mission: Mission<T>,
        tracker: TrackerConfig<T>,
        navigation: NavConfig<T>,
    ) -> Result<Self, Error> {
        params.validate()?;
        if users.len() != params.users {
            return Err(Error::InvalidParameter {
                field: "users",
                reason: "needs one GU position per user",
            });
        }
        let mut positions = [Vector3::zeros(); K_MAX];
        for (index, (p, u)) in positions.iter_mut().zip(users).enumerate() {
            let bad = |reason| Err(Error::InvalidUser { index, reason });
            if !u.iter().all(|x| x.is_finite()) {
                return bad("the position must be finite");
            }
            let inside = (0..2).all(|a| u[a] >= params.q_min[a] && u[a] <= params.q_max[a]);
            if !inside {
                return bad("lies outside the area [q_min, q_max] (horizontally)");
            }
            if u.z != T::zero() {
                return bad("is not on the ground (z = 0)");
            }
            *p = *u;
        }
        mission.validate()?;
        tracker.validate()?;
        navigation.validate()?;
        Ok(Self {
            params,
            users: positions,
            mission,
            tracker,
            navigation,
        })
    }

    /// Table I.
    pub fn params(&self) -> &Params<T> {
        &self.params
    }

    /// The GU positions (entries past `params.users` are zero).
    pub fn users(&self) -> &[Vector3<T>; K_MAX] {
        &self.users
    }

    /// The mission.
    pub fn mission(&self) -> &Mission<T> {
        &self.mission
    }

    /// The tracker's configuration.
    pub fn tracker(&self) -> &TrackerConfig<T> {
        &self.tracker
    }

    /// The navigator's configuration.
    pub fn navigation(&self) -> &NavConfig<T> {
        &self.navigation
    }

    /// The same configuration with another (validated) mission.
    pub fn with_mission(self, mission: Mission<T>) -> Result<Self, Error> {
        mission.validate()?;
        Ok(Self { mission, ..self })
    }

    /// The same configuration with another (validated) tracker.
    pub fn with_tracker(self, tracker: TrackerConfig<T>) -> Result<Self, Error> {
        tracker.validate()?;
        Ok(Self { tracker, ..self })
    }

    /// The same configuration in another scalar type (each real rounded once), validated
    /// again: rounding can leave a range (e.g. lambda = 0.99999999 becomes 1 in `f32`).
    pub fn cast<U: Real>(&self) -> Result<Config<U>, Error> {
        let users = self.users.map(|u| u.map(crate::cast));
        Config::new(
            self.params.cast(),
            &users[..self.params.users],
            self.mission.cast(),
            self.tracker.cast(),
            self.navigation.cast(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn users() -> [Vector3<f64>; 2] {
        [
            Vector3::new(100.0, 200.0, 0.0),
            Vector3::new(300.0, 50.0, 0.0),
        ]
    }

    fn config(users: &[Vector3<f64>]) -> Result<Config<f64>, Error> {
        let mut params = Params::table_i();
        params.users = 2;
        Config::new(
            params,
            users,
            Mission::paper(),
            TrackerConfig::paper(),
            NavConfig::paper(),
        )
    }

    #[test]
    fn a_gu_outside_the_area_or_off_the_ground_is_refused() {
        let c = config(&users()).unwrap();
        assert_eq!(c.users()[1], users()[1]);
        assert_eq!(c.users()[2], Vector3::zeros());
        let reason = |u: &[Vector3<f64>]| match config(u) {
            Err(Error::InvalidUser { index, reason }) => (index, reason),
            other => panic!("{other:?}"),
        };
        let mut far = users();
        far[0].x = -5000.0;
        assert_eq!(reason(&far).0, 0);
        assert!(reason(&far).1.contains("outside the area"));
        let mut up = users();
        up[1].z = 3.0;
        assert_eq!(reason(&up), (1, "is not on the ground (z = 0)"));
        let mut nan = users();
        nan[1].y = f64::NAN;
        assert_eq!(reason(&nan), (1, "the position must be finite"));
        assert!(matches!(
            config(&users()[..1]),
            Err(Error::InvalidParameter { field: "users", .. })
        ));
    }

    #[test]
    fn cast_validates_again() {
        let c = config(&users()).unwrap();
        let f = c.cast::<f32>().unwrap();
        assert_eq!(f.params().users, 2);
        let near_one = Mission {
            chase: 0.999_999_999,
            ..Mission::paper()
        };
        let c = c.with_mission(near_one).unwrap();
        assert!(matches!(
            c.cast::<f32>(),
            Err(Error::InvalidParameter { field: "chase", .. })
        ));
    }
}

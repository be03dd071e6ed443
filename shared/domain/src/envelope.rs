//! A vehicle's performance envelope: what the coordinator's planning needs to know of how a
//! vehicle flies, without depending on the vehicle's own crate. The fixed-wing agent advertises
//! its envelope in its status (computed from its controller: the bank-limited turn radius and
//! the climb its tube MPC's throttle band can hold); a fleet file may give one instead.

use serde::{Deserialize, Serialize};

/// How a survey aircraft can fly the grid the coordinator plans for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerformanceEnvelope {
    /// The radius the turns between transects are planned at, m (the bank-limited radius at
    /// survey speed, with a margin).
    pub turn_radius_m: f64,
    /// The largest heading change between two consecutive waypoints of a planned turn, rad.
    pub turn_step_rad: f64,
    /// The steepest climb or descent the aircraft holds at survey speed, rise over run.
    pub climb_gradient_max: f64,
}

impl PerformanceEnvelope {
    /// Refuses values no planner can use; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v > lo && v <= hi {
                Ok(())
            } else {
                Err(format!("{name} must be in ({lo}, {hi}], got {v}"))
            }
        };
        check("turn_radius_m", self.turn_radius_m, 0.0, 10_000.0)?;
        check(
            "turn_step_rad",
            self.turn_step_rad,
            0.0,
            std::f64::consts::FRAC_PI_2,
        )?;
        check("climb_gradient_max", self.climb_gradient_max, 0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nonsense_is_refused_with_the_field_named() {
        let ok = PerformanceEnvelope {
            turn_radius_m: 50.0,
            turn_step_rad: 0.5,
            climb_gradient_max: 0.01,
        };
        assert!(ok.validate().is_ok());
        let bad = PerformanceEnvelope {
            turn_radius_m: f64::NAN,
            ..ok
        };
        assert!(bad.validate().unwrap_err().contains("turn_radius_m"));
        let bad = PerformanceEnvelope {
            climb_gradient_max: 0.0,
            ..ok
        };
        assert!(bad.validate().unwrap_err().contains("climb_gradient_max"));
        let bad = PerformanceEnvelope {
            turn_step_rad: 3.0,
            ..ok
        };
        assert!(bad.validate().unwrap_err().contains("turn_step_rad"));
    }
}

//! The performance envelope each kind advertises in its status, for the coordinator's planning
//! (which knows no vehicle crate): the fixed-wing's planned survey turn radius, the heading step
//! of its planned turns and the steepest climb its tube MPC's tightened throttle band can hold,
//! all from the controller it flies with. The ground and rotary kinds advertise none today.

use vigna_domain::{PerformanceEnvelope, VehicleKind};

/// The envelope of a vehicle of `kind` flying with its default controller.
pub fn performance_envelope(kind: VehicleKind) -> Result<Option<PerformanceEnvelope>, String> {
    match kind {
        VehicleKind::FixedWing => {
            let controller = vigna_fixedwing::FlightControllerConfig::default();
            let guidance = &controller.guidance;
            let climb = vigna_fixedwing::control::climb_gradient_limit(&controller)
                .map_err(|e| format!("climb limit: {e}"))?;
            let envelope = PerformanceEnvelope {
                turn_radius_m: guidance.survey_turn_radius_m(),
                turn_step_rad: guidance.survey_turn_step_rad(),
                climb_gradient_max: climb,
            };
            envelope.validate()?;
            Ok(Some(envelope))
        }
        VehicleKind::Ugv4ws | VehicleKind::Quadrotor => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixed_wing_advertises_the_turns_and_climbs_its_controller_flies() {
        let e = performance_envelope(VehicleKind::FixedWing)
            .unwrap()
            .unwrap();
        // 1.25 × the 20°-bank radius at survey speed, 30° steps, a climb under 2 %
        assert!((40.0..60.0).contains(&e.turn_radius_m), "{e:?}");
        assert!((e.turn_step_rad - 30f64.to_radians()).abs() < 1e-12);
        assert!(
            e.climb_gradient_max > 0.001 && e.climb_gradient_max < 0.02,
            "{e:?}"
        );
        assert_eq!(performance_envelope(VehicleKind::Ugv4ws).unwrap(), None);
    }
}

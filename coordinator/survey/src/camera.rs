//! Camera geometry of a nadir frame camera over flat ground (pinhole model).
//!
//! With pixel pitch p = sensor width / pixels across (µm), focal length f and height above
//! ground H (PAPER-FACTS.md, "Derived numbers"; the paper's section 2 and Mascarello et al. 2017):
//! - GSD = H · p / f, so H = GSD · f / p;
//! - footprint across track = H · sensor width / f, along track = H · sensor height / f
//!   (the sensor's long side is mounted across track);
//! - transect spacing = (1 − side overlap) · footprint across;
//! - trigger distance = (1 − front overlap) · footprint along, and the largest ground speed that
//!   keeps the front overlap at trigger rate r is trigger distance · r.
//!
//! With non-square pixels the GSD is the coarser of the two directions, so a requested GSD is met
//! in both.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A nadir frame camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Sensor width (the side mounted across track), mm.
    pub sensor_width_mm: f64,
    /// Sensor height (along track), mm.
    pub sensor_height_mm: f64,
    /// Pixels across the sensor width.
    pub pixels_across: u32,
    /// Pixels along the sensor height.
    pub pixels_along: u32,
    /// Focal length, mm.
    pub focal_length_mm: f64,
    /// Trigger rate (images per second), Hz.
    pub trigger_rate_hz: f64,
}

impl Default for Camera {
    /// The MicaSense RedEdge of the case study: 1280 × 960 px on 4.8 × 3.6 mm, f = 5.4 mm, 1 Hz.
    fn default() -> Self {
        Self::micasense_rededge()
    }
}

/// What is wrong with a camera, an overlap or a height.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CameraError {
    #[error("camera: {field} must be finite and > 0, got {value}")]
    NotPositive { field: &'static str, value: f64 },
    #[error("camera: {field} must be at least 1 pixel")]
    NoPixels { field: &'static str },
    #[error("{which} overlap must be in [0, 100) %, got {pct} %")]
    Overlap { which: &'static str, pct: f64 },
}

fn positive(field: &'static str, value: f64) -> Result<f64, CameraError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(CameraError::NotPositive { field, value })
    }
}

/// Checks an overlap given in per cent: 0 ≤ pct < 100. Returns it as a fraction.
pub fn overlap_fraction(which: &'static str, pct: f64) -> Result<f64, CameraError> {
    if pct.is_finite() && (0.0..100.0).contains(&pct) {
        Ok(pct / 100.0)
    } else {
        Err(CameraError::Overlap { which, pct })
    }
}

impl Camera {
    /// The MicaSense RedEdge (PAPER-FACTS.md, Phase 1).
    pub fn micasense_rededge() -> Self {
        Self {
            sensor_width_mm: 4.8,
            sensor_height_mm: 3.6,
            pixels_across: 1280,
            pixels_along: 960,
            focal_length_mm: 5.4,
            trigger_rate_hz: 1.0,
        }
    }

    /// Checks every field (finite, positive, at least one pixel).
    pub fn validate(&self) -> Result<(), CameraError> {
        positive("sensor width (mm)", self.sensor_width_mm)?;
        positive("sensor height (mm)", self.sensor_height_mm)?;
        positive("focal length (mm)", self.focal_length_mm)?;
        positive("trigger rate (Hz)", self.trigger_rate_hz)?;
        if self.pixels_across == 0 {
            return Err(CameraError::NoPixels {
                field: "pixels across",
            });
        }
        if self.pixels_along == 0 {
            return Err(CameraError::NoPixels {
                field: "pixels along",
            });
        }
        Ok(())
    }

    /// The coarser pixel pitch of the two sensor directions, in metres.
    pub fn pixel_pitch_m(&self) -> f64 {
        let across = self.sensor_width_mm / f64::from(self.pixels_across.max(1));
        let along = self.sensor_height_mm / f64::from(self.pixels_along.max(1));
        across.max(along) * 1e-3
    }

    fn focal_m(&self) -> f64 {
        self.focal_length_mm * 1e-3
    }

    /// Ground sample distance (m/px) at a height above ground (m): GSD = H · p / f.
    pub fn gsd_at(&self, agl_m: f64) -> f64 {
        agl_m * self.pixel_pitch_m() / self.focal_m()
    }

    /// Height above ground (m) that gives a ground sample distance (m/px): H = GSD · f / p.
    pub fn agl_for_gsd(&self, gsd_m: f64) -> f64 {
        gsd_m * self.focal_m() / self.pixel_pitch_m()
    }

    /// Image footprint across track (m) at a height above ground.
    pub fn footprint_across(&self, agl_m: f64) -> f64 {
        agl_m * self.sensor_width_mm / self.focal_length_mm
    }

    /// Image footprint along track (m) at a height above ground.
    pub fn footprint_along(&self, agl_m: f64) -> f64 {
        agl_m * self.sensor_height_mm / self.focal_length_mm
    }

    /// Distance between transects (m) for a side overlap given as a fraction in [0, 1).
    pub fn transect_spacing(&self, agl_m: f64, side_overlap: f64) -> f64 {
        (1.0 - side_overlap) * self.footprint_across(agl_m)
    }

    /// Distance between consecutive images (m) for a front overlap fraction in [0, 1).
    pub fn trigger_distance(&self, agl_m: f64, front_overlap: f64) -> f64 {
        (1.0 - front_overlap) * self.footprint_along(agl_m)
    }

    /// Largest ground speed (m/s) that keeps the front overlap at the trigger rate.
    pub fn max_ground_speed(&self, agl_m: f64, front_overlap: f64) -> f64 {
        self.trigger_distance(agl_m, front_overlap) * self.trigger_rate_hz
    }

    /// Front overlap (fraction) actually obtained at a ground speed and the trigger rate.
    pub fn front_overlap_at(&self, agl_m: f64, ground_speed_mps: f64) -> f64 {
        1.0 - ground_speed_mps / (self.trigger_rate_hz * self.footprint_along(agl_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn rededge_known_values_at_150_m() {
        let c = Camera::default();
        c.validate().expect("default camera is valid");
        // 150 m · 3.75 µm / 5.4 mm = 0.10417 m/px.
        assert!((c.gsd_at(150.0) - 0.104_166_7).abs() < 1e-6);
        assert!((c.footprint_across(150.0) - 133.333).abs() < 1e-2);
        assert!((c.footprint_along(150.0) - 100.0).abs() < 1e-9);
        // 85 % front overlap at 1 Hz: 0.15 · 100 m per second.
        assert!((c.trigger_distance(150.0, 0.85) - 15.0).abs() < 1e-9);
        assert!((c.max_ground_speed(150.0, 0.85) - 15.0).abs() < 1e-9);
        assert!((c.front_overlap_at(150.0, 12.0) - 0.88).abs() < 1e-12);
        // 70 % side overlap: 40 m between transects.
        assert!((c.transect_spacing(150.0, 0.70) - 40.0).abs() < 1e-9);
        // GSD 0.10 m/px needs 144 m.
        assert!((c.agl_for_gsd(0.10) - 144.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_camera_and_overlap() {
        let c = Camera {
            focal_length_mm: 0.0,
            ..Camera::default()
        };
        assert!(matches!(c.validate(), Err(CameraError::NotPositive { .. })));
        let c = Camera {
            trigger_rate_hz: f64::NAN,
            ..Camera::default()
        };
        assert!(c.validate().is_err());
        let c = Camera {
            pixels_along: 0,
            ..Camera::default()
        };
        assert!(c.validate().is_err());
        assert!(overlap_fraction("front", 100.0).is_err());
        assert!(overlap_fraction("front", -1.0).is_err());
        assert!(overlap_fraction("side", f64::INFINITY).is_err());
        assert_eq!(overlap_fraction("side", 0.0), Ok(0.0));
        let msg = overlap_fraction("front", 100.0).unwrap_err().to_string();
        assert!(msg.contains("front overlap"), "{msg}");
    }

    #[test]
    fn coarser_pitch_wins_for_non_square_pixels() {
        let c = Camera {
            pixels_along: 480, // 7.5 µm along, 3.75 µm across
            ..Camera::default()
        };
        assert!((c.pixel_pitch_m() - 7.5e-6).abs() < 1e-15);
    }

    proptest! {
        #[test]
        fn gsd_and_agl_are_inverse(agl in 1.0f64..2000.0, f in 2.0f64..50.0) {
            let c = Camera { focal_length_mm: f, ..Camera::default() };
            let back = c.agl_for_gsd(c.gsd_at(agl));
            prop_assert!((back - agl).abs() < 1e-9 * agl);
        }

        #[test]
        fn overlap_at_max_speed_is_the_requested_one(agl in 10.0f64..500.0, front in 0.0f64..0.99) {
            let c = Camera::default();
            let v = c.max_ground_speed(agl, front);
            prop_assert!((c.front_overlap_at(agl, v) - front).abs() < 1e-9);
        }
    }
}

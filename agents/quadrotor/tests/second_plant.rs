//! The vehicle seam, proved: the quadrotor's controller and the step-wise flight, unchanged,
//! fly a plant written here, which is not the one they were tuned on: 12 % heavier than the
//! controller believes (a payload nobody told it of) with 20 % more inertia, thrust and
//! torques that reach their command through a first-order lag twice the simulator's rotor
//! lag, a steady 3 m/s crosswind on a linear drag, and no ground truth (the figures come from
//! the plant's measurements, as on a real vehicle).

use vigna_quadrotor::control::QuadrotorPlant;
use vigna_quadrotor::error::QuadError;
use vigna_quadrotor::model::{G, QuadAirframe, QuadCommand, State12, idx};
use vigna_quadrotor::scenario::{synthetic_block, synthetic_terrain};
use vigna_quadrotor::sim::{Flight, FlightWorld, QuadConfig, fly_passes};
use vigna_quadrotor::wind::QuadWindConfig;

/// A rigid body under thrust along its z axis and body torques, integrated by semi-implicit
/// Euler at 1 ms, resting on the ground where the net force pushes it down.
struct HeavyLaggyQuad {
    mass_kg: f64,
    inertia: [f64; 3],
    limits: vigna_quadrotor::model::InputLimits,
    tau_s: f64,
    wind: [f64; 3],
    drag_n_per_mps: f64,
    x: State12,
    /// The thrust and torques acting now (lagging the command).
    acting: [f64; 4],
    time_s: f64,
}

impl HeavyLaggyQuad {
    fn new(af: &QuadAirframe, home: [f64; 2]) -> Self {
        let mut x = State12::zeros();
        x[idx::X] = home[0];
        x[idx::Y] = home[1];
        x[idx::Z] = synthetic_terrain(home[0], home[1]);
        Self {
            mass_kg: af.mass_kg * 1.12,
            inertia: af.inertia.map(|j| 1.2 * j),
            limits: af.limits,
            tau_s: 2.0 * af.cfg.rotor_time_constant_s,
            wind: [0.0, 3.0, 0.0],
            drag_n_per_mps: 0.3,
            x,
            acting: [0.0; 4],
            time_s: 0.0,
        }
    }

    fn substep(&mut self, cmd: &QuadCommand, h: f64) {
        let c = self.limits.clip(cmd);
        let target = [c.thrust_n, c.torque_nm[0], c.torque_nm[1], c.torque_nm[2]];
        let k = 1.0 - (-h / self.tau_s).exp();
        for (a, t) in self.acting.iter_mut().zip(target) {
            *a += (t - *a) * k;
        }
        let x = &mut self.x;
        let (phi, theta, psi) = (x[idx::PHI], x[idx::THETA], x[idx::PSI]);
        // body z axis in ENU (Z-Y-X Euler angles)
        let (sf, cf) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = psi.sin_cos();
        let zb = [cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf];
        let mut acc = [0.0; 3];
        for i in 0..3 {
            let v = x[idx::VX + i];
            acc[i] =
                (zb[i] * self.acting[0] - self.drag_n_per_mps * (v - self.wind[i])) / self.mass_kg;
        }
        acc[2] -= G;
        let w = [x[idx::P], x[idx::Q], x[idx::R]];
        let j = self.inertia;
        let wdot = [
            (self.acting[1] - (j[2] - j[1]) * w[1] * w[2]) / j[0],
            (self.acting[2] - (j[0] - j[2]) * w[2] * w[0]) / j[1],
            (self.acting[3] - (j[1] - j[0]) * w[0] * w[1]) / j[2],
        ];
        for i in 0..3 {
            x[idx::P + i] += wdot[i] * h;
            x[idx::VX + i] += acc[i] * h;
            x[idx::X + i] += x[idx::VX + i] * h;
        }
        let (p, q, r) = (x[idx::P], x[idx::Q], x[idx::R]);
        let tt = theta.tan();
        x[idx::PHI] += (p + (q * sf + r * cf) * tt) * h;
        x[idx::THETA] += (q * cf - r * sf) * h;
        x[idx::PSI] += (q * sf + r * cf) / ct.max(1e-3) * h;
        let g = synthetic_terrain(x[idx::X], x[idx::Y]);
        if x[idx::Z] <= g {
            x[idx::Z] = g;
            if x[idx::VZ] < 0.0 {
                for i in [
                    idx::VX,
                    idx::VY,
                    idx::VZ,
                    idx::PHI,
                    idx::THETA,
                    idx::P,
                    idx::Q,
                    idx::R,
                ] {
                    x[i] = 0.0;
                }
            }
        }
    }
}

impl QuadrotorPlant for HeavyLaggyQuad {
    fn measure(&mut self) -> Result<State12, QuadError> {
        Ok(self.x)
    }

    fn apply(&mut self, cmd: &QuadCommand, dt_s: f64) -> Result<(), QuadError> {
        let n = (dt_s / 1e-3).round().max(1.0) as usize;
        for _ in 0..n {
            self.substep(cmd, dt_s / n as f64);
        }
        self.time_s += dt_s;
        if self.x.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(QuadError::NonFinite("second plant state"))
        }
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }
}

#[test]
fn the_controller_flies_a_plant_it_was_not_tuned_on() {
    let b = synthetic_block(30.0, 2.8, 0.4);
    let cfg = QuadConfig {
        wind: QuadWindConfig::calm(),
        ..QuadConfig::default()
    };
    let af = QuadAirframe::new(&cfg.airframe).expect("airframe");
    let plant = HeavyLaggyQuad::new(&af, b.home);
    let world = FlightWorld::map_only(&synthetic_terrain, &b.rows);
    let mut flight =
        Flight::in_world(&b.path, b.home, &cfg, world, Box::new(plant)).expect("flight");
    while !flight.is_done() {
        flight.step().expect("step");
    }
    let m = flight.finish().metrics;
    let sim = fly_passes(&b.path, b.home, &cfg, &synthetic_terrain, &b.rows, 1)
        .expect("flight on the simulation")
        .metrics;
    eprintln!("second plant {m:?}\nthe simulation {sim:?}");
    assert_eq!(m.passes_done, m.passes_total, "{m:?}");
    assert!(m.landed && m.landing_error_m < 0.5, "{m:?}");
    assert!(m.dev_max_pct <= 10.0, "{m:?}");
    assert!(m.agl_err_max_m <= 0.3, "{m:?}");
    assert!(m.row_clearance_min_m >= 1.0, "{m:?}");
    assert_eq!(m.mpc_failures, 0, "{m:?}");
    // the flight was this plant's: the crosswind and the extra mass show in the deviation,
    // and a plant without ground truth reports no rotor figures
    assert!((m.pos_dev_rms_m - sim.pos_dev_rms_m).abs() > 1e-3, "{m:?}");
    assert_eq!(m.rotor_saturation_steps, 0);
    assert_eq!(m.thrust_shortfall_steps, 0);
}

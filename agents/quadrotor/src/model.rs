//! Nonlinear rigid-body model of a Q4T-class quadrotor (X configuration), its input limits and
//! the rotor mixer.
//!
//! Frames: world = local ENU (x east, y north, z up, metres); body = FLU (x forward, y left,
//! z up). Attitude as ZYX Euler angles, `R = Rz(ψ)·Ry(θ)·Rx(φ)`.
//!
//! Equations (Powers, Mellinger & Kumar 2015; the paper's footnote 15):
//! - translation: `m·v̇ = R·[0,0,T]ᵀ − m·g·e3 + F_drag(v − w)`, with
//!   `F_drag = −c_lin·(v−w) − ½·ρ·CdA·|v−w|·(v−w)` and `w` the wind;
//! - Euler-angle kinematics: `φ̇ = p + (q sinφ + r cosφ) tanθ`, `θ̇ = q cosφ − r sinφ`,
//!   `ψ̇ = (q sinφ + r cosφ)/cosθ`;
//! - rotation: `J·ω̇ = τ − ω × J·ω − c_ω·ω`;
//! - rotors (first order): `ḟᵢ = (sat(fᵢ,cmd) − fᵢ)/τ_m`, thrust and torques from the rotor
//!   thrusts by the mixer `[T, τφ, τθ, τψ]ᵀ = M·f`.
//!
//! Inertia (chosen and documented here, the paper gives none): four rotor assemblies (U5 motor,
//! propeller, ESC, arm tip) of 0.22 kg each at half the 620 mm diagonal (0.31 m, arms at 45° to
//! the body axes); the rest of the 2 kg net mass as a central box of 0.22 × 0.22 × 0.10 m; the
//! payload (battery included) as a central box of 0.20 × 0.14 × 0.10 m. At 5 kg take-off this
//! gives `J ≈ diag(0.055, 0.057, 0.109) kg·m²`.

use nalgebra::{Matrix3, Matrix4, SVector, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use crate::error::QuadError;

/// Standard gravity, m/s².
pub const G: f64 = 9.80665;
/// Air density at the vineyard's altitude (about 300 m a.s.l.), kg/m³.
pub const RHO: f64 = 1.19;

/// The 12-dimensional rigid-body state `[x y z vx vy vz φ θ ψ p q r]` (ENU, rad, rad/s).
pub type State12 = SVector<f64, 12>;

/// Index constants into [`State12`].
pub mod idx {
    /// East position.
    pub const X: usize = 0;
    /// North position.
    pub const Y: usize = 1;
    /// Up position.
    pub const Z: usize = 2;
    /// East velocity.
    pub const VX: usize = 3;
    /// North velocity.
    pub const VY: usize = 4;
    /// Up velocity.
    pub const VZ: usize = 5;
    /// Roll.
    pub const PHI: usize = 6;
    /// Pitch.
    pub const THETA: usize = 7;
    /// Yaw.
    pub const PSI: usize = 8;
    /// Body roll rate.
    pub const P: usize = 9;
    /// Body pitch rate.
    pub const Q: usize = 10;
    /// Body yaw rate.
    pub const R: usize = 11;
}

/// A control command: total thrust and the three body torques.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuadCommand {
    /// Total thrust along body z, N.
    pub thrust_n: f64,
    /// Body torques `[τφ, τθ, τψ]`, N·m.
    pub torque_nm: [f64; 3],
}

impl QuadCommand {
    /// As a vector `[T, τφ, τθ, τψ]`.
    pub fn as_vec(&self) -> Vector4<f64> {
        Vector4::new(
            self.thrust_n,
            self.torque_nm[0],
            self.torque_nm[1],
            self.torque_nm[2],
        )
    }
    /// From a vector `[T, τφ, τθ, τψ]`.
    pub fn from_vec(u: &Vector4<f64>) -> Self {
        Self {
            thrust_n: u[0],
            torque_nm: [u[1], u[2], u[3]],
        }
    }
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.thrust_n.is_finite() && self.torque_nm.iter().all(|v| v.is_finite())
    }
}

/// Airframe parameters of the Q4T class (defaults from the paper's §2 and PAPER-FACTS.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadAirframeConfig {
    /// Net mass without payload and battery, kg (paper: about 2 kg).
    pub net_mass_kg: f64,
    /// Payload including the battery, kg.
    pub payload_kg: f64,
    /// Maximum take-off mass, kg (paper: 5 kg).
    pub max_takeoff_mass_kg: f64,
    /// Maximum thrust of one rotor, N (paper: about 2.5 kg, i.e. 24.5 N).
    pub rotor_max_thrust_n: f64,
    /// Idle (minimum) thrust of one armed rotor, N.
    pub rotor_min_thrust_n: f64,
    /// Motor-to-motor diagonal, m (paper: 620 mm).
    pub diagonal_m: f64,
    /// Mass of one rotor assembly (motor, propeller, ESC, arm tip), kg.
    pub rotor_assembly_mass_kg: f64,
    /// Rotor reaction torque per newton of thrust, m.
    pub yaw_moment_coeff_m: f64,
    /// First-order rotor time constant, s.
    pub rotor_time_constant_s: f64,
    /// Linear (rotor) drag coefficient, N per m/s of air-relative velocity.
    pub linear_drag_n_per_mps: f64,
    /// Drag area Cd·A for the quadratic drag, m².
    pub drag_area_m2: f64,
    /// Rotational damping, N·m per rad/s.
    pub angular_damping_nm_per_radps: f64,
    /// Share of the per-rotor thrust margin given to the torque limits (0..1): the rest keeps
    /// the thrust box away from rotor saturation.
    pub torque_margin_share: f64,
}

impl Default for QuadAirframeConfig {
    fn default() -> Self {
        Self {
            net_mass_kg: 2.0,
            payload_kg: 2.5,
            max_takeoff_mass_kg: 5.0,
            rotor_max_thrust_n: 24.5,
            rotor_min_thrust_n: 0.5,
            diagonal_m: 0.62,
            rotor_assembly_mass_kg: 0.22,
            yaw_moment_coeff_m: 0.016,
            rotor_time_constant_s: 0.04,
            linear_drag_n_per_mps: 0.25,
            drag_area_m2: 0.06,
            angular_damping_nm_per_radps: 0.01,
            torque_margin_share: 0.5,
        }
    }
}

/// Box limits on the MPC inputs, chosen so that every command inside the box maps through the
/// mixer to rotor thrusts inside `[f_min, f_max]` (so the box is a true actuator limit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InputLimits {
    /// Minimum total thrust, N.
    pub thrust_min_n: f64,
    /// Maximum total thrust, N.
    pub thrust_max_n: f64,
    /// Symmetric torque limits `|τ| ≤ torque_max`, N·m.
    pub torque_max_nm: [f64; 3],
}

impl InputLimits {
    /// True when the command is within the limits up to `tol` (relative to each range).
    pub fn thrust_ok(&self, c: &QuadCommand, tol: f64) -> bool {
        let r = self.thrust_max_n - self.thrust_min_n;
        c.thrust_n >= self.thrust_min_n - tol * r && c.thrust_n <= self.thrust_max_n + tol * r
    }
    /// True when all torques are within the limits up to `tol` (relative).
    pub fn torque_ok(&self, c: &QuadCommand, tol: f64) -> bool {
        (0..3).all(|i| c.torque_nm[i].abs() <= self.torque_max_nm[i] * (1.0 + tol))
    }
    /// Clip a command into the box.
    pub fn clip(&self, c: &QuadCommand) -> QuadCommand {
        let mut out = *c;
        out.thrust_n = c.thrust_n.clamp(self.thrust_min_n, self.thrust_max_n);
        for i in 0..3 {
            out.torque_nm[i] = c.torque_nm[i].clamp(-self.torque_max_nm[i], self.torque_max_nm[i]);
        }
        out
    }
}

/// Mixer between `[T, τφ, τθ, τψ]` and the four rotor thrusts (X configuration, rotors 1..4 at
/// front-right, front-left, rear-left, rear-right; 1 and 3 spin counter-clockwise).
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    m: Matrix4<f64>,
    m_inv: Matrix4<f64>,
}

impl Mixer {
    /// Build the mixer for arm length `arm_m` (centre to motor) and yaw coefficient `k_m`.
    pub fn new(arm_m: f64, k_m: f64) -> Result<Self, QuadError> {
        let a = arm_m / std::f64::consts::SQRT_2;
        // rotor positions in body FLU, and spin signs (+1: reaction torque +z)
        let pos = [(a, -a), (a, a), (-a, a), (-a, -a)];
        let spin = [1.0, -1.0, 1.0, -1.0];
        let mut m = Matrix4::zeros();
        for i in 0..4 {
            m[(0, i)] = 1.0;
            m[(1, i)] = pos[i].1; // τx = Σ y_i f_i
            m[(2, i)] = -pos[i].0; // τy = −Σ x_i f_i
            m[(3, i)] = spin[i] * k_m;
        }
        let m_inv = m.try_inverse().ok_or(QuadError::InvalidParameter {
            name: "diagonal_m / yaw_moment_coeff_m",
            value: arm_m,
            why: "mixer matrix is singular",
        })?;
        Ok(Self { m, m_inv })
    }
    /// Rotor thrusts for a command (no saturation).
    pub fn to_rotors(&self, c: &QuadCommand) -> [f64; 4] {
        let f = self.m_inv * c.as_vec();
        [f[0], f[1], f[2], f[3]]
    }
    /// Command produced by the given rotor thrusts.
    pub fn from_rotors(&self, f: &[f64; 4]) -> QuadCommand {
        QuadCommand::from_vec(&(self.m * Vector4::from_row_slice(f)))
    }
}

/// Derived airframe: masses, inertia, limits, mixer.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadAirframe {
    /// The configuration it was built from.
    pub cfg: QuadAirframeConfig,
    /// Take-off mass, kg.
    pub mass_kg: f64,
    /// Principal moments of inertia `[Jxx, Jyy, Jzz]`, kg·m².
    pub inertia: [f64; 3],
    /// MPC input box.
    pub limits: InputLimits,
    /// The mixer.
    pub mixer: Mixer,
}

fn positive(name: &'static str, v: f64) -> Result<f64, QuadError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(QuadError::InvalidParameter {
            name,
            value: v,
            why: "must be finite and > 0",
        })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<f64, QuadError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(QuadError::InvalidParameter {
            name,
            value: v,
            why: "must be finite and >= 0",
        })
    }
}

impl QuadAirframe {
    /// Validate the configuration and derive mass, inertia, limits and mixer.
    /// A take-off mass above `max_takeoff_mass_kg` is [`QuadError::Overweight`].
    pub fn new(cfg: &QuadAirframeConfig) -> Result<Self, QuadError> {
        let net = positive("net_mass_kg", cfg.net_mass_kg)?;
        let payload = non_negative("payload_kg", cfg.payload_kg)?;
        let mtom = positive("max_takeoff_mass_kg", cfg.max_takeoff_mass_kg)?;
        let fmax = positive("rotor_max_thrust_n", cfg.rotor_max_thrust_n)?;
        let fmin = non_negative("rotor_min_thrust_n", cfg.rotor_min_thrust_n)?;
        let diag = positive("diagonal_m", cfg.diagonal_m)?;
        let m_rot = non_negative("rotor_assembly_mass_kg", cfg.rotor_assembly_mass_kg)?;
        let k_m = positive("yaw_moment_coeff_m", cfg.yaw_moment_coeff_m)?;
        positive("rotor_time_constant_s", cfg.rotor_time_constant_s)?;
        non_negative("linear_drag_n_per_mps", cfg.linear_drag_n_per_mps)?;
        non_negative("drag_area_m2", cfg.drag_area_m2)?;
        non_negative(
            "angular_damping_nm_per_radps",
            cfg.angular_damping_nm_per_radps,
        )?;
        let share = cfg.torque_margin_share;
        if !(share.is_finite() && share > 0.0 && share < 1.0) {
            return Err(QuadError::InvalidParameter {
                name: "torque_margin_share",
                value: share,
                why: "must be in (0, 1)",
            });
        }
        let mass = net + payload;
        if mass > mtom {
            return Err(QuadError::Overweight {
                mass_kg: mass,
                limit_kg: mtom,
            });
        }
        if 4.0 * m_rot >= net {
            return Err(QuadError::InvalidParameter {
                name: "rotor_assembly_mass_kg",
                value: m_rot,
                why: "four rotor assemblies must weigh less than the net mass",
            });
        }
        let hover_per_rotor = mass * G / 4.0;
        if fmin >= hover_per_rotor || hover_per_rotor >= fmax {
            return Err(QuadError::InvalidParameter {
                name: "rotor_max_thrust_n",
                value: fmax,
                why: "hover thrust per rotor must lie strictly between idle and maximum thrust",
            });
        }
        // inertia: rotor point masses + central hub box + central payload box
        let arm = diag / 2.0;
        let a = arm / std::f64::consts::SQRT_2;
        let hub = net - 4.0 * m_rot;
        let bx = |m: f64, x: f64, y: f64, z: f64| {
            [
                m * (y * y + z * z) / 12.0,
                m * (x * x + z * z) / 12.0,
                m * (x * x + y * y) / 12.0,
            ]
        };
        let jh = bx(hub, 0.22, 0.22, 0.10);
        let jp = bx(payload, 0.20, 0.14, 0.10);
        let inertia = [
            4.0 * m_rot * a * a + jh[0] + jp[0],
            4.0 * m_rot * a * a + jh[1] + jp[1],
            4.0 * m_rot * arm * arm + jh[2] + jp[2],
        ];
        // input box: per rotor, a margin fm around the hover thrust is split between the
        // torques (share) and the thrust range (1 - share)
        let margin = (hover_per_rotor - fmin).min(fmax - hover_per_rotor);
        let fm = share * margin;
        let limits = InputLimits {
            thrust_min_n: 4.0 * (fmin + fm),
            thrust_max_n: 4.0 * (fmax - fm),
            // worst case |f_i - T/4| = |τφ|/(4a) + |τθ|/(4a) + |τψ|/(4k) ≤ fm: 40/40/20 split
            torque_max_nm: [4.0 * a * 0.4 * fm, 4.0 * a * 0.4 * fm, 4.0 * k_m * 0.2 * fm],
        };
        let mixer = Mixer::new(arm, k_m)?;
        Ok(Self {
            cfg: cfg.clone(),
            mass_kg: mass,
            inertia,
            limits,
            mixer,
        })
    }

    /// Hover thrust `m·g`, N.
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * G
    }
}

/// Rotation matrix body → world for ZYX Euler angles.
pub fn rotation(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    Matrix3::new(
        cp * ct,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        sp * ct,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// Full plant state: rigid body plus the four rotor thrusts.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadPlantState {
    /// Rigid-body state.
    pub x: State12,
    /// Current rotor thrusts, N.
    pub rotors: [f64; 4],
}

/// The nonlinear model: derivative and a fixed-step RK4 integrator with ground contact.
#[derive(Debug, Clone)]
pub struct QuadModel {
    /// The airframe.
    pub af: QuadAirframe,
}

type Aug = SVector<f64, 16>;

impl QuadModel {
    /// Model for an airframe.
    pub fn new(af: QuadAirframe) -> Self {
        Self { af }
    }

    /// Saturate commanded rotor thrusts to the physical range.
    pub fn saturate_rotors(&self, f: &[f64; 4]) -> ([f64; 4], bool) {
        let (lo, hi) = (
            self.af.cfg.rotor_min_thrust_n,
            self.af.cfg.rotor_max_thrust_n,
        );
        let mut out = *f;
        let mut sat = false;
        for v in out.iter_mut() {
            if *v < lo || *v > hi {
                sat = true;
            }
            *v = v.clamp(lo, hi);
        }
        (out, sat)
    }

    fn deriv(&self, s: &Aug, f_cmd: &[f64; 4], wind: &Vector3<f64>) -> Aug {
        let af = &self.af;
        let m = af.mass_kg;
        let (phi, theta, psi) = (s[6], s[7], s[8]);
        let w = Vector3::new(s[9], s[10], s[11]);
        let rot = [s[12], s[13], s[14], s[15]];
        let u = af.mixer.from_rotors(&rot);
        let r = rotation(phi, theta, psi);
        let v = Vector3::new(s[3], s[4], s[5]);
        let vrel = v - wind;
        let drag = -af.cfg.linear_drag_n_per_mps * vrel
            - 0.5 * RHO * af.cfg.drag_area_m2 * vrel.norm() * vrel;
        let acc = (r * Vector3::new(0.0, 0.0, u.thrust_n) + drag) / m - Vector3::new(0.0, 0.0, G);
        let (sf, cf) = phi.sin_cos();
        let ct = theta.cos().max(1e-3);
        let tt = theta.tan();
        let eul = Vector3::new(
            w[0] + (w[1] * sf + w[2] * cf) * tt,
            w[1] * cf - w[2] * sf,
            (w[1] * sf + w[2] * cf) / ct,
        );
        let j = Vector3::new(af.inertia[0], af.inertia[1], af.inertia[2]);
        let jw = j.component_mul(&w);
        let tau = Vector3::new(u.torque_nm[0], u.torque_nm[1], u.torque_nm[2]);
        let wdot = (tau - w.cross(&jw) - af.cfg.angular_damping_nm_per_radps * w).component_div(&j);
        let tm = af.cfg.rotor_time_constant_s;
        let mut d = Aug::zeros();
        d[0] = s[3];
        d[1] = s[4];
        d[2] = s[5];
        d[3] = acc[0];
        d[4] = acc[1];
        d[5] = acc[2];
        d[6] = eul[0];
        d[7] = eul[1];
        d[8] = eul[2];
        d[9] = wdot[0];
        d[10] = wdot[1];
        d[11] = wdot[2];
        for i in 0..4 {
            d[12 + i] = (f_cmd[i] - rot[i]) / tm;
        }
        d
    }

    /// Advance the plant by `dt` (RK4) with saturated rotor thrust commands `f_cmd`, wind `wind`
    /// (ENU, m/s) and the ground at height `ground_z` under the vehicle (flat contact: the
    /// vehicle rests on the ground when the net force pushes it down).
    pub fn step(
        &self,
        st: &QuadPlantState,
        f_cmd: &[f64; 4],
        wind: &Vector3<f64>,
        dt: f64,
        ground_z: f64,
    ) -> QuadPlantState {
        let mut s = Aug::zeros();
        s.fixed_rows_mut::<12>(0).copy_from(&st.x);
        for i in 0..4 {
            s[12 + i] = st.rotors[i];
        }
        let k1 = self.deriv(&s, f_cmd, wind);
        let k2 = self.deriv(&(s + k1 * (dt / 2.0)), f_cmd, wind);
        let k3 = self.deriv(&(s + k2 * (dt / 2.0)), f_cmd, wind);
        let k4 = self.deriv(&(s + k3 * dt), f_cmd, wind);
        let mut n = s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        // ground contact
        if n[2] <= ground_z {
            n[2] = ground_z;
            if n[5] < 0.0 {
                for i in [3, 4, 5, 6, 7, 9, 10, 11] {
                    n[i] = 0.0;
                }
            }
        }
        let mut x = State12::zeros();
        x.copy_from(&n.fixed_rows::<12>(0));
        QuadPlantState {
            x,
            rotors: [n[12], n[13], n[14], n[15]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overweight_payload_is_an_error() {
        let cfg = QuadAirframeConfig {
            payload_kg: 3.2,
            ..Default::default()
        };
        assert!(matches!(
            QuadAirframe::new(&cfg),
            Err(QuadError::Overweight { .. })
        ));
        let ok = QuadAirframeConfig {
            payload_kg: 3.0,
            ..Default::default()
        };
        assert!(QuadAirframe::new(&ok).is_ok());
        let nan = QuadAirframeConfig {
            payload_kg: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(
            QuadAirframe::new(&nan),
            Err(QuadError::InvalidParameter { .. })
        ));
    }

    #[test]
    fn mixer_round_trip_and_hover_split() {
        let af = QuadAirframe::new(&QuadAirframeConfig::default()).expect("default airframe");
        let c = QuadCommand {
            thrust_n: 40.0,
            torque_nm: [0.3, -0.2, 0.05],
        };
        let f = af.mixer.to_rotors(&c);
        let back = af.mixer.from_rotors(&f);
        assert!((back.as_vec() - c.as_vec()).norm() < 1e-12);
        let h = af.mixer.to_rotors(&QuadCommand {
            thrust_n: 40.0,
            torque_nm: [0.0; 3],
        });
        for v in h {
            assert!((v - 10.0).abs() < 1e-12);
        }
        // positive roll torque: left rotors (2,3) push more
        let r = af.mixer.to_rotors(&QuadCommand {
            thrust_n: 40.0,
            torque_nm: [0.5, 0.0, 0.0],
        });
        assert!(r[1] > r[0] && r[2] > r[3]);
    }

    #[test]
    fn input_box_maps_inside_rotor_range() {
        for payload in [0.0, 1.0, 2.5, 3.0] {
            let af = QuadAirframe::new(&QuadAirframeConfig {
                payload_kg: payload,
                ..Default::default()
            })
            .expect("airframe");
            let l = af.limits;
            assert!(l.thrust_min_n < af.hover_thrust_n() && af.hover_thrust_n() < l.thrust_max_n);
            // every corner of the box
            for t in [l.thrust_min_n, l.thrust_max_n] {
                for s in 0..8 {
                    let sg = |b: usize| if s & (1 << b) != 0 { 1.0 } else { -1.0 };
                    let c = QuadCommand {
                        thrust_n: t,
                        torque_nm: [
                            sg(0) * l.torque_max_nm[0],
                            sg(1) * l.torque_max_nm[1],
                            sg(2) * l.torque_max_nm[2],
                        ],
                    };
                    for f in af.mixer.to_rotors(&c) {
                        assert!(f >= af.cfg.rotor_min_thrust_n - 1e-9);
                        assert!(f <= af.cfg.rotor_max_thrust_n + 1e-9);
                    }
                }
            }
        }
    }

    #[test]
    fn inertia_at_full_load_is_documented_value() {
        let af = QuadAirframe::new(&QuadAirframeConfig {
            payload_kg: 3.0,
            ..Default::default()
        })
        .expect("airframe");
        assert!((af.inertia[0] - 0.055).abs() < 0.003, "{:?}", af.inertia);
        assert!((af.inertia[2] - 0.109).abs() < 0.003, "{:?}", af.inertia);
    }

    #[test]
    fn hover_is_an_equilibrium_and_free_fall_falls() {
        let af = QuadAirframe::new(&QuadAirframeConfig::default()).expect("airframe");
        let model = QuadModel::new(af.clone());
        let h = af.hover_thrust_n() / 4.0;
        let mut st = QuadPlantState {
            x: State12::zeros(),
            rotors: [h; 4],
        };
        st.x[2] = 10.0;
        for _ in 0..200 {
            st = model.step(&st, &[h; 4], &Vector3::zeros(), 0.005, 0.0);
        }
        assert!((st.x[2] - 10.0).abs() < 1e-9 && st.x.norm() < 10.0 + 1e-9);
        // pitch forward: positive θ accelerates towards +x (east) at ψ = 0
        let mut t = st.clone();
        t.x[7] = 0.1;
        t = model.step(&t, &[h; 4], &Vector3::zeros(), 0.01, 0.0);
        assert!(t.x[3] > 0.0);
        // rotors off: falls with about g for 0.1 s
        let mut f = st.clone();
        f.rotors = [0.0; 4];
        for _ in 0..20 {
            f = model.step(&f, &[0.0; 4], &Vector3::zeros(), 0.005, 0.0);
        }
        // (drag makes it slightly slower than g·t)
        assert!(
            f.x[5] < -0.97 * G * 0.1 && f.x[5] > -G * 0.1,
            "vz {}",
            f.x[5]
        );
        // wind pushes the hovering vehicle downwind
        let mut d = st.clone();
        for _ in 0..100 {
            d = model.step(&d, &[h; 4], &Vector3::new(3.0, 0.0, 0.0), 0.005, 0.0);
        }
        assert!(d.x[3] > 0.05);
    }
}

#[cfg(test)]
mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn mixer_is_invertible_for_any_command(t in 5.0f64..90.0, a in -2.0f64..2.0, b in -2.0f64..2.0, c in -0.2f64..0.2) {
            let af = QuadAirframe::new(&QuadAirframeConfig::default()).expect("af");
            let cmd = QuadCommand { thrust_n: t, torque_nm: [a, b, c] };
            let back = af.mixer.from_rotors(&af.mixer.to_rotors(&cmd));
            prop_assert!((back.as_vec() - cmd.as_vec()).norm() < 1e-9);
        }

        #[test]
        fn any_payload_up_to_the_limit_builds_and_above_fails(p in 0.0f64..4.0) {
            let r = QuadAirframe::new(&QuadAirframeConfig { payload_kg: p, ..Default::default() });
            if p <= 3.0 {
                let af = r.expect("within limit");
                prop_assert!(af.limits.thrust_min_n < af.hover_thrust_n());
                prop_assert!(af.hover_thrust_n() < af.limits.thrust_max_n);
            } else {
                let is_overweight = matches!(r, Err(QuadError::Overweight { .. }));
                prop_assert!(is_overweight);
            }
        }
    }
}

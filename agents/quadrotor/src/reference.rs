//! The 3-D time-parameterised reference of the quadrotor mission (paper §4.2, Fig. 20):
//! take-off at home, the 2-D inter-row path flown at `cruise_agl_m` above the terrain model
//! (terrain following, `h_ref = h_terrain(x, y) + 1.5 m`) at the cruise speed, a climb to
//! `overflight_agl_m` at the last row end, the diagonal overflight back home at that height
//! above the terrain, and the landing.
//!
//! Geometry: the polyline's corners are rounded by circular fillets, the largest that use at
//! most half of either adjacent segment, cut the corner by at most `corner_cut_max_m` and have
//! a radius of at most `corner_radius_m` (so a jagged planner path keeps its speed and a sharp
//! headland turn slows down, staying close to the planned path). Timing: a speed limit
//! per sample (cruise speed; `sqrt(a_lat/κ)` on the fillets; `sqrt(a_vert/|h''|)` over terrain
//! curvature; climb and descent rates on the vertical legs) and a forward–backward pass with
//! the longitudinal acceleration limit, starting and ending each leg at rest.

use serde::{Deserialize, Serialize};

use crate::error::QuadError;
use vigna_domain::geometry::{dist, norm, sub};

/// Rectangular map bounds in local ENU metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapBounds {
    /// Minimum `[x, y]`.
    pub min: [f64; 2],
    /// Maximum `[x, y]`.
    pub max: [f64; 2],
}

impl MapBounds {
    /// True when `(x, y)` lies inside (boundary included).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.min[0] && x <= self.max[0] && y >= self.min[1] && y <= self.max[1]
    }
}

/// One pass (inter-row) of the path: vertices `start..=end` of [`InterRowPath::points`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PassSpan {
    /// Index of the vertex where the pass begins (row entry).
    pub start: usize,
    /// Index of the vertex where the pass ends (row exit).
    pub end: usize,
}

/// The 2-D path through the assigned inter-rows, from the planners.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InterRowPath {
    /// Polyline vertices, local ENU metres. The vehicle flies from home to `points[0]` first.
    pub points: Vec<[f64; 2]>,
    /// The passes, in flight order.
    pub passes: Vec<PassSpan>,
    /// Map bounds every reference point must stay inside.
    pub bounds: MapBounds,
}

/// Reference generation parameters (paper values by default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceConfig {
    /// Cruise speed in the rows, m/s (paper: 3).
    pub cruise_speed_mps: f64,
    /// Height above the terrain in the rows, m (paper: 1.5).
    pub cruise_agl_m: f64,
    /// Height above the terrain of the return overflight, m (paper: 3).
    pub overflight_agl_m: f64,
    /// Speed of the return overflight, m/s.
    pub overflight_speed_mps: f64,
    /// Climb rate for take-off and the climb to the overflight height, m/s.
    pub climb_rate_mps: f64,
    /// Descent rate for the landing, m/s.
    pub descent_rate_mps: f64,
    /// Final touchdown speed below `flare_agl_m`, m/s.
    pub touchdown_speed_mps: f64,
    /// Height above ground where the descent slows to the touchdown speed, m.
    pub flare_agl_m: f64,
    /// Maximum corner fillet radius, m.
    pub corner_radius_m: f64,
    /// Maximum distance by which a fillet may cut a corner of the given path, m (keeps the
    /// reference close to the planned, clearance-checked path).
    pub corner_cut_max_m: f64,
    /// Lateral acceleration limit on the fillets, m/s².
    pub lateral_acc_mps2: f64,
    /// Longitudinal acceleration limit, m/s².
    pub longitudinal_acc_mps2: f64,
    /// Vertical acceleration limit for terrain following, m/s².
    pub vertical_acc_mps2: f64,
    /// Hover pause between the legs, s.
    pub hover_pause_s: f64,
    /// Sample spacing along the path, m.
    pub sample_spacing_m: f64,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self {
            cruise_speed_mps: 3.0,
            cruise_agl_m: 1.5,
            overflight_agl_m: 3.0,
            overflight_speed_mps: 3.0,
            climb_rate_mps: 1.0,
            descent_rate_mps: 0.7,
            touchdown_speed_mps: 0.3,
            flare_agl_m: 0.5,
            corner_radius_m: 5.0,
            corner_cut_max_m: 0.25,
            lateral_acc_mps2: 2.0,
            longitudinal_acc_mps2: 1.5,
            vertical_acc_mps2: 1.5,
            hover_pause_s: 1.0,
            sample_spacing_m: 0.05,
        }
    }
}

impl ReferenceConfig {
    fn validate(&self) -> Result<(), QuadError> {
        let pos: [(&'static str, f64); 14] = [
            ("reference.cruise_speed_mps", self.cruise_speed_mps),
            ("reference.cruise_agl_m", self.cruise_agl_m),
            ("reference.overflight_agl_m", self.overflight_agl_m),
            ("reference.overflight_speed_mps", self.overflight_speed_mps),
            ("reference.climb_rate_mps", self.climb_rate_mps),
            ("reference.descent_rate_mps", self.descent_rate_mps),
            ("reference.touchdown_speed_mps", self.touchdown_speed_mps),
            ("reference.corner_radius_m", self.corner_radius_m),
            ("reference.lateral_acc_mps2", self.lateral_acc_mps2),
            (
                "reference.longitudinal_acc_mps2",
                self.longitudinal_acc_mps2,
            ),
            ("reference.vertical_acc_mps2", self.vertical_acc_mps2),
            ("reference.sample_spacing_m", self.sample_spacing_m),
            ("reference.flare_agl_m", self.flare_agl_m),
            ("reference.corner_cut_max_m", self.corner_cut_max_m),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(QuadError::InvalidParameter {
                    name,
                    value: v,
                    why: "must be finite and > 0",
                });
            }
        }
        if !(self.hover_pause_s.is_finite() && self.hover_pause_s >= 0.0) {
            return Err(QuadError::InvalidParameter {
                name: "reference.hover_pause_s",
                value: self.hover_pause_s,
                why: "must be finite and >= 0",
            });
        }
        if self.sample_spacing_m > 1.0 {
            return Err(QuadError::InvalidParameter {
                name: "reference.sample_spacing_m",
                value: self.sample_spacing_m,
                why: "must be <= 1 m",
            });
        }
        Ok(())
    }
}

/// Mission phase of a reference point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightPhase {
    /// Vertical take-off at home.
    TakeOff,
    /// Flying the inter-row path at cruise height.
    Cruise,
    /// Vertical climb to the overflight height at the last row end.
    Climb,
    /// Diagonal return overflight.
    Overflight,
    /// Vertical landing at home.
    Landing,
    /// On the ground after landing.
    Landed,
}

/// The reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RefPoint {
    /// Time, s.
    pub t: f64,
    /// Position, ENU m.
    pub p: [f64; 3],
    /// Velocity, m/s.
    pub v: [f64; 3],
    /// Acceleration, m/s².
    pub a: [f64; 3],
    /// Phase.
    pub phase: FlightPhase,
    /// Terrain height under the reference point, m.
    pub ground_z: f64,
    /// Index of the pass being flown, if any.
    pub pass: Option<usize>,
}

#[derive(Debug, Clone)]
struct Sample {
    t: f64,
    p: [f64; 3],
    v: [f64; 3],
    a: [f64; 3],
    phase: FlightPhase,
    ground: f64,
    pass: Option<usize>,
}

/// The whole time-parameterised reference.
#[derive(Debug, Clone)]
pub struct TrajectoryReference {
    samples: Vec<Sample>,
    pass_windows: Vec<(f64, f64)>,
    home: [f64; 2],
}

// ---- 2-D geometry --------------------------------------------------------------------------

struct Pt2 {
    p: [f64; 2],
    kappa: f64, // horizontal curvature; INFINITY at a stop point
    vertex: Option<usize>,
}

/// Densely sample a polyline with filleted corners. Returns the samples; vertex markers carry
/// the polyline vertex index (at the fillet midpoint for a rounded corner).
fn fillet_sample(pts: &[[f64; 2]], r_max: f64, cut_max: f64, ds: f64) -> Vec<Pt2> {
    let n = pts.len();
    let mut out: Vec<Pt2> = vec![Pt2 {
        p: pts[0],
        kappa: 0.0,
        vertex: Some(0),
    }];
    let push_line = |out: &mut Vec<Pt2>, a: [f64; 2], b: [f64; 2]| {
        let d = sub(b, a);
        let len = norm(d);
        let k = (len / ds).ceil().max(1.0) as usize;
        if len < 1e-9 {
            return;
        }
        for i in 1..=k {
            let f = i as f64 / k as f64;
            out.push(Pt2 {
                p: [a[0] + f * d[0], a[1] + f * d[1]],
                kappa: 0.0,
                vertex: None,
            });
        }
    };
    let mut cur = pts[0];
    for k in 1..n {
        if k == n - 1 {
            push_line(&mut out, cur, pts[k]);
            if let Some(last) = out.last_mut() {
                last.vertex = Some(k);
            }
            break;
        }
        let d1 = sub(pts[k], pts[k - 1]);
        let d2 = sub(pts[k + 1], pts[k]);
        let (l1, l2) = (norm(d1), norm(d2));
        let u1 = [d1[0] / l1, d1[1] / l1];
        let u2 = [d2[0] / l2, d2[1] / l2];
        let cross = u1[0] * u2[1] - u1[1] * u2[0];
        let dot = u1[0] * u2[0] + u1[1] * u2[1];
        let alpha = cross.abs().atan2(dot);
        if alpha < 1e-4 {
            push_line(&mut out, cur, pts[k]);
            if let Some(last) = out.last_mut() {
                last.vertex = Some(k);
            }
            cur = pts[k];
            continue;
        }
        let tan_half = (alpha / 2.0).tan();
        // largest fillet that fits half of each segment and cuts the corner by ≤ cut_max
        let sec_m1 = 1.0 / (alpha / 2.0).cos() - 1.0;
        let r_fit = (0.5 * l1.min(l2)) / tan_half;
        let r_cut = if sec_m1 > 1e-12 {
            cut_max / sec_m1
        } else {
            f64::INFINITY
        };
        let r = r_max.min(r_fit).min(r_cut);
        let tlen = r * tan_half;
        if alpha > std::f64::consts::PI - 1e-3 || r < 1e-3 {
            // reversal or degenerate corner: stop at the vertex
            push_line(&mut out, cur, pts[k]);
            if let Some(last) = out.last_mut() {
                last.vertex = Some(k);
                last.kappa = f64::INFINITY;
            }
            cur = pts[k];
            continue;
        }
        let t1 = [pts[k][0] - u1[0] * tlen, pts[k][1] - u1[1] * tlen];
        let t2 = [pts[k][0] + u2[0] * tlen, pts[k][1] + u2[1] * tlen];
        push_line(&mut out, cur, t1);
        let sg = cross.signum();
        let nrm = [-u1[1] * sg, u1[0] * sg];
        let c = [t1[0] + nrm[0] * r, t1[1] + nrm[1] * r];
        let th0 = (t1[1] - c[1]).atan2(t1[0] - c[0]);
        let sweep = sg * alpha;
        let m = ((r * alpha) / ds).ceil().max(2.0) as usize;
        for i in 1..=m {
            let th = th0 + sweep * i as f64 / m as f64;
            out.push(Pt2 {
                p: [c[0] + r * th.cos(), c[1] + r * th.sin()],
                kappa: 1.0 / r,
                vertex: (i == m / 2).then_some(k),
            });
        }
        if let Some(last) = out.last_mut() {
            last.p = t2;
        }
        cur = t2;
    }
    out
}

// ---- timing --------------------------------------------------------------------------------

struct P3 {
    p: [f64; 3],
    vmax: f64,
    ground: f64,
    phase: FlightPhase,
    pass: Option<usize>,
}

/// Forward–backward speed pass and time integration of one leg; appends its samples except
/// the first (which is the last sample already in `out`).
fn time_leg(leg: &[P3], acc: f64, t0: f64, out: &mut Vec<Sample>) -> f64 {
    let n = leg.len();
    if n == 0 {
        return t0;
    }
    let mut ds = vec![0.0; n];
    for i in 1..n {
        let d: f64 = (0..3)
            .map(|k| (leg[i].p[k] - leg[i - 1].p[k]).powi(2))
            .sum();
        ds[i] = d.sqrt();
    }
    let mut v: Vec<f64> = leg.iter().map(|q| q.vmax.max(0.0)).collect();
    v[0] = 0.0;
    v[n - 1] = 0.0;
    for i in 1..n {
        v[i] = v[i].min((v[i - 1] * v[i - 1] + 2.0 * acc * ds[i]).sqrt());
    }
    for i in (0..n - 1).rev() {
        v[i] = v[i].min((v[i + 1] * v[i + 1] + 2.0 * acc * ds[i + 1]).sqrt());
    }
    let mut t = t0;
    let start = out.len();
    for i in 0..n {
        if i > 0 {
            let vm = 0.5 * (v[i] + v[i - 1]);
            let dt = if vm > 1e-9 {
                ds[i] / vm
            } else if ds[i] > 0.0 {
                (2.0 * ds[i] / acc).sqrt()
            } else {
                0.0
            };
            t += dt;
        }
        // velocity along the local tangent
        let (a, b) = if i + 1 < n {
            (i, i + 1)
        } else {
            (i.saturating_sub(1), i)
        };
        let d = [
            leg[b].p[0] - leg[a].p[0],
            leg[b].p[1] - leg[a].p[1],
            leg[b].p[2] - leg[a].p[2],
        ];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let vel = if l > 1e-12 {
            [v[i] * d[0] / l, v[i] * d[1] / l, v[i] * d[2] / l]
        } else {
            [0.0; 3]
        };
        if i == 0 || out.last().is_some_and(|s: &Sample| (t - s.t) < 1e-9) {
            continue; // the leg's first point is the previous sample; skip zero-length steps
        }
        out.push(Sample {
            t,
            p: leg[i].p,
            v: vel,
            a: [0.0; 3],
            phase: leg[i].phase,
            ground: leg[i].ground,
            pass: leg[i].pass,
        });
    }
    // accelerations by central differences of the velocity
    let end = out.len();
    for i in start..end {
        let (a, b) = (i.saturating_sub(1).max(start), (i + 1).min(end - 1));
        let dt = out[b].t - out[a].t;
        if dt > 1e-9 {
            let acc3 = [
                (out[b].v[0] - out[a].v[0]) / dt,
                (out[b].v[1] - out[a].v[1]) / dt,
                (out[b].v[2] - out[a].v[2]) / dt,
            ];
            out[i].a = acc3;
        }
    }
    t
}

fn terrain_at(terrain: &dyn Fn(f64, f64) -> f64, x: f64, y: f64) -> Result<f64, QuadError> {
    let h = terrain(x, y);
    if h.is_finite() {
        Ok(h)
    } else {
        Err(QuadError::BadTerrain { x, y })
    }
}

/// Checks the path: points, finite coordinates, non-empty map bounds, passes in order.
fn validate_path(path: &InterRowPath, home: [f64; 2]) -> Result<(), QuadError> {
    if path.points.is_empty() {
        return Err(QuadError::BadPath("the path has no points".into()));
    }
    if !home.iter().all(|v| v.is_finite())
        || path.points.iter().any(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(QuadError::BadPath("non-finite coordinate".into()));
    }
    let b = path.bounds;
    if !(b.min.iter().chain(b.max.iter()).all(|v| v.is_finite())
        && b.min[0] < b.max[0]
        && b.min[1] < b.max[1])
    {
        return Err(QuadError::BadPath(
            "map bounds are empty or not finite".into(),
        ));
    }
    let mut last_end = 0usize;
    for (k, ps) in path.passes.iter().enumerate() {
        if ps.start >= ps.end || ps.end >= path.points.len() || (k > 0 && ps.start < last_end) {
            return Err(QuadError::BadPath(format!(
                "pass {k} spans vertices {}..={} (path has {} points; passes must be in order)",
                ps.start,
                ps.end,
                path.points.len()
            )));
        }
        last_end = ps.end;
    }
    Ok(())
}

/// A hover of `dur` seconds at the last sample.
fn pause(out: &mut Vec<Sample>, t: &mut f64, dur: f64) {
    if dur > 0.0
        && let Some(last) = out.last().cloned()
    {
        *t += dur;
        out.push(Sample {
            t: *t,
            v: [0.0; 3],
            a: [0.0; 3],
            ..last
        });
    }
}

/// A vertical leg at `xy` from height `z0` to `z1` (ground `g`), at the climb rate, or for a
/// landing at the descent rate and the touchdown speed below the flare height.
fn vertical_leg(
    cfg: &ReferenceConfig,
    xy: [f64; 2],
    g: f64,
    z0: f64,
    z1: f64,
    phase: FlightPhase,
) -> Vec<P3> {
    let ds = cfg.sample_spacing_m;
    let k = ((z1 - z0).abs() / ds).ceil().max(1.0) as usize;
    (0..=k)
        .map(|i| {
            let z = z0 + (z1 - z0) * i as f64 / k as f64;
            let vmax = match phase {
                FlightPhase::Landing => {
                    if z - g <= cfg.flare_agl_m {
                        cfg.touchdown_speed_mps
                    } else {
                        cfg.descent_rate_mps
                    }
                }
                _ => cfg.climb_rate_mps,
            };
            P3 {
                p: [xy[0], xy[1], z],
                vmax,
                ground: g,
                phase,
                pass: None,
            }
        })
        .collect()
}

/// The cruise over the filleted path at the cruise height above the terrain, its speed limited
/// by the corners' lateral and the terrain's vertical acceleration; each sample tagged with its
/// pass.
fn cruise_leg(
    path: &InterRowPath,
    full: &[[f64; 2]],
    map_idx: &[usize],
    cfg: &ReferenceConfig,
    terrain: &dyn Fn(f64, f64) -> f64,
) -> Result<Vec<P3>, QuadError> {
    let ds = cfg.sample_spacing_m;
    let pts = fillet_sample(full, cfg.corner_radius_m, cfg.corner_cut_max_m, ds);
    // vertex -> sample index
    let mut vsample = vec![usize::MAX; full.len()];
    for (i, q) in pts.iter().enumerate() {
        if let Some(v) = q.vertex {
            vsample[v] = i;
        }
    }
    let mut pass_of = vec![None; pts.len()];
    for (k, ps) in path.passes.iter().enumerate() {
        let (a, b) = (vsample[map_idx[ps.start]], vsample[map_idx[ps.end]]);
        if a == usize::MAX || b == usize::MAX || a >= b {
            return Err(QuadError::BadPath(format!("pass {k} collapses to a point")));
        }
        for po in pass_of.iter_mut().take(b + 1).skip(a) {
            *po = Some(k);
        }
    }
    let mut ground = Vec::with_capacity(pts.len());
    for q in &pts {
        ground.push(terrain_at(terrain, q.p[0], q.p[1])?);
    }
    let w = ((0.5 / ds).round() as usize).max(1);
    let mut leg = Vec::with_capacity(pts.len());
    for (i, q) in pts.iter().enumerate() {
        let mut vmax = cfg.cruise_speed_mps;
        if q.kappa.is_infinite() {
            vmax = 0.0;
        } else if q.kappa > 0.0 {
            vmax = vmax.min((cfg.lateral_acc_mps2 / q.kappa).sqrt());
        }
        if i >= w && i + w < pts.len() {
            let h = (w as f64) * ds;
            let d2 = (ground[i + w] - 2.0 * ground[i] + ground[i - w]) / (h * h);
            if d2.abs() > 1e-9 {
                vmax = vmax.min((cfg.vertical_acc_mps2 / d2.abs()).sqrt());
            }
        }
        leg.push(P3 {
            p: [q.p[0], q.p[1], ground[i] + cfg.cruise_agl_m],
            vmax,
            ground: ground[i],
            phase: FlightPhase::Cruise,
            pass: pass_of[i],
        });
    }
    Ok(leg)
}

/// The straight overflight from the last row end back home at the overflight height above the
/// terrain (None when the path ends at home).
fn overflight_leg(
    end: [f64; 2],
    home: [f64; 2],
    cfg: &ReferenceConfig,
    terrain: &dyn Fn(f64, f64) -> f64,
) -> Result<Option<Vec<P3>>, QuadError> {
    let ds = cfg.sample_spacing_m;
    let d = sub(home, end);
    let len = norm(d);
    // (written so that a non-finite length gives no leg, as a comparison `len > 1e-6` does)
    if len.partial_cmp(&1e-6) != Some(std::cmp::Ordering::Greater) {
        return Ok(None);
    }
    let k = (len / ds).ceil().max(1.0) as usize;
    let mut leg = Vec::with_capacity(k + 1);
    let mut ground = Vec::with_capacity(k + 1);
    for i in 0..=k {
        let f = i as f64 / k as f64;
        let (x, y) = (end[0] + f * d[0], end[1] + f * d[1]);
        ground.push(terrain_at(terrain, x, y)?);
    }
    let w = ((0.5 / ds).round() as usize).max(1);
    for i in 0..=k {
        let f = i as f64 / k as f64;
        let mut vmax = cfg.overflight_speed_mps;
        if i >= w && i + w <= k {
            let h = (w as f64) * (len / k as f64);
            let d2 = (ground[i + w] - 2.0 * ground[i] + ground[i - w]) / (h * h);
            if d2.abs() > 1e-9 {
                vmax = vmax.min((cfg.vertical_acc_mps2 / d2.abs()).sqrt());
            }
        }
        leg.push(P3 {
            p: [
                end[0] + f * d[0],
                end[1] + f * d[1],
                ground[i] + cfg.overflight_agl_m,
            ],
            vmax,
            ground: ground[i],
            phase: FlightPhase::Overflight,
            pass: None,
        });
    }
    Ok(Some(leg))
}

impl TrajectoryReference {
    /// Build the reference. Errors: a malformed path or pass list, a non-finite terrain height,
    /// a reference point outside the map bounds, invalid parameters.
    pub fn build(
        path: &InterRowPath,
        home: [f64; 2],
        cfg: &ReferenceConfig,
        terrain: &dyn Fn(f64, f64) -> f64,
    ) -> Result<Self, QuadError> {
        cfg.validate()?;
        validate_path(path, home)?;
        let b = path.bounds;
        // full 2-D path: home, then the points (consecutive duplicates removed)
        let mut full: Vec<[f64; 2]> = vec![home];
        let mut map_idx = Vec::with_capacity(path.points.len()); // points index -> full index
        for p in &path.points {
            let last = full[full.len() - 1];
            if dist(last, *p) > 1e-6 {
                full.push(*p);
            }
            map_idx.push(full.len() - 1);
        }
        let g_home = terrain_at(terrain, home[0], home[1])?;
        let mut out: Vec<Sample> = Vec::new();
        let mut t = 0.0;
        // 1. take-off
        out.push(Sample {
            t: 0.0,
            p: [home[0], home[1], g_home],
            v: [0.0; 3],
            a: [0.0; 3],
            phase: FlightPhase::TakeOff,
            ground: g_home,
            pass: None,
        });
        let leg = vertical_leg(
            cfg,
            home,
            g_home,
            g_home,
            g_home + cfg.cruise_agl_m,
            FlightPhase::TakeOff,
        );
        t = time_leg(
            &leg,
            cfg.vertical_acc_mps2.min(cfg.longitudinal_acc_mps2),
            t,
            &mut out,
        );
        pause(&mut out, &mut t, cfg.hover_pause_s);
        // 2. cruise over the path
        if full.len() >= 2 {
            let leg = cruise_leg(path, &full, &map_idx, cfg, terrain)?;
            t = time_leg(&leg, cfg.longitudinal_acc_mps2, t, &mut out);
            pause(&mut out, &mut t, cfg.hover_pause_s);
        }
        // 3. climb at the last row end
        let end = full[full.len() - 1];
        let g_end = terrain_at(terrain, end[0], end[1])?;
        let leg = vertical_leg(
            cfg,
            end,
            g_end,
            g_end + cfg.cruise_agl_m,
            g_end + cfg.overflight_agl_m,
            FlightPhase::Climb,
        );
        t = time_leg(&leg, cfg.vertical_acc_mps2, t, &mut out);
        pause(&mut out, &mut t, cfg.hover_pause_s);
        // 4. diagonal overflight back home at overflight height above the terrain
        if let Some(leg) = overflight_leg(end, home, cfg, terrain)? {
            t = time_leg(&leg, cfg.longitudinal_acc_mps2, t, &mut out);
            pause(&mut out, &mut t, cfg.hover_pause_s);
        }
        // 5. landing
        let leg = vertical_leg(
            cfg,
            home,
            g_home,
            g_home + cfg.overflight_agl_m,
            g_home,
            FlightPhase::Landing,
        );
        t = time_leg(&leg, cfg.vertical_acc_mps2, t, &mut out);
        let _ = t;
        // bounds
        for s in &out {
            if !b.contains(s.p[0], s.p[1]) {
                return Err(QuadError::ReferenceOutOfMap {
                    x: s.p[0],
                    y: s.p[1],
                });
            }
        }
        let mut pass_windows = vec![(f64::INFINITY, f64::NEG_INFINITY); path.passes.len()];
        for s in &out {
            if let Some(k) = s.pass {
                pass_windows[k].0 = pass_windows[k].0.min(s.t);
                pass_windows[k].1 = pass_windows[k].1.max(s.t);
            }
        }
        Ok(Self {
            samples: out,
            pass_windows,
            home,
        })
    }

    /// Total duration from take-off to touchdown, s.
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t)
    }

    /// Time windows `(t_start, t_end)` of the passes, in pass order.
    pub fn pass_windows(&self) -> &[(f64, f64)] {
        &self.pass_windows
    }

    /// Home position.
    pub fn home(&self) -> [f64; 2] {
        self.home
    }

    /// The reference at time `t` (clamped to `[0, duration]`), linearly interpolated.
    pub fn at(&self, t: f64) -> RefPoint {
        let s = &self.samples;
        let t = if t.is_finite() { t } else { 0.0 };
        let k = s.partition_point(|q| q.t <= t);
        let point = |q: &Sample, t: f64| RefPoint {
            t,
            p: q.p,
            v: q.v,
            a: q.a,
            phase: q.phase,
            ground_z: q.ground,
            pass: q.pass,
        };
        if k == 0 {
            return point(&s[0], t);
        }
        if k >= s.len() {
            let mut r = point(&s[s.len() - 1], t);
            r.v = [0.0; 3];
            r.a = [0.0; 3];
            r.phase = FlightPhase::Landed;
            return r;
        }
        let (a, b) = (&s[k - 1], &s[k]);
        let f = ((t - a.t) / (b.t - a.t).max(1e-12)).clamp(0.0, 1.0);
        let lerp = |x: [f64; 3], y: [f64; 3]| {
            [
                x[0] + f * (y[0] - x[0]),
                x[1] + f * (y[1] - x[1]),
                x[2] + f * (y[2] - x[2]),
            ]
        };
        RefPoint {
            t,
            p: lerp(a.p, b.p),
            v: lerp(a.v, b.v),
            a: lerp(a.a, b.a),
            // the segment a→b belongs to b's leg (a may be the previous leg's last sample)
            phase: b.phase,
            ground_z: a.ground + f * (b.ground - a.ground),
            pass: b.pass,
        }
    }
}

#[cfg(test)]
mod tests;

//! Path shortcutting, a post-step separate from the tree: stations along the path (its nodes and
//! a point every `STATION_SPACING` m) are reconnected greedily, from each station the farthest
//! one that an exact curve reaches more cheaply than the path does and that sweeps free.

use super::{PlannedPath, PlannerMode, RrtStar};
use crate::curves::{Curve, pieces_cost, shortest};
use crate::dubins::{Piece, piece_pose};
use crate::kinematics::wrap_angle;
use crate::world::Pose2;

/// Spacing of the extra stations along the path (m).
const STATION_SPACING: f64 = 1.0;

/// The pieces between arc lengths `s0` and `s1` of a chain.
fn slice(pieces: &[Piece], s0: f64, s1: f64) -> Vec<Piece> {
    let mut out = Vec::new();
    let mut at = 0.0f64;
    for pc in pieces {
        let (a, b) = (at.max(s0), (at + pc.length).min(s1));
        if b - a > 1e-12 {
            out.push(Piece {
                length: b - a,
                ..*pc
            });
        }
        at += pc.length;
    }
    out
}

/// Pose at arc length `s` of a chain from `from`, and the direction driven there.
fn pose_along(from: Pose2, pieces: &[Piece], s: f64) -> (Pose2, i8) {
    let mut at = from;
    let mut left = s;
    for pc in pieces {
        if left <= pc.length {
            return (piece_pose(at, pc, left.max(0.0)), pc.dir);
        }
        at = piece_pose(at, pc, pc.length);
        left -= pc.length;
    }
    (at, pieces.last().map_or(1, |p| p.dir))
}

impl RrtStar<'_> {
    /// Shortcuts a kinematic path with exact connections; returns it unchanged in geometric mode
    /// or when nothing is cheaper. Never costlier than `path`.
    pub fn shortcut(&self, path: &PlannedPath) -> PlannedPath {
        if !matches!(self.mode, PlannerMode::Kinematic)
            || path.pieces.is_empty()
            || path.waypoints.len() < 2
        {
            return path.clone();
        }
        let start = path.waypoints[0];
        let total: f64 = path.pieces.iter().map(|p| p.length).sum();
        // stations: the nodes' arc lengths and a regular spacing
        let mut ss: Vec<f64> = Vec::new();
        let mut at = start;
        let mut s = 0.0;
        let mut wi = 1;
        ss.push(0.0);
        for pc in &path.pieces {
            at = piece_pose(at, pc, pc.length);
            s += pc.length;
            if let Some(w) = path.waypoints.get(wi)
                && (at.x - w.x).hypot(at.y - w.y) < 1e-6
                && wrap_angle(at.theta - w.theta).abs() < 1e-6
            {
                ss.push(s);
                wi += 1;
            }
        }
        let mut k = 1.0;
        while k * STATION_SPACING < total {
            ss.push(k * STATION_SPACING);
            k += 1.0;
        }
        ss.push(total);
        ss.sort_by(|a, b| a.total_cmp(b));
        ss.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
        let st: Vec<(Pose2, i8)> = ss
            .iter()
            .map(|&s| pose_along(start, &path.pieces, s))
            .collect();
        // the direction driven just after each station (for the cusp at its far side)
        let exit: Vec<Option<i8>> = ss
            .iter()
            .map(|&s| (s < total - 1e-9).then(|| pose_along(start, &path.pieces, s + 1e-7).1))
            .collect();
        let goal_pose = path.waypoints[path.waypoints.len() - 1];
        let mut out_p: Vec<Piece> = Vec::new();
        let mut out_w = vec![start];
        let mut i = 0;
        let m = ss.len();
        while i + 1 < m {
            let entry = out_p.last().map(|p| p.dir);
            let mut found: Option<(usize, Curve)> = None;
            for j in ((i + 2)..m).rev() {
                let sub = slice(&path.pieces, ss[i], ss[j]);
                let cusp = |last: Option<i8>| match (exit[j], last) {
                    (Some(x), Some(l)) if x != l => self.cfg.cusp_cost,
                    _ => 0.0,
                };
                let sub_c = pieces_cost(&sub, &self.costs, entry) + cusp(sub.last().map(|p| p.dir));
                let to = if j + 1 == m { goal_pose } else { st[j].0 };
                let Some(c) = shortest(st[i].0, to, self.rho, self.gears, &self.costs, entry)
                else {
                    continue;
                };
                if c.cost + cusp(Some(c.last_dir())) < sub_c - 1e-9 && self.curve_free(st[i].0, &c)
                {
                    found = Some((j, c));
                    break;
                }
            }
            match found {
                Some((j, c)) => {
                    out_p.extend_from_slice(c.pieces());
                    out_w.push(if j + 1 == m { goal_pose } else { st[j].0 });
                    i = j;
                }
                None => {
                    out_p.extend(slice(&path.pieces, ss[i], ss[i + 1]));
                    out_w.push(if i + 2 == m { goal_pose } else { st[i + 1].0 });
                    i += 1;
                }
            }
        }
        let cost = pieces_cost(&out_p, &self.costs, None);
        if cost >= path.cost - 1e-9 {
            return path.clone();
        }
        PlannedPath {
            waypoints: out_w,
            length: out_p.iter().map(|p| p.length).sum(),
            cost,
            cusps: out_p.windows(2).filter(|w| w[0].dir != w[1].dir).count(),
            pieces: out_p,
        }
    }
}

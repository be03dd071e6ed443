//! The path tracker: follows a sequence of direction segments, finding the nearest reference
//! point forwards, taking the feed-forward a little ahead, profiling the speed to stop at each
//! segment end, and switching segments when the vehicle has reached one's end.

use super::reference::RefSegment;
use crate::kinematics::wrap_angle;
use crate::world::Pose2;
use vigna_domain::geometry::dist;

/// Path tracker over a sequence of direction segments.
#[derive(Debug, Clone)]
pub(super) struct PathTracker {
    segs: Vec<RefSegment>,
    seg: usize,
    pub(super) idx: usize,
    stop_at_end: bool,
}

/// One tracking step: the errors to the reference, its feed-forward and the target speed.
pub(super) struct TrackOut {
    pub(super) d_e: f64,
    pub(super) theta_e: f64,
    pub(super) beta_ff: f64,
    pub(super) kappa_ff: f64,
    pub(super) v_target: f64,
    pub(super) dir: i8,
    pub(super) finished: bool,
    pub(super) progress: f64,
}

impl PathTracker {
    pub(super) fn new(segs: Vec<RefSegment>) -> Self {
        Self {
            segs,
            seg: 0,
            idx: 0,
            stop_at_end: true,
        }
    }

    pub(super) fn total_length(&self) -> f64 {
        self.segs.iter().map(|s| s.length).sum()
    }

    pub(super) fn end_pose(&self) -> Option<Pose2> {
        self.segs.last().and_then(|s| s.pts.last()).map(|p| p.pose)
    }

    pub(super) fn step(&mut self, pose: Pose2, v_max: f64, accel: f64, v_now: f64) -> TrackOut {
        loop {
            let Some(seg) = self.segs.get(self.seg) else {
                return TrackOut {
                    d_e: 0.0,
                    theta_e: 0.0,
                    beta_ff: 0.0,
                    kappa_ff: 0.0,
                    v_target: 0.0,
                    dir: 1,
                    finished: true,
                    progress: 1.0,
                };
            };
            // nearest point, searching forward from the last one
            let hi = (self.idx + 200).min(seg.pts.len());
            let mut best = (f64::INFINITY, self.idx);
            for k in self.idx..hi {
                let q = seg.pts[k].pose;
                let d = dist(q.xy(), pose.xy());
                if d < best.0 {
                    best = (d, k);
                }
            }
            self.idx = best.1;
            let r = seg.pts[self.idx];
            let last = seg.pts[seg.pts.len() - 1];
            let remaining = seg.length - r.s;
            // has the vehicle reached or passed the segment end?
            let (s, c) = last.pose.theta.sin_cos();
            let mdir = seg.dir as f64;
            let along = ((pose.x - last.pose.x) * c + (pose.y - last.pose.y) * s) * mdir;
            let is_last = self.seg + 1 == self.segs.len();
            let tol = if is_last && !self.stop_at_end {
                0.0
            } else {
                -0.02
            };
            if (self.idx + 1 >= seg.pts.len() && along >= tol || along >= 0.0 && remaining < 0.3)
                && (v_now.abs() < 0.08 || !is_last || !self.stop_at_end)
            {
                self.seg += 1;
                self.idx = 0;
                continue;
            }
            let (sr, cr) = r.pose.theta.sin_cos();
            let d_e = -(pose.x - r.pose.x) * sr + (pose.y - r.pose.y) * cr;
            let theta_e = wrap_angle(pose.theta - r.pose.theta);
            // feed-forward from a point a little ahead (steering lag)
            let ahead_s = r.s + v_max.abs() * 0.3;
            let ahead = seg.pts[self.idx..]
                .iter()
                .find(|p| p.s >= ahead_s)
                .copied()
                .unwrap_or(last);
            let stop_needed = !is_last || self.stop_at_end;
            let v_profile = if stop_needed {
                (2.0 * accel * remaining.max(0.0)).sqrt() + 0.04
            } else {
                f64::INFINITY
            };
            let done_before: f64 = self.segs[..self.seg].iter().map(|s| s.length).sum();
            let total = self.total_length().max(1e-9);
            return TrackOut {
                d_e,
                theta_e,
                beta_ff: ahead.beta,
                kappa_ff: ahead.kappa,
                v_target: mdir * v_max.min(v_profile),
                dir: seg.dir,
                finished: false,
                progress: ((done_before + r.s) / total).clamp(0.0, 1.0),
            };
        }
    }
}

//! Reference segments: densified poses with arc length, side-slip and curvature feed-forward,
//! one driving direction each, built from a row's centre line, an RRT* path or a DWA rollout;
//! and the signed cross-track offset from a polyline.

use crate::rrt_star::PlannedPath;
use crate::world::Pose2;
use vigna_domain::geometry::dist;

/// (pose, side-slip, curvature) of one reference sample.
pub(super) type RefSample = (Pose2, f64, f64);

/// One reference sample with its arc length along the segment.
#[derive(Debug, Clone, Copy)]
pub(super) struct RefPoint {
    pub(super) pose: Pose2,
    pub(super) s: f64,
    pub(super) beta: f64,
    pub(super) kappa: f64,
}

/// Reference samples driven in one direction (`dir` = ±1).
#[derive(Debug, Clone)]
pub(super) struct RefSegment {
    pub(super) pts: Vec<RefPoint>,
    pub(super) dir: i8,
    pub(super) length: f64,
}

/// A segment from (pose, side-slip, curvature) samples; `None` when it has no length.
pub(super) fn build_segment(poses: &[(Pose2, f64, f64)], dir: i8) -> Option<RefSegment> {
    if poses.len() < 2 {
        return None;
    }
    let mut pts = Vec::with_capacity(poses.len());
    let mut s = 0.0;
    for (k, &(pose, beta, kappa)) in poses.iter().enumerate() {
        if k > 0 {
            let q = poses[k - 1].0;
            s += dist(pose.xy(), q.xy());
        }
        pts.push(RefPoint {
            pose,
            s,
            beta,
            kappa,
        });
    }
    (s > 1e-6).then_some(RefSegment {
        pts,
        dir,
        length: s,
    })
}

/// Densifies a polyline (driving order) into forward reference points every `ds` m, extended
/// by `ext` m at both ends.
pub(super) fn row_reference(line: &[[f64; 2]], ext: f64, ds: f64) -> Option<RefSegment> {
    let n = line.len();
    let d0 = [line[1][0] - line[0][0], line[1][1] - line[0][1]];
    let d1 = [
        line[n - 1][0] - line[n - 2][0],
        line[n - 1][1] - line[n - 2][1],
    ];
    let l0 = d0[0].hypot(d0[1]);
    let l1 = d1[0].hypot(d1[1]);
    if l0 < 1e-9 || l1 < 1e-9 {
        return None;
    }
    let mut pts = vec![[line[0][0] - ext * d0[0] / l0, line[0][1] - ext * d0[1] / l0]];
    pts.extend_from_slice(line);
    pts.push([
        line[n - 1][0] + ext * d1[0] / l1,
        line[n - 1][1] + ext * d1[1] / l1,
    ]);
    let mut poses = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = dist(b, a);
        if len < 1e-9 {
            continue;
        }
        let th = (b[1] - a[1]).atan2(b[0] - a[0]);
        let k = ((len / ds).ceil() as usize).max(1);
        for j in 0..k {
            let t = j as f64 / k as f64;
            poses.push((
                Pose2::new(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), th),
                0.0,
                0.0,
            ));
        }
    }
    let last = pts[pts.len() - 1];
    let th = poses.last().map_or(0.0, |p: &(Pose2, f64, f64)| p.0.theta);
    poses.push((Pose2::new(last[0], last[1], th), 0.0, 0.0));
    build_segment(&poses, 1)
}

/// Signed lateral offset of `p` from a polyline (positive to the left) and whether its projection
/// falls inside the polyline (not beyond either end).
pub fn polyline_offset(line: &[[f64; 2]], p: [f64; 2]) -> Option<(f64, bool)> {
    let mut best: Option<(f64, f64, bool)> = None;
    for (i, w) in line.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let l2 = d[0] * d[0] + d[1] * d[1];
        if l2 < 1e-18 {
            continue;
        }
        let t = ((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2;
        let inside = (t >= 0.0 || i > 0) && (t <= 1.0 || i + 2 < line.len());
        let tc = t.clamp(0.0, 1.0);
        let q = [a[0] + tc * d[0], a[1] + tc * d[1]];
        let off = dist(p, q);
        let side = d[0] * (p[1] - a[1]) - d[1] * (p[0] - a[0]);
        let signed = if side >= 0.0 { off } else { -off };
        if best.is_none_or(|b| off < b.0) {
            best = Some((off, signed, inside && (0.0..=1.0).contains(&t)));
        }
    }
    best.map(|b| (b.1, b.2))
}

/// The RRT* path itself as reference segments (no side-slip feed-forward).
pub(super) fn rrt_reference(path: &PlannedPath) -> Vec<RefSegment> {
    let dense = path.densify(0.05);
    let mut segs: Vec<(i8, Vec<RefSample>)> = Vec::new();
    for (k, &(pose, dir, kap)) in dense.iter().enumerate() {
        if k == 0 {
            continue;
        }
        match segs.last_mut() {
            Some((d, v)) if *d == dir => v.push((pose, 0.0, kap)),
            _ => segs.push((dir, vec![(dense[k - 1].0, 0.0, kap), (pose, 0.0, kap)])),
        }
    }
    segs.into_iter()
        .filter_map(|(d, v)| build_segment(&v, d))
        .collect()
}

//! Sampling: uniform over the bounds, goal bias, and informed sampling once a solution of cost
//! c_best exists (Gammell et al. 2014): only states that could lie on a cheaper path are drawn.
//! In the plane that is the ellipse with the start and goal as foci; on SE(2) the obstacle-free
//! exact curve costs are the admissible heuristic, so a state x is kept when
//! d(start, x) + d(x, goal) < c_best, drawn from the ellipse (the Euclidean bound, looser) by
//! rejection.

use rand::Rng;

use super::{PlannerMode, RrtStar, dist};
use crate::curves::shortest_below;
use crate::world::Pose2;

/// Draws per iteration before [`RrtStar::sample_free`] gives up and returns an invalid state.
const FREE_SAMPLE_TRIES: usize = 32;

impl RrtStar<'_> {
    /// A sample from the free space X_free (Karaman & Frazzoli's sampling domain) by rejection:
    /// draws of [`RrtStar::sample`] are tested with one footprint placement and an invalid one
    /// is drawn again, up to [`FREE_SAMPLE_TRIES`] times. On SE(2) most uniform draws between
    /// the rows are invalid (a random heading across a 1.9 m gap); steering eight candidates to
    /// each of them costs far more than the one check that throws it away.
    pub(super) fn sample_free(&mut self) -> Pose2 {
        let mut x = self.sample();
        for _ in 1..FREE_SAMPLE_TRIES {
            if self.valid(x) {
                break;
            }
            x = self.sample();
        }
        x
    }

    pub(super) fn sample(&mut self) -> Pose2 {
        let theta = self
            .rng
            .random_range(-std::f64::consts::PI..std::f64::consts::PI);
        if self.rng.random::<f64>() < self.cfg.goal_bias {
            return self.goal;
        }
        if self.cfg.informed
            && let Some(c_best) = self.best_cost()
            && let PlannerMode::Kinematic = self.mode
            && let Some(p) = self.sample_informed_kinematic(c_best, theta)
        {
            return p;
        }
        if self.cfg.informed
            && let Some(c_best) = self.best_cost()
            && let PlannerMode::Geometric { .. } = self.mode
        {
            let c_min = dist(self.start.xy(), self.goal.xy());
            if c_best > c_min + 1e-9 {
                for _ in 0..32 {
                    let p = self.sample_ellipse(c_best, c_min);
                    if self.in_bounds(Pose2::new(p[0], p[1], 0.0)) {
                        return Pose2::new(p[0], p[1], theta);
                    }
                }
            }
        }
        let x = self.rng.random_range(self.bmin[0]..self.bmax[0]);
        let y = self.rng.random_range(self.bmin[1]..self.bmax[1]);
        Pose2::new(x, y, theta)
    }

    fn sample_ellipse(&mut self, c_best: f64, c_min: f64) -> [f64; 2] {
        let (s, g) = (self.start.xy(), self.goal.xy());
        let centre = [(s[0] + g[0]) / 2.0, (s[1] + g[1]) / 2.0];
        let ang = (g[1] - s[1]).atan2(g[0] - s[0]);
        let r1 = c_best / 2.0;
        let r2 = (c_best * c_best - c_min * c_min).max(0.0).sqrt() / 2.0;
        let rho = self.rng.random::<f64>().sqrt();
        let phi = self.rng.random_range(0.0..std::f64::consts::TAU);
        let (ux, uy) = (rho * phi.cos() * r1, rho * phi.sin() * r2);
        let (sa, ca) = ang.sin_cos();
        [centre[0] + ca * ux - sa * uy, centre[1] + sa * ux + ca * uy]
    }

    /// A state of the kinematic informed set, or `None` after 64 rejections.
    fn sample_informed_kinematic(&mut self, c_best: f64, theta: f64) -> Option<Pose2> {
        let c_min = dist(self.start.xy(), self.goal.xy());
        if c_best <= c_min + 1e-9 {
            return None;
        }
        let mut theta = theta;
        for _ in 0..64 {
            let p = self.sample_ellipse(c_best, c_min);
            let x = Pose2::new(p[0], p[1], theta);
            theta = self
                .rng
                .random_range(-std::f64::consts::PI..std::f64::consts::PI);
            if !self.in_bounds(x) {
                continue;
            }
            let (rho, gears, costs) = (self.rho, self.gears, &self.costs);
            let to = shortest_below(self.start, x, rho, gears, costs, None, c_best);
            let Some(a) = to else { continue };
            let from = shortest_below(x, self.goal, rho, gears, costs, None, c_best - a.cost);
            if from.is_some_and(|b| a.cost + b.cost < c_best) {
                return Some(x);
            }
        }
        None
    }
}

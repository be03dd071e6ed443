//! The scenario's ground truth on the agent's side: the rows as they stand, the true ground and
//! the parcel fence. A simulated agent regenerates it from the scenario file it is given (the
//! scenario generator is seeded and deterministic, so it is the coordinator's truth). It goes
//! to the simulated plants (the ground a quadrotor flies over and lands on) and to the checks
//! behind the sortie's figures (collisions with the true rows, clearance to the true canopy,
//! height above the true ground); never to the planners or the controllers, which work on the
//! published map and their own measurements. A user's own field has no ground truth: the map
//! stands in for it and the figures say so (`truth_available` 0). Pure code.

use vigna_domain::map::FieldError;
use vigna_domain::scenario::VineRow;
use vigna_domain::terrain::{SyntheticTerrain, Terrain};
use vigna_domain::{GeoPoint, Scenario, VineyardMap};

use crate::field;

/// The world as it is, in the scenario's local frame.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    /// The frame's origin: the truth is only used with a map in the same frame.
    pub origin: GeoPoint,
    /// The true ground, m AMSL.
    pub terrain: SyntheticTerrain,
    /// The true rows (centre lines and canopy).
    pub rows: Vec<VineRow>,
    /// The parcel fence, ENU m, not closed.
    pub boundary: Vec<[f64; 2]>,
}

impl GroundTruth {
    /// The scenario's truth, or `None` for a field without one (`Scenario::has_ground_truth`).
    pub fn of(scenario: &Scenario) -> Option<Self> {
        scenario.has_ground_truth().then(|| Self {
            origin: scenario.spec.origin,
            terrain: scenario.terrain.clone(),
            rows: scenario.rows.clone(),
            boundary: scenario.boundary.clone(),
        })
    }

    /// The true ground height at an ENU position, m AMSL.
    pub fn ground(&self, east: f64, north: f64) -> f64 {
        self.terrain.height(east, north)
    }

    /// The true ground's gradient `[dz/de, dz/dn]` (central differences over ±0.5 m).
    pub fn slope(&self, east: f64, north: f64) -> [f64; 2] {
        slope_of(&|e, n| self.ground(e, n), east, north)
    }

    /// Whether `map` is in this truth's frame (same origin), so that the two can be compared.
    pub fn fits(&self, map: &VineyardMap) -> bool {
        let (a, b) = (self.origin, map.origin);
        (a.lat_deg - b.lat_deg).abs() < 1e-9
            && (a.lon_deg - b.lon_deg).abs() < 1e-9
            && (a.alt_m - b.alt_m).abs() < 1e-3
    }

    /// Each row's true canopy footprint: its centre line widened by half the canopy width
    /// each side, over the row's whole length (a missing plant leaves its neighbours' canopy:
    /// the footprint does not open at gaps).
    pub fn row_footprints(&self) -> Vec<Vec<[f64; 2]>> {
        self.rows
            .iter()
            .filter_map(|r| field::line_footprint(&r.centerline, r.canopy.width_m))
            .collect()
    }

    /// The true canopy as convex pieces, one rectangle per centre-line segment (its own
    /// normal, overlapping the next by a few centimetres so that a bend leaves no slit).
    pub fn row_pieces(&self) -> Vec<Vec<[f64; 2]>> {
        const OVERLAP_M: f64 = 0.05;
        let mut out = Vec::new();
        for r in &self.rows {
            let half = r.canopy.width_m.max(0.05) / 2.0;
            for w in r.centerline.windows(2) {
                let (a, b) = (w[0], w[1]);
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let l = dx.hypot(dy);
                if l.is_nan() || l <= 1e-9 {
                    continue;
                }
                let (ux, uy) = (dx / l, dy / l);
                let (nx, ny) = (-uy * half, ux * half);
                let a = [a[0] - OVERLAP_M * ux, a[1] - OVERLAP_M * uy];
                let b = [b[0] + OVERLAP_M * ux, b[1] + OVERLAP_M * uy];
                out.push(vec![
                    [a[0] - nx, a[1] - ny],
                    [b[0] - nx, b[1] - ny],
                    [b[0] + nx, b[1] + ny],
                    [a[0] + nx, a[1] + ny],
                ]);
            }
        }
        out
    }

    /// The UGV's true world: the true canopy ([`Self::row_pieces`]) and the fence as
    /// obstacles, no turning areas (the turning areas are the map's rule for where to turn, not
    /// a thing in the field).
    pub fn ugv_world(&self) -> Result<vigna_ugv::world::PlanningWorld, FieldError> {
        let b = &self.boundary;
        let fence: Vec<[[f64; 2]; 2]> =
            (0..b.len()).map(|k| [b[k], b[(k + 1) % b.len()]]).collect();
        vigna_ugv::world::PlanningWorld::new(&self.row_pieces(), &fence, &[])
            .map_err(|e| FieldError::World(e.to_string()))
    }

    /// Moves row `index` sideways by `offset_m` (to its left, looking from its first end), in
    /// the truth only: a map that is wrong about one row, for tests.
    pub fn shift_row(&mut self, index: usize, offset_m: f64) {
        let Some(row) = self.rows.iter_mut().find(|r| r.index == index) else {
            return;
        };
        let [a, b] = row.ends();
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy).max(1e-12);
        let (nx, ny) = (-dy / l * offset_m, dx / l * offset_m);
        for p in row
            .centerline
            .iter_mut()
            .chain(row.plants.iter_mut().map(|p| &mut p.position))
        {
            p[0] += nx;
            p[1] += ny;
        }
    }
}

/// A height field's gradient `[dz/de, dz/dn]` by central differences over ±0.5 m (0 where
/// it is not finite).
pub fn slope_of(height: &dyn Fn(f64, f64) -> f64, east: f64, north: f64) -> [f64; 2] {
    const H: f64 = 0.5;
    let d = |a: f64, b: f64| {
        let g = (a - b) / (2.0 * H);
        if g.is_finite() { g } else { 0.0 }
    };
    [
        d(height(east + H, north), height(east - H, north)),
        d(height(east, north + H), height(east, north - H)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::ScenarioSpec;

    #[test]
    fn the_barolo_truth_is_its_scenario_s_and_a_user_field_has_none() {
        let s = Scenario::barolo();
        let t = GroundTruth::of(&s).expect("the built-in parcel has a ground truth");
        assert_eq!(t.rows.len(), 16);
        assert_eq!(t.row_footprints().len(), 16);
        let pieces = t.row_pieces();
        assert!(pieces.len() > 16 * 50, "{}", pieces.len());
        t.ugv_world().expect("true world");
        let [e, n] = s.spec.home;
        assert_eq!(t.ground(e, n), s.ground(e, n));
        // Barolo's slopes: a few to 20 per cent
        let g = t.slope(e, n);
        let grade = g[0].hypot(g[1]);
        assert!(grade > 0.01 && grade < 0.3, "{g:?}");
        // a row centre is inside its piece of canopy, the inter-row beside it is not
        let row = &t.rows[3];
        let mid = row.centerline[row.centerline.len() / 2];
        let inside = |p: [f64; 2]| pieces.iter().any(|q| vigna_domain::polygon::contains(q, p));
        assert!(inside(mid));
        let mut moved = t.clone();
        moved.shift_row(3, 1.25);
        let row = &moved.rows[3];
        let now = row.centerline[row.centerline.len() / 2];
        assert!(((now[0] - mid[0]).hypot(now[1] - mid[1]) - 1.25).abs() < 1e-9);
        assert!(
            !moved
                .row_pieces()
                .iter()
                .any(|q| vigna_domain::polygon::contains(q, mid))
        );
        let mut user = ScenarioSpec::barolo();
        user.rows.count = 0;
        assert!(GroundTruth::of(&Scenario::build(user).expect("user field")).is_none());
    }
}

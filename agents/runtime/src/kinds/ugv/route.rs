//! The UGV's planning world and its route for a sortie: from the published map to the
//! obstacles, fence and turning areas the planner sees, and the passes in driving order with the
//! transit legs that bring the vehicle to the headland each pass starts from. Pure code.

use vigna_domain::VineyardMap;
use vigna_domain::task::Direction;

use crate::field::{FieldError, headland_areas, length, row_obstacles};

/// The UGV's planning world: the rows' mesh shadows ([`row_obstacles`]) as obstacles, the
/// parcel fence as segments,
/// and the headland turning areas of [`headland_areas`]. The headland nearest to `parked` (the
/// vehicle's position, when it is parked outside the headlands, e.g. in the yard by the
/// parcel's corner) is grown to take it in, so the approach to the first pass is planned like
/// any other turn.
pub fn ugv_world(
    map: &VineyardMap,
    parked: Option<[f64; 2]>,
) -> Result<vigna_ugv::world::PlanningWorld, FieldError> {
    let b = &map.boundary;
    let segments: Vec<[[f64; 2]; 2]> = (0..b.len()).map(|k| [b[k], b[(k + 1) % b.len()]]).collect();
    let mut areas = headland_areas(map);
    if let Some(p) = parked {
        let inside = areas.iter().any(|a| vigna_domain::polygon::contains(a, p));
        let nearest = areas.iter_mut().min_by(|a, b| {
            let d = |x: &Vec<[f64; 2]>| {
                x.iter()
                    .map(|q| (q[0] - p[0]).hypot(q[1] - p[1]))
                    .fold(f64::INFINITY, f64::min)
            };
            d(a).total_cmp(&d(b))
        });
        if !inside && let Some(area) = nearest {
            // a margin for the vehicle's body around the parked position
            let mut pts = area.clone();
            for (dx, dy) in [(-1.5, -1.5), (1.5, -1.5), (1.5, 1.5), (-1.5, 1.5)] {
                pts.push([p[0] + dx, p[1] + dy]);
            }
            *area = vigna_domain::polygon::convex_hull(&pts);
        }
    }
    vigna_ugv::world::PlanningWorld::new(&row_obstacles(map), &segments, &areas)
        .map_err(|e| FieldError::World(e.to_string()))
}

/// A UGV's sortie as driven: its planning world and the passes in driving order. `work[k]` is
/// the task index that driven pass `k` works, or `None` for a transit leg that only brings the
/// vehicle to the headland its next pass starts from.
pub struct UgvRoute {
    pub world: vigna_ugv::world::PlanningWorld,
    pub passes: Vec<vigna_ugv::drive::Pass>,
    pub work: Vec<Option<usize>>,
}

impl UgvRoute {
    /// How many work passes are among the first `driven` passes.
    pub fn work_done(&self, driven: usize) -> usize {
        self.work.iter().take(driven).flatten().count()
    }

    /// How many transit legs the route has.
    pub fn transit_legs(&self) -> usize {
        self.work.iter().filter(|w| w.is_none()).count()
    }
}

/// Where a UGV is relative to the inter-rows: inside inter-row `k` at arc length `s` along its
/// forward centre line, when it is in no turning area and within half a row spacing of the line
/// (strictly between the line's ends).
fn inside_inter_row(
    map: &VineyardMap,
    lines: &[Vec<[f64; 2]>],
    here: [f64; 2],
) -> Option<(usize, f64)> {
    if headland_areas(map)
        .iter()
        .any(|a| vigna_domain::polygon::contains(a, here))
    {
        return None;
    }
    let mut best: Option<(usize, f64, f64)> = None;
    for (k, line) in lines.iter().enumerate() {
        let Some((s, d)) = vigna_domain::polygon::project(line, here) else {
            continue;
        };
        let half_spacing = match (map.row(k as u32), map.row(k as u32 + 1)) {
            (Some(a), Some(b)) => {
                let mid = a.centerline[a.centerline.len() / 2];
                vigna_domain::polygon::project(&b.centerline, mid).map_or(0.0, |(_, w)| w / 2.0)
            }
            _ => 0.0,
        };
        if s > 0.0 && s < length(line) && d < half_spacing && best.is_none_or(|b| d < b.2) {
            best = Some((k, s, d));
        }
    }
    best.map(|(k, s, _)| (k, s))
}

/// The UGV's route for a sortie from `here` (heading `heading_rad`) through `tasks` (inter-row
/// and direction each, in order). The vehicle can only leave an inter-row at one of its ends and
/// can only turn in a headland, so:
/// - started inside an inter-row (a sortie given mid-field), it drives on to the end it faces,
///   and if its first task is that inter-row in that direction it simply carries on along it;
/// - when a pass begins in the other headland than the one the vehicle is in (the first one, or
///   one whose direction does not alternate with the pass before, as happens when passes are
///   handed on from a lost vehicle), it crosses the field along an inter-row near that pass
///   (not the one it has just left: it turns into the next inter-row, not back into its own)
///   and turns into the pass there.
pub fn ugv_route(
    map: &VineyardMap,
    here: [f64; 2],
    heading_rad: f64,
    tasks: &[(u32, Direction)],
    headland_extension_m: f64,
) -> Result<UgvRoute, FieldError> {
    use vigna_domain::polygon::sub_line;
    use vigna_ugv::drive::Pass;
    let lines: Vec<Vec<[f64; 2]>> = (0..map.inter_row_count())
        .map(|k| map.inter_row_line(k, Direction::Forward))
        .collect::<Result<_, _>>()?;
    let mut passes = Vec::with_capacity(tasks.len());
    for &(k, dir) in tasks {
        let line = lines
            .get(k as usize)
            .cloned()
            .ok_or(FieldError::NoSuchInterRow {
                version: map.version,
                inter_row: k,
                a: k,
                b: k + 1,
            })?;
        passes.push(Pass {
            centerline: line,
            reversed: dir == Direction::Reverse,
        });
    }
    let inside = inside_inter_row(map, &lines, here);
    let world = ugv_world(map, inside.is_none().then_some(here))?;
    // the reference points just beyond a driving line's ends, where its turns begin and end
    let beyond = |line: &[[f64; 2]], at_end: bool| {
        let n = line.len();
        let (p, q) = if at_end {
            (line[n - 2], line[n - 1])
        } else {
            (line[1], line[0])
        };
        let l = (q[0] - p[0]).hypot(q[1] - p[1]).max(1e-9);
        [
            q[0] + headland_extension_m * (q[0] - p[0]) / l,
            q[1] + headland_extension_m * (q[1] - p[1]) / l,
        ]
    };
    let mut driven: Vec<(Pass, Option<usize>)> = Vec::with_capacity(tasks.len() + 2);
    // where the vehicle is when it turns towards its next pass, and the inter-row it leaves
    let mut at = here;
    let mut left: Option<u32> = None;
    let mut first_resumed = false;
    if let Some((k, s)) = inside {
        let line = &lines[k];
        let total = length(line);
        let a = vigna_domain::polygon::point_at(line, (s - 0.5).max(0.0));
        let b = vigna_domain::polygon::point_at(line, (s + 0.5).min(total));
        let forward = (b[0] - a[0]) * heading_rad.cos() + (b[1] - a[1]) * heading_rad.sin() >= 0.0;
        let leg = Pass {
            centerline: if forward {
                sub_line(line, s, total)
            } else {
                sub_line(line, 0.0, s)
            },
            reversed: !forward,
        };
        let driving = leg.driving_line();
        if driving.len() >= 2 {
            at = beyond(&driving, true);
            left = Some(k as u32);
            first_resumed = tasks
                .first()
                .is_some_and(|&(t, dir)| t as usize == k && (dir == Direction::Forward) == forward);
            driven.push((leg, first_resumed.then_some(0)));
        }
    }
    for (w, pass) in passes.into_iter().enumerate() {
        if w == 0 && first_resumed {
            continue;
        }
        let inter_row = tasks[w].0;
        let driving = pass.driving_line();
        let entry = beyond(&driving, false);
        if let (Some(from), Some(to)) = (world.turning_area_at(at), world.turning_area_at(entry))
            && from != to
        {
            let d = |e: [f64; 2]| (e[0] - at[0]).hypot(e[1] - at[1]);
            let near_end = |j: u32| {
                let l = &lines[j as usize];
                let (a, b) = (d(l[0]), d(l[l.len() - 1]));
                (a.min(b), b < a)
            };
            let n = lines.len() as u32;
            let transit = [1, 2]
                .into_iter()
                .flat_map(|off| [inter_row.checked_sub(off), Some(inter_row + off)])
                .flatten()
                .filter(|&j| j < n && Some(j) != left)
                .min_by(|&a, &b| near_end(a).0.total_cmp(&near_end(b).0))
                .unwrap_or(inter_row);
            driven.push((
                Pass {
                    centerline: lines[transit as usize].clone(),
                    reversed: near_end(transit).1,
                },
                None,
            ));
        }
        at = beyond(&driving, true);
        left = Some(inter_row);
        driven.push((pass, Some(w)));
    }
    let (passes, work) = driven.into_iter().unzip();
    Ok(UgvRoute {
        world,
        passes,
        work,
    })
}

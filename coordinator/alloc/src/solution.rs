//! The search's internal solution ([`Sol`]: routes, their times, the pinned visits and the
//! unassigned tasks), how two are compared, and the bidders every search draws candidates
//! from.

use crate::problem::{EPS, Problem, Visit};

/// An internal solution.
#[derive(Debug, Clone)]
pub(crate) struct Sol {
    pub routes: Vec<Vec<Visit>>,
    pub time: Vec<f64>,
    /// Leading visits of each route that the search must not move (tasks in hand).
    pub pinned: Vec<usize>,
    /// Tasks the search could not fit (capacity).
    pub unassigned: Vec<u32>,
}

impl Sol {
    pub fn empty(p: &Problem<'_>) -> Self {
        Self {
            routes: vec![Vec::new(); p.m()],
            time: vec![0.0; p.m()],
            pinned: vec![0; p.m()],
            unassigned: (0..p.n() as u32).collect(),
        }
    }
    pub(crate) fn makespan(&self) -> f64 {
        self.time.iter().copied().fold(0.0, f64::max)
    }
    pub(crate) fn dist(&self, p: &Problem<'_>) -> f64 {
        self.time
            .iter()
            .zip(p.vehicles)
            .map(|(t, v)| t * v.speed_mps)
            .sum()
    }
    pub(crate) fn key(&self, p: &Problem<'_>) -> (usize, f64, f64) {
        (self.unassigned.len(), self.makespan(), self.dist(p))
    }
    pub(crate) fn refresh(&mut self, p: &Problem<'_>, v: usize) {
        self.time[v] = p.route_time(v, &self.routes[v]);
    }
}

pub(crate) fn better(a: (usize, f64, f64), b: (usize, f64, f64)) -> bool {
    if a.0 != b.0 {
        return a.0 < b.0;
    }
    let tol = EPS * (1.0 + a.1.abs().max(b.1.abs()));
    if a.1 < b.1 - tol {
        return true;
    }
    if a.1 > b.1 + tol {
        return false;
    }
    a.2 < b.2 - EPS * (1.0 + b.2.abs())
}

/// For each task, the `k` capable vehicles with the cheapest trip from their start to it
/// (either end), nearest first, ties by vehicle index: the large search's and the LNS's bidders.
pub(crate) fn nearest_bidders(p: &Problem<'_>, k: usize) -> Vec<Vec<u32>> {
    (0..p.n() as u32)
        .map(|t| {
            let mut c: Vec<(f64, u32)> = p.tasks[t as usize]
                .eligible
                .iter()
                .map(|&v| {
                    let go = p
                        .dirs(t)
                        .map(|r| p.travel(v as usize, p.start(v as usize), p.ends(t, r).0))
                        .fold(f64::INFINITY, f64::min);
                    (go, v)
                })
                .collect();
            c.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            c.truncate(k);
            c.into_iter().map(|x| x.1).collect()
        })
        .collect()
}

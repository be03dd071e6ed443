//! Handing in-field work over when vehicles are lost or come back. Pure: the runtime gives
//! the routes of the vehicles online and applies what comes back.
//!
//! The full allocation (`vigna_alloc`) plans the whole mission at the start; these are the
//! quick repairs in between: each waiting task to the capable vehicle with the least work left
//! (in estimated seconds) that still has the endurance for it, and the tails of long routes
//! moved to short ones.

use std::collections::BTreeSet;

use vigna_domain::task::{Requirement, WorkKind};
use vigna_domain::{AgentId, TaskId, VehicleKind};

/// A vehicle online that can take passes, with the work it has the implements for, its open
/// tasks in route order and the working time its battery has left (`f64::INFINITY` when
/// unknown).
#[derive(Debug, Clone, PartialEq)]
pub struct Holder {
    pub agent: AgentId,
    pub kind: VehicleKind,
    pub capabilities: BTreeSet<WorkKind>,
    pub route: Vec<TaskId>,
    pub endurance_s: f64,
}

/// What a task asks of the vehicle that takes it: its kind (the requirement) and, for a pass,
/// the implement for its work.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskNeed {
    pub requirement: Requirement,
    pub work: Option<WorkKind>,
}

impl TaskNeed {
    /// What `task` asks.
    pub fn of(task: &vigna_domain::Task) -> Self {
        Self {
            requirement: task.requirement,
            work: match task.kind {
                vigna_domain::TaskKind::Pass { work, .. } => Some(work),
                vigna_domain::TaskKind::Survey { .. } => None,
            },
        }
    }
}

impl Holder {
    /// The estimated seconds of work in its route.
    pub fn load_s(&self, work_s: &impl Fn(&TaskId, VehicleKind) -> f64) -> f64 {
        self.route.iter().map(|t| work_s(t, self.kind)).sum()
    }
}

/// Whether a vehicle of `kind` may do a task with requirement `need`.
pub fn capable(need: Option<Requirement>, kind: VehicleKind) -> bool {
    match need {
        Some(Requirement::UgvOnly) => kind == VehicleKind::Ugv4ws,
        Some(Requirement::UavOnly) => kind.is_aerial(),
        _ => true,
    }
}

/// Whether a vehicle of `kind` with `capabilities` may do a task that asks `need`: its kind,
/// and the implement for the work. A task whose need is unknown (not in the ledger) goes by kind
/// alone. The one rule for hand-overs and for the ledger's check afterwards.
pub fn may_do(
    kind: VehicleKind,
    capabilities: &BTreeSet<WorkKind>,
    need: Option<TaskNeed>,
) -> bool {
    capable(need.map(|n| n.requirement), kind)
        && need
            .and_then(|n| n.work)
            .is_none_or(|w| capabilities.contains(&w))
}

impl Holder {
    /// Whether it may do a task that asks `need` ([`may_do`]).
    pub fn can_do(&self, need: Option<TaskNeed>) -> bool {
        may_do(self.kind, &self.capabilities, need)
    }
}

/// What [`hand_out`] could not place well.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HandOut {
    /// Tasks no holder can do (no capable vehicle online).
    pub left: Vec<TaskId>,
    /// Tasks given to a vehicle whose endurance does not cover them, because none online had
    /// it: reported, not dropped (its battery has to be swapped, or the task waits for it).
    pub beyond_endurance: Vec<(TaskId, AgentId)>,
}

/// Appends each of `waiting` to the route of the capable holder with the least work (seconds,
/// by `work_s`) among those with the endurance left for it, preferring those `preferred` says
/// yes to; when no capable holder has the endurance, to the least loaded capable one anyway
/// (listed in [`HandOut::beyond_endurance`]).
pub fn hand_out(
    holders: &mut [Holder],
    waiting: &[TaskId],
    need: impl Fn(&TaskId) -> Option<TaskNeed>,
    preferred: impl Fn(&TaskId, &AgentId) -> bool,
    work_s: impl Fn(&TaskId, VehicleKind) -> f64,
) -> HandOut {
    let mut out = HandOut::default();
    for task in waiting {
        let n = need(task);
        let pick = |only_preferred: bool, must_fit: bool| {
            holders
                .iter()
                .enumerate()
                .filter(|(_, h)| h.can_do(n))
                .filter(|(_, h)| !only_preferred || preferred(task, &h.agent))
                .map(|(k, h)| (k, h.load_s(&work_s), work_s(task, h.kind), h.endurance_s))
                .filter(|&(_, load, w, endurance)| !must_fit || load + w <= endurance)
                .min_by(|a, b| (a.1 + a.2).total_cmp(&(b.1 + b.2)))
                .map(|(k, ..)| k)
        };
        let fits = pick(true, true).or_else(|| pick(false, true));
        match fits.map(|k| (k, true)).or_else(|| {
            pick(true, false)
                .or_else(|| pick(false, false))
                .map(|k| (k, false))
        }) {
            Some((k, fit)) => {
                holders[k].route.push(task.clone());
                if !fit {
                    out.beyond_endurance
                        .push((task.clone(), holders[k].agent.clone()));
                }
            }
            None => out.left.push(task.clone()),
        }
    }
    out
}

/// Evens the routes out: while the longest route has a task that can go to a capable holder
/// that would still have fewer tasks than the longest has now, the last such task moves there
/// (to the end of its route). A route's first task never moves (it may be under way), nor does one
/// `movable` says no to, and a task goes only where `allowed` says it may. Returns how many moved.
pub fn level(
    holders: &mut [Holder],
    need: impl Fn(&TaskId) -> Option<TaskNeed>,
    movable: impl Fn(&TaskId) -> bool,
    allowed: impl Fn(&TaskId, &AgentId) -> bool,
) -> usize {
    let mut moved = 0;
    loop {
        // the longest route with a task that can move somewhere shorter
        let mut best: Option<(usize, usize, usize)> = None; // (from, task index, to)
        for (f, from) in holders.iter().enumerate() {
            if best.is_some_and(|(bf, ..)| holders[bf].route.len() >= from.route.len()) {
                continue;
            }
            // its last task that may move and has somewhere shorter to go
            let found = (1..from.route.len()).rev().find_map(|k| {
                if !movable(&from.route[k]) {
                    return None;
                }
                let n = need(&from.route[k]);
                holders
                    .iter()
                    .enumerate()
                    .filter(|&(t, h)| t != f && h.can_do(n) && allowed(&from.route[k], &h.agent))
                    .min_by_key(|(_, h)| h.route.len())
                    .filter(|(_, h)| h.route.len() + 1 < from.route.len())
                    .map(|(t, _)| (k, t))
            });
            if let Some((k, t)) = found {
                best = Some((f, k, t));
            }
        }
        let Some((f, k, t)) = best else {
            return moved;
        };
        let task = holders[f].route.remove(k);
        holders[t].route.push(task);
        moved += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn holder(id: &str, kind: VehicleKind, tasks: &[&str]) -> Holder {
        Holder {
            agent: AgentId::new(id).unwrap(),
            kind,
            capabilities: crate::passes::default_capabilities(kind),
            route: tasks.iter().map(|t| TaskId::new(*t).unwrap()).collect(),
            endurance_s: f64::INFINITY,
        }
    }

    /// Every task takes one second: the least work is the fewest tasks.
    fn one(_: &TaskId, _: VehicleKind) -> f64 {
        1.0
    }

    fn ids(h: &Holder) -> Vec<&str> {
        h.route.iter().map(|t| t.as_str()).collect()
    }

    /// By the task's first letter: `g` UGV-only, `a` UAV-only, `s` spraying (UGV-only), else
    /// scouting by either kind.
    fn need(t: &TaskId) -> Option<TaskNeed> {
        let (requirement, work) = match t.as_str().as_bytes()[0] {
            b'g' => (Requirement::UgvOnly, WorkKind::Scouting),
            b'a' => (Requirement::UavOnly, WorkKind::Scouting),
            b's' => (Requirement::UgvOnly, WorkKind::Spraying),
            _ => (Requirement::Either, WorkKind::Scouting),
        };
        Some(TaskNeed {
            requirement,
            work: Some(work),
        })
    }

    #[test]
    fn a_spraying_pass_never_goes_to_a_vehicle_without_the_sprayer() {
        let ids = |names: &[&str]| -> Vec<TaskId> {
            names.iter().map(|t| TaskId::new(*t).unwrap()).collect()
        };
        // the UGV was lost: its spraying passes wait, its scouting goes to the quadrotors
        let mut quads = vec![
            holder("quad-1", VehicleKind::Quadrotor, &[]),
            holder("quad-2", VehicleKind::Quadrotor, &["e1"]),
        ];
        let out = hand_out(
            &mut quads,
            &ids(&["s1", "e2", "s2"]),
            need,
            |_, _| true,
            one,
        );
        assert_eq!(out.left, ids(&["s1", "s2"]));
        assert!(
            quads
                .iter()
                .all(|h| !h.route.iter().any(|t| t.as_str().starts_with('s')))
        );
        // even a quadrotor the fleet file gives a sprayer: spraying is UGV-only work
        quads[0].capabilities.insert(WorkKind::Spraying);
        let out = hand_out(&mut quads, &ids(&["s1"]), need, |_, _| true, one);
        assert_eq!(out.left, ids(&["s1"]));
        // a UGV without the sprayer neither; one with it takes both
        let mut ugvs = vec![
            holder("ugv-1", VehicleKind::Ugv4ws, &[]),
            holder("ugv-2", VehicleKind::Ugv4ws, &["e1", "e2", "e3"]),
        ];
        ugvs[0].capabilities = [WorkKind::Scouting].into();
        let out = hand_out(&mut ugvs, &ids(&["s1", "s2"]), need, |_, _| true, one);
        assert!(out.left.is_empty());
        assert_eq!(ids_of(&ugvs[1]), ["e1", "e2", "e3", "s1", "s2"]);
        assert!(ugvs[0].route.is_empty());
        // levelling does not move a spraying pass to the UGV without the sprayer either
        assert_eq!(level(&mut ugvs, need, |_| true, |_, _| true), 2);
        assert_eq!(ids_of(&ugvs[1]), ["e1", "s1", "s2"]);
        assert_eq!(ids_of(&ugvs[0]), ["e3", "e2"]);
    }

    fn ids_of(h: &Holder) -> Vec<&str> {
        ids(h)
    }

    #[test]
    fn waiting_work_goes_to_the_least_loaded_capable_vehicle() {
        let mut hs = vec![
            holder("ugv-1", VehicleKind::Ugv4ws, &["e1", "e2"]),
            holder("quad-1", VehicleKind::Quadrotor, &[]),
        ];
        let waiting: Vec<TaskId> = ["g1", "e3", "a1", "e4"]
            .iter()
            .map(|t| TaskId::new(*t).unwrap())
            .collect();
        let left = hand_out(&mut hs, &waiting, need, |_, _| true, one).left;
        assert!(left.is_empty());
        assert_eq!(ids(&hs[0]), ["e1", "e2", "g1"]);
        assert_eq!(ids(&hs[1]), ["e3", "a1", "e4"]);
        // a UGV-only task with no UGV online is handed back
        let mut quads = vec![holder("quad-1", VehicleKind::Quadrotor, &[])];
        let left = hand_out(&mut quads, &waiting[..1], need, |_, _| true, one).left;
        assert_eq!(left, waiting[..1].to_vec());
        // a vehicle not preferred for a task gets it only when no other capable one is online
        let mut hs = vec![
            holder("ugv-1", VehicleKind::Ugv4ws, &[]),
            holder("ugv-2", VehicleKind::Ugv4ws, &["e1", "e2", "e3"]),
        ];
        let not_ugv1 = |_: &TaskId, a: &AgentId| a.as_str() != "ugv-1";
        hand_out(&mut hs, &waiting[..1], need, not_ugv1, one);
        assert_eq!(ids(&hs[1]), ["e1", "e2", "e3", "g1"]);
        hand_out(&mut hs[..1], &waiting[..1], need, not_ugv1, one);
        assert_eq!(ids(&hs[0]), ["g1"]);
    }

    #[test]
    fn work_goes_by_time_and_endurance() {
        // a quadrotor does a pass in 40 s, a UGV in 120 s
        let secs = |_: &TaskId, k: VehicleKind| {
            if k == VehicleKind::Ugv4ws {
                120.0
            } else {
                40.0
            }
        };
        let mut hs = vec![
            holder("ugv-1", VehicleKind::Ugv4ws, &[]),
            holder("quad-1", VehicleKind::Quadrotor, &["e1", "e2"]),
        ];
        hs[1].endurance_s = 170.0;
        let waiting: Vec<TaskId> = ["e3", "e4", "e5", "e6"]
            .iter()
            .map(|t| TaskId::new(*t).unwrap())
            .collect();
        let out = hand_out(&mut hs, &waiting, need, |_, _| true, secs);
        // each to whoever would finish it first: e3 ties at 120 s (the first holder wins), e4
        // and e5 to the quad (120 s, 160 s); e6 would take the quad to 200 s, past its 170 s
        assert_eq!(out, HandOut::default());
        assert_eq!(ids(&hs[0]), ["e3", "e6"]);
        assert_eq!(ids(&hs[1]), ["e1", "e2", "e4", "e5"]);
        assert!(hs[1].load_s(&secs) <= 170.0);
        // nobody has the endurance: the task still goes somewhere, and is reported
        let mut tired = vec![holder("quad-2", VehicleKind::Quadrotor, &[])];
        tired[0].endurance_s = 10.0;
        let out = hand_out(&mut tired, &waiting[..1], need, |_, _| true, secs);
        assert_eq!(
            out.beyond_endurance,
            vec![(waiting[0].clone(), tired[0].agent.clone())]
        );
        assert_eq!(ids(&tired[0]), ["e3"]);
    }

    #[test]
    fn levelling_moves_tails_to_the_short_routes_and_keeps_the_first_and_the_fixed() {
        let mut hs = vec![
            holder(
                "ugv-1",
                VehicleKind::Ugv4ws,
                &["e1", "e2", "e3", "g4", "e5", "e6"],
            ),
            holder("ugv-2", VehicleKind::Ugv4ws, &[]),
            holder("quad-1", VehicleKind::Quadrotor, &[]),
        ];
        let moved = level(&mut hs, need, |t| t.as_str() != "e6", |_, _| true);
        assert_eq!(moved, 4);
        // e6 is fixed, so the tasks before it go; the first stays
        assert_eq!(ids(&hs[0]), ["e1", "e6"]);
        let mut rest: Vec<&str> = ids(&hs[1]).into_iter().chain(ids(&hs[2])).collect();
        rest.sort();
        assert_eq!(rest, ["e2", "e3", "e5", "g4"]);
        assert!(ids(&hs[1]).contains(&"g4"), "g4 is UGV-only");
        let lens: Vec<usize> = hs.iter().map(|h| h.route.len()).collect();
        assert!(lens.iter().max().unwrap() - lens.iter().min().unwrap() <= 1);
        // already level: nothing moves
        assert_eq!(level(&mut hs, need, |_| true, |_, _| true), 0);
        // a UAV-only tail cannot go to a UGV, the task before it can
        let mut hs = vec![
            holder("quad-1", VehicleKind::Quadrotor, &["e1", "a2", "a3"]),
            holder("ugv-1", VehicleKind::Ugv4ws, &[]),
        ];
        assert_eq!(level(&mut hs, need, |_| true, |_, _| true), 0);
        let mut hs = vec![
            holder("quad-1", VehicleKind::Quadrotor, &["e1", "e2", "a3"]),
            holder("ugv-1", VehicleKind::Ugv4ws, &[]),
        ];
        assert_eq!(level(&mut hs, need, |_| true, |_, _| true), 1);
        assert_eq!((ids(&hs[0]), ids(&hs[1])), (vec!["e1", "a3"], vec!["e2"]));
        // nor where it is not allowed to go (a vehicle it was taken from)
        let mut hs = vec![
            holder("ugv-2", VehicleKind::Ugv4ws, &["e1", "e2", "e3"]),
            holder("ugv-1", VehicleKind::Ugv4ws, &[]),
        ];
        let moved = level(
            &mut hs,
            need,
            |_| true,
            |t, a| !(t.as_str() == "e3" && a.as_str() == "ugv-1"),
        );
        assert_eq!(
            (moved, ids(&hs[0]), ids(&hs[1])),
            (1, vec!["e1", "e3"], vec!["e2"])
        );
    }
}

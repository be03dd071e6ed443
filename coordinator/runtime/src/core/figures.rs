//! The in-field phase's figures: pass counts, every vehicle's closed-loop figures by
//! `ID.figure`, and the `faults.*` figures of what went wrong and how the mission coped.

use std::collections::BTreeMap;

use super::Coordinator;

impl Coordinator {
    /// The in-field phase's figures: task counts and every vehicle's closed-loop figures.
    pub(super) fn in_field_figures(&self) -> BTreeMap<String, f64> {
        let mut f = BTreeMap::new();
        let (mut done, mut failed) = (0.0, 0.0);
        for id in &self.field_tasks {
            match self.ledger.entry(id).map(|e| e.state) {
                Some(vigna_wire::messages::TaskState::Done) => done += 1.0,
                Some(vigna_wire::messages::TaskState::Failed) => failed += 1.0,
                _ => {}
            }
        }
        f.insert("passes".into(), self.field_tasks.len() as f64);
        f.insert("passes_done".into(), done);
        f.insert("passes_failed".into(), failed);
        f.insert("reassigned".into(), self.reassigned as f64);
        f.extend(self.fault_figures());
        for (agent, figs) in &self.vehicle_figures {
            if self.survey.as_ref().is_some_and(|s| &s.agent == agent) {
                continue;
            }
            for (k, v) in figs {
                f.insert(format!("{agent}.{k}"), *v);
            }
            // and sortie by sortie, as `ID.sortie-N.figure`
            let sorties = self
                .sortie_figures
                .get(agent)
                .map_or(&[][..], Vec::as_slice);
            f.insert(format!("{agent}.sorties"), sorties.len() as f64);
            for (n, figs) in sorties.iter().enumerate() {
                for (k, v) in figs {
                    f.insert(format!("{agent}.sortie-{}.{k}", n + 1), *v);
                }
            }
        }
        f
    }

    /// The `faults.*` figures: what went wrong and how the mission coped. (An empty sum is -0.0;
    /// the JSON writer, `vigna_wire::json`, prints it as 0.)
    pub(super) fn fault_figures(&self) -> BTreeMap<String, f64> {
        let l = &self.faults.lost;
        let silent_max = l.iter().map(|x| x.2).max().unwrap_or(0) as f64;
        [
            ("faults.vehicles_lost", l.len() as f64),
            (
                "faults.tasks_reassigned",
                l.iter().map(|x| f64::from(x.3)).sum::<f64>(),
            ),
            ("faults.silent_before_detection_ms_max", silent_max),
            ("faults.vehicles_rejoined", f64::from(self.faults.rejoined)),
            (
                "faults.coordinator_restarts",
                f64::from(self.faults.coordinator_restarts),
            ),
            (
                "faults.events_duplicate",
                self.faults.events_duplicate as f64,
            ),
            (
                "faults.events_stale_incarnation",
                self.faults.events_stale as f64,
            ),
            ("faults.events_gap_skipped", self.inbox.skipped as f64),
            ("faults.reports_refused", self.faults.reports_refused as f64),
            (
                "faults.failed_offered_again",
                f64::from(self.faults.failed_offered_again),
            ),
            ("faults.tasks_resumed", self.ledger.resumed().len() as f64),
            (
                "faults.resumed_skipped_m",
                self.ledger
                    .resumed()
                    .iter()
                    .map(|r| r.skipped_m)
                    .sum::<f64>(),
            ),
            ("faults.garbage_dropped", {
                let d = &self.book.dropped;
                (d.status + d.events + d.other) as f64
            }),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

//! The mission's record: the phases in order, each pending, running, done, failed or not run
//! (with the reason), the map version and the task counts, as the mission status shows them.
//! The decisions that move it are the core's (`crate::core`). Pure: time comes in as `now_ms`.

use vigna_domain::FleetId;
use vigna_wire::messages::{MissionStatus, Phase, PhaseReport, PhaseState, TaskCounts};

/// Why the map-build phase is skipped when the fleet file says so.
pub const MAP_BUILD_SKIPPED: &str = "skipped: map_density_per_m2 = 0 in the fleet file; agents hold the prior map (boundary and terrain only)";

#[derive(Debug, Clone)]
pub struct Mission {
    status: MissionStatus,
    /// Bumped on every change, so the runtime knows when to publish.
    revision: u64,
}

impl Mission {
    pub fn new(fleet: FleetId, scenario: &str) -> Self {
        let phases = Phase::ALL
            .iter()
            .map(|&phase| PhaseReport {
                phase,
                state: PhaseState::Pending,
                progress: 0.0,
                figures: Default::default(),
                notes: Default::default(),
            })
            .collect();
        Self {
            status: MissionStatus {
                fleet,
                scenario: scenario.to_owned(),
                phase: None,
                phases,
                finished: false,
                map_version: None,
                map_hash: None,
                tasks: TaskCounts::default(),
                survey_plan: vec![],
                started_ms: None,
                finished_ms: None,
            },
            revision: 0,
        }
    }

    /// The mission as a journal left it. A map build under way is run again (its cloud is
    /// rebuilt, the result would be the same); any other running phase carries on.
    pub fn resume(mut status: MissionStatus) -> Self {
        for r in &mut status.phases {
            if r.phase == Phase::MapBuild && r.state == PhaseState::Running {
                r.state = PhaseState::Pending;
                r.progress = 0.0;
                if status.phase == Some(Phase::MapBuild) {
                    status.phase = None;
                }
            }
        }
        Self {
            status,
            revision: 1,
        }
    }

    pub fn status(&self) -> &MissionStatus {
        &self.status
    }

    pub fn revision(&self) -> u64 {
        self.revision
    }

    pub fn started(&self) -> bool {
        self.status.started_ms.is_some()
    }

    pub fn set_map(&mut self, version: u64, hash: String) {
        self.status.map_version = Some(version);
        self.status.map_hash = Some(hash);
        self.revision += 1;
    }

    /// The task counts, from the ledger.
    pub fn set_tasks(&mut self, counts: vigna_wire::messages::TaskCounts) {
        if self.status.tasks != counts {
            self.status.tasks = counts;
            self.revision += 1;
        }
    }

    /// The planned survey grid, for the map views.
    pub fn set_survey_plan(&mut self, grid: Vec<[f64; 3]>) {
        self.status.survey_plan = grid;
        self.revision += 1;
    }

    /// Progress of a running phase (published when it moved by a percent or more).
    pub fn set_progress(&mut self, phase: Phase, progress: f32) {
        let r = self.report(phase);
        let p = progress.clamp(0.0, 1.0);
        if (p - r.progress).abs() >= 0.01 || (p == 1.0 && r.progress != 1.0) {
            r.progress = p;
            self.revision += 1;
        }
    }

    pub fn phase_state(&self, phase: Phase) -> &PhaseState {
        let i = Phase::ALL.iter().position(|&p| p == phase).unwrap_or(0);
        &self.status.phases[i].state
    }

    pub fn start(&mut self, now_ms: u64) {
        if self.status.started_ms.is_none() {
            self.status.started_ms = Some(now_ms);
            self.revision += 1;
        }
    }

    fn report(&mut self, phase: Phase) -> &mut PhaseReport {
        let i = Phase::ALL.iter().position(|&p| p == phase).unwrap_or(0);
        &mut self.status.phases[i]
    }

    /// Moves a phase on. Entering `Running` makes it the current phase.
    pub fn set_phase(&mut self, phase: Phase, state: PhaseState, progress: f32) {
        let running = state == PhaseState::Running;
        let r = self.report(phase);
        r.state = state;
        r.progress = progress.clamp(0.0, 1.0);
        if running {
            self.status.phase = Some(phase);
        } else if self.status.phase == Some(phase) {
            self.status.phase = None;
        }
        self.revision += 1;
    }

    /// Attaches result figures to a phase.
    pub fn set_figures(&mut self, phase: Phase, figures: std::collections::BTreeMap<String, f64>) {
        self.report(phase).figures = figures;
        self.revision += 1;
    }

    /// A phase's notes.
    pub fn notes(&mut self, phase: Phase) -> &std::collections::BTreeMap<String, String> {
        &self.report(phase).notes
    }

    /// Sets a phase's notes (what it worked from, in words).
    pub fn set_notes(&mut self, phase: Phase, notes: std::collections::BTreeMap<String, String>) {
        self.report(phase).notes = notes;
        self.revision += 1;
    }

    /// The first phase still pending, in order.
    pub fn next_pending(&self) -> Option<Phase> {
        self.status
            .phases
            .iter()
            .find(|r| r.state == PhaseState::Pending)
            .map(|r| r.phase)
    }

    /// Marks the mission finished once no phase is pending or running.
    pub fn finish_if_concluded(&mut self, now_ms: u64) -> bool {
        let open = self
            .status
            .phases
            .iter()
            .any(|r| matches!(r.state, PhaseState::Pending | PhaseState::Running));
        if !open && !self.status.finished {
            self.status.finished = true;
            self.status.finished_ms = Some(now_ms);
            self.status.phase = None;
            self.revision += 1;
        }
        self.status.finished
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_run_in_order_and_the_mission_ends() {
        let mut m = Mission::new(FleetId::new("demo").unwrap(), "barolo");
        assert!(!m.finish_if_concluded(0));
        m.start(5);
        assert_eq!(m.next_pending(), Some(Phase::Survey));
        m.set_phase(Phase::Survey, PhaseState::Running, 0.2);
        assert_eq!(m.status().phase, Some(Phase::Survey));
        m.set_phase(Phase::Survey, PhaseState::Done, 1.0);
        assert_eq!(m.status().phase, None);
        for p in [Phase::MapBuild, Phase::Allocation, Phase::InField] {
            assert_eq!(m.next_pending(), Some(p));
            m.set_phase(p, PhaseState::NotRun(MAP_BUILD_SKIPPED.into()), 0.0);
        }
        let rev = m.revision();
        assert!(m.finish_if_concluded(9));
        assert!(m.revision() > rev);
        assert_eq!(m.status().finished_ms, Some(9));
    }
}

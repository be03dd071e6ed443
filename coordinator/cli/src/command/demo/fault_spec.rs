//! `vigna demo --fault SPEC`: the fault suite's faults on a schedule, parsed. Pure: the
//! injection itself is in [`super::faults`].
//!
//! ```text
//! SPEC   := ACTION "@" PHASE ["+" SECONDS "s"] ["," "for=" SECONDS "s"]
//! ACTION := "kill:" TARGET | "stop:" ID | "cut-link" | "garbage:" ID
//! TARGET := ID | "coordinator"
//! PHASE  := "start" | "survey" | "map-build" | "allocation" | "in-field"
//! ```
//! `kill:ID` sends SIGKILL to agent ID; `kill:coordinator` kills the coordinator and starts it
//! again on its ledger `for` seconds later (3 s by default); `stop:ID` freezes the agent with
//! SIGSTOP and thaws it with SIGCONT `for` seconds later (8 s by default, past its lease);
//! `cut-link` cuts the agents' link to the coordinator for `for` seconds (10 s by default);
//! `garbage:ID` puts malformed payloads and replays on ID's status and events keys. The time is
//! counted from when the demo first sees the phase running (`start`: the demo's start).

use std::fmt;
use std::str::FromStr;

use vigna_domain::AgentId;
use vigna_wire::messages::Phase;

/// What a fault does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FaultAction {
    /// SIGKILL to an agent.
    KillAgent(AgentId),
    /// SIGKILL to the coordinator, started again on its ledger after the duration.
    KillCoordinator,
    /// SIGSTOP to an agent, SIGCONT after the duration.
    Freeze(AgentId),
    /// The agents' link to the coordinator cut for the duration.
    CutLink,
    /// Malformed payloads, replayed and forged events on an agent's keys.
    Garbage(AgentId),
}

/// When a fault is injected: a phase (or the demo's start) and an offset into it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultTime {
    /// `None`: from the demo's start.
    pub phase: Option<Phase>,
    pub offset_s: f64,
}

/// One `--fault` of the command line.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    pub action: FaultAction,
    pub at: FaultTime,
    /// How long the fault lasts (freeze, cut, coordinator down), s; `None` for the instantaneous
    /// ones (an agent killed, garbage).
    pub duration_s: Option<f64>,
    /// The text it was given as, for the report and the progress line.
    pub text: String,
}

/// The longest offset or duration accepted, s (a demo runs for minutes, not hours).
pub const MAX_FAULT_SECONDS: f64 = 3600.0;

fn seconds(what: &str, s: &str) -> Result<f64, String> {
    let v = s
        .strip_suffix('s')
        .ok_or_else(|| format!("{what} {s:?} needs a unit: seconds, e.g. 10s"))?;
    let v: f64 = v
        .parse()
        .map_err(|_| format!("{what} {s:?} is not a number of seconds"))?;
    if v.is_finite() && (0.0..=MAX_FAULT_SECONDS).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{what} {s:?} must be within 0..{MAX_FAULT_SECONDS}s"
        ))
    }
}

fn phase(s: &str) -> Result<Option<Phase>, String> {
    if s == "start" {
        return Ok(None);
    }
    Phase::ALL
        .into_iter()
        .find(|p| p.as_str() == s)
        .map(Some)
        .ok_or_else(|| {
            format!("unknown phase {s:?}: start, survey, map-build, allocation or in-field")
        })
}

fn needs_target<'a>(verb: &str, target: Option<&'a str>) -> Result<&'a str, String> {
    target
        .filter(|t| !t.is_empty())
        .ok_or_else(|| format!("{verb} needs a target: {verb}:ID"))
}

fn agent(s: &str) -> Result<AgentId, String> {
    AgentId::new(s).map_err(|e| format!("agent id {s:?}: {e}"))
}

impl FromStr for FaultSpec {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let (head, duration) = match text.split_once(',') {
            None => (text, None),
            Some((head, rest)) => {
                let d = rest
                    .strip_prefix("for=")
                    .ok_or_else(|| format!("after the time comes `,for=SECONDS`, got {rest:?}"))?;
                (head, Some(seconds("for=", d)?))
            }
        };
        let (action, when) = head
            .split_once('@')
            .ok_or_else(|| "needs @PHASE, e.g. kill:ugv-1@in-field+10s".to_string())?;
        let (phase_name, offset) = match when.split_once('+') {
            None => (when, 0.0),
            Some((p, o)) => (p, seconds("the offset", o)?),
        };
        let at = FaultTime {
            phase: phase(phase_name)?,
            offset_s: offset,
        };
        let (verb, target) = match action.split_once(':') {
            None => (action, None),
            Some((v, t)) => (v, Some(t)),
        };
        let action = match verb {
            "kill" => match needs_target(verb, target)? {
                "coordinator" => FaultAction::KillCoordinator,
                id => FaultAction::KillAgent(agent(id)?),
            },
            "stop" => FaultAction::Freeze(agent(needs_target(verb, target)?)?),
            "garbage" => FaultAction::Garbage(agent(needs_target(verb, target)?)?),
            "cut-link" if target.is_none() => FaultAction::CutLink,
            "cut-link" => return Err("cut-link takes no target: it cuts every agent's link".into()),
            other => {
                return Err(format!(
                    "unknown fault {other:?}: kill:ID, kill:coordinator, stop:ID, cut-link or garbage:ID"
                ));
            }
        };
        let duration_s = match (&action, duration) {
            (FaultAction::KillAgent(_) | FaultAction::Garbage(_), Some(_)) => {
                return Err(format!("{verb} is instantaneous: it takes no for="));
            }
            (FaultAction::KillAgent(_) | FaultAction::Garbage(_), None) => None,
            (FaultAction::KillCoordinator, d) => Some(d.unwrap_or(3.0)),
            (FaultAction::Freeze(_), d) => Some(d.unwrap_or(8.0)),
            (FaultAction::CutLink, d) => Some(d.unwrap_or(10.0)),
        };
        Ok(FaultSpec {
            action,
            at,
            duration_s,
            text: text.to_owned(),
        })
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn id(s: &str) -> AgentId {
        AgentId::new(s).unwrap()
    }

    #[test]
    fn the_suite_s_scenarios_parse() {
        let f: FaultSpec = "kill:ugv-1@in-field+10s".parse().unwrap();
        assert_eq!(f.action, FaultAction::KillAgent(id("ugv-1")));
        assert_eq!(f.at.phase, Some(Phase::InField));
        assert_eq!(f.at.offset_s, 10.0);
        assert_eq!(f.duration_s, None);
        let f: FaultSpec = "stop:quad-1@in-field+5s,for=8s".parse().unwrap();
        assert_eq!(f.action, FaultAction::Freeze(id("quad-1")));
        assert_eq!(f.duration_s, Some(8.0));
        let f: FaultSpec = "cut-link@in-field+20s,for=10s".parse().unwrap();
        assert_eq!((f.action, f.duration_s), (FaultAction::CutLink, Some(10.0)));
        let f: FaultSpec = "kill:coordinator@in-field+15s".parse().unwrap();
        assert_eq!(f.action, FaultAction::KillCoordinator);
        assert_eq!(f.duration_s, Some(3.0));
        let f: FaultSpec = "garbage:ugv-2@in-field+5s".parse().unwrap();
        assert_eq!(f.action, FaultAction::Garbage(id("ugv-2")));
        let f: FaultSpec = "stop:uav-1@survey".parse().unwrap();
        assert_eq!((f.at.phase, f.at.offset_s), (Some(Phase::Survey), 0.0));
        let f: FaultSpec = "kill:ugv-1@start+0.5s".parse().unwrap();
        assert_eq!(f.at.phase, None);
        assert_eq!(f.to_string(), "kill:ugv-1@start+0.5s");
    }

    #[test]
    fn mistakes_say_what_is_wrong() {
        let err = |s: &str| s.parse::<FaultSpec>().unwrap_err();
        assert!(err("kill:ugv-1").contains("@PHASE"));
        assert!(err("kill:ugv-1@harvest").contains("unknown phase"));
        assert!(err("kill:ugv-1@in-field+10").contains("unit"));
        assert!(err("kill:ugv-1@in-field+-1s").contains("within"));
        assert!(err("kill:ugv-1@in-field+10s,for=3s").contains("instantaneous"));
        assert!(err("kill:@in-field").contains("needs a target"));
        assert!(err("kill:UGV@in-field").contains("agent id"));
        assert!(err("explode:ugv-1@in-field").contains("unknown fault"));
        assert!(err("cut-link:ugv-1@in-field").contains("no target"));
        assert!(err("stop:ugv-1@in-field,until=3s").contains("for="));
        assert!(err("stop:ugv-1@in-field,for=xs").contains("not a number"));
    }

    proptest! {
        /// Whatever the text, parsing answers (a spec or an error) and never panics.
        #[test]
        fn any_text_parses_or_is_refused(s in ".{0,40}") {
            let _ = s.parse::<FaultSpec>();
        }
    }
}

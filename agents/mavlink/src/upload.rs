//! The MAVLink mission upload protocol, ground side, as a pure state machine: messages in, time
//! in, messages out. No socket and no clock: [`crate::link`] drives it over a connection.
//!
//! The exchange (mavlink.io, "Mission Protocol", upload): we send MISSION_COUNT; the vehicle
//! asks for each item with MISSION_REQUEST_INT (or the older MISSION_REQUEST) and we answer
//! with MISSION_ITEM_INT; after the last item the vehicle sends MISSION_ACK, whose result says
//! whether it took the mission. Timeouts: when the vehicle stays silent for
//! [`UploadConfig::timeout_ms`] after our last message, we send that message again (the COUNT
//! or the last item), at most [`UploadConfig::retries`] times, then the upload has failed. A
//! repeated request (the vehicle missed our item) is answered again; a request outside the
//! mission is ignored and counted. A MISSION_ACK other than ACCEPTED ends the upload as refused
//! with its result, at any point.

use mavlink::dialects::ardupilotmega::{
    MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MavMessage, MavMissionResult,
};
use thiserror::Error;

/// Protocol timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UploadConfig {
    /// Silence after our last message before it is sent again (ms). MAVLink's guidance for
    /// the mission protocol is 1500 ms.
    pub timeout_ms: u64,
    /// How often a message is sent again before the upload fails.
    pub retries: u32,
}

impl Default for UploadConfig {
    fn default() -> Self {
        Self {
            timeout_ms: 1500,
            retries: 5,
        }
    }
}

/// How an upload ended badly.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UploadError {
    #[error("the vehicle refused the mission: {0:?}")]
    Refused(MavMissionResult),
    #[error(
        "no answer from the vehicle after {retries} resends of {waiting_for} ({timeout_ms} ms each)"
    )]
    TimedOut {
        waiting_for: String,
        retries: u32,
        timeout_ms: u64,
    },
    #[error("the vehicle accepted the mission after asking for {asked} of its {count} items")]
    AcceptedEarly { asked: usize, count: usize },
}

/// What a finished upload did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UploadReport {
    /// Items in the mission.
    pub items: usize,
    /// Item messages sent (more than `items` when some were asked for again).
    pub items_sent: usize,
    /// Messages sent again after a timeout.
    pub resends: u32,
    /// Requests for items outside the mission, ignored.
    pub bad_requests: u32,
    /// From the first COUNT to the ACK (ms).
    pub duration_ms: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    NotStarted,
    /// Waiting for a request (or the ACK) after the message `last` (`None`: the COUNT).
    Waiting {
        last: Option<u16>,
    },
    Done,
}

/// One mission upload to one vehicle.
#[derive(Debug, Clone)]
pub struct MissionUpload {
    items: Vec<MISSION_ITEM_INT_DATA>,
    target: (u8, u8),
    cfg: UploadConfig,
    state: State,
    deadline_ms: u64,
    retries_left: u32,
    asked: Vec<bool>,
    report: UploadReport,
    started_ms: u64,
    outcome: Option<Result<UploadReport, UploadError>>,
}

impl MissionUpload {
    /// An upload of `items` (numbered 0.., see [`crate::items::to_item_ints`]) to `target`
    /// (system, component).
    pub fn new(items: Vec<MISSION_ITEM_INT_DATA>, target: (u8, u8), cfg: UploadConfig) -> Self {
        let n = items.len();
        Self {
            items,
            target,
            cfg,
            state: State::NotStarted,
            deadline_ms: 0,
            retries_left: cfg.retries,
            asked: vec![false; n],
            report: UploadReport {
                items: n,
                ..UploadReport::default()
            },
            started_ms: 0,
            outcome: None,
        }
    }

    /// The items being uploaded.
    pub fn items(&self) -> &[MISSION_ITEM_INT_DATA] {
        &self.items
    }

    /// The end of the upload, once there is one.
    pub fn outcome(&self) -> Option<&Result<UploadReport, UploadError>> {
        self.outcome.as_ref()
    }

    /// When [`MissionUpload::on_tick`] next has something to do (ms), while running.
    pub fn deadline_ms(&self) -> Option<u64> {
        matches!(self.state, State::Waiting { .. }).then_some(self.deadline_ms)
    }

    fn count_msg(&self) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: self.items.len() as u16,
            target_system: self.target.0,
            target_component: self.target.1,
        })
    }

    /// Sends the MISSION_COUNT.
    pub fn start(&mut self, now_ms: u64) -> Vec<MavMessage> {
        if self.state != State::NotStarted {
            return Vec::new();
        }
        self.started_ms = now_ms;
        self.state = State::Waiting { last: None };
        self.deadline_ms = now_ms + self.cfg.timeout_ms;
        vec![self.count_msg()]
    }

    fn finish(&mut self, r: Result<(), UploadError>, now_ms: u64) {
        self.state = State::Done;
        self.report.duration_ms = now_ms.saturating_sub(self.started_ms);
        self.outcome = Some(r.map(|()| self.report));
    }

    fn item(&mut self, seq: u16) -> MavMessage {
        self.report.items_sent += 1;
        MavMessage::MISSION_ITEM_INT(self.items[usize::from(seq)].clone())
    }

    /// A message from the target vehicle (the caller filters by sender).
    pub fn on_message(&mut self, msg: &MavMessage, now_ms: u64) -> Vec<MavMessage> {
        if !matches!(self.state, State::Waiting { .. }) {
            return Vec::new();
        }
        let seq = match msg {
            MavMessage::MISSION_REQUEST_INT(r) => r.seq,
            // deprecated, still sent by older autopilots: answered as MISSION_REQUEST_INT, as
            // the message's own note asks
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(r) => r.seq,
            MavMessage::MISSION_ACK(a) => {
                let r = if a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED {
                    Err(UploadError::Refused(a.mavtype))
                } else if self.asked.iter().any(|&x| !x) {
                    Err(UploadError::AcceptedEarly {
                        asked: self.asked.iter().filter(|&&x| x).count(),
                        count: self.items.len(),
                    })
                } else {
                    Ok(())
                };
                self.finish(r, now_ms);
                return Vec::new();
            }
            _ => return Vec::new(),
        };
        if usize::from(seq) >= self.items.len() {
            self.report.bad_requests += 1;
            return Vec::new();
        }
        self.asked[usize::from(seq)] = true;
        self.state = State::Waiting { last: Some(seq) };
        self.deadline_ms = now_ms + self.cfg.timeout_ms;
        self.retries_left = self.cfg.retries;
        vec![self.item(seq)]
    }

    /// Time passes: past the deadline the last message goes again, or the upload fails.
    pub fn on_tick(&mut self, now_ms: u64) -> Vec<MavMessage> {
        let State::Waiting { last } = self.state else {
            return Vec::new();
        };
        if now_ms < self.deadline_ms {
            return Vec::new();
        }
        if self.retries_left == 0 {
            let waiting_for = match last {
                None => "MISSION_COUNT".to_string(),
                Some(s) => format!("MISSION_ITEM_INT {s}"),
            };
            let e = UploadError::TimedOut {
                waiting_for,
                retries: self.cfg.retries,
                timeout_ms: self.cfg.timeout_ms,
            };
            self.finish(Err(e), now_ms);
            return Vec::new();
        }
        self.retries_left -= 1;
        self.report.resends += 1;
        self.deadline_ms = now_ms + self.cfg.timeout_ms;
        match last {
            None => vec![self.count_msg()],
            Some(s) => vec![self.item(s)],
        }
    }
}

#[cfg(test)]
#[allow(deprecated)] // MISSION_REQUEST, which older autopilots still send
mod tests {
    use super::*;
    use crate::items::to_item_ints;
    use mavlink::dialects::ardupilotmega::{
        MISSION_ACK_DATA, MISSION_REQUEST_DATA, MISSION_REQUEST_INT_DATA,
    };
    use vigna_survey::mission::MissionItem;

    fn upload(n: usize) -> MissionUpload {
        let items: Vec<MissionItem> = (0..n)
            .map(|k| MissionItem::new(3, 16, [0.0; 4], 44.6 + k as f64 * 1e-4, 7.9, 30.0))
            .collect();
        MissionUpload::new(
            to_item_ints(&items, (1, 1)).expect("items"),
            (1, 1),
            UploadConfig::default(),
        )
    }
    fn req(seq: u16) -> MavMessage {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 255,
            target_component: 0,
        })
    }
    fn ack(r: MavMissionResult) -> MavMessage {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 255,
            target_component: 0,
            mavtype: r,
        })
    }
    fn sent_seq(m: &[MavMessage]) -> Vec<u16> {
        m.iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_ITEM_INT(i) => Some(i.seq),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_vehicle_that_asks_for_every_item_and_accepts_ends_it_accepted() {
        let mut u = upload(3);
        let out = u.start(0);
        assert!(matches!(&out[..], [MavMessage::MISSION_COUNT(c)] if c.count == 3));
        for s in 0..3 {
            assert_eq!(sent_seq(&u.on_message(&req(s), 10 * u64::from(s))), vec![s]);
        }
        assert!(u.outcome().is_none());
        u.on_message(&ack(MavMissionResult::MAV_MISSION_ACCEPTED), 40);
        let r = u.outcome().expect("done").clone().expect("accepted");
        assert_eq!(
            (r.items, r.items_sent, r.resends, r.duration_ms),
            (3, 3, 0, 40)
        );
        assert_eq!(u.deadline_ms(), None);
    }

    #[test]
    fn silence_resends_the_last_message_then_fails() {
        let mut u = upload(2);
        u.start(0);
        // no request: the COUNT goes again at each timeout
        assert!(u.on_tick(1499).is_empty());
        assert!(matches!(
            &u.on_tick(1500)[..],
            [MavMessage::MISSION_COUNT(_)]
        ));
        assert_eq!(sent_seq(&u.on_message(&req(0), 2000)), vec![0]);
        // the vehicle goes quiet after item 0: item 0 is resent, five times, then it fails
        let mut t = 2000;
        for _ in 0..5 {
            t += 1500;
            assert_eq!(sent_seq(&u.on_tick(t)), vec![0]);
        }
        t += 1500;
        assert!(u.on_tick(t).is_empty());
        let e = u.outcome().expect("done").clone().expect_err("failed");
        assert_eq!(
            e,
            UploadError::TimedOut {
                waiting_for: "MISSION_ITEM_INT 0".into(),
                retries: 5,
                timeout_ms: 1500
            }
        );
    }

    #[test]
    fn a_repeated_request_is_answered_again_and_a_bad_one_ignored() {
        let mut u = upload(2);
        u.start(0);
        assert_eq!(sent_seq(&u.on_message(&req(0), 1)), vec![0]);
        assert_eq!(sent_seq(&u.on_message(&req(0), 2)), vec![0]);
        assert!(u.on_message(&req(7), 3).is_empty());
        // the legacy request is answered with the INT item too
        let legacy = MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
            seq: 1,
            target_system: 255,
            target_component: 0,
        });
        assert_eq!(sent_seq(&u.on_message(&legacy, 4)), vec![1]);
        u.on_message(&ack(MavMissionResult::MAV_MISSION_ACCEPTED), 5);
        let r = u.outcome().expect("done").clone().expect("accepted");
        assert_eq!((r.items_sent, r.bad_requests), (3, 1));
    }

    #[test]
    fn a_refusal_or_an_early_acceptance_is_an_error_with_its_reason() {
        let mut u = upload(3);
        u.start(0);
        u.on_message(&req(0), 1);
        u.on_message(&ack(MavMissionResult::MAV_MISSION_NO_SPACE), 2);
        assert_eq!(
            u.outcome().expect("done").clone(),
            Err(UploadError::Refused(MavMissionResult::MAV_MISSION_NO_SPACE))
        );
        // nothing more happens once it has ended
        assert!(u.on_message(&req(1), 3).is_empty());
        assert!(u.on_tick(10_000).is_empty());
        let mut u = upload(3);
        u.start(0);
        u.on_message(&req(0), 1);
        u.on_message(&ack(MavMissionResult::MAV_MISSION_ACCEPTED), 2);
        assert_eq!(
            u.outcome().expect("done").clone(),
            Err(UploadError::AcceptedEarly { asked: 1, count: 3 })
        );
    }
}

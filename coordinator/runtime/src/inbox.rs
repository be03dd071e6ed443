//! Exactly-once, in-order delivery of the agents' events. Each agent numbers its events 1, 2, ...
//! per incarnation and keeps re-sending those not yet acknowledged; the inbox applies each once,
//! in sequence order, holding early arrivals until the gap before them is filled. Pure: time
//! comes in as `now_ms`.

use std::collections::BTreeMap;

use vigna_domain::AgentId;
use vigna_wire::messages::AgentEvent;

/// How long an event waits for the gap before it to fill before the gap is given up. Agents
/// re-send every second, so a real gap fills well within this; a gap that does not is events an
/// agent no longer holds (acknowledged to a coordinator whose ledger was set aside).
pub const GAP_WAIT_MS: u64 = 5000;

/// How many early events are held per agent.
pub const MAX_HELD: usize = 4096;

/// What became of an event handed to [`Inbox::admit`].
#[derive(Debug, Clone, PartialEq)]
pub enum Admission {
    /// These events (the one admitted, and any held ones it unblocked) are to be applied now, in
    /// this order.
    Apply(Vec<AgentEvent>),
    /// Already applied (a re-send): nothing to do but acknowledge again.
    Duplicate,
    /// Early: held until the events before it arrive.
    Held,
    /// From an older incarnation of the agent than one already heard: dropped.
    StaleIncarnation,
}

#[derive(Debug, Clone, Default)]
struct Stream {
    incarnation: u64,
    applied: u64,
    held: BTreeMap<u64, (AgentEvent, u64)>,
}

#[derive(Debug, Clone, Default)]
pub struct Inbox {
    streams: BTreeMap<AgentId, Stream>,
    /// Events given up on because a gap never filled.
    pub skipped: u64,
}

impl Inbox {
    pub fn new() -> Self {
        Self::default()
    }

    /// Marks `agent`'s events of `incarnation` up to `seq` as applied (from the journal).
    pub fn restore(&mut self, agent: &AgentId, incarnation: u64, seq: u64) {
        let s = self.streams.entry(agent.clone()).or_default();
        if (incarnation, seq) > (s.incarnation, s.applied) {
            *s = Stream {
                incarnation,
                applied: seq,
                held: BTreeMap::new(),
            };
        }
    }

    /// The acknowledgement to give `agent`: its incarnation and the last seq applied.
    pub fn acked(&self, agent: &AgentId) -> Option<(u64, u64)> {
        self.streams.get(agent).map(|s| (s.incarnation, s.applied))
    }

    /// Takes one event (already checked to come from `event.agent`'s key).
    pub fn admit(&mut self, event: AgentEvent, now_ms: u64) -> Admission {
        let s = self.streams.entry(event.agent.clone()).or_default();
        if event.incarnation < s.incarnation {
            return Admission::StaleIncarnation;
        }
        if event.incarnation > s.incarnation {
            // a new process of this agent numbers from 1 again
            *s = Stream {
                incarnation: event.incarnation,
                applied: 0,
                held: BTreeMap::new(),
            };
        }
        if event.seq <= s.applied {
            return Admission::Duplicate;
        }
        if event.seq > s.applied + 1 {
            if s.held.len() < MAX_HELD || s.held.contains_key(&event.seq) {
                s.held.entry(event.seq).or_insert((event, now_ms));
            }
            return Admission::Held;
        }
        s.applied = event.seq;
        let mut ready = vec![event];
        ready.extend(Self::drain(s));
        Admission::Apply(ready)
    }

    /// Gives up the gaps that held events have waited on for longer than [`GAP_WAIT_MS`]: the
    /// held events after them are applied. Returns them, per agent, in order.
    pub fn expire(&mut self, now_ms: u64) -> Vec<AgentEvent> {
        let mut out = Vec::new();
        for s in self.streams.values_mut() {
            let Some((&first, &(_, since))) = s.held.iter().next() else {
                continue;
            };
            if now_ms.saturating_sub(since) < GAP_WAIT_MS {
                continue;
            }
            self.skipped += first - s.applied - 1;
            s.applied = first - 1;
            out.extend(Self::drain(s));
        }
        out
    }

    /// The held events that now follow on from the last applied one.
    fn drain(s: &mut Stream) -> Vec<AgentEvent> {
        let mut out = Vec::new();
        while let Some((ev, _)) = s.held.remove(&(s.applied + 1)) {
            s.applied = ev.seq;
            out.push(ev);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vigna_domain::TaskId;
    use vigna_wire::messages::EventBody;

    fn ev(incarnation: u64, seq: u64) -> AgentEvent {
        AgentEvent {
            agent: AgentId::new("ugv-1").unwrap(),
            incarnation,
            seq,
            sim_time_s: 0.0,
            body: EventBody::TaskAccepted {
                task: TaskId::new("pass-1").unwrap(),
                epoch: 1,
            },
        }
    }

    fn seqs(a: Admission) -> Vec<u64> {
        match a {
            Admission::Apply(v) => v.iter().map(|e| e.seq).collect(),
            other => panic!("expected events to apply, got {other:?}"),
        }
    }

    #[test]
    fn in_order_once_whatever_the_arrival_order() {
        let mut inbox = Inbox::new();
        assert_eq!(seqs(inbox.admit(ev(5, 1), 0)), vec![1]);
        assert_eq!(inbox.admit(ev(5, 3), 0), Admission::Held);
        assert_eq!(inbox.admit(ev(5, 4), 0), Admission::Held);
        assert_eq!(inbox.admit(ev(5, 1), 0), Admission::Duplicate);
        assert_eq!(seqs(inbox.admit(ev(5, 2), 0)), vec![2, 3, 4]);
        assert_eq!(inbox.admit(ev(5, 3), 0), Admission::Duplicate);
        assert_eq!(inbox.acked(&ev(5, 1).agent), Some((5, 4)));
        // a new incarnation starts again from 1; the old one is stale from then on
        assert_eq!(seqs(inbox.admit(ev(6, 1), 0)), vec![1]);
        assert_eq!(inbox.admit(ev(5, 5), 0), Admission::StaleIncarnation);
    }

    #[test]
    fn a_gap_that_never_fills_is_given_up_after_the_wait() {
        let mut inbox = Inbox::new();
        inbox.restore(&ev(5, 1).agent, 5, 10);
        assert_eq!(inbox.admit(ev(5, 10), 0), Admission::Duplicate);
        assert_eq!(inbox.admit(ev(5, 13), 100), Admission::Held);
        assert_eq!(inbox.admit(ev(5, 14), 200), Admission::Held);
        assert!(inbox.expire(100 + GAP_WAIT_MS - 1).is_empty());
        let late: Vec<u64> = inbox
            .expire(100 + GAP_WAIT_MS)
            .iter()
            .map(|e| e.seq)
            .collect();
        assert_eq!(late, vec![13, 14]);
        assert_eq!(inbox.skipped, 2);
        assert_eq!(inbox.acked(&ev(5, 1).agent), Some((5, 14)));
    }
}

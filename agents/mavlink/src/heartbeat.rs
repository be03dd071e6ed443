//! Heartbeat supervision, pure: a vehicle whose HEARTBEAT has not come for longer than the
//! timeout is lost (MAVLink's guidance: a system is lost after several missed 1 Hz heartbeats;
//! the default is 3 s). Time comes in as an argument.

/// Presence of one vehicle by its heartbeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HeartbeatWatch {
    timeout_ms: u64,
    last_ms: Option<u64>,
    lost: bool,
    losses: u32,
}

/// A change of presence worth reporting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// The first heartbeat, or the first after a loss.
    Seen,
    /// No heartbeat for longer than the timeout; `silent_ms` since the last one.
    Lost { silent_ms: u64 },
}

impl HeartbeatWatch {
    /// A watch that declares the vehicle lost after `timeout_ms` of silence.
    pub fn new(timeout_ms: u64) -> Self {
        Self {
            timeout_ms,
            last_ms: None,
            lost: true,
            losses: 0,
        }
    }

    /// A heartbeat arrived at `now_ms`.
    pub fn on_heartbeat(&mut self, now_ms: u64) -> Option<Presence> {
        self.last_ms = Some(now_ms);
        if self.lost {
            self.lost = false;
            return Some(Presence::Seen);
        }
        None
    }

    /// Time passed: reports the loss once when the silence passes the timeout.
    pub fn on_tick(&mut self, now_ms: u64) -> Option<Presence> {
        let last = self.last_ms?;
        let silent_ms = now_ms.saturating_sub(last);
        if !self.lost && silent_ms > self.timeout_ms {
            self.lost = true;
            self.losses += 1;
            return Some(Presence::Lost { silent_ms });
        }
        None
    }

    /// Whether the vehicle is present now.
    pub fn is_present(&self) -> bool {
        !self.lost
    }

    /// Losses so far.
    pub fn losses(&self) -> u32 {
        self.losses
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_silence_longer_than_the_timeout_is_one_loss_and_a_heartbeat_ends_it() {
        let mut w = HeartbeatWatch::new(3000);
        assert_eq!(w.on_tick(10_000), None, "never seen: nothing to lose");
        assert_eq!(w.on_heartbeat(0), Some(Presence::Seen));
        for t in (1000..=3000).step_by(1000) {
            assert_eq!(w.on_heartbeat(t), None);
        }
        assert_eq!(
            w.on_tick(6000),
            None,
            "exactly the timeout is not yet a loss"
        );
        assert_eq!(w.on_tick(6001), Some(Presence::Lost { silent_ms: 3001 }));
        assert_eq!(w.on_tick(9000), None, "reported once");
        assert!(!w.is_present());
        assert_eq!(w.on_heartbeat(9500), Some(Presence::Seen));
        assert!(w.is_present());
        assert_eq!(w.losses(), 1);
    }
}

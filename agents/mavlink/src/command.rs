//! The MAVLink command protocol, sender side, as a pure state machine: COMMAND_LONG out,
//! COMMAND_ACK in. Without an ACK within [`CommandConfig::timeout_ms`] the command goes again
//! with `confirmation` counted up (mavlink.io, "Command Protocol"), at most
//! [`CommandConfig::retries`] times; MAV_RESULT_IN_PROGRESS extends the wait; any result but
//! ACCEPTED ends it as refused, with that result.

use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult};
use thiserror::Error;

/// Timing of one command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandConfig {
    /// Wait for the ACK before sending again (ms).
    pub timeout_ms: u64,
    /// Resends before giving up.
    pub retries: u32,
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            timeout_ms: 1000,
            retries: 3,
        }
    }
}

/// How a command ended badly.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CommandError {
    #[error("{command:?} refused by the vehicle: {result:?}")]
    Refused { command: MavCmd, result: MavResult },
    #[error("{command:?}: no COMMAND_ACK after {tries} tries")]
    NoAck { command: MavCmd, tries: u32 },
}

/// One COMMAND_LONG in flight.
#[derive(Debug, Clone)]
pub struct CommandExchange {
    msg: COMMAND_LONG_DATA,
    cfg: CommandConfig,
    deadline_ms: u64,
    tries: u32,
    outcome: Option<Result<(), CommandError>>,
}

impl CommandExchange {
    /// `command` with its seven parameters to `target` (system, component).
    pub fn new(command: MavCmd, params: [f32; 7], target: (u8, u8), cfg: CommandConfig) -> Self {
        let [param1, param2, param3, param4, param5, param6, param7] = params;
        Self {
            msg: COMMAND_LONG_DATA {
                param1,
                param2,
                param3,
                param4,
                param5,
                param6,
                param7,
                command,
                target_system: target.0,
                target_component: target.1,
                confirmation: 0,
            },
            cfg,
            deadline_ms: 0,
            tries: 0,
            outcome: None,
        }
    }

    /// The end, once there is one.
    pub fn outcome(&self) -> Option<&Result<(), CommandError>> {
        self.outcome.as_ref()
    }

    /// When [`CommandExchange::on_tick`] next has something to do, while waiting.
    pub fn deadline_ms(&self) -> Option<u64> {
        (self.outcome.is_none() && self.tries > 0).then_some(self.deadline_ms)
    }

    fn send(&mut self, now_ms: u64) -> Vec<MavMessage> {
        self.msg.confirmation = u8::try_from(self.tries).unwrap_or(u8::MAX);
        self.tries += 1;
        self.deadline_ms = now_ms + self.cfg.timeout_ms;
        vec![MavMessage::COMMAND_LONG(self.msg.clone())]
    }

    /// The first send.
    pub fn start(&mut self, now_ms: u64) -> Vec<MavMessage> {
        if self.tries > 0 {
            return Vec::new();
        }
        self.send(now_ms)
    }

    /// A message from the target (the caller filters by sender).
    pub fn on_message(&mut self, msg: &MavMessage, now_ms: u64) {
        let MavMessage::COMMAND_ACK(a) = msg else {
            return;
        };
        if self.outcome.is_some() || self.tries == 0 || a.command != self.msg.command {
            return;
        }
        self.outcome = match a.result {
            MavResult::MAV_RESULT_ACCEPTED => Some(Ok(())),
            MavResult::MAV_RESULT_IN_PROGRESS => {
                self.deadline_ms = now_ms + self.cfg.timeout_ms;
                None
            }
            result => Some(Err(CommandError::Refused {
                command: self.msg.command,
                result,
            })),
        };
    }

    /// Time passes: a resend past the deadline, or the end after the last try.
    pub fn on_tick(&mut self, now_ms: u64) -> Vec<MavMessage> {
        if self.outcome.is_some() || self.tries == 0 || now_ms < self.deadline_ms {
            return Vec::new();
        }
        if self.tries > self.cfg.retries {
            self.outcome = Some(Err(CommandError::NoAck {
                command: self.msg.command,
                tries: self.tries,
            }));
            return Vec::new();
        }
        self.send(now_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::COMMAND_ACK_DATA;

    fn ack(command: MavCmd, result: MavResult) -> MavMessage {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
    }
    const ARM: MavCmd = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;

    #[test]
    fn an_acked_command_ends_and_an_unacked_one_is_resent_with_its_confirmation_counted() {
        let mut c = CommandExchange::new(
            ARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            (1, 1),
            CommandConfig::default(),
        );
        let first = c.start(0);
        assert!(
            matches!(&first[..], [MavMessage::COMMAND_LONG(m)] if m.confirmation == 0 && m.param1 == 1.0)
        );
        let again = c.on_tick(1000);
        assert!(matches!(&again[..], [MavMessage::COMMAND_LONG(m)] if m.confirmation == 1));
        // an ACK of another command is not ours
        c.on_message(
            &ack(
                MavCmd::MAV_CMD_MISSION_START,
                MavResult::MAV_RESULT_ACCEPTED,
            ),
            1100,
        );
        assert!(c.outcome().is_none());
        c.on_message(&ack(ARM, MavResult::MAV_RESULT_ACCEPTED), 1200);
        assert_eq!(c.outcome(), Some(&Ok(())));
        assert!(c.on_tick(5000).is_empty());
    }

    #[test]
    fn a_denial_is_refused_with_its_result_and_silence_gives_up() {
        let mut c = CommandExchange::new(ARM, [1.0; 7], (1, 1), CommandConfig::default());
        c.start(0);
        c.on_message(&ack(ARM, MavResult::MAV_RESULT_IN_PROGRESS), 900);
        assert!(c.on_tick(1000).is_empty(), "in progress extends the wait");
        c.on_message(&ack(ARM, MavResult::MAV_RESULT_DENIED), 1500);
        assert_eq!(
            c.outcome(),
            Some(&Err(CommandError::Refused {
                command: ARM,
                result: MavResult::MAV_RESULT_DENIED
            }))
        );
        let mut c = CommandExchange::new(ARM, [1.0; 7], (1, 1), CommandConfig::default());
        c.start(0);
        let sent: usize = (1..=4).map(|k| c.on_tick(1000 * k).len()).sum();
        assert_eq!(sent, 3, "three resends");
        assert_eq!(
            c.outcome(),
            Some(&Err(CommandError::NoAck {
                command: ARM,
                tries: 4
            }))
        );
    }
}

//! The `vigna` command line and its tools: one module per command ([`command`]), the process
//! supervisor that `vigna demo`, `vigna bench` and the test harness start the coordinator and
//! agents with ([`supervisor`]), a TCP relay that can cut the agents' link ([`link_relay`]:
//! fault injection), and the scenario plot ([`plots`]).
//!
//! This is the only crate that depends on both sides: the coordinator (`vigna-coordinator`,
//! which knows no vehicle crate) and the agents (`vigna-agents`).

pub mod command;
pub mod link_relay;
pub mod plots;
pub mod supervisor;

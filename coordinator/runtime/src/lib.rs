//! The coordinator side of vigna and the `vigna` command line.
//!
//! Pure parts: the fleet file ([`config`]), the fleet book of agents' presence and status
//! ([`fleet`]), the mission state machine ([`mission`]), the task ledger ([`ledger`]), exactly-once
//! delivery of the agents' events ([`inbox`]), the phases' glue to the survey and allocation
//! crates ([`work`]), the prior map ([`prior_map`]), sharing work out again when vehicles are lost
//! or come back ([`share`]). Thin runtimes over zenoh: the coordinator loop ([`runtime`]),
//! `vigna status` ([`status_cmd`]), `vigna demo` ([`demo`]) and `vigna bench` ([`bench`]); the
//! mission journal on disk ([`journal`]), `vigna map build/show` on files ([`map_cmd`]), child-process handling ([`procs`]) and SVG plots
//! ([`plots`]).

pub mod bench;
pub mod cli;
pub mod config;
pub mod demo;
pub mod fleet;
pub mod inbox;
pub mod journal;
pub mod ledger;
pub mod ledger_cmd;
pub mod map_cmd;
pub mod map_phase;
pub mod mission;
pub mod plots;
pub mod prior_map;
pub mod procs;
pub mod runtime;
pub mod share;
pub mod status_cmd;
pub mod survey_cmd;
pub mod work;

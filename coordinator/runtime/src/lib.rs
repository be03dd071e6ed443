//! The coordinator side of vigna: the mission's decisions and the zenoh service that carries
//! them out. It knows no vehicle crate: what planning needs of a vehicle comes as its
//! performance envelope (`vigna_domain::PerformanceEnvelope`). The command line is in
//! `vigna-cli`.
//!
//! Pure parts: the coordinator's decisions as a state machine that takes inputs and returns
//! effects ([`core`]), the fleet file ([`config`]), the fleet book of agents' presence and status
//! ([`fleet`]), the mission's record of phase states ([`mission_record`]), the task ledger
//! ([`ledger`]), exactly-once delivery of the agents' events ([`inbox`]), the survey task and
//! its overlaps ([`survey_task`]), the passes and their allocation ([`passes`]), the map build
//! ([`map_phase`]), the prior map ([`prior_map`]), handing work over when vehicles are lost or
//! come back ([`handover`]), a vehicle's figures merged over its sorties ([`sortie_figures`]).
//! The service: the coordinator loop over zenoh ([`runtime`]) and the mission journal on disk
//! ([`journal`]), replayed offline by the ledger audit ([`audit`]).

pub mod audit;
pub mod config;
pub mod core;
pub mod fleet;
pub mod handover;
pub mod inbox;
pub mod journal;
pub mod ledger;
pub mod map_phase;
pub mod mission_record;
pub mod passes;
pub mod prior_map;
pub mod runtime;
pub mod sortie_figures;
pub mod survey_task;

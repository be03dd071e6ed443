//! The agent side of vigna: the vehicle seam ([`vehicles`]: where each sortie's plant comes
//! from, simulated today, a real vehicle bridge later; [`plant`]: the vehicle between sorties),
//! the on-disk map cache ([`map_cache`]), the zenoh runtime ([`runtime`])
//! the sorties that run a kind's planning and control through its tasks on a thread of their
//! own ([`sortie`], with the map-to-planner glue in [`field`]) and the performance envelope
//! each kind advertises to the coordinator's planning ([`envelope`]), and the scenario's ground
//! truth the simulated plants live in and the figures are measured against ([`truth`]: never
//! seen by planning or control). The command line is
//! `vigna agent`, in `vigna-cli`.
//!
//! Planning and control for each vehicle kind live in their own pure crates (`vigna-fixedwing`,
//! `vigna-ugv`, `vigna-quadrotor`).

pub mod envelope;
pub mod field;
pub mod kinds;
pub mod map_cache;
pub mod plant;
pub mod plots;
pub mod runtime;
pub mod sortie;
pub mod truth;
pub mod vehicles;

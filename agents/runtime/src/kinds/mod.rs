//! What is particular to each vehicle kind in the agent runtime: its sortie (the kind's closed
//! loop on the plant the agent's vehicle source gives, paced to the agent's clock, turned into
//! reports and figures), the map-to-planner glue only it needs (the UGV's route, the
//! quadrotor's path) and its plots. The kind-neutral parts (pacing, task tracking, the plot
//! drawing, the map geometry) are in [`crate::sortie`], [`crate::plots`] and [`crate::field`].

pub mod fixed_wing;
pub mod quadrotor;
pub mod ugv;

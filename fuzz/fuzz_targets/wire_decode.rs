//! Every wire message type decoded from the same bytes: `Ok` or `Err`, never a panic. The first
//! input byte is usually the version byte, so seed the corpus with the golden encodings (README).
#![no_main]

use libfuzzer_sys::fuzz_target;
use vigna_wire::decode;
use vigna_wire::messages::{
    AgentEvent, AgentStatus, FleetStatus, MapResource, MissionStatus, TaskAssignment,
};

fuzz_target!(|data: &[u8]| {
    let _ = decode::<AgentStatus>(data);
    let _ = decode::<AgentEvent>(data);
    let _ = decode::<TaskAssignment>(data);
    let _ = decode::<MissionStatus>(data);
    let _ = decode::<FleetStatus>(data);
    let _ = decode::<MapResource>(data);
});

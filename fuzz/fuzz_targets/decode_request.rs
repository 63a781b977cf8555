//! Any bytes as a request, through what the daemon does with them before planning: decode and
//! check the version, read a Plan's scenario, check a Replan's goal. A refusal must be
//! INVALID_ARGUMENT with a message; nothing may panic.
#![no_main]

use std::path::Path;

use dcm_server::daemon::protocol::{decode_request, pb};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match decode_request(data) {
        Ok(request) => match &request.kind {
            Some(pb::request::Kind::Plan(p)) => {
                let _ = dcm_core::Scenario::from_toml(&p.scenario_toml, Path::new("fuzz"), Path::new("/nonexistent"));
            }
            Some(pb::request::Kind::Replan(r)) => {
                if let Some(goal) = &r.goal {
                    let _ = goal.to_pose("replan.goal");
                }
            }
            _ => {}
        },
        Err(refusal) => {
            assert_eq!(refusal.status, pb::Status::InvalidArgument as i32);
            assert!(!refusal.message.is_empty());
        }
    }
});

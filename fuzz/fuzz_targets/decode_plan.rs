//! Any bytes as a plan message, the way a client reads the plan in a daemon's reply: decode,
//! then check and convert to a `dcm_core::Plan`. Nothing may panic, and a plan that is accepted
//! must come back unchanged through its message.
#![no_main]

use dcm_server::daemon::protocol::pb;
use libfuzzer_sys::fuzz_target;
use prost::Message;

fuzz_target!(|data: &[u8]| {
    let Ok(message) = pb::Plan::decode(data) else { return };
    match message.to_plan("plan") {
        Ok(plan) => {
            let again = pb::Plan::from(&plan).to_plan("plan").expect("an accepted plan converts again");
            assert_eq!(again, plan);
        }
        Err(e) => assert!(e.starts_with("plan"), "{e}"),
    }
});

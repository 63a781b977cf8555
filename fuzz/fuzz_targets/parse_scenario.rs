//! Any text as a scenario file: an error or a scenario whose every task is valid, never a
//! panic. Relative files (URDF shapes) resolve against a folder that does not exist.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(scenario) = dcm_core::Scenario::from_toml(text, Path::new("fuzz.toml"), Path::new("/nonexistent")) {
        for task in scenario.tasks() {
            task.validate().expect("a loaded task is valid");
        }
    }
});

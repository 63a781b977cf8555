//! Generates the protocol's Rust types from `proto/dcm/planner/v1/planner.proto` with prost,
//! parsing the schema with protox so that no system `protoc` is needed. The encoded descriptor
//! set is written next to them: MCAP recordings carry it as their channels' schema.

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../proto");
    let file = root.join("dcm/planner/v1/planner.proto");
    println!("cargo:rerun-if-changed={}", file.display());
    let descriptors = protox::compile([&file], [&root])?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("planner_descriptor.bin"), descriptors.encode_to_vec())?;
    prost_build::Config::new()
        // `dcm request --health --json` (and `--simulate --json`) print these as they are.
        .type_attribute(".dcm.planner.v1.HealthReply", "#[derive(serde::Serialize)]")
        .type_attribute(".dcm.planner.v1.Execution", "#[derive(serde::Serialize)]")
        // The wire's empty string is "no error": JSON says `null`, as Python does.
        .field_attribute(
            ".dcm.planner.v1.Execution.error",
            "#[serde(serialize_with = \"crate::daemon::protocol::empty_as_none\")]",
        )
        .compile_fds(descriptors)?;
    Ok(())
}

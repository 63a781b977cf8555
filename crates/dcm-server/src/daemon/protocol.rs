//! The wire protocol: the types generated from `proto/dcm/planner/v1/planner.proto`, its
//! version, and small helpers to build responses.

use prost::Message;

/// The generated protocol types (package `dcm.planner.v1`).
#[allow(missing_docs, clippy::all)]
pub mod pb {
    include!(concat!(env!("OUT_DIR"), "/dcm.planner.v1.rs"));
}

/// The protocol version this build speaks.
pub const PROTOCOL_VERSION: u32 = 1;

/// The iceoryx2 service name clients and the daemon meet on by default.
pub const DEFAULT_SERVICE: &str = "dcm/planner";

/// The schema as an encoded `FileDescriptorSet` (what MCAP channels carry as their schema).
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/planner_descriptor.bin"));

/// A response of this protocol version.
pub fn response(request_id: u64, status: pb::Status, message: impl Into<String>, last: bool) -> pb::Response {
    pb::Response {
        version: PROTOCOL_VERSION,
        request_id,
        status: status as i32,
        message: message.into(),
        last,
        kind: None,
    }
}

/// Decodes a request, checking its version and that it asks for something: the request, or the
/// response that refuses it (INVALID_ARGUMENT, with what was wrong).
pub fn decode_request(bytes: &[u8]) -> Result<pb::Request, Box<pb::Response>> {
    let request = pb::Request::decode(bytes).map_err(|e| {
        Box::new(response(
            0,
            pb::Status::InvalidArgument,
            format!("request: cannot decode {} bytes: {e}", bytes.len()),
            true,
        ))
    })?;
    let refuse = |message: String| Box::new(response(request.request_id, pb::Status::InvalidArgument, message, true));
    if request.version != PROTOCOL_VERSION {
        return Err(refuse(format!(
            "request.version: protocol version {} is not spoken here (this daemon speaks version {PROTOCOL_VERSION})",
            request.version
        )));
    }
    if request.kind.is_none() {
        return Err(refuse("request.kind: empty (plan, replan, cancel or health)".into()));
    }
    Ok(request)
}

/// The wire name of a status (`OK`, `INVALID_ARGUMENT`, …).
pub fn status_name(status: i32) -> &'static str {
    match pb::Status::try_from(status) {
        Ok(pb::Status::Ok) => "OK",
        Ok(pb::Status::InvalidArgument) => "INVALID_ARGUMENT",
        Ok(pb::Status::Infeasible) => "INFEASIBLE",
        Ok(pb::Status::DeadlineExceeded) => "DEADLINE_EXCEEDED",
        Ok(pb::Status::Cancelled) => "CANCELLED",
        Ok(pb::Status::Unavailable) => "UNAVAILABLE",
        Ok(pb::Status::Internal) => "INTERNAL",
        Ok(pb::Status::Unspecified) | Err(_) => "STATUS_UNSPECIFIED",
    }
}

impl From<dcm_core::Pose> for pb::Pose {
    fn from(p: dcm_core::Pose) -> Self {
        Self { x: p.x, z: p.z, phi: p.phi }
    }
}

impl pb::Pose {
    /// The pose, if every component is finite (`field` names it in the error).
    pub fn to_pose(&self, field: &str) -> Result<dcm_core::Pose, String> {
        for (name, v) in [("x", self.x), ("z", self.z), ("phi", self.phi)] {
            if !v.is_finite() {
                return Err(format!("{field}.{name}: must be finite, got {v}"));
            }
        }
        Ok(dcm_core::Pose::new(self.x, self.z, self.phi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_round_trip_and_bad_ones_are_refused_with_the_reason() {
        let request = pb::Request {
            version: PROTOCOL_VERSION,
            request_id: 7,
            kind: Some(pb::request::Kind::Health(pb::HealthRequest {})),
        };
        let decoded = decode_request(&request.encode_to_vec()).expect("decodes");
        assert_eq!(decoded, request);
        let refused = decode_request(&[0xff, 0xff, 0xff]).expect_err("garbage");
        assert_eq!(refused.status, pb::Status::InvalidArgument as i32);
        assert!(refused.message.contains("cannot decode"), "{}", refused.message);
        let old = pb::Request { version: 9, ..request.clone() };
        let refused = decode_request(&old.encode_to_vec()).expect_err("version");
        assert!(refused.message.contains("version 9") && refused.request_id == 7, "{}", refused.message);
        let empty = pb::Request { kind: None, ..request };
        assert!(decode_request(&empty.encode_to_vec()).expect_err("empty").message.contains("request.kind"));
        assert!(!DESCRIPTOR_SET.is_empty());
    }
}

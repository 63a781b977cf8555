//! The wire protocol: the types generated from `proto/dcm/planner/v1/planner.proto`, its
//! version, and small helpers to build responses.

use prost::Message;

/// The generated protocol types (package `dcm.planner.v1`).
#[allow(missing_docs, clippy::all)]
pub mod pb {
    include!(concat!(env!("OUT_DIR"), "/dcm.planner.v1.rs"));
}

/// The protocol version this build speaks. 2: plans are `Plan` messages (version 1 carried
/// them as JSON text in fields now reserved). 3: solver statuses, primitives and plan
/// outcomes are enums (version 2 carried their names), and a PlanReply carries the whole
/// [`crate::PlanReport`].
pub const PROTOCOL_VERSION: u32 = 3;

pub use super::vocabulary::{segment_kind, solver_status};

/// The iceoryx2 service name clients and the daemon meet on by default.
pub const DEFAULT_SERVICE: &str = "dcm/planner";

/// The schema as an encoded `FileDescriptorSet` (what MCAP channels carry as their schema).
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/planner_descriptor.bin"));

/// Serialises an empty string as `null`: the wire's "not set" (`Execution.error`).
#[allow(clippy::ptr_arg)] // serde's `serialize_with` passes the field as it is
pub fn empty_as_none<S: serde::Serializer>(text: &String, serializer: S) -> Result<S::Ok, S::Error> {
    if text.is_empty() { serializer.serialize_none() } else { serializer.serialize_str(text) }
}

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

impl From<dcm_core::Side> for pb::Side {
    fn from(s: dcm_core::Side) -> Self {
        match s {
            dcm_core::Side::Left => pb::Side::Left,
            dcm_core::Side::Right => pb::Side::Right,
        }
    }
}

fn side(value: i32, field: &str) -> Result<dcm_core::Side, String> {
    match pb::Side::try_from(value) {
        Ok(pb::Side::Left) => Ok(dcm_core::Side::Left),
        Ok(pb::Side::Right) => Ok(dcm_core::Side::Right),
        _ => Err(format!("{field}: must be LEFT or RIGHT, got {value}")),
    }
}

impl From<&dcm_core::plan::SolverStats> for pb::SolverStatistics {
    fn from(s: &dcm_core::plan::SolverStats) -> Self {
        Self {
            status: pb::SolverStatus::from(s.status) as i32,
            iterations: s.iterations,
            solve_ms: s.solve_ms,
            objective: s.objective,
            constraint_violation: s.constraint_violation,
            variables: s.variables,
            ..Default::default()
        }
    }
}

impl pb::SolverStatistics {
    /// The statistics (`field` names them in the error).
    pub fn to_stats(&self, field: &str) -> Result<dcm_core::plan::SolverStats, String> {
        Ok(dcm_core::plan::SolverStats {
            status: solver_status(self.status, &format!("{field}.status"))?,
            iterations: self.iterations,
            solve_ms: self.solve_ms,
            objective: self.objective,
            constraint_violation: self.constraint_violation,
            variables: self.variables,
        })
    }
}

/// NaN for "not set" in a column (the schema's convention).
fn or_nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn set(v: f64) -> Option<f64> {
    (!v.is_nan()).then_some(v)
}

/// A column of little-endian float64 values (the schema's bulk layout).
fn column(values: impl Iterator<Item = f64>, len: usize) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(8 * len);
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes
}

/// A column read in place: `expected` float64 values (`field` names it in the error).
#[derive(Clone, Copy)]
struct Column<'a>(&'a [u8]);

impl<'a> Column<'a> {
    fn of(bytes: &'a [u8], expected: usize, field: &str) -> Result<Self, String> {
        match expected.checked_mul(8) {
            Some(len) if bytes.len() == len => Ok(Self(bytes)),
            _ => Err(format!(
                "{field}: needs {expected} float64 values ({} bytes), got {} bytes",
                expected.saturating_mul(8),
                bytes.len()
            )),
        }
    }

    fn at(self, i: usize) -> f64 {
        let mut b = [0u8; 8];
        b.copy_from_slice(&self.0[8 * i..8 * i + 8]);
        f64::from_le_bytes(b)
    }
}

impl From<&dcm_core::Plan> for pb::Plan {
    fn from(plan: &dcm_core::Plan) -> Self {
        let (n, knots) = (plan.knots.len(), &plan.knots);
        let per_hand = n * plan.end_effectors.len();
        let object = |f: fn(&dcm_core::plan::Knot) -> f64| column(knots.iter().map(f), n);
        let hand = |f: fn(&dcm_core::plan::EndEffectorKnot) -> f64| {
            column(knots.iter().flat_map(|k| k.end_effectors.iter().map(f)), per_hand)
        };
        let k = pb::Knots {
            t: object(|k| k.t),
            x: object(|k| k.pose.x),
            z: object(|k| k.pose.z),
            phi: object(|k| k.pose.phi),
            vx: object(|k| k.velocity.x),
            vz: object(|k| k.velocity.z),
            vphi: object(|k| k.velocity.phi),
            position_x: hand(|e| e.position.x),
            position_z: hand(|e| e.position.z),
            in_contact: knots.iter().flat_map(|k| k.end_effectors.iter().map(|e| u8::from(e.in_contact))).collect(),
            contact_angle: hand(|e| or_nan(e.contact_angle)),
            force_x: hand(|e| e.force.x),
            force_z: hand(|e| e.force.z),
            stiffness: hand(|e| or_nan(e.stiffness)),
            damping: hand(|e| or_nan(e.damping)),
            polar_rate_angle: hand(|e| or_nan(e.polar_rates.map(|r| r[0]))),
            polar_rate_radius: hand(|e| or_nan(e.polar_rates.map(|r| r[1]))),
        };
        use dcm_core::plan::SegmentOrigin;
        Self {
            format_version: plan.format_version,
            task: plan.task.clone(),
            object: plan.object.clone(),
            end_effectors: plan.end_effectors.iter().map(|s| pb::Side::from(*s) as i32).collect(),
            knots: Some(k),
            phases: plan
                .phases
                .iter()
                .map(|p| pb::PhaseTiming { start: p.start, duration: p.duration, in_contact: p.in_contact.clone() })
                .collect(),
            structure: plan
                .structure
                .rows
                .iter()
                .map(|r| pb::StructureRow {
                    end_effector: pb::Side::from(r.end_effector) as i32,
                    in_contact: r.in_contact.clone(),
                })
                .collect(),
            segments: plan
                .segments
                .iter()
                .map(|s| {
                    let (fallback, fallback_reason, stats) = match &s.origin {
                        SegmentOrigin::Solved { stats } => (false, String::new(), Some(stats)),
                        SegmentOrigin::Fallback { reason, stats } => (true, reason.clone(), stats.as_ref()),
                        SegmentOrigin::Hold => (false, String::new(), None),
                    };
                    pb::PlanSegment {
                        primitive: Some(s.primitive.into()),
                        start: s.start,
                        end: s.end,
                        fallback,
                        fallback_reason,
                        solver: stats.map(pb::SolverStatistics::from),
                        hold: matches!(s.origin, SegmentOrigin::Hold),
                    }
                })
                .collect(),
        }
    }
}

impl pb::Plan {
    /// The plan, checked like a plan file (`field` names it in the error): every column of the
    /// right length, and what [`dcm_core::Plan::validate`] checks.
    pub fn to_plan(&self, field: &str) -> Result<dcm_core::Plan, String> {
        use dcm_core::plan::{EndEffectorKnot, Knot, PhaseTiming, Segment, SegmentOrigin};
        let end_effectors = self
            .end_effectors
            .iter()
            .enumerate()
            .map(|(i, s)| side(*s, &format!("{field}.end_effectors[{i}]")))
            .collect::<Result<Vec<_>, _>>()?;
        let empty = pb::Knots::default();
        let k = self.knots.as_ref().unwrap_or(&empty);
        let hands = end_effectors.len();
        if !k.t.len().is_multiple_of(8) {
            return Err(format!("{field}.knots.t: float64 values are 8 bytes each, got {} bytes", k.t.len()));
        }
        let n = k.t.len() / 8;
        let at = |name: &str| format!("{field}.knots.{name}");
        let object = |bytes, name: &str| Column::of(bytes, n, &at(name));
        let per_hand = n
            .checked_mul(hands)
            .ok_or_else(|| format!("{field}: {n} knots × {hands} end-effectors is more values than fit in memory"))?;
        let hand = |bytes, name: &str| Column::of(bytes, per_hand, &at(name));
        let t = object(&k.t, "t")?;
        let (x, z, phi) = (object(&k.x, "x")?, object(&k.z, "z")?, object(&k.phi, "phi")?);
        let (vx, vz, vphi) = (object(&k.vx, "vx")?, object(&k.vz, "vz")?, object(&k.vphi, "vphi")?);
        let (px, pz) = (hand(&k.position_x, "position_x")?, hand(&k.position_z, "position_z")?);
        let angle = hand(&k.contact_angle, "contact_angle")?;
        let (fx, fz) = (hand(&k.force_x, "force_x")?, hand(&k.force_z, "force_z")?);
        let (stiffness, damping) = (hand(&k.stiffness, "stiffness")?, hand(&k.damping, "damping")?);
        let rate_angle = hand(&k.polar_rate_angle, "polar_rate_angle")?;
        let rate_radius = hand(&k.polar_rate_radius, "polar_rate_radius")?;
        if k.in_contact.len() != per_hand {
            return Err(format!(
                "{}: needs {} values (one byte each), got {}",
                at("in_contact"),
                per_hand,
                k.in_contact.len()
            ));
        }
        if let Some(bad) = k.in_contact.iter().find(|&&b| b > 1) {
            return Err(format!("{}: values must be 0 or 1, got {bad}", at("in_contact")));
        }
        if let Some(j) = (0..per_hand).find(|&j| rate_angle.at(j).is_nan() != rate_radius.at(j).is_nan()) {
            return Err(format!(
                "{}: value {j} is set and polar_rate_radius's is not, or the other way round (both or neither)",
                at("polar_rate_angle")
            ));
        }
        let knots = (0..n)
            .map(|i| Knot {
                t: t.at(i),
                pose: dcm_core::Pose::new(x.at(i), z.at(i), phi.at(i)),
                velocity: dcm_core::Twist { x: vx.at(i), z: vz.at(i), phi: vphi.at(i) },
                end_effectors: (i * hands..(i + 1) * hands)
                    .map(|j| EndEffectorKnot {
                        position: dcm_core::Vec2::new(px.at(j), pz.at(j)),
                        in_contact: k.in_contact[j] == 1,
                        contact_angle: set(angle.at(j)),
                        force: dcm_core::Vec2::new(fx.at(j), fz.at(j)),
                        stiffness: set(stiffness.at(j)),
                        damping: set(damping.at(j)),
                        polar_rates: set(rate_angle.at(j)).map(|a| [a, rate_radius.at(j)]),
                    })
                    .collect(),
            })
            .collect();
        let structure = dcm_core::model::Structure {
            rows: self
                .structure
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    Ok(dcm_core::model::StructureRow {
                        end_effector: side(r.end_effector, &format!("{field}.structure[{i}].end_effector"))?,
                        in_contact: r.in_contact.clone(),
                    })
                })
                .collect::<Result<_, String>>()?,
        };
        let plan = dcm_core::Plan {
            format_version: self.format_version,
            task: self.task.clone(),
            object: self.object.clone(),
            end_effectors,
            knots,
            phases: self
                .phases
                .iter()
                .map(|p| PhaseTiming { start: p.start, duration: p.duration, in_contact: p.in_contact.clone() })
                .collect(),
            structure,
            segments: self
                .segments
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let at = format!("{field}.segments[{i}]");
                    let stats = s.solver.as_ref().map(|st| st.to_stats(&format!("{at}.solver"))).transpose()?;
                    let primitive = segment_kind(s.primitive.as_ref(), &format!("{at}.primitive"))?;
                    let origin = match (s.fallback, s.hold, stats) {
                        (false, false, Some(stats)) => SegmentOrigin::Solved { stats },
                        (false, false, None) => {
                            return Err(format!("{field}.segments[{i}].solver: missing for a solved segment"));
                        }
                        (false, true, None) => SegmentOrigin::Hold,
                        (false, true, Some(_)) => {
                            return Err(format!("{field}.segments[{i}].solver: a hold has no solve"));
                        }
                        (true, false, stats) => SegmentOrigin::Fallback { reason: s.fallback_reason.clone(), stats },
                        (true, true, _) => {
                            return Err(format!("{field}.segments[{i}]: a hold is not a fallback"));
                        }
                    };
                    Ok(Segment { primitive, start: s.start, end: s.end, origin })
                })
                .collect::<Result<_, String>>()?,
        };
        plan.validate().map_err(|e| format!("{field}: {e}"))?;
        Ok(plan)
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
    }

    /// The descriptor set the MCAP channels carry as their schema decodes, and describes the
    /// protocol's messages (Foxglove decodes the recordings with it).
    #[test]
    fn the_descriptor_set_describes_the_protocol() {
        let set = <prost_types::FileDescriptorSet as prost::Message>::decode(DESCRIPTOR_SET).expect("a descriptor set");
        let file = set.file.iter().find(|f| f.package() == "dcm.planner.v1").expect("the planner's file");
        let messages: Vec<&str> = file.message_type.iter().map(|m| m.name()).collect();
        for expected in ["Request", "Response", "PlanRequest", "PlanReply", "Plan", "Segment", "HealthReply"] {
            assert!(messages.contains(&expected), "{expected} missing from {messages:?}");
        }
        let response = file.message_type.iter().find(|m| m.name() == "Response").expect("Response");
        assert!(response.field.iter().any(|f| f.name() == "status"), "Response.status");
    }

    /// A small plan using every field: both hands, contact and free motion, set and unset
    /// impedance and polar rates, a solved and a fallen-back segment.
    fn plan() -> dcm_core::Plan {
        use dcm_core::plan::*;
        use dcm_core::{Pose, Twist, Vec2};
        let hand = |x: f64, contact: bool| EndEffectorKnot {
            position: Vec2::new(x, 0.1 * x),
            in_contact: contact,
            contact_angle: contact.then_some(x - 0.5),
            force: if contact { Vec2::new(-3.0 * x, 9.5) } else { Vec2::new(0.0, 0.0) },
            stiffness: contact.then_some(250.0),
            damping: None,
            polar_rates: (!contact).then_some([0.25, -0.5]),
        };
        let knots = (0..3)
            .map(|i| Knot {
                t: 0.2 * i as f64,
                pose: Pose::new(0.1 * i as f64, -0.05, 0.3 * i as f64),
                velocity: Twist { x: 0.5, z: 0.0, phi: 1.5 },
                end_effectors: vec![hand(0.3 + i as f64, true), hand(-0.3, i == 2)],
            })
            .collect();
        let stats = SolverStats {
            status: dcm_core::nlp::Status::Converged,
            iterations: 7,
            solve_ms: 3.25,
            objective: 1.5,
            constraint_violation: 1e-9,
            variables: 120,
        };
        dcm_core::Plan {
            format_version: dcm_core::plan::PLAN_FORMAT_VERSION,
            task: "box/turn".into(),
            object: "box-0.4x0.3".into(),
            end_effectors: vec![dcm_core::Side::Left, dcm_core::Side::Right],
            knots,
            phases: vec![
                PhaseTiming { start: 0.0, duration: 0.3, in_contact: vec![true, false] },
                PhaseTiming { start: 0.3, duration: 0.1, in_contact: vec![true, true] },
            ],
            structure: dcm_core::model::Structure {
                rows: vec![
                    dcm_core::model::StructureRow { end_effector: dcm_core::Side::Left, in_contact: vec![true, true] },
                    dcm_core::model::StructureRow {
                        end_effector: dcm_core::Side::Right,
                        in_contact: vec![false, true],
                    },
                ],
            },
            segments: vec![
                Segment {
                    primitive: SegmentKind::parse("Cnt&Sw2Cnt").expect("a segment kind"),
                    start: 0.0,
                    end: 0.3,
                    origin: SegmentOrigin::Solved { stats },
                },
                Segment {
                    primitive: SegmentKind::Brake { landings: 2 },
                    start: 0.3,
                    end: 0.4,
                    origin: SegmentOrigin::Fallback { reason: "MaxIterations".into(), stats: None },
                },
            ],
        }
    }

    #[test]
    fn a_plan_round_trips_through_its_message_exactly() {
        let plan = plan();
        plan.validate().expect("the test plan is valid");
        let message = pb::Plan::from(&plan);
        let bytes = message.encode_to_vec();
        let decoded = pb::Plan::decode(bytes.as_slice()).expect("decodes");
        assert_eq!(decoded.to_plan("plan").expect("valid"), plan);
        // Packed columns: smaller than the JSON form.
        assert!(bytes.len() < plan.to_json().len() / 2, "{} bytes against {}", bytes.len(), plan.to_json().len());
        // A hold (no solve) comes back as a hold.
        let mut held = plan.clone();
        held.segments[1].origin = dcm_core::plan::SegmentOrigin::Hold;
        let decoded = pb::Plan::decode(pb::Plan::from(&held).encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(decoded.to_plan("plan").expect("valid"), held);
    }

    #[test]
    fn a_malformed_plan_message_is_refused_naming_the_field() {
        let mut message = pb::Plan::from(&plan());
        message.knots.as_mut().expect("knots").force_z.truncate(40);
        let e = message.to_plan("reply.plan").expect_err("a short column");
        assert!(e.contains("reply.plan.knots.force_z") && e.contains("needs 6"), "{e}");
        let mut message = pb::Plan::from(&plan());
        message.knots.as_mut().expect("knots").in_contact[3] = 2;
        let e = message.to_plan("reply.plan").expect_err("not a flag");
        assert!(e.contains("reply.plan.knots.in_contact") && e.contains("0 or 1"), "{e}");
        let mut message = pb::Plan::from(&plan());
        message.end_effectors[1] = 0;
        let e = message.to_plan("reply.plan").expect_err("no side");
        assert!(e.contains("reply.plan.end_effectors[1]"), "{e}");
        let mut message = pb::Plan::from(&plan());
        message.knots.as_mut().expect("knots").x[8..16].copy_from_slice(&f64::INFINITY.to_le_bytes());
        let e = message.to_plan("reply.plan").expect_err("not finite");
        assert!(e.starts_with("reply.plan: "), "{e}");
        let mut message = pb::Plan::from(&plan());
        message.segments[0].solver = None;
        let e = message.to_plan("reply.plan").expect_err("no statistics");
        assert!(e.contains("reply.plan.segments[0].solver"), "{e}");
        let mut message = pb::Plan::from(&plan());
        message.segments[0].hold = true;
        let e = message.to_plan("reply.plan").expect_err("a hold with a solve");
        assert!(e.contains("reply.plan.segments[0].solver: a hold has no solve"), "{e}");
        message.segments[0].fallback = true;
        let e = message.to_plan("reply.plan").expect_err("a hold as a fallback");
        assert!(e.contains("reply.plan.segments[0]: a hold is not a fallback"), "{e}");
    }
}

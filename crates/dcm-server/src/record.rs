//! MCAP recordings (`dcm serve --record DIR`) and their summary (`dcm inspect FILE.mcap`).
//!
//! A recording is chunked, zstd-compressed and indexed. Channels:
//! - `/dcm/requests`, `/dcm/responses`: every request and response as it went over the wire,
//!   protobuf, with the protocol's own schema (`dcm.planner.v1.Request` / `Response`, from the
//!   descriptor set `build.rs` keeps); the responses hold the streamed segments and the plans;
//! - `/dcm/solver` (`dcm.planner.v1.SolverStatistics`): per segment of each plan replied, what
//!   the solver reported (status, iterations, time, objective, constraint violation, size);
//! - `/dcm/object` (`foxglove.FrameTransform`) and `/dcm/scene` (`foxglove.SceneUpdate`: the
//!   object's outline, the hands as spheres, contact forces as arrows), JSON, at every knot of
//!   each plan replied, so Foxglove shows the object and hands moving with no set-up. A plan's
//!   knots are stamped from the time its reply was sent on;
//! - `/dcm/sim/object` and `/dcm/sim/scene`: likewise for a plan the request asked to execute
//!   in dcm-sim, the simulated object (frame `simulated_object`) with the hands and the contact
//!   forces measured, every 10 ms of the simulation;
//! - `/dcm/mpc/prediction` (`foxglove.SceneUpdate`) and `/dcm/mpc/ticks` (`dcm.mpc.Tick`, JSON):
//!   an execution under the hybrid MPC (`dcm sim --control mpc --record FILE.mcap`, `dcm
//!   demo`): at every used tick the predicted path of the object's centre and its outline where
//!   the prediction ends, and every tick's solve statistics (dcm-control's `TickReport`: status,
//!   iterations, solve, SQP and QP times, objective, violation, the observer's wrench, …), each
//!   stamped at its tick;
//! - `/dcm/estimate` (`dcm.estimate.Estimate`, JSON): with the partner's intention estimator
//!   (`dcm sim --estimate --record FILE.mcap`, `dcm demo`), its estimate at every sample, per
//!   DoF (`x`, `z`, `phi`: stiffness, damping, goal with their deviations, the role, what is
//!   identified), plottable in Foxglove (`/dcm/estimate.phi.goal`).
//!
//! A channel is declared when its first message is written: a file lists only the channels it
//! has messages on.
//!
//! The chunk in progress is finished after every final reply, so a recording of a daemon that
//! was killed is readable up to its last reply.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use dcm_core::Plan;
use serde_json::json;

use crate::daemon::protocol::{DESCRIPTOR_SET, pb};

/// Why a recording could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file system.
    #[error("{0}: {1}")]
    Io(String, std::io::Error),
    /// The MCAP writer or reader.
    #[error("{0}: {1}")]
    Mcap(String, mcap::McapError),
    /// A message that could not be written as JSON.
    #[error("{0}: {1}")]
    Json(String, serde_json::Error),
    /// A file that does not start as an MCAP file does.
    #[error("{0}: not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap(String),
}

/// Nanoseconds since the Unix epoch, now.
pub fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// The channels a recording may have. Each is declared (with its schema) when its first
/// message is written, so a file lists only the channels it has messages on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Topic {
    Requests,
    Responses,
    Solver,
    Object,
    Scene,
    SimObject,
    SimScene,
    MpcPrediction,
    MpcTicks,
    Estimate,
}

/// The fields of a `/dcm/estimate` message: a `PartnerEstimate`'s per DoF, its time and the
/// Foxglove timestamp.
const ESTIMATE_FIELDS: [&str; 6] = ["timestamp", "t", "pose", "x", "z", "phi"];

/// The fields of a `/dcm/mpc/ticks` message: a `TickReport`'s (a test holds them to it) and
/// the Foxglove timestamp.
const TICK_FIELDS: [&str; 19] = [
    "timestamp",
    "t",
    "segment",
    "phase",
    "status",
    "solver_status",
    "iterations",
    "solve_ms",
    "sqp_ms",
    "qp_ms",
    "convexification_ms",
    "objective",
    "violation",
    "end_error",
    "plan_error",
    "lost",
    "handover",
    "prediction_error",
    "estimated_wrench",
];

impl Topic {
    fn name(self) -> &'static str {
        match self {
            Topic::Requests => "/dcm/requests",
            Topic::Responses => "/dcm/responses",
            Topic::Solver => "/dcm/solver",
            Topic::Object => "/dcm/object",
            Topic::Scene => "/dcm/scene",
            Topic::SimObject => "/dcm/sim/object",
            Topic::SimScene => "/dcm/sim/scene",
            Topic::MpcPrediction => "/dcm/mpc/prediction",
            Topic::MpcTicks => "/dcm/mpc/ticks",
            Topic::Estimate => "/dcm/estimate",
        }
    }

    /// The schema's name and encoding and the message encoding.
    fn schema(self) -> (&'static str, &'static str, &'static str) {
        match self {
            Topic::Requests => ("dcm.planner.v1.Request", "protobuf", "protobuf"),
            Topic::Responses => ("dcm.planner.v1.Response", "protobuf", "protobuf"),
            Topic::Solver => ("dcm.planner.v1.SolverStatistics", "protobuf", "protobuf"),
            Topic::Object | Topic::SimObject => ("foxglove.FrameTransform", "jsonschema", "json"),
            Topic::Scene | Topic::SimScene | Topic::MpcPrediction => ("foxglove.SceneUpdate", "jsonschema", "json"),
            Topic::MpcTicks => ("dcm.mpc.Tick", "jsonschema", "json"),
            Topic::Estimate => ("dcm.estimate.Estimate", "jsonschema", "json"),
        }
    }

    fn schema_data(self) -> Vec<u8> {
        match self {
            Topic::Requests | Topic::Responses | Topic::Solver => DESCRIPTOR_SET.to_vec(),
            Topic::Object | Topic::SimObject => {
                json_schema(&["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"])
            }
            Topic::Scene | Topic::SimScene | Topic::MpcPrediction => json_schema(&["deletions", "entities"]),
            Topic::MpcTicks => json_schema(&TICK_FIELDS),
            Topic::Estimate => json_schema(&ESTIMATE_FIELDS),
        }
    }
}

/// An open recording.
pub struct Recorder {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// Schemas and channels declared so far, by name and topic.
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<Topic, u16>,
    sequence: u32,
}

/// A minimal JSON Schema naming the fields of a Foxglove message (Foxglove recognises the
/// schema by its name).
fn json_schema(properties: &[&str]) -> Vec<u8> {
    let props: serde_json::Map<String, serde_json::Value> =
        properties.iter().map(|p| ((*p).to_string(), json!({}))).collect();
    serde_json::to_vec(&json!({ "type": "object", "properties": props })).unwrap_or_default()
}

impl Recorder {
    /// Starts a recording in `dir` (created if needed), named after the time and process.
    pub fn create(dir: &Path) -> Result<Self, RecordError> {
        std::fs::create_dir_all(dir).map_err(|e| RecordError::Io(dir.display().to_string(), e))?;
        Self::create_at(&dir.join(format!("dcm-{}-{}.mcap", now_ns() / 1_000_000, std::process::id())))
    }

    /// Starts a recording into the file `path`.
    pub fn create_at(path: &Path) -> Result<Self, RecordError> {
        let path = path.to_path_buf();
        let name = path.display().to_string();
        let file = File::create(&path).map_err(|e| RecordError::Io(name.clone(), e))?;
        let mcap = |e| RecordError::Mcap(name.clone(), e);
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(256 * 1024))
            .profile("dcm")
            .library(concat!("dcm ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap)?;
        Ok(Self { path, writer, schemas: BTreeMap::new(), channels: BTreeMap::new(), sequence: 0 })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The channel of `topic`, declared with its schema on first use.
    fn channel(&mut self, topic: Topic) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(&topic) {
            return Ok(id);
        }
        let name = self.path.display().to_string();
        let mcap = |e| RecordError::Mcap(name.clone(), e);
        let (schema_name, schema_encoding, message_encoding) = topic.schema();
        let schema = match self.schemas.get(schema_name) {
            Some(&id) => id,
            None => {
                let id = self.writer.add_schema(schema_name, schema_encoding, &topic.schema_data()).map_err(mcap)?;
                self.schemas.insert(schema_name, id);
                id
            }
        };
        let id = self.writer.add_channel(schema, topic.name(), message_encoding, &BTreeMap::new()).map_err(mcap)?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    fn write(&mut self, topic: Topic, time: u64, data: &[u8]) -> Result<(), RecordError> {
        let channel = self.channel(topic)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| RecordError::Mcap(self.path.display().to_string(), e))
    }

    /// A request as received.
    pub fn request(&mut self, bytes: &[u8]) -> Result<(), RecordError> {
        self.write(Topic::Requests, now_ns(), bytes)
    }

    /// A response as sent; `last` finishes the chunk (so a killed daemon's file keeps it).
    pub fn response(&mut self, bytes: &[u8], last: bool) -> Result<(), RecordError> {
        self.write(Topic::Responses, now_ns(), bytes)?;
        if last {
            self.writer.flush().map_err(|e| RecordError::Mcap(self.path.display().to_string(), e))?;
        }
        Ok(())
    }

    /// A motion (the object's pose over time, e.g. simulated) as the object's frame and outline,
    /// from `start_ns` on.
    pub fn trajectory(
        &mut self,
        motion: &[(f64, dcm_core::Pose)],
        start_ns: u64,
        outline: &[dcm_core::Vec2],
    ) -> Result<(), RecordError> {
        self.motion(motion, start_ns, outline, (Topic::Object, Topic::Scene), "object", rgba(0.3, 0.5, 0.9, 1.0))
    }

    /// A simulated motion without contacts (a playback): the simulated object's frame and
    /// outline (`/dcm/sim/*`), from `start_ns` on.
    pub fn simulated_motion(
        &mut self,
        motion: &[(f64, dcm_core::Pose)],
        start_ns: u64,
        outline: &[dcm_core::Vec2],
    ) -> Result<(), RecordError> {
        let topics = (Topic::SimObject, Topic::SimScene);
        self.motion(motion, start_ns, outline, topics, "simulated_object", rgba(0.6, 0.3, 0.8, 1.0))
    }

    /// A motion as `frame`'s transform and outline on `(frame topic, scene topic)`.
    fn motion(
        &mut self,
        motion: &[(f64, dcm_core::Pose)],
        start_ns: u64,
        outline: &[dcm_core::Vec2],
        (frame_topic, scene_topic): (Topic, Topic),
        frame: &str,
        colour: serde_json::Value,
    ) -> Result<(), RecordError> {
        let points = outline_points(outline);
        let t0 = motion.first().map_or(0.0, |(t, _)| *t);
        for (t, pose) in motion {
            let time = start_ns + ((t - t0).max(0.0) * 1e9) as u64;
            let transform = frame_transform(time, pose, frame).to_string();
            let outline = outline_entity(time, &points, frame, colour.clone());
            let scene = json!({ "deletions": [], "entities": [outline] }).to_string();
            self.write(frame_topic, time, transform.as_bytes())?;
            self.write(scene_topic, time, scene.as_bytes())?;
        }
        Ok(())
    }

    /// A plan as Foxglove messages: the object's frame and the scene at every knot, from
    /// `start_ns` on; `outline` is the object's boundary in its own frame.
    pub fn plan(&mut self, plan: &Plan, start_ns: u64, outline: &[dcm_core::Vec2]) -> Result<(), RecordError> {
        let points = outline_points(outline);
        let t0 = plan.knots.first().map_or(0.0, |k| k.t);
        for k in &plan.knots {
            let time = start_ns + ((k.t - t0).max(0.0) * 1e9) as u64;
            let hands = k.end_effectors.iter().map(|e| (e.position, e.in_contact, e.force));
            let hands = hands_entity(time, "hands", hands);
            let scene = json!({ "deletions": [], "entities": [outline_entity(time, &points, "object", rgba(0.3, 0.5, 0.9, 1.0)), hands] }).to_string();
            let transform = frame_transform(time, &k.pose, "object").to_string();
            self.write(Topic::Object, time, transform.as_bytes())?;
            self.write(Topic::Scene, time, scene.as_bytes())?;
        }
        Ok(())
    }

    /// A plan's execution in dcm-sim, from `start_ns` on: the simulated object's frame
    /// (`simulated_object`, next to the planned `object`) and a scene with its outline, the
    /// hands and the contact forces measured, every recorded sample.
    pub fn simulation(
        &mut self,
        trace: &dcm_sim::ExecutionTrace,
        start_ns: u64,
        outline: &[dcm_core::Vec2],
    ) -> Result<(), RecordError> {
        let points = outline_points(outline);
        let t0 = trace.motion.trajectory.first().map_or(0.0, |(t, _)| *t);
        let mut contacts = trace.contacts.iter().peekable();
        for (t, pose) in &trace.motion.trajectory {
            let time = start_ns + ((t - t0).max(0.0) * 1e9) as u64;
            let mut entities = vec![outline_entity(time, &points, "simulated_object", rgba(0.6, 0.3, 0.8, 1.0))];
            // The contact samples are taken at the same instants as the motion's.
            while contacts.next_if(|c| c.t < t - 1e-9).is_some() {}
            if let Some(c) = contacts.next_if(|c| (c.t - t).abs() <= 1e-9) {
                let hands = c.hands.iter().zip(&c.measured).map(|(h, f)| (*h, f.norm() > 1e-6, *f));
                entities.push(hands_entity(time, "simulated_hands", hands));
            }
            let scene = json!({ "deletions": [], "entities": entities }).to_string();
            let transform = frame_transform(time, pose, "simulated_object").to_string();
            self.write(Topic::SimObject, time, transform.as_bytes())?;
            self.write(Topic::SimScene, time, scene.as_bytes())?;
        }
        Ok(())
    }

    /// An execution under the MPC, its clock starting at `start_ns` at the plan's time `t0`:
    /// each prediction (the predicted path of the object's centre, and its outline where the
    /// prediction ends, in the world frame) at the tick that made it, and every tick's report.
    pub fn mpc(
        &mut self,
        predictions: &[Plan],
        ticks: &[dcm_control::TickReport],
        start_ns: u64,
        t0: f64,
        outline: &[dcm_core::Vec2],
    ) -> Result<(), RecordError> {
        let at = |t: f64| start_ns + ((t - t0).max(0.0) * 1e9) as u64;
        let points = outline_points(outline);
        for prediction in predictions {
            let (Some(first), Some(last)) = (prediction.knots.first(), prediction.knots.last()) else { continue };
            let time = at(first.t);
            let path: Vec<serde_json::Value> =
                prediction.knots.iter().map(|k| json!({ "x": k.pose.x, "y": 0.0, "z": k.pose.z })).collect();
            let colour = rgba(0.1, 0.7, 0.7, 1.0);
            let path = entity(
                time,
                "mpc_prediction",
                "world",
                json!({ "lines": [line_strip(path, quaternion(0.0), colour.clone())] }),
            );
            // The outline where the prediction ends, placed there in the world frame.
            let end = entity(
                time,
                "mpc_prediction_end",
                "world",
                json!({ "lines": [line_strip_at(&points, &last.pose, colour)] }),
            );
            let scene = json!({ "deletions": [], "entities": [path, end] }).to_string();
            self.write(Topic::MpcPrediction, time, scene.as_bytes())?;
        }
        for tick in ticks {
            let time = at(tick.t);
            let mut message =
                serde_json::to_value(tick).map_err(|e| RecordError::Json(self.path.display().to_string(), e))?;
            if let Some(m) = message.as_object_mut() {
                m.insert("timestamp".into(), stamp(time));
            }
            self.write(Topic::MpcTicks, time, message.to_string().as_bytes())?;
        }
        Ok(())
    }

    /// The partner estimator's estimates, each stamped at its sample (the clock as for
    /// [`Recorder::mpc`]).
    pub fn estimates(
        &mut self,
        estimates: &[dcm_control::PartnerEstimate],
        start_ns: u64,
        t0: f64,
    ) -> Result<(), RecordError> {
        for estimate in estimates {
            let time = start_ns + ((estimate.t - t0).max(0.0) * 1e9) as u64;
            let [x, z, phi] = &estimate.dofs;
            let json = |v| serde_json::to_value(v).map_err(|e| RecordError::Json(self.path.display().to_string(), e));
            let message =
                json!({ "timestamp": stamp(time), "t": estimate.t, "x": json(x)?, "z": json(z)?, "phi": json(phi)? });
            self.write(Topic::Estimate, time, message.to_string().as_bytes())?;
        }
        Ok(())
    }

    /// The solver statistics of each of a plan's segments that ran the solver (one message
    /// each, stamped at `time`, for the plan of `session`).
    pub fn solver_statistics(&mut self, session: u64, plan: &Plan, time: u64) -> Result<(), RecordError> {
        use dcm_core::plan::SegmentOrigin;
        for (index, segment) in plan.segments.iter().enumerate() {
            let (stats, fallback) = match &segment.origin {
                SegmentOrigin::Solved { stats } => (stats, false),
                SegmentOrigin::Fallback { stats: Some(stats), .. } => (stats, true),
                SegmentOrigin::Fallback { stats: None, .. } | SegmentOrigin::Hold => continue,
            };
            let message = pb::SolverStatistics {
                session_id: session,
                index: index as u32,
                primitive: Some(segment.primitive.into()),
                fallback,
                ..pb::SolverStatistics::from(stats)
            };
            self.write(Topic::Solver, time, &prost::Message::encode_to_vec(&message))?;
        }
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<PathBuf, RecordError> {
        let name = self.path.display().to_string();
        self.writer.finish().map_err(|e| RecordError::Mcap(name.clone(), e))?;
        Ok(self.path)
    }
}

/// The hands as spheres (green in contact, orange free) and the forces they apply as red
/// arrows, 1 cm per N, in the world frame.
fn hands_entity(
    time: u64,
    id: &str,
    hands: impl Iterator<Item = (dcm_core::Vec2, bool, dcm_core::Vec2)>,
) -> serde_json::Value {
    let mut spheres = Vec::new();
    let mut arrows = Vec::new();
    for (position, in_contact, force) in hands {
        let at = json!({ "x": position.x, "y": 0.0, "z": position.z });
        let colour = if in_contact { rgba(0.2, 0.8, 0.2, 1.0) } else { rgba(0.9, 0.6, 0.1, 1.0) };
        spheres.push(json!({
            "pose": { "position": at, "orientation": quaternion(0.0) },
            "size": { "x": 0.04, "y": 0.04, "z": 0.04 },
            "color": colour,
        }));
        let magnitude = force.norm();
        if in_contact && magnitude > 1e-6 {
            // The arrow's +x turned in the plane to the force's direction.
            arrows.push(json!({
                "pose": { "position": at, "orientation": quaternion(force.z.atan2(force.x)) },
                "shaft_length": 0.01 * magnitude,
                "shaft_diameter": 0.01,
                "head_length": 0.03,
                "head_diameter": 0.025,
                "color": rgba(0.9, 0.1, 0.1, 1.0),
            }));
        }
    }
    entity(time, id, "world", json!({ "spheres": spheres, "arrows": arrows }))
}

/// A Foxglove time.
fn stamp(time: u64) -> serde_json::Value {
    json!({ "sec": time / 1_000_000_000, "nsec": time % 1_000_000_000 })
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> serde_json::Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// The rotation by `angle` in the plane: the plane is x (horizontal) and z (up), and a positive
/// angle turns x towards z, about −y.
fn quaternion(angle: f64) -> serde_json::Value {
    let (s, c) = (angle / 2.0).sin_cos();
    json!({ "x": 0.0, "y": -s, "z": 0.0, "w": c })
}

/// The object's frame in the world at `pose`.
fn frame_transform(time: u64, pose: &dcm_core::Pose, frame: &str) -> serde_json::Value {
    json!({
        "timestamp": stamp(time),
        "parent_frame_id": "world",
        "child_frame_id": frame,
        "translation": { "x": pose.x, "y": 0.0, "z": pose.z },
        "rotation": quaternion(pose.phi),
    })
}

/// A scene entity with every primitive list present (empty unless `extra` fills it).
fn entity(time: u64, id: &str, frame: &str, extra: serde_json::Value) -> serde_json::Value {
    let mut e = json!({
        "timestamp": stamp(time),
        "frame_id": frame,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": frame != "world",
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Some(extra)) = (e.as_object_mut(), extra.as_object()) {
        e.extend(extra.clone());
    }
    e
}

/// A closed outline's points.
fn outline_points(outline: &[dcm_core::Vec2]) -> Vec<serde_json::Value> {
    let mut points: Vec<serde_json::Value> = outline.iter().map(|p| json!({ "x": p.x, "y": 0.0, "z": p.z })).collect();
    if let Some(first) = points.first().cloned() {
        points.push(first);
    }
    points
}

/// The object's outline as a line strip in its own frame (`frame`, also the entity's id).
fn outline_entity(
    time: u64,
    points: &[serde_json::Value],
    frame: &str,
    colour: serde_json::Value,
) -> serde_json::Value {
    entity(
        time,
        frame,
        frame,
        json!({ "lines": [{
            "type": 0,
            "pose": { "position": { "x": 0.0, "y": 0.0, "z": 0.0 }, "orientation": quaternion(0.0) },
            "thickness": 0.01,
            "scale_invariant": false,
            "points": points,
            "color": colour,
            "colors": [],
            "indices": [],
        }] }),
    )
}

/// A line strip through `points`, placed with `orientation` at the origin.
fn line_strip(
    points: Vec<serde_json::Value>,
    orientation: serde_json::Value,
    colour: serde_json::Value,
) -> serde_json::Value {
    line_strip_placed(points, json!({ "x": 0.0, "y": 0.0, "z": 0.0 }), orientation, colour)
}

/// The object's outline (`points`, in its frame) as a line strip placed at `pose`.
fn line_strip_at(points: &[serde_json::Value], pose: &dcm_core::Pose, colour: serde_json::Value) -> serde_json::Value {
    line_strip_placed(points.to_vec(), json!({ "x": pose.x, "y": 0.0, "z": pose.z }), quaternion(pose.phi), colour)
}

fn line_strip_placed(
    points: Vec<serde_json::Value>,
    position: serde_json::Value,
    orientation: serde_json::Value,
    colour: serde_json::Value,
) -> serde_json::Value {
    json!({
        "type": 0,
        "pose": { "position": position, "orientation": orientation },
        "thickness": 0.005,
        "scale_invariant": false,
        "points": points,
        "color": colour,
        "colors": [],
        "indices": [],
    })
}

/// One channel of a recording, as `dcm inspect` shows it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ChannelSummary {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages.
    pub messages: u64,
}

/// What `dcm inspect` prints.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Inspection {
    /// The file.
    pub file: String,
    /// Whether the file has its summary (it was closed) or was read record by record up to
    /// where it ends (a killed writer).
    pub complete: bool,
    /// Channels.
    pub channels: Vec<ChannelSummary>,
    /// All messages.
    pub messages: u64,
    /// First and last log time (ns since the epoch).
    pub start_ns: u64,
    /// Last log time.
    pub end_ns: u64,
    /// Chunks.
    pub chunks: u64,
    /// Why reading stopped early, for an incomplete file.
    pub stopped: Option<String>,
}

/// Summarises a recording: its channels, message counts and time range.
pub fn inspect(path: &Path) -> Result<Inspection, RecordError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| RecordError::Io(name.clone(), e))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::NotMcap(name));
    }
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    let mut channels: BTreeMap<u16, (String, String, String)> = BTreeMap::new();
    let (mut start, mut end, mut stopped) = (u64::MAX, 0u64, None);
    let mut chunks = 0;
    let summary = mcap::Summary::read(&bytes).ok().flatten();
    let complete = summary.is_some();
    // Every message, record by record (also through a file whose end is missing).
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| RecordError::Mcap(name.clone(), e))?;
    for message in stream {
        match message {
            Ok(m) => {
                *counts.entry(m.channel.id).or_default() += 1;
                channels.entry(m.channel.id).or_insert_with(|| {
                    let schema = m.channel.schema.as_ref().map_or_else(String::new, |s| s.name.clone());
                    (m.channel.topic.clone(), schema, m.channel.message_encoding.clone())
                });
                start = start.min(m.log_time);
                end = end.max(m.log_time);
            }
            Err(e) => {
                stopped = Some(e.to_string());
                break;
            }
        }
    }
    if let Some(summary) = &summary {
        chunks = summary.chunk_indexes.len() as u64;
        for (id, c) in &summary.channels {
            channels.entry(*id).or_insert_with(|| {
                let schema = c.schema.as_ref().map_or_else(String::new, |s| s.name.clone());
                (c.topic.clone(), schema, c.message_encoding.clone())
            });
        }
    }
    let messages = counts.values().sum();
    Ok(Inspection {
        file: name,
        complete,
        channels: channels
            .into_iter()
            .map(|(id, (topic, schema, encoding))| ChannelSummary {
                topic,
                schema,
                encoding,
                messages: counts.get(&id).copied().unwrap_or(0),
            })
            .collect(),
        messages,
        start_ns: if messages == 0 { 0 } else { start },
        end_ns: end,
        chunks,
        stopped: if complete { None } else { stopped },
    })
}

/// The inspection for people.
pub fn describe(i: &Inspection) -> String {
    let mut out = format!(
        "{}: {} messages on {} channels over {:.3} s{}\n",
        i.file,
        i.messages,
        i.channels.len(),
        (i.end_ns.saturating_sub(i.start_ns)) as f64 * 1e-9,
        if i.complete {
            format!(", {} chunks", i.chunks)
        } else {
            " (no summary: read up to where the file ends)".into()
        }
    );
    for c in &i.channels {
        out += &format!("  {:<16} {:<28} {:<9} {:>7} messages\n", c.topic, c.schema, c.encoding, c.messages);
    }
    if let Some(why) = &i.stopped {
        out += &format!("  reading stopped: {why}\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording declares the channels it writes to and no others: a daemon's without a
    /// simulation has no `/dcm/sim/*`, a motion's has no requests or responses.
    #[test]
    fn a_recording_declares_only_the_channels_it_writes() {
        let dir = std::env::temp_dir().join(format!("dcm-record-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let daemon = dir.join("daemon.mcap");
        let mut r = Recorder::create_at(&daemon).expect("recorder");
        r.request(b"\x08\x01").expect("request");
        r.response(b"\x08\x01", true).expect("response");
        r.finish().expect("finish");
        let topics = |path: &Path| -> Vec<String> {
            let mut t: Vec<String> = inspect(path).expect("inspect").channels.into_iter().map(|c| c.topic).collect();
            t.sort();
            t
        };
        assert_eq!(topics(&daemon), ["/dcm/requests", "/dcm/responses"]);
        let motion = dir.join("motion.mcap");
        let mut r = Recorder::create_at(&motion).expect("recorder");
        let poses = [(0.0, dcm_core::Pose::default()), (0.1, dcm_core::Pose::new(0.01, 0.0, 0.1))];
        r.trajectory(&poses, 0, &[dcm_core::Vec2::new(0.1, 0.0), dcm_core::Vec2::new(0.0, 0.1)]).expect("trajectory");
        r.finish().expect("finish");
        assert_eq!(topics(&motion), ["/dcm/object", "/dcm/scene"]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `/dcm/mpc/ticks` declares the fields its messages have: a `TickReport`'s, and the
    /// timestamp; the predictions and ticks land on their own channels, one message each.
    #[test]
    fn an_mpc_recording_has_a_message_per_prediction_and_per_tick_with_its_schema_fields() {
        let tick = dcm_control::TickReport {
            t: 0.1,
            segment: 0,
            phase: 1,
            status: dcm_control::TickStatus::Solved,
            solver_status: Some(dcm_core::nlp::Status::Converged),
            iterations: 3,
            solve_ms: 0.5,
            sqp_ms: 0.4,
            qp_ms: 0.3,
            convexification_ms: 0.05,
            objective: 1.0,
            violation: 1e-9,
            end_error: (0.0, 0.0),
            plan_error: (0.0, 0.0),
            lost: false,
            handover: false,
            prediction_error: [0.0; 3],
            estimated_wrench: [0.0; 3],
        };
        let mut fields: Vec<String> = match serde_json::to_value(&tick).expect("json") {
            serde_json::Value::Object(m) => m.keys().cloned().collect(),
            other => panic!("{other}"),
        };
        fields.push("timestamp".into());
        fields.sort();
        let mut declared: Vec<String> = TICK_FIELDS.iter().map(|f| f.to_string()).collect();
        declared.sort();
        assert_eq!(fields, declared);

        let dir = std::env::temp_dir().join(format!("dcm-record-mpc-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("mpc.mcap");
        let mut r = Recorder::create_at(&path).expect("recorder");
        let knot = |t: f64| dcm_core::plan::Knot {
            t,
            pose: dcm_core::Pose::new(t, 0.0, 0.0),
            velocity: dcm_core::Twist::default(),
            end_effectors: Vec::new(),
        };
        let prediction = Plan {
            format_version: dcm_core::plan::PLAN_FORMAT_VERSION,
            task: "test".into(),
            object: String::new(),
            end_effectors: Vec::new(),
            knots: vec![knot(0.1), knot(0.2)],
            phases: Vec::new(),
            structure: dcm_core::Structure { rows: Vec::new() },
            segments: Vec::new(),
        };
        let outline = [dcm_core::Vec2::new(0.1, 0.0), dcm_core::Vec2::new(0.0, 0.1)];
        r.mpc(&[prediction.clone(), prediction], &[tick.clone(), tick.clone(), tick], 0, 0.0, &outline).expect("mpc");
        r.finish().expect("finish");
        let counts: Vec<(String, u64)> =
            inspect(&path).expect("inspect").channels.into_iter().map(|c| (c.topic, c.messages)).collect();
        assert_eq!(counts, [("/dcm/mpc/prediction".to_string(), 2), ("/dcm/mpc/ticks".to_string(), 3)]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

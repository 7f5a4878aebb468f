//! The MCAP recorder: the run file's layout is a fixed contract (DESIGN.md "MCAP layout").
//!
//! - `/probes/<name>`: one JSON message per sample, `{"t", "pressure", "velocity", ...}`,
//!   `pressure` gauge (p − p0), log_time = simulated time in ns.
//! - `/lines/<name>`: a line's points, distances, pressures and velocities at one instant.
//! - `/diagnostics`: step, dt, energies, mass and health figures.
//! - `/field`: particle snapshots as foxglove.PointCloud (x, y, z, pressure, vx, vy, vz as
//!   f32), at `output.field_rate` when the scene sets it.
//! - `/bodies/<name>`: each rigid body's pose as foxglove.FrameTransform (parent frame
//!   `sim`, child frame the body's name; translation = centre of mass), at
//!   `output.body_rate`; `/bodies/<name>/wrench`: the fluid's force and torque on it, its
//!   velocity and angular velocity (sphonic.BodyWrench).
//! - Metadata `scene` (the validated scene as JSON) written first, `run` (version, method,
//!   backend, adapter, outcome, wall time, steps) written last; the original scene file as
//!   an attachment.
//! - zstd chunks, message and chunk indexes, summary; chunks are closed at least every
//!   `FLUSH_INTERVAL` of wall time, so a killed process leaves every closed chunk readable.

use super::Sink;
use super::record::{Diagnostics, RunStart, RunSummary};
use crate::sim::{BodyState, FieldFrame, LineFrame, ProbeFrame, ProbeValue};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};
use serde::Serialize;
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Longest wall time a chunk stays open.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// JSON Schemas of the three message kinds.
const PROBE_SCHEMA: &str = r#"{
  "title": "sphonic.ProbeSample",
  "type": "object",
  "properties": {
    "t": {"type": "number", "description": "simulated time, s"},
    "pressure": {"type": "number", "description": "acoustic (gauge) pressure p - p0, Pa"},
    "velocity": {"type": "array", "items": {"type": "number"}, "description": "m/s"},
    "density": {"type": "number", "description": "kg/m^3"},
    "displacement": {"type": "array", "items": {"type": "number"}, "description": "m"}
  },
  "required": ["t", "pressure", "velocity"]
}"#;

const LINE_SCHEMA: &str = r#"{
  "title": "sphonic.LineSample",
  "type": "object",
  "properties": {
    "t": {"type": "number", "description": "simulated time, s"},
    "distance": {"type": "array", "items": {"type": "number"}, "description": "m from the line's start"},
    "positions": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}, "description": "m"},
    "pressure": {"type": "array", "items": {"type": "number"}, "description": "p - p0, Pa"},
    "density": {"type": "array", "items": {"type": "number"}, "description": "kg/m^3"},
    "velocity": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}, "description": "m/s"}
  },
  "required": ["t", "distance", "positions", "pressure"]
}"#;

const DIAGNOSTICS_SCHEMA: &str = r#"{
  "title": "sphonic.Diagnostics",
  "type": "object",
  "properties": {
    "t": {"type": "number"}, "step": {"type": "integer"}, "dt": {"type": "number"},
    "kinetic_energy": {"type": "number"}, "stored_energy": {"type": "number"},
    "total_energy": {"type": "number"}, "energy_drift": {"type": "number"},
    "mass": {"type": "number"}, "max_abs_pressure": {"type": "number"},
    "steps_per_second": {"type": "number"}
  },
  "required": ["t", "step", "dt"]
}"#;

/// foxglove.FrameTransform (JSON form), so Foxglove's 3-D panel moves a frame per body.
const FRAME_TRANSFORM_SCHEMA: &str = r#"{
  "title": "foxglove.FrameTransform",
  "description": "A transform between two reference frames in 3D space",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
    "parent_frame_id": {"type": "string"},
    "child_frame_id": {"type": "string"},
    "translation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
    "rotation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}
  }
}"#;

const WRENCH_SCHEMA: &str = r#"{
  "title": "sphonic.BodyWrench",
  "type": "object",
  "properties": {
    "t": {"type": "number", "description": "simulated time, s"},
    "force": {"type": "array", "items": {"type": "number"}, "description": "the fluid's force on the body, N (per m of depth in 2-D, per m^2 in 1-D)"},
    "torque": {"type": "array", "items": {"type": "number"}, "description": "the fluid's torque about the centre of mass, N m"},
    "position": {"type": "array", "items": {"type": "number"}, "description": "centre of mass, m"},
    "velocity": {"type": "array", "items": {"type": "number"}, "description": "m/s"},
    "angular_velocity": {"type": "array", "items": {"type": "number"}, "description": "rad/s"},
    "mass": {"type": "number", "description": "kg"}
  },
  "required": ["t", "force", "torque", "position", "velocity"]
}"#;

/// foxglove.PointCloud (JSON form: `data` is base64), so Foxglove's 3-D panel draws the
/// particles and colours them by any of the fields.
const POINT_CLOUD_SCHEMA: &str = r#"{
  "title": "foxglove.PointCloud",
  "description": "A collection of N-dimensional points",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
    "frame_id": {"type": "string"},
    "pose": {"type": "object", "properties": {
      "position": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
      "orientation": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}}}},
    "point_stride": {"type": "integer", "minimum": 0},
    "fields": {"type": "array", "items": {"type": "object", "properties": {
      "name": {"type": "string"}, "offset": {"type": "integer", "minimum": 0},
      "type": {"type": "integer", "description": "numeric type: 7 = FLOAT32"}}}},
    "data": {"type": "string", "contentEncoding": "base64"}
  }
}"#;

/// A foxglove Time `{sec, nsec}` for simulated time t (the same ns as the log time).
fn foxglove_time(t: f64) -> serde_json::Value {
    let ns = crate::math::seconds_to_ns(t);
    serde_json::json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// Writes the JSON of one probe reading at time `t`, velocity cut to `dims` components.
pub fn encode_probe(
    out: &mut Vec<u8>,
    t: f64,
    v: &ProbeValue,
    dims: usize,
) -> Result<(), serde_json::Error> {
    serde_json::to_writer(
        out,
        &ProbeMessage {
            t,
            pressure: v.pressure,
            velocity: &v.velocity[..dims],
            density: v.density,
            displacement: v.displacement.as_ref().map(|x| &x[..dims]),
        },
    )
}

/// The fields of a /field point, each a little-endian f32.
const POINT_FIELDS: [&str; 7] = ["x", "y", "z", "pressure", "vx", "vy", "vz"];
/// foxglove.NumericType FLOAT32.
const FLOAT32: u32 = 7;

/// One `/probes/<name>` message (DESIGN.md "MCAP layout"); the live stream sends the same.
#[derive(Serialize)]
struct ProbeMessage<'a> {
    t: f64,
    pressure: f64,
    velocity: &'a [f64],
    density: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    displacement: Option<&'a [f64]>,
}

#[derive(Serialize)]
struct LineMessage<'a> {
    t: f64,
    distance: &'a [f64],
    positions: Vec<&'a [f64]>,
    pressure: &'a [f64],
    density: &'a [f64],
    velocity: Vec<&'a [f64]>,
}

/// Where a run's encoded topics go: the run file ([`McapFile`]), a live view (the
/// Foxglove server, `super::foxglove`), or both ([`Tee`], so that [`TopicSink`] encodes
/// each record once and both get the same bytes).
pub trait TopicWriter {
    /// Writes what precedes the channels (the run file's `scene` metadata, attachment).
    fn begin(&mut self, _start: &RunStart) -> Result<(), String> {
        Ok(())
    }
    /// A channel of JSON messages with a JSON Schema; returns its index for `write`.
    fn add_channel(
        &mut self,
        schema_name: &str,
        schema: &'static str,
        topic: &str,
    ) -> Result<usize, String>;
    /// One message, logged at simulated time `t` (its log time in ns).
    fn write(&mut self, channel: usize, t: f64, data: &[u8]) -> Result<(), String>;
    fn finish(&mut self, _summary: &RunSummary) -> Result<(), String> {
        Ok(())
    }
}

/// The run's topics (the module docs), encoded for a [`TopicWriter`].
pub struct TopicSink<W> {
    writer: W,
    probes: Vec<usize>,
    lines: Vec<usize>,
    diagnostics: Option<usize>,
    field: Option<usize>,
    /// Pose and wrench channels of each body.
    bodies: Vec<(usize, usize)>,
    dims: usize,
    buf: Vec<u8>,
}

impl<W: TopicWriter> TopicSink<W> {
    pub fn new(writer: W) -> TopicSink<W> {
        TopicSink {
            writer,
            probes: Vec::new(),
            lines: Vec::new(),
            diagnostics: None,
            field: None,
            bodies: Vec::new(),
            dims: 1,
            buf: Vec::with_capacity(256),
        }
    }

    /// Also sends every message to `live` (when there is one), encoded once for both.
    /// Before the run begins.
    pub fn with_live<L: TopicWriter>(self, live: Option<L>) -> TopicSink<Tee<W, L>> {
        assert!(
            self.probes.is_empty() && self.diagnostics.is_none(),
            "before begin()"
        );
        TopicSink::new(Tee {
            first: self.writer,
            second: live,
            second_channels: Vec::new(),
        })
    }

    fn write(&mut self, which: Which, t: f64) -> Result<(), String> {
        let channel = match which {
            Which::Probe(i) => self.probes[i],
            Which::Line(i) => self.lines[i],
            Which::Diagnostics => self.diagnostics.expect("begin() added it"),
            Which::BodyPose(i) => self.bodies[i].0,
            Which::BodyWrench(i) => self.bodies[i].1,
            Which::Field => self.field.ok_or("no /field channel: field_rate unset")?,
        };
        self.writer.write(channel, t, &self.buf)
    }
}

/// Two writers fed the same messages. The first's errors end the run (the run file);
/// the second (a live view) only adds to it.
pub struct Tee<A, B> {
    first: A,
    second: Option<B>,
    /// The second's channel for each of the first's.
    second_channels: Vec<usize>,
}

impl<A: TopicWriter, B: TopicWriter> TopicWriter for Tee<A, B> {
    fn begin(&mut self, start: &RunStart) -> Result<(), String> {
        self.first.begin(start)?;
        match &mut self.second {
            Some(b) => b.begin(start),
            None => Ok(()),
        }
    }

    fn add_channel(
        &mut self,
        schema_name: &str,
        schema: &'static str,
        topic: &str,
    ) -> Result<usize, String> {
        let i = self.first.add_channel(schema_name, schema, topic)?;
        if let Some(b) = &mut self.second {
            let j = b.add_channel(schema_name, schema, topic)?;
            self.second_channels.resize(i + 1, usize::MAX);
            self.second_channels[i] = j;
        }
        Ok(i)
    }

    fn write(&mut self, channel: usize, t: f64, data: &[u8]) -> Result<(), String> {
        self.first.write(channel, t, data)?;
        match &mut self.second {
            Some(b) => b.write(self.second_channels[channel], t, data),
            None => Ok(()),
        }
    }

    fn finish(&mut self, summary: &RunSummary) -> Result<(), String> {
        let first = self.first.finish(summary);
        let second = self.second.as_mut().map_or(Ok(()), |b| b.finish(summary));
        first.and(second)
    }
}

struct Channel {
    id: u16,
    sequence: u32,
}

impl Channel {
    fn header(&mut self, t: f64) -> MessageHeader {
        self.sequence = self.sequence.wrapping_add(1);
        let ns = crate::math::seconds_to_ns(t);
        MessageHeader {
            channel_id: self.id,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        }
    }
}

/// The run file.
pub struct McapFile {
    path: PathBuf,
    writer: Option<Writer<BufWriter<File>>>,
    channels: Vec<Channel>,
    last_flush: Instant,
    warnings: Vec<String>,
    /// Bytes at the file's start that are final (every closed chunk), for an uploader
    /// that copies the file while it grows (`McapRecorder::with_closed`).
    closed: Option<Arc<AtomicU64>>,
}

/// Records a run into an MCAP file.
pub type McapRecorder = TopicSink<McapFile>;

fn mcap_err(context: &str, e: impl std::fmt::Display) -> String {
    format!("MCAP {context}: {e}")
}

impl McapRecorder {
    /// Creates (or truncates) the run file at `path`.
    pub fn create(path: &Path) -> Result<McapRecorder, String> {
        let file = File::create(path)
            .map_err(|e| format!("cannot create run file {}: {e}", path.display()))?;
        let writer = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("sphonic ", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(1 << 20))
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err("create", e))?;
        Ok(TopicSink::new(McapFile {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels: Vec::new(),
            last_flush: Instant::now(),
            warnings: Vec::new(),
            closed: None,
        }))
    }

    pub fn path(&self) -> &Path {
        &self.writer.path
    }

    /// Publishes, after each closed chunk and at the end, how many bytes at the file's
    /// start will not change again: the writer seeks back only inside the open chunk.
    pub fn with_closed(mut self, closed: Arc<AtomicU64>) -> Self {
        self.writer.closed = Some(closed);
        self
    }
}

impl McapFile {
    /// After a flush every byte in the file is final (the next chunk starts later).
    fn publish_closed(&self) {
        if let Some(closed) = &self.closed
            && let Ok(meta) = std::fs::metadata(&self.path)
        {
            closed.store(meta.len(), Ordering::Release);
        }
    }

    fn writer(&mut self) -> Result<&mut Writer<BufWriter<File>>, String> {
        self.writer
            .as_mut()
            .ok_or_else(|| "MCAP file already finished".to_string())
    }
}

impl TopicWriter for McapFile {
    fn begin(&mut self, start: &RunStart) -> Result<(), String> {
        self.warnings = start.scene.warnings.clone();
        let scene = start.scene;
        let mut meta = BTreeMap::new();
        meta.insert("name".to_string(), scene.name.clone());
        meta.insert("format_version".to_string(), scene.file.version.to_string());
        meta.insert("json".to_string(), scene.to_json());
        self.writer()?
            .write_metadata(&Metadata {
                name: "scene".into(),
                metadata: meta,
            })
            .map_err(|e| mcap_err("metadata", e))?;
        if let Some(src) = &scene.source {
            self.writer()?
                .attach(&Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: src.file_name.clone(),
                    media_type: src.media_type.to_string(),
                    data: Cow::Borrowed(src.text.as_bytes()),
                })
                .map_err(|e| mcap_err("attachment", e))?;
        }
        Ok(())
    }

    fn add_channel(
        &mut self,
        schema_name: &str,
        schema: &'static str,
        topic: &str,
    ) -> Result<usize, String> {
        let w = self.writer()?;
        let schema_id = w
            .add_schema(schema_name, "jsonschema", schema.as_bytes())
            .map_err(|e| mcap_err("schema", e))?;
        let id = w
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(|e| mcap_err("channel", e))?;
        self.channels.push(Channel { id, sequence: 0 });
        Ok(self.channels.len() - 1)
    }

    fn write(&mut self, channel: usize, t: f64, data: &[u8]) -> Result<(), String> {
        let header = self.channels[channel].header(t);
        let writer = self.writer.as_mut().ok_or("MCAP file already finished")?;
        writer
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_err("write", e))?;
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            writer.flush().map_err(|e| mcap_err("flush", e))?;
            self.last_flush = Instant::now();
            self.publish_closed();
        }
        Ok(())
    }

    fn finish(&mut self, summary: &RunSummary) -> Result<(), String> {
        let mut meta = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            meta.insert(k.to_string(), v);
        };
        put("sphonic_version", env!("CARGO_PKG_VERSION").to_string());
        put("method", summary.info.method.to_string());
        put("backend", summary.info.backend.to_string());
        put("adapter", summary.info.adapter.clone());
        put("dims", summary.info.dims.to_string());
        put(
            "elements",
            format!("{} {}", summary.info.elements, summary.info.element_name),
        );
        put("dt", format!("{:e}", summary.info.dt));
        if let Some(s) = summary.info.set_up_seconds {
            put("set_up_s", format!("{s:.6}"));
        }
        if let Some(reused) = summary.info.kernels_reused {
            put(
                "kernels",
                if reused { "reused" } else { "compiled" }.to_string(),
            );
        }
        put("outcome", summary.outcome.name().to_string());
        put(
            "outcome_detail",
            serde_json::to_string(&summary.outcome).unwrap_or_default(),
        );
        put("wall_time_s", format!("{:.6}", summary.wall_seconds));
        put("steps", summary.steps.to_string());
        put("sim_time_s", format!("{:e}", summary.sim_time));
        put("probe_samples", summary.probe_samples.to_string());
        put("field_frames", summary.field_frames.to_string());
        if !self.warnings.is_empty() {
            put("warnings", self.warnings.join("\n"));
        }
        let mut writer = self.writer.take().ok_or("MCAP file already finished")?;
        writer
            .write_metadata(&Metadata {
                name: "run".into(),
                metadata: meta,
            })
            .map_err(|e| mcap_err("metadata", e))?;
        writer.finish().map_err(|e| mcap_err("finish", e))?;
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|e| mcap_err("flush", e))?;
        drop(inner);
        self.publish_closed();
        Ok(())
    }
}

#[derive(Clone, Copy)]
enum Which {
    Probe(usize),
    Line(usize),
    Diagnostics,
    Field,
    BodyPose(usize),
    BodyWrench(usize),
}

impl<W: TopicWriter> Sink for TopicSink<W> {
    fn begin(&mut self, start: &RunStart) -> Result<(), String> {
        self.dims = start.info.dims;
        self.writer.begin(start)?;
        let scene = start.scene;
        for p in &scene.file.probes {
            let ch = self.writer.add_channel(
                "sphonic.ProbeSample",
                PROBE_SCHEMA,
                &format!("/probes/{}", p.name),
            )?;
            self.probes.push(ch);
        }
        for l in &scene.file.lines {
            let ch = self.writer.add_channel(
                "sphonic.LineSample",
                LINE_SCHEMA,
                &format!("/lines/{}", l.name),
            )?;
            self.lines.push(ch);
        }
        if scene.file.output.field_rate.is_some() {
            self.field = Some(self.writer.add_channel(
                "foxglove.PointCloud",
                POINT_CLOUD_SCHEMA,
                "/field",
            )?);
        }
        self.diagnostics = Some(self.writer.add_channel(
            "sphonic.Diagnostics",
            DIAGNOSTICS_SCHEMA,
            "/diagnostics",
        )?);
        for b in scene.file.sph.iter().flat_map(|s| &s.bodies) {
            let pose = self.writer.add_channel(
                "foxglove.FrameTransform",
                FRAME_TRANSFORM_SCHEMA,
                &format!("/bodies/{}", b.name),
            )?;
            let wrench = self.writer.add_channel(
                "sphonic.BodyWrench",
                WRENCH_SCHEMA,
                &format!("/bodies/{}/wrench", b.name),
            )?;
            self.bodies.push((pose, wrench));
        }
        Ok(())
    }

    fn bodies(&mut self, bodies: &[BodyState]) -> Result<(), String> {
        let d = self.dims;
        for (i, b) in bodies.iter().enumerate().take(self.bodies.len()) {
            let [x, y, z] = b.position;
            let [qx, qy, qz, qw] = b.orientation;
            let pose = serde_json::json!({
                "timestamp": foxglove_time(b.time),
                "parent_frame_id": "sim",
                "child_frame_id": b.name,
                "translation": {"x": x, "y": y, "z": z},
                "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
            });
            self.buf.clear();
            serde_json::to_writer(&mut self.buf, &pose).map_err(|e| mcap_err("encode", e))?;
            self.write(Which::BodyPose(i), b.time)?;
            let wrench = serde_json::json!({
                "t": b.time,
                "force": &b.force[..d],
                "torque": &b.torque,
                "position": &b.position[..d],
                "velocity": &b.velocity[..d],
                "angular_velocity": &b.angular_velocity,
                "mass": b.mass,
            });
            self.buf.clear();
            serde_json::to_writer(&mut self.buf, &wrench).map_err(|e| mcap_err("encode", e))?;
            self.write(Which::BodyWrench(i), b.time)?;
        }
        Ok(())
    }

    fn probes(&mut self, frame: &ProbeFrame) -> Result<(), String> {
        for (i, v) in frame.values.iter().enumerate() {
            self.buf.clear();
            encode_probe(&mut self.buf, frame.time, v, self.dims)
                .map_err(|e| mcap_err("encode", e))?;
            self.write(Which::Probe(i), frame.time)?;
        }
        Ok(())
    }

    fn lines(&mut self, lines: &[LineFrame]) -> Result<(), String> {
        let d = self.dims;
        for (i, l) in lines.iter().enumerate() {
            self.buf.clear();
            serde_json::to_writer(
                &mut self.buf,
                &LineMessage {
                    t: l.time,
                    distance: &l.distance,
                    positions: l.positions.iter().map(|p| &p[..d]).collect(),
                    pressure: &l.pressure,
                    density: &l.density,
                    velocity: l.velocity.iter().map(|v| &v[..d]).collect(),
                },
            )
            .map_err(|e| mcap_err("encode", e))?;
            self.write(Which::Line(i), l.time)?;
        }
        Ok(())
    }

    fn field(&mut self, f: &FieldFrame) -> Result<(), String> {
        use base64::Engine;
        let stride = 4 * POINT_FIELDS.len();
        let mut bytes = Vec::with_capacity(f.positions.len() * stride);
        for ((x, p), v) in f.positions.iter().zip(&f.pressure).zip(&f.velocity) {
            for value in [x[0], x[1], x[2], *p, v[0], v[1], v[2]] {
                bytes.extend_from_slice(&value.to_le_bytes());
            }
        }
        let fields: Vec<serde_json::Value> = POINT_FIELDS
            .iter()
            .enumerate()
            .map(|(i, name)| serde_json::json!({"name": name, "offset": 4 * i, "type": FLOAT32}))
            .collect();
        let message = serde_json::json!({
            "timestamp": foxglove_time(f.time),
            "frame_id": "sim",
            "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "point_stride": stride,
            "fields": fields,
            "data": base64::engine::general_purpose::STANDARD.encode(&bytes),
        });
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &message).map_err(|e| mcap_err("encode", e))?;
        self.write(Which::Field, f.time)
    }

    fn diagnostics(&mut self, d: &Diagnostics) -> Result<(), String> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, d).map_err(|e| mcap_err("encode", e))?;
        self.write(Which::Diagnostics, d.t)
    }

    fn finish(&mut self, summary: &RunSummary) -> Result<(), String> {
        self.writer.finish(summary)
    }
}

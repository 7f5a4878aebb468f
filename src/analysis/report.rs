//! Reads a run file back (with chunk CRC validation) and says what it holds and measured:
//! topics and counts, the `scene` and `run` metadata, attachments, and for each probe its
//! peak and RMS pressure and dominant frequencies.

use super::spectrum::{Peak, dominant_frequencies};
use super::{peak, rms};
use mcap::read::{LinearReader, MessageStream, Options};
use mcap::records::Record;
use std::collections::BTreeMap;
use std::path::Path;

/// One probe's recorded series.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ProbeSeries {
    pub t: Vec<f64>,
    pub pressure: Vec<f64>,
    pub velocity: Vec<Vec<f64>>,
}

/// The numbers of a JSON array (none for anything else).
fn numbers_of(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
        .unwrap_or_default()
}

/// One rigid body's recorded `/bodies/<name>/wrench` series.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BodySeries {
    pub t: Vec<f64>,
    pub position: Vec<Vec<f64>>,
    pub velocity: Vec<Vec<f64>>,
    pub force: Vec<Vec<f64>>,
}

impl BodySeries {
    /// (records, largest distance from the first position (m), peak speed (m/s), peak |force| (N)).
    pub fn figures(&self) -> (usize, f64, f64, f64) {
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let moved = match self.position.first() {
            Some(p0) => self
                .position
                .iter()
                .map(|p| norm(&p.iter().zip(p0).map(|(a, b)| a - b).collect::<Vec<_>>()))
                .fold(0.0, f64::max),
            None => 0.0,
        };
        let peak = |v: &[Vec<f64>]| v.iter().map(|x| norm(x)).fold(0.0, f64::max);
        (self.t.len(), moved, peak(&self.velocity), peak(&self.force))
    }
}

/// One recorded frame of a line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LineSeries {
    /// s.
    pub t: f64,
    /// m from the line's start.
    pub distance: Vec<f64>,
    /// p − p0, Pa.
    pub pressure: Vec<f64>,
}

/// Everything read from a run file.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RunFile {
    /// Metadata records by name (`scene`, `run`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments: (name, media type, bytes).
    pub attachments: Vec<(String, String, usize)>,
    /// Message count per topic.
    pub topics: BTreeMap<String, u64>,
    /// Probe series by probe name.
    pub probes: BTreeMap<String, ProbeSeries>,
    /// Rigid bodies' wrench series by body name.
    pub bodies: BTreeMap<String, BodySeries>,
    /// Last message of each `/lines/<name>` topic, as JSON.
    pub last_lines: BTreeMap<String, serde_json::Value>,
    /// Every frame of each line: (t, distance along the line, pressure).
    #[serde(skip)]
    pub line_frames: BTreeMap<String, Vec<LineSeries>>,
    /// Whether the file lacked its end (a run cut short); what it held was still read.
    pub truncated: bool,
    /// Why reading stopped early, when it did.
    pub read_error: Option<String>,
}

impl RunFile {
    /// Reads a run file; chunk CRCs are checked. A file cut short (a killed process) is read
    /// up to its last complete chunk and marked `truncated`.
    pub fn read(path: &Path) -> Result<RunFile, String> {
        let buf =
            std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        RunFile::from_bytes(&buf)
    }

    pub fn from_bytes(buf: &[u8]) -> Result<RunFile, String> {
        if buf.len() < 8 || &buf[..8] != mcap::MAGIC {
            return Err("not an MCAP file (bad magic bytes)".into());
        }
        let complete = buf.len() >= 16 && &buf[buf.len() - 8..] == mcap::MAGIC;
        let mut out = RunFile {
            truncated: !complete,
            ..RunFile::default()
        };
        let mut options = Options::ValidateChunkCrcs.into();
        if !complete {
            options |= Options::IgnoreEndMagic;
        }
        let mut linear = LinearReader::new_with_options(
            buf,
            if complete {
                Default::default()
            } else {
                Options::IgnoreEndMagic.into()
            },
        )
        .map_err(|e| format!("cannot read MCAP records: {e}"))?;
        for record in linear.by_ref() {
            match record {
                Ok(Record::Metadata(m)) => {
                    out.metadata.insert(m.name, m.metadata);
                }
                Ok(Record::Attachment { header, data, .. }) => {
                    out.attachments
                        .push((header.name, header.media_type, data.len()));
                }
                Ok(_) => {}
                Err(e) => {
                    if complete {
                        return Err(format!("corrupt MCAP file: {e}"));
                    }
                    break;
                }
            }
        }
        let stream = MessageStream::new_with_options(buf, options)
            .map_err(|e| format!("cannot read MCAP messages: {e}"))?;
        for message in stream {
            let message = match message {
                Ok(m) => m,
                Err(e) => {
                    if complete {
                        return Err(format!("corrupt MCAP file: {e}"));
                    }
                    out.read_error = Some(e.to_string());
                    break;
                }
            };
            let topic = message.channel.topic.clone();
            *out.topics.entry(topic.clone()).or_default() += 1;
            if let Some(name) = topic.strip_prefix("/probes/") {
                let v: serde_json::Value = serde_json::from_slice(&message.data)
                    .map_err(|e| format!("{topic}: message is not JSON: {e}"))?;
                let series = out.probes.entry(name.to_string()).or_default();
                series.t.push(v["t"].as_f64().unwrap_or(f64::NAN));
                series
                    .pressure
                    .push(v["pressure"].as_f64().unwrap_or(f64::NAN));
                series.velocity.push(numbers_of(&v["velocity"]));
            } else if let Some(name) = topic
                .strip_prefix("/bodies/")
                .and_then(|t| t.strip_suffix("/wrench"))
            {
                let v: serde_json::Value = serde_json::from_slice(&message.data)
                    .map_err(|e| format!("{topic}: message is not JSON: {e}"))?;
                let numbers = |key: &str| numbers_of(&v[key]);
                let series = out.bodies.entry(name.to_string()).or_default();
                series.t.push(v["t"].as_f64().unwrap_or(f64::NAN));
                series.position.push(numbers("position"));
                series.velocity.push(numbers("velocity"));
                series.force.push(numbers("force"));
            } else if let Some(name) = topic.strip_prefix("/lines/") {
                let v: serde_json::Value = serde_json::from_slice(&message.data)
                    .map_err(|e| format!("{topic}: message is not JSON: {e}"))?;
                let numbers = |key: &str| numbers_of(&v[key]);
                out.line_frames
                    .entry(name.to_string())
                    .or_default()
                    .push(LineSeries {
                        t: v["t"].as_f64().unwrap_or(f64::NAN),
                        distance: numbers("distance"),
                        pressure: numbers("pressure"),
                    });
                out.last_lines.insert(name.to_string(), v);
            }
        }
        Ok(out)
    }

    /// Per-probe figures: samples, peak and RMS pressure, dominant frequencies.
    pub fn probe_figures(&self) -> Vec<ProbeFigures> {
        self.probes
            .iter()
            .map(|(name, s)| {
                let rate = sample_rate(&s.t);
                ProbeFigures {
                    name: name.clone(),
                    samples: s.t.len(),
                    sample_rate: rate,
                    peak_pressure: peak(&s.pressure),
                    rms_pressure: rms(&s.pressure),
                    dominant: if rate > 0.0 {
                        dominant_frequencies(&s.pressure, rate, 3)
                    } else {
                        Vec::new()
                    },
                }
            })
            .collect()
    }
}

/// What `sphonic report` prints for one probe.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProbeFigures {
    pub name: String,
    pub samples: usize,
    /// Hz.
    pub sample_rate: f64,
    /// Pa.
    pub peak_pressure: f64,
    /// Pa.
    pub rms_pressure: f64,
    pub dominant: Vec<Peak>,
}

pub(crate) fn sample_rate(t: &[f64]) -> f64 {
    if t.len() < 2 {
        return 0.0;
    }
    let span = t[t.len() - 1] - t[0];
    if span > 0.0 {
        (t.len() - 1) as f64 / span
    } else {
        0.0
    }
}

/// The human-readable report of a run file.
pub fn render(file: &RunFile, path: &Path) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "run file: {}", path.display());
    if file.truncated {
        let _ = writeln!(
            s,
            "  note: the file is cut short (the run did not finish writing it); showing what it holds{}",
            file.read_error
                .as_ref()
                .map(|e| format!(" ({e})"))
                .unwrap_or_default()
        );
    }
    if let Some(run) = file.metadata.get("run") {
        let get = |k: &str| run.get(k).map(String::as_str).unwrap_or("?");
        let _ = writeln!(
            s,
            "  outcome: {}  method: {}  backend: {}  adapter: {}",
            get("outcome"),
            get("method"),
            get("backend"),
            get("adapter")
        );
        let _ = writeln!(
            s,
            "  steps: {}  simulated: {} s  wall: {} s  elements: {}",
            get("steps"),
            get("sim_time_s"),
            get("wall_time_s"),
            get("elements")
        );
        if get("outcome") != "succeeded" {
            let _ = writeln!(s, "  detail: {}", get("outcome_detail"));
        }
    }
    if let Some(scene) = file.metadata.get("scene") {
        let _ = writeln!(
            s,
            "  scene: {}",
            scene.get("name").map(String::as_str).unwrap_or("?")
        );
    }
    for (name, media, len) in &file.attachments {
        let _ = writeln!(s, "  attachment: {name} ({media}, {len} bytes)");
    }
    let _ = writeln!(s, "  topics:");
    for (topic, count) in &file.topics {
        let _ = writeln!(s, "    {topic:<32} {count} messages");
    }
    for (name, b) in &file.bodies {
        let (records, moved, speed, force) = b.figures();
        let _ = writeln!(
            s,
            "  body {name}: {records} records, moved up to {moved:.4e} m, peak speed {speed:.4e} \
             m/s, peak |force| {force:.4e} N"
        );
    }
    for p in file.probe_figures() {
        let _ = writeln!(
            s,
            "  probe {}: {} samples at {:.1} Hz, peak |p'| {:.4e} Pa, RMS {:.4e} Pa",
            p.name, p.samples, p.sample_rate, p.peak_pressure, p.rms_pressure
        );
        if !p.dominant.is_empty() {
            let list: Vec<String> = p
                .dominant
                .iter()
                .map(|d| format!("{:.2} Hz ({:.3e} Pa)", d.frequency, d.amplitude))
                .collect();
            let _ = writeln!(s, "    dominant frequencies: {}", list.join(", "));
        }
    }
    s
}

/// Draws each probe's pressure over time and its amplitude spectrum, and each line's
/// pressure over position (up to six frames spread over the run), into `dir` as SVG and PNG.
pub fn plot(file: &RunFile, dir: &Path) -> Result<Vec<std::path::PathBuf>, String> {
    use super::chart::{Chart, Series};
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let run = file.metadata.get("run");
    let field = |k: &str| run.and_then(|r| r.get(k)).map_or("?", |s| s.as_str());
    let scene = file
        .metadata
        .get("scene")
        .and_then(|s| s.get("name"))
        .map_or("run", |s| s.as_str());
    let caption = format!(
        "{scene}: {} on {} ({}), {}",
        field("method"),
        field("backend"),
        field("adapter"),
        field("outcome")
    );
    let mut written = Vec::new();
    for (name, s) in &file.probes {
        if s.t.len() < 2 {
            continue;
        }
        let signal = Chart {
            title: format!("Probe {name}: pressure over time"),
            x_label: "time (ms)".into(),
            y_label: "acoustic pressure p′ (Pa)".into(),
            x_log: false,
            y_log: false,
            series: vec![Series::line(
                name.clone(),
                s.t.iter()
                    .zip(&s.pressure)
                    .map(|(t, p)| (t * 1e3, *p))
                    .collect(),
            )],
            caption: caption.clone(),
            legend_left: false,
        };
        written.extend(signal.write(dir, &format!("probe-{}", super::file_name_part(name)))?);
        let rate = sample_rate(&s.t);
        let (bin, mags) = super::spectrum::amplitude_spectrum(&s.pressure, rate);
        let floor = mags.iter().cloned().fold(0.0, f64::max) * 1e-6;
        let pts: Vec<(f64, f64)> = mags
            .iter()
            .enumerate()
            .skip(1)
            .map(|(k, m)| (k as f64 * bin, m.max(floor)))
            .collect();
        if pts.iter().any(|p| p.1 > 0.0) {
            let spectrum = Chart {
                title: format!("Probe {name}: amplitude spectrum (Hann window)"),
                x_label: "frequency (Hz)".into(),
                y_label: "amplitude (Pa)".into(),
                x_log: false,
                y_log: true,
                series: vec![Series::line(name.clone(), pts)],
                caption: caption.clone(),
                legend_left: false,
            };
            written
                .extend(spectrum.write(dir, &format!("spectrum-{}", super::file_name_part(name)))?);
        }
    }
    for (name, frames) in &file.line_frames {
        if frames.is_empty() {
            continue;
        }
        let picks = 6.min(frames.len());
        let series = (0..picks)
            .map(|i| {
                let f = &frames[if picks == 1 {
                    0
                } else {
                    i * (frames.len() - 1) / (picks - 1)
                }];
                Series::line(
                    format!("t = {:.4} ms", f.t * 1e3),
                    f.distance
                        .iter()
                        .zip(&f.pressure)
                        .map(|(d, p)| (*d, *p))
                        .collect(),
                )
            })
            .collect();
        let chart = Chart {
            title: format!("Line {name}: pressure over position"),
            x_label: "distance along the line (m)".into(),
            y_label: "acoustic pressure p′ (Pa)".into(),
            x_log: false,
            y_log: false,
            series,
            caption: caption.clone(),
            legend_left: false,
        };
        written.extend(chart.write(dir, &format!("line-{}", super::file_name_part(name)))?);
    }
    Ok(written)
}

//! Repairs a run file that a killed process left unfinished. The recorder closes a chunk at
//! least every `mcap::FLUSH_INTERVAL`, but the file still ends in the chunk that was open,
//! its length field unwritten (all ones), and has no summary or footer. sphonic's own
//! reader stops at that chunk; standard readers (Python `mcap`, `@mcap/core`) do not: they
//! yield nothing, or throw.
//!
//! `repair` copies every record before that chunk (the schemas, channels and messages of
//! each complete chunk, the metadata and the attachments) into a new file with indexes,
//! summary and footer, adds the `run` metadata (what the caller knows of the run, such as
//! the outcome `interrupted` and why, and the steps, simulated time and probe samples the
//! copied messages hold), and replaces the file atomically (a temporary beside it, synced,
//! then renamed).

use mcap::read::{ChunkReader, LinearReader, Options};
use mcap::records::{Metadata, Record};
use mcap::{Attachment, WriteOptions};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// What `repair` kept of a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Repaired {
    /// Messages copied, and complete chunks they came from.
    pub messages: u64,
    pub chunks: u64,
    /// The file's size before and after, bytes.
    pub bytes_before: u64,
    pub bytes_after: u64,
    /// Why copying stopped: the damaged or unfinished record at the end.
    pub stopped_at: String,
}

fn err(path: &Path, what: &str, e: impl std::fmt::Display) -> String {
    format!("cannot repair {}: {what}: {e}", path.display())
}

/// Whether `bytes` is a complete MCAP file: its footer, and a summary it points to.
pub fn is_complete(bytes: &[u8]) -> bool {
    matches!(mcap::Summary::read(bytes), Ok(Some(_)))
}

/// Repairs the run file at `path` if it is unfinished (see the module docs); `run` is what
/// the caller knows of the run for its `run` metadata (`outcome` defaults to
/// `interrupted`). None when the file was complete already (it is left as it is).
pub fn repair(path: &Path, run: &BTreeMap<String, String>) -> Result<Option<Repaired>, String> {
    let bytes = std::fs::read(path).map_err(|e| err(path, "read", e))?;
    if is_complete(&bytes) {
        return Ok(None);
    }
    let mut records = LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| err(path, "not an MCAP file", e))?;
    let (profile, library) = match records.next() {
        Some(Ok(Record::Header(h))) => (h.profile, h.library),
        Some(Ok(other)) => {
            let first = format!("opcode {:#04x}, not the header", other.opcode());
            return Err(err(path, "first record", first));
        }
        Some(Err(e)) => return Err(err(path, "header", e)),
        None => return Err(err(path, "header", "the file is empty")),
    };
    let temp = path.with_extension("mcap.repairing");
    let copied = copy_into(
        path,
        &temp,
        records,
        profile,
        library,
        run,
        bytes.len() as u64,
    );
    if copied.is_err() {
        let _ = std::fs::remove_file(&temp);
    }
    let kept = copied?;
    std::fs::rename(&temp, path).map_err(|e| err(path, "replace", e))?;
    if let Some(dir) = path.parent().and_then(|d| File::open(d).ok()) {
        let _ = dir.sync_all();
    }
    Ok(Some(kept))
}

/// Copies the records after the header into a new file at `temp`, synced (see `repair`).
fn copy_into(
    path: &Path,
    temp: &Path,
    records: LinearReader,
    profile: String,
    library: String,
    run: &BTreeMap<String, String>,
    bytes_before: u64,
) -> Result<Repaired, String> {
    let file = File::create(temp).map_err(|e| err(path, "create", e))?;
    let mut writer = WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile(profile)
        .library(library)
        .chunk_size(Some(1 << 20))
        .create(BufWriter::new(file))
        .map_err(|e| err(path, "create", e))?;
    let mut kept = Repaired {
        messages: 0,
        chunks: 0,
        bytes_before,
        bytes_after: 0,
        stopped_at: "the end of the file".into(),
    };
    let mut has_run = false;
    // The last /diagnostics message (step, t) and the probe samples (frames of the first
    // probe channel), for the `run` metadata.
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut last_diagnostics: Option<Vec<u8>> = None;
    let mut first_probe: Option<u16> = None;
    let mut probe_samples = 0u64;
    // Copies one record (outside or inside a chunk); false at the end of the data.
    let mut copy = |writer: &mut mcap::Writer<BufWriter<File>>,
                    record: Record,
                    kept: &mut Repaired|
     -> Result<bool, String> {
        match record {
            Record::Schema { header, data } => {
                writer
                    .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                    .map_err(|e| err(path, "schema", e))?;
            }
            Record::Channel(c) => {
                if first_probe.is_none() && c.topic.starts_with("/probes/") {
                    first_probe = Some(c.id);
                }
                topics.insert(c.id, c.topic.clone());
                writer
                    .add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(|e| err(path, "channel", e))?;
            }
            Record::Message { header, data } => {
                if first_probe == Some(header.channel_id) {
                    probe_samples += 1;
                }
                if topics.get(&header.channel_id).map(String::as_str) == Some("/diagnostics") {
                    last_diagnostics = Some(data.to_vec());
                }
                writer
                    .write_to_known_channel(&header, &data)
                    .map_err(|e| err(path, "message", e))?;
                kept.messages += 1;
            }
            Record::Metadata(m) => {
                has_run |= m.name == "run";
                writer
                    .write_metadata(&m)
                    .map_err(|e| err(path, "metadata", e))?;
            }
            Record::Attachment { header, data, .. } => {
                writer
                    .attach(&Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })
                    .map_err(|e| err(path, "attachment", e))?;
            }
            Record::DataEnd(_) | Record::Footer(_) => return Ok(false),
            // Indexes, statistics and summary offsets: the writer makes its own.
            _ => {}
        }
        Ok(true)
    };
    'records: for record in records {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                kept.stopped_at = format!("an unfinished record ({e})");
                break;
            }
        };
        if let Record::Chunk { header, data } = record {
            // A chunk is copied whole or not at all.
            let inner: Result<Vec<Record>, _> =
                ChunkReader::new(header, &data).and_then(|r| r.collect::<Result<Vec<_>, _>>());
            match inner {
                Ok(inner) => {
                    for r in inner {
                        copy(&mut writer, r, &mut kept)?;
                    }
                    kept.chunks += 1;
                }
                Err(e) => {
                    kept.stopped_at = format!("a damaged chunk ({e})");
                    break 'records;
                }
            }
        } else if !copy(&mut writer, record, &mut kept)? {
            break;
        }
    }
    if !has_run {
        let mut meta = run.clone();
        let mut put = |k: &str, v: String| {
            meta.entry(k.to_string()).or_insert(v);
        };
        put("sphonic_version", env!("CARGO_PKG_VERSION").into());
        put("outcome", "interrupted".into());
        let diagnostics: Option<serde_json::Value> = last_diagnostics
            .as_deref()
            .and_then(|d| serde_json::from_slice(d).ok());
        if let Some(d) = &diagnostics {
            put("steps", d["step"].as_u64().unwrap_or(0).to_string());
            put(
                "sim_time_s",
                format!("{:e}", d["t"].as_f64().unwrap_or(0.0)),
            );
            // Steps over the rate at the last diagnostics, where the caller had no wall time.
            let (steps, rate) = (d["step"].as_f64(), d["steps_per_second"].as_f64());
            if let (Some(steps), Some(rate)) = (steps, rate.filter(|r| *r > 0.0)) {
                put("wall_time_s", format!("{:.6}", steps / rate));
            }
        }
        put("probe_samples", probe_samples.to_string());
        put(
            "repaired",
            format!(
                "the process stopped mid-run: {} messages of {} complete chunks kept, \
                 copying stopped at {}",
                kept.messages, kept.chunks, kept.stopped_at
            ),
        );
        writer
            .write_metadata(&Metadata {
                name: "run".into(),
                metadata: meta,
            })
            .map_err(|e| err(path, "metadata", e))?;
    }
    writer.finish().map_err(|e| err(path, "finish", e))?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| err(path, "flush", e.error().to_string()))?;
    file.sync_all().map_err(|e| err(path, "sync", e))?;
    kept.bytes_after = file.metadata().map(|m| m.len()).unwrap_or(0);
    Ok(kept)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::MessageHeader;
    use std::io::Write;

    /// A file as a killed recorder leaves it: `closed` chunks of 10 messages each closed,
    /// then an open chunk whose length field was never written.
    fn killed_file(dir: &Path, closed: u64) -> std::path::PathBuf {
        let path = dir.join("run.mcap");
        let complete = dir.join("complete.mcap");
        let mut w = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(File::create(&complete).unwrap()))
            .unwrap();
        let mut scene = BTreeMap::new();
        scene.insert("json".to_string(), "{}".to_string());
        w.write_metadata(&Metadata {
            name: "scene".into(),
            metadata: scene,
        })
        .unwrap();
        let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let ch = w
            .add_channel(schema, "/probes/a", "json", &BTreeMap::new())
            .unwrap();
        let mut sequence = 0;
        let mut write = |w: &mut mcap::Writer<BufWriter<File>>| {
            for _ in 0..10 {
                let t = sequence * 1000;
                let header = MessageHeader {
                    channel_id: ch,
                    sequence: sequence as u32,
                    log_time: t,
                    publish_time: t,
                };
                w.write_to_known_channel(&header, format!("{{\"t\":{t}}}").as_bytes())
                    .unwrap();
                sequence += 1;
            }
        };
        for _ in 0..closed {
            write(&mut w);
            w.flush().unwrap();
        }
        // Where the file stood after the last closed chunk: cut it there, then append the
        // start of an open chunk (opcode, length all ones, part of a header).
        let mut inner = w.into_inner();
        inner.flush().unwrap();
        let len = inner.get_ref().metadata().unwrap().len();
        drop(inner);
        let mut bytes = std::fs::read(&complete).unwrap();
        bytes.truncate(len as usize);
        bytes.push(0x06);
        bytes.extend_from_slice(&u64::MAX.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 20]);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn an_unfinished_file_is_repaired_into_one_standard_readers_take() {
        let dir = tempfile::tempdir().unwrap();
        let path = killed_file(dir.path(), 3);
        let before = std::fs::read(&path).unwrap();
        assert!(!is_complete(&before));
        assert!(
            mcap::MessageStream::new(&before)
                .map(|s| s.collect::<Result<Vec<_>, _>>().is_err())
                .unwrap_or(true),
            "the strict reader should refuse the unfinished file"
        );
        let mut run = BTreeMap::new();
        run.insert(
            "outcome_detail".to_string(),
            "the server stopped".to_string(),
        );
        run.insert("backend".to_string(), "lumped".to_string());
        let kept = repair(&path, &run).unwrap().unwrap();
        println!("{kept:?}");
        assert_eq!((kept.messages, kept.chunks), (30, 3));
        let after = std::fs::read(&path).unwrap();
        assert!(is_complete(&after));
        let messages = mcap::MessageStream::new(&after)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap();
        assert_eq!(messages.len(), 30);
        assert!(messages.windows(2).all(|m| m[0].log_time < m[1].log_time));
        let summary = mcap::Summary::read(&after).unwrap().unwrap();
        let names: Vec<String> = summary
            .metadata_indexes
            .iter()
            .map(|i| mcap::read::metadata(&after, i).unwrap().name)
            .collect();
        assert_eq!(names, ["scene", "run"]);
        let run_meta = mcap::read::metadata(&after, &summary.metadata_indexes[1]).unwrap();
        let meta = &run_meta.metadata;
        assert_eq!(meta["outcome"], "interrupted");
        assert_eq!(meta["outcome_detail"], "the server stopped");
        assert_eq!(meta["backend"], "lumped");
        assert_eq!(meta["probe_samples"], "30");
        assert!(
            meta["repaired"].contains("30 messages of 3 complete chunks"),
            "{meta:?}"
        );
        // Not an MCAP file: an error naming it, and nothing left beside it.
        let junk = dir.path().join("junk.mcap");
        std::fs::write(&junk, b"not a run file at all").unwrap();
        let e = repair(&junk, &run).unwrap_err();
        assert!(e.contains("junk.mcap"), "{e}");
        assert!(!dir.path().join("junk.mcap.repairing").exists());
        // A complete file is left alone.
        assert_eq!(repair(&path, &run).unwrap(), None);
        assert_eq!(std::fs::read(&path).unwrap(), after);
    }
}

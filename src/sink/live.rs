//! Live probes: a run's probe samples kept in memory, in order, for any number of readers.
//!
//! The solver thread appends one frame per probe sample (each probe's reading encoded exactly
//! as its `/probes/<name>` MCAP message) and never waits for a reader: readers pull from the
//! log at their own pace, each with its own cursor, so a late reader gets everything from
//! frame 0 and a reconnecting one resumes at any frame with no gap and no duplicate. The
//! frame index is the sequence number.
//!
//! Frames live in fixed chunks of write-once slots: the writer fills a slot, then publishes
//! the new length (release); readers read slots below the length they see (acquire) without
//! a lock. The chunk list takes a lock only to grow, once per `CHUNK` frames. A `watch`
//! channel tells readers that the head moved.

use super::Sink;
use super::mcap::encode_probe;
use super::record::RunStart;
use crate::sim::ProbeFrame;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock, RwLock};
use tokio::sync::watch;

/// How far the log has got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Head {
    /// Frames recorded so far; the next frame gets this sequence number.
    pub frames: u64,
    /// No more frames will come.
    pub ended: bool,
}

/// One probe sample of every probe.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub seq: u64,
    pub t: f64,
    /// Per probe, in scene order: the JSON text of its MCAP message.
    pub probes: Vec<Arc<str>>,
}

/// Frames per chunk.
const CHUNK: usize = 1024;

type Slot = OnceLock<(f64, Vec<Arc<str>>)>;

fn new_chunk() -> Arc<[Slot]> {
    (0..CHUNK).map(|_| OnceLock::new()).collect()
}

/// Bytes one stored probe reading takes besides its text.
const PER_READING: usize = 16 + std::mem::size_of::<Arc<str>>();

fn frame_bytes(probes: &[Arc<str>]) -> usize {
    32 + probes.iter().map(|p| p.len() + PER_READING).sum::<usize>()
}

/// The in-memory log of one run's probe frames (one writer, any number of readers).
pub struct LiveLog {
    chunks: RwLock<Vec<Arc<[Slot]>>>,
    /// Published frames: every slot below it is filled.
    len: AtomicU64,
    ended: AtomicBool,
    head: watch::Sender<Head>,
    bytes: AtomicUsize,
}

impl Default for LiveLog {
    fn default() -> Self {
        LiveLog::new()
    }
}

impl LiveLog {
    pub fn new() -> LiveLog {
        LiveLog {
            chunks: RwLock::new(Vec::new()),
            len: AtomicU64::new(0),
            ended: AtomicBool::new(false),
            head: watch::Sender::new(Head::default()),
            bytes: AtomicUsize::new(0),
        }
    }

    /// A log of frames already recorded (a finished run read back from its file), ended.
    /// Frames are in scene probe order, like the live ones.
    pub fn from_frames(frames: Vec<(f64, Vec<Arc<str>>)>) -> LiveLog {
        let log = LiveLog::new();
        for (t, probes) in frames {
            log.push(t, probes);
        }
        log.end();
        log
    }

    fn chunk(&self, index: usize) -> Option<Arc<[Slot]>> {
        self.chunks
            .read()
            .expect("live log lock")
            .get(index)
            .cloned()
    }

    /// Appends one frame. Only one thread may push (the run's solver thread); it never
    /// waits for readers.
    pub fn push(&self, t: f64, probes: Vec<Arc<str>>) {
        self.bytes
            .fetch_add(frame_bytes(&probes), Ordering::Relaxed);
        let n = self.len.load(Ordering::Relaxed);
        let (c, i) = (n as usize / CHUNK, n as usize % CHUNK);
        let chunk = match self.chunk(c) {
            Some(chunk) => chunk,
            None => {
                let chunk = new_chunk();
                self.chunks
                    .write()
                    .expect("live log lock")
                    .push(chunk.clone());
                chunk
            }
        };
        if chunk[i].set((t, probes)).is_err() {
            debug_assert!(false, "live log slot {n} written twice");
            return;
        }
        self.len.store(n + 1, Ordering::Release);
        self.head.send_modify(|h| h.frames = n + 1);
    }

    /// Marks the log complete: readers drain it and finish.
    pub fn end(&self) {
        self.ended.store(true, Ordering::Release);
        self.head.send_modify(|h| h.ended = true);
    }

    pub fn head(&self) -> Head {
        // Ended first: a reader that sees `ended` also sees every frame before it.
        let ended = self.ended.load(Ordering::Acquire);
        Head {
            frames: self.len.load(Ordering::Acquire),
            ended,
        }
    }

    /// A receiver that wakes when the head moves.
    pub fn subscribe(&self) -> watch::Receiver<Head> {
        self.head.subscribe()
    }

    /// Up to `max` frames with sequence numbers ≥ `from` that `keep(seq)` accepts, in order,
    /// and the sequence number to read from next.
    pub fn read(&self, from: u64, max: usize, keep: impl Fn(u64) -> bool) -> (Vec<Frame>, u64) {
        let len = self.len.load(Ordering::Acquire);
        let mut out = Vec::new();
        let mut seq = from;
        let mut current: Option<(usize, Arc<[Slot]>)> = None;
        while seq < len && out.len() < max {
            if keep(seq) {
                let c = seq as usize / CHUNK;
                if current.as_ref().is_none_or(|(k, _)| *k != c) {
                    current = self.chunk(c).map(|chunk| (c, chunk));
                }
                let Some((t, probes)) = current
                    .as_ref()
                    .and_then(|(_, chunk)| chunk[seq as usize % CHUNK].get())
                else {
                    break;
                };
                out.push(Frame {
                    seq,
                    t: *t,
                    probes: probes.clone(),
                });
            }
            seq += 1;
        }
        (out, seq)
    }

    /// Bytes the log holds, roughly.
    pub fn bytes(&self) -> usize {
        self.bytes.load(Ordering::Relaxed)
    }
}

/// Feeds a run's probe frames into a [`LiveLog`].
pub struct LiveSink {
    log: Arc<LiveLog>,
    dims: usize,
    buf: Vec<u8>,
}

impl LiveSink {
    pub fn new(log: Arc<LiveLog>) -> LiveSink {
        LiveSink {
            log,
            dims: 1,
            buf: Vec::with_capacity(256),
        }
    }
}

impl Sink for LiveSink {
    fn begin(&mut self, start: &RunStart) -> Result<(), String> {
        self.dims = start.info.dims;
        Ok(())
    }

    fn probes(&mut self, frame: &ProbeFrame) -> Result<(), String> {
        let mut probes = Vec::with_capacity(frame.values.len());
        for v in &frame.values {
            self.buf.clear();
            encode_probe(&mut self.buf, frame.time, v, self.dims)
                .map_err(|e| format!("live probes: {e}"))?;
            probes.push(Arc::from(
                std::str::from_utf8(&self.buf).expect("JSON is UTF-8"),
            ));
        }
        self.log.push(frame.time, probes);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(seq: u64) -> Vec<Arc<str>> {
        vec![Arc::from(format!("{{\"t\":{seq}}}").as_str())]
    }

    #[test]
    fn readers_resume_anywhere_without_gap_or_duplicate() {
        let log = LiveLog::new();
        for s in 0..(2 * CHUNK as u64 + 10) {
            log.push(s as f64, frame(s));
        }
        let (a, next) = log.read(0, 4, |_| true);
        assert_eq!(a.iter().map(|f| f.seq).collect::<Vec<_>>(), [0, 1, 2, 3]);
        let (b, next) = log.read(next, 100, |_| true);
        assert_eq!(b.first().map(|f| f.seq), Some(4));
        assert_eq!(next, 104);
        let (even, _) = log.read(3, 3, |s| s % 2 == 0);
        assert_eq!(even.iter().map(|f| f.seq).collect::<Vec<_>>(), [4, 6, 8]);
        // Across chunk boundaries, every frame once, in order, with its own payload.
        let (all, next) = log.read(0, usize::MAX, |_| true);
        assert_eq!(next, 2 * CHUNK as u64 + 10);
        for (k, f) in all.iter().enumerate() {
            assert_eq!(
                (f.seq, f.t, &*f.probes[0]),
                (k as u64, k as f64, &*frame(k as u64)[0])
            );
        }
        assert_eq!(log.head().frames, 2 * CHUNK as u64 + 10);
        assert!(!log.head().ended);
        log.end();
        assert!(log.head().ended);
    }
}

//! Live probes: a run's probe samples kept in memory, in order, for any number of readers.
//!
//! The solver thread appends one frame per probe sample (each probe's reading encoded exactly
//! as its `/probes/<name>` MCAP message) and never waits for a reader: readers pull from the
//! log at their own pace, each with its own cursor, so a late reader gets everything from
//! frame 0 and a reconnecting one resumes at any frame with no gap and no duplicate. The
//! frame index is the sequence number. Writers and readers meet only in a short lock; a
//! `watch` channel tells readers that the head moved.

use super::Sink;
use super::mcap::encode_probe;
use crate::run::RunStart;
use crate::sim::ProbeFrame;
use std::sync::{Arc, RwLock};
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

#[derive(Default)]
struct Inner {
    probe_names: Vec<String>,
    frames: Vec<(f64, Vec<Arc<str>>)>,
}

/// The in-memory log of one run's probe frames.
pub struct LiveLog {
    inner: RwLock<Inner>,
    head: watch::Sender<Head>,
}

impl Default for LiveLog {
    fn default() -> Self {
        LiveLog::new()
    }
}

impl LiveLog {
    pub fn new() -> LiveLog {
        LiveLog {
            inner: RwLock::new(Inner::default()),
            head: watch::Sender::new(Head::default()),
        }
    }

    /// A log of frames already recorded (a finished run read back from its file), ended.
    pub fn from_frames(probe_names: Vec<String>, frames: Vec<(f64, Vec<Arc<str>>)>) -> LiveLog {
        let n = frames.len() as u64;
        let log = LiveLog {
            inner: RwLock::new(Inner {
                probe_names,
                frames,
            }),
            head: watch::Sender::new(Head::default()),
        };
        log.head.send_replace(Head {
            frames: n,
            ended: true,
        });
        log
    }

    pub fn set_probe_names(&self, names: Vec<String>) {
        self.inner.write().expect("live log lock").probe_names = names;
    }

    pub fn probe_names(&self) -> Vec<String> {
        self.inner
            .read()
            .expect("live log lock")
            .probe_names
            .clone()
    }

    /// Appends one frame; never blocks on readers.
    pub fn push(&self, t: f64, probes: Vec<Arc<str>>) {
        let frames = {
            let mut inner = self.inner.write().expect("live log lock");
            inner.frames.push((t, probes));
            inner.frames.len() as u64
        };
        self.head.send_modify(|h| h.frames = frames);
    }

    /// Marks the log complete: readers drain it and finish.
    pub fn end(&self) {
        self.head.send_modify(|h| h.ended = true);
    }

    pub fn head(&self) -> Head {
        *self.head.borrow()
    }

    /// A receiver that wakes when the head moves.
    pub fn subscribe(&self) -> watch::Receiver<Head> {
        self.head.subscribe()
    }

    /// Up to `max` frames with sequence numbers ≥ `from` that `keep(seq)` accepts, in order,
    /// and the sequence number to read from next.
    pub fn read(&self, from: u64, max: usize, keep: impl Fn(u64) -> bool) -> (Vec<Frame>, u64) {
        let inner = self.inner.read().expect("live log lock");
        let mut out = Vec::new();
        let mut seq = from;
        while (seq as usize) < inner.frames.len() && out.len() < max {
            if keep(seq) {
                let (t, probes) = &inner.frames[seq as usize];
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
        let inner = self.inner.read().expect("live log lock");
        inner
            .frames
            .iter()
            .map(|(_, p)| 8 + p.iter().map(|s| s.len() + 16).sum::<usize>())
            .sum()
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
        self.log.set_probe_names(
            start
                .scene
                .file
                .probes
                .iter()
                .map(|p| p.name.clone())
                .collect(),
        );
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
        for s in 0..10 {
            log.push(s as f64, frame(s));
        }
        let (a, next) = log.read(0, 4, |_| true);
        assert_eq!(a.iter().map(|f| f.seq).collect::<Vec<_>>(), [0, 1, 2, 3]);
        let (b, next) = log.read(next, 100, |_| true);
        assert_eq!(b.first().map(|f| f.seq), Some(4));
        assert_eq!(next, 10);
        let (even, _) = log.read(3, 100, |s| s % 2 == 0);
        assert_eq!(even.iter().map(|f| f.seq).collect::<Vec<_>>(), [4, 6, 8]);
        assert_eq!(log.head().frames, 10);
        assert!(!log.head().ended);
        log.end();
        assert!(log.head().ended);
    }
}

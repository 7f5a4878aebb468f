//! A sink that keeps everything in memory: for tests, studies and analysis code.

use super::Sink;
use super::record::{Diagnostics, RunSummary};
use crate::sim::{BodyState, LineFrame, ProbeFrame};

/// Everything a run produced.
#[derive(Debug, Default, Clone)]
pub struct MemorySink {
    pub frames: Vec<ProbeFrame>,
    pub lines: Vec<Vec<LineFrame>>,
    pub diagnostics: Vec<Diagnostics>,
    /// The bodies' states at each /bodies record.
    pub bodies: Vec<Vec<BodyState>>,
    pub summary: Option<RunSummary>,
}

impl MemorySink {
    /// Times of the probe samples, s.
    pub fn times(&self) -> Vec<f64> {
        self.frames.iter().map(|f| f.time).collect()
    }

    /// Pressure series of probe `i`, Pa.
    pub fn pressure(&self, i: usize) -> Vec<f64> {
        self.frames.iter().map(|f| f.values[i].pressure).collect()
    }

    /// x-velocity series of probe `i`, m/s.
    pub fn velocity(&self, i: usize) -> Vec<f64> {
        self.frames
            .iter()
            .map(|f| f.values[i].velocity[0])
            .collect()
    }
}

impl Sink for MemorySink {
    fn probes(&mut self, frame: &ProbeFrame) -> Result<(), String> {
        self.frames.push(frame.clone());
        Ok(())
    }
    fn lines(&mut self, lines: &[LineFrame]) -> Result<(), String> {
        self.lines.push(lines.to_vec());
        Ok(())
    }
    fn diagnostics(&mut self, d: &Diagnostics) -> Result<(), String> {
        self.diagnostics.push(d.clone());
        Ok(())
    }
    fn bodies(&mut self, bodies: &[BodyState]) -> Result<(), String> {
        self.bodies.push(bodies.to_vec());
        Ok(())
    }
    fn finish(&mut self, summary: &RunSummary) -> Result<(), String> {
        self.summary = Some(summary.clone());
        Ok(())
    }
}

//! Where a run's output goes: the MCAP recorder, progress reporters, an in-memory recorder.
//!
//! Stage 4 of the data flow. The Runner calls every sink the same way; a sink that fails
//! returns a message, and the run ends as failed with what was recorded kept.

pub mod foxglove;
pub mod live;
pub mod mcap;
pub mod memory;
pub mod progress;
pub mod record;
pub mod repair;

use crate::sim::{BodyState, FieldFrame, LineFrame, ProbeFrame};
use record::{Diagnostics, Progress, RunStart, RunSummary};

/// Receives a run's output, in time order.
pub trait Sink {
    fn begin(&mut self, _start: &RunStart) -> Result<(), String> {
        Ok(())
    }
    fn probes(&mut self, _frame: &ProbeFrame) -> Result<(), String> {
        Ok(())
    }
    fn lines(&mut self, _lines: &[LineFrame]) -> Result<(), String> {
        Ok(())
    }
    fn diagnostics(&mut self, _d: &Diagnostics) -> Result<(), String> {
        Ok(())
    }
    fn field(&mut self, _frame: &FieldFrame) -> Result<(), String> {
        Ok(())
    }
    fn bodies(&mut self, _bodies: &[BodyState]) -> Result<(), String> {
        Ok(())
    }
    fn progress(&mut self, _p: &Progress) {}
    fn finish(&mut self, _summary: &RunSummary) -> Result<(), String> {
        Ok(())
    }
}

//! Progress on a terminal: an indicatif bar over simulated time, hidden when stderr is not
//! a terminal (CI logs and pipes get the summary only).

use super::Sink;
use super::record::{Progress, RunSummary};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Resolution of the bar: thousandths of the duration.
const TICKS: u64 = 1000;

pub struct ProgressBarSink {
    bar: ProgressBar,
}

impl ProgressBarSink {
    /// A bar on stderr, drawn only when stderr is a terminal.
    pub fn new(label: &str) -> Self {
        let bar = ProgressBar::with_draw_target(Some(TICKS), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:40}] {percent:>3}% {msg} (eta {eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        ProgressBarSink { bar }
    }
}

impl Sink for ProgressBarSink {
    fn progress(&mut self, p: &Progress) {
        self.bar
            .set_position((p.fraction * TICKS as f64).round() as u64);
        self.bar.set_message(format!(
            "t = {:.4e} / {:.4e} s, {} steps, {:.3e} steps/s",
            p.sim_time, p.duration, p.steps, p.steps_per_second
        ));
    }

    fn finish(&mut self, _summary: &RunSummary) -> Result<(), String> {
        self.bar.finish_and_clear();
        Ok(())
    }
}

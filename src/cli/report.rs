//! `sphonic report`: what a run file holds, as text, JSON, a chart or a WAV file.

use super::{EXIT_FAILED, EXIT_USAGE};
use sphonic::analysis::report::{RunFile, render};
use std::path::Path;
use std::process::ExitCode;

pub(crate) fn cmd_report(
    path: &Path,
    json: bool,
    plot: Option<&Path>,
    wav: Option<&Path>,
    normalize: bool,
) -> ExitCode {
    let file = match RunFile::read(path) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_USAGE);
        }
    };
    if json {
        let v = serde_json::json!({
            "metadata": file.metadata,
            "attachments": file.attachments,
            "topics": file.topics,
            "truncated": file.truncated,
            "probes": file.probe_figures(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&v).expect("serialisable")
        );
    } else {
        print!("{}", render(&file, path));
    }
    if let Some(dir) = plot {
        match sphonic::analysis::report::plot(&file, dir) {
            Ok(files) => eprintln!("plotted {} files into {}", files.len(), dir.display()),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_FAILED);
            }
        }
    }
    if let Some(dir) = wav {
        match sphonic::analysis::wav::write_probe_wavs(&file, dir, normalize) {
            Ok(files) => {
                for f in files {
                    eprintln!(
                        "wrote {} ({} samples at {} Hz, {} per Pa)",
                        f.path.display(),
                        f.samples,
                        f.sample_rate,
                        f.scale
                    );
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_FAILED);
            }
        }
    }
    ExitCode::SUCCESS
}

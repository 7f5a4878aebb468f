//! The commands behind `sphonic`'s subcommands, one module each; main.rs parses the
//! arguments and calls them. What they share: exit codes, loading a scene, writing a
//! study's outputs, the words for sizes.

pub(crate) mod bench;
pub(crate) mod check;
pub(crate) mod report;
pub(crate) mod run;
pub(crate) mod serve;
pub(crate) mod study;

/// Bytes in kB, MB or GB (`check`, `bench`, `study`).
pub(crate) use sphonic::math::human_bytes;
use sphonic::scene::{Scene, SceneError};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

pub(crate) const EXIT_USAGE: u8 = 1;
pub(crate) const EXIT_DIVERGED: u8 = 3;
pub(crate) const EXIT_FAILED: u8 = 4;
pub(crate) const EXIT_CANCELLED: u8 = 130;

/// Lists the files a study wrote, or says why it could not write them.
pub(crate) fn write_outputs(result: Result<Vec<PathBuf>, String>) -> ExitCode {
    match result {
        Ok(files) => {
            for f in files {
                println!("wrote {}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

pub(crate) fn load_scene(path: &Path) -> Result<Scene, ExitCode> {
    match Scene::load_file_or_bundled(path) {
        Ok(scene) => {
            for w in &scene.warnings {
                eprintln!("warning: {w}");
            }
            Ok(scene)
        }
        Err(e) => {
            let prefix = match &e {
                SceneError::Io { .. } => "error".to_string(),
                _ => format!("error: {} is not a valid scene", path.display()),
            };
            eprintln!("{prefix}\n{e}");
            Err(ExitCode::from(EXIT_USAGE))
        }
    }
}

/// "masses" → "mass", "particles" → "particle".
pub(crate) fn singular(plural: &str) -> &str {
    plural
        .strip_suffix("es")
        .filter(|s| s.ends_with("ss"))
        .or_else(|| plural.strip_suffix('s'))
        .unwrap_or(plural)
}

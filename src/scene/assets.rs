//! Files a scene names (WAV motions, meshes): beside a scene file, or, for a scene that
//! came as text (a request body, a bundled scene by name), only the bundled assets of
//! scenes/assets/, compiled in. Nothing else on the machine is reachable from a posted scene.

use std::borrow::Cow;
use std::path::Path;

/// (path as scenes name it, bytes) of every bundled asset.
pub const ASSETS: &[(&str, &[u8])] = &[
    (
        "assets/trough.stl",
        include_bytes!("../../scenes/assets/trough.stl"),
    ),
    (
        "assets/chirp.wav",
        include_bytes!("../../scenes/assets/chirp.wav"),
    ),
];

/// Where a scene's named files come from.
#[derive(Debug, Clone, Copy)]
pub enum Files<'a> {
    /// Paths are relative to the scene file's folder.
    Dir(&'a Path),
    /// The scene came as text: only bundled assets.
    Bundled,
}

impl Files<'_> {
    /// The bytes of `path`, or why they cannot be had; `instead` says what a text scene
    /// should send in place of a file.
    pub fn read(&self, path: &str, instead: &str) -> Result<Cow<'static, [u8]>, String> {
        match self {
            Files::Dir(dir) => {
                let full = dir.join(path);
                std::fs::read(&full)
                    .map(Cow::Owned)
                    .map_err(|e| format!("cannot read {}: {e}", full.display()))
            }
            Files::Bundled => ASSETS
                .iter()
                .find(|(name, _)| *name == path.trim_start_matches("./"))
                .map(|(_, bytes)| Cow::Borrowed(*bytes))
                .ok_or_else(|| {
                    let names: Vec<&str> = ASSETS.iter().map(|(n, _)| *n).collect();
                    format!(
                        "this scene came as text (a request body), so it can name only the \
                         bundled assets ({}), not {path:?}; {instead}",
                        names.join(", ")
                    )
                }),
        }
    }
}

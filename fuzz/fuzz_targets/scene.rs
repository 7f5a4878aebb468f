//! Fuzz target: scene text, TOML or JSON, through the parser and validation that
//! `sphonic run`, `sphonic check` and `POST /v1/runs` use (`Scene::parse`).
//!
//! The first byte picks the format (even: TOML, odd: JSON); the rest is the text. It checks:
//! - nothing panics, whatever the text (a panic is a crash libFuzzer keeps);
//! - an accepted scene round-trips: its `to_json()` (defaults filled in, what a run's `scene`
//!   metadata records) parses and validates again, to the same JSON;
//! - a refused scene says why: every field error names a message.
#![no_main]
#![allow(dead_code, unused_imports)]

// sphonic's own modules, compiled here as they are in the library (`crate::scene` and the
// others resolve to these).
#[path = "../../src/geometry.rs"]
mod geometry;
#[path = "../../src/math.rs"]
mod math;
#[path = "../../src/scene/mod.rs"]
mod scene;

use libfuzzer_sys::fuzz_target;
use scene::error::SceneError;
use scene::{Format, Scene};

fuzz_target!(|data: &[u8]| {
    let Some((&selector, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let format = if selector % 2 == 0 {
        Format::Toml
    } else {
        Format::Json
    };
    match Scene::parse(text, format) {
        Ok(scene) => {
            let json = scene.to_json();
            let again = Scene::parse(&json, Format::Json).unwrap_or_else(|e| {
                panic!("an accepted scene's JSON is refused: {e}\n--- JSON\n{json}")
            });
            assert_eq!(
                again.to_json(),
                json,
                "an accepted scene's JSON does not reparse to itself"
            );
        }
        Err(SceneError::Invalid(errors)) => {
            assert!(!errors.is_empty(), "a refused scene with no error");
            for e in &errors {
                assert!(!e.message.is_empty(), "an error with no message: {e:?}");
            }
        }
        Err(_) => {}
    }
});

//! WAV-driven motions: a scene file may drive a piston or a tube end with a WAV file's
//! samples (`motion = { kind = "wav", path = "cone.wav", gain = 0.01 }`). Loading the scene
//! file reads the WAV and puts its samples in the scene as a `table` motion, so everything
//! after loading (validation, solvers, the recorded scene) sees an ordinary table.

use super::assets::Files;
use super::error::FieldError;
use super::file::{ConstraintSpec, EndSpec, MotionSpec, SceneFile};

/// Most samples a WAV motion may have (about 3.5 min at 48 kHz).
pub const MAX_SAMPLES: usize = 10_000_000;

/// Replaces every `wav` motion of `file` by the table of its samples, reading paths from
/// `files`; each problem names the motion's field.
pub fn resolve(file: &mut SceneFile, files: Files) -> Vec<FieldError> {
    let mut errors = Vec::new();
    let mut motions: Vec<(String, &mut MotionSpec)> = Vec::new();
    if let Some(t) = file.tube.as_mut() {
        for (name, end) in [("left", &mut t.left), ("right", &mut t.right)] {
            if let EndSpec::Driven { motion } = end {
                motions.push((format!("tube.{name}.motion"), motion));
            }
        }
    }
    if let Some(p) = file.fdtd.as_mut().and_then(|s| s.piston.as_mut()) {
        motions.push(("fdtd.piston.motion".into(), &mut p.motion));
    }
    if let Some(s) = file.sph.as_mut() {
        if let Some(p) = s.piston.as_mut() {
            motions.push(("sph.piston.motion".into(), &mut p.motion));
        }
        for (i, b) in s.bodies.iter_mut().enumerate() {
            if let ConstraintSpec::Prescribed { motion, .. } = &mut b.constraint {
                motions.push((format!("sph.bodies[{i}].constraint.motion"), motion));
            }
        }
    }
    for (path, motion) in motions {
        let MotionSpec::Wav {
            path: wav,
            gain,
            start,
            channel,
        } = motion
        else {
            continue;
        };
        let bytes = files.read(wav, "give the samples as a `table` motion");
        match bytes.and_then(|b| read(&b, wav, *channel)) {
            Ok((rate, samples)) => {
                if !gain.is_finite() {
                    errors.push(FieldError::new(format!("{path}.gain"), "must be finite"));
                    continue;
                }
                if !start.is_finite() || *start < 0.0 {
                    errors.push(FieldError::new(
                        format!("{path}.start"),
                        format!("must be a finite number ≥ 0 s, got {start}"),
                    ));
                    continue;
                }
                let dt = 1.0 / rate as f64;
                let mut time: Vec<f64> =
                    (0..samples.len()).map(|k| *start + k as f64 * dt).collect();
                let mut velocity: Vec<f64> = samples.iter().map(|s| *gain * *s as f64).collect();
                // At rest after the last sample (a table holds its last value).
                time.push(*start + samples.len() as f64 * dt);
                velocity.push(0.0);
                *motion = MotionSpec::Table { time, velocity };
            }
            Err(why) => errors.push(FieldError::new(format!("{path}.path"), why)),
        }
    }
    errors
}

/// A WAV file's channel as samples in ±1: (rate, samples).
fn read(bytes: &[u8], shown: &str, channel: usize) -> Result<(u32, Vec<f32>), String> {
    let mut r = hound::WavReader::new(std::io::Cursor::new(bytes))
        .map_err(|e| format!("{shown} is not a readable WAV file: {e}"))?;
    let spec = r.spec();
    let channels = spec.channels as usize;
    if channel >= channels {
        return Err(format!(
            "{shown} has {channels} channel(s); channel {channel} does not exist (0 is the first)"
        ));
    }
    let frames = r.duration() as usize;
    if frames == 0 {
        return Err(format!("{shown} holds no samples"));
    }
    if frames > MAX_SAMPLES {
        return Err(format!(
            "{shown} holds {frames} samples per channel; at most {MAX_SAMPLES} are taken"
        ));
    }
    let bad = |e: hound::Error| format!("{shown}: {e}");
    let all: Vec<f32> = match spec.sample_format {
        hound::SampleFormat::Float => r.samples::<f32>().collect::<Result<_, _>>().map_err(bad)?,
        hound::SampleFormat::Int => {
            let full = (1u64 << (spec.bits_per_sample - 1)) as f32;
            r.samples::<i32>()
                .map(|s| s.map(|v| v as f32 / full))
                .collect::<Result<_, _>>()
                .map_err(bad)?
        }
    };
    let samples: Vec<f32> = all
        .iter()
        .skip(channel)
        .step_by(channels)
        .copied()
        .collect();
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        return Err(format!("{shown}: sample {i} is not a finite number"));
    }
    Ok((spec.sample_rate, samples))
}

//! Probe signals as WAV files, so a user can listen to a receiver: one mono file per probe
//! at the probe's sample rate, 32-bit float. By default the samples are the pressures in Pa
//! exactly as the run file holds them (rounded to float32, which the MCAP's JSON already
//! carries at more digits); `normalize` scales each file to a peak of 0.99 for listening and
//! reports the scale.

use super::report::RunFile;
use std::path::{Path, PathBuf};

/// One written file.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WavFile {
    pub probe: String,
    pub path: PathBuf,
    pub sample_rate: u32,
    pub samples: usize,
    /// Sample value per pascal (1 unless normalized).
    pub scale: f64,
}

/// The probe's sample rate as whole hertz, which WAV needs.
fn whole_rate(t: &[f64], probe: &str) -> Result<u32, String> {
    if t.len() < 2 {
        return Err(format!(
            "probe {probe:?}: fewer than two samples, nothing to play"
        ));
    }
    let rate = super::report::sample_rate(t);
    let whole = rate.round();
    if !(whole >= 1.0 && whole <= u32::MAX as f64) || (rate - whole).abs() > 1e-6 * rate {
        return Err(format!(
            "probe {probe:?}: its sample rate {rate} Hz is not a whole number of hertz, which \
             WAV needs; set output.sample_rate to one"
        ));
    }
    Ok(whole as u32)
}

/// One probe's samples as a WAV file in memory: (bytes, sample rate, scale). What
/// [`write_probe_wavs`] writes, and what the service's `GET /v1/runs/{id}/wav/{probe}` sends.
pub fn probe_wav(
    name: &str,
    series: &super::report::ProbeSeries,
    normalize: bool,
) -> Result<(Vec<u8>, u32, f64), String> {
    let sample_rate = whole_rate(&series.t, name)?;
    let peak = series.pressure.iter().fold(0.0f64, |m, p| m.max(p.abs()));
    let scale = if normalize && peak > 0.0 {
        0.99 / peak
    } else {
        1.0
    };
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate,
        bits_per_sample: 32,
        sample_format: hound::SampleFormat::Float,
    };
    let fail = |e: hound::Error| format!("probe {name:?}: {e}");
    let mut bytes = std::io::Cursor::new(Vec::with_capacity(44 + 4 * series.pressure.len()));
    let mut w = hound::WavWriter::new(&mut bytes, spec).map_err(fail)?;
    for p in &series.pressure {
        w.write_sample((p * scale) as f32).map_err(fail)?;
    }
    w.finalize().map_err(fail)?;
    Ok((bytes.into_inner(), sample_rate, scale))
}

/// Writes `dir/<probe>.wav` for every probe of the run.
pub fn write_probe_wavs(
    file: &RunFile,
    dir: &Path,
    normalize: bool,
) -> Result<Vec<WavFile>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut out = Vec::new();
    for (name, series) in &file.probes {
        let (bytes, sample_rate, scale) = probe_wav(name, series, normalize)?;
        let path = dir.join(format!("{}.wav", super::file_name_part(name)));
        std::fs::write(&path, bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        out.push(WavFile {
            probe: name.clone(),
            path,
            sample_rate,
            samples: series.pressure.len(),
            scale,
        });
    }
    Ok(out)
}

/// Reads a mono float WAV back: (sample rate, samples).
pub fn read_wav(path: &Path) -> Result<(u32, Vec<f32>), String> {
    let fail = |e: hound::Error| format!("{}: {e}", path.display());
    let mut r = hound::WavReader::open(path).map_err(fail)?;
    let rate = r.spec().sample_rate;
    let samples = r
        .samples::<f32>()
        .collect::<Result<Vec<_>, _>>()
        .map_err(fail)?;
    Ok((rate, samples))
}

//! Spectra of probe signals: dominant frequencies (Hann window, interpolated peaks) and the
//! amplitude of one chosen frequency.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use std::f64::consts::PI;

/// One spectral peak.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Peak {
    /// Hz, interpolated between bins.
    pub frequency: f64,
    /// Amplitude of a sine at that frequency, in the signal's unit (Hann-corrected).
    pub amplitude: f64,
}

/// Magnitude spectrum of a Hann-windowed, mean-removed signal: (bin width Hz, amplitudes).
pub fn amplitude_spectrum(signal: &[f64], sample_rate: f64) -> (f64, Vec<f64>) {
    let n = signal.len();
    if n < 4 {
        return (0.0, Vec::new());
    }
    let mean = signal.iter().sum::<f64>() / n as f64;
    let window = |i: usize| 0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos();
    let mut buf: Vec<Complex<f64>> = signal
        .iter()
        .enumerate()
        .map(|(i, &x)| Complex::new((x - mean) * window(i), 0.0))
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    // A sine of amplitude A gives |X| = A n / 4 under a Hann window.
    let scale = 4.0 / n as f64;
    let mags = buf[..n / 2 + 1].iter().map(|c| c.norm() * scale).collect();
    (sample_rate / n as f64, mags)
}

/// The `count` largest local maxima of the spectrum, strongest first. A peak's position and
/// amplitude are refined from the ratio of its bin to its larger neighbour, which for a Hann
/// window and a pure tone at k + δ is (1 + δ) / (2 − δ); the amplitude is then divided by the
/// window's response sinc(δ) / (1 − δ²).
pub fn dominant_frequencies(signal: &[f64], sample_rate: f64, count: usize) -> Vec<Peak> {
    let (df, mags) = amplitude_spectrum(signal, sample_rate);
    let mut peaks = Vec::new();
    for k in 1..mags.len().saturating_sub(1) {
        let (a, b, c) = (mags[k - 1], mags[k], mags[k + 1]);
        if b > a && b >= c && b > 0.0 {
            let (r, side) = if c >= a { (c / b, 1.0) } else { (a / b, -1.0) };
            let delta = side * ((2.0 * r - 1.0) / (1.0 + r)).clamp(0.0, 0.5);
            peaks.push(Peak {
                frequency: (k as f64 + delta) * df,
                amplitude: b / hann_response(delta),
            });
        }
    }
    peaks.sort_by(|x, y| y.amplitude.total_cmp(&x.amplitude));
    peaks.truncate(count);
    peaks
}

/// Response of a Hann window to a tone δ bins away from the bin centre (1 at δ = 0).
fn hann_response(delta: f64) -> f64 {
    if delta.abs() < 1e-9 {
        return 1.0;
    }
    let x = PI * delta;
    (x.sin() / x) / (1.0 - delta * delta)
}

/// Amplitude of the component at exactly `frequency`, by projection onto sin and cos over
/// the samples (use a window holding a whole number of periods for an exact answer).
pub fn tone_amplitude(signal: &[f64], sample_rate: f64, frequency: f64) -> f64 {
    let w = 2.0 * PI * frequency / sample_rate;
    let (mut s, mut c) = (0.0, 0.0);
    for (i, &x) in signal.iter().enumerate() {
        s += x * (w * i as f64).sin();
        c += x * (w * i as f64).cos();
    }
    2.0 * (s * s + c * c).sqrt() / signal.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: a synthetic two-tone signal, one tone half a bin off-centre; measure: peak
    /// frequency and amplitude; tolerance 0.1 % in frequency, 2 % (1 % off-centre) in amplitude.
    #[test]
    fn finds_two_tones() {
        let rate = 8000.0;
        let x: Vec<f64> = (0..8000)
            .map(|i| {
                let t = i as f64 / rate;
                2.0 * (2.0 * PI * 171.6 * t).sin() + 0.5 * (2.0 * PI * 1234.5 * t).sin()
            })
            .collect();
        let p = dominant_frequencies(&x, rate, 2);
        assert!((p[0].frequency - 171.6).abs() < 0.17, "{p:?}");
        assert!((p[0].amplitude - 2.0).abs() < 0.04, "{p:?}");
        assert!((p[1].frequency - 1234.5).abs() < 1.2, "{p:?}");
        assert!((p[1].amplitude - 0.5).abs() < 0.01, "{p:?}");
        // A half-bin offset is the worst case for the window; still within 1 %.
        assert!((p[1].amplitude - 0.5).abs() < 0.005, "{p:?}");
    }

    #[test]
    fn tone_amplitude_of_whole_periods_is_exact() {
        let rate = 10_000.0;
        let x: Vec<f64> = (0..1000)
            .map(|i| 0.3 * (2.0 * PI * 100.0 * i as f64 / rate + 0.7).sin())
            .collect();
        let a = tone_amplitude(&x, rate, 100.0);
        assert!((a - 0.3).abs() < 1e-12, "{a}");
    }
}

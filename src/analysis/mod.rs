//! Analysis of run output: spectra, analytic references, errors against them, run reports.
//!
//! Stage 5 of the data flow (after the sinks): everything here reads recorded signals, never
//! a solver's state.

pub mod absorbing;
pub mod chart;
pub mod choose;
pub mod dispersion;
pub mod matrix;
pub mod reference;
pub mod report;
pub mod reverberation;
pub mod spectrum;
pub mod stability;
pub mod study;
pub mod wav;

/// `name` made safe as part of a file name: ASCII letters, digits, '-' and '_' kept, every
/// other character '_'.
pub fn file_name_part(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Relative L2 error ‖a − b‖ / ‖b‖ of `a` against the reference `b`.
pub fn relative_l2(a: &[f64], b: &[f64]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        num += (x - y) * (x - y);
        den += y * y;
    }
    (num / den.max(f64::MIN_POSITIVE)).sqrt()
}

/// Root mean square.
pub fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Largest absolute value.
pub fn peak(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |m, v| m.max(v.abs()))
}

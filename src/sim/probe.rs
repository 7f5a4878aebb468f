//! What solvers report: probe values, line samples and health figures.

/// One probe's reading at one instant. `pressure` is acoustic (gauge) pressure p − p0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProbeValue {
    /// p − p0, Pa.
    pub pressure: f64,
    /// Density, kg/m³.
    pub density: f64,
    /// Velocity, m/s (components past the scene's dimension are 0).
    pub velocity: [f64; 3],
    /// Displacement of the medium from rest, m, where the method tracks it.
    pub displacement: Option<[f64; 3]>,
}

impl ProbeValue {
    /// Linear interpolation between two readings, `w` = 0 gives `a`, 1 gives `b`.
    pub fn lerp(a: &ProbeValue, b: &ProbeValue, w: f64) -> ProbeValue {
        let l = |x: f64, y: f64| x + (y - x) * w;
        let l3 = |x: [f64; 3], y: [f64; 3]| [l(x[0], y[0]), l(x[1], y[1]), l(x[2], y[2])];
        ProbeValue {
            pressure: l(a.pressure, b.pressure),
            density: l(a.density, b.density),
            velocity: l3(a.velocity, b.velocity),
            displacement: match (a.displacement, b.displacement) {
                (Some(x), Some(y)) => Some(l3(x, y)),
                _ => None,
            },
        }
    }

    pub fn is_finite(&self) -> bool {
        self.pressure.is_finite()
            && self.density.is_finite()
            && self.velocity.iter().all(|v| v.is_finite())
            && self
                .displacement
                .is_none_or(|d| d.iter().all(|v| v.is_finite()))
    }
}

/// Every probe's reading at one instant, in scene order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProbeFrame {
    /// s.
    pub time: f64,
    pub values: Vec<ProbeValue>,
}

impl ProbeFrame {
    pub fn with_probes(n: usize) -> Self {
        ProbeFrame {
            time: 0.0,
            values: vec![ProbeValue::default(); n],
        }
    }

    /// The frame at time `t` between `a` (earlier) and `b` (later), linear in time.
    pub fn interpolate(a: &ProbeFrame, b: &ProbeFrame, t: f64, out: &mut ProbeFrame) {
        let span = b.time - a.time;
        let w = if span > 0.0 {
            ((t - a.time) / span).clamp(0.0, 1.0)
        } else {
            1.0
        };
        out.time = t;
        out.values.clear();
        out.values.extend(
            a.values
                .iter()
                .zip(&b.values)
                .map(|(x, y)| ProbeValue::lerp(x, y, w)),
        );
    }

    /// Index of the first probe with a non-finite value.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.values.iter().position(|v| !v.is_finite())
    }
}

/// Samples along one scene line at one instant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LineFrame {
    /// s.
    pub time: f64,
    /// Sample points, m.
    pub positions: Vec<[f64; 3]>,
    /// Distance of each point from the line's start, m.
    pub distance: Vec<f64>,
    /// p − p0 at each point, Pa.
    pub pressure: Vec<f64>,
    /// Density at each point, kg/m³.
    pub density: Vec<f64>,
    /// Velocity at each point, m/s.
    pub velocity: Vec<[f64; 3]>,
}

impl LineFrame {
    /// Evenly spaced points from `from` to `to` (3-D, unused components 0).
    pub fn new(from: [f64; 3], to: [f64; 3], points: usize) -> Self {
        let n = points.max(2);
        let length =
            ((to[0] - from[0]).powi(2) + (to[1] - from[1]).powi(2) + (to[2] - from[2]).powi(2))
                .sqrt();
        let positions: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let w = i as f64 / (n - 1) as f64;
                [
                    from[0] + (to[0] - from[0]) * w,
                    from[1] + (to[1] - from[1]) * w,
                    from[2] + (to[2] - from[2]) * w,
                ]
            })
            .collect();
        let distance = (0..n).map(|i| length * i as f64 / (n - 1) as f64).collect();
        LineFrame {
            time: 0.0,
            positions,
            distance,
            pressure: vec![0.0; n],
            density: vec![0.0; n],
            velocity: vec![[0.0; 3]; n],
        }
    }

    pub fn is_finite(&self) -> bool {
        self.pressure.iter().all(|p| p.is_finite())
            && self
                .velocity
                .iter()
                .all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// A snapshot of every fluid particle (or grid cell) at one instant, in f32 as it is
/// recorded on /field.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FieldFrame {
    /// s.
    pub time: f64,
    /// m.
    pub positions: Vec<[f32; 3]>,
    /// p − p0, Pa.
    pub pressure: Vec<f32>,
    /// m/s.
    pub velocity: Vec<[f32; 3]>,
}

/// Energy, mass and range figures of a solver state.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Health {
    /// J.
    pub kinetic_energy: f64,
    /// Stored (potential or internal) energy relative to the rest state, J.
    pub stored_energy: f64,
    /// kg.
    pub mass: f64,
    /// Largest |p − p0|, Pa.
    pub max_abs_pressure: f64,
    /// Method-specific figures (name, value), e.g. the shortest spring relative to rest.
    pub figures: Vec<(&'static str, f64)>,
}

impl Health {
    pub fn total_energy(&self) -> f64 {
        self.kinetic_energy + self.stored_energy
    }
}

/// Converts a scene point (1 to 3 coordinates) to 3-D.
pub fn to3(coords: &[f64]) -> [f64; 3] {
    let mut p = [0.0; 3];
    for (dst, src) in p.iter_mut().zip(coords) {
        *dst = *src;
    }
    p
}

/// A body's state as recorded on `/bodies/<name>` (3 components whatever the dimension).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BodyState {
    pub name: String,
    pub time: f64,
    /// Centre of mass, m.
    pub position: [f64; 3],
    /// Unit quaternion x, y, z, w.
    pub orientation: [f64; 4],
    pub velocity: [f64; 3],
    pub angular_velocity: [f64; 3],
    /// The fluid's force, N, and torque about the centre of mass, N m.
    pub force: [f64; 3],
    pub torque: [f64; 3],
    pub mass: f64,
}

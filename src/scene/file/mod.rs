//! The scene file format, version 1: a serde mirror of what users write (TOML or JSON).
//!
//! Stage 1 of the data flow. These types say what may be written, with defaults; whether the
//! values make sense together is `validate`'s job. Every table rejects unknown keys (the
//! loader collects them all; the JSON Schema says `additionalProperties: false`).
//!
//! Units are SI everywhere: metres, seconds, pascals, kilograms, kelvin.

mod sph;

pub use sph::*;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The scene format version this build reads.
pub const SCENE_VERSION: u32 = 1;

/// A whole scene: what to simulate, how, for how long, and what to record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct SceneFile {
    /// Scene format version; must be 1.
    #[serde(deserialize_with = "crate::scene::schema::integral")]
    pub version: u32,
    /// Short name, used in summaries and the run record. Defaults to the file's stem.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Free text: what the scene shows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Numerical method.
    pub method: Method,
    /// Simulated time, s.
    pub duration: f64,
    /// The gas in the domain. Defaults to air at 20 °C.
    #[serde(default)]
    pub medium: MediumSpec,
    /// A 1-D tube (the geometry of the lumped mass model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tube: Option<TubeSpec>,
    /// Parameters of the lumped mass model (method = "lumped").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lumped: Option<LumpedSpec>,
    /// Parameters, domain and walls of an SPH scene (method = "sph").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sph: Option<SphSpec>,
    /// Grid, domain and time step of a linear-acoustics FDTD scene (method = "fdtd").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fdtd: Option<FdtdSpec>,
    /// Initial conditions and impulses, summed where they overlap.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub excitation: Vec<ExcitationSpec>,
    /// Pressure probes (fixed points in space).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeSpec>,
    /// Lines of sample points, recorded at `output.line_rate`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lines: Vec<LineSpec>,
    /// Recording rates.
    #[serde(default)]
    pub output: OutputSpec,
    /// The accuracy the user needs: `sphonic check` then finds the cheapest method,
    /// dimension and coarsest spacing that meet it (the spacing written is where it starts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accuracy: Option<AccuracySpec>,
}

/// An accuracy target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct AccuracySpec {
    /// Relative L2 error of the probes' pressure against the reference (analytic, or the
    /// FDTD twin on a fine grid), 0 < e < 1.
    pub relative_error: f64,
}

/// Numerical method: `lumped`, the 1-D lumped mass model (PHYSICS.md §1); `sph`, smoothed
/// particle hydrodynamics in 1, 2 or 3 dimensions (PHYSICS.md §2); `fdtd`, linear acoustics
/// on a staggered grid (the reference for the other two where sound is small).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Lumped,
    Sph,
    Fdtd,
}

impl Method {
    /// Every method, in the order the docs list them.
    pub const ALL: [Method; 3] = [Method::Lumped, Method::Sph, Method::Fdtd];

    pub fn as_str(self) -> &'static str {
        match self {
            Method::Lumped => "lumped",
            Method::Sph => "sph",
            Method::Fdtd => "fdtd",
        }
    }
}

/// The medium filling the domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MediumSpec {
    /// Ideal gas, p = (γ−1) ρ e (PHYSICS.md §2, Eq. 80).
    IdealGas {
        /// Ratio of specific heats.
        #[serde(default = "default_gamma")]
        gamma: f64,
        /// Ambient density, kg/m³.
        #[serde(default = "default_density")]
        density: f64,
        /// Ambient pressure, Pa.
        #[serde(default = "default_pressure")]
        pressure: f64,
    },
    /// A liquid by Tait/Cole (Eq. 81–82): p = p0 + B((ρ/ρ0)^γ − 1), B = ρ0 c0² / γ, with c0 at
    /// least ten times the fastest expected flow (weak compressibility). SPH only.
    Tait {
        /// Rest density ρ0, kg/m³.
        density: f64,
        /// Speed of sound c0 at rest, m/s.
        sound_speed: f64,
        /// Exponent γ.
        #[serde(default = "default_tait_gamma")]
        gamma: f64,
        /// Ambient pressure p0 at a free surface, Pa.
        #[serde(default = "default_pressure")]
        pressure: f64,
    },
}

fn default_tait_gamma() -> f64 {
    7.0
}

fn default_gamma() -> f64 {
    crate::math::air::GAMMA
}
fn default_density() -> f64 {
    crate::math::air::DENSITY
}
fn default_pressure() -> f64 {
    crate::math::air::PRESSURE
}

impl Default for MediumSpec {
    fn default() -> Self {
        MediumSpec::IdealGas {
            gamma: default_gamma(),
            density: default_density(),
            pressure: default_pressure(),
        }
    }
}

/// A straight tube along x from 0 to `length`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct TubeSpec {
    /// Length, m.
    pub length: f64,
    /// Cross-section, m². It scales forces but not pressures.
    #[serde(default = "default_area")]
    pub area: f64,
    /// The end at x = 0.
    pub left: EndSpec,
    /// The end at x = length.
    pub right: EndSpec,
}

fn default_area() -> f64 {
    1e-4
}

/// What closes a tube end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum EndSpec {
    /// Ambient pressure outside: p' = 0 at the end.
    Open {},
    /// A rigid wall: the end does not move.
    Closed {},
    /// A piston with prescribed motion.
    Driven {
        /// Velocity of the piston, positive into the tube.
        motion: MotionSpec,
    },
}

/// A prescribed velocity over time, positive into the domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MotionSpec {
    /// v(t) = velocity for t ≥ start + ramp (0 before start), reached along the smooth
    /// ramp v · (1 − cos(π (t − start) / ramp)) / 2. A sudden start (ramp = 0) excites every
    /// wavelength the discretisation has, and they ring behind the front.
    Constant {
        /// m/s.
        velocity: f64,
        /// s.
        #[serde(default)]
        start: f64,
        /// s.
        #[serde(default)]
        ramp: f64,
    },
    /// v(t) = amplitude · sin(2π f t + phase).
    Sine {
        /// Velocity amplitude, m/s.
        amplitude: f64,
        /// Hz.
        frequency: f64,
        /// rad.
        #[serde(default)]
        phase: f64,
    },
    /// Piecewise-linear velocity through the samples; held at the last value after the end.
    Table {
        /// Sample times, s, strictly increasing, the first at 0 or later.
        time: Vec<f64>,
        /// Velocities, m/s, one per time.
        velocity: Vec<f64>,
    },
    /// A loudspeaker cone: v(t) = gain × the WAV file's samples (full scale ±1), from
    /// `start`, at rest after the last sample. Only in scene files (the path is relative to
    /// the scene file); a loaded scene records the samples as a `table`.
    Wav {
        /// The WAV file (PCM integer or float, any rate).
        path: String,
        /// Velocity at full scale, m/s.
        gain: f64,
        /// When the first sample plays, s.
        #[serde(default)]
        start: f64,
        /// Channel to play (0 = the first).
        #[serde(default, deserialize_with = "crate::scene::schema::integral")]
        channel: usize,
    },
}

/// Parameters of the lumped mass model (PHYSICS.md §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct LumpedSpec {
    /// Number of mass points, both end points included (so `masses − 1` springs).
    #[serde(deserialize_with = "crate::scene::schema::integral")]
    pub masses: usize,
    /// Spring law.
    #[serde(default)]
    pub spring: SpringLaw,
    /// Damper in parallel with every spring, N·s/m.
    #[serde(default)]
    pub damping: f64,
    /// Time step as a fraction of Δx/c0 (stable below 1). Ignored when `dt` is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub courant: Option<f64>,
    /// Fixed time step, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
}

/// Spring law of the lumped mass model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SpringLaw {
    /// Linearised spring, F = p0 A − k (l − Δx) (Eq. 36).
    #[default]
    Linear,
    /// Adiabatic gas spring, F = p0 A (Δx / l)^γ (Eq. 35).
    Adiabatic,
}

/// An initial condition or impulse. Pressures become spring strains; in a tube held at both
/// ends the gas mass is fixed, so a profile is offset by its mean pressure there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ExcitationSpec {
    /// One spring shortened at t = 0 to hold the given acoustic pressure.
    Impulse {
        /// Position inside the tube, m.
        at: f64,
        /// Acoustic pressure in the shortened spring, Pa.
        pressure: f64,
    },
    /// A triangular initial pressure p'(x), at rest.
    Triangle {
        /// Centre, m.
        center: f64,
        /// Base width, m.
        width: f64,
        /// Peak acoustic pressure, Pa.
        amplitude: f64,
    },
    /// An initial pressure p'(x) interpolated linearly through samples, at rest; zero outside.
    PressureTable {
        /// Positions, m, strictly increasing.
        x: Vec<f64>,
        /// Acoustic pressure at each position, Pa.
        pressure: Vec<f64>,
    },
    /// A solitary wave p' = A sech²((x − x0)/w) travelling one way: its displacement and the
    /// velocity of a simple wave (Riemann invariant of the adiabatic gas).
    Solitary {
        /// Centre x0, m.
        center: f64,
        /// Width w, m. By default the width at which the lattice's dispersion balances the
        /// gas's nonlinearity (the KdV soliton of the discrete model), so the wave keeps its
        /// shape: w = Δx √(c0 (1 − C²) / (2 a A)), a = (γ+1) / (2 ρ0 c0), C the Courant number.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        width: Option<f64>,
        /// Peak acoustic pressure A, Pa.
        amplitude: f64,
        /// Direction of travel.
        #[serde(default)]
        direction: Direction,
    },
    /// SPH: a radial velocity pulse v = A (r/w) exp(−r²/w²) r̂ about `center` (the analogue
    /// of thesis Eq. 114/127: Cartesian components are products of Gaussians).
    RadialPulse {
        center: Point,
        /// Velocity scale A, m/s.
        amplitude: f64,
        /// Width w, m.
        width: f64,
    },
    /// SPH: a box [min, max) of the fluid given its own state (a shock tube's two sides).
    /// Unset fields keep what the particles had; particle masses follow the density.
    Region {
        min: Point,
        max: Point,
        /// kg/m³.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        density: Option<f64>,
        /// Absolute pressure, Pa.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pressure: Option<f64>,
        /// m/s, one component per dimension.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        velocity: Vec<f64>,
    },
    /// SPH: a gas whose temperature varies linearly along one axis from `from` (at the
    /// domain's lower face) to `to` (at the upper), at the ambient pressure: e ∝ T and
    /// ρ ∝ 1/T, so the speed of sound varies as √T (a temperature gradient bends sound).
    TemperatureGradient {
        /// 0 = x, 1 = y, 2 = z.
        #[serde(deserialize_with = "crate::scene::schema::integral")]
        axis: usize,
        /// K at the lower face.
        from: f64,
        /// K at the upper face.
        to: f64,
        /// K at which the medium has its stated density (20 °C by default).
        #[serde(default = "default_reference_temperature")]
        reference: f64,
    },
    /// SPH: an adiabatic pressure perturbation p' = A exp(−|x − c|²/w²), at rest.
    PressurePulse {
        center: Point,
        /// Peak acoustic pressure A, Pa.
        amplitude: f64,
        /// Width w, m.
        width: f64,
    },
    /// FDTD: a plane pulse p' = A exp(−((x − c)·n)²/w²) travelling one way along the unit
    /// vector n, its velocity u = p' n / (ρ0 c0) (the plane wave's impedance relation).
    PlanePulse {
        /// A point of the pulse's plane at t = 0 (it need not lie in the domain).
        center: Point,
        /// Direction of travel n, one component per dimension (normalised on use).
        direction: Vec<f64>,
        /// Peak acoustic pressure A, Pa.
        amplitude: f64,
        /// Width w, m.
        width: f64,
    },
}

/// Linear acoustics by finite differences in time and space (Yee's staggered grid): pressure
/// at cell centres, each velocity component on the cell faces normal to it, leapfrog in time.
/// The domain's faces are rigid walls unless `faces` says otherwise (an absorbing layer or an
/// impedance); a piston face is a prescribed normal velocity (the linearised piston: the face
/// does not move). Excitations: `radial-pulse`, `pressure-pulse`, `plane-pulse`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct FdtdSpec {
    /// Spatial dimension: 1, 2 or 3.
    #[serde(deserialize_with = "crate::scene::schema::integral")]
    pub dims: usize,
    /// Cell size Δx, m; the domain's extent must be a whole number of cells.
    pub spacing: f64,
    /// Courant number c0 Δt / Δx; stable up to 1/√dims. Ignored when `dt` is given.
    #[serde(default = "default_fdtd_courant")]
    pub courant: f64,
    /// Fixed time step, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// The box the grid fills.
    pub domain: BoxSpec,
    /// A face of the domain with a prescribed normal velocity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piston: Option<PistonSpec>,
    /// What each face does to sound reaching it: rigid (the default), absorbing (open space)
    /// or an impedance (a real wall).
    #[serde(default, skip_serializing_if = "FacesSpec::is_default")]
    pub faces: FacesSpec,
}

fn default_fdtd_courant() -> f64 {
    0.5
}

/// The condition of each face of a domain; `default` for the faces not named.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
#[schemars(deny_unknown_fields)]
pub struct FacesSpec {
    #[serde(default)]
    pub default: FaceSpec,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_min: Option<FaceSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_max: Option<FaceSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_min: Option<FaceSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_max: Option<FaceSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_min: Option<FaceSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_max: Option<FaceSpec>,
}

impl FacesSpec {
    pub fn is_default(&self) -> bool {
        *self == FacesSpec::default()
    }

    /// Every condition the scene holds: `default`'s and each named face's.
    pub fn conditions_mut(&mut self) -> impl Iterator<Item = &mut FaceSpec> {
        std::iter::once(&mut self.default).chain(
            [
                &mut self.x_min,
                &mut self.x_max,
                &mut self.y_min,
                &mut self.y_max,
                &mut self.z_min,
                &mut self.z_max,
            ]
            .into_iter()
            .flatten(),
        )
    }

    /// The condition of `face`, and whether the scene named it (else it is `default`'s).
    pub fn of(&self, face: Face) -> (&FaceSpec, bool) {
        let named = match face {
            Face::XMin => &self.x_min,
            Face::XMax => &self.x_max,
            Face::YMin => &self.y_min,
            Face::YMax => &self.y_max,
            Face::ZMin => &self.z_min,
            Face::ZMax => &self.z_max,
        };
        match named {
            Some(f) => (f, true),
            None => (&self.default, false),
        }
    }
}

/// What a face does to sound reaching it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FaceSpec {
    /// u·n = 0: everything is reflected.
    #[default]
    Rigid,
    /// Open space. Its damping grows as σ(ξ) = σmax (ξ/L)^order with the depth ξ into a
    /// layer L deep, σmax = (order + 1) c0 ln(1/reflection) / (2 L), so that a wave crossing
    /// the layer and back at normal incidence comes out `reflection` times as strong (in the
    /// continuum; the discretisation adds its own, measured in `sphonic study absorbing`).
    /// FDTD: a perfectly matched layer (Berenger's split field) outside the domain, ending
    /// in a rigid wall. SPH: a damping zone inside the domain, the last L of it before the
    /// face's wall, as a split-field PML: a fluid particle there damps at the rate σ its
    /// velocity's component normal to the face and the part of its density deviation that
    /// this component's divergence made (its energy following along the adiabat), so that
    /// the zone is matched at oblique incidence too; the particles keep their mass and the
    /// wall its model.
    Absorbing {
        /// Depth L of the layer, m (FDTD: rounded up to whole cells). FDTD on the
        /// defaults: 10 cells reflect −91 dB at normal incidence, −95 dB at 45° and −80 dB
        /// at 60°, 5 cells −65, −70 and −61 dB (relative to a rigid wall: a 2-D broadband
        /// pulse, `sphonic study absorbing`). SPH: see `sphonic study absorbing --method sph`.
        thickness: f64,
        /// Grading exponent of σ, 1 to 4.
        #[serde(default = "default_layer_order")]
        order: f64,
        /// The layer's round-trip reflection at normal incidence in the continuum, 0 < R0 < 1.
        #[serde(default = "default_layer_reflection")]
        reflection: f64,
    },
    /// A locally reacting wall: p = Z u·n, Z real. Give `impedance` (Z, Pa·s/m) or
    /// `absorption` (the random-incidence absorption coefficient α of room acoustics, from
    /// which Z is solved by Paris' formula, taking the root Z > 1.56 ρ0 c0); a plane wave at
    /// incidence θ is reflected by R = (Z cos θ − ρ0 c0) / (Z cos θ + ρ0 c0). SPH: on a
    /// first-principle wall only, whose continuity and energy terms then take the wall's
    /// normal velocity u·n = p′/Z from each particle's own pressure (the plane stays put).
    Impedance {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        impedance: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        absorption: Option<f64>,
    },
}

fn default_layer_order() -> f64 {
    3.0
}

fn default_layer_reflection() -> f64 {
    1e-6
}

/// A solid box of boundary particles inside the domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub min: Point,
    pub max: Point,
    /// dynamic or adami (mirror models apply to the domain's faces only).
    #[serde(default)]
    pub model: WallModel,
}

/// A moving face of the domain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct PistonSpec {
    pub face: Face,
    /// Velocity of the face, positive into the domain.
    pub motion: MotionSpec,
}

fn default_reference_temperature() -> f64 {
    293.15
}

/// Direction of travel along the tube.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Towards +x.
    #[default]
    Right,
    /// Towards −x.
    Left,
}

/// A point: a number in 1-D, or an array of coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum Point {
    Scalar(f64),
    Coords(Vec<f64>),
}

impl<'de> Deserialize<'de> for Point {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct PointVisitor;
        impl<'de> serde::de::Visitor<'de> for PointVisitor {
            type Value = Point;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a position: a number (m) or an array of 1 to 3 numbers (m)")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Point, E> {
                Ok(Point::Scalar(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Point, E> {
                Ok(Point::Scalar(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Point, E> {
                Ok(Point::Scalar(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Point, A::Error> {
                let mut coords = Vec::new();
                while let Some(x) = seq.next_element::<f64>()? {
                    coords.push(x);
                }
                Ok(Point::Coords(coords))
            }
        }
        d.deserialize_any(PointVisitor)
    }
}

impl Point {
    pub fn coords(&self) -> Vec<f64> {
        match self {
            Point::Scalar(x) => vec![*x],
            Point::Coords(c) => c.clone(),
        }
    }
}

/// A probe: pressure, velocity and density at a fixed point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Unique name; the MCAP topic is `/probes/<name>`.
    pub name: String,
    /// Position, m.
    pub at: Point,
}

/// A straight line of evenly spaced sample points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct LineSpec {
    /// Unique name; the MCAP topic is `/lines/<name>`.
    pub name: String,
    /// Start point, m.
    pub from: Point,
    /// End point, m.
    pub to: Point,
    /// Number of points, at least 2.
    #[serde(
        default = "default_line_points",
        deserialize_with = "crate::scene::schema::integral"
    )]
    pub points: usize,
}

fn default_line_points() -> usize {
    200
}

/// How often things are recorded, each independent of the solver's time step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct OutputSpec {
    /// Probe sample rate, Hz.
    #[serde(default = "default_sample_rate")]
    pub sample_rate: f64,
    /// Line snapshots per second of simulated time, Hz.
    #[serde(default = "default_line_rate")]
    pub line_rate: f64,
    /// Diagnostics records per second of simulated time, Hz.
    #[serde(default = "default_diagnostics_rate")]
    pub diagnostics_rate: f64,
    /// Particle snapshots on /field per second of simulated time, Hz (off when absent:
    /// snapshots are large).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_rate: Option<f64>,
    /// Rigid bodies' poses and wrenches on /bodies per second of simulated time, Hz.
    #[serde(default = "default_body_rate")]
    pub body_rate: f64,
}

fn default_sample_rate() -> f64 {
    20_000.0
}
fn default_line_rate() -> f64 {
    1_000.0
}
fn default_diagnostics_rate() -> f64 {
    1_000.0
}
fn default_body_rate() -> f64 {
    2_000.0
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            sample_rate: default_sample_rate(),
            line_rate: default_line_rate(),
            diagnostics_rate: default_diagnostics_rate(),
            field_rate: None,
            body_rate: default_body_rate(),
        }
    }
}

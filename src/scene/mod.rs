//! Scenes: the file format (`file`), its validation (`validate`) and the validated `Scene`.
//!
//! Stage 1 of the data flow: scene file (TOML/JSON) → `Scene`, validated, in SI units, every
//! error naming its field.

pub mod assets;
pub mod bundled;
pub mod error;
pub mod file;
pub mod mesh;
pub mod schema;
pub mod validate;
pub mod wav;

pub use error::{FieldError, SceneError};
pub use file::*;
pub use schema::json_schema;

use std::path::Path;

/// Equation of state of a medium.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EosKind {
    /// p = (γ−1) ρ e.
    IdealGas,
    /// p = p0 + B((ρ/ρ0)^γ − 1).
    Tait,
}

/// The medium a scene is filled with, with its derived constants (PHYSICS.md §0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Medium {
    pub eos: EosKind,
    pub gamma: f64,
    /// Ambient density ρ0, kg/m³.
    pub density: f64,
    /// Ambient pressure p0, Pa.
    pub pressure: f64,
    /// c0 = √(γ p0 / ρ0), m/s.
    pub sound_speed: f64,
}

impl Medium {
    /// Tait's B = ρ0 c0² / γ, Pa (0 for a gas).
    pub fn tait_b(&self) -> f64 {
        match self.eos {
            EosKind::Tait => self.density * self.sound_speed * self.sound_speed / self.gamma,
            EosKind::IdealGas => 0.0,
        }
    }

    /// Density on the medium's isentrope (adiabat or Tait curve) through absolute pressure p.
    pub fn density_at(&self, p: f64) -> f64 {
        match self.eos {
            EosKind::IdealGas => self.density * (p / self.pressure).powf(1.0 / self.gamma),
            EosKind::Tait => {
                self.density
                    * ((p - self.pressure) / self.tait_b() + 1.0)
                        .max(1e-12)
                        .powf(1.0 / self.gamma)
            }
        }
    }

    /// Absolute pressure of a state (ρ, e) on the medium's equation of state: the ideal gas
    /// (Eq. 80) or Tait's (Eq. 81–82; e plays no part).
    pub fn pressure(&self, rho: f64, e: f64) -> f64 {
        match self.eos {
            EosKind::IdealGas => (self.gamma - 1.0) * rho * e,
            EosKind::Tait => {
                self.pressure + self.tait_b() * ((rho / self.density).powf(self.gamma) - 1.0)
            }
        }
    }

    /// Characteristic impedance Z0 = ρ0 c0, kg/(m² s).
    pub fn impedance(&self) -> f64 {
        self.density * self.sound_speed
    }
}

/// Lumped-model parameters with the time step resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LumpedParams {
    pub masses: usize,
    pub spring: SpringLaw,
    pub damping: f64,
    /// Time step, s.
    pub dt: f64,
    /// Rest length of one spring, m.
    pub dx: f64,
    /// c0 dt / dx.
    pub courant: f64,
}

/// SPH parameters derived from the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SphParams {
    pub dims: usize,
    /// h = kappa · spacing, m.
    pub smoothing_length: f64,
    /// Kernel support radius (2h, or 3h for the Gaussian), m.
    pub support: f64,
    /// Layers of dynamic boundary particles (support / spacing, rounded up).
    pub boundary_layers: usize,
    /// Lattice cells of the domain per axis.
    pub cells: Vec<usize>,
    pub fluid_particles: usize,
    /// Fluid plus the most boundary particles the walls can need.
    pub max_particles: usize,
    /// Nominal (CFL at rest, or fixed) time step, s.
    pub dt: f64,
    /// The media of `sph.media`, in order.
    pub media: Vec<Medium>,
    /// The damping zones of `sph.faces`' absorbing faces.
    pub sponges: Vec<SpongeZone>,
    /// `sph.faces`' impedance faces (first-principle walls): (face, Z in Pa·s/m).
    pub impedances: Vec<(crate::scene::Face, f64)>,
}

/// A damping zone of SPH's fluid next to an absorbing face (`sph.faces`): the last `depth`
/// of the domain before `face`, a split-field PML. A fluid particle at depth ξ into it damps
/// at the rate σ(ξ) = sigma_max (ξ / depth)^order, 1/s, its velocity's component along the
/// face's axis and the part of ρ − ρ0 that this component's divergence made: each step
/// multiplies them by exp(−σ dt) (stage `sponge`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpongeZone {
    pub face: crate::scene::Face,
    /// Where the zone starts along the face's axis (σ = 0 there), m.
    pub start: f64,
    /// Its depth L, m: the face's plane lies at `start ± depth`.
    pub depth: f64,
    pub order: f64,
    pub sigma_max: f64,
}

impl SpongeZone {
    /// σ at coordinate `x` along the zone's axis, 1/s (0 outside the zone on the fluid's
    /// side; past the face it keeps the face's value).
    pub fn sigma(&self, x: f64) -> f64 {
        let into = if self.face.is_min() {
            self.start - x
        } else {
            x - self.start
        };
        if into <= 0.0 {
            return 0.0;
        }
        self.sigma_max * (into / self.depth).min(1.0).powf(self.order)
    }
}

/// FDTD parameters derived from the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct FdtdParams {
    pub dims: usize,
    /// Cell size, m.
    pub spacing: f64,
    /// Cells per axis (1 past `dims`).
    pub cells: [usize; 3],
    /// Time step, s.
    pub dt: f64,
    /// c0 dt / dx.
    pub courant: f64,
    /// What each face does, in `Face::ALL` order, resolved from `fdtd.faces` (and the piston).
    pub faces: [FdtdFace; 6],
}

/// A face of an FDTD grid as the solver runs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FdtdFace {
    /// u·n = 0, or the piston's velocity on the piston's face.
    Rigid,
    /// A split-field PML of `cells` cells outside the domain, σ(ξ) = sigma_max (ξ/L)^order
    /// (1/s) at depth ξ of its L = cells Δx, closed by a rigid wall.
    Layer {
        cells: usize,
        order: f64,
        sigma_max: f64,
    },
    /// p = Z u·n with Z in Pa·s/m.
    Impedance { impedance: f64 },
}

impl FdtdParams {
    /// Cells the solver updates: the domain's and its absorbing layers'.
    pub fn cell_count(&self) -> usize {
        self.grid().iter().product()
    }

    /// Cells of the domain's absorbing layers, per axis, at its min and max faces.
    pub fn layer_cells(&self) -> [[usize; 2]; 3] {
        Self::layers_of(self.dims, &self.faces)
    }

    fn layers_of(dims: usize, faces: &[FdtdFace; 6]) -> [[usize; 2]; 3] {
        std::array::from_fn(|a| {
            [true, false].map(|min| match faces[Face::of(a, min) as usize] {
                FdtdFace::Layer { cells, .. } if a < dims => cells,
                _ => 0,
            })
        })
    }

    /// Cells per axis of the whole grid of a domain of `cells` with `faces`: the domain's
    /// plus its layers' (validation sizes a grid with it before the parameters exist).
    pub fn grid_of(dims: usize, cells: [usize; 3], faces: &[FdtdFace; 6]) -> [usize; 3] {
        let layers = Self::layers_of(dims, faces);
        std::array::from_fn(|a| cells[a] + layers[a][0] + layers[a][1])
    }

    /// Cells a rigid box would need to keep every absorbing face's reflection out of the
    /// domain for `duration`: each such face moved out by c0 duration / 2 (the domain's cells
    /// plus the extensions; what the layers save is the difference from `cell_count`).
    pub fn rigid_equivalent_cells(&self, duration: f64, sound_speed: f64) -> f64 {
        let reach = (0.5 * sound_speed * duration / self.spacing).ceil();
        let layers = self.layer_cells();
        (0..3)
            .map(|a| {
                let absorbing = layers[a].iter().filter(|&&n| n > 0).count();
                self.cells[a] as f64 + absorbing as f64 * reach
            })
            .product()
    }

    /// Cells per axis of the whole grid: the domain's plus its layers'.
    pub fn grid(&self) -> [usize; 3] {
        Self::grid_of(self.dims, self.cells, &self.faces)
    }
}

/// The original text of a scene, kept to attach to the run file.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSource {
    pub file_name: String,
    pub media_type: &'static str,
    pub text: String,
}

/// A validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    pub medium: Medium,
    /// Resolved parameters when `method = "lumped"`.
    pub lumped: Option<LumpedParams>,
    /// Resolved parameters when `method = "sph"`.
    pub sph: Option<SphParams>,
    /// Resolved parameters when `method = "fdtd"`.
    pub fdtd: Option<FdtdParams>,
    /// Things that are allowed but probably not what the user meant.
    pub warnings: Vec<String>,
    /// The original text, when the scene came from text.
    pub source: Option<SceneSource>,
    /// The scene as parsed (all defaults filled in).
    pub file: SceneFile,
}

/// Input format of a scene text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Toml,
    Json,
}

impl Format {
    fn name(self) -> &'static str {
        match self {
            Format::Toml => "TOML",
            Format::Json => "JSON",
        }
    }
    fn media_type(self) -> &'static str {
        match self {
            Format::Toml => "application/toml",
            Format::Json => "application/json",
        }
    }
}

impl Scene {
    /// Reads and validates a scene file; `.json` files are JSON, everything else TOML.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let format = match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => Format::Json,
            _ => Format::Toml,
        };
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("scene");
        let file_name = path
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("scene")
            .to_string();
        let dir = path.parent().unwrap_or(Path::new("."));
        Scene::parse_named(&text, format, stem, &file_name, Some(dir))
    }

    /// Loads a scene file, or, when `arg` names no file, the bundled scene of that name
    /// (`sphonic run lumped-open-tube`).
    pub fn load_file_or_bundled(arg: &Path) -> Result<Scene, SceneError> {
        if !arg.exists() {
            if let Some(text) = arg.to_str().and_then(bundled::find) {
                let name = arg.to_str().unwrap_or("scene").trim_end_matches(".toml");
                return Scene::parse_named(text, Format::Toml, name, &format!("{name}.toml"), None);
            }
            return Err(SceneError::Io {
                path: arg.display().to_string(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!(
                        "no such file, and no bundled scene of that name (bundled: {})",
                        bundled::names().join(", ")
                    ),
                ),
            });
        }
        Scene::load(arg)
    }

    /// Parses and validates scene text.
    pub fn parse(text: &str, format: Format) -> Result<Scene, SceneError> {
        let ext = if format == Format::Json {
            "json"
        } else {
            "toml"
        };
        Scene::parse_named(text, format, "scene", &format!("scene.{ext}"), None)
    }

    fn parse_named(
        text: &str,
        format: Format,
        fallback_name: &str,
        file_name: &str,
        dir: Option<&Path>,
    ) -> Result<Scene, SceneError> {
        let (mut file, mut errors) = parse_file(text, format)?;
        // A scene file may name WAV and mesh files beside it; a text only bundled assets.
        let files = dir.map_or(assets::Files::Bundled, assets::Files::Dir);
        errors.extend(wav::resolve(&mut file, files));
        errors.extend(mesh::resolve(&mut file, files));
        // Unknown keys and invalid values are reported together.
        let mut scene = match validate::validate(file, fallback_name) {
            Ok(scene) if errors.is_empty() => {
                // Valid, and within the schema too (what serde lets through, such as a
                // variant's `kind` given as its index, is refused there).
                let refused = schema::schema_errors(&as_json(text, format)?);
                if !refused.is_empty() {
                    return Err(SceneError::Invalid(refused));
                }
                scene
            }
            Ok(_) => return Err(SceneError::Invalid(errors)),
            Err(invalid) => {
                errors.extend(invalid);
                return Err(SceneError::Invalid(errors));
            }
        };
        scene.source = Some(SceneSource {
            file_name: file_name.to_string(),
            media_type: format.media_type(),
            text: text.to_string(),
        });
        Ok(scene)
    }

    /// The validated scene as JSON, defaults filled in (what the `scene` metadata records).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.file).expect("a scene always serialises")
    }

    pub fn method(&self) -> Method {
        self.file.method
    }

    pub fn duration(&self) -> f64 {
        self.file.duration
    }
}

/// Scene text as a JSON value, for the schema (it parsed once already).
fn as_json(text: &str, format: Format) -> Result<serde_json::Value, SceneError> {
    let value = match format {
        Format::Json => serde_json::from_str(text).map_err(|e| e.to_string()),
        Format::Toml => toml::from_str(text).map_err(|e| e.to_string()),
    };
    value.map_err(|message| SceneError::Syntax {
        format: format.name(),
        line: None,
        column: None,
        path: None,
        message,
    })
}

/// Parses text into a `SceneFile` and the list of unknown keys it held. Syntax and type
/// errors stop the parse (the first one, with its line, column and field).
pub fn parse_file(text: &str, format: Format) -> Result<(SceneFile, Vec<FieldError>), SceneError> {
    let mut unknown = Vec::new();
    let result = match format {
        Format::Toml => {
            let de = toml::de::Deserializer::parse(text).map_err(|e| toml_error(text, &e, None))?;
            let mut on_unknown = |p: serde_ignored::Path| unknown.push(ignored_path(&p));
            let de = serde_ignored::Deserializer::new(de, &mut on_unknown);
            serde_path_to_error::deserialize::<_, SceneFile>(de).map_err(|e| {
                let path = e.path().to_string();
                toml_error(text, e.inner(), Some(path))
            })
        }
        Format::Json => {
            let mut de = serde_json::Deserializer::from_str(text);
            let mut on_unknown = |p: serde_ignored::Path| unknown.push(ignored_path(&p));
            let de = serde_ignored::Deserializer::new(&mut de, &mut on_unknown);
            serde_path_to_error::deserialize::<_, SceneFile>(de).map_err(|e| {
                let path = e.path().to_string();
                let inner = e.into_inner();
                SceneError::Syntax {
                    format: Format::Json.name(),
                    line: Some(inner.line()).filter(|&l| l > 0),
                    column: Some(inner.column()).filter(|&c| c > 0),
                    path: Some(path).filter(|p| p != "."),
                    message: strip_json_location(&inner.to_string()),
                }
            })
        }
    };
    let file = result?;
    Ok((
        file,
        unknown
            .into_iter()
            .map(|p| FieldError::new(p, "unknown key (check its spelling and the scene schema)"))
            .collect(),
    ))
}

fn toml_error(text: &str, e: &toml::de::Error, path: Option<String>) -> SceneError {
    let (line, column) = match e.span() {
        Some(span) => {
            let (l, c) = error::line_column(text, span.start);
            (Some(l), Some(c))
        }
        None => (None, None),
    };
    SceneError::Syntax {
        format: Format::Toml.name(),
        line,
        column,
        path: path.filter(|p| p != "."),
        message: e.message().trim().to_string(),
    }
}

fn strip_json_location(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(i) => message[..i].to_string(),
        None => message.to_string(),
    }
}

/// `probes[1].at` from serde_ignored's path.
fn ignored_path(path: &serde_ignored::Path) -> String {
    use serde_ignored::Path as P;
    match path {
        P::Root => String::new(),
        P::Seq { parent, index } => format!("{}[{index}]", ignored_path(parent)),
        P::Map { parent, key } => {
            let parent = ignored_path(parent);
            if parent.is_empty() {
                key.clone()
            } else {
                format!("{parent}.{key}")
            }
        }
        P::Some { parent } | P::NewtypeStruct { parent } | P::NewtypeVariant { parent } => {
            ignored_path(parent)
        }
    }
}

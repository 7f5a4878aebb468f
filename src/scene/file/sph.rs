//! The SPH part of the scene format: particles (`SphSpec`), media regions, rigid bodies and
//! their constraints, kernels, density and pressure forms, integrators, stabilisation,
//! viscosity, and the walls per face (`WallsSpec`, `WallModel`, `Face`; FDTD scenes name
//! their faces and boxes with the same types).

use super::*;

/// SPH parameters (PHYSICS.md §2). The fluid fills `domain` on a square lattice of side
/// `spacing`; each face of the domain is a wall of the model `walls` gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct SphSpec {
    /// Spatial dimension: 1, 2 or 3. Model no more than the scene needs.
    #[serde(deserialize_with = "crate::scene::schema::integral")]
    pub dims: usize,
    /// Lattice spacing s, m.
    pub spacing: f64,
    /// Smoothing length h = kappa · s.
    #[serde(default = "default_kappa")]
    pub kappa: f64,
    /// Variable smoothing length (Eq. 92): each particle's h = kappa (m/ρ)^(1/d) from its
    /// density at the step's start, pairs use the mean h̄_ab, so a rarefied gas keeps its
    /// neighbours and a compressed one its resolution. Dynamic and mirror walls only. With a
    /// fixed h the particles within a kernel change with the compression, a nonlinearity
    /// of the scheme's own: a Mach 0.02 sine piston's second harmonic 14 % (kappa 1) to
    /// 66 % (kappa 1.3) below Fubini's, where a variable h is within 1.4 %. Unset,
    /// validation decides: on where a sine piston steepens within the domain (its far end
    /// at 0.1 of the shock distance or more) and the walls take a variable h, else off; the
    /// run's recorded scene says which.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variable_h: Option<bool>,
    #[serde(default)]
    pub kernel: KernelKind,
    #[serde(default)]
    pub density: DensityMode,
    /// Pressure in the momentum equation: gauge (p − p0, Eq. 126) or absolute.
    #[serde(default)]
    pub pressure: PressureMode,
    /// Monaghan artificial viscosity (Eq. 70); 0 and 0 turn it off.
    #[serde(default)]
    pub viscosity: ViscositySpec,
    /// XSPH factor ε (Eq. 84), 0 ..= 1.
    #[serde(default)]
    pub xsph: f64,
    /// A stabilising term of the inviscid equations for long acoustic runs (PHYSICS.md §6):
    /// density diffusion (δ-SPH) or a Riemann solver in the pair terms. Beyond the thesis.
    #[serde(default, skip_serializing_if = "Stabilisation::is_none")]
    pub stabilisation: Stabilisation,
    /// Time integration: the staggered leapfrog (the default for gases) or the thesis'
    /// predictor (the default for liquids).
    #[serde(default)]
    pub integrator: Integrator,
    /// Fixed time step, s. Without it, dt follows the CFL condition (Eq. 88–89).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Courant factor C of the CFL time step.
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Body force, m/s², one component per dimension.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gravity: Vec<f64>,
    /// The box the fluid fills.
    pub domain: BoxSpec,
    /// Wall model of each face of the domain.
    #[serde(default)]
    pub walls: WallsSpec,
    /// What each face does to sound reaching it beyond its wall model: rigid (the default),
    /// absorbing (a damping zone of the domain's own particles next to the face, a
    /// split-field PML that takes the sound out before the wall reflects it: open space), or
    /// an impedance (a first-principle wall whose normal velocity follows the pressure).
    #[serde(default, skip_serializing_if = "FacesSpec::is_default")]
    pub faces: FacesSpec,
    /// A face of the domain that moves as prescribed (a piston).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub piston: Option<PistonSpec>,
    /// Boxes the fluid fills (the whole domain when none are given); the rest is empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fill: Vec<BoxSpec>,
    /// Solid boxes inside the domain, filled with boundary particles of the given model.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleSpec>,
    /// Spheres (discs in 2-D) the fluid fills as well as the `fill` boxes (a droplet).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fill_spheres: Vec<SphereSpec>,
    /// Rigid bodies: boundary particles that move as one body under the fluid's forces,
    /// gravity and their constraint (PHYSICS.md §2 "Fluid–structure interaction").
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<BodySpec>,
    /// Boxes of the fluid that hold another medium than the scene's (a helium layer, a
    /// water pool under air). Each particle carries its medium; the first box holding a
    /// particle's start position decides, the scene's `medium` fills the rest. All media
    /// rest at the scene medium's ambient pressure.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub media: Vec<MediumRegionSpec>,
}

impl SphSpec {
    /// Whether the run uses a variable h (`variable_h` as validation resolved it).
    pub fn variable_h(&self) -> bool {
        self.variable_h == Some(true)
    }
}

/// A box of the fluid with its own medium.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct MediumRegionSpec {
    /// Lower corner, m.
    pub min: Point,
    /// Upper corner, m (the box is [min, max)).
    pub max: Point,
    /// The medium of the particles that start in the box.
    pub medium: MediumSpec,
}

/// A sphere (a disc in 2-D, a segment in 1-D).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct SphereSpec {
    /// Centre, m.
    pub center: Point,
    /// Radius, m.
    pub radius: f64,
}

/// A rigid body of boundary particles. Its mass and inertia come from its shape and
/// `density` unless `mass` (and `inertia`) are given. The fluid's force on it is the sum of
/// the reactions of its boundary particles (Newton's third law); it moves by Newton–Euler
/// with a unit quaternion, kicked and drifted with the fluid's leapfrog. Bodies meet the
/// domain's walls and each other only through the fluid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct BodySpec {
    /// Unique name; MCAP topics `/bodies/<name>` and `/bodies/<name>/wrench`.
    pub name: String,
    pub shape: ShapeSpec,
    /// Material density, kg/m³ (a 2-D body is a slab one metre deep, a 1-D body one square
    /// metre in cross-section).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    /// Mass, kg (per metre of depth in 2-D, per m² of cross-section in 1-D); overrides the
    /// one `density` gives.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Inertia tensor about the centre of mass, kg m², in the scene's axes: 3 numbers (the
    /// diagonal) or 9 (row by row); 2-D takes 1 number (about z). From the shape when absent.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inertia: Vec<f64>,
    /// Initial velocity of the centre of mass, m/s, one component per dimension.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub velocity: Vec<f64>,
    /// Initial angular velocity, rad/s: 3 components in 3-D, 1 (about z) in 2-D.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub angular_velocity: Vec<f64>,
    /// How the body may move.
    #[serde(default)]
    pub constraint: ConstraintSpec,
    /// Wall model of the body's particles: dynamic, adami or lennard-jones.
    #[serde(default)]
    pub model: WallModel,
}

/// A body's geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ShapeSpec {
    /// An axis-aligned box.
    Box { min: Point, max: Point },
    /// A sphere (disc in 2-D, segment in 1-D).
    Sphere { center: Point, radius: f64 },
    /// A closed triangle mesh from an STL (binary or ASCII) or OBJ file, 3-D only; the path
    /// is relative to the scene file (or names a bundled asset). Loading the scene reads it
    /// into a `triangles` shape, so the recorded scene holds the geometry itself.
    Mesh {
        path: String,
        /// Factor on the file's coordinates (0.001 for a file in millimetres).
        #[serde(default = "default_scale")]
        scale: f64,
        /// Added to the scaled coordinates, m.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        offset: Vec<f64>,
    },
    /// A closed triangle mesh given inline, 3-D only: vertices in m, triangles as vertex
    /// indices, counter-clockwise seen from outside (normals outward).
    Triangles {
        vertices: Vec<[f64; 3]>,
        #[serde(deserialize_with = "crate::scene::schema::integral_triangles")]
        triangles: Vec<[usize; 3]>,
    },
}

impl BodySpec {
    /// The body's mass for a shape of `volume` (m³): `mass` when given, else density ×
    /// volume; none for a prescribed or fixed body given neither.
    pub fn mass_for(&self, volume: f64) -> Option<f64> {
        self.mass.or(self.density.map(|d| d * volume))
    }
}

impl Default for ConstraintSpec {
    fn default() -> Self {
        ConstraintSpec::Free { spring: None }
    }
}

fn default_scale() -> f64 {
    1.0
}

/// A linear spring (and dashpot) to ground.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct SpringSpec {
    /// N/m (N m/rad on a pivot).
    pub stiffness: f64,
    /// N s/m (N m s/rad on a pivot).
    #[serde(default)]
    pub damping: f64,
}

/// How a body may move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ConstraintSpec {
    /// Translation and rotation (6 degrees of freedom in 3-D, 3 in 2-D, 1 in 1-D); a
    /// spring pulls the centre of mass back to where it started.
    Free {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        spring: Option<SpringSpec>,
    },
    /// Held in place (the force on it is still recorded).
    Fixed,
    /// Translation along `axis` only, with an optional spring to the start.
    Slider {
        /// Direction, one component per dimension (normalised).
        axis: Vec<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        spring: Option<SpringSpec>,
    },
    /// Rotation about the line through `pivot` along `axis` (z in 2-D, where `axis` is
    /// left out), with an optional torsional spring to the start angle.
    Pivot {
        pivot: Point,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        axis: Vec<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        spring: Option<SpringSpec>,
    },
    /// Translation along `axis` with the prescribed velocity `motion` (a loudspeaker cone,
    /// a vibrating plate); the fluid does not push it back.
    Prescribed { axis: Vec<f64>, motion: MotionSpec },
}

fn default_kappa() -> f64 {
    1.3
}
fn default_cfl() -> f64 {
    0.3
}

/// An axis-aligned box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct BoxSpec {
    /// Lower corner, m.
    pub min: Point,
    /// Upper corner, m.
    pub max: Point,
}

/// Smoothing kernel (Eq. 90–91 and Wendland C2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum KernelKind {
    /// Cubic spline, support 2h.
    #[default]
    CubicSpline,
    /// Gaussian truncated at 3h, shifted to reach 0 there and renormalised.
    Gaussian,
    /// Wendland C2, support 2h.
    WendlandC2,
}

/// How density is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum DensityMode {
    /// Continuity equation (Eq. 64).
    #[default]
    Continuity,
    /// Summation (Eq. 63).
    Summation,
}

/// How the SPH state advances in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// `staggered` for a gas, `predictor` where any medium is a Tait liquid (the free-surface
    /// flows the thesis ran, and the DualSPHysics comparison, on its leapfrog). Validation
    /// resolves it: a scene's recorded copy names the integrator that ran.
    #[default]
    Auto,
    /// The thesis' leapfrog (Eq. 85–87): velocity, density and energy at half steps, the
    /// rates at t taking values predicted with the previous step's rates. One pass over the
    /// neighbours per step; without viscosity weakly unstable in 2-D and 3-D (a closed 2-D
    /// box's acoustic energy ×32 in 2000 steps at c0 dt/h = 0.3) and, later, in 1-D (a
    /// closed tube diverges by step 9202; the bundled piston at 20.5 ms).
    Predictor,
    /// Density and energy at whole steps with the positions, velocity at half steps (the
    /// staggering of a Yee grid): the force at t from ρ(t), e(t), the velocity kicked to
    /// t + dt/2, the positions drifted, then ρ and e advanced with the rates of that new
    /// velocity at the new positions. Two passes over the neighbours per step (~1.6× the
    /// cost); without viscosity the acoustic energy of the same box stays within 1 %.
    /// sph-cpu and sph-gpu. Beyond the thesis.
    Staggered,
}

/// A stabilising term added to, or replacing, the pair terms of the inviscid SPH equations
/// (PHYSICS.md §6). Each keeps the scheme conservative; none needs artificial viscosity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Stabilisation {
    /// The thesis' equations as they are.
    #[default]
    None,
    /// δ-SPH density diffusion (Molteni & Colagrossi 2009): continuity gains
    /// 2 δ h c0 Σ_b (ρ_a − ρ_b) (r_ab·∇_a W_ab)/(|r_ab|² + η²) V_b, a discrete Laplacian of ρ,
    /// and the energy p_a/ρ_a² times it, so the diffusion is isentropic (it changes ρ and e
    /// along the adiabat and makes no entropy). Its loss grows as k²: little on resolved
    /// sound, much at the grid scale.
    DeltaSph {
        /// δ, dimensionless (0.1 in the papers; ≥ 0).
        #[serde(default = "default_delta")]
        delta: f64,
        /// The density difference diffused: the plain one, or with the renormalised
        /// gradients taken out (Antuono et al. 2010) so a linear density field is not
        /// diffused.
        #[serde(default)]
        form: DeltaForm,
    },
    /// A linearised Riemann solver in each pair (Zhang, Hu & Adams 2017): momentum with
    /// the pair's star pressure P* = (P_a + P_b)/2 + β ρ̄ c̄ (U_a − U_b)/2, continuity and
    /// energy with the star velocity; β = min(η max(U_a − U_b, 0)/c̄, 1) limits the
    /// pressure dissipation to compression. The star velocity's pressure jump
    /// (P_a − P_b)/(2 ρ̄ c̄) diffuses the density, limited by the same β when
    /// `limit_density` is set.
    Riemann {
        /// η of the limiter (3 in the paper; ≥ 0).
        #[serde(default = "default_riemann_eta")]
        eta: f64,
        /// Limit the density diffusion too (beyond the paper).
        #[serde(default)]
        limit_density: bool,
    },
}

impl Stabilisation {
    pub fn is_none(&self) -> bool {
        *self == Stabilisation::None
    }
}

fn default_delta() -> f64 {
    0.1
}

fn default_riemann_eta() -> f64 {
    3.0
}

/// Which density difference δ-SPH diffuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum DeltaForm {
    /// ρ_a − ρ_b (Molteni & Colagrossi 2009).
    #[default]
    Molteni,
    /// ρ_a − ρ_b less ½(⟨∇ρ⟩_a + ⟨∇ρ⟩_b)·r_ab with renormalised gradients (Antuono et al.
    /// 2010): no diffusion of a linear field, so none of a resolved wave's slope.
    Antuono,
}

/// Which pressure enters the momentum equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PressureMode {
    /// `absolute` for a 1-D gas driven by a sine piston, at any amplitude (gauge pressure
    /// has no background to hold the lattice where p' < 0: at Mach 0.02 the fundamental is
    /// 32 % low at half the shock distance, absolute 0.3 %; over 135 ms in a closed 3 m tube
    /// gauge's probes are 0.75 (1 Pa) to 23 (Mach 0.005) relative L2 from the linear twin,
    /// absolute's 0.15 to 0.52, and on sph-gpu at 1 Pa 0.28, float32 rounding included),
    /// `gauge` otherwise (absolute pressure diverges in closed 2-D and 3-D boxes, and a
    /// narrow pulse in a closed tube loses more energy). Validation resolves it: a scene's
    /// recorded copy names the form that ran.
    #[default]
    Auto,
    /// p − p0 (Eq. 126): small numbers, the same forces where the support is full.
    Gauge,
    /// p itself.
    Absolute,
}

impl PressureMode {
    /// Whether the momentum equation takes the absolute pressure (else p − p0). `Auto`
    /// reaches the solvers only unresolved by validation, and counts as gauge.
    pub fn is_absolute(self) -> bool {
        self == PressureMode::Absolute
    }
}

/// Monaghan's artificial viscosity parameters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[schemars(deny_unknown_fields)]
pub struct ViscositySpec {
    #[serde(default)]
    pub alpha: f64,
    #[serde(default)]
    pub beta: f64,
}

/// Wall model of each face; `default` for faces not named.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
#[schemars(deny_unknown_fields)]
pub struct WallsSpec {
    #[serde(default)]
    pub default: WallModel,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_min: Option<WallModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_max: Option<WallModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_min: Option<WallModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_max: Option<WallModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_min: Option<WallModel>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_max: Option<WallModel>,
}

/// Boundary models (thesis 4.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum WallModel {
    /// Layers of boundary particles (4.7.1) that evolve density and energy but move only as
    /// prescribed, as thick as the kernel's support.
    #[default]
    Dynamic,
    /// Mirror particles (4.7.3), free slip: only single reflections, so corners lack support.
    Mirror,
    /// Mirror particles, no slip.
    MirrorNoSlip,
    /// Mirror particles with the corner images too (reflections in two or three faces), which
    /// fill the support the plain mirror leaves empty at corners (cf. thesis Fig. 6.16).
    MirrorCorner,
    /// A repulsive wall (thesis 4.7.2) in Lennard-Jones form along the wall normal:
    /// a = D [(r0/d)^12 − (r0/d)^4] / d for a fluid particle at distance d < r0 from the
    /// face, with r0 = half a spacing (the fluid's distance at rest) and D = c0². No
    /// particles stand beyond the face, so the kernel support is cut there (like a free
    /// surface) until the force pushes back.
    LennardJones,
    /// Monaghan's repulsive wall in normal-distance form (Monaghan & Kos 1999; Monaghan
    /// 2005 §5.8): a = A (1 − q) / √q along the normal for a fluid particle at distance
    /// d < 2h from the face, q = d / 2h, A = 0.01 c0² / h (a continuous wall: the
    /// tangential factor of discrete wall particles is 1). No particles beyond the face.
    Monaghan,
    /// The thesis' simplified first-principle boundary (4.7.5): the surface integral that
    /// standard SPH drops, evaluated over the flat face with the wall's pressure and density
    /// taken from the particle itself. With γ the part of the kernel inside the fluid and
    /// |∇γ| = ∫ W dS over the face (tabulated once), momentum gains 2 (p̃_a/ρ_a) ∇γ_a (the
    /// factor 2 matches the symmetric interior sum's truncation), continuity
    /// ρ_a (v_wall − v_a)·∇γ_a, energy (p_a/ρ_a)(v_wall − v_a)·∇γ_a; summation density divides
    /// by γ_a. No particles beyond the face. Where first-principle faces meet (edges,
    /// corners) γ and ∇γ are of the fluid's region, not of each face alone: the quadrant
    /// (octant) beyond them is counted once (beyond the thesis).
    FirstPrinciple,
    /// The first-principle boundary with its integrals taken over the lattice at rest
    /// instead of the continuum: |∇γ| is the normal part of Σ_b V_b ∇W_ab over a
    /// half-lattice and γ its Σ_b V_b W_ab, so a resting lattice feels no net wall force.
    /// Beyond the thesis.
    FirstPrincipleLattice,
    /// The first-principle boundary with the wall's continuum the particle's mirror image
    /// in velocity too, not only in pressure and density: its normal velocity is
    /// 2 v_wall − v_a, so continuity gains 2 ρ_a (v_wall − v_a)·∇γ_a and energy
    /// 2 (p_a/ρ_a)(v_wall − v_a)·∇γ_a, the same factor 2 as momentum. A resting wall then
    /// does no net work on the fluid (in the thesis' form, with factor 1, it does: a closed
    /// 2-D box grows a mode), and the continuum integrals' 1-D piston plateau error falls
    /// from −5.7 % to −0.1 % at κ 1.3. Beyond the thesis.
    FirstPrincipleMirrored,
    /// The mirrored first-principle boundary with the rest lattice's integrals. Beyond the
    /// thesis.
    FirstPrincipleLatticeMirrored,
    /// The generalised wall of Adami, Hu & Adams (2012): layers of wall particles whose
    /// pressure is extrapolated from the fluid each step (with the wall's acceleration and
    /// gravity), density from the adiabat; beyond the thesis.
    Adami,
}

impl WallModel {
    /// Walls without particles that act on the fluid through its distance to the face.
    pub fn is_face_force(self) -> bool {
        matches!(
            self,
            WallModel::LennardJones
                | WallModel::Monaghan
                | WallModel::FirstPrinciple
                | WallModel::FirstPrincipleLattice
                | WallModel::FirstPrincipleMirrored
                | WallModel::FirstPrincipleLatticeMirrored
        )
    }

    /// For the first-principle walls: which integrals they take and how the wall's
    /// velocity enters.
    pub fn first_principle(self) -> Option<FirstPrinciple> {
        let (lattice, mirrored) = match self {
            WallModel::FirstPrinciple => (false, false),
            WallModel::FirstPrincipleLattice => (true, false),
            WallModel::FirstPrincipleMirrored => (false, true),
            WallModel::FirstPrincipleLatticeMirrored => (true, true),
            _ => return None,
        };
        Some(FirstPrinciple { lattice, mirrored })
    }

    /// The model's name in a scene file.
    pub fn name(self) -> &'static str {
        match self {
            WallModel::Dynamic => "dynamic",
            WallModel::Mirror => "mirror",
            WallModel::MirrorNoSlip => "mirror-no-slip",
            WallModel::MirrorCorner => "mirror-corner",
            WallModel::LennardJones => "lennard-jones",
            WallModel::Monaghan => "monaghan",
            WallModel::FirstPrinciple => "first-principle",
            WallModel::FirstPrincipleLattice => "first-principle-lattice",
            WallModel::FirstPrincipleMirrored => "first-principle-mirrored",
            WallModel::FirstPrincipleLatticeMirrored => "first-principle-lattice-mirrored",
            WallModel::Adami => "adami",
        }
    }
}

/// The two choices a first-principle wall makes (`WallModel::first_principle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FirstPrinciple {
    /// Integrals over the rest lattice (else the continuum's).
    pub lattice: bool,
    /// The wall's normal velocity the particle's mirror image, 2 v_wall − v_a (else v_wall):
    /// the velocity terms of continuity and energy take the factor 2 momentum takes.
    pub mirrored: bool,
}

impl FirstPrinciple {
    /// The factor of the wall's velocity terms in continuity and energy.
    pub fn velocity_factor(self) -> f64 {
        if self.mirrored { 2.0 } else { 1.0 }
    }
}

/// A face of the domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Face {
    XMin,
    XMax,
    YMin,
    YMax,
    ZMin,
    ZMax,
}

impl Face {
    pub const ALL: [Face; 6] = [
        Face::XMin,
        Face::XMax,
        Face::YMin,
        Face::YMax,
        Face::ZMin,
        Face::ZMax,
    ];

    /// The min (`min`) or max face normal to `axis` (0, 1, 2; larger counts as 2).
    pub fn of(axis: usize, min: bool) -> Face {
        match (axis, min) {
            (0, true) => Face::XMin,
            (0, false) => Face::XMax,
            (1, true) => Face::YMin,
            (1, false) => Face::YMax,
            (_, true) => Face::ZMin,
            (_, false) => Face::ZMax,
        }
    }

    /// Coordinate axis the face is normal to.
    pub fn axis(self) -> usize {
        match self {
            Face::XMin | Face::XMax => 0,
            Face::YMin | Face::YMax => 1,
            Face::ZMin | Face::ZMax => 2,
        }
    }

    pub fn is_min(self) -> bool {
        matches!(self, Face::XMin | Face::YMin | Face::ZMin)
    }

    pub fn name(self) -> &'static str {
        match self {
            Face::XMin => "x-min",
            Face::XMax => "x-max",
            Face::YMin => "y-min",
            Face::YMax => "y-max",
            Face::ZMin => "z-min",
            Face::ZMax => "z-max",
        }
    }
}

impl WallsSpec {
    pub fn model(&self, face: Face) -> WallModel {
        let named = match face {
            Face::XMin => self.x_min,
            Face::XMax => self.x_max,
            Face::YMin => self.y_min,
            Face::YMax => self.y_max,
            Face::ZMin => self.z_min,
            Face::ZMax => self.z_max,
        };
        named.unwrap_or(self.default)
    }
}

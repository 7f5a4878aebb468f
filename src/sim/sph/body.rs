//! Rigid bodies in the SPH solver (PHYSICS.md §2 "Fluid–structure interaction", thesis 4.8).
//!
//! A body is a set of boundary particles fixed in its own frame. The fluid's force on it is
//! the sum of its particles' reactions, F = Σ_b m_b a_b with a_b the same pair sum the
//! fluid's momentum equation uses (so F = −Σ_a m_a a_a^{body}, Newton's third law, Eq. 105),
//! and the torque τ = Σ_b (r_b − x) × m_b a_b. Lennard-Jones bodies have no particles in the
//! sums: surface samples with normals push fluid away along the normal, and the reaction
//! acts at the force point r_a − d n (Eq. 113).
//!
//! Motion: Newton–Euler, M dV/dt = F + M g (+ spring), dL/dt = τ with L = I_w ω and
//! I_w = R I Rᵀ, in step with the fluid's leapfrog: V and L are kicked to t + Δt/2 with
//! the forces at t, x drifts with V(t + Δt/2), the orientation turns by the unit
//! quaternion exp(ω(t + Δt/2) Δt), and V, ω at t + Δt are predicted with the same forces,
//! like the fluid's velocities. Working with L keeps the gyroscopic term ω × Iω implicit.

use super::super::motion::Motion;
use crate::geometry::{Shape, V3};
use crate::scene::{BodySpec, ConstraintSpec, WallModel};
use nalgebra::{Matrix3, Unit, UnitQuaternion};

/// A linear (or torsional) spring and dashpot: (stiffness, damping).
pub(crate) type Spring = Option<(f64, f64)>;

#[derive(Debug, Clone)]
pub(crate) enum Constraint {
    Free {
        spring: Spring,
    },
    Fixed,
    Slider {
        axis: V3,
        spring: Spring,
    },
    Pivot {
        pivot: V3,
        axis: V3,
        spring: Spring,
        /// Moment of inertia about the axis through the pivot, kg m².
        inertia: f64,
        /// Angle from the start, rad, and angular velocity at t − Δt/2 and t.
        angle: f64,
        rate_half: f64,
        rate_now: f64,
    },
    Prescribed {
        axis: V3,
        motion: Motion,
    },
}

/// One body's state and particles.
#[derive(Debug, Clone)]
pub(crate) struct Body {
    pub name: String,
    pub dims: usize,
    pub model: WallModel,
    pub mass: f64,
    /// Inertia about the centre of mass in the body's frame (the scene's axes at t = 0).
    pub inertia: Matrix3<f64>,
    pub constraint: Constraint,
    /// Centre of mass now and at the start.
    pub x: V3,
    pub x0: V3,
    pub q: UnitQuaternion<f64>,
    pub v_half: V3,
    pub v_now: V3,
    /// Angular momentum (world) at t − Δt/2; angular velocities at t − Δt/2 and t.
    pub l_half: V3,
    pub w_half: V3,
    pub w_now: V3,
    /// Acceleration of the centre of mass at the last evaluation (Adami walls use it).
    pub accel: V3,
    /// The fluid's force and torque (about x) on the body at the last evaluation.
    pub force: V3,
    pub torque: V3,
    /// Its particles in the solver's arrays (boundary models) ...
    pub first: usize,
    pub offsets: Vec<V3>,
    pub normals: Vec<V3>,
    /// ... or its surface samples (Lennard-Jones), offsets and normals in the body frame.
    pub surface: Vec<(V3, V3)>,
}

/// Unit vector of the first `dims` components of `c` (3-D: all three).
fn axis_of(c: &[f64]) -> V3 {
    // Validation refused an axis with no unit vector.
    let unit = crate::math::unit_vector(c).unwrap_or_default();
    V3::from_fn(|i, _| unit.get(i).copied().unwrap_or(0.0))
}

fn spring_of(s: &Option<crate::scene::SpringSpec>) -> Spring {
    s.as_ref().map(|s| (s.stiffness, s.damping))
}

impl Body {
    /// A validated body's mass properties, state and constraint; its particles are added
    /// by the solver (`first`, `offsets`, `normals` or `surface`).
    pub fn new(spec: &BodySpec, shape: &Shape, dims: usize) -> Body {
        let mp = shape.mass_properties(dims);
        let mass = spec.mass_for(mp.volume).unwrap_or(0.0);
        let inertia = match spec.inertia.len() {
            1 => Matrix3::from_diagonal(&V3::new(
                mp.inertia[(0, 0)].max(1e-30),
                mp.inertia[(1, 1)].max(1e-30),
                spec.inertia[0],
            )),
            3 => Matrix3::from_diagonal(&V3::from_column_slice(&spec.inertia)),
            9 => Matrix3::from_row_slice(&spec.inertia),
            _ => mp.inertia * (mass / mp.volume),
        };
        // A 1-D body does not turn; keep its tensor invertible.
        let inertia = if dims == 1 {
            Matrix3::identity()
        } else {
            inertia
        };
        let x0 = mp.center;
        let v = V3::from_fn(|i, _| spec.velocity.get(i).copied().unwrap_or(0.0));
        let w = match spec.angular_velocity.len() {
            1 => V3::new(0.0, 0.0, spec.angular_velocity[0]),
            3 => V3::from_column_slice(&spec.angular_velocity),
            _ => V3::zeros(),
        };
        let (constraint, v, w) = match &spec.constraint {
            ConstraintSpec::Free { spring } => (
                Constraint::Free {
                    spring: spring_of(spring),
                },
                v,
                w,
            ),
            ConstraintSpec::Fixed => (Constraint::Fixed, V3::zeros(), V3::zeros()),
            ConstraintSpec::Slider { axis, spring } => {
                let axis = axis_of(axis);
                (
                    Constraint::Slider {
                        axis,
                        spring: spring_of(spring),
                    },
                    axis * axis.dot(&v),
                    V3::zeros(),
                )
            }
            ConstraintSpec::Pivot {
                pivot,
                axis,
                spring,
            } => {
                let axis = if dims == 2 { V3::z() } else { axis_of(axis) };
                let p = pivot.coords();
                let pivot = V3::from_fn(|i, _| p.get(i).copied().unwrap_or(0.0));
                let arm = x0 - pivot;
                let perp = arm - axis * axis.dot(&arm);
                let about = axis.dot(&(inertia * axis)) + mass * perp.norm_squared();
                let rate = axis.dot(&w);
                (
                    Constraint::Pivot {
                        pivot,
                        axis,
                        spring: spring_of(spring),
                        inertia: about,
                        angle: 0.0,
                        rate_half: rate,
                        rate_now: rate,
                    },
                    (axis * rate).cross(&arm),
                    axis * rate,
                )
            }
            ConstraintSpec::Prescribed { axis, motion } => {
                let axis = axis_of(axis);
                let motion = Motion::new(motion);
                let v = axis * motion.velocity(0.0);
                (Constraint::Prescribed { axis, motion }, v, V3::zeros())
            }
        };
        let l = inertia * w;
        Body {
            name: spec.name.clone(),
            dims,
            model: spec.model,
            mass,
            inertia,
            constraint,
            x: x0,
            x0,
            q: UnitQuaternion::identity(),
            v_half: v,
            v_now: v,
            l_half: l,
            w_half: w,
            w_now: w,
            accel: V3::zeros(),
            force: V3::zeros(),
            torque: V3::zeros(),
            first: 0,
            offsets: Vec::new(),
            normals: Vec::new(),
            surface: Vec::new(),
        }
    }

    /// Inertia tensor in world axes now.
    fn inertia_world(&self, q: &UnitQuaternion<f64>) -> Matrix3<f64> {
        let r = q.to_rotation_matrix();
        r.matrix() * self.inertia * r.matrix().transpose()
    }

    /// World position and velocity of a point fixed in the body (offset in the body frame).
    pub fn point(&self, offset: &V3) -> (V3, V3) {
        let r = self.q * offset;
        (self.x + r, self.v_now + self.w_now.cross(&r))
    }

    /// Velocity at t − Δt/2 of a body point.
    pub fn point_half(&self, offset: &V3) -> V3 {
        self.v_half + self.w_half.cross(&(self.q * offset))
    }

    /// Advances the body one leapfrog step with the force and torque at t: `kick` is the
    /// velocity kick to t + Δt/2 (Δt/2 on the first step, from the values at t), then the
    /// drift over `dt`; `t_mid`, `t_next` for prescribed motion.
    pub fn advance(
        &mut self,
        gravity: V3,
        dt: f64,
        kick: f64,
        first: bool,
        t_mid: f64,
        t_next: f64,
    ) {
        let m = self.mass;
        match &mut self.constraint {
            Constraint::Fixed => {
                self.accel = V3::zeros();
            }
            Constraint::Prescribed { axis, motion } => {
                let (axis, motion) = (*axis, motion.clone());
                let v_next = axis * motion.velocity(t_next);
                self.accel = (v_next - self.v_now) / dt;
                self.v_half = axis * motion.velocity(t_mid);
                self.v_now = v_next;
                self.x = self.x0 + axis * motion.displacement(t_next);
            }
            Constraint::Free { spring } | Constraint::Slider { spring, .. } => {
                let mut f = self.force + gravity * m;
                if let Some((k, c)) = *spring {
                    f -= (self.x - self.x0) * k + self.v_now * c;
                }
                let mut a = f / m;
                if let Constraint::Slider { axis, .. } = self.constraint {
                    a = axis * axis.dot(&a);
                }
                self.accel = a;
                let base = if first { self.v_now } else { self.v_half };
                self.v_half = base + a * kick;
                self.x += self.v_half * dt;
                self.v_now = self.v_half + a * (0.5 * dt);
                if matches!(self.constraint, Constraint::Free { .. }) && self.dims > 1 {
                    let base = if first {
                        self.inertia_world(&self.q) * self.w_now
                    } else {
                        self.l_half
                    };
                    self.l_half = base + self.torque * kick;
                    self.w_half = self
                        .inertia_world(&self.q)
                        .try_inverse()
                        .unwrap_or_default()
                        * self.l_half;
                    self.q = UnitQuaternion::from_scaled_axis(self.w_half * dt) * self.q;
                    self.q.renormalize();
                    let l_now = self.l_half + self.torque * (0.5 * dt);
                    self.w_now = self
                        .inertia_world(&self.q)
                        .try_inverse()
                        .unwrap_or_default()
                        * l_now;
                }
            }
            Constraint::Pivot {
                pivot,
                axis,
                spring,
                inertia,
                angle,
                rate_half,
                rate_now,
            } => {
                let (p, n) = (*pivot, *axis);
                let arm = self.x - p;
                let mut tau = n.dot(&(self.torque + arm.cross(&(self.force + gravity * m))));
                if let Some((k, c)) = *spring {
                    tau -= k * *angle + c * *rate_now;
                }
                let alpha = tau / *inertia;
                let base = if first { *rate_now } else { *rate_half };
                *rate_half = base + alpha * kick;
                *angle += *rate_half * dt;
                *rate_now = *rate_half + alpha * (0.5 * dt);
                let turn = UnitQuaternion::from_axis_angle(&Unit::new_unchecked(n), *angle);
                let arm0 = self.x0 - p;
                let arm = turn * arm0;
                let (w_half, w_now) = (n * *rate_half, n * *rate_now);
                let v_next = w_now.cross(&arm);
                self.accel = (v_next - self.v_now) / dt;
                self.x = p + arm;
                self.q = turn;
                self.v_half = w_half.cross(&arm);
                self.v_now = v_next;
                self.w_half = w_half;
                self.w_now = w_now;
            }
        }
    }

    /// Kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.mass * self.v_now.norm_squared()
            + 0.5 * self.w_now.dot(&(self.inertia_world(&self.q) * self.w_now))
    }

    /// Momentum at t − Δt/2 (with the fluid's half-step velocities), kg m/s.
    pub fn momentum_half(&self) -> V3 {
        self.v_half * self.mass
    }
}

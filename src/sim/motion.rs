//! Prescribed motion of a boundary (a piston, a driven tube end): velocity and its integral.

use crate::scene::{Face, MotionSpec};
use std::f64::consts::PI;

/// A velocity history v(t), positive into the domain, zero before t = 0, with its exact
/// integral (the boundary's displacement from its rest position).
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    Constant {
        velocity: f64,
        start: f64,
        ramp: f64,
    },
    Sine {
        amplitude: f64,
        omega: f64,
        phase: f64,
    },
    Table {
        time: Vec<f64>,
        velocity: Vec<f64>,
        displacement: Vec<f64>,
    },
}

impl Motion {
    pub fn new(spec: &MotionSpec) -> Motion {
        match spec {
            MotionSpec::Constant {
                velocity,
                start,
                ramp,
            } => Motion::Constant {
                velocity: *velocity,
                start: *start,
                ramp: *ramp,
            },
            MotionSpec::Sine {
                amplitude,
                frequency,
                phase,
            } => Motion::Sine {
                amplitude: *amplitude,
                omega: 2.0 * PI * frequency,
                phase: *phase,
            },
            MotionSpec::Wav { .. } => unreachable!(
                "scene loading turns a wav motion into a table, and validation refuses one left"
            ),
            MotionSpec::Table { time, velocity } => {
                // Displacement at each sample: trapezoids of the piecewise-linear velocity.
                let mut displacement = Vec::with_capacity(time.len());
                let mut acc = 0.0;
                for i in 0..time.len() {
                    if i > 0 {
                        acc += 0.5 * (velocity[i] + velocity[i - 1]) * (time[i] - time[i - 1]);
                    }
                    displacement.push(acc);
                }
                Motion::Table {
                    time: time.clone(),
                    velocity: velocity.clone(),
                    displacement,
                }
            }
        }
    }

    /// Velocity at time t, m/s.
    pub fn velocity(&self, t: f64) -> f64 {
        if t < 0.0 {
            return 0.0;
        }
        match self {
            Motion::Constant {
                velocity,
                start,
                ramp,
            } => {
                let tau = t - start;
                if tau < 0.0 {
                    0.0
                } else if tau < *ramp {
                    velocity * 0.5 * (1.0 - (PI * tau / ramp).cos())
                } else {
                    *velocity
                }
            }
            Motion::Sine {
                amplitude,
                omega,
                phase,
            } => amplitude * (omega * t + phase).sin(),
            Motion::Table { time, velocity, .. } => {
                let (i, w) = match locate(time, t) {
                    Located::Before => return 0.0,
                    Located::After => return *velocity.last().expect("validated table"),
                    Located::Inside(i, w) => (i, w),
                };
                velocity[i] + (velocity[i + 1] - velocity[i]) * w
            }
        }
    }

    /// Displacement at time t, m: ∫₀ᵗ v dt'.
    pub fn displacement(&self, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        match self {
            Motion::Constant {
                velocity,
                start,
                ramp,
            } => {
                let tau = t - start;
                if tau <= 0.0 {
                    0.0
                } else if tau < *ramp {
                    0.5 * velocity * (tau - ramp / PI * (PI * tau / ramp).sin())
                } else {
                    velocity * (tau - 0.5 * ramp)
                }
            }
            Motion::Sine {
                amplitude,
                omega,
                phase,
            } => amplitude / omega * (phase.cos() - (omega * t + phase).cos()),
            Motion::Table {
                time,
                velocity,
                displacement,
            } => match locate(time, t) {
                Located::Before => 0.0,
                Located::After => {
                    let last = time.len() - 1;
                    displacement[last] + velocity[last] * (t - time[last])
                }
                Located::Inside(i, _) => {
                    let v_t = self.velocity(t);
                    displacement[i] + 0.5 * (velocity[i] + v_t) * (t - time[i])
                }
            },
        }
    }
}

enum Located {
    Before,
    After,
    /// Between samples i and i+1, at fraction w.
    Inside(usize, f64),
}

fn locate(time: &[f64], t: f64) -> Located {
    if t < time[0] {
        return Located::Before;
    }
    let last = time.len() - 1;
    if t >= time[last] {
        return Located::After;
    }
    let i = time.partition_point(|&x| x <= t) - 1;
    Located::Inside(i, (t - time[i]) / (time[i + 1] - time[i]))
}

/// How far a face has moved from rest at t, along its axis (only a piston face moves).
pub fn face_shift(piston: Option<&(Face, Motion)>, face: Face, t: f64) -> f64 {
    along_axis(piston, face, |m| m.displacement(t))
}

/// A face's velocity along its axis at t (+ into the domain is +x for a min face).
pub fn face_velocity(piston: Option<&(Face, Motion)>, face: Face, t: f64) -> f64 {
    along_axis(piston, face, |m| m.velocity(t))
}

/// `of` the piston's motion (positive into the domain) along +axis, if `face` is the
/// piston's; 0 for a face at rest.
fn along_axis(piston: Option<&(Face, Motion)>, face: Face, of: impl Fn(&Motion) -> f64) -> f64 {
    match piston {
        Some((pf, motion)) if *pf == face => {
            let sign = if face.is_min() { 1.0 } else { -1.0 };
            sign * of(motion)
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: the displacement is the integral of the velocity; measure: trapezoid
    /// quadrature of velocity() against displacement(); tolerance 1e-9 m.
    #[test]
    fn displacement_integrates_velocity() {
        let motions = [
            Motion::new(&MotionSpec::Constant {
                velocity: 0.3,
                start: 0.0,
                ramp: 0.0,
            }),
            Motion::new(&MotionSpec::Constant {
                velocity: 0.3,
                start: 0.0,
                ramp: 0.02,
            }),
            Motion::new(&MotionSpec::Sine {
                amplitude: 0.2,
                frequency: 50.0,
                phase: 0.4,
            }),
            Motion::new(&MotionSpec::Table {
                time: vec![0.0, 0.01, 0.02],
                velocity: vec![0.0, 1.0, -0.5],
            }),
        ];
        for m in &motions {
            let n = 200_000;
            let t_end = 0.05;
            let h = t_end / n as f64;
            let mut integral = 0.0;
            for i in 0..n {
                let (a, b) = (i as f64 * h, (i + 1) as f64 * h);
                integral += 0.5 * (m.velocity(a) + m.velocity(b)) * h;
            }
            let d = m.displacement(t_end);
            assert!(
                (integral - d).abs() < 1e-9,
                "{m:?}: ∫v = {integral}, displacement = {d}"
            );
        }
        // A delayed start: nothing moves before it, then v (t − start).
        let m = Motion::new(&MotionSpec::Constant {
            velocity: 0.3,
            start: 0.01,
            ramp: 0.0,
        });
        assert_eq!(m.displacement(0.005), 0.0);
        assert!((m.displacement(0.03) - 0.3 * 0.02).abs() < 1e-15);
        assert_eq!(m.velocity(0.009), 0.0);
        assert_eq!(m.velocity(0.011), 0.3);
    }
}

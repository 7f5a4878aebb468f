//! Validation of an SPH scene's rigid bodies (boxes, spheres, meshes): shape, placement,
//! mass and the work of turning a mesh into particles.

use super::*;

/// A rigid body: name, shape inside the domain, mass, inertia, initial motion, constraint
/// and wall model, each problem naming its field.
pub(super) fn check_body(
    c: &mut Checker,
    path: &str,
    b: &BodySpec,
    spec: &SphSpec,
    region: &Region,
    names: &mut Vec<String>,
) {
    let dims = spec.dims;
    check_name(c, &format!("{path}.name"), &b.name, names);
    let shape_path = format!("{path}.shape");
    match &b.shape {
        ShapeSpec::Box { min, max } => {
            let lo = c.point_in(&format!("{shape_path}.min"), min, region);
            let hi = c.point_in(&format!("{shape_path}.max"), max, region);
            if let (Some(lo), Some(hi)) = (lo, hi)
                && let Some(d) = (0..dims).find(|&d| hi[d] - lo[d] < spec.spacing)
            {
                c.err(
                    format!("{shape_path}.max"),
                    format!(
                        "the box spans {} m along axis {d}, less than the spacing {} m: it \
                             would hold no particles",
                        hi[d] - lo[d],
                        spec.spacing
                    ),
                );
            }
        }
        ShapeSpec::Sphere { center, radius } => {
            c.point_in(&format!("{shape_path}.center"), center, region);
            if c.positive(&format!("{shape_path}.radius"), *radius, "m") && *radius < spec.spacing {
                c.err(
                    format!("{shape_path}.radius"),
                    format!(
                        "{radius} m is below the spacing {} m: the sphere would hold no \
                             particles",
                        spec.spacing
                    ),
                );
            }
        }
        // Loading failed and said why (or a text scene named a file it cannot read).
        ShapeSpec::Mesh { .. } => {}
        ShapeSpec::Triangles { .. } if dims != 3 => {
            c.err(
                &shape_path,
                format!("a triangle mesh is 3-D; this scene is {dims}-D (use a box or sphere)"),
            );
        }
        ShapeSpec::Triangles { .. } => match b.shape.shape() {
            Ok(shape) => {
                let (lo, hi) = shape.bounds(3);
                let size = hi - lo;
                let inside = (0..3).all(|d| lo[d] >= region.min[d] && hi[d] <= region.max[d]);
                if !inside {
                    c.err(
                        &shape_path,
                        format!(
                            "the mesh spans {:?} .. {:?} m, outside {} (a file in millimetres \
                             needs scale = 0.001)",
                            [lo.x, lo.y, lo.z],
                            [hi.x, hi.y, hi.z],
                            region.describe()
                        ),
                    );
                } else if let Shape::Mesh(mesh) = &shape
                    && let work = mesh.triangles.len() as f64
                        * (0..3)
                            .map(|d| size[d] / spec.spacing + 2.0)
                            .product::<f64>()
                    && work > MAX_MESH_WORK
                {
                    c.err(
                        &shape_path,
                        format!(
                            "{} triangles over the lattice points of the mesh's box need \
                             {work:.3e} point-triangle tests to turn into particles, too long \
                             (limit {MAX_MESH_WORK:.0e}): use a coarser mesh or spacing",
                            mesh.triangles.len(),
                        ),
                    );
                } else if size.min() < spec.spacing {
                    c.err(
                        &shape_path,
                        format!(
                            "the mesh is {:.3e} m thin along one axis, less than the spacing {} \
                             m: it would hold no particles",
                            size.min(),
                            spec.spacing
                        ),
                    );
                }
            }
            Err(why) => {
                c.err(&shape_path, why);
            }
        },
    }
    let moves = !matches!(
        b.constraint,
        ConstraintSpec::Fixed | ConstraintSpec::Prescribed { .. }
    );
    if let Some(m) = b.mass {
        c.positive(&format!("{path}.mass"), m, "kg");
    }
    if let Some(d) = b.density {
        c.positive(&format!("{path}.density"), d, "kg/m³");
    }
    if moves && b.mass.is_none() && b.density.is_none() {
        c.err(
            format!("{path}.density"),
            "a body that moves under the fluid's forces needs a density (or a mass)",
        );
    }
    let inertia_counts: &[usize] = match dims {
        1 => &[0],
        2 => &[0, 1],
        _ => &[0, 3, 9],
    };
    if !inertia_counts.contains(&b.inertia.len()) {
        c.err(
            format!("{path}.inertia"),
            match dims {
                1 => "a 1-D body does not rotate: leave inertia out".to_string(),
                2 => format!("give 1 number (about z), got {}", b.inertia.len()),
                _ => format!(
                    "give 3 numbers (the diagonal) or 9 (row by row), got {}",
                    b.inertia.len()
                ),
            },
        );
    } else if !b.inertia.is_empty() {
        let full = match b.inertia.len() {
            1 => nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, b.inertia[0])),
            3 => {
                nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::from_column_slice(&b.inertia))
            }
            _ => nalgebra::Matrix3::from_row_slice(&b.inertia),
        };
        let symmetric = (full - full.transpose()).norm() <= 1e-9 * full.norm();
        let positive = full.iter().all(|x| x.is_finite())
            && symmetric
            && full.symmetric_eigenvalues().iter().all(|&e| e > 0.0);
        if !positive {
            c.err(
                format!("{path}.inertia"),
                format!(
                    "must be a symmetric positive-definite tensor (kg m²), got {:?}",
                    b.inertia
                ),
            );
        }
    }
    if !b.velocity.is_empty()
        && (b.velocity.len() != dims || b.velocity.iter().any(|v| !v.is_finite()))
    {
        c.err(
            format!("{path}.velocity"),
            format!("give {dims} finite components (m/s), got {:?}", b.velocity),
        );
    }
    let spins = match dims {
        1 => 0,
        2 => 1,
        _ => 3,
    };
    if !b.angular_velocity.is_empty()
        && (b.angular_velocity.len() != spins || b.angular_velocity.iter().any(|v| !v.is_finite()))
    {
        c.err(
            format!("{path}.angular_velocity"),
            match dims {
                1 => "a 1-D body does not rotate: leave angular_velocity out".to_string(),
                _ => format!(
                    "give {spins} finite component(s) (rad/s), got {:?}",
                    b.angular_velocity
                ),
            },
        );
    }
    let cpath = format!("{path}.constraint");
    let axis_ok = |c: &mut Checker, field: &str, axis: &[f64], n: usize| {
        if axis.len() != n || crate::math::unit_vector(axis).is_none() {
            c.err(
                format!("{cpath}.{field}"),
                format!("give {n} finite components, not all zero, got {axis:?}"),
            );
        }
    };
    let spring_ok = |c: &mut Checker, spring: &Option<SpringSpec>| {
        if let Some(s) = spring {
            for (name, v) in [("stiffness", s.stiffness), ("damping", s.damping)] {
                if !v.is_finite() || v < 0.0 {
                    c.err(
                        format!("{cpath}.spring.{name}"),
                        format!("must be a finite number ≥ 0, got {v}"),
                    );
                }
            }
        }
    };
    match &b.constraint {
        ConstraintSpec::Free { spring } => spring_ok(c, spring),
        ConstraintSpec::Fixed => {}
        ConstraintSpec::Slider { axis, spring } => {
            axis_ok(c, "axis", axis, dims);
            spring_ok(c, spring);
        }
        ConstraintSpec::Pivot {
            pivot,
            axis,
            spring,
        } => {
            if dims == 1 {
                c.err(&cpath, "a 1-D body cannot rotate about a pivot");
            } else {
                let p = pivot.coords();
                if p.len() != dims || p.iter().any(|x| !x.is_finite()) {
                    c.err(
                        format!("{cpath}.pivot"),
                        format!("give {dims} finite coordinates (m), got {p:?}"),
                    );
                }
                if dims == 2 && !axis.is_empty() {
                    c.err(
                        format!("{cpath}.axis"),
                        "a 2-D body turns about z: leave axis out",
                    );
                } else if dims == 3 {
                    axis_ok(c, "axis", axis, 3);
                }
            }
            if !b.velocity.is_empty() {
                c.err(
                    format!("{path}.velocity"),
                    "a pivoted body's velocity follows from its angular velocity: leave it out",
                );
            }
            spring_ok(c, spring);
        }
        ConstraintSpec::Prescribed { axis, motion } => {
            axis_ok(c, "axis", axis, dims);
            check_motion(c, &format!("{cpath}.motion"), motion);
            if !b.velocity.is_empty() || !b.angular_velocity.is_empty() {
                c.err(
                    format!("{path}.velocity"),
                    "a prescribed body moves as its motion says: leave velocity and \
                     angular_velocity out",
                );
            }
        }
    }
    if !matches!(
        b.model,
        WallModel::Dynamic | WallModel::Adami | WallModel::LennardJones
    ) {
        c.err(
            format!("{path}.model"),
            "a body is dynamic, adami or lennard-jones; mirror models apply to the domain's faces",
        );
    }
}

//! Mesh shapes: loading a scene reads each body's `mesh` file (STL or OBJ) into an inline
//! `triangles` shape, so validation, the solvers and the recorded scene see the geometry
//! itself, not a path.

use super::assets::Files;
use super::error::FieldError;
use super::file::{SceneFile, ShapeSpec};
use crate::geometry::{Mesh, Shape, V3};

/// Replaces every `mesh` shape of `file` by its triangles; each problem names the field.
pub fn resolve(file: &mut SceneFile, files: Files) -> Vec<FieldError> {
    let mut errors = Vec::new();
    let Some(sph) = file.sph.as_mut() else {
        return errors;
    };
    for (i, body) in sph.bodies.iter_mut().enumerate() {
        let ShapeSpec::Mesh {
            path,
            scale,
            offset,
        } = &body.shape
        else {
            continue;
        };
        let field = format!("sph.bodies[{i}].shape");
        if !scale.is_finite() || *scale <= 0.0 {
            errors.push(FieldError::new(
                format!("{field}.scale"),
                format!("must be a finite number > 0, got {scale}"),
            ));
            continue;
        }
        if !(offset.is_empty() || offset.len() == 3) || offset.iter().any(|x| !x.is_finite()) {
            errors.push(FieldError::new(
                format!("{field}.offset"),
                format!("must be 3 finite numbers (m), got {offset:?}"),
            ));
            continue;
        }
        let shift = if offset.is_empty() {
            V3::zeros()
        } else {
            V3::new(offset[0], offset[1], offset[2])
        };
        let mesh = files
            .read(path, "give the mesh inline as a `triangles` shape")
            .and_then(|bytes| Mesh::parse(&bytes, path, *scale, shift));
        match mesh {
            Ok(mesh) => {
                body.shape = ShapeSpec::Triangles {
                    vertices: mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect(),
                    triangles: mesh.triangles.clone(),
                };
            }
            Err(why) => errors.push(FieldError::new(format!("{field}.path"), why)),
        }
    }
    errors
}

impl ShapeSpec {
    /// The shape a scene's `shape` describes (coordinates as given; 0 past their count).
    /// A `mesh` shape is read into `triangles` when the scene loads, so here it is an error.
    pub fn shape(&self) -> Result<Shape, String> {
        let v = |p: &super::file::Point| {
            let c = p.coords();
            V3::from_fn(|i, _| c.get(i).copied().unwrap_or(0.0))
        };
        match self {
            ShapeSpec::Box { min, max } => Ok(Shape::Box {
                lo: v(min),
                hi: v(max),
            }),
            ShapeSpec::Sphere { center, radius } => Ok(Shape::Sphere {
                center: v(center),
                radius: *radius,
            }),
            ShapeSpec::Triangles {
                vertices,
                triangles,
            } => Mesh::new(vertices, triangles).map(Shape::Mesh),
            ShapeSpec::Mesh { path, .. } => Err(format!(
                "the mesh file {path:?} was not read (a scene names files only when loaded \
                 from a scene file)"
            )),
        }
    }
}

//! Mesh shapes: loading a scene reads each body's `mesh` file (STL or OBJ) into an inline
//! `triangles` shape, so validation, the solvers and the recorded scene see the geometry
//! itself, not a path.

use super::assets::Files;
use super::error::FieldError;
use super::file::{SceneFile, ShapeSpec};
use crate::geometry::{Mesh, V3};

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

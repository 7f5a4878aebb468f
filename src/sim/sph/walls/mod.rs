//! The wall models, one unit each, named after their paper, with their equations where they
//! are computed; `UNITS` is the registry: what each needs and whether sph-gpu runs it
//! (its WGSL lives in gpu/shaders/: images.wgsl and common.wgsl for the mirrors, walls.wgsl
//! for Adami, interactions.wgsl for the face forces).
//!
//! - `dynamic`: layers of boundary particles (thesis 4.7.1): the solver's own boundary
//!   particles, no code of their own.
//! - mirrors (thesis 4.7.3): images of the fluid in the faces, built with the neighbour grid
//!   (`SphSolver::build_images_and_grid`; on the GPU images.wgsl).
//! - `adami`: Adami, Hu & Adams 2012.
//! - `lennard_jones`, `monaghan`, `first_principle`: face forces, no particles beyond the
//!   face.
//!
//! Adding a wall model: its `WallModel` variant (scene/file.rs), a file here, a line in
//! `UNITS`.

pub mod adami;
pub mod first_principle;
pub mod lennard_jones;
pub mod monaghan;

use crate::scene::WallModel;

/// A face-force wall at one instant.
pub(crate) struct FaceWall {
    pub axis: usize,
    /// The plane's coordinate along `axis`.
    pub plane: f64,
    /// +1 for a min face, −1 for a max face: the inward normal's sign.
    pub inward: f64,
    /// The face's velocity along `axis`, m/s.
    pub velocity: f64,
    pub model: WallModel,
    /// 1/Z of an impedance face (`sph.faces`, first-principle walls only), m/(Pa·s); 0 for
    /// a rigid one. The wall's normal velocity then follows the particle's pressure:
    /// u·n_out = p′/Z on top of `velocity`.
    pub admittance: f64,
    /// The ambient pressure p0 the face rests at, Pa (p′ = p − p0).
    pub ambient: f64,
}

/// What a wall model puts in the domain for the fluid to feel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Needs {
    /// Boundary particles beyond the face (dynamic, Adami).
    Particles,
    /// Mirror images of the fluid in the face.
    Images,
    /// Nothing: a force (and, first-principle, the kernel's missing surface integral) from
    /// each fluid particle's distance to the face.
    FaceForce,
}

/// One wall model as a unit: its paper; what it needs and what sph-gpu runs of it follow
/// from the model (`needs`, `gpu`).
#[derive(Debug, Clone, Copy)]
pub struct WallUnit {
    pub model: WallModel,
    /// Where its equations come from.
    pub paper: &'static str,
}

/// What of a wall model sph-gpu runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gpu {
    /// All of it.
    Full,
    /// With continuity density only (summation density is refused, naming the model).
    ContinuityOnly,
}

impl WallUnit {
    pub fn needs(&self) -> Needs {
        match self.model {
            m if m.is_face_force() => Needs::FaceForce,
            WallModel::Dynamic | WallModel::Adami => Needs::Particles,
            _ => Needs::Images,
        }
    }

    pub fn gpu(&self) -> Gpu {
        if self.model.first_principle().is_some() {
            Gpu::ContinuityOnly
        } else {
            Gpu::Full
        }
    }
}

/// Every wall model.
pub const UNITS: [WallUnit; 11] = [
    WallUnit {
        model: WallModel::Dynamic,
        paper: "dynamic boundary particles (thesis 4.7.1; Crespo, Gómez-Gesteira & Dalrymple 2007)",
    },
    WallUnit {
        model: WallModel::Mirror,
        paper: "mirror particles, free slip (thesis 4.7.3)",
    },
    WallUnit {
        model: WallModel::MirrorNoSlip,
        paper: "mirror particles, no slip (thesis 4.7.3)",
    },
    WallUnit {
        model: WallModel::MirrorCorner,
        paper: "mirror particles with corner images (thesis 4.7.3, Fig. 6.16)",
    },
    WallUnit {
        model: WallModel::LennardJones,
        paper: "repulsive Lennard-Jones wall (thesis 4.7.2; Monaghan 1994)",
    },
    WallUnit {
        model: WallModel::Monaghan,
        paper: "Monaghan & Kos 1999; Monaghan 2005 §5.8",
    },
    WallUnit {
        model: WallModel::FirstPrinciple,
        paper: "simplified first-principle boundary (thesis 4.7.5)",
    },
    WallUnit {
        model: WallModel::FirstPrincipleLattice,
        paper: "first-principle boundary over the rest lattice (beyond the thesis)",
    },
    WallUnit {
        model: WallModel::FirstPrincipleMirrored,
        paper: "first-principle boundary, mirrored wall velocity (beyond the thesis)",
    },
    WallUnit {
        model: WallModel::FirstPrincipleLatticeMirrored,
        paper: "first-principle-lattice boundary, mirrored wall velocity (beyond the thesis)",
    },
    WallUnit {
        model: WallModel::Adami,
        paper: "Adami, Hu & Adams 2012",
    },
];

/// The unit of `model`.
pub fn unit(model: WallModel) -> &'static WallUnit {
    UNITS
        .iter()
        .find(|u| u.model == model)
        .expect("every wall model has a unit")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The registry covers every model once; only the mirrors need images.
    #[test]
    fn every_wall_model_has_one_unit_that_agrees_with_the_scene() {
        let all: Vec<WallModel> = [
            "dynamic",
            "mirror",
            "mirror-no-slip",
            "mirror-corner",
            "lennard-jones",
            "monaghan",
            "first-principle",
            "first-principle-lattice",
            "first-principle-mirrored",
            "first-principle-lattice-mirrored",
            "adami",
        ]
        .iter()
        .map(|n| serde_json::from_value(serde_json::json!(n)).unwrap())
        .collect();
        assert_eq!(all.len(), UNITS.len());
        for m in all {
            assert_eq!(UNITS.iter().filter(|u| u.model == m).count(), 1, "{m:?}");
            let u = unit(m);
            assert!(!u.paper.is_empty());
            let mirror = matches!(
                m,
                WallModel::Mirror | WallModel::MirrorNoSlip | WallModel::MirrorCorner
            );
            assert_eq!(u.needs() == Needs::Images, mirror, "{m:?}");
        }
    }
}

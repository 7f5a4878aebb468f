//! The bundled scenes of scenes/, compiled into the binary so `sphonic run NAME` works from
//! anywhere (and the service can list them).

/// `(name, include_str!("../../scenes/<name>.toml"))` for each name.
macro_rules! bundle {
    ($($name:literal),* $(,)?) => {
        &[$(($name, include_str!(concat!("../../scenes/", $name, ".toml")))),*]
    };
}

/// (name, TOML text) of every bundled scene; a test keeps it in step with scenes/.
pub const BUNDLED: &[(&str, &str)] = bundle![
    "lumped-open-tube",
    "lumped-triangle",
    "lumped-sine-linear",
    "lumped-sine-nonlinear",
    "lumped-solitons",
    "sph-piston-1d",
    "sph-pulse-1d",
    "sph-pulse-2d",
    "sph-free-field-2d",
    "sph-sod-1d",
    "sph-helium-1d",
    "sph-tube-3d-dynamic",
    "sph-tube-3d-mirror",
    "sph-tube-3d-mirror-corner",
    "sph-tube-3d-adami",
    "sph-dam-break-2d",
    "sph-dam-break-3d",
    "sph-cube-pulse-3d",
    "sph-plate-in-tube-3d",
    "sph-trough-3d",
    "sph-droplet-3d",
    "sph-speaker-room-2d",
    "fdtd-pulse-2d",
    "fdtd-pulse-3d",
    "fdtd-free-field-2d",
    "fdtd-room-3d",
];

/// The text of a bundled scene by name (with or without `.toml`).
pub fn find(name: &str) -> Option<&'static str> {
    let name = name.strip_suffix(".toml").unwrap_or(name);
    BUNDLED
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// Names of the bundled scenes.
pub fn names() -> Vec<&'static str> {
    BUNDLED.iter().map(|(n, _)| *n).collect()
}

//! The bundled scenes of scenes/, compiled into the binary so `sphonic run NAME` works from
//! anywhere (and the service can list them).

/// (name, TOML text) of every bundled scene; a test keeps it in step with scenes/.
pub const BUNDLED: &[(&str, &str)] = &[
    (
        "lumped-open-tube",
        include_str!("../../scenes/lumped-open-tube.toml"),
    ),
    (
        "lumped-triangle",
        include_str!("../../scenes/lumped-triangle.toml"),
    ),
    (
        "lumped-sine-linear",
        include_str!("../../scenes/lumped-sine-linear.toml"),
    ),
    (
        "lumped-sine-nonlinear",
        include_str!("../../scenes/lumped-sine-nonlinear.toml"),
    ),
    (
        "lumped-solitons",
        include_str!("../../scenes/lumped-solitons.toml"),
    ),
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

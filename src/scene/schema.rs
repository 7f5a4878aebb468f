//! The scene format's JSON Schema (api/scene.schema.json), and the schema as a gate.
//!
//! schemars derives the shapes from `SceneFile`; [`json_schema`] then writes in what the
//! types cannot say and validation checks field by field: `version` is 1, the numeric
//! bounds (`> 0`, ranges, integer limits), the name pattern of probes and lines, and the
//! tables each `method` needs or forbids (`oneOf` on `method`). So a scene the schema
//! accepts fails validation only on a rule between fields ([`CROSS_FIELD_RULES`], also in
//! the schema's description). The other direction holds by construction: a scene that has
//! passed validation is also checked against the schema ([`schema_errors`]), so nothing the
//! schema refuses runs (serde alone would take `kind = 0` for the first variant of a
//! tagged table).

use super::error::FieldError;
use super::validate::{MAX_LINE_POINTS, MAX_MASSES};
use serde_json::{Value, json};
use std::sync::LazyLock;

/// The rules that relate fields (and two on one field), which a JSON Schema cannot state; a
/// scene the schema accepts can still fail these (and only these).
pub const CROSS_FIELD_RULES: &[&str] = &[
    "points (probes, lines, excitations, boxes, bodies) have one coordinate per dimension (a number in 1-D, `sph.dims` / `fdtd.dims` numbers otherwise) and lie inside the tube or the domain",
    "a domain's `min` is below its `max` on every axis, and spans at least a few spacings and at most 1e9 along an axis; particles, cells, steps and probe samples stay under the server's and the format's limits (about 2e8 particles, 1e9 cells, 1e13 particle-steps, 2e8 probe samples)",
    "probe and line names are unique",
    "excitations and motions suit the method and the dimensions (an `impulse` needs a tube; `plane-pulse` a direction with one component per dimension; `temperature-gradient` an axis below the dimension); a table's `time` or `x` values increase, as many as its values",
    "wall models, faces and pistons suit the method and the dimensions (faces beyond `dims` are not named; the piston's face takes no face model; an SPH impedance face needs a first-principle wall; an impedance wall's absorption stays below what a locally reacting wall of that medium can absorb)",
    "a scene sent as text (a request body) names only bundled assets (`assets/…`) as WAV and mesh files",
    "bodies and obstacles lie inside the domain and do not overlap each other or the walls; a sphere's radius is at least one spacing",
    "`accuracy` needs an SPH or FDTD scene; media regions name a medium of `sph.media`, at the scene medium's ambient pressure",
    "a pulse's negative amplitude stays above −p0 of the medium (absolute pressure stays positive); a solitary wave of amplitude ≤ 0 gives its `width`",
    "of two settings that say the same (`lumped.courant` and `lumped.dt`; an impedance face's `impedance` and `absorption`) one is given",
    "wall models that take one fixed h are not combined with `sph.variable_h`; `sph.media` needs `density = \"continuity\"` and no `sph.stabilisation`; an absorbing face's layer is thinner than the domain",
    "a temperature gradient needs an ideal gas, and a scene has at most one",
    "a solitary wave on linear springs gives its `width`; a body that moves under the fluid's forces gives a `density` or a `mass`; a pivoted or prescribed body leaves out the velocities its constraint sets",
    "on one field, beyond what a schema states: an inertia tensor is symmetric positive-definite, an axis or a direction is not all zero",
];

/// `exclusiveMinimum: 0`.
fn gt0() -> Value {
    json!({"exclusiveMinimum": 0})
}

/// `minimum: 0`.
fn ge0() -> Value {
    json!({"minimum": 0})
}

/// Letters, digits, `-`, `_` and `.` (probe and line names: MCAP topics and file names).
const NAME_PATTERN: &str = "^[A-Za-z0-9._-]+$";

/// What validation checks field by field, as schema keywords: (definition, property,
/// keywords). The definition `""` is the scene itself; `Def#kind` is the variant of a tagged
/// definition whose `kind` is that.
fn bounds() -> Vec<(String, &'static str, Value)> {
    let rate = json!({"exclusiveMinimum": 0, "maximum": 1e8});
    let width = [
        "triangle",
        "solitary",
        "radial-pulse",
        "pressure-pulse",
        "plane-pulse",
    ];
    let b = vec![
        ("", "version", json!({"const": 1})),
        ("", "duration", gt0()),
        ("", "name", json!({"pattern": "\\S"})),
        (
            "AccuracySpec",
            "relative_error",
            json!({"exclusiveMinimum": 0, "exclusiveMaximum": 1}),
        ),
        (
            "MediumSpec#ideal-gas",
            "gamma",
            json!({"exclusiveMinimum": 1, "maximum": 5}),
        ),
        ("MediumSpec#ideal-gas", "density", gt0()),
        ("MediumSpec#ideal-gas", "pressure", gt0()),
        ("MediumSpec#tait", "density", gt0()),
        ("MediumSpec#tait", "sound_speed", gt0()),
        (
            "MediumSpec#tait",
            "gamma",
            json!({"minimum": 1, "maximum": 10}),
        ),
        ("MediumSpec#tait", "pressure", ge0()),
        ("OutputSpec", "sample_rate", rate.clone()),
        ("OutputSpec", "line_rate", rate.clone()),
        ("OutputSpec", "diagnostics_rate", rate.clone()),
        ("OutputSpec", "body_rate", rate),
        (
            "OutputSpec",
            "field_rate",
            json!({"exclusiveMinimum": 0, "maximum": 1e6}),
        ),
        ("TubeSpec", "length", gt0()),
        ("TubeSpec", "area", gt0()),
        ("MotionSpec#constant", "start", ge0()),
        ("MotionSpec#constant", "ramp", ge0()),
        ("MotionSpec#sine", "frequency", gt0()),
        (
            "LumpedSpec",
            "masses",
            json!({"minimum": 3, "maximum": MAX_MASSES}),
        ),
        ("LumpedSpec", "damping", ge0()),
        (
            "LumpedSpec",
            "courant",
            json!({"exclusiveMinimum": 0, "maximum": 4}),
        ),
        ("LumpedSpec", "dt", gt0()),
        ("FdtdSpec", "dims", json!({"minimum": 1, "maximum": 3})),
        ("FdtdSpec", "spacing", gt0()),
        ("FdtdSpec", "dt", gt0()),
        (
            "FdtdSpec",
            "courant",
            json!({"exclusiveMinimum": 0, "maximum": 2}),
        ),
        ("FaceSpec#absorbing", "thickness", gt0()),
        (
            "FaceSpec#absorbing",
            "order",
            json!({"minimum": 1, "maximum": 4}),
        ),
        (
            "FaceSpec#absorbing",
            "reflection",
            json!({"exclusiveMinimum": 0, "exclusiveMaximum": 1}),
        ),
        ("FaceSpec#impedance", "impedance", gt0()),
        ("FaceSpec#impedance", "absorption", gt0()),
        ("SphSpec", "dims", json!({"minimum": 1, "maximum": 3})),
        ("SphSpec", "spacing", gt0()),
        ("SphSpec", "kappa", json!({"minimum": 0.5, "maximum": 4})),
        ("SphSpec", "xsph", json!({"minimum": 0, "maximum": 1})),
        ("SphSpec", "dt", gt0()),
        (
            "SphSpec",
            "cfl",
            json!({"exclusiveMinimum": 0, "maximum": 2}),
        ),
        ("ViscositySpec", "alpha", ge0()),
        ("ViscositySpec", "beta", ge0()),
        ("Stabilisation#delta-sph", "delta", ge0()),
        ("Stabilisation#riemann", "eta", ge0()),
        (
            "LineSpec",
            "points",
            json!({"minimum": 2, "maximum": MAX_LINE_POINTS}),
        ),
        ("LineSpec", "name", json!({"pattern": NAME_PATTERN})),
        ("ProbeSpec", "name", json!({"pattern": NAME_PATTERN})),
        ("BodySpec", "name", json!({"pattern": NAME_PATTERN})),
        (
            "BodySpec",
            "model",
            json!({"enum": ["dynamic", "adami", "lennard-jones"]}),
        ),
        (
            "ObstacleSpec",
            "model",
            json!({"enum": ["dynamic", "adami"]}),
        ),
        ("BodySpec", "mass", gt0()),
        ("SpringSpec", "stiffness", ge0()),
        ("SpringSpec", "damping", ge0()),
        ("BodySpec", "density", gt0()),
        ("ShapeSpec#sphere", "radius", gt0()),
        ("ShapeSpec#mesh", "scale", gt0()),
        ("SphereSpec", "radius", gt0()),
        ("ExcitationSpec#temperature-gradient", "from", gt0()),
        ("ExcitationSpec#temperature-gradient", "to", gt0()),
        ("ExcitationSpec#temperature-gradient", "reference", gt0()),
        ("ExcitationSpec#region", "density", gt0()),
        ("ExcitationSpec#region", "pressure", gt0()),
        (
            "ExcitationSpec#temperature-gradient",
            "axis",
            json!({"maximum": 2}),
        ),
        ("MotionSpec#wav", "channel", json!({"maximum": 65535})),
        (
            "MotionSpec#table",
            "time",
            json!({"items": {"minimum": 0}, "minItems": 1}),
        ),
        ("MotionSpec#table", "velocity", json!({"minItems": 1})),
        (
            "ExcitationSpec#pressure-table",
            "x",
            json!({"items": {"minimum": 0}, "minItems": 1}),
        ),
        (
            "ExcitationSpec#pressure-table",
            "pressure",
            json!({"minItems": 1}),
        ),
        (
            "ShapeSpec#mesh",
            "offset",
            json!({"anyOf": [{"const": []}, {"minItems": 3, "maxItems": 3}]}),
        ),
        (
            "ShapeSpec#triangles",
            "triangles",
            json!({"items": {"items": {"maximum": u32::MAX}}}),
        ),
    ];
    b.into_iter()
        .map(|(d, p, k)| (d.to_string(), p, k))
        .chain(
            width
                .iter()
                .map(|kind| (format!("ExcitationSpec#{kind}"), "width", gt0())),
        )
        .collect()
}

/// The object `def` names in `schema` (see [`bounds`]); `None` when the schema has none.
fn definition<'a>(schema: &'a mut Value, def: &str) -> Option<&'a mut Value> {
    if def.is_empty() {
        return Some(schema);
    }
    let (name, kind) = match def.split_once('#') {
        Some((n, k)) => (n, Some(k)),
        None => (def, None),
    };
    let d = schema.get_mut("$defs")?.get_mut(name)?;
    match kind {
        None => Some(d),
        Some(kind) => d
            .get_mut("oneOf")?
            .as_array_mut()?
            .iter_mut()
            .find(|v| v.pointer("/properties/kind/const") == Some(&json!(kind))),
    }
}

/// `value` merged into `into`: objects key by key, anything else replaced.
fn merge(into: &mut Value, value: Value) {
    match (into, value) {
        (Value::Object(a), Value::Object(b)) => {
            for (k, v) in b {
                merge(a.entry(k).or_insert(Value::Null), v);
            }
        }
        (slot, v) => *slot = v,
    }
}

/// The tables each method needs (objects), and those it forbids (null, as an absent table
/// reads). A lumped scene is a 1-D tube of ideal gas: its points are numbers.
fn method_variants() -> Value {
    let none = json!({"type": "null"});
    let table = json!({"type": "object"});
    let number = json!({"type": "number"});
    json!([
        {
            "properties": {
                "method": {"const": "lumped"}, "tube": table, "lumped": table,
                "sph": none, "fdtd": none, "accuracy": none,
                "medium": {"properties": {"kind": {"const": "ideal-gas"}}},
                "probes": {"items": {"properties": {"at": number}}},
                "lines": {"items": {"properties": {"from": number, "to": number}}},
            },
            "required": ["tube", "lumped"],
        },
        {
            "properties": {
                "method": {"const": "sph"}, "sph": table,
                "tube": none, "lumped": none, "fdtd": none,
            },
            "required": ["sph"],
        },
        {
            "properties": {
                "method": {"const": "fdtd"}, "fdtd": table,
                "tube": none, "lumped": none, "sph": none,
            },
            "required": ["fdtd"],
        },
    ])
}

/// The scene format's JSON Schema, as api/scene.schema.json holds it.
pub fn json_schema() -> String {
    let mut s = serde_json::to_string_pretty(&schema_value()).expect("schema serialises");
    s.push('\n');
    s
}

/// The schema as a value: schemars' shapes, then [`bounds`], the `oneOf` on `method` and the
/// description with [`CROSS_FIELD_RULES`].
fn schema_value() -> Value {
    let mut schema =
        serde_json::to_value(schemars::schema_for!(super::file::SceneFile)).expect("schema");
    for (def, property, keywords) in bounds() {
        let target = definition(&mut schema, &def)
            .and_then(|d| d.get_mut("properties"))
            .and_then(|p| p.get_mut(property))
            .and_then(Value::as_object_mut)
            .unwrap_or_else(|| panic!("the scene schema has no {def}.{property}"));
        for (k, v) in keywords.as_object().expect("keywords").clone() {
            merge(target.entry(k).or_insert(Value::Null), v);
        }
    }
    schema["oneOf"] = method_variants();
    let rules: String = CROSS_FIELD_RULES
        .iter()
        .map(|r| format!("\n- {r}"))
        .collect();
    schema["description"] = json!(format!(
        "A whole scene: what to simulate, how, for how long, and what to record.\n\n\
         This schema checks every field on its own (types, bounds, names) and the tables each \
         `method` needs. A scene it accepts can still be refused by a rule between fields, \
         and only by one of these:{rules}"
    ));
    schema
}

static VALIDATOR: LazyLock<jsonschema::Validator> = LazyLock::new(|| {
    jsonschema::draft202012::new(&schema_value()).expect("the scene schema compiles (tested)")
});

/// Where the scene `instance` (as JSON) breaks the schema, as field errors (`probes[1].at`).
pub fn schema_errors(instance: &Value) -> Vec<FieldError> {
    VALIDATOR
        .iter_errors(instance)
        .map(|e| {
            let path = field_path(e.instance_path().as_str());
            FieldError::new(path, format!("the scene schema refuses it: {e}"))
        })
        .collect()
}

/// `probes[1].at` from the JSON pointer `/probes/1/at`.
fn field_path(pointer: &str) -> String {
    let mut out = String::new();
    for part in pointer.split('/').skip(1) {
        let part = part.replace("~1", "/").replace("~0", "~");
        if part.bytes().all(|b| b.is_ascii_digit()) && !part.is_empty() {
            out.push_str(&format!("[{part}]"));
        } else {
            if !out.is_empty() {
                out.push('.');
            }
            out.push_str(&part);
        }
    }
    out
}

/// serde's `deserialize_with` for integer fields: a JSON Schema integer is any number with
/// no fractional part (`200.0` too), so these take one, as the schema says.
pub(crate) fn integral<'de, D, T>(deserializer: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: TryFrom<u64>,
{
    struct Integral<T>(std::marker::PhantomData<T>);
    impl<T: TryFrom<u64>> serde::de::Visitor<'_> for Integral<T> {
        type Value = T;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a whole number ≥ 0")
        }
        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<T, E> {
            T::try_from(v).map_err(|_| E::invalid_value(serde::de::Unexpected::Unsigned(v), &self))
        }
        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<T, E> {
            u64::try_from(v)
                .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
                .and_then(|v| self.visit_u64(v))
        }
        fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<T, E> {
            // Below 2^64 and whole: exact as u64.
            if v.fract() == 0.0 && (0.0..18_446_744_073_709_551_616.0).contains(&v) {
                self.visit_u64(v as u64)
            } else {
                Err(E::invalid_value(serde::de::Unexpected::Float(v), &self))
            }
        }
    }
    deserializer.deserialize_any(Integral(std::marker::PhantomData))
}

/// [`integral`] for a mesh's triangles, `[[a, b, c], …]`.
pub(crate) fn integral_triangles<'de, D>(deserializer: D) -> Result<Vec<[usize; 3]>, D::Error>
where
    D: serde::Deserializer<'de>,
{
    #[derive(serde::Deserialize)]
    struct Index(#[serde(deserialize_with = "integral")] usize);
    let triangles: Vec<[Index; 3]> = serde::Deserialize::deserialize(deserializer)?;
    Ok(triangles
        .into_iter()
        .map(|[a, b, c]| [a.0, b.0, c.0])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: the bounds table names properties that exist (a rename would otherwise
    /// drop a bound silently), and the schema compiles as draft 2020-12.
    #[test]
    fn every_bound_lands_and_the_schema_compiles() {
        let schema = schema_value();
        assert!(jsonschema::draft202012::new(&schema).is_ok());
        assert_eq!(schema["properties"]["version"]["const"], 1);
        assert_eq!(field_path("/probes/1/at"), "probes[1].at");
        assert_eq!(field_path(""), "");
        assert_eq!(field_path("/sph/walls/x-min"), "sph.walls.x-min");
    }
}

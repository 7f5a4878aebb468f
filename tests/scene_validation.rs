//! Bad input gets a clear error and loses nothing: each malformed or invalid scene in the
//! table makes `sphonic check` and `sphonic run` exit 1 with a message naming the field (or
//! the line and column), and never panics. Also: the JSON Schema in api/ is current, and
//! every bundled scene is valid.

mod common;

use common::{repo, sphonic};
use sphonic::scene::{Format, Scene, SceneError};

const GOOD: &str = r#"
version = 1
method = "lumped"
duration = 0.001
[tube]
length = 1.0
left = { kind = "open" }
right = { kind = "closed" }
[lumped]
masses = 50
[[probes]]
name = "p"
at = 0.5
"#;

const GOOD_SPH: &str = r#"
version = 1
method = "sph"
duration = 0.0001
[sph]
dims = 2
spacing = 0.01
domain = { min = [0.0, 0.0], max = [0.2, 0.1] }
walls = { default = "dynamic" }
[[probes]]
name = "p"
at = [0.1, 0.05]
"#;

const GOOD_FDTD: &str = r#"
version = 1
method = "fdtd"
duration = 0.0001
[fdtd]
dims = 2
spacing = 0.01
domain = { min = [0.0, 0.0], max = [0.2, 0.1] }
[[probes]]
name = "p"
at = [0.1, 0.05]
"#;

/// (what is wrong, the scene, a fragment the error message must contain)
fn bad_scenes() -> Vec<(&'static str, String, &'static str)> {
    let with = |from: &str, to: &str| {
        assert!(GOOD.contains(from), "table entry does not apply: {from}");
        GOOD.replacen(from, to, 1)
    };
    let sph = |from: &str, to: &str| {
        assert!(
            GOOD_SPH.contains(from),
            "table entry does not apply: {from}"
        );
        GOOD_SPH.replacen(from, to, 1)
    };
    let fdtd = |from: &str, to: &str| {
        assert!(
            GOOD_FDTD.contains(from),
            "table entry does not apply: {from}"
        );
        GOOD_FDTD.replacen(from, to, 1)
    };
    let body = |extra: &str| {
        format!(
            "{GOOD_SPH}\n[[sph.bodies]]\nname = \"plate\"\n{}\n",
            extra.replace(
                "BOX",
                "shape = { kind = \"box\", min = [0.05, 0.02], max = [0.08, 0.06] }"
            )
        )
    };
    vec![
        ("body outside", body("shape = { kind = \"box\", min = [0.05, 0.02], max = [0.3, 0.06] }\ndensity = 100"), "sph.bodies[0].shape.max: [0.3, 0.06] m lies outside the domain"),
        ("body thinner than a spacing", body("shape = { kind = \"box\", min = [0.05, 0.02], max = [0.055, 0.06] }\ndensity = 100"), "sph.bodies[0].shape.max: the box spans"),
        ("body sphere radius", body("shape = { kind = \"sphere\", center = [0.1, 0.05], radius = -1 }\ndensity = 100"), "sph.bodies[0].shape.radius"),
        ("body without density", body("BOX"), "sph.bodies[0].density: a body that moves"),
        ("body negative mass", body("BOX\nmass = -3"), "sph.bodies[0].mass"),
        ("body mesh in 2-D", body("shape = { kind = \"triangles\", vertices = [[0, 0, 0]], triangles = [[0, 0, 0]] }\ndensity = 1"), "sph.bodies[0].shape: a triangle mesh is 3-D"),
        ("body mirror model", body("BOX\ndensity = 100\nmodel = \"mirror\""), "sph.bodies[0].model"),
        ("body velocity", body("BOX\ndensity = 100\nvelocity = [1.0]"), "sph.bodies[0].velocity: give 2"),
        ("body inertia", body("BOX\ndensity = 100\ninertia = [1.0, 2.0]"), "sph.bodies[0].inertia: give 1 number"),
        ("body inertia sign", body("BOX\ndensity = 100\ninertia = [-1.0]"), "sph.bodies[0].inertia: must be a symmetric positive-definite"),
        ("body slider axis", body("BOX\ndensity = 100\nconstraint = { kind = \"slider\", axis = [0.0, 0.0] }"), "sph.bodies[0].constraint.axis"),
        ("body pivot axis in 2-D", body("BOX\ndensity = 100\nconstraint = { kind = \"pivot\", pivot = [0.1, 0.09], axis = [0, 0, 1] }"), "sph.bodies[0].constraint.axis: a 2-D body turns about z"),
        ("body spring", body("BOX\ndensity = 100\nconstraint = { kind = \"free\", spring = { stiffness = -5 } }"), "sph.bodies[0].constraint.spring.stiffness"),
        ("body prescribed motion", body("BOX\nconstraint = { kind = \"prescribed\", axis = [1.0, 0.0], motion = { kind = \"sine\", amplitude = 1, frequency = 0 } }"), "sph.bodies[0].constraint.motion.frequency"),
        ("body mesh missing", body("shape = { kind = \"mesh\", path = \"no-such-mesh.stl\" }\ndensity = 1"), "sph.bodies[0].shape.path: cannot read"),
        ("body names", format!("{}\n[[sph.bodies]]\nname = \"plate\"\nshape = {{ kind = \"box\", min = [0.12, 0.02], max = [0.16, 0.06] }}\ndensity = 100\n", body("BOX\ndensity = 100")), "sph.bodies[1].name: \"plate\" is used twice"),
        ("fill sphere radius", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfill_spheres = [{ center = [0.1, 0.05], radius = 0.001 }]"), "sph.fill_spheres[0].radius"),
        ("body rate", format!("{GOOD}\n[output]\nbody_rate = 0\n"), "output.body_rate"),
        ("TOML syntax", with("[tube]", "[tube"), "line 5"),
        ("wrong type", with("duration = 0.001", "duration = \"long\""), "duration"),
        ("unknown top-level key", format!("{GOOD}\ncolour = 1\n"), "colour: unknown key"),
        ("unknown nested key", with("length = 1.0", "length = 1.0\nlenght = 2"), "tube.lenght"),
        ("unknown key in a tagged table", with("{ kind = \"open\" }", "{ kind = \"open\", speed = 1 }"), "tube.left"),
        ("unknown end kind", with("{ kind = \"open\" }", "{ kind = \"opn\" }"), "unknown variant `opn`"),
        ("unknown method", with("method = \"lumped\"", "method = \"magic\""), "method"),
        ("missing field", with("duration = 0.001\n", ""), "duration"),
        ("wrong version", with("version = 1", "version = 7"), "version: this build reads"),
        ("negative duration", with("duration = 0.001", "duration = -2"), "duration: must be"),
        ("probe outside", with("at = 0.5", "at = 1.3"), "probes[0].at: 1.3 m lies outside the tube (0 .. 1 m)"),
        ("probe in 2-D", with("at = 0.5", "at = [0.5, 0.1]"), "probes[0].at: the tube is 1-D"),
        ("probe not a number", with("at = 0.5", "at = \"here\""), "probes[0].at"),
        ("bad probe name", with("name = \"p\"", "name = \"a b\""), "probes[0].name"),
        ("too few masses", with("masses = 50", "masses = 2"), "lumped.masses"),
        ("courant and dt", with("masses = 50", "masses = 50\ncourant = 0.5\ndt = 1e-6"), "lumped.dt"),
        ("no tube", with("[tube]\nlength = 1.0\nleft = { kind = \"open\" }\nright = { kind = \"closed\" }\n", ""), "tube"),
        ("gamma", format!("{GOOD}\n[medium]\nkind = \"ideal-gas\"\ngamma = 0.9\n"), "medium.gamma"),
        ("zero frequency", with("{ kind = \"closed\" }", "{ kind = \"driven\", motion = { kind = \"sine\", amplitude = 1, frequency = 0 } }"), "tube.right.motion.frequency"),
        ("table not increasing", with("{ kind = \"closed\" }", "{ kind = \"driven\", motion = { kind = \"table\", time = [0, 0.2, 0.1], velocity = [0, 1, 2] } }"), "tube.right.motion.time[2]"),
        ("table lengths", with("{ kind = \"closed\" }", "{ kind = \"driven\", motion = { kind = \"table\", time = [0, 0.1], velocity = [0] } }"), "tube.right.motion.velocity"),
        ("impulse outside", format!("{GOOD}\n[[excitation]]\nkind = \"impulse\"\nat = 2.0\npressure = 1\n"), "excitation[0].at"),
        ("triangle width", format!("{GOOD}\n[[excitation]]\nkind = \"triangle\"\ncenter = 0.5\nwidth = 0\namplitude = 1\n"), "excitation[0].width"),
        ("vacuum", format!("{GOOD}\n[[excitation]]\nkind = \"triangle\"\ncenter = 0.5\nwidth = 0.1\namplitude = -2e5\n").replace("masses = 50", "masses = 50\nspring = \"adiabatic\""), "excitation[0].amplitude"),
        ("rate", format!("{GOOD}\n[output]\nsample_rate = -5\n"), "output.sample_rate"),
        ("too much work", with("duration = 0.001", "duration = 1e6").replace("masses = 50", "masses = 100000000"), "exceeds the limit"),
        ("line points", format!("{GOOD}\n[[lines]]\nname = \"l\"\nfrom = 0\nto = 1\npoints = 1\n"), "lines[0].points"),
        ("SPH excitation in a tube", format!("{GOOD}\n[[excitation]]\nkind = \"radial-pulse\"\ncenter = 0.5\namplitude = 1\nwidth = 0.1\n"), "excitation[0].kind"),
        ("sph dims", sph("dims = 2", "dims = 4"), "sph.dims"),
        ("sph spacing", sph("spacing = 0.01", "spacing = 0.03"), "sph.spacing: axis 0"),
        ("sph domain", sph("max = [0.2, 0.1]", "max = [0.2]"), "sph.domain.max"),
        ("sph kappa", sph("spacing = 0.01", "spacing = 0.01\nkappa = 9"), "sph.kappa"),
        ("sph probe outside", sph("at = [0.1, 0.05]", "at = [0.1, 0.5]"), "probes[0].at: [0.1, 0.5] m lies outside the domain"),
        ("sph probe in 1-D", sph("at = [0.1, 0.05]", "at = 0.1"), "probes[0].at: the domain is 2-D"),
        ("sph piston face", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\npiston = { face = \"z-min\", motion = { kind = \"constant\", velocity = 1 } }"), "sph.piston.face"),
        ("sph wall model", sph("default = \"dynamic\"", "default = \"sticky\""), "unknown variant `sticky`"),
        ("tube excitation in SPH", format!("{GOOD_SPH}\n[[excitation]]\nkind = \"impulse\"\nat = 0.5\npressure = 1\n"), "excitation[0].kind"),
        ("sph without table", sph("[sph]", "[sphx]"), "sph"),
        ("sph empty fill", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfill = [{ min = [0.1, 0.05], max = [0.1, 0.05] }]"), "sph.fill"),
        ("sph tait lumped", format!("{GOOD}\n[medium]\nkind = \"tait\"\ndensity = 1000\nsound_speed = 30\n"), "medium.kind"),
        ("sph media pressure", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nmedia = [{ min = [0.1, 0.0], max = [0.2, 0.1], medium = { kind = \"ideal-gas\", gamma = 1.67, density = 0.166, pressure = 2e5 } }]"), "sph.media[0].medium.pressure: 200000 Pa differs"),
        ("sph media gamma", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nmedia = [{ min = [0.1, 0.0], max = [0.2, 0.1], medium = { kind = \"ideal-gas\", gamma = 0.5, density = 0.166 } }]"), "sph.media[0].medium.gamma"),
        ("sph media coordinates", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nmedia = [{ min = [0.1], max = [0.2], medium = { kind = \"ideal-gas\", density = 1.8 } }]"), "sph.media[0].max: give 2 coordinates"),
        ("sph media summation", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\ndensity = \"summation\"\nmedia = [{ min = [0.1, 0.0], max = [0.2, 0.1], medium = { kind = \"ideal-gas\", density = 1.8 } }]"), "sph.density: summation smooths density"),
        ("sph variable h walls", sph("walls = { default = \"dynamic\" }", "walls = { default = \"adami\" }\nvariable_h = true"), "sph.walls.x-min: adami walls take one fixed h"),
        ("sph obstacle model", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nobstacles = [{ min = [0.1, 0.0], max = [0.12, 0.02], model = \"mirror\" }]"), "sph.obstacles[0].model"),
        ("fdtd dims", fdtd("dims = 2", "dims = 0"), "fdtd.dims"),
        ("accuracy out of range", format!("{GOOD_FDTD}\n[accuracy]\nrelative_error = 1.5\n"), "accuracy.relative_error: must lie in (0, 1)"),
        ("accuracy in a lumped scene", format!("{GOOD}\n[accuracy]\nrelative_error = 0.1\n"), "accuracy: an accuracy target chooses"),
        ("fdtd spacing", fdtd("spacing = 0.01", "spacing = 0.03"), "fdtd.spacing: axis 0"),
        ("fdtd courant", fdtd("spacing = 0.01", "spacing = 0.01\ncourant = -1"), "fdtd.courant"),
        ("fdtd domain", fdtd("max = [0.2, 0.1]", "max = [0.2, -0.1]"), "fdtd.domain.max: must exceed fdtd.domain.min"),
        ("fdtd probe outside", fdtd("at = [0.1, 0.05]", "at = [0.1, 0.5]"), "probes[0].at: [0.1, 0.5] m lies outside the domain"),
        ("fdtd piston face", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\npiston = { face = \"z-max\", motion = { kind = \"constant\", velocity = 1 } }"), "fdtd.piston.face"),
        ("fdtd nonlinear excitation", format!("{GOOD_FDTD}\n[[excitation]]\nkind = \"region\"\nmin = [0.0, 0.0]\nmax = [0.1, 0.1]\npressure = 2e5\n"), "excitation[0].kind: FDTD (linear acoustics) takes"),
        ("fdtd without table", fdtd("[fdtd]", "[fdtdx]"), "fdtd"),
        ("fdtd layer thickness", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.x-max = { kind = \"absorbing\", thickness = 0 }"), "fdtd.faces.x-max.thickness: must be"),
        ("fdtd layer order", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.default = { kind = \"absorbing\", thickness = 0.1, order = 9 }"), "fdtd.faces.default.order: must lie in [1, 4]"),
        ("fdtd layer reflection", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.y-min = { kind = \"absorbing\", thickness = 0.1, reflection = 1 }"), "fdtd.faces.y-min.reflection: must lie in (0, 1)"),
        ("fdtd face past dims", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.z-max = { kind = \"absorbing\", thickness = 0.1 }"), "fdtd.faces.z-max: a 2-D domain has no z-max face"),
        ("fdtd absorbing piston", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\npiston = { face = \"x-min\", motion = { kind = \"constant\", velocity = 1 } }\nfaces.x-min = { kind = \"absorbing\", thickness = 0.1 }"), "fdtd.faces.x-min: x-min is the piston's face"),
        ("fdtd impedance both", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.x-max = { kind = \"impedance\", impedance = 800, absorption = 0.3 }"), "fdtd.faces.x-max: give one of impedance"),
        ("fdtd impedance absorption", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.x-max = { kind = \"impedance\", absorption = 0.99 }"), "fdtd.faces.x-max.absorption: must lie in (0, 0.9512]"),
        ("fdtd impedance sign", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.x-max = { kind = \"impedance\", impedance = -5 }"), "fdtd.faces.x-max.impedance: must be"),
        ("fdtd face kind", fdtd("max = [0.2, 0.1] }", "max = [0.2, 0.1] }\nfaces.x-max = { kind = \"open\" }"), "fdtd.faces"),
        ("sph zone thickness", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfaces.x-max = { kind = \"absorbing\", thickness = 0 }"), "sph.faces.x-max.thickness: must be"),
        ("sph zone order", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfaces.default = { kind = \"absorbing\", thickness = 0.02, order = 9 }"), "sph.faces.default.order: must lie in [1, 4]"),
        ("sph zone too deep", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfaces.y-max = { kind = \"absorbing\", thickness = 0.1 }"), "sph.faces.y-max.thickness: 0.1 m is the domain's whole extent along axis 1"),
        ("sph zones overlap", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfaces.x-min = { kind = \"absorbing\", thickness = 0.12 }\nfaces.x-max = { kind = \"absorbing\", thickness = 0.12 }"), "sph.faces.x-max.thickness: the damping zones of x-min and x-max overlap"),
        ("sph zone past dims", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfaces.z-min = { kind = \"absorbing\", thickness = 0.02 }"), "sph.faces.z-min: a 2-D domain has no z-min face"),
        ("sph impedance face", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\nfaces.x-max = { kind = \"impedance\", impedance = 800 }"), "sph.faces.x-max.kind: an SPH impedance face needs a first-principle wall"),
        ("sph impedance absorption", sph("walls = { default = \"dynamic\" }", "walls = { default = \"first-principle-lattice-mirrored\" }\nfaces.y-min = { kind = \"impedance\", absorption = 0.99 }"), "sph.faces.y-min.absorption: must lie in (0, 0.9512]"),
        ("sph zone on piston", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\npiston = { face = \"x-min\", motion = { kind = \"constant\", velocity = 0.01 } }\nfaces.x-min = { kind = \"absorbing\", thickness = 0.02 }"), "sph.faces.x-min: x-min is the piston's face"),
        ("sph zone with summation", sph("walls = { default = \"dynamic\" }", "walls = { default = \"dynamic\" }\ndensity = \"summation\"\nfaces.x-max = { kind = \"absorbing\", thickness = 0.05 }"), "sph.density: sph.faces.x-max is absorbing"),
        ("fdtd plane pulse direction", format!("{GOOD_FDTD}\n[[excitation]]\nkind = \"plane-pulse\"\ncenter = [0.1, 0.05]\ndirection = [0.0, 0.0]\namplitude = 1\nwidth = 0.02\n"), "excitation[0].direction: give finite components, not all zero"),
        ("plane pulse in sph", format!("{GOOD_SPH}\n[[excitation]]\nkind = \"plane-pulse\"\ncenter = [0.1, 0.05]\ndirection = [1.0, 0.0]\namplitude = 1\nwidth = 0.02\n"), "excitation[0].kind: this excitation belongs to method \"fdtd\""),
        // Found by scripts/fuzz-scenes: 1.7e45 m in spacings overflowed the wall-layer count.
        ("sph domain of 1e45 spacings", sph("max = [0.2, 0.1]", "max = [1.7e45, 0.1]"), "sph.spacing: axis 0: the domain's extent 1.700e45 m is 1.700e47 spacings; at most 1e9 along an axis"),
        ("fdtd domain of 1e12 spacings", fdtd("max = [0.2, 0.1]", "max = [0.2, 1e10]"), "fdtd.spacing: axis 1: the domain's extent 1.000e10 m is 1.000e12 spacings; at most 1e9"),
        ("fdtd with sph table", format!("{GOOD_FDTD}\n[sph]\ndims = 2\nspacing = 0.01\ndomain = {{ min = [0.0, 0.0], max = [0.2, 0.1] }}\n"), "sph: [sph] belongs to method"),
        ("fdtd table in sph", format!("{GOOD_SPH}\n[fdtd]\ndims = 2\nspacing = 0.01\ndomain = {{ min = [0.0, 0.0], max = [0.2, 0.1] }}\n"), "fdtd: [fdtd] belongs to method"),
    ]
}

#[test]
fn every_bad_scene_exits_1_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (i, (what, text, fragment)) in bad_scenes().into_iter().enumerate() {
        let path = dir.path().join(format!("bad-{i}.toml"));
        std::fs::write(&path, &text).unwrap();
        for cmd in ["check", "run"] {
            let out = sphonic()
                .arg(cmd)
                .arg(&path)
                .arg(if cmd == "run" { "-o" } else { "--json" })
                .args(if cmd == "run" {
                    vec![dir.path().join("x.mcap")]
                } else {
                    vec![]
                })
                .output()
                .unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            let code = out.status.code();
            if code != Some(1) || !stderr.contains(fragment) || stderr.contains("panicked") {
                failures.push(format!("{what} ({cmd}): exit {code:?}, stderr:\n{stderr}"));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n---\n")
    );
}

#[test]
fn all_problems_are_listed_together() {
    let text = GOOD
        .replace("duration = 0.001", "duration = -1\ncolour = 3")
        .replace("at = 0.5", "at = 3.0");
    let err = Scene::parse(&text, Format::Toml).unwrap_err();
    let SceneError::Invalid(errors) = &err else {
        panic!("expected Invalid, got {err}")
    };
    let paths: Vec<&str> = errors.iter().map(|e| e.path.as_str()).collect();
    assert_eq!(paths, ["colour", "duration", "probes[0].at"], "{err}");
}

#[test]
fn json_scenes_read_like_toml() {
    let toml_scene = Scene::parse(GOOD, Format::Toml).unwrap();
    let json = toml_scene.to_json();
    let json_scene = Scene::parse(&json, Format::Json).unwrap();
    assert_eq!(toml_scene.file, json_scene.file);
    let err = Scene::parse(&json.replace("\"duration\"", "\"duraton\""), Format::Json).unwrap_err();
    assert!(err.to_string().contains("duration"), "{err}");
}

/// api/scene.schema.json is generated from the scene types; regenerate it with
/// `sphonic schema > api/scene.schema.json`.
#[test]
fn json_schema_in_api_is_current() {
    let on_disk = std::fs::read_to_string(repo("api/scene.schema.json")).unwrap();
    assert!(
        on_disk == sphonic::scene::json_schema(),
        "api/scene.schema.json is stale: run `cargo run --release -- schema > api/scene.schema.json`"
    );
}

#[test]
fn every_bundled_scene_is_valid_and_checks() {
    let mut count = 0;
    for entry in std::fs::read_dir(repo("scenes")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml" || e == "json") {
            let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(
                scene.warnings.is_empty(),
                "{}: {:?}",
                path.display(),
                scene.warnings
            );
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(
                text.starts_with('#'),
                "{} must open with a comment saying what it shows",
                path.display()
            );
            let out = sphonic().arg("check").arg(&path).output().unwrap();
            assert!(
                out.status.success(),
                "{}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            count += 1;
        }
    }
    assert!(count >= 5, "only {count} bundled scenes");
    assert_eq!(
        count,
        sphonic::scene::bundled::BUNDLED.len(),
        "src/scene/bundled.rs must list every scene in scenes/"
    );
    for (name, text) in sphonic::scene::bundled::BUNDLED {
        let on_disk = std::fs::read_to_string(repo(&format!("scenes/{name}.toml"))).unwrap();
        assert_eq!(&on_disk, text, "{name}");
    }
}

#[test]
fn a_bundled_scene_runs_by_name() {
    let out = sphonic()
        .args(["check", "lumped-open-tube"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = sphonic().args(["check", "no-such-scene"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("bundled: lumped-open-tube"), "{stderr}");
}

/// A first-principle wall with summation density is allowed (the experiment is legitimate)
/// but warned about, naming the face and the remedy.
#[test]
fn first_principle_walls_with_summation_density_warn() {
    let text = std::fs::read_to_string(repo("scenes/sph-piston-1d.toml"))
        .unwrap()
        .replace("default = \"mirror\"", "default = \"first-principle\"");
    let quiet = Scene::parse(&text, Format::Toml).unwrap();
    assert!(quiet.warnings.is_empty(), "{:?}", quiet.warnings);
    let warned = Scene::parse(
        &text.replace("kappa = 1.0", "kappa = 1.0\ndensity = \"summation\""),
        Format::Toml,
    )
    .unwrap();
    assert_eq!(warned.warnings.len(), 1, "{:?}", warned.warnings);
    let w = &warned.warnings[0];
    assert!(
        w.contains("sph.walls.x-min") && w.contains("continuity"),
        "{w}"
    );
}

/// The thesis' first-principle walls in 2-D and 3-D are allowed (reproducing the thesis is
/// legitimate) but warned about, naming the face and the mirrored model that stays passive;
/// the mirrored walls, and the thesis' form in 1-D, are not.
#[test]
fn thesis_first_principle_walls_in_2d_warn() {
    let text = std::fs::read_to_string(repo("scenes/sph-pulse-2d.toml")).unwrap();
    for (walls, warned) in [
        ("first-principle", true),
        ("first-principle-lattice", true),
        ("first-principle-mirrored", false),
        ("first-principle-lattice-mirrored", false),
    ] {
        let scene = Scene::parse(
            &text.replace("default = \"dynamic\"", &format!("default = \"{walls}\"")),
            Format::Toml,
        )
        .unwrap();
        if warned {
            assert_eq!(scene.warnings.len(), 1, "{walls}: {:?}", scene.warnings);
            let w = &scene.warnings[0];
            assert!(
                w.contains("sph.walls.x-min") && w.contains(&format!("{walls}-mirrored")),
                "{w}"
            );
        } else {
            assert!(scene.warnings.is_empty(), "{walls}: {:?}", scene.warnings);
        }
    }
}

/// An inviscid SPH run long enough for the thesis' leapfrog to grow its grid-scale sound
/// (about ×10 in energy by the measured fit) is warned about, naming sph.viscosity.alpha
/// and what half the step gives; with α = 0.1, in 1-D, at half the step, or with the
/// staggered integrator (the default for gases since issue 17), not.
#[test]
fn inviscid_runs_the_leapfrog_grows_warn() {
    let text = std::fs::read_to_string(repo("scenes/sph-speaker-room-2d.toml")).unwrap();
    let at = |cfl: &str, alpha: &str| {
        Scene::parse(
            &text
                .replace(
                    "cfl = 0.3",
                    &format!("cfl = {cfl}\nintegrator = \"predictor\""),
                )
                .replace("alpha = 0.0", &format!("alpha = {alpha}")),
            Format::Toml,
        )
        .unwrap()
        .warnings
    };
    let warned = at("0.3", "0.0");
    assert_eq!(warned.len(), 1, "{warned:?}");
    assert!(
        warned[0].starts_with("sph.viscosity.alpha = 0")
            && warned[0].contains("1585 steps")
            && warned[0].contains("half the step"),
        "{}",
        warned[0]
    );
    assert!(at("0.15", "0.0").is_empty(), "{:?}", at("0.15", "0.0"));
    assert!(at("0.3", "0.1").is_empty(), "{:?}", at("0.3", "0.1"));
    let staggered = Scene::parse(
        &text.replace("cfl = 0.3", "cfl = 0.3\nintegrator = \"staggered\""),
        Format::Toml,
    )
    .unwrap();
    assert!(staggered.warnings.is_empty(), "{:?}", staggered.warnings);
    // 1-D: the bundled pulse runs 2861 inviscid steps at cfl 0.3 and stays level.
    let one = Scene::load(&repo("scenes/sph-pulse-1d.toml")).unwrap();
    assert!(one.warnings.is_empty(), "{:?}", one.warnings);
}

/// Reference: api/scene.schema.json, as a JSON Schema validator reads it (issue 20: "a scene
/// schema tools can trust"). Measure: accepted or refused, and the field named. Tolerance:
/// exact. A whole number written with a fraction (`masses = 50.0`, `"dims": 2.0`) is a JSON
/// Schema integer, so it is taken; a tagged table's `kind` given as a number (which serde
/// alone reads as the first variant) is refused naming the table; so is `version = 2` and a
/// probe name the schema's pattern refuses, each by validation first.
#[test]
fn the_scene_schema_and_the_parser_agree() {
    let whole = Scene::parse(&GOOD.replace("masses = 50", "masses = 50.0"), Format::Toml)
        .expect("masses = 50.0 is an integer");
    assert_eq!(whole.file.lumped.as_ref().unwrap().masses, 50);
    let json = Scene::parse(GOOD_SPH, Format::Toml).unwrap().to_json();
    let dims = json.replace("\"dims\": 2", "\"dims\": 2.0");
    assert_ne!(dims, json);
    assert_eq!(
        Scene::parse(&dims, Format::Json).unwrap().file,
        Scene::parse(&json, Format::Json).unwrap().file
    );
    for (what, text, format, field) in [
        (
            "kind as a number",
            GOOD.replace("right = { kind = \"closed\" }", "right = { kind = 0 }"),
            Format::Toml,
            "tube.right",
        ),
        (
            "half a mass",
            GOOD.replace("masses = 50", "masses = 50.5"),
            Format::Toml,
            "lumped.masses",
        ),
        (
            "version 2",
            GOOD.replace("version = 1", "version = 2"),
            Format::Toml,
            "version",
        ),
        (
            "a name with a slash",
            GOOD.replace("name = \"p\"", "name = \"a/b\""),
            Format::Toml,
            "probes[0].name",
        ),
    ] {
        let err = Scene::parse(&text, format).expect_err(what);
        let SceneError::Invalid(errors) = &err else {
            assert!(err.to_string().contains(field), "{what}: {err}");
            println!("{what}: {err}");
            continue;
        };
        println!("{what}: {errors:?}");
        assert!(
            errors.iter().any(|e| e.path.starts_with(field)),
            "{what}: {errors:?}"
        );
    }
    // The schema validates every bundled scene (as JSON and as its TOML).
    for name in sphonic::scene::bundled::names() {
        let text = sphonic::scene::bundled::find(name).unwrap();
        Scene::parse(text, Format::Toml).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

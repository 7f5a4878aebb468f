//! The stability study: a grid of runs of one scene over one or two varied parameters, each
//! classified stable, diverged (with its cause and time) or inaccurate (error against the
//! reference above a threshold), drawn as a map.
//!
//! A parameter is a path into the scene (`sph.cfl`, `sph.walls.default`,
//! `excitation[0].amplitude`, `tube.right.motion.amplitude`), so any field can be varied;
//! the values are JSON (numbers, strings, booleans) or bare words taken as strings.

use super::study::{
    ReferenceSpec, build_reference, csv_field, parse_values, probe_error, spacing_of,
    validate_variant,
};
use crate::run::{Outcome, RunOptions};
use crate::scene::{Method, SceneFile};
use crate::sim::sph::gpu::{Formulation, GpuSph, device};
use crate::sim::{self, Backend, Simulation};
use crate::sink::Sink;
use crate::sink::memory::MemorySink;
use serde_json::Value;

/// One varied parameter.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Axis {
    pub path: String,
    pub values: Vec<Value>,
}

impl Axis {
    /// `PATH=v1,v2,...` or `PATH=FROM:TO:STEP`.
    pub fn parse(text: &str) -> Result<Axis, String> {
        let (path, values) = text
            .split_once('=')
            .ok_or_else(|| format!("--vary {text:?}: give PATH=v1,v2,... or PATH=FROM:TO:STEP"))?;
        let path = path.trim();
        if path.is_empty() {
            return Err(format!("--vary {text:?}: the path is empty"));
        }
        let values: Vec<Value> = if values.contains(':') {
            parse_values(values, &format!("--vary {path}"))?
                .into_iter()
                .map(Value::from)
                .collect()
        } else {
            values
                .split(',')
                .map(|v| {
                    let v = v.trim();
                    serde_json::from_str(v).unwrap_or_else(|_| Value::String(v.to_string()))
                })
                .collect()
        };
        if values.is_empty() || values.len() > 64 {
            return Err(format!("--vary {path}: give 1 to 64 values"));
        }
        Ok(Axis {
            path: path.to_string(),
            values,
        })
    }
}

/// Sets the field at `path` (dot-separated keys, `[i]` indices) in a scene's JSON. The
/// last key may be new; everything before it must exist.
pub fn set_path(root: &mut Value, path: &str, new: Value) -> Result<(), String> {
    let mut steps: Vec<(String, Option<usize>)> = Vec::new();
    for part in path.split('.') {
        let (key, index) = match part.split_once('[') {
            Some((k, rest)) => {
                let i = rest
                    .strip_suffix(']')
                    .and_then(|s| s.parse::<usize>().ok())
                    .ok_or_else(|| format!("{path}: {part:?} is not KEY or KEY[INDEX]"))?;
                (k.to_string(), Some(i))
            }
            None => (part.to_string(), None),
        };
        steps.push((key, index));
    }
    let mut at = root;
    let last = steps.len() - 1;
    for (n, (key, index)) in steps.into_iter().enumerate() {
        let obj = at
            .as_object_mut()
            .ok_or_else(|| format!("{path}: {key:?} is not inside a table"))?;
        if n == last && index.is_none() {
            obj.insert(key, new);
            return Ok(());
        }
        let child = obj
            .get_mut(&key)
            .ok_or_else(|| format!("{path}: the scene has no {key:?} here"))?;
        at = match index {
            Some(i) => {
                let arr = child
                    .as_array_mut()
                    .ok_or_else(|| format!("{path}: {key:?} is not a list"))?;
                let len = arr.len();
                arr.get_mut(i)
                    .ok_or_else(|| format!("{path}: {key} has {len} entries, no [{i}]"))?
            }
            None => child,
        };
        if n == last {
            *at = new;
            return Ok(());
        }
    }
    Ok(())
}

/// Which arithmetic runs the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// The CPU solvers (SPH on sph-cpu).
    F64,
    /// sph-gpu with perturbation variables.
    F32,
    /// sph-gpu with absolute positions, density and pressure: the thesis' float32 gas.
    F32Naive,
}

/// What became of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Class {
    Stable,
    Diverged,
    Inaccurate,
    /// The variant was invalid or could not be built or measured.
    Failed,
}

impl Class {
    pub fn name(self) -> &'static str {
        match self {
            Class::Stable => "stable",
            Class::Diverged => "diverged",
            Class::Inaccurate => "inaccurate",
            Class::Failed => "failed",
        }
    }
}

/// One cell of the map.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Cell {
    /// The values of the axes, in axis order.
    pub values: Vec<Value>,
    pub class: Class,
    /// Why, in words: the divergence's cause and time, the error against its threshold.
    pub detail: String,
    pub error: Option<f64>,
    /// Simulated time of the divergence, s.
    pub diverged_at: Option<f64>,
    pub wall_seconds: f64,
}

/// A finished stability study.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Stability {
    pub scene: String,
    pub precision: Precision,
    pub threshold: f64,
    /// What each run was measured against (or why none).
    pub reference: String,
    pub axes: Vec<Axis>,
    pub cells: Vec<Cell>,
}

fn build(scene: &crate::scene::Scene, precision: Precision) -> Result<Box<dyn Simulation>, String> {
    match (precision, scene.method()) {
        (Precision::F64, Method::Sph) => {
            sim::build(scene, Backend::SphCpu).map_err(|e| e.to_string())
        }
        (Precision::F64, _) => sim::build(scene, Backend::Auto).map_err(|e| e.to_string()),
        (Precision::F32, Method::Sph) => {
            sim::build(scene, Backend::SphGpu).map_err(|e| e.to_string())
        }
        (Precision::F32Naive, Method::Sph) => {
            let gpu = device::acquire(true).map_err(|e| format!("sph-gpu: {e}"))?;
            Ok(Box::new(GpuSph::new(scene, gpu, Formulation::Naive)?))
        }
        (_, m) => Err(format!(
            "--precision f32 and f32-naive run SPH on the GPU; a {} scene runs in f64",
            m.as_str()
        )),
    }
}

/// Runs the grid. `reference`: None measures nothing (cells are stable or diverged).
pub fn stability(
    file: &SceneFile,
    axes: &[Axis],
    precision: Precision,
    reference: Option<&ReferenceSpec>,
    threshold: f64,
    mut progress: impl FnMut(&Cell),
) -> Result<Stability, String> {
    if axes.is_empty() || axes.len() > 2 {
        return Err("--vary: give one or two parameters".into());
    }
    if precision != Precision::F64 && file.method != Method::Sph {
        return Err(format!(
            "--precision f32 and f32-naive run SPH on the GPU; a {} scene runs in f64",
            file.method.as_str()
        ));
    }
    let base = serde_json::to_value(file).expect("a scene serialises");
    // Every path must apply to the scene before anything runs.
    for a in axes {
        let mut probe = base.clone();
        set_path(&mut probe, &a.path, a.values[0].clone())?;
    }
    let combos: Vec<Vec<Value>> = match axes {
        [a] => a.values.iter().map(|v| vec![v.clone()]).collect(),
        [a, b] => b
            .values
            .iter()
            .flat_map(|y| a.values.iter().map(move |x| vec![x.clone(), y.clone()]))
            .collect(),
        _ => unreachable!("one or two axes"),
    };
    let mut cells = Vec::new();
    for values in combos {
        let cell = run_cell(&base, axes, &values, precision, reference, threshold);
        progress(&cell);
        cells.push(cell);
    }
    Ok(Stability {
        scene: file.name.clone().unwrap_or_else(|| "scene".into()),
        precision,
        threshold,
        reference: match reference {
            None => "none (cells are stable or diverged)".into(),
            Some(ReferenceSpec::Analytic) => "analytic free-field solution".into(),
            Some(ReferenceSpec::Fdtd(s)) => match s {
                Some(s) => format!("FDTD twin at {s} m"),
                None => "FDTD twin of each variant at half its spacing".into(),
            },
            Some(ReferenceSpec::File(p)) => format!("run file {}", p.display()),
        },
        axes: axes.to_vec(),
        cells,
    })
}

fn run_cell(
    base: &Value,
    axes: &[Axis],
    values: &[Value],
    precision: Precision,
    reference: Option<&ReferenceSpec>,
    threshold: f64,
) -> Cell {
    let failed = |detail: String| Cell {
        values: values.to_vec(),
        class: Class::Failed,
        detail,
        error: None,
        diverged_at: None,
        wall_seconds: 0.0,
    };
    let mut json = base.clone();
    for (a, v) in axes.iter().zip(values) {
        if let Err(e) = set_path(&mut json, &a.path, v.clone()) {
            return failed(e);
        }
    }
    let file: SceneFile = match serde_json::from_value(json) {
        Ok(f) => f,
        Err(e) => return failed(format!("invalid variant: {e}")),
    };
    let scene = match validate_variant(&file) {
        Ok(s) => s,
        Err(e) => return failed(format!("invalid variant: {e}")),
    };
    let mut solver = match build(&scene, precision) {
        Ok(s) => s,
        Err(e) => return failed(e),
    };
    let mut sink = MemorySink::default();
    let summary = {
        let mut sinks: Vec<&mut dyn Sink> = vec![&mut sink];
        crate::run::run(&scene, solver.as_mut(), &mut sinks, &RunOptions::default())
    };
    let mut cell = Cell {
        values: values.to_vec(),
        class: Class::Stable,
        detail: String::new(),
        error: None,
        diverged_at: None,
        wall_seconds: summary.wall_seconds,
    };
    match &summary.outcome {
        Outcome::Diverged(d) => {
            cell.class = Class::Diverged;
            cell.diverged_at = Some(d.time);
            cell.detail = format!("at t = {:.3e} s ({}): {}", d.time, d.location, d.cause);
            return cell;
        }
        Outcome::Failed { error } => {
            cell.class = Class::Failed;
            cell.detail = error.clone();
            return cell;
        }
        Outcome::Cancelled => {
            cell.class = Class::Failed;
            cell.detail = "cancelled".into();
            return cell;
        }
        Outcome::Succeeded => {}
    }
    let Some(spec) = reference else {
        cell.detail = "ran to the end".into();
        return cell;
    };
    // The reference of this variant: its own pulse, or its FDTD twin at a quarter of twice
    // its spacing (build_reference's default, capped in cells), i.e. at half its spacing.
    let twice = spacing_of(&file).map_or(1.0, |s| 2.0 * s);
    let measured = build_reference(&file, spec, twice)
        .and_then(|(r, _)| probe_error(&scene.file.probes, &sink.frames, &r));
    match measured {
        Ok(m) => {
            cell.error = Some(m.relative_l2);
            if m.relative_l2 > threshold {
                cell.class = Class::Inaccurate;
                cell.detail = format!(
                    "relative L2 error {:.3e} exceeds the threshold {threshold}",
                    m.relative_l2
                );
            } else {
                cell.detail = format!("relative L2 error {:.3e}", m.relative_l2);
            }
        }
        Err(e) => {
            cell.class = Class::Failed;
            cell.detail = format!("could not measure against the reference: {e}");
        }
    }
    cell
}

fn label(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

impl Stability {
    /// Writes stability.csv, stability.json and the map (stability.svg, stability.png).
    pub fn write(&self, dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, String> {
        use super::chart::MapChart;
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut csv = self
            .axes
            .iter()
            .map(|a| a.path.clone())
            .collect::<Vec<_>>()
            .join(",");
        csv.push_str(",class,relative_l2,diverged_at_s,wall_seconds,detail\n");
        for c in &self.cells {
            let vals: Vec<String> = c.values.iter().map(|v| csv_field(&label(v))).collect();
            csv.push_str(&format!(
                "{},{},{},{},{:.6},{}\n",
                vals.join(","),
                c.class.name(),
                c.error.map_or(String::new(), |e| format!("{e:.6e}")),
                c.diverged_at.map_or(String::new(), |t| format!("{t:.6e}")),
                c.wall_seconds,
                csv_field(&c.detail)
            ));
        }
        let mut written = Vec::new();
        let path = dir.join("stability.csv");
        std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
        let path = dir.join("stability.json");
        std::fs::write(
            &path,
            serde_json::to_string_pretty(self).expect("serialisable"),
        )
        .map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
        let machine = crate::bench::Machine::detect();
        let x = &self.axes[0];
        let (y_label, y_values) = match self.axes.get(1) {
            Some(a) => (a.path.clone(), a.values.iter().map(label).collect()),
            None => (String::new(), vec![String::new()]),
        };
        let nx = x.values.len();
        let map = MapChart {
            title: format!("Stability map of {}", self.scene),
            x_label: x.path.clone(),
            y_label,
            x_values: x.values.iter().map(label).collect(),
            y_values,
            cells: self
                .cells
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let text = match c.class {
                        Class::Diverged => {
                            format!("diverged {:.2e} s", c.diverged_at.unwrap_or(f64::NAN))
                        }
                        Class::Inaccurate | Class::Stable => match c.error {
                            Some(e) => format!("{} {e:.2e}", c.class.name()),
                            None => c.class.name().to_string(),
                        },
                        Class::Failed => "failed".into(),
                    };
                    (i % nx, i / nx, c.class as usize, text)
                })
                .collect(),
            classes: vec!["stable", "diverged", "inaccurate", "failed"],
            caption: format!(
                "{} precision; inaccurate: relative L2 > {} against {}; {} ({} threads)",
                match self.precision {
                    Precision::F64 => "f64",
                    Precision::F32 => "f32",
                    Precision::F32Naive => "f32-naive",
                },
                self.threshold,
                self.reference,
                machine.cpu,
                machine.threads
            ),
        };
        written.extend(map.write(dir, "stability")?);
        Ok(written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_set_nested_fields_and_refuse_missing_parents() {
        let mut v = serde_json::json!({"sph": {"cfl": 0.3}, "excitation": [{"amplitude": 1.0}]});
        set_path(&mut v, "sph.cfl", Value::from(0.9)).unwrap();
        set_path(&mut v, "sph.dt", Value::from(1e-6)).unwrap();
        set_path(&mut v, "excitation[0].amplitude", Value::from(5.0)).unwrap();
        assert_eq!(v["sph"]["cfl"], 0.9);
        assert_eq!(v["sph"]["dt"], 1e-6);
        assert_eq!(v["excitation"][0]["amplitude"], 5.0);
        assert!(
            set_path(&mut v, "fdtd.courant", Value::from(1))
                .unwrap_err()
                .contains("no \"fdtd\"")
        );
        assert!(
            set_path(&mut v, "excitation[3].amplitude", Value::from(1))
                .unwrap_err()
                .contains("no [3]")
        );
    }

    #[test]
    fn axes_parse_lists_ranges_and_words() {
        let a = Axis::parse("sph.walls.default=dynamic,mirror").unwrap();
        assert_eq!(
            a.values,
            vec![Value::from("dynamic"), Value::from("mirror")]
        );
        let a = Axis::parse("sph.cfl=0.2:0.6:0.2").unwrap();
        assert_eq!(a.values.len(), 3);
        assert!(Axis::parse("sph.cfl").is_err());
        assert!(Axis::parse("x=0:1000:0.001").is_err());
    }
}

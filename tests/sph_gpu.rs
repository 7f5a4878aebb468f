//! `sph-gpu` against its references: the WGSL kernels validate (naga, no adapter needed), and
//! on an adapter (Mesa's lavapipe in CI) the GPU solver's probe signals equal the CPU
//! reference solver's (`sph-cpu`, f64) at acoustic amplitudes, while the naive float32
//! formulation does not.
//!
//! Without an adapter these tests say they are skipped and why; with
//! `SPHONIC_REQUIRE_GPU=1` (set by .ci/run) a missing adapter fails them.

mod common;

use common::{bundled, parse};
use sphonic::run::{Outcome, RunOptions, RunSummary};
use sphonic::scene::Scene;
use sphonic::sim::sph::gpu::{self, Formulation, GpuSph, device};
use sphonic::sim::sph::{SphSolver, StageOutputs};
use sphonic::sim::{self, Backend, Simulation};
use sphonic::sink::Sink;
use sphonic::sink::memory::MemorySink;

/// Reference: naga's WGSL front end and validator. Every kernel file (with the common
/// header) parses and validates, the uniform `Params` has the size of the Rust struct, and
/// the control block's clock and records sit where `params` says.
#[test]
fn every_shader_validates_and_params_match_the_rust_struct() {
    for (stem, entry, src) in gpu::KERNELS {
        let text = gpu::shader_source(src);
        let module = naga::front::wgsl::parse_str(&text)
            .unwrap_or_else(|e| panic!("{stem}.wgsl: {}", e.emit_to_string(&text)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{stem}.wgsl: {}", e.emit_to_string(&text)));
        assert!(
            module.entry_points.iter().any(|e| e.name == entry),
            "{stem}.wgsl has no entry point {entry}"
        );
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        let (_, params) = module
            .global_variables
            .iter()
            .find(|(_, g)| g.name.as_deref() == Some("P"))
            .expect("P");
        let size = layouter[params.ty].size as usize;
        assert_eq!(
            size,
            std::mem::size_of::<gpu::params::Params>(),
            "{stem}.wgsl: WGSL Params is {size} bytes, the Rust struct {}",
            std::mem::size_of::<gpu::params::Params>()
        );
        // The control block: the clock (`params::Clock`) after the counters, the records
        // after the clock.
        let (_, control) = module
            .global_variables
            .iter()
            .find(|(_, g)| g.name.as_deref() == Some("C"))
            .expect("C");
        let naga::TypeInner::Struct { members, .. } = &module.types[control.ty].inner else {
            panic!("{stem}.wgsl: C is not a struct")
        };
        let offset = |name: &str| {
            members
                .iter()
                .find(|m| m.name.as_deref() == Some(name))
                .map(|m| m.offset as u64)
        };
        assert_eq!(offset("dt"), Some(gpu::params::CLOCK_OFFSET), "{stem}.wgsl");
        assert_eq!(
            offset("history"),
            Some(gpu::params::HISTORY_OFFSET),
            "{stem}.wgsl"
        );
    }
}

/// Reference: the Rust side of every kernel: `pipelines` (the bind group layouts),
/// `params::WG` and the constants `params::wgsl_constants` writes. Measure: naga's
/// reflection of each entry point, as compiled (`pipelines::kernel_source`). Each kernel
/// runs `WG` threads per workgroup (stage `control`: one), and every resource it uses sits
/// where its own layout puts one of its kind: group 0 binding 0 the uniform `Params`,
/// group 0 bindings 1..=STORAGE_BINDINGS storage, read-only exactly where the kernel's file
/// writes the buffer nowhere (and it holds no atomics), group 1 (stage `control` alone)
/// binding 0 the dispatch sizes; the layout holds nothing the kernel does not use. No kernel
/// writes a shared constant as a literal (`@workgroup_size(256)`, `C.counters[2]`).
#[test]
fn every_kernel_binds_what_the_rust_side_lays_out() {
    use gpu::pipelines::{Access, STORAGE_BINDINGS, groups_of, kernel_source};
    let mut read_only = 0;
    for (k, (stem, entry, src)) in gpu::KERNELS.into_iter().enumerate() {
        let compiled = kernel_source(k);
        let text = compiled.text;
        for literal in [
            "@workgroup_size(256)",
            "C.counters[0",
            "C.counters[1",
            "C.counters[2",
        ] {
            assert!(!src.contains(literal), "{stem}.wgsl writes {literal}");
        }
        let module = naga::front::wgsl::parse_str(&text).unwrap();
        let info = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap();
        let (index, ep) = module
            .entry_points
            .iter()
            .enumerate()
            .find(|(_, e)| e.name == entry)
            .unwrap_or_else(|| panic!("{stem}.wgsl has no entry point {entry}"));
        // Stage `control` is one thread (the clock and the step's record); every other
        // kernel a workgroup of `WG`.
        let threads = if stem == "control" {
            1
        } else {
            gpu::params::WG
        };
        assert_eq!(
            ep.workgroup_size,
            [threads, 1, 1],
            "{entry}: workgroup size"
        );
        let uses = info.get_entry_point(index);
        let mut used = Vec::new();
        for (handle, global) in module.global_variables.iter() {
            if uses[handle].is_empty() {
                continue;
            }
            let Some(b) = &global.binding else { continue };
            used.push((b.group, b.binding));
            let kind = &global.space;
            if b.group == 0 {
                let laid = compiled.bindings.iter().find(|(x, _)| *x == b.binding);
                let expected = match kind {
                    naga::AddressSpace::Uniform => Access::Uniform,
                    naga::AddressSpace::Storage { access }
                        if access.contains(naga::StorageAccess::STORE) =>
                    {
                        Access::ReadWrite
                    }
                    _ => Access::ReadOnly,
                };
                assert_eq!(
                    laid.map(|(_, a)| *a),
                    Some(expected),
                    "{entry}: binding {} as declared and as laid out",
                    b.binding
                );
                read_only += (expected == Access::ReadOnly) as usize;
            }
            match (b.group, b.binding) {
                (0, 0) => assert_eq!(
                    *kind,
                    naga::AddressSpace::Uniform,
                    "{entry}: @group(0) @binding(0) is not the uniform Params"
                ),
                (0, k) => {
                    assert!(
                        k <= STORAGE_BINDINGS,
                        "{entry}: binding {k} is past the layout"
                    );
                    assert!(
                        matches!(kind, naga::AddressSpace::Storage { .. }),
                        "{entry}: binding {k} is {kind:?}, not storage"
                    );
                }
                (1, 0) => {
                    assert_eq!(
                        groups_of(stem),
                        2,
                        "{entry} uses group 1, which only control has"
                    );
                    assert!(
                        matches!(kind, naga::AddressSpace::Storage { .. }),
                        "{entry}: group 1 is {kind:?}"
                    );
                }
                (g, k) => panic!("{entry}: @group({g}) @binding({k}) is in no layout"),
            }
        }
        used.sort();
        let laid: Vec<_> = compiled.bindings.iter().map(|(b, _)| (0, *b)).collect();
        let group0: Vec<_> = used.iter().copied().filter(|(g, _)| *g == 0).collect();
        assert_eq!(group0, laid, "{entry}: bindings used and laid out");
        println!("{entry}: binds {:?}", compiled.bindings);
        assert!(!used.is_empty(), "{entry} binds nothing");
    }
    println!(
        "{read_only} read-only storage bindings over {} kernels",
        gpu::KERNELS.len()
    );
    assert!(read_only > 0, "no kernel binds a buffer read-only");
}

/// A device for the tests, or None (skipped) when the machine has no adapter at all.
fn gpu() -> Option<device::Gpu> {
    // Mesa's loader wants a runtime directory; CI containers often have none.
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // SAFETY: set once, before any thread of this test reads the environment.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    match device::acquire(true) {
        Ok(g) => Some(g),
        Err(e) if std::env::var_os("SPHONIC_REQUIRE_GPU").is_some() => {
            panic!("SPHONIC_REQUIRE_GPU is set but there is no GPU adapter: {e}")
        }
        Err(e) => {
            eprintln!("skipped: no GPU adapter ({e})");
            None
        }
    }
}

fn run(scene: &Scene, solver: &mut dyn Simulation) -> (MemorySink, RunSummary) {
    let mut sink = MemorySink::default();
    let summary = {
        let mut sinks: Vec<&mut dyn Sink> = vec![&mut sink];
        sphonic::run::run(scene, solver, &mut sinks, &RunOptions::default())
    };
    (sink, summary)
}

/// Largest relative L2 difference, over the scene's probes, of `gpu` against `cpu`.
fn worst_l2(cpu: &MemorySink, gpu: &MemorySink, n_probes: usize) -> f64 {
    (0..n_probes)
        .map(|i| sphonic::analysis::relative_l2(&gpu.pressure(i), &cpu.pressure(i)))
        .fold(0.0, f64::max)
}

/// Runs a scene on sph-cpu and on sph-gpu (both formulations); returns
/// (steps, L2 of the perturbation form, L2 of the naive form, peak |p'| of the CPU run).
fn compare(scene: &Scene, g: device::Gpu, naive_too: bool) -> (u64, f64, Option<f64>, f64) {
    let mut cpu = sim::build(scene, Backend::SphCpu).unwrap();
    let (c, cs) = run(scene, cpu.as_mut());
    assert_eq!(cs.outcome, Outcome::Succeeded);
    let n = scene.file.probes.len();
    let peak = (0..n)
        .map(|i| sphonic::analysis::peak(&c.pressure(i)))
        .fold(0.0, f64::max);
    let mut solver = GpuSph::new(scene, g, Formulation::Perturbation).unwrap();
    let (gp, gs) = run(scene, &mut solver);
    assert_eq!(gs.outcome, Outcome::Succeeded, "{:?}", gs.outcome);
    assert_eq!(gs.probe_samples, cs.probe_samples);
    let l2 = worst_l2(&c, &gp, n);
    let naive = naive_too.then(|| {
        let g = device::acquire(true).unwrap();
        let mut solver = GpuSph::new(scene, g, Formulation::Naive).unwrap();
        let (gn, ns) = run(scene, &mut solver);
        if ns.outcome != Outcome::Succeeded {
            return f64::INFINITY;
        }
        worst_l2(&c, &gn, n)
    });
    (cs.steps, l2, naive, peak)
}

/// Per fluid particle of `cpu`, its counterpart in `gpu` (the same rest position: both
/// solvers start from one lattice; sph-cpu re-sorts its fluid, sph-gpu does not).
fn matched(cpu: &StageOutputs, gpu: &StageOutputs, spacing: f64) -> Vec<(usize, usize)> {
    let key = |x: &[f64; 3]| x.map(|c| (c / (1e-3 * spacing)).round() as i64);
    let at: std::collections::HashMap<_, _> = (0..gpu.rest.len())
        .map(|b| (key(&gpu.rest[b]), b))
        .collect();
    (0..cpu.rest.len())
        .filter(|&a| cpu.fluid[a])
        .map(|a| (a, at[&key(&cpu.rest[a])]))
        .collect()
}

/// Relative L2, over the matched pairs, of `of(gpu)` against `of(cpu)` (vectors by their
/// components).
fn stage_l2<const K: usize>(pairs: &[(usize, usize)], of: impl Fn(bool, usize) -> [f64; K]) -> f64 {
    let (mut diff, mut norm) = (0.0, 0.0);
    for &(a, b) in pairs {
        let (c, g) = (of(true, a), of(false, b));
        for k in 0..K {
            diff += (g[k] - c[k]).powi(2);
            norm += c[k].powi(2);
        }
    }
    (diff / norm).sqrt()
}

/// The CPU solver's stage outputs after `steps` steps.
fn cpu_stage_outputs<const D: usize>(scene: &Scene, steps: usize) -> StageOutputs {
    let mut solver = SphSolver::<D>::new(scene);
    for _ in 0..steps {
        solver.step().unwrap();
    }
    solver.stage_outputs()
}

/// Reference: sph-cpu's rate stages (`density`, `walls`, `interactions`) on the same
/// particles. Measure: relative L2 over the fluid particles of each stage's output (the
/// acceleration, dρ/dt and de/dt; with summation density also ρ − ρ0) after 20 steps of a
/// 1 Pa pulse at the walls, when the velocity field has grown (at t = 0 it is zero, and so
/// are dρ/dt and de/dt); both solvers start from one lattice, so their states differ only by float32
/// rounding. 2-D and 3-D boxes, mirror (3-D: corner mirror) and Adami walls, continuity
/// and summation density; a first-principle (face force) and a dynamic box. Tolerance: 1e-3
/// each.
#[test]
fn each_rate_stage_matches_the_cpu_in_2d_and_3d() {
    let Some(g) = gpu() else { return };
    let steps = 20;
    for (dims, walls, density) in [
        (2, "mirror", "continuity"),
        (2, "adami", "continuity"),
        (3, "mirror-corner", "continuity"),
        (3, "adami", "continuity"),
        (2, "mirror", "summation"),
        (3, "adami", "summation"),
        (2, "first-principle", "continuity"),
        (3, "dynamic", "continuity"),
    ] {
        // In 2-D the pulse starts 4 and 6 spacings from two walls (the box's centre is 20
        // from each, too far for the walls' stages to matter after 20 steps); the 3-D box is
        // 6 spacings across.
        let text = common::pulse_box_text(dims, walls, steps)
            .replace(
                "kappa = 1.3",
                &format!("kappa = 1.3\ndensity = \"{density}\""),
            )
            .replace("center = [0.1, 0.1]", "center = [0.02, 0.03]");
        let scene = parse(&text);
        let cpu = match dims {
            2 => cpu_stage_outputs::<2>(&scene, steps),
            _ => cpu_stage_outputs::<3>(&scene, steps),
        };
        let mut solver = GpuSph::new(&scene, g.clone(), Formulation::Perturbation).unwrap();
        for _ in 0..steps {
            solver.step().unwrap();
        }
        let gpu = solver.stage_outputs();
        let spacing = scene.file.sph.as_ref().unwrap().spacing;
        let pairs = matched(&cpu, &gpu, spacing);
        let side = |is_cpu: bool| if is_cpu { &cpu } else { &gpu };
        let rho0 = scene.medium.density;
        let mut figures = vec![
            (
                "acceleration",
                stage_l2(&pairs, |c, a| side(c).acceleration[a]),
            ),
            (
                "density rate",
                stage_l2(&pairs, |c, a| [side(c).density_rate[a]]),
            ),
            (
                "energy rate",
                stage_l2(&pairs, |c, a| [side(c).energy_rate[a]]),
            ),
        ];
        if density == "summation" {
            figures.push((
                "density",
                stage_l2(&pairs, |c, a| [side(c).density[a] - rho0]),
            ));
        }
        println!(
            "{dims}-D {walls}, {density}, {} fluid particles after {steps} steps: GPU/CPU relative L2 {}",
            pairs.len(),
            figures
                .iter()
                .map(|(name, l2)| format!("{name} {l2:.2e}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        assert_eq!(pairs.len(), solver.particle_counts().fluid);
        for (name, l2) in figures {
            assert!(
                l2 < 1e-3,
                "{dims}-D {walls} {density}: {name} relative L2 {l2:.3e} ≥ 1e-3"
            );
        }
    }
}

/// The bundled 1-D piston scene with the piston speed for a 1 Pa (94 dB) step.
fn piston_1pa() -> Scene {
    parse(&piston_1pa_text())
}

fn piston_1pa_text() -> String {
    let text = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml")).unwrap();
    let u0 = 1.0 / (1.204 * 343.25);
    text.replace("velocity = 0.01,", &format!("velocity = {u0},"))
}

/// Reference: sph-cpu (f64) on the same particles. Measure: relative L2 of every probe's
/// pressure over 2060 steps, 1-D piston at 1 Pa, mirror walls. Tolerance: 1e-3 for the
/// perturbation form; the naive float32 form (absolute positions, density, energy,
/// pressure) must miss it: the thesis' single-precision failure.
#[test]
fn piston_1d_matches_the_cpu_at_1_pa_and_the_naive_form_does_not() {
    let Some(g) = gpu() else { return };
    let scene = piston_1pa();
    let (steps, l2, naive, peak) = compare(&scene, g, true);
    let naive = naive.unwrap();
    println!(
        "1-D piston, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e} (perturbation), {naive:.3e} (naive float32)"
    );
    assert!(steps >= 2000);
    assert!(l2 < 1e-3, "perturbation form: relative L2 {l2:.3e} ≥ 1e-3");
    assert!(
        naive > 1e-3,
        "the naive float32 form matched the CPU ({naive:.3e}); the test no longer shows the failure"
    );
}

/// Steps of the 2-D and 3-D box comparisons: several transits of the box (the 2-D box is
/// 40 spacings long, the 3-D one 16; sound crosses 0.39 spacings a step), short enough for
/// lavapipe, where a 3-D step takes ~0.1 s. The 1-D runs keep their 2000 steps (a float32
/// error that grows with time shows there first, and they are cheap).
fn box_steps(dims: usize) -> usize {
    if dims == 3 { 400 } else { 600 }
}

/// `common::pulse_box_text` over `box_steps(dims)` steps.
fn pulse_box(dims: usize, walls: &str) -> Scene {
    parse(&pulse_box_text(dims, walls))
}

fn pulse_box_text(dims: usize, walls: &str) -> String {
    common::pulse_box_text(dims, walls, box_steps(dims))
}

/// Reference: sph-cpu. Measure: worst relative L2 of the probes over 600 (2-D) or 400 (3-D) steps of a 1 Pa
/// pulse in a closed box (α = 0.1), 2-D dynamic walls and 3-D dynamic, corner mirror and
/// Adami walls. Tolerance: 1e-3.
#[test]
fn pulses_in_2d_and_3d_boxes_match_the_cpu_at_1_pa() {
    let Some(_) = gpu() else { return };
    for (dims, walls) in [
        (2, "dynamic"),
        (3, "dynamic"),
        (3, "mirror-corner"),
        (3, "adami"),
    ] {
        let scene = pulse_box(dims, walls);
        let g = device::acquire(true).unwrap();
        let (steps, l2, _, peak) = compare(&scene, g, false);
        println!(
            "{dims}-D {walls} pulse, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
        );
        assert!(steps >= box_steps(dims) as u64);
        assert!(l2 < 1e-3, "{dims}-D {walls}: relative L2 {l2:.3e} ≥ 1e-3");
    }
}

/// Reference: sph-cpu with summation density (Eq. 63). Measure: worst relative L2 of the
/// probes at 1 Pa: the 1-D piston (mirror walls, 2060 steps) and 600 or 400 steps of the 2-D
/// (dynamic walls) and 3-D (corner mirror, Adami walls) pulse boxes. Tolerance: 1e-3. The
/// GPU sums the change of each pair's kernel since t = 0 (density.wgsl); summing absolute
/// densities in float32 (the naive form) must miss it on the piston.
#[test]
fn summation_density_matches_the_cpu_at_1_pa() {
    let Some(g) = gpu() else { return };
    let summation =
        |text: String| parse(&text.replace("[sph]\n", "[sph]\ndensity = \"summation\"\n"));
    let piston = summation(piston_1pa_text());
    let (steps, l2, naive, peak) = compare(&piston, g, true);
    let naive = naive.unwrap();
    println!(
        "1-D piston, summation, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e} (perturbation), {naive:.3e} (naive float32)"
    );
    assert!(steps >= 2000);
    assert!(
        l2 < 1e-3,
        "summation, 1-D piston: relative L2 {l2:.3e} ≥ 1e-3"
    );
    assert!(
        naive > 1e-3,
        "the naive float32 summation matched the CPU ({naive:.3e}); the test no longer shows the failure"
    );
    for (dims, walls) in [(2, "dynamic"), (3, "mirror-corner"), (3, "adami")] {
        let scene = summation(pulse_box_text(dims, walls));
        let g = device::acquire(true).unwrap();
        let (steps, l2, _, peak) = compare(&scene, g, false);
        println!(
            "{dims}-D {walls} pulse, summation, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
        );
        assert!(steps >= box_steps(dims) as u64);
        assert!(
            l2 < 1e-3,
            "summation, {dims}-D {walls}: relative L2 {l2:.3e} ≥ 1e-3"
        );
    }
}

/// Reference: sph-cpu. Measure: worst relative L2 of the probes, (a) the bundled
/// sph-helium-1d (air then helium, a 4 Pa step from a piston, CFL dt from the device, mirror
/// walls: the step crosses the interface at 0.5 m and reaches both helium probes), (b) 600
/// steps of the 2-D 1 Pa pulse box with helium in its right half (x ≥ 0.12 m, the pulse at
/// 0.1 m straddling the interface) and Adami walls, whose particles hold the scene's air.
/// Tolerance: 1e-3, as for one medium. Also: more media than the GPU holds are refused.
#[test]
fn several_media_match_the_cpu() {
    let Some(g) = gpu() else { return };
    let scene = bundled("sph-helium-1d.toml");
    let (steps, l2, _, peak) = compare(&scene, g, false);
    println!("sph-helium-1d, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}");
    assert!(steps >= 2000);
    assert!(l2 < 1e-3, "sph-helium-1d: relative L2 {l2:.3e} ≥ 1e-3");

    // Helium's c (1007 m/s) needs a third of air's dt.
    let (dt_air, dt) = (0.3 * 1.3 * 0.005 / 343.25, 0.3 * 1.3 * 0.005 / 1007.0);
    let helium = "[[sph.media]]\nmin = [0.12, 0.0]\nmax = [0.2, 0.2]\n\
                  medium = { kind = \"ideal-gas\", gamma = 1.6666666666666667, density = 0.1664 }\n";
    let text = pulse_box_text(2, "adami")
        .replace(&format!("dt = {dt_air}\n"), &format!("dt = {dt}\n"))
        .replace(
            &format!("duration = {}\n", box_steps(2) as f64 * dt_air),
            &format!("duration = {}\n", box_steps(2) as f64 * dt),
        )
        .replace("[[excitation]]", &format!("{helium}[[excitation]]"));
    let scene = parse(&text);
    assert_eq!(scene.sph.as_ref().unwrap().media.len(), 1, "{text}");
    let g = device::acquire(true).unwrap();
    let (steps, l2, _, peak) = compare(&scene, g, false);
    println!(
        "2-D pulse across an air-helium interface, Adami walls, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(steps >= box_steps(2) as u64);
    assert!(l2 < 1e-3, "2-D air-helium: relative L2 {l2:.3e} ≥ 1e-3");

    let many = std::fs::read_to_string(common::repo("scenes/sph-helium-1d.toml")).unwrap();
    let block = &many[many.find("\n[[sph.media]]").unwrap()..many.find("\n[[probes]]").unwrap()];
    let many = many.replace(block, &block.repeat(8));
    match sim::build(&parse(&many), Backend::SphGpu) {
        Err(e) => assert!(e.to_string().contains("at most 8 media"), "{e}"),
        Ok(_) => panic!("sph-gpu accepted 9 media"),
    }
}

/// Reference: a closed box of gas at rest stays at rest (the CPU issue's resting-box test).
/// Measure: max |v| / c0 over 600 (2-D) or 400 (3-D) steps, 2-D and 3-D dynamic walls, continuity and
/// summation density (the density rebuilt from positions every step). Tolerance: 1e-4, as
/// on the CPU.
#[test]
fn resting_box_stays_at_rest_on_the_gpu() {
    let Some(_) = gpu() else { return };
    for (dims, min, max, density) in [
        (2, "[0.0, 0.0]", "[0.1, 0.1]", "continuity"),
        (3, "[0.0, 0.0, 0.0]", "[0.02, 0.02, 0.02]", "continuity"),
        (2, "[0.0, 0.0]", "[0.1, 0.1]", "summation"),
        (3, "[0.0, 0.0, 0.0]", "[0.02, 0.02, 0.02]", "summation"),
    ] {
        let dt = 0.3 * 1.3 * 0.0025 / 343.25;
        let scene = parse(&format!(
            r#"
version = 1
method = "sph"
duration = {duration}
[sph]
dims = {dims}
spacing = 0.0025
kappa = 1.3
dt = {dt}
density = "{density}"
domain = {{ min = {min}, max = {max} }}
walls = {{ default = "dynamic" }}
[output]
diagnostics_rate = 20000
"#,
            duration = box_steps(dims) as f64 * dt
        ));
        let mut solver = GpuSph::new(
            &scene,
            device::acquire(true).unwrap(),
            Formulation::Perturbation,
        )
        .unwrap();
        let (bytes, per_particle) = solver.device_bytes();
        let sphonic::sim::sph::ParticleCounts { fluid, all } = solver.particle_counts();
        println!(
            "{dims}-D box, {density} density: {bytes} bytes of device memory, {per_particle:.1} per particle, {:.1} per fluid particle ({fluid} of {all})",
            bytes as f64 / fluid as f64
        );
        // Budget (issue 4): at most 128 bytes per particle in 3-D with the default settings
        // (continuity density; summation keeps 32 more per particle).
        if dims == 3 && density == "continuity" {
            assert!(
                per_particle <= 128.0,
                "{per_particle:.1} bytes per particle"
            );
        }
        let (rec, s) = run(&scene, &mut solver);
        let max_v = rec
            .diagnostics
            .iter()
            .map(|d| d.figures["max_speed_over_c0"].as_f64().unwrap())
            .fold(0.0, f64::max);
        println!(
            "{dims}-D resting box on the GPU, {density} density: {} steps, max |v|/c0 = {max_v:.3e}",
            s.steps
        );
        assert_eq!(s.outcome, Outcome::Succeeded);
        assert!(s.steps >= box_steps(dims) as u64);
        assert!(
            max_v < 1e-4,
            "{dims}-D, {density}: max |v|/c0 = {max_v:.3e} ≥ 1e-4"
        );
    }
}

/// Reference: without viscosity the SPH equations conserve kinetic + internal energy (the
/// CPU issue's energy test). Measure: largest |E(t) − E(0)| / E(0) over 2000 steps of a
/// 100 Pa pulse in a closed 1-D box with mirror walls. Tolerance: 1e-6, as on the CPU.
#[test]
fn closed_box_conserves_energy_on_the_gpu() {
    let Some(g) = gpu() else { return };
    let dt = 0.3 * 1.3 * 0.0025 / 343.25;
    let scene = parse(&format!(
        r#"
version = 1
method = "sph"
duration = {duration}
[sph]
dims = 1
spacing = 0.0025
kappa = 1.3
dt = {dt}
viscosity = {{ alpha = 0.0, beta = 0.0 }}
domain = {{ min = [0.0], max = [0.2] }}
walls = {{ default = "mirror" }}
[[excitation]]
kind = "pressure-pulse"
center = [0.1]
amplitude = 100.0
width = 0.01
[output]
diagnostics_rate = 20000
"#,
        duration = 2000.0 * dt
    ));
    let mut solver = GpuSph::new(&scene, g, Formulation::Perturbation).unwrap();
    let (rec, s) = run(&scene, &mut solver);
    assert_eq!(s.outcome, Outcome::Succeeded);
    let e0 = scene.medium.pressure / ((scene.medium.gamma - 1.0) * scene.medium.density);
    let d = &rec.diagnostics;
    let total = |k: usize| d[k].total_energy + d[k].mass * e0;
    let drift = (0..d.len())
        .map(|k| ((total(k) - total(0)) / total(0)).abs())
        .fold(0.0, f64::max);
    println!(
        "1-D mirror box on the GPU: relative energy drift {drift:.3e} over {} steps",
        s.steps
    );
    assert!(s.steps >= 2000);
    assert!(drift < 1e-6, "energy drift {drift:.3e} ≥ 1e-6");
}

/// Reference: sph-cpu's staggered integrator (ρ and e advanced after the drift with the
/// rates of the half-step velocity: a second neighbour pass). Measure: worst relative L2 of
/// the probes, (a) the 1-D piston at 1 Pa over 2060 steps, mirror walls, CFL dt from the
/// device; (b) 300 steps of the 2-D 1 Pa pulse box, inviscid, with Adami walls (the second
/// pass extrapolates the walls from the half-step velocities) and with mirror-corner
/// walls. Tolerance: 1e-3, as for the predictor (measured here: 1.4e-6, 6.4e-7, 4.6e-6).
#[test]
fn the_staggered_integrator_matches_the_cpu_at_1_pa() {
    let Some(g) = gpu() else { return };
    let scene =
        parse(&piston_1pa_text().replace("kappa = 1.0", "kappa = 1.0\nintegrator = \"staggered\""));
    let (steps, l2, _, peak) = compare(&scene, g, false);
    println!(
        "1-D piston, staggered, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(steps >= 2000);
    assert!(
        l2 < 1e-3,
        "1-D piston, staggered: relative L2 {l2:.3e} ≥ 1e-3"
    );
    let steps_2d = 300;
    for walls in ["adami", "mirror-corner"] {
        let text = common::pulse_box_text(2, walls, steps_2d)
            .replace("alpha = 0.1", "alpha = 0.0")
            .replace("kappa = 1.3", "kappa = 1.3\nintegrator = \"staggered\"");
        let scene = parse(&text);
        let g = device::acquire(true).unwrap();
        let (steps, l2, _, peak) = compare(&scene, g, false);
        println!(
            "2-D pulse box, staggered, inviscid, {walls}, {steps} steps, peak {peak:.3} Pa: \
             GPU/CPU relative L2 {l2:.3e}"
        );
        assert!(
            l2 < 1e-3,
            "2-D {walls}, staggered: relative L2 {l2:.3e} ≥ 1e-3"
        );
    }
}

/// Reference: sph-cpu with a variable h (Eq. 92: each particle's h = κ (m/ρ)^(1/d), pairs
/// at the mean h). Measure: worst relative L2 of the probes: (a) the 1-D piston at 1 Pa over
/// 2060 steps (staggered); (b) a 1 kHz sine piston at Mach 0.02, absolute pressure, κ 1.3,
/// 20 particles per wavelength, 4 ms (where a variable h is what follows Fubini:
/// `tests/stabilisation.rs`); (c) 300 steps of the 2-D pulse box (dynamic walls) and 200 of
/// the 3-D one (corner mirror walls). Tolerance: 1e-3, as with a fixed h. Then (d): a Sod
/// tube on continuity density, whose rarefaction stretches h past the cell grid sph-gpu
/// sized at the start (`H_MARGIN` × the largest h), stops with an error that says so
/// instead of missing neighbours.
#[test]
fn a_variable_h_matches_the_cpu() {
    let Some(g) = gpu() else { return };
    let variable = |text: &str, kappa: &str| {
        text.replace(
            &format!("kappa = {kappa}"),
            &format!("kappa = {kappa}\nvariable_h = true"),
        )
    };
    let piston = variable(&piston_1pa_text(), "1.0")
        .replace("[sph]\n", "[sph]\nintegrator = \"staggered\"\n");
    let (steps, l2, _, peak) = compare(&parse(&piston), g, false);
    println!(
        "1-D piston, variable h, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(steps >= 2000);
    assert!(
        l2 < 1e-3,
        "1-D piston, variable h: relative L2 {l2:.3e} ≥ 1e-3"
    );
    let c0: f64 = 343.25;
    let cells = (1.0 / (c0 / 1000.0 / 20.0)).round();
    let loud = format!(
        r#"
version = 1
method = "sph"
duration = 0.004
[sph]
dims = 1
spacing = {spacing:?}
kappa = 1.3
variable_h = true
integrator = "staggered"
pressure = "absolute"
viscosity = {{ alpha = 0.0, beta = 0.0 }}
domain = {{ min = [0.0], max = [1.0] }}
walls = {{ default = "mirror" }}
piston = {{ face = "x-min", motion = {{ kind = "sine", amplitude = {u0}, frequency = 1000 }} }}
[[probes]]
name = "near"
at = 0.2
[[probes]]
name = "far"
at = 0.9
[output]
sample_rate = 50000
"#,
        spacing = 1.0 / cells,
        u0 = 0.02 * c0
    );
    let g = device::acquire(true).unwrap();
    let (steps, l2, _, peak) = compare(&parse(&loud), g, false);
    println!(
        "1-D Mach 0.02 sine, variable h, {steps} steps, peak {peak:.1} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(
        l2 < 1e-3,
        "1-D Mach 0.02 sine, variable h: relative L2 {l2:.3e} ≥ 1e-3"
    );
    for (dims, walls, steps) in [(2, "dynamic", 300), (3, "mirror-corner", 200)] {
        let text = variable(&common::pulse_box_text(dims, walls, steps), "1.3");
        let g = device::acquire(true).unwrap();
        let (steps, l2, _, peak) = compare(&parse(&text), g, false);
        println!(
            "{dims}-D {walls} pulse, variable h, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
        );
        assert!(
            l2 < 1e-3,
            "{dims}-D {walls}, variable h: relative L2 {l2:.3e} ≥ 1e-3"
        );
    }
    let sod = std::fs::read_to_string(common::repo("scenes/sph-sod-1d.toml"))
        .unwrap()
        .replace(
            "density = \"summation\"",
            "density = \"continuity\"\nvariable_h = true",
        );
    let scene = parse(&sod);
    let g = device::acquire(true).unwrap();
    let mut solver = GpuSph::new(&scene, g, Formulation::Perturbation).unwrap();
    let (_, summary) = run(&scene, &mut solver);
    println!(
        "Sod on continuity density, variable h: {:?}",
        summary.outcome
    );
    match &summary.outcome {
        Outcome::Diverged(d) => assert!(d.to_string().contains("variable h grew past"), "{d}"),
        other => panic!("the Sod tube ran past the grid's h: {other:?}"),
    }
}

/// Reference: sph-cpu with the same stabilisation. Measure: worst relative L2 of the probes
/// of the 1-D piston at 1 Pa over 2060 steps, mirror walls, with δ-SPH (Molteni, δ 0.1) and
/// with the Riemann pair terms (η 3), each also under the staggered integrator.
/// Tolerance: 1e-3, as without.
#[test]
fn stabilisations_match_the_cpu_at_1_pa() {
    let Some(_) = gpu() else { return };
    for (what, lines) in [
        (
            "delta-sph",
            "stabilisation = { kind = \"delta-sph\", delta = 0.1 }",
        ),
        ("riemann", "stabilisation = { kind = \"riemann\" }"),
        (
            "staggered + delta-sph",
            "integrator = \"staggered\"\nstabilisation = { kind = \"delta-sph\" }",
        ),
    ] {
        let scene =
            parse(&piston_1pa_text().replace("kappa = 1.0", &format!("kappa = 1.0\n{lines}")));
        let g = device::acquire(true).unwrap();
        let (steps, l2, _, peak) = compare(&scene, g, false);
        println!(
            "1-D piston, {what}, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
        );
        assert!(l2 < 1e-3, "{what}: relative L2 {l2:.3e} ≥ 1e-3");
    }
}

/// The backend refuses what it does not run, naming it, instead of running something else.
#[test]
fn unported_features_are_refused_by_name() {
    let Some(_) = gpu() else { return };
    let text = std::fs::read_to_string(common::repo("scenes/sph-piston-1d.toml")).unwrap();
    let fp_summation = parse(
        &text
            .replace(
                "walls = { default = \"mirror\" }",
                "walls = { default = \"first-principle-lattice\" }",
            )
            .replace("[sph]\n", "[sph]\ndensity = \"summation\"\n"),
    );
    for (scene, what) in [
        (
            fp_summation,
            "first-principle-lattice walls with summation density",
        ),
        (
            parse(&text.replace(
                "kappa = 1.0",
                "kappa = 1.0\nvariable_h = true\ndensity = \"summation\"",
            )),
            "variable h (sph.variable_h) with summation density",
        ),
        (bundled("sph-plate-in-tube-3d.toml"), "rigid bodies"),
        (
            parse(&text.replace(
                "kappa = 1.0",
                "kappa = 1.0\nstabilisation = { kind = \"delta-sph\", form = \"antuono\" }",
            )),
            "form = \"antuono\"",
        ),
    ] {
        match sim::build(&scene, Backend::SphGpu) {
            Err(e) => assert!(e.to_string().contains(what), "{e}"),
            Ok(_) => panic!("sph-gpu accepted a scene with {what}"),
        }
    }
}

/// Reference: sph-cpu. Measure: worst relative L2 of the probes. (a) The 1-D piston at 1 Pa
/// (2060 steps, CFL dt) with each face-force wall model on both faces, the piston's face
/// moving: first-principle and first-principle-lattice (each also mirrored), Monaghan, and
/// Lennard-Jones with viscosity α = 1 (inviscid, the Lennard-Jones piston is chaotic:
/// sph-cpu against itself with the piston speed changed by 1e-7 differs by L2 1.4).
/// (b) 600 steps of the 2-D 1 Pa pulse box with Adami walls but a first-principle y-min
/// and a Monaghan y-max face, and with mirrored lattice first-principle walls on every face
/// (the thesis' form grows a mode in that closed box: `tests/sph_cpu.rs`), and the same in
/// the 3-D box (the edge and corner tables). Tolerance: 1e-3, as for the particle walls.
#[test]
fn face_force_walls_match_the_cpu_at_1_pa() {
    let Some(_) = gpu() else { return };
    for model in [
        "first-principle",
        "first-principle-lattice",
        "first-principle-mirrored",
        "first-principle-lattice-mirrored",
        "monaghan",
        "lennard-jones",
    ] {
        let mut text = piston_1pa_text().replace(
            "walls = { default = \"mirror\" }",
            &format!("walls = {{ default = \"{model}\" }}"),
        );
        if model == "lennard-jones" {
            text = text.replace("alpha = 0.0", "alpha = 1.0");
        }
        let g = device::acquire(true).unwrap();
        let (steps, l2, _, peak) = compare(&parse(&text), g, false);
        println!(
            "1-D piston, {model} walls, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
        );
        assert!(steps >= 2000);
        assert!(
            l2 < 1e-3,
            "1-D piston, {model}: relative L2 {l2:.3e} ≥ 1e-3"
        );
    }
    let walls = "adami\", y-min = \"first-principle\", y-max = \"monaghan";
    let g = device::acquire(true).unwrap();
    let (steps, l2, _, peak) = compare(&pulse_box(2, walls), g, false);
    println!(
        "2-D pulse, Adami walls, first-principle y-min, Monaghan y-max, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(steps >= box_steps(2) as u64);
    assert!(l2 < 1e-3, "2-D mixed faces: relative L2 {l2:.3e} ≥ 1e-3");
    // Every face first-principle: only the mirrored form keeps this closed box passive.
    let g = device::acquire(true).unwrap();
    let (steps, l2, _, peak) = compare(&pulse_box(2, "first-principle-lattice-mirrored"), g, false);
    println!(
        "2-D pulse, first-principle-lattice-mirrored walls, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(steps >= box_steps(2) as u64);
    assert!(
        l2 < 1e-3,
        "2-D mirrored first-principle: relative L2 {l2:.3e} ≥ 1e-3"
    );
    // And the 3-D box (6 × 6 particles across): every particle near an edge or a corner,
    // where the faces' edge and corner tables act.
    let g = device::acquire(true).unwrap();
    let (steps, l2, _, peak) = compare(&pulse_box(3, "first-principle-lattice-mirrored"), g, false);
    println!(
        "3-D pulse, first-principle-lattice-mirrored walls, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative L2 {l2:.3e}"
    );
    assert!(steps >= box_steps(3) as u64);
    assert!(
        l2 < 1e-3,
        "3-D mirrored first-principle: relative L2 {l2:.3e} ≥ 1e-3"
    );
}

/// Reference: sph-cpu (f64) on the same particles. Measure: relative L2 of every probe's
/// pressure over the 1-D piston scene at 1 Pa (≥ 2000 steps, CFL dt), with each kind of
/// motion the device evaluates: the bundled constant velocity with its ramp (x-min,
/// mirror walls), a 2 kHz sine on the x-max face (Adami walls, whose free-slip velocity
/// takes the moving face's), and a velocity table (x-min, dynamic walls). Tolerance 1e-3;
/// and the steps run in batches (the moving wall's motion is evaluated on the device):
/// at most one submission per 16 steps, where each step took its own before. Every case
/// sets gauge pressure: `pressure = "auto"` takes absolute pressure under a sine piston,
/// and at 1 Pa float32 rounds p0 + p' to its step at p0 (8 mPa), which moves the GPU from
/// the CPU by 0.17 relative L2 over these 2060 steps; the bound here is on the moving wall
/// and the batches, as the other 1 Pa comparisons (docs/studies.md gives absolute
/// pressure's figures on sph-gpu against the FDTD twin).
#[test]
fn moving_walls_run_in_batches_and_match_the_cpu() {
    let Some(_) = gpu() else { return };
    let u0 = 1.0 / (1.204 * 343.25);
    let base = piston_1pa_text();
    let sine = base
        .replace("walls = { default = \"mirror\" }", "walls = { default = \"adami\" }")
        .replace(
            &format!("face = \"x-min\", motion = {{ kind = \"constant\", velocity = {u0}, ramp = 0.0002 }}"),
            &format!("face = \"x-max\", motion = {{ kind = \"sine\", amplitude = {u0}, frequency = 2000.0 }}"),
        );
    let table = base
        .replace("walls = { default = \"mirror\" }", "walls = { default = \"dynamic\" }")
        .replace(
            &format!("kind = \"constant\", velocity = {u0}, ramp = 0.0002"),
            &format!(
                "kind = \"table\", time = [0.0, 0.0002, 0.0011, 0.0013, 0.003], velocity = [0.0, {u0}, {u0}, {}, 0.0]",
                -0.5 * u0
            ),
        );
    assert_ne!(sine, base);
    assert_ne!(table, base);
    let gauge = |text: String| text.replace("[sph]\n", "[sph]\npressure = \"gauge\"\n");
    let (base, sine, table) = (gauge(base), gauge(sine), gauge(table));
    assert!(sine.contains("pressure = \"gauge\""));
    for (what, text) in [
        ("constant, x-min, mirror", base.clone()),
        ("sine, x-max, adami", sine),
        ("table, x-min, dynamic", table),
    ] {
        let scene = parse(&text);
        let mut cpu = sim::build(&scene, Backend::SphCpu).unwrap();
        let (c, cs) = run(&scene, cpu.as_mut());
        assert_eq!(cs.outcome, Outcome::Succeeded, "{what}: {:?}", cs.outcome);
        let n = scene.file.probes.len();
        let peak = (0..n)
            .map(|i| sphonic::analysis::peak(&c.pressure(i)))
            .fold(0.0, f64::max);
        let g = device::acquire(true).unwrap();
        let mut solver = GpuSph::new(&scene, g, Formulation::Perturbation).unwrap();
        let (gp, gs) = run(&scene, &mut solver);
        assert_eq!(gs.outcome, Outcome::Succeeded, "{what}: {:?}", gs.outcome);
        assert_eq!(gs.steps, cs.steps, "{what}: steps");
        let l2 = worst_l2(&c, &gp, n);
        println!(
            "1-D piston, {what}: {} steps in {} submissions, peak {peak:.3} Pa, GPU/CPU relative L2 {l2:.3e}",
            gs.steps,
            solver.submissions()
        );
        assert!(cs.steps >= 2000, "{what}: {} steps", cs.steps);
        assert!(
            peak > 0.5,
            "{what}: peak {peak:.3} Pa: the wall did not drive the gas"
        );
        assert!(l2 < 1e-3, "{what}: relative L2 {l2:.3e} ≥ 1e-3");
        assert!(
            16 * solver.submissions() <= gs.steps,
            "{what}: {} submissions for {} steps",
            solver.submissions(),
            gs.steps
        );
    }
}

/// Reference: the exact Riemann solution of Sod's problem (PHYSICS.md §4), and sph-cpu on
/// the same scene. Measure: L1 error of the density along /lines/tube at t = 0.2, relative
/// to the exact profile's L1 norm, bundled sph-sod-1d (summation density, α = 1, β = 2):
/// a flow, where particles leave their rest neighbours (density.wgsl's missing-pair
/// correction) and float32's absolute errors matter less than at 1 Pa. Tolerance: 5 %, as
/// on the CPU, and within 0.05 points of the CPU's error.
#[test]
fn sod_shock_tube_with_summation_density_on_the_gpu() {
    let Some(g) = gpu() else { return };
    let scene = bundled("sph-sod-1d.toml");
    let l1 = |rec: &MemorySink| common::sod_density_l1(&scene, rec);
    let mut cpu = sim::build(&scene, Backend::SphCpu).unwrap();
    let (c, cs) = run(&scene, cpu.as_mut());
    assert_eq!(cs.outcome, Outcome::Succeeded);
    let mut solver = GpuSph::new(&scene, g, Formulation::Perturbation).unwrap();
    let (gp, gs) = run(&scene, &mut solver);
    assert_eq!(gs.outcome, Outcome::Succeeded, "{:?}", gs.outcome);
    let (l1_cpu, l1_gpu) = (l1(&c), l1(&gp));
    println!(
        "Sod density L1 at t = 0.2: sph-gpu {:.3} %, sph-cpu {:.3} % ({} and {} steps)",
        100.0 * l1_gpu,
        100.0 * l1_cpu,
        gs.steps,
        cs.steps
    );
    assert!(
        l1_gpu < 0.05,
        "sph-gpu: density L1 {:.3} % ≥ 5 %",
        100.0 * l1_gpu
    );
    assert!(
        (l1_gpu - l1_cpu).abs() < 5e-4,
        "sph-gpu {:.3} % against sph-cpu {:.3} %",
        100.0 * l1_gpu,
        100.0 * l1_cpu
    );
}

/// The GPU solver driven one step at a time (the trait's default `advance`: a submission
/// and a readback per step), whose device fails after `fail_after` steps when set (the
/// fault a lost device or a failed readback records).
struct Stepwise {
    inner: GpuSph,
    fail_after: Option<u64>,
}

impl Simulation for Stepwise {
    fn info(&self) -> sim::SimInfo {
        self.inner.info()
    }
    fn time(&self) -> f64 {
        self.inner.time()
    }
    fn steps(&self) -> u64 {
        self.inner.steps()
    }
    fn step(&mut self) -> Result<sim::StepStats, sim::SimError> {
        let stats = self.inner.step()?;
        if Some(self.inner.steps()) == self.fail_after {
            self.inner
                .device()
                .report_fault("injected by the test".into());
        }
        Ok(stats)
    }
    fn sample(&mut self, frame: &mut sim::probe::ProbeFrame) {
        self.inner.sample(frame)
    }
    fn sample_lines(&mut self, lines: &mut [sim::probe::LineFrame]) {
        self.inner.sample_lines(lines)
    }
    fn snapshot(&mut self, frame: &mut sim::probe::FieldFrame) -> bool {
        self.inner.snapshot(frame)
    }
    fn health(&self) -> sim::probe::Health {
        self.inner.health()
    }
    fn fault(&self) -> Option<String> {
        self.inner.fault()
    }
}

/// A scene run on sph-gpu in batches (`batched`: records `b`, summary `bs`) and one step
/// per submission (`single`: `o`, `os`).
struct BothWays {
    batched: GpuSph,
    b: MemorySink,
    bs: RunSummary,
    single: Stepwise,
    o: MemorySink,
    os: RunSummary,
}

fn both_ways(scene: &Scene, g: device::Gpu) -> BothWays {
    let mut batched = GpuSph::new(scene, g, Formulation::Perturbation).unwrap();
    let (b, bs) = run(scene, &mut batched);
    let inner = GpuSph::new(
        scene,
        device::acquire(true).unwrap(),
        Formulation::Perturbation,
    )
    .unwrap();
    let mut single = Stepwise {
        inner,
        fail_after: None,
    };
    let (o, os) = run(scene, &mut single);
    BothWays {
        batched,
        b,
        bs,
        single,
        o,
        os,
    }
}

/// The 2-D dynamic-walled pulse box of `pulse_box` with a CFL time step (the device's
/// reduction sets dt) and outputs that read the whole state: a line at 20 kHz, snapshots
/// at 10 kHz, diagnostics at 5 kHz, over `steps` nominal steps.
fn cfl_pulse_with_outputs(steps: f64) -> Scene {
    let dt = 0.3 * 1.3 * 0.005 / 343.25;
    let mut text: String = pulse_box_text(2, "dynamic")
        .lines()
        .filter(|l| !l.starts_with("dt = "))
        .map(|l| {
            if l.starts_with("duration = ") {
                format!("duration = {}\n", steps * dt)
            } else if l.starts_with("diagnostics_rate") {
                format!("{l}\nline_rate = 20000\nfield_rate = 10000\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    text.push_str(
        "[[lines]]\nname = \"across\"\nfrom = [0.0, 0.1]\nto = [0.2, 0.1]\npoints = 41\n",
    );
    parse(&text)
}

/// Reference: the same solver stepped one step per submission (`Stepwise`), and sph-cpu.
/// Measure: with a CFL dt, batches of steps on the device (the clock and the stop at the
/// next line, snapshot or diagnostics output run there) take the same steps, record every
/// output at the same step and time, and give the same probe signal (relative L2, 1e-6:
/// only the order of float32 sums may differ) in at most a quarter of the submissions;
/// against sph-cpu the relative L2 stays within 1e-3. `advance` alone stops at the first
/// step at or past its `until`.
#[test]
fn batched_steps_match_single_steps_and_stop_at_every_output() {
    let Some(g) = gpu() else { return };
    let scene = cfl_pulse_with_outputs(600.0);
    assert!(scene.file.sph.as_ref().unwrap().dt.is_none(), "a CFL scene");
    let n = scene.file.probes.len();
    let BothWays {
        batched,
        b,
        bs,
        single,
        o,
        os,
    } = both_ways(&scene, g);
    let mut cpu = sim::build(&scene, Backend::SphCpu).unwrap();
    let (c, _) = run(&scene, cpu.as_mut());
    assert_eq!(bs.outcome, Outcome::Succeeded, "{:?}", bs.outcome);
    assert_eq!(os.outcome, Outcome::Succeeded, "{:?}", os.outcome);
    let same = worst_l2(&o, &b, n);
    let l2 = worst_l2(&c, &b, n);
    println!(
        "2-D CFL pulse: {} steps in {} submissions batched, {} one at a time; {} lines, {} snapshots, {} diagnostics; batched/single relative L2 {same:.3e}, GPU/CPU {l2:.3e}",
        bs.steps,
        batched.submissions(),
        single.inner.submissions(),
        bs.line_frames,
        bs.field_frames,
        b.diagnostics.len()
    );
    assert_eq!(bs.steps, os.steps);
    assert!(bs.steps >= 550, "{} steps", bs.steps);
    assert_eq!(bs.probe_samples, os.probe_samples);
    assert_eq!(
        (bs.line_frames, bs.field_frames, b.diagnostics.len()),
        (os.line_frames, os.field_frames, o.diagnostics.len())
    );
    assert!(bs.line_frames >= 60 && bs.field_frames >= 30);
    let line_times = |m: &sphonic::sink::memory::MemorySink| -> Vec<f64> {
        m.lines.iter().map(|l| l[0].time).collect()
    };
    for (tb, to) in line_times(&b).iter().zip(line_times(&o)) {
        assert!(
            (tb - to).abs() <= 1e-12 * to,
            "line at {tb} s batched, {to} s single"
        );
    }
    for (db, d1) in b.diagnostics.iter().zip(&o.diagnostics) {
        assert_eq!(
            db.step, d1.step,
            "diagnostics at step {} vs {}",
            db.step, d1.step
        );
    }
    assert!(same <= 1e-6, "batched/single relative L2 {same:.3e} > 1e-6");
    assert!(l2 < 1e-3, "GPU/CPU relative L2 {l2:.3e} ≥ 1e-3");
    assert!(
        4 * batched.submissions() <= bs.steps,
        "{} submissions for {} steps",
        batched.submissions(),
        bs.steps
    );
    assert!(single.inner.submissions() >= os.steps);

    // advance() alone, after one step: one batch up to a time between steps.
    let mut solver = GpuSph::new(
        &scene,
        device::acquire(true).unwrap(),
        Formulation::Perturbation,
    )
    .unwrap();
    let dt = solver.step().unwrap().dt;
    let until = solver.time() + 10.5 * dt;
    let mut frames = Vec::new();
    solver.advance(until, gpu::BATCH, &mut frames).unwrap();
    let last_dt = frames[frames.len() - 1].time - frames[frames.len() - 2].time;
    println!(
        "advance to {until:.4e} s: {} steps to {:.4e} s in {} submission(s)",
        frames.len(),
        solver.time(),
        solver.submissions()
    );
    assert_eq!(frames.len() as u64 + 1, solver.steps());
    assert_eq!(solver.submissions(), 2);
    assert!(solver.time() >= until && solver.time() - last_dt < until);
}

/// Reference: the same solver one step per submission (`Stepwise`). Measure: a 2-D pulse
/// box with a fixed dt ten times its usual (three times the CFL limit) blows up; run in
/// batches, it ends as diverged at the same step, time and particle with the same cause,
/// keeping the same probe samples (the health check stops the batch on the device at the
/// step it flags). Exact.
#[test]
fn a_run_that_blows_up_stops_at_the_same_step_in_batches() {
    let Some(g) = gpu() else { return };
    let dt = 0.3 * 1.3 * 0.005 / 343.25;
    let text: String = pulse_box_text(2, "dynamic")
        .lines()
        .map(|l| {
            if l.starts_with("dt = ") {
                format!("dt = {}\n", 10.0 * dt)
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let scene = parse(&text);
    let BothWays {
        batched,
        b,
        bs,
        single: _,
        o,
        os,
    } = both_ways(&scene, g);
    println!(
        "dt ×10: batched {:?} after {} samples in {} submissions; one at a time {:?} after {} samples",
        bs.outcome,
        b.frames.len(),
        batched.submissions(),
        os.outcome,
        o.frames.len()
    );
    let (Outcome::Diverged(db), Outcome::Diverged(d1)) = (&bs.outcome, &os.outcome) else {
        panic!("outcomes {:?} and {:?}", bs.outcome, os.outcome)
    };
    assert_eq!(db, d1);
    assert!(db.step > 1, "diverged at step {}", db.step);
    assert_eq!(bs.steps, os.steps);
    assert_eq!(b.frames.len(), o.frames.len());
    assert!(batched.submissions() < os.steps);
}

/// A device that fails mid-run (lost, out of memory, a readback that fails) ends the run as
/// failed, naming the GPU and the fault, with what was recorded before it kept and nothing
/// recorded after it; it does not panic and is not called a divergence.
#[test]
fn a_device_fault_ends_the_run_as_failed_keeping_what_it_recorded() {
    let Some(g) = gpu() else { return };
    let scene = piston_1pa();
    let inner = GpuSph::new(&scene, g, Formulation::Perturbation).unwrap();
    let mut solver = Stepwise {
        inner,
        fail_after: Some(500),
    };
    let (rec, summary) = run(&scene, &mut solver);
    let Outcome::Failed { error } = &summary.outcome else {
        panic!("outcome {:?}", summary.outcome)
    };
    println!(
        "{error}; {} probe samples kept, {} steps",
        summary.probe_samples, summary.steps
    );
    assert!(
        error.contains("the GPU failed") && error.contains("injected by the test"),
        "{error}"
    );
    assert_eq!(summary.steps, 500);
    let t_fail = solver.time();
    assert!(summary.probe_samples > 0);
    let last = rec.frames.last().unwrap().time;
    assert!(
        last < t_fail,
        "a sample at {last} s, at or after the fault at {t_fail} s"
    );
}

/// Reference: sph-cpu. Measure: the 2-D mirror-walled pulse box at 1 Pa over 600 steps
/// on a solver whose image buffer starts at 64 images, fewer than the walls need: it grows
/// (to twice the images needed) and the run goes on; worst relative L2 of the probes.
/// Tolerance: 1e-3, as for every GPU/CPU comparison.
#[test]
fn the_image_buffer_grows_when_the_walls_need_more() {
    let Some(g) = gpu() else { return };
    let scene = pulse_box(2, "mirror");
    let mut cpu = sim::build(&scene, Backend::SphCpu).unwrap();
    let (c, _) = run(&scene, cpu.as_mut());
    let solver = GpuSph::new(&scene, g, Formulation::Perturbation).unwrap();
    let health = solver.health();
    let images = health.figures.iter().find(|f| f.0 == "images").unwrap().1;
    let mut solver = solver.with_image_capacity(64).unwrap();
    let grown = solver.image_capacity();
    let (gp, gs) = run(&scene, &mut solver);
    assert_eq!(gs.outcome, Outcome::Succeeded, "{:?}", gs.outcome);
    let l2 = worst_l2(&c, &gp, scene.file.probes.len());
    println!(
        "2-D mirror box: {images} images, buffer of 64 grown to {grown}; {} steps, GPU/CPU relative L2 {l2:.3e}",
        gs.steps
    );
    assert!(
        images > 64.0,
        "only {images} images: the test does not overflow 64"
    );
    assert!(
        grown as f64 >= images,
        "grown to {grown} for {images} images"
    );
    assert!(l2 < 1e-3, "relative L2 {l2:.3e} ≥ 1e-3");
}

/// `sphonic bench --backend sph-gpu` reports milliseconds per stage from timestamp queries
/// where the adapter has them (lavapipe does): every stage the benchmark scene runs, each
/// a positive, finite time.
#[test]
fn the_gpu_benchmark_times_each_stage_with_timestamps() {
    let Some(g) = gpu() else { return };
    let has = g.has_stage_timestamps();
    drop(g);
    let scene = sphonic::bench::sph_scene(2, 2000, 1.3).unwrap();
    let r = sphonic::bench::bench_sph_gpu(&scene, 3, 0.0).unwrap();
    println!(
        "{} on {}: ms per step {:?}",
        r.scene, r.adapter, r.stage_ms_per_step
    );
    if !has {
        assert!(r.stage_ms_per_step.is_empty());
        return;
    }
    for stage in ["interactions", "time_step", "leapfrog", "neighbours"] {
        let ms = r.stage_ms_per_step.get(stage).copied();
        assert!(
            ms.is_some_and(|v| v.is_finite() && v > 0.0),
            "{stage}: {ms:?} in {:?}",
            r.stage_ms_per_step
        );
    }
    assert!(
        !r.stage_ms_per_step.contains_key("density"),
        "density timed in a continuity scene"
    );
}

/// Reference: sph-cpu's `/diagnostics`. Measure: the relative difference of the
/// `acoustic_energy` figure (Σ ½ m v² + V p'² / (2 ρ0 c0²), the passivity measure of
/// tests/sph_cpu.rs) in every record of 500 steps of the 2-D 1 Pa pulse box (mirror-corner
/// walls), sph-gpu against sph-cpu. Tolerance: 1e-3 (it is quadratic in the fields, which
/// agree to ~1e-5).
#[test]
fn the_acoustic_energy_figure_matches_the_cpu() {
    let Some(_) = gpu() else { return };
    let scene = parse(&common::pulse_box_text(2, "mirror-corner", 500));
    let mut cpu = sim::build(&scene, Backend::SphCpu).unwrap();
    let (c, _) = run(&scene, cpu.as_mut());
    let mut solver = GpuSph::new(
        &scene,
        device::acquire(true).unwrap(),
        Formulation::Perturbation,
    )
    .unwrap();
    let (g, gs) = run(&scene, &mut solver);
    assert_eq!(gs.outcome, Outcome::Succeeded);
    assert_eq!(c.diagnostics.len(), g.diagnostics.len());
    let figure = |d: &sphonic::run::Diagnostics| d.figures["acoustic_energy"].as_f64().unwrap();
    let worst = c
        .diagnostics
        .iter()
        .zip(&g.diagnostics)
        .map(|(a, b)| (figure(b) - figure(a)).abs() / figure(a))
        .fold(0.0, f64::max);
    println!(
        "2-D pulse box, 500 steps: acoustic energy {:.4e} J at the start, GPU/CPU worst relative difference {worst:.3e} over {} records",
        figure(&c.diagnostics[0]),
        c.diagnostics.len()
    );
    assert!(
        worst < 1e-3,
        "acoustic energy: GPU/CPU relative difference {worst:.3e} ≥ 1e-3"
    );
}

/// The GPU worker runs every SPH job on one device (`device::shared`): the second solver
/// built on it reuses the kernels the first compiled (`SimInfo::kernels_reused`), and the
/// reuse changes nothing it computes: 50 steps of the 1 Pa piston give bit-identical probe
/// samples on both. Reference: the first solver. Tolerance: none (equal bits). The set-up
/// times are printed, not asserted (timing is for benchmarks).
#[test]
fn a_second_run_on_the_shared_device_reuses_the_compiled_kernels() {
    if gpu().is_none() {
        return;
    }
    let scene = piston_1pa();
    let mut first = sim::build(&scene, Backend::SphGpu).unwrap();
    let mut second = sim::build(&scene, Backend::SphGpu).unwrap();
    let (a, b) = (first.info(), second.info());
    println!(
        "set-up: first {:.4} s (kernels reused: {:?}), second {:.4} s (kernels reused: {:?})",
        a.set_up_seconds.unwrap(),
        a.kernels_reused,
        b.set_up_seconds.unwrap(),
        b.kernels_reused
    );
    assert_eq!(b.kernels_reused, Some(true));
    for _ in 0..50 {
        first.step().unwrap();
        second.step().unwrap();
    }
    let (ha, hb) = (first.health(), second.health());
    println!(
        "after 50 steps: max |p'| {:e} and {:e} Pa, kinetic energy {:e} and {:e} J",
        ha.max_abs_pressure, hb.max_abs_pressure, ha.kinetic_energy, hb.kinetic_energy
    );
    assert!(
        ha.max_abs_pressure > 0.0,
        "the piston has not moved the gas"
    );
    let bits = |h: &sim::Health| -> Vec<u64> {
        [h.kinetic_energy, h.stored_energy, h.max_abs_pressure]
            .iter()
            .chain(h.figures.iter().map(|f| &f.1))
            .map(|v| v.to_bits())
            .collect()
    };
    assert_eq!(bits(&ha), bits(&hb), "{ha:?} against {hb:?}");
}

/// Reference: the process's standard error. Without `XDG_RUNTIME_DIR` (CI containers,
/// services) the Vulkan loader's window-system probe used to print "XDG_RUNTIME_DIR is
/// invalid or not set" twice at each run start (issue 20); `sphonic` now gives itself a
/// private runtime directory first, so a GPU run prints nothing of the kind.
#[test]
fn a_gpu_run_without_a_runtime_dir_prints_no_loader_noise() {
    let Some(_) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("box.toml");
    std::fs::write(&scene, common::pulse_box_text(2, "mirror", 5)).unwrap();
    let out = common::sphonic()
        .args(["run", "-q", "--backend", "sph-gpu"])
        .arg(&scene)
        .arg("-o")
        .arg(dir.path().join("box.mcap"))
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("stderr: {err}");
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
}

/// Reference: sph-cpu. Measure: worst relative L2 of the probes of the 2-D pulse box
/// (dynamic walls) whose every face is absorbing (damping zones 6 spacings deep, stage
/// `sponge`) over 300 steps, in which the pulse reaches the zones and dies out in them; the
/// energy the zones take out is printed. Tolerance: 1e-3, as without zones.
#[test]
fn damping_zones_match_the_cpu() {
    let Some(g) = gpu() else { return };
    let text = common::pulse_box_text(2, "dynamic", 300).replace(
        "walls = { default = \"dynamic\" }",
        "walls = { default = \"dynamic\" }\nfaces.default = { kind = \"absorbing\", thickness = 0.03 }",
    );
    let scene = parse(&text);
    assert_eq!(scene.sph.as_ref().unwrap().sponges.len(), 4);
    let (steps, l2, _, peak) = compare(&scene, g, false);
    println!(
        "2-D pulse box with damping zones, {steps} steps, peak {peak:.3} Pa: GPU/CPU relative \
         L2 {l2:.3e}"
    );
    assert!(l2 < 1e-3, "relative L2 {l2:.3e} ≥ 1e-3");
    // The zones act within the window: the box without them sounds otherwise.
    let bare = parse(&common::pulse_box_text(2, "dynamic", 300));
    let mut with = sim::build(&scene, Backend::SphCpu).unwrap();
    let mut without = sim::build(&bare, Backend::SphCpu).unwrap();
    let (a, _) = run(&scene, with.as_mut());
    let (b, _) = run(&bare, without.as_mut());
    let differs = worst_l2(&b, &a, scene.file.probes.len());
    println!("the same box without zones differs by relative L2 {differs:.3e}");
    assert!(differs > 0.1, "{differs:.3e}");
}

/// Reference: sph-cpu. Measure: relative L2 of the probe of a 1-D tube whose x-max face is
/// an impedance (Z = 2 ρ0 c0) on a first-principle-lattice-mirrored wall, a 1 Pa pulse
/// echoing from it over 400 steps; and how far that echo is from the rigid wall's (the
/// impedance acts). Tolerance: 1e-3, as the face-force walls.
#[test]
fn an_impedance_face_matches_the_cpu() {
    let Some(g) = gpu() else { return };
    let c0 = 343.25;
    let dt = 0.3 * 0.001 / c0;
    let text = |face: &str| {
        format!(
            "version = 1\nmethod = \"sph\"\nduration = {}\n[sph]\ndims = 1\nspacing = 0.001\n\
             dt = {dt}\ndomain = {{ min = [0.0], max = [0.1] }}\n\
             walls = {{ default = \"first-principle-lattice-mirrored\" }}\n{face}\n\
             [[excitation]]\nkind = \"pressure-pulse\"\ncenter = [0.07]\namplitude = 1.0\n\
             width = 0.008\n[[probes]]\nname = \"p\"\nat = 0.05\n[output]\nsample_rate = 400000\n",
            400.0 * dt
        )
    };
    let scene = parse(&text(&format!(
        "faces.x-max = {{ kind = \"impedance\", impedance = {} }}",
        2.0 * 1.204 * c0
    )));
    assert_eq!(scene.sph.as_ref().unwrap().impedances.len(), 1);
    let (steps, l2, _, peak) = compare(&scene, g, false);
    println!(
        "1-D tube with an impedance face (2 ρ0c0), {steps} steps, peak {peak:.3} Pa: GPU/CPU \
         relative L2 {l2:.3e}"
    );
    assert!(l2 < 1e-3, "relative L2 {l2:.3e} ≥ 1e-3");
    let rigid = parse(&text(""));
    let mut a = sim::build(&scene, Backend::SphCpu).unwrap();
    let mut b = sim::build(&rigid, Backend::SphCpu).unwrap();
    let (ra, _) = run(&scene, a.as_mut());
    let (rb, _) = run(&rigid, b.as_mut());
    let differs = worst_l2(&rb, &ra, 1);
    println!("the same tube with the face rigid differs by relative L2 {differs:.3e}");
    assert!(differs > 0.1, "{differs:.3e}");
}

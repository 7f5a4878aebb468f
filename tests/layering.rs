//! The module layering src/lib.rs states: a module imports only from the modules above it
//! in the data-flow list, and the sibling modules that once imported each other no longer
//! do. Reference: src/lib.rs's list. Measure: every `crate::<module>` path and `super::`
//! import in src/ (the command line, main.rs and cli/, sits on top and is not checked).

use std::path::{Path, PathBuf};

const ORDER: [&str; 9] = [
    "math", "geometry", "scene", "sim", "sink", "run", "bench", "analysis", "service",
];

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The text of a source file without its comments (a doc comment may name any module).
fn code(path: &Path) -> String {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

fn crate_paths(text: &str) -> Vec<String> {
    text.match_indices("crate::")
        .map(|(i, _)| {
            text[i + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect()
        })
        .collect()
}

#[test]
fn no_module_imports_from_one_below_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut wrong = Vec::new();
    let mut checked = 0;
    for f in &files {
        let rel = f
            .strip_prefix(&src)
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let top = rel.split('/').next().unwrap().trim_end_matches(".rs");
        let Some(rank) = ORDER.iter().position(|m| *m == top) else {
            continue;
        };
        checked += 1;
        for m in crate_paths(&code(f)) {
            if let Some(r) = ORDER.iter().position(|o| *o == m)
                && r > rank
            {
                wrong.push(format!("src/{rel} imports crate::{m}"));
            }
        }
    }
    println!("{checked} files checked against {ORDER:?}");
    assert!(checked > 40, "only {checked} files found");
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// The sibling cycles the one-solver issue named: each pair now points one way.
#[test]
fn the_former_import_cycles_stay_broken() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let cases: [(&str, &[&str]); 5] = [
        ("sink", &["crate::run"]),
        ("geometry.rs", &["crate::scene"]),
        ("sim/fdtd.rs", &["super::sph", "crate::sim::sph"]),
        ("service/ws.rs", &["super::http", "service::http"]),
        ("service/download.rs", &["super::http", "service::http"]),
    ];
    for (place, banned) in cases {
        let path = src.join(place);
        let mut files = Vec::new();
        if path.is_dir() {
            sources(&path, &mut files);
        } else {
            files.push(path);
        }
        for f in files {
            let text = code(&f);
            for b in banned {
                assert!(!text.contains(b), "{} uses {b}", f.display());
            }
        }
    }
}

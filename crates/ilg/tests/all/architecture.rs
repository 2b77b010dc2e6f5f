//! The library's layering (`docs/architecture.md`): each top-level module uses only the modules
//! below it in [`LAYERS`], so data flows one way and there is no import cycle.

use std::collections::BTreeSet;
use std::path::Path;

/// The layers, bottom first (as in `docs/architecture.md`).
const LAYERS: &[&str] = &[
    "diag", "graph", "env", "teacher", "planner", "learn", "spec", "run", "baseline", "report",
    "sweep", "fuzz",
];

/// The top-level modules `lib.rs` declares.
fn declared(src: &Path) -> Vec<String> {
    std::fs::read_to_string(src.join("lib.rs"))
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("pub mod "))
        .map(|m| m.trim_end_matches(';').to_string())
        .collect()
}

fn sources(dir: &Path, out: &mut Vec<String>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(std::fs::read_to_string(p).unwrap());
        }
    }
}

/// The other top-level modules `module`'s files name as `crate::<m>`.
fn uses(src: &Path, module: &str, all: &[String]) -> BTreeSet<String> {
    let mut texts = Vec::new();
    let dir = src.join(module);
    if dir.is_dir() {
        sources(&dir, &mut texts);
    } else {
        texts.push(std::fs::read_to_string(src.join(format!("{module}.rs"))).unwrap());
    }
    let mut found = BTreeSet::new();
    for t in &texts {
        for m in all {
            if m != module
                && (t.contains(&format!("crate::{m}::")) || t.contains(&format!("crate::{m};")))
            {
                found.insert(m.clone());
            }
        }
    }
    found
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let order: Vec<String> = LAYERS.iter().map(|s| s.to_string()).collect();
    let mut lib = declared(&src);
    lib.sort();
    let mut listed = order.clone();
    listed.sort();
    assert_eq!(lib, listed, "lib.rs's modules and the layers differ");
    let mut bad = Vec::new();
    for (i, m) in order.iter().enumerate() {
        for u in uses(&src, m, &order) {
            let j = order.iter().position(|x| *x == u).unwrap();
            if j > i {
                bad.push(format!("{m} uses {u}, a layer above it"));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

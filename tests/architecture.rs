//! The structure docs/architecture.md describes, kept: no import cycles between the CLI's modules
//! (data flows one way: grid → job → backend → store → report), and every module's first lines say
//! what it owns.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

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

/// `src/backend/mod.rs` → "backend", `src/report/stats.rs` → "report::stats".
fn module_name(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).filter(|p| p != "mod").collect();
    parts.join("::")
}

/// The modules `text` names through `crate::a::b` or `super::b`, outside its tests.
fn references(name: &str, text: &str) -> BTreeSet<String> {
    let code = text.split("#[cfg(test)]").next().unwrap();
    let parent = name.rsplit_once("::").map(|(p, _)| p.to_string());
    let mut found = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_ascii_lowercase() || *c == '_' || c.is_ascii_digit()).collect::<String>();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + 7..];
        let first = ident(rest);
        let second = rest[first.len()..].strip_prefix("::").map(ident).unwrap_or_default();
        // The longest path it names: `crate::backend::kind::Kind` is a reference to backend::kind.
        found.insert(if second.is_empty() { first } else { format!("{first}::{second}") });
    }
    for (i, _) in code.match_indices("super::") {
        let m = ident(&code[i + 7..]);
        found.insert(match &parent {
            Some(p) => format!("{p}::{m}"),
            None => m,
        });
    }
    found
}

#[test]
fn the_modules_import_each_other_without_cycles() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let modules: BTreeMap<String, String> = files
        .iter()
        .filter(|f| !f.ends_with("main.rs") && !f.ends_with("lib.rs"))
        .map(|f| (module_name(&src, f), std::fs::read_to_string(f).unwrap()))
        .collect();
    assert!(modules.len() > 20, "read {} modules from {}", modules.len(), src.display());
    let mut edges: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for (name, text) in &modules {
        for target in references(name, text) {
            // The most specific module the reference names; a module and its own parent or child
            // are one unit (a parent re-exports its children).
            let Some(to) = modules.keys().filter(|m| target == **m || target.starts_with(&format!("{m}::"))).max_by_key(|m| m.len()) else { continue };
            let related = to == name || name.starts_with(&format!("{to}::")) || to.starts_with(&format!("{name}::"));
            if !related {
                edges.entry(name.as_str()).or_default().insert(to.as_str());
            }
        }
    }
    // Depth-first search for a path back to where it started.
    fn back_to<'a>(start: &'a str, at: &'a str, edges: &BTreeMap<&'a str, BTreeSet<&'a str>>, path: &mut Vec<&'a str>) -> bool {
        for &next in edges.get(at).into_iter().flatten() {
            if next == start {
                path.push(next);
                return true;
            }
            if !path.contains(&next) {
                path.push(next);
                if back_to(start, next, edges, path) {
                    return true;
                }
                path.pop();
            }
        }
        false
    }
    for &start in edges.keys() {
        let mut path = vec![start];
        assert!(!back_to(start, start, &edges, &mut path), "an import cycle: {}", path.join(" → "));
    }
    // The flow the architecture page draws.
    assert!(edges["backend"].contains("grid") && edges["backend"].contains("store"), "{:?}", edges["backend"]);
}

#[test]
fn every_module_says_first_what_it_owns() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    for file in files {
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.starts_with("//!"), "{} does not open with a //! line saying what it owns", file.display());
    }
}

/// The recipe for a third backend (docs/architecture.md, "Where each kind of change lands"): its module,
/// a variant of `backend::Kind` and an arm of `backend::create`; nothing else names a backend that is not
/// the local default. Checked on Slurm: outside its own module only `backend/mod.rs` (the `pub mod` and
/// the `create` arm) names it in code, and `backend/kind.rs` holds its variant.
#[test]
fn a_backend_is_named_only_by_its_module_its_kind_and_create() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let naming: BTreeSet<String> = files
        .iter()
        .filter(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            let code = text.split("#[cfg(test)]").next().unwrap().to_string();
            code.contains("slurm::") || code.contains("Kind::Slurm")
        })
        .map(|f| f.strip_prefix(&src).unwrap().display().to_string())
        .collect();
    assert_eq!(naming, BTreeSet::from(["backend/mod.rs".to_string(), "backend/slurm.rs".to_string()]), "a file beyond the recipe names the Slurm backend");
    let kind = std::fs::read_to_string(src.join("backend/kind.rs")).unwrap();
    assert!(kind.contains("Slurm = \"slurm\""), "backend/kind.rs holds the variants");
}

/// `lierl run` and `lierl status` ask a backend what it can do (`Backend::capabilities`) and what it
/// holds (`Backend::held`, in its own words); they never test which backend they have. So outside
/// src/backend/ no code names a backend's variant, and no code but the Slurm module reads Slurm's
/// state words.
#[test]
fn commands_ask_the_backend_instead_of_testing_which_it_is() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap().display().to_string();
        let text = std::fs::read_to_string(file).unwrap();
        let code = text.split("#[cfg(test)]").next().unwrap();
        if !rel.starts_with("backend/") {
            assert!(!code.contains("Kind::Local") && !code.contains("Kind::Slurm"), "{rel} tests which backend it has: ask `Backend::capabilities`");
        }
        if rel != "backend/slurm.rs" {
            for word in ["\"RUNNING\"", "\"PENDING\"", "\"COMPLETING\""] {
                assert!(!code.contains(word), "{rel} reads Slurm's state word {word}: `Held::running` says it");
            }
        }
    }
}

/// The cold set-up's long pole is the Rust build (docs/performance.md, "Set-up cost"): the binary
/// builds neither polars' query engine (its `lazy` feature) nor the HTTP/TLS stack that engine's file
/// cache pulls in, 125 crates lierl never used. A dependency that brings them back fails here, named.
#[test]
fn the_binary_builds_no_query_engine_and_no_network_stack() {
    let out = std::process::Command::new(env!("CARGO"))
        .args(["tree", "--offline", "--package", "lierl", "--edges", "normal", "--prefix", "none"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("running cargo tree");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    let tree = String::from_utf8_lossy(&out.stdout);
    let crates: BTreeSet<&str> = tree.lines().filter_map(|l| l.split_whitespace().next()).collect();
    assert!(crates.contains("polars-core") && crates.contains("polars-io"), "not the tree of lierl's build:\n{tree}");
    let unwanted: Vec<&&str> = ["polars-lazy", "polars-plan", "polars-stream", "polars-expr", "reqwest", "hyper", "rustls", "ring", "object_store"]
        .iter()
        .filter(|c| crates.contains(**c))
        .collect();
    assert!(unwanted.is_empty(), "the lierl binary builds {unwanted:?} again (`cargo tree -i {}` says what brings it)", unwanted.first().map_or("", |c| **c));
}

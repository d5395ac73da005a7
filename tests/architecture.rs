//! The module layering of README's architecture section, checked on the
//! source: each top-level module of src/ may use only the modules below it,
//! the renderer never needs the training framework, and no source file
//! grows past 900 lines.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Each top-level module and the modules it may use (README: Architecture),
/// the latter as one space-separated string (short to read, whatever the count).
/// Lower layers first; a module never uses one listed after it.
const LAYERS: &[(&str, &str)] = &[
    ("util", ""),
    ("core", "util"),
    ("shaders", ""),
    ("scene", "util"),
    ("points", "core scene util"),
    ("reference", "core scene util"),
    ("gpu", "util"),
    ("graph", "gpu shaders"),
    ("net", "core points util"),
    ("bake", "core net points reference scene util"),
    (
        "render",
        "core gpu graph points reference scene shaders util",
    ),
    ("headless", "core gpu graph render scene util"),
    (
        "eval",
        "bake core gpu headless net points reference render scene util",
    ),
    (
        "viewer",
        "core eval gpu graph headless points reference render scene util",
    ),
    (
        "cli",
        "bake core eval gpu headless net points reference render scene util viewer",
    ),
    ("fuzzing", "scene util"),
];

/// Modules that must build without candle (the renderer and what it needs).
const CANDLE_FREE: &[&str] = &[
    "util",
    "core",
    "scene",
    "points",
    "reference",
    "gpu",
    "render",
    "headless",
    "viewer",
];

const MAX_LINES: usize = 900;

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a file of src/ belongs to (src/x.rs and src/x/...).
fn module_of(file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src_dir()).unwrap();
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib" && name != "main").then_some(name)
}

/// The top-level modules a source text names as `crate::module`.
fn crate_uses(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let code = line.split("//").next().unwrap();
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let after = &rest[i + "crate::".len()..];
            let name: String = after
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                out.insert(name);
            }
            rest = after;
        }
    }
    out
}

fn files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(&src_dir(), &mut files);
    files.sort();
    files
}

#[test]
fn every_module_uses_only_the_layers_below_it() {
    let allowed: BTreeMap<&str, Vec<&str>> = LAYERS
        .iter()
        .map(|(m, deps)| (*m, deps.split_whitespace().collect()))
        .collect();
    let mut seen = BTreeSet::new();
    for file in files() {
        let Some(module) = module_of(&file) else {
            continue;
        };
        let allow = allowed.get(module.as_str()).unwrap_or_else(|| {
            panic!("src/{module}: a new top-level module: add it to LAYERS (and README's picture)")
        });
        seen.insert(module.clone());
        let text = std::fs::read_to_string(&file).unwrap();
        for used in crate_uses(&text) {
            // gpu/layout.rs's macros are exported at the crate root.
            let used = if used == "gpu_layout" || used == "gpu_struct" {
                "gpu".to_string()
            } else {
                used
            };
            assert!(
                used == module || allow.contains(&used.as_str()),
                "{} (module {module}) uses crate::{used}, which is not below it",
                file.display()
            );
        }
    }
    for (m, _) in LAYERS {
        assert!(
            seen.contains(*m) || *m == "shaders",
            "LAYERS names {m}, which src/ lacks"
        );
    }
    // The table itself is layered: a module may only use modules listed
    // before it (no cycles).
    for (i, (m, deps)) in LAYERS.iter().enumerate() {
        for d in deps.split_whitespace() {
            let j = LAYERS.iter().position(|(n, _)| *n == d).unwrap();
            assert!(j < i, "{m} may use {d}, listed after it");
        }
    }
}

/// No code line (comments cut off) of the source files of the modules that
/// `checked` picks contains `word`; `why(module)` ends the failure message.
fn assert_code_lacks(word: &str, checked: impl Fn(&str) -> bool, why: impl Fn(&str) -> String) {
    for file in files() {
        let Some(module) = module_of(&file) else {
            continue;
        };
        if !checked(&module) {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap();
            assert!(
                !code.contains(word),
                "{}:{}: {}",
                file.display(),
                n + 1,
                why(&module)
            );
        }
    }
}

#[test]
fn the_renderer_does_not_need_the_training_framework() {
    assert_code_lacks(
        "candle",
        |module| CANDLE_FREE.contains(&module),
        |module| format!("the {module} module must not use candle"),
    );
}

#[test]
fn no_source_file_is_over_900_lines() {
    for file in files() {
        let lines = std::fs::read_to_string(&file).unwrap().lines().count();
        assert!(
            lines <= MAX_LINES,
            "{}: {lines} lines; split it by concern (at most {MAX_LINES})",
            file.display()
        );
    }
}

#[test]
fn main_only_parses_and_dispatches() {
    let main = std::fs::read_to_string(src_dir().join("main.rs")).unwrap();
    assert!(
        main.lines().count() <= 150,
        "src/main.rs: {} lines",
        main.lines().count()
    );
}

/// Command-line parsing (clap) lives in cli/; the library's enums get their
/// clap values in cli/values.rs.
#[test]
fn clap_only_in_the_command_line_layer() {
    assert_code_lacks(
        "clap",
        |module| module != "cli",
        |_| "clap outside cli/ (give the type its values in cli/values.rs)".to_string(),
    );
}

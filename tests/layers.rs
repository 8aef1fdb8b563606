//! The module layering of docs/architecture.md, enforced: a top-level module
//! of `src/` names (through `crate::` paths in non-test code) only modules in
//! earlier rows of [`LAYERS`], and the files of one module form no cycle
//! (`super::` / `crate::module::` paths between them). Comments and the
//! trailing `#[cfg(test)] mod` of a file are not code. A new top-level module
//! fails this test until it has a row.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Lowest first: each module may import only the ones above it.
const LAYERS: &[&str] = &[
    "time", "platform", "units", "signal", "kin", "rsi", "ft", "control", "ident", "analysis",
    "config", "cycle", "sim", "record", "report", "gateway", "harness", "cli",
];

/// The code of a file without comments and its trailing test module.
fn code_of(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = String::new();
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        let t = line.trim();
        if t == "#[cfg(test)]"
            && lines.peek().is_some_and(|n| {
                let n = n.trim_start();
                n.starts_with("mod ")
                    || n.starts_with("pub mod ")
                    || n.starts_with("pub(crate) mod ")
            })
            && lines.peek().is_some_and(|n| n.trim_end().ends_with('{'))
        {
            break;
        }
        let code = line.find("//").map_or(line, |i| &line[..i]);
        out.push_str(code);
        out.push('\n');
    }
    out
}

fn ident_at(s: &str) -> Option<&str> {
    let end = s
        .find(|c: char| !(c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'))
        .unwrap_or(s.len());
    (end > 0).then(|| &s[..end])
}

/// The first path segment after every `prefix` in `code`, and the members of
/// `prefix{a, b::c}` groups.
fn segments_after(code: &str, prefix: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let boundary = rest[..i]
            .chars()
            .last()
            .is_none_or(|c| !(c.is_alphanumeric() || c == '_'));
        let after = &rest[i + prefix.len()..];
        if boundary {
            if let Some(group) = after.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                for part in group[..end].split(',') {
                    if let Some(id) = ident_at(part.trim()) {
                        out.insert(id.to_string());
                    }
                }
            } else if let Some(id) = ident_at(after) {
                out.insert(id.to_string());
            }
        }
        rest = after;
    }
    out
}

/// The path (`a::b::c`, identifiers only) after every `prefix` in `code`, and
/// of each member of `prefix{a::b, c}` groups.
fn paths_after(code: &str, prefix: &str) -> Vec<Vec<String>> {
    fn path(s: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut rest = s;
        while let Some(id) = ident_at(rest) {
            out.push(id.to_string());
            match rest[id.len()..].strip_prefix("::") {
                Some(r) => rest = r,
                None => break,
            }
        }
        out
    }
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find(prefix) {
        let boundary = rest[..i]
            .chars()
            .last()
            .is_none_or(|c| !(c.is_alphanumeric() || c == '_'));
        let after = &rest[i + prefix.len()..];
        if boundary {
            if let Some(group) = after.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                out.extend(group[..end].split(',').map(|p| path(p.trim())));
            } else {
                out.push(path(after));
            }
        }
        rest = after;
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "tests") {
                rust_files(&p, out);
            }
        } else if p.extension().is_some_and(|x| x == "rs")
            && !p.to_string_lossy().ends_with("tests.rs")
        {
            out.push(p);
        }
    }
}

fn files_of(src: &Path, module: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let file = src.join(format!("{module}.rs"));
    if file.is_file() {
        out.push(file);
    }
    let dir = src.join(module);
    if dir.is_dir() {
        rust_files(&dir, &mut out);
    }
    out
}

/// Strongly connected components with more than one node (Tarjan).
fn cycles(graph: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        let n = t.index.len();
        t.index.insert(v, n);
        t.low.insert(v, n);
        t.stack.push(v);
        t.on.insert(v);
        let g = t.g;
        for w in g.get(v).into_iter().flatten() {
            let w = w.as_str();
            if !t.index.contains_key(w) {
                visit(t, w);
                let lw = t.low[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if t.on.contains(w) {
                let iw = t.index[w];
                let lv = t.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if t.low[v] == t.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                comp.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                t.out.push(comp);
            }
        }
    }
    let mut t = T {
        g: graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn top_level(src: &Path) -> BTreeSet<String> {
    std::fs::read_dir(src)
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            let name = p.file_name()?.to_str()?.to_string();
            let name = match name.strip_suffix(".rs") {
                Some(n) => n.to_string(),
                None if p.is_dir() => name,
                None => return None,
            };
            (!["main", "lib", "bin"].contains(&name.as_str())).then_some(name)
        })
        .collect()
}

#[test]
fn modules_import_only_earlier_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let modules = top_level(&src);
    let unlisted: Vec<_> = modules
        .iter()
        .filter(|m| !LAYERS.contains(&m.as_str()))
        .collect();
    assert!(
        unlisted.is_empty(),
        "top-level modules without a row in LAYERS (and docs/architecture.md): {unlisted:?}"
    );
    let rank = |m: &str| LAYERS.iter().position(|l| *l == m);
    let mut wrong = Vec::new();
    for m in &modules {
        for f in files_of(&src, m) {
            for dep in segments_after(&code_of(&f), "crate::") {
                if dep == *m || !modules.contains(&dep) {
                    continue;
                }
                if rank(&dep) >= rank(m) {
                    wrong.push(format!(
                        "{} imports {dep} (a later layer than {m})",
                        f.strip_prefix(&src).unwrap().display()
                    ));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports against the layers:\n{}",
        wrong.join("\n")
    );
}

/// The files of each module form no cycle. A file is its module path inside
/// the module (`gateway/control_plane/telemetry.rs` is `control_plane::telemetry`,
/// a `mod.rs` its directory's), and a reference (`crate::gateway::a::b::Item`,
/// `super::b`) goes to the file of the longest module path it starts with, so
/// the files of submodules are checked one by one.
#[test]
fn the_files_of_a_module_form_no_cycle() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut found = Vec::new();
    for m in top_level(&src) {
        let dir = src.join(&m);
        if !dir.is_dir() {
            continue;
        }
        let files = files_of(&src, &m);
        let module_path = |f: &Path| -> Vec<String> {
            // `src/<m>.rs` is the module's root.
            let Ok(rel) = f.strip_prefix(&dir) else {
                return Vec::new();
            };
            let mut p: Vec<String> = rel
                .with_extension("")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().to_string())
                .collect();
            if p.last().is_some_and(|l| l == "mod") {
                p.pop();
            }
            p
        };
        let by_path: BTreeMap<Vec<String>, String> = files
            .iter()
            .map(|f| (module_path(f), f.to_string_lossy().to_string()))
            .collect();
        let resolve = |p: &[String]| {
            (1..=p.len())
                .rev()
                .find_map(|n| by_path.get(&p[..n]))
                .cloned()
        };
        let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for f in &files {
            let code = code_of(f);
            let me = f.to_string_lossy().to_string();
            let here = module_path(f);
            let parent = &here[..here.len().saturating_sub(1)];
            let mut refs = paths_after(&code, &format!("crate::{m}::"));
            refs.extend(
                paths_after(&code, "super::")
                    .into_iter()
                    .map(|p| parent.iter().cloned().chain(p).collect()),
            );
            let edges = refs
                .iter()
                .filter_map(|p| resolve(p))
                .filter(|d| *d != me)
                .collect();
            graph.insert(me, edges);
        }
        found.extend(cycles(&graph));
    }
    assert!(found.is_empty(), "file cycles inside modules: {found:?}");
}

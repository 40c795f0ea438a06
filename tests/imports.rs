//! The library's layering, read from its source: no cycle between top-level modules, and the
//! writers of reports and figures (`report/`, `figures/`) import only `results` and what
//! `results` itself stands on, never the modules that compute what they write.
//!
//! An import is any `crate::m…` path (grouped `crate::{a, b}` too) or a `super::` chain that
//! reaches the crate root, outside comments and outside test-only modules (`#[cfg(test)]`
//! blocks and files). The binary's `cli/` is not part of the library.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Module → (imported module → files importing it).
type Graph = BTreeMap<String, BTreeMap<String, BTreeSet<String>>>;

/// Every `.rs` file under `dir`.
fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().collect();
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The text without line comments and with `#[cfg(test)] mod x { … }` blocks removed; the
/// names of test-only child files (`#[cfg(test)] mod x;`) go to `test_children`.
fn strip(text: &str, test_children: &mut Vec<String>) -> String {
    let no_comments: String = text
        .lines()
        .map(|l| match l.find("//") {
            // a `//` inside a string literal is rare in paths; the cut only shortens a line
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n");
    let mut out = String::new();
    let mut rest = no_comments.as_str();
    while let Some(i) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..i]);
        let after = rest[i + "#[cfg(test)]".len()..].trim_start();
        let after = after.strip_prefix("pub ").unwrap_or(after);
        let Some(m) = after.strip_prefix("mod ") else {
            rest = &rest[i + 1..];
            continue;
        };
        let name: String = m
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        let tail = m[name.len()..].trim_start();
        if let Some(after_decl) = tail.strip_prefix(';') {
            test_children.push(name);
            rest = after_decl;
        } else if tail.starts_with('{') {
            let mut depth = 0usize;
            let mut end = tail.len();
            for (k, c) in tail.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            end = k + 1;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            rest = &tail[end..];
        } else {
            rest = tail;
        }
    }
    out.push_str(rest);
    out
}

fn ident(s: &str) -> &str {
    let n = s
        .char_indices()
        .find(|(_, c)| !(c.is_alphanumeric() || *c == '_'))
        .map_or(s.len(), |(i, _)| i);
    &s[..n]
}

/// The top-level names a path after the crate root names: `m` or each of `{a, b::c, …}`.
fn roots(after: &str, out: &mut Vec<String>) {
    if let Some(group) = after.strip_prefix('{') {
        let mut depth = 0usize;
        let mut start = 0;
        for (k, c) in group.char_indices() {
            match c {
                '{' => depth += 1,
                '}' if depth == 0 => {
                    out.push(ident(group[start..k].trim()).to_string());
                    return;
                }
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    out.push(ident(group[start..k].trim()).to_string());
                    start = k + 1;
                }
                _ => {}
            }
        }
    } else {
        out.push(ident(after).to_string());
    }
}

/// The top-level modules a file's text imports; `depth` is how many `super::` reach the root.
fn imports(text: &str, depth: usize) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices("crate::") {
        let before = text[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        roots(&text[i + "crate::".len()..], &mut out);
    }
    let chain = "super::".repeat(depth);
    for (i, _) in text.match_indices(&chain) {
        let before = text[..i].chars().next_back();
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let after = &text[i + chain.len()..];
        if !after.starts_with("super::") {
            roots(after, &mut out);
        }
    }
    out.retain(|m| !m.is_empty() && m != "self" && m != "super");
    out
}

fn graph() -> Graph {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut all = Vec::new();
    files(&src, &mut all);
    let rel = |p: &Path| p.strip_prefix(&src).unwrap().to_path_buf();
    let tops: BTreeSet<String> = all
        .iter()
        .map(|p| rel(p))
        .filter(|r| r.components().count() > 1 || !matches!(r.to_str(), Some("lib.rs" | "main.rs")))
        .map(|r| {
            let first = r.components().next().unwrap().as_os_str().to_string_lossy();
            first.trim_end_matches(".rs").to_string()
        })
        .filter(|t| t != "cli")
        .collect();
    // test-only files: children declared under #[cfg(test)], with everything below them
    let mut test_only: BTreeSet<PathBuf> = BTreeSet::new();
    let mut texts = Vec::new();
    for p in &all {
        let mut children = Vec::new();
        let text = strip(&std::fs::read_to_string(p).unwrap(), &mut children);
        let dir = if p
            .file_name()
            .is_some_and(|n| n == "mod.rs" || n == "lib.rs")
        {
            p.parent().unwrap().to_path_buf()
        } else {
            p.with_extension("")
        };
        for c in children {
            test_only.insert(dir.join(format!("{c}.rs")));
            test_only.insert(dir.join(&c));
        }
        texts.push((p.clone(), text));
    }
    let mut g = Graph::new();
    for (p, text) in texts {
        let r = rel(&p);
        let first = r.components().next().unwrap().as_os_str().to_string_lossy();
        let top = first.trim_end_matches(".rs").to_string();
        if !tops.contains(&top) || test_only.iter().any(|t| p.starts_with(t)) {
            continue;
        }
        // module depth: src/a.rs and src/a/mod.rs are 1, src/a/b.rs is 2
        let mut depth = r.components().count();
        if r.file_name().is_some_and(|n| n == "mod.rs") {
            depth -= 1;
        }
        let entry = g.entry(top.clone()).or_default();
        for m in imports(&text, depth) {
            if m != top && tops.contains(&m) {
                entry.entry(m).or_default().insert(r.display().to_string());
            }
        }
    }
    for t in tops {
        g.entry(t).or_default();
    }
    g
}

/// Strongly connected components with more than one module (Tarjan).
fn cycles(g: &Graph) -> Vec<Vec<String>> {
    struct T<'a> {
        g: &'a Graph,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        on: BTreeSet<&'a str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a str) {
        let i = t.index.len();
        t.index.insert(v, i);
        t.low.insert(v, i);
        t.stack.push(v);
        t.on.insert(v);
        for w in t.g[v].keys() {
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
            let mut c = Vec::new();
            loop {
                let w = t.stack.pop().unwrap();
                t.on.remove(w);
                c.push(w.to_string());
                if w == v {
                    break;
                }
            }
            if c.len() > 1 {
                c.sort();
                t.out.push(c);
            }
        }
    }
    let mut t = T {
        g,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in g.keys() {
        if !t.index.contains_key(v.as_str()) {
            visit(&mut t, v);
        }
    }
    t.out
}

fn below(g: &Graph, m: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![m.to_string()];
    while let Some(x) = todo.pop() {
        for w in g[&x].keys() {
            if seen.insert(w.clone()) {
                todo.push(w.clone());
            }
        }
    }
    seen
}

#[test]
fn no_cycle_between_top_level_modules() {
    let g = graph();
    assert!(g.len() > 30, "the source was not read: {:?}", g.keys());
    let found = cycles(&g);
    let mut msg = String::new();
    for c in &found {
        msg.push_str(&format!("cycle of {} modules: {c:?}\n", c.len()));
        for a in c {
            for (b, files) in &g[a] {
                if c.contains(b) {
                    msg.push_str(&format!("  {a} -> {b}: {files:?}\n"));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "{msg}fix: move the shared types down (results/ for what a job produces) so that one \
         direction of each edge goes"
    );
}

#[test]
fn report_and_figures_import_only_results_and_below() {
    let g = graph();
    let mut allowed = below(&g, "results");
    allowed.insert("results".into());
    assert!(allowed.contains("episode") && !allowed.contains("experiment"));
    let mut bad = Vec::new();
    for m in ["report", "figures"] {
        for (t, files) in &g[m] {
            if !allowed.contains(t) {
                bad.push(format!("{m} -> {t}: {files:?}"));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "writers import what computes their input (move the type into results/):\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_reader_finds_the_imports_it_must() {
    // the parser on known shapes, so that a reader that sees nothing cannot pass the tests above
    let mut kids = Vec::new();
    let text = strip(
        "use crate::{a::X, b::{Y, Z}};\n// crate::c\nfn f() { crate::d::g(); super::super::e::h(); }\n\
         #[cfg(test)]\nmod tests { use crate::f; }\n#[cfg(test)]\nmod more;\n",
        &mut kids,
    );
    let mut found = imports(&text, 2);
    found.sort();
    assert_eq!(found, ["a", "b", "d", "e"]);
    assert_eq!(kids, ["more"]);
    let g = graph();
    assert!(g["figures"].contains_key("results"), "{:?}", g["figures"]);
    assert!(g["experiment"].contains_key("episode"));
}

#[test]
fn the_cli_takes_no_lock_and_writes_no_manifest() {
    // the library's job calls own the folder locks and the manifests; the CLI parses and renders
    let cli = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/cli");
    let mut all = Vec::new();
    files(&cli, &mut all);
    assert!(all.len() > 10);
    let mut bad = Vec::new();
    for p in &all {
        let text = strip(&std::fs::read_to_string(p).unwrap(), &mut Vec::new());
        for needle in [
            "lock_folder(",
            "lock::take",
            "manifest::begin(",
            "manifest::seal(",
            "manifest::write(",
        ] {
            if text.contains(needle) {
                bad.push(format!("{}: {needle}", p.display()));
            }
        }
    }
    assert!(bad.is_empty(), "the CLI does a job's work itself: {bad:?}");
}

//! The library's files import each other without circles: every path that names another
//! module — `use crate::…`, `use super::…`, `use self::…`, grouped `use a::{b, c::d}`, and
//! the same paths written inline in code (`super::grid::Shard::ALL`) — is an arrow from its
//! file to the file that defines the module, and the arrows must form no loop. A loop ties
//! files that then can only change together (issue 24 found two in `src/experiment/`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// A file's module path: `src/lib.rs` → [], `src/a/mod.rs` → [a], `src/a/b.rs` → [a, b].
fn module_of(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|p| p.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap_or_default();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

/// The text without comments (line comments and block comments; doc links name modules
/// without importing them).
fn strip_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let b = text.as_bytes();
    let (mut i, mut in_str) = (0, false);
    while i < b.len() {
        if in_str {
            if b[i] == b'\\' && i + 1 < b.len() {
                out.push_str(&text[i..i + 2]);
                i += 2;
                continue;
            }
            in_str = b[i] != b'"';
        } else if b[i] == b'"' {
            in_str = true;
        } else if text[i..].starts_with("//") {
            i = text[i..].find('\n').map_or(b.len(), |n| i + n);
            continue;
        } else if text[i..].starts_with("/*") {
            i = text[i..].find("*/").map_or(b.len(), |n| i + n + 2);
            continue;
        }
        let c = text[i..].chars().next().unwrap();
        out.push(c);
        i += c.len_utf8();
    }
    out
}

/// The text without `#[cfg(test)] mod … { … }` blocks: a unit test may compare its file's
/// code with another module's (the portable kernels against the SIMD ones) without making
/// the library's files depend on each other.
fn strip_test_modules(code: &str) -> String {
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let after = rest[at + "#[cfg(test)]".len()..].trim_start();
        let body = after
            .strip_prefix("mod ")
            .or_else(|| after.strip_prefix("pub mod "))
            .or_else(|| after.strip_prefix("pub(crate) mod "));
        let Some(open) = body.and_then(|b| {
            let name_end = b.find(|c: char| !(c.is_alphanumeric() || c == '_'))?;
            b[name_end..].trim_start().starts_with('{').then_some(())?;
            Some(code.len() - b.len() + b.find('{')?)
        }) else {
            out.push_str("#[cfg(test)]");
            rest = &rest[at + "#[cfg(test)]".len()..];
            continue;
        };
        let mut depth = 0usize;
        let mut end = code.len();
        for (i, c) in code[open..].char_indices() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = open + i + 1;
                        break;
                    }
                }
                _ => {}
            }
        }
        rest = &code[end..];
    }
    out.push_str(rest);
    out
}

/// Expands a `use` tree (`a::{b, c::{d, e}}`) into its full paths.
fn expand(tree: &str) -> Vec<String> {
    let tree = tree.trim();
    let Some(open) = tree.find('{') else {
        return vec![tree.split(" as ").next().unwrap_or("").trim().to_string()];
    };
    let prefix = tree[..open].trim_end_matches("::").trim();
    // (Text that is no `use` tree, such as "use" inside a message, names nothing.)
    let Some(close) = tree[open + 1..].rfind('}') else {
        return Vec::new();
    };
    let inner = &tree[open + 1..open + 1 + close];
    let (mut parts, mut depth, mut start) = (Vec::new(), 0, 0);
    for (i, c) in inner.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&inner[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&inner[start..]);
    parts
        .into_iter()
        .filter(|p| !p.trim().is_empty())
        .flat_map(expand)
        .map(|p| match p.as_str() {
            "self" => prefix.to_string(),
            _ if prefix.is_empty() => p,
            _ => format!("{prefix}::{p}"),
        })
        .collect()
}

/// Every module path a file's code names, made absolute from the module `here` (the
/// file's, or an inline `mod` block's inside it).
fn named_paths(code: &str, file_module: &[String]) -> Vec<Vec<String>> {
    let mut found = Vec::new();
    // Inline `mod name {` blocks change what `super` and `self` mean inside them.
    let mut scopes: Vec<(usize, Vec<String>)> = Vec::new();
    let mut depth = 0usize;
    let mut here = file_module.to_vec();
    let bytes = code.as_bytes();
    let mut i = 0;
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    while i < bytes.len() {
        if !code.is_char_boundary(i) {
            i += 1;
            continue;
        }
        let rest = &code[i..];
        let boundary = i == 0 || !ident(bytes[i - 1]);
        if boundary && rest.starts_with("mod ") {
            let name: String = rest[4..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let after = rest[4 + name.len()..].trim_start();
            if after.starts_with('{') {
                scopes.push((depth, here.clone()));
                here.push(name.clone());
            }
        }
        if boundary && rest.starts_with("use ") {
            let end = rest.find(';').unwrap_or(rest.len());
            for p in expand(&rest[4..end]) {
                found.push(absolute(&p, &here));
            }
            i += end;
            continue;
        }
        if boundary
            && (rest.starts_with("crate::")
                || rest.starts_with("super::")
                || rest.starts_with("self::"))
        {
            let len = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(rest.len());
            found.push(absolute(&rest[..len], &here));
            i += len;
            continue;
        }
        match bytes[i] {
            b'{' => depth += 1,
            b'}' => {
                depth = depth.saturating_sub(1);
                if scopes.last().is_some_and(|(d, _)| *d == depth) {
                    here = scopes.pop().unwrap().1;
                }
            }
            _ => {}
        }
        i += 1;
    }
    found.retain(|p| !p.is_empty() || file_module.is_empty());
    found
}

/// `crate::a::b`, `super::b`, `self::b` from module `here` as a path from the crate root;
/// other paths (std, dependencies, the crate's own name from the binary) are empty.
fn absolute(path: &str, here: &[String]) -> Vec<String> {
    let mut segs = path
        .trim()
        .trim_end_matches("::")
        .split("::")
        .map(str::trim);
    let mut base: Vec<String> = match segs.next() {
        Some("crate") => Vec::new(),
        Some("self") => here.to_vec(),
        Some("super") => here[..here.len().saturating_sub(1)].to_vec(),
        _ => return Vec::new(),
    };
    for s in segs {
        match s {
            "super" => {
                base.pop();
            }
            "" | "*" => {}
            s => base.push(s.to_string()),
        }
    }
    base
}

/// The arrows between files: for each named path, the file of its longest module prefix.
fn arrows(files: &BTreeMap<Vec<String>, String>) -> BTreeMap<String, BTreeSet<String>> {
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, text) in files {
        let from = module.join("::");
        let set = out.entry(from.clone()).or_default();
        for p in named_paths(&strip_test_modules(&strip_comments(text)), module) {
            let to = (0..=p.len())
                .rev()
                .find_map(|n| files.get_key_value(&p[..n]).map(|(k, _)| k.join("::")));
            // A submodule naming its own parent (`super::Config` from config/adaptive.rs)
            // is not counted: the parent declares it and holds what its children share, as
            // a folder's face; the circles that cost are between siblings and cousins.
            let inside = |t: &String| t.is_empty() || from.starts_with(&format!("{t}::"));
            if let Some(to) = to.filter(|t| *t != from && !inside(t)) {
                set.insert(to);
            }
        }
    }
    out
}

/// A loop of arrows, if any (depth-first search).
fn find_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(n.to_string(), 1);
        stack.push(n.to_string());
        for m in graph.get(n).into_iter().flatten() {
            match state.get(m.as_str()).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|s| s == m).unwrap();
                    let mut c = stack[start..].to_vec();
                    c.push(m.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(m, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(n.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for n in graph.keys() {
        if state.get(n.as_str()).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(n, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

/// The binary's files: `src/main.rs` (its crate root) and `src/cli/`.
fn is_binary(rel: &Path) -> bool {
    rel == Path::new("main.rs") || rel.starts_with("cli")
}

/// The `.rs` files of `src/` for which `keep` (given the path under `src/`) holds, by
/// module path.
fn src_files(keep: impl Fn(&Path) -> bool) -> BTreeMap<Vec<String>, String> {
    let root = crate::common::repo("src");
    let mut files = BTreeMap::new();
    let mut dirs = vec![root.clone()];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let rel = p.strip_prefix(&root).unwrap();
                if keep(rel) {
                    let module = if rel == Path::new("main.rs") {
                        Vec::new()
                    } else {
                        module_of(rel)
                    };
                    files.insert(module, std::fs::read_to_string(&p).unwrap());
                }
            }
        }
    }
    files
}

/// The library's files. The binary is its own crate, above the library: it cannot close
/// a loop there, and its `crate::` names its own root, not the library's.
fn library_files() -> BTreeMap<Vec<String>, String> {
    src_files(|rel| !is_binary(rel))
}

#[test]
fn the_checker_finds_a_circle_through_super_and_grouped_uses() {
    // a/x.rs names a/y.rs through `super::` inline; y names x through a grouped `use`.
    let files: BTreeMap<Vec<String>, String> = [
        (vec![], "pub mod a;".to_string()),
        (vec!["a".into()], "pub mod x;\npub mod y;".to_string()),
        (
            vec!["a".into(), "x".into()],
            "// use super::y::Gone; (a comment)\nfn f() { super::y::g(); }".to_string(),
        ),
        (
            vec!["a".into(), "y".into()],
            "use crate::{a::{x::{self, Thing}}, limits};\npub fn g() {}".to_string(),
        ),
    ]
    .into_iter()
    .collect();
    let c = find_circle(&arrows(&files)).expect("a circle");
    assert!(
        c.contains(&"a::x".to_string()) && c.contains(&"a::y".to_string()),
        "{c:?}"
    );
    // Without the inline path the loop is gone; a test module's `use super::*` is no arrow.
    let mut files = files;
    files.insert(
        vec!["a".into(), "x".into()],
        "fn f() {}\n#[cfg(test)]\nmod tests { use super::*; use crate::a::y; fn t() { y::g(); } }"
            .to_string(),
    );
    assert_eq!(find_circle(&arrows(&files)), None);
}

#[test]
fn the_library_has_no_import_circle() {
    let files = library_files();
    assert!(files.len() > 40, "{} files", files.len());
    let graph = arrows(&files);
    // The reader sees the real structure: the results writer uses the JSONL format.
    assert!(
        graph["experiment::results_file"].contains("experiment::jsonl"),
        "{graph:?}"
    );
    if let Some(c) = find_circle(&graph) {
        panic!("an import circle in src/: {}", c.join(" -> "));
    }
}

#[test]
fn the_binary_has_no_import_circle() {
    // The binary's own files (`main.rs` as its root, `cli/`), read the same way: `crate::`
    // there is the binary's root; its `gpomcp::` paths name the library, not a file here.
    let files = src_files(is_binary);
    assert!(files.contains_key(&Vec::new()), "no main.rs");
    assert!(files.len() > 3, "{} files", files.len());
    let graph = arrows(&files);
    assert!(graph["cli::run"].contains("cli::print"), "{graph:?}");
    if let Some(c) = find_circle(&graph) {
        panic!("an import circle in the binary: {}", c.join(" -> "));
    }
}

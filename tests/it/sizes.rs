//! The size bars of issue 24, kept true: a file of the library holds one meaning and stays
//! readable (≤ 700 lines; `simd.rs`'s per-ISA kernels excepted), the binary is thin
//! (`main.rs` ≤ 150 lines, each `src/cli/` file ≤ 300), the config module is its schema
//! (≤ 450 lines), and no function — library, binary or Python binding — runs over 120
//! lines from its `fn` to its closing brace.

use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 700;
const MAX_FN_LINES: usize = 120;

/// Every `.rs` file under `dir`, sorted (so failures list the same way every run).
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let p = e.expect("a directory entry").path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The code with comments, string and char literals blanked (newlines kept, so line
/// numbers hold): braces inside them must not count.
fn blank_literals(text: &str) -> Vec<u8> {
    let b = text.as_bytes();
    let mut out = b.to_vec();
    let blank = |out: &mut Vec<u8>, from: usize, to: usize| {
        for c in &mut out[from..to.min(b.len())] {
            if *c != b'\n' {
                *c = b' ';
            }
        }
    };
    let mut i = 0;
    while i < b.len() {
        let rest = &b[i..];
        if rest.starts_with(b"//") {
            let end = rest
                .iter()
                .position(|&c| c == b'\n')
                .map_or(b.len(), |n| i + n);
            blank(&mut out, i, end);
            i = end;
        } else if rest.starts_with(b"/*") {
            // Block comments nest in Rust.
            let (mut depth, mut j) = (0usize, i);
            while j < b.len() {
                if b[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if b[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    j += 1;
                }
            }
            blank(&mut out, i, j);
            i = j;
        } else if let Some(hashes) = raw_string_start(rest) {
            // r"…", r#"…"#, br#"…"#: ends at a quote followed by as many hashes.
            let open = rest
                .iter()
                .position(|&c| c == b'"')
                .expect("a raw string opens")
                + 1;
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            let end = b[i + open..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .map_or(b.len(), |n| i + open + n + close.len());
            blank(&mut out, i, end);
            i = end;
        } else if rest[0] == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            blank(&mut out, i, j + 1);
            i = j + 1;
        } else if rest[0] == b'\'' {
            // A char literal ('{', '\n', '\u{7d}') closes within a few bytes; a lifetime
            // ('a, 'static) does not.
            let len = if rest.get(1) == Some(&b'\\') {
                rest[2..].iter().position(|&c| c == b'\'').map(|n| n + 3)
            } else {
                let ch = text[i + 1..].chars().next().map_or(1, char::len_utf8);
                (rest.get(1 + ch) == Some(&b'\'')).then_some(ch + 2)
            };
            match len {
                Some(n) => {
                    blank(&mut out, i, i + n);
                    i += n;
                }
                None => i += 1,
            }
        } else {
            i += 1;
        }
    }
    out
}

/// `Some(number of #)` where a raw (byte) string literal starts here.
fn raw_string_start(rest: &[u8]) -> Option<usize> {
    let r = rest
        .strip_prefix(b"br")
        .or_else(|| rest.strip_prefix(b"r"))?;
    let hashes = r.iter().take_while(|&&c| c == b'#').count();
    (r.get(hashes) == Some(&b'"')).then_some(hashes)
}

/// Each function with a body: (name, first line, length in lines), 1-based lines.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = blank_literals(text);
    let line_of = |at: usize| code[..at].iter().filter(|&&c| c == b'\n').count() + 1;
    let is_ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    let mut out = Vec::new();
    let mut i = 0;
    while i + 3 < code.len() {
        let word = code[i..].starts_with(b"fn ") && (i == 0 || !is_ident(code[i - 1]));
        if !word {
            i += 1;
            continue;
        }
        let name_at = i + 3;
        let name_len = code[name_at..].iter().take_while(|&&c| is_ident(c)).count();
        let name = String::from_utf8_lossy(&code[name_at..name_at + name_len]).into_owned();
        // The body opens at the first `{` outside the signature's parentheses and
        // generics; a `;` first means a declaration without a body (a trait method).
        let (mut depth, mut j, mut open) = (0i32, name_at + name_len, None);
        while j < code.len() {
            match code[j] {
                b'(' | b'[' => depth += 1,
                b')' | b']' => depth -= 1,
                b'{' if depth == 0 => {
                    open = Some(j);
                    break;
                }
                b';' if depth == 0 => break,
                _ => {}
            }
            j += 1;
        }
        if let Some(open) = open {
            let mut braces = 0i32;
            let mut end = code.len() - 1;
            for (k, &c) in code[open..].iter().enumerate() {
                match c {
                    b'{' => braces += 1,
                    b'}' => {
                        braces -= 1;
                        if braces == 0 {
                            end = open + k;
                            break;
                        }
                    }
                    _ => {}
                }
            }
            let (first, last) = (line_of(i), line_of(end));
            out.push((name, first, last - first + 1));
        }
        i = name_at + name_len;
    }
    out
}

fn lines(p: &Path) -> usize {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .count()
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn files_stay_within_their_size() {
    let root = root();
    let mut over = Vec::new();
    for p in rust_files(&root.join("src")) {
        let rel = p.strip_prefix(&root).expect("under the root").to_path_buf();
        let rel_s = rel.to_string_lossy().replace('\\', "/");
        let limit = match rel_s.as_str() {
            "src/simd.rs" => continue,
            "src/main.rs" => 150,
            "src/config/mod.rs" => 450,
            s if s.starts_with("src/cli/") => 300,
            _ => MAX_FILE_LINES,
        };
        let n = lines(&p);
        if n > limit {
            over.push(format!("{rel_s}: {n} lines (limit {limit})"));
        }
    }
    assert!(
        over.is_empty(),
        "files over their size:\n{}",
        over.join("\n")
    );
}

#[test]
fn no_function_runs_over_120_lines() {
    let root = root();
    let mut over = Vec::new();
    for dir in ["src", "python/src"] {
        for p in rust_files(&root.join(dir)) {
            let text = std::fs::read_to_string(&p).expect("a readable source file");
            for (name, line, n) in functions(&text) {
                if n > MAX_FN_LINES {
                    let rel = p.strip_prefix(&root).expect("under the root");
                    over.push(format!("{}:{line}: fn {name}: {n} lines", rel.display()));
                }
            }
        }
    }
    assert!(
        over.is_empty(),
        "functions over {MAX_FN_LINES} lines:\n{}",
        over.join("\n")
    );
}

#[test]
fn the_function_scanner_counts_what_it_should() {
    // Hand-counted: `a` spans lines 1–4, `b` 5–9 (braces in its string, char, raw string
    // and comment must not end it early or late), `c` declares no body, `d` has a
    // lifetime and a where-clause.
    let text = "fn a() {\n    let x = 1;\n    x\n}\npub fn b(v: &[u8]) -> usize {\n    let s = \"}}\"; let c = '}'; let r = r#\"{\"#;\n    // }\n    /* { */ s.len() + v.len()\n}\ntrait T { fn c(&self); }\nfn d<'a>(x: &'a str) -> &'a str where 'a: 'a {\n    x\n}\n";
    let f = functions(text);
    let got: Vec<(&str, usize, usize)> = f.iter().map(|(n, l, c)| (n.as_str(), *l, *c)).collect();
    assert_eq!(got, vec![("a", 1, 4), ("b", 5, 5), ("d", 11, 3)]);
}

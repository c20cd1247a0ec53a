//! The model build's fingerprint, shared by `build.rs` (which compiles it in as
//! `BAIT_MODEL_BUILD`) and the test that checks it (`tests/model_build.rs`).
//!
//! It hashes what decides the records of a trial, and nothing else where that can be told
//! safely:
//!
//! - **The code of the `bait` crate and of this crate's record-making modules** (all of
//!   `src/` but the modules that only read records: [`RECORD_READERS`]). Code is each Rust
//!   source (`*.rs`; hidden files such as editors' swap and lock files left out) read by its
//!   tokens: comments (line, block and doc comments) are left out, and so are blank lines,
//!   trailing white space, `\r` before `\n`, a unit-test module that closes its file
//!   (`#[cfg(test)] mod name { … }`, its braces counted outside string and character
//!   literals) and the files of a module declared `#[cfg(test)] mod name;` at the top of
//!   its parent. String literals are kept as they are.
//! - **How the two crates are built from other packages:** the lines of their manifests'
//!   `[dependencies]` and `[build-dependencies]` (also per target), the workspace's
//!   `[workspace.dependencies]` entries they name and its `[patch]` tables, and the
//!   `Cargo.lock` entries (name, version, source, checksum) of the packages they are built
//!   from: their dependencies' closure, without their dev-dependencies.
//!
//! So a change of comments, docs or unit tests, of figures or statistics, an editor's swap
//! file, or an update of a package that only the tests, the ROS bridge, the study server or
//! the command line use leaves the build as it is; a change of code or of a dependency of
//! the model changes it. (A build that ignores `Cargo.lock`, `cargo install` without
//! `--locked`, may differ from the one the lock names.)
//!
//! The hash is FNV-1a (64 bits) over each file's path relative to its crate and its code, in
//! the order of their paths, then the manifests' lines and the locked entries: a change
//! detector, not a signature.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// This crate's modules that only read records (summaries, statistics, figures, reports,
/// labels, the study's analysis, the benchmark), relative to `src/`: a change there changes
/// no trial's records, so it is no other build.
pub const RECORD_READERS: &[&str] = &[
    "bench.rs",
    "label",
    "metrics.rs",
    "paper.rs",
    "plot",
    "report.rs",
    "reproduce.rs",
    "stats",
    "study",
    "summary.rs",
];

/// FNV-1a over the items written into it, each length-prefixed.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Writes one item: its length, then its bytes.
    fn item(&mut self, bytes: &[u8]) {
        self.bytes(&(bytes.len() as u64).to_le_bytes());
        self.bytes(bytes);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// A Rust source read by its tokens' kinds: `code` is its text with every comment left out
/// (a block comment becomes one space) and `\r\n` read as `\n`; `literal[i]` says whether
/// `code[i]` belongs to a string or character literal, quotes included.
struct Lexed {
    code: Vec<char>,
    literal: Vec<bool>,
}

impl Lexed {
    /// The code with every literal's characters blanked: what braces and attributes are
    /// looked for in.
    fn masked(&self) -> Vec<char> {
        self.code
            .iter()
            .zip(&self.literal)
            .map(|(&c, &l)| if l { ' ' } else { c })
            .collect()
    }
}

/// Whether `c` can be part of an identifier.
fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

fn lex(source: &str) -> Lexed {
    let src: Vec<char> = source.replace("\r\n", "\n").chars().collect();
    let n = src.len();
    let at = |i: usize| src.get(i).copied();
    let mut out = Lexed {
        code: Vec::with_capacity(n),
        literal: Vec::with_capacity(n),
    };
    let mut i = 0;
    while i < n {
        let c = src[i];
        let next = at(i + 1);
        if c == '/' && next == Some('/') {
            while i < n && src[i] != '\n' {
                i += 1;
            }
            continue;
        }
        if c == '/' && next == Some('*') {
            let mut depth = 0usize;
            while i < n {
                if src[i] == '/' && at(i + 1) == Some('*') {
                    depth += 1;
                    i += 2;
                } else if src[i] == '*' && at(i + 1) == Some('/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
            out.code.push(' ');
            out.literal.push(false);
            continue;
        }
        let mut end = None;
        // A raw string: r"…", r#"…"#, br"…" (its r starts a token, or follows such a b).
        let starts_token = |k: usize| k == 0 || !is_ident(src[k - 1]);
        if c == 'r' && (starts_token(i) || (src[i - 1] == 'b' && starts_token(i - 1))) {
            let mut j = i + 1;
            while at(j) == Some('#') {
                j += 1;
            }
            if at(j) == Some('"') {
                let hashes = j - i - 1;
                let mut k = j + 1;
                end = Some(loop {
                    if k >= n {
                        break n;
                    }
                    if src[k] == '"' && (1..=hashes).all(|h| at(k + h) == Some('#')) {
                        break k + 1 + hashes;
                    }
                    k += 1;
                });
            }
        } else if c == '"' {
            let mut k = i + 1;
            while k < n && src[k] != '"' {
                k += if src[k] == '\\' { 2 } else { 1 };
            }
            end = Some((k + 1).min(n));
        } else if c == '\'' {
            // A character literal ('x', '\n', '\'', '\u{…}'); otherwise a lifetime or a label.
            if next == Some('\\') {
                let mut k = i + 3;
                while k < n && src[k] != '\'' && src[k] != '\n' {
                    k += 1;
                }
                end = Some((k + 1).min(n));
            } else if at(i + 2) == Some('\'') {
                end = Some(i + 3);
            }
        }
        match end {
            Some(end) => {
                out.code.extend_from_slice(&src[i..end]);
                out.literal.extend(std::iter::repeat_n(true, end - i));
                i = end;
            }
            None => {
                out.code.push(c);
                out.literal.push(false);
                i += 1;
            }
        }
    }
    out
}

/// The code of a Rust source, as the fingerprint reads it (module doc): lines split where a
/// newline is no literal's, each without its trailing white space, blank ones left out.
pub fn code_of(source: &str) -> String {
    let lexed = lex(source);
    let end = trailing_test_module(&lexed).unwrap_or(lexed.code.len());
    let mut code = String::new();
    let mut line: Vec<(char, bool)> = Vec::new();
    let mut flush = |line: &mut Vec<(char, bool)>| {
        while line.last().is_some_and(|&(c, l)| !l && c.is_whitespace()) {
            line.pop();
        }
        if !line.is_empty() {
            code.extend(line.iter().map(|&(c, _)| c));
            code.push('\n');
        }
        line.clear();
    };
    for (&c, &l) in lexed.code[..end].iter().zip(&lexed.literal[..end]) {
        if c == '\n' && !l {
            flush(&mut line);
        } else {
            line.push((c, l));
        }
    }
    flush(&mut line);
    code
}

/// Where `word` occurs in `masked` as a token of its own, from `from` on.
fn find_token(masked: &[char], word: &str, from: usize) -> Option<usize> {
    let w: Vec<char> = word.chars().collect();
    (from..masked.len().saturating_sub(w.len() - 1)).find(|&i| {
        masked[i..i + w.len()] == w[..]
            && (i == 0 || !is_ident(masked[i - 1]) || !is_ident(w[0]))
            && masked
                .get(i + w.len())
                .is_none_or(|&c| !is_ident(c) || !is_ident(w[w.len() - 1]))
    })
}

/// A module declared at `i` (white space first): `mod NAME` then `{` or `;`, as (NAME, the
/// index of the `{` or `;`).
fn module_at(masked: &[char], i: usize) -> Option<(String, usize)> {
    let skip_ws = |mut i: usize| {
        while masked.get(i).is_some_and(|c| c.is_whitespace()) {
            i += 1;
        }
        i
    };
    let mut i = skip_ws(i);
    if masked.get(i..i + 3)? != ['m', 'o', 'd'] || !masked.get(i + 3)?.is_whitespace() {
        return None;
    }
    i = skip_ws(i + 3);
    let start = i;
    while masked.get(i).is_some_and(|&c| is_ident(c)) {
        i += 1;
    }
    let name: String = masked[start..i].iter().collect();
    i = skip_ws(i);
    match masked.get(i) {
        Some('{' | ';') if !name.is_empty() => Some((name, i)),
        _ => None,
    }
}

/// The attribute a unit-test module is declared under.
const TEST_ATTR: &str = "#[cfg(test)]";

/// The module declared right after the `#[cfg(test)]` at `at` ([`module_at`]).
fn test_module_at(masked: &[char], at: usize) -> Option<(String, usize)> {
    module_at(masked, at + TEST_ATTR.chars().count())
}

/// The index in the code of the `#[cfg(test)]` of a unit-test module that closes the file:
/// its braces, counted outside literals, close at the file's last non-blank character.
fn trailing_test_module(lexed: &Lexed) -> Option<usize> {
    let masked = lexed.masked();
    let mut last = None;
    let mut from = 0;
    while let Some(at) = find_token(&masked, TEST_ATTR, from) {
        last = Some(at);
        from = at + 1;
    }
    let at = last?;
    let (_, open) = test_module_at(&masked, at)?;
    if masked[open] != '{' {
        return None;
    }
    let mut depth = 0i64;
    for (i, &c) in masked.iter().enumerate().skip(open) {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            _ => {}
        }
        if depth == 0 {
            return masked[i + 1..].iter().all(|c| c.is_whitespace()).then_some(at);
        }
    }
    None
}

/// Every Rust source under `dir`, recursively: files named `*.rs` that are not hidden
/// (`.…`). Links are followed to files only (a link to a folder could loop), and a link
/// that leads nowhere is no source.
pub fn rust_sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    collect(dir, &mut out);
    out.sort();
    out
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') {
            continue;
        }
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            collect(&path, out);
        } else if name.ends_with(".rs") && (kind.is_file() || path.is_file()) {
            out.push(path);
        }
    }
}

/// The files of the modules `sources` declare as unit tests at their top level: a
/// `#[cfg(test)]` with no other attribute, at brace depth 0, on `mod name;`, in a file that
/// declares no other `mod name`: `name.rs` and the folder `name/` beside the declaring
/// module's children. Any other layout (a nested module, a `#[path]`, a second declaration
/// under another condition) is left as code.
pub fn test_module_files(sources: &[(PathBuf, String)]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for (file, text) in sources {
        let Some(parent) = file.parent() else {
            continue;
        };
        let stem = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        // A module's children sit beside `lib.rs`, `main.rs` and `mod.rs`, and in a folder
        // named after any other file.
        let dir = if ["lib", "main", "mod"].contains(&stem.as_str()) {
            parent.to_path_buf()
        } else {
            parent.join(&stem)
        };
        let masked = lex(text).masked();
        let mut from = 0;
        while let Some(at) = find_token(&masked, TEST_ATTR, from) {
            from = at + 1;
            let Some((name, end)) = test_module_at(&masked, at) else {
                continue;
            };
            let depth: i64 = masked[..at]
                .iter()
                .map(|&c| match c {
                    '{' => 1,
                    '}' => -1,
                    _ => 0,
                })
                .sum();
            let before = masked[..at].iter().rev().find(|c| !c.is_whitespace());
            let mut declarations = 0;
            let mut k = 0;
            while let Some(m) = find_token(&masked, "mod", k) {
                k = m + 1;
                if module_at(&masked, m).is_some_and(|(other, _)| other == name) {
                    declarations += 1;
                }
            }
            if masked[end] == ';' && depth == 0 && before != Some(&']') && declarations == 1 {
                out.push(dir.join(format!("{name}.rs")));
                out.push(dir.join(name));
            }
        }
    }
    out
}

/// Whether a manifest's section header names build dependencies: `[dependencies]`,
/// `[build-dependencies]`, their `[target.….…]` forms, or one dependency's table
/// (`[dependencies.name]`); the name of that one dependency, if so.
fn dependency_section(header: &str) -> Option<Option<String>> {
    let h = header.trim().trim_start_matches('[').trim_end_matches(']').trim();
    let h = match h.strip_prefix("target.") {
        // `target.'cfg(…)'.dependencies`: what follows the quoted or dotted platform.
        Some(rest) => match rest.rfind("dependencies") {
            Some(i) => &rest[rest[..i].rfind('.').map_or(0, |d| d + 1)..],
            None => return None,
        },
        None => h,
    };
    for kind in ["dependencies", "build-dependencies"] {
        if h == kind {
            return Some(None);
        }
        if let Some(name) = h.strip_prefix(kind).and_then(|r| r.strip_prefix('.')) {
            return Some(Some(name.trim_matches('"').to_string()));
        }
    }
    None
}

/// A manifest's key at the start of `line` (`name = …`, `name.workspace = true`, `"name" = …`).
fn key_of(line: &str) -> Option<String> {
    let key = line.split('=').next()?.trim();
    let key = key.split('.').next()?.trim().trim_matches('"');
    (!key.is_empty()).then(|| key.to_string())
}

/// A manifest's key lines, each with the header of its section (`""` before the first),
/// comments and blank lines left out.
fn manifest_lines(manifest: &str) -> Vec<(&str, &str)> {
    let mut out = Vec::new();
    let mut header = "";
    for raw in manifest.lines() {
        let line = raw.split(" #").next().unwrap_or("").trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if line.starts_with('[') {
            header = line;
        } else {
            out.push((header, line));
        }
    }
    out
}

/// The packages a manifest builds with (not its dev-dependencies; a renamed one under both
/// names), and its dependency sections' lines (each after its header), comments and blank
/// lines left out.
pub fn manifest_dependencies(manifest: &str) -> (BTreeSet<String>, Vec<String>) {
    let mut names = BTreeSet::new();
    let mut lines = Vec::new();
    for (header, line) in manifest_lines(manifest) {
        let Some(table) = dependency_section(header) else {
            continue;
        };
        // One dependency's table names it; a dependencies table's keys do.
        match table {
            Some(name) => names.insert(name),
            None => key_of(line).is_some_and(|key| names.insert(key)),
        };
        if let Some(i) = line.find("package") {
            if let Some(renamed) = line[i..].split('"').nth(1) {
                names.insert(renamed.to_string());
            }
        }
        lines.push(format!("{header} {line}"));
    }
    (names, lines)
}

/// The lines of the workspace manifest that decide how `names` are built: their
/// `[workspace.dependencies]` entries and every `[patch…]` table.
pub fn workspace_lines(manifest: &str, names: &BTreeSet<String>) -> Vec<String> {
    manifest_lines(manifest)
        .into_iter()
        .filter(|(header, line)| {
            header.starts_with("[patch")
                || (*header == "[workspace.dependencies]" && key_of(line).is_some_and(|k| names.contains(&k)))
        })
        .map(|(header, line)| format!("{header} {line}"))
        .collect()
}

/// One `[[package]]` of a `Cargo.lock`.
#[derive(Default)]
struct Locked {
    name: String,
    version: String,
    source: String,
    checksum: String,
    dependencies: Vec<String>,
}

/// The `Cargo.lock` entries (`name version source checksum`, sorted) of the packages the
/// roots (name, the packages each builds with) are built from, themselves included: the
/// roots' dependencies among those packages, then every dependency's, to the closure (a
/// dependency named `name`, `name version` or `name version (source)`).
pub fn locked_closure(lock: &str, roots: &[(&str, &BTreeSet<String>)]) -> Vec<String> {
    let mut packages: Vec<Locked> = Vec::new();
    let mut current = false;
    let mut in_deps = false;
    for line in lock.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            // Any table ends a package: `[[patch.unused]]` and `[metadata]` are none.
            current = line == "[[package]]";
            if current {
                packages.push(Locked::default());
            }
            in_deps = false;
            continue;
        }
        let Some(p) = packages.last_mut().filter(|_| current) else {
            continue;
        };
        let quoted = |v: &str| {
            v.trim()
                .trim_end_matches(',')
                .trim()
                .trim_matches('"')
                .to_string()
        };
        if in_deps {
            if line == "]" {
                in_deps = false;
            } else {
                p.dependencies.push(quoted(line));
            }
        } else if let Some(v) = line.strip_prefix("name = ") {
            p.name = quoted(v);
        } else if let Some(v) = line.strip_prefix("version = ") {
            p.version = quoted(v);
        } else if let Some(v) = line.strip_prefix("source = ") {
            p.source = quoted(v);
        } else if let Some(v) = line.strip_prefix("checksum = ") {
            p.checksum = quoted(v);
        } else if line == "dependencies = [" {
            in_deps = true;
        }
    }
    let mut by_name: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, p) in packages.iter().enumerate() {
        by_name.entry(p.name.as_str()).or_default().push(i);
    }
    let resolve = |dep: &str| -> Vec<usize> {
        let mut parts = dep.split_whitespace();
        let name = parts.next().unwrap_or("");
        let version = parts.next();
        let source = parts
            .next()
            .map(|s| s.trim_start_matches('(').trim_end_matches(')'));
        let all = by_name.get(name).cloned().unwrap_or_default();
        all.into_iter()
            .filter(|&i| version.is_none_or(|v| packages[i].version == v))
            .filter(|&i| source.is_none_or(|s| packages[i].source == s))
            .collect()
    };
    let mut seen = BTreeSet::new();
    let mut todo: Vec<usize> = Vec::new();
    for (root, builds_with) in roots {
        for i in resolve(root) {
            seen.insert(i);
            let deps = packages[i].dependencies.iter();
            let kept = deps.filter(|d| {
                d.split_whitespace()
                    .next()
                    .is_some_and(|n| builds_with.contains(n))
            });
            todo.extend(kept.flat_map(|d| resolve(d)));
        }
    }
    while let Some(i) = todo.pop() {
        if seen.insert(i) {
            todo.extend(packages[i].dependencies.iter().flat_map(|d| resolve(d)));
        }
    }
    let mut out: Vec<String> = seen
        .into_iter()
        .map(|i| {
            let p = &packages[i];
            format!("{} {} {} {}", p.name, p.version, p.source, p.checksum)
        })
        .collect();
    out.sort();
    out
}

/// What the fingerprint covers: crates (name, folder, paths under `src/` left out) and,
/// in a workspace, the workspace's manifest and `Cargo.lock`.
pub struct Covered {
    pub crates: Vec<(&'static str, PathBuf, &'static [&'static str])>,
    pub workspace: Option<PathBuf>,
}

/// What the fingerprint covers, seen from this crate's folder `manifest`: `bait` and this
/// crate but its [`RECORD_READERS`] in the workspace, with the workspace's manifest and
/// lock; outside the workspace (a packaged crate) this crate alone.
pub fn covered(manifest: &Path) -> Covered {
    let workspace = manifest.parent().and_then(Path::parent);
    match workspace {
        Some(ws) if ws.join("crates/bait/Cargo.toml").is_file() => Covered {
            crates: vec![
                ("bait", ws.join("crates/bait"), &[]),
                ("bait-lab", manifest.to_path_buf(), RECORD_READERS),
            ],
            workspace: Some(ws.to_path_buf()),
        },
        _ => Covered {
            crates: vec![("bait-lab", manifest.to_path_buf(), RECORD_READERS)],
            workspace: None,
        },
    }
}

/// The files the fingerprint reads, for `cargo:rerun-if-changed`.
pub fn inputs(covered: &Covered) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for (_, dir, _) in &covered.crates {
        out.push(dir.join("src"));
        out.push(dir.join("Cargo.toml"));
    }
    if let Some(ws) = &covered.workspace {
        out.push(ws.join("Cargo.toml"));
        out.push(ws.join("Cargo.lock"));
    }
    out
}

/// The fingerprint of what `covered` names.
pub fn fingerprint(covered: &Covered) -> std::io::Result<u64> {
    let mut h = Fnv::new();
    let mut all_names = BTreeSet::new();
    let mut builds_with = Vec::new();
    for (name, dir, skip) in &covered.crates {
        h.item(name.as_bytes());
        let src = dir.join("src");
        let sources = rust_sources(&src)
            .into_iter()
            .map(|file| std::fs::read_to_string(&file).map(|text| (file, text)))
            .collect::<std::io::Result<Vec<_>>>()?;
        let tests = test_module_files(&sources);
        let left_out = |f: &Path| {
            tests.iter().any(|t| f == t || f.starts_with(t))
                || skip.iter().any(|s| f.starts_with(src.join(s)))
        };
        for (file, text) in sources.iter().filter(|(f, _)| !left_out(f)) {
            let relative = file.strip_prefix(&src).unwrap_or(file);
            h.item(relative.to_string_lossy().replace('\\', "/").as_bytes());
            h.item(code_of(text).as_bytes());
        }
        let manifest = std::fs::read_to_string(dir.join("Cargo.toml"))?;
        let (names, lines) = manifest_dependencies(&manifest);
        for line in &lines {
            h.item(line.as_bytes());
        }
        all_names.extend(names.iter().cloned());
        builds_with.push((*name, names));
    }
    if let Some(ws) = &covered.workspace {
        let manifest = std::fs::read_to_string(ws.join("Cargo.toml"))?;
        for line in workspace_lines(&manifest, &all_names) {
            h.item(line.as_bytes());
        }
        let lock = std::fs::read_to_string(ws.join("Cargo.lock"))?;
        let roots: Vec<(&str, &BTreeSet<String>)> = builds_with.iter().map(|(n, s)| (*n, s)).collect();
        for entry in locked_closure(&lock, &roots) {
            h.item(entry.as_bytes());
        }
    }
    Ok(h.finish())
}

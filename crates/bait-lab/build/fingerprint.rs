//! The model build's fingerprint, shared by `build.rs` (which compiles it in as
//! `BAIT_MODEL_BUILD`) and the test that checks it (`tests/model_build.rs`).
//!
//! It hashes what decides the records of a trial: the code of the `bait` crate and of this
//! crate, and the locked versions of the packages they are built from. "Code" is each Rust
//! source (`*.rs` under `src/`, hidden files such as editors' swap and lock files left out)
//! with its full-line comments, its blank lines and a unit-test module at its end
//! (`#[cfg(test)] mod … { … }` closing at the end of the file) left out, and `\r\n` read as
//! `\n`; a module declared `#[cfg(test)] mod name;` (its file and its folder) is left out
//! whole. A change of comments, docs or unit tests does not change the build, a change of
//! code does. "Locked versions" are the `Cargo.lock` entries (name, version, checksum) of the two
//! crates' dependency closure, so an update of a package only the ROS bridge, the study
//! server or the command line uses does not change it either.
//!
//! The hash is FNV-1a (64 bits) over each file's path relative to its crate and its code, in
//! the order of their paths, then the locked entries: a change detector, not a signature.
//! Reading a file line by line, it cannot tell a comment line from a line of a multi-line
//! string literal that begins with `//`; no source of the two crates has one.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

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

/// The code of a Rust source, as the fingerprint reads it (module doc).
pub fn code_of(source: &str) -> String {
    let lines: Vec<&str> = source
        .lines()
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .collect();
    let end = trailing_test_module(&lines).unwrap_or(lines.len());
    let mut code = String::new();
    for line in &lines[..end] {
        let t = line.trim();
        if t.is_empty() || t.starts_with("//") {
            continue;
        }
        code.push_str(line.trim_end());
        code.push('\n');
    }
    code
}

/// The index of the `#[cfg(test)]` line of a unit-test module that closes at the end of the
/// file: `#[cfg(test)]`, then `mod NAME {`, then lines whose braces close it at the last
/// `}` of the file. None for any other layout (the whole file is then code).
fn trailing_test_module(lines: &[&str]) -> Option<usize> {
    let start = lines.iter().rposition(|l| l.trim() == "#[cfg(test)]")?;
    let header = lines.get(start + 1)?.trim();
    let name = header.strip_prefix("mod ")?.strip_suffix('{')?.trim();
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return None;
    }
    let mut depth = 1i64;
    let mut closed_at = None;
    for (i, line) in lines.iter().enumerate().skip(start + 2) {
        let t = line.trim();
        if t.starts_with("//") {
            continue;
        }
        for c in t.chars() {
            if closed_at.is_some() {
                return None;
            }
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        closed_at = Some(i);
                    }
                }
                _ => {}
            }
        }
        if closed_at.is_some() && closed_at != Some(i) && !t.is_empty() {
            return None;
        }
    }
    closed_at.map(|_| start)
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

/// The `Cargo.lock` entries (`name version checksum`, sorted) of the packages `roots` are
/// built from, themselves included: the closure of their `dependencies` (a dependency named
/// `name` or `name version`, with or without its source).
pub fn locked_closure(lock: &str, roots: &[&str]) -> Vec<String> {
    let mut packages: Vec<(String, String, String, Vec<String>)> = Vec::new();
    let mut in_deps = false;
    for line in lock.lines() {
        let line = line.trim();
        if line == "[[package]]" {
            packages.push(Default::default());
            in_deps = false;
            continue;
        }
        let Some(p) = packages.last_mut() else {
            continue;
        };
        let quoted = |v: &str| v.trim().trim_matches('"').to_string();
        if in_deps {
            if line == "]" {
                in_deps = false;
            } else {
                p.3.push(quoted(line.trim_end_matches(',')));
            }
        } else if let Some(v) = line.strip_prefix("name = ") {
            p.0 = quoted(v);
        } else if let Some(v) = line.strip_prefix("version = ") {
            p.1 = quoted(v);
        } else if let Some(v) = line.strip_prefix("checksum = ") {
            p.2 = quoted(v);
        } else if line == "dependencies = [" {
            in_deps = true;
        }
    }
    let mut by_name: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, p) in packages.iter().enumerate() {
        by_name.entry(p.0.as_str()).or_default().push(i);
    }
    // A dependency names its package alone, or with its version when several are locked.
    let resolve = |dep: &str| -> Vec<usize> {
        let mut parts = dep.split_whitespace();
        let name = parts.next().unwrap_or("");
        let version = parts.next();
        let all = by_name.get(name).cloned().unwrap_or_default();
        match version {
            Some(v) => all.into_iter().filter(|&i| packages[i].1 == v).collect(),
            None => all,
        }
    };
    let mut seen = BTreeSet::new();
    let mut todo: Vec<usize> = roots.iter().flat_map(|r| resolve(r)).collect();
    while let Some(i) = todo.pop() {
        if seen.insert(i) {
            todo.extend(packages[i].3.iter().flat_map(|d| resolve(d)));
        }
    }
    let mut out: Vec<String> = seen
        .into_iter()
        .map(|i| format!("{} {} {}", packages[i].0, packages[i].1, packages[i].2))
        .collect();
    out.sort();
    out
}

/// The files of the modules that `sources` declare as unit tests (`#[cfg(test)]` on the
/// line before `mod name;`): `name.rs` or `name/mod.rs` beside the declaring module's own
/// files, and everything under `name/`.
pub fn test_module_files(sources: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for file in sources {
        let Ok(text) = std::fs::read_to_string(file) else {
            continue;
        };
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
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        for pair in lines.windows(2) {
            let Some(name) = pair[1].strip_prefix("mod ").and_then(|r| r.strip_suffix(';')) else {
                continue;
            };
            if pair[0] != "#[cfg(test)]" || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                continue;
            }
            out.push(dir.join(format!("{name}.rs")));
            out.push(dir.join(name));
        }
    }
    out
}

/// The fingerprint of the crates `(name, folder)` (each one's `src/`), and of their locked
/// dependency closure when `lock` (the text of `Cargo.lock`) is given.
pub fn fingerprint(crates: &[(&str, PathBuf)], lock: Option<&str>) -> std::io::Result<u64> {
    let mut h = Fnv::new();
    for (name, dir) in crates {
        h.item(name.as_bytes());
        let src = dir.join("src");
        let sources = rust_sources(&src);
        let tests = test_module_files(&sources);
        let is_test = |f: &Path| tests.iter().any(|t| f == t || f.starts_with(t));
        for file in sources.iter().filter(|f| !is_test(f)) {
            let relative = file.strip_prefix(&src).unwrap_or(file);
            let text = std::fs::read_to_string(file)?;
            h.item(relative.to_string_lossy().replace('\\', "/").as_bytes());
            h.item(code_of(&text).as_bytes());
        }
    }
    if let Some(lock) = lock {
        let names: Vec<&str> = crates.iter().map(|(n, _)| *n).collect();
        for entry in locked_closure(lock, &names) {
            h.item(entry.as_bytes());
        }
    }
    Ok(h.finish())
}

/// The crates the fingerprint covers, seen from this crate's folder `manifest`: `bait` and
/// `bait-lab` in the workspace, with the workspace's `Cargo.lock`; outside the workspace (a
/// packaged crate) this crate alone, without a lock.
pub fn covered(manifest: &Path) -> (Vec<(&'static str, PathBuf)>, Option<PathBuf>) {
    let workspace = manifest.parent().and_then(Path::parent);
    match workspace {
        Some(ws) if ws.join("crates/bait/Cargo.toml").is_file() => (
            vec![
                ("bait", ws.join("crates/bait")),
                ("bait-lab", manifest.to_path_buf()),
            ],
            Some(ws.join("Cargo.lock")).filter(|l| l.is_file()),
        ),
        _ => (vec![("bait-lab", manifest.to_path_buf())], None),
    }
}

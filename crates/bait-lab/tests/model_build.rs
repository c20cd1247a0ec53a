//! The model build's fingerprint (`build/fingerprint.rs`): the build compiled in is the
//! fingerprint of the sources as they are; a change of code, of a literal or of a model
//! dependency changes it; comments, blank lines, line endings, unit tests, hidden files, the
//! modules that only read records and packages outside the model's build do not.

#[path = "../build/fingerprint.rs"]
mod fingerprint;

use bait_lab::experiment::MODEL_BUILD;
use fingerprint::{
    code_of, covered, fingerprint, locked_closure, manifest_dependencies, rust_sources, test_module_files,
    workspace_lines, Covered,
};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

#[test]
fn the_build_compiled_in_is_the_fingerprint_of_the_sources() {
    let covered = covered(Path::new(env!("CARGO_MANIFEST_DIR")));
    let names: Vec<&str> = covered.crates.iter().map(|(n, _, _)| *n).collect();
    assert_eq!(names, ["bait", "bait-lab"]);
    assert!(covered.workspace.is_some());
    assert_eq!(format!("{:016x}", fingerprint(&covered).unwrap()), MODEL_BUILD);
    // The build script reruns on a change to any of what it read, and all of it exists.
    let inputs = fingerprint::inputs(&covered);
    for end in [
        "bait/src",
        "bait-lab/src",
        "bait/Cargo.toml",
        "bait-lab/Cargo.toml",
        "Cargo.lock",
    ] {
        assert!(inputs.iter().any(|p| p.ends_with(end)), "{end}: {inputs:?}");
    }
    assert!(inputs.iter().all(|p| p.exists()), "{inputs:?}");
}

const SOURCE: &str = "\
//! A module.
use std::f64::consts::PI;

/// Twice π.
pub fn two_pi() -> f64 {
    // the constant
    2.0 * PI /* a block
    comment */
}

pub const BRACE: char = '{';
pub const OPEN: &str = \"{ // not a comment\";
pub const RAW: &str = r#\"}\"#;

#[cfg(test)]
mod tests {
    const JSON: &str = \"{\\\"trial\\\":\";
    const CLOSE: char = '}';
    const QUOTE: &str = \"\\\"{\";
    const BACKSLASH: &str = r\"\\\";
    #[test]
    fn it() {
        assert_eq!(super::two_pi(), 2.0 * std::f64::consts::PI);
    }
}
";

#[test]
fn comments_blank_lines_line_endings_and_a_trailing_test_module_are_not_code() {
    let code = code_of(SOURCE);
    assert_eq!(
        code,
        "use std::f64::consts::PI;\npub fn two_pi() -> f64 {\n    2.0 * PI\n}\n\
         pub const BRACE: char = '{';\npub const OPEN: &str = \"{ // not a comment\";\n\
         pub const RAW: &str = r#\"}\"#;\n"
    );
    let edited = SOURCE
        .replace("/// Twice π.", "/// Two times π, the full turn.\n\n")
        .replace("// the constant", "// τ")
        .replace("a block", "a longer block")
        .replace("2.0 * std::f64::consts::PI", "std::f64::consts::TAU")
        .replace(
            "pub fn two_pi() -> f64 {",
            "pub fn two_pi() -> f64 {   // trailing",
        )
        .replace('\n', "\r\n");
    assert_eq!(code_of(&edited), code);
    // A change of code is one, and so is a change inside a literal.
    for (from, to) in [
        ("2.0 * PI", "3.0 * PI"),
        ("use std", "pub use std"),
        ("not a comment", "not a comment!"),
        ("r#\"}\"#", "r#\"} \"#"),
        ("'{'", "'}'"),
    ] {
        assert_ne!(code_of(&SOURCE.replace(from, to)), code, "{from} → {to}");
    }
}

#[test]
fn a_test_module_is_left_out_only_where_it_provably_ends_the_file() {
    // Code after the module stays code, even behind a comment that closes a brace.
    let followed = format!("{SOURCE}pub fn gain() -> f64 {{ 2.0 }} // }}\n");
    assert!(code_of(&followed).contains("mod tests {"));
    assert!(code_of(&followed).ends_with("pub fn gain() -> f64 { 2.0 }\n"));
    // A module whose braces do not close at the end, or one declared elsewhere, stays code.
    let unclosed = SOURCE.replacen("fn it() {", "fn it() { {", 1);
    assert!(code_of(&unclosed).contains("fn it() { {"));
    let external = SOURCE.replace("mod tests {", "mod tests;\nmod other {");
    assert!(code_of(&external).contains("mod tests;"));
    // Something after the closing brace on its line keeps the module.
    let trailing = SOURCE.trim_end().to_string() + " fn after() {}\n";
    assert!(code_of(&trailing).contains("mod tests {"));
    // A module inside another, closing the file with it, is not at the top: it stays.
    let nested = format!("mod outer {{\n{SOURCE}}}\n");
    assert!(code_of(&nested).contains("mod tests {"));
}

/// Writes `files` (path under `root`, text) and returns the paths.
fn write_all(root: &Path, files: &[(&str, &str)]) -> Vec<PathBuf> {
    files
        .iter()
        .map(|(p, text)| {
            let path = root.join(p);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, text).unwrap();
            path
        })
        .collect()
}

#[test]
fn only_a_top_level_test_module_declared_alone_is_left_out_by_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    let decl = |body: &str| write_all(src, &[("lib.rs", body)]);
    let left_out = |files: Vec<PathBuf>| -> Vec<String> {
        let sources: Vec<(PathBuf, String)> = files
            .into_iter()
            .map(|f| {
                let text = std::fs::read_to_string(&f).unwrap();
                (f, text)
            })
            .collect();
        test_module_files(&sources)
            .iter()
            .map(|p| p.strip_prefix(src).unwrap().to_string_lossy().into_owned())
            .collect()
    };
    assert_eq!(
        left_out(decl("pub mod a;\n#[cfg(test)]\nmod checks;\n")),
        ["checks.rs", "checks"]
    );
    // Beside a file other than lib.rs / mod.rs, the children are in the folder of its name.
    let files = write_all(src, &[("filter.rs", "#[cfg(test)]\nmod tests;\n")]);
    assert_eq!(left_out(files), ["filter/tests.rs", "filter/tests"]);
    // Each of these is left as code.
    for body in [
        // nested: its file is not where a top-level one's would be
        "mod inner {\n    #[cfg(test)]\n    mod stats;\n}\n",
        // another attribute may move it (#[path])
        "#[path = \"clock_mock.rs\"]\n#[cfg(test)]\nmod clock;\n",
        // the same name under another condition is code
        "#[cfg(not(test))]\nmod clock;\n#[cfg(test)]\nmod clock;\n",
        // an inline module is the trailing-module rule's business
        "#[cfg(test)]\nmod tests {}\n",
        // the attribute in a string is no attribute
        "const S: &str = \"#[cfg(test)]\";\nmod real;\n",
    ] {
        assert_eq!(left_out(decl(body)), Vec::<String>::new(), "{body}");
    }
}

#[test]
fn only_visible_rust_files_are_sources_and_a_broken_link_is_none() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    let text = "pub fn f() {}\n";
    let names = [
        "lib.rs",
        "sub/mod.rs",
        "notes.md",
        "lib.rs~",
        ".lib.rs.swp",
        ".hidden.rs",
    ];
    write_all(src, &names.map(|n| (n, text)));
    #[cfg(unix)]
    {
        // An editor's lock file (a link to nowhere) and a link back up (a loop).
        std::os::unix::fs::symlink("user@host.1:1", src.join("sub/dangling.rs")).unwrap();
        std::os::unix::fs::symlink(src, src.join("sub/up")).unwrap();
        std::os::unix::fs::symlink(src.join("lib.rs"), src.join("linked.rs")).unwrap();
    }
    let found: Vec<String> = rust_sources(src)
        .iter()
        .map(|p| p.strip_prefix(src).unwrap().to_string_lossy().into_owned())
        .collect();
    #[cfg(unix)]
    assert_eq!(found, ["lib.rs", "linked.rs", "sub/mod.rs"]);
    #[cfg(not(unix))]
    assert_eq!(found, ["lib.rs", "sub/mod.rs"]);
}

const MANIFEST: &str = "\
[package]
name = \"k\"
description = \"any words\"

[dependencies]
rand.workspace = true
serde = \"1\"
fast = { package = \"fast-impl\", version = \"1\" } # renamed

[target.'cfg(target_os = \"linux\")'.dependencies]
rustix = { version = \"1\", features = [\"fs\"] }

[build-dependencies]
cc = \"1\"

[dev-dependencies]
proptest = \"1\"
";

#[test]
fn a_manifest_builds_with_its_dependencies_not_its_dev_dependencies() {
    let (names, lines) = manifest_dependencies(MANIFEST);
    let want: BTreeSet<String> = ["cc", "fast", "fast-impl", "rand", "rustix", "serde"]
        .map(String::from)
        .into();
    assert_eq!(names, want);
    assert_eq!(lines.len(), 5, "{lines:?}");
    assert!(!lines
        .iter()
        .any(|l| l.contains("proptest") || l.contains("description")));
    // The workspace's entries of those names, and its patches, and nothing else.
    let workspace = "\
[workspace]
members = [\"crates/k\"]

[workspace.dependencies]
rand = { version = \"0.9\", features = [\"small_rng\"] }
tokio = \"1\"

[patch.crates-io]
rand = { git = \"https://example.org/rand\" }

[profile.release]
debug = true
";
    let lines = workspace_lines(workspace, &names);
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(lines[0].starts_with("[workspace.dependencies] rand"));
    assert!(lines[1].starts_with("[patch.crates-io] rand"));
}

const LOCK: &str = "\
version = 4

[[package]]
name = \"k\"
version = \"0.1.0\"
dependencies = [
 \"proptest\",
 \"rand 0.9.0\",
 \"serde\",
]

[[package]]
name = \"proptest\"
version = \"1.0.0\"
checksum = \"p\"

[[package]]
name = \"rand\"
version = \"0.8.5\"
source = \"registry+https://github.com/rust-lang/crates.io-index\"
checksum = \"old\"

[[package]]
name = \"rand\"
version = \"0.9.0\"
source = \"registry+https://github.com/rust-lang/crates.io-index\"
checksum = \"new\"
dependencies = [
 \"rand_core 0.9.3 (git+https://example.org/rand_core?rev=aaaa#aaaa)\",
]

[[package]]
name = \"rand_core\"
version = \"0.9.3\"
source = \"git+https://example.org/rand_core?rev=aaaa#aaaa\"

[[package]]
name = \"rand_core\"
version = \"0.9.3\"
source = \"registry+https://github.com/rust-lang/crates.io-index\"
checksum = \"unused\"

[[package]]
name = \"serde\"
version = \"1.0.0\"
checksum = \"s\"

[[patch.unused]]
name = \"tokio\"
version = \"1.0.0\"
";

/// A crate `k` in `root` with `SOURCE` as its `lib.rs`, the manifest and the lock above.
fn crate_k(root: &Path) -> Covered {
    write_all(
        root,
        &[
            ("k/src/lib.rs", SOURCE),
            ("k/Cargo.toml", MANIFEST),
            (
                "Cargo.toml",
                "[workspace]\n\n[workspace.dependencies]\nrand = \"0.9\"\ntokio = \"1\"\n",
            ),
            ("Cargo.lock", LOCK),
        ],
    );
    Covered {
        crates: vec![("k", root.join("k"), &["readers"][..])],
        workspace: Some(root.to_path_buf()),
    }
}

#[test]
fn the_lock_s_closure_follows_build_dependencies_with_their_sources() {
    let names: BTreeSet<String> = ["rand", "serde"].map(String::from).into();
    assert_eq!(
        locked_closure(LOCK, &[("k", &names)]),
        [
            "k 0.1.0  ",
            "rand 0.9.0 registry+https://github.com/rust-lang/crates.io-index new",
            "rand_core 0.9.3 git+https://example.org/rand_core?rev=aaaa#aaaa ",
            "serde 1.0.0  s",
        ]
    );
}

#[test]
fn a_crate_s_fingerprint_follows_its_code_and_its_build_only() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let covered = crate_k(root);
    let of = || fingerprint(&covered).unwrap();
    let base = of();
    let edit = |path: &str, from: &str, to: &str| {
        let path = root.join(path);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(from), "{from}");
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    };
    let same = |path: &str, from: &str, to: &str| {
        edit(path, from, to);
        assert_eq!(of(), base, "{path}: {from} → {to}");
        edit(path, to, from);
    };
    let other = |path: &str, from: &str, to: &str| {
        edit(path, from, to);
        assert_ne!(of(), base, "{path}: {from} → {to}");
        edit(path, to, from);
        assert_eq!(of(), base);
    };
    // Not the build: comments, tests, dev-dependencies, packages outside the closure, the
    // manifest's other sections, the modules that only read records.
    same("k/src/lib.rs", "// the constant", "// π twice");
    same(
        "k/src/lib.rs",
        "assert_eq!(super",
        "assert!(true); assert_eq!(super",
    );
    same("Cargo.lock", "checksum = \"p\"", "checksum = \"p2\"");
    same("Cargo.lock", "checksum = \"old\"", "checksum = \"older\"");
    same(
        "Cargo.lock",
        "name = \"tokio\"\nversion = \"1.0.0\"",
        "name = \"tokio\"\nversion = \"1.1.0\"",
    );
    same("k/Cargo.toml", "proptest = \"1\"", "proptest = \"2\"");
    same("k/Cargo.toml", "any words", "other words");
    same("Cargo.toml", "tokio = \"1\"", "tokio = \"2\"");
    same("Cargo.lock", "checksum = \"unused\"", "checksum = \"unused2\"");
    write_all(root, &[("k/src/readers/plot.rs", "pub fn plot() {}\n")]);
    assert_eq!(of(), base, "a record reader");
    std::fs::remove_dir_all(root.join("k/src/readers")).unwrap();
    // The build: code, a literal, a dependency, its source, its features.
    other("k/src/lib.rs", "2.0 * PI", "2.5 * PI");
    other("k/src/lib.rs", "not a comment", "not a comment!");
    other("Cargo.lock", "checksum = \"new\"", "checksum = \"newer\"");
    other("Cargo.lock", "rev=aaaa#aaaa", "rev=bbbb#bbbb");
    other("Cargo.lock", "checksum = \"s\"", "checksum = \"s2\"");
    other(
        "k/Cargo.toml",
        "features = [\"fs\"]",
        "features = [\"fs\", \"process\"]",
    );
    other("k/Cargo.toml", "version = \"1\" } # renamed", "version = \"2\" }");
    other("Cargo.toml", "rand = \"0.9\"", "rand = \"0.9.1\"");
    // A new file of code is one too; a renamed file is another path.
    write_all(root, &[("k/src/extra.rs", "pub fn g() {}\n")]);
    assert_ne!(of(), base);
    std::fs::remove_file(root.join("k/src/extra.rs")).unwrap();
    assert_eq!(of(), base);
    // A unit-test module in a file of its own is no code.
    edit(
        "k/src/lib.rs",
        "pub const BRACE",
        "#[cfg(test)]\nmod checks;\npub const BRACE",
    );
    let declared = of();
    write_all(root, &[("k/src/checks.rs", "#[test]\nfn a() {}\n")]);
    assert_eq!(of(), declared);
    std::fs::rename(root.join("k/src/lib.rs"), root.join("k/src/main.rs")).unwrap();
    assert_ne!(of(), declared);
}

//! The model build's fingerprint (`build/fingerprint.rs`): the build compiled in is the
//! fingerprint of the sources as they are, a change of code changes it, and comments, blank
//! lines, line endings, a trailing unit-test module, hidden files, other files and packages
//! outside the model's dependencies do not.

#[path = "../build/fingerprint.rs"]
mod fingerprint;

use bait_lab::experiment::MODEL_BUILD;
use fingerprint::{code_of, covered, fingerprint, locked_closure, rust_sources};
use std::path::Path;

#[test]
fn the_build_compiled_in_is_the_fingerprint_of_the_sources() {
    let (crates, lock) = covered(Path::new(env!("CARGO_MANIFEST_DIR")));
    assert_eq!(
        crates.iter().map(|(n, _)| *n).collect::<Vec<_>>(),
        ["bait", "bait-lab"]
    );
    let lock = std::fs::read_to_string(lock.expect("the workspace's Cargo.lock")).unwrap();
    let hash = fingerprint(&crates, Some(&lock)).unwrap();
    assert_eq!(format!("{hash:016x}"), MODEL_BUILD);
}

const SOURCE: &str = "\
//! A module.
use std::f64::consts::PI;

/// Twice π.
pub fn two_pi() -> f64 {
    // the constant
    2.0 * PI
}

#[cfg(test)]
mod tests {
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
        "use std::f64::consts::PI;\npub fn two_pi() -> f64 {\n    2.0 * PI\n}\n"
    );
    let edited = SOURCE
        .replace("/// Twice π.", "/// Two times π, the full turn.\n\n")
        .replace("// the constant", "// τ")
        .replace("2.0 * std::f64::consts::PI", "std::f64::consts::TAU")
        .replace('\n', "\r\n");
    assert_eq!(code_of(&edited), code);
    // A change of code is one.
    assert_ne!(code_of(&SOURCE.replace("2.0 * PI", "3.0 * PI")), code);
    assert_ne!(code_of(&SOURCE.replace("use std", "pub use std")), code);
}

#[test]
fn a_test_module_is_left_out_only_where_it_provably_ends_the_file() {
    // Code after the module, or a module whose braces do not close at the end, stays code:
    // a change there changes the build.
    let followed = format!("{SOURCE}pub fn after() {{}}\n");
    assert!(code_of(&followed).contains("mod tests {"));
    assert!(code_of(&followed).ends_with("pub fn after() {}\n"));
    let unclosed = SOURCE.replacen("fn it() {", "fn it() {{", 1);
    assert!(code_of(&unclosed).contains("fn it() {{"));
    let external = SOURCE.replace("mod tests {", "mod tests;\nmod other {");
    assert!(code_of(&external).contains("mod tests;"));
    // A line after the closing brace, even on the same line, keeps the module.
    let trailing = SOURCE.trim_end().to_string() + " fn after() {}\n";
    assert!(code_of(&trailing).contains("mod tests {"));
}

#[test]
fn only_visible_rust_files_are_sources_and_a_broken_link_is_none() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    std::fs::create_dir_all(src.join("sub")).unwrap();
    for f in [
        "lib.rs",
        "sub/mod.rs",
        "notes.md",
        "lib.rs~",
        ".lib.rs.swp",
        ".hidden.rs",
    ] {
        std::fs::write(src.join(f), "pub fn f() {}\n").unwrap();
    }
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

#[test]
fn a_crate_s_fingerprint_follows_its_code_and_its_locked_dependencies_only() {
    let dir = tempfile::tempdir().unwrap();
    let krate = dir.path().join("k");
    std::fs::create_dir_all(krate.join("src")).unwrap();
    std::fs::write(krate.join("src/lib.rs"), SOURCE).unwrap();
    let lock = "\
[[package]]
name = \"k\"
version = \"0.1.0\"
dependencies = [
 \"rand 0.9.0\",
 \"serde\",
]

[[package]]
name = \"rand\"
version = \"0.8.5\"
checksum = \"old\"

[[package]]
name = \"rand\"
version = \"0.9.0\"
checksum = \"new\"
dependencies = [
 \"rand_core\",
]

[[package]]
name = \"rand_core\"
version = \"0.9.3\"
checksum = \"core\"

[[package]]
name = \"serde\"
version = \"1.0.0\"
checksum = \"s\"

[[package]]
name = \"tokio\"
version = \"1.0.0\"
checksum = \"t\"
";
    assert_eq!(
        locked_closure(lock, &["k"]),
        [
            "k 0.1.0 ",
            "rand 0.9.0 new",
            "rand_core 0.9.3 core",
            "serde 1.0.0 s"
        ]
    );
    let crates = [("k", krate.clone())];
    let of = |lock: &str| fingerprint(&crates, Some(lock)).unwrap();
    let base = of(lock);
    // A package outside the closure, or a second version nothing here uses, is no change.
    assert_eq!(of(&lock.replace("\"t\"", "\"t2\"")), base);
    assert_eq!(of(&lock.replace("\"old\"", "\"older\"")), base);
    // A package inside it is.
    assert_ne!(of(&lock.replace("\"core\"", "\"core2\"")), base);
    // So is a change of code, and not one of comments or tests.
    std::fs::write(
        krate.join("src/lib.rs"),
        SOURCE.replace("// the constant", "// π twice"),
    )
    .unwrap();
    assert_eq!(of(lock), base);
    std::fs::write(krate.join("src/lib.rs"), SOURCE.replace("2.0 * PI", "2.5 * PI")).unwrap();
    assert_ne!(of(lock), base);
    // A unit-test module in a file (and folder) of its own is no code either.
    let declared = SOURCE.replace(
        "#[cfg(test)]\nmod tests {",
        "#[cfg(test)]\nmod checks;\n\n#[cfg(test)]\nmod tests {",
    );
    std::fs::write(krate.join("src/lib.rs"), &declared).unwrap();
    let with_decl = of(lock);
    std::fs::write(krate.join("src/checks.rs"), "#[test]\nfn a() {}\n").unwrap();
    std::fs::create_dir_all(krate.join("src/checks")).unwrap();
    std::fs::write(krate.join("src/checks/more.rs"), "#[test]\nfn b() {}\n").unwrap();
    assert_eq!(of(lock), with_decl);
    std::fs::write(krate.join("src/checks.rs"), "#[test]\nfn a() { assert!(true) }\n").unwrap();
    assert_eq!(of(lock), with_decl);
    // Declared without the attribute, it is code.
    std::fs::write(
        krate.join("src/lib.rs"),
        declared.replace("#[cfg(test)]\nmod checks;", "mod checks;"),
    )
    .unwrap();
    let as_code = of(lock);
    std::fs::write(krate.join("src/checks.rs"), "#[test]\nfn a() {}\n").unwrap();
    assert_ne!(of(lock), as_code);
    std::fs::remove_file(krate.join("src/checks.rs")).unwrap();
    std::fs::remove_dir_all(krate.join("src/checks")).unwrap();
    // A new file of code is one too; a renamed file is another path.
    std::fs::write(krate.join("src/lib.rs"), SOURCE).unwrap();
    std::fs::write(krate.join("src/extra.rs"), "pub fn g() {}\n").unwrap();
    assert_ne!(of(lock), base);
    std::fs::remove_file(krate.join("src/extra.rs")).unwrap();
    assert_eq!(of(lock), base);
    std::fs::rename(krate.join("src/lib.rs"), krate.join("src/main.rs")).unwrap();
    assert_ne!(of(lock), base);
}

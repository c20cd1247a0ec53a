//! The model build's fingerprint: a hash of every source that decides what a trial records
//! (the `bait` crate's and this crate's sources and manifests, and the workspace's
//! `Cargo.lock`, which pins the random number generators' versions), compiled in as
//! `BAIT_MODEL_BUILD`. A run writes it into its folder's `config.toml`, so that a killed run
//! resumes only with trial shards of the same build: shards of a build whose model has since
//! changed would otherwise be mixed, unnoticed, into the new build's records.
//!
//! The hash is FNV-1a (64 bits) over each file's path, relative to the workspace, and its
//! bytes, the files in the order of their paths: a change detector, not a signature. Outside
//! the workspace (a packaged crate) it covers this crate's files alone.

use std::path::{Path, PathBuf};

/// FNV-1a's 64-bit offset basis and prime.
const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

fn fnv1a(mut hash: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        hash ^= u64::from(b);
        hash = hash.wrapping_mul(FNV_PRIME);
    }
    hash
}

/// Every file under `dir`, recursively (nothing when `dir` is missing).
fn files_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            files_under(&path, out);
        } else {
            out.push(path);
        }
    }
}

fn main() {
    let manifest =
        PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let workspace = manifest
        .parent()
        .and_then(Path::parent)
        .unwrap_or(&manifest)
        .to_path_buf();
    let core = workspace.join("crates/bait");
    let mut inputs = vec![manifest.join("src"), manifest.join("Cargo.toml")];
    if core.join("Cargo.toml").is_file() {
        inputs.extend([
            core.join("src"),
            core.join("Cargo.toml"),
            workspace.join("Cargo.lock"),
        ]);
    }
    let mut files = Vec::new();
    for input in &inputs {
        println!("cargo:rerun-if-changed={}", input.display());
        if input.is_dir() {
            files_under(input, &mut files);
        } else if input.is_file() {
            files.push(input.clone());
        }
    }
    let relative = |p: &Path| {
        p.strip_prefix(&workspace)
            .unwrap_or(p)
            .to_string_lossy()
            .into_owned()
    };
    files.sort_by_key(|p| relative(p));
    let mut hash = FNV_OFFSET;
    for file in &files {
        let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
        hash = fnv1a(hash, relative(file).as_bytes());
        hash = fnv1a(hash, &[0]);
        hash = fnv1a(hash, &(bytes.len() as u64).to_le_bytes());
        hash = fnv1a(hash, &bytes);
    }
    println!("cargo:rustc-env=BAIT_MODEL_BUILD={hash:016x}");
}

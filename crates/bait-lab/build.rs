//! Compiles the model build's fingerprint in as `BAIT_MODEL_BUILD` (`build/fingerprint.rs`
//! says what it covers). A run writes it into its folder's `config.toml`, so that a killed
//! run resumes only with trial shards of the same build: shards of a build whose model has
//! since changed would otherwise be mixed, unnoticed, into the new build's records.

#[path = "build/fingerprint.rs"]
mod fingerprint;

use std::path::PathBuf;

fn main() {
    let manifest =
        PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let covered = fingerprint::covered(&manifest);
    println!("cargo:rerun-if-changed=build/fingerprint.rs");
    for input in fingerprint::inputs(&covered) {
        println!("cargo:rerun-if-changed={}", input.display());
    }
    let hash =
        fingerprint::fingerprint(&covered).unwrap_or_else(|e| panic!("reading the model's sources: {e}"));
    println!("cargo:rustc-env=BAIT_MODEL_BUILD={hash:016x}");
}

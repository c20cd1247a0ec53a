//! What the `bait` binary's integration tests share: the binary, and how a refused input is
//! checked.

use std::process::{Command, Output};

/// The `bait` binary under test.
pub fn bait() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bait"))
}

/// The standard error of `o`, which must have exited with code 2, a bad input (else the test
/// fails, naming `context` and showing both streams).
pub fn input_error_stderr(o: &Output, context: &str) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{context}: {}{stderr}",
        String::from_utf8_lossy(&o.stdout)
    );
    stderr
}

//! A network namespace of our own, so DDS traffic (multicast discovery included) never reaches
//! the host's real interfaces.
//!
//! [`reexec_isolated`] runs the current executable again under `unshare --net` (as root) or
//! `unshare --map-root-user --net` (otherwise), with [`ENV`] set. Inside, [`prepare`] brings
//! up `lo` with MULTICAST and a route for 224.0.0.0/4 through it (iproute2's `ip`), and checks
//! that `lo` is the only interface of the namespace ([`only_loopback`], from
//! `/proc/self/net/dev`, which is per network namespace).

use std::ffi::OsString;
use std::io;
use std::process::{Command, ExitStatus};

/// Set (to `1`) in a process re-executed inside its own network namespace.
pub const ENV: &str = "BAIT_ROS_NETNS";

/// Whether this process was started by [`reexec_isolated`].
pub fn reexecuted() -> bool {
    std::env::var_os(ENV).is_some_and(|v| v == "1")
}

/// The interfaces of this process's network namespace.
pub fn interfaces() -> io::Result<Vec<String>> {
    let text = std::fs::read_to_string("/proc/self/net/dev")?;
    Ok(text
        .lines()
        .skip(2)
        .filter_map(|l| l.split(':').next())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect())
}

/// Whether `lo` is the only interface of this process's network namespace.
pub fn only_loopback() -> bool {
    interfaces().is_ok_and(|i| i == ["lo"])
}

fn effective_uid_is_root() -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| {
        s.lines()
            .find(|l| l.starts_with("Uid:"))
            .and_then(|l| l.split_whitespace().nth(2))
            .is_some_and(|euid| euid == "0")
    })
}

/// The `unshare` arguments that give a new network namespace to this user.
fn unshare_args() -> Vec<&'static str> {
    if effective_uid_is_root() {
        vec!["--net"]
    } else {
        vec!["--map-root-user", "--net"]
    }
}

/// Whether a new network namespace can be created here (runs `unshare … true`).
pub fn available() -> bool {
    Command::new("unshare")
        .args(unshare_args())
        .arg("true")
        .status()
        .is_ok_and(|s| s.success())
}

/// Runs the current executable with `args` in a new network namespace, [`ENV`] set, and
/// waits for it.
pub fn reexec_isolated(args: &[OsString]) -> io::Result<ExitStatus> {
    let exe = std::env::current_exe()?;
    Command::new("unshare")
        .args(unshare_args())
        .arg("--")
        .arg(exe)
        .args(args)
        .env(ENV, "1")
        .status()
}

fn ip(args: &[&str]) -> io::Result<()> {
    let out = Command::new("ip").args(args).output()?;
    if out.status.success() || String::from_utf8_lossy(&out.stderr).contains("File exists") {
        Ok(())
    } else {
        Err(io::Error::other(format!(
            "`ip {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        )))
    }
}

/// Inside the namespace: refuses to go on unless `lo` is the only interface, then brings it
/// up with MULTICAST and routes multicast through it.
pub fn prepare() -> io::Result<()> {
    let found = interfaces()?;
    if found != ["lo"] {
        return Err(io::Error::other(format!(
            "refusing to run DDS: this network namespace has interfaces {found:?}, not only lo"
        )));
    }
    ip(&["link", "set", "lo", "up", "multicast", "on"])?;
    ip(&["route", "add", "224.0.0.0/4", "dev", "lo"])?;
    Ok(())
}

/// Set (to `1`) to let the tests that need root pass without running when they cannot run
/// here: the DDS tests without a network namespace (a container without `unshare --net`),
/// the records tests without a mount of their own; without it they fail.
pub const SKIP_ENV: &str = "BAIT_ROS_SKIP_DDS_TESTS";

/// For tests: the test `name` cannot run here (`why`). It fails, unless [`SKIP_ENV`] is `1`:
/// then it prints a loud SKIP (the caller returns).
pub fn cannot_run_here(name: &str, why: &str) {
    assert!(
        std::env::var_os(SKIP_ENV).is_some_and(|v| v == "1"),
        "`{name}`: {why}; set {SKIP_ENV}=1 to skip the tests that need root"
    );
    eprintln!("\n*** SKIPPED `{name}` ({SKIP_ENV}=1): {why} ***\n");
}

/// For tests: when not yet isolated, re-runs the test `name` of the current test binary in a
/// new network namespace and asserts it passed, returning false (the caller returns); inside
/// the namespace, prepares `lo` and returns true (the caller runs the test body). When no
/// namespace can be created the test fails (DDS tests never run on the host's interfaces),
/// unless [`SKIP_ENV`] is `1`: then it prints a loud SKIP and returns false.
pub fn isolate_test(name: &str) -> bool {
    if reexecuted() {
        if let Err(e) = prepare() {
            panic!("cannot prepare the test's network namespace: {e}");
        }
        return true;
    }
    if !available() {
        cannot_run_here(
            name,
            "cannot create a network namespace here (`unshare --net` needs root or \
             unprivileged user namespaces); DDS tests never run on the host's interfaces",
        );
        return false;
    }
    // One namespace at a time: the tests time a control loop, so they do not share the CPU.
    static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _guard = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let exe = std::env::current_exe().expect("the test binary's path");
    let out = Command::new("unshare")
        .args(unshare_args())
        .arg("--")
        .arg(exe)
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
        .env(ENV, "1")
        .output()
        .expect("re-executing the test in a network namespace");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "`{name}` failed inside its network namespace"
    );
    assert!(
        stdout.contains("1 passed"),
        "`{name}` did not run inside its network namespace"
    );
    false
}

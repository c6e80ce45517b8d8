//! Test support: the skip ledger of the test suites (the library's, the app's and `tests/`).
//!
//! A test whose prerequisite is missing calls [`skip`]. Where the prerequisite is one CI is
//! meant to have ([`Prerequisite::CiProvides`]: `../shared`, the Python venv, Xvfb, a tmpfs
//! mount as root, AMX on a CPU that has it) and the `CI` variable is set, the test fails
//! instead, so a green CI cannot hide a test that did not run. Every skip is also appended to
//! the file named by `SIFT_SKIP_LOG`, which `scripts/test` counts at the end of the run.
//!
//! The one place in the library that prints or panics on purpose; nothing but tests calls it.
#![allow(clippy::print_stderr, clippy::panic)]

use std::io::Write as _;

/// Whether CI is meant to have what a test needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prerequisite {
    /// CI has it (`scripts/test` installs or provides it): missing under CI is a failure.
    CiProvides,
    /// It depends on the machine (a CPU feature, a program the user may have).
    Optional,
}

/// Whether this run is CI's (`CI` set to anything but empty, `0` or `false`).
pub fn under_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && v != "false")
}

/// Skips the calling test for `reason`, or fails it under CI when CI should have had the
/// prerequisite. Call it and return.
pub fn skip(reason: &str, prerequisite: Prerequisite) {
    if prerequisite == Prerequisite::CiProvides && under_ci() {
        panic!(
            "{reason}: CI is meant to provide this prerequisite, so the test fails instead of skipping"
        );
    }
    eprintln!("SKIP: {reason}");
    if let Some(path) = std::env::var_os("SIFT_SKIP_LOG")
        && let Ok(mut log) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
    {
        // One line per skip; a lost line only undercounts the report, so errors are ignored.
        let _ = writeln!(log, "{}", reason.replace('\n', " "));
    }
}

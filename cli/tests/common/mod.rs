//! Checks shared by the CLI contract tests (each test file keeps its own way of running `trocar`).

#![allow(dead_code)]

use serde_json::Value;
use std::process::Output;

/// A successful run's stdout, parsed as JSON.
pub fn parsed(out: &Output, args: &[&str]) -> Value {
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Exit code 2 with a single-line message containing `needle`.
pub fn refused_in_one_line(out: &Output, args: &[&str], needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {err}"
    );
    assert!(err.contains(needle), "{args:?}: '{err}' lacks '{needle}'");
}

//! Helpers shared by the end-to-end tests: run the built binary and read what it printed.

// Each test crate includes this module and uses only some of it.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::process::{Child, Command, Output, Stdio};

/// Runs `gascn-cli` with `args` and waits for it.
pub fn cli<S: AsRef<OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gascn-cli"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Bytes as text, invalid UTF-8 replaced.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Asserts that the command succeeded (showing its stderr if not) and returns its stdout.
pub fn ok_text(out: &Output) -> String {
    assert!(out.status.success(), "{}", text(&out.stderr));
    text(&out.stdout)
}

/// Asserts that the command succeeded and parses its stdout as JSON.
pub fn ok_json(out: &Output) -> serde_json::Value {
    serde_json::from_str(&ok_text(out)).expect("JSON output")
}

/// Starts `gascn-cli` with `args` without waiting (to kill or interrupt it); stdout and
/// stderr are piped when `piped`, else discarded.
pub fn spawn<S: AsRef<OsStr>>(args: &[S], piped: bool) -> Child {
    let io = || if piped { Stdio::piped() } else { Stdio::null() };
    Command::new(env!("CARGO_BIN_EXE_gascn-cli"))
        .args(args)
        .stdout(io())
        .stderr(io())
        .spawn()
        .expect("the binary starts")
}

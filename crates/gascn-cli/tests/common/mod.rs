//! Helpers shared by the end-to-end tests: run the built binary and read what it printed.

// Each test crate includes this module and uses only some of it.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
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

/// The environment variable of gascn-core's test hook: the point to hold the process at
/// (`write:NAME`, or `PHASE@STEP` in training; see `gascn_core`'s `test_hook` module).
pub const STALL_VAR: &str = "GASCN_TEST_STALL";
/// The file whose existence releases a held process.
pub const RELEASE_VAR: &str = "GASCN_TEST_RELEASE";

/// A bound on waiting for something that always happens: it turns a broken build into a
/// failure instead of a hang, and no correct run comes near it.
const GUARD: std::time::Duration = std::time::Duration::from_secs(600);

/// A `gascn-cli` process started with the test hook set, its stderr read line by line.
pub struct Held {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
    stdout: Option<std::thread::JoinHandle<String>>,
    /// The stderr lines read so far.
    pub stderr: Vec<String>,
}

impl Held {
    /// Starts `gascn-cli` with `args`, held at `point`, released when `release` exists (never
    /// when `None`), and returns once it is held there.
    pub fn start<S: AsRef<OsStr>>(args: &[S], point: &str, release: Option<&Path>) -> Held {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_gascn-cli"));
        cmd.args(args)
            .env(STALL_VAR, point)
            .env_remove(RELEASE_VAR)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if let Some(r) = release {
            cmd.env(RELEASE_VAR, r);
        }
        let mut child = cmd.spawn().expect("the binary starts");
        let err = child.stderr.take().expect("piped stderr");
        let mut out = child.stdout.take().expect("piped stdout");
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(std::io::Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        // Drained all along, so a full pipe never blocks the child.
        let stdout = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = out.read_to_string(&mut s);
            s
        });
        let mut held = Held {
            child,
            lines,
            stdout: Some(stdout),
            stderr: Vec::new(),
        };
        held.wait_for(&format!("gascn test hook: stalled at {point}"));
        held
    }

    /// Reads stderr until the line `expected`.
    ///
    /// # Panics
    /// When the process ends (or the guard passes) first, showing what it printed.
    pub fn wait_for(&mut self, expected: &str) {
        let deadline = std::time::Instant::now() + GUARD;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    let found = line == expected;
                    self.stderr.push(line);
                    if found {
                        return;
                    }
                }
                Err(e) => panic!(
                    "no {expected:?} on stderr ({e}); it printed:\n{}",
                    self.stderr.join("\n")
                ),
            }
        }
    }

    /// Sends SIGINT, as Ctrl-C does.
    pub fn interrupt(&self) {
        let sent = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(sent.success());
    }

    /// Kills the process (SIGKILL) and waits for it.
    pub fn kill(mut self) {
        self.child.kill().expect("kill");
        self.child.wait().expect("wait");
    }

    /// Waits for the process to end: its status, stdout and all of its stderr.
    pub fn finish(mut self) -> (std::process::ExitStatus, String, String) {
        let deadline = std::time::Instant::now() + GUARD;
        let status = loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                break status;
            }
            if std::time::Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("still running; it printed:\n{}", self.stderr.join("\n"));
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        };
        // The reader ends at EOF, now that the process is gone.
        self.stderr.extend(self.lines.iter());
        let stdout = self
            .stdout
            .take()
            .map(|h| h.join().expect("stdout reader"))
            .unwrap_or_default();
        (status, stdout, self.stderr.join("\n"))
    }
}

/// Every file under `dir`, recursively, sorted.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("list a folder") {
            let p = e.expect("a folder entry").path();
            if p.is_dir() {
                stack.push(p);
            } else {
                found.push(p);
            }
        }
    }
    found.sort();
    found
}

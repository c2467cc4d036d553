//! End-to-end tests of `gascn-cli model-info`.

mod common;
use common::{cli, ok_json};

#[test]
fn presets_report_their_parameter_counts() {
    let paper = ok_json(&cli(&["model-info", "--json"]));
    assert_eq!(paper["parameters"]["total"], 9_585_159);
    assert_eq!(paper["fine_points"], 16_384);
    assert_eq!(paper["config"]["encoder"], "gat");
    let modules = &paper["parameters"]["modules"];
    let sum = modules["encoder"].as_i64().unwrap() + modules["decoder"].as_i64().unwrap();
    assert_eq!(sum, 9_585_159);

    let pcn = ok_json(&cli(&["model-info", "--preset", "pcn", "--json"]));
    assert_eq!(pcn["parameters"]["total"], 6_861_059);
    assert!(pcn["parameters"]["parts"]["decoder.folding"].is_number());

    let ablation = ok_json(&cli(&[
        "model-info",
        "--preset",
        "tiny",
        "--decoder",
        "folding",
        "--encoder",
        "pointnet",
        "--json",
    ]));
    assert_eq!(ablation["config"]["decoder"], "folding");
    assert!(ablation["parameters"]["parts"]["encoder.gat"].is_null());

    let text = cli(&["model-info", "--preset", "bottle"]);
    assert!(text.status.success());
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("9216") && text.contains("9585159"), "{text}");
}

#[test]
fn bad_arguments_and_files_fail_cleanly() {
    assert_eq!(
        cli(&["model-info", "--preset", "huge"]).status.code(),
        Some(2)
    );
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.safetensors");
    std::fs::write(&bad, b"garbage").unwrap();
    let out = cli(&["model-info", "--checkpoint", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.safetensors"));
}

/// `gascn-cli … | head` must end quietly when `head` has read enough, not panic with a
/// backtrace about a broken pipe. The pipe's read end is closed before the process starts,
/// so its first line of output always meets a closed pipe (a reader that merely quits early
/// could lose the race to the output buffer and test nothing).
#[cfg(unix)]
#[test]
fn a_closed_output_pipe_ends_the_command_quietly() {
    use std::os::fd::{FromRawFd, OwnedFd};
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};

    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors `pipe` writes.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe(2)");
    // SAFETY: both descriptors were just created by `pipe` and are owned by nothing else.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    drop(read);
    let out = Command::new(env!("CARGO_BIN_EXE_gascn-cli"))
        .args(["model-info", "--preset", "paper"])
        .stdout(Stdio::from(write))
        .stderr(Stdio::piped())
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(
        out.status.signal(),
        Some(libc::SIGPIPE),
        "{:?}: {stderr}",
        out.status
    );
}

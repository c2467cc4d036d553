//! End-to-end tests of `gascn-cli plot`: PNGs from synthetic run folders, and its errors.

use std::fmt::Write as _;
use std::path::Path;

use std::ffi::OsStr;

mod common;
use common::{cli, text};

/// Writes a run folder with `epochs` × 20 steps of a decaying loss and one val evaluation per
/// epoch, plus the records a reader must skip (unknown kind, unknown key).
fn write_run(dir: &Path, scale: f64, epochs: u64, name: Option<&str>) {
    std::fs::create_dir_all(dir).expect("mkdir");
    let mut log = String::new();
    let mut step = 0u64;
    for epoch in 0..epochs {
        for _ in 0..20 {
            step += 1;
            let loss = scale * (0.5 * (-(step as f64) / 30.0).exp() + 0.004);
            writeln!(
                log,
                r#"{{"kind":"step","epoch":{epoch},"step":{step},"loss":{loss},"coarse":{c},"fine":{c},"alpha":0.1,"lr":0.0001,"samples_per_s":14.2,"elapsed_s":{step}.5,"grad_norm":1.0}}"#,
                c = loss / 2.0
            )
            .expect("format");
        }
        let cd = scale * (0.01 + 0.02 * (-(epoch as f64)).exp());
        writeln!(
            log,
            r#"{{"kind":"eval","epoch":{epoch},"step":{step},"split":"val","cd_l1":{cd},"cd_l2":0.0004,"f_score":{f},"elapsed_s":40.1}}"#,
            f = 0.8 - 0.4 * (-(epoch as f64)).exp() / scale
        )
        .expect("format");
        writeln!(
            log,
            r#"{{"kind":"checkpoint","epoch":{epoch},"path":"ckpt.safetensors"}}"#
        )
        .expect("format");
    }
    std::fs::write(dir.join("log.jsonl"), log).expect("write log");
    if let Some(name) = name {
        std::fs::write(
            dir.join("config.json"),
            format!(r#"{{"name":"{name}","lr":0.0001}}"#),
        )
        .expect("write config");
    }
}

/// Width and height from a PNG's IHDR chunk, after checking the signature.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("the PNG exists");
    assert!(
        bytes.len() > 33,
        "{} is too short for a PNG",
        path.display()
    );
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR", "first chunk is IHDR");
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    assert_eq!(be(8), 13, "IHDR length");
    // Bit depth 8, colour type 2 (RGB).
    assert_eq!((bytes[24], bytes[25]), (8, 2));
    (be(16), be(20))
}

#[test]
fn two_runs_give_both_charts() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (a, b, out) = (
        dir.path().join("gascn"),
        dir.path().join("pcn-variant"),
        dir.path().join("plots/fig6"),
    );
    write_run(&a, 1.0, 6, Some("GASCN"));
    write_run(&b, 1.5, 4, None);
    let o = cli(&[
        OsStr::new("plot"),
        a.as_os_str(),
        b.as_os_str(),
        OsStr::new("-o"),
        out.as_os_str(),
        OsStr::new("--smooth"),
        OsStr::new("5"),
    ]);
    assert!(o.status.success(), "stderr: {}", text(&o.stderr));
    let stdout = text(&o.stdout);
    for (name, size) in [
        ("train_loss.png", (1000, 600)),
        ("val_metrics.png", (1400, 560)),
    ] {
        let path = out.join(name);
        assert!(stdout.contains(&path.display().to_string()), "{stdout}");
        assert_eq!(png_size(&path), size, "{name}");
    }
    // No temporary files are left beside the PNGs.
    let names: Vec<_> = std::fs::read_dir(&out)
        .expect("out dir")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn one_run_writes_into_its_folder_and_a_truncated_tail_warns() {
    let dir = tempfile::tempdir().expect("temp dir");
    let run = dir.path().join("run");
    write_run(&run, 1.0, 2, None);
    let log = run.join("log.jsonl");
    let mut bytes = std::fs::read(&log).expect("read");
    bytes.extend_from_slice(br#"{"kind":"step","epoch":2,"st"#);
    std::fs::write(&log, bytes).expect("write");
    let o = cli(&[OsStr::new("plot"), run.as_os_str()]);
    assert!(o.status.success(), "stderr: {}", text(&o.stderr));
    assert!(text(&o.stderr).contains("warning"), "{}", text(&o.stderr));
    assert_eq!(png_size(&run.join("train_loss.png")), (1000, 600));
    assert_eq!(png_size(&run.join("val_metrics.png")), (1400, 560));
}

#[test]
fn a_bad_log_exits_1_naming_the_file_and_line() {
    let dir = tempfile::tempdir().expect("temp dir");
    let run = dir.path().join("broken");
    write_run(&run, 1.0, 1, None);
    let log = run.join("log.jsonl");
    let mut content = std::fs::read_to_string(&log).expect("read");
    content.insert_str(0, "{\"kind\":\"step\", nope}\n");
    std::fs::write(&log, content).expect("write");
    let out = dir.path().join("out");
    let o = cli(&[
        OsStr::new("plot"),
        run.as_os_str(),
        OsStr::new("-o"),
        out.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert!(err.contains(&log.display().to_string()), "{err}");
    assert!(err.contains("line 1"), "{err}");
    assert!(!out.join("train_loss.png").exists());
}

#[test]
fn missing_logs_and_empty_logs_exit_1() {
    let dir = tempfile::tempdir().expect("temp dir");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    let o = cli(&[OsStr::new("plot"), empty.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert!(
        err.contains("no log.jsonl") && err.contains("empty"),
        "{err}"
    );

    std::fs::write(
        empty.join("log.jsonl"),
        "{\"kind\":\"eval\",\"epoch\":0,\"step\":0,\"split\":\"val\",\"cd_l1\":0.01,\"cd_l2\":0.0001,\"f_score\":0.5}\n",
    )
    .expect("write");
    let o = cli(&[OsStr::new("plot"), empty.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("no step records"),
        "{}",
        text(&o.stderr)
    );

    // A missing run folder is reported as missing (a file in its place as not a folder).
    let o = cli(&[OsStr::new("plot"), dir.path().join("nowhere").as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("nowhere: No such file or directory"),
        "{}",
        text(&o.stderr)
    );
    let o = cli(&[OsStr::new("plot"), empty.join("log.jsonl").as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("not a folder"),
        "{}",
        text(&o.stderr)
    );

    let o = cli(&[OsStr::new("plot")]);
    assert_eq!(o.status.code(), Some(2), "RUN_DIR is required");
}

//! End-to-end tests of the `gascn-cli` binary: outputs, exit codes, error messages.

use std::path::{Path, PathBuf};

use std::ffi::OsStr;

mod common;
use common::cli;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn example(name: &str) -> PathBuf {
    repo().join("examples/data").join(name)
}

fn s(p: &Path) -> &std::ffi::OsStr {
    p.as_os_str()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn metrics_json_equals_the_library() {
    let (pred, gt) = (
        example("006_mustard_bottle_partial.pcd"),
        example("006_mustard_bottle.ply"),
    );
    let out = cli(&[
        OsStr::new("metrics"),
        s(&pred),
        s(&gt),
        OsStr::new("--json"),
        OsStr::new("--tau"),
        OsStr::new("0.005"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    let p = gascn_core::io::read_point_cloud(&pred).unwrap();
    let g = gascn_core::io::read_point_cloud(&gt).unwrap();
    let m = gascn_core::chamfer::metrics(&p.points, &g.points, 0.005).unwrap();
    assert_eq!(v["cd_l1"].as_f64().unwrap(), m.cd_l1);
    assert_eq!(v["cd_l2"].as_f64().unwrap(), m.cd_l2);
    assert_eq!(v["f_score"].as_f64().unwrap(), m.f_score);
    assert_eq!(v["tau"].as_f64().unwrap(), 0.005);
    assert_eq!(v["n_pred"].as_u64().unwrap(), p.len() as u64);
    // A partial scan of the object: every predicted point is on the object, not all of the
    // object is covered.
    assert!(m.precision > 0.99 && m.recall < 0.9, "{m:?}");
}

#[test]
fn metrics_human_output_is_scaled() {
    let (pred, gt) = (
        example("006_mustard_bottle_partial.pcd"),
        example("006_mustard_bottle.ply"),
    );
    let out = cli(&[OsStr::new("metrics"), s(&pred), s(&gt)]);
    assert!(out.status.success());
    let stdout = text(&out.stdout);
    let p = gascn_core::io::read_point_cloud(&pred).unwrap();
    let g = gascn_core::io::read_point_cloud(&gt).unwrap();
    let m = gascn_core::chamfer::metrics(&p.points, &g.points, 0.01).unwrap();
    assert!(
        stdout.contains(&format!("CD-L1 x1e3    {:.4}", m.cd_l1 * 1e3)),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!("CD-L2 x1e4    {:.4}", m.cd_l2 * 1e4)),
        "{stdout}"
    );
    assert!(stdout.contains("F-score@0.01"), "{stdout}");
}

#[test]
fn convert_round_trips_and_info_reports() {
    let dir = tempfile::tempdir().unwrap();
    let src = example("006_mustard_bottle.ply");
    let original = gascn_core::io::read_point_cloud(&src).unwrap();
    let mut last = src.clone();
    for (name, to) in [
        ("a.pcd", None),
        ("b.npy", None),
        ("c.txt", Some("xyz")),
        ("d.ply", Some("ply-ascii")),
        ("e.pcd", Some("pcd-compressed")),
    ] {
        let dst = dir.path().join(name);
        let mut args: Vec<&std::ffi::OsStr> = vec![OsStr::new("convert"), s(&last), s(&dst)];
        if let Some(f) = to {
            args.extend([std::ffi::OsStr::new("--to"), std::ffi::OsStr::new(f)]);
        }
        if name == "d.ply" {
            args.extend([std::ffi::OsStr::new("--from"), std::ffi::OsStr::new("xyz")]);
        }
        let out = cli(&args);
        assert!(out.status.success(), "{name}: {}", text(&out.stderr));
        let back = gascn_core::io::read_point_cloud(&dst).unwrap();
        assert_eq!(back.points.len(), original.points.len(), "{name}");
        for (a, b) in back.points.iter().zip(&original.points) {
            for d in 0..3 {
                // The XYZ text hop keeps a float32's shortest round-trip representation.
                assert!((a[d] - b[d]).abs() <= 1e-7, "{name}: {a:?} vs {b:?}");
            }
        }
        last = dst;
    }
    let out = cli(&[OsStr::new("info"), s(&last), OsStr::new("--json")]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["points"].as_u64().unwrap(), original.len() as u64);
    let (lo, _) = original.bounds().unwrap();
    assert_eq!(v["min"][2].as_f64().unwrap() as f32, lo[2]);
}

#[test]
fn failures_name_the_file_and_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.ply");
    let out = cli(&[OsStr::new("info"), s(&missing)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("nope.ply"),
        "{}",
        text(&out.stderr)
    );

    let broken = dir.path().join("broken.ply");
    std::fs::write(&broken, b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x00").unwrap();
    let out = cli(&[
        OsStr::new("metrics"),
        s(&broken),
        s(&example("006_mustard_bottle.ply")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.starts_with("error: ") && err.contains("broken.ply"),
        "{err}"
    );

    let out = cli(&[
        OsStr::new("metrics"),
        s(&example("006_mustard_bottle.ply")),
        s(&example("006_mustard_bottle.ply")),
        OsStr::new("--tau=-1"),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("tau"));

    // A failed conversion leaves nothing behind.
    let dst = dir.path().join("out.pcd");
    let out = cli(&[OsStr::new("convert"), s(&broken), s(&dst)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(std::fs::read_dir(dir.path())
        .unwrap()
        .all(|e| e.unwrap().file_name() != "out.pcd"));
}

#[test]
fn a_missing_input_is_reported_as_missing_by_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let at = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (scan, folder, mesh) = (at("no_such_scan.ply"), at("no_such_dir"), at("no_such.obj"));
    let (weights, depth) = (at("no_such.safetensors"), at("no_such_depth.png"));
    let good = example("006_mustard_bottle.ply")
        .to_str()
        .unwrap()
        .to_string();
    let (out, out_dir, png) = (at("out.ply"), at("outs"), at("out.png"));
    // (command line, the missing path it must name)
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["complete", &scan, "-o", &out], &scan),
        (vec!["complete", &scan], &scan),
        (vec!["complete", &good, &scan, "-o", &out], &scan),
        (vec!["complete", &scan, "--out-dir", &out_dir], &scan),
        (
            vec!["complete", &good, "--model", &weights, "-o", &out],
            &weights,
        ),
        (vec!["eval", "--data", &folder], &folder),
        (vec!["register", &scan, &good], &scan),
        (vec!["register", &good, &scan], &scan),
        (vec!["study", "registration", "--data", &folder], &folder),
        (vec!["metrics", &scan, &good], &scan),
        (vec!["metrics", &good, &scan], &scan),
        (vec!["convert", &scan, &out], &scan),
        (vec!["info", &scan], &scan),
        (vec!["render", &scan, "-o", &png], &scan),
        (
            vec!["render", &good, "-o", &png, "--distance-to", &scan],
            &scan,
        ),
        (
            vec!["make-dataset", "--meshes", &folder, "--out", &out_dir],
            &folder,
        ),
        (vec!["sample", &mesh, "-o", &out], &mesh),
        (vec!["scan", &mesh, "-o", &out], &mesh),
        (
            vec![
                "depth-to-cloud",
                &depth,
                "--intrinsics",
                "100,100,80,60",
                "-o",
                &out,
            ],
            &depth,
        ),
        (vec!["model-info", "--checkpoint", &weights], &weights),
        (vec!["plot", &folder], &folder),
        (vec!["train", "--data", &folder, "--out", &out_dir], &folder),
        (vec!["train", "--resume", &folder], &folder),
        (
            vec!["ablation", "--data", &folder, "--out", &out_dir],
            &folder,
        ),
    ];
    // Every case is run, so one report lists every command that gets it wrong.
    let mut wrong = Vec::new();
    for (args, missing) in cases {
        let r = cli(&args);
        let err = text(&r.stderr);
        let lower = err.to_lowercase();
        let says_missing = err.contains(missing)
            && (lower.contains("no such file") || lower.contains("does not exist"))
            && !lower.contains("glob");
        // Once: the OS's words are part of the core error's own text and also its source.
        let said_once = lower.matches("no such file").count() <= 1;
        if r.status.code() != Some(1) || !says_missing || !said_once {
            wrong.push(format!("{args:?} ({}): {err}", r.status));
        }
    }
    assert!(
        wrong.is_empty(),
        "must report the missing input:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn usage_errors_exit_2_and_help_exits_0() {
    assert_eq!(cli(&[OsStr::new("metrics")]).status.code(), Some(2));
    assert_eq!(cli(&[OsStr::new("frobnicate")]).status.code(), Some(2));
    let help = cli(&[OsStr::new("metrics"), OsStr::new("--help")]);
    assert_eq!(help.status.code(), Some(0));
    let h = text(&help.stdout);
    assert!(
        h.contains("CD-L1") && h.contains("--tau") && h.contains("Exit status"),
        "{h}"
    );
    assert_eq!(cli(&[OsStr::new("--version")]).status.code(), Some(0));
}

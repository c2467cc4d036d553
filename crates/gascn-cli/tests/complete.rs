//! End-to-end tests of `gascn-cli complete`: one scan, batch jobs, failures, kills, shards.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Output;

use gascn_core::io::{read_point_cloud, write_point_cloud};
use gascn_core::{Point3, PointCloud};

mod common;
use common::{cli, files_under, ok_json, ok_text, Held};

fn json(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "JSON output; stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/data/006_mustard_bottle_partial.pcd")
}

/// `complete INPUT -o OUT EXTRA...`: the command line, for a test to run or expect to fail.
fn complete_args<'a>(input: &'a Path, out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![
        "complete",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    args
}

/// How many of `cloud`'s points are, bit for bit, points of `scan`.
fn points_from(scan: &PointCloud, cloud: &PointCloud) -> usize {
    let given: std::collections::HashSet<[u32; 3]> =
        scan.points.iter().map(|p| p.map(f32::to_bits)).collect();
    cloud
        .points
        .iter()
        .filter(|p| given.contains(&p.map(f32::to_bits)))
        .count()
}

/// A visible cap of a ball: what a camera sees.
fn cap(n: usize, r: f32, c: Point3) -> Vec<Point3> {
    (0..n)
        .map(|i| {
            let z = (i as f32 + 0.5) / n as f32;
            let phi = i as f32 * 2.399_963;
            let rho = (1.0 - z * z).sqrt();
            [
                c[0] + r * rho * phi.cos(),
                c[1] + r * rho * phi.sin(),
                c[2] + r * z,
            ]
        })
        .collect()
}

/// `n` good clouds in nested folders, one corrupt file and one with too few points.
fn scans(dir: &Path, n: usize) {
    for i in 0..n {
        let sub = dir.join(if i % 2 == 0 { "a" } else { "b/c" });
        std::fs::create_dir_all(&sub).unwrap();
        let ext = ["ply", "pcd", "npy", "xyz"][i % 4];
        let cloud = PointCloud::from_points(cap(
            300 + 10 * i,
            0.05 + 0.01 * i as f32,
            [0.0, 0.0, 0.1 * i as f32],
        ));
        write_point_cloud(sub.join(format!("scan{i:02}.{ext}")), &cloud).unwrap();
    }
    std::fs::write(
        dir.join("a/corrupt.ply"),
        b"ply\nformat ascii 1.0\nelement vertex 5\nend_header\n1 2\n",
    )
    .unwrap();
    write_point_cloud(
        dir.join("a/tiny.pcd"),
        &PointCloud::from_points(cap(5, 0.1, [0.0; 3])),
    )
    .unwrap();
    std::fs::write(dir.join("a/notes.md"), b"not a cloud: ignored").unwrap();
}

#[test]
fn one_scan_with_normals_coarse_and_picture() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("done.ply");
    let coarse = tmp.path().join("coarse.pcd");
    let png = tmp.path().join("view.png");
    let input = example();
    let r = cli(&[
        "complete",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--coarse",
        coarse.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
        "--device",
        "cpu",
        "--json",
    ]);
    let v = ok_json(&r);
    let partial = read_point_cloud(&input).unwrap();
    assert_eq!(v["input_points"].as_u64().unwrap() as usize, partial.len());
    let done = read_point_cloud(&out).unwrap();
    assert_eq!(v["output_points"].as_u64().unwrap() as usize, done.len());
    assert!(done.len() >= 16_384);
    let normals = done.normals.as_ref().expect("normals written");
    assert!(normals
        .iter()
        .all(|n| ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-3));
    // In the scan's own units: the completion overlaps the partial (metres, not normalized).
    // Its extent is taken between the 1 % and 99 % quantiles: a frame or unit error moves or
    // scales every point, while a few stray points (measured in MODEL_CARD.md, not here) move
    // only the extremes (the session-13 model puts 14 of 16,384 points of this bottle more
    // than 15 cm from its centre).
    let (lo, hi) = partial.bounds().unwrap();
    for d in 0..3 {
        let mut axis: Vec<f32> = done.points.iter().map(|p| p[d]).collect();
        axis.sort_by(f32::total_cmp);
        let (dlo, dhi) = (axis[axis.len() / 100], axis[axis.len() * 99 / 100]);
        assert!(
            dlo < hi[d] && dhi > lo[d],
            "axis {d}: {dlo}..{dhi} vs {}..{}",
            lo[d],
            hi[d]
        );
        assert!(
            dhi - dlo < 4.0 * (hi[d] - lo[d]).max(0.05),
            "axis {d} blew up: {dlo}..{dhi} vs {}..{}",
            lo[d],
            hi[d]
        );
    }
    assert!(read_point_cloud(&coarse).unwrap().len() >= 256);
    assert!(image::open(&png).unwrap().width() > 0);
    // --points subsamples; more than the model makes is refused.
    let few = tmp.path().join("few.xyz");
    let r = cli(&[
        "complete",
        input.to_str().unwrap(),
        "-o",
        few.to_str().unwrap(),
        "--points",
        "1000",
    ]);
    ok_text(&r);
    assert_eq!(read_point_cloud(&few).unwrap().len(), 1000);
    let r = cli(&[
        "complete",
        input.to_str().unwrap(),
        "-o",
        few.to_str().unwrap(),
        "--points",
        "999999",
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--points"));
}

#[test]
fn bad_single_inputs_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.ply");
    std::fs::write(&bad, b"nonsense").unwrap();
    let r = cli(&[
        "complete",
        bad.to_str().unwrap(),
        "-o",
        tmp.path().join("o.ply").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("bad.ply"));
    assert!(!tmp.path().join("o.ply").exists(), "no half-written output");
    let r = cli(&["complete", tmp.path().to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--out-dir"));
    let r = cli(&[
        "complete",
        "/no/such.ply",
        "--out-dir",
        tmp.path().to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("/no/such.ply"));
    let r = cli(&[
        "complete",
        example().to_str().unwrap(),
        "--model",
        "/no/model.safetensors",
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("/no/model.safetensors"));
}

#[test]
fn batch_job_reports_failures_resumes_and_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    scans(&input, 6);
    let out = tmp.path().join("out");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    let r = cli(&[
        "complete",
        i,
        "--out-dir",
        o,
        "--batch",
        "4",
        "--device",
        "cpu",
        "--json",
    ]);
    assert_eq!(r.status.code(), Some(1), "failures give exit 1");
    let v = json(&r);
    assert_eq!(v["inputs"], 8);
    assert_eq!(v["completed"], 6);
    let failed = v["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 2);
    let reasons: String = failed
        .iter()
        .map(|f| f["reason"].as_str().unwrap())
        .collect();
    assert!(
        reasons.contains("corrupt.ply") && reasons.contains("points"),
        "{reasons}"
    );
    let written = files_under(&out);
    assert_eq!(written.len(), 6);
    assert!(written.iter().all(|p| p.extension().unwrap() == "ply"));
    assert!(out.join("b/c/scan01.ply").is_file(), "folders are mirrored");
    // The batch output equals completing the file alone.
    let single = tmp.path().join("single.ply");
    let r = cli(&[
        "complete",
        input.join("a/scan00.ply").to_str().unwrap(),
        "-o",
        single.to_str().unwrap(),
        "--device",
        "cpu",
    ]);
    assert!(r.status.success());
    let (x, y) = (
        read_point_cloud(&single).unwrap(),
        read_point_cloud(out.join("a/scan00.ply")).unwrap(),
    );
    let worst = x
        .points
        .iter()
        .zip(&y.points)
        .map(|(p, q)| (0..3).map(|d| (p[d] - q[d]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(worst < 1e-4, "{worst}");
    // A rerun skips what is done and retries only the failures.
    let v = json(&cli(&["complete", i, "--out-dir", o, "--json"]));
    assert_eq!(
        (v["completed"].as_u64(), v["skipped"].as_u64()),
        (Some(0), Some(6))
    );
    assert_eq!(v["failed"].as_array().unwrap().len(), 2);
    // Two shards cover the job exactly once.
    let mut seen = 0;
    for s in ["0/2", "1/2"] {
        let dir = tmp.path().join(format!("shard{}", &s[..1]));
        let v = json(&cli(&[
            "complete",
            i,
            "--out-dir",
            dir.to_str().unwrap(),
            "--shard",
            s,
            "--json",
        ]));
        seen += v["completed"].as_u64().unwrap() + v["failed"].as_array().unwrap().len() as u64;
    }
    assert_eq!(seen, 8);
    // An output folder inside the input folder is not read back as input.
    let inner = input.join("completed");
    let v = json(&cli(&[
        "complete",
        i,
        "--out-dir",
        inner.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["inputs"], 8);
    let v = json(&cli(&[
        "complete",
        i,
        "--out-dir",
        inner.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["inputs"], 8);
}

#[test]
fn a_killed_batch_job_resumes_without_losing_or_corrupting_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    std::fs::create_dir_all(&input).unwrap();
    let n = 12;
    for i in 0..n {
        let cloud = PointCloud::from_points(cap(400, 0.1, [i as f32, 0.0, 0.0]));
        write_point_cloud(input.join(format!("s{i:03}.ply")), &cloud).unwrap();
    }
    let out = tmp.path().join("out");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    let args = [
        "complete",
        i,
        "--out-dir",
        o,
        "--batch",
        "1",
        "--device",
        "cpu",
        "--threads",
        "1",
    ];
    // Killed inside the write of the sixth output (inputs go in sorted order, one per batch):
    // its temporary file is complete but not renamed.
    let held = Held::start(&args, "write:s005.ply", None);
    held.kill();
    let names = |dir: &Path| -> Vec<String> {
        files_under(dir)
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect()
    };
    let after_kill = names(&out);
    assert_eq!(after_kill.len(), 6, "{after_kill:?}");
    assert!(
        after_kill[0].starts_with(".s005.ply.tmp-"),
        "{after_kill:?}"
    );
    // Every output present after the kill is a whole, readable cloud.
    for p in files_under(&out)
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "ply"))
    {
        assert_eq!(
            read_point_cloud(p).unwrap().len(),
            16_384,
            "{}",
            p.display()
        );
    }
    // Temporary files of a dead writer beside an output that is done, and of a live one
    // (this test process, as if a second job were writing) beside one to do.
    let dead = ".s001.ply.tmp-2147483647-0";
    let live = format!(".s009.ply.tmp-{}-0", std::process::id());
    std::fs::write(out.join(dead), b"partial").unwrap();
    std::fs::write(out.join(&live), b"partial").unwrap();
    let v = json(&cli(&["complete", i, "--out-dir", o, "--json"]));
    assert_eq!(v["skipped"], 5);
    assert_eq!(v["completed"], n - 5);
    let mut expected: Vec<String> = (0..n).map(|i| format!("s{i:03}.ply")).collect();
    expected.insert(0, live.clone());
    assert_eq!(
        names(&out),
        expected,
        "only the live writer's temporary file is left"
    );
}

/// The smaller of the two shares of points of `got − offset` (in float64) and `want` that have
/// a point of the other cloud within 1e-5. Compared as clouds, not row for row: the frames'
/// last-bit differences move the network's output by ~1e-6, enough to flip a predicted point
/// lying at the merge radius (or at the sparse-scan cap's cut), which shifts every later row.
/// A float32 path would put nearly every point off by up to half its 0.06 (1e6) or 1.0 (1e7)
/// grid step.
fn share_within_1e5(got: &PointCloud, want: &PointCloud, offset: [f64; 3]) -> f64 {
    let exact = got.points_f64.as_ref().expect("a float64 output");
    assert_eq!(exact.len(), want.len());
    let local: Vec<Point3> = exact
        .iter()
        .map(|g| [0, 1, 2].map(|d| (g[d] - offset[d]) as f32))
        .collect();
    let share = |a: &[Point3], b: &[Point3]| {
        let nn = gascn_core::knn::nearest(a, b).unwrap();
        nn.distances.iter().filter(|&&d| d <= 1e-5).count() as f64 / a.len() as f64
    };
    share(&local, &want.points).min(share(&want.points, &local))
}

#[test]
fn float64_scans_far_from_the_origin_complete_at_full_precision() {
    let dir = tempfile::tempdir().unwrap();
    let base = cap(500, 0.06, [0.01, 0.02, 0.03]);
    let here = dir.path().join("here.ply");
    write_point_cloud(&here, &PointCloud::from_points(base.clone())).unwrap();
    ok_text(&cli(&[
        "complete".as_ref(),
        here.as_os_str(),
        "-o".as_ref(),
        dir.path().join("here.out.ply").as_os_str(),
    ]));
    let at_origin = read_point_cloud(dir.path().join("here.out.ply")).unwrap();
    assert!(!at_origin.is_f64(), "float32 in, float32 out");

    let batch_in = dir.path().join("far");
    std::fs::create_dir_all(&batch_in).unwrap();
    for (i, offset) in [[5e5, 4e6, 1e6], [1e7, -1e7, 1e7]].into_iter().enumerate() {
        let far: Vec<[f64; 3]> = base
            .iter()
            .map(|p| [0, 1, 2].map(|d| f64::from(p[d]) + offset[d]))
            .collect();
        for ext in ["ply", "pcd", "npy", "xyz"] {
            let input = dir.path().join(format!("far{i}.{ext}"));
            write_point_cloud(&input, &PointCloud::from_points_f64(far.clone())).unwrap();
            let output = dir.path().join(format!("far{i}.{ext}.out.{ext}"));
            let coarse = dir.path().join(format!("far{i}.{ext}.coarse.ply"));
            let v = ok_json(&cli(&[
                "complete".as_ref(),
                input.as_os_str(),
                "-o".as_ref(),
                output.as_os_str(),
                "--coarse".as_ref(),
                coarse.as_os_str(),
                "--json".as_ref(),
            ]));
            assert_eq!(v["float64"], true, "{v}");
            let out = read_point_cloud(&output).unwrap();
            // float32 would put the points on a 0.06 (1e6) or 1.0 (1e7) grid.
            let share = share_within_1e5(&out, &at_origin, offset);
            assert!(share >= 0.99, "{ext} at {offset:?}: {share}");
            assert!(read_point_cloud(&coarse).unwrap().is_f64());
        }
        std::fs::copy(
            dir.path().join(format!("far{i}.npy")),
            batch_in.join(format!("far{i}.npy")),
        )
        .unwrap();
    }
    // `convert` keeps float64 as well.
    let converted = dir.path().join("far1.converted.pcd");
    ok_text(&cli(&[
        "convert".as_ref(),
        dir.path().join("far1.npy").as_os_str(),
        converted.as_os_str(),
    ]));
    let (a, b) = (
        read_point_cloud(dir.path().join("far1.npy")).unwrap(),
        read_point_cloud(&converted).unwrap(),
    );
    assert!(a.is_f64() && a.points_f64 == b.points_f64);
    // The batch job keeps float64 too (PCD outputs: F 8 x y z).
    let out_dir = dir.path().join("out");
    ok_text(&cli(&[
        "complete".as_ref(),
        batch_in.as_os_str(),
        "--out-dir".as_ref(),
        out_dir.as_os_str(),
        "--format".as_ref(),
        "pcd".as_ref(),
    ]));
    let header = std::fs::read(out_dir.join("far1.pcd")).unwrap();
    assert!(String::from_utf8_lossy(&header[..200]).contains("SIZE 8 8 8 4 4 4"));
    let out = read_point_cloud(out_dir.join("far1.pcd")).unwrap();
    assert!(share_within_1e5(&out, &at_origin, [1e7, -1e7, 1e7]) >= 0.99);
}

#[test]
fn by_default_the_scan_is_kept_in_an_output_of_the_same_size_and_raw_is_the_network_s() {
    let tmp = tempfile::tempdir().unwrap();
    let input = example();
    let raw = tmp.path().join("raw.ply");
    let kept = tmp.path().join("kept.ply");
    for (out, extra) in [(&raw, Some("--raw")), (&kept, None)] {
        let mut args = complete_args(&input, out, &["--device", "cpu"]);
        args.extend(extra);
        ok_text(&cli(&args));
    }
    let partial = read_point_cloud(&input).unwrap();
    let (raw, kept) = (
        read_point_cloud(&raw).unwrap(),
        read_point_cloud(&kept).unwrap(),
    );
    assert_eq!(raw.len(), kept.len());
    assert!(kept.normals.as_ref().is_some_and(|n| n.len() == kept.len()));
    let from_scan = |c: &PointCloud| points_from(&partial, c);
    assert_eq!(from_scan(&raw), 0, "the raw output is the network's own");
    assert!(
        from_scan(&kept) > kept.len() / 10,
        "{} of {} points are the scan's",
        from_scan(&kept),
        kept.len()
    );
}

/// `--camera`: the camera that took the example scan (`gascn-cli scan … --seed 1` prints it)
/// carves free space, so more of the output is the scan's; a malformed camera, or one with
/// `--raw`, is refused before any work.
#[test]
fn a_known_camera_hands_more_of_the_output_to_the_scan() {
    let tmp = tempfile::tempdir().unwrap();
    let input = example();
    let partial = read_point_cloud(&input).unwrap();
    let mut from_scan = Vec::new();
    for camera in [None, Some("0.176049,0.082320,0.049011")] {
        let out = tmp.path().join("out.ply");
        let mut args = complete_args(&input, &out, &["--device", "cpu"]);
        if let Some(c) = camera {
            args.extend(["--camera", c]);
        }
        ok_text(&cli(&args));
        let done = read_point_cloud(&out).unwrap();
        assert_eq!(done.len(), 16384);
        from_scan.push(points_from(&partial, &done));
    }
    assert!(from_scan[1] > from_scan[0], "{from_scan:?}");
    let out = tmp.path().join("never.ply");
    for (bad, code, says) in [
        (vec!["--camera", "1,2"], 1, "--camera"),
        (vec!["--camera", "0,0,nan"], 1, "--camera"),
        (vec!["--camera", "0,0,1", "--raw"], 2, "--raw"),
        // Inside the bottle: scan points lie behind it.
        (vec!["--camera", "0,0,0.1"], 1, "camera"),
    ] {
        let r = cli(&complete_args(&input, &out, &bad));
        assert_eq!(r.status.code(), Some(code), "{bad:?}");
        assert!(String::from_utf8_lossy(&r.stderr).contains(says), "{bad:?}");
        assert!(!out.exists(), "{bad:?}: no output");
    }
}

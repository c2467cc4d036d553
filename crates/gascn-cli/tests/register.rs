//! End-to-end tests of `gascn-cli register`.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use gascn_core::io::{read_point_cloud, write_point_cloud};
use gascn_core::registration::{transform_error, transform_points};
use gascn_core::PointCloud;

mod common;
use common::{cli, ok_json};

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/data")
        .join(name)
        .to_str()
        .unwrap()
        .to_string()
}

#[test]
fn recovers_a_known_motion_and_writes_the_aligned_cloud() {
    let tmp = tempfile::tempdir().unwrap();
    let dst = read_point_cloud(example("065-c_cups.ply")).unwrap();
    // A turn about x (the cup is round about its own z axis) and a translation.
    let (c, s) = (8f64.to_radians().cos(), 8f64.to_radians().sin());
    let t = [0.01, -0.005, 0.004];
    let truth = [
        [1.0, 0.0, 0.0, t[0]],
        [0.0, c, -s, t[1]],
        [0.0, s, c, t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    // src = T⁻¹·dst with T⁻¹ = [Rᵀ | −Rᵀt].
    let rt = [[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]];
    let back = |r: usize| -(rt[r][0] * t[0] + rt[r][1] * t[1] + rt[r][2] * t[2]);
    let inv = [
        [rt[0][0], rt[0][1], rt[0][2], back(0)],
        [rt[1][0], rt[1][1], rt[1][2], back(1)],
        [rt[2][0], rt[2][1], rt[2][2], back(2)],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let src_path = tmp.path().join("src.ply");
    write_point_cloud(
        &src_path,
        &PointCloud::from_points(transform_points(&inv, &dst.points)),
    )
    .unwrap();
    let out = tmp.path().join("aligned.ply");
    for method in ["point-to-point", "point-to-plane"] {
        let v = ok_json(&cli(&[
            "register",
            src_path.to_str().unwrap(),
            &example("065-c_cups.ply"),
            "--method",
            method,
            "-o",
            out.to_str().unwrap(),
            "--json",
        ]));
        let t: Vec<Vec<f64>> = serde_json::from_value(v["transform"].clone()).unwrap();
        let t = [0, 1, 2, 3].map(|r| [0, 1, 2, 3].map(|k| t[r][k]));
        let (deg, dist) = transform_error(&t, &truth);
        assert!(deg < 0.1 && dist < 1e-3, "{method}: {deg}° {dist}");
        assert!(v["rmse"].as_f64().unwrap() < 1e-3);
        let aligned = read_point_cloud(&out).unwrap();
        let m = gascn_core::chamfer::metrics(&aligned.points, &dst.points, 0.001).unwrap();
        assert!(m.cd_l1 < 1e-3, "{method}: {m:?}");
    }
}

#[test]
fn completes_two_partial_scans_before_registering() {
    let v = ok_json(&cli(&[
        "register",
        &example("065-c_cups_partial.pcd"),
        &example("065-c_cups_partial.pcd"),
        "--complete",
        "--method",
        "point-to-plane",
        "--device",
        "cpu",
        "--json",
    ]));
    assert_eq!(v["completed"], true);
    // The same scan twice: its completion registers onto itself at the identity.
    let t: Vec<Vec<f64>> = serde_json::from_value(v["transform"].clone()).unwrap();
    for (r, row) in t.iter().enumerate() {
        for (k, x) in row.iter().enumerate() {
            let want = if r == k { 1.0 } else { 0.0 };
            assert!((x - want).abs() < 1e-4, "{t:?}");
        }
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let line = tmp.path().join("line.xyz");
    std::fs::write(
        &line,
        (0..20)
            .map(|i| format!("{} 0 0\n", i as f32 * 0.01))
            .collect::<String>(),
    )
    .unwrap();
    let r = cli(&[
        "register",
        line.to_str().unwrap(),
        &example("065-c_cups.ply"),
    ]);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("collinear") && err.contains("line.xyz"),
        "{err}"
    );
    let r = cli(&["register", "/no/such.ply", &example("065-c_cups.ply")]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("/no/such.ply"));
    let r = cli(&[
        "register",
        line.to_str().unwrap(),
        line.to_str().unwrap(),
        "--method",
        "magic",
    ]);
    assert_eq!(r.status.code(), Some(1));
}

#[test]
fn the_registration_study_tabulates_both_arms() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let out = cli(&[
        "make-dataset",
        "--procedural",
        "--out",
        data.to_str().unwrap(),
        "--per-category",
        "4",
        "--views",
        "2",
        "--points",
        "2048",
        "--categories",
        "mug,box",
        "--split",
        "0.5,0.0,0.5",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fig = tmp.path().join("study.png");
    let v = ok_json(&cli(&[
        "study",
        "registration",
        "--data",
        data.to_str().unwrap(),
        "--figure",
        fig.to_str().unwrap(),
        "--device",
        "cpu",
        "--json",
    ]));
    assert_eq!(v["overall"]["objects"], 4);
    assert_eq!(v["objects"].as_array().unwrap().len(), 4);
    for arm in ["partial", "completed"] {
        let e = &v["overall"][arm];
        assert!(
            e["rotation_deg"].as_f64().unwrap() >= 0.0 && e["mse"].as_f64().unwrap() >= 0.0,
            "{e}"
        );
    }
    assert!(v["categories"]["box"].is_object() && v["categories"]["mug"].is_object());
    assert!(image::open(&fig).unwrap().width() >= 4 * 300);
    let md = cli(&[
        "study",
        "registration",
        "--data",
        data.to_str().unwrap(),
        "--markdown",
        "--limit",
        "1",
    ]);
    assert!(String::from_utf8_lossy(&md.stdout).contains("| **overall** | 1 |"));
}

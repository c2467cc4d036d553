//! End-to-end tests of `gascn-cli eval`.

#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::{cli, ok_text};

fn dataset(dir: &Path) {
    ok_text(&cli(&[
        "make-dataset",
        "--procedural",
        "--out",
        dir.to_str().unwrap(),
        "--per-category",
        "4",
        "--views",
        "1",
        "--points",
        "2048",
        "--categories",
        "bottle,bowl",
        "--split",
        "0.5,0.0,0.5",
        "--json",
    ]));
}

#[test]
fn tables_baseline_and_heatmaps() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let d = data.to_str().unwrap();
    let v: serde_json::Value = serde_json::from_str(&ok_text(&cli(&[
        "eval", "--data", d, "--json", "--device", "cpu",
    ])))
    .unwrap();
    let t = &v["table"];
    assert_eq!(v["split"], "test");
    assert_eq!(t["overall"]["objects"], 4);
    let cats: Vec<&String> = t["categories"].as_object().unwrap().keys().collect();
    assert_eq!(cats, ["bottle", "bowl"]);
    for m in [&t["overall"], &t["categories"]["bottle"]] {
        let (l1, l2, f) = (
            m["cd_l1"].as_f64().unwrap(),
            m["cd_l2"].as_f64().unwrap(),
            m["f_score"].as_f64().unwrap(),
        );
        // Metres: a completion of a table-top object is off by millimetres to centimetres.
        assert!(l1 > 1e-4 && l1 < 0.1, "{m}");
        assert!(l2 > 0.0 && (0.0..=1.0).contains(&f), "{m}");
    }
    // The baseline is computed by the same harness and its numbers differ from the model's.
    let b: serde_json::Value = serde_json::from_str(&ok_text(&cli(&[
        "eval",
        "--data",
        d,
        "--baseline",
        "partial",
        "--json",
    ])))
    .unwrap();
    assert_ne!(b["table"]["overall"]["cd_l1"], t["overall"]["cd_l1"]);
    assert!(b["model"].as_str().unwrap().contains("baseline"));
    // The normalized frame scales the numbers up (half-diagonal 1 instead of ~0.1 m).
    let p: serde_json::Value = serde_json::from_str(&ok_text(&cli(&[
        "eval", "--data", d, "--frame", "partial", "--json",
    ])))
    .unwrap();
    assert!(
        p["table"]["overall"]["cd_l1"].as_f64().unwrap()
            > 3.0 * t["overall"]["cd_l1"].as_f64().unwrap()
    );
    // Markdown in Table 1 layout, and heatmaps.
    let hm = tmp.path().join("hm");
    let md = ok_text(&cli(&[
        "eval",
        "--data",
        d,
        "--markdown",
        "--heatmap",
        hm.to_str().unwrap(),
    ]));
    assert!(
        md.starts_with("| metric | bottle | bowl | overall |"),
        "{md}"
    );
    assert_eq!(md.lines().count(), 5);
    let pngs = std::fs::read_dir(hm.join("bottle"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().unwrap() == "png")
        .count();
    assert_eq!(pngs, 2);
    let ply = std::fs::read_dir(hm.join("bowl"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().unwrap() == "ply")
        .unwrap();
    let cloud = gascn_core::io::read_point_cloud(&ply).unwrap();
    assert!(cloud.colors.is_some(), "heatmap PLY carries the colours");
}

#[test]
fn missing_data_and_splits_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let r = cli(&["eval", "--data", "/no/such/set"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("/no/such/set"));
    let data = tmp.path().join("data");
    dataset(&data);
    // The val split is empty in this set.
    let r = cli(&["eval", "--data", data.to_str().unwrap(), "--split", "val"]);
    assert_eq!(r.status.code(), Some(1));
    // One view per object: view 1 does not exist, and no other view is used instead.
    let r = cli(&["eval", "--data", data.to_str().unwrap(), "--view", "1"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("view 1"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let r = cli(&["eval", "--data", data.to_str().unwrap(), "--split", "dev"]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--split"));
}

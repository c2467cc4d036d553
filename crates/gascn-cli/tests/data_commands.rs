//! End-to-end tests of the data commands: `make-dataset`, `scan`, `depth-to-cloud`, `render`.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use gascn_core::data::{Dataset, Loader, LoaderConfig, Split};

mod common;
use common::{cli, files_under, text, Held};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn os<S: AsRef<OsStr> + ?Sized>(s: &S) -> &OsStr {
    s.as_ref()
}

#[test]
fn make_dataset_procedural_reads_back_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let args = [
        os("make-dataset"),
        os("--procedural"),
        os("--out"),
        out.as_os_str(),
        os("--categories"),
        os("mug,bottle,chair"),
        os("--per-category"),
        os("4"),
        os("--views"),
        os("3"),
        os("--points"),
        os("2048"),
        os("--seed"),
        os("5"),
        os("--json"),
    ];
    let run = cli(&args);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(
        summary["written"],
        serde_json::json!([6, 3, 3]),
        "{summary}"
    );
    assert_eq!(summary["failed"], serde_json::json!([]));

    let train = Dataset::open(&out, Split::Train).unwrap();
    assert_eq!(train.len(), 6);
    assert_eq!(train.categories().len(), 3);
    assert!(train.objects().iter().all(|o| o.views == 3));
    let s = train.load(0, 2).unwrap();
    assert_eq!(s.complete.len(), 2048);
    assert!(s.partial.len() >= 64, "{}", s.partial.len());
    // Partials lie on (near) the object: close to the complete cloud.
    let m = gascn_core::chamfer::metrics(&s.partial.points, &s.complete.points, 0.01).unwrap();
    assert!(m.precision > 0.9, "{m:?}");
    let poses = train.views_of(0).unwrap().expect("views.json");
    assert_eq!(poses.views.len(), 3);
    // No object is in two splits.
    let test = Dataset::open(&out, Split::Test).unwrap();
    for o in test.objects() {
        assert!(train.objects().iter().all(|t| t.model != o.model));
    }
    // The loader streams it.
    let loader = Loader::new(
        &train,
        LoaderConfig {
            batch_size: 4,
            partial_points: Some(256),
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    let batches: Vec<_> = loader.epoch(0).collect::<Result<_, _>>().unwrap();
    assert_eq!(batches.iter().map(|b| b.len()).sum::<usize>(), 6);

    // A rerun makes nothing new and leaves the files as they were.
    let before = std::fs::read(
        out.join("train/complete/mug")
            .read_dir()
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path(),
    )
    .unwrap();
    let again = cli(&args);
    assert!(again.status.success(), "{}", text(&again.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(summary["written"], serde_json::json!([0, 0, 0]));
    assert_eq!(summary["skipped"], 12);
    let after = std::fs::read(
        out.join("train/complete/mug")
            .read_dir()
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path(),
    )
    .unwrap();
    assert_eq!(before, after);
}

/// Every file under `dir`, recursively.
fn is_temp(p: &Path) -> bool {
    p.file_name()
        .expect("a file name")
        .to_string_lossy()
        .contains(".tmp-")
}

#[test]
fn a_killed_make_dataset_leaves_no_temporary_file_once_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let args = [
        os("make-dataset"),
        os("--procedural"),
        os("--out"),
        out.as_os_str(),
        os("--categories"),
        os("bottle,jar"),
        os("--per-category"),
        os("3"),
        os("--views"),
        os("2"),
        os("--points"),
        os("256"),
        os("--json"),
    ];
    // Killed inside the write of an object's first view: its temporary file is complete,
    // not renamed (other objects' writes may have been in flight too).
    let held = Held::start(&args, "write:00.pcd", None);
    held.kill();
    let temps: Vec<PathBuf> = files_under(&out)
        .into_iter()
        .filter(|p| is_temp(p))
        .collect();
    assert!(
        temps.iter().any(|p| p
            .file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with(".00.pcd.tmp-")),
        "the kill landed inside the write: {temps:?}"
    );
    let again = cli(&args);
    assert!(again.status.success(), "{}", text(&again.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(summary["failed"], serde_json::json!([]));
    let written: u64 = summary["written"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_u64().unwrap())
        .sum();
    assert_eq!(
        written + summary["skipped"].as_u64().unwrap(),
        6,
        "{summary}"
    );
    let left: Vec<PathBuf> = files_under(&out)
        .into_iter()
        .filter(|p| is_temp(p))
        .collect();
    assert_eq!(left, Vec::<PathBuf>::new());
    let objects: usize = [Split::Train, Split::Val, Split::Test]
        .into_iter()
        .filter_map(|s| Dataset::open(&out, s).ok())
        .map(|d| d.len())
        .sum();
    assert_eq!(objects, 6);
}

#[test]
fn make_dataset_from_meshes_names_categories_by_folder_and_reports_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let meshes = dir.path().join("meshes");
    std::fs::create_dir_all(meshes.join("can")).unwrap();
    std::fs::create_dir_all(meshes.join("broken")).unwrap();
    std::fs::copy(
        repo().join("tests/data/ycb_002_master_chef_can.ply"),
        meshes.join("can/002_master_chef_can.ply"),
    )
    .unwrap();
    std::fs::write(meshes.join("broken/bad.off"), b"OFF\n3 1 0\n0 0 0\n").unwrap();
    let out = dir.path().join("set");
    let run = cli(&[
        os("make-dataset"),
        os("--meshes"),
        meshes.as_os_str(),
        os("--out"),
        out.as_os_str(),
        os("--views"),
        os("2"),
        os("--points"),
        os("1024"),
        os("--points"),
        os("1024"),
    ]);
    // `--points` twice is a usage error (exit 2), not a silent override.
    assert_eq!(run.status.code(), Some(2), "{}", text(&run.stderr));
    let run = cli(&[
        os("make-dataset"),
        os("--meshes"),
        meshes.as_os_str(),
        os("--out"),
        out.as_os_str(),
        os("--views"),
        os("2"),
        os("--points"),
        os("1024"),
    ]);
    assert_eq!(run.status.code(), Some(1), "a bad mesh fails the run");
    let err = text(&run.stderr);
    assert!(err.contains("bad.off"), "{err}");
    // The good mesh was still written (a single object goes to train).
    let train = Dataset::open(&out, Split::Train).unwrap();
    assert_eq!(train.len(), 1);
    assert_eq!(train.category_of(0), "can");
    assert_eq!(train.objects()[0].model, "002_master_chef_can");
}

#[test]
fn scan_writes_each_view_in_the_meshs_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = repo().join("tests/data/ycb_002_master_chef_can.ply");
    let out = dir.path().join("can.ply");
    let run = cli(&[
        os("scan"),
        mesh.as_os_str(),
        os("-o"),
        out.as_os_str(),
        os("--views"),
        os("2"),
        os("--noise"),
        os("off"),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let full = gascn_core::mesh::read_mesh(&mesh).unwrap();
    let surface = gascn_core::mesh::sample_surface(&full, 20000, 1).unwrap();
    for i in 0..2 {
        let view =
            gascn_core::io::read_point_cloud(dir.path().join(format!("can_{i:02}.ply"))).unwrap();
        assert!(view.len() > 500, "{}", view.len());
        // Every return lies on the mesh surface (noise off), in the mesh's own coordinates.
        let near = gascn_core::knn::nearest(&view.points, &surface.points).unwrap();
        let worst = near.distances.iter().copied().fold(0.0, f64::max);
        assert!(worst < 4e-3, "{worst}");
    }
    let merged = dir.path().join("merged.pcd");
    let run = cli(&[
        os("scan"),
        mesh.as_os_str(),
        os("-o"),
        merged.as_os_str(),
        os("--merge"),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert!(merged.is_file());
    let bad = cli(&[os("scan"), os("nope.obj"), os("-o"), out.as_os_str()]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(text(&bad.stderr).contains("nope.obj"));
}

#[test]
fn depth_to_cloud_back_projects_a_png() {
    use gascn_core::camera::{render_depth, write_depth_png, Intrinsics, Pose};
    let dir = tempfile::tempdir().unwrap();
    let mesh =
        gascn_core::mesh::read_mesh(repo().join("tests/data/ycb_002_master_chef_can.ply")).unwrap();
    let k = Intrinsics::default();
    let pose = Pose::look_at([0.0, -0.4, 0.1], [0.0, 0.0, 0.07], [0.0, 0.0, 1.0]).unwrap();
    let image = render_depth(&mesh, &k, &pose);
    let png = dir.path().join("depth.png");
    write_depth_png(&png, &image, 1000.0).unwrap();
    let out = dir.path().join("cloud.xyz");
    let run = cli(&[
        os("depth-to-cloud"),
        png.as_os_str(),
        os("--intrinsics"),
        os("100,100,80,60"),
        os("-o"),
        out.as_os_str(),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let cloud = gascn_core::io::read_point_cloud(&out).unwrap();
    assert_eq!(cloud.len(), image.valid_count());
    // Camera frame: every point in front of the camera, around 0.3–0.5 m away.
    assert!(cloud.points.iter().all(|p| p[2] > 0.25 && p[2] < 0.55));
    let bad = cli(&[
        os("depth-to-cloud"),
        png.as_os_str(),
        os("--intrinsics"),
        os("100,100"),
        os("-o"),
        out.as_os_str(),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(text(&bad.stderr).contains("fx,fy,cx,cy"));
}

#[test]
fn render_writes_a_png_of_side_by_side_panels() {
    let dir = tempfile::tempdir().unwrap();
    let a = repo().join("examples/data/006_mustard_bottle_partial.pcd");
    let b = repo().join("examples/data/006_mustard_bottle.ply");
    let out = dir.path().join("view.png");
    let run = cli(&[
        os("render"),
        a.as_os_str(),
        b.as_os_str(),
        os("-o"),
        out.as_os_str(),
        os("--size"),
        os("200x150"),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let png = std::fs::read(&out).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // IHDR width and height.
    assert_eq!(u32::from_be_bytes(png[16..20].try_into().unwrap()), 400);
    assert_eq!(u32::from_be_bytes(png[20..24].try_into().unwrap()), 150);
    let bad = cli(&[
        os("render"),
        a.as_os_str(),
        os("-o"),
        out.as_os_str(),
        os("--size"),
        os("1x"),
    ]);
    assert_eq!(bad.status.code(), Some(1));
}

#[test]
fn elevation_band_puts_cameras_above_the_object() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let run = cli(&[
        os("make-dataset"),
        os("--procedural"),
        os("--out"),
        out.as_os_str(),
        os("--categories"),
        os("can"),
        os("--per-category"),
        os("1"),
        os("--views"),
        os("6"),
        os("--points"),
        os("1024"),
        os("--elevation"),
        os("20,50"),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let ds = Dataset::open(&out, Split::Train).unwrap();
    let (lo, hi) = ds.load(0, 0).unwrap().complete.bounds().unwrap();
    let centre: Vec<f64> = (0..3).map(|d| 0.5 * f64::from(lo[d] + hi[d])).collect();
    for v in ds.views_of(0).unwrap().unwrap().views {
        let eye: Vec<f64> = (0..3)
            .map(|d| v.camera_to_object[d][3] - centre[d])
            .collect();
        let r = eye.iter().map(|x| x * x).sum::<f64>().sqrt();
        let elevation = (eye[2] / r).asin().to_degrees();
        // The sampled cloud's box is within a few mm of the mesh's.
        assert!((19.0..=51.0).contains(&elevation), "{elevation}");
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(meta["extra"]["viewpoints"]["max_elevation_deg"], 50.0);
    let bad = cli(&[
        os("scan"),
        repo()
            .join("tests/data/ycb_002_master_chef_can.ply")
            .as_os_str(),
        os("-o"),
        dir.path().join("x.ply").as_os_str(),
        os("--elevation"),
        os("60,10"),
    ]);
    assert_eq!(bad.status.code(), Some(1), "{}", text(&bad.stderr));
    assert!(text(&bad.stderr).contains("elevation"));
}

/// Mean distance from each point of the views `NAME_00.ply`, `NAME_01.ply` in `dir` to
/// `surface`, with the points scaled by `scale` first.
fn mean_surface_distance(dir: &Path, name: &str, scale: f32, surface: &[[f32; 3]]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..2 {
        let view =
            gascn_core::io::read_point_cloud(dir.join(format!("{name}_{i:02}.ply"))).expect("view");
        let pts: Vec<[f32; 3]> = view.points.iter().map(|p| p.map(|c| c * scale)).collect();
        let near = gascn_core::knn::nearest(&pts, surface).expect("nearest");
        sum += near.distances.iter().sum::<f64>();
        n += near.distances.len();
    }
    sum / n as f64
}

#[test]
fn scan_and_make_dataset_take_the_meshs_units() {
    let dir = tempfile::tempdir().unwrap();
    let can = repo().join("tests/data/ycb_002_master_chef_can.ply");
    // The same YCB can in millimetres, as many mesh collections are.
    let mut mm = gascn_core::mesh::read_mesh(&can).unwrap();
    mm.map_vertices(|v| v.map(|c| c * 1000.0));
    let meshes = dir.path().join("meshes");
    std::fs::create_dir_all(meshes.join("can")).unwrap();
    let can_mm = meshes.join("can/can_mm.ply");
    gascn_core::mesh::write_mesh(&can_mm, &mm).unwrap();

    // Unstated units: the mm can is refused, naming the option, rather than scanned with
    // noise meant for metres.
    let scan = |mesh: &Path, out: &Path, extra: &[&str]| {
        let mut args = vec![
            os("scan"),
            mesh.as_os_str(),
            os("-o"),
            out.as_os_str(),
            os("--views"),
            os("2"),
            os("--seed"),
            os("3"),
            os("--noise"),
            os("realistic"),
        ];
        args.extend(extra.iter().map(os));
        cli(&args)
    };
    let run = scan(&can_mm, &dir.path().join("x.ply"), &[]);
    assert_eq!(run.status.code(), Some(1));
    let err = text(&run.stderr);
    assert!(
        err.contains("can_mm.ply") && err.contains("--units") && err.contains("implausible"),
        "{err}"
    );

    // Stated: the views are in mm, with the metre can's noise.
    let run = scan(&can_mm, &dir.path().join("mm.ply"), &["--units", "mm"]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let run = scan(&can, &dir.path().join("m.ply"), &[]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let full = gascn_core::mesh::read_mesh(&can).unwrap();
    let surface = gascn_core::mesh::sample_surface(&full, 100_000, 1)
        .unwrap()
        .points;
    let d_m = mean_surface_distance(dir.path(), "m", 1.0, &surface);
    let d_mm = mean_surface_distance(dir.path(), "mm", 1e-3, &surface);
    assert!(
        d_m < 2e-3 && (d_mm / d_m - 1.0).abs() < 0.3,
        "{d_mm} vs {d_m}"
    );

    // make-dataset: refused per object without --units, in mm throughout with it.
    let make = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            os("make-dataset"),
            os("--meshes"),
            meshes.as_os_str(),
            os("--out"),
            out.as_os_str(),
            os("--views"),
            os("2"),
            os("--points"),
            os("2048"),
        ];
        args.extend(extra.iter().map(os));
        cli(&args)
    };
    let run = make(&dir.path().join("unstated"), &[]);
    assert_eq!(run.status.code(), Some(1));
    let err = text(&run.stderr);
    assert!(
        err.contains("can/can_mm") && err.contains("--units"),
        "{err}"
    );
    let set = dir.path().join("set");
    let run = make(&set, &["--units", "mm"]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(set.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(meta["extra"]["units"], "mm", "{meta}");
    assert_eq!(meta["extra"]["metres_per_unit"], 0.001, "{meta}");
    let complete =
        gascn_core::io::read_point_cloud(set.join("train/complete/can/can_mm.pcd")).unwrap();
    let partial =
        gascn_core::io::read_point_cloud(set.join("train/partial/can/can_mm/00.pcd")).unwrap();
    // Both in mm, one over the other: partial points a few mm (the complete cloud's spacing)
    // from the complete cloud.
    let near = gascn_core::knn::nearest(&partial.points, &complete.points).unwrap();
    let mean = near.distances.iter().sum::<f64>() / near.distances.len() as f64;
    let (lo, hi) = complete.bounds().unwrap();
    assert!(
        hi[2] - lo[2] > 50.0,
        "the complete cloud is in mm: {lo:?} {hi:?}"
    );
    assert!(mean < 5.0, "{mean} mm");
    // Procedural shapes are metres by construction: --units does not apply.
    let run = cli(&[
        os("make-dataset"),
        os("--procedural"),
        os("--out"),
        dir.path().join("p").as_os_str(),
        os("--units"),
        os("mm"),
    ]);
    assert_eq!(run.status.code(), Some(2));
}

use std::collections::HashSet;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::cloud::{Point3, PointCloud};
use crate::error::Error;

fn cloud(n: usize, offset: f32) -> PointCloud {
    PointCloud::from_points(
        (0..n)
            .map(|i| {
                let t = i as f32 * 0.1;
                [offset + t.cos(), t.sin(), 0.01 * i as f32]
            })
            .collect(),
    )
}

fn meta() -> DatasetMeta {
    DatasetMeta {
        version: 1,
        up: UpAxis::Z,
        complete_points: 64,
        views: 3,
        source: "test".into(),
        seed: 1,
        extra: serde_json::Value::Null,
    }
}

/// Two categories; train has 3 objects each, val and test 1 each; 3 views per object.
fn write_small(root: &Path) -> Vec<CategoryEntry> {
    let mut w = DatasetWriter::create(root).unwrap();
    for (ci, cat) in ["mug", "bottle"].iter().enumerate() {
        for (split, count) in [(Split::Train, 3), (Split::Val, 1), (Split::Test, 1)] {
            for m in 0..count {
                let model = format!("{cat}-{split}-{m}");
                let off = ci as f32 * 10.0 + m as f32;
                let partials: Vec<PointCloud> =
                    (0..3).map(|v| cloud(20 + v * 5, off + v as f32)).collect();
                let views = ViewsFile {
                    intrinsics: Some(([100.0, 100.0, 80.0, 60.0], [160, 120])),
                    views: (0..3)
                        .map(|v| ViewRecord {
                            file: layout::view_file(v),
                            camera_to_object: [
                                [1.0, 0.0, 0.0, v as f64],
                                [0.0, 1.0, 0.0, 0.0],
                                [0.0, 0.0, 1.0, 0.0],
                                [0.0, 0.0, 0.0, 1.0],
                            ],
                            points: 20 + v * 5,
                            protocol: None,
                        })
                        .collect(),
                };
                w.write_object(split, cat, &model, &cloud(64, off), &partials, Some(&views))
                    .unwrap();
            }
        }
    }
    w.finish(&meta()).unwrap()
}

#[test]
fn frame_maps_the_partial_box_to_the_unit_half_diagonal() {
    let pts = [[1.0, 1.0, 1.0], [3.0, 5.0, 1.0], [2.0, 2.0, 5.0]];
    let n = Normalization::from_partial(&pts).unwrap();
    assert_eq!(n.center, [2.0, 3.0, 3.0]);
    assert!((n.scale - 3.0).abs() < 1e-6); // half of sqrt(4 + 16 + 16)
    for p in pts {
        let q = n.invert(n.apply(p));
        assert!(p.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-6));
    }
    assert!(matches!(
        Normalization::from_partial(&[[1.0; 3], [1.0; 3]]),
        Err(Error::InvalidArgument { .. })
    ));
    assert!(matches!(
        Normalization::from_partial(&[]),
        Err(Error::EmptyCloud { .. })
    ));
    assert_eq!(
        FrameMode::Dataset.normalization(&[[5.0; 3]]).unwrap(),
        Normalization::IDENTITY
    );
    assert_eq!(FrameMode::parse("PCN").unwrap(), FrameMode::Dataset);
    assert!(FrameMode::parse("box").is_err());
}

#[test]
fn up_rotation_is_right_handed_and_keeps_the_up_coordinate() {
    let q = UpAxis::Z.rotate([1.0, 0.0, 0.5], std::f32::consts::FRAC_PI_2);
    assert!((q[0]).abs() < 1e-6 && (q[1] - 1.0).abs() < 1e-6 && q[2] == 0.5);
    let q = UpAxis::Y.rotate([0.0, 0.5, 1.0], std::f32::consts::FRAC_PI_2);
    assert!((q[0] - 1.0).abs() < 1e-6 && q[1] == 0.5 && q[2].abs() < 1e-6);
    assert_eq!(UpAxis::parse("+Y").unwrap(), UpAxis::Y);
}

#[test]
fn written_sets_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let index = write_small(dir.path());
    assert_eq!(index.len(), 2);
    assert_eq!(index[0].taxonomy_id, "bottle"); // sorted
                                                // The index is PCN's schema.
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("PCN.json")).unwrap()).unwrap();
    let first = &json[0];
    for key in ["taxonomy_id", "taxonomy_name", "train", "val", "test"] {
        assert!(first.get(key).is_some(), "missing {key}");
    }
    let list = std::fs::read_to_string(dir.path().join("train.list")).unwrap();
    assert_eq!(list.lines().count(), 6);
    assert!(list.starts_with("bottle/bottle-train-0\n"));

    let ds = Dataset::open(dir.path(), Split::Train).unwrap();
    assert_eq!(ds.len(), 6);
    assert_eq!(ds.up(), UpAxis::Z);
    assert!(ds.objects().iter().all(|o| o.views == 3));
    let s = ds.load(0, 2).unwrap();
    assert_eq!(s.category, "bottle");
    assert_eq!(s.partial.len(), 30);
    assert_eq!(s.complete.len(), 64);
    assert_eq!(s.partial.points, cloud(30, 10.0 + 2.0).points);
    let views = ds.views_of(0).unwrap().unwrap();
    assert_eq!(views.views[1].camera_to_object[0][3], 1.0);
    assert!(ds.load(0, 3).is_err());
    assert!(ds.load(6, 0).is_err());
    assert_eq!(Dataset::open(dir.path(), Split::Test).unwrap().len(), 2);
}

#[test]
fn writer_resumes_and_rejects_bad_names() {
    let dir = tempfile::tempdir().unwrap();
    write_small(dir.path());
    let mut w = DatasetWriter::create(dir.path()).unwrap();
    assert!(w.has_object(Split::Train, "mug", "mug-train-1"));
    assert!(!w.has_object(Split::Train, "mug", "mug-train-9"));
    let c = cloud(8, 0.0);
    for bad in ["", "..", "a/b"] {
        assert!(w
            .write_object(Split::Train, bad, "m", &c, std::slice::from_ref(&c), None)
            .is_err());
    }
    assert!(w
        .write_object(Split::Train, "mug", "m", &c, &[], None)
        .is_err());
    w.write_object(
        Split::Train,
        "mug",
        "extra",
        &c,
        std::slice::from_ref(&c),
        None,
    )
    .unwrap();
    let index = w.finish(&meta()).unwrap();
    // The earlier objects are still in the index, plus the new one.
    let mug = index.iter().find(|c| c.taxonomy_id == "mug").unwrap();
    assert_eq!(mug.train.len(), 4);
}

/// The header Open3D writes, as in the PCN release.
fn pcn_pcd(points: &[Point3]) -> Vec<u8> {
    let n = points.len();
    let mut bytes = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n\
         TYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n\
         DATA binary\n"
    )
    .into_bytes();
    for p in points {
        for c in p {
            bytes.extend(c.to_le_bytes());
        }
    }
    bytes
}

fn put(path: &Path, bytes: &[u8]) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
}

/// The original PCN archive: `valid/` not `val/`, `.list` files, no JSON, one test view.
#[test]
fn reads_the_pcn_release_layout_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let cat = "02691156";
    let pts = cloud(40, 0.0).points;
    for (split, models, views) in [
        (
            "train",
            [
                "1a04e3eab45ca15dd86060f189eb133",
                "1a32f10b20170883663e90eaf6b4ca52",
            ],
            8,
        ),
        (
            "valid",
            [
                "3b9c905771244df7b6ed9420d56b12a9",
                "4bae467a3dad502b90b1d6deb98feec6",
            ],
            8,
        ),
        (
            "test",
            [
                "4b623f70c9853080aac5531514d15662",
                "4d84fd1b5f9c2fcb5b76fd4a1a6c4aa6",
            ],
            1,
        ),
    ] {
        let mut list = String::new();
        for m in models {
            for v in 0..views {
                put(
                    &root.join(format!("{split}/partial/{cat}/{m}/{v:02}.pcd")),
                    &pcn_pcd(&pts[..(20 + v)]),
                );
            }
            put(
                &root.join(format!("{split}/complete/{cat}/{m}.pcd")),
                &pcn_pcd(&pts),
            );
            list.push_str(&format!("{cat}/{m}\n"));
        }
        put(&root.join(format!("{split}.list")), list.as_bytes());
    }
    let train = Dataset::open(root, Split::Train).unwrap();
    assert_eq!(train.len(), 2);
    assert_eq!(train.up(), UpAxis::Y);
    assert_eq!(train.objects()[1].views, 8);
    assert_eq!(train.load(1, 7).unwrap().partial.len(), 27);
    assert!(train.views_of(0).unwrap().is_none());
    let val = Dataset::open(root, Split::Val).unwrap();
    assert_eq!(val.objects()[0].model, "3b9c905771244df7b6ed9420d56b12a9");
    let test = Dataset::open(root, Split::Test).unwrap();
    assert_eq!(test.objects()[0].views, 1);
    assert_eq!(test.load(0, 0).unwrap().complete.points, pts);

    // Without the .list files, the complete/ folder is the index.
    for s in ["train", "valid", "test"] {
        std::fs::remove_file(root.join(format!("{s}.list"))).unwrap();
    }
    assert_eq!(Dataset::open(root, Split::Val).unwrap().len(), 2);
    // A PoinTr-style PCN.json works too.
    let index = serde_json::json!([{
        "taxonomy_id": cat, "taxonomy_name": "airplane",
        "train": ["1a04e3eab45ca15dd86060f189eb133"], "val": [], "test": []
    }]);
    put(&root.join("PCN.json"), index.to_string().as_bytes());
    let train = Dataset::open(root, Split::Train).unwrap();
    assert_eq!(train.len(), 1);
    assert_eq!(train.categories()[0].taxonomy_name, "airplane");
}

#[test]
fn open_errors_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let err = Dataset::open(dir.path().join("nope"), Split::Train).unwrap_err();
    assert!(matches!(err, Error::Io { .. }), "{err}");
    put(&dir.path().join("train/complete/x/.keep"), b"");
    let err = Dataset::open(dir.path(), Split::Train).unwrap_err();
    assert!(err.to_string().contains("no objects"), "{err}");
    put(&dir.path().join("PCN.json"), b"{not json");
    let err = Dataset::open(dir.path(), Split::Train).unwrap_err();
    assert!(err.to_string().contains("PCN.json"), "{err}");
}

#[test]
fn loader_is_deterministic_and_covers_each_object_once() {
    let dir = tempfile::tempdir().unwrap();
    write_small(dir.path());
    let ds = Dataset::open(dir.path(), Split::Train).unwrap();
    let config = LoaderConfig {
        batch_size: 4,
        seed: 3,
        partial_points: Some(16),
        augment: Augment::TRAIN,
        ..LoaderConfig::default()
    };
    let loader = Loader::new(&ds, config.clone()).unwrap();
    assert_eq!(loader.batches_per_epoch(), 2);
    let a: Vec<Batch> = loader.epoch(0).map(|b| b.unwrap()).collect();
    let b: Vec<Batch> = loader.epoch(0).map(|b| b.unwrap()).collect();
    assert_eq!(a, b);
    assert_eq!(a[0].len(), 4);
    assert_eq!(a[1].len(), 2);
    let seen: HashSet<usize> = a
        .iter()
        .flat_map(|b| b.samples.iter().map(|s| s.object))
        .collect();
    assert_eq!(seen.len(), 6);
    let (flat, n) = a[0].stacked_partials().unwrap();
    assert_eq!((flat.len(), n), (4 * 16 * 3, 16));
    assert!(a[0].stacked_completes().is_ok());
    // Another epoch: another order or other views.
    let c: Vec<Batch> = loader.epoch(1).map(|b| b.unwrap()).collect();
    assert_ne!(a, c);
    // drop_last
    let l = Loader::new(
        &ds,
        LoaderConfig {
            drop_last: true,
            ..config.clone()
        },
    )
    .unwrap();
    assert_eq!(l.epoch(0).count(), 1);
    // All views: 6 objects × 3 views.
    let l = Loader::new(
        &ds,
        LoaderConfig {
            views: ViewChoice::All,
            ..config
        },
    )
    .unwrap();
    assert_eq!(l.order(0).len(), 18);
}

#[test]
fn samples_are_in_the_partial_frame_and_augmentation_is_rigid_plus_scale() {
    let dir = tempfile::tempdir().unwrap();
    write_small(dir.path());
    let ds = Dataset::open(dir.path(), Split::Train).unwrap();
    let plain = Loader::new(
        &ds,
        LoaderConfig {
            shuffle: false,
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    let s = plain.sample(0, 1, 0, 0).unwrap();
    let raw = ds.load(0, 1).unwrap();
    let n = Normalization::from_partial(&raw.partial.points).unwrap();
    assert_eq!(s.normalization, n);
    // Normalized partial: bounding-box centre at 0, half-diagonal 1.
    let (lo, hi) = crate::cloud::bounds(&s.partial).unwrap();
    let half_diag = (0..3).map(|d| (hi[d] - lo[d]).powi(2)).sum::<f32>().sqrt() / 2.0;
    assert!((half_diag - 1.0).abs() < 1e-5);
    assert!((0..3).all(|d| (lo[d] + hi[d]).abs() < 1e-5));
    // Mapping back recovers the file's points.
    let back = n.invert(s.complete[5]);
    assert!(back
        .iter()
        .zip(raw.complete.points[5])
        .all(|(a, b)| (a - b).abs() < 1e-5));

    let aug = Loader::new(
        &ds,
        LoaderConfig {
            augment: Augment {
                rotate_up: true,
                scale_jitter: 0.1,
            },
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    let t = aug.sample(0, 1, 0, 0).unwrap();
    // Distances scale by one common factor; the up coordinate only scales.
    let d = |a: Point3, b: Point3| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f32>().sqrt();
    let k = d(t.partial[0], t.complete[0]) / d(s.partial[0], s.complete[0]);
    assert!((0.9..=1.1).contains(&k));
    let k2 = d(t.partial[3], t.complete[9]) / d(s.partial[3], s.complete[9]);
    assert!((k - k2).abs() < 1e-4);
    assert!((t.complete[7][2] / s.complete[7][2] - k).abs() < 1e-4);
    assert_ne!(t.complete[7][0], s.complete[7][0]);
}

#[test]
fn corrupt_files_fail_the_batch_with_the_file_name() {
    let dir = tempfile::tempdir().unwrap();
    write_small(dir.path());
    let bad = dir.path().join("train/partial/mug/mug-train-0/01.pcd");
    std::fs::write(&bad, b"VERSION 0.7\nFIELDS x y z\n").unwrap();
    let ds = Dataset::open(dir.path(), Split::Train).unwrap();
    let loader = Loader::new(
        &ds,
        LoaderConfig {
            views: ViewChoice::Fixed(1),
            batch_size: 6,
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    let err = loader.epoch(0).next().unwrap().unwrap_err();
    assert!(err.to_string().contains("mug-train-0/01.pcd"), "{err}");
    assert!(Loader::new(
        &ds,
        LoaderConfig {
            batch_size: 0,
            ..LoaderConfig::default()
        }
    )
    .is_err());
}

#[test]
fn resample_is_exact_size_and_uses_only_input_points() {
    let pts: Vec<Point3> = (0..10).map(|i| [i as f32, 0.0, 0.0]).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let down = resample(&pts, 4, &mut rng);
    assert_eq!(down.len(), 4);
    let uniq: HashSet<u32> = down.iter().map(|p| p[0] as u32).collect();
    assert_eq!(uniq.len(), 4, "no repeats when downsampling");
    let up = resample(&pts, 25, &mut rng);
    assert_eq!(up.len(), 25);
    let uniq: HashSet<u32> = up.iter().map(|p| p[0] as u32).collect();
    assert_eq!(uniq.len(), 10, "every input point kept when upsampling");
    assert!(resample::<Point3>(&[], 5, &mut rng).is_empty());
}

mod make_plan {
    use super::super::make::{plan, MakeConfig, Origin, Source, SplitFractions};
    use super::super::Split;
    use crate::shapes::Category;

    fn procedural(per_category: usize) -> MakeConfig {
        MakeConfig {
            source: Source::Procedural {
                categories: vec![Category::Mug, Category::Chair],
                per_category,
            },
            ..MakeConfig::default()
        }
    }

    #[test]
    fn splits_objects_per_category_deterministically() {
        let jobs = plan(&procedural(20)).unwrap();
        assert_eq!(jobs.len(), 40);
        for cat in ["mug", "chair"] {
            let count = |s: Split| {
                jobs.iter()
                    .filter(|j| j.category == cat && j.split == s)
                    .count()
            };
            assert_eq!(
                (count(Split::Train), count(Split::Val), count(Split::Test)),
                (16, 2, 2)
            );
        }
        assert_eq!(jobs, plan(&procedural(20)).unwrap());
        let other = plan(&MakeConfig {
            seed: 9,
            ..procedural(20)
        })
        .unwrap();
        let tests = |j: &[super::super::make::Job]| -> Vec<String> {
            j.iter()
                .filter(|j| j.split == Split::Test)
                .map(|j| j.model.clone())
                .collect()
        };
        assert_ne!(tests(&jobs), tests(&other), "the seed chooses the split");
        // Distinct shape seeds per object.
        let seeds: std::collections::HashSet<u64> = jobs
            .iter()
            .map(|j| match j.origin {
                Origin::Procedural(_, s) => s,
                Origin::File(_) => unreachable!(),
            })
            .collect();
        assert_eq!(seeds.len(), 40);
    }

    #[test]
    fn small_categories_still_get_a_test_object() {
        let jobs = plan(&procedural(3)).unwrap();
        for cat in ["mug", "chair"] {
            let splits: Vec<Split> = jobs
                .iter()
                .filter(|j| j.category == cat)
                .map(|j| j.split)
                .collect();
            assert!(splits.contains(&Split::Train));
            assert!(splits.contains(&Split::Val));
            assert!(splits.contains(&Split::Test));
        }
        // One object per category goes to train.
        assert!(plan(&procedural(1))
            .unwrap()
            .iter()
            .all(|j| j.split == Split::Train));
    }

    #[test]
    fn a_whole_source_can_be_one_split() {
        // A recipe that assigns objects to splits by name makes each group its own run.
        for (val, test, want) in [(1.0, 0.0, Split::Val), (0.0, 1.0, Split::Test)] {
            let jobs = plan(&MakeConfig {
                fractions: SplitFractions { val, test },
                ..procedural(5)
            })
            .unwrap();
            assert!(!jobs.is_empty());
            assert!(
                jobs.iter().all(|j| j.split == want),
                "val {val}, test {test}"
            );
        }
        let halves = plan(&MakeConfig {
            fractions: SplitFractions {
                val: 0.5,
                test: 0.5,
            },
            ..procedural(10)
        })
        .unwrap();
        assert!(halves.iter().all(|j| j.split != Split::Train));
        assert!(halves.iter().any(|j| j.split == Split::Val));
    }

    #[test]
    fn rejects_bad_fractions_and_empty_sources() {
        let bad = MakeConfig {
            fractions: SplitFractions {
                val: 0.6,
                test: 0.5,
            },
            ..procedural(10)
        };
        assert!(plan(&bad).is_err());
        let negative = MakeConfig {
            fractions: SplitFractions {
                val: -0.1,
                test: 0.1,
            },
            ..procedural(10)
        };
        assert!(plan(&negative).is_err());
        assert!(plan(&procedural(0)).is_err());
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("notes.txt"), b"not a mesh").unwrap();
        let err = plan(&MakeConfig {
            source: Source::Meshes {
                dir: dir.path().to_owned(),
            },
            ..MakeConfig::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("no mesh files"), "{err}");
    }
}

mod mixed_protocol {
    #![allow(clippy::unwrap_used)]
    use super::super::layout::{ViewsFile, VIEWS_FILE};
    use super::super::make::{
        make_dataset, MakeConfig, Protocol, Source, SplitFractions, ViewProtocol,
    };
    use crate::shapes::Category;

    fn config() -> MakeConfig {
        MakeConfig {
            source: Source::Procedural {
                categories: vec![Category::Mug, Category::Table],
                per_category: 3,
            },
            complete_points: 512,
            views: 6,
            protocol: Protocol::Mixed,
            ..MakeConfig::default()
        }
    }

    fn all_views(dir: &std::path::Path) -> Vec<(String, ViewsFile)> {
        let mut out = Vec::new();
        for entry in walk(dir) {
            if entry.file_name().is_some_and(|n| n == VIEWS_FILE) {
                let v: ViewsFile = serde_json::from_slice(&std::fs::read(&entry).unwrap()).unwrap();
                out.push((entry.display().to_string(), v));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
        out
    }

    #[test]
    fn an_object_never_lands_in_two_splits() {
        let dir = tempfile::tempdir().unwrap();
        let one = |val: f64| MakeConfig {
            source: Source::Procedural {
                categories: vec![Category::Mug],
                per_category: 1,
            },
            fractions: SplitFractions { val, test: 0.0 },
            ..config()
        };
        let first = make_dataset(&one(0.0), dir.path(), &|_, _| {}).unwrap();
        assert_eq!(first.written, [1, 0, 0]);
        // The same object asked for in validation: refused, the training copy kept.
        let second = make_dataset(&one(1.0), dir.path(), &|_, _| {}).unwrap();
        assert_eq!(second.written, [0, 0, 0]);
        assert_eq!(second.failed.len(), 1, "{:?}", second.failed);
        let (name, why) = &second.failed[0];
        assert_eq!(name, "mug/mug-00000");
        assert!(why.contains("already in the train split"), "{why}");
        let index = std::fs::read_to_string(dir.path().join("val.list")).unwrap();
        assert!(index.trim().is_empty(), "{index:?}");
    }

    #[test]
    fn every_view_draws_and_records_its_own_camera_deterministically() {
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        let summary = make_dataset(&config(), a.path(), &|_, _| {}).unwrap();
        assert!(summary.failed.is_empty(), "{:?}", summary.failed);
        make_dataset(&config(), b.path(), &|_, _| {}).unwrap();
        let (va, vb) = (all_views(a.path()), all_views(b.path()));
        assert_eq!(va.len(), 6);
        let mut resolutions = std::collections::BTreeSet::new();
        let mut noises = std::collections::BTreeSet::new();
        let mut ratios = Vec::new();
        for ((_, fa), (_, fb)) in va.iter().zip(&vb) {
            assert_eq!(fa.intrinsics, None, "mixed views have no shared camera");
            for (ra, rb) in fa.views.iter().zip(&fb.views) {
                assert_eq!(ra, rb, "same seed, same views");
                assert!(ra.points >= config().min_view_points);
                let p: ViewProtocol = serde_json::from_value(ra.protocol.clone().unwrap()).unwrap();
                // The box centre's bounding sphere has radius ≤ diagonal / 2, so the
                // 1.05 r floor never lifts the drawn distance.
                assert!(
                    (0.6 - 1e-9..=4.0 + 1e-9).contains(&p.distance_over_diagonal),
                    "{p:?}"
                );
                assert!(p.keep > 0.0 && p.keep <= 1.0 && (0.0..0.08).contains(&p.table_cut));
                resolutions.insert(p.resolution);
                noises.insert(p.noise.clone());
                ratios.push(p.distance_over_diagonal);
            }
        }
        // 36 views cover the spread, not one camera.
        assert!(resolutions.len() >= 2, "{resolutions:?}");
        assert!(noises.len() >= 2, "{noises:?}");
        let (lo, hi) = ratios
            .iter()
            .fold((f64::MAX, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
        assert!(lo < 1.2 && hi > 2.0, "distances {lo}..{hi}");
    }
}

#[test]
fn repeat_shows_a_category_several_times_in_distinct_views() {
    let dir = tempfile::tempdir().unwrap();
    write_small(dir.path());
    let ds = Dataset::open(dir.path(), Split::Train).unwrap();
    let base = LoaderConfig {
        batch_size: 4,
        seed: 5,
        ..LoaderConfig::default()
    };
    let plain = Loader::new(&ds, base.clone()).unwrap();
    let config = LoaderConfig {
        repeat: [("mug".to_string(), 5)].into(),
        ..base.clone()
    };
    let loader = Loader::new(&ds, config.clone()).unwrap();
    for epoch in 0..4 {
        let order = loader.order(epoch);
        assert_eq!(order, loader.order(epoch), "deterministic");
        // 3 bottles once, 3 mugs 5 times: 18 samples.
        assert_eq!(order.len(), 3 + 3 * 5);
        for (i, o) in ds.objects().iter().enumerate() {
            let views: Vec<usize> = order.iter().filter(|p| p.0 == i).map(|p| p.1).collect();
            if ds.category_of(i) == "mug" {
                // 3 views: each once in the first 3 draws, and no view a third time in 5.
                assert_eq!(views.len(), 5);
                let mut counts = [0usize; 3];
                views.iter().for_each(|&v| counts[v] += 1);
                assert!(counts.iter().all(|&c| (1..=2).contains(&c)), "{counts:?}");
            } else {
                assert_eq!(views.len(), 1);
                assert!(views[0] < o.views);
            }
        }
    }
    assert_eq!(loader.batches_per_epoch(), 5);
    // Without repeat the order is what it always was (runs resume bit for bit).
    let explicit_one = Loader::new(
        &ds,
        LoaderConfig {
            repeat: [("mug".to_string(), 1)].into(),
            ..base.clone()
        },
    )
    .unwrap();
    assert_eq!(explicit_one.order(2), plain.order(2));
    // A category the data lacks, or a count of 0, is refused with its name.
    for (name, times, what) in [
        ("plate", 2, "no category \"plate\""),
        ("mug", 0, "at least 1"),
    ] {
        let err = Loader::new(
            &ds,
            LoaderConfig {
                repeat: [(name.to_string(), times)].into(),
                ..base.clone()
            },
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains(what), "{err}");
    }
}

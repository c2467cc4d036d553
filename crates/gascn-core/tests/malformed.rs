//! Every file in `tests/data/malformed/` must be rejected with an error that names it, without
//! a panic; some must fail with a particular kind of error.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use gascn_core::io::read_point_cloud;
use gascn_core::Error;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/malformed")
}

fn corpus() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus_dir())
        .expect("tests/data/malformed exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            p.is_file() && name != "make_corpus.py" && name != "README.md"
        })
        .collect();
    files.sort();
    files
}

#[test]
fn every_malformed_file_is_an_error_naming_it() {
    let files = corpus();
    assert!(
        files.len() >= 20,
        "the corpus has only {} files; run make_corpus.py",
        files.len()
    );
    let mut failures = Vec::new();
    for path in &files {
        let name = path
            .file_name()
            .expect("file name")
            .to_string_lossy()
            .into_owned();
        match catch_unwind(AssertUnwindSafe(|| read_point_cloud(path))) {
            Err(_) => failures.push(format!("{name}: PANICKED")),
            Ok(Ok(cloud)) => failures.push(format!(
                "{name}: read {} points, expected an error",
                cloud.len()
            )),
            Ok(Err(e)) if !e.to_string().contains(&name) => {
                failures.push(format!("{name}: the message does not name the file: {e}"));
            }
            Ok(Err(_)) => {}
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Format,
    Unsupported,
    Empty,
    NonFinite,
}

fn kind(e: &Error) -> Option<Kind> {
    Some(match e {
        Error::Format { .. } => Kind::Format,
        Error::Unsupported { .. } => Kind::Unsupported,
        Error::EmptyCloud { .. } => Kind::Empty,
        Error::NonFinite { .. } => Kind::NonFinite,
        _ => return None,
    })
}

#[test]
fn named_files_fail_with_the_right_kind() {
    use Kind::*;
    // (file, kind, a phrase the message must contain)
    let table: &[(&str, Kind, &str)] = &[
        ("ply_empty.ply", Format, "magic"),
        ("ply_bad_magic.ply", Format, "not a PLY file"),
        ("ply_truncated_binary.ply", Format, "truncated"),
        ("ply_huge_count_binary.ply", Format, "truncated"),
        ("ply_huge_count_ascii.ply", Format, "truncated"),
        ("ply_count_overflows_u64.ply", Format, "too large"),
        ("ply_propertyless_element.ply", Format, "truncated"),
        ("ply_missing_z.ply", Format, "`z`"),
        ("ply_no_vertex_element.ply", Format, "vertex"),
        ("ply_unknown_type.ply", Unsupported, "float16"),
        ("ply_inf_ascii.ply", NonFinite, "point 1"),
        ("ply_nan_binary.ply", NonFinite, "point 1"),
        ("ply_zero_points.ply", Empty, "empty"),
        ("ply_face_list_overrun.ply", Format, "truncated"),
        ("pcd_empty.pcd", Format, "empty"),
        ("pcd_bad_magic.pcd", Format, "not a PCD file"),
        ("pcd_truncated_binary.pcd", Format, "truncated"),
        ("pcd_huge_points.pcd", Format, "truncated"),
        ("pcd_missing_z.pcd", Format, "`z`"),
        ("pcd_nan_ascii.pcd", NonFinite, "point 1"),
        ("pcd_zero_points.pcd", Empty, "empty"),
        ("pcd_unsupported_type.pcd", Unsupported, "TYPE X"),
        ("pcd_unsupported_size.pcd", Unsupported, "SIZE 2"),
        ("pcd_unknown_data.pcd", Unsupported, "binary_lz4"),
        ("pcd_lzf_uncompressed_size_lies.pcd", Format, "uncompressed"),
        ("pcd_lzf_compressed_size_lies.pcd", Format, "truncated"),
        ("pcd_lzf_bad_backref.pcd", Format, "back-reference"),
        ("npy_shape_n2.npy", Unsupported, "[4, 2]"),
        ("npy_dtype_int8.npy", Unsupported, "|i1"),
        ("npy_dtype_structured.npy", Unsupported, "structured"),
        ("npy_truncated.npy", Format, "truncated"),
        ("npy_shape_lies.npy", Format, "truncated"),
        ("npy_header_len_lies.npy", Format, "header"),
        ("npy_nan.npy", NonFinite, "point 1"),
        ("npy_inf_from_f8.npy", NonFinite, "point 1"),
        ("npy_zero_rows.npy", Empty, "empty"),
        ("xyz_empty.xyz", Empty, "empty"),
        ("xyz_comments_only.xyz", Empty, "empty"),
        ("xyz_wrong_column_count.xyz", Format, "line 3"),
        ("xyz_non_number.xyz", Format, "`five`"),
        ("xyz_non_utf8.xyz", Format, "line 2"),
        ("xyz_nan.xyz", NonFinite, "point 1"),
    ];
    let mut failures = Vec::new();
    for &(name, want, phrase) in table {
        let path = corpus_dir().join(name);
        assert!(
            path.is_file(),
            "{name} is missing from the corpus; run make_corpus.py"
        );
        match read_point_cloud(&path) {
            Ok(_) => failures.push(format!("{name}: no error")),
            Err(e) => {
                let msg = e.to_string();
                if kind(&e) != Some(want) || !msg.contains(phrase) {
                    failures.push(format!(
                        "{name}: expected {want:?} containing {phrase:?}, got {e:?}: {msg}"
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

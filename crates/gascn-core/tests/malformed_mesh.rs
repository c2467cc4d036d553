//! Every file in `tests/data/malformed_mesh/` must be rejected by the mesh readers with an error
//! that names it and contains the phrase `expected.txt` lists for it, without a panic.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use gascn_core::mesh::read_mesh;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/malformed_mesh")
}

/// `expected.txt`: file name → phrase its error message must contain.
fn expected() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(corpus_dir().join("expected.txt"))
        .expect("tests/data/malformed_mesh/expected.txt exists; run make_corpus.py");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (name, phrase) = l.split_once('\t').expect("NAME<TAB>PHRASE");
            (name.to_owned(), phrase.to_owned())
        })
        .collect()
}

fn corpus() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus_dir())
        .expect("tests/data/malformed_mesh exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            p.is_file() && !["make_corpus.py", "expected.txt", "README.md"].contains(&name.as_str())
        })
        .collect();
    files.sort();
    files
}

#[test]
fn every_malformed_mesh_is_an_error_naming_it_and_its_problem() {
    let files = corpus();
    let expected = expected();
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
        // Files the fuzzer saved have no phrase: any error naming them will do.
        let phrase = expected.get(&name).map_or("", String::as_str);
        if phrase.is_empty() && !name.starts_with("fuzz-found-") {
            failures.push(format!("{name}: not listed in expected.txt"));
            continue;
        }
        match catch_unwind(AssertUnwindSafe(|| read_mesh(path))) {
            Err(_) => failures.push(format!("{name}: PANICKED")),
            Ok(Ok(mesh)) => failures.push(format!(
                "{name}: read {} triangles, expected an error",
                mesh.len()
            )),
            Ok(Err(e)) => {
                let msg = e.to_string();
                // Visible with `--nocapture`: reviewing the messages is part of the point.
                eprintln!("{msg}");
                if !msg.contains(&name) || !msg.contains(phrase) {
                    failures.push(format!(
                        "{name}: expected a message naming the file and containing {phrase:?}, \
                         got: {msg}"
                    ));
                }
            }
        }
    }
    for name in expected.keys() {
        if !files
            .iter()
            .any(|p| p.file_name().is_some_and(|n| n == name.as_str()))
        {
            failures.push(format!(
                "{name}: listed in expected.txt but missing; run make_corpus.py"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

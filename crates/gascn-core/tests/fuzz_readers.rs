//! A bounded, deterministic mutation fuzzer for the point-cloud readers, for the stable
//! toolchain (cargo-fuzz's libFuzzer targets in `fuzz/` need nightly).
//!
//! Seeds are the malformed corpus (`tests/data/malformed/`) plus valid files of every encoding.
//! Each iteration stacks one to three mutations (bit flips, truncation, byte insertion and
//! deletion, chunk duplication, edits of header numbers, swaps of header keywords) and asserts
//! that the reader returns, `Ok` or `Err`, without panicking.
//!
//! - `GASCN_FUZZ_ITERS=N`: iterations per reader (default 50 000, about a second in all).
//! - `GASCN_FUZZ_SEED=S`: a different RNG seed (default fixed, so CI runs are reproducible).
//! - `GASCN_FUZZ_SAVE=1`: save each panicking input as
//!   `tests/data/malformed/fuzz-found-<hash>.<ext>`, where the malformed-corpus test then keeps
//!   checking it (delete it there if, once fixed, it turns out to be a valid file).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use gascn_core::io::{
    read_point_cloud_bytes, write_point_cloud_as, Format, PcdEncoding, PlyEncoding,
};
use gascn_core::PointCloud;

/// SplitMix64: tiny, seedable, and stable across dependency versions.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

const NUMBERS: &[&str] = &[
    "0",
    "1",
    "2",
    "3",
    "7",
    "8",
    "255",
    "65535",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999",
    "-1",
    "1e39",
    "nan",
    "",
];

const WORDS: &[&str] = &[
    "ascii",
    "binary",
    "binary_compressed",
    "binary_little_endian",
    "binary_big_endian",
    "float",
    "double",
    "uchar",
    "int",
    "list uchar int",
    "list int float",
    "vertex",
    "face",
    "x",
    "z",
    "F",
    "U",
    "I",
    "rgb",
    "normal_x",
    "end_header",
    "DATA",
    "POINTS",
    "<f4",
    ">f8",
    "|i1",
    "True",
    "(",
    ")",
    ",",
    "\n",
    "#",
];

/// Byte ranges of the ASCII digit runs and words in the first `limit` bytes.
fn tokens(data: &[u8], limit: usize, digits: bool) -> Vec<(usize, usize)> {
    let end = data.len().min(limit);
    let is_tok = |b: u8| {
        if digits {
            b.is_ascii_digit()
        } else {
            b.is_ascii_alphanumeric() || b == b'_'
        }
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < end {
        if is_tok(data[i]) {
            let start = i;
            while i < end && is_tok(data[i]) {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    let mut data = seed.to_vec();
    for _ in 0..=rng.below(3) {
        let len = data.len();
        match rng.below(9) {
            0 if len > 0 => {
                for _ in 0..=rng.below(8) {
                    let i = rng.below(len);
                    data[i] ^= 1 << rng.below(8);
                }
            }
            1 if len > 0 => {
                let i = rng.below(len);
                data[i] = *rng.pick(&[0u8, 0xff, 0x7f, 0x80, b'\n', b' ', b'-', b'9']);
            }
            2 => data.truncate(rng.below(len + 1)),
            3 => {
                let at = rng.below(len + 1);
                let n = 1 + rng.below(16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                data.splice(at..at, bytes);
            }
            4 if len > 0 => {
                let at = rng.below(len);
                let n = (1 + rng.below(32)).min(len - at);
                data.drain(at..at + n);
            }
            5 if len > 0 => {
                let at = rng.below(len);
                let n = (1 + rng.below(256)).min(len - at);
                let chunk = data[at..at + n].to_vec();
                let to = rng.below(data.len() + 1);
                data.splice(to..to, chunk);
            }
            6 | 7 => {
                // Header numbers: counts, sizes, widths, shapes.
                let toks = tokens(&data, 1024, true);
                if !toks.is_empty() {
                    let (s, e) = *rng.pick(&toks);
                    let original: u64 = std::str::from_utf8(&data[s..e])
                        .ok()
                        .and_then(|t| t.parse().ok())
                        .unwrap_or(0);
                    let new = match rng.below(4) {
                        0 => original.wrapping_add(1).to_string(),
                        1 => original.saturating_sub(1).to_string(),
                        2 => (rng.next() % 100_000).to_string(),
                        _ => (*rng.pick(NUMBERS)).to_owned(),
                    };
                    data.splice(s..e, new.into_bytes());
                }
            }
            _ => {
                // Header keywords and types.
                let toks = tokens(&data, 1024, false);
                if !toks.is_empty() {
                    let (s, e) = *rng.pick(&toks);
                    data.splice(s..e, rng.pick(WORDS).bytes());
                }
            }
        }
    }
    data
}

fn ext(format: Format) -> &'static str {
    match format {
        Format::Ply(_) => "ply",
        Format::Pcd(_) => "pcd",
        Format::Npy => "npy",
        Format::Xyz => "xyz",
    }
}

/// Valid files of every encoding the writers produce, plus hand-made layouts they do not.
fn valid_seeds(format: Format) -> Vec<Vec<u8>> {
    let dir = tempfile::tempdir().expect("tempdir");
    let encodings: Vec<Format> = match format {
        Format::Ply(_) => vec![
            PlyEncoding::Ascii,
            PlyEncoding::BinaryLittleEndian,
            PlyEncoding::BinaryBigEndian,
        ]
        .into_iter()
        .map(Format::Ply)
        .collect(),
        Format::Pcd(_) => vec![
            PcdEncoding::Ascii,
            PcdEncoding::Binary,
            PcdEncoding::BinaryCompressed,
        ]
        .into_iter()
        .map(Format::Pcd)
        .collect(),
        f => vec![f],
    };
    let n = 12;
    let points: Vec<[f32; 3]> = (0..n)
        .map(|i| [i as f32 * 0.5, 1.0 - i as f32, (i * i) as f32 * 0.01])
        .collect();
    let normals: Vec<[f32; 3]> = (0..n)
        .map(|i| [0.0, (i as f32).sin(), (i as f32).cos()])
        .collect();
    let colors: Vec<[u8; 3]> = (0..n).map(|i| [i as u8 * 20, 128, 255 - i as u8]).collect();
    let clouds = [
        PointCloud::from_points(points.clone()),
        PointCloud::new(points.clone(), Some(normals), Some(colors)).expect("lengths match"),
    ];
    let mut seeds = Vec::new();
    for f in encodings {
        for (k, cloud) in clouds.iter().enumerate() {
            let path = dir.path().join(format!("seed-{}-{k}.{}", f.name(), ext(f)));
            write_point_cloud_as(&path, cloud, f).expect("write seed");
            seeds.push(std::fs::read(&path).expect("read seed"));
        }
    }
    match format {
        Format::Ply(_) => {
            seeds.push(
                b"ply\nformat ascii 1.0\nelement cam 1\nproperty list uchar float k\nelement vertex 2\n\
                  property double x\nproperty int y\nproperty float z\nproperty float red\n\
                  property float green\nproperty float blue\nelement face 1\n\
                  property list uchar int vertex_indices\nend_header\n2 0.5 1\n1 2 3 0 0.5 1\n4 5 6 1 1 1\n3 0 1 1\n"
                    .to_vec(),
            );
            let mut b = b"ply\nformat binary_little_endian 1.0\nelement cam 1\nproperty list uchar short k\n\
                          element vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
                          property list uchar int extra\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                .to_vec();
            b.extend([2, 1, 0, 2, 0]);
            for v in [1f32, 2.0, 3.0] {
                b.extend(v.to_le_bytes());
            }
            b.extend([1, 9, 0, 0, 0]);
            for v in [4f32, 5.0, 6.0] {
                b.extend(v.to_le_bytes());
            }
            b.push(0);
            b.extend([3, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]);
            seeds.push(b);
        }
        Format::Pcd(_) => {
            let mut b = b"# .PCD v0.7\nVERSION .7\nFIELDS x y z _ rgb intensity\nSIZE 4 4 4 1 4 8\nTYPE F F F U U F\n\
                          COUNT 1 1 1 4 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary\n"
                .to_vec();
            b.extend(std::iter::repeat_n(7u8, 2 * 32));
            seeds.push(b);
        }
        Format::Npy => {
            // Fortran order and float64, as numpy writes them.
            let mut dict = "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }".to_owned();
            while !(10 + dict.len() + 1).is_multiple_of(64) {
                dict.push(' ');
            }
            dict.push('\n');
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend((dict.len() as u16).to_le_bytes());
            b.extend(dict.as_bytes());
            for v in [1f64, 2.0, 3.0, 4.0, 5.0, 6.0] {
                b.extend(v.to_le_bytes());
            }
            seeds.push(b);
        }
        Format::Xyz => seeds.push(b"# c\n1,2,3\n\n4 5 6 # x\n\t7 8 9\r\n".to_vec()),
    }
    seeds
}

/// Malformed-corpus files this reader is meant for (by extension).
fn corpus_seeds(format: Format) -> Vec<Vec<u8>> {
    let dir = repo().join("tests/data/malformed");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/data/malformed exists")
        .map(|e| e.expect("entry").path())
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| match format {
                    Format::Xyz => matches!(e, "xyz" | "txt" | "pts"),
                    f => e == ext(f),
                })
        })
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read(p).expect("corpus file"))
        .collect()
}

fn fuzz(format: Format, stream: u64) {
    let iters = env_number("GASCN_FUZZ_ITERS", 50_000);
    let seed = env_number("GASCN_FUZZ_SEED", 0x6a5c_0001);
    let save = std::env::var("GASCN_FUZZ_SAVE").is_ok_and(|v| v == "1");
    let name = PathBuf::from(format!("fuzz-input.{}", ext(format)));
    let mut seeds = valid_seeds(format);
    // The valid seeds must read, or the fuzzer would only be exploring error paths.
    for (k, s) in seeds.iter().enumerate() {
        if let Err(e) = read_point_cloud_bytes(s, format, &name) {
            panic!("valid seed {k} for {} is rejected: {e}", ext(format));
        }
    }
    seeds.extend(corpus_seeds(format));
    let mut rng = Rng(seed ^ stream.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    let mut panics = Vec::new();
    let (mut ok, mut err) = (0u64, 0u64);
    for i in 0..iters {
        let base = rng.pick(&seeds).clone();
        let input = mutate(&mut rng, &base);
        match catch_unwind(AssertUnwindSafe(|| {
            read_point_cloud_bytes(&input, format, &name)
        })) {
            Ok(Ok(cloud)) => {
                ok += 1;
                // A reader's Ok is a usable cloud.
                assert!(!cloud.is_empty(), "iteration {i}: Ok with no points");
                assert!(
                    cloud.points.iter().flatten().all(|c| c.is_finite()),
                    "iteration {i}: non-finite Ok"
                );
                assert!(cloud
                    .normals
                    .as_ref()
                    .is_none_or(|n| n.len() == cloud.len()));
                assert!(cloud.colors.as_ref().is_none_or(|c| c.len() == cloud.len()));
            }
            Ok(Err(e)) => {
                err += 1;
                assert!(
                    e.to_string().contains("fuzz-input"),
                    "iteration {i}: message without the file name: {e}"
                );
            }
            Err(_) => {
                let hash = fnv1a(&input);
                let file = format!("fuzz-found-{hash:016x}.{}", ext(format));
                if save {
                    let path = repo().join("tests/data/malformed").join(&file);
                    std::fs::write(&path, &input).expect("save the panicking input");
                }
                panics.push(format!("iteration {i}: {file} ({} bytes)", input.len()));
            }
        }
    }
    eprintln!(
        "{}: {iters} inputs, {ok} read, {err} rejected, {} panics",
        ext(format),
        panics.len()
    );
    assert!(
        panics.is_empty(),
        "the {} reader panicked on {} inputs (rerun with GASCN_FUZZ_SAVE=1 to save them):\n{}",
        ext(format),
        panics.len(),
        panics.join("\n")
    );
}

#[test]
fn fuzz_ply_reader() {
    fuzz(Format::Ply(PlyEncoding::BinaryLittleEndian), 1);
}

#[test]
fn fuzz_pcd_reader() {
    fuzz(Format::Pcd(PcdEncoding::Binary), 2);
}

#[test]
fn fuzz_npy_reader() {
    fuzz(Format::Npy, 3);
}

#[test]
fn fuzz_xyz_reader() {
    fuzz(Format::Xyz, 4);
}

//! The mutation machinery the stable-toolchain fuzzers share (`tests/fuzz_readers.rs` for the
//! point-cloud readers, `tests/fuzz_mesh_readers.rs` for the mesh readers): a seedable RNG,
//! mutation operators, the environment knobs and the fuzz loop.
//!
//! - `GASCN_FUZZ_ITERS=N`: iterations per reader (default 50 000).
//! - `GASCN_FUZZ_SEED=S`: a different RNG seed (default fixed, so CI runs are reproducible).
//! - `GASCN_FUZZ_SAVE=1`: save each panicking input as `fuzz-found-<hash>.<ext>` in the
//!   reader's malformed corpus, where the corpus test then keeps checking it.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// SplitMix64: tiny, seedable, and stable across dependency versions.
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

pub fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub const NUMBERS: &[&str] = &[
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

/// Header keywords and types of the point-cloud formats (and PLY meshes).
pub const WORDS: &[&str] = &[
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
pub fn tokens(data: &[u8], limit: usize, digits: bool) -> Vec<(usize, usize)> {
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

/// One to three stacked mutations of `seed`: bit flips, byte overwrites, truncation, random
/// insertions, deletions, chunk duplication, edits of numbers and swaps of words (drawn from
/// [`WORDS`] and then `extra_words`) in the first 1024 bytes.
pub fn mutate(rng: &mut Rng, seed: &[u8], extra_words: &[&str]) -> Vec<u8> {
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
                // Header numbers: counts, sizes, widths, shapes, indices.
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
                // Header keywords and types. With no extra words this is `rng.pick(WORDS)`.
                let toks = tokens(&data, 1024, false);
                if !toks.is_empty() {
                    let (s, e) = *rng.pick(&toks);
                    let k = rng.below(WORDS.len() + extra_words.len());
                    let word = WORDS
                        .get(k)
                        .unwrap_or_else(|| &extra_words[k - WORDS.len()]);
                    data.splice(s..e, word.bytes());
                }
            }
        }
    }
    data
}

/// The files in `dir` whose extension `keep` accepts, sorted by name, as seeds.
pub fn corpus_seeds(dir: &Path, keep: impl Fn(&str) -> bool) -> Vec<Vec<u8>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{} exists: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.is_file() && p.extension().and_then(|e| e.to_str()).is_some_and(&keep))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read(p).expect("corpus file"))
        .collect()
}

/// One reader to fuzz.
pub struct Fuzz<'a> {
    /// Name used in messages (`ply`, `mesh obj`, ...).
    pub label: &'a str,
    /// Extension of the file name handed to the reader (`fuzz-input.<ext>`) and of saved inputs.
    pub ext: &'a str,
    /// Mixed into the RNG seed so that readers fuzzed with the same seed draw different inputs.
    pub stream: u64,
    /// Valid files, each of which the reader must accept.
    pub valid: Vec<Vec<u8>>,
    /// Further seeds (the malformed corpus), accepted or not.
    pub corpus: Vec<Vec<u8>>,
    /// Words the keyword mutation draws on top of [`WORDS`].
    pub extra_words: &'a [&'a str],
    /// Where `GASCN_FUZZ_SAVE=1` writes panicking inputs.
    pub save_dir: PathBuf,
}

impl Fuzz<'_> {
    /// The file name readers get: error messages must contain it.
    pub fn name(&self) -> PathBuf {
        PathBuf::from(format!("fuzz-input.{}", self.ext))
    }

    /// Runs `GASCN_FUZZ_ITERS` mutated inputs through `read`, asserting that it never panics,
    /// that each `Ok` passes `check`, and that each `Err` message names the file.
    pub fn run<T, E: std::fmt::Display>(
        self,
        read: impl Fn(&[u8], &Path) -> Result<T, E>,
        check: impl Fn(&T) -> Result<(), String>,
    ) {
        let iters = env_number("GASCN_FUZZ_ITERS", 50_000);
        let seed = env_number("GASCN_FUZZ_SEED", 0x6a5c_0001);
        let save = std::env::var("GASCN_FUZZ_SAVE").is_ok_and(|v| v == "1");
        let name = self.name();
        // The valid seeds must read, or the fuzzer would only be exploring error paths.
        for (k, s) in self.valid.iter().enumerate() {
            match read(s, &name) {
                Ok(v) => {
                    if let Err(why) = check(&v) {
                        panic!("valid seed {k} for {} reads wrongly: {why}", self.label);
                    }
                }
                Err(e) => panic!("valid seed {k} for {} is rejected: {e}", self.label),
            }
        }
        let mut seeds = self.valid;
        seeds.extend(self.corpus);
        let mut rng = Rng(seed ^ self.stream.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let mut failures = Vec::new();
        let (mut ok, mut err) = (0u64, 0u64);
        let mut slowest = (Duration::ZERO, 0u64, 0usize);
        for i in 0..iters {
            let base = rng.pick(&seeds).clone();
            let input = mutate(&mut rng, &base, self.extra_words);
            let start = Instant::now();
            let result = catch_unwind(AssertUnwindSafe(|| read(&input, &name)));
            let took = start.elapsed();
            if took > slowest.0 {
                slowest = (took, i, input.len());
            }
            match result {
                Ok(Ok(value)) => {
                    ok += 1;
                    // A reader's Ok is a usable value.
                    if let Err(why) = check(&value) {
                        failures.push(format!("iteration {i}: invalid Ok: {why}"));
                    }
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
                    let file = format!("fuzz-found-{hash:016x}.{}", self.ext);
                    if save {
                        let path = self.save_dir.join(&file);
                        std::fs::write(&path, &input).expect("save the panicking input");
                    }
                    failures.push(format!(
                        "iteration {i}: panic on {file} ({} bytes)",
                        input.len()
                    ));
                }
            }
        }
        eprintln!(
            "{}: {iters} inputs, {ok} read, {err} rejected, {} failures; slowest {:?} \
             (iteration {}, {} bytes)",
            self.label,
            failures.len(),
            slowest.0,
            slowest.1,
            slowest.2
        );
        assert!(
            failures.is_empty(),
            "the {} reader failed on {} inputs (rerun with GASCN_FUZZ_SAVE=1 to save the \
             panicking ones into {}):\n{}",
            self.label,
            failures.len(),
            self.save_dir.display(),
            failures.join("\n")
        );
    }
}

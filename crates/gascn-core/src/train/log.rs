//! The training log: `RUN_DIR/log.jsonl`, one JSON object per line, written by the training
//! loop and read back by tools (`gascn-cli plot`, notebooks, Rust users).
//!
//! Two kinds of record are defined, told apart by their `"kind"` key:
//!
//! ```text
//! {"kind":"step","epoch":0,"step":12,"loss":0.083,"coarse":0.05,"fine":0.06,"alpha":0.01,"lr":0.0001,"samples_per_s":14.2,"elapsed_s":31.5}
//! {"kind":"eval","epoch":0,"step":40,"split":"val","cd_l1":0.012,"cd_l2":0.0004,"f_score":0.61,"elapsed_s":40.1}
//! ```
//!
//! Readers ignore unknown keys and unknown kinds, so the format can grow without breaking them.
//! A `null` where a number is expected reads as NaN (that is how `serde_json` writes a
//! non-finite `f64`, e.g. the loss of a diverged run).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize};

use crate::error::{Error, Result};

/// Name of the log file inside a run folder.
pub const LOG_FILE: &str = "log.jsonl";

/// Name of the optional configuration file inside a run folder; its `"name"` labels the run.
pub const CONFIG_FILE: &str = "config.json";

/// The format name used in [`Error::Format`] for log files.
const FORMAT: &str = "JSONL";

/// Reads a number that may be written as `null` (a non-finite value) as NaN.
fn number_or_nan<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Reads an optional number; `null` reads as NaN, an absent key as `None`.
fn opt_number_or_nan<'de, D: Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<f64>, D::Error> {
    Ok(Some(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
}

/// One optimisation step (`"kind":"step"`): the training loss and its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// The epoch in progress, 1-based.
    pub epoch: u64,
    /// Global step number (counted across epochs).
    pub step: u64,
    /// Total loss of the step (Eq. 17).
    #[serde(deserialize_with = "number_or_nan")]
    pub loss: f64,
    /// Chamfer term of the coarse output.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub coarse: Option<f64>,
    /// Chamfer term of the fine output.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub fine: Option<f64>,
    /// Weight α of the fine term at this step.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub alpha: Option<f64>,
    /// Learning rate at this step.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub lr: Option<f64>,
    /// Throughput, training samples per second.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub samples_per_s: Option<f64>,
    /// Seconds since the run started.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub elapsed_s: Option<f64>,
}

/// One evaluation (`"kind":"eval"`) of the model on a split, with the paper's metrics in the
/// clouds' units (unscaled: CD-L1 is usually shown ×1e3, CD-L2 ×1e4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalRecord {
    /// The epoch just completed, 1-based.
    pub epoch: u64,
    /// Global step at which it ran.
    pub step: u64,
    /// The split evaluated (`"val"`, `"test"`, ...).
    pub split: String,
    /// Mean CD-L1 (Eq. 16 with unsquared distances, halved).
    #[serde(deserialize_with = "number_or_nan")]
    pub cd_l1: f64,
    /// Mean CD-L2 (squared distances, not halved).
    #[serde(deserialize_with = "number_or_nan")]
    pub cd_l2: f64,
    /// Mean F-score at the evaluation's threshold τ.
    #[serde(deserialize_with = "number_or_nan")]
    pub f_score: f64,
    /// With a weight average (`TrainConfig::ema`) the metrics above are the averaged
    /// weights'; this is the training weights' CD-L1 on the same objects.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub raw_cd_l1: Option<f64>,
    /// Objects evaluated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objects: Option<usize>,
    /// Seconds since the run started.
    #[serde(
        default,
        deserialize_with = "opt_number_or_nan",
        skip_serializing_if = "Option::is_none"
    )]
    pub elapsed_s: Option<f64>,
}

/// The records of one log file, in file order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunLog {
    /// Every `"step"` record.
    pub steps: Vec<StepRecord>,
    /// Every `"eval"` record, of any split.
    pub evals: Vec<EvalRecord>,
    /// The 1-based number of an unterminated, incomplete last line that was skipped (a run
    /// killed while writing it), so callers can warn; `None` when every line was read.
    pub truncated_line: Option<usize>,
}

impl RunLog {
    /// The evaluations of one split (e.g. `"val"`), in file order.
    pub fn evals_of<'a>(&'a self, split: &'a str) -> impl Iterator<Item = &'a EvalRecord> + 'a {
        self.evals.iter().filter(move |e| e.split == split)
    }
}

/// serde_json's message without its " at line L column C" suffix (each log line is parsed on
/// its own, so its line is always 1; the caller reports the file's line and the column).
fn message(e: &serde_json::Error) -> String {
    let text = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    text.strip_suffix(&suffix).unwrap_or(&text).to_string()
}

/// Parses one line into `log`; `Err` holds the problem, without the line number.
fn parse_line(bytes: &[u8], log: &mut RunLog) -> std::result::Result<(), (String, bool)> {
    let value: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| {
        let what = format!("column {}: {}", e.column(), message(&e));
        (what, e.is_eof())
    })?;
    let Some(object) = value.as_object() else {
        return Err(("expected a JSON object".to_string(), false));
    };
    let kind = match object.get("kind") {
        Some(serde_json::Value::String(k)) => k.as_str(),
        Some(_) => return Err(("\"kind\" is not a string".to_string(), false)),
        None => return Err(("no \"kind\" key".to_string(), false)),
    };
    let bad = |kind: &str, e: serde_json::Error| (format!("{kind} record: {}", message(&e)), false);
    match kind {
        "step" => log
            .steps
            .push(StepRecord::deserialize(&value).map_err(|e| bad(kind, e))?),
        "eval" => log
            .evals
            .push(EvalRecord::deserialize(&value).map_err(|e| bad(kind, e))?),
        // Kinds added later (checkpoints, notes, ...) are not ours to read.
        _ => {}
    }
    Ok(())
}

/// Parses the bytes of a log file; `path` only names it in errors.
///
/// # Errors
/// [`Error::Format`] (format `"JSONL"`) naming the 1-based line of the first malformed record.
/// An unterminated last line that ends mid-record is skipped, not an error (see
/// [`RunLog::truncated_line`]).
pub fn parse_log(bytes: &[u8], path: &Path) -> Result<RunLog> {
    let mut log = RunLog::default();
    let mut lines = bytes.split(|&b| b == b'\n').enumerate().peekable();
    while let Some((index, line)) = lines.next() {
        let number = index + 1;
        // The piece after the final '\n' is empty in a well-terminated file.
        let unterminated = lines.peek().is_none();
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        if let Err((problem, eof)) = parse_line(line, &mut log) {
            if unterminated && eof {
                log.truncated_line = Some(number);
                break;
            }
            return Err(Error::format(
                path,
                FORMAT,
                format!("line {number}: {problem}"),
            ));
        }
    }
    Ok(log)
}

/// Reads a training log (`RUN_DIR/log.jsonl`, see the [module docs](self)).
///
/// ```
/// use gascn_core::train::log::read_log;
///
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("log.jsonl");
/// std::fs::write(&path, concat!(
///     r#"{"kind":"step","epoch":0,"step":1,"loss":0.5}"#, "\n",
///     r#"{"kind":"eval","epoch":0,"step":1,"split":"val","cd_l1":0.01,"cd_l2":0.0002,"f_score":0.5}"#, "\n",
/// ))?;
/// let log = read_log(&path)?;
/// assert_eq!((log.steps.len(), log.evals.len()), (1, 1));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
/// [`Error::Io`] when the file cannot be read; [`Error::Format`] as [`parse_log`].
pub fn read_log(path: impl AsRef<Path>) -> Result<RunLog> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_log(&bytes, path)
}

/// The label of a run folder: the `"name"` in its `config.json` when there is one (and it is a
/// non-empty string), else the folder's own name.
///
/// # Errors
/// [`Error::Io`] when `config.json` exists but cannot be read; [`Error::Format`] (format
/// `"JSON"`) when it is not valid JSON.
pub fn run_label(run_dir: impl AsRef<Path>) -> Result<String> {
    let run_dir = run_dir.as_ref();
    let config: PathBuf = run_dir.join(CONFIG_FILE);
    match std::fs::read(&config) {
        Ok(bytes) => {
            let value: serde_json::Value = serde_json::from_slice(&bytes)
                .map_err(|e| Error::format(&config, "JSON", e.to_string()))?;
            if let Some(name) = value.get("name").and_then(|n| n.as_str()) {
                if !name.trim().is_empty() {
                    return Ok(name.to_string());
                }
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(Error::io(&config, e)),
    }
    // `..` or `/` have no file name; canonicalising gives the real folder's.
    let name = run_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .or_else(|| {
            std::fs::canonicalize(run_dir)
                .ok()
                .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        })
        .unwrap_or_else(|| run_dir.display().to_string());
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const STEP: &str = r#"{"kind":"step","epoch":0,"step":12,"loss":0.083,"coarse":0.05,"fine":0.06,"alpha":0.01,"lr":0.0001,"samples_per_s":14.2,"elapsed_s":31.5}"#;
    const EVAL: &str = r#"{"kind":"eval","epoch":0,"step":40,"split":"val","cd_l1":0.012,"cd_l2":0.0004,"f_score":0.61,"elapsed_s":40.1}"#;

    fn parse(text: &str) -> Result<RunLog> {
        parse_log(text.as_bytes(), Path::new("run/log.jsonl"))
    }

    fn format_problem(r: Result<RunLog>) -> String {
        match r {
            Err(Error::Format {
                path,
                format,
                problem,
            }) => {
                assert_eq!(path, Path::new("run/log.jsonl"));
                assert_eq!(format, "JSONL");
                problem
            }
            other => panic!("expected a format error, got {other:?}"),
        }
    }

    #[test]
    fn reads_the_contract_records() {
        let log = parse(&format!("{STEP}\n{EVAL}\n")).expect("valid log");
        assert_eq!(log.truncated_line, None);
        assert_eq!(
            log.steps,
            vec![StepRecord {
                epoch: 0,
                step: 12,
                loss: 0.083,
                coarse: Some(0.05),
                fine: Some(0.06),
                alpha: Some(0.01),
                lr: Some(0.0001),
                samples_per_s: Some(14.2),
                elapsed_s: Some(31.5),
            }]
        );
        assert_eq!(
            log.evals,
            vec![EvalRecord {
                epoch: 0,
                step: 40,
                split: "val".into(),
                cd_l1: 0.012,
                cd_l2: 0.0004,
                f_score: 0.61,
                raw_cd_l1: None,
                objects: None,
                elapsed_s: Some(40.1),
            }]
        );
        assert_eq!(log.evals_of("val").count(), 1);
        assert_eq!(log.evals_of("test").count(), 0);
    }

    #[test]
    fn records_round_trip_through_json() {
        let log = parse(&format!("{STEP}\n{EVAL}\n")).expect("valid log");
        let text = format!(
            "{}\n{}\n",
            serde_json::to_string(&log.steps[0]).expect("serialises"),
            serde_json::to_string(&log.evals[0]).expect("serialises"),
        );
        // The serialised records carry no "kind", so they are not log lines by themselves.
        assert!(parse(&text).is_err());
        let step: StepRecord =
            serde_json::from_str(&serde_json::to_string(&log.steps[0]).expect("serialises"))
                .expect("round trip");
        assert_eq!(step, log.steps[0]);
    }

    #[test]
    fn unknown_keys_and_kinds_are_ignored_blank_lines_and_crlf_too() {
        let text = format!(
            "{{\"kind\":\"checkpoint\",\"path\":\"x.safetensors\"}}\r\n\n   \n\
             {{\"kind\":\"step\",\"epoch\":1,\"step\":3,\"loss\":0.5,\"grad_norm\":2.0,\"extra\":{{\"a\":[1]}}}}\r\n\
             {EVAL}\n"
        );
        let log = parse(&text).expect("valid log");
        assert_eq!(log.steps.len(), 1);
        assert_eq!(log.steps[0].step, 3);
        assert_eq!(log.steps[0].coarse, None);
        assert_eq!(log.evals.len(), 1);
    }

    #[test]
    fn null_numbers_read_as_nan() {
        let log = parse("{\"kind\":\"step\",\"epoch\":0,\"step\":1,\"loss\":null,\"fine\":null}\n")
            .expect("valid log");
        assert!(log.steps[0].loss.is_nan());
        assert!(log.steps[0].fine.is_some_and(f64::is_nan));
    }

    #[test]
    fn a_malformed_line_names_its_line_number() {
        let p = format_problem(parse(&format!(
            "{STEP}\n{STEP}\n{{\"kind\":\"step\",oops}}\n{STEP}\n"
        )));
        assert!(p.starts_with("line 3: column"), "{p}");
        let p = format_problem(parse(&format!(
            "{STEP}\n{{\"kind\":\"step\",\"epoch\":0}}\n"
        )));
        assert!(p.starts_with("line 2: step record: missing field"), "{p}");
        let p = format_problem(parse(&format!("{STEP}\n[1,2]\n")));
        assert_eq!(p, "line 2: expected a JSON object");
        let p = format_problem(parse(&format!("{{\"epoch\":0}}\n{STEP}\n")));
        assert_eq!(p, "line 1: no \"kind\" key");
        let p = format_problem(parse(&format!(
            "{STEP}\n{{\"kind\":\"eval\",\"epoch\":0,\"step\":1,\"split\":\"val\",\"cd_l1\":\"x\",\"cd_l2\":0,\"f_score\":0}}\n"
        )));
        assert!(p.starts_with("line 2: eval record: invalid type"), "{p}");
        // The message carries the file's line, not serde_json's "line 1" of the lone line.
        assert!(!p.contains("at line 1"), "{p}");
    }

    #[test]
    fn a_truncated_last_line_is_skipped() {
        let cut = &EVAL[..EVAL.len() / 2];
        let log = parse(&format!("{STEP}\n{STEP}\n{cut}")).expect("truncated tail is fine");
        assert_eq!(log.steps.len(), 2);
        assert!(log.evals.is_empty());
        assert_eq!(log.truncated_line, Some(3));
        // A complete last line without its newline is read.
        let log = parse(&format!("{STEP}\n{EVAL}")).expect("valid log");
        assert_eq!((log.evals.len(), log.truncated_line), (1, None));
    }

    #[test]
    fn an_incomplete_line_that_is_not_last_is_an_error() {
        let cut = &STEP[..20];
        let p = format_problem(parse(&format!("{STEP}\n{cut}\n{STEP}\n")));
        assert!(p.starts_with("line 2:"), "{p}");
        // Terminated by a newline, so it was written whole: an error even when last.
        let p = format_problem(parse(&format!("{STEP}\n{cut}\n")));
        assert!(p.starts_with("line 2:"), "{p}");
        // Garbage (not an unfinished record) at the end is an error too.
        let p = format_problem(parse(&format!("{STEP}\nnot json")));
        assert!(p.starts_with("line 2:"), "{p}");
    }

    #[test]
    fn read_log_reports_missing_files_and_labels_runs() {
        let dir = tempfile::tempdir().expect("temp dir");
        let run = dir.path().join("gascn-small");
        std::fs::create_dir(&run).expect("mkdir");
        assert!(matches!(
            read_log(run.join(LOG_FILE)),
            Err(Error::Io { .. })
        ));
        assert_eq!(run_label(&run).expect("label"), "gascn-small");
        std::fs::write(
            run.join(CONFIG_FILE),
            r#"{"name":"GASCN w/o GAT","lr":1e-4}"#,
        )
        .expect("write");
        assert_eq!(run_label(&run).expect("label"), "GASCN w/o GAT");
        std::fs::write(run.join(CONFIG_FILE), r#"{"lr":1e-4}"#).expect("write");
        assert_eq!(run_label(&run).expect("label"), "gascn-small");
        std::fs::write(run.join(CONFIG_FILE), "{").expect("write");
        assert!(matches!(run_label(&run), Err(Error::Format { .. })));
    }
}

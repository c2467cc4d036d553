//! End-to-end tests of `gascn-cli train`.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::{cli, ok_json, spawn, Held};

fn dataset(dir: &Path) {
    let out = cli(&[
        "make-dataset",
        "--procedural",
        "--out",
        dir.to_str().unwrap(),
        "--per-category",
        "4",
        "--views",
        "2",
        "--points",
        "256",
        "--categories",
        "bottle,jar",
        "--split",
        "0.5,0.25,0.25",
        "--noise",
        "off",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

const TINY: &[&str] = &[
    "--preset",
    "tiny",
    "--batch",
    "2",
    "--partial-points",
    "64",
    "--device",
    "cpu",
    "--threads",
    "1",
    "--lr",
    "1e-3",
];

fn log(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("log.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).expect("every log line is JSON"))
        .collect()
}

fn steps_consistent(lines: &[serde_json::Value]) {
    let steps: Vec<u64> = lines
        .iter()
        .filter(|v| v["kind"] == "step")
        .map(|v| v["step"].as_u64().unwrap())
        .collect();
    assert_eq!(steps, (1..=steps.len() as u64).collect::<Vec<_>>());
}

#[test]
fn trains_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let mut args = vec!["train", "--data", d, "--out", r, "--epochs", "2", "--json"];
    args.extend_from_slice(TINY);
    let s = ok_json(&cli(&args));
    assert_eq!(s["epochs"], 2);
    assert_eq!(s["stopped"], false);
    for f in [
        "config.json",
        "log.jsonl",
        "last.safetensors",
        "best.safetensors",
    ] {
        assert!(run.join(f).is_file(), "{f}");
    }
    let lines = log(&run);
    steps_consistent(&lines);
    assert_eq!(lines.iter().filter(|v| v["kind"] == "eval").count(), 2);
    // Refused: the run folder exists.
    let again = cli(&args);
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    // Resume to three epochs.
    let s = ok_json(&cli(&["train", "--resume", r, "--epochs", "3", "--json"]));
    assert_eq!(s["epochs"], 3);
    assert_eq!(s["steps"], 6);
    let lines = log(&run);
    steps_consistent(&lines);
    assert_eq!(lines.iter().filter(|v| v["kind"] == "eval").count(), 3);
    // The core's log reader reads what the trainer wrote, and `plot` draws it.
    let parsed = gascn_core::train::read_log(run.join("log.jsonl")).unwrap();
    assert_eq!(parsed.steps.len(), 6);
    assert_eq!(parsed.evals.len(), 3);
    assert!(parsed.evals.iter().all(|e| e.objects.is_some()));
    let plot = cli(&["plot", r]);
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    assert!(run.join("train_loss.png").is_file() && run.join("val_metrics.png").is_file());
    // Clear errors.
    let missing = cli(&["train", "--data", "/no/such/dir", "--out", r]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("does not exist"));
    assert_eq!(cli(&["train", "--epochs", "1"]).status.code(), Some(2));
    let nothing = cli(&[
        "train",
        "--resume",
        tmp.path().join("none").to_str().unwrap(),
    ]);
    assert_eq!(nothing.status.code(), Some(1));
}

/// The temporary files (`.NAME.tmp-PID-N`, the atomic writes' names) in `run`.
fn temp_files(run: &Path) -> Vec<String> {
    std::fs::read_dir(run)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

/// The `TrainState` stored in `run/last.safetensors`.
fn saved_state(run: &Path) -> serde_json::Value {
    let meta = gascn_core::model::checkpoint::read_metadata(run.join("last.safetensors")).unwrap();
    serde_json::from_str(&meta[gascn_core::train::trainer::STATE_KEY]).unwrap()
}

/// Resumes `run` to `epochs` epochs and checks that nothing of an interruption remains: a
/// consistent log with one validation per epoch, no temporary file, one optimiser file.
fn resume_to_completion(run: &Path, epochs: u64) -> serde_json::Value {
    let r = run.to_str().unwrap();
    let s = ok_json(&cli(&[
        "train",
        "--resume",
        r,
        "--epochs",
        &epochs.to_string(),
        "--json",
    ]));
    assert_eq!(
        (s["epochs"].as_u64(), s["stopped"].as_bool()),
        (Some(epochs), Some(false)),
        "{s}"
    );
    let lines = log(run);
    steps_consistent(&lines);
    let last_step = lines.iter().rev().find(|v| v["kind"] == "step").unwrap();
    assert_eq!(last_step["step"], s["steps"]);
    let evals: Vec<u64> = lines
        .iter()
        .filter(|v| v["kind"] == "eval")
        .map(|v| v["epoch"].as_u64().unwrap())
        .collect();
    assert_eq!(evals, (1..=epochs).collect::<Vec<_>>());
    assert_eq!(
        temp_files(run),
        Vec::<String>::new(),
        "temporary files left"
    );
    let optim: Vec<String> = std::fs::read_dir(run)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("optim-"))
        .collect();
    assert_eq!(optim, [saved_state(run)["optimizer"].as_str().unwrap()]);
    assert!(run.join("best.safetensors").is_file());
    s
}

/// A new tiny run of `epochs` epochs in `run`: the arguments of `train`.
fn train_args(data: &Path, run: &Path, epochs: u64) -> Vec<String> {
    let mut args: Vec<String> = ["train", "--data", data.to_str().unwrap(), "--out"]
        .iter()
        .map(ToString::to_string)
        .collect();
    args.extend([
        run.to_str().unwrap().to_string(),
        "--epochs".into(),
        epochs.to_string(),
    ]);
    args.push("--json".into());
    args.extend(TINY.iter().map(ToString::to_string));
    args
}

#[test]
fn a_run_killed_inside_a_checkpoint_write_leaves_nothing_behind_once_resumed() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let r = run.to_str().unwrap();
    // One epoch (2 steps) saved, then a session killed inside its first write of
    // last.safetensors (the end of epoch 2): the temporary file is complete, not yet renamed.
    ok_json(&cli(&train_args(&data, &run, 1)));
    let held = Held::start(
        &["train", "--resume", r, "--epochs", "200", "--json"],
        "write:last.safetensors",
        None,
    );
    held.kill();
    let left = temp_files(&run);
    assert!(
        left.len() == 1 && left[0].starts_with(".last.safetensors.tmp-"),
        "the kill landed inside the write: {left:?}"
    );
    assert_eq!(
        saved_state(&run)["step"],
        2,
        "the previous checkpoint stands"
    );
    let s = resume_to_completion(&run, 4);
    assert_eq!(s["steps"], 8);
}

#[test]
fn a_run_killed_between_writes_resumes_to_completion() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    // Killed in the forward pass of step 3: epoch 1 is saved, no write is in progress.
    let held = Held::start(&train_args(&data, &run, 200), "forward@3", None);
    held.kill();
    assert_eq!(temp_files(&run), Vec::<String>::new());
    assert_eq!(saved_state(&run)["step"], 2);
    let s = resume_to_completion(&run, 4);
    assert_eq!(s["steps"], 8);
}

/// The points of a step (and of the end of an epoch) at which a stop can arrive: every phase
/// of step 3 (the first of epoch 2), then the validation and the checkpoint after step 4
/// (the end of epoch 2). Two steps per epoch.
const PHASES: [&str; 7] = [
    "data@3",
    "forward@3",
    "loss@3",
    "backward@3",
    "optimizer@3",
    "validation@4",
    "checkpoint@4",
];

#[test]
fn ctrl_c_in_any_phase_finishes_the_step_saves_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    for point in PHASES {
        let run = tmp.path().join(format!("run-{point}"));
        let release = tmp.path().join(format!("release-{point}"));
        let mut held = Held::start(&train_args(&data, &run, 200), point, Some(&release));
        held.interrupt();
        held.wait_for("gascn test hook: stop requested");
        std::fs::write(&release, b"").unwrap();
        let (status, stdout, stderr) = held.finish();
        assert!(status.success(), "{point}: {status}\n{stderr}");
        let s: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(s["stopped"], true, "{point}: {s}");
        // Where the run stopped: the step in progress finished; a validation in progress is
        // redone on resume; a checkpoint in progress completes.
        let (steps, epoch, batch, evals) = match point {
            "validation@4" => (4, 1, 2, 1),
            "checkpoint@4" => (4, 2, 0, 2),
            _ => (3, 1, 1, 1),
        };
        assert_eq!(s["steps"], steps, "{point}: {s}");
        let state = saved_state(&run);
        assert_eq!(
            (&state["step"], &state["epoch"], &state["batch"]),
            (&steps.into(), &epoch.into(), &batch.into()),
            "{point}: {state}"
        );
        let lines = log(&run);
        steps_consistent(&lines);
        assert_eq!(
            lines.iter().filter(|v| v["kind"] == "step").count(),
            steps,
            "{point}"
        );
        assert_eq!(
            lines.iter().filter(|v| v["kind"] == "eval").count(),
            evals,
            "{point}"
        );
        assert_eq!(temp_files(&run), Vec::<String>::new(), "{point}");
        assert_eq!(resume_to_completion(&run, 3)["steps"], 6, "{point}");
    }
}

#[test]
fn a_second_ctrl_c_in_any_phase_exits_at_once_and_the_run_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    for point in PHASES {
        let run = tmp.path().join(format!("run-{point}"));
        // Never released: held there, busy in libtorch, until the second Ctrl-C ends it.
        let mut held = Held::start(&train_args(&data, &run, 200), point, None);
        held.interrupt();
        held.wait_for("gascn test hook: stop requested");
        held.interrupt();
        let (status, _, stderr) = held.finish();
        assert_eq!(status.code(), Some(130), "{point}: {status}\n{stderr}");
        // Not an error from inside libtorch torn down under the training thread.
        assert!(!stderr.contains("error"), "{point}:\n{stderr}");
        assert!(stderr.contains("interrupted again"), "{point}:\n{stderr}");
        assert_eq!(
            saved_state(&run)["step"],
            2,
            "{point}: the epoch-1 checkpoint stands"
        );
        assert_eq!(resume_to_completion(&run, 3)["steps"], 6, "{point}");
    }
}

#[test]
fn ctrl_c_stops_after_saving_and_the_run_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let mut args = vec![
        "train", "--data", d, "--out", r, "--epochs", "500", "--json",
    ];
    args.extend_from_slice(TINY);
    let child = spawn(&args, true);
    // Interrupt mid-epoch, once a few steps are logged.
    let start = Instant::now();
    let logged_steps = || {
        // Read leniently: the file may not exist yet, and its last line may be half-written.
        std::fs::read_to_string(run.join("log.jsonl"))
            .unwrap_or_default()
            .lines()
            .filter(|l| l.contains("\"kind\":\"step\"") && l.ends_with('}'))
            .count()
    };
    while logged_steps() < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no steps logged"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let out = child.wait_with_output().unwrap();
    let s = ok_json(&out);
    assert_eq!(s["stopped"], true, "{s}");
    let steps = s["steps"].as_u64().unwrap();
    assert!(steps >= 3 && s["epochs"].as_u64().unwrap() < 500, "{s}");
    // The checkpoint written on the way out is at the last logged step: nothing is lost.
    let lines = log(&run);
    steps_consistent(&lines);
    let last = lines.iter().rev().find(|v| v["kind"] == "step").unwrap();
    assert_eq!(last["step"].as_u64().unwrap(), steps);
    let meta = gascn_core::model::checkpoint::read_metadata(run.join("last.safetensors")).unwrap();
    let state: serde_json::Value =
        serde_json::from_str(&meta[gascn_core::train::trainer::STATE_KEY]).unwrap();
    assert_eq!(state["step"].as_u64().unwrap(), steps, "{state}");
    // Two more epochs: a stop after the last step of an epoch leaves only its validation to
    // do, so one more could add no step.
    let target = (s["epochs"].as_u64().unwrap() + 2).to_string();
    let resumed = ok_json(&cli(&[
        "train", "--resume", r, "--epochs", &target, "--json",
    ]));
    assert_eq!(resumed["stopped"], false);
    steps_consistent(&log(&run));
    assert!(resumed["steps"].as_u64().unwrap() > steps);
}

#[test]
fn bf16_training_runs_and_is_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let mut args = vec![
        "train",
        "--data",
        d,
        "--out",
        r,
        "--epochs",
        "1",
        "--json",
        "--precision",
        "bf16",
    ];
    args.extend_from_slice(TINY);
    let s = ok_json(&cli(&args));
    assert!(s["loss"].as_f64().unwrap().is_finite(), "{s}");
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["train"]["precision"], "bf16");
    // The weights stay fp32 whatever the arithmetic.
    let (vs, _, _) =
        gascn_core::model::load_checkpoint(run.join("last.safetensors"), tch::Device::Cpu).unwrap();
    assert!(vs
        .variables()
        .values()
        .all(|t| t.kind() == tch::Kind::Float));
}

/// `--complete-points` resamples the loss's target (the first step's loss differs from the
/// same run's without it), is kept in config.json (so a resume keeps it), and 0 is refused
/// with a message naming the flag's field.
#[test]
fn complete_points_resamples_the_loss_target_and_is_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    let mut args = vec!["train", "--data", d, "--out", r, "--epochs", "1", "--json"];
    args.extend_from_slice(TINY);
    let mut with = args.clone();
    with.extend_from_slice(&["--complete-points", "128"]);
    let s = ok_json(&cli(&with));
    assert!(s["loss"].as_f64().unwrap().is_finite(), "{s}");
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["train"]["complete_points"], 128);
    let full_run = tmp.path().join("full");
    let mut full = args.clone();
    full[4] = full_run.to_str().unwrap();
    ok_json(&cli(&full));
    let first_loss =
        |run: &Path| log(run).iter().find(|v| v["kind"] == "step").unwrap()["loss"].clone();
    assert_ne!(first_loss(&run), first_loss(&full_run));
    let zero_run = tmp.path().join("zero");
    args[4] = zero_run.to_str().unwrap();
    args.extend_from_slice(&["--complete-points", "0"]);
    let out = cli(&args);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("complete_points"), "{err}");
}

/// A warm start with a learning-rate warm-up: the weights come from the first run, the logged
/// rate climbs linearly to --lr over --lr-warmup steps, and config.json records it.
#[test]
fn warm_start_with_lr_warmup() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let (first, second) = (tmp.path().join("first"), tmp.path().join("second"));
    let d = data.to_str().unwrap();
    let mut args = vec!["train", "--data", d, "--out", first.to_str().unwrap()];
    args.extend_from_slice(&["--epochs", "1", "--json"]);
    args.extend_from_slice(TINY);
    ok_json(&cli(&args));
    let init = first.join("best.safetensors");
    let mut args = vec!["train", "--data", d, "--out", second.to_str().unwrap()];
    args.extend_from_slice(&[
        "--epochs",
        "3",
        "--json",
        "--alpha",
        "1",
        "--lr-warmup",
        "4",
    ]);
    args.extend_from_slice(&["--init", init.to_str().unwrap()]);
    args.extend_from_slice(TINY);
    ok_json(&cli(&args));
    let lrs: Vec<f64> = log(&second)
        .iter()
        .filter(|l| l["kind"] == "step")
        .map(|l| l["lr"].as_f64().unwrap())
        .collect();
    let want = [2.5e-4, 5e-4, 7.5e-4, 1e-3, 1e-3, 1e-3];
    assert_eq!(lrs.len(), want.len(), "{lrs:?}");
    assert!(
        lrs.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
        "{lrs:?}"
    );
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(second.join("config.json")).unwrap())
            .unwrap();
    assert_eq!(cfg["train"]["lr_warmup"], 4);
    assert_eq!(cfg["train"]["init"], init.to_str().unwrap());
}

/// `--ema`: config.json records the decay, every eval line carries the training weights'
/// CD-L1 beside the averaged weights', a bad decay is refused before anything is written.
#[test]
fn ema_validates_the_averaged_weights() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let d = data.to_str().unwrap();
    let mut args = vec!["train", "--data", d, "--out", run.to_str().unwrap()];
    args.extend_from_slice(&["--epochs", "2", "--json", "--ema", "0.9"]);
    args.extend_from_slice(TINY);
    ok_json(&cli(&args));
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["train"]["ema"], 0.9);
    let evals: Vec<_> = log(&run)
        .into_iter()
        .filter(|l| l["kind"] == "eval")
        .collect();
    assert_eq!(evals.len(), 2);
    for e in &evals {
        let (avg, raw) = (
            e["cd_l1"].as_f64().unwrap(),
            e["raw_cd_l1"].as_f64().unwrap(),
        );
        assert!(avg.is_finite() && raw.is_finite() && avg != raw, "{e}");
    }
    let bad = tmp.path().join("bad");
    let mut args = vec!["train", "--data", d, "--out", bad.to_str().unwrap()];
    args.extend_from_slice(&["--epochs", "1", "--ema", "1.5"]);
    args.extend_from_slice(TINY);
    let out = cli(&args);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("decay 1.5"), "{err}");
    assert!(!bad.join("config.json").exists());
}

/// `--model-config` with `--init` of a narrower network: the run trains the wider network
/// from the checkpoint's function; a file that is not a configuration is named in the error.
#[test]
fn model_config_widens_a_warm_start() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let d = data.to_str().unwrap();
    let first = tmp.path().join("first");
    let mut args = vec!["train", "--data", d, "--out", first.to_str().unwrap()];
    args.extend_from_slice(&["--epochs", "1", "--json"]);
    args.extend_from_slice(TINY);
    ok_json(&cli(&args));
    let info = ok_json(&cli(&["model-info", "--preset", "tiny", "--json"]));
    let mut cfg = info["config"].clone();
    cfg["coarse_fc"] = serde_json::json!([96, 96]);
    let wide = tmp.path().join("wide.json");
    std::fs::write(&wide, cfg.to_string()).unwrap();
    let init = first.join("best.safetensors");
    // TINY without its --preset: --model-config names the network.
    let opts = &TINY[2..];
    let second = tmp.path().join("second");
    let mut args = vec!["train", "--data", d, "--out", second.to_str().unwrap()];
    args.extend_from_slice(&[
        "--epochs",
        "1",
        "--json",
        "--model-config",
        wide.to_str().unwrap(),
    ]);
    args.extend_from_slice(&["--init", init.to_str().unwrap()]);
    args.extend_from_slice(opts);
    ok_json(&cli(&args));
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(second.join("config.json")).unwrap())
            .unwrap();
    assert_eq!(
        run["train"]["model"]["coarse_fc"],
        serde_json::json!([96, 96])
    );

    std::fs::write(&wide, "{\"coarse_fc\": [96]}").unwrap();
    let third = tmp.path().join("third");
    let mut args = vec!["train", "--data", d, "--out", third.to_str().unwrap()];
    args.extend_from_slice(&["--epochs", "1", "--model-config", wide.to_str().unwrap()]);
    args.extend_from_slice(opts);
    let out = cli(&args);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("wide.json") && err.contains("not a model configuration"),
        "{err}"
    );
}

/// `average`: two checkpoints of one run average into a checkpoint that `eval` reads; weights
/// that do not match the checkpoints and a missing output folder are errors, with no file left.
#[test]
fn average_writes_the_mean_of_a_runs_checkpoints() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let run = tmp.path().join("run");
    let d = data.to_str().unwrap();
    let mut args = vec!["train", "--data", d, "--out", run.to_str().unwrap()];
    args.extend_from_slice(&["--epochs", "2", "--json"]);
    args.extend_from_slice(TINY);
    ok_json(&cli(&args));
    let (best, last) = (run.join("best.safetensors"), run.join("last.safetensors"));
    let out = tmp.path().join("mean.safetensors");
    let (b, l, o) = (
        best.to_str().unwrap(),
        last.to_str().unwrap(),
        out.to_str().unwrap(),
    );
    let res = cli(&["average", b, l, "-o", o, "--weights", "1,3"]);
    assert!(
        res.status.success(),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );
    let info = ok_json(&cli(&["model-info", "--checkpoint", o, "--json"]));
    let src = ok_json(&cli(&["model-info", "--checkpoint", b, "--json"]));
    assert_eq!(info["config"], src["config"]);
    let res = cli(&[
        "eval", "--data", d, "--model", o, "--split", "val", "--json",
    ]);
    assert!(
        res.status.success(),
        "{}",
        String::from_utf8_lossy(&res.stderr)
    );

    let bad = tmp.path().join("bad.safetensors");
    let res = cli(&[
        "average",
        b,
        l,
        "-o",
        bad.to_str().unwrap(),
        "--weights",
        "1",
    ]);
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("1 weights for 2 checkpoints"));
    assert!(!bad.exists());
    let res = cli(&[
        "average",
        b,
        "-o",
        tmp.path()
            .join("no/such/dir/x.safetensors")
            .to_str()
            .unwrap(),
    ]);
    assert!(!res.status.success());
}

#[test]
fn ablation_trains_the_four_variants_and_plots_them() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let out = tmp.path().join("ablation");
    let (d, o) = (data.to_str().unwrap(), out.to_str().unwrap());
    let args = [
        "ablation",
        "--data",
        d,
        "--out",
        o,
        "--preset",
        "tiny",
        "--epochs",
        "1",
        "--batch",
        "2",
        "--partial-points",
        "64",
        "--device",
        "cpu",
        "--threads",
        "1",
        "--lr",
        "1e-3",
        "--json",
    ];
    let first = cli(&args);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let table: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("ablation.json")).unwrap()).unwrap();
    let rows = table["variants"].as_array().unwrap();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["variant"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["gascn", "a-folding-decoder", "b-pointnet-encoder", "pcn"]
    );
    // Each variant is the architecture it claims: the checkpoint's config says so, and the
    // parameter counts differ.
    for r in rows {
        let dir = out.join(r["variant"].as_str().unwrap());
        let (_, cfg, _) =
            gascn_core::model::load_checkpoint(dir.join("last.safetensors"), tch::Device::Cpu)
                .unwrap();
        assert_eq!(serde_json::to_value(cfg.encoder).unwrap(), r["encoder"]);
        assert_eq!(serde_json::to_value(cfg.decoder).unwrap(), r["decoder"]);
        assert!(r["best_cd_l1"].as_f64().unwrap() > 0.0);
    }
    let mut params: Vec<i64> = rows
        .iter()
        .map(|r| r["parameters"].as_i64().unwrap())
        .collect();
    params.dedup();
    assert_eq!(params.len(), 4, "{params:?}");
    assert!(out.join("train_loss.png").is_file() && out.join("val_metrics.png").is_file());
    // A rerun finds every variant finished and trains nothing more.
    let before = log(&out.join("pcn")).len();
    let again = cli(&args);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert_eq!(log(&out.join("pcn")).len(), before);
}

#![allow(clippy::unwrap_used)]

use super::*;
use crate::camera::NoisePreset;
use crate::data::make::{make_dataset, MakeConfig, Source, SplitFractions};
use crate::shapes::Category;
use crate::train::config::ModelSpec;

/// 2 categories × 4 objects (3 train, 1 val each), 2 views, 256 points.
fn tiny_dataset(dir: &Path) {
    let cfg = MakeConfig {
        source: Source::Procedural {
            categories: vec![Category::Bottle, Category::Jar],
            per_category: 4,
        },
        complete_points: 256,
        views: 2,
        noise: NoisePreset::Off,
        fractions: SplitFractions {
            val: 0.25,
            test: 0.0,
        },
        ..MakeConfig::default()
    };
    make_dataset(&cfg, dir, &|_, _| {}).unwrap();
}

fn tiny_config(epochs: u64) -> TrainConfig {
    TrainConfig {
        model: ModelSpec::Preset("tiny".into()),
        epochs,
        batch_size: 2,
        lr: 1e-3,
        partial_points: 64,
        device: "cpu".into(),
        threads: Some(1),
        ..TrainConfig::default()
    }
}

fn weights(t: &Trainer) -> BTreeMap<String, Vec<f32>> {
    t.var_store()
        .variables()
        .into_iter()
        .map(|(k, v)| (k, Vec::<f32>::try_from(&v.reshape([-1])).unwrap()))
        .collect()
}

/// Bit-identical weights; on failure names the first variable that differs, not all of them.
fn assert_same_weights(a: &Trainer, b: &Trainer, what: &str) {
    let (a, b) = (weights(a), weights(b));
    assert_eq!(a.len(), b.len(), "{what}: variable count");
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        let diff = x
            .iter()
            .zip(y)
            .filter(|(p, q)| p.to_bits() != q.to_bits())
            .count();
        assert_eq!(
            diff,
            0,
            "{what}: {diff} of {} values of {name} differ",
            x.len()
        );
    }
}

fn no_temp_files(dir: &Path) {
    for e in fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp"), "temporary file left: {name}");
    }
}

#[test]
fn short_run_lowers_val_cd_and_writes_the_run_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    let run = tmp.path().join("run");
    let mut t = Trainer::new(tiny_config(8), &data, &run).unwrap();
    let (before, n) = t.evaluate().unwrap().unwrap();
    assert_eq!(n, 2);
    let mut checkpoints = 0;
    let s = t
        .run(
            &mut |p| {
                if matches!(p, Progress::Checkpoint { .. }) {
                    checkpoints += 1;
                }
            },
            &AtomicBool::new(false),
        )
        .unwrap();
    assert_eq!(checkpoints, 8);
    assert_eq!((s.epochs, s.steps, s.stopped), (8, 24, false));
    let after = s.last_eval.unwrap().cd_l1;
    assert!(
        after < before.cd_l1,
        "val CD-L1 {} -> {after}",
        before.cd_l1
    );
    for f in [CONFIG_FILE, LOG_FILE, LAST_FILE, BEST_FILE] {
        assert!(run.join(f).is_file(), "{f}");
    }
    let log = fs::read_to_string(run.join(LOG_FILE)).unwrap();
    let lines: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.iter().filter(|v| v["kind"] == "step").count(), 24);
    assert_eq!(lines.iter().filter(|v| v["kind"] == "eval").count(), 8);
    no_temp_files(&run);
    // Exactly one optimiser file survives.
    let optim = fs::read_dir(&run)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with("optim-")
        })
        .count();
    assert_eq!(optim, 1);
    // A second run into the same folder is refused.
    let err = Trainer::new(tiny_config(1), &data, &run).unwrap_err();
    assert!(err.to_string().contains("not empty"), "{err}");
}

/// Draws from libtorch's process-wide generator on another thread until dropped, as parallel
/// tests (or a user's other code) do: a run's numbers must not depend on it.
struct GeneratorNoise {
    stop: std::sync::Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl GeneratorNoise {
    fn start() -> GeneratorNoise {
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            while !flag.load(Ordering::SeqCst) {
                tch::manual_seed(12345);
                let _ = tch::Tensor::rand([64], (tch::Kind::Float, tch::Device::Cpu));
                std::thread::sleep(std::time::Duration::from_micros(200));
            }
        });
        GeneratorNoise {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for GeneratorNoise {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[test]
fn resume_reproduces_an_uninterrupted_run_bit_for_bit() {
    // It failed once in CI: the initial weights came from libtorch's generator, which the
    // tests running beside it drew from too.
    let _noise = GeneratorNoise::start();
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    let never = AtomicBool::new(false);

    let mut full = Trainer::new(tiny_config(3), &data, tmp.path().join("full")).unwrap();
    full.run(&mut |_| {}, &never).unwrap();

    // Two epochs, then resume to three.
    let split = tmp.path().join("split");
    Trainer::new(tiny_config(2), &data, &split)
        .unwrap()
        .run(&mut |_| {}, &never)
        .unwrap();
    let mut resumed = Trainer::resume(&split).unwrap();
    assert_eq!(resumed.state().epoch, 2);
    resumed.set_epochs(3).unwrap();
    // Threads are the machine's: changed on resume, kept in config.json for the next one.
    // (The current count, so the tests running beside this one see no change.)
    let threads = usize::try_from(tch::get_num_threads()).unwrap();
    assert!(resumed.set_threads(Some(0)).is_err());
    resumed.set_threads(Some(threads)).unwrap();
    assert_eq!(
        Trainer::resume(&split).unwrap().config().threads,
        Some(threads)
    );
    resumed.run(&mut |_| {}, &never).unwrap();
    assert_same_weights(&full, &resumed, "resumed after 2 epochs");

    // Stopped mid-epoch (after step 4 of 9), then resumed.
    let stopped = tmp.path().join("stopped");
    let stop = AtomicBool::new(false);
    let s = Trainer::new(tiny_config(3), &data, &stopped)
        .unwrap()
        .run(
            &mut |p| {
                if let Progress::Step(r) = p {
                    if r.step == 4 {
                        stop.store(true, Ordering::SeqCst);
                    }
                }
            },
            &stop,
        )
        .unwrap();
    assert!(s.stopped);
    assert_eq!((s.steps, s.epochs), (4, 1));
    let mut again = Trainer::resume(&stopped).unwrap();
    assert_eq!((again.state().epoch, again.state().batch), (1, 1));
    again.run(&mut |_| {}, &never).unwrap();
    assert_same_weights(&full, &again, "stopped after step 4");
    no_temp_files(&stopped);

    // Stopped by the last step of epoch 1 (step 3): its validation is abandoned, not
    // skipped, and done first on resume.
    let late = tmp.path().join("late");
    let stop = AtomicBool::new(false);
    let s = Trainer::new(tiny_config(3), &data, &late)
        .unwrap()
        .run(
            &mut |p| {
                if let Progress::Step(r) = p {
                    if r.step == 3 {
                        stop.store(true, Ordering::SeqCst);
                    }
                }
            },
            &stop,
        )
        .unwrap();
    assert!(s.stopped && s.last_eval.is_none());
    assert_eq!((s.steps, s.epochs), (3, 0));
    let mut again = Trainer::resume(&late).unwrap();
    assert_eq!((again.state().epoch, again.state().batch), (0, 3));
    again.run(&mut |_| {}, &never).unwrap();
    assert_same_weights(&full, &again, "stopped after step 3");
    no_temp_files(&late);

    // The logs agree line for line except for timings.
    let strip = |dir: &Path| -> Vec<serde_json::Value> {
        fs::read_to_string(dir.join(LOG_FILE))
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("elapsed_s");
                v.as_object_mut().unwrap().remove("samples_per_s");
                v
            })
            .collect()
    };
    let reference = strip(&tmp.path().join("full"));
    assert_eq!(reference.len(), 9 + 3);
    assert_eq!(reference, strip(&split));
    assert_eq!(reference, strip(&stopped));
    assert_eq!(reference, strip(&late));
}

#[test]
fn resume_removes_the_temporary_files_of_a_killed_run_only() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    let run = tmp.path().join("run");
    Trainer::new(tiny_config(1), &data, &run)
        .unwrap()
        .run(&mut |_| {}, &AtomicBool::new(false))
        .unwrap();
    // What a run killed inside two writes leaves (no process has PID 2^31 - 1), and a write
    // of a live process (this one), which must stay.
    let dead = [
        ".last.safetensors.tmp-2147483647-3",
        ".optim-0000000006.safetensors.tmp-2147483647-2",
    ];
    let live = format!(".best.safetensors.tmp-{}-0", std::process::id());
    for name in dead.iter().copied().chain([live.as_str()]) {
        fs::write(run.join(name), b"half a file").unwrap();
    }
    Trainer::resume(&run).unwrap();
    for name in dead {
        assert!(!run.join(name).exists(), "{name}");
    }
    assert!(run.join(&live).exists());
}

#[test]
fn resume_cuts_the_log_back_to_the_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    let run = tmp.path().join("run");
    Trainer::new(tiny_config(1), &data, &run)
        .unwrap()
        .run(&mut |_| {}, &AtomicBool::new(false))
        .unwrap();
    // Lines of steps after the checkpoint (a killed run) and a torn line.
    let mut log = OpenOptions::new()
        .append(true)
        .open(run.join(LOG_FILE))
        .unwrap();
    writeln!(log, r#"{{"kind":"step","epoch":2,"step":4,"loss":1.0}}"#).unwrap();
    write!(log, r#"{{"kind":"step","ep"#).unwrap();
    drop(log);
    let t = Trainer::resume(&run).unwrap();
    assert_eq!(t.state().step, 3);
    let text = fs::read_to_string(run.join(LOG_FILE)).unwrap();
    assert_eq!(text.lines().count(), 4, "{text}");
    assert!(Trainer::resume(tmp.path().join("nothing")).is_err());
}

#[test]
fn config_round_trips_and_validates() {
    let c = tiny_config(5);
    let text = serde_json::to_string(&c).unwrap();
    assert_eq!(serde_json::from_str::<TrainConfig>(&text).unwrap(), c);
    let minimal: TrainConfig = serde_json::from_str(r#"{"epochs": 3}"#).unwrap();
    assert_eq!(minimal.batch_size, 32);
    assert_eq!(minimal.model, ModelSpec::Preset("small".into()));
    assert!((minimal.lr_at(0) - 1e-4).abs() < 1e-15);
    assert!((minimal.lr_at(40) - 0.7e-4).abs() < 1e-15);
    assert_eq!(minimal.lr_at_step(0, 1), minimal.lr_at(0));
    let warm = TrainConfig {
        lr_warmup: 100,
        ..minimal.clone()
    };
    assert!((warm.lr_at_step(0, 25) - 0.25e-4).abs() < 1e-15);
    assert!((warm.lr_at_step(0, 100) - 1e-4).abs() < 1e-15);
    assert!((warm.lr_at_step(40, 5000) - 0.7e-4).abs() < 1e-15);
    let text = serde_json::to_string(&warm).unwrap();
    assert!(text.contains("\"lr_warmup\":100"), "{text}");
    assert_eq!(serde_json::from_str::<TrainConfig>(&text).unwrap(), warm);
    assert!(!serde_json::to_string(&minimal)
        .unwrap()
        .contains("lr_warmup"));
    let full = TrainConfig {
        model: ModelSpec::Config(Box::new(ModelConfig::tiny())),
        ..c.clone()
    };
    let text = serde_json::to_string(&full).unwrap();
    assert_eq!(serde_json::from_str::<TrainConfig>(&text).unwrap(), full);
    assert!(TrainConfig {
        batch_size: 0,
        ..c.clone()
    }
    .validate()
    .is_err());
    assert!(TrainConfig {
        model: ModelSpec::Preset("huge".into()),
        ..c
    }
    .validate()
    .is_err());
}

#[test]
fn an_unreadable_val_split_is_an_error_not_a_run_without_validation() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    // The val/ folder stays, but the index no longer lists its objects.
    let index = data.join("PCN.json");
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&index).unwrap()).unwrap();
    for c in json.as_array_mut().unwrap() {
        c["val"] = serde_json::json!([]);
    }
    std::fs::write(&index, json.to_string()).unwrap();
    let err = Trainer::new(tiny_config(1), &data, tmp.path().join("run")).unwrap_err();
    assert!(err.to_string().contains("split `val`"), "{err}");
}

#[test]
fn a_weight_average_is_validated_kept_as_best_and_resumed_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    let never = AtomicBool::new(false);
    let cfg = |epochs| TrainConfig {
        ema: Some(0.9),
        ..tiny_config(epochs)
    };
    assert!(TrainConfig {
        ema: Some(1.0),
        ..tiny_config(1)
    }
    .validate()
    .is_err());

    let full_dir = tmp.path().join("full");
    let mut full = Trainer::new(cfg(4), &data, &full_dir).unwrap();
    let s = full.run(&mut |_| {}, &never).unwrap();
    let eval = s.last_eval.unwrap();
    let raw = eval
        .raw_cd_l1
        .expect("the training weights' CD-L1 beside the average's");
    assert!(raw.is_finite() && eval.cd_l1.is_finite());
    assert!(
        (raw - eval.cd_l1).abs() > 0.0,
        "the average is not the training weights"
    );
    // Validation left the training weights in place: they evaluate to raw_cd_l1.
    let (now, _) = full.evaluate().unwrap().unwrap();
    assert_eq!(now.cd_l1, raw);

    // best.safetensors holds the averaged weights: they differ from last.safetensors (the
    // training weights).
    let (_, _, best) =
        crate::model::load_checkpoint(full_dir.join(BEST_FILE), Device::Cpu).unwrap();
    let (_, _, last) =
        crate::model::load_checkpoint(full_dir.join(LAST_FILE), Device::Cpu).unwrap();
    let x = Tensor::rand([1, 64, 3], (Kind::Float, Device::Cpu));
    let yb = tch::no_grad(|| best.forward(&x, None)).unwrap().fine;
    let yl = tch::no_grad(|| last.forward(&x, None)).unwrap().fine;
    assert!(f64::try_from((yb - yl).abs().max()).unwrap() > 0.0);

    // Stopped after two epochs and resumed: the same training weights and the same average.
    let split = tmp.path().join("split");
    Trainer::new(cfg(2), &data, &split)
        .unwrap()
        .run(&mut |_| {}, &never)
        .unwrap();
    let mut resumed = Trainer::resume(&split).unwrap();
    resumed.set_epochs(4).unwrap();
    let r = resumed.run(&mut |_| {}, &never).unwrap();
    assert_same_weights(&full, &resumed, "resumed with a weight average");
    let re = r.last_eval.unwrap();
    assert_eq!(
        (re.cd_l1.to_bits(), re.raw_cd_l1.map(f64::to_bits)),
        (eval.cd_l1.to_bits(), eval.raw_cd_l1.map(f64::to_bits))
    );
    let best_bytes = |d: &Path| {
        let (_, _, m) = crate::model::load_checkpoint(d.join(BEST_FILE), Device::Cpu).unwrap();
        Vec::<f32>::try_from(
            tch::no_grad(|| m.forward(&x, None))
                .unwrap()
                .fine
                .reshape([-1]),
        )
        .unwrap()
    };
    assert_eq!(best_bytes(&full_dir), best_bytes(&split));

    // An optimiser file without the average cannot resume a run that keeps one.
    let optim = resumed.state().optimizer.clone();
    let stored = Tensor::read_safetensors(split.join(&optim)).unwrap();
    let kept: Vec<(String, Tensor)> = stored
        .into_iter()
        .filter(|(k, _)| !k.starts_with("ema."))
        .collect();
    let named: Vec<(&str, Tensor)> = kept
        .iter()
        .map(|(k, t)| (k.as_str(), t.shallow_clone()))
        .collect();
    Tensor::write_safetensors(&named, split.join(&optim)).unwrap();
    let err = Trainer::resume(&split).unwrap_err();
    assert!(err.to_string().contains("ema."), "{err}");
}

#[test]
fn a_warm_start_into_wider_hidden_layers_starts_from_the_same_function() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    tiny_dataset(&data);
    let never = AtomicBool::new(false);
    let first = tmp.path().join("first");
    let mut t = Trainer::new(tiny_config(1), &data, &first).unwrap();
    t.run(&mut |_| {}, &never).unwrap();
    let (trained, _) = t.evaluate().unwrap().unwrap();

    let mut wide = ModelConfig::tiny();
    wide.coarse_fc = vec![128, 96];
    wide.phi1[0] += 16;
    let cfg = TrainConfig {
        model: ModelSpec::Config(Box::new(wide.clone())),
        init: Some(first.join(LAST_FILE)),
        ..tiny_config(2)
    };
    let mut w = Trainer::new(cfg.clone(), &data, tmp.path().join("wide")).unwrap();
    let (start, _) = w.evaluate().unwrap().unwrap();
    assert!(
        (start.cd_l1 - trained.cd_l1).abs() < 1e-6,
        "{} vs {}",
        start.cd_l1,
        trained.cd_l1
    );
    assert_eq!(w.model_config(), &wide);
    w.run(&mut |_| {}, &never).unwrap();

    // A width that moves columns (the GCN's output comes first in the context that phi1
    // reads) is refused with the checkpoint's name.
    let mut latent = ModelConfig::tiny();
    latent.gcn_dim += 8;
    let err = Trainer::new(
        TrainConfig {
            model: ModelSpec::Config(Box::new(latent)),
            ..cfg
        },
        &data,
        tmp.path().join("latent"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("another function") && err.contains("first"),
        "{err}"
    );
}

//! Subcommands of `gascn-cli`.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use gascn_core::chamfer::DEFAULT_TAU;
use std::ffi::OsString;
use std::path::PathBuf;

mod cloud;
mod complete;
mod data;
mod eval;
mod model;
mod plot;
mod register;
mod render;
mod study;
mod train;
use std::process::ExitCode;

/// Exit status for a failed command (bad input file, I/O error); usage errors exit with 2.
pub const EXIT_FAILURE: u8 = 1;

const EXIT_CODES: &str = "Exit status: 0 success; 1 the command failed (unreadable or invalid \
input, I/O error; the message names the file); 2 invalid command-line usage. Output piped into \
a reader that stops early (`| head`) ends the command quietly, as SIGPIPE ends other tools.";

/// Graph Attention Shape Completion Network: complete partial point clouds, measure them,
/// convert them.
#[derive(Debug, Parser)]
#[command(name = "gascn-cli", version, about, after_help = EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Complete partial scans: one file, or a batch job over files, folders and globs.
    ///
    /// One input: writes the fine cloud with a normal per point (the learned normal of the
    /// patch each point grew from) to -o (default INPUT.completed.ply beside the input), in
    /// the input's own units and frame, and prints input points, output points and the time.
    /// With --out-dir: completes every cloud (PLY, PCD, NPY, XYZ) under the folders and globs
    /// given, batched on the device, skipping outputs that already exist (outputs are written
    /// atomically, so a rerun resumes a killed job), carrying on past bad files and listing
    /// each failure with its reason at the end (exit 1 if any failed). --shard I/N takes every
    /// N-th input of the sorted list so N machines can share a job.
    #[command(after_help = EXIT_CODES)]
    Complete(CompleteArgs),
    /// Evaluate a model (or the trivial baseline) on a dataset split: CD-L1 ×1e3, CD-L2 ×1e4
    /// and F-score per category and overall (the paper's Table 1).
    ///
    /// Each object's partial view (--view, default 0) is completed and compared with its
    /// complete cloud. Metrics are in the dataset's units by default (metres for gascn's
    /// sets, so F@0.01 is within 1 cm; PCN's own frame for PCN, comparable with published
    /// tables) or, with --frame partial, in the model's normalized frame. --heatmap writes each
    /// prediction coloured by its distance to the ground truth (the paper's Fig. 7) as PLY and
    /// as a PNG of partial | heatmap | ground truth.
    #[command(after_help = EXIT_CODES)]
    Eval(EvalArgs),
    /// Rigidly register SRC onto DST with ICP (point-to-point or point-to-plane) and print the
    /// 4×4 transform (dst ≈ T·src), the inlier RMSE and the iteration count.
    ///
    /// With --complete both clouds are first completed with the model and the completions are
    /// registered (the paper's §6.3: far more accurate than registering two partial views);
    /// the transform is then applied to SRC itself for -o. Point-to-plane uses DST's normals
    /// (the completion's learned normals with --complete), or estimates them.
    #[command(after_help = EXIT_CODES)]
    Register(RegisterArgs),
    /// Studies from the paper.
    #[command(subcommand)]
    Study(StudyCommand),
    /// Chamfer distance (CD-L1, CD-L2) and F-score of a predicted cloud against a ground truth.
    ///
    /// CD-L1 = ½(mean‖a→B‖ + mean‖b→A‖); CD-L2 = mean‖a→B‖² + mean‖b→A‖² (no ½);
    /// F-score@τ = 2PR/(P+R) with P (R) the fraction of predicted (ground-truth) points closer
    /// than τ to the other cloud. Exact nearest neighbours, sums in f64. Human output shows
    /// CD-L1 ×1e3 and CD-L2 ×1e4; --json gives raw values in the clouds' units.
    #[command(after_help = EXIT_CODES)]
    Metrics(MetricsArgs),
    /// Convert a point cloud between PLY, PCD, NPY and XYZ (formats chosen by extension).
    #[command(after_help = EXIT_CODES)]
    Convert(ConvertArgs),
    /// Print a point cloud's size, bounds and attributes.
    #[command(after_help = EXIT_CODES)]
    Info(InfoArgs),
    /// Render point clouds to a PNG, side by side (partial, coarse, fine, ground truth ...).
    ///
    /// Each input is one panel, drawn with the same scale and centre so they line up; an
    /// orthographic point-splat view shaded by depth (or by normals, when a file has them).
    #[command(after_help = EXIT_CODES)]
    Render(RenderArgs),
    /// Make a training set in the PCN layout from procedural shapes or a folder of meshes.
    ///
    /// Each object gets a complete cloud sampled uniformly on its surface and --views partial
    /// clouds from a virtual depth camera (random poses on a sphere, as PCN), written as
    /// {train,val,test}/partial/<category>/<model>/00.pcd … and
    /// {train,val,test}/complete/<category>/<model>.pcd with a PCN.json index. Objects, not
    /// views, are split. Rerunning into the same folder skips objects already written.
    #[command(after_help = EXIT_CODES)]
    MakeDataset(MakeDatasetArgs),
    /// Sample points uniformly (by area) on a mesh's surface, with the face normal of each.
    #[command(after_help = EXIT_CODES)]
    Sample(SampleArgs),
    /// Scan one mesh with the virtual depth camera: its partial views as point clouds.
    #[command(after_help = EXIT_CODES)]
    Scan(ScanArgs),
    /// Turn a 16-bit depth PNG (YCB, RealSense, Kinect) into a point cloud in the camera frame.
    #[command(after_help = EXIT_CODES)]
    DepthToCloud(DepthToCloudArgs),
    /// Print a network's configuration and trainable parameter count (total, per module).
    ///
    /// From a preset (optionally with the encoder or decoder switched, as in the paper's
    /// ablations) or from a checkpoint, which holds its own configuration.
    #[command(after_help = EXIT_CODES)]
    ModelInfo(ModelInfoArgs),
    /// Average checkpoints of one network, variable by variable, into a new checkpoint.
    ///
    /// Checkpoints of one training lineage (the same network trained on from the same start:
    /// a run's epochs, or sessions that warm-started one from another) average into weights
    /// nearer the centre of their minimum, often better than any of them; check the result
    /// with `gascn-cli eval`. Networks trained apart from different initial weights do not
    /// average into a working network.
    #[command(after_help = EXIT_CODES)]
    Average(AverageArgs),
    /// Plot training and validation curves of training runs to PNG (the paper's Fig. 6).
    ///
    /// Reads RUN_DIR/log.jsonl of each run and writes train_loss.png (training loss against
    /// the step; log scale when the losses span more than a decade) and val_metrics.png (val
    /// CD-L1 ×1e3 and F-score against the epoch, two panels). One line per run, labelled by
    /// the "name" in RUN_DIR/config.json or else the folder's name, so several runs (GASCN
    /// and its ablation variants) compare on one chart. Files are written atomically.
    #[command(after_help = EXIT_CODES)]
    Plot(PlotArgs),
    /// Train a network on a dataset (PCN layout, e.g. from make-dataset), or resume a run.
    ///
    /// The run folder gets config.json, log.jsonl (one JSON line per step and per
    /// validation), last.safetensors (after every epoch, with the optimiser state, so
    /// --resume continues exactly) and best.safetensors (lowest validation CD-L1). Ctrl-C
    /// finishes the current step, saves last.safetensors and exits; a second Ctrl-C exits at
    /// once (status 130) without saving.
    #[command(after_help = EXIT_CODES)]
    Train(TrainArgs),
    /// Train the paper's ablation variants (§4.3) on the same data and budget, and plot them
    /// together.
    ///
    /// Variants, each in OUT/<name>/: gascn (GAT encoder + adaptive-grid decoder),
    /// a-folding-decoder (Model A: PCN's folding decoder), b-pointnet-encoder (Model B: PCN's
    /// PointNet encoder) and pcn (both switched). Every variant gets the same preset sizes,
    /// seed, epochs, batch and learning rate. Rerunning the command resumes an interrupted
    /// variant and skips finished ones. OUT/train_loss.png and OUT/val_metrics.png compare
    /// them; OUT/ablation.json lists each variant's best validation metrics.
    #[command(after_help = EXIT_CODES)]
    Ablation(AblationArgs),
}

#[derive(Debug, Args)]
struct CompleteArgs {
    /// A point cloud (PLY, PCD, NPY, XYZ), or for a batch job files, folders and globs.
    #[arg(required = true, value_name = "INPUT")]
    inputs: Vec<String>,
    /// Output file for one input (format by extension; default INPUT.completed.ply).
    #[arg(short = 'o', long, value_name = "OUT")]
    output: Option<PathBuf>,
    /// Batch job: write each completion here, mirroring the input folders.
    #[arg(long, value_name = "OUT_DIR")]
    out_dir: Option<PathBuf>,
    /// Checkpoint (.safetensors from `gascn-cli train`); default: the bundled model.
    #[arg(long, value_name = "MODEL")]
    model: Option<PathBuf>,
    /// Also write the coarse cloud (with its normals) here (one input only).
    #[arg(long, value_name = "PATH")]
    coarse: Option<PathBuf>,
    /// Also render input and completion side by side to this PNG (one input only).
    #[arg(long, value_name = "PATH")]
    png: Option<PathBuf>,
    /// Write this many of the fine points (a seeded uniform subset; default all).
    #[arg(long, value_name = "N")]
    points: Option<usize>,
    /// Write the network's raw output. By default the scan's own points are put back where it
    /// has returns (same output size, the network's points only where the scan saw nothing),
    /// which is closer to the surface on every test protocol measured, and a planar scan's
    /// predicted points off its footprint are carved (a tool or board lying on a table).
    #[arg(long)]
    raw: bool,
    /// The camera centre that took the scan, X,Y,Z in the scan's frame and units (0,0,0 for a
    /// cloud in the camera's own frame; every input of a batch job): predicted points where the
    /// camera saw empty space — in front of the scanned surface, or where it saw only
    /// background — are replaced by the scan's points.
    #[arg(
        long,
        value_name = "X,Y,Z",
        allow_hyphen_values = true,
        conflicts_with = "raw"
    )]
    camera: Option<String>,
    /// Output format: ply, ply-ascii, pcd, pcd-ascii, npy, xyz (default: by -o's extension;
    /// ply for batch jobs).
    #[arg(long)]
    format: Option<String>,
    /// Device: auto (CUDA when available), cpu, cuda, cuda:N.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Arithmetic of the network's Linear layers: fp32, bf16, or auto (bf16 where the CPU has
    /// it natively — AVX512-BF16 — fp32 elsewhere).
    #[arg(long, default_value = "fp32", value_parser = ["fp32", "bf16", "auto"])]
    precision: String,
    /// The scan's up direction: x, y, z, -y … or X,Y,Z (default: z, the training data's).
    #[arg(long, allow_hyphen_values = true)]
    up: Option<String>,
    /// Resample each input to this many points before the network (0 = feed it as it is).
    #[arg(long, default_value_t = 2048)]
    input_points: usize,
    /// Clouds per forward pass in a batch job.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Batch job: take inputs I, I+N, I+2N … of the sorted list (0-based), e.g. 0/4.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Batch job: redo outputs that already exist.
    #[arg(long)]
    overwrite: bool,
    /// libtorch threads (default: libtorch's choice; on --resume, the run's own, or this
    /// number from now on).
    #[arg(long)]
    threads: Option<usize>,
    /// Print a JSON summary.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Subcommand)]
enum StudyCommand {
    /// The §6.3 study: register two partial views of each test object (one moved by a random
    /// rigid perturbation) directly, and again through their completions; report rotation
    /// error (°), translation error and the MSE of the object's points per category.
    ///
    /// Views 0 and 1 of each object are used; gascn's datasets store partials in the object
    /// frame (camera poses in views.json), so the truth is the inverse of the perturbation:
    /// a turn about up of up to --max-yaw, a tilt of up to --max-tilt and a shift of up to
    /// --max-shift of the object's half-diagonal. Errors are in the dataset's units (MSE ×1e4).
    #[command(after_help = EXIT_CODES)]
    Registration(StudyRegistrationArgs),
}

#[derive(Debug, Args)]
struct StudyRegistrationArgs {
    /// Dataset folder with at least two partial views per object (e.g. from make-dataset).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Checkpoint (default: the bundled model).
    #[arg(long, value_name = "MODEL")]
    model: Option<PathBuf>,
    /// Split: train, val or test.
    #[arg(long, default_value = "test")]
    split: String,
    /// ICP method for both arms: point-to-point or point-to-plane (completions use their
    /// learned normals, partials estimated ones).
    #[arg(long, default_value = "point-to-point")]
    method: String,
    /// ICP iteration cap.
    #[arg(long, default_value_t = 100)]
    max_iterations: usize,
    /// Largest turn about the up axis, degrees.
    #[arg(long, default_value_t = 30.0)]
    max_yaw: f64,
    /// Largest tilt about a horizontal axis, degrees.
    #[arg(long, default_value_t = 5.0)]
    max_tilt: f64,
    /// Largest shift, as a fraction of the object's bounding-box half-diagonal.
    #[arg(long, default_value_t = 0.2)]
    max_shift: f64,
    /// Seed of the perturbations.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Study at most this many objects.
    #[arg(long)]
    limit: Option<usize>,
    /// Write a picture of the object where completion helps most: partials before | after,
    /// completions before | after (source orange, destination green).
    #[arg(long, value_name = "PNG")]
    figure: Option<PathBuf>,
    /// Device: auto, cpu, cuda, cuda:N.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Print JSON (every object, the means).
    #[arg(long, conflicts_with = "markdown")]
    json: bool,
    /// Print the Markdown table (the default output too).
    #[arg(long)]
    markdown: bool,
}

#[derive(Debug, Args)]
struct RegisterArgs {
    /// The cloud to move.
    src: PathBuf,
    /// The cloud to align it to.
    dst: PathBuf,
    /// Complete both clouds with the model first and register the completions.
    #[arg(long)]
    complete: bool,
    /// Checkpoint for --complete (default: the bundled model).
    #[arg(long, value_name = "MODEL", requires = "complete")]
    model: Option<PathBuf>,
    /// point-to-point or point-to-plane.
    #[arg(long, default_value = "point-to-point")]
    method: String,
    /// Write SRC moved by the transform here.
    #[arg(short = 'o', long, value_name = "OUT")]
    output: Option<PathBuf>,
    /// Iteration cap.
    #[arg(long, default_value_t = 50)]
    max_iterations: usize,
    /// Stop when the inlier RMSE changes by less than this fraction.
    #[arg(long, default_value_t = 1e-6)]
    tolerance: f64,
    /// Reject pairs farther apart than this (clouds' units).
    #[arg(long)]
    max_distance: Option<f64>,
    /// Keep the closest fraction of pairs each iteration (trimmed ICP), in (0, 1].
    #[arg(long, default_value_t = 1.0)]
    trim: f64,
    /// Device for --complete: auto, cpu, cuda, cuda:N.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// Dataset folder (PCN layout, e.g. from make-dataset, or the PCN release).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Checkpoint to evaluate (default: the bundled model).
    #[arg(long, value_name = "MODEL", conflicts_with = "baseline")]
    model: Option<PathBuf>,
    /// Evaluate a trivial baseline instead of a model: `partial` outputs the input, resampled
    /// to --points points.
    #[arg(long, value_parser = ["partial"])]
    baseline: Option<String>,
    /// Points of the baseline's output.
    #[arg(long, default_value_t = 16_384)]
    points: usize,
    /// Split: train, val or test.
    #[arg(long, default_value = "test")]
    split: String,
    /// Metric frame: dataset (the files' units) or partial (the model's normalized frame).
    #[arg(long, default_value = "dataset")]
    frame: String,
    /// F-score threshold in the frame's units.
    #[arg(long, default_value_t = DEFAULT_TAU)]
    tau: f64,
    /// Partial view of each object to complete.
    #[arg(long, default_value_t = 0)]
    view: usize,
    /// Evaluate at most this many objects.
    #[arg(long)]
    limit: Option<usize>,
    /// Write per-object heatmaps (PLY + PNG) under this folder, by category.
    #[arg(long, value_name = "OUT_DIR")]
    heatmap: Option<PathBuf>,
    /// Top of the heatmap colour scale (default: 2 % of each ground truth's diagonal).
    #[arg(long)]
    max_distance: Option<f32>,
    /// Device: auto, cpu, cuda, cuda:N.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Arithmetic of the network's Linear layers: fp32, bf16, or auto (bf16 where the CPU has
    /// it natively — AVX512-BF16 — fp32 elsewhere).
    #[arg(long, default_value = "fp32", value_parser = ["fp32", "bf16", "auto"])]
    precision: String,
    /// Clouds per forward pass.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// libtorch threads (default: libtorch's choice; on --resume, the run's own, or this
    /// number from now on).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the table as JSON.
    #[arg(long, conflicts_with = "markdown")]
    json: bool,
    /// Print the table as Markdown in the paper's Table 1 layout.
    #[arg(long)]
    markdown: bool,
}

#[derive(Debug, Args)]
struct AblationArgs {
    /// Dataset folder (PCN layout with train/ and val/).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Folder for the variants' run folders and the comparison plots.
    #[arg(long, value_name = "OUT_DIR")]
    out: PathBuf,
    /// Sizes of every variant: paper, bottle, cpu, small, tiny.
    #[arg(long, default_value = "small", value_parser = ["paper", "bottle", "cpu", "small", "tiny"])]
    preset: String,
    /// Variants to train, comma-separated (default: all four).
    #[arg(long, value_delimiter = ',', value_parser = ["gascn", "a-folding-decoder", "b-pointnet-encoder", "pcn"])]
    variants: Vec<String>,
    /// Epochs per variant.
    #[arg(long, default_value_t = 20)]
    epochs: u64,
    /// Samples per step.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// Initial learning rate (decays per --lr-decay).
    #[arg(long, default_value_t = 1e-4)]
    lr: f64,
    /// Learning-rate decay GAMMA:EVERY — ×GAMMA every EVERY epochs, as `train`.
    #[arg(long, value_name = "GAMMA:EVERY", default_value = "0.7:40")]
    lr_decay: String,
    /// Weight α of the fine-output loss term by step, as `train --alpha` (the default model's
    /// recipe from scratch: ramp:0.1:1:1000).
    #[arg(long, value_name = "SPEC", default_value = "pcn")]
    alpha: String,
    /// Validate and keep as best an exponential moving average of the weights with this
    /// decay per step, as `train --ema` (default: the training weights).
    #[arg(long, value_name = "DECAY")]
    ema: Option<f64>,
    /// Seed of the weights and of every data choice (the same for every variant).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Validate on at most this many objects.
    #[arg(long, default_value_t = 200)]
    val_limit: usize,
    /// Points each partial is resampled to.
    #[arg(long, default_value_t = 2048)]
    partial_points: usize,
    /// Device: auto, cpu, cuda, cuda:N.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Arithmetic of the Linear layers: fp32, bf16, or auto (bf16 where the CPU has it
    /// natively — AVX512-BF16 — fp32 elsewhere).
    #[arg(long, default_value = "fp32", value_parser = ["fp32", "bf16", "auto"])]
    precision: String,
    /// libtorch threads (default: libtorch's choice; on --resume, the run's own, or this
    /// number from now on).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the summary as JSON (and no progress bars).
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct PlotArgs {
    /// Run folders, each holding a log.jsonl written by the training loop.
    #[arg(required = true, value_name = "RUN_DIR")]
    runs: Vec<PathBuf>,
    /// Folder for the PNGs (created if missing); default: the run folder when there is one
    /// run, else the current folder.
    #[arg(short = 'o', long, value_name = "OUT_DIR")]
    out_dir: Option<PathBuf>,
    /// Draw the training loss as a trailing moving average over N steps (the raw steps
    /// faintly behind it); 0 or 1 draws the raw steps only.
    #[arg(long, value_name = "N", default_value_t = 0)]
    smooth: usize,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// Dataset folder (PCN layout with train/ and, for validation, val/).
    #[arg(long, value_name = "DIR", required_unless_present = "resume")]
    data: Option<PathBuf>,
    /// Run folder to create (must not exist or be empty).
    #[arg(
        long,
        value_name = "RUN_DIR",
        required_unless_present = "resume",
        conflicts_with = "resume"
    )]
    out: Option<PathBuf>,
    /// Resume the run in this folder from its last.safetensors (--epochs may extend it).
    #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["data", "preset", "encoder", "decoder", "precision", "batch", "lr", "device", "seed", "partial_points", "complete_points", "eval_every", "val_limit", "no_augment", "alpha", "lr_decay", "lr_warmup", "init", "ema", "model_config", "repeat"])]
    resume: Option<PathBuf>,
    /// Start from these weights (a .safetensors from `gascn-cli train`; the optimiser starts
    /// fresh): continue a model on new data or with a new recipe. The same network, or one
    /// with narrower hidden layers than --model-config's, embedded so the run starts from the
    /// same function.
    #[arg(long, value_name = "CHECKPOINT")]
    init: Option<PathBuf>,
    /// Weight α of the fine-output loss term, by step: a number (constant), pcn (PCN's
    /// 0.01/0.1/0.5/1 at steps 0/10k/20k/50k), pcn:TOTAL (those milestones scaled to a run of
    /// TOTAL steps), ramp:FROM:TO:STEPS, or steps:A@STEP,B@STEP,… [default: pcn].
    #[arg(long, value_name = "SPEC")]
    alpha: Option<String>,
    /// Learning-rate decay GAMMA:EVERY — ×GAMMA every EVERY epochs [default: 0.7:40].
    #[arg(long, value_name = "GAMMA:EVERY")]
    lr_decay: Option<String>,
    /// Linear learning-rate warm-up over the first STEPS steps (for --init: fresh Adam
    /// moments would otherwise knock the trained weights back) [default: 0].
    #[arg(long, value_name = "STEPS")]
    lr_warmup: Option<u64>,
    /// Validate and keep as best.safetensors an exponential moving average of the weights
    /// with this decay per step (0.999 ≈ the last 1,000 steps) instead of the training
    /// weights; the log's eval lines then carry the training weights' CD-L1 as raw_cd_l1.
    #[arg(long, value_name = "DECAY")]
    ema: Option<f64>,
    /// Show every training object of CATEGORY (its folder name, e.g. ycb-dev) N times an
    /// epoch, in distinct views while it has them (repeatable): real meshes are few beside
    /// procedural ones but have many views.
    #[arg(long, value_name = "CATEGORY:N")]
    repeat: Vec<String>,
    /// Network preset: paper, bottle, cpu (16,384 points, sized for CPU training), small,
    /// tiny, pcn [default: small].
    #[arg(long, value_parser = ["paper", "bottle", "cpu", "small", "tiny", "pcn"])]
    preset: Option<String>,
    /// The network spelled out instead of a preset: a JSON file of every width, as
    /// `model-info --json` prints under "config". With --init of a narrower network of the
    /// same structure (wider hidden layers), its weights are embedded so the run starts
    /// from the same function.
    #[arg(long, value_name = "JSON", conflicts_with_all = ["preset", "encoder", "decoder"])]
    model_config: Option<PathBuf>,
    /// Encoder, overriding the preset's: gat (the paper's) or pointnet (PCN's; Model B).
    #[arg(long, value_parser = ["gat", "pointnet"])]
    encoder: Option<String>,
    /// Decoder, overriding the preset's: adaptive-grid (the paper's) or folding (PCN's; Model A).
    #[arg(long, value_parser = ["adaptive-grid", "folding"])]
    decoder: Option<String>,
    /// Arithmetic of the Linear layers: fp32, bf16 (fp32 weights, optimiser and loss; fast on
    /// CPUs with AVX512-BF16 or AMX and on recent GPUs, ~13× slower than fp32 where the CPU
    /// emulates it), or auto (bf16 where the CPU has it natively, fp32 elsewhere) [default: fp32].
    #[arg(long, value_parser = ["fp32", "bf16", "auto"])]
    precision: Option<String>,
    /// Total epochs of the run (default 100 for a new run; on --resume, the run's own).
    #[arg(long)]
    epochs: Option<u64>,
    /// Samples per step [default: 32].
    #[arg(long)]
    batch: Option<usize>,
    /// Initial learning rate (decays per --lr-decay) [default: 1e-4].
    #[arg(long)]
    lr: Option<f64>,
    /// Device: auto, cpu, cuda, cuda:N [default: auto].
    #[arg(long)]
    device: Option<String>,
    /// Seed of the weights and of every data choice [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Points each partial is resampled to [default: 2048].
    #[arg(long)]
    partial_points: Option<usize>,
    /// Points each complete cloud is resampled to for the training loss (validation always
    /// scores against the whole cloud): fewer make the loss's exact neighbour search cheaper
    /// at the cost of a noisier target [default: the dataset's own, 16,384].
    #[arg(long)]
    complete_points: Option<usize>,
    /// Validate every this many epochs, 0 = never [default: 1].
    #[arg(long)]
    eval_every: Option<u64>,
    /// Validate on at most this many objects [default: 200].
    #[arg(long)]
    val_limit: Option<usize>,
    /// Train without augmentation (rotation about up, ±5 % scale).
    #[arg(long)]
    no_augment: bool,
    /// libtorch threads (default: libtorch's choice; on --resume, the run's own, or this
    /// number from now on).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the summary as JSON (and no progress bar).
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct AverageArgs {
    /// Checkpoints (.safetensors written by gascn) of the same network.
    #[arg(required = true, value_name = "CHECKPOINT")]
    checkpoints: Vec<PathBuf>,
    /// The averaged checkpoint to write (atomically).
    #[arg(short = 'o', long, value_name = "OUT")]
    out: PathBuf,
    /// Relative weight of each checkpoint, comma-separated, in order [default: equal].
    #[arg(long, value_name = "W,W,…", value_delimiter = ',')]
    weights: Option<Vec<f64>>,
}

#[derive(Debug, Args)]
struct ModelInfoArgs {
    /// Preset: paper (9.5M, 16,384 points), bottle (3×3 grid, 9,216 points), small, tiny,
    /// pcn (PointNet encoder + folding decoder at PCN's sizes).
    #[arg(long, default_value = "paper", value_parser = ["paper", "bottle", "cpu", "small", "tiny", "pcn"])]
    preset: String,
    /// Encoder, overriding the preset's: gat (the paper's) or pointnet (PCN's).
    #[arg(long, value_parser = ["gat", "pointnet"], conflicts_with = "checkpoint")]
    encoder: Option<String>,
    /// Decoder, overriding the preset's: adaptive-grid (the paper's) or folding (PCN's).
    #[arg(long, value_parser = ["adaptive-grid", "folding"], conflicts_with = "checkpoint")]
    decoder: Option<String>,
    /// Describe this checkpoint (.safetensors written by gascn) instead of a preset.
    #[arg(long, value_name = "PATH", conflicts_with = "preset")]
    checkpoint: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct MakeDatasetArgs {
    /// Use gascn's procedural shape families.
    #[arg(long)]
    procedural: bool,
    /// Use every mesh file (.obj, .ply, .off, .stl) under this folder; the category is the
    /// name of the folder holding each file.
    #[arg(long, value_name = "DIR", conflicts_with = "procedural")]
    meshes: Option<PathBuf>,
    /// Output folder (created; an existing dataset there is extended, not overwritten).
    #[arg(long)]
    out: PathBuf,
    /// Procedural objects per category.
    #[arg(long, default_value_t = 100)]
    per_category: usize,
    /// Procedural categories, comma-separated (default: all).
    #[arg(long)]
    categories: Option<String>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Points per complete cloud (PCN 16384; 9216 for bottle-style sets).
    #[arg(long, default_value_t = 16384)]
    points: usize,
    /// Partial views per object.
    #[arg(long, default_value_t = 8)]
    views: usize,
    /// Sensor model: off, light or realistic.
    #[arg(long, default_value = "realistic")]
    noise: String,
    /// Depth image size, WIDTHxHEIGHT (PCN: 160x120).
    #[arg(long, default_value = "160x120")]
    resolution: String,
    /// Focal length in pixels (default: 100 scaled with the width, PCN's).
    #[arg(long)]
    focal: Option<f64>,
    /// Train,val,test fractions of each category's objects (`0,1,0`: every object to
    /// validation, for a folder of objects chosen for it).
    #[arg(long, default_value = "0.8,0.1,0.1")]
    split: String,
    /// Redraw views with fewer points than this.
    #[arg(long, default_value_t = 64)]
    min_view_points: usize,
    /// The meshes' up axis, y or z (procedural shapes are z-up).
    #[arg(long)]
    up: Option<String>,
    /// Cameras upright within this band of elevations above the horizon, MIN,MAX degrees
    /// (e.g. 10,60 for a robot looking down at a table); default: anywhere on the sphere
    /// with a random roll (PCN).
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true)]
    elevation: Option<String>,
    /// Camera protocol: fixed (every view with --resolution, --focal, --noise and
    /// --elevation, PCN's) or mixed (each view draws its own distance, focal length, image
    /// size, elevation band, sensor preset, table-plane cut and density; those four flags are
    /// then ignored).
    #[arg(long, default_value = "fixed", value_parser = ["fixed", "mixed"])]
    protocol: String,
    /// The meshes' length unit, for the sensor model (defined in metres): m, cm, mm, or
    /// metres per mesh unit (0.0254 for inches). Clouds stay in the meshes' units. Without it
    /// metres are assumed and, with the sensor on, a mesh whose bounding-box diagonal is not
    /// 0.005-10 is refused as implausible (listed as failed).
    #[arg(long, value_name = "UNIT", conflicts_with = "procedural")]
    units: Option<String>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct SampleArgs {
    /// Mesh file (.obj, .ply, .off, .stl).
    mesh: PathBuf,
    /// Output cloud (.ply, .pcd, .npy, .xyz); PLY, PCD and XYZ keep the normals.
    #[arg(short, long)]
    output: PathBuf,
    /// Number of points.
    #[arg(long, default_value_t = 16384)]
    points: usize,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Debug, Args)]
struct ScanArgs {
    /// Mesh file (.obj, .ply, .off, .stl).
    mesh: PathBuf,
    /// Output cloud; with several views, `NAME_00.EXT`, `NAME_01.EXT`, … beside it.
    #[arg(short, long)]
    output: PathBuf,
    /// Number of random views.
    #[arg(long, default_value_t = 8)]
    views: usize,
    /// Sensor model: off, light or realistic.
    #[arg(long, default_value = "realistic")]
    noise: String,
    /// Seed of the poses and the noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Depth image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "160x120")]
    resolution: String,
    /// Focal length in pixels (default: 100 scaled with the width).
    #[arg(long)]
    focal: Option<f64>,
    /// Camera distance from the mesh's bounding-box centre, in the mesh's units (default:
    /// the distance at which the whole object fits the image).
    #[arg(long)]
    distance: Option<f64>,
    /// Cameras upright within this band of elevations, MIN,MAX degrees above the horizon
    /// (default: anywhere on the sphere with a random roll, PCN's protocol).
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true)]
    elevation: Option<String>,
    /// The mesh's up axis for --elevation: z or y.
    #[arg(long, default_value = "z")]
    up: String,
    /// The mesh's length unit, for the sensor model (defined in metres): m, cm, mm, or
    /// metres per mesh unit (0.0254 for inches). The views are written in the mesh's own
    /// units. Without it metres are assumed and, with the sensor on, a mesh whose
    /// bounding-box diagonal is not 0.005-10 is refused as implausible.
    #[arg(long, value_name = "UNIT")]
    units: Option<String>,
    /// Write all views merged into one cloud at the output path.
    #[arg(long)]
    merge: bool,
}

#[derive(Debug, Args)]
struct DepthToCloudArgs {
    /// 16-bit grayscale depth PNG.
    depth: PathBuf,
    /// Pinhole intrinsics in pixels: fx,fy,cx,cy.
    #[arg(long)]
    intrinsics: String,
    /// Raw depth units per metre (1000 for millimetre PNGs, YCB's 10000 for 0.1 mm).
    #[arg(long, default_value_t = 1000.0)]
    depth_scale: f64,
    /// Mask PNG of the same size; only pixels where it is non-zero are kept.
    #[arg(long)]
    mask: Option<PathBuf>,
    /// Output cloud (.ply, .pcd, .npy, .xyz), camera frame, metres.
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Debug, Args)]
struct MetricsArgs {
    /// Predicted (completed) point cloud.
    pred: PathBuf,
    /// Ground-truth point cloud.
    gt: PathBuf,
    /// F-score threshold τ, an unsquared distance in the clouds' units.
    #[arg(long, default_value_t = DEFAULT_TAU)]
    tau: f64,
    /// Print one JSON object with raw (unscaled) values instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct ConvertArgs {
    /// Input point cloud (.ply, .pcd, .npy, .xyz/.txt/.pts).
    input: PathBuf,
    /// Output file; written atomically (a temporary file renamed into place).
    output: PathBuf,
    /// Input format, overriding the extension: ply, pcd, npy, xyz.
    #[arg(long = "from", value_name = "FORMAT")]
    from: Option<String>,
    /// Output format and encoding, overriding the extension: ply (binary little-endian),
    /// ply-ascii, ply-le, ply-be, pcd (binary), pcd-ascii, pcd-binary, pcd-compressed, npy, xyz.
    #[arg(long = "to", value_name = "FORMAT")]
    to: Option<String>,
}

#[derive(Debug, Args)]
struct InfoArgs {
    /// Point cloud to describe.
    file: PathBuf,
    /// Input format, overriding the extension: ply, pcd, npy, xyz.
    #[arg(long, value_name = "FORMAT")]
    format: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct RenderArgs {
    /// Point clouds, one panel each, left to right.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output PNG (written atomically).
    #[arg(short, long)]
    output: PathBuf,
    /// Panel size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "480x480")]
    size: String,
    /// View azimuth about the up axis, degrees.
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    azimuth: f32,
    /// View elevation above the horizontal, degrees.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    elevation: f32,
    /// The clouds' up axis: z (YCB, gascn's shapes) or y (ShapeNet/PCN).
    #[arg(long, default_value = "z")]
    up: String,
    /// Splat radius in pixels.
    #[arg(long, default_value_t = 1.5)]
    point_radius: f32,
    /// Colour every panel by each point's distance to the nearest point of this cloud (the
    /// paper's Fig. 7 error map; scale 0..--max-distance).
    #[arg(long, value_name = "CLOUD")]
    distance_to: Option<PathBuf>,
    /// Top of the distance colour scale, in the clouds' units (default: the 95th percentile).
    #[arg(long, requires = "distance_to")]
    max_distance: Option<f32>,
    /// Panel colours, comma-separated, one per input: partial, coarse, fine, truth, or
    /// #rrggbb (default: partial,coarse,fine,truth in turn; files with colours keep theirs).
    #[arg(long)]
    colors: Option<String>,
    /// Lay panels out in rows of this many (default: one row).
    #[arg(long)]
    columns: Option<usize>,
    /// Share scale and centre within consecutive groups of this many panels (e.g. 2 for
    /// partial/complete pairs of different objects; 1 frames each panel on its own). Default:
    /// every panel shares one framing.
    #[arg(long, value_name = "K")]
    frame_group: Option<usize>,
}

/// Opens `split` ("train", "val"/"valid", "test") of the dataset at `data`, and the up
/// direction to give a [`gascn_core::complete::Completer`] for it (None for z-up sets).
fn open_split(
    data: &std::path::Path,
    split: &str,
) -> Result<(gascn_core::data::Dataset, Option<[f32; 3]>)> {
    use gascn_core::data::{Dataset, Split, UpAxis};
    let split = match split {
        "train" => Split::Train,
        "val" | "valid" => Split::Val,
        "test" => Split::Test,
        other => anyhow::bail!("--split {other:?}: expected train, val or test"),
    };
    let dataset = Dataset::open(data, split)
        .with_context(|| format!("opening the {split} split of {}", data.display()))?;
    let up = match dataset.up() {
        UpAxis::Z => None,
        UpAxis::Y => Some([0.0, 1.0, 0.0]),
    };
    Ok((dataset, up))
}

/// The checkpoint at `model`, or the bundled default model.
fn load_completer(
    model: Option<&std::path::Path>,
    options: gascn_core::complete::CompleterOptions,
) -> Result<gascn_core::complete::Completer> {
    use gascn_core::complete::Completer;
    Ok(match model {
        Some(m) => Completer::from_checkpoint(m, options)?,
        None => Completer::default_model(options)?,
    })
}

/// Parses `args` and runs the chosen subcommand.
pub fn run(args: impl IntoIterator<Item = OsString>) -> Result<ExitCode> {
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version print to stdout and succeed; usage errors exit with 2.
            e.print().context("cannot print the usage message")?;
            return Ok(ExitCode::from(e.exit_code().clamp(0, 255) as u8));
        }
    };
    match cli.command {
        Command::Complete(a) => return complete::complete(&a),
        Command::Eval(a) => eval::eval(&a),
        Command::Register(a) => register::register(&a),
        Command::Study(StudyCommand::Registration(a)) => study::registration(&a),
        Command::Metrics(a) => cloud::metrics(&a),
        Command::Convert(a) => cloud::convert(&a),
        Command::Info(a) => cloud::info(&a),
        Command::Render(a) => render::render(&a),
        Command::MakeDataset(a) => {
            if !data::make_dataset(&a)? {
                return Ok(ExitCode::from(EXIT_FAILURE));
            }
            Ok(())
        }
        Command::Sample(a) => data::sample(&a),
        Command::Scan(a) => data::scan(&a),
        Command::DepthToCloud(a) => data::depth_to_cloud(&a),
        Command::ModelInfo(a) => model::model_info(&a),
        Command::Average(a) => model::average(&a),
        Command::Plot(a) => plot::plot(&a),
        Command::Train(a) => train::train(&a),
        Command::Ablation(a) => train::ablation(&a),
    }?;
    Ok(ExitCode::SUCCESS)
}

/// The progress bar of a long command: `[prefix]elapsed [bar] pos/len UNIT  message  ETA`, on
/// stderr; hidden when stdout carries machine-readable output (`--json`, `--markdown`).
pub(super) fn progress_bar(
    len: u64,
    unit: &str,
    prefix: &str,
    hidden: bool,
) -> Result<indicatif::ProgressBar> {
    let bar = if hidden {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(len)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{prefix}}{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{msg}}  ETA {{eta}}"
        ))
        .context("progress template")?
        .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    Ok(bar)
}

//! Subcommands of `gascn-cli`.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use gascn_core::chamfer::{self, CD_L1_DISPLAY_SCALE, CD_L2_DISPLAY_SCALE, DEFAULT_TAU};
use gascn_core::io::{self, Format};
use gascn_core::PointCloud;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit status for a failed command (bad input file, I/O error); usage errors exit with 2.
pub const EXIT_FAILURE: u8 = 1;

const EXIT_CODES: &str = "Exit status: 0 success; 1 the command failed (unreadable or invalid \
input, I/O error; the message names the file); 2 invalid command-line usage.";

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
        Command::Metrics(a) => metrics(&a),
        Command::Convert(a) => convert(&a),
        Command::Info(a) => info(&a),
    }?;
    Ok(ExitCode::SUCCESS)
}

fn read(path: &Path, format: Option<&str>) -> Result<PointCloud> {
    let cloud = match format {
        Some(f) => io::read_point_cloud_as(path, Format::parse(f)?)?,
        None => io::read_point_cloud(path)?,
    };
    Ok(cloud)
}

fn metrics(a: &MetricsArgs) -> Result<()> {
    let pred = read(&a.pred, None)?;
    let gt = read(&a.gt, None)?;
    let m = chamfer::metrics(&pred.points, &gt.points, a.tau)?;
    if a.json {
        let mut v = serde_json::to_value(m)?;
        v["pred"] = a.pred.display().to_string().into();
        v["gt"] = a.gt.display().to_string().into();
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("prediction    {} ({} points)", a.pred.display(), m.n_pred);
        println!("ground truth  {} ({} points)", a.gt.display(), m.n_gt);
        println!("CD-L1 x1e3    {:.4}", m.cd_l1 * CD_L1_DISPLAY_SCALE);
        println!("CD-L2 x1e4    {:.4}", m.cd_l2 * CD_L2_DISPLAY_SCALE);
        println!(
            "F-score@{}  {:.4}  (precision {:.4}, recall {:.4})",
            m.tau, m.f_score, m.precision, m.recall
        );
    }
    Ok(())
}

fn convert(a: &ConvertArgs) -> Result<()> {
    let cloud = read(&a.input, a.from.as_deref())?;
    let format = match &a.to {
        Some(f) => Format::parse(f)?,
        None => Format::from_path(&a.output)?,
    };
    io::write_point_cloud_as(&a.output, &cloud, format)?;
    eprintln!(
        "wrote {} points to {} ({})",
        cloud.len(),
        a.output.display(),
        format.name()
    );
    Ok(())
}

fn info(a: &InfoArgs) -> Result<()> {
    let cloud = read(&a.file, a.format.as_deref())?;
    let (lo, hi) = cloud.bounds().context("the cloud is empty")?;
    let n = cloud.len() as f64;
    let mut centroid = [0f64; 3];
    for p in &cloud.points {
        for d in 0..3 {
            centroid[d] += f64::from(p[d]) / n;
        }
    }
    let extent: Vec<f32> = (0..3).map(|d| hi[d] - lo[d]).collect();
    let mut attributes = vec!["x,y,z"];
    if cloud.normals.is_some() {
        attributes.push("normals");
    }
    if cloud.colors.is_some() {
        attributes.push("colors");
    }
    if a.json {
        let v = serde_json::json!({
            "file": a.file.display().to_string(),
            "points": cloud.len(),
            "min": lo, "max": hi, "extent": extent, "centroid": centroid,
            "normals": cloud.normals.is_some(), "colors": cloud.colors.is_some(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("file        {}", a.file.display());
        println!("points      {}", cloud.len());
        println!("attributes  {}", attributes.join(", "));
        println!("min         {:.6} {:.6} {:.6}", lo[0], lo[1], lo[2]);
        println!("max         {:.6} {:.6} {:.6}", hi[0], hi[1], hi[2]);
        println!(
            "extent      {:.6} {:.6} {:.6}",
            extent[0], extent[1], extent[2]
        );
        println!(
            "centroid    {:.6} {:.6} {:.6}",
            centroid[0], centroid[1], centroid[2]
        );
    }
    Ok(())
}

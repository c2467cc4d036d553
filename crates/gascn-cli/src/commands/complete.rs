//! `complete`: one scan, or a batch job over files, folders and globs.
//!
//! Batch jobs are built for schedulers: outputs are written atomically, so an output that
//! exists is complete and a rerun skips it (a killed job loses only the batch in flight);
//! a bad input is listed with its reason and the job carries on; `--shard i/n` takes every
//! n-th input of the sorted list, so n machines split one job without talking to each other.

use std::collections::{BTreeMap, BTreeSet};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use gascn_core::complete::{Completer, CompleterOptions, Completion};
use gascn_core::io::{read_point_cloud, write_point_cloud_as, Format};
use gascn_core::render::{palette, Framing, Image, Layer, RenderConfig};
use gascn_core::{Coords, Point3, PointCloud};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{CompleteArgs, EXIT_FAILURE};

/// Extensions of the point-cloud files a folder input contributes.
const CLOUD_EXTENSIONS: [&str; 6] = ["ply", "pcd", "npy", "xyz", "txt", "pts"];

pub(super) fn complete(a: &CompleteArgs) -> Result<std::process::ExitCode> {
    // A missing file is a missing file, whichever mode the arguments would pick: a name
    // without glob characters never turns into "needs --out-dir" or an empty glob.
    for spec in a.inputs.iter().filter(|s| !is_glob(s)) {
        if let Err(e) = std::fs::metadata(spec) {
            return Err(gascn_core::Error::io(spec, e).into());
        }
    }
    camera(a)?; // a malformed --camera is refused before any work
    let single = a.out_dir.is_none();
    if single {
        if a.inputs.len() != 1 || !Path::new(&a.inputs[0]).is_file() {
            bail!("several inputs, a folder or a glob need --out-dir (a batch job); -o names one output file");
        }
        if a.shard.is_some() {
            bail!("--shard splits a batch job: give --out-dir");
        }
    } else if a.output.is_some() || a.coarse.is_some() || a.png.is_some() {
        bail!("-o, --coarse and --png are for one input; a batch job writes into --out-dir");
    }
    if let Some(t) = a.threads {
        tch::set_num_threads(i32::try_from(t.max(1)).unwrap_or(i32::MAX));
    }
    let options = CompleterOptions {
        device: a.device.clone(),
        input_points: if a.input_points == 0 {
            None
        } else {
            Some(a.input_points)
        },
        up: a.up.as_deref().map(parse_up).transpose()?,
        precision: a.precision.parse()?,
        batch_size: a.batch,
        seed: 0,
        keep_input: !a.raw,
    };
    let completer = super::load_completer(a.model.as_deref(), options)?;
    if let Some(n) = a.points {
        let most = completer.config().fine_points() as usize;
        if n == 0 || n > most {
            bail!("--points {n}: this model outputs {most} fine points; choose 1..={most}");
        }
    }
    if single {
        complete_one(a, &completer)?;
        Ok(std::process::ExitCode::SUCCESS)
    } else {
        complete_many(a, &completer)
    }
}

/// `--camera X,Y,Z`, when given.
fn camera(a: &CompleteArgs) -> Result<Option<[f64; 3]>> {
    a.camera
        .as_deref()
        .map(|s| three_numbers("--camera", s, "three finite numbers X,Y,Z"))
        .transpose()
}

fn parse_up(s: &str) -> Result<[f32; 3]> {
    let named = match s.trim().to_ascii_lowercase().as_str() {
        "x" | "+x" => Some([1.0, 0.0, 0.0]),
        "-x" => Some([-1.0, 0.0, 0.0]),
        "y" | "+y" => Some([0.0, 1.0, 0.0]),
        "-y" => Some([0.0, -1.0, 0.0]),
        "z" | "+z" => Some([0.0, 0.0, 1.0]),
        "-z" => Some([0.0, 0.0, -1.0]),
        _ => None,
    };
    match named {
        Some(v) => Ok(v),
        None => {
            Ok(three_numbers("--up", s, "x, y, z, -y … or three numbers X,Y,Z")?.map(|v| v as f32))
        }
    }
}

/// `X,Y,Z` as three finite numbers; the error names the flag and what it expects.
fn three_numbers(flag: &str, s: &str, expected: &str) -> Result<[f64; 3]> {
    let parts: Option<Vec<f64>> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect();
    match parts.as_deref() {
        Some(&[x, y, z]) => Ok([x, y, z]),
        _ => bail!("{flag} {s:?}: expected {expected}"),
    }
}

/// The output cloud: the fine points with their normals, subsampled to `--points`; float64
/// positions when the input was float64 (the writers then store doubles).
fn output_cloud(c: &Completion, points: Option<usize>) -> Result<PointCloud> {
    let mut idx: Vec<usize> = (0..c.fine.len()).collect();
    if let Some(n) = points {
        // A seeded uniform subset, in the model's order (patch by patch).
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let keep = gascn_core::data::loader::resample(&idx, n, &mut rng);
        idx = keep;
        idx.sort_unstable();
    }
    let pts = idx.iter().map(|&i| c.fine[i]).collect();
    let normals = c
        .normals
        .as_ref()
        .map(|n| idx.iter().map(|&i| n[i]).collect());
    let mut cloud = PointCloud::new(pts, normals, None)?;
    if let Some(exact) = &c.fine_f64 {
        cloud.set_points_f64(idx.iter().map(|&i| exact[i]).collect());
    }
    Ok(cloud)
}

/// The coarse cloud with its normals, float64 when the input was.
fn coarse_cloud(c: &Completion) -> Result<PointCloud> {
    let mut cloud = PointCloud::new(c.coarse.clone(), c.coarse_normals.clone(), None)?;
    if let Some(exact) = &c.coarse_f64 {
        cloud.set_points_f64(exact.clone());
    }
    Ok(cloud)
}

fn default_output(input: &Path, ext: &str) -> PathBuf {
    let stem = input
        .file_stem()
        .map_or_else(|| "scan".into(), |s| s.to_string_lossy().into_owned());
    input.with_file_name(format!("{stem}.completed.{ext}"))
}

fn complete_one(a: &CompleteArgs, completer: &Completer) -> Result<()> {
    let input = PathBuf::from(&a.inputs[0]);
    let out_path = a
        .output
        .clone()
        .unwrap_or_else(|| default_output(&input, "ply"));
    let format = match &a.format {
        Some(f) => Format::parse(f)?,
        None => Format::from_path(&out_path)?,
    };
    let cloud = read_point_cloud(&input)?;
    let start = Instant::now();
    let done = completer
        .complete_seen_from(cloud.coords(), camera(a)?)
        .with_context(|| format!("completing {}", input.display()))?;
    let seconds = start.elapsed().as_secs_f64();
    let out = output_cloud(&done, a.points)?;
    write_point_cloud_as(&out_path, &out, format)?;
    if let Some(p) = &a.coarse {
        write_point_cloud_as(p, &coarse_cloud(&done)?, Format::from_path(p)?)?;
    }
    if let Some(p) = &a.png {
        picture(&cloud, &out, p)?;
    }
    if a.json {
        let v = serde_json::json!({
            "input": input,
            "output": out_path,
            "coarse": a.coarse,
            "png": a.png,
            "model": completer.name(),
            "device": format!("{:?}", completer.device()),
            "input_points": done.input_points,
            "output_points": out.len(),
            "coarse_points": done.coarse.len(),
            "normals": out.normals.is_some(),
            "float64": out.is_f64(),
            "seconds": seconds,
        });
        println!("{v}");
    } else {
        println!(
            "{} ({} points) -> {} ({} points{}) in {:.0} ms on {:?} with {}",
            input.display(),
            done.input_points,
            out_path.display(),
            out.len(),
            if out.normals.is_some() {
                ", with normals"
            } else {
                ""
            },
            seconds * 1e3,
            completer.device(),
            completer.name()
        );
        if let Some(p) = &a.coarse {
            println!(
                "coarse cloud ({} points) -> {}",
                done.coarse.len(),
                p.display()
            );
        }
        if let Some(p) = &a.png {
            println!("picture -> {}", p.display());
        }
    }
    Ok(())
}

/// Input and completion side by side, framed together, as the paper's figures.
fn picture(input: &PointCloud, out: &PointCloud, path: &Path) -> Result<()> {
    // Drawn about the input's first point, computed in float64: float32 coordinates far from
    // the origin (1e6 m) would draw as a blocky grid.
    let origin = input.coords().to_f64()[0];
    let local = |c: &PointCloud| -> Vec<Point3> {
        c.coords()
            .to_f64()
            .iter()
            .map(|p| [0, 1, 2].map(|d| (p[d] - origin[d]) as f32))
            .collect()
    };
    let (input, fine) = (local(input), local(out));
    let config = RenderConfig::default();
    let framing = Framing::fit([&input[..], &fine[..]])?;
    let left =
        gascn_core::render::render(&[Layer::solid(&input, palette::PARTIAL)], &framing, &config)?;
    // Depth shading, not normal shading: it reads the same whatever the normals' quality.
    let right =
        gascn_core::render::render(&[Layer::solid(&fine, palette::FINE)], &framing, &config)?;
    Image::hstack(&[left, right])?.write_png(path)?;
    Ok(())
}

/// One input of a batch job and where its output goes.
#[derive(Debug, Clone)]
struct Job {
    input: PathBuf,
    output: PathBuf,
}

/// Expands files, folders (recursively, cloud extensions only) and globs into jobs, sorted
/// by input path; output paths mirror each folder's layout under `out_dir`.
fn plan(inputs: &[String], out_dir: &Path, ext: &str) -> Result<Vec<Job>> {
    let mut jobs: BTreeMap<PathBuf, PathBuf> = BTreeMap::new();
    let mut add = |input: PathBuf, rel: &Path| {
        let output = out_dir.join(rel).with_extension(ext);
        jobs.insert(input, output);
    };
    for spec in inputs {
        let path = Path::new(spec);
        if path.is_dir() {
            // Never read back what this job writes (an --out-dir inside an input folder).
            let skip = std::fs::canonicalize(out_dir).ok();
            let mut stack = vec![path.to_path_buf()];
            while let Some(dir) = stack.pop() {
                if skip.is_some() && std::fs::canonicalize(&dir).ok() == skip {
                    continue;
                }
                for entry in std::fs::read_dir(&dir)
                    .with_context(|| format!("cannot read the folder {}", dir.display()))?
                {
                    let p = entry?.path();
                    if p.is_dir() {
                        stack.push(p);
                    } else if is_cloud_file(&p) {
                        let rel = p.strip_prefix(path).unwrap_or(&p).to_path_buf();
                        add(p, &rel);
                    }
                }
            }
        } else if path.is_file() {
            add(
                path.to_path_buf(),
                Path::new(path.file_name().unwrap_or_default()),
            );
        } else if is_glob(spec) {
            let mut any = false;
            for m in glob::glob(spec).with_context(|| format!("bad glob {spec:?}"))? {
                let p = m?;
                if p.is_file() {
                    any = true;
                    let name = PathBuf::from(p.file_name().unwrap_or_default());
                    add(p, &name);
                }
            }
            if !any {
                bail!("{spec}: the glob matches no file");
            }
        } else {
            bail!("{spec}: neither a file nor a folder");
        }
    }
    // Two inputs must not write one output (a.ply and a.pcd, or same names from two globs).
    let mut seen: BTreeMap<&Path, &Path> = BTreeMap::new();
    for (input, output) in &jobs {
        if let Some(first) = seen.insert(output, input) {
            bail!(
                "{} and {} would both write {}; complete them in separate jobs",
                first.display(),
                input.display(),
                output.display()
            );
        }
    }
    Ok(jobs
        .into_iter()
        .map(|(input, output)| Job { input, output })
        .collect())
}

/// Whether an input holds glob characters (`*`, `?`, `[`), so names files to look for.
fn is_glob(spec: &str) -> bool {
    spec.contains(['*', '?', '['])
}

fn is_cloud_file(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| CLOUD_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .ok_or_else(|| anyhow!("--shard {s:?}: expected I/N, e.g. 0/4"))?;
    let (i, n): (usize, usize) = (
        i.trim()
            .parse()
            .map_err(|_| anyhow!("--shard {s:?}: I is not a number"))?,
        n.trim()
            .parse()
            .map_err(|_| anyhow!("--shard {s:?}: N is not a number"))?,
    );
    if n == 0 || i >= n {
        bail!("--shard {s:?}: need 0 <= I < N");
    }
    Ok((i, n))
}

/// Removes the temporary files that a killed run of this job left beside its outputs, done
/// since or not (those of live writers stay: see [`gascn_core::io::remove_stale_temps`]).
fn remove_stale_temps(jobs: &[Job]) -> Result<()> {
    let mut by_dir: BTreeMap<&Path, BTreeSet<&OsStr>> = BTreeMap::new();
    for job in jobs {
        if let (Some(dir), Some(name)) = (job.output.parent(), job.output.file_name()) {
            by_dir.entry(dir).or_default().insert(name);
        }
    }
    for (dir, names) in by_dir {
        gascn_core::io::remove_stale_temps(dir, |target| names.contains(OsStr::new(target)))?;
    }
    Ok(())
}

fn complete_many(a: &CompleteArgs, completer: &Completer) -> Result<std::process::ExitCode> {
    let out_dir = a.out_dir.as_ref().expect("batch mode has --out-dir");
    let format = Format::parse(a.format.as_deref().unwrap_or("ply"))?;
    let ext = match format {
        Format::Ply(_) => "ply",
        Format::Pcd(_) => "pcd",
        Format::Npy => "npy",
        Format::Xyz => "xyz",
    };
    let mut jobs = plan(&a.inputs, out_dir, ext)?;
    let total_inputs = jobs.len();
    if let Some(s) = &a.shard {
        let (i, n) = parse_shard(s)?;
        jobs = jobs
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % n == i)
            .map(|(_, j)| j)
            .collect();
    }
    remove_stale_temps(&jobs)?;
    let (todo, skipped): (Vec<Job>, Vec<Job>) = jobs
        .into_iter()
        .partition(|j| a.overwrite || !j.output.is_file());
    let bar = super::progress_bar(todo.len() as u64, "clouds", "", a.json)?;
    let start = Instant::now();
    let mut failures: Vec<(PathBuf, String)> = Vec::new();
    let mut written = 0usize;
    for chunk in todo.chunks(a.batch.max(1)) {
        let mut clouds = Vec::new();
        let mut ok_jobs = Vec::new();
        for job in chunk {
            match read_point_cloud(&job.input) {
                Ok(c) => {
                    clouds.push(c);
                    ok_jobs.push(job);
                }
                Err(e) => {
                    failures.push((job.input.clone(), e.to_string()));
                    bar.inc(1);
                }
            }
        }
        let refs: Vec<Coords<'_>> = clouds.iter().map(PointCloud::coords).collect();
        let cameras = vec![camera(a)?; refs.len()];
        for (job, result) in ok_jobs
            .iter()
            .zip(completer.complete_batch_seen_from(&refs, &cameras))
        {
            let outcome = result.map_err(anyhow::Error::from).and_then(|c| {
                let cloud = output_cloud(&c, a.points)?;
                if let Some(parent) = job.output.parent() {
                    std::fs::create_dir_all(parent)
                        .with_context(|| format!("cannot create {}", parent.display()))?;
                }
                write_point_cloud_as(&job.output, &cloud, format)?;
                Ok(())
            });
            match outcome {
                Ok(()) => written += 1,
                Err(e) => failures.push((job.input.clone(), format!("{e:#}"))),
            }
            bar.inc(1);
        }
        let rate = written as f64 / start.elapsed().as_secs_f64().max(1e-9);
        bar.set_message(format!("{rate:.1} clouds/s, {} failed", failures.len()));
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    if a.json {
        let v = serde_json::json!({
            "inputs": total_inputs,
            "shard": a.shard,
            "completed": written,
            "skipped": skipped.len(),
            "failed": failures.iter().map(|(p, r)| serde_json::json!({"input": p, "reason": r})).collect::<Vec<_>>(),
            "seconds": seconds,
            "model": completer.name(),
            "out_dir": out_dir,
        });
        println!("{v}");
    } else {
        println!(
            "completed {written}, skipped {} (already done), failed {} in {seconds:.1} s -> {}",
            skipped.len(),
            failures.len(),
            out_dir.display()
        );
        for (p, r) in &failures {
            // Core errors already name the file; others get it in front.
            let shown = p.display().to_string();
            if r.contains(&shown) {
                eprintln!("failed: {r}");
            } else {
                eprintln!("failed: {shown}: {r}");
            }
        }
    }
    Ok(if failures.is_empty() {
        std::process::ExitCode::SUCCESS
    } else {
        std::process::ExitCode::from(EXIT_FAILURE)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_and_up_axes_parse() {
        assert_eq!(parse_shard("1/4").unwrap(), (1, 4));
        assert!(
            parse_shard("4/4").is_err() && parse_shard("x").is_err() && parse_shard("0/0").is_err()
        );
        assert_eq!(parse_up("-y").unwrap(), [0.0, -1.0, 0.0]);
        assert_eq!(parse_up("0, 0.5, 1").unwrap(), [0.0, 0.5, 1.0]);
        assert!(parse_up("up").is_err() && parse_up("1,2").is_err());
    }
}

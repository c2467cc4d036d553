//! Self-describing checkpoints: one safetensors file holding every variable of a [`Gascn`]
//! under its module-tree name, with the [`ModelConfig`] as JSON in the header's
//! `__metadata__` (key `gascn.config`), so a checkpoint alone rebuilds the network.
//!
//! The format is written here rather than with the `safetensors` crate: it is an 8-byte
//! little-endian header length, a JSON header `{name: {dtype, shape, data_offsets}, …,
//! "__metadata__": {string: string}}` and the raw little-endian tensor bytes — a few dozen
//! lines — and tch's own `write_safetensors` cannot store metadata. Files are readable by the
//! Python `safetensors` package (`safe_open(path, "pt").metadata()`). Variables are stored as
//! F32 (the model's dtype).

use super::{Gascn, ModelConfig, WeightInit};
use crate::error::{Error, Result};
use crate::io::write_atomic;
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use tch::{nn, Device, Kind, Tensor};

/// The metadata key holding the [`ModelConfig`] JSON.
pub const CONFIG_KEY: &str = "gascn.config";
/// The metadata key holding the writing crate's version.
pub const VERSION_KEY: &str = "gascn.version";
const FORMAT: &str = "safetensors";

/// Writes every variable of `vs` and `cfg` to `path`, atomically (a crash leaves the old file
/// or none). `extra` entries (epoch, loss, dataset …) go into the metadata too; they may not
/// use the `gascn.` prefix.
///
/// # Errors
/// [`Error::InvalidArgument`] for a reserved `extra` key; [`Error::Io`] when the file cannot
/// be written; [`Error::Torch`] from libtorch.
pub fn save_checkpoint(
    path: impl AsRef<Path>,
    vs: &nn::VarStore,
    cfg: &ModelConfig,
    extra: &BTreeMap<String, String>,
) -> Result<()> {
    let path = path.as_ref();
    if let Some(k) = extra.keys().find(|k| k.starts_with("gascn.")) {
        return Err(Error::invalid(
            "extra",
            format!("{k:?}: the gascn. prefix is reserved"),
        ));
    }
    let vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    let cfg_json = serde_json::to_string(cfg)
        .map_err(|e| Error::invalid("cfg", format!("cannot serialise: {e}")))?;
    let mut meta = BTreeMap::from([
        (CONFIG_KEY.to_string(), cfg_json),
        (
            VERSION_KEY.to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
    ]);
    meta.extend(extra.iter().map(|(k, v)| (k.clone(), v.clone())));
    write_tensors(path, &vars, &meta)
}

/// Writes `tensors` (as F32, sorted by name) and `metadata` as a safetensors file, atomically
/// through [`write_atomic`] (so a writer killed in the middle leaves only a temporary file that
/// [`crate::io::remove_stale_temps`] recognises).
///
/// # Errors
/// [`Error::Io`] when the file cannot be written; [`Error::Torch`] from libtorch.
pub(crate) fn write_tensors(
    path: &Path,
    tensors: &[(String, Tensor)],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let vars: BTreeMap<&str, &Tensor> = tensors.iter().map(|(k, t)| (k.as_str(), t)).collect();
    let mut header = Map::new();
    let mut data: Vec<u8> = Vec::new();
    for (name, t) in &vars {
        let flat = t
            .f_detach()?
            .f_to(Device::Cpu)?
            .f_to_kind(Kind::Float)?
            .f_contiguous()?
            .f_reshape([-1])?;
        let v = Vec::<f32>::try_from(&flat)?;
        let start = data.len();
        data.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        header.insert(
            (*name).to_string(),
            json!({"dtype": "F32", "shape": t.size(), "data_offsets": [start, data.len()]}),
        );
    }
    let mut meta = Map::new();
    meta.insert("format".into(), Value::from("pt"));
    for (k, v) in metadata {
        meta.insert(k.clone(), Value::from(v.as_str()));
    }
    header.insert("__metadata__".into(), Value::Object(meta));
    let mut text = Value::Object(header).to_string().into_bytes();
    // Pad with spaces so the data starts 8-byte aligned (allowed by the format).
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    write_atomic(path, |w| {
        let io = |e| Error::io(path, e);
        w.write_all(&(text.len() as u64).to_le_bytes())
            .map_err(io)?;
        w.write_all(&text).map_err(io)?;
        w.write_all(&data).map_err(io)
    })
}

/// A parsed checkpoint file: the header's tensor entries, its metadata and the data bytes.
struct Parsed {
    tensors: Map<String, Value>,
    metadata: BTreeMap<String, String>,
    bytes: Vec<u8>,
    data_start: usize,
}

fn parse(path: &Path) -> Result<Parsed> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_bytes(bytes, path)
}

/// Parses checkpoint bytes; `path` only names them in errors.
fn parse_bytes(bytes: Vec<u8>, path: &Path) -> Result<Parsed> {
    let bad = |problem: String| Error::format(path, FORMAT, problem);
    if bytes.len() < 8 {
        return Err(bad(format!(
            "{} bytes: too short for a header",
            bytes.len()
        )));
    }
    let mut len8 = [0u8; 8];
    len8.copy_from_slice(&bytes[..8]);
    let hlen = u64::from_le_bytes(len8);
    let data_start = usize::try_from(hlen)
        .ok()
        .and_then(|h| h.checked_add(8))
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| {
            bad(format!(
                "header length {hlen} exceeds the file ({} bytes): truncated or not safetensors",
                bytes.len()
            ))
        })?;
    let header: Value = serde_json::from_slice(&bytes[8..data_start])
        .map_err(|e| bad(format!("header is not JSON: {e}")))?;
    let Value::Object(mut tensors) = header else {
        return Err(bad("header is not a JSON object".into()));
    };
    let mut metadata = BTreeMap::new();
    if let Some(m) = tensors.remove("__metadata__") {
        let Value::Object(m) = m else {
            return Err(bad("__metadata__ is not an object".into()));
        };
        for (k, v) in m {
            let Value::String(s) = v else {
                return Err(bad(format!("metadata {k:?} is not a string")));
            };
            metadata.insert(k, s);
        }
    }
    Ok(Parsed {
        tensors,
        metadata,
        bytes,
        data_start,
    })
}

/// The metadata of a checkpoint (the config JSON under [`CONFIG_KEY`], the version, `extra`).
///
/// # Errors
/// [`Error::Io`] for an unreadable file, [`Error::Format`] for a corrupt one.
pub fn read_metadata(path: impl AsRef<Path>) -> Result<BTreeMap<String, String>> {
    Ok(parse(path.as_ref())?.metadata)
}

/// Reads a checkpoint written by [`save_checkpoint`] and rebuilds the network on `device`.
///
/// # Errors
/// [`Error::Io`] for an unreadable file; [`Error::Format`] naming the file for a truncated or
/// corrupt file, a missing or invalid config, or a variable that is missing, extra, of
/// another dtype or shape, or outside the data; [`Error::Torch`] from libtorch.
pub fn load_checkpoint(
    path: impl AsRef<Path>,
    device: Device,
) -> Result<(nn::VarStore, ModelConfig, Gascn)> {
    let path = path.as_ref();
    build(parse(path)?, path, device)
}

/// [`load_checkpoint`] from bytes already in memory (a model embedded in the binary);
/// `name` stands for the file in errors.
///
/// # Errors
/// As [`load_checkpoint`], without [`Error::Io`].
pub fn load_checkpoint_bytes(
    bytes: &[u8],
    name: impl AsRef<Path>,
    device: Device,
) -> Result<(nn::VarStore, ModelConfig, Gascn)> {
    let path = name.as_ref();
    build(parse_bytes(bytes.to_vec(), path)?, path, device)
}

/// The metadata of checkpoint bytes (see [`read_metadata`]).
///
/// # Errors
/// [`Error::Format`] for corrupt bytes.
pub fn read_metadata_bytes(
    bytes: &[u8],
    name: impl AsRef<Path>,
) -> Result<BTreeMap<String, String>> {
    Ok(parse_bytes(bytes.to_vec(), name.as_ref())?.metadata)
}

fn build(p: Parsed, path: &Path, device: Device) -> Result<(nn::VarStore, ModelConfig, Gascn)> {
    let bad = |problem: String| Error::format(path, FORMAT, problem);
    let cfg_json = p.metadata.get(CONFIG_KEY).ok_or_else(|| {
        bad(format!(
            "no {CONFIG_KEY} in the metadata: not a gascn checkpoint"
        ))
    })?;
    let cfg: ModelConfig =
        serde_json::from_str(cfg_json).map_err(|e| bad(format!("invalid {CONFIG_KEY}: {e}")))?;
    let vs = nn::VarStore::new(device);
    // The initial values are overwritten by the file's.
    let model = Gascn::new(&vs.root(), &cfg, WeightInit::default())
        .map_err(|e| bad(format!("invalid config: {e}")))?;
    let vars = vs.variables();
    if let Some(extra) = p.tensors.keys().find(|k| !vars.contains_key(*k)) {
        return Err(bad(format!(
            "tensor {extra:?} is not a variable of this model"
        )));
    }
    let data = &p.bytes[p.data_start..];
    for (name, var) in vars {
        let entry = p
            .tensors
            .get(&name)
            .ok_or_else(|| bad(format!("variable {name:?} is missing")))?;
        if entry.get("dtype").and_then(Value::as_str) != Some("F32") {
            return Err(bad(format!(
                "{name:?}: dtype {:?}, expected F32",
                entry.get("dtype")
            )));
        }
        let shape: Option<Vec<i64>> = entry
            .get("shape")
            .and_then(Value::as_array)
            .and_then(|a| a.iter().map(Value::as_i64).collect());
        if shape.as_deref() != Some(var.size().as_slice()) {
            return Err(bad(format!(
                "{name:?}: shape {:?}, the model expects {:?}",
                entry.get("shape"),
                var.size()
            )));
        }
        let offsets: Option<Vec<usize>> = entry
            .get("data_offsets")
            .and_then(Value::as_array)
            .and_then(|a| a.iter().map(|v| v.as_u64().map(|x| x as usize)).collect());
        let want = var.numel() * 4;
        let (start, end) = match offsets.as_deref() {
            Some(&[s, e]) if s <= e && e <= data.len() && e - s == want => (s, e),
            _ => {
                return Err(bad(format!(
                    "{name:?}: data_offsets {:?} do not hold {want} bytes inside the {}-byte data",
                    entry.get("data_offsets"),
                    data.len()
                )))
            }
        };
        let values: Vec<f32> = data[start..end]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let t = Tensor::f_from_slice(&values)?
            .f_view(var.size().as_slice())?
            .f_to(device)?;
        let mut var = var;
        tch::no_grad(|| var.f_copy_(&t))?;
    }
    Ok((vs, cfg, model))
}

/// The weighted mean of checkpoints of one network, variable by variable (weights
/// normalised to sum to 1), as a network on `device` with its variable store.
///
/// Checkpoints of one training lineage (the same network trained on from the same start)
/// lie near one minimum, and their mean lies nearer its centre than any of them: averaging
/// the shipped `cpu` weights with three later checkpoints of the lineage scored 30.69 CD-L1
/// ×1e3 on all 303 validation objects against 31.11 for the best single one. Checkpoints
/// trained apart from different initial weights do not average into a working network.
///
/// # Errors
/// [`Error::InvalidArgument`] for no checkpoints, a weight count that does not match, a
/// negative or non-finite weight or an all-zero sum, or checkpoints of different networks
/// (naming the first that differs); errors of [`load_checkpoint`].
pub fn average_checkpoints(
    paths: &[impl AsRef<Path>],
    weights: Option<&[f64]>,
    device: Device,
) -> Result<(nn::VarStore, ModelConfig, Gascn)> {
    let Some(first) = paths.first() else {
        return Err(Error::invalid("checkpoints", "nothing to average"));
    };
    let w: Vec<f64> = match weights {
        Some(w) if w.len() != paths.len() => {
            return Err(Error::invalid(
                "weights",
                format!("{} weights for {} checkpoints", w.len(), paths.len()),
            ))
        }
        Some(w) => w.to_vec(),
        None => vec![1.0; paths.len()],
    };
    let total: f64 = w.iter().sum();
    if w.iter().any(|x| !x.is_finite() || *x < 0.0) || total <= 0.0 {
        return Err(Error::invalid(
            "weights",
            format!("{w:?}: weights must be finite, non-negative and not all zero"),
        ));
    }
    let (vs, cfg, model) = load_checkpoint(first, device)?;
    let acc: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
    tch::no_grad(|| -> Result<()> {
        for t in acc.values() {
            let _ = t.shallow_clone().f_mul_scalar_(w[0] / total)?;
        }
        for (path, wi) in paths.iter().zip(&w).skip(1) {
            let path = path.as_ref();
            let (other, other_cfg, _) = load_checkpoint(path, device)?;
            if other_cfg != cfg {
                return Err(Error::invalid(
                    "checkpoints",
                    format!(
                        "{} holds another network than {}: only checkpoints of one network average",
                        path.display(),
                        first.as_ref().display()
                    ),
                ));
            }
            for (name, t) in other.variables() {
                let _ = acc[&name]
                    .shallow_clone()
                    .f_add_(&t.f_mul_scalar(wi / total)?)?;
            }
        }
        Ok(())
    })?;
    Ok((vs, cfg, model))
}

//! `model-info`: a network's configuration and trainable parameter counts; `average`: the
//! mean of checkpoints of one network.

use anyhow::{Context, Result};
use gascn_core::model::{self, checkpoint, Gascn, ModelConfig, WeightInit};
use tch::{nn::VarStore, Device};

use super::{AverageArgs, ModelInfoArgs};

pub(super) fn average(a: &AverageArgs) -> Result<()> {
    let (vs, cfg, _) =
        checkpoint::average_checkpoints(&a.checkpoints, a.weights.as_deref(), Device::Cpu)
            .context("averaging checkpoints")?;
    let sources: Vec<String> = a
        .checkpoints
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let mut extra = std::collections::BTreeMap::from([(
        "average.of".to_string(),
        serde_json::to_string(&sources)?,
    )]);
    if let Some(w) = &a.weights {
        extra.insert("average.weights".to_string(), serde_json::to_string(w)?);
    }
    checkpoint::save_checkpoint(&a.out, &vs, &cfg, &extra)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "wrote {} (the mean of {} checkpoints, {} parameters)",
        a.out.display(),
        a.checkpoints.len(),
        model::parameter_count(&vs)
    );
    Ok(())
}

pub(super) fn model_info(a: &ModelInfoArgs) -> Result<()> {
    let (vs, cfg) = match &a.checkpoint {
        Some(path) => {
            let (vs, cfg, _) = checkpoint::load_checkpoint(path, Device::Cpu)?;
            (vs, cfg)
        }
        None => {
            let mut cfg = ModelConfig::preset(&a.preset)?;
            if let Some(e) = &a.encoder {
                cfg.encoder = e.parse()?;
            }
            if let Some(d) = &a.decoder {
                cfg.decoder = d.parse()?;
            }
            let vs = VarStore::new(Device::Cpu);
            Gascn::new(&vs.root(), &cfg, WeightInit::default()).context("building the network")?;
            (vs, cfg)
        }
    };
    let total = model::parameter_count(&vs);
    let top = model::parameter_breakdown(&vs, 1);
    let parts = model::parameter_breakdown(&vs, 2);
    if a.json {
        let v = serde_json::json!({
            "config": cfg,
            "parameters": {"total": total, "modules": top, "parts": parts},
            "coarse_points": cfg.coarse,
            "fine_points": cfg.fine_points(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let source = match &a.checkpoint {
        Some(p) => format!("checkpoint {}", p.display()),
        None => format!("preset {}", a.preset),
    };
    println!("model         {source}");
    println!(
        "encoder       {}",
        serde_json::to_value(cfg.encoder)?.as_str().unwrap_or("?")
    );
    println!(
        "decoder       {}",
        serde_json::to_value(cfg.decoder)?.as_str().unwrap_or("?")
    );
    println!(
        "points        coarse {}, fine {} ({}×{} grid, side {})",
        cfg.coarse,
        cfg.fine_points(),
        cfg.grid_size,
        cfg.grid_size,
        cfg.grid_side
    );
    println!("parameters    {total} ({:.2}M)", total as f64 / 1e6);
    for (name, n) in &top {
        println!("  {name:<22}{n:>10}");
        for (part, m) in parts
            .iter()
            .filter(|(p, _)| p.starts_with(&format!("{name}.")))
        {
            println!("    {part:<20}{m:>10}");
        }
    }
    println!("config        {}", serde_json::to_string(&cfg)?);
    Ok(())
}

//! `gascn-cli render`: point clouds to a PNG.

use anyhow::{bail, Context, Result};
use gascn_core::data::UpAxis;
use gascn_core::knn;
use gascn_core::render::{palette, Coloring, Framing, Image, Layer, RenderConfig};
use gascn_core::PointCloud;

use super::cloud::read;
use super::RenderArgs;

const COLORS: [[u8; 3]; 4] = [
    palette::PARTIAL,
    palette::COARSE,
    palette::FINE,
    palette::TRUTH,
];

fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {s:?}: expected WIDTHxHEIGHT, e.g. 480x480"))?;
    let parse = |v: &str| -> Result<u32> {
        let n: u32 = v
            .trim()
            .parse()
            .with_context(|| format!("--size {s:?}: {v:?} is not a whole number"))?;
        if !(8..=8192).contains(&n) {
            bail!("--size {s:?}: each side must be within 8..=8192 pixels");
        }
        Ok(n)
    };
    Ok((parse(w)?, parse(h)?))
}

fn parse_color(name: &str) -> Result<[u8; 3]> {
    let name = name.trim();
    Ok(match name.to_ascii_lowercase().as_str() {
        "partial" => palette::PARTIAL,
        "coarse" => palette::COARSE,
        "fine" => palette::FINE,
        "truth" | "gt" => palette::TRUTH,
        hex if hex.len() == 7 && hex.starts_with('#') => {
            let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16);
            match (byte(1), byte(3), byte(5)) {
                (Ok(r), Ok(g), Ok(b)) => [r, g, b],
                _ => bail!("--colors: {name:?} is not a #rrggbb colour"),
            }
        }
        _ => {
            bail!("--colors: unknown colour {name:?}; use partial, coarse, fine, truth or #rrggbb")
        }
    })
}

pub(super) fn render(a: &RenderArgs) -> Result<()> {
    let (width, height) = parse_size(&a.size)?;
    if a.frame_group == Some(0) || a.columns == Some(0) {
        bail!("--frame-group and --columns must be at least 1");
    }
    let colors: Vec<[u8; 3]> = match &a.colors {
        Some(list) => list.split(',').map(parse_color).collect::<Result<_>>()?,
        None => COLORS.to_vec(),
    };
    if colors.is_empty() {
        bail!("--colors: no colours given");
    }
    let config = RenderConfig {
        width,
        height,
        azimuth_deg: a.azimuth,
        elevation_deg: a.elevation,
        up: UpAxis::parse(&a.up)?,
        point_radius: a.point_radius,
        ..RenderConfig::default()
    };
    let clouds: Vec<PointCloud> = a
        .inputs
        .iter()
        .map(|p| read(p, None))
        .collect::<Result<_>>()?;
    let reference = a.distance_to.as_ref().map(|p| read(p, None)).transpose()?;
    let distances: Vec<Option<Vec<f32>>> = clouds
        .iter()
        .map(|c| {
            reference
                .as_ref()
                .map(|r| -> Result<Vec<f32>> {
                    let near = knn::nearest(&c.points, &r.points)?;
                    Ok(near.distances.iter().map(|&d| d as f32).collect())
                })
                .transpose()
        })
        .collect::<Result<_>>()?;
    let hi = match (a.max_distance, &reference) {
        (Some(m), _) => m,
        (None, Some(_)) => {
            let mut all: Vec<f32> = distances.iter().flatten().flatten().copied().collect();
            all.sort_by(f32::total_cmp);
            all.get(all.len() * 95 / 100).copied().unwrap_or(1.0)
        }
        (None, None) => 1.0,
    };
    let shared = Framing::fit(clouds.iter().map(|c| &c.points[..]))?;
    let mut panels = Vec::new();
    for (i, c) in clouds.iter().enumerate() {
        let coloring = match &distances[i] {
            Some(d) => Coloring::Scalar {
                values: d,
                lo: 0.0,
                hi,
            },
            None => match &c.colors {
                Some(rgb) if a.colors.is_none() => Coloring::PerPoint(rgb),
                _ => Coloring::Solid(colors[i % colors.len()]),
            },
        };
        let layer = Layer {
            points: &c.points,
            normals: c.normals.as_deref(),
            coloring,
        };
        let framing = match a.frame_group {
            Some(k) => {
                let start = i / k * k;
                let group = &clouds[start..(start + k).min(clouds.len())];
                Framing::fit(group.iter().map(|g| &g.points[..]))?
            }
            None => shared,
        };
        panels.push(gascn_core::render::render(&[layer], &framing, &config)?);
    }
    let image = match a.columns {
        Some(c) => Image::grid(&panels, c, config.background)?,
        None => Image::hstack(&panels)?,
    };
    image.write_png(&a.output)?;
    eprintln!(
        "wrote {} ({}x{}, {} panel{})",
        a.output.display(),
        image.width,
        image.height,
        panels.len(),
        if panels.len() == 1 { "" } else { "s" }
    );
    Ok(())
}

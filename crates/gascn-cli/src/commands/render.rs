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

pub(super) fn render(a: &RenderArgs) -> Result<()> {
    let (width, height) = parse_size(&a.size)?;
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
                Some(rgb) => Coloring::PerPoint(rgb),
                None => Coloring::Solid(COLORS[i % COLORS.len()]),
            },
        };
        let layer = Layer {
            points: &c.points,
            normals: c.normals.as_deref(),
            coloring,
        };
        let framing = if a.separate_framing {
            Framing::fit([&c.points[..]])?
        } else {
            shared
        };
        panels.push(gascn_core::render::render(&[layer], &framing, &config)?);
    }
    let image = Image::hstack(&panels)?;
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

//! Procedural shape families: random but realistic household objects and furniture as
//! triangle meshes, so gascn can build training sets without downloading anything.
//!
//! Frame and units: metres at real-world size, **z up**, the object resting on `z = 0` and
//! centred on the z axis in x/y (its bounding-box centre). Furniture fronts face `-y`; long
//! tools, utensils and fruit lie along x. Every part is a closed surface wound counter-clockwise seen
//! from outside (positive signed volume); parts may interpenetrate where real objects are
//! joined (a mug handle sinks into the wall), so a mesh is a union of closed parts, not one
//! watertight solid. Open vessels (cup, mug, bowl) have a real wall: outer wall, rim, inner
//! wall and inner floor, so a depth camera looking in sees the inside.
//!
//! [`generate`] is deterministic for a `(category, seed)` pair on every machine (ChaCha8
//! seeded by a fixed hash of the category name and the seed); [`generate_many`] is parallel
//! and deterministic too (object `i` uses a seed derived from `(seed, i)`). Meshes have about
//! 1k–20k triangles.
//!
//! | category | what varies (full ranges in each [`Category`] variant's docs) |
//! |---|---|
//! | `bottle` | height, body radius, waist, shoulder start and curve (conical…boxy), neck radius and length, cap size, base bevel |
//! | `jar` | height, radius, bulge, shoulder height, neck radius and height, lid height and overhang |
//! | `can` | height, radius, dome depth; soda style (top taper) or food style (ribs count/depth) |
//! | `cup` | height, top radius, bottom/top ratio, wall curve exponent, wall and floor thickness |
//! | `mug` | height, radius, taper, wall/floor thickness; handle tube radius, reach, attach heights, C…D squareness |
//! | `bowl` | rim radius, depth, foot radius and height, wall thickness, rim flare, curve exponent |
//! | `box` | style (cereal, shoe box with lid, tissue, parcel), width/depth/height per style, edge radius |
//! | `ball` | radius (golf…basketball), round or prolate (rugby), squash, soft dents |
//! | `fruit` | kind (apple, pear, orange, lemon, banana), size, elongation, dimples/neck/tips/bend, lobes, stem |
//! | `tool` | kind (hammer, spatula, screwdriver), handle length/radius/bulge/flutes, head or blade or shaft sizes, tip style |
//! | `utensil` | kind (fork, spoon, knife, scissors, spring clamp), handle and blade or bowl or tine sizes, opening angle, ring sizes, bend |
//! | `plate` | kind (plate, deep plate, pan lid, tray, cutting board), radius or width/depth, height, foot, well, wall, knob, rim |
//! | `table` | height, round/rect top and its size and thickness, 3/4 legs or pedestal, leg style/thickness/inset, apron, shelf |
//! | `chair` | seat height/size/thickness, 4 (splayed) legs or swivel star base, back style (panel, slats, rails), height, tilt, arms |
//! | `lamp` | desk or floor height, round/square base, straight or bent pole, cone/dome shade proportions, bulb |
//! | `sofa` | width, depth, seat height, cushion count and thickness, back height/thickness, arms, back cushions, legs, rounding |
//! | `cabinet` | width, depth, height, plinth, top overhang, doors/drawers/mixed fronts, drawer rows, handle style |
//!
//! ```
//! use gascn_core::shapes::{generate, Category};
//!
//! let mug = generate(Category::Mug, 7);
//! assert!(!mug.is_empty());
//! let (lo, hi) = mug.bounds().unwrap();
//! assert!(lo[2].abs() < 1e-5); // resting on the table plane
//! assert!(hi[2] > 0.05 && hi[2] < 0.2); // a mug is about 10 cm tall
//! ```

use std::fmt;
use std::str::FromStr;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::mesh::TriMesh;

mod flatware;
mod furniture;
mod household;
pub mod primitives;

#[cfg(test)]
mod tests;

/// A closed range `lo..=hi` of a shape parameter (metres unless its name says otherwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Span(pub f32, pub f32);

impl Span {
    /// A uniform draw from the range.
    pub(crate) fn sample(self, rng: &mut ChaCha8Rng) -> f32 {
        if self.1 > self.0 {
            rng.random_range(self.0..=self.1)
        } else {
            self.0
        }
    }

    /// A log-uniform draw (for sizes spanning an order of magnitude; needs `lo > 0`).
    pub(crate) fn sample_log(self, rng: &mut ChaCha8Rng) -> f32 {
        Span(self.0.ln(), self.1.ln()).sample(rng).exp()
    }
}

/// A uniform index in `0..n` (styles, kinds).
pub(crate) fn pick(rng: &mut ChaCha8Rng, n: usize) -> usize {
    rng.random_range(0..n.max(1))
}

/// A family of procedural shapes. Sizes are metres, z up; see the [module docs](self) for the
/// frame. Each variant's docs list what varies and the ranges.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Category {
    /// Bottle, one closed surface of revolution: height 0.15–0.35 (cap included), body radius
    /// 0.025–0.045, grip waist 0–12 % of the radius, shoulder starting at 50–80 % of the body
    /// height with a superellipse curve of exponent 1 (conical) to 3 (boxy), neck radius
    /// 28–55 % of the body (≥ 9 mm) and length 0.01–0.06, screw cap 0.012–0.03 tall and
    /// 1–4 mm wider than the neck, base bevel 2–8 mm.
    Bottle,
    /// Jar with lid, one closed surface of revolution: height 0.08–0.2, radius 0.035–0.075,
    /// bulge 0–15 % (narrower at bottom and top), shoulder 10–35 % of the radius, neck 70–90 %
    /// of the radius and 4–15 mm tall, lid 0.012–0.03 tall overhanging 2–5 mm.
    Jar,
    /// Can: height 0.06–0.2, radius 0.026–0.05, domed bottom 2–8 mm deep, chamfered foot, rim
    /// 4 mm above a recessed lid; half are soda cans (top taper of 6–15 % over 6–16 mm), half
    /// food cans (0–10 horizontal ribs, 0.4–1.2 mm deep).
    Can,
    /// Cup, open with a wall: height 0.07–0.13, top radius 0.03–0.05, bottom radius 60–95 % of
    /// the top, wall curve `r ∝ (z/h)^p` with `p` 0.6–1.8, wall 2–5 mm, floor 4–10 mm.
    Cup,
    /// Mug, open with a wall, plus handle: height 0.08–0.12, radius 0.035–0.05, taper −10 to
    /// +12 %, wall 3–6 mm, floor 6–12 mm; handle tube radius 5–8 mm reaching 0.02–0.035 out,
    /// attached at 70–85 % and 15–35 % of the height, superellipse loop exponent 2 (C) to 5 (D).
    Mug,
    /// Bowl, open with a wall: rim radius 0.06–0.14, depth 35–70 % of the radius, foot radius
    /// 30–55 % of the radius and foot ring 0–8 mm, wall 3–7 mm, rim flare 0–10 %, curve
    /// exponent 0.85–1.25.
    Bowl,
    /// Box (package), a rounded box with edge radius 1–6 mm in one of four styles (width ×
    /// depth × height): cereal 0.18–0.3 × 0.05–0.08 × 0.25–0.35, shoe box 0.28–0.36 ×
    /// 0.17–0.22 × 0.1–0.13 with a lid 0.025–0.04 tall overhanging 3 mm, tissue 0.22–0.26 ×
    /// 0.11–0.13 × 0.08–0.1, parcel 0.05–0.2 on each side.
    Box,
    /// Ball: radius 0.02–0.125 (log-uniform: golf ball to basketball); 80 % round, squashed
    /// vertically to 95–100 %, 20 % prolate (rugby, aspect 1.45–1.8, lying along x); soft
    /// dents up to 1.2 % of the radius.
    Ball,
    /// Fruit, one of five kinds with lobe noise of 1–4 % of the radius: apple (radius
    /// 0.035–0.05, top widening 0–12 %, stem dimple 6–18 %), pear (radius 0.03–0.045,
    /// elongation 1.3–1.7, neck narrowing 35–55 %), orange (radius 0.03–0.05, squash 85–100 %,
    /// peel texture), lemon (radius 0.025–0.035, elongation 1.2–1.45, pointed tips 8–20 %,
    /// lying along x), banana (half-length 0.08–0.11, radius 0.016–0.021, squarish section,
    /// bent with radius 0.12–0.22); apples and pears have a 8–22 mm stem 75 % of the time.
    Fruit,
    /// Tool lying along x, one of three kinds: hammer (handle 0.25–0.33 long, radius
    /// 0.012–0.017; head 0.09–0.13 long, 0.022–0.032 thick, with striking face and wedge peen),
    /// spatula (handle 0.15–0.22, radius 8–12 mm; blade 0.08–0.12 × 0.05–0.09 × 2–4 mm lying
    /// flat), screwdriver (handle 0.08–0.13, radius 0.011–0.018, 0 or 3–8 flutes 4–10 % deep;
    /// shaft 0.07–0.15, radius 2.5–4 mm; cone or flat tip). Handles bulge 0–20 %.
    Tool,
    /// Utensil lying flat along x, one of five kinds: fork (flat handle 0.09–0.13 long,
    /// 0.01–0.022 wide, 2.5–7 mm thick, narrowing to a neck; head 0.018–0.028 wide; 3–4
    /// tines 0.028–0.045 long), spoon (the same handle; an oval bowl 0.014–0.024 in radius,
    /// stretched 1.25–1.7× along the handle, 5–11 mm deep), knife (handle 0.085–0.12 ×
    /// 0.014–0.022 × 6–14 mm; blade 0.08–0.15 × 0.014–0.03 × 1.5–3 mm curving to a point),
    /// scissors (blades 0.055–0.11 long, 9–16 mm wide at the pivot, opened 0.03–0.3 rad each
    /// side; finger rings 0.01–0.02 in radius, tube 2.5–4.5 mm, stretched up to 1.6×) or a
    /// spring clamp (jaws 0.03–0.06, handles 0.06–0.12 opened 0.12–0.35 rad each side, levers
    /// 0.012–0.026 wide and 8–18 mm thick, a coil spring at the pivot). Cutlery is bent with a
    /// radius of 0.6–2 m, so both ends lift off the table.
    Utensil,
    /// Plate or other flat dish, one of five kinds: dinner plate or saucer (rim radius
    /// 0.07–0.15, height 0.012–0.03), deep plate (height 0.03–0.055) — both with a foot ring
    /// at 35–60 % of the radius, a flat well to 50–75 % and a 3–6 mm wall — pan lid (a dome
    /// shell of radius 0.09–0.15, 0.012–0.04 high, 2.5–4 mm thick, a rim bead and a knob
    /// 0.008–0.016 in radius, 0.012–0.03 tall), tray (0.22–0.45 × 0.14–0.32, 5–15 mm thick,
    /// with a rim 0.012–0.03 high all round) or cutting board (the same sizes, 0.01–0.03 thick).
    Plate,
    /// Table: height 0.45–1.05; top rectangular (width 0.6–1.8, depth 50–100 % of it, ≤ 1.0)
    /// or round (diameter 0.5–1.2, 40 %), 0.02–0.05 thick; 30 % a pedestal (column radius
    /// 0.035–0.07, disc or 4-spoke foot), else 4 legs (3 or 4 under round tops), square, round
    /// or tapered, 0.03–0.07 thick, inset 0.03–0.1; rectangular tops: apron 0.05–0.1 tall
    /// (50 %), low tables (< 0.6) a lower shelf (40 %).
    Table,
    /// Chair: seat height 0.42–0.5, seat 0.4–0.55 wide, 0.38–0.52 deep, 0.03–0.07 thick;
    /// 75 % four legs (square, round or tapered; 0.025–0.05 thick; feet splayed 0–0.06),
    /// 25 % a swivel base with 4–5 spokes of reach 0.26–0.34 and casters; back 0.3–0.55 above
    /// the seat, 0.02–0.045 thick, tilted 0–0.26 rad, as a panel, 2–6 vertical slats or 2–4
    /// horizontal rails; arms 0.18–0.25 above the seat (35 %).
    Chair,
    /// Lamp: desk (height 0.3–0.6) or floor (1.2–1.7, 40 %); round domed or square base
    /// (radius 0.06–0.14, ×1.4 for floor lamps; 0.012–0.04 tall); pole radius 6–14 mm,
    /// straight or (40 %) bent over an arc of radius 0.08–0.25 through 1.6–2.8 rad; shade as a
    /// cone or dome shell 3 mm thick, wide-end radius 10–17.5 % of the (desk-equivalent)
    /// height (≥ 0.06), narrow end 40–95 % of that, height 60–120 % of it; bulb 22–35 mm.
    Lamp,
    /// Sofa: width 1.4–2.4, depth 0.8–1.0, seat height 0.38–0.48, cushions 0.1–0.18 thick
    /// (1–3 seat cushions), back top 0.7–0.95 and 0.15–0.25 thick, arms 0.1–0.25 wide and
    /// 0.5–0.7 tall (none 15 %), tilted back cushions 0.1–0.18 deep (60 %), legs up to 0.12
    /// (none below 0.03), upholstery rounding 0.015–0.05.
    Sofa,
    /// Cabinet: width 0.4–1.2, depth 0.35–0.6, height 0.5–2.0; plinth up to 0.1 (none below
    /// 0.02) inset 0.02–0.05; a top 0.02–0.04 thick overhanging 0–0.03 (50 %); fronts as
    /// doors (1–2 columns, split in two rows above 1.3), 2–5 drawers, or 1–2 drawers over
    /// doors; bar, knob or no handles.
    Cabinet,
}

impl Category {
    /// Every category, household first.
    pub const ALL: [Category; 17] = [
        Category::Bottle,
        Category::Jar,
        Category::Can,
        Category::Cup,
        Category::Mug,
        Category::Bowl,
        Category::Box,
        Category::Ball,
        Category::Fruit,
        Category::Tool,
        Category::Utensil,
        Category::Plate,
        Category::Table,
        Category::Chair,
        Category::Lamp,
        Category::Sofa,
        Category::Cabinet,
    ];

    /// The household / robotics-manipulation objects (bottle … plate).
    #[must_use]
    pub fn household() -> &'static [Category] {
        &Category::ALL[..12]
    }

    /// The ShapeNet-like furniture (table, chair, lamp, sofa, cabinet).
    #[must_use]
    pub fn furniture() -> &'static [Category] {
        &Category::ALL[12..]
    }

    /// The snake_case name, as parsed by [`FromStr`].
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Category::Bottle => "bottle",
            Category::Jar => "jar",
            Category::Can => "can",
            Category::Cup => "cup",
            Category::Mug => "mug",
            Category::Bowl => "bowl",
            Category::Box => "box",
            Category::Ball => "ball",
            Category::Fruit => "fruit",
            Category::Tool => "tool",
            Category::Utensil => "utensil",
            Category::Plate => "plate",
            Category::Table => "table",
            Category::Chair => "chair",
            Category::Lamp => "lamp",
            Category::Sofa => "sofa",
            Category::Cabinet => "cabinet",
        }
    }

    /// A one-line description.
    #[must_use]
    pub fn description(self) -> &'static str {
        match self {
            Category::Bottle => "bottle with body, shoulder, neck and screw cap",
            Category::Jar => "wide jar with short neck and lid",
            Category::Can => "drink or food can with domed bottom and rims",
            Category::Cup => "open tapered cup with wall thickness",
            Category::Mug => "open mug with a handle",
            Category::Bowl => "open bowl with a curved wall and foot",
            Category::Box => "rounded package box: cereal, shoe box, tissue or parcel",
            Category::Ball => "sports ball, round or prolate",
            Category::Fruit => "apple, pear, orange, lemon or banana",
            Category::Tool => "hammer, spatula or screwdriver lying flat",
            Category::Utensil => "fork, spoon, knife, scissors or spring clamp lying flat",
            Category::Plate => "plate, deep plate, pan lid, tray or cutting board",
            Category::Table => "table with round or rectangular top on legs or a pedestal",
            Category::Chair => "chair with legs or swivel base, back and optional arms",
            Category::Lamp => "desk or floor lamp with base, pole and shade",
            Category::Sofa => "sofa with base, back, arms and cushions",
            Category::Cabinet => "cabinet with doors or drawers on a plinth",
        }
    }

    /// Whether the category is an open vessel with a visible inside (cup, mug, bowl).
    #[must_use]
    pub fn is_open_vessel(self) -> bool {
        matches!(self, Category::Cup | Category::Mug | Category::Bowl)
    }
}

impl fmt::Display for Category {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Category {
    type Err = Error;

    /// Parses a snake_case name (`"bottle"`, `"cabinet"`, ...); ASCII case is ignored.
    fn from_str(s: &str) -> Result<Self> {
        let wanted = s.trim().to_ascii_lowercase();
        Category::ALL
            .iter()
            .copied()
            .find(|c| c.name() == wanted)
            .ok_or_else(|| {
                let names: Vec<&str> = Category::ALL.iter().map(|c| c.name()).collect();
                Error::invalid(
                    "category",
                    format!("unknown shape category {s:?}; valid: {}", names.join(", ")),
                )
            })
    }
}

use crate::seed::{fnv1a, splitmix64 as mix};

/// The random stream of one `(category, seed)` pair.
fn rng_for(category: Category, seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(fnv1a(category.name().as_bytes()) ^ mix(seed)))
}

/// The seed of object `index` in [`generate_many`] with base seed `seed`.
#[must_use]
pub fn item_seed(seed: u64, index: u64) -> u64 {
    mix(seed ^ mix(index.wrapping_add(0x5eed)))
}

/// One random object of `category` for `seed`: metres, z up, resting on `z = 0`, centred on
/// the z axis in x/y. Deterministic: the same `(category, seed)` gives the same mesh on every
/// machine. The mesh is valid (finite, indices in range) with no degenerate triangles.
#[must_use]
pub fn generate(category: Category, seed: u64) -> TriMesh {
    let mut rng = rng_for(category, seed);
    let mut mesh = match category {
        Category::Bottle => household::bottle(&mut rng),
        Category::Jar => household::jar(&mut rng),
        Category::Can => household::can(&mut rng),
        Category::Cup => household::cup(&mut rng),
        Category::Mug => household::mug(&mut rng),
        Category::Bowl => household::bowl(&mut rng),
        Category::Box => household::package(&mut rng),
        Category::Ball => household::ball(&mut rng),
        Category::Fruit => household::fruit(&mut rng),
        Category::Tool => household::tool(&mut rng),
        Category::Utensil => flatware::utensil(&mut rng),
        Category::Plate => flatware::dish(&mut rng),
        Category::Table => furniture::table(&mut rng),
        Category::Chair => furniture::chair(&mut rng),
        Category::Lamp => furniture::lamp(&mut rng),
        Category::Sofa => furniture::sofa(&mut rng),
        Category::Cabinet => furniture::cabinet(&mut rng),
    };
    place_on_ground(&mut mesh);
    mesh.drop_degenerate();
    mesh
}

/// `count` objects of `category`, object `i` being `generate(category, item_seed(seed, i))`;
/// built in parallel with rayon, identical for any thread count.
#[must_use]
pub fn generate_many(category: Category, count: usize, seed: u64) -> Vec<TriMesh> {
    (0..count as u64)
        .into_par_iter()
        .map(|i| generate(category, item_seed(seed, i)))
        .collect()
}

/// Shifts the mesh so its lowest point is at `z = 0` and its x/y bounding-box centre on the
/// z axis.
fn place_on_ground(mesh: &mut TriMesh) {
    if let Some((lo, hi)) = mesh.bounds() {
        let shift = [-0.5 * (lo[0] + hi[0]), -0.5 * (lo[1] + hi[1]), -lo[2]];
        primitives::translate(mesh, shift);
    }
}

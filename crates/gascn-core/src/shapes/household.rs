//! Household / robotics objects: bottle, jar, can, cup, mug, bowl, box, ball, fruit, tool.
//!
//! Each builder draws its parameters from the ranges named in its `ranges` module (metres
//! unless noted) and returns the object in its own frame; [`super::generate`] then puts it on
//! the ground plane. The ranges here are the ones the [`super::Category`] docs quote.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::primitives::{
    add, align_z, bend_x_up, blob, cylinder_between, normalize, open_vessel, revolve, rotate_y,
    rounded_box_between, scale, sub, sweep_tube, Profile, SmoothNoise,
};
use super::{pick, Span};
use crate::mesh::TriMesh;

/// Segments around the axis of the bigger revolved bodies (bottles, cups, bowls).
const BODY_SEGMENTS: usize = 48;
/// Segments around small revolved parts (stems, shafts, handles).
const SMALL_SEGMENTS: usize = 16;

// ---------------------------------------------------------------------------------------------
// Bottle
// ---------------------------------------------------------------------------------------------

mod bottle {
    use super::Span;
    pub const HEIGHT: Span = Span(0.15, 0.35);
    pub const BODY_RADIUS: Span = Span(0.025, 0.045);
    /// Neck radius as a fraction of the body radius.
    pub const NECK_FRACTION: Span = Span(0.28, 0.55);
    pub const MIN_NECK_RADIUS: f32 = 0.009;
    pub const NECK_LENGTH: Span = Span(0.01, 0.06);
    pub const CAP_HEIGHT: Span = Span(0.012, 0.03);
    /// Cap radius minus neck radius.
    pub const CAP_OVERHANG: Span = Span(0.001, 0.004);
    /// Height where the shoulder starts, as a fraction of the height below the neck.
    pub const SHOULDER_START: Span = Span(0.5, 0.8);
    /// Superellipse exponent of the shoulder: 1 is conical, 2 round, 3 boxy.
    pub const SHOULDER_EXPONENT: Span = Span(1.0, 3.0);
    /// Depth of the grip waist as a fraction of the body radius.
    pub const WAIST: Span = Span(0.0, 0.12);
    pub const BASE_BEVEL: Span = Span(0.002, 0.008);
}

/// Bottle: one closed surface of revolution (body, shoulder, neck, screw cap).
pub(crate) fn bottle(rng: &mut ChaCha8Rng) -> TriMesh {
    use bottle as b;
    let height = b::HEIGHT.sample(rng);
    let radius = b::BODY_RADIUS.sample(rng);
    let neck_r = (radius * b::NECK_FRACTION.sample(rng)).max(b::MIN_NECK_RADIUS);
    let cap_h = b::CAP_HEIGHT.sample(rng);
    let cap_r = neck_r + b::CAP_OVERHANG.sample(rng);
    let z_cap = height - cap_h;
    let z_neck = z_cap - b::NECK_LENGTH.sample(rng).min(0.3 * z_cap);
    let z_shoulder = z_neck * b::SHOULDER_START.sample(rng);
    let q = b::SHOULDER_EXPONENT.sample(rng);
    let waist = b::WAIST.sample(rng);
    let bevel = b::BASE_BEVEL.sample(rng);

    let mut p = Profile::new();
    p.push(0.0, 0.0);
    p.push(radius - bevel, 0.0);
    p.curve(4, |t| {
        let a = t * FRAC_PI_2;
        [radius - bevel + bevel * a.sin(), bevel * (1.0 - a.cos())]
    });
    p.curve(14, |t| {
        let z = bevel + t * (z_shoulder - bevel);
        [radius * (1.0 - waist * (PI * t).sin()), z]
    });
    p.curve(16, |t| {
        // Superellipse quarter from (radius, z_shoulder) to (neck_r, z_neck).
        let r = neck_r + (radius - neck_r) * (1.0 - t.powf(q)).max(0.0).powf(1.0 / q);
        [r, z_shoulder + t * (z_neck - z_shoulder)]
    });
    p.push(neck_r, z_cap);
    cap(&mut p, cap_r, z_cap, height);
    revolve(&p.points, BODY_SEGMENTS, false)
}

/// A screw cap / lid on a profile: out to `r` at `z0`, up to `z1` with a rounded top edge,
/// closed at the axis.
fn cap(p: &mut Profile, r: f32, z0: f32, z1: f32) {
    let round = (0.25 * (z1 - z0)).min(0.3 * r);
    p.push(r, z0);
    p.push(r, z1 - round);
    p.curve(3, |t| {
        let a = t * FRAC_PI_2;
        [r - round + round * a.cos(), z1 - round + round * a.sin()]
    });
    p.push(0.0, z1);
}

// ---------------------------------------------------------------------------------------------
// Jar
// ---------------------------------------------------------------------------------------------

mod jar {
    use super::Span;
    pub const HEIGHT: Span = Span(0.08, 0.2);
    pub const RADIUS: Span = Span(0.035, 0.075);
    /// How much narrower the body is at its bottom and top than at mid height (fraction).
    pub const BULGE: Span = Span(0.0, 0.15);
    /// Neck radius as a fraction of the body radius.
    pub const NECK_FRACTION: Span = Span(0.7, 0.9);
    /// Shoulder height as a fraction of the body radius.
    pub const SHOULDER: Span = Span(0.1, 0.35);
    pub const NECK_HEIGHT: Span = Span(0.004, 0.015);
    pub const LID_HEIGHT: Span = Span(0.012, 0.03);
    pub const LID_OVERHANG: Span = Span(0.002, 0.005);
}

/// Jar: wide body, shoulder, short neck and a lid, one closed surface of revolution.
pub(crate) fn jar(rng: &mut ChaCha8Rng) -> TriMesh {
    use jar as j;
    let height = j::HEIGHT.sample(rng);
    let radius = j::RADIUS.sample(rng);
    let bulge = j::BULGE.sample(rng);
    let neck_r = radius * j::NECK_FRACTION.sample(rng);
    let shoulder = radius * j::SHOULDER.sample(rng);
    let lid_h = j::LID_HEIGHT.sample(rng);
    let lid_r = neck_r + j::LID_OVERHANG.sample(rng);
    let z_lid = height - lid_h;
    let z_neck = z_lid - j::NECK_HEIGHT.sample(rng);
    let z_body = (z_neck - shoulder).max(0.4 * z_neck);
    let body_r = |t: f32| radius * (1.0 - bulge * (2.0 * t - 1.0).powi(2));
    let bevel = 0.1 * radius;

    let mut p = Profile::new();
    p.push(0.0, 0.0);
    p.push(body_r(0.0) - bevel, 0.0);
    p.push(body_r(0.0), bevel);
    p.curve(12, |t| [body_r(t), bevel + t * (z_body - bevel)]);
    let top_r = body_r(1.0);
    p.curve(8, |t| {
        let a = t * FRAC_PI_2;
        [
            neck_r + (top_r - neck_r) * a.cos(),
            z_body + (z_neck - z_body) * a.sin(),
        ]
    });
    p.push(neck_r, z_lid);
    cap(&mut p, lid_r, z_lid, height);
    revolve(&p.points, BODY_SEGMENTS, false)
}

// ---------------------------------------------------------------------------------------------
// Can
// ---------------------------------------------------------------------------------------------

mod can {
    use super::Span;
    pub const HEIGHT: Span = Span(0.06, 0.2);
    pub const RADIUS: Span = Span(0.026, 0.05);
    /// Depth of the domed bottom.
    pub const DOME: Span = Span(0.002, 0.008);
    /// Soda-style top taper: radius loss as a fraction of the radius (food cans: 0).
    pub const TAPER: Span = Span(0.06, 0.15);
    pub const TAPER_HEIGHT: Span = Span(0.006, 0.016);
    /// Food-can ribs: count and radial amplitude.
    pub const RIBS: (usize, usize) = (0, 10);
    pub const RIB_AMPLITUDE: Span = Span(0.0004, 0.0012);
    pub const SODA_PROBABILITY: f64 = 0.5;
    /// Rim height above the recessed lid.
    pub const RIM: f32 = 0.004;
}

/// Can: cylinder with a domed bottom, rolled rims and a recessed lid; soda style tapers at the
/// top, food style has ribs.
pub(crate) fn can(rng: &mut ChaCha8Rng) -> TriMesh {
    use can as c;
    let height = c::HEIGHT.sample(rng);
    let radius = c::RADIUS.sample(rng);
    let dome = c::DOME.sample(rng);
    let soda = rng.random_bool(c::SODA_PROBABILITY);
    let (top_r, taper_h, ribs, rib_amp) = if soda {
        let t = c::TAPER.sample(rng);
        (radius * (1.0 - t), c::TAPER_HEIGHT.sample(rng), 0, 0.0)
    } else {
        let n = rng.random_range(c::RIBS.0..=c::RIBS.1);
        (radius * 0.97, 0.004, n, c::RIB_AMPLITUDE.sample(rng))
    };
    let foot = 0.85 * radius;
    let chamfer = 0.01f32.min(0.1 * height);
    let z_wall_top = height - c::RIM - taper_h;

    let mut p = Profile::new();
    p.push(0.0, dome);
    p.push(foot, 0.0);
    p.push(radius, chamfer);
    p.curve(24, |t| {
        let z = chamfer + t * (z_wall_top - chamfer);
        let rib = rib_amp * (TAU * ribs as f32 * t).sin().powi(2);
        [radius + rib, z]
    });
    p.curve(4, |t| {
        let s = 0.5 - 0.5 * (PI * t).cos();
        [radius + (top_r - radius) * s, z_wall_top + t * taper_h]
    });
    p.push(top_r, height);
    let lid_r = top_r - 0.002;
    p.push(lid_r, height);
    p.push(lid_r - 0.001, height - c::RIM);
    p.push(0.0, height - c::RIM);
    revolve(&p.points, BODY_SEGMENTS, false)
}

// ---------------------------------------------------------------------------------------------
// Cup
// ---------------------------------------------------------------------------------------------

mod cup {
    use super::Span;
    pub const HEIGHT: Span = Span(0.07, 0.13);
    pub const TOP_RADIUS: Span = Span(0.03, 0.05);
    /// Bottom radius as a fraction of the top radius.
    pub const BOTTOM_FRACTION: Span = Span(0.6, 0.95);
    pub const WALL: Span = Span(0.002, 0.005);
    pub const FLOOR: Span = Span(0.004, 0.01);
    /// Wall curve `r(z) ∝ (z/h)^p`: < 1 bulges out low, > 1 flares at the rim.
    pub const CURVE_EXPONENT: Span = Span(0.6, 1.8);
}

/// Cup: open tapered vessel with a wall and floor.
pub(crate) fn cup(rng: &mut ChaCha8Rng) -> TriMesh {
    use cup as c;
    let height = c::HEIGHT.sample(rng);
    let top = c::TOP_RADIUS.sample(rng);
    let bottom = top * c::BOTTOM_FRACTION.sample(rng);
    let wall = c::WALL.sample(rng);
    let floor = c::FLOOR.sample(rng);
    let exponent = c::CURVE_EXPONENT.sample(rng);
    let bevel = 0.5 * floor;
    let mut p = Profile::new();
    p.push(bottom - bevel, 0.0);
    p.push(bottom, bevel);
    p.curve(20, |t| {
        [
            bottom + (top - bottom) * t.powf(exponent),
            bevel + t * (height - bevel),
        ]
    });
    open_vessel(&p.points, wall, floor, BODY_SEGMENTS)
}

// ---------------------------------------------------------------------------------------------
// Mug
// ---------------------------------------------------------------------------------------------

mod mug {
    use super::Span;
    pub const HEIGHT: Span = Span(0.08, 0.12);
    pub const RADIUS: Span = Span(0.035, 0.05);
    /// Top radius / bottom radius − 1 (negative: narrower at the top).
    pub const TAPER: Span = Span(-0.1, 0.12);
    pub const WALL: Span = Span(0.003, 0.006);
    pub const FLOOR: Span = Span(0.006, 0.012);
    pub const HANDLE_TUBE: Span = Span(0.005, 0.008);
    pub const HANDLE_REACH: Span = Span(0.02, 0.035);
    /// Heights of the handle's attachments as fractions of the mug height.
    pub const HANDLE_TOP: Span = Span(0.7, 0.85);
    pub const HANDLE_BOTTOM: Span = Span(0.15, 0.35);
    /// Superellipse exponent of the handle loop: 2 is a C, larger a squarer D.
    pub const HANDLE_SQUARENESS: Span = Span(2.0, 5.0);
}

/// Mug: near-cylindrical open vessel plus a swept-tube handle whose ends sink into the wall.
pub(crate) fn mug(rng: &mut ChaCha8Rng) -> TriMesh {
    use mug as m;
    let height = m::HEIGHT.sample(rng);
    let radius = m::RADIUS.sample(rng);
    let top = radius * (1.0 + m::TAPER.sample(rng));
    let wall = m::WALL.sample(rng);
    let floor = m::FLOOR.sample(rng);
    let bevel = 0.4 * wall;
    let outer_r = |z: f32| radius + (top - radius) * (z / height);
    let mut p = Profile::new();
    p.push(radius - bevel, 0.0);
    p.push(radius, bevel);
    p.line_to(top, height, 12);
    let mut mesh = open_vessel(&p.points, wall, floor, 64);

    let tube = m::HANDLE_TUBE.sample(rng);
    let reach = m::HANDLE_REACH.sample(rng);
    let z_top = height * m::HANDLE_TOP.sample(rng);
    let z_bottom = height * m::HANDLE_BOTTOM.sample(rng);
    let n = m::HANDLE_SQUARENESS.sample(rng);
    let (z_mid, half) = (0.5 * (z_top + z_bottom), 0.5 * (z_top - z_bottom));
    let sink = 0.5 * wall; // handle ends stop inside the wall, hiding their caps
    let mut path = vec![[outer_r(z_top) - sink, 0.0, z_top]];
    const HANDLE_STEPS: usize = 28;
    for k in 0..=HANDLE_STEPS {
        let a = FRAC_PI_2 - PI * k as f32 / HANDLE_STEPS as f32;
        let (s, c) = a.sin_cos();
        let z = z_mid + half * s.signum() * s.abs().powf(2.0 / n);
        let x = outer_r(z) + reach * c.abs().powf(2.0 / n);
        path.push([x, 0.0, z]);
    }
    path.push([outer_r(z_bottom) - sink, 0.0, z_bottom]);
    mesh.append(&sweep_tube(&path, tube, 12));
    mesh
}

// ---------------------------------------------------------------------------------------------
// Bowl
// ---------------------------------------------------------------------------------------------

mod bowl {
    use super::Span;
    pub const RADIUS: Span = Span(0.06, 0.14);
    /// Height as a fraction of the rim radius.
    pub const DEPTH_FRACTION: Span = Span(0.35, 0.7);
    /// Foot radius as a fraction of the rim radius.
    pub const FOOT_FRACTION: Span = Span(0.3, 0.55);
    pub const FOOT_HEIGHT: Span = Span(0.0, 0.008);
    pub const WALL: Span = Span(0.003, 0.007);
    /// Outward flare of the rim as a fraction of the radius.
    pub const FLARE: Span = Span(0.0, 0.1);
    /// Exponent on the wall's rise: < 1 rounder bottom, > 1 flatter.
    pub const RISE_EXPONENT: Span = Span(0.85, 1.25);
}

/// Bowl: open vessel with a curved wall (horizontal at the foot, vertical at the rim).
pub(crate) fn bowl(rng: &mut ChaCha8Rng) -> TriMesh {
    use bowl as b;
    let radius = b::RADIUS.sample(rng);
    let height = radius * b::DEPTH_FRACTION.sample(rng);
    let foot = radius * b::FOOT_FRACTION.sample(rng);
    let foot_h = b::FOOT_HEIGHT.sample(rng);
    let wall = b::WALL.sample(rng);
    let flare = radius * b::FLARE.sample(rng);
    let q = b::RISE_EXPONENT.sample(rng);
    let mut p = Profile::new();
    p.push(foot, 0.0);
    if foot_h > 0.001 {
        p.push(foot, foot_h);
    }
    let base = foot_h.max(0.0);
    let wall_r = radius - flare;
    p.curve(24, |t| {
        let a = t * FRAC_PI_2;
        let r = foot + (wall_r - foot) * a.sin() + flare * t.powi(4);
        let z = base + (height - base) * (1.0 - a.cos()).powf(q);
        [r, z]
    });
    open_vessel(&p.points, wall, base + 1.2 * wall, 64)
}

// ---------------------------------------------------------------------------------------------
// Box
// ---------------------------------------------------------------------------------------------

mod package {
    use super::Span;
    /// Styles and their (width, depth, height) ranges.
    pub const CEREAL: [Span; 3] = [Span(0.18, 0.3), Span(0.05, 0.08), Span(0.25, 0.35)];
    pub const SHOE_BOX: [Span; 3] = [Span(0.28, 0.36), Span(0.17, 0.22), Span(0.1, 0.13)];
    pub const TISSUE: [Span; 3] = [Span(0.22, 0.26), Span(0.11, 0.13), Span(0.08, 0.1)];
    pub const PARCEL: [Span; 3] = [Span(0.05, 0.2), Span(0.05, 0.2), Span(0.05, 0.2)];
    pub const EDGE_RADIUS: Span = Span(0.001, 0.006);
    /// Shoe-box lid: height and overhang per side.
    pub const LID_HEIGHT: Span = Span(0.025, 0.04);
    pub const LID_OVERHANG: f32 = 0.003;
    /// Grid cell size of the box surfaces.
    pub const CELL: f32 = 0.012;
}

/// Box: a rounded box in one of four package styles; shoe boxes get a lid.
pub(crate) fn package(rng: &mut ChaCha8Rng) -> TriMesh {
    use package as p;
    let styles = [p::CEREAL, p::SHOE_BOX, p::TISSUE, p::PARCEL];
    let style = pick(rng, styles.len());
    let [w, d, h] = styles[style].map(|s| s.sample(rng));
    let r = p::EDGE_RADIUS.sample(rng);
    let band = 3;
    let with_lid = style == 1;
    let body_top = if with_lid {
        h - 0.5 * p::LID_HEIGHT.0
    } else {
        h
    };
    let mut mesh = rounded_box_between(
        [-0.5 * w, -0.5 * d, 0.0],
        [0.5 * w, 0.5 * d, body_top],
        r,
        band,
        p::CELL,
    );
    if with_lid {
        let lid_h = p::LID_HEIGHT.sample(rng);
        let o = p::LID_OVERHANG;
        mesh.append(&rounded_box_between(
            [-0.5 * w - o, -0.5 * d - o, h - lid_h],
            [0.5 * w + o, 0.5 * d + o, h],
            r,
            band,
            p::CELL,
        ));
    }
    mesh
}

// ---------------------------------------------------------------------------------------------
// Ball
// ---------------------------------------------------------------------------------------------

mod ball {
    use super::Span;
    /// Radius, sampled log-uniformly (golf ball to basketball).
    pub const RADIUS: Span = Span(0.02, 0.125);
    /// Share of rugby / American-football balls (prolate, lying on their side).
    pub const PROLATE_PROBABILITY: f64 = 0.2;
    pub const PROLATE_ASPECT: Span = Span(1.45, 1.8);
    /// Vertical squash of a round ball resting on a table.
    pub const SQUASH: Span = Span(0.95, 1.0);
    /// Amplitude of soft dents as a fraction of the radius.
    pub const DENTS: Span = Span(0.0, 0.012);
}

/// Ball: sphere (slightly squashed, softly dented) or a prolate rugby-ball ellipsoid.
pub(crate) fn ball(rng: &mut ChaCha8Rng) -> TriMesh {
    use ball as b;
    let radius = b::RADIUS.sample_log(rng);
    let radii = if rng.random_bool(b::PROLATE_PROBABILITY) {
        let aspect = b::PROLATE_ASPECT.sample(rng);
        let minor = radius / aspect.sqrt();
        [minor * aspect, minor, minor]
    } else {
        [radius, radius, radius * b::SQUASH.sample(rng)]
    };
    let noise_amp = b::DENTS.sample(rng);
    let noise = SmoothNoise::random(rng, 4, (1.0, 3.0), noise_amp);
    blob(radii, 1.0, 1.0, &noise, 32, 56)
}

// ---------------------------------------------------------------------------------------------
// Fruit
// ---------------------------------------------------------------------------------------------

mod fruit {
    use super::Span;
    pub const APPLE_RADIUS: Span = Span(0.035, 0.05);
    /// Apple: top-over-bottom widening and dimple depths (fractions of the radius).
    pub const APPLE_TAPER: Span = Span(0.0, 0.12);
    pub const APPLE_DIMPLE: Span = Span(0.06, 0.18);
    pub const PEAR_RADIUS: Span = Span(0.03, 0.045);
    pub const PEAR_ELONGATION: Span = Span(1.3, 1.7);
    pub const PEAR_NECK: Span = Span(0.35, 0.55);
    pub const ORANGE_RADIUS: Span = Span(0.03, 0.05);
    pub const ORANGE_SQUASH: Span = Span(0.85, 1.0);
    pub const LEMON_RADIUS: Span = Span(0.025, 0.035);
    pub const LEMON_ELONGATION: Span = Span(1.2, 1.45);
    /// Lemon tip pull as a fraction of the half-length.
    pub const LEMON_TIP: Span = Span(0.08, 0.2);
    pub const BANANA_HALF_LENGTH: Span = Span(0.08, 0.11);
    pub const BANANA_RADIUS: Span = Span(0.016, 0.021);
    /// Cross-section squareness exponent (1 round, smaller squarer).
    pub const BANANA_SQUARENESS: Span = Span(0.55, 0.85);
    pub const BANANA_BEND_RADIUS: Span = Span(0.12, 0.22);
    /// Lobe noise amplitude (fraction of the radius) for all fruit.
    pub const LOBES: Span = Span(0.01, 0.04);
    pub const STEM_LENGTH: Span = Span(0.008, 0.022);
    pub const STEM_RADIUS: f32 = 0.0018;
    pub const STEM_PROBABILITY: f64 = 0.75;
}

/// Fruit: apple, pear, orange, lemon or banana from a deformed sphere, with optional stem.
pub(crate) fn fruit(rng: &mut ChaCha8Rng) -> TriMesh {
    match pick(rng, 5) {
        0 => apple(rng),
        1 => pear(rng),
        2 => orange(rng),
        3 => lemon(rng),
        _ => banana(rng),
    }
}

/// A stem leaning a little from `+z`, rooted at `base` (sunk a few mm into the fruit).
fn stem(rng: &mut ChaCha8Rng, base: [f32; 3]) -> TriMesh {
    let length = fruit::STEM_LENGTH.sample(rng);
    let lean = Span(-0.4, 0.4);
    let dir = normalize([lean.sample(rng), lean.sample(rng), 1.0]);
    let tip = add(base, scale(dir, length));
    let root = sub(base, [0.0, 0.0, 0.004]);
    cylinder_between(root, tip, fruit::STEM_RADIUS, 0.8 * fruit::STEM_RADIUS, 8)
}

fn apple(rng: &mut ChaCha8Rng) -> TriMesh {
    use fruit as f;
    let radius = f::APPLE_RADIUS.sample(rng);
    let taper = f::APPLE_TAPER.sample(rng);
    let top_dimple = radius * f::APPLE_DIMPLE.sample(rng);
    let bottom_dimple = 0.6 * radius * f::APPLE_DIMPLE.sample(rng);
    let noise_amp = f::LOBES.sample(rng);
    let noise = SmoothNoise::random(rng, 5, (1.5, 4.0), noise_amp);
    let bump = |x: f32| (-(x / 0.45).powi(2)).exp();
    let mut p = Profile::new();
    const RINGS: usize = 36;
    for i in 0..=RINGS {
        let phi = PI * i as f32 / RINGS as f32;
        let widen = 1.0 - taper * phi.cos(); // wider toward the top (phi → π)
        let r = if i == 0 || i == RINGS {
            0.0
        } else {
            radius * phi.sin() * widen
        };
        let z = -radius * phi.cos() + bottom_dimple * bump(phi) - top_dimple * bump(PI - phi);
        p.push(r, z);
    }
    let mut mesh = revolve(&p.points, BODY_SEGMENTS, false);
    mesh.map_vertices(|v| {
        let d = normalize(v);
        scale(v, 1.0 + noise.eval(d))
    });
    if rng.random_bool(f::STEM_PROBABILITY) {
        let top = radius - top_dimple;
        mesh.append(&stem(rng, [0.0, 0.0, top]));
    }
    mesh
}

fn pear(rng: &mut ChaCha8Rng) -> TriMesh {
    use fruit as f;
    let radius = f::PEAR_RADIUS.sample(rng);
    let elongation = f::PEAR_ELONGATION.sample(rng);
    let neck = f::PEAR_NECK.sample(rng);
    let noise_amp = f::LOBES.sample(rng);
    let noise = SmoothNoise::random(rng, 5, (1.5, 4.0), noise_amp);
    let mut mesh = blob([1.0; 3], 1.0, 1.0, &noise, 36, BODY_SEGMENTS);
    // Narrow the upper half into a neck: xy scale falls with height (always > 0).
    mesh.map_vertices(|[x, y, z]| {
        let s = 1.0 - neck * (0.5 * (z + 1.0)).powi(2);
        [radius * s * x, radius * s * y, radius * elongation * z]
    });
    if rng.random_bool(f::STEM_PROBABILITY) {
        let top = radius * elongation * 0.98;
        mesh.append(&stem(rng, [0.0, 0.0, top]));
    }
    mesh
}

fn orange(rng: &mut ChaCha8Rng) -> TriMesh {
    use fruit as f;
    let radius = f::ORANGE_RADIUS.sample(rng);
    let squash = f::ORANGE_SQUASH.sample(rng);
    // Two noise layers: gentle lobes plus a fine peel texture.
    let lobes_amp = 0.5 * f::LOBES.sample(rng);
    let lobes = SmoothNoise::random(rng, 4, (1.0, 3.0), lobes_amp);
    let peel = SmoothNoise::random(rng, 6, (12.0, 20.0), 0.006);
    let mut mesh = blob([radius, radius, radius * squash], 1.0, 1.0, &lobes, 32, 56);
    mesh.map_vertices(|v| {
        let d = normalize(v);
        scale(v, 1.0 + peel.eval(d))
    });
    mesh
}

fn lemon(rng: &mut ChaCha8Rng) -> TriMesh {
    use fruit as f;
    let radius = f::LEMON_RADIUS.sample(rng);
    let elongation = f::LEMON_ELONGATION.sample(rng);
    let tip = f::LEMON_TIP.sample(rng);
    let noise_amp = 0.5 * f::LOBES.sample(rng);
    let noise = SmoothNoise::random(rng, 4, (1.0, 3.0), noise_amp);
    let mut mesh = blob(
        [radius * elongation, radius, radius],
        1.0,
        1.0,
        &noise,
        32,
        48,
    );
    // Pull out pointed tips at both ends of the long (x) axis.
    let half = radius * elongation;
    mesh.map_vertices(|[x, y, z]| {
        let u = (x / half).clamp(-1.0, 1.0);
        [x * (1.0 + tip * u.abs().powi(8)), y, z]
    });
    mesh
}

fn banana(rng: &mut ChaCha8Rng) -> TriMesh {
    use fruit as f;
    let half = f::BANANA_HALF_LENGTH.sample(rng);
    let radius = f::BANANA_RADIUS.sample(rng);
    let square = f::BANANA_SQUARENESS.sample(rng);
    let bend = f::BANANA_BEND_RADIUS.sample(rng);
    let noise_amp = 0.5 * f::LOBES.sample(rng);
    let noise = SmoothNoise::random(rng, 3, (1.0, 2.5), noise_amp);
    // Built along z with a squarish cross-section in x–y, then laid along x and bent up.
    let mut mesh = blob([radius, radius, half], 1.0, square, &noise, 48, 24);
    rotate_y(&mut mesh, [0.0; 3], FRAC_PI_2);
    bend_x_up(&mut mesh, bend);
    let angle = half / bend;
    let end = [bend * angle.sin() * 0.97, 0.0, bend * (1.0 - angle.cos())];
    let out = [angle.cos(), 0.0, angle.sin()];
    let stem_tip = add(end, scale(out, 0.025));
    let stem_root = sub(end, scale(out, 0.01));
    mesh.append(&cylinder_between(stem_root, stem_tip, 0.005, 0.0035, 10));
    mesh
}

// ---------------------------------------------------------------------------------------------
// Tool
// ---------------------------------------------------------------------------------------------

mod tool {
    use super::Span;
    pub const HAMMER_HANDLE: Span = Span(0.25, 0.33);
    pub const HAMMER_HANDLE_RADIUS: Span = Span(0.012, 0.017);
    pub const HAMMER_HEAD_LENGTH: Span = Span(0.09, 0.13);
    pub const HAMMER_HEAD_SIZE: Span = Span(0.022, 0.032);
    pub const SPATULA_HANDLE: Span = Span(0.15, 0.22);
    pub const SPATULA_HANDLE_RADIUS: Span = Span(0.008, 0.012);
    pub const SPATULA_BLADE_LENGTH: Span = Span(0.08, 0.12);
    pub const SPATULA_BLADE_WIDTH: Span = Span(0.05, 0.09);
    pub const SPATULA_BLADE_THICKNESS: Span = Span(0.002, 0.004);
    pub const SCREWDRIVER_HANDLE: Span = Span(0.08, 0.13);
    pub const SCREWDRIVER_HANDLE_RADIUS: Span = Span(0.011, 0.018);
    pub const SCREWDRIVER_SHAFT: Span = Span(0.07, 0.15);
    pub const SCREWDRIVER_SHAFT_RADIUS: Span = Span(0.0025, 0.004);
    /// Grip flutes on screwdriver handles: count and depth (fraction of the radius).
    pub const FLUTES: (usize, usize) = (0, 8);
    pub const FLUTE_DEPTH: Span = Span(0.04, 0.1);
    /// Grip bulge (fraction of the handle radius).
    pub const GRIP_BULGE: Span = Span(0.0, 0.2);
}

/// Tool: hammer, spatula or screwdriver lying along x.
pub(crate) fn tool(rng: &mut ChaCha8Rng) -> TriMesh {
    match pick(rng, 3) {
        0 => hammer(rng),
        1 => spatula(rng),
        _ => screwdriver(rng),
    }
}

/// A grip handle from `x = 0` to `x = length` on the x axis: revolved profile with a bulge
/// and rounded ends, optional flutes.
fn handle(rng: &mut ChaCha8Rng, length: f32, radius: f32, flutes: usize) -> TriMesh {
    let bulge = tool::GRIP_BULGE.sample(rng);
    let end = 0.35 * radius;
    let mut p = Profile::new();
    p.push(0.0, 0.0);
    p.curve(4, |t| {
        let a = t * FRAC_PI_2;
        [(radius - end) + end * a.sin(), end * (1.0 - a.cos())]
    });
    p.curve(20, |t| {
        let z = end + t * (length - 2.0 * end);
        [radius * (1.0 + bulge * (PI * t).sin() - 0.15 * t), z]
    });
    let last_r = radius * 0.85;
    p.curve(4, |t| {
        let a = t * FRAC_PI_2;
        [(last_r - end) + end * a.cos(), length - end + end * a.sin()]
    });
    p.push(0.0, length);
    let mut mesh = revolve(&p.points, 32, false);
    if flutes > 0 {
        let depth = tool::FLUTE_DEPTH.sample(rng);
        // Radial scale by angle only: always positive, so the winding stays outward.
        mesh.map_vertices(|[x, y, z]| {
            let s = 1.0 - depth * (0.5 + 0.5 * (flutes as f32 * y.atan2(x)).cos());
            [x * s, y * s, z]
        });
    }
    align_z(&mut mesh, [0.0; 3], [1.0, 0.0, 0.0]);
    mesh
}

fn hammer(rng: &mut ChaCha8Rng) -> TriMesh {
    use tool as t;
    let length = t::HAMMER_HANDLE.sample(rng);
    let radius = t::HAMMER_HANDLE_RADIUS.sample(rng);
    let mut mesh = handle(rng, length, radius, 0);
    let head_len = t::HAMMER_HEAD_LENGTH.sample(rng);
    let size = t::HAMMER_HEAD_SIZE.sample(rng);
    let x0 = length - 0.8 * size;
    // Head: a block across the handle (along y), flat striking face at one end and a
    // tapered peen / claw side at the other.
    let face_len = 0.4 * head_len;
    mesh.append(&rounded_box_between(
        [x0 - 0.5 * size, -0.1 * head_len, -0.5 * size],
        [x0 + 0.5 * size, face_len, 0.5 * size],
        0.002,
        2,
        0.01,
    ));
    mesh.append(&cylinder_between(
        [x0, face_len - 0.002, 0.0],
        [x0, face_len + 0.012, 0.0],
        0.55 * size,
        0.5 * size,
        24,
    ));
    let mut peen = cylinder_between(
        [x0, -0.1 * head_len + 0.002, 0.0],
        [x0, -(head_len - face_len), 0.0],
        0.45 * size,
        0.15 * size,
        20,
    );
    // Flatten the peen into a wedge in x.
    peen.map_vertices(|[x, y, z]| [x0 + 0.6 * (x - x0), y, z]);
    mesh.append(&peen);
    mesh
}

fn spatula(rng: &mut ChaCha8Rng) -> TriMesh {
    use tool as t;
    let length = t::SPATULA_HANDLE.sample(rng);
    let radius = t::SPATULA_HANDLE_RADIUS.sample(rng);
    let mut mesh = handle(rng, length, radius, 0);
    let blade_len = t::SPATULA_BLADE_LENGTH.sample(rng);
    let width = t::SPATULA_BLADE_WIDTH.sample(rng);
    let thick = t::SPATULA_BLADE_THICKNESS.sample(rng);
    let neck = 0.04;
    // Neck from the handle end down to the blade, which lies on the table plane.
    let z_blade = -radius + 0.5 * thick;
    mesh.append(&cylinder_between(
        [length - 0.01, 0.0, 0.0],
        [length + neck, 0.0, z_blade],
        0.4 * radius,
        0.3 * radius,
        SMALL_SEGMENTS,
    ));
    mesh.append(&rounded_box_between(
        [length + neck - 0.005, -0.5 * width, z_blade - 0.5 * thick],
        [
            length + neck + blade_len,
            0.5 * width,
            z_blade + 0.5 * thick,
        ],
        0.45 * thick,
        2,
        0.01,
    ));
    mesh
}

fn screwdriver(rng: &mut ChaCha8Rng) -> TriMesh {
    use tool as t;
    let length = t::SCREWDRIVER_HANDLE.sample(rng);
    let radius = t::SCREWDRIVER_HANDLE_RADIUS.sample(rng);
    let flutes = match rng.random_range(t::FLUTES.0..=t::FLUTES.1) {
        n if n < 3 => 0, // 0–2 draws mean a smooth handle
        n => n,
    };
    let mut mesh = handle(rng, length, radius, flutes);
    let shaft = t::SCREWDRIVER_SHAFT.sample(rng);
    let shaft_r = t::SCREWDRIVER_SHAFT_RADIUS.sample(rng);
    let tip_start = length + shaft;
    mesh.append(&cylinder_between(
        [length - 0.01, 0.0, 0.0],
        [tip_start, 0.0, 0.0],
        shaft_r,
        shaft_r,
        SMALL_SEGMENTS,
    ));
    let tip_len = 6.0 * shaft_r;
    let mut tip = cylinder_between(
        [tip_start - 0.001, 0.0, 0.0],
        [tip_start + tip_len, 0.0, 0.0],
        shaft_r,
        0.25 * shaft_r,
        SMALL_SEGMENTS,
    );
    if rng.random_bool(0.5) {
        // Flat blade: squash the cone in z, widen it in y.
        tip.map_vertices(|[x, y, z]| [x, 1.3 * y, 0.35 * z]);
    }
    mesh.append(&tip);
    mesh
}

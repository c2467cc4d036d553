//! ShapeNet-like furniture: table, chair, lamp, sofa, cabinet.
//!
//! Frame: x is the width, y the depth with the front facing `-y`, z up; the builders put the
//! feet on `z = 0`. Parameter ranges (metres, angles in radians) are named in each category's
//! `ranges` module and quoted by the [`super::Category`] docs.

use std::f32::consts::{FRAC_PI_2, PI, TAU};

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::primitives::{
    add, align_z, cylinder_between, offset_inward, revolve, rotate_x, rotate_z,
    rounded_box_between, scale, sweep_tube, unit_sphere, Profile, ProfilePoint,
};
use super::{pick, Span};
use crate::cloud::Point3;
use crate::mesh::TriMesh;

/// Grid cell of furniture panels (metres): coarse, furniture is big and flat.
const CELL: f32 = 0.08;
/// Edge rounding of hard furniture panels (metres).
const PANEL_EDGE: f32 = 0.004;
/// Segments around round legs, poles and table tops.
const ROUND_SEGMENTS: usize = 24;

/// A panel or board between two corners, slightly rounded.
fn board(min: Point3, max: Point3) -> TriMesh {
    rounded_box_between(min, max, PANEL_EDGE, 2, CELL)
}

/// Whether to draw a square or a round cross-section for legs.
#[derive(Clone, Copy, PartialEq)]
enum LegStyle {
    Square,
    Round,
    Tapered,
}

impl LegStyle {
    fn random(rng: &mut ChaCha8Rng) -> Self {
        [LegStyle::Square, LegStyle::Round, LegStyle::Tapered][pick(rng, 3)]
    }
}

/// A vertical leg of thickness `t` with its foot displaced by `splay` (x, y) from below the
/// top `top` (a shear, which keeps the winding outward).
fn leg(style: LegStyle, top: Point3, t: f32, splay: [f32; 2]) -> TriMesh {
    let height = top[2];
    let foot = [top[0] + splay[0], top[1] + splay[1], 0.0];
    match style {
        LegStyle::Square => {
            let h = 0.5 * t;
            let mut m = board(
                [top[0] - h, top[1] - h, 0.0],
                [top[0] + h, top[1] + h, height],
            );
            m.map_vertices(|[x, y, z]| {
                let w = 1.0 - z / height;
                [x + w * splay[0], y + w * splay[1], z]
            });
            m
        }
        LegStyle::Round => cylinder_between(foot, top, 0.5 * t, 0.5 * t, ROUND_SEGMENTS),
        LegStyle::Tapered => cylinder_between(foot, top, 0.3 * t, 0.5 * t, ROUND_SEGMENTS),
    }
}

// ---------------------------------------------------------------------------------------------
// Table
// ---------------------------------------------------------------------------------------------

mod table {
    use super::Span;
    pub const HEIGHT: Span = Span(0.45, 1.05);
    pub const ROUND_PROBABILITY: f64 = 0.4;
    pub const RECT_WIDTH: Span = Span(0.6, 1.8);
    /// Depth as a fraction of the width, capped at `MAX_DEPTH`.
    pub const RECT_DEPTH_FRACTION: Span = Span(0.5, 1.0);
    pub const MAX_DEPTH: f32 = 1.0;
    pub const ROUND_DIAMETER: Span = Span(0.5, 1.2);
    pub const TOP_THICKNESS: Span = Span(0.02, 0.05);
    pub const LEG_THICKNESS: Span = Span(0.03, 0.07);
    pub const LEG_INSET: Span = Span(0.03, 0.1);
    pub const APRON_PROBABILITY: f64 = 0.5;
    pub const APRON_HEIGHT: Span = Span(0.05, 0.1);
    /// Lower shelf, only on low (coffee) tables.
    pub const SHELF_PROBABILITY: f64 = 0.4;
    pub const SHELF_MAX_TABLE_HEIGHT: f32 = 0.6;
    pub const PEDESTAL_PROBABILITY: f64 = 0.3;
    pub const PEDESTAL_RADIUS: Span = Span(0.035, 0.07);
    /// Pedestal foot radius as a fraction of the top's half-size.
    pub const FOOT_FRACTION: Span = Span(0.45, 0.7);
}

/// Table: round or rectangular top on 4 legs, 3 legs (round tops) or a pedestal; optional
/// apron and lower shelf.
pub(crate) fn table(rng: &mut ChaCha8Rng) -> TriMesh {
    use table as t;
    let height = t::HEIGHT.sample(rng);
    let thick = t::TOP_THICKNESS.sample(rng);
    let under = height - thick;
    let round = rng.random_bool(t::ROUND_PROBABILITY);
    let (half_w, half_d) = if round {
        let r = 0.5 * t::ROUND_DIAMETER.sample(rng);
        (r, r)
    } else {
        let w = t::RECT_WIDTH.sample(rng);
        let d = (w * t::RECT_DEPTH_FRACTION.sample(rng)).min(t::MAX_DEPTH);
        (0.5 * w, 0.5 * d)
    };
    let mut mesh = if round {
        round_top(half_w, under, height)
    } else {
        rounded_box_between(
            [-half_w, -half_d, under],
            [half_w, half_d, height],
            0.3 * thick,
            2,
            CELL,
        )
    };
    let leg_t = t::LEG_THICKNESS.sample(rng);
    let inset = t::LEG_INSET.sample(rng) + 0.5 * leg_t;
    let style = LegStyle::random(rng);
    if rng.random_bool(t::PEDESTAL_PROBABILITY) {
        pedestal(rng, &mut mesh, under, half_w.min(half_d));
        return mesh;
    }
    let corners: Vec<[f32; 2]> = if round {
        let n = if rng.random_bool(0.5) { 3 } else { 4 };
        let spin = rng.random_range(0.0..TAU);
        let r = half_w - inset;
        (0..n)
            .map(|k| {
                let a = spin + TAU * k as f32 / n as f32;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    } else {
        let (x, y) = (half_w - inset, half_d - inset);
        vec![[-x, -y], [x, -y], [x, y], [-x, y]]
    };
    for c in &corners {
        mesh.append(&leg(style, [c[0], c[1], under], leg_t, [0.0, 0.0]));
    }
    if !round && rng.random_bool(t::APRON_PROBABILITY) {
        let h = t::APRON_HEIGHT.sample(rng);
        let (x, y, a) = (half_w - inset, half_d - inset, 0.5 * leg_t);
        let z = [under - h, under];
        mesh.append(&board([-x, y - a, z[0]], [x, y - a + 0.02, z[1]]));
        mesh.append(&board([-x, -y + a - 0.02, z[0]], [x, -y + a, z[1]]));
        mesh.append(&board([x - a, -y, z[0]], [x - a + 0.02, y, z[1]]));
        mesh.append(&board([-x + a - 0.02, -y, z[0]], [-x + a, y, z[1]]));
    }
    if !round && height < t::SHELF_MAX_TABLE_HEIGHT && rng.random_bool(t::SHELF_PROBABILITY) {
        let (x, y) = (half_w - inset, half_d - inset);
        let z = 0.3 * under;
        mesh.append(&board([-x, -y, z], [x, y, z + 0.8 * thick]));
    }
    mesh
}

/// A round table top of radius `r` from `z0` to `z1` with rounded edges.
fn round_top(r: f32, z0: f32, z1: f32) -> TriMesh {
    const TOP_SEGMENTS: usize = 96;
    let e = 0.3 * (z1 - z0);
    let mut p = Profile::new();
    p.push(0.0, z0);
    p.push(r - e, z0);
    p.curve(4, |t| {
        let a = t * FRAC_PI_2;
        [r - e + e * a.sin(), z0 + e - e * a.cos()]
    });
    p.push(r, z1 - e);
    p.curve(4, |t| {
        let a = t * FRAC_PI_2;
        [r - e + e * a.cos(), z1 - e + e * a.sin()]
    });
    p.push(0.0, z1);
    revolve(&p.points, TOP_SEGMENTS, false)
}

/// A central column from a foot (disc or 4 spokes) up to `under`.
fn pedestal(rng: &mut ChaCha8Rng, mesh: &mut TriMesh, under: f32, half: f32) {
    let r = table::PEDESTAL_RADIUS.sample(rng);
    let foot = half * table::FOOT_FRACTION.sample(rng);
    let foot_h = 0.03;
    mesh.append(&cylinder_between(
        [0.0, 0.0, foot_h - 0.005],
        [0.0, 0.0, under],
        r,
        0.8 * r,
        32,
    ));
    if rng.random_bool(0.5) {
        let mut p = Profile::new();
        p.push(0.0, 0.0);
        p.push(foot, 0.0);
        p.push(foot, 0.4 * foot_h);
        p.push(r * 1.5, foot_h);
        p.push(0.0, foot_h);
        mesh.append(&revolve(&p.points, 48, false));
    } else {
        for k in 0..4 {
            let mut spoke = board([0.0, -0.025, 0.0], [foot, 0.025, foot_h]);
            rotate_z(&mut spoke, [0.0; 3], FRAC_PI_2 * k as f32 + 0.25 * PI);
            mesh.append(&spoke);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Chair
// ---------------------------------------------------------------------------------------------

mod chair {
    use super::Span;
    pub const SEAT_HEIGHT: Span = Span(0.42, 0.5);
    pub const SEAT_WIDTH: Span = Span(0.4, 0.55);
    pub const SEAT_DEPTH: Span = Span(0.38, 0.52);
    pub const SEAT_THICKNESS: Span = Span(0.03, 0.07);
    pub const LEG_THICKNESS: Span = Span(0.025, 0.05);
    /// Outward displacement of the feet (metres) for splayed legs.
    pub const SPLAY: Span = Span(0.0, 0.06);
    pub const BACK_HEIGHT: Span = Span(0.3, 0.55);
    pub const BACK_TILT: Span = Span(0.0, 0.26);
    pub const BACK_THICKNESS: Span = Span(0.02, 0.045);
    pub const SLATS: (usize, usize) = (2, 6);
    pub const RAILS: (usize, usize) = (2, 4);
    pub const ARM_PROBABILITY: f64 = 0.35;
    pub const ARM_HEIGHT: Span = Span(0.18, 0.25);
    pub const SWIVEL_PROBABILITY: f64 = 0.25;
    pub const STAR_SPOKES: (usize, usize) = (4, 5);
    pub const STAR_RADIUS: Span = Span(0.26, 0.34);
}

/// Chair: seat on 4 (optionally splayed) legs or a swivel star base; back as a panel,
/// vertical slats or horizontal rails, tilted back; optional arms.
pub(crate) fn chair(rng: &mut ChaCha8Rng) -> TriMesh {
    use chair as c;
    let seat_h = c::SEAT_HEIGHT.sample(rng);
    let (hw, hd) = (
        0.5 * c::SEAT_WIDTH.sample(rng),
        0.5 * c::SEAT_DEPTH.sample(rng),
    );
    let seat_t = c::SEAT_THICKNESS.sample(rng);
    let under = seat_h - seat_t;
    let leg_t = c::LEG_THICKNESS.sample(rng);
    let mut mesh = rounded_box_between([-hw, -hd, under], [hw, hd, seat_h], 0.35 * seat_t, 2, CELL);
    let swivel = rng.random_bool(c::SWIVEL_PROBABILITY);
    if swivel {
        star_base(rng, &mut mesh, under);
    } else {
        let style = LegStyle::random(rng);
        let splay = c::SPLAY.sample(rng);
        let (x, y) = (hw - 0.5 * leg_t, hd - 0.5 * leg_t);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let top = [sx * x, sy * y, under];
            mesh.append(&leg(style, top, leg_t, [sx * splay, sy * splay]));
        }
    }
    // Back, built upright above the seat's rear edge, then tilted about that edge.
    let back_h = c::BACK_HEIGHT.sample(rng);
    let back_t = c::BACK_THICKNESS.sample(rng);
    let y1 = hd;
    let y0 = hd - back_t;
    let top = seat_h + back_h;
    let mut back = TriMesh::default();
    let post = 0.8 * leg_t;
    let posts = |m: &mut TriMesh| {
        for sx in [-1.0, 1.0] {
            let x = sx * (hw - 0.5 * post);
            m.append(&board(
                [x - 0.5 * post, y0, seat_h - 0.01],
                [x + 0.5 * post, y1, top],
            ));
        }
    };
    match pick(rng, 3) {
        0 => {
            let bottom = seat_h + 0.3 * back_h * rng.random_range(0.0f32..1.0);
            back.append(&rounded_box_between(
                [-hw, y0, bottom],
                [hw, y1, top],
                0.4 * back_t,
                2,
                CELL,
            ));
            posts(&mut back);
        }
        1 => {
            posts(&mut back);
            let rail_h = 0.15 * back_h;
            back.append(&board([-hw, y0, top - rail_h], [hw, y1, top]));
            let n = rng.random_range(c::SLATS.0..=c::SLATS.1);
            let span = 2.0 * (hw - post);
            let slat_w = (0.5 * span / n as f32).min(0.06);
            for k in 0..n {
                let x = -hw + post + span * (k as f32 + 0.5) / n as f32;
                back.append(&board(
                    [x - 0.5 * slat_w, y0 + 0.2 * back_t, seat_h - 0.005],
                    [x + 0.5 * slat_w, y1 - 0.2 * back_t, top - rail_h + 0.005],
                ));
            }
        }
        _ => {
            posts(&mut back);
            let n = rng.random_range(c::RAILS.0..=c::RAILS.1);
            let rail_h = (0.5 * back_h / n as f32).min(0.08);
            for k in 0..n {
                let z = top - k as f32 * (back_h * 0.8 / n as f32);
                back.append(&board(
                    [-hw + post - 0.002, y0 + 0.1 * back_t, z - rail_h],
                    [hw - post + 0.002, y1 - 0.1 * back_t, z],
                ));
            }
        }
    }
    let tilt = c::BACK_TILT.sample(rng);
    rotate_x(&mut back, [0.0, y1, seat_h], -tilt);
    mesh.append(&back);
    if rng.random_bool(c::ARM_PROBABILITY) {
        let arm_z = seat_h + c::ARM_HEIGHT.sample(rng);
        let w = 0.05;
        for sx in [-1.0, 1.0] {
            let x = sx * (hw - 0.5 * w);
            let front = -hd + 0.06;
            mesh.append(&board(
                [x - 0.4 * w, front - 0.015, seat_h - 0.01],
                [x + 0.4 * w, front + 0.015, arm_z],
            ));
            mesh.append(&board(
                [x - 0.5 * w, -hd, arm_z],
                [x + 0.5 * w, y0, arm_z + 0.025],
            ));
        }
    }
    mesh
}

/// Office-chair base: gas column, star of spokes and caster balls.
fn star_base(rng: &mut ChaCha8Rng, mesh: &mut TriMesh, under: f32) {
    let spokes = rng.random_range(chair::STAR_SPOKES.0..=chair::STAR_SPOKES.1);
    let reach = chair::STAR_RADIUS.sample(rng);
    let caster = 0.025;
    let hub_z = 2.0 * caster + 0.02;
    mesh.append(&cylinder_between(
        [0.0, 0.0, hub_z],
        [0.0, 0.0, under],
        0.025,
        0.025,
        ROUND_SEGMENTS,
    ));
    mesh.append(&cylinder_between(
        [0.0, 0.0, hub_z - 0.025],
        [0.0, 0.0, hub_z + 0.05],
        0.045,
        0.035,
        ROUND_SEGMENTS,
    ));
    let spin = rng.random_range(0.0..TAU);
    for k in 0..spokes {
        let a = spin + TAU * k as f32 / spokes as f32;
        let mut spoke = board([0.0, -0.02, hub_z - 0.02], [reach, 0.02, hub_z + 0.01]);
        rotate_z(&mut spoke, [0.0; 3], a);
        mesh.append(&spoke);
        let mut ball = unit_sphere(8, 12);
        ball.map_vertices(|v| add(scale(v, caster), [reach * a.cos(), reach * a.sin(), caster]));
        mesh.append(&ball);
    }
}

// ---------------------------------------------------------------------------------------------
// Lamp
// ---------------------------------------------------------------------------------------------

mod lamp {
    use super::Span;
    pub const BASE_RADIUS: Span = Span(0.06, 0.14);
    pub const BASE_HEIGHT: Span = Span(0.012, 0.04);
    pub const SQUARE_BASE_PROBABILITY: f64 = 0.3;
    pub const POLE_RADIUS: Span = Span(0.006, 0.014);
    pub const DESK_HEIGHT: Span = Span(0.3, 0.6);
    pub const FLOOR_HEIGHT: Span = Span(1.2, 1.7);
    pub const FLOOR_PROBABILITY: f64 = 0.4;
    pub const BENT_PROBABILITY: f64 = 0.4;
    pub const BEND_RADIUS: Span = Span(0.08, 0.25);
    pub const BEND_ANGLE: Span = Span(1.6, 2.8);
    /// Shade wide-end radius as a fraction of the lamp height (desk lamps; floor lamps half).
    pub const SHADE_RADIUS_FRACTION: Span = Span(0.2, 0.35);
    /// Shade narrow-end radius as a fraction of the wide end.
    pub const SHADE_TOP_FRACTION: Span = Span(0.4, 0.95);
    pub const SHADE_HEIGHT_FRACTION: Span = Span(0.6, 1.2);
    pub const SHADE_WALL: f32 = 0.003;
    pub const BULB_RADIUS: Span = Span(0.022, 0.035);
}

/// A lamp-shade shell, narrow end (radius `narrow`) at `z = 0`, opening toward `+z` with the
/// wide end (`wide`) at `z = height`: a closed ring solid of wall `wall`. `dome` curves it.
fn shade(narrow: f32, wide: f32, height: f32, wall: f32, dome: bool) -> TriMesh {
    let mut outer = Profile::new();
    outer.push(narrow, 0.0);
    outer.curve(if dome { 12 } else { 2 }, |t| {
        if dome {
            let a = t * FRAC_PI_2;
            [narrow + (wide - narrow) * a.sin(), height * (1.0 - a.cos())]
        } else {
            [narrow + (wide - narrow) * t, height * t]
        }
    });
    let inner = offset_inward(&outer.points, wall);
    let mut ring: Vec<ProfilePoint> = outer.points.clone();
    ring.extend(inner.iter().rev());
    revolve(&ring, 48, true)
}

/// Lamp: round or square base, straight or bent (goose-neck) pole, cone or dome shade with a
/// bulb; desk or floor size.
pub(crate) fn lamp(rng: &mut ChaCha8Rng) -> TriMesh {
    use lamp as l;
    let floor = rng.random_bool(l::FLOOR_PROBABILITY);
    let height = if floor {
        l::FLOOR_HEIGHT.sample(rng)
    } else {
        l::DESK_HEIGHT.sample(rng)
    };
    let base_r = l::BASE_RADIUS.sample(rng) * if floor { 1.4 } else { 1.0 };
    let base_h = l::BASE_HEIGHT.sample(rng);
    let mut mesh = if rng.random_bool(l::SQUARE_BASE_PROBABILITY) {
        rounded_box_between(
            [-base_r, -base_r, 0.0],
            [base_r, base_r, base_h],
            0.3 * base_h,
            2,
            0.03,
        )
    } else {
        let mut p = Profile::new();
        p.push(0.0, 0.0);
        p.push(base_r, 0.0);
        p.push(base_r, 0.4 * base_h);
        p.curve(6, |t| {
            let a = t * FRAC_PI_2;
            [
                base_r * (1.0 - 0.7 * a.sin()),
                0.4 * base_h + 0.6 * base_h * a.sin(),
            ]
        });
        p.push(0.0, base_h);
        revolve(&p.points, 48, false)
    };
    let pole_r = l::POLE_RADIUS.sample(rng);
    let size = if floor { 0.5 * height } else { height };
    let wide = size * l::SHADE_RADIUS_FRACTION.sample(rng) * 0.5;
    let wide = wide.max(0.06);
    let narrow = (wide * l::SHADE_TOP_FRACTION.sample(rng)).max(pole_r + 0.01);
    let shade_h = wide * l::SHADE_HEIGHT_FRACTION.sample(rng);
    let bulb_r = l::BULB_RADIUS.sample(rng).min(0.8 * narrow);
    let bent = rng.random_bool(l::BENT_PROBABILITY);
    let (anchor, dir) = if bent {
        let bend_r = l::BEND_RADIUS.sample(rng);
        let angle = l::BEND_ANGLE.sample(rng);
        let z1 = height - bend_r;
        let mut path: Vec<Point3> = vec![[0.0, 0.0, 0.5 * base_h], [0.0, 0.0, z1]];
        const ARC_STEPS: usize = 24;
        for k in 1..=ARC_STEPS {
            let a = angle * k as f32 / ARC_STEPS as f32;
            path.push([bend_r * (1.0 - a.cos()), 0.0, z1 + bend_r * a.sin()]);
        }
        mesh.append(&sweep_tube(&path, pole_r, 12));
        let end = path[path.len() - 1];
        (end, [angle.sin(), 0.0, angle.cos()])
    } else {
        mesh.append(&cylinder_between(
            [0.0, 0.0, 0.5 * base_h],
            [0.0, 0.0, height],
            pole_r,
            pole_r,
            16,
        ));
        ([0.0, 0.0, height + 0.01], [0.0, 0.0, -1.0])
    };
    let mut s = shade(
        narrow,
        wide,
        shade_h,
        l::SHADE_WALL,
        bent || rng.random_bool(0.3),
    );
    align_z(&mut s, anchor, dir);
    mesh.append(&s);
    let mut bulb = unit_sphere(12, 16);
    let centre = add(anchor, scale(dir, bulb_r + 0.01));
    bulb.map_vertices(|v| add(scale(v, bulb_r), centre));
    mesh.append(&bulb);
    mesh
}

// ---------------------------------------------------------------------------------------------
// Sofa
// ---------------------------------------------------------------------------------------------

mod sofa {
    use super::Span;
    pub const WIDTH: Span = Span(1.4, 2.4);
    pub const DEPTH: Span = Span(0.8, 1.0);
    pub const SEAT_HEIGHT: Span = Span(0.38, 0.48);
    pub const CUSHION_THICKNESS: Span = Span(0.1, 0.18);
    pub const BACK_TOP: Span = Span(0.7, 0.95);
    pub const BACK_THICKNESS: Span = Span(0.15, 0.25);
    pub const ARMLESS_PROBABILITY: f64 = 0.15;
    pub const ARM_HEIGHT: Span = Span(0.5, 0.7);
    pub const ARM_WIDTH: Span = Span(0.1, 0.25);
    pub const SEAT_CUSHIONS: (usize, usize) = (1, 3);
    pub const BACK_CUSHION_PROBABILITY: f64 = 0.6;
    pub const BACK_CUSHION_DEPTH: Span = Span(0.1, 0.18);
    /// Leg height; below `MIN_LEG` the base sits on the floor.
    pub const LEG_HEIGHT: Span = Span(0.0, 0.12);
    pub const MIN_LEG: f32 = 0.03;
    /// Upholstery rounding radius.
    pub const ROUNDING: Span = Span(0.015, 0.05);
    pub const CELL: f32 = 0.1;
}

/// Sofa: base, back, optional arms, 1–3 seat cushions, optional back cushions, optional legs.
pub(crate) fn sofa(rng: &mut ChaCha8Rng) -> TriMesh {
    use sofa as s;
    let w = s::WIDTH.sample(rng);
    let d = s::DEPTH.sample(rng);
    let (hw, hd) = (0.5 * w, 0.5 * d);
    let seat_h = s::SEAT_HEIGHT.sample(rng);
    let cushion_t = s::CUSHION_THICKNESS.sample(rng);
    let back_top = s::BACK_TOP.sample(rng);
    let back_t = s::BACK_THICKNESS.sample(rng);
    let leg_h = s::LEG_HEIGHT.sample(rng);
    let leg_h = if leg_h < s::MIN_LEG { 0.0 } else { leg_h };
    let round = s::ROUNDING.sample(rng);
    let soft = |min: Point3, max: Point3| rounded_box_between(min, max, round, 2, s::CELL);
    let arm_w = if rng.random_bool(s::ARMLESS_PROBABILITY) {
        0.0
    } else {
        s::ARM_WIDTH.sample(rng)
    };
    let inner = hw - arm_w;
    let base_top = seat_h - cushion_t;
    let mut mesh = soft([-inner, -hd, leg_h], [inner, hd - back_t + 0.01, base_top]);
    mesh.append(&soft([-hw, hd - back_t, leg_h], [hw, hd, back_top]));
    if arm_w > 0.0 {
        let arm_h = s::ARM_HEIGHT.sample(rng).min(back_top);
        for sx in [-1.0, 1.0] {
            let (x0, x1) = if sx < 0.0 { (-hw, -inner) } else { (inner, hw) };
            mesh.append(&soft([x0, -hd, leg_h], [x1, hd - back_t + 0.01, arm_h]));
        }
    }
    let back_cushion = if rng.random_bool(s::BACK_CUSHION_PROBABILITY) {
        s::BACK_CUSHION_DEPTH.sample(rng)
    } else {
        0.0
    };
    let n = rng.random_range(s::SEAT_CUSHIONS.0..=s::SEAT_CUSHIONS.1);
    let gap = 0.006;
    let front = -hd + 0.01;
    let rear = hd - back_t - back_cushion;
    for k in 0..n {
        let x0 = -inner + 2.0 * inner * k as f32 / n as f32 + gap;
        let x1 = -inner + 2.0 * inner * (k + 1) as f32 / n as f32 - gap;
        mesh.append(&soft(
            [x0, front - 0.02, base_top - 0.005],
            [x1, rear, seat_h],
        ));
        if back_cushion > 0.0 {
            let mut c = soft(
                [x0, rear, seat_h - 0.01],
                [x1, hd - back_t + 0.02, back_top - 0.03],
            );
            rotate_x(&mut c, [0.0, hd - back_t, seat_h], -0.12);
            mesh.append(&c);
        }
    }
    if leg_h > 0.0 {
        let r = 0.02;
        let (x, y) = (hw - 0.06, hd - 0.06);
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let top = [sx * x, sy * y, leg_h + 0.01];
            mesh.append(&cylinder_between(
                [top[0], top[1], 0.0],
                top,
                0.7 * r,
                r,
                16,
            ));
        }
    }
    mesh
}

// ---------------------------------------------------------------------------------------------
// Cabinet
// ---------------------------------------------------------------------------------------------

mod cabinet {
    use super::Span;
    pub const WIDTH: Span = Span(0.4, 1.2);
    pub const DEPTH: Span = Span(0.35, 0.6);
    pub const HEIGHT: Span = Span(0.5, 2.0);
    /// Plinth height; below `MIN_PLINTH` there is none.
    pub const PLINTH: Span = Span(0.0, 0.1);
    pub const MIN_PLINTH: f32 = 0.02;
    pub const PLINTH_INSET: Span = Span(0.02, 0.05);
    pub const TOP_PROBABILITY: f64 = 0.5;
    pub const TOP_THICKNESS: Span = Span(0.02, 0.04);
    pub const TOP_OVERHANG: Span = Span(0.0, 0.03);
    pub const DRAWER_ROWS: (usize, usize) = (2, 5);
    pub const FRONT_THICKNESS: f32 = 0.018;
    pub const FRONT_GAP: f32 = 0.003;
    /// Cabinets taller than this get doors split into an upper and a lower row.
    pub const TALL: f32 = 1.3;
}

/// Cabinet: body on an optional plinth, optional overhanging top, fronts as doors (1–2
/// columns), drawers (2–5 rows) or drawers over doors, with bar, knob or no handles.
pub(crate) fn cabinet(rng: &mut ChaCha8Rng) -> TriMesh {
    use cabinet as c;
    let w = c::WIDTH.sample(rng);
    let d = c::DEPTH.sample(rng);
    let h = c::HEIGHT.sample(rng);
    let (hw, hd) = (0.5 * w, 0.5 * d);
    let plinth = c::PLINTH.sample(rng);
    let plinth = if plinth < c::MIN_PLINTH { 0.0 } else { plinth };
    let top_t = if rng.random_bool(c::TOP_PROBABILITY) {
        c::TOP_THICKNESS.sample(rng)
    } else {
        0.0
    };
    let body_top = h - top_t;
    let mut mesh = board([-hw, -hd, plinth], [hw, hd, body_top]);
    if plinth > 0.0 {
        let inset = c::PLINTH_INSET.sample(rng);
        mesh.append(&board(
            [-hw + inset, -hd + inset, 0.0],
            [hw - inset, hd - inset, plinth + 0.005],
        ));
    }
    if top_t > 0.0 {
        let o = c::TOP_OVERHANG.sample(rng);
        mesh.append(&board(
            [-hw - o, -hd - o, body_top - 0.002],
            [hw + o, hd + o, h],
        ));
    }
    // Fronts: (x0, x1, z0, z1, is_drawer, hinge_on_left)
    let mut fronts: Vec<([f32; 4], bool, bool)> = Vec::new();
    let (z_lo, z_hi) = (plinth, body_top);
    let columns = if w > 0.6 && rng.random_bool(0.7) {
        2
    } else {
        1
    };
    let doors = |fronts: &mut Vec<([f32; 4], bool, bool)>, z0: f32, z1: f32| {
        let rows = if z1 - z0 > c::TALL { 2 } else { 1 };
        for row in 0..rows {
            let (a, b) = (
                z0 + (z1 - z0) * row as f32 / rows as f32,
                z0 + (z1 - z0) * (row + 1) as f32 / rows as f32,
            );
            for col in 0..columns {
                let (x0, x1) = (
                    -hw + w * col as f32 / columns as f32,
                    -hw + w * (col + 1) as f32 / columns as f32,
                );
                fronts.push(([x0, x1, a, b], false, col == 0));
            }
        }
    };
    let drawers = |fronts: &mut Vec<([f32; 4], bool, bool)>, z0: f32, z1: f32, rows: usize| {
        for row in 0..rows {
            let a = z0 + (z1 - z0) * row as f32 / rows as f32;
            let b = z0 + (z1 - z0) * (row + 1) as f32 / rows as f32;
            fronts.push(([-hw, hw, a, b], true, false));
        }
    };
    match pick(rng, 3) {
        0 => doors(&mut fronts, z_lo, z_hi),
        1 => {
            let rows = rng.random_range(c::DRAWER_ROWS.0..=c::DRAWER_ROWS.1);
            drawers(&mut fronts, z_lo, z_hi, rows);
        }
        _ => {
            let rows = rng.random_range(1..=2usize);
            let split = z_hi - (0.12 + 0.06 * rng.random_range(0.0f32..1.0)) * rows as f32;
            doors(&mut fronts, z_lo, split);
            drawers(&mut fronts, split, z_hi, rows);
        }
    }
    let handle_style = pick(rng, 3);
    let y_face = -hd - c::FRONT_THICKNESS;
    let g = c::FRONT_GAP;
    for ([x0, x1, z0, z1], drawer, left) in fronts {
        mesh.append(&board(
            [x0 + g, y_face, z0 + g],
            [x1 - g, -hd + 0.002, z1 - g],
        ));
        let (hx, hz) = if drawer {
            (0.5 * (x0 + x1), z1 - 0.5 * (z1 - z0).min(0.2))
        } else {
            let x = if left { x1 - 0.05 } else { x0 + 0.05 };
            (x, z0 + 0.5 * (z1 - z0).min(1.0).max(0.5 * (z1 - z0)))
        };
        handle(&mut mesh, handle_style, [hx, y_face, hz], drawer);
    }
    mesh
}

/// A cabinet handle on the front plane at `at`: bar on two standoffs (horizontal on drawers,
/// vertical on doors), a round knob, or none (push-to-open).
fn handle(mesh: &mut TriMesh, style: usize, at: Point3, horizontal: bool) {
    let out = 0.025;
    let front = [at[0], at[1] - out, at[2]];
    match style {
        0 => {
            let half = 0.06;
            let (a, b) = if horizontal {
                (
                    [at[0] - half, at[1] - out, at[2]],
                    [at[0] + half, at[1] - out, at[2]],
                )
            } else {
                (
                    [at[0], at[1] - out, at[2] - half],
                    [at[0], at[1] - out, at[2] + half],
                )
            };
            mesh.append(&cylinder_between(a, b, 0.006, 0.006, 12));
            for e in [a, b] {
                let base = [e[0], at[1] + 0.002, e[2]];
                mesh.append(&cylinder_between(
                    base,
                    [e[0], e[1] + 0.002, e[2]],
                    0.004,
                    0.004,
                    8,
                ));
            }
        }
        1 => {
            mesh.append(&cylinder_between(
                [at[0], at[1] + 0.002, at[2]],
                front,
                0.006,
                0.012,
                16,
            ));
        }
        _ => {}
    }
}

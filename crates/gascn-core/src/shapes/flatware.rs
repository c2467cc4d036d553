//! Thin and flat household objects: utensils (fork, spoon, knife, scissors, spring clamp) and
//! plates (dinner and deep plates, pan lids, trays, cutting boards).
//!
//! Why these two families: the objects a robot meets on a table that the other families do
//! not cover. The `tool` family has only hammers, spatulas and screwdrivers, and no family is
//! a plate or a lid; completions of real forks, knives, scissors, clamps, plates and skillet
//! lids came out as blobs (issue 13). Everything here lies flat on the table with its long
//! side along x, a few millimetres thick, so its scan sees one face and the other is the
//! completion's to infer.
//!
//! As in [`super::household`], each builder draws from the ranges of its `ranges` module
//! (metres) and returns the object in its own frame; [`super::generate`] puts it on the
//! ground. Every part is a closed surface; tapers and bends are orientation-preserving maps.

use std::f32::consts::{FRAC_PI_2, PI};

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::primitives::{
    bend_x_up, cylinder_between, open_vessel, rotate_x, rotate_z, rounded_box_between, torus,
    translate, Profile,
};
use super::{pick, Span};
use crate::mesh::TriMesh;

/// Grid cell of the utensils' boxes: fine enough that a bend or a taper stays smooth.
const CELL: f32 = 0.004;
/// Segments around the plates and lids (the widest revolved bodies of the shapes).
const DISH_SEGMENTS: usize = 72;

// ---------------------------------------------------------------------------------------------
// Utensils
// ---------------------------------------------------------------------------------------------

mod utensil {
    use super::Span;
    /// Cutlery handle (fork, spoon): length, width, thickness.
    pub const HANDLE_LENGTH: Span = Span(0.09, 0.13);
    pub const HANDLE_WIDTH: Span = Span(0.01, 0.022);
    pub const HANDLE_THICKNESS: Span = Span(0.0025, 0.007);
    /// Radius of the gentle bend of cutlery lying on a table (both ends lift off).
    pub const BEND_RADIUS: Span = Span(0.6, 2.0);
    /// Fork head width and length before the tines, tine count and length.
    pub const FORK_HEAD_WIDTH: Span = Span(0.018, 0.028);
    pub const FORK_HEAD_LENGTH: Span = Span(0.012, 0.02);
    pub const TINES: (usize, usize) = (3, 4);
    pub const TINE_LENGTH: Span = Span(0.028, 0.045);
    /// Spoon bowl: radius across, elongation along x, depth, wall.
    pub const SPOON_RADIUS: Span = Span(0.014, 0.024);
    pub const SPOON_ELONGATION: Span = Span(1.25, 1.7);
    pub const SPOON_DEPTH: Span = Span(0.005, 0.011);
    pub const SPOON_WALL: Span = Span(0.0012, 0.002);
    /// Knife: handle (rounder and thicker than a fork's), blade length, width, thickness.
    pub const KNIFE_HANDLE_LENGTH: Span = Span(0.085, 0.12);
    pub const KNIFE_HANDLE_WIDTH: Span = Span(0.014, 0.022);
    pub const KNIFE_HANDLE_THICKNESS: Span = Span(0.006, 0.014);
    pub const KNIFE_BLADE_LENGTH: Span = Span(0.08, 0.15);
    pub const KNIFE_BLADE_WIDTH: Span = Span(0.014, 0.03);
    pub const KNIFE_BLADE_THICKNESS: Span = Span(0.0015, 0.003);
    /// Scissors: blade length and width at the pivot, half the opening angle (rad), handle
    /// arm length, ring radius (to the tube's centre), ring tube radius, ring stretch along
    /// the lever.
    pub const SCISSOR_BLADE_LENGTH: Span = Span(0.055, 0.11);
    pub const SCISSOR_BLADE_WIDTH: Span = Span(0.009, 0.016);
    pub const SCISSOR_THICKNESS: Span = Span(0.0015, 0.0025);
    pub const SCISSOR_OPENING: Span = Span(0.03, 0.3);
    pub const SCISSOR_ARM: Span = Span(0.015, 0.03);
    pub const SCISSOR_RING: Span = Span(0.01, 0.02);
    pub const SCISSOR_RING_TUBE: Span = Span(0.0025, 0.0045);
    pub const SCISSOR_RING_STRETCH: Span = Span(1.0, 1.6);
    /// Spring clamp: jaw length, handle length, lever width and thickness, half the angle
    /// between the handles (rad), spring coil radius.
    pub const CLAMP_JAW: Span = Span(0.03, 0.06);
    pub const CLAMP_HANDLE: Span = Span(0.06, 0.12);
    pub const CLAMP_WIDTH: Span = Span(0.012, 0.026);
    pub const CLAMP_THICKNESS: Span = Span(0.008, 0.018);
    pub const CLAMP_HANDLE_ANGLE: Span = Span(0.12, 0.35);
    pub const CLAMP_COIL: Span = Span(0.007, 0.013);
}

/// Utensil: fork, spoon, knife, scissors or a spring clamp, lying flat along x.
pub(crate) fn utensil(rng: &mut ChaCha8Rng) -> TriMesh {
    match pick(rng, 5) {
        0 => fork(rng),
        1 => spoon(rng),
        2 => knife(rng),
        3 => scissors(rng),
        _ => spring_clamp(rng),
    }
}

/// A flat cutlery handle from `x = 0` to `x = length`, `z` in `[0, thickness]`, narrowing to
/// `neck` (a fraction of the width) at `x = length`.
fn flat_handle(length: f32, width: f32, thickness: f32, neck: f32) -> TriMesh {
    let mut mesh = rounded_box_between(
        [0.0, -0.5 * width, 0.0],
        [length, 0.5 * width, thickness],
        0.45 * thickness,
        2,
        CELL,
    );
    // Widest a fifth of the way in, narrowing to the neck: a y-scale > 0 by x keeps the
    // winding (the map's Jacobian determinant is the scale).
    mesh.map_vertices(|[x, y, z]| {
        let t = (x / length).clamp(0.0, 1.0);
        let s = if t < 0.2 {
            0.85 + 0.75 * t
        } else {
            1.0 - (1.0 - neck) * ((t - 0.2) / 0.8).powf(1.5)
        };
        [x, y * s, z]
    });
    mesh
}

/// A fork's or spoon's handle draw: length, width, thickness.
fn cutlery_handle(rng: &mut ChaCha8Rng) -> (f32, f32, f32) {
    use utensil as u;
    let length = u::HANDLE_LENGTH.sample(rng);
    let width = u::HANDLE_WIDTH.sample(rng);
    (length, width, u::HANDLE_THICKNESS.sample(rng))
}

/// Centres the utensil on x and bends it so both ends lift off the table.
fn bend_flat(mut mesh: TriMesh, rng: &mut ChaCha8Rng) -> TriMesh {
    if let Some((lo, hi)) = mesh.bounds() {
        translate(&mut mesh, [-0.5 * (lo[0] + hi[0]), 0.0, -lo[2]]);
    }
    bend_x_up(&mut mesh, utensil::BEND_RADIUS.sample(rng));
    mesh
}

fn fork(rng: &mut ChaCha8Rng) -> TriMesh {
    use utensil as u;
    let (length, width, thick) = cutlery_handle(rng);
    let head_w = u::FORK_HEAD_WIDTH.sample(rng);
    let head_l = u::FORK_HEAD_LENGTH.sample(rng);
    let tines = rng.random_range(u::TINES.0..=u::TINES.1);
    let tine_l = u::TINE_LENGTH.sample(rng);
    let plate = thick.min(0.0025); // the head and tines are pressed thinner than the handle
    let neck_w = 0.35 * head_w.min(width);
    let mut mesh = flat_handle(length, width, thick, neck_w / width);
    // Head: widens from the neck to the tines' root.
    let mut head = rounded_box_between(
        [length - 0.004, -0.5 * head_w, 0.0],
        [length + head_l, 0.5 * head_w, plate],
        0.45 * plate,
        2,
        CELL,
    );
    let (x0, x1) = (length - 0.004, length + head_l);
    let neck = neck_w / head_w;
    head.map_vertices(|[x, y, z]| {
        let t = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
        [x, y * (neck + (1.0 - neck) * t.sqrt()), z]
    });
    mesh.append(&head);
    let gap = 0.22 * head_w / tines as f32;
    let tine_w = (head_w - gap * (tines - 1) as f32) / tines as f32;
    for k in 0..tines {
        let y0 = -0.5 * head_w + k as f32 * (tine_w + gap);
        let mut tine = rounded_box_between(
            [x1 - 0.002, y0, 0.0],
            [x1 + tine_l, y0 + tine_w, plate],
            0.45 * plate.min(tine_w),
            2,
            CELL,
        );
        // Pointed tips: the last quarter narrows towards the tine's centre line.
        let yc = y0 + 0.5 * tine_w;
        tine.map_vertices(|[x, y, z]| {
            let t = ((x - x1) / tine_l).clamp(0.0, 1.0);
            let s = if t > 0.75 {
                1.0 - 2.4 * (t - 0.75)
            } else {
                1.0
            };
            [x, yc + (y - yc) * s, z]
        });
        mesh.append(&tine);
    }
    bend_flat(mesh, rng)
}

fn spoon(rng: &mut ChaCha8Rng) -> TriMesh {
    use utensil as u;
    let (length, width, thick) = cutlery_handle(rng);
    let radius = u::SPOON_RADIUS.sample(rng);
    let stretch = u::SPOON_ELONGATION.sample(rng);
    let depth = u::SPOON_DEPTH.sample(rng);
    let wall = u::SPOON_WALL.sample(rng);
    // The bowl: a shallow open vessel (a spherical-ish cap with a wall), stretched along x.
    let foot = 0.35 * radius;
    let mut p = Profile::new();
    p.push(foot, 0.0);
    p.curve(16, |t| {
        let a = t * FRAC_PI_2;
        [foot + (radius - foot) * a.sin(), depth * (1.0 - a.cos())]
    });
    let mut bowl = open_vessel(&p.points, wall, 1.2 * wall, 40);
    let centre_x = length + 0.8 * stretch * radius;
    bowl.map_vertices(|[x, y, z]| [centre_x + stretch * x, y, z]);
    let neck = (0.3 * radius / width).min(0.8);
    let mut mesh = flat_handle(length + 0.15 * radius, width, thick, neck);
    // The handle meets the bowl at its rim height.
    translate(&mut mesh, [0.0, 0.0, (depth - thick).max(0.0)]);
    mesh.append(&bowl);
    bend_flat(mesh, rng)
}

fn knife(rng: &mut ChaCha8Rng) -> TriMesh {
    use utensil as u;
    let length = u::KNIFE_HANDLE_LENGTH.sample(rng);
    let width = u::KNIFE_HANDLE_WIDTH.sample(rng);
    let thick = u::KNIFE_HANDLE_THICKNESS.sample(rng);
    let blade_l = u::KNIFE_BLADE_LENGTH.sample(rng);
    let blade_w = u::KNIFE_BLADE_WIDTH.sample(rng);
    let blade_t = u::KNIFE_BLADE_THICKNESS.sample(rng);
    let mut mesh = rounded_box_between(
        [0.0, -0.5 * width, 0.0],
        [length, 0.5 * width, thick],
        0.45 * thick.min(width),
        3,
        CELL,
    );
    // The blade lies on the table, its spine in line with the handle's edge; the cutting
    // edge curves up to the point over its last 40 %.
    let spine = 0.5 * width.min(blade_w);
    let mut blade = rounded_box_between(
        [length - 0.01, spine - blade_w, 0.0],
        [length + blade_l, spine, blade_t],
        0.45 * blade_t,
        2,
        CELL,
    );
    let x0 = length - 0.01;
    blade.map_vertices(|[x, y, z]| {
        let t = ((x - x0) / (blade_l + 0.01)).clamp(0.0, 1.0);
        let s = if t > 0.6 {
            1.0 - 0.92 * ((t - 0.6) / 0.4).powi(2)
        } else {
            1.0
        };
        [x, spine - (spine - y) * s, z]
    });
    mesh.append(&blade);
    bend_flat(mesh, rng)
}

/// A straight piece of a scissors' or a clamp's lever: a rounded bar from `x0` to `x1` along x,
/// `width` across, lying in `z` between `z0` and `z0 + thick`.
fn lever_box(x0: f32, x1: f32, width: f32, z0: f32, thick: f32) -> TriMesh {
    rounded_box_between(
        [x0, -0.5 * width, z0],
        [x1, 0.5 * width, z0 + thick],
        0.45 * thick.min(width),
        2,
        CELL,
    )
}

fn scissors(rng: &mut ChaCha8Rng) -> TriMesh {
    use utensil as u;
    let blade_l = u::SCISSOR_BLADE_LENGTH.sample(rng);
    let blade_w = u::SCISSOR_BLADE_WIDTH.sample(rng);
    let thick = u::SCISSOR_THICKNESS.sample(rng);
    let half_open = u::SCISSOR_OPENING.sample(rng);
    let mut mesh = TriMesh::default();
    for (side, z0) in [(1.0f32, 0.0), (-1.0, thick)] {
        let arm = u::SCISSOR_ARM.sample(rng);
        let ring = u::SCISSOR_RING.sample(rng);
        let tube = u::SCISSOR_RING_TUBE.sample(rng).min(0.45 * ring);
        let stretch = u::SCISSOR_RING_STRETCH.sample(rng);
        // The blade: full width at the pivot, tapering to a narrow tip.
        let mut blade = lever_box(-0.006, blade_l, blade_w, z0, thick);
        blade.map_vertices(|[x, y, z]| {
            let t = (x / blade_l).clamp(0.0, 1.0);
            [x, y * (1.0 - 0.75 * t), z]
        });
        let mut lever = blade;
        // The finger ring: a torus lying flat, stretched along the lever, its tube resting on
        // the lever's plane, off to the side so the two rings sit next to each other.
        let (cx, cy) = (-arm - ring * stretch, -side * 0.7 * (ring + tube));
        let mut loop_ = torus(ring, tube, 40, 12);
        loop_.map_vertices(|[x, y, z]| [cx + stretch * x, cy + y, z0 + tube + z]);
        lever.append(&loop_);
        // The arm from the pivot to the ring, sheared sideways towards it (a shear keeps the
        // winding: its Jacobian determinant is 1).
        let reach = arm + 0.5 * ring;
        let mut arm_part = lever_box(-reach, 0.004, 0.6 * blade_w, z0, thick);
        arm_part.map_vertices(|[x, y, z]| [x, y + cy * (-x / reach).clamp(0.0, 1.0), z]);
        lever.append(&arm_part);
        // Each lever is rotated so the blades cross at the pivot: the handles open with them.
        rotate_z(&mut lever, [0.0; 3], side * half_open);
        mesh.append(&lever);
    }
    mesh.append(&cylinder_between(
        [0.0, 0.0, -0.0005],
        [0.0, 0.0, 2.0 * thick + 0.001],
        0.35 * blade_w,
        0.35 * blade_w,
        16,
    ));
    mesh
}

fn spring_clamp(rng: &mut ChaCha8Rng) -> TriMesh {
    use utensil as u;
    let jaw = u::CLAMP_JAW.sample(rng);
    let handle = u::CLAMP_HANDLE.sample(rng);
    let width = u::CLAMP_WIDTH.sample(rng);
    let thick = u::CLAMP_THICKNESS.sample(rng);
    let open = u::CLAMP_HANDLE_ANGLE.sample(rng);
    let coil = u::CLAMP_COIL.sample(rng);
    let mut mesh = TriMesh::default();
    for side in [1.0f32, -1.0] {
        // Jaw: closed against the other one along the x axis.
        let mut jaw_part = lever_box(-0.005, jaw, width, 0.0, thick);
        translate(&mut jaw_part, [0.0, side * 0.5 * width, 0.0]);
        mesh.append(&jaw_part);
        // Handle: from the pivot backwards, opened by `open` and wider at the grip.
        let mut grip = lever_box(-handle, 0.005, width, 0.0, thick);
        grip.map_vertices(|[x, y, z]| {
            let t = (-x / handle).clamp(0.0, 1.0);
            [x, y * (1.0 + 0.4 * t), z]
        });
        translate(&mut grip, [0.0, side * 0.5 * width, 0.0]);
        rotate_z(&mut grip, [0.0; 3], -side * open);
        mesh.append(&grip);
    }
    // The spring and pivot: a coil around a pin along z at the pivot.
    let z_mid = 0.5 * thick;
    let mut spring = torus(coil, 0.3 * coil, 32, 10);
    translate(&mut spring, [0.0, 0.0, z_mid]);
    mesh.append(&spring);
    mesh.append(&cylinder_between(
        [0.0, 0.0, -0.001],
        [0.0, 0.0, thick + 0.001],
        0.5 * coil,
        0.5 * coil,
        16,
    ));
    mesh
}

// ---------------------------------------------------------------------------------------------
// Plates
// ---------------------------------------------------------------------------------------------

mod plate {
    use super::Span;
    /// Dinner plate or saucer: rim radius, height, foot ring radius (fraction of the rim
    /// radius) and height, well radius (fraction), wall.
    pub const RADIUS: Span = Span(0.07, 0.15);
    pub const HEIGHT: Span = Span(0.012, 0.03);
    /// Deep (soup, pasta) plates: height.
    pub const DEEP_HEIGHT: Span = Span(0.03, 0.055);
    pub const FOOT: Span = Span(0.35, 0.6);
    pub const FOOT_HEIGHT: Span = Span(0.002, 0.005);
    pub const WELL: Span = Span(0.5, 0.75);
    pub const WALL: Span = Span(0.003, 0.006);
    /// Pan lid: radius, dome height, wall, knob radius and height, rim tube.
    pub const LID_RADIUS: Span = Span(0.09, 0.15);
    pub const LID_HEIGHT: Span = Span(0.012, 0.04);
    pub const LID_WALL: Span = Span(0.0025, 0.004);
    pub const KNOB_RADIUS: Span = Span(0.008, 0.016);
    pub const KNOB_HEIGHT: Span = Span(0.012, 0.03);
    pub const LID_RIM: Span = Span(0.002, 0.004);
    /// Tray and cutting board: width, depth, thickness, edge radius; tray rim height and
    /// width.
    pub const BOARD_WIDTH: Span = Span(0.22, 0.45);
    pub const BOARD_DEPTH: Span = Span(0.14, 0.32);
    pub const BOARD_THICKNESS: Span = Span(0.01, 0.03);
    pub const BOARD_EDGE: Span = Span(0.002, 0.008);
    pub const TRAY_RIM_HEIGHT: Span = Span(0.012, 0.03);
    pub const TRAY_RIM_WIDTH: Span = Span(0.006, 0.012);
}

/// Plate: a dinner plate or saucer, a deep plate, a pan lid with a knob, a tray or a cutting
/// board.
pub(crate) fn dish(rng: &mut ChaCha8Rng) -> TriMesh {
    match pick(rng, 5) {
        0 => dinner_plate(rng, plate::HEIGHT),
        1 => dinner_plate(rng, plate::DEEP_HEIGHT),
        2 => pan_lid(rng),
        3 => board(rng, true),
        _ => board(rng, false),
    }
}

/// A plate as an open vessel: foot ring, a flat well, a rim rising to `height`.
fn dinner_plate(rng: &mut ChaCha8Rng, height: Span) -> TriMesh {
    use plate as p;
    let radius = p::RADIUS.sample(rng);
    let height = height.sample(rng);
    let foot = radius * p::FOOT.sample(rng);
    let foot_h = p::FOOT_HEIGHT.sample(rng);
    let well = (radius * p::WELL.sample(rng)).max(foot + 0.005);
    let wall = p::WALL.sample(rng);
    let mut q = Profile::new();
    q.push(foot, 0.0);
    q.push(foot, foot_h);
    q.line_to(well, foot_h + 0.3 * wall, 6);
    q.curve(20, |t| {
        let a = t * FRAC_PI_2;
        // Concave-up rim: flat near the well, steepening, then flaring at the edge.
        [
            well + (radius - well) * t,
            foot_h + 0.3 * wall + (height - foot_h - 0.3 * wall) * (1.0 - a.cos()).powf(0.8),
        ]
    });
    open_vessel(&q.points, wall, foot_h + wall, DISH_SEGMENTS)
}

/// A pan lid: a shallow dome shell open below, a rim bead and a knob on top.
fn pan_lid(rng: &mut ChaCha8Rng) -> TriMesh {
    use plate as p;
    let radius = p::LID_RADIUS.sample(rng);
    let height = p::LID_HEIGHT.sample(rng);
    let wall = p::LID_WALL.sample(rng);
    let knob_r = p::KNOB_RADIUS.sample(rng);
    let knob_h = p::KNOB_HEIGHT.sample(rng);
    let rim = p::LID_RIM.sample(rng);
    // Built as a vessel with its "floor" at the dome's apex, then turned over.
    let apex = 0.8 * knob_r;
    let mut q = Profile::new();
    q.push(apex, 0.0);
    q.curve(24, |t| {
        let r = apex + (radius - apex) * t;
        [r, height * t * t]
    });
    let mut mesh = open_vessel(&q.points, wall, wall, DISH_SEGMENTS);
    rotate_x(&mut mesh, [0.0; 3], PI);
    translate(&mut mesh, [0.0, 0.0, height + 0.35 * wall]);
    // A bead around the rim (a rolled metal edge), resting on the table.
    let mut bead = torus(radius - 0.5 * rim, rim, DISH_SEGMENTS, 10);
    translate(&mut bead, [0.0, 0.0, rim]);
    mesh.append(&bead);
    // Knob: a stem and a wider cap.
    let top = height + 0.35 * wall;
    mesh.append(&cylinder_between(
        [0.0, 0.0, top - wall],
        [0.0, 0.0, top + 0.6 * knob_h],
        0.5 * knob_r,
        0.55 * knob_r,
        20,
    ));
    mesh.append(&cylinder_between(
        [0.0, 0.0, top + 0.55 * knob_h],
        [0.0, 0.0, top + knob_h],
        knob_r,
        0.9 * knob_r,
        24,
    ));
    mesh
}

/// A cutting board (a slab) or a tray (a thinner slab with a rim on all four sides).
fn board(rng: &mut ChaCha8Rng, tray: bool) -> TriMesh {
    use plate as p;
    let w = p::BOARD_WIDTH.sample(rng);
    let d = p::BOARD_DEPTH.sample(rng).min(0.9 * w);
    let t = if tray {
        0.5 * p::BOARD_THICKNESS.sample(rng)
    } else {
        p::BOARD_THICKNESS.sample(rng)
    };
    let edge = p::BOARD_EDGE.sample(rng);
    let cell = 0.02;
    let mut mesh = rounded_box_between(
        [-0.5 * w, -0.5 * d, 0.0],
        [0.5 * w, 0.5 * d, t],
        edge,
        2,
        cell,
    );
    if tray {
        let h = p::TRAY_RIM_HEIGHT.sample(rng);
        let b = p::TRAY_RIM_WIDTH.sample(rng);
        let r = 0.45 * b;
        for (lo, hi) in [
            ([-0.5 * w, -0.5 * d], [0.5 * w, -0.5 * d + b]),
            ([-0.5 * w, 0.5 * d - b], [0.5 * w, 0.5 * d]),
            ([-0.5 * w, -0.5 * d], [-0.5 * w + b, 0.5 * d]),
            ([0.5 * w - b, -0.5 * d], [0.5 * w, 0.5 * d]),
        ] {
            mesh.append(&rounded_box_between(
                [lo[0], lo[1], 0.0],
                [hi[0], hi[1], t + h],
                r,
                2,
                cell,
            ));
        }
    }
    mesh
}

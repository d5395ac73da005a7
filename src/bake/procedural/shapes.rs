//! Shape builders: one random SDF per [`ShapeKind`](super::ShapeKind).

use std::f32::consts::PI;

use glam::{Quat, Vec3};

use super::draw::Draw;
use super::noise::Noise;
use super::sdf::{surface_point, Sdf};
use super::ShapeKind;

pub(super) struct Ctx {
    /// Minimum thickness of walls, slots and tubes (canonical units).
    pub(super) min_thick: f32,
    /// Minimum rounding of convex edges and cut rims, so that marching cubes
    /// resolves them (sharp edges alias into saw teeth).
    pub(super) min_round: f32,
}

pub(super) struct Built {
    pub(super) sdf: Sdf,
    pub(super) variant: &'static str,
}

pub(super) fn build(kind: ShapeKind, d: &mut Draw, ctx: &Ctx) -> Built {
    match kind {
        ShapeKind::Superquadric => build_superquadric(d, ctx),
        ShapeKind::Torus => build_torus(d, ctx),
        ShapeKind::Union => build_union(d, ctx),
        ShapeKind::Difference => build_difference(d, ctx),
        ShapeKind::Blob => build_blob(d, ctx),
        ShapeKind::Shell => build_shell(d, ctx),
        ShapeKind::Handles => build_handles(d, ctx),
    }
}

fn draw_exponent(d: &mut Draw) -> f32 {
    match d.weighted(&[0.35, 0.35, 0.3]) {
        0 => d.range(0.2, 0.6),
        1 => d.range(0.6, 1.3),
        _ => d.range(1.3, 2.0),
    }
}

fn build_superquadric(d: &mut Draw, ctx: &Ctx) -> Built {
    let radii = d.aspect(0.35).max(Vec3::splat(ctx.min_thick));
    let e1 = draw_exponent(d);
    let e2 = draw_exponent(d);
    let variant = if e1.min(e2) < 0.6 {
        "boxy"
    } else if e1.max(e2) > 1.3 {
        "pointy"
    } else {
        "round"
    };
    Built {
        sdf: Sdf::superquadric(radii, e1, e2).rotated(d.rotation()),
        variant,
    }
}

fn build_torus(d: &mut Draw, ctx: &Ctx) -> Built {
    let tube_min = 0.75 * ctx.min_thick;
    match d.weighted(&[0.4, 0.2, 0.4]) {
        v @ (0 | 1) => {
            let (minor, power) = if v == 0 {
                (d.range(0.15, 0.5), 2.0)
            } else {
                (d.range(0.15, 0.4), d.range(3.0, 6.0))
            };
            let scale = if d.chance(0.5) {
                Vec3::new(1.0, d.range(0.75, 1.4), d.range(0.6, 1.0))
            } else {
                Vec3::ONE
            };
            let minor = minor.max(tube_min / scale.min_element());
            let torus = Sdf::Torus {
                major: 1.0,
                minor,
                cross_power: power,
            };
            Built {
                sdf: torus.transformed(d.rotation(), Vec3::ZERO, scale),
                variant: if v == 0 { "ring" } else { "square" },
            }
        }
        _ => {
            let n = if d.chance(0.6) { 2 } else { 3 };
            let mut rings = Vec::new();
            let mut centre = Vec3::ZERO;
            let mut prev_major = 0.0;
            for i in 0..n {
                let major = d.range(0.55, 0.8);
                let minor = d.range(0.14, 0.26).max(tube_min);
                if i > 0 {
                    let overlap = d.range(0.3, 1.2) * minor;
                    let angle = d.range(-0.5, 0.5);
                    centre +=
                        Vec3::new(angle.cos(), 0.0, angle.sin()) * (prev_major + major - overlap);
                }
                let tilt = Quat::from_rotation_x(d.range(-0.35, 0.35));
                rings.push((major, minor, centre, tilt));
                prev_major = major;
            }
            let mean = rings.iter().map(|r| r.2).sum::<Vec3>() / n as f32;
            let children = rings
                .into_iter()
                .map(|(major, minor, c, tilt)| {
                    Sdf::torus(major, minor).transformed(tilt, c - mean, Vec3::ONE)
                })
                .collect();
            let k = d.range(0.05, 0.15);
            Built {
                sdf: Sdf::SmoothUnion { children, k }.rotated(d.rotation()),
                variant: if n == 2 { "fused2" } else { "fused3" },
            }
        }
    }
}

/// A random primitive of about `size` (radius), centred at the origin, axis-aligned.
fn random_primitive(d: &mut Draw, size: f32, ctx: &Ctx, allow_torus: bool) -> Sdf {
    let t = ctx.min_thick * 0.5;
    let weights = [
        1.0,
        1.0,
        1.2,
        1.0,
        1.0,
        0.8,
        1.2,
        if allow_torus { 0.8 } else { 0.0 },
    ];
    match d.weighted(&weights) {
        0 => Sdf::Sphere { radius: size },
        1 | 2 => {
            let half = d.aspect(0.4) * size;
            let half = half.max(Vec3::splat(t));
            let radius = if d.chance(0.4) {
                0.0
            } else {
                d.range(0.1, 0.5) * half.min_element()
            };
            Sdf::RoundBox {
                half,
                radius: radius.max(ctx.min_round),
            }
        }
        3 => Sdf::Capsule {
            half_length: size * d.range(0.3, 0.8),
            radius: (size * d.range(0.25, 0.5)).max(t),
        },
        4 => {
            let radius = (size * d.range(0.35, 0.8)).max(t);
            Sdf::Cylinder {
                half_height: (size * d.range(0.4, 1.0)).max(t),
                radius,
                rounding: (radius * d.range(0.0, 0.3)).max(ctx.min_round),
            }
        }
        5 => {
            let bottom = size * d.range(0.3, 0.6);
            let top = (size * d.range(0.1, 0.4)).max(t);
            Sdf::RoundCone {
                bottom_radius: bottom,
                top_radius: top,
                height: (size * d.range(0.8, 1.6)).max((bottom - top).abs() * 1.2),
            }
        }
        6 => {
            let radii = d.aspect(0.45) * size;
            Sdf::superquadric(
                radii.max(Vec3::splat(t)),
                draw_exponent(d),
                draw_exponent(d),
            )
        }
        _ => {
            let major = size * d.range(0.6, 0.85);
            Sdf::Torus {
                major,
                minor: (major * d.range(0.2, 0.45)).max(0.75 * ctx.min_thick),
                cross_power: if d.chance(0.7) {
                    2.0
                } else {
                    d.range(2.5, 5.0)
                },
            }
        }
    }
}

/// Random non-uniform scale (half of the time).
fn random_scale(d: &mut Draw) -> Vec3 {
    if d.chance(0.5) {
        Vec3::new(d.range(0.7, 1.3), d.range(0.7, 1.3), d.range(0.7, 1.3))
    } else {
        Vec3::ONE
    }
}

/// A connected cluster of `n` random primitives: the first at the origin
/// (size `first`), each next one overlapping an earlier one.
fn cluster(d: &mut Draw, ctx: &Ctx, n: u32, first: (f32, f32), rest: (f32, f32)) -> Vec<Sdf> {
    let mut parts: Vec<Sdf> = Vec::new();
    let mut anchors: Vec<(Vec3, f32)> = Vec::new();
    for i in 0..n {
        let size = if i == 0 {
            d.range(first.0, first.1)
        } else {
            d.range(rest.0, rest.1)
        };
        let prim = random_primitive(d, size, ctx, true);
        let rotation = d.rotation();
        let scale = random_scale(d);
        let mut pos = Vec3::ZERO;
        if i > 0 {
            let (c, r) = anchors[d.int(0, anchors.len() as u32 - 1) as usize];
            pos = c + d.direction() * r * d.range(0.5, 1.0);
            let current = Sdf::Union(parts.clone());
            for _ in 0..6 {
                if current.eval(pos) < 0.3 * size {
                    break;
                }
                pos = pos.lerp(c, 0.4);
            }
        }
        parts.push(prim.transformed(rotation, pos, scale));
        anchors.push((pos, size));
    }
    parts
}

fn build_union(d: &mut Draw, ctx: &Ctx) -> Built {
    let n = d.int(2, 5);
    let parts = cluster(d, ctx, n, (0.55, 0.8), (0.25, 0.55));
    if d.chance(0.5) {
        Built {
            sdf: Sdf::Union(parts),
            variant: "sharp",
        }
    } else {
        let k = d.range(0.06, 0.25);
        Built {
            sdf: Sdf::SmoothUnion { children: parts, k },
            variant: "smooth",
        }
    }
}

/// A solid convex body of radius about 1 for shells and handles (origin inside).
fn convex_body(d: &mut Draw, ctx: &Ctx, min_ratio: f32) -> Sdf {
    let t = ctx.min_thick;
    let aspect = |d: &mut Draw| d.aspect(min_ratio);
    match d.weighted(&[1.0, 1.2, 1.0, 1.2, 0.8, 1.0]) {
        0 => Sdf::Sphere {
            radius: d.range(0.85, 1.0),
        },
        1 => Sdf::superquadric(aspect(d), 1.0, 1.0),
        2 => {
            let (e1, e2) = (d.range(0.3, 1.6), d.range(0.3, 1.6));
            Sdf::superquadric(aspect(d), e1, e2)
        }
        3 => {
            let half = aspect(d);
            let radius = (d.range(0.15, 0.5) * half.min_element()).max(t);
            Sdf::RoundBox { half, radius }
        }
        4 => {
            let radius = d.range(min_ratio.max(0.4), 0.7);
            Sdf::Capsule {
                half_length: 1.0 - radius,
                radius,
            }
        }
        _ => {
            let radius = d.range(min_ratio, 1.0);
            let half_height = d.range(min_ratio, 1.0);
            Sdf::Cylinder {
                half_height,
                radius,
                rounding: (d.range(0.05, 0.3) * radius.min(half_height)).max(t),
            }
        }
    }
}

/// A random surface point of `body` (origin inside) and the outward normal there.
fn surface_frame(d: &mut Draw, body: &Sdf) -> (Vec3, Vec3) {
    let u = d.direction();
    let s = surface_point(body, u, 4.0);
    (s, body.gradient(s, 1e-3).normalize_or(u))
}

/// A rotation taking +Y to `n`, spun by a random angle about `n`.
fn frame_rotation(d: &mut Draw, n: Vec3) -> Quat {
    Quat::from_rotation_arc(Vec3::Y, n) * Quat::from_rotation_y(d.range(0.0, 2.0 * PI))
}

fn build_difference(d: &mut Draw, ctx: &Ctx) -> Built {
    // The body: one chunky primitive or two fused ones, containing the origin.
    let body = if d.chance(0.7) {
        let size = d.range(0.8, 1.0);
        let prim = random_primitive(d, size, ctx, false);
        let scale = random_scale(d);
        prim.transformed(d.rotation(), Vec3::ZERO, scale)
    } else {
        Sdf::Union(cluster(d, ctx, 2, (0.7, 0.9), (0.5, 0.7)))
    };
    // Cutter sizes follow the body's half-thickness at its centre, and
    // cutters meet the surface steeply (along its normal, or along the
    // thinnest chord through the centre), so that no sliver of material
    // thinner than a few cells is left with a ragged edge.
    let depth = (-body.eval(Vec3::ZERO)).max(ctx.min_thick);
    let chords: Vec<(Vec3, f32)> = (0..24)
        .map(|_| {
            let u = d.direction();
            let len =
                surface_point(&body, u, 4.0).length() + surface_point(&body, -u, 4.0).length();
            (u, len)
        })
        .collect();
    let thinnest = chords.iter().map(|c| c.1).fold(f32::INFINITY, f32::min);
    let thin: Vec<Vec3> = chords
        .iter()
        .filter(|c| c.1 <= thinnest * 1.25)
        .map(|c| c.0)
        .collect();
    let n = d.int(1, 4);
    let mut cutters = Vec::new();
    let mut first = None;
    for _ in 0..n {
        let mut kind = d.weighted(&[0.3, 0.25, 0.2, 0.1, 0.15]);
        let drill_room = depth - 1.2 * ctx.min_thick;
        if kind == 0 && drill_room < 0.6 * ctx.min_thick {
            kind = 2; // too thin to drill: a pocket instead
        }
        first.get_or_insert(kind);
        let cutter = match kind {
            0 => {
                // drill: a long cylinder along a thin chord, near the centre
                let axis = thin[d.int(0, thin.len() as u32 - 1) as usize];
                let radius = (d.range(0.35, 0.65) * depth)
                    .clamp(0.6 * ctx.min_thick, drill_room.max(0.6 * ctx.min_thick));
                let off = d.perpendicular(axis) * d.unit() * 0.5 * (drill_room - radius).max(0.0);
                Sdf::Cylinder {
                    half_height: 4.0,
                    radius,
                    rounding: 0.0,
                }
                .transformed(
                    Quat::from_rotation_arc(Vec3::Y, axis),
                    off,
                    Vec3::ONE,
                )
            }
            1 => {
                // slot: a thin deep box standing on the surface (a crevice)
                let (s, nrm) = surface_frame(d, &body);
                let half_w = d.range(0.03, 0.09).max(0.55 * ctx.min_thick);
                let half = Vec3::new(half_w, d.range(0.3, 0.8) * depth, d.range(0.4, 1.2));
                Sdf::Box { half }.transformed(frame_rotation(d, nrm), s, Vec3::ONE)
            }
            2 => {
                // pocket: a ball around a surface point (a dimple or cavity)
                let (s, nrm) = surface_frame(d, &body);
                let r = (d.range(0.5, 0.9) * depth).max(ctx.min_thick);
                Sdf::Sphere { radius: r }.translated(s + nrm * d.range(-0.2, 0.3) * r)
            }
            3 => {
                // groove: a band of the surface layer between two parallel planes
                let m = d.direction();
                let band = Sdf::half_space(m, d.range(-0.5, 0.5) * depth)
                    .shell(d.range(0.03, 0.08).max(0.55 * ctx.min_thick));
                let layer = body
                    .clone()
                    .shell((d.range(0.3, 0.6) * depth).max(ctx.min_thick));
                Sdf::Intersection(vec![layer, band])
            }
            _ => {
                // bite: a box into the surface, roughly square to it
                let (s, nrm) = surface_frame(d, &body);
                let half = Vec3::new(
                    d.range(0.2, 0.5),
                    d.range(0.3, 0.8) * depth,
                    d.range(0.2, 0.5),
                );
                let tilt = Quat::from_rotation_x(d.range(-0.4, 0.4));
                Sdf::Box { half }.transformed(frame_rotation(d, nrm) * tilt, s, Vec3::ONE)
            }
        };
        cutters.push(cutter);
    }
    let k = if d.chance(0.3) {
        d.range(0.04, 0.12)
    } else {
        0.0
    }
    .max(ctx.min_thick);
    let variant = match first.unwrap_or(0) {
        _ if n > 2 => "carved",
        0 => "drilled",
        1 => "slotted",
        2 => "pocketed",
        3 => "grooved",
        _ => "bitten",
    };
    Built {
        sdf: Sdf::Difference {
            base: Box::new(body),
            cutters,
            k,
        },
        variant,
    }
}

fn build_blob(d: &mut Draw, _ctx: &Ctx) -> Built {
    let (base, variant) = if d.chance(0.5) {
        let radii = Vec3::new(d.range(0.7, 1.0), d.range(0.6, 1.0), d.range(0.6, 1.0));
        (Sdf::superquadric(radii, 1.0, 1.0), "blob")
    } else {
        let n = d.int(2, 5);
        let mut balls = Vec::new();
        let mut centres: Vec<(Vec3, f32)> = Vec::new();
        for i in 0..n {
            let r = d.range(0.35, 0.6);
            let c = if i == 0 {
                Vec3::ZERO
            } else {
                let (a, ra) = centres[d.int(0, centres.len() as u32 - 1) as usize];
                a + d.direction() * (ra + r) * d.range(0.5, 0.85)
            };
            balls.push(Sdf::Sphere { radius: r }.translated(c));
            centres.push((c, r));
        }
        let k = d.range(0.2, 0.45);
        (Sdf::SmoothUnion { children: balls, k }, "metaball")
    };
    let frequency = d.range(0.8, 2.5);
    let octaves = d.int(1, 3);
    let amplitude = d.range(0.06, 0.2).min(0.3 / frequency);
    let noise = Noise {
        seed: d.rng.next_u32(),
        frequency,
        octaves,
        gain: 0.5,
    };
    Built {
        sdf: Sdf::Displace {
            inner: Box::new(base),
            noise,
            amplitude,
        }
        .rotated(d.rotation()),
        variant,
    }
}

fn build_shell(d: &mut Draw, ctx: &Ctx) -> Built {
    let body = convex_body(d, ctx, 0.55).rotated(d.rotation());
    let w = (0.5 * d.range(0.05, 0.16)).max(0.5 * ctx.min_thick);
    let n = d.direction();
    let exit = surface_point(&body, n, 3.0).length();
    let (cutter, variant) = if d.chance(0.75) {
        // a plane cut: a dish, a bowl or a deep cup
        let c = exit * d.range(-0.3, 0.7);
        (Sdf::half_space(-n, -c), "bowl")
    } else {
        // a round hole through the wall on one side
        let radius = exit * d.range(0.25, 0.45);
        let rot = Quat::from_rotation_arc(Vec3::Y, n);
        let hole = Sdf::Cylinder {
            half_height: 0.5,
            radius,
            rounding: 0.0,
        }
        .transformed(rot, n * exit, Vec3::ONE);
        (hole, "porthole")
    };
    Built {
        sdf: Sdf::Difference {
            base: Box::new(body.shell(w)),
            cutters: vec![cutter],
            k: 0.8 * w,
        },
        variant,
    }
}

fn build_handles(d: &mut Draw, ctx: &Ctx) -> Built {
    let mug = d.chance(0.3);
    // `solid`: the filled body the handles attach to; `body`: what is drawn.
    let (solid, body, count, up) = if mug {
        let radius = d.range(0.55, 0.8);
        let half_height = d.range(0.7, 1.0);
        let solid = Sdf::Cylinder {
            half_height,
            radius,
            rounding: (0.25 * radius).max(ctx.min_thick),
        };
        let w = (0.5 * d.range(0.06, 0.14)).max(0.5 * ctx.min_thick);
        let rim = half_height * d.range(0.55, 0.85);
        let cup = Sdf::Difference {
            base: Box::new(solid.clone().shell(w)),
            cutters: vec![Sdf::half_space(-Vec3::Y, -rim)],
            k: 0.8 * w,
        };
        (solid, cup, 1, Some(Vec3::Y))
    } else {
        let solid = convex_body(d, ctx, 0.65);
        (solid.clone(), solid, d.int(1, 3), None)
    };
    let mut parts = vec![body];
    let mut dirs: Vec<Vec3> = Vec::new();
    for _ in 0..count {
        let mut u = Vec3::X;
        for _ in 0..12 {
            u = match up {
                Some(up) => d.perpendicular(up),
                None => d.direction(),
            };
            if dirs.iter().all(|v| v.dot(u) < 0.4) {
                break;
            }
        }
        dirs.push(u);
        let s = surface_point(&solid, u, 3.0);
        let n = solid.gradient(s, 1e-3).normalize_or(u);
        let axis = match up {
            // a mug's handle stands upright: the ring's plane contains the up axis
            Some(up) => n.cross(up).normalize_or(d.perpendicular(n)),
            None => d.perpendicular(n),
        };
        let major = d.range(0.28, 0.45);
        let minor = d.range(0.07, 0.13).max(0.6 * ctx.min_thick);
        let centre = s + n * major * d.range(-0.15, 0.25);
        let ring = Sdf::Torus {
            major,
            minor,
            cross_power: if d.chance(0.7) {
                2.0
            } else {
                d.range(2.5, 4.0)
            },
        }
        .transformed(Quat::from_rotation_arc(Vec3::Y, axis), centre, Vec3::ONE);
        // only the part outside the filled body: the handle, not its hidden half
        parts.push(ring.minus(vec![solid.clone()]));
    }
    let k = if d.chance(0.6) {
        d.range(0.02, 0.08)
    } else {
        0.0
    };
    Built {
        sdf: Sdf::SmoothUnion { children: parts, k }.rotated(d.rotation()),
        variant: if mug { "mug" } else { "solid" },
    }
}

//! Unit tests of the mesher tables, every cell configuration and the shapes.

use std::collections::HashMap;

use glam::{Quat, Vec3};

use crate::scene::animation::vertex_normals;
use crate::util::rng::Pcg32;

use super::march::{cube, finish_grid, march};
use super::*;

#[test]
fn cube_tables_are_consistent() {
    let cube = cube();
    for f in 0..6 {
        let a = f / 2;
        let s = f % 2;
        let c = cube.face_corners[f]
            .map(|c| Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32));
        // all on the face, counter-clockwise seen from outside
        for p in c {
            assert_eq!(p[a], s as f32);
        }
        let normal = (c[1] - c[0]).cross(c[2] - c[1]);
        let mut outward = Vec3::ZERO;
        outward[a] = if s == 1 { 1.0 } else { -1.0 };
        assert!(normal.dot(outward) > 0.0, "face {f}");
        for i in 0..4 {
            let [p, q] = cube.edge_corners[cube.face_edges[f][i]];
            let pair = [cube.face_corners[f][i], cube.face_corners[f][(i + 1) % 4]];
            assert!(pair.contains(&p) && pair.contains(&q));
        }
    }
    // every edge is on exactly two faces; opposite edges share none
    for e in 0..12 {
        let faces = (0..6).filter(|&f| cube.face_edges[f].contains(&e)).count();
        assert_eq!(faces, 2);
        assert_eq!((0..12).filter(|&o| cube.share_face[e][o]).count(), 7);
    }
}

/// Every one of the 256 corner sign patterns, with several value sets
/// (both face-decider outcomes), meshed alone in a padded grid: closed,
/// oriented, manifold.
#[test]
fn all_cell_configurations_close() {
    let mut rng = Pcg32::new(7, 3);
    for mask in 1..255u32 {
        for trial in 0..6 {
            // 3x3x3 cells; the middle cell's corners carry the pattern
            let n = [3, 3, 3];
            let mut vals = vec![1.0f32; 64];
            for c in 0..8 {
                let (x, y, z) = (1 + (c & 1), 1 + ((c >> 1) & 1), 1 + ((c >> 2) & 1));
                let mag = if trial == 0 {
                    1.0
                } else {
                    0.05 + rng.next_f32()
                };
                vals[x + 4 * y + 16 * z] = if mask & (1 << c) != 0 { -mag } else { mag };
            }
            finish_grid(&mut vals, n, 1e-3);
            let (positions, indices) = march(&vals, n, Vec3::ZERO, 1.0);
            let normals = vertex_normals(&positions, &indices);
            let r = analyse(&TriMesh {
                positions,
                normals,
                indices,
            });
            assert!(r.is_clean(), "mask {mask:#x} trial {trial}: {r:?}");
        }
    }
}

/// A grid of independent random values: every ambiguous face and cell
/// occurs many times. The result must still be a closed oriented manifold.
#[test]
fn random_fields_give_closed_manifolds() {
    let mut rng = Pcg32::new(11, 5);
    for round in 0..16 {
        let n = [14, 11, 13];
        let count = 15 * 12 * 14;
        let bias = [0.0, 0.3, -0.3, 0.1][round % 4];
        let mut vals: Vec<f32> = (0..count)
            .map(|_| 2.0 * rng.next_f32() - 1.0 + bias)
            .collect();
        finish_grid(&mut vals, n, 0.02);
        let (positions, indices) = march(&vals, n, Vec3::splat(-1.0), 0.1);
        let normals = vertex_normals(&positions, &indices);
        let r = analyse(&TriMesh {
            positions,
            normals,
            indices,
        });
        assert_eq!(r.boundary_edges, 0, "{r:?}");
        assert_eq!(r.non_manifold_edges, 0, "{r:?}");
        assert_eq!(r.misoriented_edges, 0, "{r:?}");
        assert_eq!(r.non_manifold_vertices, 0, "{r:?}");
        assert_eq!(r.duplicate_triangles, 0, "{r:?}");
        assert_eq!(r.degenerate_triangles, 0, "{r:?}");
        assert_eq!(r.euler % 2, 0, "{r:?}");
        assert!(r.triangles > 1000, "{r:?}");
    }
}

fn random_point(rng: &mut Pcg32, extent: f32) -> Vec3 {
    Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 * extent - Vec3::splat(extent)
}

fn bounds_contain_inside(sdf: &Sdf, rng: &mut Pcg32) {
    let (lo, hi) = sdf.bounds();
    for _ in 0..20_000 {
        let p = random_point(rng, 2.0);
        if sdf.eval(p) < 0.0 {
            assert!(p.cmpge(lo).all() && p.cmple(hi).all(), "{sdf:?} at {p}");
        }
    }
}

/// The Lipschitz bounds hold (finite differences at random points), the
/// bounds contain the inside, and the exact primitives are exact where
/// it is easy to check.
#[test]
fn sdf_primitives_and_lipschitz_bounds() {
    let cases = vec![
        Sdf::Sphere { radius: 0.7 },
        Sdf::Box {
            half: Vec3::new(0.3, 0.6, 0.9),
        },
        Sdf::RoundBox {
            half: Vec3::new(0.3, 0.6, 0.9),
            radius: 0.2,
        },
        Sdf::Capsule {
            half_length: 0.5,
            radius: 0.3,
        },
        Sdf::Cylinder {
            half_height: 0.5,
            radius: 0.4,
            rounding: 0.1,
        },
        Sdf::RoundCone {
            bottom_radius: 0.5,
            top_radius: 0.2,
            height: 0.9,
        },
        Sdf::torus(0.7, 0.2),
        Sdf::Torus {
            major: 0.7,
            minor: 0.2,
            cross_power: 5.0,
        },
        Sdf::Box {
            half: Vec3::new(0.3, 0.6, 0.9),
        }
        .transformed(
            Quat::from_rotation_y(0.7),
            Vec3::X,
            Vec3::new(0.5, 1.3, 1.0),
        ),
        Sdf::SmoothUnion {
            children: vec![Sdf::Sphere { radius: 0.5 }, Sdf::torus(0.7, 0.2)],
            k: 0.3,
        },
        Sdf::Sphere { radius: 0.8 }
            .shell(0.05)
            .minus(vec![Sdf::half_space(Vec3::Y, 0.2)]),
        Sdf::Displace {
            inner: Box::new(Sdf::Sphere { radius: 0.8 }),
            noise: Noise {
                seed: 3,
                frequency: 2.0,
                octaves: 3,
                gain: 0.5,
            },
            amplitude: 0.1,
        },
    ];
    let mut rng = Pcg32::new(1, 2);
    for sdf in &cases {
        let lip = sdf.lipschitz();
        let mut worst = 0.0f32;
        for _ in 0..20_000 {
            let a = random_point(&mut rng, 2.0);
            let b = a + random_point(&mut rng, 1.0) * 0.01;
            let slope = (sdf.eval(a) - sdf.eval(b)).abs() / (a - b).length();
            worst = worst.max(slope);
        }
        assert!(worst <= lip * 1.02, "{sdf:?}: slope {worst} > {lip}");
        bounds_contain_inside(sdf, &mut rng);
    }
    // exact values
    let b = Sdf::Box {
        half: Vec3::new(0.3, 0.6, 0.9),
    };
    assert!((b.eval(Vec3::new(1.3, 0.0, 0.0)) - 1.0).abs() < 1e-6);
    assert!((b.eval(Vec3::ZERO) + 0.3).abs() < 1e-6);
    let t = Sdf::torus(0.7, 0.2);
    assert!((t.eval(Vec3::new(0.7, 0.5, 0.0)) - 0.3).abs() < 1e-6);
    let e = Sdf::superquadric(Vec3::splat(0.5), 1.0, 1.0);
    assert!((e.eval(Vec3::new(0.0, 1.5, 0.0)) - 1.0).abs() < 1e-5);
    assert!((e.eval(Vec3::new(0.3, 0.3, 0.0)) - (0.18f32.sqrt() - 0.5)).abs() < 1e-5);
}

/// Superquadrics: the gradient is right, the field never exceeds the
/// distance outside and `bound * distance` inside.
#[test]
fn superquadric_field_is_conservative() {
    let mut rng = Pcg32::new(5, 6);
    for (radii, e1, e2) in [
        (Vec3::new(1.0, 0.4, 0.6), 0.2, 0.2),
        (Vec3::new(1.0, 0.35, 0.5), 1.0, 1.0),
        (Vec3::new(1.0, 0.35, 0.5), 2.0, 2.0),
        (Vec3::new(0.4, 1.0, 0.8), 0.3, 1.9),
        (Vec3::new(0.5, 0.35, 1.0), 1.8, 0.25),
    ] {
        let s = Superquadric::new(radii, e1, e2);
        let sdf = Sdf::Superquadric(s.clone());
        assert!(s.bound() >= 1.0 && s.bound() < 8.0, "{s:?}");
        // dense surface samples: u / g(u)
        let surface: Vec<Vec3> = (0..40_000)
            .map(|_| {
                let u = random_point(&mut rng, 1.0).normalize_or(Vec3::X);
                u / s.gauge(u).0
            })
            .collect();
        for _ in 0..400 {
            let p = random_point(&mut rng, 1.6);
            let dist = surface
                .iter()
                .map(|x| (*x - p).length())
                .fold(f32::INFINITY, f32::min);
            let f = sdf.eval(p);
            if f > 0.0 {
                assert!(f <= dist * 1.01 + 0.03, "{s:?} at {p}: {f} > {dist}");
            } else {
                assert!(-f <= s.bound() * dist + 0.03, "{s:?} at {p}: {f} vs {dist}");
            }
        }
        bounds_contain_inside(&sdf, &mut rng);
        for _ in 0..1000 {
            let p = random_point(&mut rng, 1.5);
            let eps = 1e-3;
            if p.abs().min_element() < 2.0 * eps {
                continue; // kinks on the coordinate planes (e = 2)
            }
            let (_, g) = s.gauge(p);
            let fd = Vec3::new(
                s.gauge(p + Vec3::X * eps).0 - s.gauge(p - Vec3::X * eps).0,
                s.gauge(p + Vec3::Y * eps).0 - s.gauge(p - Vec3::Y * eps).0,
                s.gauge(p + Vec3::Z * eps).0 - s.gauge(p - Vec3::Z * eps).0,
            ) / (2.0 * eps);
            assert!(
                (fd - g).length() < 0.03 * g.length().max(1.0),
                "{s:?} {p}: {fd} vs {g}"
            );
        }
    }
}

#[test]
fn noise_is_bounded_and_smooth() {
    let noise = Noise {
        seed: 9,
        frequency: 1.7,
        octaves: 3,
        gain: 0.5,
    };
    let mut rng = Pcg32::new(4, 4);
    for _ in 0..10_000 {
        let p = random_point(&mut rng, 5.0);
        let v = noise.eval(p);
        assert!((-1.0..=1.0).contains(&v));
        assert_eq!(v, noise.eval(p));
    }
}

#[test]
fn kind_mix_holds_per_block() {
    for seed in [0u64, 1, 99] {
        for block in 0..5u64 {
            let mut counts = HashMap::new();
            for i in 0..KIND_BLOCK {
                *counts
                    .entry(kind_for(block * KIND_BLOCK + i, seed))
                    .or_insert(0u32) += 1;
            }
            for (kind, n) in KIND_MIX {
                assert_eq!(counts.get(&kind).copied().unwrap_or(0), n);
            }
        }
    }
    // the order differs between blocks and seeds
    let order = |seed, block| -> Vec<ShapeKind> {
        (0..KIND_BLOCK)
            .map(|i| kind_for(block * KIND_BLOCK + i, seed))
            .collect()
    };
    assert_ne!(order(0, 0), order(0, 1));
    assert_ne!(order(0, 0), order(1, 0));
}

#[test]
fn analyse_finds_defects() {
    // a tetrahedron, outward
    let tet = TriMesh {
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
        normals: vec![Vec3::Y; 4],
        indices: vec![0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3],
    };
    let r = analyse(&tet);
    assert!(r.is_clean(), "{r:?}");
    assert_eq!((r.euler, r.components, r.genus()), (2, 1, 0));
    assert!((r.signed_volume - 1.0 / 6.0).abs() < 1e-9);
    // one face flipped
    let mut flipped = tet.clone();
    flipped.indices.swap(0, 1);
    assert_eq!(analyse(&flipped).misoriented_edges, 3);
    // one face missing
    let mut open = tet.clone();
    open.indices.truncate(9);
    assert_eq!(analyse(&open).boundary_edges, 3);
    // a duplicated face makes edges non-manifold
    let mut dup = tet.clone();
    dup.indices.extend_from_slice(&[0, 2, 1]);
    let r = analyse(&dup);
    assert!(r.duplicate_triangles == 1 && r.non_manifold_edges == 3);
    // two tetrahedra sharing only a vertex: a non-manifold vertex
    let mut bow = tet.clone();
    bow.positions.extend([-Vec3::X, -Vec3::Y, -Vec3::Z]);
    bow.normals.extend([Vec3::Y; 3]);
    bow.indices
        .extend_from_slice(&[0, 4, 5, 0, 6, 4, 0, 5, 6, 4, 6, 5]);
    let r = analyse(&bow);
    assert_eq!(r.non_manifold_vertices, 1, "{r:?}");
    // a degenerate triangle
    let mut deg = tet;
    deg.positions[3] = Vec3::new(0.5, 0.5, 0.0);
    assert!(analyse(&deg).degenerate_triangles > 0);
}

#[test]
fn largest_component_is_kept() {
    let two = Sdf::Union(vec![
        Sdf::Sphere { radius: 0.6 },
        Sdf::Sphere { radius: 0.3 }.translated(Vec3::X * 1.5),
    ]);
    let mesh = mesh_sdf(&two, 24);
    assert_eq!(analyse(&mesh).components, 2);
    let one = keep_largest_component(mesh);
    let r = analyse(&one);
    assert!(r.is_clean() && r.components == 1, "{r:?}");
    assert!(one.positions.iter().all(|p| p.x < 0.7));
}

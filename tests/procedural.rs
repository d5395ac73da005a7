//! Integration tests of the procedural shape generator (src/bake/procedural/):
//! the mesher on analytic shapes (closedness, orientation, Euler
//! characteristic, area and volume), and a batch of generated shapes
//! (clean 2-manifolds, normalised, within the triangle bounds, deterministic,
//! every kind present, expected topology per kind).
//!
//! The mesh checks here are written independently of `procedural::analyse`.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::f64::consts::PI;

use deeplight::bake::procedural::{
    self, generate, generate_with, kind_for, mesh_sdf, Options, Sdf, ShapeKind,
};
use deeplight::scene::TriMesh;
use glam::{Quat, Vec3};

/// Facts about a mesh that passed [`check`].
#[derive(Debug)]
struct Facts {
    euler: i64,
    components: usize,
    volume: f64,
    area: f64,
    min_angle_sin: f64,
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Closed (every edge in exactly two triangles), consistently oriented
/// (each directed edge once, its reverse once), vertex-manifold (one fan per
/// vertex), no degenerate or duplicate triangles, every vertex used, finite
/// positions, unit normals, positive volume.
fn check(mesh: &TriMesh) -> Result<Facts, String> {
    let nv = mesh.positions.len();
    if mesh.indices.is_empty() || mesh.indices.len() % 3 != 0 {
        return Err(format!("{} indices", mesh.indices.len()));
    }
    if mesh.normals.len() != nv {
        return Err(format!("{} normals for {nv} positions", mesh.normals.len()));
    }
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        if !p.is_finite() || !n.is_finite() {
            return Err(format!("non-finite vertex {p} / {n}"));
        }
        if (n.length() - 1.0).abs() > 1e-4 {
            return Err(format!("normal {n} is not unit"));
        }
    }
    let tris: Vec<[usize; 3]> = mesh
        .indices
        .chunks_exact(3)
        .map(|t| [t[0] as usize, t[1] as usize, t[2] as usize])
        .collect();
    let mut directed: HashMap<(usize, usize), u32> = HashMap::new();
    let mut seen: HashSet<[usize; 3]> = HashSet::new();
    let mut used = vec![false; nv];
    let (mut volume, mut area) = (0.0f64, 0.0f64);
    let mut min_angle_sin = f64::INFINITY;
    for &[a, b, c] in &tris {
        if a >= nv || b >= nv || c >= nv {
            return Err(format!("index out of range in {a} {b} {c}"));
        }
        if a == b || b == c || a == c {
            return Err(format!("repeated index in {a} {b} {c}"));
        }
        let mut key = [a, b, c];
        key.sort_unstable();
        if !seen.insert(key) {
            return Err(format!("duplicate triangle {a} {b} {c}"));
        }
        let [pa, pb, pc] = [a, b, c].map(|i| mesh.positions[i].as_dvec3());
        let cross = (pb - pa).cross(pc - pa);
        let twice_area = cross.length();
        // sine of the smallest angle: 2A / (product of the two longest sides)
        let mut l = [(pb - pa).length(), (pc - pb).length(), (pa - pc).length()];
        l.sort_by(f64::total_cmp);
        let s = twice_area / (l[1] * l[2]);
        if s.is_nan() || s <= 1e-6 {
            return Err(format!("degenerate triangle {a} {b} {c} (sin {s})"));
        }
        min_angle_sin = min_angle_sin.min(s);
        area += 0.5 * twice_area;
        volume += pa.dot(pb.cross(pc)) / 6.0;
        for (x, y) in [(a, b), (b, c), (c, a)] {
            *directed.entry((x, y)).or_insert(0) += 1;
        }
        used[a] = true;
        used[b] = true;
        used[c] = true;
    }
    for (&(x, y), &n) in &directed {
        if n != 1 {
            return Err(format!("directed edge {x}->{y} used {n} times"));
        }
        if directed.get(&(y, x)) != Some(&1) {
            return Err(format!("edge {x}-{y} is open or inconsistently oriented"));
        }
    }
    if let Some(v) = used.iter().position(|u| !u) {
        return Err(format!("vertex {v} is unused"));
    }
    // one fan per vertex: the opposite edges b->c of its triangles form one cycle
    let mut fans: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nv];
    for &[a, b, c] in &tris {
        fans[a].push((b, c));
        fans[b].push((c, a));
        fans[c].push((a, b));
    }
    for (v, fan) in fans.iter().enumerate() {
        let next: HashMap<usize, usize> = fan.iter().copied().collect();
        let mut steps = 1;
        let mut c = fan[0].1;
        while c != fan[0].0 && steps <= fan.len() {
            c = match next.get(&c) {
                Some(&n) => n,
                None => return Err(format!("vertex {v}: its fan is open")),
            };
            steps += 1;
        }
        if next.len() != fan.len() || steps != fan.len() {
            return Err(format!(
                "vertex {v} is not manifold ({} triangles, fan of {steps})",
                fan.len()
            ));
        }
    }
    if volume.is_nan() || volume <= 0.0 {
        return Err(format!("signed volume {volume} is not positive"));
    }
    let mut parent: Vec<usize> = (0..nv).collect();
    for &[a, b, c] in &tris {
        for (x, y) in [(a, b), (a, c)] {
            let (rx, ry) = (find(&mut parent, x), find(&mut parent, y));
            parent[rx.max(ry)] = rx.min(ry);
        }
    }
    let components = (0..nv).filter(|&v| find(&mut parent, v) == v).count();
    let edges = directed.len() / 2;
    Ok(Facts {
        euler: nv as i64 - edges as i64 + tris.len() as i64,
        components,
        volume,
        area,
        min_angle_sin,
    })
}

fn assert_close(what: &str, got: f64, want: f64, rel: f64) {
    assert!(
        ((got - want) / want).abs() <= rel,
        "{what}: {got} vs {want} (more than {:.1}% off)",
        rel * 100.0
    );
}

#[test]
fn sphere_is_closed_outward_and_accurate() {
    let r = 0.8;
    let mesh = mesh_sdf(&Sdf::Sphere { radius: r }, 40);
    let f = check(&mesh).unwrap();
    assert_eq!((f.euler, f.components), (2, 1), "{f:?}");
    let r = r as f64;
    assert_close("sphere volume", f.volume, 4.0 / 3.0 * PI * r.powi(3), 0.01);
    assert_close("sphere area", f.area, 4.0 * PI * r * r, 0.02);
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        assert!(
            (p.length() as f64 - r).abs() < 0.01 * r,
            "vertex {p} off the sphere"
        );
        // outward normals: away from the centre (exactly radial from the SDF gradient)
        assert!(n.dot(p.normalize()) > 0.999, "normal {n} at {p}");
    }
    // counter-clockwise seen from outside: face normals point away from the centre
    for t in mesh.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|i| mesh.positions[t[i] as usize]);
        assert!((b - a).cross(c - a).dot(a + b + c) > 0.0);
    }
    // off-centre and coarse: still a closed sphere
    let moved = Sdf::Sphere { radius: 0.3 }.translated(Vec3::new(0.37, -1.1, 0.05));
    let f = check(&mesh_sdf(&moved, 9)).unwrap();
    assert_eq!(f.euler, 2);
}

#[test]
fn torus_has_euler_characteristic_zero() {
    let (big, small) = (1.0f64, 0.35f64);
    let torus = Sdf::torus(big as f32, small as f32);
    let mesh = mesh_sdf(&torus, 48);
    let f = check(&mesh).unwrap();
    assert_eq!((f.euler, f.components), (0, 1), "{f:?}");
    assert_close(
        "torus volume",
        f.volume,
        2.0 * PI * PI * big * small * small,
        0.02,
    );
    assert_close("torus area", f.area, 4.0 * PI * PI * big * small, 0.02);
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        // away from the nearest point of the centre circle
        let ring = Vec3::new(p.x, 0.0, p.z).normalize() * big as f32;
        assert!(n.dot((*p - ring).normalize()) > 0.99, "normal {n} at {p}");
    }
    // tilted and squashed: still genus 1
    let tilted = Sdf::torus(0.6, 0.2).transformed(
        Quat::from_rotation_x(0.6) * Quat::from_rotation_z(0.3),
        Vec3::new(0.1, 0.2, 0.3),
        Vec3::new(1.0, 0.8, 1.3),
    );
    let f = check(&mesh_sdf(&tilted, 32)).unwrap();
    assert_eq!(f.euler, 0);
}

#[test]
fn csg_and_shells_have_the_expected_topology() {
    // a box with a hole drilled through: genus 1; sharp edges keep the volume close
    let body = Sdf::Box {
        half: Vec3::new(0.5, 0.3, 0.4),
    };
    let drilled = body.clone().minus(vec![Sdf::Cylinder {
        half_height: 2.0,
        radius: 0.15,
        rounding: 0.0,
    }]);
    let f = check(&mesh_sdf(&drilled, 40)).unwrap();
    assert_eq!(f.euler, 0, "{f:?}");
    let want = 0.48 - PI * 0.15 * 0.15 * 0.6;
    assert_close("drilled box volume", f.volume, want, 0.03);
    // a thin hemispherical bowl: one surface of genus 0; volume of the wall
    let (r, w) = (1.0f64, 0.04f64);
    let bowl = Sdf::Sphere { radius: r as f32 }
        .shell(w as f32)
        .minus(vec![Sdf::half_space(-Vec3::Y, 0.0)]);
    let f = check(&mesh_sdf(&bowl, 64)).unwrap();
    assert_eq!((f.euler, f.components), (2, 1), "{f:?}");
    let wall = 2.0 / 3.0 * PI * ((r + w).powi(3) - (r - w).powi(3));
    assert_close("bowl wall volume", f.volume, wall, 0.05);
    // the same shell without an opening is two nested surfaces (outer and cavity)
    let hollow = Sdf::Sphere { radius: 0.8 }.shell(0.1);
    let f = check(&mesh_sdf(&hollow, 32)).unwrap();
    assert_eq!((f.euler, f.components), (4, 2), "{f:?}");
}

fn test_options() -> Options {
    Options {
        resolution: 24,
        min_triangles: 1_000,
        max_triangles: 12_000,
    }
}

const SEED: u64 = 2024;

#[test]
fn fifty_generated_shapes_are_clean() {
    let options = test_options();
    let mut kinds: BTreeMap<ShapeKind, usize> = BTreeMap::new();
    let mut names = HashSet::new();
    for index in 0..50 {
        let shape = generate_with(index, SEED, &options);
        let mesh = &shape.mesh;
        let f = check(mesh).unwrap_or_else(|e| panic!("{}: {e}", shape.name));
        let tris = mesh.triangle_count();
        assert!(
            (options.min_triangles..=options.max_triangles).contains(&tris),
            "{}: {tris} triangles",
            shape.name
        );
        assert_eq!(f.components, 1, "{}", shape.name);
        assert!(f.min_angle_sin > 1e-4, "{}: {f:?}", shape.name);
        // normalised: largest side 1, centred on x = z = 0, standing on y = 0
        let (lo, hi) = mesh.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        assert!(
            ((hi - lo).max_element() - 1.0).abs() < 1e-4,
            "{}",
            shape.name
        );
        assert!(lo.y.abs() < 1e-5, "{}", shape.name);
        assert!((lo.x + hi.x).abs() < 1e-4 && (lo.z + hi.z).abs() < 1e-4);
        // vertex normals agree with the surface (not flipped)
        let area_normals =
            deeplight::scene::animation::vertex_normals(&mesh.positions, &mesh.indices);
        for (n, a) in mesh.normals.iter().zip(&area_normals) {
            assert!(n.dot(*a) > 0.45, "{}: normal {n} vs {a}", shape.name);
        }
        // topology per kind
        let genus = 1 - f.euler / 2;
        match shape.kind {
            ShapeKind::Superquadric | ShapeKind::Shell => {
                assert_eq!(genus, 0, "{}: {f:?}", shape.name)
            }
            ShapeKind::Torus | ShapeKind::Handles => {
                assert!(genus >= 1, "{}: {f:?}", shape.name)
            }
            _ => {}
        }
        assert_eq!(shape.kind, kind_for(index, SEED));
        let prefix = format!("proc-{index:06}-{}-", shape.kind.slug());
        assert!(shape.name.starts_with(&prefix), "{}", shape.name);
        assert!(names.insert(shape.name.clone()));
        *kinds.entry(shape.kind).or_insert(0) += 1;
    }
    for kind in ShapeKind::ALL {
        assert!(
            kinds.get(&kind).copied().unwrap_or(0) > 0,
            "no {kind} in {kinds:?}"
        );
    }
}

#[test]
fn generation_is_deterministic() {
    let options = test_options();
    for index in [3u64, 17, 41] {
        let a = generate_with(index, SEED, &options);
        let b = generate_with(index, SEED, &options);
        assert_eq!(a, b, "index {index}");
        let other_seed = generate_with(index, SEED + 1, &options);
        assert_ne!(a.mesh, other_seed.mesh, "index {index}");
        let other_index = generate_with(index + 1, SEED, &options);
        assert_ne!(a.mesh, other_index.mesh, "index {index}");
    }
}

#[test]
fn default_options_meet_the_triangle_budget() {
    // one of each of the kinds with the most surface (thin shells, handles)
    let defaults = Options::default();
    let mut done = HashSet::new();
    for index in 0..40 {
        let kind = kind_for(index, SEED);
        if !matches!(kind, ShapeKind::Shell | ShapeKind::Handles) || !done.insert(kind) {
            continue;
        }
        let shape = generate(index, SEED);
        let f = check(&shape.mesh).unwrap_or_else(|e| panic!("{}: {e}", shape.name));
        let tris = shape.mesh.triangle_count();
        assert!(
            (defaults.min_triangles..=defaults.max_triangles).contains(&tris),
            "{}: {tris} triangles",
            shape.name
        );
        let genus = 1 - f.euler / 2;
        if kind == ShapeKind::Shell {
            assert_eq!(genus, 0, "{}: {f:?}", shape.name);
        } else {
            assert!(genus >= 1, "{}: {f:?}", shape.name);
        }
    }
    assert_eq!(done.len(), 2);
}

#[test]
fn examples_write_as_obj() {
    let dir = std::env::temp_dir().join(format!("deeplight-procedural-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let options = Options {
        resolution: 16,
        min_triangles: 0,
        max_triangles: 100_000,
    };
    let paths = procedural::write_examples(&dir, 2, SEED, &options).unwrap();
    assert_eq!(paths.len(), 2);
    for (index, path) in paths.iter().enumerate() {
        let shape = generate_with(index as u64, SEED, &options);
        let obj = deeplight::scene::obj::load_obj(path).unwrap();
        // the loader renumbers vertices by first use: compare triangle corners
        assert_eq!(obj.positions.len(), shape.mesh.positions.len());
        assert_eq!(obj.indices.len(), shape.mesh.indices.len());
        let err = obj
            .indices
            .iter()
            .zip(&shape.mesh.indices)
            .map(|(&a, &b)| {
                let pa = obj.positions[a as usize].as_dvec3();
                let pb = shape.mesh.positions[b as usize].as_dvec3();
                (pa - pb).length()
            })
            .fold(0.0, f64::max);
        assert!(err < 1e-6, "{}: corners differ by {err}", path.display());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `cargo test --test procedural -- --ignored --nocapture` prints a table of
/// shapes at the default options (triangles, genus, time).
#[test]
#[ignore]
fn report_default_shapes() {
    let count: u64 = std::env::var("PROC_COUNT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let seed = std::env::var("PROC_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(SEED);
    let mut total = 0.0;
    let mut tri_range = (usize::MAX, 0);
    for index in 0..count {
        let t = std::time::Instant::now();
        let shape = generate(index, seed);
        let dt = t.elapsed().as_secs_f64();
        total += dt;
        let f = check(&shape.mesh).unwrap_or_else(|e| panic!("{}: {e}", shape.name));
        let tris = shape.mesh.triangle_count();
        tri_range = (tri_range.0.min(tris), tri_range.1.max(tris));
        println!(
            "{:<40} {:>6} tris  genus {:>2}  min sin {:.4}  vol {:.4}  {:.3} s",
            shape.name,
            tris,
            1 - f.euler / 2,
            f.min_angle_sin,
            f.volume,
            dt
        );
    }
    println!(
        "{count} shapes: {:.3} s each on average, {}..{} triangles",
        total / count as f64,
        tri_range.0,
        tri_range.1
    );
}

/// `PROC_PREVIEW=sheet.png cargo test --test procedural -- --ignored preview`
/// renders the first 40 shapes (default options) into a contact sheet:
/// Lambert-shaded vertex normals, back faces in red (none should show).
#[test]
#[ignore]
fn preview_sheet() {
    let Ok(out) = std::env::var("PROC_PREVIEW") else {
        return;
    };
    let seed = std::env::var("PROC_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(SEED);
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let (first, tile) = (env("PROC_FIRST", 0), env("PROC_TILE", 256) as u32);
    let (cols, rows) = (env("PROC_COLS", 8) as u32, env("PROC_ROWS", 5) as u32);
    let mut img = image::RgbImage::from_pixel(cols * tile, rows * tile, image::Rgb([40, 40, 48]));
    let view = Vec3::new(1.0, 0.9, 1.4).normalize();
    let right = Vec3::Y.cross(view).normalize();
    let up = view.cross(right);
    let light = Vec3::new(0.4, 1.0, 0.6).normalize();
    for slot in 0..cols * rows {
        let shape = generate(first + slot as u64, seed);
        let m = &shape.mesh;
        let (ox, oy) = ((slot % cols) * tile, (slot / cols) * tile);
        let centre = Vec3::new(0.0, 0.5, 0.0);
        let project = |p: Vec3| {
            let d = p - centre;
            let s = tile as f32 / 1.6;
            (
                tile as f32 * 0.5 + d.dot(right) * s,
                tile as f32 * 0.5 - d.dot(up) * s,
                d.dot(view),
            )
        };
        let mut depth = vec![f32::NEG_INFINITY; (tile * tile) as usize];
        for t in m.indices.chunks_exact(3) {
            let idx = [t[0] as usize, t[1] as usize, t[2] as usize];
            let s = idx.map(|i| project(m.positions[i]));
            let area =
                (s[1].0 - s[0].0) * (s[2].1 - s[0].1) - (s[2].0 - s[0].0) * (s[1].1 - s[0].1);
            if area.abs() < 1e-12 {
                continue;
            }
            let back = area > 0.0; // screen y points down: counter-clockwise appears clockwise

            // The pixels the triangle's bounding box covers along one axis,
            // clamped to the tile.
            let span = |axis: fn(&(f32, f32, f32)) -> f32| {
                let lo = s.iter().map(axis).fold(f32::INFINITY, f32::min);
                let hi = s.iter().map(axis).fold(f32::NEG_INFINITY, f32::max);
                (
                    lo.floor().max(0.0) as u32,
                    hi.ceil().min(tile as f32 - 1.0) as u32,
                )
            };
            let (x0, x1) = span(|v| v.0);
            let (y0, y1) = span(|v| v.1);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                    let w0 = ((s[1].0 - px) * (s[2].1 - py) - (s[2].0 - px) * (s[1].1 - py)) / area;
                    let w1 = ((s[2].0 - px) * (s[0].1 - py) - (s[0].0 - px) * (s[2].1 - py)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = w0 * s[0].2 + w1 * s[1].2 + w2 * s[2].2;
                    let di = (y * tile + x) as usize;
                    if z <= depth[di] {
                        continue;
                    }
                    depth[di] = z;
                    let n =
                        (m.normals[idx[0]] * w0 + m.normals[idx[1]] * w1 + m.normals[idx[2]] * w2)
                            .normalize_or_zero();
                    let c = if back {
                        [220, 30, 30]
                    } else {
                        let l = 0.15 + 0.85 * n.dot(light).max(0.0);
                        let v = (l * 235.0) as u8;
                        [v, v, (l * 200.0) as u8 + 20]
                    };
                    img.put_pixel(ox + x, oy + y, image::Rgb(c));
                }
            }
        }
    }
    img.save(&out).unwrap();
}

//! Each GPU data layout is defined once in Rust and mirrored by one GLSL
//! include; this test parses the GLSL and checks that member names, order,
//! std140 offsets and sizes, and the shared constants agree.

use deeplight::render::uniforms::{
    frame_uniforms_layout, FrameUniforms, ID_GROUND, ID_NONE, ID_OBJECT, MAX_LIGHTS,
    MAX_SHADOW_LAYERS,
};
use deeplight::render::ViewMode;
use std::collections::HashMap;

fn glsl(name: &str) -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders-glsl/common/").to_string() + name;
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn defines(src: &str) -> HashMap<String, String> {
    src.lines()
        .filter_map(|l| l.trim().strip_prefix("#define "))
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            Some((
                it.next()?.to_string(),
                it.next()?.trim_end_matches('u').to_string(),
            ))
        })
        .collect()
}

/// (name, std140 offset, size) of the members of `struct name { ... };`.
/// Member types: vec4, uvec4, ivec4, mat4 (16-aligned) and 4-byte scalars
/// (uint, int, float), and arrays of the vector types, for which std140,
/// std430 and repr(C) coincide.
fn members(
    src: &str,
    name: &str,
    defines: &HashMap<String, String>,
) -> Vec<(String, usize, usize)> {
    let start = src
        .find(&format!("struct {name} {{"))
        .unwrap_or_else(|| panic!("struct {name} not found"));
    let body = &src[start..];
    let body = &body[body.find('{').unwrap() + 1..body.find("};").unwrap()];
    let mut offset: usize = 0;
    let mut out = Vec::new();
    for line in body.lines() {
        let code = line.split("//").next().unwrap().trim();
        if code.is_empty() {
            continue;
        }
        let decl = code.trim_end_matches(';');
        let (ty, rest) = decl.split_once(' ').expect("type and name");
        let (size, align) = match ty {
            "vec4" | "uvec4" | "ivec4" => (16, 16),
            "mat4" => (64, 16),
            "uint" | "int" | "float" => (4, 4),
            other => {
                panic!("member type {other} in {name}: use vec4/uvec4/ivec4/mat4 or 4-byte scalars")
            }
        };
        offset = offset.div_ceil(align) * align;
        let (member, count) = match rest.trim().split_once('[') {
            Some((m, c)) => {
                let c = c.trim_end_matches(']');
                let n: usize = defines
                    .get(c)
                    .map(|v| v.parse().unwrap())
                    .unwrap_or_else(|| c.parse().unwrap());
                (m.trim().to_string(), n)
            }
            None => (rest.trim().to_string(), 1),
        };
        out.push((member, offset, size * count));
        offset += size * count;
    }
    out
}

#[test]
fn frame_uniforms_agree_with_frame_glsl() {
    let src = glsl("frame.glsl");
    let defs = defines(&src);
    let glsl_members = members(&src, "FrameUniforms", &defs);
    let rust_members: Vec<(String, usize, usize)> = frame_uniforms_layout()
        .into_iter()
        .map(|(n, o, s)| (n.to_string(), o, s))
        .collect();
    assert_eq!(glsl_members, rust_members);
    let glsl_size: usize = glsl_members.iter().map(|m| m.2).sum();
    assert_eq!(glsl_size, std::mem::size_of::<FrameUniforms>());
}

#[test]
fn point_layouts_agree_with_points_glsl() {
    use deeplight::render::{point_layouts, point_levels};
    let src = glsl("points.glsl");
    let defs = defines(&src);
    let all = point_layouts::point_layouts()
        .into_iter()
        .chain(point_levels::level_layouts());
    for (name, rust) in all {
        let glsl: Vec<(String, usize, usize)> = members(&src, name, &defs);
        let rust: Vec<(String, usize, usize)> = rust
            .into_iter()
            .map(|(n, o, s)| (n.to_string(), o, s))
            .collect();
        assert_eq!(glsl, rust, "struct {name}");
    }
    for (name, rust) in [
        ("PART_OBJECT", point_layouts::PART_OBJECT as usize),
        ("PART_GROUND", point_layouts::PART_GROUND as usize),
        ("POINT_SETS", point_levels::POINT_SETS),
        ("POINT_GROUP", point_levels::POINT_GROUP as usize),
    ] {
        assert_eq!(defs[name].parse::<usize>().unwrap(), rust, "{name}");
    }
}

#[test]
fn shared_constants_agree() {
    let defs = defines(&glsl("frame.glsl"));
    let get = |k: &str| -> u32 { defs[k].parse().unwrap() };
    assert_eq!(get("MAX_LIGHTS") as usize, MAX_LIGHTS);
    assert_eq!(get("MAX_SHADOW_LAYERS") as usize, MAX_SHADOW_LAYERS);
    assert_eq!(get("ID_NONE"), ID_NONE);
    assert_eq!(get("ID_OBJECT"), ID_OBJECT);
    assert_eq!(get("ID_GROUND"), ID_GROUND);
    assert_eq!(get("VIEW_LIT"), ViewMode::Lit as u32);
    assert_eq!(get("VIEW_ALBEDO"), ViewMode::Albedo as u32);
    assert_eq!(get("VIEW_NORMAL"), ViewMode::Normal as u32);
    assert_eq!(
        get("VIEW_DIRECT_IRRADIANCE"),
        ViewMode::DirectIrradiance as u32
    );
    assert_eq!(get("VIEW_SHADOW"), ViewMode::Shadow as u32);
    assert_eq!(get("VIEW_EFFECT"), ViewMode::Effect as u32);
    assert_eq!(get("VIEW_ERROR"), ViewMode::Error as u32);
    use deeplight::render::uniforms::{EFFECT_AO, EFFECT_GI, EFFECT_OFF, EFFECT_SSS};
    assert_eq!(get("EFFECT_OFF"), EFFECT_OFF);
    assert_eq!(get("EFFECT_AO"), EFFECT_AO);
    assert_eq!(get("EFFECT_GI"), EFFECT_GI);
    assert_eq!(get("EFFECT_SSS"), EFFECT_SSS);
}

/// (member, byte offset, byte size), in order.
type Members = Vec<(String, usize, usize)>;

/// A shader's source with its `#include "x.glsl"` lines (from common/)
/// replaced by the included text, as glslang sees it.
fn shader_source(file: &str) -> String {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders-glsl/");
    let src = std::fs::read_to_string(format!("{dir}{file}")).unwrap();
    src.lines()
        .map(|l| match l.trim().strip_prefix("#include \"") {
            Some(inc) => glsl(inc.trim_end_matches('"')),
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// (name, std430 offset, size) of the members of the shader's
/// `layout(push_constant)` block, and its size; None without one. Member
/// types: 4-byte scalars, 2- and 4-vectors, mat4, GridParams (points.glsl:
/// four 4-byte scalars) and arrays of those.
fn push_constant_members(src: &str) -> Option<(Members, usize)> {
    // Comments may hold braces.
    let src: String = src
        .lines()
        .map(|l| l.split("//").next().unwrap())
        .collect::<Vec<_>>()
        .join("\n");
    let start = src.find("layout(push_constant)")?;
    let body = &src[start..];
    let body = &body[body.find('{').unwrap() + 1..body.find('}').unwrap()];
    let defs = defines(&src);
    let mut offset: usize = 0;
    let mut out = Vec::new();
    for decl in body.split(';').map(str::trim).filter(|d| !d.is_empty()) {
        let (ty, rest) = decl.split_once(' ').expect("type and name");
        let (size, align) = match ty {
            "uint" | "int" | "float" => (4, 4),
            "uvec2" | "ivec2" | "vec2" => (8, 8),
            "uvec4" | "ivec4" | "vec4" => (16, 16),
            "mat4" => (64, 16),
            "GridParams" => (16, 4),
            other => panic!("push-constant member type {other}: add it to this parser"),
        };
        let (member, count) = match rest.trim().split_once('[') {
            Some((m, c)) => {
                let c = c.trim_end_matches(']');
                let n = defs.get(c).map_or(c, String::as_str).parse().unwrap();
                (m.trim().to_string(), n)
            }
            None => (rest.trim().to_string(), 1),
        };
        offset = offset.div_ceil(align) * align;
        out.push((member, offset, size * count));
        offset += size * count;
    }
    Some((out, offset))
}

fn is_padding(name: &str) -> bool {
    name.trim_start_matches('_').starts_with("pad")
}

/// Every push-constant block of every shader is filled by exactly one Rust
/// struct the renderer lists, with the same members at the same offsets
/// (padding aside) and at least the block's size, within the 128 bytes
/// every device allows.
#[test]
fn every_push_constant_block_agrees_with_its_rust_struct() {
    let blocks = deeplight::render::push_constant_blocks();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders-glsl/");
    let mut shaders: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".comp") || n.ends_with(".vert") || n.ends_with(".frag"))
        .collect();
    shaders.sort();
    let mut checked = 0;
    for shader in &shaders {
        let owners: Vec<_> = blocks
            .iter()
            .filter(|b| b.shaders.contains(&shader.as_str()))
            .collect();
        let Some((glsl_members, glsl_size)) = push_constant_members(&shader_source(shader)) else {
            assert!(
                owners.is_empty(),
                "{shader} has no push constants, but {} is listed for it",
                owners[0].rust
            );
            continue;
        };
        assert_eq!(owners.len(), 1, "{shader}: its push-constant block needs exactly one Rust struct in render::push_constant_blocks()");
        let block = owners[0];
        let named = |m: Vec<(String, usize, usize)>| -> Vec<(String, usize, usize)> {
            m.into_iter().filter(|(n, _, _)| !is_padding(n)).collect()
        };
        let rust: Vec<(String, usize, usize)> = block
            .members
            .iter()
            .map(|&(n, o, s)| (n.to_string(), o, s))
            .collect();
        assert_eq!(
            named(glsl_members),
            named(rust.clone()),
            "{shader} vs {}",
            block.rust
        );
        let rust_end = rust.last().map_or(0, |&(_, o, s)| o + s);
        assert_eq!(
            rust_end, block.size,
            "{}: members do not cover the struct",
            block.rust
        );
        assert!(
            glsl_size <= block.size,
            "{shader}: block of {glsl_size} bytes, {} pushes {}",
            block.rust,
            block.size
        );
        assert!(
            block.size <= 128,
            "{}: {} bytes of push constants",
            block.rust,
            block.size
        );
        checked += 1;
    }
    for b in &blocks {
        for s in b.shaders {
            assert!(shaders.iter().any(|x| x == s), "{}: no shader {s}", b.rust);
        }
    }
    assert_eq!(checked, 32, "shaders with push constants");
}

/// (constant_id, name, type) of every `layout(constant_id = N) const T
/// NAME = ...;` of a shader, in order.
fn spec_constants(src: &str) -> Vec<(usize, String, String)> {
    src.lines()
        .filter_map(|l| l.trim().strip_prefix("layout(constant_id = "))
        .map(|l| {
            let (id, rest) = l.split_once(')').unwrap();
            let decl = rest.trim().strip_prefix("const ").unwrap();
            let (ty, rest) = decl.split_once(' ').unwrap();
            let name = rest.split('=').next().unwrap().trim();
            (id.trim().parse().unwrap(), name.to_string(), ty.to_string())
        })
        .collect()
}

/// Every shader's specialisation constants are set by one Rust struct
/// whose field i is `constant_id = i`: the same name (lower case), 4 bytes
/// each, no gaps, none missing.
#[test]
fn every_specialisation_constant_agrees_with_its_rust_struct() {
    let blocks = deeplight::render::spec_constant_blocks();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders-glsl/");
    let mut checked = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let shader = entry.unwrap().file_name().into_string().unwrap();
        if !(shader.ends_with(".comp") || shader.ends_with(".vert") || shader.ends_with(".frag")) {
            continue;
        }
        let glsl = spec_constants(&shader_source(&shader));
        let owners: Vec<_> = blocks.iter().filter(|b| b.shader == shader).collect();
        if glsl.is_empty() {
            assert!(
                owners.is_empty(),
                "{shader} has no specialisation constants"
            );
            continue;
        }
        assert_eq!(
            owners.len(),
            1,
            "{shader}: needs one Rust struct in render::spec_constant_blocks()"
        );
        let block = owners[0];
        let rust: Vec<(usize, String)> = block
            .members
            .iter()
            .map(|&(n, o, s)| {
                assert_eq!(
                    s, 4,
                    "{}.{n}: specialisation constants are 4-byte words",
                    block.rust
                );
                (o / 4, n.to_string())
            })
            .collect();
        let glsl_ids: Vec<(usize, String)> = glsl
            .iter()
            .map(|(i, n, _)| (*i, n.to_lowercase()))
            .collect();
        assert_eq!(glsl_ids, rust, "{shader} vs {}", block.rust);
        assert_eq!(block.size, 4 * glsl.len(), "{}: size", block.rust);
        for (id, (i, _, ty)) in glsl.iter().enumerate() {
            assert_eq!(*i, id, "{shader}: constant ids must run 0, 1, 2, ...");
            assert!(
                ["uint", "float", "bool"].contains(&ty.as_str()),
                "{shader}: type {ty}"
            );
        }
        checked += 1;
    }
    assert_eq!(checked, 9, "shaders with specialisation constants");
}

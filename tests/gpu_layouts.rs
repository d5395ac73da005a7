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
    let src = glsl("points.glsl");
    let defs = defines(&src);
    let all = deeplight::render::point_layouts::point_layouts()
        .into_iter()
        .chain(deeplight::render::point_levels::level_layouts());
    for (name, rust) in all {
        let glsl: Vec<(String, usize, usize)> = members(&src, name, &defs);
        let rust: Vec<(String, usize, usize)> = rust
            .into_iter()
            .map(|(n, o, s)| (n.to_string(), o, s))
            .collect();
        assert_eq!(glsl, rust, "struct {name}");
    }
    assert_eq!(
        defs["PART_OBJECT"].parse::<u32>().unwrap(),
        deeplight::render::point_layouts::PART_OBJECT
    );
    assert_eq!(
        defs["PART_GROUND"].parse::<u32>().unwrap(),
        deeplight::render::point_layouts::PART_GROUND
    );
    assert_eq!(
        defs["POINT_SETS"].parse::<usize>().unwrap(),
        deeplight::render::point_levels::POINT_SETS
    );
    assert_eq!(
        defs["POINT_GROUP"].parse::<u32>().unwrap(),
        deeplight::render::point_levels::POINT_GROUP
    );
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

// The point-based occlusion attribute of AO networks (src/points/occlusion.rs,
// the CPU oracle): a windowed disk form factor of the surface samples within
// the AO radius, seen from the query, and exp(-F) of its sum (net_gather.comp).
#ifndef DEEPLIGHT_OCCLUSION_GLSL
#define DEEPLIGHT_OCCLUSION_GLSL

// One sample's term (form_factor_term): offset = sample - query, d2 = |offset|²;
// 0 for the query's own sample (d2 = 0), behind the receiver, and at the radius.
float occlusion_term(vec3 offset, float d2, vec3 n, vec3 sample_normal, float radius, float area) {
    float t = 1.0 - d2 / (radius * radius);
    if (d2 <= 0.0 || t <= 0.0) return 0.0;
    float cos_cos = max(dot(offset, n), 0.0) * abs(dot(offset, sample_normal)) / d2;
    return area * cos_cos * t * t / (3.14159265358979 * d2 + area);
}

float occlusion_attribute(float form_factor) {
    return exp(-max(form_factor, 0.0));
}

// The horizon attribute (horizon_term, horizon_attribute): per azimuth bin
// the highest sin² elevation above the tangent plane, faded to 0 at the
// radius; each sample reaches the bins within HORIZON_BIN_REACH of its
// azimuth with a linear window (no bin edges: continuous).
const uint HORIZON_BINS = 8u;  // core::HORIZON_BINS
const float HORIZON_BIN_REACH = 2.0;
const vec3 FRAME_AXIS = vec3(0.26726124, 0.5345225, 0.8017837);

void tangent_frame(vec3 n, out vec3 t, out vec3 b) {
    vec3 c = cross(n, FRAME_AXIS);
    t = dot(c, c) > 1e-12 ? normalize(c) : normalize(cross(n, vec3(1.0, 0.0, 0.0)));
    b = cross(n, t);
}

void horizon_term(vec3 offset, float d2, vec3 n, vec3 t, vec3 b, float radius,
                  inout float bins[HORIZON_BINS]) {
    float fade = 1.0 - d2 / (radius * radius);
    float h = dot(offset, n);
    if (d2 <= 0.0 || fade <= 0.0 || h <= 0.0) return;
    float occluded = h * h / d2 * fade;
    float k = float(HORIZON_BINS);
    float u = atan(dot(offset, b), dot(offset, t)) * (k / 6.28318530717959);
    [[unroll]] for (uint c = 0u; c < HORIZON_BINS; ++c) {
        float dist = abs(mod(u - float(c) + 0.5 * k, k) - 0.5 * k);
        float w = max(1.0 - dist / HORIZON_BIN_REACH, 0.0);
        bins[c] = max(bins[c], w * occluded);
    }
}

float horizon_attribute(float bins[HORIZON_BINS]) {
    float sum = 0.0;
    [[unroll]] for (uint c = 0u; c < HORIZON_BINS; ++c) sum += bins[c];
    return 1.0 - sum / float(HORIZON_BINS);
}

#endif

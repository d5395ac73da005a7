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

#endif

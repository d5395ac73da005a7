// The point-based occlusion attribute of AO networks (src/points/occlusion.rs,
// the CPU oracle): per surface sample exp(-F), F the windowed disk form
// factor of the other samples within the AO radius (sample_occlusion.comp);
// at a query the normal-aware windowed mean of the samples' values within the
// splat radius (net_gather.comp).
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

// points::occlusion SPLAT_SPACINGS and SPLAT_FALLBACK.
#define OCCLUSION_SPLAT_SPACINGS 2.0
#define OCCLUSION_SPLAT_FALLBACK 1e-3

// A sample's weight in the splat at squared distance d2 (> 0) within the
// splat radius (rs2 = its square): (1 - d2 / rs2)² max(0, n . n_j)².
float occlusion_splat_weight(float d2, float rs2, vec3 n, vec3 sample_normal) {
    float t = 1.0 - d2 / rs2;
    if (d2 <= 0.0 || t <= 0.0) return 0.0;
    float c = max(dot(n, sample_normal), 0.0);
    return t * t * c * c;
}

#endif

// The sum of a float over one workgroup of WORKGROUP_SUM_SIZE threads (a
// 1D workgroup; define the size before including). Every thread of the
// workgroup must call it, in uniform control flow.
#ifndef DEEPLIGHT_WORKGROUP_SUM_GLSL
#define DEEPLIGHT_WORKGROUP_SUM_GLSL

shared float workgroup_partial[WORKGROUP_SUM_SIZE];

float workgroup_sum(float v) {
    uint t = gl_LocalInvocationID.x;
    workgroup_partial[t] = v;
    barrier();
    for (uint s = WORKGROUP_SUM_SIZE / 2u; s > 0u; s >>= 1u) {
        if (t < s) workgroup_partial[t] += workgroup_partial[t + s];
        barrier();
    }
    float total = workgroup_partial[0];
    barrier();
    return total;
}

#endif

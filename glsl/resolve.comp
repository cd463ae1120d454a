// resolve.comp — turns the progressive accumulation buffer (per pixel: sum of
// sample values in .rgb, number of samples in .w) into the mean image. Every
// pass (wos, pt, lic, lines) accumulates into this layout (docs/architecture.md
// "accumulate"), so resuming a render only needs the sum buffer.
#version 460
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer Accum { vec4 accum[]; };
layout(std430, binding = 1) writeonly buffer Resolved { vec4 resolved[]; };
layout(scalar, push_constant) uniform Push { ResolveParams params; };

void main() {
    uint i = linear_invocation(64u);
    if (i >= params.width * params.height) return;
    vec4 s = accum[i];
    // A pixel without samples is black, never NaN.
    vec3 mean = s.w > 0.0 ? s.rgb / s.w : vec3(0.0);
    mean *= params.scale;
    if ((params.flags & RESOLVE_FLAG_CLAMP) != 0u) mean = clamp(mean, 0.0, 1.0);
    resolved[i] = vec4(mean, s.w);
}

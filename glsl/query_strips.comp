// query_strips.comp — a batch of closest-hit or any-hit (shadow) rays
// against the path tracer's strips with queries.glsl's trace_strips (what
// pt.comp traces); for tests and `flowmc bench queries`.
#version 460
#define QUERY_STRIP_BINDING 0
#include "queries.glsl"

layout(local_size_x = 64) in;

// Two vec4 per ray: (origin, tmin), (direction, tmax).
layout(std430, binding = 2) readonly buffer Rays { vec4 rays[]; };
// x: t (tmax where nothing was hit), yzw: the face's unit normal, or 0
// where nothing was hit.
layout(std430, binding = 3) writeonly buffer Hits { vec4 hits[]; };
layout(scalar, push_constant) uniform Push { RayQueryParams params; };

void main() {
    uint i = linear_invocation(64u);
    if (i >= params.count) return;
    vec4 o = rays[2u * i], d = rays[2u * i + 1u];
    StripHit hit = trace_strips(o.xyz, d.xyz, o.w, d.w, params.shadow != 0u);
    hits[i] = vec4(hit.t, hit.hit ? hit.n : vec3(0.0));
}

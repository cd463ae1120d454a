// query_triangles.comp — a batch of closest-hit or any-hit (shadow) rays
// against a triangle mesh with queries.glsl; for tests and `flowmc bench queries`.
#version 460
#define QUERY_TRIANGLE_BINDING 0
#include "queries.glsl"

layout(local_size_x = 64) in;

// Two vec4 per ray: (origin, tmin), (direction, tmax).
layout(std430, binding = 2) readonly buffer Rays { vec4 rays[]; };
// x: t, y: primitive (bits), zw: barycentrics of v1, v2.
layout(std430, binding = 3) writeonly buffer Hits { vec4 hits[]; };
layout(scalar, push_constant) uniform Push { TriangleQueryParams params; };

void main() {
    uint i = linear_invocation(64u);
    if (i >= params.count) return;
    vec4 o = rays[2u * i], d = rays[2u * i + 1u];
    TriangleHit hit = trace_triangles(o.xyz, d.xyz, o.w, d.w, params.shadow != 0u);
    hits[i] = vec4(hit.t, uintBitsToFloat(hit.prim), hit.bary);
}

// query_segments.comp — answers a batch of nearest-closed-segment queries
// (p, h) with queries.glsl; used by tests (against src/reference/queries.rs)
// and `flowmc bench queries`.
#version 460
#define QUERY_SEGMENT_BINDING 0
#include "queries.glsl"

layout(local_size_x = 64) in;

// xy: position, z: walk height h.
layout(std430, binding = 2) readonly buffer Queries { vec4 queries[]; };
// x: distance, y: segment index (bits), z: 1 if left, w: line index (bits).
layout(std430, binding = 3) writeonly buffer Results { vec4 results[]; };
layout(scalar, push_constant) uniform Push { SegmentQueryParams params; };

void main() {
    uint i = linear_invocation(64u);
    if (i >= params.count) return;
    vec4 q = queries[i];
    SegmentHit hit = params.mirrored != 0u ? nearest_segment_mirrored(q.xy, q.z, params.cap, params.domain)
                                           : nearest_segment(q.xy, q.z, params.cap);
    results[i] = vec4(hit.dist, uintBitsToFloat(hit.seg), hit.left ? 1.0 : 0.0, uintBitsToFloat(hit.line));
}

// queries.glsl — geometry queries with one interface and two backends:
// FLOWMC_RQ (ray queries over acceleration structures) and FLOWMC_BVH (a
// compute-shader traversal of a CPU-built flattened BVH). Mirrored by the
// CPU references in src/reference/queries.rs.
//
// Segments (Walk-on-Spheres): the nearest *closed* boundary point from p at
// walk height h. A segment exists at height h where its linearly
// interpolated fade f > h (a sub-segment, possibly empty). With a cap R,
// "nothing closer than R" (dist == R, seg == NO_HIT) is a valid answer: the
// WoS ball of radius R is then free of boundary.
//
// Strips (path tracing): closest hit (t, the face's outward normal) and
// any-hit. rq traces the strip triangles; bvh tests each segment's six
// triangles as one prism (two vertical walls: 2D segment crossings with a
// height check; the top: two 2D point-in-triangle tests at z = height): the
// same surfaces, from a sixth of the primitives and an eighth of the bytes.
//
// Bindings (set 0), from QUERY_SEGMENT_BINDING / QUERY_STRIP_BINDING on:
//   +0 the scene header (SegmentSceneHeader / StripSceneHeader): device
//      addresses of the scene's arrays. Loads through buffer references are
//      plain gathers on lavapipe, where storage-buffer loads at divergent
//      offsets are per-lane loops with bounds checks (src/gpu/queries.rs).
//   +1 rq: the TLAS;  bvh: unused (the host binds the header again)
#ifndef FLOWMC_QUERIES_GLSL
#define FLOWMC_QUERIES_GLSL
#include "common.glsl"
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require

#ifdef FLOWMC_RQ
#extension GL_EXT_ray_query : require
#endif

const uint NO_HIT = 0xffffffffu;
const uint BVH_STACK = 64u;

// ---------------------------------------------------------------- segments
#ifdef QUERY_SEGMENT_BINDING
layout(buffer_reference, std430, buffer_reference_align = 16) readonly restrict buffer SegmentArray { Segment v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) readonly restrict buffer SegmentNodeArray { SegmentNode v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) readonly restrict buffer EntryArray { uvec4 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) readonly restrict buffer UintArray { uint v[]; };
layout(std430, binding = QUERY_SEGMENT_BINDING) readonly restrict buffer QuerySegmentScene { SegmentSceneHeader q_seg; };
#ifdef FLOWMC_RQ
layout(binding = QUERY_SEGMENT_BINDING + 1) uniform accelerationStructureEXT q_segment_tlas;
#endif

struct SegmentHit {
    float dist;
    uint seg;      // Segment::id; NO_HIT: nothing closer than the cap
    bool left;     // p is left of a -> b
    float dist2;   // dist squared, what the searches compare
    uint line;     // Segment::line: the streamline, whose grays a walk takes
};

SegmentHit no_segment_hit(float cap) {
    return SegmentHit(cap, NO_HIT, false, cap * cap, NO_HIT);
}

// Tests the segment at position j of `segs` against the best hit so far
// (ties keep the lower id). The nearest point of the closed part [t0, t1]
// is the projection of p on the whole segment's line, clamped to [t0, t1].
// Fields are read one by one (lavapipe loads what is named), the id only
// where it is needed.
void segment_test(SegmentArray segs, uint j, vec2 p, float h, inout SegmentHit best) {
    float fa = segs.v[j].fade_a, fb = segs.v[j].fade_b;
    bool ca = fa > h, cb = fb > h;
    if (!(ca || cb)) return;
    // Only used where exactly one end is closed, so fb != fa.
    float tc = clamp((h - fa) / (fb - fa), 0.0, 1.0);
    float t0 = ca ? 0.0 : tc, t1 = cb ? 1.0 : tc;
    vec2 a = vec2(segs.v[j].ax, segs.v[j].ay);
    vec2 e = vec2(segs.v[j].bx, segs.v[j].by) - a;
    float l2 = dot(e, e);
    float t = clamp(l2 > 0.0 ? dot(p - a, e) / l2 : 0.0, t0, t1);
    vec2 q = a + e * t - p;
    float d2 = dot(q, q);
    if (d2 <= best.dist2) {
        uint id = segs.v[j].id;
        if (d2 < best.dist2 || id < best.seg) {
            best.dist2 = d2;
            best.dist = sqrt(d2);
            best.seg = id;
            best.line = segs.v[j].line;
            best.left = e.x * (p.y - a.y) - e.y * (p.x - a.x) > 0.0;
        }
    }
}

#ifdef FLOWMC_RQ
// Every segment within the cap has p inside its inflated box: a vanishing
// ray at p reports exactly those as AABB candidates; none is committed.
SegmentHit nearest_segment(vec2 p, float h, float cap) {
    SegmentHit best = no_segment_hit(cap);
    SegmentArray segs = SegmentArray(q_seg.segments);
    rayQueryEXT rq;
    rayQueryInitializeEXT(rq, q_segment_tlas, gl_RayFlagsNoneEXT, 0xffu, vec3(p, 0.0), 0.0, vec3(0.0, 0.0, 1.0), 1e-6);
    while (rayQueryProceedEXT(rq)) {
        if (rayQueryGetIntersectionTypeEXT(rq, false) == gl_RayQueryCandidateIntersectionAABBEXT) {
            segment_test(segs, uint(rayQueryGetIntersectionPrimitiveIndexEXT(rq, false)), p, h, best);
        }
    }
    return best;
}
#else
// Squared distance from p to a box given in frame quanta (lo.xy, hi.xy).
float box_distance2(vec4 q, vec4 frame, vec2 p) {
    vec2 lo = frame.xy + q.xy * frame.zw, hi = frame.xy + q.zw * frame.zw;
    vec2 d = max(max(lo - p, p - hi), vec2(0.0));
    return dot(d, d);
}

vec4 unpack_box(uvec2 b) {
    return vec4(uvec4(b.x & 0xffffu, b.x >> 16, b.y & 0xffffu, b.y >> 16));
}

void segment_leaf(SegmentArray segs, uint code, vec2 p, float h, inout SegmentHit best) {
    uint first = code & 0x0fffffffu, count = (code >> 28) & 7u;
    for (uint k = 0u; k < count; ++k) segment_test(segs, first + k, p, h, best);
}

// Near-child-first traversal pruned by the best distance; cap <= 0: uncapped.
// Each node holds both children's boxes (one node load per step), leaf
// children are tested at once, and stack entries keep their squared box
// distance so pruned ones are dropped without a load.
//
// The scene's entry grid (bvh::EntryGrid) answers caps up to its radius R:
// the search starts from the subtrees of p's cell, not the root, and outside
// the grid nothing is that close. Where the host found each cell's list of
// segments within R short (bvh::cell_lists, q_seg.cell_offsets set), the
// cell's list is tested instead and no tree is walked at all. Larger caps and uncapped queries try R
// first: whatever lies within R is the answer; only where nothing does is
// the tree searched again from the root.
SegmentHit nearest_segment(vec2 p, float h, float cap) {
    float r = q_seg.entry_radius;
    bool capped = cap > 0.0;
    SegmentHit best = no_segment_hit(capped ? cap : 1.0e19);
    if (q_seg.node_count == 0u) return best;
    SegmentArray segs = SegmentArray(q_seg.segments);
    SegmentNodeArray nodes = SegmentNodeArray(q_seg.nodes);
    vec4 frame = q_seg.frame;
    uint stack[BVH_STACK + 4u];
    float stack_d2[BVH_STACK + 4u];
    // Pass 0: from the entry grid, capped at min(cap, R); pass 1: from the
    // root, where pass 0 was not enough.
    for (int pass = r > 0.0 ? 0 : 1; pass < 2; ++pass) {
        uint top = 0u;
        uint node = 0u;
        if (pass == 0) {
            bool within = capped && cap <= r;
            SegmentHit near = no_segment_hit(within ? cap : r);
            vec2 c = floor((p - q_seg.grid.xy) * q_seg.grid.zw);
            uvec2 dims = q_seg.grid_dims;
            // Written so that NaN lands outside.
            if (!(c.x >= 0.0 && c.y >= 0.0 && c.x < float(dims.x) && c.y < float(dims.y))) {
                if (within) return best;
                continue;
            }
            best = near;
            if (q_seg.cell_offsets != uvec2(0u)) {
                uint cell = uint(c.y) * dims.x + uint(c.x);
                UintArray offs = UintArray(q_seg.cell_offsets);
                UintArray items = UintArray(q_seg.cell_items);
                uint e = offs.v[cell + 1u];
                for (uint k = offs.v[cell]; k < e; ++k) segment_test(segs, items.v[k], p, h, best);
                if (best.seg != NO_HIT || within) return best;
                continue;
            }
            // Up to four subtrees, each given by the node slot with its
            // box: sorted by distance, leaves tested nearer first, interior
            // nodes pushed so the nearest pops first.
            uvec4 e = EntryArray(q_seg.entries).v[uint(c.y) * dims.x + uint(c.x)];
            float ed[4];
            uint ec[4];
            for (int k = 0; k < 4; ++k) {
                ed[k] = 3.0e38;
                ec[k] = 0x80000000u;
                if (e[k] != NO_HIT) {
                    uint w = e[k] >> 1, slot = e[k] & 1u;
                    uvec2 qb = uvec2(nodes.v[w].boxes[2u * slot], nodes.v[w].boxes[2u * slot + 1u]);
                    ed[k] = box_distance2(unpack_box(qb), frame, p);
                    ec[k] = nodes.v[w].children[slot];
                }
            }
            // Sorting network on four: (0,1) (2,3) (0,2) (1,3) (1,2).
            for (int k = 0; k < 5; ++k) {
                int i = k == 0 ? 0 : k == 1 ? 2 : k == 2 ? 0 : 1;
                int j = k == 0 ? 1 : k == 1 ? 3 : k == 2 ? 2 : k == 3 ? 3 : 2;
                if (ed[j] < ed[i]) {
                    float td = ed[i]; ed[i] = ed[j]; ed[j] = td;
                    uint tc = ec[i]; ec[i] = ec[j]; ec[j] = tc;
                }
            }
            for (int k = 0; k < 4; ++k) {
                if (ec[k] >= 0x80000000u && ed[k] <= best.dist2) segment_leaf(segs, ec[k], p, h, best);
            }
            for (int k = 3; k >= 0; --k) {
                if (ec[k] < 0x80000000u && ed[k] <= best.dist2) {
                    stack[top] = ec[k];
                    stack_d2[top] = ed[k];
                    ++top;
                }
            }
            if (top > 0u) {
                --top;
                node = stack[top];
            } else {
                node = NO_HIT;
            }
        } else {
            best = no_segment_hit(capped ? cap : 1.0e19);
        }
        while (node != NO_HIT) {
            uvec4 qb = nodes.v[node].boxes;
            uint c0 = nodes.v[node].children.x, c1 = nodes.v[node].children.y;
            float d0 = box_distance2(unpack_box(qb.xy), frame, p);
            float d1 = box_distance2(unpack_box(qb.zw), frame, p);
            // Child 0 is the nearer: leaves are tested nearer first (so the
            // farther may be pruned), interior children visited nearer first.
            if (d1 < d0) {
                uint c = c0; c0 = c1; c1 = c;
                float d = d0; d0 = d1; d1 = d;
            }
            bool l0 = c0 >= 0x80000000u, l1 = c1 >= 0x80000000u;
            if (l0 && d0 <= best.dist2) segment_leaf(segs, c0, p, h, best);
            if (l1 && d1 <= best.dist2) segment_leaf(segs, c1, p, h, best);
            float b2 = best.dist2;
            bool i0 = !l0 && d0 <= b2;
            bool i1 = !l1 && d1 <= b2;
            if (i0 && i1) {
                // Never full: at most 3 entries wait below a path of <= 64 pushes.
                if (top < BVH_STACK + 4u) {
                    stack[top] = c1;
                    stack_d2[top] = d1;
                    ++top;
                }
                node = c0;
                continue;
            }
            if (i0 || i1) {
                node = i0 ? c0 : c1;
                continue;
            }
            node = NO_HIT;
            while (top > 0u && node == NO_HIT) {
                --top;
                if (stack_d2[top] <= b2) node = stack[top];
            }
        }
        // Pass 0 settles it when it found something, or when the cap is
        // within R anyway.
        if (pass == 0 && (best.seg != NO_HIT || (capped && cap <= r))) return best;
    }
    return best;
}
#endif

// The nearest closed boundary at any distance (a walk's last resort at its
// step limit): the bvh searches uncapped; the rq structure only knows caps
// up to R, so it first asks within R and otherwise tests every segment.
SegmentHit nearest_segment_uncapped(vec2 p, float h) {
#ifdef FLOWMC_RQ
    SegmentHit best = nearest_segment(p, h, q_seg.radius);
    if (best.seg != NO_HIT) return best;
    best = no_segment_hit(1.0e19);
    SegmentArray segs = SegmentArray(q_seg.segments);
    for (uint j = 0u; j < q_seg.segment_count; ++j) segment_test(segs, j, p, h, best);
    return best;
#else
    return nearest_segment(p, h, 0.0);
#endif
}

// Neumann image borders: the boundary mirrored across each border (and each
// corner) counts too, measured as distance from the mirrored positions of p.
// Assumes the boundary lies inside `domain` (streamlines are clipped to it).
// A segment touching the border is as far from p as its mirror image there;
// such ties keep the direct hit (and its side), as the reference does.
const float MIRROR_TIE = 1.0 - 1e-5;
SegmentHit nearest_segment_mirrored(vec2 p, float h, float cap, vec4 domain) {
    SegmentHit best = nearest_segment(p, h, cap);
    vec2 lo = domain.xy, hi = domain.zw;
    // The images in src/reference's mirror_images order (x-major, p first),
    // with one call site, so the traversal is inlined once. Boundary lies
    // inside the domain, so an image is at least as far from it as p is from
    // the borders it was reflected across: only nearer borders can matter.
    for (int m = 1; m < 9; ++m) {
        int ix = m / 3, iy = m % 3;   // 0: as p, 1: across the low border, 2: the high one
        vec2 q = p, gap = vec2(0.0);
        bool near = true;
        if (ix > 0) {
            q.x = 2.0 * (ix == 1 ? lo.x : hi.x) - p.x;
            float g = ix == 1 ? p.x - lo.x : hi.x - p.x;
            near = g < best.dist;
            gap.x = max(g, 0.0);
        }
        if (iy > 0) {
            q.y = 2.0 * (iy == 1 ? lo.y : hi.y) - p.y;
            float g = iy == 1 ? p.y - lo.y : hi.y - p.y;
            near = near && g < best.dist;
            gap.y = max(g, 0.0);
        }
        if (near && dot(gap, gap) < best.dist2) {
            SegmentHit r = nearest_segment(q, h, best.dist);
            if (r.seg != NO_HIT && r.dist < best.dist * MIRROR_TIE) best = r;
        }
    }
    return best;
}
#endif

// ---------------------------------------------------------------- strips
#ifdef QUERY_STRIP_BINDING
layout(std430, binding = QUERY_STRIP_BINDING) readonly restrict buffer QueryStripScene { StripSceneHeader q_strip; };

struct StripHit {
    float t;       // tmax where nothing was hit
    bool hit;
    vec3 n;        // the face's unit normal, from its triangles' winding
};

#ifdef FLOWMC_RQ
layout(binding = QUERY_STRIP_BINDING + 1) uniform accelerationStructureEXT q_strip_tlas;
layout(buffer_reference, std430, buffer_reference_align = 16) readonly restrict buffer StripNormalArray { vec4 v[]; };

StripHit trace_strips(vec3 org, vec3 dir, float tmin, float tmax, bool any_hit) {
    StripHit hit = StripHit(tmax, false, vec3(0.0, 0.0, 1.0));
    rayQueryEXT rq;
    uint flags = gl_RayFlagsOpaqueEXT | (any_hit ? gl_RayFlagsTerminateOnFirstHitEXT : 0u);
    rayQueryInitializeEXT(rq, q_strip_tlas, flags, 0xffu, org, tmin, dir, tmax);
    while (rayQueryProceedEXT(rq)) {
    }
    if (rayQueryGetIntersectionTypeEXT(rq, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
        hit.t = rayQueryGetIntersectionTEXT(rq, true);
        hit.hit = true;
        uint prim = uint(rayQueryGetIntersectionPrimitiveIndexEXT(rq, true));
        hit.n = StripNormalArray(q_strip.prims).v[prim].xyz;
    }
    return hit;
}
#else
layout(buffer_reference, std430, buffer_reference_align = 16) readonly restrict buffer StripPrismArray { StripPrism v[]; };

float cross2(vec2 a, vec2 b) { return a.x * b.y - a.y * b.x; }

// Takes a face hit at t with normal n where it is closer, or as close and
// facing the ray where the closest so far faces away (the two walls of a
// strip where it fades to zero width lie on each other).
bool take(float t, vec3 n, vec3 dir, inout StripHit hit) {
    if (t < hit.t || (t == hit.t && hit.hit && dot(hit.n, dir) > 0.0 && dot(n, dir) < 0.0)) {
        hit.t = t;
        hit.hit = true;
        hit.n = n;
        return true;
    }
    return false;
}

// The wall over the segment p→q, 0 <= z <= h; its triangles' normal is
// side · (e.y, −e.x) for e = q − p.
bool wall_test(vec2 p, vec2 q, float h, float side, vec3 org, vec3 dir, float tmin, inout StripHit hit) {
    vec2 e = q - p;
    float den = cross2(dir.xy, e);
    if (den == 0.0) return false;
    vec2 w = p - org.xy;
    float t = cross2(w, e) / den;
    float u = cross2(w, dir.xy) / den;
    if (!(t > tmin) || t > hit.t || u < 0.0 || u > 1.0) return false;
    float z = org.z + t * dir.z;
    if (z < 0.0 || z > h) return false;
    return take(t, vec3(side * normalize(vec2(e.y, -e.x)), 0.0), dir, hit);
}

// The triangle (v0, v1, v2) at z = h, hit at t where the ray crosses z = h at q.
bool top_test(vec2 v0, vec2 v1, vec2 v2, vec2 q, float t, vec3 dir, inout StripHit hit) {
    float e0 = cross2(v1 - v0, q - v0), e1 = cross2(v2 - v1, q - v1), e2 = cross2(v0 - v2, q - v2);
    bool inside = (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0);
    if (!inside) return false;
    float area = cross2(v1 - v0, v2 - v0);
    return take(t, vec3(0.0, 0.0, area >= 0.0 ? 1.0 : -1.0), dir, hit);
}

bool prism_test(StripPrismArray prisms, uint j, vec3 org, vec3 dir, float tmin, inout StripHit hit) {
    StripPrism p = prisms.v[j];
    bool any = false;
    if ((p.faces & STRIP_WALL_A) != 0u) any = wall_test(p.a.xy, p.a.zw, p.height, 1.0, org, dir, tmin, hit) || any;
    if ((p.faces & STRIP_WALL_B) != 0u) any = wall_test(p.b.xy, p.b.zw, p.height, -1.0, org, dir, tmin, hit) || any;
    if (dir.z != 0.0 && (p.faces & (STRIP_TOP_0 | STRIP_TOP_1)) != 0u) {
        float t = (p.height - org.z) / dir.z;
        if (t > tmin && t <= hit.t) {
            vec2 q = org.xy + t * dir.xy;
            if ((p.faces & STRIP_TOP_0) != 0u) any = top_test(p.a.xy, p.a.zw, p.b.zw, q, t, dir, hit) || any;
            if ((p.faces & STRIP_TOP_1) != 0u) any = top_test(p.a.xy, p.b.zw, p.b.xy, q, t, dir, hit) || any;
        }
    }
    return any;
}

layout(buffer_reference, std430, buffer_reference_align = 16) readonly restrict buffer StripNodeArray { StripNode v[]; };

// Where the ray enters the box (lo, hi) within [tmin, tmax], or +inf.
float quantized_entry(vec3 lo, vec3 hi, vec3 org, vec3 inv_dir, float tmin, float tmax) {
    vec3 t0 = (lo - org) * inv_dir, t1 = (hi - org) * inv_dir;
    vec3 tn = min(t0, t1), tf = max(t0, t1);
    float enter = max(max(tn.x, tn.y), max(tn.z, tmin));
    float leave = min(min(tf.x, tf.y), min(tf.z, tmax));
    // 1 + 2 gamma(3) keeps the slab test conservative (pbrt-v4).
    return enter <= leave * 1.0000004 ? enter : 3.0e38;
}

// Nearest child first over StripNodes: one load of eight words decides both
// children (pbrt's flattened layout would take two loads of eight, one a
// child). Stack entries keep their entry distance and are skipped once a
// closer hit is known.
StripHit trace_strips(vec3 org, vec3 dir, float tmin, float tmax, bool any_hit) {
    StripHit hit = StripHit(tmax, false, vec3(0.0, 0.0, 1.0));
    if (q_strip.node_count == 0u) return hit;
    StripPrismArray prisms = StripPrismArray(q_strip.prims);
    StripNodeArray nodes = StripNodeArray(q_strip.nodes);
    vec3 origin = q_strip.origin.xyz, quantum = q_strip.quantum.xyz;
    vec3 inv_dir = 1.0 / dir;
    uint stack[BVH_STACK];
    float stack_t[BVH_STACK];
    uint top = 0u;
    uint code = 0u;          // the root, an interior node
    float code_t = tmin;
    while (true) {
        if (code_t <= hit.t) {
            if ((code & 0x80000000u) != 0u) {
                uint first = code & 0x0fffffffu, count = (code >> 28) & 7u;
                for (uint k = 0u; k < count; ++k) {
                    if (prism_test(prisms, first + k, org, dir, tmin, hit) && any_hit) return hit;
                }
            } else {
                StripNode n = nodes.v[code];
                uvec3 l0 = uvec3(n.boxes.x & 0xffffu, n.boxes.x >> 16, n.boxes.z & 0xffffu);
                uvec3 h0 = uvec3(n.boxes.y & 0xffffu, n.boxes.y >> 16, n.boxes.z >> 16);
                uvec3 l1 = uvec3(n.boxes.w & 0xffffu, n.boxes.w >> 16, n.rest.y & 0xffffu);
                uvec3 h1 = uvec3(n.rest.x & 0xffffu, n.rest.x >> 16, n.rest.y >> 16);
                float e0 = quantized_entry(origin + vec3(l0) * quantum, origin + vec3(h0) * quantum, org, inv_dir, tmin, hit.t);
                float e1 = quantized_entry(origin + vec3(l1) * quantum, origin + vec3(h1) * quantum, org, inv_dir, tmin, hit.t);
                bool first_near = e0 <= e1;
                float far_t = first_near ? e1 : e0;
                if (far_t < 3.0e38 && top < BVH_STACK) {
                    stack[top] = first_near ? n.rest.w : n.rest.z;
                    stack_t[top] = far_t;
                    ++top;
                }
                code = first_near ? n.rest.z : n.rest.w;
                code_t = first_near ? e0 : e1;
                continue;
            }
        }
        bool found = false;
        while (top > 0u && !found) {
            --top;
            code = stack[top];
            code_t = stack_t[top];
            found = code_t <= hit.t;
        }
        if (!found) break;
    }
    return hit;
}
#endif
#endif

#endif

// wos.comp — transmissive diffusion curves by Walk-on-Spheres (paper
// section 3.2, eq. 4–7), one batch: samples [s0, s1) of image rows
// [row0, row0 + rows). Mirrored by src/reference/wos.rs.
//
// c(x) = ∫ c(x, h) dh (eq. 4): each walk draws its height h once; at h the
// boundary is the part of every streamline whose linearly interpolated fade
// exceeds h (eq. 6), gray g_left on its left and g_right on its right; the
// image border is homogeneous Neumann (eq. 7), except along periodic axes,
// where a walk wraps (the lines' copies across those borders, within the
// ball radius cap, make the distance queries see across them). Heights at or above the
// scene's largest fade close nothing (the problem is not posed there), so h
// is drawn from U[0, max_fade) directly: the mean over the heights where
// the problem is well posed.
//
// A lane runs its pixel's samples one after another in a single loop (a
// finished walk starts the next sample at once) and then takes the next
// pixel from a batch-wide counter, so lanes of a subgroup only wait for each
// other at the end of the batch, not at the end of every walk or pixel.
// Samples are added to the accumulator in sample order, so any split into
// batches and any schedule gives the same sums bit for bit.
#version 460
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#define QUERY_SEGMENT_BINDING 0
#include "queries.glsl"
#include "sobol.glsl"

layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 8) readonly restrict buffer LineGrayArray { LineGray v[]; };
// Per pixel: sum of values in .rgb, sample count in .w; sum of squares.
#define ACCUM_BINDING 2
#include "accum.glsl"
layout(std430, binding = 4) restrict buffer Counters { WosCounters counters; };
layout(scalar, push_constant) uniform Push { WosParams params; };

#include "wos.glsl"

void main() {
    uint tiles_x = (params.width + 7u) / 8u, tiles_y = (params.rows + 7u) / 8u;
    uint items = tiles_x * tiles_y * 64u;
    uint row_end = min(params.height, params.row0 + params.rows);

    vec4 dom = params.domain;
    vec2 extent = dom.zw - dom.xy;
    float radius = q_seg.radius;
    bool opaque = (params.flags & WOS_FLAG_OPAQUE) != 0u;
    bool sobol = (params.flags & WOS_FLAG_INDEPENDENT) == 0u;

    // Each lane takes pixels from a batch-wide counter as it finishes the
    // last one's samples, so lanes of a subgroup only wait for each other
    // at the very end of the batch. A pixel's samples stay in one lane, in
    // order: the sums do not depend on the schedule.
    uint walks = 0u, steps = 0u, limited = 0u, iterations = 0u;
    uvec2 px = uvec2(0u);
    uint pixel = 0u, s = params.s1;
    vec4 acc = vec4(0.0);
    float acc2 = 0.0;
    vec2 p = vec2(0.0);
    float h = 0.0, cap = radius;
    uint walk_steps = 0u;
    vec4 rnd = vec4(0.0);
    vec2 pair = vec2(0.0);
    float first_angle = 0.0;
    bool start = true;
    while (true) {
        // A lane whose pixel is done writes it and takes the next.
        bool need = s >= params.s1;
        uvec4 ballot = subgroupBallot(need);
        if (need) {
            uint base = 0u;
            if (subgroupElect()) base = atomicAdd(counters.next_item, subgroupBallotBitCount(ballot));
            base = subgroupBroadcastFirst(base);
            uint k = base + subgroupBallotExclusiveBitCount(ballot);
            px = item_pixel(k, params.width, params.row0);
            if (k >= items) break;
            if (px.x >= params.width || px.y >= row_end) continue;
            pixel = px.y * params.width + px.x;
            acc = accum[pixel];
            acc2 = accum2[pixel];
            s = params.s0;
            start = true;
        }
        if (start) {
            // Independent numbers: block 0 holds the jitter in the pixel and
            // the walk height, blocks 1.. four step angles each. Sobol'
            // points (sobol.glsl): pair 0 is the jitter, pair 1 the height
            // and the first step's angle, pair k >= 2 the angles of steps
            // 2k - 2 and 2k - 1 (steps counted from 1). The first 2^m walks
            // of a pixel are then stratified in the pixel and, what matters
            // most where lines fade, in h.
            vec4 r0;
            if (sobol) {
                vec2 hp = sobol_pair(params.seed, pixel, s, 1u);
                r0 = vec4(sobol_pair(params.seed, pixel, s, 0u), hp.x, 0.0);
                first_angle = hp.y;
            } else {
                r0 = rand4(params.seed, pixel, s, 0u);
            }
            p = vec2(dom.x + (float(px.x) + r0.x) * extent.x / float(params.width),
                     dom.w - (float(px.y) + r0.y) * extent.y / float(params.height));
            h = opaque ? -1.0 : r0.z * params.h_max;
            cap = radius;
            walk_steps = 0u;
            start = false;
        }
        ++iterations;
        SegmentHit hit = nearest_segment(p, h, cap);
        ++walk_steps;
        bool done = false;
        float value = 0.0;
        if (hit.seg != NO_HIT && hit.dist <= params.epsilon) {
            value = side_gray(hit);
            done = true;
        } else if (walk_steps >= params.max_steps) {
            // Documented last resort: the side of the nearest closed boundary.
            value = side_gray(nearest_segment_uncapped(p, h));
            ++limited;
            done = true;
        } else {
            uint i = walk_steps - 1u;
            float u;
            if (sobol) {
                if (i == 0u) {
                    u = first_angle;
                } else {
                    if ((i & 1u) == 1u) pair = sobol_pair(params.seed, pixel, s, 2u + (i >> 1));
                    u = pair[(i - 1u) & 1u];
                }
            } else {
                uint k = i & 3u;
                if (k == 0u) rnd = rand4(params.seed, pixel, s, 1u + (i >> 2));
                u = rnd[k];
            }
            float a = TAU * u;
            // A few rounding errors inside the free ball: a point rounded
            // onto the far side of a curve would take the wrong side's gray.
            float r = hit.dist - params.shrink;
            p += r * vec2(cos(a), sin(a));
            p = into_domain(p, dom, params.flags);
            // The boundary that bounded this ball is within 2r of any point on
            // its circle (and of that point's mirror image across a border).
            cap = hit.seg != NO_HIT ? min(radius, 2.0 * hit.dist) : radius;
        }
        if (done) {
            acc += vec4(value, value, value, 1.0);
            acc2 += value * value;
            ++walks;
            steps += walk_steps;
            ++s;
            start = true;
            if (s >= params.s1) {
                accum[pixel] = acc;
                accum2[pixel] = acc2;
            }
        }
    }
    // Counters: one atomic per subgroup.
    uint sw = subgroupAdd(walks), ss = subgroupAdd(steps), sl = subgroupAdd(limited);
    uint slots = subgroupMax(iterations) * subgroupAdd(1u);
    if (subgroupElect()) {
        atomicAdd(counters.walks, sw);
        ADD64(counters.steps_lo, counters.steps_hi, ss)
        atomicAdd(counters.limited, sl);
        ADD64(counters.slots_lo, counters.slots_hi, slots)
    }
}

// wos_cache.comp — mean-value-cached Walk-on-Spheres for transmissive
// diffusion curves: one stratum pass of one round. Mirrored by
// src/reference/wos_cache.rs, which explains the estimator.
//
// WOS_CACHE_WALK: one lane per pixel walks from the pixel's point (its
// corner plus the pass's jitter, the same for all pixels: no hash per pixel
// lent to)
// at the pass's height h and keeps its first MAX_BALLS balls; with the
// walk's value V each ball lends w·K·V and w to every pixel whose point
// lies within `reach` of its radius (K the disk's Poisson kernel over the
// uniform density of the landing point, w = (1 − ρ²)/(1 + ρ²)). Sums are
// fixed-point integers (2^-20) added atomically: integer addition does
// not depend on the order, so the same seed gives the same bits.
// WOS_CACHE_RESOLVE: each pixel's Σ w·K·V / Σ w (never 0: its own walk
// lends at weight 1) into its round; the round's last pass adds the round
// to the accumulator as one sample and clears it.
#version 460
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#define QUERY_SEGMENT_BINDING 0
#include "queries.glsl"

layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 8) readonly restrict buffer LineGrayArray { LineGray v[]; };
#define ACCUM_BINDING 2
#include "accum.glsl"
// Per pixel: Σ w·K·V as (lo, hi), Σ w as (lo, hi), fixed point.
layout(std430, binding = 4) restrict buffer Cache { uint cache[]; };
layout(std430, binding = 5) restrict buffer Round { float round_value[]; };
layout(std430, binding = 6) restrict buffer Counters { WosCounters counters; };
layout(scalar, push_constant) uniform Push { WosCacheParams params; };

#include "wos.glsl"

const uint MAX_BALLS = 16u;
const float SCALE = 1048576.0;
// rand4 block of ball b's lattice offset (the steps use blocks 1..65).
const uint LEND_BLOCK = 256u;
const float LEND_POINTS = 64.0;

// The lending stride of a ball that reaches `reach_px` pixels: 1 up to
// LEND_POINTS points in its disk, then the smallest s with π (reach / s)²
// below it. Mirrored by reference::wos_cache::lend_stride.
int lend_stride(float reach_px) {
    return max(1, int(ceil(reach_px * sqrt(3.14159265 / LEND_POINTS))));
}

// The pixel whose mirror image is (i, j) (unfolded indices) and its point
// there: the image mirrored at its borders, jitter and all; along periodic
// axes (WOS_FLAG_WRAP_X/Y) repeated instead.
vec2 eval_point(ivec2 ij, out uint q) {
    ivec2 n = ivec2(params.width, params.height);
    ivec2 m = ((ij % (2 * n)) + 2 * n) % (2 * n);
    bvec2 wraps = bvec2((params.flags & WOS_FLAG_WRAP_X) != 0u, (params.flags & WOS_FLAG_WRAP_Y) != 0u);
    bvec2 mirrored = bvec2(!wraps.x && m.x >= n.x, !wraps.y && m.y >= n.y);
    ivec2 f = ivec2(mirrored.x ? 2 * n.x - 1 - m.x : m.x % n.x, mirrored.y ? 2 * n.y - 1 - m.y : m.y % n.y);
    q = uint(f.y) * params.width + uint(f.x);
    vec2 j = params.jitter;
    j = vec2(mirrored.x ? 1.0 - j.x : j.x, mirrored.y ? 1.0 - j.y : j.y);
    vec4 dom = params.domain;
    vec2 px = (dom.zw - dom.xy) / vec2(params.width, params.height);
    return vec2(dom.x + (float(ij.x) + j.x) * px.x, dom.w - (float(ij.y) + j.y) * px.y);
}

void lend(uint q, float wkv, float w) {
    ADD64(cache[4u * q], cache[4u * q + 1u], uint(wkv * SCALE + 0.5))
    ADD64(cache[4u * q + 2u], cache[4u * q + 3u], uint(w * SCALE + 0.5))
}

void resolve(uint q) {
    float num = float(cache[4u * q + 1u]) * 4294967296.0 + float(cache[4u * q]);
    float den = float(cache[4u * q + 3u]) * 4294967296.0 + float(cache[4u * q + 2u]);
    float v = den > 0.0 ? num / den : 0.0;
    cache[4u * q] = 0u;
    cache[4u * q + 1u] = 0u;
    cache[4u * q + 2u] = 0u;
    cache[4u * q + 3u] = 0u;
    float r = round_value[q] + v / float(params.strata);
    if (params.last != 0u) {
        accum[q] += vec4(r, r, r, 1.0);
        accum2[q] += r * r;
        r = 0.0;
    }
    round_value[q] = r;
}

// One pixel's walk and its lending.
void walk_and_lend(uint q, inout uint steps, inout uint limited, inout uint lends) {
    vec4 dom = params.domain;
    vec2 px = (dom.zw - dom.xy) / vec2(params.width, params.height);
    ivec2 ij = ivec2(q % params.width, q / params.width);
    uint self_q;
    vec2 p = eval_point(ij, self_q);
    float radius = q_seg.radius, cap = radius;
    vec4 balls[MAX_BALLS];
    uint nb = 0u;
    float value = 0.0;
    vec4 rnd = vec4(0.0);
    for (uint step = 1u;; ++step) {
        SegmentHit hit = nearest_segment(p, params.h, cap);
        if (hit.seg != NO_HIT && hit.dist <= params.epsilon) {
            value = side_gray(hit);
            steps += step;
            break;
        }
        if (step >= params.max_steps) {
            value = side_gray(nearest_segment_uncapped(p, params.h));
            steps += step;
            ++limited;
            break;
        }
        uint i = step - 1u, k = i & 3u;
        if (k == 0u) rnd = rand4(params.seed, q, params.pass_index, 1u + (i >> 2));
        float a = TAU * rnd[k];
        float r = hit.dist - params.shrink;
        if (nb < MAX_BALLS) balls[nb++] = vec4(p, r, a);
        p += r * vec2(cos(a), sin(a));
        p = into_domain(p, dom, params.flags);
        cap = hit.seg != NO_HIT ? min(radius, 2.0 * hit.dist) : radius;
    }
    lend(q, value, 1.0);
    float reach2 = params.reach * params.reach;
    ivec2 n = ivec2(params.width, params.height);
    float px_min = min(px.x, px.y);
    for (uint b = 0u; b < nb; ++b) {
        vec2 c = balls[b].xy;
        float r = balls[b].z, inv_r2 = 1.0 / (r * r);
        vec2 y = c + r * vec2(cos(balls[b].w), sin(balls[b].w));
        float reach = params.reach * r;
        // A large ball lends to every s-th point in each direction (s from
        // lend_stride, the lattice's offset drawn per ball) at s² the
        // weight: at most about LEND_POINTS points a ball whatever the
        // image size.
        int stride = lend_stride(reach / px_min);
        ivec2 off = ivec2(0);
        if (stride > 1) off = ivec2(rand4(params.seed, q, params.pass_index, LEND_BLOCK + b).xy * float(stride)) % stride;
        float scale = float(stride * stride);
        // Rows of points within reach: point (i, j) is at
        // (dom.x + (i + jitter.x) px.x, dom.w - (j + jitter.y) px.y).
        int j0 = int(ceil((dom.w - c.y - reach) / px.y - params.jitter.y));
        int j1 = int(floor((dom.w - c.y + reach) / px.y - params.jitter.y));
        // Mirror images sit up to a pixel off the unmirrored lattice: one
        // more row and column each way, the distance test decides.
        int border = any(lessThan(c - reach, dom.xy)) || any(greaterThan(c + reach, dom.zw)) ? 1 : 0;
        j0 -= border;
        j1 += border;
        j0 += (((off.y - j0) % stride) + stride) % stride;
        for (int j = j0; j <= j1; j += stride) {
            float yy = dom.w - (float(j) + params.jitter.y) * px.y;
            float half_chord = sqrt(max(reach * reach - (yy - c.y) * (yy - c.y), 0.0));
            half_chord = border != 0 ? reach : half_chord;
            int i0 = int(ceil((c.x - half_chord - dom.x) / px.x - params.jitter.x)) - border;
            int i1 = int(floor((c.x + half_chord - dom.x) / px.x - params.jitter.x)) + border;
            i0 += (((off.x - i0) % stride) + stride) % stride;
            bool inside = j >= 0 && j < n.y && i0 >= 0 && i1 < n.x;
            for (int i = i0; i <= i1; i += stride) {
                if (b == 0u && i == ij.x && j == ij.y) continue;
                uint t;
                vec2 x;
                if (inside) {
                    // Away from the borders: no mirror images to find.
                    t = uint(j) * params.width + uint(i);
                    x = vec2(dom.x + (float(i) + params.jitter.x) * px.x, yy);
                } else {
                    x = eval_point(ivec2(i, j), t);
                }
                vec2 dx = x - c;
                float rho2 = dot(dx, dx) * inv_r2;
                if (rho2 >= reach2) continue;
                vec2 e = x - y;
                float kern = (1.0 - rho2) * r * r / dot(e, e);
                float w = scale * (1.0 - rho2) / (1.0 + rho2);
                lend(t, w * kern * value, w * kern);
                ++lends;
            }
        }
    }
}

void main() {
    uint pixels = params.width * params.height;
    if (params.mode == WOS_CACHE_RESOLVE) {
        uint q = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * 64u;
        if (q < pixels) resolve(q);
        // The walk dispatch after this one takes its pixels from 0 again.
        if (q == 0u) counters.next_item = 0u;
        return;
    }
    // Persistent lanes: each takes the next pixel (in 8×8 tiles) from a
    // dispatch-wide counter as it finishes the last, so lanes of a subgroup
    // wait for each other only at the end. Sums are integers: the order
    // does not matter.
    uint tiles_x = (params.width + 7u) / 8u, tiles_y = (params.height + 7u) / 8u;
    uint items = tiles_x * tiles_y * 64u;
    uint walks = 0u, steps = 0u, limited = 0u, lends = 0u;
    while (true) {
        uint base = 0u;
        if (subgroupElect()) base = atomicAdd(counters.next_item, gl_SubgroupSize);
        uint k = subgroupBroadcastFirst(base) + gl_SubgroupInvocationID;
        if (subgroupBroadcastFirst(base) >= items) break;
        uvec2 px = item_pixel(k, params.width, 0u);
        if (k < items && px.x < params.width && px.y < params.height) {
            walk_and_lend(px.y * params.width + px.x, steps, limited, lends);
            ++walks;
        }
    }
    uint sw = subgroupAdd(walks), ss = subgroupAdd(steps), sl = subgroupAdd(limited), sn = subgroupAdd(lends);
    if (subgroupElect()) {
        atomicAdd(counters.walks, sw);
        ADD64(counters.steps_lo, counters.steps_hi, ss)
        atomicAdd(counters.limited, sl);
        ADD64(counters.slots_lo, counters.slots_hi, sn)
    }
}

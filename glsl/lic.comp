// lic.comp — line integral convolution (Cabral & Leedom 1993), the classic
// baseline the paper compares against. Mirrored by src/reference/lic.rs.
//
// Per pixel: a streamline of the normalized field from the pixel centre in
// both directions, one sample a pixel of arc length (two midpoint sub-steps
// of half a pixel each), each sample a bilinear lookup of the white-noise
// texture, weighted by the kernel (box or Hann over 2L + 1 samples; the
// oriented ramp over the L + 1 upstream ones, src/render/lic.rs). A
// streamline stops at the image border, where the field is undefined (NaN)
// and where its speed falls below min_speed (a critical point); the kernel
// is renormalized over the samples taken. Along a periodic axis
// (LIC_FLAG_WRAP_X/Y) there is no border: a streamline goes on across it
// and the field and noise lookups wrap, so the noise tiles seamlessly.
#version 460
#include "common.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require

// The field and the noise are read through device addresses: on lavapipe a
// storage-buffer load at a per-lane offset is a loop over the lanes, a
// buffer-reference load one gather (src/gpu/queries.rs).
layout(buffer_reference, std430, buffer_reference_align = 8) readonly restrict buffer FieldArray { vec2 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) readonly restrict buffer NoiseArray { float v[]; };
#define ACCUM_BINDING 0
#include "accum.glsl"
layout(scalar, push_constant) uniform Push { LicParams params; };

// Texel i: clamped to the image, wrapped along periodic axes.
ivec2 texel(vec2 i) {
    vec2 n = vec2(float(params.width), float(params.height));
    vec2 c = clamp(i, vec2(0.0), n - 1.0), m = mod(i, n);
    return ivec2((params.flags & LIC_FLAG_WRAP_X) != 0u ? m.x : c.x, (params.flags & LIC_FLAG_WRAP_Y) != 0u ? m.y : c.y);
}

// Bilinear lookup at pixel position q (pixel centres at +0.5), clamped at
// the borders (wrapped along periodic axes).
vec2 field_at(vec2 q) {
    vec2 f = q - 0.5;
    vec2 lo = floor(f);
    vec2 t = f - lo;
    ivec2 i0 = texel(lo), i1 = texel(lo + 1.0);
    uint w = params.width;
    FieldArray field = FieldArray(params.field);
    vec2 a = field.v[uint(i0.y) * w + uint(i0.x)], b = field.v[uint(i0.y) * w + uint(i1.x)];
    vec2 c = field.v[uint(i1.y) * w + uint(i0.x)], d = field.v[uint(i1.y) * w + uint(i1.x)];
    return mix(mix(a, b, t.x), mix(c, d, t.x), t.y);
}

float noise_at(vec2 q) {
    vec2 f = q - 0.5;
    vec2 lo = floor(f);
    vec2 t = f - lo;
    ivec2 i0 = texel(lo), i1 = texel(lo + 1.0);
    uint w = params.width;
    NoiseArray noise = NoiseArray(params.noise);
    float a = noise.v[uint(i0.y) * w + uint(i0.x)], b = noise.v[uint(i0.y) * w + uint(i1.x)];
    float c = noise.v[uint(i1.y) * w + uint(i0.x)], d = noise.v[uint(i1.y) * w + uint(i1.x)];
    return mix(mix(a, b, t.x), mix(c, d, t.x), t.y);
}

bool inside(vec2 q) {
    bool x = (params.flags & LIC_FLAG_WRAP_X) != 0u || (q.x >= 0.0 && q.x <= float(params.width));
    bool y = (params.flags & LIC_FLAG_WRAP_Y) != 0u || (q.y >= 0.0 && q.y <= float(params.height));
    return x && y;
}

// The unit direction at q times `sign`, or (0, 0) where the streamline stops.
vec2 direction(vec2 q, float sign) {
    if (!inside(q)) return vec2(0.0);
    vec2 v = field_at(q);
    float s = length(v);
    // Written so that NaN stops too.
    if (!(s >= params.min_speed) || s == 0.0) return vec2(0.0);
    return sign * v / s;
}

float weight(int k) {
    if ((params.flags & LIC_FLAG_RAMP) != 0u) return float(k + 1) / float(params.half_length + 1u);
    if ((params.flags & LIC_FLAG_HANN) == 0u) return 1.0;
    return 0.5 * (1.0 + cos(3.14159265358979 * float(k) / float(params.half_length + 1u)));
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy + uvec2(0u, params.row0);
    if (px.x >= params.width || px.y >= min(params.height, params.row0 + params.rows)) return;
    uint pixel = px.y * params.width + px.x;
    vec2 c = vec2(px) + 0.5;
    float sum = weight(0) * noise_at(c), wsum = weight(0);
    // The ramp kernel looks upstream only.
    int first = (params.flags & LIC_FLAG_RAMP) != 0u ? 1 : 0;
    for (int side = first; side < 2; ++side) {
        float sign = side == 0 ? 1.0 : -1.0;
        vec2 q = c;
        for (int k = 1; k <= int(params.half_length); ++k) {
            vec2 d1 = direction(q, sign);
            if (d1 == vec2(0.0)) break;
            vec2 d2 = direction(q + 0.25 * d1, sign);
            if (d2 == vec2(0.0)) break;
            vec2 q1 = q + 0.5 * d2;
            vec2 d3 = direction(q1, sign);
            if (d3 == vec2(0.0)) break;
            vec2 d4 = direction(q1 + 0.25 * d3, sign);
            if (d4 == vec2(0.0)) break;
            q = q1 + 0.5 * d4;
            if (!inside(q)) break;
            float w = weight(k);
            sum += w * noise_at(q);
            wsum += w;
        }
    }
    float value = sum / wsum;
    if ((params.flags & LIC_FLAG_SPEED) != 0u) {
        vec2 v = FieldArray(params.field).v[pixel];
        float s = length(v);
        value *= s == s ? clamp(s / params.max_speed, 0.0, 1.0) : 0.0;
    }
    vec4 acc = accum[pixel];
    accum[pixel] = acc + vec4(value, value, value, 1.0);
    accum2[pixel] += value * value;
}

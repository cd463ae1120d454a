// rng_test.comp — writes the raw RNG words for a block of (pixel, sample,
// dimension) so tests can check the GPU hash against src/rng.rs bit for bit.
#version 460
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) writeonly buffer Out { uint words[]; };
layout(scalar, push_constant) uniform Push { RngTestParams params; };

void main() {
    uint i = linear_invocation(64u);
    uint per_pixel = params.samples * params.dims;
    if (i >= params.pixel_count * per_pixel) return;
    uint pixel = i / per_pixel;
    uint rest = i % per_pixel;
    uint s = rest / params.dims;
    uint d = rest % params.dims;
    uvec4 r = rand_u32x4(params.seed, pixel, s, d / 4u);
    words[i] = r[d % 4u];
}

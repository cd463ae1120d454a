// grid.glsl — what the two shaders of the grid solver share (grid.comp,
// grid_reduce.comp; src/render/grid/): the arrays through device
// addresses, the push constants, and the 5-point operator.
#ifndef FLOWMC_GRID_GLSL
#define FLOWMC_GRID_GLSL
#include "common.glsl"

#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require

// 32 x 8 lanes: lavapipe's SIMD lanes run along x, over neighbouring nodes.
layout(local_size_x = 32, local_size_y = 8) in;

// Arrays through device addresses: on lavapipe a storage-buffer load at a
// per-lane offset is a loop over the lanes, a buffer-reference load one
// gather (src/gpu/queries.rs).
layout(buffer_reference, std430, buffer_reference_align = 4) buffer Floats { float v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer Uints { uint v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer Vec4s { vec4 v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 8) readonly buffer State { GridState s; };
layout(buffer_reference, scalar, buffer_reference_align = 8) buffer Scalars { GridScalars s; };
layout(scalar, push_constant) uniform Push { GridParams params; };

#define ST State(params.state).s
#define SC Scalars(params.scalars).s

// Whether the op has nothing to do: the level it iterates on is done
// (uniform: every lane reads the same flag).
bool skipped() {
    return (params.flags & GRID_ALWAYS) == 0u && SC.done != 0u;
}

// (A x)(i, j) on the params' level.
float apply_at(Floats x, uint i, uint j) {
    uint nx = params.nx;
    uint n = j * nx + i;
    Floats D = Floats(params.diag), CX = Floats(params.cx), CY = Floats(params.cy);
    float s = D.v[n] * x.v[n];
    if (i + 1u < nx) s -= CX.v[n] * x.v[n + 1u];
    if (i > 0u) s -= CX.v[n - 1u] * x.v[n - 1u];
    if (j + 1u < params.ny) s -= CY.v[n] * x.v[n + nx];
    if (j > 0u) s -= CY.v[n - nx] * x.v[n - nx];
    return s;
}

#endif

// grid_reduce.comp — the ops of the grid solver with workgroup barriers
// (src/render/grid/; the element-wise ones are grid.comp): CG's vector
// updates fused with their reductions (a fixed grid of workgroups
// striding over the fine nodes, each summing in a fixed tree: the same
// input gives the same bits), the sum of the partials into CG's scalars
// (GridScalars, one workgroup), and the coarsest multigrid level (at most
// 64 nodes) solved by sweeps in shared memory. Kept apart from grid.comp
// so that no element-wise op is compiled around a barrier.
#version 460
#include "grid.glsl"

shared float red[256];
shared float cs_x[64];
shared float cs_b[64];
shared float cs_d[64];
shared float cs_cx[64];
shared float cs_cy[64];

// The workgroup's sum of s into partial[group] (a fixed tree).
void reduce_to_partial(float s) {
    uint l = gl_LocalInvocationIndex;
    red[l] = s;
    barrier();
    for (uint w = 128u; w > 0u; w >>= 1) {
        if (l < w) red[l] += red[l + w];
        barrier();
    }
    if (l == 0u) Floats(ST.partial).v[gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x] = red[0];
}

// One half sweep of the coarsest level in shared memory.
void coarsest_half(uint colour) {
    uint nx = params.nx, ny = params.ny;
    uint n = gl_LocalInvocationIndex;
    if (n < nx * ny) {
        uint i = n % nx, j = n / nx;
        if (((i + j) & 1u) == colour && cs_d[n] > 0.0) {
            float s = cs_b[n];
            if (i + 1u < nx) s += cs_cx[n] * cs_x[n + 1u];
            if (i > 0u) s += cs_cx[n - 1u] * cs_x[n - 1u];
            if (j + 1u < ny) s += cs_cy[n] * cs_x[n + nx];
            if (j > 0u) s += cs_cy[n - nx] * cs_x[n - nx];
            cs_x[n] = s / cs_d[n];
        }
    }
    barrier();
}

// v0 = x from zero on the coarsest level, v1 = b.
void coarsest() {
    uint n = gl_LocalInvocationIndex, count = params.nx * params.ny;
    if (n < count) {
        cs_x[n] = 0.0;
        cs_b[n] = Floats(params.v1).v[n];
        cs_d[n] = Floats(params.diag).v[n];
        cs_cx[n] = Floats(params.cx).v[n];
        cs_cy[n] = Floats(params.cy).v[n];
    }
    barrier();
    // As the reference: 32 pairs of (red, black), then 32 of (black, red).
    for (uint s = 0u; s < 32u; s++) {
        coarsest_half(0u);
        coarsest_half(1u);
    }
    for (uint s = 0u; s < 32u; s++) {
        coarsest_half(1u);
        coarsest_half(0u);
    }
    if (n < count) Floats(params.v0).v[n] = cs_x[n];
}

// The params.nx partials summed; a scalar of CG updated.
void finish() {
    uint l = gl_LocalInvocationIndex;
    Floats P = Floats(ST.partial);
    float s = 0.0;
    for (uint k = l; k < params.nx; k += 256u) s += P.v[k];
    red[l] = s;
    barrier();
    for (uint w = 128u; w > 0u; w >>= 1) {
        if (l < w) red[l] += red[l + w];
        barrier();
    }
    if (l != 0u) return;
    float t = red[0];
    uint flavour = params.flags & GRID_FINISH_MASK;
    switch (flavour) {
    case GRID_FINISH_BB:
        SC.bb = t;
        SC.done = 0u;
        SC.iterations = 0u;
        break;
    case GRID_FINISH_REL0:
    case GRID_FINISH_REL:
        SC.rr = t;
        if (flavour == GRID_FINISH_REL) SC.iterations += 1u;
        SC.rel = SC.bb > 0.0 ? sqrt(t / SC.bb) : 0.0;
        if (SC.rel <= ST.tolerance || SC.iterations >= ST.max_iterations) SC.done = 1u;
        break;
    case GRID_FINISH_RZ:
        SC.rz = t;
        break;
    case GRID_FINISH_ALPHA:
        SC.pap = t;
        if (t > 0.0) SC.alpha = SC.rz / t;
        else SC.done = 1u;
        break;
    case GRID_FINISH_BETA:
        SC.beta = t / SC.rz;
        SC.rz = t;
        break;
    }
}

void main() {
    if (skipped()) return;
    uint op = params.op;
    if (op == GRID_OP_COARSEST) {
        coarsest();
        return;
    }
    if (op == GRID_OP_FINISH) {
        finish();
        return;
    }
    // DOT, RESIDUAL, APPLY, UPDATE_UR: the lanes stride over the fine nodes.
    uint nx = params.nx, ny = params.ny;
    uint sx = gl_NumWorkGroups.x * 32u, sy = gl_NumWorkGroups.y * 8u;
    Floats V0 = Floats(params.v0), V1 = Floats(params.v1), V2 = Floats(params.v2), V3 = Floats(params.v3);
    float alpha = op == GRID_OP_UPDATE_UR ? SC.alpha : 0.0;
    // RESIDUAL without a right-hand side: the solution is 0 (as the reference).
    bool empty = op == GRID_OP_RESIDUAL && SC.bb == 0.0;
    float s = 0.0;
    for (uint j = gl_GlobalInvocationID.y; j < ny; j += sy) {
        for (uint i = gl_GlobalInvocationID.x; i < nx; i += sx) {
            uint n = j * nx + i;
            if (op == GRID_OP_DOT) {
                s += V0.v[n] * V1.v[n];
            } else if (op == GRID_OP_RESIDUAL) {
                float r = empty ? 0.0 : V1.v[n] - apply_at(V0, i, j);
                V2.v[n] = r;
                s += r * r;
            } else if (op == GRID_OP_APPLY) {
                float a = apply_at(V0, i, j);
                V1.v[n] = a;
                s += V0.v[n] * a;
            } else {
                // UPDATE_UR: u, p, r, ap.
                V0.v[n] += alpha * V1.v[n];
                float r = V2.v[n] - alpha * V3.v[n];
                V2.v[n] = r;
                s += r * r;
            }
        }
    }
    if (empty) {
        // Safe in place: without a right-hand side nothing read u above.
        for (uint j = gl_GlobalInvocationID.y; j < ny; j += sy)
            for (uint i = gl_GlobalInvocationID.x; i < nx; i += sx) V0.v[j * nx + i] = 0.0;
    }
    reduce_to_partial(s);
}

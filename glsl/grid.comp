// grid.comp — the element-wise ops of the grid solver (src/render/grid/),
// one a dispatch (GridParams.op, GRID_OP_*), one lane an item:
// - the fine operator of a height slice, assembled per node from the edge
//   crossings the host found once for all heights (a crossing counts at
//   heights below its fade, for the share of the slice it is closed at);
// - aggregation multigrid as CG's preconditioner: Galerkin coarsening of
//   2 x 2 aggregates, red-black Gauss-Seidel half sweeps and the residual
//   restricted by sums; the coarse correction is folded into the
//   post-smoothing sweep, since a Gauss-Seidel update does not read the
//   node's own value;
// - CG's direction update, and the anti-aliased sum over the levels,
//   box-filtered into pixels.
// The ops with workgroup barriers (reductions, CG's scalars, the coarsest
// level) are grid_reduce.comp. Every op of a CG iteration returns at once
// when the level is done, so the host can record a few iterations more
// than needed.
// The CPU reference is src/reference/grid.rs (f64 geometry, its own cut
// finding per level): tests/it/grid.rs compares them.
#version 460
#include "grid.glsl"

// The area of the unit cell centred on the origin beyond the line through
// p with direction d, on the side that does not hold the centre (at most
// half): src/reference/grid.rs far_area.
float far_area(vec2 p, vec2 d) {
    vec2 nrm = vec2(-d.y, d.x);
    float c = -dot(nrm, p);
    if (c == 0.0) return 0.5;
    float side = sign(c);
    vec2 sq[4] = vec2[4](vec2(-0.5, -0.5), vec2(0.5, -0.5), vec2(0.5, 0.5), vec2(-0.5, 0.5));
    vec2 poly[8];
    uint m = 0u;
    for (uint k = 0u; k < 4u; k++) {
        vec2 a = sq[k], b = sq[(k + 1u) & 3u];
        float fa = -side * (dot(nrm, a) + c), fb = -side * (dot(nrm, b) + c);
        if (fa >= 0.0) poly[m++] = a;
        if ((fa >= 0.0) != (fb >= 0.0)) poly[m++] = mix(a, b, fa / (fa - fb));
    }
    float area = 0.0;
    for (uint k = 0u; k < m; k++) {
        vec2 a = poly[k], b = poly[(k + 1u) % m];
        area += a.x * b.y - a.y * b.x;
    }
    return min(0.5 * abs(area), 0.5);
}

// The share of the slice [lo, hi) at which a curve point of fade f is closed.
float closed_share(float f) {
    if (ST.transmissive == 0u) return 1.0;
    return clamp((f - params.lo) / (params.hi - params.lo), 0.0, 1.0);
}

// Node (i, j)'s row of the fine operator and right-hand side (v0).
void assemble(uint i, uint j) {
    uint nx = params.nx, ny = params.ny, n = j * nx + i;
    Uints start = Uints(ST.edge_start);
    Vec4s cross = Vec4s(ST.crossings);
    bool transmissive = ST.transmissive != 0u;
    float wx = ST.wx, wy = ST.wy, min_theta = ST.min_theta;
    float diag = 0.0, b = 0.0, cxv = 0.0, cyv = 0.0;
    for (uint dir = 0u; dir < 4u; dir++) {
        // East, west, north (row j - 1), south (row j + 1). `first`: this
        // node is the edge's first one, so its nearest crossing is the
        // smallest fraction.
        bool inside = dir == 0u ? i + 1u < nx : dir == 1u ? i > 0u : dir == 2u ? j > 0u : j + 1u < ny;
        if (!inside) continue;
        uint e = dir == 0u ? 2u * n : dir == 1u ? 2u * (n - 1u) : dir == 2u ? 2u * (n - nx) + 1u : 2u * n + 1u;
        bool first = dir == 0u || dir == 3u;
        float w = dir < 2u ? wx : wy;
        vec4 found = vec4(-1.0);
        for (uint k = start.v[e]; k < start.v[e + 1u]; k++) {
            vec4 c = cross.v[k];
            if (!transmissive || c.y > params.lo) {
                found = c;
                if (first) break;
            }
        }
        float closed = found.x >= 0.0 ? closed_share(found.y) : 0.0;
        if (closed > 0.0) {
            float theta = first ? found.x : 1.0 - found.x;
            float c = closed * w / max(theta, min_theta);
            diag += c;
            b += c * (first ? found.z : found.w);
        }
        float open = (1.0 - closed) * w;
        if (open > 0.0) {
            diag += open;
            if (dir == 0u) cxv = open;
            if (dir == 3u) cyv = open;
        }
    }
    Floats(params.diag).v[n] = diag;
    Floats(params.cx).v[n] = cxv;
    Floats(params.cy).v[n] = cyv;
    Floats(params.v0).v[n] = b;
}

// The coarser level's operator at aggregate (ic, jc): v0..v2 = diag, cx, cy.
void coarsen(uint ic, uint jc) {
    uint nx = params.nx, ny = params.ny;
    Floats D = Floats(params.diag), CX = Floats(params.cx), CY = Floats(params.cy);
    float d = 0.0, cxv = 0.0, cyv = 0.0;
    for (uint b = 0u; b < 2u; b++) {
        uint j = 2u * jc + b;
        if (j >= ny) continue;
        for (uint a = 0u; a < 2u; a++) {
            uint i = 2u * ic + a;
            if (i >= nx) continue;
            uint n = j * nx + i;
            d += D.v[n];
            if (i + 1u < nx) {
                if (a == 0u) d -= 2.0 * CX.v[n];
                else cxv += CX.v[n];
            }
            if (j + 1u < ny) {
                if (b == 0u) d -= 2.0 * CY.v[n];
                else cyv += CY.v[n];
            }
        }
    }
    uint k = jc * params.nxc + ic;
    Floats(params.v0).v[k] = d;
    Floats(params.v1).v[k] = cxv;
    Floats(params.v2).v[k] = cyv;
}

// Lane (ih, j): the node of row j and the sweep's colour at 2 ih or 2 ih + 1.
void sweep(uint ih, uint j) {
    uint nx = params.nx, ny = params.ny;
    uint i = 2u * ih + ((j + (params.flags & GRID_SWEEP_BLACK)) & 1u);
    if (i >= nx) return;
    uint n = j * nx + i;
    Floats X = Floats(params.v0), CX = Floats(params.cx), CY = Floats(params.cy);
    float s = Floats(params.v1).v[n];
    if ((params.flags & GRID_SWEEP_ZERO) == 0u) {
        bool prolong = (params.flags & GRID_SWEEP_PROLONG) != 0u;
        Floats XC = Floats(params.v2);
        uint nxc = params.nxc;
        float k = params.scale;
        if (i + 1u < nx) {
            float v = X.v[n + 1u];
            if (prolong) v += k * XC.v[(j / 2u) * nxc + (i + 1u) / 2u];
            s += CX.v[n] * v;
        }
        if (i > 0u) {
            float v = X.v[n - 1u];
            if (prolong) v += k * XC.v[(j / 2u) * nxc + (i - 1u) / 2u];
            s += CX.v[n - 1u] * v;
        }
        if (j + 1u < ny) {
            float v = X.v[n + nx];
            if (prolong) v += k * XC.v[((j + 1u) / 2u) * nxc + i / 2u];
            s += CY.v[n] * v;
        }
        if (j > 0u) {
            float v = X.v[n - nx];
            if (prolong) v += k * XC.v[((j - 1u) / 2u) * nxc + i / 2u];
            s += CY.v[n - nx] * v;
        }
    }
    float d = Floats(params.diag).v[n];
    // A node without couplings (only in degenerate grids) keeps its value.
    if (d > 0.0) X.v[n] = s / d;
    else if ((params.flags & GRID_SWEEP_FRESH) != 0u) X.v[n] = 0.0;
}

// The coarser level's b at aggregate (ic, jc) (v2): the residual b - A x
// (v1, v0) summed over the aggregate.
void restrict_residual(uint ic, uint jc) {
    uint nx = params.nx, ny = params.ny;
    Floats X = Floats(params.v0), B = Floats(params.v1);
    float s = 0.0;
    for (uint b = 0u; b < 2u; b++) {
        uint j = 2u * jc + b;
        if (j >= ny) continue;
        for (uint a = 0u; a < 2u; a++) {
            uint i = 2u * ic + a;
            if (i < nx) s += B.v[j * nx + i] - apply_at(X, i, j);
        }
    }
    Floats(params.v2).v[jc * params.nxc + ic] = s;
}

// The node value as the pixel quadrature sees it, beside a curve: the part
// of the node's cell beyond the nearest closed piece (clipped to the cell)
// takes that side's gray, for the share of the slice the piece is closed.
void cells(uint m) {
    uint n = Uints(ST.near_nodes).v[m];
    vec2 c = vec2(float(n % ST.nx), float(n / ST.nx));
    vec2 metric = vec2(1.0, ST.aspect);
    Uints start = Uints(ST.near_start), cand = Uints(ST.near_segments);
    Vec4s seg = Vec4s(ST.segments);
    float best = 1.0 / 0.0;
    vec2 bp = vec2(0.0), bd = vec2(0.0), bgray = vec2(0.0);
    float bfade = 0.0;
    for (uint k = start.v[m]; k < start.v[m + 1u]; k++) {
        uint s = cand.v[k];
        vec4 pq = seg.v[2u * s], fg = seg.v[2u * s + 1u];
        // The closed part at the slice's bottom.
        float t0 = 0.0, t1 = 1.0;
        if (ST.transmissive != 0u) {
            bool ca = fg.x > params.lo, cb = fg.y > params.lo;
            if (!ca && !cb) continue;
            if (ca && !cb) t1 = (fg.x - params.lo) / (fg.x - fg.y);
            if (!ca && cb) t0 = (params.lo - fg.x) / (fg.y - fg.x);
        }
        vec2 p = mix(pq.xy, pq.zw, t0), d = mix(pq.xy, pq.zw, t1) - p;
        vec2 dm = d * metric;
        float len2 = dot(dm, dm);
        if (len2 == 0.0) continue;
        float t = clamp(dot((c - p) * metric, dm) / len2, 0.0, 1.0);
        vec2 off = p + t * d - c;
        // The piece must reach into the cell.
        if (abs(off.x) > 0.5 || abs(off.y) > 0.5) continue;
        vec2 om = off * metric;
        float d2 = dot(om, om);
        if (d2 < best) {
            best = d2;
            bp = p;
            bd = d;
            bgray = fg.zw;
            bfade = mix(mix(fg.x, fg.y, t0), mix(fg.x, fg.y, t1), t);
        }
    }
    if (isinf(best)) return;
    float a = far_area(bp - c, bd);
    // y runs down in node units: the domain's left is where the cross
    // product is negative here.
    bool centre_left = bd.x * (c.y - bp.y) - bd.y * (c.x - bp.x) <= 0.0;
    float far_gray = centre_left ? bgray.y : bgray.x;
    Floats S = Floats(params.v1);
    float u = Floats(params.v0).v[n];
    S.v[n] += closed_share(bfade) * a * (far_gray - u);
}

void main() {
    if (skipped()) return;
    uint op = params.op;
    uint x = gl_GlobalInvocationID.x, y = gl_GlobalInvocationID.y;
    if (op == GRID_OP_CELLS) {
        // One lane a near node (a 1D op in groups of 256).
        uint m = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 256u + gl_LocalInvocationIndex;
        if (m < params.nx) cells(m);
        return;
    }
    // The rest: one lane a node (x, y) of the level, an aggregate of the
    // coarser one, a half row's node of a sweep, or a pixel.
    bool coarse = op == GRID_OP_COARSEN || op == GRID_OP_RESTRICT;
    uint w = coarse ? params.nxc : op == GRID_OP_SWEEP ? (params.nx + 1u) / 2u : params.nx;
    uint h = coarse ? params.nyc : params.ny;
    if (x >= w || y >= h) return;
    uint n = y * params.nx + x;
    switch (op) {
    case GRID_OP_ASSEMBLE:
        assemble(x, y);
        break;
    case GRID_OP_COARSEN:
        coarsen(x, y);
        break;
    case GRID_OP_SWEEP:
        sweep(x, y);
        break;
    case GRID_OP_RESTRICT:
        restrict_residual(x, y);
        break;
    case GRID_OP_UPDATE_P: {
        Floats P = Floats(params.v0), Z = Floats(params.v1);
        P.v[n] = (params.flags & GRID_UPDATE_P_INIT) != 0u ? Z.v[n] : Z.v[n] + SC.beta * P.v[n];
        break;
    }
    case GRID_OP_ACCUMULATE:
        Floats(params.v1).v[n] += Floats(params.v0).v[n];
        break;
    case GRID_OP_PIXELS: {
        // (x, y) a pixel of params.nx x params.ny.
        uint ss = ST.supersample, gx = ST.nx;
        Floats S = Floats(params.v0);
        float s = 0.0;
        for (uint b = 0u; b < ss; b++)
            for (uint a = 0u; a < ss; a++) s += S.v[(y * ss + b) * gx + x * ss + a];
        Floats(params.v1).v[n] = s * ST.pixel_norm;
        break;
    }
    }
}

// common.glsl — the one home of every struct the host shares (mirrored in
// src/shared.rs, checked by tests/it/layout.rs), the RNG and sampling helpers.
//
// Exactly one of FLOWMC_RQ / FLOWMC_BVH is defined by build.rs: the geometry
// query backend (ray queries, or a compute-shader BVH traversal).
#ifndef FLOWMC_COMMON_GLSL
#define FLOWMC_COMMON_GLSL

#if defined(FLOWMC_RQ) == defined(FLOWMC_BVH)
#error "build.rs defines exactly one of FLOWMC_RQ and FLOWMC_BVH"
#endif

#extension GL_EXT_scalar_block_layout : require

// ---- shared structs (std430 / scalar layout; no bare vec3) -----------------

// resolve.comp: accumulated (sum.rgb, sample count) per pixel -> mean * scale.
struct ResolveParams {
    uint width;
    uint height;
    float scale;       // multiplies the mean (exposure); 1 for plain averages
    uint flags;        // RESOLVE_FLAG_*
};
const uint RESOLVE_FLAG_CLAMP = 1u;   // clamp the result to [0, 1]

// rng_test.comp: writes rand_u32 for a block of (pixel, sample, dim).
struct RngTestParams {
    uint seed;
    uint pixel_count;
    uint samples;
    uint dims;
};

// Streamline segment for WoS distance queries (gpu::shared::Segment).
struct Segment {
    float ax;
    float ay;
    float bx;
    float by;
    float fade_a;      // fade f at a and b, linear in between
    float fade_b;
    uint line;         // streamline index
    uint id;           // what queries report: the input index
};

// Segment BVH node (gpu::shared::SegmentNode): both children's 2D boxes in
// the parent, 16-bit quantized in the scene frame: boxes.xy child 0 as
// (lo.x | lo.y << 16, hi.x | hi.y << 16), boxes.zw child 1. A child code
// (bvh::LEAF_BIT) with bit 31 clear is a node index; with it set, a leaf
// of segments [code & 0x0fffffff, + ((code >> 28) & 7)).
struct SegmentNode {
    uvec4 boxes;
    uvec2 children;
    uint _pad0;
    uint _pad1;
};

// What queries.glsl reads a segment scene through (gpu::shared): device
// addresses of its arrays, the capsule radius R every query is capped at
// (the rq structure is built for it; the bvh's entry grid answers it), the
// largest fade, and the bvh's quantization frame.
struct SegmentSceneHeader {
    uvec2 segments;     // Segment[]: input order (rq), leaf order (bvh)
    uvec2 nodes;        // SegmentNode[] (bvh)
    uvec2 entries;      // uvec4[] entry grid (bvh): 4 slots (node << 1 | child) per cell
    uvec2 lines;        // LineGray[] per streamline (Segment::line), may be empty
    uint segment_count;
    uint node_count;
    uint line_count;
    float radius;       // capsule radius R: the largest cap a WoS step uses
    vec4 frame;         // box coordinate q means frame.xy + q * frame.zw
    vec4 grid;          // entry grid origin xy, 1 / cell size xy
    uvec2 grid_dims;
    float entry_radius; // caps up to this start at the entry grid; 0: none
    float max_fade;     // the largest fade of any segment end: nothing is closed at h >= it
    uvec2 cell_offsets; // uint[cells + 1] (bvh): cell k's segments are cell_items[offsets[k] .. offsets[k + 1])
    uvec2 cell_items;   // uint[]: leaf-order positions of the segments within entry_radius of each cell
};

// The grays on the two sides of one streamline (diffusion curves, eq. 6).
struct LineGray {
    float left;        // cross(b - a, x - a) > 0
    float right;
};

// query_segments.comp / query_strips.comp (tests and `flowmc bench queries`).
struct SegmentQueryParams {
    uint count;        // number of queries
    float cap;         // ball radius R; 0 = uncapped (bvh only)
    uint mirrored;     // 1: Neumann image borders (distance to mirrored boundary too)
    uint _pad0;
    vec4 domain;       // xmin, ymin, xmax, ymax (mirrored queries)
};

// wos.comp: one batch of Walk-on-Spheres samples [s0, s1) for image rows
// [row0, row0 + rows) (gpu::shared::WosParams).
struct WosParams {
    uint width;
    uint height;
    uint row0;
    uint rows;
    uint s0;
    uint s1;
    uint seed;
    uint max_steps;    // step limit of one walk
    float epsilon;     // a walk ends this close to a closed boundary (domain units)
    float h_max;       // h ~ U[0, h_max); WOS_FLAG_OPAQUE: every curve point closed
    uint flags;        // WOS_FLAG_*
    float shrink;      // a step lands this much inside its ball (rounding never crosses a curve)
    vec4 domain;       // xmin, ymin, xmax, ymax; image row 0 at ymax
};
const uint WOS_FLAG_OPAQUE = 1u;   // [wos] transmissive = false
const uint WOS_FLAG_INDEPENDENT = 2u;   // [wos] sampler = "independent"
const uint WOS_FLAG_WRAP_X = 4u;   // periodic along x: walks wrap (else the Neumann mirror)
const uint WOS_FLAG_WRAP_Y = 8u;   // periodic along y

// wos_cache.comp: one dispatch of one stratum pass (mode WOS_CACHE_WALK:
// every pixel's walk at height h, its balls lent to the pixels within
// reach; WOS_CACHE_RESOLVE: each pixel's ratio into its round).
struct WosCacheParams {
    uint width;
    uint height;
    uint seed;
    uint max_steps;
    float epsilon;     // domain units
    float h;           // this pass's walk height; -1: every curve point closed
    float shrink;      // as in WosParams
    float reach;       // a ball lends to points within reach × its radius
    uint pass_index;   // round × strata + stratum: the random stream
    uint mode;         // WOS_CACHE_*
    uint strata;       // K: a round's value is the mean of K passes' ratios
    uint last;         // 1: this pass ends its round (resolve adds it to the sums)
    vec4 domain;       // xmin, ymin, xmax, ymax; image row 0 at ymax
    vec2 jitter;       // every pixel's point: its corner plus this (in pixels)
    uint flags;        // WOS_FLAG_WRAP_X/Y: periodic axes (walks wrap, pixels repeat)
    uint _pad1;
};
const uint WOS_CACHE_WALK = 0u;
const uint WOS_CACHE_RESOLVE = 1u;

// wos.comp's counters, added over a batch: walks, steps (64-bit as lo, hi),
// walks stopped by the step limit, and lane slots (steps the subgroups
// could have taken: max iterations of a subgroup times its live lanes).
struct WosCounters {
    uint walks;
    uint steps_lo;
    uint steps_hi;
    uint limited;
    uint slots_lo;
    uint slots_hi;
    uint next_item;    // the work counter lanes take pixels from
    uint _pad0;
};

// lic.comp: line integral convolution of rows [row0, row0 + rows)
// (gpu::shared::LicParams). Positions are in pixels, (0, 0) the top-left
// image corner; the field is given per pixel centre in pixel units.
struct LicParams {
    uint width;
    uint height;
    uint row0;
    uint rows;
    uint half_length;  // kernel half-length L: 2L + 1 samples one pixel apart
    uint flags;        // LIC_FLAG_*
    float min_speed;   // |v| below this (field units) stops a streamline: a critical point
    float max_speed;   // LIC_FLAG_SPEED: the value is scaled by |v| / max_speed at the pixel
    uvec2 field;       // vec2[] per pixel centre, pixel units, y down (a device address)
    uvec2 noise;       // float[] per pixel (a device address)
};
const uint LIC_FLAG_HANN = 1u;    // Hann kernel (else box)
const uint LIC_FLAG_SPEED = 2u;   // modulate by the velocity magnitude
const uint LIC_FLAG_RAMP = 4u;    // oriented: upstream samples only, weight (k + 1) / (L + 1)
const uint LIC_FLAG_WRAP_X = 8u;  // periodic along x: streamlines and lookups wrap
const uint LIC_FLAG_WRAP_Y = 16u; // periodic along y

// One segment of a strip (paper eq. 9–11) for the bvh backend's strip
// queries (gpu::shared::StripPrism): the vertical extrusion, 0 <= z <= height,
// of the quad a_j a_{j+1} b_{j+1} b_j, whose six triangles are those of
// geometry::strips (0, 1: the wall a_j a_{j+1}; 2 = (a_j, a_{j+1}, b_{j+1}),
// 3 = (a_j, b_{j+1}, b_j): the top; 4, 5: the wall b_j b_{j+1}).
struct StripPrism {
    vec4 a;            // a_j.xy, a_{j+1}.xy: the wall at s − n f w
    vec4 b;            // b_j.xy, b_{j+1}.xy: the wall at s + n f w
    float height;
    uint faces;        // bit k: triangle k kept (degenerate ones are dropped)
    uint id;           // the segment's index in geometry::strips order
    uint _pad0;
};
const uint STRIP_WALL_A = 3u;
const uint STRIP_TOP_0 = 4u;
const uint STRIP_TOP_1 = 8u;
const uint STRIP_WALL_B = 48u;

// The strips for pt.comp (gpu::shared::StripSceneHeader): rq: the triangles'
// unit normals (the TLAS is bound next); bvh: StripPrism[] in leaf order and
// the BVH over them.
struct StripSceneHeader {
    uvec2 prims;       // rq: vec4[] normal per triangle; bvh: StripPrism[] in leaf order
    uvec2 nodes;       // bvh: StripNode[]
    uint count;
    uint node_count;
    uint _pad0;
    uint _pad1;
    vec4 origin;       // bvh: the nodes' quantization frame: origin xyz
    vec4 quantum;      // and the size of a quantum in x, y, z
};

// A node of the strips' BVH (render::pathtrace::strip_nodes): both
// children's 3D boxes in 16-bit quanta of the header's frame, rounded
// outwards, so one load of eight words decides both. Child k's box: words
// 3k .. 3k + 2 of (boxes, rest.xy) as (lo.x | lo.y << 16, hi.x | hi.y << 16,
// lo.z | hi.z << 16); rest.zw: the children's codes (an interior node's
// index, or LEAF_BIT | count << 28 | first).
struct StripNode {
    uvec4 boxes;
    uvec4 rest;
};

// pt.comp: path tracing the strips (paper section 3.3) for samples [s0, s1)
// of rows [row0, row0 + rows) (gpu::shared::PtParams). Everything is in the
// rescaled frame: the film covers [-film.x, film.x] × [-film.y, film.y].
struct PtParams {
    uint width;
    uint height;
    uint row0;
    uint rows;
    uint s0;
    uint s1;
    uint seed;
    uint max_depth;    // Mitsuba's max_depth: 2 = direct light only
    uint rr_depth;     // Russian roulette from this depth on
    uint flags;        // PT_MATERIAL_* | PT_FLAG_*
    uint _pad0;
    uint _pad1;
    vec4 film;         // half width, half height, slab top, ground reflectance
    vec4 light;        // half width, half height, z, radiance
    vec4 material;     // alpha, eta (int/ext IOR), diffuse reflectance, specular reflectance
    vec4 plastic;      // specular sampling weight, internal reflectance, 1/eta², table size
    uvec2 table;       // float[] plastic external transmittance over cos θ (a device address)
    uvec2 _pad2;
};
const uint PT_MATERIAL_MASK = 3u;
const uint PT_MATERIAL_PLASTIC = 0u;    // Mitsuba roughplastic (GGX)
const uint PT_MATERIAL_CONDUCTOR = 1u;  // Mitsuba roughconductor, material "none" (F = 1)
const uint PT_MATERIAL_DIFFUSE = 2u;    // Lambertian
const uint PT_FLAG_AREA_SAMPLING = 4u;  // light samples uniform by area (else by solid angle)
const uint PT_FLAG_INDEPENDENT = 8u;    // independent random numbers (else Owen-scrambled Sobol')

// pt.comp's counters over a batch (64-bit ones as lo, hi words).
struct PtCounters {
    uint paths;
    uint rays_lo;      // closest-hit and shadow rays traced against the strips
    uint rays_hi;
    uint vertices_lo;  // surface interactions
    uint vertices_hi;
    uint _pad0;
    uint _pad1;
    uint next_item;    // the work counter lanes take pixels from
};

// bsdf_test.comp: one BSDF query per record (gpu::shared::BsdfTestParams).
struct BsdfTestParams {
    uint count;
    uint flags;        // PT_MATERIAL_*
    uint _pad0;
    uint _pad1;
    vec4 material;     // as PtParams.material
    vec4 plastic;      // as PtParams.plastic
    uvec2 table;       // as PtParams.table
    uvec2 _pad2;
};

// query_strips.comp: a batch of rays.
struct RayQueryParams {
    uint count;
    uint shadow;       // 1: any-hit (visibility) instead of closest hit
    uint _pad0;
    uint _pad1;
};

// grid.comp and grid_reduce.comp (method grid, src/render/grid/): one op
// of the grid solver a dispatch. Everything an op of a CG iteration reads
// is here (push constants are uniform: on lavapipe a load through a
// uniform address is still a gather per lane); arrays are device
// addresses of float[]; positions in node units (node (i, j) at (i, j),
// j down). The vectors v0..v3 by op:
//   SWEEP: x, b, coarse x        RESTRICT: x, b, coarse b
//   COARSEN: coarse diag, cx, cy COARSEST: x, b
//   APPLY: p, ap                 RESIDUAL: u, rhs, r
//   UPDATE_UR: u, p, r, ap       DOT: a, b (a.b)       UPDATE_P: p, z
//   ASSEMBLE: rhs                ACCUMULATE, CELLS: u, sum
//   PIXELS: sum, pixels
struct GridParams {
    uint op;           // GRID_OP_*
    uint flags;        // the op's GRID_* flags
    uint nx;           // the level's nodes (PIXELS: pixels; CELLS: near nodes; FINISH: partials)
    uint ny;
    uint nxc;          // the next coarser level's nodes
    uint nyc;
    float lo;          // the height slice [lo, hi) of the level being solved
    float hi;
    float scale;       // the coarse correction's factor
    uint _pad0;
    uint _pad1;
    uint _pad2;
    uvec2 diag;        // the level's operator: A x = diag x - couplings,
    uvec2 cx;          // cx to the east neighbour, cy to the south one
    uvec2 cy;
    uvec2 v0;
    uvec2 v1;
    uvec2 v2;
    uvec2 v3;
    uvec2 scalars;     // GridScalars
    uvec2 state;       // GridState
};
const uint GRID_OP_ASSEMBLE = 0u;    // the fine operator and right-hand side of slice [lo, hi)
const uint GRID_OP_COARSEN = 1u;     // the coarser level's operator (Galerkin, 2 x 2 aggregates)
const uint GRID_OP_SWEEP = 2u;       // a red-black Gauss-Seidel half sweep
const uint GRID_OP_RESTRICT = 3u;    // the coarser level's b: the residual summed over each aggregate
const uint GRID_OP_COARSEST = 4u;    // the coarsest level solved by sweeps, one workgroup
const uint GRID_OP_DOT = 5u;         // partial sums of a.b
const uint GRID_OP_FINISH = 6u;      // the partial sums added, a CG scalar updated
const uint GRID_OP_RESIDUAL = 7u;    // r = rhs - A u, partial sums of r.r
const uint GRID_OP_APPLY = 8u;       // ap = A p, partial sums of p.ap
const uint GRID_OP_UPDATE_UR = 9u;   // u += alpha p, r -= alpha ap, partial sums of r.r
const uint GRID_OP_UPDATE_P = 10u;   // p = z + beta p
const uint GRID_OP_ACCUMULATE = 11u; // sum += u
const uint GRID_OP_CELLS = 12u;      // sum += the anti-aliasing of the nodes beside a curve
const uint GRID_OP_PIXELS = 13u;     // the box filter of each pixel's nodes
const uint GRID_SWEEP_BLACK = 1u;    // the nodes with i + j odd (else even)
const uint GRID_SWEEP_ZERO = 2u;     // neighbours count as 0 (the first sweep of a V-cycle)
const uint GRID_SWEEP_FRESH = 4u;    // this colour's old values are garbage
const uint GRID_SWEEP_PROLONG = 8u;  // the other colour still lacks the coarse correction
const uint GRID_ALWAYS = 16u;        // run even when the level is done (its first ops)
const uint GRID_FINISH_BB = 0u;      // bb; starts the level's CG
const uint GRID_FINISH_REL = 1u;     // rr, rel, done, one iteration more
const uint GRID_FINISH_REL0 = 2u;    // rr, rel, done (the initial residual)
const uint GRID_FINISH_RZ = 3u;      // rz
const uint GRID_FINISH_ALPHA = 4u;   // pap, alpha (done where pap <= 0)
const uint GRID_FINISH_BETA = 5u;    // beta = rz' / rz, rz = rz'
const uint GRID_FINISH_MASK = 15u;   // the FINISH flavour among the flags
const uint GRID_UPDATE_P_INIT = 1u;  // GRID_OP_UPDATE_P: p = z

// What the once-a-level ops of the grid solver read (and FINISH's limits).
struct GridState {
    uint nx;           // fine nodes
    uint ny;
    uint width;        // pixels
    uint height;
    uint supersample;  // nodes a pixel side
    uint partials;     // workgroups of the reduction ops
    uint max_iterations;
    uint transmissive; // 0: every crossing closed, shares 1
    float wx;          // 5-point weights (rows scaled by hx hy)
    float wy;
    float aspect;      // hy / hx: node units to a metric
    float tolerance;   // CG stops at |r| <= tolerance |rhs|
    float min_theta;
    float pixel_norm;  // 1 / (levels supersample^2)
    uint _pad0;
    uint _pad1;
    uvec2 partial;     // float[partials]
    uvec2 edge_start;  // uint[2 nodes + 1]: crossings of edge e (2n: east of n, 2n + 1: south of n)
    uvec2 crossings;   // vec4[]: (fraction from the edge's first node, fade, gray on its side, gray beyond)
    uvec2 segments;    // vec4[2 segments]: (p, q), (fade p, fade q, left gray, right gray)
    uvec2 near_nodes;  // uint[near nodes]
    uvec2 near_start;  // uint[near nodes + 1]: candidate segments of near node m
    uvec2 near_segments; // uint[]
    uvec2 _pad2;
};

// CG's scalars of the level being solved.
struct GridScalars {
    float bb;
    float rz;
    float pap;
    float alpha;
    float beta;
    float rr;
    float rel;
    uint done;         // 1: converged, stalled or out of iterations
    uint iterations;
    uint _pad0;
    uint _pad1;
    uint _pad2;
};

// A 64-bit add as two words (each add wraps the low word at most once).
#define ADD64(LO, HI, V) { uint v_ = (V); uint old_ = atomicAdd(LO, v_); if (old_ + v_ < old_) atomicAdd(HI, 1u); }

// ---- dispatch ------------------------------------------------------------------
// The pixel of work item k of a batch that starts at row0 of a width-pixel
// image (wos.comp, pt.comp): 8×8 tiles of the batch's rows in row order, so
// the lanes of a subgroup work on nearby pixels.
uvec2 item_pixel(uint k, uint width, uint row0) {
    uint tiles_x = (width + 7u) / 8u;
    uint t = k >> 6, w = k & 63u;
    return uvec2((t % tiles_x) * 8u + (w & 7u), row0 + (t / tiles_x) * 8u + (w >> 3));
}

// 1D index of a dispatch folded into y past 65535 groups (gpu::groups_1d).
uint linear_invocation(uint local_size) {
    return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * local_size;
}

// ---- random numbers ----------------------------------------------------------
// Counter-based: every number is a hash of (seed, pixel, sample index,
// dimension), never state carried between batches, so a render split into
// batches, resumed or sharded gives the same image bit for bit (docs/architecture.md).
// pcg4d: Jarzynski & Olano, "Hash Functions for GPU Rendering", JCGT 2020.
// Mirrored exactly by src/rng.rs.
uvec4 pcg4d(uvec4 v) {
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.w; v.y += v.z * v.x; v.z += v.x * v.y; v.w += v.y * v.z;
    v ^= v >> 16u;
    v.x += v.y * v.w; v.y += v.z * v.x; v.z += v.x * v.y; v.w += v.y * v.z;
    return v;
}

// Four independent 32-bit words for dimensions 4*block .. 4*block+3.
uvec4 rand_u32x4(uint seed, uint pixel, uint sample_index, uint block) {
    // Fold the seed into the block word first so that seeds never alias
    // (pixel, sample) pairs of another seed.
    uvec4 key = uvec4(pixel, sample_index, block, seed);
    return pcg4d(pcg4d(key) ^ uvec4(seed, block, 0x9e3779b9u, 0x85ebca6bu));
}

// Uniform float in [0, 1) with 24 bits of randomness.
float u32_to_unit(uint x) { return float(x >> 8u) * (1.0 / 16777216.0); }

vec4 rand4(uint seed, uint pixel, uint sample_index, uint block) {
    uvec4 r = rand_u32x4(seed, pixel, sample_index, block);
    return vec4(u32_to_unit(r.x), u32_to_unit(r.y), u32_to_unit(r.z), u32_to_unit(r.w));
}

#endif

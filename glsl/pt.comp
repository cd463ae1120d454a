// pt.comp — path tracing the extruded strips (paper section 3.3, eq. 9–11),
// one batch: samples [s0, s1) of image rows [row0, row0 + rows). The scene is
// the one geometry::strips and export::mitsuba describe: strips (triangles,
// one-sided materials) in the slab 0 ≤ z ≤ slab top; the ground z = 0
// (Lambertian, unbounded) and the light (a rectangle at z = light.z facing
// down, black) are analytic, not in the acceleration structure, and every
// ray is traced against the strips only inside the slab. The camera is
// orthographic, straight down, its film covering the domain (row 0 at +y).
//
// Unidirectional path tracing as Mitsuba's `path` integrator does it (so the
// two agree in expectation, path lengths included): emission where a ray
// hits the light, next-event estimation at every vertex that may still
// scatter (depth + 1 < max_depth), both weighted by the power heuristic,
// Russian roulette from rr_depth on with q = min(throughput, 0.95). Light
// samples are uniform in solid angle (Ureña et al. 2013), or by area as
// Mitsuba's with PT_FLAG_AREA_SAMPLING.
//
// As in wos.comp, a lane runs its pixel's samples back to back, one path
// vertex a loop iteration, takes pixels from a batch-wide counter, and adds
// samples in sample order: any batch split gives the same sums bit for bit.
#version 460
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#define QUERY_STRIP_BINDING 0
#include "queries.glsl"
#include "pt_bsdf.glsl"
#include "sobol.glsl"

layout(local_size_x = 64) in;

#define ACCUM_BINDING 2
#include "accum.glsl"
layout(std430, binding = 4) restrict buffer Counters { PtCounters counters; };
layout(scalar, push_constant) uniform Push { PtParams params; };

// Spawned rays start (1 + max |x_i|) · RAY_EPSILON off their surface along
// its normal, as Mitsuba's spawn_ray does: with a tenth of that offset,
// grazing rays from walls met the neighbouring segment's wall and the
// 512² strip scene came out 0.08% darker than Mitsuba's (0.02% brighter
// with it, within the noise).
const float RAY_EPSILON = 8.940697e-5;   // 2^-24 · 1500
const float OFFSET = 2e-5;               // the camera ray above the slab
const float FAR = 1e4;

const uint KIND_NONE = 0u;
const uint KIND_GROUND = 1u;
const uint KIND_STRIP = 2u;
const uint KIND_LIGHT = 3u;

struct Hit {
    uint kind;
    float t;
    vec3 n;      // unit geometric normal (surfaces)
};

uint rays = 0u;

// The first thing along the ray: a strip (inside the slab), the ground, or
// the light; nothing above the light or beside it.
Hit intersect(vec3 org, vec3 dir) {
    Hit hit = Hit(KIND_NONE, FAR, vec3(0.0, 0.0, 1.0));
    // The part of the ray inside the slab 0 <= z <= top.
    float top = params.film.z;
    float t0 = 0.0, t1 = FAR;
    if (dir.z < 0.0) {
        t0 = max(0.0, (org.z - top) / -dir.z);
        t1 = org.z / -dir.z;
    } else if (dir.z > 0.0) {
        t1 = (top - org.z) / dir.z;
    } else if (org.z > top) {
        t1 = 0.0;
    }
    if (t1 > t0) {
        ++rays;
        StripHit sh = trace_strips(org, dir, t0, t1, false);
        if (sh.hit) {
            hit.kind = KIND_STRIP;
            hit.t = sh.t;
            hit.n = sh.n;
            return hit;
        }
    }
    if (dir.z < 0.0) {
        hit.kind = KIND_GROUND;
        hit.t = -org.z / dir.z;
    } else if (dir.z > 0.0) {
        float t = (params.light.z - org.z) / dir.z;
        vec2 q = org.xy + t * dir.xy;
        if (abs(q.x) <= params.light.x && abs(q.y) <= params.light.y) {
            hit.kind = KIND_LIGHT;
            hit.t = t;
        }
    }
    return hit;
}

// True where nothing blocks the segment from org along dir to distance t
// (only the strips can: the light is above them all).
bool visible(vec3 org, vec3 dir, float t) {
    float top = params.film.z;
    if (dir.z <= 0.0 || org.z > top) return true;
    float t_slab = min(t, (top - org.z) / dir.z);
    ++rays;
    return !trace_strips(org, dir, 0.0, t_slab, true).hit;
}

// ---- the light -------------------------------------------------------------------
// The rectangle [-lx, lx] × [-ly, ly] at z = lz, seen from x below it.
struct LightSample {
    vec3 dir;
    float dist;
    float pdf;   // solid angle; 0: none
};

float light_area() { return 4.0 * params.light.x * params.light.y; }

// Ureña, Fajardo & King 2013, "An Area-Preserving Parametrization for
// Spherical Rectangles": the solid angle S of the rectangle from x, and a
// point uniform in it.
struct SphQuad {
    float x0, y0, x1, y1, z0, b0, b1, k, s;
};

SphQuad sph_quad(vec3 x) {
    // Local frame: the rectangle's edges along +x and +y, z0 = −(height above x).
    SphQuad q;
    q.x0 = -params.light.x - x.x;
    q.x1 = params.light.x - x.x;
    q.y0 = -params.light.y - x.y;
    q.y1 = params.light.y - x.y;
    q.z0 = -(params.light.z - x.z);
    vec3 v00 = vec3(q.x0, q.y0, q.z0), v01 = vec3(q.x0, q.y1, q.z0);
    vec3 v10 = vec3(q.x1, q.y0, q.z0), v11 = vec3(q.x1, q.y1, q.z0);
    vec3 n0 = normalize(cross(v00, v10)), n1 = normalize(cross(v10, v11));
    vec3 n2 = normalize(cross(v11, v01)), n3 = normalize(cross(v01, v00));
    float g0 = acos(clamp(-dot(n0, n1), -1.0, 1.0)), g1 = acos(clamp(-dot(n1, n2), -1.0, 1.0));
    float g2 = acos(clamp(-dot(n2, n3), -1.0, 1.0)), g3 = acos(clamp(-dot(n3, n0), -1.0, 1.0));
    q.b0 = n0.z;
    q.b1 = n2.z;
    q.k = 2.0 * PI - g2 - g3;
    q.s = g0 + g1 - q.k;
    return q;
}

// The density sample_light gives direction dir (which hits the light at dist).
float light_pdf(vec3 x, vec3 dir, float dist) {
    if ((params.flags & PT_FLAG_AREA_SAMPLING) != 0u) return dist * dist / (light_area() * dir.z);
    SphQuad q = sph_quad(x);
    return q.s > 0.0 ? 1.0 / q.s : 0.0;
}

LightSample sample_light(vec3 x, vec2 u) {
    LightSample ls = LightSample(vec3(0.0, 0.0, 1.0), 0.0, 0.0);
    vec3 y;
    if ((params.flags & PT_FLAG_AREA_SAMPLING) != 0u) {
        y = vec3((2.0 * u.x - 1.0) * params.light.x, (2.0 * u.y - 1.0) * params.light.y, params.light.z);
    } else {
        SphQuad q = sph_quad(x);
        if (!(q.s > 0.0)) return ls;
        float au = u.x * q.s + q.k;
        float fu = (cos(au) * q.b0 - q.b1) / sin(au);
        float cu = clamp((fu >= 0.0 ? 1.0 : -1.0) * inversesqrt(fu * fu + q.b0 * q.b0), -1.0, 1.0);
        float xu = clamp(-(cu * q.z0) * inversesqrt(max(1e-20, 1.0 - cu * cu)), q.x0, q.x1);
        float d = sqrt(xu * xu + q.z0 * q.z0);
        float h0 = q.y0 / sqrt(d * d + q.y0 * q.y0), h1 = q.y1 / sqrt(d * d + q.y1 * q.y1);
        float hv = h0 + u.y * (h1 - h0);
        float yv = hv * hv < 1.0 - 1e-6 ? hv * d / sqrt(1.0 - hv * hv) : q.y1;
        y = x + vec3(xu, clamp(yv, q.y0, q.y1), -q.z0);
    }
    vec3 d = y - x;
    ls.dist = length(d);
    ls.dir = d / ls.dist;
    if (ls.dir.z <= 0.0) return ls;
    ls.pdf = light_pdf(x, ls.dir, ls.dist);
    return ls;
}

float power_heuristic(float a, float b) {
    float a2 = a * a, b2 = b * b;
    float w = a2 / (a2 + b2);
    return isinf(a2) ? 1.0 : (isnan(w) ? 0.0 : w);
}

// Pair k of sample s of the pixel (see the header).
vec2 pair(uint pixel, uint s, uint k) {
    if ((params.flags & PT_FLAG_INDEPENDENT) != 0u) {
        vec4 r = rand4(params.seed, pixel, s, k >> 1);
        return (k & 1u) == 0u ? r.xy : r.zw;
    }
    return sobol_pair(params.seed, pixel, s, k);
}

void main() {
    uint tiles_x = (params.width + 7u) / 8u, tiles_y = (params.rows + 7u) / 8u;
    uint items = tiles_x * tiles_y * 64u;
    uint row_end = min(params.height, params.row0 + params.rows);

    Material ground = Material(PT_MATERIAL_DIFFUSE, 1.0, 1.0, params.film.w, 0.0, 0.0, 0.0, 1.0, 2u, FloatArray(params.table));
    Material lines = Material(params.flags & PT_MATERIAL_MASK, params.material.x, params.material.y,
                              params.material.z, params.material.w, params.plastic.x, params.plastic.y,
                              params.plastic.z, uint(params.plastic.w), FloatArray(params.table));
    float radiance = params.light.w;

    uint paths = 0u, vertices = 0u;
    uvec2 px = uvec2(0u);
    uint pixel = 0u, s = params.s1;
    vec4 acc = vec4(0.0);
    float acc2 = 0.0;
    bool start = true;
    // The path: ray, throughput, radiance so far, depth, the last BSDF
    // sample's density (0: the camera ray, which no light sample competes with).
    vec3 org = vec3(0.0), dir = vec3(0.0, 0.0, -1.0);
    float thr = 1.0, value = 0.0, pdf_prev = 0.0;
    uint depth = 0u;
    while (true) {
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
            // Pair 0: the position in the pixel (a box filter).
            vec2 r0 = pair(pixel, s, 0u);
            vec2 film = params.film.xy;
            org = vec3(-film.x + (float(px.x) + r0.x) * 2.0 * film.x / float(params.width),
                       film.y - (float(px.y) + r0.y) * 2.0 * film.y / float(params.height),
                       params.film.z + OFFSET);
            dir = vec3(0.0, 0.0, -1.0);
            thr = 1.0;
            value = 0.0;
            pdf_prev = 0.0;
            depth = 0u;
            start = false;
        }
        Hit hit = intersect(org, dir);
        bool done = true;
        if (hit.kind == KIND_LIGHT) {
            float w = pdf_prev > 0.0 ? power_heuristic(pdf_prev, light_pdf(org, dir, hit.t)) : 1.0;
            value += thr * radiance * w;
        } else if (hit.kind != KIND_NONE && depth + 1u < params.max_depth) {
            vec3 x = org + hit.t * dir;
            vec3 n = hit.n;
            if (hit.kind == KIND_GROUND) x.z = 0.0;
            vec3 wi_world = -dir;
            // One-sided materials: a back face ends the path (black), as in Mitsuba.
            if (dot(n, wi_world) > 0.0) {
                ++vertices;
                Material mat = hit.kind == KIND_GROUND ? ground : lines;
                vec3 tu, tv;
                frame_of(n, tu, tv);
                vec3 wi = vec3(dot(wi_world, tu), dot(wi_world, tv), dot(wi_world, n));
                vec3 ax = abs(x);
                vec3 xo = x + (1.0 + max(ax.x, max(ax.y, ax.z))) * RAY_EPSILON * n;
                // Pairs 1 + 3 depth: the light sample; 2 + 3 depth: the
                // BSDF direction; 3 + 3 depth: the lobe and the roulette.
                vec2 rl = pair(pixel, s, 1u + 3u * depth);
                vec2 rd = pair(pixel, s, 2u + 3u * depth);
                vec2 rr = pair(pixel, s, 3u + 3u * depth);
                LightSample ls = sample_light(xo, rl);
                if (ls.pdf > 0.0) {
                    vec3 wl = vec3(dot(ls.dir, tu), dot(ls.dir, tv), dot(ls.dir, n));
                    float f = bsdf_eval(mat, wi, wl);
                    if (f > 0.0 && visible(xo, ls.dir, ls.dist)) {
                        value += thr * f * radiance / ls.pdf * power_heuristic(ls.pdf, bsdf_pdf(mat, wi, wl));
                    }
                }
                BsdfSample bs = bsdf_sample(mat, wi, vec3(rr.x, rd));
                if (bs.pdf > 0.0) {
                    thr *= bs.weight;
                    pdf_prev = bs.pdf;
                    dir = normalize(bs.wo.x * tu + bs.wo.y * tv + bs.wo.z * n);
                    org = xo;
                    ++depth;
                    bool alive = thr > 0.0;
                    if (depth >= params.rr_depth) {
                        float q = min(thr, 0.95);
                        alive = alive && rr.y < q;
                        thr /= q;
                    }
                    done = !alive;
                }
            }
        }
        if (done) {
            acc += vec4(value, value, value, 1.0);
            acc2 += value * value;
            ++paths;
            ++s;
            start = true;
            if (s >= params.s1) {
                accum[pixel] = acc;
                accum2[pixel] = acc2;
            }
        }
    }
    uint sp = subgroupAdd(paths), sr = subgroupAdd(rays), sv = subgroupAdd(vertices);
    if (subgroupElect()) {
        atomicAdd(counters.paths, sp);
        ADD64(counters.rays_lo, counters.rays_hi, sr)
        ADD64(counters.vertices_lo, counters.vertices_hi, sv)
    }
}

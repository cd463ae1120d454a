// pt_bsdf.glsl — the path tracer's materials, as Mitsuba 3 defines them, so
// that a Mitsuba render of the exported scene has the same expectation
// (src/render/pathtrace.rs holds the host half: the plastic's tables):
//   roughplastic: a GGX-coated diffuse base (Mitsuba's roughplastic.cpp,
//     nonlinear = false): specular F·D·G/(4 cos θi) plus the base's
//     ρd/(1 − Fdr) · T(θi) T(θo) cos θo / (π η²), T the tabulated external
//     transmittance of the rough interface, Fdr its internal reflectance;
//     the two lobes sampled in proportion to (1 − T(θi))·w and T(θi)·(1 − w);
//   roughconductor with material "none": F = 1, GGX;
//   diffuse: Lambertian.
// All one-sided (zero where either direction is below the surface), in the
// local frame (n = +z); values include the cosine of the outgoing direction.
#ifndef FLOWMC_PT_BSDF_GLSL
#define FLOWMC_PT_BSDF_GLSL

const float PI = 3.14159265358979323846;
const float INV_PI = 0.31830988618379067154;

layout(buffer_reference, std430, buffer_reference_align = 4) readonly restrict buffer FloatArray { float v[]; };

// ---- GGX (isotropic), Walter et al. 2007; visible normals, Heitz 2018 -----
float ggx_d(vec3 m, float a) {
    if (m.z <= 0.0) return 0.0;
    float a2 = a * a;
    float c2 = m.z * m.z;
    float den = c2 * (a2 - 1.0) + 1.0;
    return a2 / (PI * den * den);
}

// Smith's masking of direction v by microfacet m.
float ggx_g1(vec3 v, vec3 m, float a) {
    if (dot(v, m) * v.z <= 0.0) return 0.0;
    float c2 = v.z * v.z;
    float t2 = max(0.0, 1.0 - c2) / c2;
    return 2.0 / (1.0 + sqrt(1.0 + a * a * t2));
}

// A microfacet normal from the normals visible from wi (wi.z > 0).
vec3 ggx_sample_visible(vec3 wi, float a, vec2 u) {
    vec3 vh = normalize(vec3(a * wi.x, a * wi.y, wi.z));
    float lensq = vh.x * vh.x + vh.y * vh.y;
    vec3 t1 = lensq > 0.0 ? vec3(-vh.y, vh.x, 0.0) * inversesqrt(lensq) : vec3(1.0, 0.0, 0.0);
    vec3 t2 = cross(vh, t1);
    float r = sqrt(u.x);
    float phi = 2.0 * PI * u.y;
    float p1 = r * cos(phi);
    float p2 = r * sin(phi);
    float s = 0.5 * (1.0 + vh.z);
    p2 = (1.0 - s) * sqrt(max(0.0, 1.0 - p1 * p1)) + s * p2;
    vec3 nh = p1 * t1 + p2 * t2 + sqrt(max(0.0, 1.0 - p1 * p1 - p2 * p2)) * vh;
    return normalize(vec3(a * nh.x, a * nh.y, max(1e-7, nh.z)));
}

// Density of wo = reflect(wi, m) with m from ggx_sample_visible.
float ggx_reflect_pdf(vec3 wi, vec3 h, float a) {
    return ggx_d(h, a) * ggx_g1(wi, h, a) / (4.0 * wi.z);
}

// Unpolarized Fresnel reflectance of a dielectric interface, eta = η_t/η_i
// for cos_i > 0 (Mitsuba's fresnel()).
float fresnel_dielectric(float cos_i, float eta) {
    float inv = cos_i >= 0.0 ? 1.0 / eta : eta;
    float sin_t2 = (1.0 - cos_i * cos_i) * inv * inv;
    if (sin_t2 >= 1.0) return 1.0;
    float ci = abs(cos_i);
    float ct = sqrt(1.0 - sin_t2);
    float rs = (ci - ct / inv) / (ci + ct / inv);
    float rp = (ci / inv - ct) / (ci / inv + ct);
    return 0.5 * (rs * rs + rp * rp);
}

// ---- materials ---------------------------------------------------------------
struct Material {
    uint kind;        // PT_MATERIAL_*
    float alpha;
    float eta;
    float diffuse;    // diffuse reflectance
    float specular;   // specular reflectance
    float spec_weight;
    float internal;   // the plastic's internal reflectance Fdr
    float inv_eta2;
    uint table_size;
    FloatArray table; // external transmittance at cos θ = k / (size − 1)
};

// Mitsuba's lerp_gather: linear interpolation of a table over [0, 1].
float plastic_transmittance(Material mat, float cos_t) {
    float x = clamp(cos_t, 0.0, 1.0) * float(mat.table_size - 1u);
    uint i = min(uint(x), mat.table_size - 2u);
    float v0 = mat.table.v[i], v1 = mat.table.v[i + 1u];
    return mix(v0, v1, x - float(i));
}

// f(wi, wo) · cos θo.
float bsdf_eval(Material mat, vec3 wi, vec3 wo) {
    if (wi.z <= 0.0 || wo.z <= 0.0) return 0.0;
    if (mat.kind == PT_MATERIAL_DIFFUSE) return mat.diffuse * INV_PI * wo.z;
    vec3 h = normalize(wi + wo);
    float g = ggx_g1(wi, h, mat.alpha) * ggx_g1(wo, h, mat.alpha);
    float spec = ggx_d(h, mat.alpha) * g / (4.0 * wi.z) * mat.specular;
    if (mat.kind == PT_MATERIAL_CONDUCTOR) return spec;
    spec *= fresnel_dielectric(dot(wi, h), mat.eta);
    float ti = plastic_transmittance(mat, wi.z), to = plastic_transmittance(mat, wo.z);
    float diff = mat.diffuse / (1.0 - mat.internal);
    return spec + diff * INV_PI * mat.inv_eta2 * wo.z * ti * to;
}

// The plastic's probability of sampling its specular lobe.
float plastic_spec_prob(Material mat, float cos_i) {
    float ti = plastic_transmittance(mat, cos_i);
    float ps = (1.0 - ti) * mat.spec_weight;
    float pd = ti * (1.0 - mat.spec_weight);
    return ps / (ps + pd);
}

// The solid-angle density of bsdf_sample's wo.
float bsdf_pdf(Material mat, vec3 wi, vec3 wo) {
    if (wi.z <= 0.0 || wo.z <= 0.0) return 0.0;
    float diffuse_pdf = wo.z * INV_PI;
    if (mat.kind == PT_MATERIAL_DIFFUSE) return diffuse_pdf;
    float spec_pdf = ggx_reflect_pdf(wi, normalize(wi + wo), mat.alpha);
    if (mat.kind == PT_MATERIAL_CONDUCTOR) return spec_pdf;
    float ps = plastic_spec_prob(mat, wi.z);
    return ps * spec_pdf + (1.0 - ps) * diffuse_pdf;
}

vec3 cosine_hemisphere(vec2 u) {
    float r = sqrt(u.x), phi = 2.0 * PI * u.y;
    return vec3(r * cos(phi), r * sin(phi), sqrt(max(0.0, 1.0 - u.x)));
}

struct BsdfSample {
    vec3 wo;
    float pdf;     // 0: no sample (the path ends)
    float weight;  // f · cos θo / pdf
};

// u.x picks the lobe, u.yz the direction.
BsdfSample bsdf_sample(Material mat, vec3 wi, vec3 u) {
    BsdfSample s = BsdfSample(vec3(0.0, 0.0, 1.0), 0.0, 0.0);
    if (wi.z <= 0.0) return s;
    bool spec;
    if (mat.kind == PT_MATERIAL_DIFFUSE) spec = false;
    else if (mat.kind == PT_MATERIAL_CONDUCTOR) spec = true;
    else spec = u.x < plastic_spec_prob(mat, wi.z);
    if (spec) {
        vec3 m = ggx_sample_visible(wi, mat.alpha, u.yz);
        s.wo = reflect(-wi, m);
    } else {
        s.wo = cosine_hemisphere(u.yz);
    }
    if (s.wo.z <= 0.0) return s;
    s.pdf = bsdf_pdf(mat, wi, s.wo);
    s.weight = s.pdf > 0.0 ? bsdf_eval(mat, wi, s.wo) / s.pdf : 0.0;
    if (s.weight == 0.0) s.pdf = 0.0;
    return s;
}

// A right-handed frame (t, b, n) about unit n (Duff et al. 2017).
void frame_of(vec3 n, out vec3 t, out vec3 b) {
    float sgn = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sgn + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + sgn * n.x * n.x * a, sgn * c, -sgn * n.x);
    b = vec3(c, sgn + n.y * n.y * a, -n.y);
}

#endif

// bsdf_test.comp — runs pt_bsdf.glsl's sample, eval and pdf on given inputs
// so that tests/it/pt.rs can check the GPU code itself (chi-square of sampled
// directions against the pdf, white furnace, reciprocity).
// Per record:
//   in[3i] = wi, in[3i + 1] = wo, in[3i + 2] = u (xyz);
//   out[2i] = (sampled wo, its pdf), out[2i + 1] = (weight, f(wi, wo)·cos,
//   pdf(wi, wo), f(wo, wi)·cos).
#version 460
#include "common.glsl"
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require
#include "pt_bsdf.glsl"

layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer In { vec4 inputs[]; };
layout(std430, binding = 1) writeonly buffer Out { vec4 outputs[]; };
layout(scalar, push_constant) uniform Push { BsdfTestParams params; };

void main() {
    uint i = linear_invocation(64u);
    if (i >= params.count) return;
    Material mat = Material(params.flags & PT_MATERIAL_MASK, params.material.x, params.material.y,
                            params.material.z, params.material.w, params.plastic.x, params.plastic.y,
                            params.plastic.z, uint(params.plastic.w), FloatArray(params.table));
    vec3 wi = inputs[3u * i].xyz, wo = inputs[3u * i + 1u].xyz, u = inputs[3u * i + 2u].xyz;
    BsdfSample s = bsdf_sample(mat, wi, u);
    outputs[2u * i] = vec4(s.wo, s.pdf);
    outputs[2u * i + 1u] = vec4(s.weight, bsdf_eval(mat, wi, wo), bsdf_pdf(mat, wi, wo), bsdf_eval(mat, wo, wi));
}

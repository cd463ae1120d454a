// The accumulator a sampling pass adds to (render/accumulate.rs): per pixel
// the sums of r, g, b and the sample count in w, and the sum of squares of
// the gray value. One declaration for every pass; the including shader
// defines ACCUM_BINDING, the first of the two bindings.
#ifndef ACCUM_BINDING
#error "define ACCUM_BINDING before including accum.glsl"
#endif
layout(std430, binding = ACCUM_BINDING) restrict buffer Accum { vec4 accum[]; };
layout(std430, binding = ACCUM_BINDING + 1) restrict buffer Accum2 { float accum2[]; };

// wos.glsl — what wos.comp and wos_cache.comp share: the Neumann border
// as a mirror and the gray a walk ends with. Include after queries.glsl
// and the LineGrayArray declaration.
#ifndef FLOWMC_WOS_GLSL
#define FLOWMC_WOS_GLSL

const float TAU = 6.28318530717958647692;

// Folds a coordinate back into [lo, hi] (the Neumann border as a mirror;
// more than one fold only when a ball is wider than the image).
float fold(float x, float lo, float hi) {
    float w = hi - lo;
    float t = mod(x - lo, 2.0 * w);
    return lo + (t > w ? 2.0 * w - t : t);
}

// Wraps a coordinate into [lo, hi) (a periodic axis).
float wrap_into(float x, float lo, float hi) {
    float w = hi - lo;
    float t = lo + (x - lo) - w * floor((x - lo) / w);
    return t >= hi ? lo : t;
}

// The point a step lands on, back in the domain: wrapped along periodic
// axes (WOS_FLAG_WRAP_X/Y), mirrored at the Neumann borders elsewhere.
vec2 into_domain(vec2 p, vec4 dom, uint flags) {
    return vec2((flags & WOS_FLAG_WRAP_X) != 0u ? wrap_into(p.x, dom.x, dom.z) : fold(p.x, dom.x, dom.z),
                (flags & WOS_FLAG_WRAP_Y) != 0u ? wrap_into(p.y, dom.y, dom.w) : fold(p.y, dom.y, dom.w));
}

// The gray a walk takes where it ends: the side it stands on.
float side_gray(SegmentHit hit) {
    if (hit.line >= q_seg.line_count) return 0.0;
    LineGray g = LineGrayArray(q_seg.lines).v[hit.line];
    return hit.left ? g.left : g.right;
}

#endif

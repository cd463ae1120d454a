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

// The gray a walk takes where it ends: the side it stands on.
float side_gray(SegmentHit hit) {
    if (hit.line >= q_seg.line_count) return 0.0;
    LineGray g = LineGrayArray(q_seg.lines).v[hit.line];
    return hit.left ? g.left : g.right;
}

#endif

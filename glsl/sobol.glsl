// sobol.glsl — Owen-scrambled Sobol' points, padded by dimension pairs, for
// the path tracer (Burley 2020, "Practical Hash-based Owen Scrambling",
// JCGT 9(4)): pair k of sample s in a pixel is the 2D Sobol' point (van der
// Corput and Sobol' dimension 2, a (0,2)-sequence) of a shuffled index,
// each coordinate nested-uniform scrambled; the shuffle and the scrambles
// are seeded by a hash of (seed, pixel, k). The first 2^m samples of every
// pixel are a scrambled (0,m,2)-net in every pair, at any stop; a sample is
// a function of (seed, pixel, s, k) alone, so batches, resumption and
// schedules give the same bits. Pairs of different k are independent, as
// padding demands.
#ifndef FLOWMC_SOBOL_GLSL
#define FLOWMC_SOBOL_GLSL

// Burley's Laine–Karras-style permutation: bit j of the result depends on
// bits <= j of x only.
uint lk_permute(uint x, uint seed) {
    x += seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

// A nested uniform (Owen) scramble of the binary fraction x.
uint owen_scramble(uint x, uint seed) {
    return bitfieldReverse(lk_permute(bitfieldReverse(x), seed));
}

// Sobol' dimension 2 (primitive polynomial x + 1): direction numbers
// v_0 = 2^31, v_k = v_{k-1} ^ (v_{k-1} >> 1).
uint sobol_dim2(uint i) {
    uint r = 0u, v = 0x80000000u;
    for (; i != 0u; i >>= 1, v ^= v >> 1) {
        if ((i & 1u) != 0u) r ^= v;
    }
    return r;
}

vec2 sobol_pair(uint seed, uint pixel, uint s, uint pair) {
    uvec4 h = rand_u32x4(seed, pixel, 0x80000000u | pair, 0x736f626cu);
    uint i = owen_scramble(s, h.x);
    uint x = owen_scramble(bitfieldReverse(i), h.y);
    uint y = owen_scramble(sobol_dim2(i), h.z);
    return vec2(float(x >> 8u), float(y >> 8u)) * (1.0 / 16777216.0);
}

#endif

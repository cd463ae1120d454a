//! CPU reference implementations that the GPU passes are tested against
//! (docs/architecture.md "House rules"): plain, brute-force, f64 math, written for obviousness
//! rather than speed. GPU results (f32) are compared with them within a
//! tolerance, ray-query results and compute-BVH results alike.
//!
//! [`wos`] is the Walk-on-Spheres estimator of glsl/wos.comp (f64,
//! brute-force distances, its own random numbers, and deliberately wrong
//! variants for checking the statistical tests).
//!
//! [`queries`] holds the geometric queries of glsl's queries.glsl:
//! - [`closed_part`]: the piece of a faded segment that exists at walk height
//!   h — the reference for the fade test of every segment query;
//! - [`nearest_segment`]: the Walk-on-Spheres ball radius (distance to the
//!   nearest closed segment, with its side and an optional cap R) — the
//!   reference for the WoS distance query, both the ray-query variant
//!   (capsule AABBs of radius R) and the compute-BVH variant;
//! - [`nearest_segment_mirrored`]: the same with the boundary mirrored across
//!   the image borders — the reference for the Neumann-border query;
//! - [`closest_hit`] and [`any_hit`]: ray/triangle queries (watertight test
//!   of Woop, Benthin & Wald, JCGT 2013) — the references for the path
//!   tracer's strip hits and shadow rays;
//! - [`bvh_nearest_segment`], [`bvh_nearest_segment_mirrored`]: traversals of a
//!   [`crate::bvh::Bvh`] written the way the compute shaders traverse it
//!   (fixed stack of `MAX_DEPTH`, near child first, pruning by the best
//!   distance or t so far). They give exactly the brute-force answers, which
//!   the tests check; they are the reference for the shader's traversal
//!   logic and the check of the host-built tree.

pub mod lic;
pub mod queries;
pub mod wos;
pub mod wos_cache;

pub use queries::{
    NearestHit, TriHit, any_hit, bvh_nearest_segment, bvh_nearest_segment_mirrored, closed_part, closest_hit,
    intersect_triangle, mirror_images, nearest_segment, nearest_segment_mirrored, segment_distance,
};

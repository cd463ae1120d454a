//! Geometry: what the render passes draw, built from the streamlines
//! (docs/architecture.md pipeline): the WoS boundary segments with fades and grays,
//! and the path tracer's extruded strips.

pub mod segments;
pub mod strips;

//! Small f64 vector math of the ray caster. Not `geometry::vec3` (f32): the synthetic scenes
//! are computed in f64 so that a seed renders the same pixels everywhere.

pub(super) type V3 = [f64; 3];
pub(super) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub(super) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(super) fn mul(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub(super) fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(super) fn norm(a: V3) -> V3 {
    mul(a, 1.0 / dot(a, a).sqrt())
}

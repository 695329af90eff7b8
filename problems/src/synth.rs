//! Seeded synthetic data with ground truth, for tests, benches and the demo: the generator
//! ([`Rng`]), what to make ([`Spec`]) and the data with its truth ([`Synthetic`]). Each module
//! makes its own data: [`Sphere::synthetic`](crate::sphere::Sphere::synthetic),
//! [`HandEye::synthetic`](crate::hand_eye::HandEye::synthetic), …

pub use crate::sampling::{Rng, Spec, Synthetic};

// Aliases kept for one release: the generators moved into their modules.
/// Moved: [`Registration::synthetic`](crate::registration::Registration::synthetic).
#[deprecated(note = "use `Registration::synthetic`")]
pub fn registration(
    seed: u64,
    spec: Spec,
) -> Synthetic<crate::registration::Registration, nalgebra::Isometry3<f64>> {
    crate::registration::Registration::synthetic(seed, spec)
}
/// Moved: [`HandEye::synthetic`](crate::hand_eye::HandEye::synthetic).
#[deprecated(note = "use `HandEye::synthetic`")]
pub fn hand_eye(
    seed: u64,
    spec: Spec,
) -> Synthetic<crate::hand_eye::HandEye, crate::hand_eye::HandEyeEstimate> {
    crate::hand_eye::HandEye::synthetic(seed, spec)
}
/// Moved: [`Plane::synthetic`](crate::plane::Plane::synthetic).
#[deprecated(note = "use `Plane::synthetic`")]
pub fn plane(seed: u64, spec: Spec) -> Synthetic<crate::plane::Plane, crate::plane::PlaneEstimate> {
    crate::plane::Plane::synthetic(seed, spec)
}
/// Moved: [`Sphere::synthetic`](crate::sphere::Sphere::synthetic).
#[deprecated(note = "use `Sphere::synthetic`")]
pub fn sphere(
    seed: u64,
    spec: Spec,
) -> Synthetic<crate::sphere::Sphere, crate::sphere::SphereEstimate> {
    crate::sphere::Sphere::synthetic(seed, spec)
}
/// Moved: [`Pivot::synthetic`](crate::pivot::Pivot::synthetic).
#[deprecated(note = "use `Pivot::synthetic`")]
pub fn pivot(seed: u64, spec: Spec) -> Synthetic<crate::pivot::Pivot, crate::pivot::PivotEstimate> {
    crate::pivot::Pivot::synthetic(seed, spec)
}
/// Moved: [`sphere::SPHERE_RADIUS`](crate::sphere::SPHERE_RADIUS).
#[deprecated(note = "use `sphere::SPHERE_RADIUS`")]
pub const SPHERE_RADIUS: f64 = crate::sphere::SPHERE_RADIUS;

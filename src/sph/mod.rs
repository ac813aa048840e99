//! Total-Lagrangian SPH (physics.md §1): particle arrays, lattice bodies, reference neighbour
//! lists with corrected kernel gradients, and the stress and force passes.

pub mod kernel;
pub(crate) mod lanes;
pub mod lattice;
pub mod neighbors;
pub mod particles;
pub mod tlsph;

pub use kernel::Wendland;
pub use neighbors::Neighbors;
pub use particles::{EffectState, Particles};

/// 3-vector of f64.
pub type V3 = nalgebra::Vector3<f64>;
/// 3×3 matrix of f64.
pub type M3 = nalgebra::Matrix3<f64>;

/// A vector stored in single precision (the per-pair data the passes stream), widened to
/// double precision (exactly).
#[inline(always)]
pub fn widen(v: [f32; 3]) -> V3 {
    V3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

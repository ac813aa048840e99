//! # coldspray
//!
//! Predicts whether a cold-spray powder particle sticks to the substrate or rebounds.
//!
//! Features:
//! - 3D total-Lagrangian SPH (TLSPH) for the particle and the substrate, with corrected
//!   (renormalized) kernel gradients, reference-configuration surface detection, hourglass
//!   control and artificial viscosity ([`sph`]).
//! - Damaging Johnson-Cook material with Mie-Grüneisen equation of state, adiabatic heating and
//!   ductile (Johnson-Cook, Lemaitre) or brittle damage ([`material`]).
//! - Pinball contact solved with Lagrange multipliers (sparse, faer) or penalty ([`contact`]).
//! - Dugdale adhesion per pinball pair ([`adhesion`]).
//! - A stepping component ([`impact::Impact`]) with a C ABI ([`capi`]) and an FMI 2.0
//!   co-simulation FMU (crate `fmu/`).
//!
//! Units: SI everywhere (m, s, kg, K, Pa, J, N).

pub mod adhesion;
pub mod bench;
// The C ABI (`cs_*`, `#[no_mangle]`): behind the default feature `capi`, so that a library
// linking this crate without it (the FMU, `fmu/build.sh`) exports no `cs_*` symbols.
#[cfg(feature = "capi")]
pub mod capi;
pub mod contact;
pub mod deposition;
pub mod error;
pub mod impact;
pub mod ladder;
pub mod master;
pub mod material;
pub mod outcome;
pub mod scene;
pub mod solver;
pub mod spacing;
pub mod sph;
pub mod study;
pub mod sweep;
pub mod vtk;

pub use error::Error;
pub use impact::{Impact, Outputs};
pub use outcome::Outcome;
pub use scene::Scene;

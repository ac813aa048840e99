//! Pinball contact between bodies (Belytschko & Neal, IJNME 31:547, 1991; physics.md §3).
//!
//! Pinballs are spheres of radius R attached to the surface nodes of each body; two pinballs of
//! different bodies must not overlap: g_ij = |x_i − x_j| − (R_i + R_j) ≥ 0.
//!
//! - [`detect`]: candidate pairs between two node sets with a uniform cell grid
//!   ([`ContactGrid`]), O(n), output sorted.
//! - [`lagrange`]: all active pairs solved together for non-negative impulses with Lagrange
//!   multipliers (active-set solve of the complementarity problem, sparse Cholesky from faer with a
//!   cached symbolic factorization) — [`LagrangeSolver`].
//! - [`penalty`]: the cheaper linear penalty alternative ([`penalty_force`]).
//! - [`pinball`]: ellipsoidal pinballs, the reference sphere mapped by F ([`Ellipsoids`]).
//!
//! Units: SI (m, s, kg, N, N·s). Node indices are global `u32` indices into the position,
//! velocity, inverse-mass and radius arrays.

pub mod detect;
pub mod lagrange;
pub mod penalty;
pub mod pinball;

pub use detect::ContactGrid;
pub use lagrange::{apply_impulses, ContactRow, LagrangeSolver, SolveStats};
pub use penalty::{penalty_force, penalty_stiffness};
pub use pinball::Ellipsoids;

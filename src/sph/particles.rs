//! Struct-of-arrays particle data for all bodies of a scene (one global index space).
//!
//! State that only one physical effect needs lives in [`EffectState`] as `Option<Vec<_>>`:
//! an effect the scene switches off allocates nothing, and the passes that would touch it are
//! not compiled into the kernel that runs (see `tlsph::stress_pass`).

use super::{M3, V3};
use serde::{Deserialize, Serialize};

/// A 3 × 3 matrix in single precision by columns, each padded with a zero to four entries
/// (one vector load per column).
pub type Cols32 = [[f32; 4]; 3];

/// `m` rounded to single precision, by columns ([`Cols32`]).
pub fn round_cols(m: &M3) -> Cols32 {
    std::array::from_fn(|c| [m[(0, c)] as f32, m[(1, c)] as f32, m[(2, c)] as f32, 0.0])
}

/// Per-effect particle state; `None` when the effect is off.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct EffectState {
    /// Equivalent plastic strain (dimensionless); present with `effects.plasticity`.
    pub plastic_strain: Option<Vec<f64>>,
    /// Plastic strain rate of the last step Δε_p/Δt, 1/s: the warm start (rate × Δt) of the
    /// next radial return; present with `effects.plasticity`.
    pub plastic_rate: Option<Vec<f64>>,
    /// Temperature, K; present with `effects.thermal`.
    pub temperature: Option<Vec<f64>>,
    /// Damage D ∈ [0, 1]; present with `effects.damage`.
    pub damage: Option<Vec<f64>>,
    /// The pressure the damage criteria read (spall, the Johnson-Cook triaxiality, the
    /// Lemaitre energy release), Pa, compression positive: [`Self::local_pressure`] of the
    /// previous stress pass averaged twice over each particle's reference kernel
    /// (`tlsph::kernel_average`); present with `effects.damage`. The particle's own
    /// pressure carries a lattice-scale odd–even pattern next to a plastic contact (layers of
    /// ±3–4 GPa in a 100 m/s copper impact) that exerts no force and is no stress of the
    /// material; the average removes it (README "Hard cases", damage).
    pub damage_pressure: Option<Vec<f64>>,
    /// Each particle's own (undamaged) equation-of-state pressure of the last stress pass, Pa:
    /// the input of [`Self::damage_pressure`]; present with `effects.damage`.
    pub local_pressure: Option<Vec<f64>>,
}

impl EffectState {
    /// True when exactly the arrays of the given effects are present, each with `n` entries
    /// (a deserialized state that does not match its scene is refused, not read out of bounds).
    pub fn matches(&self, n: usize, plasticity: bool, thermal: bool, damage: bool) -> bool {
        let ok = |v: &Option<Vec<f64>>, on: bool| match v {
            Some(v) => on && v.len() == n,
            None => !on,
        };
        ok(&self.plastic_strain, plasticity)
            && ok(&self.plastic_rate, plasticity)
            && ok(&self.temperature, thermal)
            && ok(&self.damage, damage)
            && ok(&self.damage_pressure, damage)
            && ok(&self.local_pressure, damage)
    }
}

/// All particles.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Particles {
    /// Lattice spacing dx, m.
    pub spacing: f64,
    /// Body index of each particle (0 = projectile, 1 = substrate).
    pub body: Vec<u8>,
    /// Reference positions X, m (the initial ones until a reference update).
    pub x0: Vec<V3>,
    /// Initial volumes V0, m³ (the reference volumes; a reference update keeps them).
    pub vol0: Vec<f64>,
    /// Masses, kg.
    pub mass: Vec<f64>,
    /// Inverse masses, 1/kg (0 for a held particle).
    pub inv_mass: Vec<f64>,
    /// Current positions x, m.
    pub x: Vec<V3>,
    /// Velocities, m/s (at the full step after a completed step).
    pub v: Vec<V3>,
    /// Deformation gradient F (dimensionless).
    pub def_grad: Vec<M3>,
    /// The total J, dimensionless: det F, times det F_ref after a reference update
    /// ([`Reference`]); written with `def_grad`: the step limit's wave speed reads it (8 bytes
    /// a particle instead of F's 72).
    pub det_f: Vec<f64>,
    /// Effective (undamaged) deviatoric Cauchy stress, Pa.
    pub dev_stress: Vec<M3>,
    /// Pressure, Pa (positive in compression).
    pub pressure: Vec<f64>,
    /// First Piola-Kirchhoff stress P = J σ F⁻ᵀ (J the total J: per initial volume), Pa.
    pub pk1: Vec<M3>,
    /// P K⁻ᵀ, the per-particle factor of the TLSPH force, Pa, rounded to single precision and
    /// stored by columns ([`Cols32`]): the force pass gathers it once per pair from every
    /// neighbour, and half the bytes keep more of it in cache. A particle's own term and its
    /// neighbours' use the same rounded values, so linear momentum stays conserved to
    /// round-off as before (the pair gradients are antisymmetric: the volumes are uniform per
    /// body).
    pub pk1_kinv_t: Vec<Cols32>,
    /// Effect-dependent state.
    pub effects: EffectState,
    /// Eroded particles: their distortion left the admissible range, so they were detached
    /// from their neighbours and carry no stress (point masses that still take part in contact).
    pub eroded: Vec<bool>,
    /// The deformation up to the reference configuration, once the solver has moved it
    /// (`numerics.reference_update`); absent until the first update, when `x0` and `def_grad`
    /// are the initial positions and the total deformation gradient.
    #[serde(default)]
    pub reference: Option<Reference>,
}

/// What a moved reference configuration keeps of the deformation before it. With it, `x0` are
/// the positions at the last update, `def_grad` (F) maps them to the current ones, and the
/// total deformation gradient is F F_ref; `det_f` stays the total J, `vol0` the initial
/// volumes (so P = J σ F⁻ᵀ with the total J: V0 P is the same product as with the moved
/// configuration's volumes, and the pair gradients stay antisymmetric bit for bit).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Reference {
    /// Initial positions, m.
    pub x_init: Vec<V3>,
    /// F_ref: the deformation gradient from the initial to the reference configuration
    /// (dimensionless).
    pub def_grad: Vec<M3>,
    /// det F_ref (dimensionless).
    pub det_f: Vec<f64>,
    /// Surface patch area at the reference over the initial one, da/dA (dimensionless; 1
    /// inside): the area pinball radii are ½ dx √(this × the stretch since).
    pub area: Vec<f64>,
    /// Updates so far.
    pub updates: u32,
}

impl Reference {
    /// Checks that every array has `n` entries (the particle count): the stress pass reads
    /// them unchecked.
    pub fn check(&self, n: usize) -> Result<(), String> {
        let lengths = [
            ("particles.reference.x_init", self.x_init.len()),
            ("particles.reference.def_grad", self.def_grad.len()),
            ("particles.reference.det_f", self.det_f.len()),
            ("particles.reference.area", self.area.len()),
        ];
        crate::sph::neighbors::check_lengths(&lengths, n, "particles")
    }
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        self.mass
            .iter()
            .zip(&self.v)
            .map(|(m, v)| 0.5 * m * v.norm_squared())
            .sum()
    }
    /// Initial position of particle `i`, m (`x0` until the reference is moved).
    pub fn initial_position(&self, i: usize) -> V3 {
        self.reference.as_ref().map_or(self.x0[i], |r| r.x_init[i])
    }
    /// Total deformation gradient of particle `i` since the initial configuration
    /// (dimensionless): F, or F F_ref once the reference is moved.
    pub fn total_def_grad(&self, i: usize) -> M3 {
        match &self.reference {
            Some(r) => self.def_grad[i] * r.def_grad[i],
            None => self.def_grad[i],
        }
    }
    /// Total linear momentum, kg·m/s.
    pub fn momentum(&self) -> V3 {
        self.mass
            .iter()
            .zip(&self.v)
            .fold(V3::zeros(), |acc, (m, v)| acc + *m * v)
    }
}

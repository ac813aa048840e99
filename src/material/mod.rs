//! Materials: elasticity, Mie-Grüneisen equation of state, Johnson-Cook plasticity with
//! adiabatic heating, and damage. Data of the named library materials: physics.md §2.

pub mod damage;
pub mod eos;
pub mod johnson_cook;
pub mod library;

pub use damage::{BrittleDamage, JohnsonCookDamage, LemaitreDamage};
pub use eos::MieGruneisen;
pub use johnson_cook::{adiabatic_temperature_rise, JohnsonCook, ReturnMap};
pub use library::{library_material, library_names, material_keys, MaterialSpec};

use serde::{Deserialize, Serialize};

/// A fully specified material (SI units on every field).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Name, e.g. "Cu-OFHC".
    pub name: String,
    /// Reference density ρ0, kg/m³.
    pub density: f64,
    /// Young's modulus E, Pa.
    pub youngs_modulus: f64,
    /// Poisson's ratio ν (dimensionless).
    pub poisson_ratio: f64,
    /// Specific heat c_p, J/(kg·K).
    pub specific_heat: f64,
    /// Taylor-Quinney coefficient β (fraction of plastic work turned into heat).
    pub taylor_quinney: f64,
    /// Johnson-Cook strength.
    pub jc: JohnsonCook,
    /// Mie-Grüneisen equation of state.
    pub eos: MieGruneisen,
    /// Johnson-Cook failure-strain parameters (ductile damage).
    pub jc_damage: JohnsonCookDamage,
    /// Lemaitre continuum damage parameters (ductile).
    pub lemaitre: LemaitreDamage,
    /// Brittle damage parameters.
    pub brittle: BrittleDamage,
}

impl Material {
    /// Shear modulus G = E / (2 (1 + ν)), Pa.
    pub fn shear_modulus(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }
    /// Bulk modulus K = E / (3 (1 − 2ν)), Pa.
    pub fn bulk_modulus(&self) -> f64 {
        self.youngs_modulus / (3.0 * (1.0 - 2.0 * self.poisson_ratio))
    }
    /// Longitudinal (dilatational) wave speed √((K + 4G/3)/ρ0), m/s.
    pub fn wave_speed(&self) -> f64 {
        ((self.bulk_modulus() + 4.0 / 3.0 * self.shear_modulus()) / self.density).sqrt()
    }
    /// Pressure-wave speed of the equation of state √((ρ0 c0² + 4G/3)/ρ0), m/s: the
    /// longitudinal wave speed with the equation of state's bulk modulus ρ0 c0² in place of K.
    pub fn eos_wave_speed(&self) -> f64 {
        ((self.density * self.eos.c0.powi(2) + 4.0 / 3.0 * self.shear_modulus()) / self.density)
            .sqrt()
    }
    /// Bar wave speed √(E/ρ0), m/s.
    pub fn bar_wave_speed(&self) -> f64 {
        (self.youngs_modulus / self.density).sqrt()
    }
}

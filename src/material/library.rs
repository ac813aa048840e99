//! Named materials (physics.md §2) and custom materials from a scene.
//!
//! Sources of the data:
//! - Johnson-Cook strength, density, E, ν, c_p: the table of physics.md §2 (public material
//!   libraries; the nickel row is marked unverified there).
//! - Mie-Grüneisen: Cu and Al from physics.md §2; the others from the shock-Hugoniot data
//!   family of Steinberg, "Equation of state and strength properties of selected materials",
//!   LLNL UCRL-MA-106439 (1991) and the hydrocode material libraries built on it, recalled, not
//!   re-checked: marked *(unverified)* below.
//! - Johnson-Cook damage: Cu from physics.md §2 (Johnson & Cook 1985); 4340 from Johnson & Cook,
//!   Eng. Fract. Mech. 21:31 (1985); Al 6061-T6 and Ti-6Al-4V from Lesuer, LLNL
//!   UCRL-ID-134691 (2000); all but Cu recalled, not re-checked: *(unverified)*.
//! - Lemaitre and brittle parameters: model defaults ([`LemaitreDamage::model_default`],
//!   [`BrittleDamage::model_default`]), not measured values.

// `!(x > 0.0)` is deliberate throughout: unlike `x <= 0.0` it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{
    BrittleDamage, JohnsonCook, JohnsonCookDamage, LemaitreDamage, Material, MieGruneisen,
};
use crate::Error;
use serde::{Deserialize, Serialize};

/// Names of the library materials, in the order of physics.md §2.
const NAMES: [&str; 6] = [
    "Cu-OFHC",
    "Al-6061-T6",
    "Ti-6Al-4V",
    "steel-4340",
    "steel-42CrMo4",
    "Ni",
];

/// Taylor-Quinney coefficient used for every library material (physics.md §2).
pub const TAYLOR_QUINNEY: f64 = 0.9;

/// Largest ratio allowed of the equation of state's pressure-wave speed √((ρ0 c0² + 4G/3)/ρ0)
/// to the elastic one √((K + 4G/3)/ρ0) of E and ν (dimensionless). The stable time step
/// follows the elastic speed while the pressure comes from the equation of state, so the real
/// Courant number is the scene's times this ratio; the library's materials lie within
/// 0.98–1.04 (steel 0.98, Cu 1.03, Al 1.03), and 1.1 keeps every run within 10 % of the
/// Courant number asked for.
pub const MAX_EOS_WAVE_SPEED_RATIO: f64 = 1.1;

/// One row of data (SI units).
struct Row {
    name: &'static str,
    jc: JohnsonCook,
    density: f64,
    youngs: f64,
    poisson: f64,
    specific_heat: f64,
    eos: MieGruneisen,
    damage: JohnsonCookDamage,
}

#[allow(clippy::too_many_arguments)]
const fn jc(a: f64, b: f64, n: f64, c: f64, m: f64, t_ref: f64, t_melt: f64) -> JohnsonCook {
    JohnsonCook {
        a: a * 1e6,
        b: b * 1e6,
        n,
        c,
        m,
        eps_dot0: 1.0,
        t_ref,
        t_melt,
    }
}

const fn eos(c0: f64, s: f64, gamma0: f64) -> MieGruneisen {
    MieGruneisen { c0, s, gamma0 }
}

const fn dmg(d1: f64, d2: f64, d3: f64, d4: f64, d5: f64) -> JohnsonCookDamage {
    JohnsonCookDamage { d1, d2, d3, d4, d5 }
}

/// JC damage of 4340 steel (Johnson & Cook 1985) *(unverified)*.
const DAMAGE_4340: JohnsonCookDamage = dmg(0.05, 3.44, -2.12, 0.002, 0.61);
/// Mie-Grüneisen of 4340 steel, c0 = 4578 m/s, s = 1.33, Γ0 = 1.67 (Steinberg-family hydrocode
/// library value) *(unverified)*.
const EOS_4340: MieGruneisen = eos(4578.0, 1.33, 1.67);

/// The data (A, B in MPa in the `jc` calls; everything else SI).
const ROWS: [Row; 6] = [
    Row {
        name: "Cu-OFHC",
        jc: jc(90.0, 292.0, 0.31, 0.025, 1.09, 298.0, 1356.0),
        density: 8960.0,
        youngs: 124e9,
        poisson: 0.34,
        specific_heat: 383.0,
        // physics.md §2.
        eos: eos(3940.0, 1.489, 2.02),
        // physics.md §2 (Johnson & Cook 1985).
        damage: dmg(0.54, 4.89, -3.03, 0.014, 1.12),
    },
    Row {
        name: "Al-6061-T6",
        jc: jc(324.0, 114.0, 0.42, 0.002, 1.34, 294.0, 925.0),
        density: 2700.0,
        youngs: 68.9e9,
        poisson: 0.33,
        specific_heat: 896.0,
        // physics.md §2.
        eos: eos(5240.0, 1.4, 1.97),
        // Lesuer 2000 *(unverified)*.
        damage: dmg(-0.77, 1.45, -0.47, 0.0, 1.6),
    },
    Row {
        name: "Ti-6Al-4V",
        jc: jc(862.0, 331.0, 0.34, 0.012, 0.8, 298.0, 1951.0),
        density: 4430.0,
        youngs: 110e9,
        poisson: 0.35,
        specific_heat: 526.0,
        // Steinberg 1991: c0 = 5130 m/s, s = 1.028, Γ0 = 1.23 *(unverified)*.
        eos: eos(5130.0, 1.028, 1.23),
        // Lesuer 2000 *(unverified)*.
        damage: dmg(-0.09, 0.25, -0.5, 0.014, 3.87),
    },
    Row {
        name: "steel-4340",
        jc: jc(792.0, 510.0, 0.26, 0.014, 1.03, 273.0, 1793.0),
        density: 7830.0,
        youngs: 208e9,
        poisson: 0.30,
        specific_heat: 477.0,
        eos: EOS_4340,
        damage: DAMAGE_4340,
    },
    Row {
        name: "steel-42CrMo4",
        jc: jc(806.0, 614.0, 0.168, 0.0089, 1.1, 293.0, 1813.0),
        density: 7830.0,
        youngs: 206.9e9,
        poisson: 0.30,
        specific_heat: 460.0,
        // No published set checked: assumed equal to 4340 (a similar low-alloy Cr-Mo steel)
        // *(unverified)*.
        eos: EOS_4340,
        damage: DAMAGE_4340,
    },
    Row {
        name: "Ni",
        // physics.md §2 marks this JC row unverified.
        jc: jc(163.0, 648.0, 0.33, 0.006, 1.44, 298.0, 1726.0),
        density: 8900.0,
        youngs: 200e9,
        poisson: 0.31,
        specific_heat: 446.0,
        // Steinberg 1991: c0 = 4650 m/s, s = 1.445, Γ0 = 1.93 *(unverified)*.
        eos: eos(4650.0, 1.445, 1.93),
        // Placeholder: no published Ni set checked; the OFHC Cu set (another ductile FCC metal)
        // *(unverified, not a nickel measurement)*.
        damage: dmg(0.54, 4.89, -3.03, 0.014, 1.12),
    },
];

/// The library material called `name`, if any (exact, case-sensitive names of
/// [`library_names`]).
pub fn library_material(name: &str) -> Option<Material> {
    ROWS.iter().find(|r| r.name == name).map(from_row)
}

fn from_row(row: &Row) -> Material {
    let reference_stress = row.jc.a + row.jc.b; // JC flow stress at ε_p = 1, Pa
    Material {
        name: row.name.to_string(),
        density: row.density,
        youngs_modulus: row.youngs,
        poisson_ratio: row.poisson,
        specific_heat: row.specific_heat,
        taylor_quinney: TAYLOR_QUINNEY,
        jc: row.jc,
        eos: row.eos,
        jc_damage: row.damage,
        lemaitre: LemaitreDamage::model_default(row.youngs, row.poisson, reference_stress),
        brittle: BrittleDamage::model_default(reference_stress),
    }
}

/// Names of all library materials.
pub fn library_names() -> &'static [&'static str] {
    &NAMES
}

/// A custom material in a scene's `[materials.NAME]` table.
///
/// Start from `base` (a library name) and override any of the flat keys, or give every key
/// without `base`. Without `base`, all keys are required except `taylor_quinney` (default 0.9),
/// `jc_eps_dot0` (default 1 /s) and the `lemaitre_*` / `brittle_*` keys (default: the model
/// defaults of [`LemaitreDamage::model_default`] and [`BrittleDamage::model_default`] computed
/// from the given E, ν, A + B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Library material to start from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<String>,
    /// Reference density ρ0, kg/m³.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
    /// Young's modulus E, Pa, in [1e6, 2e12].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub youngs_modulus: Option<f64>,
    /// Poisson's ratio ν (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poisson_ratio: Option<f64>,
    /// Specific heat c_p, J/(kg·K).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub specific_heat: Option<f64>,
    /// Taylor-Quinney coefficient β (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taylor_quinney: Option<f64>,
    /// Johnson-Cook A, Pa, in [0, 1e11].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_a: Option<f64>,
    /// Johnson-Cook B, Pa, in [0, 1e11].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_b: Option<f64>,
    /// Johnson-Cook n (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_n: Option<f64>,
    /// Johnson-Cook C (dimensionless), in [0, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_c: Option<f64>,
    /// Johnson-Cook m (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_m: Option<f64>,
    /// Johnson-Cook reference strain rate ε̇0, 1/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_eps_dot0: Option<f64>,
    /// Johnson-Cook reference temperature T_ref, K.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_t_ref: Option<f64>,
    /// Melting temperature T_melt, K.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jc_t_melt: Option<f64>,
    /// Mie-Grüneisen bulk sound speed c0, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eos_c0: Option<f64>,
    /// Mie-Grüneisen Hugoniot slope s (dimensionless), in [0, 5].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eos_s: Option<f64>,
    /// Mie-Grüneisen coefficient Γ0 (dimensionless), in [0, 5].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eos_gamma0: Option<f64>,
    /// Johnson-Cook damage D1 (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage_d1: Option<f64>,
    /// Johnson-Cook damage D2 (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage_d2: Option<f64>,
    /// Johnson-Cook damage D3 (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage_d3: Option<f64>,
    /// Johnson-Cook damage D4 (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage_d4: Option<f64>,
    /// Johnson-Cook damage D5 (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damage_d5: Option<f64>,
    /// Lemaitre damage strength S, Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lemaitre_strength: Option<f64>,
    /// Lemaitre exponent s (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lemaitre_exponent: Option<f64>,
    /// Lemaitre threshold plastic strain p_D (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lemaitre_threshold: Option<f64>,
    /// Lemaitre critical damage D_c (dimensionless).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lemaitre_critical: Option<f64>,
    /// Brittle tensile strength σ_t, Pa.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub brittle_tensile_strength: Option<f64>,
    /// Brittle fracture energy G_f, J/m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub brittle_fracture_energy: Option<f64>,
}

/// Allowed range of a material parameter (all must also be finite).
#[derive(Clone, Copy)]
enum Range {
    /// Any finite value.
    Any,
    /// > 0.
    Positive,
    /// ≥ 0.
    NonNegative,
    /// In [0, 1].
    Fraction,
    /// In (0, 1].
    PositiveFraction,
    /// In (−1, 0.49] (Poisson's ratio of an isotropic solid short of incompressible: towards
    /// 0.5 the bulk modulus E / (3 (1 − 2ν)), the wave speed and the step count diverge, and
    /// 0.4999999 took 128 002 steps; metals and ceramics are 0.2–0.35).
    Poisson,
    /// A density of a solid, kg/m³: in [100, 1e5] (the lightest foams to beyond osmium's
    /// 22 590; outside, the wave speeds and the stable step are not those of a solid).
    Density,
    /// A specific heat of a solid, J/(kg·K): in [10, 1e5] (metals and ceramics are 100–2000;
    /// 1e-300 heated a particle to 1e301 K without a complaint).
    SpecificHeat,
    /// A Young's modulus of a solid, Pa: in [1e6, 2e12] (rubbers to beyond diamond's 1.05e12;
    /// 1e25 took the step so small that a run did not end, 1e300 gave NaN normals).
    Modulus,
    /// A Johnson-Cook stress (A, B), Pa: in [0, 1e11] (metals are 1e7–3e9; 1e300 gave a NaN
    /// energy).
    Stress,
    /// The Johnson-Cook strain-rate coefficient C: in [0, 1] (metals 0.001–0.1; 1e300 gave
    /// a NaN energy).
    RateCoefficient,
    /// The Hugoniot slope s or the Grüneisen Γ0 of a solid: in [0, 5] (metals 1.0–2.5;
    /// s = 1489, a ×1000 slip of copper's 1.489, lost the energy balance).
    Hugoniot,
}

impl Range {
    fn contains(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Range::Any => true,
                Range::Positive => v > 0.0,
                Range::NonNegative => v >= 0.0,
                Range::Fraction => (0.0..=1.0).contains(&v),
                Range::PositiveFraction => v > 0.0 && v <= 1.0,
                Range::Poisson => v > -1.0 && v <= 0.49,
                Range::Density => (100.0..=1e5).contains(&v),
                Range::SpecificHeat => (10.0..=1e5).contains(&v),
                Range::Modulus => (1e6..=2e12).contains(&v),
                Range::Stress => (0.0..=1e11).contains(&v),
                Range::RateCoefficient => (0.0..=1.0).contains(&v),
                Range::Hugoniot => (0.0..=5.0).contains(&v),
            }
    }
    fn describe(self) -> &'static str {
        match self {
            Range::Any => "finite",
            Range::Positive => "finite and > 0",
            Range::NonNegative => "finite and >= 0",
            Range::Fraction => "in [0, 1]",
            Range::PositiveFraction => "in (0, 1]",
            Range::Poisson => "in (-1, 0.49] (nearer 0.5 the step count diverges)",
            Range::Density => "in [100, 1e5]",
            Range::SpecificHeat => "in [10, 1e5]",
            Range::Modulus => "in [1e6, 2e12]",
            Range::Stress => "in [0, 1e11]",
            Range::RateCoefficient => "in [0, 1]",
            Range::Hugoniot => "in [0, 5]",
        }
    }
}

/// Whether a key must be given when there is no `base`.
#[derive(Clone, Copy, PartialEq)]
enum Need {
    Required,
    /// Has a default (documented on [`MaterialSpec`]).
    Optional,
}

/// One flat material key: scene name, unit, range, accessors.
struct Key {
    name: &'static str,
    unit: &'static str,
    range: Range,
    need: Need,
    spec: fn(&MaterialSpec) -> Option<f64>,
    field: fn(&mut Material) -> &mut f64,
}

macro_rules! key {
    ($name:ident, $unit:expr, $range:ident, $need:ident, $($path:ident).+) => {
        Key {
            name: stringify!($name),
            unit: $unit,
            range: Range::$range,
            need: Need::$need,
            spec: |s: &MaterialSpec| s.$name,
            field: |m: &mut Material| &mut m.$($path).+,
        }
    };
}

/// Every flat key of [`MaterialSpec`] with its target field of [`Material`].
const KEYS: [Key; 27] = [
    key!(density, "kg/m^3", Density, Required, density),
    key!(youngs_modulus, "Pa", Modulus, Required, youngs_modulus),
    key!(poisson_ratio, "", Poisson, Required, poisson_ratio),
    key!(
        specific_heat,
        "J/(kg K)",
        SpecificHeat,
        Required,
        specific_heat
    ),
    key!(taylor_quinney, "", Fraction, Optional, taylor_quinney),
    key!(jc_a, "Pa", Stress, Required, jc.a),
    key!(jc_b, "Pa", Stress, Required, jc.b),
    key!(jc_n, "", Positive, Required, jc.n),
    key!(jc_c, "", RateCoefficient, Required, jc.c),
    key!(jc_m, "", Positive, Required, jc.m),
    key!(jc_eps_dot0, "1/s", Positive, Optional, jc.eps_dot0),
    key!(jc_t_ref, "K", Positive, Required, jc.t_ref),
    key!(jc_t_melt, "K", Positive, Required, jc.t_melt),
    key!(eos_c0, "m/s", Positive, Required, eos.c0),
    key!(eos_s, "", Hugoniot, Required, eos.s),
    key!(eos_gamma0, "", Hugoniot, Required, eos.gamma0),
    key!(damage_d1, "", Any, Required, jc_damage.d1),
    key!(damage_d2, "", Any, Required, jc_damage.d2),
    key!(damage_d3, "", Any, Required, jc_damage.d3),
    key!(damage_d4, "", Any, Required, jc_damage.d4),
    key!(damage_d5, "", Any, Required, jc_damage.d5),
    key!(
        lemaitre_strength,
        "Pa",
        Positive,
        Optional,
        lemaitre.strength
    ),
    key!(lemaitre_exponent, "", Positive, Optional, lemaitre.exponent),
    key!(
        lemaitre_threshold,
        "",
        NonNegative,
        Optional,
        lemaitre.threshold
    ),
    key!(
        lemaitre_critical,
        "",
        PositiveFraction,
        Optional,
        lemaitre.critical
    ),
    key!(
        brittle_tensile_strength,
        "Pa",
        Positive,
        Optional,
        brittle.tensile_strength
    ),
    key!(
        brittle_fracture_energy,
        "J/m^2",
        Positive,
        Optional,
        brittle.fracture_energy
    ),
];

/// The unit of a flat material key (`density` → "kg/m^3"; "" for a dimensionless one),
/// `None` for a name that is no material key: the table the scene keys' units read
/// ([`crate::scene::unit_of`]).
pub fn key_unit(name: &str) -> Option<&'static str> {
    KEYS.iter().find(|k| k.name == name).map(|k| k.unit)
}

fn keys() -> &'static [Key] {
    &KEYS
}

fn fmt_unit(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

/// Names of the flat keys a `[materials.NAME]` table accepts besides `base`.
pub fn material_keys() -> Vec<&'static str> {
    keys().iter().map(|k| k.name).collect()
}

impl Material {
    /// Checks every parameter against its allowed range; errors name `{prefix}.{key}` (e.g.
    /// `materials.my-cu.density`), the value and the range.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        let mut m = self.clone();
        for k in keys() {
            let v = *(k.field)(&mut m);
            if !k.range.contains(v) {
                return Err(Error::scene(
                    format!("{prefix}.{}", k.name),
                    format!(
                        "is {}{}; allowed: {}{}",
                        crate::error::num(v),
                        fmt_unit(k.unit),
                        k.range.describe(),
                        fmt_unit(k.unit)
                    ),
                ));
            }
        }
        if !(self.jc.t_melt > self.jc.t_ref) {
            return Err(Error::scene(
                format!("{prefix}.jc_t_melt"),
                format!(
                    "is {} K; allowed: greater than jc_t_ref = {} K",
                    self.jc.t_melt, self.jc.t_ref
                ),
            ));
        }
        if !(self.jc.a + self.jc.b > 0.0) {
            return Err(Error::scene(
                format!("{prefix}.jc_a"),
                format!(
                    "jc_a + jc_b is {} Pa; allowed: > 0 Pa (else the material has no strength)",
                    self.jc.a + self.jc.b
                ),
            ));
        }
        let (eos_speed, elastic_speed) = (self.eos_wave_speed(), self.wave_speed()); // m/s
        let ratio = eos_speed / elastic_speed;
        if !(ratio <= MAX_EOS_WAVE_SPEED_RATIO) {
            return Err(Error::scene(
                format!("{prefix}.eos_c0"),
                format!(
                    "is {} m/s: the equation of state's pressure waves then travel at {:.0} m/s, \
                     {ratio:.2}× the {:.0} m/s of youngs_modulus = {:e} Pa and poisson_ratio = \
                     {}, which set the stable time step; allowed: at most \
                     {MAX_EOS_WAVE_SPEED_RATIO}× (make them consistent: ρ0 c0² is the bulk \
                     modulus, E / (3 (1 − 2ν)) = {:e} Pa here)",
                    self.eos.c0,
                    eos_speed,
                    elastic_speed,
                    self.youngs_modulus,
                    self.poisson_ratio,
                    self.bulk_modulus()
                ),
            ));
        }
        Ok(())
    }
}

impl MaterialSpec {
    /// The material `[materials.NAME]` describes: `base` (if any) with the given keys applied.
    /// Errors ([`Error::InvalidScene`]) name `materials.NAME.key`: an unknown `base`, a missing
    /// required key when there is no `base`, or a value outside its range (stating the value and
    /// the allowed range).
    pub fn resolve(&self, name: &str) -> Result<Material, Error> {
        let prefix = format!("materials.{name}");
        let mut m = match &self.base {
            Some(b) => library_material(b).ok_or_else(|| {
                Error::scene(
                    format!("{prefix}.base"),
                    format!(
                        "unknown library material `{b}`; known: {}",
                        library_names().join(", ")
                    ),
                )
            })?,
            None => {
                let missing: Vec<&str> = keys()
                    .iter()
                    .filter(|k| k.need == Need::Required && (k.spec)(self).is_none())
                    .map(|k| k.name)
                    .collect();
                if let Some(first) = missing.first() {
                    return Err(Error::scene(
                        format!("{prefix}.{first}"),
                        format!(
                            "missing; without `base` these keys are required: {} \
                             (or set base to one of: {})",
                            missing.join(", "),
                            library_names().join(", ")
                        ),
                    ));
                }
                // Placeholder values for the optional keys; the model defaults are filled
                // in below once E, ν, A and B are known.
                let mut m = from_row(&ROWS[0]);
                m.taylor_quinney = TAYLOR_QUINNEY;
                m.jc.eps_dot0 = 1.0;
                m
            }
        };
        m.name = name.to_string();
        // a base whose damage parameters are the model defaults of its own E, ν and A + B
        // (every library material's are) gets them again from the overridden values below,
        // as a material without base does: overriding A to 1 GPa must not keep copper's
        // spall strength of 2(A + B) = 764 MPa, below the new yield stress
        let defaults_of = |m: &Material| {
            let sref = m.jc.a + m.jc.b;
            (
                LemaitreDamage::model_default(m.youngs_modulus, m.poisson_ratio, sref),
                BrittleDamage::model_default(sref),
            )
        };
        let rederive = match &self.base {
            None => (true, true),
            Some(_) => {
                let (lem, brit) = defaults_of(&m);
                (m.lemaitre == lem, m.brittle == brit)
            }
        };
        for k in keys() {
            if let Some(v) = (k.spec)(self) {
                if !k.range.contains(v) {
                    return Err(Error::scene(
                        format!("{prefix}.{}", k.name),
                        format!(
                            "is {}{}; allowed: {}{}",
                            crate::error::num(v),
                            fmt_unit(k.unit),
                            k.range.describe(),
                            fmt_unit(k.unit)
                        ),
                    ));
                }
                *(k.field)(&mut m) = v;
            }
        }
        let (lem, brit) = defaults_of(&m);
        if rederive.0 {
            m.lemaitre.strength = self.lemaitre_strength.unwrap_or(lem.strength);
            m.lemaitre.exponent = self.lemaitre_exponent.unwrap_or(lem.exponent);
            m.lemaitre.threshold = self.lemaitre_threshold.unwrap_or(lem.threshold);
            m.lemaitre.critical = self.lemaitre_critical.unwrap_or(lem.critical);
        }
        if rederive.1 {
            m.brittle.tensile_strength = self
                .brittle_tensile_strength
                .unwrap_or(brit.tensile_strength);
            m.brittle.fracture_energy =
                self.brittle_fracture_energy.unwrap_or(brit.fracture_energy);
        }
        m.validate(&prefix)?;
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A material on a base with E or A, B overridden gets the damage model defaults of the new
    /// values (as a material without base does), unless the damage keys are given: copper with
    /// A = 1 GPa and E = 200 GPa kept copper's spall strength 764 MPa = 2(A + B) of the base's
    /// A + B, below its own yield stress, and its Lemaitre S (a review). Exact (same formulas).
    #[test]
    fn base_overrides_rederive_the_damage_defaults() {
        let spec = MaterialSpec {
            base: Some("Cu-OFHC".into()),
            jc_a: Some(1.0e9),
            youngs_modulus: Some(2.0e11),
            eos_c0: Some(5000.0),
            ..Default::default()
        };
        let m = spec.resolve("hard-cu").unwrap();
        let sref = 1.0e9 + 292e6;
        assert_eq!(m.brittle, BrittleDamage::model_default(sref));
        assert_eq!(
            m.lemaitre,
            LemaitreDamage::model_default(2.0e11, m.poisson_ratio, sref)
        );
        // given keys win over the defaults
        let spec = MaterialSpec {
            brittle_tensile_strength: Some(3e9),
            lemaitre_critical: Some(0.3),
            ..spec
        };
        let m = spec.resolve("hard-cu").unwrap();
        assert_eq!(m.brittle.tensile_strength, 3e9);
        assert_eq!(m.lemaitre.critical, 0.3);
        // the unmodified base keeps its values
        let m = MaterialSpec {
            base: Some("Cu-OFHC".into()),
            ..Default::default()
        }
        .resolve("cu")
        .unwrap();
        let mut base = library_material("Cu-OFHC").unwrap();
        base.name = "cu".into();
        assert_eq!(m, base);
    }

    /// Every library material's equation of state agrees with its E and ν on the pressure-wave
    /// speed to within 0.98–1.04 (MAX_EOS_WAVE_SPEED_RATIO's doc), so each validates.
    #[test]
    fn library_equations_of_state_match_their_elastic_wave_speeds() {
        for name in library_names() {
            let m = library_material(name).unwrap();
            let r = m.eos_wave_speed() / m.wave_speed();
            assert!((0.98..=1.04).contains(&r), "{name}: {r}");
            m.validate(name).unwrap();
        }
    }

    #[test]
    fn library_has_the_six_materials_of_physics_md() {
        // The library reproduces the Johnson-Cook/elastic table of physics.md §2 (A, B in MPa,
        // E in GPa there; SI here), β = 0.9, the Cu and Al Mie-Grüneisen values and the Cu JC
        // damage set. Exact to 1e-12 relative (unit conversions only).
        #[rustfmt::skip]
        let table: [(&str, [f64; 12]); 6] = [
            // A MPa, B MPa, n, C, m, eps0, T_ref, T_melt, rho, E GPa, nu, c_p
            ("Cu-OFHC", [90.0, 292.0, 0.31, 0.025, 1.09, 1.0, 298.0, 1356.0, 8960.0, 124.0, 0.34, 383.0]),
            ("Al-6061-T6", [324.0, 114.0, 0.42, 0.002, 1.34, 1.0, 294.0, 925.0, 2700.0, 68.9, 0.33, 896.0]),
            ("Ti-6Al-4V", [862.0, 331.0, 0.34, 0.012, 0.8, 1.0, 298.0, 1951.0, 4430.0, 110.0, 0.35, 526.0]),
            ("steel-4340", [792.0, 510.0, 0.26, 0.014, 1.03, 1.0, 273.0, 1793.0, 7830.0, 208.0, 0.30, 477.0]),
            ("steel-42CrMo4", [806.0, 614.0, 0.168, 0.0089, 1.1, 1.0, 293.0, 1813.0, 7830.0, 206.9, 0.30, 460.0]),
            ("Ni", [163.0, 648.0, 0.33, 0.006, 1.44, 1.0, 298.0, 1726.0, 8900.0, 200.0, 0.31, 446.0]),
        ];
        assert_eq!(library_names().len(), 6);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-300);
        for (name, r) in table {
            assert!(library_names().contains(&name), "{name} missing from names");
            let m = library_material(name).unwrap();
            assert_eq!(m.name, name);
            let got = [
                m.jc.a / 1e6,
                m.jc.b / 1e6,
                m.jc.n,
                m.jc.c,
                m.jc.m,
                m.jc.eps_dot0,
                m.jc.t_ref,
                m.jc.t_melt,
                m.density,
                m.youngs_modulus / 1e9,
                m.poisson_ratio,
                m.specific_heat,
            ];
            for (k, (g, e)) in got.iter().zip(r.iter()).enumerate() {
                assert!(close(*g, *e), "{name} column {k}: {g} vs {e}");
            }
            assert_eq!(m.taylor_quinney, 0.9);
            m.validate(name).unwrap();
        }
        let cu = library_material("Cu-OFHC").unwrap();
        assert_eq!((cu.eos.c0, cu.eos.s, cu.eos.gamma0), (3940.0, 1.489, 2.02));
        let d = cu.jc_damage;
        assert_eq!(
            (d.d1, d.d2, d.d3, d.d4, d.d5),
            (0.54, 4.89, -3.03, 0.014, 1.12)
        );
        let al = library_material("Al-6061-T6").unwrap();
        assert_eq!((al.eos.c0, al.eos.s, al.eos.gamma0), (5240.0, 1.4, 1.97));
        // Copper G = 46 GPa and K = 129 GPa quoted in physics.md §2: E, ν give them within 2 %.
        assert!((cu.shear_modulus() / 46e9 - 1.0).abs() < 0.02);
        assert!((cu.bulk_modulus() / 129e9 - 1.0).abs() < 0.02);
        assert!(library_material("copper").is_none());
    }

    #[test]
    fn custom_material_from_base_and_from_scratch() {
        // A `[materials.NAME]` table: base + overrides keeps every other base value (the damage
        // model defaults derived from E, ν, A and B excepted); without base
        // every required key must be present (the error names the first missing key); out-of-range
        // values are rejected naming materials.NAME.key, the value and the range.
        let spec = MaterialSpec {
            base: Some("Cu-OFHC".into()),
            density: Some(1000.0),
            jc_a: Some(50e6),
            ..Default::default()
        };
        let m = spec.resolve("soft-cu").unwrap();
        let cu = library_material("Cu-OFHC").unwrap();
        assert_eq!(m.name, "soft-cu");
        assert_eq!(m.density, 1000.0);
        assert_eq!(m.jc.a, 50e6);
        assert_eq!(m.jc.b, cu.jc.b);
        assert_eq!(m.eos, cu.eos);
        // the damage model defaults follow the new A (`base_overrides_rederive_the_damage_defaults`)
        assert_eq!(
            m.lemaitre,
            LemaitreDamage::model_default(cu.youngs_modulus, cu.poisson_ratio, 50e6 + cu.jc.b)
        );

        let err = MaterialSpec {
            density: Some(1000.0),
            ..Default::default()
        }
        .resolve("x")
        .unwrap_err();
        match err {
            Error::InvalidScene { field, reason } => {
                assert_eq!(field, "materials.x.youngs_modulus");
                assert!(
                    reason.contains("jc_a") && reason.contains("damage_d5"),
                    "{reason}"
                );
            }
            e => panic!("{e:?}"),
        }

        let err = MaterialSpec {
            base: Some("unobtainium".into()),
            ..Default::default()
        }
        .resolve("y")
        .unwrap_err();
        assert!(matches!(&err, Error::InvalidScene { field, reason }
            if field == "materials.y.base" && reason.contains("Cu-OFHC")));

        for (spec, key) in [
            (
                MaterialSpec {
                    density: Some(-1.0),
                    ..Default::default()
                },
                "density",
            ),
            (
                MaterialSpec {
                    poisson_ratio: Some(0.5),
                    ..Default::default()
                },
                "poisson_ratio",
            ),
            (
                // valid for a rubber, but its wave speed takes the step count to ~10⁵
                MaterialSpec {
                    poisson_ratio: Some(0.4999999),
                    ..Default::default()
                },
                "poisson_ratio",
            ),
            (
                MaterialSpec {
                    taylor_quinney: Some(1.5),
                    ..Default::default()
                },
                "taylor_quinney",
            ),
            (
                MaterialSpec {
                    jc_n: Some(f64::NAN),
                    ..Default::default()
                },
                "jc_n",
            ),
            (
                MaterialSpec {
                    jc_t_melt: Some(200.0),
                    ..Default::default()
                },
                "jc_t_melt",
            ),
            (
                MaterialSpec {
                    eos_c0: Some(f64::INFINITY),
                    ..Default::default()
                },
                "eos_c0",
            ),
            (
                MaterialSpec {
                    lemaitre_critical: Some(0.0),
                    ..Default::default()
                },
                "lemaitre_critical",
            ),
            // finite slips that used to reach the solver and fail there (or never end)
            (
                MaterialSpec {
                    youngs_modulus: Some(1e25),
                    ..Default::default()
                },
                "youngs_modulus",
            ),
            (
                MaterialSpec {
                    jc_b: Some(1e300),
                    ..Default::default()
                },
                "jc_b",
            ),
            (
                MaterialSpec {
                    jc_c: Some(1e300),
                    ..Default::default()
                },
                "jc_c",
            ),
            (
                MaterialSpec {
                    eos_s: Some(1489.0),
                    ..Default::default()
                },
                "eos_s",
            ),
            (
                MaterialSpec {
                    eos_gamma0: Some(2020.0),
                    ..Default::default()
                },
                "eos_gamma0",
            ),
            // E lowered alone: the equation of state's pressure waves (c0 = 4650 m/s) would
            // outrun the elastic speed the time step follows by ≈ 12×
            (
                MaterialSpec {
                    youngs_modulus: Some(1e9),
                    ..Default::default()
                },
                "eos_c0",
            ),
        ] {
            let spec = MaterialSpec {
                base: Some("Ni".into()),
                ..spec
            };
            match spec.resolve("z").unwrap_err() {
                Error::InvalidScene { field, reason } => {
                    assert_eq!(field, format!("materials.z.{key}"));
                    assert!(
                        reason.starts_with("is ") && reason.contains("allowed"),
                        "{reason}"
                    );
                }
                e => panic!("{e:?}"),
            }
        }

        // From scratch: all required keys given (here copied from 4340), optional ones defaulted.
        let s = library_material("steel-4340").unwrap();
        let full = MaterialSpec {
            base: None,
            density: Some(s.density),
            youngs_modulus: Some(s.youngs_modulus),
            poisson_ratio: Some(s.poisson_ratio),
            specific_heat: Some(s.specific_heat),
            jc_a: Some(s.jc.a),
            jc_b: Some(s.jc.b),
            jc_n: Some(s.jc.n),
            jc_c: Some(s.jc.c),
            jc_m: Some(s.jc.m),
            jc_t_ref: Some(s.jc.t_ref),
            jc_t_melt: Some(s.jc.t_melt),
            eos_c0: Some(s.eos.c0),
            eos_s: Some(s.eos.s),
            eos_gamma0: Some(s.eos.gamma0),
            damage_d1: Some(s.jc_damage.d1),
            damage_d2: Some(s.jc_damage.d2),
            damage_d3: Some(s.jc_damage.d3),
            damage_d4: Some(s.jc_damage.d4),
            damage_d5: Some(s.jc_damage.d5),
            ..Default::default()
        };
        let m = full.resolve("steel-4340").unwrap();
        assert_eq!(m, s);
        assert_eq!(material_keys().len(), 27);
    }
}

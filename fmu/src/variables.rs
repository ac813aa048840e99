//! The one variable table. It drives fmi2Get*/fmi2Set* (through the getters and setters) and the
//! generation of modelDescription.xml ([`crate::xml`]). Value references are unique across all
//! types: inputs 1.., outputs 10.., parameters 100...

use crate::model::{Data, ParticleInputs};
use coldspray::scene::{Accuracy, ContactMethod, Scene, SubstrateKind};
use coldspray::Outcome;

/// The GUID of this FMU's interface. Change it whenever the variable table changes.
pub const GUID: &str = "{caa62672-dd46-4471-a84c-e0784e45b8d2}";
/// FMI model identifier: the binary is `binaries/linux64/ColdSprayImpact.so`.
pub const MODEL_IDENTIFIER: &str = "ColdSprayImpact";
/// Model name in modelDescription.xml.
pub const MODEL_NAME: &str = "ColdSprayImpact";

/// FMI causality (the subset used here).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
}

/// FMI variability (the subset used here).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Discrete,
    Continuous,
}

/// FMI `initial` attribute (`None` in the table: the attribute is omitted, as for inputs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Initial {
    Exact,
    Calculated,
}

/// Start value written to the XML (must equal the default scene's value: a test checks it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    Str(&'static str),
}

/// A setter's error: the reason (the FMI layer adds the variable name).
pub type SetResult = Result<(), String>;

/// Typed access to the value behind a variable.
#[derive(Clone, Copy)]
pub enum Access {
    Real {
        get: fn(&Data) -> f64,
        set: Option<fn(&mut Data, f64) -> SetResult>,
    },
    Integer {
        get: fn(&Data) -> i32,
        set: Option<fn(&mut Data, i32) -> SetResult>,
    },
    Boolean {
        get: fn(&Data) -> bool,
        set: Option<fn(&mut Data, bool) -> SetResult>,
    },
    Str {
        get: fn(&Data) -> String,
        set: Option<fn(&mut Data, &str) -> SetResult>,
    },
}

/// FMI base type of a variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BaseType {
    Real,
    Integer,
    Boolean,
    String,
}

impl BaseType {
    /// Element name in modelDescription.xml.
    pub fn xml_name(self) -> &'static str {
        match self {
            BaseType::Real => "Real",
            BaseType::Integer => "Integer",
            BaseType::Boolean => "Boolean",
            BaseType::String => "String",
        }
    }
}

/// One row of the table.
pub struct Variable {
    pub vr: u32,
    pub name: &'static str,
    pub causality: Causality,
    pub variability: Variability,
    pub initial: Option<Initial>,
    /// Unit (defined in UnitDefinitions), `None` for Integer/Boolean/String.
    pub unit: Option<&'static str>,
    pub start: Option<Start>,
    /// Dotted scene key a parameter maps to (`None` for inputs/outputs and `scene`).
    pub scene_key: Option<&'static str>,
    pub description: &'static str,
    pub access: Access,
}

impl Variable {
    /// The variable's FMI base type.
    pub fn base_type(&self) -> BaseType {
        match self.access {
            Access::Real { .. } => BaseType::Real,
            Access::Integer { .. } => BaseType::Integer,
            Access::Boolean { .. } => BaseType::Boolean,
            Access::Str { .. } => BaseType::String,
        }
    }
}

fn out(d: &Data, f: fn(&coldspray::Outputs) -> f64) -> f64 {
    d.outputs().map(f).unwrap_or(0.0)
}

fn set_input(name: &'static str, v: f64) -> SetResult {
    ParticleInputs::check_value(name, v).map_err(|e| e.to_string())
}

fn parse_kind(s: &str) -> Result<SubstrateKind, String> {
    match s {
        "rigid" => Ok(SubstrateKind::Rigid),
        "sph" => Ok(SubstrateKind::Sph),
        _ => Err(format!("must be \"rigid\" or \"sph\", got \"{s}\"")),
    }
}

fn kind_str(k: SubstrateKind) -> &'static str {
    match k {
        SubstrateKind::Rigid => "rigid",
        SubstrateKind::Sph => "sph",
    }
}

fn parse_method(s: &str) -> Result<ContactMethod, String> {
    match s {
        "lagrange" => Ok(ContactMethod::Lagrange),
        "penalty" => Ok(ContactMethod::Penalty),
        _ => Err(format!("must be \"lagrange\" or \"penalty\", got \"{s}\"")),
    }
}

fn method_str(m: ContactMethod) -> &'static str {
    match m {
        ContactMethod::Lagrange => "lagrange",
        ContactMethod::Penalty => "penalty",
    }
}

/// `v` in [lo, hi]; `range` says so in the message, as the model description declares it.
fn within(v: f64, (lo, hi): (f64, f64), range: &str) -> SetResult {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(format!("must be finite, in {range}, got {v}"))
    }
}

fn positive(v: f64, unit: &str) -> SetResult {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("must be finite and > 0 {unit}, got {v}"))
    }
}

fn scene_mut(d: &mut Data) -> &mut Scene {
    &mut d.scene
}

use Causality as C;
use Variability as V;

const INPUT: (Causality, Variability, Option<Initial>) = (C::Input, V::Continuous, None);
const OUTPUT_REAL: (Causality, Variability, Option<Initial>) =
    (C::Output, V::Continuous, Some(Initial::Calculated));
const OUTPUT_INT: (Causality, Variability, Option<Initial>) =
    (C::Output, V::Discrete, Some(Initial::Calculated));
const PARAM: (Causality, Variability, Option<Initial>) =
    (C::Parameter, V::Fixed, Some(Initial::Exact));

macro_rules! var {
    ($vr:expr, $name:expr, $kind:expr, $unit:expr, $start:expr, $key:expr, $desc:expr, $access:expr) => {
        Variable {
            vr: $vr,
            name: $name,
            causality: $kind.0,
            variability: $kind.1,
            initial: $kind.2,
            unit: $unit,
            start: $start,
            scene_key: $key,
            description: $desc,
            access: $access,
        }
    };
}

/// All variables, in modelDescription.xml order.
pub static VARIABLES: &[Variable] = &[
    // ---- inputs: the particle of the next impact (latched when an impact starts) ----
    var!(1, "particle_velocity", INPUT, Some("m/s"), Some(Start::Real(500.0)), None,
        "Impact speed of the particle, normal to the substrate, towards it, m/s (in [1e-3, 3000]); latched when an impact starts",
        Access::Real {
            get: |d| d.inputs.velocity,
            set: Some(|d, v| { set_input("particle_velocity", v)?; d.inputs.velocity = v; Ok(()) }),
        }),
    var!(2, "particle_diameter", INPUT, Some("m"), Some(Start::Real(20e-6)), None,
        "Particle diameter, m (1e-7 to 0.1); latched when an impact starts",
        Access::Real {
            get: |d| d.inputs.diameter,
            set: Some(|d, v| { set_input("particle_diameter", v)?; d.inputs.diameter = v; Ok(()) }),
        }),
    var!(3, "particle_temperature", INPUT, Some("K"), Some(Start::Real(293.0)), None,
        "Particle temperature, K (> 0, below the particle material's melting point); latched when an impact starts",
        Access::Real {
            get: |d| d.inputs.temperature,
            set: Some(|d, v| { set_input("particle_temperature", v)?; d.inputs.temperature = v; Ok(()) }),
        }),
    // ---- outputs: the current impact (held once it is decided) ----
    var!(10, "sticking_state", OUTPUT_INT, None, None, None,
        "Outcome of the current impact: 0 undecided, 1 stuck, 2 rebounded, 3 fragmented (largest intact fragment below half the particle mass; damage scenes)",
        Access::Integer {
            get: |d| d.outputs().map(|o| o.outcome).unwrap_or(Outcome::Undecided).code(),
            set: None,
        }),
    var!(11, "rebound_velocity", OUTPUT_REAL, Some("m/s"), None, None,
        "Particle centre-of-mass velocity normal to the substrate after separation, m/s, positive away from it (0 unless rebounded)",
        Access::Real { get: |d| out(d, |o| o.rebound_velocity), set: None }),
    var!(12, "adhesion_energy", OUTPUT_REAL, Some("J"), None, None,
        "Energy dissipated by the adhesion links, J",
        Access::Real { get: |d| out(d, |o| o.adhesion_energy), set: None }),
    var!(13, "plastic_work", OUTPUT_REAL, Some("J"), None, None,
        "Plastic work, J",
        Access::Real { get: |d| out(d, |o| o.plastic_work), set: None }),
    var!(14, "max_temperature", OUTPUT_REAL, Some("K"), None, None,
        "Highest particle temperature reached, K",
        Access::Real {
            // before the first impact exists (initialization mode): the particle's temperature
            get: |d| d.outputs().map_or(d.inputs.temperature, |o| o.max_temperature),
            set: None,
        }),
    var!(15, "energy_error", OUTPUT_REAL, Some("1"), None, None,
        "Relative energy-ledger error |E - E0| / E0 (dimensionless)",
        Access::Real { get: |d| out(d, |o| o.energy_error), set: None }),
    var!(16, "restitution", OUTPUT_REAL, Some("1"), None, None,
        "Coefficient of restitution rebound_velocity / impact velocity (dimensionless)",
        Access::Real { get: |d| out(d, |o| o.restitution), set: None }),
    var!(17, "contact_time", OUTPUT_REAL, Some("s"), None, None,
        "Time from first to last contact of the current impact, s",
        Access::Real { get: |d| out(d, |o| o.contact_time), set: None }),
    var!(18, "impact_count", OUTPUT_INT, None, None, None,
        "Number of impacts started so far, 1 from initialization mode on (the impact fmi2ExitInitializationMode starts at the start time); the current impact's number",
        Access::Integer {
            // in initialization mode, the value at the start time (FMI 2.0: a calculated
            // initial unknown): the first impact, which fmi2ExitInitializationMode starts there
            get: |d| d.stream.as_ref().map(|s| s.count() as i32).unwrap_or(1),
            set: None,
        }),
    // ---- parameters (fixed): the scene ----
    var!(100, "particle_material", PARAM, None, Some(Start::Str("Cu-OFHC")), Some("particle.material"),
        "Particle material name (library or [materials.NAME] of the scene text)",
        Access::Str {
            get: |d| d.scene.particle.material.clone(),
            set: Some(|d, s| { scene_mut(d).particle.material = s.to_string(); Ok(()) }),
        }),
    var!(101, "substrate_material", PARAM, None, Some(Start::Str("Cu-OFHC")), Some("substrate.material"),
        "Substrate material name (for substrate_kind \"sph\")",
        Access::Str {
            get: |d| d.scene.substrate.material.clone(),
            set: Some(|d, s| { scene_mut(d).substrate.material = s.to_string(); Ok(()) }),
        }),
    var!(102, "substrate_kind", PARAM, None, Some(Start::Str("sph")), Some("substrate.kind"),
        "Substrate kind: \"rigid\" (frictionless wall at z = 0) or \"sph\" (deformable TLSPH block)",
        Access::Str {
            get: |d| kind_str(d.scene.substrate.kind).to_string(),
            set: Some(|d, s| { scene_mut(d).substrate.kind = parse_kind(s)?; Ok(()) }),
        }),
    var!(103, "substrate_temperature", PARAM, Some("K"), Some(Start::Real(293.0)), Some("substrate.temperature"),
        "Initial substrate temperature, K",
        Access::Real {
            get: |d| d.scene.substrate.temperature,
            set: Some(|d, v| { positive(v, "K")?; scene_mut(d).substrate.temperature = v; Ok(()) }),
        }),
    var!(104, "resolution", PARAM, None, Some(Start::Integer(12)), Some("numerics.resolution"),
        "SPH particles across the particle diameter (dimensionless), 4..=200",
        Access::Integer {
            get: |d| d.scene.numerics.resolution as i32,
            set: Some(|d, v| {
                let r = u32::try_from(v)
                    .ok()
                    .filter(|r| (4..=200).contains(r))
                    .ok_or_else(|| format!("must be an integer in [4, 200] (particles across the diameter), got {v}"))?;
                // explicit: an accuracy preset set before or after leaves it alone
                scene_mut(d).numerics.resolution = r;
                Ok(())
            }),
        }),
    var!(105, "adhesion_energy_density", PARAM, Some("J/m2"), Some(Start::Real(20.0)), Some("adhesion.energy"),
        "Effective adhesion (bonding) energy G_adh, J/m2 (in [0, 1e4])",
        Access::Real {
            get: |d| d.scene.adhesion.energy,
            set: Some(|d, v| { within(v, (0.0, 1e4), "[0, 1e4] J/m2")?; scene_mut(d).adhesion.energy = v; Ok(()) }),
        }),
    var!(106, "adhesion_stress", PARAM, Some("Pa"), Some(Start::Real(200e6)), Some("adhesion.stress"),
        "Dugdale adhesion stress sigma_adh, Pa (in [1e5, 1e11]; critical opening G_adh / sigma_adh)",
        Access::Real {
            get: |d| d.scene.adhesion.stress,
            set: Some(|d, v| { within(v, (1e5, 1e11), "[1e5, 1e11] Pa")?; scene_mut(d).adhesion.stress = v; Ok(()) }),
        }),
    var!(107, "effect_plasticity", PARAM, None, Some(Start::Boolean(true)), Some("effects.plasticity"),
        "Johnson-Cook plasticity (false: elastic)",
        Access::Boolean {
            get: |d| d.scene.effects.plasticity,
            set: Some(|d, b| { scene_mut(d).effects.plasticity = b; Ok(()) }),
        }),
    var!(108, "effect_strain_rate", PARAM, None, Some(Start::Boolean(true)), Some("effects.strain_rate"),
        "Strain-rate hardening term of Johnson-Cook",
        Access::Boolean {
            get: |d| d.scene.effects.strain_rate,
            set: Some(|d, b| { scene_mut(d).effects.strain_rate = b; Ok(()) }),
        }),
    var!(109, "effect_thermal", PARAM, None, Some(Start::Boolean(true)), Some("effects.thermal"),
        "Adiabatic heating and thermal softening",
        Access::Boolean {
            get: |d| d.scene.effects.thermal,
            set: Some(|d, b| { scene_mut(d).effects.thermal = b; Ok(()) }),
        }),
    var!(110, "effect_damage", PARAM, None, Some(Start::Boolean(false)), Some("effects.damage"),
        "Damage (model from the scene's [damage] table)",
        Access::Boolean {
            get: |d| d.scene.effects.damage,
            set: Some(|d, b| { scene_mut(d).effects.damage = b; Ok(()) }),
        }),
    var!(111, "effect_adhesion", PARAM, None, Some(Start::Boolean(true)), Some("effects.adhesion"),
        "Dugdale adhesion between particle and substrate",
        Access::Boolean {
            get: |d| d.scene.effects.adhesion,
            set: Some(|d, b| { scene_mut(d).effects.adhesion = b; Ok(()) }),
        }),
    var!(112, "contact_method", PARAM, None, Some(Start::Str("lagrange")), Some("contact.method"),
        "Pinball contact: \"lagrange\" (Lagrange multipliers) or \"penalty\"",
        Access::Str {
            get: |d| method_str(d.scene.contact.method).to_string(),
            set: Some(|d, s| { scene_mut(d).contact.method = parse_method(s)?; Ok(()) }),
        }),
    var!(113, "end_time", PARAM, Some("s"), Some(Start::Real(300e-9)), Some("numerics.end_time"),
        "Longest simulated time of one impact, s (an impact ends earlier once decided)",
        Access::Real {
            get: |d| d.scene.numerics.end_time,
            set: Some(|d, v| { positive(v, "s")?; scene_mut(d).numerics.end_time = v; Ok(()) }),
        }),
    var!(114, "scene", PARAM, None, Some(Start::Str("")), None,
        "Scene TOML text supplying every key it sets, except those of the parameters set explicitly through fmi2Set* to a value other than their start value (those win; each key the text sets to another value is logged as a warning at fmi2ExitInitializationMode, and so is each parameter set to its start value that the text or a preset replaces); empty: the parameters on the default scene resources/default.toml. The inputs still drive each impact's particle",
        Access::Str {
            get: |d| d.scene_text.clone(),
            set: Some(|d, s| { d.scene_text = s.to_string(); Ok(()) }),
        }),
    var!(115, "accuracy", PARAM, None, Some(Start::Str("")), Some("numerics.accuracy"),
        "Accuracy preset: \"draft\", \"standard\" or \"fine\" (sets the Courant number, and the resolution unless resolution is set explicitly: an explicit resolution wins whatever the order of the fmi2Set calls, as beside accuracy in a scene file, unless it is set to its start value, which counts as not set (a warning at fmi2ExitInitializationMode says so); empty: no preset, the resolution as set or its start value and the default Courant number). Measured on the default scene (2 threads, the 2-core build host): draft = resolution 8, Courant 0.5, about 1 s per impact, rebound velocity without adhesion 42 % above resolution 28 (79 % above 40); standard = 16, 0.45, 10-19 s, within 1.6 % of 28 (24 % above 40); fine = 24, 0.3, about 130 s, within 1.0 % of 28 (25 % above 40). Neither the rebound (it drops from resolution 32 on) nor the critical diameter (11.86-12.07 / 29.02-29.47 / 34.90-35.89 um at 500 m/s) is converged at any preset: README, What accuracy costs",
        Access::Str {
            get: |d| d.scene.numerics.accuracy.map_or("", |a| a.name()).to_string(),
            set: Some(|d, s| {
                let a = match s {
                    "" => None,
                    _ => Some(Accuracy::from_name(s).ok_or_else(|| {
                        format!("must be \"draft\", \"standard\", \"fine\" or empty, got \"{s}\"")
                    })?),
                };
                d.set_accuracy(a);
                Ok(())
            }),
        }),
];

/// The variable with value reference `vr` of base type `ty`.
pub fn lookup(vr: u32, ty: BaseType) -> Option<&'static Variable> {
    VARIABLES.iter().find(|v| v.vr == vr && v.base_type() == ty)
}

/// The `min` / `max` attributes a variable declares (exact texts, inclusive, as FMI 2.0's
/// are): the ranges the scene enforces where they are inclusive and fixed (a temperature's
/// bound depends on the material's melting point, a strictly positive one cannot be written
/// inclusively). Test `declared_ranges_are_the_enforced_ones`.
pub fn declared_range(name: &str) -> (Option<&'static str>, Option<&'static str>) {
    match name {
        "particle_velocity" => (Some("1e-3"), Some("3000")),
        "particle_diameter" => (Some("1e-7"), Some("0.1")),
        "resolution" => (Some("4"), Some("200")),
        "adhesion_energy_density" => (Some("0"), Some("1e4")),
        "adhesion_stress" => (Some("1e5"), Some("1e11")),
        _ => (None, None),
    }
}

/// Log categories: (name, description). `logStatusWarning`, `logStatusError` and
/// `logStatusFatal` are always on.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logEvents", "Impacts started and decided, initialization"),
    ("logStatusWarning", "Warnings (always logged)"),
    (
        "logStatusDiscard",
        "Status queries the FMU cannot answer (fmi2Discard)",
    ),
    ("logStatusError", "Errors (always logged)"),
    ("logStatusFatal", "Fatal errors (always logged)"),
    ("logAll", "Everything, including every doStep"),
];

/// Units used by the table: (name, SI base-unit exponents kg, m, s, K).
pub const UNITS: &[(&str, [i32; 4])] = &[
    ("1", [0, 0, 0, 0]),
    ("J", [1, 2, -2, 0]),
    ("J/m2", [1, 0, -2, 0]),
    ("K", [0, 0, 0, 1]),
    ("Pa", [1, -1, -2, 0]),
    ("m", [0, 1, 0, 0]),
    ("m/s", [0, 1, -1, 0]),
    ("s", [0, 0, 1, 0]),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn set_str(d: &mut Data, vr: u32, s: &str) -> SetResult {
        match &lookup(vr, BaseType::String).unwrap().access {
            Access::Str { set: Some(f), .. } => f(d, s),
            _ => unreachable!("variable {vr} is a settable string"),
        }
    }

    /// As fmi2SetInteger does: the setter, then the key marked as set explicitly.
    fn set_int(d: &mut Data, vr: u32, v: i32) -> SetResult {
        let var = lookup(vr, BaseType::Integer).unwrap();
        match &var.access {
            Access::Integer { set: Some(f), .. } => f(d, v)?,
            _ => unreachable!("variable {vr} is a settable integer"),
        }
        d.explicit.insert(var.scene_key.unwrap().to_string());
        Ok(())
    }

    /// Clearing `accuracy` leaves no trace of the preset it replaces: the resolution is the
    /// one given through `resolution` (or its start value) and the Courant number the
    /// default scene's, not the preset's.
    #[test]
    fn clearing_the_preset_restores_what_the_parameters_give() {
        let default = Scene::default_scene();
        let mut d = Data::new(&default);
        set_str(&mut d, 115, "draft").unwrap();
        let (res, cfl) = Accuracy::Draft.numerics();
        assert_eq!(
            (d.scene.numerics.resolution, d.scene.numerics.cfl),
            (res, cfl)
        );
        set_str(&mut d, 115, "").unwrap();
        assert_eq!(d.scene.numerics.accuracy, None);
        assert_eq!(d.scene.numerics.resolution, default.numerics.resolution);
        assert_eq!(d.scene.numerics.cfl, default.numerics.cfl);

        set_int(&mut d, 104, 10).unwrap();
        set_str(&mut d, 115, "fine").unwrap();
        assert_eq!(d.scene.numerics.resolution, 10, "explicit resolution kept");
        assert_eq!(d.scene.numerics.cfl, Accuracy::Fine.numerics().1);
        set_str(&mut d, 115, "").unwrap();
        assert_eq!(d.scene.numerics.resolution, 10);
        assert_eq!(d.scene.numerics.cfl, default.numerics.cfl);
        // A refused resolution changes nothing, the remembered one included.
        assert!(set_int(&mut d, 104, 2).is_err());
        set_str(&mut d, 115, "").unwrap();
        assert_eq!(d.scene.numerics.resolution, 10);
    }

    /// `accuracy` and an explicit `resolution` give the same parameters in either order: the
    /// explicit resolution, the preset's Courant number.
    #[test]
    fn accuracy_and_resolution_commute() {
        let default = Scene::default_scene();
        let mut a = Data::new(&default);
        set_str(&mut a, 115, "draft").unwrap();
        set_int(&mut a, 104, 20).unwrap();
        let mut b = Data::new(&default);
        set_int(&mut b, 104, 20).unwrap();
        set_str(&mut b, 115, "draft").unwrap();
        for d in [&a, &b] {
            let n = &d.scene.numerics;
            assert_eq!(
                (n.accuracy, n.resolution, n.cfl),
                (Some(Accuracy::Draft), 20, Accuracy::Draft.numerics().1)
            );
        }
    }
}

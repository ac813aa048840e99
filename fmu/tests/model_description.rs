//! The variable table and the committed modelDescription.xml agree, and the table is sound.

use coldspray_fmu::model::{parse_scene, Data};
use coldspray_fmu::variables::{Access, BaseType, Causality, Start, GUID, UNITS, VARIABLES};
use coldspray_fmu::xml::model_description;
use std::collections::HashSet;
use std::path::PathBuf;

fn committed_xml() -> String {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../modeldescription/modelDescription.xml");
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

/// Regenerating modelDescription.xml from the table gives the committed file byte for byte
/// (fix: `cargo run --release -p coldspray-fmu --bin gen_model_description`).
#[test]
fn model_description_is_not_stale() {
    assert!(
        committed_xml() == model_description(),
        "modeldescription/modelDescription.xml is stale: run \
         `cargo run --release -p coldspray-fmu --bin gen_model_description`"
    );
}

/// Value references are unique per base type (FMI 2.0 §2.2.7), and here even across types.
#[test]
fn value_references_are_unique() {
    let mut per_type = HashSet::new();
    let mut all = HashSet::new();
    for v in VARIABLES {
        assert!(
            per_type.insert((v.base_type(), v.vr)),
            "duplicate vr {} for {}",
            v.vr,
            v.name
        );
        assert!(
            all.insert(v.vr),
            "vr {} of {} reused across types",
            v.vr,
            v.name
        );
    }
    let names: HashSet<_> = VARIABLES.iter().map(|v| v.name).collect();
    assert_eq!(
        names.len(),
        VARIABLES.len(),
        "variable names are not unique"
    );
}

/// Every output has a getter and no setter; every input and parameter has a setter.
#[test]
fn outputs_have_getters_inputs_and_parameters_have_setters() {
    let data = Data::new(&parse_scene(coldspray::scene::DEFAULT_SCENE).unwrap());
    for v in VARIABLES {
        let has_setter = match v.access {
            Access::Real { get, set } => {
                let _ = get(&data);
                set.is_some()
            }
            Access::Integer { get, set } => {
                let _ = get(&data);
                set.is_some()
            }
            Access::Boolean { get, set } => {
                let _ = get(&data);
                set.is_some()
            }
            Access::Str { get, set } => {
                let _ = get(&data);
                set.is_some()
            }
        };
        match v.causality {
            Causality::Output => assert!(!has_setter, "output {} has a setter", v.name),
            _ => assert!(has_setter, "{} cannot be set", v.name),
        }
    }
    let outputs: Vec<_> = VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .map(|v| v.name)
        .collect();
    assert_eq!(
        outputs,
        [
            "sticking_state",
            "rebound_velocity",
            "adhesion_energy",
            "plastic_work",
            "max_temperature",
            "energy_error",
            "restitution",
            "contact_time",
            "impact_count"
        ]
    );
}

/// The GUID written in the XML is the one fmi2Instantiate checks.
#[test]
fn guid_in_xml_equals_binary_guid() {
    let xml = committed_xml();
    let i = xml.find(" guid=\"").expect("no guid attribute") + 7;
    let j = xml[i..].find('"').unwrap() + i;
    assert_eq!(&xml[i..j], GUID);
}

/// Every start value in the table equals the default scene's value (examples/default.toml,
/// which build.sh ships as resources/default.toml), so the XML never lies about defaults.
#[test]
fn start_values_equal_default_scene() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/default.toml"),
    )
    .unwrap();
    let data = Data::new(&parse_scene(&text).unwrap());
    for v in VARIABLES {
        let Some(start) = v.start else {
            assert_eq!(v.causality, Causality::Output, "{} has no start", v.name);
            continue;
        };
        match (start, v.access) {
            (Start::Real(x), Access::Real { get, .. }) => assert_eq!(get(&data), x, "{}", v.name),
            (Start::Integer(x), Access::Integer { get, .. }) => {
                assert_eq!(get(&data), x, "{}", v.name)
            }
            (Start::Boolean(x), Access::Boolean { get, .. }) => {
                assert_eq!(get(&data), x, "{}", v.name)
            }
            (Start::Str(x), Access::Str { get, .. }) => assert_eq!(get(&data), x, "{}", v.name),
            _ => panic!("{}: start value of the wrong type", v.name),
        }
    }
}

/// Every unit used is defined in UnitDefinitions, and only Real variables carry units.
#[test]
fn units_are_defined() {
    let defined: HashSet<_> = UNITS.iter().map(|u| u.0).collect();
    for v in VARIABLES {
        if let Some(u) = v.unit {
            assert!(defined.contains(u), "unit {u} of {} is not defined", v.name);
            assert_eq!(v.base_type(), BaseType::Real, "{} has a unit", v.name);
        }
    }
}

/// The FMU's default scene (examples/default.toml, shipped as resources/default.toml) equals
/// the scene defaults the CLI fills in for keys a scene file leaves out, so a partial scene
/// means the same thing to the FMU's `scene` parameter and to `coldspray impact FILE`.
#[test]
fn default_toml_equals_scene_defaults() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/default.toml"),
    )
    .unwrap();
    assert_eq!(parse_scene(&text).unwrap(), coldspray::Scene::default());
}

/// Every `min` / `max` the modelDescription declares is where the scene's own check draws
/// the line: the bound itself is accepted, a value just beyond it refused (a velocity's,
/// diameter's, resolution's and adhesion energy's), so importers that check the declared
/// range refuse exactly what the FMU would.
#[test]
fn declared_ranges_are_the_enforced_ones() {
    let mut checked = 0;
    for v in VARIABLES {
        let (min, max) = coldspray_fmu::variables::declared_range(v.name);
        if min.is_none() && max.is_none() {
            continue;
        }
        let key = match v.name {
            "particle_velocity" => "particle.velocity",
            "particle_diameter" => "particle.diameter",
            "particle_temperature" => "particle.temperature",
            _ => v
                .scene_key
                .expect("a declared range belongs to a scene key"),
        };
        let integer = v.base_type() == BaseType::Integer;
        let with = |x: f64| {
            let mut s = coldspray::Scene::default_scene();
            let text = if integer {
                format!("{}", x as i64)
            } else {
                format!("{x:e}")
            };
            s.set(key, &text).and_then(|()| s.validate())
        };
        for (bound, outward) in [(min, -1.0), (max, 1.0)] {
            let Some(b) = bound else { continue };
            let b: f64 = b.parse().unwrap();
            // the bound passes the range check (at resolution 200 the default scene is then
            // too large for memory: a size check, not the range)
            assert!(
                matches!(with(b), Ok(()) | Err(coldspray::Error::TooLarge(_))),
                "{}: its bound {b} is refused: {:?}",
                v.name,
                with(b)
            );
            let beyond = if integer {
                b + outward
            } else if b == 0.0 {
                outward * 1e-12
            } else {
                b * (1.0 + outward * 1e-9 * b.signum())
            };
            assert!(
                matches!(with(beyond), Err(coldspray::Error::InvalidScene { ref field, .. }) if field == key),
                "{}: {beyond} beyond {b}: {:?}",
                v.name,
                with(beyond)
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 10, "bounds checked");
}

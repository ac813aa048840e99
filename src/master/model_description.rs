//! The part of an FMI 2.0 `modelDescription.xml` the master needs: identity, the co-simulation
//! model identifier, the default experiment and the scalar variables.

use anyhow::{anyhow, bail, Context, Result};
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;
use std::collections::HashMap;

/// Base type of a scalar variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
    Enumeration,
}

/// Causality of a scalar variable (FMI 2.0 §2.2.7; default `local`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
    Independent,
}

impl Causality {
    fn parse(s: &str) -> Result<Causality> {
        Ok(match s {
            "parameter" => Causality::Parameter,
            "calculatedParameter" => Causality::CalculatedParameter,
            "input" => Causality::Input,
            "output" => Causality::Output,
            "local" => Causality::Local,
            "independent" => Causality::Independent,
            other => bail!("unknown causality `{other}`"),
        })
    }
}

/// One `<ScalarVariable>`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    pub causality: Causality,
    /// `constant`, `fixed`, `tunable`, `discrete` or `continuous` (as written; default
    /// `continuous`).
    pub variability: String,
    /// The `initial` attribute as written (`exact`, `approx` or `calculated`), if any.
    pub initial: Option<String>,
    pub var_type: VarType,
    /// The `start` attribute as written, if any.
    pub start: Option<String>,
    /// The `unit` attribute of a Real, if any, or else that of the SimpleType its
    /// `declaredType` names.
    pub unit: Option<String>,
    pub description: Option<String>,
}

/// `<DefaultExperiment>`, times in s.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DefaultExperiment {
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    pub step_size: Option<f64>,
}

/// A parsed `modelDescription.xml` (co-simulation part).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub model_name: String,
    pub guid: String,
    /// `<CoSimulation modelIdentifier>`: the shared library's file stem.
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
    pub default_experiment: Option<DefaultExperiment>,
    /// In document order (FMI indices are 1-based positions in this list).
    pub variables: Vec<ScalarVariable>,
    /// `<LogCategories>`: the names fmi2SetDebugLogging accepts.
    pub log_categories: Vec<String>,
}

impl ModelDescription {
    /// The variable called `name`.
    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The variables of one causality, in document order.
    pub fn with_causality(&self, c: Causality) -> impl Iterator<Item = &ScalarVariable> {
        self.variables.iter().filter(move |v| v.causality == c)
    }

    /// Parses the XML text of a `modelDescription.xml`.
    pub fn parse(xml: &str) -> Result<ModelDescription> {
        let mut reader = Reader::from_str(xml);
        reader.config_mut().trim_text(true);

        let mut root: Option<HashMap<String, String>> = None;
        let mut cosim: Option<HashMap<String, String>> = None;
        let mut default_experiment = None;
        let mut variables = Vec::new();
        let mut log_categories = Vec::new();
        // The ScalarVariable being read (its attributes), waiting for its type element.
        let mut current: Option<HashMap<String, String>> = None;
        // TypeDefinitions: the SimpleType being read, and each Real type's unit by name
        let mut simple_type: Option<String> = None;
        let mut type_units: HashMap<String, String> = HashMap::new();
        // per variable, the declaredType its type element names
        let mut declared: Vec<Option<String>> = Vec::new();

        loop {
            let event = reader.read_event().with_context(|| {
                format!(
                    "modelDescription.xml: XML error at byte {}",
                    reader.error_position()
                )
            })?;
            let (start, is_empty) = match &event {
                Event::Start(e) => (Some(e), false),
                Event::Empty(e) => (Some(e), true),
                Event::End(e) => {
                    if e.name().as_ref() == b"SimpleType" {
                        simple_type = None;
                    }
                    if e.name().as_ref() == b"ScalarVariable" {
                        if let Some(attrs) = current.take() {
                            bail!(
                                "modelDescription.xml: ScalarVariable `{}` has no type element",
                                attrs.get("name").map_or("?", String::as_str)
                            );
                        }
                    }
                    (None, false)
                }
                Event::Eof => break,
                _ => (None, false),
            };
            let Some(e) = start else { continue };
            match e.name().as_ref() {
                b"fmiModelDescription" => root = Some(attributes(e)?),
                b"CoSimulation" => cosim = Some(attributes(e)?),
                b"SimpleType" if !is_empty => simple_type = attributes(e)?.remove("name"),
                b"Category" => {
                    if let Some(name) = attributes(e)?.remove("name") {
                        log_categories.push(name);
                    }
                }
                b"DefaultExperiment" => {
                    let a = attributes(e)?;
                    let num = |k: &str| -> Result<Option<f64>> {
                        a.get(k)
                            .map(|v| {
                                v.trim().parse::<f64>().with_context(|| {
                                    format!("DefaultExperiment {k}=\"{v}\" is not a number")
                                })
                            })
                            .transpose()
                    };
                    default_experiment = Some(DefaultExperiment {
                        start_time: num("startTime")?,
                        stop_time: num("stopTime")?,
                        tolerance: num("tolerance")?,
                        step_size: num("stepSize")?,
                    });
                }
                b"ScalarVariable" => {
                    let a = attributes(e)?;
                    if is_empty {
                        bail!(
                            "modelDescription.xml: ScalarVariable `{}` has no type element",
                            a.get("name").map_or("?", String::as_str)
                        );
                    }
                    current = Some(a);
                }
                name @ (b"Real" | b"Integer" | b"Boolean" | b"String" | b"Enumeration") => {
                    // Type elements also occur in TypeDefinitions: only those inside a
                    // ScalarVariable matter here.
                    if let Some(sv) = current.take() {
                        let var_type = match name {
                            b"Real" => VarType::Real,
                            b"Integer" => VarType::Integer,
                            b"Boolean" => VarType::Boolean,
                            b"String" => VarType::String,
                            _ => VarType::Enumeration,
                        };
                        let mut ty = attributes(e)?;
                        declared.push(ty.remove("declaredType"));
                        variables.push(scalar_variable(sv, var_type, ty)?);
                    } else if let (Some(t), b"Real") = (&simple_type, name) {
                        if let Some(u) = attributes(e)?.remove("unit") {
                            type_units.insert(t.clone(), u);
                        }
                    }
                }
                _ => {}
            }
        }

        // a unit given by the declared type (the Reference FMUs declare theirs so)
        for (v, d) in variables.iter_mut().zip(&declared) {
            if v.unit.is_none() && v.var_type == VarType::Real {
                v.unit = d.as_ref().and_then(|d| type_units.get(d)).cloned();
            }
        }
        let root = root.ok_or_else(|| anyhow!("modelDescription.xml: no <fmiModelDescription>"))?;
        let get = |k: &str| -> Result<String> {
            root.get(k)
                .cloned()
                .ok_or_else(|| anyhow!("modelDescription.xml: fmiModelDescription has no `{k}`"))
        };
        let fmi_version = get("fmiVersion")?;
        if fmi_version != "2.0" {
            bail!("modelDescription.xml: fmiVersion is `{fmi_version}`, this master runs FMI 2.0");
        }
        let cosim = cosim.ok_or_else(|| {
            anyhow!(
                "modelDescription.xml: no <CoSimulation>: the FMU does not support co-simulation"
            )
        })?;
        let model_identifier = cosim
            .get("modelIdentifier")
            .cloned()
            .ok_or_else(|| anyhow!("modelDescription.xml: CoSimulation has no modelIdentifier"))?;
        // it names the shared library inside the FMU: a C identifier, never a path
        let mut chars = model_identifier.chars();
        if !(chars
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
            && chars.all(|c| c.is_ascii_alphanumeric() || c == '_'))
        {
            bail!(
                "modelDescription.xml: modelIdentifier \"{model_identifier}\" is not a C identifier"
            );
        }
        Ok(ModelDescription {
            fmi_version,
            model_name: get("modelName")?,
            guid: get("guid")?,
            model_identifier,
            can_handle_variable_step: cosim
                .get("canHandleVariableCommunicationStepSize")
                .is_some_and(|v| v == "true" || v == "1"), // xs:boolean
            default_experiment,
            variables,
            log_categories,
        })
    }
}

fn attributes(e: &BytesStart) -> Result<HashMap<String, String>> {
    let mut map = HashMap::new();
    for a in e.attributes() {
        let a = a.context("modelDescription.xml: malformed attribute")?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a
            .unescape_value()
            .context("modelDescription.xml: malformed attribute value")?
            .into_owned();
        map.insert(key, value);
    }
    Ok(map)
}

fn scalar_variable(
    mut sv: HashMap<String, String>,
    var_type: VarType,
    mut ty: HashMap<String, String>,
) -> Result<ScalarVariable> {
    let name = sv
        .remove("name")
        .ok_or_else(|| anyhow!("modelDescription.xml: a ScalarVariable has no name"))?;
    let value_reference = sv
        .get("valueReference")
        .ok_or_else(|| anyhow!("ScalarVariable `{name}` has no valueReference"))?
        .trim()
        .parse::<u32>()
        .with_context(|| format!("ScalarVariable `{name}`: valueReference is not a u32"))?;
    let causality = Causality::parse(sv.get("causality").map_or("local", String::as_str))
        .with_context(|| format!("ScalarVariable `{name}`"))?;
    Ok(ScalarVariable {
        variability: sv
            .remove("variability")
            .unwrap_or_else(|| "continuous".into()),
        initial: sv.remove("initial"),
        description: sv.remove("description"),
        start: ty.remove("start"),
        unit: ty.remove("unit"),
        name,
        value_reference,
        causality,
        var_type,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="ColdSprayImpact" guid="{abc-123}"
  generationTool="test" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="ColdSprayImpact" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit></UnitDefinitions>
  <TypeDefinitions><SimpleType name="Speed"><Real unit="m/s"/></SimpleType></TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="3e-7" stepSize="1e-9"/>
  <ModelVariables>
    <ScalarVariable name="particle_velocity" valueReference="1" causality="input"
        variability="continuous" description="a &lt;b&gt; c">
      <Real start="500" unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="sticking_state" valueReference="1" causality="output" variability="discrete">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="x" valueReference="7"><Real/></ScalarVariable>
    <ScalarVariable name="v" valueReference="8" causality="output"><Real declaredType="Speed"/></ScalarVariable>
    <ScalarVariable name="w" valueReference="9" causality="output"><Real declaredType="Speed" unit="km/h"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/></Outputs></ModelStructure>
</fmiModelDescription>"#;

    /// The parser reads identity, co-simulation attributes, the default experiment and the
    /// variables (with FMI's defaults for a missing causality/variability) of a small document.
    #[test]
    fn parses_a_small_model_description() {
        let md = ModelDescription::parse(XML).unwrap();
        assert_eq!(md.guid, "{abc-123}");
        assert_eq!(md.model_name, "ColdSprayImpact");
        assert_eq!(md.model_identifier, "ColdSprayImpact");
        assert!(md.can_handle_variable_step);
        let de = md.default_experiment.unwrap();
        assert_eq!(de.stop_time, Some(3e-7));
        assert_eq!(de.step_size, Some(1e-9));
        assert_eq!(md.variables.len(), 5);
        // a unit from the declared type, unless the variable gives its own
        assert_eq!(md.variable("v").unwrap().unit.as_deref(), Some("m/s"));
        assert_eq!(md.variable("w").unwrap().unit.as_deref(), Some("km/h"));
        let v = md.variable("particle_velocity").unwrap();
        assert_eq!(v.var_type, VarType::Real);
        assert_eq!(v.causality, Causality::Input);
        assert_eq!(v.start.as_deref(), Some("500"));
        assert_eq!(v.unit.as_deref(), Some("m/s"));
        assert_eq!(v.description.as_deref(), Some("a <b> c"));
        let s = md.variable("sticking_state").unwrap();
        assert_eq!(
            (s.var_type, s.causality, s.value_reference),
            (VarType::Integer, Causality::Output, 1)
        );
        let x = md.variable("x").unwrap();
        assert_eq!(
            (x.causality, x.variability.as_str()),
            (Causality::Local, "continuous")
        );
    }

    /// A model-exchange-only description is rejected with a reason.
    #[test]
    fn rejects_missing_cosimulation() {
        let xml = XML.replace(
            r#"<CoSimulation modelIdentifier="ColdSprayImpact" canHandleVariableCommunicationStepSize="true"/>"#,
            r#"<ModelExchange modelIdentifier="M"/>"#,
        );
        let err = ModelDescription::parse(&xml).unwrap_err().to_string();
        assert!(err.contains("co-simulation"), "{err}");
    }

    /// The modelIdentifier names the library to load inside the FMU: a path is refused; an
    /// xs:boolean may be written "1".
    #[test]
    fn model_identifier_must_be_a_c_identifier() {
        let cosim =
            r#"modelIdentifier="ColdSprayImpact" canHandleVariableCommunicationStepSize="true""#;
        for bad in ["../../x", "lib/x", "9abc", ""] {
            let xml = XML.replace(
                cosim,
                &format!(
                    r#"modelIdentifier="{bad}" canHandleVariableCommunicationStepSize="true""#
                ),
            );
            let err = ModelDescription::parse(&xml).unwrap_err().to_string();
            assert!(err.contains("not a C identifier"), "{bad}: {err}");
        }
        let one = XML.replace(
            cosim,
            r#"modelIdentifier="_Cs2" canHandleVariableCommunicationStepSize="1""#,
        );
        let md = ModelDescription::parse(&one).unwrap();
        assert!(md.can_handle_variable_step && md.model_identifier == "_Cs2");
    }
}

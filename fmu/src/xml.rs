//! modelDescription.xml, written from the variable table. The committed copy lives at
//! `modeldescription/modelDescription.xml`; `cargo run -p coldspray-fmu --bin
//! gen_model_description` rewrites it and a test fails when it is stale.

use crate::variables::{
    Causality, Initial, Start, Variability, GUID, LOG_CATEGORIES, MODEL_IDENTIFIER, MODEL_NAME,
    UNITS, VARIABLES,
};
use std::fmt::Write;

/// Default experiment: start time, stop time, communication step, s.
pub const DEFAULT_EXPERIMENT: (f64, f64, f64) = (0.0, 300e-9, 1e-9);

/// Escapes `s` for an XML attribute value.
pub fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            '\n' => o.push_str("&#10;"),
            c => o.push(c),
        }
    }
    o
}

/// Formats a real for the XML: shortest text that parses back to the same f64.
pub fn real(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e7).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

/// The complete modelDescription.xml text.
pub fn model_description() -> String {
    let mut x = String::new();
    let w = &mut x;
    let version = env!("CARGO_PKG_VERSION");
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(w, "<!-- Generated from the variable table in fmu/src/variables.rs by gen_model_description. Do not edit. -->");
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{MODEL_NAME}" guid="{GUID}" description="Cold-spray particle impact (TLSPH, Johnson-Cook, pinball contact, Dugdale adhesion): a stream of particle impacts, one per input change" generationTool="coldspray-fmu {version}" version="{version}" variableNamingConvention="structured" numberOfEventIndicators="0">"#
    );
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#
    );

    let _ = writeln!(w, "  <UnitDefinitions>");
    for (name, [kg, m, s, k]) in UNITS {
        let mut attrs = String::new();
        for (n, e) in [("kg", kg), ("m", m), ("s", s), ("K", k)] {
            if *e != 0 {
                let _ = write!(attrs, r#" {n}="{e}""#);
            }
        }
        let _ = writeln!(
            w,
            r#"    <Unit name="{}"><BaseUnit{attrs}/></Unit>"#,
            escape(name)
        );
    }
    let _ = writeln!(w, "  </UnitDefinitions>");

    let _ = writeln!(w, "  <LogCategories>");
    for (name, desc) in LOG_CATEGORIES {
        let _ = writeln!(
            w,
            r#"    <Category name="{name}" description="{}"/>"#,
            escape(desc)
        );
    }
    let _ = writeln!(w, "  </LogCategories>");

    let (t0, t1, dt) = DEFAULT_EXPERIMENT;
    let _ = writeln!(
        w,
        r#"  <DefaultExperiment startTime="{}" stopTime="{}" stepSize="{}"/>"#,
        real(t0),
        real(t1),
        real(dt)
    );

    let _ = writeln!(w, "  <ModelVariables>");
    for (i, v) in VARIABLES.iter().enumerate() {
        let mut desc = v.description.to_string();
        if let Some(key) = v.scene_key {
            let _ = write!(desc, " [scene key {key}]");
        }
        let _ = write!(
            w,
            r#"    <!-- index {} --><ScalarVariable name="{}" valueReference="{}" description="{}" causality="{}" variability="{}""#,
            i + 1,
            v.name,
            v.vr,
            escape(&desc),
            causality(v.causality),
            variability(v.variability)
        );
        match v.initial {
            Some(Initial::Exact) => w.push_str(r#" initial="exact""#),
            Some(Initial::Calculated) => w.push_str(r#" initial="calculated""#),
            None => {}
        }
        w.push('>');
        let _ = write!(w, "<{}", v.base_type().xml_name());
        if let Some(u) = v.unit {
            let _ = write!(w, r#" unit="{}""#, escape(u));
        }
        let (min, max) = crate::variables::declared_range(v.name);
        if let Some(m) = min {
            let _ = write!(w, r#" min="{m}""#);
        }
        if let Some(m) = max {
            let _ = write!(w, r#" max="{m}""#);
        }
        match v.start {
            Some(Start::Real(x)) => {
                let _ = write!(w, r#" start="{}""#, real(x));
            }
            Some(Start::Integer(i)) => {
                let _ = write!(w, r#" start="{i}""#);
            }
            Some(Start::Boolean(b)) => {
                let _ = write!(w, r#" start="{b}""#);
            }
            Some(Start::Str(s)) => {
                let _ = write!(w, r#" start="{}""#, escape(s));
            }
            None => {}
        }
        let _ = writeln!(w, "/></ScalarVariable>");
    }
    let _ = writeln!(w, "  </ModelVariables>");

    let _ = writeln!(w, "  <ModelStructure>");
    let _ = writeln!(w, "    <Outputs>");
    let outputs: Vec<usize> = VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i + 1)
        .collect();
    // no output depends directly on an input: setting one changes nothing until the next
    // fmi2DoStep, so a master that feeds an output back into an input has no algebraic loop
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{i}" dependencies=""/>"#);
    }
    let _ = writeln!(w, "    </Outputs>");
    let _ = writeln!(w, "    <InitialUnknowns>");
    for (i, v) in VARIABLES.iter().enumerate() {
        if v.causality == Causality::Output && v.initial == Some(Initial::Calculated) {
            let _ = writeln!(w, r#"      <Unknown index="{}"/>"#, i + 1);
        }
    }
    let _ = writeln!(w, "    </InitialUnknowns>");
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}

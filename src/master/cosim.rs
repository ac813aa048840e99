//! The co-simulation loop: unpack, load, instantiate, initialise, step, record, terminate.

use super::archive;
use super::fmi2::{Fmi2Library, Instance, LogMessage};
use super::model_description::{Causality, ModelDescription, ScalarVariable, VarType};
use super::table::{write_csv_atomic, InputTable};
use anyhow::{anyhow, bail, Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// How to run the FMU.
#[derive(Clone, Debug, PartialEq)]
pub struct CosimOptions {
    /// Fixed communication step, s (> 0). The last step is shortened to land on `stop_time`
    /// when the FMU can handle a variable step size.
    pub step: f64,
    /// End of the simulation, s (> 0; the start time is 0).
    pub stop_time: f64,
    /// Start values set in the instantiated state, by FMI variable name (parameters or
    /// inputs; Integer/Enumeration values must be whole numbers, Boolean ones 0 or 1).
    pub start_values: Vec<(String, f64)>,
    /// Start values of String variables (e.g. the impact FMU's `substrate_kind`, `scene`),
    /// set in the instantiated state after `start_values`.
    pub start_strings: Vec<(String, String)>,
}

impl Default for CosimOptions {
    /// 1 ns steps to 300 ns (the default scene's `numerics.end_time`), no start values.
    fn default() -> Self {
        CosimOptions {
            step: 1e-9,
            stop_time: 300e-9,
            start_values: Vec::new(),
            start_strings: Vec::new(),
        }
    }
}

/// What a co-simulation run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct CosimReport {
    pub model_name: String,
    pub guid: String,
    /// Communication steps done.
    pub steps: u64,
    /// Final communication point, s.
    pub time: f64,
    /// True if the FMU ended the run before `stop_time` (fmi2Discard + fmi2Terminated).
    pub terminated_early: bool,
    /// Output variable names in modelDescription order (the CSV's columns after `time`).
    pub output_names: Vec<String>,
    /// Final value of every output by name (Integer and Boolean as numbers; Boolean 0/1).
    pub outputs: BTreeMap<String, f64>,
    /// Everything the FMU logged.
    pub log: Vec<LogMessage>,
}

impl CosimReport {
    /// The final value of output `name`.
    pub fn output(&self, name: &str) -> Option<f64> {
        self.outputs.get(name).copied()
    }
}

/// Value references of the outputs, grouped by base type so each is read with one call.
struct OutputReader {
    real: Vec<(usize, u32)>,
    integer: Vec<(usize, u32)>,
    boolean: Vec<(usize, u32)>,
    names: Vec<String>,
}

impl OutputReader {
    fn new(md: &ModelDescription) -> OutputReader {
        let mut r = OutputReader {
            real: Vec::new(),
            integer: Vec::new(),
            boolean: Vec::new(),
            names: Vec::new(),
        };
        for v in md.with_causality(Causality::Output) {
            let slot = (r.names.len(), v.value_reference);
            match v.var_type {
                VarType::Real => r.real.push(slot),
                VarType::Integer | VarType::Enumeration => r.integer.push(slot),
                VarType::Boolean => r.boolean.push(slot),
                VarType::String => continue,
            }
            r.names.push(v.name.clone());
        }
        r
    }

    fn read(&self, inst: &Instance<'_>) -> Result<Vec<f64>> {
        let mut out = vec![0.0; self.names.len()];
        let vrs = |s: &[(usize, u32)]| s.iter().map(|&(_, vr)| vr).collect::<Vec<_>>();
        if !self.real.is_empty() {
            for (&(i, _), v) in self.real.iter().zip(inst.get_real(&vrs(&self.real))?) {
                out[i] = v;
            }
        }
        if !self.integer.is_empty() {
            for (&(i, _), v) in self
                .integer
                .iter()
                .zip(inst.get_integer(&vrs(&self.integer))?)
            {
                out[i] = f64::from(v);
            }
        }
        if !self.boolean.is_empty() {
            for (&(i, _), v) in self
                .boolean
                .iter()
                .zip(inst.get_boolean(&vrs(&self.boolean))?)
            {
                out[i] = if v { 1.0 } else { 0.0 };
            }
        }
        Ok(out)
    }
}

/// Sets one variable from an f64, converting to its base type.
fn set_value(inst: &Instance<'_>, v: &ScalarVariable, value: f64) -> Result<()> {
    let vr = [v.value_reference];
    match v.var_type {
        VarType::Real => inst.set_real(&vr, &[value]),
        VarType::Integer | VarType::Enumeration => {
            if value.fract() != 0.0 || value.abs() > f64::from(i32::MAX) {
                bail!(
                    "`{}` is an Integer: {value} is not a whole 32-bit number",
                    v.name
                );
            }
            inst.set_integer(&vr, &[value as i32])
        }
        VarType::Boolean => {
            if value != 0.0 && value != 1.0 {
                bail!("`{}` is a Boolean: give 0 or 1, not {value}", v.name);
            }
            inst.set_boolean(&vr, &[value == 1.0])
        }
        VarType::String => bail!("`{}` is a String: not settable from a number", v.name),
    }
    .with_context(|| format!("setting `{}` = {value}", v.name))
}

/// A start value may be given to a variable that is not a constant and is a parameter, an input
/// or has `initial="exact"` or `"approx"`: these are the variables fmi2SetXXX accepts before
/// initialisation (FMI 2.0 §4.2.4, the table of which functions a state allows). Anything else
/// (an output computed by the FMU, a local) is refused before the FMU is loaded.
fn settable(v: &ScalarVariable) -> Result<()> {
    let causal = matches!(v.causality, Causality::Parameter | Causality::Input);
    let initialised = matches!(v.initial.as_deref(), Some("exact") | Some("approx"));
    if v.variability == "constant" || !(causal || initialised) {
        bail!(
            "start value for `{}`: it is {:?} with variability `{}` and initial `{}`; only \
             variables that are not constants and are parameters, inputs or have initial \
             \"exact\" or \"approx\" can be set",
            v.name,
            v.causality,
            v.variability,
            v.initial.as_deref().unwrap_or("(none)")
        );
    }
    Ok(())
}

fn names_of<'a>(vars: impl Iterator<Item = &'a ScalarVariable>) -> String {
    vars.map(|v| v.name.as_str()).collect::<Vec<_>>().join(", ")
}

/// Runs the FMI 2.0 co-simulation FMU `fmu` from 0 to `opts.stop_time` with a fixed
/// communication step `opts.step`.
///
/// `input_csv`: optional table `time,NAME,...` of FMU inputs (for the impact FMU a particle
/// stream: `time` s, `particle_velocity` m/s, `particle_diameter` m, `particle_temperature` K);
/// at each communication point t the latest row with time ≤ t is set (zero-order hold; before
/// the first row the inputs keep their start values).
/// `output_csv`: optional result file (`time` then every output, one row at t = 0 after
/// initialisation and one per step), written atomically.
/// Returns the final outputs by name.
pub fn run_cosim(
    fmu: &Path,
    input_csv: Option<&Path>,
    output_csv: Option<&Path>,
    opts: CosimOptions,
) -> Result<CosimReport> {
    if !(opts.step.is_finite() && opts.step > 0.0) {
        bail!(
            "communication step must be finite and > 0 s, got {}",
            opts.step
        );
    }
    if !(opts.stop_time.is_finite() && opts.stop_time > 0.0) {
        bail!("stop time must be finite and > 0 s, got {}", opts.stop_time);
    }
    let inputs = input_csv.map(InputTable::read).transpose()?;

    let dir = archive::unpack(fmu)?;
    let md_path = dir.path().join("modelDescription.xml");
    let xml = std::fs::read_to_string(&md_path)
        .with_context(|| format!("{} has no modelDescription.xml at its root", fmu.display()))?;
    let md = ModelDescription::parse(&xml)?;

    // Resolve names before loading anything, so that a typo fails fast.
    let start_vars: Vec<(&ScalarVariable, f64)> = opts
        .start_values
        .iter()
        .map(|(name, value)| {
            let v = md.variable(name).ok_or_else(|| {
                anyhow!(
                    "start value for `{name}`: no such variable; parameters: {}; inputs: {}",
                    names_of(md.with_causality(Causality::Parameter)),
                    names_of(md.with_causality(Causality::Input))
                )
            })?;
            settable(v)?;
            Ok((v, *value))
        })
        .collect::<Result<_>>()?;
    let string_vars: Vec<(&ScalarVariable, &str)> = opts
        .start_strings
        .iter()
        .map(|(name, value)| {
            let v = md
                .variable(name)
                .filter(|v| v.var_type == VarType::String)
                .ok_or_else(|| {
                    anyhow!(
                        "string start value for `{name}`: no such String variable; String \
                         variables: {}",
                        names_of(
                            md.variables
                                .iter()
                                .filter(|v| v.var_type == VarType::String)
                        )
                    )
                })?;
            settable(v)?;
            Ok((v, value.as_str()))
        })
        .collect::<Result<_>>()?;
    let input_vars: Vec<&ScalarVariable> = match &inputs {
        None => Vec::new(),
        Some(table) => table
            .columns
            .iter()
            .map(|c| {
                md.variable(c)
                    .filter(|v| v.causality == Causality::Input)
                    .ok_or_else(|| {
                        anyhow!(
                            "input CSV column `{c}` is not an input of {}; inputs: {}",
                            md.model_name,
                            names_of(md.with_causality(Causality::Input))
                        )
                    })
            })
            .collect::<Result<_>>()?,
    };
    let apply_inputs = |inst: &Instance<'_>, t: f64| -> Result<()> {
        if let Some(row) = inputs
            .as_ref()
            .and_then(|tab| tab.row_at(t, 1e-6 * opts.step))
        {
            for (v, &value) in input_vars.iter().zip(row) {
                set_value(inst, v, value).with_context(|| format!("input at t = {t:e} s"))?;
            }
        }
        Ok(())
    };

    // A fixed-step FMU needs the stop time to be a whole number of steps: say so before
    // loading it, not after running every step but the last.
    let n_steps = opts.stop_time / opts.step;
    if !md.can_handle_variable_step && (n_steps - n_steps.round()).abs() > 1e-6 {
        bail!(
            "stop time {} s is not a whole number of {} s steps and the FMU cannot handle a \
             variable communication step size",
            opts.stop_time,
            opts.step
        );
    }
    let lib_path = dir
        .path()
        .join("binaries")
        .join("linux64")
        .join(format!("{}.so", md.model_identifier));
    if !lib_path.is_file() {
        bail!(
            "{} has no binaries/linux64/{}.so (this master runs Linux x86-64 binaries)",
            fmu.display(),
            md.model_identifier
        );
    }
    let resources = dir.path().join("resources");
    let resource_uri = url::Url::from_file_path(&resources)
        .map_err(|()| anyhow!("cannot make a file URI of {}", resources.display()))?
        .to_string();

    let lib = Fmi2Library::load(&lib_path)?;
    let inst = lib.instantiate("coldspray-master", &md.guid, &resource_uri, false, false)?;
    let reader = OutputReader::new(&md);

    let result = (|| -> Result<(Vec<Vec<f64>>, u64, f64, bool)> {
        for (v, value) in &start_vars {
            set_value(&inst, v, *value).context("start values")?;
        }
        for (v, value) in &string_vars {
            inst.set_string(&[v.value_reference], &[value])
                .with_context(|| format!("start values: setting `{}` = {value:?}", v.name))?;
        }
        let t0 = 0.0;
        apply_inputs(&inst, t0)?;
        inst.setup_experiment(t0, Some(opts.stop_time))?;
        inst.enter_initialization_mode()?;
        inst.exit_initialization_mode()?;

        let mut rows = Vec::new();
        let record = |rows: &mut Vec<Vec<f64>>, t: f64| -> Result<()> {
            let mut row = vec![t];
            row.extend(reader.read(&inst)?);
            rows.push(row);
            Ok(())
        };
        record(&mut rows, t0)?;

        let eps = 1e-6 * opts.step;
        let mut t = t0;
        let mut steps = 0u64;
        let mut terminated_early = false;
        while opts.stop_time - t > eps {
            let remaining = opts.stop_time - t;
            let last = remaining - opts.step <= eps;
            let h = if last { remaining } else { opts.step };
            if last && (h - opts.step).abs() > eps && !md.can_handle_variable_step {
                bail!(
                    "stop time {} s is not a whole number of {} s steps and the FMU cannot \
                     handle a variable communication step size",
                    opts.stop_time,
                    opts.step
                );
            }
            apply_inputs(&inst, t)?;
            let done = inst.do_step(t, h)?;
            if !done {
                // the FMU ended the run within this step: t stays the last completed point
                terminated_early = true;
                break;
            }
            steps += 1;
            // t0 + k·h, not t += h (no drift over 10⁶ steps); landing exactly on the stop
            // time keeps its roundoff out of the last row.
            t = if last {
                opts.stop_time
            } else {
                t0 + steps as f64 * opts.step
            };
            record(&mut rows, t)?;
        }
        inst.terminate()?;
        Ok((rows, steps, t, terminated_early))
    })();
    let log = inst.log();
    let fatal = inst.is_fatal();
    drop(inst);
    if fatal {
        // after fmi2Fatal no call into the FMU: keep its code loaded under the leaked instance
        std::mem::forget(lib);
    } else {
        drop(lib);
    }
    drop(dir);
    let (rows, steps, time, terminated_early) = result?;

    if let Some(path) = output_csv {
        let mut header = vec!["time".to_string()];
        header.extend(reader.names.iter().cloned());
        write_csv_atomic(path, &header, &rows)?;
    }
    let last = rows.last().expect("the row at t = 0 is always recorded");
    let outputs = reader
        .names
        .iter()
        .cloned()
        .zip(last[1..].iter().copied())
        .collect();
    Ok(CosimReport {
        model_name: md.model_name,
        guid: md.guid,
        steps,
        time,
        terminated_early,
        output_names: reader.names,
        outputs,
        log,
    })
}

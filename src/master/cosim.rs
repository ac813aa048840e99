//! The co-simulation loop: unpack, load, instantiate, initialise, step, record, terminate.

use super::archive;
use super::fmi2::{Fmi2Library, Instance, LogMessage};
use super::model_description::{Causality, ModelDescription, ScalarVariable, VarType};
use super::table::{write_csv_atomic, InputTable};
use anyhow::{anyhow, bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Most communication steps one run may take (a typo in a step size should fail, not fill
/// the memory): 10⁶, where the impact FMU's default experiment takes 300.
pub const MAX_STEPS: f64 = 1e6;

/// How to run the FMU.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CosimOptions {
    /// Fixed communication step, s (> 0); `None`: the FMU's `<DefaultExperiment stepSize>`.
    /// The last step is shortened to land on the stop time when the FMU can handle a variable
    /// step size.
    pub step: Option<f64>,
    /// End of the simulation, s (after the start time, which is the FMU's `<DefaultExperiment
    /// startTime>` or 0); `None`: its `stopTime`.
    pub stop_time: Option<f64>,
    /// Start values by FMI variable name (parameters or inputs; Integer/Enumeration values must
    /// be whole numbers, Boolean ones 0 or 1). Parameters and variables with initial "exact" or
    /// "approx" are set in the instantiated state, inputs in initialization mode (FMI 2.0
    /// §4.2.4).
    pub start_values: Vec<(String, f64)>,
    /// Start values of String variables (e.g. the impact FMU's `substrate_kind`, `scene`),
    /// set in the instantiated state after `start_values`.
    pub start_strings: Vec<(String, String)>,
}

/// What a co-simulation run produced. (No `PartialEq`: two runs of the same FMU differ in
/// their wall times.)
#[derive(Clone, Debug)]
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
    /// Their units as modelDescription.xml declares them (`None`: none declared), in the order
    /// of `output_names`.
    pub output_units: Vec<Option<String>>,
    /// Final value of every output by name (Integer and Boolean as numbers; Boolean 0/1).
    pub outputs: BTreeMap<String, f64>,
    /// Everything the FMU logged.
    pub log: Vec<LogMessage>,
    /// Wall time of each completed communication step, s: setting its inputs, fmi2DoStep and
    /// reading the outputs (what a step costs the master; `bench-fmu` sums the held steps').
    pub step_wall_times: Vec<f32>,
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
    units: Vec<Option<String>>,
}

impl OutputReader {
    fn new(md: &ModelDescription) -> OutputReader {
        let mut r = OutputReader {
            real: Vec::new(),
            integer: Vec::new(),
            boolean: Vec::new(),
            names: Vec::new(),
            units: Vec::new(),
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
            r.units.push(v.unit.clone());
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

/// Unpacks `fmu` and reads its modelDescription.xml. A missing file, one that is not a zip
/// archive, or an archive without a readable, valid modelDescription.xml is not an FMU: an
/// argument error named `FMU` (the CLI's exit code 2). The directory holds the unpacked files.
pub fn read_model_description(fmu: &Path) -> Result<(archive::TempDir, ModelDescription)> {
    let dir = archive::unpack(fmu)?;
    let not_fmu = |what: String| arg_err("FMU", format!("{}: not an FMU: {what}", fmu.display()));
    let bytes = std::fs::read(dir.path().join("modelDescription.xml"))
        .map_err(|e| not_fmu(format!("no modelDescription.xml at its root ({e})")))?;
    let xml = String::from_utf8(bytes).map_err(|e| {
        not_fmu(format!(
            "its modelDescription.xml is not UTF-8, which FMI 2.0 requires: {e}"
        ))
    })?;
    let md = ModelDescription::parse(&xml)
        .map_err(|e| not_fmu(format!("its modelDescription.xml: {e:#}")))?;
    Ok((dir, md))
}

/// An argument error naming the flag (the CLI's exit code 2).
/// The times of the input rows (sorted) that no communication point t0 + k·step before
/// `stop_time` applies: a row holds from its time to the next row's (within 1e-6 of a step,
/// as the master reads the table), and one whose span holds no point where a step starts is
/// replaced before it is ever set. Rows before t0 are history, not counted.
pub fn rows_never_applied(times: &[f64], t0: f64, step: f64, stop_time: f64) -> Vec<f64> {
    let tol = 1e-6 * step;
    let eps = 1e-6 * step;
    times
        .iter()
        .enumerate()
        .filter(|(_, &a)| a >= t0 - tol && a < stop_time - eps)
        .filter(|(i, &a)| {
            let b = times.get(i + 1).copied().unwrap_or(f64::INFINITY);
            let k = ((a - tol - t0) / step).ceil().max(0.0);
            let tk = t0 + k * step;
            !(tk < b - tol && tk < stop_time - eps)
        })
        .map(|(_, &a)| a)
        .collect()
}

/// Row times of an input table at or after the stop time (within 1e-6 of a step): no
/// communication step starts there, so they are never applied.
pub fn rows_after_the_last_step(times: &[f64], step: f64, stop_time: f64) -> Vec<f64> {
    let eps = 1e-6 * step;
    times
        .iter()
        .copied()
        .filter(|&t| t >= stop_time - eps)
        .collect()
}

fn arg_err(flag: &str, reason: impl Into<String>) -> anyhow::Error {
    crate::Error::InvalidArgument {
        name: flag.into(),
        reason: reason.into(),
    }
    .into()
}

/// Whether `value` fits `v`'s base type: an Integer a whole 32-bit number, a Boolean 0 or 1, a
/// String not from a number. Checked for every start value and input cell before the FMU is
/// loaded, so a bad cell late in a table does not fail the run there.
fn check_value(v: &ScalarVariable, value: f64) -> std::result::Result<(), String> {
    match v.var_type {
        VarType::Real => Ok(()),
        VarType::Integer | VarType::Enumeration
            if value.fract() != 0.0 || value.abs() > f64::from(i32::MAX) =>
        {
            Err(format!(
                "`{}` is an Integer: {value} is not a whole 32-bit number",
                v.name
            ))
        }
        VarType::Integer | VarType::Enumeration => Ok(()),
        VarType::Boolean if value != 0.0 && value != 1.0 => Err(format!(
            "`{}` is a Boolean: give 0 or 1, not {value}",
            v.name
        )),
        VarType::Boolean => Ok(()),
        VarType::String => Err(format!(
            "`{}` is a String: not settable from a number",
            v.name
        )),
    }
}

/// Sets one variable from an f64, converting to its base type ([`check_value`] first).
fn set_value(inst: &Instance<'_>, v: &ScalarVariable, value: f64) -> Result<()> {
    let vr = [v.value_reference];
    check_value(v, value).map_err(|e| anyhow!(e))?;
    match v.var_type {
        VarType::Real => inst.set_real(&vr, &[value]),
        VarType::Integer | VarType::Enumeration => inst.set_integer(&vr, &[value as i32]),
        VarType::Boolean => inst.set_boolean(&vr, &[value == 1.0]),
        VarType::String => unreachable!("refused by check_value"),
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

/// Runs the FMI 2.0 co-simulation FMU `fmu` from its start time to `opts.stop_time` with a
/// fixed communication step `opts.step` (either from the FMU's `<DefaultExperiment>` when not
/// given).
///
/// Where the completed rows of a run that failed go: `out.csv` → `out.partial.csv` (beside the
/// output, whose earlier content stays).
pub fn partial_path(output: &Path) -> PathBuf {
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match output.extension() {
        Some(ext) => format!("{stem}.partial.{}", ext.to_string_lossy()),
        None => format!("{stem}.partial"),
    };
    output.with_file_name(name)
}

/// `input_csv`: optional table `time,NAME,...` of FMU inputs (for the impact FMU a particle
/// stream: `time` s, `particle_velocity` m/s, `particle_diameter` m, `particle_temperature` K);
/// at each communication point t the latest row with time ≤ t is set (zero-order hold; before
/// the first row the inputs keep their start values).
/// `output_csv`: optional result file (`time` then every output, one row at the start time after
/// initialisation and one per step), written atomically; its directory is checked before the
/// FMU is loaded, and a run that fails leaves an earlier file under that name untouched and
/// writes the rows it completed to [`partial_path`] (`out.partial.csv`), which the error names.
/// Errors: besides the FMU's own, a step longer than the run, more than [`MAX_STEPS`] steps,
/// and an output the FMU returns as NaN or infinite (named, with its time).
/// Returns the final outputs by name.
pub fn run_cosim(
    fmu: &Path,
    input_csv: Option<&Path>,
    output_csv: Option<&Path>,
    opts: CosimOptions,
) -> Result<CosimReport> {
    if let Some(step) = opts.step {
        if !(step.is_finite() && step > 0.0) {
            return Err(arg_err(
                "--step",
                format!("communication step must be finite and > 0 s, got {step}"),
            ));
        }
    }
    if let Some(stop) = opts.stop_time {
        if !stop.is_finite() {
            return Err(arg_err(
                "--stop-time",
                format!("stop time must be finite, got {stop} s"),
            ));
        }
    }
    for (name, value) in &opts.start_values {
        if !value.is_finite() {
            return Err(arg_err(
                "--start",
                format!("start value for `{name}`: {value} is not a finite number"),
            ));
        }
    }
    if let Some(path) = output_csv {
        crate::vtk::check_writable("output CSV", path)?;
    }
    // a malformed table is the user's argument (exit code 2), as an unknown column of it
    let inputs = input_csv
        .map(|p| InputTable::read(p).map_err(|e| arg_err("--input", format!("{e:#}"))))
        .transpose()?;

    let (dir, md) = read_model_description(fmu)?;
    let de = md.default_experiment.unwrap_or_default();
    let t0 = de.start_time.unwrap_or(0.0);
    let step = opts.step.or(de.step_size).ok_or_else(|| {
        arg_err(
            "--step",
            "no communication step given (s) and the FMU's DefaultExperiment has no stepSize",
        )
    })?;
    let stop_time = opts.stop_time.or(de.stop_time).ok_or_else(|| {
        arg_err(
            "--stop-time",
            "no stop time given (s) and the FMU's DefaultExperiment has no stopTime",
        )
    })?;
    if !(step.is_finite() && step > 0.0 && t0.is_finite() && stop_time.is_finite()) {
        bail!("DefaultExperiment: start {t0} s, stop {stop_time} s, step {step} s are not usable");
    }
    // a value the user gave is an argument error naming its flag; one from the FMU's
    // DefaultExperiment is the FMU's, and the flag is how to override it
    let blame = |given: bool, flag: &str, what: &str, reason: String| {
        if given {
            arg_err(flag, reason)
        } else {
            anyhow!("the FMU's DefaultExperiment {what}: {reason} (override it with {flag})")
        }
    };
    let (step_given, stop_given) = (opts.step.is_some(), opts.stop_time.is_some());
    if stop_time <= t0 {
        return Err(blame(
            stop_given,
            "--stop-time",
            "stopTime",
            format!("stop time {stop_time} s is not after the start time {t0} s"),
        ));
    }
    let n_steps = (stop_time - t0) / step;
    if n_steps < 1.0 - 1e-9 {
        return Err(blame(
            step_given,
            "--step",
            "stepSize",
            format!(
                "the communication step, {} s, is longer than the run, {} s (start {} s, \
                 stop {} s)",
                crate::error::num(step),
                crate::error::num(stop_time - t0),
                crate::error::num(t0),
                crate::error::num(stop_time)
            ),
        ));
    }
    if n_steps.ceil() > MAX_STEPS {
        return Err(blame(
            step_given,
            "--step",
            "stepSize",
            format!(
                "{:.3e} communication steps of {} s to {} s: at most {MAX_STEPS:e} per run",
                n_steps.ceil(),
                crate::error::num(step),
                crate::error::num(stop_time)
            ),
        ));
    }

    // Resolve names before loading anything, so that a typo fails fast.
    let start_vars: Vec<(&ScalarVariable, f64)> = opts
        .start_values
        .iter()
        .map(|(name, value)| {
            let v = md.variable(name).ok_or_else(|| {
                arg_err(
                    "--start",
                    format!(
                        "start value for `{name}`: no such variable; parameters: {}; inputs: {}",
                        names_of(md.with_causality(Causality::Parameter)),
                        names_of(md.with_causality(Causality::Input))
                    ),
                )
            })?;
            settable(v).map_err(|e| arg_err("--start", format!("{e:#}")))?;
            check_value(v, *value).map_err(|e| arg_err("--start", e))?;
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
                    arg_err(
                        "--start-string",
                        format!(
                            "string start value for `{name}`: no such String variable; \
                             String variables: {}",
                            names_of(
                                md.variables
                                    .iter()
                                    .filter(|v| v.var_type == VarType::String)
                            )
                        ),
                    )
                })?;
            settable(v).map_err(|e| arg_err("--start-string", format!("{e:#}")))?;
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
                        arg_err(
                            "--input",
                            format!(
                                "input CSV column `{c}` is not an input of {}; inputs: {}",
                                md.model_name,
                                names_of(md.with_causality(Causality::Input))
                            ),
                        )
                    })
            })
            .collect::<Result<_>>()?,
    };
    // every cell against its variable's type, and one column per input, before loading
    if let Some(table) = &inputs {
        for (k, c) in table.columns.iter().enumerate() {
            if table.columns[..k].contains(c) {
                return Err(arg_err(
                    "--input",
                    format!("input CSV column `{c}` appears twice (one column per input)"),
                ));
            }
        }
        for (t, row) in &table.rows {
            for (v, &value) in input_vars.iter().zip(row) {
                check_value(v, value)
                    .map_err(|e| arg_err("--input", format!("row at t = {t:e} s: {e}")))?;
            }
        }
    }
    if let Some(table) = &inputs {
        let times: Vec<f64> = table.rows.iter().map(|(t, _)| *t).collect();
        let skipped = rows_never_applied(&times, t0, step, stop_time);
        if let Some(first) = skipped.first() {
            eprintln!(
                "warning: --input: {} row(s) fall between two communication points and are \
                 never applied (the first at t = {first:e} s): the master sets the inputs at \
                 each communication point to the last row at or before it (sample and hold), \
                 and the next row replaces these first; a --step that divides the row times \
                 applies every row",
                skipped.len()
            );
        }
        let late: Vec<f64> = rows_after_the_last_step(&times, step, stop_time);
        if let Some(first) = late.first() {
            eprintln!(
                "warning: --input: {} row(s) at or after the stop time {stop_time:e} s are \
                 never applied (the first at t = {first:e} s): the last communication step \
                 starts before it; a later --stop-time applies them",
                late.len()
            );
        }
    }
    let apply_inputs = |inst: &Instance<'_>, t: f64| -> Result<()> {
        if let Some(row) = inputs.as_ref().and_then(|tab| tab.row_at(t, 1e-6 * step)) {
            for (v, &value) in input_vars.iter().zip(row) {
                set_value(inst, v, value).with_context(|| format!("input at t = {t:e} s"))?;
            }
        }
        Ok(())
    };

    // A fixed-step FMU needs the run to be a whole number of steps: say so before loading
    // it, not after running every step but the last.
    if !md.can_handle_variable_step && (n_steps - n_steps.round()).abs() > 1e-6 {
        return Err(blame(
            step_given,
            "--step",
            "stepSize",
            format!(
                "the run from {t0} s to {stop_time} s is not a whole number of {step} s steps \
                 and the FMU cannot handle a variable communication step size"
            ),
        ));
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
    // the FMU's warnings (a setting without effect, a parameter overriding the scene text) go
    // to stderr; with loggingOn every category would log, logAll one line per step
    // (and its errors, so that a failing call's message quotes why: an FMU that logs only
    // the categories turned on says nothing otherwise); best effort, a refusal is no failure
    let wanted: Vec<&str> = ["logStatusWarning", "logStatusError", "logStatusFatal"]
        .into_iter()
        .filter(|w| md.log_categories.iter().any(|c| c == w))
        .collect();
    if !wanted.is_empty() {
        if let Err(e) = inst.set_debug_logging(true, &wanted) {
            eprintln!("warning: the FMU refused fmi2SetDebugLogging({wanted:?}): {e:#}");
        }
    }
    let reader = OutputReader::new(&md);

    // every row for the CSV (without one only the last is kept); outside the run's closure, so
    // that a run failing part way still writes the rows it completed
    let keep_all = output_csv.is_some();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut wall: Vec<f32> = Vec::new();
    let result = (|| -> Result<(u64, f64, bool)> {
        // parameters (and initial exact/approx) in the instantiated state, inputs in
        // initialization mode: what FMI 2.0 §4.2.4 allows in each state
        let is_input = |v: &ScalarVariable| v.causality == Causality::Input;
        // a start value the FMU refuses is the user's argument (exit code 2, naming the flag),
        // as one the master refuses before loading it
        let refused =
            |flag: &str, e: anyhow::Error| arg_err(flag, format!("the FMU refused it: {e:#}"));
        for (v, value) in start_vars.iter().filter(|(v, _)| !is_input(v)) {
            set_value(&inst, v, *value).map_err(|e| refused("--start", e))?;
        }
        let set_string = |v: &ScalarVariable, value: &str| {
            inst.set_string(&[v.value_reference], &[value])
                .with_context(|| format!("setting `{}` = {value:?}", v.name))
                .map_err(|e| refused("--start-string", e))
        };
        for (v, value) in string_vars.iter().filter(|(v, _)| !is_input(v)) {
            set_string(v, value)?;
        }
        inst.setup_experiment(t0, Some(stop_time))?;
        inst.enter_initialization_mode()?;
        for (v, value) in start_vars.iter().filter(|(v, _)| is_input(v)) {
            set_value(&inst, v, *value).map_err(|e| refused("--start", e))?;
        }
        for (v, value) in string_vars.iter().filter(|(v, _)| is_input(v)) {
            set_string(v, value)?;
        }
        apply_inputs(&inst, t0)?;
        // the FMU checks its parameters and inputs together here: a refusal of what the user
        // gave is an argument error (exit code 2), naming where they came from
        let given: Vec<&str> = [
            (!start_vars.is_empty(), "--start"),
            (!string_vars.is_empty(), "--start-string"),
            (inputs.is_some(), "--input"),
        ]
        .into_iter()
        .filter_map(|(g, flag)| g.then_some(flag))
        .collect();
        inst.exit_initialization_mode().map_err(|e| {
            // fmi2Fatal (out of memory, a crash) is the FMU's failure, not the arguments'
            if given.is_empty() || inst.is_fatal() {
                e
            } else {
                refused(&given.join(" / "), e)
            }
        })?;

        let rows = &mut rows;
        let record = |rows: &mut Vec<Vec<f64>>, t: f64| -> Result<()> {
            let values = reader.read(&inst)?;
            if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                bail!(
                    "the FMU returned output `{}` = {v} at t = {t:e} s (not a finite number)",
                    reader.names[i]
                );
            }
            let mut row = vec![t];
            row.extend(values);
            if !keep_all {
                rows.clear();
            }
            rows.push(row);
            Ok(())
        };
        record(rows, t0)?;

        let eps = 1e-6 * step;
        let mut t = t0;
        let mut steps = 0u64;
        let mut terminated_early = false;
        while stop_time - t > eps {
            let remaining = stop_time - t;
            let last = remaining - step <= eps;
            // a fixed-step FMU gets the same h on every step, the last included (the run is
            // a whole number of steps, checked before loading it); a variable-step one lands
            // on the stop time
            let h = if last && md.can_handle_variable_step {
                remaining
            } else {
                step
            };
            if last && (h - step).abs() > eps && !md.can_handle_variable_step {
                bail!(
                    "the run from {t0} s to {stop_time} s is not a whole number of {step} s \
                     steps and the FMU cannot handle a variable communication step size"
                );
            }
            let step_started = std::time::Instant::now();
            apply_inputs(&inst, t)?;
            let done = inst.do_step(t, h)?;
            if !done {
                // the FMU ended the run within this step: t is the last completed point, or
                // the time it reached inside the step if it says (fmi2LastSuccessfulTime),
                // with the outputs there as the last row
                terminated_early = true;
                // (best effort: outputs the FMU refuses there, or that are not finite, leave
                // the run at its last full point rather than failing it)
                if let Some(reached) = inst
                    .last_successful_time()
                    .filter(|&r| r > t + eps && r <= t + h + eps)
                {
                    let mut last = Vec::new();
                    if record(&mut last, reached).is_ok() {
                        if !keep_all {
                            rows.clear();
                        }
                        rows.append(&mut last);
                        t = reached;
                    }
                }
                break;
            }
            steps += 1;
            // t0 + k·h, not t += h (no drift over 10⁶ steps); landing exactly on the stop
            // time keeps its roundoff out of the last row.
            t = if last {
                stop_time
            } else {
                t0 + steps as f64 * step
            };
            record(rows, t)?;
            wall.push(step_started.elapsed().as_secs_f32());
        }
        inst.terminate()?;
        Ok((steps, t, terminated_early))
    })();
    let log = inst.log();
    let fatal = inst.is_fatal();
    let abandoned = inst.is_abandoned();
    drop(inst);
    if abandoned {
        // a step may still be running in the FMU: its code and its unpacked resources stay
        // (the directory's lock goes with the process, so a later run clears it as stale)
        let kept = dir.path().display().to_string();
        std::mem::forget(lib);
        std::mem::forget(dir);
        return Err(result
            .err()
            .unwrap_or_else(|| anyhow!("a step was left pending"))
            .context(format!(
                "an asynchronous step was left pending: the FMU stays loaded and its unpacked \
                 files stay in {kept} until this process ends"
            )));
    }
    if fatal {
        // after fmi2Fatal no call into the FMU: keep its code loaded under the leaked instance
        std::mem::forget(lib);
    } else {
        drop(lib);
    }
    drop(dir);
    let write_rows = |path: &Path| {
        let mut header = vec!["time".to_string()];
        header.extend(reader.names.iter().cloned());
        write_csv_atomic(path, &header, &rows)
    };
    let (steps, time, terminated_early) = match (result, output_csv) {
        (Ok(r), _) => r,
        (Err(e), Some(path)) if !rows.is_empty() => {
            // the completed rows are not lost with the run; they go beside the output, which
            // keeps what an earlier run wrote there
            let partial = partial_path(path);
            let t_last = rows.last().map_or(t0, |r| r[0]);
            return Err(match write_rows(&partial) {
                Ok(()) => e.context(format!(
                    "the rows up to t = {t_last:e} s are in {} ({} is left as it was)",
                    partial.display(),
                    path.display()
                )),
                Err(w) => e.context(format!("and writing the rows so far failed too: {w:#}")),
            });
        }
        (Err(e), _) => return Err(e),
    };

    if let Some(path) = output_csv {
        write_rows(path)?;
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
        output_units: reader.units,
        outputs,
        log,
        step_wall_times: wall,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row is applied when a communication point where a step starts lies in its span:
    /// with 0.1 s steps to 0.3 s, the rows at 0, 0.07 and 0.2 s are set (at 0, 0.1 and
    /// 0.2 s), the one at 0.05 s is replaced by 0.07 before 0.1 s, and one at 0.25 s comes
    /// after the last step started; rows on the grid (to rounding) are all applied.
    #[test]
    fn rows_between_communication_points_are_found() {
        let times = [0.0, 0.05, 0.07, 0.2, 0.25];
        assert_eq!(rows_never_applied(&times, 0.0, 0.1, 0.3), vec![0.05, 0.25]);
        let grid: Vec<f64> = (0..30).map(|k| k as f64 * 0.1).collect();
        assert!(rows_never_applied(&grid, 0.0, 0.1, 3.0).is_empty());
        assert!(rows_never_applied(&[-1.0, -0.5, 0.0], 0.0, 0.1, 0.3).is_empty());
    }

    /// Rows at or after the stop time are never applied either (no step starts there): with
    /// 0.1 s steps to 0.3 s, the rows at 0.3 (to rounding) and 0.5 s; the one at 0.2 s is.
    #[test]
    fn rows_after_the_stop_time_are_found() {
        let times = [0.0, 0.2, 0.3 - 1e-12, 0.5];
        assert_eq!(
            rows_after_the_last_step(&times, 0.1, 0.3),
            vec![0.3 - 1e-12, 0.5]
        );
        assert!(rows_after_the_last_step(&[0.0, 0.2], 0.1, 0.3).is_empty());
    }
}

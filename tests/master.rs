//! The Rust co-simulation master (src/master/): against a small FMU written in C here (no
//! solver needed: checks the FMI call sequence, time accounting, inputs, logger, CSV), and
//! against the impact FMU target/fmu/ColdSprayImpact.fmu (built by fmu/build.sh), whose
//! results must equal the component's own `Impact::run()` on the same scene.

use coldspray::master::{run_cosim, CosimOptions, CosimReport};
use coldspray::scene::{SubstrateKind, DEFAULT_SCENE};
use coldspray::{Impact, Outputs, Scene};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn work_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

// ---------------------------------------------------------------------------------------------
// A test FMU in C: y' = k·u (y: Real output), n = steps done (Integer), positive = y > 0
// (Boolean). It checks the master's call sequence and communication times, logs with printf
// formats (a `%%`, and a message longer than the logger's stack buffer), allocates with the
// master's callbacks, and ends the run early (fmi2Discard + fmi2Terminated) after
// `stop_after` steps when that parameter is > 0. It refuses its input before initialization
// mode, and with the label "nan" returns y = NaN from the second step on.

const TEST_FMU_GUID: &str = "{7e3a2c1e-master-test}";

const TEST_FMU_C: &str = r#"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Boolean;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef void (*Logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;
enum { INSTANTIATED, SETUP, INIT, STEP, TERMINATED };
typedef struct {
    Logger logger; void (*freeMemory)(void *); void *env; char name[64];
    int state; double time, stop, u, y, k; int n, stop_after, discarded, fatal; char label[256];
    int polls; fmi2Status pending_result;
} Comp;
#define LOG(c, st, ...) (c)->logger((c)->env, (c)->name, st, "logAll", __VA_ARGS__)
static fmi2Status bad(Comp *c, const char *f) {
    LOG(c, fmi2Error, "%s: illegal call in state %d", f, c->state); return fmi2Error;
}
const char *fmi2GetVersion(void) { return "2.0"; }
fmi2Component fmi2Instantiate(const char *name, int type, const char *guid, const char *res,
                              const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean log) {
    Comp *c;
    (void)vis; (void)log;
    if (strcmp(guid, "GUID") != 0) {
        f->logger(f->componentEnvironment, name, fmi2Error, "logAll", "wrong guid %s", guid);
        return NULL;
    }
    if (type != 1 || strncmp(res, "file:", 5) != 0) return NULL;
    c = f->allocateMemory(1, sizeof(Comp));
    if (!c) return NULL;
    c->logger = f->logger; c->freeMemory = f->freeMemory; c->env = f->componentEnvironment;
    strncpy(c->name, name, 63); c->k = 1.0; strcpy(c->label, "none");
    LOG(c, fmi2OK, "instantiated with resources %s (100%% sure)", res);
    return c;
}
void fmi2FreeInstance(fmi2Component p) {
    Comp *c = p;
    if (!c) return;
    if (c->fatal) { FILE *f = fopen(c->label, "w"); if (f) fclose(f); } /* FMI 2.0: illegal */
    c->freeMemory(c);
}
fmi2Status fmi2SetupExperiment(fmi2Component p, fmi2Boolean td, double tol, double t0,
                               fmi2Boolean sd, double stop) {
    Comp *c = p; (void)td; (void)tol;
    if (c->state != INSTANTIATED) return bad(c, "fmi2SetupExperiment");
    c->time = t0; c->stop = sd ? stop : INFINITY; c->state = SETUP; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component p) {
    Comp *c = p; if (c->state != SETUP) return bad(c, "fmi2EnterInitializationMode");
    c->state = INIT; return fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component p) {
    Comp *c = p; if (c->state != INIT) return bad(c, "fmi2ExitInitializationMode");
    c->state = STEP; LOG(c, fmi2OK, "initialized: k = %g, label = %s", c->k, c->label);
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component p) {
    Comp *c = p; if (c->state != STEP) return bad(c, "fmi2Terminate");
    c->state = TERMINATED; LOG(c, fmi2OK, "terminated at t = %g after %d steps", c->time, c->n);
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component p, const fmi2ValueReference *vr, size_t n, const double *v) {
    Comp *c = p; size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == 1) {
            /* an input: settable in initialization mode and after (FMI 2.0 4.2.4), not before */
            if (c->state < INIT) {
                LOG(c, fmi2Error, "fmi2SetReal: input u set before initialization mode");
                return fmi2Error;
            }
            c->u = v[i];
        }
        else if (vr[i] == 5 && c->state <= INIT) c->k = v[i];
        else { LOG(c, fmi2Error, "fmi2SetReal: vr %u not settable now", vr[i]); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component p, const fmi2ValueReference *vr, size_t n, const int *v) {
    Comp *c = p; size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == 7 && c->state <= INIT) c->stop_after = v[i];
        else { LOG(c, fmi2Error, "fmi2SetInteger: vr %u not settable", vr[i]); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component p, const fmi2ValueReference *vr, size_t n, const int *v) {
    Comp *c = p; (void)vr; (void)v; if (n) return bad(c, "fmi2SetBoolean"); return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component p, const fmi2ValueReference *vr, size_t n,
                         const char *const *v) {
    Comp *c = p; size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == 6 && c->state <= INIT) { strncpy(c->label, v[i], 255); c->label[255] = 0; }
        else { LOG(c, fmi2Error, "fmi2SetString: vr %u not settable", vr[i]); return fmi2Error; }
    }
    return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component p, const fmi2ValueReference *vr, size_t n, double *v) {
    Comp *c = p; size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] == 2) v[i] = c->y; else if (vr[i] == 1) v[i] = c->u; else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component p, const fmi2ValueReference *vr, size_t n, int *v) {
    Comp *c = p; size_t i;
    for (i = 0; i < n; i++) { if (vr[i] == 3) v[i] = c->n; else return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component p, const fmi2ValueReference *vr, size_t n, int *v) {
    Comp *c = p; size_t i;
    for (i = 0; i < n; i++) { if (vr[i] == 4) v[i] = c->y > 0; else return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component p, double t, double h, fmi2Boolean noSet) {
    Comp *c = p; (void)noSet;
    if (c->state != STEP) return bad(c, "fmi2DoStep");
    if (fabs(t - c->time) > 1e-12 * (fabs(t) + 1e-300) || !(h > 0) || t + h > c->stop * (1 + 1e-12)) {
        LOG(c, fmi2Error, "fmi2DoStep: t = %.17g, h = %.17g, expected t = %.17g, stop %.17g",
            t, h, c->time, c->stop);
        return fmi2Error;
    }
    if (c->stop_after > 0 && c->n >= c->stop_after) {
        /* label "partial": the ending step gets half way first */
        if (strcmp(c->label, "partial") == 0) { c->y += c->k * c->u * 0.5 * h; c->time = t + 0.5 * h; }
        c->discarded = 1; return fmi2Discard;
    }
    if (c->stop_after < 0 && c->n >= -c->stop_after) {
        c->fatal = 1; LOG(c, fmi2Fatal, "step %d: corrupted beyond repair", c->n); return fmi2Fatal;
    }
    if (c->polls > 0) return bad(c, "fmi2DoStep while a step is pending");
    /* label "log_h": every step logs its h, to the last bit */
    if (strcmp(c->label, "log_h") == 0) LOG(c, fmi2OK, "h = %.17g", h);
    c->y += c->k * c->u * h; c->time = t + h; c->n++;
    /* label "nan": the output y turns NaN at the second step */
    if (strcmp(c->label, "nan") == 0 && c->n >= 2) c->y = NAN;
    if (c->n == 3) {
        char big[3000]; memset(big, 'x', sizeof big - 1); big[sizeof big - 1] = 0;
        LOG(c, fmi2Warning, "step %d: 50%% of %s|end", c->n, big);
    }
    /* label "async": every step is asynchronous, done after 3 status polls */
    if (strcmp(c->label, "async") == 0) {
        c->polls = 3; c->pending_result = fmi2OK; return fmi2Pending;
    }
    /* label "lost": the second step is asynchronous and its status query fails */
    if (strcmp(c->label, "lost") == 0 && c->n == 2) { c->polls = -1; return fmi2Pending; }
    return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component p, int kind, fmi2Status *v) {
    Comp *c = p;
    if (kind != 0) return fmi2Discard;
    if (c->polls == 0) return bad(c, "fmi2GetStatus without a pending step");
    if (c->polls < 0) return bad(c, "step status lost");
    c->polls--;
    *v = c->polls > 0 ? fmi2Pending : c->pending_result;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component p) {
    Comp *c = p;
    if (c->polls == 0) return bad(c, "fmi2CancelStep without a pending step");
    c->polls = 0; LOG(c, fmi2OK, "step cancelled"); return fmi2OK;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component p, int kind, fmi2Boolean *v) {
    Comp *c = p; if (kind != 3) return fmi2Discard; *v = c->discarded; return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component p, int kind, double *v) {
    Comp *c = p; if (kind != 2) return fmi2Discard; *v = c->time; return fmi2OK;
}
"#;

/// The test FMU's modelDescription.xml, declaring `variable_step` as
/// canHandleVariableCommunicationStepSize.
fn test_model_description_of(guid: &str, variable_step: bool) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Integrator" guid="{guid}"
    generationTool="tests/master.rs" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Integrator" canHandleVariableCommunicationStepSize="{variable_step}"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="3" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <ScalarVariable name="positive" valueReference="4" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <ScalarVariable name="k" valueReference="5" causality="parameter" variability="fixed"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="6" causality="parameter" variability="fixed"><String start="none"/></ScalarVariable>
    <ScalarVariable name="stop_after" valueReference="7" causality="parameter" variability="fixed"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="2"/><Unknown index="3"/><Unknown index="4"/></Outputs></ModelStructure>
</fmiModelDescription>
"#
    )
}

/// Compiles the C test FMU and zips it as DIR/Integrator.fmu (description guid `md_guid`).
fn build_test_fmu(dir: &Path, md_guid: &str) -> PathBuf {
    build_test_fmu_of(dir, md_guid, true)
}

/// [`build_test_fmu`] declaring `variable_step` as canHandleVariableCommunicationStepSize.
fn build_test_fmu_of(dir: &Path, md_guid: &str, variable_step: bool) -> PathBuf {
    let src = dir.join("integrator.c");
    std::fs::write(
        &src,
        TEST_FMU_C.replace("\"GUID\"", &format!("\"{TEST_FMU_GUID}\"")),
    )
    .unwrap();
    let so = dir.join("Integrator.so");
    let status = Command::new("cc")
        .args(["-std=c99", "-Wall", "-Werror", "-shared", "-fPIC", "-o"])
        .arg(&so)
        .arg(&src)
        .arg("-lm")
        .status()
        .expect("running the system C compiler `cc`");
    assert!(status.success(), "compiling the C test FMU failed");
    let fmu = dir.join("Integrator.fmu");
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&fmu).unwrap());
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    zip.start_file("modelDescription.xml", opts).unwrap();
    zip.write_all(test_model_description_of(md_guid, variable_step).as_bytes())
        .unwrap();
    zip.add_directory("resources/", opts).unwrap();
    zip.start_file("binaries/linux64/Integrator.so", opts)
        .unwrap();
    zip.write_all(&std::fs::read(&so).unwrap()).unwrap();
    zip.finish().unwrap();
    fmu
}

/// A fixed-step FMU (canHandleVariableCommunicationStepSize="false") gets the same h on
/// every step, the last included, to the last bit: 0.1 s steps to 0.3 s (t0 + 3·0.1 is not
/// 0.3 in binary; the last step used to be the remainder, 0.09999999999999998 s). A
/// variable-step FMU's last step lands on the stop time instead.
#[test]
fn a_fixed_step_fmu_gets_one_step_size() {
    let dir = work_dir("master-fixed-step");
    for variable in [false, true] {
        let fmu = build_test_fmu_of(&dir, TEST_FMU_GUID, variable);
        let report = run_cosim(
            &fmu,
            None,
            None,
            CosimOptions {
                step: Some(0.1),
                stop_time: Some(0.3),
                start_values: vec![],
                start_strings: vec![("label".into(), "log_h".into())],
            },
        )
        .unwrap();
        let hs: Vec<f64> = report
            .log
            .iter()
            .filter_map(|m| m.message.strip_prefix("h = ")?.parse().ok())
            .collect();
        assert_eq!(hs.len(), 3, "{:?}", report.log);
        if variable {
            assert_eq!(hs[..2], [0.1, 0.1]);
            assert_eq!(0.2 + hs[2], 0.3, "the last step lands on the stop time");
        } else {
            assert_eq!(hs, vec![0.1; 3], "variable steps sent to a fixed-step FMU");
        }
        assert_eq!(report.time, 0.3);
    }
}

/// y' = k·u with u from a zero-order-hold CSV: u = 1 on [0, 0.3), 3 from 0.3 s, k = 2, steps
/// of 0.1 s to 0.55 s (last step shortened to 0.05 s). Exactly y(0.55) = 2·(0.3·1 + 0.25·3) =
/// 2.1; the FMU's own time check passes, the CSV has a row per step, the logger formats `%%`
/// and messages longer than its 1024-byte buffer, and the String start value arrives.
#[test]
fn master_runs_a_c_test_fmu() {
    let dir = work_dir("master-c-fmu");
    let fmu = build_test_fmu(&dir, TEST_FMU_GUID);
    let input = dir.join("u.csv");
    std::fs::write(&input, "time,u\n0,1\n0.3,3\n").unwrap();
    let output = dir.join("y.csv");
    let report: CosimReport = run_cosim(
        &fmu,
        Some(&input),
        Some(&output),
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(0.55),
            start_values: vec![("k".into(), 2.0)],
            start_strings: vec![("label".into(), "hello %s world".into())],
        },
    )
    .unwrap();
    assert_eq!(report.model_name, "Integrator");
    assert_eq!(report.steps, 6);
    assert_eq!(report.time, 0.55);
    // one wall time per completed communication step
    assert_eq!(report.step_wall_times.len(), 6);
    assert!(report
        .step_wall_times
        .iter()
        .all(|t| t.is_finite() && *t >= 0.0));
    assert!(!report.terminated_early);
    assert_eq!(report.output_names, vec!["y", "n", "positive"]);
    assert!(
        rel_diff(report.output("y").unwrap(), 2.1) < 1e-12,
        "{:?}",
        report.outputs
    );
    assert_eq!(report.output("n"), Some(6.0));
    assert_eq!(report.output("positive"), Some(1.0));

    let log: Vec<String> = report.log.iter().map(|m| m.message.clone()).collect();
    assert!(
        log.iter()
            .any(|m| m.starts_with("instantiated with resources file:")
                && m.ends_with("(100% sure)")),
        "{log:#?}"
    );
    assert!(
        log.iter()
            .any(|m| m == "initialized: k = 2, label = hello %s world"),
        "{log:#?}"
    );
    let long = log
        .iter()
        .find(|m| m.starts_with("step 3: 50% of xxx"))
        .expect("long message");
    assert_eq!(long.len(), "step 3: 50% of ".len() + 2999 + "|end".len());
    assert!(
        log.iter()
            .any(|m| m == "terminated at t = 0.55 after 6 steps"),
        "{log:#?}"
    );

    let (header, rows) = read_csv(&output);
    assert_eq!(header, vec!["time", "y", "n", "positive"]);
    assert_eq!(rows.len(), 7, "a row at t = 0 and one per step");
    let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    for (t, want) in times.iter().zip([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.55]) {
        assert!((t - want).abs() < 1e-12, "{times:?}");
    }
    // y after 0.3 s is 0.6 (u = 1), then grows by 2·3·0.1 per step.
    assert!((rows[3][1] - 0.6).abs() < 1e-12, "{rows:?}");
    assert!((rows[4][1] - 1.2).abs() < 1e-12, "{rows:?}");
    let stray: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".partial"))
        .collect();
    assert!(stray.is_empty(), "temporary files left: {stray:?}");
}

/// An asynchronous FMU (fmi2DoStep returns fmi2Pending; the master passes no stepFinished
/// callback, so it polls fmi2GetStatus(fmi2DoStepStatus)) gives the synchronous run's result:
/// y(0.55) = 2.1 in 6 steps, and the FMU's own check that no step starts while one is pending
/// holds.
#[test]
fn master_waits_for_pending_steps() {
    let dir = work_dir("master-c-fmu-async");
    let fmu = build_test_fmu(&dir, TEST_FMU_GUID);
    let input = dir.join("u.csv");
    std::fs::write(&input, "time,u\n0,1\n0.3,3\n").unwrap();
    let report = run_cosim(
        &fmu,
        Some(&input),
        None,
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(0.55),
            start_values: vec![("k".into(), 2.0)],
            start_strings: vec![("label".into(), "async".into())],
        },
    )
    .unwrap();
    assert_eq!(report.steps, 6);
    assert!(!report.terminated_early);
    assert!(
        rel_diff(report.output("y").unwrap(), 2.1) < 1e-12,
        "{:?}",
        report.outputs
    );
    assert_eq!(report.output("n"), Some(6.0));
}

/// A pending step whose status query fails leaves the instance abandoned: the run fails naming
/// the failed query, and since the FMU may still be computing, its unpacked files (and its
/// library) are kept for the rest of the process rather than removed under it.
#[test]
fn master_keeps_an_fmu_whose_step_was_left_pending() {
    let dir = work_dir("master-c-fmu-lost");
    let fmu = build_test_fmu(&dir, TEST_FMU_GUID);
    let msg = cosim_error(
        &fmu,
        None,
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(0.5),
            start_values: vec![],
            start_strings: vec![("label".into(), "lost".into())],
        },
    );
    assert!(
        msg.contains("fmi2GetStatus") && msg.contains("left pending"),
        "{msg}"
    );
    let kept = msg
        .split("unpacked files stay in ")
        .nth(1)
        .and_then(|r| r.split(" until").next())
        .unwrap_or_else(|| panic!("{msg}"));
    let kept = Path::new(kept);
    assert!(kept.join("binaries").is_dir(), "{msg}");
    assert!(kept.join("modelDescription.xml").is_file(), "{msg}");
}

/// fmi2Discard + fmi2Terminated ends the run early and is reported; a wrong GUID makes
/// fmi2Instantiate fail with the FMU's own log line; unknown variable names fail before the
/// FMU is loaded, listing what exists.
#[test]
fn master_handles_early_end_and_errors() {
    let dir = work_dir("master-c-fmu-errors");
    let fmu = build_test_fmu(&dir, TEST_FMU_GUID);
    let report = run_cosim(
        &fmu,
        None,
        None,
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(1.0),
            start_values: vec![("stop_after".into(), 4.0)],
            start_strings: vec![],
        },
    )
    .unwrap();
    assert!(report.terminated_early);
    assert_eq!(report.steps, 4);
    // the time reached is the last completed communication point, not the discarded step's end
    assert!((report.time - 0.4).abs() < 1e-12, "{}", report.time);
    assert_eq!(report.output("n"), Some(4.0));
    // an FMU that ends the run part way through a step: the outputs and the time are those of
    // fmi2LastSuccessfulTime (y = k u t = 0.45 at 0.45 s), one more row in the CSV
    let csv = dir.join("partial.csv");
    let report = run_cosim(
        &fmu,
        None,
        Some(&csv),
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(1.0),
            start_values: vec![("stop_after".into(), 4.0), ("u".into(), 1.0)],
            start_strings: vec![("label".into(), "partial".into())],
        },
    )
    .unwrap();
    assert!(report.terminated_early);
    assert_eq!(report.steps, 4);
    assert!((report.time - 0.45).abs() < 1e-12, "{}", report.time);
    assert!(
        rel_diff(report.output("y").unwrap(), 0.45) < 1e-12,
        "{:?}",
        report.outputs
    );
    let (_, rows) = read_csv(&csv);
    assert_eq!(rows.len(), 6, "{rows:?}");
    assert!((rows[5][0] - 0.45).abs() < 1e-12, "{rows:?}");

    let msg = cosim_error(
        &fmu,
        None,
        CosimOptions {
            start_values: vec![("kk".into(), 1.0)],
            ..CosimOptions::default()
        },
    );
    assert!(
        msg.contains("`kk`") && msg.contains("k, label, stop_after"),
        "{msg}"
    );

    // an output the FMU computes (no initial="exact"/"approx") takes no start value
    let msg = cosim_error(
        &fmu,
        None,
        CosimOptions {
            start_values: vec![("n".into(), 1.0)],
            ..CosimOptions::default()
        },
    );
    assert!(msg.contains("`n`") && msg.contains("can be set"), "{msg}");

    // after fmi2Fatal the master calls nothing more, fmi2FreeInstance included (FMI 2.0
    // §2.1.3): the test FMU creates the file named by `label` if it is freed after fmi2Fatal
    let marker = dir.join("freed-after-fatal");
    let _ = std::fs::remove_file(&marker);
    let msg = cosim_error(
        &fmu,
        None,
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(1.0),
            start_values: vec![("stop_after".into(), -2.0)],
            start_strings: vec![("label".into(), marker.to_str().unwrap().into())],
        },
    );
    assert!(
        msg.contains("fmi2Fatal") && msg.contains("corrupted beyond repair"),
        "{msg}"
    );
    assert!(
        !marker.exists(),
        "the master freed the instance after fmi2Fatal"
    );
    // the instance itself refuses every call after fmi2Fatal, whoever drives it
    {
        use coldspray::master::fmi2::Fmi2Library;
        let lib = Fmi2Library::load(&dir.join("Integrator.so")).unwrap();
        let uri = format!("file://{}", dir.display());
        let inst = lib
            .instantiate("direct", TEST_FMU_GUID, &uri, false, false)
            .unwrap();
        inst.set_integer(&[7], &[-1]).unwrap(); // stop_after = -1: fatal at the second step
        inst.setup_experiment(0.0, Some(1.0)).unwrap();
        inst.enter_initialization_mode().unwrap();
        inst.exit_initialization_mode().unwrap();
        assert!(inst.do_step(0.0, 0.1).unwrap());
        let e = format!("{:#}", inst.do_step(0.1, 0.1).unwrap_err());
        assert!(e.contains("fmi2Fatal"), "{e}");
        assert!(inst.is_fatal());
        let e = format!("{:#}", inst.get_real(&[2]).unwrap_err());
        assert!(e.contains("no further call"), "{e}");
        drop(inst); // leaks the instance: no fmi2FreeInstance after fmi2Fatal
        std::mem::forget(lib); // and its code stays loaded
    }

    let input = dir.join("bad.csv");
    std::fs::write(&input, "time,y\n0,1\n").unwrap();
    let msg = cosim_error(&fmu, Some(&input), CosimOptions::default());
    assert!(msg.contains("column `y` is not an input"), "{msg}");

    let wrong = dir.join("wrong");
    std::fs::create_dir_all(&wrong).unwrap();
    let fmu_wrong = build_test_fmu(&wrong, "{another-guid}");
    let msg = cosim_error(
        &fmu_wrong,
        None,
        CosimOptions {
            step: Some(0.1),
            stop_time: Some(1.0),
            ..Default::default()
        },
    );
    assert!(
        msg.contains("fmi2Instantiate returned NULL") && msg.contains("wrong guid {another-guid}"),
        "{msg}"
    );
}

/// What the master refuses, each before it touches an earlier result file: a step longer than
/// the run, more than `MAX_STEPS` steps, an output directory that does not exist (before the
/// FMU is loaded), and an output the FMU returns as NaN (named, with its time). Without step
/// and stop time it runs the FMU's DefaultExperiment (0.1 s steps to 1 s), and an input's
/// start value reaches the FMU in initialization mode (the test FMU refuses it before).
#[test]
fn master_refuses_what_it_cannot_run_and_keeps_earlier_results() {
    let dir = work_dir("master-c-fmu-refusals");
    let fmu = build_test_fmu(&dir, TEST_FMU_GUID);
    let output = dir.join("keep.csv");
    std::fs::write(&output, "time,y,n,positive\n0,1,0,1\n").unwrap();
    let run = |opts: CosimOptions, out: &Path| {
        format!("{:#}", run_cosim(&fmu, None, Some(out), opts).unwrap_err())
    };
    let opts = |step: f64, stop: f64| CosimOptions {
        step: Some(step),
        stop_time: Some(stop),
        ..Default::default()
    };
    let msg = run(opts(1.0, 3e-7), &output);
    assert!(msg.contains("longer than the run"), "{msg}");
    // argument errors name their flag and are the library's InvalidArgument (exit code 2),
    // checked before the FMU is loaded: a value of the wrong type, an input column twice
    let arg_flag = |e: anyhow::Error| match e.downcast_ref::<coldspray::Error>() {
        Some(coldspray::Error::InvalidArgument { name, reason }) => (name.clone(), reason.clone()),
        _ => panic!("not an argument error: {e:#}"),
    };
    let fractional = CosimOptions {
        start_values: vec![("stop_after".into(), 1.5)],
        ..opts(0.1, 1.0)
    };
    let (flag, reason) = arg_flag(run_cosim(&fmu, None, None, fractional).unwrap_err());
    assert_eq!(flag, "--start");
    assert!(reason.contains("is an Integer"), "{reason}");
    let twice = dir.join("twice.csv");
    std::fs::write(
        &twice,
        "time,u,u
0,1,2
",
    )
    .unwrap();
    let (flag, reason) = arg_flag(run_cosim(&fmu, Some(&twice), None, opts(0.1, 1.0)).unwrap_err());
    assert_eq!(flag, "--input");
    assert!(reason.contains("appears twice"), "{reason}");
    let (flag, _) = arg_flag(run_cosim(&fmu, None, None, opts(-1.0, 1.0)).unwrap_err());
    assert_eq!(flag, "--step");
    let msg = run(opts(1e-300, 1e10), &output);
    assert!(msg.contains("at most 1e6"), "{msg}");
    let msg = run(opts(0.1, 1.0), &dir.join("missing/out.csv"));
    assert!(
        msg.contains("does not exist") && msg.contains("missing"),
        "{msg}"
    );
    let nan = CosimOptions {
        start_strings: vec![("label".into(), "nan".into())],
        ..opts(0.1, 1.0)
    };
    let msg = run(nan, &output);
    assert!(msg.contains("output `y` = NaN at t = 2e-1 s"), "{msg}");
    assert_eq!(
        std::fs::read_to_string(&output).unwrap(),
        "time,y,n,positive\n0,1,0,1\n",
        "an earlier result was touched"
    );
    // the rows the failed run completed (t = 0 and 0.1 s) are not lost: beside the output
    let partial = coldspray::master::cosim::partial_path(&output);
    assert_eq!(partial.file_name().unwrap(), "keep.partial.csv");
    assert!(
        msg.contains("keep.partial.csv") && msg.contains("t = 1e-1 s"),
        "{msg}"
    );
    let (header, rows) = read_csv(&partial);
    assert_eq!(header, ["time", "y", "n", "positive"]);
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert_eq!((rows[0][0], rows[1][0], rows[1][2]), (0.0, 0.1, 1.0));
    let report = run_cosim(
        &fmu,
        None,
        Some(&output),
        CosimOptions {
            start_values: vec![("u".into(), 2.0), ("k".into(), 1.5)],
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!((report.steps, report.time), (10, 1.0));
    assert!(
        rel_diff(report.output("y").unwrap(), 3.0) < 1e-12,
        "{:?}",
        report.outputs
    );
    assert_eq!(report.output_units.len(), report.output_names.len());
}

/// The error of a co-simulation run that must fail, with its causes (`{:#}`).
fn cosim_error(fmu: &Path, input: Option<&Path>, opts: CosimOptions) -> String {
    format!("{:#}", run_cosim(fmu, input, None, opts).unwrap_err())
}

// ---------------------------------------------------------------------------------------------
// The impact FMU

fn impact_fmu() -> PathBuf {
    let fmu = manifest_dir().join("target/fmu/ColdSprayImpact.fmu");
    assert!(
        fmu.is_file(),
        "{} does not exist: build it first with `bash fmu/build.sh` (the README's test command \
         does this before `cargo test`)",
        fmu.display()
    );
    fmu
}

/// The FMU's scene: resources/default.toml (= examples/default.toml) with the parameters the
/// tests set: 6 particles across the diameter, an SPH substrate (set explicitly, although it
/// is the default, to pass a String parameter; the rigid wall currently fails numerically).
fn small_scene() -> Scene {
    let mut scene = Scene::from_toml_str(DEFAULT_SCENE).unwrap();
    scene.numerics.resolution = 6;
    scene.substrate.kind = SubstrateKind::Sph;
    scene
}

fn small_scene_options(stop_time: f64) -> CosimOptions {
    CosimOptions {
        step: Some(1e-9),
        stop_time: Some(stop_time),
        start_values: vec![("resolution".into(), 6.0)],
        start_strings: vec![("substrate_kind".into(), "sph".into())],
    }
}

fn assert_matches(report: &CosimReport, reference: &Outputs, what: &str) {
    assert_eq!(
        report.output("sticking_state"),
        Some(f64::from(reference.outcome.code())),
        "{what}: outcome"
    );
    for (name, want) in [
        ("rebound_velocity", reference.rebound_velocity),
        ("adhesion_energy", reference.adhesion_energy),
    ] {
        let got = report.output(name).unwrap();
        assert!(
            rel_diff(got, want) <= 1e-9,
            "{what}: {name}: FMU {got} vs Impact::run {want}"
        );
    }
}

/// The FMU run through the master reproduces the component: outcome, rebound velocity and
/// adhesion energy equal `Impact::run()` on the same scene to 1e-9 relative (the FMU steps the
/// same `Impact` in 1 ns communication steps; internal steps do not depend on them).
#[test]
fn impact_fmu_matches_impact_run() {
    let fmu = impact_fmu();
    let reference = Impact::new(&small_scene()).unwrap().run().unwrap();
    let dir = work_dir("master-impact-fmu");
    let output = dir.join("result.csv");
    // Stop a little after the reference decided (or at its end time): the outputs then hold.
    let stop = ((reference.time / 1e-9).ceil() + 5.0) * 1e-9;
    let report = run_cosim(&fmu, None, Some(&output), small_scene_options(stop)).unwrap();
    assert_eq!(report.model_name, "ColdSprayImpact");
    assert_matches(&report, &reference, "single impact");
    assert_eq!(report.output("impact_count"), Some(1.0));
    let (header, rows) = read_csv(&output);
    assert_eq!(header[0], "time");
    assert!(header.iter().any(|h| h == "sticking_state"));
    assert_eq!(rows.len() as u64, report.steps + 1);
}

/// A start value the impact FMU itself refuses (a negative particle velocity; a preset name in
/// the wrong case) is the user's argument like one the master refuses before loading: an
/// InvalidArgument (exit code 2) naming `--start` / `--start-string`, with the FMU's reason.
/// (It was a plain error, exit code 1, while a type error of the same flag was 2.)
#[test]
fn impact_fmu_refusing_a_start_value_names_the_flag() {
    let fmu = impact_fmu();
    for (opts, flag, needle) in [
        (
            CosimOptions {
                start_values: vec![("particle_velocity".into(), -5.0)],
                ..small_scene_options(1e-9)
            },
            "--start",
            "particle_velocity",
        ),
        (
            CosimOptions {
                start_strings: vec![("accuracy".into(), "Draft".into())],
                ..small_scene_options(1e-9)
            },
            "--start-string",
            "accuracy",
        ),
    ] {
        let e = run_cosim(&fmu, None, None, opts).unwrap_err();
        match e.downcast_ref::<coldspray::Error>() {
            Some(coldspray::Error::InvalidArgument { name, reason }) => {
                assert_eq!(name, flag, "{e:#}");
                assert!(
                    reason.contains("the FMU refused") && reason.contains(needle),
                    "{e:#}"
                );
            }
            _ => panic!("not an argument error: {e:#}"),
        }
    }
}

/// `cosim` shows the FMU's warnings on stderr: the master turns on its logStatusWarning
/// category (loggingOn stays off: logAll would log every step). A `resolution` set as a start
/// value over the `scene` text's, and a velocity in the text that the input replaces, are
/// both named.
#[test]
fn cosim_shows_the_fmu_warnings() {
    let fmu = impact_fmu();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coldspray"))
        .arg("cosim")
        .arg(&fmu)
        .args([
            "--start",
            "resolution=6",
            "--stop-time",
            "1e-9",
            "--start-string",
        ])
        .arg("scene=[numerics]\nresolution = 8\n[particle]\nvelocity = 700\n")
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{e}");
    assert!(
        e.contains("warning: FMU") && e.contains("wins over the scene text"),
        "{e}"
    );
    assert!(e.contains("particle.velocity"), "{e}");
}

/// `bench-fmu` passes the scene to the FMU without the keys its inputs carry (it drew six
/// warnings, "the scene text sets particle.velocity; the input particle_velocity drives every
/// impact instead", one per key and run), and reports the held steps' own cost (it took the
/// difference of two whole runs, which printed 0.00 µs when the impact's noise swamped it).
#[test]
fn bench_fmu_draws_no_warnings_and_times_the_held_steps() {
    let fmu = impact_fmu();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_coldspray"))
        .arg("bench-fmu")
        .arg(&fmu)
        .args(["--set", "numerics.resolution=6"])
        .output()
        .unwrap();
    let (o, e) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{e}");
    assert!(!e.contains("warning"), "{e}");
    assert!(o.contains("same rebound velocity     true"), "{o}");
    let per_step: f64 = o
        .lines()
        .find_map(|l| l.strip_prefix("FMU call cost per step"))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no cost per step in {o}"));
    assert!(per_step > 0.0, "{o}");
    assert!(o.contains("measured on 100000 held steps"), "{o}");
}

/// What the user gives `cosim` and the FMU or the master refuses is an argument error (exit
/// code 2), as a bad flag: a malformed `--input` table (a NaN cell, time going back) and a
/// `scene` text the FMU refuses at fmi2ExitInitializationMode (both exited with 1).
#[test]
fn cosim_refusals_of_what_the_user_gave_exit_with_2() {
    let fmu = impact_fmu();
    let dir = std::env::temp_dir().join(format!("coldspray-cosim-args-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let nan = dir.join("nan.csv");
    std::fs::write(&nan, "time,particle_velocity\n0,nan\n").unwrap();
    let back = dir.join("back.csv");
    std::fs::write(&back, "time,particle_velocity\n1e-9,500\n0,600\n").unwrap();
    for (args, says) in [
        (
            vec!["--input".to_string(), nan.display().to_string()],
            "--input",
        ),
        (
            vec!["--input".to_string(), back.display().to_string()],
            "--input",
        ),
        (
            vec![
                "--start-string".to_string(),
                "scene=[numerics]\nresolution = 3\n".into(),
            ],
            "numerics.resolution",
        ),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_coldspray"))
            .arg("cosim")
            .arg(&fmu)
            .args(&args)
            .args(["--stop-time", "1e-9"])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A particle stream from a CSV: a second particle (650 m/s, 25 µm) arrives after the first
/// impact is decided; the FMU starts a second impact from it, whose outputs equal
/// `Impact::run()` on that particle.
#[test]
fn impact_fmu_runs_a_particle_stream() {
    let fmu = impact_fmu();
    let first = Impact::new(&small_scene()).unwrap().run().unwrap();
    let mut second_scene = small_scene();
    second_scene.particle.velocity = 650.0;
    second_scene.particle.diameter = 25e-6;
    let second = Impact::new(&second_scene).unwrap().run().unwrap();
    let t2 = ((first.time / 1e-9).ceil() + 3.0) * 1e-9;
    let stop = t2 + ((second.time / 1e-9).ceil() + 5.0) * 1e-9;

    let dir = work_dir("master-impact-stream");
    let input = dir.join("particles.csv");
    std::fs::write(
        &input,
        format!(
            "time,particle_velocity,particle_diameter,particle_temperature\n\
             0,500,20e-6,293\n{t2:e},650,25e-6,293\n"
        ),
    )
    .unwrap();
    let report = run_cosim(&fmu, Some(&input), None, small_scene_options(stop)).unwrap();
    assert_eq!(
        report.output("impact_count"),
        Some(2.0),
        "{:?}",
        report.outputs
    );
    assert_matches(&report, &second, "second impact");
}

/// Mid-impact (20 ns, before any decision) the FMU's outputs equal the same `Impact` stepped
/// in the same 1 ns chunks, to 1e-9 relative: the master passes the communication points and
/// the parameters through unchanged.
#[test]
fn impact_fmu_matches_chunked_impact_mid_impact() {
    let fmu = impact_fmu();
    let n = 20;
    let mut reference = Impact::new(&small_scene()).unwrap();
    for _ in 0..n {
        reference.step(1e-9).unwrap();
    }
    let r = reference.outputs();
    let report = run_cosim(&fmu, None, None, small_scene_options(n as f64 * 1e-9)).unwrap();
    assert_eq!(report.steps, n);
    assert_eq!(
        report.output("sticking_state"),
        Some(f64::from(r.outcome.code()))
    );
    for (name, want) in [
        ("plastic_work", r.plastic_work),
        ("max_temperature", r.max_temperature),
        ("adhesion_energy", r.adhesion_energy),
        ("energy_error", r.energy_error),
        ("contact_time", r.contact_time),
    ] {
        let got = report.output(name).unwrap();
        assert!(
            rel_diff(got, want) <= 1e-9,
            "{name}: FMU {got} vs Impact {want}"
        );
    }
    assert!(
        r.plastic_work > 0.0,
        "the particle should be deforming at 20 ns"
    );
}

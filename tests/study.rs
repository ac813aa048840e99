//! The measurement commands of issue 5: `study` (accuracy against cost), `bench` (threads,
//! LAMMPS-comparable case, resolution scaling) and `effects`. Kept cheap: small resolutions and
//! few steps.

use std::process::Command;

fn coldspray() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coldspray"))
}

/// The numbers of a JSON array.
fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Asserts that a command succeeded, showing its stderr if not.
fn assert_success(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("coldspray-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `study --quick --case hertz` writes a CSV with the documented columns (one row per run:
/// 3 resolutions + 2 extra CFL numbers, × 2 contact methods), a non-empty PNG and the markdown
/// table; every run's errors against Hertz (physics.md §5: t_c = 30.8 ns, F_max = 0.224 N) are
/// finite, and below 100 % (a solver that lost the contact would give ≥ 100 %). On the finest
/// rung (16) penalty contact meets Hertz within 10 % (the tolerance; measured t_c /
/// F_max 4.6 / 3.2 %). Multipliers do not at this speed (50 m/s, δ_max = 0.42 spacings at 16):
/// measured 14.3 / 14.2 % at 16 (20.0 / 9.9 % at 12, 39.6 / 45.1 % at 8); asserted is only
/// that their contact-time error shrinks from 8 to 12 to 16 (`hertz_elastic_sphere_on_rigid_wall`
/// in tests/oracles.rs has the same shortfall of the peak force at 100 m/s).
#[test]
fn quick_hertz_study_writes_csv_png_and_markdown() {
    let dir = tmpdir("study");
    let out = coldspray()
        .args(["study", "--quick", "--case", "hertz", "--output-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_success(&out);
    // the closing line names the files by their paths (it printed `study_<case>.png`)
    let err = String::from_utf8_lossy(&out.stderr);
    let png = dir.join("study_hertz.png");
    assert!(
        err.contains(&format!("{}", png.display())) && !err.contains("<case>"),
        "{err}"
    );
    // the tables of the runs so far are gone once the study is complete
    for p in ["study.partial.csv", "study.partial.md"] {
        assert!(!dir.join(p).exists(), "{p} left behind");
    }
    let csv = std::fs::read_to_string(dir.join("study.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(head, coldspray::study::CSV_COLUMNS);
    for col in [
        "method",
        "resolution",
        "cfl",
        "wall_time_s",
        "particles",
        "steps",
        "outcome",
        "rebound_velocity_m_s",
        "adhesion_energy_J",
        "flattening_ratio",
        "max_plastic_strain",
        "energy_error",
        "err_contact_time",
        "err_peak_force",
        "hourglass_energy_peak_J",
        "hourglass_released_J",
        "contact_work_J",
        "error",
    ] {
        assert!(head.contains(&col), "missing column {col}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 10, "{csv}");
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let mut methods = std::collections::BTreeSet::new();
    for r in &rows {
        assert_eq!(r.len(), head.len(), "{r:?}");
        assert_eq!(r[col("case")], "hertz");
        methods.insert(r[col("method")]);
        for c in ["err_contact_time", "err_peak_force", "error", "wall_time_s"] {
            let v: f64 = r[col(c)].parse().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v >= 0.0, "{c} = {}", r[col(c)]);
            if c != "wall_time_s" {
                assert!(v < 1.0, "{c} = {v}");
            }
        }
        if r[col("resolution")] == "16" && r[col("method")] == "penalty" {
            for c in ["err_contact_time", "err_peak_force"] {
                let v: f64 = r[col(c)].parse().unwrap();
                assert!(v < 0.10, "penalty at 16: {c} = {v}");
            }
        }
        // the hourglass energy's peak bounds what it gave back (peak − final ≥ 0)
        let peak: f64 = r[col("hourglass_energy_peak_J")].parse().unwrap();
        let back: f64 = r[col("hourglass_released_J")].parse().unwrap();
        assert!(peak >= back && back >= 0.0, "peak {peak} J, back {back} J");
        // the contact's net work, beside the energy error that does not see it
        let wc: f64 = r[col("contact_work_J")].parse().unwrap();
        assert!(wc.is_finite(), "contact work {wc} J");
    }
    assert_eq!(methods.len(), 2, "both contact methods");
    let tc_err = |res: &str| -> f64 {
        let r = rows
            .iter()
            .find(|r| r[col("method")] == "lagrange" && r[col("resolution")] == res)
            .unwrap_or_else(|| panic!("no multiplier run at {res}"));
        r[col("err_contact_time")].parse().unwrap()
    };
    let (e8, e12, e16) = (tc_err("8"), tc_err("12"), tc_err("16"));
    assert!(
        e16 < e12 && e12 < e8,
        "multipliers' t_c error {e8} / {e12} / {e16} at 8 / 12 / 16"
    );
    let png = std::fs::metadata(dir.join("study_hertz.png")).unwrap();
    assert!(png.len() > 1000, "PNG of {} bytes", png.len());
    let md = std::fs::read_to_string(dir.join("study.md")).unwrap();
    assert!(md.contains("| method | res | CFL |") && md.contains("Hertz"));
    assert!(String::from_utf8_lossy(&out.stdout).contains("| lagrange | 16 |"));
}

/// Richardson extrapolation through the public API: f(h) = 1 + h² on the ladder 8, 12, 16
/// (h = 1/resolution) extrapolates to 1 with observed order 2, within 1e-9 (the method is exact
/// for a pure power law).
#[test]
fn richardson_extrapolates_a_known_sequence() {
    let h = [1.0 / 8.0, 1.0 / 12.0, 1.0 / 16.0];
    let r = coldspray::study::richardson(h, h.map(|h| 1.0 + h * h)).unwrap();
    assert!(r.observed());
    assert!((r.value - 1.0).abs() < 1e-9, "f∞ = {}", r.value);
    assert!((r.order - 2.0).abs() < 1e-9, "p = {}", r.order);
}

/// `bench --threads 1,2 --json` reports one run per thread count (threads 1 and 2), the
/// speed-up of each over the first (1 for the first, finite and positive for the second), the
/// fastest of three timings with their median, and keeps the top-level contract fields.
#[test]
fn bench_threads_json_has_both_entries() {
    let out = coldspray()
        .args([
            "bench",
            "--set",
            "numerics.resolution=6",
            "--steps",
            "5",
            "--threads",
            "1,2",
            "--json",
        ])
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "particles",
        "steps",
        "neighbors_per_particle",
        "threads",
        "us_per_particle_step",
        "stage_share",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    let runs = v["runs"].as_array().unwrap();
    let threads: Vec<u64> = runs
        .iter()
        .map(|r| r["threads"].as_u64().unwrap())
        .collect();
    assert_eq!(threads, vec![1, 2]);
    for r in runs {
        let us = r["us_per_particle_step"].as_f64().unwrap();
        assert!(us.is_finite() && us > 0.0);
        assert_eq!(r["repeats"].as_u64(), Some(3));
        let median = r["us_median"].as_f64().unwrap();
        assert!(median.is_finite() && median > 0.0);
    }
    let sp = numbers(&v["speedup"]);
    assert_eq!(sp.len(), 2);
    assert_eq!(sp[0], 1.0);
    assert!(sp[1].is_finite() && sp[1] > 0.0);
    // the machine's reference speed-up: 1 on one thread by definition, on two threads a
    // measured ratio (positive; its size is the bench's to report, not a test's to assert)
    let ms = numbers(&v["machine_speedup"]);
    assert_eq!(ms.len(), 2);
    assert_eq!(ms[0], 1.0);
    assert!(ms[1].is_finite() && ms[1] > 0.0, "{ms:?}");
}

/// `bench --case lammps --scaling 4,5,6 --json`: the LAMMPS-comparable case has two SPH bodies
/// (more particles than the projectile alone) with 20–40 reference neighbours per particle, and
/// the scaling has one full impact per resolution with growing particle counts, a finite
/// fitted exponent, and per rung the cost per particle-step and the stage shares.
#[test]
fn bench_lammps_case_and_scaling() {
    let out = coldspray()
        .args([
            "bench",
            "--case",
            "lammps",
            "--set",
            "numerics.resolution=6",
            "--steps",
            "3",
            "--scaling",
            "4,5,6",
            "--json",
        ])
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["case"], "lammps");
    let nb = v["neighbors_per_particle"].as_f64().unwrap();
    assert!((20.0..40.0).contains(&nb), "neighbours {nb}");
    let pts = v["scaling"].as_array().unwrap();
    assert_eq!(pts.len(), 3);
    let n: Vec<u64> = pts
        .iter()
        .map(|p| p["particles"].as_u64().unwrap())
        .collect();
    assert!(n[0] < n[1] && n[1] < n[2], "{n:?}");
    let k = v["scaling_exponent"].as_f64().unwrap();
    assert!(k.is_finite(), "k = {k}");
    // the work exponent is the log-log least-squares slope of N × steps against N
    let (x, y): (Vec<f64>, Vec<f64>) = pts
        .iter()
        .map(|p| {
            let n = p["particles"].as_f64().unwrap();
            (n.ln(), (n * p["steps"].as_f64().unwrap()).ln())
        })
        .unzip();
    let (mx, my) = (x.iter().sum::<f64>() / 3.0, y.iter().sum::<f64>() / 3.0);
    let slope = x
        .iter()
        .zip(&y)
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / x.iter().map(|a| (a - mx).powi(2)).sum::<f64>();
    let kw = v["work_exponent"].as_f64().unwrap();
    assert!(
        (kw - slope).abs() < 1e-9,
        "work exponent {kw}, slope {slope}"
    );
    assert!(kw >= 1.0, "the work grows at least as N: {kw}");
    // per rung: the cost per particle-step is the wall time over N × steps, and the six stage
    // shares over the full impact sum to 1
    for p in pts {
        let f = |k: &str| p[k].as_f64().unwrap();
        let us = f("wall_time") / (f("particles") * f("steps")) * 1e6;
        assert!((f("us_per_particle_step") - us).abs() <= 1e-9 * us, "{p}");
        let share = &p["stage_share"];
        let keys = [
            "stress",
            "forces",
            "external",
            "contact",
            "integrate",
            "stats",
        ];
        let sum: f64 = keys.iter().map(|k| share[*k].as_f64().unwrap()).sum();
        assert!((sum - 1.0).abs() < 1e-9, "{share}");
        // every stage is timed (a share, not its size: that is the bench's to report), and
        // the two SPH passes and the contact stage ran
        assert!(
            keys.iter().all(|k| share[*k].as_f64().unwrap() >= 0.0),
            "{share}"
        );
        for k in ["stress", "forces", "contact"] {
            assert!(share[k].as_f64().unwrap() > 0.0, "{k}: {share}");
        }
    }
}

/// `effects` prints a row for every switch of the issue (baseline, rigid substrate, thermal,
/// damage on, adhesion, plasticity, strain rate) and writes the same table with --output.
#[test]
fn effects_table_has_all_rows() {
    let dir = tmpdir("effects");
    let file = dir.join("effects.md");
    let out = coldspray()
        .args([
            "effects",
            "--set",
            "numerics.resolution=5",
            "--steps",
            "3",
            "--output",
        ])
        .arg(&file)
        .output()
        .unwrap();
    assert_success(&out);
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    for row in [
        "| all as given (baseline) |",
        "| rigid substrate (instead of sph) |",
        "| thermal off |",
        "| damage on |",
        "| adhesion off |",
        "| plasticity off |",
        "| strain_rate off |",
    ] {
        assert!(stdout.contains(row), "missing row {row}\n{stdout}");
    }
    assert!(stdout.contains("| +0.0 % |"), "baseline saving is 0");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), stdout);
}

/// A bad --case or --threads value is refused with a message naming the flag.
#[test]
fn bad_flags_are_named() {
    let out = coldspray()
        .args(["study", "--case", "everything"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--case"));
    let out = coldspray()
        .args(["bench", "--threads", "0", "--steps", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--threads"));
}

/// An override that takes an analytic case away from its reference is refused before any run,
/// naming `--set` and the key (the Taylor bar at 150 m/s was measured against the 287 m/s bar's
/// 26.54 / 11.18 mm and reported 13.6 / 36 % errors; Hertz with plasticity against elastic
/// Hertz); numerical and contact keys are accepted, and the default case takes any key.
#[test]
fn overrides_that_leave_a_reference_are_refused() {
    for (case, set) in [
        ("taylor", "particle.velocity=150"),
        ("taylor", "materials.steel.jc_a=1e9"),
        ("hertz", "effects.plasticity=true"),
        ("hertz", "adhesion.energy=1"),
        ("all", "effects.adhesion=true"),
    ] {
        let dir = std::env::temp_dir().join(format!("cs-study-refuse-{}", std::process::id()));
        let out = coldspray()
            .args([
                "study",
                "--quick",
                "--case",
                case,
                "--set",
                set,
                "--output-dir",
            ])
            .arg(&dir)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{case} {set}: {e}");
        assert!(e.contains("--set") && e.contains(set), "{case} {set}: {e}");
        assert!(
            !dir.join("study.csv").exists(),
            "{case} {set}: a run was written"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
    // accepted: a numerical key for the Taylor bar (one run at resolution 4, a few ms)
    let dir = tmpdir("study-accept");
    let out = coldspray()
        .args(["study", "--case", "taylor", "--resolutions", "4"])
        .args(["--set", "numerics.cfl=0.3", "--output-dir"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_success(&out);
    let _ = std::fs::remove_dir_all(&dir);
}

/// An interrupted study keeps what it finished: `study --case hertz --resolutions 4,24` (8
/// runs: res 4 takes ms, res 24 seconds) killed right after its first progress line has
/// already written study.partial.csv with the header and that one run, and study.partial.md
/// saying the study is in progress (the old code wrote nothing before the last case), while
/// an earlier study's study.csv in the same directory is left as it was.
#[test]
fn interrupted_study_keeps_finished_runs() {
    use std::io::BufRead;
    let dir = tmpdir("study-interrupted");
    std::fs::write(dir.join("study.csv"), "an earlier study\n").unwrap();
    let mut child = coldspray()
        .args([
            "study",
            "--case",
            "hertz",
            "--resolutions",
            "4,24",
            "--output-dir",
        ])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut seen = vec![];
    for line in stderr.lines() {
        let line = line.unwrap();
        let first = line.starts_with("study hertz [1/8]");
        seen.push(line);
        if first {
            break;
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        seen.last()
            .is_some_and(|l| l.starts_with("study hertz [1/8]")),
        "{seen:?}"
    );
    let csv = std::fs::read_to_string(dir.join("study.partial.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2, "{csv}");
    assert_eq!(lines[0], coldspray::study::CSV_COLUMNS.join(","));
    assert!(lines[1].starts_with("hertz,lagrange,4,"), "{csv}");
    let md = std::fs::read_to_string(dir.join("study.partial.md")).unwrap();
    assert!(
        md.contains("Study in progress") && md.contains("run 1 of 8"),
        "{md}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("study.csv")).unwrap(),
        "an earlier study\n",
        "an earlier study's table was replaced"
    );
}

/// `bench` checks a scene against the free memory before building it, as `impact` does:
/// a scene beyond the free memory (here resolution 160 or so: ~18.5 million particles,
/// ~37 GB) is a clear "scene too large" error with exit code 2, not an allocation failure
/// that aborts.
#[test]
fn bench_refuses_a_scene_too_large_for_memory() {
    // the smallest resolution whose estimate exceeds three times this machine's free memory;
    // where none
    // up to the largest allowed, 200, does (more than ≈ 70 GB free, or no /proc/meminfo),
    // 200, which the particle-count limit refuses as too large: either way the bench must
    // refuse it before allocating (no skip)
    let free = coldspray::scene::available_memory();
    let mut s = coldspray::Scene::default_scene();
    let res = (16..=200u32)
        .step_by(8)
        .find(|r| {
            s.set("numerics.resolution", &r.to_string()).unwrap();
            // three times the free memory: free memory that grows while the test runs (other
            // tests ending) must not let the bench build a scene of the machine's size
            free.is_some_and(|f| 3.0 * (f as f64) < s.memory_estimate())
        })
        .unwrap_or(200);
    let out = coldspray()
        .args(["bench", "--set"])
        .arg(format!("numerics.resolution={res}"))
        .args(["--steps", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "resolution {res}: {stderr}");
    assert!(
        stderr.contains("scene too large") && stderr.contains("numerics.resolution"),
        "resolution {res}: {stderr}"
    );
}

/// A variant of the effects table that the scene's validation refuses (damage switched on
/// beside numerics.reference_update) is not timed: its row says n/a and why, the others are
/// timed as usual.
#[test]
fn effects_refused_variant_is_not_timed() {
    let out = coldspray()
        .args([
            "effects",
            "--set",
            "numerics.resolution=5",
            "--set",
            "numerics.reference_update=0.1",
            "--steps",
            "3",
        ])
        .output()
        .unwrap();
    assert_success(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let row = stdout
        .lines()
        .find(|l| l.starts_with("| damage on |"))
        .unwrap_or_else(|| panic!("no damage row\n{stdout}"));
    assert!(
        row.starts_with("| damage on | n/a | n/a | n/a | n/a (not timed: ")
            && row.contains("numerics.reference_update")
            && row.contains("effects.damage = false"),
        "{row}"
    );
    let thermal = stdout
        .lines()
        .find(|l| l.starts_with("| thermal off |"))
        .unwrap();
    assert!(!thermal.contains("n/a"), "{thermal}");
}

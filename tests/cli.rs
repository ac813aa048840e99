//! The command-line interface: JSON contract, exit codes, sweep outputs.

use std::process::Command;

fn coldspray() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coldspray"))
}

/// Runs `cmd`, asserts it was refused as a bad argument (exit code 2, the message naming
/// `what` so a failure says which case), and returns (stdout, stderr).
fn refused(cmd: &mut Command, what: &str) -> (String, String) {
    let out = cmd.output().unwrap();
    let (o, e) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert_eq!(out.status.code(), Some(2), "{what}: {e}");
    (o, e)
}

/// Asserts that a run succeeded (exit code 0), showing its stderr when it did not.
fn assert_success(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `coldspray impact` on the rigid-wall example at resolution 6 (a fraction of a second).
fn tiny_impact() -> Command {
    let mut c = coldspray();
    c.args([
        "impact",
        "examples/rigid_wall.toml",
        "--set",
        "numerics.resolution=6",
    ]);
    c
}

/// `impact --json` prints one object with every field the issue names (the user contract).
#[test]
fn impact_json_has_the_contract_fields() {
    let out = tiny_impact().arg("--json").output().unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "outcome",
        "rebound_velocity",
        "adhesion_energy",
        "plastic_work",
        "initial_kinetic_energy",
        "energy_error",
        "max_temperature",
        "max_plastic_strain",
        "contact_time",
        "max_contact_force",
        "max_penetration",
        "final_length",
        "face_diameter",
        "time",
        "steps",
        "particles",
        "neighbors_per_particle",
        "wall_time",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    assert!(["stuck", "rebounded", "undecided"].contains(&v["outcome"].as_str().unwrap()));
}

/// A setting that has no effect in the scene's configuration runs, with a warning on stderr
/// naming the key (adhesion on a rigid substrate); the default scene prints none.
#[test]
fn setting_without_effect_is_a_warning() {
    let run = |extra: &[&str]| {
        let mut args = vec![
            "impact",
            "--set",
            "numerics.resolution=6",
            "--set",
            "numerics.end_time=2e-9",
        ];
        args.extend_from_slice(extra);
        let out = coldspray().args(&args).output().unwrap();
        assert_success(&out);
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let warned = run(&["--set", "substrate.kind=rigid"]);
    assert!(
        warned.contains("warning: effects.adhesion = true has no effect on a rigid substrate"),
        "{warned}"
    );
    let quiet = run(&[]);
    assert!(!quiet.contains("warning:"), "{quiet}");
    // a critical opening G/σ of 200 µm on a 20 µm particle runs, with a warning saying so
    let wide = run(&["--set", "adhesion.stress=1e5"]);
    assert!(
        wide.contains("warning: adhesion.energy / adhesion.stress: the critical opening u_c = G/σ = 0.0002 m is 10.000 of the particle diameter"),
        "{wide}"
    );
    assert!(!run(&["--set", "adhesion.stress=2e7"]).contains("warning:"));
}

/// A bad scene value exits with code 2 and a message naming the field and the allowed range.
#[test]
fn bad_scene_exits_2_naming_the_field() {
    let out = coldspray()
        .args(["impact", "--set", "particle.velocity=-5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("particle.velocity") && e.contains("3000"), "{e}");
    let out = coldspray()
        .args(["impact", "--set", "particle.colour=3"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("colour"));
}

/// A bad argument of `bench`, `study`, `critical`, `sweep` or `effects` exits with code 2 like
/// a bad scene, naming the flag and the allowed range (`--scaling 4294967304` once wrapped to
/// resolution 8), before anything runs: a resolution too large for the memory, a key the
/// command sets itself, a duplicate count, an output that cannot be written (a review found
/// each one refused only after the impacts before it had run).
#[test]
fn bad_bench_and_study_arguments_exit_2_naming_the_flag() {
    for (args, flag, why) in [
        (
            &["bench", "--scaling", "4294967304"][..],
            "--scaling",
            "4..=200",
        ),
        (&["bench", "--scaling", "2,8"][..], "--scaling", "4..=200"),
        (&["bench", "--threads", "0"][..], "--threads", "[1, 1024]"),
        (
            &["bench", "--threads", "100000"][..],
            "--threads",
            "[1, 1024]",
        ),
        (
            &["study", "--resolutions", "2"][..],
            "--resolutions",
            "4..=200",
        ),
        (&["study", "--case", "foo"][..], "--case", "hertz"),
        // the reviewed gaps: each refused before anything runs or is timed
        (
            &["bench", "--threads", "1,1"][..],
            "--threads",
            "given twice",
        ),
        (
            &["bench", "--scaling", "8,8"][..],
            "--scaling",
            "given twice",
        ),
        (&["bench", "--scaling", "8"][..], "--scaling", "two or more"),
        (
            &["bench", "--scaling", "4,200"][..],
            "--scaling",
            "resolution 200",
        ),
        (
            &["study", "--resolutions", "4,200"][..],
            "--resolutions",
            "resolution 200",
        ),
        (
            &["study", "--set", "numerics.resolution=6"][..],
            "--set numerics.resolution",
            "its ladder",
        ),
        (
            &[
                "study",
                "--case",
                "hertz",
                "--set",
                "effects={plasticity=true}",
            ][..],
            "--set",
            "the Hertz case",
        ),
        (
            &[
                "critical",
                "--resolutions",
                "5,6",
                "--set",
                "numerics.resolution=6",
            ][..],
            "--set numerics.resolution",
            "its ladder",
        ),
        (
            &["critical", "--resolutions", "4,200"][..],
            "--resolutions",
            "resolution 200",
        ),
        (
            &[
                "sweep",
                "--param",
                "numerics.resolution=199,200",
                "--output",
                "/nonexistent-dir/s.csv",
            ][..],
            "--output",
            "does not exist",
        ),
        (
            &["sweep", "--param", "numerics.resolution=199,200"][..],
            "numerics.resolution",
            "exceed the limit",
        ),
        (
            &["sweep", "--velocity", "300:900:1"][..],
            "particle.velocity",
            "a count of 1",
        ),
        (
            &[
                "effects",
                "--steps",
                "5",
                "--output",
                "/nonexistent-dir/x.md",
            ][..],
            "--output",
            "does not exist",
        ),
    ] {
        let out = coldspray().args(args).output().unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {e}");
        // the flag's own check (a resolution refused only by the impact after the timed steps
        // named the scene key instead), and nothing reported
        assert!(e.contains(flag) && e.contains(why), "{args:?}: {e}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

/// `sweep` runs the grid, writes one CSV row per point and a PNG map, and brackets the critical
/// diameter (5 µm sticks, 45 µm rebounds at 500 m/s with the default adhesion; the size effect).
#[test]
fn sweep_writes_csv_png_and_finds_the_critical_diameter() {
    let dir = std::env::temp_dir().join(format!("coldspray-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("s.csv");
    let png = dir.join("s.png");
    // a sweep at resolution 6 with `axes` (and `--output`), its stdout after it succeeded
    let sweep = |axes: &[&str], extra: &[&std::ffi::OsStr]| {
        let out = coldspray()
            .args(["sweep", "--set", "numerics.resolution=6"])
            .args(axes)
            .arg("--output")
            .arg(&csv)
            .args(extra)
            .output()
            .unwrap();
        assert_success(&out);
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let stdout = sweep(
        &["--velocity", "500", "--diameter", "5e-6,45e-6"],
        &["--png".as_ref(), png.as_os_str()],
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 3, "{text}");
    assert!(
        rows[1].contains(",stuck,") && rows[2].contains(",rebounded,"),
        "{text}"
    );
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    assert!(
        stdout.contains("critical diameter at 500.0 m/s"),
        "{stdout}"
    );
    // the diameter alone: the bracket at the scene's velocity (it printed nothing)
    let stdout = sweep(&["--diameter", "5e-6,45e-6"], &[]);
    assert!(
        stdout.contains("critical diameter at 500.0 m/s (the scene's): 25.00 µm"),
        "{stdout}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `critical` brackets the critical diameter by bisection in log d and reports every impact
/// (outcome, rebound velocity, adhesion energy, wall time) so that a near-stick is visible; a
/// bracket whose ends do not stick / rebound exits 2 naming the end to move.
#[test]
fn critical_bisects_and_reports_every_impact() {
    // a resolution-6 bisection between `lo` and `hi` (m), with extra arguments
    let critical = |lo: &str, hi: &str, extra: &[&str]| {
        coldspray()
            .args([
                "critical",
                "--set",
                "numerics.resolution=6",
                "--lo",
                lo,
                "--hi",
                hi,
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = critical("5e-6", "45e-6", &["--tol", "0.5", "--json"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_success(&out);
    assert!(
        stderr.contains("d = 5.0000 µm: stuck (adhesion ")
            && stderr.contains("d = 45.0000 µm: rebounded at "),
        "{stderr}"
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (a, b) = (
        v["stuck"].as_f64().unwrap(),
        v["rebounded"].as_f64().unwrap(),
    );
    assert!(a < b && b / a <= 1.5, "bracket {a:e}..{b:e}");
    let est = v["estimate"].as_f64().unwrap();
    assert!((est - (a * b).sqrt()).abs() <= 1e-12 * est);
    let runs = v["runs"].as_array().unwrap();
    // 9 → 3 → √3 → 3^¼ (≤ 1.5): the two ends and three bisections
    assert_eq!(runs.len(), 5, "{runs:?}");
    assert_eq!(runs[0]["diameter"].as_f64(), Some(5e-6));
    assert_eq!(runs[1]["diameter"].as_f64(), Some(45e-6));
    for r in runs {
        let d = r["diameter"].as_f64().unwrap();
        let vr = r["rebound_velocity"].as_f64().unwrap();
        match r["outcome"].as_str().unwrap() {
            "stuck" => assert!(d <= a && vr == 0.0, "{r}"),
            "rebounded" => assert!(d >= b && vr > 0.0, "{r}"),
            o => panic!("outcome {o} in a bracketing run: {r}"),
        }
        assert!(r["adhesion_energy"].as_f64().unwrap() >= 0.0, "{r}");
        assert!(r["wall_time"].as_f64().unwrap() > 0.0, "{r}");
    }
    let out = critical("45e-6", "60e-6", &["--expand", "0"]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("--lo") && e.contains("rebounds"), "{e}");
    // A tolerance below what floats can bisect is refused (it used to loop forever).
    let out = critical("5e-6", "45e-6", &["--tol", "1e-16"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tol"));
    // A fragmenting particle is neither stuck nor rebounded: an error naming the diameter,
    // not a "rebounded" end of the bracket (copper at 1500 m/s with damage comes apart by
    // spall at resolution 6; at 1000 m/s it loses 32 nodes and rebounds).
    let out = critical(
        "5e-6",
        "45e-6",
        &[
            "--set",
            "effects.damage=true",
            "--set",
            "particle.velocity=1500",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("fragments"), "{e}");
}

/// A `critical` bracket that misses is not an error while it can slide: at resolution 6 the
/// default scene's critical diameter lies between 12 µm (sticks) and 14 µm (rebounds at 6.2
/// m/s), so 25–40 µm slides down twice by its ratio 1.6 (25 and 15.625 µm rebound, 9.766
/// µm sticks) and 2.5–4 µm slides up three times (4, 6.4 and 10.24 µm stick, 16.384 µm
/// rebounds); with one slide fewer the second is an error naming `--hi`. Every impact, the
/// missed ends too, is in the runs.
#[test]
fn critical_slides_a_bracket_that_misses() {
    let critical = |lo: &str, hi: &str, expand: &str| {
        let out = coldspray()
            .args(["critical", "--set", "numerics.resolution=6", "--tol", "0.7"])
            .args(["--lo", lo, "--hi", hi, "--expand", expand, "--json"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        (out.status.code(), out.stdout, err)
    };
    let bracket = |stdout: &[u8]| {
        let v: serde_json::Value = serde_json::from_slice(stdout).unwrap();
        let runs: Vec<(f64, String)> = v["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let d = r["diameter"].as_f64().unwrap();
                (
                    (d * 1e9).round() / 1e3,
                    r["outcome"].as_str().unwrap().to_string(),
                )
            })
            .collect();
        (
            v["stuck"].as_f64().unwrap(),
            v["rebounded"].as_f64().unwrap(),
            runs,
        )
    };
    let (code, out, err) = critical("25e-6", "40e-6", "3");
    assert_eq!(code, Some(0), "{err}");
    let (a, b, runs) = bracket(&out);
    let names = |r: &[(f64, String)]| {
        r.iter()
            .map(|(d, o)| format!("{d} {o}"))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        names(&runs),
        ["25 rebounded", "15.625 rebounded", "9.766 stuck"],
        "{err}"
    );
    assert!(
        (a - 9.765625e-6).abs() < 1e-15 && (b - 15.625e-6).abs() < 1e-15,
        "{a:e} {b:e}"
    );
    let (code, out, err) = critical("2.5e-6", "4e-6", "3");
    assert_eq!(code, Some(0), "{err}");
    let (a, b, runs) = bracket(&out);
    assert_eq!(
        names(&runs),
        [
            "2.5 stuck",
            "4 stuck",
            "6.4 stuck",
            "10.24 stuck",
            "16.384 rebounded"
        ],
        "{err}"
    );
    assert!(
        (a - 10.24e-6).abs() < 1e-15 && (b - 16.384e-6).abs() < 1e-15,
        "{a:e} {b:e}"
    );
    let (code, _, err) = critical("2.5e-6", "4e-6", "2");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--hi") && err.contains("sticks") && err.contains("2 slides"),
        "{err}"
    );
}

/// `critical --resolutions` runs one bisection per resolution, the later ones from a bracket
/// of ratio 1.25 around the rung before's estimate, and writes the table as markdown, CSV and
/// PNG (the files after every rung, so an interrupted ladder keeps the rungs done); `--output`
/// without a ladder, or a resolution out of range, is refused naming the flag.
#[test]
fn critical_ladder_writes_table_csv_and_png() {
    let dir = std::env::temp_dir().join(format!("cs_ladder_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, png) = (dir.join("ladder.csv"), dir.join("ladder.png"));
    let run = |extra: &[&str]| {
        coldspray()
            .args(["critical", "--lo", "5e-6", "--hi", "45e-6", "--tol", "0.3"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&[
        "--resolutions",
        "6,8",
        "--output",
        csv.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_success(&out);
    assert!(
        err.contains("res 6: d = 5.0000 µm: stuck") && err.contains("res 8: d = "),
        "{err}"
    );
    // the files are written after each rung: the first time before the second rung starts
    let (first_write, second_rung) = (
        err.find("ladder → ").unwrap(),
        err.find("res 8: d = ").unwrap(),
    );
    assert!(
        err.contains("res 6: d_c = ") && first_write < second_rung,
        "{err}"
    );
    let md = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| 6 |") || l.starts_with("| 8 |"))
        .collect();
    assert_eq!(rows.len(), 2, "{md}");
    assert!(
        rows[0].contains(" % |") && rows[1].contains("| — |"),
        "{md}"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert!(lines[0].starts_with("resolution,cfl,particles,stuck_m,rebounded_m,estimate_m"));
    let cols = |l: &str| {
        l.split(',')
            .map(|c| c.parse::<f64>().unwrap())
            .collect::<Vec<_>>()
    };
    let (r6, r8) = (cols(lines[1]), cols(lines[2]));
    assert_eq!((r6[0], r8[0]), (6.0, 8.0));
    for r in [&r6, &r8] {
        // stuck < estimate < rebounded, within the tolerance, and a positive wall time
        assert!(
            r[3] < r[5] && r[5] < r[4] && r[4] / r[3] <= 1.3 && r[8] > 0.0,
            "{r:?}"
        );
    }
    assert_eq!(r8[6], 0.0);
    assert!((r6[6] - (r6[5] - r8[5]) / r8[5]).abs() < 1e-12);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    // the second rung started from 1.25 around the first's estimate (its first two impacts)
    let out = run(&["--resolutions", "6,8", "--json"]);
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let est6 = v[0]["critical"]["estimate"].as_f64().unwrap();
    let d8 = v[1]["critical"]["runs"][0]["diameter"].as_f64().unwrap();
    assert!(
        (d8 - est6 / 1.25f64.sqrt()).abs() < 1e-12 * est6,
        "{d8:e} {est6:e}"
    );
    assert!(v[1]["critical"]["runs"][0]["particles"].as_u64().unwrap() > 0);
    let out = run(&["--output", csv.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resolutions"));
    let out = run(&["--resolutions", "6,3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resolutions"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A damaged copper particle at 1000 m/s (resolution 8): `impact` says the outcome is
/// "fragmented" and names how many particles eroded and why (spall dominates there: see
/// README, hard cases); the JSON outcome is "fragmented" too.
#[test]
fn impact_reports_fragmentation_and_erosion_causes() {
    let args = [
        "impact",
        "--set",
        "effects.damage=true",
        "--set",
        "particle.velocity=1000",
        "--set",
        "numerics.resolution=8",
    ];
    let out = coldspray().args(args).output().unwrap();
    assert_success(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("outcome               fragmented"), "{text}");
    let eroded = text
        .lines()
        .find(|l| l.starts_with("eroded"))
        .unwrap_or_else(|| panic!("no erosion line in\n{text}"));
    assert!(eroded.contains("spall"), "{eroded}");
    let out = coldspray().args(args).arg("--json").output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["outcome"], "fragmented");
    assert!(v["eroded_particles"].as_u64().unwrap() > 0);
}

/// The passes' AVX2 + FMA build (chosen at run time on CPUs that have both) and the baseline
/// x86-64 build (`COLDSPRAY_KERNELS=generic`) do the same arithmetic in the same order: every
/// output of an impact agrees to the last bit, for the kernel variants of the default scene
/// (plasticity, strain rate, heating, adhesion), of a damaging one (Johnson-Cook damage at
/// 900 m/s, with erosion), with selective mass scaling (the step pass's rescale branch) and with
/// the viscous hourglass form on plastic pairs. The bench reports which build ran: the baseline
/// when asked for, the wide one whenever this CPU has the features (so on such a CPU the two
/// runs compared really take different code).
#[test]
fn wide_and_generic_kernels_agree_to_the_bit() {
    // the JSON a successful run prints with COLDSPRAY_KERNELS=`kernels`
    let json = |kernels: &str, args: &[&str]| -> serde_json::Value {
        let out = coldspray()
            .args(args)
            .env("COLDSPRAY_KERNELS", kernels)
            .output()
            .unwrap();
        assert_success(&out);
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let kernels = |env: &str| {
        let args = [
            "bench",
            "--steps",
            "1",
            "--repeat",
            "1",
            "--json",
            "--set",
            "numerics.resolution=4",
        ];
        json(env, &args)["kernels"].as_str().unwrap().to_string()
    };
    assert_eq!(kernels("generic"), "baseline");
    #[cfg(target_arch = "x86_64")]
    let has_wide = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let has_wide = false;
    assert_eq!(
        kernels("auto"),
        if has_wide {
            "x86-64 AVX2+FMA"
        } else {
            "baseline"
        }
    );
    let run = |kernels: &str, extra: &[&str]| {
        let mut args = vec!["impact", "--set", "numerics.resolution=6", "--json"];
        for e in extra {
            args.extend(["--set", e]);
        }
        let mut v = json(kernels, &args);
        v.as_object_mut().unwrap().remove("wall_time");
        v
    };
    for extra in [
        &[][..],
        &["effects.damage=true", "particle.velocity=900"][..],
        &["numerics.mass_scaling=0.7"][..],
        &["numerics.hourglass_plastic=viscous"][..],
    ] {
        let wide = run("auto", extra);
        let generic = run("generic", extra);
        assert_eq!(
            wide.to_string(),
            generic.to_string(),
            "scene overrides {extra:?}"
        );
        // each variant really takes the branch it is here for
        if extra.contains(&"effects.damage=true") {
            assert!(wide["eroded_particles"].as_u64().unwrap() > 0);
        }
        if extra.contains(&"numerics.mass_scaling=0.7") {
            assert!(wide["added_mass"].as_f64().unwrap() > 0.0);
        }
    }
}

/// What a sweep, a deposition run, a ladder or `bench-fmu` can refuse is refused before the
/// first impact, with exit code 2 and the flag or key named, and an earlier output is left
/// untouched: counts beyond the caps (a `usize::MAX` count once panicked in the allocator),
/// values outside the scene's ranges (they once ran and overwrote the CSV with an all-error
/// grid), a key swept twice, output paths in a missing directory (found once only after the
/// impacts ran), a size distribution that leaves the diameter range (it once hung the plot),
/// a malformed first CSV row (once dropped silently as a header), a missing FMU, one file
/// for two outputs, a missing scene file, a flag value that would hang the run.
#[test]
fn refusals_come_before_any_work_and_keep_earlier_outputs() {
    let dir = std::env::temp_dir().join(format!("coldspray_refusals_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let keep = dir.join("keep.csv");
    std::fs::write(&keep, "an earlier sweep\n").unwrap();
    let keep_s = keep.to_str().unwrap();
    let missing = dir.join("no_such_dir").join("x.csv");
    let missing_s = missing.to_str().unwrap();
    let psd = dir.join("psd.csv");
    std::fs::write(&psd, "10e-6;0.3\n20e-6,0.4\n").unwrap();
    let psd_s = psd.to_str().unwrap();
    let tiny = [
        "--set",
        "numerics.resolution=6",
        "--set",
        "numerics.end_time=5e-9",
    ];
    // a log-normal powder of d50 20 µm at 500 m/s, with σ_g and further flags
    fn dep<'a>(sigma_g: &'a str, more: &[&'a str]) -> Vec<&'a str> {
        let mut a = vec![
            "deposition",
            "--d50",
            "20e-6",
            "--sigma-g",
            sigma_g,
            "--v-ref",
            "500",
        ];
        a.extend_from_slice(more);
        a
    }
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["sweep", "--velocity", "300:900:18446744073709551615"],
            "[1, 100000]",
        ),
        (
            vec![
                "sweep",
                "--velocity",
                "300:900:2000",
                "--diameter",
                "1e-5:2e-5:1000",
            ],
            "at most 1000000",
        ),
        (
            vec![
                "sweep",
                "--velocity",
                "4000,500",
                "--diameter",
                "1e-5",
                "--output",
                keep_s,
            ],
            "particle.velocity",
        ),
        (
            vec![
                "sweep",
                "--velocity",
                "500",
                "--param",
                "particle.velocity=600,700",
            ],
            "swept twice",
        ),
        (
            vec!["sweep", "--velocity", "500", "--output", missing_s],
            "does not exist",
        ),
        (
            dep("1.6", &["--bins", "1000000000"]),
            "`--bins`: must be in [1, 10000]",
        ),
        (dep("1e300", &["--bins", "2"]), "particle.diameter"),
        (dep("1.6", &["--alpha", "1e300"]), "particle.velocity"),
        (dep("1.6", &["--output", missing_s]), "--output"),
        (
            vec!["deposition", "--psd", psd_s, "--v-ref", "500"],
            "line 1",
        ),
        (
            vec!["critical", "--resolutions", "6,7", "--png", missing_s],
            "--png",
        ),
        (vec!["critical", "--lo", "5e-6", "--hi", "0.5"], "--hi"),
        (vec!["bench-fmu", "/no/such.fmu"], "no such FMU"),
        (vec!["bench-fmu", "/no/such.fmu", "--step", "0"], "--step"),
        (
            vec!["impact", "--vtk-frames", "0", "--vtk", missing_s],
            "--vtk-frames",
        ),
        // chunks far below one step once summed no longer moved the clock: the run hung
        (
            vec!["impact", "--vtk-frames", "100000000000000000"],
            "--vtk-frames",
        ),
        // the flag typed, not the scene key it sets
        (vec!["sweep", "--velocity", "abc"], "--velocity"),
        // one file for two outputs: the plot replaced the CSV
        (
            vec![
                "sweep",
                "--velocity",
                "500,600",
                "--diameter",
                "1e-5,2e-5",
                "--output",
                keep_s,
                "--png",
                keep_s,
            ],
            "its own file",
        ),
        (
            dep("1.6", &["--output", keep_s, "--png", keep_s]),
            "its own file",
        ),
        // a missing scene file is a bad argument in every command (bench and study said 1)
        (vec!["bench", "/no/such/scene.toml"], "/no/such/scene.toml"),
        (vec!["study", "/no/such/scene.toml"], "/no/such/scene.toml"),
    ];
    for (mut args, why) in cases {
        let sub = args.remove(0);
        // a ladder or a study sets the resolution itself (and refuses a --set of it)
        let tiny = if sub == "study" || args.contains(&"--resolutions") {
            &tiny[2..]
        } else {
            &tiny[..]
        };
        let out = coldspray()
            .arg(sub)
            .args(tiny)
            .args(&args)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{sub} {args:?}: {e}");
        assert!(e.contains(why), "{sub} {args:?}: {e}");
        assert!(!e.contains("panicked"), "{sub} {args:?}: {e}");
        // refused up front: nothing reported (a command that ran its impacts first would
        // print them or their summary)
        assert!(
            out.stdout.is_empty(),
            "{sub} {args:?}: {}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    // cosim's argument errors too, with their reason (the FMU's name wrapped it away); a
    // negative exponent reaches the range check too (clap took `-1e-9` for flags)
    for step in ["-1", "-1e-9"] {
        let out = coldspray()
            .args(["cosim", "/no/such.fmu", "--step", step])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{step}: {e}");
        assert!(
            e.contains("`--step`") && e.contains("> 0 s, got -"),
            "{step}: {e}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(&keep).unwrap(),
        "an earlier sweep\n"
    );
    assert!(!missing.parent().unwrap().exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// An integer scene key can be swept (`--param numerics.resolution=6,8`): each point sets an
/// integral value as an integer (it was set as `6e0`, which the key refused at every point
/// while the sweep exited 0).
#[test]
fn sweep_over_an_integer_key_runs_every_point() {
    let dir = std::env::temp_dir().join(format!("coldspray_intsweep_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("r.csv");
    let out = coldspray()
        .args([
            "sweep",
            "examples/rigid_wall.toml",
            "--set",
            "numerics.end_time=5e-9",
        ])
        .args(["--param", "numerics.resolution=6,8", "--output"])
        .arg(&csv)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_success(&out);
    assert!(!e.contains("failed"), "{e}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{text}");
    for r in rows {
        assert!(r.ends_with(','), "the error column is empty: {r}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A body thinner than three lattice spacings is refused by name (a one-layer substrate once
/// eroded at once and let the particle through, reported as "undecided"), and a state that
/// blows up (a scene beyond what the discretisation can carry) is a numerical failure, exit 1,
/// not a bad argument naming an internal contact row.
#[test]
fn thin_bodies_are_refused_and_a_blow_up_is_numerical() {
    for (set, field) in [
        ("substrate.depth=4e-6", "substrate.depth"),
        ("substrate.width=5e-6", "substrate.width"),
        ("numerics.hourglass=1e100", "numerics.hourglass"),
    ] {
        let out = coldspray()
            .args(["impact", "--set", "numerics.resolution=6", "--set", set])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {e}");
        assert!(e.contains(field) && e.contains("allowed"), "{set}: {e}");
    }
    // copper at 1000 m/s onto a rigid wall with sphere pinballs: the README's known limit
    // (hard_cases `unsound_run_stops_with_a_named_failure`)
    let out = coldspray()
        .args(["impact", "--set", "numerics.resolution=8"])
        .args([
            "--set",
            "substrate.kind=rigid",
            "--set",
            "effects.adhesion=false",
        ])
        .args(["--set", "particle.velocity=1000"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    // measured: "numerical failure at t = 8.9e-8 s, particle 108: energy balance lost (error
    // 1.55e-1 of the initial energy)"
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert!(e.contains("numerical failure at t ="), "{e}");
}

/// A bracket that slides out of the diameter range names the flag it slid from (it named
/// `particle.diameter`, as if the user had given a bad diameter): without adhesion a 0.2 µm
/// particle rebounds, so does 0.1 µm, and the next slide down would leave [0.1 µm, 0.1 m].
#[test]
fn critical_bracket_sliding_out_of_range_names_the_flag() {
    let out = coldspray()
        .args(["critical", "--set", "numerics.resolution=6"])
        .args([
            "--set",
            "effects.adhesion=false",
            "--set",
            "numerics.end_time=5e-9",
        ])
        .args(["--lo", "2e-7", "--hi", "4e-7", "--expand", "3"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains("`--lo`") && e.contains("leaves the diameter range"),
        "{e}"
    );
}

/// A run that fails part way (here "energy balance lost": copper onto a rigid wall at 1000 m/s
/// with sphere pinballs at resolution 8, the README's known limit; 3000 m/s with reference
/// updates at 0.99 served until the Hugoniot cold curve made that run sound, 1.2 % energy
/// error) into a directory holding an earlier, longer
/// run's snapshots: it exits non-zero with the failure, and the directory holds this run's
/// snapshots, the last of the state at the failure, their series, and none of the earlier
/// run's (they used to stay, mixed with the new ones, with no series at all).
#[test]
fn vtk_of_a_failing_run_keeps_its_series_and_drops_the_earlier_run() {
    let dir = std::env::temp_dir().join(format!("coldspray-vtk-fail-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = |extra: &[&str]| {
        coldspray()
            .args(["impact", "--set", "numerics.resolution=6"])
            .args(extra)
            .arg("--vtk")
            .arg(&dir)
            .output()
            .unwrap()
    };
    // the earlier run: more snapshots than the failing one writes before it fails
    let out = run(&["--vtk-frames", "40"]);
    assert_success(&out);
    let frames = |dir: &std::path::Path| {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".vtk"))
            .collect();
        v.sort();
        v
    };
    let before = frames(&dir);
    let out = run(&[
        "--vtk-frames",
        "10",
        "--set",
        "numerics.resolution=8",
        "--set",
        "substrate.kind=rigid",
        "--set",
        "effects.adhesion=false",
        "--set",
        "particle.velocity=1000",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("numerical failure"), "{err}");
    let series: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("particles.vtk.series")).unwrap()).unwrap();
    let listed: Vec<String> = series["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap().to_string())
        .collect();
    let after = frames(&dir);
    assert_eq!(after, listed, "{series}");
    assert!(
        listed.len() >= 2 && listed.len() < before.len(),
        "{listed:?} after {before:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vtk_snapshots_come_with_a_series_and_replace_a_longer_run() {
    // A directory holding a longer run's snapshots and a file of the user's: the run writes its
    // own frames and the series file, removes the old run's extra frames, keeps the rest.
    let dir = std::env::temp_dir().join(format!("coldspray-vtk-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for name in [
        "particles_0007.vtk",
        "particles_12345.vtk",
        "particles_7.vtk",
        "particles_00009.vtk",
        "notes.txt",
    ] {
        std::fs::write(dir.join(name), "old").unwrap();
    }
    let out = tiny_impact()
        .args([
            "--set",
            "numerics.end_time=2e-9",
            "--vtk-frames",
            "3",
            "--vtk",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_success(&out);
    let series: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("particles.vtk.series")).unwrap()).unwrap();
    assert_eq!(series["file-series-version"], "1.0");
    let files = series["files"].as_array().unwrap();
    // the initial state and one snapshot per third of the 2 ns
    assert_eq!(files.len(), 4, "{series}");
    let mut last = -1.0;
    for (k, f) in files.iter().enumerate() {
        let name = f["name"].as_str().unwrap();
        assert_eq!(name, format!("particles_{k:04}.vtk"));
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let frame = parse_vtk(&text);
        if k == 0 {
            // the initial state: every particle at the scene's 500 m/s towards the wall and
            // 293 K, nothing strained, one body, all above the wall (z > 0)
            let n = frame.points.len();
            assert!(n > 50, "{n} particles");
            assert!(frame.velocity.iter().all(|v| v == &[0.0, 0.0, -500.0]));
            assert!(frame.points.iter().all(|x| x[2] > 0.0));
            let field = |name: &str| &frame.scalars.iter().find(|(f, _)| f == name).unwrap().1;
            assert!(field("temperature").iter().all(|&t| t == 293.0));
            assert!(field("plastic_strain").iter().all(|&e| e == 0.0));
            assert!(field("body").iter().all(|&b| b == 0.0));
        }
        let t = f["time"].as_f64().unwrap();
        assert!(t > last, "times increase: {series}");
        last = t;
    }
    // the snapshot's own time, the solver's: within a step of the 2 ns asked for
    assert!(last > 1.5e-9 && last <= 2e-9, "{last}");
    assert!(!dir.join("particles_0007.vtk").exists());
    assert!(!dir.join("particles_12345.vtk").exists());
    assert!(dir.join("particles_7.vtk").exists(), "not the pattern");
    assert!(
        dir.join("particles_00009.vtk").exists(),
        "not a name it writes"
    );
    assert!(dir.join("notes.txt").exists());
    assert!(err.contains("removed 2 snapshot(s)"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `critical` sets the diameter itself: a `--set` of it (in any spelling) is refused with
/// exit code 2, naming the key and the flags, before any impact.
#[test]
fn critical_refuses_overrides_of_what_it_sets() {
    for set in ["particle.diameter=1e-5", "particle . diameter=1e-5"] {
        let out = coldspray()
            .args(["critical", "--set", set])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {e}");
        assert!(
            e.contains("--set particle.diameter") && e.contains("--lo/--hi"),
            "{set}: {e}"
        );
        assert!(out.stdout.is_empty() && !e.contains("rebounded"), "{e}");
    }
}

/// A sweep in which every point fails is an error (exit code 1) naming how many failed and
/// the first reason, the rows written to STEM.partial.csv and an earlier CSV left as it was;
/// one with some points failed stays a success with a warning, its CSV complete and the
/// partial file gone. Copper at 1000 m/s onto a rigid wall at resolution 8 loses the energy balance
/// (the README's known limit, `thin_bodies_are_refused_and_a_blow_up_is_numerical`); 500 m/s
/// does not.
#[test]
fn sweep_with_every_point_failed_is_an_error() {
    let dir = std::env::temp_dir().join(format!("coldspray-sweep-fail-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("s.csv");
    let sweep = |velocities: &str| {
        coldspray()
            .args(["sweep", "--set", "numerics.resolution=8"])
            .args(["--set", "substrate.kind=rigid"])
            .args(["--set", "effects.adhesion=false"])
            .args(["--velocity", velocities, "--output"])
            .arg(&csv)
            .output()
            .unwrap()
    };
    std::fs::write(&csv, "earlier\n").unwrap();
    let partial = dir.join("s.partial.csv");
    let out = sweep("1000,1001");
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert!(
        e.contains("all 2 points failed") && e.contains("energy balance lost"),
        "{e}"
    );
    let text = std::fs::read_to_string(&partial).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), "earlier\n");
    let out = sweep("500,1000");
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{e}");
    assert!(e.contains("warning: 1 points failed"), "{e}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(
        !partial.exists(),
        "the partial CSV is removed once the CSV is complete"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `sweep --velocity 300,600 --param "particle. velocity=400,500"` sweeps one key twice (the
/// scene reads the key with its segments trimmed): refused with exit code 2 before any impact,
/// instead of running a grid whose CSV labels one axis with the other's values.
#[test]
fn sweep_refuses_a_key_twice_in_another_spelling() {
    let dir = std::env::temp_dir().join(format!("coldspray-sweep-twice-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("s.csv");
    let out = coldspray()
        .args(["sweep", "--set", "numerics.resolution=6"])
        .args([
            "--velocity",
            "300,600",
            "--param",
            "particle. velocity=400,500",
        ])
        .arg("--output")
        .arg(&csv)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains("particle.velocity") && e.contains("swept twice"),
        "{e}"
    );
    assert!(!csv.exists(), "no impact ran");
    std::fs::remove_dir_all(&dir).ok();
}

/// A `--set` of a key the sweep sweeps would be replaced by the axis without a word: it is
/// refused before any impact (exit 2, naming the key and the axis).
#[test]
fn sweep_refuses_a_set_of_a_swept_key() {
    let out = coldspray()
        .args([
            "sweep",
            "--set",
            "numerics.resolution=6",
            "--velocity",
            "300,600",
        ])
        .args([
            "--set",
            "particle.velocity=400",
            "--output",
            "/nonexistent-dir/s.csv",
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--set particle.velocity") && e.contains("sweep's axis"),
        "{e}"
    );
}

/// compare-contact runs both contact methods: a `--set contact.method` would be replaced
/// without a word (a review found it accepted), so it is refused (exit 2), as the other
/// commands refuse a `--set` of a key they set.
#[test]
fn compare_contact_refuses_a_set_of_the_contact_method() {
    let (_, e) = refused(
        coldspray().args(["compare-contact", "--set", "contact.method=penalty"]),
        "compare-contact",
    );
    assert!(
        e.contains("--set contact.method") && e.contains("would be replaced"),
        "{e}"
    );
}

/// Numeric flags take values with a negative exponent or sign (clap's negative-number test
/// took `-1e-6` for short flags, "unexpected argument '-1'"), so they reach the range checks
/// that name the flag: `critical --lo -1e-6`, and `deposition --sigma-g -1E-1` beside
/// `--alpha -1e-1` (a valid exponent: small particles slower).
#[test]
fn numeric_flags_take_negative_exponents() {
    let out = coldspray()
        .args(["critical", "--lo", "-1e-6"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("--lo") && e.contains("0 < lo < hi"), "{e}");
    let out = coldspray()
        .args([
            "deposition",
            "--d50",
            "20e-6",
            "--sigma-g",
            "-1E-1",
            "--v-ref",
            "500",
        ])
        .args(["--alpha", "-1e-1"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("sigma-g") && e.contains("≥ 1, got -0.1"), "{e}");
}

/// `sweep` of one key with `--png` warns before running that a map needs two swept keys
/// (it wrote no PNG without a word); without `--png` it stays quiet, and writes no PNG.
#[test]
fn sweep_of_one_key_warns_that_png_needs_two() {
    let dir = std::env::temp_dir().join(format!("coldspray-sweep-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, png) = (dir.join("s.csv"), dir.join("x.png"));
    let sweep = |with_png: bool| {
        let mut c = coldspray();
        c.current_dir(&dir)
            .args(["sweep", "--set", "numerics.resolution=6"])
            .args(["--set", "substrate.kind=rigid", "--velocity", "300"])
            .arg("--output")
            .arg(&csv);
        if with_png {
            c.arg("--png").arg(&png);
        }
        c.output().unwrap()
    };
    let out = sweep(true);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_success(&out);
    assert!(
        e.contains("warning: --png") && e.contains("two swept keys") && e.contains("x.png"),
        "{e}"
    );
    assert!(!png.exists());
    let out = sweep(false);
    let e = String::from_utf8_lossy(&out.stderr);
    assert_success(&out);
    assert!(!e.contains("--png"), "{e}");
    assert!(!dir.join("sweep.png").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// A scene path that is not a scene file of sensible size (`/dev/zero`, endless) is refused
/// after 64 MiB with exit 2 and a message naming it, instead of filling the memory; so is a
/// `cosim --input` table and a `deposition --psd` file.
#[test]
fn an_endless_file_is_refused_not_read_into_memory() {
    let runs: [&[&str]; 3] = [
        &["impact", "/dev/zero"],
        &[
            "study",
            "/dev/zero",
            "--quick",
            "--output-dir",
            "/tmp/coldspray-never",
        ],
        &[
            "deposition",
            "--psd",
            "/dev/zero",
            "--v-ref",
            "600",
            "--d-ref",
            "1e-5",
            "--alpha",
            "0",
            "--output",
            "/tmp/coldspray-never.csv",
        ],
    ];
    for args in runs {
        let (_, e) = refused(coldspray().args(args), &format!("{args:?}"));
        assert!(
            e.contains("/dev/zero") && e.contains("larger than 64 MiB"),
            "{args:?}: {e}"
        );
    }
}

/// An existing file where a command wants a directory, and a file that is no FMU for
/// `bench-fmu`, are argument errors (exit 2) before any run; `bench-fmu` used to run its
/// whole direct impact first and then exit 1.
#[test]
fn a_file_where_a_directory_or_an_fmu_belongs_is_an_argument_error() {
    let dir = std::env::temp_dir().join(format!("coldspray-cli-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("a-file");
    std::fs::write(&file, "not a directory, not an FMU").unwrap();
    let f = file.to_str().unwrap();
    for (args, says) in [
        (vec!["study", "--quick", "--output-dir", f], "--output-dir"),
        (
            vec!["impact", "--vtk", f, "--set", "numerics.resolution=6"],
            "--vtk",
        ),
        (vec!["bench-fmu", f], "not an FMU"),
        // `cosim` as `bench-fmu`: a file that is no FMU, or none at all, is the user's argument
        (vec!["cosim", f], "not an FMU"),
        (vec!["cosim", "no-such-file.fmu"], "no such file"),
    ] {
        let (o, e) = refused(coldspray().args(&args), &format!("{args:?}"));
        // each message is the pre-run check's (`bench-fmu`'s "not an FMU" comes from the
        // check before its direct run; the late failure said "is not a zip archive" only)
        assert!(e.contains(says), "{args:?}: {e}");
        // nothing ran: no result printed
        assert!(o.is_empty(), "{args:?}: {o}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--vtk-frames` without `--vtk` would write nothing: an argument error (exit 2) naming the
/// missing flag, not a flag silently ignored.
#[test]
fn vtk_frames_without_vtk_is_an_argument_error() {
    let (_, e) = refused(
        coldspray().args(["impact", "--vtk-frames", "3"]),
        "--vtk-frames without --vtk",
    );
    assert!(e.contains("--vtk <DIR>"), "{e}");
}

/// A sweep writes each point to STEM.partial.csv as the point finishes: while a long point
/// still runs, that file already holds the short one, and killing the sweep then keeps it,
/// while the CSV of an earlier sweep under the final name stays as it was.
#[test]
fn sweep_writes_each_point_as_it_finishes() {
    let dir = std::env::temp_dir().join(format!("coldspray_partial_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("p.csv");
    let earlier = "an earlier sweep's complete CSV\n";
    std::fs::write(&csv, earlier).unwrap();
    let partial = dir.join("p.partial.csv");
    // 1 ns (13 steps) and 150 ns (over a thousand steps, seconds) on two threads
    let mut child = coldspray()
        .args([
            "sweep",
            "examples/rigid_wall.toml",
            "--set",
            "numerics.resolution=10",
            "--param",
            "numerics.end_time=1e-9,1.5e-7",
            "--output",
        ])
        .arg(&csv)
        .env("RAYON_NUM_THREADS", "2")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let rows = |text: &str| text.lines().skip(1).count();
    let mut seen_running = None;
    while t0.elapsed() < std::time::Duration::from_secs(120) {
        let text = std::fs::read_to_string(&partial).unwrap_or_default();
        if rows(&text) >= 1 {
            seen_running = Some((child.try_wait().unwrap().is_none(), text));
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let _ = child.kill();
    let status = child.wait().unwrap();
    let (running, text) = seen_running.expect("no row in the CSV within 120 s");
    assert!(
        running,
        "the sweep had ended ({status}) before its first row was seen"
    );
    assert_eq!(rows(&text), 1, "{text}");
    let row = text.lines().nth(1).unwrap();
    assert!(row.starts_with("1e-9,undecided,"), "the short point: {row}");
    assert!(text.starts_with("numerics.end_time_s,outcome,"), "{text}");
    // the killed sweep left the finished point in place, and the earlier CSV untouched
    let after = std::fs::read_to_string(&partial).unwrap();
    assert_eq!(rows(&after), 1, "{after}");
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), earlier);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A legacy-VTK POLYDATA frame as `coldspray impact --vtk` writes it.
struct VtkFrame {
    points: Vec<[f64; 3]>,
    velocity: Vec<[f64; 3]>,
    /// (name, one value per point), in file order
    scalars: Vec<(String, Vec<f64>)>,
}

/// Parses a frame strictly: the header, `POINTS n double` with n finite triples, `VERTICES n
/// 2n` with one "1 i" cell per point in order, `POINT_DATA n`, `VECTORS velocity double`, then
/// the scalar fields (`SCALARS name double 1`, `LOOKUP_TABLE default`, n values) named as
/// README lists them, and nothing after; panics naming what is wrong.
fn parse_vtk(text: &str) -> VtkFrame {
    let mut lines = text.lines();
    let mut next = || lines.next().expect("the frame ends early");
    assert_eq!(next(), "# vtk DataFile Version 3.0");
    next(); // title
    assert_eq!(next(), "ASCII");
    assert_eq!(next(), "DATASET POLYDATA");
    let header = next();
    let n: usize = header
        .strip_prefix("POINTS ")
        .and_then(|r| r.strip_suffix(" double"))
        .unwrap_or_else(|| panic!("{header}"))
        .parse()
        .unwrap();
    let triple = |line: &str| -> [f64; 3] {
        let v: Vec<f64> = line.split(' ').map(|w| w.parse().unwrap()).collect();
        assert!(v.len() == 3 && v.iter().all(|x| x.is_finite()), "{line}");
        [v[0], v[1], v[2]]
    };
    let points: Vec<[f64; 3]> = (0..n).map(|_| triple(next())).collect();
    assert_eq!(next(), format!("VERTICES {n} {}", 2 * n));
    for i in 0..n {
        assert_eq!(next(), format!("1 {i}"));
    }
    assert_eq!(next(), format!("POINT_DATA {n}"));
    assert_eq!(next(), "VECTORS velocity double");
    let velocity: Vec<[f64; 3]> = (0..n).map(|_| triple(next())).collect();
    let mut scalars = Vec::new();
    for name in [
        "plastic_strain",
        "temperature",
        "damage",
        "pressure",
        "body",
    ] {
        assert_eq!(next(), format!("SCALARS {name} double 1"));
        assert_eq!(next(), "LOOKUP_TABLE default");
        let values: Vec<f64> = (0..n)
            .map(|_| {
                let v: f64 = next().parse().unwrap();
                assert!(v.is_finite());
                v
            })
            .collect();
        scalars.push((name.to_string(), values));
    }
    assert!(lines.next().is_none(), "more after the last field");
    VtkFrame {
        points,
        velocity,
        scalars,
    }
}

/// A snapshot that cannot be written (here its name is taken by a directory) stops the run
/// with an error naming the file, after the frames before it got their series.
#[test]
fn vtk_write_failure_keeps_the_series_of_the_frames_before() {
    let dir = std::env::temp_dir().join(format!("coldspray-vtk-wfail-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("particles_0002.vtk")).unwrap();
    let out = tiny_impact()
        .args([
            "--set",
            "numerics.end_time=2e-9",
            "--vtk-frames",
            "4",
            "--vtk",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("particles_0002.vtk"), "{err}");
    let series: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("particles.vtk.series")).unwrap()).unwrap();
    let names: Vec<&str> = series["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["particles_0000.vtk", "particles_0001.vtk"],
        "{series}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stdout that cannot be written (`> /dev/full`: "No space left on device") is an I/O error
/// the CLI reports in one line with exit code 1, not a panic (println! panics on it; a review
/// found exit 101 and a panic message).
#[test]
fn unwritable_stdout_is_an_error_not_a_panic() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        panic!("/dev/full is missing (Linux provides it)");
    };
    for json in [false, true] {
        let mut cmd = coldspray();
        cmd.args([
            "impact",
            "--set",
            "substrate.kind=rigid",
            "--set",
            "effects.adhesion=false",
            "--set",
            "numerics.resolution=6",
            "--set",
            "numerics.end_time=1e-9",
        ]);
        if json {
            cmd.arg("--json");
        }
        let out = cmd.stdout(full.try_clone().unwrap()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "--json {json}: {err}");
        assert!(
            err.contains("error: cannot write to stdout") && !err.contains("panicked"),
            "--json {json}: {err}"
        );
    }
}

/// An output file that is one of the command's inputs is refused before anything runs (exit
/// 2, naming both), and the input is left as it was: a review found `sweep scene.toml --output
/// scene.toml` (and deposition's --psd, critical's ladder CSV) replacing the input, exit 0.
#[test]
fn an_output_that_is_an_input_is_refused() {
    let dir = std::env::temp_dir().join(format!("coldspray_in_out_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("scene.toml");
    let text = std::fs::read_to_string("examples/rigid_wall.toml").unwrap();
    std::fs::write(&scene, &text).unwrap();
    let psd = dir.join("psd.csv");
    let psd_text = "diameter_m,mass_fraction\n5e-6,1\n10e-6,1\n";
    std::fs::write(&psd, psd_text).unwrap();
    let s = scene.to_str().unwrap();
    let p = psd.to_str().unwrap();
    let cases: [(&str, Vec<&str>); 5] = [
        (
            "sweep",
            vec!["sweep", s, "--diameter", "5e-6", "--output", s],
        ),
        (
            "deposition --png",
            vec![
                "deposition",
                s,
                "--d50",
                "7e-6",
                "--sigma-g",
                "1.3",
                "--v-ref",
                "500",
                "--png",
                s,
            ],
        ),
        (
            "deposition --psd",
            vec!["deposition", "--psd", p, "--v-ref", "500", "--output", p],
        ),
        (
            "critical",
            vec!["critical", s, "--resolutions", "5,6", "--output", s],
        ),
        (
            "cosim",
            vec![
                "cosim",
                "target/fmu/ColdSprayImpact.fmu",
                "--input",
                p,
                "--output",
                p,
            ],
        ),
    ];
    for (what, args) in cases {
        let (_, err) = refused(coldspray().args(&args), what);
        assert!(err.contains("is also the"), "{what}: {err}");
        assert_eq!(std::fs::read_to_string(&scene).unwrap(), text, "{what}");
        assert_eq!(std::fs::read_to_string(&psd).unwrap(), psd_text, "{what}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without a terminal (stderr captured here) the progress bar is hidden, so a sweep says one
/// line per finished point instead (it said nothing until the end: a review's finding).
#[test]
fn sweep_progress_without_a_terminal_is_one_line_per_point() {
    let dir = std::env::temp_dir().join(format!("coldspray_progress_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("s.csv");
    let out = coldspray()
        .args(["sweep", "examples/rigid_wall.toml"])
        .args([
            "--set",
            "numerics.resolution=6",
            "--set",
            "numerics.end_time=3e-8",
        ])
        .args(["--velocity", "400,500", "--output", csv.to_str().unwrap()])
        .output()
        .unwrap();
    assert_success(&out);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("1/2 points done") && e.contains("2/2 points done"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

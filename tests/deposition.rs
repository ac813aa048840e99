//! `coldspray deposition`: bad powder or condition flags are clear errors naming the flag, and
//! `--json` reports classes whose mass fractions sum to 1 and a DE equal to the stuck mass.

use std::process::Command;

fn coldspray() -> Command {
    Command::new(env!("CARGO_BIN_EXE_coldspray"))
}

fn stderr_of(args: &[&str]) -> String {
    let out = coldspray().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Missing or non-physical inputs fail before any impact, naming the flag and the reason.
#[test]
fn bad_flags_name_the_flag() {
    let e = stderr_of(&[
        "deposition",
        "--d50=-1e-6",
        "--sigma-g",
        "1.5",
        "--v-ref",
        "600",
    ]);
    assert!(e.contains("d50") && e.contains("> 0"), "{e}");
    let e = stderr_of(&[
        "deposition",
        "--d50",
        "1e-5",
        "--sigma-g",
        "0.5",
        "--v-ref",
        "600",
    ]);
    assert!(e.contains("sigma-g"), "{e}");
    let e = stderr_of(&["deposition", "--d50", "1e-5", "--sigma-g", "1.5"]);
    assert!(e.contains("v-ref") && e.contains("--table"), "{e}");
    let e = stderr_of(&["deposition", "--v-ref", "600"]);
    assert!(e.contains("--d50") && e.contains("--psd"), "{e}");
    let e = stderr_of(&[
        "deposition",
        "--d50",
        "1e-5",
        "--sigma-g",
        "1.5",
        "--v-ref=-3",
    ]);
    assert!(e.contains("v-ref"), "{e}");
}

/// A monodisperse powder (σ_g = 1: one class holding all the mass) of 5 µm copper at 500 m/s
/// on the default scene (resolution 6): the JSON has one class with mass fraction 1 and the DE
/// is 1 if that class stuck, else 0 (DE = Σ mass fraction × stuck); the CSV and PNG exist.
#[test]
fn json_de_is_the_stuck_mass() {
    let dir = std::env::temp_dir().join(format!("coldspray-deposition-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, png) = (dir.join("d.csv"), dir.join("d.png"));
    let out = coldspray()
        .args([
            "deposition",
            "--d50",
            "5e-6",
            "--sigma-g",
            "1",
            "--v-ref",
            "500",
            "--set",
            "numerics.resolution=6",
            "--json",
            "--output",
            csv.to_str().unwrap(),
            "--png",
            png.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let classes = v["classes"].as_array().unwrap();
    assert_eq!(classes.len(), 1);
    assert_eq!(classes[0]["mass_fraction"], 1.0);
    assert_eq!(classes[0]["diameter"], 5e-6);
    assert_eq!(classes[0]["velocity"], 500.0);
    // a 5 µm copper particle at 500 m/s sticks (the size effect: tests/oracles.rs,
    // `small_sticks_large_rebounds`; also at resolution 6), so all the mass deposits
    assert_eq!(classes[0]["outcome"], "stuck", "{v}");
    assert_eq!(v["deposition_efficiency"].as_f64().unwrap(), 1.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 2, "{text}");
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    std::fs::remove_dir_all(&dir).ok();
}

/// A `--set` of a key that the command sets per class is refused (exit code 2) naming the key
/// and the flags that set it, instead of being replaced without a word: the diameter and the
/// velocity always (also spelt with spaces or as an inline table), the temperature when
/// `--temperature` or `--table` gives it.
#[test]
fn overrides_of_what_the_command_sets_are_refused() {
    let run = |extra: &[&str]| {
        let mut args = vec![
            "deposition",
            "--d50",
            "5e-6",
            "--sigma-g",
            "1",
            "--v-ref",
            "500",
        ];
        args.extend_from_slice(extra);
        let out = coldspray().args(&args).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    for (set, key, by) in [
        ("particle.velocity=300", "particle.velocity", "--v-ref"),
        (" particle . diameter =3e-6", "particle.diameter", "--d50"),
        ("particle={velocity=300}", "particle.velocity", "--table"),
    ] {
        let (code, e) = run(&["--set", set]);
        assert_eq!(code, Some(2), "{set}: {e}");
        assert!(
            e.contains(&format!("--set {key}")) && e.contains(by),
            "{set}: {e}"
        );
    }
    let (code, e) = run(&["--temperature", "300", "--set", "particle.temperature=400"]);
    assert_eq!(code, Some(2), "{e}");
    assert!(
        e.contains("--set particle.temperature") && e.contains("--temperature"),
        "{e}"
    );
}

/// A deposition in which every class fails is an error (exit code 1) naming how many failed
/// and the first reason, not a summary with DE 0, its rows in STEM.partial.csv: one 20 µm copper class at 1000 m/s onto a
/// rigid wall at resolution 8 loses the energy balance (the README's known limit).
#[test]
fn deposition_with_every_class_failed_is_an_error() {
    let dir =
        std::env::temp_dir().join(format!("coldspray-deposition-fail-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, png) = (dir.join("d.csv"), dir.join("d.png"));
    let out = coldspray()
        .args([
            "deposition",
            "--d50",
            "20e-6",
            "--sigma-g",
            "1",
            "--v-ref",
            "1000",
        ])
        .args(["--set", "numerics.resolution=8"])
        .args(["--set", "substrate.kind=rigid"])
        .args(["--set", "effects.adhesion=false"])
        .arg("--output")
        .arg(&csv)
        .arg("--png")
        .arg(&png)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{e}");
    assert!(
        e.contains("all 1 classes failed") && e.contains("energy balance lost"),
        "{e}"
    );
    // the rows go to the partial file; no CSV (and no plot) is made from a run that failed
    let partial = dir.join("d.partial.csv");
    assert_eq!(
        std::fs::read_to_string(&partial).unwrap().lines().count(),
        2
    );
    assert!(!csv.exists() && !png.exists());
    std::fs::remove_dir_all(&dir).ok();
}

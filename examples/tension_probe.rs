//! Tension probe: how much of each body ever sees a given hydrostatic tension during an impact.
//!
//! `cargo run --release --example tension_probe -- particle.velocity=1000 [key=value ...]`
//! (any scene key, as `--set` takes it; default scene at resolution 8). Prints, per body, the
//! number of SPH nodes whose tension −p exceeded 0.38, 0.76, 1.5, 3 and 6 GPa at some instant,
//! and the largest tension, to judge a spall strength (`materials.NAME.brittle_tensile_strength`)
//! against what the discretisation produces: once for each node's own pressure, once for the
//! pressure the damage criteria read (the own pressures averaged twice over the reference
//! kernel, `tlsph::kernel_average`), which the odd–even pattern next to the contact does not
//! reach.

use coldspray::solver::kernel_self_weight;
use coldspray::sph::tlsph::kernel_average;
use coldspray::{Impact, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    s.numerics.end_time = 1.5e-7;
    for kv in std::env::args().skip(1) {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("expected key=value, got {kv}"))?;
        s.set(k, v)?;
    }
    s.validate()?;
    let mut imp = Impact::new(&s)?;
    let n = imp.solver().particles.len();
    let mut max_tension = vec![0.0f64; n]; // Pa, each node's own pressure
    let mut max_averaged = vec![0.0f64; n]; // Pa, the damage criteria's
    let (mut once, mut twice) = (vec![0.0; n], vec![0.0; n]);
    while !imp.is_finished() {
        imp.step(1e-10)?;
        let sv = imp.solver();
        let p = &sv.particles;
        let w_self = kernel_self_weight(p.spacing);
        kernel_average(
            sv.neighbors(),
            &p.vol0,
            &p.eroded,
            w_self,
            &p.pressure,
            &mut once,
        );
        kernel_average(
            sv.neighbors(),
            &p.vol0,
            &p.eroded,
            w_self,
            &once,
            &mut twice,
        );
        for i in 0..n {
            max_tension[i] = max_tension[i].max(-p.pressure[i]);
            max_averaged[i] = max_averaged[i].max(-twice[i]);
        }
    }
    let np = imp.solver().n_projectile;
    let thresholds = [0.38e9, 0.76e9, 1.5e9, 3e9, 6e9];
    for (what, max) in [
        ("own pressure", &max_tension),
        ("averaged pressure (the damage criteria's)", &max_averaged),
    ] {
        println!("nodes whose tension exceeded ... GPa at some instant, {what}:");
        print_counts(max, np, &thresholds);
    }
    let o = imp.outputs();
    println!("outcome {} at {:.1} ns", o.outcome.as_str(), o.time * 1e9);
    Ok(())
}

/// One line per body: how many nodes' largest tension in `max` (Pa) exceeds each threshold.
fn print_counts(max: &[f64], np: usize, thresholds: &[f64]) {
    for (name, t) in [("particle", &max[..np]), ("substrate", &max[np..])] {
        let counts: Vec<String> = thresholds
            .iter()
            .map(|&x| {
                let c = t.iter().filter(|&&m| m > x).count();
                format!(
                    "{:.2}: {c} ({:.0} %)",
                    x / 1e9,
                    100.0 * c as f64 / t.len().max(1) as f64
                )
            })
            .collect();
        let top = t.iter().cloned().fold(0.0, f64::max);
        println!(
            "{name:>9} ({} nodes)  {}  max {:.1} GPa",
            t.len(),
            counts.join("  "),
            top / 1e9
        );
    }
}

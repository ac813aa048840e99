//! What the probe examples share: the command line.

use coldspray::Scene;

/// The default scene with the `key=value` overrides of the command line (any scene key, as
/// `--set` takes it), validated, and the probe interval `probe.every=S` (s; `every` when absent).
#[allow(dead_code)] // not every probe uses it
pub fn scene_and_interval(every: f64) -> Result<(Scene, f64), Box<dyn std::error::Error>> {
    let (s, [every]) = scene_and_probe_keys([("every", every)])?;
    Ok((s, every))
}

/// The default scene with the command line's `key=value` overrides, validated, and the values
/// of the probe's own keys `probe.NAME=VALUE` (the given defaults where absent, in their order).
#[allow(dead_code)] // not every probe uses it
pub fn scene_and_probe_keys<const N: usize>(
    defaults: [(&str, f64); N],
) -> Result<(Scene, [f64; N]), Box<dyn std::error::Error>> {
    scene_and_probe_keys_from(std::env::args().skip(1), defaults)
}

/// [`scene_and_probe_keys`] over the given `key=value` arguments.
pub fn scene_and_probe_keys_from<const N: usize>(
    args: impl Iterator<Item = String>,
    defaults: [(&str, f64); N],
) -> Result<(Scene, [f64; N]), Box<dyn std::error::Error>> {
    let mut s = Scene::default_scene();
    let mut values = defaults.map(|(_, v)| v);
    for kv in args {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("expected key=value, got {kv}"))?;
        if let Some(name) = k.strip_prefix("probe.") {
            let slot = defaults
                .iter()
                .position(|(d, _)| *d == name)
                .ok_or_else(|| format!("unknown probe key {k}"))?;
            values[slot] = v.parse()?;
            continue;
        }
        s.set(k, v)?;
    }
    s.validate()?;
    Ok((s, values))
}

/// Runs `imp` to its outcome, calling `row` at the start and after every `every` seconds of
/// simulated time, then prints the outcome line (outcome, decision time ns, steps, rebound
/// m/s).
#[allow(dead_code)] // not every probe uses it
pub fn run_probe(
    imp: &mut coldspray::Impact,
    every: f64,
    row: impl FnMut(&coldspray::Impact),
) -> Result<(), Box<dyn std::error::Error>> {
    run_probe_quiet(imp, every, row)?;
    let o = imp.outputs();
    println!(
        "outcome {} at {:.1} ns, {} steps, rebound {:.3} m/s",
        o.outcome.as_str(),
        o.time * 1e9,
        o.steps,
        o.rebound_velocity
    );
    Ok(())
}

/// [`run_probe`] without the outcome line.
#[allow(dead_code)] // not every probe uses it
pub fn run_probe_quiet(
    imp: &mut coldspray::Impact,
    every: f64,
    mut row: impl FnMut(&coldspray::Impact),
) -> Result<(), Box<dyn std::error::Error>> {
    loop {
        row(imp);
        if imp.is_finished() {
            return Ok(());
        }
        imp.step(every)?;
    }
}

/// The (x, y) centroid of `points` (m): the axis of a normal impact, from the projectile's
/// nodes (current or reference positions).
#[allow(dead_code)] // not every probe uses it
pub fn axis(points: &[coldspray::sph::V3]) -> (f64, f64) {
    let (x, y) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.x, b + p.y));
    (x / points.len() as f64, y / points.len() as f64)
}

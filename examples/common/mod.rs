//! What the probe examples share: the command line.

use coldspray::Scene;

/// The default scene with the `key=value` overrides of the command line (any scene key, as
/// `--set` takes it), validated, and the probe interval `probe.every=S` (s; `every` when absent).
pub fn scene_and_interval(mut every: f64) -> Result<(Scene, f64), Box<dyn std::error::Error>> {
    let mut s = Scene::default_scene();
    for kv in std::env::args().skip(1) {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("expected key=value, got {kv}"))?;
        if k == "probe.every" {
            every = v.parse()?;
            continue;
        }
        s.set(k, v)?;
    }
    s.validate()?;
    Ok((s, every))
}

//! Subcycling probe: what a multi-rate (subcycled) explicit integration could save over an
//! impact, measured on the real run, before anyone builds one.
//!
//! `cargo run --release --example subcycle_probe -- [key=value ...]` (any scene key, as `--set`
//! takes it; default scene; `probe.every=S`, s, the sampling interval, default 1 ns).
//!
//! The solver steps every particle with the one global step, the smallest particle's
//! (Courant × dx × λ / (c_L max(1, 1/J) + |v|), λ the smallest pair stretch r/r0 of the
//! particle, as the force pass computes it). A subcycled scheme would step each particle with
//! the largest step of a binary ladder dt, 2 dt, 4 dt, ... (dt the global step) at or below
//! its own limit, where its own limit is the smallest of its neighbourhood's (the 1-ring: a particle's
//! force reads its neighbours' stresses; the 2-ring: their stresses read their neighbours'
//! positions). At every sample the probe takes the ratio of the particle-steps per second of
//! that scheme to the global one's, and weights it by the steps the run took until the next
//! sample. It prints the samples (with the shares of the particles on the first levels), then the run's particle-steps and the two subcycled
//! estimates (no scheme's overhead, no contact or link constraint on the levels: a bound on
//! what subcycling could save, not a prediction of a code's time).

mod common;

use coldspray::sph::tlsph::signal_speed;
use coldspray::Impact;

/// Per-particle step limits (s, up to the common Courant × dx factor) of the live particles;
/// infinite for eroded ones.
fn own_limits(imp: &Impact) -> Vec<f64> {
    let sv = imp.solver();
    let p = &sv.particles;
    let nb = sv.neighbors();
    (0..p.len())
        .map(|i| {
            if p.eroded[i] {
                return f64::INFINITY;
            }
            let mut lam2 = f64::INFINITY;
            for q in nb.range(i) {
                let j = nb.index[q] as usize;
                if p.eroded[j] || nb.w[q] == 0.0 {
                    continue;
                }
                let r0 = (p.x0[j] - p.x0[i]).norm_squared();
                let r = (p.x[j] - p.x[i]).norm_squared();
                lam2 = lam2.min(r / r0);
            }
            let lam = lam2.sqrt().min(1.0);
            let c = signal_speed(&sv.bodies[p.body[i] as usize], p.det_f[i]);
            lam / (c + p.v[i].norm())
        })
        .collect()
}

/// The limits spread over the neighbourhood once: each particle's becomes the smallest of its
/// own and its live neighbours'.
fn spread(imp: &Impact, dt: &[f64]) -> Vec<f64> {
    let nb = imp.solver().neighbors();
    (0..dt.len())
        .map(|i| {
            nb.range(i)
                .filter(|&q| nb.w[q] != 0.0)
                .map(|q| dt[nb.index[q] as usize])
                .fold(dt[i], f64::min)
        })
        .collect()
}

/// Ratio of the subcycled particle-step rate to the global one's for limits `dt`, and the
/// shares of the live particles on levels 0, 1, 2 and 3 or more: the levels are the global step
/// (the smallest limit) times 1, 2, 4, ..., each particle on the largest level at or below its
/// limit.
fn rate_ratio(dt: &[f64]) -> (f64, [f64; 4]) {
    let live: Vec<f64> = dt.iter().copied().filter(|d| d.is_finite()).collect();
    let least = live.iter().copied().fold(f64::INFINITY, f64::min);
    let mut shares = [0.0; 4];
    let mut sub = 0.0;
    for &d in &live {
        let k = (d / least).log2().floor().max(0.0);
        shares[(k as usize).min(3)] += 1.0 / live.len() as f64;
        sub += 1.0 / (least * k.exp2());
    }
    (sub / (live.len() as f64 / least), shares)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, every) = common::scene_and_interval(1e-9)?; // s
    let mut imp = Impact::new(&s)?;
    let n = imp.solver().len();
    println!("particles {n}");
    println!("t_ns  steps  ratio(1-ring) ratio(2-ring) | 2-ring shares on levels 0 1 2 >=3");
    let (mut last_steps, mut last) = (0u64, (1.0, 1.0));
    let (mut sub1, mut sub2) = (0.0, 0.0); // particle-steps, subcycled estimates
    common::run_probe(&mut imp, every, |imp| {
        let steps = imp.solver().steps;
        // The interval just stepped at the mean of its two ends' ratios.
        let own = own_limits(imp);
        let one = spread(imp, &own);
        let two = spread(imp, &one);
        let ((r1, _), (r2, shares)) = (rate_ratio(&one), rate_ratio(&two));
        let now = (r1, r2);
        let taken = (steps - last_steps) as f64 * n as f64;
        sub1 += taken * 0.5 * (last.0 + now.0);
        sub2 += taken * 0.5 * (last.1 + now.1);
        println!(
            "{:6.1} {:6} {:6.3} {:6.3} | {:5.3} {:5.3} {:5.3} {:5.3}",
            imp.solver().time * 1e9,
            steps,
            now.0,
            now.1,
            shares[0],
            shares[1],
            shares[2],
            shares[3]
        );
        (last_steps, last) = (steps, now);
    })?;
    let global = imp.solver().steps as f64 * n as f64;
    println!(
        "particle-steps {global:.4e}, subcycled (1-ring) {sub1:.4e} ({:.2}×), (2-ring) {sub2:.4e} ({:.2}×)",
        global / sub1,
        global / sub2
    );
    Ok(())
}

//! Step probe: what sets the stable time step over an impact, every `probe.every` seconds.
//!
//! `cargo run --release --example step_probe -- [key=value ...]` (any scene key, as `--set`
//! takes it; default scene). Prints the time (ns), steps so far, the step over the initial one,
//! the reference updates so far (`numerics.reference_update`), and for the particle with the
//! smallest step estimate (Courant × dx × λ / (c_L max(1, 1/J) + |v|), λ the smallest principal
//! stretch of its F, since the reference): its body (0 = projectile), λ, the total J, plastic
//! strain, height and distance from the axis (µm); then how many particles have λ below 0.5
//! and 0.7 — the total-Lagrangian step shrinks with λ, which a reference update resets.

mod common;

use coldspray::sph::tlsph::signal_speed;
use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, every) = common::scene_and_interval(4e-9)?; // s
    let mut imp = Impact::new(&s)?;
    println!(
        "t_ns  steps  dt/dt0  updates | body  lambda  J  eps_p  z_um  r_um | n(l<0.5) n(l<0.7)"
    );
    common::run_probe(&mut imp, every, |imp| {
        let sv = imp.solver();
        let p = &sv.particles;
        let mut best = (f64::INFINITY, 0usize, 1.0);
        let (mut n5, mut n7) = (0, 0);
        for i in (0..p.len()).filter(|&i| !p.eroded[i]) {
            let lam = p.def_grad[i]
                .svd(false, false)
                .singular_values
                .min()
                .min(1.0);
            n5 += usize::from(lam < 0.5);
            n7 += usize::from(lam < 0.7);
            let c = signal_speed(&sv.bodies[p.body[i] as usize], p.det_f[i]);
            let dt = lam / (c + p.v[i].norm());
            if dt < best.0 {
                best = (dt, i, lam);
            }
        }
        let i = best.1;
        let ep = p.effects.plastic_strain.as_ref().map_or(0.0, |e| e[i]);
        let x = p.x[i];
        println!(
            "{:6.1} {:6} {:6.3} {:4} | {} {:5.3} {:5.3} {:5.2} {:6.2} {:6.2} | {} {}",
            sv.time * 1e9,
            sv.steps,
            sv.dt / sv.dt0,
            sv.reference_updates(),
            p.body[i],
            best.2,
            p.det_f[i],
            ep,
            x.z * 1e6,
            x.x.hypot(x.y) * 1e6,
            n5,
            n7
        );
    })
}

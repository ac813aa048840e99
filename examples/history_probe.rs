//! History probe: the time history of one impact, every `probe.every` seconds of simulated time.
//!
//! `cargo run --release --example history_probe -- [key=value ...]` (any scene key, as `--set`
//! takes it; default scene). Prints a table: time (ns), projectile centre-of-mass velocity
//! normal to the substrate (m/s, positive away), active contact rows, alive adhesion links,
//! smallest gap between the bodies (in units of the lattice spacing), the energy ledger's
//! kinetic, stress (elastic + plastic) and hourglass terms (µJ), the projectile's lowest
//! and highest node heights (µm), and the multiplier contact's z impulse on the projectile so
//! far (nN·s), away from the substrate and towards it (`j_in`: substrate nodes above projectile
//! nodes, the surfaces interlock) — to see when and how a particle separates or is held.

mod common;

use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, every) = common::scene_and_interval(2e-9)?; // s
    let mut imp = Impact::new(&s)?;
    println!(
        "t_ns  vz_m/s  rows  links  gap_dx  ke_uJ  stress_uJ  plastic_uJ  hg_uJ  zmin_um  zmax_um  j_out_nNs  j_in_nNs"
    );
    common::run_probe(&mut imp, every, |imp| {
        let sv = imp.solver();
        let np = sv.n_projectile;
        let p = &sv.particles;
        let (zmin, zmax) = p.x[..np]
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x.z), b.max(x.z))
            });
        let l = &sv.ledger;
        println!(
            "{:6.1} {:8.3} {:5} {:6} {:7.3} {:8.4} {:9.4} {:9.4} {:8.4} {:8.3} {:8.3} {:9.3} {:8.4}",
            sv.time * 1e9,
            imp.com_velocity_z(),
            sv.contact.active,
            sv.alive_links(),
            sv.min_gap() / p.spacing,
            p.kinetic_energy() * 1e6,
            l.stress_energy * 1e6,
            l.plastic_work * 1e6,
            l.hourglass_dissipated * 1e6,
            zmin * 1e6,
            zmax * 1e6,
            sv.contact.impulse_out * 1e9,
            sv.contact.impulse_in * 1e9
        );
    })?;
    let o = imp.outputs();
    if let Some(links) = imp.solver().adhesion_links() {
        let mut nodes = std::collections::BTreeMap::<u32, usize>::new();
        for l in links.links() {
            *nodes.entry(l.a).or_default() += 1;
            *nodes.entry(l.b).or_default() += 1;
        }
        let np = imp.solver().n_projectile as u32;
        let (pa, sa) = nodes.keys().fold(
            (0, 0),
            |(p, q), &k| if k < np { (p + 1, q) } else { (p, q + 1) },
        );
        println!(
            "adhesion links: {} created ({} alive), on {} particle and {} substrate nodes ({:.2} links per node); dissipated {:.4e} J = G x {:.4e} m² (face area {:.4e} m²)",
            links.len(),
            links.alive(),
            pa,
            sa,
            2.0 * links.len() as f64 / nodes.len().max(1) as f64,
            o.adhesion_energy,
            o.adhesion_energy / s.adhesion.energy,
            std::f64::consts::PI * (0.5 * o.face_diameter).powi(2)
        );
    }
    Ok(())
}

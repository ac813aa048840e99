//! Link probe: where the adhesion links that are still alive sit, every `probe.every` seconds
//! of simulated time (default 8 ns).
//!
//! `cargo run --release --example link_probe -- [key=value ...]` (any scene key, as `--set`
//! takes it; default scene). Prints: time (ns), projectile centre-of-mass velocity normal to
//! the substrate (m/s, positive away), alive links, and of them how many have a pair direction
//! with |n_z| below 0.5 (crater wall, the rim), 0.5–0.87 (oblique) and above 0.87 (the
//! crater floor), their mean opening (units of u_c = G/σ) and how many have opened beyond
//! ½ u_c, the energy the links have dissipated (nJ), the alive links' glued surface by seed
//! eq. 1 per pair (µm²; `glued_surface = "shared"` glues less) and their projectile nodes' mean
//! distance from the impact axis (units of the initial radius).

mod common;

use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, every) = common::scene_and_interval(8e-9)?;
    let uc = s.adhesion.energy / s.adhesion.stress;
    let mut imp = Impact::new(&s)?;
    println!("t_ns    vz_m/s alive nz<0.5 0.5-0.87 >0.87 open/uc >0.5uc diss_nJ S_pair_um2 r_xy/R");
    common::run_probe(&mut imp, every, |imp| {
        let sv = imp.solver();
        let p = &sv.particles;
        let np = sv.n_projectile;
        let com: coldspray::sph::V3 = (0..np)
            .map(|i| p.x[i] * p.mass[i])
            .sum::<coldspray::sph::V3>()
            / (0..np).map(|i| p.mass[i]).sum::<f64>();
        if let Some(links) = sv.adhesion_links() {
            let (mut n, mut b) = (0usize, [0usize; 3]);
            let (mut op, mut op_half, mut s_alive, mut rxy) = (0.0, 0usize, 0.0, 0.0);
            for l in links.links().iter().filter(|l| !l.broken) {
                let (a, c) = (l.a as usize, l.b as usize);
                let d = p.x[a] - p.x[c];
                let nz = (d.z / d.norm()).abs();
                b[if nz < 0.5 {
                    0
                } else if nz < 0.87 {
                    1
                } else {
                    2
                }] += 1;
                n += 1;
                op += l.opening / uc;
                if l.opening > 0.5 * uc {
                    op_half += 1;
                }
                let (ra, rb) = (sv.radii[a], sv.radii[c]);
                s_alive += 0.5 * std::f64::consts::PI * (ra * ra + rb * rb);
                let q = if a < np { a } else { c };
                rxy += ((p.x[q].x - com.x).powi(2) + (p.x[q].y - com.y).powi(2)).sqrt();
            }
            let nn = n.max(1) as f64;
            println!(
                "{:6.1} {:7.2} {:5} {:5} {:5} {:5} {:7.3} {:5} {:8.3} {:8.2} {:6.3}",
                sv.time * 1e9,
                imp.com_velocity_z(),
                n,
                b[0],
                b[1],
                b[2],
                op / nn,
                op_half,
                links.total_dissipated() * 1e9,
                s_alive * 1e12,
                rxy / nn / (0.5 * s.particle.diameter)
            );
        }
    })?;
    Ok(())
}

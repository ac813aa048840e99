//! Where the hourglass control stores its energy: at every `probe.every` seconds, the spring
//! energy ½ k (γ·e)² of the stiffness form summed over pairs, split by body (projectile,
//! substrate), by whether a pair touches a surface node, and by the pair's plastic strain.
//! `cargo run --release --example hourglass_probe -- [key=value ...] [probe.every=S]`.

mod common;

use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, every) = common::scene_and_interval(4e-9)?; // s
    let mut imp = Impact::new(&s)?;
    println!("t_ns  vz  ledger_hg_nJ  spring_nJ | P_surf P_int S_surf S_int | eps<0.1 0.1-0.5 >0.5 | elastic_nJ");
    common::run_probe(&mut imp, every, |imp| {
        let sv = imp.solver();
        let np = sv.n_projectile;
        let p = &sv.particles;
        let nb = sv.neighbors();
        let hg = sv.pass.hourglass;
        let eps = p.effects.plastic_strain.as_deref();
        let mut cat = [0.0f64; 4];
        let mut by_eps = [0.0f64; 3];
        let mut total = 0.0;
        for i in 0..p.len() {
            let e_mod = sv.bodies[p.body[i] as usize].material.youngs_modulus;
            for q in nb.range(i) {
                let j = nb.index[q] as usize;
                if j <= i || nb.w[q] == 0.0 {
                    continue;
                }
                let dx0 = p.x0[j] - p.x0[i];
                let dx = p.x[j] - p.x[i];
                let r = dx.norm();
                if r == 0.0 {
                    continue;
                }
                let g = 0.5 * (p.def_grad[i] + p.def_grad[j]) * dx0 - dx;
                let d = g.dot(&dx) / r;
                // (the hourglass weight the force pass uses: W, capped after a reference update)
                let c = nb.kernel(q).coef;
                let k = hg * e_mod * p.vol0[i] * p.vol0[j] * c[0] as f64 * c[2] as f64;
                let en = 0.5 * k * d * d;
                total += en;
                let surf = nb.surface[i] || nb.surface[j];
                let c = if i < np { 0 } else { 2 } + if surf { 0 } else { 1 };
                cat[c] += en;
                let e = eps.map_or(0.0, |e| e[i].max(e[j]));
                by_eps[if e < 0.1 {
                    0
                } else if e < 0.5 {
                    1
                } else {
                    2
                }] += en;
            }
        }
        let l = &sv.ledger;
        println!(
            "{:5.1} {:7.2} {:8.2} {:8.2} | {:7.2} {:7.2} {:7.2} {:7.2} | {:7.2} {:7.2} {:7.2} | {:7.2}",
            sv.time * 1e9,
            imp.com_velocity_z(),
            l.hourglass_dissipated * 1e9,
            total * 1e9,
            cat[0] * 1e9,
            cat[1] * 1e9,
            cat[2] * 1e9,
            cat[3] * 1e9,
            by_eps[0] * 1e9,
            by_eps[1] * 1e9,
            by_eps[2] * 1e9,
            (l.stress_energy - l.plastic_work) * 1e9
        );
    })
}

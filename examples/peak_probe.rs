//! Peak probe: where and when the peak plastic strain grows, every `probe.every` seconds.
//!
//! `cargo run --release --example peak_probe -- [key=value ...]` (any scene key; default
//! scene). Prints per interval: time (ns), the peak equivalent plastic strain and its node
//! (body, current radius from the projectile's axis and height, µm; reference radius and
//! height, µm), that node's velocity (m/s), det F and smallest pair stretch proxy (its F's
//! smallest singular value), the number of nodes above ε_p = 1.5 in each body, and the
//! contact's work on the nodes so far (nJ; the energy balance books it as external work).

mod common;

use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, every) = common::scene_and_interval(2e-9)?; // s
    let mut imp = Impact::new(&s)?;
    println!("t_ns  ep_max  body  r_um  z_um  r0_um  z0_um  vr_m/s  vz_m/s  detF  smin  n1.5_p  n1.5_s  wc_nJ");
    common::run_probe(&mut imp, every, |imp| {
        let sv = imp.solver();
        let np = sv.n_projectile;
        let p = &sv.particles;
        let Some(ep) = p.effects.plastic_strain.as_ref() else {
            return;
        };
        let n = p.x.len();
        let (cx, cy) = common::axis(&p.x[..np]);
        let (c0x, c0y) = common::axis(&p.x0[..np]);
        let k = (0..n)
            .filter(|&i| !p.eroded[i])
            .max_by(|&a, &b| ep[a].total_cmp(&ep[b]))
            .unwrap_or(0);
        let x = p.x[k];
        let x0 = p.x0[k];
        let r = (x.x - cx).hypot(x.y - cy);
        let r0 = (x0.x - c0x).hypot(x0.y - c0y);
        let v = p.v[k];
        let vr = if r > 0.0 {
            (v.x * (x.x - cx) + v.y * (x.y - cy)) / r
        } else {
            0.0
        };
        let f = p.def_grad[k];
        let smin = f.singular_values().min();
        let over = |lo: usize, hi: usize| (lo..hi).filter(|&i| ep[i] > 1.5).count();
        println!(
            "{:6.1} {:6.3} {:4} {:6.2} {:6.2} {:6.2} {:6.2} {:8.2} {:8.2} {:6.3} {:6.3} {:6} {:6} {:8.3}",
            sv.time * 1e9,
            ep[k],
            p.body[k],
            r * 1e6,
            x.z * 1e6,
            r0 * 1e6,
            x0.z * 1e6,
            vr,
            v.z,
            f.determinant(),
            smin,
            over(0, np),
            over(np, n),
            sv.ledger.contact_work * 1e9
        );
    })
}

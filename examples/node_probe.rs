//! Node probe: one substrate surface node under the multiplier contact, step by step.
//!
//! `cargo run --release --example node_probe -- [key=value ...] [probe.start=S]
//! [probe.span=S] [probe.every=S] [probe.r0=M] [probe.rows_from=S]` (any scene key; default
//! scene). From `probe.start` (s, default 38 ns) for `probe.span` (s, default 12 ns), every
//! `probe.every` (s, default 10 ps: about every step; each step is printed once), the substrate's top-layer node whose
//! reference distance from the projectile's axis is nearest `probe.r0` (m, default 2.53 µm):
//! its plastic strain, velocity (m/s) and height (µm), the multiplier rows that hold it (count
//! and the sum of their impulses, fN·s), the fastest partner node (m/s), the step (ps) and the
//! work of those rows' impulses on the pairs so far (fJ, from the post-step velocities, an
//! estimate). From `probe.rows_from` (s) on, for 0.3 ns, each row: its nodes, normal, predicted
//! gap (nm) and impulse (fN·s). It shows a node the contact pumps: the rows push it while its
//! pinball grows along the row and let go while it shrinks (docs/accuracy.md, "Ellipsoidal
//! pinballs").
mod common;

use coldspray::sph::V3;
use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (s, [start, span, every, r0_want, rows_from]) = common::scene_and_probe_keys([
        ("start", 38e-9),
        ("span", 12e-9),
        ("every", 1e-11),
        ("r0", 2.53e-6),
        ("rows_from", f64::INFINITY),
    ])?;
    let mut imp = Impact::new(&s)?;
    imp.step(start)?;
    let sv = imp.solver();
    let p = &sv.particles;
    let np = sv.n_projectile;
    let ztop = p.x0[np..]
        .iter()
        .map(|x| x.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let (cx, cy) = common::axis(&p.x0[..np]);
    let off_axis = |i: usize| ((p.x0[i].x - cx).hypot(p.x0[i].y - cy) - r0_want).abs();
    let k = (np..p.x.len())
        .filter(|&i| (p.x0[i].z - ztop).abs() < 1e-3 * p.spacing)
        .min_by(|&a, &b| off_axis(a).total_cmp(&off_axis(b)))
        .ok_or("no substrate surface node")?;
    println!(
        "node {k}: reference x {:.3} y {:.3} µm from the axis",
        (p.x0[k].x - cx) * 1e6,
        (p.x0[k].y - cy) * 1e6
    );
    println!("t_ns  steps  ep  vx  vy  vz  z_um  rows  impulse_fNs  partner_m/s  dt_ps  work_fJ");
    let mut work = 0.0;
    let mut last_step = None;
    loop {
        let sv = imp.solver();
        // (an interval shorter than the step leaves nothing new to print)
        if last_step != Some(sv.steps) {
            last_step = Some(sv.steps);
            print_step(sv, k, rows_from, &mut work);
        }
        if imp.is_finished() || sv.time > start + span {
            break;
        }
        imp.step(every)?;
    }
    Ok(())
}

/// One line of the node's state after the last step (and its rows, from `rows_from` on for
/// 0.3 ns), adding the rows' work to `work` (J).
fn print_step(sv: &coldspray::solver::Solver, k: usize, rows_from: f64, work: &mut f64) {
    let p = &sv.particles;
    let ep = p.effects.plastic_strain.as_ref().map_or(0.0, |e| e[k]);
    let verbose = sv.time > rows_from && sv.time < rows_from + 0.3e-9;
    let (mut rows, mut impulse, mut partner) = (0, 0.0, 0.0f64);
    let mut detail = Vec::new();
    for (r, j) in sv.contact_rows() {
        let (a, b) = (r.a as usize, r.b.map(|b| b as usize));
        if a != k && b != Some(k) {
            continue;
        }
        rows += 1;
        impulse += j;
        let vb = b.map_or(V3::zeros(), |b| p.v[b]);
        *work += j * r.normal.dot(&(p.v[a] - vb));
        let other = if a == k { b } else { Some(a) };
        if let Some(o) = other {
            partner = partner.max(p.v[o].norm());
        }
        if verbose {
            detail.push(format!(
                "    row {a}-{b:?} n ({:.2} {:.2} {:.2}) gap {:.3} nm impulse {:.3} fNs",
                r.normal.x,
                r.normal.y,
                r.normal.z,
                r.gap * 1e9,
                j * 1e15
            ));
        }
    }
    let v = p.v[k];
    println!(
        "{:7.3} {:6} {:6.3} {:8.2} {:8.2} {:8.2} {:7.3} {:3} {:10.4} {:8.2} {:6.2} {:9.3}",
        sv.time * 1e9,
        sv.steps,
        ep,
        v.x,
        v.y,
        v.z,
        p.x[k].z * 1e6,
        rows,
        impulse * 1e15,
        partner,
        sv.dt * 1e12,
        *work * 1e15
    );
    for line in detail {
        println!("{line}");
    }
}

//! TLSPH patch tests and conservation (physics.md §1).

use coldspray::scene::{Scene, SubstrateKind};
use coldspray::solver::Solver;
use nalgebra::{Matrix3, Rotation3, Vector3};

fn free_sphere(res: u32) -> Scene {
    let mut s = Scene::default();
    s.substrate.kind = SubstrateKind::Rigid;
    s.numerics.resolution = res;
    s.effects.plasticity = false;
    s.effects.thermal = false;
    s.effects.adhesion = false;
    s
}

/// Patch test: an affine deformation x = A X + b must give exactly F = A at every particle,
/// interior and surface alike (the corrected gradient K⁻¹ makes first-order fields exact;
/// physics.md §1). Tolerance 1e-10: round-off of sums over ~30 neighbours.
#[test]
fn affine_field_gives_exact_deformation_gradient() {
    let mut solver = Solver::new(&free_sphere(10)).unwrap();
    let a = Matrix3::new(1.02, 0.01, -0.003, 0.004, 0.985, 0.02, -0.01, 0.006, 1.01);
    let b = Vector3::new(1e-6, -2e-6, 3e-6);
    let n = solver.len();
    for i in 0..n {
        solver.particles.x[i] = a * solver.particles.x0[i] + b;
    }
    solver.compute_forces(1e-12).unwrap();
    let surface = solver.neighbors().surface.iter().filter(|s| **s).count();
    assert!(
        surface > 100 && surface < n,
        "surface particles: {surface} of {n}"
    );
    for i in 0..n {
        let err = (solver.particles.def_grad[i] - a).abs().max();
        assert!(
            err < 1e-10,
            "particle {i} (surface {}): |F − A| = {err:e}",
            solver.neighbors().surface[i]
        );
    }
}

/// `numerics.volumetric = "averaged"` under the affine field of the patch test: J is the same
/// at every particle (F = A exactly, above), so its kernel average is J and the pressure is
/// the node option's at every particle, interior and surface (tolerance: 1e-9 of the
/// pressure, round-off of the average's sums; the two options' F is computed alike).
#[test]
fn averaged_volume_keeps_an_affine_state() {
    let a = Matrix3::new(0.97, 0.01, -0.003, 0.004, 0.985, 0.02, -0.01, 0.006, 0.99);
    let pressures = |volumetric: &str| {
        let mut s = free_sphere(10);
        s.set("numerics.volumetric", volumetric).unwrap();
        let mut solver = Solver::new(&s).unwrap();
        for i in 0..solver.len() {
            solver.particles.x[i] = a * solver.particles.x0[i];
        }
        solver.compute_forces(1e-12).unwrap();
        solver.particles.pressure.clone()
    };
    let (node, averaged) = (pressures("node"), pressures("averaged"));
    let p_ref = node.iter().cloned().fold(0.0, f64::max);
    assert!(
        p_ref > 1e9,
        "compressed by det A = {}: p = {p_ref:e} Pa",
        a.determinant()
    );
    for (i, (pn, pa)) in node.iter().zip(&averaged).enumerate() {
        assert!(
            (pn - pa).abs() <= 1e-9 * p_ref,
            "particle {i}: {pn:e} vs {pa:e} Pa"
        );
    }
}

/// The odd–even pressure next to a plastic contact (README "Hard cases"): a 20 µm copper
/// particle at 100 m/s onto a rigid wall at resolution 8, where the largest tension a
/// particle node ever carries is 3.7 GPa with each node's own J (five times copper's spall
/// strength, under a contact in compression) and 1.2 GPa with the averaged J (measured with
/// `cargo run --release --example tension_probe -- substrate.kind=rigid particle.velocity=100
/// effects.adhesion=false numerics.volumetric=node|averaged`). Asserted: the averaged option
/// at most half the node option's largest tension, the node option above 2 GPa (the pattern
/// is there to remove), and both runs rebound with an energy error below 1e-3.
#[test]
fn averaged_volume_damps_the_tension_next_to_the_contact() {
    let largest_tension = |volumetric: &str| {
        let mut s = Scene::default_scene();
        for (k, v) in [
            ("substrate.kind", "rigid"),
            ("particle.velocity", "100"),
            ("effects.adhesion", "false"),
            ("numerics.resolution", "8"),
            ("numerics.volumetric", volumetric),
        ] {
            s.set(k, v).unwrap();
        }
        let mut imp = coldspray::Impact::new(&s).unwrap();
        let np = imp.solver().n_projectile;
        let mut top = 0.0f64;
        while !imp.is_finished() {
            imp.step(1e-10).unwrap();
            let p = &imp.solver().particles.pressure[..np];
            top = p.iter().fold(top, |t, &x| t.max(-x));
        }
        let o = imp.outputs();
        assert_eq!(o.outcome.as_str(), "rebounded", "{volumetric}");
        assert!(o.energy_error < 1e-3, "{volumetric}: {}", o.energy_error);
        top
    };
    let (node, averaged) = (largest_tension("node"), largest_tension("averaged"));
    assert!(node > 2e9, "node: {node:e} Pa");
    assert!(
        averaged < 0.5 * node,
        "averaged {averaged:e} Pa against node {node:e} Pa"
    );
}

/// A rigid rotation (applied in 200 increments about a fixed axis, 60° in all) leaves the body
/// stress free: the Hughes-Winget update sees D = sym((R₁ − R₀)(½(R₁ + R₀))⁻¹) = 0 (a Cayley
/// transform is skew) and J = 1. Tolerance: 1e-6 of the shear modulus (round-off).
#[test]
fn rigid_rotation_gives_zero_stress() {
    let mut solver = Solver::new(&free_sphere(8)).unwrap();
    let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
    let steps = 200;
    for k in 1..=steps {
        let r = Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(axis),
            (k as f64 / steps as f64) * std::f64::consts::FRAC_PI_3,
        );
        for i in 0..solver.len() {
            solver.particles.x[i] = r * solver.particles.x0[i];
        }
        solver.compute_forces(1e-10).unwrap();
    }
    let g = solver.bodies[0].shear;
    for i in 0..solver.len() {
        let s = solver.particles.dev_stress[i].abs().max();
        let p = solver.particles.pressure[i].abs();
        assert!(
            s < 1e-6 * g && p < 1e-6 * g,
            "particle {i}: |s| = {s:e} Pa, |p| = {p:e} Pa"
        );
    }
}

/// Linear momentum of a free, internally agitated body is conserved to round-off: internal,
/// hourglass and viscous pair forces are antisymmetric (f_ij = −f_ji). Relative 1e-12 of the
/// momentum scale Σ m |v|.
#[test]
fn free_body_conserves_linear_momentum() {
    let mut scene = free_sphere(8);
    scene.particle.velocity = 100.0;
    scene.effects.plasticity = true;
    let mut solver = Solver::new(&scene).unwrap();
    // Move away from the wall and agitate: a deterministic pseudo-random velocity field.
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    for i in 0..solver.len() {
        solver.particles.v[i] = Vector3::new(20.0 * rnd(), 20.0 * rnd(), 100.0 + 20.0 * rnd());
    }
    let p0 = solver.particles.momentum();
    let scale: f64 = (0..solver.len())
        .map(|i| solver.particles.mass[i] * solver.particles.v[i].norm())
        .sum();
    for _ in 0..300 {
        solver.advance().unwrap();
    }
    let dp = (solver.particles.momentum() - p0).norm();
    assert!(
        dp < 1e-12 * scale,
        "momentum drift {dp:e} of scale {scale:e}"
    );
}

/// Two plastic Cu spheres (resolution 8) head on at 500 m/s each, the flattening contact zone
/// driving the stable step to about a quarter of its initial value, with `tune` applied to the
/// numerics, run to 40 ns: asserts that the total momentum stays zero to 1e-10 of Σ m|v| and
/// that the energy ledger closes to 1 % (the bound for conservation). Returns the
/// solver, the initial masses and the smallest step over the initial one.
fn head_on_to_40ns(
    label: &str,
    tune: impl FnOnce(&mut coldspray::scene::Numerics),
) -> (Solver, Vec<f64>, f64) {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    s.particle.velocity = 500.0;
    s.effects.adhesion = false;
    tune(&mut s.numerics);
    s.validate().unwrap();
    let mut sol = Solver::head_on(&s).unwrap();
    let m0 = sol.particles.mass.clone();
    let scale: f64 = (0..sol.len())
        .map(|i| sol.particles.mass[i] * sol.particles.v[i].norm())
        .sum();
    let mut min_dt = f64::INFINITY;
    while sol.time < 40e-9 {
        sol.advance().unwrap();
        min_dt = min_dt.min(sol.dt);
    }
    let p = sol.particles.momentum();
    assert!(p.norm() < 1e-10 * scale, "{label}: momentum {p:?}");
    assert!(
        sol.ledger.error() < 0.01,
        "{label}: energy error {}",
        sol.ledger.error()
    );
    let dt = min_dt / sol.dt0;
    (sol, m0, dt)
}

/// Selective mass scaling (`numerics.mass_scaling`, as explicit FE codes do it): two plastic
/// Cu spheres head on at 500 m/s each, where the flattening contact zone would drive the
/// stable step to about a quarter of its initial value. With the floor at 0.4 of the initial
/// step (a mass factor (0.4/0.25)² ≈ 2.6, below the cap of 4): the step never falls below it
/// (to 1e-12), some mass is added (and reported), every
/// scaled particle's mass only grows, the total momentum stays zero to 1e-10 of Σ m|v| (mass
/// is added at constant momentum), and the energy ledger — which books the kinetic energy the
/// momentum-conserving rescale removes — closes to 1 % (the bound for conservation).
/// Off (0), the same run adds nothing and its step does fall below the floor.
#[test]
fn mass_scaling_keeps_the_step_floor_and_conserves_momentum() {
    let run = |ms: f64| {
        let (sol, m0, min_dt) =
            head_on_to_40ns(&format!("mass scaling {ms}"), |n| n.mass_scaling = ms);
        let n = sol.len();
        let added: f64 = (0..n).map(|i| sol.particles.mass[i] - m0[i]).sum();
        assert!((0..n).all(|i| sol.particles.mass[i] >= m0[i]));
        assert!((added - sol.added_mass).abs() <= 1e-9 * sol.added_mass.max(1e-300));
        (min_dt, sol.added_mass / m0.iter().sum::<f64>())
    };
    let (dt_off, added_off) = run(0.0);
    assert_eq!(added_off, 0.0);
    assert!(
        dt_off < 0.4,
        "without scaling the step only fell to {dt_off} of dt0"
    );
    let (dt_on, added_on) = run(0.4);
    assert!(
        dt_on >= 0.4 * (1.0 - 1e-12),
        "step {dt_on} of dt0 below the floor"
    );
    assert!(added_on > 0.0, "no mass added");
    eprintln!(
        "min step off {dt_off:.3} dt0, on {dt_on:.3} dt0 with {:.2e} of the mass added",
        added_on
    );
}

/// The hourglass-energy outputs: `hourglass_energy` is the ledger's net hourglass work at the end
/// and `hourglass_energy_peak` its running maximum (checked against the maximum tracked here
/// after every step; exact, the same sums); the peak is a positive fraction (< 50 %) of the
/// impact energy for a plastic impact on the rigid wall; with the hourglass control off
/// (coefficient 0) both are exactly zero.
#[test]
fn hourglass_energy_outputs_follow_the_ledger() {
    let scene = |hg: &str| {
        let mut s = Scene::from_toml_str(
            &std::fs::read_to_string("examples/rigid_wall.toml").expect("example scene"),
        )
        .unwrap();
        s.set("numerics.resolution", "6").unwrap();
        s.set("numerics.hourglass", hg).unwrap();
        s
    };
    let mut imp = coldspray::Impact::new(&scene("3.0")).unwrap();
    let mut peak = 0.0f64;
    while !imp.is_decided() && imp.solver().time < 1.5e-7 {
        imp.step(1e-10).unwrap();
        peak = peak.max(imp.solver().ledger.hourglass_dissipated);
    }
    let o = imp.outputs();
    assert_eq!(o.hourglass_energy, imp.solver().ledger.hourglass_dissipated);
    // the running maximum inside the solver sees every step, the one here every 0.1 ns
    assert!(o.hourglass_energy_peak >= peak && peak > 0.0, "{o:?}");
    assert!(o.hourglass_energy_peak >= o.hourglass_energy);
    assert!(
        o.hourglass_energy_peak < 0.5 * o.initial_kinetic_energy,
        "{o:?}"
    );
    let off = coldspray::Impact::new(&scene("0")).unwrap().run().unwrap();
    assert_eq!(
        (off.hourglass_energy, off.hourglass_energy_peak),
        (0.0, 0.0)
    );
}

/// The hourglass work is booked by the leapfrog's trapezoid rule, ½ (f_n + f_n+1) · v_n+½ Δt,
/// as every other force in the ledger: the hourglass springs' energy then depends on the
/// motion, not on the step that samples it. The default scene without adhesion at resolution
/// 8, Courant numbers 0.15 and 0.9 (a 6× larger step): the peak and the final hourglass
/// energy agree to 1 % (measured 0.04 % / 0.17 %). Booked with the end-of-step force alone
/// (f_n+1 · v_n+½ Δt, first order: a spring's ½ k |Δx|² per step over-counted) they were 24 %
/// / 33 % apart by this test's measure.
#[test]
fn hourglass_energy_does_not_depend_on_the_step() {
    let run = |cfl: &str| {
        let mut s = Scene::default_scene();
        for (k, v) in [
            ("effects.adhesion", "false"),
            ("numerics.resolution", "8"),
            ("numerics.cfl", cfl),
        ] {
            s.set(k, v).unwrap();
        }
        coldspray::Impact::new(&s).unwrap().run().unwrap()
    };
    let (fine, coarse) = (run("0.15"), run("0.9"));
    assert!(
        coarse.steps * 5 < fine.steps,
        "{} vs {} steps",
        coarse.steps,
        fine.steps
    );
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs());
    for (name, a, b) in [
        (
            "peak",
            fine.hourglass_energy_peak,
            coarse.hourglass_energy_peak,
        ),
        ("final", fine.hourglass_energy, coarse.hourglass_energy),
    ] {
        assert!(
            a > 0.0 && rel(a, b) < 0.01,
            "hourglass energy {name}: {a:e} J at CFL 0.15, {b:e} J at 0.9"
        );
    }
}

/// Pinball radii on a surface stretched in its plane (physics.md §3: "the seed's radii evolve
/// with the deformation"). Under x = F X with F = diag(λ, λ, 1/λ²) (isochoric, the top face
/// of the block stretched by λ = 1.5 in its plane), `contact.pinball_radius = "area"` gives
/// R = ½ dx √(J |F⁻ᵀ N|) = ½ dx λ at the face's nodes (Nanson), `"volume"` keeps R = ½ dx J^{1/3}
/// = ½ dx. Geometric consequence: a pinball of the other body (radius ½ dx, unstretched)
/// passes through the square hole between four neighbouring face pinballs iff ½√2 λ dx ≥
/// R + ½ dx — it does with volume radii (λ = 1.5 > √2) and not with area radii. Tolerance
/// 1e-12 relative (round-off of the corrected gradient sums).
#[test]
fn stretched_surface_keeps_its_pinballs_closed_with_area_radii() {
    use coldspray::scene::PinballRadius;
    let lam = 1.5;
    let f = Matrix3::new(lam, 0.0, 0.0, 0.0, lam, 0.0, 0.0, 0.0, 1.0 / (lam * lam));
    for mode in [PinballRadius::Area, PinballRadius::Volume] {
        let mut s = Scene::default();
        s.numerics.resolution = 8;
        s.effects.plasticity = false;
        s.effects.thermal = false;
        s.effects.adhesion = false;
        s.contact.pinball_radius = mode;
        let mut solver = Solver::new(&s).unwrap();
        let n = solver.len();
        for i in 0..n {
            solver.particles.x[i] = f * solver.particles.x0[i];
        }
        solver.compute_forces(1e-12).unwrap();
        let dx = solver.particles.spacing;
        let np = solver.n_projectile;
        let top = (np..n)
            .map(|i| solver.particles.x0[i].z)
            .fold(f64::MIN, f64::max);
        let face: Vec<usize> = (np..n)
            .filter(|&i| {
                let x0 = solver.particles.x0[i];
                (x0.z - top).abs() < 1e-3 * dx && x0.x.abs() < 6.0 * dx && x0.y.abs() < 6.0 * dx
            })
            .collect();
        assert!(face.len() >= 16, "face nodes: {}", face.len());
        let expected = match mode {
            PinballRadius::Area => 0.5 * dx * lam,
            PinballRadius::Volume => 0.5 * dx,
            PinballRadius::Auto | PinballRadius::Ellipsoid => {
                unreachable!("the loop runs the two sphere rules")
            }
        };
        for &i in &face {
            let r = solver.radii[i];
            assert!(
                (r - expected).abs() < 1e-12 * expected,
                "{mode:?}: node {i} R = {r:e} m, expected {expected:e} m"
            );
        }
        // the hole between four neighbouring face nodes (spacing λ dx) admits a pinball of
        // radius ½√2 λ dx − R
        let hole = 0.5 * std::f64::consts::SQRT_2 * lam * dx - expected;
        match mode {
            PinballRadius::Area => assert!(hole < 0.5 * dx, "area radii leave a hole {hole:e}"),
            PinballRadius::Volume => assert!(hole > 0.5 * dx, "volume radii: hole {hole:e}"),
            PinballRadius::Auto | PinballRadius::Ellipsoid => unreachable!(),
        }
    }
}

/// The passes index the neighbour table without bounds checks, write pair slots through raw
/// pointers and read the owner's slot of a pair through `rev`, so a state whose table is not
/// one of its particles (read back from JSON with a neighbour index beyond the particle count,
/// an unsorted list, a reverse slot that is not the reverse pair, a pair's kernel entry beyond
/// the table or a wrong owned-slot start, as a corrupted FMU state
/// could be) must be refused by the next step with an error naming the table, not stepped.
/// The untampered state steps on.
#[test]
fn corrupted_neighbour_table_is_refused_at_the_next_step() {
    let mut solver = Solver::new(&free_sphere(6)).unwrap();
    solver.advance().unwrap();
    let text = serde_json::to_string(&solver).unwrap();
    let mut good: Solver = serde_json::from_str(&text).unwrap();
    good.advance().unwrap();

    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let n = solver.len() as u64;
    let tamper = |key: &str, q: usize, value: u64, expect: &str| {
        let mut v = v.clone();
        v["neighbors"][key][q] = serde_json::json!(value);
        let mut bad: Solver = serde_json::from_value(v).unwrap();
        assert!(bad.check_layout().is_err(), "{key}[{q}] = {value}");
        let e = bad.advance().unwrap_err().to_string();
        assert!(
            e.contains("corrupted neighbour table") && e.contains(expect),
            "{key}[{q}] = {value}: {e}"
        );
    };
    // an index beyond the particles
    tamper("index", 3, n + 5, "out of range");
    // a list that is not sorted (its first entry repeated as the second)
    let first = v["neighbors"]["index"][0].as_u64().unwrap();
    tamper("index", 1, first, "not strictly increasing");
    // a reverse slot in range that is not the reverse pair (a particle would take another
    // pair's force)
    let r0 = v["neighbors"]["rev"][0].as_u64().unwrap();
    tamper("rev", 0, r0 + 1, "reverse-pair slot");
    // a pair's kernel entry beyond the table (the passes read the entry unchecked)
    let entries = v["neighbors"]["kernels"].as_array().unwrap().len() as u64;
    tamper("pair_kernel", 2, entries, "kernel entry is out of range");
    // an owned-slot start that is not the list's first j > i (two chunks could own one slot)
    let own1 = v["neighbors"]["own"][1].as_u64().unwrap();
    tamper("own", 1, own1 + 1, "neighbors.own");
}

/// A non-finite temperature (a corrupted restored state; the solver itself never makes one)
/// stops the run with a numerical failure naming it, instead of reading as "cold": the
/// Johnson-Cook flow stress maps any input to a finite value, so nothing downstream would
/// notice.
#[test]
fn non_finite_temperature_stops_the_run() {
    let mut scene = free_sphere(6);
    scene.effects.plasticity = true;
    scene.effects.thermal = true;
    let mut solver = Solver::new(&scene).unwrap();
    solver.advance().unwrap();
    solver.particles.effects.temperature.as_mut().unwrap()[7] = f64::NAN;
    let e = solver.advance().unwrap_err().to_string();
    assert!(e.contains("temperature is not finite"), "{e}");
}

/// The stress pass writes every per-particle stress array through raw pointers: one of them
/// shorter than the particle count (a public field, so safe code can shorten it) stops the run
/// with an error instead of writing past its end.
#[test]
fn short_stress_array_is_refused() {
    for cut in [0, 1] {
        let mut solver = Solver::new(&free_sphere(6)).unwrap();
        if cut == 0 {
            solver.particles.pk1.pop();
        } else {
            solver.particles.pk1_kinv_t.pop();
        }
        let e = solver.advance().unwrap_err().to_string();
        assert!(e.contains("do not match"), "{e}");
    }
}

/// Moving the reference configuration (`numerics.reference_update`) keeps the state: under an
/// affine deformation x = A X + b (a 15 % compression with shear), after the update the total
/// deformation gradient F F_ref is still A and F is I at every particle (round-off: 1e-10, as
/// the patch test above), the pressure and deviatoric stress are unchanged by a stress pass at
/// the same positions (ΔF = 0; 1e-9 of the shear modulus), P = J σ (F = I), the initial
/// positions are kept, and the neighbours are those of the current positions (the compressed
/// lattice has more pairs within the support).
#[test]
fn reference_update_keeps_an_affine_state() {
    let mut scene = free_sphere(10);
    // area pinball radii (the rigid wall's default is volume): the Nanson stretch must carry
    // over the update
    scene.contact.pinball_radius = coldspray::scene::PinballRadius::Area;
    let mut solver = Solver::new(&scene).unwrap();
    let a = Matrix3::new(1.03, 0.05, 0.0, 0.0, 1.02, -0.04, 0.01, 0.0, 0.85);
    let b = Vector3::new(1e-6, -2e-6, 3e-6);
    let n = solver.len();
    let x_init = solver.particles.x0.clone();
    // in increments, so that the stress is that of a (nearly) quasi-static path
    for k in 1..=20 {
        let ak = Matrix3::identity() + (a - Matrix3::identity()) * (k as f64 / 20.0);
        for (x, x0) in solver.particles.x.iter_mut().zip(&x_init) {
            *x = ak * x0 + b;
        }
        solver.compute_forces(1e-10).unwrap();
    }
    let pairs_before = solver.neighbors().index.len();
    let (p0, s0, r0) = (
        solver.particles.pressure.clone(),
        solver.particles.dev_stress.clone(),
        solver.radii.clone(),
    );
    assert!(solver.update_reference(), "update refused");
    assert_eq!(solver.reference_updates(), 1);
    assert!(
        solver.neighbors().index.len() > pairs_before,
        "pairs {} after the update, {pairs_before} before",
        solver.neighbors().index.len()
    );
    // the lists are those of the current positions: every particle within the support
    let h = coldspray::solver::SUPPORT_FACTOR * solver.particles.spacing;
    for i in (0..n).step_by(97) {
        let x = &solver.particles.x;
        let within = (0..n)
            .filter(|&j| j != i && (x[j] - x[i]).norm() < h)
            .count();
        assert_eq!(solver.neighbors().range(i).len(), within, "particle {i}");
    }
    solver.compute_forces(1e-10).unwrap();
    let g = solver.bodies[0].shear;
    let p = &solver.particles;
    let mut surface = 0;
    for i in 0..n {
        if solver.neighbors().surface[i] {
            surface += 1;
            let dr = (solver.radii[i] / r0[i] - 1.0).abs();
            assert!(
                dr < 1e-9,
                "particle {i}: pinball radius {} → {}",
                r0[i],
                solver.radii[i]
            );
        }
        assert_eq!(p.initial_position(i), x_init[i]);
        let e_tot = (p.total_def_grad(i) - a).abs().max();
        let e_inc = (p.def_grad[i] - Matrix3::identity()).abs().max();
        assert!(
            e_tot < 1e-10 && e_inc < 1e-10,
            "particle {i}: |F F_ref − A| = {e_tot:e}, |F − I| = {e_inc:e}"
        );
        let ds = (p.dev_stress[i] - s0[i]).abs().max();
        let dp = (p.pressure[i] - p0[i]).abs();
        assert!(
            ds < 1e-9 * g && dp < 1e-9 * g,
            "particle {i}: Δs {ds:e} Pa, Δp {dp:e} Pa"
        );
        let j = a.determinant();
        let sigma = p.dev_stress[i] - Matrix3::identity() * p.pressure[i];
        let dpk = (p.pk1[i] - sigma * j).abs().max();
        assert!(dpk < 1e-9 * g, "particle {i}: |P − J σ| = {dpk:e} Pa");
        assert!(
            (p.det_f[i] / j - 1.0).abs() < 1e-10,
            "particle {i}: J {} vs det A {j}",
            p.det_f[i]
        );
    }
    assert!(surface > 100, "{surface} surface particles");
}

/// A state whose reference has moved round-trips through JSON (as an FMU state): the copy
/// passes `check_layout` and steps on bit for bit with the original (positions after 20
/// steps), and it keeps the reference data (initial positions, F_ref, updates).
#[test]
fn moved_reference_round_trips_through_json() {
    let mut scene = Scene::default_scene();
    scene.numerics.resolution = 8;
    scene.effects.adhesion = false;
    scene.numerics.reference_update = 0.7;
    let mut sol = Solver::new(&scene).unwrap();
    while sol.reference_updates() == 0 {
        sol.advance().unwrap();
        assert!(sol.time < 40e-9, "no reference update by 40 ns");
    }
    sol.advance().unwrap();
    let text = serde_json::to_string(&sol).unwrap();
    let mut back: Solver = serde_json::from_str(&text).unwrap();
    back.check_layout().unwrap();
    assert_eq!(back.reference_updates(), sol.reference_updates());
    for _ in 0..20 {
        sol.advance().unwrap();
        back.advance().unwrap();
    }
    assert_eq!(sol.particles.x, back.particles.x);
    assert_eq!(sol.reference_updates(), back.reference_updates());
}

/// Reference updates in a hard impact: two plastic Cu spheres head on at 500 m/s each (as the
/// mass-scaling test), `numerics.reference_update = 0.8`. The reference moves several times,
/// the total momentum stays zero to 1e-10 of Σ m|v| (the pair forces stay antisymmetric: the
/// volumes stay the uniform initial ones), the energy ledger closes to 1 % (the issue's
/// bound), no particle is eroded (once the pancakes are a few particles thick an update would
/// leave ill-conditioned neighbourhoods, and is refused), and the step stays larger than
/// without updates (the smallest step over the run, in units of the initial one; measured
/// 0.58 against 0.20, 349 steps against 848).
#[test]
fn reference_updates_conserve_momentum_and_keep_the_step() {
    let run = |u: f64| {
        let (sol, _, min_dt) = head_on_to_40ns(&format!("update {u}"), |n| n.reference_update = u);
        assert_eq!(sol.eroded_count, 0, "update {u}: eroded particles");
        (min_dt, sol.reference_updates(), sol.steps)
    };
    let (dt_off, n_off, steps_off) = run(0.0);
    assert_eq!(n_off, 0);
    let (dt_on, n_on, steps_on) = run(0.8);
    assert!(n_on >= 2, "{n_on} updates");
    assert!(
        dt_on > 1.5 * dt_off,
        "smallest step {dt_on} dt0 with updates, {dt_off} dt0 without"
    );
    eprintln!(
        "updates {n_on}: smallest step {dt_on:.3} dt0 ({dt_off:.3} without), {steps_on} steps ({steps_off} without) to 40 ns"
    );
}

/// Moves every particle to x = F X with F = diag(λ, λ^-½, λ^-½), ln λ = `ln_stretch`, and runs
/// the stress and force passes over the step `dt` (s) that led there.
fn stretch_isochorically(solver: &mut Solver, ln_stretch: f64, dt: f64) {
    stretch_at_volume(solver, ln_stretch, 1.0, dt)
}

/// As [`stretch_isochorically`], at the volume ratio `j`: F = j^⅓ diag(λ, λ^-½, λ^-½).
fn stretch_at_volume(solver: &mut Solver, ln_stretch: f64, j: f64, dt: f64) {
    let l = ln_stretch.exp();
    let f = j.cbrt() * Matrix3::from_diagonal(&Vector3::new(l, 1.0 / l.sqrt(), 1.0 / l.sqrt()));
    for i in 0..solver.len() {
        solver.particles.x[i] = f * solver.particles.x0[i];
    }
    solver.compute_forces(dt).unwrap();
}

/// Plastic strain at which the particles of a free copper sphere fail (D = 1) under an isochoric
/// stretch F = diag(λ, λ^-½, λ^-½), prescribed on every particle as in the patch test, with
/// damage `model` and the particle at `temperature` (K); `None` if none fails by ε_p = `limit`.
/// J = 1 keeps the pressure zero, so the stress triaxiality is 0; heating and rate hardening are
/// off, so the flow stress is A + B ε_p^n; each step stretches by 0.003 in `dt` s (0.01 s: 0.3
/// /s, ε̇* below 1). Every particle sees the same F, so all fail in the same step (asserted).
fn failure_strain_under_isochoric_stretch(
    model: coldspray::scene::DamageModel,
    temperature: f64,
    limit: f64,
    dt: f64,
) -> Option<f64> {
    let mut s = free_sphere(6);
    s.effects.plasticity = true;
    s.effects.strain_rate = false;
    s.effects.damage = true;
    s.damage.model = model;
    s.particle.temperature = temperature;
    let mut solver = Solver::new(&s).unwrap();
    let n = solver.len();
    let d_ln = 0.003;
    for k in 1..=((limit / d_ln) as usize) {
        stretch_isochorically(&mut solver, k as f64 * d_ln, dt);
        let fx = &solver.particles.effects;
        let (d, ep) = (
            fx.damage.as_ref().unwrap(),
            fx.plastic_strain.as_ref().unwrap(),
        );
        let failed: Vec<usize> = (0..n).filter(|&i| d[i] >= 1.0).collect();
        if !failed.is_empty() {
            assert_eq!(failed.len(), n, "{model:?}: partial failure at step {k}");
            return Some(ep[failed[0]]);
        }
    }
    None
}

/// Johnson-Cook damage in the solver (the unit tests check the formula; this checks the stress
/// pass's accumulation): at triaxiality σ* = 0 ([`failure_strain_under_isochoric_stretch`]) a
/// particle fails when its plastic strain reaches ε_f = (D1 + D2)(1 + D5 T*) (Johnson & Cook,
/// Eng. Fract. Mech. 21:31, 1985; OFHC copper D1 = 0.54, D2 = 4.89, D5 = 1.12, physics.md §2;
/// T* = (T − 298 K)/(1356 K − 298 K), 0 below 298 K; D4's term is zero at ε̇* < 1). At 293 K
/// ε_f = 5.43, at 600 K 7.166. Tolerance 0.5 %: the step's increment (0.003) and the elastic
/// part of the stretch (σ_y/E < 0.6 %) are below it, and D accumulates Δε_p/ε_f exactly
/// (measured 0.03 %).
#[test]
fn johnson_cook_damage_fails_at_the_published_failure_strain() {
    // With the strain-rate term off (as here) the damage has no D4 term either: the last case,
    // stretched 10⁶ times faster (3e5 /s, ε̇* = 3e5: (1 + D4 ln ε̇*) = 1.18 with D4 = 0.014),
    // still fails at D1 + D2 = 5.43 (it failed 18 % later while the flow stress ignored the rate)
    let warm = (600.0 - 298.0) / (1356.0 - 298.0);
    for (temperature, t_star, dt) in [(293.0, 0.0, 0.01), (600.0, warm, 0.01), (293.0, 0.0, 1e-8)] {
        let eps_f = (0.54 + 4.89) * (1.0 + 1.12 * t_star);
        let model = coldspray::scene::DamageModel::JohnsonCook;
        let ep = failure_strain_under_isochoric_stretch(model, temperature, 1.3 * eps_f, dt)
            .unwrap_or_else(|| panic!("{temperature} K, step {dt} s: no failure by 1.3 ε_f"));
        let rel = (ep - eps_f).abs() / eps_f;
        assert!(
            rel < 5e-3,
            "{temperature} K, step {dt} s: fails at ε_p = {ep:.4}, Johnson-Cook ε_f = {eps_f:.4} \
             ({:.2} %)",
            100.0 * rel
        );
    }
}

/// The triaxiality's sign in the stress pass: under a stretch with a small dilatation,
/// F = J^(1/3) diag(λ, λ^-½, λ^-½) with J = 1.0015, the pressure is tensile (negative) and the
/// Johnson-Cook failure strain must fall: each step's damage increment of a flowing particle is
/// Δε_p / ε_f with ε_f = (D1 + D2 exp(D3 σ*))(1 + D5 T*) at σ* = −p/q > 0 (Johnson & Cook 1985;
/// OFHC copper D1 = 0.54, D2 = 4.89, D3 = −3.03, D5 = 1.12, physics.md §2; 293 K is below
/// T_ref, T* = 0; the rate term is off, so D4's too), p the kernel-averaged pressure the pass
/// reads (the previous pass's) and q the von Mises stress after the return. Tolerance 1e-9
/// relative (rounding); measured: 16 048 increments, σ* up to 1.35. The damage tests above all
/// run at σ* = 0, where a flipped sign passes: a review's mutation of `-s.pressure / s.q` to `+`
/// left them green; this test fails on it at the first checked step (ΔD 1.0e-5 against 4.7e-3).
#[test]
fn johnson_cook_damage_reads_tension_as_positive_triaxiality() {
    let mut s = free_sphere(6);
    s.effects.plasticity = true;
    s.effects.strain_rate = false;
    s.effects.damage = true;
    s.damage.model = coldspray::scene::DamageModel::JohnsonCook;
    let mut solver = Solver::new(&s).unwrap();
    let n = solver.len();
    let eps_f = |triax: f64| 0.54 + 4.89 * (-3.03 * triax).exp();
    let j_third = 1.0015f64.cbrt();
    let (mut checked, mut largest_triax) = (0, 0.0f64);
    for k in 1..=120 {
        let l = (k as f64 * 0.003).exp();
        let f = Matrix3::from_diagonal(&Vector3::new(l, 1.0 / l.sqrt(), 1.0 / l.sqrt())) * j_third;
        let fx = &solver.particles.effects;
        let ep0 = fx.plastic_strain.clone().unwrap();
        let d0 = fx.damage.clone().unwrap();
        let p0 = fx.damage_pressure.clone().unwrap();
        for i in 0..n {
            solver.particles.x[i] = f * solver.particles.x0[i];
        }
        solver.compute_forces(0.01).unwrap();
        let p = &solver.particles;
        let (ep, d) = (
            p.effects.plastic_strain.as_ref().unwrap(),
            p.effects.damage.as_ref().unwrap(),
        );
        for i in 0..n {
            let dep = ep[i] - ep0[i];
            // from the third step on the averaged pressure the pass reads is the stretch's
            if k < 3 || dep <= 0.0 || d[i] >= 1.0 || p.eroded[i] {
                continue;
            }
            let sd = &p.dev_stress[i];
            let q = (1.5 * sd.component_mul(sd).sum()).sqrt();
            let triax = -p0[i] / q;
            assert!(
                triax > 0.0,
                "step {k}, particle {i}: σ* = {triax} under tension"
            );
            let expected = dep / eps_f(triax);
            let got = d[i] - d0[i];
            assert!(
                (got / expected - 1.0).abs() < 1e-9,
                "step {k}, particle {i}: ΔD = {got:e}, Δε_p/ε_f(σ* = {triax:.4}) = {expected:e}"
            );
            largest_triax = largest_triax.max(triax);
            checked += 1;
        }
    }
    assert!(checked > 1000, "{checked} increments checked");
    assert!(largest_triax > 0.3, "σ* up to {largest_triax}");
}

/// Lemaitre damage in the solver: at triaxiality 0 ([`failure_strain_under_isochoric_stretch`])
/// R_ν = (2/3)(1 + ν) and the effective stress is the flow stress A + B p^n, so with s = 1
/// Ḋ = Y/S ṗ (physics.md §2) integrates in closed form: D(p) = (1 + ν)/(3 E S) [I(p) − I(p_D)],
/// I(p) = A² p + 2AB p^(n+1)/(n+1) + B² p^(2n+1)/(2n+1), and the particle fails at D = D_c.
/// Copper (physics.md §2): A = 90 MPa, B = 292 MPa, n = 0.31, E = 124 GPa, ν = 0.34; the model
/// defaults (`LemaitreDamage::model_default`): p_D = 0.3, D_c = 0.5, S = 4 (A + B)² R_ν,1/3/(2E)
/// with R_ν,1/3 = (2/3)(1 + ν) + (1 − 2ν)/3. Failure at p = 2.3178; tolerance 0.5 %, as above
/// (measured 2.3186, 0.03 %).
#[test]
fn lemaitre_damage_fails_where_its_law_integrates_to_d_c() {
    let (a, b, n, e, nu) = (90e6, 292e6, 0.31, 124e9, 0.34_f64);
    let r_nu_uniaxial = (2.0 / 3.0) * (1.0 + nu) + (1.0 - 2.0 * nu) / 3.0;
    let strength = 4.0 * (a + b) * (a + b) * r_nu_uniaxial / (2.0 * e);
    let integral = |p: f64| {
        a * a * p
            + 2.0 * a * b * p.powf(n + 1.0) / (n + 1.0)
            + b * b * p.powf(2.0 * n + 1.0) / (2.0 * n + 1.0)
    };
    let damage = |p: f64| (1.0 + nu) / (3.0 * e * strength) * (integral(p) - integral(0.3));
    let (mut lo, mut hi) = (0.3, 50.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if damage(mid) < 0.5 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!((lo - 2.3178).abs() < 1e-4, "closed form {lo}");
    let model = coldspray::scene::DamageModel::Lemaitre;
    let ep = failure_strain_under_isochoric_stretch(model, 293.0, 1.2 * lo, 0.01)
        .unwrap_or_else(|| panic!("no failure by 1.2 × {lo}"));
    let rel = (ep - lo).abs() / lo;
    assert!(
        rel < 5e-3,
        "fails at p = {ep:.4}, Lemaitre's law at {lo:.4} ({:.2} %)",
        100.0 * rel
    );
}

/// The Johnson-Cook flow stress and the adiabatic heating in the stress pass, rate and
/// temperature terms included (the unit tests check the law; this checks that the pass feeds
/// it the plastic strain rate of the step and the temperature it starts from, and heats by the
/// plastic work): an isochoric stretch at 10⁴ /s, prescribed as in the damage tests, of a copper
/// sphere starting at 500 K. After every step of plastic flow each particle's von Mises stress
/// is σ_y = (A + B ε_p^n)(1 + C ln(ε̇_p/ε̇0))(1 − T*^m) (Johnson & Cook 1983; OFHC copper A = 90
/// MPa, B = 292 MPa, n = 0.31, C = 0.025, m = 1.09, ε̇0 = 1 /s, T* = (T − 298 K)/(1356 K − 298 K),
/// physics.md §2) at the step's ε_p, its Δε_p/Δt and the temperature before the step (the
/// radial return is implicit in ε_p and ε̇_p at fixed T), and the temperature has risen by
/// β σ_y Δε_p/(ρ c_p) (β = 0.9, ρ = 8960 kg/m³ at J = 1, c_p = 383 J/(kg K)). Tolerance 1e-6
/// relative: the return map's 1e-12 and the stress's single rounding. With Johnson-Cook damage
/// on as well, the heat is that of the stress the particle carries, β (1 − D) σ_y Δε_p/(ρ c_p)
/// with D before the step (the flow stress itself is the undamaged one, the effective stress).
///
/// Without damage the pass's pressure is checked too: the Mie-Grüneisen p = p_H(η) + Γ0 e with
/// e = ρ0 c_p (T − T0) the plastic heat per reference volume (Γ0 = 2.02, c0 = 3940 m/s, s =
/// 1.489; physics.md §2), at J = 1 (p_H = 0: the thermal pressure alone) and again with the
/// stretch at J = 0.95 throughout (η = 0.05), where the heating per unit mass is the same work
/// over the current density ρ0/J: ΔT = β σ_y Δε_p J/(ρ0 c_p). Tolerance 1e-6 relative (1e-9 of
/// p_H at J = 0.95 for the rounding of det F).
#[test]
fn johnson_cook_flow_stress_and_heating_in_the_stress_pass() {
    for damage in [false, true] {
        flow_stress_and_heating(damage, 1.0);
    }
    flow_stress_and_heating(false, 0.95);
}

fn flow_stress_and_heating(damage: bool, j: f64) {
    let (a, b, n, c, m) = (90e6, 292e6, 0.31, 0.025, 1.09_f64);
    let mut s = free_sphere(6);
    s.effects.plasticity = true;
    s.effects.strain_rate = true;
    s.effects.thermal = true;
    s.effects.damage = damage;
    s.particle.temperature = 500.0;
    let mut solver = Solver::new(&s).unwrap();
    let np = solver.len();
    let d_ln = 0.003;
    let dt = d_ln / 1e4;
    let mut checked = 0;
    for k in 1..=300 {
        let ep_old = solver.particles.effects.plastic_strain.clone().unwrap();
        let t_old = solver.particles.effects.temperature.clone().unwrap();
        let d_old = solver.particles.effects.damage.clone();
        stretch_at_volume(&mut solver, k as f64 * d_ln, j, dt);
        let p = &solver.particles;
        let (ep, t) = (
            p.effects.plastic_strain.as_ref().unwrap(),
            p.effects.temperature.as_ref().unwrap(),
        );
        for i in 0..np {
            if !damage {
                // Mie-Grüneisen with the plastic heat: p_H(η) + Γ0 ρ0 c_p (T − T0)
                let (rho0, c0, s_h, gamma0) = (8960.0, 3940.0, 1.489, 2.02);
                let eta = 1.0 - j;
                let p_h = rho0 * c0 * c0 * eta / ((1.0 - s_h * eta) * (1.0 - s_h * eta));
                let expected = p_h + gamma0 * rho0 * 383.0 * (t[i] - 500.0);
                assert!(
                    (p.pressure[i] - expected).abs() <= 1e-6 * expected.abs() + 1e-9 * p_h,
                    "step {k}, particle {i}, J = {j}: p = {:e} Pa, Mie-Grüneisen {expected:e} Pa",
                    p.pressure[i]
                );
            }
            let dep = ep[i] - ep_old[i];
            if dep <= 0.0 {
                continue;
            }
            let sd = &p.dev_stress[i];
            let q = (1.5 * sd.component_mul(sd).sum()).sqrt();
            let rate = (dep / dt).max(1.0);
            let t_star = (t_old[i] - 298.0) / (1356.0 - 298.0);
            let sigma_y = (a + b * ep[i].powf(n)) * (1.0 + c * rate.ln()) * (1.0 - t_star.powf(m));
            assert!(
                (q / sigma_y - 1.0).abs() < 1e-6,
                "step {k}, particle {i}: q = {q:e} Pa, Johnson-Cook {sigma_y:e} Pa"
            );
            // the work of the stress the particle carries: (1 − D) σ_y Δε_p with damage
            let keep = d_old.as_ref().map_or(1.0, |d| 1.0 - d[i]);
            let heating = 0.9 * keep * sigma_y * dep * j / (8960.0 * 383.0);
            assert!(
                ((t[i] - t_old[i]) / heating - 1.0).abs() < 1e-6,
                "step {k}, particle {i}: ΔT = {} K, β σ_y Δε_p/(ρ c_p) = {heating} K",
                t[i] - t_old[i]
            );
            checked += 1;
        }
    }
    // plastic flow from the first percent of stretch on, in every particle
    assert!(
        checked > 250 * np,
        "{checked} particle-steps checked of {}",
        300 * np
    );
}

/// Brittle damage in the solver is Rankine's criterion on the stress (physics.md §2: it "grows
/// on the maximum principal (tensile) stress and removes tensile capacity"), with the crack
/// band's exponential softening (Bažant & Oh 1983, `BrittleDamage::damage`).
///
/// Elastic copper under uniaxial strain F = diag(1 + e, 1, 1), prescribed on every particle as
/// in the patch test: the undamaged stress along x is σ̄1 = (4/3) G ln(1 + e) − p(J = 1 + e)
/// (hypoelastic deviator, Mie-Grüneisen pressure). The crack opens where σ̄1 reaches σ_t
/// = 2 (A + B) = 764 MPa (e ≈ 0.0038; spall, −p > σ_t, would come at e ≈ 0.0055, beyond the
/// ramp): D = 0 below, D > 0 above, at every ramp point outside ±0.1 % of σ_t around the onset
/// (the ramp's steps are 2.6 % of σ_t, so the onset is placed within one step). Beyond it the stress the particle carries along x, (1 − D) σ̄1, is the
/// crack band's σ_t exp(−(ε̃ − ε0)/ε_f) with ε̃ = σ̄1/E, to 1e-9 relative (round-off), and never
/// exceeds σ_t. (The damage criteria read the kernel-averaged pressure of the previous pass,
/// [`coldspray::sph::particles::EffectState::damage_pressure`]: each ramp point is passed
/// twice, the second pass reading this state's pressure, which the average of a uniform
/// field keeps.)
///
/// And plastic flow under isochoric compression F = diag(1/λ, √λ, √λ) to λ = 2: the lateral
/// Green strain reaches 0.5, eighty times σ_t/E, but the largest principal stress is σ_y/3
/// ≪ σ_t, so no crack opens (D = 0 everywhere). A criterion on the strain cracked it in the
/// first percent.
#[test]
fn brittle_damage_opens_at_the_tensile_strength() {
    let mat = coldspray::material::library_material("Cu-OFHC").unwrap();
    let (e_mod, g) = (mat.youngs_modulus, mat.shear_modulus());
    let sigma_t = 2.0 * (90e6 + 292e6);
    assert_eq!(mat.brittle.tensile_strength, sigma_t);
    let mut s = free_sphere(6);
    s.effects.damage = true;
    s.damage.model = coldspray::scene::DamageModel::Brittle;
    let mut solver = Solver::new(&s).unwrap();
    let n = solver.len();
    let dx = solver.particles.spacing;
    let eps0 = sigma_t / e_mod;
    let eps_f = mat.brittle.softening_strain(e_mod, dx);
    let (mut below, mut above) = (0, 0);
    for k in 1..=52 {
        let e = 1e-4 * k as f64;
        let f = Matrix3::from_diagonal(&Vector3::new(1.0 + e, 1.0, 1.0));
        for i in 0..n {
            solver.particles.x[i] = f * solver.particles.x0[i];
        }
        solver.compute_forces(1e-9).unwrap();
        // the second pass at the same state: F unchanged (no stress increment), the
        // damage criteria now reading this state's averaged pressure
        solver.compute_forces(1e-9).unwrap();
        let sigma_1 = 4.0 / 3.0 * g * (1.0 + e).ln() - mat.eos.pressure(mat.density, 1.0 + e, 0.0);
        let p = &solver.particles;
        let d = p.effects.damage.as_ref().unwrap();
        for (i, &di) in d.iter().enumerate() {
            if sigma_1 < sigma_t * (1.0 - 1e-3) {
                assert_eq!(di, 0.0, "e = {e}: σ̄1 = {sigma_1:e} Pa < σ_t, D = {di}");
                below += 1;
            } else if sigma_1 > sigma_t * (1.0 + 1e-3) {
                assert!(di > 0.0, "e = {e}: σ̄1 = {sigma_1:e} Pa > σ_t, no damage");
                let carried = (1.0 - di) * sigma_1;
                let band = sigma_t * (-(sigma_1 / e_mod - eps0) / eps_f).exp();
                assert!(
                    (carried / band - 1.0).abs() < 1e-9 && carried <= sigma_t,
                    "e = {e}, particle {i}: carries {carried:e} Pa, crack band {band:e} Pa"
                );
                above += 1;
            }
        }
    }
    assert!(
        below > 30 * n && above > 10 * n,
        "{below} / {above} particle-steps"
    );

    let mut s = free_sphere(6);
    s.effects.plasticity = true;
    s.effects.strain_rate = false;
    s.effects.damage = true;
    s.damage.model = coldspray::scene::DamageModel::Brittle;
    let mut solver = Solver::new(&s).unwrap();
    for k in 1..=100 {
        let l = 1.0 + 0.01 * k as f64;
        let f = Matrix3::from_diagonal(&Vector3::new(1.0 / l, l.sqrt(), l.sqrt()));
        for i in 0..n {
            solver.particles.x[i] = f * solver.particles.x0[i];
        }
        solver.compute_forces(0.01).unwrap();
        let d = solver.particles.effects.damage.as_ref().unwrap();
        let lateral = 0.5 * (l - 1.0);
        assert!(
            d.iter().all(|&x| x == 0.0),
            "λ = {l}: a crack under compression (lateral Green strain {lateral}, {:.0} σ_t/E)",
            lateral / eps0
        );
    }
}

/// The elastic–plastic split of the stress pass, against the closed form of an elastic –
/// perfectly plastic solid (Johnson-Cook with B = C = 0, no heating: σ_y = A = 90 MPa) under
/// the isochoric stretch F = diag(λ, λ^-½, λ^-½): the equivalent logarithmic strain is ln λ,
/// the deviator's elastic part holds q = 3G ε_e until q = A, so after yield every particle
/// carries q = A and ε_p = ln λ − A/(3G) (G = E/(2(1 + ν)) of copper, 48.1 GPa: yield at
/// ε_e = 6.2e-4, within the first step of 0.003). Tolerance 1e-6 of ln λ: the quadrature of
/// the step's strain increment, of order Δ²/12 = 7.5e-7 of the strain for steps of Δ = 0.003
/// (measured 5.6e-7 at worst); q = A to 1e-6, the stress's single rounding. A return with 2G
/// for 3G (yield at 1.5 × the strain, a larger return) gives 3.53e-3 for 2.35e-3 in the first step.
#[test]
fn elastic_perfectly_plastic_split_is_the_closed_form() {
    let mut s = free_sphere(6);
    s.effects.plasticity = true;
    s.effects.strain_rate = false;
    s.effects.thermal = false;
    for (k, v) in [
        ("materials.epp.base", "Cu-OFHC"),
        ("materials.epp.jc_b", "0"),
        ("materials.epp.jc_c", "0"),
        ("particle.material", "epp"),
    ] {
        s.set(k, v).unwrap();
    }
    let g = coldspray::material::library_material("Cu-OFHC")
        .unwrap()
        .shear_modulus();
    let a = 90e6;
    let mut solver = Solver::new(&s).unwrap();
    let d_ln = 0.003;
    for k in 1..=100 {
        let ln_l = k as f64 * d_ln;
        stretch_isochorically(&mut solver, ln_l, 1e-3);
        let p = &solver.particles;
        let ep = p.effects.plastic_strain.as_ref().unwrap();
        let expected = ln_l - a / (3.0 * g);
        for (i, (sd, &e)) in p.dev_stress.iter().zip(ep.iter()).enumerate() {
            let q = (1.5 * sd.component_mul(sd).sum()).sqrt();
            assert!(
                (q / a - 1.0).abs() < 1e-6,
                "step {k}, particle {i}: q = {q:e} Pa"
            );
            assert!(
                (e - expected).abs() <= 1e-6 * ln_l,
                "step {k}, particle {i}: ε_p = {e:.9}, ln λ − A/(3G) = {expected:.9}"
            );
        }
    }
}

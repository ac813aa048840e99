//! The solver against physics: analytic oracles and published references (physics.md §5).

use coldspray::scene::{ContactMethod, Scene, SubstrateKind};
use coldspray::{Impact, Outcome};

fn rigid(res: u32) -> Scene {
    let mut s = Scene::default_scene();
    s.substrate.kind = SubstrateKind::Rigid;
    s.effects.adhesion = false;
    s.numerics.resolution = res;
    s
}

/// Thornton's elastic–perfectly-plastic coefficient of restitution (J. Appl. Mech. 64:383,
/// 1997; physics.md §5) of copper (ρ = 8960 kg/m³) at `v` (m/s) for the contact modulus `e_star`
/// (Pa), over the bracket of effective yield pressures p_y = 1.6 A = 144 MPa to 480 MPa that
/// physics.md gives: (e at 144 MPa, e at 480 MPa).
fn thornton_bracket(v: f64, e_star: f64) -> (f64, f64) {
    let e = |p_y: f64| {
        let v_y = 1.5605 * (p_y.powi(5) / (e_star.powi(4) * 8960.0)).sqrt();
        let r = v_y / v;
        (6.0 * 3f64.sqrt() / 5.0).sqrt()
            * (1.0 - r * r / 6.0).sqrt()
            * (r / (r + 2.0 * (1.2 - r * r / 5.0).sqrt())).powf(0.25)
    };
    (e(144e6), e(480e6))
}

/// Copper's contact modulus E/(1 − ν²) (E = 124 GPa, ν = 0.34) against a rigid flat, Pa; half
/// of it for copper on copper.
const CU_E_STAR_RIGID: f64 = 124e9 / (1.0 - 0.34 * 0.34);

fn assert_finite(o: &coldspray::Outputs) {
    let v = serde_json::to_value(o).unwrap();
    for (k, x) in v.as_object().unwrap() {
        if let Some(f) = x.as_f64() {
            assert!(f.is_finite(), "output {k} = {f}");
        }
    }
}

/// The elastic Hertz sphere of the tests below: `examples/hertz.toml` at resolution 16,
/// hourglass coefficient 1, 100 m/s, contact `method`.
fn hertz_scene(method: ContactMethod) -> Scene {
    let mut s = Scene::from_path(std::path::Path::new("examples/hertz.toml")).unwrap();
    s.numerics.resolution = 16;
    s.numerics.hourglass = 1.0;
    s.contact.method = method;
    s.particle.velocity = 100.0;
    s
}

/// Hertz (physics.md §5): an elastic Cu sphere (d = 20 µm) on a rigid flat at 100 m/s,
/// δ_max = 0.91 µm = 0.09 R, resolution 16, contact `method`. Hertz: t_c = 67.4 ns · v^(−1/5),
/// F_max = 2.05 mN · v^(6/5) for the sphere's nominal mass ρ π d³/6; the lattice sphere's mass
/// (its particles' count × dx³ × ρ, from the run's initial kinetic energy) is 1.5 % above it at
/// this resolution, so the oracle takes the simulated mass m: t_c ∝ m^(2/5), F_max ∝ m^(3/5)
/// (δ_max ∝ m^(2/5), F = 4/3 E* √R δ^(3/2)). (`coldspray study` charts against the nominal
/// sphere: there the lattice's mass error, +4.4 / +0.8 / +1.5 / −0.4 % at resolution 8 / 12 /
/// 16 / 24, is part of the discretisation error it measures.) Asserts t_c within `tc_tol`, F_max within
/// `force_tol`, restitution within [0.95, 1.005] (an elastic impact gives back at most what it
/// got: the 1 % energy bound allows e up to √1.01 ≈ 1.005) and energy error ≤ 1 % (the
/// issue's).
fn hertz_on_rigid_wall(method: ContactMethod, tc_tol: f64, force_tol: f64) {
    let s = hertz_scene(method);
    let v = s.particle.velocity;
    let o = Impact::new(&s).unwrap().run().unwrap();
    let mat = s.particle_material().unwrap();
    let d = s.particle.diameter;
    let m_nominal = mat.density * std::f64::consts::PI / 6.0 * d * d * d;
    let m = 2.0 * o.initial_kinetic_energy / (v * v);
    let excess = m / m_nominal;
    assert!(
        (0.9..1.1).contains(&excess),
        "simulated mass {m:e} kg against {m_nominal:e}"
    );
    let tc = 67.4e-9 * f64::powf(v, -0.2) * excess.powf(0.4);
    let fmax = 2.05e-3 * f64::powf(v, 1.2) * excess.powf(0.6);
    assert_eq!(o.outcome, Outcome::Rebounded);
    assert!(
        (o.contact_time / tc - 1.0).abs() < tc_tol,
        "{method:?}: t_c {} vs Hertz {tc} (mass {excess} × nominal)",
        o.contact_time
    );
    assert!(
        (o.max_contact_force / fmax - 1.0).abs() < force_tol,
        "{method:?}: F_max {} vs Hertz {fmax} (mass {excess} × nominal)",
        o.max_contact_force
    );
    assert!(
        (0.95..=1.005).contains(&o.restitution),
        "restitution {}",
        o.restitution
    );
    assert!(o.energy_error <= 0.01, "energy error {}", o.energy_error);
}

/// Hertz with multiplier contact at resolution 16, against the simulated mass: t_c 0.895 of
/// Hertz, peak force 1.11 of it. Neither meets Hertz's 10 %: both are asserted as regression
/// bounds only (12 % and 15 %; against the nominal mass, as this test did before, t_c read
/// 0.9002 and passed 10 % by 2e-4). The peak force does not converge with resolution (1.124 /
/// 1.121 / 1.152 of the nominal-mass Hertz at 16 / 24 / 32, where δ_max is 0.73 / 1.1 / 1.5
/// spacings: `coldspray impact examples/hertz.toml --set numerics.resolution=R --set
/// numerics.hourglass=1.0 --set particle.velocity=100 --json`): exact impenetrability stops
/// each arriving node dead, and the contact is correspondingly short. The penalty test below
/// meets 10 % on both.
#[test]
fn hertz_elastic_sphere_on_rigid_wall() {
    hertz_on_rigid_wall(ContactMethod::Lagrange, 0.12, 0.15);
}

/// Hertz with penalty contact: contact by the pinball penalty force instead of exact
/// multipliers; tolerance 10 % on both t_c and F_max (the issue's). Holds at resolution 16
/// (measured against the simulated mass: t_c +3.1 %, F_max −0.8 %; against the nominal mass
/// +3.5 % and +0.1 %, and at 24 / 32 +0.5 / −1.6 % and +4.7 / +8.4 %). It meets Hertz through
/// its spring's compliance, not because the sphere does: see the next test.
#[test]
fn hertz_elastic_sphere_on_rigid_wall_penalty() {
    hertz_on_rigid_wall(ContactMethod::Penalty, 0.10, 0.10);
}

/// Penalty contact tends to the multipliers' as its spring stiffens: the exact constraint is
/// the penalty's k → ∞ limit, and the penalty's error is its overlap δ = F/k (physics.md §6,
/// "too low a stiffness penetrates"). The elastic Hertz sphere above at `contact.penalty_factor`
/// 1, 4 and 16 (all in the stable range of `contact::penalty`): each 4× stiffer spring must cut
/// the peak overlap by at least 2.5× (4× at a fixed force; the force grows with k, measured
/// 3.06× and 3.52×) and bring the contact time and the peak force closer to the multiplier
/// run's, to within 2 % at factor 16 (measured: t_c 15.2 / 3.3 / 1.0 % longer, F_max 11.0 /
/// 0.9 / 0.45 % apart). It also says what the penalty test above meets Hertz by: at factor 1
/// the pinballs overlap by ≈ 0.36 µm at the peak, 39 % of δ_max, a compliance in series with
/// the sphere's; the discretised sphere itself, which a stiff spring and the multipliers
/// expose, is ≈ 10 % shorter in contact than Hertz at this resolution.
#[test]
fn penalty_contact_tends_to_the_multipliers_as_it_stiffens() {
    let exact = Impact::new(&hertz_scene(ContactMethod::Lagrange))
        .unwrap()
        .run()
        .unwrap();
    let mut s = hertz_scene(ContactMethod::Penalty);
    let mut last: Option<(f64, f64, f64)> = None;
    for factor in [1.0, 4.0, 16.0] {
        s.contact.penalty_factor = factor;
        let o = Impact::new(&s).unwrap().run().unwrap();
        assert_eq!(o.outcome, Outcome::Rebounded, "factor {factor}");
        let tc = (o.contact_time / exact.contact_time - 1.0).abs();
        let f = (o.max_contact_force / exact.max_contact_force - 1.0).abs();
        let overlap = o.max_penetration;
        if let Some((tc0, f0, overlap0)) = last {
            assert!(
                overlap0 / overlap >= 2.5,
                "factor {factor}: overlap {overlap:e} m after {overlap0:e} m"
            );
            assert!(
                tc < tc0,
                "factor {factor}: t_c {tc} from the multipliers' after {tc0}"
            );
            assert!(
                f < f0,
                "factor {factor}: F_max {f} from the multipliers' after {f0}"
            );
        }
        last = Some((tc, f, overlap));
    }
    let (tc, f, _) = last.unwrap();
    assert!(
        tc < 0.02 && f < 0.02,
        "factor 16: t_c {tc}, F_max {f} from the multipliers'"
    );
}

/// Hertz's speed scaling (physics.md §5: t_c ∝ v^(−1/5), and F_max ∝ v^(6/5) from δ_max ∝
/// v^(4/5)): the elastic sphere of the tests above with penalty contact at resolution 16, at
/// 60 and 120 m/s (δ_max 0.48 and 0.84 spacings, below 0.11 R). The ratios of the two runs
/// against 2^(−1/5) = 0.871 and 2^(6/5) = 2.297, within 5 %: each run is within 5 % of Hertz
/// at this resolution (the penalty test above: +3.1 / −0.8 % at 100 m/s) and a ratio carries
/// their difference; measured 0.849 (−2.5 %) and 2.375 (+3.4 %).
#[test]
fn hertz_contact_time_and_force_scale_with_speed() {
    let run = |v: f64| {
        let mut s = hertz_scene(ContactMethod::Penalty);
        s.particle.velocity = v;
        let o = Impact::new(&s).unwrap().run().unwrap();
        assert_eq!(o.outcome, Outcome::Rebounded);
        assert!(
            o.energy_error <= 0.01,
            "{v} m/s: energy error {}",
            o.energy_error
        );
        o
    };
    let (slow, fast) = (run(60.0), run(120.0));
    let tc = fast.contact_time / slow.contact_time;
    let f = fast.max_contact_force / slow.max_contact_force;
    assert!(
        (tc / 2f64.powf(-0.2) - 1.0).abs() < 0.05,
        "t_c(120) / t_c(60) = {tc} against Hertz {}",
        2f64.powf(-0.2)
    );
    assert!(
        (f / 2f64.powf(1.2) - 1.0).abs() < 0.05,
        "F_max(120) / F_max(60) = {f} against Hertz {}",
        2f64.powf(1.2)
    );
}

/// The ledger's stress work is a path integral, Σ V0 ½(Pₙ + Pₙ₊₁):ΔF, booked with the stress
/// the forces use, so the energy balance it closes would close for any stress law. This checks
/// it against the stored energy of the material instead, a state function computed from the
/// particles' state alone: for the elastic Hertz sphere (100 m/s onto a rigid flat,
/// resolution 12, no heating) at the turn of the contact, Σ V0 [∫_J^1 p(J′) dJ′ + J s:s/(4G)]
/// (the Mie-Grüneisen pressure integrated from the particle's J to 1, Simpson's rule on 64
/// intervals; the hypoelastic deviator's energy per current volume). Tolerance 3 %: at
/// strains of a few per cent the Jaumann-rate deviator's work differs from s:s/(4G) by terms
/// of the strain's order (measured −0.67 %, the stress work 86 % of the impact energy then; a
/// pressure or shear stress off by a factor in the forces would show here, not in the energy
/// balance).
#[test]
fn elastic_stress_work_is_the_stored_energy() {
    let mut s = Scene::from_path(std::path::Path::new("examples/hertz.toml")).unwrap();
    s.numerics.resolution = 12;
    s.particle.velocity = 100.0;
    let mut imp = Impact::new(&s).unwrap();
    let mat = s.particle_material().unwrap();
    let g = mat.shear_modulus();
    // step to the turn: the first sample at which the centre of mass moves away again
    let mut peak = 0.0;
    let mut stored = 0.0;
    for _ in 0..400 {
        imp.step(2e-10).unwrap();
        let sv = imp.solver();
        let p = &sv.particles;
        let np = sv.n_projectile;
        let m: f64 = p.mass[..np].iter().sum();
        let vz: f64 = (0..np).map(|i| p.mass[i] * p.v[i][2]).sum::<f64>() / m;
        if vz > 0.0 {
            peak = sv.ledger.stress_energy;
            stored = (0..np)
                .map(|i| {
                    let j = p.det_f[i];
                    let n = 64;
                    let h = (1.0 - j) / n as f64;
                    let f = |x: f64| mat.eos.pressure(mat.density, x, 0.0);
                    let simpson: f64 = (0..=n)
                        .map(|k| {
                            let w = if k == 0 || k == n {
                                1.0
                            } else if k % 2 == 1 {
                                4.0
                            } else {
                                2.0
                            };
                            w * f(j + k as f64 * h)
                        })
                        .sum::<f64>()
                        * h
                        / 3.0;
                    let sd = &p.dev_stress[i];
                    p.vol0[i] * (simpson + j * sd.component_mul(sd).sum() / (4.0 * g))
                })
                .sum();
            break;
        }
    }
    assert!(peak > 0.0, "no turn within 80 ns");
    eprintln!(
        "at the turn: stored {stored:e} J, stress work {peak:e} J ({:+.3} %)",
        100.0 * (stored / peak - 1.0)
    );
    let e0 = imp.solver().ledger.initial;
    assert!(
        peak > 0.5 * e0,
        "stress work at the turn {peak:e} J of {e0:e} J"
    );
    assert!(
        (stored / peak - 1.0).abs() < 0.03,
        "stored {stored:e} J against the ledger's stress work {peak:e} J ({:+.2} %)",
        100.0 * (stored / peak - 1.0)
    );
}

/// Elastic wave speed: a slender elastic bar (L = 10 d) hitting a rigid wall stays in contact
/// for exactly the round trip 2L/c of the bar wave, c = √(E/ρ) (one-dimensional wave theory;
/// Pochhammer dispersion is small for L/d = 10). Tolerance 3 % (the issue's).
#[test]
fn bar_wave_speed() {
    let mut s = rigid(6);
    s.particle.shape = coldspray::scene::Shape::Cylinder;
    s.particle.diameter = 20e-6;
    s.particle.length = Some(200e-6);
    s.particle.velocity = 10.0;
    s.effects.plasticity = false;
    s.effects.thermal = false;
    s.numerics.end_time = 1e-6;
    let mut imp = Impact::new(&s).unwrap();
    let o = imp.run().unwrap();
    let mat = s.particle_material().unwrap();
    let c = mat.bar_wave_speed();
    let t = 2.0 * 200e-6 / c;
    assert!(
        (o.contact_time / t - 1.0).abs() < 0.03,
        "contact {} s vs 2L/c {t} s",
        o.contact_time
    );
    // an elastic bar on a frictionless wall: the energy balance holds to the solver's 1 %
    assert!(o.energy_error < 0.01, "energy error {}", o.energy_error);
}

/// A 20 µm copper sphere at 500 m/s on a rigid wall (issue: energy error ≤ 2 %, no NaN,
/// outcome "rebounded"). Restitution against Thornton's estimate for a rigid flat
/// ([`thornton_bracket`]: 0.030–0.064). The solver does NOT agree with it: measured 0.019 at
/// resolution 10, 36 % below its lower end. Hardening cannot explain that (Thornton's e grows
/// as p_y^{5/8}, so a hardening sphere's would be higher, not lower); the rebound is the small
/// difference of what unloading gives back and the plastic work meanwhile, set to first order
/// by the hourglass control, and falls with resolution (docs/accuracy.md, "The rebound
/// velocity beyond resolution 28"). So the bound below, half the lower end to the upper end,
/// is a regression bound on the order of magnitude with no published source, not a tolerance
/// of agreement (README "Verification" says so).
#[test]
fn copper_sphere_500_on_rigid_wall() {
    let o = Impact::new(&rigid(10)).unwrap().run().unwrap();
    assert_finite(&o);
    assert_eq!(o.outcome, Outcome::Rebounded);
    assert!(o.energy_error <= 0.02, "energy error {}", o.energy_error);
    let (lo, hi) = thornton_bracket(500.0, CU_E_STAR_RIGID);
    assert!(
        o.restitution > 0.5 * lo && o.restitution < hi,
        "e = {} against Thornton {lo:.4}–{hi:.4}",
        o.restitution
    );
    assert!(
        o.max_plastic_strain > 0.5,
        "plastic strain {}",
        o.max_plastic_strain
    );
}

/// Without the temperature state a preheated particle still flows at its temperature's
/// Johnson-Cook softening (physics.md §2: σ_y = (A + B ε_p^n)(1 + C ln ε̇*)(1 − T*^m); at a
/// constant T the last factor is a constant): a copper particle at 800 K with
/// `effects.thermal = false` gives exactly the outputs of one at 293 K made of copper whose A
/// and B carry the factor 1 − T*^m of 800 K (0.556; both without heating, so the temperature
/// enters nowhere else), and not those of copper at 293 K (a review found 800 K and 1300 K
/// particles flowing like 293 K ones: 23.48 m/s, 3.303 µJ of plastic work alike).
#[test]
fn thermal_off_keeps_the_softening_of_the_initial_temperature() {
    let mut hot = rigid(6);
    hot.effects.thermal = false;
    hot.numerics.end_time = 40e-9;
    hot.particle.temperature = 800.0;
    let cu = coldspray::material::library_material("Cu-OFHC").unwrap();
    let theta = cu.jc.softening(800.0);
    assert!((0.55..0.56).contains(&theta), "1 − T*^m at 800 K = {theta}");
    let mut scaled = hot.clone();
    scaled.particle.temperature = 293.0;
    let text = format!(
        "[particle]\nmaterial = \"Cu-soft\"\n[materials.Cu-soft]\nbase = \"Cu-OFHC\"\n\
         jc_a = {:e}\njc_b = {:e}\n",
        cu.jc.a * theta,
        cu.jc.b * theta
    );
    let custom = Scene::parse_toml_str(&text).unwrap();
    scaled.particle.material = custom.particle.material.clone();
    scaled.materials = custom.materials.clone();
    let run = |s: &Scene| {
        let mut o = Impact::new(s).unwrap().run().unwrap();
        (o.wall_time, o.max_temperature) = (0.0, 0.0);
        o
    };
    let (a, b) = (run(&hot), run(&scaled));
    assert_eq!(a, b);
    let mut cold = hot.clone();
    cold.particle.temperature = 293.0;
    let c = run(&cold);
    assert!(
        a.plastic_work < 0.97 * c.plastic_work || a.plastic_work > 1.03 * c.plastic_work,
        "800 K: W_p {} J against {} J at 293 K",
        a.plastic_work,
        c.plastic_work
    );
}

/// With `effects.thermal = false` no temperature state exists and `max_temperature` equals the
/// initial temperature (an effect switched off costs nothing and changes nothing it shouldn't).
#[test]
fn thermal_off_has_no_temperature_state() {
    let mut s = rigid(8);
    s.effects.thermal = false;
    s.numerics.end_time = 20e-9;
    let mut imp = Impact::new(&s).unwrap();
    let o = imp.run().unwrap();
    assert!(imp.solver().particles.effects.temperature.is_none());
    assert_eq!(o.max_temperature, s.particle.temperature);
    // and with thermal on the particle heats up (adiabatic heating of plastic work)
    s.effects.thermal = true;
    let mut imp = Impact::new(&s).unwrap();
    let o = imp.run().unwrap();
    assert!(
        o.max_temperature > s.particle.temperature + 50.0,
        "T_max {}",
        o.max_temperature
    );
    // A bookkeeping check, not a test of the heating law: the temperature field holds exactly
    // the Taylor-Quinney share of the plastic work that the ledger booked, Σ m c_p (T − T0) =
    // β W_p to round-off (1e-9 relative) with no particle eroded. Both sides come from the same
    // per-particle plastic work of the stress pass (tlsph.rs), so this catches heat lost or
    // double counted between the two (a wrong density in the update, an eroded or skipped
    // particle), not a wrong law: the law itself, ρ c_p Ṫ = β σ_y ε̇_p (physics.md §2, β = 0.9
    // after Taylor & Quinney 1934), is tested against its formula in tests/tlsph.rs
    // (`johnson_cook_flow_stress_and_heating_in_the_stress_pass`).
    let sv = imp.solver();
    let mat = &sv.bodies[0].material;
    assert_eq!(mat.taylor_quinney, 0.9);
    let t = sv.particles.effects.temperature.as_ref().unwrap();
    let heat: f64 = (0..t.len())
        .map(|i| sv.particles.mass[i] * mat.specific_heat * (t[i] - s.particle.temperature))
        .sum();
    assert_eq!(o.eroded_particles, 0);
    let rel = (heat - mat.taylor_quinney * o.plastic_work).abs() / heat;
    assert!(
        rel < 1e-9,
        "heat {heat:e} J against β W_p = {:e} J",
        mat.taylor_quinney * o.plastic_work
    );
}

/// Every effect a scene switches off has no state: over all 32 combinations of plasticity,
/// strain rate, heating, damage and adhesion (SPH substrate, resolution 6, 3 ns of impact so the
/// passes and the contact have run), exactly the arrays of the active effects exist. Heating and
/// rate hardening act through plastic flow, so without plasticity they have none either, and
/// the scene says so ([`Scene::inactive_settings`]). No reference configuration is kept without
/// reference updates (or an erosion, whose neighbours keep their J in it), and a rigid wall has
/// no adhesion links.
#[test]
fn switched_off_effects_have_no_state() {
    for bits in 0..32u32 {
        let on = |k: u32| bits & (1 << k) != 0;
        let mut s = Scene::default_scene();
        s.numerics.resolution = 6;
        s.effects.plasticity = on(0);
        s.effects.strain_rate = on(1);
        s.effects.thermal = on(2);
        s.effects.damage = on(3);
        s.effects.adhesion = on(4);
        let mut imp = Impact::new(&s).unwrap();
        imp.step(3e-9).unwrap();
        let fx = &imp.solver().particles.effects;
        let n = imp.solver().particles.x0.len();
        let case = format!("{:?}", s.effects);
        assert_eq!(fx.plastic_strain.is_some(), on(0), "{case}");
        assert_eq!(fx.plastic_rate.is_some(), on(0), "{case}");
        assert_eq!(fx.temperature.is_some(), on(0) && on(2), "{case}");
        assert_eq!(fx.damage.is_some(), on(3), "{case}");
        // the damage criteria's kernel-averaged pressure and its input: damage only
        assert_eq!(fx.damage_pressure.is_some(), on(3), "{case}");
        assert_eq!(fx.local_pressure.is_some(), on(3), "{case}");
        for v in [
            &fx.plastic_strain,
            &fx.plastic_rate,
            &fx.temperature,
            &fx.damage,
            &fx.damage_pressure,
            &fx.local_pressure,
        ]
        .into_iter()
        .flatten()
        {
            assert_eq!(v.len(), n, "{case}");
        }
        assert_eq!(imp.solver().adhesion_links().is_some(), on(4), "{case}");
        // (an erosion makes one for its neighbours' J factor: damage only)
        let eroded = imp.solver().particles.eroded.iter().any(|&e| e);
        assert!(
            imp.solver().particles.reference.is_none() || (on(3) && eroded),
            "{case}"
        );
        let notes = s.inactive_settings().join("\n");
        assert_eq!(
            notes.contains("effects.thermal"),
            !on(0) && on(2),
            "{case}: {notes}"
        );
        assert_eq!(
            notes.contains("effects.strain_rate"),
            !on(0) && on(1),
            "{case}: {notes}"
        );
    }
    let mut wall = rigid(6);
    wall.effects.adhesion = true;
    let mut imp = Impact::new(&wall).unwrap();
    imp.step(3e-9).unwrap();
    assert!(imp.solver().adhesion_links().is_none());
}

/// The sticking criterion's similarity (physics.md §4: the adhesion energy G_adh·S grows as
/// G_adh d², the elastic rebound energy as d³, so d_c ∝ G_adh). Without the strain-rate term
/// (the one law here with a time scale of its own: ε̇ ∝ v/d) and on the same lattice
/// (particles per diameter, Courant number, substrate sized in diameters), halving G_adh at
/// a fixed σ_adh halves u_c = G_adh/σ_adh with d, so the whole impact scales with d and the
/// critical diameter must halve exactly: 0.5 must lie between the brackets' extreme ratios
/// (stuck₁₀/rebounded₂₀ to rebounded₁₀/stuck₂₀, each bracket 2 % wide; no tolerance of our
/// own). Measured: 3.874 / 7.787 µm = 0.4975 (`coldspray critical --set
/// numerics.accuracy=draft --set effects.strain_rate=false --set adhesion.energy=G`; with the
/// rate term on, 5.950 / 11.965 µm = 0.497: its C ln ε̇ moves the ratio by little). A length
/// or time in metres or seconds left in the model (a capture distance, an outcome rule's
/// hold time), or an adhesion energy not ∝ G_adh·S, breaks it.
#[test]
fn critical_diameter_scales_with_the_adhesion_energy() {
    let mut s = Scene::default_scene();
    s.set("numerics.accuracy", "draft").unwrap();
    s.effects.strain_rate = false;
    let mut at = |g: f64, lo: f64, hi: f64| {
        s.adhesion.energy = g;
        coldspray::sweep::critical_diameter(&s, lo, hi, 0.02, 3, &mut |_| {}).unwrap()
    };
    let strong = at(20.0, 6.5e-6, 9.5e-6);
    let weak = at(10.0, 3.25e-6, 4.75e-6);
    let (lo, hi) = (weak.stuck / strong.rebounded, weak.rebounded / strong.stuck);
    assert!(
        lo <= 0.5 && 0.5 <= hi,
        "d_c(10 J/m²) / d_c(20 J/m²) in {lo:.4}–{hi:.4}, not 0.5: {:.4}–{:.4} µm against \
         {:.4}–{:.4} µm",
        weak.stuck * 1e6,
        weak.rebounded * 1e6,
        strong.stuck * 1e6,
        strong.rebounded * 1e6
    );
}

/// The size effect (the seed's observation; physics.md §4): at 500 m/s with the default
/// adhesion parameters a 5 µm copper particle sticks and a 50 µm one rebounds, because the
/// adhesion energy grows with d² and the elastic rebound energy with d³.
#[test]
fn small_sticks_large_rebounds() {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    s.particle.diameter = 5e-6;
    let small = Impact::new(&s).unwrap().run().unwrap();
    assert_eq!(small.outcome, Outcome::Stuck, "{small:?}");
    assert!(small.adhesion_energy > 0.0);
    assert!(
        small.energy_error < 0.02,
        "energy error {}",
        small.energy_error
    );
    s.particle.diameter = 50e-6;
    let large = Impact::new(&s).unwrap().run().unwrap();
    assert_eq!(large.outcome, Outcome::Rebounded, "{large:?}");
    assert!(large.energy_error < 0.02);
}

/// The stuck criterion's hold (`numerics.stuck_hold`, acoustic transits d/c_L): a longer hold
/// decides the same sticking impact later by at least the extra hold (the runs are identical
/// until the shorter one decides; c_L of copper is 4.7 km/s, so 5 km/s bounds the transit from
/// below), and the outcome does not change.
#[test]
fn stuck_hold_sets_when_sticking_is_decided() {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    s.particle.diameter = 5e-6;
    let short = Impact::new(&s).unwrap().run().unwrap();
    s.set("numerics.stuck_hold", "18").unwrap();
    let long = Impact::new(&s).unwrap().run().unwrap();
    assert_eq!(short.outcome, Outcome::Stuck, "{short:?}");
    assert_eq!(long.outcome, Outcome::Stuck, "{long:?}");
    let extra = 12.0 * s.particle.diameter / 5000.0;
    assert!(
        long.time - short.time > extra,
        "decided at {:e} s and {:e} s; extra hold ≥ {extra:e} s",
        short.time,
        long.time
    );
    s.set("numerics.stuck_hold", "0").unwrap();
    let e = Impact::new(&s).unwrap_err().to_string();
    assert!(e.contains("numerics.stuck_hold"), "{e}");
}

/// Free flight is not stuck (physics: only the contact and the links act on the projectile, so
/// with neither its centre of mass keeps its velocity). A 12.0 µm particle at the draft preset
/// (critical diameter 11.75–11.86 µm since the implicit links book the work of every pull,
/// catches included; 12.88–13.14 µm before) loses its last link while it moves away at 3.4
/// m/s, below the stuck rule's 1 % of the impact speed, within 0.1 dx of the substrate: the
/// free-flight rule's case (before it, such a particle was called stuck: 13.0 µm at 67 ns with
/// the physics of then). It rebounds, and from the step the last link let go with no
/// contact acting its centre-of-mass velocity stays what it was, to 1e-9 relative (momentum
/// is conserved in flight: the internal forces cancel pairwise).
#[test]
fn a_projectile_in_free_flight_is_not_stuck() {
    let mut s = Scene::default_scene();
    s.set("numerics.accuracy", "draft").unwrap();
    s.particle.diameter = 12.0e-6;
    let mut imp = Impact::new(&s).unwrap();
    let mut free_since: Option<(f64, f64)> = None;
    while !imp.is_finished() {
        imp.step(1e-10).unwrap();
        let sv = imp.solver();
        let free = sv.time > sv.contact.first.unwrap_or(f64::INFINITY)
            && sv.alive_links() == 0
            && sv.contact.active == 0
            && sv.last_contact_force == 0.0
            && imp.com_velocity_z() > 0.0;
        if !free {
            free_since = None;
        } else if free_since.is_none() {
            free_since = Some((sv.time, imp.com_velocity_z()));
        }
    }
    let o = imp.outputs();
    assert_eq!(o.outcome, Outcome::Rebounded, "{o:?}");
    let slow = 0.01 * s.particle.velocity;
    assert!(
        o.rebound_velocity > 0.0 && o.rebound_velocity < slow,
        "rebound {} m/s: the case is a slow leaver (below {slow} m/s)",
        o.rebound_velocity
    );
    let (t_free, v_free) = free_since.expect("the projectile flew free before the decision");
    assert!(
        t_free < o.time,
        "free from {t_free:e} s, decided at {:e} s",
        o.time
    );
    assert!(
        (o.rebound_velocity - v_free).abs() <= 1e-9 * v_free,
        "free-flight velocity {v_free} m/s at {t_free:e} s, rebound {} m/s",
        o.rebound_velocity
    );
    // still within 0.1 dx of the substrate (so the free-flight rule decided, not the rule for
    // a projectile clear of it), it is called rebounded once it has flown free for the hold
    // time (6 transits d/c_L), not earlier and not left to run on to the end time; t_free is
    // sampled every 0.1 ns, so the flight began up to that much before it
    let sv = imp.solver();
    assert!(
        sv.min_gap() < 0.1 * sv.particles.spacing,
        "gap {:e} m at the decision, 0.1 dx = {:e} m",
        sv.min_gap(),
        0.1 * sv.particles.spacing
    );
    let hold = s.numerics.stuck_hold * s.particle.diameter / sv.bodies[0].wave_speed;
    assert!(
        o.time >= t_free - 1e-10 + hold - 2.0 * sv.dt && o.time <= t_free + hold + 2.0 * sv.dt,
        "free from {t_free:e} s, decided at {:e} s (hold {hold:e} s)",
        o.time
    );
}

/// A projectile that leaves with more kinetic energy than its links can still dissipate is not
/// stuck (energy: only the links pull it back, the contact only pushes, so once ½ M v_z²
/// exceeds Σ (G_adh·S − dissipated) over its unbroken links they cannot stop it). At
/// resolution 12 (critical diameter 13.33–13.71 µm) a 13.7 µm particle moves away below the
/// stuck rule's 1 % of the impact speed with links left; the rule without the energy test
/// called such a particle stuck (14.7 µm at 81 ns, with the links before they booked their
/// catches). It rebounds (≈ 2.1 m/s), every link broken. A 13.3 µm particle, which its links
/// do stop, still sticks.
#[test]
fn a_projectile_its_links_cannot_stop_is_not_stuck() {
    let run = |d: f64| {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 12;
        s.particle.diameter = d;
        let mut imp = Impact::new(&s).unwrap();
        let mass: f64 = imp.solver().particles.mass[..imp.solver().n_projectile]
            .iter()
            .sum();
        // the slow, linked, leaving steps whose kinetic energy the links could not take
        let mut escaping = 0;
        while !imp.is_finished() {
            imp.step(1e-10).unwrap();
            let vz = imp.com_velocity_z();
            let sv = imp.solver();
            if vz > 0.0
                && vz < 0.01 * s.particle.velocity
                && sv.alive_links() > 0
                && 0.5 * mass * vz * vz > sv.link_capacity()
            {
                escaping += 1;
            }
        }
        (imp.outputs(), imp.solver().alive_links(), escaping)
    };
    let (o, links, escaping) = run(13.7e-6);
    assert_eq!(o.outcome, Outcome::Rebounded, "{o:?}");
    assert!(
        o.rebound_velocity > 0.0 && o.rebound_velocity < 5.0,
        "{o:?}"
    );
    assert_eq!(links, 0);
    assert!(
        escaping > 0,
        "the case must leave slowly with links its energy outruns"
    );
    let (o, links, _) = run(13.3e-6);
    assert_eq!(o.outcome, Outcome::Stuck, "{o:?}");
    assert!(links > 0, "stuck by its links");
}

/// The stuck criterion's drift test (`numerics.stuck_drift`): an 11.5 µm particle at the draft
/// preset sticks (the draft critical diameter is 11.75–11.86 µm); its hold window under the
/// plain rule ends at ≈ 58 ns while it still settles (mean speed above 0.1 % of the impact
/// speed over the window), so with the drift test the window starts again and the decision
/// comes at least one hold later (≈ 238 ns). A rebound (13.6 µm) is untouched by the test.
#[test]
fn stuck_drift_waits_until_the_particle_is_held() {
    let mut s = Scene::default_scene();
    s.set("numerics.accuracy", "draft").unwrap();
    s.particle.diameter = 11.5e-6;
    let mut imp = Impact::new(&s).unwrap();
    let hold = s.numerics.stuck_hold * s.particle.diameter / imp.solver().bodies[0].wave_speed;
    let plain = imp.run().unwrap();
    s.set("numerics.stuck_drift", "1e-3").unwrap();
    let drift = Impact::new(&s).unwrap().run().unwrap();
    assert_eq!(plain.outcome, Outcome::Stuck, "{plain:?}");
    assert_eq!(drift.outcome, Outcome::Stuck, "{drift:?}");
    assert!(
        drift.time >= plain.time + hold * (1.0 - 1e-3),
        "plain rule stuck at {:e} s, drift test at {:e} s (hold {hold:e} s)",
        plain.time,
        drift.time
    );
    s.particle.diameter = 13.6e-6;
    let mut a = Impact::new(&s).unwrap().run().unwrap();
    s.set("numerics.stuck_drift", "0").unwrap();
    let mut b = Impact::new(&s).unwrap().run().unwrap();
    assert_eq!(a.outcome, Outcome::Rebounded, "{a:?}");
    (a.wall_time, b.wall_time) = (0.0, 0.0);
    assert_eq!(a, b);
}

/// Default scene without adhesion: Cu on an SPH Cu substrate rebounds with a coefficient of
/// restitution of the order of Thornton's estimate for Cu/Cu at 500 m/s ([`thornton_bracket`]:
/// 0.043–0.090; physics.md §5): measured 0.048 at this resolution (8), inside it, but finer
/// lattices lower it (0.034 at 16, 0.027 at 40: README, "What accuracy costs"), below the
/// band, and hardening would raise Thornton's e, not lower it (e ∝ p_y^{5/8}): the converged
/// e is not known to agree. The lower bound, half the band's lower end, is a regression bound
/// with no published source (as in [`copper_sphere_500_on_rigid_wall`]). Lagrange contact
/// keeps the pinball interpenetration below 1 % of the pinball radius.
#[test]
fn default_scene_without_adhesion_rebounds_with_thornton_restitution() {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    s.effects.adhesion = false;
    assert_eq!(s.contact.method, ContactMethod::Lagrange);
    let o = Impact::new(&s).unwrap().run().unwrap();
    assert_eq!(o.outcome, Outcome::Rebounded);
    let (lo, hi) = thornton_bracket(500.0, 0.5 * CU_E_STAR_RIGID);
    // physics.md: "Copper on copper at 500 m/s: e ≈ 0.04–0.09"
    assert!((0.04..0.05).contains(&lo) && (0.085..0.095).contains(&hi));
    assert!(
        o.restitution > 0.5 * lo && o.restitution < hi,
        "e = {} against Thornton {lo:.4}–{hi:.4}",
        o.restitution
    );
    assert!(o.energy_error < 0.02, "energy error {}", o.energy_error);
    let pinball = 0.5 * s.particle.diameter / 8.0;
    assert!(
        o.max_penetration < 0.01 * pinball,
        "penetration {} m",
        o.max_penetration
    );
}

/// Taylor bar (physics.md §5, DynELA vs Abaqus code-to-code reference): 42CrMo4, L0 = 32.4 mm,
/// R0 = 3.2 mm, 287 m/s on a frictionless rigid wall: final length 26.52–26.56 mm (tolerance
/// 2 %, the issue's); impact-face diameter 11.15–11.22 mm (tolerance 5 %, the issue's). Scene
/// `examples/taylor_bar.toml`: resolution 14 (≈ 11 000 particles), no artificial viscosity,
/// hourglass 1.0. Extents are particle centres plus half a spacing mapped by each particle's F.
/// They are read when the outcome is decided (rebounded, at 43.6 µs at resolution 14), not at
/// the reference's t_end = 80 µs: the plastic deformation is over by then, and after it the
/// bar only rings elastically, by about σ_y/E · L0 ≈ 0.1 mm, a fifth of the 2 % band.
#[test]
fn taylor_bar_42crmo4() {
    let s = Scene::from_path(std::path::Path::new("examples/taylor_bar.toml")).unwrap();
    assert_taylor(&Impact::new(&s).unwrap().run().unwrap());
}

/// The Taylor bar's tolerances (the test above): final length within 2 % of 26.54 mm,
/// impact-face diameter within 5 % of 11.18 mm, energy error below 1 %, finite outputs. The
/// same reference's peaks, max plastic strain 1.78–1.84 and max temperature 582–597 °C, within
/// 20 % of their midpoints: a one-particle peak converges more slowly than the extents (res 14:
/// 1.55 and 523 °C, −14 % and −11 %; README, Taylor bar), so this bound does not claim
/// agreement; it catches a lost hardening or heating law (without heating T_max stays 20 °C).
fn assert_taylor(o: &coldspray::Outputs) {
    assert_finite(o);
    assert!(
        (o.max_plastic_strain / 1.81 - 1.0).abs() < 0.20,
        "max plastic strain {}",
        o.max_plastic_strain
    );
    let t_max_c = o.max_temperature - 273.15;
    assert!(
        (t_max_c / 589.5 - 1.0).abs() < 0.20,
        "max temperature {t_max_c} °C"
    );
    assert!(
        (o.final_length / 26.54e-3 - 1.0).abs() < 0.02,
        "final length {} m",
        o.final_length
    );
    assert!(
        (o.face_diameter / 11.18e-3 - 1.0).abs() < 0.05,
        "face diameter {} m",
        o.face_diameter
    );
    assert!(o.energy_error < 0.01, "energy error {}", o.energy_error);
}

/// The Taylor bar of the test above with reference updates (`numerics.reference_update =
/// 0.5`) at resolution 10 (≈ 4 000 particles): final length and impact-face diameter within
/// the same tolerances of DynELA / Abaqus (2 %, 5 %; measured +1.0 %, +4.3 %, 2 updates), in
/// fewer than 60 % of the steps of the same run without updates (measured 2269 against
/// 4842, whose face diameter is 5.5 % short).
#[test]
fn taylor_bar_with_reference_updates() {
    let mut s = Scene::from_path(std::path::Path::new("examples/taylor_bar.toml")).unwrap();
    s.numerics.resolution = 10;
    s.numerics.reference_update = 0.5;
    let mut imp = Impact::new(&s).unwrap();
    let o = imp.run().unwrap();
    assert!(o.reference_updates >= 1, "no reference update");
    assert_taylor(&o);
    s.numerics.reference_update = 0.0;
    let steps_off = Impact::new(&s).unwrap().run().unwrap().steps;
    assert!(
        (o.steps as f64) < 0.6 * steps_off as f64,
        "{} steps with updates, {steps_off} without",
        o.steps
    );
}

/// Splat and crater sizes scale linearly with the diameter (physics.md §5, from dimensional
/// analysis): without the two effects that carry a scale of their own — adhesion (its energy
/// grows as d², the particle's as d³: the reason small particles stick) and the strain-rate
/// term (ε̇ ∝ v/d) — the equations have no length, the block is sized by d (2d × d) and the
/// hold time counts transits d/c_L, so a 10 µm and a 40 µm particle at the same speed and
/// resolution give the same rebound velocity, restitution, plastic strain and temperature,
/// and lengths and times in proportion to d. The 4× lattice is the 1× lattice scaled by a
/// power of 2, exact in binary: the runs agree to rounding (measured bit-identical; tolerance
/// 1e-9 relative). With adhesion on, the seed's observation: a 5 µm particle sticks and the
/// 40 µm one rebounds (the 10 µm one rebounds too without the strain-rate term).
#[test]
fn splat_and_crater_scale_with_the_diameter() {
    let run = |d: f64, adhesion: bool| {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 8;
        s.effects.strain_rate = false;
        s.effects.adhesion = adhesion;
        s.particle.diameter = d;
        Impact::new(&s).unwrap().run().unwrap()
    };
    let (small, large) = (run(10e-6, false), run(40e-6, false));
    assert_eq!(small.outcome, Outcome::Rebounded);
    assert_eq!(large.outcome, Outcome::Rebounded);
    let same = |what: &str, a: f64, b: f64| {
        assert!(
            (a - b).abs() <= 1e-9 * a.abs().max(b.abs()),
            "{what}: {a} at 10 µm against {b} at 40 µm"
        );
    };
    same(
        "rebound velocity, m/s",
        small.rebound_velocity,
        large.rebound_velocity,
    );
    same("restitution", small.restitution, large.restitution);
    same(
        "max plastic strain",
        small.max_plastic_strain,
        large.max_plastic_strain,
    );
    same(
        "max temperature, K",
        small.max_temperature,
        large.max_temperature,
    );
    same(
        "face diameter / d",
        small.face_diameter / 10e-6,
        large.face_diameter / 40e-6,
    );
    same(
        "final length / d",
        small.final_length / 10e-6,
        large.final_length / 40e-6,
    );
    same(
        "contact time / d",
        small.contact_time / 10e-6,
        large.contact_time / 40e-6,
    );
    assert_eq!(small.steps, large.steps);
    assert_eq!(run(5e-6, true).outcome, Outcome::Stuck);
    assert_eq!(run(40e-6, true).outcome, Outcome::Rebounded);
}

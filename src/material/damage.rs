//! Damage models: Johnson-Cook failure strain, Lemaitre ductile damage, brittle (physics.md §2).
//!
//! Every function here returns a finite value in its documented range for any input (NaN and
//! infinite arguments included), so a damage update can never inject a NaN into the solver.

// `!(x > 0.0)` is deliberate throughout: unlike `x <= 0.0` it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::{Deserialize, Serialize};

/// Johnson-Cook failure strain ε_f = [D1 + D2 exp(D3 σ*)][1 + D4 ln ε̇*][1 + D5 T*].
///
/// Johnson & Cook, "Fracture characteristics of three metals subjected to various strains,
/// strain rates, temperatures and pressures", Eng. Fract. Mech. 21:31, 1985.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JohnsonCookDamage {
    /// D1 (dimensionless).
    pub d1: f64,
    /// D2 (dimensionless).
    pub d2: f64,
    /// D3 (dimensionless), multiplies the triaxiality σ*.
    pub d3: f64,
    /// D4 (dimensionless), strain-rate term.
    pub d4: f64,
    /// D5 (dimensionless), temperature term.
    pub d5: f64,
}

/// Lemaitre ductile damage: Ḋ = (Y/S)^s ṗ for p > p_D, failure at D = D_c.
///
/// Lemaitre, "A Course on Damage Mechanics", Springer 1992, §7.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LemaitreDamage {
    /// Damage strength S, Pa.
    pub strength: f64,
    /// Exponent s (dimensionless).
    pub exponent: f64,
    /// Damage threshold plastic strain p_D (dimensionless).
    pub threshold: f64,
    /// Critical damage D_c (dimensionless).
    pub critical: f64,
}

/// Brittle damage driven by the maximum principal tensile stress.
///
/// Rankine criterion with exponential crack-band softening (Bažant & Oh, "Crack band theory for
/// fracture of concrete", Mater. Struct. 16:155, 1983).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrittleDamage {
    /// Tensile strength σ_t, Pa: damage starts when the largest principal stress exceeds it.
    pub tensile_strength: f64,
    /// Fracture energy G_f, J/m² (softening length scale).
    pub fracture_energy: f64,
}

/// Smallest Johnson-Cook failure strain returned (dimensionless): keeps D += Δε/ε_f finite when
/// a parameter set extrapolates ε_f to ≤ 0 (e.g. negative D1 at high triaxiality).
pub const MIN_FAILURE_STRAIN: f64 = 1.0e-4;
/// Crack-closure parameter h of the Lemaitre model (dimensionless): under hydrostatic
/// compression (σ_H < 0) micro-cracks close and the hydrostatic part of the energy release
/// rate Y is multiplied by h (Lemaitre & Desmorat, "Engineering Damage Mechanics", Springer
/// 2005, §1.4.3: h ≈ 0.2 for most metals). Without it the GPa impact pressures would damage
/// compressed material faster than sheared material.
pub const LEMAITRE_CRACK_CLOSURE: f64 = 0.2;
/// Lowest stress triaxiality σ_H/σ_eq at which ductile damage grows: below −1/3 no void growth
/// (Bao & Wierzbicki, "On the cut-off value of negative triaxiality for fracture", Eng. Fract.
/// Mech. 72:1049, 2005). Applied to the Lemaitre model.
pub const TRIAXIALITY_CUTOFF: f64 = -1.0 / 3.0;
/// Residual stress fraction at which a brittle crack band counts as fully open: once the
/// softened stress σ_t exp(−(ε1 − ε0)/ε_f) falls below this fraction of σ_t, D jumps to 1
/// (the particle has failed; the last 1 % of G_f is released at once).
pub const BRITTLE_RESIDUAL: f64 = 0.01;
/// Triaxiality range used by [`JohnsonCookDamage::failure_strain`]: σ* is clamped to
/// [−TRIAXIALITY_LIMIT, TRIAXIALITY_LIMIT] (pure hydrostatic states have σ* = ±∞).
pub const TRIAXIALITY_LIMIT: f64 = 10.0;

impl JohnsonCookDamage {
    /// Failure strain ε_f (dimensionless, ≥ [`MIN_FAILURE_STRAIN`], finite) for stress
    /// triaxiality σ* = σ_mean/σ_eq (tension positive; clamped to ±[`TRIAXIALITY_LIMIT`], NaN
    /// → 0), normalised plastic strain rate ε̇* = ε̇_p/ε̇0 (ln ε̇* floored at 0, i.e. ε̇* ≥ 1) and
    /// homologous temperature T* (clamped to [0, 1], NaN → 0).
    #[inline]
    pub fn failure_strain(&self, triaxiality: f64, rate_star: f64, t_star: f64) -> f64 {
        let sx = if triaxiality.is_nan() {
            0.0
        } else {
            triaxiality.clamp(-TRIAXIALITY_LIMIT, TRIAXIALITY_LIMIT)
        };
        let ln_rate = if rate_star > 1.0 {
            rate_star.min(f64::MAX).ln()
        } else {
            0.0
        };
        let ts = if t_star > 0.0 { t_star.min(1.0) } else { 0.0 };
        let ef = (self.d1 + self.d2 * (self.d3 * sx).exp())
            * (1.0 + self.d4 * ln_rate)
            * (1.0 + self.d5 * ts);
        if ef.is_nan() {
            MIN_FAILURE_STRAIN
        } else {
            ef.clamp(MIN_FAILURE_STRAIN, f64::MAX)
        }
    }

    /// Damage increment ΔD = Δε_p/ε_f of a plastic strain increment `delta_eps_p`
    /// (dimensionless), in [0, 1]; arguments as in [`Self::failure_strain`].
    #[inline]
    pub fn increment(
        &self,
        delta_eps_p: f64,
        triaxiality: f64,
        rate_star: f64,
        t_star: f64,
    ) -> f64 {
        if !(delta_eps_p > 0.0) {
            return 0.0;
        }
        (delta_eps_p / self.failure_strain(triaxiality, rate_star, t_star)).min(1.0)
    }
}

impl LemaitreDamage {
    /// Model default (not measured): s = 1, p_D = 0.3, D_c = 0.5 and S = 4 Y_ref, where
    /// Y_ref = σ_ref² R_ν/(2E) is the energy release rate of uniaxial tension (σ_H/σ_eq = 1/3) at
    /// `reference_stress` σ_ref (Pa; the library uses the JC flow stress at ε_p = 1, A + B).
    /// Under uniaxial tension at σ_ref this fails at p ≈ p_D + D_c S/Y_ref = 2.3, the order of
    /// the Johnson-Cook failure strain of OFHC Cu at σ* = 1/3.
    pub fn model_default(youngs: f64, poisson: f64, reference_stress: f64) -> Self {
        let r_nu = (2.0 / 3.0) * (1.0 + poisson) + (1.0 - 2.0 * poisson) / 3.0;
        let y_ref = reference_stress * reference_stress * r_nu / (2.0 * youngs);
        LemaitreDamage {
            strength: 4.0 * y_ref,
            exponent: 1.0,
            threshold: 0.3,
            critical: 0.5,
        }
    }

    /// Damage increment ΔD (dimensionless, in [0, 1 − d]) of a plastic increment.
    ///
    /// Energy density release rate Y = σ_eq² R_ν/(2E(1 − D)²) with
    /// R_ν = (2/3)(1 + ν) + 3(1 − 2ν)(σ_H/σ_eq)² (ν Poisson's ratio), written without the
    /// division by σ_eq: Y = [(2/3)(1 + ν) σ_eq² + 3(1 − 2ν) σ_H²]/(2E(1 − D)²);
    /// ΔD = (Y/S)^s Δp_eff with Δp_eff the part of the increment beyond the threshold p_D.
    /// Under compression (σ_H < 0) the hydrostatic term is multiplied by the crack-closure
    /// parameter [`LEMAITRE_CRACK_CLOSURE`], and no damage grows below the triaxiality
    /// [`TRIAXIALITY_CUTOFF`] (σ_H < −q_eff/3). The material fails at D ≥ D_c
    /// ([`Self::has_failed`]).
    ///
    /// Arguments: `youngs` E (Pa), `poisson` ν, `q_eff` von Mises stress and `sigma_h`
    /// hydrostatic stress (Pa, tension positive) of the **effective (undamaged)** stress
    /// σ̃ = σ/(1 − D), i.e. the stress of the undamaged material that the return map computes;
    /// then σ_eq/(1 − D) = q_eff and Y = q_eff² R_ν/(2E). `p` is the accumulated plastic strain
    /// at the **end** of the increment (including `delta_p`), `delta_p` the increment, `d` the
    /// current damage (only used to keep D + ΔD ≤ 1). If you hold the nominal (damaged) stress,
    /// divide it by (1 − d) first.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn increment(
        &self,
        youngs: f64,
        poisson: f64,
        q_eff: f64,
        sigma_h: f64,
        p: f64,
        delta_p: f64,
        d: f64,
    ) -> f64 {
        if !(delta_p > 0.0) || !(youngs > 0.0) || !(self.strength > 0.0) {
            return 0.0;
        }
        // Part of [p − Δp, p] above the threshold p_D.
        let dp_eff = delta_p.min(p - self.threshold);
        if !(dp_eff > 0.0) {
            return 0.0;
        }
        let room = if d.is_nan() {
            1.0
        } else {
            (1.0 - d).clamp(0.0, 1.0)
        };
        if sigma_h < TRIAXIALITY_CUTOFF * q_eff {
            // below the cut-off triaxiality voids do not grow
            return 0.0;
        }
        let closure = if sigma_h < 0.0 {
            LEMAITRE_CRACK_CLOSURE
        } else {
            1.0
        };
        let y = ((2.0 / 3.0) * (1.0 + poisson) * q_eff * q_eff
            + closure * 3.0 * (1.0 - 2.0 * poisson) * sigma_h * sigma_h)
            / (2.0 * youngs);
        let inc = (y / self.strength).powf(self.exponent) * dp_eff;
        if inc.is_nan() {
            0.0
        } else {
            inc.clamp(0.0, room)
        }
    }
}

impl LemaitreDamage {
    /// True once the damage `d` reached the critical value D_c (crack initiation: the material
    /// point carries no stress any more). A NaN damage counts as failed.
    #[inline]
    pub fn has_failed(&self, d: f64) -> bool {
        !(d < self.critical)
    }
}

impl BrittleDamage {
    /// Model default (not measured): σ_t = 2 σ_ref (`reference_stress`, Pa; the library uses
    /// A + B), the order of measured spall strengths of ductile metals (1–4 GPa), and
    /// G_f = 1e4 J/m², the order of K_IC²/E of structural alloys (Al 6061, 4340, Ti-6Al-4V).
    pub fn model_default(reference_stress: f64) -> Self {
        BrittleDamage {
            tensile_strength: 2.0 * reference_stress,
            fracture_energy: 1.0e4,
        }
    }

    /// Softening strain scale ε_f (dimensionless) of the exponential crack-band law for a band
    /// (particle) width `char_length` h (m): chosen so that the energy dissipated per unit volume,
    /// ∫σ dε = σ_t ε0/2 + σ_t ε_f, equals G_f/h, i.e. ε_f = G_f/(σ_t h) − ε0/2. If the band is
    /// too wide for that (snap-back), ε_f is floored at 1e-3 ε0 (brittle drop).
    #[inline]
    pub fn softening_strain(&self, youngs: f64, char_length: f64) -> f64 {
        let eps0 = self.tensile_strength / youngs;
        let ef = self.fracture_energy / (self.tensile_strength * char_length) - 0.5 * eps0;
        ef.max(1e-3 * eps0)
    }

    /// Target damage D in [0, 1] for the Rankine equivalent strain `equivalent_strain`
    /// ε1 = ⟨σ̄1⟩/E (dimensionless; σ̄1 the largest principal value of the undamaged stress, so
    /// in uniaxial tension the elastic strain), Young's modulus `youngs` (Pa) and band width
    /// `char_length` h (m, usually the particle spacing). Rankine onset ε0 = σ_t/E, i.e.
    /// σ̄1 = σ_t; D = 0 for ε1 ≤ ε0, else
    /// D = 1 − (ε0/ε1) exp(−(ε1 − ε0)/ε_f) with ε_f from [`Self::softening_strain`], so the
    /// stress (1 − D) E ε1 = σ_t exp(−(ε1 − ε0)/ε_f) softens exponentially. Monotone in ε1;
    /// the caller keeps the maximum over time (no healing). Once the softened stress is below
    /// [`BRITTLE_RESIDUAL`] σ_t, i.e. ε1 ≥ ε0 + ε_f ln(1/[`BRITTLE_RESIDUAL`]), D = 1 (failed).
    /// Invalid parameters give 0.
    #[inline]
    pub fn damage(&self, equivalent_strain: f64, youngs: f64, char_length: f64) -> f64 {
        if !(youngs > 0.0) || !(self.tensile_strength > 0.0) || !(self.fracture_energy >= 0.0) {
            return 0.0;
        }
        let eps0 = self.tensile_strength / youngs;
        let e1 = equivalent_strain;
        if !(e1 > eps0) {
            return 0.0;
        }
        let h = if char_length > 0.0 {
            char_length
        } else {
            f64::MIN_POSITIVE
        };
        let ef = self.softening_strain(youngs, h);
        if (e1 - eps0) / ef >= -BRITTLE_RESIDUAL.ln() {
            return 1.0;
        }
        let d = 1.0 - (eps0 / e1) * (-(e1 - eps0) / ef).exp();
        if d.is_nan() {
            0.0
        } else {
            d.clamp(0.0, 1.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::library_material;

    #[test]
    fn jc_failure_strain_copper_uniaxial_tension() {
        // Johnson-Cook failure strain of OFHC Cu (D1..D5 = 0.54, 4.89, −3.03, 0.014, 1.12,
        // physics.md §2 / Johnson & Cook 1985) at σ* = 1/3, ε̇* = 1, T* = 0:
        // ε_f = 0.54 + 4.89 exp(−1.01) = 2.321030810104749 (evaluated independently).
        // Tolerance 1e-12 relative. Also the rate and temperature factors and the increment.
        let dm = library_material("Cu-OFHC").unwrap().jc_damage;
        let ef = dm.failure_strain(1.0 / 3.0, 1.0, 0.0);
        assert!((ef - 2.321030810104749).abs() <= 1e-12 * ef, "{ef}");
        // ε̇* < 1 is floored to ln 1 = 0.
        assert_eq!(dm.failure_strain(1.0 / 3.0, 1e-3, 0.0), ef);
        let ef2 = dm.failure_strain(1.0 / 3.0, 1e4, 0.5);
        let expect = ef * (1.0 + 0.014 * 1e4f64.ln()) * (1.0 + 1.12 * 0.5);
        assert!((ef2 - expect).abs() <= 1e-12 * expect);
        let inc = dm.increment(0.01, 1.0 / 3.0, 1.0, 0.0);
        assert!((inc - 0.01 / ef).abs() <= 1e-15);
    }

    #[test]
    fn jc_damage_finite_for_any_input() {
        // Robustness of the JC damage law: ε_f ≥ floor and finite, ΔD in [0, 1] for NaN, ±∞ and
        // extreme arguments (e.g. a pure hydrostatic state has σ* = ±∞), for every library set.
        let odd = [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            -1e300,
            -1.0,
            0.0,
            0.5,
            1e300,
        ];
        for name in crate::material::library_names() {
            let dm = library_material(name).unwrap().jc_damage;
            for &a in &odd {
                for &b in &odd {
                    for &c in &odd {
                        let ef = dm.failure_strain(a, b, c);
                        assert!(ef.is_finite() && ef >= MIN_FAILURE_STRAIN, "{name} {ef}");
                        for &de in &odd {
                            let inc = dm.increment(de, a, b, c);
                            assert!((0.0..=1.0).contains(&inc), "{name} {inc}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn lemaitre_zero_below_threshold_and_formula_above() {
        // Lemaitre ductile damage (Lemaitre 1992; physics.md §2): no damage while p ≤ p_D; above,
        // ΔD = (Y/S)^s Δp with Y = σ_eq² R_ν/(2E(1−D)²) and R_ν = (2/3)(1+ν) + 3(1−2ν)(σ_H/σ_eq)²
        // (ν = Poisson's ratio). Uniaxial tension σ_H/σ_eq = 1/3, Cu E = 124 GPa, ν = 0.34.
        // Tolerance 1e-12 relative.
        let lm = LemaitreDamage {
            strength: 1.0e6,
            exponent: 1.0,
            threshold: 0.2,
            critical: 0.3,
        };
        let (e, nu) = (124e9, 0.34);
        let (q, sh) = (300e6, 100e6);
        assert_eq!(lm.increment(e, nu, q, sh, 0.15, 0.01, 0.0), 0.0);
        assert_eq!(lm.increment(e, nu, q, sh, 0.2, 0.01, 0.0), 0.0);
        let r_nu = 2.0 / 3.0 * (1.0 + nu) + 3.0 * (1.0 - 2.0 * nu) / 9.0;
        let y = q * q * r_nu / (2.0 * e);
        let inc = lm.increment(e, nu, q, sh, 0.3, 0.01, 0.0);
        assert!((inc - y / 1e6 * 0.01).abs() <= 1e-12 * inc, "{inc}");
        // An increment straddling the threshold only counts the part beyond p_D.
        let part = lm.increment(e, nu, q, sh, 0.204, 0.01, 0.0);
        assert!((part - y / 1e6 * 0.004).abs() <= 1e-12 * part);
        // Nominal stress σ = (1 − D) σ̃: Y in terms of the effective stress is unchanged by D.
        let lm2 = LemaitreDamage {
            exponent: 2.0,
            ..lm
        };
        let a = lm2.increment(e, nu, q, sh, 0.3, 0.01, 0.0);
        let b = lm2.increment(e, nu, q, sh, 0.3, 0.01, 0.5);
        assert!((a - (y / 1e6).powi(2) * 0.01).abs() <= 1e-12 * a);
        assert_eq!(a, b);
        // Never more than what is left, never NaN.
        assert_eq!(lm.increment(e, nu, 1e12, 0.0, 1.0, 1.0, 0.9), 1.0 - 0.9);
        for &x in &[f64::NAN, f64::INFINITY, -f64::INFINITY] {
            let v = lm.increment(x, x, x, x, x, x, x);
            assert!((0.0..=1.0).contains(&v));
            let v = lm.increment(e, nu, x, sh, 0.5, 0.1, 0.0);
            assert!((0.0..=1.0).contains(&v));
        }
    }

    #[test]
    fn brittle_damage_bounded_monotone_and_dissipates_g_f() {
        // Crack-band exponential softening (Bažant & Oh 1983): D = 0 up to ε0 = σ_t/E, then the
        // stress (1 − D) E ε = σ_t exp(−(ε − ε0)/ε_f) decays; D stays in [0, 1], increases with
        // ε, and the energy per unit volume ∫σ dε equals G_f/h less the tail cut off at failure
        // (stress below R = 1 % of σ_t: D = 1), i.e. G_f/h − R σ_t ε_f (tolerance 1e-4,
        // trapezoid rule).
        let bd = BrittleDamage {
            tensile_strength: 300e6,
            fracture_energy: 100.0,
        };
        let (e, h) = (100e9, 1e-6);
        let eps0 = 3e-3;
        assert_eq!(bd.damage(0.5 * eps0, e, h), 0.0);
        assert_eq!(bd.damage(eps0, e, h), 0.0);
        assert_eq!(bd.damage(-1.0, e, h), 0.0);
        let mut prev = 0.0;
        let mut work = 0.0;
        let mut s_prev = 0.0;
        let n = 2_000_000;
        let e_max = 5.0;
        for i in 1..=n {
            let eps = e_max * i as f64 / n as f64;
            let d = bd.damage(eps, e, h);
            assert!((0.0..=1.0).contains(&d));
            assert!(d >= prev, "not monotone at {eps}");
            prev = d;
            let s = (1.0 - d) * e * eps;
            work += 0.5 * (s + s_prev) * (e_max / n as f64);
            s_prev = s;
        }
        let expect = 100.0 / h - BRITTLE_RESIDUAL * 300e6 * bd.softening_strain(e, h);
        assert!(
            ((work - expect) / expect).abs() < 1e-4,
            "{work} vs {expect}"
        );
        // Failed (D = 1) exactly from ε0 + ε_f ln(1/R) on.
        let ec = eps0 + bd.softening_strain(e, h) * (1.0 / BRITTLE_RESIDUAL).ln();
        assert_eq!(bd.damage(ec * (1.0 + 1e-9), e, h), 1.0);
        assert!(bd.damage(ec * (1.0 - 1e-6), e, h) < 1.0);
        // Degenerate inputs stay in range.
        for &x in &[f64::NAN, f64::INFINITY, -f64::INFINITY, 0.0, 1e300] {
            for d in [
                bd.damage(x, e, h),
                bd.damage(0.1, x, h),
                bd.damage(0.1, e, x),
            ] {
                assert!((0.0..=1.0).contains(&d), "{x} -> {d}");
            }
        }
    }

    #[test]
    fn lemaitre_crack_closure_cutoff_and_failure() {
        // Lemaitre quasi-unilateral damage (Lemaitre & Desmorat 2005 §1.4.3): under compression
        // the hydrostatic part of Y is multiplied by h = 0.2; below the triaxiality −1/3 (Bao &
        // Wierzbicki 2005) nothing grows; failure at D ≥ D_c. Tolerance 1e-12 relative.
        let lm = LemaitreDamage {
            strength: 1.0e6,
            exponent: 1.0,
            threshold: 0.0,
            critical: 0.3,
        };
        let (e, nu) = (124e9, 0.34);
        let q = 300e6;
        let sh = -90e6; // triaxiality −0.3 > −1/3
        let y =
            ((2.0 / 3.0) * (1.0 + nu) * q * q + 0.2 * 3.0 * (1.0 - 2.0 * nu) * sh * sh) / (2.0 * e);
        let inc = lm.increment(e, nu, q, sh, 0.5, 0.01, 0.0);
        assert!((inc - y / 1e6 * 0.01).abs() <= 1e-12 * inc, "{inc}");
        // The same magnitude in tension damages more.
        assert!(lm.increment(e, nu, q, -sh, 0.5, 0.01, 0.0) > inc);
        // Below the cut-off: none.
        assert_eq!(lm.increment(e, nu, q, -101e6, 0.5, 0.01, 0.0), 0.0);
        assert_eq!(lm.increment(e, nu, q, -1e10, 0.5, 0.01, 0.0), 0.0);
        assert!(!lm.has_failed(0.29));
        assert!(lm.has_failed(0.3));
        assert!(lm.has_failed(f64::NAN));
    }
}

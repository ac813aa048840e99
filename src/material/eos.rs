//! Mie-Grüneisen equation of state (physics.md §2).
//!
//! Hugoniot-referenced (Meyers, "Dynamic Behavior of Materials", 1994, §5): p = p_H(η) +
//! Γ0 (E − E_H(η)), E the internal energy per reference volume, E_H = ½ p_H η its value on the
//! Hugoniot. LS-DYNA's `*EOS_GRUNEISEN` writes the same law as p_H (1 − Γ0 η/2) + Γ0 E, which
//! needs E to hold the compression work. Here the energy the pressure sees is the heat the
//! plastic work leaves (`e`, J/m³): the compression part of E is the Hugoniot's, so the cold
//! curve is p_H itself (0.4 % above the isentrope at η = 0.06, 1.1 % at 0.1 for copper) and
//! the plastic heat adds Γ0 e. Shock heating is not modelled: the artificial viscosity's and the
//! hourglass control's dissipation does not enter e.

use serde::{Deserialize, Serialize};

/// Mie-Grüneisen parameters from the shock Hugoniot u_s = c0 + s u_p.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MieGruneisen {
    /// Bulk sound speed c0, m/s.
    pub c0: f64,
    /// Hugoniot slope s (dimensionless).
    pub s: f64,
    /// Grüneisen coefficient Γ0 (dimensionless).
    pub gamma0: f64,
}

/// Smallest allowed value of the Hugoniot denominator 1 − s η (dimensionless). The Hugoniot
/// pressure has a pole at η = 1/s; real solids never get there at cold-spray pressures
/// (Cu: η ≈ 0.15 at 30 GPa), so beyond the cap the curve is continued linearly.
pub const DENOMINATOR_FLOOR: f64 = 0.1;

impl MieGruneisen {
    /// Reference bulk modulus K0 = ρ0 c0², Pa (`rho0` in kg/m³).
    #[inline]
    pub fn bulk_modulus(&self, rho0: f64) -> f64 {
        rho0 * self.c0 * self.c0
    }

    /// Largest compression η = 1 − J evaluated with the full Hugoniot formula:
    /// 1 − s η ≥ [`DENOMINATOR_FLOOR`] (keeps the pole away), and η ≤ 1 (J ≥ 0).
    #[inline]
    pub fn compression_cap(&self) -> f64 {
        let mut cap: f64 = 1.0;
        if self.s > 0.0 {
            cap = cap.min((1.0 - DENOMINATOR_FLOOR) / self.s);
        }
        cap
    }

    /// The Hugoniot's stiffness over its value at J = 1, dp_H/dη / (ρ0 c0²) =
    /// (1 + s η)/(1 − s η)³ for compression `eta` = 1 − J ≤ the cap (held at the cap beyond,
    /// where the curve continues linearly), 1 in tension (dimensionless, ≥ 1).
    #[inline]
    pub fn stiffening(&self, eta: f64) -> f64 {
        if eta > 0.0 {
            let x = eta.min(self.compression_cap());
            let den = 1.0 - self.s * x;
            (1.0 + self.s * x) / (den * den * den)
        } else {
            1.0
        }
    }

    /// Pressure, Pa, positive in compression, for reference density `rho0` (kg/m³), volume
    /// ratio `j` = det F = V/V0 (dimensionless) and thermal energy per reference volume
    /// `thermal_energy_density` e (J/m³):
    ///
    /// - compression (η = 1 − J > 0): p = p_H + Γ0 e, the Hugoniot p_H = ρ0 c0² η/(1 − s η)²;
    /// - tension (η ≤ 0): p = ρ0 c0² η + Γ0 e.
    ///
    /// Both branches meet at J = 1 with equal value (Γ0 e) and slope (−ρ0 c0²). Beyond
    /// [`Self::compression_cap`] (J below 1 − cap, including J ≤ 0 of an inverted element) the
    /// Hugoniot part is extended linearly with its slope at the cap, so the pressure is finite for
    /// every finite input and strictly decreasing in J.
    #[inline]
    pub fn pressure(&self, rho0: f64, j: f64, thermal_energy_density: f64) -> f64 {
        let k0 = self.bulk_modulus(rho0);
        let eta = 1.0 - j;
        let thermal = self.gamma0 * thermal_energy_density;
        if eta <= 0.0 {
            return k0 * eta + thermal;
        }
        let hug = |x: f64| {
            let den = 1.0 - self.s * x;
            x / (den * den)
        };
        let cap = self.compression_cap();
        if eta <= cap {
            k0 * hug(eta) + thermal
        } else {
            k0 * (hug(cap) + self.stiffening(cap) * (eta - cap)) + thermal
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::material::{library_material, library_names};

    #[test]
    fn pressure_matches_hugoniot_formula_for_copper() {
        // Mie-Grüneisen pressure of OFHC Cu (c0 = 3940 m/s, s = 1.489, Γ0 = 2.02, ρ0 = 8960,
        // physics.md §2) at η = 0.1 without heat: the shock Hugoniot itself, p_H = ρ0 c0² η/(1 −
        // s η)² = 19.20168197 GPa (evaluated independently in double precision; equal to
        // ρ0 u_s u_p with u_p = η u_s, u_s = c0/(1 − s η), the Rankine-Hugoniot momentum jump),
        // plus Γ0 e with heat. Tolerance 1e-12. (The reduced value p_H (1 − Γ0 η/2) = 17.26 GPa,
        // right only with the compression work in e, was here before.)
        let m = library_material("Cu-OFHC").unwrap();
        let p = m.eos.pressure(8960.0, 0.9, 0.0);
        let us = 3940.0 / (1.0 - 1.489 * 0.1);
        let rankine_hugoniot = 8960.0 * us * (0.1 * us);
        assert!(
            (p - rankine_hugoniot).abs() <= 1e-12 * p,
            "{p} {rankine_hugoniot}"
        );
        assert!((p - 19201681966.35).abs() <= 1e-9 * p, "{p}");
        let p_hot = m.eos.pressure(8960.0, 0.9, 1e9);
        assert!((p_hot - p - 2.02e9).abs() <= 1e-12 * p);
        // Tension branch is linear in η with the bulk modulus ρ0 c0².
        let k0 = 8960.0 * 3940.0f64.powi(2);
        assert_eq!(m.eos.bulk_modulus(8960.0), k0);
        assert!((m.eos.pressure(8960.0, 1.01, 0.0) + 0.01 * k0).abs() <= 1e-9 * k0);
    }

    #[test]
    fn pressure_continuous_at_j1_and_monotonic() {
        // The Mie-Grüneisen compression and tension branches join at J = 1 with value Γ0 e and
        // slope dp/dJ = −ρ0 c0² (physics.md §2), and p decreases strictly with J over
        // J ∈ [−1, 3], including the linear continuation past the denominator cap, for all
        // library materials. Tolerances: value 1e-6 K0·h, slope 1e-5 relative.
        for name in library_names() {
            let m = library_material(name).unwrap();
            let (eos, rho0) = (m.eos, m.density);
            let k0 = eos.bulk_modulus(rho0);
            let e = 3.0e8;
            let p1 = eos.pressure(rho0, 1.0, e);
            assert!((p1 - eos.gamma0 * e).abs() <= 1e-9 * k0);
            let h = 1e-7;
            let left = (eos.pressure(rho0, 1.0 - h, e) - p1) / h;
            let right = (p1 - eos.pressure(rho0, 1.0 + h, e)) / h;
            assert!(((left - k0) / k0).abs() < 1e-5, "{name} left slope {left}");
            assert!(
                ((right - k0) / k0).abs() < 1e-5,
                "{name} right slope {right}"
            );
            let mut prev = f64::INFINITY;
            let n = 40_000;
            for i in 0..=n {
                let j = -1.0 + 4.0 * i as f64 / n as f64;
                let p = eos.pressure(rho0, j, e);
                assert!(p.is_finite(), "{name} J {j}");
                assert!(p < prev, "{name}: not decreasing at J = {j}");
                prev = p;
            }
            // Continuity at the cap.
            let jc = 1.0 - eos.compression_cap();
            let a = eos.pressure(rho0, jc + 1e-9, e);
            let b = eos.pressure(rho0, jc - 1e-9, e);
            assert!(
                (a - b).abs() <= 1e-6 * a.abs().max(k0),
                "{name} jump at cap"
            );
        }
    }
}

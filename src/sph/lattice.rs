//! Reference particle positions: simple cubic lattices filling a shape.
//!
//! Every particle represents one lattice cell of volume dx³. Lattice sites sit at half-integer
//! multiples of dx, so that a sphere or a cylinder is mirror-symmetric about x = 0 and y = 0.

use super::V3;

/// Sites of a sphere of diameter `d` centred at the origin, spacing `dx` (m).
pub fn sphere(d: f64, dx: f64) -> Vec<V3> {
    let r = 0.5 * d;
    let n = (d / dx).ceil() as i64 + 1;
    let mut out = Vec::new();
    for k in -n..n {
        for j in -n..n {
            for i in -n..n {
                let p = V3::new(
                    (i as f64 + 0.5) * dx,
                    (j as f64 + 0.5) * dx,
                    (k as f64 + 0.5) * dx,
                );
                if p.norm() <= r {
                    out.push(p);
                }
            }
        }
    }
    out
}

/// Moves the outermost shell of a lattice sphere (sites within one spacing of the surface)
/// radially onto the radius R − dx/2, so that the envelope of the surface pinballs (radius dx/2)
/// is the sphere itself rather than a staircase of lattice layers. Without it the lowest lattice
/// layer is a flat disk of ~√(R/dx) sites across and an impact starts as a flat punch, which
/// spoils Hertz contact at any affordable resolution. Returns the flags of the moved sites.
pub fn conform_sphere(sites: &mut [V3], d: f64, dx: f64) -> Vec<bool> {
    let r = 0.5 * d;
    let target = r - 0.5 * dx;
    sites
        .iter_mut()
        .map(|p| {
            let n = p.norm();
            if n > r - dx && n > 0.0 {
                *p *= target / n;
                true
            } else {
                false
            }
        })
        .collect()
}

/// Sites of a cylinder of diameter `d` and length `l` (m), axis z, from z = 0 upward.
pub fn cylinder(d: f64, l: f64, dx: f64) -> Vec<V3> {
    let r = 0.5 * d;
    let n = (d / dx).ceil() as i64 + 1;
    let nz = ((l / dx).round() as i64).max(1);
    let mut out = Vec::new();
    for k in 0..nz {
        for j in -n..n {
            for i in -n..n {
                let x = (i as f64 + 0.5) * dx;
                let y = (j as f64 + 0.5) * dx;
                if (x * x + y * y).sqrt() <= r {
                    out.push(V3::new(x, y, (k as f64 + 0.5) * dx));
                }
            }
        }
    }
    out
}

/// Sites of a square block of width `w` (x and y, centred on 0) and depth `depth` below z = 0.
pub fn block(w: f64, depth: f64, dx: f64) -> Vec<V3> {
    let nx = ((w / dx).round() as i64).max(1);
    let nz = ((depth / dx).round() as i64).max(1);
    let half = nx as f64 * 0.5;
    let mut out = Vec::with_capacity((nx * nx * nz) as usize);
    for k in 0..nz {
        for j in 0..nx {
            for i in 0..nx {
                out.push(V3::new(
                    (i as f64 + 0.5 - half) * dx,
                    (j as f64 + 0.5 - half) * dx,
                    -(k as f64 + 0.5) * dx,
                ));
            }
        }
    }
    out
}

/// A memory order for lattice sites: the permutation that sorts them along a Morton
/// (Z-order) curve of their lattice cells, so that particles close in space are close in
/// memory. In row order (x fastest, then y, then z) a particle's ≈ 28 neighbours reach two
/// whole z-layers either side of it, and the data a pass gathers from them spans ≈ 4 layers
/// (≈ 0.5 MiB at 7824 particles) — more than stays in a core's L2 cache beside the pair data
/// streaming through; along the Z-curve most neighbours lie in the same or an adjacent block
/// of 4³–8³ cells. Sites are binned to cells of `dx` (m) from their smallest coordinates
/// (sites moved by less than dx, like a conformed shell, keep their lattice cell or the one
/// beside it); equal keys keep their given order.
pub fn locality_order(sites: &[V3], dx: f64) -> Vec<usize> {
    let lo = sites
        .iter()
        .fold(V3::repeat(f64::INFINITY), |a, p| a.inf(p));
    // spread the low 21 bits of v to every third bit
    fn spread(v: u64) -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
        x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
        x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
        x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
        x = (x | (x << 2)) & 0x1249_2492_4924_9249;
        x
    }
    let key = |p: &V3| {
        let c = (p - lo) / dx;
        let cell = |t: f64| t.round().max(0.0) as u64;
        spread(cell(c.x)) | (spread(cell(c.y)) << 1) | (spread(cell(c.z)) << 2)
    };
    let keys: Vec<u64> = sites.iter().map(key).collect();
    let mut order: Vec<usize> = (0..sites.len()).collect();
    order.sort_by_key(|&i| keys[i]);
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lattice sphere's volume (count × dx³) approaches (π/6) d³ (within 3 % at 20 per diameter).
    #[test]
    fn sphere_volume() {
        let d = 1.0;
        let dx = d / 20.0;
        let n = sphere(d, dx).len() as f64;
        let v = std::f64::consts::PI / 6.0;
        assert!(((n * dx * dx * dx) - v).abs() / v < 0.03);
    }
    /// The Z-order is a permutation, puts the 8 sites of a 2×2×2 cell block next to each other,
    /// and brings a site's kernel neighbours (within 2.2 dx) closer in memory: on a 16×16×8
    /// block the median index distance is 240 in row order and 18 along the Z-curve.
    #[test]
    fn locality_order_is_a_permutation_of_blocks() {
        let dx = 1.0;
        let sites = block(16.0, 8.0, dx);
        let order = locality_order(&sites, dx);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..sites.len()).collect::<Vec<_>>());
        // the first 8 sites of the order span one cell in each direction
        let first: Vec<V3> = order[..8].iter().map(|&i| sites[i]).collect();
        for a in &first {
            for b in &first {
                assert!((a - b).amax() <= 1.0 + 1e-12);
            }
        }
        let mut pos = vec![0; sites.len()];
        for (k, &i) in order.iter().enumerate() {
            pos[i] = k;
        }
        let (mut row, mut z) = (Vec::new(), Vec::new());
        for i in 0..sites.len() {
            for j in 0..sites.len() {
                if i != j && (sites[i] - sites[j]).norm() < 2.2 * dx {
                    row.push(i.abs_diff(j));
                    z.push(pos[i].abs_diff(pos[j]));
                }
            }
        }
        row.sort_unstable();
        z.sort_unstable();
        let (row_med, z_med) = (row[row.len() / 2], z[z.len() / 2]);
        assert_eq!(row_med, 240);
        assert!(
            z_med <= 20,
            "median index distance along the Z-curve {z_med}"
        );
    }
}

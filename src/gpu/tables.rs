//! Host tables for one tile, computed in f64 from integer sample indices and rounded once to
//! f32, so every number the kernel reads carries a relative error of at most 2⁻²⁴.
//!
//! * Row coefficients: for row (i, j) and |kz| group g, C_g(i, j) = Σ_{t ∈ g} A_t e^{i p_t}
//!   e^{i kx_t x_i} e^{i ky_t y_j}, conjugated for terms with kz < 0 (as `cpu::eval` does). Two
//!   groups share a vec4: (re_g, im_g, re_g+1, im_g+1).
//! * z table: per group and vec4 of z samples, cos(kz z_k) then sin(kz z_k) as two vec4s.
//!
//! The kernel then needs two multiply-adds per sample and group: Re(C_g e^{i kz z}).

use rayon::prelude::*;

use super::plan::{ModelPlan, TileLayout};
use crate::grid::Domain;

fn cis(a: f64) -> (f64, f64) {
    let (s, c) = a.sin_cos();
    (c, s)
}

fn mul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

/// Fills `out` with the row coefficients of `layout`'s tile: `rows · vec4_per_row · 4` floats.
pub fn coefficients(model: &ModelPlan, domain: &Domain, layout: &TileLayout, out: &mut Vec<f32>) {
    let tile = &layout.tile;
    let (nx, ny) = (tile.size[0] as usize, tile.size[1] as usize);
    let g2 = model.coef_vec4_per_row() as usize;
    let row_len = g2 * 4;
    out.clear();
    out.resize(layout.rows as usize * row_len, 0.0);
    if g2 == 0 {
        return;
    }
    // Per term: A e^{ip} e^{i kx x_i} and e^{i ky y_j}, both conjugated when kz < 0, so that
    // their product is the term's contribution to its group.
    let terms: Vec<(usize, &super::plan::SepTerm)> = model
        .slots
        .iter()
        .flat_map(|s| s.terms.iter().map(move |t| (s.group_base + t.group, t)))
        .collect();
    let mut ax = vec![(0.0, 0.0); terms.len() * nx];
    let mut by = vec![(0.0, 0.0); terms.len() * ny];
    for (n, (_, t)) in terms.iter().enumerate() {
        let sign = if t.conj { -1.0 } else { 1.0 };
        for i in 0..nx {
            let x = domain.coord(0, tile.start[0] + i as u64);
            let (re, im) = mul((t.re, t.im), cis(t.kx * x));
            ax[n * nx + i] = (re, sign * im);
        }
        for j in 0..ny {
            let y = domain.coord(1, tile.start[1] + j as u64);
            let (re, im) = cis(t.ky * y);
            by[n * ny + j] = (re, sign * im);
        }
    }
    let groups = model.groups;
    out.par_chunks_mut(ny * row_len)
        .with_min_len((4096 / (ny * terms.len().max(1))).max(1))
        .enumerate()
        .for_each_init(
            || vec![(0.0f64, 0.0f64); groups],
            |acc, (i, layer)| {
                for (j, row) in layer.chunks_mut(row_len).enumerate() {
                    acc.iter_mut().for_each(|c| *c = (0.0, 0.0));
                    for (n, &(g, _)) in terms.iter().enumerate() {
                        let (u, v) = mul(ax[n * nx + i], by[n * ny + j]);
                        acc[g].0 += u;
                        acc[g].1 += v;
                    }
                    for (g, &(re, im)) in acc.iter().enumerate() {
                        row[2 * g] = re as f32;
                        row[2 * g + 1] = im as f32;
                    }
                }
            },
        );
}

/// Fills `out` with the z table of `layout`'s tile: `groups · ez_stride · 8` floats (at least 8).
/// Entries past the tile's last sample hold the values of the samples that would follow, so
/// the padding lanes compute finite numbers that are never stored.
pub fn z_table(model: &ModelPlan, domain: &Domain, layout: &TileLayout, out: &mut Vec<f32>) {
    let stride = layout.ez_stride as usize;
    out.clear();
    out.resize((model.groups * stride * 8).max(8), 0.0);
    let z0 = layout.tile.start[2];
    for slot in &model.slots {
        for (g, &kz) in slot.kz.iter().enumerate() {
            let base = (slot.group_base + g) * stride * 8;
            for k4 in 0..stride {
                for c in 0..4 {
                    let z = domain.coord(2, z0 + (4 * k4 + c) as u64);
                    let (cz, sz) = cis(kz * z);
                    out[base + k4 * 8 + c] = cz as f32;
                    out[base + k4 * 8 + 4 + c] = sz as f32;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::plan::{KernelConfig, ModelPlan, TileLayout};
    use super::*;
    use crate::grid::Tile;
    use crate::model::{presets, PeriodicSurface};

    fn cfg() -> KernelConfig {
        KernelConfig::lavapipe()
    }

    /// The tables, combined on the host as the kernel combines them, give the surface.
    #[test]
    fn tables_recombine_to_the_surface() {
        let surfaces: Vec<PeriodicSurface> = ["I-WP", "G", "X2"]
            .iter()
            .map(|n| {
                presets::find(n)
                    .unwrap()
                    .0
                    .surface(1)
                    .shifted([0.1, -0.3, 0.2])
                    .with_level(0.2)
            })
            .collect();
        let model = ModelPlan::new(&[2, 0, 1], &surfaces);
        let domain = Domain::new([2, 1, 1], [5, 6, 7]).unwrap();
        let tile = Tile {
            start: [1, 2, 3],
            size: [4, 3, 2],
        };
        let layout = TileLayout::new(tile, &model, &cfg()).unwrap();
        let (mut coef, mut ez) = (Vec::new(), Vec::new());
        coefficients(&model, &domain, &layout, &mut coef);
        z_table(&model, &domain, &layout, &mut ez);
        let g2 = model.coef_vec4_per_row() as usize;
        for (i, j, k) in (0..4).flat_map(|i| (0..3).flat_map(move |j| (0..2).map(move |k| (i, j, k)))) {
            let row = i * 3 + j;
            for slot in &model.slots {
                let mut v = -slot.level;
                for g in 0..slot.kz.len() {
                    let gg = slot.group_base + g;
                    let c = &coef[row * g2 * 4 + 2 * gg..];
                    let e = &ez[gg * layout.ez_stride as usize * 8 + (k / 4) * 8..];
                    v += c[0] as f64 * e[k % 4] as f64 - c[1] as f64 * e[4 + k % 4] as f64;
                }
                let r = domain.point([1 + i as u64, 2 + j as u64, 3 + k as u64]);
                let want = surfaces[slot.surface].eval(r);
                assert!(
                    (v - want).abs() < 1e-6 * surfaces[slot.surface].amplitude(),
                    "{v} vs {want}"
                );
            }
        }
    }
}

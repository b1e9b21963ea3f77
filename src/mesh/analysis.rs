//! Measurements of a model's level surface over a domain: area, the volume fraction of each
//! side, surface-to-volume ratios, and the topology of the periodic surface.
//!
//! One mesh gives everything: the solid φ ≤ level with its caps. Its wall triangles are the
//! level surface (the same table and vertices as a surface mesh); its signed volume is the
//! side's volume, exact for the polyhedron, which differs from the smooth region by the
//! linear-interpolation error, second order in h = 1/res: for G at level 0.5 (fraction
//! 0.66178 by Richardson extrapolation) the error is 8·10⁻⁴ at res 32, 2·10⁻⁴ at 64 and
//! 5·10⁻⁵ at 128. By symmetry P, D and G at level 0 come out ½ to 2·10⁻⁵ at res 32 (the
//! tests hold ½ ± 2·10⁻³). The other side's fraction is the complement. Areas converge alike
//! (G at level 0: 3.0980 at res 32, 3.0921 at 128).
//!
//! For the topology the wall is welded across the periodic boundary (vertex keys modulo the
//! domain, see [`Key::periodic`]), so the surface is a closed surface in the 3-torus:
//! χ = V − E + F, and with c connected components the total genus is c − χ/2 (g = 1 − χ/2 for
//! a connected surface). Known values per conventional cubic cell at level 0: P genus 3, D 9,
//! G 5. A coarse grid can pinch necks and change the topology; raise `res` until it stops
//! changing.
//!
//! The samples are taken once; [`Sampled::measure`] and [`level_for_fraction`] re-mesh them at
//! other levels without sampling again.

use super::curved;
use super::mc::{self, MeshCount, Scratch, Slab, TileMesh};
use super::{signed_volume, triangle_area, Key, MeshError, MeshKind, MeshOptions, Mesher, Side};
use crate::backend::{Backend, Cpu};
use crate::grid::Domain;
use crate::model::Model;
use crate::Error;
use std::collections::HashMap;
use std::sync::Arc;

/// The measurements of one level.
#[derive(Clone, Debug, PartialEq)]
pub struct Analysis {
    /// The domain measured.
    pub domain: Domain,
    /// Physical cell lengths.
    pub cell: [f64; 3],
    /// The level measured.
    pub level: f64,
    /// Area of the level surface per cell, in the cell's unit squared.
    pub area_per_cell: f64,
    /// Volume fraction of the side φ ≤ level.
    pub fraction_below: f64,
    /// Volume fraction of the side φ ≥ level: `1 − fraction_below`.
    pub fraction_above: f64,
    /// Surface area per unit volume of the domain (the cell's unit⁻¹).
    pub specific_area: f64,
    /// Area over the volume of φ ≤ level.
    pub area_to_volume_below: f64,
    /// Area over the volume of φ ≥ level.
    pub area_to_volume_above: f64,
    /// The topology of the surface with opposite faces identified; `None` for a field that is
    /// not periodic over the domain.
    pub topology: Option<Topology>,
}

/// The combinatorics of the welded periodic surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topology {
    /// V: vertices after welding.
    pub vertices: u64,
    /// E: distinct edges.
    pub edges: u64,
    /// F: triangles.
    pub faces: u64,
    /// χ = V − E + F.
    pub euler: i64,
    /// Connected components.
    pub components: u64,
    /// Total genus, components − χ/2 (= 1 − χ/2 when connected).
    pub genus: i64,
    /// Whether every edge lies in exactly two triangles (a closed surface on the torus).
    pub closed: bool,
}

/// A check of a mesh's exact size before it is allocated (see [`Sampled::with_check`]).
pub type CountCheck = Box<dyn Fn(MeshCount) -> Result<(), crate::budget::BudgetError> + Send + Sync>;

/// A model sampled once over a domain, to be measured at any level.
pub struct Sampled {
    mesher: Mesher,
    model: Model,
    values: Vec<f32>,
    periodic: bool,
    check: Option<CountCheck>,
}

impl Sampled {
    /// Samples `model` over `domain` (all `(shape + 1)³` lattice points at once) on the CPU
    /// reference backend.
    ///
    /// # Errors
    /// What [`Mesher::new`] rejects, sampling errors, and [`Error::NonFinite`] when a sample
    /// is ±∞ or NaN (volumes and areas would be meaningless).
    pub fn new(model: &Model, domain: Domain) -> Result<Self, Error> {
        Sampled::on(model, domain, Arc::new(Cpu))
    }

    /// As [`new`](Self::new), with the samples and the volumes of
    /// [`fraction_below`](Self::fraction_below) computed by `backend` (areas, curvatures and
    /// topology are measured on the host from the samples, whatever the backend).
    ///
    /// # Errors
    /// As [`new`](Self::new), and the backend's own errors.
    pub fn on(model: &Model, domain: Domain, backend: Arc<dyn Backend>) -> Result<Self, Error> {
        let mut options = MeshOptions::new(MeshKind::Solid(Side::Below));
        options.normals = false;
        options.keys = true;
        let mesher = Mesher::new(model, domain, options)?.on(backend)?;
        let values = mesher.sample(0, domain.shape()[0] as usize + 1)?;
        let count = crate::stream::count_non_finite(&values);
        if count > 0 {
            return Err(Error::NonFinite {
                count,
                total: values.len() as u64,
            });
        }
        Ok(Sampled {
            mesher,
            model: model.clone(),
            values,
            periodic: super::sample::is_periodic(model),
            check: None,
        })
    }

    /// These samples, with the volumes of [`fraction_below`](Self::fraction_below) (and so
    /// the bisection of [`level_for_fraction`](Self::level_for_fraction)) summed by `backend`
    /// from now on: one set of samples measured on two backends.
    ///
    /// # Errors
    /// The backend's own errors.
    pub fn with_backend(mut self, backend: Arc<dyn Backend>) -> Result<Self, Error> {
        self.mesher = self.mesher.on(backend)?;
        Ok(self)
    }

    /// Checks the exact size of every mesh made on the host ([`measure`](Self::measure),
    /// [`fraction_below`](Self::fraction_below)) before it is allocated: `check` is told the
    /// counts of the classify pass, and an error from it is returned instead of the mesh.
    pub fn with_check(mut self, check: CountCheck) -> Self {
        self.check = Some(check);
        self
    }

    fn extract(&self, level: f64, keys: bool, out: &mut TileMesh) -> Result<(), Error> {
        if !level.is_finite() {
            return Err(MeshError::Level { got: level }.into());
        }
        let mut params = self.mesher.params();
        params.level = level;
        params.keys = keys;
        let slab = Slab {
            values: &self.values,
            x0: 0,
            planes: self.mesher.domain().shape()[0] as usize + 1,
        };
        let mut check = |m: MeshCount| self.check.as_ref().map_or(Ok(()), |c| c(m));
        mc::extract_checked(&slab, &params, None, &mut Scratch::default(), out, &mut check)?;
        Ok(())
    }

    fn box_volume(&self) -> f64 {
        let d = self.mesher.domain();
        let c = self.mesher.params().cell;
        (0..3).map(|a| d.cells[a] as f64 * c[a]).product()
    }

    /// The volume fraction of φ ≤ level, its volume summed by the backend
    /// ([`Backend::volume`]): on a GPU engine, where the triangles are made.
    ///
    /// # Errors
    /// [`MeshError::Level`] for a level that is not finite; the backend's errors.
    pub fn fraction_below(&self, level: f64) -> Result<f64, Error> {
        if !level.is_finite() {
            return Err(MeshError::Level { got: level }.into());
        }
        let mut params = self.mesher.params();
        params.level = level;
        params.keys = false;
        let mut check = |m: MeshCount| self.check.as_ref().map_or(Ok(()), |c| c(m));
        let v = self.mesher.backend().volume(&self.values, &params, &mut check)?;
        Ok(v / self.box_volume())
    }

    /// Everything at `level`.
    ///
    /// # Errors
    /// [`MeshError::Level`] for a level that is not finite, [`MeshError::NoCrossing`] for one
    /// outside the samples' range (there is no surface to measure).
    pub fn measure(&self, level: f64) -> Result<Analysis, Error> {
        Ok(self.measure_walls(level, &self.walls(level)?))
    }

    /// Area, mean curvature and the Gauss–Bonnet integral of the smooth surface at `level`,
    /// with the surface's mesh as the parameter domain of the quadrature ([`curved`]). Totals
    /// over the domain, in the cell's units.
    ///
    /// # Errors
    /// As [`measure`](Self::measure), and [`curved::CurvedError`] for a surface that is not
    /// smooth.
    pub fn smooth(&self, level: f64, rule: curved::Rule) -> Result<curved::SurfaceIntegrals, Error> {
        self.smooth_walls(level, &self.walls(level)?, rule)
    }

    /// [`measure`](Self::measure) and [`smooth`](Self::smooth) from one mesh of the level.
    ///
    /// # Errors
    /// As [`measure`](Self::measure); the smooth surface's own errors come in the pair.
    #[allow(clippy::type_complexity)]
    pub fn measure_and_smooth(
        &self,
        level: f64,
        rule: curved::Rule,
    ) -> Result<(Analysis, Result<curved::SurfaceIntegrals, Error>), Error> {
        let walls = self.walls(level)?;
        Ok((
            self.measure_walls(level, &walls),
            self.smooth_walls(level, &walls, rule),
        ))
    }

    fn measure_walls(&self, level: f64, (tm, walls): &(TileMesh, Vec<[u32; 3]>)) -> Analysis {
        let at = |t: &[u32; 3]| t.map(|i| tm.positions[i as usize].map(f64::from));
        let volume: f64 = tm.triangles.iter().map(|t| signed_volume(at(t))).sum();
        let area: f64 = walls.iter().map(|t| triangle_area(at(t))).sum();
        let domain = self.mesher.domain();
        let cells: f64 = domain.cells.iter().map(|&c| c as f64).product();
        let total = self.box_volume();
        let below = volume / total;
        let topology = self.periodic.then(|| topology(walls, &tm.keys, domain.shape()));
        Analysis {
            domain,
            cell: self.mesher.params().cell,
            level,
            area_per_cell: area / cells,
            fraction_below: below,
            fraction_above: 1.0 - below,
            specific_area: area / total,
            area_to_volume_below: area / volume,
            area_to_volume_above: area / (total - volume),
            topology,
        }
    }

    fn smooth_walls(
        &self,
        level: f64,
        (tm, walls): &(TileMesh, Vec<[u32; 3]>),
        rule: curved::Rule,
    ) -> Result<curved::SurfaceIntegrals, Error> {
        let triangles: Vec<[[f64; 3]; 3]> = walls
            .iter()
            .map(|t| t.map(|i| tm.positions[i as usize].map(f64::from)))
            .collect();
        let field = curved::SurfaceField::new(&self.model, level);
        Ok(curved::integrate(&field, &triangles, rule)?)
    }

    /// The solid's mesh at `level` and its wall triangles: the level surface.
    ///
    /// # Errors
    /// [`MeshError::Level`] for a level that is not finite, [`MeshError::NoCrossing`] for one
    /// outside the samples' range.
    fn walls(&self, level: f64) -> Result<(TileMesh, Vec<[u32; 3]>), Error> {
        let (lowest, highest) = self.range();
        if level.is_finite() && !(lowest <= level && level <= highest) {
            return Err(MeshError::NoCrossing { level, lowest, highest }.into());
        }
        let mut tm = TileMesh::default();
        self.extract(level, true, &mut tm)?;
        // Every cap triangle has a cap corner; no wall triangle has one.
        let corner = |v: u32| Key(tm.keys[v as usize]).is_corner();
        let walls = tm
            .triangles
            .iter()
            .filter(|t| !t.iter().any(|&v| corner(v)))
            .copied()
            .collect();
        Ok((tm, walls))
    }

    /// The finite range of the samples.
    fn range(&self) -> (f64, f64) {
        self.values
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v as f64), hi.max(v as f64))
            })
    }

    /// The level whose side φ ≤ level fills `fraction` of the domain, by bisection.
    ///
    /// # Errors
    /// [`MeshError::Fraction`] outside (0, 1); [`MeshError::Unreachable`] when the samples
    /// cannot give it; [`MeshError::FractionGap`] when the fraction jumps past it at one level
    /// (by more than [`FRACTION_GAP`]).
    pub fn level_for_fraction(&self, fraction: f64) -> Result<f64, Error> {
        bisect(&self.brackets(fraction), fraction, |level| self.fraction_below(level))
    }

    /// Brackets for the bisection to `fraction`, tightest first: the samples' quantiles a
    /// little either side of it (the fraction of samples below a level is close to the
    /// fraction of volume), then the whole range. Bisecting the whole range of a field that
    /// spans many orders of magnitude (`A^-2` near A's zeros) would stop far from the level.
    fn brackets(&self, fraction: f64) -> Vec<(f64, f64)> {
        let mut sorted: Vec<f32> = self.values.iter().copied().filter(|v| v.is_finite()).collect();
        let mut out = Vec::new();
        if !sorted.is_empty() && fraction.is_finite() {
            sorted.sort_unstable_by(f32::total_cmp);
            let q = |f: f64| sorted[((f.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round()) as usize] as f64;
            for d in [0.02, 0.1] {
                out.push((q(fraction - d), q(fraction + d)));
            }
        }
        out.push(self.range());
        out
    }
}

/// The level at which the (growing) fraction `below(level)` reaches `fraction`, bisecting
/// the first of `brackets` (the last is the samples' whole range) whose ends enclose it.
fn bisect(
    brackets: &[(f64, f64)],
    fraction: f64,
    mut below: impl FnMut(f64) -> Result<f64, Error>,
) -> Result<f64, Error> {
    if !(fraction > 0.0 && fraction < 1.0) {
        return Err(MeshError::Fraction { got: fraction }.into());
    }
    let mut found = None;
    let mut whole = (0.0, 0.0);
    for &(lo, hi) in brackets {
        let (f_lo, f_hi) = (below(lo)?, below(hi)?);
        whole = (f_lo, f_hi);
        if f_lo <= fraction && fraction <= f_hi {
            found = Some((lo, hi));
            break;
        }
    }
    let Some((mut lo, mut hi)) = found else {
        return Err(MeshError::Unreachable {
            want: fraction,
            lowest: whole.0,
            highest: whole.1,
        }
        .into());
    };
    // The fraction grows with the level. Halving the f64s between the ends (their
    // total-order bits), not the interval, reaches adjacent f64s in at most 64 steps over any
    // range, [1/9, 1e30] included.
    let key = |x: f64| {
        let b = x.to_bits();
        if b >> 63 == 1 {
            !b
        } else {
            b | 1 << 63
        }
    };
    let value = |k: u64| f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k });
    while key(hi) > key(lo) + 1 {
        let mid = value(key(lo) + (key(hi) - key(lo)) / 2);
        if below(mid)? < fraction {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    // A field too steep for the grid (or infinite) makes the fraction jump: the bisection
    // then closes in on the jump, not on the fraction asked for.
    let level = 0.5 * (lo + hi);
    let (below_lo, above_hi) = (below(lo)?, below(hi)?);
    if (above_hi - below_lo).abs() > FRACTION_GAP {
        return Err(MeshError::FractionGap {
            want: fraction,
            level,
            below: below_lo,
            above: above_hi,
        }
        .into());
    }
    Ok(level)
}

/// Volume fractions on either side of the converged level that differ by more than this
/// are a jump in the fraction, not a rounding error.
pub const FRACTION_GAP: f64 = 1e-4;

/// χ, components and closedness of the wall triangles welded by periodic keys.
fn topology(walls: &[[u32; 3]], keys: &[u64], shape: [u64; 3]) -> Topology {
    let mut ids: HashMap<u64, u32> = HashMap::new();
    let mut id = |v: u32| -> u32 {
        let k = Key(keys[v as usize]).periodic(shape).0;
        let n = ids.len() as u32;
        *ids.entry(k).or_insert(n)
    };
    let tris: Vec<[u32; 3]> = walls.iter().map(|t| t.map(&mut id)).collect();
    let n = ids.len();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(tris.len() * 3 / 2);
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for t in &tris {
        for s in 0..3 {
            let (a, b) = (t[s], t[(s + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra as usize] = rb;
            }
        }
    }
    let components = (0..n as u32).filter(|&x| find(&mut parent, x) == x).count() as u64;
    let (v, e, f) = (n as i64, edges.len() as i64, tris.len() as i64);
    let euler = v - e + f;
    Topology {
        vertices: v as u64,
        edges: e as u64,
        faces: f as u64,
        euler,
        components,
        genus: components as i64 - euler / 2,
        closed: edges.values().all(|&c| c == 2),
    }
}

/// Measures `model` at `level` over `domain`.
///
/// # Errors
/// As [`Sampled::new`] and [`Sampled::measure`].
pub fn analyze(model: &Model, domain: Domain, level: f64) -> Result<Analysis, Error> {
    Sampled::new(model, domain)?.measure(level)
}

/// The level at which φ ≤ level fills `fraction` of the domain.
///
/// # Errors
/// As [`Sampled::level_for_fraction`].
pub fn level_for_fraction(model: &Model, domain: Domain, fraction: f64) -> Result<f64, Error> {
    Sampled::new(model, domain)?.level_for_fraction(fraction)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bisection_converges_over_a_range_of_many_orders_of_magnitude() {
        // A fraction that grows with log10 of the level over [1/9, 1e30]: halving the
        // interval 60 times leaves a bracket 1e12 wide, far from the level 1000.
        let below = |l: f64| Ok(((l.log10() + 1.0) / 31.0).clamp(0.0, 1.0));
        let level = bisect(&[(1.0 / 9.0, 1e30)], 4.0 / 31.0, below).unwrap();
        assert!((level - 1000.0).abs() < 1e-9, "{level}");
        let level = bisect(&[(-1e30, 1e30)], 0.5, |l: f64| Ok(if l < 0.0 { 0.25 } else { 0.75 }));
        assert!(level.is_err(), "a jump is a gap: {level:?}");
    }
}

//! Several `[[atoms]]` sets in one crystal: each set is built on its own, then all are put in
//! the smallest cell that holds a whole period of every set. [`super::build::crystal`] then
//! cuts that cell down to the period of all the sites together.

use super::cell::{gcd, periodic_close, site_tolerance};
use super::crystal::{wrap, Crystal};
use super::report::{BuildError, Report};
use crate::model::{AtomsSpec, Model};

/// The crystal of every set in `sets` (each built by `build` in the cell it was searched in,
/// on `res` samples per cell edge), in a cell of the least common multiple of their functions'
/// periods, not yet reduced; the report lists each set's classes in turn. Curves of modulation
/// sets are not kept (their periods may differ).
///
/// # Errors
/// Whatever a set's own search reports, or [`BuildError::Overlap`] when two sets put a site
/// at the same place.
pub fn merge(
    model: &Model,
    sets: &[AtomsSpec],
    res: u32,
    build: &dyn Fn(&Model) -> Result<(Crystal, Report), BuildError>,
) -> Result<(Crystal, Report), BuildError> {
    let mut built = Vec::with_capacity(sets.len());
    for set in sets {
        let one = Model {
            atoms: Some(set.clone()),
            ..model.clone()
        };
        built.push(build(&one)?);
    }
    // Each set's crystal is orthorhombic over a whole number of the model's cells.
    let period = |r: &Report| r.period.map(|p| p.max(1) as u64);
    let mut total = [1u64; 3];
    for (_, r) in &built {
        let p = period(r);
        for a in 0..3 {
            total[a] = lcm(total[a], p[a]);
        }
    }
    let tol = [site_tolerance(res, total.map(|t| t as u32)); 3];
    let mut out = Crystal::orthorhombic([0, 1, 2].map(|a| model.cell[a] * total[a] as f64));
    let mut owner: Vec<usize> = Vec::new();
    let mut report = Report::default();
    for (n, (c, r)) in built.iter().enumerate() {
        report
            .classes
            .extend(r.classes.iter().map(|l| format!("set {}: {l}", n + 1)));
        let p = period(r);
        let copies = [0, 1, 2].map(|a| total[a] / p[a]);
        let first_new = out.sites.len();
        for s in &c.sites {
            for i in 0..copies[0] {
                for j in 0..copies[1] {
                    for k in 0..copies[2] {
                        let shift = [i, j, k];
                        let f = [0, 1, 2].map(|a| wrap((s.frac[a] + shift[a] as f64) / copies[a] as f64));
                        if let Some(m) = out.sites[..first_new]
                            .iter()
                            .position(|o| periodic_close(o.frac, f, tol))
                        {
                            return Err(BuildError::Overlap {
                                first: owner[m] + 1,
                                second: n + 1,
                                frac: f,
                            });
                        }
                        out.push(&c.kinds[s.kind], f);
                        owner.push(n);
                    }
                }
            }
        }
    }
    report.period = total.map(|t| t as u32);
    Ok((out, report))
}

fn lcm(a: u64, b: u64) -> u64 {
    a / gcd(a as usize, b as usize) as u64 * b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atoms::build::crystal;
    use crate::backend::Cpu;

    fn model(atoms: &str) -> Model {
        let text = format!(
            "[surfaces]\nP = {{ preset = \"P\" }}\nCX = {{ A = [1], H = [[1, 0, 0]] }}\nCY = {{ A = [1], H = [[0, 1, 0]] }}\n\
             X1 = {{ preset = \"X1\" }}\nR = {{ A = [1, 1, 1], H = [[2, 0, 0], [0, 2, 0], [0, 0, 2]] }}\n\
             [model]\nphi = \"P\"\ncell = 10\n{atoms}"
        );
        Model::from_toml(&text, "m.toml").unwrap()
    }

    const TWO: &str = "[[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"P\", \"CX\", \"CY\"]\nspecies = \"K\"\n\
                       [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"P\", \"X1\", \"R\"]\nlevels = [0, 0, 1]\nspecies = \"Si\"\n";

    #[test]
    fn two_sets_on_the_p_surface_give_two_species_all_on_it() {
        let m = model(TWO);
        let (c, report) = crystal(&m, 32).unwrap();
        assert_eq!(c.kinds.len(), 2, "{:?}", c.kinds);
        let counts = c.counts();
        // 8 sites (¼ ¼ ¼) where P meets cos x = cos y = 0; 12 sites (0 ¼ ½) on P from the second set.
        let k = |s: &str| counts[c.kinds.iter().position(|k| k == s).unwrap()];
        assert_eq!((k("K"), k("Si")), (8, 12), "{report:?}");
        for s in &c.sites {
            let x = s.frac.map(|f| f * std::f64::consts::TAU);
            let p = x[0].cos() + x[1].cos() + x[2].cos();
            assert!(p.abs() < 1e-6, "site {:?} is off the P surface ({p})", s.frac);
        }
        assert!(report.classes.iter().any(|l| l.starts_with("set 2:")), "{report:?}");
    }

    /// The CPU backend, counting its foci searches.
    #[derive(Default)]
    struct Counting(std::sync::atomic::AtomicUsize);

    impl crate::backend::Backend for Counting {
        fn name(&self) -> String {
            "counting".into()
        }
        fn sampler(
            &self,
            expr: &crate::Expr,
            surfaces: &[crate::PeriodicSurface],
            domain: crate::Domain,
        ) -> Result<Box<dyn crate::stream::TileSource>, crate::Error> {
            Cpu.sampler(expr, surfaces, domain)
        }
        fn marcher<'a>(
            &'a self,
            field: crate::backend::MeshField<'a>,
            params: crate::mesh::mc::Params,
            max_samples: u64,
        ) -> Result<Box<dyn crate::backend::SlabMarcher + 'a>, crate::Error> {
            Cpu.marcher(field, params, max_samples)
        }
        fn volume(
            &self,
            values: &[f32],
            params: &crate::mesh::mc::Params,
            check: &mut dyn FnMut(crate::mesh::MeshCount) -> Result<(), crate::budget::BudgetError>,
        ) -> Result<f64, crate::Error> {
            Cpu.volume(values, params, check)
        }
        fn foci(
            &self,
            model: &Model,
            field: &crate::model::FociField,
            res: u32,
        ) -> Result<Vec<crate::cpu::foci::Focus>, crate::Error> {
            self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            Cpu.foci(model, field, res)
        }
        fn supercell<'a>(
            &'a self,
            cell: &'a crate::atoms::Supercell<'a>,
        ) -> Result<crate::backend::Atoms<'a>, crate::Error> {
            Cpu.supercell(cell)
        }
    }

    /// Every foci set is searched by the backend the caller gives (the GPU engine, with
    /// `--backend gpu`), none by the CPU behind its back; the sites are the CPU search's.
    #[test]
    fn foci_sets_are_searched_by_the_given_backend() {
        use crate::atoms::build::crystal_on;
        let sets = "[[atoms]]\nmethod = \"foci\"\nspecies = { max = \"Na\" }\n[[atoms]]\nmethod = \"foci\"\nfield = \"phi\"\nspecies = { max = \"Cl\" }\n";
        let m = model(sets);
        let counting = Counting::default();
        let (c, _) = crystal_on(&m, 32, &counting).unwrap();
        assert_eq!(counting.0.into_inner(), 2, "one search per foci set");
        assert_eq!(c, crystal(&m, 32).unwrap().0);
        assert_eq!(c.kinds.len(), 2, "{:?}", c.kinds);
    }

    #[test]
    fn sets_that_share_a_site_are_refused() {
        let dup = "[[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"P\", \"CX\", \"CY\"]\nspecies = \"K\"\n\
                   [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"P\", \"CY\", \"CX\"]\nspecies = \"Na\"\n";
        let e = crystal(&model(dup), 32).unwrap_err().to_string();
        assert!(e.contains("sets 1 and 2 both put a site"), "{e}");
    }

    #[test]
    fn sets_of_different_periods_share_the_least_common_cell() {
        // cos(πx) has a period of two cells along x: that set spans 2×1×1 cells, and the
        // period-1 set is repeated twice along x to fill the same cell.
        let text = "[surfaces]\nP = { preset = \"P\" }\nCX = { A = [1], H = [[1, 0, 0]] }\n\
                    CY = { A = [1], H = [[0, 1, 0]] }\nCX2 = { A = [1], H = [[1, 0, 0]], L = [2] }\n\
                    [model]\nphi = \"P\"\ncell = 10\n\
                    [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"P\", \"CX\", \"CY\"]\nspecies = \"K\"\n\
                    [[atoms]]\nmethod = \"intersect\"\nsurfaces = [\"P\", \"CX2\", \"CY\"]\nspecies = \"Na\"\n";
        let m = Model::from_toml(text, "m.toml").unwrap();
        let (c, _) = merge(&m, m.atoms.as_ref().map(sets_of).unwrap(), 32, &|one| {
            crate::atoms::build::unreduced(one, 32, &Cpu)
        })
        .unwrap();
        assert_eq!([c.cell[0][0], c.cell[1][1], c.cell[2][2]], [20.0, 10.0, 10.0]);
        let counts = c.counts();
        let k = |s: &str| counts[c.kinds.iter().position(|k| k == s).unwrap()];
        // (x = ½ or 3⁄2 cells, y = ¼ or ¾, z = 0): four Na; eight K per cell, twice.
        assert_eq!((k("K"), k("Na")), (16, 4));
        for s in &c.sites {
            let x = [2.0 * s.frac[0], s.frac[1], s.frac[2]].map(|f| f * std::f64::consts::TAU);
            let p = x[0].cos() + x[1].cos() + x[2].cos();
            assert!(p.abs() < 1e-6, "site {:?} is off the P surface ({p})", s.frac);
        }
        // The sites together repeat every cell along x (the Na sit at every half-integer x)
        // and every half cell along y: the crystal's cell is that period, not the functions'.
        let (r, report) = crystal(&m, 32).unwrap();
        assert_eq!([r.cell[0][0], r.cell[1][1], r.cell[2][2]], [10.0, 5.0, 10.0]);
        assert_eq!(report.period, [2, 1, 1]);
        assert_eq!(report.reduction.divisions, [2, 2, 1]);
        let counts = r.counts();
        let k = |s: &str| counts[r.kinds.iter().position(|k| k == s).unwrap()];
        assert_eq!((k("K"), k("Na")), (4, 1));
    }

    fn sets_of(a: &AtomsSpec) -> &[AtomsSpec] {
        match a {
            AtomsSpec::Sets(s) => s,
            _ => panic!("not [[atoms]] sets"),
        }
    }

    #[test]
    fn least_common_multiples() {
        assert_eq!(lcm(1, 2), 2);
        assert_eq!(lcm(4, 6), 12);
        assert_eq!(lcm(3, 3), 3);
    }
}

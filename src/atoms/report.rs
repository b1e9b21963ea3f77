//! What building a crystal says: its errors ([`BuildError`]) and its report to the user
//! ([`Report`]), shared by [`super::build`] and [`super::sets`].

use super::cell::Reduction;
use super::crystal::Crystal;
use super::curves::Polyline;
use super::foci::FociError;
use super::loci::LociError;

/// Why a model gives no crystal.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BuildError {
    #[error("the model file has no [atoms] section: add one with `method = \"foci\"` or `method = \"intersect\"`")]
    /// The model has no `[atoms]` table.
    NoAtoms,
    #[error(transparent)]
    /// The foci search failed.
    Foci(#[from] FociError),
    #[error(transparent)]
    /// The loci search failed.
    Loci(#[from] LociError),
    #[error(transparent)]
    /// The field could not be evaluated.
    Eval(#[from] crate::cpu::EvalError),
    #[error(transparent)]
    /// The device search failed.
    Gpu(#[from] crate::gpu::GpuError),
    #[error(transparent)]
    /// A backend's stage failed otherwise.
    Backend(std::sync::Arc<crate::Error>),
    #[error("the search found no sites: raise --res, or check the levels and surfaces in [atoms]")]
    /// The search found no sites.
    Empty,
    #[error(
        "[[atoms]] sets {first} and {second} both put a site at ({:.4}, {:.4}, {:.4}) of the cell: \
         change the surfaces or levels of one so their sites differ",
        frac[0], frac[1], frac[2]
    )]
    /// Two `[[atoms]]` sets put a site at the same place.
    Overlap {
        /// The first set, counted from 1.
        first: usize,
        /// The second set.
        second: usize,
        /// The shared site, in fractions of the cell.
        frac: [f64; 3],
    },
}

impl From<crate::gpu::GpuFociError> for BuildError {
    fn from(e: crate::gpu::GpuFociError) -> Self {
        match e {
            crate::gpu::GpuFociError::Search(e) => BuildError::Foci(e),
            crate::gpu::GpuFociError::Gpu(e) => BuildError::Gpu(e),
        }
    }
}

impl From<crate::Error> for BuildError {
    /// A backend's error, as the build's own where it has one.
    fn from(e: crate::Error) -> Self {
        match e {
            crate::Error::Foci(e) => BuildError::Foci(e),
            crate::Error::Eval(e) => BuildError::Eval(e),
            crate::Error::Gpu(e) => BuildError::Gpu(e),
            other => BuildError::Backend(std::sync::Arc::new(other)),
        }
    }
}

/// What the search found, for the user.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// One line per class of site.
    pub classes: Vec<String>,
    /// For loci by modulation: the curves where the main surface meets the modulating one,
    /// over one period, in cell units.
    pub curves: Vec<Polyline>,
    /// The functions' common period in whole cells of the model (the least whole number of
    /// cells along each axis over which every function repeats; a function may also repeat
    /// over a fraction of a cell), over which the sites were searched: the cell before
    /// [`super::cell::reduce`] cut it to the period of the sites.
    pub period: [u32; 3],
    /// How the searched period was cut down to the period of the sites.
    pub reduction: Reduction,
}

impl Report {
    /// A line on the crystal's cell: its lengths, how it relates to the functions' common
    /// period, and the sites a primitive cell holds when the cell is centred.
    pub fn cell_line(&self, crystal: &Crystal) -> String {
        let (len, _) = crystal.lengths_angles();
        let cell = len.map(|l| format!("{l:.4}")).join(" × ");
        let p = self.period;
        let searched = [0, 1, 2].map(|a| len[a] * self.reduction.divisions[a] as f64);
        let mut line = if self.reduction.is_identity() {
            format!(
                "cell: {cell} Å, the period of the sites and the functions' common period in whole model cells \
                 ({}×{}×{})",
                p[0], p[1], p[2]
            )
        } else {
            let d = self.reduction.divisions;
            format!(
                "cell: {cell} Å, the period of the sites; the functions' common period in whole model cells is \
                 {}×{}×{} ({} Å), which holds {}×{}×{} of these cells",
                p[0],
                p[1],
                p[2],
                searched.map(|l| format!("{l:.4}")).join(" × "),
                d[0],
                d[1],
                d[2]
            )
        };
        if let Some(t) = self.reduction.translations.filter(|&t| t > 1) {
            line.push_str(&format!(
                "; the cell is centred ({t} lattice translations in it), a primitive cell holds {} site{}",
                crystal.sites.len() / t,
                if crystal.sites.len() / t == 1 { "" } else { "s" }
            ));
        }
        line
    }
}

//! The mathematics of the paper: periodic surfaces (Eq. 1, 3), presets (Tables 1–2,
//! Eqs. 8–10), the operations of §3.2 as an expression tree, its parser and model files.
//! Nothing here touches a GPU.

pub mod diagnostic;
pub mod elements;
pub mod exact_presets;
pub mod expr;
pub mod file;
pub mod limits;
pub mod parse;
pub mod presets;
pub mod surface;
pub mod tiling;

pub use diagnostic::{Diagnostic, ModelError};
pub use expr::{Binary, Expr, Extremum};
pub use file::LoadError;
pub use surface::{PeriodicSurface, Term};

/// Which extrema of which field give atom sites (§5).
#[derive(Clone, Debug, PartialEq)]
pub enum FociField {
    /// ρ = ∇²φ (Eq. 11), the default.
    Laplacian,
    /// φ itself.
    Phi,
}

/// How the `[atoms]` section places atoms.
#[derive(Clone, Debug, PartialEq)]
pub enum AtomsSpec {
    /// Foci of the field (§5): an element at the maxima and/or at the minima.
    Foci {
        /// The field whose extrema are the sites.
        field: FociField,
        /// The element at the maxima, if any.
        max: Option<String>,
        /// The element at the minima, if any.
        min: Option<String>,
    },
    /// Loci by intersection of three surfaces with their levels (§4.1, Eq. 6).
    Intersect {
        /// The three surfaces, as indices into the model's surfaces.
        surfaces: [usize; 3],
        /// The level each meets.
        levels: [f64; 3],
        /// The element placed.
        species: String,
    },
    /// Loci by modulation (§4.2): the curves where `surfaces[0]` (the main surface) meets
    /// `surfaces[1]` (the modulating one), and atoms where `surfaces[2]` cuts them.
    Modulation {
        /// The main, modulating and cutting surfaces.
        surfaces: [usize; 3],
        /// The level of each.
        levels: [f64; 3],
        /// The element placed.
        species: String,
    },
    /// Sites of a Wythoff tiling of the hyperbolic plane mapped onto the exact P, D or G
    /// ([`crate::tiling`]): its vertices, tile centres or edge midpoints in the preset's cube.
    Tiling {
        /// The surface the tiling is mapped onto.
        surface: crate::model::tiling::Tpms,
        /// The tiling.
        tiling: crate::model::tiling::Wythoff,
        /// Which of its points are sites.
        at: crate::model::tiling::Sites,
        /// The element placed.
        species: String,
    },
    /// Several sets of sites in one crystal, from `[[atoms]]` tables (each one of the other
    /// methods): e.g. two classes of loci on one surface, each its own element and size.
    Sets(Vec<AtomsSpec>),
}

/// A parsed, validated model.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// Names of the periodic surfaces; `Expr::Surface(i)` is `surfaces[i]`.
    pub names: Vec<String>,
    /// The periodic surfaces, in the order of `names`.
    pub surfaces: Vec<PeriodicSurface>,
    /// The model's field before its level is subtracted.
    pub phi: Expr,
    /// The level the field is taken at.
    pub level: f64,
    /// Physical lengths of one cell along x, y, z (Å for atoms, mm for printed parts).
    pub cell: [f64; 3],
    /// How atoms are placed, from `[atoms]` or `[[atoms]]`.
    pub atoms: Option<AtomsSpec>,
}

impl Model {
    /// A model of one expression over named surfaces, at level 0 in a unit cell.
    pub fn new(names: Vec<String>, surfaces: Vec<PeriodicSurface>, phi: Expr) -> Self {
        Model {
            names,
            surfaces,
            phi,
            level: 0.0,
            cell: [1.0; 3],
            atoms: None,
        }
    }

    /// A model of one preset surface.
    pub fn preset(name: &str) -> Option<Self> {
        let (p, n) = presets::find(name)?;
        Some(Model::new(
            vec![p.name.replace(['(', ')', '-'], "_")],
            vec![p.surface(n)],
            Expr::Surface(0),
        ))
    }

    /// The sampled field: `phi − level`.
    pub fn field(&self) -> Expr {
        if self.level == 0.0 {
            self.phi.clone()
        } else {
            Expr::binary(Binary::Sub, self.phi.clone(), Expr::Num(self.level))
        }
    }

    /// A short summary: surfaces, terms, the expression, level and cell.
    pub fn summary(&self) -> String {
        let mut s = String::new();
        for (name, surf) in self.names.iter().zip(&self.surfaces) {
            let level = if surf.level != 0.0 {
                format!(", level {}", surf.level)
            } else {
                String::new()
            };
            s.push_str(&format!(
                "surface {name}: {} terms, Σ|A| = {}{level}\n",
                surf.terms.len(),
                surf.amplitude()
            ));
        }
        s.push_str(&format!("phi = {}\n", self.phi.to_source(&self.names)));
        s.push_str(&format!("level = {}\ncell = {:?}\n", self.level, self.cell));
        if let Some(a) = &self.atoms {
            s.push_str(&format!("atoms: {a:?}\n"));
        }
        s
    }
}

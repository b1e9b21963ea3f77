//! What a model file's `method = "tiling"` names ([`super::AtomsSpec::Tiling`]): the exact
//! surface, the Wythoff tiling and which of its elements are sites. Plain data; the mapping
//! onto the surface is [`crate::tiling`]'s, the surface's points [`crate::exact`]'s.

/// Which triply periodic minimal surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tpms {
    /// Schwarz P: simple cubic lattice, Im-3m.
    P,
    /// Schwarz D: face-centred lattice, Pn-3m (Fd-3m cube of edge 1).
    D,
    /// Schoen's gyroid G: body-centred lattice, Ia-3d.
    G,
}

impl Tpms {
    /// The name of the nodal preset that approximates it.
    pub fn preset_name(self) -> &'static str {
        match self {
            Tpms::P => "P",
            Tpms::D => "D",
            Tpms::G => "G",
        }
    }
}

/// A Wythoff tiling from the (2,4,6) triangle: which mirrors are active, in the order m_a (BC),
/// m_b (CA), m_c (AB), and whether it is the dual (vertices at the tiles' centres).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wythoff {
    /// Active mirrors: m_a, m_b, m_c.
    pub active: [bool; 3],
    /// The dual tiling: a vertex at the centre of every tile, an edge across every edge.
    pub dual: bool,
}

/// The tilings known by name: (name, active mirrors, dual, what the generator point is). The
/// duals of {6,4} and {4,6} are each other, so they are not listed twice.
pub const TILINGS: [(&str, [bool; 3], bool, &str); 12] = [
    ("{6,4}", [true, false, false], false, "the corner A (order 4)"),
    (
        "{4,6}",
        [false, true, false],
        false,
        "the corner B (order 6, the flat points)",
    ),
    ("r{6,4}", [false, false, true], false, "the corner C (order 2)"),
    ("t{6,4}", [true, false, true], false, "on CA, as far from BC as from AB"),
    ("t{4,6}", [false, true, true], false, "on BC, as far from CA as from AB"),
    (
        "rr{6,4}",
        [true, true, false],
        false,
        "on AB, as far from BC as from CA",
    ),
    ("tr{6,4}", [true, true, true], false, "the incentre"),
    ("V4.6.4.6", [false, false, true], true, "the dual of r{6,4}"),
    ("V4.12.12", [true, false, true], true, "the dual of t{6,4}"),
    ("V6.8.8", [false, true, true], true, "the dual of t{4,6}"),
    ("V4.4.6.4", [true, true, false], true, "the dual of rr{6,4}"),
    (
        "V4.8.12",
        [true, true, true],
        true,
        "the dual of tr{6,4}, the (2,4,6) triangles themselves",
    ),
];

impl Wythoff {
    /// The tiling of a name in [`TILINGS`] (`{6,4}`, `t{4,6}`, …), or None.
    pub fn by_name(name: &str) -> Option<Wythoff> {
        let name: String = name.chars().filter(|c| !c.is_whitespace()).collect();
        TILINGS
            .iter()
            .find(|(n, _, _, _)| *n == name)
            .map(|&(_, active, dual, _)| Wythoff { active, dual })
    }

    /// The tiling's name in [`TILINGS`].
    pub fn name(&self) -> &'static str {
        TILINGS
            .iter()
            .find(|t| t.1 == self.active && t.2 == self.dual)
            .map_or("?", |t| t.0)
    }

    /// The known names, comma-separated, for messages.
    pub fn names() -> String {
        TILINGS.iter().map(|t| t.0).collect::<Vec<_>>().join(", ")
    }
}

/// Which elements of a mapped tiling are sites for atoms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sites {
    /// The vertices of the net.
    Vertices,
    /// The centres of the tiles.
    Tiles,
    /// The midpoints of the edges.
    Edges,
}

impl Sites {
    /// What the sites are, in words.
    pub fn describe(self) -> &'static str {
        match self {
            Sites::Vertices => "vertices",
            Sites::Tiles => "tile centres",
            Sites::Edges => "edge midpoints",
        }
    }

    /// The sites of a name: `vertices`, `tiles` or `edges`.
    pub fn by_name(name: &str) -> Option<Sites> {
        match name {
            "vertices" => Some(Sites::Vertices),
            "tiles" => Some(Sites::Tiles),
            "edges" => Some(Sites::Edges),
            _ => None,
        }
    }
}

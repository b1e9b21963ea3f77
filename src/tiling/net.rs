//! The periodic net of a mapped tiling: its vertices modulo the cube, its edges with the cube
//! translation between their ends, and the invariants that identify it as a crystal net: the
//! coordination sequence (how many vertices lie k edges away, for k = 1, 2, …), which is
//! topological, and the space group of its straight-edged embedding.
//!
//! The coordination sequence is counted by a breadth-first search in the infinite net (vertex,
//! cube) from each vertex; nets are compared with RCSR's entries by it and by their symmetry
//! (the module docs of [`super`] name the nets it finds).

use super::wythoff::{MappedTiling, PointSet};
use crate::crystal::symmetry::{space_group, SpaceGroup};
use crate::crystal::Crystal;
use crate::exact::weierstrass::Tpms;
use std::collections::HashSet;

/// A triply periodic net in the cube's translations: vertices in [0, 1)³ and edges (i, j, t)
/// from vertex i in the cube at the origin to vertex j in the cube at t.
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicNet {
    /// Vertices, in cube units, in [0, 1)³.
    pub vertices: Vec<[f64; 3]>,
    /// Edges: (i, j, the cube of j's end), each once.
    pub edges: Vec<(usize, usize, [i64; 3])>,
}

impl PeriodicNet {
    /// The net of a mapped tiling: its vertices, and its edges from the ends of their
    /// polylines. Ends that are no vertex (none, for the tilings here) are left out.
    pub fn of(t: &MappedTiling) -> PeriodicNet {
        let mut set = PointSet::default();
        for (i, v) in t.vertices.iter().enumerate() {
            set.find_or_insert(v.position, i);
        }
        let mut edges = Vec::new();
        for e in &t.edges {
            let ends = [e.points[0].position, e.points[e.points.len() - 1].position];
            let (Some(i), Some(j)) = (set.find(ends[0]), set.find(ends[1])) else {
                continue;
            };
            // Each end lies a whole number of cubes from its vertex in [0, 1)³.
            let cube = |p: [f64; 3], v: usize| [0, 1, 2].map(|k| (p[k] - t.vertices[v].position[k]).round() as i64);
            let (ci, cj) = (cube(ends[0], i), cube(ends[1], j));
            edges.push((i, j, [0, 1, 2].map(|k| cj[k] - ci[k])));
        }
        PeriodicNet {
            vertices: t.vertices.iter().map(|v| v.position).collect(),
            edges,
        }
    }

    /// The neighbours of each vertex: (vertex, the cube it lies in, relative to the first's).
    fn neighbours(&self) -> Vec<Vec<(usize, [i64; 3])>> {
        let mut out = vec![Vec::new(); self.vertices.len()];
        for &(i, j, t) in &self.edges {
            out[i].push((j, t));
            out[j].push((i, t.map(|x| -x)));
        }
        out
    }

    /// The number of edges at each vertex.
    pub fn degrees(&self) -> Vec<usize> {
        self.neighbours().iter().map(Vec::len).collect()
    }

    /// The coordination sequence of vertex `from`: the numbers of vertices 1, 2, …, `shells`
    /// edges away in the infinite net.
    pub fn coordination_sequence(&self, from: usize, shells: usize) -> Vec<usize> {
        let nb = self.neighbours();
        let mut seen: HashSet<(usize, [i64; 3])> = HashSet::new();
        let mut shell = vec![(from, [0i64; 3])];
        seen.insert(shell[0]);
        let mut out = Vec::with_capacity(shells);
        for _ in 0..shells {
            let mut next = Vec::new();
            for &(v, c) in &shell {
                for &(w, t) in &nb[v] {
                    let node = (w, [0, 1, 2].map(|k| c[k] + t[k]));
                    if seen.insert(node) {
                        next.push(node);
                    }
                }
            }
            out.push(next.len());
            shell = next;
        }
        out
    }

    /// The distinct coordination sequences of the vertices, each with how many vertices (per
    /// cube) have it, most common first.
    pub fn coordination_sequences(&self, shells: usize) -> Vec<(Vec<usize>, usize)> {
        let mut out: Vec<(Vec<usize>, usize)> = Vec::new();
        for v in 0..self.vertices.len() {
            let cs = self.coordination_sequence(v, shells);
            match out.iter_mut().find(|(s, _)| *s == cs) {
                Some((_, n)) => *n += 1,
                None => out.push((cs, 1)),
            }
        }
        out.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        out
    }

    /// The space group of the straight-edged net, by moyo: of its vertices and the midpoints of
    /// the chords between the ends of its edges, as two species, so that only symmetries of
    /// the vertices that also map edges onto edges count.
    pub fn space_group(&self) -> Option<SpaceGroup> {
        let mut c = Crystal::orthorhombic([1.0; 3]);
        for &v in &self.vertices {
            c.push("Si", v);
        }
        for &(i, j, t) in &self.edges {
            let (a, b) = (self.vertices[i], self.vertices[j]);
            c.push(
                "O",
                [0, 1, 2].map(|k| ((a[k] + b[k] + t[k] as f64) / 2.0).rem_euclid(1.0)),
            );
        }
        c.sort();
        space_group(&c, 1e-6)
    }
}

/// A net of a tiling identified with an RCSR net: its coordination sequences to 10 shells (one
/// per kind of vertex) and its space group are those of the RCSR entry (the module docs of
/// [`super`] give the sources).
#[derive(Clone, Copy, Debug)]
pub struct KnownNet {
    /// The surface.
    pub surface: Tpms,
    /// The tiling's name in [`super::TILINGS`].
    pub tiling: &'static str,
    /// The RCSR symbol.
    pub rcsr: &'static str,
    /// The space group's number, of the straight-edged net ([`PeriodicNet::space_group`]).
    pub space_group: i32,
    /// The coordination sequences, shells 1 to 10, most common vertex first.
    pub sequences: &'static [[usize; SHELLS]],
}

/// Shells of the coordination sequences compared with RCSR's.
pub const SHELLS: usize = 10;

/// The nets identified so far (module docs of [`super`]).
pub const KNOWN_NETS: [KnownNet; 24] = [
    KnownNet {
        surface: Tpms::P,
        tiling: "{6,4}",
        rcsr: "sod",
        space_group: 229,
        sequences: &[[4, 10, 20, 34, 52, 74, 100, 130, 164, 202]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "{4,6}",
        rcsr: "pcu",
        space_group: 221,
        sequences: &[[6, 18, 38, 66, 102, 146, 198, 258, 326, 402]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "r{6,4}",
        rcsr: "rhr",
        space_group: 229,
        sequences: &[[4, 10, 22, 41, 68, 97, 130, 172, 216, 267]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "t{6,4}",
        rcsr: "sod-f",
        space_group: 229,
        sequences: &[[3, 5, 8, 13, 21, 29, 38, 52, 66, 82]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "t{4,6}",
        rcsr: "pbp",
        space_group: 229,
        sequences: &[[3, 6, 11, 18, 29, 43, 58, 77, 100, 122]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "rr{6,4}",
        rcsr: "rho",
        space_group: 229,
        sequences: &[[4, 9, 17, 28, 42, 60, 81, 105, 132, 162]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "tr{6,4}",
        rcsr: "rhr-a",
        space_group: 229,
        sequences: &[[3, 5, 8, 12, 17, 24, 33, 43, 53, 66]],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "V4.6.4.6",
        rcsr: "she",
        space_group: 229,
        sequences: &[
            [4, 16, 28, 78, 100, 218, 212, 414, 364, 666],
            [6, 12, 42, 60, 150, 152, 318, 290, 546, 450],
        ],
    },
    KnownNet {
        surface: Tpms::P,
        tiling: "V4.4.6.4",
        rcsr: "url",
        space_group: 229,
        sequences: &[
            [4, 12, 20, 45, 58, 105, 120, 190, 200, 298],
            [4, 8, 20, 30, 64, 80, 140, 154, 236, 242],
            [6, 12, 30, 42, 78, 92, 150, 162, 246, 252],
        ],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "{6,4}",
        rcsr: "nbo",
        space_group: 229,
        sequences: &[[4, 12, 28, 50, 76, 110, 148, 194, 244, 302]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "{4,6}",
        rcsr: "hxg",
        space_group: 224,
        sequences: &[[6, 24, 66, 126, 206, 306, 426, 566, 726, 906]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "r{6,4}",
        rcsr: "sod",
        space_group: 229,
        sequences: &[[4, 10, 20, 34, 52, 74, 100, 130, 164, 202]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "t{6,4}",
        rcsr: "nbo-a",
        space_group: 229,
        sequences: &[[3, 5, 8, 13, 21, 30, 39, 53, 68, 81]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "t{4,6}",
        rcsr: "pbz",
        space_group: 224,
        sequences: &[[3, 6, 11, 18, 29, 44, 61, 80, 103, 132]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "rr{6,4}",
        rcsr: "uks",
        space_group: 224,
        sequences: &[[4, 9, 17, 30, 52, 82, 119, 163, 204, 248]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "tr{6,4}",
        rcsr: "sod-h",
        space_group: 224,
        sequences: &[[3, 5, 8, 12, 17, 24, 33, 45, 58, 72]],
    },
    KnownNet {
        surface: Tpms::D,
        tiling: "V4.6.4.6",
        rcsr: "toc",
        space_group: 224,
        sequences: &[
            [4, 16, 24, 62, 64, 136, 124, 242, 204, 376],
            [6, 12, 36, 42, 96, 92, 186, 162, 306, 252],
        ],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "{6,4}",
        rcsr: "lcs",
        space_group: 230,
        sequences: &[[4, 12, 26, 48, 76, 110, 146, 192, 244, 302]],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "{4,6}",
        rcsr: "bcs",
        space_group: 230,
        sequences: &[[6, 24, 56, 98, 152, 218, 296, 386, 488, 602]],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "r{6,4}",
        rcsr: "ana",
        space_group: 230,
        sequences: &[[4, 10, 22, 39, 60, 87, 118, 154, 196, 242]],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "t{6,4}",
        rcsr: "lcs-f",
        space_group: 230,
        sequences: &[[3, 5, 8, 13, 21, 32, 42, 54, 69, 87]],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "t{4,6}",
        rcsr: "pbg",
        space_group: 230,
        sequences: &[[3, 6, 11, 18, 29, 46, 65, 83, 103, 130]],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "rr{6,4}",
        rcsr: "gie",
        space_group: 230,
        sequences: &[[4, 9, 17, 30, 52, 78, 105, 141, 177, 217]],
    },
    KnownNet {
        surface: Tpms::G,
        tiling: "V4.6.4.6",
        rcsr: "gar",
        space_group: 230,
        sequences: &[
            [4, 16, 28, 74, 76, 162, 148, 290, 244, 450],
            [6, 12, 42, 50, 114, 110, 222, 194, 366, 302],
        ],
    },
];

/// The RCSR net that `net`, the net of `tiling` on `surface`, was identified as, when its
/// coordination sequences and space group are still those recorded.
pub fn rcsr_name(surface: Tpms, tiling: &str, net: &PeriodicNet) -> Option<&'static str> {
    let known = KNOWN_NETS.iter().find(|k| k.surface == surface && k.tiling == tiling)?;
    let mut got: Vec<Vec<usize>> = net.coordination_sequences(SHELLS).into_iter().map(|(s, _)| s).collect();
    let mut want: Vec<Vec<usize>> = known.sequences.iter().map(|s| s.to_vec()).collect();
    got.sort();
    want.sort();
    (got == want && net.space_group().is_some_and(|g| g.number == known.space_group)).then_some(known.rcsr)
}

/// A coordination sequence as text: "4, 10, 20, …".
pub fn format_sequence(cs: &[usize]) -> String {
    cs.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tiling::{SurfaceMap, Wythoff};

    /// The primitive cubic net of one vertex per cube: 6, 18, 38, 66, … (2 + 4k² for shell k).
    #[test]
    fn the_primitive_cubic_net_counts_its_shells() {
        let net = PeriodicNet {
            vertices: vec![[0.0; 3]],
            edges: vec![(0, 0, [1, 0, 0]), (0, 0, [0, 1, 0]), (0, 0, [0, 0, 1])],
        };
        assert_eq!(net.degrees(), vec![6]);
        let cs = net.coordination_sequence(0, 6);
        assert_eq!(cs, (1..=6).map(|k| 2 + 4 * k * k).collect::<Vec<_>>());
        assert_eq!(net.space_group().unwrap().number, 221);
    }

    /// The regular tilings {6,4} and {4,6} on P, D and G: sod and pcu, nbo and hxg, lcs and
    /// bcs (first six shells here; every net of [`KNOWN_NETS`] to ten shells below).
    #[test]
    fn the_regular_tilings_give_sod_pcu_nbo_hxg_lcs_and_bcs() {
        let want: [(Tpms, &str, [usize; 6], &str); 6] = [
            (Tpms::P, "{6,4}", [4, 10, 20, 34, 52, 74], "sod"),
            (Tpms::P, "{4,6}", [6, 18, 38, 66, 102, 146], "pcu"),
            (Tpms::D, "{6,4}", [4, 12, 28, 50, 76, 110], "nbo"),
            (Tpms::D, "{4,6}", [6, 24, 66, 126, 206, 306], "hxg"),
            (Tpms::G, "{6,4}", [4, 12, 26, 48, 76, 110], "lcs"),
            (Tpms::G, "{4,6}", [6, 24, 56, 98, 152, 218], "bcs"),
        ];
        for (s, tiling, cs, name) in want {
            let net = PeriodicNet::of(&Wythoff::by_name(tiling).unwrap().map(&SurfaceMap::new(s), 2));
            let got = net.coordination_sequences(6);
            assert_eq!(got.len(), 1, "{s:?} {tiling}: one kind of vertex");
            assert_eq!(got[0].0, cs, "{s:?} {tiling}");
            assert_eq!(rcsr_name(s, tiling, &net), Some(name), "{s:?} {tiling}");
        }
    }

    #[test]
    fn every_known_net_has_its_coordination_sequences_and_space_group() {
        for s in [Tpms::P, Tpms::D, Tpms::G] {
            let m = SurfaceMap::new(s);
            for k in KNOWN_NETS.iter().filter(|k| k.surface == s) {
                let net = PeriodicNet::of(&Wythoff::by_name(k.tiling).unwrap().map(&m, 2));
                let mut got: Vec<Vec<usize>> = net.coordination_sequences(SHELLS).into_iter().map(|c| c.0).collect();
                let mut want: Vec<Vec<usize>> = k.sequences.iter().map(|c| c.to_vec()).collect();
                got.sort();
                want.sort();
                assert_eq!(got, want, "{s:?} {}", k.tiling);
                assert_eq!(
                    net.space_group().map(|g| g.number),
                    Some(k.space_group),
                    "{s:?} {}",
                    k.tiling
                );
            }
        }
        // A net that is not the one recorded is not named.
        let m = SurfaceMap::new(Tpms::P);
        let other = PeriodicNet::of(&Wythoff::by_name("{4,6}").unwrap().map(&m, 2));
        assert_eq!(rcsr_name(Tpms::P, "{6,4}", &other), None);
    }
}

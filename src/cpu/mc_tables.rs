//! The case tables of marching cubes, generated at compile time from one face rule.
//!
//! # Why not the classic table
//!
//! The 256-case table of Lorensen and Cline (as tabulated by Bourke) picks, case by case, how
//! the four crossings of an *ambiguous face* (two diagonal corners inside, two outside) are
//! joined, and two cubes that share such a face do not always pick alike: the surface then has
//! holes along that face. Marching tetrahedra has no ambiguity but makes two to three times as
//! many, worse-shaped triangles.
//!
//! # The face rule
//!
//! Here every face is resolved by one rule that looks only at the face's own four corners:
//! **inside corners are never joined across a face** (an ambiguous face gets two segments,
//! each cutting off one inside corner). Two cubes that share a face therefore draw the same
//! segments on it, with opposite orientation, so the surface is crack-free and closed by
//! construction. Inside a cube, the segments on its six faces chain into closed loops (every
//! crossing edge lies on two faces, and is where one segment ends and the next begins); each
//! loop becomes a fan of triangles. The surface within a cube is thus a set of disks, one per
//! loop, and the whole mesh a closed 2-manifold (within the domain, or on the torus when opposite
//! faces are identified).
//!
//! # Numbering (shared with the GPU port)
//!
//! * Corner `c` of a cube sits at offset `(c & 1, c >> 1 & 1, c >> 2 & 1)`; the case index has
//!   bit `c` set when corner `c` is inside.
//! * Edge `e = 4·axis + r` runs along `axis` from the corner [`EDGE_LOW`]`[e]`, whose two other
//!   coordinates are `r & 1` and `r >> 1` (the other axes taken in increasing order).
//! * Face `f = 2·axis + side`; [`FACE_CORNERS`]`[f]` lists its corners counter-clockwise seen from
//!   outside the cube.
//!
//! # Orientation
//!
//! On each face a segment runs from the crossing where a counter-clockwise walk enters the
//! inside to the one where it leaves it. Fans follow the loops, so every triangle
//! `(a, b, c)` has `(b − a) × (c − a)` pointing from the inside to the outside.
//!
//! The same rule gives the caps ([`CAP_COUNT`], [`CAP_TRIS`]) where a solid meets the domain
//! boundary: the inside part of a boundary face, bounded by exactly the segments the cube
//! drew on it.

/// Offset of corner `c` along x, y and z.
pub const fn corner_offset(c: usize) -> [usize; 3] {
    [c & 1, (c >> 1) & 1, (c >> 2) & 1]
}

/// The axes other than `a`, in increasing order.
const OTHERS: [[usize; 2]; 3] = [[1, 2], [0, 2], [0, 1]];

/// The axis edge `e` runs along.
pub const fn edge_axis(e: usize) -> usize {
    e / 4
}

const fn edge_low(e: usize) -> usize {
    let a = e / 4;
    let r = e % 4;
    ((r & 1) << OTHERS[a][0]) | ((r >> 1) << OTHERS[a][1])
}

/// The low corner of each edge: the corner its owning cell sits at.
pub static EDGE_LOW: [u8; 12] = {
    let mut t = [0u8; 12];
    let mut e = 0;
    while e < 12 {
        t[e] = edge_low(e) as u8;
        e += 1;
    }
    t
};

/// The edge between corners `c0` and `c1`, which differ along one axis.
const fn edge_between(c0: usize, c1: usize) -> usize {
    let d = c0 ^ c1;
    let a = if d == 1 {
        0
    } else if d == 2 {
        1
    } else {
        2
    };
    let low = if c0 < c1 { c0 } else { c1 };
    let r = ((low >> OTHERS[a][0]) & 1) | (((low >> OTHERS[a][1]) & 1) << 1);
    4 * a + r
}

const fn face_corners(f: usize) -> [usize; 4] {
    let a = f / 2;
    let side = f % 2;
    // (u, w) cyclic after a, so u × w points along +a.
    let u = (a + 1) % 3;
    let w = (a + 2) % 3;
    let walk: [[usize; 2]; 4] = if side == 1 {
        [[0, 0], [1, 0], [1, 1], [0, 1]]
    } else {
        [[0, 0], [0, 1], [1, 1], [1, 0]]
    };
    let mut out = [0usize; 4];
    let mut m = 0;
    while m < 4 {
        out[m] = (side << a) | (walk[m][0] << u) | (walk[m][1] << w);
        m += 1;
    }
    out
}

/// The corners of each face, counter-clockwise seen from outside the cube.
pub static FACE_CORNERS: [[u8; 4]; 6] = {
    let mut t = [[0u8; 4]; 6];
    let mut f = 0;
    while f < 6 {
        let c = face_corners(f);
        let mut m = 0;
        while m < 4 {
            t[f][m] = c[m] as u8;
            m += 1;
        }
        f += 1;
    }
    t
};

const fn on_face(e: usize, f: usize) -> bool {
    let a = f / 2;
    edge_axis(e) != a && ((edge_low(e) >> a) & 1) == f % 2
}

const fn share_face(e0: usize, e1: usize) -> bool {
    let mut f = 0;
    while f < 6 {
        if on_face(e0, f) && on_face(e1, f) {
            return true;
        }
        f += 1;
    }
    false
}

const NONE: usize = usize::MAX;

/// For each crossing edge, the edge its face segment leads to (the face rule, oriented).
const fn segments(case: usize) -> [usize; 12] {
    let mut next = [NONE; 12];
    let mut f = 0;
    while f < 6 {
        let cs = face_corners(f);
        // Crossings in counter-clockwise order: (edge, is_entry).
        let mut edges = [0usize; 4];
        let mut entry = [false; 4];
        let mut n = 0;
        let mut m = 0;
        while m < 4 {
            let (c0, c1) = (cs[m], cs[(m + 1) % 4]);
            let (i0, i1) = ((case >> c0) & 1, (case >> c1) & 1);
            if i0 != i1 {
                edges[n] = edge_between(c0, c1);
                entry[n] = i1 == 1;
                n += 1;
            }
            m += 1;
        }
        // Crossings alternate entry / exit; an entry is joined to the exit right after it,
        // which keeps each inside corner of an ambiguous face to itself.
        let mut q = 0;
        while q < n {
            if entry[q] {
                next[edges[q]] = edges[(q + 1) % n];
            }
            q += 1;
        }
        f += 1;
    }
    next
}

/// The fan apex of a loop: the first vertex none of whose diagonals joins two edges of one
/// face (such a diagonal would lie in that face, where the neighbouring cube has no surface).
const fn fan_apex(lp: &[usize; 12], len: usize) -> usize {
    let mut r = 0;
    while r < len {
        let mut ok = true;
        let mut m = 2;
        while m + 1 < len {
            if share_face(lp[r], lp[(r + m) % len]) {
                ok = false;
            }
            m += 1;
        }
        if ok {
            return r;
        }
        r += 1;
    }
    0
}

/// The most triangles any case makes (five, as in the classic table).
pub const MAX_TRIS: usize = 5;

struct Cases {
    count: [u8; 256],
    tris: [[[u8; 3]; MAX_TRIS]; 256],
}

const fn build_cases() -> Cases {
    let mut count = [0u8; 256];
    let mut tris = [[[0u8; 3]; MAX_TRIS]; 256];
    let mut case = 0;
    while case < 256 {
        let next = segments(case);
        let mut done = [false; 12];
        let mut n = 0;
        let mut e = 0;
        while e < 12 {
            if next[e] != NONE && !done[e] {
                let mut lp = [0usize; 12];
                let mut len = 0;
                let mut v = e;
                loop {
                    lp[len] = v;
                    len += 1;
                    done[v] = true;
                    v = next[v];
                    if v == e {
                        break;
                    }
                }
                let r = fan_apex(&lp, len);
                let mut m = 1;
                while m + 1 < len {
                    tris[case][n] = [lp[r] as u8, lp[(r + m) % len] as u8, lp[(r + m + 1) % len] as u8];
                    n += 1;
                    m += 1;
                }
            }
            e += 1;
        }
        count[case] = n as u8;
        case += 1;
    }
    Cases { count, tris }
}

const CASES: Cases = build_cases();

/// Triangles per case.
pub static TRI_COUNT: [u8; 256] = CASES.count;

/// The triangles of each case as cube edges, `TRI_COUNT[case]` of them.
pub static TRI_EDGES: [[[u8; 3]; MAX_TRIS]; 256] = CASES.tris;

/// A cap item at or above this is the corner `item − CORNER` rather than an edge.
pub const CORNER: u8 = 12;

/// The most cap triangles one face makes.
pub const MAX_CAP_TRIS: usize = 3;

struct Caps {
    count: [[u8; 16]; 6],
    tris: [[[[u8; 3]; MAX_CAP_TRIS]; 16]; 6],
}

/// Whether corner `m` (mod 4) of a square case is inside.
const fn inside(sq: usize, m: usize) -> bool {
    (sq >> (m % 4)) & 1 == 1
}

const fn build_caps() -> Caps {
    let mut count = [[0u8; 16]; 6];
    let mut tris = [[[[0u8; 3]; MAX_CAP_TRIS]; 16]; 6];
    let mut f = 0;
    while f < 6 {
        let cs = face_corners(f);
        let mut sq = 0;
        while sq < 16 {
            let mut n = 0;
            if sq == 15 {
                let quad = [
                    CORNER + cs[0] as u8,
                    CORNER + cs[1] as u8,
                    CORNER + cs[2] as u8,
                    CORNER + cs[3] as u8,
                ];
                tris[f][sq][0] = [quad[0], quad[1], quad[2]];
                tris[f][sq][1] = [quad[0], quad[2], quad[3]];
                n = 2;
            } else {
                // One polygon per run of inside corners (counter-clockwise): the entry crossing,
                // the run's corners, the exit crossing; fanned from the entry.
                let mut m = 0;
                while m < 4 {
                    if inside(sq, m) && !inside(sq, m + 3) {
                        let mut poly = [0u8; 6];
                        let mut len = 1;
                        poly[0] = edge_between(cs[(m + 3) % 4], cs[m]) as u8;
                        let mut q = m;
                        while inside(sq, q) {
                            poly[len] = CORNER + cs[q % 4] as u8;
                            len += 1;
                            q += 1;
                        }
                        poly[len] = edge_between(cs[(q + 3) % 4], cs[q % 4]) as u8;
                        len += 1;
                        let mut t = 1;
                        while t + 1 < len {
                            tris[f][sq][n] = [poly[0], poly[t], poly[t + 1]];
                            n += 1;
                            t += 1;
                        }
                    }
                    m += 1;
                }
            }
            count[f][sq] = n as u8;
            sq += 1;
        }
        f += 1;
    }
    Caps { count, tris }
}

const CAPS: Caps = build_caps();

/// Cap triangles of face `f` by its square case: bit `m` set when `FACE_CORNERS[f][m]` is inside.
pub static CAP_COUNT: [[u8; 16]; 6] = CAPS.count;

/// The cap triangles: items below [`CORNER`] are cube edges, the others cube corners.
pub static CAP_TRIS: [[[[u8; 3]; MAX_CAP_TRIS]; 16]; 6] = CAPS.tris;

/// The square case of face `f` within cube case `case`.
#[inline]
pub fn square_case(case: u8, f: usize) -> usize {
    let cs = &FACE_CORNERS[f];
    let bit = |m: usize| ((case >> cs[m]) & 1) as usize;
    bit(0) | (bit(1) << 1) | (bit(2) << 2) | (bit(3) << 3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn pos(c: usize) -> [f64; 3] {
        corner_offset(c).map(|x| x as f64)
    }

    fn edge_mid(e: usize) -> [f64; 3] {
        let mut p = pos(EDGE_LOW[e] as usize);
        p[edge_axis(e)] += 0.5;
        p
    }

    #[test]
    fn edges_join_the_corners_they_name() {
        for (e, &low) in EDGE_LOW.iter().enumerate() {
            let low = low as usize;
            let high = low | (1 << edge_axis(e));
            assert_eq!(edge_between(low, high), e);
            assert_eq!((low >> edge_axis(e)) & 1, 0);
        }
    }

    #[test]
    fn faces_wind_counter_clockwise_from_outside() {
        for f in 0..6 {
            let cs = FACE_CORNERS[f].map(|c| pos(c as usize));
            let (a, b, c) = (cs[0], cs[1], cs[2]);
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let mut want = [0.0; 3];
            want[f / 2] = if f % 2 == 1 { 1.0 } else { -1.0 };
            assert_eq!(n, want, "face {f}");
        }
    }

    /// Each crossing edge is used, every non-crossing edge is not, and within a cube every
    /// triangle side is either shared by two of its triangles (in opposite directions) or lies
    /// on a face: the cube's surface is a set of disks bounded by the face segments.
    #[test]
    fn every_case_is_a_set_of_disks_bounded_by_the_face_segments() {
        let mut max = 0;
        for case in 0..256usize {
            let n = TRI_COUNT[case] as usize;
            max = max.max(n);
            let tris = &TRI_EDGES[case][..n];
            for (e, &low) in EDGE_LOW.iter().enumerate() {
                let low = low as usize;
                let high = low | (1 << edge_axis(e));
                let crossing = ((case >> low) & 1) != ((case >> high) & 1);
                let used = tris.iter().any(|t| t.contains(&(e as u8)));
                assert_eq!(crossing, used, "case {case} edge {e}");
            }
            let mut sides: HashMap<(u8, u8), i32> = HashMap::new();
            for t in tris {
                assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2]);
                for s in 0..3 {
                    *sides.entry((t[s], t[(s + 1) % 3])).or_default() += 1;
                }
            }
            for (&(a, b), &count) in &sides {
                assert_eq!(count, 1, "case {case}: side {a}->{b} used twice in one direction");
                if !sides.contains_key(&(b, a)) {
                    assert!(
                        share_face(a as usize, b as usize),
                        "case {case}: open side {a}->{b} not on a face"
                    );
                } else {
                    assert!(
                        !share_face(a as usize, b as usize),
                        "case {case}: diagonal {a}-{b} lies in a face"
                    );
                }
            }
        }
        assert_eq!(max, MAX_TRIS, "the table is as tight as the classic one");
        assert_eq!(TRI_COUNT[0], 0);
        assert_eq!(TRI_COUNT[255], 0);
        assert_eq!(TRI_COUNT[1], 1);
    }

    /// The crack-freeness argument itself: the open sides a cube leaves on a face depend only on
    /// that face's corners, and the neighbour across the face draws them reversed.
    #[test]
    fn neighbours_agree_on_every_shared_face() {
        // Open sides on face f of `case`, in the face's own corner numbering.
        let open_on = |case: usize, f: usize| -> Vec<(usize, usize)> {
            let n = TRI_COUNT[case] as usize;
            let tris = &TRI_EDGES[case][..n];
            let mut v = Vec::new();
            for t in tris {
                for s in 0..3 {
                    let (a, b) = (t[s] as usize, t[(s + 1) % 3] as usize);
                    if on_face(a, f) && on_face(b, f) {
                        v.push((a, b));
                    }
                }
            }
            v.sort();
            v
        };
        for axis in 0..3 {
            let (lo, hi) = (2 * axis, 2 * axis + 1);
            // The neighbour across face `hi` sees it as its face `lo`; corners map by clearing
            // the axis bit, edges by moving to the low side.
            let shift = |e: usize| {
                let low = EDGE_LOW[e] as usize & !(1 << axis);
                let high = low | (1 << edge_axis(e));
                edge_between(low, high)
            };
            for case in 0..256usize {
                let mine: Vec<(usize, usize)> = open_on(case, hi);
                // Every neighbour whose low face has these corners.
                let face_bits: usize = (0..8)
                    .filter(|&c| (c >> axis) & 1 == 1 && (case >> c) & 1 == 1)
                    .map(|c| 1 << (c & !(1 << axis)))
                    .sum();
                for other in 0..256usize {
                    let low_bits: usize = (0..8)
                        .filter(|&c| (c >> axis) & 1 == 0)
                        .map(|c| ((other >> c) & 1) << c)
                        .sum();
                    if low_bits != face_bits {
                        continue;
                    }
                    let mut theirs: Vec<(usize, usize)> = open_on(other, lo).into_iter().map(|(a, b)| (b, a)).collect();
                    theirs.sort();
                    let mut shifted: Vec<(usize, usize)> = mine.iter().map(|&(a, b)| (shift(a), shift(b))).collect();
                    shifted.sort();
                    assert_eq!(shifted, theirs, "axis {axis}: case {case} against {other}");
                }
            }
        }
    }

    #[test]
    fn single_corner_triangles_point_away_from_the_inside() {
        for c in 0..8usize {
            let case = 1usize << c;
            assert_eq!(TRI_COUNT[case], 1);
            let t = TRI_EDGES[case][0].map(|e| edge_mid(e as usize));
            let u = [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]];
            let v = [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            let p = pos(c);
            let away = [0.5 - p[0], 0.5 - p[1], 0.5 - p[2]];
            assert!(n[0] * away[0] + n[1] * away[1] + n[2] * away[2] > 0.0, "corner {c}");
            // The complement points the other way: out of the inside, towards corner c.
            let t = TRI_EDGES[255 - case][0].map(|e| edge_mid(e as usize));
            let u = [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]];
            let v = [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]];
            let n = [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ];
            assert!(
                n[0] * away[0] + n[1] * away[1] + n[2] * away[2] < 0.0,
                "complement of corner {c}"
            );
        }
    }

    #[test]
    fn caps_close_the_segments_on_their_face() {
        for f in 0..6 {
            for sq in 0..16usize {
                // A cube case with these face corners and every other corner outside.
                let case: usize = (0..4)
                    .filter(|&m| (sq >> m) & 1 == 1)
                    .map(|m| 1 << FACE_CORNERS[f][m])
                    .sum();
                let n = CAP_COUNT[f][sq] as usize;
                let inside = (sq as u32).count_ones() as usize;
                let want = match inside {
                    0 => 0,
                    4 => 2,
                    2 if sq == 0b0101 || sq == 0b1010 => 2,
                    k => k,
                };
                assert_eq!(n, want, "face {f} square {sq:04b}");
                // Cap sides joining two edge crossings are exactly the cube's face segments, reversed.
                let mut cap: Vec<(u8, u8)> = Vec::new();
                for t in &CAP_TRIS[f][sq][..n] {
                    for s in 0..3 {
                        let (a, b) = (t[s], t[(s + 1) % 3]);
                        if a < CORNER && b < CORNER {
                            cap.push((b, a));
                        }
                    }
                }
                cap.sort();
                let mut wall: Vec<(u8, u8)> = Vec::new();
                for t in &TRI_EDGES[case][..TRI_COUNT[case] as usize] {
                    for s in 0..3 {
                        let (a, b) = (t[s], t[(s + 1) % 3]);
                        if on_face(a as usize, f) && on_face(b as usize, f) {
                            wall.push((a, b));
                        }
                    }
                }
                wall.sort();
                assert_eq!(cap, wall, "face {f} square {sq:04b}");
            }
        }
    }
}

//! The tiling drawn in the Poincaré disk (the paper's Fig. 10a): a small rasteriser that folds
//! every pixel into the triangle T and draws the part of the tiling that T holds.
//!
//! Triangles of the (2,4,6) tiling are shaded by the parity of the reflections that fold them
//! onto T (so the 96 triangles of a genus-3 unit alternate), T itself is red, and one tile of
//! the tiling, the one centred on the first corner of T that carries a tile (A, then B, then C),
//! is orange (for a dual: the tile about the generator point). Edges are the images of the
//! generator's segments to its feet on the active mirrors (for a dual, of the active sides),
//! drawn at a constant width in pixels: a hyperbolic width scaled by the disk's conformal
//! factor 2/(1 − |z|²).

use super::map::Triangle;
use super::wythoff::{geodesic, Wythoff, MIRRORS};
use crate::exact::complex::Complex;
use rayon::prelude::*;

/// The largest image side, pixels: a 4096² RGBA image is 64 MiB.
pub const MAX_DISK_SIZE: u32 = 4096;

/// φ_a(z) = (z − a)/(1 − āz), the disk automorphism taking a to 0.
fn to_origin(a: Complex, z: Complex) -> Complex {
    (z - a) / (1.0 - a.conj() * z)
}

/// Hyperbolic distance between two points of the disk.
fn distance(a: Complex, b: Complex) -> f64 {
    2.0 * to_origin(a, b).abs().min(1.0 - 1e-16).atanh()
}

/// Hyperbolic distance from z to the geodesic segment [a, b].
fn segment_distance(a: Complex, b: Complex, z: Complex) -> f64 {
    // With a at 0 the segment is a radius towards w; the foot of the perpendicular from z'
    // lies on it when the projection of z' on its direction falls between 0 and |w|.
    let (w, zp) = (to_origin(a, b), to_origin(a, z));
    if w.abs() == 0.0 {
        return distance(a, z);
    }
    let u = w / w.abs();
    let t = (zp * u.conj()).re;
    if t <= 0.0 || t >= w.abs() {
        return distance(a, z).min(distance(b, z));
    }
    (2.0 * (zp * u.conj()).im.abs() / (1.0 - zp.norm())).asinh()
}

/// Which side of the geodesic through a and b z is on (the sign of a cross product once a is
/// moved to the origin).
fn side(a: Complex, b: Complex, z: Complex) -> f64 {
    let (w, zp) = (to_origin(a, b), to_origin(a, z));
    (zp * w.conj()).im
}

/// Whether z is in the convex geodesic polygon with these corners (in either orientation).
fn inside(poly: &[Complex], z: Complex) -> bool {
    let mut pos = false;
    let mut neg = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a - b).abs() < 1e-12 {
            continue;
        }
        let s = side(a, b, z);
        pos |= s > 1e-12;
        neg |= s < -1e-12;
    }
    !(pos && neg)
}

/// Apply the reflections of a fold's word to z: r₁ … r_k (z).
fn unfold(t: &Triangle, word: &[super::map::Side], mut z: Complex) -> Complex {
    for &r in word.iter().rev() {
        z = t.reflect(r, z);
    }
    z
}

/// A picture of the disk: `size` × `size` opaque RGBA pixels, row by row from the top (a
/// `render::Image` for the writers).
#[derive(Clone, Debug, PartialEq)]
pub struct Disk {
    /// Width and height, pixels.
    pub size: u32,
    /// size × size × 4 bytes.
    pub rgba: Vec<u8>,
}

impl Disk {
    /// The pixel at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = 4 * (y as usize * self.size as usize + x as usize);
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]]
    }
}

/// The tiling drawn in the Poincaré disk, `size` pixels square, 2 × 2 samples per pixel.
pub fn draw(tiling: &Wythoff, size: u32) -> Disk {
    let t = Triangle::new();
    let p = tiling.generator(&t);
    // The tiling's edges inside T, as geodesic segments: from p to its feet on the active
    // mirrors, or for a dual the active sides themselves.
    let corners = super::wythoff::corners(&t);
    let segments: Vec<(Complex, Complex)> = (0..3)
        .filter(|&m| tiling.active[m])
        .map(|m| {
            if tiling.dual {
                let on: Vec<Complex> = corners.iter().filter(|c| c.2.contains(&m)).map(|c| c.0).collect();
                (on[0], on[1])
            } else {
                (p, geodesic(p, t.reflect(MIRRORS[m], p), 0.5))
            }
        })
        .collect();
    // The tile pieces in T: corner, the feet on its two mirrors (or p where a mirror is off).
    // A dual has one tile over all of T, the one about p.
    let foot = |m: usize| {
        if tiling.active[m] {
            geodesic(p, t.reflect(MIRRORS[m], p), 0.5)
        } else {
            p
        }
    };
    let pieces: Vec<(Complex, Vec<Complex>)> = if tiling.dual {
        vec![(p, corners.iter().map(|c| c.0).collect())]
    } else {
        corners
            .iter()
            .filter(|(c, order, through)| {
                let n = through.iter().filter(|&&m| tiling.active[m]).count();
                (*c - p).abs() > 1e-12 && (n == 2 || (n == 1 && *order > 2))
            })
            .map(|&(c, _, [m1, m2])| (c, vec![c, foot(m1), p, foot(m2)]))
            .collect()
    };
    let chosen = pieces.first().map(|(c, _)| *c);
    let n = size as usize;
    let half_pixel = 1.0 / size as f64;
    let colour = |z: Complex| -> [u8; 3] {
        if z.norm() >= 1.0 {
            return [255, 255, 255];
        }
        let (zt, word) = t.fold(z);
        let line = 1.2 * 2.0 * half_pixel * 2.0 / (1.0 - z.norm());
        if segments.iter().any(|&(a, b)| segment_distance(a, b, zt) < line) {
            return [25, 25, 45];
        }
        let odd = word.len() % 2 == 1;
        if word.is_empty() {
            return [215, 70, 50];
        }
        let tile = pieces.iter().find(|(_, poly)| inside(poly, zt)).map(|(c, _)| *c);
        if let (Some(c), Some(k)) = (tile, chosen) {
            if c == k && (unfold(&t, &word, c) - k).abs() < 1e-9 {
                return if odd { [240, 160, 80] } else { [250, 185, 110] };
            }
        }
        if odd {
            [222, 228, 238]
        } else {
            [248, 249, 252]
        }
    };
    let mut rgba = vec![0u8; 4 * n * n];
    rgba.par_chunks_mut(4 * n).enumerate().for_each(|(y, row)| {
        for x in 0..n {
            let mut acc = [0u32; 3];
            for (dx, dy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let z = Complex::new(
                    (x as f64 + dx) * 2.0 * half_pixel - 1.0,
                    1.0 - (y as f64 + dy) * 2.0 * half_pixel,
                );
                let c = colour(z);
                for k in 0..3 {
                    acc[k] += u32::from(c[k]);
                }
            }
            let px = &mut row[4 * x..4 * x + 4];
            for k in 0..3 {
                px[k] = (acc[k] / 4) as u8;
            }
            px[3] = 255;
        }
    });
    Disk { size, rgba }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_disk_shows_the_fundamental_triangle_the_tile_and_the_edges() {
        let img = draw(&Wythoff::by_name("{6,4}").unwrap(), 200);
        let at = |z: Complex| {
            let x = ((z.re + 1.0) / 2.0 * 200.0) as u32;
            let y = ((1.0 - z.im) / 2.0 * 200.0) as u32;
            img.pixel(x, y)
        };
        // Inside T, off the edges (which run along AC for {6,4}): red.
        assert_eq!(at(Complex::new(0.35, 0.05)), [215, 70, 50, 255]);
        // Outside the disk: white.
        assert_eq!(img.pixel(0, 0), [255, 255, 255, 255]);
        // The hexagon about B, across AB from T: orange.
        let px = at(Complex::new(0.4, -0.04));
        assert!(px[0] > 230 && px[2] < 130, "{px:?}");
    }
}

//! FFT convolution of sampled periodic fields: ∭ over one cell of a(q) b(r − q) dq (§3.2.6),
//! "implemented based on Fast Fourier Transform" as the paper's §6 suggests.
//!
//! Planning is apart from execution, in the style of rustfft: an [`Fft3Planner`] makes (and
//! caches) one [`Fft3`] per grid shape, a plan that executes any number of transforms and
//! convolutions of that shape. A 3D transform of real samples is a real-to-complex FFT along z
//! (realfft), then complex FFTs along y and x (rustfft), so a spectrum holds only the
//! non-negative z frequencies: `nx · ny · (nz/2 + 1)` complex values, the *half-spectrum*.
//!
//! Work is parallel over lines with rayon: the z and y passes run slab by slab (one x plane
//! each, small enough to stay in cache), the x pass gathers blocks of columns (about 64 KiB of
//! x lines each) so that its strided reads come in whole cache lines. A convolution needs one
//! half-spectrum per operand and nothing else of its size: the x passes of both operands,
//! their product and the inverse x pass are fused into one sweep over the blocks.
//!
//! Any grid size works. rustfft is fastest for sizes of the form 2^a 3^b 5^c 7^d; a large
//! prime factor goes through Bluestein's algorithm, a few times slower but still O(n log n).
//!
//! # Numerics
//! The transforms run in the caller's precision `T` (f32 or f64). The FFT's rounding error is
//! O(ε log₂ N) relative to the l2 norms involved, so a convolution in f32 (ε = 1.2·10⁻⁷) has a
//! maximum error below `4 ε log₂ N · (V/N) ‖a‖₂ ‖b‖₂`, 1.1·10⁻⁵ of `(V/N) ‖a‖₂ ‖b‖₂` at 256³;
//! the tests hold this bound on random data, where the error measured is about 4·10⁻⁷ of the
//! result's largest value at 64³ to 256³. In f64 the same bound is 2·10⁻¹⁴ of that scale. The
//! spectral module computes in f64.

use rayon::prelude::*;
use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
pub use rustfft::num_complex::Complex;
use rustfft::{Fft, FftNum, FftPlanner};
use std::collections::HashMap;
use std::sync::Arc;

/// A transform or convolution that cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FftError {
    /// A grid with no samples along some axis.
    #[error("cannot transform a {}×{}×{} grid: every axis needs at least one sample", .shape[0], .shape[1], .shape[2])]
    EmptyShape {
        /// The shape asked for.
        shape: [usize; 3],
    },
    /// A grid whose sample count overflows what can be indexed.
    #[error("a {}×{}×{} grid is too large to transform in memory: use fewer samples", .shape[0], .shape[1], .shape[2])]
    TooLarge {
        /// The shape asked for.
        shape: [usize; 3],
    },
    /// A buffer of the wrong length.
    #[error("{what} holds {got} values but a {}×{}×{} grid needs {expected} (one per sample, C order, z fastest; spectra hold nx·ny·(nz/2+1))", .shape[0], .shape[1], .shape[2])]
    Length {
        /// Which buffer: "a", "b", "the output", "the spectrum".
        what: &'static str,
        /// Values it should hold.
        expected: usize,
        /// Values it holds.
        got: usize,
        /// The plan's grid shape.
        shape: [usize; 3],
    },
    /// A cell volume that is not positive and finite.
    #[error("the physical cell volume must be positive and finite, not {volume}: check the model's `cell` lengths")]
    Volume {
        /// The volume given.
        volume: f64,
    },
    /// A failure inside realfft: a bug in cand-gpu.
    #[error("internal FFT error: {0} (please report it)")]
    Internal(String),
}

fn internal(e: realfft::FftError) -> FftError {
    FftError::Internal(e.to_string())
}

/// Makes [`Fft3`] plans and caches them by shape, as rustfft's planner does for 1D lengths.
pub struct Fft3Planner<T: FftNum> {
    real: RealFftPlanner<T>,
    complex: FftPlanner<T>,
    cache: HashMap<[usize; 3], Arc<Fft3<T>>>,
}

impl<T: FftNum> Default for Fft3Planner<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: FftNum> Fft3Planner<T> {
    /// A planner with an empty cache.
    pub fn new() -> Self {
        Fft3Planner {
            real: RealFftPlanner::new(),
            complex: FftPlanner::new(),
            cache: HashMap::new(),
        }
    }

    /// The plan for grids of `shape` = `[nx, ny, nz]` samples (C order, z fastest); a second
    /// call for the same shape returns the cached plan.
    ///
    /// # Errors
    /// [`FftError::EmptyShape`] when an axis has no sample, [`FftError::TooLarge`] when the
    /// half-spectrum cannot be indexed.
    pub fn plan(&mut self, shape: [usize; 3]) -> Result<Arc<Fft3<T>>, FftError> {
        if let Some(p) = self.cache.get(&shape) {
            return Ok(Arc::clone(p));
        }
        if shape.contains(&0) {
            return Err(FftError::EmptyShape { shape });
        }
        let [nx, ny, nz] = shape;
        let nzc = nz / 2 + 1;
        nx.checked_mul(ny)
            .and_then(|n| n.checked_mul(nz.max(2 * nzc)))
            .and_then(|n| n.checked_mul(2 * std::mem::size_of::<T>()))
            .ok_or(FftError::TooLarge { shape })?;
        let r2c = self.real.plan_fft_forward(nz);
        let c2r = self.real.plan_fft_inverse(nz);
        let fy = self.complex.plan_fft_forward(ny);
        let iy = self.complex.plan_fft_inverse(ny);
        let fx = self.complex.plan_fft_forward(nx);
        let ix = self.complex.plan_fft_inverse(nx);
        let scratch = [
            r2c.get_scratch_len(),
            c2r.get_scratch_len(),
            fy.get_inplace_scratch_len(),
            iy.get_inplace_scratch_len(),
            fx.get_inplace_scratch_len(),
            ix.get_inplace_scratch_len(),
        ]
        .into_iter()
        .max()
        .unwrap_or(0);
        // About 64 KiB of x lines per operand per block, whole cache lines of columns.
        let line_bytes = nx * 2 * std::mem::size_of::<T>();
        let width = ((64 << 10) / line_bytes).max(1).next_multiple_of(LINE).min(ny * nzc);
        let plan = Arc::new(Fft3 {
            shape,
            nzc,
            width,
            r2c,
            c2r,
            fy,
            iy,
            fx,
            ix,
            scratch,
        });
        self.cache.insert(shape, Arc::clone(&plan));
        Ok(plan)
    }
}

/// A 3D real FFT plan for one grid shape: forward and inverse transforms and convolutions, any
/// number of times, from any thread.
///
/// Transforms are unnormalised, as rustfft's are: `inverse(forward(x)) = N x` with N the
/// number of samples. Bin `(kx, ky, kz)`, `kz` in `0..=nz/2`, holds
/// Σ x(i, j, k) e^{−2πi(kx·i/nx + ky·j/ny + kz·k/nz)} at [`index`](Self::index)`(kx, ky, kz)`:
/// the half-spectrum is stored `[kx][kz][ky]`, ky fastest, the order the y pass leaves it in,
/// which saves a transposition per slab each way.
pub struct Fft3<T: FftNum> {
    shape: [usize; 3],
    nzc: usize,
    /// Columns per block of the x pass: a block of both operands stays in L2.
    width: usize,
    r2c: Arc<dyn RealToComplex<T>>,
    c2r: Arc<dyn ComplexToReal<T>>,
    fy: Arc<dyn Fft<T>>,
    iy: Arc<dyn Fft<T>>,
    fx: Arc<dyn Fft<T>>,
    ix: Arc<dyn Fft<T>>,
    scratch: usize,
}

impl<T: FftNum> std::fmt::Debug for Fft3<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fft3")
            .field("shape", &self.shape)
            .field("x_block_columns", &self.width)
            .finish_non_exhaustive()
    }
}

/// Rows moved together between a row buffer and a slab, and columns moved together by the x
/// pass's gather: 8 complex f32 are one cache line, written whole while it is hot.
const LINE: usize = 8;

/// One thread's buffers: a real row, [`LINE`] complex rows, two blocks of x lines and the FFT
/// scratch.
struct Work<T> {
    row: Vec<T>,
    rows: Vec<Complex<T>>,
    block: Vec<Complex<T>>,
    other: Vec<Complex<T>>,
    fft: Vec<Complex<T>>,
}

impl<T: FftNum> Fft3<T> {
    /// Samples along x, y and z.
    pub fn shape(&self) -> [usize; 3] {
        self.shape
    }

    /// Samples in the grid: nx · ny · nz.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Never true: a plan has at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The half-spectrum's extent along x, y and z: `[nx, ny, nz/2 + 1]`.
    pub fn spectrum_shape(&self) -> [usize; 3] {
        [self.shape[0], self.shape[1], self.nzc]
    }

    /// Complex values in a half-spectrum: nx · ny · (nz/2 + 1).
    pub fn spectrum_len(&self) -> usize {
        self.shape[0] * self.shape[1] * self.nzc
    }

    /// Where bin `(kx, ky, kz)` is stored in a half-spectrum (`kz ≤ nz/2`).
    #[inline]
    pub fn index(&self, kx: usize, ky: usize, kz: usize) -> usize {
        (kx * self.nzc + kz) * self.shape[1] + ky
    }

    fn work(&self) -> Work<T> {
        let [nx, _, nz] = self.shape;
        let zero = Complex::new(T::zero(), T::zero());
        Work {
            row: vec![T::zero(); nz],
            rows: vec![zero; LINE * self.nzc],
            block: vec![zero; self.width * nx],
            other: vec![zero; self.width * nx],
            fft: vec![zero; self.scratch],
        }
    }

    fn check(&self, what: &'static str, got: usize, expected: usize) -> Result<(), FftError> {
        if got == expected {
            Ok(())
        } else {
            Err(FftError::Length {
                what,
                expected,
                got,
                shape: self.shape,
            })
        }
    }

    /// The forward transform of `input` (one value per sample) into `spectrum`.
    ///
    /// # Errors
    /// [`FftError::Length`] when a buffer does not fit the plan's shape.
    pub fn forward(&self, input: &[T], spectrum: &mut [Complex<T>]) -> Result<(), FftError> {
        self.check("the input", input.len(), self.len())?;
        self.check("the spectrum", spectrum.len(), self.spectrum_len())?;
        self.slabs_forward(input, spectrum)?;
        self.x_pass(spectrum, &self.fx);
        Ok(())
    }

    /// The inverse transform of `spectrum` into `output`; the spectrum is used as scratch
    /// space and holds garbage afterwards. The imaginary parts of the bins that must be real
    /// for a real output (kz = 0 and, for even nz, kz = nz/2 after the x and y passes) are
    /// ignored.
    ///
    /// # Errors
    /// [`FftError::Length`] when a buffer does not fit the plan's shape.
    pub fn inverse(&self, spectrum: &mut [Complex<T>], output: &mut [T]) -> Result<(), FftError> {
        self.check("the spectrum", spectrum.len(), self.spectrum_len())?;
        self.check("the output", output.len(), self.len())?;
        self.x_pass(spectrum, &self.ix);
        self.slabs_inverse(spectrum, output)
    }

    /// The circular convolution of `a` and `b` times `scale`, into `out`:
    /// `out(r) = scale · Σ_q a(q) b(r − q)` with indices taken modulo the shape. `spec_a` and
    /// `spec_b` are scratch half-spectra ([`spectrum_len`](Self::spectrum_len) each).
    ///
    /// # Errors
    /// [`FftError::Length`] when a buffer does not fit the plan's shape.
    pub fn convolve(
        &self,
        a: &[T],
        b: &[T],
        scale: T,
        spec_a: &mut [Complex<T>],
        spec_b: &mut [Complex<T>],
        out: &mut [T],
    ) -> Result<(), FftError> {
        let n = self.len();
        self.check("a", a.len(), n)?;
        self.check("b", b.len(), n)?;
        self.check("the output", out.len(), n)?;
        self.check("the first spectrum", spec_a.len(), self.spectrum_len())?;
        self.check("the second spectrum", spec_b.len(), self.spectrum_len())?;
        self.slabs_forward(a, spec_a)?;
        self.slabs_forward(b, spec_b)?;
        // The unnormalised round trip multiplies by N, hence scale / N.
        let scale = scale / T::from_usize(n).unwrap_or_else(T::one);
        let nx = self.shape[0];
        let blocks_a = self.column_blocks(spec_a);
        let blocks_b = self.column_blocks(spec_b);
        let jobs = min_len(blocks_a.len());
        // One sweep: the x pass of both operands, their product and the inverse x pass.
        blocks_a.into_par_iter().zip(blocks_b).with_min_len(jobs).for_each_init(
            || self.work(),
            |w, (mut ca, cb)| {
                let len = ca.first().map_or(0, |p| p.len()) * nx;
                let (block, other) = (&mut w.block[..len], &mut w.other[..len]);
                gather(&ca, block, nx);
                gather(&cb, other, nx);
                self.fx.process_with_scratch(block, &mut w.fft);
                self.fx.process_with_scratch(other, &mut w.fft);
                for (p, q) in block.iter_mut().zip(other.iter()) {
                    *p = *p * *q * scale;
                }
                self.ix.process_with_scratch(block, &mut w.fft);
                scatter(block, &mut ca, nx);
            },
        );
        self.slabs_inverse(spec_a, out)
    }

    /// z (real-to-complex) and y passes, one x plane at a time.
    fn slabs_forward(&self, input: &[T], spectrum: &mut [Complex<T>]) -> Result<(), FftError> {
        let [nx, ny, nz] = self.shape;
        let nzc = self.nzc;
        spectrum
            .par_chunks_mut(ny * nzc)
            .zip(input.par_chunks(ny * nz))
            .with_min_len(min_len(nx))
            .try_for_each_init(
                || self.work(),
                |w, (slab, plane)| {
                    for y0 in (0..ny).step_by(LINE) {
                        let rows = LINE.min(ny - y0);
                        for r in 0..rows {
                            // realfft uses its input as scratch; the caller's samples stay intact.
                            w.row.copy_from_slice(&plane[(y0 + r) * nz..(y0 + r + 1) * nz]);
                            let dst = &mut w.rows[r * nzc..(r + 1) * nzc];
                            self.r2c
                                .process_with_scratch(&mut w.row, dst, &mut w.fft)
                                .map_err(internal)?;
                        }
                        // Into the slab's [kz][ky] order, a cache line of ky at a time.
                        for kz in 0..nzc {
                            let dst = &mut slab[kz * ny + y0..kz * ny + y0 + rows];
                            for (r, d) in dst.iter_mut().enumerate() {
                                *d = w.rows[r * nzc + kz];
                            }
                        }
                    }
                    if ny > 1 {
                        self.fy.process_with_scratch(slab, &mut w.fft);
                    }
                    Ok(())
                },
            )
    }

    /// y and z (complex-to-real) inverse passes, one x plane at a time.
    fn slabs_inverse(&self, spectrum: &mut [Complex<T>], output: &mut [T]) -> Result<(), FftError> {
        let [nx, ny, nz] = self.shape;
        let nzc = self.nzc;
        let nyquist = nz % 2 == 0;
        spectrum
            .par_chunks_mut(ny * nzc)
            .zip(output.par_chunks_mut(ny * nz))
            .with_min_len(min_len(nx))
            .try_for_each_init(
                || self.work(),
                |w, (slab, plane)| {
                    if ny > 1 {
                        self.iy.process_with_scratch(slab, &mut w.fft);
                    }
                    for y0 in (0..ny).step_by(LINE) {
                        let rows = LINE.min(ny - y0);
                        for kz in 0..nzc {
                            let src = &slab[kz * ny + y0..kz * ny + y0 + rows];
                            for (r, s) in src.iter().enumerate() {
                                w.rows[r * nzc + kz] = *s;
                            }
                        }
                        for r in 0..rows {
                            let src = &mut w.rows[r * nzc..(r + 1) * nzc];
                            // These bins are real for a real field; what rounding leaves in their
                            // imaginary parts is noise, and realfft refuses it.
                            src[0].im = T::zero();
                            if nyquist {
                                src[nzc - 1].im = T::zero();
                            }
                            let dst = &mut plane[(y0 + r) * nz..(y0 + r + 1) * nz];
                            self.c2r.process_with_scratch(src, dst, &mut w.fft).map_err(internal)?;
                        }
                    }
                    Ok(())
                },
            )
    }

    /// An in-place FFT along x of every column, one block of columns at a time.
    fn x_pass(&self, spectrum: &mut [Complex<T>], fft: &Arc<dyn Fft<T>>) {
        let nx = self.shape[0];
        if nx == 1 {
            return;
        }
        let blocks = self.column_blocks(spectrum);
        let jobs = min_len(blocks.len());
        blocks.into_par_iter().with_min_len(jobs).for_each_init(
            || self.work(),
            |w, mut cols| {
                let block = &mut w.block[..cols.first().map_or(0, |p| p.len()) * nx];
                gather(&cols, block, nx);
                fft.process_with_scratch(block, &mut w.fft);
                scatter(block, &mut cols, nx);
            },
        );
    }

    /// The half-spectrum cut into blocks of [`width`](Self) columns: block j holds, for each x
    /// plane, that plane's values `j·width .. (j+1)·width`. Every column is one x line, so the
    /// x pass can work on disjoint blocks in parallel without sharing mutable memory.
    fn column_blocks<'s>(&self, spectrum: &'s mut [Complex<T>]) -> Vec<Vec<&'s mut [Complex<T>]>> {
        let [nx, ny, _] = self.shape;
        let plane = ny * self.nzc;
        let mut blocks: Vec<Vec<&mut [Complex<T>]>> = (0..plane.div_ceil(self.width))
            .map(|_| Vec::with_capacity(nx))
            .collect();
        for values in spectrum.chunks_exact_mut(plane) {
            for (block, piece) in blocks.iter_mut().zip(values.chunks_mut(self.width)) {
                block.push(piece);
            }
        }
        blocks
    }
}

/// The least number of items per rayon job: a few jobs per thread balance the load, and each
/// job allocates its own buffers once.
fn min_len(items: usize) -> usize {
    (items / (4 * rayon::current_num_threads())).max(1)
}

/// Copies the column pieces (one per x) into `block` as contiguous x lines: `block[c·nx + x]`,
/// [`LINE`] values of x at a time.
fn gather<C: Copy>(cols: &[&mut [C]], block: &mut [C], nx: usize) {
    for (g, group) in cols.chunks(LINE).enumerate() {
        let x0 = g * LINE;
        for c in 0..group.first().map_or(0, |p| p.len()) {
            let dst = &mut block[c * nx + x0..c * nx + x0 + group.len()];
            for (d, piece) in dst.iter_mut().zip(group) {
                *d = piece[c];
            }
        }
    }
}

/// The inverse of [`gather`].
fn scatter<C: Copy>(block: &[C], cols: &mut [&mut [C]], nx: usize) {
    for (g, group) in cols.chunks_mut(LINE).enumerate() {
        let x0 = g * LINE;
        for c in 0..group.first().map_or(0, |p| p.len()) {
            let src = &block[c * nx + x0..c * nx + x0 + group.len()];
            for (s, piece) in src.iter().zip(group.iter_mut()) {
                piece[c] = *s;
            }
        }
    }
}

/// The convolution ∭ over one cell of a(q) b(r − q) dq of two sampled periodic fields, reusing
/// one plan and its two half-spectra across calls.
///
/// The samples must tile whole periodic cells (the far endpoint excluded, as a
/// [`Domain`](crate::Domain) samples them), and `cell_volume` is the physical volume of one
/// cell. The integral is approximated by the rectangle rule, exact for band-limited fields
/// sampled above their Nyquist rate: the circular sum times V/N, with N the samples in the
/// grid. (Over c whole cells the circular sum is c times one cell's, and N is c times one
/// cell's samples, so V/N gives one cell's integral either way.)
pub struct Convolver<T: FftNum> {
    plan: Arc<Fft3<T>>,
    scale: T,
    spec_a: Vec<Complex<T>>,
    spec_b: Vec<Complex<T>>,
}

impl<T: FftNum> Convolver<T> {
    /// A convolver for `plan`'s shape and a cell of physical volume `cell_volume`.
    ///
    /// # Errors
    /// [`FftError::Volume`] when the volume is not positive and finite.
    pub fn new(plan: Arc<Fft3<T>>, cell_volume: f64) -> Result<Self, FftError> {
        if !(cell_volume.is_finite() && cell_volume > 0.0) {
            return Err(FftError::Volume { volume: cell_volume });
        }
        let zero = Complex::new(T::zero(), T::zero());
        let n = plan.spectrum_len();
        let scale = T::from_f64(cell_volume / plan.len() as f64).unwrap_or_else(T::one);
        Ok(Convolver {
            plan,
            scale,
            spec_a: vec![zero; n],
            spec_b: vec![zero; n],
        })
    }

    /// The plan this convolver executes.
    pub fn plan(&self) -> &Arc<Fft3<T>> {
        &self.plan
    }

    /// Writes the convolution of `a` and `b` into `out` (each one value per sample, C order).
    ///
    /// # Errors
    /// [`FftError::Length`] when a buffer does not hold one value per sample.
    pub fn convolve(&mut self, a: &[T], b: &[T], out: &mut [T]) -> Result<(), FftError> {
        self.plan
            .convolve(a, b, self.scale, &mut self.spec_a, &mut self.spec_b, out)
    }
}

/// The convolution of two sampled periodic fields of `shape`, in one call: plans, allocates
/// and runs a [`Convolver`]. Use a `Convolver` to convolve many fields of one shape.
///
/// ```
/// use cand_gpu::fft::conv;
/// // cos 2πx ⊗ cos 2πx = ½ cos 2πx over a unit cell.
/// let n = 8;
/// let a: Vec<f64> = (0..n * n * n).map(|i| (std::f64::consts::TAU * (i / (n * n)) as f64 / n as f64).cos()).collect();
/// let c = conv(&a, &a, [n, n, n], 1.0).unwrap();
/// assert!((c[0] - 0.5).abs() < 1e-12);
/// ```
///
/// # Errors
/// [`FftError`] for an empty or oversized shape, buffers that do not fit it, or a cell volume
/// that is not positive and finite.
pub fn conv<T: FftNum>(a: &[T], b: &[T], shape: [usize; 3], cell_volume: f64) -> Result<Vec<T>, FftError> {
    let plan = Fft3Planner::new().plan(shape)?;
    let mut out = vec![T::zero(); plan.len()];
    Convolver::new(plan, cell_volume)?.convolve(a, b, &mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// The naive 3D DFT, stored as the plans store half-spectra: the oracle.
    fn dft(x: &[f64], shape: [usize; 3]) -> Vec<Complex<f64>> {
        let [nx, ny, nz] = shape;
        let nzc = nz / 2 + 1;
        let mut out = vec![Complex::new(0.0, 0.0); nx * ny * nzc];
        for kx in 0..nx {
            for ky in 0..ny {
                for kz in 0..nzc {
                    let mut s = Complex::new(0.0, 0.0);
                    for i in 0..nx {
                        for j in 0..ny {
                            for k in 0..nz {
                                let ph = -TAU
                                    * ((kx * i) as f64 / nx as f64
                                        + (ky * j) as f64 / ny as f64
                                        + (kz * k) as f64 / nz as f64);
                                s += Complex::from_polar(x[(i * ny + j) * nz + k], ph);
                            }
                        }
                    }
                    out[(kx * nzc + kz) * ny + ky] = s;
                }
            }
        }
        out
    }

    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect()
    }

    #[test]
    fn forward_matches_the_naive_dft_and_inverse_undoes_it() {
        let mut planner = Fft3Planner::<f64>::new();
        for shape in [[5, 6, 7], [1, 1, 1], [2, 3, 4], [4, 1, 6], [3, 5, 1]] {
            let plan = planner.plan(shape).unwrap();
            let x = noise(plan.len(), 7);
            let mut spec = vec![Complex::new(f64::NAN, f64::NAN); plan.spectrum_len()];
            plan.forward(&x, &mut spec).unwrap();
            let want = dft(&x, shape);
            for (g, w) in spec.iter().zip(&want) {
                assert!((g - w).norm() < 1e-12 * plan.len() as f64, "{shape:?}: {g} vs {w}");
            }
            let mut back = vec![f64::NAN; plan.len()];
            plan.inverse(&mut spec, &mut back).unwrap();
            for (b, v) in back.iter().zip(&x) {
                assert!((b / plan.len() as f64 - v).abs() < 1e-13, "{shape:?}");
            }
        }
    }

    /// cos 2π(k·i/n) has one bin in the half-spectrum, N/2 at k: checks the storage order on
    /// grids whose x pass takes several blocks of columns, the last one narrower.
    fn one_tone<T: FftNum + Into<f64>>(shape: [usize; 3], k: [usize; 3]) {
        let plan = Fft3Planner::<T>::new().plan(shape).unwrap();
        assert!(plan.width < shape[1] * plan.nzc, "{shape:?} takes several blocks");
        let x: Vec<T> = (0..plan.len())
            .map(|n| {
                let i = [n / (shape[1] * shape[2]), (n / shape[2]) % shape[1], n % shape[2]];
                let ph: f64 = (0..3).map(|a| (k[a] * i[a]) as f64 / shape[a] as f64).sum();
                T::from_f64((TAU * ph).cos()).unwrap()
            })
            .collect();
        let mut spec = vec![Complex::new(T::zero(), T::zero()); plan.spectrum_len()];
        plan.forward(&x, &mut spec).unwrap();
        let peak = plan.index(k[0], k[1], k[2]);
        let n = plan.len() as f64;
        for (i, c) in spec.iter().enumerate() {
            let (re, im): (f64, f64) = (c.re.into(), c.im.into());
            let want = if i == peak { n / 2.0 } else { 0.0 };
            assert!(
                (re - want).abs() < 1e-3 * n && im.abs() < 1e-3 * n,
                "{shape:?}: bin {i}"
            );
        }
    }

    #[test]
    fn spectra_are_stored_as_documented_across_column_blocks() {
        one_tone::<f64>([64, 9, 40], [3, 2, 5]);
        one_tone::<f32>([256, 20, 6], [250, 17, 1]);
    }

    #[test]
    fn plans_are_cached_and_lengths_checked() {
        let mut planner = Fft3Planner::<f32>::new();
        let a = planner.plan([4, 4, 4]).unwrap();
        let b = planner.plan([4, 4, 4]).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(a.spectrum_shape(), [4, 4, 3]);
        assert!(matches!(planner.plan([0, 4, 4]), Err(FftError::EmptyShape { .. })));
        let mut spec = vec![Complex::new(0.0, 0.0); 10];
        let err = a.forward(&[0.0; 64], &mut spec).unwrap_err();
        assert!(err.to_string().contains("the spectrum holds 10 values"), "{err}");
        assert!(matches!(Convolver::new(a, 0.0), Err(FftError::Volume { .. })));
    }
}

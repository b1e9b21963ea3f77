//! [`GpuPoints`]: a field, or a field and its gradient, at arbitrary points on the device
//! (`wgsl/points.wgsl`), the GPU side of [`crate::cpu::points`] and `cand-gpu eval --at`.
//!
//! Points have no grid, so surfaces are summed term by term, not by the separable method of
//! [`super::GpuEvaluator`]: s = −C + Σ A cos(2π (f·r + q)) with f = h/λ and the phase q in
//! turns, terms read from a storage buffer. Each lane takes four points, so the expression is
//! the code generator's own `fn phi` on `vec4`s (`codegen::generate`). The gradient
//! comes from `fn phi_d`, generated here: forward mode on (value, ∂x, ∂y, ∂z), with the rules
//! of [`Expr::eval_grad`] operation by operation (where min, max, abs or a difference switch
//! branches, the gradient is that of the branch taken). Points go to the device in batches
//! that respect its binding limit ([`DEFAULT_BATCH`] at most).
//!
//! # Numerics
//! f32 on the device, f64 on the host. Where the field is periodic with the cell (it uses no
//! coordinate and every h/λ is a whole number) the host first wraps each point into the cell
//! in f64, so the error does not grow with the distance from the origin. Otherwise the
//! coordinates are rounded to f32 as they are, and points farther than [`MAX_COORD`] cells
//! from the origin are refused. The argument of each cosine is reduced in turns before any
//! multiplication by 2π, and cos and sin are polynomials good to 3·10⁻⁸ (the device's own
//! cos is promised only 2⁻¹¹ by WGSL), so the error is that of f32 arithmetic:
//!
//! |φ_gpu − φ_cpu| ≤ 2·10⁻⁶ · M · (1 + 2π f_max R)
//!
//! where M = [`Expr::magnitude`]`(surfaces, R)`, R the points' extent (1 when wrapped) and
//! f_max the largest |h/λ| along one axis; each gradient component is within the same factor
//! of the propagated bound on |∇φ| (Σ 2π|A||f| for a surface). The tests hold 5 times that.
//! Near a tie of min, max, abs or a difference the two backends may take different branches;
//! values then agree within the bound, gradients do not.
//!
//! ```no_run
//! use cand_gpu::gpu::{Engine, EngineOptions, GpuPoints};
//! use cand_gpu::Expr;
//! let engine = Engine::new(&EngineOptions::from_env())?;
//! let gyroid = cand_gpu::model::presets::find("G").unwrap().0.surface(1);
//! let points = GpuPoints::new(&engine);
//! let v = points.eval(&Expr::Surface(0), &[gyroid], &[[0.0; 3], [0.1, 0.2, 0.3]], true)?;
//! assert_eq!(v.len(), 8); // [φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z] per point
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt::Write as _;

use bytemuck::{Pod, Zeroable};

use super::codegen;
use super::engine::Engine;
use super::error::GpuError;
use super::kernels::{self, Kernel};
use super::plan::KernelConfig;
use super::readback::read_mapped;
use super::shaders;
use crate::model::{Binary, Expr, Extremum, PeriodicSurface};

/// The points kernel, with splice points for the generated code.
pub const POINTS: &str = include_str!("../../wgsl/points.wgsl");

/// The most points one batch holds (a multiple of 4): 4 MiB of f32 coordinates, 4 MiB of
/// gradients; fewer where the device's binding limit is smaller.
pub const DEFAULT_BATCH: usize = 1 << 18;

/// Farthest a point may be from the origin, in cells, for a field that is not periodic with
/// the cell (and so cannot be wrapped into it): f32 resolves 2⁻¹² cells there.
pub const MAX_COORD: f64 = 2048.0;

/// The uniform of the kernel (WGSL `struct Batch`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct Batch {
    /// Points in the batch.
    pub count: u32,
    /// Padding to 16 bytes.
    pub _pad: [u32; 3],
}

/// A generated points kernel and what it reads.
#[derive(Clone, Debug, PartialEq)]
pub struct PointsProgram {
    /// The complete WGSL module; it depends only on the model's structure, so it keys the
    /// kernel cache.
    pub source: String,
    /// The numbers the kernel reads: one level per slot, then the expression's.
    pub params: Vec<f32>,
    /// The surface index of each slot (surfaces in order of first use).
    pub slots: Vec<usize>,
    /// Whether the kernel writes gradients.
    pub gradient: bool,
}

/// The bindings of the kernel, in order (the layout is explicit, so bindings a model does not
/// use stay in it).
const BINDINGS: [wgpu::BufferBindingType; 6] = [
    wgpu::BufferBindingType::Uniform,
    wgpu::BufferBindingType::Uniform,
    wgpu::BufferBindingType::Uniform,
    wgpu::BufferBindingType::Storage { read_only: true },
    wgpu::BufferBindingType::Storage { read_only: true },
    wgpu::BufferBindingType::Storage { read_only: false },
];

/// The points kernel's source: constants, `common.wgsl`, then `points.wgsl` with `phi` (or
/// `phi_d`) and the lane's body spliced in.
pub fn kernel_source(workgroup: u32, nslot: usize, nparam: usize, phi: &str, body: &str) -> String {
    let (nslot, nparam) = (nslot.max(1), nparam.max(1));
    let mut s = String::with_capacity(POINTS.len() + shaders::COMMON.len() + phi.len() + body.len() + 256);
    let _ = writeln!(
        s,
        "// Generated by cand-gpu (src/gpu/points.rs) from wgsl/common.wgsl and wgsl/points.wgsl."
    );
    let _ = writeln!(s, "const WG: u32 = {workgroup}u;");
    let _ = writeln!(s, "const NSLOT: u32 = {nslot}u;");
    let _ = writeln!(s, "const NPARAM: u32 = {nparam}u;");
    let _ = writeln!(s, "const NPARAM4: u32 = {}u;\n", nparam.div_ceil(4));
    s.push_str(shaders::COMMON);
    s.push('\n');
    s.push_str(&POINTS.replace("//@PHI", phi).replace("    //@BODY", body));
    s
}

/// Generates and validates the points kernel for `expr` over `surfaces`: values with the
/// code generator's `fn phi`, or with `gradient` values and gradients with `fn phi_d`.
///
/// # Errors
/// What `codegen::generate` refuses (a convolution, a kernel too large), and
/// [`GpuError::Codegen`] if the WGSL fails naga's validation.
pub fn generate(
    expr: &Expr,
    surfaces: &[PeriodicSurface],
    cfg: &KernelConfig,
    gradient: bool,
) -> Result<PointsProgram, GpuError> {
    // The grid kernel's checks and its `fn phi`, whose numbers come in the order used here.
    let program = codegen::generate(expr, surfaces, cfg)?;
    let slots = program.slots.clone();
    let nslot = slots.len();
    let ind = "    ";
    let mut body = String::new();
    let call = |n: usize| format!("ranges[{n}].x, ranges[{n}].y, p[{n}], x, y, z");
    let (phi, params) = if gradient {
        let mut g = DualGen {
            body: String::new(),
            next: 0,
            params: program.params[..nslot].to_vec(),
            slots: &slots,
        };
        let result = g.emit(expr);
        if g.params != program.params {
            return Err(GpuError::Codegen {
                what: "the points gradient kernel".into(),
                message: "its numbers differ from the value kernel's".into(),
                path: None,
            });
        }
        let loader = program.phi[..program.phi.find("fn phi(").unwrap_or(0)].to_string();
        let phi_d = format!(
            "{loader}fn phi_d(s: array<Dual, NSLOT>, x: Dual, y: Dual, z: Dual, p: array<f32, NPARAM>) -> Dual {{\n{}    return {result};\n}}\n",
            g.body
        );
        for n in 0..nslot {
            let _ = writeln!(body, "{ind}let s{n} = surface_d({});", call(n));
        }
        let names: Vec<String> = (0..nslot).map(|n| format!("s{n}")).collect();
        let list = if names.is_empty() {
            "d_const(vec4<f32>(0.0))".to_string()
        } else {
            names.join(", ")
        };
        let _ = writeln!(body, "{ind}let one = vec4<f32>(1.0);\n{ind}let zero = vec4<f32>(0.0);");
        let _ = writeln!(
            body,
            "{ind}let r = phi_d(array<Dual, NSLOT>({list}), Dual(x, one, zero, zero), Dual(y, zero, one, zero), Dual(z, zero, zero, one), p);"
        );
        let _ = writeln!(
            body,
            "{ind}values[4u * lane] = r.v;\n{ind}values[4u * lane + 1u] = r.x;\n{ind}values[4u * lane + 2u] = r.y;\n{ind}values[4u * lane + 3u] = r.z;"
        );
        (phi_d, g.params)
    } else {
        for n in 0..nslot {
            let _ = writeln!(body, "{ind}let s{n} = surface({});", call(n));
        }
        let names: Vec<String> = (0..nslot).map(|n| format!("s{n}")).collect();
        let list = if names.is_empty() {
            "vec4<f32>(0.0)".to_string()
        } else {
            names.join(", ")
        };
        let _ = writeln!(
            body,
            "{ind}values[lane] = phi(array<vec4<f32>, NSLOT>({list}), x, y, z, p);"
        );
        (program.phi.clone(), program.params.clone())
    };
    let source = kernel_source(cfg.workgroup, nslot, params.len(), &phi, &body);
    shaders::validate("the points kernel", &source)?;
    Ok(PointsProgram {
        source,
        params,
        slots,
        gradient,
    })
}

/// Emits `phi_d`'s body as one `let` per node, each a `Dual` rule of `wgsl/points.wgsl`;
/// numbers are read from `p` in the order of [`codegen`]'s `phi`, so both kernels share them.
struct DualGen<'a> {
    body: String,
    next: usize,
    params: Vec<f32>,
    slots: &'a [usize],
}

impl DualGen<'_> {
    fn param(&mut self, v: f64) -> String {
        self.params.push(v as f32);
        format!("p[{}]", self.params.len() - 1)
    }

    fn bind(&mut self, value: String) -> String {
        let name = format!("d{}", self.next);
        self.next += 1;
        let _ = writeln!(self.body, "    let {name} = {value};");
        name
    }

    /// x^n for a vec4 x, unrolled as [`codegen`]'s powers are: binary powering, the products
    /// of f64::powi in the same order; a negative power divides by `div_ieee`.
    fn powi(&mut self, x: &str, n: i32) -> String {
        let mut e = n.unsigned_abs();
        let mut r: Option<String> = None;
        let mut b = x.to_string();
        while e != 0 {
            if e & 1 != 0 {
                r = Some(match r {
                    None => b.clone(),
                    Some(r) => self.bind(format!("{r} * {b}")),
                });
            }
            e >>= 1;
            if e != 0 {
                b = self.bind(format!("{b} * {b}"));
            }
        }
        let r = r.unwrap_or_else(|| self.bind("vec4<f32>(1.0)".into()));
        if n < 0 {
            self.bind(format!("div_ieee(vec4<f32>(1.0), {r})"))
        } else {
            r
        }
    }

    fn emit(&mut self, e: &Expr) -> String {
        match e {
            Expr::Num(c) => {
                let p = self.param(*c);
                self.bind(format!("d_const(vec4<f32>({p}))"))
            }
            Expr::Coord(a) => ["x", "y", "z"][*a].to_string(),
            Expr::Surface(i) => {
                let slot = self.slots.iter().position(|s| s == i).unwrap_or(0);
                format!("s[{slot}]")
            }
            Expr::Neg(a) => {
                let a = self.emit(a);
                self.bind(format!("d_neg({a})"))
            }
            Expr::Abs(a) => {
                let a = self.emit(a);
                self.bind(format!("d_abs({a})"))
            }
            Expr::Pow(a, n) => {
                // (a^n, n a^(n−1) ∇a), both powers as f64::powi computes them.
                let a = self.emit(a);
                let v = self.powi(&format!("{a}.v"), *n);
                let lower = self.powi(&format!("{a}.v"), n.saturating_sub(1));
                self.bind(format!("d_chain({v}, {a}, f32({n}) * {lower})"))
            }
            Expr::Binary(op, a, b) => {
                let (a, b) = (self.emit(a), self.emit(b));
                let f = match op {
                    Binary::Add => "d_add",
                    Binary::Sub => "d_sub",
                    Binary::Mul | Binary::Xor => "d_mul",
                    Binary::Div => "d_div",
                    Binary::UnionMin => "d_union_min",
                    Binary::UnionMax => "d_union_max",
                    Binary::DifferenceMin => "d_difference_min",
                    Binary::DifferenceMax => "d_difference_max",
                    Binary::Sheet => "d_sheet",
                };
                self.bind(format!("{f}({a}, {b})"))
            }
            Expr::Extremum(kind, xs) => {
                let f = if *kind == Extremum::Min { "d_min_of" } else { "d_max_of" };
                let mut acc = self.emit(&xs[0]);
                for x in &xs[1..] {
                    let v = self.emit(x);
                    acc = self.bind(format!("{f}({acc}, {v})"));
                }
                acc
            }
            Expr::Intersection(xs, bs) => {
                let mut acc = String::new();
                for (n, (x, b)) in xs.iter().zip(bs).enumerate() {
                    let v = self.emit(x);
                    let p = self.param(*b);
                    let sq = self.bind(format!("d_square_less({v}, vec4<f32>({p}))"));
                    acc = if n == 0 {
                        sq
                    } else {
                        self.bind(format!("d_add({acc}, {sq})"))
                    };
                }
                acc
            }
            Expr::Modulate(a, b, m) => {
                let (a, b) = (self.emit(a), self.emit(b));
                let p = self.param(*m);
                self.bind(format!("d_modulate({a}, {b}, vec4<f32>({p}))"))
            }
            // Refused by codegen::generate before this runs.
            Expr::Conv(..) => "d_const(vec4<f32>(0.0))".to_string(),
        }
    }
}

/// Whether `expr` over `surfaces` repeats with the cell: no coordinate, and every term's h/λ a
/// whole number ([`PeriodicSurface::is_cell_periodic`]), so a point may be wrapped into
/// [0, 1)³ first.
pub fn periodic_with_cell(expr: &Expr, surfaces: &[PeriodicSurface]) -> bool {
    !expr.uses_coords() && codegen::slots(expr).iter().all(|&s| surfaces[s].is_cell_periodic())
}

/// The points kernels of one engine, compiled once per model structure (in the engine's
/// pipeline cache) and reused.
pub struct GpuPoints {
    engine: Engine,
    batch: usize,
}

impl std::fmt::Debug for GpuPoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuPoints")
            .field("engine", &self.engine)
            .field("batch", &self.batch)
            .finish_non_exhaustive()
    }
}

impl GpuPoints {
    /// Points kernels on `engine` (each compiles on first use).
    pub fn new(engine: &Engine) -> GpuPoints {
        GpuPoints {
            engine: engine.clone(),
            batch: DEFAULT_BATCH,
        }
    }

    /// The same, with batches of at most `points` points (rounded up to a multiple of 4), so
    /// that tests can run many batches on few points.
    #[doc(hidden)]
    pub fn with_batch(mut self, points: usize) -> GpuPoints {
        self.batch = points.max(1).next_multiple_of(4);
        self
    }

    /// The engine.
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The kernel for `program`, compiled once per engine.
    fn kernel(&self, program: &PointsProgram) -> Result<Kernel, GpuError> {
        let inner = &self.engine.inner;
        let what = "the points kernel";
        let pipeline = kernels::compile_shared(inner, what, &program.source, &BINDINGS, &["points_main"])?
            .pop()
            .ok_or_else(|| GpuError::model("the points kernel was not compiled"))?;
        let layout = inner.scoped(what, 0, || pipeline.get_bind_group_layout(0))?;
        Ok(Kernel { pipeline, layout })
    }

    /// φ at each of `points` (cell units), or with `gradient` [φ, ∂φ/∂x, ∂φ/∂y, ∂φ/∂z] per
    /// point, in input order: the layout of [`crate::cpu::points::eval_points`], computed in
    /// f32 within the bound of the module's numerics.
    ///
    /// # Errors
    /// [`GpuError::Model`] for what the kernel cannot evaluate (a convolution: lower the model
    /// first; values past f32's range over the points; points past [`MAX_COORD`] for a field
    /// that is not periodic with the cell), [`GpuError::TooLarge`] for more terms than one
    /// binding holds, device errors as values.
    pub fn eval(
        &self,
        expr: &Expr,
        surfaces: &[PeriodicSurface],
        points: &[[f64; 3]],
        gradient: bool,
    ) -> Result<Vec<f64>, GpuError> {
        let inner = &self.engine.inner;
        let per_point = if gradient { 4 } else { 1 };
        let wrap = periodic_with_cell(expr, surfaces);
        let extent = points
            .iter()
            .flatten()
            .fold(1.0f64, |m, c| if c.abs() > m || c.is_nan() { c.abs() } else { m });
        if !wrap && (extent.is_nan() || extent > MAX_COORD) {
            return Err(GpuError::model(format!(
                "a point lies {extent:e} cells from the origin; the GPU computes in f32, which past {MAX_COORD} cells \
                 keeps too few digits of a point for a field that does not repeat with the cell: use the CPU backend \
                 (--backend cpu)"
            )));
        }
        codegen::check_range(expr, surfaces, if wrap { 1.0 } else { extent })?;
        let program = generate(expr, surfaces, &inner.config, gradient)?;
        let kernel = self.kernel(&program)?;

        // Terms of each slot, and the slots' ranges.
        let mut terms: Vec<[f32; 4]> = Vec::new();
        let mut ranges: Vec<[u32; 4]> = Vec::new();
        for &s in &program.slots {
            let first = terms.len() / 2;
            for t in surfaces[s].terms.iter().filter(|t| t.a != 0.0) {
                let f = t.h.map(|h| h / t.lambda);
                let q = (t.p / std::f64::consts::TAU).rem_euclid(1.0);
                terms.push([f[0] as f32, f[1] as f32, f[2] as f32, q as f32]);
                terms.push([t.a as f32, 0.0, 0.0, 0.0]);
            }
            ranges.push([first as u32, (terms.len() / 2 - first) as u32, 0, 0]);
        }
        if ranges.is_empty() {
            ranges.push([0; 4]);
        }
        if terms.is_empty() {
            terms.push([0.0; 4]);
        }
        let term_bytes = (terms.len() * 16) as u64;
        if term_bytes > inner.config.max_binding {
            return Err(GpuError::TooLarge {
                what: format!("{} surface terms on the device", terms.len() / 2),
                bytes: term_bytes,
                limit: inner.config.max_binding,
                kind: "binding",
            });
        }
        let mut params = program.params.clone();
        params.resize(params.len().max(1).next_multiple_of(4), 0.0);

        // Points per batch: within one binding for the coordinates and for the results.
        let record = 16 * per_point as u64;
        let cap = ((inner.config.max_binding / record) as usize / 4 * 4).max(4);
        let batch = self.batch.min(cap).min(points.len().next_multiple_of(4)).max(4);
        let lanes = batch / 4;
        let out_bytes = (lanes as u64) * 16 * per_point as u64;
        let point_bytes = (lanes as u64) * 48;
        let prepare = "preparing points on the device";
        let (uniform, bind, points_buf, out, staging) = inner.scoped(prepare, point_bytes + out_bytes, || {
            let uniform = kernels::uniform(inner, "cand-gpu points batch", bytemuck::bytes_of(&Batch::default()));
            let params = kernels::uniform(inner, "cand-gpu points params", bytemuck::cast_slice(&params));
            let ranges = kernels::uniform(inner, "cand-gpu points ranges", bytemuck::cast_slice(&ranges));
            let terms_buf = inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu points terms"),
                size: term_bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            inner.queue.write_buffer(&terms_buf, 0, bytemuck::cast_slice(&terms));
            let points_buf = inner.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cand-gpu points coordinates"),
                size: point_bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let (out, staging) = kernels::readable(inner, "cand-gpu points values", out_bytes);
            let bind = inner.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("cand-gpu points bind group"),
                layout: &kernel.layout,
                entries: &[
                    kernels::entry(0, &uniform, None),
                    kernels::entry(1, &params, None),
                    kernels::entry(2, &ranges, None),
                    kernels::entry(3, &terms_buf, None),
                    kernels::entry(4, &points_buf, None),
                    kernels::entry(5, &out, None),
                ],
            });
            (uniform, bind, points_buf, out, staging)
        })?;

        let mut values = Vec::with_capacity(points.len() * per_point);
        let mut host: Vec<[f32; 4]> = Vec::with_capacity(3 * lanes);
        for (b, chunk) in points.chunks(batch).enumerate() {
            let n = chunk.len();
            let used = n.div_ceil(4);
            // Three vec4s per lane: the x, y and z of its four points (the last lane padded).
            host.clear();
            for quad in chunk.chunks(4) {
                let mut v = [[0.0f32; 4]; 3];
                for (k, r) in quad.iter().enumerate() {
                    for a in 0..3 {
                        let c = if wrap { r[a] - r[a].floor() } else { r[a] };
                        v[a][k] = c as f32;
                    }
                }
                host.extend_from_slice(&v);
            }
            let what = format!("points {}..{} of {}", b * batch, b * batch + n, points.len());
            let bytes = used as u64 * 16 * per_point as u64;
            let groups = kernels::grid(used as u64, inner.config.workgroup, inner.config.max_groups_per_dim)?;
            let submission = inner.scoped(&what, bytes, || {
                let params = Batch {
                    count: n as u32,
                    _pad: [0; 3],
                };
                inner.queue.write_buffer(&uniform, 0, bytemuck::bytes_of(&params));
                inner.queue.write_buffer(&points_buf, 0, bytemuck::cast_slice(&host));
                let mut encoder = inner.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("cand-gpu points encoder"),
                });
                {
                    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("cand-gpu points pass"),
                        timestamp_writes: None,
                    });
                    pass.set_pipeline(&kernel.pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.dispatch_workgroups(groups[0], groups[1], 1);
                }
                if let Some(staging) = &staging {
                    encoder.copy_buffer_to_buffer(&out, 0, staging, 0, bytes);
                }
                inner.queue.submit([encoder.finish()])
            })?;
            let readable = staging.as_ref().unwrap_or(&out);
            read_mapped(inner, readable, bytes, submission, &what, |raw| {
                let lanes: &[[f32; 4]] = bytemuck::cast_slice(raw);
                for k in 0..n {
                    let (lane, j) = (k / 4, k % 4);
                    if gradient {
                        values.extend((0..4).map(|c| lanes[4 * lane + c][j] as f64));
                    } else {
                        values.push(lanes[lane][j] as f64);
                    }
                }
            })?;
        }
        Ok(values)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::codegen::tests::{every_operation, s, surfaces};
    use crate::model::presets::PRESETS;
    use std::mem::{offset_of, size_of};

    fn cfg() -> KernelConfig {
        KernelConfig::lavapipe()
    }

    #[test]
    fn every_operation_and_preset_generates_valid_wgsl() {
        for gradient in [false, true] {
            for e in every_operation() {
                let p = generate(&e, &surfaces(), &cfg(), gradient).unwrap_or_else(|err| panic!("{e:?}: {err}"));
                assert_eq!(p.gradient, gradient);
                assert_eq!(p.params, codegen::generate(&e, &surfaces(), &cfg()).unwrap().params);
            }
            for p in PRESETS {
                let surf = vec![p.surface(2).with_level(0.3)];
                let prog = generate(&s(0), &surf, &cfg(), gradient).unwrap_or_else(|e| panic!("{}: {e}", p.name));
                assert_eq!(prog.params, vec![0.3f32]);
            }
        }
    }

    #[test]
    fn numbers_do_not_change_the_source() {
        let a = Expr::Modulate(Box::new(s(0)), Box::new(Expr::Num(2.0)), 3.0);
        let b = Expr::Modulate(Box::new(s(0)), Box::new(Expr::Num(-7.0)), 9.0);
        let moved: Vec<PeriodicSurface> = surfaces().into_iter().map(|s| s.with_level(0.4).times(2.0)).collect();
        for gradient in [false, true] {
            let (pa, pb) = (
                generate(&a, &surfaces(), &cfg(), gradient).unwrap(),
                generate(&b, &moved, &cfg(), gradient).unwrap(),
            );
            assert_eq!(pa.source, pb.source);
            assert_ne!(pa.params, pb.params);
        }
    }

    #[test]
    fn convolutions_are_refused() {
        let conv = Expr::Conv(Box::new(s(0)), Box::new(s(1)));
        assert!(matches!(
            generate(&conv, &surfaces(), &cfg(), true),
            Err(GpuError::Model(_))
        ));
    }

    #[test]
    fn periodic_fields_are_told_from_others() {
        let surf = surfaces();
        assert!(periodic_with_cell(&s(0), &surf));
        assert!(!periodic_with_cell(
            &Expr::binary(Binary::Add, s(0), Expr::Coord(1)),
            &surf
        ));
        let stretched = vec![surf[0].clone().scaled([2.0, 1.0, 1.0])];
        assert!(!periodic_with_cell(&s(0), &stretched));
    }

    #[test]
    fn batch_matches_the_wgsl_layout() {
        let source = generate(&s(0), &surfaces(), &cfg(), false).unwrap().source;
        let module = shaders::validate("points", &source).unwrap();
        let (_, ty) = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some("Batch"))
            .expect("struct Batch");
        let naga::TypeInner::Struct { members, span } = &ty.inner else {
            panic!("Batch is a struct")
        };
        assert_eq!(*span as usize, size_of::<Batch>());
        assert_eq!(members[0].name.as_deref(), Some("count"));
        assert_eq!(members[0].offset as usize, offset_of!(Batch, count));
        assert_eq!(DEFAULT_BATCH as u64, crate::budget::POINT_BATCH);
    }
}

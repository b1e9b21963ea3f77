//! Code generation: an [`Expr`] becomes the WGSL of `wgsl/eval.wgsl` with the expression
//! spliced in as `fn phi`.
//!
//! `phi` works on four consecutive z samples at once (`vec4<f32>`): its arguments are the
//! values of the model's surfaces there (`s`), the coordinates in cell units (`x`, `y`, `z`)
//! and the model's numbers (`p`). Every number — surface levels, constants, modulation indices,
//! intersection levels, integer exponents — is read from `p`, which comes from a uniform
//! buffer, so the generated source depends only on the *structure* of the model: the shape of
//! the tree, which surfaces it uses, and how many distinct |kz| each surface has (the kernel
//! is unrolled over them). The source therefore serves as the pipeline cache's key: models
//! that differ only in numbers share a compiled pipeline.
//!
//! The semantics are those of [`Expr::eval`] and [`crate::model::Binary::apply`], operation by
//! operation, in the same order of rounding where it matters (an intersection sums its squares
//! left to right; `powi` multiplies in the order of f64::powi).

use std::fmt::Write as _;

use super::error::GpuError;
use super::plan::{KernelConfig, KernelForm, ModelPlan};
use super::shaders;
use crate::model::{Binary, Expr, Extremum, PeriodicSurface};

/// A generated kernel and the numbers it reads.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    /// The complete WGSL module. It depends only on the model's structure and the device's
    /// kernel configuration, so it is the pipeline cache's key.
    pub source: String,
    /// The generated `fn phi` alone, for diagnostics.
    pub phi: String,
    /// The numbers the kernel reads, in order: one level per slot, then the expression's.
    pub params: Vec<f32>,
    /// The surface index of each slot (surfaces in order of first use).
    pub slots: Vec<usize>,
    /// The surfaces' |kz| groups, laid out for the kernel.
    pub model: ModelPlan,
}

use crate::model::limits::MAX_EXPONENT;

/// The most numbers one kernel reads. They are loaded into registers once per lane, and
/// shader compilers take time superlinear in their count (BENCHMARKS.md, "Kernel
/// compilation").
pub const MAX_PARAMS: usize = 1024;

/// The most operations one kernel evaluates ([`kernel_size`]). The kernel is one `let` per
/// operation, and shader compilers take time superlinear in that (BENCHMARKS.md, "Kernel
/// compilation"), so larger models run on the CPU.
pub const MAX_KERNEL_NODES: usize = 4096;

/// The most distinct surfaces one kernel samples: the kernel unrolls each over its vec4
/// blocks and |kz| groups, and its compile time grows with them (BENCHMARKS.md, "Kernel
/// compilation").
pub const MAX_KERNEL_SURFACES: usize = 32;

/// The operations of the kernel for `expr`: one per node, and a power `a^n` unrolled into
/// up to two per bit of |n|.
pub fn kernel_size(expr: &Expr) -> usize {
    let mut count = 0;
    let mut stack = vec![expr];
    while let Some(e) = stack.pop() {
        count += 1;
        if let Expr::Pow(_, n) = e {
            count += 2 * (32 - n.unsigned_abs().leading_zeros() as usize);
        }
        stack.extend(e.children());
    }
    count
}

/// Checks that `expr` can be sampled pointwise over `n_surfaces` surfaces.
///
/// # Errors
/// [`GpuError::Model`] naming what cannot be sampled: a tree beyond [`crate::model::limits`]
/// or [`MAX_KERNEL_NODES`], a convolution, an exponent beyond ±2²⁴, a bad surface index.
pub fn check(expr: &Expr, n_surfaces: usize) -> Result<(), GpuError> {
    expr.check_limits().map_err(GpuError::model)?;
    let size = kernel_size(expr);
    if size > MAX_KERNEL_NODES {
        return Err(GpuError::model(format!(
            "the expression needs a kernel of {size} operations; a GPU kernel evaluates at most {MAX_KERNEL_NODES} \
             (compiling more takes minutes): use the CPU backend (--backend cpu), or a smaller expression"
        )));
    }
    check_nodes(expr, n_surfaces)
}

/// Checks that every GPU adapter can sample `expr` over `surfaces`: its structure, and the limits
/// that hold on any device (`MAX_PARAMS` numbers; the distinct z frequencies that fit one
/// 64 KiB uniform window per row). Needs no device, so `check` can say before a run whether
/// the GPU will refuse what the CPU samples.
///
/// # Errors
/// [`GpuError::Model`] naming the limit crossed.
pub fn check_portable(expr: &Expr, surfaces: &[PeriodicSurface]) -> Result<(), GpuError> {
    check(expr, surfaces.len())?;
    check_range(expr, surfaces, 1.0)?;
    let slots = slots(expr);
    check_slots(slots.len())?;
    check_params(slots.len() + numbers(expr))?;
    // The window every adapter offers (64 KiB), at the coarsest offset alignment WebGPU allows.
    let worst = KernelConfig {
        workgroup: 64,
        blocks: 1,
        window_vec4: 4096,
        uniform_align: 256,
        storage_align: 256,
        max_binding: 128 << 20,
        max_buffer: 256 << 20,
        max_groups_per_dim: 65535,
        cpu_threads: 0,
        form: KernelForm::Hardware,
    };
    super::plan::rows_per_window(&worst, ModelPlan::new(&slots, surfaces).coef_vec4_per_row())?;
    Ok(())
}

/// The numbers the expression itself gives the kernel (the surfaces' levels come on top).
fn numbers(expr: &Expr) -> usize {
    let mut count = 0;
    let mut stack = vec![expr];
    while let Some(e) = stack.pop() {
        count += match e {
            Expr::Num(_) | Expr::Modulate(..) => 1,
            Expr::Intersection(_, bs) => bs.len(),
            _ => 0,
        };
        stack.extend(e.children());
    }
    count
}

/// Refuses a model whose numbers or bounded subexpressions can pass f32's range over
/// coordinates within `coord_bound` cells: the device computes in f32, where such a value
/// overflows to ±∞ (and `x - x` to NaN) while the CPU's f64 stays finite, so the two backends
/// would disagree. Each subexpression with a finite [`Expr::magnitude`] must stay within
/// `f32::MAX`; unbounded ones (divisions, negative powers) are judged by their operands and,
/// after sampling, by the non-finite rule both backends share. [`check_portable`] judges one
/// cell; the GPU evaluator judges its domain again before it runs.
///
/// # Errors
/// [`GpuError::Model`] with the bound reached and the fix.
pub fn check_range(expr: &Expr, surfaces: &[PeriodicSurface], coord_bound: f64) -> Result<(), GpuError> {
    let mut stack = vec![expr];
    while let Some(e) = stack.pop() {
        let bound = e.magnitude(surfaces, coord_bound);
        if bound.is_finite() && bound > f32::MAX as f64 {
            return Err(GpuError::model(format!(
                "the model's values can reach {bound:.3e} over {coord_bound} cell(s), past the {:.3e} of f32, in \
                 which the GPU computes (the CPU computes in f64): use the CPU backend (--backend cpu), or scale the \
                 amplitudes down",
                f32::MAX
            )));
        }
        // A nonzero number below f32's smallest normal becomes 0 (or loses its digits) on the
        // device, where a quotient by it is then infinite and the CPU's is not.
        let tiny = |c: f64| c != 0.0 && c.abs() < f32::MIN_POSITIVE as f64;
        let tiny_number = match e {
            Expr::Num(c) => tiny(*c).then_some(*c),
            Expr::Surface(i) => surfaces[*i].terms.iter().map(|t| t.a).find(|&a| tiny(a)),
            _ => None,
        };
        if let Some(c) = tiny_number {
            return Err(GpuError::model(format!(
                "the model holds the number {c:e}, below the {:e} that f32, in which the GPU computes, holds \
                 in full (the CPU computes in f64): use the CPU backend (--backend cpu), or scale the model",
                f32::MIN_POSITIVE
            )));
        }
        stack.extend(e.children());
    }
    Ok(())
}

fn check_slots(count: usize) -> Result<(), GpuError> {
    if count > MAX_KERNEL_SURFACES {
        return Err(GpuError::model(format!(
            "the model samples {count} distinct surfaces (convolutions count as surfaces); a GPU kernel samples at \
             most {MAX_KERNEL_SURFACES} (compiling more takes minutes): use the CPU backend (--backend cpu)"
        )));
    }
    Ok(())
}

fn check_params(count: usize) -> Result<(), GpuError> {
    if count > MAX_PARAMS {
        return Err(GpuError::model(format!(
            "the model gives the GPU kernel {count} numbers; it reads at most {MAX_PARAMS} (compiling more takes \
             minutes): use the CPU backend (--backend cpu), or fewer constants and surfaces"
        )));
    }
    Ok(())
}

fn check_nodes(expr: &Expr, n_surfaces: usize) -> Result<(), GpuError> {
    match expr {
        Expr::Conv(..) => Err(GpuError::model(
            "conv(…) needs FFT convolution, which the GPU engine does not evaluate; remove conv from the expression",
        )),
        Expr::Surface(i) if *i >= n_surfaces => Err(GpuError::model(format!(
            "the expression uses surface {i} but the model has {n_surfaces} surfaces"
        ))),
        Expr::Coord(a) if *a > 2 => Err(GpuError::model(format!(
            "coordinate axis {a} does not exist (x, y, z are 0, 1, 2)"
        ))),
        Expr::Pow(_, n) if n.unsigned_abs() > MAX_EXPONENT => Err(GpuError::model(format!(
            "the exponent {n} is too large for the GPU (at most ±{MAX_EXPONENT})"
        ))),
        Expr::Extremum(_, xs) if xs.is_empty() => Err(GpuError::model("min(…) or max(…) needs at least one argument")),
        Expr::Intersection(xs, bs) if xs.is_empty() || xs.len() != bs.len() => Err(GpuError::model(format!(
            "intersection(…) needs one level per field and at least one field (got {} fields, {} levels)",
            xs.len(),
            bs.len()
        ))),
        _ => expr.children().into_iter().try_for_each(|c| check_nodes(c, n_surfaces)),
    }
}

/// The surfaces `expr` uses, in order of first use.
pub fn slots(expr: &Expr) -> Vec<usize> {
    fn walk(e: &Expr, out: &mut Vec<usize>) {
        if let Expr::Surface(i) = e {
            if !out.contains(i) {
                out.push(*i);
            }
        }
        e.children().into_iter().for_each(|c| walk(c, out));
    }
    let mut out = Vec::new();
    walk(expr, &mut out);
    out
}

/// Generates and validates the kernel for `expr` over `surfaces` on a device with `cfg`.
///
/// # Errors
/// [`GpuError::Model`] for an expression that cannot be sampled pointwise, and
/// [`GpuError::Codegen`] (with the source saved to a file) if the WGSL fails naga's validation.
pub fn generate(expr: &Expr, surfaces: &[PeriodicSurface], cfg: &KernelConfig) -> Result<Program, GpuError> {
    check(expr, surfaces.len())?;
    let slots = slots(expr);
    check_slots(slots.len())?;
    let model = ModelPlan::new(&slots, surfaces);
    let mut g = Gen {
        body: String::new(),
        next: 0,
        params: Vec::new(),
        slots: &slots,
    };
    for &s in &slots {
        g.params.push(surfaces[s].level as f32);
    }
    let result = g.emit(expr);
    let params = g.params;
    check_params(params.len())?;
    let nslot = slots.len().max(1);
    let nparam = params.len().max(1);
    let mut phi = String::new();
    let _ = writeln!(phi, "fn load_params() -> array<f32, NPARAM> {{");
    if params.is_empty() {
        let _ = writeln!(phi, "    return array<f32, NPARAM>(0.0);");
    } else {
        let list: Vec<String> = (0..params.len())
            .map(|n| format!("params[{}].{}", n / 4, ['x', 'y', 'z', 'w'][n % 4]))
            .collect();
        let _ = writeln!(phi, "    return array<f32, NPARAM>({});", list.join(", "));
    }
    let _ = writeln!(phi, "}}\n");
    let _ = writeln!(
        phi,
        "fn phi(s: array<vec4<f32>, NSLOT>, x: vec4<f32>, y: vec4<f32>, z: vec4<f32>, p: array<f32, NPARAM>) -> vec4<f32> {{"
    );
    phi.push_str(&g.body);
    let _ = writeln!(phi, "    return {result};\n}}");

    let uses = |axis: usize| expr.any(&|e| matches!(e, Expr::Coord(a) if *a == axis));
    let (hoist, row) = sample_code(&model, cfg, [uses(0), uses(1), uses(2)]);
    let constants = shaders::Constants {
        workgroup: cfg.workgroup,
        blocks: cfg.blocks,
        window_vec4: cfg.window_vec4,
        nslot: nslot as u32,
        nparam: nparam as u32,
        g2: model.coef_vec4_per_row(),
    };
    let source = shaders::eval_kernel(&constants, &phi, &hoist, &row);
    shaders::validate("the field kernel", &source)?;
    Ok(Program {
        source,
        phi,
        params,
        slots,
        model,
    })
}

/// The per-lane z-table loads (HOIST) and the per-row body (ROW) of the kernel, unrolled over
/// the lane's vec4 blocks and every |kz| group, so the z values stay in registers.
fn sample_code(model: &ModelPlan, cfg: &KernelConfig, uses: [bool; 3]) -> (String, String) {
    let mut hoist = String::new();
    let mut row = String::new();
    let ind = "    ";
    for b in 0..cfg.blocks {
        let _ = writeln!(hoist, "{ind}let k4_{b} = k4 + {}u;", b * cfg.workgroup);
        for gg in 0..model.groups {
            let _ = writeln!(hoist, "{ind}let ec_{b}_{gg} = ez[({gg}u * d.ez_stride + k4_{b}) * 2u];");
            let _ = writeln!(
                hoist,
                "{ind}let es_{b}_{gg} = ez[({gg}u * d.ez_stride + k4_{b}) * 2u + 1u];"
            );
        }
        if uses[2] {
            let _ = writeln!(
                hoist,
                "{ind}let z_{b} = vec4<f32>(vec4<u32>(d.start_z + 4u * k4_{b}) + vec4<u32>(0u, 1u, 2u, 3u)) / f32(d.res_z);"
            );
        }
    }
    let ind = "        ";
    for q in 0..model.coef_vec4_per_row() {
        let _ = writeln!(row, "{ind}let c{q} = coef[cw + {q}u];");
    }
    let coord = |axis: usize, index: &str| {
        if uses[axis] {
            let res = ["d.res_x", "d.res_y"][axis];
            let start = ["d.start_x", "d.start_y"][axis];
            format!("vec4<f32>(f32({start} + {index}) / f32({res}))")
        } else {
            "vec4<f32>(0.0)".to_string()
        }
    };
    let _ = writeln!(row, "{ind}let x = {};", coord(0, "row / d.ny"));
    let _ = writeln!(row, "{ind}let y = {};", coord(1, "row % d.ny"));
    for b in 0..cfg.blocks {
        let mut names = Vec::new();
        for (n, slot) in model.slots.iter().enumerate() {
            let a = format!("a_{b}_{n}");
            let _ = writeln!(row, "{ind}var {a} = vec4<f32>(-p[{n}]);");
            for g in 0..slot.kz.len() {
                let gg = slot.group_base + g;
                let (re, im) = if gg % 2 == 0 { ("x", "y") } else { ("z", "w") };
                let c = format!("c{}", gg / 2);
                let _ = writeln!(row, "{ind}{a} += {c}.{re} * ec_{b}_{gg} - {c}.{im} * es_{b}_{gg};");
            }
            names.push(a);
        }
        if names.is_empty() {
            names.push("vec4<f32>(0.0)".to_string());
        }
        let z = if uses[2] {
            format!("z_{b}")
        } else {
            "vec4<f32>(0.0)".to_string()
        };
        let _ = writeln!(
            row,
            "{ind}let v_{b} = phi(array<vec4<f32>, NSLOT>({}), x, y, {z}, p);",
            names.join(", ")
        );
        let _ = writeln!(
            row,
            "{ind}if (k4_{b} < d.pitch4) {{\n{ind}    field[row * d.pitch4 + k4_{b}] = v_{b};\n{ind}}}"
        );
    }
    (hoist, row)
}

/// Emits `phi`'s body as one `let` per node.
struct Gen<'a> {
    body: String,
    next: usize,
    params: Vec<f32>,
    slots: &'a [usize],
}

impl Gen<'_> {
    fn param(&mut self, v: f64) -> String {
        self.params.push(v as f32);
        format!("p[{}]", self.params.len() - 1)
    }

    fn bind(&mut self, value: String) -> String {
        let name = format!("t{}", self.next);
        self.next += 1;
        let _ = writeln!(self.body, "    let {name} = {value};");
        name
    }

    /// x^n unrolled for this n: binary powering, the products of compiler-rt's __powidf2
    /// (which f64::powi uses on the CPU) in the same order, as straight-line code, so both
    /// backends round the same sequence of products. A loop per power made shader compilers
    /// slow (BENCHMARKS.md, "Kernel compilation"). A negative power divides by
    /// `div_ieee`, so x⁻ⁿ at x = 0 is ∞ on the device as on the CPU.
    fn powi(&mut self, x: String, n: i32) -> String {
        let mut e = n.unsigned_abs();
        let mut r: Option<String> = None;
        let mut b = x;
        while e != 0 {
            if e & 1 != 0 {
                // The loop starts from r = 1, and 1 · b is b exactly.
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
                self.bind(format!("vec4<f32>({p})"))
            }
            Expr::Coord(a) => ["x", "y", "z"][*a].to_string(),
            Expr::Surface(i) => {
                let slot = self
                    .slots
                    .iter()
                    .position(|s| s == i)
                    .expect("slots cover the expression");
                format!("s[{slot}]")
            }
            Expr::Neg(a) => {
                let a = self.emit(a);
                self.bind(format!("-{a}"))
            }
            Expr::Abs(a) => {
                let a = self.emit(a);
                self.bind(format!("abs({a})"))
            }
            Expr::Pow(a, n) => {
                let a = self.emit(a);
                self.powi(a, *n)
            }
            Expr::Binary(op, a, b) => {
                let (a, b) = (self.emit(a), self.emit(b));
                self.bind(match op {
                    // IEEE values where an operand is ±∞ or NaN, which a WGSL compiler may
                    // assume never happens (wgsl/common.wgsl).
                    Binary::Add => format!("add_ieee({a}, {b})"),
                    Binary::Sub => format!("add_ieee({a}, -{b})"),
                    Binary::Mul | Binary::Xor => format!("mul_ieee({a}, {b})"),
                    // WGSL promises nothing for x / 0 (some devices give 0): IEEE values
                    // there, as on the CPU (wgsl/common.wgsl).
                    Binary::Div => format!("div_ieee({a}, {b})"),
                    // WGSL's min and max are undefined for NaN: both backends propagate
                    // it (wgsl/common.wgsl, model::expr::min_nan).
                    Binary::UnionMin => format!("min_nan({a}, {b})"),
                    Binary::UnionMax => format!("max_nan({a}, {b})"),
                    Binary::DifferenceMin => format!("max_nan({a}, -{b})"),
                    Binary::DifferenceMax => format!("min_nan({a}, -{b})"),
                    Binary::Sheet => format!("abs({a}) - {b}"),
                })
            }
            Expr::Extremum(kind, xs) => {
                let f = if *kind == Extremum::Min { "min_nan" } else { "max_nan" };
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
                    let d = self.bind(format!("{v} - vec4<f32>({p})"));
                    acc = if n == 0 {
                        self.bind(format!("{d} * {d}"))
                    } else {
                        self.bind(format!("{acc} + {d} * {d}"))
                    };
                }
                acc
            }
            Expr::Modulate(a, b, m) => {
                let (a, b) = (self.emit(a), self.emit(b));
                let p = self.param(*m);
                self.bind(format!("{a} + {b} / vec4<f32>({p})"))
            }
            Expr::Conv(..) => unreachable!("rejected by check"),
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::presets::PRESETS;

    /// The two kernel forms: lavapipe's (serial rows, 4 blocks per lane) and a hardware GPU's.
    pub(crate) fn cfgs() -> [KernelConfig; 2] {
        let cpu = KernelConfig::lavapipe();
        let gpu = KernelConfig {
            workgroup: 64,
            blocks: 1,
            uniform_align: 256,
            storage_align: 256,
            cpu_threads: 0,
            form: KernelForm::Hardware,
            ..cpu.clone()
        };
        [cpu, gpu]
    }

    /// G, I-WP, D and P: the surfaces the test expressions refer to.
    pub(crate) fn surfaces() -> Vec<PeriodicSurface> {
        ["G", "I-WP", "D", "P"]
            .iter()
            .map(|n| crate::model::presets::find(n).unwrap().0.surface(1))
            .collect()
    }

    /// Surface `i` of [`surfaces`].
    pub(crate) fn s(i: usize) -> Expr {
        Expr::Surface(i)
    }

    /// One expression per operation.
    pub(crate) fn every_operation() -> Vec<Expr> {
        let b = |op, x, y| Expr::binary(op, x, y);
        let mut v = vec![
            Expr::Num(0.5),
            Expr::Coord(0),
            Expr::Coord(1),
            Expr::Coord(2),
            Expr::Neg(Box::new(s(0))),
            Expr::Abs(Box::new(s(1))),
            Expr::Pow(Box::new(s(0)), 3),
            Expr::Pow(Box::new(s(0)), -2),
            Expr::Pow(Box::new(s(0)), 0),
            Expr::Pow(Box::new(s(0)), 1),
            Expr::Extremum(Extremum::Min, vec![s(0), s(1), s(2)]),
            Expr::Extremum(Extremum::Max, vec![s(3), Expr::Num(0.2)]),
            Expr::Extremum(Extremum::Max, vec![s(3)]),
            Expr::Intersection(vec![s(0), s(1)], vec![0.1, -0.2]),
            Expr::Modulate(Box::new(s(0)), Box::new(s(2)), 4.0),
        ];
        for op in [
            Binary::Add,
            Binary::Sub,
            Binary::Mul,
            Binary::Div,
            Binary::UnionMin,
            Binary::UnionMax,
            Binary::DifferenceMin,
            Binary::DifferenceMax,
            Binary::Xor,
            Binary::Sheet,
        ] {
            v.push(b(op, s(0), s(1)));
        }
        v.push(b(Binary::Add, Expr::Coord(0), b(Binary::Mul, Expr::Coord(2), s(3))));
        v
    }

    #[test]
    fn every_preset_generates_valid_wgsl() {
        for cfg in cfgs() {
            for p in PRESETS {
                for n in [1, 3] {
                    let surf = vec![p.surface(n).with_level(0.3)];
                    let prog = generate(&s(0), &surf, &cfg).unwrap_or_else(|e| panic!("{}: {e}", p.name));
                    assert_eq!(prog.params, vec![0.3f32]);
                }
            }
        }
    }

    #[test]
    fn every_operation_generates_valid_wgsl() {
        for cfg in cfgs() {
            for e in every_operation() {
                generate(&e, &surfaces(), &cfg).unwrap_or_else(|err| panic!("{e:?}: {err}"));
            }
        }
    }

    #[test]
    fn values_past_f32_are_refused_and_poles_are_not() {
        let big = vec![PeriodicSurface::new(vec![crate::model::Term::new(
            1e300,
            [1.0, 0.0, 0.0],
            0.0,
            1.0,
        )])];
        let a = || Box::new(Expr::Surface(0));
        // x − x is 0 in f64 but NaN in f32 when x overflows: refused before the device runs.
        let e = Expr::binary(Binary::Sub, Expr::Surface(0), Expr::Surface(0));
        let err = check_portable(&e, &big).unwrap_err().to_string();
        assert!(err.contains("f32") && err.contains("--backend cpu"), "{err}");
        // Inside a division too, although the quotient itself is unbounded.
        let e = Expr::Binary(Binary::Div, a(), a());
        assert!(check_portable(&e, &big).is_err());
        // Coordinates grow with the domain: x²⁰·10³⁰ fits f32 over one cell, not over 100.
        let x20 = Expr::Binary(
            Binary::Mul,
            Box::new(Expr::Pow(Box::new(Expr::Coord(0)), 20)),
            Box::new(Expr::Num(1e30)),
        );
        let e = Expr::binary(Binary::Sub, x20.clone(), x20);
        assert!(check_range(&e, &big[..0], 1.0).is_ok());
        assert!(check_range(&e, &big[..0], 100.0).is_err());
        // Ordinary amplitudes, and a pole (an unbounded quotient of bounded operands), pass.
        let unit = surfaces();
        let e = Expr::Binary(Binary::Div, Box::new(Expr::Num(1.0)), Box::new(Expr::Surface(0)));
        assert!(check_portable(&e, &unit).is_ok());
        assert!(check_portable(&Expr::Num(1e39), &unit).is_err());
        assert!(check_portable(&Expr::Num(1e38), &unit).is_ok());
        // Numbers that f32 flushes to zero, too: a quotient by them is infinite on the device.
        let e = Expr::Binary(Binary::Div, Box::new(Expr::Surface(0)), Box::new(Expr::Num(6e-300)));
        assert!(check_portable(&e, &unit).is_err());
        assert!(check_portable(&Expr::Num(0.0), &unit).is_ok());
    }

    #[test]
    fn many_numbers_and_powers_generate_valid_wgsl() {
        // Up to MAX_PARAMS numbers; powers are unrolled.
        let terms: Vec<Expr> = (0..100)
            .map(|n| {
                Expr::binary(
                    Binary::Add,
                    Expr::Pow(Box::new(s(n % 4)), [0, 1, -3, 16_777_215][n % 4]),
                    Expr::Num(n as f64),
                )
            })
            .collect();
        let e = Expr::Extremum(Extremum::Max, terms);
        for cfg in cfgs() {
            let prog = generate(&e, &surfaces(), &cfg).unwrap_or_else(|err| panic!("{err}"));
            assert_eq!(prog.params.len(), 4 + 100);
            assert!(!prog.phi.contains("powi("), "powers are unrolled");
            // Every division, negative powers included, goes through div_ieee.
            assert!(!prog.phi.contains(" / "), "a raw division in\n{}", prog.phi);
            assert!(prog.phi.contains("div_ieee(vec4<f32>(1.0), "));
        }
        assert!(kernel_size(&e) > e.size());
    }

    #[test]
    fn numbers_do_not_change_the_source() {
        let cfg = &cfgs()[0];
        let a = Expr::Modulate(
            Box::new(s(0)),
            Box::new(Expr::Intersection(vec![s(1), Expr::Num(2.0)], vec![0.1, 0.2])),
            3.0,
        );
        let b = Expr::Modulate(
            Box::new(s(0)),
            Box::new(Expr::Intersection(vec![s(1), Expr::Num(-7.0)], vec![0.5, 0.0])),
            9.0,
        );
        let moved: Vec<PeriodicSurface> = surfaces()
            .into_iter()
            .map(|s| s.shifted([0.3, 0.1, 0.7]).with_level(0.4).times(2.0))
            .collect();
        let pa = generate(&a, &surfaces(), cfg).unwrap();
        let pb = generate(&b, &moved, cfg).unwrap();
        assert_eq!(pa.source, pb.source);
        assert_ne!(pa.params, pb.params);
        // A different structure is a different kernel.
        let c = Expr::Modulate(
            Box::new(s(1)),
            Box::new(Expr::Intersection(vec![s(0), Expr::Num(2.0)], vec![0.1, 0.2])),
            3.0,
        );
        assert_ne!(generate(&c, &surfaces(), cfg).unwrap().source, pa.source);
    }

    #[test]
    fn bad_expressions_are_model_errors() {
        let cfg = &cfgs()[0];
        let conv = Expr::Conv(Box::new(s(0)), Box::new(s(1)));
        assert!(generate(&conv, &surfaces(), cfg)
            .unwrap_err()
            .to_string()
            .contains("FFT"));
        assert!(matches!(generate(&s(9), &surfaces(), cfg), Err(GpuError::Model(_))));
        assert!(matches!(
            generate(&Expr::Extremum(Extremum::Min, vec![]), &surfaces(), cfg),
            Err(GpuError::Model(_))
        ));
        assert!(matches!(
            generate(&Expr::Intersection(vec![s(0)], vec![]), &surfaces(), cfg),
            Err(GpuError::Model(_))
        ));
    }

    #[test]
    fn invalid_wgsl_is_saved_and_named() {
        let err = shaders::validate("a broken test kernel", "fn broken( {").unwrap_err();
        let GpuError::Codegen { path: Some(path), .. } = &err else {
            panic!("{err}")
        };
        assert!(std::fs::read_to_string(path).unwrap().contains("fn broken("));
        assert!(err.to_string().contains(&path.display().to_string()));
        let _ = std::fs::remove_file(path);
    }
}

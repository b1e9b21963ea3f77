//! The expression tree of a model: periodic surfaces combined by the operations of §3.2.

use super::surface::PeriodicSurface;

/// An operation on two fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Binary {
    /// φ1 + φ2.
    Add,
    /// φ1 − φ2.
    Sub,
    /// φ1 · φ2 by a constant (and products in general).
    Mul,
    /// φ1 / φ2, IEEE 754 at a zero denominator on both backends.
    Div,
    /// ∪⁻: min(φ1, φ2), merges the − labyrinths (§3.2.1).
    UnionMin,
    /// ∪⁺: max(φ1, φ2), merges the + labyrinths.
    UnionMax,
    /// \⁻: max(φ1, −φ2) (§3.2.2).
    DifferenceMin,
    /// \⁺: min(φ1, −φ2).
    DifferenceMax,
    /// φ1 · φ2 (§3.2.3).
    Xor,
    /// A wall around a's zero set, in field units: |a| − t.
    Sheet,
}

/// The smaller of `a` and `b`, NaN when either is NaN: the one rule for min on both backends
/// (`f64::min` drops a NaN; WGSL's `min` is undefined for one, so `wgsl/common.wgsl`'s
/// `min_nan` tests bits), so a NaN reaches the non-finite count instead of vanishing.
#[inline]
pub fn min_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.min(b)
    }
}

/// The larger of `a` and `b`, NaN when either is NaN (see [`min_nan`]).
#[inline]
pub fn max_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

impl Binary {
    /// The operation on two numbers (min and max propagate NaN: [`min_nan`]).
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Binary::Add => a + b,
            Binary::Sub => a - b,
            Binary::Mul | Binary::Xor => a * b,
            Binary::Div => a / b,
            Binary::UnionMin => min_nan(a, b),
            Binary::UnionMax => max_nan(a, b),
            Binary::DifferenceMin => max_nan(a, -b),
            Binary::DifferenceMax => min_nan(a, -b),
            Binary::Sheet => a.abs() - b,
        }
    }

    /// The function name in model files, for the named operations.
    pub fn function(self) -> Option<&'static str> {
        Some(match self {
            Binary::UnionMin => "union_min",
            Binary::UnionMax => "union_max",
            Binary::DifferenceMin => "difference_min",
            Binary::DifferenceMax => "difference_max",
            Binary::Xor => "xor",
            Binary::Sheet => "sheet",
            _ => return None,
        })
    }

    /// The infix symbol of the arithmetic operations.
    pub fn symbol(self) -> Option<char> {
        Some(match self {
            Binary::Add => '+',
            Binary::Sub => '-',
            Binary::Mul => '*',
            Binary::Div => '/',
            _ => return None,
        })
    }
}

/// min or max over two or more fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Extremum {
    /// The least of the fields.
    Min,
    /// The greatest.
    Max,
}

/// A field expression. Surfaces are referred to by their index in the model's surface list;
/// coordinates are in cell units.
///
/// A tree must stay within [`limits`](super::limits) ([`Expr::check_limits`]): the engine walks
/// it by recursion, one stack frame per level. Loaded models always do; a tree built in code
/// deeper or larger than that is refused by the evaluators and by
/// [`spectral::lower`](crate::spectral::lower()) where they check, and may overflow the stack in
/// walks that do not (cloning, comparing and dropping are recursive too).
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A constant.
    Num(f64),
    /// The coordinate x, y or z (0, 1, 2) in cell units: grades a level or a thickness.
    Coord(usize),
    /// A periodic surface of the model.
    Surface(usize),
    /// −a.
    Neg(Box<Expr>),
    /// |a|.
    Abs(Box<Expr>),
    /// An integer power.
    Pow(Box<Expr>, i32),
    /// An operation on two fields.
    Binary(Binary, Box<Expr>, Box<Expr>),
    /// min or max of two or more fields.
    Extremum(Extremum, Vec<Expr>),
    /// Σ (φ_i − b_i)² (§3.2.4, Eq. 7): zero where every φ_i meets its level b_i.
    Intersection(Vec<Expr>, Vec<f64>),
    /// main + by / m (§3.2.5).
    Modulate(Box<Expr>, Box<Expr>, f64),
    /// ∭ over one periodic cell of a(q) b(r − q) dq (§3.2.6).
    Conv(Box<Expr>, Box<Expr>),
}

impl Expr {
    /// Shorthand for a binary node.
    pub fn binary(op: Binary, a: Expr, b: Expr) -> Expr {
        Expr::Binary(op, Box::new(a), Box::new(b))
    }

    /// The direct children of this node.
    pub fn children(&self) -> Vec<&Expr> {
        match self {
            Expr::Num(_) | Expr::Coord(_) | Expr::Surface(_) => vec![],
            Expr::Neg(a) | Expr::Abs(a) | Expr::Pow(a, _) => vec![a],
            Expr::Binary(_, a, b) | Expr::Modulate(a, b, _) | Expr::Conv(a, b) => vec![a, b],
            Expr::Extremum(_, xs) | Expr::Intersection(xs, _) => xs.iter().collect(),
        }
    }

    /// True when a node below or at this one satisfies `f`. Works on any depth (an explicit
    /// stack, no recursion).
    pub fn any(&self, f: &impl Fn(&Expr) -> bool) -> bool {
        let mut stack = vec![self];
        while let Some(e) = stack.pop() {
            if f(e) {
                return true;
            }
            stack.extend(e.children());
        }
        false
    }

    /// Whether the expression contains a convolution.
    pub fn has_conv(&self) -> bool {
        self.any(&|e| matches!(e, Expr::Conv(..)))
    }

    /// Whether the field depends on the position other than through periodic surfaces.
    pub fn uses_coords(&self) -> bool {
        self.any(&|e| matches!(e, Expr::Coord(_)))
    }

    /// Depth of the tree: a leaf has depth 0. Works on any depth (an explicit stack, no
    /// recursion), so it can measure a tree before [`MAX_DEPTH`](super::limits::MAX_DEPTH)
    /// is checked.
    pub fn depth(&self) -> usize {
        let mut deepest = 0;
        let mut stack = vec![(self, 0usize)];
        while let Some((e, d)) = stack.pop() {
            deepest = deepest.max(d);
            stack.extend(e.children().into_iter().map(|c| (c, d + 1)));
        }
        deepest
    }

    /// The number of nodes in the tree (a leaf is one; each level of an intersection counts
    /// as one). Works on any depth.
    pub fn size(&self) -> usize {
        let mut count = 0;
        let mut stack = vec![self];
        while let Some(e) = stack.pop() {
            count += 1;
            if let Expr::Intersection(_, levels) = e {
                count += levels.len();
            }
            stack.extend(e.children());
        }
        count
    }

    /// Whether the tree keeps the [`limits`](super::limits) that model files are held to:
    /// [`MAX_DEPTH`](super::limits::MAX_DEPTH) and [`MAX_NODES`](super::limits::MAX_NODES),
    /// each plus [`ENGINE_MARGIN`](super::limits::ENGINE_MARGIN) for the nodes the engine adds
    /// to a loaded tree (its level, as in [`Model::field`](super::Model::field)). The
    /// recursive walks of the engine (evaluators, code generation, printing) rely on them;
    /// [`Model::from_toml`](super::Model::from_toml) enforces them with a place in the file,
    /// and the evaluators check them again for trees built in code.
    ///
    /// # Errors
    /// A message naming the limit crossed and the tree's depth or size.
    pub fn check_limits(&self) -> Result<(), String> {
        use super::limits::{ENGINE_MARGIN, MAX_DEPTH, MAX_NODES};
        let (depth, size) = (self.depth(), self.size());
        if depth > MAX_DEPTH + ENGINE_MARGIN {
            return Err(format!(
                "the expression nests {depth} levels deep; the limit is {MAX_DEPTH} (cand_gpu::model::limits::MAX_DEPTH)"
            ));
        }
        if size > MAX_NODES + ENGINE_MARGIN {
            return Err(format!(
                "the expression holds {size} nodes; the limit is {MAX_NODES} (cand_gpu::model::limits::MAX_NODES)"
            ));
        }
        Ok(())
    }

    /// The expression's value at r (cell units).
    ///
    /// A convolution has no pointwise value; callers check [`Expr::has_conv`] first, and a
    /// `Conv` node evaluates to NaN here.
    pub fn eval(&self, surfaces: &[PeriodicSurface], r: [f64; 3]) -> f64 {
        let ev = |e: &Expr| e.eval(surfaces, r);
        match self {
            Expr::Num(c) => *c,
            Expr::Coord(a) => r[*a],
            Expr::Surface(i) => surfaces[*i].eval(r),
            Expr::Neg(a) => -ev(a),
            Expr::Abs(a) => ev(a).abs(),
            Expr::Pow(a, n) => ev(a).powi(*n),
            Expr::Binary(op, a, b) => op.apply(ev(a), ev(b)),
            Expr::Extremum(Extremum::Min, xs) => xs.iter().map(ev).fold(f64::INFINITY, min_nan),
            Expr::Extremum(Extremum::Max, xs) => xs.iter().map(ev).fold(f64::NEG_INFINITY, max_nan),
            Expr::Intersection(xs, bs) => xs.iter().zip(bs).map(|(x, b)| (ev(x) - b).powi(2)).sum(),
            Expr::Modulate(a, b, m) => ev(a) + ev(b) / m,
            Expr::Conv(..) => f64::NAN,
        }
    }

    /// The value and the gradient at r, by forward differentiation of the tree with the
    /// surfaces' analytic gradients. Where min, max or abs switch branches the gradient is
    /// that of the branch taken.
    pub fn eval_grad(&self, surfaces: &[PeriodicSurface], r: [f64; 3]) -> (f64, [f64; 3]) {
        let ev = |e: &Expr| e.eval_grad(surfaces, r);
        let scale = |g: [f64; 3], s: f64| g.map(|x| x * s);
        let add = |g: [f64; 3], h: [f64; 3], s: f64| [g[0] + s * h[0], g[1] + s * h[1], g[2] + s * h[2]];
        match self {
            Expr::Num(c) => (*c, [0.0; 3]),
            Expr::Coord(a) => {
                let mut g = [0.0; 3];
                g[*a] = 1.0;
                (r[*a], g)
            }
            Expr::Surface(i) => (surfaces[*i].eval(r), surfaces[*i].gradient(r)),
            Expr::Neg(a) => {
                let (v, g) = ev(a);
                (-v, scale(g, -1.0))
            }
            Expr::Abs(a) => {
                let (v, g) = ev(a);
                (v.abs(), scale(g, if v < 0.0 { -1.0 } else { 1.0 }))
            }
            Expr::Pow(a, n) => {
                let (v, g) = ev(a);
                (v.powi(*n), scale(g, *n as f64 * v.powi(n - 1)))
            }
            Expr::Binary(op, a, b) => {
                let ((u, gu), (w, gw)) = (ev(a), ev(b));
                let value = op.apply(u, w);
                let g = match op {
                    Binary::Add => add(gu, gw, 1.0),
                    Binary::Sub => add(gu, gw, -1.0),
                    Binary::Mul | Binary::Xor => add(scale(gu, w), gw, u),
                    Binary::Div => add(scale(gu, 1.0 / w), gw, -u / (w * w)),
                    Binary::UnionMin => {
                        if u <= w {
                            gu
                        } else {
                            gw
                        }
                    }
                    Binary::UnionMax => {
                        if u >= w {
                            gu
                        } else {
                            gw
                        }
                    }
                    Binary::DifferenceMin => {
                        if u >= -w {
                            gu
                        } else {
                            scale(gw, -1.0)
                        }
                    }
                    Binary::DifferenceMax => {
                        if u <= -w {
                            gu
                        } else {
                            scale(gw, -1.0)
                        }
                    }
                    Binary::Sheet => add(scale(gu, if u < 0.0 { -1.0 } else { 1.0 }), gw, -1.0),
                };
                (value, g)
            }
            Expr::Extremum(kind, xs) => {
                let mut best = ev(&xs[0]);
                for x in &xs[1..] {
                    let c = ev(x);
                    let better = match kind {
                        Extremum::Min => c.0 < best.0,
                        Extremum::Max => c.0 > best.0,
                    };
                    if better {
                        best = c;
                    }
                }
                best
            }
            Expr::Intersection(xs, bs) => xs.iter().zip(bs).fold((0.0, [0.0; 3]), |(v, g), (x, b)| {
                let (u, gu) = ev(x);
                (v + (u - b).powi(2), add(g, gu, 2.0 * (u - b)))
            }),
            Expr::Modulate(a, b, m) => {
                let ((u, gu), (w, gw)) = (ev(a), ev(b));
                (u + w / m, add(gu, gw, 1.0 / m))
            }
            Expr::Conv(..) => (f64::NAN, [f64::NAN; 3]),
        }
    }

    /// The expression as one cosine sum, when it is a linear combination of surfaces and
    /// constants (sums, differences, scalar multiples, negation, modulation); `None` otherwise.
    pub fn as_cosine_sum(&self, surfaces: &[PeriodicSurface]) -> Option<PeriodicSurface> {
        let sum = |e: &Expr| e.as_cosine_sum(surfaces);
        let constant = |e: &Expr| match e {
            Expr::Num(c) => Some(*c),
            Expr::Neg(a) => match **a {
                Expr::Num(c) => Some(-c),
                _ => None,
            },
            _ => None,
        };
        Some(match self {
            Expr::Num(c) => PeriodicSurface::default().with_level(-c),
            Expr::Surface(i) => surfaces.get(*i)?.clone(),
            Expr::Neg(a) => sum(a)?.times(-1.0),
            Expr::Binary(Binary::Add, a, b) => sum(a)?.plus(&sum(b)?),
            Expr::Binary(Binary::Sub, a, b) => sum(a)?.plus(&sum(b)?.times(-1.0)),
            Expr::Binary(Binary::Mul, a, b) => match (constant(a), constant(b)) {
                (Some(c), _) => sum(b)?.times(c),
                (_, Some(c)) => sum(a)?.times(c),
                _ => return None,
            },
            Expr::Binary(Binary::Div, a, b) => match constant(b) {
                Some(c) if c != 0.0 => sum(a)?.times(1.0 / c),
                _ => return None,
            },
            Expr::Modulate(a, b, m) => sum(a)?.plus(&sum(b)?.times(1.0 / m)),
            _ => return None,
        })
    }

    /// An upper bound on |value| over all of space, from the surfaces' Σ|A_k| + |C| pushed
    /// through the operations; the coordinates count as bounded by `coord_bound`. It scales
    /// the tolerance of f32 evaluation. Infinite where no bound follows (a division).
    pub fn magnitude(&self, surfaces: &[PeriodicSurface], coord_bound: f64) -> f64 {
        let mg = |e: &Expr| e.magnitude(surfaces, coord_bound);
        match self {
            Expr::Num(c) => c.abs(),
            Expr::Coord(_) => coord_bound,
            Expr::Surface(i) => surfaces[*i].amplitude() + surfaces[*i].level.abs(),
            Expr::Neg(a) | Expr::Abs(a) => mg(a),
            Expr::Pow(a, n) if *n >= 0 => mg(a).powi(*n),
            Expr::Pow(..) => f64::INFINITY,
            Expr::Binary(op, a, b) => match op {
                Binary::Mul | Binary::Xor => mg(a) * mg(b),
                Binary::Div => f64::INFINITY,
                Binary::Add | Binary::Sub | Binary::Sheet => mg(a) + mg(b),
                _ => mg(a).max(mg(b)),
            },
            Expr::Extremum(_, xs) => xs.iter().map(mg).fold(0.0, f64::max),
            Expr::Intersection(xs, bs) => xs.iter().zip(bs).map(|(x, b)| (mg(x) + b.abs()).powi(2)).sum(),
            Expr::Modulate(a, b, m) => mg(a) + mg(b) / m.abs(),
            Expr::Conv(a, b) => mg(a) * mg(b),
        }
    }

    /// The expression in model-file syntax; `names[i]` is the name of surface i. Parsing the
    /// result gives the same tree back.
    pub fn to_source(&self, names: &[String]) -> String {
        let mut s = String::new();
        self.write(names, &mut s, 0);
        s
    }

    /// Writes the expression; `prec` is the binding strength of the context (0 = none,
    /// 1 = +−, 2 = */, 3 = unary minus, 4 = ^).
    fn write(&self, names: &[String], out: &mut String, prec: u8) {
        let list = |xs: &[&Expr], out: &mut String| {
            for (n, x) in xs.iter().enumerate() {
                if n > 0 {
                    out.push_str(", ");
                }
                x.write(names, out, 0);
            }
        };
        match self {
            Expr::Num(c) => {
                let text = format_number(*c);
                if c.is_sign_negative() && prec > 0 {
                    out.push_str(&format!("({text})"));
                } else {
                    out.push_str(&text);
                }
            }
            Expr::Coord(a) => out.push(['x', 'y', 'z'][*a]),
            Expr::Surface(i) => out.push_str(&names[*i]),
            Expr::Neg(a) => {
                if prec > 3 {
                    out.push('(');
                }
                out.push('-');
                // `-2` reads back as the number −2, so a negated number keeps its parentheses.
                if let Expr::Num(_) = **a {
                    out.push('(');
                    a.write(names, out, 0);
                    out.push(')');
                } else {
                    a.write(names, out, 3);
                }
                if prec > 3 {
                    out.push(')');
                }
            }
            Expr::Pow(a, n) => {
                if prec > 4 {
                    out.push('(');
                }
                a.write(names, out, 5);
                out.push_str(&format!("^{n}"));
                if prec > 4 {
                    out.push(')');
                }
            }
            Expr::Binary(op, a, b) => match op.symbol() {
                Some(sym) => {
                    let p = if matches!(op, Binary::Add | Binary::Sub) { 1 } else { 2 };
                    if prec > p {
                        out.push('(');
                    }
                    a.write(names, out, p);
                    out.push_str(&format!(" {sym} "));
                    b.write(names, out, p + 1);
                    if prec > p {
                        out.push(')');
                    }
                }
                None => {
                    out.push_str(op.function().unwrap_or("?"));
                    out.push('(');
                    list(&[a, b], out);
                    out.push(')');
                }
            },
            Expr::Abs(a) => {
                out.push_str("abs(");
                list(&[a], out);
                out.push(')');
            }
            Expr::Extremum(kind, xs) => {
                out.push_str(if *kind == Extremum::Min { "min(" } else { "max(" });
                list(&xs.iter().collect::<Vec<_>>(), out);
                out.push(')');
            }
            Expr::Intersection(xs, bs) => {
                out.push_str("intersection(");
                list(&xs.iter().collect::<Vec<_>>(), out);
                if bs.iter().any(|&b| b != 0.0) {
                    let levels: Vec<String> = bs.iter().map(|&b| format_number(b)).collect();
                    out.push_str(&format!(", levels = [{}]", levels.join(", ")));
                }
                out.push(')');
            }
            Expr::Modulate(a, b, m) => {
                out.push_str("modulate(");
                list(&[a, b], out);
                out.push_str(&format!(", {})", format_number(*m)));
            }
            Expr::Conv(a, b) => {
                out.push_str("conv(");
                list(&[a, b], out);
                out.push(')');
            }
        }
    }
}

/// The shortest text that parses back to the same f64.
fn format_number(c: f64) -> String {
    format!("{c:?}")
}

//! The expression language of model files.
//!
//! ```text
//! expr    := term (('+' | '-') term)*
//! term    := unary (('*' | '/') unary)*
//! unary   := '-' unary | power
//! power   := atom ('^' integer)?
//! atom    := number | name | function '(' args ')' | '(' expr ')'
//! ```
//! Names are the model's surfaces, the coordinates `x`, `y`, `z` (cell units) and `pi`.
//! Functions: the operations of §3.2 (`union_min`, `union_max`, `difference_min`,
//! `difference_max`, `xor`, `intersection`, `modulate`, `conv`) and `abs`, `min`, `max`,
//! `sheet`. `intersection(A, B, C, levels = [b1, b2, b3])` takes the levels of Eq. 7.

use super::expr::{Binary, Expr, Extremum};
use super::limits::{MAX_DEPTH, MAX_EXPONENT, MAX_NODES};
use std::ops::Range;

/// A mistake in an expression, with the byte range it covers in the expression's text.
#[derive(Clone, Debug, PartialEq)]
pub struct ParseError {
    /// The bytes of the expression's text the mistake covers.
    pub span: Range<usize>,
    /// What is wrong.
    pub message: String,
    /// What would have been right there, when one thing would.
    pub help: Option<String>,
    /// Whether the expression crossed one of the [`limits`](super::limits) (depth, size).
    pub limit: bool,
}

impl ParseError {
    fn new(span: Range<usize>, message: impl Into<String>) -> Self {
        ParseError {
            span,
            message: message.into(),
            help: None,
            limit: false,
        }
    }

    fn help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// The error for an expression that nests deeper than [`MAX_DEPTH`] at `span`.
    pub fn too_deep(span: Range<usize>) -> Self {
        ParseError {
            limit: true,
            ..ParseError::new(
                span,
                format!("the expression nests more than {MAX_DEPTH} levels deep here"),
            )
            .help(format!(
                "model files nest at most {MAX_DEPTH} levels (parentheses, calls, unary minus, derived \
                     surfaces and each `+ - * /` of a chain count); a sum of many surfaces is one surface: \
                     list all their terms in one `A`, `H`, `P`, `L` entry"
            ))
        }
    }
}

/// The names with a meaning of their own; surfaces may not take them.
pub const RESERVED: &[&str] = &[
    "x",
    "y",
    "z",
    "pi",
    "abs",
    "min",
    "max",
    "sheet",
    "union_min",
    "union_max",
    "difference_min",
    "difference_max",
    "xor",
    "intersection",
    "modulate",
    "conv",
    "convolve",
    "levels",
];

/// Whether `name` can stand for a surface in an expression.
pub fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f64),
    Int(i64),
    Name(String),
    Sym(char),
    /// Text that is no token; the lexer holds the error.
    Bad,
    End,
}

fn describe(t: &Tok) -> String {
    match t {
        Tok::Num(v) => format!("number `{v}`"),
        Tok::Int(v) => format!("number `{v}`"),
        Tok::Name(n) => format!("`{n}`"),
        Tok::Sym(c) => format!("`{c}`"),
        Tok::Bad => "invalid text".into(),
        Tok::End => "end of expression".into(),
    }
}

/// Tokens on demand, so that a parse that stops early (at a limit) has read no further.
struct Lexer<'s> {
    src: &'s str,
    at: usize,
    /// The first lexical error; the lexer yields only the end after it.
    error: Option<ParseError>,
}

impl Lexer<'_> {
    fn next(&mut self) -> (Tok, Range<usize>) {
        match self.lex() {
            Ok(t) => t,
            Err(e) => {
                let span = e.span.clone();
                self.error = Some(e);
                self.at = self.src.len();
                (Tok::Bad, span)
            }
        }
    }

    fn lex(&mut self) -> Result<(Tok, Range<usize>), ParseError> {
        let (src, bytes) = (self.src, self.src.as_bytes());
        let mut i = self.at;
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        if i == bytes.len() {
            self.at = i;
            return Ok((Tok::End, i..i));
        }
        let c = bytes[i];
        let tok = if c.is_ascii_digit() || (c == b'.' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            if i < bytes.len() && (bytes[i] == b'e' || bytes[i] == b'E') {
                let mut j = i + 1;
                if j < bytes.len() && (bytes[j] == b'+' || bytes[j] == b'-') {
                    j += 1;
                }
                if j < bytes.len() && bytes[j].is_ascii_digit() {
                    i = j;
                    while i < bytes.len() && bytes[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let text = &src[start..i];
            let tok = if text.bytes().all(|b| b.is_ascii_digit()) {
                text.parse().map(Tok::Int).or_else(|_| text.parse().map(Tok::Num))
            } else {
                text.parse().map(Tok::Num)
            };
            match tok {
                Ok(Tok::Num(v)) if !v.is_finite() => {
                    return Err(ParseError::new(start..i, format!("`{text}` is not a finite number")))
                }
                Ok(t) => t,
                Err(_) => return Err(ParseError::new(start..i, format!("`{text}` is not a number"))),
            }
        } else if c.is_ascii_alphabetic() || c == b'_' {
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            Tok::Name(src[start..i].to_string())
        } else if b"+-*/^(),=[]".contains(&c) {
            i += 1;
            Tok::Sym(c as char)
        } else {
            let ch = src[i..].chars().next().unwrap_or('?');
            return Err(
                ParseError::new(i..i + ch.len_utf8(), format!("unexpected character `{ch}`"))
                    .help("expressions use numbers, names, + - * / ^, parentheses and function calls"),
            );
        };
        self.at = i;
        Ok((tok, start..i))
    }
}

/// How a name in an expression resolves: to a subexpression, or to a message that says why
/// it cannot.
pub type Resolver<'a> = dyn FnMut(&str) -> Result<Expr, String> + 'a;

/// What the parser asks of the model it reads for: what names stand for, and whether a
/// convolution can be computed.
pub trait Scope {
    /// What `name` stands for, or a message (and a help) that says why it stands for
    /// nothing. `depth` is the nesting level of the name: a derived surface parses its own
    /// text from there ([`parse_in`]), so chains of derived surfaces count toward [`MAX_DEPTH`].
    fn resolve(&mut self, name: &str, depth: usize) -> Result<Expr, (String, Option<String>)>;

    /// Whether `conv(a, b)` can be computed; if not, the message and its help.
    fn check_conv(&mut self, _a: &Expr, _b: &Expr) -> Result<(), (String, String)> {
        Ok(())
    }
}

impl<F: FnMut(&str) -> Result<Expr, String>> Scope for F {
    fn resolve(&mut self, name: &str, _depth: usize) -> Result<Expr, (String, Option<String>)> {
        self(name).map_err(|m| (m, None))
    }
}

/// A parsed subexpression and the height of its tree.
type Node = (Expr, usize);

struct Parser<'s, 'r> {
    lexer: Lexer<'s>,
    prev: (Tok, Range<usize>),
    cur: (Tok, Range<usize>),
    ahead: Option<(Tok, Range<usize>)>,
    scope: &'r mut dyn Scope,
    /// Name errors, collected so that one run reports all of them.
    errors: Vec<ParseError>,
    /// The nesting level of the parser's recursion (starts at the caller's).
    depth: usize,
    /// Nodes built so far.
    nodes: usize,
}

/// Parses `src`, resolving names through `resolve`.
///
/// # Errors
/// Every error found: a syntax error ends the parse, unknown names are all reported.
pub fn parse(src: &str, resolve: &mut Resolver<'_>) -> Result<Expr, Vec<ParseError>> {
    let mut scope = |name: &str| resolve(name);
    parse_in(src, &mut scope, 0)
}

/// Parses `src` at nesting level `depth` (0 for a top-level expression) in `scope`.
///
/// # Errors
/// Every error found: a syntax error or a crossed limit ([`MAX_DEPTH`], [`MAX_NODES`],
/// [`MAX_EXPONENT`]) ends the parse; unknown names and impossible convolutions are all reported.
pub fn parse_in(src: &str, scope: &mut dyn Scope, depth: usize) -> Result<Expr, Vec<ParseError>> {
    let mut lexer = Lexer {
        src,
        at: 0,
        error: None,
    };
    let cur = lexer.next();
    let mut p = Parser {
        lexer,
        prev: (Tok::End, 0..0),
        cur,
        ahead: None,
        scope,
        errors: Vec::new(),
        depth,
        nodes: 0,
    };
    let result = p.expr().and_then(|e| {
        p.expect_end()?;
        Ok(e)
    });
    match result {
        Ok((e, _)) if p.errors.is_empty() => Ok(e),
        Ok(_) => Err(p.errors),
        Err(e) => {
            // A syntax error at invalid text is the lexer's error.
            p.errors.push(p.lexer.error.take().unwrap_or(e));
            Err(p.errors)
        }
    }
}

const EXPECT_OPERAND: &str = "a number, a surface name, a function call or `(`";

impl Parser<'_, '_> {
    fn current(&self) -> &(Tok, Range<usize>) {
        &self.cur
    }

    fn peek(&self) -> &Tok {
        &self.current().0
    }

    /// The token after the current one.
    fn peek_second(&mut self) -> &Tok {
        if self.ahead.is_none() {
            self.ahead = Some(self.lexer.next());
        }
        &self.ahead.as_ref().expect("filled above").0
    }

    fn span(&self) -> Range<usize> {
        self.current().1.clone()
    }

    fn bump(&mut self) -> (Tok, Range<usize>) {
        let next = match self.ahead.take() {
            Some(t) => t,
            None if self.cur.0 == Tok::End || self.cur.0 == Tok::Bad => self.cur.clone(),
            None => self.lexer.next(),
        };
        let t = std::mem::replace(&mut self.cur, next);
        self.prev = t.clone();
        t
    }

    fn eat(&mut self, c: char) -> bool {
        if *self.peek() == Tok::Sym(c) {
            self.bump();
            true
        } else {
            false
        }
    }

    fn unexpected(&self, expected: &str) -> ParseError {
        ParseError::new(
            self.span(),
            format!("expected {expected}, found {}", describe(self.peek())),
        )
    }

    fn expect(&mut self, c: char, context: &str) -> Result<(), ParseError> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(self.unexpected(&format!("`{c}` {context}")))
        }
    }

    fn expect_end(&mut self) -> Result<(), ParseError> {
        match self.peek() {
            Tok::End => Ok(()),
            Tok::Sym(')') => Err(ParseError::new(self.span(), "unmatched `)`")),
            _ => Err(self.unexpected("an operator (+ - * / ^) or the end of the expression")),
        }
    }

    /// One level deeper into the recursion, at the current token.
    fn enter(&mut self) -> Result<(), ParseError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(ParseError::too_deep(self.span()));
        }
        Ok(())
    }

    /// Counts `count` new nodes whose tree is `height` high, built at `at`.
    fn built(&mut self, count: usize, height: usize, at: Range<usize>) -> Result<(), ParseError> {
        self.nodes += count;
        if height > MAX_DEPTH {
            return Err(ParseError::too_deep(at));
        }
        if self.nodes > MAX_NODES {
            return Err(ParseError {
                limit: true,
                ..ParseError::new(at, format!("the expression holds more than {MAX_NODES} nodes here")).help(format!(
                    "model files hold at most {MAX_NODES} nodes per expression, counting each use of a \
                         derived surface as a copy of it; use fewer or smaller pieces"
                ))
            });
        }
        Ok(())
    }

    /// A node over `children`, built at `at`.
    fn node(&mut self, e: Expr, children: &[usize], at: Range<usize>) -> Result<Node, ParseError> {
        let height = children.iter().max().map_or(0, |h| h + 1);
        self.built(1, height, at)?;
        Ok((e, height))
    }

    fn expr(&mut self) -> Result<Node, ParseError> {
        self.enter()?;
        let mut lhs = self.term()?;
        loop {
            let op = match self.peek() {
                Tok::Sym('+') => Binary::Add,
                Tok::Sym('-') => Binary::Sub,
                _ => break,
            };
            let at = self.bump().1;
            let rhs = self.term()?;
            lhs = self.node(Expr::binary(op, lhs.0, rhs.0), &[lhs.1, rhs.1], at)?;
        }
        self.depth -= 1;
        Ok(lhs)
    }

    fn term(&mut self) -> Result<Node, ParseError> {
        let mut lhs = self.unary()?;
        loop {
            let op = match self.peek() {
                Tok::Sym('*') => Binary::Mul,
                Tok::Sym('/') => Binary::Div,
                _ => return Ok(lhs),
            };
            let at = self.bump().1;
            let rhs = self.unary()?;
            lhs = self.node(Expr::binary(op, lhs.0, rhs.0), &[lhs.1, rhs.1], at)?;
        }
    }

    fn unary(&mut self) -> Result<Node, ParseError> {
        if *self.peek() == Tok::Sym('-') {
            self.enter()?;
            let at = self.bump().1;
            let (e, h) = self.unary()?;
            self.depth -= 1;
            // A negative literal stays a number, so that printing and parsing agree.
            return match e {
                Expr::Num(v) if self.prev.0 != Tok::Sym(')') => Ok((Expr::Num(-v), h)),
                e => self.node(Expr::Neg(Box::new(e)), &[h], at),
            };
        }
        self.power()
    }

    fn power(&mut self) -> Result<Node, ParseError> {
        let (base, h) = self.atom()?;
        if *self.peek() != Tok::Sym('^') {
            return Ok((base, h));
        }
        let at = self.bump().1;
        let negative = self.eat('-');
        let span = self.span();
        match self.bump().0 {
            Tok::Int(n) if n <= MAX_EXPONENT as i64 => {
                let n = if negative { -(n as i32) } else { n as i32 };
                if *self.peek() == Tok::Sym('^') {
                    return Err(ParseError::new(self.span(), "chained `^` is ambiguous").help("add parentheses"));
                }
                self.node(Expr::Pow(Box::new(base), n), &[h], at)
            }
            Tok::Int(n) => Err(ParseError::new(
                span,
                format!("the exponent {n} is larger than {MAX_EXPONENT} (2^24), the largest both backends take"),
            )
            .help("a power that high is 0 or infinite at almost every point: use a smaller exponent")),
            // A whole number too long for an integer token is a number token.
            Tok::Num(v) if v.fract() == 0.0 && v.abs() > MAX_EXPONENT as f64 => Err(ParseError::new(
                span.clone(),
                format!(
                    "the exponent {} is larger than {MAX_EXPONENT} (2^24), the largest both backends take",
                    &self.lexer.src[span]
                ),
            )
            .help("a power that high is 0 or infinite at almost every point: use a smaller exponent")),
            _ => Err(ParseError::new(span, "the exponent of `^` must be an integer").help("write e.g. `A^2`")),
        }
    }

    fn atom(&mut self) -> Result<Node, ParseError> {
        let (tok, span) = self.current().clone();
        match tok {
            Tok::Num(v) => {
                self.bump();
                self.node(Expr::Num(v), &[], span)
            }
            Tok::Int(v) => {
                self.bump();
                self.node(Expr::Num(v as f64), &[], span)
            }
            Tok::Sym('(') => {
                self.bump();
                let e = self.expr()?;
                self.expect(')', "to close the parenthesis")?;
                Ok(e)
            }
            Tok::Name(name) => {
                self.bump();
                if *self.peek() == Tok::Sym('(') {
                    return self.call(&name, span);
                }
                let e = match name.as_str() {
                    "x" => Expr::Coord(0),
                    "y" => Expr::Coord(1),
                    "z" => Expr::Coord(2),
                    "pi" => Expr::Num(std::f64::consts::PI),
                    _ if RESERVED.contains(&name.as_str()) => {
                        return Err(ParseError::new(span, format!("`{name}` is a function"))
                            .help(format!("call it: `{name}(…)`")))
                    }
                    _ => match self.scope.resolve(&name, self.depth) {
                        Ok(e) => e,
                        Err((message, help)) => {
                            let e = ParseError::new(span.clone(), message);
                            self.errors.push(match help {
                                Some(h) => e.help(h),
                                None => e,
                            });
                            Expr::Num(0.0)
                        }
                    },
                };
                let (height, size) = (e.depth(), e.size());
                self.built(size, height, span)?;
                Ok((e, height))
            }
            _ => Err(self.unexpected(EXPECT_OPERAND)),
        }
    }

    /// A number, possibly negative, where the syntax wants a constant.
    fn constant(&mut self, what: &str) -> Result<(f64, Range<usize>), ParseError> {
        let start = self.span().start;
        let negative = self.eat('-');
        let (tok, span) = self.current().clone();
        let v = match tok {
            Tok::Num(v) => v,
            Tok::Int(v) => v as f64,
            _ => return Err(self.unexpected(&format!("a number for {what}"))),
        };
        self.bump();
        self.built(1, 0, span.clone())?;
        Ok((if negative { -v } else { v }, start..span.end))
    }

    fn call(&mut self, name: &str, name_span: Range<usize>) -> Result<Node, ParseError> {
        self.expect('(', "after the function name")?;
        let open = name_span.start..self.prev.1.end;
        let mut args = Vec::new();
        let mut heights = Vec::new();
        let mut levels: Option<Vec<f64>> = None;
        let mut number: Option<(f64, Range<usize>)> = None;
        if !self.eat(')') {
            loop {
                if name == "modulate" && args.len() == 2 {
                    number = Some(self.constant("the modulation index m")?);
                } else if name == "intersection"
                    && matches!(self.peek(), Tok::Name(n) if n == "levels")
                    && *self.peek_second() == Tok::Sym('=')
                {
                    self.bump();
                    self.bump();
                    self.expect('[', "to open the list of levels")?;
                    let mut ls = Vec::new();
                    if !self.eat(']') {
                        loop {
                            ls.push(self.constant("a level")?.0);
                            if self.eat(']') {
                                break;
                            }
                            self.expect(',', "or `]` in the list of levels")?;
                        }
                    }
                    levels = Some(ls);
                } else {
                    let (e, h) = self.expr()?;
                    args.push(e);
                    heights.push(h);
                }
                if self.eat(')') {
                    break;
                }
                if levels.is_some() {
                    return Err(self.unexpected("`)`: `levels = […]` comes last"));
                }
                self.expect(',', "or `)` in the argument list")?;
            }
        }
        let call_span = name_span.start..self.prev.1.end;
        let arity = |want: usize, usage: &str, args: &[Expr]| -> Result<(), ParseError> {
            if args.len() == want {
                Ok(())
            } else {
                Err(ParseError::new(
                    call_span.clone(),
                    format!(
                        "`{name}` takes {want} argument{}, found {}",
                        if want == 1 { "" } else { "s" },
                        args.len()
                    ),
                )
                .help(format!("write `{usage}`")))
            }
        };
        let binary_op = match name {
            "union_min" => Some(Binary::UnionMin),
            "union_max" => Some(Binary::UnionMax),
            "difference_min" => Some(Binary::DifferenceMin),
            "difference_max" => Some(Binary::DifferenceMax),
            "xor" => Some(Binary::Xor),
            "sheet" => Some(Binary::Sheet),
            _ => None,
        };
        let two = |args: Vec<Expr>| {
            let mut it = args.into_iter();
            let a = it.next().unwrap_or(Expr::Num(0.0));
            let b = it.next().unwrap_or(Expr::Num(0.0));
            (Box::new(a), Box::new(b))
        };
        let e = match name {
            _ if binary_op.is_some() => {
                let op = binary_op.unwrap_or(Binary::Add);
                let usage = if op == Binary::Sheet {
                    "sheet(a, t)".to_string()
                } else {
                    format!("{name}(a, b)")
                };
                arity(2, &usage, &args)?;
                let (a, b) = two(args);
                Expr::Binary(op, a, b)
            }
            "conv" | "convolve" => {
                arity(2, "conv(a, b)", &args)?;
                let (a, b) = two(args);
                if let Err((message, help)) = self.scope.check_conv(&a, &b) {
                    self.errors.push(ParseError::new(call_span.clone(), message).help(help));
                }
                Expr::Conv(a, b)
            }
            "abs" => {
                arity(1, "abs(a)", &args)?;
                Expr::Abs(two(args).0)
            }
            "min" | "max" => {
                if args.len() < 2 {
                    return Err(
                        ParseError::new(call_span, format!("`{name}` takes two or more arguments"))
                            .help(format!("write `{name}(a, b, …)`")),
                    );
                }
                let kind = if name == "min" { Extremum::Min } else { Extremum::Max };
                Expr::Extremum(kind, args)
            }
            "intersection" => {
                if args.len() < 2 {
                    return Err(ParseError::new(call_span, "`intersection` takes two or more surfaces")
                        .help("write `intersection(A, B, C)` or `intersection(A, B, C, levels = [0, 0.5, 0])`"));
                }
                let levels = levels.unwrap_or_else(|| vec![0.0; args.len()]);
                if levels.len() != args.len() {
                    return Err(ParseError::new(
                        call_span,
                        format!("`intersection` has {} surfaces but {} levels", args.len(), levels.len()),
                    )
                    .help("give one level b_i per surface"));
                }
                Expr::Intersection(args, levels)
            }
            "modulate" => {
                let Some((m, m_span)) = number else {
                    return Err(ParseError::new(
                        call_span,
                        format!("`modulate` takes 3 arguments, found {}", args.len()),
                    )
                    .help("write `modulate(main, by, m)` with a number m"));
                };
                if m == 0.0 {
                    // Not a syntax error: report it and read on, so later mistakes show too.
                    self.errors.push(
                        ParseError::new(m_span, "the modulation index m must not be 0")
                            .help("modulate(main, by, m) is main + by / m: use m = 1 for equal weight"),
                    );
                }
                let (a, b) = two(args);
                Expr::Modulate(a, b, m)
            }
            _ => {
                return Err(ParseError::new(open, format!("unknown function `{name}`")).help(
                    "the functions are union_min, union_max, difference_min, difference_max, xor, intersection, \
                     modulate, conv, sheet, abs, min, max",
                ))
            }
        };
        self.node(e, &heights, name_span)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        ["A", "B", "G", "X1"].map(String::from).to_vec()
    }

    fn p(src: &str) -> Result<Expr, Vec<ParseError>> {
        let names = names();
        parse(src, &mut |n: &str| {
            names
                .iter()
                .position(|m| m == n)
                .map(Expr::Surface)
                .ok_or_else(|| format!("unknown surface `{n}`"))
        })
    }

    #[test]
    fn precedence_and_shapes() {
        use Expr::{Intersection, Modulate, Neg, Num, Pow, Surface};
        let s = |i| Box::new(Surface(i));
        assert_eq!(
            p("A + B * G").unwrap(),
            Expr::binary(
                Binary::Add,
                Surface(0),
                Expr::binary(Binary::Mul, Surface(1), Surface(2))
            )
        );
        assert_eq!(p("-A^2").unwrap(), Neg(Box::new(Pow(s(0), 2))));
        assert_eq!(p("A - -2").unwrap(), Expr::binary(Binary::Sub, Surface(0), Num(-2.0)));
        assert_eq!(
            p("modulate(union_min(A, B), G, 5)").unwrap(),
            Modulate(
                Box::new(Expr::binary(Binary::UnionMin, Surface(0), Surface(1))),
                s(2),
                5.0
            )
        );
        assert_eq!(
            p("intersection(A, B, X1, levels = [0.5, 0, -1e-2])").unwrap(),
            Intersection(vec![Surface(0), Surface(1), Surface(3)], vec![0.5, 0.0, -0.01])
        );
        assert_eq!(p("sheet(G, 0.1 + 0.2*z)").unwrap().uses_coords(), true);
        assert_eq!(
            p("2*pi").unwrap(),
            Expr::binary(Binary::Mul, Num(2.0), Num(std::f64::consts::PI))
        );
    }

    #[test]
    fn errors_point_at_the_spot() {
        let e = &p("union_min(A, Q)").unwrap_err()[0];
        assert_eq!((e.span.clone(), e.message.as_str()), (13..14, "unknown surface `Q`"));
        let e = &p("A + * B").unwrap_err()[0];
        assert_eq!(e.span, 4..5);
        assert!(e.message.starts_with("expected a number"), "{}", e.message);
        let e = &p("modulate(A, B, 0)").unwrap_err()[0];
        assert_eq!(e.span, 15..16);
        let e = &p("A^1.5").unwrap_err()[0];
        assert_eq!(e.message, "the exponent of `^` must be an integer");
        let e = &p("(A + B").unwrap_err()[0];
        assert_eq!(
            e.message,
            "expected `)` to close the parenthesis, found end of expression"
        );
        let e = &p("frob(A)").unwrap_err()[0];
        assert_eq!(e.message, "unknown function `frob`");
        assert_eq!(p("Q + R").unwrap_err().len(), 2, "every unknown name is reported");
        assert!(p("1e999").is_err());
        assert!(p("A ^ 2 ^ 2").is_err());
        assert!(p("xor(A)").is_err());
        assert!(p("").is_err());
        assert!(p("A $").is_err());
    }

    /// Runs `f` on a thread with the stack of a rayon worker (2 MiB), so that a recursion that
    /// input could deepen shows as an overflow here.
    fn on_small_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
        std::thread::Builder::new()
            .stack_size(2 << 20)
            .spawn(f)
            .unwrap()
            .join()
            .unwrap()
    }

    fn limit_error(src: String) -> ParseError {
        on_small_stack(move || {
            let errors = p(&src).unwrap_err();
            assert_eq!(errors.len(), 1, "{errors:?}");
            errors.into_iter().next().unwrap()
        })
    }

    #[test]
    fn deep_and_long_expressions_stop_at_the_limits() {
        let n = 100_000;
        for src in [
            format!("{}A{}", "(".repeat(n), ")".repeat(n)),
            format!("{}A{}", "abs(".repeat(n), ")".repeat(n)),
            format!("{}A", "-".repeat(n)),
            vec!["A"; n].join(" + "),
            vec!["A"; n].join(" * "),
            format!("{}A{}", "union_min(B, ".repeat(n), ")".repeat(n)),
        ] {
            let e = limit_error(src.clone());
            assert!(e.limit && e.message.contains("nests more than 256"), "{e:?}");
            assert!(
                e.span.end < src.len() / 10,
                "the parse stops at the limit: {:?}",
                e.span
            );
        }
        let wide = format!("max({})", vec!["A"; n].join(", "));
        let e = limit_error(wide);
        assert!(e.limit && e.message.contains("65536 nodes"), "{e:?}");
        // At the limits, everything works: the parser, the measures, the printer, the evaluator.
        let deep = format!("{}A{}", "abs(".repeat(MAX_DEPTH - 1), ")".repeat(MAX_DEPTH - 1));
        let sum = vec!["A"; MAX_DEPTH + 1].join(" + ");
        for src in [deep, sum] {
            on_small_stack(move || {
                let e = p(&src).unwrap();
                assert!(e.depth() >= MAX_DEPTH - 1, "{}", e.depth());
                assert!(e.check_limits().is_ok());
                // The engine subtracts the model's level: still within the limits.
                assert!(Expr::binary(Binary::Sub, e.clone(), Expr::Num(0.3))
                    .check_limits()
                    .is_ok());
                assert_eq!(p(&e.to_source(&names())).unwrap(), e);
                let s = vec![crate::model::PeriodicSurface::default()];
                assert!(e.eval(&s, [0.1, 0.2, 0.3]).is_finite());
                let _ = e.eval_grad(&s, [0.1, 0.2, 0.3]);
                let _ = e.magnitude(&s, 1.0);
            });
        }
        let e = p(&format!("{}A", "-".repeat(MAX_DEPTH + 1))).unwrap_err();
        assert!(e[0].limit);
        let e = p(&vec!["A"; MAX_DEPTH + 2].join(" + ")).unwrap_err();
        assert!(e[0].limit);
        let e = p(&format!("{}A{}", "abs(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH))).unwrap_err();
        assert!(e[0].limit);
    }

    #[test]
    fn exponents_beyond_two_to_the_24_are_refused() {
        assert!(p("A^16777216").is_ok());
        let e = &p("A^16777217").unwrap_err()[0];
        assert!(e.message.contains("larger than 16777216"), "{e:?}");
        assert_eq!(e.span, 2..10);
        assert!(p("A^-16777217").is_err());
        // Too long for an integer token: still the exponent's size, not its kind.
        let e = &p("A^99999999999999999999999").unwrap_err()[0];
        assert!(
            e.message
                .contains("the exponent 99999999999999999999999 is larger than 16777216"),
            "{e:?}"
        );
        let e = &p("A^2.5").unwrap_err()[0];
        assert!(e.message.contains("must be an integer"), "{e:?}");
    }
}

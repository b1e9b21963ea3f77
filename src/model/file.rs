//! Model files (TOML): `[surfaces]`, `[model]` and, for atoms, `[atoms]`.
//!
//! ```toml
//! [surfaces]
//! A  = { preset = "P" }
//! B  = { preset = "P", shift = [0.3, 0.3, 0.0] }
//! G  = { preset = "G" }
//! X1 = { A = [1,1,1,1], H = [[1,-1,-1],[1,-1,1],[1,1,-1],[1,1,1]], P = [0,0,0,0], L = [1,1,1,1] }
//! D  = "modulate(B, G, 5)"      # a derived field, usable by name
//! [model]
//! phi   = "modulate(union_min(A, B), G, 5)"
//! level = 0.0                  # optional, default 0
//! cell  = [10.0, 10.0, 10.0]   # optional physical cell lengths, default 1
//! ```
//!
//! A surface is a preset (with optional `shift`, `scale`, `level`, `amplitude`) or an
//! explicit periodic vector `A`, `H`, `P`, `L` (P defaults to zeros, L to ones), or a string:
//! an expression over the other entries. Every mistake is reported with its line and column.
//!
//! Atoms come from one `[atoms]` table (`method` = `foci`, `intersect` or `modulation`), or
//! from several `[[atoms]]` tables, each the same as an `[atoms]` table, whose sites are merged
//! into one crystal: e.g. two classes of loci on one surface, each its own element (and so its
//! own size when rendered).

pub use super::elements::is_element;

use super::diagnostic::{Diagnostic, ModelError};
use super::expr::Expr;
use super::limits::{MAX_DIAGNOSTICS, MAX_FILE_BYTES, MAX_FILE_NODES, MAX_NAMES_LISTED};
use super::parse::{self, is_identifier, Scope, RESERVED};
use super::presets;
use super::surface::{PeriodicSurface, Term};
use super::{AtomsSpec, FociField, Model};
use std::collections::HashMap;
use std::ops::Range;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

impl Model {
    /// Reads and validates a model file. At most [`MAX_FILE_BYTES`] are read: a larger file,
    /// or an endless stream such as `/dev/zero`, is refused without being read whole.
    ///
    /// # Errors
    /// [`LoadError::Io`] when the file cannot be read, [`LoadError::TooLarge`] above the limit,
    /// [`LoadError::Model`] with every mistake found, each with its line and column (text
    /// that is not UTF-8 is one of them, at its first invalid byte).
    pub fn load(path: &std::path::Path) -> Result<Self, LoadError> {
        use std::io::Read as _;
        let origin = path.display().to_string();
        let io = |io| LoadError::Io {
            path: origin.clone(),
            io,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let too_large = || LoadError::TooLarge {
            path: origin.clone(),
            limit: MAX_FILE_BYTES,
        };
        if file.metadata().is_ok_and(|m| m.is_file() && m.len() > MAX_FILE_BYTES) {
            return Err(too_large());
        }
        let mut bytes = Vec::new();
        file.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
        if bytes.len() as u64 > MAX_FILE_BYTES {
            return Err(too_large());
        }
        let text = match String::from_utf8(bytes) {
            Ok(t) => t,
            Err(e) => return Err(LoadError::Model(not_utf8(e.as_bytes(), e.utf8_error(), &origin))),
        };
        Model::from_toml(&text, &origin).map_err(LoadError::Model)
    }

    /// Parses and validates model-file text; `origin` names it in messages.
    ///
    /// # Errors
    /// [`ModelError`] with every mistake found.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ModelError> {
        let fail = |diagnostics, omitted| ModelError {
            origin: origin.to_string(),
            text: text.to_string(),
            diagnostics,
            omitted,
        };
        let root = match DeTable::parse(text) {
            Ok(t) => t,
            Err(e) => {
                let span = e.span().unwrap_or(0..0);
                let message = e.message().trim_end().to_string();
                let mut d = Diagnostic::new(span, format!("TOML syntax: {message}"));
                if message.contains("recurs") {
                    // The toml crate's own limit on nested arrays and inline tables.
                    d = d.with_help("model files nest arrays and tables a few levels deep (`H = [[1, 0, 0]]`); remove the extra brackets or braces");
                }
                return Err(fail(vec![d], 0));
            }
        };
        let mut l = Loader {
            text,
            diags: Vec::new(),
            derived: HashMap::new(),
            names: Vec::new(),
            surfaces: Vec::new(),
            index: HashMap::new(),
            rejected: Vec::new(),
            resolving: Vec::new(),
            limit_reported: false,
            omitted: 0,
            known: None,
            file_nodes: 0,
        };
        let model = l.model(root.get_ref(), root.span());
        if l.diags.is_empty() {
            Ok(model)
        } else {
            l.keep_first(MAX_DIAGNOSTICS);
            Err(fail(l.diags, l.omitted))
        }
    }
}

/// A model file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file could not be opened or read. The message quotes the OS's words without
    /// their "(os error N)", as [`crate::output::OutputError`] does.
    #[error("cannot read model file `{path}`: {}", crate::output::os_message(.io))]
    Io {
        /// The file's name as the user gave it.
        path: String,
        /// The underlying failure.
        io: std::io::Error,
    },
    /// The file is larger than [`MAX_FILE_BYTES`] (or endless): refused before it is read whole.
    #[error(
        "model file `{path}` is larger than {} MiB, the most cand-gpu reads: model files are text of a few KiB; check that this is the model",
        limit >> 20
    )]
    TooLarge {
        /// The file's name as the user gave it.
        path: String,
        /// The most bytes read, [`MAX_FILE_BYTES`].
        limit: u64,
    },
    /// The text has mistakes: each with its place.
    #[error("{0}")]
    Model(ModelError),
}

/// The error for bytes that are not UTF-8: a diagnostic at the first invalid byte, quoting
/// the text with invalid bytes replaced.
fn not_utf8(bytes: &[u8], e: std::str::Utf8Error, origin: &str) -> ModelError {
    let at = e.valid_up_to();
    let bad = bytes.get(at).copied().unwrap_or(0);
    ModelError {
        origin: origin.to_string(),
        text: String::from_utf8_lossy(bytes).into_owned(),
        diagnostics: vec![Diagnostic::new(
            at..at + 1,
            format!("the file is not UTF-8 text: byte {at} is 0x{bad:02X}"),
        )
        .with_help("model files are UTF-8 (TOML): save the file as UTF-8, or remove the byte")],
        omitted: 0,
    }
}

type Val<'i> = Spanned<DeValue<'i>>;

struct Loader<'t> {
    text: &'t str,
    diags: Vec<Diagnostic>,
    /// Derived entries: their text, the span of the string value, and their state.
    derived: HashMap<String, Derived>,
    names: Vec<String>,
    surfaces: Vec<PeriodicSurface>,
    index: HashMap<String, usize>,
    /// Surfaces that were defined but rejected: already reported, so not unknown.
    rejected: Vec<String>,
    /// The derived entries being resolved, outermost first: the path of a cycle.
    resolving: Vec<String>,
    /// Whether a limit (depth, size) was reported: one such error says it.
    limit_reported: bool,
    /// Mistakes found past the first [`MAX_DIAGNOSTICS`] by place, counted but not kept.
    omitted: usize,
    /// The names of all surfaces, sorted, for "unknown surface" errors (made at the first).
    known: Option<Vec<String>>,
    /// The nodes of all the trees built so far, for [`MAX_FILE_NODES`].
    file_nodes: usize,
}

#[derive(Clone)]
enum Derived {
    Pending { source: String, span: Range<usize> },
    Resolving,
    Done(Expr),
}

fn kind(v: &DeValue) -> &'static str {
    match v {
        DeValue::String(_) => "a string",
        DeValue::Integer(_) => "an integer",
        DeValue::Float(_) => "a number",
        DeValue::Boolean(_) => "a boolean",
        DeValue::Datetime(_) => "a date",
        DeValue::Array(_) => "an array",
        DeValue::Table(_) => "a table",
    }
}

impl<'t> Loader<'t> {
    fn err(&mut self, span: Range<usize>, msg: impl Into<String>, help: impl Into<String>) {
        let help = help.into();
        let d = Diagnostic::new(span, msg);
        self.push(if help.is_empty() { d } else { d.with_help(help) });
    }

    /// Keeps `d`, and memory bounded: past twice [`MAX_DIAGNOSTICS`], only the first ones by
    /// place are kept and the rest counted.
    fn push(&mut self, d: Diagnostic) {
        self.diags.push(d);
        if self.diags.len() >= 2 * MAX_DIAGNOSTICS {
            self.keep_first(MAX_DIAGNOSTICS);
        }
    }

    /// Sorts the diagnostics by place and keeps the first `n`, counting the others.
    fn keep_first(&mut self, n: usize) {
        self.diags.sort_by_key(|d| d.span.start);
        if self.diags.len() > n {
            self.omitted += self.diags.len() - n;
            self.diags.truncate(n);
        }
    }

    fn table<'a, 'i>(&mut self, v: &'a Val<'i>, what: &str) -> Option<&'a DeTable<'i>> {
        match v.get_ref() {
            DeValue::Table(t) => Some(t),
            other => {
                self.err(v.span(), format!("{what} must be a table, found {}", kind(other)), "");
                None
            }
        }
    }

    fn check_keys(&mut self, t: &DeTable, section: &str, allowed: &[&str]) {
        for (k, _) in t.iter() {
            if !allowed.contains(&k.get_ref().as_ref()) {
                let msg = format!("unknown key `{}` in {section}", k.get_ref());
                self.err(k.span(), msg, format!("expected one of: {}", allowed.join(", ")));
            }
        }
    }

    fn number(&mut self, v: &Val, what: &str) -> Option<f64> {
        let parsed = match v.get_ref() {
            DeValue::Integer(i) => i64::from_str_radix(&i.as_str().replace('_', ""), i.radix())
                .ok()
                .map(|x| x as f64),
            DeValue::Float(f) => f.as_str().replace('_', "").parse::<f64>().ok(),
            other => {
                self.err(v.span(), format!("{what} must be a number, found {}", kind(other)), "");
                return None;
            }
        };
        match parsed {
            Some(x) if x.is_finite() => Some(x),
            _ => {
                self.err(
                    v.span(),
                    format!("{what} must be a finite number"),
                    "nan and inf are not allowed here",
                );
                None
            }
        }
    }

    fn array<'a, 'i>(&mut self, v: &'a Val<'i>, what: &str) -> Option<&'a [Val<'i>]> {
        match v.get_ref() {
            DeValue::Array(a) => Some(a.as_ref()),
            other => {
                self.err(v.span(), format!("{what} must be an array, found {}", kind(other)), "");
                None
            }
        }
    }

    fn numbers(&mut self, v: &Val, what: &str) -> Option<Vec<f64>> {
        let items = self.array(v, what)?;
        let out: Vec<Option<f64>> = items
            .iter()
            .map(|x| self.number(x, &format!("each entry of {what}")))
            .collect();
        out.into_iter().collect()
    }

    fn vec3(&mut self, v: &Val, what: &str) -> Option<[f64; 3]> {
        if let DeValue::Array(a) = v.get_ref() {
            if a.len() != 3 {
                self.err(
                    v.span(),
                    format!("{what} must have 3 entries (x, y, z), found {}", a.len()),
                    "",
                );
                return None;
            }
        }
        let n = self.numbers(v, what)?;
        Some([n[0], n[1], n[2]])
    }

    /// A number for all three axes, or three numbers.
    fn per_axis(&mut self, v: &Val, what: &str) -> Option<[f64; 3]> {
        match v.get_ref() {
            DeValue::Array(_) => self.vec3(v, what),
            _ => self.number(v, what).map(|x| [x; 3]),
        }
    }

    fn string<'a>(&mut self, v: &'a Val, what: &str) -> Option<&'a str> {
        match v.get_ref() {
            DeValue::String(s) => Some(s.as_ref()),
            other => {
                self.err(v.span(), format!("{what} must be a string, found {}", kind(other)), "");
                None
            }
        }
    }

    fn model(&mut self, root: &DeTable, root_span: Range<usize>) -> Model {
        self.check_keys(root, "the model file", &["surfaces", "model", "atoms"]);
        if let Some(s) = root.get("surfaces") {
            if let Some(t) = self.table(s, "[surfaces]") {
                self.surfaces_section(t);
            }
        }
        let mut model = Model::new(Vec::new(), Vec::new(), Expr::Num(0.0));
        let Some(m) = root.get("model") else {
            self.err(
                root_span.start..root_span.start,
                "the model file has no [model] section",
                "add `[model]` with `phi = \"…\"`, an expression over the surfaces",
            );
            return model;
        };
        if let Some(t) = self.table(m, "[model]") {
            self.check_keys(t, "[model]", &["phi", "level", "cell"]);
            match t.get("phi") {
                Some(v) => {
                    if let Some(src) = self.string(v, "[model] phi") {
                        let src = src.to_string();
                        model.phi = self.expression(&src, v.span(), 0);
                    }
                }
                None => self.err(
                    m.span(),
                    "[model] has no `phi`",
                    "add `phi = \"…\"`, e.g. `phi = \"G\"`",
                ),
            }
            if let Some(v) = t.get("level") {
                model.level = self.number(v, "[model] level").unwrap_or(0.0);
            }
            if let Some(v) = t.get("cell") {
                if let Some(c) = self.per_axis(v, "[model] cell") {
                    if c.iter().any(|&x| x <= 0.0) {
                        self.err(v.span(), "[model] cell lengths must be positive", "");
                    }
                    model.cell = c;
                }
            }
        }
        // Derived entries the expression does not use are checked all the same.
        let mut pending: Vec<String> = self
            .derived
            .iter()
            .filter(|(_, d)| matches!(d, Derived::Pending { .. }))
            .map(|(n, _)| n.clone())
            .collect();
        pending.sort_unstable();
        for name in pending {
            let _ = self.resolve(&name, 0);
        }
        if let Some(a) = root.get("atoms") {
            model.atoms = match a.get_ref() {
                // `[[atoms]]`: several sets of sites, merged into one crystal.
                DeValue::Array(sets) => self.atom_sets(sets, a.span()),
                _ => self.table(a, "[atoms]").and_then(|t| self.atoms(t, a.span())),
            };
        }
        model.names = std::mem::take(&mut self.names);
        model.surfaces = std::mem::take(&mut self.surfaces);
        model
    }

    fn surfaces_section(&mut self, t: &DeTable) {
        for (key, v) in t.iter() {
            let name = key.get_ref().to_string();
            if !is_identifier(&name) || RESERVED.contains(&name.as_str()) {
                let why = if is_identifier(&name) {
                    "is a reserved word"
                } else {
                    "is not a name expressions can use"
                };
                self.err(
                    key.span(),
                    format!("surface name `{name}` {why}"),
                    "use letters, digits and `_`, starting with a letter, and none of: x, y, z, pi or a function name",
                );
                continue;
            }
            match v.get_ref() {
                DeValue::String(s) => {
                    self.derived.insert(
                        name,
                        Derived::Pending {
                            source: s.to_string(),
                            span: v.span(),
                        },
                    );
                }
                DeValue::Table(spec) => match self.surface(&name, spec, v.span()) {
                    Some(s) => {
                        self.index.insert(name.clone(), self.surfaces.len());
                        self.names.push(name);
                        self.surfaces.push(s);
                    }
                    None => self.rejected.push(name),
                },
                other => self.err(
                    v.span(),
                    format!(
                        "surface `{name}` must be a table or an expression string, found {}",
                        kind(other)
                    ),
                    "write e.g. `G = { preset = \"G\" }` or `D = \"modulate(B, C, 5)\"`",
                ),
            }
        }
    }

    fn surface(&mut self, name: &str, spec: &DeTable, span: Range<usize>) -> Option<PeriodicSurface> {
        let section = format!("surface `{name}`");
        self.check_keys(
            spec,
            &section,
            &["preset", "A", "H", "P", "L", "shift", "scale", "level", "amplitude"],
        );
        let explicit = ["A", "H", "P", "L"].iter().any(|k| spec.get(*k).is_some());
        let mut surface = match (spec.get("preset"), explicit) {
            (Some(p), true) => {
                self.err(
                    p.span(),
                    format!("{section} has both a preset and a periodic vector"),
                    "give either `preset` or `A`, `H`, `P`, `L`",
                );
                return None;
            }
            (Some(p), false) => {
                let pname = self.string(p, "preset")?;
                match presets::find(pname) {
                    Some((preset, n)) => preset.surface(n),
                    None => {
                        let msg = format!("unknown preset `{pname}`");
                        self.err(
                            p.span(),
                            msg,
                            format!(
                                "the presets are: {} (see `cand-gpu presets`)",
                                presets::names().join(", ")
                            ),
                        );
                        return None;
                    }
                }
            }
            (None, true) => self.vector(&section, spec, span.clone())?,
            (None, false) => {
                self.err(
                    span,
                    format!("{section} has neither `preset` nor `A`, `H`"),
                    "write e.g. `{ preset = \"P\" }` or `{ A = [1], H = [[1,0,0]] }`",
                );
                return None;
            }
        };
        if let Some(v) = spec.get("amplitude") {
            surface = surface.times(self.number(v, "amplitude")?);
        }
        if let Some(v) = spec.get("scale") {
            let s = self.per_axis(v, "scale")?;
            if s.iter().any(|&x| x <= 0.0) {
                self.err(v.span(), "scale must be positive along every axis", "");
                return None;
            }
            surface = surface.scaled(s);
        }
        if let Some(v) = spec.get("shift") {
            surface = surface.shifted(self.vec3(v, "shift")?);
        }
        if let Some(v) = spec.get("level") {
            surface.level = self.number(v, "level")?;
        }
        Some(surface)
    }

    fn vector(&mut self, section: &str, spec: &DeTable, span: Range<usize>) -> Option<PeriodicSurface> {
        let (Some(av), Some(hv)) = (spec.get("A"), spec.get("H")) else {
            self.err(
                span,
                format!("{section} needs both `A` (magnitudes) and `H` (reciprocal lattice vectors)"),
                "P defaults to zeros and L to ones",
            );
            return None;
        };
        let a = self.numbers(av, "A");
        let h: Option<Vec<[f64; 3]>> = self.array(hv, "H").map(|rows| rows.to_vec()).and_then(|rows| {
            let parsed: Vec<Option<[f64; 3]>> = rows.iter().map(|r| self.vec3(r, "each row of H")).collect();
            parsed.into_iter().collect()
        });
        let p = match spec.get("P") {
            Some(v) => self.numbers(v, "P"),
            None => a.as_ref().map(|a| vec![0.0; a.len()]),
        };
        let l = match spec.get("L") {
            Some(v) => self.numbers(v, "L"),
            None => a.as_ref().map(|a| vec![1.0; a.len()]),
        };
        let (a, h, p, l) = (a?, h?, p?, l?);
        if a.is_empty() {
            self.err(
                av.span(),
                format!("{section} has no terms"),
                "give at least one magnitude in A",
            );
            return None;
        }
        let mut ok = true;
        for (key, len) in [("H", h.len()), ("P", p.len()), ("L", l.len())] {
            if len != a.len() {
                let at = spec.get(key).map_or(span.clone(), |v| v.span());
                self.err(
                    at,
                    format!("{section}: {key} has {len} entries but A has {}", a.len()),
                    "A, H, P and L list one entry per term",
                );
                ok = false;
            }
        }
        if let Some(lv) = spec.get("L") {
            if l.iter().any(|&x| x <= 0.0) {
                self.err(
                    lv.span(),
                    format!("{section}: every period length λ in L must be positive"),
                    "",
                );
                ok = false;
            }
        }
        ok.then(|| PeriodicSurface::new((0..a.len()).map(|k| Term::new(a[k], h[k], p[k], l[k])).collect()))
    }

    /// Parses an expression held in the TOML string at `span`, at nesting level `depth`, with
    /// its errors placed in the file.
    fn expression(&mut self, src: &str, span: Range<usize>, depth: usize) -> Expr {
        if self.file_nodes > MAX_FILE_NODES {
            // Reported where it was crossed; nothing more is built.
            return Expr::Num(0.0);
        }
        let raw_offsets = value_offsets(&self.text[span.clone()], src);
        let result = parse::parse_in(src, self, depth);
        match result {
            Ok(e) => {
                self.file_nodes += e.size();
                if self.file_nodes > MAX_FILE_NODES {
                    self.err(
                        span,
                        format!(
                            "the model file's expressions hold more than {MAX_FILE_NODES} nodes in all here \
                             (cand_gpu::model::limits::MAX_FILE_NODES); the rest of the file is not checked"
                        ),
                        "each derived surface is a tree, copied into every expression that names it: \
                         use fewer or smaller derived surfaces, or name a large one in fewer places",
                    );
                }
                e
            }
            Err(errors) => {
                for e in errors {
                    let mut message = e.message;
                    if e.limit {
                        if std::mem::replace(&mut self.limit_reported, true) {
                            continue;
                        }
                        if !self.resolving.is_empty() {
                            message = format!("{message} (through derived surfaces {})", path(&self.resolving));
                        }
                    }
                    // Where the value's bytes are in the file; the whole string where unknown.
                    let at = match &raw_offsets {
                        Some(raw) => {
                            let place = |i: usize| span.start + raw[i.min(raw.len() - 1)];
                            place(e.span.start)..place(e.span.end)
                        }
                        None => span.clone(),
                    };
                    let d = Diagnostic::new(at, message);
                    self.push(match e.help {
                        Some(h) => d.with_help(h),
                        None => d,
                    });
                }
                Expr::Num(0.0)
            }
        }
    }

    fn resolve(&mut self, name: &str, depth: usize) -> Result<Expr, (String, Option<String>)> {
        if let Some(&i) = self.index.get(name) {
            return Ok(Expr::Surface(i));
        }
        if self.rejected.iter().any(|r| r == name) {
            return Ok(Expr::Num(0.0));
        }
        match self.derived.get(name).cloned() {
            Some(Derived::Done(e)) => Ok(e),
            Some(Derived::Resolving) => {
                let from = self.resolving.iter().position(|n| n == name).unwrap_or(0);
                let mut cycle = self.resolving[from..].to_vec();
                cycle.push(name.to_string());
                Err((
                    if cycle.len() > 2 {
                        format!("`{name}` refers to itself: {}", path(&cycle))
                    } else {
                        format!("`{name}` refers to itself")
                    },
                    Some("a derived surface cannot use itself, directly or through others: define one of them from periodic surfaces".into()),
                ))
            }
            Some(Derived::Pending { source, span }) => {
                self.derived.insert(name.to_string(), Derived::Resolving);
                self.resolving.push(name.to_string());
                // The expression's own level counts the link: one level per derived surface.
                let e = self.expression(&source, span, depth);
                self.resolving.pop();
                self.derived.insert(name.to_string(), Derived::Done(e.clone()));
                Ok(e)
            }
            None => Err((format!("unknown surface `{name}` ({})", self.known_list()), None)),
        }
    }

    /// The surfaces there are, for an "unknown surface" error: the first
    /// [`MAX_NAMES_LISTED`] by name, and how many more.
    fn known_list(&mut self) -> String {
        let (index, derived, rejected) = (&self.index, &self.derived, &self.rejected);
        let known = self.known.get_or_insert_with(|| {
            let mut known: Vec<String> = index.keys().chain(derived.keys()).chain(rejected).cloned().collect();
            known.sort_unstable();
            known
        });
        if known.is_empty() {
            return "none are defined".to_string();
        }
        let shown = known.len().min(MAX_NAMES_LISTED);
        let mut list = format!("the surfaces are: {}", known[..shown].join(", "));
        if known.len() > shown {
            list.push_str(&format!(" and {} more", known.len() - shown));
        }
        list
    }

    /// `[[atoms]]` tables, each parsed as an `[atoms]` section; none may be missing.
    fn atom_sets(&mut self, sets: &[Val], span: Range<usize>) -> Option<AtomsSpec> {
        if sets.is_empty() {
            self.err(
                span,
                "`atoms` is an empty array",
                "give one `[atoms]` table, or several `[[atoms]]` tables with a `method` each",
            );
            return None;
        }
        let mut out = Vec::with_capacity(sets.len());
        for (n, v) in sets.iter().enumerate() {
            let what = format!("[[atoms]] entry {}", n + 1);
            let spec = self.table(v, &what).and_then(|t| self.atoms(t, v.span()));
            out.push(spec);
        }
        // Every entry's own mistakes are reported above; any of them voids the whole.
        out.into_iter().collect::<Option<Vec<_>>>().map(AtomsSpec::Sets)
    }

    fn atoms(&mut self, t: &DeTable, span: Range<usize>) -> Option<AtomsSpec> {
        self.check_keys(
            t,
            "[atoms]",
            &[
                "method", "field", "species", "surfaces", "levels", "surface", "tiling", "at",
            ],
        );
        let Some(mv) = t.get("method") else {
            self.err(
                span,
                "[atoms] has no `method`",
                "add `method = \"foci\"` (§5) or `method = \"intersect\"` (§4.1)",
            );
            return None;
        };
        match self.string(mv, "[atoms] method")? {
            "foci" => {
                let field = match t.get("field") {
                    None => FociField::Laplacian,
                    Some(v) => match self.string(v, "[atoms] field")? {
                        "laplacian" => FociField::Laplacian,
                        "phi" => FociField::Phi,
                        other => {
                            let msg = format!("unknown foci field `{other}`");
                            self.err(
                                v.span(),
                                msg,
                                "expected \"laplacian\" (ρ = ∇²φ, the default) or \"phi\"",
                            );
                            return None;
                        }
                    },
                };
                let Some(sv) = t.get("species") else {
                    self.err(
                        span,
                        "[atoms] has no `species`",
                        "add e.g. `species = { max = \"Cs\", min = \"Cl\" }`",
                    );
                    return None;
                };
                let st = self.table(sv, "[atoms] species for foci")?;
                self.check_keys(st, "[atoms] species", &["max", "min"]);
                let mut get = |k: &str| {
                    st.get(k)
                        .and_then(|v| self.string(v, &format!("species.{k}")).map(str::to_string))
                };
                let (max, min) = (get("max"), get("min"));
                if max.is_none() && min.is_none() {
                    self.err(
                        sv.span(),
                        "[atoms] species names no element",
                        "give `max`, `min` or both",
                    );
                    return None;
                }
                for v in [&max, &min].into_iter().flatten() {
                    if !is_element(v) {
                        self.err(
                            sv.span(),
                            format!("`{v}` is not an element symbol"),
                            "use a symbol such as \"Si\" or \"O\"",
                        );
                    }
                }
                Some(AtomsSpec::Foci { field, max, min })
            }
            method @ ("intersect" | "modulation") => {
                let names = match t.get("surfaces") {
                    Some(v) => self.array(v, "[atoms] surfaces")?.to_vec(),
                    None => {
                        self.err(
                            span,
                            "[atoms] has no `surfaces`",
                            "add `surfaces = [\"A\", \"X1\", \"X2\"]`, three names from [surfaces]",
                        );
                        return None;
                    }
                };
                let sv = t.get("surfaces").map(|v| v.span()).unwrap_or(span.clone());
                if names.len() != 3 {
                    self.err(
                        sv,
                        format!("[atoms] surfaces must name 3 surfaces, found {}", names.len()),
                        "Eq. 6 meets three surfaces at their levels",
                    );
                    return None;
                }
                let mut idx = [0usize; 3];
                for (n, v) in names.iter().enumerate() {
                    let name = self.string(v, "each of [atoms] surfaces")?;
                    match self.index.get(name) {
                        Some(&i) => idx[n] = i,
                        None => {
                            let msg = format!("`{name}` is not a periodic surface of [surfaces]");
                            self.err(
                                v.span(),
                                msg,
                                "intersection needs surfaces given by a preset or a periodic vector",
                            );
                            return None;
                        }
                    }
                }
                let levels = match t.get("levels") {
                    None => [0.0; 3],
                    Some(v) => self.vec3(v, "[atoms] levels")?,
                };
                let species = match t.get("species") {
                    Some(v) => self.string(v, "[atoms] species")?.to_string(),
                    None => {
                        self.err(span, "[atoms] has no `species`", "add e.g. `species = \"Si\"`");
                        return None;
                    }
                };
                if !is_element(&species) {
                    self.err(
                        t.get("species").map_or(span, |v| v.span()),
                        format!("`{species}` is not an element symbol"),
                        "use a symbol such as \"Si\"",
                    );
                }
                Some(if method == "intersect" {
                    AtomsSpec::Intersect {
                        surfaces: idx,
                        levels,
                        species,
                    }
                } else {
                    AtomsSpec::Modulation {
                        surfaces: idx,
                        levels,
                        species,
                    }
                })
            }
            "tiling" => self.tiling_atoms(t, span),
            other => {
                let msg = format!("unknown [atoms] method `{other}`");
                self.err(
                    mv.span(),
                    msg,
                    "expected \"foci\" (§5), \"intersect\" (§4.1), \"modulation\" (§4.2) or \"tiling\" (§4)",
                );
                None
            }
        }
    }

    /// `method = "tiling"`: `surface` (P, D or G), `tiling` (a name of [`crate::model::tiling::TILINGS`]),
    /// `at` (vertices, tiles or edges; vertices when left out) and `species`.
    fn tiling_atoms(&mut self, t: &DeTable, span: Range<usize>) -> Option<AtomsSpec> {
        use crate::model::tiling::Tpms;
        use crate::model::tiling::{Sites, Wythoff};
        let mut get = |key: &str, help: &str| match t.get(key) {
            Some(v) => self
                .string(v, &format!("[atoms] {key}"))
                .map(|s| (s.to_string(), v.span())),
            None => {
                self.err(span.clone(), format!("[atoms] has no `{key}`"), help);
                None
            }
        };
        let (surface, sspan) = get("surface", "add `surface = \"P\"` (or D, G)")?;
        let (tiling, tspan) = get("tiling", "add e.g. `tiling = \"{6,4}\"`")?;
        let (species, pspan) = get("species", "add e.g. `species = \"Si\"`")?;
        let surface = match surface.as_str() {
            "P" => Tpms::P,
            "D" => Tpms::D,
            "G" => Tpms::G,
            _ => {
                self.err(
                    sspan,
                    format!("unknown surface `{surface}`"),
                    "the known are P, D and G",
                );
                return None;
            }
        };
        let Some(tiling) = Wythoff::by_name(&tiling) else {
            let help = format!("the known are {}", Wythoff::names());
            self.err(tspan, format!("unknown tiling `{tiling}`"), help);
            return None;
        };
        let at = match t.get("at") {
            None => Sites::Vertices,
            Some(v) => match Sites::by_name(self.string(v, "[atoms] at")?) {
                Some(at) => at,
                None => {
                    self.err(
                        v.span(),
                        "unknown `at`",
                        "expected \"vertices\", \"tiles\" or \"edges\"",
                    );
                    return None;
                }
            },
        };
        if !is_element(&species) {
            self.err(
                pspan,
                format!("`{species}` is not an element symbol"),
                "use a symbol such as \"Si\"",
            );
        }
        Some(AtomsSpec::Tiling {
            surface,
            tiling,
            at,
            species,
        })
    }
}

impl Scope for Loader<'_> {
    fn resolve(&mut self, name: &str, depth: usize) -> Result<Expr, (String, Option<String>)> {
        Loader::resolve(self, name, depth)
    }

    fn check_conv(&mut self, a: &Expr, b: &Expr) -> Result<(), (String, String)> {
        for operand in [a, b] {
            if let Some(problem) = conv_operand_problem(operand, &self.surfaces, &self.names) {
                return Err(problem);
            }
        }
        Ok(())
    }
}

/// Names joined by arrows; a long path keeps its ends.
fn path(names: &[String]) -> String {
    if names.len() <= 8 {
        return names.join(" → ");
    }
    let n = names.len();
    format!(
        "{} → … ({} more) … → {}",
        names[..3].join(" → "),
        n - 6,
        names[n - 3..].join(" → ")
    )
}

/// Why an operand of `conv` cannot be convolved over one cell, if it cannot: the message and
/// its help. The convolution integrates over one periodic cell, so an operand must repeat
/// over it: no coordinates, and only surfaces whose every term has a whole h/λ (a cosine sum
/// whose terms cancel is judged as the sum). Convolutions inside an operand are periodic.
/// The same rules as `cand_gpu::spectral::lower`, applied at load time with a place.
fn conv_operand_problem(e: &Expr, surfaces: &[PeriodicSurface], names: &[String]) -> Option<(String, String)> {
    let help = "conv(a, b) integrates over one cell: convolve surfaces whose terms repeat over it \
                (each h/λ a whole vector), and operations on them, without x, y, z";
    // Built only for a problem: most operands have none.
    let shown = || {
        let text = e.to_source(names);
        match text.char_indices().nth(60) {
            Some((cut, _)) => format!("{}…", &text[..cut]),
            None => text,
        }
    };
    let with_fix = |s: &PeriodicSurface| format!("{help}; {}", PeriodicSurface::repeat_fix(s.periodic_factor()));
    if let Some(sum) = e.as_cosine_sum(surfaces) {
        return (!sum.is_cell_periodic()).then(|| {
            (
                format!("the operand `{}` of conv(…) does not repeat over one cell", shown()),
                with_fix(&sum),
            )
        });
    }
    let mut stack = vec![e];
    while let Some(x) = stack.pop() {
        match x {
            Expr::Conv(..) => continue,
            Expr::Coord(_) => {
                return Some((
                    format!(
                        "the operand `{}` of conv(…) uses the coordinates, so it does not repeat over the cell",
                        shown()
                    ),
                    help.to_string(),
                ))
            }
            Expr::Surface(i) if surfaces.get(*i).is_some_and(|s| !s.is_cell_periodic()) => {
                let name = names.get(*i).map_or("?", String::as_str);
                return Some((
                    format!(
                        "the operand `{}` of conv(…) uses `{name}`, which does not repeat over one cell",
                        shown()
                    ),
                    with_fix(&surfaces[*i]),
                ));
            }
            _ => stack.extend(x.children()),
        }
    }
    None
}

/// Bytes before a TOML string's contents: its quotes, and the newline a multi-line string
/// trims after them.
fn string_prefix_len(literal: &str) -> usize {
    for q in ["\"\"\"", "'''"] {
        if let Some(rest) = literal.strip_prefix(q) {
            return q.len()
                + if rest.starts_with("\r\n") {
                    2
                } else if rest.starts_with('\n') {
                    1
                } else {
                    0
                };
        }
    }
    1
}

/// Where each byte of a TOML string's value is in its literal (the string as written, with
/// its quotes): `value.len() + 1` offsets, the last one the end. Escapes (`\t`, `\u00e9`, a
/// backslash at the end of a line and the whitespace after it, …) make the two differ; `None`
/// where the literal cannot be matched to the value byte by byte.
fn value_offsets(literal: &str, value: &str) -> Option<Vec<usize>> {
    let start = string_prefix_len(literal);
    let body = literal.get(start..)?;
    let quote = &literal[..1];
    if body.get(..value.len()) == Some(value) && body[value.len()..].starts_with(quote) {
        return Some((start..=start + value.len()).collect());
    }
    let basic = quote == "\"";
    let mut raw = Vec::with_capacity(value.len() + 1);
    let (mut i, mut j) = (start, 0);
    let bytes = literal.as_bytes();
    while j < value.len() {
        let rest = literal.get(i..)?;
        let produced = |len: usize, raw: &mut Vec<usize>| raw.extend(std::iter::repeat_n(i, len));
        if basic && rest.starts_with('\\') {
            let width = match *bytes.get(i + 1)? {
                b'b' | b't' | b'n' | b'f' | b'r' | b'e' | b'"' | b'\\' => 2,
                b'x' => 4,
                b'u' => 6,
                b'U' => 10,
                b' ' | b'\t' | b'\r' | b'\n' => {
                    // A line-ending backslash: it and all the whitespace after it vanish.
                    i += 1;
                    while matches!(bytes.get(i), Some(b' ' | b'\t' | b'\r' | b'\n')) {
                        i += 1;
                    }
                    continue;
                }
                _ => return None,
            };
            let len = value[j..].chars().next()?.len_utf8();
            produced(len, &mut raw);
            i += width;
            j += len;
        } else if rest.starts_with("\r\n") && value[j..].starts_with('\n') {
            produced(1, &mut raw);
            i += 2;
            j += 1;
        } else {
            let c = rest.chars().next()?;
            if !value[j..].starts_with(c) {
                return None;
            }
            raw.extend(i..i + c.len_utf8());
            i += c.len_utf8();
            j += c.len_utf8();
        }
    }
    raw.push(i);
    Some(raw)
}

/// The chemical elements' symbols, H to Og ([`super::elements::SYMBOLS`]).
pub const ELEMENTS: &[&str] = &super::elements::SYMBOLS;

#[cfg(test)]
mod tests {
    use super::*;

    /// The help for deep TOML is chosen by the toml crate's wording ("recursion limit"): a
    /// toml release that words it otherwise fails here rather than losing the help.
    #[test]
    fn deep_toml_is_named_by_the_toml_crate_as_recursion() {
        let text = format!(
            "[model]\nphi = \"1\"\nlevel = {}1{}\n",
            "[".repeat(10_000),
            "]".repeat(10_000)
        );
        let message = DeTable::parse(&text).unwrap_err().message().to_string();
        assert!(message.contains("recurs"), "{message}");
        let e = Model::from_toml(&text, "m.toml").unwrap_err();
        assert!(e.diagnostics[0]
            .help
            .as_deref()
            .unwrap_or("")
            .contains("remove the extra brackets"));
    }

    /// The span of the first diagnostic of `text`, which must be refused.
    fn first_span(text: &str) -> Range<usize> {
        Model::from_toml(text, "m.toml").unwrap_err().diagnostics[0]
            .span
            .clone()
    }

    #[test]
    fn carets_in_strings_with_escapes_point_at_the_name() {
        let head = "[surfaces]\nA = { preset = \"P\" }\n[model]\n";
        for phi in [
            "phi = \"A +\\t\\u0041 + Q\"\n",
            "phi = \"A + \\U00000041\\u0020+ Q\"\n",
            "phi = \"\"\"\nA + \\\n    A + \\\n\n   Q\"\"\"\n",
            "phi = \"\"\"\r\nA +\r\n Q\"\"\"\n",
            "phi = '''\nA + Q'''\n",
        ] {
            let text = format!("{head}{phi}");
            let q = text.rfind('Q').unwrap();
            assert_eq!(first_span(&text), q..q + 1, "{phi:?}");
        }
        assert_eq!(value_offsets("\"AB\"", "AB"), Some(vec![1, 2, 3]));
        assert_eq!(value_offsets("\"\\tB\"", "\tB"), Some(vec![1, 3, 4]));
        assert_eq!(value_offsets("\"\\u00e9B\"", "éB"), Some(vec![1, 1, 7, 8]));
        assert_eq!(value_offsets("\"\\\\\"", "\\"), Some(vec![1, 3]));
        assert_eq!(value_offsets("\"xy\"", "zz"), None);
    }
}

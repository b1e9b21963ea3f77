//! The limits of model files: what a model may hold, checked once, when the file is loaded.
//!
//! Every stage after loading (name resolution, lowering, both evaluators, the GPU code
//! generator, the printer) walks the expression tree by recursion, one stack frame per level.
//! The parser refuses any tree deeper than [`MAX_DEPTH`], so that recursion always fits a
//! thread's stack, and any tree larger than [`MAX_NODES`], so that derived surfaces used many
//! times cannot multiply into a tree that fills memory. Both are refused with the line, the
//! column and a caret at the spot where the limit is crossed. No model of the paper comes near
//! them: its deepest expression nests 4 levels and its largest holds 11 nodes.

/// The most levels an expression may nest: parentheses, function calls, unary minus and the
/// chain of derived surfaces it goes through count, and so does each operator of a chain such
/// as `a + b + c` (one level per operator, since the tree of a sum is a chain). A sum of many
/// surfaces is one periodic surface: list its terms in one `A`, `H`, `P`, `L` entry instead.
pub const MAX_DEPTH: usize = 256;

/// The most nodes (numbers, names, operations, levels) one expression may hold, counting
/// each use of a derived surface as a copy of its tree.
pub const MAX_NODES: usize = 1 << 16;

/// The most nodes all the expressions of one model file may hold together: the trees of
/// `[model] phi` and of every derived surface, used or not, each counting its copies of the
/// derived surfaces it uses (a derived surface is stored as a tree, and copied into each
/// expression that names it). [`MAX_NODES`] bounds one expression; this bounds the file, so
/// that many derived surfaces that each copy a large one cannot fill memory. The loader
/// refuses the file at the expression whose tree crosses it, and checks nothing after it.
pub const MAX_FILE_NODES: usize = 1 << 20;

/// The most errors reported for one model file, the first ones by place in the file; a last
/// line says how many more were found. Beyond it, a file full of one mistake would only
/// repeat it.
pub const MAX_DIAGNOSTICS: usize = 20;

/// The most names of surfaces an "unknown surface" error lists; it says how many more there
/// are.
pub const MAX_NAMES_LISTED: usize = 8;

/// The levels and nodes the engine may add to a loaded tree (the model's level, an operation
/// of its own around the field): [`crate::model::Expr::check_limits`] allows them on top.
pub const ENGINE_MARGIN: usize = 16;

/// The largest magnitude of an integer exponent `a^n`. Both backends refuse the same
/// exponents, so a model runs on either or neither. The GPU kernel computes a power by
/// repeated squaring, two operations per bit of the exponent: the limit keeps one power at
/// most 50 operations of the kernel; and a power that high is 0 or infinite at almost every
/// point anyway.
pub const MAX_EXPONENT: u32 = 1 << 24;

/// The largest model file read, in bytes (16 MiB). Larger inputs (or endless ones, such as
/// `/dev/zero`) are refused before they are read whole.
pub const MAX_FILE_BYTES: u64 = 16 << 20;

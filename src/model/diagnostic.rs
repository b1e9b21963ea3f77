//! Errors in a model file, shown the way compilers show them: the place, a caret under the
//! spot, and what would be right.

use std::fmt;
use std::ops::Range;

/// One mistake in a model file, at a byte range of its text.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// The byte range of the file's text the mistake is at (the caret runs under it).
    pub span: Range<usize>,
    /// What is wrong.
    pub message: String,
    /// What would be right, shown after the caret.
    pub help: Option<String>,
}

impl Diagnostic {
    /// A diagnostic at `span` with `message` and no help.
    pub fn new(span: Range<usize>, message: impl Into<String>) -> Self {
        Diagnostic {
            span,
            message: message.into(),
            help: None,
        }
    }

    /// The same diagnostic with `help`.
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }
}

/// Everything wrong with one model file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct ModelError {
    /// The file's name as the user gave it.
    pub origin: String,
    /// The file's text, to quote from.
    pub text: String,
    /// The mistakes shown, in the order of the file: at most
    /// [`MAX_DIAGNOSTICS`](super::limits::MAX_DIAGNOSTICS) of them.
    pub diagnostics: Vec<Diagnostic>,
    /// How many more mistakes were found but not kept (past the first
    /// [`MAX_DIAGNOSTICS`](super::limits::MAX_DIAGNOSTICS)).
    pub omitted: usize,
}

/// Where each line of a text starts, to find the line and column of many offsets without
/// rescanning the text for each.
struct Lines<'t> {
    text: &'t str,
    starts: Vec<usize>,
}

impl<'t> Lines<'t> {
    fn new(text: &'t str) -> Self {
        let starts = std::iter::once(0)
            .chain(text.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        Lines { text, starts }
    }

    /// 1-based line and column (in characters) of byte `offset`, as [`line_col`] gives them.
    fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = floor_char_boundary(self.text, offset.min(self.text.len()));
        let line = self.starts.partition_point(|&s| s <= offset);
        let col = self.text[self.starts[line - 1]..offset].chars().count() + 1;
        (line, col)
    }

    /// The text of 1-based line `line`, without its line ending (as `str::lines` gives it).
    fn line(&self, line: usize) -> &'t str {
        let Some(&start) = self.starts.get(line - 1) else {
            return "";
        };
        let end = self.starts.get(line).map_or(self.text.len(), |&e| e - 1);
        let s = &self.text[start..end];
        if end < self.text.len() {
            s.strip_suffix('\r').unwrap_or(s)
        } else {
            s
        }
    }
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..floor_char_boundary(text, offset)];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

fn floor_char_boundary(text: &str, mut i: usize) -> usize {
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// The most characters of a source line a diagnostic quotes; longer lines are cut to a
/// window around the caret, marked `…` where cut.
pub const WINDOW: usize = 100;

/// The part of `line` to quote for a caret at character `col` (0-based) `width` characters
/// wide: the text, the caret's column in it and its width, both cut to the window.
fn window(line: &str, col: usize, width: usize) -> (String, usize, usize) {
    let len = line.chars().count();
    if len <= WINDOW {
        return (line.to_string(), col, width);
    }
    let start = col.saturating_sub(WINDOW / 3).min(len.saturating_sub(WINDOW));
    let end = (start + WINDOW).min(len);
    let mut shown: String = line.chars().skip(start).take(end - start).collect();
    let mut caret = col - start;
    if start > 0 {
        shown.insert(0, '…');
        caret += 1;
    }
    if end < len {
        shown.push('…');
    }
    let width = width.min((end - col.min(end)).max(1));
    (shown, caret, width)
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let lines = Lines::new(&self.text);
        for (n, d) in self.diagnostics.iter().enumerate() {
            if n > 0 {
                writeln!(f)?;
            }
            let (line, col) = lines.line_col(d.span.start);
            writeln!(f, "error: {}", d.message)?;
            writeln!(f, "  --> {}:{line}:{col}", self.origin)?;
            let source_line = lines.line(line);
            let gutter = line.to_string().len();
            // The caret runs to the end of the span or of the line, whichever comes first.
            let width = {
                let end = floor_char_boundary(&self.text, d.span.end.min(self.text.len()));
                let start = floor_char_boundary(&self.text, d.span.start.min(self.text.len()));
                self.text[start..end]
                    .split('\n')
                    .next()
                    .map_or(1, |s| s.chars().count().max(1))
            };
            let (shown, caret, width) = window(source_line, col - 1, width);
            writeln!(f, "{:gutter$} |", "")?;
            writeln!(f, "{line} | {shown}")?;
            write!(f, "{:gutter$} | {}{}", "", " ".repeat(caret), "^".repeat(width))?;
            match &d.help {
                Some(h) => writeln!(f, " {h}")?,
                None => writeln!(f)?,
            }
        }
        if self.omitted > 0 {
            writeln!(
                f,
                "\n… and {} more errors, not shown (the first {} are above)",
                self.omitted,
                self.diagnostics.len()
            )?;
        }
        let total = self.diagnostics.len() + self.omitted;
        if total > 1 {
            writeln!(f, "{total} errors in {}", self.origin)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_a_caret_under_the_spot() {
        let text = "[model]\nphi = \"union_min(A, Q)\"\n";
        let e = ModelError {
            origin: "m.toml".into(),
            text: text.into(),
            diagnostics: vec![Diagnostic::new(28..29, "unknown surface `Q`").with_help("the surfaces are: A")],
            omitted: 0,
        };
        let shown = e.to_string();
        let expected = "error: unknown surface `Q`\n  --> m.toml:2:21\n  |\n2 | phi = \"union_min(A, Q)\"\n  |                     ^ the surfaces are: A\n";
        assert_eq!(shown, expected);
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
    }

    #[test]
    fn long_lines_are_cut_to_a_window_around_the_caret() {
        let text = format!("phi = \"{}Q{}\"\n", "A + ".repeat(10_000), " + A".repeat(10_000));
        let at = text.find('Q').unwrap();
        let e = ModelError {
            origin: "m.toml".into(),
            text: text.clone(),
            diagnostics: vec![Diagnostic::new(at..at + 1, "unknown surface `Q`")],
            omitted: 0,
        };
        let shown = e.to_string();
        assert!(shown.len() < 4 * WINDOW, "{} bytes:\n{shown}", shown.len());
        assert!(shown.contains(&format!("m.toml:1:{}", at + 1)), "{shown}");
        let lines: Vec<&str> = shown.lines().collect();
        let (quote, marks) = (lines[3], lines[4]);
        let caret = marks.find('^').unwrap();
        assert_eq!(quote.chars().nth(marks[..caret].chars().count()), Some('Q'), "{shown}");
        assert!(quote.contains('…'));
    }

    #[test]
    fn the_line_index_agrees_with_line_col() {
        let text = "ab\r\ncé\n\nxyz\r\n";
        let lines = Lines::new(text);
        for offset in 0..=text.len() + 2 {
            assert_eq!(lines.line_col(offset), line_col(text, offset), "offset {offset}");
        }
        let all: Vec<&str> = text.lines().collect();
        for (n, l) in all.iter().enumerate() {
            assert_eq!(lines.line(n + 1), *l);
        }
    }

    #[test]
    fn omitted_errors_are_counted_in_a_last_line() {
        let e = ModelError {
            origin: "m.toml".into(),
            text: "phi = \"Q\"\n".into(),
            diagnostics: vec![Diagnostic::new(7..8, "unknown surface `Q`")],
            omitted: 41,
        };
        let shown = e.to_string();
        assert!(shown.contains("… and 41 more errors"), "{shown}");
        assert!(shown.ends_with("42 errors in m.toml\n"), "{shown}");
    }
}

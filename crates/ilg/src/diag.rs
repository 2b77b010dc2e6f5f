//! Diagnostics for task files: an error names the file, the line and column (from toml spans),
//! the offending name, and shows the source line, like a compiler.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// The bytes of the regular file at `path` (not a FIFO or a device, which could block forever)
/// of at most `max_bytes`; the error says what is wrong, for the caller to prefix with the file.
/// Task files, sweep files and illustrations files are read through it.
pub fn read_bounded(path: &Path, max_bytes: u64, what: &str) -> Result<Vec<u8>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    if meta.len() > max_bytes {
        return Err(format!(
            "{} bytes, more than the {max_bytes} {what} may have",
            meta.len()
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    if bytes.len() as u64 > max_bytes {
        return Err("grew past the size limit while being read".into());
    }
    Ok(bytes)
}

/// One problem found in a task file.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// The file the problem is in.
    pub file: PathBuf,
    /// 1-based line, if the problem has a place in the file.
    pub line: Option<usize>,
    /// 1-based column (in characters), if the problem has a place in the file.
    pub column: Option<usize>,
    /// What is wrong, naming the offending vertex, edge or field.
    pub message: String,
    /// The source line the problem is on, and the highlighted column range within it.
    snippet: Option<(String, Range<usize>)>,
}

impl Diagnostic {
    /// A problem at `span` (byte offsets into `source`), or without a place if `span` is `None`.
    pub fn new(file: &Path, source: &str, span: Option<Range<usize>>, message: String) -> Self {
        let mut d = Diagnostic {
            file: file.to_path_buf(),
            line: None,
            column: None,
            message,
            snippet: None,
        };
        if let Some(span) = span {
            let start = span.start.min(source.len());
            let line_start = source[..start].rfind('\n').map_or(0, |i| i + 1);
            let line_end = source[start..]
                .find('\n')
                .map_or(source.len(), |i| start + i);
            let line_no = source[..line_start].matches('\n').count() + 1;
            let col = source[line_start..start].chars().count();
            let text = source[line_start..line_end]
                .trim_end_matches('\r')
                .to_string();
            let end = span.end.clamp(start, line_end);
            let width = source[start..end].chars().count().max(1);
            d.line = Some(line_no);
            d.column = Some(col + 1);
            d.snippet = Some((text, col..col + width));
        }
        d
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let (Some(l), Some(c)) = (self.line, self.column) {
            write!(f, ":{l}:{c}")?;
        }
        write!(f, ": {}", self.message)?;
        if let (Some((text, cols)), Some(l)) = (&self.snippet, self.line) {
            let gutter = " ".repeat(l.to_string().len());
            write!(
                f,
                "\n{gutter} |\n{l} | {text}\n{gutter} | {}{}",
                " ".repeat(cols.start),
                "^".repeat(cols.len())
            )?;
        }
        Ok(())
    }
}

/// Every problem found in one task file (at least one).
#[derive(Debug, Clone, PartialEq)]
pub struct SpecErrors(pub Vec<Diagnostic>);

/// Errors shown in full; the rest are counted (a file with one mistake repeated thousands of
/// times should not flood the terminal).
pub const SHOWN_ERRORS: usize = 50;

impl fmt::Display for SpecErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.0.iter().take(SHOWN_ERRORS).enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "error: {d}")?;
        }
        let n = self.0.len();
        if n > SHOWN_ERRORS {
            write!(f, "\n... and {} more errors ({n} errors)", n - SHOWN_ERRORS)?;
        } else if n > 1 {
            write!(f, "\n{n} errors")?;
        }
        Ok(())
    }
}

impl std::error::Error for SpecErrors {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_of_errors_shows_the_first_fifty_and_counts_the_rest() {
        let src = "a = 1\n";
        let e = SpecErrors(
            (0..500)
                .map(|i| Diagnostic::new(Path::new("t.toml"), src, Some(0..1), format!("bad {i}")))
                .collect(),
        )
        .to_string();
        assert_eq!(e.matches("error:").count(), SHOWN_ERRORS);
        assert!(e.contains("bad 49") && !e.contains("bad 50"), "{e}");
        assert!(e.ends_with("... and 450 more errors (500 errors)"), "{e}");
    }

    #[test]
    fn places_a_span_on_its_line_and_column() {
        let src = "a = 1\nname = \"x\"\n";
        let d = Diagnostic::new(Path::new("t.toml"), src, Some(13..16), "bad".into());
        assert_eq!((d.line, d.column), (Some(2), Some(8)));
        let shown = d.to_string();
        assert!(shown.starts_with("t.toml:2:8: bad"), "{shown}");
        assert!(shown.contains("2 | name = \"x\""), "{shown}");
        assert!(shown.ends_with("  |        ^^^"), "{shown:?}");
    }
}

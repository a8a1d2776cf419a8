//! Where in a campaign file a problem is: the dotted key, its line and column, and the
//! offending line, found from the spans of TOML's own parser (`toml::de::DeTable`) and of
//! `toml::de::Error`, never by scanning lines for text.

use std::ops::Range;

use thiserror::Error;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// A campaign file that cannot be used, with the key, line and column at fault.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{source_name}: {location}{message}{snippet}")]
pub struct CampaignError {
    /// File name (or "campaign") for the message.
    pub source_name: String,
    /// The dotted key at fault (`sim.dt`), when known.
    pub key: Option<String>,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// 1-based column (in characters), when known.
    pub column: Option<usize>,
    /// What is wrong (and what was expected).
    pub message: String,
    location: String,
    snippet: String,
}

impl CampaignError {
    /// An error at `span` of `source` (if any), naming `key` (if known).
    pub(crate) fn new(
        source_name: &str,
        source: &str,
        key: Option<String>,
        span: Option<Range<usize>>,
        message: String,
    ) -> Self {
        let at = span.map(|s| Position::of(source, s));
        let location = match (&key, &at) {
            (Some(k), Some(p)) => format!("line {}, column {}: key '{k}': ", p.line, p.column),
            (Some(k), None) => format!("key '{k}': "),
            (None, Some(p)) => format!("line {}, column {}: ", p.line, p.column),
            (None, None) => String::new(),
        };
        let snippet = at.as_ref().map(Position::snippet).unwrap_or_default();
        Self {
            source_name: source_name.to_string(),
            key,
            line: at.as_ref().map(|p| p.line),
            column: at.as_ref().map(|p| p.column),
            message,
            location,
            snippet,
        }
    }
}

/// A span's start as line and column, with the text of its line.
struct Position {
    line: usize,
    column: usize,
    text: String,
    width: usize,
}

impl Position {
    fn of(source: &str, span: Range<usize>) -> Self {
        let start = floor_char_boundary(source, span.start.min(source.len()));
        let line_start = source[..start].rfind('\n').map_or(0, |i| i + 1);
        let line_end = source[start..]
            .find('\n')
            .map_or(source.len(), |i| start + i);
        let text = source[line_start..line_end]
            .trim_end_matches('\r')
            .to_string();
        let column = source[line_start..start].chars().count() + 1;
        let end = floor_char_boundary(source, span.end.clamp(start, line_end));
        let width = source[start..end].chars().count().max(1);
        Self {
            line: source[..line_start].matches('\n').count() + 1,
            column,
            text,
            width,
        }
    }

    /// The offending line with the span underlined, as cargo and rustc show it.
    fn snippet(&self) -> String {
        let gutter = " ".repeat(self.line.to_string().len());
        format!(
            "\n{gutter} |\n{} | {}\n{gutter} | {}{}",
            self.line,
            self.text,
            " ".repeat(self.column - 1),
            "^".repeat(self.width)
        )
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// The parsed document with its spans, for finding keys.
pub(crate) struct Spans<'a> {
    root: Spanned<DeTable<'a>>,
}

impl<'a> Spans<'a> {
    /// Parses `source` for its spans, with recovery: a file with a syntax error still has
    /// the spans of its valid keys.
    pub(crate) fn parse(source: &'a str) -> Self {
        Self {
            root: DeTable::parse_recoverable(source).0,
        }
    }

    /// The span of key `path`'s value (the header, for a table); for a key that is
    /// absent, the span of the nearest table on its path that is present.
    pub(crate) fn key(&self, path: &[&str]) -> Option<Range<usize>> {
        let mut table = self.root.get_ref();
        let mut found = None;
        for name in path {
            let Some((k, v)) = table.iter().find(|(k, _)| k.get_ref() == name) else {
                break;
            };
            match v.get_ref() {
                DeValue::Table(t) => {
                    found = Some(k.span());
                    table = t;
                }
                _ => {
                    found = Some(v.span());
                    break;
                }
            }
        }
        found
    }

    /// The dotted key of a duplicate key at `span`: its own text, inside the table whose
    /// header comes last before it.
    pub(crate) fn duplicate_key(&self, source: &str, span: &Range<usize>) -> Option<String> {
        let name = source
            .get(span.clone())?
            .trim()
            .trim_matches(|c| c == '"' || c == '\'');
        if source.get(..span.start)?.trim_end().ends_with('[') {
            return Some(name.to_string()); // a table header given twice
        }
        let mut path = Vec::new();
        let mut table = self.root.get_ref();
        while let Some((k, t)) = table
            .iter()
            .filter_map(|(k, v)| match v.get_ref() {
                DeValue::Table(t) if k.span().start < span.start => Some((k, t)),
                _ => None,
            })
            .max_by_key(|(k, _)| k.span().start)
        {
            path.push(k.get_ref().to_string());
            table = t;
        }
        path.push(name.to_string());
        Some(path.join("."))
    }

    /// The dotted path of the innermost key whose key or value covers `span`, looking
    /// inside inline tables and inside the table whose header comes last before `span`.
    pub(crate) fn path_at(&self, span: &Range<usize>) -> Option<String> {
        let covers = |s: Range<usize>| s.start <= span.start && span.end <= s.end.max(s.start + 1);
        let mut path = Vec::new();
        let mut table = self.root.get_ref();
        'descend: loop {
            for (k, v) in table.iter() {
                if covers(k.span()) {
                    path.push(k.get_ref().to_string());
                    break 'descend;
                }
                if covers(v.span()) {
                    path.push(k.get_ref().to_string());
                    match v.get_ref() {
                        DeValue::Table(t) => {
                            table = t;
                            continue 'descend;
                        }
                        _ => break 'descend,
                    }
                }
            }
            let header = table
                .iter()
                .filter_map(|(k, v)| match v.get_ref() {
                    DeValue::Table(t) if k.span().start < span.start => Some((k, t)),
                    _ => None,
                })
                .max_by_key(|(k, _)| k.span().start);
            match header {
                Some((k, t)) => {
                    path.push(k.get_ref().to_string());
                    table = t;
                }
                None => break,
            }
        }
        (!path.is_empty()).then(|| path.join("."))
    }

    /// The dotted path of the table whose span is exactly `span` (empty for the whole
    /// document): where a missing key's error points.
    pub(crate) fn table_with_span(&self, span: &Range<usize>) -> Option<Vec<String>> {
        fn walk(t: &DeTable<'_>, span: &Range<usize>, path: &mut Vec<String>) -> bool {
            for (k, v) in t.iter() {
                if let DeValue::Table(inner) = v.get_ref() {
                    path.push(k.get_ref().to_string());
                    if v.span() == *span || walk(inner, span, path) {
                        return true;
                    }
                    path.pop();
                }
            }
            false
        }
        let root = &self.root;
        let mut path = Vec::new();
        (root.span() == *span || walk(root.get_ref(), span, &mut path)).then_some(path)
    }
}

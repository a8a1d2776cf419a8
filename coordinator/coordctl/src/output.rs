//! The one way commands print: as text for a person or as JSON for a script, chosen
//! once by `--output` (or its shorthand `--json`) for the whole invocation.
//!
//! A command hands its result (one serialisable value) and a function that writes it
//! as text; it never asks which mode is on (HyperQueue's `Output`). Messages that are
//! not the command's result (where a file was written) go to standard error either way.

use std::io::Write;

use serde::Serialize;

/// How results are printed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OutputMode {
    /// Aligned text for a person.
    #[default]
    Text,
    /// One JSON document for a script.
    Json,
}

/// Text from a database or another host made safe for a terminal: control characters
/// (escape sequences, carriage returns, newlines of a backtrace) written as Rust escapes,
/// so a worker cannot move an operator's cursor or hide a line (issue 28, finding 8).
/// JSON output needs none of this; its encoder escapes them.
pub fn shown(text: &str) -> std::borrow::Cow<'_, str> {
    if !text.chars().any(char::is_control) {
        return text.into();
    }
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().to_string()
            } else {
                c.to_string()
            }
        })
        .collect::<String>()
        .into()
}

/// Where and how a command prints its result.
pub struct Output<'a> {
    mode: OutputMode,
    out: &'a mut dyn Write,
}

impl<'a> Output<'a> {
    /// Prints to `out` in `mode`.
    pub fn new(mode: OutputMode, out: &'a mut dyn Write) -> Self {
        Self { mode, out }
    }

    /// Prints a command's result: as pretty JSON, or through `text`.
    pub fn print<T: Serialize + ?Sized>(
        &mut self,
        value: &T,
        text: impl FnOnce(&mut dyn Write, &T) -> std::io::Result<()>,
    ) -> anyhow::Result<()> {
        match self.mode {
            OutputMode::Json => writeln!(self.out, "{}", serde_json::to_string_pretty(value)?)?,
            OutputMode::Text => text(self.out, value)?,
        }
        Ok(())
    }

    /// A progress line of a long command, shown as it happens in text mode; a JSON
    /// document is printed whole at the end instead, so JSON mode leaves it out.
    pub fn note(&mut self, line: std::fmt::Arguments<'_>) -> std::io::Result<()> {
        match self.mode {
            OutputMode::Text => {
                self.out.write_fmt(line)?;
                writeln!(self.out)?;
                self.out.flush()
            }
            OutputMode::Json => Ok(()),
        }
    }

    /// The writer itself, for output that is the same in both modes (a file's bytes on
    /// standard output with `--out -`).
    pub fn raw(&mut self) -> &mut dyn Write {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_value_prints_as_json_or_as_text() {
        let value = serde_json::json!({ "done": 3 });
        let mut buf = Vec::new();
        Output::new(OutputMode::Json, &mut buf)
            .print(&value, |w, v| writeln!(w, "done {}", v["done"]))
            .unwrap();
        assert_eq!(
            serde_json::from_slice::<serde_json::Value>(&buf).unwrap(),
            value
        );
        let mut buf = Vec::new();
        Output::new(OutputMode::Text, &mut buf)
            .print(&value, |w, v| writeln!(w, "done {}", v["done"]))
            .unwrap();
        assert_eq!(String::from_utf8(buf).unwrap(), "done 3\n");
    }
}

#[cfg(test)]
mod shown_tests {
    #[test]
    fn control_characters_are_escaped_and_plain_text_is_kept() {
        assert_eq!(super::shown("node-01"), "node-01");
        assert_eq!(super::shown("x\u{1b}[2Jy\nz"), "x\\u{1b}[2Jy\\nz");
        assert_eq!(super::shown("ünï"), "ünï");
    }
}

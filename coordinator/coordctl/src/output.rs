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

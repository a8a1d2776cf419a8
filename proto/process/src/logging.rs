//! Logging to standard error, the same in every binary.

/// Logs to standard error, filtered by `GOODBODY_LOG` (default `default_level`), in
/// colour only when standard error is a terminal and `NO_COLOR` is unset or empty
/// (<https://no-color.org>): logs redirected to files (SLURM's `%A_%a.out`) stay plain text.
pub fn init_logging(default_level: &str) {
    use std::io::IsTerminal;
    let colour =
        std::io::stderr().is_terminal() && wants_colour(std::env::var_os("NO_COLOR").as_deref());
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("GOODBODY_LOG")
                .unwrap_or_else(|_| default_level.into()),
        )
        .with_ansi(colour)
        .with_writer(std::io::stderr)
        .init();
}

/// Whether a terminal may get colour, given `NO_COLOR`'s value.
fn wants_colour(no_color: Option<&std::ffi::OsStr>) -> bool {
    no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_color_set_to_anything_turns_colour_off() {
        assert!(wants_colour(None));
        assert!(wants_colour(Some("".as_ref())));
        assert!(!wants_colour(Some("1".as_ref())));
    }
}

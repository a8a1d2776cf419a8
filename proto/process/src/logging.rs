//! Logging to standard error, the same in every binary.

use tracing_subscriber::filter::Targets;

/// Logs to standard error, filtered by `GOODBODY_LOG` (default `default_level`), in
/// colour only when standard error is a terminal and `NO_COLOR` is unset or empty
/// (<https://no-color.org>): logs redirected to files (SLURM's `%A_%a.out`) stay plain text.
///
/// `GOODBODY_LOG` is a level, or levels by target: `warn`, `info,goodbody::history=debug`
/// (tracing-subscriber's `Targets`, which needs no regular-expression engine: the
/// `env-filter` feature built two for span and field filters no one used). A value that
/// does not parse is refused by name, before anything runs.
pub fn init_logging(default_level: &str) -> Result<(), String> {
    use std::io::IsTerminal;
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let filter = filter(std::env::var("GOODBODY_LOG").ok().as_deref(), default_level)?;
    let colour =
        std::io::stderr().is_terminal() && wants_colour(std::env::var_os("NO_COLOR").as_deref());
    // The registry with the formatting layer and the filter beside it: `fmt()`'s own
    // builder would also keep its default INFO ceiling, dropping the debug events a
    // target asks for.
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_ansi(colour)
                .with_writer(std::io::stderr),
        )
        .with(filter)
        .try_init()
        .map_err(|e| format!("logging: {e}"))
}

/// The filter `GOODBODY_LOG` asks for (`value`), else `default_level`.
fn filter(value: Option<&str>, default_level: &str) -> Result<Targets, String> {
    match value.map(str::trim).filter(|v| !v.is_empty()) {
        Some(v) => v.parse().map_err(|e| {
            format!("GOODBODY_LOG={v:?}: {e} (give a level, or levels by target such as `info,goodbody::history=debug`)")
        }),
        None => default_level
            .parse()
            .map_err(|e| format!("the default log level {default_level:?}: {e}")),
    }
}

/// Whether a terminal may get colour, given `NO_COLOR`'s value.
fn wants_colour(no_color: Option<&std::ffi::OsStr>) -> bool {
    no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_filter_takes_levels_by_target_and_refuses_nonsense_by_name() {
        use tracing::level_filters::LevelFilter;
        let f = filter(Some("info,goodbody::history=debug"), "warn").unwrap();
        assert!(f.would_enable("goodbody::history", &tracing::Level::DEBUG));
        assert!(!f.would_enable("h2::codec", &tracing::Level::DEBUG));
        assert!(f.would_enable("h2::codec", &tracing::Level::INFO));
        let d = filter(None, "warn").unwrap();
        assert_eq!(d.default_level(), Some(LevelFilter::WARN));
        assert_eq!(
            filter(Some("  "), "info").unwrap().default_level(),
            Some(LevelFilter::INFO)
        );
        let e = filter(Some("goodbody=loud"), "warn").unwrap_err();
        assert!(e.starts_with("GOODBODY_LOG=\"goodbody=loud\": "), "{e}");
    }

    #[test]
    fn no_color_set_to_anything_turns_colour_off() {
        assert!(wants_colour(None));
        assert!(wants_colour(Some("".as_ref())));
        assert!(!wants_colour(Some("1".as_ref())));
    }
}

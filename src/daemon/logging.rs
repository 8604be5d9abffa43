//! Logging: `tracing` to stderr, shaped for journald, and a rate limiter for repeated lines.
//!
//! Under systemd (JOURNAL_STREAM set) or when stderr is not a terminal, lines carry no ANSI
//! colours and no timestamps: journald stamps every line itself, and escape codes would show
//! as garbage in `journalctl`. Under journald, plain lines also start with a `<N>` syslog
//! priority, which journald strips and records, so `journalctl -p warning` finds warnings.
//! The filter is `RUST_LOG` when set, else `info` raised by `-v`.
//!
//! Lines are written by a thread of their own (`imcd-log`, tracing-appender's non-blocking
//! writer, lossy): the caller only formats into a buffer and queues it. A full queue (a stalled
//! journald, a stderr pipe nobody reads) drops the line and counts it ([`dropped_lines`], in
//! the loop timing report), so logging can never stall the control loop.

use super::config::LogFormat;
use std::io::IsTerminal;
use std::sync::OnceLock;
use std::time::Duration;
use tracing::{Event, Level, Subscriber};
use tracing_appender::non_blocking::{ErrorCounter, NonBlockingBuilder, WorkerGuard};
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{fmt, EnvFilter, Layer, Registry};

/// Logging could not start.
#[derive(Debug, thiserror::Error)]
pub enum LoggingError {
    /// A global subscriber was already installed.
    #[error("a logger is already installed: {0}")]
    AlreadySet(String),
}

/// Whether lines should carry colours and timestamps: only for a person at a terminal.
pub fn decorate(format: LogFormat, stderr_is_terminal: bool, journal_stream: bool) -> bool {
    let terminal = stderr_is_terminal && !journal_stream;
    match format {
        LogFormat::Auto | LogFormat::Json => terminal,
        LogFormat::Plain => false,
    }
}

/// The default level for `-v` counts: info, debug, trace.
pub fn default_level(verbosity: u8) -> &'static str {
    match verbosity {
        0 => "info",
        1 => "debug",
        _ => "trace",
    }
}

/// The syslog priority journald reads from a `<N>` line prefix (sd-daemon(3)).
pub fn syslog_priority(level: Level) -> u8 {
    match level {
        Level::ERROR => 3,
        Level::WARN => 4,
        Level::INFO => 6,
        _ => 7,
    }
}

/// Prefixes each line with `<N>`, the event's syslog priority, for journald.
struct SyslogPrefix<F>(F);

impl<S, N, F> FormatEvent<S, N> for SyslogPrefix<F>
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
    F: FormatEvent<S, N>,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> std::fmt::Result {
        write!(writer, "<{}>", syslog_priority(*event.metadata().level()))?;
        self.0.format_event(ctx, writer, event)
    }
}

/// Lines queued for the writer thread at most; more are dropped and counted.
const QUEUE_LINES: usize = 4096;

static DROPPED: OnceLock<ErrorCounter> = OnceLock::new();

/// Log lines dropped because the writer thread could not keep up (0 before [`init`]).
pub fn dropped_lines() -> u64 {
    DROPPED.get().map_or(0, |c| c.dropped_lines() as u64)
}

/// Keeps the writer thread alive; dropping it flushes what is queued (waiting at most about
/// a second for a stalled stderr). Hold it until `main` returns.
#[must_use = "dropping the guard stops the log writer"]
pub struct LogGuard {
    _worker: WorkerGuard,
}

/// Installs the global logger. Call once, early in `main`, and keep the guard.
pub fn init(format: LogFormat, verbosity: u8) -> Result<LogGuard, LoggingError> {
    let rust_log = std::env::var("RUST_LOG").ok().filter(|s| !s.is_empty());
    let (filter, bad_rust_log) = match rust_log.as_deref().map(EnvFilter::try_new) {
        Some(Ok(f)) => (f, None),
        Some(Err(e)) => (
            EnvFilter::new(default_level(verbosity)),
            Some(e.to_string()),
        ),
        None => (EnvFilter::new(default_level(verbosity)), None),
    };
    let journal = std::env::var_os("JOURNAL_STREAM").is_some();
    let decorated = decorate(format, std::io::stderr().is_terminal(), journal);
    let (writer, worker) = NonBlockingBuilder::default()
        .lossy(true)
        .buffered_lines_limit(QUEUE_LINES)
        .thread_name("imcd-log")
        .finish(std::io::stderr());
    let _ = DROPPED.set(writer.error_counter());
    let base = fmt::layer().with_writer(writer).with_ansi(decorated);
    let layer: Box<dyn Layer<Registry> + Send + Sync> = match (format, decorated) {
        (LogFormat::Json, true) => base.json().boxed(),
        (LogFormat::Json, false) => base.json().without_time().boxed(),
        (_, true) => base.boxed(),
        (_, false) if journal => base
            .event_format(SyslogPrefix(fmt::format().without_time()))
            .boxed(),
        (_, false) => base.without_time().boxed(),
    };
    tracing_subscriber::registry()
        .with(layer.with_filter(filter))
        .try_init()
        .map_err(|e| LoggingError::AlreadySet(e.to_string()))?;
    if let Some(e) = bad_rust_log {
        tracing::warn!(
            "RUST_LOG ignored ({e}); logging at {}",
            default_level(verbosity)
        );
    }
    Ok(LogGuard { _worker: worker })
}

/// Lets a repeated log line through at most once per period and counts the ones held back,
/// so a flapping input cannot flood the journal but the count is never lost.
#[derive(Clone, Debug)]
pub struct RateLimited {
    period_ns: u64,
    last_ns: Option<u64>,
    suppressed: u64,
}

impl RateLimited {
    /// At most one line per `period`.
    pub fn new(period: Duration) -> Self {
        Self {
            period_ns: u64::try_from(period.as_nanos()).unwrap_or(u64::MAX),
            last_ns: None,
            suppressed: 0,
        }
    }

    /// At monotonic time `now_ns`: `Some(n)` if the line may be logged now, `n` being how many
    /// were suppressed since the last one let through; `None` if it is to be suppressed.
    pub fn allow(&mut self, now_ns: u64) -> Option<u64> {
        let due = self
            .last_ns
            .is_none_or(|last| now_ns.saturating_sub(last) >= self.period_ns);
        if due {
            self.last_ns = Some(now_ns);
            Some(std::mem::take(&mut self.suppressed))
        } else {
            self.suppressed += 1;
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limiter_lets_one_line_per_period_and_counts_the_rest() {
        let mut r = RateLimited::new(Duration::from_millis(100));
        let ms = 1_000_000;
        assert_eq!(r.allow(0), Some(0));
        assert_eq!(r.allow(10 * ms), None);
        assert_eq!(r.allow(99 * ms), None);
        assert_eq!(r.allow(100 * ms), Some(2));
        assert_eq!(r.allow(150 * ms), None);
        assert_eq!(r.allow(500 * ms), Some(1));
        assert_eq!(r.allow(600 * ms), Some(0));
    }

    #[test]
    fn decoration_only_for_a_terminal_outside_the_journal() {
        assert!(decorate(LogFormat::Auto, true, false));
        assert!(!decorate(LogFormat::Auto, false, false));
        assert!(!decorate(LogFormat::Auto, true, true));
        assert!(!decorate(LogFormat::Plain, true, false));
        assert!(!decorate(LogFormat::Json, false, false));
        assert_eq!(default_level(0), "info");
        assert_eq!(default_level(1), "debug");
        assert_eq!(default_level(5), "trace");
        // sd-daemon(3): LOG_ERR 3, LOG_WARNING 4, LOG_INFO 6, LOG_DEBUG 7.
        assert_eq!(syslog_priority(Level::ERROR), 3);
        assert_eq!(syslog_priority(Level::WARN), 4);
        assert_eq!(syslog_priority(Level::INFO), 6);
        assert_eq!(syslog_priority(Level::TRACE), 7);
    }
}

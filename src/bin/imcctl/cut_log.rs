//! Logs cut short: a candump log whose last line is malformed (candump stopped mid-line when
//! power was lost) is used up to that line with a one-line warning, or refused with `--strict`.

use std::path::Path;

/// Help text of every `--strict` flag.
pub const STRICT_HELP: &str =
    "Refuse a log whose last line is cut short (default: warn and use the lines before it)";

/// Accepts or refuses `path`, whose reader reported `cut` (the `LogError::Truncated` text,
/// `line N: ...`), for subcommand `cmd`.
pub fn check(cmd: &str, path: &Path, cut: Option<&str>, strict: bool) -> anyhow::Result<()> {
    let Some(cut) = cut else { return Ok(()) };
    if strict {
        anyhow::bail!("{}: {cut}: refused (--strict)", path.display());
    }
    eprintln!(
        "imcctl {cmd}: warning: {}: {cut}; using every line before it (--strict refuses such a log)",
        path.display()
    );
    Ok(())
}

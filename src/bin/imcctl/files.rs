//! The DBC and configuration of the subcommands: the flag's file, or the default one for where
//! imcctl runs (`imcd::daemon::files`: installed, or the source tree it was built from).

use std::path::{Path, PathBuf};

use imcd::can::Dbc;
use imcd::daemon::files;

/// Help text of every `--dbc` flag.
pub const DBC_HELP: &str = "The DBC (default: PREFIX/share/imcd/imcd.dbc when installed as \
PREFIX/bin/imcctl, else the source tree's dbc/imcd.dbc, else /usr/share/imcd/imcd.dbc)";

/// Loads `flag`'s DBC, or the default one, and says which file it was. A failure names the
/// file once, and says when it was the default.
pub fn load_dbc(flag: Option<&Path>) -> anyhow::Result<(Dbc, PathBuf)> {
    match flag {
        Some(p) => Ok((Dbc::from_file(p)?, p.to_path_buf())),
        None => {
            let d = files::defaults();
            let dbc = Dbc::from_file(&d.dbc).map_err(|e| {
                anyhow::anyhow!("{e} (the default DBC, {}; choose one with --dbc)", d.origin)
            })?;
            Ok((dbc, d.dbc))
        }
    }
}

/// `flag`, or the default configuration with a note for error messages saying so.
pub fn config_path(flag: Option<&Path>) -> (PathBuf, Option<String>) {
    match flag {
        Some(p) => (p.to_path_buf(), None),
        None => {
            let d = files::defaults();
            let note = format!(
                "the default configuration, {}; choose one with --config",
                d.origin
            );
            (d.config, Some(note))
        }
    }
}

//! Where the shipped data files (the DBC and the configuration) are when no flag names them.
//!
//! The programs run in three settings, told apart by where the executable is:
//!
//! 1. **Installed** (the Debian package, or `install` under some prefix): the executable is
//!    `PREFIX/bin/NAME` and `PREFIX/share/imcd/` exists. The DBC is
//!    `PREFIX/share/imcd/imcd.dbc`; the configuration `/etc/imcd/imcd.toml` for the prefix `/usr`
//!    (the Filesystem Hierarchy Standard's place; `ROOT/etc` for `ROOT/usr`, as in a package
//!    unpacked under a throwaway root), `PREFIX/etc/imcd/imcd.toml` for any other.
//! 2. **Built from the source tree**: any other executable, when the source tree it was built
//!    from (`CARGO_MANIFEST_DIR` at build time) still holds `dbc/imcd.dbc`. The DBC is that
//!    file and the configuration the tree's `systemd/imcd.toml`, whatever the current directory
//!    and wherever `CARGO_TARGET_DIR` put the executable.
//! 3. Otherwise (a copied executable): the system's `/usr/share/imcd/imcd.dbc` and
//!    `/etc/imcd/imcd.toml`.
//!
//! The current directory plays no part: a relative default would fail (or, worse, find another
//! tree's file) as soon as the program runs elsewhere. A flag (`--dbc`, `--config`) always wins.

use std::path::{Path, PathBuf};

/// The default locations of the shipped files, and which setting they were chosen for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Defaults {
    /// The bus contract.
    pub dbc: PathBuf,
    /// The daemon configuration.
    pub config: PathBuf,
    /// Which of the three settings applied.
    pub origin: Origin,
}

/// Why [`Defaults`] are what they are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// The executable is installed under this prefix.
    Installed(PathBuf),
    /// The executable was built from this source tree.
    SourceTree(PathBuf),
    /// Neither: the system-wide install locations.
    System,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Origin::Installed(p) => write!(f, "installed under {}", p.display()),
            Origin::SourceTree(p) => write!(f, "the source tree {}", p.display()),
            Origin::System => f.write_str("the system install"),
        }
    }
}

/// The source tree this crate was built from.
pub const SOURCE_TREE: &str = env!("CARGO_MANIFEST_DIR");

/// The defaults for the running executable.
pub fn defaults() -> Defaults {
    let exe = std::env::current_exe().ok();
    defaults_for(exe.as_deref(), Path::new(SOURCE_TREE))
}

/// The defaults for an executable at `exe` built from `source_tree` (see the module docs).
pub fn defaults_for(exe: Option<&Path>, source_tree: &Path) -> Defaults {
    if let Some(prefix) = exe.and_then(installed_prefix) {
        return Defaults {
            dbc: prefix.join("share/imcd/imcd.dbc"),
            config: installed_config(&prefix),
            origin: Origin::Installed(prefix),
        };
    }
    let tree_dbc = source_tree.join("dbc/imcd.dbc");
    if tree_dbc.is_file() {
        return Defaults {
            dbc: tree_dbc,
            config: source_tree.join("systemd/imcd.toml"),
            origin: Origin::SourceTree(source_tree.to_path_buf()),
        };
    }
    Defaults {
        dbc: PathBuf::from("/usr/share/imcd/imcd.dbc"),
        config: PathBuf::from("/etc/imcd/imcd.toml"),
        origin: Origin::System,
    }
}

/// The configuration of an install under `prefix`: /etc for /usr (ROOT/etc for ROOT/usr), as
/// the FHS has it; PREFIX/etc for any other prefix.
fn installed_config(prefix: &Path) -> PathBuf {
    match prefix.parent() {
        Some(root) if prefix.file_name().is_some_and(|n| n == "usr") => {
            root.join("etc/imcd/imcd.toml")
        }
        _ => prefix.join("etc/imcd/imcd.toml"),
    }
}

/// `PREFIX` when `exe` is `PREFIX/bin/NAME` and `PREFIX/share/imcd` is a directory.
fn installed_prefix(exe: &Path) -> Option<PathBuf> {
    let bin = exe.parent()?;
    if bin.file_name()? != "bin" {
        return None;
    }
    let prefix = bin.parent()?;
    prefix
        .join("share/imcd")
        .is_dir()
        .then(|| prefix.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, "").unwrap();
    }

    #[test]
    fn an_installed_executable_uses_its_prefix() {
        let root = tempfile::tempdir().unwrap();
        let prefix = root.path().join("opt/imcd");
        std::fs::create_dir_all(prefix.join("share/imcd")).unwrap();
        let tree = root.path().join("src");
        touch(&tree.join("dbc/imcd.dbc"));
        let d = defaults_for(Some(&prefix.join("bin/imcd-plant")), &tree);
        assert_eq!(d.dbc, prefix.join("share/imcd/imcd.dbc"));
        assert_eq!(d.config, prefix.join("etc/imcd/imcd.toml"));
        assert_eq!(d.origin, Origin::Installed(prefix));
    }

    #[test]
    fn the_usr_prefix_takes_its_configuration_from_etc() {
        assert_eq!(
            installed_config(Path::new("/usr")),
            Path::new("/etc/imcd/imcd.toml")
        );
        assert_eq!(
            installed_config(Path::new("/tmp/root/usr")),
            Path::new("/tmp/root/etc/imcd/imcd.toml")
        );
        assert_eq!(
            installed_config(Path::new("/usr/local")),
            Path::new("/usr/local/etc/imcd/imcd.toml")
        );
        assert_eq!(
            installed_config(Path::new("/opt/imcd")),
            Path::new("/opt/imcd/etc/imcd/imcd.toml")
        );
    }

    #[test]
    fn a_build_tree_executable_uses_its_source_tree_wherever_the_target_dir_is() {
        let root = tempfile::tempdir().unwrap();
        let tree = root.path().join("src");
        touch(&tree.join("dbc/imcd.dbc"));
        // A target dir outside the tree, and one with a `bin` folder but no share/imcd.
        for exe in ["tgt/release/imcd-plant", "x/bin/imcd-plant"] {
            let d = defaults_for(Some(&root.path().join(exe)), &tree);
            assert_eq!(d.dbc, tree.join("dbc/imcd.dbc"), "{exe}");
            assert_eq!(d.config, tree.join("systemd/imcd.toml"), "{exe}");
            assert_eq!(d.origin, Origin::SourceTree(tree.clone()), "{exe}");
        }
    }

    #[test]
    fn without_a_tree_or_a_prefix_the_system_paths_are_used() {
        let root = tempfile::tempdir().unwrap();
        let gone = root.path().join("deleted-tree");
        for exe in [Some(root.path().join("a/imcctl")), None] {
            let d = defaults_for(exe.as_deref(), &gone);
            assert_eq!(d.dbc, Path::new("/usr/share/imcd/imcd.dbc"));
            assert_eq!(d.config, Path::new("/etc/imcd/imcd.toml"));
            assert_eq!(d.origin, Origin::System);
        }
    }

    #[test]
    fn the_running_test_finds_this_source_tree() {
        let d = defaults();
        assert_eq!(d.dbc, Path::new(SOURCE_TREE).join("dbc/imcd.dbc"));
        assert!(d.dbc.is_file());
    }
}

//! The programs find the shipped DBC and configuration without flags wherever they run: from
//! another directory (the source tree they were built from, see `imcd::daemon::files`), and
//! installed (a copy of the executable under a throwaway `PREFIX/bin`, with
//! `PREFIX/share/imcd/imcd.dbc` and `PREFIX/etc/imcd/imcd.toml`). A flag always wins. A missing
//! file is named once in a one-line error.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(exe: &Path, cwd: &Path, args: &[&str]) -> Output {
    Command::new(exe)
        .current_dir(cwd)
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .expect("the program runs")
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn scenario() -> String {
    format!("{ROOT}/scenarios/thesis.toml")
}

/// A throwaway install: `PREFIX/bin/NAME` (a copy of the built program) and `share/imcd`.
struct Install {
    _dir: tempfile::TempDir,
    prefix: PathBuf,
}

impl Install {
    fn new(programs: &[(&str, &str)]) -> Install {
        let dir = tempfile::tempdir().unwrap();
        let prefix = dir.path().join("opt");
        std::fs::create_dir_all(prefix.join("bin")).unwrap();
        std::fs::create_dir_all(prefix.join("share/imcd")).unwrap();
        for (name, built) in programs {
            // Copied by a child `cp`, not std::fs::copy: a test thread forking at the same time
            // would inherit our write descriptor and the exec would fail "Text file busy".
            let to = prefix.join("bin").join(name);
            let ok = Command::new("cp").arg(built).arg(&to).status().unwrap();
            assert!(ok.success(), "cp {built} {}", to.display());
        }
        Install { _dir: dir, prefix }
    }
    fn bin(&self, name: &str) -> PathBuf {
        self.prefix.join("bin").join(name)
    }
    fn put(&self, rel: &str, from: &str) {
        let to = self.prefix.join(rel);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(from, to).unwrap();
    }
    fn write(&self, rel: &str, text: &str) {
        let to = self.prefix.join(rel);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::write(to, text).unwrap();
    }
}

#[test]
fn imcd_plant_finds_the_dbc_from_another_directory() {
    let elsewhere = tempfile::tempdir().unwrap();
    let o = run(
        Path::new(env!("CARGO_BIN_EXE_imcd-plant")),
        elsewhere.path(),
        &["--check", "--scenario", &scenario()],
    );
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn imcctl_replay_finds_the_config_and_dbc_from_another_directory() {
    let elsewhere = tempfile::tempdir().unwrap();
    let log = format!("{ROOT}/tests/fixtures/logs/thesis-2dof.log");
    let o = run(
        Path::new(env!("CARGO_BIN_EXE_imcctl")),
        elsewhere.path(),
        &["replay", &log, "--json"],
    );
    // The shipped config is not the one the log was recorded with (the demo's overrides), so
    // the commands may differ (exit 2), but the replay itself runs.
    assert!(matches!(o.status.code(), Some(0 | 2)), "{}", text(&o));
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).expect("a JSON report");
    assert!(rep["compared"].as_u64().unwrap() > 9000, "{rep}");
}

#[test]
fn an_installed_imcd_plant_uses_the_installed_dbc_and_names_it_once() {
    let inst = Install::new(&[("imcd-plant", env!("CARGO_BIN_EXE_imcd-plant"))]);
    let elsewhere = tempfile::tempdir().unwrap();
    let installed_dbc = inst.prefix.join("share/imcd/imcd.dbc");

    // Not there yet: the error names the installed path (not the source tree's), once.
    let o = run(
        &inst.bin("imcd-plant"),
        elsewhere.path(),
        &["--check", "--scenario", &scenario()],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert_eq!(
        err.matches(installed_dbc.to_str().unwrap()).count(),
        1,
        "{err}"
    );

    // Installed: it is used.
    inst.put("share/imcd/imcd.dbc", &format!("{ROOT}/dbc/imcd.dbc"));
    let o = run(
        &inst.bin("imcd-plant"),
        elsewhere.path(),
        &["--check", "--scenario", &scenario()],
    );
    assert!(o.status.success(), "{}", text(&o));

    // A broken installed DBC is reported as that file; --dbc overrides it.
    inst.write("share/imcd/imcd.dbc", "not a DBC\n");
    let o = run(
        &inst.bin("imcd-plant"),
        elsewhere.path(),
        &["--check", "--scenario", &scenario()],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(installed_dbc.to_str().unwrap()),
        "{}",
        text(&o)
    );
    let o = run(
        &inst.bin("imcd-plant"),
        elsewhere.path(),
        &[
            "--check",
            "--scenario",
            &scenario(),
            "--dbc",
            &format!("{ROOT}/dbc/imcd.dbc"),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn an_installed_imcctl_replays_with_the_installed_config_and_dbc() {
    let inst = Install::new(&[("imcctl", env!("CARGO_BIN_EXE_imcctl"))]);
    let elsewhere = tempfile::tempdir().unwrap();
    let log = format!("{ROOT}/tests/fixtures/logs/thesis-2dof.log");
    inst.put("share/imcd/imcd.dbc", &format!("{ROOT}/dbc/imcd.dbc"));

    let o = run(&inst.bin("imcctl"), elsewhere.path(), &["replay", &log]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let config = inst.prefix.join("etc/imcd/imcd.toml");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains(config.to_str().unwrap()), "{err}");

    // The configuration the fixture was recorded with, installed: the replay matches exactly.
    inst.put(
        "etc/imcd/imcd.toml",
        &format!("{ROOT}/tests/fixtures/logs/thesis-2dof.toml"),
    );
    let o = run(
        &inst.bin("imcctl"),
        elsewhere.path(),
        &["replay", &log, "--tolerance", "0"],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("match: every command"),
        "{}",
        text(&o)
    );
}

#[test]
fn a_missing_dbc_given_by_flag_is_named_once() {
    let missing = "/nonexistent/vehicle.dbc";
    for (exe, args) in [
        (
            env!("CARGO_BIN_EXE_imcd-plant"),
            vec!["--check", "--scenario", ROOT, "--dbc", missing],
        ),
        (
            env!("CARGO_BIN_EXE_imcctl"),
            vec!["decode", "/dev/null", "--dbc", missing],
        ),
    ] {
        // imcd-plant reads the scenario first: give it a real one.
        let s = scenario();
        let args: Vec<&str> = args
            .into_iter()
            .map(|a| if a == ROOT { s.as_str() } else { a })
            .collect();
        let o = run(Path::new(exe), Path::new(ROOT), &args);
        assert_eq!(o.status.code(), Some(1), "{exe}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{exe}: {err}");
        assert_eq!(err.matches(missing).count(), 1, "{exe}: {err}");
    }
}

//! Bad files through the built programs, as a user would hand them over: a config, a DBC or a
//! scenario that is missing, unreadable, huge (100 MB), binary or deeply nested. Each must give
//! exactly one line on stderr naming the file and the problem, no panic or backtrace, and the
//! documented exit status: `imcd` 78 for its config; for the DBC 69 when it cannot be read
//! (missing, a directory, no permission: unavailable) and 78 when it was read and refused
//! (too large, binary, not a DBC: configuration) (README "Exit statuses"); `imcctl` and
//! `imcd-plant` 1.
//!
//! The tests run as root here, and root reads a mode-000 file: "unreadable" is therefore
//! checked twice, with a directory given as the path, and with a mode-000 file read by the
//! program run as `nobody` (through `setpriv`) when the tests run as root.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const REPO: &str = env!("CARGO_MANIFEST_DIR");
const HUGE_BYTES: usize = 100 << 20;

/// The bad files of one kind (TOML or DBC), in a directory readable by `nobody`.
struct BadFiles {
    _dir: tempfile::TempDir,
    dir: PathBuf,
}

impl BadFiles {
    /// `valid` is a good file of the kind; `pad` a line that keeps it valid when repeated (so
    /// only the size is wrong with the huge file); `nested` a deeply nested text of the kind.
    fn new(valid: &str, pad: &str, nested: &str) -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        chmod(&dir, 0o755);
        std::fs::create_dir(dir.join("a-directory")).unwrap();
        let unreadable = dir.join("unreadable");
        std::fs::write(&unreadable, valid).unwrap();
        chmod(&unreadable, 0o000);
        let mut huge = std::io::BufWriter::new(std::fs::File::create(dir.join("huge")).unwrap());
        huge.write_all(valid.as_bytes()).unwrap();
        let mut written = valid.len();
        while written < HUGE_BYTES {
            huge.write_all(pad.as_bytes()).unwrap();
            written += pad.len();
        }
        let huge = huge.into_inner().unwrap();
        huge.set_len(HUGE_BYTES as u64).unwrap();
        drop(huge);
        // Random bytes (a fixed xorshift stream, so a failure reproduces), not UTF-8.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let binary: Vec<u8> = (0..4096)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x >> 24) as u8
            })
            .chain([0xff, 0xfe, 0x00])
            .collect();
        assert!(std::str::from_utf8(&binary).is_err());
        std::fs::write(dir.join("binary"), binary).unwrap();
        std::fs::write(dir.join("nested"), nested).unwrap();
        BadFiles { _dir: tmp, dir }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

fn chmod(p: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

/// A command for `program`, run as `nobody` when `as_nobody` and the tests run as root (so a
/// mode-000 file is really unreadable); otherwise run directly.
fn command(program: &str, as_nobody: bool) -> Command {
    let mut cmd = if as_nobody && is_root() {
        let mut c = Command::new("setpriv");
        c.args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "--",
            program,
        ]);
        c
    } else {
        Command::new(program)
    };
    for (k, _) in std::env::vars() {
        if k.to_ascii_uppercase().starts_with("IMCD_") {
            cmd.env_remove(k);
        }
    }
    // A panic would print its backtrace: the check below must see it.
    cmd.env("RUST_BACKTRACE", "1")
        .env("RUST_LOG", "off")
        .current_dir(REPO);
    cmd
}

/// Runs `cmd`, killing it after 60 s: a program that parses a huge file for minutes fails.
fn run(cmd: &mut Command, case: &str) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(60) {
            // SIGKILL: imcd handles SIGTERM.
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("{case}: still running after 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// One line on stderr containing every `expect`, the exit status, nothing on stdout.
fn check(out: &Output, case: &str, status: i32, expect: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(status),
        "{case}: status; stderr {stderr:?}"
    );
    assert_eq!(
        stderr.lines().count(),
        1,
        "{case}: one line on stderr: {stderr:?}"
    );
    assert!(
        !stderr.contains("panicked") && !stderr.contains("backtrace"),
        "{case}: {stderr:?}"
    );
    assert!(stderr.len() < 400, "{case}: a short line: {stderr:?}");
    assert!(out.stdout.is_empty(), "{case}: nothing on stdout");
    for e in expect {
        assert!(stderr.contains(e), "{case}: {e:?} not in {stderr:?}");
    }
}

/// The cases every kind of file goes through: (file name, as nobody, what the line says,
/// what it says for a TOML file, for a DBC file).
type Case = (
    &'static str,
    bool,
    &'static [&'static str],
    &'static str,
    &'static str,
);
const CASES: &[Case] = &[
    ("missing", false, &["No such file"], "", ""),
    ("a-directory", false, &["directory"], "", ""),
    ("unreadable", true, &["Permission denied"], "", ""),
    ("huge", false, &["too large", "104857600 bytes"], "", ""),
    ("binary", false, &[], "not UTF-8", "not a DBC text file"),
    ("nested", false, &[], "recursion limit", "syntax error"),
];

/// What the line for `case` must contain, the path included.
fn says<'a>(case: &'a Case, toml: bool, path: &'a Path) -> Vec<&'a str> {
    let mut v = case.2.to_vec();
    let kind = if toml { case.3 } else { case.4 };
    if !kind.is_empty() {
        v.push(kind);
    }
    v.push(path.to_str().unwrap());
    v
}

fn toml_nested(key: &str) -> String {
    let n = 100_000;
    format!("{key} = {}{}\n", "[".repeat(n), "]".repeat(n))
}

fn imcd_config_files() -> BadFiles {
    let valid = std::fs::read_to_string(Path::new(REPO).join("systemd/imcd.toml")).unwrap();
    BadFiles::new(
        &valid,
        "# padding padding padding padding\n",
        &toml_nested("x"),
    )
}

#[test]
fn imcd_config_missing_unreadable_huge_binary_or_nested_exits_78() {
    let files = imcd_config_files();
    for case in CASES {
        let (name, as_nobody) = (case.0, case.1);
        let path = files.path(name);
        let mut cmd = command(env!("CARGO_BIN_EXE_imcd"), as_nobody);
        cmd.arg("--check-config")
            .arg("--config")
            .arg(&path)
            .env("IMCD_BUS__DBC_PATH", Path::new(REPO).join("dbc/imcd.dbc"));
        let out = run(&mut cmd, name);
        check(
            &out,
            &format!("config {name}"),
            78,
            &says(case, true, &path),
        );
    }
    // Also deeply nested tables, which the parser may recurse on as well.
    let tables = format!("{}\n", "[a".to_string() + &".a".repeat(100_000) + "]");
    std::fs::write(files.path("nested"), tables).unwrap();
    let mut cmd = command(env!("CARGO_BIN_EXE_imcd"), false);
    cmd.arg("--check-config")
        .arg("--config")
        .arg(files.path("nested"));
    let out = run(&mut cmd, "config nested tables");
    check(
        &out,
        "config nested tables",
        78,
        &["nested", "recursion limit"],
    );
}

fn dbc_files() -> BadFiles {
    let valid = std::fs::read_to_string(Path::new(REPO).join("dbc/imcd.dbc")).unwrap();
    let nested = format!(
        "VERSION \"\"\nNS_ :\nBS_:\nBU_: A\nBO_ 1 M: 8 A\n SG_ X : 0|8@1+ {}1,0{} [0|0] \"\" A\n",
        "(".repeat(100_000),
        ")".repeat(100_000)
    );
    BadFiles::new(&valid, "\n", &nested)
}

#[test]
fn imcd_dbc_missing_or_unreadable_exits_69_huge_binary_or_nested_78() {
    let files = dbc_files();
    let cfg_dir = tempfile::tempdir().unwrap();
    chmod(cfg_dir.path(), 0o755);
    let config = cfg_dir.path().join("imcd.toml");
    for case in CASES {
        let (name, as_nobody) = (case.0, case.1);
        let dbc = files.path(name);
        std::fs::write(
            &config,
            format!("[bus]\ndbc_path = \"{}\"\n", dbc.display()),
        )
        .unwrap();
        let mut cmd = command(env!("CARGO_BIN_EXE_imcd"), as_nobody);
        cmd.arg("--check-config").arg("--config").arg(&config);
        let out = run(&mut cmd, name);
        check(
            &out,
            &format!("imcd dbc {name}"),
            if matches!(name, "missing" | "a-directory" | "unreadable") {
                69
            } else {
                78
            },
            &says(case, false, &dbc),
        );
    }
}

#[test]
fn imcctl_decode_bad_dbc_exits_1() {
    let files = dbc_files();
    for case in CASES {
        let (name, as_nobody) = (case.0, case.1);
        let dbc = files.path(name);
        let mut cmd = command(env!("CARGO_BIN_EXE_imcctl"), as_nobody);
        cmd.args(["decode", "tests/fixtures/logs/imcd_sample.log", "--dbc"])
            .arg(&dbc);
        let out = run(&mut cmd, name);
        check(
            &out,
            &format!("imcctl dbc {name}"),
            1,
            &says(case, false, &dbc),
        );
    }
}

#[test]
fn imcd_plant_bad_scenario_or_dbc_exits_1() {
    let valid = std::fs::read_to_string(Path::new(REPO).join("scenarios/thesis.toml")).unwrap();
    let scenarios = BadFiles::new(&valid, "# padding padding padding\n", &toml_nested("x"));
    for case in CASES {
        let (name, as_nobody) = (case.0, case.1);
        let path = scenarios.path(name);
        let mut cmd = command(env!("CARGO_BIN_EXE_imcd-plant"), as_nobody);
        cmd.args(["--check", "--scenario"]).arg(&path);
        let out = run(&mut cmd, name);
        check(
            &out,
            &format!("scenario {name}"),
            1,
            &says(case, true, &path),
        );
    }
    let dbcs = dbc_files();
    for case in CASES {
        let (name, as_nobody) = (case.0, case.1);
        let dbc = dbcs.path(name);
        let mut cmd = command(env!("CARGO_BIN_EXE_imcd-plant"), as_nobody);
        cmd.args(["--check", "--scenario", "scenarios/thesis.toml", "--dbc"])
            .arg(&dbc);
        let out = run(&mut cmd, name);
        check(
            &out,
            &format!("imcd-plant dbc {name}"),
            1,
            &says(case, false, &dbc),
        );
    }
}

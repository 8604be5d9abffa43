//! `imcd-plant` as a user runs it: bad input gives one line on stderr and a non-zero exit.

use std::process::Command;

fn plant(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_imcd-plant"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("RUST_LOG", "off")
        .output()
        .expect("imcd-plant runs");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn one_line_error(code: Option<i32>, stderr: &str, needle: &str) {
    assert_eq!(code, Some(1), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].starts_with("imcd-plant: ") && lines[0].contains(needle),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
}

#[test]
fn bad_scenarios_and_dbcs_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "duration_s = 5.0\n[[fault]]\nkind = \"drop\"\nstart_s = 1.0\nduration_s = 1.0\nfraction = 2.0\n").unwrap();
    let (c, e) = plant(&["--scenario", bad.to_str().unwrap()]);
    one_line_error(c, &e, "fault[1].fraction");
    let (c, e) = plant(&["--scenario", "/nonexistent.toml"]);
    one_line_error(c, &e, "/nonexistent.toml");
    let (c, e) = plant(&[
        "--scenario",
        "scenarios/thesis.toml",
        "--dbc",
        bad.to_str().unwrap(),
    ]);
    one_line_error(c, &e, "bad.toml");
}

#[test]
fn a_missing_interface_is_a_one_line_error() {
    let (c, e) = plant(&[
        "--scenario",
        "scenarios/thesis.toml",
        "--interface",
        "imcdnope0",
    ]);
    one_line_error(c, &e, "imcdnope0");
}

#[test]
fn usage_errors_exit_non_zero() {
    let (c, e) = plant(&[]);
    assert_eq!(c, Some(2), "{e}");
    assert!(e.contains("--scenario"));
    let (c, e) = plant(&["--scenario", "scenarios/thesis.toml", "--structure", "3dof"]);
    assert_eq!(c, Some(2), "{e}");
    assert!(
        e.contains("unknown structure '3dof' (expected one of: 1dof 2dof)"),
        "{e}"
    );
}

#[test]
fn structure_replaces_the_scenarios_cruise_structure() {
    let check = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_imcd-plant"))
            .args(["--scenario", "scenarios/thesis.toml", "--check"])
            .args(extra)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("imcd-plant runs");
        assert!(out.status.success());
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    assert!(check(&[]).contains("CRUISE_CMD.STRUCTURE 2dof)"));
    assert!(check(&["--structure", "1dof"]).contains("CRUISE_CMD.STRUCTURE 1dof)"));
}

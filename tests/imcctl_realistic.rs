//! `imcctl sim --plant realistic` and `imcctl robust --realistic` as a user runs them: exit
//! statuses, the failing word, one-line refusals of bad input.

use std::process::Command;

use imcd::safety::EnvelopeConfig;

fn imcctl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .args(args)
        .output()
        .expect("imcctl runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn the_default_realistic_run_is_ok_and_writes_the_csv() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("r.csv");
    let out = imcctl(&[
        "sim",
        "--plant",
        "realistic",
        "--duration",
        "40",
        "--disturbance-time",
        "15",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}{}", text(&out.stderr));
    assert!(stdout.contains("plant: realistic"), "{stdout}");
    assert!(stdout.contains("verdict: ok"), "{stdout}");
    assert!(stdout.contains("driven slip peak"), "{stdout}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(rows.lines().next(), Some("t,r,y,u,d"));
    assert_eq!(rows.lines().count(), 1 + 4001);
}

#[test]
fn wheelspin_on_ice_exits_2_with_the_word_and_the_point() {
    let out = imcctl(&[
        "sim",
        "--plant",
        "realistic",
        "--speed",
        "5",
        "--surface",
        "ice",
        "--duration",
        "10",
    ]);
    exits_2_with_one_line_saying(&out, "WHEELSPIN at v 5 m/s");
}

#[test]
fn a_point_the_road_cannot_carry_is_refused_in_one_line() {
    let out = imcctl(&[
        "sim",
        "--plant",
        "realistic",
        "--speed",
        "30",
        "--surface",
        "ice",
    ]);
    exits_2_with_one_line_saying(&out, "cannot carry");
}

#[test]
fn realistic_flags_without_the_realistic_plant_are_refused() {
    for args in [
        &["sim", "--speed", "10"][..],
        &["sim", "--scenario", "scenarios/low-friction.toml"][..],
        &["design", "--plant", "realistic"][..],
        &["robust", "--speeds", "5"][..],
        &["robust", "--realistic", "--gain", "10"][..],
        &["sim", "--plant", "realistic", "--surface", "gravel"][..],
        &["robust", "--realistic", "--grades", "1 x"][..],
    ] {
        let out = imcctl(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(!text(&out.stderr).contains("panicked"), "{args:?}");
    }
}

#[test]
fn a_scenario_file_drives_the_set_point_and_the_road() {
    let out = imcctl(&[
        "sim",
        "--plant",
        "realistic",
        "--scenario",
        concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/low-friction.toml"),
        "--duration",
        "25",
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The +2 m/s press at 5 s, 20 s to reach it: the vehicle ends near 22 m/s after
    // crossing the snow patch (4-20 s) below the traction-control threshold.
    let end = v["vehicle"]["speed_end_mps"].as_f64().unwrap();
    assert!((end - 22.0).abs() < 0.1, "{end}");
    let slip = v["vehicle"]["slip_peak"].as_f64().unwrap();
    assert!(
        slip > 0.0 && slip < EnvelopeConfig::default().slip_threshold,
        "{slip}"
    );
}

#[test]
fn the_help_states_the_default_scenario_and_the_envelope_it_models() {
    let out = imcctl(&["sim", "--help"]);
    let help = text(&out.stdout);
    assert!(help.contains("Default scenario (no --scenario)"), "{help}");
    let env = EnvelopeConfig::default();
    assert!(help.contains(&format!("throttle_max_pct {}", env.throttle_max_pct)));
    assert!(help.contains(&format!("brake_max_pct {}", env.brake_max_pct)));
    assert!(help.contains(&format!("slip_threshold {}", env.slip_threshold)));
}

#[test]
fn robust_realistic_names_the_failing_points_and_exits_2() {
    let out = imcctl(&[
        "robust",
        "--realistic",
        "--speeds",
        "20",
        "--grades",
        "0",
        "--masses",
        "0",
        "--roads",
        "dry ice",
    ]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    assert!(stdout.contains("2 points"), "{stdout}");
    assert!(
        stderr.contains("WHEELSPIN at 1 of 2 points: v 20 m/s grade +0 % mass +0 % ice"),
        "{stderr}"
    );
    let ok = imcctl(&[
        "robust",
        "--realistic",
        "--speeds",
        "20",
        "--grades",
        "0",
        "--masses",
        "0",
        "--roads",
        "dry",
        "--json",
    ]);
    assert_eq!(ok.status.code(), Some(0), "{}", text(&ok.stderr));
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert_eq!(v["all_ok"], true);
    assert_eq!(v["points"][0]["verdict"]["verdict"], "OK");
}

/// Exit status 2 and a single stderr line that contains `what`.
fn exits_2_with_one_line_saying(out: &std::process::Output, what: &str) {
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(what), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

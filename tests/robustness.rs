//! `imcctl robust`, `--plant-num/--plant-den`, the robustness check of `imcd --check-config` and
//! `control.anti_windup` as a user runs them, against results decided by hand or by a closed
//! form.
//!
//! The closed form used throughout: 1-DOF IMC on the listing model with the plant equal to it
//! has a first-order filter (relative degree 1), so the loop is L = 1/(lambda s); with a
//! delay theta, L = e^{-s theta}/(lambda s): delay margin pi lambda / 2, gain margin
//! pi lambda / (2 theta), phase margin 90 deg - theta/lambda rad. The ZOH of the loop that
//! runs adds about half a sample of delay to theta.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const DBC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc");
const LISTING: [&str; 4] = [
    "--plant-num",
    "0.01353 0.1899",
    "--plant-den",
    "1 2.174 1.481",
];

fn imcctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .args(args)
        .output()
        .expect("imcctl runs")
}

fn imcd(config: &Path, args: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcd"));
    cmd.arg("--config").arg(config).args(args);
    for (k, _) in std::env::vars() {
        if k.to_ascii_uppercase().starts_with("IMCD_") {
            cmd.env_remove(k);
        }
    }
    cmd.env("IMCD_BUS__DBC_PATH", DBC);
    cmd.output().expect("run imcd")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Exactly one non-empty line, with no panic or backtrace in it.
fn one_line(stderr: &[u8]) -> String {
    let s = text(stderr);
    let lines: Vec<&str> = s.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line on stderr: {s}");
    assert!(!s.contains("panicked") && !s.contains("backtrace"), "{s}");
    lines[0].to_string()
}

/// `imcctl robust` on the listing plant given by coefficients, 1-DOF on the listing model,
/// with only the gain and the delay moving.
fn listing_robust(lambda: &str, gain_pct: &str, delay: &str, json: bool) -> Output {
    let mut args = vec!["robust"];
    args.extend(LISTING);
    args.extend([
        "--model",
        "listing",
        "--structure",
        "1dof",
        "--lambda",
        lambda,
        "--gain",
        gain_pct,
        "--freq",
        "0",
        "--damping",
        "0",
        "--delay-samples",
        delay,
    ]);
    if json {
        args.push("--json");
    }
    imcctl(&args)
}

#[test]
fn the_thesis_2dof_design_has_unstable_corners_and_robust_exits_2_naming_them() {
    let out = imcctl(&["robust", "--preset", "thesis-2dof"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("UNSTABLE"), "{stdout}");
    let line = one_line(&out.stderr);
    assert!(line.contains("UNSTABLE"), "{line}");
    assert!(
        line.contains("gain +20% freq +20% damping x0.50 delay 2"),
        "{line}"
    );
    let out = imcctl(&["robust", "--preset", "thesis-2dof", "--json"]);
    assert_eq!(out.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["all_stable"], false);
    let corners = v["corners"].as_array().unwrap();
    assert_eq!(corners.len(), 16);
    assert!(corners.iter().any(|c| c["stable"] == false));
}

#[test]
fn the_delay_margin_of_a_known_loop_decides_the_exit_status() {
    // lambda = 0.2 s: delay margin pi 0.2 / 2 = 0.314 s = 31.4 samples at 100 Hz, less the
    // ZOH's half sample. 29 samples: stable; 33: unstable.
    let out = listing_robust("0.2", "0", "29", false);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stdout));
    let out = listing_robust("0.2", "0", "33", false);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stdout));
    let line = one_line(&out.stderr);
    assert!(
        line.contains("UNSTABLE") && line.contains("delay 33"),
        "{line}"
    );
}

#[test]
fn a_gain_corner_above_the_reported_gain_margin_is_unstable_and_below_it_stable() {
    // With 20 samples of delay the reported gain margin must be the closed form
    // 20 log10(pi lambda / (2 theta)) = 3.92 dB; a gain corner 10 % above it is unstable,
    // one 10 % below stable.
    let out = listing_robust("0.2", "0", "20", true);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let corner = v["corners"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["perturbation"]["delay_samples"] == 20)
        .unwrap();
    let gm_db = corner["margins"]["gain_margin_db"].as_f64().unwrap();
    let want = 20.0 * (std::f64::consts::PI * 0.2 / (2.0 * 0.2)).log10();
    assert!((gm_db - want).abs() < 0.01, "{gm_db} vs {want}");
    let k = 10f64.powf(gm_db / 20.0);
    let pct = |f: f64| format!("{:.1}", (f * k - 1.0) * 100.0);
    let below = listing_robust("0.2", &pct(0.9), "20", false);
    assert_eq!(below.status.code(), Some(0), "{}", text(&below.stdout));
    let above = listing_robust("0.2", &pct(1.1), "20", false);
    assert_eq!(above.status.code(), Some(2), "{}", text(&above.stdout));
    let line = one_line(&above.stderr);
    assert!(
        line.contains(&format!("gain +{:.0}%", (1.1 * k - 1.0) * 100.0))
            && line.contains("delay 20"),
        "{line}"
    );
}

#[test]
fn coefficients_of_eq_4_9_give_the_same_design_as_the_named_full_plant() {
    let named = imcctl(&["design", "--plant", "full", "--json"]);
    let given = imcctl(&[
        "design",
        "--plant-num",
        "0.64 0.4104 0.0783",
        "--plant-den",
        "1, 1.489, 0.768, 0.0954, 0.0424",
        "--json",
    ]);
    assert_eq!(named.status.code(), Some(0));
    assert_eq!(given.status.code(), Some(0), "{}", text(&given.stderr));
    let a: serde_json::Value = serde_json::from_slice(&named.stdout).unwrap();
    let b: serde_json::Value = serde_json::from_slice(&given.stdout).unwrap();
    for key in ["closed_loop_poles", "margins", "discrete", "stable"] {
        assert_eq!(a["validation"][key], b["validation"][key], "{key}");
    }
    assert_eq!(a["simulation"], b["simulation"]);
    assert_eq!(b["spec"]["plant_den"][4], 0.0424);
}

#[test]
fn bad_coefficients_and_ranges_are_one_line_errors_with_exit_2() {
    let cases: [(&[&str], &str); 8] = [
        (
            &["--plant-num", "", "--plant-den", "1 1"],
            "plant numerator: no coefficients",
        ),
        (
            &["--plant-num", "1 x", "--plant-den", "1 1"],
            "--plant-num: 'x' is not a number",
        ),
        (
            &["--plant-num", "nan", "--plant-den", "1 1"],
            "not a finite number",
        ),
        (
            &["--plant-num", "1", "--plant-den", "0 1 1"],
            "leading coefficient",
        ),
        (&["--plant-num", "1 2 3", "--plant-den", "1 1"], "improper"),
        (
            &["--plant-num", "1 2", "--plant-den", "1 1"],
            "not strictly proper",
        ),
        (&["--plant-num", "1"], "go together"),
        (&["--plant-den", "1 1"], "go together"),
    ];
    for sub in ["design", "robust"] {
        for (args, want) in cases {
            let mut a = vec![sub];
            a.extend(args);
            let out = imcctl(&a);
            assert_eq!(out.status.code(), Some(2), "{a:?}: {}", text(&out.stderr));
            let line = one_line(&out.stderr);
            assert!(line.contains(want), "{a:?}: {line}");
        }
    }
    for (flag, value) in [("--gain", "100"), ("--freq", "-5"), ("--damping", "nan")] {
        let out = imcctl(&["robust", flag, value]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        let line = one_line(&out.stderr);
        assert!(line.contains("uncertainty"), "{line}");
    }
}

fn config(dir: &Path, name: &str, control: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!("[bus]\ninterface = \"vcan0\"\n\n[control]\n{control}\n"),
    )
    .unwrap();
    p
}

/// The listing plant by coefficients, 1-DOF, lambda = 25 ms. Decided by hand: the loop crosses
/// over near 1/lambda = 40 rad/s, far above the pair's w_n = 1.2 rad/s, where moving w_n by a
/// factor f with the DC gain fixed multiplies the plant by f^2. The gain margin with d samples
/// is about pi lambda / (2 (d + 0.5) T): 2.6 at the nominal one sample, 1.57 at two. So
/// gain +20 % freq +20 % (1.2 x 1.44 = 1.73) is unstable with 2 samples, whatever the
/// damping, and every other corner is stable (0.8 x 1.44 = 1.15, 1.2 x 0.64 = 0.77).
/// The thesis's noise limit is accepted explicitly (Q's high-frequency gain is 2956).
const FAST: &str = "plant_num = [0.01353, 0.1899]\nplant_den = [1.0, 2.174, 1.481]\nmodel = \"listing\"\nstructure = \"1dof\"\nlambda = 0.025\nallow_high_noise = true";

#[test]
fn check_config_warns_about_an_unstable_corner_and_require_robust_refuses_it() {
    let dir = tempfile::tempdir().unwrap();
    let warn = config(dir.path(), "warn.toml", FAST);
    let out = imcd(&warn, &["--check-config"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let warning: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("# WARNING: UNSTABLE at"))
        .collect();
    assert_eq!(warning.len(), 1, "{stdout}");
    assert!(warning[0].contains("UNSTABLE at 2 of 17"), "{}", warning[0]);
    for c in ["damping x0.50", "damping x2.00"] {
        let name = format!("gain +20% freq +20% {c} delay 2");
        assert!(warning[0].contains(&name), "{}", warning[0]);
    }
    // The printed config loads again, coefficients and all.
    let printed = dir.path().join("printed.toml");
    std::fs::write(&printed, &stdout).unwrap();
    assert_eq!(imcd(&printed, &["--check-config"]).status.code(), Some(0));

    let refuse = config(
        dir.path(),
        "refuse.toml",
        &format!("{FAST}\nrequire_robust = true"),
    );
    for args in [&["--check-config"][..], &[][..]] {
        let out = imcd(&refuse, args);
        assert_eq!(out.status.code(), Some(78), "{args:?}");
        let line = one_line(&out.stderr);
        assert!(
            line.contains("UNSTABLE at 2 of 17") && line.contains("require_robust"),
            "{line}"
        );
    }
    // A robust design passes with require_robust = true (the shipped one: no warning).
    let ok = config(dir.path(), "ok.toml", "require_robust = true");
    let out = imcd(&ok, &["--check-config"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("# robust: stable at all 17 points"));
}

#[test]
fn bad_coefficients_in_the_config_are_refused_with_the_key_named() {
    let dir = tempfile::tempdir().unwrap();
    for (name, control, want) in [
        (
            "nan.toml",
            "plant_num = [nan]\nplant_den = [1.0, 1.0]",
            "not a finite number",
        ),
        ("alone.toml", "plant_num = [1.0]", "without a denominator"),
        (
            "improper.toml",
            "plant_num = [1.0, 0.0, 1.0]\nplant_den = [1.0, 1.0]",
            "improper",
        ),
        (
            "empty.toml",
            "plant_num = [1.0]\nplant_den = []",
            "no coefficients",
        ),
    ] {
        let out = imcd(&config(dir.path(), name, control), &["--check-config"]);
        assert_eq!(out.status.code(), Some(78), "{name}");
        let line = one_line(&out.stderr);
        assert!(
            line.contains("control.plant_num/plant_den") && line.contains(want),
            "{name}: {line}"
        );
    }
}

#[test]
fn control_anti_windup_is_read_printed_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let out = imcd(
        &config(dir.path(), "model.toml", "anti_windup = \"model\""),
        &["--check-config"],
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("anti_windup = \"model\""));
    let out = imcd(&config(dir.path(), "default.toml", ""), &["--check-config"]);
    assert!(text(&out.stdout).contains("anti_windup = \"conditioned\""));
    let out = imcd(
        &config(dir.path(), "bogus.toml", "anti_windup = \"hanus\""),
        &["--check-config"],
    );
    assert_eq!(out.status.code(), Some(78));
    let line = one_line(&out.stderr);
    assert!(
        line.contains("anti_windup") && line.contains("conditioned"),
        "{line}"
    );
    let out = imcctl(&["sim", "--anti-windup", "hanus"]);
    assert_eq!(out.status.code(), Some(2));
}

//! `imcctl tune` as a user runs it: the same output twice, a front whose points meet the
//! constraints when `imcctl design` recomputes them, a front that is non-dominated, and
//! one-line errors with exit 2.

use std::process::{Command, Output};

use serde_json::Value;

fn imcctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .args(args)
        .output()
        .expect("imcctl runs")
}

/// A small grid (debug builds are slow): 4 lambdas over 0.5..4 s, Q_D orders 2 and 4.
const SMALL: &[&str] = &[
    "tune",
    "--grid-points",
    "4",
    "--lambda-min",
    "0.5",
    "--lambda-max",
    "4",
    "--qd-orders",
    "2 4",
];

fn tune_json(extra: &[&str]) -> (Value, Output) {
    let args: Vec<&str> = SMALL
        .iter()
        .chain(extra)
        .chain(&["--json"])
        .copied()
        .collect();
    let out = imcctl(&args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (serde_json::from_slice(&out.stdout).unwrap(), out)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn flags(p: &Value) -> Vec<String> {
    let mut v = vec![
        "--lambda".to_string(),
        f(&p["lambda_s"]).to_string(),
        "--lambda-d".into(),
        f(&p["lambda_d_s"]).to_string(),
        "--cancel".into(),
        p["cancel"].as_str().unwrap().to_string(),
    ];
    if let Some(n) = p["qd_order"].as_u64() {
        v.extend(["--qd-order".into(), n.to_string()]);
    }
    v
}

#[test]
fn the_same_run_prints_the_same_output_twice() {
    let (_, a) = tune_json(&[]);
    let (_, b) = tune_json(&[]);
    assert_eq!(a.stdout, b.stdout);
    let args: Vec<&str> = SMALL.to_vec();
    let (c, d) = (imcctl(&args), imcctl(&args));
    assert_eq!(c.status.code(), Some(0));
    assert_eq!(c.stdout, d.stdout);
    let text = String::from_utf8_lossy(&c.stdout);
    assert!(
        text.contains("pick (load-iae): --structure 2dof --lambda"),
        "{text}"
    );
}

#[test]
fn every_front_point_meets_the_constraints_as_imcctl_design_recomputes_it() {
    let (r, _) = tune_json(&[]);
    let front = r["front"].as_array().unwrap();
    assert!(front.len() >= 2, "{front:?}");
    let c = &r["constraints"];
    let (max_noise, min_pm, min_gm) = (
        f(&c["max_noise_amplification"]),
        f(&c["min_phase_margin_deg"]),
        f(&c["min_gain_margin_db"]),
    );
    assert_eq!((max_noise, min_pm, min_gm), (20.0, 45.0, 6.0));
    // Every printed point meets the constraints by its own figures...
    for p in front {
        assert!(f(&p["noise_amplification"]) <= max_noise, "{p}");
        assert!(f(&p["phase_margin_deg"]) >= min_pm, "{p}");
        assert!(
            p["gain_margin_db"].as_f64().is_none_or(|gm| gm >= min_gm),
            "{p}"
        );
    }
    // ...and by `imcctl design`'s, recomputed for the two ends and the pick.
    let pick = r["pick"].as_u64().unwrap() as usize;
    let mut check: Vec<usize> = vec![0, pick, front.len() - 1];
    check.dedup();
    for &i in &check {
        let p = &front[i];
        let fl = flags(p);
        let mut args = vec!["design", "--json"];
        args.extend(fl.iter().map(String::as_str));
        let out = imcctl(&args);
        assert_eq!(out.status.code(), Some(0), "design {fl:?} is accepted");
        let d: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(d["validation"]["stable"], Value::Bool(true));
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + a.abs());
        let na = f(&d["noise_amplification"]);
        assert!(close(na, f(&p["noise_amplification"])) && na <= max_noise);
        assert!(close(
            f(&d["validation"]["noise_gain_peak"]),
            f(&p["noise_gain_peak"])
        ));
        let sim = &d["simulation"];
        assert!(close(
            f(&sim["iae_after_disturbance"]),
            f(&p["iae_after_load"])
        ));
        assert!(close(f(&sim["u_peak"]), f(&p["u_peak"])));
        assert_eq!(sim["recovery_time_s"], p["recovery_time_s"]);
        let m = &d["validation"]["margins"];
        let pm = f(&m["phase_margin_deg"]);
        assert!(close(pm, f(&p["phase_margin_deg"])) && pm >= min_pm, "{pm}");
        match m["gain_margin_db"].as_f64() {
            None => assert!(p["gain_margin_db"].is_null()),
            Some(gm) => assert!(close(gm, f(&p["gain_margin_db"])) && gm >= min_gm, "{gm}"),
        }
    }
}

#[test]
fn the_front_is_non_dominated_and_dominates_every_other_feasible_point() {
    let (r, _) = tune_json(&[]);
    let pt = |p: &Value| (f(&p["noise_gain_peak"]), f(&p["iae_after_load"]));
    let front: Vec<(f64, f64)> = r["front"].as_array().unwrap().iter().map(pt).collect();
    let beats = |a: (f64, f64), b: (f64, f64)| a.0 <= b.0 && a.1 <= b.1 && a != b;
    for &a in &front {
        for &b in &front {
            assert!(!beats(a, b), "{a:?} beats {b:?} on the front");
        }
    }
    // Sorted by noise gain, so by falling IAE.
    assert!(front.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 > w[1].1));
    let feasible: Vec<(f64, f64)> = r["feasible"].as_array().unwrap().iter().map(pt).collect();
    assert!(feasible.len() > front.len());
    for &q in &feasible {
        assert!(
            front.contains(&q) || front.iter().any(|&a| beats(a, q)),
            "{q:?} is neither on the front nor beaten by it"
        );
    }
    // The pick is the front's lowest IAE.
    let pick = r["pick"].as_u64().unwrap() as usize;
    let lowest = front.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert_eq!(front[pick].1, lowest);
}

#[test]
fn robust_front_points_are_stable_over_the_set_as_imcctl_robust_says() {
    // One Q_D order and cancel keep the debug run short.
    let args = [
        "tune",
        "--grid-points",
        "3",
        "--lambda-min",
        "1",
        "--lambda-max",
        "4",
        "--qd-order",
        "2",
        "--cancel",
        "slowest",
        "--no-refine",
        "--robust",
        "--json",
    ];
    let out = imcctl(&args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let front = r["front"].as_array().unwrap();
    assert!(!front.is_empty());
    for p in front {
        assert!(f(&p["robust_spectral_radius"]) < 1.0);
        let fl = flags(p);
        let mut a = vec!["robust"];
        a.extend(fl.iter().map(String::as_str));
        let o = imcctl(&a);
        assert_eq!(o.status.code(), Some(0), "robust {fl:?}");
    }
}

#[test]
fn the_plot_is_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("front.png");
    let mut args: Vec<&str> = SMALL.to_vec();
    args.extend(["--no-refine", "--plot", png.to_str().unwrap()]);
    let out = imcctl(&args);
    assert_eq!(out.status.code(), Some(0));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

#[test]
fn constraints_nobody_meets_give_one_line_and_exit_2() {
    for extra in [
        ["--max-noise-amplification", "1.01"],
        ["--min-phase-margin", "179"],
    ] {
        let mut args: Vec<&str> = SMALL.to_vec();
        args.push("--no-refine");
        args.extend(extra);
        let out = imcctl(&args);
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains("no design meets the constraints"), "{err}");
    }
}

#[test]
fn bad_flags_give_one_line_and_exit_2() {
    for (args, what) in [
        (&["tune", "--objective", "fastest"][..], "fastest"),
        (
            &["tune", "--max-noise-amplification", "nan"],
            "noise amplification",
        ),
        (
            &["tune", "--max-noise-amplification", "-3"],
            "noise amplification",
        ),
        (&["tune", "--min-phase-margin", "200"], "phase margin"),
        (&["tune", "--min-gain-margin-db", "-1"], "gain margin"),
        (&["tune", "--grid-points", "0"], "grid points"),
        (
            &["tune", "--lambda-min", "3", "--lambda-max", "1"],
            "lambda range",
        ),
        (&["tune", "--qd-orders", "2 x"], "--qd-orders"),
        (&["tune", "--qd-orders", "0"], "Q_D orders"),
        (&["tune", "--plant-num", "1"], "--plant-den"),
        (&["tune", "--bogus"], "--bogus"),
    ] {
        let out = imcctl(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        // clap adds a usage hint after its one-line error; ours print exactly one line.
        let ours = !lines[0].starts_with("error:");
        assert!(
            lines[0].contains(what) && (!ours || lines.len() == 1),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

//! `imcctl` as a user runs it: the acceptance commands of the control-core issue.

use std::process::Command;

fn imcctl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .args(args)
        .output()
        .expect("imcctl runs")
}

#[test]
fn sim_writes_the_csv_for_1dof_and_2dof() {
    let dir = tempfile::tempdir().unwrap();
    for st in ["1dof", "2dof"] {
        let csv = dir.path().join(format!("{st}.csv"));
        let out = imcctl(&[
            "sim",
            "--plant",
            "full",
            "--model",
            "listing",
            "--structure",
            st,
            "--lambda",
            "0.9",
            "--disturbance",
            "input",
            "--csv",
            csv.to_str().unwrap(),
        ]);
        let text = std::fs::read_to_string(&csv).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t,r,y,u,d"));
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
            .collect();
        // 90 s at 100 Hz, both ends included (unless it diverged and stopped early).
        let stdout = String::from_utf8_lossy(&out.stdout);
        if out.status.code() == Some(0) {
            assert_eq!(rows.len(), 9001, "{stdout}");
            // The disturbance column steps to 1 at 45 s.
            assert_eq!(rows[4499][4], 0.0);
            assert_eq!(rows[4500][4], 1.0);
            assert!(stdout.contains("IAE"), "{stdout}");
        } else {
            assert_eq!(out.status.code(), Some(2), "{stdout}");
            assert!(stdout.contains("DIVERGED"));
        }
        assert!(rows.iter().all(|r| r.len() == 5));
    }
}

#[test]
fn design_reports_stability_with_the_full_plant() {
    // The thesis's 2-DOF design is unstable with the full plant: the verdict must be
    // impossible to miss (text, JSON and exit status).
    let out = imcctl(&["design", "--preset", "thesis-2dof"]);
    assert_eq!(out.status.code(), Some(2));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("UNSTABLE with the full plant"), "{text}");
    let out = imcctl(&["design", "--preset", "thesis-2dof", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["validation"]["stable"], serde_json::Value::Bool(false));
    let out = imcctl(&["design", "--preset", "recommended", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["validation"]["stable"], serde_json::Value::Bool(true));
    assert!(v["noise_amplification"].as_f64().unwrap() < 20.0);
}

#[test]
fn bad_arguments_give_one_line_errors() {
    for args in [
        vec!["design", "--lambda", "-1"],
        vec!["design", "--model", "fulll"],
        vec!["sim", "--duration", "0"],
        vec!["sim", "--u-min", "2", "--u-max", "1"],
        vec!["design", "--config", "/nonexistent/imcd.toml"],
        vec!["plot", "/nonexistent.csv"],
    ] {
        let out = imcctl(&args);
        assert_ne!(out.status.code(), Some(0), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert!(!lines.is_empty(), "{args:?}");
        // clap adds a usage hint after its one-line error; ours print exactly one line.
        assert!(
            lines[0].starts_with("imcctl: ") || lines[0].starts_with("error: "),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn plot_draws_fig_4_2_from_two_sims() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("one.csv");
    let b = dir.path().join("two.csv");
    let png = dir.path().join("fig.png");
    assert!(imcctl(&[
        "sim",
        "--preset",
        "recommended",
        "--structure",
        "1dof",
        "--csv",
        a.to_str().unwrap()
    ])
    .status
    .success());
    assert!(imcctl(&[
        "sim",
        "--preset",
        "recommended",
        "--csv",
        b.to_str().unwrap()
    ])
    .status
    .success());
    let out = imcctl(&[
        "plot",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--label",
        "1-DOF",
        "--label",
        "2-DOF",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

#[test]
fn config_file_control_section_is_a_design() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("imcd.toml");
    std::fs::write(&cfg, "[bus]\ninterface = 'vcan0'\n[control]\nmodel = 'listing'\nstructure = '1dof'\nlambda = 0.9\nallow_unstable = false\n").unwrap();
    let out = imcctl(&["design", "--config", cfg.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["spec"]["model"], "listing");
    // As the daemon reads it: the preset fills the keys left out, "auto" leaves the Q_D order
    // to the design, and the sample rate is loop.rate_hz.
    std::fs::write(
        &cfg,
        "[loop]\nrate_hz = 200\n[control]\npreset = 'thesis-1dof'\nqd_order = 'auto'\n",
    )
    .unwrap();
    let out = imcctl(&["design", "--config", cfg.to_str().unwrap(), "--json"]);
    let from_file: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let out = imcctl(&[
        "design",
        "--preset",
        "thesis-1dof",
        "--rate",
        "200",
        "--json",
    ]);
    let from_flags: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(from_file["spec"], from_flags["spec"]);
    assert_eq!(from_file["spec"]["qd_order"], serde_json::Value::Null);
    std::fs::write(&cfg, "[control]\nlamda = 0.9\n").unwrap();
    let out = imcctl(&["design", "--config", cfg.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("lamda"));
}

#[test]
fn fig42_is_one_command() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("fig42.png");
    let out = imcctl(&[
        "fig42",
        "--preset",
        "recommended",
        "--duration",
        "120",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("1-DOF: IAE") && text.contains("2-DOF: IAE"),
        "{text}"
    );
    // 1-DOF with the full model rings with eq 4.9's nearly undamped pair for minutes after
    // the load; 2-DOF recovers within the run.
    assert!(
        text.lines()
            .any(|l| l.starts_with("1-DOF") && l.contains("not within the run")),
        "{text}"
    );
    assert!(
        text.lines().any(|l| l.starts_with("2-DOF")
            && l.contains("recovery (2 %) ")
            && !l.contains("not within the run")),
        "{text}"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}

/// `imcctl` with its data segment (heap) limited to `mib` MiB, so a run that keeps its
/// samples in memory fails instead of taking the machine's memory.
fn imcctl_limited(args: &[&str], mib: u64) -> std::process::Output {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_imcctl"));
    cmd.args(args);
    let limit = libc::rlimit {
        rlim_cur: mib << 20,
        rlim_max: mib << 20,
    };
    // SAFETY: setrlimit is async-signal-safe, and it is all the closure does.
    unsafe {
        cmd.pre_exec(move || {
            if libc::setrlimit(libc::RLIMIT_DATA, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.output().expect("imcctl runs")
}

#[test]
fn a_long_sim_streams_in_bounded_memory() {
    // 500001 samples: kept in memory, t,r,y,u,d alone need 20 MB, above the 16 MiB limit.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("long.csv");
    let short = String::from_utf8_lossy(&imcctl(&["sim"]).stdout).into_owned();
    let disturbance = short
        .lines()
        .find(|l| l.starts_with("disturbance:"))
        .unwrap_or_else(|| panic!("{short}"))
        .to_string();
    for extra in [&[][..], &["--csv", csv.to_str().unwrap()][..]] {
        let mut args = vec!["sim", "--duration", "5000"];
        args.extend_from_slice(extra);
        let out = imcctl_limited(&args, 16);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{extra:?}: {stderr}");
        let stdout = String::from_utf8_lossy(&out.stdout);
        // The disturbance at 45 s, its peak, recovery and IAE after it are those of the 90 s
        // run up to the tail the longer run adds to the IAE (next to nothing): the recovery
        // part of the line is the same.
        let recovery = |l: &str| {
            l.split("recovery")
                .nth(1)
                .map(|r| r.split(',').next().unwrap_or("").to_string())
        };
        let long = stdout
            .lines()
            .find(|l| l.starts_with("disturbance:"))
            .unwrap_or("");
        assert!(
            recovery(long).is_some() && recovery(long) == recovery(&disturbance),
            "{stdout}\nvs 90 s: {disturbance}"
        );
        assert!(!stdout.contains("DIVERGED"), "{stdout}");
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 1 + 500_001);
    assert_eq!(text.lines().next(), Some("t,r,y,u,d"));
    assert!(text.lines().last().unwrap().starts_with("5000,1,"));
}

#[test]
fn absurd_sims_are_refused_in_one_line() {
    for args in [
        vec!["sim", "--duration", "1e9"],
        vec!["sim", "--duration", "1e7"],
        vec!["sim", "--rate", "1e9"],
        vec!["sim", "--duration", "1e300"],
        vec!["sim", "--delay-samples", "100000000000"],
    ] {
        let out = imcctl_limited(&args, 256);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].starts_with("imcctl: "), "{args:?}: {err}");
        assert!(
            lines[0].contains("above the limit") && lines[0].len() < 200,
            "{args:?}: {err}"
        );
        assert!(!err.contains("memory allocation") && !err.contains("backtrace"));
    }
    let out = imcctl(&["sim", "--help"]);
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(help.contains("at most 100000000"), "{help}");
}

#[test]
fn streamed_sim_figures_are_the_stored_ones_to_the_bit() {
    // `imcctl sim --json` of the implementation that kept every sample (commit 165ad04),
    // pinned: streaming changes no figure, not even in the last digit.
    let cases: [(&[&str], &str); 3] = [
        (
            // The recommended design until the tuner's pick replaced it (same figures).
            &[
                "--preset",
                "recommended",
                "--lambda",
                "1.5",
                "--lambda-d",
                "1.5",
                "--cancel",
                "slowest",
                "--qd-order",
                "auto",
            ],
            r#"{
  "iae": 10.403611302127663,
  "ise": 9.142441783472202,
  "overshoot_pct": 0.012065503332880922,
  "settling_time_s": 8.77,
  "disturbance_peak_mps": 1.3585552170346853,
  "recovery_time_s": 14.269999999999996,
  "iae_after_disturbance": 7.402011329915847,
  "u_peak": 0.778205510672286,
  "diverged_at_s": null
}"#,
        ),
        (
            &["--preset", "thesis-2dof"],
            r#"{
  "iae": 1803648.5239192373,
  "ise": 801791608584.2606,
  "overshoot_pct": 102543560.94209482,
  "settling_time_s": null,
  "disturbance_peak_mps": 0.0,
  "recovery_time_s": 0.0,
  "iae_after_disturbance": 0.0,
  "u_peak": 47314536.59729903,
  "diverged_at_s": 33.76
}"#,
        ),
        (
            &[
                "--preset",
                "thesis-1dof",
                "--disturbance",
                "output",
                "--u-max",
                "0.5",
                "--delay-samples",
                "2",
                // The figures below were recorded with the model anti-windup, the default
                // until the conditioned one replaced it (which gives IAE 19.38 m here).
                "--anti-windup",
                "model",
            ],
            r#"{
  "iae": 20.514683772650596,
  "ise": 35.91377116771195,
  "overshoot_pct": 2.8092919596502286,
  "settling_time_s": null,
  "disturbance_peak_mps": 2.6987453129069916,
  "recovery_time_s": 11.240000000000002,
  "iae_after_disturbance": 15.961509859647398,
  "u_peak": 76.47581096959054,
  "diverged_at_s": null
}"#,
        ),
    ];
    for (flags, want) in cases {
        let mut args = vec!["sim", "--json"];
        args.extend_from_slice(flags);
        let out = imcctl(&args);
        assert_eq!(
            String::from_utf8_lossy(&out.stdout).trim(),
            want,
            "{flags:?}"
        );
    }
}

/// `imcctl fault-check` on two runs recorded by `scripts/faults --quick` in the VM: all inputs
/// stopped at 3 s (timer trigger: safe 45.2 ms after the first missing frame), and
/// VEHICLE_DYNAMICS stopped while WHEEL_SPEEDS continued (frame trigger: no safe command until
/// the frames came back, 1000.1 ms).
#[test]
fn fault_check_judges_recorded_fault_runs() {
    let logs = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/logs/");
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc");
    let common = [
        "--dbc",
        dbc,
        "--from-plant",
        "3.0",
        "--engage-plant",
        "6.5",
        "--bound-ms",
        "80",
        "--expect-bits",
        "STALE_INPUT",
    ];
    let run = |log: &str, name: &str, mode: &str| {
        let path = format!("{logs}{log}");
        let mut args = vec!["fault-check", path.as_str(), "--name", name, "--mode", mode];
        args.extend(common);
        imcctl(&args)
    };
    let out = run("fault-stop-all-timer.log", "stop-all", "timer");
    assert_eq!(out.status.code(), Some(0), "{out:?}");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "| stop-all | timer | 80 | 45.2 | STALE_INPUT | fresh request needed | PASS |  |"
    );
    let out = run("fault-stop-vd-frame.log", "stop-vehicle-dynamics", "frame");
    assert_eq!(out.status.code(), Some(3), "{out:?}");
    let row = String::from_utf8_lossy(&out.stdout);
    assert!(
        row.contains("| 1000.1 |") && row.contains("| FAIL | 1000.1 ms > bound 80.0 ms"),
        "{row}"
    );
}

#[test]
fn fault_check_refuses_bad_arguments_in_one_line() {
    let log = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/logs/fault-stop-all-timer.log"
    );
    for (extra, what) in [
        (vec!["--from", "1.x"], "not a time in seconds"),
        (vec!["--from", "1", "--onset", "later"], "--onset \"later\""),
        (
            vec!["--from", "1", "--expect-bits", "STALE"],
            "unknown fault bit",
        ),
        (vec![], "give --from or --from-plant"),
    ] {
        let mut args = vec!["fault-check", log, "--bound-ms", "80"];
        args.extend(extra);
        let out = imcctl(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(what) && err.lines().count() == 1,
            "{args:?}: {err}"
        );
    }
    let out = imcctl(&[
        "fault-check",
        "/no/such.log",
        "--bound-ms",
        "80",
        "--from",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("opening /no/such.log"));
}

/// `imcctl sim`'s trace as rows of numbers.
fn sim_rows(args: &[&str]) -> (Vec<Vec<f64>>, String) {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("sim.csv");
    let mut all = vec!["sim"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--csv", csv.to_str().unwrap()]);
    let out = imcctl(&all);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{stdout}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    (rows, stdout)
}

#[test]
fn sim_shapes_the_set_point_when_asked() {
    let common = [
        "--setpoint",
        "5",
        "--disturbance",
        "none",
        "--duration",
        "20",
    ];
    let (step, _) = sim_rows(&[&common[..], &["--setpoint-profile", "step"]].concat());
    assert_eq!(step[0][1], 5.0, "a step is at the set point at once");
    let (shaped, stdout) = sim_rows(&[&common[..], &["--setpoint-profile", "shaped"]].concat());
    assert!(stdout.contains("shaped profile"), "{stdout}");
    // Default limits 2 m/s^2 and 2.5 m/s^3: the reference arrives at 5/2 + 2/2.5 = 3.3 s
    // (sample k holds the profile at (k + 1) periods) and stays exactly on the set point.
    let ts = 0.01;
    let arrive = shaped.iter().position(|r| r[1] == 5.0).unwrap();
    assert!(
        ((arrive + 1) as f64 * ts - 3.3).abs() < 1.5 * ts,
        "{arrive}"
    );
    assert!(shaped[arrive..].iter().all(|r| r[1] == 5.0));
    assert!(shaped[0][1] > 0.0 && shaped[0][1] < 1e-3, "starts at rest");
    for w in shaped.windows(2) {
        let rate = (w[1][1] - w[0][1]) / ts;
        assert!((0.0..=2.0 + 1e-9).contains(&rate), "reference rate {rate}");
    }
    let out = imcctl(&["sim", "--setpoint-profile", "smooth"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown set-point profile 'smooth'"), "{err}");
    let out = imcctl(&["sim", "--setpoint-profile", "shaped", "--jerk-max", "0"]);
    assert_eq!(out.status.code(), Some(2), "bad input");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("--jerk-max must be above 0"), "{err}");
}

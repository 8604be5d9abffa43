//! Validation judges the loop that runs: the Tustin controller at the loop rate, the ZOH plant
//! and a sample of transport delay, and the thesis's noise limit. `imcd --check-config`, `imcd`
//! itself and `imcctl design` refuse what that loop cannot run, and `imcctl sim` agrees.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const DBC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc");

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

fn imcctl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_imcctl"))
        .args(args)
        .output()
        .expect("imcctl runs")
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

#[test]
fn check_config_and_start_refuse_a_design_unstable_at_the_loop_rate() {
    // lambda = lambda_d = 5 ms at 100 Hz: the continuous loop is stable, the one that runs
    // diverges at once.
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "fast.toml", "lambda = 0.005\nlambda_d = 0.005");
    for args in [&["--check-config"][..], &[][..]] {
        let out = imcd(&cfg, args);
        assert_eq!(
            out.status.code(),
            Some(78),
            "{args:?}: {}",
            text(&out.stderr)
        );
        let line = one_line(&out.stderr);
        assert!(
            line.contains("UNSTABLE") && line.contains("spectral radius"),
            "{line}"
        );
        assert!(line.contains("allow_unstable"), "{line}");
    }
    // Allowing the instability does not allow its noise amplification (258331 here).
    let cfg = config(
        dir.path(),
        "fast-unstable-allowed.toml",
        "lambda = 0.005\nlambda_d = 0.005\nallow_unstable = true",
    );
    let out = imcd(&cfg, &["--check-config"]);
    assert_eq!(out.status.code(), Some(78), "{}", text(&out.stderr));
    let line = one_line(&out.stderr);
    assert!(
        line.contains("noise amplification") && line.contains("allow_high_noise"),
        "{line}"
    );
    // Bench experiments may still run it, and the report says so.
    let cfg = config(
        dir.path(),
        "fast-allowed.toml",
        "lambda = 0.005\nlambda_d = 0.005\nallow_unstable = true\nallow_high_noise = true",
    );
    let out = imcd(&cfg, &["--check-config"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let printed = text(&out.stdout);
    assert!(printed.contains("WARNING: UNSTABLE design"), "{printed}");
    assert!(printed.contains("spectral radius"), "{printed}");
}

#[test]
fn imcctl_design_refuses_it_with_exit_2_and_the_reason() {
    let out = imcctl(&["design", "--lambda", "0.005", "--lambda-d", "0.005"]);
    assert_eq!(out.status.code(), Some(2));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains(
            "== validation: UNSTABLE with the full plant in the loop as the daemon runs it"
        ),
        "{stdout}"
    );
    let line = one_line(&out.stderr);
    assert!(
        line.starts_with("imcctl: design refused: UNSTABLE"),
        "{line}"
    );
    let out = imcctl(&[
        "design",
        "--lambda",
        "0.005",
        "--lambda-d",
        "0.005",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let val = &v["validation"];
    assert_eq!(val["stable"], false);
    assert_eq!(val["continuous_stable"], true);
    assert!(val["discrete"]["spectral_radius"].as_f64().unwrap() > 1.0);
    assert_eq!(val["discrete"]["delay_samples"], 1);
}

/// (flags, whether the daemon may run it). The sim of a refused-as-unstable design diverges,
/// the sim of an accepted one does not, with the daemon's one-sample delay and without.
#[test]
fn the_discrete_verdict_agrees_with_imcctl_sim() {
    let cases: [(&[&str], bool); 6] = [
        (&["--preset", "recommended"], true),
        (&["--preset", "recommended", "--rate", "200"], true),
        (&["--preset", "thesis-1dof"], true),
        (&["--preset", "thesis-2dof"], false),
        (&["--lambda", "0.005", "--lambda-d", "0.005"], false),
        (&["--lambda", "1e-9", "--lambda-d", "1e-9"], false),
    ];
    for (flags, stable) in cases {
        let mut args = vec!["design", "--json"];
        args.extend_from_slice(flags);
        let out = imcctl(&args);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{flags:?}: {e}: {}", text(&out.stderr)));
        assert_eq!(v["validation"]["stable"], stable, "{flags:?}");
        assert_eq!(
            out.status.code(),
            Some(if stable { 0 } else { 2 }),
            "{flags:?}"
        );
        for delay in ["0", "1"] {
            let mut args = vec!["sim", "--delay-samples", delay];
            args.extend_from_slice(flags);
            let out = imcctl(&args);
            let stdout = text(&out.stdout);
            assert_eq!(
                stdout.contains("DIVERGED"),
                !stable,
                "{flags:?} delay {delay}: {stdout}"
            );
            assert_eq!(out.status.code(), Some(if stable { 0 } else { 2 }));
        }
    }
}

#[test]
fn noise_above_the_thesis_limit_is_refused_unless_allowed() {
    // Full model, 2-DOF, cancel slowest, lambda = 1.5 s, lambda_d = 0.2 s: stable as it runs,
    // noise amplification 38.6 > 20.
    const NOISY: &str = "lambda = 1.5\ncancel = \"slowest\"\nqd_order = \"auto\"\nlambda_d = 0.2";
    const NOISY_FLAGS: [&str; 6] = [
        "--lambda",
        "1.5",
        "--cancel",
        "slowest",
        "--lambda-d",
        "0.2",
    ];
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "noisy.toml", NOISY);
    let out = imcd(&cfg, &["--check-config"]);
    assert_eq!(out.status.code(), Some(78), "{}", text(&out.stderr));
    let line = one_line(&out.stderr);
    assert!(
        line.contains("noise amplification") && line.contains("limit of 20"),
        "{line}"
    );
    assert!(line.contains("control.allow_high_noise = true"), "{line}");
    let out = imcd(&cfg, &[]);
    assert_eq!(out.status.code(), Some(78), "{}", text(&out.stderr));

    let allowed = config(
        dir.path(),
        "noisy-allowed.toml",
        &format!("{NOISY}\nallow_high_noise = true"),
    );
    let out = imcd(&allowed, &["--check-config"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let printed = text(&out.stdout);
    assert!(printed.contains("allow_high_noise = true"), "{printed}");
    assert!(
        printed.contains("# WARNING: noise amplification 38."),
        "{printed}"
    );

    let out = imcctl(&[&["design"][..], &NOISY_FLAGS].concat());
    assert_eq!(out.status.code(), Some(2));
    let line = one_line(&out.stderr);
    assert!(line.contains("--allow-high-noise"), "{line}");
    let out = imcctl(&[&["design"][..], &NOISY_FLAGS, &["--allow-high-noise"]].concat());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    for (cfg, code) in [(&cfg, 2), (&allowed, 0)] {
        let out = imcctl(&["design", "--config", cfg.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(code), "{}", cfg.display());
    }
}

#[test]
fn the_shipped_config_and_the_recommended_preset_are_accepted() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("systemd/imcd.toml");
    let out = imcd(&shipped, &["--check-config"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let printed = text(&out.stdout);
    assert!(
        printed.contains(
            "# == validation: STABLE with the full plant in the loop as the daemon runs it"
        ),
        "{printed}"
    );
    assert!(!printed.contains("WARNING: noise"), "{printed}");
    let out = imcctl(&["design", "--preset", "recommended"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(out.stderr.is_empty(), "{}", text(&out.stderr));
}

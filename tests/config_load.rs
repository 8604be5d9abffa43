//! Loading through the library API: defaults, presets, precedence, the effort mapping.

use imcd::daemon::actuator::RequestMap;
use imcd::daemon::config::{load_from, Config, ConfigError, Overrides};
use imcd::imc::{Preset, Structure};
use std::path::PathBuf;

fn write(toml: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("imcd.toml");
    std::fs::write(&path, toml).unwrap();
    (dir, path)
}

fn load(toml: &str, env: &[(&str, &str)]) -> Result<Config, ConfigError> {
    let (_dir, path) = write(toml);
    let env = env.iter().map(|(k, v)| (k.to_string(), v.to_string()));
    load_from(&path, env, &Overrides::default())
}

#[test]
fn an_empty_file_is_the_defaults_with_the_recommended_design() {
    let c = load("", &[]).unwrap();
    let mut expected = Config::default();
    expected.control.design.rate_hz = expected.run_loop.rate_hz;
    assert_eq!(c, expected);
    assert_eq!(c.control.design, Preset::Recommended.spec());
    assert_eq!(c.run_loop.period_ns(), 10_000_000);
    assert!(!c.control.allow_unstable);
}

#[test]
fn a_preset_fills_the_keys_left_out_and_the_loop_rate_sets_the_sample_rate() {
    let c = load(
        "[loop]\nrate_hz = 50\n[control]\npreset = \"thesis-2dof\"\nlambda = 0.5\n",
        &[],
    )
    .unwrap();
    let thesis = Preset::Thesis2dof.spec();
    assert_eq!(c.control.design.structure, Structure::TwoDof);
    assert_eq!(c.control.design.lambda, 0.5);
    assert_eq!(c.control.design.lambda_d, thesis.lambda_d);
    assert_eq!(c.control.design.qd_rule, thesis.qd_rule);
    assert_eq!(c.control.design.rate_hz, 50.0);
}

#[test]
fn a_q_d_order_left_to_the_design_survives_printing_and_loading_again() {
    // thesis-1dof leaves qd_order to the design (numerator degree + 2); the default preset,
    // recommended, fixes it at 4. The printed config says "auto", or loading it again would
    // take 4 from the default preset.
    let c = load("[control]\npreset = \"thesis-1dof\"\n", &[]).unwrap();
    assert_eq!(c.control.design.qd_order, None);
    assert_ne!(Preset::Recommended.spec().qd_order, None);
    let printed = c.to_toml();
    assert!(printed.contains("qd_order = \"auto\""), "{printed}");
    assert_eq!(load(&printed, &[]).unwrap(), c);
    let c = load("[control]\nqd_order = \"auto\"\n", &[]).unwrap();
    assert_eq!(c.control.design.qd_order, None);
    let c = load("[control]\nqd_order = 3\n", &[]).unwrap();
    assert_eq!(c.control.design.qd_order, Some(3));
    let e = load("[control]\nqd_order = \"six\"\n", &[]).unwrap_err();
    assert!(
        e.to_string()
            .contains("'six': expected a whole number or \"auto\""),
        "{e}"
    );
}

#[test]
fn environment_overrides_the_file_and_unrelated_variables_are_ignored() {
    let c = load(
        "[bus]\ninterface = \"can0\"\n[loop]\nrate_hz = 100.0\n",
        &[
            ("IMCD_BUS__INTERFACE", "vcan0"),
            ("IMCD_LOOP__RATE_HZ", "250"),
            ("IMCD_LOOP__SCHED_FIFO_PRIORITY", "40"),
            ("IMCD_CONTROL__STRUCTURE", "1dof"),
            ("IMCD_BUS__MESSAGES__CRUISE", "\"ACC_CMD\""),
            ("PATH", "/usr/bin"),
            ("IMCDX_LOOP__RATE_HZ", "1"),
        ],
    )
    .unwrap();
    assert_eq!(c.bus.interface, "vcan0");
    assert_eq!(c.run_loop.rate_hz, 250.0);
    assert_eq!(c.run_loop.sched_fifo_priority, Some(40));
    assert_eq!(c.control.design.structure, Structure::OneDof);
    assert_eq!(c.control.design.rate_hz, 250.0);
    assert_eq!(c.bus.messages.cruise, "ACC_CMD");
}

#[test]
fn environment_values_are_typed_strictly() {
    // `yes` is neither a TOML boolean nor a number: a string, refused for a boolean.
    let e = load("", &[("IMCD_LOOP__MLOCKALL", "yes")])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("IMCD_LOOP__MLOCKALL") && e.contains("invalid type"),
        "{e}"
    );
    assert!(
        load("", &[("IMCD_LOOP__MLOCKALL", "true")])
            .unwrap()
            .run_loop
            .mlockall
    );
    // A number where a string is expected must be quoted.
    assert!(load("", &[("IMCD_BUS__INTERFACE", "123")]).is_err());
    assert_eq!(
        load("", &[("IMCD_BUS__INTERFACE", "\"123\"")])
            .unwrap()
            .bus
            .interface,
        "123"
    );
}

#[test]
fn the_command_line_overrides_everything() {
    let (_dir, path) = write("[bus]\ninterface = \"can0\"\n");
    let env = [("IMCD_BUS__INTERFACE".to_string(), "vcan0".to_string())];
    let overrides = Overrides {
        interface: Some("can1".into()),
        allow_unstable: true,
    };
    let c = load_from(&path, env, &overrides).unwrap();
    assert_eq!(c.bus.interface, "can1");
    assert!(c.control.allow_unstable);
}

#[test]
fn effort_maps_to_exclusive_throttle_or_brake_and_back() {
    let a = load(
        "[actuator]\nthrottle_pct_per_unit = 10.0\nbrake_pct_per_unit = 20.0\n",
        &[],
    )
    .unwrap()
    .actuator;
    let m = a.map();
    let r = m.request(2.0);
    assert_eq!((r.throttle_pct, r.brake_pct), (20.0, 0.0));
    let r = m.request(-1.5);
    assert_eq!((r.throttle_pct, r.brake_pct), (0.0, 30.0));
    assert_eq!(m.effort_of(m.request(-1.5)), -1.5);
    let r = m.request(f64::NAN);
    assert!(r.throttle_pct.is_nan() && r.brake_pct.is_nan());
}

#[test]
fn errors_are_typed_so_the_binary_can_map_them_to_exit_78() {
    assert!(matches!(
        load("[loop]\nrate_hz = 0.5\n", &[]),
        Err(ConfigError::Invalid { .. })
    ));
    assert!(matches!(
        load("[loop]\nx = 1\n", &[]),
        Err(ConfigError::File { line: 2, .. })
    ));
    assert!(matches!(
        load("", &[("IMCD_X", "1")]),
        Err(ConfigError::Env { .. })
    ));
}

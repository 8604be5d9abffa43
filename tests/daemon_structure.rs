//! The controller structure per engagement, over the in-memory bus (the rig of
//! `daemon_loop/harness.rs`): both structures are prepared at start; CRUISE_CMD.STRUCTURE of an
//! engage request chooses the one that runs, and IMCD_STATUS.ACTIVE_STRUCTURE reports it; a
//! request for a structure whose design was refused is refused (no engage, STRUCTURE_REFUSED in
//! FAULT_BITS); a STRUCTURE change while Active never switches the running controller.

#[allow(dead_code)] // the harness serves several test files
#[path = "daemon_loop/harness.rs"]
mod harness;

use harness::{Built, Rig, Tick, SHIPPED, V0_MPS};
use imcd::daemon::config::{load_from, Overrides};
use imcd::daemon::setup::{prepare, PrepareError};
use imcd::daemon::structures::StructureRefusal;
use imcd::imc::Structure;
use imcd::safety::{FaultBits, State};

/// The shipped `[control]` turned into the thesis's 1-DOF design (listing model, lambda 0.9,
/// lambda_d 0.26, Q_D by eq 3.2 cancelling every pole): its 2-DOF twin is UNSTABLE with the
/// full plant in the loop (discrete spectral radius 1.0049, `imcctl design --preset thesis-1dof
/// --structure 2dof`), so only 1-DOF can be engaged.
const TWO_DOF_UNSTABLE: [(&str, &str); 7] = [
    ("IMCD_CONTROL__MODEL", "listing"),
    ("IMCD_CONTROL__STRUCTURE", "1dof"),
    ("IMCD_CONTROL__LAMBDA", "0.9"),
    ("IMCD_CONTROL__LAMBDA_D", "0.26"),
    ("IMCD_CONTROL__QD_RULE", "eq3.2"),
    ("IMCD_CONTROL__CANCEL", "all"),
    ("IMCD_CONTROL__QD_ORDER", "auto"),
];

/// A rig armed in Standby with the plant at rest at V0.
fn armed(b: &Built) -> Rig {
    let mut rig = Rig::new(b);
    let ticks = rig.run(20);
    assert_eq!(ticks.last().unwrap().out.safety.state, State::Standby);
    rig
}

/// The first status frame at or after step `k`.
fn status_from(ticks: &[Tick], k: u64) -> harness::Status {
    ticks
        .iter()
        .filter(|t| t.k >= k)
        .find_map(|t| t.status)
        .expect("a status frame follows")
}

/// Engages with `structure` (CRUISE_CMD.STRUCTURE) at V0 + 1 m/s, runs 2 s, then 8 s with the
/// measured speed 0.5 m/s low (a load the two structures reject differently): the ticks.
fn engage_with(b: &Built, structure: f64) -> Vec<Tick> {
    let mut rig = armed(b);
    rig.driver.structure = structure;
    let mut ticks = rig.press_engage(V0_MPS + 1.0);
    assert_eq!(ticks.last().unwrap().out.safety.state, State::Active);
    ticks.extend(rig.run(200));
    rig.sensors.speed_offset_mps = -0.5;
    ticks.extend(rig.run(800));
    assert!(ticks.iter().skip(1).all(|t| t.cmd.active), "stays Active");
    ticks
}

fn commands(ticks: &[Tick]) -> Vec<(f64, f64)> {
    ticks
        .iter()
        .map(|t| (t.cmd.throttle_pct, t.cmd.brake_pct))
        .collect()
}

#[test]
fn the_shipped_config_prepares_both_structures() {
    let b = Built::load(SHIPPED);
    let set = &b.prepared.structures;
    assert_eq!(set.configured(), Structure::TwoDof);
    assert!(set.all_available());
    for s in [Structure::OneDof, Structure::TwoDof] {
        let d = set.get(s).unwrap_or_else(|e| panic!("{s}: {e}"));
        assert_eq!(d.design.spec.structure, s);
        assert!(d.report.validation.stable, "{s}");
    }
    assert!(set.summary().contains("2dof (control.structure) and 1dof"));
}

#[test]
fn each_engage_runs_the_structure_it_names_and_the_status_reports_it() {
    let two = Built::load(SHIPPED);
    let one_configured = Built::load_with_env(SHIPPED, &[("IMCD_CONTROL__STRUCTURE", "1dof")]);
    let by_1dof = engage_with(&two, 0.0);
    let by_2dof = engage_with(&two, 1.0);
    for (ticks, code) in [(&by_1dof, 1), (&by_2dof, 2)] {
        let engaged_k = ticks[0].k;
        assert_eq!(status_from(ticks, engaged_k).active_structure, code);
        assert!(ticks
            .iter()
            .filter_map(|t| t.status)
            .all(|s| s.active_structure == code && s.fault_bits == 0));
    }
    // The commands are the requested structure's controller's: a daemon configured for 1-DOF
    // sends the same frames, a 2-DOF engagement different ones.
    assert_eq!(
        commands(&by_1dof),
        commands(&engage_with(&one_configured, 0.0))
    );
    let (a, b) = (commands(&by_1dof), commands(&by_2dof));
    let max_diff = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x.0 - y.0).abs().max((x.1 - y.1).abs()))
        .fold(0.0, f64::max);
    assert!(max_diff > 0.1, "1-DOF and 2-DOF differ ({max_diff} %)");

    // Before engaging and after a cancel: none.
    let mut rig = armed(&two);
    let idle = rig.run(20);
    assert!(idle
        .iter()
        .filter_map(|t| t.status)
        .all(|s| s.active_structure == 0));
    rig.driver.structure = 0.0;
    rig.press_engage(V0_MPS);
    rig.run(20);
    rig.driver.request = 2.0;
    let c = rig.step();
    assert_eq!(c.out.safety.state, State::Standby);
    let after = rig.run(20);
    assert_eq!(status_from(&after, c.k).active_structure, 0);
}

#[test]
fn a_structure_change_while_active_is_ignored_until_the_next_engagement() {
    let b = Built::load(SHIPPED);
    let mut rig = armed(&b);
    rig.driver.structure = 1.0;
    rig.press_engage(V0_MPS);
    rig.run(200);
    let mut same = Rig::new(&b);
    same.run(20);
    same.press_engage(V0_MPS);
    same.run(200);
    // A set-speed press naming 1-DOF while 2-DOF runs: the set speed changes, the controller
    // does not (the same commands as the press that named 2-DOF), no refusal.
    rig.driver.structure = 0.0;
    let changed = [rig.press_engage(V0_MPS + 1.0), rig.run(500)].concat();
    let kept = [same.press_engage(V0_MPS + 1.0), same.run(500)].concat();
    assert_eq!(commands(&changed), commands(&kept));
    assert!(changed.iter().all(|t| t.out.safety.state == State::Active));
    assert!(changed.iter().all(|t| t.out.structure_refused.is_none()));
    let statuses: Vec<_> = changed.iter().filter_map(|t| t.status).collect();
    assert!(statuses.iter().all(|s| s.active_structure == 2));
    assert!(
        statuses.last().unwrap().speed_error_mps.abs() < 0.5,
        "tracking the new set speed"
    );
    assert!(changed
        .iter()
        .any(|t| t.out.safety.set_speed_mps == Some(V0_MPS + 1.0)));
    // Cancel, then engage again: now the requested 1-DOF runs.
    rig.driver.request = 2.0;
    rig.step();
    rig.press_engage(V0_MPS + 1.0);
    let again = rig.run(20);
    assert_eq!(status_from(&again, again[0].k).active_structure, 1);
}

#[test]
fn a_request_for_an_unavailable_structure_is_refused_and_reported() {
    let b = Built::load_with_env(SHIPPED, &TWO_DOF_UNSTABLE);
    let set = &b.prepared.structures;
    assert_eq!(set.configured(), Structure::OneDof);
    assert!(!set.all_available());
    let why = set.get(Structure::TwoDof).unwrap_err();
    assert!(why.contains("UNSTABLE"), "{why}");
    assert!(
        set.summary().contains("2dof is UNAVAILABLE"),
        "{}",
        set.summary()
    );

    let mut rig = armed(&b);
    rig.driver.structure = 1.0;
    let press = rig.press_engage(V0_MPS + 1.0);
    let p = press.last().unwrap();
    assert_eq!(
        p.out.structure_refused,
        Some(StructureRefusal::Unavailable(Structure::TwoDof))
    );
    assert_eq!(p.out.safety.state, State::Standby, "no engage");
    assert_eq!(p.out.safety.refused, None, "the envelope never saw it");
    let after = [press.clone(), rig.run(100)].concat();
    assert!(after
        .iter()
        .all(|t| !t.cmd.active && t.cmd.throttle_pct == 0.0));
    assert!(after.iter().all(|t| t.out.safety.state == State::Standby));
    let s = status_from(&after, p.k);
    assert_eq!(s.state, State::Standby.code());
    assert_eq!(s.active_structure, 0);
    assert_eq!(s.fault_bits, FaultBits::STRUCTURE_REFUSED.bits());
    // Reported once, as an event: the status frames after the one that carried it are clean.
    let later: Vec<_> = after
        .iter()
        .filter(|t| t.k > p.k)
        .filter_map(|t| t.status)
        .collect();
    assert!(later.len() >= 5);
    assert!(later[1..].iter().all(|s| s.fault_bits == 0), "{later:?}");

    // The available structure engages at the next press.
    rig.driver.structure = 0.0;
    let ok = rig.press_engage(V0_MPS + 1.0);
    assert_eq!(ok.last().unwrap().out.safety.state, State::Active);
    let run = rig.run(20);
    assert_eq!(status_from(&run, run[0].k).active_structure, 1);
}

#[test]
fn a_refusal_from_fault_keeps_the_fault_latched() {
    let b = Built::load_with_env(SHIPPED, &TWO_DOF_UNSTABLE);
    let mut rig = armed(&b);
    rig.sensors.send_dynamics = false;
    let stale = rig.run(30);
    assert_eq!(stale.last().unwrap().out.safety.state, State::Fault);
    rig.sensors.send_dynamics = true;
    rig.run(30);
    rig.driver.structure = 1.0;
    let press = rig.press_engage(V0_MPS);
    let p = press.last().unwrap();
    assert!(p.out.structure_refused.is_some());
    assert_eq!(p.out.safety.state, State::Fault);
    rig.driver.structure = 0.0;
    let ok = rig.press_engage(V0_MPS);
    assert_eq!(ok.last().unwrap().out.safety.state, State::Active);
}

#[test]
fn the_configured_structure_must_be_valid_or_imcd_refuses_to_start() {
    let load = |env: &[(&str, &str)]| {
        load_from(
            std::path::Path::new(&harness::path(SHIPPED)),
            env.iter().map(|(k, v)| (k.to_string(), v.to_string())),
            &Overrides::default(),
        )
        .unwrap()
    };
    // The thesis's 1-DOF parameters with 2-DOF configured: the configured one is unstable.
    let mut env = TWO_DOF_UNSTABLE.to_vec();
    env[1] = ("IMCD_CONTROL__STRUCTURE", "2dof");
    let err = prepare(&load(&env)).unwrap_err();
    assert!(matches!(err, PrepareError::Unstable { .. }), "{err}");
    assert!(err.to_string().contains("refusing to start"), "{err}");
    // The same parameters with 1-DOF configured start (2-DOF unavailable).
    assert!(prepare(&load(&TWO_DOF_UNSTABLE)).is_ok());
}

#[test]
fn while_active_even_an_unavailable_structure_is_not_read_the_set_speed_changes() {
    let b = Built::load_with_env(SHIPPED, &TWO_DOF_UNSTABLE);
    let mut rig = armed(&b);
    rig.driver.structure = 0.0;
    rig.press_engage(V0_MPS);
    rig.run(50);
    rig.driver.structure = 1.0;
    let press = rig.press_engage(V0_MPS + 1.0);
    let p = press.last().unwrap();
    assert_eq!(p.out.structure_refused, None);
    assert_eq!(p.out.safety.state, State::Active);
    assert_eq!(p.out.safety.set_speed_mps, Some(V0_MPS + 1.0));
    let run = rig.run(20);
    let s = status_from(&run, run[0].k);
    assert_eq!((s.active_structure, s.fault_bits), (1, 0));
}

#[test]
fn check_config_reports_the_other_structure() {
    let run = |env: &[(&str, &str)]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_imcd"))
            .args(["--check-config", "--config", &harness::path(SHIPPED)])
            .env("IMCD_BUS__DBC_PATH", harness::path("dbc/imcd.dbc"))
            .envs(env.iter().copied())
            .output()
            .expect("imcd runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let both = run(&[]);
    assert!(
        both.contains(
            "# ---- structure 1dof (chosen per engagement by CRUISE_CMD.STRUCTURE): available ----"
        ),
        "{both}"
    );
    let one = run(&TWO_DOF_UNSTABLE);
    assert!(
        one.contains(
            "# ---- structure 2dof (chosen per engagement by CRUISE_CMD.STRUCTURE): UNAVAILABLE"
        ),
        "{one}"
    );
    assert!(one.contains("UNSTABLE with the full plant"), "{one}");
}

#[test]
fn without_a_structure_signal_every_engage_runs_the_configured_structure() {
    let text = std::fs::read_to_string(harness::path("dbc/imcd.dbc")).unwrap();
    let lines: Vec<&str> = text
        .lines()
        // CRUISE_CMD's (272) comment and value table, and its SG_ line.
        .filter(|l| {
            let of_cruise = l.contains(" 272 STRUCTURE ") || l.starts_with(" SG_ STRUCTURE ");
            !of_cruise
        })
        .collect();
    assert_eq!(
        text.lines().count() - lines.len(),
        3,
        "SG_, CM_ and VAL_ of STRUCTURE"
    );
    let dbc = imcd::can::Dbc::parse(&lines.join("\n")).unwrap();
    for (env, code) in [
        (&[("IMCD_CONTROL__STRUCTURE", "1dof")][..], 1),
        (&[][..], 2),
    ] {
        let b = Built::load_with_dbc(SHIPPED, env, dbc.clone());
        assert!(!b.lp.inputs().has_structure());
        let mut rig = armed(&b);
        rig.press_engage(V0_MPS + 1.0);
        let run = rig.run(20);
        assert_eq!(status_from(&run, run[0].k).active_structure, code);
    }
}

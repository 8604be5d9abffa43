//! `imcctl monitor vcan0 --once` against a running imcd: first alone (its status shows, the
//! consumed messages were never seen), then with imcd-plant closing the loop (engaged, every
//! consumed message valid). The release binaries, as in closed_loop.rs: the VM's emulated CPU
//! is too slow for debug builds at 100 Hz.
//!
//! The monitor judges staleness as the bus layer does with the DBC defaults (3 cycle times,
//! 30 ms at 100 Hz), and the VM stalls processes for up to ~160 ms (measured, closed_loop.rs).
//! So one snapshot may catch a stalled sender and show a message stale; the test takes
//! snapshots until one shows every consumed message valid in the active state, within 60 s,
//! and fails with all snapshots printed otherwise.

use super::support::{imcd_on_vcan0, release, Kill};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn monitor_once(timeout_s: &str) -> Output {
    Command::new(release("imcctl"))
        .args(["monitor", "vcan0", "--once", "--timeout", timeout_s])
        .args(["--dbc", &format!("{ROOT}/dbc/imcd.dbc")])
        .output()
        .expect("run imcctl monitor")
}

/// The snapshot's line for `message`, split into (age, valid, last).
fn row<'a>(text: &'a str, message: &str) -> Option<Vec<&'a str>> {
    text.lines()
        .find(|l| l.split_whitespace().next() == Some(message))
        .map(|l| l.split_whitespace().skip(1).collect())
}

#[test]
fn monitor_once_shows_imcd_state_and_valid_inputs_on_vcan0() {
    let _guard = super::support::serial();
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::write(
        &scenario,
        "duration_s = 120.0\nv0_mps = 20.0\n[plant]\nmode = \"linear\"\n\
         [[driver]]\naction = \"engage\"\nat_s = 1.0\n\
         [timing]\nactuator_timeout_ms = 500.0\n",
    )
    .unwrap();
    let _imcd = Kill(
        imcd_on_vcan0(release("imcd"))
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn imcd"),
    );

    // imcd alone: its status arrives, no input does; --once waits out its timeout and still
    // prints (something arrived), exit 0.
    let t0 = Instant::now();
    let alone = loop {
        let out = monitor_once("3");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        if out.status.success() && text.starts_with("state ") {
            break text;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no imcd status within 60 s: {} {}{}",
            out.status,
            text,
            String::from_utf8_lossy(&out.stderr)
        );
    };
    assert!(alone.starts_with("state        off "), "{alone}");
    for m in ["CRUISE_CMD", "WHEEL_SPEEDS", "VEHICLE_DYNAMICS"] {
        assert_eq!(
            row(&alone, m).map(|r| r.join(" ")),
            Some("- no never seen".to_string()),
            "{alone}"
        );
    }

    let _plant = Kill(
        Command::new(release("imcd-plant"))
            .args(["--scenario", scenario.to_str().unwrap()])
            .args(["--interface", "vcan0"])
            .args(["--dbc", &format!("{ROOT}/dbc/imcd.dbc")])
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn imcd-plant"),
    );
    let t0 = Instant::now();
    let mut snapshots = Vec::new();
    loop {
        let out = monitor_once("10");
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "imcctl monitor: {} {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        let all_valid = ["CRUISE_CMD", "WHEEL_SPEEDS", "VEHICLE_DYNAMICS"]
            .iter()
            .all(|m| row(&text, m).is_some_and(|r| r.get(2) == Some(&"yes")));
        if all_valid && text.starts_with("state        active ") {
            assert!(text.contains("\nfaults       none\n"), "{text}");
            assert!(!text.contains("\nset speed    -\n"), "{text}");
            assert!(!text.contains("\nspeed        -\n"), "{text}");
            assert!(text.contains("\ncommand      "), "{text}");
            eprintln!("{text}");
            break;
        }
        snapshots.push(text);
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no snapshot with imcd active and every input valid within 60 s:\n{}",
            snapshots.join("\n")
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

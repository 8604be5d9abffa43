//! `imcd-plant` on a real SocketCAN interface (vcan0), closing the loop with a test node that
//! plays imcd. Part of the vcan suite (feature `vcan-tests`, like `tests/vcan`):
//!
//! ```sh
//! CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$PWD/scripts/vcan-vm --" \
//!     cargo test --features vcan-tests --test vcan plant
//! ```
//!
//! Without a vcan0 it fails and says why (never a silent skip).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::plant_support::*;
use imcd::can::socketcan::{SocketCanBus, SocketCanConfig};
use imcd::can::{Bus, BusEvent, BusRx, BusTx};

#[test]
fn plant_closes_the_loop_on_vcan0() {
    // The suite shares vcan0: hold its lock (and check its preconditions) like every test.
    let _guard = super::support::serial();
    let bus = SocketCanBus::open(SocketCanConfig::new("vcan0")).unwrap_or_else(|e| {
        panic!("the vcan suite needs vcan0 (scripts/vcan-vm provides it): {e}")
    });
    let (tx, mut rx) = bus.split();
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("s.toml");
    std::fs::write(
        &scen,
        "duration_s = 3.0\n[[driver]]\naction = \"engage\"\nat_s = 0.5\n",
    )
    .unwrap();
    let csv = dir.path().join("log.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_imcd-plant"))
        .args(["--scenario", scen.to_str().unwrap(), "--interface", "vcan0"])
        .args(["--log-csv", csv.to_str().unwrap()])
        .current_dir(root())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let dbc = dbc();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    // Play imcd: 10 % throttle every 10 ms; collect VEHICLE_DYNAMICS and CRUISE_CMD until the
    // emulator has exited and 200 ms more (its start-up in a loaded VM takes seconds, so a
    // fixed capture window cut off the end of its run; it catches up after a stall, so every
    // frame of its 3 s comes).
    let (vd, cruise) = rt.block_on(async {
        let mut vd = Vec::new();
        let mut cruise = Vec::new();
        let start = Instant::now();
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        let mut counter = 0u8;
        let mut exited: Option<Instant> = None;
        loop {
            if exited.is_some_and(|t| t.elapsed() >= Duration::from_millis(200)) {
                break (vd, cruise);
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "imcd-plant still runs after 60 s"
            );
            tokio::select! {
                _ = tick.tick() => {
                    tx.try_send(&actuator_cmd(&dbc, 10.0, 0.0, true, counter)).unwrap();
                    counter = (counter + 1) % 16;
                    if exited.is_none() && child.try_wait().unwrap().is_some() {
                        exited = Some(Instant::now());
                    }
                }
                ev = rx.recv() => {
                    if let Ok(BusEvent::Frame(r)) = ev {
                        match r.frame.id() {
                            0x210 => vd.push(r),
                            0x110 => cruise.push(r),
                            _ => {}
                        }
                    }
                }
            }
        }
    });
    let status = child.wait().unwrap();
    assert!(status.success(), "imcd-plant exited with {status}");
    // 3 s at 100 Hz and 10 Hz (a frame more or less at the edges of the capture).
    assert!(
        (295..=301).contains(&vd.len()),
        "{} VEHICLE_DYNAMICS frames",
        vd.len()
    );
    assert!(
        (29..=31).contains(&cruise.len()),
        "{} CRUISE_CMD frames",
        cruise.len()
    );
    let m = dbc.message("VEHICLE_DYNAMICS").unwrap();
    let mut v = vec![0.0; m.signals().len()];
    for w in vd.windows(2) {
        let a = m.decode(&w[0].frame, &mut v).unwrap().counter.unwrap();
        let b = m.decode(&w[1].frame, &mut v).unwrap().counter.unwrap();
        assert_eq!(b, (a + 1) % 16, "no frame lost or repeated");
    }
    assert!(cruise
        .iter()
        .any(|r| signal(&dbc, &r.frame, "REQUEST") == 1.0));
    // The throttle moved the plant along eq 4.9's step response (rising for the first 10 s):
    // u = +1 from shortly after the plant's start until its end at 3 s.
    let last = signal(&dbc, &vd.last().unwrap().frame, "VEHICLE_SPEED");
    println!(
        "VEHICLE_SPEED after 3 s of 10 % throttle: {last} m/s (eq 4.9: {:.3})",
        20.0 + eq49_step(3.0)
    );
    assert!(
        last > 20.0 + eq49_step(2.0) && last <= 20.0 + eq49_step(3.0) + 0.01,
        "{last}"
    );
    let log = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(log.lines().count(), 301);
}

//! Shared helpers: the vcan precondition, the suite lock, can-utils peers, receive helpers.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use imcd::can::bus::{BusEvent, BusRx, BusTx, SendOutcome};
use imcd::can::socketcan::{SocketCanBus, SocketCanConfig};
use imcd::can::{Frame, FrameKind, Received, RxFilter};

static LOCK: Mutex<()> = Mutex::new(());

/// Checks the preconditions and serialises the tests (they share vcan0/vcan1). Panics, so
/// the test fails, when vcan0 or can-utils are missing.
pub fn serial() -> MutexGuard<'static, ()> {
    let guard = LOCK.lock().unwrap_or_else(|p| p.into_inner());
    if !std::path::Path::new("/sys/class/net/vcan0").exists() {
        panic!(
            "vcan0 does not exist: the vcan suite needs a kernel with vcan; run it through \
             scripts/vcan-vm (scripts/test does: CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=\
             \"$PWD/scripts/vcan-vm --\" cargo test --features vcan-tests --test vcan)"
        );
    }
    for tool in ["candump", "cansend", "canplayer", "cangen", "ip"] {
        let found = std::env::var_os("PATH")
            .map(|p| std::env::split_paths(&p).any(|d| d.join(tool).is_file()))
            .unwrap_or(false);
        assert!(
            found,
            "{tool} not found in PATH (install can-utils / iproute2)"
        );
    }
    for n in ["vcan0", "vcan1"] {
        if !std::path::Path::new(&format!("/sys/class/net/{n}")).exists() {
            sh(&format!("ip link add dev {n} type vcan"));
        }
        sh(&format!("ip link set {n} up"));
    }
    guard
}

/// Runs one async test body under the suite lock, on a fresh runtime with one worker thread
/// (so tasks the body spawns run while the body blocks on a child process).
pub fn run<F: std::future::Future>(body: F) -> F::Output {
    let _guard = serial();
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .expect("tokio runtime")
        .block_on(body)
}

/// Wall clock, ns since the Unix epoch (the clock of kernel receive timestamps).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("clock before 1970")
        .as_nanos() as u64
}

/// Runs a shell command line and asserts it succeeded.
pub fn sh(cmd: &str) {
    let out = Command::new("sh")
        .args(["-c", cmd])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Opens a SocketCAN node.
pub fn open(iface: &str, filter: RxFilter) -> SocketCanBus {
    SocketCanBus::open(SocketCanConfig::new(iface).with_filter(filter))
        .unwrap_or_else(|e| panic!("open {iface}: {e}"))
}

/// The next event within `within`, or None.
pub async fn next_event<R: BusRx>(rx: &mut R, within: Duration) -> Option<BusEvent> {
    match tokio::time::timeout(within, rx.recv()).await {
        Ok(Ok(ev)) => Some(ev),
        Ok(Err(e)) => panic!("recv failed: {e}"),
        Err(_) => None,
    }
}

/// The next event, which must be a frame.
pub async fn next_frame<R: BusRx>(rx: &mut R, within: Duration) -> Received {
    match next_event(rx, within).await {
        Some(BusEvent::Frame(r)) => r,
        other => panic!("expected a frame within {within:?}, got {other:?}"),
    }
}

/// Sends and asserts the frame went out.
pub fn send<T: BusTx>(tx: &T, f: &Frame) {
    assert_eq!(tx.try_send(f).expect("send"), SendOutcome::Sent, "{f:?}");
}

/// A frame in candump's `-L` notation (can-utils lib.c `sprint_canframe`): `ID#DATA`, 3 hex
/// digits for standard IDs and 8 for extended, `#R` for remote frames, `##F` + data for FD
/// (F = flags nibble: 1 BRS, 2 ESI, 4 FDF, which the transport always sets on FD frames).
pub fn candump_repr(f: &Frame) -> String {
    let id = if f.is_extended() {
        format!("{:08X}", f.id())
    } else {
        format!("{:03X}", f.id())
    };
    let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
    match f.kind() {
        FrameKind::Data => format!("{id}#{hex}"),
        FrameKind::Remote => {
            if f.is_empty() {
                format!("{id}#R")
            } else {
                format!("{id}#R{}", f.len())
            }
        }
        FrameKind::Fd { brs, esi } => {
            format!("{id}##{:X}{hex}", 4 | u8::from(brs) | (u8::from(esi) << 1))
        }
    }
}

/// `candump -L` running in the background, its lines collected by a thread.
pub struct Candump {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Candump {
    /// Starts `candump -L <spec>` (e.g. `vcan0`).
    pub fn start(spec: &str) -> Self {
        let mut child = Command::new("candump")
            .args(["-L", spec])
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn candump");
        let out = child.stdout.take().expect("candump stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Candump { child, lines }
    }

    /// The next whole line, e.g. `(1712345678.123456) vcan0 123#1122`, within `within`.
    pub fn next_line(&self, within: Duration) -> Option<String> {
        self.lines.recv_timeout(within).ok()
    }

    /// The next line's frame part (`ID#DATA`), within `within`.
    pub fn next(&self, within: Duration) -> Option<String> {
        let line = self.next_line(within)?;
        Some(line.rsplit(' ').next().unwrap_or("").to_string())
    }

    /// Sends `marker` through `tx` until candump shows it: candump is then surely listening.
    pub fn sync<T: BusTx>(&self, tx: &T, marker: &Frame) {
        let want = candump_repr(marker);
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            send(tx, marker);
            while let Some(got) = self.next(Duration::from_millis(100)) {
                if got == want {
                    // Drain further copies of the marker already on their way.
                    while let Some(more) = self.next(Duration::from_millis(100)) {
                        assert_eq!(more, want, "unexpected frame while syncing");
                    }
                    return;
                }
            }
        }
        panic!("candump never showed the marker {want}");
    }
}

impl Drop for Candump {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Kills and reaps a spawned program when dropped, so a failing test leaves nothing running.
pub struct Kill(pub Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A release binary: the emulated CPU runs debug builds too slowly for 100 Hz real time. It is
/// in the `release` folder of the target directory this test was built in (which is wherever
/// CARGO_TARGET_DIR or build.target-dir put it, not necessarily ./target).
pub fn release(name: &str) -> std::path::PathBuf {
    // CARGO_BIN_EXE_imcd is TARGET_DIR/PROFILE/imcd for the profile of this build.
    let target_dir = std::path::Path::new(env!("CARGO_BIN_EXE_imcd"))
        .parent()
        .and_then(|profile| profile.parent())
        .expect("the built imcd is in TARGET_DIR/PROFILE");
    let p = target_dir.join("release").join(name);
    assert!(
        p.is_file(),
        "{} missing: build it first (cargo build --release --bins; scripts/test does)",
        p.display()
    );
    p
}

/// imcd on vcan0 with the shipped config and DBC, run by `program` (the debug binary of this
/// test build, or [`release`]), with the VM allowances every vcan test needs. Callers add their
/// own overrides and stdio, then spawn.
pub fn imcd_on_vcan0(program: impl AsRef<std::ffi::OsStr>) -> std::process::Command {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut c = std::process::Command::new(program);
    c.args(["--config", &format!("{root}/systemd/imcd.toml")])
        .env("IMCD_BUS__INTERFACE", "vcan0")
        .env("IMCD_BUS__DBC_PATH", format!("{root}/dbc/imcd.dbc"))
        .env("IMCD_LOOP__MLOCKALL", "false")
        // The VM stalls processes for up to ~160 ms (measured): with the shipped 5 periods a
        // stall could fault the healthy phases of a script, so staleness is judged after 30.
        .env("IMCD_BUS__STALE_PERIODS", "30")
        // TCG timer jitter (docs/vcan-vm.md: p99 up to 5 ms on a busy host) must not trip the
        // loop-health fault in the middle of a script.
        .env("IMCD_LOOP__OVERRUN_LIMIT", "50")
        .env("IMCD_TELEMETRY__LOG_FORMAT", "plain");
    c
}

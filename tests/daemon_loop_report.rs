//! The daemon's "loop timing" log line (what `bench/parts/timer.sh` reads in the VM) carries
//! the lateness p99.9 and the transport's receive drops (`rx_kernel_drops`: SO_MEMINFO on
//! SocketCAN, the node's queue overflow on the in-memory bus). Logging is process-global, so
//! the run happens in a child process (this binary, on the `#[ignore]`d child test) whose
//! stderr is read here.

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use imcd::can::mem::{Clock as MemClock, MemBus, NodeConfig};
use imcd::can::{Bus, BusTx, Dbc};
use imcd::daemon::config::{load_from, LogFormat, Overrides};
use imcd::daemon::control_loop::ControlLoop;
use imcd::daemon::health::LoopHealth as SharedHealth;
use imcd::daemon::loop_thread::LoopOptions;
use imcd::daemon::run::run_on;
use imcd::daemon::setup::prepare;

struct Mono;
impl MemClock for Mono {
    fn now_ns(&self) -> u64 {
        imcd::daemon::clock::now_ns()
    }
}

#[test]
fn the_loop_timing_line_reports_p999_and_receive_drops() {
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--ignored", "--exact", "child_report", "--test-threads=1"])
        .env("IMCD_LOOP_REPORT_CHILD", "1")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "child failed:\n{err}");
    let lines: Vec<serde_json::Value> = err
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|j| j["fields"]["message"] == "loop timing")
        .collect();
    let last = &lines.last().expect("a loop timing line")["fields"];
    let p99 = last["lateness_p99_us"].as_u64().expect("lateness_p99_us");
    let p999 = last["lateness_p999_us"].as_u64().expect("lateness_p999_us");
    let max = last["lateness_max_us"].as_u64().unwrap();
    assert!(p99 <= p999 && p999 <= max, "{last}");
    let drops = last["rx_kernel_drops"].as_u64().expect("rx_kernel_drops");
    assert!(
        drops > 0,
        "the bursts overflow a 4-frame receive queue: {last}"
    );
}

#[test]
#[ignore = "run in a child process by the_loop_timing_line_reports_p999_and_receive_drops"]
fn child_report() {
    assert!(std::env::var_os("IMCD_LOOP_REPORT_CHILD").is_some());
    let _log = imcd::daemon::logging::init(LogFormat::Json, 0).unwrap();
    let root = env!("CARGO_MANIFEST_DIR");
    let dbc_path = format!("{root}/dbc/imcd.dbc");
    let cfg = load_from(
        &std::path::PathBuf::from(format!("{root}/systemd/imcd.toml")),
        [("IMCD_BUS__DBC_PATH".to_string(), dbc_path.clone())],
        &Overrides::default(),
    )
    .unwrap();
    let prepared = prepare(&cfg).unwrap();
    let dbc = Dbc::from_file(&dbc_path).unwrap();
    let lp = ControlLoop::new(&dbc, &prepared.structures, &prepared.setup).unwrap();
    let bus = MemBus::with_clock(Mono);
    let (feeder, _watch) = bus.node(NodeConfig::default()).split();
    let daemon = bus.node(NodeConfig {
        queue_len: 4,
        ..NodeConfig::default()
    });
    let opts = LoopOptions {
        report_every_ns: 20_000_000,
        ..LoopOptions::from_config(&cfg)
    };
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let h = std::thread::spawn(move || {
        run_on(daemon, lp, &opts, |t| t, s, Arc::new(SharedHealth::new()))
    });
    let msg = dbc.message("WHEEL_SPEEDS").unwrap();
    for _ in 0..20 {
        for c in 0..200u32 {
            let v = [
                ("WHEEL_SPEED_FL", 20.0),
                ("WHEEL_SPEED_FR", 20.0),
                ("WHEEL_SPEED_RL", 20.0),
                ("WHEEL_SPEED_RR", 20.0),
            ];
            let _ = feeder.try_send(&msg.encode_named(&v, (c % 16) as u8).unwrap());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(50));
    stop.store(true, Ordering::Release);
    h.join().unwrap().unwrap();
}

//! `cargo run --release --example bench_timer_host -- --rate-hz 100 --duration-s 60`: the
//! daemon's real run time (`imcd::daemon::run::run_on`: the receive thread, the timer-triggered
//! control thread, the log writer) on the library's in-memory bus, closed by the emulator
//! (`imcd::plant`, the thesis scenario) on a thread of its own, for the host half of
//! `bench/parts/timer.sh` (the `imcd` binary only opens SocketCAN, and this kernel has none).
//!
//! The configuration is `systemd/imcd.toml` with the `IMCD_*` variables of the environment
//! (and `--rate-hz`) as overrides, as `imcd` would take them. Prints one JSON line on stdout:
//! the loop's own timing record (the histograms `imcd` logs in its "loop timing" line),
//! the CPU time of the daemon's threads (utime + stime of every thread but the emulator's,
//! from /proc/self/task), the process's VmHWM (the emulator's memory included: an upper bound
//! for the daemon), and the heap allocations counted by a global allocator wrapper while the
//! loop runs (after a warm-up), on the loop thread and on the daemon's other threads.
//!
//! With `--floor BARE_LOOP --floor-out FILE` it also runs the floor (bench/timer/bare_loop.c) at
//! the loop's phase: the disturbances of a wake-up are phase-locked (the emulator's step, the
//! VM's QEMU), so a floor at another phase of the period sees other interference. The phase is
//! taken from the first ACTUATOR_CMD send stamps (the in-memory bus stamps at send: deadline +
//! lateness + compute), the floor ticking 150 us before the earliest of them; it runs from
//! then to the end of the loop and writes its JSON line to FILE.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use imcd::can::bus::FrameId;
use imcd::can::mem::{Clock as MemClock, MemBus, MemRx, NodeConfig};
use imcd::can::{Bus, BusEvent, Frame, RxFilter};
use imcd::daemon::config::{load_from, Overrides};
use imcd::daemon::health::LoopHealth as SharedHealth;
use imcd::daemon::loop_thread::LoopOptions;
use imcd::daemon::run::{build_loop, run_on};
use imcd::daemon::{logging, rt, setup};
use imcd::plant::realtime::MonotonicClock;
use imcd::plant::runner::{self, DeadlineClock, Inbox};
use imcd::plant::{PlantNode, Scenario};

/// Counts allocations while `COUNTING`: the loop thread's (by its kernel thread id) apart
/// from the rest; the emulator thread marks itself and is not counted.
struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static LOOP_TID: AtomicI32 = AtomicI32::new(-1);
static LOOP_ALLOCS: AtomicU64 = AtomicU64::new(0);
static OTHER_ALLOCS: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static NOT_COUNTED: Cell<bool> = const { Cell::new(false) };
}
/// With `BENCH_ALLOC_BACKTRACE=1`: where the loop thread's first counted allocation came from
/// (printed on stderr; the capture reads the debug info, so VmHWM means nothing in that run).
static WANT_BACKTRACE: AtomicBool = AtomicBool::new(false);
static FIRST_LOOP_ALLOC: std::sync::OnceLock<String> = std::sync::OnceLock::new();

fn count() {
    if !COUNTING.load(Ordering::Relaxed) || NOT_COUNTED.with(|c| c.get()) {
        return;
    }
    // SAFETY: gettid takes no arguments and cannot fail.
    let tid = unsafe { libc::gettid() };
    if tid == LOOP_TID.load(Ordering::Relaxed) {
        LOOP_ALLOCS.fetch_add(1, Ordering::Relaxed);
        if WANT_BACKTRACE.swap(false, Ordering::Relaxed) {
            // The capture allocates: not counted (this thread is marked meanwhile).
            NOT_COUNTED.with(|c| c.set(true));
            let bt = std::backtrace::Backtrace::force_capture().to_string();
            let _ = FIRST_LOOP_ALLOC.set(bt);
            NOT_COUNTED.with(|c| c.set(false));
        }
    } else {
        OTHER_ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarding to the system allocator with the caller's layout.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarding a pointer the system allocator gave out.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        // SAFETY: forwarding to the system allocator.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// The in-memory bus stamps frames with CLOCK_MONOTONIC, so receive times need no mapping.
struct Mono;
impl MemClock for Mono {
    fn now_ns(&self) -> u64 {
        imcd::daemon::clock::now_ns()
    }
}
fn same_clock(t_ns: u64) -> u64 {
    t_ns
}

/// The emulator's inbox: frames stamped with the emulator's run time (as `imcd-plant`'s
/// receive thread does), counting the ACTUATOR_CMD frames seen while allocations are counted.
struct PlantInbox {
    rx: MemRx,
    clock: MonotonicClock,
    actuator_id: u32,
    counted_cmds: Arc<AtomicU64>,
    first_cmds: Arc<CmdStamps>,
}

/// The send stamps (CLOCK_MONOTONIC, ns) of the first ACTUATOR_CMD frames, for the floor's phase.
struct CmdStamps {
    t_ns: [AtomicU64; CMD_STAMPS],
    n: AtomicU64,
}
const CMD_STAMPS: usize = 20;

impl CmdStamps {
    fn record(&self, t_ns: u64) {
        let i = self.n.load(Ordering::Relaxed) as usize;
        if i < CMD_STAMPS {
            self.t_ns[i].store(t_ns, Ordering::Relaxed);
            self.n.store(i as u64 + 1, Ordering::Release);
        }
    }

    /// The earliest phase (mod `period_ns`) among the stamps, taken around the first one's
    /// (they may straddle the wrap); `None` until all are in.
    fn earliest_phase_ns(&self, period_ns: u64) -> Option<u64> {
        if self.n.load(Ordering::Acquire) < CMD_STAMPS as u64 {
            return None;
        }
        let p = period_ns as i64;
        let ph: Vec<i64> = self
            .t_ns
            .iter()
            .map(|t| (t.load(Ordering::Relaxed) % period_ns) as i64)
            .collect();
        let off = ph
            .iter()
            .map(|x| {
                let o = (x - ph[0]).rem_euclid(p);
                if o > p / 2 {
                    o - p
                } else {
                    o
                }
            })
            .min()?;
        Some((ph[0] + off).rem_euclid(p) as u64)
    }
}

impl Inbox for PlantInbox {
    fn drain(&mut self, sink: &mut dyn FnMut(u64, Frame)) {
        while let Some(ev) = self.rx.try_recv() {
            if let BusEvent::Frame(r) = ev {
                if r.frame.id() == self.actuator_id {
                    self.first_cmds.record(r.t_ns);
                    if COUNTING.load(Ordering::Relaxed) {
                        self.counted_cmds.fetch_add(1, Ordering::Relaxed);
                    }
                }
                sink(self.clock.now_ns(), r.frame);
            }
        }
    }
}

struct Args {
    rate_hz: f64,
    duration_s: f64,
    /// bare_loop's path and where its JSON line goes.
    floor: Option<(PathBuf, PathBuf)>,
}

fn args() -> anyhow::Result<Args> {
    let mut a = Args {
        rate_hz: 100.0,
        duration_s: 60.0,
        floor: None,
    };
    let (mut floor, mut floor_out) = (None, None);
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let v = it.next().with_context(|| format!("{k} needs a value"))?;
        let num = || -> anyhow::Result<f64> {
            v.parse().with_context(|| format!("{k} {v}: not a number"))
        };
        match k.as_str() {
            "--rate-hz" => a.rate_hz = num()?,
            "--duration-s" => a.duration_s = num()?,
            "--floor" => floor = Some(PathBuf::from(&v)),
            "--floor-out" => floor_out = Some(PathBuf::from(&v)),
            _ => bail!(
                "unknown argument {k} (--rate-hz HZ --duration-s S [--floor BARE_LOOP --floor-out FILE])"
            ),
        }
    }
    a.floor = match (floor, floor_out) {
        (Some(f), Some(o)) => Some((f, o)),
        (None, None) => None,
        _ => bail!("--floor and --floor-out go together"),
    };
    if a.duration_s.is_nan() || a.duration_s < 2.0 {
        bail!("--duration-s must be at least 2");
    }
    Ok(a)
}

/// utime + stime (clock ticks) of every thread of this process but those named `skip`.
fn cpu_ticks_except(skip: &str) -> anyhow::Result<u64> {
    let mut sum = 0;
    for e in std::fs::read_dir("/proc/self/task")? {
        let dir = e?.path();
        let Ok(comm) = std::fs::read_to_string(dir.join("comm")) else {
            continue; // the thread ended meanwhile
        };
        if comm.trim() == skip {
            continue;
        }
        let Ok(stat) = std::fs::read_to_string(dir.join("stat")) else {
            continue;
        };
        sum += utime_stime(&stat).context("a /proc stat line")?;
    }
    Ok(sum)
}

/// utime + stime from a /proc/.../stat line (fields 14 and 15, after the parenthesised name).
fn utime_stime(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
}

fn tid_named(name: &str) -> Option<i32> {
    std::fs::read_dir("/proc/self/task").ok()?.find_map(|e| {
        let dir = e.ok()?.path();
        let comm = std::fs::read_to_string(dir.join("comm")).ok()?;
        (comm.trim() == name).then(|| dir.file_name()?.to_str()?.parse().ok())?
    })
}

fn status_kib(key: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

const PLANT_THREAD: &str = "bench-plant";

/// The floor's process, stopped (SIGTERM: it prints its figures and exits) when dropped, so
/// an early error of the bench never leaves it running.
struct Floor(std::process::Child);

impl Floor {
    fn stop(&mut self) {
        // SAFETY: kill takes a pid and a signal number; the child is ours and not yet reaped.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
    }

    /// Stops the floor and waits for it; an error unless it exited 0.
    fn finish(mut self) -> anyhow::Result<()> {
        self.stop();
        let st = self.0.wait().context("waiting for the floor")?;
        if !st.success() {
            bail!("the floor exited with {st}");
        }
        Ok(())
    }
}

impl Drop for Floor {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            self.stop();
            let _ = self.0.wait();
        }
    }
}

fn main() -> std::process::ExitCode {
    match bench() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench_timer_host: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn bench() -> anyhow::Result<()> {
    let a = args()?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut env: Vec<(String, String)> = vec![(
        "IMCD_BUS__DBC_PATH".into(),
        root.join("dbc/imcd.dbc").display().to_string(),
    )];
    env.extend(std::env::vars().filter(|(k, _)| k.starts_with("IMCD_")));
    env.push(("IMCD_LOOP__RATE_HZ".into(), a.rate_hz.to_string()));
    let cfg = load_from(&root.join("systemd/imcd.toml"), env, &Overrides::default())?;
    let prepared = setup::prepare(&cfg)?;
    let _log = logging::init(cfg.telemetry.log_format, 0)?;
    let (dbc, lp) = build_loop(&cfg, &prepared)?;
    if cfg.run_loop.mlockall {
        rt::lock_memory_or_warn();
    }

    let bus = MemBus::with_clock(Mono);
    // The daemon's node, filtered to the IDs it consumes as its SocketCAN socket is.
    let daemon_node = bus.node(NodeConfig {
        filter: lp.inputs().receive_filter(),
        ..NodeConfig::default()
    });

    let mut scenario = Scenario::from_file(root.join("scenarios/thesis.toml"))?;
    // The scenario's own events stay within the run; the run is stopped from here.
    scenario.duration_s = scenario.duration_s.max(a.duration_s + 30.0);
    let mut plant = PlantNode::new(&scenario, &dbc)?;
    let (act_id, act_ext) = plant.actuator_id();
    let act_fid = if act_ext {
        FrameId::extended(act_id)
    } else {
        FrameId::standard(act_id)
    };
    let (plant_tx, plant_rx) = bus
        .node(NodeConfig {
            filter: RxFilter::Ids(vec![act_fid]),
            ..NodeConfig::default()
        })
        .split();
    let counted_cmds = Arc::new(AtomicU64::new(0));
    let first_cmds = Arc::new(CmdStamps {
        t_ns: std::array::from_fn(|_| AtomicU64::new(0)),
        n: AtomicU64::new(0),
    });
    let plant_stop = Arc::new(AtomicBool::new(false));
    let (ps, cc, fc) = (plant_stop.clone(), counted_cmds.clone(), first_cmds.clone());
    let plant_thread = std::thread::Builder::new()
        .name(PLANT_THREAD.into())
        .spawn(move || {
            NOT_COUNTED.with(|c| c.set(true));
            let mut clock = MonotonicClock::start();
            let mut inbox = PlantInbox {
                rx: plant_rx,
                clock,
                actuator_id: act_id,
                counted_cmds: cc,
                first_cmds: fc,
            };
            let _ = clock.now_ns();
            runner::run(
                &mut plant,
                &plant_tx,
                &mut inbox,
                &mut clock,
                &ps,
                &mut |_| {},
            )
        })?;

    let stop = Arc::new(AtomicBool::new(false));
    let opts = LoopOptions::from_config(&cfg);
    let st = stop.clone();
    let daemon = std::thread::spawn(move || {
        run_on(
            daemon_node,
            lp,
            &opts,
            same_clock,
            st,
            Arc::new(SharedHealth::new()),
        )
    });

    let t0 = Instant::now();
    let period_ns = (1e9 / a.rate_hz).round() as u64;
    let mut floor_child = None;
    let mut phases = (None, None);
    if let Some((bin, out)) = &a.floor {
        let cmd_phase = loop {
            if let Some(p) = first_cmds.earliest_phase_ns(period_ns) {
                break p;
            }
            if t0.elapsed() > Duration::from_secs(10) {
                bail!("no {CMD_STAMPS} ACTUATOR_CMD frames in 10 s: no phase for the floor");
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        // The earliest send is the deadline plus the best lateness and compute (37-110 us
        // measured here): 150 us before it puts the floor's deadline just before imcd's, so it
        // never waits for imcd's compute, and a stall delaying both adds little to it.
        let margin_ns = 150_000 % period_ns;
        let floor_phase = (cmd_phase + period_ns - margin_ns) % period_ns;
        phases = (Some(cmd_phase), Some(floor_phase));
        let child = std::process::Command::new(bin)
            .args([
                period_ns.to_string(),
                "3600".into(),
                floor_phase.to_string(),
            ])
            .stdout(std::fs::File::create(out).with_context(|| format!("{}", out.display()))?)
            .spawn()
            .with_context(|| format!("starting the floor {}", bin.display()))?;
        floor_child = Some(Floor(child));
    }
    let warmup = Duration::from_secs_f64((a.duration_s / 10.0).clamp(1.0, 5.0));
    std::thread::sleep(warmup);
    LOOP_TID.store(
        tid_named("imcd-loop").context("no imcd-loop thread")?,
        Ordering::Relaxed,
    );
    WANT_BACKTRACE.store(
        std::env::var_os("BENCH_ALLOC_BACKTRACE").is_some(),
        Ordering::Relaxed,
    );
    let cpu0 = cpu_ticks_except(PLANT_THREAD)?;
    let w0 = Instant::now();
    COUNTING.store(true, Ordering::Relaxed);
    std::thread::sleep(Duration::from_secs_f64(a.duration_s).saturating_sub(t0.elapsed()));
    COUNTING.store(false, Ordering::Relaxed);
    let window_s = w0.elapsed().as_secs_f64();
    let cpu1 = cpu_ticks_except(PLANT_THREAD)?;
    let hwm_kib = status_kib("VmHWM:").context("no VmHWM in /proc/self/status")?;
    stop.store(true, Ordering::Release);
    if let Some(floor) = floor_child {
        floor.finish()?;
    }
    let report = daemon
        .join()
        .map_err(|_| anyhow::anyhow!("the daemon thread panicked"))??;
    plant_stop.store(true, Ordering::SeqCst);
    let plant_run = plant_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the emulator thread panicked"))?;

    // SAFETY: sysconf takes a constant name.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let s = &report.stats;
    let us = |ns: u64| ns as f64 / 1000.0;
    let out = serde_json::json!({
        "rate_hz": a.rate_hz,
        "duration_s": t0.elapsed().as_secs_f64(),
        "ticks": s.ticks,
        "overruns": s.overruns,
        "lateness_p50_us": us(s.lateness.quantile_ns(0.5)),
        "lateness_p99_us": us(s.lateness.quantile_ns(0.99)),
        "lateness_p999_us": us(s.lateness.quantile_ns(0.999)),
        "lateness_max_us": us(s.lateness.max_ns()),
        "compute_p99_us": us(s.compute.quantile_ns(0.99)),
        "cpu_window_s": window_s,
        "cpu_pct_of_core": (cpu1 - cpu0) as f64 / hz / window_s * 100.0,
        "clk_tck": hz,
        "vmhwm_kib": hwm_kib,
        "mlockall": cfg.run_loop.mlockall,
        "allocs_loop_thread": LOOP_ALLOCS.load(Ordering::Relaxed),
        "allocs_other_daemon_threads": OTHER_ALLOCS.load(Ordering::Relaxed),
        "ticks_counted": counted_cmds.load(Ordering::Relaxed),
        "plant_late_wakeups": plant_run.late_wakeups,
        "log_lines_dropped": logging::dropped_lines(),
        "cmd_phase_ns": phases.0,
        "floor_phase_ns": phases.1,
    });
    println!("{out}");
    if let Some(bt) = FIRST_LOOP_ALLOC.get() {
        eprintln!("the loop thread's first counted allocation:\n{bt}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamps(t_ns: &[u64]) -> CmdStamps {
        let s = CmdStamps {
            t_ns: std::array::from_fn(|_| AtomicU64::new(0)),
            n: AtomicU64::new(0),
        };
        for &t in t_ns {
            s.record(t);
        }
        s
    }

    const P: u64 = 10_000_000;

    #[test]
    fn the_floor_phase_is_the_earliest_send_even_across_the_wrap() {
        // Sends 50-240 us after a deadline at phase 100 us: the earliest is 150 us.
        let t: Vec<u64> = (0..CMD_STAMPS as u64)
            .map(|k| 7 * P + k * P + 100_000 + 50_000 + (k * 37 % 10) * 19_000)
            .collect();
        assert_eq!(stamps(&t).earliest_phase_ns(P), Some(150_000));
        // Deadlines at phase P - 100 us: sends on both sides of the wrap; the earliest is
        // before it (P - 60 us), not the smallest phase value (20 us).
        let mut t: Vec<u64> = (0..CMD_STAMPS as u64)
            .map(|k| 3 * P + k * P + P - 100_000 + 120_000)
            .collect();
        t[5] = 9 * P + P - 60_000;
        assert_eq!(stamps(&t).earliest_phase_ns(P), Some(P - 60_000));
    }

    #[test]
    fn no_phase_until_every_stamp_is_in() {
        let t: Vec<u64> = (0..CMD_STAMPS as u64 - 1).map(|k| k * P).collect();
        assert_eq!(stamps(&t).earliest_phase_ns(P), None);
    }
}

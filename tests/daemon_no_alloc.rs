//! The control tick allocates nothing after start: frames in, controller, envelope, frames out,
//! through engagement, tracking, a brake press and a stale-input fault, counted by a global
//! allocator wrapper. (The run-time thread around it logs state changes, which does allocate;
//! those are rate-limited and happen only on changes.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarding to the system allocator with the caller's layout.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: forwarding a pointer the system allocator gave out.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarding to the system allocator.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

use imcd::can::{Dbc, Frame, Received};
use imcd::daemon::config::{load_from, Overrides};
use imcd::daemon::control_loop::{ControlLoop, LoopHealth};
use imcd::daemon::setup::prepare;
use imcd::safety::State;

#[test]
fn a_tick_allocates_nothing() {
    let root = env!("CARGO_MANIFEST_DIR");
    let env = [(
        "IMCD_BUS__DBC_PATH".to_string(),
        format!("{root}/dbc/imcd.dbc"),
    )];
    let cfg = load_from(
        &std::path::PathBuf::from(format!("{root}/systemd/imcd.toml")),
        env,
        &Overrides::default(),
    )
    .unwrap();
    let prepared = prepare(&cfg).unwrap();
    let dbc = Dbc::from_file(format!("{root}/dbc/imcd.dbc")).unwrap();
    let mut lp = ControlLoop::new(&dbc, &prepared.structures, &prepared.setup).unwrap();
    let period = cfg.run_loop.period_ns();

    // Every frame of the script, encoded before counting starts.
    let enc = |name: &str, vals: &[(&str, f64)], c: u8| {
        dbc.message(name).unwrap().encode_named(vals, c).unwrap()
    };
    let n = 3000usize;
    let mut script: Vec<Vec<Frame>> = Vec::with_capacity(n);
    let (mut cw, mut cd, mut cc) = (0u8, 0u8, 0u8);
    for k in 0..n {
        let mut frames = Vec::new();
        let stale = (2400..2500).contains(&k);
        if !stale {
            let brake = (1500..1520).contains(&k);
            let v = 20.0 + 0.0005 * k as f64;
            frames.push(enc(
                "WHEEL_SPEEDS",
                &[
                    ("WHEEL_SPEED_FL", v),
                    ("WHEEL_SPEED_FR", v),
                    ("WHEEL_SPEED_RL", v),
                    ("WHEEL_SPEED_RR", v),
                ],
                cw,
            ));
            frames.push(enc(
                "VEHICLE_DYNAMICS",
                &[
                    ("VEHICLE_SPEED", v),
                    ("SLIP_RATIO", 0.0),
                    ("LONG_ACCEL", 0.0),
                    ("BRAKE_PRESSED", f64::from(u8::from(brake))),
                ],
                cd,
            ));
            cw = (cw + 1) % 16;
            cd = (cd + 1) % 16;
        }
        if k % 10 == 0 {
            let req = if (200..400).contains(&k) || (1600..1800).contains(&k) || k >= 2600 {
                1.0
            } else {
                0.0
            };
            frames.push(enc(
                "CRUISE_CMD",
                &[("REQUEST", req), ("STRUCTURE", 1.0), ("SET_SPEED", 21.0)],
                cc,
            ));
            cc = (cc + 1) % 16;
        }
        script.push(frames);
    }
    let mut states = [false; 4];
    let mut t = 1_000_000_000u64;
    ALLOCS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    for frames in &script {
        t += period;
        for f in frames {
            lp.on_frame(&Received {
                frame: *f,
                t_ns: t - period / 2,
            });
        }
        let out = lp.tick(t, LoopHealth::OK);
        states[out.safety.state.code() as usize] = true;
    }
    COUNTING.store(false, Ordering::Relaxed);
    let allocs = ALLOCS.load(Ordering::Relaxed);
    // The script went through Standby, Active and Fault, so every path was taken.
    assert!(
        states[State::Active.code() as usize]
            && states[State::Fault.code() as usize]
            && states[State::Standby.code() as usize],
        "{states:?}"
    );
    assert_eq!(allocs, 0, "{allocs} allocations in {n} ticks");
}

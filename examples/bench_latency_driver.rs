//! The measuring driver of `bench/parts/latency.sh`: frame-in to command-out latency on vcan.
//!
//! It plays the vehicle and the driver interface for one subject (imcd in frame-trigger mode,
//! a bare echo, or the kernel's CAN gateway): every slot of a fixed rate it sends one trigger
//! frame (the speed source's, encoded with the library's codec: right CRC and alive counter),
//! waits for the subject's answer, then sends the other inputs imcd consumes (WHEEL_SPEEDS
//! and CRUISE_CMD every 10 ms) so they never queue in front of the next trigger.
//! One trigger is outstanding at a time, so every answer pairs with exactly one trigger.
//!
//! Latency = kernel receive timestamp (SO_TIMESTAMPNS) of the answer on the listening socket
//! minus the kernel timestamp of the trigger itself, read back on the sending socket
//! (CAN_RAW_RECV_OWN_MSGS, told apart from other nodes' frames by MSG_CONFIRM). On vcan both
//! copies of a frame come from the same loopback skb, so the trigger's timestamp is the one
//! the subject's socket sees. Percentiles are exact (nearest rank over all samples).
//!
//! For imcd it engages first (CRUISE_CMD engage at a set speed above the measured one, so the
//! controller is driving the throttle), fails unless an answer says ACTIVE, and reports how
//! many answers of the measurement were ACTIVE and the throttle seen, so a figure taken
//! outside Active cannot pass unnoticed.
//!
//! `bench_latency_driver --subject imcd|echo|cangw --frames N [--rate-hz R] [--dbc PATH]
//! [--max-seconds S]` prints one JSON object on stdout (S caps the measurement's length: `n`
//! is then below N and `capped` true); `--bad-crc-hex MESSAGE` prints the payload of a frame of
//! MESSAGE whose CRC byte is wrong (for cangen). Exit 1 with one line on stderr on failure.

use std::mem::{size_of, zeroed};
use std::os::fd::RawFd;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use imcd::can::{Dbc, Frame, MessageCodec};

/// What answers a trigger, and where.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Subject {
    /// imcd: ACTUATOR_CMD on vcan0, engaged first.
    Imcd,
    /// A bare echo (C or tokio): ACTUATOR_CMD's ID on vcan0.
    Echo,
    /// `cangw -A -s vcan0 -d vcan1 -e`: the trigger itself on vcan1.
    Cangw,
}

struct Args {
    subject: Subject,
    frames: usize,
    rate_hz: f64,
    dbc: PathBuf,
    tx_iface: String,
    gw_iface: String,
    /// How long to wait for one answer before counting the trigger unanswered.
    answer_timeout: Duration,
    /// How long imcd may take to start and engage.
    engage_timeout: Duration,
    /// The measurement ends after this long even short of `frames` (the part's time budget);
    /// the JSON's `n` and `capped` say so.
    max_measure: Option<Duration>,
}

fn usage() -> ! {
    eprintln!(
        "usage: bench_latency_driver --subject imcd|echo|cangw --frames N [--rate-hz R] \
         [--dbc PATH] [--iface vcan0] [--gw-iface vcan1] [--max-seconds S]\n       \
         bench_latency_driver --bad-crc-hex MESSAGE [--dbc PATH]"
    );
    std::process::exit(64)
}

fn parse_args() -> Result<Option<Args>> {
    let mut a = Args {
        subject: Subject::Echo,
        frames: 0,
        rate_hz: 500.0,
        dbc: PathBuf::from("dbc/imcd.dbc"),
        tx_iface: "vcan0".into(),
        gw_iface: "vcan1".into(),
        answer_timeout: Duration::from_millis(50),
        engage_timeout: Duration::from_secs(20),
        max_measure: None,
    };
    let mut subject = None;
    let mut bad_crc = None;
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().ok_or_else(|| anyhow!("{k} needs a value"));
        match k.as_str() {
            "--subject" => {
                subject = Some(match v()?.as_str() {
                    "imcd" => Subject::Imcd,
                    "echo" => Subject::Echo,
                    "cangw" => Subject::Cangw,
                    s => bail!("--subject {s}: expected imcd, echo or cangw"),
                })
            }
            "--frames" => a.frames = v()?.parse().context("--frames")?,
            "--rate-hz" => a.rate_hz = v()?.parse().context("--rate-hz")?,
            "--dbc" => a.dbc = v()?.into(),
            "--max-seconds" => {
                let s: f64 = v()?.parse().context("--max-seconds")?;
                if !(s.is_finite() && s > 0.0) {
                    bail!("--max-seconds {s}: expected a positive number");
                }
                a.max_measure = Some(Duration::from_secs_f64(s));
            }
            "--iface" => a.tx_iface = v()?,
            "--gw-iface" => a.gw_iface = v()?,
            "--bad-crc-hex" => bad_crc = Some(v()?),
            "-h" | "--help" => usage(),
            _ => bail!("unknown argument {k}"),
        }
    }
    if let Some(name) = bad_crc {
        let dbc = Dbc::from_file(&a.dbc).with_context(|| format!("{}", a.dbc.display()))?;
        let codec = dbc
            .message(&name)
            .ok_or_else(|| anyhow!("{name}: no such message in the DBC"))?;
        let mut f = encode(codec, &valid_values(codec), 0)?;
        let crc = codec
            .crc_index()
            .ok_or_else(|| anyhow!("{name} has no CRC signal"))?;
        let byte = codec.signals()[crc].start_bit() as usize / 8;
        f.data_mut()[byte] ^= 0xFF;
        let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
        println!("{hex}");
        return Ok(None);
    }
    a.subject = subject.ok_or_else(|| anyhow!("--subject is required"))?;
    if a.frames == 0 {
        bail!("--frames must be at least 1");
    }
    if !(a.rate_hz.is_finite() && (1.0..=10_000.0).contains(&a.rate_hz)) {
        bail!("--rate-hz {}: expected 1..=10000", a.rate_hz);
    }
    Ok(Some(a))
}

/// Plausible values for every data signal: 20 m/s, nothing pressed, no slip.
fn valid_values(codec: &MessageCodec) -> Vec<(&str, f64)> {
    codec
        .signals()
        .iter()
        .map(|s| {
            let v = match s.name() {
                n if n.contains("SPEED") => 20.0,
                _ => 0.0,
            };
            (s.name(), v)
        })
        .collect()
}

fn encode(codec: &MessageCodec, values: &[(&str, f64)], counter: u8) -> Result<Frame> {
    let data: Vec<(&str, f64)> = values
        .iter()
        .filter(|(n, _)| {
            let i = codec.signal_index(n);
            i != codec.counter_index() && i != codec.crc_index()
        })
        .copied()
        .collect();
    codec
        .encode_named(&data, counter)
        .with_context(|| format!("encoding {}", codec.name()))
}

// ---------------------------------------------------------------- raw SocketCAN

/// A blocking CAN_RAW socket bound to one interface, with kernel receive timestamps.
struct RawCan {
    fd: RawFd,
}

impl Drop for RawCan {
    fn drop(&mut self) {
        // SAFETY: the fd is ours and closed once.
        unsafe { libc::close(self.fd) };
    }
}

fn check(rc: libc::c_int, what: &str) -> Result<()> {
    if rc < 0 {
        bail!("{what}: {}", std::io::Error::last_os_error());
    }
    Ok(())
}

fn setsockopt<T>(
    fd: RawFd,
    level: libc::c_int,
    name: libc::c_int,
    v: &T,
    what: &str,
) -> Result<()> {
    // SAFETY: `v` points to a live value of the size given.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            level,
            name,
            (v as *const T).cast(),
            size_of::<T>() as libc::socklen_t,
        )
    };
    check(rc, what)
}

impl RawCan {
    /// Opens `iface`, receiving only the standard IDs in `ids`; `own` turns on the loopback
    /// of this socket's own frames.
    fn open(iface: &str, ids: &[u32], own: bool) -> Result<RawCan> {
        // SAFETY: plain socket(2).
        let fd = unsafe { libc::socket(libc::PF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
        check(fd, "socket(PF_CAN)")?;
        let s = RawCan { fd };
        let filters: Vec<libc::can_filter> = ids
            .iter()
            .map(|&id| libc::can_filter {
                can_id: id,
                can_mask: libc::CAN_SFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG,
            })
            .collect();
        // SAFETY: the filter array is live for the call.
        let rc = unsafe {
            libc::setsockopt(
                fd,
                libc::SOL_CAN_RAW,
                libc::CAN_RAW_FILTER,
                filters.as_ptr().cast(),
                (filters.len() * size_of::<libc::can_filter>()) as libc::socklen_t,
            )
        };
        check(rc, "CAN_RAW_FILTER")?;
        let one: libc::c_int = 1;
        setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            &one,
            "SO_TIMESTAMPNS",
        )?;
        setsockopt(fd, libc::SOL_SOCKET, libc::SO_RXQ_OVFL, &one, "SO_RXQ_OVFL")?;
        let buf: libc::c_int = 1 << 20;
        setsockopt(fd, libc::SOL_SOCKET, libc::SO_RCVBUF, &buf, "SO_RCVBUF")?;
        if own {
            setsockopt(
                fd,
                libc::SOL_CAN_RAW,
                libc::CAN_RAW_RECV_OWN_MSGS,
                &one,
                "CAN_RAW_RECV_OWN_MSGS",
            )?;
        }
        let name = std::ffi::CString::new(iface)?;
        // SAFETY: a NUL-terminated name.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 {
            bail!("interface {iface} not found (run through scripts/vcan-vm)");
        }
        // SAFETY: an all-zero sockaddr_can is valid; family and index set below.
        let mut addr: libc::sockaddr_can = unsafe { zeroed() };
        addr.can_family = libc::AF_CAN as libc::sa_family_t;
        addr.can_ifindex = ifindex as libc::c_int;
        // SAFETY: `addr` is a live sockaddr_can.
        let rc = unsafe {
            libc::bind(
                fd,
                (&addr as *const libc::sockaddr_can).cast(),
                size_of::<libc::sockaddr_can>() as libc::socklen_t,
            )
        };
        check(rc, "bind")?;
        Ok(s)
    }

    fn send(&self, f: &Frame) -> Result<()> {
        // SAFETY: all-zero can_frame is valid.
        let mut cf: libc::can_frame = unsafe { zeroed() };
        cf.can_id = f.id();
        cf.can_dlc = f.len() as u8;
        cf.data[..f.len()].copy_from_slice(f.data());
        loop {
            // SAFETY: writing one live can_frame.
            let n = unsafe {
                libc::write(
                    self.fd,
                    (&cf as *const libc::can_frame).cast(),
                    size_of::<libc::can_frame>(),
                )
            };
            if n == size_of::<libc::can_frame>() as isize {
                return Ok(());
            }
            let e = std::io::Error::last_os_error();
            match e.raw_os_error() {
                // A flooded queue: wait for room, as a real node's controller would.
                Some(libc::ENOBUFS) | Some(libc::EAGAIN) | Some(libc::EINTR) => {
                    std::thread::sleep(Duration::from_micros(50))
                }
                _ => bail!("write: {e}"),
            }
        }
    }

    /// Waits up to `timeout` for a frame (None: nothing in time).
    fn recv(&self, timeout: Option<Duration>) -> Result<Option<Rx>> {
        if let Some(t) = timeout {
            let mut p = libc::pollfd {
                fd: self.fd,
                events: libc::POLLIN,
                revents: 0,
            };
            let ms = t.as_millis().min(i32::MAX as u128) as libc::c_int;
            // SAFETY: one live pollfd.
            let rc = unsafe { libc::poll(&mut p, 1, ms) };
            if rc < 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() == Some(libc::EINTR) {
                    return Ok(None);
                }
                bail!("poll: {e}");
            }
            if rc == 0 {
                return Ok(None);
            }
        }
        self.recv_now()
    }

    /// One frame if one is queued.
    fn recv_now(&self) -> Result<Option<Rx>> {
        // SAFETY: all-zero can_frame and msghdr are valid; pointers set below outlive the call.
        let mut cf: libc::can_frame = unsafe { zeroed() };
        let mut iov = libc::iovec {
            iov_base: (&mut cf as *mut libc::can_frame).cast(),
            iov_len: size_of::<libc::can_frame>(),
        };
        #[repr(C, align(8))]
        struct Ctrl([u8; 128]);
        let mut ctrl = Ctrl([0; 128]);
        // SAFETY: see above.
        let mut msg: libc::msghdr = unsafe { zeroed() };
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = ctrl.0.as_mut_ptr().cast();
        msg.msg_controllen = ctrl.0.len() as _;
        // SAFETY: `msg` describes live buffers.
        let n = unsafe { libc::recvmsg(self.fd, &mut msg, libc::MSG_DONTWAIT) };
        if n < 0 {
            let e = std::io::Error::last_os_error();
            return match e.raw_os_error() {
                Some(libc::EAGAIN) | Some(libc::EINTR) => Ok(None),
                _ => Err(anyhow!("recvmsg: {e}")),
            };
        }
        let (mut t_ns, mut drops) = (0u64, 0u32);
        // SAFETY: walking the kernel-filled control buffer with the libc CMSG macros; each
        // payload is read unaligned and only when its length covers it.
        unsafe {
            let mut c = libc::CMSG_FIRSTHDR(&msg);
            while !c.is_null() {
                let len = (*c).cmsg_len as usize;
                let data = libc::CMSG_DATA(c);
                match ((*c).cmsg_level, (*c).cmsg_type) {
                    (libc::SOL_SOCKET, libc::SO_TIMESTAMPNS)
                        if len >= libc::CMSG_LEN(size_of::<libc::timespec>() as u32) as usize =>
                    {
                        let ts = std::ptr::read_unaligned(data.cast::<libc::timespec>());
                        t_ns = ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64;
                    }
                    (libc::SOL_SOCKET, libc::SO_RXQ_OVFL)
                        if len >= libc::CMSG_LEN(size_of::<u32>() as u32) as usize =>
                    {
                        drops = std::ptr::read_unaligned(data.cast::<u32>());
                    }
                    _ => {}
                }
                c = libc::CMSG_NXTHDR(&msg, c);
            }
        }
        if t_ns == 0 {
            bail!("a frame without a kernel timestamp (SO_TIMESTAMPNS)");
        }
        let len = usize::from(cf.can_dlc).min(8);
        Ok(Some(Rx {
            id: cf.can_id & libc::CAN_EFF_MASK,
            data: cf.data,
            len,
            t_ns,
            own: msg.msg_flags & libc::MSG_CONFIRM != 0,
            drops,
        }))
    }
}

/// One received frame.
struct Rx {
    id: u32,
    data: [u8; 8],
    len: usize,
    t_ns: u64,
    /// Sent by this socket (MSG_CONFIRM).
    own: bool,
    /// SO_RXQ_OVFL: frames the kernel dropped on this socket so far.
    drops: u32,
}

fn mono_ns() -> u64 {
    // SAFETY: a live timespec.
    let mut ts: libc::timespec = unsafe { zeroed() };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn sleep_until_mono(ns: u64) {
    let ts = libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a live timespec; EINTR simply ends the sleep early.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

// ---------------------------------------------------------------- the run

/// The inputs imcd consumes, with their alive counters.
struct Inputs<'a> {
    trigger: &'a MessageCodec,
    wheels: &'a MessageCodec,
    cruise: &'a MessageCodec,
    c_trigger: u8,
    c_wheels: u8,
    c_cruise: u8,
}

impl Inputs<'_> {
    fn trigger(&mut self, i: u64) -> Result<Frame> {
        // A small ripple so the controller's input is not constant.
        let v = 20.0 + 0.01 * (i % 8) as f64;
        let vals: Vec<(&str, f64)> = valid_values(self.trigger)
            .into_iter()
            .map(|(n, x)| (n, if n == "VEHICLE_SPEED" { v } else { x }))
            .collect();
        let f = encode(self.trigger, &vals, self.c_trigger)?;
        self.c_trigger = self.trigger.next_counter(self.c_trigger);
        Ok(f)
    }
    fn wheels(&mut self) -> Result<Frame> {
        let f = encode(self.wheels, &valid_values(self.wheels), self.c_wheels)?;
        self.c_wheels = self.wheels.next_counter(self.c_wheels);
        Ok(f)
    }
    /// request: 0 none, 1 engage at 22 m/s with the 2-DOF structure.
    fn cruise(&mut self, request: f64) -> Result<Frame> {
        let vals: Vec<(&str, f64)> = valid_values(self.cruise)
            .into_iter()
            .map(|(n, x)| match n {
                "REQUEST" => (n, request),
                "STRUCTURE" => (n, 1.0),
                "SET_SPEED" => (n, 22.0),
                _ => (n, x),
            })
            .collect();
        let f = encode(self.cruise, &vals, self.c_cruise)?;
        self.c_cruise = self.cruise.next_counter(self.c_cruise);
        Ok(f)
    }
}

#[derive(Default)]
struct Tally {
    lat_ns: Vec<u64>,
    unanswered: u64,
    /// Answers that came when no trigger was outstanding (late ones, deadline ticks).
    extra: u64,
    active: u64,
    throttle_max_pct: f64,
    late_slots: u64,
    tx_drops: u32,
    rx_drops: u32,
    own_missing: u64,
    /// Latest kernel timestamp of another node's frame on the trigger ID (bad-CRC load).
    last_foreign_ns: u64,
    /// Times imcd left Active during the measurement (an ACTIVE answer, then one that is not).
    left_active: u64,
    /// Answer timestamp of the previous pair.
    prev_answer_ns: u64,
    /// Pairs with another node's trigger-ID frame since the previous answer: imcd may have
    /// ticked on that frame, so the answer taken may be that tick's (too short a latency).
    ambiguous: u64,
}

fn message<'a>(dbc: &'a Dbc, name: &str) -> Result<&'a MessageCodec> {
    dbc.message(name)
        .ok_or_else(|| anyhow!("{name}: no such message in the DBC"))
}

fn run(a: &Args) -> Result<serde_json::Value> {
    let dbc = Dbc::from_file(&a.dbc).with_context(|| format!("{}", a.dbc.display()))?;
    let trigger = message(&dbc, "VEHICLE_DYNAMICS")?;
    let actuator = message(&dbc, "ACTUATOR_CMD")?;
    let active_i = actuator
        .signal_index("ACTIVE")
        .ok_or_else(|| anyhow!("ACTUATOR_CMD has no ACTIVE"))?;
    let throttle_i = actuator
        .signal_index("THROTTLE_PCT")
        .ok_or_else(|| anyhow!("ACTUATOR_CMD has no THROTTLE_PCT"))?;
    let mut inputs = Inputs {
        trigger,
        wheels: message(&dbc, "WHEEL_SPEEDS")?,
        cruise: message(&dbc, "CRUISE_CMD")?,
        c_trigger: 0,
        c_wheels: 0,
        c_cruise: 0,
    };
    let tx = RawCan::open(&a.tx_iface, &[trigger.id()], true)?;
    let (rx_iface, rx_id) = match a.subject {
        Subject::Imcd | Subject::Echo => (a.tx_iface.as_str(), actuator.id()),
        Subject::Cangw => (a.gw_iface.as_str(), trigger.id()),
    };
    let rx = RawCan::open(rx_iface, &[rx_id], false)?;
    let period_ns = (1e9 / a.rate_hz).round() as u64;
    let cruise_every = (10_000_000 / period_ns).max(1);
    let mut decoded = vec![0.0; actuator.signals().len()];

    let t_start = Instant::now();
    let mut next = mono_ns();
    let mut slot: u64 = 0;
    // Warm-up: until the subject answers (imcd: answers ACTIVE) and 200 slots more.
    let mut ready_at: Option<u64> = None;
    let mut measuring = false;
    let mut t = Tally::default();
    let mut t_measure = Instant::now();
    let mut engaged_seen = false;
    // The last answer's ACTIVE: while it is 0 the driver asks to engage again, so one fault
    // (a loaded host's stall) does not cost the rest of the run; each exit is counted.
    let mut active_now = false;
    let mut first_answer: Option<u64> = None;
    let mut capped = false;
    loop {
        if !measuring {
            if let Some(r) = ready_at {
                if slot >= r {
                    measuring = true;
                    t = Tally {
                        prev_answer_ns: t.prev_answer_ns,
                        last_foreign_ns: t.last_foreign_ns,
                        ..Tally::default()
                    };
                    t_measure = Instant::now();
                }
            } else if t_start.elapsed() > a.engage_timeout {
                bail!(
                    "the subject never {} within {:?} ({} slots)",
                    if a.subject == Subject::Imcd {
                        "answered ACTIVE (imcd did not engage)"
                    } else {
                        "answered"
                    },
                    a.engage_timeout,
                    slot
                );
            }
        }
        if measuring && t.lat_ns.len() as u64 + t.unanswered >= a.frames as u64 {
            break;
        }
        if measuring && a.max_measure.is_some_and(|m| t_measure.elapsed() >= m) {
            capped = true;
            break;
        }
        sleep_until_mono(next);
        // Whatever is queued now came when no trigger was outstanding.
        while let Some(r) = rx.recv_now()? {
            t.extra += 1;
            t.rx_drops = t.rx_drops.max(r.drops);
        }
        let f = inputs.trigger(slot)?;
        tx.send(&f)?;
        // The answer, then the trigger's own copy (queued by the time write returned).
        let sent_at = Instant::now();
        let mut answer: Option<Rx> = None;
        let mut own_t: Option<u64> = None;
        // Slots before the subject is up wait one period only.
        let wait = if ready_at.is_some() {
            a.answer_timeout
        } else {
            Duration::from_nanos(period_ns)
        };
        while answer.is_none() {
            let left = wait.saturating_sub(sent_at.elapsed());
            if left.is_zero() {
                break;
            }
            let Some(r) = rx.recv(Some(left))? else {
                continue;
            };
            t.rx_drops = t.rx_drops.max(r.drops);
            if own_t.is_none() {
                own_t = own_trigger(&tx, &mut t)?;
            }
            match own_t {
                Some(tt) if r.t_ns >= tt => answer = Some(r),
                // Stamped before our trigger: a late answer to an earlier one.
                _ => t.extra += 1,
            }
        }
        if own_t.is_none() {
            own_t = own_trigger(&tx, &mut t)?;
        }
        match (answer, own_t) {
            (Some(r), Some(tt)) => {
                first_answer.get_or_insert(slot);
                let mut is_active = true;
                if a.subject == Subject::Imcd {
                    let f = Frame::standard(r.id, &r.data[..r.len])?;
                    actuator
                        .decode(&f, &mut decoded)
                        .map_err(|e| anyhow!("ACTUATOR_CMD from imcd does not decode: {e}"))?;
                    is_active = decoded[active_i] == 1.0;
                    if is_active {
                        t.throttle_max_pct = t.throttle_max_pct.max(decoded[throttle_i]);
                    }
                }
                if is_active {
                    engaged_seen = true;
                } else if active_now && measuring {
                    t.left_active += 1;
                }
                active_now = is_active;
                if ready_at.is_none() && engaged_seen {
                    ready_at = Some(slot + 200);
                }
                if measuring {
                    t.lat_ns.push(r.t_ns - tt);
                    t.active += u64::from(is_active);
                    if t.last_foreign_ns > t.prev_answer_ns {
                        t.ambiguous += 1;
                    }
                }
                t.prev_answer_ns = r.t_ns;
            }
            (None, _) => t.unanswered += 1,
            (Some(_), None) => {
                t.own_missing += 1;
                t.unanswered += 1;
            }
        }
        // The other inputs at their 10 ms cycle, after the answer: they never queue ahead
        // of a trigger.
        if slot.is_multiple_of(cruise_every) {
            tx.send(&inputs.wheels()?)?;
            // Engage requests (3 of every 20 cruise frames) from 0.3 s after the first
            // answer, once the input streams have proven themselves, while imcd is not
            // Active; no request (hold) while it is.
            let k = slot / cruise_every;
            let warm = first_answer.is_some_and(|s0| slot >= s0 + 300);
            let request = if a.subject == Subject::Imcd && warm && !active_now && k % 20 < 3 {
                1.0
            } else {
                0.0
            };
            tx.send(&inputs.cruise(request)?)?;
        }
        slot += 1;
        next += period_ns;
        let now = mono_ns();
        if next < now {
            // Late: the next slot starts now, never a burst.
            if measuring {
                t.late_slots += 1;
            }
            next = now;
        }
    }
    let wall_s = t_start.elapsed().as_secs_f64();
    let measured_s = t_measure.elapsed().as_secs_f64();
    let triggers = t.lat_ns.len() as f64 + t.unanswered as f64;
    if a.subject == Subject::Imcd && t.active < t.lat_ns.len() as u64 {
        // Reported, not fatal: under load leaving Active is a finding (the part fails a
        // quiet run that does it).
        eprintln!(
            "bench_latency_driver: imcd left Active during the measurement: {} of {} answers ACTIVE",
            t.active,
            t.lat_ns.len()
        );
    }
    if t.lat_ns.is_empty() {
        bail!("no trigger was answered");
    }
    let mut v = t.lat_ns.clone();
    v.sort_unstable();
    let rank = |q: f64| {
        let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
        v[k - 1] as f64 / 1000.0
    };
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64 / 1000.0;
    Ok(serde_json::json!({
        "subject": format!("{:?}", a.subject).to_lowercase(),
        "n": v.len(),
        "rate_hz": a.rate_hz,
        "p50_us": rank(0.50),
        "p99_us": rank(0.99),
        "p999_us": rank(0.999),
        "max_us": v[v.len() - 1] as f64 / 1000.0,
        "min_us": v[0] as f64 / 1000.0,
        "mean_us": mean,
        "unanswered": t.unanswered,
        "extra_answers": t.extra,
        "ambiguous_pairs": t.ambiguous,
        "own_trigger_missing": t.own_missing,
        "late_slots": t.late_slots,
        "driver_rx_drops": t.rx_drops.max(t.tx_drops),
        "active_answers": t.active,
        "left_active": t.left_active,
        "throttle_max_pct": t.throttle_max_pct,
        "wall_s": wall_s,
        "measured_s": measured_s,
        "effective_rate_hz": triggers / measured_s,
        "frames_asked": a.frames,
        "capped": capped,
    }))
}

/// The kernel timestamp of our own last trigger, read back on the sending socket.
fn own_trigger(tx: &RawCan, t: &mut Tally) -> Result<Option<u64>> {
    let mut got = None;
    let mut note = |r: &Rx, got: &mut Option<u64>| {
        t.tx_drops = t.tx_drops.max(r.drops);
        if r.own {
            *got = Some(r.t_ns);
        } else {
            t.last_foreign_ns = t.last_foreign_ns.max(r.t_ns);
        }
    };
    // Own copies are queued when write returns; foreign frames on the trigger ID (a bad-CRC
    // generator) are skipped by MSG_CONFIRM.
    let until = Instant::now() + Duration::from_millis(20);
    loop {
        match tx.recv_now()? {
            Some(r) => note(&r, &mut got),
            None => {
                if got.is_some() || Instant::now() > until {
                    return Ok(got);
                }
                if let Some(r) = tx.recv(Some(Duration::from_millis(1)))? {
                    note(&r, &mut got);
                }
            }
        }
    }
}

fn main() {
    let out = parse_args().and_then(|a| match a {
        Some(a) => run(&a).map(Some),
        None => Ok(None),
    });
    match out {
        Ok(Some(v)) => println!("{v}"),
        Ok(None) => {}
        Err(e) => {
            eprintln!("bench_latency_driver: {e:#}");
            std::process::exit(1);
        }
    }
}

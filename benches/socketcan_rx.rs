//! What the SocketCAN receive path costs, and whether the kernel's drop counter can be read on
//! demand instead of per frame: the figures behind the choice in `src/can/socketcan/mod.rs`.
//!
//! Needs vcan0, so it runs in the VM:
//! `CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$PWD/scripts/vcan-vm --" cargo bench --features vcan-tests --bench socketcan_rx`
//!
//! 1. Drops: a receiver with a small buffer is flooded with N frames it does not read, then
//!    drained; the per-frame `SO_RXQ_OVFL` count of the last frame, `SO_MEMINFO`'s
//!    `SK_MEMINFO_DROPS` and N minus the frames read are printed side by side, then the same
//!    after one more frame.
//! 2. Cost per frame of one receive: the crate's `read_frame_with_timestamps` (what the
//!    transport uses) against a hand-written `recvmsg` that also parses `SO_RXQ_OVFL` (what it
//!    used before), in batches of frames queued by a sender on the same interface.
//! 3. Cost of one `getsockopt(SO_MEMINFO)`, the price of reading the counter on demand.

use std::hint::black_box;
use std::mem::{size_of, zeroed};
use std::os::fd::{AsRawFd, OwnedFd, RawFd};
use std::time::Instant;

use socket2::{Domain, Protocol, SockAddr, Type};
use socketcan::{
    CanAddr, CanDataFrame, CanFdSocket, EmbeddedFrame, Socket as _, SocketOptions, StandardId,
};

const SO_MEMINFO: libc::c_int = 55;

fn open(iface: &str, ovfl: bool, rcvbuf: Option<usize>) -> CanFdSocket {
    let raw = socket2::Socket::new(
        Domain::from(libc::AF_CAN),
        Type::RAW.nonblocking(),
        Some(Protocol::from(libc::CAN_RAW)),
    )
    .expect("socket(PF_CAN)");
    if let Some(n) = rcvbuf {
        raw.set_recv_buffer_size(n).expect("SO_RCVBUF");
    }
    let s = CanFdSocket::from(OwnedFd::from(raw));
    s.set_socket_option_int(libc::SOL_CAN_RAW, libc::CAN_RAW_FD_FRAMES, 1)
        .expect("CAN_RAW_FD_FRAMES");
    s.set_recv_timestamp(true).expect("SO_TIMESTAMPNS");
    if ovfl {
        s.set_socket_option_int(libc::SOL_SOCKET, libc::SO_RXQ_OVFL, 1)
            .expect("SO_RXQ_OVFL");
    }
    let addr = CanAddr::from_iface(iface).expect("vcan0 missing: run through scripts/vcan-vm");
    s.as_raw_socket().bind(&SockAddr::from(addr)).expect("bind");
    s
}

fn meminfo_drops(s: &CanFdSocket) -> u32 {
    let mut buf = [0u8; 4 * (libc::SK_MEMINFO_DROPS as usize + 1)];
    let n = s
        .get_socket_option_bytes(libc::SOL_SOCKET, SO_MEMINFO, &mut buf)
        .expect("SO_MEMINFO");
    let at = 4 * libc::SK_MEMINFO_DROPS as usize;
    assert!(n >= at + 4, "SO_MEMINFO without SK_MEMINFO_DROPS");
    u32::from_ne_bytes(buf[at..at + 4].try_into().unwrap())
}

#[repr(C, align(8))]
struct CmsgBuf([u8; 128]);

/// The transport's former receive: one recvmsg, timestamp and drop count from the control
/// messages. Returns `None` on EAGAIN.
fn recv_ovfl(fd: RawFd) -> Option<(usize, u64, Option<u32>)> {
    let mut buf = [0u8; 72];
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr().cast(),
        iov_len: buf.len(),
    };
    let mut ctrl = CmsgBuf([0; 128]);
    // SAFETY: an all-zero msghdr is valid; the pointers set below outlive the call.
    let mut msg: libc::msghdr = unsafe { zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctrl.0.as_mut_ptr().cast();
    msg.msg_controllen = ctrl.0.len() as _;
    // SAFETY: `msg` describes valid buffers.
    let n = unsafe { libc::recvmsg(fd, &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return None;
    }
    let (mut t_ns, mut drops) = (0, None);
    // SAFETY: walking the control buffer the kernel filled with the libc CMSG macros; each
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
                    drops = Some(std::ptr::read_unaligned(data.cast::<u32>()));
                }
                _ => {}
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
    }
    Some((n as usize, t_ns, drops))
}

fn frame(i: u32) -> CanDataFrame {
    let id = StandardId::new((i % 0x7FF) as u16).unwrap();
    CanDataFrame::new(id, &i.to_le_bytes()).unwrap()
}

fn send(tx: &CanFdSocket, n: u32) {
    for i in 0..n {
        // vcan hands each frame to the receive backlog at once; a full one (ENOBUFS) waits.
        while let Err(e) = tx.write_frame(&frame(i)) {
            assert_eq!(e.raw_os_error(), Some(libc::ENOBUFS), "send on vcan0: {e}");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // cargo's bench discovery
    }
    let tx = open("vcan0", false, None);

    // 1. Drops counted both ways.
    const FLOOD: u32 = 2000;
    let rx = open("vcan0", true, Some(4096));
    send(&tx, FLOOD);
    let (mut got, mut last_ovfl) = (0u32, None);
    while let Some((_, _, d)) = recv_ovfl(rx.as_raw_fd()) {
        got += 1;
        last_ovfl = d.or(last_ovfl);
    }
    let show = |d: Option<u32>| d.map_or("none (no cmsg: 0)".to_string(), |d| d.to_string());
    println!(
        "drops after {FLOOD} frames into a 4 KiB receive buffer: read {got}, \
         {FLOOD} - read = {}, SO_RXQ_OVFL of the last frame read = {}, SO_MEMINFO drops = {}",
        FLOOD - got,
        show(last_ovfl),
        meminfo_drops(&rx)
    );
    // The kernel attaches SO_RXQ_OVFL only to frames queued after a drop: the count shows up
    // with the next frame that arrives.
    send(&tx, 1);
    let next = recv_ovfl(rx.as_raw_fd()).expect("the frame after the flood");
    println!(
        "one more frame sent after the drain: its SO_RXQ_OVFL = {}, SO_MEMINFO drops = {}",
        show(next.2),
        meminfo_drops(&rx)
    );
    drop(rx);

    // 2. Receive cost per frame, batches of 100 (well inside the default receive buffer).
    const BATCH: u32 = 100;
    const ROUNDS: usize = 200;
    let crate_rx = open("vcan0", false, None);
    let ovfl_rx = open("vcan0", true, None);
    let (mut t_crate, mut t_ovfl) = (Vec::new(), Vec::new());
    for _ in 0..ROUNDS {
        send(&tx, BATCH);
        let t0 = Instant::now();
        let mut n = 0;
        while let Ok((f, ts)) = crate_rx.read_frame_with_timestamps() {
            black_box((f, ts));
            n += 1;
        }
        let t1 = Instant::now();
        let mut m = 0;
        while let Some(p) = recv_ovfl(ovfl_rx.as_raw_fd()) {
            black_box(p);
            m += 1;
        }
        let t2 = Instant::now();
        assert_eq!((n, m), (BATCH, BATCH), "frames lost in the cost run");
        t_crate.push((t1 - t0).as_nanos() as f64 / f64::from(BATCH));
        t_ovfl.push((t2 - t1).as_nanos() as f64 / f64::from(BATCH));
    }
    println!(
        "receive, ns per frame (median of {ROUNDS} batches of {BATCH}): \
         crate read_frame_with_timestamps {:.0}, custom recvmsg with SO_RXQ_OVFL {:.0}",
        median(&mut t_crate),
        median(&mut t_ovfl)
    );

    // 3. One on-demand read of the counter.
    const READS: u32 = 20_000;
    let t0 = Instant::now();
    for _ in 0..READS {
        black_box(meminfo_drops(&crate_rx));
    }
    println!(
        "getsockopt(SO_MEMINFO), ns per call (mean of {READS}): {:.0}",
        t0.elapsed().as_nanos() as f64 / f64::from(READS)
    );
}

//! Opening the socket, and two reads the `socketcan` crate has no call for.
//!
//! The socket is made unbound with `socket2` (the crate's own `open` binds first, and frames
//! that arrive between `bind` and `CAN_RAW_FILTER` would slip past the filter), handed to the
//! crate as [`CanFdSocket::from(OwnedFd)`](socketcan::CanFdSocket), configured through its
//! [`SocketOptions`], then bound with a [`CanAddr`].
//!
//! Custom, because the crate has no such call: [`iface_up`] (`SIOCGIFFLAGS`; the crate only
//! knows interface state through netlink, which `RestrictAddressFamilies=AF_CAN AF_UNIX` in the
//! shipped unit forbids) and [`rx_drops`] (`SO_MEMINFO`, read with the crate's safe
//! `get_socket_option_bytes`).

use std::io;
use std::os::fd::{AsRawFd, OwnedFd};

use socket2::{Domain, Protocol, SockAddr, Type};
use socketcan::{CanAddr, CanFdSocket, CanFilter, Socket as _, SocketOptions};

/// Why a socket could not be opened.
#[derive(Debug)]
pub enum OpenError {
    /// No interface of that name.
    NoSuchInterface,
    /// The interface exists but is not a CAN interface (bind gave `ENODEV`).
    NotCan,
    /// A system call failed.
    Io(&'static str, io::Error),
}

/// The interface index of `iface`, or `None` when no such interface exists.
pub fn ifindex(iface: &str) -> Option<u32> {
    if iface.is_empty() || iface.len() >= libc::IFNAMSIZ {
        return None;
    }
    CanAddr::from_iface(iface).ok().map(|a| a.ifindex())
}

/// Opens a non-blocking CAN_RAW socket on `iface` with FD frames, kernel timestamps, the given
/// receive filters (`None`: all frames) and error-class mask, then binds it.
/// Returns the socket and the interface index it is bound to.
pub fn open(
    iface: &str,
    filters: Option<&[(u32, u32)]>,
    err_mask: u32,
) -> Result<(CanFdSocket, u32), OpenError> {
    let idx = ifindex(iface).ok_or(OpenError::NoSuchInterface)?;
    // socket2 sets SOCK_CLOEXEC itself; non-blocking because the receiver waits in tokio and
    // the sender must never block the control thread.
    let raw = socket2::Socket::new(
        Domain::from(libc::AF_CAN),
        Type::RAW.nonblocking(),
        Some(Protocol::from(libc::CAN_RAW)),
    )
    .map_err(|e| OpenError::Io("socket(PF_CAN) (kernel without CAN support?)", e))?;
    let sock = CanFdSocket::from(OwnedFd::from(raw));
    let io = |op| move |e| OpenError::Io(op, e);
    if let Some(list) = filters {
        let list: Vec<CanFilter> = list.iter().map(|&f| CanFilter::from(f)).collect();
        // An empty list is a null filter: the kernel then delivers no frames, only errors.
        sock.set_filters(&list)
            .map_err(io("setsockopt(CAN_RAW_FILTER)"))?;
    }
    sock.set_error_filter(err_mask)
        .map_err(io("setsockopt(CAN_RAW_ERR_FILTER)"))?;
    sock.set_socket_option_int(libc::SOL_CAN_RAW, libc::CAN_RAW_FD_FRAMES, 1)
        .map_err(io("setsockopt(CAN_RAW_FD_FRAMES)"))?;
    sock.set_recv_timestamp(true)
        .map_err(io("setsockopt(SO_TIMESTAMPNS)"))?;
    if let Err(e) = sock
        .as_raw_socket()
        .bind(&SockAddr::from(CanAddr::new(idx)))
    {
        return Err(match e.raw_os_error() {
            Some(libc::ENODEV) => {
                if ifindex(iface).is_some() {
                    OpenError::NotCan
                } else {
                    OpenError::NoSuchInterface
                }
            }
            _ => OpenError::Io("bind", e),
        });
    }
    Ok((sock, idx))
}

/// The socket's count of frames the kernel dropped because its receive queue was full
/// (`sk_drops`, the same counter `SO_RXQ_OVFL` would attach to each frame), read now with
/// `SO_MEMINFO`. `None` if the kernel does not report it.
pub fn rx_drops(sock: &CanFdSocket) -> io::Result<Option<u32>> {
    const VARS: usize = libc::SK_MEMINFO_DROPS as usize + 1;
    let mut buf = [0u8; 4 * VARS];
    let n = sock.get_socket_option_bytes(libc::SOL_SOCKET, SO_MEMINFO, &mut buf)?;
    let at = 4 * libc::SK_MEMINFO_DROPS as usize;
    Ok(buf
        .get(at..at + 4)
        .filter(|_| n >= at + 4)
        .map(|b| u32::from_ne_bytes([b[0], b[1], b[2], b[3]])))
}

/// `SO_MEMINFO`: 55 in `asm-generic/socket.h` (x86, arm, riscv) and on mips; sparc's differs
/// and is no target of this daemon. Not exported by the `libc` crate for linux-gnu.
const SO_MEMINFO: libc::c_int = 55;

/// `struct ifreq` as `SIOCGIFFLAGS` uses it: the name, then `ifru_flags` at the start of the
/// union, padded to the kernel's size.
#[repr(C)]
struct IfreqFlags {
    name: [libc::c_char; libc::IFNAMSIZ],
    flags: libc::c_short,
    _pad: [u8; 22],
}
const _: () = assert!(size_of::<IfreqFlags>() == size_of::<libc::ifreq>());

/// True when `iface` is administratively up (`IFF_UP`), asked through `sock` (any socket of
/// the same network namespace would do).
pub fn iface_up(sock: &CanFdSocket, iface: &str) -> io::Result<bool> {
    let mut req = IfreqFlags {
        name: [0; libc::IFNAMSIZ],
        flags: 0,
        _pad: [0; 22],
    };
    // The name stays NUL-terminated: at most IFNAMSIZ - 1 bytes are copied.
    for (d, s) in req
        .name
        .iter_mut()
        .zip(iface.bytes().take(libc::IFNAMSIZ - 1))
    {
        *d = s as libc::c_char;
    }
    // SAFETY: `req` is a live, initialised struct of the kernel's `ifreq` size and layout for
    // SIOCGIFFLAGS, which reads the name and writes only `flags`.
    let r = unsafe {
        libc::ioctl(
            sock.as_raw_fd(),
            libc::SIOCGIFFLAGS as _,
            &mut req as *mut IfreqFlags,
        )
    };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(libc::c_int::from(req.flags) & libc::IFF_UP != 0)
}

/// Waits up to `timeout` for `sock` to be readable or in error (`ppoll`); false on timeout.
/// An error condition (the interface went down: `sk_err`) counts as readable: the next read
/// returns it.
pub fn wait_readable(sock: &CanFdSocket, timeout: std::time::Duration) -> io::Result<bool> {
    let mut pfd = libc::pollfd {
        fd: sock.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let secs = timeout.as_secs().min(libc::time_t::MAX as u64);
    let ts = libc::timespec {
        tv_sec: secs as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    match r {
        r if r < 0 => Err(io::Error::last_os_error()),
        0 => Ok(false),
        _ => Ok(true),
    }
}

/// Datagrams one [`recv_batch`] reads at most.
pub const BATCH: usize = 8;

/// Room for the `SCM_TIMESTAMPNS` control message (and any the kernel adds), aligned as
/// `cmsghdr` needs.
#[repr(C, align(8))]
#[derive(Clone, Copy)]
struct Ctrl([u8; 64]);

/// What one [`recv_batch`] read: the raw frames, their byte counts (`CAN_MTU`, `CANFD_MTU`;
/// anything else is no frame; 0 when the control messages were truncated) and their kernel
/// receive times (`SO_TIMESTAMPNS`, ns since the Unix epoch, `None` if absent).
pub struct Batch {
    frames: [libc::canfd_frame; BATCH],
    ctrl: [Ctrl; BATCH],
    /// Bytes of each datagram.
    pub len: [usize; BATCH],
    /// Kernel receive time of each datagram.
    pub t_ns: [Option<u64>; BATCH],
}

impl Batch {
    /// An empty batch (allocate once, reuse).
    pub fn new() -> Box<Self> {
        Box::new(Batch {
            // SAFETY: canfd_frame is plain old data; all zeroes is a valid value.
            frames: unsafe { std::mem::zeroed() },
            ctrl: [Ctrl([0; 64]); BATCH],
            len: [0; BATCH],
            t_ns: [None; BATCH],
        })
    }

    /// Datagram `i` as the crate's frame, if it is one.
    pub fn frame(&self, i: usize) -> Option<socketcan::CanAnyFrame> {
        let f = &self.frames[i];
        match self.len[i] {
            libc::CANFD_MTU => Some((*f).into()),
            libc::CAN_MTU => {
                // SAFETY: can_frame is the first CAN_MTU bytes of canfd_frame (linux/can.h:
                // same header, `len` in the same place, 8 data bytes), both plain old data.
                let c: libc::can_frame = unsafe { std::ptr::read(f as *const _ as *const _) };
                Some(c.into())
            }
            _ => None,
        }
    }
}

/// How a [`recv_batch`] treats an empty queue.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Empty {
    /// `WouldBlock` at once (`MSG_DONTWAIT`).
    Return,
    /// Wait for the first datagram, up to the socket's `SO_RCVTIMEO` (then `WouldBlock`),
    /// and take the rest without waiting (`MSG_WAITFORONE`). Needs a blocking descriptor.
    WaitForOne,
}

/// The kernel's timer tick as `SO_RCVTIMEO` rounds to it: a 1 us timeout set and read back
/// (the kernel keeps whole ticks). Leaves no timeout set. `None` if the socket will not say.
pub fn timeout_tick(sock: &CanFdSocket) -> Option<std::time::Duration> {
    sock.set_read_timeout(std::time::Duration::from_micros(1))
        .ok()?;
    let tick = sock.read_timeout().ok().flatten();
    sock.set_read_timeout(None).ok()?;
    tick.filter(|t| !t.is_zero())
}

/// Reads every queued datagram, up to [`BATCH`], with one `recvmmsg`: the frame-triggered
/// loop takes what a wake-up brought in one system call, and a batch shorter than [`BATCH`]
/// says the queue was empty (no read that fails with `EAGAIN` is needed). `WouldBlock` when
/// nothing is queued, or for [`Empty::WaitForOne`] when nothing came within `SO_RCVTIMEO`.
pub fn recv_batch(sock: &CanFdSocket, b: &mut Batch, empty: Empty) -> io::Result<usize> {
    // SAFETY: plain old data, zeroes are valid (null pointers, zero lengths) until set below.
    let mut iov: [libc::iovec; BATCH] = unsafe { std::mem::zeroed() };
    let mut msgs: [libc::mmsghdr; BATCH] = unsafe { std::mem::zeroed() };
    for i in 0..BATCH {
        iov[i] = libc::iovec {
            iov_base: (&mut b.frames[i] as *mut libc::canfd_frame).cast(),
            iov_len: size_of::<libc::canfd_frame>(),
        };
        let h = &mut msgs[i].msg_hdr;
        h.msg_iov = &mut iov[i];
        h.msg_iovlen = 1;
        h.msg_control = b.ctrl[i].0.as_mut_ptr().cast();
        h.msg_controllen = size_of::<Ctrl>() as _;
    }
    let flags = match empty {
        Empty::Return => libc::MSG_DONTWAIT,
        Empty::WaitForOne => libc::MSG_WAITFORONE,
    };
    // SAFETY: BATCH valid headers, each pointing at live buffers of the given lengths (in `b`
    // and `iov`, which outlive the call); no timeout pointer.
    let n = unsafe {
        libc::recvmmsg(
            sock.as_raw_fd(),
            msgs.as_mut_ptr(),
            BATCH as libc::c_uint,
            flags,
            std::ptr::null_mut(),
        )
    };
    if n < 0 {
        return Err(io::Error::last_os_error());
    }
    let n = n as usize;
    for (i, m) in msgs.iter().enumerate().take(n) {
        let h = &m.msg_hdr;
        b.t_ns[i] = None;
        b.len[i] = if h.msg_flags & (libc::MSG_CTRUNC | libc::MSG_TRUNC) != 0 {
            0
        } else {
            m.msg_len as usize
        };
        // SAFETY: the kernel filled `msg_controllen` bytes of this header's control buffer;
        // the CMSG macros stay within it.
        unsafe {
            let mut c = libc::CMSG_FIRSTHDR(h);
            while !c.is_null() {
                let min = libc::CMSG_LEN(size_of::<libc::timespec>() as u32) as usize;
                if (*c).cmsg_level == libc::SOL_SOCKET
                    && (*c).cmsg_type == libc::SO_TIMESTAMPNS
                    && (*c).cmsg_len as usize >= min
                {
                    let ts: libc::timespec =
                        std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<libc::timespec>());
                    b.t_ns[i] = Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64);
                }
                c = libc::CMSG_NXTHDR(h, c);
            }
        }
    }
    Ok(n)
}

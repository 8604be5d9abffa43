//! The mapping between this crate's [`Frame`]/[`ErrorReport`] and the `socketcan` crate's
//! frame and error types, and of socket errors to transport outcomes. Pure: tested without a
//! kernel.

use socketcan::errors::ControllerProblems;
use socketcan::{CanAnyFrame, CanError, CanErrorFrame, EmbeddedFrame, Frame as _};

use crate::can::bus::{DropReason, ErrorReport, FrameId, RxFilter};
use crate::can::frame::{Frame, FrameKind};

const EFF_FLAG: u32 = 0x8000_0000;
const SFF_MASK: u32 = 0x0000_07FF;
const EFF_MASK: u32 = 0x1FFF_FFFF;

/// The kernel's `struct can_frame` (16 bytes) or `struct canfd_frame` (72 bytes) for `frame`
/// (linux/can.h): `can_id` in host order with `CAN_EFF_FLAG`/`CAN_RTR_FLAG`, `len` (a remote
/// frame's requested DLC), `flags` (FD: `CANFD_FDF`, as the crate sets it, with BRS and ESI),
/// two reserved bytes, the data. Built here, not by the crate, so that the send can say
/// `MSG_DONTWAIT` itself: the crate's write relies on the descriptor's `O_NONBLOCK`, which
/// the frame-triggered loop's blocking receive clears (see `rx.rs`).
pub fn kernel_bytes(frame: &Frame) -> ([u8; libc::CANFD_MTU], usize) {
    let mut b = [0u8; libc::CANFD_MTU];
    let mut id = frame.id();
    if frame.is_extended() {
        id |= EFF_FLAG;
    }
    let (len, flags, mtu) = match frame.kind() {
        FrameKind::Data => (frame.len(), 0, libc::CAN_MTU),
        FrameKind::Remote => {
            id |= libc::CAN_RTR_FLAG;
            (frame.len(), 0, libc::CAN_MTU)
        }
        FrameKind::Fd { brs, esi } => {
            let mut f = libc::CANFD_FDF as u8;
            if brs {
                f |= libc::CANFD_BRS as u8;
            }
            if esi {
                f |= libc::CANFD_ESI as u8;
            }
            (frame.len(), f, libc::CANFD_MTU)
        }
    };
    b[0..4].copy_from_slice(&id.to_ne_bytes());
    b[4] = len as u8;
    b[5] = flags;
    let data = frame.data();
    b[8..8 + data.len()].copy_from_slice(data);
    (b, mtu)
}

/// What one received datagram was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decoded {
    /// A data, remote or FD frame.
    Frame(Frame),
    /// An error frame from the controller driver.
    Error(CanErrorFrame),
    /// Not a frame this transport can represent.
    Malformed,
}

/// Reads one frame as the crate delivered it.
pub fn decode(frame: CanAnyFrame) -> Decoded {
    let (id, ext) = (frame.raw_id(), frame.is_extended());
    let built = match frame {
        CanAnyFrame::Error(e) => return Decoded::Error(e),
        CanAnyFrame::Normal(f) => Frame::new(id, ext, f.data()),
        // The crate clamps a classic length to 8; a remote frame's DLC is its only content.
        CanAnyFrame::Remote(f) => match u8::try_from(f.dlc()) {
            Ok(dlc) => Frame::remote(id, ext, dlc),
            Err(_) => return Decoded::Malformed,
        },
        CanAnyFrame::Fd(f) => Frame::fd(id, ext, f.data(), f.is_brs(), f.is_esi()),
    };
    match built {
        Ok(f) => Decoded::Frame(f),
        Err(_) => Decoded::Malformed,
    }
}

/// An error frame decoded by the crate ([`CanError`]: one cause per class bit, in the
/// kernel's bit order), as this crate's transport-neutral [`ErrorReport`]. A facet (controller,
/// protocol, transceiver, counters) is filled only when its class bit is set: the kernel leaves
/// the other data bytes undefined. `classes` keeps every class bit, known or not.
pub fn error_report(frame: CanErrorFrame, t_ns: u64) -> (ErrorReport, CanError) {
    let classes = frame.error_bits();
    let err = frame.into_error();
    let protocol = err.protocol().map_or([0, 0], |(types, location)| {
        [types.bits(), location.as_raw()]
    });
    let transceiver = err.transceiver().map_or(0, |(canh, canl)| {
        canh.map_or(0, |h| h as u8) | canl.map_or(0, |l| l as u8)
    });
    let report = ErrorReport {
        t_ns,
        classes,
        controller: err.controller().map_or(0, |p: ControllerProblems| p.bits()),
        protocol,
        transceiver,
        counters: err.counters(),
    };
    (report, err)
}

/// The kernel receive filters (`struct can_filter` pairs `(can_id, can_mask)`) for `filter`;
/// `None` means accept everything. Each identifier matches exactly, standard and extended
/// kept apart; data, remote and FD frames of that identifier all pass.
pub fn kernel_filters(filter: &RxFilter) -> Option<Vec<(u32, u32)>> {
    match filter {
        RxFilter::All => None,
        RxFilter::Ids(ids) => Some(
            ids.iter()
                .map(|&FrameId { id, extended }| {
                    if extended {
                        (id | EFF_FLAG, EFF_MASK | EFF_FLAG)
                    } else {
                        (id, SFF_MASK | EFF_FLAG)
                    }
                })
                .collect(),
        ),
    }
}

/// How a failed `write` is reported: `Some(reason)` drops the frame (counted), `None` is a
/// real error.
pub fn send_errno(errno: i32) -> Option<DropReason> {
    match errno {
        // ENOBUFS: the interface's queue is full (the usual case on real CAN); EAGAIN: the
        // socket's send buffer is full.
        libc::ENOBUFS | libc::EAGAIN => Some(DropReason::QueueFull),
        // ENETDOWN: interface down; ENXIO/ENODEV: the bound interface is gone.
        libc::ENETDOWN | libc::ENXIO | libc::ENODEV => Some(DropReason::Down),
        _ => None,
    }
}

/// What a failed receive means.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecvFailure {
    /// Try again (`EINTR`, `EAGAIN`).
    Retry,
    /// The interface went down; the socket stays bound and works again once it is up.
    Down,
    /// The interface was unregistered; the socket is unbound and must be replaced.
    Gone,
    /// Anything else.
    Fatal,
}

/// Classifies a receive `errno`.
pub fn recv_errno(errno: i32) -> RecvFailure {
    match errno {
        libc::EINTR | libc::EAGAIN => RecvFailure::Retry,
        libc::ENETDOWN => RecvFailure::Down,
        libc::ENODEV | libc::ENXIO => RecvFailure::Gone,
        _ => RecvFailure::Fatal,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use socketcan::id::FdFlags;
    use socketcan::{CanDataFrame, CanFdFrame, CanRemoteFrame, ExtendedId, Id, StandardId};

    /// `frame` as the crate's frame (the tests build received datagrams with it). `None` only if
    /// the crate refuses what [`Frame`] already validated (identifier range, length), i.e. never
    /// for a built frame.
    fn encode(frame: &Frame) -> Option<CanAnyFrame> {
        let id: Id = if frame.is_extended() {
            ExtendedId::new(frame.id())?.into()
        } else {
            StandardId::new(u16::try_from(frame.id()).ok()?)?.into()
        };
        Some(match frame.kind() {
            FrameKind::Data => CanDataFrame::new(id, frame.data())?.into(),
            // For a remote frame the length is the requested DLC.
            FrameKind::Remote => CanRemoteFrame::new_remote(id, frame.len())?.into(),
            FrameKind::Fd { brs, esi } => {
                let mut flags = FdFlags::empty();
                flags.set(FdFlags::BRS, brs);
                flags.set(FdFlags::ESI, esi);
                // The crate sets FDF itself (Linux >= 6.0 marks every FD frame with it; older
                // kernels ignore it).
                CanFdFrame::with_flags(id, frame.data(), flags)?.into()
            }
        })
    }

    use crate::can::bus::{err_class, err_crtl, BusState};

    fn round_trip(f: Frame) -> Decoded {
        decode(encode(&f).expect("every built frame encodes"))
    }

    // What reaches the kernel: the crate's id word (flags as in linux/can.h), length and FD
    // flags.
    #[test]
    fn classic_layout() {
        let f = encode(&Frame::standard(0x123, &[0xDE, 0xAD]).unwrap()).unwrap();
        assert!(matches!(f, CanAnyFrame::Normal(_)));
        assert_eq!(
            (f.id_word(), f.len(), f.data()),
            (0x123, 2, &[0xDE, 0xAD][..])
        );
        let e = encode(&Frame::new(0x18DA_F110, true, &[]).unwrap()).unwrap();
        assert_eq!(e.id_word(), 0x18DA_F110 | 0x8000_0000);
        // An extended id that fits 11 bits stays extended.
        let small = encode(&Frame::new(0x10, true, &[]).unwrap()).unwrap();
        assert_eq!(small.id_word(), 0x10 | 0x8000_0000);
        let r = encode(&Frame::remote(0x7FF, false, 3).unwrap()).unwrap();
        assert!(matches!(r, CanAnyFrame::Remote(_)));
        assert_eq!((r.id_word(), r.dlc()), (0x7FF | 0x4000_0000, 3));
    }

    #[test]
    fn fd_layout() {
        let f = encode(&Frame::fd(0x42, false, &[7; 12], true, true).unwrap()).unwrap();
        let CanAnyFrame::Fd(fd) = f else {
            panic!("{f:?}")
        };
        assert_eq!(fd.flags(), FdFlags::FDF | FdFlags::BRS | FdFlags::ESI);
        assert_eq!((fd.len(), fd.data()), (12, &[7; 12][..]));
        let plain = encode(&Frame::fd(0x42, false, &[1; 8], false, false).unwrap()).unwrap();
        let CanAnyFrame::Fd(plain) = plain else {
            panic!("an FD frame of 8 bytes is still FD: {plain:?}")
        };
        assert_eq!(plain.flags(), FdFlags::FDF);
    }

    #[test]
    fn frames_round_trip() {
        for f in [
            Frame::standard(0, &[]).unwrap(),
            Frame::standard(0x7FF, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            Frame::new(0x1FFF_FFFF, true, &[9]).unwrap(),
            Frame::new(0x7FF, true, &[9]).unwrap(),
            Frame::remote(0x10, true, 8).unwrap(),
            Frame::remote(0x10, false, 0).unwrap(),
            Frame::fd(0x10, false, &[3; 64], false, false).unwrap(),
            Frame::fd(0x1234, true, &[], true, false).unwrap(),
            Frame::fd(0x1234, true, &[5; 48], false, true).unwrap(),
        ] {
            assert_eq!(round_trip(f), Decoded::Frame(f), "{f:?}");
        }
    }

    fn report(can_id: u32, data: &[u8]) -> ErrorReport {
        let frame = CanErrorFrame::new_error(can_id, data).unwrap();
        // Through the same path as a received frame.
        let Decoded::Error(frame) = decode(CanAnyFrame::from(frame)) else {
            panic!("not an error frame")
        };
        error_report(frame, 7).0
    }

    // Error frames as linux/can/error.h defines them and drivers (can_bus_off(),
    // can_change_state() in drivers/net/can/dev) send them: the same reports
    // ErrorReport::decode gives for the in-memory bus.
    #[test]
    fn error_frames_decode_like_the_kernel_header() {
        let warn = report(0x2000_0004, &[0, err_crtl::TX_WARNING]);
        assert_eq!(
            warn,
            ErrorReport::decode(0x2000_0004, &[0, 0x08, 0, 0, 0, 0, 0, 0], 7)
        );
        assert_eq!(warn.state(), Some(BusState::ErrorWarning));
        let passive = report(
            err_class::CRTL | err_class::CNT,
            &[0, err_crtl::TX_PASSIVE, 0, 0, 0, 0, 0x90, 0x85],
        );
        assert_eq!(passive.counters, Some((0x90, 0x85)));
        assert_eq!(passive.state(), Some(BusState::ErrorPassive));
        let off = report(err_class::BUSOFF, &[]);
        assert_eq!(
            (off.classes, off.state()),
            (err_class::BUSOFF, Some(BusState::BusOff))
        );
        let rs = report(err_class::RESTARTED, &[]);
        assert!(rs.restarted());
        assert_eq!(rs.state(), Some(BusState::Active));
        // Protocol (bit-stuffing in the data section) and transceiver (CANH and CANL no wire,
        // as etas_es58x sends it): raw bytes kept.
        let prot = report(err_class::PROT | err_class::TRX, &[0, 0, 0x04, 0x0A, 0x44]);
        assert_eq!((prot.protocol, prot.transceiver), ([0x04, 0x0A], 0x44));
        // An unknown class bit is kept; no counters without CAN_ERR_CNT.
        let odd = report(0x0400 | err_class::ACK, &[0, 0, 0, 0, 0, 0, 1, 2]);
        assert_eq!((odd.classes, odd.counters), (0x0420, None));
        assert_eq!(odd.state(), None);
    }

    #[test]
    fn a_facet_without_its_class_bit_is_not_read() {
        // Byte 1 is undefined unless CAN_ERR_CRTL is set: not reported as controller status.
        let r = report(err_class::ACK, &[0, err_crtl::TX_PASSIVE]);
        assert_eq!((r.controller, r.state()), (0, None));
    }

    #[test]
    fn filters_are_exact_per_format() {
        assert_eq!(kernel_filters(&RxFilter::All), None);
        let f = kernel_filters(&RxFilter::Ids(vec![
            FrameId::standard(0x100),
            FrameId::extended(0x100),
        ]))
        .unwrap();
        assert_eq!(f, vec![(0x100, 0x8000_07FF), (0x8000_0100, 0x9FFF_FFFF)]);
        // The kernel's match rule: (received_id & mask) == (filter_id & mask).
        let matches = |(fid, m): (u32, u32), rid: u32| rid & m == fid & m;
        assert!(matches(f[0], 0x100));
        assert!(matches(f[0], 0x100 | 0x4000_0000)); // RTR
        assert!(!matches(f[0], 0x100 | EFF_FLAG));
        assert!(!matches(f[0], 0x101));
        assert!(matches(f[1], 0x100 | EFF_FLAG));
        assert!(!matches(f[1], 0x100));
    }

    #[test]
    fn errno_mapping() {
        assert_eq!(send_errno(libc::ENOBUFS), Some(DropReason::QueueFull));
        assert_eq!(send_errno(libc::EAGAIN), Some(DropReason::QueueFull));
        assert_eq!(send_errno(libc::ENETDOWN), Some(DropReason::Down));
        assert_eq!(send_errno(libc::EINVAL), None);
        assert_eq!(recv_errno(libc::ENETDOWN), RecvFailure::Down);
        assert_eq!(recv_errno(libc::ENODEV), RecvFailure::Gone);
        assert_eq!(recv_errno(libc::EINTR), RecvFailure::Retry);
        assert_eq!(recv_errno(libc::EBADF), RecvFailure::Fatal);
    }
}

//! The kernel's receive-queue drops, as the transport counts them.

use std::time::Duration;

use imcd::can::bus::{Bus, BusRx, BusTx, SendOutcome};
use imcd::can::{BusEvent, Frame, RxFilter};

use crate::support::{next_event, open, run};

/// A flood the node does not read in time, then silence: every frame is either received or
/// counted as dropped. (The per-frame `SO_RXQ_OVFL` count the transport used to read is only
/// attached to frames queued after a drop, so here, where none is, it said 0.)
#[test]
fn a_flood_then_silence_counts_every_lost_frame() {
    run(async {
        let (_unused_tx, mut rx) = open("vcan0", RxFilter::All).split();
        let (tx, _no_frames) = open("vcan0", RxFilter::Ids(vec![])).split();
        // Far more than a default receive buffer holds (a few hundred frames), none read yet.
        const N: u64 = 3000;
        for i in 0..N {
            let f = Frame::standard(0x321, &(i as u32).to_le_bytes()).unwrap();
            // A full transmit queue drops the frame: wait and send it again, so all N go out.
            while tx.try_send(&f).expect("send") != SendOutcome::Sent {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        let mut n = 0u64;
        while let Some(ev) = next_event(&mut rx, Duration::from_millis(500)).await {
            match ev {
                BusEvent::Frame(r) if r.frame.id() == 0x321 => n += 1,
                other => panic!("unexpected event {other:?}"),
            }
        }
        let s = rx.stats();
        assert!(
            s.rx_dropped > 0,
            "the flood did not overflow the queue: {s:?}"
        );
        assert_eq!(
            n + s.rx_dropped,
            N,
            "received {n}, counted as dropped {}",
            s.rx_dropped
        );
        assert_eq!(s.received, n, "{s:?}");
    })
}

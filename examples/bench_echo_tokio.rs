//! The bare tokio echo of `bench/parts/latency.sh`: the floor for a tokio receive path.
//!
//! A current-thread tokio runtime (as imcd's receive thread), one async SocketCAN socket
//! that receives only the trigger ID, and for every frame read one fixed frame written back
//! on the answer ID. No decoding, no checks, no second thread: what tokio itself costs.
//!
//! `bench_echo_tokio IFACE IN_ID_HEX OUT_ID_HEX` (e.g. `vcan0 210 100`); runs until killed.

use anyhow::{anyhow, Context, Result};
use socketcan::tokio::CanSocket;
use socketcan::{CanFilter, CanFrame, EmbeddedFrame, SocketOptions, StandardId};

fn hex_id(s: &str) -> Result<u16> {
    let v = u16::from_str_radix(s.trim_start_matches("0x"), 16)
        .with_context(|| format!("{s}: not a hex CAN ID"))?;
    if v > 0x7FF {
        return Err(anyhow!("{s}: not a standard (11-bit) CAN ID"));
    }
    Ok(v)
}

async fn echo(iface: &str, in_id: u16, out_id: u16) -> Result<()> {
    let sock = CanSocket::open(iface).with_context(|| format!("open {iface}"))?;
    sock.set_filters(&[CanFilter::new(u32::from(in_id), 0x7FF)])
        .context("CAN_RAW_FILTER")?;
    let id = StandardId::new(out_id).ok_or_else(|| anyhow!("bad ID"))?;
    let answer = CanFrame::new(id, &[0u8; 6]).ok_or_else(|| anyhow!("bad frame"))?;
    loop {
        sock.read_frame().await.context("read")?;
        sock.write_frame(answer).await.context("write")?;
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let run = || -> Result<()> {
        let [iface, a, b] = args.as_slice() else {
            return Err(anyhow!(
                "usage: bench_echo_tokio IFACE IN_ID_HEX OUT_ID_HEX"
            ));
        };
        let (in_id, out_id) = (hex_id(a)?, hex_id(b)?);
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .context("tokio runtime")?
            .block_on(echo(iface, in_id, out_id))
    };
    if let Err(e) = run() {
        eprintln!("bench_echo_tokio: {e:#}");
        std::process::exit(1);
    }
}

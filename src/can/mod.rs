//! The bus: frames, the DBC-driven codec (counters and CRC), transports (SocketCAN and an
//! in-memory bus for tests) and candump log files.
//!
//! Codec use: load the contract once with [`Dbc::from_file`], take the [`MessageCodec`]s you
//! need (clone them out), look up signal indices with [`MessageCodec::signal_index`], then in
//! the loop [`MessageCodec::encode`] / [`MessageCodec::decode`] with `f64` slices and feed each
//! decode outcome to that message's [`RxMonitor`]. None of the run-time calls allocate.

pub mod bus;
pub mod frame;
pub mod mem;
mod mem_queue;
pub mod socketcan;

pub use bus::{
    BlockingRx, Bus, BusError, BusEvent, BusRx, BusState, BusStats, BusTx, RxFilter, SendOutcome,
};
pub use frame::{Frame, FrameKind, Received};
pub mod candump;
pub mod codec;
pub mod contract;
pub mod crc;
pub mod dbc;
pub mod file;
pub mod log_csv;
pub mod signal;
pub mod validity;

pub use candump::{LogError, LogReader, LogRecord, LogWriter};
pub use codec::{CrcMismatch, DecodeError, DecodeInfo, EncodeError, MessageCodec};
pub use dbc::{Dbc, DbcError};
pub use log_csv::{decode_log_csv, CsvError, CsvSummary};
pub use signal::{ByteOrder, MuxRole, SignalCodec, SignalRole, ValueKind};
pub use validity::{RxConfig, RxEvent, RxMonitor, RxStats};

//! The offline tool's work (`imcctl`): closed-loop traces (from simulations and from candump
//! logs), their plots, offline replay of logs through the daemon's control loop, and the
//! offline loop on `plant/`'s realistic vehicle ([`realistic`], [`realistic_sweep`]). It sits at
//! the top of the layers, above `daemon/`, whose control loop it replays; nothing imports it.

pub mod compare;
pub mod fault_check;
pub mod log_trace;
pub mod monitor;
pub mod plot;
pub mod realistic;
pub mod realistic_sweep;
pub mod replay;
pub mod summary;
pub mod trace;
pub mod tune_plot;

pub use trace::{CsvWriter, Trace, TraceError};

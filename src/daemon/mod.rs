//! The `daemon` layer: configuration, the fixed-rate loop and its timing statistics, the pure
//! control tick (bus inputs -> controller -> safety envelope -> frames), the run-time wiring,
//! systemd notification and watchdog, real-time setup and logging.

pub mod actuator;
pub mod bus_inputs;
pub mod check;
pub mod clock;
pub mod config;
pub mod control_loop;
pub mod dbc_check;
pub mod exit;
pub mod files;
mod frame_source;
pub mod health;
pub mod histogram;
pub mod logging;
pub mod loop_thread;
pub mod notify;
pub mod robust_check;
pub mod rt;
pub mod run;
mod rx_task;
mod safe_stop;
pub mod setup;
pub mod shutdown;
pub mod signals;
pub mod structures;
pub mod ticker;

//! The vcan suite: imcd's SocketCAN transport against the real kernel, with can-utils
//! (`candump`, `cansend`, `canplayer`, `cangen`) as reference peers.
//!
//! Needs `vcan0` and `vcan1` and root (to take interfaces down). This machine's kernel has no
//! CAN, so `scripts/test` runs the suite inside a throwaway VM:
//!
//! ```sh
//! CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER="$PWD/scripts/vcan-vm --" \
//!     cargo test --features vcan-tests --test vcan
//! ```
//!
//! Without vcan0 every test FAILS and says why; nothing is skipped. The tests share the
//! interfaces, so each holds one lock for its whole run.

mod closed_loop;
mod codec;
mod daemon;
mod down_up;
mod errors;
mod filters;
mod monitor;
mod plant;
#[path = "../plant_support/mod.rs"]
mod plant_support;
mod queue_full;
mod rx_drops;
mod rx_timestamps;
mod structure;
mod support;
mod tx_candump;

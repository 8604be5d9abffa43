//! The safety envelope: the only path by which a command reaches the bus.
//!
//! Like comma.ai panda's safety layer beside openpilot's controls, it is kept apart from the
//! controller, is pure — [`Envelope::step`] maps (state, [`Inputs`]) to (state, [`Output`]) with
//! no I/O, no clock and no allocation — and imports no other imcd layer. Time is counted in
//! calls: the daemon calls `step` once per loop period (`period_s`) and sends `Output::command`.
//!
//! # One tick
//!
//! 1. Fault bits from the inputs ([`FaultBits`]): the bus layer's validity flags, bus state,
//!    loop health, foreign sender, config, send health (SEND_FAILED), a measured speed outside
//!    [`speed_min_mps`, `speed_max_mps`] or any non-finite speed, slip or set speed (RANGE),
//!    a non-finite request (CONTROLLER).
//! 2. Engage edge: `engage_request` counts only if it was absent on the previous tick, so a
//!    request held from before never engages. A fresh request is accepted iff no fault bit is
//!    set, the brake pedal is released, no cancel is present, and the set speed lies in
//!    [0, `speed_max_mps`]; otherwise `Output::refused` says why (first failing in that order).
//! 3. The supervisor's transition (table below).
//! 4. Traction control updates its drive factor from the slip (law in `traction.rs`).
//! 5. The command: shaped from the request while Active, the safe command otherwise.
//!
//! # State table
//!
//! Per state, the first row whose condition holds applies. "Fault" means any bit of
//! [`FaultBits::FAULTS`] this tick; "engage" means a fresh engage request accepted as above
//! (which implies no fault, no pedal, no cancel).
//!
//! | from    | condition            | to      | cause          |
//! |---------|----------------------|---------|----------------|
//! | Off     | FOREIGN_SENDER       | Fault   | `Faults(bits)` |
//! | Off     | any other fault      | Off     | —              |
//! | Off     | engage               | Active  | `Engage`       |
//! | Off     | otherwise (healthy)  | Standby | `Armed`        |
//! | Standby | fault                | Fault   | `Faults(bits)` |
//! | Standby | engage               | Active  | `Engage`       |
//! | Standby | otherwise            | Standby | —              |
//! | Active  | fault                | Fault   | `Faults(bits)` |
//! | Active  | brake pedal          | Standby | `BrakePedal`   |
//! | Active  | cancel               | Standby | `Cancel`       |
//! | Active  | otherwise            | Active  | — (an engage updates the set speed) |
//! | Fault   | engage               | Active  | `Engage`       |
//! | Fault   | otherwise            | Fault   | — (latched bits accumulate) |
//!
//! Off exists so that start-up, when no frame has arrived yet, is not a latched fault; a
//! foreign sender on imcd's command ID latches even then (never arm while another node owns
//! the ID). Fault is left only by a fresh engage on a healthy tick and goes straight to Active:
//! a second press via Standby would add nothing the first press did not already assert.
//!
//! # The command while Active
//!
//! - Both requests clamped to [0, max]; if both are above zero, brake wins (the conservative
//!   reading of a contradictory request).
//! - The throttle target is multiplied by the traction drive factor; the brake never is.
//! - Rate limits per call: up `rate_up * period_s`, down `rate_down * period_s`, for each.
//! - Exclusive: the actuator that is non-zero keeps the output until it has ramped to zero at
//!   its down-rate; only on a later tick may the other rise. Never both above zero.
//! - Exception: while the wheels spin above `slip_threshold` and drive is reduced, throttle may
//!   fall at once (cutting drive stops the spin; a fall never adds energy).
//! - On the tick of entering Active (`engaged_now`) the request is ignored and the previous
//!   command held (throttle 0, brake as it was) with `active` true: that request came from a
//!   controller the daemon had not reset yet. Requests shape the command from the next tick.
//!
//! # The command outside Active, and the timing guarantee
//!
//! The safe command is throttle 0, brake `safe_brake_pct`, `active` false. Default brake 0: a
//! cruise controller that stops controlling hands the vehicle back to the driver rather than
//! braking it on its own; a non-zero hold brake is for rigs, and it is then sent in every
//! non-Active state. Outside Active:
//!
//! - throttle is 0 and `active` false on the very tick the state leaves Active;
//! - the brake goes to `safe_brake_pct` on that same tick if the brake pedal is pressed (the
//!   driver has taken over); otherwise it moves there linearly over `fault_periods` ticks,
//!   never slower than the brake rates, so a braking vehicle is not released with a step.
//!
//! Exact guarantee, with N = `fault_periods`: if call k is the first whose inputs carry a fault
//! (or a cancel or the pedal) while Active, Output k has state Fault (Standby), throttle 0 and
//! `active` false, and Output k+N-1 at the latest (within N loop periods, counting call k)
//! equals the safe command in full; with the pedal pressed, already Output k. The envelope
//! tolerates nothing itself: the whole budget from a missing frame to the safe command is the
//! bus layer's detection time plus N-1 periods.
//!
//! # NaN
//!
//! No non-finite value reaches the bus. A non-finite speed, slip or set speed is a RANGE fault,
//! a non-finite request a CONTROLLER fault; either leaves Active at once for the safe command.
//!
//! # What the daemon must do
//!
//! Call `step` once per period; send `command`; feed `applied` back to the controller; reset
//! the controller when `engaged_now`; log `event` and `refused`; control to `set_speed_mps`;
//! send [`Envelope::safe_command`] as the last frame before exiting.

mod command;
mod config;
mod envelope;
mod faults;
mod inputs;
mod limits;
mod state;
mod traction;

#[cfg(test)]
mod tests;

pub use command::{Command, Request};
pub use config::{EnvelopeConfig, SafetyConfigError};
pub use envelope::{Envelope, Output};
pub use faults::FaultBits;
pub use inputs::{BusHealth, InputValidity, Inputs};
pub use state::{Cause, State, Transition};

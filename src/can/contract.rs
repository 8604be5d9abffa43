//! Names and numbers of the bus contract `dbc/imcd.dbc` that code needs as constants: the
//! message names, the `IMCD_STATUS.STATE` values and the `IMCD_STATUS.FAULT_BITS` bits. The
//! DBC stays the source of truth for layout and scaling; a test checks these against it.

/// Message names in `dbc/imcd.dbc` (the daemon's defaults; an integrator may map others).
pub mod message {
    /// imcd -> plant, every control loop period.
    pub const ACTUATOR_CMD: &str = "ACTUATOR_CMD";
    /// driver interface -> imcd, on events and every 100 ms.
    pub const CRUISE_CMD: &str = "CRUISE_CMD";
    /// plant -> imcd, 100 Hz.
    pub const WHEEL_SPEEDS: &str = "WHEEL_SPEEDS";
    /// plant -> imcd, 100 Hz.
    pub const VEHICLE_DYNAMICS: &str = "VEHICLE_DYNAMICS";
    /// imcd -> anyone, 10 Hz.
    pub const IMCD_STATUS: &str = "IMCD_STATUS";
}

/// `IMCD_STATUS.STATE` raw values (`VAL_` table of the DBC).
pub mod state {
    /// Off.
    pub const OFF: u8 = 0;
    /// Ready to engage.
    pub const STANDBY: u8 = 1;
    /// In control.
    pub const ACTIVE: u8 = 2;
    /// Faulted; a fresh engage request is needed after the fault clears.
    pub const FAULT: u8 = 3;
}

/// `IMCD_STATUS.FAULT_BITS` bits (documented in the DBC's comment on that signal). They are
/// the safety envelope's `FaultBits`; a daemon test checks the two agree.
pub mod fault {
    /// An input message missed its timeout.
    pub const STALE_INPUT: u16 = 1 << 0;
    /// CRC errors on an input.
    pub const CRC: u16 = 1 << 1;
    /// Repeated or skipped alive counter.
    pub const COUNTER: u16 = 1 << 2;
    /// Input value implausible or out of range.
    pub const RANGE: u16 = 1 << 3;
    /// Brake pedal pressed (an event, not a fault).
    pub const BRAKE_PEDAL: u16 = 1 << 4;
    /// CAN controller bus-off.
    pub const BUS_OFF: u16 = 1 << 5;
    /// CAN interface down.
    pub const BUS_DOWN: u16 = 1 << 6;
    /// Control loop missed its deadlines.
    pub const LOOP_OVERRUN: u16 = 1 << 7;
    /// Another node sends on imcd's own command identifier.
    pub const FOREIGN_SENDER: u16 = 1 << 8;
    /// Configuration or design rejected.
    pub const CONFIG: u16 = 1 << 9;
    /// The controller produced a non-finite command.
    pub const CONTROLLER: u16 = 1 << 10;
    /// imcd's frames were all dropped on send for too long.
    pub const SEND_FAILED: u16 = 1 << 11;
    /// An engage request named a structure with no valid design (an event, not a fault).
    pub const STRUCTURE_REFUSED: u16 = 1 << 12;
    /// Every defined bit (bits 13..15 are reserved, sent as 0).
    pub const ALL: u16 = 0x1FFF;
    /// Bit names in bit order, as the DBC comment gives them.
    pub const NAMES: [&str; 13] = [
        "STALE_INPUT",
        "CRC",
        "COUNTER",
        "RANGE",
        "BRAKE_PEDAL",
        "BUS_OFF",
        "BUS_DOWN",
        "LOOP_OVERRUN",
        "FOREIGN_SENDER",
        "CONFIG",
        "CONTROLLER",
        "SEND_FAILED",
        "STRUCTURE_REFUSED",
    ];
}

/// `CRUISE_CMD.REQUEST` values (as decoded: physical values are `f64`).
pub mod request {
    /// No request: hold the current state.
    pub const NONE: f64 = 0.0;
    /// Engage at the set speed, or set a new speed while engaged.
    pub const ENGAGE: f64 = 1.0;
    /// Cancel.
    pub const CANCEL: f64 = 2.0;
}

/// How ACTUATOR_CMD's percentages stand for the controller's signed effort u (plant units,
/// eq 4.9's input): `THROTTLE_PCT = u * throttle_pct_per_unit` for u > 0, `BRAKE_PCT =
/// -u * brake_pct_per_unit` for u < 0. imcd (`[actuator]`) and the emulator (`[actuator]` of a
/// scenario) must use the same numbers.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EffortScale {
    /// Throttle percent per unit of positive effort.
    pub throttle_pct_per_unit: f64,
    /// Brake percent per unit of negative effort.
    pub brake_pct_per_unit: f64,
}

impl Default for EffortScale {
    fn default() -> Self {
        EffortScale {
            throttle_pct_per_unit: 10.0,
            brake_pct_per_unit: 10.0,
        }
    }
}

impl EffortScale {
    /// The effort a command's percentages stand for.
    pub fn effort(&self, throttle_pct: f64, brake_pct: f64) -> f64 {
        throttle_pct / self.throttle_pct_per_unit - brake_pct / self.brake_pct_per_unit
    }

    /// The (throttle %, brake %) for effort `u`: never both non-zero; a non-finite u gives
    /// non-finite percentages (so whoever checks them sees it, instead of a silent 0).
    pub fn split(&self, u: f64) -> (f64, f64) {
        if u > 0.0 {
            (u * self.throttle_pct_per_unit, 0.0)
        } else if u < 0.0 {
            (0.0, -u * self.brake_pct_per_unit)
        } else if u == 0.0 {
            (0.0, 0.0)
        } else {
            (u, u)
        }
    }
}

/// Signal names inside the messages (message names are configurable in the daemon; within a
/// message these names are the contract). Shared by the daemon, the emulator and the tools.
pub mod signal {
    /// WHEEL_SPEEDS: the four wheel speeds, m/s (front left, front right, rear left, rear right).
    pub const WHEEL_SPEED: [&str; 4] = [
        "WHEEL_SPEED_FL",
        "WHEEL_SPEED_FR",
        "WHEEL_SPEED_RL",
        "WHEEL_SPEED_RR",
    ];
    /// VEHICLE_DYNAMICS: reference vehicle speed, m/s.
    pub const VEHICLE_SPEED: &str = "VEHICLE_SPEED";
    /// VEHICLE_DYNAMICS: driven-wheel slip ratio.
    pub const SLIP_RATIO: &str = "SLIP_RATIO";
    /// VEHICLE_DYNAMICS: longitudinal acceleration, m/s^2.
    pub const LONG_ACCEL: &str = "LONG_ACCEL";
    /// VEHICLE_DYNAMICS: brake pedal pressed (0/1).
    pub const BRAKE_PRESSED: &str = "BRAKE_PRESSED";
    /// CRUISE_CMD: see [`super::request`].
    pub const REQUEST: &str = "REQUEST";
    /// CRUISE_CMD: set speed, m/s.
    pub const SET_SPEED: &str = "SET_SPEED";
    /// CRUISE_CMD: 0 1-DOF, 1 2-DOF.
    pub const STRUCTURE: &str = "STRUCTURE";
    /// ACTUATOR_CMD: throttle, %.
    pub const THROTTLE_PCT: &str = "THROTTLE_PCT";
    /// ACTUATOR_CMD: brake, %.
    pub const BRAKE_PCT: &str = "BRAKE_PCT";
    /// ACTUATOR_CMD: imcd is controlling (0/1).
    pub const ACTIVE: &str = "ACTIVE";
    /// IMCD_STATUS: supervisor state, see [`super::state`].
    pub const STATE: &str = "STATE";
    /// IMCD_STATUS: fault bits, see [`super::fault`].
    pub const FAULT_BITS: &str = "FAULT_BITS";
    /// IMCD_STATUS: skipped ticks (saturating).
    pub const LOOP_OVERRUNS: &str = "LOOP_OVERRUNS";
    /// IMCD_STATUS: set speed minus measured speed, m/s.
    pub const SPEED_ERROR: &str = "SPEED_ERROR";
    /// IMCD_STATUS: wake-up lateness, us.
    pub const LOOP_LATENESS_US: &str = "LOOP_LATENESS_US";
    /// IMCD_STATUS: drive cut by traction control, %.
    pub const TRACTION_REDUCTION_PCT: &str = "TRACTION_REDUCTION_PCT";
    /// IMCD_STATUS: the structure in control, see [`super::active_structure`].
    pub const ACTIVE_STRUCTURE: &str = "ACTIVE_STRUCTURE";
}

/// `CRUISE_CMD.STRUCTURE` raw values.
pub mod structure {
    /// One-degree-of-freedom IMC.
    pub const ONE_DOF: u8 = 0;
    /// Two-degree-of-freedom IMC.
    pub const TWO_DOF: u8 = 1;
}

/// `IMCD_STATUS.ACTIVE_STRUCTURE` raw values: `CRUISE_CMD.STRUCTURE` + 1, so that 0 (what a
/// frame with the bits unset says) is "none".
pub mod active_structure {
    /// Not Active: no controller is running.
    pub const NONE: u8 = 0;
    /// One-degree-of-freedom IMC in control.
    pub const ONE_DOF: u8 = 1;
    /// Two-degree-of-freedom IMC in control.
    pub const TWO_DOF: u8 = 2;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::Dbc;

    fn dbc() -> Dbc {
        Dbc::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/dbc/imcd.dbc")).expect("dbc")
    }

    #[test]
    fn constants_match_the_dbc() {
        let dbc = dbc();
        for name in [
            message::ACTUATOR_CMD,
            message::CRUISE_CMD,
            message::WHEEL_SPEEDS,
            message::VEHICLE_DYNAMICS,
            message::IMCD_STATUS,
        ] {
            assert!(dbc.message(name).is_some(), "{name}");
        }
        let st = dbc.message(message::IMCD_STATUS).expect("status");
        let sig = |m: &crate::can::MessageCodec, n: &str| {
            m.signals()[m.signal_index(n).expect(n)].clone()
        };
        let state = sig(st, "STATE");
        for (v, n) in [
            (state::OFF, "off"),
            (state::STANDBY, "standby"),
            (state::ACTIVE, "active"),
            (state::FAULT, "fault"),
        ] {
            assert_eq!(state.value_name(i64::from(v)), Some(n));
        }
        let faults = sig(st, "FAULT_BITS");
        let comment = faults.comment().expect("comment");
        for (bit, name) in fault::NAMES.iter().enumerate() {
            assert!(
                comment.contains(&format!("bit {bit} {name} ")),
                "bit {bit} {name}"
            );
        }
        assert_eq!(faults.range(), Some((0.0, f64::from(fault::ALL))));
        let bits = [
            fault::STALE_INPUT,
            fault::CRC,
            fault::COUNTER,
            fault::RANGE,
            fault::BRAKE_PEDAL,
            fault::BUS_OFF,
            fault::BUS_DOWN,
            fault::LOOP_OVERRUN,
            fault::FOREIGN_SENDER,
            fault::CONFIG,
            fault::CONTROLLER,
            fault::SEND_FAILED,
            fault::STRUCTURE_REFUSED,
        ];
        assert_eq!(bits.iter().fold(0, |a, b| a | b), fault::ALL);
        let cruise = dbc.message(message::CRUISE_CMD).expect("cruise");
        let req = sig(cruise, "REQUEST");
        assert_eq!(req.value_name(request::NONE as i64), Some("none"));
        assert_eq!(req.value_name(request::ENGAGE as i64), Some("engage"));
        assert_eq!(req.value_name(request::CANCEL as i64), Some("cancel"));
        let s = sig(cruise, "STRUCTURE");
        assert_eq!(s.value_name(i64::from(structure::ONE_DOF)), Some("1-DOF"));
        assert_eq!(s.value_name(i64::from(structure::TWO_DOF)), Some("2-DOF"));
        let a = sig(st, "ACTIVE_STRUCTURE");
        for (v, n) in [
            (active_structure::NONE, "none"),
            (active_structure::ONE_DOF, "1-DOF"),
            (active_structure::TWO_DOF, "2-DOF"),
        ] {
            assert_eq!(a.value_name(i64::from(v)), Some(n));
        }
        assert_eq!(a.range(), Some((0.0, 2.0)));
    }
}

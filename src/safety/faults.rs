//! Fault bits (as sent in `IMCD_STATUS`) and their detection from one tick's inputs.

use std::fmt;
use std::ops::{BitAnd, BitOr, BitOrAssign};

use super::config::EnvelopeConfig;
use super::inputs::{BusHealth, Inputs};

/// A set of fault bits, `u16` on the wire. [`FaultBits::BRAKE_PEDAL`] and
/// [`FaultBits::STRUCTURE_REFUSED`] are events reported for the status frame, not faults: they
/// are never part of [`FaultBits::FAULTS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FaultBits(u16);

impl FaultBits {
    /// No bit set.
    pub const EMPTY: Self = Self(0);
    /// An input frame is missing past its timeout.
    pub const STALE_INPUT: Self = Self(1 << 0);
    /// An input frame failed its CRC.
    pub const CRC: Self = Self(1 << 1);
    /// An input frame's alive counter is frozen or skipped.
    pub const COUNTER: Self = Self(1 << 2);
    /// An input is out of range or implausible: flagged by the bus layer, a measured speed
    /// outside [speed_min_mps, speed_max_mps], or a non-finite speed, slip or set speed.
    pub const RANGE: Self = Self(1 << 3);
    /// The driver's brake pedal is pressed (an event, not a fault).
    pub const BRAKE_PEDAL: Self = Self(1 << 4);
    /// The CAN controller is bus-off.
    pub const BUS_OFF: Self = Self(1 << 5);
    /// The CAN interface is down.
    pub const BUS_DOWN: Self = Self(1 << 6);
    /// The loop overran its deadline too often.
    pub const LOOP_OVERRUN: Self = Self(1 << 7);
    /// Another node sends on imcd's command ID.
    pub const FOREIGN_SENDER: Self = Self(1 << 8);
    /// The configuration or the controller design failed its checks.
    pub const CONFIG: Self = Self(1 << 9);
    /// The controller's request is not finite (NaN or infinite).
    pub const CONTROLLER: Self = Self(1 << 10);
    /// Every frame imcd sent was dropped for too long (the daemon's send supervision).
    pub const SEND_FAILED: Self = Self(1 << 11);
    /// An engage request named a controller structure the daemon has no valid design for, and
    /// the daemon refused it before the envelope saw it (an event, not a fault; the envelope
    /// never sets it).
    pub const STRUCTURE_REFUSED: Self = Self(1 << 12);
    /// Every bit that is a fault (all but the events [`FaultBits::BRAKE_PEDAL`] and
    /// [`FaultBits::STRUCTURE_REFUSED`]).
    pub const FAULTS: Self = Self(0b1111_1110_1111);

    const NAMES: [(Self, &'static str); 13] = [
        (Self::STALE_INPUT, "STALE_INPUT"),
        (Self::CRC, "CRC"),
        (Self::COUNTER, "COUNTER"),
        (Self::RANGE, "RANGE"),
        (Self::BRAKE_PEDAL, "BRAKE_PEDAL"),
        (Self::BUS_OFF, "BUS_OFF"),
        (Self::BUS_DOWN, "BUS_DOWN"),
        (Self::LOOP_OVERRUN, "LOOP_OVERRUN"),
        (Self::FOREIGN_SENDER, "FOREIGN_SENDER"),
        (Self::CONFIG, "CONFIG"),
        (Self::CONTROLLER, "CONTROLLER"),
        (Self::SEND_FAILED, "SEND_FAILED"),
        (Self::STRUCTURE_REFUSED, "STRUCTURE_REFUSED"),
    ];

    /// The raw bits, for the status frame.
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// The set from raw bits; bits with no name are dropped.
    pub const fn from_bits_truncate(bits: u16) -> Self {
        Self(bits & (Self::FAULTS.0 | Self::BRAKE_PEDAL.0 | Self::STRUCTURE_REFUSED.0))
    }

    /// True if no bit is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True if every bit of `other` is set in `self`.
    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// True if any bit of `other` is set in `self`.
    pub const fn intersects(self, other: Self) -> bool {
        self.0 & other.0 != 0
    }
}

impl BitOr for FaultBits {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

impl BitOrAssign for FaultBits {
    fn bitor_assign(&mut self, rhs: Self) {
        self.0 |= rhs.0;
    }
}

impl BitAnd for FaultBits {
    type Output = Self;
    fn bitand(self, rhs: Self) -> Self {
        Self(self.0 & rhs.0)
    }
}

/// `STALE_INPUT|CRC`, or `none`: for logs.
impl fmt::Display for FaultBits {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for (bit, name) in Self::NAMES {
            if self.contains(bit) {
                if !first {
                    f.write_str("|")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        if first {
            f.write_str("none")?;
        }
        Ok(())
    }
}

/// The fault bits of one tick's inputs (never [`FaultBits::BRAKE_PEDAL`]).
pub(crate) fn detect(inputs: &Inputs, cfg: &EnvelopeConfig) -> FaultBits {
    let mut f = FaultBits::EMPTY;
    let flag = |on: bool, bit: FaultBits| if on { bit } else { FaultBits::EMPTY };
    let v = &inputs.validity;
    f |= flag(v.stale, FaultBits::STALE_INPUT);
    f |= flag(v.bad_crc, FaultBits::CRC);
    f |= flag(v.bad_counter, FaultBits::COUNTER);
    f |= match inputs.bus {
        BusHealth::Ok => FaultBits::EMPTY,
        BusHealth::BusOff => FaultBits::BUS_OFF,
        BusHealth::Down => FaultBits::BUS_DOWN,
    };
    f |= flag(!inputs.loop_healthy, FaultBits::LOOP_OVERRUN);
    f |= flag(inputs.foreign_sender, FaultBits::FOREIGN_SENDER);
    f |= flag(!inputs.config_ok, FaultBits::CONFIG);
    f |= flag(!inputs.send_ok, FaultBits::SEND_FAILED);
    // A range check is false for NaN, so NaN speed fails it.
    let speed_ok = (cfg.speed_min_mps..=cfg.speed_max_mps).contains(&inputs.measured_speed_mps);
    let slip_ok = inputs.slip_ratio.is_finite();
    let set_speed_ok = inputs.engage_request.is_none_or(f64::is_finite);
    f |= flag(
        v.out_of_range || !speed_ok || !slip_ok || !set_speed_ok,
        FaultBits::RANGE,
    );
    let r = inputs.requested;
    f |= flag(
        !(r.throttle_pct.is_finite() && r.brake_pct.is_finite()),
        FaultBits::CONTROLLER,
    );
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::command::Request;
    use crate::safety::inputs::InputValidity;

    #[test]
    fn faults_mask_is_every_named_bit_but_the_events() {
        let mut all = FaultBits::EMPTY;
        for (bit, _) in FaultBits::NAMES {
            assert_eq!(bit.bits().count_ones(), 1);
            assert!(!all.intersects(bit), "bits are distinct");
            all |= bit;
        }
        assert_eq!(
            all.bits(),
            FaultBits::FAULTS.bits()
                | FaultBits::BRAKE_PEDAL.bits()
                | FaultBits::STRUCTURE_REFUSED.bits()
        );
        assert!(!FaultBits::FAULTS.intersects(FaultBits::BRAKE_PEDAL));
        assert!(!FaultBits::FAULTS.intersects(FaultBits::STRUCTURE_REFUSED));
        assert_eq!(FaultBits::from_bits_truncate(0xFFFF), all);
    }

    #[test]
    fn display_names_bits_in_order() {
        assert_eq!(FaultBits::EMPTY.to_string(), "none");
        assert_eq!(
            (FaultBits::CONFIG | FaultBits::STALE_INPUT).to_string(),
            "STALE_INPUT|CONFIG"
        );
    }

    #[test]
    fn each_input_maps_to_its_bit() {
        let cfg = EnvelopeConfig::default();
        let ok = Inputs::nominal();
        assert_eq!(detect(&ok, &cfg), FaultBits::EMPTY);
        let cases: [(Inputs, FaultBits); 17] = [
            (
                Inputs {
                    validity: InputValidity {
                        stale: true,
                        ..InputValidity::OK
                    },
                    ..ok
                },
                FaultBits::STALE_INPUT,
            ),
            (
                Inputs {
                    validity: InputValidity {
                        bad_crc: true,
                        ..InputValidity::OK
                    },
                    ..ok
                },
                FaultBits::CRC,
            ),
            (
                Inputs {
                    validity: InputValidity {
                        bad_counter: true,
                        ..InputValidity::OK
                    },
                    ..ok
                },
                FaultBits::COUNTER,
            ),
            (
                Inputs {
                    validity: InputValidity {
                        out_of_range: true,
                        ..InputValidity::OK
                    },
                    ..ok
                },
                FaultBits::RANGE,
            ),
            (
                Inputs {
                    bus: BusHealth::BusOff,
                    ..ok
                },
                FaultBits::BUS_OFF,
            ),
            (
                Inputs {
                    bus: BusHealth::Down,
                    ..ok
                },
                FaultBits::BUS_DOWN,
            ),
            (
                Inputs {
                    loop_healthy: false,
                    ..ok
                },
                FaultBits::LOOP_OVERRUN,
            ),
            (
                Inputs {
                    foreign_sender: true,
                    ..ok
                },
                FaultBits::FOREIGN_SENDER,
            ),
            (
                Inputs {
                    config_ok: false,
                    ..ok
                },
                FaultBits::CONFIG,
            ),
            (
                Inputs {
                    send_ok: false,
                    ..ok
                },
                FaultBits::SEND_FAILED,
            ),
            (
                Inputs {
                    measured_speed_mps: 70.5,
                    ..ok
                },
                FaultBits::RANGE,
            ),
            (
                Inputs {
                    measured_speed_mps: -1.5,
                    ..ok
                },
                FaultBits::RANGE,
            ),
            (
                Inputs {
                    measured_speed_mps: f64::NAN,
                    ..ok
                },
                FaultBits::RANGE,
            ),
            (
                Inputs {
                    slip_ratio: f64::INFINITY,
                    ..ok
                },
                FaultBits::RANGE,
            ),
            (
                Inputs {
                    engage_request: Some(f64::NAN),
                    ..ok
                },
                FaultBits::RANGE,
            ),
            (
                Inputs {
                    requested: Request {
                        throttle_pct: f64::NAN,
                        brake_pct: 0.0,
                    },
                    ..ok
                },
                FaultBits::CONTROLLER,
            ),
            (
                Inputs {
                    requested: Request {
                        throttle_pct: 0.0,
                        brake_pct: f64::NEG_INFINITY,
                    },
                    ..ok
                },
                FaultBits::CONTROLLER,
            ),
        ];
        for (inputs, bit) in cases {
            assert_eq!(detect(&inputs, &cfg), bit, "{inputs:?}");
        }
        // Edges of the plausible speed range are plausible; the pedal is not a fault.
        for speed in [-1.0, 70.0] {
            assert!(detect(
                &Inputs {
                    measured_speed_mps: speed,
                    ..ok
                },
                &cfg
            )
            .is_empty());
        }
        assert!(detect(
            &Inputs {
                brake_pedal: true,
                ..ok
            },
            &cfg
        )
        .is_empty());
    }
}

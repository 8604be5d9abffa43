//! The supervisor state machine (the table is in the `safety` module doc).

use std::fmt;

use super::faults::FaultBits;

/// Supervisor state, sent in `IMCD_STATUS` as [`State::code`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Not armed: from start-up until the first healthy tick. Faults keep it here without
    /// latching (frames are missing at start-up), except a foreign sender.
    Off,
    /// Armed and healthy, waiting for an engage request. The driver drives.
    Standby,
    /// Controlling the speed.
    Active,
    /// A fault was seen after arming; latched until healthy AND a fresh engage request.
    Fault,
}

impl State {
    /// The code in the status frame: Off 0, Standby 1, Active 2, Fault 3.
    pub const fn code(self) -> u8 {
        match self {
            Self::Off => 0,
            Self::Standby => 1,
            Self::Active => 2,
            Self::Fault => 3,
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Off => "off",
            Self::Standby => "standby",
            Self::Active => "active",
            Self::Fault => "fault",
        })
    }
}

/// Why the state changed, or why an engage request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cause {
    /// Off -> Standby: the first healthy tick.
    Armed,
    /// A fresh engage request was accepted.
    Engage,
    /// A cancel request.
    Cancel,
    /// The driver's brake pedal.
    BrakePedal,
    /// These fault bits were set.
    Faults(FaultBits),
    /// Refusal only: the set speed is outside [0, speed_max_mps].
    InvalidSetSpeed,
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Armed => f.write_str("armed"),
            Self::Engage => f.write_str("engage request"),
            Self::Cancel => f.write_str("cancel request"),
            Self::BrakePedal => f.write_str("brake pedal"),
            Self::Faults(bits) => write!(f, "faults {bits}"),
            Self::InvalidSetSpeed => f.write_str("set speed out of range"),
        }
    }
}

/// A state change and its cause, for the daemon's log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Transition {
    /// State before this tick.
    pub from: State,
    /// State after this tick.
    pub to: State,
    /// Why.
    pub cause: Cause,
}

impl fmt::Display for Transition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} -> {} ({})", self.from, self.to, self.cause)
    }
}

/// What the supervisor decides from, for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Conditions {
    /// Fault bits of this tick's inputs (never BRAKE_PEDAL).
    pub faults: FaultBits,
    pub brake_pedal: bool,
    pub cancel: bool,
    /// A fresh engage request was present and passed [`judge_engage`].
    pub engage_accepted: bool,
}

/// Whether a fresh engage request with `set_speed_mps` may engage; refusal reasons in priority
/// order: faults, brake pedal, cancel, set speed.
pub(crate) fn judge_engage(
    faults: FaultBits,
    brake_pedal: bool,
    cancel: bool,
    set_speed_mps: f64,
    speed_max_mps: f64,
) -> Result<f64, Cause> {
    if !faults.is_empty() {
        Err(Cause::Faults(faults))
    } else if brake_pedal {
        Err(Cause::BrakePedal)
    } else if cancel {
        Err(Cause::Cancel)
    } else if !(0.0..=speed_max_mps).contains(&set_speed_mps) {
        Err(Cause::InvalidSetSpeed)
    } else {
        Ok(set_speed_mps)
    }
}

/// The next state and, if it changed, why. One row of the state table per branch.
pub(crate) fn next(from: State, c: &Conditions) -> (State, Option<Cause>) {
    let faulty = !c.faults.is_empty();
    let (to, cause) = match from {
        State::Off if c.faults.intersects(FaultBits::FOREIGN_SENDER) => {
            (State::Fault, Cause::Faults(c.faults))
        }
        State::Off if faulty => return (State::Off, None),
        State::Off if c.engage_accepted => (State::Active, Cause::Engage),
        State::Off => (State::Standby, Cause::Armed),
        State::Standby | State::Active if faulty => (State::Fault, Cause::Faults(c.faults)),
        State::Standby if c.engage_accepted => (State::Active, Cause::Engage),
        State::Active if c.brake_pedal => (State::Standby, Cause::BrakePedal),
        State::Active if c.cancel => (State::Standby, Cause::Cancel),
        State::Fault if c.engage_accepted => (State::Active, Cause::Engage),
        State::Standby | State::Active | State::Fault => return (from, None),
    };
    (to, Some(cause))
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEALTHY: Conditions = Conditions {
        faults: FaultBits::EMPTY,
        brake_pedal: false,
        cancel: false,
        engage_accepted: false,
    };
    const STALE: FaultBits = FaultBits::STALE_INPUT;

    fn with(f: impl FnOnce(&mut Conditions)) -> Conditions {
        let mut c = HEALTHY;
        f(&mut c);
        c
    }

    /// One assertion per row of the state table, in the table's order.
    #[test]
    fn every_row_of_the_table() {
        use Cause::*;
        use State::*;
        let foreign = FaultBits::FOREIGN_SENDER | STALE;
        let rows: [(State, Conditions, State, Option<Cause>); 17] = [
            (
                Off,
                with(|c| c.faults = foreign),
                Fault,
                Some(Faults(foreign)),
            ),
            (Off, with(|c| c.faults = STALE), Off, None),
            (
                Off,
                with(|c| c.engage_accepted = true),
                Active,
                Some(Engage),
            ),
            (Off, HEALTHY, Standby, Some(Armed)),
            (Off, with(|c| c.brake_pedal = true), Standby, Some(Armed)),
            (
                Standby,
                with(|c| c.faults = STALE),
                Fault,
                Some(Faults(STALE)),
            ),
            (
                Standby,
                with(|c| c.engage_accepted = true),
                Active,
                Some(Engage),
            ),
            (Standby, HEALTHY, Standby, None),
            (Standby, with(|c| c.cancel = true), Standby, None),
            (
                Active,
                with(|c| c.faults = STALE),
                Fault,
                Some(Faults(STALE)),
            ),
            (
                Active,
                with(|c| {
                    c.faults = STALE;
                    c.brake_pedal = true
                }),
                Fault,
                Some(Faults(STALE)),
            ),
            (
                Active,
                with(|c| c.brake_pedal = true),
                Standby,
                Some(BrakePedal),
            ),
            (
                Active,
                with(|c| {
                    c.brake_pedal = true;
                    c.cancel = true
                }),
                Standby,
                Some(BrakePedal),
            ),
            (Active, with(|c| c.cancel = true), Standby, Some(Cancel)),
            (Active, with(|c| c.engage_accepted = true), Active, None),
            (
                Fault,
                with(|c| c.engage_accepted = true),
                Active,
                Some(Engage),
            ),
            (Fault, HEALTHY, Fault, None),
        ];
        for (from, cond, to, cause) in rows {
            assert_eq!(next(from, &cond), (to, cause), "{from:?} {cond:?}");
        }
    }

    #[test]
    fn every_fault_bit_faults_standby_and_active_but_only_foreign_faults_off() {
        for shift in 0..16 {
            let bit = FaultBits::from_bits_truncate(1 << shift);
            if bit.is_empty() || !FaultBits::FAULTS.contains(bit) {
                continue;
            }
            let c = with(|c| c.faults = bit);
            for from in [State::Standby, State::Active] {
                assert_eq!(next(from, &c), (State::Fault, Some(Cause::Faults(bit))));
            }
            let off = if bit == FaultBits::FOREIGN_SENDER {
                (State::Fault, Some(Cause::Faults(bit)))
            } else {
                (State::Off, None)
            };
            assert_eq!(next(State::Off, &c), off, "{bit}");
            assert_eq!(next(State::Fault, &c), (State::Fault, None));
        }
    }

    #[test]
    fn engage_judgement_in_priority_order() {
        let v = 70.0;
        assert_eq!(
            judge_engage(STALE, true, true, -1.0, v),
            Err(Cause::Faults(STALE))
        );
        assert_eq!(
            judge_engage(FaultBits::EMPTY, true, true, -1.0, v),
            Err(Cause::BrakePedal)
        );
        assert_eq!(
            judge_engage(FaultBits::EMPTY, false, true, -1.0, v),
            Err(Cause::Cancel)
        );
        for bad in [-0.1, 70.1, f64::NAN, f64::INFINITY] {
            assert_eq!(
                judge_engage(FaultBits::EMPTY, false, false, bad, v),
                Err(Cause::InvalidSetSpeed)
            );
        }
        for good in [0.0, 27.8, 70.0] {
            assert_eq!(
                judge_engage(FaultBits::EMPTY, false, false, good, v),
                Ok(good)
            );
        }
    }

    #[test]
    fn codes_and_log_text() {
        let codes: Vec<u8> = [State::Off, State::Standby, State::Active, State::Fault]
            .iter()
            .map(|s| s.code())
            .collect();
        assert_eq!(codes, [0, 1, 2, 3]);
        let t = Transition {
            from: State::Active,
            to: State::Fault,
            cause: Cause::Faults(FaultBits::CRC | FaultBits::BUS_OFF),
        };
        assert_eq!(t.to_string(), "active -> fault (faults CRC|BUS_OFF)");
    }
}

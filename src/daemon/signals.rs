//! The signal names imcd reads and writes inside the configured messages, and the CRUISE_CMD
//! request values: the bus contract's (`can::contract`), re-exported under the daemon's name.

pub use crate::can::contract::request;
pub use crate::can::contract::signal::*;

#[cfg(test)]
mod tests {
    use crate::can::contract::fault;
    use crate::safety::FaultBits;

    #[test]
    fn the_bus_contract_carries_the_envelopes_fault_bits() {
        let pairs = [
            (FaultBits::STALE_INPUT, fault::STALE_INPUT),
            (FaultBits::CRC, fault::CRC),
            (FaultBits::COUNTER, fault::COUNTER),
            (FaultBits::RANGE, fault::RANGE),
            (FaultBits::BRAKE_PEDAL, fault::BRAKE_PEDAL),
            (FaultBits::BUS_OFF, fault::BUS_OFF),
            (FaultBits::BUS_DOWN, fault::BUS_DOWN),
            (FaultBits::LOOP_OVERRUN, fault::LOOP_OVERRUN),
            (FaultBits::FOREIGN_SENDER, fault::FOREIGN_SENDER),
            (FaultBits::CONFIG, fault::CONFIG),
            (FaultBits::CONTROLLER, fault::CONTROLLER),
            (FaultBits::SEND_FAILED, fault::SEND_FAILED),
            (FaultBits::STRUCTURE_REFUSED, fault::STRUCTURE_REFUSED),
        ];
        let mut all = 0;
        for (s, c) in pairs {
            assert_eq!(s.bits(), c);
            all |= c;
        }
        assert_eq!(all, fault::ALL);
        assert_eq!(
            (FaultBits::FAULTS.bits()
                | FaultBits::BRAKE_PEDAL.bits()
                | FaultBits::STRUCTURE_REFUSED.bits()),
            fault::ALL
        );
    }
}

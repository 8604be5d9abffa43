//! What the envelope is told each tick.

use super::command::Request;

/// Health checks the bus layer made on received frames this tick. `true` means the check
/// FAILED for at least one input the controller depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InputValidity {
    /// A frame is missing past its timeout.
    pub stale: bool,
    /// A frame failed its CRC.
    pub bad_crc: bool,
    /// A frame's alive counter is frozen or skipped.
    pub bad_counter: bool,
    /// A decoded signal is out of its range or implausible.
    pub out_of_range: bool,
}

impl InputValidity {
    /// Every check passed.
    pub const OK: Self = Self {
        stale: false,
        bad_crc: false,
        bad_counter: false,
        out_of_range: false,
    };
}

/// State of the CAN interface the commands go out on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusHealth {
    /// Error-active: frames are sent and received.
    Ok,
    /// The controller went bus-off after too many errors.
    BusOff,
    /// The interface is down or gone.
    Down,
}

/// Everything the envelope is told each tick. There is deliberately no `Default`: build from
/// [`Inputs::nominal`] and change what differs, so no health flag is left healthy by accident.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// `Some(set_speed_mps)` if a NEW engage (or set) request arrived this tick: the caller
    /// detects the edge (a request counter or button edge). The envelope also ignores a request
    /// that was present on the previous tick, so a level passed by mistake engages only once.
    pub engage_request: Option<f64>,
    /// A cancel request is present this tick.
    pub cancel_request: bool,
    /// The driver's brake pedal is pressed.
    pub brake_pedal: bool,
    /// Results of the bus layer's frame checks.
    pub validity: InputValidity,
    /// State of the CAN interface.
    pub bus: BusHealth,
    /// The loop met its deadline often enough (overruns within the daemon's window limit).
    pub loop_healthy: bool,
    /// A frame with imcd's own command ID was received from another sender.
    pub foreign_sender: bool,
    /// The loaded configuration and controller design passed their checks.
    pub config_ok: bool,
    /// The daemon's frames reach the bus: false once every frame was dropped for the daemon's
    /// tolerance (a SEND_FAILED fault).
    pub send_ok: bool,
    /// Driven-wheel slip ratio, signed; positive = wheelspin under drive.
    pub slip_ratio: f64,
    /// Measured vehicle speed, m/s.
    pub measured_speed_mps: f64,
    /// What the controller asks for this tick.
    pub requested: Request,
}

impl Inputs {
    /// A healthy, idle tick: no requests, pedal released, every check passed, standstill.
    pub const fn nominal() -> Self {
        Self {
            engage_request: None,
            cancel_request: false,
            brake_pedal: false,
            validity: InputValidity::OK,
            bus: BusHealth::Ok,
            loop_healthy: true,
            foreign_sender: false,
            config_ok: true,
            send_ok: true,
            slip_ratio: 0.0,
            measured_speed_mps: 0.0,
            requested: Request {
                throttle_pct: 0.0,
                brake_pct: 0.0,
            },
        }
    }
}

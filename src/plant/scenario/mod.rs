//! Scenario files: what the emulator does during one run (TOML, see `scenarios/README.md`).
//!
//! A scenario gives the run's length, the plant (mode and parameters), the operating speed
//! `v0`, schedules of disturbances, low-friction patches and bus faults, and the driver's
//! script (cruise buttons and brake pedal). Every table rejects unknown keys; every error is
//! one line naming the key (see [`ScenarioError`]).
//!
//! Times are seconds from the start of the run (`*_s`); the node works in integer
//! nanoseconds, converted once by [`secs_to_ns`].

mod check;
mod load;

pub use check::SPEED_MAX_MPS;
pub use load::ScenarioError;

use serde::{Deserialize, Serialize};

use super::linear::{EQ49_DEN, EQ49_NUM};
use super::names;
use super::realistic::VehicleParams;
use super::tyre::{Burckhardt, Surface};

/// One emulator run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free text shown in logs.
    #[serde(default)]
    pub description: String,
    /// Length of the run, s. The node stops at this time.
    pub duration_s: f64,
    /// Operating speed v0, m/s: VEHICLE_SPEED = v0 + y (default 20).
    #[serde(default = "default_v0")]
    pub v0_mps: f64,
    /// Rates and the actuator timeout.
    #[serde(default)]
    pub timing: Timing,
    /// Percent-to-effort mapping of ACTUATOR_CMD.
    #[serde(default)]
    pub actuator: ActuatorMap,
    /// The plant model.
    #[serde(default)]
    pub plant: PlantSpec,
    /// Sensor noise.
    #[serde(default)]
    pub noise: Noise,
    /// Settings of the emulated cruise buttons.
    #[serde(default)]
    pub cruise: CruiseSettings,
    /// Disturbances (`[[disturbance]]`).
    #[serde(default, rename = "disturbance")]
    pub disturbances: Vec<Disturbance>,
    /// Road-surface patches (`[[surface_patch]]`), realistic mode only.
    #[serde(default, rename = "surface_patch")]
    pub surface_patches: Vec<SurfacePatch>,
    /// Bus faults (`[[fault]]`).
    #[serde(default, rename = "fault")]
    pub faults: Vec<Fault>,
    /// The driver's script (`[[driver]]`).
    #[serde(default, rename = "driver")]
    pub driver: Vec<DriverEvent>,
}

fn default_v0() -> f64 {
    20.0
}

/// Rates of the node (table `[timing]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// Plant integration rate, Hz (default 1000).
    pub internal_rate_hz: f64,
    /// WHEEL_SPEEDS and VEHICLE_DYNAMICS rate, Hz (default 100). Its period must be a whole
    /// number of internal steps.
    pub output_rate_hz: f64,
    /// Periodic CRUISE_CMD rate, Hz (default 10).
    pub cruise_rate_hz: f64,
    /// With no valid ACTUATOR_CMD for longer than this, the actuator is released (u = 0), ms
    /// (default 100).
    pub actuator_timeout_ms: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            internal_rate_hz: 1000.0,
            output_rate_hz: 100.0,
            cruise_rate_hz: 10.0,
            actuator_timeout_ms: 100.0,
        }
    }
}

/// How ACTUATOR_CMD percentages map to effort (table `[actuator]`): the bus contract's
/// scale, the inverse of imcd's mapping (defaults 10 and 10).
pub use crate::can::contract::EffortScale as ActuatorMap;

/// Linear or realistic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlantMode {
    /// `speed = v0 + G(s) u`, exactly.
    #[default]
    Linear,
    /// Vehicle with wheels, slip, drag and grade (see [`crate::plant::realistic`]).
    Realistic,
}

/// The plant (table `[plant]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Model mode (default linear).
    #[serde(default)]
    pub mode: PlantMode,
    /// G(s) numerator, descending powers of s (default eq 4.9).
    #[serde(default = "eq49_num")]
    pub num: Vec<f64>,
    /// G(s) denominator, descending powers of s (default eq 4.9).
    #[serde(default = "eq49_den")]
    pub den: Vec<f64>,
    /// Vehicle parameters (`[plant.realistic]`), realistic mode only; absent: the defaults.
    #[serde(default)]
    pub realistic: Option<VehicleParams>,
}

fn eq49_num() -> Vec<f64> {
    EQ49_NUM.to_vec()
}

fn eq49_den() -> Vec<f64> {
    EQ49_DEN.to_vec()
}

impl Default for PlantSpec {
    fn default() -> Self {
        PlantSpec {
            mode: PlantMode::Linear,
            num: eq49_num(),
            den: eq49_den(),
            realistic: None,
        }
    }
}

/// Gaussian sensor noise (table `[noise]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Standard deviation added to every speed signal (each wheel and VEHICLE_SPEED
    /// independently), m/s (default 0: no noise).
    pub speed_std_mps: f64,
    /// Seed of the noise and frame-drop generators (default 1).
    pub seed: u64,
}

impl Default for Noise {
    fn default() -> Self {
        Noise {
            speed_std_mps: 0.0,
            seed: 1,
        }
    }
}

/// Controller structure requested in CRUISE_CMD.STRUCTURE.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CruiseStructure {
    /// STRUCTURE = 0.
    #[serde(rename = "1dof")]
    OneDof,
    /// STRUCTURE = 1.
    #[serde(rename = "2dof")]
    TwoDof,
}

impl std::str::FromStr for CruiseStructure {
    type Err = String;
    /// The scenario's words: `1dof` or `2dof`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "1dof" => Ok(CruiseStructure::OneDof),
            "2dof" => Ok(CruiseStructure::TwoDof),
            _ => Err(format!(
                "unknown structure '{s}' (expected one of: 1dof 2dof)"
            )),
        }
    }
}

/// The scenario's word, `1dof` or `2dof`.
impl std::fmt::Display for CruiseStructure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CruiseStructure::OneDof => "1dof",
            CruiseStructure::TwoDof => "2dof",
        })
    }
}

impl CruiseStructure {
    /// The signal value.
    pub fn raw(self) -> f64 {
        match self {
            CruiseStructure::OneDof => 0.0,
            CruiseStructure::TwoDof => 1.0,
        }
    }
}

/// The emulated cruise buttons (table `[cruise]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CruiseSettings {
    /// Structure sent until an engage event names another (default 2dof).
    pub structure: CruiseStructure,
    /// How long a button press shows in REQUEST, s (default 0.2): the event frame and the
    /// periodic frames within this time carry it; later ones carry `none`.
    pub press_hold_s: f64,
}

impl Default for CruiseSettings {
    fn default() -> Self {
        CruiseSettings {
            structure: CruiseStructure::TwoDof,
            press_hold_s: 0.2,
        }
    }
}

/// A disturbance (`[[disturbance]]`, selected by `kind`). Each acts from `start_s` to
/// `end_s` (absent: to the end of the run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Disturbance {
    /// A step added to the effort u at the plant input, plant units.
    InputStep {
        /// Start, s.
        start_s: f64,
        /// End, s.
        #[serde(default)]
        end_s: Option<f64>,
        /// Size, plant units.
        size: f64,
    },
    /// A step added to every measured speed, m/s.
    OutputStep {
        /// Start, s.
        start_s: f64,
        /// End, s.
        #[serde(default)]
        end_s: Option<f64>,
        /// Size, m/s.
        size_mps: f64,
    },
    /// Road undulation as an input disturbance `amplitude sin(2 pi f (t - start))`.
    InputSine {
        /// Start, s.
        start_s: f64,
        /// End, s.
        #[serde(default)]
        end_s: Option<f64>,
        /// Amplitude, plant units.
        amplitude: f64,
        /// Frequency, Hz.
        freq_hz: f64,
    },
    /// A constant road grade, percent (rise per run x 100; positive uphill). Realistic only.
    GradeStep {
        /// Start, s.
        start_s: f64,
        /// End, s.
        #[serde(default)]
        end_s: Option<f64>,
        /// Grade, %.
        grade_pct: f64,
    },
    /// Road undulation as a grade `amplitude_pct sin(2 pi f (t - start))`. Realistic only.
    GradeSine {
        /// Start, s.
        start_s: f64,
        /// End, s.
        #[serde(default)]
        end_s: Option<f64>,
        /// Amplitude, % grade.
        amplitude_pct: f64,
        /// Frequency, Hz.
        freq_hz: f64,
    },
}

/// A patch of different road surface for all four wheels (`[[surface_patch]]`), realistic
/// mode only. Give `surface` or `burckhardt`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfacePatch {
    /// Start, s.
    pub start_s: f64,
    /// Length, s.
    pub duration_s: f64,
    /// A named surface.
    #[serde(default)]
    pub surface: Option<Surface>,
    /// Custom Burckhardt coefficients `[c1, c2, c3]`.
    #[serde(default)]
    pub burckhardt: Option<[f64; 3]>,
}

impl SurfacePatch {
    /// The patch's friction curve (after validation exactly one source is set).
    pub fn tyre(&self) -> Burckhardt {
        match (self.burckhardt, self.surface) {
            (Some([c1, c2, c3]), _) => Burckhardt { c1, c2, c3 },
            (None, Some(s)) => s.burckhardt(),
            (None, None) => Surface::DryAsphalt.burckhardt(),
        }
    }
}

/// The emulator's own messages a fault may target (besides `all`).
pub const TARGET_MESSAGES: [&str; 3] = [
    names::WHEEL_SPEEDS,
    names::VEHICLE_DYNAMICS,
    names::CRUISE_CMD,
];

fn all_messages() -> String {
    "all".into()
}

fn default_foreign_rate() -> f64 {
    100.0
}

fn default_true() -> bool {
    true
}

fn default_jump_step() -> u8 {
    2
}

/// A bus fault (`[[fault]]`, selected by `kind`), active from `start_s` for `duration_s`.
/// `message` is `WHEEL_SPEEDS`, `VEHICLE_DYNAMICS`, `CRUISE_CMD` or `all` (default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Fault {
    /// The message is not sent (its counter does not advance).
    Stop {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
    },
    /// Each frame is lost with probability `fraction` (seeded; counters advance, so the
    /// receiver sees jumps).
    Drop {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
        /// Probability of losing each frame, 0..=1.
        fraction: f64,
    },
    /// Frames repeat the counter value they had when the fault began (CRC still valid).
    FreezeCounter {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
    },
    /// Each frame's counter advances by `step` instead of 1 (CRC valid), so the receiver
    /// sees a skipped counter on every frame; afterwards it runs on from where it got to.
    JumpCounter {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
        /// Counter advance per frame, 2..=15 (default 2).
        #[serde(default = "default_jump_step")]
        step: u8,
    },
    /// The raw field of `signal` carries `raw` (two's complement for signed signals), with
    /// a valid counter and CRC: values the sender's saturation never produces (out of the
    /// DBC range, or the all-ones "not available" pattern).
    RawValue {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message (one that has `signal`).
        message: String,
        /// The DBC signal whose raw bits are replaced.
        signal: String,
        /// The raw integer written, within what the field holds.
        raw: i64,
    },
    /// The CRC byte is inverted.
    CorruptCrc {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
    },
    /// Frames go out with `dlc` bytes (truncated or zero-padded; default the DBC length - 1).
    WrongDlc {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
        /// Payload length to send, 0..=8.
        #[serde(default)]
        dlc: Option<u8>,
    },
    /// Frames are held back by `delay_ms` (order within a message is kept).
    Delay {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Target message.
        #[serde(default = "all_messages")]
        message: String,
        /// Delay, ms.
        delay_ms: f64,
    },
    /// The emulator sends ACTUATOR_CMD itself (imcd's own command identifier), with a valid
    /// counter and CRC, at `rate_hz`.
    ForeignSender {
        /// Start, s.
        start_s: f64,
        /// Length, s.
        duration_s: f64,
        /// THROTTLE_PCT sent (default 0).
        #[serde(default)]
        throttle_pct: f64,
        /// BRAKE_PCT sent (default 0).
        #[serde(default)]
        brake_pct: f64,
        /// ACTIVE sent (default true).
        #[serde(default = "default_true")]
        active: bool,
        /// Frames per second (default 100).
        #[serde(default = "default_foreign_rate")]
        rate_hz: f64,
    },
}

impl Fault {
    /// `(start_s, duration_s)`.
    pub fn window_s(&self) -> (f64, f64) {
        match self {
            Fault::Stop {
                start_s,
                duration_s,
                ..
            }
            | Fault::Drop {
                start_s,
                duration_s,
                ..
            }
            | Fault::FreezeCounter {
                start_s,
                duration_s,
                ..
            }
            | Fault::JumpCounter {
                start_s,
                duration_s,
                ..
            }
            | Fault::RawValue {
                start_s,
                duration_s,
                ..
            }
            | Fault::CorruptCrc {
                start_s,
                duration_s,
                ..
            }
            | Fault::WrongDlc {
                start_s,
                duration_s,
                ..
            }
            | Fault::Delay {
                start_s,
                duration_s,
                ..
            }
            | Fault::ForeignSender {
                start_s,
                duration_s,
                ..
            } => (*start_s, *duration_s),
        }
    }

    /// The target message name (`None` for the foreign sender, which targets no message of
    /// the emulator's own).
    pub fn message(&self) -> Option<&str> {
        match self {
            Fault::Stop { message, .. }
            | Fault::Drop { message, .. }
            | Fault::FreezeCounter { message, .. }
            | Fault::JumpCounter { message, .. }
            | Fault::RawValue { message, .. }
            | Fault::CorruptCrc { message, .. }
            | Fault::WrongDlc { message, .. }
            | Fault::Delay { message, .. } => Some(message),
            Fault::ForeignSender { .. } => None,
        }
    }

    /// The scenario's name for the kind (`stop`, `drop`, ...).
    pub fn kind_name(&self) -> &'static str {
        match self {
            Fault::Stop { .. } => "stop",
            Fault::Drop { .. } => "drop",
            Fault::FreezeCounter { .. } => "freeze-counter",
            Fault::JumpCounter { .. } => "jump-counter",
            Fault::RawValue { .. } => "raw-value",
            Fault::CorruptCrc { .. } => "corrupt-crc",
            Fault::WrongDlc { .. } => "wrong-dlc",
            Fault::Delay { .. } => "delay",
            Fault::ForeignSender { .. } => "foreign-sender",
        }
    }
}

/// One step of the driver's script (`[[driver]]`, selected by `action`).
///
/// Engage, set-speed and cancel are button presses sent as CRUISE_CMD (an event frame at
/// `at_s`, REQUEST held for `cruise.press_hold_s`); set-speed is an engage press carrying the
/// new SET_SPEED. Brake presses show in VEHICLE_DYNAMICS.BRAKE_PRESSED.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DriverEvent {
    /// REQUEST = engage at `set_speed_mps`, or at the vehicle's current speed when absent.
    Engage {
        /// Time, s.
        at_s: f64,
        /// Set speed, m/s; absent: hold the current speed.
        #[serde(default)]
        set_speed_mps: Option<f64>,
        /// Structure for this and later presses; absent: unchanged.
        #[serde(default)]
        structure: Option<CruiseStructure>,
    },
    /// A new set speed: absolute (`set_speed_mps`) or relative to the last one (`delta_mps`).
    SetSpeed {
        /// Time, s.
        at_s: f64,
        /// New set speed, m/s.
        #[serde(default)]
        set_speed_mps: Option<f64>,
        /// Change of the set speed, m/s.
        #[serde(default)]
        delta_mps: Option<f64>,
    },
    /// REQUEST = cancel.
    Cancel {
        /// Time, s.
        at_s: f64,
    },
    /// The brake pedal is pressed from `at_s` for `duration_s`. `effort` (plant units, >= 0)
    /// is subtracted from u meanwhile: the driver's braking (default 0: pedal signal only).
    BrakePress {
        /// Time, s.
        at_s: f64,
        /// Length, s.
        duration_s: f64,
        /// Brake effort, plant units.
        #[serde(default)]
        effort: f64,
    },
}

impl DriverEvent {
    /// Time of the event, s.
    pub fn at_s(&self) -> f64 {
        match self {
            DriverEvent::Engage { at_s, .. }
            | DriverEvent::SetSpeed { at_s, .. }
            | DriverEvent::Cancel { at_s }
            | DriverEvent::BrakePress { at_s, .. } => *at_s,
        }
    }

    /// True for cruise button presses (everything but the brake).
    pub fn is_press(&self) -> bool {
        !matches!(self, DriverEvent::BrakePress { .. })
    }
}

/// Seconds to nanoseconds, rounded (the scenario checks keep values finite and >= 0).
pub fn secs_to_ns(s: f64) -> u64 {
    (s * 1e9).round().max(0.0) as u64
}

impl Scenario {
    /// Parses and checks scenario text; `origin` names it in errors (a path).
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        load::parse(text, origin)
    }

    /// Reads, parses and checks a scenario file.
    pub fn from_file(path: impl AsRef<std::path::Path>) -> Result<Scenario, ScenarioError> {
        load::from_file(path.as_ref())
    }

    /// Checks the values a parse cannot (ranges, times, combinations).
    pub fn check(&self) -> Result<(), ScenarioError> {
        check::check(self)
    }

    /// Internal step, ns.
    pub fn internal_step_ns(&self) -> u64 {
        secs_to_ns(1.0 / self.timing.internal_rate_hz)
    }

    /// Sensor output period, ns.
    pub fn output_period_ns(&self) -> u64 {
        secs_to_ns(1.0 / self.timing.output_rate_hz)
    }

    /// Periodic CRUISE_CMD period, ns.
    pub fn cruise_period_ns(&self) -> u64 {
        secs_to_ns(1.0 / self.timing.cruise_rate_hz)
    }

    /// Run length, ns.
    pub fn duration_ns(&self) -> u64 {
        secs_to_ns(self.duration_s)
    }
}

//! The daemon's configuration: one TOML file plus `IMCD_...` environment overrides.
//!
//! Every struct denies unknown keys and every value is checked against its bounds at load time
//! ([`load`]), so a typo stops the daemon with a one-line error naming the key instead of being
//! ignored on a moving vehicle. Missing keys take the defaults below (the shipped
//! `systemd/imcd.toml` lists them all).
//!
//! Precedence, lowest first: defaults, the file, the environment, the command line.
//! The environment rule: `IMCD_` + the dotted key with each `.` written `__`, any case, e.g.
//! `IMCD_BUS__INTERFACE=vcan0` sets `bus.interface`, `IMCD_LOOP__RATE_HZ=200` sets
//! `loop.rate_hz`. The value is read as a TOML value (`200`, `0.5`, `true`, `"quoted"`), or
//! as a plain string when it is not one (`vcan0`). Every `IMCD_*` variable must name a known
//! key: `IMCD_BUS__INTERFAC=x` is an error, as a misspelt key in the file is.

mod control;
mod error;
mod load;
mod validate;

pub use control::ControlConfig;
pub use error::ConfigError;
#[doc(hidden)]
pub use load::load_text;
pub use load::{load, load_from, Overrides, DEFAULT_PATH, ENV_PREFIX, MAX_CONFIG_BYTES};

pub use crate::daemon::bus_inputs::SpeedSource;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The whole configuration, validated. Built by [`load`]; printed by [`Config::to_toml`].
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Config {
    /// `[bus]`: the CAN interface and the DBC mapping.
    pub bus: BusConfig,
    /// `[loop]`: the fixed-rate control loop.
    #[serde(rename = "loop")]
    pub run_loop: LoopConfig,
    /// `[control]`: the controller design ([`crate::imc::DesignSpec`]) and its acceptance.
    pub control: ControlConfig,
    /// `[actuator]`: how the controller's effort maps to throttle and brake percent.
    pub actuator: ActuatorConfig,
    /// `[safety]`: the safety envelope's limits and timeouts, as the envelope itself defines
    /// them (keys, units, defaults and bounds: `safety::EnvelopeConfig`); `period_s` comes from
    /// `loop.rate_hz`.
    pub safety: crate::safety::EnvelopeConfig,
    /// `[setpoint]`: how a set-speed change becomes the controller's reference (shaped by
    /// acceleration and jerk limits, or a step): `imc::setpoint::SetpointConfig`.
    pub setpoint: crate::imc::setpoint::SetpointConfig,
    /// `[telemetry]`: status frames and logs.
    pub telemetry: TelemetryConfig,
}

/// `[bus]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BusConfig {
    /// SocketCAN interface name, e.g. `can0` or `vcan0`.
    pub interface: String,
    /// The DBC file that defines every frame imcd reads and writes.
    pub dbc_path: PathBuf,
    /// Wheel speeds and vehicle dynamics older than this many loop periods are stale (a fault).
    pub stale_periods: u32,
    /// The cruise message (sent at 10 Hz) is stale after this many loop periods.
    pub cruise_stale_periods: u32,
    /// The controlled speed: `vehicle_speed` (VEHICLE_DYNAMICS.VEHICLE_SPEED) or `wheel_mean`
    /// (the mean of WHEEL_SPEEDS). `loop.trigger = "frame"` steps on this source's frame.
    pub speed_source: SpeedSource,
    /// Consumed messages (by DBC name) allowed to lack an alive counter or a CRC in the DBC.
    /// Empty by default: imcd refuses to start when a message it consumes has neither, since
    /// that would silently turn those checks off. Each name must be one of the consumed
    /// messages of `[bus.messages]`; each waiver in use is logged as a warning at start.
    pub unprotected_messages: Vec<String>,
    /// `[bus.messages]`: which DBC message plays which role.
    pub messages: MessageNames,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            interface: "can0".into(),
            dbc_path: PathBuf::from("/usr/share/imcd/imcd.dbc"),
            stale_periods: 5,
            cruise_stale_periods: 30,
            speed_source: SpeedSource::VehicleSpeed,
            unprotected_messages: Vec::new(),
            messages: MessageNames::default(),
        }
    }
}

/// `[bus.messages]`: DBC message names, so imcd maps onto a vehicle's own DBC unchanged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MessageNames {
    /// The four wheel speeds (input).
    pub wheel_speeds: String,
    /// Reference speed, slip, acceleration, brake pedal (input).
    pub vehicle_dynamics: String,
    /// Engage/cancel, set speed, structure (input).
    pub cruise: String,
    /// Throttle/brake command (output, every loop).
    pub actuator: String,
    /// Supervisor state and loop health (output).
    pub status: String,
}

impl Default for MessageNames {
    fn default() -> Self {
        Self {
            wheel_speeds: "WHEEL_SPEEDS".into(),
            vehicle_dynamics: "VEHICLE_DYNAMICS".into(),
            cruise: "CRUISE_CMD".into(),
            actuator: "ACTUATOR_CMD".into(),
            status: "IMCD_STATUS".into(),
        }
    }
}

/// What wakes the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trigger {
    /// Absolute-deadline timer at `rate_hz` (see [`crate::daemon::ticker`]).
    Timer,
    /// The arrival of the speed source's frame (`bus.speed_source`: VEHICLE_DYNAMICS or
    /// WHEEL_SPEEDS; deadline = arrival; `rate_hz` is its nominal rate).
    Frame,
}

/// What the daemon does when the loop is unhealthy (more than `overrun_limit` overruns in the
/// last `overrun_window_periods`). Missed ticks are always skipped, never caught up in a burst.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DeadlineMissPolicy {
    /// The supervisor goes to its fault state (safe command; re-engaging needs a new request).
    Fault,
    /// Send the safe command and exit non-zero, so systemd restarts the service.
    Exit,
}

/// `[loop]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopConfig {
    /// Loop rate, Hz (1..=1000). The controller is discretised at this rate.
    pub rate_hz: f64,
    /// What wakes the loop.
    pub trigger: Trigger,
    /// SCHED_FIFO priority (1..=99) for the loop thread; absent: normal scheduling.
    pub sched_fifo_priority: Option<u8>,
    /// Lock all memory (mlockall) so page faults never delay a tick.
    pub mlockall: bool,
    /// Loop health window, in loop periods.
    pub overrun_window_periods: u32,
    /// More overruns than this within the window makes the loop unhealthy.
    pub overrun_limit: u32,
    /// What an unhealthy loop does.
    pub deadline_miss_policy: DeadlineMissPolicy,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            trigger: Trigger::Timer,
            sched_fifo_priority: None,
            mlockall: false,
            overrun_window_periods: 100,
            overrun_limit: 5,
            deadline_miss_policy: DeadlineMissPolicy::Fault,
        }
    }
}

impl LoopConfig {
    /// The loop period, ns (rate_hz is validated to 1..=1000, so this is 1e6..=1e9).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }
}

/// `[actuator]`: the controller's output `u` is a signed effort in the plant's input units
/// (the input of eq 4.9). Positive effort is throttle, negative is brake:
/// `throttle_pct = u * throttle_pct_per_unit` for `u > 0`,
/// `brake_pct = -u * brake_pct_per_unit` for `u < 0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorConfig {
    /// Throttle percent per unit of positive effort.
    pub throttle_pct_per_unit: f64,
    /// Brake percent per unit of negative effort.
    pub brake_pct_per_unit: f64,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            throttle_pct_per_unit: 10.0,
            brake_pct_per_unit: 10.0,
        }
    }
}

impl ActuatorConfig {
    /// The effort-to-percent mapping this section configures.
    pub fn map(&self) -> crate::daemon::actuator::ActuatorMap {
        crate::daemon::actuator::ActuatorMap {
            throttle_pct_per_unit: self.throttle_pct_per_unit,
            brake_pct_per_unit: self.brake_pct_per_unit,
        }
    }
}

/// How logs are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogFormat {
    /// Plain text; colours and timestamps only on a terminal (journald adds its own).
    Auto,
    /// One JSON object per line.
    Json,
    /// Plain text, never colours or timestamps.
    Plain,
}

/// `[telemetry]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TelemetryConfig {
    /// Period of the status frame, ms (10..=60000).
    pub status_period_ms: u32,
    /// Period of the loop-timing log line (lateness and compute percentiles), s; 0: never.
    pub loop_report_period_s: u32,
    /// Log format.
    pub log_format: LogFormat,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            status_period_ms: 100,
            loop_report_period_s: 60,
            log_format: LogFormat::Auto,
        }
    }
}

impl Config {
    /// The effective configuration as TOML (what `imcd --check-config` prints); loading it
    /// again gives the same configuration.
    pub fn to_toml(&self) -> String {
        // Every field is a TOML-representable scalar, table or option: serialisation cannot fail.
        let mut v = match toml::Value::try_from(self) {
            Ok(v) => v,
            Err(e) => return format!("# cannot print the config: {e}\n"),
        };
        // TOML has no null: an order left to the design is spelled out, or loading the printed
        // config again would take the default preset's order in its place.
        if self.control.design.qd_order.is_none() {
            if let Some(c) = v.get_mut("control").and_then(|c| c.as_table_mut()) {
                c.insert("qd_order".into(), control::QD_ORDER_AUTO.into());
            }
        }
        toml::to_string(&v).unwrap_or_else(|e| format!("# cannot print the config: {e}\n"))
    }
}

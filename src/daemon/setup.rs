//! From a loaded configuration to what the daemon runs: the designs of both controller
//! structures (each validated with the configured plant in the loop; see
//! [`super::structures`] for which may fail), the safety envelope's limits and the control
//! loop's setup.
//! Shared by `imcd`, `imcd --check-config`, the integration tests and `imcctl replay`.

use crate::imc::report::DesignReport;
use crate::imc::simulate::Scenario;
use crate::imc::validate::Allow;
use crate::imc::{Controller, Design, DesignError, Structure};
use crate::safety::EnvelopeConfig;

use super::bus_inputs::InputSetup;
use super::config::Config;
use super::control_loop::LoopSetup;
use super::structures::{self, Designed, StructureSet};

/// Why the configuration cannot be run.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// The design parameters do not give a controller.
    #[error("control: {0}")]
    Design(#[from] DesignError),
    /// The design is unstable with the configured plant and that was not allowed.
    #[error("control: {verdict}; refusing to start (set control.allow_unstable = true or pass --allow-unstable for bench experiments only)")]
    Unstable {
        /// The plant in the loop.
        plant: String,
        /// The validation verdict.
        verdict: String,
    },
    /// The design amplifies sensor noise beyond the thesis's limit and that was not allowed.
    #[error("control: {reason}; refusing to start (raise lambda / lambda_d, or set control.allow_high_noise = true to accept it)")]
    HighNoise {
        /// The refusal, with the figures.
        reason: String,
    },
}

impl PrepareError {
    /// Why the design cannot run, without the advice on starting (for the structure that is
    /// not the configured one, which does not stop the daemon).
    pub fn reason(&self) -> String {
        match self {
            PrepareError::Design(e) => e.to_string(),
            PrepareError::Unstable { verdict, .. } => verdict.clone(),
            PrepareError::HighNoise { reason } => reason.clone(),
        }
    }
}

/// A configuration made ready to run.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// Both controller structures' designs (the configured one valid).
    pub structures: StructureSet,
    /// The control loop's setup.
    pub setup: LoopSetup,
}

impl Prepared {
    /// The configured structure's design (`control.structure`).
    pub fn design(&self) -> &Design {
        &self.structures.configured_design().design
    }

    /// Its validation report.
    pub fn report(&self) -> &DesignReport {
        &self.structures.configured_design().report
    }
}

/// The envelope's configuration: `[safety]` with the period of `[loop]`.
pub fn envelope_config(cfg: &Config) -> EnvelopeConfig {
    EnvelopeConfig {
        period_s: 1.0 / cfg.run_loop.rate_hz,
        ..cfg.safety
    }
}

/// The control loop's setup from `[bus]`, `[loop]`, `[actuator]`, `[safety]`, `[telemetry]`.
pub fn loop_setup(cfg: &Config) -> LoopSetup {
    let period_ns = cfg.run_loop.period_ns();
    let m = &cfg.bus.messages;
    LoopSetup {
        inputs: InputSetup {
            wheel_speeds: m.wheel_speeds.clone(),
            vehicle_dynamics: m.vehicle_dynamics.clone(),
            cruise: m.cruise.clone(),
            actuator: m.actuator.clone(),
            stale_after_ns: u64::from(cfg.bus.stale_periods) * period_ns,
            cruise_stale_after_ns: u64::from(cfg.bus.cruise_stale_periods) * period_ns,
            speed_source: cfg.bus.speed_source,
            unprotected_messages: cfg.bus.unprotected_messages.clone(),
        },
        actuator_message: m.actuator.clone(),
        status_message: m.status.clone(),
        actuator: cfg.actuator.map(),
        envelope: envelope_config(cfg),
        status_period_ns: u64::from(cfg.telemetry.status_period_ms) * 1_000_000,
        setpoint: cfg.setpoint,
    }
}

/// Designs and validates both structures (the discrete loop as it runs, and noise
/// amplification). The configured structure must pass, unless the config allows what it
/// fails: otherwise the error says why. The other structure only becomes unavailable.
pub fn prepare(cfg: &Config) -> Result<Prepared, PrepareError> {
    let configured = cfg.control.design.structure;
    let designed = prepare_structure(cfg, configured)?;
    let other = prepare_structure(cfg, structures::other(configured)).map_err(|e| e.reason());
    Ok(Prepared {
        structures: StructureSet::new(configured, designed, other),
        setup: loop_setup(cfg),
    })
}

/// Designs and validates `[control]` with `structure` in place of `control.structure`.
fn prepare_structure(cfg: &Config, structure: Structure) -> Result<Designed, PrepareError> {
    let mut spec = cfg.control.design.clone();
    spec.rate_hz = cfg.run_loop.rate_hz;
    spec.structure = structure;
    let design = Design::new(&spec)?;
    let report = DesignReport::new(&design, &Scenario::default())?;
    let allow = Allow {
        unstable: cfg.control.allow_unstable,
        high_noise: cfg.control.allow_high_noise,
    };
    if let Some(reason) = report.validation.refusal(allow) {
        return Err(if report.validation.stable || allow.unstable {
            PrepareError::HighNoise { reason }
        } else {
            PrepareError::Unstable {
                plant: spec.plant_label(),
                verdict: reason,
            }
        });
    }
    // What the loop will run must discretise: found here, it is a design error at start.
    Controller::new(&design)?;
    Ok(Designed { design, report })
}

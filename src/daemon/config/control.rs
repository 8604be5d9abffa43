//! `[control]`: a [`DesignSpec`] in the words `imcctl design` takes, plus `allow_unstable` and
//! `allow_high_noise`, the two explicit acceptances of a design validation refuses, and
//! `require_robust`, which turns the robustness sweep's warning into a refusal.
//!
//! `anti_windup` is `conditioned` (default) or `model` ([`crate::imc::AntiWindup`]).
//!
//! The plant in the loop is `plant` (a named model) or, when both are given, `plant_num` and
//! `plant_den` (coefficients, highest power of s first), which take its place.
//!
//! Keys left out come from `preset` (default `recommended`), so `[control] preset =
//! "thesis-2dof"` alone is a complete section. `rate_hz` may be left out: the controller is
//! discretised at `loop.rate_hz`, and a different value here is an error rather than a
//! controller silently designed for the wrong sample time.

use super::ConfigError;
use crate::imc::{AntiWindup, Cancel, DesignSpec, ModelChoice, Preset, QdRule, Structure};
use serde::{Deserialize, Serialize};

/// The resolved `[control]` section.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ControlConfig {
    /// The controller design; `design.rate_hz` equals `loop.rate_hz`.
    #[serde(flatten)]
    pub design: DesignSpec,
    /// Run a design whose closed loop is not stable (for bench experiments only).
    pub allow_unstable: bool,
    /// Run a design whose noise amplification is above the thesis's limit of 20 (logged as an
    /// error at start).
    pub allow_high_noise: bool,
    /// Refuse (exit 78) a design with an unstable corner in the default uncertainty set of
    /// [`crate::imc::robust`] instead of warning about it.
    pub require_robust: bool,
}

/// `[control]` as written: every key optional, so the preset can fill the gaps.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub(super) struct ControlFile {
    #[serde(deserialize_with = "preset_word")]
    preset: Option<Preset>,
    allow_unstable: Option<bool>,
    allow_high_noise: Option<bool>,
    require_robust: Option<bool>,
    plant: Option<ModelChoice>,
    plant_num: Option<Vec<f64>>,
    plant_den: Option<Vec<f64>>,
    model: Option<ModelChoice>,
    order: Option<usize>,
    structure: Option<Structure>,
    lambda: Option<f64>,
    lambda_d: Option<f64>,
    qd_rule: Option<QdRule>,
    cancel: Option<Cancel>,
    /// Absent: the preset's; `"auto"` (`Some(None)`): numerator degree + 2; a number: that n.
    #[serde(deserialize_with = "qd_order_word")]
    qd_order: Option<Option<usize>>,
    rate_hz: Option<f64>,
    anti_windup: Option<AntiWindup>,
}

/// The preset in `imcctl --preset`'s words (`thesis-2dof`), which `Preset`'s own serde
/// names do not match (they read `thesis2dof`).
fn preset_word<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Preset>, D::Error> {
    let word = String::deserialize(d)?;
    word.parse().map(Some).map_err(serde::de::Error::custom)
}

/// The word the effective config prints for a Q_D order left to the design (the numerator
/// degree plus 2), so that a preset whose order is fixed cannot fill it in when the printed
/// config is loaded again.
pub(super) const QD_ORDER_AUTO: &str = "auto";

/// `qd_order`: a whole number, or `"auto"`.
fn qd_order_word<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<Option<usize>>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Word {
        N(usize),
        S(String),
    }
    match Word::deserialize(d).map_err(|_| {
        serde::de::Error::custom(format!(
            "expected a whole number or \"{QD_ORDER_AUTO}\" (numerator degree + 2)"
        ))
    })? {
        Word::N(n) => Ok(Some(Some(n))),
        Word::S(s) if s == QD_ORDER_AUTO => Ok(Some(None)),
        Word::S(s) => Err(serde::de::Error::custom(format!(
            "'{s}': expected a whole number or \"{QD_ORDER_AUTO}\" (numerator degree + 2)"
        ))),
    }
}

impl ControlFile {
    /// Fills the gaps from the preset and ties the sample rate to the loop's.
    pub(super) fn resolve(self, loop_rate_hz: f64) -> Result<ControlConfig, ConfigError> {
        let base = self.preset.unwrap_or(Preset::Recommended).spec();
        if let Some(rate_hz) = self.rate_hz {
            if rate_hz != loop_rate_hz {
                return Err(ConfigError::invalid(
                    "control.rate_hz",
                    format!(
                        "{rate_hz} Hz differs from loop.rate_hz = {loop_rate_hz} Hz \
                         (the controller is discretised at the loop rate; leave it out)"
                    ),
                ));
            }
        }
        // A struct literal with no `..base`: a field added to DesignSpec fails to compile here
        // instead of being silently unconfigurable.
        let design = DesignSpec {
            plant: self.plant.unwrap_or(base.plant),
            plant_num: self.plant_num.or(base.plant_num),
            plant_den: self.plant_den.or(base.plant_den),
            model: self.model.unwrap_or(base.model),
            order: self.order.unwrap_or(base.order),
            structure: self.structure.unwrap_or(base.structure),
            lambda: self.lambda.unwrap_or(base.lambda),
            lambda_d: self.lambda_d.unwrap_or(base.lambda_d),
            qd_rule: self.qd_rule.unwrap_or(base.qd_rule),
            cancel: self.cancel.unwrap_or(base.cancel),
            qd_order: self.qd_order.unwrap_or(base.qd_order),
            rate_hz: loop_rate_hz,
            anti_windup: self.anti_windup.unwrap_or(base.anti_windup),
        };
        if design.plant_num.is_some() || design.plant_den.is_some() {
            crate::imc::models::plant(&design)
                .map_err(|e| ConfigError::invalid("control.plant_num/plant_den", e.to_string()))?;
        }
        Ok(ControlConfig {
            design,
            allow_unstable: self.allow_unstable.unwrap_or(false),
            allow_high_noise: self.allow_high_noise.unwrap_or(false),
            require_robust: self.require_robust.unwrap_or(false),
        })
    }
}

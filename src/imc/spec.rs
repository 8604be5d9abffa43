//! What a user chooses when designing an IMC speed controller: the models, the structure and
//! the tuning. Shared by `imcctl design|sim`, the daemon's `[control]` config section and the
//! plant emulator, so the three always mean the same thing by the same words.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A model of the vehicle's speed response (speed deviation in m/s per unit of actuator effort).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelChoice {
    /// The full fourth-order plant of eq 4.9.
    Full,
    /// The second-order model in the thesis's MATLAB listing, (0.01353s+0.1899)/(s^2+2.174s+1.481).
    Listing,
    /// The second-order model as printed in eq 4.10, (0.01353s+0.1899)/(s^2+2.714s+1.48).
    #[serde(rename = "eq4.10")]
    Eq410,
    /// The Routh approximant of the full plant, of order [`DesignSpec::order`].
    Routh,
    /// The Pade (time-moment matching) approximant of the full plant, of order [`DesignSpec::order`].
    Pade,
}

/// One or two degrees of freedom.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Structure {
    /// Classic IMC: Q only (Fig 2.2).
    #[serde(rename = "1dof")]
    OneDof,
    /// Set-point controller Q and disturbance-rejection controller Q_D (Fig 3.1).
    #[serde(rename = "2dof")]
    TwoDof,
}

/// Which pole condition fixes Q_D's numerator coefficients.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QdRule {
    /// Eq 3.2: 1 - G_m Q Q_D = 0 at the chosen poles of G_m, so they leave the load response.
    #[serde(rename = "eq3.2")]
    Eq32,
    /// The MATLAB listing's rule, Q_D = 1 at the chosen poles (with the listing's sign error
    /// corrected: the listing evaluates it at the mirror images -p of the poles).
    Listing,
}

/// Which poles of the internal model Q_D is asked to cancel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Cancel {
    /// Every pole of the internal model.
    All,
    /// The slowest real pole, or the least-damped complex pair.
    Slowest,
}

/// What the controller does when the applied command differs from the one it computed (the
/// envelope clamped or rate-limited it).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AntiWindup {
    /// The internal model is fed the applied command (the plain IMC anti-windup); Q and Q_D
    /// run on as if their command had been applied.
    Model,
    /// As `model`, and Q's state is conditioned on the applied command (Hanus): Q is advanced
    /// with the input that would have produced the applied command, so its state describes
    /// what the plant was actually given.
    Conditioned,
}

/// A complete controller design request.
/// Missing fields take the recommended preset's values (see [`Preset::Recommended`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DesignSpec {
    /// The model of the vehicle in the loop (the "true" plant for validation and simulation);
    /// not used when [`DesignSpec::plant_num`] and [`DesignSpec::plant_den`] are given.
    pub plant: ModelChoice,
    /// The plant in the loop given by its numerator coefficients, highest power of s first
    /// (continuous time); with `plant_den`, it takes the place of `plant`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_num: Option<Vec<f64>>,
    /// The plant's denominator coefficients, highest power of s first.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_den: Option<Vec<f64>>,
    /// The controller's internal model G_m.
    pub model: ModelChoice,
    /// Order of the reduced model when `model` is `routh` or `pade`.
    pub order: usize,
    /// 1-DOF or 2-DOF.
    pub structure: Structure,
    /// Set-point filter time constant lambda, s (eq 2.9).
    pub lambda: f64,
    /// Disturbance-rejection filter time constant lambda_d, s (eq 3.1); 2-DOF only.
    pub lambda_d: f64,
    /// Pole condition for Q_D.
    pub qd_rule: QdRule,
    /// Which poles Q_D cancels.
    pub cancel: Cancel,
    /// The n of Q_D's denominator (lambda_d s + 1)^n; `None`: numerator degree + 2.
    pub qd_order: Option<usize>,
    /// Controller sample rate, Hz.
    pub rate_hz: f64,
    /// What the controller does under saturation.
    pub anti_windup: AntiWindup,
}

/// A named set of choices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The thesis's 1-DOF design: listing model, lambda = 0.9 (the value eq 4.13 was computed with).
    #[serde(rename = "thesis-1dof")]
    Thesis1dof,
    /// The thesis's 2-DOF design as its MATLAB listing runs it: listing model, lambda = 0.33,
    /// lambda_d = 0.26, the listing's Q_D rule.
    #[serde(rename = "thesis-2dof")]
    Thesis2dof,
    /// The design this project recommends for the full plant (see README).
    Recommended,
}

impl Default for DesignSpec {
    fn default() -> Self {
        Preset::Recommended.spec()
    }
}

impl Preset {
    /// The design this preset stands for (plant in the loop: the full eq 4.9 model).
    pub fn spec(self) -> DesignSpec {
        let base = DesignSpec {
            plant: ModelChoice::Full,
            plant_num: None,
            plant_den: None,
            model: ModelChoice::Listing,
            order: 2,
            structure: Structure::OneDof,
            lambda: 0.9,
            lambda_d: 0.26,
            qd_rule: QdRule::Eq32,
            cancel: Cancel::All,
            qd_order: None,
            rate_hz: 100.0,
            // The evidence is in README "Anti-windup": it recovers after saturation where the
            // model anti-windup does not, and is the same to the bit when nothing saturates.
            anti_windup: AntiWindup::Conditioned,
        };
        match self {
            Preset::Thesis1dof => base,
            Preset::Thesis2dof => DesignSpec {
                structure: Structure::TwoDof,
                lambda: 0.33,
                lambda_d: 0.26,
                qd_rule: QdRule::Listing,
                ..base
            },
            Preset::Recommended => DesignSpec {
                model: ModelChoice::Full,
                structure: Structure::TwoDof,
                lambda: RECOMMENDED_LAMBDA_S,
                lambda_d: RECOMMENDED_LAMBDA_D_S,
                qd_rule: QdRule::Eq32,
                cancel: Cancel::Slowest,
                qd_order: Some(RECOMMENDED_QD_ORDER),
                ..base
            },
        }
    }
}

impl DesignSpec {
    /// The design in one line, as the realistic-plant reports head their output:
    /// `2dof eq3.2 lambda=1.19 lambda_d=2 model=full rate=100 Hz anti-windup=...`.
    pub fn one_line(&self) -> String {
        format!(
            "{} {} lambda={} lambda_d={} model={} rate={} Hz anti-windup={}",
            self.structure,
            self.qd_rule,
            self.lambda,
            self.lambda_d,
            self.model,
            self.rate_hz,
            self.anti_windup
        )
    }

    /// The plant in the loop, in words: the named model, or the coefficients.
    pub fn plant_label(&self) -> String {
        match (&self.plant_num, &self.plant_den) {
            (Some(n), Some(d)) => format!("{n:?}/{d:?}"),
            _ => self.plant.to_string(),
        }
    }
}

// The recommended design is the pick of `imcctl tune --robust --max-noise-gain 4 --objective
// load-iae` under the thesis's noise limit (amplification <= 20), phase margin >= 45 deg and
// gain margin >= 6 dB; the noise gain limit keeps one speed quantum's command step inside the
// envelope's rate limit (README "Recommended design"). `tests/sh/preset_pick.sh` fails when the
// tuner stops picking it.

/// Recommended set-point filter time constant, s (see README "Recommended design").
pub const RECOMMENDED_LAMBDA_S: f64 = 1.19;
/// Recommended disturbance filter time constant, s (see README "Recommended design").
pub const RECOMMENDED_LAMBDA_D_S: f64 = 2.0;
/// Recommended n of Q_D's denominator (lambda_d s + 1)^n (see README "Recommended design").
pub const RECOMMENDED_QD_ORDER: usize = 2;

/// A word that names no choice.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("unknown {what} '{got}' (expected one of: {expected})")]
pub struct ParseChoiceError {
    what: &'static str,
    got: String,
    expected: &'static str,
}

macro_rules! words {
    ($ty:ty, $what:literal, $( $word:literal => $val:expr ),+ $(,)?) => {
        impl FromStr for $ty {
            type Err = ParseChoiceError;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                match s {
                    $( $word => Ok($val), )+
                    _ => Err(ParseChoiceError {
                        what: $what,
                        got: s.to_string(),
                        expected: concat!($( $word, " " ),+).trim_ascii_end(),
                    }),
                }
            }
        }
        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                $( if *self == $val { return f.write_str($word); } )+
                unreachable!()
            }
        }
    };
}

words!(ModelChoice, "model", "full" => ModelChoice::Full, "listing" => ModelChoice::Listing,
    "eq4.10" => ModelChoice::Eq410, "routh" => ModelChoice::Routh, "pade" => ModelChoice::Pade);
words!(Structure, "structure", "1dof" => Structure::OneDof, "2dof" => Structure::TwoDof);
words!(QdRule, "Q_D rule", "eq3.2" => QdRule::Eq32, "listing" => QdRule::Listing);
words!(Cancel, "cancel choice", "all" => Cancel::All, "slowest" => Cancel::Slowest);
words!(AntiWindup, "anti-windup", "model" => AntiWindup::Model, "conditioned" => AntiWindup::Conditioned);
words!(Preset, "preset", "thesis-1dof" => Preset::Thesis1dof, "thesis-2dof" => Preset::Thesis2dof,
    "recommended" => Preset::Recommended);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_round_trip_and_unknown_words_name_the_choices() {
        for m in [
            ModelChoice::Full,
            ModelChoice::Listing,
            ModelChoice::Eq410,
            ModelChoice::Routh,
            ModelChoice::Pade,
        ] {
            assert_eq!(m.to_string().parse::<ModelChoice>(), Ok(m));
        }
        let e = "fulll".parse::<ModelChoice>().unwrap_err().to_string();
        assert_eq!(
            e,
            "unknown model 'fulll' (expected one of: full listing eq4.10 routh pade)"
        );
    }

    #[test]
    fn preset_words_are_the_same_in_toml_and_on_the_command_line() {
        #[derive(Deserialize)]
        struct P {
            p: Preset,
        }
        for w in ["thesis-1dof", "thesis-2dof", "recommended"] {
            let p: P = toml::from_str(&format!("p = '{w}'")).unwrap();
            assert_eq!(p.p, w.parse::<Preset>().unwrap());
            assert_eq!(p.p.to_string(), w);
        }
    }

    #[test]
    fn spec_toml_uses_the_same_words_as_the_cli() {
        let s: DesignSpec = toml::from_str(
            "plant='full'\nmodel='eq4.10'\norder=2\nstructure='2dof'\nlambda=0.9\nlambda_d=0.3\nqd_rule='eq3.2'\ncancel='slowest'\nrate_hz=100.0\n",
        )
        .unwrap();
        assert_eq!(s.model, ModelChoice::Eq410);
        assert_eq!(s.structure, Structure::TwoDof);
        assert!(toml::from_str::<DesignSpec>("plant='full'\nbogus=1").is_err());
    }
}

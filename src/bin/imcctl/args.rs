//! The design flags shared by `imcctl design`, `imcctl sim`, `imcctl robust` and `imcctl tune`.

use std::path::PathBuf;

use anyhow::Context;
use imcd::imc::{AntiWindup, Cancel, DesignSpec, ModelChoice, Preset, QdRule, Structure};

/// Design choices; each flag overrides the preset or config file it starts from.
#[derive(clap::Args, Debug, Clone)]
pub struct DesignArgs {
    /// Start from a named design: thesis-1dof, thesis-2dof or recommended (the default).
    #[arg(long)]
    pub preset: Option<Preset>,
    /// Start from the `[control]` section of a daemon TOML config (imcd.toml).
    #[arg(long, conflicts_with = "preset")]
    pub config: Option<PathBuf>,
    /// The model in the loop: full (eq 4.9), listing or eq4.10; `imcctl sim` also takes
    /// realistic (plant/'s nonlinear vehicle, see its --help).
    #[arg(long, conflicts_with_all = ["plant_num", "plant_den"], value_parser = parse_plant)]
    pub plant: Option<PlantChoice>,
    /// The plant in the loop by its numerator coefficients "b_m ... b_0", highest power of s
    /// first (continuous time; with --plant-den, in place of --plant).
    #[arg(long = "plant-num", value_name = "COEFFS", allow_hyphen_values = true)]
    pub plant_num: Option<String>,
    /// The plant's denominator coefficients "a_n ... a_0", highest power of s first.
    #[arg(long = "plant-den", value_name = "COEFFS", allow_hyphen_values = true)]
    pub plant_den: Option<String>,
    /// The internal model: full, listing, eq4.10, routh or pade (reductions of full to --order).
    #[arg(long)]
    pub model: Option<ModelChoice>,
    /// Order of the routh/pade reduction.
    #[arg(long)]
    pub order: Option<usize>,
    /// 1dof or 2dof.
    #[arg(long)]
    pub structure: Option<Structure>,
    /// Set-point filter time constant lambda, s (eq 2.9).
    #[arg(long)]
    pub lambda: Option<f64>,
    /// Disturbance filter time constant lambda_d, s (eq 3.1).
    #[arg(long = "lambda-d")]
    pub lambda_d: Option<f64>,
    /// Q_D pole condition: eq3.2 or listing.
    #[arg(long = "qd-rule")]
    pub qd_rule: Option<QdRule>,
    /// Poles Q_D cancels: all or slowest.
    #[arg(long)]
    pub cancel: Option<Cancel>,
    /// The n of Q_D's denominator (lambda_d s + 1)^n, or auto (numerator degree + 2).
    #[arg(long = "qd-order", value_parser = qd_order_arg)]
    pub qd_order: Option<QdOrderArg>,
    /// Controller rate, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Under saturation: model (the internal model is fed the applied command) or
    /// conditioned (and Q's state is conditioned on it, Hanus).
    #[arg(long = "anti-windup")]
    pub anti_windup: Option<AntiWindup>,
}

impl DesignArgs {
    /// The design request these flags describe.
    pub fn spec(&self) -> anyhow::Result<DesignSpec> {
        Ok(self.spec_and_acceptance()?.0)
    }

    /// The design request, and whether the `--config` file's `[control]` explicitly accepts
    /// a noise amplification above the thesis's limit (`allow_high_noise = true`).
    pub fn spec_and_acceptance(&self) -> anyhow::Result<(DesignSpec, bool)> {
        let (mut s, allow_high_noise) = match (&self.preset, &self.config) {
            (Some(p), _) => (p.spec(), false),
            (None, Some(path)) => control_section(path)?,
            (None, None) => (Preset::Recommended.spec(), false),
        };
        if let Some(v) = self.plant {
            let PlantChoice::Model(v) = v else {
                return Err(BadInput(
                    "--plant realistic is only for imcctl sim (imcctl robust takes --realistic)"
                        .into(),
                )
                .into());
            };
            s.plant = v;
            s.plant_num = None;
            s.plant_den = None;
        }
        match (&self.plant_num, &self.plant_den) {
            (Some(n), Some(d)) => {
                s.plant_num = Some(coefficients("--plant-num", n)?);
                s.plant_den = Some(coefficients("--plant-den", d)?);
            }
            (None, None) => {}
            _ => {
                return Err(
                    BadInput("--plant-num and --plant-den go together: give both".into()).into(),
                )
            }
        }
        if let Some(v) = self.model {
            s.model = v;
        }
        if let Some(v) = self.order {
            s.order = v;
        }
        if let Some(v) = self.structure {
            s.structure = v;
        }
        if let Some(v) = self.lambda {
            s.lambda = v;
        }
        if let Some(v) = self.lambda_d {
            s.lambda_d = v;
        }
        if let Some(v) = self.qd_rule {
            s.qd_rule = v;
        }
        if let Some(v) = self.cancel {
            s.cancel = v;
        }
        if let Some(QdOrderArg(n)) = self.qd_order {
            s.qd_order = n;
        }
        if let Some(v) = self.rate {
            s.rate_hz = v;
        }
        if let Some(v) = self.anti_windup {
            s.anti_windup = v;
        }
        if s.plant_num.is_some() || s.plant_den.is_some() {
            // Named here, not in the design: a bad plant is the user's input (exit 2).
            imcd::imc::models::plant(&s).map_err(|e| BadInput(e.to_string()))?;
        }
        Ok((s, allow_high_noise))
    }
}

/// `--qd-order`: a number, or `auto` (`None`: numerator degree + 2).
#[derive(Clone, Copy, Debug)]
pub struct QdOrderArg(pub Option<usize>);

fn qd_order_arg(s: &str) -> Result<QdOrderArg, String> {
    if s == "auto" {
        return Ok(QdOrderArg(None));
    }
    s.parse()
        .map(|n| QdOrderArg(Some(n)))
        .map_err(|_| format!("'{s}': expected a whole number or auto"))
}

/// `--plant`: a named LTI model, or the realistic vehicle (`imcctl sim` only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlantChoice {
    /// A named model of `imc::models`.
    Model(ModelChoice),
    /// plant/'s realistic vehicle.
    Realistic,
}

fn parse_plant(s: &str) -> Result<PlantChoice, String> {
    if s == "realistic" {
        return Ok(PlantChoice::Realistic);
    }
    s.parse::<ModelChoice>()
        .map(PlantChoice::Model)
        .map_err(|e| format!("{e} (imcctl sim also takes realistic)"))
}

impl DesignArgs {
    /// True for `--plant realistic`.
    pub fn realistic(&self) -> bool {
        self.plant == Some(PlantChoice::Realistic)
    }

    /// The design request with `--plant realistic` taken out (the design keeps its own
    /// plant for validation; the realistic vehicle is the caller's).
    pub fn spec_without_realistic(&self) -> anyhow::Result<DesignSpec> {
        let mut a = self.clone();
        if a.realistic() {
            a.plant = None;
        }
        a.spec()
    }
}

/// Input the user must fix (bad coefficients): `imcctl` exits 2 for it, as for a bad flag.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// "b_m ... b_0": numbers separated by spaces or commas.
fn coefficients(flag: &str, text: &str) -> Result<Vec<f64>, BadInput> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse::<f64>()
                .map_err(|_| BadInput(format!("{flag}: '{t}' is not a number")))
        })
        .collect()
}

/// The `[control]` table of a daemon config file, as a design request, with its
/// `allow_high_noise`. `allow_unstable` is ignored here: `imcctl design` always exits 2 for
/// an unstable design.
fn control_section(path: &std::path::Path) -> anyhow::Result<(DesignSpec, bool)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut doc: toml::Table = toml::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.message()))?;
    let mut control = match doc.remove("control") {
        Some(toml::Value::Table(t)) => t,
        Some(_) => anyhow::bail!("{}: [control] is not a table", path.display()),
        None => toml::Table::new(),
    };
    control.remove("allow_unstable");
    control.remove("require_robust");
    // As the daemon reads the section: keys left out come from `preset` (default
    // recommended), `qd_order = "auto"` is numerator degree + 2, the rate is loop.rate_hz.
    let base = match control.remove("preset") {
        None => Preset::Recommended.spec(),
        Some(toml::Value::String(w)) => w
            .parse::<Preset>()
            .map_err(|e| anyhow::anyhow!("{}: control.preset: {e}", path.display()))?
            .spec(),
        Some(v) => anyhow::bail!(
            "{}: control.preset: expected a word, got {v}",
            path.display()
        ),
    };
    let auto_qd_order =
        matches!(control.get("qd_order"), Some(toml::Value::String(w)) if w == "auto");
    if auto_qd_order {
        control.remove("qd_order");
    }
    let loop_rate = doc
        .get("loop")
        .and_then(|l| l.get("rate_hz"))
        .and_then(|r| r.as_float().or(r.as_integer().map(|i| i as f64)));
    let allow_high_noise = match control.remove("allow_high_noise") {
        None => false,
        Some(toml::Value::Boolean(b)) => b,
        Some(v) => anyhow::bail!(
            "{}: control.allow_high_noise: expected true or false, got {v}",
            path.display()
        ),
    };
    let mut merged = toml::Table::try_from(&base)
        .map_err(|e| anyhow::anyhow!("{}: control: {e}", path.display()))?;
    merged.extend(control);
    let mut spec = toml::Value::Table(merged)
        .try_into::<DesignSpec>()
        .map_err(|e| anyhow::anyhow!("{}: control: {}", path.display(), e.message()))?;
    if auto_qd_order {
        spec.qd_order = None;
    }
    if let Some(r) = loop_rate {
        spec.rate_hz = r;
    }
    Ok((spec, allow_high_noise))
}

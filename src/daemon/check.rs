//! What `imcd --check-config` prints.

use crate::imc::Structure;

use super::config::Config;
use super::setup::Prepared;
use super::structures;
use crate::imc::robust::RobustReport;

/// The `--check-config` report: the effective configuration as TOML, then the design report of
/// the configured structure (models, Q, Q_D, noise amplification, closed-loop validation with
/// the configured plant in the loop, and the simulated thesis scenario) and the verdict on the
/// other structure, each report line as a TOML comment so the whole output still loads as a
/// config.
pub fn check_config_report(config: &Config, prepared: &Prepared) -> String {
    let mut out = config.to_toml();
    out.push_str("\n# ---- design report (imcctl design gives the same) ----\n");
    for line in prepared.report().to_string().lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    let set = &prepared.structures;
    let other = structures::other(set.configured());
    match set.get(other) {
        Ok(d) => out.push_str(&format!(
            "# ---- structure {other} (chosen per engagement by CRUISE_CMD.STRUCTURE): available ----\n# {}\n",
            d.report.validation.verdict
        )),
        Err(why) => out.push_str(&format!(
            "# ---- structure {other} (chosen per engagement by CRUISE_CMD.STRUCTURE): UNAVAILABLE, engage requests for it are refused ----\n# {why}\n"
        )),
    }
    for name in &config.bus.unprotected_messages {
        out.push_str(&format!(
            "# WARNING: bus.unprotected_messages: {name} may run without alive counter or CRC checks (imcd warns at start for each one the DBC lacks)\n"
        ));
    }
    for s in [Structure::OneDof, Structure::TwoDof] {
        let Ok(d) = set.get(s) else { continue };
        if !d.report.validation.stable {
            out.push_str(&format!("# WARNING: UNSTABLE design, allowed by control.allow_unstable: bench experiments only ({s})\n"));
        }
        if !d.report.validation.noise_ok {
            out.push_str(&format!(
                "# WARNING: noise amplification {:.3} above the thesis's limit of 20, allowed by control.allow_high_noise ({s})\n",
                d.report.validation.noise_amplification
            ));
        }
    }
    out
}

/// The robustness sweep's table as TOML comments, and a warning line when a point of the
/// set is unstable (a refusal instead with `control.require_robust = true`, before this).
pub fn robust_comment(report: &RobustReport) -> String {
    let mut out = String::from("# ---- robustness (imcctl robust gives the same) ----\n");
    for line in report.to_string().lines() {
        out.push_str("# ");
        out.push_str(line);
        out.push('\n');
    }
    if !report.all_stable {
        out.push_str(&format!(
            "# WARNING: {} (set control.require_robust = true to refuse such a design)\n",
            report.verdict()
        ));
    }
    out
}

//! The robustness sweep of the configured structure's design (the other structure, chosen per
//! engagement, is validated but not swept) ([`crate::imc::robust`], the default
//! uncertainty set: DC gain +-20 %, the lightly damped pair's frequency +-20 % and damping
//! x0.5..x2, 0..2 samples of delay) for `imcd --check-config` (always: a warning, or a
//! refusal with `control.require_robust = true`) and for a start with `require_robust = true`
//! (a refusal). A start without it skips the sweep, which simulates every corner.

use crate::imc::robust::{sweep, RobustReport, UncertaintySet};
use crate::imc::DesignError;

use super::config::Config;
use super::setup::Prepared;

/// Why the sweep refused the configuration (exit 78, as any other config refusal).
#[derive(Debug, thiserror::Error)]
pub enum RobustError {
    /// The sweep could not be carried out.
    #[error("control: robustness sweep: {0}")]
    Design(#[from] DesignError),
    /// A corner of the set is unstable and `control.require_robust = true`.
    #[error("control: {0}; refusing to start (control.require_robust = true; `imcctl robust --config FILE` shows the table)")]
    NotRobust(String),
}

/// Sweeps the prepared design over the default set; refuses an unstable corner when
/// `control.require_robust` is set.
pub fn robust_check(cfg: &Config, prepared: &Prepared) -> Result<RobustReport, RobustError> {
    let report = sweep(prepared.design(), &UncertaintySet::default())?;
    if cfg.control.require_robust && !report.all_stable {
        return Err(RobustError::NotRobust(report.verdict()));
    }
    Ok(report)
}

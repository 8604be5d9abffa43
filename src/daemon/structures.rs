//! The controller structure per engagement: both IMC structures (1-DOF and 2-DOF) are designed
//! and validated at start-up from the same `[control]` parameters, and each engage request
//! chooses one with `CRUISE_CMD.STRUCTURE`.
//!
//! Rules (the bus contract's comments in `dbc/imcd.dbc` say the same):
//!
//! - `control.structure` is the configured structure. Its design must be valid, or imcd
//!   refuses to start as it always did (exit 78): a configuration whose own choice cannot run
//!   is a configuration error. It is also the structure of every engage when the DBC's cruise
//!   message has no STRUCTURE signal.
//! - The other structure is designed with the same parameters (lambda, lambda_d, models, ...).
//!   If its design fails, is unstable with the plant in the loop or amplifies noise beyond the
//!   limit (as `control.allow_unstable` / `allow_high_noise` judge it), imcd still starts; the
//!   structure is unavailable, and one line at start says so.
//! - STRUCTURE is read with an engage request from outside Active (Standby, Fault, Off). A
//!   request for an unavailable structure, or a STRUCTURE value that names none, is refused
//!   before the envelope sees it: no engage, the state stays as it was, and the status frame
//!   reports FAULT_BITS bit 12 STRUCTURE_REFUSED (an event, not a fault).
//! - While Active, STRUCTURE is not read: a request then only changes the set speed, and the
//!   running controller is never switched mid-engagement (a switch would need the new
//!   controller's states initialised to the old one's trajectory; ignoring it until the next
//!   engagement is the simple safe choice). IMCD_STATUS.ACTIVE_STRUCTURE shows the running
//!   structure, so a driver interface can see its request was not applied.

use std::fmt;

use crate::can::contract::{active_structure, structure};
use crate::imc::report::DesignReport;
use crate::imc::{Controller, Design, DesignError, Structure};

/// One structure's validated design.
#[derive(Clone, Debug)]
pub struct Designed {
    /// The design.
    pub design: Design,
    /// Its validation report (the thesis scenario simulated at the loop rate).
    pub report: DesignReport,
}

/// Both structures as prepared at start-up: the configured one (always valid) and the other,
/// valid or with the reason it was refused.
#[derive(Clone, Debug)]
pub struct StructureSet {
    configured: Structure,
    configured_design: Designed,
    other: Result<Designed, String>,
}

/// The structure that is not `s`.
pub fn other(s: Structure) -> Structure {
    match s {
        Structure::OneDof => Structure::TwoDof,
        Structure::TwoDof => Structure::OneDof,
    }
}

/// `CRUISE_CMD.STRUCTURE`'s value for `s`.
pub fn cruise_raw(s: Structure) -> u8 {
    match s {
        Structure::OneDof => structure::ONE_DOF,
        Structure::TwoDof => structure::TWO_DOF,
    }
}

/// The structure `CRUISE_CMD.STRUCTURE = raw` names, if any.
pub fn from_cruise_raw(raw: f64) -> Option<Structure> {
    [Structure::OneDof, Structure::TwoDof]
        .into_iter()
        .find(|&s| f64::from(cruise_raw(s)) == raw)
}

/// `IMCD_STATUS.ACTIVE_STRUCTURE`'s value: the running structure while Active, else none.
pub fn status_raw(active: Option<Structure>) -> u8 {
    match active {
        None => active_structure::NONE,
        Some(Structure::OneDof) => active_structure::ONE_DOF,
        Some(Structure::TwoDof) => active_structure::TWO_DOF,
    }
}

impl StructureSet {
    /// The set from the configured structure's design and the other's outcome.
    pub fn new(
        configured: Structure,
        configured_design: Designed,
        other: Result<Designed, String>,
    ) -> StructureSet {
        StructureSet {
            configured,
            configured_design,
            other,
        }
    }

    /// `control.structure`.
    pub fn configured(&self) -> Structure {
        self.configured
    }

    /// The configured structure's design (valid by construction).
    pub fn configured_design(&self) -> &Designed {
        &self.configured_design
    }

    /// The design of `s`, or why it is unavailable.
    pub fn get(&self, s: Structure) -> Result<&Designed, &str> {
        if s == self.configured {
            Ok(&self.configured_design)
        } else {
            self.other.as_ref().map_err(String::as_str)
        }
    }

    /// True when both structures can be engaged.
    pub fn all_available(&self) -> bool {
        self.other.is_ok()
    }

    /// The start-up line: which structures can be engaged, and why one cannot.
    pub fn summary(&self) -> String {
        let c = self.configured;
        let o = other(c);
        match &self.other {
            Ok(_) => format!(
                "controller structures available: {c} (control.structure) and {o}; CRUISE_CMD.STRUCTURE chooses one per engagement"
            ),
            Err(why) => format!(
                "controller structures available: {c} (control.structure) only; {o} is UNAVAILABLE and engage requests for it are refused: {why}"
            ),
        }
    }
}

/// Why an engage request was refused for its structure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StructureRefusal {
    /// The structure's design was refused at start-up.
    Unavailable(Structure),
    /// The STRUCTURE value names no structure (a DBC whose range allows more than 0 and 1).
    Unknown(f64),
}

impl fmt::Display for StructureRefusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Unavailable(s) => write!(f, "structure {s} has no valid design"),
            Self::Unknown(raw) => write!(f, "CRUISE_CMD.STRUCTURE = {raw} names no structure"),
        }
    }
}

/// The run-time controllers of the available structures and the one running. Allocates
/// nothing after construction: choosing and engaging only switch an index and reset states.
#[derive(Clone, Debug)]
pub struct Controllers {
    /// Indexed by [`slot`]: None for an unavailable structure.
    slots: [Option<Controller>; 2],
    configured: Structure,
    /// The structure `compute`/`commit` drive.
    running: Structure,
    /// The structure the latest accepted choice named: it runs from the next `engage`.
    chosen: Structure,
}

fn slot(s: Structure) -> usize {
    match s {
        Structure::OneDof => 0,
        Structure::TwoDof => 1,
    }
}

impl Controllers {
    /// Discretises every available structure's design.
    pub fn new(set: &StructureSet) -> Result<Controllers, DesignError> {
        let mut slots = [None, None];
        for s in [Structure::OneDof, Structure::TwoDof] {
            if let Ok(d) = set.get(s) {
                slots[slot(s)] = Some(Controller::new(&d.design)?);
            }
        }
        Ok(Controllers {
            slots,
            configured: set.configured(),
            running: set.configured(),
            chosen: set.configured(),
        })
    }

    /// Chooses the structure for an engage request from outside Active. `requested` is the
    /// request's CRUISE_CMD.STRUCTURE (None: the DBC has no such signal, so the configured
    /// structure). On Ok the structure runs from the next [`engage`](Self::engage).
    pub fn choose(&mut self, requested: Option<f64>) -> Result<Structure, StructureRefusal> {
        let s = match requested {
            None => self.configured,
            Some(raw) => from_cruise_raw(raw).ok_or(StructureRefusal::Unknown(raw))?,
        };
        if self.slots[slot(s)].is_none() {
            return Err(StructureRefusal::Unavailable(s));
        }
        self.chosen = s;
        Ok(s)
    }

    /// The tick of engaging: the chosen structure runs, from rest (bumpless).
    pub fn engage(&mut self) {
        self.running = self.chosen;
        if let Some(c) = &mut self.slots[slot(self.running)] {
            c.reset();
        }
    }

    /// The structure `compute` and `commit` drive.
    pub fn running(&self) -> Structure {
        self.running
    }

    /// The running controller's command (see [`Controller::compute`]); NaN, which the
    /// envelope turns into a CONTROLLER fault, if it had none (construction rules that out).
    pub fn compute(&mut self, r: f64, y: f64) -> f64 {
        match &mut self.slots[slot(self.running)] {
            Some(c) => c.compute(r, y),
            None => f64::NAN,
        }
    }

    /// Tells the running controller the command that was applied (see [`Controller::commit`]).
    pub fn commit(&mut self, u_applied: f64) {
        if let Some(c) = &mut self.slots[slot(self.running)] {
            c.commit(u_applied);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_values_round_trip_and_the_status_adds_one() {
        for s in [Structure::OneDof, Structure::TwoDof] {
            assert_eq!(from_cruise_raw(f64::from(cruise_raw(s))), Some(s));
            assert_eq!(status_raw(Some(s)), cruise_raw(s) + 1);
            assert_eq!(other(other(s)), s);
        }
        assert_eq!(from_cruise_raw(2.0), None);
        assert_eq!(from_cruise_raw(0.5), None);
        assert_eq!(status_raw(None), 0);
    }
}

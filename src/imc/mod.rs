//! IMC design (1-DOF and 2-DOF) and the run-time discrete controller.
//!
//! Design: [`spec::DesignSpec`] -> [`design::Design`] (Q by eq 2.8, Q_D by eqs 3.1/3.2),
//! then [`validate`] tells the truth about the design with the plant in the loop.

pub mod closed_loop;
pub mod controller;
pub mod design;
pub mod discrete_loop;
pub mod error;
pub mod filter;
pub mod models;
pub mod noise;
pub mod one_dof;
pub mod report;
pub mod robust;
pub mod setpoint;
pub mod simulate;
pub mod spec;
pub mod tune;
pub mod two_dof;
pub mod validate;

pub use controller::Controller;
pub use design::Design;
pub use error::DesignError;
pub use spec::{AntiWindup, Cancel, DesignSpec, ModelChoice, Preset, QdRule, Structure};

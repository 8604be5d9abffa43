//! imcd: vehicle speed control by two-degree-of-freedom Internal Model Control over CAN.
//!
//! The layers, lowest first; data flows one way and a layer only imports the ones below it:
//!
//! - [`lti`]: linear time-invariant maths (polynomials, transfer functions, state space,
//!   discretisation, model-order reduction, time responses). No I/O.
//! - [`imc`]: IMC design (1-DOF and 2-DOF) and the run-time discrete controller.
//! - [`can`]: the bus: DBC codec, counters and CRC, transports, candump logs.
//! - [`safety`]: the safety envelope, the only path by which a command reaches the bus.
//! - [`daemon`]: configuration, the fixed-rate loop, wiring, telemetry.
//! - [`plant`]: the vehicle models, scenarios and the emulator node of `imcd-plant`.
//! - [`offline`]: `imcctl`'s work: traces, plots, the replay of logs through the daemon's
//!   control loop, summaries. At the top: nothing imports it.

pub mod can;
pub mod daemon;
#[doc(hidden)]
pub mod fuzzing;
pub mod imc;
pub mod lti;
pub mod offline;
pub mod plant;
pub mod safety;

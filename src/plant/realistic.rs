//! The realistic plant: a longitudinal vehicle with four wheels, tyre slip after eqs 4.1-4.3,
//! aerodynamic drag, rolling resistance and road grade, driven by eq 4.9's dynamics.
//!
//! # Model
//!
//! Wheels i = FL, FR, RL, RR with angular speed `w_i` (rad/s), vehicle speed `v` (m/s):
//!
//! - eq 4.1, per wheel: `I dw_i/dt = T_drive,i - T_brake,i - F_i r`
//! - eq 4.3: `F_i = mu(lambda_i) N_i`, `mu` from [`Burckhardt`], static loads
//!   `N = M g cos(theta)` split by `front_load_share` (no load transfer)
//! - slip: `lambda_i = (w_i r - v) / max(v, w_i r, slip_min_speed_mps)` (positive = wheelspin)
//! - eq 4.2 with resistances: `M dv/dt = sum F_i - F_aero - F_roll - M g sin(theta)`,
//!   `F_aero = 0.5 rho C_d A v |v|`, `F_roll = C_rr M g cos(theta)` (faded to 0 below 0.1 m/s)
//!
//! # How eq 4.9 drives it
//!
//! Eq 4.9 is read as the response of the whole vehicle, so the powertrain is given the
//! dynamics that make the rigid-wheel, small-signal vehicle reproduce it exactly: the net
//! wheel force demand is
//!
//! `F_cmd = F0 + P(s) u`, `P(s) = (M_eff s + c_v) G(s)`,
//!
//! with `F0 = F_aero(v0) + F_roll` (so `u = 0` cruises at `v0` on a flat road),
//! `M_eff = M + 4 I / r^2` (body plus wheel inertia) and `c_v = dF_aero/dv (v0) = rho C_d A v0`.
//! With no slip and drag linearised at `v0`, `M_eff dv/dt = F_cmd - F_res(v)` then gives
//! `v - v0 = G(s) u`. Positive `F_cmd` is drive torque `F_drive r / 2` on each driven wheel,
//! `F_drive = min(F_cmd, max_drive_force_n, max_drive_power_w / (w r)_driven)` (the engine's
//! limits; the power limit, taken at the driven wheels' speed, is what bounds wheel spin);
//! negative `F_cmd` is brake torque on all four (front share `brake_front_share`). What makes
//! the realistic mode differ from the linear one: tyre slip (small on dry roads, large and
//! unstable past the friction peak on a low-friction patch), nonlinear drag, and grade.
//!
//! # Integration
//!
//! `P(s)` by exact ZOH at the internal step (its force output interpolated linearly across the
//! step); the mechanics by `substeps` sub-steps per internal step, each wheel by linearised
//! backward Euler (the slip dynamics have time constants of ~2 ms at 20 m/s, and shorter at
//! low speed), the body by forward Euler. Wheel speeds are kept >= 0 (brakes lock, never
//! reverse) and so is `v` (the model does not roll backwards).

use serde::{Deserialize, Serialize};

use super::error::PlantError;
use super::tyre::{Burckhardt, Surface};
use crate::lti::{c2d_zoh, DiscreteSsState, Poly, Ss, Tf};

/// Gravitational acceleration, m/s^2.
pub const G_MPS2: f64 = 9.80665;

/// Speed below which rolling resistance fades out linearly, m/s (avoids a force
/// discontinuity at standstill).
const ROLL_FADE_MPS: f64 = 0.1;

/// Which axle the powertrain drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Axle {
    /// Front-wheel drive (FL, FR).
    Front,
    /// Rear-wheel drive (RL, RR).
    Rear,
}

/// Physical parameters of the realistic mode (scenario table `[plant.realistic]`). The
/// defaults describe a 1500 kg front-wheel-drive passenger car on dry asphalt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Vehicle mass M, kg (default 1500).
    pub mass_kg: f64,
    /// Rolling radius r, m (default 0.30).
    pub wheel_radius_m: f64,
    /// Rotational inertia I of one wheel with its share of the driveline, kg m^2 (default 1.2).
    pub wheel_inertia_kgm2: f64,
    /// Air density rho, kg/m^3 (default 1.2).
    pub air_density_kgpm3: f64,
    /// Drag coefficient C_d (default 0.30).
    pub drag_coefficient: f64,
    /// Frontal area A, m^2 (default 2.2).
    pub frontal_area_m2: f64,
    /// Rolling resistance coefficient C_rr (default 0.012).
    pub rolling_resistance: f64,
    /// Share of the static weight on the front axle (default 0.6).
    pub front_load_share: f64,
    /// Driven axle (default front).
    pub driven_axle: Axle,
    /// Share of the brake force on the front axle (default 0.6).
    pub brake_front_share: f64,
    /// Largest drive force at the wheels, N (default 8000: first-gear torque).
    pub max_drive_force_n: f64,
    /// Largest drive power at the wheels, W (default 100 kW): the drive force is at most
    /// this over the driven wheels' circumferential speed, which is what bounds wheel spin.
    pub max_drive_power_w: f64,
    /// The road surface outside low-friction patches (default dry asphalt).
    pub surface: Surface,
    /// Custom Burckhardt coefficients `[c1, c2, c3]` replacing `surface`.
    pub burckhardt: Option<[f64; 3]>,
    /// Mechanics sub-steps per internal step (default 10, i.e. 0.1 ms at 1 kHz).
    pub substeps: u32,
    /// Floor of the slip denominator, m/s (default 0.5).
    pub slip_min_speed_mps: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams {
            mass_kg: 1500.0,
            wheel_radius_m: 0.30,
            wheel_inertia_kgm2: 1.2,
            air_density_kgpm3: 1.2,
            drag_coefficient: 0.30,
            frontal_area_m2: 2.2,
            rolling_resistance: 0.012,
            front_load_share: 0.6,
            driven_axle: Axle::Front,
            brake_front_share: 0.6,
            max_drive_force_n: 8000.0,
            max_drive_power_w: 100_000.0,
            surface: Surface::DryAsphalt,
            burckhardt: None,
            substeps: 10,
            slip_min_speed_mps: 0.5,
        }
    }
}

impl VehicleParams {
    /// The base surface's friction curve.
    pub fn tyre(&self) -> Burckhardt {
        match self.burckhardt {
            Some([c1, c2, c3]) => Burckhardt { c1, c2, c3 },
            None => self.surface.burckhardt(),
        }
    }

    /// Checks every parameter; the error names the scenario key.
    pub fn validate(&self) -> Result<(), PlantError> {
        let positive: [(&'static str, f64); 8] = [
            ("plant.realistic.max_drive_force_n", self.max_drive_force_n),
            ("plant.realistic.max_drive_power_w", self.max_drive_power_w),
            ("plant.realistic.mass_kg", self.mass_kg),
            ("plant.realistic.wheel_radius_m", self.wheel_radius_m),
            (
                "plant.realistic.wheel_inertia_kgm2",
                self.wheel_inertia_kgm2,
            ),
            (
                "plant.realistic.slip_min_speed_mps",
                self.slip_min_speed_mps,
            ),
            ("plant.realistic.air_density_kgpm3", self.air_density_kgpm3),
            ("plant.realistic.frontal_area_m2", self.frontal_area_m2),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(param(name, format!("must be a positive number, got {v}")));
            }
        }
        let non_negative: [(&'static str, f64); 2] = [
            ("plant.realistic.drag_coefficient", self.drag_coefficient),
            (
                "plant.realistic.rolling_resistance",
                self.rolling_resistance,
            ),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(param(name, format!("must be >= 0, got {v}")));
            }
        }
        let shares: [(&'static str, f64); 2] = [
            ("plant.realistic.front_load_share", self.front_load_share),
            ("plant.realistic.brake_front_share", self.brake_front_share),
        ];
        for (name, v) in shares {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(param(name, format!("must lie in [0, 1], got {v}")));
            }
        }
        let driven_share = match self.driven_axle {
            Axle::Front => self.front_load_share,
            Axle::Rear => 1.0 - self.front_load_share,
        };
        if driven_share <= 0.0 {
            return Err(param(
                "plant.realistic.front_load_share",
                "leaves no load on the driven axle".into(),
            ));
        }
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(param(
                "plant.realistic.substeps",
                format!("must lie in 1..=1000, got {}", self.substeps),
            ));
        }
        self.tyre()
            .validate()
            .map_err(|r| param("plant.realistic.burckhardt", r))
    }

    /// Effective translating mass: body plus the four wheels' rotational inertia, kg.
    pub fn effective_mass_kg(&self) -> f64 {
        self.mass_kg + 4.0 * self.wheel_inertia_kgm2 / (self.wheel_radius_m * self.wheel_radius_m)
    }

    /// Aerodynamic drag at `v`, N (opposes motion).
    pub fn aero_n(&self, v_mps: f64) -> f64 {
        0.5 * self.air_density_kgpm3
            * self.drag_coefficient
            * self.frontal_area_m2
            * v_mps
            * v_mps.abs()
    }

    /// Rolling resistance at `v` on grade `theta`, N.
    pub fn rolling_n(&self, v_mps: f64, grade_rad: f64) -> f64 {
        let fade = (v_mps / ROLL_FADE_MPS).clamp(-1.0, 1.0);
        self.rolling_resistance * self.mass_kg * G_MPS2 * grade_rad.cos() * fade
    }

    /// Total resistance (drag, rolling, grade) at `v`, N.
    pub fn resistance_n(&self, v_mps: f64, grade_rad: f64) -> f64 {
        self.aero_n(v_mps)
            + self.rolling_n(v_mps, grade_rad)
            + self.mass_kg * G_MPS2 * grade_rad.sin()
    }

    /// Slope of the flat-road resistance at `v0`, N/(m/s): `rho C_d A v0` (rolling resistance
    /// is constant above 0.1 m/s).
    pub fn resistance_slope(&self, v0_mps: f64) -> f64 {
        let fade = if v0_mps.abs() < ROLL_FADE_MPS {
            self.rolling_resistance * self.mass_kg * G_MPS2 / ROLL_FADE_MPS
        } else {
            0.0
        };
        self.air_density_kgpm3 * self.drag_coefficient * self.frontal_area_m2 * v0_mps.abs() + fade
    }
}

fn param(name: &'static str, reason: String) -> PlantError {
    PlantError::Parameter { name, reason }
}

/// What the road is like during one internal step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Road {
    /// Grade angle, rad (positive uphill).
    pub grade_rad: f64,
    /// Tyre-road friction curve (all four wheels).
    pub tyre: Burckhardt,
}

/// Wheel order, as in the DBC's WHEEL_SPEEDS.
pub const WHEELS: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// The realistic plant's state and parameters.
#[derive(Clone, Debug)]
pub struct RealisticPlant {
    p: VehicleParams,
    powertrain: DiscreteSsState,
    f0_n: f64,
    v_mps: f64,
    omega: [f64; 4],
    accel_mps2: f64,
    normal_n: [f64; 4],
    driven: [bool; 4],
    brake_share: [f64; 4],
    dt_s: f64,
    f_cmd_n: f64,
    f_drive_n: f64,
    tyre_force_n: [f64; 4],
}

/// Where a run of the realistic plant starts, for a vehicle whose powertrain was shaped at
/// another point (see [`RealisticPlant::at_point`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatingPoint {
    /// Vehicle speed at the start, m/s.
    pub speed_mps: f64,
    /// Road grade at the start, rad (positive uphill).
    pub grade_rad: f64,
    /// The vehicle's mass, kg (the body; the powertrain keeps the shaping's).
    pub mass_kg: f64,
    /// The net wheel force demand at `u = 0`, N. `None`: the resistance at this point
    /// (drag, rolling, grade), so `u = 0` holds the speed there, as the emulator's `v0` does;
    /// `Some(0.0)` is a coast-down (no drive, no brake).
    pub trim_force_n: Option<f64>,
}

impl RealisticPlant {
    /// The vehicle cruising at `v0_mps` on a flat road with `u = 0`, in equilibrium (driven
    /// wheels at the slip that carries the resistance). `g` is the speed response the
    /// powertrain is shaped to reproduce (eq 4.9); it must be strictly proper.
    pub fn new(
        g: &Tf,
        v0_mps: f64,
        dt_s: f64,
        p: &VehicleParams,
        tyre: Burckhardt,
    ) -> Result<Self, PlantError> {
        let point = OperatingPoint {
            speed_mps: v0_mps,
            grade_rad: 0.0,
            mass_kg: p.mass_kg,
            trim_force_n: None,
        };
        Self::at_point(g, v0_mps, p, &point, dt_s, tyre)
    }

    /// The vehicle `p` with its powertrain shaped so that at `shaped_at_mps` on a flat road,
    /// with `p`'s own mass, its small-signal response is `g` ([`Self::new`]), started at
    /// `point` instead: another speed, grade or mass. The powertrain's dynamics `P(s)` stay
    /// those of the shaping point, so away from it the speed response is no longer `g`: its
    /// gain and poles move with the drag slope `rho C_d A v` and the mass, as a real
    /// vehicle's do. The wheels start at the slip that carries the trim force (brake slip on
    /// all four wheels when it is negative), the vehicle at `point.speed_mps`; the run is in
    /// equilibrium when the trim is the resistance and the road stays at `point.grade_rad`.
    /// An error names the point when the surface `tyre` cannot carry the trim force.
    pub fn at_point(
        g: &Tf,
        shaped_at_mps: f64,
        p: &VehicleParams,
        point: &OperatingPoint,
        dt_s: f64,
        tyre: Burckhardt,
    ) -> Result<Self, PlantError> {
        p.validate()?;
        if !g.is_strictly_proper() {
            return Err(param(
                "plant.num",
                "the realistic mode needs a strictly proper G(s) (numerator degree below the denominator's)".into(),
            ));
        }
        let m_eff = p.effective_mass_kg();
        let c_v = p.resistance_slope(shaped_at_mps);
        let gn = g.normalize();
        let num = Poly::from_descending(&[m_eff, c_v]) * gn.num();
        let h = Tf::new(num, gn.den().clone())?;
        let powertrain = c2d_zoh(&Ss::from_tf(&h)?, dt_s)?.state()?;
        let p = VehicleParams {
            mass_kg: point.mass_kg,
            ..p.clone()
        };
        p.validate()?;
        let v0_mps = point.speed_mps;
        if !(v0_mps.is_finite() && v0_mps >= 0.0) {
            return Err(param(
                "v0_mps",
                format!("must be a speed >= 0, got {v0_mps}"),
            ));
        }
        let f0_n = point
            .trim_force_n
            .unwrap_or_else(|| p.resistance_n(v0_mps, point.grade_rad));

        let weight = p.mass_kg * G_MPS2;
        let front = weight * p.front_load_share / 2.0;
        let rear = weight * (1.0 - p.front_load_share) / 2.0;
        let normal_n = [front, front, rear, rear];
        let driven = match p.driven_axle {
            Axle::Front => [true, true, false, false],
            Axle::Rear => [false, false, true, true],
        };
        let bf = p.brake_front_share / 2.0;
        let br = (1.0 - p.brake_front_share) / 2.0;
        let brake_share = [bf, bf, br, br];

        let r = p.wheel_radius_m;
        let cos = point.grade_rad.cos();
        let mut omega = [v0_mps / r; 4];
        let mut tyre_force_n = [0.0; 4];
        for i in 0..4 {
            // Drive acts on the driven wheels, a brake on all four by the brake shares.
            let per_wheel = if f0_n >= 0.0 {
                if !driven[i] {
                    continue;
                }
                f0_n / 2.0
            } else {
                f0_n * brake_share[i]
            };
            if per_wheel == 0.0 {
                continue;
            }
            let lambda = tyre
                .slip_for_mu(per_wheel.abs() / (normal_n[i] * cos))
                .ok_or_else(|| {
                    param(
                        "v0_mps",
                        format!(
                            "the surface cannot carry the {f0_n:.0} N needed to cruise at {v0_mps} m/s"
                        ),
                    )
                })?;
            // lambda = 1 - v/(w r) when the wheel is faster than the vehicle (drive), and
            // w r / v - 1 when slower (brake).
            omega[i] = if per_wheel > 0.0 {
                v0_mps / (r * (1.0 - lambda))
            } else {
                v0_mps * (1.0 - lambda) / r
            };
            tyre_force_n[i] = per_wheel;
        }
        Ok(RealisticPlant {
            p,
            powertrain,
            f0_n,
            v_mps: v0_mps,
            omega,
            accel_mps2: 0.0,
            normal_n,
            driven,
            brake_share,
            dt_s,
            f_cmd_n: f0_n,
            f_drive_n: f0_n.max(0.0),
            tyre_force_n,
        })
    }

    /// Applies effort `u` (plant units) for one internal step on `road`.
    pub fn step(&mut self, u: f64, road: &Road) {
        let f_start = self.powertrain.output_given(u);
        self.powertrain.commit(u);
        let f_end = self.powertrain.output_given(u);
        let n = self.p.substeps;
        let h = self.dt_s / f64::from(n);
        for j in 0..n {
            let frac = (f64::from(j) + 0.5) / f64::from(n);
            let f_cmd = self.f0_n + f_start + (f_end - f_start) * frac;
            self.substep(f_cmd, road, h);
        }
    }

    fn substep(&mut self, f_cmd: f64, road: &Road, h: f64) {
        let p = &self.p;
        let r = p.wheel_radius_m;
        let inertia = p.wheel_inertia_kgm2;
        let v = self.v_mps;
        let eps = p.slip_min_speed_mps;
        let cos = road.grade_rad.cos();
        self.f_cmd_n = f_cmd;
        // The engine turns with the driven wheels: its power caps the force at their speed.
        let mut w_driven = 0.0;
        for i in 0..4 {
            if self.driven[i] {
                w_driven += 0.5 * self.omega[i] * r;
            }
        }
        let f_avail = p
            .max_drive_force_n
            .min(p.max_drive_power_w / w_driven.max(1.0));
        let f_drive = f_cmd.clamp(0.0, f_avail);
        self.f_drive_n = f_drive;
        for i in 0..4 {
            let t_drive = if self.driven[i] {
                f_drive * r / 2.0
            } else {
                0.0
            };
            let t_brake = if f_cmd < 0.0 {
                -f_cmd * r * self.brake_share[i]
            } else {
                0.0
            };
            let normal = self.normal_n[i] * cos;
            let w = self.omega[i];
            let (lambda, dl_dw) = slip_and_derivative(w * r, v, eps);
            let (mu, dmu) = road.tyre.mu_and_slope(lambda);
            let fx = mu * normal;
            let wdot = (t_drive - t_brake - fx * r) / inertia;
            // d(wdot)/dw through the tyre force; linearised backward Euler on the stable
            // branch (jac < 0), forward Euler past the peak where the physics is unstable.
            let jac = -(r / inertia) * normal * dmu * dl_dw * r;
            let denom = (1.0 - h * jac).max(1.0);
            self.omega[i] = (w + h * wdot / denom).max(0.0);
        }
        let mut fx_sum = 0.0;
        for i in 0..4 {
            let (lambda, _) = slip_and_derivative(self.omega[i] * r, v, eps);
            let fx = road.tyre.mu(lambda) * self.normal_n[i] * cos;
            self.tyre_force_n[i] = fx;
            fx_sum += fx;
        }
        let a = (fx_sum - p.resistance_n(v, road.grade_rad)) / p.mass_kg;
        self.accel_mps2 = a;
        self.v_mps = (v + h * a).max(0.0);
    }

    /// Vehicle speed, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.v_mps
    }

    /// Wheel circumferential speeds `w_i r`, FL, FR, RL, RR, m/s.
    pub fn wheel_speeds_mps(&self) -> [f64; 4] {
        self.omega.map(|w| w * self.p.wheel_radius_m)
    }

    /// Mean slip ratio of the driven wheels (positive = wheelspin).
    pub fn driven_slip(&self) -> f64 {
        let r = self.p.wheel_radius_m;
        let (mut s, mut n) = (0.0, 0.0);
        for i in 0..4 {
            if self.driven[i] {
                s +=
                    slip_and_derivative(self.omega[i] * r, self.v_mps, self.p.slip_min_speed_mps).0;
                n += 1.0;
            }
        }
        s / n
    }

    /// Slip ratio of each wheel.
    pub fn wheel_slips(&self) -> [f64; 4] {
        let r = self.p.wheel_radius_m;
        self.omega
            .map(|w| slip_and_derivative(w * r, self.v_mps, self.p.slip_min_speed_mps).0)
    }

    /// Longitudinal acceleration (last sub-step), m/s^2.
    pub fn accel_mps2(&self) -> f64 {
        self.accel_mps2
    }

    /// The net wheel force demand of the last sub-step, N.
    pub fn force_demand_n(&self) -> f64 {
        self.f_cmd_n
    }

    /// The drive force actually applied (demand within the force and power limits), N.
    pub fn drive_force_n(&self) -> f64 {
        self.f_drive_n
    }

    /// The demand at `u = 0` in equilibrium, N.
    pub fn cruise_force_n(&self) -> f64 {
        self.f0_n
    }

    /// Longitudinal tyre forces of the last sub-step, N.
    pub fn tyre_forces_n(&self) -> [f64; 4] {
        self.tyre_force_n
    }

    /// The parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.p
    }
}

/// Slip `(w - v) / max(v, w, eps)` of circumferential speed `w` against vehicle speed `v`,
/// and its derivative with respect to `w`.
pub fn slip_and_derivative(w_mps: f64, v_mps: f64, eps: f64) -> (f64, f64) {
    let d = v_mps.max(w_mps).max(eps);
    let lambda = (w_mps - v_mps) / d;
    let dl_dw = if d == w_mps && w_mps > v_mps {
        v_mps / (w_mps * w_mps)
    } else {
        1.0 / d
    };
    (lambda, dl_dw)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(tyre: Burckhardt) -> Road {
        Road {
            grade_rad: 0.0,
            tyre,
        }
    }

    #[test]
    fn starts_in_equilibrium() {
        let p = VehicleParams::default();
        let tyre = p.tyre();
        let mut plant =
            RealisticPlant::new(&super::super::linear::eq49(), 20.0, 1e-3, &p, tyre).unwrap();
        let slip0 = plant.driven_slip();
        assert!(slip0 > 0.0 && slip0 < 0.01, "{slip0}");
        for _ in 0..5000 {
            plant.step(0.0, &flat(tyre));
        }
        assert!(
            (plant.speed_mps() - 20.0).abs() < 1e-6,
            "{}",
            plant.speed_mps()
        );
        assert!((plant.driven_slip() - slip0).abs() < 1e-6);
    }

    #[test]
    fn slip_definition() {
        let (l, d) = slip_and_derivative(22.0, 20.0, 0.5);
        assert!((l - 2.0 / 22.0).abs() < 1e-15);
        // d/dw (1 - v/w) = v/w^2
        assert!((d - 20.0 / 484.0).abs() < 1e-15);
        let (l, d) = slip_and_derivative(18.0, 20.0, 0.5);
        assert!((l + 0.1).abs() < 1e-15 && (d - 0.05).abs() < 1e-15);
        let (l, _) = slip_and_derivative(0.0, 20.0, 0.5);
        assert_eq!(l, -1.0);
        let (l, _) = slip_and_derivative(0.1, 0.0, 0.5);
        assert!((l - 0.2).abs() < 1e-15);
    }
}

//! `imcctl sim --plant realistic` and `imcctl robust --realistic` (issue 11 item 6): the
//! offline loop with plant/'s realistic vehicle, against closed forms of the vehicle's
//! physics (not against its own output).
//!
//! The constants are the default vehicle's, written out here: rho 1.2 kg/m^3, C_d 0.30,
//! A 2.2 m^2, C_rr 0.012, M 1500 kg, r 0.30 m, I 1.2 kg m^2 per wheel, 60 % of the weight on
//! the driven front axle, g 9.80665 m/s^2; the powertrain is shaped for eq 4.9 at 20 m/s, so
//! its steady force per plant unit is P(0) = rho C_d A 20 G(0), G(0) = 0.0783 / 0.0424.

use imcd::imc::simulate::{DisturbanceKind, Scenario as LoopScenario};
use imcd::imc::{Design, Preset};
use imcd::offline::realistic::{self, Point, RealisticRun, Vehicle, VehicleSample, Verdict};
use imcd::offline::realistic_sweep::{self, Grid, PointOutcome};
use imcd::plant::realistic::{OperatingPoint, RealisticPlant, Road, VehicleParams};
use imcd::plant::tyre::Surface;
use imcd::plant::Scenario;

const RHO_CDA: f64 = 1.2 * 0.30 * 2.2;
const M_KG: f64 = 1500.0;
const G: f64 = 9.80665;
const CRR: f64 = 0.012;

/// Drag plus rolling resistance on a flat road, N.
fn flat_resistance_n(v: f64) -> f64 {
    0.5 * RHO_CDA * v * v + CRR * M_KG * G
}

/// Steady wheel force per plant unit of the powertrain shaped at 20 m/s, N.
fn force_per_unit_n() -> f64 {
    RHO_CDA * 20.0 * (0.0783 / 0.0424)
}

fn design() -> Design {
    Design::new(&Preset::Recommended.spec()).unwrap()
}

fn loop_scenario(vehicle: &Vehicle, duration_s: f64, setpoint: f64) -> LoopScenario {
    let (u_min, u_max) = vehicle.envelope_limits();
    LoopScenario {
        duration_s,
        setpoint,
        disturbance: DisturbanceKind::None,
        u_min: Some(u_min),
        u_max: Some(u_max),
        ..LoopScenario::default()
    }
}

fn point(speed_mps: f64, surface: Surface) -> Point {
    Point {
        speed_mps,
        grade_pct: 0.0,
        mass_pct: 0.0,
        surface: Some(surface),
    }
}

/// Runs and keeps the last loop sample's command and every vehicle sample.
fn run_keep(
    vehicle: &Vehicle,
    sc: &LoopScenario,
    p: &Point,
) -> (RealisticRun, f64, Vec<(f64, VehicleSample)>) {
    let mut u_last = f64::NAN;
    let mut trace = Vec::new();
    let run = realistic::run(&design(), sc, vehicle, p, |s, v| {
        u_last = s.u;
        trace.push((s.t, *v));
        Ok(())
    })
    .unwrap();
    (run, u_last, trace)
}

#[test]
fn steady_drive_force_is_drag_plus_rolling_and_the_command_maps_to_it() {
    let vehicle = realistic::default_vehicle().unwrap();
    for (v, secs) in [(10.0, 200.0), (20.0, 400.0), (30.0, 200.0)] {
        let sc = loop_scenario(&vehicle, secs, 1.0);
        let (run, u, trace) = run_keep(&vehicle, &sc, &point(v, Surface::DryAsphalt));
        let end = trace.last().unwrap().1;
        // Steady: the tyres carry drag and rolling resistance at the speed reached.
        let want_n = flat_resistance_n(end.speed_mps);
        // u = 0 holds the resistance at the engaged speed v: the loop adds what the extra
        // 1 m/s costs, through the powertrain's steady gain.
        let want_u = (flat_resistance_n(v + 1.0) - flat_resistance_n(v)) / force_per_unit_n();
        println!(
            "v {v} -> {:.5} m/s after {secs} s: tyre force {:.3} N (closed form {want_n:.3}), command {u:.5} (closed form {want_u:.5})",
            end.speed_mps, end.tyre_force_n
        );
        assert!(run.figures.diverged_at_s.is_none(), "{run:?}");
        assert!(
            (end.speed_mps - (v + 1.0)).abs() < 5e-3,
            "{}",
            end.speed_mps
        );
        assert!(
            (end.tyre_force_n - want_n).abs() < 0.1,
            "{} vs {want_n}",
            end.tyre_force_n
        );
        assert!((end.force_demand_n - want_n).abs() < 0.1);
        if v == 20.0 {
            // At the shaping point the loop is the design's: it settles, and its command
            // is the closed form's (away from it the plant's slow pair, no longer the one
            // Q_D cancels, takes minutes to settle: the command is not steady within the run).
            assert_eq!(run.verdict, Verdict::Ok, "{run:?}");
            assert!((u - want_u).abs() < 2e-3 * want_u, "{u} vs {want_u}");
        }
    }
}

#[test]
fn a_grade_adds_m_g_sin_theta_to_the_steady_force() {
    // A +1.5 % grade step at 20 s on the default vehicle at 20 m/s (set point held). A grade
    // is a force on the body, not an effort at the plant input: the speed sees it through
    // 1 / (M_eff s + rho C_d A v), a 98 s mode at 20 m/s that Q_D (which cancels G's poles)
    // does not cancel, so the loop takes minutes to take it all up: 800 s.
    let s = Scenario::parse(
        "duration_s = 800.0\n[plant]\nmode = \"realistic\"\n[[disturbance]]\nkind = \"grade-step\"\nstart_s = 20.0\ngrade_pct = 1.5\n",
        "grade test",
    )
    .unwrap();
    let vehicle = Vehicle::from_scenario(&s).unwrap();
    let sc = loop_scenario(&vehicle, 800.0, 0.0);
    let (run, u, trace) = run_keep(&vehicle, &sc, &point(20.0, Surface::DryAsphalt));
    let theta = 0.015f64.atan();
    let extra_n = M_KG * G * theta.sin() + CRR * M_KG * G * (theta.cos() - 1.0);
    let want_n = flat_resistance_n(20.0) + extra_n;
    let end = trace.last().unwrap().1;
    println!(
        "grade 1.5 %: tyre force {:.3} N (closed form {want_n:.3}), command {u:.5} (closed form {:.5})",
        end.tyre_force_n,
        extra_n / force_per_unit_n()
    );
    assert!(run.figures.diverged_at_s.is_none());
    assert!((end.grade_pct - 1.5).abs() < 1e-12);
    assert!((end.speed_mps - 20.0).abs() < 1e-3, "{}", end.speed_mps);
    assert!((end.tyre_force_n - want_n).abs() < 0.05);
    assert!((u - extra_n / force_per_unit_n()).abs() < 2e-3 * u.abs());
    // The load needs 7.5 plant units (75 % throttle), inside the envelope's 10: a grade
    // change of 2 % is about all the shaped powertrain's authority above its trim.
    assert!(u > 7.0 && u < 8.0, "{u}");
}

#[test]
fn on_ice_the_driven_tyres_saturate_at_mu_max_and_the_acceleration_at_its_closed_form() {
    // A +1 m/s step at 5 m/s on ice (mu_max 0.05): the step asks for more than the driven
    // axle can carry, so the front wheels spin and the tyre force saturates at
    // mu_max N_driven. With the front wheels spinning and the rear ones rolling with the
    // vehicle, (M + 2 I / r^2) a = mu N_driven - F_res(v): the acceleration's closed form.
    let vehicle = realistic::default_vehicle().unwrap();
    let sc = loop_scenario(&vehicle, 30.0, 1.0);
    let (run, _, trace) = run_keep(&vehicle, &sc, &point(5.0, Surface::Ice));
    let mu_max = 0.05;
    let n_driven = 0.6 * M_KG * G;
    let m_rolling = M_KG + 2.0 * 1.2 / (0.30 * 0.30);
    assert_eq!(trace[0].1.mu_max, Surface::Ice.burckhardt().peak().1);
    let (mut spinning, mut worst_rel) = (0, 0.0f64);
    for w in trace.windows(2) {
        let (t0, a) = w[0];
        let (t1, b) = w[1];
        // Every tyre force, at every instant, within the friction limit of the whole car.
        assert!(
            b.tyre_force_n <= mu_max * M_KG * G + 1e-6,
            "t {t1}: {}",
            b.tyre_force_n
        );
        if a.slip > 0.5 && b.slip > 0.5 && a.force_demand_n > 0.0 && b.force_demand_n > 0.0 {
            spinning += 1;
            let accel = (b.speed_mps - a.speed_mps) / (t1 - t0);
            let v = 0.5 * (a.speed_mps + b.speed_mps);
            let want = (mu_max * n_driven - flat_resistance_n(v)) / m_rolling;
            worst_rel = worst_rel.max(((accel - want) / want).abs());
        }
    }
    println!(
        "ice: {spinning} periods of wheelspin, acceleration within {:.3} % of the closed form; slip peak {:.3}",
        worst_rel * 100.0,
        run.vehicle.slip_peak
    );
    assert!(spinning > 50, "{spinning}");
    assert!(worst_rel < 0.01, "{worst_rel}");
    assert!(matches!(run.verdict, Verdict::Wheelspin { .. }));
}

#[test]
fn on_dry_asphalt_the_slip_stays_on_the_stable_branch() {
    let vehicle = realistic::default_vehicle().unwrap();
    let sc = LoopScenario {
        disturbance: DisturbanceKind::Input,
        ..loop_scenario(&vehicle, 90.0, 1.0)
    };
    let (run, _, _) = run_keep(&vehicle, &sc, &point(20.0, Surface::DryAsphalt));
    let (slip_star, _) = Surface::DryAsphalt.burckhardt().peak();
    assert!(run.vehicle.slip_peak > 0.0 && run.vehicle.slip_peak < 0.1 * slip_star);
    assert_eq!(run.verdict, Verdict::Ok);
}

#[test]
fn coast_down_with_no_drive_matches_the_closed_form() {
    // Engine off (trim force 0, u = 0) from 30 m/s with the mass 20 % above the shaped
    // vehicle's: M_eff dv/dt = -(a v^2 + b), a = rho C_d A / 2, b = C_rr M g, M_eff = M +
    // 4 I / r^2, so v(t) = sqrt(b/a) tan(atan(v0 sqrt(a/b)) - sqrt(a b) t / M_eff).
    let p = VehicleParams::default();
    let m = 1.2 * M_KG;
    let op = OperatingPoint {
        speed_mps: 30.0,
        grade_rad: 0.0,
        mass_kg: m,
        trim_force_n: Some(0.0),
    };
    let tyre = p.tyre();
    let mut plant =
        RealisticPlant::at_point(&imcd::plant::linear::eq49(), 20.0, &p, &op, 1e-3, tyre).unwrap();
    let road = Road {
        grade_rad: 0.0,
        tyre,
    };
    let (a, b) = (0.5 * RHO_CDA, CRR * m * G);
    let m_eff = m + 4.0 * 1.2 / (0.30 * 0.30);
    let v_at = |t: f64| {
        (b / a).sqrt() * ((30.0 * (a / b).sqrt()).atan() - (a * b).sqrt() * t / m_eff).tan()
    };
    let mut worst = 0.0f64;
    for k in 1..=30_000 {
        plant.step(0.0, &road);
        if k % 1000 == 0 {
            let t = k as f64 * 1e-3;
            worst = worst.max((plant.speed_mps() - v_at(t)).abs());
        }
    }
    println!(
        "coast-down 30 s: v = {:.4} m/s, closed form {:.4}, worst difference {worst:.2e} m/s",
        plant.speed_mps(),
        v_at(30.0)
    );
    assert!(
        v_at(30.0) < 23.0,
        "the closed form decelerates: {}",
        v_at(30.0)
    );
    assert!(worst < 2e-3, "{worst}");
}

#[test]
fn zero_command_holds_the_engaged_speed_on_a_grade_and_with_another_mass() {
    // u = 0 holds the trim: the resistance at the engaged point, grade and mass included.
    let vehicle = realistic::default_vehicle().unwrap();
    let sc = LoopScenario {
        u_min: Some(0.0),
        u_max: Some(0.0),
        ..loop_scenario(&vehicle, 20.0, 1.0)
    };
    let p = Point {
        speed_mps: 12.0,
        grade_pct: -4.0,
        mass_pct: 20.0,
        surface: Some(Surface::WetAsphalt),
    };
    let (_, _, trace) = run_keep(&vehicle, &sc, &p);
    let theta = (-0.04f64).atan();
    let want_n = 0.5 * RHO_CDA * 144.0 + 1.2 * M_KG * G * (CRR * theta.cos() + theta.sin());
    for (t, v) in &trace {
        assert!((v.speed_mps - 12.0).abs() < 1e-6, "t {t}: {}", v.speed_mps);
        assert!(
            (v.force_demand_n - want_n).abs() < 1e-6,
            "{}",
            v.force_demand_n
        );
    }
    assert!(want_n < 0.0, "downhill it brakes: {want_n}");
}

#[test]
fn the_sweep_is_the_single_runs_whatever_the_threads() {
    let vehicle = realistic::default_vehicle().unwrap();
    let grid = Grid {
        speeds_mps: vec![5.0, 40.0],
        grades_pct: vec![6.0],
        masses_pct: vec![-20.0],
        surfaces: vec![Surface::WetAsphalt, Surface::Ice],
    };
    let one = realistic_sweep::sweep(&design(), &vehicle, &grid, 1).unwrap();
    let three = realistic_sweep::sweep(&design(), &vehicle, &grid, 3).unwrap();
    assert_eq!(one, three);
    assert_eq!(one.points.len(), 4);
    let sc = realistic_sweep::point_scenario(&vehicle);
    for (p, outcome) in grid.points().iter().zip(&one.points) {
        match outcome {
            PointOutcome::Ran(r) => {
                let alone = realistic::run(&design(), &sc, &vehicle, p, |_, _| Ok(())).unwrap();
                assert_eq!(&alone, r);
            }
            // Ice on +6 %: the driven axle carries at most 0.05 x 0.6 M g, below M g sin.
            PointOutcome::Infeasible { point, .. } => {
                assert_eq!(point.surface, Some(Surface::Ice));
                assert!(realistic::run(&design(), &sc, &vehicle, p, |_, _| Ok(())).is_err());
            }
        }
    }
    assert_eq!(one.infeasible(), 2);
}

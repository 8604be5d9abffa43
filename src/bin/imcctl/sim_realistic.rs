//! `imcctl sim --plant realistic`: the flags that place the run on plant/'s realistic vehicle,
//! and the summary of such a run (the loop is `imcd::offline::realistic`).

use std::path::{Path, PathBuf};

use imcd::imc::simulate::{Sample, Scenario};
use imcd::imc::{Design, DesignSpec};
use imcd::offline::realistic::{self, surface_word, Point, RealisticRun, Vehicle};
use imcd::offline::CsvWriter;
use imcd::plant::tyre::Surface;

use super::args::BadInput;

/// Where the realistic run starts (`imcctl sim --plant realistic` only).
#[derive(clap::Args, Debug)]
pub struct RealisticArgs {
    /// --plant realistic: an imcd-plant scenario file giving the vehicle, its road and its
    /// set-speed presses (see the text below).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// --plant realistic: engaged speed, m/s [default: the scenario's v0_mps, 20].
    #[arg(long = "speed", value_name = "MPS")]
    pub speed_mps: Option<f64>,
    /// --plant realistic: steady road grade, percent, uphill positive [default: 0].
    #[arg(long = "grade", value_name = "PCT", allow_hyphen_values = true)]
    pub grade_pct: Option<f64>,
    /// --plant realistic: mass change from the shaped vehicle, percent [default: 0].
    #[arg(long = "mass", value_name = "PCT", allow_hyphen_values = true)]
    pub mass_pct: Option<f64>,
    /// --plant realistic: the road outside the scenario's patches: dry (dry-asphalt), wet
    /// (wet-asphalt), dry-concrete, snow or ice [default: the vehicle's surface].
    #[arg(long, value_parser = parse_surface)]
    pub surface: Option<Surface>,
}

/// A surface by its scenario word, or dry/wet for the asphalts.
pub fn parse_surface(s: &str) -> Result<Surface, String> {
    Ok(match s {
        "dry" | "dry-asphalt" => Surface::DryAsphalt,
        "wet" | "wet-asphalt" => Surface::WetAsphalt,
        "dry-concrete" => Surface::DryConcrete,
        "snow" => Surface::Snow,
        "ice" => Surface::Ice,
        _ => {
            return Err(format!(
                "unknown surface '{s}' (expected one of: dry wet dry-concrete snow ice)"
            ))
        }
    })
}

impl RealisticArgs {
    /// Refuses the realistic flags on another plant.
    pub fn refuse_without_realistic(&self) -> anyhow::Result<()> {
        let given = [
            ("--scenario", self.scenario.is_some()),
            ("--speed", self.speed_mps.is_some()),
            ("--grade", self.grade_pct.is_some()),
            ("--mass", self.mass_pct.is_some()),
            ("--surface", self.surface.is_some()),
        ];
        match given.iter().find(|g| g.1) {
            Some((flag, _)) => Err(BadInput(format!("{flag} needs --plant realistic")).into()),
            None => Ok(()),
        }
    }

    /// The vehicle: the scenario file's, or the default.
    pub fn vehicle(&self) -> anyhow::Result<Vehicle> {
        let v = match &self.scenario {
            Some(path) => {
                let s =
                    imcd::plant::Scenario::from_file(path).map_err(|e| BadInput(e.to_string()))?;
                Vehicle::from_scenario(&s)
            }
            None => realistic::default_vehicle(),
        };
        v.map_err(|e| BadInput(e.to_string()).into())
    }

    /// The point these flags name on `v`.
    pub fn point(&self, v: &Vehicle) -> anyhow::Result<Point> {
        let mut p = Point::nominal(v);
        if let Some(s) = self.speed_mps {
            if !(s.is_finite() && s > 0.0 && s <= 70.0) {
                return Err(BadInput(format!("--speed must lie in (0, 70] m/s, got {s}")).into());
            }
            p.speed_mps = s;
        }
        if let Some(g) = self.grade_pct {
            if !(g.is_finite() && g.abs() <= 30.0) {
                return Err(BadInput(format!("--grade must lie in -30..30 %, got {g}")).into());
            }
            p.grade_pct = g;
        }
        if let Some(m) = self.mass_pct {
            if !(m.is_finite() && m > -90.0 && m <= 200.0) {
                return Err(BadInput(format!("--mass must lie in (-90, 200] %, got {m}")).into());
            }
            p.mass_pct = m;
        }
        p.surface = self.surface;
        Ok(p)
    }
}

/// Runs the realistic loop and prints its summary; exit 2 when it diverged or hit a limit.
pub fn run(
    spec: &DesignSpec,
    design: &Design,
    sc: &Scenario,
    vehicle: &Vehicle,
    args: &RealisticArgs,
    csv_path: Option<&Path>,
    json: bool,
) -> anyhow::Result<i32> {
    let point = args.point(vehicle)?;
    let mut csv = match csv_path {
        Some(path) => Some(CsvWriter::create(path)?),
        None => None,
    };
    let run = realistic::run(design, sc, vehicle, &point, |s: &Sample, _| {
        if let Some(w) = &mut csv {
            w.push(s.t, s.r, s.y, s.u, s.d)?;
        }
        Ok(())
    })
    .map_err(|e| match e.downcast::<realistic::RealisticError>() {
        Ok(realistic::RealisticError::Plant(p)) => {
            BadInput(format!("{}: {p}", point.name())).into()
        }
        Ok(other) => anyhow::Error::from(other),
        Err(e) => e,
    })?;
    if let Some(w) = csv {
        w.finish()?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&run)?);
    } else {
        print_summary(spec, sc, vehicle, &run, args);
        if let Some(path) = csv_path {
            println!("wrote {}", path.display());
        }
    }
    if run.verdict.is_failure() {
        eprintln!(
            "imcctl: sim: {} at {}: {}",
            run.verdict.word(),
            point.name(),
            detail(&run)
        );
        Ok(2)
    } else {
        Ok(0)
    }
}

fn detail(run: &RealisticRun) -> String {
    match &run.verdict {
        realistic::Verdict::Diverged { at_s } => format!("the loop diverged at t = {at_s:.2} s"),
        realistic::Verdict::Wheelspin { slip, threshold } => format!(
            "driven-wheel slip {slip:.3} above the daemon's traction-control threshold {threshold} (traction control, not modelled here, would cut drive)"
        ),
        realistic::Verdict::Stopped => "the vehicle came to a standstill".into(),
        realistic::Verdict::NotSettled => "not back within 2 % by the end of the run".into(),
        realistic::Verdict::Ok => "ok".into(),
    }
}

fn print_summary(
    spec: &DesignSpec,
    sc: &Scenario,
    vehicle: &Vehicle,
    run: &RealisticRun,
    args: &RealisticArgs,
) {
    let figs = &run.figures;
    let vf = &run.vehicle;
    println!("{}; plant: realistic", spec.one_line());
    let p = &vehicle.params;
    println!(
        "vehicle: {} ({} kg shaped at {} m/s, {:?}-wheel drive, {}); point: {}",
        args.scenario
            .as_ref()
            .map_or("default".to_string(), |f| f.display().to_string()),
        p.mass_kg,
        vehicle.shaped_at_mps,
        p.driven_axle,
        p.burckhardt
            .map_or(surface_word(p.surface), |c| format!("burckhardt {c:?}")),
        run.point.name()
    );
    println!(
        "command clamp: {} .. {} plant units; set point {:+} m/s from t = 0, {} changes from the scenario",
        sc.u_min.map_or("-inf".into(), |v| format!("{v}")),
        sc.u_max.map_or("inf".into(), |v| format!("{v}")),
        sc.setpoint,
        vehicle.setpoint_changes(run.point.speed_mps).len()
    );
    super::sim::print_figures(figs);
    println!(
        "vehicle: driven slip peak {:.4}, lowest wheel slip {:.4}, friction used up to {:.1} %, speed {:.3} m/s lowest, {:.3} m/s at the end; wheel force demand {:.1} N at the end (tyres {:.1} N)",
        vf.slip_peak,
        vf.slip_min,
        vf.friction_use_peak * 100.0,
        vf.speed_min_mps,
        vf.speed_end_mps,
        vf.force_demand_end_n,
        vf.tyre_force_end_n
    );
    println!("verdict: {}", run.verdict.word());
}

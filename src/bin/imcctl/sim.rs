//! `imcctl sim`: the closed loop with the chosen plant in the loop, written as CSV
//! (`t,r,y,u,d`), with IAE, ISE, overshoot, settling and recovery figures on stdout. The run
//! is streamed: samples go to the CSV as they are made and the figures are computed online,
//! so memory does not grow with the run's length.

use std::path::PathBuf;

use imcd::imc::setpoint::{Profile, SetpointConfig};
use imcd::imc::simulate::{
    simulate_each, DisturbanceKind, Sample, Scenario, SimFigures, MAX_SAMPLES,
};
use imcd::imc::Design;
use imcd::offline::CsvWriter;

use super::args::{BadInput, DesignArgs};
use super::sim_realistic::{self, RealisticArgs};

/// Arguments of `imcctl sim`.
#[derive(clap::Args)]
#[command(after_help = SIM_HELP)]
pub struct Args {
    #[command(flatten)]
    design: DesignArgs,
    #[command(flatten)]
    realistic: RealisticArgs,
    /// Length of the run, s [default: 90; with --scenario its duration_s].
    #[arg(long)]
    duration: Option<f64>,
    /// Set-point step at t = 0, m/s [default: 1; with --scenario 0, its set-speed presses
    /// change it].
    #[arg(long, allow_hyphen_values = true)]
    setpoint: Option<f64>,
    /// Disturbance entry: input (load, plant units), output (m/s) or none [default: input;
    /// with --scenario none, its [[disturbance]] items act].
    #[arg(long, value_parser = parse_disturbance)]
    disturbance: Option<DisturbanceKind>,
    /// Disturbance step time, s.
    #[arg(long = "disturbance-time", default_value_t = 45.0)]
    disturbance_time: f64,
    /// Disturbance step size.
    #[arg(
        long = "disturbance-size",
        default_value_t = 1.0,
        allow_hyphen_values = true
    )]
    disturbance_size: f64,
    /// When the disturbance ends, s (a pulse from --disturbance-time); default: it stays.
    #[arg(long = "disturbance-end")]
    disturbance_end: Option<f64>,
    /// Lower clamp on the command, plant units.
    #[arg(long = "u-min", allow_hyphen_values = true)]
    u_min: Option<f64>,
    /// Upper clamp on the command, plant units.
    #[arg(long = "u-max", allow_hyphen_values = true)]
    u_max: Option<f64>,
    /// Transport delay from controller to plant, samples (1 models the daemon's timer mode).
    #[arg(long = "delay-samples", default_value_t = 0)]
    delay_samples: usize,
    /// How the set-point step reaches Q: shaped (acceleration- and jerk-limited, as the daemon
    /// does with its default [setpoint]) or step (the thesis's scenario).
    #[arg(long = "setpoint-profile", default_value = "step", value_parser = parse_profile)]
    setpoint_profile: Profile,
    /// Shaped profile: largest reference acceleration, m/s^2.
    #[arg(long = "accel-max", default_value_t = SetpointConfig::default().accel_max_mps2)]
    accel_max_mps2: f64,
    /// Shaped profile: largest reference deceleration (positive), m/s^2.
    #[arg(long = "decel-max", default_value_t = SetpointConfig::default().decel_max_mps2)]
    decel_max_mps2: f64,
    /// Shaped profile: largest reference jerk, m/s^3.
    #[arg(long = "jerk-max", default_value_t = SetpointConfig::default().jerk_max_mps3)]
    jerk_max_mps3: f64,
    /// Write the trace here as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

/// The run's size limit and the realistic plant, for `--help`.
const SIM_HELP: &str = concat!(
    "A run has duration x rate + 1 samples, at most 100000000 (1e8: 11.6 days at 100 Hz); ",
    "a longer one is refused. The run is streamed (constant memory); a --csv of 1e8 rows is ",
    "about 5 GB.\n\n",
    "--plant realistic: the same loop (controller, structure, anti-windup, set-point profile, ",
    "clamp, delay) with plant/'s nonlinear vehicle in it (drag, rolling resistance, grade, four ",
    "wheels with tyre slip), engaged from t = 0 with u = 0 holding the engaged speed. Default ",
    "scenario (no --scenario): plant/'s default vehicle (1500 kg, front-wheel drive, dry asphalt, ",
    "powertrain shaped so that its small-signal response at 20 m/s is eq 4.9), engaged at ",
    "20 m/s on a flat road, set point +1 m/s at t = 0, unit input load at 45 s, 90 s. ",
    "--scenario FILE (an imcd-plant scenario, see scenarios/README.md) gives the vehicle ",
    "([plant], [plant.realistic], v0_mps, [actuator]), its surface patches, [[disturbance]] ",
    "items and set-speed presses on their own time axis (engage, cancel, brake, faults and ",
    "noise are the emulator's and not used). --speed, --grade, --mass and --surface start ",
    "the run elsewhere than the vehicle was shaped for. The command is clamped to the ",
    "daemon's default envelope (throttle_max_pct 100, brake_max_pct 50) through the ",
    "scenario's [actuator] scale (u in -5..10 by default); --u-min/--u-max replace that. ",
    "The envelope's rate limits and traction control are not modelled: exit 2 with DIVERGED, ",
    "WHEELSPIN (driven slip above the daemon's slip_threshold 0.15) or STOPPED; a point the ",
    "road cannot carry is refused (exit 2)."
);

// The help text states the library's limit: keep them together.
const _: () = assert!(MAX_SAMPLES == 100_000_000);

fn parse_profile(s: &str) -> Result<Profile, String> {
    match s {
        "shaped" => Ok(Profile::Shaped),
        "step" => Ok(Profile::Step),
        _ => Err(format!(
            "unknown set-point profile '{s}' (expected one of: shaped step)"
        )),
    }
}

fn parse_disturbance(s: &str) -> Result<DisturbanceKind, String> {
    match s {
        "input" => Ok(DisturbanceKind::Input),
        "output" => Ok(DisturbanceKind::Output),
        "none" => Ok(DisturbanceKind::None),
        _ => Err(format!(
            "unknown disturbance '{s}' (expected one of: input output none)"
        )),
    }
}

/// The window before the disturbance (or the end) in which the residual is measured, s.
const RESIDUAL_WINDOW_S: f64 = 15.0;

/// What `imcctl sim` adds for set-point shaping: the command's and the reference's peak rates
/// (the envelope limits the command's rate) and the residual error once settled.
struct SetpointFigures {
    /// The previous sample's (u, r).
    prev: Option<(f64, f64)>,
    du_peak: f64,
    dr_peak: f64,
    residual_mps: f64,
    window: (f64, f64),
}

impl SetpointFigures {
    fn new(sc: &Scenario) -> Self {
        let end = if sc.disturbance == DisturbanceKind::None {
            sc.duration_s
        } else {
            sc.disturbance_time_s.min(sc.duration_s)
        };
        // At rest before t = 0: a step's jump at the first sample counts.
        SetpointFigures {
            prev: Some((0.0, 0.0)),
            du_peak: 0.0,
            dr_peak: 0.0,
            residual_mps: 0.0,
            window: (end - RESIDUAL_WINDOW_S, end),
        }
    }

    fn push(&mut self, s: &Sample, ts: f64) {
        if let Some((u, r)) = self.prev {
            self.du_peak = self.du_peak.max(((s.u - u) / ts).abs());
            self.dr_peak = self.dr_peak.max(((s.r - r) / ts).abs());
        }
        self.prev = Some((s.u, s.r));
        if s.t >= self.window.0 && s.t < self.window.1 {
            self.residual_mps = self.residual_mps.max((s.y - s.r).abs());
        }
    }
}

/// Runs `imcctl sim`; exits 2 when the run diverged.
pub fn run(args: Args) -> anyhow::Result<i32> {
    for (flag, v) in [
        ("--accel-max", args.accel_max_mps2),
        ("--decel-max", args.decel_max_mps2),
        ("--jerk-max", args.jerk_max_mps3),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= 1e3) {
            return Err(
                BadInput(format!("{flag} must be above 0 and at most 1000, got {v}")).into(),
            );
        }
    }
    let realistic = args.design.realistic();
    if !realistic {
        args.realistic.refuse_without_realistic()?;
    }
    let vehicle = if realistic {
        Some(args.realistic.vehicle()?)
    } else {
        None
    };
    let from_file = args.realistic.scenario.is_some();
    let spec = args.design.spec_without_realistic()?;
    let design = Design::new(&spec)?;
    let mut sc = Scenario {
        duration_s: args.duration.unwrap_or(match &vehicle {
            Some(v) if from_file => v.scenario.duration_s,
            _ => 90.0,
        }),
        setpoint: args.setpoint.unwrap_or(if from_file { 0.0 } else { 1.0 }),
        disturbance: args.disturbance.unwrap_or(if from_file {
            DisturbanceKind::None
        } else {
            DisturbanceKind::Input
        }),
        disturbance_time_s: args.disturbance_time,
        disturbance_size: args.disturbance_size,
        disturbance_end_s: args.disturbance_end,
        u_min: args.u_min,
        u_max: args.u_max,
        delay_samples: args.delay_samples,
        setpoint_shaping: (args.setpoint_profile == Profile::Shaped).then_some(SetpointConfig {
            profile: Profile::Shaped,
            accel_max_mps2: args.accel_max_mps2,
            decel_max_mps2: args.decel_max_mps2,
            jerk_max_mps3: args.jerk_max_mps3,
        }),
    };
    if let Some(vehicle) = &vehicle {
        if sc.u_min.is_none() && sc.u_max.is_none() {
            let (lo, hi) = vehicle.envelope_limits();
            sc.u_min = Some(lo);
            sc.u_max = Some(hi);
        }
        return sim_realistic::run(
            &spec,
            &design,
            &sc,
            vehicle,
            &args.realistic,
            args.csv.as_deref(),
            args.json,
        );
    }
    let mut csv = match &args.csv {
        Some(path) => Some(CsvWriter::create(path)?),
        None => None,
    };
    let ts = design.period_s();
    let mut extra = SetpointFigures::new(&sc);
    let figs = simulate_each(&design, &sc, |s: &Sample| -> anyhow::Result<()> {
        extra.push(s, ts);
        if let Some(w) = &mut csv {
            w.push(s.t, s.r, s.y, s.u, s.d)?;
        }
        Ok(())
    })?;
    if let Some(w) = csv {
        w.finish()?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&figs)?);
    } else {
        println!(
            "{} {} lambda={} lambda_d={} plant={} model={} rate={} Hz anti-windup={}",
            spec.structure,
            spec.qd_rule,
            spec.lambda,
            spec.lambda_d,
            spec.plant_label(),
            spec.model,
            spec.rate_hz,
            spec.anti_windup
        );
        println!(
            "set point: {} m/s, {} profile",
            sc.setpoint, args.setpoint_profile
        );
        print_figures(&figs);
        println!(
            "command rate: peak |du/dt| {:.3} plant units/s; reference rate: peak |dr/dt| {:.3} m/s^2",
            extra.du_peak, extra.dr_peak
        );
        println!(
            "residual: peak |y - r| {:.5} m/s ({:.3} % of the step) over the {RESIDUAL_WINDOW_S} s before {}",
            extra.residual_mps,
            extra.residual_mps / sc.setpoint.abs().max(1e-12) * 100.0,
            if sc.disturbance == DisturbanceKind::None { "the end" } else { "the disturbance" }
        );
        if let Some(t) = figs.diverged_at_s {
            println!("DIVERGED at t = {t:.2} s: the loop is unstable with this plant");
        }
        if let Some(path) = &args.csv {
            println!("wrote {}", path.display());
        }
    }
    Ok(if figs.diverged_at_s.is_some() { 2 } else { 0 })
}

/// The figures both `sim` and `sim --plant realistic` print: IAE, set-point and disturbance
/// response, peak command.
pub(super) fn print_figures(figs: &SimFigures) {
    let opt = |v: Option<f64>| v.map_or("not within the run".to_string(), |v| format!("{v:.2} s"));
    println!("IAE {:.4} m, ISE {:.4} m^2/s", figs.iae, figs.ise);
    println!(
        "set point: overshoot {:.2} %, settling (2 %) {}",
        figs.overshoot_pct,
        opt(figs.settling_time_s)
    );
    println!(
        "disturbance: peak deviation {:.4} m/s, recovery (2 %) {}, IAE after {:.4} m",
        figs.disturbance_peak_mps,
        opt(figs.recovery_time_s),
        figs.iae_after_disturbance
    );
    println!("command: peak |u| {:.3} plant units", figs.u_peak);
}

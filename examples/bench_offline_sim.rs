//! The closed-loop simulation part of `scripts/bench` (bench/parts/offline.sh): times
//! `simulate_each` (the loop `imcctl sim` runs: the daemon's discrete controller against the
//! plant by zero-order hold) per step, exports the same loop as one discrete state-space model
//! for scipy's `signal.dlsim`, and times the arithmetic floor of that model.
//!
//! Usage: `bench_offline_sim --rate-hz HZ --duration S --runs N --y-out FILE`
//!
//! Prints one JSON object on stdout; writes the simulated speed y (one f64 per step, little
//! endian) to FILE so the caller can check that dlsim computes the same thing.
//!
//! The state-space model is x(k+1) = A x(k) + B [r(k); d(k)], y(k) = C x(k): the matrix of
//! `imc::discrete_loop::DiscreteLoop` (no delay, as `imcctl sim` runs by default) with a second
//! input column for the load d, which enters the plant's input only (the controller's internal
//! model is fed the command without it, as in `simulate_each`).
//!
//! The floor: M multiply-adds a step, M being the non-zero entries of [A B] and C (what a
//! step of that model needs when structural zeros are skipped), timed as a plain loop over M
//! coefficient/value pairs into eight independent sums (so nothing but the multiply-adds
//! bounds it), `black_box`ed so that the compiler cannot fold it away.
//!
//! Times are CPU time of the process (CLOCK_PROCESS_CPUTIME_ID), best of the runs: the bench
//! machines are shared, and time spent preempted is not the loop's.

use std::hint::black_box;
use std::io::Write;

use anyhow::{bail, Context};
use imcd::imc::discrete_loop::DiscreteLoop;
use imcd::imc::simulate::{simulate_each, DisturbanceKind, Sample, Scenario};
use imcd::imc::{Design, DesignError, Preset};
use imcd::lti::{c2d_zoh, Ss};
use nalgebra::DMatrix;
use serde_json::json;

struct Args {
    rate_hz: f64,
    duration_s: f64,
    runs: usize,
    y_out: std::path::PathBuf,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut rate_hz = None;
    let mut duration_s = None;
    let mut runs = 5;
    let mut y_out = None;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut val = || it.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--rate-hz" => rate_hz = Some(val()?.parse().context("--rate-hz")?),
            "--duration" => duration_s = Some(val()?.parse().context("--duration")?),
            "--runs" => runs = val()?.parse().context("--runs")?,
            "--y-out" => y_out = Some(std::path::PathBuf::from(val()?)),
            _ => bail!("unknown argument {a} (expected --rate-hz --duration --runs --y-out)"),
        }
    }
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    Ok(Args {
        rate_hz: rate_hz.context("--rate-hz is required")?,
        duration_s: duration_s.context("--duration is required")?,
        runs,
        y_out: y_out.context("--y-out is required")?,
    })
}

/// CPU time of this (single-threaded) process, s.
fn cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec it is given.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "CLOCK_PROCESS_CPUTIME_ID is available on Linux");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

fn nonzeros(m: &DMatrix<f64>) -> usize {
    m.iter().filter(|v| **v != 0.0).count()
}

/// Best time of `runs` runs of `simulate_each` (nothing kept), s.
fn time_simulation(design: &Design, sc: &Scenario, runs: usize) -> anyhow::Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t = cpu_s();
        let figs = simulate_each(design, sc, |s: &Sample| -> Result<(), DesignError> {
            black_box(s);
            Ok(())
        })?;
        best = best.min(cpu_s() - t);
        if figs.diverged_at_s.is_some() {
            bail!("the simulation diverged: no per-step figure");
        }
        black_box(figs);
    }
    Ok(best)
}

/// Best time of `runs` runs of `steps` steps of `macs` multiply-adds each, s.
fn time_floor(macs: usize, steps: usize, runs: usize) -> f64 {
    let coef: Vec<f64> = (0..macs).map(|i| 1e-3 * (i % 7) as f64).collect();
    let mut vals: Vec<f64> = (0..macs).map(|i| 0.5 + 1e-4 * i as f64).collect();
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t = cpu_s();
        for _ in 0..steps {
            // The values change from step to step in the model (its state); black_box stands
            // in for that, so the sums are recomputed each step.
            let (c, v) = (black_box(&coef[..]), black_box(&mut vals[..]));
            let mut acc = [0.0f64; 8];
            let mut ch_c = c.chunks_exact(8);
            let mut ch_v = v.chunks_exact(8);
            for (cc, vv) in (&mut ch_c).zip(&mut ch_v) {
                for k in 0..8 {
                    acc[k] += cc[k] * vv[k];
                }
            }
            for (k, (cc, vv)) in ch_c.remainder().iter().zip(ch_v.remainder()).enumerate() {
                acc[k] += cc * vv;
            }
            black_box(acc);
        }
        best = best.min(cpu_s() - t);
    }
    best
}

fn main() {
    if let Err(e) = run() {
        eprintln!("bench_offline_sim: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> anyhow::Result<()> {
    let args = parse_args()?;
    let spec = imcd::imc::DesignSpec {
        rate_hz: args.rate_hz,
        ..Preset::Recommended.spec()
    };
    let design = Design::new(&spec)?;
    let sc = Scenario {
        duration_s: args.duration_s,
        ..Scenario::default()
    };
    if sc.disturbance != DisturbanceKind::Input || sc.delay_samples != 0 {
        bail!("the exported model assumes an input load and no delay");
    }
    let ts = design.period_s();

    // The run itself, kept, for the comparison with dlsim.
    let mut y = Vec::new();
    let mut d_from = None;
    let figs = simulate_each(&design, &sc, |s: &Sample| -> Result<(), DesignError> {
        if s.d != 0.0 && d_from.is_none() {
            d_from = Some(y.len());
        }
        y.push(s.y);
        Ok(())
    })?;
    if figs.diverged_at_s.is_some() {
        bail!("the recommended design diverged at {} Hz", args.rate_hz);
    }
    let steps = y.len();
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&args.y_out)
            .with_context(|| format!("cannot create {}", args.y_out.display()))?,
    );
    for v in &y {
        f.write_all(&v.to_le_bytes())?;
    }
    f.flush()?;

    // The same loop as one model: [A | b_r | b_d], C.
    let lp = DiscreteLoop::new(&design, 0)?;
    let n = lp.a.nrows();
    let plant = c2d_zoh(&Ss::from_tf(&design.plant)?, ts)?;
    let np = plant.a.nrows();
    let mut b = DMatrix::<f64>::zeros(n, 2);
    b.set_column(0, &lp.b_r.column(0));
    // The plant's states are the last ones (no delay line): see DiscreteLoop.
    for i in 0..np {
        b[(n - np + i, 1)] = plant.b[(i, 0)];
    }
    let macs = nonzeros(&lp.a) + nonzeros(&b) + nonzeros(&lp.c_y);

    let sim_s = time_simulation(&design, &sc, args.runs)?;
    let floor_s = time_floor(macs, steps, args.runs);
    let out = json!({
        "rate_hz": args.rate_hz,
        "duration_s": args.duration_s,
        "steps": steps,
        "runs": args.runs,
        "setpoint": sc.setpoint,
        "disturbance_size": sc.disturbance_size,
        "disturbance_from_step": d_from,
        "states": n,
        "a": rows(&lp.a),
        "b": rows(&b),
        "c": rows(&lp.c_y),
        "macs_per_step": macs,
        "dense_macs_per_step": n * (n + 2) + n,
        "imcd_best_s": sim_s,
        "imcd_ns_per_step": sim_s * 1e9 / steps as f64,
        "floor_best_s": floor_s,
        "floor_ns_per_step": floor_s * 1e9 / steps as f64,
    });
    println!("{}", serde_json::to_string(&out)?);
    Ok(())
}

//! A PNG of the tuner's trade-off: every feasible point judged (grey), the Pareto front of
//! absolute noise gain against the IAE after the load (blue, joined), and the pick (red).

use std::path::Path;

use plotters::prelude::*;

use super::plot::{range, register_font, PlotError};
use crate::imc::tune::TuneReport;

/// Draws the front of `report` into a PNG at `path`, `size` pixels.
pub fn plot_front(report: &TuneReport, path: &Path, size: (u32, u32)) -> Result<(), PlotError> {
    let err = |what: String| PlotError::new(path, what);
    if report.front.is_empty() {
        return Err(err("the front is empty: nothing to plot".into()));
    }
    register_font();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let c = &report.constraints;
    let title = format!(
        "IMC tuner: noise amplification <= {}{}, PM >= {} deg, GM >= {} dB{}; objective {}",
        c.max_noise_amplification,
        c.max_noise_gain
            .map_or(String::new(), |g| format!(", noise gain <= {g}")),
        c.min_phase_margin_deg,
        c.min_gain_margin_db,
        if c.robust.is_some() { ", robust" } else { "" },
        report.objective
    );
    let root = root
        .titled(&title, ("sans-serif", 20))
        .map_err(|e| err(e.to_string()))?;
    let (x0, x1) = range(report.feasible.iter().map(|p| p.noise_gain_peak));
    let (y0, y1) = range(report.feasible.iter().map(|p| p.iae_after_load));
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("noise gain max|Q Q_D(jw)| (command per m/s of speed noise)")
        .y_desc("IAE after the unit load (m)")
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let grey = RGBColor(170, 170, 170);
    chart
        .draw_series(
            report
                .feasible
                .iter()
                .map(|p| Circle::new((p.noise_gain_peak, p.iae_after_load), 2, grey.filled())),
        )
        .map_err(|e| err(e.to_string()))?
        .label("feasible designs judged")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, grey.filled()));
    let blue = RGBColor(31, 119, 180);
    let front: Vec<(f64, f64)> = report
        .front
        .iter()
        .map(|p| (p.noise_gain_peak, p.iae_after_load))
        .collect();
    chart
        .draw_series(LineSeries::new(front.clone(), blue.stroke_width(2)))
        .map_err(|e| err(e.to_string()))?
        .label("Pareto front")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2)));
    chart
        .draw_series(front.iter().map(|&xy| Circle::new(xy, 4, blue.filled())))
        .map_err(|e| err(e.to_string()))?;
    if let Some(p) = report.pick.map(|i| &report.front[i]) {
        let red = RGBColor(214, 39, 40);
        let xy = (p.noise_gain_peak, p.iae_after_load);
        chart
            .draw_series([Circle::new(xy, 8, red.stroke_width(3))])
            .map_err(|e| err(e.to_string()))?
            .label(format!(
                "pick ({}): lambda {} lambda_d {} Q_D order {} cancel {}",
                report.objective,
                p.lambda_s,
                p.lambda_d_s,
                p.qd_order.map_or("-".into(), |n| n.to_string()),
                p.cancel
            ))
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, red.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

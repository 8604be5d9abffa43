//! PNG plots of closed-loop traces on shared axes: speed and set point over time on top, the
//! controller output below (the layout of the thesis's Fig 4.2, with the command added).

use std::path::Path;

use plotters::prelude::*;

use super::trace::Trace;

/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("plot {path}: {what}")]
pub struct PlotError {
    path: String,
    what: String,
}

impl PlotError {
    /// A plot of `path` that failed for `what`.
    pub fn new(path: &Path, what: String) -> PlotError {
        PlotError {
            path: path.display().to_string(),
            what,
        }
    }
}

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Makes the compiled-in font the plots' sans-serif.
pub(crate) fn register_font() {
    // Registering twice is harmless; the font is compiled in so plots need no system fonts.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// An axis range holding every finite value, padded by 8 % ((0, 1) when none is finite).
pub(crate) fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (lo - pad, hi + pad)
}

/// The most samples of one trace a plot draws: a longer trace is decimated to this many,
/// keeping each bucket's extremes of y and u so that peaks and oscillation stay visible.
pub const MAX_PLOT_POINTS: usize = 20_000;

/// `tr` with at most `max` samples (max >= 8): the first and last samples, and in each of
/// max / 4 - 1 equal buckets the samples of least and greatest y and u, in time order.
pub fn decimate(tr: &Trace, max: usize) -> Trace {
    let n = tr.len();
    if n <= max {
        return tr.clone();
    }
    let buckets = (max / 4).saturating_sub(1).max(1);
    let mut keep: Vec<usize> = vec![0];
    for b in 0..buckets {
        let (lo, hi) = (
            b * n / buckets,
            ((b + 1) * n / buckets).max(b * n / buckets + 1),
        );
        let ext = |v: &[f64], greater: bool| {
            (lo..hi).filter(|&k| v[k].is_finite()).reduce(|a, k| {
                if (v[k] > v[a]) == greater && v[k] != v[a] {
                    k
                } else {
                    a
                }
            })
        };
        let mut idx: Vec<usize> = [
            ext(&tr.y, false),
            ext(&tr.y, true),
            ext(&tr.u, false),
            ext(&tr.u, true),
        ]
        .into_iter()
        .flatten()
        .collect();
        idx.sort_unstable();
        idx.dedup();
        keep.extend(idx);
    }
    keep.push(n - 1);
    keep.dedup();
    let mut out = Trace {
        label: tr.label.clone(),
        ..Trace::default()
    };
    for k in keep {
        out.push(tr.t[k], tr.r[k], tr.y[k], tr.u[k], tr.d[k]);
    }
    out
}

/// Draws `traces` into a PNG at `path`, `width` x `height` pixels, with `title` on top.
/// Each trace is drawn from at most [`MAX_PLOT_POINTS`] samples ([`decimate`]).
pub fn plot_traces(
    traces: &[Trace],
    path: &Path,
    title: &str,
    size: (u32, u32),
) -> Result<(), PlotError> {
    let err = |what: String| PlotError {
        path: path.display().to_string(),
        what,
    };
    if traces.is_empty() || traces.iter().all(|t| t.is_empty()) {
        return Err(err("no samples to plot".into()));
    }
    let decimated: Vec<Trace> = traces
        .iter()
        .map(|t| decimate(t, MAX_PLOT_POINTS))
        .collect();
    let traces = &decimated[..];
    register_font();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(e.to_string()))?;
    let (top, bottom) = root.split_vertically((size.1 as f64 * 0.6) as u32);
    let (t0, t1) = range(traces.iter().flat_map(|t| t.t.iter().copied()));
    let (y0, y1) = range(
        traces
            .iter()
            .flat_map(|t| t.y.iter().chain(t.r.iter()).copied()),
    );
    let (u0, u1) = range(traces.iter().flat_map(|t| t.u.iter().copied()));

    let mut chart = ChartBuilder::on(&top)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("speed y (m/s)")
        .draw()
        .map_err(|e| err(e.to_string()))?;
    if let Some(first) = traces.first() {
        if first.r.iter().any(|v| v.is_finite()) {
            let pts: Vec<(f64, f64)> = first
                .t
                .iter()
                .copied()
                .zip(first.r.iter().copied())
                .filter(|p| p.1.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(pts, BLACK.stroke_width(1)))
                .map_err(|e| err(e.to_string()))?
                .label("set point r")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
    }
    for (k, tr) in traces.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let pts: Vec<(f64, f64)> =
            tr.t.iter()
                .copied()
                .zip(tr.y.iter().copied())
                .filter(|p| p.1.is_finite())
                .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(format!("y: {}", tr.label))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| err(e.to_string()))?;

    let mut chart = ChartBuilder::on(&bottom)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(t0..t1, u0..u1)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("command u (plant units)")
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (k, tr) in traces.iter().enumerate() {
        let c = COLOURS[k % COLOURS.len()];
        let pts: Vec<(f64, f64)> =
            tr.t.iter()
                .copied()
                .zip(tr.u.iter().copied())
                .filter(|p| p.1.is_finite())
                .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(1)))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_is_bounded_and_keeps_the_extremes() {
        let mut a = Trace::default();
        let n = 1_000_003;
        for k in 0..n {
            let t = k as f64 * 0.01;
            // A spike in y and in u at odd places, which a plain stride would skip.
            let y = if k == 123_457 { 9.0 } else { (t * 0.1).sin() };
            let u = if k == 777_771 { -7.0 } else { (t * 0.3).cos() };
            a.push(t, 1.0, y, u, 0.0);
        }
        let d = decimate(&a, MAX_PLOT_POINTS);
        assert!(d.len() <= MAX_PLOT_POINTS, "{}", d.len());
        assert!(d.t.windows(2).all(|w| w[0] < w[1]), "time order");
        assert_eq!((d.t[0], *d.t.last().unwrap()), (a.t[0], a.t[n - 1]));
        assert!(d.y.contains(&9.0) && d.u.contains(&-7.0));
        // Short traces are drawn whole.
        let short = decimate(&d, MAX_PLOT_POINTS);
        assert_eq!(short, d);
    }

    #[test]
    fn writes_a_png() {
        let mut a = Trace {
            label: "a".into(),
            ..Trace::default()
        };
        for k in 0..100 {
            let t = k as f64 * 0.1;
            a.push(t, 1.0, 1.0 - (-t).exp(), (-t).exp(), 0.0);
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.png");
        plot_traces(&[a], &p, "test", (640, 480)).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(plot_traces(&[], &p, "empty", (640, 480)).is_err());
    }
}

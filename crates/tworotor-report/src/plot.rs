//! SVG line plots for the report, with plotters: stacked panels sharing an x axis, legends,
//! axis labels with units, and marked points.

use plotters::prelude::*;
use std::path::Path;

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
}

/// A marked point with a label (e.g. an optimum or the paper's value).
#[derive(Debug, Clone)]
pub struct Mark {
    /// Position.
    pub at: (f64, f64),
    /// Label.
    pub label: String,
}

/// One panel.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Caption of the panel.
    pub title: String,
    /// x axis label with unit.
    pub x_label: String,
    /// y axis label with unit.
    pub y_label: String,
    /// Plot x as log10 (ticks labelled as powers of ten).
    pub log_x: bool,
    /// Lines.
    pub series: Vec<Series>,
    /// Marked points.
    pub marks: Vec<Mark>,
    /// Fixed y range (clips a curve that would flatten the interesting part).
    pub y_range: Option<(f64, f64)>,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn bounds(p: &Panel) -> (f64, f64, f64, f64) {
    let tx = |x: f64| if p.log_x { x.log10() } else { x };
    let pts = p
        .series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .chain(p.marks.iter().map(|m| m.at))
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!p.log_x || *x > 0.0));
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in pts {
        x0 = x0.min(tx(x));
        x1 = x1.max(tx(x));
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.08).max(1e-9);
    (x0, x1, y0 - pad, y1 + pad)
}

/// Draws the panels stacked vertically into an SVG file.
pub fn draw(path: &Path, title: &str, panels: &[Panel]) -> Result<(), String> {
    let h = 60 + 300 * panels.len() as u32;
    let root = SVGBackend::new(path, (900, h)).into_drawing_area();
    let err = |e: &dyn std::fmt::Display| format!("{}: plotting failed: {e}", path.display());
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| err(&e))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, p) in areas.iter().zip(panels) {
        let (x0, x1, mut y0, mut y1) = bounds(p);
        if let Some((a, b)) = p.y_range {
            (y0, y1) = (a, b);
        }
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        let log_x = p.log_x;
        let fmt_x = move |x: &f64| {
            if log_x {
                format!("1e{x:.0}")
            } else {
                format!("{x}")
            }
        };
        chart
            .configure_mesh()
            .x_desc(&p.x_label)
            .y_desc(&p.y_label)
            .x_label_formatter(&fmt_x)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(&e))?;
        for (i, s) in p.series.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_x || *x > 0.0))
                .map(|&(x, y)| (if log_x { x.log10() } else { x }, y))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                .map_err(|e| err(&e))?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
        }
        for (i, m) in p.marks.iter().enumerate() {
            let at = (if log_x { m.at.0.log10() } else { m.at.0 }, m.at.1);
            // Labels are stacked above their points so that two nearby marks stay readable.
            let label_at = (at.0, at.1 + (y1 - y0) * (0.06 + 0.07 * i as f64));
            chart
                .draw_series(std::iter::once(Circle::new(at, 5, BLACK.filled())))
                .map_err(|e| err(&e))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    m.label.clone(),
                    label_at,
                    ("sans-serif", 13).into_font(),
                )))
                .map_err(|e| err(&e))?;
        }
        if !p.series.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.7))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

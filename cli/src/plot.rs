//! PNG figures drawn with plotters (pure Rust; the font is embedded, so no system font is needed).

use std::path::Path;
use std::sync::Once;

use anyhow::anyhow;
use env::{Footprint, Road, Trajectory};
use plotters::prelude::*;

/// Control periods whose vehicle rectangles the paper's Fig. 3 shows.
const FIGURE_STEPS: [usize; 4] = [1, 4, 7, 11];

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Embedded bytes of a valid TTF: registration cannot fail.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Blend `color` towards white: `strength` 0 = white, 1 = `color`.
fn shade(color: RGBColor, strength: f64) -> RGBColor {
    let mix = |c: u8| (255.0 - (255.0 - c as f64) * strength).round() as u8;
    RGBColor(mix(color.0), mix(color.1), mix(color.2))
}

/// The paper's Fig. 3: both trajectories on the road, the vehicles' rectangles at steps 1, 4, 7 and 11
/// shaded light to dark (EV blue, TV red), and the EV's TV predictions as dotted grey lines.
pub fn paper_figure(t: &Trajectory, path: &Path) -> anyhow::Result<()> {
    register_font();
    let road = Road::default();
    let footprint = Footprint::default();
    let xs = t.ev_states.iter().chain(&t.tv_states).map(|s| s.x);
    let (x_lo, x_hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let (x_lo, x_hi) = (x_lo - 6.0, x_hi + 6.0);
    // Equal scales on both axes (a rotated 5 m x 2 m footprint stays a rectangle): size the image so
    // that the plotting area's aspect ratio is the scene's, the area at least 1326 x 150 pixels.
    let plot_pixels = |size: (u32, u32)| -> anyhow::Result<(f64, f64)> {
        let mut buffer = vec![0u8; (size.0 * size.1 * 3) as usize];
        let root = BitMapBackend::with_buffer(&mut buffer, size).into_drawing_area();
        let (w, h) = scene_chart(&root, 0.0..1.0, road.width())?.plotting_area().dim_in_pixel();
        Ok((w as f64, h as f64))
    };
    let probe = (1400u32, 400u32);
    let (probe_w, probe_h) = plot_pixels(probe)?;
    let scene_aspect = (x_hi - x_lo) / road.width();
    let plot_h = (probe_w / scene_aspect).max(150.0);
    let plot_w = plot_h * scene_aspect;
    let size = ((plot_w + probe.0 as f64 - probe_w).round() as u32, (plot_h + probe.1 as f64 - probe_h).round() as u32);
    // Whole pixels: widen the x range to the area's exact aspect ratio.
    let (w, h) = plot_pixels(size)?;
    let x_hi = x_lo + road.width() * w / h;

    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = scene_chart(&root, x_lo..x_hi, road.width())?;
    chart.configure_mesh().disable_mesh().x_desc("x [m]").y_desc("y [m]").draw().map_err(|e| anyhow!("{e}"))?;

    // Lane markings: solid road edges, dashed lane separators.
    for lane in 0..=road.lane_count {
        let y = lane as f64 * road.lane_width;
        let style = BLACK.stroke_width(if lane == 0 || lane == road.lane_count { 2 } else { 1 });
        if lane == 0 || lane == road.lane_count {
            chart.draw_series(LineSeries::new([(x_lo, y), (x_hi, y)], style)).map_err(|e| anyhow!("{e}"))?;
        } else {
            chart
                .draw_series(DashedLineSeries::new([(x_lo, y), (x_hi, y)], 10, 8, style))
                .map_err(|e| anyhow!("{e}"))?;
        }
    }

    let grey = RGBColor(140, 140, 140);
    for prediction in t.tv_predictions.iter().filter(|p| !p.is_empty()) {
        // Constant-velocity predictions can leave the road; draw only the part on the chart.
        let points: Vec<(f64, f64)> = prediction
            .iter()
            .take_while(|p| (0.0..=road.width()).contains(&p[1]) && p[0] <= x_hi)
            .map(|p| (p[0], p[1]))
            .collect();
        chart
            .draw_series(DottedLineSeries::new(points, 0, 5, move |c| Circle::new(c, 1, grey.filled())))
            .map_err(|e| anyhow!("{e}"))?;
    }

    let vehicles = [(&t.ev_states, RGBColor(30, 80, 220), "EV"), (&t.tv_states, RGBColor(220, 40, 40), "TV")];
    for (states, color, label) in vehicles {
        let steps: Vec<usize> = FIGURE_STEPS.iter().copied().filter(|&k| k < states.len()).collect();
        for (i, &k) in steps.iter().enumerate() {
            let strength = 0.25 + 0.75 * (i + 1) as f64 / steps.len() as f64;
            let corners: Vec<(f64, f64)> = footprint.corners(&states[k]).iter().map(|c| (c[0], c[1])).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(corners.clone(), shade(color, strength).filled())))
                .map_err(|e| anyhow!("{e}"))?;
            let mut outline = corners.clone();
            outline.push(corners[0]);
            chart.draw_series(LineSeries::new(outline, color.stroke_width(1))).map_err(|e| anyhow!("{e}"))?;
        }
        chart
            .draw_series(LineSeries::new(states.iter().map(|s| (s.x, s.y)), color.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label(label)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// The scene's axes (`x_range` by `0..y_max`, metres) with the figure's caption and label areas.
fn scene_chart<'a, DB: DrawingBackend + 'a>(
    root: &'a DrawingArea<DB, plotters::coord::Shift>,
    x_range: std::ops::Range<f64>,
    y_max: f64,
) -> anyhow::Result<
    ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>,
> {
    ChartBuilder::on(root)
        .caption(
            "EV (blue) and TV (red); dotted grey = EV's predictions of the TV; equal axis scales",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x_range, 0.0..y_max)
        .map_err(|e| anyhow!("{e}"))
}

/// Training RMSE per iteration (paper Fig. 1), log-scaled.
pub fn training_curve(train_rmse: &[f64], title: &str, path: &Path) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let finite: Vec<f64> = train_rmse.iter().copied().filter(|v| v.is_finite() && *v > 0.0).collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min).max(1e-6);
    let hi = finite.iter().copied().fold(0.0, f64::max).max(lo * 10.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(1usize..train_rmse.len().max(2), (lo * 0.8..hi * 1.2).log_scale())
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc("iteration").y_desc("training RMSE [m]").draw().map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(LineSeries::new(
            train_rmse.iter().enumerate().filter(|(_, v)| v.is_finite() && **v > 0.0).map(|(i, v)| (i + 1, *v)),
            RGBColor(30, 80, 220).stroke_width(2),
        ))
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Histogram of per-sample test RMSE (paper Fig. 2), with the constant-velocity baseline's behind it.
pub fn rmse_histogram(gru: &[f64], cv: &[f64], title: &str, path: &Path) -> anyhow::Result<()> {
    register_font();
    let bins = 40usize;
    let hi = gru.iter().chain(cv).copied().filter(|v| v.is_finite()).fold(0.0, f64::max).max(1e-6);
    let width = hi / bins as f64;
    let count = |values: &[f64]| {
        let mut c = vec![0usize; bins];
        for v in values.iter().filter(|v| v.is_finite()) {
            c[((v / width) as usize).min(bins - 1)] += 1;
        }
        c
    };
    let (gc, cc) = (count(gru), count(cv));
    let top = gc.iter().chain(&cc).copied().max().unwrap_or(1).max(1);
    let root = BitMapBackend::new(path, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..hi, 0usize..top + top / 10 + 1)
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc("per-sample test RMSE [m]").y_desc("samples").draw().map_err(|e| anyhow!("{e}"))?;
    for (counts, color, label) in
        [(&cc, RGBColor(180, 180, 180), "constant velocity"), (&gc, RGBColor(30, 80, 220), "GRU")]
    {
        chart
            .draw_series(counts.iter().enumerate().map(|(i, &n)| {
                Rectangle::new([(i as f64 * width, 0), ((i as f64 + 0.9) * width, n)], color.mix(0.75).filled())
            }))
            .map_err(|e| anyhow!("{e}"))?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Empirical distribution functions of one value per episode, one line per driver.
pub fn empirical_cdf(series: &[(String, Vec<f64>)], x_label: &str, path: &Path) -> anyhow::Result<()> {
    register_font();
    let values = series.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| v.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (0.0, 1.0) };
    let root = BitMapBackend::new(path, (1000, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("Distribution over episodes: {x_label}"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, 0.0..1.0)
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc(x_label).y_desc("fraction of episodes <= x").draw().map_err(|e| anyhow!("{e}"))?;
    let colours = [
        RGBColor(30, 80, 220),
        RGBColor(220, 40, 40),
        RGBColor(40, 160, 60),
        RGBColor(120, 120, 120),
        RGBColor(200, 120, 0),
        RGBColor(140, 60, 180),
    ];
    for (i, (name, v)) in series.iter().enumerate() {
        let mut sorted: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len().max(1) as f64;
        let colour = colours[i % colours.len()];
        chart
            .draw_series(LineSeries::new(
                sorted.iter().enumerate().map(|(k, &x)| (x, (k + 1) as f64 / n)),
                colour.stroke_width(2),
            ))
            .map_err(|e| anyhow!("{e}"))?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

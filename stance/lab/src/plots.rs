//! Every picture stance draws, as SVG (plotters), in one palette: line plots of (x, y)
//! series, linear or log-log, with optional event markers (run reports, analyses, the
//! reproduced figures), and heat maps (torque maps).

use plotters::prelude::*;
use stance_loop::core::Failure;
use std::path::Path;

/// The palette of every picture.
pub const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
];

/// One curve: label and points.
pub type Series = (String, Vec<(f64, f64)>);

/// The largest magnitude drawn: nothing stance measures comes near it, and beyond it an axis
/// range (and plotters' tick computation) would overflow. Points beyond it, NaN and infinite
/// ones are left out of every picture (a run's files keep them).
pub const PLOTTABLE: f64 = 1e100;

fn plottable(v: f64, log: bool) -> bool {
    v.is_finite() && v.abs() <= PLOTTABLE && (!log || v > 0.0)
}

fn bounds(series: &[Series], pick: impl Fn(&(f64, f64)) -> f64, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, s) in series {
        for v in s.iter().map(&pick) {
            if plottable(v, log) {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() {
        return if log { (1e-6, 1.0) } else { (-1.0, 1.0) };
    }
    if log {
        (lo / 1.2, hi * 1.2)
    } else {
        let pad = 0.05 * (hi - lo).max(1e-12 + lo.abs() * 1e-3);
        (lo - pad, hi + pad)
    }
}

/// A time series sampled at `t` as a [`Series`].
pub fn over(t: &[f64], name: impl Into<String>, v: &[f64]) -> Series {
    (
        name.into(),
        t.iter().copied().zip(v.iter().copied()).collect(),
    )
}

/// Draws `series` into `path` (SVG, 900 × 420). `log`: both axes logarithmic (points ≤ 0
/// are left out).
pub fn xy(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log: bool,
) -> Result<(), Failure> {
    xy_with_markers(path, title, x_label, y_label, series, &[], log)
}

/// As [`xy`], with `markers` drawn as dots (events, such as deadline misses), after the
/// lines and in the palette's next colours.
pub fn xy_with_markers(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    markers: &[Series],
    log: bool,
) -> Result<(), Failure> {
    let err = |e: String| Failure::runtime(format!("{}: {title}: {e}", path.display()));
    let all: Vec<Series> = series.iter().chain(markers).cloned().collect();
    let (x0, x1) = bounds(&all, |p| p.0, log);
    let (y0, y1) = bounds(&all, |p| p.1, log);
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(format!("{e:?}")))?;
    let mut b = ChartBuilder::on(&root);
    b.caption(title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(76);
    macro_rules! draw {
        ($chart:expr) => {{
            let mut chart = $chart.map_err(|e| err(format!("{e:?}")))?;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(y_label)
                .draw()
                .map_err(|e| err(format!("{e:?}")))?;
            for (i, (name, s)) in series.iter().enumerate() {
                let c = COLORS[i % COLORS.len()];
                let pts = s
                    .iter()
                    .copied()
                    .filter(|(a, v)| plottable(*a, log) && plottable(*v, log));
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(1)))
                    .map_err(|e| err(format!("{e:?}")))?
                    .label(name.clone())
                    .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 18, py)], c));
            }
            for (i, (name, s)) in markers.iter().enumerate() {
                let c = COLORS[(series.len() + i) % COLORS.len()];
                let pts = s
                    .iter()
                    .copied()
                    .filter(|(a, v)| plottable(*a, log) && plottable(*v, log));
                chart
                    .draw_series(pts.map(|p| Circle::new(p, 3, c.filled())))
                    .map_err(|e| err(format!("{e:?}")))?
                    .label(name.clone())
                    .legend(move |(px, py)| Circle::new((px + 9, py), 3, c.filled()));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(format!("{e:?}")))?;
        }};
    }
    if log {
        draw!(b.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale()));
    } else {
        draw!(b.build_cartesian_2d(x0..x1, y0..y1));
    }
    root.present().map_err(|e| err(format!("{e:?}")))?;
    Ok(())
}

/// A heat map of `z(x_i, y_j)` (row-major over `y`, then `x`) with a colour bar range
/// `[lo, hi]` printed in the title.
pub fn heatmap(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    xs: &[f64],
    ys: &[f64],
    z: &[f64],
) -> Result<(), Failure> {
    let err = |e: String| Failure::runtime(format!("{}: {title}: {e}", path.display()));
    // At most ~61 cells per axis are drawn (the full 201 × 601 grid would be a 10 MB SVG).
    let (sx, sy) = (xs.len().div_ceil(61).max(1), ys.len().div_ceil(61).max(1));
    let xi: Vec<usize> = (0..xs.len()).step_by(sx).collect();
    let yi: Vec<usize> = (0..ys.len()).step_by(sy).collect();
    let z: Vec<f64> = yi
        .iter()
        .flat_map(|j| xi.iter().map(move |i| z[j * xs.len() + i]))
        .collect();
    let xs: &[f64] = &xi.iter().map(|i| xs[*i]).collect::<Vec<_>>();
    let ys: &[f64] = &yi.iter().map(|j| ys[*j]).collect::<Vec<_>>();
    let z: &[f64] = &z;
    let (lo, hi) = z
        .iter()
        .filter(|v| plottable(**v, false))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let m = lo.abs().max(hi.abs()).max(1e-300);
    let root = SVGBackend::new(path, (720, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(format!("{e:?}")))?;
    let caption = format!("{title} (blue {:.3} … red {:.3})", -m, m);
    let (dx, dy) = (
        (xs[xs.len() - 1] - xs[0]) / (xs.len().max(2) - 1) as f64,
        (ys[ys.len() - 1] - ys[0]) / (ys.len().max(2) - 1) as f64,
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (xs[0] - dx / 2.0)..(xs[xs.len() - 1] + dx / 2.0),
            (ys[0] - dy / 2.0)..(ys[ys.len() - 1] + dy / 2.0),
        )
        .map_err(|e| err(format!("{e:?}")))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .disable_mesh()
        .draw()
        .map_err(|e| err(format!("{e:?}")))?;
    let color = |v: f64| {
        let t = (v / m).clamp(-1.0, 1.0);
        if t >= 0.0 {
            RGBColor(255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8)
        } else {
            RGBColor((255.0 * (1.0 + t)) as u8, (255.0 * (1.0 + t)) as u8, 255)
        }
    };
    chart
        .draw_series(ys.iter().enumerate().flat_map(|(j, y)| {
            xs.iter().enumerate().map(move |(i, x)| {
                let v = z[j * xs.len() + i];
                Rectangle::new(
                    [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
                    color(v).filled(),
                )
            })
        }))
        .map_err(|e| err(format!("{e:?}")))?;
    root.present().map_err(|e| err(format!("{e:?}")))?;
    Ok(())
}

/// Grouped bars: for each category, one bar per group (`groups[g].1[c]` is group g's value
/// in category c), in the palette's colours, with a legend of the groups.
pub fn grouped_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    categories: &[&str],
    groups: &[(String, Vec<f64>)],
) -> Result<(), Failure> {
    let err = |e: String| Failure::runtime(format!("{}: {title}: {e}", path.display()));
    let top = groups
        .iter()
        .flat_map(|g| g.1.iter().copied())
        .filter(|v| plottable(*v, false))
        .fold(0.0f64, f64::max)
        .max(1.0)
        * 1.1;
    let n = categories.len();
    let root = SVGBackend::new(path, (900, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(format!("{e:?}")))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n as f64, 0.0..top)
        .map_err(|e| err(format!("{e:?}")))?;
    let names: Vec<String> = categories.iter().map(|c| c.to_string()).collect();
    chart
        .configure_mesh()
        .y_desc(y_label)
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let c = x.floor() as usize;
            if (x - c as f64 - 0.5).abs() < 1e-6 && c < names.len() {
                names[c].clone()
            } else {
                String::new()
            }
        })
        .disable_x_mesh()
        .draw()
        .map_err(|e| err(format!("{e:?}")))?;
    let w = 0.8 / groups.len().max(1) as f64;
    for (g, (name, vals)) in groups.iter().enumerate() {
        let c = COLORS[g % COLORS.len()];
        chart
            .draw_series(
                vals.iter()
                    .enumerate()
                    .filter(|(_, v)| plottable(**v, false))
                    .map(|(i, v)| {
                        let x0 = i as f64 + 0.1 + g as f64 * w;
                        Rectangle::new([(x0, 0.0), (x0 + w, *v)], c.filled())
                    }),
            )
            .map_err(|e| err(format!("{e:?}")))?
            .label(name.as_str())
            .legend(move |(px, py)| Rectangle::new([(px, py - 5), (px + 12, py + 5)], c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(format!("{e:?}")))?;
    root.present().map_err(|e| err(format!("{e:?}")))?;
    Ok(())
}

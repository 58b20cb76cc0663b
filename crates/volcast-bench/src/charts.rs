//! PNG charts of the benchmark reports, drawn with `plotters` into a bitmap and encoded
//! with `png`. Text needs a TrueType font: the first of a few usual system fonts (or the
//! file named by `VOLCAST_CHART_FONT`) is used; without one, charts are skipped and the
//! reports say so.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

const FONT_CANDIDATES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Registers a font for chart text once; the error says why charts cannot be drawn.
pub fn ensure_font() -> Result<()> {
    static FONT: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let mut paths: Vec<String> = vec![];
        if let Ok(p) = std::env::var("VOLCAST_CHART_FONT") {
            paths.push(p);
        }
        paths.extend(FONT_CANDIDATES.iter().map(|s| s.to_string()));
        for p in &paths {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(format!(
            "no TrueType font found for chart text (tried {}; set VOLCAST_CHART_FONT)",
            paths.join(", ")
        ))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}

/// One named series of values, one per group (`None` = not measured).
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub values: Vec<Option<f64>>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

const SIZE: (u32, u32) = (960, 520);

fn save_rgb(path: &Path, buf: &[u8], (w, h): (u32, u32)) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc
        .write_header()
        .with_context(|| format!("cannot write {}", path.display()))?;
    writer
        .write_image_data(buf)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn draw_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("chart drawing failed: {e:?}")
}

/// Nice label for a log10 axis value.
fn pow10_label(v: f64) -> String {
    let x = 10f64.powf(v);
    if x >= 100.0 {
        format!("{x:.0}")
    } else if x >= 1.0 {
        format!("{x:.3}")
            .trim_end_matches('0')
            .trim_end_matches('.')
            .to_string()
    } else {
        format!("{x:.2e}")
    }
}

/// A grouped bar chart: one cluster per group, one bar per series. With `log_y`, bar
/// heights are drawn on a logarithmic axis.
pub fn grouped_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[Series],
    log_y: bool,
) -> Result<()> {
    ensure_font()?;
    let mut buf = vec![255u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        draw_bars(&root, title, y_label, groups, series, log_y)?;
        root.present().map_err(draw_err)?;
    }
    save_rgb(path, &buf, SIZE)
}

fn draw_bars(
    root: &DrawingArea<BitMapBackend, Shift>,
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[Series],
    log_y: bool,
) -> Result<()> {
    let tf = |v: f64| if log_y { v.max(1e-9).log10() } else { v };
    let vals: Vec<f64> = series
        .iter()
        .flat_map(|s| s.values.iter().flatten().copied())
        .filter(|v| v.is_finite() && (!log_y || *v > 0.0))
        .collect();
    let (ymin, ymax) = if log_y {
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() {
            (tf(lo).floor(), tf(hi).ceil().max(tf(lo).floor() + 1.0))
        } else {
            (0.0, 1.0)
        }
    } else {
        let hi = vals.iter().copied().fold(0.0, f64::max);
        (0.0, if hi > 0.0 { hi * 1.15 } else { 1.0 })
    };
    let n = groups.len().max(1) as f64;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..n, ymin..ymax)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_labels(if log_y {
            (ymax - ymin) as usize + 1
        } else {
            10
        })
        .y_desc(y_label)
        .y_label_formatter(&|v| {
            if log_y {
                pow10_label(*v)
            } else {
                format!("{v:.0}")
            }
        })
        .draw()
        .map_err(draw_err)?;
    let k = series.len().max(1) as f64;
    let width = 0.8 / k;
    for (si, s) in series.iter().enumerate() {
        let c = colour(si);
        let bars = s.values.iter().enumerate().filter_map(|(gi, v)| {
            let v = (*v)?;
            if !v.is_finite() || (log_y && v <= 0.0) {
                return None;
            }
            let x0 = gi as f64 + 0.1 + si as f64 * width;
            Some(Rectangle::new(
                [(x0, ymin), (x0 + width * 0.92, tf(v))],
                c.filled(),
            ))
        });
        chart
            .draw_series(bars)
            .map_err(draw_err)?
            .label(s.name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 12, y + 6)], c.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(draw_err)?;
    let style =
        TextStyle::from(("sans-serif", 16).into_font()).pos(Pos::new(HPos::Center, VPos::Top));
    for (gi, g) in groups.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(gi as f64 + 0.5, ymin));
        root.draw(&Text::new(g.clone(), (px, py + 8), style.clone()))
            .map_err(draw_err)?;
    }
    Ok(())
}

/// One named line of (x, y) points.
#[derive(Debug, Clone)]
pub struct Line {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// A line chart with points; axes optionally logarithmic.
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Line],
    log_x: bool,
    log_y: bool,
) -> Result<()> {
    ensure_font()?;
    let fx = |v: f64| if log_x { v.max(1e-12).log10() } else { v };
    let fy = |v: f64| if log_y { v.max(1e-12).log10() } else { v };
    let pts: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (fx(x), fy(y)))
        .collect();
    let range = |vals: Vec<f64>, log: bool| -> (f64, f64) {
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        if log {
            (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
        } else {
            let pad = ((hi - lo) * 0.08).max(1e-9);
            ((lo - pad).min(0.0_f64.max(lo - pad)), hi + pad)
        }
    };
    let (x0, x1) = range(pts.iter().map(|p| p.0).collect(), log_x);
    let (y0, y1) = range(pts.iter().map(|p| p.1).collect(), log_y);
    let mut buf = vec![255u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(draw_err)?;
        let lx = |v: &f64| {
            if log_x {
                pow10_label(*v)
            } else {
                format!("{v:.0}")
            }
        };
        let ly = |v: &f64| {
            if log_y {
                pow10_label(*v)
            } else {
                format!("{v:.0}")
            }
        };
        chart
            .configure_mesh()
            .x_labels(if log_x { (x1 - x0) as usize + 1 } else { 10 })
            .y_labels(if log_y { (y1 - y0) as usize + 1 } else { 10 })
            .x_desc(x_label)
            .y_desc(y_label)
            .x_label_formatter(&lx)
            .y_label_formatter(&ly)
            .draw()
            .map_err(draw_err)?;
        for (si, s) in series.iter().enumerate() {
            let c = colour(si);
            let p: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|&(x, y)| (fx(x), fy(y)))
                .collect();
            chart
                .draw_series(LineSeries::new(p.clone(), c.stroke_width(2)))
                .map_err(draw_err)?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            chart
                .draw_series(p.into_iter().map(|q| Circle::new(q, 4, c.filled())))
                .map_err(draw_err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(draw_err)?;
        root.present().map_err(draw_err)?;
    }
    save_rgb(path, &buf, SIZE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_bar_and_line_charts_when_a_font_exists() {
        if let Err(e) = ensure_font() {
            eprintln!("skipping: {e}");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let bars = dir.path().join("bars.png");
        grouped_bars(
            &bars,
            "t",
            "ms",
            &["a".into(), "b".into()],
            &[
                Series {
                    name: "x".into(),
                    values: vec![Some(1.0), None],
                },
                Series {
                    name: "y".into(),
                    values: vec![Some(10.0), Some(100.0)],
                },
            ],
            true,
        )
        .unwrap();
        let line = dir.path().join("line.png");
        lines(
            &line,
            "t",
            "x",
            "y",
            &[Line {
                name: "l".into(),
                points: vec![(1.0, 2.0), (4.0, 8.0)],
            }],
            true,
            false,
        )
        .unwrap();
        for p in [bars, line] {
            let dec = png::Decoder::new(std::fs::File::open(&p).unwrap());
            let mut reader = dec.read_info().unwrap();
            let mut px = vec![0; reader.output_buffer_size()];
            let info = reader.next_frame(&mut px).unwrap();
            assert_eq!((info.width, info.height), SIZE);
            // Not blank: some pixels are not white.
            assert!(px.chunks(4).any(|c| c[0] < 200));
        }
    }
}

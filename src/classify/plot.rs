//! `xtiond eval --plot DIR`: the confusion matrix and the risk–coverage curve as PNGs
//! (plotters, bitmap backend). Text is drawn with a TrueType font found on the system
//! (DejaVu Sans or Liberation Sans, as Debian's `fonts-dejavu-core` / `fonts-liberation` put
//! them; `XTIOND_FONT` names another file).

use super::metrics::{Metrics, UNCLASSIFIED};
use super::Prediction;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Plotting failures.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("no TrueType font for the plot text: set XTIOND_FONT to a .ttf file or install fonts-dejavu-core (looked in {0})")]
    NoFont(String),
    #[error("cannot create plot folder {path}: {source}")]
    Dir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot draw {path}: {msg}")]
    Draw { path: PathBuf, msg: String },
}

const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

static FONT: OnceLock<Result<(), String>> = OnceLock::new();

/// Registers the system font as plotters' "sans-serif" (once per process).
fn font() -> Result<(), PlotError> {
    FONT.get_or_init(|| {
        let mut candidates: Vec<PathBuf> = Vec::new();
        if let Some(p) = std::env::var_os("XTIOND_FONT") {
            candidates.push(p.into());
        }
        candidates.extend(FONT_PATHS.iter().map(PathBuf::from));
        for p in &candidates {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(());
                }
            }
        }
        Err(candidates
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "))
    })
    .clone()
    .map_err(PlotError::NoFont)
}

/// The files written by [`write_plots`].
#[derive(Debug, Clone)]
pub struct PlotFiles {
    pub confusion: PathBuf,
    pub risk_coverage: PathBuf,
    pub per_class: PathBuf,
}

/// A class's name and, per threshold, the fraction of its clouds decided right and wrong.
pub type ClassCurve = (String, Vec<(f32, f64, f64)>);

/// Per class (in `classes` order): at each threshold 0.50, 0.51, ..., 0.99, the fraction of
/// its clouds decided right and decided as another class (`decide_open`: the unknown-object
/// hypothesis counts as it does in the daemon). Where a class's coverage falls off is where
/// the threshold, not the classifier, makes it unclassified.
pub fn per_class_coverage(classes: &[String], results: &[(usize, Prediction)]) -> Vec<ClassCurve> {
    classes
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let mine: Vec<&Prediction> = results
                .iter()
                .filter(|(y, _)| *y == c)
                .map(|(_, p)| p)
                .collect();
            let n = mine.len().max(1) as f64;
            let curve = (50..=99)
                .map(|k| {
                    let t = k as f32 / 100.0;
                    let (mut ok, mut bad) = (0usize, 0usize);
                    for p in &mine {
                        match super::decide_open(p, t) {
                            super::Decision::Class(d) if d == c => ok += 1,
                            super::Decision::Class(_) => bad += 1,
                            _ => {}
                        }
                    }
                    (t, ok as f64 / n, bad as f64 / n)
                })
                .collect();
            (name.clone(), curve)
        })
        .collect()
}

/// TPR, FPR and unclassified at each threshold 0.00, 0.01, ..., 1.00.
pub fn risk_coverage(results: &[(usize, Prediction)]) -> Vec<(f32, f64, f64, f64)> {
    (0..=100)
        .map(|k| {
            let t = k as f32 / 100.0;
            let (mut ok, mut bad) = (0usize, 0usize);
            for (y, p) in results {
                if p.confidence() >= t && !p.probabilities.is_empty() {
                    if p.best == *y {
                        ok += 1;
                    } else {
                        bad += 1;
                    }
                }
            }
            let n = results.len().max(1) as f64;
            let (tpr, fpr) = (ok as f64 / n, bad as f64 / n);
            (t, tpr, fpr, 1.0 - tpr - fpr)
        })
        .collect()
}

/// Writes `DIR/confusion.png` (rows true class, columns decided class and "unclassified", at
/// `metrics.threshold`) and `DIR/risk_coverage.png` (TPR, FPR and unclassified against the
/// threshold, with the threshold used and the 1 % FPR line). `title` heads both.
pub fn write_plots(
    dir: &Path,
    classes: &[String],
    results: &[(usize, Prediction)],
    metrics: &Metrics,
    title: &str,
) -> Result<PlotFiles, PlotError> {
    font()?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    let files = PlotFiles {
        confusion: dir.join("confusion.png"),
        risk_coverage: dir.join("risk_coverage.png"),
        per_class: dir.join("risk_coverage_per_class.png"),
    };
    let err = |p: &Path| {
        let p = p.to_path_buf();
        move |e: Box<dyn std::error::Error>| PlotError::Draw {
            path: p.clone(),
            msg: e.to_string(),
        }
    };
    confusion(&files.confusion, classes, metrics, title).map_err(err(&files.confusion))?;
    curve(&files.risk_coverage, results, metrics.threshold, title)
        .map_err(err(&files.risk_coverage))?;
    per_class(&files.per_class, classes, results, metrics.threshold, title)
        .map_err(err(&files.per_class))?;
    Ok(files)
}

/// Each class's coverage (decided right) against the threshold, one line per class, with the
/// threshold used; a class's wrong decisions, where it has any, dashed in its colour.
fn per_class(
    path: &Path,
    classes: &[String],
    results: &[(usize, Prediction)],
    threshold: f32,
    title: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let curves = per_class_coverage(classes, results);
    let root = BitMapBackend::new(path, PER_CLASS.size).into_drawing_area();
    let mut chart = panel(&root, &PER_CLASS, title, 0.5f32..1f32)?;
    for (i, (name, c)) in curves.iter().enumerate() {
        // The classes' colours of the annotated images, darkened to read on white.
        let [r, g, b] = crate::draw::palette(i as u32).map(|v| (v as f32 * 0.7) as u8);
        let colour = RGBColor(r, g, b);
        let pts: Vec<(f32, f64)> = c.iter().map(|v| (v.0, v.1)).collect();
        trace(&mut chart, Stroke::Solid, pts, colour, name.as_str())?;
        if c.iter().any(|v| v.2 > 0.0) {
            let bad: Vec<(f32, f64)> = c.iter().map(|v| (v.0, v.2)).collect();
            chart.draw_series(DashedLineSeries::new(bad, 4, 4, colour.stroke_width(1)))?;
        }
    }
    let grey = RGBColor(40, 40, 40);
    let used = format!("threshold used ({threshold:.2})");
    let ends = vec![(threshold, 0.0), (threshold, 1.0)];
    trace(&mut chart, Stroke::Dashed(2), ends, grey, used)?;
    legend(&mut chart, SeriesLabelPosition::LowerLeft)?;
    root.present()?;
    Ok(())
}

fn confusion(
    path: &Path,
    classes: &[String],
    m: &Metrics,
    title: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let n = classes.len();
    let cols: Vec<String> = classes
        .iter()
        .cloned()
        .chain(std::iter::once(UNCLASSIFIED.to_string()))
        .collect();
    let cell = 44i32;
    let left = 210i32;
    let top = 70i32;
    let bottom = 190i32;
    let w = left + cell * cols.len() as i32 + 20;
    let h = top + cell * n as i32 + bottom;
    let root = BitMapBackend::new(path, (w as u32, h as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let font = ("sans-serif", 15).into_font();
    root.draw(&Text::new(
        format!(
            "{title}: confusion at threshold {:.2} (TPR {:.3}, FPR {:.3}, unclassified {:.3}, n = {})",
            m.threshold, m.tpr, m.fpr, m.unclassified, m.n
        ),
        (10, 15),
        ("sans-serif", 17).into_font(),
    ))?;
    root.draw(&Text::new(
        "rows: true class; columns: decided class",
        (10, 40),
        font.clone(),
    ))?;
    for (i, name) in classes.iter().enumerate() {
        let row = m.confusion.get(name);
        let total: usize = row.map_or(0, |r| r.values().sum());
        let y = top + i as i32 * cell;
        root.draw(&Text::new(
            name.clone(),
            (10, y + cell / 2 - 8),
            font.clone(),
        ))?;
        for (j, col) in cols.iter().enumerate() {
            let v = row.and_then(|r| r.get(col)).copied().unwrap_or(0);
            let x = left + j as i32 * cell;
            let frac = if total > 0 {
                v as f64 / total as f64
            } else {
                0.0
            };
            let shade = (255.0 * (1.0 - 0.85 * frac)) as u8;
            let colour = if j == i {
                RGBColor(shade, 255, shade)
            } else if j == n {
                RGBColor(255, 255, shade)
            } else {
                RGBColor(255, shade, shade)
            };
            root.draw(&Rectangle::new(
                [(x, y), (x + cell - 1, y + cell - 1)],
                colour.filled(),
            ))?;
            root.draw(&Rectangle::new(
                [(x, y), (x + cell - 1, y + cell - 1)],
                RGBColor(200, 200, 200),
            ))?;
            if v > 0 {
                root.draw(&Text::new(
                    v.to_string(),
                    (x + cell / 2 - 8, y + cell / 2 - 8),
                    font.clone(),
                ))?;
            }
        }
    }
    // Column names, vertical, below the grid.
    let vfont = ("sans-serif", 14)
        .into_font()
        .transform(FontTransform::Rotate90);
    for (j, col) in cols.iter().enumerate() {
        let x = left + j as i32 * cell + cell / 2 + 7;
        root.draw(&Text::new(
            col.clone(),
            (x, top + n as i32 * cell + 6),
            vfont.clone(),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn curve(
    path: &Path,
    results: &[(usize, Prediction)],
    threshold: f32,
    title: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let rc = risk_coverage(results);
    let root = BitMapBackend::new(path, RISK_COVERAGE.size).into_drawing_area();
    let mut chart = panel(&root, &RISK_COVERAGE, title, 0f32..1f32)?;
    let series: [(&str, RGBColor, usize); 3] = [
        ("TPR (correct and decided)", RGBColor(0, 140, 0), 1),
        ("FPR (wrong and decided)", RGBColor(210, 0, 0), 2),
        ("unclassified", RGBColor(90, 90, 200), 3),
    ];
    for (name, colour, k) in series {
        let pts: Vec<(f32, f64)> = rc
            .iter()
            .map(|r| {
                (
                    r.0,
                    match k {
                        1 => r.1,
                        2 => r.2,
                        _ => r.3,
                    },
                )
            })
            .collect();
        trace(&mut chart, Stroke::Solid, pts, colour, name)?;
    }
    let grey = RGBColor(40, 40, 40);
    let used = format!("threshold used ({threshold:.2})");
    let ends = vec![(threshold, 0.0), (threshold, 1.0)];
    trace(&mut chart, Stroke::Dashed(2), ends, grey, used)?;
    let pink = RGBColor(230, 90, 90);
    let ends = vec![(0.0, 0.01), (1.0, 0.01)];
    trace(&mut chart, Stroke::Dashed(2), ends, pink, "FPR 0.01")?;
    legend(&mut chart, SeriesLabelPosition::MiddleLeft)?;
    root.present()?;
    Ok(())
}

/// What tells the line plots apart: their size in pixels, what the caption says after the
/// title, and the descriptions of the axes.
struct Panel {
    size: (u32, u32),
    caption: &'static str,
    x_desc: &'static str,
    y_desc: &'static str,
}

const RISK_COVERAGE: Panel = Panel {
    size: (900, 600),
    caption: "risk and coverage against the threshold",
    x_desc: "threshold on the top class probability",
    y_desc: "fraction of clusters",
};

const PER_CLASS: Panel = Panel {
    size: (900, 650),
    caption: "each class's coverage against the threshold (dashed: decided wrong)",
    x_desc: "decision threshold",
    y_desc: "fraction of the class's clusters decided right",
};

const RELIABILITY: Panel = Panel {
    size: (800, 700),
    caption: "reliability of the fused probability",
    x_desc: "published probability of the top hypothesis (bin mean)",
    y_desc: "fraction of tracks right",
};

/// The chart both line plots share: white, titled, `x` across and a fraction 0..1 up, with
/// the mesh and the axis descriptions drawn.
fn panel<'a, X>(
    root: &DrawingArea<BitMapBackend<'a>, Shift>,
    panel: &Panel,
    title: &str,
    x: X,
) -> Result<Chart<'a, X::CoordDescType>, Box<dyn std::error::Error>>
where
    X: AsRangedCoord,
    X::CoordDescType: ValueFormatter<X::Value>,
{
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{title}: {}", panel.caption), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(x, 0f64..1f64)?;
    chart
        .configure_mesh()
        .x_desc(panel.x_desc)
        .y_desc(panel.y_desc)
        .light_line_style(RGBColor(242, 242, 242))
        .label_style(("sans-serif", 14))
        .draw()?;
    Ok(chart)
}

/// A chart of [`panel`]: `X` across, a fraction up.
type Chart<'a, X> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, RangedCoordf64>>;

/// The short line that stands for a series in the legend.
fn swatch(colour: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour)
}

/// How a [`trace`] is stroked.
#[derive(Clone, Copy)]
enum Stroke {
    /// Solid, two pixels wide (the data).
    Solid,
    /// Dashes of 8 pixels, 5 apart, this many pixels wide (the references).
    Dashed(u32),
}

/// A line through `pts`, named in the legend by a swatch of its colour.
fn trace<X>(
    chart: &mut Chart<'_, X>,
    stroke: Stroke,
    pts: Vec<(X::ValueType, f64)>,
    colour: RGBColor,
    name: impl Into<String>,
) -> Result<(), Box<dyn std::error::Error>>
where
    X: Ranged,
    X::ValueType: Clone + 'static,
{
    let anno = match stroke {
        Stroke::Solid => chart.draw_series(LineSeries::new(pts, colour.stroke_width(2)))?,
        Stroke::Dashed(width) => {
            chart.draw_series(DashedLineSeries::new(pts, 8, 5, colour.stroke_width(width)))?
        }
    };
    anno.label(name).legend(swatch(colour));
    Ok(())
}

/// The legend box, at `position`.
fn legend<X: Ranged>(
    chart: &mut Chart<'_, X>,
    position: SeriesLabelPosition,
) -> Result<(), Box<dyn std::error::Error>> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    Ok(())
}

/// One line of a reliability diagram: its name and its bins (mean probability, fraction right,
/// count).
pub type ReliabilitySeries = (String, Vec<(f64, f64, usize)>);

/// Writes a reliability diagram: for each series (a name and equal-width bins of the top
/// probability as (mean probability, fraction right, count)), the fraction right against the
/// mean probability, with the diagonal of perfect calibration.
pub fn write_reliability(
    path: &Path,
    series: &[ReliabilitySeries],
    title: &str,
) -> Result<(), PlotError> {
    font()?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| PlotError::Dir {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    reliability(path, series, title).map_err(|e| PlotError::Draw {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}

fn reliability(
    path: &Path,
    series: &[ReliabilitySeries],
    title: &str,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, RELIABILITY.size).into_drawing_area();
    let mut chart = panel(&root, &RELIABILITY, title, 0f64..1f64)?;
    let grey = RGBColor(120, 120, 120);
    let diagonal = vec![(0.0, 0.0), (1.0, 1.0)];
    trace(
        &mut chart,
        Stroke::Dashed(1),
        diagonal,
        grey,
        "perfectly calibrated",
    )?;
    let colours = [
        RGBColor(0, 110, 200),
        RGBColor(210, 90, 0),
        RGBColor(0, 150, 60),
        RGBColor(150, 0, 150),
        RGBColor(90, 90, 90),
    ];
    for (k, (name, bins)) in series.iter().enumerate() {
        let colour = colours[k % colours.len()];
        let pts: Vec<(f64, f64)> = bins
            .iter()
            .filter(|b| b.2 > 0)
            .map(|b| (b.0, b.1))
            .collect();
        trace(&mut chart, Stroke::Solid, pts.clone(), colour, name.clone())?;
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_class_coverage_counts_each_class_at_each_threshold() {
        let classes = vec!["a".to_string(), "b".to_string()];
        let p = |v: Vec<f32>| Prediction::of(v);
        let results = vec![
            (0, p(vec![0.95, 0.05])), // a, sure
            (0, p(vec![0.70, 0.30])), // a, doubtful
            (1, p(vec![0.80, 0.20])), // b taken for a
            (1, p(vec![0.10, 0.90])), // b, sure
        ];
        let c = per_class_coverage(&classes, &results);
        assert_eq!(c.len(), 2);
        let at = |k: usize, t: f32| *c[k].1.iter().find(|v| (v.0 - t).abs() < 1e-6).unwrap();
        assert_eq!(at(0, 0.5), (0.5, 1.0, 0.0));
        assert_eq!(at(0, 0.75), (0.75, 0.5, 0.0));
        assert_eq!(at(0, 0.99), (0.99, 0.0, 0.0));
        assert_eq!(at(1, 0.5), (0.5, 0.5, 0.5));
        assert_eq!(at(1, 0.85), (0.85, 0.5, 0.0));
        assert_eq!(c[0].1.len(), 50);
    }
}

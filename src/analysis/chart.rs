//! Charts as SVG and PNG (plotters), with a font compiled into the binary (DejaVu Sans, in
//! assets/fonts) so nothing depends on the machine's fontconfig.

use plotters::coord::Shift;
use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";
/// Pixel size of the PNG (the SVG has the same layout).
pub const SIZE: (u32, u32) = (1000, 700);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font checked in with the source.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// A chart that draws itself on any plotters backend.
trait Draw {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static;
}

/// Draws `chart` into `dir/stem.svg` and `dir/stem.png`; returns their paths.
fn write_svg_png(chart: &impl Draw, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, String> {
    register_font();
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    let fail = |path: &Path, e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        chart.draw(&root).map_err(|e| fail(&svg, &e))?;
        root.present().map_err(|e| fail(&svg, &e))?;
    }
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        chart.draw(&root).map_err(|e| fail(&png, &e))?;
        root.present().map_err(|e| fail(&png, &e))?;
    }
    Ok(vec![svg, png])
}

/// One named set of points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Joined by lines (else markers only).
    pub line: bool,
    /// Markers at the points.
    pub markers: bool,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            line: true,
            markers: false,
        }
    }
    pub fn measured(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            line: true,
            markers: true,
        }
    }
}

/// An x–y chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    pub title: String,
    /// With its unit, e.g. "wall time (s)".
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<Series>,
    /// A line under the title: what was run where (method, backend, kappa, machine).
    pub caption: String,
    /// Legend in the upper left (for data rising to the right) instead of the upper right.
    pub legend_left: bool,
}

/// Colours in series order (the Tableau 10 palette, distinguishable and print-safe).
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

impl Chart {
    /// Writes `dir/stem.svg` and `dir/stem.png`; returns their paths.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, String> {
        write_svg_png(self, dir, stem)
    }

    /// Finite, and positive on a log axis.
    fn plottable(&self, &(x, y): &(f64, f64)) -> bool {
        x.is_finite() && y.is_finite() && (!self.x_log || x > 0.0) && (!self.y_log || y > 0.0)
    }

    fn bounds(&self) -> Option<((f64, f64), (f64, f64))> {
        let pts = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| self.plottable(p));
        let mut b: Option<((f64, f64), (f64, f64))> = None;
        for &(x, y) in pts {
            b = Some(match b {
                None => ((x, x), (y, y)),
                Some(((x0, x1), (y0, y1))) => ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
            });
        }
        let pad = |(lo, hi): (f64, f64), log: bool| {
            if log {
                let (l, h) = (lo.log10(), hi.log10());
                let m = ((h - l) * 0.08).max(0.15);
                (10f64.powf(l - m), 10f64.powf(h + m))
            } else {
                let m = ((hi - lo) * 0.05)
                    .max(hi.abs().max(lo.abs()) * 1e-3)
                    .max(1e-30);
                (lo - m, hi + m)
            }
        };
        b.map(|(x, y)| (pad(x, self.x_log), pad(y, self.y_log)))
    }
}

impl Draw for Chart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let Some(((x0, x1), (y0, y1))) = self.bounds() else {
            return Err(format!("{}: nothing to plot", self.title));
        };
        match (self.x_log, self.y_log) {
            (true, true) => self.draw_in(root, (x0..x1).log_scale(), (y0..y1).log_scale()),
            (true, false) => self.draw_in(root, (x0..x1).log_scale(), y0..y1),
            (false, true) => self.draw_in(root, x0..x1, (y0..y1).log_scale()),
            (false, false) => self.draw_in(root, x0..x1, y0..y1),
        }
    }
}

impl Chart {
    fn draw_in<DB, X, Y>(&self, root: &DrawingArea<DB, Shift>, x: X, y: Y) -> Result<(), String>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
        X: AsRangedCoord<Value = f64>,
        Y: AsRangedCoord<Value = f64>,
        X::CoordDescType: ValueFormatter<f64>,
        Y::CoordDescType: ValueFormatter<f64>,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let (top, body) = root.split_vertically(70);
        top.draw(&Text::new(
            self.title.clone(),
            (20, 10),
            (FAMILY, 26).into_font().color(&BLACK),
        ))
        .map_err(e)?;
        top.draw(&Text::new(
            self.caption.clone(),
            (20, 44),
            (FAMILY, 15).into_font().color(&RGBColor(80, 80, 80)),
        ))
        .map_err(e)?;
        let mut chart = ChartBuilder::on(&body)
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(90)
            .build_cartesian_2d(x, y)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 19))
            .x_label_formatter(&|v| short(*v))
            .y_label_formatter(&|v| short(*v))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        for (i, s) in self.series.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| self.plottable(p))
                .collect();
            let style = ShapeStyle::from(&colour).stroke_width(2);
            let anno = if s.line {
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(e)?
            } else {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 5, style.filled())))
                    .map_err(e)?
            };
            anno.label(s.name.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
            });
            if s.markers && s.line {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 5, style.filled())))
                    .map_err(e)?;
            }
        }
        chart
            .configure_series_labels()
            .position(if self.legend_left {
                SeriesLabelPosition::UpperLeft
            } else {
                SeriesLabelPosition::UpperRight
            })
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()
            .map_err(e)?;
        Ok(())
    }
}

/// A map of classified runs over one or two categorical axes (a stability map).
#[derive(Debug, Clone, PartialEq)]
pub struct MapChart {
    pub title: String,
    pub x_label: String,
    /// Empty for a one-parameter map.
    pub y_label: String,
    pub x_values: Vec<String>,
    pub y_values: Vec<String>,
    /// (x index, y index, class index, text in the cell).
    pub cells: Vec<(usize, usize, usize, String)>,
    /// Class names, in class-index order (colours: green, red, orange, grey).
    pub classes: Vec<&'static str>,
    pub caption: String,
}

const CLASS_COLOURS: [RGBColor; 4] = [
    RGBColor(120, 200, 120),
    RGBColor(230, 90, 80),
    RGBColor(250, 180, 70),
    RGBColor(190, 190, 190),
];

impl MapChart {
    /// Writes `dir/stem.svg` and `dir/stem.png`; returns their paths.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<Vec<PathBuf>, String> {
        write_svg_png(self, dir, stem)
    }
}

impl Draw for MapChart {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        root.fill(&WHITE).map_err(e)?;
        let (top, rest) = root.split_vertically(70);
        let (body, legend) = rest.split_vertically(SIZE.1 - 70 - 50);
        top.draw(&Text::new(
            self.title.clone(),
            (20, 10),
            (FAMILY, 26).into_font().color(&BLACK),
        ))
        .map_err(e)?;
        top.draw(&Text::new(
            self.caption.clone(),
            (20, 44),
            (FAMILY, 14).into_font().color(&RGBColor(80, 80, 80)),
        ))
        .map_err(e)?;
        let (nx, ny) = (self.x_values.len().max(1), self.y_values.len().max(1));
        // Row labels at up to 16 px, smaller where many rows share the height, and room
        // for the longest of them.
        let row_font = (440 / ny as i32 - 4).clamp(9, 16);
        let longest = self
            .y_values
            .iter()
            .map(|v| v.chars().count())
            .max()
            .unwrap_or(0);
        let label_area = if self.y_label.is_empty() {
            20
        } else {
            (longest as i32 * row_font * 6 / 10 + 50).clamp(120, 420)
        };
        let mut chart = ChartBuilder::on(&body)
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(label_area)
            .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .axis_desc_style((FAMILY, 19))
            .draw()
            .map_err(e)?;
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        let size = if nx > 6 { 12 } else { 15 };
        for (x, y, class, text) in &self.cells {
            let (x, y) = (*x as f64, *y as f64);
            let colour = CLASS_COLOURS[*class % CLASS_COLOURS.len()];
            chart
                .draw_series([
                    Rectangle::new([(x, y), (x + 1.0, y + 1.0)], colour.filled()),
                    Rectangle::new([(x, y), (x + 1.0, y + 1.0)], WHITE.stroke_width(2)),
                ])
                .map_err(e)?;
            chart
                .draw_series(std::iter::once(Text::new(
                    text.clone(),
                    (x + 0.5, y + 0.5),
                    (FAMILY, size)
                        .into_font()
                        .color(&BLACK)
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                )))
                .map_err(e)?;
        }
        // Category labels under and beside the cells, in the root's pixel coordinates.
        for (i, name) in self.x_values.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
            root.draw(&Text::new(
                name.clone(),
                (px, py + 8),
                (FAMILY, 16)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Center, VPos::Top)),
            ))
            .map_err(e)?;
        }
        if !self.y_label.is_empty() {
            for (j, name) in self.y_values.iter().enumerate() {
                let (px, py) = chart.backend_coord(&(0.0, j as f64 + 0.5));
                root.draw(&Text::new(
                    name.clone(),
                    (px - 8, py),
                    (FAMILY, row_font)
                        .into_font()
                        .color(&BLACK)
                        .pos(Pos::new(HPos::Right, VPos::Center)),
                ))
                .map_err(e)?;
            }
        }
        for (i, class) in self.classes.iter().enumerate() {
            let x0 = 30 + 170 * i as i32;
            legend
                .draw(&Rectangle::new(
                    [(x0, 12), (x0 + 24, 36)],
                    CLASS_COLOURS[i % CLASS_COLOURS.len()].filled(),
                ))
                .map_err(e)?;
            legend
                .draw(&Text::new(
                    class.to_string(),
                    (x0 + 32, 14),
                    (FAMILY, 17).into_font(),
                ))
                .map_err(e)?;
        }
        Ok(())
    }
}

/// Axis numbers: plain where short, else scientific with three significant digits.
fn short(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (1e-2..1e6).contains(&a) {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.2e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The chart writes a PNG of the stated size with dark (text, line) and white pixels,
    /// and an SVG holding its title and axis labels as text.
    #[test]
    fn a_chart_renders_text_and_lines_in_both_formats() {
        let dir = tempfile::tempdir().unwrap();
        let chart = Chart {
            title: "error against spacing".into(),
            x_label: "spacing (m)".into(),
            y_label: "relative L2 error".into(),
            x_log: true,
            y_log: true,
            series: vec![Series::measured(
                "fdtd",
                vec![(0.02, 4e-2), (0.01, 1e-2), (0.005, 2.5e-3)],
            )],
            caption: "test".into(),
            legend_left: true,
        };
        let paths = chart.write(dir.path(), "c").unwrap();
        let svg = std::fs::read_to_string(&paths[0]).unwrap();
        assert!(svg.contains("error against spacing") && svg.contains("spacing (m)"));
        let png = std::fs::read(&paths[1]).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // Width and height from the IHDR chunk.
        let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!((w, h), SIZE);
    }

    #[test]
    fn short_numbers() {
        assert_eq!(short(0.5), "0.5");
        assert_eq!(short(1e-5), "1.00e-5");
        assert_eq!(short(120.0), "120");
        assert_eq!(short(25000.0), "25000");
    }
}

//! Charts as inline SVG, drawn with plotters' SVG back end: lines and points against an axis
//! pair (optionally log-scaled in y), and heat maps.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A qualitative palette (Tableau 10), distinguishable in print and for most colour-blind
/// readers.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mark {
    Line,
    Points,
    /// A horizontal or stepped reference drawn dashed-looking (thin, grey-ish).
    Dashed,
}

#[derive(Clone, Debug)]
pub struct Series {
    /// In the legend; empty for no entry.
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub width: u32,
    pub opacity: f64,
    pub mark: Mark,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, colour: RGBColor) -> Self {
        Series {
            name: name.into(),
            points,
            colour,
            width: 2,
            opacity: 1.0,
            mark: Mark::Line,
        }
    }

    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>, colour: RGBColor) -> Self {
        Series {
            mark: Mark::Points,
            ..Series::line(name, points, colour)
        }
    }

    /// Thin and faint, without a legend entry: one seed among many.
    pub fn faint(mut self) -> Self {
        self.name.clear();
        self.width = 1;
        self.opacity = 0.3;
        self
    }

    pub fn bold(mut self) -> Self {
        self.width = 3;
        self
    }

    pub fn dashed(mut self) -> Self {
        self.mark = Mark::Dashed;
        self.width = 1;
        self
    }
}

#[derive(Clone, Debug)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// `None`: log scale when the positive values span more than two decades.
    pub log_y: Option<bool>,
    /// Values above it are drawn at it (the title says so): a first trial far above the
    /// rest would otherwise flatten every curve.
    pub y_max: Option<f64>,
    pub size: (u32, u32),
}

impl Chart {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Chart {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            log_y: None,
            y_max: None,
            size: (640, 360),
        }
    }

    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// Clips the y axis at `max` when some value lies above it.
    pub fn clip_y(mut self, max: f64) -> Self {
        self.y_max = Some(max);
        self
    }

    pub fn size(mut self, w: u32, h: u32) -> Self {
        self.size = (w, h);
        self
    }

    /// The chart as an `<svg>` element; a chart with nothing finite to draw says so instead.
    pub fn svg(&self) -> String {
        let clip = self.y_max.filter(|&m| {
            m.is_finite()
                && self
                    .series
                    .iter()
                    .flat_map(|s| &s.points)
                    .any(|p| p.1.is_finite() && p.1 > m)
        });
        let clipped = |y: f64| clip.map_or(y, |m| y.min(m));
        let finite: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| (x, clipped(y)))
            .collect();
        if finite.is_empty() {
            return format!(
                "<p class=\"empty\">{}: nothing to plot yet.</p>",
                crate::html::escape(&self.title)
            );
        }
        let positive: Vec<f64> = finite.iter().map(|p| p.1).filter(|&y| y > 0.0).collect();
        let log = self.log_y.unwrap_or_else(|| {
            positive.len() == finite.len() && {
                let (lo, hi) = min_max(positive.iter().copied());
                hi / lo > 100.0
            }
        }) && positive.len() == finite.len();
        let ty = |y: f64| if log { y.log10() } else { y };
        let (x0, x1) = pad(min_max(finite.iter().map(|p| p.0)), 0.0);
        let (y0, y1) = pad(min_max(finite.iter().map(|p| ty(p.1))), 0.05);
        let caption = match clip {
            Some(m) => format!("{} (y clipped at {})", self.title, tick(m)),
            None => self.title.clone(),
        };
        let mut out = String::new();
        {
            let root = SVGBackend::with_string(&mut out, self.size).into_drawing_area();
            let _ = root.fill(&WHITE);
            let mut chart = match ChartBuilder::on(&root)
                .caption(&caption, ("sans-serif", 17))
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
            {
                Ok(c) => c,
                Err(e) => return format!("<p class=\"empty\">chart failed: {e}</p>"),
            };
            let y_desc = if log {
                format!("{} (log scale)", self.y_label)
            } else {
                self.y_label.clone()
            };

            // Trials and sizes are counts: ticks on whole numbers.
            let counts = finite.iter().all(|p| p.0.fract() == 0.0);
            let x_ticks = if counts {
                ((x1 - x0).round() as usize + 1).clamp(2, 10)
            } else {
                10
            };
            let _ = chart
                .configure_mesh()
                .x_labels(x_ticks)
                .x_desc(&self.x_label)
                .y_desc(y_desc)
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .light_line_style(RGBColor(235, 235, 235))
                .bold_line_style(RGBColor(210, 210, 210))
                .x_label_formatter(&|v| tick(*v))
                .y_label_formatter(&|v| if log { tick(10f64.powf(*v)) } else { tick(*v) })
                .draw();
            let mut legend = false;
            for s in &self.series {
                let style = s.colour.mix(s.opacity).stroke_width(s.width);
                let pts: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log || *y > 0.0))
                    .map(|&(x, y)| (x, ty(clipped(y))))
                    .collect();
                let drawn = match s.mark {
                    Mark::Line | Mark::Dashed => chart.draw_series(LineSeries::new(pts, style)),
                    Mark::Points => chart.draw_series(
                        pts.into_iter()
                            .map(|p| Circle::new(p, 3, s.colour.mix(s.opacity).filled())),
                    ),
                };
                if let Ok(a) = drawn {
                    if !s.name.is_empty() {
                        legend = true;
                        let c = s.colour;
                        match s.mark {
                            Mark::Points => {
                                a.label(&s.name)
                                    .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
                            }
                            _ => {
                                a.label(&s.name).legend(move |(x, y)| {
                                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                                });
                            }
                        }
                    }
                }
            }
            if legend {
                let _ = chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .label_font(("sans-serif", 13))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(180, 180, 180))
                    .draw();
            }
            let _ = root.present();
        }
        out
    }
}

/// A heat map of `values[row][col]` in [0, 1] (NaN: a failed cell, drawn hatched grey), with
/// row and column names.
pub fn heat_map(title: &str, rows: &[String], cols: &[String], values: &[Vec<f64>]) -> String {
    let cell = 22u32;
    let left = 190u32;
    let top = 40u32;
    let bottom = 150u32;
    let w = left + cell * cols.len() as u32 + 90;
    let h = top + cell * rows.len() as u32 + bottom;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (w, h)).into_drawing_area();
        let _ = root.fill(&WHITE);
        let font = ("sans-serif", 12).into_font();
        let _ = root.draw(&Text::new(
            title.to_string(),
            (10, 12),
            ("sans-serif", 16).into_font(),
        ));
        for (i, r) in rows.iter().enumerate() {
            let y = (top + cell * i as u32 + cell / 2) as i32;
            let style = font
                .clone()
                .color(&BLACK)
                .pos(Pos::new(HPos::Right, VPos::Center));
            let _ = root.draw(&Text::new(r.clone(), (left as i32 - 6, y), style));
            for (j, v) in values[i].iter().enumerate() {
                let x = (left + cell * j as u32) as i32;
                let colour = if v.is_finite() {
                    viridis(*v)
                } else {
                    RGBColor(200, 200, 200)
                };
                let _ = root.draw(&Rectangle::new(
                    [
                        (x, y - cell as i32 / 2),
                        (x + cell as i32 - 1, y + cell as i32 / 2 - 1),
                    ],
                    colour.filled(),
                ));
            }
        }
        for (j, c) in cols.iter().enumerate() {
            let x = (left + cell * j as u32 + cell / 2) as i32;
            let y = (top + cell * rows.len() as u32 + 6) as i32;
            let style = font
                .clone()
                .transform(FontTransform::Rotate90)
                .color(&BLACK)
                .pos(Pos::new(HPos::Left, VPos::Center));
            let _ = root.draw(&Text::new(c.clone(), (x, y), style));
        }
        // The colour bar: 0 (best on the row) to 1 (worst).
        let bx = (left + cell * cols.len() as u32 + 20) as i32;
        let span = (cell * rows.len() as u32).max(100) as i32;
        for k in 0..span {
            let v = k as f64 / (span - 1).max(1) as f64;
            let y = top as i32 + k;
            let _ = root.draw(&Rectangle::new(
                [(bx, y), (bx + 14, y + 1)],
                viridis(v).filled(),
            ));
        }
        let label = |t: &str, y: i32| {
            Text::new(
                t.to_string(),
                (bx + 18, y),
                font.clone()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            )
        };
        let _ = root.draw(&label("0", top as i32));
        let _ = root.draw(&label("1", top as i32 + span - 1));
        let _ = root.present();
    }
    out
}

/// Viridis, sampled at five stops and interpolated.
fn viridis(v: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = v.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    })
}

/// Widens a range by `frac` of its span (or around a single value).
fn pad((lo, hi): (f64, f64), frac: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 0.0 || !span.is_finite() {
        let d = if lo.abs() > 0.0 { lo.abs() * 0.1 } else { 1.0 };
        return (lo - d, hi + d);
    }
    (lo - frac * span, hi + frac * span)
}

/// Tick text: at most four significant digits, no trailing zeros.
fn tick(v: f64) -> String {
    // Rounding leaves ticks like -5.6e-17 where 0 is meant.
    if v.abs() < 1e-12 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.1e}");
    }
    let s = format!(
        "{:.*}",
        (3 - a.log10().floor() as i32).clamp(0, 6) as usize,
        v
    );
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charts_are_svg_with_their_series() {
        let svg = Chart::new("t", "trial", "RMSE")
            .with(Series::line(
                "a",
                vec![(0.0, 1.0), (1.0, 0.5), (2.0, 0.25)],
                colour(0),
            ))
            .with(Series::points("b", vec![(0.0, 0.9)], colour(1)))
            .svg();
        assert!(svg.starts_with("<svg"), "{}", &svg[..60.min(svg.len())]);
        assert!(svg.contains("<polyline") && svg.contains("<circle"));
        assert!(svg.contains("trial") && svg.contains("RMSE"));
        let log = Chart::new("t", "x", "y")
            .with(Series::line("a", vec![(0.0, 1e-3), (1.0, 10.0)], colour(0)))
            .svg();
        assert!(log.contains("log scale"));
        let empty = Chart::new("t", "x", "y").svg();
        assert!(empty.contains("nothing to plot"));
        // A first value far above the rest: clipped, and the title says where.
        let points = vec![(1.0, 180.0), (2.0, 8.0), (3.0, 7.0)];
        let clipped = Chart::new("w", "x", "y")
            .with(Series::line("a", points.clone(), colour(0)))
            .clip_y(10.0)
            .svg();
        assert!(clipped.contains("w (y clipped at 10)"), "{clipped}");
        assert!(!clipped.contains(">180<") && !clipped.contains(">150<"));
        let unclipped = Chart::new("w", "x", "y")
            .with(Series::line("a", points, colour(0)))
            .clip_y(500.0)
            .svg();
        assert!(!unclipped.contains("clipped"));
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.25), "0.25");
        assert_eq!(tick(1234.5), "1234");
        assert_eq!(tick(0.000_012), "1.2e-5");
        assert_eq!(tick(10.0), "10");
    }

    #[test]
    fn heat_maps_have_a_cell_per_value() {
        let svg = heat_map(
            "m",
            &["row-one".into(), "row-two".into()],
            &["col-one".into(), "col-two".into(), "col-three".into()],
            &[vec![0.0, 0.5, 1.0], vec![f64::NAN, 0.2, 0.3]],
        );
        assert!(svg.contains("row-two") && svg.contains("col-three"));
        assert!(svg.matches("<rect").count() >= 6);
    }
}

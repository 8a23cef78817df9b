//! PNG figures of a run (the paper's figures 2–7, paper §III) and of a controller comparison.
//!
//! Drawn with plotters' bitmap backend; text uses the DejaVu Sans font vendored in
//! `assets/fonts/` (Bitstream Vera license, see `assets/fonts/DejaVuSans.LICENSE`) through the
//! pure-Rust `ab_glyph` renderer, so no system font library is needed.
//!
//! Files written by [`write_run_plots`]:
//! - `path_3d.png` (fig. 2): 3-D path, actual vs desired, and the in-plane path;
//! - `positions.png` (fig. 3): x, y, z of the tool vs the reference;
//! - `tracking_error.png` (fig. 4): in-plane error e_t1, e_t2, |e|;
//! - `params.png` (fig. 5): estimated parameters π̂/π;
//! - `force.png`: normal force λ vs f_d and the normal deviation φ;
//! - `currents.png` (fig. 6), `voltages.png` (fig. 7): motor currents, demanded and applied
//!   voltages;
//! - `overview.png`: all of the above on one page.

use hfpc_nodes::metrics::Summary;
use hfpc_nodes::telemetry::Telemetry;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The vendored font (DejaVu Sans).
static FONT_TTF: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
/// Family name the vendored font is registered under.
pub const FONT: &str = "sans-serif";

/// A plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The vendored font could not be registered.
    #[error("cannot register the plot font: {0}")]
    Font(String),
    /// Drawing or encoding failed.
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// Output file.
        path: PathBuf,
        /// Backend message.
        message: String,
    },
    /// There is nothing to draw.
    #[error("no telemetry rows to plot")]
    Empty,
}

/// Register the vendored font once (every figure calls this first).
pub fn ensure_font() -> Result<(), PlotError> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_TTF)
            .map_err(|_| "DejaVuSans.ttf is not a valid font".to_string())
    })
    .clone()
    .map_err(PlotError::Font)
}

/// A bitmap drawing area.
pub type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn draw_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.to_path_buf(),
        message: format!("{e:?}"),
    }
}

/// The colour of series `k` (matplotlib's tab10, so figures look like the check simulation's).
pub fn series_color(k: usize) -> RGBColor {
    const TAB10: [(u8, u8, u8); 10] = [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ];
    let (r, g, b) = TAB10[k % TAB10.len()];
    RGBColor(r, g, b)
}

/// One curve of a time plot.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Dashed reference line (drawn thinner).
    pub dashed: bool,
    /// Points (t, value).
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A solid curve.
    pub fn new(label: impl Into<String>, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
        Series {
            label: label.into(),
            color,
            dashed: false,
            points,
        }
    }
    /// Drawn dashed.
    pub fn dashed(mut self) -> Series {
        self.dashed = true;
        self
    }
}

/// A y tick label with as many decimals as the axis span needs (spans of a few nm to kN).
fn tick_label(v: f64, span: f64) -> String {
    if !(span.is_finite() && span > 0.0) {
        return format!("{v}");
    }
    if !(1e-3..1e5).contains(&span) {
        return format!("{v:.2e}");
    }
    let decimals = (2.0 - span.log10().floor()).clamp(0.0, 6.0) as usize;
    format!("{v:.decimals$}")
}

/// Range of the finite values, padded by 5 % (a flat series gets a small band).
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 1e-12 * (1.0 + hi.abs().max(lo.abs())) {
        0.05 * span
    } else {
        0.5 * (1e-3 + 0.05 * hi.abs())
    };
    (lo - pad, hi + pad)
}

/// Options of a time panel.
#[derive(Default)]
pub struct Panel<'a> {
    /// Title.
    pub title: &'a str,
    /// y axis label.
    pub y_label: &'a str,
    /// x axis label.
    pub x_label: &'a str,
    /// Vertical grey lines (corner times).
    pub vlines: &'a [f64],
    /// Logarithmic y axis (values ≤ floor are clipped to floor).
    pub log_floor: Option<f64>,
    /// Fixed y range.
    pub y_range: Option<(f64, f64)>,
}

/// Draw one time-series panel into `area`.
pub fn draw_time_panel(area: &Area<'_>, series: &[Series], o: &Panel<'_>) -> Result<(), String> {
    // The time axis spans the samples exactly.
    let ts = || {
        series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .filter(|t| t.is_finite())
    };
    let (mut t0, mut t1) = (
        ts().fold(f64::INFINITY, f64::min),
        ts().fold(f64::NEG_INFINITY, f64::max),
    );
    if !(t0.is_finite() && t1 > t0) {
        (t0, t1) = padded_range(ts());
    }
    let mut chart_builder = ChartBuilder::on(area);
    chart_builder
        .caption(o.title, (FONT, 18))
        .margin(8)
        .x_label_area_size(if o.x_label.is_empty() { 22 } else { 38 })
        .y_label_area_size(68);
    let lines = |s: &Series| s.points.clone();
    let vline_style = RGBColor(150, 150, 150).stroke_width(1);
    if let Some(floor) = o.log_floor {
        let ys = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1.max(floor)));
        let (_, hi) = padded_range(ys);
        let y_hi = (hi * 2.0).max(floor * 10.0);
        let mut chart = chart_builder
            .build_cartesian_2d(t0..t1, (floor..y_hi).log_scale())
            .map_err(|e| format!("{e:?}"))?;
        chart
            .configure_mesh()
            .x_desc(o.x_label)
            .y_desc(o.y_label)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 14))
            .light_line_style(WHITE)
            .draw()
            .map_err(|e| format!("{e:?}"))?;
        for &tc in o.vlines {
            chart
                .draw_series(DashedLineSeries::new(
                    [(tc, floor), (tc, y_hi)],
                    4,
                    4,
                    vline_style,
                ))
                .map_err(|e| format!("{e:?}"))?;
        }
        for s in series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.1.is_finite())
                .map(|p| (p.0, p.1.max(floor)))
                .collect();
            let style = ShapeStyle::from(s.color).stroke_width(if s.dashed { 1 } else { 2 });
            let color = s.color;
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(|e| format!("{e:?}"))?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| format!("{e:?}"))?;
        return Ok(());
    }
    let (y0, y1) = o
        .y_range
        .unwrap_or_else(|| padded_range(series.iter().flat_map(|s| s.points.iter().map(|p| p.1))));
    let mut chart = chart_builder
        .build_cartesian_2d(t0..t1, y0..y1)
        .map_err(|e| format!("{e:?}"))?;
    let y_span = (y1 - y0).abs();
    let y_fmt = |v: &f64| tick_label(*v, y_span);
    chart
        .configure_mesh()
        .x_desc(o.x_label)
        .y_desc(o.y_label)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    for &tc in o.vlines {
        chart
            .draw_series(DashedLineSeries::new(
                [(tc, y0), (tc, y1)],
                4,
                4,
                vline_style,
            ))
            .map_err(|e| format!("{e:?}"))?;
    }
    for s in series {
        let color = s.color;
        let pts = lines(s).into_iter().filter(|p| p.1.is_finite());
        let anno = if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(1)))
                .map_err(|e| format!("{e:?}"))?
        } else {
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(|e| format!("{e:?}"))?
        };
        anno.label(s.label.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    Ok(())
}

/// Per-figure series extracted from a telemetry table.
struct RunSeries<'a> {
    tel: &'a Telemetry,
    summary: &'a Summary,
}

impl RunSeries<'_> {
    fn col(&self, f: impl Fn(&hfpc_nodes::telemetry::Row<'_>) -> f64) -> Vec<(f64, f64)> {
        self.tel.rows().map(|r| (r.t_s(), f(&r))).collect()
    }

    fn positions(&self) -> [Vec<Series>; 3] {
        let axis = ["x", "y", "z"];
        [0, 1, 2].map(|c| {
            vec![
                Series::new(
                    format!("{} tool", axis[c]),
                    series_color(3),
                    self.col(|r| r.tool_position_m()[c]),
                ),
                Series::new(
                    format!("{} desired", axis[c]),
                    series_color(2),
                    self.col(|r| r.reference_position_m()[c]),
                )
                .dashed(),
            ]
        })
    }

    fn tracking_error(&self) -> Vec<Series> {
        vec![
            Series::new(
                "e_t1",
                series_color(0),
                self.col(|r| 1e3 * r.error_in_plane_m().x),
            ),
            Series::new(
                "e_t2",
                series_color(1),
                self.col(|r| 1e3 * r.error_in_plane_m().y),
            ),
            Series::new("|e|", BLACK, self.col(|r| 1e3 * r.error_norm_m())),
        ]
    }

    fn params(&self) -> Vec<Series> {
        let truth = &self.summary.params_true;
        (0..self.tel.layout().num_params)
            .map(|k| {
                let name = self
                    .summary
                    .param_names
                    .get(k)
                    .cloned()
                    .unwrap_or_else(|| format!("pi{}", k + 1));
                let scale = truth.get(k).copied().unwrap_or(1.0);
                Series::new(
                    format!("{name} est/true"),
                    series_color(k),
                    self.col(|r| r.params()[k] / scale),
                )
            })
            .collect()
    }

    fn force(&self) -> Vec<Series> {
        vec![
            Series::new("lambda", series_color(0), self.col(|r| r.normal_force_n())),
            Series::new("f_d", BLACK, self.col(|r| r.desired_force_n())).dashed(),
        ]
    }

    fn phi(&self) -> Vec<Series> {
        vec![Series::new(
            "phi",
            series_color(0),
            self.col(|r| 1e6 * r.phi_m()),
        )]
    }

    fn per_joint(
        &self,
        label: &str,
        f: impl Fn(&hfpc_nodes::telemetry::Row<'_>, usize) -> f64,
    ) -> Vec<Series> {
        (0..self.tel.layout().num_joints())
            .map(|j| {
                Series::new(
                    format!("{label}{}", j + 1),
                    series_color(j),
                    self.col(|r| f(r, j)),
                )
            })
            .collect()
    }

    fn voltages(&self) -> Vec<Series> {
        let n = self.tel.layout().num_joints();
        let mut v = self.per_joint("u", |r, j| r.voltage_applied_v()[j]);
        for j in 0..n {
            let demanded = self.col(|r| r.voltage_demanded_v()[j]);
            let differs = self
                .tel
                .rows()
                .any(|r| r.voltage_demanded_v()[j] != r.voltage_applied_v()[j]);
            if differs {
                v.push(
                    Series::new(format!("u{} demanded", j + 1), series_color(j), demanded).dashed(),
                );
            }
        }
        v
    }

    fn title(&self) -> String {
        let s = self.summary;
        format!(
            "{} / {} contact: error max {:.3} mm, rms {:.3} mm, after transients {:.3} mm | force rms after transients {:.3} N | stable={} contact kept={}",
            s.controller,
            s.contact,
            1e3 * s.position_error_max_m,
            1e3 * s.position_error_rms_m,
            1e3 * s.position_error_max_after_transients_m,
            s.force_error_rms_after_transients_n,
            s.stable,
            s.contact_kept
        )
    }
}

/// 3-D path (z up): tool vs reference; plotters' 3-D y axis is vertical, so world (x, y, z) is
/// drawn as (x, z, y).
fn draw_path_3d(area: &Area<'_>, tel: &Telemetry) -> Result<(), String> {
    let tool: Vec<(f64, f64, f64)> = tel
        .rows()
        .map(|r| {
            let p = r.tool_position_m();
            (p.x, p.z, p.y)
        })
        .collect();
    let reference: Vec<(f64, f64, f64)> = tel
        .rows()
        .map(|r| {
            let p = r.reference_position_m();
            (p.x, p.z, p.y)
        })
        .collect();
    let all = || tool.iter().chain(reference.iter());
    let xr = padded_range(all().map(|p| p.0));
    let yr = padded_range(all().map(|p| p.1));
    let zr = padded_range(all().map(|p| p.2));
    let mut chart = ChartBuilder::on(area)
        .caption("3-D path (x, y, z in m; z up)", (FONT, 18))
        .margin(10)
        .build_cartesian_3d(xr.0..xr.1, yr.0..yr.1, zr.0..zr.1)
        .map_err(|e| format!("{e:?}"))?;
    chart.with_projection(|mut p| {
        p.pitch = 0.45;
        p.yaw = 0.7;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style((FONT, 11))
        .light_grid_style(RGBColor(235, 235, 235))
        .max_light_lines(3)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    let c_ref = series_color(2);
    let c_tool = series_color(3);
    chart
        .draw_series(LineSeries::new(reference, c_ref.stroke_width(3)))
        .map_err(|e| format!("{e:?}"))?
        .label("desired")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c_ref.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(tool, c_tool.stroke_width(1)))
        .map_err(|e| format!("{e:?}"))?
        .label("tool")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c_tool.stroke_width(2)));
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    Ok(())
}

/// In-plane path (compliance-frame coordinates, mm), equal axis scales.
fn draw_in_plane_path(area: &Area<'_>, tel: &Telemetry) -> Result<(), String> {
    let tool: Vec<(f64, f64)> = tel
        .rows()
        .map(|r| (1e3 * r.tool_in_plane_m().x, 1e3 * r.tool_in_plane_m().y))
        .collect();
    let reference: Vec<(f64, f64)> = tel
        .rows()
        .map(|r| {
            (
                1e3 * r.reference_in_plane_m().x,
                1e3 * r.reference_in_plane_m().y,
            )
        })
        .collect();
    let all = || tool.iter().chain(reference.iter());
    let xr = padded_range(all().map(|p| p.0));
    let yr = padded_range(all().map(|p| p.1));
    // Equal scales: widen the shorter range.
    let half = 0.5 * (xr.1 - xr.0).max(yr.1 - yr.0);
    let (cx, cy) = (0.5 * (xr.0 + xr.1), 0.5 * (yr.0 + yr.1));
    let mut chart = ChartBuilder::on(area)
        .caption("in-plane path (compliance frame)", (FONT, 18))
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(60)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(|e| format!("{e:?}"))?;
    chart
        .configure_mesh()
        .x_desc("t1 [mm]")
        .y_desc("t2 [mm]")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(WHITE)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    let c_ref = series_color(2);
    let c_tool = series_color(3);
    chart
        .draw_series(LineSeries::new(reference, c_ref.stroke_width(3)))
        .map_err(|e| format!("{e:?}"))?
        .label("desired")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c_ref.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(tool, c_tool.stroke_width(1)))
        .map_err(|e| format!("{e:?}"))?
        .label("tool")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c_tool.stroke_width(2)));
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    Ok(())
}

/// Render a figure of `size` pixels to the PNG `path` with `draw`.
pub fn render(
    path: &Path,
    size: (u32, u32),
    title: Option<&str>,
    draw: impl FnOnce(&Area<'_>) -> Result<(), String>,
) -> Result<(), PlotError> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let body = match title {
        Some(t) => root.titled(t, (FONT, 18)).map_err(draw_err(path))?,
        None => root.clone(),
    };
    draw(&body).map_err(|message| PlotError::Draw {
        path: path.to_path_buf(),
        message,
    })?;
    root.present().map_err(draw_err(path))?;
    Ok(())
}

/// Write the run's figures into `dir`; returns the files written.
pub fn write_run_plots(
    telemetry: &Telemetry,
    summary: &Summary,
    dir: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font()?;
    if telemetry.is_empty() {
        return Err(PlotError::Empty);
    }
    let rs = RunSeries {
        tel: telemetry,
        summary,
    };
    let corners = summary.corner_times_s.as_slice();
    let title = rs.title();
    let mut written = Vec::new();
    let file = |name: &str| dir.join(name);

    let p = file("path_3d.png");
    render(&p, (1400, 650), Some(&title), |a| {
        let (l, r) = a.split_horizontally(700);
        draw_path_3d(&l, telemetry)?;
        draw_in_plane_path(&r, telemetry)
    })?;
    written.push(p);

    let p = file("positions.png");
    render(
        &p,
        (1000, 900),
        Some("tool position vs desired (world frame)"),
        |a| {
            let panels = a.split_evenly((3, 1));
            for (k, (panel, series)) in panels.iter().zip(rs.positions()).enumerate() {
                let label = ["x [m]", "y [m]", "z [m]"][k];
                draw_time_panel(
                    panel,
                    &series,
                    &Panel {
                        y_label: label,
                        x_label: if k == 2 { "t [s]" } else { "" },
                        vlines: corners,
                        ..Default::default()
                    },
                )?;
            }
            Ok(())
        },
    )?;
    written.push(p);

    let p = file("tracking_error.png");
    render(&p, (1000, 500), Some(&title), |a| {
        draw_time_panel(
            a,
            &rs.tracking_error(),
            &Panel {
                title: "in-plane tracking error",
                y_label: "error [mm]",
                x_label: "t [s]",
                vlines: corners,
                ..Default::default()
            },
        )
    })?;
    written.push(p);

    let p = file("params.png");
    render(&p, (1000, 500), None, |a| {
        draw_time_panel(
            a,
            &rs.params(),
            &Panel {
                title: "parameter estimates (estimate / true)",
                y_label: "estimate / true",
                x_label: "t [s]",
                vlines: corners,
                ..Default::default()
            },
        )
    })?;
    written.push(p);

    let p = file("force.png");
    render(&p, (1000, 700), None, |a| {
        let (top, bottom) = a.split_vertically(420);
        draw_time_panel(
            &top,
            &rs.force(),
            &Panel {
                title: "normal contact force",
                y_label: "force [N]",
                vlines: corners,
                ..Default::default()
            },
        )?;
        draw_time_panel(
            &bottom,
            &rs.phi(),
            &Panel {
                title: "signed distance to the plane (< 0: penetration)",
                y_label: "phi [um]",
                x_label: "t [s]",
                vlines: corners,
                ..Default::default()
            },
        )
    })?;
    written.push(p);

    let p = file("currents.png");
    render(&p, (1000, 500), None, |a| {
        draw_time_panel(
            a,
            &rs.per_joint("i", |r, j| r.current_a()[j]),
            &Panel {
                title: "motor currents",
                y_label: "current [A]",
                x_label: "t [s]",
                vlines: corners,
                ..Default::default()
            },
        )
    })?;
    written.push(p);

    let p = file("voltages.png");
    render(&p, (1000, 500), None, |a| {
        draw_time_panel(
            a,
            &rs.voltages(),
            &Panel {
                title: "motor voltages (applied; dashed: demanded where saturated)",
                y_label: "voltage [V]",
                x_label: "t [s]",
                vlines: corners,
                ..Default::default()
            },
        )
    })?;
    written.push(p);

    let p = file("overview.png");
    render(&p, (1800, 1300), Some(&title), |a| {
        let cells = a.split_evenly((3, 3));
        draw_path_3d(&cells[0], telemetry)?;
        draw_in_plane_path(&cells[1], telemetry)?;
        let panel = |title, y_label, x_label| Panel {
            title,
            y_label,
            x_label,
            vlines: corners,
            ..Default::default()
        };
        draw_time_panel(
            &cells[2],
            &rs.tracking_error(),
            &panel("in-plane tracking error", "error [mm]", ""),
        )?;
        draw_time_panel(
            &cells[3],
            &rs.force(),
            &panel("normal contact force", "force [N]", ""),
        )?;
        draw_time_panel(
            &cells[4],
            &rs.phi(),
            &panel("signed distance to the plane", "phi [um]", ""),
        )?;
        draw_time_panel(
            &cells[5],
            &rs.params(),
            &panel("parameter estimates", "estimate / true", ""),
        )?;
        draw_time_panel(
            &cells[6],
            &rs.per_joint("i", |r, j| r.current_a()[j]),
            &panel("motor currents", "current [A]", "t [s]"),
        )?;
        draw_time_panel(
            &cells[7],
            &rs.per_joint("u", |r, j| r.voltage_applied_v()[j]),
            &panel("applied voltages", "voltage [V]", "t [s]"),
        )?;
        draw_time_panel(
            &cells[8],
            &rs.per_joint("q", |r, j| r.q()[j]),
            &panel("joint positions", "q [m, rad]", "t [s]"),
        )
    })?;
    written.push(p);
    Ok(written)
}

/// One run of a comparison.
pub struct CompareRun<'a> {
    /// Legend label (controller name).
    pub label: &'a str,
    /// Its telemetry.
    pub telemetry: &'a Telemetry,
}

/// The comparison figure: |e| (log scale), normal force, max_j |u_j| demanded, all runs
/// overlaid (like the check simulation's `check-simulation-compare-rigid.png`).
pub fn write_compare_plot(
    runs: &[CompareRun<'_>],
    desired_force_n: f64,
    corner_times_s: &[f64],
    title: &str,
    path: &Path,
) -> Result<(), PlotError> {
    ensure_font()?;
    if runs.iter().all(|r| r.telemetry.is_empty()) {
        return Err(PlotError::Empty);
    }
    let col = |tel: &Telemetry, f: &dyn Fn(&hfpc_nodes::telemetry::Row<'_>) -> f64| {
        tel.rows().map(|r| (r.t_s(), f(&r))).collect::<Vec<_>>()
    };
    let err: Vec<Series> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            Series::new(
                r.label,
                series_color(k),
                col(r.telemetry, &|row| 1e3 * row.error_norm_m()),
            )
        })
        .collect();
    let mut force: Vec<Series> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            Series::new(
                r.label,
                series_color(k),
                col(r.telemetry, &|row| row.normal_force_n()),
            )
        })
        .collect();
    let times = || {
        runs.iter()
            .flat_map(|r| r.telemetry.rows().map(|row| row.t_s()))
            .filter(|t| t.is_finite())
    };
    let t_lo = times().fold(f64::INFINITY, f64::min);
    let t_hi = times().fold(f64::NEG_INFINITY, f64::max);
    force.push(
        Series::new(
            "f_d",
            BLACK,
            vec![(t_lo, desired_force_n), (t_hi, desired_force_n)],
        )
        .dashed(),
    );
    let volts: Vec<Series> = runs
        .iter()
        .enumerate()
        .map(|(k, r)| {
            Series::new(
                r.label,
                series_color(k),
                col(r.telemetry, &|row| {
                    row.voltage_demanded_v()
                        .iter()
                        .fold(0.0f64, |m, u| m.max(u.abs()))
                }),
            )
        })
        .collect();
    // Keep the force axis readable when a run misbehaves badly.
    let (f_lo, f_hi) = padded_range(force.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let f_range = (
        f_lo.max(-5.0 * desired_force_n),
        f_hi.min(10.0 * desired_force_n),
    );
    render(path, (1100, 1100), Some(title), |a| {
        let panels = a.split_evenly((3, 1));
        draw_time_panel(
            &panels[0],
            &err,
            &Panel {
                title: "in-plane error |e| (log scale)",
                y_label: "|e| [mm]",
                vlines: corner_times_s,
                log_floor: Some(1e-4),
                ..Default::default()
            },
        )?;
        draw_time_panel(
            &panels[1],
            &force,
            &Panel {
                title: "normal contact force",
                y_label: "force [N]",
                vlines: corner_times_s,
                y_range: Some(f_range),
                ..Default::default()
            },
        )?;
        draw_time_panel(
            &panels[2],
            &volts,
            &Panel {
                title: "largest demanded voltage",
                y_label: "max_j |u_j| [V]",
                x_label: "t [s]",
                vlines: corner_times_s,
                ..Default::default()
            },
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hfpc_nodes::metrics::{summarize, RunInfo};
    use hfpc_nodes::telemetry::{TelemetryLayout, TelemetrySample};
    use nalgebra::{Vector2, Vector3};

    /// A synthetic run: the tool goes around a triangle with a small decaying error.
    fn synthetic(rows: usize, wobble: f64) -> Telemetry {
        let layout = TelemetryLayout {
            prismatic: vec![true, false, false],
            num_params: 5,
        };
        let mut t = Telemetry::with_capacity(layout, rows);
        let verts = [
            Vector2::new(0.0, -0.1154701),
            Vector2::new(0.1, 0.0577350),
            Vector2::new(-0.1, 0.0577350),
        ];
        for k in 0..rows {
            let ts = k as f64 * 1e-3;
            let s = (ts / 2.0).fract() * 3.0;
            let e = s.floor() as usize;
            let xr = verts[e] + (verts[(e + 1) % 3] - verts[e]) * s.fract();
            let err =
                Vector2::new(wobble * (30.0 * ts).sin(), wobble * (17.0 * ts).cos()) * (-ts).exp();
            let world = |x: Vector2<f64>| {
                Vector3::new(-0.26 + x.x * 0.447, -0.13 - 0.894 * x.x, -0.35 + x.y)
            };
            let q = [0.34, -2.67 + 0.1 * ts.sin(), 0.62];
            let u = [21.0 + 10.0 * ts.sin(), 5.0 * ts.cos(), -10.0];
            let i = [1.86, 0.1 * ts.sin(), -0.92];
            let p = [16.0, 2.4 + 0.1 * (-ts).exp(), 0.8, 0.5, 0.6];
            t.push(&TelemetrySample {
                t_s: ts,
                q: &q,
                qd: &[0.0; 3],
                current_a: &i,
                voltage_demanded_v: &u,
                voltage_applied_v: &u,
                tool_position_m: world(xr + err),
                reference_position_m: world(xr),
                tool_in_plane_m: xr + err,
                reference_in_plane_m: xr,
                normal_force_n: 10.0 + 3.0 * (-5.0 * ts).exp(),
                desired_force_n: 10.0,
                phi_m: -1e-7 * (-ts).exp(),
                params: &p,
                faults: 0,
            })
            .unwrap();
        }
        t
    }

    fn info() -> RunInfo {
        RunInfo {
            controller: "adaptive".into(),
            contact: "rigid".into(),
            period_s: 1e-3,
            transient_window_s: 0.2,
            corner_times_s: vec![0.5, 1.4, 2.3],
            desired_force_n: 10.0,
            param_names: (1..=5).map(|k| format!("pi{k}")).collect(),
            params_true: vec![16.566, 2.37, 0.8477, 0.5529, 0.6545],
            expected_samples: 3000,
            fault: None,
            scenario: None,
        }
    }

    #[test]
    fn run_plots_are_written_and_non_trivial() {
        let dir = std::env::temp_dir().join(format!("hfpc-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let tel = synthetic(3000, 2e-4);
        let s = summarize(&tel, &info());
        let files = write_run_plots(&tel, &s, &dir).unwrap();
        assert_eq!(files.len(), 8);
        for f in &files {
            let len = std::fs::metadata(f).unwrap().len();
            assert!(len > 10_000, "{} is only {len} bytes", f.display());
        }
        let other = synthetic(3000, 2e-3);
        let cmp = dir.join("compare.png");
        write_compare_plot(
            &[
                CompareRun {
                    label: "a",
                    telemetry: &tel,
                },
                CompareRun {
                    label: "b",
                    telemetry: &other,
                },
            ],
            10.0,
            &[0.5, 1.4],
            "comparison",
            &cmp,
        )
        .unwrap();
        assert!(std::fs::metadata(&cmp).unwrap().len() > 10_000);
        if std::env::var_os("HFPC_KEEP_PLOTS").is_none() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }

    #[test]
    fn empty_telemetry_is_an_error_not_a_panic() {
        let tel = Telemetry::with_capacity(
            TelemetryLayout {
                prismatic: vec![true],
                num_params: 1,
            },
            0,
        );
        let mut i = info();
        i.params_true = vec![1.0];
        let s = summarize(&tel, &i);
        assert!(matches!(
            write_run_plots(&tel, &s, &std::env::temp_dir()),
            Err(PlotError::Empty)
        ));
    }

    #[test]
    fn padded_range_handles_flat_and_non_finite_values() {
        let (lo, hi) = padded_range([1.0, 1.0, f64::NAN].into_iter());
        assert!(lo < 1.0 && hi > 1.0);
        assert_eq!(padded_range(std::iter::empty()), (-1.0, 1.0));
        let (lo, hi) = padded_range([0.0, 10.0].into_iter());
        assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
    }
}

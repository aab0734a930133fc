//! Server-side SVG charts: line plots (success-over-coverage curves) and scatters, with
//! axes, tick labels, units, a legend and a `<title>` on every mark (hover shows the
//! value without JavaScript). The output is a standalone SVG document that also embeds
//! inline in the pages.

use std::fmt::Write;

/// Colours of the series, in order (the workbench's accents first).
pub const PALETTE: [&str; 8] = [
    "#ffb74d", "#64b5f6", "#4caf50", "#e53935", "#ba68c8", "#4dd0e1", "#fbc02d", "#a1887f",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChartKind {
    Line,
    Scatter,
}

#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text (e.g. `capgrasp-cr (AUC 0.412)`).
    pub label: String,
    pub points: Vec<[f64; 2]>,
    /// Hover text per point (scatter); empty for the default `x, y`.
    pub point_titles: Vec<String>,
}

#[derive(Debug, Clone)]
pub struct Chart {
    pub title: String,
    /// Axis captions with their unit, e.g. `coverage (fraction of ground-truth grasps)`.
    pub x_label: String,
    pub y_label: String,
    /// Fixed axis ranges; None fits the data.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    pub kind: ChartKind,
    pub series: Vec<Series>,
    /// Marks the root element for tests and the download script.
    pub id: String,
}

const WIDTH: f64 = 720.0;
const HEIGHT: f64 = 420.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 200.0;
const TOP: f64 = 36.0;
const BOTTOM: f64 = 54.0;

/// Escape text for SVG/XML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Round tick positions covering `[lo, hi]`: steps of 1, 2 or 5 times a power of ten.
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    // Rounded so 0.6 prints and compares as 0.6, not 0.6000000000000001.
    (first..=last)
        .map(|i| (i as f64 * step * 1e9).round() / 1e9)
        .collect()
}

fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{v:.decimals$}")
}

fn data_range(chart: &Chart, axis: usize) -> (f64, f64) {
    let values = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(move |p| p[axis]))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let pad = if lo.abs() > 1e-12 {
            lo.abs() * 0.1
        } else {
            1.0
        };
        return (lo - pad, hi + pad);
    }
    let pad = (hi - lo) * 0.05;
    (lo - pad, hi + pad)
}

/// Render the chart as an SVG document.
pub fn render(chart: &Chart) -> String {
    let (x0, x1) = chart.x_range.unwrap_or_else(|| data_range(chart, 0));
    let (y0, y1) = chart.y_range.unwrap_or_else(|| data_range(chart, 1));
    let pw = WIDTH - LEFT - RIGHT;
    let ph = HEIGHT - TOP - BOTTOM;
    let sx = |x: f64| LEFT + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| TOP + ph - (y - y0) / (y1 - y0) * ph;
    let mut s = String::with_capacity(8192);
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {WIDTH} {HEIGHT}" width="{WIDTH}" height="{HEIGHT}" role="img" aria-label="{title}" data-testid="{id}" class="plot" font-family="system-ui, sans-serif" font-size="12">"##,
        title = esc(&chart.title),
        id = esc(&chart.id),
    );
    let _ = write!(s, r##"<title>{}</title>"##, esc(&chart.title));
    let _ = write!(
        s,
        r##"<rect width="{WIDTH}" height="{HEIGHT}" fill="#1f2329"/>"##
    );
    let _ = write!(
        s,
        r##"<text x="{LEFT}" y="22" fill="#e6e8ec" font-size="14" font-weight="600">{}</text>"##,
        esc(&chart.title)
    );
    // Grid and ticks.
    let xt = ticks(x0, x1, 6);
    let yt = ticks(y0, y1, 5);
    let xstep = if xt.len() > 1 { xt[1] - xt[0] } else { 1.0 };
    let ystep = if yt.len() > 1 { yt[1] - yt[0] } else { 1.0 };
    s.push_str(r##"<g class="axes" stroke="#343a44">"##);
    for &x in &xt {
        let _ = write!(
            s,
            r##"<line x1="{0:.1}" x2="{0:.1}" y1="{TOP}" y2="{1:.1}"/>"##,
            sx(x),
            TOP + ph
        );
    }
    for &y in &yt {
        let _ = write!(
            s,
            r##"<line x1="{LEFT}" x2="{0:.1}" y1="{1:.1}" y2="{1:.1}"/>"##,
            LEFT + pw,
            sy(y)
        );
    }
    let _ = write!(
        s,
        r##"<rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="#9aa3b0"/></g>"##
    );
    s.push_str(r##"<g class="tick-labels" fill="#9aa3b0">"##);
    for &x in &xt {
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            sx(x),
            TOP + ph + 16.0,
            tick_label(x, xstep)
        );
    }
    for &y in &yt {
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            LEFT - 6.0,
            sy(y) + 4.0,
            tick_label(y, ystep)
        );
    }
    s.push_str("</g>");
    let _ = write!(
        s,
        r##"<text class="x-label" x="{:.1}" y="{:.1}" fill="#e6e8ec" text-anchor="middle">{}</text>"##,
        LEFT + pw / 2.0,
        HEIGHT - 14.0,
        esc(&chart.x_label)
    );
    let _ = write!(
        s,
        r##"<text class="y-label" transform="translate(16 {:.1}) rotate(-90)" fill="#e6e8ec" text-anchor="middle">{}</text>"##,
        TOP + ph / 2.0,
        esc(&chart.y_label)
    );
    // Marks, clipped to the plot area.
    let _ = write!(
        s,
        r##"<clipPath id="{id}-clip"><rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}"/></clipPath><g clip-path="url(#{id}-clip)">"##,
        id = esc(&chart.id)
    );
    for (i, series) in chart.series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let pts: Vec<[f64; 2]> = series
            .points
            .iter()
            .copied()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .collect();
        let _ = write!(
            s,
            r##"<g class="series" data-series="{}">"##,
            esc(&series.label)
        );
        match chart.kind {
            ChartKind::Line => {
                let mut d = String::new();
                for (k, p) in pts.iter().enumerate() {
                    let _ = write!(
                        d,
                        "{}{:.2},{:.2}",
                        if k == 0 { "M" } else { " L" },
                        sx(p[0]),
                        sy(p[1])
                    );
                }
                if !d.is_empty() {
                    let _ = write!(
                        s,
                        r##"<path d="{d}" fill="none" stroke="{colour}" stroke-width="2"><title>{}</title></path>"##,
                        esc(&series.label)
                    );
                }
            }
            ChartKind::Scatter => {
                for (k, p) in pts.iter().enumerate() {
                    let title =
                        series.point_titles.get(k).cloned().unwrap_or_else(|| {
                            format!("{}: {:.4}, {:.4}", series.label, p[0], p[1])
                        });
                    let _ = write!(
                        s,
                        r##"<circle cx="{:.2}" cy="{:.2}" r="5" fill="{colour}" fill-opacity="0.85" stroke="#14161b"><title>{}</title></circle>"##,
                        sx(p[0]),
                        sy(p[1]),
                        esc(&title)
                    );
                }
            }
        }
        s.push_str("</g>");
    }
    s.push_str("</g>");
    // Legend.
    let lx = LEFT + pw + 14.0;
    s.push_str(r##"<g class="legend" fill="#e6e8ec">"##);
    for (i, series) in chart.series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let y = TOP + 8.0 + i as f64 * 20.0;
        match chart.kind {
            ChartKind::Line => {
                let _ = write!(
                    s,
                    r##"<line x1="{lx}" x2="{:.1}" y1="{y:.1}" y2="{y:.1}" stroke="{colour}" stroke-width="3"/>"##,
                    lx + 18.0
                );
            }
            ChartKind::Scatter => {
                let _ = write!(
                    s,
                    r##"<circle cx="{:.1}" cy="{y:.1}" r="5" fill="{colour}"/>"##,
                    lx + 9.0
                );
            }
        }
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{:.1}">{}</text>"##,
            lx + 24.0,
            y + 4.0,
            esc(&series.label)
        );
    }
    if chart.series.is_empty() {
        let _ = write!(
            s,
            r##"<text x="{:.1}" y="{:.1}" fill="#9aa3b0" text-anchor="middle">no data for these filters</text>"##,
            LEFT + pw / 2.0,
            TOP + ph / 2.0
        );
    }
    s.push_str("</g></svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 1.0, 5), vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        let t = ticks(3.0, 97.0, 5);
        assert_eq!(t.first(), Some(&20.0));
        assert_eq!(t.last(), Some(&80.0));
    }

    #[test]
    fn labels_are_escaped_and_every_series_is_drawn() {
        let chart = Chart {
            title: "a <b> & c".into(),
            x_label: "x (s)".into(),
            y_label: "y".into(),
            x_range: Some((0.0, 1.0)),
            y_range: Some((0.0, 1.0)),
            kind: ChartKind::Line,
            series: vec![
                Series {
                    label: "m1 \"q\"".into(),
                    points: vec![[0.0, 1.0], [1.0, 0.5]],
                    point_titles: vec![],
                },
                Series {
                    label: "m2".into(),
                    points: vec![[0.0, 0.2], [0.5, 0.4]],
                    point_titles: vec![],
                },
            ],
            id: "t".into(),
        };
        let svg = render(&chart);
        assert!(svg.contains("a &lt;b&gt; &amp; c"));
        assert!(svg.contains("m1 &quot;q&quot;"));
        assert!(!svg.contains("<b>"));
        assert_eq!(svg.matches("<path ").count(), 2);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
    }
}

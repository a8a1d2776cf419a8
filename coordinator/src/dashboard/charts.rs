//! The dashboard's charts, written as inline SVG by hand: a bar chart, a scatter plot,
//! mean curves with their bands, and maps over the sensor positions.
//!
//! Why by hand: the coordinator is a long-running service on a cluster node, and its
//! executable links no plotting library (issue 31). The report's files keep plotters
//! (coordctl); these charts show the same reductions (`goodbody_common::analysis`) in a
//! few hundred bytes of markup each, styled by the page's own sheet where they can be.

use std::fmt::Write;

use goodbody_common::analysis::Curve;
use goodbody_common::sweep::Grid;

use super::html::escape;

/// Colours of the co-optimization variants, as the report draws them.
const VARIANT_COLOURS: [(&str, &str); 3] = [
    ("coopt", "#1f77b4"),
    ("baseline", "#ff7f0e"),
    ("coopt_homeostasis", "#2ca02c"),
];

/// A bar chart of `(label, value)`, bars left to right.
pub(super) fn bars(points: &[(String, f64)], width: u32, height: u32) -> String {
    let max = points.iter().map(|p| p.1).fold(0.0_f64, f64::max);
    if points.is_empty() || max <= 0.0 {
        return "<p class=\"muted\">Nothing yet.</p>".into();
    }
    let w = f64::from(width) / points.len() as f64;
    let mut svg = format!(
        "<svg class=\"bars\" viewBox=\"0 0 {width} {height}\" role=\"img\" aria-label=\"bar chart\">"
    );
    for (i, (label, v)) in points.iter().enumerate() {
        let h = v / max * f64::from(height - 2);
        let _ = write!(
            svg,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{h:.1}\"><title>{}: {v}</title></rect>",
            i as f64 * w,
            f64::from(height) - h,
            (w - 1.0).max(1.0),
            escape(label)
        );
    }
    svg.push_str("</svg>");
    svg
}

/// At most about `n` round tick values (1, 2 or 5 times a power of ten) in `lo..=hi`.
fn ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return vec![lo];
    }
    let raw = span / n.max(1) as f64;
    let power = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|s| span / s <= n as f64)
        .unwrap_or(10.0 * power);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick's label: as few digits as its step needs.
fn label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    let s = format!("{v:.decimals$}");
    if s.starts_with("-0") && s.trim_start_matches(['-', '0', '.']).is_empty() {
        s[1..].to_string()
    } else {
        s
    }
}

/// A range padded by 5 % on each side (or by half a unit when it is a point).
fn padded((lo, hi): (f64, f64)) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let pad = if hi > lo {
        (hi - lo) * 0.05
    } else {
        0.5f64.max(lo.abs() * 0.1)
    };
    (lo - pad, hi + pad)
}

/// The rectangle a chart plots into, and the data ranges it maps onto it.
struct Frame {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.0) / (self.x.1 - self.x.0) * self.width
    }

    fn py(&self, y: f64) -> f64 {
        self.top + self.height - (y - self.y.0) / (self.y.1 - self.y.0) * self.height
    }

    /// The frame's box, its ticks with light grid lines, and the axes' descriptions.
    fn axes(&self, svg: &mut String, xdesc: &str, ydesc: &str, grid_lines: bool) {
        let (l, t, w, h) = (self.left, self.top, self.width, self.height);
        let xt = ticks(self.x.0, self.x.1, 8);
        let yt = ticks(self.y.0, self.y.1, 6);
        let step = |v: &[f64]| if v.len() > 1 { v[1] - v[0] } else { 1.0 };
        let (xs, ys) = (step(&xt), step(&yt));
        for &v in &xt {
            let x = self.px(v);
            if grid_lines {
                let _ = write!(svg, "<line x1=\"{x:.1}\" y1=\"{t:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#eee\"/>", t + h);
            }
            let _ = write!(
                svg,
                "<text x=\"{x:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"11\">{}</text>",
                t + h + 15.0,
                label(v, xs)
            );
        }
        for &v in &yt {
            let y = self.py(v);
            if grid_lines {
                let _ = write!(svg, "<line x1=\"{l:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#eee\"/>", l + w);
            }
            let _ = write!(
                svg,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\" font-size=\"11\">{}</text>",
                l - 5.0,
                y + 4.0,
                label(v, ys)
            );
        }
        let _ = write!(
            svg,
            "<rect x=\"{l:.1}\" y=\"{t:.1}\" width=\"{w:.1}\" height=\"{h:.1}\" fill=\"none\" stroke=\"#000\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"12\">{}</text>\
             <text transform=\"translate({:.1} {:.1}) rotate(-90)\" text-anchor=\"middle\" font-size=\"12\">{}</text>",
            l + w / 2.0,
            t + h + 33.0,
            escape(xdesc),
            l - 45.0,
            t + h / 2.0,
            escape(ydesc)
        );
    }
}

/// An SVG document of `width` × `height` with `title` on top, `body` drawn inside.
fn document(width: u32, height: u32, title: &str, body: &str) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {width} {height}\" width=\"{width}\" height=\"{height}\" \
         role=\"img\" aria-label=\"{t}\" font-family=\"sans-serif\"><rect width=\"100%\" height=\"100%\" fill=\"#fff\"/>\
         <text x=\"{:.1}\" y=\"22\" text-anchor=\"middle\" font-size=\"16\">{t}</text>{body}</svg>",
        f64::from(width) / 2.0,
        t = escape(title)
    )
}

/// A scatter plot of `pts`.
pub(super) fn scatter(title: &str, xdesc: &str, ydesc: &str, pts: &[(f64, f64)]) -> String {
    let (width, height) = (760, 520);
    let range = |f: fn(&(f64, f64)) -> f64| {
        pts.iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let frame = Frame {
        left: 70.0,
        top: 40.0,
        width: f64::from(width) - 90.0,
        height: f64::from(height) - 90.0,
        x: padded(range(|p| p.0)),
        y: padded(range(|p| p.1)),
    };
    let mut body = String::new();
    frame.axes(&mut body, xdesc, ydesc, true);
    body.push_str("<g fill=\"#1f77b4\" fill-opacity=\"0.6\">");
    for &(x, y) in pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
        let _ = write!(
            body,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"3\"/>",
            frame.px(x),
            frame.py(y)
        );
    }
    body.push_str("</g>");
    document(width, height, title, &body)
}

/// Mean curves over evaluations with their 95 % bands, one colour per variant, values
/// clipped to `limits` (what the quantity can be).
pub(super) fn band(
    title: &str,
    ydesc: &str,
    curves: &[(&str, &Curve)],
    limits: (f64, f64),
) -> String {
    let (width, height) = (900, 560);
    let clip = |v: f64| v.clamp(limits.0, limits.1);
    let xmax = curves
        .iter()
        .filter_map(|(_, c)| c.evaluations.last())
        .max()
        .copied()
        .unwrap_or(1) as f64;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in curves.iter().flat_map(|(_, c)| &c.values) {
        lo = lo.min(clip(v.lo));
        hi = hi.max(clip(v.hi));
    }
    let frame = Frame {
        left: 70.0,
        top: 40.0,
        width: f64::from(width) - 90.0,
        height: f64::from(height) - 90.0,
        x: (0.0, xmax.max(1.0)),
        y: padded((lo, hi)),
    };
    let mut body = String::new();
    frame.axes(&mut body, "evaluations", ydesc, true);
    for (i, (name, curve)) in curves.iter().enumerate() {
        let colour = VARIANT_COLOURS
            .iter()
            .find(|(n, _)| n == name)
            .map_or("#000", |v| v.1);
        let at = |x: u64, v: f64| format!("{:.1},{:.1}", frame.px(x as f64), frame.py(v));
        let points = || curve.evaluations.iter().zip(&curve.values);
        let upper = points().map(|(&x, v)| at(x, clip(v.hi)));
        let lower: Vec<String> = points().map(|(&x, v)| at(x, clip(v.lo))).collect();
        let outline: Vec<String> = upper.chain(lower.into_iter().rev()).collect();
        let mean: Vec<String> = points().map(|(&x, v)| at(x, v.mean)).collect();
        let _ = write!(
            body,
            "<polygon points=\"{}\" fill=\"{colour}\" fill-opacity=\"0.2\"/>\
             <polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"/>",
            outline.join(" "),
            mean.join(" ")
        );
        let y = frame.top + 18.0 + 18.0 * i as f64;
        let x = frame.left + frame.width - 260.0;
        let _ = write!(
            body,
            "<line x1=\"{x:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{colour}\" stroke-width=\"2\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\">{} (mean, 95% band over runs)</text>",
            x + 20.0,
            x + 26.0,
            y + 4.0,
            escape(name)
        );
    }
    document(width, height, title, &body)
}

/// A value's shade on a light-to-dark blue scale (`t` in 0..=1).
fn blues(t: f64) -> String {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(239, 8),
        mix(243, 48),
        mix(255, 107)
    )
}

/// Maps over the sensor positions of `grid`, two by two: per map a name and one value
/// per position (`None`: none yet, grey), shaded from 0 to the map's largest value.
pub(super) fn sensor_maps(title: &str, grid: &Grid, maps: &[(&str, Vec<Option<f64>>)]) -> String {
    let (panel_w, panel_h) = (480.0, 420.0);
    let cols = 2;
    let rows = maps.len().div_ceil(cols);
    let width = (panel_w * cols as f64) as u32 + 20;
    let height = (panel_h * rows as f64) as u32 + 40;
    let n = grid.sensor_points.max(1);
    let step = if n > 1 {
        grid.sensor_value(1) - grid.sensor_value(0)
    } else {
        1.0
    };
    let lo = grid.sensor_value(0) - step / 2.0;
    let hi = grid.sensor_value(n - 1) + step / 2.0;
    let mut body = String::new();
    for (k, (name, values)) in maps.iter().enumerate() {
        let max = values.iter().flatten().fold(0.0_f64, |a, &b| a.max(b));
        let (col, row) = ((k % cols) as f64, (k / cols) as f64);
        let side = (panel_h - 90.0).min(panel_w - 90.0);
        let frame = Frame {
            left: 10.0 + col * panel_w + 65.0,
            top: 40.0 + row * panel_h + 30.0,
            width: side,
            height: side,
            x: (lo, hi),
            y: (lo, hi),
        };
        let _ = write!(
            body,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"13\">{} (darkest {max:.3})</text>",
            frame.left + side / 2.0,
            frame.top - 10.0,
            escape(name)
        );
        let cell = side / n as f64;
        for i in 0..grid.positions() {
            let p = grid.position(i);
            let fill = match values.get(i).copied().flatten() {
                Some(v) => blues(if max > 0.0 { v / max } else { 0.0 }),
                None => "#e1e1e1".to_string(),
            };
            let _ = write!(
                body,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.2}\" height=\"{:.2}\" fill=\"{fill}\"/>",
                frame.px(p.x - step / 2.0),
                frame.py(p.y + step / 2.0),
                cell,
                cell
            );
        }
        frame.axes(&mut body, "x", "y", false);
    }
    document(width, height, title, &body)
}

#[cfg(test)]
mod tests {
    use super::*;
    use goodbody_common::stats::MeanCi;

    #[test]
    fn ticks_are_round_and_inside_the_range() {
        let labels = |t: Vec<f64>, step: f64| -> Vec<String> {
            t.into_iter().map(|v| label(v, step)).collect()
        };
        assert_eq!(
            labels(ticks(0.0, 1.0, 5), 0.2),
            ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]
        );
        assert_eq!(
            labels(ticks(-0.05, 4.05, 6), 1.0),
            ["0", "1", "2", "3", "4"]
        );
        assert_eq!(ticks(3.0, 3.0, 5), vec![3.0]);
        let t = ticks(12.0, 9_870.0, 8);
        assert!(
            t.windows(2).all(|w| (w[1] - w[0] - 2_000.0).abs() < 1e-9),
            "{t:?}"
        );
        assert_eq!(label(0.4000000000000001, 0.2), "0.4");
        assert_eq!(label(-0.0, 0.5), "0.0");
        assert_eq!(label(2000.0, 1000.0), "2000");
    }

    #[test]
    fn a_scatter_has_one_circle_per_finite_point_inside_its_frame() {
        let pts = [(0.0, 1.0), (0.5, 2.0), (1.0, 3.0), (f64::NAN, 1.0)];
        let s = scatter("a <title>", "x", "y", &pts);
        assert!(s.starts_with("<svg") && s.ends_with("</svg>"));
        assert!(s.contains("a &lt;title&gt;"), "the title escaped");
        assert_eq!(s.matches("<circle").count(), 3);
        for c in s.split("<circle").skip(1) {
            let num = |attr: &str| -> f64 {
                let v = c.split(&format!("{attr}=\"")).nth(1).unwrap();
                v[..v.find('"').unwrap()].parse().unwrap()
            };
            assert!((70.0..=740.0).contains(&num("cx")), "{c}");
            assert!((40.0..=470.0).contains(&num("cy")), "{c}");
        }
        // Nothing to draw is still a frame, never a NaN.
        let empty = scatter("none", "x", "y", &[]);
        assert!(!empty.contains("NaN") && !empty.contains("inf"), "{empty}");
    }

    #[test]
    fn a_band_draws_each_curve_in_its_variant_colour_with_a_legend() {
        let m = |mean: f64| MeanCi {
            mean,
            lo: mean - 0.5,
            hi: mean + 0.5,
            n: 3,
        };
        let c = Curve {
            evaluations: vec![0, 50, 100],
            values: vec![m(0.0), m(1.0), m(4.0)],
        };
        let s = band(
            "solved",
            "environments",
            &[("coopt", &c), ("baseline", &c)],
            (0.0, 4.0),
        );
        assert_eq!(s.matches("<polyline").count(), 2);
        assert!(s.contains("stroke=\"#1f77b4\"") && s.contains("stroke=\"#ff7f0e\""));
        assert!(s.contains("coopt (mean, 95% band over runs)"));
        assert!(!s.contains("NaN"));
    }

    #[test]
    fn a_sensor_map_has_a_cell_per_position_grey_where_unknown() {
        let grid = Grid {
            sensor_points: 3,
            weight_points: 2,
        };
        let mut values = vec![None; grid.positions()];
        values[0] = Some(0.5);
        values[4] = Some(1.0);
        let s = sensor_maps("maps", &grid, &[("M_L", values.clone()), ("M_CI", values)]);
        let cells = s.matches("<rect x=").count() - 2; // the frames' own boxes
        assert_eq!(cells, 2 * grid.positions());
        assert_eq!(
            s.matches("fill=\"#e1e1e1\"").count(),
            2 * (grid.positions() - 2)
        );
        assert!(s.contains("fill=\"#08306b\""), "the largest value darkest");
        assert!(s.contains("M_L (darkest 1.000)"));
    }
}

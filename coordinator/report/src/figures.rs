//! The figures of model.md §7, drawn with plotters as PNG and SVG.

use std::path::Path;

use goodbody_common::sim::{self, Design, Policy, Stop};
use goodbody_common::sweep::Grid;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::document::Report;
use goodbody_common::analysis::{correlation_text, Curve, DesignSummary};

/// Figure size in pixels.
const SIZE: (u32, u32) = (1500, 520);

/// Colours of 0..4 environments solved: red to blue.
pub const SOLVED_COLOURS: [RGBColor; 5] = [
    RGBColor(215, 48, 39),
    RGBColor(252, 141, 89),
    RGBColor(254, 224, 144),
    RGBColor(145, 191, 219),
    RGBColor(69, 117, 180),
];
const ENV_COLOURS: [RGBColor; 4] = [
    RGBColor(228, 26, 28),
    RGBColor(55, 126, 184),
    RGBColor(77, 175, 74),
    RGBColor(152, 78, 163),
];
const VARIANT_COLOURS: [(&str, RGBColor); 3] = [
    ("coopt", RGBColor(31, 119, 180)),
    ("baseline", RGBColor(255, 127, 14)),
    ("coopt_homeostasis", RGBColor(44, 160, 44)),
];

fn fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

fn e<T, E: std::fmt::Debug>(r: Result<T, E>) -> anyhow::Result<T> {
    r.map_err(|err| anyhow::anyhow!("drawing failed: {err:?}"))
}

/// Writes RGB pixels, row by row, as a PNG file: 8-bit RGB, fast compression,
/// adaptive filtering from `Sub` — what the `image` crate's encoder chose when plotters
/// saved through it, so that figures keep their bytes (`coordctl verify` compares them).
fn write_png(path: &Path, (width, height): (u32, u32), pixels: &[u8]) -> anyhow::Result<()> {
    let fail = |e: &dyn std::fmt::Display| anyhow::anyhow!("{}: {e}", path.display());
    let file = std::fs::File::create(path).map_err(|e| fail(&e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    encoder.set_filter(png::FilterType::Sub);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header().map_err(|e| fail(&e))?;
    writer.write_image_data(pixels).map_err(|e| fail(&e))?;
    writer.finish().map_err(|e| fail(&e))
}

/// Draws one figure into `<dir>/<name>.png` and `<dir>/<name>.svg`; evaluates to the
/// two relative file names.
macro_rules! render {
    ($dir:expr, $name:expr, $size:expr, |$root:ident| $body:block) => {{
        fonts();
        let png = $dir.join(format!("{}.png", $name));
        let svg = $dir.join(format!("{}.svg", $name));
        {
            let mut pixels = vec![0u8; $size.0 as usize * $size.1 as usize * 3];
            {
                let $root = BitMapBackend::with_buffer(&mut pixels, $size).into_drawing_area();
                e($root.fill(&WHITE))?;
                $body
                e($root.present())?;
            }
            write_png(&png, $size, &pixels)?;
        }
        {
            let $root = SVGBackend::new(&svg, $size).into_drawing_area();
            e($root.fill(&WHITE))?;
            $body
            e($root.present())?;
        }
        vec![format!("figures/{}.png", $name), format!("figures/{}.svg", $name)]
    }};
}

fn pick_policy(d: &DesignSummary) -> (Policy, u8) {
    let grid = Grid {
        sensor_points: 1,
        weight_points: d.weight_points,
    };
    let (mut best, mut at) = (0u8, (0, 0));
    for i in 0..d.weight_points {
        for j in 0..d.weight_points {
            let o = d.overlap.get(i * d.weight_points + j).copied().unwrap_or(0);
            if o > best {
                best = o;
                at = (i, j);
            }
        }
    }
    (grid.policy(at.0, at.1), best)
}

fn design_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    label: &str,
    d: &DesignSummary,
) -> anyhow::Result<()> {
    let panels = root.split_evenly((1, 3));
    let title = format!(
        "{label}: design {} (M_L = {:.4}, M_CI = {:.4})",
        d.design, d.m_l, d.m_ci
    );
    // Body with its sensor vectors.
    {
        let mut c = e(ChartBuilder::on(&panels[0])
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.7f64..0.7f64, -0.7f64..0.7f64))?;
        e(c.configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .x_desc("body x (m, forward)")
            .y_desc("body y (m)")
            .draw())?;
        e(c.draw_series(std::iter::once(Rectangle::new(
            [(-0.5, -0.5), (0.5, 0.5)],
            BLACK.stroke_width(2),
        ))))?;
        e(c.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.6, 0.0)],
            BLACK.stroke_width(1),
        ))))?;
        for (k, (l, colour)) in [(d.l1, ENV_COLOURS[0]), (d.l2, ENV_COLOURS[1])]
            .into_iter()
            .enumerate()
        {
            e(c.draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (l.x, l.y)],
                colour.stroke_width(3),
            ))))?
            .label(format!("sensor {} at ({}, {})", k + 1, l.x, l.y))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            });
            e(c.draw_series(std::iter::once(Circle::new((l.x, l.y), 6, colour.filled()))))?;
        }
        e(c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerLeft)
            .draw())?;
    }
    // Four trajectories of the best policy on the grid.
    {
        let (policy, solved) = pick_policy(d);
        let design = Design::new(d.l1, d.l2);
        let mut c = e(ChartBuilder::on(&panels[1])
            .caption(
                format!(
                    "w1 = {:.3}, w2 = {:.3}: solves {solved} of 4",
                    policy.w1, policy.w2
                ),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(-5.0f64..5.0f64, -5.0f64..5.0f64))?;
        e(c.configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .x_desc("x (m)")
            .y_desc("y (m)")
            .draw())?;
        for (k, start) in d.params.start_states().into_iter().enumerate() {
            let (_, pts) = sim::trace(&design, &policy, start, &d.params, Stop::Exact);
            let line: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| (p.state.x, p.state.y))
                .take_while(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(x, y)| (x.clamp(-5.0, 5.0), y.clamp(-5.0, 5.0)))
                .collect();
            let colour = ENV_COLOURS[k];
            e(c.draw_series(LineSeries::new(line, colour.stroke_width(2))))?
                .label(format!("environment {}", k + 1))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        e(c.draw_series(std::iter::once(Circle::new((0.0, 0.0), 5, YELLOW.filled()))))?;
        e(c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw())?;
    }
    overlap_panel(
        &panels[2],
        "environments solved per policy (red 0 .. blue 4)",
        d.weight_points,
        &d.overlap,
    )?;
    Ok(())
}

fn overlap_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    weight_points: usize,
    overlap: &[u8],
) -> anyhow::Result<()> {
    let n = weight_points as f64;
    let mut c = e(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(-1.0f64..1.0f64, -1.0f64..1.0f64))?;
    e(c.configure_mesh()
        .disable_mesh()
        .x_desc("w2")
        .y_desc("w1")
        .draw())?;
    let grid = Grid {
        sensor_points: 1,
        weight_points,
    };
    let half = 1.0 / (n - 1.0).max(1.0);
    e(c.draw_series((0..weight_points).flat_map(|i| {
        (0..weight_points).map(move |j| {
            let (w1, w2) = (grid.weight_value(i), grid.weight_value(j));
            let o = overlap.get(i * weight_points + j).copied().unwrap_or(0) as usize;
            Rectangle::new(
                [(w2 - half, w1 - half), (w2 + half, w1 + half)],
                SOLVED_COLOURS[o.min(4)].filled(),
            )
        })
    })))?;
    Ok(())
}

/// Draws one overlap matrix alone, as PNG or SVG by the file's extension.
pub fn overlap_figure(
    path: &Path,
    title: &str,
    weight_points: usize,
    overlap: &[u8],
) -> anyhow::Result<()> {
    fonts();
    let size = (700, 650);
    match path.extension().and_then(|e| e.to_str()) {
        Some("png") => {
            let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
            {
                let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
                e(root.fill(&WHITE))?;
                overlap_panel(&root, title, weight_points, overlap)?;
                e(root.present())?;
            }
            write_png(path, size, &pixels)
        }
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            e(root.fill(&WHITE))?;
            overlap_panel(&root, title, weight_points, overlap)?;
            e(root.present())
        }
        _ => anyhow::bail!("{}: a figure must end in .png or .svg", path.display()),
    }
}

fn scatter<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    xdesc: &str,
    ydesc: &str,
    pts: &[(f64, f64)],
) -> anyhow::Result<()> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        if b > a {
            (b - a) * 0.05
        } else {
            0.5f64.max(a.abs() * 0.1)
        }
    };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let mut c = e(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py)))?;
    e(c.configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .x_desc(xdesc)
        .y_desc(ydesc)
        .draw())?;
    e(c.draw_series(
        pts.iter()
            .map(|&(x, y)| Circle::new((x, y), 3, RGBColor(31, 119, 180).mix(0.6).filled())),
    ))?;
    Ok(())
}

/// A simulation setting as figures and the report name it: `dt 0.05 × 10000 steps`.
pub(crate) fn setting_label(dt: f64, steps: u32) -> String {
    format!("dt {dt} × {steps} steps")
}

/// Mean curves with their bands; values are clipped to `limits` (what the quantity can be).
fn band<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    ydesc: &str,
    curves: &[(&str, &Curve)],
    limits: (f64, f64),
) -> anyhow::Result<()> {
    let clip = |v: f64| v.clamp(limits.0, limits.1);
    let xmax = curves
        .iter()
        .filter_map(|(_, c)| c.evaluations.last())
        .max()
        .copied()
        .unwrap_or(1) as f64;
    let mut ylo = f64::INFINITY;
    let mut yhi = f64::NEG_INFINITY;
    for (_, c) in curves {
        for v in &c.values {
            ylo = ylo.min(clip(v.lo));
            yhi = yhi.max(clip(v.hi));
        }
    }
    if !ylo.is_finite() {
        (ylo, yhi) = (0.0, 1.0);
    }
    let pad = if yhi > ylo { (yhi - ylo) * 0.05 } else { 0.5 };
    let mut c = e(ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..xmax.max(1.0), (ylo - pad)..(yhi + pad)))?;
    e(c.configure_mesh()
        .light_line_style(RGBColor(238, 238, 238))
        .x_desc("evaluations")
        .y_desc(ydesc)
        .draw())?;
    for (name, curve) in curves {
        let colour = VARIANT_COLOURS
            .iter()
            .find(|(n, _)| n == name)
            .map(|v| v.1)
            .unwrap_or(BLACK);
        let mut poly: Vec<(f64, f64)> = curve
            .evaluations
            .iter()
            .zip(&curve.values)
            .map(|(&x, v)| (x as f64, clip(v.hi)))
            .collect();
        poly.extend(
            curve
                .evaluations
                .iter()
                .zip(&curve.values)
                .rev()
                .map(|(&x, v)| (x as f64, clip(v.lo))),
        );
        if poly.len() >= 3 {
            e(c.draw_series(std::iter::once(Polygon::new(
                poly,
                colour.mix(0.2).filled(),
            ))))?;
        }
        let line: Vec<(f64, f64)> = curve
            .evaluations
            .iter()
            .zip(&curve.values)
            .map(|(&x, v)| (x as f64, v.mean))
            .collect();
        e(c.draw_series(LineSeries::new(line, colour.stroke_width(2))))?
            .label(format!("{name} (mean, 95% band over runs)"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
    }
    e(c.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw())?;
    Ok(())
}

/// Draws every figure the report has data for into `dir`; returns their relative paths.
/// A co-optimization section's two figures: environments solved and the DTW trend.
fn coopt_figures(
    dir: &Path,
    c: &goodbody_common::analysis::CooptReport,
    k: usize,
    prefix: &str,
    title: &str,
) -> anyhow::Result<Vec<String>> {
    let mut files = Vec::new();
    let solved: Vec<(&str, &Curve)> = c
        .variants
        .iter()
        .map(|(k, v)| (k.as_str(), &v.solved))
        .collect();
    files.extend(render!(
        dir,
        &format!("{prefix}_solved"),
        (900, 600),
        |root| {
            band(
                &root,
                title,
                "environments solved by the best candidate",
                &solved,
                (0.0, k as f64),
            )?;
        }
    ));
    let dtw: Vec<(&str, &Curve)> = c
        .variants
        .iter()
        .filter(|(_, v)| !v.dtw.values.is_empty())
        .map(|(k, v)| (k.as_str(), &v.dtw))
        .collect();
    if !dtw.is_empty() {
        files.extend(render!(dir, &format!("{prefix}_dtw"), (900, 600), |root| {
            band(
                &root,
                "sensor homeostasis: DTW between environments",
                "mean normalised DTW distance (sensor units)",
                &dtw,
                (0.0, f64::INFINITY),
            )?;
        }));
    }
    Ok(files)
}

pub fn render_all(report: &Report, dir: &Path) -> anyhow::Result<Vec<String>> {
    std::fs::create_dir_all(dir)?;
    let mut files = Vec::new();
    if let Some(s) = &report.sweep {
        let mut designs: Vec<(&str, &str, &DesignSummary)> = Vec::new();
        if let Some(b) = &s.baseline {
            designs.push(("design_baseline", "baseline", b));
        }
        designs.push(("design_best_ml", "best M_L", &s.best_ml));
        designs.push(("design_best_mci", "best M_CI", &s.best_mci));
        for (name, label, d) in designs {
            files.extend(render!(dir, name, SIZE, |root| {
                design_panels(&root, label, d)?;
            }));
        }
        let title = format!(
            "M_L against M_CI over {} designs: {}",
            s.designs,
            correlation_text(s.corr_ml_mci.as_ref())
        );
        files.extend(render!(dir, "ml_vs_mci", (800, 650), |root| {
            scatter(
                &root,
                &title,
                "M_L (fraction of policies solving all 4)",
                "M_CI (g4 / (g1+g2+g3+g4))",
                &s.points,
            )?;
        }));
    }
    for (i, g) in report.general.iter().enumerate() {
        let title = format!(
            "{} sensors, {} environments: M_L against M_CI over {} designs, {}",
            g.sensors,
            g.environments,
            g.designs,
            correlation_text(g.corr_ml_mci.as_ref())
        );
        files.extend(render!(
            dir,
            &format!("general_{}", i + 1),
            (900, 650),
            |root| {
                scatter(
                    &root,
                    &title,
                    &format!("M_L (fraction of policies solving all {})", g.environments),
                    "M_CI (g_K / (g_1+…+g_K))",
                    &g.points,
                )?;
            }
        ));
    }
    for (i, g) in report.general_training.iter().enumerate() {
        for (method, m) in &g.methods {
            let a: Vec<(f64, f64)> = m.points.iter().map(|p| (p.0, p.2)).collect();
            let b: Vec<(f64, f64)> = m.points.iter().map(|p| (p.1, p.2)).collect();
            files.extend(render!(
                dir,
                &format!("general_training_{}_{method}", i + 1),
                (1300, 560),
                |root| {
                    let halves = root.split_evenly((1, 2));
                    scatter(
                        &halves[0],
                        &format!("{method}: M_L, {}", correlation_text(m.ml.as_ref())),
                        "M_L",
                        "mean evaluations to success",
                        &a,
                    )?;
                    scatter(
                        &halves[1],
                        &format!("{method}: M_CI, {}", correlation_text(m.mci.as_ref())),
                        "M_CI",
                        "mean evaluations to success",
                        &b,
                    )?;
                }
            ));
        }
    }
    if let Some(a) = &report.ablation {
        // Each other setting's metric against the first setting's, design by design.
        let first = setting_label(a.settings[0].dt, a.settings[0].steps);
        for (i, st) in a.settings.iter().enumerate().skip(1) {
            let label = setting_label(st.dt, st.steps);
            let ml: Vec<(f64, f64)> = a.rows.iter().map(|r| (r.m_l[0], r.m_l[i])).collect();
            let mci: Vec<(f64, f64)> = a.rows.iter().map(|r| (r.m_ci[0], r.m_ci[i])).collect();
            files.extend(render!(
                dir,
                &format!("ablation_{i}"),
                (1300, 560),
                |root| {
                    let halves = root.split_evenly((1, 2));
                    scatter(
                        &halves[0],
                        &format!("M_L: {}", correlation_text(st.ml_vs_first.as_ref())),
                        &format!("M_L, {first}"),
                        &format!("M_L, {label}"),
                        &ml,
                    )?;
                    scatter(
                        &halves[1],
                        &format!("M_CI: {}", correlation_text(st.mci_vs_first.as_ref())),
                        &format!("M_CI, {first}"),
                        &format!("M_CI, {label}"),
                        &mci,
                    )?;
                }
            ));
        }
    }
    for (method, m) in &report.training {
        let name = format!("training_{method}");
        let a: Vec<(f64, f64)> = m.points.iter().map(|p| (p.0, p.2)).collect();
        let b: Vec<(f64, f64)> = m.points.iter().map(|p| (p.1, p.2)).collect();
        files.extend(render!(dir, &name, (1300, 560), |root| {
            let halves = root.split_evenly((1, 2));
            let ta = format!("{method}: M_L, {}", correlation_text(m.ml.as_ref()));
            let tb = format!("{method}: M_CI, {}", correlation_text(m.mci.as_ref()));
            scatter(&halves[0], &ta, "M_L", "mean evaluations to success", &a)?;
            scatter(&halves[1], &tb, "M_CI", "mean evaluations to success", &b)?;
        }));
    }
    if let Some(c) = &report.coopt {
        files.extend(coopt_figures(
            dir,
            c,
            4,
            "coopt",
            "co-optimization against the fixed baseline body",
        )?);
    }
    for (i, g) in report.general_coopt.iter().enumerate() {
        let title = format!(
            "{} sensors, {} environments: co-optimization against a fixed body",
            g.sensors, g.environments
        );
        files.extend(coopt_figures(
            dir,
            &g.report,
            g.environments,
            &format!("general_coopt_{}", i + 1),
            &title,
        )?);
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::Report;
    use goodbody_common::analysis::SweepReport;

    fn png_size(bytes: &[u8]) -> (u32, u32) {
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR");
        let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        (w, h)
    }

    #[test]
    fn a_design_that_solves_nothing_still_renders_valid_png_and_svg() {
        let d = DesignSummary {
            design: 0,
            l1: goodbody_common::sim::Vec2::new(0.0, 0.0),
            l2: goodbody_common::sim::Vec2::new(0.0, 0.0),
            g: [25, 0, 0, 0, 0],
            m_l: 0.0,
            m_ci: 0.0,
            weight_points: 5,
            overlap: vec![0; 25],
            params: goodbody_common::sim::SimParams {
                steps: 200,
                ..Default::default()
            },
        };
        let report = Report {
            completeness: crate::document::Completeness {
                phases: vec![],
                missing: vec![],
                caveats: vec![],
            },
            run: Default::default(),
            sweep: Some(SweepReport {
                designs: 1,
                derived_by_symmetry: 0,
                baseline: None,
                best_ml: d.clone(),
                best_mci: d,
                corr_ml_mci: None,
                points: vec![(0.0, 0.0)],
            }),
            training: Default::default(),
            coopt: None,
            general: vec![],
            general_training: vec![],
            general_coopt: vec![],
            ablation: None,
            reproduction: crate::reproduction::Reproduction {
                rules: vec![],
                claims: vec![],
            },
            figures: vec![],
            provenance: None,
        };
        let dir = std::env::temp_dir().join(format!("gb-fig-{}", std::process::id()));
        let files = render_all(&report, &dir).unwrap();
        assert!(files.contains(&"figures/design_best_ml.png".to_string()));
        assert!(files.contains(&"figures/ml_vs_mci.svg".to_string()));
        assert_eq!(
            png_size(&std::fs::read(dir.join("design_best_ml.png")).unwrap()),
            SIZE
        );
        assert_eq!(
            png_size(&std::fs::read(dir.join("ml_vs_mci.png")).unwrap()),
            (800, 650)
        );
        let svg = std::fs::read_to_string(dir.join("design_best_ml.svg")).unwrap();
        assert!(
            svg.contains("<svg")
                && svg.contains(&format!("width=\"{}\"", SIZE.0))
                && svg.trim_end().ends_with("</svg>")
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

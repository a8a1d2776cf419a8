//! `report.md`: the report as a document readable on its own.

use std::collections::BTreeMap;
use std::fmt::Write;

use goodbody_common::stats::Correlation;

use super::document::Report;
use goodbody_common::analysis::{p_value, DesignSummary, MethodReport};

fn corr(c: &Option<Correlation>) -> String {
    match c {
        Some(c) => format!("r = {:.4}, {} (n = {})", c.r, p_value(c.p), c.n),
        None => "undefined (too few designs, or constant values)".into(),
    }
}

fn design_row(label: &str, d: &DesignSummary) -> String {
    format!(
        "| {label} | {} | ({}, {}) | ({}, {}) | {:?} | {:.4} | {:.4} |\n",
        d.design, d.l1.x, d.l1.y, d.l2.x, d.l2.y, d.g, d.m_l, d.m_ci
    )
}

fn figure(out: &mut String, r: &Report, name: &str, caption: &str) {
    let png = format!("figures/{name}.png");
    if r.figures.contains(&png) {
        let _ = writeln!(
            out,
            "![{caption}]({png})\n\n*{caption}* ([SVG](figures/{name}.svg))\n"
        );
    }
}

/// One model's sweep of other bodies and worlds.
fn general(s: &mut String, r: &Report, n: usize, g: &super::general::GeneralSweepReport) {
    let _ = writeln!(
        s,
        "## Sweep of other bodies and worlds {n}: {} sensors, {} environments\n",
        g.sensors, g.environments
    );
    let starts: Vec<String> = g
        .starts
        .iter()
        .map(|[x, y, a]| format!("({x:.4}, {y:.4}) heading {a}"))
        .collect();
    let _ = writeln!(
        s,
        "Wiring (sensor→motor, the order of a policy's weights): {}. Environments: {}. dt {} × {} steps; sensor grid {} points per coordinate, weight grid {} points; {} policies per design{}.\n",
        g.wiring.join(", "),
        starts.join("; "),
        g.dt,
        g.steps,
        g.sensor_points,
        g.weight_points,
        g.policies,
        if g.sampled { " (a sample of the weight grid: more than two weights)" } else { " (every pair of the weight grid)" }
    );
    let _ = writeln!(
        s,
        "{} of the grid's {} designs swept; {} of them with a policy solving all {} environments (mean M_L {:.4}). Correlation of M_L and M_CI over them: {}.\n",
        g.designs,
        g.grid_designs,
        g.designs_solving_all,
        g.environments,
        g.mean_ml,
        corr(&g.corr_ml_mci)
    );
    let _ = writeln!(
        s,
        "| | design | sensors | g_0..g_K | M_L | M_CI |\n|---|---|---|---|---|---|"
    );
    for (label, d) in [("best M_L", &g.best_ml), ("best M_CI", &g.best_mci)] {
        let sensors: Vec<String> = d
            .sensors
            .iter()
            .map(|[x, y]| format!("({x}, {y})"))
            .collect();
        let _ = writeln!(
            s,
            "| {label} | {} | {} | {:?} | {:.4} | {:.4} |",
            d.design,
            sensors.join(" "),
            d.g,
            d.m_l,
            d.m_ci
        );
    }
    let total: u64 = g.g_total.iter().sum();
    let shares: Vec<String> = g
        .g_total
        .iter()
        .enumerate()
        .map(|(k, &c)| format!("{k}: {:.2} %", 100.0 * c as f64 / total.max(1) as f64))
        .collect();
    let _ = writeln!(
        s,
        "\nPolicy–design pairs by environments solved: {}.\n",
        shares.join(", ")
    );
    let _ = writeln!(
        s,
        "Cost: {:.3e} Euler steps, {:.1} CPU-seconds ({:.3} per design); every design of this grid at that rate: {:.3} CPU-hours; at the paper's grids ({} designs of 9 points per coordinate, 14,641 policies each, the cost per policy scaled linearly): {:.1} CPU-hours.\n",
        g.euler_steps as f64,
        g.cpu_seconds,
        g.cpu_seconds / g.designs as f64,
        g.projected_cpu_hours,
        81u64.pow(g.sensors as u32),
        g.paper_scale_cpu_hours
    );
    figure(
        s,
        r,
        &format!("general_{n}"),
        &format!(
            "M_L against M_CI, {} sensors and {} environments",
            g.sensors, g.environments
        ),
    );
}

/// The same designs under several simulation settings, side by side.
fn ablation(s: &mut String, r: &Report, a: &super::ablation::AblationReport) {
    use super::figures::setting_label;
    let _ = writeln!(s, "## Simulation settings side by side (model.md §1)\n");
    let _ = writeln!(
        s,
        "The same designs swept under {} settings; the sections above and below use the first. {} designs have results under every setting.\n",
        a.settings.len(),
        a.rows.len()
    );
    let _ = writeln!(
        s,
        "| setting | horizon | designs | Euler steps | baseline g | = paper's | best M_L (design) | best M_CI (design) | same design | M_L vs M_CI | M_L vs first | M_CI vs first |\n|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for st in &a.settings {
        let yes_no = |b: Option<bool>| b.map_or("–", |b| if b { "yes" } else { "no" });
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3e} | {} | {} | {:.4} ({}) | {:.4} ({}) | {} | {} | {} | {} |",
            setting_label(st.dt, st.steps),
            st.horizon,
            st.designs,
            st.euler_steps as f64,
            st.baseline
                .as_ref()
                .map_or("not in the sample".to_string(), |b| format!("{:?}", b.g)),
            yes_no(st.baseline_is_paper),
            st.best_ml.m_l,
            st.best_ml.design,
            st.best_mci.m_ci,
            st.best_mci.design,
            if st.same_best { "yes" } else { "no" },
            corr(&st.corr_ml_mci),
            corr(&st.ml_vs_first),
            corr(&st.mci_vs_first),
        );
    }
    let _ = writeln!(
        s,
        "\nThe paper's best M_L, {}, against each setting's sample:\n",
        super::reproduction::PAPER_BEST_ML
    );
    for st in &a.settings {
        let _ = writeln!(s, "- {}: {}.", setting_label(st.dt, st.steps), st.verdict);
    }
    let _ = writeln!(
        s,
        "\n| design | l1 | l2 | {} | {} |",
        a.settings
            .iter()
            .map(|st| format!("M_L {}", setting_label(st.dt, st.steps)))
            .collect::<Vec<_>>()
            .join(" | "),
        a.settings
            .iter()
            .map(|st| format!("M_CI {}", setting_label(st.dt, st.steps)))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    let _ = writeln!(s, "|---|---|---|{}", "---|".repeat(2 * a.settings.len()));
    for row in &a.rows {
        let f = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.4}"))
                .collect::<Vec<_>>()
                .join(" | ")
        };
        let _ = writeln!(
            s,
            "| {} | ({}, {}) | ({}, {}) | {} | {} |",
            row.design,
            row.l1.x,
            row.l1.y,
            row.l2.x,
            row.l2.y,
            f(&row.m_l),
            f(&row.m_ci)
        );
    }
    s.push('\n');
    for (i, st) in a.settings.iter().enumerate().skip(1) {
        figure(
            s,
            r,
            &format!("ablation_{i}"),
            &format!(
                "M_L and M_CI under {} against {}, design by design",
                setting_label(st.dt, st.steps),
                setting_label(a.settings[0].dt, a.settings[0].steps)
            ),
        );
    }
}

/// A co-optimization section: variants, tests, DTW trends and figures (`{prefix}_solved`,
/// `{prefix}_dtw`) for `k` environments.
fn coopt(
    s: &mut String,
    r: &Report,
    c: &goodbody_common::analysis::CooptReport,
    k: usize,
    prefix: &str,
) {
    let all = if k == 4 {
        "all four".to_string()
    } else {
        format!("all {k}")
    };
    let _ = writeln!(s, "| variant | runs | solved {all} | evaluations to success (mean, 95% CI) |\n|---|---|---|---|");
    for (name, v) in &c.variants {
        let ci = v
            .evals_to_success
            .map(|m| format!("{:.1} [{:.1}, {:.1}]", m.mean, m.lo, m.hi))
            .unwrap_or_default();
        let _ = writeln!(s, "| {name} | {} | {} | {ci} |", v.runs, v.successes);
    }
    match &c.mannwhitney {
        Some(m) => {
            let _ = writeln!(s, "\nTwo-sided Mann–Whitney U test, coopt against baseline: U = {}, {} ({:?} method).\n", m.u, p_value(m.p), m.method);
        }
        None => {
            let _ = writeln!(s, "\nThe Mann–Whitney test needs runs of both variants.\n");
        }
    }
    for (name, m) in &c.homeostasis_tests {
        let _ = writeln!(
            s,
            "Two-sided Mann–Whitney U test, {name}: U = {}, {} ({:?} method).\n",
            m.u,
            p_value(m.p),
            m.method
        );
    }
    for (name, t) in &c.dtw_trend {
        let _ = writeln!(
            s,
            "DTW homeostasis score, {name}: mean {:.5} at the first best candidate, {:.5} at the end; per run, the last score is below the first in {} runs and above in {} (exact sign test {}).\n",
            t.first,
            t.last,
            t.runs_falling,
            t.runs_rising,
            t.sign_test_p.map_or_else(|| "not defined".to_string(), p_value)
        );
    }
    figure(
        s,
        r,
        &format!("{prefix}_solved"),
        "Mean environments solved against evaluations, 95% bands over seeds (the paper's bands divide by the square root of the number of evaluation points instead, about four times too narrow)",
    );
    figure(
        s,
        r,
        &format!("{prefix}_dtw"),
        "Mean DTW score against evaluations, 95% bands over seeds",
    );
}

fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

fn reproduction(s: &mut String, r: &super::reproduction::Reproduction) {
    let _ = writeln!(s, "## Reproduction of the paper's claims\n");
    let _ = writeln!(
        s,
        "| claim | paper | ours | campaign | sample | verdict |\n|---|---|---|---|---|---|"
    );
    for c in &r.claims {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | **{}** |",
            cell(&c.claim),
            cell(&c.paper),
            cell(&c.ours),
            cell(&c.campaign),
            cell(&c.sample),
            c.verdict.name()
        );
    }
    let notes: Vec<_> = r.claims.iter().filter(|c| !c.note.is_empty()).collect();
    if !notes.is_empty() {
        let _ = writeln!(s, "\nNotes:\n");
        for c in notes {
            let _ = writeln!(s, "- *{}* ({}): {}", c.claim, c.verdict.name(), c.note);
        }
    }
    let _ = writeln!(s, "\nVerdicts follow these rules, and nothing else:\n");
    for rule in &r.rules {
        let _ = writeln!(s, "- {rule}");
    }
    s.push('\n');
}

/// Renders the report.
pub fn render(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# goodbody campaign report\n");
    let _ = writeln!(
        s,
        "Every number here is in `report.json`, computed from the stored results alone.\n"
    );
    completeness(&mut s, r);
    sweep(&mut s, r);
    for (i, g) in r.general.iter().enumerate() {
        general(&mut s, r, i + 1, g);
    }
    general_training(&mut s, r);
    if let Some(a) = &r.ablation {
        ablation(&mut s, r, a);
    }
    training(&mut s, r);
    coopts(&mut s, r);
    reproduction(&mut s, &r.reproduction);
    run_statistics(&mut s, r);
    if let Some(p) = &r.provenance {
        provenance(&mut s, p);
    }
    s
}

/// The completeness section: per phase, and what is missing.
fn completeness(s: &mut String, r: &Report) {
    let _ = writeln!(s, "## Completeness\n");
    let _ = writeln!(
        s,
        "| phase | done | failed | pending | running |\n|---|---|---|---|---|"
    );
    for p in &r.completeness.phases {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            p.group, p.done, p.failed, p.pending, p.leased
        );
    }
    if r.completeness.missing.is_empty() && r.completeness.caveats.is_empty() {
        let _ = writeln!(s, "\nThe campaign is complete.\n");
    } else if r.completeness.missing.is_empty() {
        let _ = writeln!(s, "\nNothing is missing from what was read.\n");
    } else {
        let _ = writeln!(s, "\n**Missing:**\n");
        for m in &r.completeness.missing {
            let _ = writeln!(s, "- {m}");
        }
        s.push('\n');
    }

    for c in &r.completeness.caveats {
        let _ = writeln!(s, "*{c}.*\n");
    }
}

/// The paper's sweep: its best designs and the correlation of the metrics.
fn sweep(s: &mut String, r: &Report) {
    let _ = writeln!(s, "## Exhaustive sweep (model.md §2)\n");
    match &r.sweep {
        None => {
            let _ = writeln!(
                s,
                "{}",
                if r.general.is_empty() {
                    "No sweep results yet.\n"
                } else {
                    "No sweep of the paper's model: this campaign's sweep is in the sections of other bodies and worlds.\n"
                }
            );
        }
        Some(sw) => {
            let _ = writeln!(
                s,
                "{} designs: {} swept, {} derived exactly from a symmetric design's sweep (the mirror and half-turn symmetries of model.md §2).\n",
                sw.designs,
                sw.designs - sw.derived_by_symmetry,
                sw.derived_by_symmetry
            );
            let _ = writeln!(
                s,
                "| | design | l1 | l2 | g0..g4 | M_L | M_CI |\n|---|---|---|---|---|---|---|"
            );
            if let Some(b) = &sw.baseline {
                s.push_str(&design_row("baseline", b));
            }
            s.push_str(&design_row("best M_L", &sw.best_ml));
            s.push_str(&design_row("best M_CI", &sw.best_mci));
            let _ = writeln!(
                s,
                "\nCorrelation of M_L and M_CI over all designs: {}.\n",
                corr(&sw.corr_ml_mci)
            );
            figure(
                s,
                r,
                "design_baseline",
                "Baseline body: sensors, four trajectories of its best grid policy, overlap matrix",
            );
            figure(s, r, "design_best_ml", "Best-M_L body");
            figure(s, r, "design_best_mci", "Best-M_CI body");
            figure(s, r, "ml_vs_mci", "M_L against M_CI over all designs");
        }
    }
}

/// One section per model of other bodies and worlds trained.
fn general_training(s: &mut String, r: &Report) {
    for (i, g) in r.general_training.iter().enumerate() {
        let _ = writeln!(
            s,
            "## Training of other bodies and worlds {}: {} sensors, {} environments\n",
            i + 1,
            g.sensors,
            g.environments
        );
        let _ = writeln!(
            s,
            "Wiring {}. Mean evaluations to success over seeds (censored runs at their evaluations), correlated over designs with the same model's sweep metrics.\n",
            g.wiring.join(", ")
        );
        methods(s, &g.methods);
        s.push('\n');
        for m in g.methods.keys() {
            figure(
                s,
                r,
                &format!("general_training_{}_{m}", i + 1),
                &format!("{m}: evaluations to success against M_L and M_CI"),
            );
        }
    }
}

/// The sample efficiency of the paper's training.
fn training(s: &mut String, r: &Report) {
    let _ = writeln!(s, "## Sample efficiency of training (model.md §4)\n");
    if r.training.is_empty() {
        let _ = writeln!(
            s,
            "{}",
            if r.general_training.is_empty() {
                "No training results yet.\n"
            } else {
                "No training of the paper's model: this campaign's training is in the sections of other bodies and worlds.\n"
            }
        );
    } else {
        let _ = writeln!(
            s,
            "Mean evaluations to success over seeds (a run without success counted at its protocol's cap: 500 evaluations under the reference protocol, its evaluations under the prose protocol), correlated over designs with each metric.\n"
        );
        methods(s, &r.training);
        s.push('\n');
        for m in r.training.keys() {
            figure(
                s,
                r,
                &format!("training_{m}"),
                &format!("{m}: evaluations to success against M_L and M_CI"),
            );
        }
    }
}

/// The co-optimization sections, the paper's and each other model's.
fn coopts(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "## Co-optimization against the fixed baseline (model.md §5–6)\n"
    );
    match &r.coopt {
        None => {
            let _ = writeln!(
                s,
                "{}",
                if r.general_coopt.is_empty() {
                    "No co-optimization results yet.\n"
                } else {
                    "No co-optimization of the paper's model: this campaign's is in the sections of other bodies and worlds.\n"
                }
            );
        }
        Some(c) => coopt(s, r, c, 4, "coopt"),
    }
    for (i, g) in r.general_coopt.iter().enumerate() {
        let _ = writeln!(
            s,
            "## Co-optimization of other bodies and worlds {}: {} sensors, {} environments\n",
            i + 1,
            g.sensors,
            g.environments
        );
        let _ = writeln!(s, "Wiring {}; genomes are the body's {} coordinates and the {} weights (the weights only for the baseline).\n", g.wiring.join(", "), 2 * g.sensors, g.wiring.len());
        coopt(
            s,
            r,
            &g.report,
            g.environments,
            &format!("general_coopt_{}", i + 1),
        );
    }
}

/// What the runs cost and lost.
fn run_statistics(s: &mut String, r: &Report) {
    let _ = writeln!(s, "## Run statistics\n");
    let _ = writeln!(
        s,
        "- CPU time of stored results: {:.1} s",
        r.run.cpu_seconds
    );
    let _ = writeln!(
        s,
        "- work lost to expired leases: {:.1} s",
        r.run.wasted_cpu_seconds
    );
    let _ = writeln!(
        s,
        "- preemptions: {}, expired leases: {}, error attempts: {}",
        r.run.preemptions, r.run.expirations, r.run.attempts
    );
}

/// Per method: runs, censored runs, mean evaluations to success and their correlations.
fn methods(s: &mut String, methods: &BTreeMap<String, MethodReport>) {
    let _ = writeln!(s, "| method | runs | censored | designs | mean evals | vs M_L | vs M_CI |\n|---|---|---|---|---|---|---|");
    for (m, t) in methods {
        let _ = writeln!(
            s,
            "| {m} | {} | {} | {} | {:.1} | {} | {} |",
            t.runs,
            t.censored,
            t.designs,
            t.mean_evals_to_success,
            corr(&t.ml),
            corr(&t.mci)
        );
    }
}

/// The start of the one line a rebuilt report cannot repeat (the writer and the date):
/// `coordctl verify` compares every other line.
pub const WRITTEN_BY: &str = "- written by ";

fn provenance(s: &mut String, p: &super::provenance::ReportProvenance) {
    let b = &p.written.build;
    let _ = writeln!(s, "\n## Provenance\n");
    let _ = writeln!(
        s,
        "{WRITTEN_BY}goodbody {} at commit {}{} (Cargo.lock SHA-256 {}, {}) on {}",
        b.version,
        b.commit,
        if b.dirty {
            " with uncommitted changes"
        } else {
            ""
        },
        b.cargo_lock_sha256,
        b.rustc,
        p.written.date
    );
    let _ = writeln!(s, "- engine of every job's kernel: {}\n", p.engine);
    let _ = writeln!(
        s,
        "| source | kind | campaigns | jobs | CPU s | stored | builds | kernel builds | CPUs | hosts |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let list = |c: &[super::provenance::Count]| {
        c.iter()
            .map(|c| {
                let name = if c.name.is_empty() {
                    "(not recorded)"
                } else {
                    &c.name
                };
                format!("{name}: {}", c.jobs)
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    for src in &p.sources {
        let campaigns = src
            .campaigns
            .iter()
            .map(|c| match (&c.file_sha256, c.seed) {
                (Some(h), Some(seed)) => format!(
                    "{} (seed {seed}, file SHA-256 {})",
                    c.name,
                    &h[..h.len().min(16)]
                ),
                _ => c.name.clone(),
            })
            .collect::<Vec<_>>()
            .join("; ");
        let stored = match (&src.first_result, &src.last_result) {
            (Some(a), Some(b)) => format!("{a} to {b}"),
            _ => "not recorded".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {campaigns} | {} | {:.1} | {stored} | {} | {} | {} | {} |",
            src.source,
            src.kind,
            src.jobs,
            src.cpu_seconds,
            list(&src.builds),
            list(&src.isa),
            list(&src.cpus),
            src.hosts
        );
    }
    for src in &p.sources {
        for r in &src.reused {
            let _ = writeln!(
                s,
                "\n{} of {}'s results ({:.1} CPU-seconds when computed) were reused from {} by their jobs' content keys, not computed again.",
                r.jobs, src.source, r.cpu_seconds, r.origin
            );
        }
    }
}

//! `report.md` and `report.html`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nashtrack_core::theory::Theory;

use super::map::nearest_text;
use super::{flags, flags_or_paper, show, sig, write_file, Claim, Options, Report, ReportError};

/// Every figure `reproduce` writes (as `STEM.svg` and `STEM.png`), with its caption.
pub const FIGURES: [(&str, &str); 9] = [
    ("fig1a", "Fig. 1a: first coordinate of every estimate x^i_k (dashed) against x*(t) (solid), printed settings."),
    ("fig1b", "Fig. 1b: second coordinate."),
    ("fig2", "Fig. 2: robots (their own estimates x^i_i, dots), where they should be (x*_i(t), crosses, joined to them by a line: the lag), their trails over the last 2 s, the intruders and the target at t = 0, 3, 7, 10 s, printed settings."),
    ("fig3a", "Fig. 3a: tracking error, with the Theorem 1 bound where its assumptions hold."),
    ("fig3b", "Fig. 3b: DPCA against the no-predictor baseline."),
    ("h_sweep", "Tail-mean error against h (mean over the seeds) with fitted log-log slopes, at the printed step sizes and at ours."),
    ("tau_sweep", "Tail-mean error against tau (mean over the seeds), printed settings and ours."),
    ("map_tail", "Stability map: DPCA's tail error / h^2 over eps x q (the paper's claim: 7), Theorem 1's region outlined, the printed point marked."),
    ("map_bound", "How loose Theorem 1's bound is: tail error / C2 h^2 where the bound applies."),
];

pub(super) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The claims table, in Markdown.
fn claims_table(claims: &[Claim]) -> String {
    let mut s = String::from(
        "| claim | stated | verdict at the printed settings | at our settings | note | command |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    // A `|` inside a cell would end it.
    let cell = |t: &str| t.replace('|', "\\|");
    for c in claims {
        let _ = writeln!(
            s,
            "| {} | {} | **{}** | {} | {} | `{}` |",
            cell(&c.claim),
            cell(&c.stated),
            cell(&c.verdict_text()),
            cell(&c.ours_text().unwrap_or_default()),
            cell(c.note.as_deref().unwrap_or("")),
            cell(&c.printed.command),
        );
    }
    s
}

/// The section a reviewer could send to the paper's authors.
fn for_the_authors(r: &Report, o: &Options, printed: &Theory) -> String {
    let p = &o.printed;
    let seeds = o.seeds.len();
    let level = &r.claims[1];
    let pred = &r.claims[2];
    let mut s = String::from("## For the authors\n\n");
    let _ = writeln!(
        s,
        "**What is printed.** Section 5 runs the robots example (N = {}, ring) with q = {}, alpha = {}, eps = {}, h = {}, tau = {}, and Fig. 3a shows the tracking error settling at 7 h^2 = {}; Fig. 3b shows DPCA below the no-predictor algorithm.\n",
        p.players, p.q, p.alpha, p.eps, p.h, p.tau, sig(7.0 * p.h * p.h, 2)
    );
    let _ = writeln!(
        s,
        "**What comes out.** A faithful implementation at exactly those settings gives a tail-mean error (k >= {}) of {} over {seeds} seeds of the initial estimates, not {}; the no-predictor baseline's error over DPCA's is {}: {}.\n",
        p.ticks / 2,
        level.printed.shown,
        level.stated_short,
        show(&pred.printed.value, 3),
        if pred.printed.holds {
            "DPCA is better, as printed"
        } else {
            "DPCA is not better than no prediction there"
        },
    );
    let why = match (printed.rho_tau(), printed.q_threshold) {
        (Some(rt), Some(th)) => format!(
            "Lemma 3's contraction factor at the printed settings is rho^tau = {}: the error shrinks by {} % per tick, a time constant of {} ticks ({} s), against a {} s run. Theorem 1 needs q > ceil(2 rho^tau / (1 - rho^tau)) = {th}; the printed q = {} is below it, so the theorem promises nothing there. At q = {} the difference x_k - x_(k-q) spans {} s, far longer than a quarter of the intruders' faster period (2 pi 10 s / 4 = {} s), so the prediction extrapolates along a stale direction.",
            sig(rt, 7),
            sig(100.0 * (1.0 - rt), 2),
            sig(1.0 / (1.0 - rt), 3),
            sig(p.h / (1.0 - rt), 3),
            p.ticks as f64 * p.h,
            p.q,
            p.q,
            p.q as f64 * p.h,
            sig(std::f64::consts::TAU * 10.0 / 4.0, 2),
        ),
        _ => "Lemma 3 gives no contraction at the printed settings (rho is undefined), so neither it nor Theorem 1 applies.".into(),
    };
    let _ = writeln!(s, "**Why.** {why}\n");
    let _ = writeln!(
        s,
        "**The nearest settings that give the printed level.** {}\n",
        nearest_text(&r.map)
    );
    let inside = r.map.cells.iter().filter(|c| c.theorem).count();
    let _ = writeln!(
        s,
        "**Where the claim holds.** Of the map's {} cells (eps x q x tau), Theorem 1's assumptions hold in {inside} (outlined in the stability map). At our settings ({}), which satisfy them, the claims come out as the table's last columns say; a level near 7 h^2 there is not evidence for the paper's constant.\n",
        r.map.cells.len(),
        flags(&o.own)
    );
    s
}

/// Writes `report.md` and `report.html`; returns their paths.
pub(super) fn reports(
    dir: &Path,
    r: &Report,
    o: &Options,
    printed: &Theory,
    own: &Theory,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut md = String::new();
    let _ = writeln!(md, "# nashtrack reproduction of Section 5\n");
    let _ = writeln!(
        md,
        "Generated by `nashtrack reproduce`. Printed settings: {}. Our settings: `{}`. Every value is a mean with a 95 % Student-t interval over {} seeds of the initial estimates (seeds {:?}).\n",
        flags_or_paper(&o.printed),
        flags(&o.own),
        o.seeds.len(),
        o.seeds
    );
    let _ = writeln!(md, "## Claims\n\n{}", claims_table(&r.claims));
    md.push_str(&for_the_authors(r, o, printed));
    let _ = writeln!(
        md,
        "## Theory at the printed settings\n\n```text\n{}```\n",
        printed.render()
    );
    let _ = writeln!(
        md,
        "## Theory at our settings\n\n```text\n{}```\n",
        own.render()
    );
    let _ = writeln!(md, "## Figures\n");
    for (stem, caption) in FIGURES {
        let _ = writeln!(md, "![{caption}]({stem}.png)\n\n{caption}\n");
    }
    let md_path = dir.join("report.md");
    write_file(&md_path, &md)?;

    let mut html = String::from("<!doctype html><html><head><meta charset=\"utf-8\"><title>nashtrack reproduction</title><style>body{font-family:sans-serif;max-width:1500px;margin:2em auto;padding:0 1em;line-height:1.4}table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:4px 8px;vertical-align:top}td.no{background:#fde8e8}td.yes{background:#e6f4e6}code,pre{background:#f4f4f4}svg{max-width:100%;height:auto}</style></head><body>");
    let _ = write!(html, "<h1>nashtrack reproduction of Section 5</h1><p>Printed settings: {}. Our settings: <code>{}</code>. Every value is a mean with a 95&nbsp;% interval over {} seeds.</p>", escape(&flags_or_paper(&o.printed)), escape(&flags(&o.own)), o.seeds.len());
    html.push_str("<h2>Claims</h2><table><tr><th>claim</th><th>stated</th><th>verdict at the printed settings</th><th>at our settings</th><th>note</th><th>command</th></tr>");
    for c in &r.claims {
        let class = if c.printed.holds { "yes" } else { "no" };
        let _ = write!(
            html,
            "<tr><td>{}</td><td>{}</td><td class=\"{class}\"><b>{}</b></td><td>{}</td><td>{}</td><td><code>{}</code></td></tr>",
            escape(&c.claim),
            escape(&c.stated),
            escape(&c.verdict_text()),
            escape(&c.ours_text().unwrap_or_default()),
            escape(c.note.as_deref().unwrap_or("")),
            escape(&c.printed.command),
        );
    }
    html.push_str("</table>");
    let authors = for_the_authors(r, o, printed);
    html.push_str("<h2>For the authors</h2>");
    for para in authors.lines().skip(1).filter(|l| !l.trim().is_empty()) {
        let para = escape(para);
        // **bold** lead-ins.
        let para = match para.strip_prefix("**").and_then(|p| p.split_once("**")) {
            Some((lead, rest)) => format!("<b>{lead}</b>{rest}"),
            None => para,
        };
        let _ = write!(html, "<p>{para}</p>");
    }
    let _ = write!(html, "<h2>Theory</h2><h3>Printed settings</h3><pre>{}</pre><h3>Our settings</h3><pre>{}</pre><h2>Figures</h2>", escape(&printed.render()), escape(&own.render()));
    for (stem, caption) in FIGURES {
        let path = dir.join(format!("{stem}.svg"));
        let svg = std::fs::read_to_string(&path).map_err(|e| ReportError::Io(path.clone(), e))?;
        let svg = match svg.find("<svg") {
            Some(i) => &svg[i..],
            None => &svg,
        };
        let _ = write!(
            html,
            "<figure>{svg}<figcaption>{}</figcaption></figure>",
            escape(caption)
        );
    }
    html.push_str("</body></html>\n");
    let html_path = dir.join("report.html");
    write_file(&html_path, &html)?;
    Ok(vec![md_path, html_path])
}

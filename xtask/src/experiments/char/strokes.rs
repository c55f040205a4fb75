//! The stroke-order page: test letters with the drawer's stroke order beside the model's most
//! likely one (plain SVG: each edge coloured and numbered by the move that first draws it, pen
//! lifts dashed grey, the pen-down point marked).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, Result};
use domains_char::Skeleton;

/// One letter of the page.
pub struct Panel<'a> {
    pub title: String,
    pub skeleton: &'a Skeleton,
    /// The drawer's node sequence.
    pub human: &'a [u8],
    /// The model's most likely node sequence, if one was found.
    pub predicted: Option<&'a [u8]>,
}

/// Side of one drawing's square, in pixels.
const SIZE: f64 = 130.0;
/// Panels per row (each panel holds two drawings).
const PER_ROW: usize = 4;

/// Colour of the `k`-th of `n` draws: from blue (first) through green to red (last).
fn colour(k: usize, n: usize) -> String {
    #[allow(clippy::cast_precision_loss, reason = "small counts")]
    let t = if n > 1 {
        k as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let hue = 240.0 * (1.0 - t);
    format!("hsl({hue:.0},80%,42%)")
}

/// Draws `nodes` on `skeleton` into the square at `(x0, y0)`.
fn drawing(svg: &mut String, x0: f64, y0: f64, skeleton: &Skeleton, nodes: &[u8], caption: &str) {
    let to = |p: [f64; 2]| {
        (
            x0 + 10.0 + p[0] * (SIZE - 20.0),
            y0 + 18.0 + (1.0 - p[1]) * (SIZE - 28.0),
        )
    };
    let _ = writeln!(
        svg,
        r##"<rect x="{x0}" y="{y0}" width="{SIZE}" height="{SIZE}" fill="white" stroke="#ddd"/><text x="{}" y="{}" font-size="10" fill="#333">{caption}</text>"##,
        x0 + 4.0,
        y0 + 11.0
    );
    let pos = skeleton.nodes();
    // Faint skeleton underneath, so edges a path never draws would show.
    for &(a, b) in skeleton.edges() {
        let (p, q) = (to(pos[usize::from(a)]), to(pos[usize::from(b)]));
        let _ = writeln!(
            svg,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#eee" stroke-width="5"/>"##,
            p.0, p.1, q.0, q.1
        );
    }
    let mut covered = vec![false; skeleton.edges().len()];
    let draws: usize = nodes
        .windows(2)
        .filter(|w| skeleton.edge_between(w[0], w[1]).is_some())
        .count();
    let mut k = 0;
    for w in nodes.windows(2) {
        let (p, q) = (to(pos[usize::from(w[0])]), to(pos[usize::from(w[1])]));
        if let Some(e) = skeleton.edge_between(w[0], w[1]) {
            let c = colour(k, draws);
            let width = if covered[e] { 1.0 } else { 2.5 };
            let _ = writeln!(
                svg,
                r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{c}" stroke-width="{width}" stroke-linecap="round"/>"#,
                p.0, p.1, q.0, q.1
            );
            if !covered[e] {
                let _ = writeln!(
                    svg,
                    r#"<text x="{:.1}" y="{:.1}" font-size="8" fill="{c}">{}</text>"#,
                    f64::midpoint(p.0, q.0) + 2.0,
                    f64::midpoint(p.1, q.1) - 2.0,
                    k + 1
                );
            }
            covered[e] = true;
            k += 1;
        } else {
            let _ = writeln!(
                svg,
                r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#999" stroke-width="0.8" stroke-dasharray="3,2"/>"##,
                p.0, p.1, q.0, q.1
            );
        }
    }
    if let Some(&first) = nodes.first() {
        let p = to(pos[usize::from(first)]);
        let _ = writeln!(
            svg,
            r#"<circle cx="{:.1}" cy="{:.1}" r="3.5" fill="{}"/>"#,
            p.0,
            p.1,
            colour(0, draws)
        );
    }
}

/// Writes the page to `path`.
pub fn write_page(path: &Path, title: &str, panels: &[Panel<'_>]) -> Result<()> {
    let rows = panels.len().div_ceil(PER_ROW).max(1);
    #[allow(clippy::cast_precision_loss, reason = "small counts")]
    let (width, height) = (
        PER_ROW as f64 * (2.0 * SIZE + 20.0) + 10.0,
        rows as f64 * (SIZE + 30.0) + 60.0,
    );
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif"><rect width="100%" height="100%" fill="#fafafa"/>"##
    );
    let _ = writeln!(
        svg,
        r##"<text x="10" y="20" font-size="14">{title}</text><text x="10" y="38" font-size="10" fill="#555">Each pair: the drawer (left) and the model's most likely order (right). Edges numbered and coloured blue to red in drawing order, retraces thin, pen lifts dashed, dot = pen down.</text>"##
    );
    for (i, p) in panels.iter().enumerate() {
        #[allow(clippy::cast_precision_loss, reason = "small counts")]
        let (x0, y0) = (
            10.0 + (i % PER_ROW) as f64 * (2.0 * SIZE + 20.0),
            50.0 + (i / PER_ROW) as f64 * (SIZE + 30.0),
        );
        let _ = writeln!(
            svg,
            r##"<text x="{x0}" y="{}" font-size="10" fill="#222">{}</text>"##,
            y0 + SIZE + 12.0,
            p.title
        );
        drawing(&mut svg, x0, y0, p.skeleton, p.human, "human");
        match p.predicted {
            Some(nodes) => drawing(&mut svg, x0 + SIZE + 4.0, y0, p.skeleton, nodes, "model"),
            None => {
                let _ = writeln!(
                    svg,
                    r##"<rect x="{}" y="{y0}" width="{SIZE}" height="{SIZE}" fill="white" stroke="#ddd"/><text x="{}" y="{}" font-size="10" fill="#a00">not found within the planner's state limit</text>"##,
                    x0 + SIZE + 4.0,
                    x0 + SIZE + 8.0,
                    y0 + SIZE / 2.0
                );
            }
        }
    }
    svg.push_str("</svg>\n");
    std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))
}

//! The pitch figure: for a few test possessions, the ball path the players took beside the
//! model's most likely possession from the same start (plain SVG; the normalised frame, attack
//! to the right; passes solid, crosses dotted, dribbles dashed, clearances thin, shots red).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, Result};
use domains_soccer::pitch::{LENGTH, PENALTY_DEPTH, PENALTY_HALF_WIDTH, WIDTH};
use domains_soccer::{ActionKind, PitchPoint};

/// One drawn move.
pub struct Move {
    pub kind: ActionKind,
    pub from: PitchPoint,
    pub to: PitchPoint,
}

/// One panel: a possession and the model's prediction from its start.
pub struct Panel {
    pub title: String,
    pub human: Vec<Move>,
    /// `None` if the planner found no path within its budget.
    pub predicted: Option<Vec<Move>>,
    /// Whether the possession (and the prediction) ended without a shot.
    pub human_ends: &'static str,
    pub predicted_ends: &'static str,
}

/// Pixels per metre.
const SCALE: f64 = 4.0;
const MARGIN: f64 = 14.0;

fn to_px(p: PitchPoint, x0: f64, y0: f64) -> (f64, f64) {
    // y is positive on the attacking team's left: up on the page when attacking right.
    (
        x0 + MARGIN + p.x * SCALE,
        y0 + MARGIN + (WIDTH / 2.0 - p.y) * SCALE,
    )
}

fn pitch(svg: &mut String, x0: f64, y0: f64, caption: &str) {
    let (w, h) = (LENGTH * SCALE, WIDTH * SCALE);
    let (px, py) = (x0 + MARGIN, y0 + MARGIN);
    let _ = writeln!(
        svg,
        r##"<rect x="{px}" y="{py}" width="{w}" height="{h}" fill="#f3f8f1" stroke="#8a8"/><line x1="{mx}" y1="{py}" x2="{mx}" y2="{by}" stroke="#8a8"/><text x="{px}" y="{ty}" font-size="11" fill="#333">{caption}</text>"##,
        mx = px + w / 2.0,
        by = py + h,
        ty = y0 + 10.0,
    );
    for goal_end in [0.0, LENGTH] {
        let bx = if goal_end > 0.0 {
            px + (LENGTH - PENALTY_DEPTH) * SCALE
        } else {
            px
        };
        let _ = writeln!(
            svg,
            r##"<rect x="{bx}" y="{by}" width="{bw}" height="{bh}" fill="none" stroke="#8a8"/>"##,
            by = py + (WIDTH / 2.0 - PENALTY_HALF_WIDTH) * SCALE,
            bw = PENALTY_DEPTH * SCALE,
            bh = 2.0 * PENALTY_HALF_WIDTH * SCALE,
        );
    }
}

fn moves(svg: &mut String, x0: f64, y0: f64, path: &[Move], colour: &str) {
    for (k, m) in path.iter().enumerate() {
        let (a, b) = (to_px(m.from, x0, y0), to_px(m.to, x0, y0));
        let (dash, width, stroke) = match m.kind {
            ActionKind::Pass => ("", 2.0, colour),
            ActionKind::Cross => ("2,3", 2.0, colour),
            ActionKind::Dribble => ("7,4", 2.0, colour),
            ActionKind::Clear => ("", 1.0, colour),
            ActionKind::Shot => ("", 2.5, "#d62728"),
        };
        let _ = writeln!(
            svg,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{stroke}" stroke-width="{width}" stroke-dasharray="{dash}"/><circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{stroke}"/><text x="{:.1}" y="{:.1}" font-size="9" fill="#333">{}</text>"##,
            a.0,
            a.1,
            b.0,
            b.1,
            b.0,
            b.1,
            b.0 + 3.0,
            b.1 - 3.0,
            k + 1
        );
    }
    if let Some(first) = path.first() {
        let a = to_px(first.from, x0, y0);
        let _ = writeln!(
            svg,
            r##"<circle cx="{:.1}" cy="{:.1}" r="4" fill="none" stroke="#000"/>"##,
            a.0, a.1
        );
    }
}

/// Writes the page: one row per possession, the players' path left, the prediction right.
pub fn write_page(path: &Path, title: &str, panels: &[Panel]) -> Result<()> {
    let (pw, ph) = (
        LENGTH * SCALE + 2.0 * MARGIN,
        WIDTH * SCALE + 2.0 * MARGIN + 8.0,
    );
    #[allow(clippy::cast_precision_loss, reason = "a handful of panels")]
    let height = 40.0 + ph * panels.len() as f64;
    let width = 2.0 * pw + 20.0;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="10" y="20" font-size="14" fill="#111">{title}</text><text x="10" y="34" font-size="10" fill="#555">attack to the right; solid pass, dotted cross, dashed dribble, thin clearance, red shot; circle = start; numbers = action order</text>"##
    );
    for (i, p) in panels.iter().enumerate() {
        #[allow(clippy::cast_precision_loss, reason = "a handful of panels")]
        let y0 = 40.0 + ph * i as f64;
        pitch(
            &mut svg,
            0.0,
            y0,
            &format!("{} — players ({})", p.title, p.human_ends),
        );
        moves(&mut svg, 0.0, y0, &p.human, "#1f77b4");
        let x1 = pw + 20.0;
        match &p.predicted {
            Some(pred) => {
                pitch(
                    &mut svg,
                    x1,
                    y0,
                    &format!("most likely under the learned costs ({})", p.predicted_ends),
                );
                moves(&mut svg, x1, y0, pred, "#ff7f0e");
            }
            None => pitch(
                &mut svg,
                x1,
                y0,
                "no prediction within the planner's budget",
            ),
        }
    }
    svg.push_str("</svg>\n");
    std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))
}

//! The WAM scene figure: a table-top scene's boxes and end-effector paths (the demonstration,
//! the graph IOC's path, sampled waypoint-LQR trajectories) in two orthographic views, from
//! above (x right, y up) and from the side (x right, z up). Plain SVG.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context as _, Result};
use domains_wam::{BoxShape, Scene};

/// One drawn end-effector path.
pub struct Path3 {
    pub label: String,
    pub color: &'static str,
    pub width: f64,
    pub dashed: bool,
    pub points: Vec<[f64; 3]>,
}

/// One scene panel (both views).
pub struct Panel<'a> {
    pub title: String,
    pub scene: &'a Scene,
    pub paths: Vec<Path3>,
}

/// Pixels per metre and view layout.
const SCALE: f64 = 190.0;
const VIEW_W: f64 = 330.0;
const VIEW_H: f64 = 300.0;
const GAP: f64 = 20.0;

/// Footprint corners of a box seen from above.
fn corners(b: &BoxShape) -> [[f64; 2]; 4] {
    let (s, c) = b.yaw.sin_cos();
    let [hx, hy, _] = b.half_extents;
    [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]
        .map(|[x, y]| [b.center[0] + c * x - s * y, b.center[1] + s * x + c * y])
}

struct View {
    x0: f64,
    y0: f64,
    /// World coordinates at the view's centre (horizontal, vertical).
    cx: f64,
    cy: f64,
}

impl View {
    fn px(&self, h: f64, v: f64) -> (f64, f64) {
        (
            self.x0 + VIEW_W / 2.0 + (h - self.cx) * SCALE,
            self.y0 + VIEW_H / 2.0 - (v - self.cy) * SCALE,
        )
    }
}

fn draw_box(svg: &mut String, b: &BoxShape, view: &View, from_above: bool, fill: &str) {
    if from_above {
        let pts: Vec<String> = corners(b)
            .iter()
            .map(|[x, y]| {
                let (u, v) = view.px(*x, *y);
                format!("{u:.1},{v:.1}")
            })
            .collect();
        let _ = writeln!(
            svg,
            r##"<polygon points="{}" fill="{fill}" fill-opacity="0.55" stroke="#555" stroke-width="0.6"/>"##,
            pts.join(" ")
        );
        return;
    }
    let xs = corners(b).map(|c| c[0]);
    let (lo, hi) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let (u0, v0) = view.px(lo, b.center[2] + b.half_extents[2]);
    let (u1, v1) = view.px(hi, b.center[2] - b.half_extents[2]);
    let _ = writeln!(
        svg,
        r##"<rect x="{u0:.1}" y="{v0:.1}" width="{:.1}" height="{:.1}" fill="{fill}" fill-opacity="0.45" stroke="#555" stroke-width="0.6"/>"##,
        u1 - u0,
        v1 - v0
    );
}

fn polyline(svg: &mut String, view: &View, pts: &[[f64; 3]], vertical: usize, p: &Path3) {
    let coords: Vec<String> = pts
        .iter()
        .map(|q| {
            let (u, v) = view.px(q[0], q[vertical]);
            format!("{u:.1},{v:.1}")
        })
        .collect();
    let dash = if p.dashed {
        r#" stroke-dasharray="4 3""#
    } else {
        ""
    };
    let _ = writeln!(
        svg,
        r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="{}" stroke-opacity="0.85"{dash}/>"#,
        coords.join(" "),
        p.color,
        p.width
    );
}

/// Writes the panels (one row each) to `path`.
pub fn write(path: &Path, caption: &str, panels: &[Panel<'_>]) -> Result<()> {
    let width = 2.0 * VIEW_W + 3.0 * GAP;
    let row = VIEW_H + 60.0;
    let height = 40.0 + row * panels.len() as f64;
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif"><rect width="100%" height="100%" fill="white"/><text x="{GAP}" y="22" font-size="13">{caption}</text>"#
    );
    for (i, panel) in panels.iter().enumerate() {
        let y0 = 40.0 + row * i as f64;
        let scene = panel.scene;
        // Centre both views on the target, a little towards the base (the origin).
        let (cx, cy, cz) = (
            0.5 * scene.target.center[0],
            0.5 * scene.target.center[1],
            scene.table.top() + 0.25,
        );
        let top = View {
            x0: GAP,
            y0: y0 + 20.0,
            cx,
            cy,
        };
        let side = View {
            x0: 2.0 * GAP + VIEW_W,
            y0: y0 + 20.0,
            cx,
            cy: cz,
        };
        let _ = writeln!(
            svg,
            r##"<text x="{GAP}" y="{:.1}" font-size="12">{}</text><text x="{GAP}" y="{:.1}" font-size="10" fill="#666">from above (x right, y up)</text><text x="{:.1}" y="{:.1}" font-size="10" fill="#666">from the side (x right, z up)</text>"##,
            y0 + 8.0,
            panel.title,
            y0 + VIEW_H + 34.0,
            2.0 * GAP + VIEW_W,
            y0 + VIEW_H + 34.0
        );
        for v in [&top, &side] {
            let _ = writeln!(
                svg,
                r##"<rect x="{}" y="{}" width="{VIEW_W}" height="{VIEW_H}" fill="none" stroke="#ccc"/>"##,
                v.x0, v.y0
            );
        }
        // Clip each view to its frame.
        for (k, v) in [&top, &side].iter().enumerate() {
            let _ = writeln!(
                svg,
                r#"<clipPath id="c{i}_{k}"><rect x="{}" y="{}" width="{VIEW_W}" height="{VIEW_H}"/></clipPath>"#,
                v.x0, v.y0
            );
        }
        for (k, (view, vertical)) in [(&top, 1usize), (&side, 2usize)].into_iter().enumerate() {
            let _ = writeln!(svg, r#"<g clip-path="url(#c{i}_{k})">"#);
            let (bx, by) = view.px(0.0, 0.0);
            let _ = writeln!(
                svg,
                r##"<circle cx="{bx:.1}" cy="{by:.1}" r="4" fill="#333"/>"##
            );
            let above = k == 0;
            draw_box(&mut svg, &scene.table, view, above, "#d9cfb8");
            for o in &scene.obstacles {
                draw_box(&mut svg, o, view, above, "#d77a6a");
            }
            draw_box(&mut svg, &scene.target, view, above, "#5aa55a");
            for p in &panel.paths {
                polyline(&mut svg, view, &p.points, vertical, p);
            }
            let _ = writeln!(svg, "</g>");
        }
    }
    // Legend from the first panel.
    if let Some(first) = panels.first() {
        let mut x = GAP;
        let y = height - 8.0;
        let mut seen = std::collections::BTreeSet::new();
        for p in &first.paths {
            if !seen.insert(p.label.clone()) {
                continue;
            }
            let _ = writeln!(
                svg,
                r#"<line x1="{x}" y1="{y}" x2="{:.1}" y2="{y}" stroke="{}" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-size="10">{}</text>"#,
                x + 18.0,
                p.color,
                x + 22.0,
                y + 3.0,
                p.label
            );
            x += 30.0 + 6.0 * p.label.len() as f64;
        }
    }
    svg.push_str("</svg>\n");
    std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))
}

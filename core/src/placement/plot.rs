//! Floor figures in the manner of the reference's Fig. 1 and Fig. 5: top view of the operating table
//! and patient, floor tiles (base candidates) coloured by reachable-target count (blue high, red low),
//! the chosen bases as footprints with their heading, the ports, and the chosen mounts.
//!
//! [`Figure`] is plain data (built by [`super::method::floor_figure`]); [`write_png`] draws it with
//! plotters. Text needs a TrueType font; one is looked for in the usual system places, and without
//! one the figure is drawn without text.

use super::method::{Method, Placement, PlanOptions, Problem};
use super::setup::{decoded, setups};
use super::PlacementError;
use crate::robot::Side;
use nalgebra::Vector2;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::OnceLock;

/// One floor tile: centre, edge, value in [0, 1] (relative reachable-target count).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tile {
    pub x: f64,
    pub y: f64,
    pub size: f64,
    pub value: f64,
}

/// A chosen base: footprint corners, position, heading and a caption.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseMark {
    pub corners: [Vector2<f64>; 4],
    pub position: Vector2<f64>,
    pub yaw: f64,
    pub caption: String,
}

/// A port seen from above.
#[derive(Debug, Clone, PartialEq)]
pub struct PortMark {
    pub position: Vector2<f64>,
    pub caption: String,
    pub endoscope: bool,
}

/// Everything drawn in one figure (world floor coordinates, metres).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Figure {
    pub title: String,
    pub tiles: Vec<Tile>,
    /// Table top outline (floor projection, polygon).
    pub table: Vec<Vector2<f64>>,
    /// Patient solids (floor projections of their bounding boxes).
    pub patient: Vec<[Vector2<f64>; 4]>,
    pub bases: Vec<BaseMark>,
    pub ports: Vec<PortMark>,
    /// Extra lines under the title.
    pub notes: Vec<String>,
}

const FONT_PATHS: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/Library/Fonts/Arial.ttf",
];

/// Whether text can be drawn: a system font was found and registered as "sans-serif" (plotters'
/// ab_glyph backend has no fonts of its own). Shared by every trocar figure.
pub fn fonts() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// The colour scale of every trocar figure: red (low, t = 0) → blue (high, t = 1).
pub fn colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let (r, g, b) = HSLColor(t * 240.0 / 360.0, 0.85, 0.55).rgb();
    RGBColor(r, g, b)
}

fn err<E: std::fmt::Display>(e: E) -> String {
    format!("plot: {e}")
}

/// Draw `fig` to a PNG file.
pub fn write_png(fig: &Figure, path: &Path) -> Result<(), String> {
    let text = fonts();
    // Extent: tiles, table, bases, ports, with a margin; equal scale in x and y.
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    let mut grow = |p: Vector2<f64>| {
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    };
    for t in &fig.tiles {
        grow(Vector2::new(t.x - t.size, t.y - t.size));
        grow(Vector2::new(t.x + t.size, t.y + t.size));
    }
    for p in fig.table.iter().chain(fig.patient.iter().flatten()) {
        grow(*p);
    }
    for b in &fig.bases {
        for c in &b.corners {
            grow(*c);
        }
    }
    for p in &fig.ports {
        grow(p.position);
    }
    if !lo.x.is_finite() {
        lo = Vector2::new(-1.0, -1.0);
        hi = Vector2::new(1.0, 1.0);
    }
    let margin = 0.15;
    lo -= Vector2::repeat(margin);
    hi += Vector2::repeat(margin);
    let span = (hi - lo).max();
    let c = (lo + hi) / 2.0;
    let (lo, hi) = (
        c - Vector2::repeat(span / 2.0),
        c + Vector2::repeat(span / 2.0),
    );
    let px = 900u32;
    let root = BitMapBackend::new(path, (px + 140, px + 90)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(if text { 70 } else { 0 });
    if text {
        top.draw(&Text::new(fig.title.clone(), (12, 8), ("sans-serif", 22)))
            .map_err(err)?;
        for (i, n) in fig.notes.iter().enumerate().take(2) {
            top.draw(&Text::new(
                n.clone(),
                (12, 36 + 16 * i as i32),
                ("sans-serif", 14),
            ))
            .map_err(err)?;
        }
    }
    let (plot, legend) = body.split_horizontally(px + 40);
    let mut chart = ChartBuilder::on(&plot)
        .margin(10)
        .x_label_area_size(if text { 30 } else { 0 })
        .y_label_area_size(if text { 40 } else { 0 })
        .build_cartesian_2d(lo.x..hi.x, lo.y..hi.y)
        .map_err(err)?;
    if text {
        chart
            .configure_mesh()
            .x_desc("world x (m, towards the head)")
            .y_desc("world y (m)")
            .light_line_style(WHITE)
            .draw()
            .map_err(err)?;
    }
    // Tiles.
    chart
        .draw_series(fig.tiles.iter().map(|t| {
            let h = t.size / 2.0;
            Rectangle::new(
                [(t.x - h, t.y - h), (t.x + h, t.y + h)],
                colour(t.value).filled(),
            )
        }))
        .map_err(err)?;
    // Table and patient.
    let poly = |pts: &[Vector2<f64>]| {
        let mut v: Vec<(f64, f64)> = pts.iter().map(|p| (p.x, p.y)).collect();
        if let Some(&f) = v.first() {
            v.push(f);
        }
        v
    };
    chart
        .draw_series(std::iter::once(PathElement::new(
            poly(&fig.table),
            BLACK.stroke_width(3),
        )))
        .map_err(err)?;
    chart
        .draw_series(
            fig.patient
                .iter()
                .map(|r| PathElement::new(poly(r), RGBColor(110, 110, 110).stroke_width(1))),
        )
        .map_err(err)?;
    // Bases: footprint, heading arrow.
    for b in &fig.bases {
        chart
            .draw_series(std::iter::once(Polygon::new(
                poly(&b.corners),
                RGBColor(40, 40, 40).mix(0.25).filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                poly(&b.corners),
                BLACK.stroke_width(2),
            )))
            .map_err(err)?;
        let tip = b.position + Vector2::new(b.yaw.cos(), b.yaw.sin()) * 0.25;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(b.position.x, b.position.y), (tip.x, tip.y)],
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
        if text {
            chart
                .draw_series(std::iter::once(Text::new(
                    b.caption.clone(),
                    (b.position.x - 0.2, b.position.y - 0.05),
                    ("sans-serif", 14),
                )))
                .map_err(err)?;
        }
    }
    // Ports.
    for p in &fig.ports {
        let col = if p.endoscope {
            RGBColor(0, 160, 60)
        } else {
            BLACK
        };
        chart
            .draw_series(std::iter::once(Circle::new(
                (p.position.x, p.position.y),
                5,
                col.filled(),
            )))
            .map_err(err)?;
        if text {
            chart
                .draw_series(std::iter::once(Text::new(
                    p.caption.clone(),
                    (p.position.x + 0.01, p.position.y + 0.01),
                    ("sans-serif", 13),
                )))
                .map_err(err)?;
        }
    }
    // Colour bar.
    let (lw, lh) = legend.dim_in_pixel();
    let (y0, y1) = (30i32, lh as i32 - 60);
    for i in 0..(y1 - y0) {
        let t = 1.0 - i as f64 / (y1 - y0) as f64;
        legend
            .draw(&Rectangle::new(
                [(20, y0 + i), (50, y0 + i + 1)],
                colour(t).filled(),
            ))
            .map_err(err)?;
    }
    if text {
        legend
            .draw(&Text::new("high", (55, y0), ("sans-serif", 14)))
            .map_err(err)?;
        legend
            .draw(&Text::new("low", (55, y1 - 14), ("sans-serif", 14)))
            .map_err(err)?;
        legend
            .draw(&Text::new("reachable", (8, y1 + 10), ("sans-serif", 13)))
            .map_err(err)?;
        legend
            .draw(&Text::new("targets", (8, y1 + 26), ("sans-serif", 13)))
            .map_err(err)?;
    }
    let _ = lw;
    root.present().map_err(err)?;
    Ok(())
}

/// The floor figure of a placement: tiles = the best vote count (Base+Mount votes, best yaw) of each
/// floor cell at the placement's table height, relative to each humanoid's best; the bases, ports,
/// table and patient.
pub fn floor_figure(
    problem: &Problem,
    opts: &PlanOptions,
    placement: &Placement,
    title: &str,
) -> Result<Figure, PlacementError> {
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    let vote_opts = PlanOptions {
        method: Method::BaseMount,
        ..opts.clone()
    };
    let setups = setups(problem, &vote_opts)?;
    let best = decoded(&setups, h0, &vote_opts);
    let h = if placement.table_height.is_finite() {
        placement.table_height
    } else {
        p.table.default_height
    };
    let mut tiles = Vec::new();
    for (s, b) in setups.iter().zip(&best) {
        let g = &s.grid;
        let i = g
            .table_heights
            .iter()
            .enumerate()
            .min_by(|a, b| (a.1 - h).abs().total_cmp(&(b.1 - h).abs()))
            .map_or(0, |x| x.0);
        let mut cell: std::collections::BTreeMap<(u16, u16), u64> = Default::default();
        for (rel, _) in g.rel_bins_for_table(i) {
            if rel >= g.n_rel {
                continue;
            }
            for pl in 0..g.planar_len() {
                let sc = b[g.join(pl, rel)].score;
                if sc > 0 {
                    let [ix, iy, _] = g.planar_cell(pl);
                    let e = cell.entry((ix, iy)).or_insert(0);
                    *e = (*e).max(sc);
                }
            }
        }
        let max = cell.values().copied().max().unwrap_or(1).max(1) as f64;
        for ((ix, iy), v) in cell {
            tiles.push(Tile {
                x: g.x0 + (ix as f64 + 0.5) * g.step,
                y: g.y0 + (iy as f64 + 0.5) * g.step,
                size: g.step,
                value: v as f64 / max,
            });
        }
    }
    let wt = p.world_from_table(h)?;
    let top = p.table.top;
    let table = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(a, b)| {
            let q = wt * nalgebra::Point3::new(a * top.length / 2.0, b * top.width / 2.0, 0.0);
            Vector2::new(q.x, q.y)
        })
        .collect();
    let patient = p
        .patient
        .iter()
        .map(|b| {
            let (mut lo, mut hi) = (
                Vector2::repeat(f64::INFINITY),
                Vector2::repeat(f64::NEG_INFINITY),
            );
            for c in b.solid.aabb_corners() {
                let q = wt * nalgebra::Point3::from(c);
                lo = lo.inf(&Vector2::new(q.x, q.y));
                hi = hi.sup(&Vector2::new(q.x, q.y));
            }
            [lo, Vector2::new(hi.x, lo.y), hi, Vector2::new(lo.x, hi.y)]
        })
        .collect();
    let placed = p.placed(h)?;
    let ports = placed
        .ports
        .iter()
        .map(|port| PortMark {
            position: Vector2::new(port.rcm.x, port.rcm.y),
            caption: format!(
                "{}{}",
                port.id,
                if port.arm == Side::Left { "L" } else { "R" }
            ),
            endoscope: p
                .tools
                .get(&port.tool)
                .is_some_and(super::super::task::tool::Tool::is_passive),
        })
        .collect();
    let bases = placement
        .humanoids
        .iter()
        .zip(&setups)
        .map(|(hp, s)| {
            let fp = s.model.robot.config.footprint;
            let rect = hp.base.footprint_rect(&fp);
            let m = |i: usize| {
                let d = hp.mounts[i].rpy_deg();
                format!("({:.0},{:.0})", d[1], d[2])
            };
            BaseMark {
                corners: rect.corners(),
                position: Vector2::new(hp.base.x, hp.base.y),
                yaw: hp.base.yaw,
                caption: format!("#{} L{} R{}", hp.humanoid, m(0), m(1)),
            }
        })
        .collect();
    Ok(Figure {
        title: title.to_string(),
        tiles,
        table,
        patient,
        bases,
        ports,
        notes: vec![format!(
            "{} — table height {:.3} m; tiles: best Base+Mount vote count per floor cell (blue high, red low); mounts (pitch, yaw) deg",
            placement.method.label(),
            h
        )],
    })
}

//! PNG pictures of a capability map in the manner of the reference's Fig. 3: voxel slices through
//! the shoulder coloured by configuration count (blue high, red low) and by reachable
//! orientations, and reachability per approach direction (aggregated over voxels and rolls) and
//! per roll. Text uses a system TrueType font when one is found; without one the pictures are
//! drawn without captions and axis labels.

use anyhow::{anyhow, Result};
use nalgebra::Vector3;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use trocar::capmap::CapabilityMap;
use trocar::placement::plot::{colour, fonts};

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plot: {e}")
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// White background and, when text can be drawn, a title line; returns the area below it.
fn titled<'a>(root: &Area<'a>, title: &str, text: bool) -> Result<Area<'a>> {
    root.fill(&WHITE).map_err(err)?;
    if !text {
        return Ok(root.clone());
    }
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(err)?;
    Ok(body)
}

/// Log-scaled position of `v` in [1, max].
fn log_t(v: f64, max: f64) -> f64 {
    if max <= 1.0 {
        1.0
    } else {
        (v.max(1.0)).ln() / max.ln()
    }
}

/// One figure of three voxel slices through the shoulder; `value(configurations, orientations)`.
fn slices(
    map: &CapabilityMap,
    title: &str,
    shoulder: Vector3<f64>,
    path: &Path,
    value: &dyn Fn(u32, u32) -> f64,
    log: bool,
) -> Result<()> {
    let g = map.grid();
    let h = g.params.voxel;
    let text = fonts();
    let root = BitMapBackend::new(path, (1500, 620)).into_drawing_area();
    let body = titled(&root, title, text)?;
    let (body, legend) = body.split_horizontally(1400);
    let panels = body.split_evenly((1, 3));
    // (slice axis, plotted axes, names)
    let specs = [
        (2usize, 0usize, 1usize, "x (m)", "y (m)", "z"),
        (1, 0, 2, "x (m)", "z (m)", "y"),
        (0, 1, 2, "y (m)", "z (m)", "x"),
    ];
    let st = stats_max(map, value);
    for (panel, (axis, u, v, un, vn, an)) in panels.iter().zip(specs) {
        let index = (shoulder[axis] / h).floor() as i32;
        let cells = map.slice(axis, index);
        let s = map.stats(None);
        // Equal scales on both axes (square voxels): widen the shorter range about its centre.
        let (pw, ph) = panel.dim_in_pixel();
        let (lw, lh) = if text {
            (48 + 24, 36 + 24 + 30)
        } else {
            (24, 24)
        };
        let (w, hh) = (
            (pw as f64 - lw as f64).max(1.0),
            (ph as f64 - lh as f64).max(1.0),
        );
        let (u0, u1) = (s.extent_min[u] - h, s.extent_max[u] + h);
        let (v0, v1) = (s.extent_min[v] - h, s.extent_max[v] + h);
        let scale = ((u1 - u0) / w).max((v1 - v0) / hh);
        let (uc, vc) = ((u0 + u1) / 2.0, (v0 + v1) / 2.0);
        let (u0, u1) = (uc - scale * w / 2.0, uc + scale * w / 2.0);
        let (v0, v1) = (vc - scale * hh / 2.0, vc + scale * hh / 2.0);
        let mut b = ChartBuilder::on(panel);
        b.margin(12);
        if text {
            b.caption(
                format!("slice {an} = {:.2} m (shoulder)", (index as f64 + 0.5) * h),
                ("sans-serif", 17),
            )
            .x_label_area_size(36)
            .y_label_area_size(48);
        }
        let mut chart = b.build_cartesian_2d(u0..u1, v0..v1).map_err(err)?;
        if text {
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(un)
                .y_desc(vn)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(err)?;
        }
        chart
            .draw_series(cells.iter().map(|(c, conf, ori)| {
                let x = value(*conf, *ori);
                let t = if log { log_t(x, st) } else { x / st.max(1e-12) };
                let (a, bb) = (c[u] as f64 * h, c[v] as f64 * h);
                Rectangle::new([(a, bb), (a + h, bb + h)], colour(t).filled())
            }))
            .map_err(err)?;
        // The shoulder.
        chart
            .draw_series(std::iter::once(Circle::new(
                (shoulder[u], shoulder[v]),
                5,
                BLACK.stroke_width(2),
            )))
            .map_err(err)?;
    }
    colour_bar(
        &legend,
        st,
        if log { "1" } else { "0" },
        if log { "log" } else { "linear" },
        text,
    )?;
    root.present().map_err(err)?;
    Ok(())
}

fn stats_max(map: &CapabilityMap, value: &dyn Fn(u32, u32) -> f64) -> f64 {
    (0..map.reachable_voxel_count())
        .map(|c| value(map.voxel_configurations(c), map.voxel_orientations(c)))
        .fold(1.0, f64::max)
}

/// A colour bar from red (bottom, labelled `bottom`) to blue (`max`), with the scale's name.
fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    max: f64,
    bottom: &str,
    scale: &str,
    text: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (w, hgt) = area.dim_in_pixel();
    let (x0, x1) = (10i32, (w as i32 - 60).max(20));
    let (y0, y1) = (60i32, hgt as i32 - 60);
    let n = 100;
    for i in 0..n {
        let t = i as f64 / (n - 1) as f64;
        let ya = y1 - ((y1 - y0) as f64 * (i + 1) as f64 / n as f64) as i32;
        let yb = y1 - ((y1 - y0) as f64 * i as f64 / n as f64) as i32;
        area.draw(&Rectangle::new(
            [(x0, ya), (x0 + 20.min(x1 - x0), yb)],
            colour(t).filled(),
        ))
        .map_err(|e| anyhow!("plot: {e:?}"))?;
    }
    if text {
        let style = ("sans-serif", 13).into_font();
        let label = |v: f64| {
            if v >= 1000.0 {
                format!("{v:.0e}")
            } else {
                format!("{v:.0}")
            }
        };
        area.draw(&Text::new(label(max), (x0, y0 - 18), style.clone()))
            .map_err(|e| anyhow!("plot: {e:?}"))?;
        area.draw(&Text::new(bottom, (x0, y1 + 4), style.clone()))
            .map_err(|e| anyhow!("plot: {e:?}"))?;
        area.draw(&Text::new(scale, (x0, y1 + 22), style))
            .map_err(|e| anyhow!("plot: {e:?}"))?;
    }
    Ok(())
}

/// Directional reachability (azimuth/elevation of each lattice direction in the base frame,
/// coloured by configurations aggregated over voxels and rolls) and reachability per roll bin.
fn directions(map: &CapabilityMap, title: &str, path: &Path) -> Result<()> {
    let g = map.grid();
    let text = fonts();
    let (conf, _) = map.direction_totals();
    let (roll_conf, _) = map.roll_totals();
    let root = BitMapBackend::new(path, (1500, 620)).into_drawing_area();
    let body = titled(&root, title, text)?;
    let (left, right) = body.split_horizontally(1000);
    let (left, bar) = left.split_horizontally(920);
    // Linear between the least and the most reached direction: every direction of a redundant
    // arm has millions of configurations, so a log scale from 1 would paint them all alike.
    let max = conf.iter().copied().max().unwrap_or(1).max(1) as f64;
    let min = conf.iter().copied().filter(|&c| c > 0).min().unwrap_or(0) as f64;
    let mut b = ChartBuilder::on(&left);
    b.margin(15);
    if text {
        b.caption(
            "configurations per approach direction (E x axis), summed over voxels and rolls",
            ("sans-serif", 17),
        )
        .x_label_area_size(36)
        .y_label_area_size(48);
    }
    let mut chart = b
        .build_cartesian_2d(-180.0..180.0, -90.0..90.0)
        .map_err(err)?;
    if text {
        chart
            .configure_mesh()
            .x_desc("azimuth atan2(y, x) (deg; 0 = forward, 90 = left)")
            .y_desc("elevation (deg; 90 = up)")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    }
    let dirs = g.lattice().directions();
    chart
        .draw_series(dirs.iter().zip(&conf).map(|(d, &c)| {
            let az = d.y.atan2(d.x).to_degrees();
            let el = d.z.clamp(-1.0, 1.0).asin().to_degrees();
            let t = if max > min {
                (c as f64 - min) / (max - min)
            } else {
                1.0
            };
            let style = if c == 0 {
                BLACK.stroke_width(1)
            } else {
                colour(t).filled()
            };
            Circle::new((az, el), 14, style)
        }))
        .map_err(err)?;
    colour_bar(&bar, max, &format!("{min:.1e}"), "linear", text)?;
    let rmax = roll_conf.iter().copied().max().unwrap_or(1).max(1) as f64;
    let mut b = ChartBuilder::on(&right);
    b.margin(15);
    if text {
        b.caption("roll about the approach direction", ("sans-serif", 17))
            .x_label_area_size(36)
            .y_label_area_size(60);
    }
    let rolls = g.params.rolls as usize;
    let w = 360.0 / rolls as f64;
    let mut chart = b
        .build_cartesian_2d(-180.0..180.0, 0.0..rmax * 1.05)
        .map_err(err)?;
    if text {
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("roll (deg)")
            .y_desc("configurations")
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(err)?;
    }
    chart
        .draw_series(roll_conf.iter().enumerate().map(|(r, &c)| {
            let x0 = -180.0 + r as f64 * w;
            Rectangle::new(
                [(x0 + 1.0, 0.0), (x0 + w - 1.0, c as f64)],
                colour(c as f64 / rmax).filled(),
            )
        }))
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Write every picture of `map` into `dir`; returns the files.
pub fn plot_all(
    map: &CapabilityMap,
    robot: &str,
    shoulder: Vector3<f64>,
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    let arm = map.arm();
    let g = map.grid().params;
    let what = format!(
        "{robot} {arm} arm ({} m voxels, {} directions, {} rolls)",
        g.voxel, g.directions, g.rolls
    );
    let a = dir.join(format!("{robot}_{arm}_voxels_configurations.png"));
    slices(
        map,
        &format!("{what}: configurations per voxel (blue high, red low)"),
        shoulder,
        &a,
        &|conf, _| conf as f64,
        true,
    )?;
    let b = dir.join(format!("{robot}_{arm}_voxels_orientations.png"));
    slices(
        map,
        &format!(
            "{what}: reachable orientation bins per voxel (of {})",
            g.directions * g.rolls
        ),
        shoulder,
        &b,
        &|_, ori| ori as f64,
        false,
    )?;
    let c = dir.join(format!("{robot}_{arm}_directions.png"));
    directions(map, &format!("{what}: directional reachability"), &c)?;
    Ok(vec![a, b, c])
}

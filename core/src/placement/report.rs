//! The reproduction report: our results in the layout of the reference's Table II (workspace volume
//! per port, IK-verified reach per port, one row per method and humanoid platform), next to the
//! reference's published numbers, as Markdown and JSON.
//!
//! [`REFERENCE_TABLE_II`] holds the reference's numbers **as data for comparison only** (Zhang et
//! al., Table II, transcribed); nothing computes with them.

use super::evaluate::PortReach;
use super::method::{Method, Placement};
use serde::Serialize;
use std::fmt::Write;

/// One published cell row: (robot, method, procedure, reach % per port; None = blank in the paper).
pub type ReferenceRow = (&'static str, Method, &'static str, &'static [Option<f64>]);

/// Reference Table II, transcribed (percent). Blank cells (no feasible configuration) are None.
pub const REFERENCE_TABLE_II: &[ReferenceRow] = &[
    (
        "g1",
        Method::Heuristic,
        "cholecystectomy",
        &[Some(84.3), Some(80.9), Some(70.2), Some(79.0)],
    ),
    (
        "g1",
        Method::Heuristic,
        "inguinal_hernia",
        &[Some(60.5), Some(61.1), Some(78.1)],
    ),
    (
        "g1",
        Method::Heuristic,
        "sleeve_gastrectomy",
        &[Some(47.3), Some(46.3), Some(52.3), Some(36.0)],
    ),
    (
        "g1",
        Method::Base,
        "cholecystectomy",
        &[Some(88.1), Some(80.4), Some(82.0), Some(85.5)],
    ),
    (
        "g1",
        Method::Base,
        "inguinal_hernia",
        &[Some(78.9), Some(76.9), Some(88.3)],
    ),
    (
        "g1",
        Method::Base,
        "sleeve_gastrectomy",
        &[Some(60.4), Some(58.2), Some(62.6), Some(68.8)],
    ),
    (
        "g1",
        Method::BaseMount,
        "cholecystectomy",
        &[Some(91.2), Some(87.7), Some(90.7), Some(87.6)],
    ),
    (
        "g1",
        Method::BaseMount,
        "inguinal_hernia",
        &[Some(87.3), Some(89.4), Some(94.2)],
    ),
    (
        "g1",
        Method::BaseMount,
        "sleeve_gastrectomy",
        &[Some(69.6), Some(71.7), Some(77.9), Some(67.9)],
    ),
    (
        "h1",
        Method::Heuristic,
        "cholecystectomy",
        &[Some(10.6), Some(1.6), Some(3.5), Some(0.5)],
    ),
    (
        "h1",
        Method::Heuristic,
        "inguinal_hernia",
        &[None, None, Some(2.1)],
    ),
    (
        "h1",
        Method::Heuristic,
        "sleeve_gastrectomy",
        &[Some(0.3), Some(2.5), Some(1.7), Some(1.3)],
    ),
    (
        "h1",
        Method::Base,
        "cholecystectomy",
        &[Some(4.5), Some(3.0), Some(8.2), Some(1.7)],
    ),
    (
        "h1",
        Method::Base,
        "inguinal_hernia",
        &[Some(0.9), Some(3.3), Some(7.8)],
    ),
    (
        "h1",
        Method::Base,
        "sleeve_gastrectomy",
        &[Some(1.2), Some(1.5), Some(1.6), Some(3.1)],
    ),
    (
        "h1",
        Method::BaseMount,
        "cholecystectomy",
        &[Some(5.7), Some(2.9), Some(4.7), Some(1.5)],
    ),
    (
        "h1",
        Method::BaseMount,
        "inguinal_hernia",
        &[Some(2.4), Some(2.9), Some(10.4)],
    ),
    (
        "h1",
        Method::BaseMount,
        "sleeve_gastrectomy",
        &[Some(1.2), Some(2.0), Some(2.1), Some(3.5)],
    ),
    (
        "h1_2",
        Method::Heuristic,
        "cholecystectomy",
        &[Some(70.2), Some(49.3), Some(76.5), Some(49.2)],
    ),
    (
        "h1_2",
        Method::Heuristic,
        "inguinal_hernia",
        &[Some(41.98), Some(60.1), Some(80.9)],
    ),
    (
        "h1_2",
        Method::Heuristic,
        "sleeve_gastrectomy",
        &[Some(64.1), Some(47.3), Some(41.7), Some(56.1)],
    ),
    (
        "h1_2",
        Method::Base,
        "cholecystectomy",
        &[Some(81.6), Some(83.8), Some(88.6), Some(80.4)],
    ),
    (
        "h1_2",
        Method::Base,
        "inguinal_hernia",
        &[Some(79.4), Some(82.4), Some(82.7)],
    ),
    (
        "h1_2",
        Method::Base,
        "sleeve_gastrectomy",
        &[Some(75.3), Some(52.3), Some(49.2), Some(74.0)],
    ),
    (
        "h1_2",
        Method::BaseMount,
        "cholecystectomy",
        &[Some(97.1), Some(91.9), Some(90.4), Some(91.0)],
    ),
    (
        "h1_2",
        Method::BaseMount,
        "inguinal_hernia",
        &[Some(83.9), Some(82.9), Some(86.7)],
    ),
    (
        "h1_2",
        Method::BaseMount,
        "sleeve_gastrectomy",
        &[Some(85.9), Some(75.5), Some(70.7), Some(86.6)],
    ),
];

/// Reference Table II workspace volumes (cm³) per procedure and port.
pub const REFERENCE_VOLUMES: &[(&str, &[f64])] = &[
    ("cholecystectomy", &[532.0, 532.0, 392.0, 532.0]),
    ("inguinal_hernia", &[865.0, 865.0, 874.0]),
    ("sleeve_gastrectomy", &[2290.0, 3009.0, 2290.0, 2495.0]),
];

/// The reference's reach (%) of a cell's port (1-based), if published.
pub fn reference_reach(robot: &str, method: Method, procedure: &str, port: usize) -> Option<f64> {
    REFERENCE_TABLE_II
        .iter()
        .find(|r| r.0 == robot && r.1 == method && r.2 == procedure)
        .and_then(|r| r.3.get(port.checked_sub(1)?).copied().flatten())
}

/// Display names.
pub fn robot_label(robot: &str) -> &str {
    match robot {
        "g1" => "Unitree G1 (Edu)",
        "h1" => "Unitree H1",
        "h1_2" => "Unitree H1-2",
        o => o,
    }
}

pub fn procedure_label(p: &str) -> &str {
    match p {
        "cholecystectomy" => "Cholecystectomy",
        "inguinal_hernia" => "Inguinal Hernia Repair",
        "sleeve_gastrectomy" => "Gastrectomy",
        o => o,
    }
}

/// One (robot, procedure, method) cell of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellResult {
    pub robot: String,
    pub procedure: String,
    pub method: Method,
    pub placement: Placement,
    /// Per port, in port order (empty when infeasible).
    pub reach: Vec<PortReach>,
    pub evaluation_seconds: f64,
}

impl CellResult {
    /// IK-verified reach (%) of port `id`.
    pub fn reach_pct(&self, id: usize) -> Option<f64> {
        self.reach
            .iter()
            .find(|r| r.port == id)
            .map(|r| 100.0 * r.rate)
    }
}

/// A procedure's columns: port ids and workspace volumes (cm³).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcedureColumns {
    pub procedure: String,
    pub ports: Vec<usize>,
    pub volumes_cm3: Vec<f64>,
}

/// What the run was told and how long it took.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunInfo {
    pub quick: bool,
    pub samples: usize,
    pub optimization_samples: usize,
    pub seed: u64,
    pub grid: String,
    pub tolerance: String,
    pub threads: usize,
    pub map_seconds: f64,
    pub total_seconds: f64,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub run: RunInfo,
    pub robots: Vec<String>,
    pub procedures: Vec<ProcedureColumns>,
    pub methods: Vec<Method>,
    pub cells: Vec<CellResult>,
    /// The position-only bound of the worst port per (robot, procedure), on the procedure's own
    /// assignment ([`super::bound`]); empty when not computed.
    pub bounds: Vec<CellBound>,
}

/// The position-only bound of one (robot, procedure).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellBound {
    pub robot: String,
    pub procedure: String,
    /// The bound of the worst port, and its port.
    pub worst: f64,
    pub port: Option<usize>,
    /// Exact over the bound's grid (false: the budget ran out; `worst` is then still an upper bound).
    pub proven: bool,
    pub targets: usize,
    pub seconds: f64,
}

fn pct(v: Option<f64>) -> String {
    v.map_or("--".into(), |x| format!("{x:.1}%"))
}

/// Findings checked on our numbers (the reference's qualitative claims).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Findings {
    /// Ports where Base+Mount ≥ Base, out of the ports where both exist.
    pub base_mount_ge_base: (usize, usize),
    pub base_ge_heuristic: (usize, usize),
    /// Mean reach (%) per robot over every port and the three reference methods.
    pub mean_by_robot: Vec<(String, f64)>,
    /// Mean reach (%) per procedure (G1 and H1-2, the three reference methods).
    pub mean_by_procedure: Vec<(String, f64)>,
    /// Per cell (robot, procedure): which of base-mount / exact reaches more on average.
    pub objective_winner: Vec<(String, String, String, f64, f64)>,
}

impl Report {
    pub fn cell(&self, robot: &str, procedure: &str, method: Method) -> Option<&CellResult> {
        self.cells
            .iter()
            .find(|c| c.robot == robot && c.procedure == procedure && c.method == method)
    }

    fn mean_reach(&self, robot: &str, procedure: &str, method: Method) -> Option<f64> {
        let c = self.cell(robot, procedure, method)?;
        if c.reach.is_empty() {
            return None;
        }
        Some(c.reach.iter().map(|r| 100.0 * r.rate).sum::<f64>() / c.reach.len() as f64)
    }

    pub fn findings(&self) -> Findings {
        let mut bm = (0, 0);
        let mut bh = (0, 0);
        for r in &self.robots {
            for p in &self.procedures {
                for &id in &p.ports {
                    let get = |m| self.cell(r, &p.procedure, m).and_then(|c| c.reach_pct(id));
                    if let (Some(a), Some(b)) = (get(Method::BaseMount), get(Method::Base)) {
                        bm.1 += 1;
                        bm.0 += usize::from(a >= b);
                    }
                    if let (Some(a), Some(b)) = (get(Method::Base), get(Method::Heuristic)) {
                        bh.1 += 1;
                        bh.0 += usize::from(a >= b);
                    }
                }
            }
        }
        let reference_methods = [Method::Heuristic, Method::Base, Method::BaseMount];
        let mean_of = |filter: &dyn Fn(&CellResult) -> bool| {
            let v: Vec<f64> = self
                .cells
                .iter()
                .filter(|c| reference_methods.contains(&c.method) && filter(c))
                .flat_map(|c| c.reach.iter().map(|r| 100.0 * r.rate))
                .collect();
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let mean_by_robot = self
            .robots
            .iter()
            .map(|r| (r.clone(), mean_of(&|c| &c.robot == r)))
            .collect();
        let mean_by_procedure = self
            .procedures
            .iter()
            .map(|p| {
                (
                    p.procedure.clone(),
                    mean_of(&|c| c.procedure == p.procedure && c.robot != "h1"),
                )
            })
            .collect();
        let mut objective_winner = Vec::new();
        for r in &self.robots {
            for p in &self.procedures {
                let a = self.mean_reach(r, &p.procedure, Method::BaseMount);
                let b = self.mean_reach(r, &p.procedure, Method::Exact);
                if let (Some(a), Some(b)) = (a, b) {
                    let w = if (a - b).abs() < 0.05 {
                        "tie"
                    } else if a > b {
                        "votes (base-mount)"
                    } else {
                        "exact"
                    };
                    objective_winner.push((r.clone(), p.procedure.clone(), w.into(), a, b));
                }
            }
        }
        Findings {
            base_mount_ge_base: bm,
            base_ge_heuristic: bh,
            mean_by_robot,
            mean_by_procedure,
            objective_winner,
        }
    }

    /// The header rows of Table II.
    fn header(&self, out: &mut String, with_method: &str) {
        let mut h1 = format!("| Humanoid | {with_method} |");
        let mut h2 = String::from("|---|---|");
        for p in &self.procedures {
            for (k, id) in p.ports.iter().enumerate() {
                if k == 0 {
                    let _ = write!(h1, " {} {id} |", procedure_label(&p.procedure));
                } else {
                    let _ = write!(h1, " {id} |");
                }
                h2.push_str("---|");
            }
        }
        let _ = writeln!(out, "{h1}\n{h2}");
        let mut v = String::from("| | Workspace volume (cm³) |");
        for p in &self.procedures {
            for vol in &p.volumes_cm3 {
                let _ = write!(v, " {vol:.0} |");
            }
        }
        let _ = writeln!(out, "{v}");
    }

    /// Table II in Markdown: our reach, then ours next to the reference's.
    pub fn table_markdown(&self) -> String {
        let mut out = String::new();
        self.header(&mut out, "Method");
        for r in &self.robots {
            for (k, &m) in self.methods.iter().enumerate() {
                let mut line = format!(
                    "| {} | {} |",
                    if k == 0 { robot_label(r) } else { "" },
                    m.label()
                );
                for p in &self.procedures {
                    for &id in &p.ports {
                        let v = self.cell(r, &p.procedure, m).and_then(|c| c.reach_pct(id));
                        let _ = write!(line, " {} |", pct(v));
                    }
                }
                let _ = writeln!(out, "{line}");
            }
        }
        out
    }

    /// Ours next to the reference's, cell by cell ("ours / reference").
    pub fn comparison_markdown(&self) -> String {
        let mut out = String::new();
        self.header(&mut out, "Method (ours / reference)");
        for r in &self.robots {
            for (k, &m) in self.methods.iter().enumerate() {
                if matches!(m, Method::Exact | Method::EveryPort) {
                    continue;
                }
                let mut line = format!(
                    "| {} | {} |",
                    if k == 0 { robot_label(r) } else { "" },
                    m.label()
                );
                for p in &self.procedures {
                    for &id in &p.ports {
                        let v = self.cell(r, &p.procedure, m).and_then(|c| c.reach_pct(id));
                        let refv = reference_reach(r, m, &p.procedure, id);
                        let _ = write!(line, " {} / {} |", pct(v), pct(refv));
                    }
                }
                let _ = writeln!(out, "{line}");
            }
        }
        out
    }

    /// The placements found (bases, table height, mounts, predicted and verified reach).
    pub fn placements_markdown(&self) -> String {
        let mut out = String::from(
            "| Robot | Procedure | Method | Table h (m) | Humanoid: base (x, y, z m; yaw °), mounts L/R (pitch, yaw °) | Ports: predicted → IK-verified | Plan s | Eval s |\n|---|---|---|---|---|---|---|---|\n",
        );
        for c in &self.cells {
            let pl = &c.placement;
            let (h, bases) = if pl.feasible() {
                let b: Vec<String> = pl
                    .humanoids
                    .iter()
                    .map(|h| {
                        let mnt = |i: usize| {
                            let d = h.mounts[i].rpy_deg();
                            format!("({:.0}, {:.0})", d[1], d[2])
                        };
                        format!(
                            "{}: ({:.3}, {:.3}, {:.3}; {:.1}), {} / {}",
                            h.humanoid,
                            h.base.x,
                            h.base.y,
                            h.base.z,
                            h.base.yaw.to_degrees(),
                            mnt(0),
                            mnt(1)
                        )
                    })
                    .collect();
                (format!("{:.3}", pl.table_height), b.join("<br>"))
            } else {
                let reason = match &pl.status {
                    super::method::Status::Infeasible { reason } => reason.clone(),
                    _ => String::new(),
                };
                ("--".into(), format!("no feasible placement: {reason}"))
            };
            let ports: Vec<String> = c
                .reach
                .iter()
                .map(|r| {
                    format!(
                        "{}: {:.1}% → {:.1}%",
                        r.port,
                        100.0 * r.predicted,
                        100.0 * r.rate
                    )
                })
                .collect();
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {:.2} | {:.1} |",
                robot_label(&c.robot),
                procedure_label(&c.procedure),
                c.method.label(),
                h,
                bases,
                ports.join("<br>"),
                pl.seconds,
                c.evaluation_seconds
            );
        }
        out
    }

    /// The findings as Markdown bullets.
    pub fn findings_markdown(&self) -> String {
        let f = self.findings();
        let mut out = String::new();
        let _ = writeln!(
            out,
            "- Base+Mount ≥ Base on {} of {} ports; Base ≥ Heuristic on {} of {} ports (reference: \"consistently outperforms\").",
            f.base_mount_ge_base.0, f.base_mount_ge_base.1, f.base_ge_heuristic.0, f.base_ge_heuristic.1
        );
        let robots: Vec<String> = f
            .mean_by_robot
            .iter()
            .map(|(r, v)| format!("{} {v:.1}%", robot_label(r)))
            .collect();
        let _ = writeln!(
            out,
            "- Mean reach over all ports and the three reference methods: {} (reference: H1 far below G1 and H1-2).",
            robots.join(", ")
        );
        let procs: Vec<String> = f
            .mean_by_procedure
            .iter()
            .map(|(p, v)| format!("{} {v:.1}%", procedure_label(p)))
            .collect();
        let _ = writeln!(
            out,
            "- Mean reach per procedure (G1 and H1-2): {} (reference: sleeve gastrectomy lowest).",
            procs.join(", ")
        );
        if !f.objective_winner.is_empty() {
            let _ = writeln!(
                out,
                "\nWhich objective gives the higher IK-verified reach (mean over the cell's ports):\n\n| Robot | Procedure | Votes (Base+Mount) | Exact objective | Higher |\n|---|---|---|---|---|"
            );
            for (r, p, w, a, b) in &f.objective_winner {
                let _ = writeln!(
                    out,
                    "| {} | {} | {a:.1}% | {b:.1}% | {w} |",
                    robot_label(r),
                    procedure_label(p)
                );
            }
        }
        out
    }

    /// The worst port's IK-verified reach of every (robot, procedure) under each method: a setup
    /// is usable only when every port is reached.
    pub fn worst_port_markdown(&self) -> String {
        let mut out = String::new();
        let mut labels: Vec<&str> = self.methods.iter().map(|m| m.label()).collect();
        if !self.bounds.is_empty() {
            labels.push("position-only bound");
        }
        let _ = writeln!(
            out,
            "| Robot | Procedure | {} |\n|---|---|{}",
            labels.join(" | "),
            "---|".repeat(labels.len())
        );
        for r in &self.robots {
            for p in &self.procedures {
                let cols: Vec<String> = self
                    .methods
                    .iter()
                    .map(|&m| {
                        let worst = self.cell(r, &p.procedure, m).and_then(|c| {
                            c.reach
                                .iter()
                                .min_by(|a, b| a.rate.total_cmp(&b.rate))
                                .map(|w| format!("{:.1}% (port {})", 100.0 * w.rate, w.port))
                        });
                        worst.unwrap_or_else(|| "--".into())
                    })
                    .chain(self.bound_column(r, &p.procedure))
                    .collect();
                let _ = writeln!(
                    out,
                    "| {} | {} | {} |",
                    robot_label(r),
                    procedure_label(&p.procedure),
                    cols.join(" | ")
                );
            }
        }
        out
    }

    /// The bound's cell of the worst-port table (None when no bounds were computed).
    fn bound_column(&self, robot: &str, procedure: &str) -> Option<String> {
        if self.bounds.is_empty() {
            return None;
        }
        let b = self
            .bounds
            .iter()
            .find(|b| b.robot == robot && b.procedure == procedure);
        Some(b.map_or("--".into(), |b| {
            format!(
                "≤ {:.1}%{}{}",
                100.0 * b.worst,
                b.port.map(|p| format!(" (port {p})")).unwrap_or_default(),
                if b.proven { "" } else { ", budget spent" }
            )
        }))
    }

    /// The whole Markdown document.
    pub fn markdown(&self, explanation: &str) -> String {
        let mut out = String::new();
        let r = &self.run;
        let _ = writeln!(
            out,
            "# Reproduction of Table II (Zhang et al., \"Humanoids for Robot-Assisted Surgery\")\n"
        );
        let _ = writeln!(
            out,
            "Generated by `trocar reproduce{}`: {} tool-tip targets per port for the IK-verified reach, {} per port for the optimization (an independent sample), seed {}; base bins {}; IK tolerance {}; {} threads; {:.0} s in all ({:.0} s for the capability maps).\n",
            if r.quick { " --quick" } else { "" },
            r.samples,
            r.optimization_samples,
            r.seed,
            r.grid,
            r.tolerance,
            r.threads,
            r.total_seconds,
            r.map_seconds
        );
        let _ = writeln!(out, "## Our results (IK-verified reach per port)\n");
        out.push_str(&self.table_markdown());
        let _ = writeln!(
            out,
            "\n`--`: no feasible placement (as the reference's blank cells); the reasons are in the placements table below.\n"
        );
        let _ = writeln!(
            out,
            "## Side by side with the reference's Table II (ours / reference)\n\nThe reference's numbers are transcribed from the paper for comparison only.\n"
        );
        out.push_str(&self.comparison_markdown());
        let _ = writeln!(
            out,
            "\n## The worst port of each setup\n\nA setup can be used for surgery only when every port is reached. The position-only bound (`trocar bound`) is what no placement can beat under the stance model: the best worst port over every admissible stance when only the tool base's position must be reached (orientation, self-collision and the other robot ignored; no maps), on its own sample of targets.\n"
        );
        out.push_str(&self.worst_port_markdown());
        let _ = writeln!(out, "\n## Findings\n");
        out.push_str(&self.findings_markdown());
        let _ = writeln!(out, "\n## Why the numbers differ from the reference\n");
        out.push_str(explanation);
        let _ = writeln!(out, "\n## Placements\n");
        out.push_str(&self.placements_markdown());
        out
    }
}

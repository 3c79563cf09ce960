//! `medrob plan`: radiosurgery inverse planning on a scene's `[plan]` (book §6.2–6.3):
//! prints the node set, the LP's rounds and timings, the DVH figures per structure and the
//! conformity indices; writes the plan file (`--out`, what `[treatment] plan` delivers)
//! and a recording (`--record`: the room, the nodes, the beams by weight, dose slices with
//! isodose lines, the DVHs as plots). Exit 0 for a plan that meets every constraint, 1 for
//! one that cannot (the violated groups are listed, and the least-slack plan is still
//! written, marked infeasible) or when nothing can be planned, 2 for bad input.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::answer::{bad_input, say, say_err};
use crate::treatment::evaluate::Evaluation;
use crate::treatment::file::PlanFile;
use crate::treatment::planner::{PlanOutcome, PlanReport, make_plan};

/// `medrob plan` flags.
#[derive(clap::Args)]
pub struct Args {
    /// The scene file (TOML) with a `[plan]`, or `shipped:NAME`.
    scene: PathBuf,
    /// Override a scene value (repeatable), e.g. `--set plan.beams=600`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Write the plan file (JSON).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Write a rerun recording of the plan.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// What `--out` holds: the plan file, the evaluation and the run's figures.
#[derive(serde::Serialize)]
struct Written<'a> {
    #[serde(flatten)]
    file: &'a PlanFile,
    evaluation: &'a Evaluation,
    report: &'a PlanReport,
}

/// Runs `medrob plan`.
pub fn main(a: Args) -> ExitCode {
    let model = match crate::scene::load(&a.scene, &a.set) {
        Ok(m) => m,
        Err(e) => return bad_input(e),
    };
    if model.plan.is_none() {
        return bad_input(format!(
            "{}: has no [plan] table (the robot, the target, the doses and the node sphere): see scenes/lung_plan.toml",
            a.scene.display()
        ));
    }
    let inputs: Vec<(&str, &Path)> = model
        .inputs
        .iter()
        .map(|p| ("the scene's input", p.as_path()))
        .collect();
    let outputs = crate::files::given(&[
        ("--out", a.out.as_deref()),
        ("--record", a.record.as_deref()),
    ]);
    if let Err(m) = crate::files::check_outputs(&inputs, &outputs) {
        return bad_input(m);
    }
    let outcome = match make_plan(&model) {
        Ok(o) => o,
        Err(e) => {
            say_err(&format!("plan failed: {e}"));
            return ExitCode::from(1);
        }
    };
    if let Some(out) = &a.out {
        let text = super::answer::json_text(&Written {
            file: &outcome.file,
            evaluation: &outcome.evaluation,
            report: &outcome.report,
        });
        if let Err(e) = write(out, text.as_bytes()) {
            say_err(&format!("error: {e}"));
            return ExitCode::from(2);
        }
    }
    if let Some(rec) = &a.record
        && let Err(e) = crate::output::record_plan::record(&model, &outcome, rec)
    {
        say_err(&format!("error: {e}"));
        return ExitCode::from(2);
    }
    if a.json {
        say(&super::answer::json_text(&serde_json::json!({
            "report": &outcome.report,
            "evaluation": &outcome.evaluation,
            "class_changes": outcome.file.class_changes,
            "beam_on_s": outcome.file.beam_on_s,
        })));
    } else {
        say(&crate::text::escape_lines(&summary(&model.name, &outcome)));
    }
    if outcome.report.feasible {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let f = crate::files::PendingFile::new(path, ".json");
    std::fs::write(f.path(), bytes)
        .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
    f.commit()
}

/// The text report.
pub fn summary(name: &str, o: &PlanOutcome) -> String {
    let r = &o.report;
    let e = &o.evaluation;
    let mut s = format!("plan: {name}\n");
    s += &format!(
        "nodes: {} of {} candidates (unreachable {}, colliding {}, blocking a line of sight {}, through the couch {}; {} lines of sight kept clear), {:.2} s; {} beam draws redrawn (their exact pose failed)\n",
        r.nodes,
        r.candidates,
        r.rejected.unreachable,
        r.rejected.collides,
        r.rejected.blocks_sight,
        r.rejected.through_couch,
        r.sight_lines,
        r.nodes_s,
        r.redrawn_beams
    );
    s += "constraint points:";
    for (id, n) in &r.points {
        s += &format!(" {id} {n}");
    }
    s += "\n";
    if r.phases > 0 {
        s += &format!(
            "4-D: coefficients averaged over {} breathing phases\n",
            r.phases
        );
    }
    for (k, round) in r.rounds.iter().enumerate() {
        s += &format!(
            "round {}: {} rows, {} beams with weight, {} {:.1} cGy (rows {:.2} s, LP {:.2} s)\n",
            k + 1,
            round.rows,
            round.used_beams,
            if round.feasible {
                "total weight"
            } else {
                "infeasible, slack"
            },
            round.objective_cgy,
            round.rows_s,
            round.lp_s
        );
    }
    s += &format!(
        "beams: {} with weight from {} nodes; route: {} class change(s), {} retreat(s) to the start pose, {} move(s) crossing a line of sight; beam on {:.1} s at {:.0} MU/min\n",
        r.beams_used,
        o.file.nodes.len(),
        o.file.class_changes,
        o.file.nodes.iter().filter(|n| n.via_home).count(),
        o.file.occluding_moves,
        o.file.beam_on_s,
        o.file.mu_per_s * 60.0
    );
    s += &format!(
        "\ndose (grid {} mm, prescription {} cGy)\n  {:<12} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}  {}\n",
        e.grid_mm,
        e.presc_cgy,
        "structure",
        "points",
        "D95",
        "D2",
        "max",
        "mean",
        "V100 %",
        "limit"
    );
    for st in &e.structures {
        let limit = match (st.limit_cgy, st.beyond_limit_pct) {
            (Some(l), Some(b)) => format!(
                "{} {l} cGy: {b:.2} % {}",
                if st.kind == crate::treatment::evaluate::Kind::Target {
                    "min"
                } else {
                    "max"
                },
                if st.kind == crate::treatment::evaluate::Kind::Target {
                    "below"
                } else {
                    "above"
                }
            ),
            _ => String::new(),
        };
        s += &format!(
            "  {:<12} {:>7} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.2}  {}\n",
            st.id, st.points, st.d95_cgy, st.d2_cgy, st.max_cgy, st.mean_cgy, st.v_presc_pct, limit
        );
    }
    let c = &e.conformity;
    s += &format!(
        "conformity: coverage {:.2} %, HI {:.3}, RTOG CI {:.3}, Paddick CN {:.3}, GI {:.2}; the {:.1} % isodose covers the target\n",
        c.coverage_pct,
        c.homogeneity_index,
        c.rtog_ci,
        c.paddick_cn,
        c.gradient_index,
        e.isodose_covering_pct
    );
    s += &format!(
        "time: nodes {:.2} s, rows {:.2} s, LP {:.2} s, evaluation {:.2} s, total {:.2} s\n",
        r.nodes_s, r.rows_s, r.lp_s, r.evaluation_s, r.total_s
    );
    if r.feasible {
        s += "result: FEASIBLE (every constraint holds)\n";
    } else {
        s += "result: INFEASIBLE, the least-slack plan; violated:\n";
        for v in &r.violations {
            s += &format!(
                "  {}: {} point(s), by up to {:.1} cGy\n",
                v.group, v.points, v.worst_cgy
            );
        }
    }
    s
}

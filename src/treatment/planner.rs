//! `medrob plan`'s work (book §6.2.5's loop; spec planning §2.5.5): the regions where the
//! planning CT sees them, the node set, random beams from the nodes (each one's exact pose
//! checked in the room), the LP weights with resampling, the dose evaluated, the route over
//! the nodes used (fewest class changes, TV-19), and the plan file.

use std::cell::RefCell;
use std::time::Instant;

use nalgebra::{Isometry3, Point3};
use rand::{RngExt, SeedableRng};

use crate::model::Model;
use crate::planning::beam::{Beam, Collimator, DepthDose, DoseModel};
use crate::planning::inverse::{Points, Prescription, Round, plan};
use crate::planning::route::{Choice, plan_route};
use crate::planning::weights::{Family, Violation, Weights};
use crate::sources::patient::{Driver, PatientModel, Role};

use super::evaluate::{Evaluation, Regions, evaluate};
use super::file::{FORMAT, PlanBeam, PlanFile, PlanNode};
use super::nodes::{Node, Rejections, RoomProbe, node_set};
use super::regions::{Region, shell_points};
use super::{DoseKind, PlanModel};

/// Dose per monitor unit at a point of coefficient 1 (cGy/MU): the usual calibration.
pub const CGY_PER_MU: f64 = 1.0;
/// The LINAC's output (MU/s): 1000 MU/min, a CyberKnife's.
pub const MU_PER_S: f64 = 1000.0 / 60.0;
/// Weight of the joint distance against a class change on the route (1/rad; spec §2.8).
pub const ROUTE_LAMBDA: f64 = 1e-3;

/// Everything a plan run found.
#[derive(Clone, Debug)]
pub struct PlanOutcome {
    /// The plan file.
    pub file: PlanFile,
    /// The dose evaluated.
    pub evaluation: Evaluation,
    /// The figures of the run.
    pub report: PlanReport,
    /// The beams with weight, and their weights (for the recording).
    pub beams: Vec<(Beam, f64)>,
    /// Every node kept (world mm).
    pub node_sources_mm: Vec<Point3<f64>>,
}

/// The figures of a plan run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlanReport {
    /// Candidate nodes drawn.
    pub candidates: usize,
    /// Nodes kept.
    pub nodes: usize,
    /// Why the others were dropped.
    pub rejected: Rejections,
    /// Beam draws whose exact pose failed in the room (drawn again).
    pub redrawn_beams: usize,
    /// Lines of sight kept clear.
    pub sight_lines: usize,
    /// Constraint points: target, each organ at risk, shell.
    pub points: Vec<(String, usize)>,
    /// Each round of the LP.
    pub rounds: Vec<RoundOut>,
    /// Beams with weight.
    pub beams_used: usize,
    /// Whether every constraint held.
    pub feasible: bool,
    /// Least total weight (feasible) or least slack (cGy).
    pub objective_cgy: f64,
    /// What is violated, per constraint group (infeasible plans).
    pub violations: Vec<ViolationOut>,
    /// Time (s): the node set, the rows, the LP, the evaluation, all.
    pub nodes_s: f64,
    /// Rows over all rounds (s).
    pub rows_s: f64,
    /// LP over all rounds (s).
    pub lp_s: f64,
    /// Evaluation (s).
    pub evaluation_s: f64,
    /// End to end (s).
    pub total_s: f64,
    /// 4-D phases (0 for a static plan).
    pub phases: usize,
}

/// [`Round`] as reported.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RoundOut {
    /// Rows after deduplication.
    pub rows: usize,
    /// Beams with weight.
    pub used_beams: usize,
    /// Every row held.
    pub feasible: bool,
    /// Total weight or slack (cGy).
    pub objective_cgy: f64,
    /// Rows (s).
    pub rows_s: f64,
    /// LP (s).
    pub lp_s: f64,
}

/// A violated constraint group.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ViolationOut {
    /// `target minimum`, `target maximum`, `<organ> maximum`, `shell maximum`.
    pub group: String,
    /// Grid points violated.
    pub points: usize,
    /// Largest violation (cGy).
    pub worst_cgy: f64,
}

impl From<&Round> for RoundOut {
    fn from(r: &Round) -> Self {
        Self {
            rows: r.rows,
            used_beams: r.used_beams,
            feasible: r.feasible,
            objective_cgy: r.objective,
            rows_s: r.rows_s,
            lp_s: r.lp_s,
        }
    }
}

/// Each region's motion over the planning phases: `phase_from_ref[φ]` moves a point where
/// the planning CT saw it to where it is at phase φ (mm), with the phase's time fraction.
struct Motion {
    phases: Vec<(f64, Vec<Isometry3<f64>>)>,
}

impl Motion {
    /// The phases of `plan` for the structures `ids` (index = region slot).
    fn of(patient: &PatientModel, plan: &PlanModel, ids: &[usize]) -> Result<Motion, String> {
        let Some(f) = plan.four_d else {
            return Ok(Motion { phases: Vec::new() });
        };
        let (from, to) = match f.cycle_s {
            Some(c) => c,
            None => match &patient.driver {
                Driver::Generator(b) => {
                    let c = b
                        .cycles()
                        .iter()
                        .find(|c| c.start_s + c.period_s + c.pause_s > plan.reference_s)
                        .or(b.cycles().last())
                        .ok_or("the breathing generator has no cycle to plan over")?;
                    (c.start_s, c.start_s + c.period_s + c.pause_s)
                }
                _ => {
                    return Err("a 4-D plan on a recorded trace needs [plan.four_d] cycle_s".into());
                }
            },
        };
        let mm = |i: usize, t: f64| crate::math::isometry_mm(&patient.world_from_structure(i, t));
        let phases = (0..f.phases)
            .map(|k| {
                let t = from + (to - from) * k as f64 / f.phases as f64;
                let moves = ids
                    .iter()
                    .map(|&i| mm(i, t) * mm(i, plan.reference_s).inverse())
                    .collect();
                (1.0 / f.phases as f64, moves)
            })
            .collect();
        Ok(Motion { phases })
    }
}

/// Plans the scene's `[plan]`: Err with the reason when nothing can be planned (no node
/// reachable, no target point); an infeasible LP is a plan with `feasible = false`.
pub fn make_plan(model: &Model) -> Result<PlanOutcome, String> {
    let start = Instant::now();
    let plan_m = model.plan.as_ref().ok_or("the scene has no [plan]")?;
    let patient = model.patient.as_ref().ok_or("the scene has no [patient]")?;
    let t_ref = plan_m.reference_s;
    let sid = |i: usize| patient.structures[i].id.clone();
    let target = Region::of(patient, plan_m.target, t_ref).ok_or("the target has no volume")?;
    let centre = Point3::from(target.world_from_solid.translation.vector);
    let critical: Vec<Region> = plan_m
        .critical
        .iter()
        .map(|c| {
            Region::of(patient, c.structure, t_ref)
                .ok_or(format!("`{}` has no volume", sid(c.structure)))
        })
        .collect::<Result<_, _>>()?;
    let evaluated: Vec<Region> = plan_m
        .evaluated
        .iter()
        .filter_map(|&i| Region::of(patient, i, t_ref))
        .collect();
    let body: Vec<Region> = patient
        .of_role(Role::Skin)
        .filter_map(|i| Region::of(patient, i, t_ref))
        .collect();
    let h = plan_m.grid_mm;
    let target_pts = target.points(&centre, h);
    if target_pts.is_empty() {
        return Err(format!(
            "the target `{}` holds no point of the {h}-mm grid: use a finer grid_mm",
            sid(plan_m.target)
        ));
    }
    let points = Points {
        shell: match plan_m.shell {
            Some(s) => shell_points(&target, &target_pts, &centre, h, s.gap_mm, s.width_mm),
            None => Vec::new(),
        },
        // An organ at risk is planned without the target's points (OAR minus PTV): the
        // tumour of a lung is inside the lung.
        critical: critical
            .iter()
            .map(|r| {
                let mut pts = r.points(&centre, h);
                pts.retain(|p| !target.contains(p));
                pts
            })
            .collect(),
        target: target_pts,
    };
    let prescription = Prescription {
        target_min_cgy: plan_m.target_min_cgy,
        target_max_cgy: plan_m.target_max_cgy,
        critical_max_cgy: plan_m.critical.iter().map(|c| c.max_cgy).collect(),
        shell_max_cgy: plan_m.shell.map(|s| s.max_cgy),
    };

    // The nodes.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(model.seed ^ 0x706c_616e);
    let probe = RefCell::new(RoomProbe::new(
        model,
        plan_m.robot,
        t_ref,
        plan_m.clearance_mm,
    ));
    let (nodes, rejected) = node_set(
        &mut probe.borrow_mut(),
        &centre,
        plan_m.sad_mm,
        plan_m.cap_min_z,
        plan_m.nodes,
        &mut rng,
    );
    let nodes_s = start.elapsed().as_secs_f64();
    if nodes.is_empty() {
        return Err(format!(
            "no node of the {} drawn is usable (unreachable {}, colliding {}, blocking a line of sight {}, through the couch {}): move the robot's base, change sad_mm or cap_min_z",
            plan_m.nodes,
            rejected.unreachable,
            rejected.collides,
            rejected.blocks_sight,
            rejected.through_couch
        ));
    }

    // Aim points: the target's points at least half the collimator inside it.
    let model_dose = match plan_m.dose {
        DoseKind::Binary => DoseModel::Binary,
        DoseKind::Depth => DoseModel::Depth(DepthDose::default_table()),
        DoseKind::Full => DoseModel::Full {
            depth: DepthDose::default_table(),
            sigma_mm: 1.5,
        },
    };
    let inner = |rho: f64| -> Vec<Point3<f64>> {
        let inside: Vec<Point3<f64>> = points
            .target
            .iter()
            .filter(|p| {
                points
                    .shell
                    .iter()
                    .chain(points.critical.iter().flatten())
                    .all(|q| (*p - q).norm() >= 0.5 * rho)
                    && target.contains(&(*p + (*p - centre).normalize() * 0.5 * rho))
            })
            .copied()
            .collect();
        if inside.is_empty() {
            vec![centre]
        } else {
            inside
        }
    };
    let aims: Vec<Vec<Point3<f64>>> = plan_m.collimators_mm.iter().map(|r| inner(*r)).collect();
    let redrawn = RefCell::new(0usize);
    let mut draw = || -> Beam {
        for _ in 0..1000 {
            let node = &nodes[rng.random_range(0..nodes.len())];
            let c = rng.random_range(0..plan_m.collimators_mm.len());
            let aim = if plan_m.isocentric {
                centre
            } else {
                aims[c][rng.random_range(0..aims[c].len())]
            };
            let beam = Beam {
                source_mm: node.source_mm,
                aim_mm: aim,
                radius_mm: plan_m.collimators_mm[c],
                collimator: plan_m.collimator,
            };
            if aim == centre || exact_reach(&mut probe.borrow_mut(), node, &beam).is_some() {
                return beam;
            }
            *redrawn.borrow_mut() += 1;
        }
        // Every node reaches its own centre-aimed pose.
        Beam {
            source_mm: nodes[0].source_mm,
            aim_mm: centre,
            radius_mm: plan_m.collimators_mm[0],
            collimator: plan_m.collimator,
        }
    };
    let first: Vec<Beam> = (0..plan_m.beams).map(|_| draw()).collect();

    // Coefficients: the beam's factor, depth from the skin for the depth models, averaged
    // over the breathing phases for a 4-D plan.
    let slots: Vec<usize> = std::iter::once(plan_m.target)
        .chain(plan_m.critical.iter().map(|c| c.structure))
        .collect();
    let motion = Motion::of(patient, plan_m, &slots)?;
    let depth_of = |b: &Beam, p: &Point3<f64>| -> f64 {
        if matches!(model_dose, DoseModel::Binary) {
            return 0.0;
        }
        let entry = body
            .iter()
            .filter_map(|r| r.entry(&b.source_mm, p))
            .fold(f64::INFINITY, f64::min);
        if entry.is_finite() {
            ((p - b.source_mm).norm() - entry).max(0.0)
        } else {
            0.0
        }
    };
    let factor = |b: &Beam, p: &Point3<f64>| b.factor(p, &model_dose, depth_of(b, p));
    let slot_of = |f: Family| match f {
        Family::Critical(k) => 1 + k,
        _ => 0,
    };
    let coefficient = |b: &Beam, f: Family, p: &Point3<f64>| -> f64 {
        if motion.phases.is_empty() {
            factor(b, p)
        } else {
            let s = slot_of(f);
            motion
                .phases
                .iter()
                .map(|(w, moves)| w * factor(b, &(moves[s] * p)))
                .sum()
        }
    };
    let result = plan(
        &points,
        &prescription,
        first,
        &coefficient,
        &mut draw,
        plan_m.rounds,
        plan_m.solver,
    )?;
    let (x, feasible, objective, violations) = match &result.weights {
        Weights::Feasible { x } => (x.clone(), true, x.iter().sum::<f64>(), Vec::new()),
        Weights::Infeasible {
            x,
            slack_cgy,
            violations,
        } => (x.clone(), false, *slack_cgy, violations.clone()),
    };
    let top = x.iter().copied().fold(0.0, f64::max);
    let used: Vec<(Beam, f64)> = result
        .beams
        .iter()
        .zip(&x)
        .filter(|(_, w)| **w > 1e-6 * top && **w > 0.0)
        .map(|(b, w)| (*b, *w))
        .collect();

    // The evaluation on the fine grid.
    let t_eval = Instant::now();
    let regions = Regions {
        target: (&target, &patient.structures[plan_m.target].id),
        critical: critical
            .iter()
            .zip(&plan_m.critical)
            .map(|(r, c)| (r, patient.structures[c.structure].id.as_str(), c.max_cgy))
            .collect(),
        evaluated: evaluated
            .iter()
            .zip(&plan_m.evaluated)
            .map(|(r, &i)| (r, patient.structures[i].id.as_str()))
            .collect(),
        body: body.iter().collect(),
    };
    let dose = |f: Family, p: &Point3<f64>| -> f64 {
        used.iter().map(|(b, w)| w * coefficient(b, f, p)).sum()
    };
    let evaluation = evaluate(
        &regions,
        &centre,
        plan_m.eval_grid_mm,
        plan_m.target_min_cgy,
        plan_m.target_min_cgy,
        &dose,
    );
    let evaluation_s = t_eval.elapsed().as_secs_f64();

    // The route over the nodes used: nearest neighbour from the node nearest the robot's
    // start, then the fewest class changes over it.
    let node_of = |b: &Beam| nodes.iter().position(|n| n.source_mm == b.source_mm);
    let mut used_nodes: Vec<usize> = used.iter().filter_map(|(b, _)| node_of(b)).collect();
    used_nodes.sort_unstable();
    used_nodes.dedup();
    let robot = &model.robots[plan_m.robot];
    let start_tool = robot
        .description
        .flange_pose(&robot.initial_q)
        .map(|f| {
            (robot.world_from_base * f * robot.flange_from_tool)
                .translation
                .vector
                * 1e3
        })
        .unwrap_or_default();
    let mut order = Vec::new();
    let mut at = Point3::from(start_tool);
    let mut left = used_nodes.clone();
    while !left.is_empty() {
        let k = (0..left.len())
            .min_by(|&a, &b| {
                (nodes[left[a]].source_mm - at)
                    .norm()
                    .total_cmp(&(nodes[left[b]].source_mm - at).norm())
            })
            .unwrap_or(0);
        let n = left.remove(k);
        at = nodes[n].source_mm;
        order.push(n);
    }
    let choices: Vec<Vec<Choice>> = order
        .iter()
        .map(|&n| {
            nodes[n]
                .reaches
                .iter()
                .map(|r| Choice {
                    class: r.class as u8,
                    q: r.q.clone(),
                })
                .collect()
        })
        .collect();
    // A move is valid directly or by way of the start pose (the retreat a standard path
    // of the site would take, book §6.2.4).
    let route = plan_route(&choices, ROUTE_LAMBDA, |j, a, k, b| {
        probe
            .borrow_mut()
            .move_between(&choices[j][a].q, &choices[k][b].q)
            .is_some()
    })
    .ok_or("no route joins the nodes the plan uses")?;
    let mut plan_nodes = Vec::new();
    let mut beam_on_s = 0.0;
    let mut skipped = Vec::new();
    let mut last_q: Option<Vec<f64>> = None;
    let mut occluding_moves = 0usize;
    let m = |p: &Point3<f64>| [p.x * 1e-3, p.y * 1e-3, p.z * 1e-3];
    for (slot, &n) in order.iter().enumerate() {
        let Some(pick) = route.picks[slot] else {
            skipped.push(n);
            continue;
        };
        let reach = &nodes[n].reaches[pick];
        let (q, via_home) = match &last_q {
            Some(prev) => {
                let mut pr = probe.borrow_mut();
                let q = pr.nearest_turn(prev, &reach.q);
                let via = pr.move_between(prev, &q).unwrap_or(true);
                if !via && pr.blocks_in_transit(prev, &q) {
                    occluding_moves += 1;
                }
                (q, via)
            }
            None => (reach.q.clone(), false),
        };
        last_q = Some(q.clone());
        let beams: Vec<PlanBeam> = used
            .iter()
            .filter(|(b, _)| b.source_mm == nodes[n].source_mm)
            .map(|(b, w)| {
                let mu = w / CGY_PER_MU;
                let dwell_s = mu / MU_PER_S;
                beam_on_s += dwell_s;
                PlanBeam {
                    aim_m: m(&b.aim_mm),
                    radius_mm: b.radius_mm,
                    weight_cgy: *w,
                    mu,
                    dwell_s,
                }
            })
            .collect();
        plan_nodes.push(PlanNode {
            source_m: m(&nodes[n].source_mm),
            class: reach.class,
            roll_deg: reach.roll_rad.to_degrees(),
            q_rad: q,
            via_home,
            beams,
        });
    }
    let lost: Vec<&(Beam, f64)> = used
        .iter()
        .filter(|(b, _)| skipped.iter().any(|&n| nodes[n].source_mm == b.source_mm))
        .collect();
    if !lost.is_empty() {
        return Err(format!(
            "{} node(s) of the plan ({} beams, {:.0} cGy of weight) cannot be reached from the others, directly or by way of the start pose: the route would leave them out",
            skipped.len(),
            lost.len(),
            lost.iter().map(|(_, w)| w).sum::<f64>()
        ));
    }
    let group = |f: Family| match f {
        Family::TargetMin => "target minimum".to_string(),
        Family::TargetMax => "target maximum".to_string(),
        Family::Critical(k) => format!("{} maximum", sid(plan_m.critical[k].structure)),
        Family::Shell => "shell maximum".to_string(),
    };
    let mut pts_out = vec![(sid(plan_m.target), points.target.len())];
    for (c, p) in plan_m.critical.iter().zip(&points.critical) {
        pts_out.push((sid(c.structure), p.len()));
    }
    pts_out.push(("shell".into(), points.shell.len()));
    let report = PlanReport {
        candidates: plan_m.nodes,
        nodes: nodes.len(),
        rejected,
        redrawn_beams: *redrawn.borrow(),
        sight_lines: probe.borrow().sights(),
        points: pts_out,
        rounds: result.rounds.iter().map(RoundOut::from).collect(),
        beams_used: used.len(),
        feasible,
        objective_cgy: objective,
        violations: violations
            .iter()
            .map(|v: &Violation| ViolationOut {
                group: group(v.family),
                points: v.points,
                worst_cgy: v.worst_cgy,
            })
            .collect(),
        nodes_s,
        rows_s: result.rounds.iter().map(|r| r.rows_s).sum(),
        lp_s: result.rounds.iter().map(|r| r.lp_s).sum(),
        evaluation_s,
        total_s: start.elapsed().as_secs_f64(),
        phases: motion.phases.len(),
    };
    let file = PlanFile {
        medrob_plan: FORMAT,
        scene: model.name.clone(),
        robot: robot.id.clone(),
        target: sid(plan_m.target),
        target_centre_m: m(&centre),
        reference_s: t_ref,
        four_d: plan_m.four_d.is_some(),
        feasible,
        presc_cgy: plan_m.target_min_cgy,
        cgy_per_mu: CGY_PER_MU,
        mu_per_s: MU_PER_S,
        collimator: match plan_m.collimator {
            Collimator::Cone => "cone",
            Collimator::Cylinder => "cylinder",
        }
        .into(),
        dose_model: match plan_m.dose {
            DoseKind::Binary => "binary",
            DoseKind::Depth => "depth",
            DoseKind::Full => "full",
        }
        .into(),
        nodes: plan_nodes,
        class_changes: route.changes,
        occluding_moves,
        beam_on_s,
    };
    Ok(PlanOutcome {
        file,
        evaluation,
        report,
        beams: used,
        node_sources_mm: nodes.iter().map(|n| n.source_mm).collect(),
    })
}

/// A configuration of `node` for `beam`'s exact pose (aimed at its own aim point), in one of
/// the node's classes at its roll, that is clear in the room.
fn exact_reach(probe: &mut RoomProbe<'_>, node: &Node, beam: &Beam) -> Option<(usize, Vec<f64>)> {
    node.reaches.iter().find_map(|r| {
        let (found, _) = probe.reaches(&beam.source_mm, &beam.aim_mm, &[r.roll_rad], Some(r.class));
        found.into_iter().next().map(|x| (x.class, x.q))
    })
}

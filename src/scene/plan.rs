//! `[plan]` → [`PlanModel`]: the robot, the target and the organs at risk named, the doses
//! and grids within bounds, and the work a plan asks for bounded before anything runs.

use crate::planning::beam::Collimator;
use crate::planning::weights::Solver;
use crate::room::robot::RobotModel;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::{CollimatorSpec, DoseModelSpec, PlacementSpec, PlanSection, SolverSpec};
use crate::sources::patient::{Driver, PatientModel, Role};
use crate::treatment::{Critical, DoseKind, FourD, PlanModel, Shell};

/// The most dose a bound may name (cGy): 1000 Gy is far beyond any treatment.
const MAX_CGY: f64 = 1e5;
/// The most constraint or evaluation points of one structure the grid may give.
pub const MAX_POINTS: f64 = 2e7;

/// Compiles `[plan]`; None (with problems) when it does not hold.
pub(super) fn compile_plan(
    c: &mut Checker,
    plan: Option<&PlanSection>,
    robots: &[RobotModel],
    patient: Option<&PatientModel>,
    rejected: &[String],
) -> Option<PlanModel> {
    let p = plan?;
    let at = KeyPath::root().key("plan");
    let before = c.problems.len();
    let robot = robots.iter().position(|r| r.id == p.robot);
    match robot {
        Some(i) => {
            let ok = robots[i]
                .description
                .analytic
                .is_some_and(|a| a.kind.is_arm());
            if !ok {
                c.problems.push(Problem::at(
                    at.key("robot"),
                    format!("\"{}\"", p.robot),
                    "has no closed-form arm model (<medrob_kinematics> elbow6 or lbr7): a node's reachability is its IK",
                ));
            }
        }
        None if rejected.contains(&p.robot) => {}
        None => c.problems.push(Problem::at(
            at.key("robot"),
            format!("\"{}\"", p.robot),
            format!(
                "is not a robot of the scene (robots: {})",
                crate::text::backticked(&robots.iter().map(|r| r.id.as_str()).collect::<Vec<_>>())
            ),
        )),
    }
    let Some(patient) = patient else {
        if !rejected.iter().any(|r| r == "patient") {
            c.problems.push(Problem::missing(
                at,
                "a plan needs a [patient]: its structures are the plan's regions",
            ));
        }
        return None;
    };
    let structure = |c: &mut Checker, key: KeyPath, id: &str, want_target: bool| {
        let bodies: Vec<&str> = patient
            .structures
            .iter()
            .filter(|s| s.shape.is_some() && s.role != Role::Couch)
            .map(|s| s.id.as_str())
            .collect();
        match patient.find(id) {
            Some(i)
                if patient.structures[i].shape.is_none()
                    || patient.structures[i].role == Role::Couch =>
            {
                c.problems.push(Problem::at(
                    key,
                    format!("\"{id}\""),
                    "is not a region of the patient (points and the couch are not)",
                ));
                None
            }
            Some(i) if want_target != (patient.structures[i].role == Role::Target) => {
                c.problems.push(Problem::at(
                    key,
                    format!("\"{id}\""),
                    if want_target {
                        "is not of role `target`"
                    } else {
                        "is the target: an organ at risk is another structure"
                    },
                ));
                None
            }
            Some(i) => Some(i),
            None => {
                c.problems.push(Problem::at(
                    key,
                    format!("\"{id}\""),
                    match crate::text::closest(id, bodies.iter().copied()) {
                        Some(near) => format!(
                            "is not a structure of the anatomy `{}`; did you mean `{near}`?",
                            patient.anatomy
                        ),
                        None => format!(
                            "is not a structure of the anatomy `{}` (regions: {})",
                            patient.anatomy,
                            crate::text::backticked(&bodies)
                        ),
                    },
                ));
                None
            }
        }
    };
    let target = structure(c, at.key("target"), &p.target, true);
    let dose = |c: &mut Checker, key: KeyPath, v: f64| c.positive_max(key, v, MAX_CGY, "cGy");
    let lo_ok = dose(c, at.key("target_min_cgy"), p.target_min_cgy);
    let hi_ok = dose(c, at.key("target_max_cgy"), p.target_max_cgy);
    if lo_ok && hi_ok && p.target_max_cgy < p.target_min_cgy {
        c.problems.push(Problem::num(
            at.key("target_max_cgy"),
            p.target_max_cgy,
            format!("must be at least target_min_cgy ({})", p.target_min_cgy),
        ));
    }
    let mut critical = Vec::new();
    for (k, cs) in p.critical.iter().enumerate() {
        let ck = at.key("critical").index(k);
        let s = structure(c, ck.key("structure"), &cs.structure, false);
        let ok = dose(c, ck.key("max_cgy"), cs.max_cgy);
        if critical.iter().any(|x: &Critical| Some(x.structure) == s) {
            c.problems.push(Problem::at(
                ck.key("structure"),
                format!("\"{}\"", cs.structure),
                "is listed twice",
            ));
        } else if let (Some(structure), true) = (s, ok) {
            critical.push(Critical {
                structure,
                max_cgy: cs.max_cgy,
            });
        }
    }
    let mut evaluated = Vec::new();
    for (k, id) in p.evaluate.iter().enumerate() {
        if let Some(i) = structure(c, at.key("evaluate").index(k), id, false) {
            if evaluated.contains(&i) || critical.iter().any(|x| x.structure == i) {
                c.problems.push(Problem::at(
                    at.key("evaluate").index(k),
                    format!("\"{id}\""),
                    "is listed already (an organ at risk is evaluated anyway)",
                ));
            } else {
                evaluated.push(i);
            }
        }
    }
    let shell = p.shell.as_ref().and_then(|s| {
        let sk = at.key("shell");
        let g = c.within_range(sk.key("gap_mm"), s.gap_mm, 0.0, 100.0, "mm");
        let w = c.positive_max(sk.key("width_mm"), s.width_mm, 100.0, "mm");
        let m = dose(c, sk.key("max_cgy"), s.max_cgy);
        (g && w && m).then_some(Shell {
            gap_mm: s.gap_mm,
            width_mm: s.width_mm,
            max_cgy: s.max_cgy,
        })
    });
    c.within_range(at.key("reference_s"), p.reference_s, 0.0, 1e6, "s");
    let grid_ok = c.within_range(at.key("grid_mm"), p.grid_mm, 0.25, 20.0, "mm");
    let eval_ok = c.within_range(at.key("eval_grid_mm"), p.eval_grid_mm, 0.25, 20.0, "mm");
    c.count_within(
        at.key("beams"),
        p.beams,
        1..=5000,
        "must be 1 to 5000 beams",
    );
    c.count_within(
        at.key("nodes"),
        p.nodes,
        1..=20000,
        "must be 1 to 20000 nodes",
    );
    c.count_within(at.key("rounds"), p.rounds, 1..=50, "must be 1 to 50 rounds");
    c.positive_max(at.key("sad_mm"), p.sad_mm, 5000.0, "mm");
    c.within_range(at.key("cap_min_z"), p.cap_min_z, -1.0, 0.99, "");
    c.within_range(at.key("clearance_mm"), p.clearance_mm, 0.0, 500.0, "mm");
    if p.collimators_mm.is_empty() || p.collimators_mm.len() > 32 {
        c.problems.push(Problem::at(
            at.key("collimators_mm"),
            crate::bounds::fmt_nums(&p.collimators_mm),
            "must list 1 to 32 radii",
        ));
    }
    for (k, r) in p.collimators_mm.iter().enumerate() {
        c.positive_max(at.key("collimators_mm").index(k), *r, 100.0, "mm");
    }
    // The grids' work, bounded before anything runs: the largest region's points.
    if let (true, true) = (grid_ok, eval_ok) {
        let ids: Vec<usize> = target
            .into_iter()
            .chain(critical.iter().map(|x| x.structure))
            .chain(evaluated.iter().copied())
            .collect();
        for i in ids {
            let Some(shape) = &patient.structures[i].shape else {
                continue;
            };
            let e = crate::treatment::regions::half_extent_mm(shape);
            let points = 8.0 * e.x * e.y * e.z / p.eval_grid_mm.min(p.grid_mm).powi(3);
            if !(points <= MAX_POINTS) {
                c.problems.push(Problem::num(
                    at.key("eval_grid_mm"),
                    p.eval_grid_mm,
                    format!(
                        "gives about {points:.2e} points in `{}` (at most {MAX_POINTS:.0e}): use a coarser grid",
                        patient.structures[i].id
                    ),
                ));
            }
        }
    }
    let four_d = p.four_d.as_ref().and_then(|f| {
        let fk = at.key("four_d");
        let ph = c.count_within(fk.key("phases"), f.phases, 2..=50, "must be 2 to 50 phases");
        let cycle = match &f.cycle_s {
            Some(v) if v.len() == 2 && v[0].is_finite() && v[1].is_finite() && v[0] >= 0.0 && v[1] > v[0] && v[1] - v[0] <= 60.0 => {
                Some(Some((v[0], v[1])))
            }
            Some(v) => {
                c.problems.push(Problem::at(
                    fk.key("cycle_s"),
                    crate::bounds::fmt_nums(v),
                    "must be [from, to] with 0 ≤ from < to ≤ from + 60 s",
                ));
                None
            }
            None if !matches!(patient.driver, Driver::Generator(_)) => {
                c.problems.push(Problem::missing(
                    fk.key("cycle_s"),
                    "is needed: the breathing is a recorded trace (or held), which has no generator cycle to take",
                ));
                None
            }
            None => Some(None),
        };
        match (ph, cycle) {
            (true, Some(cycle_s)) => Some(FourD {
                phases: f.phases,
                cycle_s,
            }),
            _ => None,
        }
    });
    if c.problems.len() > before {
        return None;
    }
    Some(PlanModel {
        robot: robot?,
        target: target?,
        reference_s: p.reference_s,
        target_min_cgy: p.target_min_cgy,
        target_max_cgy: p.target_max_cgy,
        critical,
        evaluated,
        shell,
        grid_mm: p.grid_mm,
        eval_grid_mm: p.eval_grid_mm,
        beams: p.beams,
        nodes: p.nodes,
        sad_mm: p.sad_mm,
        cap_min_z: p.cap_min_z,
        collimator: match p.collimator {
            CollimatorSpec::Cone => Collimator::Cone,
            CollimatorSpec::Cylinder => Collimator::Cylinder,
        },
        collimators_mm: p.collimators_mm.clone(),
        dose: match p.dose_model {
            DoseModelSpec::Binary => DoseKind::Binary,
            DoseModelSpec::Depth => DoseKind::Depth,
            DoseModelSpec::Full => DoseKind::Full,
        },
        isocentric: p.placement == PlacementSpec::Isocentric,
        rounds: p.rounds,
        solver: match p.solver {
            SolverSpec::Simplex => Solver::Simplex,
            SolverSpec::InteriorPoint => Solver::InteriorPoint,
        },
        clearance_mm: p.clearance_mm,
        four_d,
    })
}

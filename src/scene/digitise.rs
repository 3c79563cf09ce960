//! `[[digitise]]` entries → a digitiser stage ([`crate::navigation::digitise`]) and the
//! scripted hand that moves its pointer: to each landmark on the body's true surface (off
//! by the hand's seeded touch error, lifted between them), resting there while the pedal
//! is pressed, then along a spiral over the surface's cap while points are swiped. The
//! hand's poses are in the body's frame, so it follows a moving body.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;

use crate::bounds::{self, fmt_num};
use crate::clock::ticks_at;
use crate::imaging::surface::{bounding_radius, exit_point, inside_any, normal_at};
use crate::navigation::digitise::{DigitiseStage, Pedal, TipSource};
use crate::navigation::{StageKind, StageModel};
use crate::room::body::{BodyKind, BodyModel, BodyMotion};
use crate::room::tool::Carrier;
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::DigitiseSection;

use super::check::Checker;
use super::stack::{DigitiserInfo, StackInputs, tracked_tool, tracker_and_tool};

/// How long after a window a digitiser waits for its last reading (s).
const GRACE_S: f64 = 1.0;
/// The farthest a surface is searched from the body's origin (mm).
const REACH_MM: f64 = 500.0;
/// The most landmarks of a protocol.
const MAX_LANDMARKS: usize = 64;
/// The longest swipe (s): its hand path is sampled at [`SWIPE_SAMPLES_HZ`] on the true
/// surface at compile time.
const MAX_SWIPE_S: f64 = 600.0;
/// The hand's pose samples per second along a swipe.
const SWIPE_SAMPLES_HZ: f64 = 20.0;

/// Compiles every `[[digitise]]` after the calibrations (`stages` so far), scripting each
/// pointer's hand in `bodies`.
#[allow(clippy::too_many_arguments)]
pub(super) fn compile_digitisers(
    c: &mut Checker,
    file: &Parsed,
    inputs: &StackInputs<'_>,
    bodies: &mut [BodyModel],
    stages: &mut Vec<StageModel>,
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> Vec<DigitiserInfo> {
    let mut out = Vec::new();
    for (i, s) in &file.digitise {
        let at = KeyPath::root().key("digitise").index(*i);
        c.id(at.key("id"), &s.id, ids);
        match one(c, &at, s, inputs, bodies, stages, file.scene.seed) {
            Some((stage, hand, info)) => {
                if let Some((b, motion)) = hand
                    && let Some(body) = bodies.get_mut(b)
                {
                    body.kind = BodyKind::Kinematic(motion);
                }
                out.push(DigitiserInfo {
                    stage: stages.len(),
                    ..info
                });
                stages.push(StageModel {
                    id: s.id.clone(),
                    kind: StageKind::Digitise(stage),
                });
            }
            None => rejected.push(s.id.clone()),
        }
    }
    out
}

type Compiled = (DigitiseStage, Option<(usize, BodyMotion)>, DigitiserInfo);

fn one(
    c: &mut Checker,
    at: &KeyPath,
    s: &DigitiseSection,
    inputs: &StackInputs<'_>,
    bodies: &[BodyModel],
    stages: &[StageModel],
    seed: u64,
) -> Option<Compiled> {
    let before = c.problems.len();
    let (tracker, tool) = tracker_and_tool(c, at, &s.tracker, &s.tool, inputs);
    let reference = tracked_tool(c, &at.key("reference"), &s.reference, tracker, inputs);
    let on = bodies.iter().position(|b| b.id == s.on);
    let body = match on {
        Some(b) => Some(&bodies[b]),
        // Rejected for its own problems: not reported again.
        None if inputs.rejected.iter().any(|r| r == &s.on) => None,
        None => {
            c.unknown_body(at.key("on"), &s.on, bodies.iter().map(|b| b.id.as_str()));
            None
        }
    };
    let ct = body.and_then(|b| {
        if b.ct.is_none() {
            c.problems.push(Problem::at(
                at.key("on"),
                format!("\"{}\"", s.on),
                "has no CT: give the body `ct = { phantom = \"head\" }` (or \"femur\")",
            ));
        }
        if b.ct.as_ref().is_some_and(|ct| ct.volume.is_some()) {
            c.problems.push(Problem::at(
                at.key("on"),
                format!("\"{}\"", s.on),
                "has a NIfTI CT: the scripted hand touches a procedural phantom's surface (phantom = \"head\" or \"femur\"); a volume's is not modelled for touching yet",
            ));
            return None;
        }
        b.ct.as_ref()
    });
    if matches!(
        body.map(|b| &b.kind),
        Some(BodyKind::Kinematic(BodyMotion::OnBody { .. }))
    ) {
        c.problems.push(Problem::at(
            at.key("on"),
            format!("\"{}\"", s.on),
            "is itself moved by a hand: the body touched must move on its own",
        ));
    }
    let pointer = inputs.tools.iter().find(|t| t.id == s.tool);
    let hand = match pointer.map(|t| t.carrier) {
        Some(Carrier::Body(b)) => match bodies.get(b.index()).map(|h| &h.kind) {
            Some(BodyKind::Kinematic(BodyMotion::Still)) if Some(b.index()) != on => {
                Some(b.index())
            }
            _ => {
                c.problems.push(Problem::at(
                    at.key("tool"),
                    format!("\"{}\"", s.tool),
                    "must be carried by a kinematic body without a motion of its own (the hand that the digitiser scripts)",
                ));
                None
            }
        },
        Some(Carrier::Flange(_)) => {
            c.problems.push(Problem::at(
                at.key("tool"),
                format!("\"{}\"", s.tool),
                "is on a robot's flange: a digitiser's pointer is carried by a hand (a kinematic body)",
            ));
            None
        }
        None => None,
    };
    if let (Some(base), Some(b)) = (inputs.tools.iter().find(|t| t.id == s.reference), on)
        && base.carrier != Carrier::Body(crate::ids::BodyId::from_index(b))
    {
        c.problems.push(Problem::at(
            at.key("reference"),
            format!("\"{}\"", s.reference),
            format!(
                "must be carried by the body touched (`{}`), so the points stay fixed to it",
                s.on
            ),
        ));
    }
    let tip = match &s.tip_from {
        None => Some(TipSource::Configured),
        Some(id) => match stages.iter().position(|st| &st.id == id) {
            Some(k) => match &stages[k].kind {
                StageKind::Pivot(p) if Some(p.tool) == tool && Some(p.tracker) == tracker => {
                    Some(TipSource::Pivot(crate::ids::StageId::from_index(k)))
                }
                _ => {
                    c.problems.push(Problem::at(
                        at.key("tip_from"),
                        format!("\"{id}\""),
                        "is not a pivot calibration of this pointer with this tracker",
                    ));
                    None
                }
            },
            None => {
                c.problems.push(Problem::at(
                    at.key("tip_from"),
                    format!("\"{id}\""),
                    "is not a [[calibration]] of the scene",
                ));
                None
            }
        },
    };
    let n = s.landmarks_mm.len();
    c.count_within(
        at.key("landmarks_mm"),
        n,
        3..=MAX_LANDMARKS,
        format!("needs 3 to {MAX_LANDMARKS} landmarks"),
    );
    for (k, l) in s.landmarks_mm.iter().enumerate() {
        c.within(
            at.key("landmarks_mm").index(k),
            &l.0,
            bounds::MAX_LENGTH_M * 1e3,
            "mm",
        );
    }
    let order: Vec<usize> = match &s.order {
        None => (0..n).collect(),
        Some(o) => {
            let mut sorted = o.clone();
            sorted.sort_unstable();
            if sorted != (1..=n).collect::<Vec<_>>() {
                c.problems.push(Problem::at(
                    at.key("order"),
                    format!("{o:?}"),
                    format!("must list each of the landmarks 1..{n} once"),
                ));
                Vec::new()
            } else {
                o.iter().map(|k| k - 1).collect()
            }
        }
    };
    c.time(at.key("from_s"), s.from_s);
    c.positive_max(at.key("move_s"), s.move_s, bounds::MAX_TIME_S, "s");
    c.positive_max(at.key("dwell_s"), s.dwell_s, bounds::MAX_TIME_S, "s");
    c.non_negative_max(at.key("lift_mm"), s.lift_mm, 500.0, "mm");
    c.non_negative_max(at.key("touch_error_mm"), s.touch_error_mm, 50.0, "mm");
    if let Some(w) = &s.swipe {
        let wp = at.key("swipe");
        c.positive_max(wp.key("duration_s"), w.duration_s, MAX_SWIPE_S, "s");
        c.positive_max(wp.key("rate_hz"), w.rate_hz, inputs.physics_hz, "Hz");
        c.positive_max(wp.key("cap_deg"), w.cap_deg, 150.0, "deg");
        c.positive_max(wp.key("turns"), w.turns, 100.0, "");
        if c.within(wp.key("axis"), &w.axis, 1e6, "") && !(Vector3::from(w.axis).norm() > 1e-9) {
            c.problems.push(Problem::at(
                wp.key("axis"),
                crate::bounds::fmt_nums(&w.axis),
                "must be a direction (not zero)",
            ));
        }
    }
    if c.problems.len() != before {
        return None;
    }
    let (tracker, tool, reference, on, ct, hand, pointer, tip) =
        (tracker?, tool?, reference?, on?, ct?, hand?, pointer?, tip?);
    let centre = Point3::origin();
    if !inside_any(&ct.parts, &centre) {
        c.problems.push(Problem::at(
            at.key("on"),
            format!("\"{}\"", s.on),
            "its CT does not contain the body's origin, from where the surface is found",
        ));
        return None;
    }
    // The true surface point and outward normal in the direction of `p` (CT mm).
    let reach = bounding_radius(&ct.parts, &centre).min(REACH_MM);
    let surface = |p: &Vector3<f64>| -> Option<(Point3<f64>, Vector3<f64>)> {
        let q = exit_point(&ct.parts, &centre, p, reach)?;
        let n = normal_at(&ct.parts, &centre, &q, reach)?;
        Some((q, n))
    };
    let mut landmarks_m = Vec::with_capacity(n);
    let mut landmark_surface = Vec::with_capacity(n);
    for (k, l) in s.landmarks_mm.iter().enumerate() {
        match surface(&Vector3::from(l.0)) {
            Some(sn) => {
                landmarks_m.push(Point3::from(sn.0.coords * 1e-3));
                landmark_surface.push(sn);
            }
            None => {
                c.problems.push(Problem::at(
                    at.key("landmarks_mm").index(k),
                    crate::bounds::fmt_nums(&l.0),
                    "points nowhere on the CT's surface from the body's origin",
                ));
                return None;
            }
        }
    }
    // The hand: the pointer's shaft along the surface normal, the tip on the surface.
    let tip_in_hand = pointer.carrier_from_tool * pointer.tip_in_tool;
    let shaft = (pointer.carrier_from_tool.translation.vector - tip_in_hand.coords)
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::z);
    let hand_at = |tip_mm: &Point3<f64>, normal: &Vector3<f64>| -> Isometry3<f64> {
        let r = UnitQuaternion::rotation_between(&shaft, normal).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let tip_m = tip_mm.coords * 1e-3;
        Isometry3::from_parts(Translation3::from(tip_m - r * tip_in_hand.coords), r)
    };
    let mut rng = crate::rng::rng_for(seed, &format!("digitise/{}", s.id));
    let hz = inputs.physics_hz;
    let mut points: Vec<(f64, Isometry3<f64>)> = Vec::new();
    let mut pedals = Vec::with_capacity(n);
    let mut t = s.from_s;
    let lift = |p: &Point3<f64>, nrm: &Vector3<f64>| p + nrm * s.lift_mm;
    let (first, first_n) = landmark_surface[order[0]];
    points.push((t, hand_at(&lift(&first, &first_n), &first_n)));
    for (pedal, &k) in order.iter().enumerate() {
        let (p, nrm) = landmark_surface[k];
        // The hand's error: along the surface, in a seeded direction.
        let helper = if nrm.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let u = nrm.cross(&helper).normalize();
        let w = nrm.cross(&u);
        // A 2-D normal error in the tangent plane, its RMS length the touch error.
        let sigma = s.touch_error_mm / std::f64::consts::SQRT_2;
        let (du, dw): (f64, f64) = (
            rng.sample(rand_distr::StandardNormal),
            rng.sample(rand_distr::StandardNormal),
        );
        let off = (u * du + w * dw) * sigma;
        let (touch, touch_n) = surface(&(p.coords + off)).unwrap_or((p, nrm));
        let prev = points
            .last()
            .map(|q| q.1)
            .unwrap_or_else(Isometry3::identity);
        points.push((t + 0.2 * s.move_s, prev));
        points.push((
            t + 0.8 * s.move_s,
            hand_at(&lift(&touch, &touch_n), &touch_n),
        ));
        let rest = hand_at(&touch, &touch_n);
        let arrive = t + s.move_s;
        points.push((arrive, rest));
        points.push((arrive + s.dwell_s, rest));
        pedals.push(Pedal {
            landmark: pedal,
            from_tick: ticks_at(arrive + 0.25 * s.dwell_s, hz),
            to_tick: ticks_at(arrive + 0.75 * s.dwell_s, hz),
        });
        let up = hand_at(&lift(&touch, &touch_n), &touch_n);
        points.push((arrive + s.dwell_s + 0.2 * s.move_s, up));
        t = arrive + s.dwell_s + 0.2 * s.move_s;
    }
    // Points in pedal order: the protocol's landmark k is the k-th press (a permuted
    // `order` touches another one then).
    let mut swipes = Vec::new();
    if let Some(w) = &s.swipe {
        let cap = w.cap_deg.to_radians();
        let to_axis = UnitQuaternion::rotation_between(&Vector3::z(), &Vector3::from(w.axis))
            .unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
        let dir = |f: f64| {
            // From the pole down to the cap's edge, turning `turns` times.
            let theta = cap * f;
            let phi = std::f64::consts::TAU * w.turns * f;
            to_axis
                * Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                )
        };
        let (p0, n0) = surface(&dir(0.0))?;
        points.push((t + s.move_s * 0.8, hand_at(&lift(&p0, &n0), &n0)));
        let start = t + s.move_s;
        let samples = (w.duration_s * SWIPE_SAMPLES_HZ).ceil().max(1.0) as usize;
        for j in 0..=samples {
            let f = j as f64 / samples as f64;
            let Some((p, nrm)) = surface(&dir(f)) else {
                continue;
            };
            points.push((start + f * w.duration_s, hand_at(&p, &nrm)));
        }
        let end = start + w.duration_s;
        swipes.push((ticks_at(start, hz), ticks_at(end, hz)));
        if let Some(&(_, last)) = points.last() {
            let up = Isometry3::from_parts(
                Translation3::from(
                    last.translation.vector + last.rotation * shaft * s.lift_mm * 1e-3,
                ),
                last.rotation,
            );
            points.push((end + 0.2 * s.move_s, up));
        }
    }
    // Times must increase for the interpolation; equal ones (a zero dwell) are merged.
    points.dedup_by(|b, a| b.0 <= a.0);
    let every = s.swipe.as_ref().map_or(1.0, |w| 1.0 / w.rate_hz);
    if let Some(&(last_t, _)) = points.last()
        && !(last_t <= bounds::MAX_TIME_S)
    {
        c.problems.push(Problem::num(
            at.key("from_s"),
            s.from_s,
            format!(
                "the protocol would end at {} s, beyond {} s",
                fmt_num(last_t),
                fmt_num(bounds::MAX_TIME_S)
            ),
        ));
        return None;
    }
    Some((
        DigitiseStage {
            tracker,
            tool,
            reference: Some(reference),
            tip,
            pedals,
            landmarks: n,
            swipes,
            every_ticks: ticks_at(every, hz).max(1),
            grace_ticks: ticks_at(GRACE_S, hz),
        },
        Some((
            hand,
            BodyMotion::OnBody {
                on: crate::ids::BodyId::from_index(on),
                points,
            },
        )),
        DigitiserInfo {
            id: s.id.clone(),
            stage: 0,
            on,
            landmarks_m,
            swipes: s.swipe.is_some(),
        },
    ))
}

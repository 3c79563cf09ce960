//! `[[hand]]` sections → the surgeon's hands ([`crate::sources::hand`]) and their input
//! channels: a holding hand's pose channel guides its robot (a master arm), a pushing hand's
//! wrench channel loads its robot's handle; a hand with clutch windows has a pedal channel
//! `<id>.clutch`.

use nalgebra::{Point3, UnitQuaternion, Vector3};

use crate::ids::{BodyId, RobotId};
use crate::inputs::{InputKind, InputModel, InputWriter};
use crate::model::{BodyModel, RobotModel};
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::IntendedSpec;
use crate::sources::hand::{HandModel, HandRole, Intended, Tremor};

/// The most points a hand's path (or raster) may have.
const MAX_PATH_POINTS: usize = 200_000;

/// Compiles the hands; `first_source` is the index their motion sources will have.
#[allow(clippy::too_many_arguments)]
pub(super) fn compile_hands(
    c: &mut Checker,
    file: &Parsed,
    seed: u64,
    duration_s: f64,
    robots: &mut [RobotModel],
    bodies: &[BodyModel],
    first_source: usize,
    ids: &mut Vec<String>,
    rejected: &mut Vec<String>,
) -> (Vec<HandModel>, Vec<InputModel>) {
    let mut hands = Vec::new();
    let mut channels = Vec::new();
    for (i, h) in &file.hand {
        let hp = KeyPath::root().key("hand").index(*i);
        c.id(hp.key("id"), &h.id, ids);
        let mut ok = true;
        let robot_of = |c: &mut Checker, key: &str, id: &str| -> Option<usize> {
            let r = robots.iter().position(|r| r.id == id);
            if r.is_none() && !rejected.iter().any(|x| x == id) {
                c.problems.push(Problem::at(
                    hp.key(key),
                    format!("\"{id}\""),
                    "no robot has this id",
                ));
            }
            r
        };
        let role = match (&h.holds, &h.pushes) {
            (Some(id), None) => robot_of(c, "holds", id).map(|r| {
                (
                    r,
                    HandRole::Holds {
                        rotation: rpy(h.rpy_deg),
                    },
                )
            }),
            (None, Some(id)) => {
                ok &= c.positive_max(
                    hp.key("stiffness_n_per_mm"),
                    h.stiffness_n_per_mm,
                    1e4,
                    "N/mm",
                );
                ok &= c.within(hp.key("push_n"), &h.push_n, 1e4, "N");
                robot_of(c, "pushes", id).map(|r| {
                    (
                        r,
                        HandRole::Pushes {
                            robot: RobotId::from_index(r),
                            stiffness_n_per_m: h.stiffness_n_per_mm * 1e3,
                            push_n: Vector3::from(h.push_n),
                        },
                    )
                })
            }
            _ => {
                c.problems.push(Problem::missing(
                    hp.clone(),
                    "a hand either holds a robot (holds = \"<robot>\") or pushes one (pushes = \"<robot>\")",
                ));
                None
            }
        };
        let frame = match &h.frame {
            None => None,
            Some(id) => match bodies.iter().position(|b| &b.id == id) {
                Some(b) => Some(BodyId::from_index(b)),
                None => {
                    if !rejected.iter().any(|x| x == id) {
                        c.problems.push(Problem::at(
                            hp.key("frame"),
                            format!("\"{id}\""),
                            "no body has this id",
                        ));
                    }
                    ok = false;
                    None
                }
            },
        };
        let frame_from_path = c.pose(hp.key("path_pose"), &h.path_pose);
        ok &= c.non_negative_max(hp.key("start_s"), h.start_s, duration_s.max(0.0), "s");
        ok &= c.non_negative_max(hp.key("noise_mm"), h.noise_mm, 100.0, "mm");
        ok &= c.within(hp.key("rpy_deg"), &h.rpy_deg, 360.0, "deg");
        let intended = compile_intended(c, &hp.key("intended"), &h.intended);
        let tremor = h.tremor.as_ref().and_then(|t| {
            let tp = hp.key("tremor");
            let mut tok = c.non_negative_max(tp.key("amplitude_mm"), t.amplitude_mm, 100.0, "mm")
                & c.count_within(
                    tp.key("components"),
                    t.components,
                    1..=64,
                    "has 1 to 64 sinusoids",
                );
            for (k, f) in t.band_hz.iter().enumerate() {
                tok &= c.positive_max(tp.key("band_hz").index(k), *f, 1e3, "Hz");
            }
            if tok && t.band_hz[1] < t.band_hz[0] {
                c.problems.push(Problem::num(
                    tp.key("band_hz").index(1),
                    t.band_hz[1],
                    "must not be below the band's lower end",
                ));
                tok = false;
            }
            if let Some(d) = t.direction {
                tok &= c.within(tp.key("direction"), &d, 1e3, "");
                if tok && Vector3::from(d).norm() < 1e-9 {
                    c.problems
                        .push(Problem::missing(tp.key("direction"), "must not be zero"));
                    tok = false;
                }
            }
            ok &= tok;
            tok.then(|| Tremor {
                amplitude_m: t.amplitude_mm * 1e-3,
                band_hz: t.band_hz,
                components: t.components,
                direction: t.direction.map(Vector3::from),
            })
        });
        let drift = h.drift.as_ref().and_then(|d| {
            let dp = hp.key("drift");
            let dok = c.non_negative_max(
                dp.key("sigma_mm_per_sqrt_s"),
                d.sigma_mm_per_sqrt_s,
                100.0,
                "mm/√s",
            ) & c.positive_max(dp.key("correction_s"), d.correction_s, 1e4, "s");
            ok &= dok;
            dok.then_some((d.sigma_mm_per_sqrt_s * 1e-3, d.correction_s))
        });
        for (k, w) in h.clutch_s.iter().enumerate() {
            let wp = hp.key("clutch_s").index(k);
            ok &= c.within(wp.clone(), w, 1e7, "s");
            if w[1] < w[0] {
                c.problems.push(Problem::num(
                    wp.index(1),
                    w[1],
                    "must not end before it starts",
                ));
                ok = false;
            }
        }
        let (Some((robot, role)), Some(intended), true) = (role, intended, ok) else {
            rejected.push(h.id.clone());
            continue;
        };
        let channel = channels.len();
        let kind = match role {
            HandRole::Holds { .. } => InputKind::Pose,
            HandRole::Pushes { .. } => InputKind::Wrench,
        };
        let source = first_source + hands.len();
        channels.push(InputModel {
            id: h.id.clone(),
            kind,
            writer: InputWriter::Source(source),
            command: false,
        });
        let clutch = (!h.clutch_s.is_empty()).then(|| {
            channels.push(InputModel {
                id: format!("{}.clutch", h.id),
                kind: InputKind::Switch,
                writer: InputWriter::Source(source),
                command: false,
            });
            (channels.len() - 1, h.clutch_s.clone())
        });
        if matches!(role, HandRole::Holds { .. }) {
            if robots[robot].guided_by.is_some() {
                c.problems.push(Problem::at(
                    hp.key("holds"),
                    format!("\"{}\"", robots[robot].id),
                    "another hand holds this robot already",
                ));
                continue;
            }
            if robots[robot].description.analytic.is_none() {
                c.problems.push(Problem::at(
                    hp.key("holds"),
                    format!("\"{}\"", robots[robot].id),
                    "a held robot follows the hand by closed-form IK: its URDF must declare one",
                ));
                continue;
            }
            robots[robot].guided_by = Some(channel);
        }
        hands.push(HandModel {
            id: h.id.clone(),
            channel,
            clutch,
            role,
            intended,
            frame,
            frame_from_path,
            start_s: h.start_s,
            tremor,
            drift,
            noise_m: h.noise_mm * 1e-3,
            seed,
        });
    }
    (hands, channels)
}

fn rpy(deg: [f64; 3]) -> UnitQuaternion<f64> {
    let r = deg.map(f64::to_radians);
    UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
}

fn mm(p: [f64; 3]) -> Point3<f64> {
    Point3::from(Vector3::from(p) * 1e-3)
}

fn compile_intended(c: &mut Checker, at: &KeyPath, s: &IntendedSpec) -> Option<Intended> {
    match s {
        IntendedSpec::StillMm(p) => c
            .within(at.key("still_mm"), &p.0, 1e4, "mm")
            .then(|| Intended::Still(mm(p.0))),
        IntendedSpec::Circle {
            centre_mm,
            radius_mm,
            hz,
            rpy_deg,
        } => {
            let cp = at.key("circle");
            let ok = c.within(cp.key("centre_mm"), &centre_mm.0, 1e4, "mm")
                & c.positive_max(cp.key("radius_mm"), *radius_mm, 1e4, "mm")
                & c.non_negative_max(cp.key("hz"), *hz, 100.0, "Hz")
                & c.within(cp.key("rpy_deg"), rpy_deg, 360.0, "deg");
            ok.then(|| Intended::Circle {
                centre: mm(centre_mm.0),
                radius: radius_mm * 1e-3,
                hz: *hz,
                plane: rpy(*rpy_deg),
            })
        }
        IntendedSpec::Path {
            points_mm,
            speed_mm_s,
        } => {
            let pp = at.key("path");
            let mut ok = c.positive_max(pp.key("speed_mm_s"), *speed_mm_s, 1e4, "mm/s")
                & c.count_within(
                    pp.key("points_mm"),
                    points_mm.len(),
                    1..=MAX_PATH_POINTS,
                    "has 1 to 200000 points",
                );
            for (k, p) in points_mm.iter().enumerate() {
                ok &= c.within(pp.key("points_mm").index(k), &p.0, 1e4, "mm");
            }
            ok.then(|| Intended::Path {
                points: points_mm.iter().map(|p| mm(p.0)).collect(),
                speed: speed_mm_s * 1e-3,
            })
        }
        IntendedSpec::Raster {
            corner_mm,
            size_mm,
            step_mm,
            depths_mm,
            speed_mm_s,
        } => {
            let rp = at.key("raster");
            let mut ok = c.within(rp.key("corner_mm"), &corner_mm.0, 1e4, "mm")
                & c.positive_max(rp.key("step_mm"), *step_mm, 1e3, "mm")
                & c.positive_max(rp.key("speed_mm_s"), *speed_mm_s, 1e4, "mm/s")
                & c.count_within(
                    rp.key("depths_mm"),
                    depths_mm.len(),
                    1..=1000,
                    "has 1 to 1000 layers",
                );
            for (k, v) in size_mm.iter().enumerate() {
                ok &= c.non_negative_max(rp.key("size_mm").index(k), *v, 1e4, "mm");
            }
            for (k, v) in depths_mm.iter().enumerate() {
                ok &= c.within(rp.key("depths_mm").index(k), &[*v], 1e4, "mm");
            }
            if ok {
                let rows = (size_mm[1] / step_mm).floor() + 1.0;
                let points = 2.0 * rows * depths_mm.len() as f64;
                if points > MAX_PATH_POINTS as f64 {
                    c.problems.push(Problem::num(
                        rp.key("step_mm"),
                        *step_mm,
                        format!("makes {points} path points; at most {MAX_PATH_POINTS}"),
                    ));
                    ok = false;
                }
            }
            ok.then(|| {
                Intended::raster(
                    mm(corner_mm.0),
                    [size_mm[0] * 1e-3, size_mm[1] * 1e-3],
                    step_mm * 1e-3,
                    &depths_mm.iter().map(|d| d * 1e-3).collect::<Vec<_>>(),
                    speed_mm_s * 1e-3,
                )
            })
        }
    }
}

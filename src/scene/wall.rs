//! `[[task]] executor = "virtual_wall"` → mode 4's plan ([`crate::control::virtual_wall`]):
//! the planned cut in the bone's frame (its pieces: boxes, spheres, cylinders, planes, a
//! closed OBJ mesh or a label volume's voxels sampled on a grid), eroded by the arm's bur radius; the wall's
//! parameters; and what it reads, resolved once the sensors exist: the tracker, the bone's
//! marker fixture on it, the handle's force/torque sensor and the tool's weight it measures.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::assets::Base;
use crate::control::TaskKind;
use crate::control::virtual_wall::WallPlan;
use crate::ids::SensorId;
use crate::model::{BodyModel, RobotModel, TaskModel, ToolModel};
use crate::motion::replication::Admittance;
use crate::planning::region::{Piece, Region, SdfGrid};
use crate::planning::wall::WallLaw;
use crate::scene::Problem;
use crate::scene::check::{AssetLog, Checker};
use crate::scene::keypath::KeyPath;
use crate::scene::parse::Parsed;
use crate::scene::schema::{RegionPieceSpec, TaskSection, WallSection};
use crate::sensors::{SensorKind, SensorModel};

/// The largest OBJ file read (bytes).
const MAX_OBJ_BYTES: u64 = 64 << 20;
/// The most cells a resampled label volume's grid may have.
const MAX_LABEL_CELLS: usize = 16 << 20;

/// A placeholder plan until [`resolve`] fills it (the sensors do not exist yet when tasks
/// are compiled).
pub(super) fn placeholder(period_s: f64) -> WallPlan {
    WallPlan {
        bone: crate::ids::BodyId(0),
        region: Region {
            pieces: Vec::new(),
            erosion: 0.0,
        },
        law: WallLaw {
            margin: 1e-3,
            k_return: 20.0,
            pen_tolerance: 5e-4,
        },
        enabled: true,
        tracker: SensorId(0),
        bone_tool: 0,
        fixture_from_bone: Isometry3::identity(),
        world_from_tracker: Isometry3::identity(),
        max_age_ticks: 0,
        force_sensor: SensorId(0),
        payload: (0.0, Point3::origin()),
        gravity: Vector3::zeros(),
        admittance: Admittance {
            k_v: 0.0,
            k_w: 0.0,
            dead_band_n: 0.0,
        },
        max_speed_m_s: 0.0,
        orientation_gain: 10.0,
        period_s,
    }
}

/// Fills every virtual wall's plan; the devices of the walls that fail are pushed to
/// `rejected`.
#[allow(clippy::too_many_arguments)]
pub(super) fn resolve(
    c: &mut Checker,
    file: &Parsed,
    tasks: &mut [TaskModel],
    robots: &[RobotModel],
    bodies: &[BodyModel],
    tools: &[ToolModel],
    sensors: &[SensorModel],
    base: &Base,
    assets: &mut AssetLog,
    physics_hz: f64,
    rejected: &mut Vec<String>,
) {
    for (i, entry, _) in &file.task {
        let TaskSection::Wall(w) = entry else {
            continue;
        };
        let tp = KeyPath::root().key("task").index(*i);
        let Some(task) = tasks
            .iter_mut()
            .find(|t| robots[t.device.index()].id == w.device)
        else {
            continue;
        };
        let device = task.device;
        let robot = &robots[device.index()];
        let TaskKind::VirtualWall(plan) = &mut task.kind else {
            continue;
        };
        let ok = fill(
            c,
            &tp.key("virtual_wall"),
            &w.virtual_wall,
            plan,
            (device, robot),
            bodies,
            tools,
            sensors,
            (base, assets),
            physics_hz,
            rejected,
        );
        if !ok {
            rejected.push(w.device.clone());
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn fill(
    c: &mut Checker,
    at: &KeyPath,
    w: &WallSection,
    plan: &mut WallPlan,
    (device, robot): (crate::ids::RobotId, &RobotModel),
    bodies: &[BodyModel],
    tools: &[ToolModel],
    sensors: &[SensorModel],
    (base, assets): (&Base, &mut AssetLog),
    physics_hz: f64,
    rejected: &[String],
) -> bool {
    let mut ok = c.positive_max(at.key("max_age_ms"), w.max_age_ms, 1e4, "ms")
        & c.positive_max(at.key("margin_mm"), w.margin_mm, 100.0, "mm")
        & c.positive_max(at.key("pen_tolerance_mm"), w.pen_tolerance_mm, 100.0, "mm")
        & c.positive_max(at.key("k_return_per_s"), w.k_return_per_s, 1e4, "1/s")
        & c.positive_max(
            at.key("admittance_mm_per_n_s"),
            w.admittance_mm_per_n_s,
            1e5,
            "mm/(N·s)",
        )
        & c.non_negative_max(at.key("dead_band_n"), w.dead_band_n, 1e3, "N")
        & c.positive_max(at.key("max_speed_mm_s"), w.max_speed_mm_s, 1e4, "mm/s");
    let Some(bur) = robot.effector.filter(|e| e.cuts()) else {
        c.problems.push(Problem::missing(
            at.clone(),
            format!(
                "robot `{}` carries no bur: give it effector = {{ bur_radius_mm = … }}",
                robot.id
            ),
        ));
        return false;
    };
    let named = |c: &mut Checker, key: &str, id: &str, found: bool, what: &str| {
        if !found && !rejected.iter().any(|r| r == id) {
            c.problems.push(Problem::at(
                at.key(key),
                format!("\"{id}\""),
                format!("no {what} has this id"),
            ));
        }
        found
    };
    let bone = bodies.iter().position(|b| b.id == w.bone);
    ok &= named(c, "bone", &w.bone, bone.is_some(), "body");
    if let Some(b) = bone {
        plan.bone = crate::ids::BodyId::from_index(b);
    }
    if let Some(b) = bone
        && bodies[b].removable.is_none()
    {
        c.problems.push(Problem::at(
            at.key("bone"),
            format!("\"{}\"", w.bone),
            "this body has no removable bone: give it removable = { centre_mm, half_mm }",
        ));
        ok = false;
    }
    let tracker = sensors.iter().position(|s| s.id == w.tracker);
    ok &= named(c, "tracker", &w.tracker, tracker.is_some(), "tracker");
    let fixture = tools.iter().position(|t| t.id == w.fixture);
    ok &= named(c, "fixture", &w.fixture, fixture.is_some(), "tool");
    if let (Some(t), Some(f)) = (tracker, fixture) {
        let watched = sensors[t].kind.watched_tools();
        match (
            watched.iter().position(|x| x.index() == f),
            sensors[t].kind.world_from_tracker(),
        ) {
            (Some(k), Some(world_from_tracker)) => {
                plan.tracker = SensorId::from_index(t);
                plan.bone_tool = k;
                plan.world_from_tracker = world_from_tracker;
                plan.fixture_from_bone = tools[f].carrier_from_tool.inverse();
                let on_bone = matches!(tools[f].carrier, crate::model::Carrier::Body(b) if Some(b.index()) == bone);
                if !on_bone {
                    c.problems.push(Problem::at(
                        at.key("fixture"),
                        format!("\"{}\"", w.fixture),
                        format!("this tool is not fixed on the bone `{}`", w.bone),
                    ));
                    ok = false;
                }
            }
            _ => {
                c.problems.push(Problem::at(
                    at.key("fixture"),
                    format!("\"{}\"", w.fixture),
                    format!("tracker `{}` does not follow this tool", w.tracker),
                ));
                ok = false;
            }
        }
    }
    let force = sensors.iter().position(|s| s.id == w.force_sensor);
    ok &= named(
        c,
        "force_sensor",
        &w.force_sensor,
        force.is_some(),
        "force sensor",
    );
    if let Some(f) = force {
        match &sensors[f].kind {
            SensorKind::ForceTorque(ft) if ft.robot == device => {
                plan.force_sensor = SensorId::from_index(f);
                plan.payload = (ft.payload_kg, ft.payload_centre_m);
                plan.gravity = ft.gravity;
            }
            _ => {
                c.problems.push(Problem::at(
                    at.key("force_sensor"),
                    format!("\"{}\"", w.force_sensor),
                    format!("not a force sensor on robot `{}`", robot.id),
                ));
                ok = false;
            }
        }
    }
    let mut pieces = Vec::new();
    if w.region.is_empty() {
        c.problems.push(Problem::missing(
            at.key("region"),
            "the planned cut needs at least one piece",
        ));
        ok = false;
    }
    for (k, p) in w.region.iter().enumerate() {
        match piece(c, &at.key("region").index(k), p, base, assets) {
            Some(mut ps) => pieces.append(&mut ps),
            None => ok = false,
        }
    }
    if !ok {
        return false;
    }
    plan.region = Region {
        pieces,
        erosion: bur.radius_m(),
    };
    plan.law = WallLaw {
        margin: w.margin_mm * 1e-3,
        k_return: w.k_return_per_s,
        pen_tolerance: w.pen_tolerance_mm * 1e-3,
    };
    plan.enabled = w.enabled;
    plan.admittance = Admittance {
        k_v: w.admittance_mm_per_n_s * 1e-3,
        k_w: 0.0,
        dead_band_n: w.dead_band_n,
    };
    plan.max_speed_m_s = w.max_speed_mm_s * 1e-3;
    plan.max_age_ticks = crate::clock::ticks_at(w.max_age_ms * 1e-3, physics_hz);
    true
}

fn pose(centre_mm: [f64; 3], rpy_deg: [f64; 3]) -> Isometry3<f64> {
    let r = rpy_deg.map(f64::to_radians);
    Isometry3::from_parts(
        Translation3::from(Vector3::from(centre_mm) * 1e-3),
        UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
    )
}

/// One region piece (m).
fn piece(
    c: &mut Checker,
    at: &KeyPath,
    p: &RegionPieceSpec,
    base: &Base,
    assets: &mut AssetLog,
) -> Option<Vec<Piece>> {
    match p {
        RegionPieceSpec::Box {
            centre_mm,
            half_mm,
            rpy_deg,
        } => {
            let bp = at.key("box");
            let mut ok = c.within(bp.key("centre_mm"), &centre_mm.0, 1e4, "mm")
                & c.within(bp.key("rpy_deg"), rpy_deg, 360.0, "deg");
            for (k, h) in half_mm.0.iter().enumerate() {
                ok &= c.positive_max(bp.key("half_mm").index(k), *h, 1e4, "mm");
            }
            ok.then(|| {
                Region::cuboid(
                    &pose(centre_mm.0, *rpy_deg),
                    &(Vector3::from(half_mm.0) * 1e-3),
                )
                .ok()
                .map(|r| r.pieces)
            })
            .flatten()
        }
        RegionPieceSpec::Sphere {
            centre_mm,
            radius_mm,
        } => {
            let sp = at.key("sphere");
            let ok = c.within(sp.key("centre_mm"), &centre_mm.0, 1e4, "mm")
                & c.positive_max(sp.key("radius_mm"), *radius_mm, 1e4, "mm");
            ok.then(|| {
                vec![Piece::Sphere {
                    centre: Point3::from(Vector3::from(centre_mm.0) * 1e-3),
                    radius: radius_mm * 1e-3,
                }]
            })
        }
        RegionPieceSpec::Cylinder {
            centre_mm,
            radius_mm,
            half_height_mm,
            rpy_deg,
        } => {
            let cp = at.key("cylinder");
            let ok = c.within(cp.key("centre_mm"), &centre_mm.0, 1e4, "mm")
                & c.positive_max(cp.key("radius_mm"), *radius_mm, 1e4, "mm")
                & c.positive_max(cp.key("half_height_mm"), *half_height_mm, 1e4, "mm")
                & c.within(cp.key("rpy_deg"), rpy_deg, 360.0, "deg");
            ok.then(|| {
                Region::cylinder(
                    &pose(centre_mm.0, *rpy_deg),
                    radius_mm * 1e-3,
                    half_height_mm * 1e-3,
                )
                .ok()
                .map(|r| r.pieces)
            })
            .flatten()
        }
        RegionPieceSpec::Plane { normal, offset_mm } => {
            let pp = at.key("plane");
            let mut ok = c.within(pp.key("normal"), &normal.0, 1e4, "")
                & c.within(pp.key("offset_mm"), &[*offset_mm], 1e4, "mm");
            let n = Vector3::from(normal.0);
            if ok && n.norm() < 1e-9 {
                c.problems
                    .push(Problem::missing(pp.key("normal"), "must not be zero"));
                ok = false;
            }
            ok.then(|| {
                vec![Piece::HalfSpace {
                    normal: Unit::new_normalize(n),
                    offset: offset_mm * 1e-3,
                }]
            })
        }
        RegionPieceSpec::TotalKnee(k) => {
            let kp = at.key("total_knee");
            let mut ok = c.within(kp.key("origin_mm"), &k.origin_mm, 1e4, "mm")
                & c.within(kp.key("rpy_deg"), &k.rpy_deg, 360.0, "deg");
            for (key, v, unit) in [
                ("distal_mm", k.distal_mm, "mm"),
                ("anterior_mm", k.anterior_mm, "mm"),
                ("posterior_mm", k.posterior_mm, "mm"),
                ("chamfer_mm", k.chamfer_mm, "mm"),
                ("tibial_mm", k.tibial_mm, "mm"),
                ("tibial_slope_deg", k.tibial_slope_deg, "deg"),
            ] {
                ok &= c.within(kp.key(key), &[v], 1e3, unit);
            }
            ok &= c.count_within(
                kp.key("femoral_cuts"),
                k.femoral_cuts,
                3..=5,
                "must be 3, 4 or 5",
            );
            if ok && k.anterior_mm <= k.posterior_mm {
                c.problems.push(Problem::num(
                    kp.key("anterior_mm"),
                    k.anterior_mm,
                    format!(
                        "must lie anterior of the posterior cut (posterior_mm = {})",
                        crate::bounds::fmt_num(k.posterior_mm)
                    ),
                ));
                ok = false;
            }
            if ok && k.femoral_cuts > 3 && k.chamfer_mm <= 0.0 {
                c.problems.push(Problem::num(
                    kp.key("chamfer_mm"),
                    k.chamfer_mm,
                    "must be positive with chamfer cuts (femoral_cuts 4 or 5)",
                ));
                ok = false;
            }
            if !ok {
                return None;
            }
            let knee = crate::planning::knee::TotalKnee {
                distal: k.distal_mm * 1e-3,
                anterior: k.anterior_mm * 1e-3,
                posterior: k.posterior_mm * 1e-3,
                chamfer: k.chamfer_mm * 1e-3,
                femoral_cuts: k.femoral_cuts,
                tibial: k.tibial_mm * 1e-3,
                tibial_slope_rad: k.tibial_slope_deg.to_radians(),
            };
            let planes = match knee.planes() {
                Ok(p) => p,
                Err(e) => {
                    c.problems
                        .push(Problem::missing(kp.clone(), format!("cannot be cut: {e}")));
                    return None;
                }
            };
            let Some(plane) = planes.iter().find(|p| p.name == k.cut) else {
                let names: Vec<&str> = planes.iter().map(|p| p.name).collect();
                c.problems.push(Problem::at(
                    kp.key("cut"),
                    format!("\"{}\"", k.cut),
                    format!(
                        "is not a cut of this knee (with femoral_cuts = {}: {})",
                        k.femoral_cuts,
                        names.join(", ")
                    ),
                ));
                return None;
            };
            let bone_from_knee = pose(k.origin_mm, k.rpy_deg);
            // The removed side: {p : −n·(p − point) ≤ 0}, moved into the bone's frame.
            let normal = bone_from_knee.rotation * (-plane.normal.into_inner());
            let point = bone_from_knee * plane.point;
            Some(vec![Piece::HalfSpace {
                normal: Unit::new_normalize(normal),
                offset: normal.dot(&point.coords),
            }])
        }
        RegionPieceSpec::LabelVolume {
            file,
            values,
            spacing_mm,
        } => {
            let lp = at.key("label_volume");
            let mut ok = c.positive_max(lp.key("spacing_mm"), *spacing_mm, 100.0, "mm");
            if !values.iter().all(|v| v.is_finite()) {
                c.problems.push(Problem::at(
                    lp.key("values"),
                    crate::bounds::fmt_nums(values),
                    "must be two finite numbers, the lowest and the highest value inside",
                ));
                ok = false;
            } else if values[0] > values[1] {
                c.problems.push(Problem::at(
                    lp.key("values"),
                    crate::bounds::fmt_nums(values),
                    "the lowest value is above the highest",
                ));
                ok = false;
            }
            let ct = super::nifti::nifti_ct(c, &lp.key("file"), file, base, assets)?;
            let volume = ct.volume?;
            if !ok {
                return None;
            }
            match label_grid(&volume, *values, *spacing_mm) {
                Ok(g) => Some(vec![Piece::Grid(g)]),
                Err(e) => {
                    c.problems
                        .push(Problem::at(lp.key("file"), format!("\"{file}\""), e));
                    None
                }
            }
        }
        RegionPieceSpec::MeshObj { file, spacing_mm } => {
            let mp = at.key("mesh_obj");
            if !c.positive_max(mp.key("spacing_mm"), *spacing_mm, 100.0, "mm") {
                return None;
            }
            let fail = |c: &mut Checker, msg: String| {
                c.problems
                    .push(Problem::at(mp.key("file"), format!("\"{file}\""), msg));
            };
            let source = match base.resolve(file, &[], "mesh") {
                Ok(s) => s,
                Err(e) => {
                    fail(c, e);
                    return None;
                }
            };
            let shown = source.display_path().display().to_string();
            let text = match source.read(MAX_OBJ_BYTES) {
                Ok(t) => t,
                Err(e) => {
                    fail(c, format!("{shown}: {e}"));
                    return None;
                }
            };
            assets.add(&source, &text);
            let (vertices, triangles) = match read_obj(&text) {
                Ok(m) => m,
                Err(e) => {
                    fail(c, format!("{shown}: {e}"));
                    return None;
                }
            };
            match SdfGrid::from_mesh(
                &vertices,
                &triangles,
                spacing_mm * 1e-3,
                2.0 * spacing_mm * 1e-3,
            ) {
                Ok(g) => Some(vec![Piece::Grid(g)]),
                Err(e) => {
                    fail(c, format!("{shown}: {e}"));
                    None
                }
            }
        }
    }
}

/// The distance grid of the voxels of `volume` whose value is in `values`: the inside
/// voxels' box (their faces, in the volume's world, mm) with two cells of margin, sampled
/// every `spacing_mm` at the nearest voxel (any voxel size or orientation), in metres.
fn label_grid(
    volume: &crate::imaging::volume::Volume<f32>,
    values: [f64; 2],
    spacing_mm: f64,
) -> Result<SdfGrid, String> {
    let inside = |v: f32| (values[0]..=values[1]).contains(&f64::from(v));
    let dims = volume.dims();
    let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
    let mut any = false;
    for (n, v) in volume.data().iter().enumerate() {
        if inside(*v) {
            let ijk = [
                n % dims[0],
                (n / dims[0]) % dims[1],
                n / (dims[0] * dims[1]),
            ];
            for a in 0..3 {
                lo[a] = lo[a].min(ijk[a]);
                hi[a] = hi[a].max(ijk[a]);
            }
            any = true;
        }
    }
    if !any {
        let range = volume
            .finite_range()
            .map_or("none finite".to_string(), |(a, b)| format!("{a} to {b}"));
        return Err(format!(
            "no voxel has a value in [{}, {}] (its values: {range})",
            crate::bounds::fmt_num(values[0]),
            crate::bounds::fmt_num(values[1])
        ));
    }
    let (mut min, mut max) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for corner in 0..8 {
        let pick = |a: usize| {
            if corner & (1 << a) == 0 {
                lo[a] as f64 - 0.5
            } else {
                hi[a] as f64 + 0.5
            }
        };
        let w = volume
            .world_of(&Point3::new(pick(0), pick(1), pick(2)))
            .coords;
        min = min.inf(&w);
        max = max.sup(&w);
    }
    let margin = 2.0 * spacing_mm;
    let origin = min - Vector3::repeat(margin);
    let cells = (max - min + Vector3::repeat(2.0 * margin)) / spacing_mm;
    let n = cells.map(|c| c.ceil() as usize + 1);
    let total = n.iter().try_fold(1usize, |acc, &k| acc.checked_mul(k));
    if total.is_none_or(|t| t > MAX_LABEL_CELLS) {
        return Err(format!(
            "its labelled box ({:.0} × {:.0} × {:.0} mm) at spacing_mm = {} needs more than {MAX_LABEL_CELLS} cells: give a larger spacing",
            max.x - min.x,
            max.y - min.y,
            max.z - min.z,
            crate::bounds::fmt_num(spacing_mm)
        ));
    }
    let mut mask = Vec::with_capacity(n.x * n.y * n.z);
    for k in 0..n.z {
        for j in 0..n.y {
            for i in 0..n.x {
                let p = origin + Vector3::new(i as f64, j as f64, k as f64) * spacing_mm;
                mask.push(volume.at_world(&Point3::from(p)).is_some_and(inside));
            }
        }
    }
    SdfGrid::from_mask(
        &mask,
        [n.x, n.y, n.z],
        Point3::from(origin * 1e-3),
        spacing_mm * 1e-3,
    )
    .map_err(|e| e.to_string())
}

/// A mesh's vertices and its triangles by vertex index.
pub(super) type TriangleMesh = (Vec<Point3<f64>>, Vec<[usize; 3]>);

/// The vertices (mm → m) and triangles of a Wavefront OBJ (`v` and `f` lines; polygons fan
/// into triangles; `f` indices may carry `/vt/vn` and count from 1, or from the end when
/// negative).
pub(super) fn read_obj(text: &str) -> Result<TriangleMesh, String> {
    let mut v = Vec::new();
    let mut t = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let xyz: Vec<f64> = words
                    .take(3)
                    .map(|w| w.parse().unwrap_or(f64::NAN))
                    .collect();
                if xyz.len() != 3 || xyz.iter().any(|x| !x.is_finite() || x.abs() > 1e6) {
                    return Err(format!(
                        "line {}: a vertex needs three finite numbers (mm)",
                        n + 1
                    ));
                }
                v.push(Point3::new(xyz[0], xyz[1], xyz[2]) * 1e-3);
            }
            Some("f") => {
                let mut idx = Vec::new();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let k: i64 = first
                        .parse()
                        .map_err(|_| format!("line {}: `{w}` is not a vertex index", n + 1))?;
                    let i = if k > 0 {
                        k as usize - 1
                    } else if k < 0 && (-k) as usize <= v.len() {
                        v.len() - (-k) as usize
                    } else {
                        return Err(format!("line {}: vertex index {k} out of range", n + 1));
                    };
                    if i >= v.len() {
                        return Err(format!("line {}: vertex index {k} out of range", n + 1));
                    }
                    idx.push(i);
                }
                if idx.len() < 3 {
                    return Err(format!(
                        "line {}: a face needs at least three vertices",
                        n + 1
                    ));
                }
                for k in 1..idx.len() - 1 {
                    t.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
        if t.len() > 2_000_000 {
            return Err("more than 2 million triangles".into());
        }
    }
    if t.is_empty() {
        return Err("no faces".into());
    }
    Ok((v, t))
}

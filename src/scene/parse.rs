//! The typed reading of a scene: each `[scene]`, `[[robot]]`, `[[body]]`, `[[task]]` and
//! `[[expect]]` entry is deserialised on its own, so a wrong type in one entry rejects that
//! entry and the others are still checked (serde stops at the first error of a document).
//! Unknown keys get a "did you mean", a wrong enum value the list of allowed ones.

use serde::de::DeserializeOwned;

use crate::scene::Problem;
use crate::scene::keypath::{KeyPath, Seg};
use crate::scene::schema::*;
use crate::text::closest;

/// The entries of a scene that deserialised, each with its index in the file.
#[derive(Clone, Debug)]
pub(super) struct Parsed {
    pub scene: SceneSection,
    pub robot: Vec<(usize, RobotSection)>,
    pub body: Vec<(usize, BodySection)>,
    pub task: Vec<(usize, TaskSection, StackSection)>,
    pub expect: Vec<(usize, ExpectSection)>,
    pub patient: Option<PatientSection>,
    /// The `[patient]` table was there but did not deserialise.
    pub patient_rejected: bool,
    pub tool: Vec<(usize, ToolSection)>,
    pub tracker: Vec<(usize, TrackerSection)>,
    /// `[[tracker]]` entries of `kind = "magnetic"`.
    pub magnetic: Vec<(usize, MagneticTrackerSection)>,
    pub imager: Vec<(usize, ImagerSection)>,
    pub calibration: Vec<(usize, CalibrationSection)>,
    pub digitise: Vec<(usize, DigitiseSection)>,
    pub hand: Vec<(usize, HandSection)>,
    pub force_sensor: Vec<(usize, ForceSensorSection)>,
    /// `[plan]`, when it deserialised.
    pub plan: Option<PlanSection>,
    /// Ids (as far as they could be read) of robots and bodies that did not deserialise:
    /// references to them are not reported again.
    pub rejected_ids: Vec<String>,
}

impl Parsed {
    /// The ids of the scene's CT scanners (`ct_slice` imagers): a plan on their slices is
    /// written in their image coordinates.
    pub(super) fn scanners(&self) -> Vec<&str> {
        self.imager
            .iter()
            .filter(|(_, x)| x.kind == crate::scene::schema::ImagerKindSpec::CtSlice)
            .map(|(_, x)| x.id.as_str())
            .collect()
    }
}

/// Deserialises every entry of `text` (valid TOML), collecting the problems.
pub(super) fn parse(text: &str) -> (Option<Parsed>, Vec<Problem>) {
    let mut problems = Vec::new();
    let table: toml::Table = match toml::from_str(text) {
        Ok(t) => t,
        Err(e) => {
            problems.push(Problem::missing(
                KeyPath::root(),
                format!("not valid TOML: {}", e.message().trim()),
            ));
            return (None, problems);
        }
    };
    let root = KeyPath::root();
    let top = fields_of::<SceneFile>();
    for key in table.keys() {
        if !top.contains(&key.as_str()) {
            problems.push(unknown_key(root.key(key), top));
        }
    }
    let mut rejected_ids = Vec::new();
    let scene = match table.get("scene") {
        Some(v) => typed::<SceneSection>(v, &root.key("scene"), &mut problems),
        None => {
            problems.push(Problem::missing(
                root.key("scene"),
                "the [scene] table is missing (name, duration_s, …)",
            ));
            None
        }
    };
    let list = |key: &str, problems: &mut Vec<Problem>| -> Vec<(usize, toml::Value)> {
        match table.get(key) {
            None => Vec::new(),
            Some(toml::Value::Array(a)) => a.iter().cloned().enumerate().collect(),
            Some(other) => {
                problems.push(Problem::at(
                    root.key(key),
                    shown(other),
                    format!("must be a list of tables, written [[{key}]]"),
                ));
                Vec::new()
            }
        }
    };
    let robot_values = list("robot", &mut problems);
    let body_values = list("body", &mut problems);
    let expect_values = list("expect", &mut problems);
    let tool_values = list("tool", &mut problems);
    let tracker_values = list("tracker", &mut problems);
    let imager_values = list("imager", &mut problems);
    let calibration_values = list("calibration", &mut problems);
    let digitise_values = list("digitise", &mut problems);
    let hand_values = list("hand", &mut problems);
    let force_values = list("force_sensor", &mut problems);
    let hand = entries(
        hand_values,
        &root.key("hand"),
        &mut problems,
        &mut rejected_ids,
    );
    let force_sensor = entries(
        force_values,
        &root.key("force_sensor"),
        &mut problems,
        &mut rejected_ids,
    );
    let tool = entries(
        tool_values,
        &root.key("tool"),
        &mut problems,
        &mut rejected_ids,
    );
    // Each tracker kind has its own table; the kind picks it.
    let (magnetic_values, tracker_values): (Vec<_>, Vec<_>) = tracker_values
        .into_iter()
        .partition(|(_, v)| v.get("kind").and_then(|k| k.as_str()) == Some("magnetic"));
    let tracker = entries(
        tracker_values,
        &root.key("tracker"),
        &mut problems,
        &mut rejected_ids,
    );
    let magnetic = entries(
        magnetic_values,
        &root.key("tracker"),
        &mut problems,
        &mut rejected_ids,
    );
    let imager = entries(
        imager_values,
        &root.key("imager"),
        &mut problems,
        &mut rejected_ids,
    );
    let calibration = entries(
        calibration_values,
        &root.key("calibration"),
        &mut problems,
        &mut rejected_ids,
    );
    let digitise = entries(
        digitise_values,
        &root.key("digitise"),
        &mut problems,
        &mut rejected_ids,
    );
    let (patient, patient_rejected) = match table.get("patient") {
        None => (None, false),
        Some(v) => match typed::<PatientSection>(v, &root.key("patient"), &mut problems) {
            Some(p) => (Some(p), false),
            None => (None, true),
        },
    };
    let robot = entries(
        robot_values,
        &root.key("robot"),
        &mut problems,
        &mut rejected_ids,
    );
    let body = entries(
        body_values,
        &root.key("body"),
        &mut problems,
        &mut rejected_ids,
    );
    let expect = entries(
        expect_values,
        &root.key("expect"),
        &mut problems,
        &mut Vec::new(),
    );
    if table.contains_key("controller") {
        problems.push(Problem::missing(root.key("controller"), OLD_CONTROLLER));
    }
    let plan = table
        .get("plan")
        .and_then(|v| typed::<PlanSection>(v, &root.key("plan"), &mut problems));
    let mut task = Vec::new();
    for (i, mut v) in list("task", &mut problems) {
        let at = root.key("task").index(i);
        // The stack's keys are shared by every executor: read apart from the executor's own.
        let mut stack_table = toml::Table::new();
        if let Some(t) = v.as_table_mut() {
            for k in StackSection::keys() {
                if let Some(x) = t.remove(k) {
                    stack_table.insert(k.to_string(), x);
                }
            }
        }
        let stack = typed::<StackSection>(&toml::Value::Table(stack_table), &at, &mut problems);
        let parsed = match v.get("executor").map(|e| e.as_str()) {
            Some(Some("joint_trajectory")) => typed(&v, &at, &mut problems).map(TaskSection::Joint),
            Some(Some("cartesian_path")) => typed(&v, &at, &mut problems).map(TaskSection::Path),
            Some(Some("carm_aim")) => typed(&v, &at, &mut problems).map(TaskSection::Aim),
            Some(Some("virtual_wall")) => typed(&v, &at, &mut problems).map(TaskSection::Wall),
            Some(Some("master_console")) => typed(&v, &at, &mut problems).map(TaskSection::Console),
            Some(Some("replication")) => {
                typed(&v, &at, &mut problems).map(TaskSection::Replication)
            }
            Some(other) => {
                problems.push(Problem::at(
                    at.key("executor"),
                    other.map_or_else(|| shown(&v["executor"]), |s| format!("\"{s}\"")),
                    format!("must be one of {}", executors()),
                ));
                None
            }
            None => {
                problems.push(Problem::missing(
                    at.key("executor"),
                    format!("a task needs executor = one of {}", executors()),
                ));
                None
            }
        };
        match (parsed, stack) {
            (Some(t), Some(stack)) => task.push((i, t, stack)),
            // Its device's metrics are not reported as unknown again.
            _ => {
                if let Some(d) = v.get("device").and_then(|d| d.as_str()) {
                    rejected_ids.push(d.to_string());
                }
            }
        }
    }
    let parsed = scene.map(|scene| Parsed {
        scene,
        robot,
        body,
        task,
        expect,
        patient,
        patient_rejected,
        tool,
        tracker,
        magnetic,
        imager,
        calibration,
        digitise,
        hand,
        force_sensor,
        plan,
        rejected_ids,
    });
    hint_missing_fields(&mut problems);
    (parsed, problems)
}

/// The executors a `[[task]]` may name, as messages list them (from the kind enum).
pub(crate) fn executors() -> String {
    crate::text::backticked(&crate::control::TaskKind::NAMES)
}

/// Every key of a `[[task]]`: those of each executor's section and the stack's
/// ([`StackSection::keys`]), read from the schema, so that a kind added there gets its
/// hints here.
fn task_keys() -> &'static [&'static str] {
    static KEYS: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
        let mut keys: Vec<&'static str> = Vec::new();
        for k in fields_of::<JointTaskSection>()
            .iter()
            .chain(fields_of::<PathTaskSection>())
            .chain(fields_of::<AimTaskSection>())
            .chain(fields_of::<WallTaskSection>())
            .chain(fields_of::<ConsoleTaskSection>())
            .chain(fields_of::<ReplicationTaskSection>())
            .copied()
            .chain(StackSection::keys())
        {
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        keys
    });
    &KEYS
}
/// Every key of a `[[task]]` waypoint: a joint waypoint's and a tool pose's, from the schema.
fn waypoint_keys() -> &'static [&'static str] {
    static KEYS: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
        let mut keys: Vec<&'static str> = fields_of::<WaypointSpec>().to_vec();
        for k in fields_of::<PoseWaypoint>() {
            if !keys.contains(k) {
                keys.push(k);
            }
        }
        keys
    });
    &KEYS
}

/// What a scene written for medrob ≤ 0.1 is told about its `[controller]`.
const OLD_CONTROLLER: &str = "`[controller]` is gone: control tasks are `[[task]]` entries, \
each naming the device it commands. Write one per robot: `[[task]]` with `device = \"lbr\"` (was \
`robot` in [[controller.trajectory]]), `executor = \"joint_trajectory\"` (was `mode`; \
`\"cartesian_path\"` for [[controller.path]], `\"carm_aim\"` for [[controller.aim]]), \
`rate_hz = 250` (was [controller] rate_hz), and its `waypoints` (or `targets`) as before";

/// Deserialises the entries of a `[[table]]` list at `at`; the ids of those that fail go to
/// `rejected`.
fn entries<T: DeserializeOwned>(
    values: Vec<(usize, toml::Value)>,
    at: &KeyPath,
    problems: &mut Vec<Problem>,
    rejected: &mut Vec<String>,
) -> Vec<(usize, T)> {
    let mut out = Vec::new();
    for (i, v) in values {
        match typed(&v, &at.index(i), problems) {
            Some(x) => out.push((i, x)),
            None => {
                if let Some(id) = v.get("id").and_then(|x| x.as_str()) {
                    rejected.push(id.to_string());
                }
            }
        }
    }
    out
}

/// Deserialises one entry; its unknown keys and its type errors become problems. After a
/// type error the entry is rejected, but deserialisation goes on with a placeholder of the
/// right type in place of the bad (or missing) value, so every type error of the entry is
/// reported at once; what the placeholders themselves would cause is not.
fn typed<T: DeserializeOwned>(
    value: &toml::Value,
    at: &KeyPath,
    problems: &mut Vec<Problem>,
) -> Option<T> {
    let mut value = value.clone();
    let mut placed: Vec<KeyPath> = Vec::new();
    let mut unknown_seen: Vec<KeyPath> = Vec::new();
    let mut failed = false;
    for _ in 0..32 {
        let (result, unknown) = attempt::<T>(&value);
        // Keys inside a value that is wrong as a whole (`size_m = [.., { a = 1 }]`) are noise.
        let wrong = result
            .as_ref()
            .err()
            .map(|e| KeyPath::from_serde_path(e.path()));
        for rel in unknown {
            let noise = wrong
                .as_ref()
                .is_some_and(|w| !w.0.is_empty() && rel.starts_with(w))
                || placed.iter().any(|p| rel.starts_with(p));
            if noise || unknown_seen.contains(&rel) {
                continue;
            }
            unknown_seen.push(rel.clone());
            let path = join(at, &rel);
            let known = known_keys(&path);
            problems.push(unknown_key(path, known));
        }
        let e = match result {
            Ok(t) => return (!failed).then_some(t),
            Err(e) => e,
        };
        failed = true;
        let rel = KeyPath::from_serde_path(e.path());
        let raw = e.inner().message().trim().to_string();
        let missing = raw
            .strip_prefix("missing field `")
            .and_then(|r| r.split('`').next())
            .map(str::to_string);
        let target = match &missing {
            Some(k) => rel.key(k),
            None => rel.clone(),
        };
        if !placed.iter().any(|p| target.starts_with(p)) {
            problems.push(type_problem::<T>(&value, at, &rel, &raw));
        }
        if !place_holder::<T>(&mut value, &target) {
            return None;
        }
        placed.push(target);
    }
    None
}

/// One attempt at the whole entry, with the unknown keys it met.
fn attempt<T: DeserializeOwned>(
    value: &toml::Value,
) -> (
    Result<T, serde_path_to_error::Error<toml::de::Error>>,
    Vec<KeyPath>,
) {
    let mut unknown = Vec::new();
    let result = {
        let mut on_unknown = |p: serde_ignored::Path<'_>| unknown.push(KeyPath::from_ignored(&p));
        let de = serde_ignored::Deserializer::new(value.clone(), &mut on_unknown);
        serde_path_to_error::deserialize(de)
    };
    (result, unknown)
}

/// The problem for a type error at `rel` with serde's message `raw`: the value as written,
/// and the allowed values of an enum.
fn type_problem<T: DeserializeOwned>(
    value: &toml::Value,
    at: &KeyPath,
    rel: &KeyPath,
    raw: &str,
) -> Problem {
    let mut message = plain_types(raw);
    let found = get_at(value, rel).map(shown);
    if !message.contains("expected one of")
        && let Some(variants) = probe_variants::<T>(value, rel)
    {
        message = format!("must be one of {variants}");
    } else if let Some(v) = message.strip_prefix("unknown variant ") {
        // "unknown variant `x`, expected one of `a`, `b`": the value is shown already.
        message = match v.split_once(", expected ") {
            Some((_, rest)) => format!("must be {rest}"),
            None => message.clone(),
        };
    } else if let Some(v) = message.strip_prefix("unknown field `") {
        // A strict table's unknown key: the nearest of the keys it takes, as elsewhere.
        let field = v.split('`').next().unwrap_or("");
        let known: Vec<&str> = v
            .split_once("expected one of ")
            .map(|(_, list)| list.split('`').skip(1).step_by(2).collect())
            .unwrap_or_default();
        if let Some(near) = closest(field, known.iter().copied()) {
            message = format!("unknown key; did you mean `{near}`?");
        }
    }
    let path = join(at, rel);
    match found {
        Some(v) if !message.starts_with("missing field") => Problem::at(path, v, message),
        _ => Problem::missing(path, message),
    }
}

/// Puts a value of the type the entry wants at `target` (an enum's first variant, a number,
/// a string, `[x, y, z]`, a table…): the first candidate that moves the error elsewhere.
fn place_holder<T: DeserializeOwned>(value: &mut toml::Value, target: &KeyPath) -> bool {
    use toml::Value as V;
    let Some((last, parent)) = target.0.split_last() else {
        return false;
    };
    // An enum's first allowed value, from the same probe the messages use.
    let variant =
        probe_enum::<T>(value, parent, last).and_then(|v| Some(v.split('`').nth(1)?.to_string()));
    let mut candidates: Vec<V> = variant.into_iter().map(V::String).collect();
    candidates.extend([
        V::Float(1.0),
        V::Integer(1),
        V::String("x".into()),
        V::Array(vec![V::Float(1.0); 3]),
        V::Array(Vec::new()),
        V::Boolean(false),
        V::Table(toml::Table::new()),
    ]);
    for c in candidates {
        let mut trial = value.clone();
        if !set_at(&mut trial, parent, last, c) {
            return false;
        }
        let moved = match serde_path_to_error::deserialize::<_, T>(trial.clone()) {
            Ok(_) => true,
            Err(e) => {
                let p = KeyPath::from_serde_path(e.path());
                let m = e.inner().message();
                // Still at (or inside) the placeholder: the wrong type for it.
                !(p.starts_with(target)
                    || (m.starts_with("missing field")
                        && target.0.split_last().map(|x| x.1) == Some(&p.0[..])))
            }
        };
        if moved {
            *value = trial;
            return true;
        }
    }
    false
}

fn set_at(value: &mut toml::Value, parent: &[Seg], last: &Seg, new: toml::Value) -> bool {
    let Some(node) = get_at_mut(value, &KeyPath(parent.to_vec())) else {
        return false;
    };
    match (node, last) {
        (toml::Value::Table(t), Seg::Key(k)) => {
            t.insert(k.clone(), new);
            true
        }
        (toml::Value::Array(a), Seg::Index(i)) if *i < a.len() => {
            a[*i] = new;
            true
        }
        _ => false,
    }
}

/// serde's type names as a scene author knows them ("expected f64" → "expected a number").
fn plain_types(m: &str) -> String {
    let mut out = m.to_string();
    for (from, to) in [
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected i64", "expected a whole number"),
        ("expected a sequence", "expected an array"),
        ("expected a map", "expected a table"),
    ] {
        if let Some(rest) = out.strip_suffix(from) {
            out = format!("{rest}{to}");
        }
    }
    if let Some(i) = out.find("expected struct ") {
        out.truncate(i);
        out.push_str("expected a table");
    }
    out
}

/// For a wrong value of an enum-typed key (`kind = 5`), the allowed values: the same entry
/// with that value replaced by an impossible string makes serde list them.
fn probe_variants<T: DeserializeOwned>(value: &toml::Value, rel: &KeyPath) -> Option<String> {
    let (last, parent) = rel.0.split_last()?;
    probe_enum::<T>(value, parent, last)
}

/// serde's list of allowed values (`` `a`, `b` ``) for the key `parent.last` of an entry,
/// read by setting it to an impossible string; None when the key is not an enum.
fn probe_enum<T: DeserializeOwned>(
    value: &toml::Value,
    parent: &[Seg],
    last: &Seg,
) -> Option<String> {
    let mut probe = value.clone();
    if !set_at(
        &mut probe,
        parent,
        last,
        toml::Value::String("\u{0}".into()),
    ) {
        return None;
    }
    let e = serde_path_to_error::deserialize::<_, T>(probe).err()?;
    let at = KeyPath(parent.iter().cloned().chain([last.clone()]).collect());
    if KeyPath::from_serde_path(e.path()) != at {
        return None;
    }
    let m = e.inner().message().to_string();
    m.split_once("expected one of ")
        .map(|(_, v)| v.trim().to_string())
}

fn join(a: &KeyPath, b: &KeyPath) -> KeyPath {
    KeyPath(a.0.iter().chain(&b.0).cloned().collect())
}

fn get_at<'a>(v: &'a toml::Value, path: &KeyPath) -> Option<&'a toml::Value> {
    path.0.iter().try_fold(v, |v, seg| match seg {
        Seg::Key(k) => v.get(k.as_str()),
        Seg::Index(i) => v.get(*i),
        Seg::Id(_) => None,
    })
}

fn get_at_mut<'a>(v: &'a mut toml::Value, path: &KeyPath) -> Option<&'a mut toml::Value> {
    path.0.iter().try_fold(v, |v, seg| match seg {
        Seg::Key(k) => v.get_mut(k.as_str()),
        Seg::Index(i) => v.get_mut(*i),
        Seg::Id(_) => None,
    })
}

/// A value as messages show it: its TOML text, shortened.
fn shown(v: &toml::Value) -> String {
    let s = match v {
        toml::Value::Float(f) => crate::bounds::fmt_num(*f),
        other => other.to_string(),
    };
    if s.chars().count() > 60 {
        format!("{}…", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}

fn unknown_key(path: KeyPath, known: &[&'static str]) -> Problem {
    let hint = match path.0.last() {
        Some(Seg::Key(k)) => closest(k, known.iter().copied()),
        _ => None,
    };
    let message = match hint {
        // A key of another variant of the table (a pose waypoint's `xyz_m` in a joint plan).
        Some(h) if path.0.last() == Some(&Seg::Key(h.to_string())) => match path.0.first() {
            Some(Seg::Key(k)) if k == "tracker" => {
                "not a key of this entry (it belongs to another tracker kind's table)".to_string()
            }
            _ => "not a key of this entry (it belongs to another executor's table)".to_string(),
        },
        Some(h) => format!("unknown key; did you mean `{h}`?"),
        None if known.is_empty() => {
            "unknown key (a typo?); see the scene-file reference in README.md".to_string()
        }
        None => format!("unknown key; expected one of: {}", known.join(", ")),
    };
    Problem::missing(path, message)
}

/// "missing field `kind`" next to an unknown `kiand` in the same table says so.
fn hint_missing_fields(problems: &mut [Problem]) {
    let unknown: Vec<(KeyPath, String)> = problems
        .iter()
        .filter(|p| p.message.starts_with("unknown key"))
        .filter_map(|p| match p.key_path.0.split_last() {
            Some((Seg::Key(k), parent)) => Some((KeyPath(parent.to_vec()), k.clone())),
            _ => None,
        })
        .collect();
    for p in problems.iter_mut() {
        let Some(field) = p
            .message
            .strip_prefix("missing field `")
            .and_then(|r| r.split('`').next())
            .map(str::to_string)
        else {
            continue;
        };
        if let Some((_, typo)) = unknown
            .iter()
            .find(|(parent, k)| *parent == p.key_path && closest(k, [field.as_str()]).is_some())
        {
            p.message = format!("missing field `{field}` (is `{typo}` a typo of it?)");
        }
    }
}

/// The keys a table at `path` may have (for "did you mean").
fn known_keys(path: &KeyPath) -> &'static [&'static str] {
    let keys: Vec<&str> = path
        .0
        .iter()
        .filter_map(|s| match s {
            Seg::Key(k) => Some(k.as_str()),
            Seg::Index(_) | Seg::Id(_) => None,
        })
        .collect();
    let parent = &keys[..keys.len().saturating_sub(1)];
    match parent {
        [] => fields_of::<SceneFile>(),
        ["scene"] => fields_of::<SceneSection>(),
        ["robot"] => fields_of::<RobotSection>(),
        ["robot" | "body", "base" | "tool" | "pose"] => fields_of::<PoseSpec>(),
        ["robot", "servo"] => fields_of::<ServoSection>(),
        ["body"] => fields_of::<BodySection>(),
        ["body", "shape"] => fields_of::<ShapeSpec>(),
        ["body", "motion"] => fields_of::<MotionSpec>(),
        ["body", "metal"] => fields_of::<MetalSection>(),
        ["body", "ct"] => fields_of::<BodyCtSection>(),
        ["body", "motion", "points"] => fields_of::<MotionPoint>(),
        ["task"] => task_keys(),
        ["task", "waypoints"] => waypoint_keys(),
        ["task", "targets"] => fields_of::<AimTarget>(),
        ["task", "image_guided"] => fields_of::<ImageGuidedSection>(),
        ["task", "hold_when_stale"] => fields_of::<HoldWhenStaleSection>(),
        ["task", "motion_compensation"] => fields_of::<MotionCompensationSection>(),
        ["task", "motion_compensation", "prediction"] => fields_of::<PredictionSection>(),
        ["task", "motion_compensation", "latency_calibration"] => {
            fields_of::<LatencyCalibrationSection>()
        }
        ["task", "beam_enable"] => fields_of::<BeamEnableSection>(),
        ["task", "point_registration"] => fields_of::<PointRegistrationSection>(),
        ["task", "follow_reference"] => fields_of::<FollowReferenceSection>(),
        ["expect"] => fields_of::<ExpectSection>(),
        ["patient"] => fields_of::<PatientSection>(),
        ["patient", "pose"] | ["tool" | "tracker", "pose"] => fields_of::<PoseSpec>(),
        ["patient", "breathing"] => fields_of::<BreathingSection>(),
        ["patient", "shift"] => fields_of::<ShiftSection>(),
        ["patient", "random_shifts"] => fields_of::<RandomShiftsSection>(),
        ["tool"] => fields_of::<ToolSection>(),
        ["tracker"] => tracker_keys(),
        ["imager"] => fields_of::<ImagerSection>(),
        ["calibration"] => fields_of::<CalibrationSection>(),
        ["digitise"] => fields_of::<DigitiseSection>(),
        ["digitise", "swipe"] => fields_of::<SwipeSection>(),
        _ => &[],
    }
}

/// Every key of a `[[tracker]]`, of any kind.
fn tracker_keys() -> &'static [&'static str] {
    static KEYS: std::sync::LazyLock<Vec<&'static str>> = std::sync::LazyLock::new(|| {
        let mut keys: Vec<&'static str> = fields_of::<TrackerSection>().to_vec();
        for k in fields_of::<MagneticTrackerSection>() {
            if !keys.contains(k) {
                keys.push(k);
            }
        }
        keys
    });
    &KEYS
}

/// The field names of a `#[derive(Deserialize)]` struct, read from the derive itself (it
/// hands them to `deserialize_struct`), so the hints never drift from the schema.
fn fields_of<T: DeserializeOwned>() -> &'static [&'static str] {
    use serde::de::{Error as _, Visitor};
    struct Introspect<'a>(&'a mut &'static [&'static str]);
    impl<'de> serde::Deserializer<'de> for Introspect<'_> {
        type Error = serde::de::value::Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Self::Error> {
            Err(Self::Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> Result<V::Value, Self::Error> {
            *self.0 = fields;
            Err(Self::Error::custom("fields read"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map enum
            identifier ignored_any
        }
    }
    let mut fields: &'static [&'static str] = &[];
    let _ = T::deserialize(Introspect(&mut fields));
    fields
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problems(text: &str) -> Vec<String> {
        parse(text)
            .1
            .iter()
            .map(|p| format!("{} = {:?}: {}", p.key_path, p.value, p.message))
            .collect()
    }

    #[test]
    fn every_entry_is_checked_and_hints_are_given() {
        let p = problems(
            "[scene]\nname = \"x\"\nduration_s = 1\n\n[[body]]\nid = \"a\"\nkind = 5\nshape = { kind = \"box\", size_m = [1, 1, 1] }\n\n[[body]]\nid = \"b\"\nkiand = \"static\"\nshape = { kind = \"box\", size_m = [1, 1, 1], raduis_m = 1 }\n",
        );
        let all = p.join("\n");
        assert!(
            all.contains(
                "body[0].kind = Some(\"5\"): must be one of `static`, `kinematic`, `dynamic`"
            ),
            "{all}"
        );
        assert!(
            all.contains("body[1].kiand = None: unknown key; did you mean `kind`?"),
            "{all}"
        );
        assert!(
            all.contains("body[1].shape.raduis_m = None: unknown key; did you mean `radius_m`?"),
            "{all}"
        );
        assert!(
            all.contains("missing field `kind` (is `kiand` a typo of it?)"),
            "{all}"
        );
        assert!(fields_of::<ShapeSpec>().contains(&"size_m"));
    }

    #[test]
    fn every_type_error_of_an_entry_is_reported() {
        let p = problems(
            "[scene]\nname = \"x\"\nduration_s = 1\n\n[[body]]\nid = 7\nkind = 5\nshape = { kind = \"box\", size_m = [1, 1] }\nfriction = \"high\"\n",
        );
        let all = p.join("\n");
        for want in [
            "body[0].id = Some(\"7\"): invalid type: integer `7`, expected a string",
            "body[0].kind = Some(\"5\"): must be one of",
            "body[0].shape.size_m = Some(\"[1, 1]\"): expected 3 numbers",
            "body[0].friction = Some(\"\\\"high\\\"\"): invalid type: string \"high\", expected a number",
        ] {
            assert!(all.contains(want), "{want}\nin\n{all}");
        }
        assert_eq!(p.len(), 4, "{all}");
        // A missing table is one problem, not one per key the placeholder lacks.
        let p = problems(
            "[scene]\nname = \"x\"\nduration_s = 1\n\n[[body]]\nid = \"a\"\nkind = \"static\"\n",
        );
        assert_eq!(p.len(), 1, "{p:?}");
    }

    #[test]
    fn fixed_length_arrays_take_exactly_three_numbers() {
        let base =
            "[scene]\nname = \"x\"\nduration_s = 1\n\n[[body]]\nid = \"a\"\nkind = \"static\"\n";
        for bad in [
            "[0.1, 0.1, 0.1, nan, \"junk\", {a=1}]",
            "[0.1, 0.1]",
            "[0.1, 0.1, \"x\"]",
            "5",
        ] {
            let text = format!("{base}shape = {{ kind = \"box\", size_m = {bad} }}\n");
            let p = problems(&text).join("\n");
            assert!(p.contains("body[0].shape.size_m"), "{bad}: {p}");
            assert!(p.contains("3 numbers"), "{bad}: {p}");
        }
        let ok = format!("{base}shape = {{ kind = \"box\", size_m = [1, 0.5, 2] }}\n");
        assert!(problems(&ok).is_empty(), "{:?}", problems(&ok));
    }

    /// The task's key lists come from the schema and the kind enums: the stack's keys are
    /// exactly `StackSection`'s fields, each kind's name is its table's key (and the
    /// scene sees the table as given), and every executor name is a `ControlModeSpec`.
    #[test]
    fn the_task_keys_and_kind_names_agree_with_the_schema() {
        use crate::control::TaskKind;
        use crate::control::stack::{CorrectorKind, SafetyKind};
        let mut fields: Vec<&str> = fields_of::<StackSection>().to_vec();
        let mut keys: Vec<&str> = StackSection::keys().collect();
        fields.sort();
        keys.sort();
        assert_eq!(fields, keys);
        for name in CorrectorKind::NAMES.iter().chain(&SafetyKind::NAMES) {
            assert!(task_keys().contains(name), "{name}");
            assert!(!StackSection::default().has_table(name), "{name}");
        }
        let Ok(given) = toml::from_str::<StackSection>("hold_when_stale = { tool = \"probe\" }\n")
        else {
            panic!("a stack with a hold_when_stale table does not parse");
        };
        assert!(given.has_table("hold_when_stale"));
        assert!(!given.has_table("image_guided"));
        for name in TaskKind::NAMES {
            let mode: Result<ControlModeSpec, _> =
                serde::Deserialize::deserialize(serde::de::value::StrDeserializer::<
                    serde::de::value::Error,
                >::new(name));
            assert!(mode.is_ok(), "{name} is not a ControlModeSpec");
        }
        // The AimTask's `imager` was missing from the hand-written list this replaced.
        for key in [
            "device",
            "executor",
            "rate_hz",
            "waypoints",
            "targets",
            "imager",
        ] {
            assert!(task_keys().contains(&key), "{key}");
        }
        let p = problems(
            "[scene]\nname = \"x\"\nduration_s = 1\n\n[[task]]\ndevice = \"c\"\nexecutor = \"carm_aim\"\nimagr = \"i\"\ntargets = []\n",
        )
        .join("\n");
        assert!(p.contains("did you mean `imager`"), "{p}");
    }
}

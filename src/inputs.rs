//! Inputs written into the room between steps (design.md §2.1; as MuJoCo's `ctrl`, `mocap`
//! and `xfrc_applied`): a pose (a hand holding a master's handle), a wrench (a hand pushing
//! on a handle) or a switch (a clutch pedal). Each channel has one writer: a hand of the
//! scene ([`crate::sources::hand`]), or the outside (a test, a log being replayed, later a
//! network client) through `Simulation::set_input`. The values are part of the run's
//! state, so a run replays bit for bit from its [`InputLog`]. Plain data every layer may use.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// The farthest a pose input may be from the room's origin (m): a room is not larger.
pub const MAX_POSITION_M: f64 = 1e3;
/// The largest force (N) or moment (N·m) a wrench input may have.
pub const MAX_WRENCH: f64 = 1e6;

/// One input's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InputValue {
    /// `world_from_hand`.
    Pose(Isometry3<f64>),
    /// A force (N) and a moment (N·m) in the world frame, acting at the handle's point.
    Wrench {
        /// Force.
        force: Vector3<f64>,
        /// Moment about the handle's point.
        moment: Vector3<f64>,
    },
    /// A pedal or a button: pressed or not.
    Switch(bool),
}

/// What a channel carries.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// [`InputValue::Pose`].
    Pose,
    /// [`InputValue::Wrench`].
    Wrench,
    /// [`InputValue::Switch`].
    Switch,
}

impl InputKind {
    /// The name used in logs and messages.
    pub fn name(self) -> &'static str {
        match self {
            InputKind::Pose => "pose",
            InputKind::Wrench => "wrench",
            InputKind::Switch => "switch",
        }
    }
}

impl InputValue {
    /// Its kind.
    pub fn kind(&self) -> InputKind {
        match self {
            InputValue::Pose(_) => InputKind::Pose,
            InputValue::Wrench { .. } => InputKind::Wrench,
            InputValue::Switch(_) => InputKind::Switch,
        }
    }

    /// Whether it is a value the room can take: every number finite, a pose's position
    /// within [`MAX_POSITION_M`] of the room's origin, a wrench's parts within
    /// [`MAX_WRENCH`].
    pub fn is_valid(&self) -> bool {
        match self {
            InputValue::Pose(p) => {
                p.translation
                    .vector
                    .iter()
                    .all(|v| v.abs() <= MAX_POSITION_M)
                    && p.rotation.coords.iter().all(|v| v.is_finite())
            }
            InputValue::Wrench { force, moment } => force
                .iter()
                .chain(moment.iter())
                .all(|v| v.abs() <= MAX_WRENCH),
            InputValue::Switch(_) => true,
        }
    }

    /// Its numbers as a flat list (pose: x y z qx qy qz qw; wrench: fx fy fz mx my mz;
    /// switch: 0 or 1), for logs and digests.
    pub fn numbers(&self) -> Vec<f64> {
        match self {
            InputValue::Pose(p) => {
                let t = p.translation.vector;
                let q = p.rotation.coords;
                vec![t.x, t.y, t.z, q.x, q.y, q.z, q.w]
            }
            InputValue::Wrench { force, moment } => {
                force.iter().chain(moment.iter()).copied().collect()
            }
            InputValue::Switch(b) => vec![f64::from(u8::from(*b))],
        }
    }

    /// The value of `kind` from [`Self::numbers`]; None if the count is wrong, a number is
    /// not finite, a quaternion is not unit (within 1e-6) or a switch not 0 or 1 (a
    /// quaternion is taken as written, so a logged value returns bit for bit).
    pub fn from_numbers(kind: InputKind, v: &[f64]) -> Option<Self> {
        let value = match (kind, v) {
            (InputKind::Pose, [x, y, z, qx, qy, qz, qw]) => {
                let q = Quaternion::new(*qw, *qx, *qy, *qz);
                // Logged values are unit to rounding; anything else is not a rotation.
                if !((q.norm() - 1.0).abs() <= 1e-6) {
                    return None;
                }
                InputValue::Pose(Isometry3::from_parts(
                    Translation3::new(*x, *y, *z),
                    UnitQuaternion::new_unchecked(q),
                ))
            }
            (InputKind::Wrench, [fx, fy, fz, mx, my, mz]) => InputValue::Wrench {
                force: Vector3::new(*fx, *fy, *fz),
                moment: Vector3::new(*mx, *my, *mz),
            },
            (InputKind::Switch, [b]) if *b == 0.0 || *b == 1.0 => InputValue::Switch(*b == 1.0),
            _ => return None,
        };
        value.is_valid().then_some(value)
    }
}

/// An input channel of the model.
#[derive(Clone, Debug, PartialEq)]
pub struct InputModel {
    /// Scene id (`<hand>` for a hand's channel, `<hand>.clutch` for its pedal).
    pub id: String,
    /// What it carries.
    pub kind: InputKind,
    /// Who writes it.
    pub writer: InputWriter,
    /// A command to a task (a target pose a navigation system sends,
    /// `[[task]] target.input`): controllers read it through the inbox. A hand's channels
    /// are not commands: a hand acts on the devices, and controllers see it through sensors.
    pub command: bool,
}

/// Who writes a channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputWriter {
    /// Motion source `k` (a hand).
    Source(usize),
    /// The outside: `Simulation::set_input` (a test, a replayed log).
    External,
}

/// One logged change of an input.
#[derive(Clone, Debug, PartialEq)]
pub struct InputRecord {
    /// The tick from which the value holds.
    pub tick: u64,
    /// The channel index.
    pub channel: usize,
    /// The value.
    pub value: InputValue,
}

/// Every change of every input in a run, in order: what replaying the run needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InputLog {
    /// The changes.
    pub records: Vec<InputRecord>,
}

impl InputLog {
    /// Logs `value` for `channel` at `tick` if it differs from the last one logged.
    pub fn note(
        &mut self,
        tick: u64,
        channel: usize,
        value: &InputValue,
        last: &mut Option<InputValue>,
    ) {
        if last.as_ref() != Some(value) {
            self.records.push(InputRecord {
                tick,
                channel,
                value: *value,
            });
            *last = Some(*value);
        }
    }

    /// As JSON lines: `{"tick": n, "input": "<id>", "kind": "pose", "value": [..]}`.
    pub fn to_json_lines(&self, channels: &[InputModel]) -> String {
        let mut out = String::new();
        for r in &self.records {
            let id = channels.get(r.channel).map_or("?", |c| c.id.as_str());
            let line = serde_json::json!({
                "tick": r.tick,
                "input": id,
                "kind": r.value.kind().name(),
                "value": r.value.numbers(),
            });
            out.push_str(&line.to_string());
            out.push('\n');
        }
        out
    }

    /// Reads [`Self::to_json_lines`] back against the model's channels: an error names the
    /// line and what is wrong with it.
    pub fn from_json_lines(text: &str, channels: &[InputModel]) -> Result<Self, String> {
        let mut records = Vec::new();
        let mut last_tick = 0;
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let at = |why: String| format!("line {}: {why}", i + 1);
            let v: serde_json::Value =
                serde_json::from_str(line).map_err(|e| at(format!("not JSON ({e})")))?;
            let tick = v["tick"]
                .as_u64()
                .ok_or_else(|| at("\"tick\" must be a whole number".into()))?;
            if tick < last_tick {
                return Err(at(format!(
                    "tick {tick} is before the previous line's tick {last_tick}: the log must be in tick order"
                )));
            }
            last_tick = tick;
            let id = v["input"]
                .as_str()
                .ok_or_else(|| at("\"input\" must name an input".into()))?;
            let channel = channels
                .iter()
                .position(|c| c.id == id)
                .ok_or_else(|| at(format!("the scene has no input \"{id}\"")))?;
            let kind = channels[channel].kind;
            let numbers: Vec<f64> = v["value"]
                .as_array()
                .ok_or_else(|| at("\"value\" must be a list of numbers".into()))?
                .iter()
                .map(|x| x.as_f64().unwrap_or(f64::NAN))
                .collect();
            let value = InputValue::from_numbers(kind, &numbers).ok_or_else(|| {
                at(format!(
                    "{numbers:?} is not a {} value for \"{id}\": {}",
                    kind.name(),
                    match kind {
                        InputKind::Pose =>
                            "7 numbers, x y z (m, within 1000 m) and a unit quaternion qx qy qz qw",
                        InputKind::Wrench =>
                            "6 numbers, fx fy fz (N) and mx my mz (N·m), each within 1e6",
                        InputKind::Switch => "one number, 0 or 1",
                    }
                ))
            })?;
            records.push(InputRecord {
                tick,
                channel,
                value,
            });
        }
        Ok(Self { records })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_reads_back_bit_for_bit() {
        let channels = vec![
            InputModel {
                id: "hand".into(),
                kind: InputKind::Pose,
                writer: InputWriter::External,
                command: false,
            },
            InputModel {
                id: "hand.clutch".into(),
                kind: InputKind::Switch,
                writer: InputWriter::External,
                command: false,
            },
            InputModel {
                id: "push".into(),
                kind: InputKind::Wrench,
                writer: InputWriter::External,
                command: false,
            },
        ];
        let mut log = InputLog::default();
        let mut last = [None, None, None];
        let pose = InputValue::Pose(Isometry3::from_parts(
            Translation3::new(0.1 + 1e-17, -0.3, 1.0 / 3.0),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        ));
        log.note(0, 0, &pose, &mut last[0]);
        log.note(1, 0, &pose, &mut last[0]);
        log.note(1, 1, &InputValue::Switch(true), &mut last[1]);
        log.note(
            2,
            2,
            &InputValue::Wrench {
                force: Vector3::new(1.0 / 7.0, 2.0, -3.0),
                moment: Vector3::zeros(),
            },
            &mut last[2],
        );
        assert_eq!(log.records.len(), 3);
        let text = log.to_json_lines(&channels);
        let back = InputLog::from_json_lines(&text, &channels).unwrap();
        assert_eq!(back, log);
        for bad in [
            "{\"tick\": 0, \"input\": \"nope\", \"value\": [1]}",
            "{\"tick\": 0, \"input\": \"hand.clutch\", \"value\": [0.5]}",
            "{\"tick\": 0, \"input\": \"push\", \"value\": [1, 2]}",
            "{\"tick\": -1, \"input\": \"push\", \"value\": [1, 2, 3, 4, 5, 6]}",
            "not json",
        ] {
            let e = InputLog::from_json_lines(bad, &channels).unwrap_err();
            assert!(e.starts_with("line 1:"), "{e}");
        }
        let out_of_order = "{\"tick\": 5, \"input\": \"hand.clutch\", \"value\": [1]}\n{\"tick\": 4, \"input\": \"hand.clutch\", \"value\": [0]}";
        assert!(
            InputLog::from_json_lines(out_of_order, &channels)
                .unwrap_err()
                .starts_with("line 2")
        );
    }
}

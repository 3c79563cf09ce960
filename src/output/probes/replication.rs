//! Motion replication (mode 5; spec planning-replication-control.md §4.7 (a)–(e)) against
//! the truth. The replicator: its tool against the pose commanded (tracking), the tool's
//! path (its mean distance from its centroid: a circle's radius), the tremor left at the tool
//! against the master's (the largest amplitude in the 8–12 Hz band, Hann-windowed, over the
//! run after the clutch engaged and the filter settled), the speed limit. The console: the
//! safety clamp, and with force feedback the force the master's torques render, recovered
//! from the applied torques by the statics inverse (`J^{−T} τ`, Theorem 9.1), against what
//! the console asked (consistency), against `−k_f` times the true contact force at the tool
//! (error), and the gain the hand feels (the least-squares ratio of that applied force to
//! the contact's: a drive cut to its torque limits renders less than asked).

use nalgebra::Vector3;

use crate::control::TaskKind;
use crate::control::TaskState;
use crate::engine::Observation;
use crate::events::RunEvent;
use crate::ids::{RobotId, TaskId};
use crate::model::Model;

use super::{MetricMap, Probe, SeriesSpec};

/// The tremor band measured (Hz).
const BAND_HZ: [f64; 2] = [8.0, 12.0];
/// Time after the clutch engages before the tool's path counts (s): the filter's warm-up
/// and the arm's settling.
const SETTLE_S: f64 = 1.0;

/// The largest amplitude of `x` (one axis, sampled at `fs`) in `band`, by a Hann-windowed
/// DFT on a 0.05-Hz grid (the window keeps a large slow motion from leaking into the band).
pub fn band_amplitude(x: &[f64], fs: f64, band: [f64; 2]) -> f64 {
    let n = x.len();
    if n < 16 {
        return f64::NAN;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let w: Vec<f64> = (0..n)
        .map(|k| 0.5 - 0.5 * (std::f64::consts::TAU * k as f64 / (n - 1) as f64).cos())
        .collect();
    let wsum: f64 = w.iter().sum();
    let mut best = 0.0f64;
    let steps = ((band[1] - band[0]) / 0.05).round() as usize;
    for s in 0..=steps {
        let f = band[0] + s as f64 * 0.05;
        let om = std::f64::consts::TAU * f / fs;
        let (mut re, mut im) = (0.0, 0.0);
        for (k, (v, wk)) in x.iter().zip(&w).enumerate() {
            let (sn, cs) = (om * k as f64).sin_cos();
            re += (v - mean) * wk * cs;
            im -= (v - mean) * wk * sn;
        }
        best = best.max(2.0 * (re * re + im * im).sqrt() / wsum);
    }
    best
}

/// Measures one replicator.
#[derive(Clone, Debug)]
pub struct ReplicationProbe {
    task: TaskId,
    robot: RobotId,
    master: Option<RobotId>,
    scale: f64,
    engaged_at: Option<f64>,
    tool: Vec<Vector3<f64>>,
    master_path: Vec<Vector3<f64>>,
    track_sq: f64,
    track_n: u64,
    track_max: f64,
    track_now_mm: f64,
    clutch_events: u64,
    /// With a motion compensator: the target's body, and the relative motion.
    target: Option<crate::ids::BodyId>,
    relative: Option<Relative>,
    relative_now_mm: f64,
    /// Where the tool, the master and the target were when the clutch engaged, and the
    /// displacements since (the master's, and the tool's against the target ÷ s; mm).
    engaged_from: Option<[Vector3<f64>; 3]>,
    paths_now_mm: [f64; 6],
}

/// The tool's motion against the moving target (spec §4.7 (f)), from the time the
/// compensator placed the target (or the clutch engaged, without one) plus the settling:
/// the tool less the scaled master command less the target (zero spread when the tool
/// rides the target), against the target's own motion (what a tool that only follows the
/// master shows). Sums about the first sample, so millimetres are not lost in metres.
#[derive(Clone, Debug)]
struct Relative {
    from_s: f64,
    origin: [Vector3<f64>; 2],
    sum: [Vector3<f64>; 2],
    sum_sq: [f64; 2],
    n: u64,
}

impl Relative {
    fn add(&mut self, sample: [Vector3<f64>; 2]) {
        if self.n == 0 {
            self.origin = sample;
        }
        for k in 0..2 {
            let d = sample[k] - self.origin[k];
            self.sum[k] += d;
            self.sum_sq[k] += d.norm_squared();
        }
        self.n += 1;
    }

    /// The RMS spread about the mean (mm) of relative (0) and target (1) motion.
    fn rms_mm(&self, k: usize) -> f64 {
        if self.n < 2 {
            return f64::NAN;
        }
        let n = self.n as f64;
        let mean = self.sum[k] / n;
        ((self.sum_sq[k] / n - mean.norm_squared()).max(0.0)).sqrt() * 1e3
    }
}

impl ReplicationProbe {
    /// For task `task`.
    pub fn new(model: &Model, task: TaskId) -> Self {
        let t = &model.tasks[task.index()];
        let compensated = t.correctors.iter().any(|c| {
            matches!(
                c,
                crate::control::stack::CorrectorKind::MotionCompensation(_)
            )
        });
        let target = model
            .patient
            .as_ref()
            .filter(|_| compensated)
            .and_then(|p| {
                p.of_role(crate::sources::patient::Role::Target)
                    .find_map(|i| p.structures[i].body)
            });
        let (master, scale) = match &t.kind {
            TaskKind::Replication(p) => (
                model.tasks.get(p.master.index()).map(|m| m.device),
                p.scaling.scale,
            ),
            _ => (None, f64::NAN),
        };
        Self {
            task,
            robot: t.device,
            master,
            scale,
            engaged_at: None,
            tool: Vec::new(),
            master_path: Vec::new(),
            track_sq: 0.0,
            track_n: 0,
            track_max: 0.0,
            track_now_mm: f64::NAN,
            clutch_events: 0,
            target,
            relative: None,
            relative_now_mm: f64::NAN,
            engaged_from: None,
            paths_now_mm: [f64::NAN; 6],
        }
    }
}

impl Probe for ReplicationProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.tasks[self.task.index()].id;
        for m in [
            "tracking_rms_mm",
            "tracking_max_mm",
            "tool_radius_mm",
            "tool_tremor_mm",
            "master_tremor_mm",
            "tremor_ratio",
            "speed_limited",
            "clutch_events",
        ] {
            out.push(format!("{id}.{m}"));
        }
        if self.target.is_some() {
            for m in [
                "relative_rms_mm",
                "target_motion_rms_mm",
                "compensation_ratio",
            ] {
                out.push(format!("{id}.{m}"));
            }
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        for e in view.events() {
            if let RunEvent::Clutch { task, engaged } = e
                && *task == self.task
            {
                self.clutch_events += 1;
                if *engaged && self.engaged_at.is_none() {
                    self.engaged_at = Some(view.t_s());
                }
            }
        }
        let Some(t0) = self.engaged_at else { return };
        let tool = view.world_from_tool(self.robot).translation.vector;
        let master = self.master.map_or(Vector3::zeros(), |m| {
            view.world_from_tool(m).translation.vector
        });
        let goal = self
            .target
            .map_or(Vector3::zeros(), |b| view.body_pose(b).translation.vector);
        let from = *self.engaged_from.get_or_insert([tool, master, goal]);
        let m = (master - from[1]) * 1e3;
        let t = ((tool - from[0]) - (goal - from[2])) * 1e3 / self.scale;
        self.paths_now_mm = [m.x, m.y, m.z, t.x, t.y, t.z];
        if let TaskState::Replication(s) = view.task_state(self.task)
            && let Some(target) = s.last_target
        {
            let e = (tool - target.translation.vector).norm() * 1e3;
            self.track_now_mm = e;
            if view.t_s() >= t0 + SETTLE_S {
                self.track_sq += e * e;
                self.track_n += 1;
                self.track_max = self.track_max.max(e);
            }
        }
        if let (Some(body), TaskState::Replication(s)) = (self.target, view.task_state(self.task))
            && let (Some(_), Some(scaled)) = (s.correction_at_anchor, s.last_scaled)
        {
            let now = view.t_s();
            let r = self.relative.get_or_insert_with(|| Relative {
                from_s: now + SETTLE_S,
                origin: [Vector3::zeros(); 2],
                sum: [Vector3::zeros(); 2],
                sum_sq: [0.0; 2],
                n: 0,
            });
            let goal = view.body_pose(body).translation.vector;
            let rel = tool - scaled.translation.vector - goal;
            if view.t_s() >= r.from_s {
                r.add([rel, goal]);
                self.relative_now_mm = ((rel - r.origin[0]) - r.sum[0] / r.n as f64).norm() * 1e3;
            }
        }
        if view.t_s() >= t0 + SETTLE_S {
            self.tool.push(tool);
            if let Some(m) = self.master {
                self.master_path
                    .push(view.world_from_tool(m).translation.vector);
            }
        }
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().tasks[self.task.index()].id;
        let mut put = |k: &str, v: f64| {
            out.insert(format!("{id}.{k}"), v);
        };
        put(
            "tracking_rms_mm",
            if self.track_n > 0 {
                (self.track_sq / self.track_n as f64).sqrt()
            } else {
                f64::NAN
            },
        );
        put(
            "tracking_max_mm",
            if self.track_n > 0 {
                self.track_max
            } else {
                f64::NAN
            },
        );
        let n = self.tool.len();
        let radius = if n > 0 {
            let c: Vector3<f64> = self.tool.iter().sum::<Vector3<f64>>() / n as f64;
            self.tool.iter().map(|p| (p - c).norm()).sum::<f64>() / n as f64 * 1e3
        } else {
            f64::NAN
        };
        put("tool_radius_mm", radius);
        let fs = view.model().sim.physics_hz;
        let band = |path: &[Vector3<f64>]| -> f64 {
            (0..3)
                .map(|a| {
                    let x: Vec<f64> = path.iter().map(|p| p[a] * 1e3).collect();
                    band_amplitude(&x, fs, BAND_HZ)
                })
                .fold(f64::NAN, f64::max)
        };
        let tool_tremor = band(&self.tool);
        let master_tremor = band(&self.master_path);
        put("tool_tremor_mm", tool_tremor);
        put("master_tremor_mm", master_tremor);
        put("tremor_ratio", tool_tremor / (self.scale * master_tremor));
        let limited = match view.task_state(self.task) {
            TaskState::Replication(s) => s.speed_limited as f64,
            _ => f64::NAN,
        };
        put("speed_limited", limited);
        put("clutch_events", self.clutch_events as f64);
        if self.target.is_some() {
            let (rel, goal) = self
                .relative
                .as_ref()
                .map_or((f64::NAN, f64::NAN), |r| (r.rms_mm(0), r.rms_mm(1)));
            put("relative_rms_mm", rel);
            put("target_motion_rms_mm", goal);
            put("compensation_ratio", rel / goal);
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        let id = &model.tasks[self.task.index()].id;
        out.push(format!("metrics/replication/{id}/tracking_mm").into());
        if self.target.is_some() {
            out.push(format!("metrics/replication/{id}/relative_to_target_mm").into());
        }
        for name in [
            "master_x",
            "master_y",
            "master_z",
            "tool_x_over_scale",
            "tool_y_over_scale",
            "tool_z_over_scale",
        ] {
            out.push(format!("metrics/replication_paths/{id}/{name}_mm").into());
        }
        SeriesSpec::commanded_joints(&model.robots[self.robot.index()], out);
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        out.push(self.track_now_mm);
        if self.target.is_some() {
            out.push(self.relative_now_mm);
        }
        out.extend(self.paths_now_mm);
        super::sample_commanded_joints(view, self.robot, out);
    }

    fn panels(&self) -> &'static [(&'static str, &'static str)] {
        &[
            ("replicator tracking (mm)", "metrics/replication"),
            (
                "since the clutch: master, and tool ÷ scale less the target's motion (mm)",
                "metrics/replication_paths",
            ),
        ]
    }
}

/// Measures one master console.
#[derive(Clone, Debug)]
pub struct ConsoleProbe {
    task: TaskId,
    robot: RobotId,
    /// The replicator whose tool force is fed back, and k_f.
    feedback: Option<(RobotId, f64)>,
    /// The gravity the console compensates (its torques are taken out of the applied ones).
    gravity: Option<Vector3<f64>>,
    consistency_max: f64,
    force_sq: f64,
    force_n: u64,
    force_now: f64,
    contact_ticks: u64,
    /// Σ rendered·(−f) and Σ |f|² over contact: the least-squares gain the hand feels.
    felt: f64,
    contact_sq: f64,
}

impl ConsoleProbe {
    /// For task `task`.
    pub fn new(model: &Model, task: TaskId) -> Self {
        let t = &model.tasks[task.index()];
        let (feedback, gravity) = match &t.kind {
            TaskKind::Console(p) => (
                p.feedback.as_ref().map(|f| (f.replicator, f.gain)),
                p.gravity,
            ),
            _ => (None, None),
        };
        Self {
            task,
            robot: t.device,
            feedback,
            gravity,
            consistency_max: 0.0,
            force_sq: 0.0,
            force_n: 0,
            force_now: f64::NAN,
            contact_ticks: 0,
            felt: 0.0,
            contact_sq: 0.0,
        }
    }
}

impl Probe for ConsoleProbe {
    fn names(&self, model: &Model, out: &mut Vec<String>) {
        let id = &model.tasks[self.task.index()].id;
        for m in [
            "clamps",
            "torque_saturated_s",
            "force_error_rms_n",
            "torque_force_consistency_n",
            "felt_force_ratio",
            "contact_s",
        ] {
            out.push(format!("{id}.{m}"));
        }
    }

    fn observe(&mut self, view: &Observation<'_>) {
        let Some((replicator, gain)) = self.feedback else {
            return;
        };
        let TaskState::Console(s) = view.task_state(self.task) else {
            return;
        };
        if !s.published {
            return;
        }
        let robot = &view.model().robots[self.robot.index()];
        // At the joints the console measured (the torques were computed there).
        let q = &s.feedback_q;
        let mut felt_force = None;
        // The torques the master's drive applies (as cut by the device), less what holds the
        // master's weight, turned back into the force at its tool by J^{−T}: what the hand
        // feels, against what the console meant it to feel.
        if let Ok(j) = robot.world_jacobian(q)
            && q.len() == j.ncols()
        {
            let applied = &view.device(self.robot).torque;
            let held = match self.gravity {
                Some(g) => robot.gravity_torques(q, &g).ok(),
                None => Some(nalgebra::DVector::zeros(q.len())),
            };
            if let Some(held) = held
                && applied.len() == q.len()
            {
                let tau = nalgebra::DVector::from_column_slice(applied) - held;
                if let Ok(w) = crate::kinematics::statics::wrench_from_torques(&j, &tau) {
                    self.consistency_max = self
                        .consistency_max
                        .max((w.wrench.force - s.rendered_force).norm());
                    felt_force = Some(w.wrench.force);
                }
            }
        }
        let contact = view.load(replicator).contact_force();
        if contact.norm() > 0.0 {
            self.contact_ticks += 1;
        }
        // What the hand feels is what the drive applies (a torque cut to its limit renders
        // less than the console asked).
        if let Some(felt) = felt_force
            && contact.norm() > 0.0
        {
            let want = -contact * gain;
            self.felt -= felt.dot(&contact);
            self.contact_sq += contact.norm_squared();
            let e = (felt - want).norm();
            self.force_now = e;
            self.force_sq += e * e;
            self.force_n += 1;
        }
    }

    fn series(&self, model: &Model, out: &mut Vec<SeriesSpec>) {
        if self.feedback.is_some() {
            let id = &model.tasks[self.task.index()].id;
            out.push(format!("metrics/forces/{id}/rendered_n").into());
        }
        SeriesSpec::commanded_joints(&model.robots[self.robot.index()], out);
    }

    fn sample(&self, view: &Observation<'_>, out: &mut Vec<f64>) {
        if self.feedback.is_some() {
            out.push(match view.task_state(self.task) {
                TaskState::Console(s) => s.rendered_force.norm(),
                _ => f64::NAN,
            });
        }
        super::sample_commanded_joints(view, self.robot, out);
    }

    fn finish(&self, view: &Observation<'_>, _completed: bool, out: &mut MetricMap) {
        let id = &view.model().tasks[self.task.index()].id;
        let mut put = |k: &str, v: f64| {
            out.insert(format!("{id}.{k}"), v);
        };
        let clamps = match view.task_state(self.task) {
            TaskState::Console(s) => s.clamps as f64,
            _ => f64::NAN,
        };
        put("clamps", clamps);
        put(
            "torque_saturated_s",
            view.device(self.robot).torque_saturated_ticks as f64 * view.dt_s(),
        );
        let fed = self.feedback.is_some();
        put(
            "force_error_rms_n",
            if self.force_n > 0 {
                (self.force_sq / self.force_n as f64).sqrt()
            } else {
                f64::NAN
            },
        );
        put(
            "torque_force_consistency_n",
            if fed { self.consistency_max } else { f64::NAN },
        );
        put(
            "felt_force_ratio",
            if self.contact_sq > 0.0 {
                self.felt / self.contact_sq
            } else {
                f64::NAN
            },
        );
        put("contact_s", self.contact_ticks as f64 * view.dt_s());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn band_amplitude_sees_a_small_tremor_beside_a_large_slow_motion() {
        let fs = 960.0;
        let x: Vec<f64> = (0..9600)
            .map(|k| {
                let t = k as f64 / fs;
                2.0 * (std::f64::consts::TAU * 0.5 * t).cos()
                    + 0.001 * (std::f64::consts::TAU * 10.0 * t).sin()
            })
            .collect();
        let a = band_amplitude(&x, fs, BAND_HZ);
        assert!((a - 0.001).abs() < 1e-4, "{a}");
        let slow: Vec<f64> = x.iter().map(|v| v - 0.001 * 0.0).collect();
        let only_slow: Vec<f64> = (0..9600)
            .map(|k| 2.0 * (std::f64::consts::TAU * 0.5 * k as f64 / fs).cos())
            .collect();
        assert!(band_amplitude(&only_slow, fs, BAND_HZ) < 1e-5);
        assert!(band_amplitude(&slow[..8], fs, BAND_HZ).is_nan());
    }
}

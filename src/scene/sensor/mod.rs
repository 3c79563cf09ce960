//! The scene's sensor sections, one file per kind (`optical.rs` for `[[tracker]]`,
//! `imager.rs` for `[[imager]]`), and what every kind shares, checked and compiled once
//! here: when it samples (a rate, a period, or on request), its latency and its dropout
//! bursts ([`Timing`] → [`SensorTiming`]). A device's encoders are built here too.

pub(super) mod force;
pub(super) mod imager;
pub(super) mod magnetic;
pub(super) mod optical;
pub(super) mod stereotaxy;

use crate::bounds::{self, fmt_num};
use crate::clock::{Schedule, Tick, ticks_at};
use crate::ids::{RobotId, ToolId};
use crate::model::{RobotModel, ToolModel};
use crate::scene::Problem;
use crate::scene::keypath::KeyPath;
use crate::sensors::encoders::Encoders;
use crate::sensors::{Dropout, SensorKind, SensorModel};

use super::check::Checker;

/// When a sensor samples, as its section says.
pub(super) enum Cadence {
    /// At `rate_hz` (Hz), at most `max_hz` and at most the physics rate.
    Rate {
        /// The rate written (or its default).
        rate_hz: f64,
        /// The highest rate the kind takes (Hz).
        max_hz: f64,
    },
    /// Every `period_s` (s, default `default_s`), or only when a controller asks.
    Period {
        /// The period written, if any.
        period_s: Option<f64>,
        /// The period when none is written (s).
        default_s: f64,
        /// It samples only on request (then no period may be written).
        on_request: bool,
    },
}

/// The keys every sensor section shares, as written.
pub(super) struct Timing {
    /// When it samples.
    pub cadence: Cadence,
    /// `latency_ms`: measurement to delivery (ms).
    pub latency_ms: f64,
    /// The longest latency the kind takes (ms).
    pub max_latency_ms: f64,
    /// `dropout_probability` and `dropout_mean_samples`, for kinds that drop samples.
    pub dropout: Option<(f64, f64)>,
}

/// The shared part of a compiled sensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct SensorTiming {
    schedule: Schedule,
    latency_ticks: Tick,
    dropout: Option<Dropout>,
    on_request: bool,
}

impl SensorTiming {
    /// The sensor `id` of kind `kind` with this timing.
    pub fn sensor(self, id: String, kind: SensorKind) -> SensorModel {
        SensorModel {
            id,
            schedule: self.schedule,
            latency_ticks: self.latency_ticks,
            dropout: self.dropout,
            on_request: self.on_request,
            kind,
        }
    }
}

/// Checks the shared keys of the section at `at` (problems named by their key) and
/// compiles them; None if one is out of range.
pub(super) fn timing(
    c: &mut Checker,
    at: &KeyPath,
    t: &Timing,
    physics_hz: f64,
    duration_s: f64,
) -> Option<SensorTiming> {
    let (mut ok, schedule, on_request) = match t.cadence {
        Cadence::Rate { rate_hz, max_hz } => {
            let mut ok = c.positive_max(at.key("rate_hz"), rate_hz, max_hz, "Hz");
            if ok && rate_hz > physics_hz {
                c.problems.push(Problem::num(
                    at.key("rate_hz"),
                    rate_hz,
                    format!("exceeds physics_hz = {}", fmt_num(physics_hz)),
                ));
                ok = false;
            }
            (ok, ok.then(|| Schedule::new(rate_hz, physics_hz)), false)
        }
        Cadence::Period {
            period_s,
            default_s,
            on_request,
        } => {
            let mut ok = true;
            if on_request && period_s.is_some() {
                c.problems.push(Problem::missing(
                    at.key("period_s"),
                    "an imager on request has no period: give period_s or on_request = true, not both",
                ));
                ok = false;
            }
            let period_s = period_s.unwrap_or(default_s);
            ok &= c.positive_max(at.key("period_s"), period_s, bounds::MAX_TIME_S, "s");
            if ok && !on_request && period_s > duration_s {
                c.problems.push(Problem::num(
                    at.key("period_s"),
                    period_s,
                    format!(
                        "is longer than the run (duration_s = {}): no image would be taken after the first",
                        fmt_num(duration_s)
                    ),
                ));
                ok = false;
            }
            if ok && period_s * physics_hz < 1.0 {
                c.problems.push(Problem::num(
                    at.key("period_s"),
                    period_s,
                    format!(
                        "is shorter than one physics step (physics_hz = {})",
                        fmt_num(physics_hz)
                    ),
                ));
                ok = false;
            }
            (
                ok,
                ok.then(|| Schedule::new(1.0 / period_s, physics_hz)),
                on_request,
            )
        }
    };
    ok &= c.non_negative_max(at.key("latency_ms"), t.latency_ms, t.max_latency_ms, "ms");
    let mut dropout = None;
    if let Some((probability, mean_samples)) = t.dropout {
        ok &= c.non_negative_max(at.key("dropout_probability"), probability, 1.0, "");
        let mean_ok = c.positive_max(at.key("dropout_mean_samples"), mean_samples, 1e6, "samples");
        if mean_ok && mean_samples < 1.0 {
            c.problems.push(Problem::num(
                at.key("dropout_mean_samples"),
                mean_samples,
                "must be at least 1 sample",
            ));
        }
        ok &= mean_ok && mean_samples >= 1.0;
        dropout = (probability > 0.0).then_some(Dropout {
            probability,
            mean_samples,
        });
    }
    Some(SensorTiming {
        schedule: schedule.filter(|_| ok)?,
        latency_ticks: ticks_at(t.latency_ms * 1e-3, physics_hz),
        dropout,
        on_request,
    })
}

/// The joint encoders of every robot, sensor i reading robot i, at the physics rate
/// `hz`, without latency or dropout.
pub(super) fn encoders<'a>(
    robots: impl Iterator<Item = &'a RobotModel>,
    hz: f64,
) -> Vec<SensorModel> {
    robots
        .enumerate()
        .map(|(i, r)| {
            SensorTiming {
                schedule: Schedule::new(hz, hz),
                latency_ticks: 0,
                dropout: None,
                on_request: false,
            }
            .sensor(
                format!("{}.encoders", r.id),
                SensorKind::Encoders(Encoders {
                    robot: RobotId::from_index(i),
                }),
            )
        })
        .collect()
}

/// The tools a tracker at `at` follows: those named in `names`, or every tool it can
/// follow when none are named. `cannot` says why a tool is not one it can follow; a tool
/// in `rejected` had its problem reported already.
pub(super) fn pick_tools(
    c: &mut Checker,
    at: KeyPath,
    tools: &[ToolModel],
    names: Option<&Vec<String>>,
    rejected: &[String],
    cannot: impl Fn(&ToolModel) -> Option<&'static str>,
) -> Vec<ToolId> {
    let Some(list) = names else {
        return (0..tools.len())
            .filter(|&j| cannot(&tools[j]).is_none())
            .map(ToolId::from_index)
            .collect();
    };
    list.iter()
        .enumerate()
        .filter_map(|(k, n)| match tools.iter().position(|x| &x.id == n) {
            Some(_) if list[..k].contains(n) => {
                c.problems.push(Problem::at(
                    at.index(k),
                    format!("\"{n}\""),
                    "is listed twice",
                ));
                None
            }
            Some(j) => match cannot(&tools[j]) {
                Some(why) => {
                    c.problems
                        .push(Problem::at(at.index(k), format!("\"{n}\""), why));
                    None
                }
                None => Some(ToolId::from_index(j)),
            },
            None if rejected.contains(n) => None,
            None => {
                c.problems.push(Problem::at(
                    at.index(k),
                    format!("\"{n}\""),
                    "no [[tool]] has this id",
                ));
                None
            }
        })
        .collect()
}

//! Sensors (style.md §6 "Sensor"; design.md §2.1): each kind samples the room through the
//! read-only [`WorldView`] and returns a [`Sample`]; what the kinds share is written once
//! here: the schedule, the latency queue (the sample of tick n reaches the inbox at
//! n + latency, through [`LatencyQueue`], the type the servo uses too), and the seeded
//! noise and dropout streams, drawn once per sample attempt so that changing one never
//! shifts the other. Kinds: joint encoders of a device ([`encoders`]).

pub mod encoders;

use rand_chacha::ChaCha8Rng;

use crate::clock::{LatencyQueue, Schedule, ScheduleCursor, Stamped, Tick};
use crate::engine::WorldView;

/// One attempt to measure: a reading, or why there is none.
#[derive(Clone, Debug, PartialEq)]
pub enum Sample<R> {
    /// A reading.
    Ok(R),
    /// Nothing to see: line of sight blocked or out of the working volume.
    Occluded,
    /// The device dropped the sample (a dropout burst).
    Dropped,
}

/// What sensors deliver, by kind.
#[derive(Clone, Debug, PartialEq)]
pub enum Reading {
    /// Joint positions of a device (rad / m).
    Joints(Vec<f64>),
}

/// The random streams of one sensor (style.md §6 "Determinism": one per purpose).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorRngs {
    /// Measurement noise.
    pub noise: ChaCha8Rng,
    /// Dropout decisions.
    pub dropout: ChaCha8Rng,
}

/// The contract of a sensor kind: a pure function of the view at tick `n` and the streams.
pub trait Sensor {
    /// Samples the room at tick `n`, reusing `spare` (a delivered reading handed back) when
    /// it can.
    fn sample(
        &self,
        view: &WorldView<'_>,
        n: Tick,
        rngs: &mut SensorRngs,
        spare: Option<Reading>,
    ) -> Sample<Reading>;
}

/// The kinds of sensor.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorKind {
    /// The joint encoders of a device.
    Encoders(encoders::Encoders),
}

impl SensorKind {
    fn as_sensor(&self) -> &dyn Sensor {
        match self {
            SensorKind::Encoders(e) => e,
        }
    }
}

/// A sensor's static description (checked when the scene is compiled: rate > 0 and
/// finite, latency ≥ 0).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorModel {
    /// Scene id (`<robot>.encoders` for a device's encoders).
    pub id: String,
    /// When it samples.
    pub schedule: Schedule,
    /// Ticks from measurement to delivery.
    pub latency_ticks: Tick,
    /// What it is.
    pub kind: SensorKind,
}

/// A sensor's changing state.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorState {
    cursor: ScheduleCursor,
    /// Samples in flight.
    pub queue: LatencyQueue<Sample<Reading>>,
    /// The streams.
    pub rngs: SensorRngs,
}

impl SensorState {
    /// The state at tick 0, with the streams of scene seed `seed`.
    pub fn initial(model: &SensorModel, seed: u64) -> Self {
        Self {
            cursor: ScheduleCursor::default(),
            queue: LatencyQueue::default(),
            rngs: SensorRngs {
                noise: crate::rng::rng_for(seed, &format!("sensors/{}/noise", model.id)),
                dropout: crate::rng::rng_for(seed, &format!("sensors/{}/dropout", model.id)),
            },
        }
    }
}

/// Step (2) of a tick: samples the sensor if it is due at `n` and queues the sample.
pub fn sample_if_due(model: &SensorModel, st: &mut SensorState, view: &WorldView<'_>, n: Tick) {
    if !st.cursor.due(&model.schedule, n) {
        return;
    }
    let spare = match st.queue.spare() {
        Some(Sample::Ok(r)) => Some(r),
        _ => None,
    };
    let s = model.kind.as_sensor().sample(view, n, &mut st.rngs, spare);
    st.queue.push(n, model.latency_ticks, s);
}

/// Step (3) of a tick: moves every sample available at `n` into `latest` (the inbox slot),
/// handing the replaced reading back to the queue for reuse. Occluded and dropped samples
/// replace nothing: the inbox keeps the last reading, whose stamp shows its age.
pub fn deliver(st: &mut SensorState, n: Tick, latest: &mut Option<Stamped<Reading>>) {
    while let Some(s) = st.queue.pop_due(n) {
        if let Sample::Ok(r) = s.value {
            let fresh = Stamped {
                measured_at: s.measured_at,
                available_at: s.available_at,
                value: r,
            };
            if let Some(old) = latest.replace(fresh) {
                st.queue.recycle(Sample::Ok(old.value));
            }
        }
    }
}

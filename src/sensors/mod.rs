//! Sensors (style.md §6 "Sensor"; design.md §2.1): each kind samples the room through the
//! read-only [`RoomView`] and returns a [`Sample`]; what the kinds share is written once
//! here: the schedule, the latency queue (the sample of tick n reaches the inbox at
//! n + latency, through [`LatencyQueue`], the type the servo uses too), and the seeded
//! noise and dropout streams, drawn once per sample attempt so that changing one never
//! shifts the other, and the delivery into the inbox. Kinds: joint encoders of a device
//! ([`encoders`]), the optical tracking camera ([`optical`]), the stereo x-ray imager
//! ([`xray`]) and the C-arm's imager ([`carm`]), both with pixel images ([`xray_image`]); what is particular to a kind (its sample, the events it reports, the tools
//! it measures) is in its own file, behind [`Sensor`].

pub mod carm;
pub mod ct_slice;
pub mod encoders;
pub mod force;
pub mod four_d_ct;
pub mod frame_contact;
pub mod magnetic;
pub mod optical;
pub mod tracked;
pub mod xray;
pub mod xray_image;

use rand_chacha::ChaCha8Rng;

use crate::clock::{LatencyQueue, Schedule, ScheduleCursor, Stamped, Tick};
use crate::events::RunEvent;
use crate::ids::SensorId;
use crate::room::view::RoomView;
use rand::RngExt;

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
    /// Markers and tools seen by an optical tracker (camera frame).
    Tracked(tracked::TrackerFrame),
    /// An x-ray acquisition: fiducials localised (world frame), and its pixel images.
    Xray(xray::XrayShot),
    /// A CT scan's slices (HU).
    CtScan(Box<ct_slice::CtScan>),
    /// A force/torque sensor's wrench, in its frame.
    Wrench(force::WrenchReading),
    /// A stereotaxic frame's largest clamp displacement (m).
    FrameContact {
        /// The largest displacement of a clamp point from where it was clamped (m).
        displacement_m: f64,
    },
}

/// The random streams of one sensor (style.md §6 "Determinism": one per purpose).
#[derive(Clone, PartialEq)]
pub struct SensorRngs {
    /// Measurement noise.
    pub noise: ChaCha8Rng,
    /// Dropout decisions.
    pub dropout: ChaCha8Rng,
    /// Image noise (photon counts), so that taking images never shifts the measurement
    /// noise of later samples.
    pub image: ChaCha8Rng,
}

/// Shows where each stream stands (ChaCha's own `Debug` hides it), so that the run's
/// digest, taken over the state's `Debug` form, covers the random streams too.
impl std::fmt::Debug for SensorRngs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SensorRngs")
            .field("noise", &crate::rng::Position(&self.noise))
            .field("dropout", &crate::rng::Position(&self.dropout))
            .field("image", &crate::rng::Position(&self.image))
            .finish()
    }
}

/// What a kind measures, so that the consumers (probe wiring, the recorder's views, the
/// recording's size estimate) ask the kind instead of matching on it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Capabilities {
    /// It tracks markers and tools (the tracker probe watches it).
    pub tracks: bool,
    /// It localises the patient's fiducials or bones (the imager probe scores it).
    pub localises: bool,
    /// The pixel images each acquisition takes, if any.
    pub images: Option<Images>,
}

/// The pixel images of one acquisition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Images {
    /// Views imaged at once (two for a stereo pair).
    pub views: usize,
    /// How each is imaged.
    pub spec: xray_image::ImageSpec,
}

/// The contract of a sensor kind: a pure function of the view at tick `n` and the streams,
/// and what its readings say beyond their values (events, tools measured). Everything else
/// (schedule, dropout, latency, delivery) is shared and written once in this module.
pub trait Sensor {
    /// Samples the room at tick `n`, reusing `spare` (a delivered reading handed back) when
    /// it can.
    fn sample(
        &self,
        view: &RoomView<'_>,
        n: Tick,
        rngs: &mut SensorRngs,
        spare: Option<Reading>,
    ) -> Sample<Reading>;

    /// The events of a sample it took (e.g. markers lost since the last one); `seen` is the
    /// sensor's memory of what the last sample saw. Default: none.
    fn report(
        &self,
        _id: SensorId,
        _reading: &Reading,
        _seen: &mut Vec<bool>,
        _events: &mut Vec<RunEvent>,
    ) {
    }

    /// How many tools its readings cover (for the staleness a controller watches).
    /// Default: it tracks no tools.
    fn tool_count(&self, _reading: &Reading) -> usize {
        0
    }

    /// Whether a reading measured tool `k`.
    fn tool_measured(&self, _reading: &Reading, _k: usize) -> bool {
        false
    }

    /// What it measures. Default: nothing the probes or the recorder single out.
    fn capabilities(&self) -> Capabilities {
        Capabilities::default()
    }

    /// The patient structures whose markers its readings list, in reading order (what
    /// the events' marker numbers refer to). Default: none.
    fn watched_markers(&self) -> &[usize] {
        &[]
    }

    /// The tools its readings list, in reading order (what the events' tool numbers refer
    /// to). Default: none.
    fn watched_tools(&self) -> &[crate::ids::ToolId] {
        &[]
    }

    /// The frame a tracker reports in (`world_from_tracker`). Default: none (not a tracker).
    fn world_from_tracker(&self) -> Option<nalgebra::Isometry3<f64>> {
        None
    }
}

/// The kinds of sensor.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorKind {
    /// The joint encoders of a device.
    Encoders(encoders::Encoders),
    /// An optical tracking camera.
    Optical(Box<optical::OpticalTracker>),
    /// A magnetic tracker.
    Magnetic(Box<magnetic::MagneticTracker>),
    /// A stereo x-ray imager.
    Xray(Box<xray::StereoXray>),
    /// A C-arm's x-ray imager.
    CArm(Box<carm::CArmImager>),
    /// A CT scanner's slices.
    CtSlice(Box<ct_slice::CtScanner>),
    /// A stereotaxic frame's contact sensor.
    FrameContact(Box<frame_contact::FrameContactSensor>),
    /// A force/torque sensor at a robot's flange.
    ForceTorque(Box<force::ForceTorqueSensor>),
}

impl SensorKind {
    /// What the kind measures.
    pub fn capabilities(&self) -> Capabilities {
        self.as_sensor().capabilities()
    }

    /// The patient structures whose markers its readings list ([`Sensor::watched_markers`]).
    pub fn watched_markers(&self) -> &[usize] {
        self.as_sensor().watched_markers()
    }

    /// The tools its readings list ([`Sensor::watched_tools`]).
    pub fn watched_tools(&self) -> &[crate::ids::ToolId] {
        self.as_sensor().watched_tools()
    }

    /// The frame a tracker reports in ([`Sensor::world_from_tracker`]).
    pub fn world_from_tracker(&self) -> Option<nalgebra::Isometry3<f64>> {
        self.as_sensor().world_from_tracker()
    }

    fn as_sensor(&self) -> &dyn Sensor {
        match self {
            SensorKind::Encoders(e) => e,
            SensorKind::Optical(o) => o.as_ref(),
            SensorKind::Magnetic(m) => m.as_ref(),
            SensorKind::Xray(x) => x.as_ref(),
            SensorKind::CArm(x) => x.as_ref(),
            SensorKind::CtSlice(x) => x.as_ref(),
            SensorKind::FrameContact(x) => x.as_ref(),
            SensorKind::ForceTorque(x) => x.as_ref(),
        }
    }
}

/// Dropout bursts: a burst starts at a sample with `probability`, and lasts a geometric
/// number of samples of mean `mean_samples`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dropout {
    /// Per-sample probability that a burst starts.
    pub probability: f64,
    /// Mean burst length (samples, ≥ 1).
    pub mean_samples: f64,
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
    /// Dropout bursts, if any.
    pub dropout: Option<Dropout>,
    /// It samples only when a controller asks ([`request`]), not on its schedule.
    pub on_request: bool,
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
    /// Samples left in the current dropout burst.
    pub burst_left: u64,
    /// What the last sample saw, one flag per item (markers then tools), for the
    /// seen/lost events.
    pub seen: Vec<bool>,
    /// A controller asked for a sample (taken at the next tick).
    pub requested: bool,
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
                image: crate::rng::rng_for(seed, &format!("sensors/{}/image", model.id)),
            },
            burst_left: 0,
            seen: Vec::new(),
            requested: false,
        }
    }
}

/// Step (2) of a tick: samples the sensor if it is due at `n`, queues the sample, and
/// appends the events of the attempt (an x-ray taken, a dropout burst starting, markers and
/// tools lost or found) to `events`.
pub fn sample_if_due(
    id: SensorId,
    model: &SensorModel,
    st: &mut SensorState,
    view: &RoomView<'_>,
    n: Tick,
    events: &mut Vec<RunEvent>,
) {
    let due = if model.on_request {
        std::mem::take(&mut st.requested)
    } else {
        st.cursor.due(&model.schedule, n)
    };
    if !due {
        return;
    }
    // One uniform draw per attempt decides a burst start; the length is drawn only then.
    let dropped = match model.dropout {
        Some(d) => {
            let u: f64 = st.rngs.dropout.random();
            if st.burst_left > 0 {
                st.burst_left -= 1;
                true
            } else if u < d.probability {
                let g: f64 = st.rngs.dropout.random();
                let p = 1.0 / d.mean_samples.max(1.0);
                let len = if p >= 1.0 {
                    1
                } else {
                    ((1.0 - g).ln() / (1.0 - p).ln()).floor() as u64 + 1
                };
                st.burst_left = len - 1;
                events.push(RunEvent::SampleDropped {
                    sensor: id,
                    samples: len,
                });
                true
            } else {
                false
            }
        }
        None => false,
    };
    let spare = match st.queue.spare() {
        Some(Sample::Ok(r)) => Some(r),
        _ => None,
    };
    let s = if dropped {
        Sample::Dropped
    } else {
        model.kind.as_sensor().sample(view, n, &mut st.rngs, spare)
    };
    if let Sample::Ok(r) = &s {
        model.kind.as_sensor().report(id, r, &mut st.seen, events);
    }
    st.queue.push(n, model.latency_ticks, s);
}

/// Asks sensor `st` for a sample at the next tick (on-request sensors such as an imager
/// acquiring when a controller wants an image; scheduled sensors sample on their schedule
/// anyway). Requests in one tick are one acquisition.
pub fn request(st: &mut SensorState) {
    st.requested = true;
}

/// The visibility changes between the last sample and this one, as events: `markers` and
/// `tools` say what this sample saw; `last` is what the previous one saw (markers, then
/// tools) and is updated. Before the first sample everything counts as seen, so what starts
/// hidden is reported. For sensors that see markers and tools.
pub fn report_visibility(
    id: SensorId,
    markers: impl ExactSizeIterator<Item = bool>,
    tools: impl Iterator<Item = bool>,
    last: &mut Vec<bool>,
    events: &mut Vec<RunEvent>,
) {
    let n_markers = markers.len();
    let now: Vec<bool> = markers.chain(tools).collect();
    if last.len() != now.len() {
        *last = vec![true; now.len()];
    }
    for (k, (&was, &is)) in last.iter().zip(&now).enumerate() {
        if was == is {
            continue;
        }
        events.push(if k < n_markers {
            if is {
                RunEvent::MarkerVisible {
                    sensor: id,
                    marker: k,
                }
            } else {
                RunEvent::MarkerOccluded {
                    sensor: id,
                    marker: k,
                }
            }
        } else {
            let tool = k - n_markers;
            if is {
                RunEvent::ToolFound { sensor: id, tool }
            } else {
                RunEvent::ToolLost { sensor: id, tool }
            }
        });
    }
    *last = now;
}

/// Step (3) of a tick: moves every sample available at `n` into `latest` (the inbox slot),
/// handing the replaced reading back to the queue for reuse. Occluded and dropped samples
/// replace nothing: the inbox keeps the last reading, whose stamp shows its age.
pub fn deliver(
    model: &SensorModel,
    st: &mut SensorState,
    n: Tick,
    latest: &mut Option<Stamped<Reading>>,
    tool_seen_at: &mut Vec<Option<Tick>>,
) {
    while let Some(s) = st.queue.pop_due(n) {
        if let Sample::Ok(r) = s.value {
            let sensor = model.kind.as_sensor();
            let tools = sensor.tool_count(&r);
            if tools > 0 {
                tool_seen_at.resize(tools, None);
                for (k, seen) in tool_seen_at.iter_mut().enumerate() {
                    if sensor.tool_measured(&r, k) {
                        *seen = Some(s.measured_at);
                    }
                }
            }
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

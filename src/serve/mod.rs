//! `medrob serve`: the live room over OpenIGTLink, a driver over the [`Session`] like
//! [`crate::run`]. Navigation software connects as to a PLUS server and a robot: it gets
//! a TRANSFORM per tracked tool at the tracker's rate and latency (`StylusToTracker`,
//! tool status when occluded), an IMAGE per x-ray view the room takes, and sends TRANSFORM or
//! POINT targets (written into the scene's input channel of that name) and STRING commands
//! (`start`, `pause`, `stop`). Inputs are written between steps and logged, so a served
//! session replays from its log (`medrob run --inputs`).
//!
//! Threads: one accepts connections, each client has a reader and a writer; the session
//! runs on the caller's thread and never blocks on a client. A client that sends bad or
//! hostile traffic (a wrong CRC, a body over the limit, an unknown type, half a message
//! for 5 s), stops reading (its queue fills) or vanishes is closed with a logged reason,
//! and the room runs on for the others; connections beyond the rate or count limits are
//! refused the same way.

pub mod igtl;

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Translation3};

use crate::clock::Tick;
use crate::inputs::{InputKind, InputValue};
use crate::model::Model;
use crate::output::report::Report;
use crate::sensors::{Reading, SensorKind};
use crate::session::{RunError, Session, SessionOptions};

/// The largest body a client may send (bytes): targets and commands are small.
pub const MAX_CLIENT_BODY_BYTES: u64 = 1 << 20;
/// Targets and commands waiting for the session, from all clients.
const INBOUND: usize = 1 << 16;
/// Messages queued for one client before it counts as not reading.
const QUEUE: usize = 4096;
/// How long half a message may take to arrive.
const PARTIAL_TIMEOUT: Duration = Duration::from_secs(5);
/// The close reason of a client that hung up (not a fault of its traffic).
const DISCONNECTED: &str = "the client disconnected";
/// How long a write may block before the client counts as vanished.
const WRITE_TIMEOUT: Duration = Duration::from_secs(2);

/// How to serve.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// The address to listen on.
    pub addr: SocketAddr,
    /// Simulated seconds per wall second (None: as fast as possible).
    pub realtime: Option<f64>,
    /// Wait for a client's `start` before the first step.
    pub paused: bool,
    /// How often each robot's tool pose is sent (Hz; 0: never).
    pub robot_hz: f64,
    /// The header version sent to a client before it sends a message (1: OpenIGTLink v2,
    /// 2: v3 with metadata); afterwards each client gets its own messages' version.
    pub version: u16,
    /// Write a rerun recording here.
    pub record: Option<PathBuf>,
    /// At most this many clients at once.
    pub max_clients: usize,
    /// At most this many connections accepted per second.
    pub max_connects_per_s: usize,
    /// Set to stop the session (a signal).
    pub stop: Arc<AtomicBool>,
    /// Log connections and closes on stderr.
    pub log: bool,
}

/// What the serving did, for the summary.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct ServeStats {
    /// The address listened on.
    pub address: String,
    /// Connections accepted.
    pub clients: u64,
    /// Connections refused (too many at once, or too many per second).
    pub refused: u64,
    /// Connections closed for their traffic (or a full queue, or a failed write), with the
    /// reason; clients that hung up are not listed.
    pub closed: Vec<String>,
    /// Messages queued to clients, by type.
    pub sent_transform: u64,
    /// STATUS messages (a tool not seen).
    pub sent_status: u64,
    /// IMAGE messages.
    pub sent_image: u64,
    /// Messages received and used: targets and commands.
    pub received: u64,
    /// Per client (in connection order): messages queued to it.
    pub sent_per_client: Vec<u64>,
    /// The largest lag behind the real-time pace (s); 0 when unpaced.
    pub max_lag_s: f64,
    /// Steps that ended more than one tick period behind the pace.
    pub late_steps: u64,
    /// Wall time spent paused (s).
    pub paused_s: f64,
}

/// What a client sent that the session uses.
enum Inbound {
    Pose {
        device: String,
        pose: Isometry3<f64>,
    },
    Point {
        device: String,
        point: Point3<f64>,
    },
    Command(String),
}

/// One connection, as the session sees it.
struct Client {
    id: u64,
    tx: SyncSender<Arc<Vec<u8>>>,
    version: Arc<AtomicU16>,
    alive: Arc<AtomicBool>,
    stream: TcpStream,
    sent: Arc<AtomicU64>,
    written: Arc<AtomicU64>,
}

fn log_line(on: bool, text: &str) {
    if on {
        let _ = writeln!(
            std::io::stderr().lock(),
            "{}",
            crate::text::escape_lines(&format!("igtl: {text}"))
        );
    }
}

/// The shared part of the server: clients, the inbound queue, the log of closes.
struct Shared {
    /// The live connections (closed ones are dropped, with their sockets, at the next
    /// connection).
    clients: Mutex<Vec<Client>>,
    /// Messages queued to each client ever connected, in connection order.
    sent: Mutex<Vec<Arc<AtomicU64>>>,
    closed: Mutex<Vec<String>>,
    refused: AtomicU64,
    accepted: AtomicU64,
    log: bool,
}

impl Shared {
    fn close(&self, id: u64, peer: &str, reason: &str, alive: &AtomicBool, stream: &TcpStream) {
        if alive.swap(false, Ordering::SeqCst) {
            let _ = stream.shutdown(Shutdown::Both);
            let line = format!("client {id} ({peer}) closed: {reason}");
            log_line(self.log, &line);
            if reason != DISCONNECTED
                && let Ok(mut c) = self.closed.lock()
            {
                c.push(line);
            }
        }
    }
}

/// The device names the room sends under, by tool and by robot.
#[derive(Clone, Debug, PartialEq)]
pub struct Served {
    /// `<Tool>ToTracker`, by tool index.
    pub tools: Vec<String>,
    /// `<Robot>ToolToRoom`, by robot index.
    pub robots: Vec<String>,
    /// Names longer than a header holds, with the scene entry they come from: sent cut (or,
    /// for an input, not reachable).
    pub cut: Vec<String>,
}

/// The name of view `v` of imager `id`'s images (`Fluoro0`).
fn image_name(id: &str, v: usize) -> String {
    format!("{}{v}", pascal(id))
}

/// The names every tool, robot and image view is sent under. Two that a client could not
/// tell apart (the same once PascalCased, or once cut to the header's 20 bytes) are an
/// error naming both scene entries; a longer name that stays distinct is sent cut, and
/// listed in `cut`.
pub fn served_names(model: &Model) -> Result<Served, String> {
    let tools: Vec<String> = model
        .tools
        .iter()
        .map(|t| format!("{}ToTracker", pascal(&t.id)))
        .collect();
    let robots: Vec<String> = model
        .robots
        .iter()
        .map(|r| format!("{}ToolToRoom", pascal(&r.id)))
        .collect();
    let mut all: Vec<(String, String)> = Vec::new();
    all.extend(
        model
            .tools
            .iter()
            .zip(&tools)
            .map(|(t, n)| (format!("tool `{}`", t.id), n.clone())),
    );
    all.extend(
        model
            .robots
            .iter()
            .zip(&robots)
            .map(|(r, n)| (format!("robot `{}`", r.id), n.clone())),
    );
    for s in &model.sensors {
        let views = s.kind.capabilities().images.map_or(0, |i| i.views);
        all.extend((0..views).map(|v| (format!("imager `{}`", s.id), image_name(&s.id, v))));
    }
    let mut cut = Vec::new();
    let mut seen: std::collections::BTreeMap<Vec<u8>, usize> = Default::default();
    for (k, (entry, name)) in all.iter().enumerate() {
        let bytes = name.as_bytes();
        let key = bytes[..bytes.len().min(igtl::NAME_BYTES)].to_vec();
        if bytes.len() > igtl::NAME_BYTES {
            cut.push(format!(
                "{entry}: `{name}` is sent as `{}`",
                String::from_utf8_lossy(&key)
            ));
        }
        if let Some(&j) = seen.get(&key) {
            return Err(format!(
                "{}: {} and {entry} would both be sent as `{}` (OpenIGTLink device names are PascalCase ids, at most {} bytes); rename one",
                model.file.display(),
                all[j].0,
                String::from_utf8_lossy(&key),
                igtl::NAME_BYTES
            ));
        }
        seen.insert(key, k);
    }
    Ok(Served { tools, robots, cut })
}

/// `PascalCase` of an id (`femur_base` → `FemurBase`), as PLUS names its tools.
pub fn pascal(id: &str) -> String {
    id.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect()
}

/// Reads exactly `buf.len()` bytes. Before the first byte it waits as long as the client
/// is alive (an idle client is fine); once a byte came, the rest must come within
/// [`PARTIAL_TIMEOUT`]. `Ok(false)`: the peer closed before the first byte.
fn read_full(
    stream: &mut TcpStream,
    buf: &mut [u8],
    alive: &AtomicBool,
    idle_ok: bool,
) -> Result<bool, String> {
    let mut got = 0;
    let mut since = Instant::now();
    while got < buf.len() {
        if !alive.load(Ordering::SeqCst) {
            return Ok(false);
        }
        match stream.read(&mut buf[got..]) {
            Ok(0) if got == 0 && idle_ok => return Ok(false),
            Ok(0) => return Err("vanished in the middle of a message".into()),
            Ok(n) => {
                got += n;
                since = Instant::now();
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if (got > 0 || !idle_ok) && since.elapsed() > PARTIAL_TIMEOUT {
                    return Err(format!(
                        "slow client: half a message ({got} of {} bytes) for {} s",
                        buf.len(),
                        PARTIAL_TIMEOUT.as_secs()
                    ));
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(format!("vanished: {e}")),
        }
    }
    Ok(true)
}

/// A client's reader: messages in, checked, handed to the session.
fn reader(
    shared: Arc<Shared>,
    mut stream: TcpStream,
    id: u64,
    peer: String,
    alive: Arc<AtomicBool>,
    version: Arc<AtomicU16>,
    inbound: SyncSender<Inbound>,
) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let close = |reason: &str, s: &TcpStream| shared.close(id, &peer, reason, &alive, s);
    let mut spoke = false;
    loop {
        let mut h = [0u8; igtl::HEADER_BYTES];
        match read_full(&mut stream, &mut h, &alive, true) {
            Ok(true) => {}
            Ok(false) => {
                if alive.load(Ordering::SeqCst) {
                    close(DISCONNECTED, &stream);
                }
                return;
            }
            Err(e) => return close(&e, &stream),
        }
        let header = igtl::Header::parse(&h);
        if !(1..=3).contains(&header.version) {
            return close(
                &format!(
                    "header version {} (OpenIGTLink has 1 and 2)",
                    header.version
                ),
                &stream,
            );
        }
        if header.body_bytes > MAX_CLIENT_BODY_BYTES {
            return close(
                &format!(
                    "a {} message announcing a body of {} bytes (the limit is {} bytes)",
                    crate::text::escape_capped(&header.kind),
                    header.body_bytes,
                    MAX_CLIENT_BODY_BYTES
                ),
                &stream,
            );
        }
        let mut body = vec![0u8; header.body_bytes as usize];
        match read_full(&mut stream, &mut body, &alive, false) {
            Ok(true) => {}
            Ok(false) => return,
            Err(e) => return close(&e, &stream),
        }
        if igtl::crc64(&body) != header.crc {
            return close(
                &format!(
                    "wrong CRC on a {} message",
                    crate::text::escape_capped(&header.kind)
                ),
                &stream,
            );
        }
        if !spoke {
            version.store(header.version.min(2), Ordering::SeqCst);
            spoke = true;
        }
        let content = match igtl::content_of(&header, &body) {
            Ok((c, _)) => c,
            Err(e) => return close(&e, &stream),
        };
        let device = header.device.clone();
        let msg = match header.kind.as_str() {
            "TRANSFORM" => match igtl::transform_pose(&content) {
                Ok(pose) => Inbound::Pose { device, pose },
                Err(e) => return close(&e, &stream),
            },
            "POINT" => match igtl::point_positions(&content) {
                Ok(points) => {
                    for (_, point) in points {
                        let _ = inbound.send(Inbound::Point {
                            device: device.clone(),
                            point,
                        });
                    }
                    continue;
                }
                Err(e) => return close(&e, &stream),
            },
            "STRING" => match igtl::string_text(&content) {
                Ok(s) => Inbound::Command(s),
                Err(e) => return close(&e, &stream),
            },
            // Queries and status a client may send; medrob answers none of them.
            k if k == "STATUS"
                || ["GET_", "STT_", "STP_", "RTS_"]
                    .iter()
                    .any(|p| k.starts_with(p)) =>
            {
                continue;
            }
            k => {
                return close(
                    &format!("unknown message type `{}`", crate::text::escape_capped(k)),
                    &stream,
                );
            }
        };
        if inbound.send(msg).is_err() {
            return;
        }
    }
}

/// A client's writer: queued messages out, with a write timeout.
fn writer(
    shared: Arc<Shared>,
    mut stream: TcpStream,
    id: u64,
    peer: String,
    alive: Arc<AtomicBool>,
    rx: Receiver<Arc<Vec<u8>>>,
    written: Arc<AtomicU64>,
) {
    let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
    while alive.load(Ordering::SeqCst) {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(bytes) => {
                if let Err(e) = stream.write_all(&bytes) {
                    return shared.close(
                        id,
                        &peer,
                        &format!("vanished: a write failed ({e})"),
                        &alive,
                        &stream,
                    );
                }
                written.fetch_add(1, Ordering::SeqCst);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => return,
        }
    }
}

/// Accepts connections until `stop`, within the count and rate limits.
fn acceptor(
    listener: TcpListener,
    shared: Arc<Shared>,
    opts: ServeOptions,
    done: Arc<AtomicBool>,
    inbound: SyncSender<Inbound>,
) {
    let _ = listener.set_nonblocking(true);
    let mut recent: VecDeque<Instant> = VecDeque::new();
    let mut next_id = 0u64;
    while !done.load(Ordering::SeqCst) {
        let (stream, peer) = match listener.accept() {
            Ok(x) => x,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            Err(_) => {
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
        };
        let now = Instant::now();
        while recent
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            recent.pop_front();
        }
        recent.push_back(now);
        let live = shared
            .clients
            .lock()
            .map(|mut c| {
                c.retain(|c| c.alive.load(Ordering::SeqCst));
                c.len()
            })
            .unwrap_or(0);
        let refuse = if recent.len() > opts.max_connects_per_s {
            Some(format!(
                "more than {} connections in a second",
                opts.max_connects_per_s
            ))
        } else if live >= opts.max_clients {
            Some(format!(
                "{} clients are connected, the most served",
                opts.max_clients
            ))
        } else {
            None
        };
        if let Some(reason) = refuse {
            shared.refused.fetch_add(1, Ordering::SeqCst);
            log_line(opts.log, &format!("refused {peer}: {reason}"));
            let _ = stream.shutdown(Shutdown::Both);
            continue;
        }
        let _ = stream.set_nonblocking(false);
        let _ = stream.set_nodelay(true);
        let (Ok(r), Ok(w), Ok(kept)) = (stream.try_clone(), stream.try_clone(), stream.try_clone())
        else {
            continue;
        };
        let id = next_id;
        next_id += 1;
        shared.accepted.fetch_add(1, Ordering::SeqCst);
        log_line(opts.log, &format!("client {id} connected from {peer}"));
        let alive = Arc::new(AtomicBool::new(true));
        let version = Arc::new(AtomicU16::new(opts.version));
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let sent = Arc::new(AtomicU64::new(0));
        let written = Arc::new(AtomicU64::new(0));
        if let Ok(mut all) = shared.sent.lock() {
            all.push(Arc::clone(&sent));
        }
        if let Ok(mut c) = shared.clients.lock() {
            c.push(Client {
                id,
                tx,
                version: Arc::clone(&version),
                alive: Arc::clone(&alive),
                stream: kept,
                sent,
                written: Arc::clone(&written),
            });
        }
        let peer = peer.to_string();
        {
            let (shared, alive, peer, inbound) = (
                Arc::clone(&shared),
                Arc::clone(&alive),
                peer.clone(),
                inbound.clone(),
            );
            std::thread::spawn(move || reader(shared, r, id, peer, alive, version, inbound));
        }
        {
            let shared = Arc::clone(&shared);
            std::thread::spawn(move || writer(shared, w, id, peer, alive, rx, written));
        }
    }
}

/// A message for every live client, in its version; a client whose queue is full is
/// closed (it does not read).
fn broadcast(
    shared: &Shared,
    kind: &str,
    device: &str,
    t_s: f64,
    content: &[u8],
    meta: &[(&str, &str)],
) -> u64 {
    let Ok(clients) = shared.clients.lock() else {
        return 0;
    };
    let mut cache: [Option<Arc<Vec<u8>>>; 2] = [None, None];
    let mut n = 0;
    for c in clients.iter() {
        if !c.alive.load(Ordering::SeqCst) {
            continue;
        }
        let v = c.version.load(Ordering::SeqCst).clamp(1, 2);
        let bytes = cache[usize::from(v - 1)]
            .get_or_insert_with(|| Arc::new(igtl::encode(v, kind, device, t_s, content, meta)))
            .clone();
        match c.tx.try_send(bytes) {
            Ok(()) => {
                c.sent.fetch_add(1, Ordering::SeqCst);
                n += 1;
            }
            Err(TrySendError::Full(_)) => shared.close(
                c.id,
                &c.stream
                    .peer_addr()
                    .map(|a| a.to_string())
                    .unwrap_or_default(),
                &format!("slow client: {QUEUE} messages unread"),
                &c.alive,
                &c.stream,
            ),
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
    n
}

/// Serves `model` (its hands taken out: the clients are its inputs) until its end, a
/// client's `stop` or the stop flag: the report, the serving's figures, and the input log
/// (JSON lines) for a replay.
pub fn serve(model: Model, opts: &ServeOptions) -> Result<(Report, ServeStats, String), String> {
    let model = Arc::new(model.with_external_inputs());
    // Said before anything listens: a client could not tell two of these apart.
    let served = served_names(&model)?;
    for line in &served.cut {
        log_line(opts.log, &format!("{line} (device names hold 20 bytes)"));
    }
    let listener = TcpListener::bind(opts.addr)
        .map_err(|e| format!("--igtl {}: cannot listen: {e}", opts.addr))?;
    let address = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    // Said even when quiet: with port 0 it is the only way to know the port.
    log_line(true, &format!("listening on {address}"));
    let shared = Arc::new(Shared {
        clients: Mutex::new(Vec::new()),
        sent: Mutex::new(Vec::new()),
        closed: Mutex::new(Vec::new()),
        refused: AtomicU64::new(0),
        accepted: AtomicU64::new(0),
        log: opts.log,
    });
    let done = Arc::new(AtomicBool::new(false));
    // Bounded: a client flooding targets blocks its own reader, not the room.
    let (in_tx, in_rx) = mpsc::sync_channel::<Inbound>(INBOUND);
    let accept = {
        let (shared, opts, done) = (Arc::clone(&shared), opts.clone(), Arc::clone(&done));
        std::thread::spawn(move || acceptor(listener, shared, opts, done, in_tx))
    };
    let result = run_served(&model, &served, opts, &shared, &in_rx);
    done.store(true, Ordering::SeqCst);
    let _ = accept.join();
    // The writers send what is queued (the last poses) before the connections close.
    let deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < deadline {
        let pending = shared.clients.lock().is_ok_and(|clients| {
            clients.iter().any(|c| {
                c.alive.load(Ordering::SeqCst)
                    && c.written.load(Ordering::SeqCst) < c.sent.load(Ordering::SeqCst)
            })
        });
        if !pending {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    if let Ok(clients) = shared.clients.lock() {
        for c in clients.iter() {
            c.alive.store(false, Ordering::SeqCst);
            let _ = c.stream.shutdown(Shutdown::Both);
        }
    }
    let (report, mut run_stats, log) = result.map_err(|e| e.to_string())?;
    run_stats.address = address;
    run_stats.sent_per_client = shared
        .sent
        .lock()
        .map(|all| all.iter().map(|n| n.load(Ordering::SeqCst)).collect())
        .unwrap_or_default();
    run_stats.clients = shared.accepted.load(Ordering::SeqCst);
    run_stats.refused = shared.refused.load(Ordering::SeqCst);
    run_stats.closed = shared.closed.lock().map(|c| c.clone()).unwrap_or_default();
    Ok((report, run_stats, log))
}

/// The session loop: inputs from the clients between steps, the room's tracking and images
/// out after each, paced.
fn run_served(
    model: &Arc<Model>,
    served: &Served,
    opts: &ServeOptions,
    shared: &Shared,
    inbound: &Receiver<Inbound>,
) -> Result<(Report, ServeStats, String), RunError> {
    let mut session = Session::start(
        Arc::clone(model),
        &SessionOptions {
            record: opts.record.clone(),
            profile: false,
            log_inputs: true,
        },
    )?;
    let dt = model.sim.dt_s();
    let mut stats = ServeStats::default();
    let mut running = !opts.paused;
    let mut pace: Option<(Instant, Tick)> = None;
    let mut paused_since = (!running).then(Instant::now);
    let mut last: Vec<Option<Tick>> = vec![None; model.sensors.len()];
    let (names, robots) = (&served.tools, &served.robots);
    let robot_schedule = (opts.robot_hz > 0.0)
        .then(|| crate::clock::Schedule::new(opts.robot_hz, model.sim.physics_hz));
    let mut robot_cursor = crate::clock::ScheduleCursor::default();
    let mut warned: std::collections::BTreeSet<String> = Default::default();
    loop {
        if opts.stop.load(Ordering::Relaxed) {
            session.stop("interrupted");
        }
        for msg in inbound.try_iter() {
            stats.received += 1;
            match msg {
                Inbound::Command(c) => match c.trim() {
                    "start" => running = true,
                    "pause" => running = false,
                    "stop" => session.stop("stopped by a client"),
                    other => log_line(
                        opts.log,
                        &format!(
                            "unknown command `{}` (start, pause, stop)",
                            crate::text::escape_capped(other)
                        ),
                    ),
                },
                Inbound::Pose { device, pose } => {
                    set_pose(&mut session, &device, |_| pose, &mut warned, opts.log)
                }
                Inbound::Point { device, point } => set_pose(
                    &mut session,
                    &device,
                    |old| Isometry3::from_parts(Translation3::from(point.coords), old.rotation),
                    &mut warned,
                    opts.log,
                ),
            }
        }
        if session.is_over() {
            break;
        }
        if !running {
            paused_since.get_or_insert_with(Instant::now);
            pace = None;
            std::thread::sleep(Duration::from_millis(1));
            continue;
        }
        if let Some(p) = paused_since.take() {
            stats.paused_s += p.elapsed().as_secs_f64();
        }
        session.step()?;
        let tick = session.tick();
        let view = session.view();
        if let Some(sched) = &robot_schedule
            && robot_cursor.due(sched, tick)
        {
            let room = view.room();
            for (i, name) in robots.iter().enumerate() {
                let pose = room.world_from_tool(crate::ids::RobotId::from_index(i));
                stats.sent_transform += broadcast(
                    shared,
                    "TRANSFORM",
                    name,
                    tick as f64 * dt,
                    &igtl::transform_content(&pose),
                    &[("TransformStatus", "OK")],
                );
            }
        }
        for (k, s) in model.sensors.iter().enumerate() {
            let Some(r) = view.delivered(crate::ids::SensorId::from_index(k)) else {
                continue;
            };
            if last[k] == Some(r.measured_at) {
                continue;
            }
            last[k] = Some(r.measured_at);
            let t_s = r.measured_at as f64 * dt;
            match (&s.kind, &r.value) {
                (SensorKind::Optical(o), Reading::Tracked(f)) => {
                    send_tools(shared, &mut stats, &o.tools, f, names, t_s)
                }
                (SensorKind::Magnetic(m), Reading::Tracked(f)) => {
                    send_tools(shared, &mut stats, &m.tools, f, names, t_s)
                }
                (_, Reading::Xray(shot)) => {
                    for (v, img) in shot.images.iter().enumerate() {
                        if img.attenuation.width > usize::from(u16::MAX)
                            || img.attenuation.height > usize::from(u16::MAX)
                        {
                            continue; // beyond what an IMAGE header can say
                        }
                        let p = &img.projection;
                        let col = p.axes[0].into_inner() * p.pitch_mm[0];
                        let row = p.axes[1].into_inner() * p.pitch_mm[1];
                        let n = p.axes[0].cross(&p.axes[1]);
                        let c = p.detector_centre_mm;
                        let content = igtl::image_content(
                            img.attenuation.width,
                            img.attenuation.height,
                            &img.attenuation.data,
                            [col.x, col.y, col.z],
                            [row.x, row.y, row.z],
                            [n.x, n.y, n.z],
                            [c.x, c.y, c.z],
                        );
                        let src = format!("{} {} {}", p.source_mm.x, p.source_mm.y, p.source_mm.z);
                        stats.sent_image += broadcast(
                            shared,
                            "IMAGE",
                            &image_name(&s.id, v),
                            t_s,
                            &content,
                            &[("SourcePositionMm", &src)],
                        );
                    }
                }
                _ => {}
            }
        }
        if let Some(f) = opts.realtime {
            let (wall0, tick0) = *pace.get_or_insert((Instant::now(), tick.saturating_sub(1)));
            let due = wall0 + Duration::from_secs_f64((tick - tick0) as f64 * dt / f);
            let now = Instant::now();
            if now < due {
                std::thread::sleep(due - now);
            } else {
                let lag = (now - due).as_secs_f64();
                stats.max_lag_s = stats.max_lag_s.max(lag);
                if lag > dt / f {
                    stats.late_steps += 1;
                }
            }
        }
    }
    let log = session.input_log_json_lines().unwrap_or_default();
    Ok((session.finish()?, stats, log))
}

/// A TRANSFORM per tool of a tracker frame (a STATUS "not present" for one not seen).
fn send_tools(
    shared: &Shared,
    stats: &mut ServeStats,
    tools: &[crate::ids::ToolId],
    frame: &crate::sensors::tracked::TrackerFrame,
    names: &[String],
    t_s: f64,
) {
    for (j, tool) in tools.iter().enumerate() {
        let Some(name) = names.get(tool.index()) else {
            continue;
        };
        match frame.tools.get(j).and_then(|t| t.as_ref()) {
            Some(p) => {
                stats.sent_transform += broadcast(
                    shared,
                    "TRANSFORM",
                    name,
                    t_s,
                    &igtl::transform_content(&p.tracker_from_tool),
                    &[("TransformStatus", "OK")],
                );
            }
            None => {
                stats.sent_status += broadcast(
                    shared,
                    "STATUS",
                    name,
                    t_s,
                    &igtl::status_content(16, "NotPresent", "the tool's markers are not seen"),
                    &[("TransformStatus", "INVALID")],
                );
            }
        }
    }
}

/// Writes a client's target into the scene's input channel named `device` (a pose
/// channel written from outside: a master's hand, a path task's `target.input`); `pose` gets
/// the channel's last pose, or before the first the tool pose of the robot it moves (in the
/// target's frame). A target for anything else is logged (once per name) and dropped.
fn set_pose(
    session: &mut Session,
    device: &str,
    pose: impl Fn(&Isometry3<f64>) -> Isometry3<f64>,
    warned: &mut std::collections::BTreeSet<String>,
    log: bool,
) {
    let model = Arc::clone(session.model());
    let Some(k) = model
        .input_channels
        .iter()
        .position(|c| c.id == device && c.kind == InputKind::Pose)
    else {
        if warned.insert(device.to_string()) {
            let names: Vec<&str> = model
                .input_channels
                .iter()
                .filter(|c| c.kind == InputKind::Pose)
                .map(|c| c.id.as_str())
                .collect();
            log_line(
                log,
                &format!(
                    "targets for `{}` are dropped: it is not a pose input of the scene (inputs: {})",
                    crate::text::escape_capped(device),
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ),
            );
        }
        return;
    };
    let view = session.view();
    let tool = |robot: crate::ids::RobotId| view.room().world_from_tool(robot);
    let old = match view.input(k) {
        Some(InputValue::Pose(p)) => *p,
        _ => model
            .robots
            .iter()
            .position(|r| r.guided_by == Some(k))
            .map(|i| tool(crate::ids::RobotId::from_index(i)))
            // A task's target is in its frame: the pose the task asks for, there.
            .or_else(|| {
                model
                    .tasks
                    .iter()
                    .enumerate()
                    .find_map(|(i, t)| match &t.kind {
                        crate::model::TaskKind::Cartesian(p) => {
                            let tg = p.target.as_ref().filter(|tg| tg.channel == k)?;
                            let (asked, _) = view.asked_pose(crate::ids::TaskId::from_index(i))?;
                            Some(tg.plan_from_frame.inverse() * asked)
                        }
                        _ => None,
                    })
            })
            .unwrap_or_else(Isometry3::identity),
    };
    if let Err(e) = session.set_input(k, InputValue::Pose(pose(&old))) {
        log_line(log, &format!("a target for `{device}`: {e}"));
    }
}

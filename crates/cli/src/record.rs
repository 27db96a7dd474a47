//! `lidar-georef record`: live capture of the Velodyne UDP streams and the
//! IMU/GNSS device streams into an MCAP session (DESIGN §6), one receive
//! thread per source (`sensors::live`), a bounded queue, one writer (here).
//! Status lines while running, a summary at the end; SIGINT/SIGTERM finish
//! the file properly; files rotate by size or duration.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use georef::rig::{GnssFormat, ImuFormat, Rig};
use sensors::live::{
    Endpoint, ExternalFraming, ExternalFramingCounts, ExternalStreamFramer, Framing, LiveSource,
    ReceivedMessage, RunningSource,
};
use sensors::mcap::{SessionStream, SessionWriter};
use sensors::records::FixQuality;
use sensors::stream::DeviceProtocol;
use serde_json::{Value, json};
use velodyne::loss::PacketStreamMonitor;

use crate::endpoints::{parse_addr, parse_ibeo_addr, parse_serial};

/// Receive buffer asked for on the Velodyne sockets, bytes (~2 s of dual return).
const LIDAR_RECEIVE_BUFFER: usize = 16 << 20;

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The rig file (TOML, DESIGN §5); embedded in the session. Its
    /// `[source]` table gives the inputs the options below do not.
    #[arg(long)]
    pub rig: PathBuf,
    /// The session to write (`S.mcap`; with rotation `S_000.mcap`, `S_001.mcap`, ...).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Velodyne data packets: local `HOST:PORT` to listen on [default: 0.0.0.0:2368].
    #[arg(long, value_name = "ADDR")]
    pub lidar_udp: Option<String>,
    /// Velodyne position packets: `HOST:PORT` or `PORT` (on the data address) [default: 8308].
    #[arg(long, value_name = "ADDR|PORT")]
    pub position_udp: Option<String>,
    /// Ibeo LUX: the sensor's `HOST[:PORT]` to connect to (port 12002 when
    /// not given); its messages go on `/lidar/ibeo` instead of the Velodyne UDP streams.
    #[arg(long, value_name = "ADDR", conflicts_with_all = ["lidar_udp", "position_udp"])]
    pub lidar_tcp: Option<String>,
    /// IMU serial port, `PATH[@BAUD]` (default 115200 baud); MIP packets.
    #[arg(long, value_name = "PATH[@BAUD]")]
    pub imu_serial: Option<String>,
    /// GNSS serial port, `PATH[@BAUD]` (default 115200 baud); framed by the rig's `gnss.format`.
    #[arg(long, value_name = "PATH[@BAUD]")]
    pub gnss_serial: Option<String>,
    /// IMU over UDP: local `HOST:PORT` to listen on.
    #[arg(long, value_name = "ADDR")]
    pub imu_udp: Option<String>,
    /// GNSS over TCP: the receiver's `HOST:PORT` to connect to.
    #[arg(long, value_name = "ADDR")]
    pub gnss_tcp: Option<String>,
    /// Stop after this many seconds (otherwise at SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Start a new file when the current one reaches this size, MB (10^6 bytes).
    #[arg(long, value_name = "MB")]
    pub rotate_size: Option<f64>,
    /// Start a new file after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub rotate_duration: Option<f64>,
    /// Messages the queue between the receive threads and the writer holds.
    #[arg(long, default_value_t = 65_536)]
    pub queue: usize,
    /// Seconds between status lines.
    #[arg(long, default_value_t = 1.0)]
    pub status_interval: f64,
    /// Status lines and the summary as JSON lines on stdout.
    #[arg(long)]
    pub json: bool,
    /// No status lines (the summary is still printed).
    #[arg(long)]
    pub quiet: bool,
    /// Georeference live into this cloud (.las or .laz): the cloud
    /// `convert --rig RIG --session S.mcap -o OUT` (default options) writes
    /// later on the recorded session. Needs `gps` (or `receive`) clocks.
    #[arg(long, value_name = "OUT.laz")]
    pub georef: Option<PathBuf>,
    /// Messages the queue between the writer and the live georeferencer
    /// holds; when it is full the live cloud is abandoned (the recording
    /// goes on, never waiting for it).
    #[arg(long, default_value_t = 65_536)]
    pub georef_queue: usize,
}

/// What the writer hands the live georeferencer.
type GeorefFeed = crossbeam_channel::Sender<ReceivedMessage>;

/// The live georeferencer's thread and what it shares with the writer.
struct LiveGeoref {
    feed: Option<GeorefFeed>,
    /// Set when the queue was full: the thread drops its cloud.
    abandoned: Arc<AtomicBool>,
    /// The message (index in the recording) at which it fell behind.
    fell_behind_at: Option<u64>,
    progress: Arc<std::sync::Mutex<(georef::live::LiveProgress, Option<String>)>>,
    thread: std::thread::JoinHandle<std::result::Result<georef::live::LiveSummary, String>>,
    output: PathBuf,
}

impl LiveGeoref {
    fn start(args: &RecordArgs, rig: &Rig, output: &Path) -> Result<LiveGeoref> {
        let calibration = match rig.calibration_path(&args.rig) {
            Some(path) => {
                let text = std::fs::read_to_string(&path)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                Some(
                    velodyne::Calibration::from_file_text(&text)
                        .with_context(|| format!("{}", path.display()))?,
                )
            }
            None => None,
        };
        // convert's default options (its command-line defaults).
        let options = georef::live::LiveOptions {
            convert: georef::convert::ConvertOptions {
                calibration,
                position: georef::trajectory::PositionInterp::CubicHermite,
                ..georef::convert::ConvertOptions::default()
            },
            ..georef::live::LiveOptions::default()
        };
        let mut live = georef::live::LiveGeoreferencer::new(
            rig.clone(),
            options,
            output,
            Box::new(|| i64::try_from(sensors::live::host_now_ns()).unwrap_or(i64::MAX)),
        )
        .with_context(|| format!("--georef {}", output.display()))?;
        let (feed, queue) =
            crossbeam_channel::bounded::<ReceivedMessage>(args.georef_queue.max(16));
        let abandoned = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(std::sync::Mutex::new((live.progress(), None)));
        let thread = {
            let abandoned = Arc::clone(&abandoned);
            let progress = Arc::clone(&progress);
            std::thread::Builder::new()
                .name("georef".into())
                .spawn(move || {
                    let mut failed: Option<String> = None;
                    for (i, m) in queue.iter().enumerate() {
                        if failed.is_some() {
                            continue; // keep draining: the writer never waits
                        }
                        if let Err(e) = live.push(&m.stream, &m.data, m.host_receive_ns) {
                            failed = Some(e.to_string());
                        }
                        if (i % 64 == 0 || failed.is_some())
                            && let Ok(mut p) = progress.lock()
                        {
                            *p = (live.progress(), failed.clone());
                        }
                    }
                    if let Some(e) = failed {
                        return Err(e);
                    }
                    if abandoned.load(Ordering::Acquire) {
                        return Err("the live georeferencer fell behind the recording (its \
                                    queue was full); no live cloud: run convert on the session"
                            .into());
                    }
                    live.finish().map_err(|e| e.to_string())
                })
                .context("cannot start the georef thread")?
        };
        Ok(LiveGeoref {
            feed: Some(feed),
            abandoned,
            fell_behind_at: None,
            progress,
            thread,
            output: output.to_owned(),
        })
    }

    /// Hands a written message on, never waiting; a full queue abandons the live cloud.
    fn feed(&mut self, message: ReceivedMessage, index: u64) {
        let Some(feed) = &self.feed else {
            return;
        };
        match feed.try_send(message) {
            Ok(()) => {}
            Err(crossbeam_channel::TrySendError::Full(_)) => {
                self.abandoned.store(true, Ordering::Release);
                self.fell_behind_at = Some(index);
                self.feed = None;
            }
            Err(crossbeam_channel::TrySendError::Disconnected(_)) => self.feed = None,
        }
    }

    fn status(&self) -> Value {
        let (p, failed) = self.progress.lock().map(|g| g.clone()).unwrap_or_default();
        json!({
            "running": p.running,
            "points_written": p.points_written,
            "packets_written": p.packets_written,
            "packets_held": p.packets_held,
            "latency_s": p.last_latency_s,
            "queued": self.feed.as_ref().map(|f| f.len()),
            "fell_behind_at_message": self.fell_behind_at,
            "error": failed,
        })
    }

    fn finish(mut self) -> (Value, Option<String>) {
        self.feed = None;
        let fell_behind_at = self.fell_behind_at;
        let result = self
            .thread
            .join()
            .unwrap_or_else(|_| Err("the georef thread panicked".into()));
        match result {
            Ok(s) => {
                let c = &s.convert;
                let v = c.velodyne();
                let warning = (!s.divergences.is_empty()).then(|| {
                    format!(
                        "the live cloud {} may differ from convert on the session: {}",
                        self.output.display(),
                        s.divergences.join("; ")
                    )
                });
                (
                    json!({
                        "output": self.output,
                        "points_in": v.map(|v| v.counts.points),
                        "points_out": c.cloud.points,
                        "packets": v.map(|v| v.counts.packets),
                        "dropped": {
                            "zero_distance": v.map(|v| v.counts.zero_distance),
                            "range": v.map(|v| v.counts.out_of_range),
                            "no_pose_outside_trajectory": c.no_pose.outside_trajectory,
                            "no_pose_gap": c.no_pose.gap,
                            "no_pose_fix": c.no_pose.no_fix,
                            "bad_packets": v.map(|v| v.bad_packets),
                        },
                        "crs": c.crs,
                        "lidar_hour_start_unix_s": v.map(|v| v.hour_start_unix),
                        "trajectory_gps_s": [c.trajectory_span_s.0, c.trajectory_span_s.1],
                        "equals_convert": s.divergences.is_empty(),
                        "divergences": s.divergences,
                        "trajectory_rebuilds": s.rebuilds,
                        "released_uncovered_packets": s.released_uncovered,
                        "latency_s": {
                            "mean": s.progress.mean_latency_s,
                            "max": s.progress.max_latency_s,
                        },
                        "fell_behind_at_message": fell_behind_at,
                    }),
                    warning,
                )
            }
            Err(e) => (
                json!({
                    "output": self.output,
                    "error": e,
                    "fell_behind_at_message": fell_behind_at,
                }),
                Some(format!("--georef {}: {e}", self.output.display())),
            ),
        }
    }
}

/// The Ibeo crate's chunked framer, run by `sensors::live` on the LUX's TCP stream.
#[derive(Default)]
struct IbeoStreamFramer {
    framer: ibeo::StreamFramer,
    message: Vec<u8>,
}

impl IbeoStreamFramer {
    fn framing() -> ExternalFraming {
        ExternalFraming {
            protocol: "ibeo",
            make: || Box::new(IbeoStreamFramer::default()),
        }
    }

    fn drain(&mut self, emit: &mut dyn FnMut(&[u8])) {
        while let Some(m) = self.framer.next_message() {
            self.message.clear();
            self.message.extend_from_slice(m.header_bytes());
            self.message.extend_from_slice(m.payload());
            emit(&self.message);
        }
    }
}

impl ExternalStreamFramer for IbeoStreamFramer {
    fn push(&mut self, chunk: &[u8], emit: &mut dyn FnMut(&[u8])) {
        self.framer.push(chunk);
        self.drain(emit);
    }

    fn finish(&mut self, emit: &mut dyn FnMut(&[u8])) {
        self.framer.finish();
        self.drain(emit);
    }

    fn counts(&self) -> ExternalFramingCounts {
        let c = self.framer.counts();
        ExternalFramingCounts {
            rejected_frames: c.rejected_headers,
            skipped_bytes: c.skipped_bytes + c.truncated_tail_bytes,
        }
    }
}

/// The sources of a recording: command-line options over the rig's `[source]`.
fn sources(args: &RecordArgs, rig: &Rig) -> Result<Vec<LiveSource>> {
    let table = rig.source.clone().unwrap_or_default();
    let lidar_tcp = match (&args.lidar_tcp, &args.lidar_udp, &args.position_udp) {
        (Some(a), _, _) => Some(a.clone()),
        (None, None, None) => table.lidar_tcp.clone(),
        _ => None,
    };
    let mut out = Vec::new();
    if lidar_tcp.is_none() {
        out.extend(velodyne_sources(args, &table)?);
    }
    device_sources(args, rig, &table, &mut out)?;
    // Connected last: a sensor serving TCP sends at once, the other
    // sources are open by then.
    if let Some(a) = lidar_tcp {
        out.push(LiveSource {
            name: "lidar".into(),
            stream: SessionStream::Ibeo,
            endpoint: Endpoint::Tcp {
                connect: parse_ibeo_addr(&a).context("--lidar-tcp")?,
            },
            framing: Framing::External(IbeoStreamFramer::framing()),
        });
    }
    refuse_port_clashes(&out)?;
    Ok(out)
}

/// Two of this recorder's UDP sources on one port (the same address, or
/// one of them on every address) would split or steal each other's
/// datagrams: a usage error naming both.
fn refuse_port_clashes(sources: &[LiveSource]) -> Result<()> {
    let binds: Vec<(&str, SocketAddr)> = sources
        .iter()
        .filter_map(|s| match s.endpoint {
            Endpoint::Udp { bind, .. } => Some((s.name.as_str(), bind)),
            _ => None,
        })
        .collect();
    for (i, (a_name, a)) in binds.iter().enumerate() {
        for (b_name, b) in &binds[i + 1..] {
            let same_ip = a.ip() == b.ip() || a.ip().is_unspecified() || b.ip().is_unspecified();
            if a.port() != 0 && a.port() == b.port() && same_ip {
                return Err(crate::files::usage(format!(
                    "the {a_name} source (UDP {a}) and the {b_name} source (UDP {b}) share a port: give each its own"
                )));
            }
        }
    }
    Ok(())
}

/// The Velodyne data and position sockets.
fn velodyne_sources(
    args: &RecordArgs,
    table: &georef::rig::SourceConfig,
) -> Result<Vec<LiveSource>> {
    let pick = |cli: &Option<String>, rig: &Option<String>| cli.clone().or_else(|| rig.clone());
    let lidar_spec =
        pick(&args.lidar_udp, &table.lidar_udp).unwrap_or_else(|| "0.0.0.0:2368".to_owned());
    let lidar = parse_addr(&lidar_spec, None).context("--lidar-udp")?;
    let position_spec =
        pick(&args.position_udp, &table.position_udp).unwrap_or_else(|| "8308".to_owned());
    let position = parse_addr(&position_spec, Some(lidar.ip())).context("--position-udp")?;
    Ok(vec![
        LiveSource {
            name: "lidar".into(),
            stream: SessionStream::VelodyneData,
            endpoint: Endpoint::Udp {
                bind: lidar,
                receive_buffer_bytes: LIDAR_RECEIVE_BUFFER,
            },
            framing: Framing::Datagram {
                size: Some(velodyne::packet::DATA_PACKET_SIZE),
            },
        },
        LiveSource {
            name: "position".into(),
            stream: SessionStream::VelodynePosition,
            endpoint: Endpoint::Udp {
                bind: position,
                receive_buffer_bytes: 1 << 20,
            },
            framing: Framing::Datagram {
                size: Some(velodyne::packet::POSITION_PACKET_SIZE),
            },
        },
    ])
}

/// The IMU and GNSS sources, when given.
fn device_sources(
    args: &RecordArgs,
    rig: &Rig,
    table: &georef::rig::SourceConfig,
    out: &mut Vec<LiveSource>,
) -> Result<()> {
    let pick = |cli: &Option<String>, rig: &Option<String>| cli.clone().or_else(|| rig.clone());
    let imu_serial = pick(&args.imu_serial, &table.imu_serial);
    let imu_udp = pick(&args.imu_udp, &table.imu_udp);
    if imu_serial.is_some() || imu_udp.is_some() {
        if rig.imu.format.is_some_and(|f| f != ImuFormat::Mip) {
            bail!(
                "{}: live IMU input needs imu.format = \"mip\"",
                args.rig.display()
            );
        }
        let endpoint = match (imu_serial, imu_udp) {
            (Some(s), _) => {
                let (path, baud) = parse_serial(&s).context("--imu-serial")?;
                Endpoint::Serial { path, baud }
            }
            (None, Some(a)) => Endpoint::Udp {
                bind: parse_addr(&a, None).context("--imu-udp")?,
                receive_buffer_bytes: 1 << 20,
            },
            (None, None) => unreachable!("one of them is set"),
        };
        out.push(LiveSource {
            name: "imu".into(),
            stream: SessionStream::Mip,
            endpoint,
            framing: Framing::Device(DeviceProtocol::Mip),
        });
    }
    let gnss_serial = pick(&args.gnss_serial, &table.gnss_serial);
    let gnss_tcp = pick(&args.gnss_tcp, &table.gnss_tcp);
    if gnss_serial.is_some() || gnss_tcp.is_some() {
        let protocol = match rig.gnss.format {
            None | Some(GnssFormat::Sbp) => DeviceProtocol::Sbp,
            Some(GnssFormat::Nmea) => DeviceProtocol::Nmea,
            Some(GnssFormat::Novatel) => DeviceProtocol::Novatel,
            Some(other) => bail!(
                "{}: live GNSS input needs gnss.format sbp, nmea or novatel, not {other:?}",
                args.rig.display()
            ),
        };
        let endpoint = match (gnss_serial, gnss_tcp) {
            (Some(s), _) => {
                let (path, baud) = parse_serial(&s).context("--gnss-serial")?;
                Endpoint::Serial { path, baud }
            }
            (None, Some(a)) => Endpoint::Tcp {
                connect: parse_addr(&a, None).context("--gnss-tcp")?,
            },
            (None, None) => unreachable!("one of them is set"),
        };
        out.push(LiveSource {
            name: "gnss".into(),
            stream: protocol.session_stream(),
            endpoint,
            framing: Framing::Device(protocol),
        });
    }
    Ok(())
}

/// One output file being written: a temporary name, renamed when finished.
struct OpenFile {
    writer: SessionWriter<BufWriter<File>>,
    partial: PathBuf,
    path: PathBuf,
    opened: Instant,
    messages: u64,
}

/// The file names and the rotation rule.
struct Files {
    output: PathBuf,
    rotating: bool,
    next_index: usize,
    rig_text: String,
    finished: Vec<(PathBuf, u64)>,
}

impl Files {
    fn path_of(&self, index: usize) -> PathBuf {
        if !self.rotating {
            return self.output.clone();
        }
        let stem = self
            .output
            .file_stem()
            .map_or_else(|| "session".into(), |s| s.to_string_lossy().into_owned());
        let ext = self
            .output
            .extension()
            .map_or_else(|| "mcap".into(), |s| s.to_string_lossy().into_owned());
        self.output
            .with_file_name(format!("{stem}_{index:03}.{ext}"))
    }

    fn open(&mut self) -> Result<OpenFile> {
        let path = self.path_of(self.next_index);
        self.next_index += 1;
        let partial = partial_path(&path);
        let file = File::create(&partial)
            .with_context(|| format!("cannot create {}", partial.display()))?;
        let mut writer = SessionWriter::new(BufWriter::with_capacity(1 << 16, file))
            .with_context(|| format!("{}", partial.display()))?;
        writer.attach_rig(&self.rig_text, sensors::live::host_now_ns())?;
        // The rig reaches the disk at once: a killed recorder keeps it.
        writer.flush()?;
        Ok(OpenFile {
            writer,
            partial,
            path,
            opened: Instant::now(),
            messages: 0,
        })
    }

    fn close(&mut self, file: OpenFile) -> Result<()> {
        let mut out = file
            .writer
            .finish()
            .with_context(|| format!("{}", file.partial.display()))?;
        out.flush()?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&file.partial, &file.path).with_context(|| {
            format!(
                "cannot rename {} to {}",
                file.partial.display(),
                file.path.display()
            )
        })?;
        self.finished.push((file.path, file.messages));
        Ok(())
    }
}

/// Where a file is written until it is finished: `S.mcap.part`.
fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".part");
    path.with_file_name(name)
}

/// Per-stream counts kept by the writer.
#[derive(Default)]
struct StreamCounts {
    messages: u64,
    bytes: u64,
    window_messages: u64,
    last_host_ns: u64,
    host_time_back: u64,
}

/// CPU time of this process (user + system), seconds, from /proc/self/stat.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name in parentheses; utime and stime are 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    let ticks = rustix::param::clock_ticks_per_second() as f64;
    Some((utime + stime) / ticks)
}

pub fn run(args: RecordArgs) -> Result<()> {
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(crate::files::usage(
            "--duration must be a positive number of seconds",
        ));
    }
    crate::files::FileRoles::new()
        .input(&args.rig)
        .output(&args.output)
        .output_opt(args.georef.as_ref())
        .check()?;
    if let Some(georef) = &args.georef {
        crate::files::require_cloud_extension(georef)?;
    }
    let rig_text = std::fs::read_to_string(&args.rig)
        .with_context(|| format!("cannot read {}", args.rig.display()))?;
    let rig = Rig::from_toml_str(&rig_text, &args.rig)?;
    let model = georef::convert::rig_model(rig.lidar.model).unwrap_or(velodyne::Model::Vlp16);
    let sources = sources(&args, &rig)?;
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration must be a positive number of seconds");
    }

    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("cannot install the signal handler")?;
    }
    let source_stop = Arc::new(AtomicBool::new(false));

    let mut files = Files {
        output: args.output.clone(),
        rotating: args.rotate_size.is_some() || args.rotate_duration.is_some(),
        next_index: 0,
        rig_text,
        finished: Vec::new(),
    };
    let mut current = Some(files.open()?);
    // Until every source has started, the new file is a temporary: a record
    // that fails to start (port in use, no serial device) leaves nothing.
    let starting = current
        .as_ref()
        .map(|f| crate::files::Temporary::register(f.partial.clone()));
    let mut live = match &args.georef {
        Some(out) => {
            if files.rotating {
                bail!(
                    "--georef with --rotate-size/--rotate-duration: the live cloud would cover \
                     several files, convert reads one; record without rotation"
                );
            }
            Some(LiveGeoref::start(&args, &rig, out)?)
        }
        None => None,
    };

    let (sender, receiver) = crossbeam_channel::bounded::<ReceivedMessage>(args.queue.max(16));
    let mut running: Vec<RunningSource> = Vec::new();
    for source in sources {
        let name = source.name.clone();
        running.push(
            sensors::live::spawn(source, sender.clone(), Arc::clone(&source_stop))
                .with_context(|| format!("cannot start source {name}"))?,
        );
    }
    drop(sender);
    if let Some(file) = starting {
        file.keep();
    }
    let listening: Vec<Value> = running
        .iter()
        .map(|r| json!({"source": r.source.name, "endpoint": format!("{:?}", r.source.endpoint), "local_addr": r.local_addr.map(|a| a.to_string())}))
        .collect();
    if args.json {
        println!("{}", json!({"event": "started", "sources": listening}));
    } else if !args.quiet {
        for r in &running {
            eprintln!(
                "record: {} on {}",
                r.source.name,
                describe(&r.source.endpoint)
            );
        }
    }
    let _ = std::io::stdout().flush();

    let start = Instant::now();
    let cpu_start = cpu_seconds();
    let deadline = args.duration.map(Duration::from_secs_f64);
    let status_every = Duration::from_secs_f64(args.status_interval.max(0.05));
    let rotate_bytes = args.rotate_size.map(|mb| (mb * 1e6) as u64);
    let rotate_after = args.rotate_duration.map(Duration::from_secs_f64);
    let mut counts: BTreeMap<String, StreamCounts> = BTreeMap::new();
    let mut monitor = PacketStreamMonitor::new(model);
    let mut bad_data_packets = 0u64;
    let mut lux = LuxCounts::default();
    let mut fix: Option<FixQuality> = None;
    let mut last_status = Instant::now();
    let mut file_bytes_written_before = 0u64;
    let terminal = std::io::stderr().is_terminal();
    let mut stopping = false;
    let mut total_messages = 0u64;

    loop {
        if !stopping
            && (stop.load(Ordering::Relaxed) || deadline.is_some_and(|d| start.elapsed() >= d))
        {
            // Stop the receivers; they hand out what they hold and close the queue.
            stopping = true;
            source_stop.store(true, Ordering::Relaxed);
        }
        let message = match receiver.recv_timeout(Duration::from_millis(50)) {
            Ok(m) => Some(m),
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => None,
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => break,
        };
        if let Some(m) = message {
            let file = current.as_mut().context("no open file")?;
            file.writer
                .write(&m.stream, m.host_receive_ns, &m.data)
                .with_context(|| format!("writing {}", file.partial.display()))?;
            file.messages += 1;
            let c = counts.entry(m.stream.name().to_owned()).or_default();
            c.messages += 1;
            c.window_messages += 1;
            c.bytes += m.data.len() as u64;
            if m.host_receive_ns < c.last_host_ns {
                c.host_time_back += 1;
            }
            c.last_host_ns = m.host_receive_ns;
            match m.stream {
                SessionStream::VelodyneData => match velodyne::DataPacket::from_bytes(&m.data) {
                    Ok(p) => {
                        monitor.observe(p.timestamp_us(), p.return_mode, p.blocks[0].azimuth_cdeg())
                    }
                    Err(_) => bad_data_packets += 1,
                },
                SessionStream::Ibeo => match ibeo::Message::parse(&m.data, 0) {
                    Ok(msg) if msg.data_type() == ibeo::data_type::SCAN => {
                        lux.scans += 1;
                        lux.window_scans += 1;
                    }
                    Ok(_) => lux.other_messages += 1,
                    Err(_) => lux.bad_messages += 1,
                },
                SessionStream::Sbp | SessionStream::Nmea => {
                    if let Some(q) = sensors::gnss_fix::fix_quality(&m.stream, &m.data) {
                        fix = Some(q);
                    }
                }
                _ => {}
            }
            if let Some(live) = live.as_mut() {
                live.feed(m, total_messages);
            }
            total_messages += 1;
        }
        // Rotation: between two messages, so each message is in exactly one file.
        if let Some(file) = current.as_ref() {
            let size = file_size(&file.partial);
            let rotate = rotate_bytes.is_some_and(|b| size >= b)
                || rotate_after.is_some_and(|d| file.opened.elapsed() >= d);
            if rotate && file.messages > 0 {
                file_bytes_written_before += size;
                let old = current.take().context("no open file")?;
                files.close(old)?;
                current = Some(files.open()?);
            }
        }
        if last_status.elapsed() >= status_every {
            let dt = last_status.elapsed().as_secs_f64();
            last_status = Instant::now();
            if let Some(file) = current.as_mut() {
                // Close the chunk, so a kill -9 loses at most one interval.
                file.writer.flush()?;
            }
            let size = current.as_ref().map_or(0, |f| file_size(&f.partial));
            let status = status_json(
                &counts,
                &running,
                &monitor,
                fix,
                dt,
                start.elapsed().as_secs_f64(),
                size + file_bytes_written_before,
            );
            let mut status = status;
            if lux.any() {
                status["lux_scans_per_s"] = json!(lux.window_scans as f64 / dt.max(1e-9));
                lux.window_scans = 0;
            }
            let status = match (status, live.as_ref()) {
                (mut s, Some(l)) => {
                    s["georef"] = l.status();
                    s
                }
                (s, None) => s,
            };
            for c in counts.values_mut() {
                c.window_messages = 0;
            }
            if args.json {
                println!("{status}");
                let _ = std::io::stdout().flush();
            } else if !args.quiet && terminal {
                eprint!("\r\x1b[2K{}", status_line(&status));
            }
        }
    }
    if terminal && !args.quiet && !args.json {
        eprintln!();
    }
    let mut source_errors = Vec::new();
    let mut source_reports = Vec::new();
    for r in running {
        let c = Arc::clone(&r.counters);
        let name = r.source.name.clone();
        if let Err(e) = r.join() {
            source_errors.push(format!("{name}: {e}"));
        }
        source_reports.push((name, c));
    }
    if let Some(file) = current.take() {
        files.close(file)?;
    }
    let (georef_report, georef_warning) = match live.take() {
        Some(l) => {
            let (report, warning) = l.finish();
            (Some(report), warning)
        }
        None => (None, None),
    };
    let wall = start.elapsed().as_secs_f64();
    let cpu = match (cpu_start, cpu_seconds()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let total: u64 = counts.values().map(|c| c.messages).sum();
    let queue_overflows: u64 = source_reports
        .iter()
        .map(|(_, c)| c.queue_overflows.load(Ordering::Relaxed))
        .sum();
    let summary = json!({
        "event": "finished",
        "files": files.finished.iter().map(|(p, n)| json!({"path": p.display().to_string(), "messages": n, "bytes": file_size(p)})).collect::<Vec<_>>(),
        "messages": total,
        "duration_s": wall,
        "messages_per_s": if wall > 0.0 { total as f64 / wall } else { 0.0 },
        "cpu_s": cpu,
        "cpu_percent": cpu.map(|c| 100.0 * c / wall.max(1e-9)),
        "streams": counts.iter().map(|(k, c)| (k.clone(), json!({"messages": c.messages, "bytes": c.bytes, "host_time_steps_back": c.host_time_back}))).collect::<serde_json::Map<_, _>>(),
        "velodyne": {
            "packets": monitor.packets(),
            "lost_packets": monitor.lost_packets(),
            "gaps": monitor.gaps(),
            "out_of_order_packets": monitor.out_of_order_packets(),
            "bad_packets": bad_data_packets,
            "rpm": monitor.rpm(),
        },
        "ibeo": lux.any().then(|| json!({
            "scans": lux.scans,
            "scans_per_s": if wall > 0.0 { lux.scans as f64 / wall } else { 0.0 },
            "other_messages": lux.other_messages,
            "bad_messages": lux.bad_messages,
        })),
        "queue_overflows": queue_overflows,
        "sources": source_reports.iter().map(|(n, c)| (n.clone(), json!({
            "messages": c.messages(),
            "queue_overflows": c.queue_overflows.load(Ordering::Relaxed),
            "wrong_size_datagrams": c.wrong_size_datagrams.load(Ordering::Relaxed),
            "bad_checksums": c.bad_checksums.load(Ordering::Relaxed),
            "skipped_bytes": c.skipped_bytes.load(Ordering::Relaxed),
            "rejected_frames": c.rejected_frames.load(Ordering::Relaxed),
            "clock_steps_back": c.clock_steps_back.load(Ordering::Relaxed),
        }))).collect::<serde_json::Map<_, _>>(),
        "gnss_fix": fix.map(FixQuality::name),
        "source_errors": source_errors,
        "georef": georef_report,
    });
    if args.json {
        println!("{summary}");
    } else {
        print_summary(&summary);
    }
    if let Some(w) = &georef_warning {
        eprintln!("warning: {w}");
    }
    if !source_errors.is_empty() {
        bail!("a source failed: {}", source_errors.join("; "));
    }
    Ok(())
}

/// What the writer saw on `/lidar/ibeo`.
#[derive(Debug, Default)]
struct LuxCounts {
    /// Scan data messages (0x2202).
    scans: u64,
    /// Scans since the last status line.
    window_scans: u64,
    /// Other well-formed Ibeo messages (errors/warnings, vehicle state, ...).
    other_messages: u64,
    /// Messages that do not parse (cannot come from the framer; counted anyway).
    bad_messages: u64,
}

impl LuxCounts {
    fn any(&self) -> bool {
        self.scans + self.other_messages + self.bad_messages > 0
    }
}

fn describe(e: &Endpoint) -> String {
    match e {
        Endpoint::Udp { bind, .. } => format!("UDP {bind}"),
        Endpoint::Tcp { connect } => format!("TCP {connect}"),
        Endpoint::Serial { path, baud } => format!("serial {} @ {baud}", path.display()),
    }
}

fn file_size(path: &Path) -> u64 {
    std::fs::metadata(path).map_or(0, |m| m.len())
}

fn status_json(
    counts: &BTreeMap<String, StreamCounts>,
    running: &[RunningSource],
    monitor: &PacketStreamMonitor,
    fix: Option<FixQuality>,
    window_s: f64,
    elapsed_s: f64,
    bytes: u64,
) -> Value {
    let rates: serde_json::Map<String, Value> = counts
        .iter()
        .map(|(k, c)| {
            (
                k.clone(),
                json!(c.window_messages as f64 / window_s.max(1e-9)),
            )
        })
        .collect();
    let overflows: u64 = running
        .iter()
        .map(|r| r.counters.queue_overflows.load(Ordering::Relaxed))
        .sum();
    json!({
        "event": "status",
        "elapsed_s": elapsed_s,
        "rates_hz": rates,
        "messages": counts.values().map(|c| c.messages).sum::<u64>(),
        "rpm": monitor.rpm(),
        "velodyne_lost_packets": monitor.lost_packets(),
        "queue_overflows": overflows,
        "gnss_fix": fix.map(FixQuality::name),
        "file_bytes": bytes,
    })
}

fn status_line(s: &Value) -> String {
    let rate = |k: &str| s["rates_hz"][k].as_f64().unwrap_or(0.0);
    let g = &s["georef"];
    let georef = if g.is_null() {
        String::new()
    } else if let Some(e) = g["error"].as_str() {
        format!("  georef failed: {e}")
    } else if !g["fell_behind_at_message"].is_null() {
        "  georef fell behind".to_owned()
    } else {
        format!(
            "  georef {:.2} M points, {} held, latency {}",
            g["points_written"].as_f64().unwrap_or(0.0) / 1e6,
            g["packets_held"],
            g["latency_s"]
                .as_f64()
                .map_or("-".to_owned(), |l| format!("{l:.2} s"))
        )
    };
    let lidar = match s["lux_scans_per_s"].as_f64() {
        Some(scans) => format!("lux {scans:>5.1} scans/s ({:.0} messages/s)", rate("ibeo")),
        None => format!(
            "lidar {:>6.0}/s  pos {:>3.0}/s  rpm {}",
            rate("velodyne-data"),
            rate("velodyne-position"),
            s["rpm"]
                .as_f64()
                .map_or("-".to_owned(), |r| format!("{r:.0}")),
        ),
    };
    format!(
        "{:>7.1} s  {lidar}  imu {:>4.0}/s  gnss {:>3.0}/s fix {}  lost {}  overflows {}  {:.1} MB",
        s["elapsed_s"].as_f64().unwrap_or(0.0),
        rate("mip"),
        rate("sbp") + rate("nmea") + rate("novatel"),
        s["gnss_fix"].as_str().unwrap_or("-"),
        s["velodyne_lost_packets"],
        s["queue_overflows"],
        s["file_bytes"].as_f64().unwrap_or(0.0) / 1e6,
    ) + &georef
}

fn print_summary(s: &Value) {
    println!(
        "recorded {} messages in {:.3} s ({:.0} messages/s), CPU {}",
        s["messages"],
        s["duration_s"].as_f64().unwrap_or(0.0),
        s["messages_per_s"].as_f64().unwrap_or(0.0),
        s["cpu_percent"]
            .as_f64()
            .map_or("-".to_owned(), |c| format!("{c:.1} %")),
    );
    if let Some(streams) = s["streams"].as_object() {
        for (k, v) in streams {
            println!(
                "  {k:<18} {:>9} messages {:>12} bytes",
                v["messages"], v["bytes"]
            );
        }
    }
    let v = &s["velodyne"];
    println!(
        "  velodyne: {} packets, {} lost in {} gaps, {} out of order, {} bad; rpm {}",
        v["packets"],
        v["lost_packets"],
        v["gaps"],
        v["out_of_order_packets"],
        v["bad_packets"],
        v["rpm"]
            .as_f64()
            .map_or("-".to_owned(), |r| format!("{r:.1}"))
    );
    let lux = &s["ibeo"];
    if !lux.is_null() {
        println!(
            "  ibeo: {} scans ({:.1} scans/s), {} other messages, {} bad",
            lux["scans"],
            lux["scans_per_s"].as_f64().unwrap_or(0.0),
            lux["other_messages"],
            lux["bad_messages"]
        );
    }
    println!("  queue overflows: {}", s["queue_overflows"]);
    if let Some(sources) = s["sources"].as_object() {
        for (k, v) in sources {
            println!(
                "  source {k}: {} messages, {} wrong-size datagrams, {} bad checksums, {} rejected frames, {} bytes skipped",
                v["messages"],
                v["wrong_size_datagrams"],
                v["bad_checksums"],
                v["rejected_frames"],
                v["skipped_bytes"]
            );
        }
    }
    let g = &s["georef"];
    if !g.is_null() {
        match g["error"].as_str() {
            Some(e) => println!("  georef: no live cloud: {e}"),
            None => println!(
                "  georef: {} points → {} ({}), latency mean {} max {}, equals convert: {}",
                g["points_out"],
                g["output"].as_str().unwrap_or(""),
                g["crs"].as_str().unwrap_or(""),
                g["latency_s"]["mean"]
                    .as_f64()
                    .map_or("-".to_owned(), |l| format!("{l:.2} s")),
                g["latency_s"]["max"]
                    .as_f64()
                    .map_or("-".to_owned(), |l| format!("{l:.2} s")),
                g["equals_convert"]
            ),
        }
    }
    if let Some(files) = s["files"].as_array() {
        for f in files {
            println!(
                "  wrote {} ({} messages, {} bytes)",
                f["path"].as_str().unwrap_or(""),
                f["messages"],
                f["bytes"]
            );
        }
    }
}

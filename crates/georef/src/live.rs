//! Live georeferencing (`record --georef`): the `convert` pipeline run on
//! the messages of a session as they are recorded, writing the cloud as it
//! goes, so that the result equals `convert --session` run later on the
//! recorded file.
//!
//! Every message is fed in the order it is written to the MCAP file, so the
//! navigation ([`SessionNavigation`]) and the capture scan
//! ([`CaptureScanner`]) see what `convert` reads, in the same order; the
//! packets go through the same [`PacketPipeline`] (same tasks)
//! and the same per-point chain ([`GeorefChain`]). What differs is only
//! *when* things are decided:
//!
//! - **Model, hour, ENU origin** are decided once, before the first packet
//!   enters the pipeline: the model from the rig (or the first 1000 data
//!   packets, as the scan does), the hour from the first valid $GPRMC once
//!   the data packets place it, the origin from the rig (or the first
//!   geodetic fix). Packets are held until then. At the end they are
//!   checked against what `convert` decides on the whole session; a
//!   difference is reported ([`LiveSummary::divergences`]), never silent.
//! - **The trajectory** is rebuilt from the navigation so far every
//!   `rebuild_interval_s` of received data; a data packet is held until the
//!   track's end is past its last firing (plus one linear pose span), since
//!   a [`PoseTrack`]'s intervals before its last sample do not change when
//!   samples are appended. Each new track is checked to extend the previous
//!   one ([`PoseTrack::extends`]): a gap limit that moved with a stream's
//!   median interval, or a late measurement inside the track, is reported
//!   as a divergence. At the end the track is the whole navigation's.
//!
//! Not live: `time.* = "host"` (Olson's clock sync needs each whole
//! stream), and the LiDAR hour from the trajectory when the capture has no
//! $GPRMC (it needs the whole span): [`LiveGeoreferencer::new`] refuses the
//! first, and the second holds every packet to the end (up to
//! `max_held_packets`, then the live cloud is abandoned with an error).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ::velodyne::packet::{DATA_PACKET_SIZE, DataPacket, POSITION_PACKET_SIZE};
use sensors::mcap::SessionStream;

use crate::capture_scan::CaptureScanner;
use crate::convert::{
    ConvertSummary, GeorefStage, HourSource, LidarSetup, POSE_SPAN_S, SensorCounts,
    VelodyneConvertCounts, VelodyneConvertOptions, enu_origin, timed_navigation,
};
use crate::error::{Error, Result};
use crate::geodesy::Geodetic;
use crate::navigation::SessionNavigation;
use crate::rig::{ClockSource, Rig};
use crate::trajectory::{PoseTrack, TrackConfig};
use crate::velodyne::{DecodedPackets, PacketClock, PacketPipeline, PacketTimer};
use crate::velodyne_input::{Container, InputCounts, InputWalk, PayloadKind, VelodynePayload};

/// Longest time from a data packet's timestamp to its last firing, seconds
/// (a VLP-16 packet spans 24 × 55.296 µs = 1.327 ms; every model is shorter
/// than 2 ms).
const PACKET_SPAN_S: f64 = 2e-3;

/// How the live georeferencer runs, beyond the rig.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// The `convert` options (interpolation, firing model, calibration).
    pub convert: VelodyneConvertOptions,
    /// Received data (host receive time, seconds) between two rebuilds of
    /// the trajectory while packets wait for it.
    pub rebuild_interval_s: f64,
    /// Data packets held at most while waiting for the hour, the model, the
    /// origin or the trajectory; beyond that the oldest is let through
    /// anyway (counted in [`LiveSummary::released_uncovered`]) once running,
    /// or the live cloud is abandoned before.
    pub max_held_packets: usize,
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions {
            convert: VelodyneConvertOptions::default(),
            rebuild_interval_s: 0.5,
            max_held_packets: 65_536,
        }
    }
}

/// A data packet waiting for the trajectory (or for the run to start).
struct HeldPacket {
    bytes: Vec<u8>,
    host_ns: i64,
    record_index: u64,
    /// The packet's first firing on the pipeline's scale, once running
    /// (None for a packet that does not parse: it goes through at once).
    time_s: Option<f64>,
}

/// What was decided before the first packet, and checked at the end.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Decisions {
    model: ::velodyne::Model,
    hour_source: HourSource,
    hour_start_unix: f64,
    origin: Geodetic,
}

struct Running {
    /// On the latest trajectory: a task in flight keeps the one current
    /// when it was handed over (one that covers its packets).
    pipeline: PacketPipeline<GeorefStage>,
    timer: PacketTimer,
    decisions: Decisions,
    config: TrackConfig,
    track: Arc<PoseTrack>,
    frame_name: String,
}

/// How far behind the live cloud is: counts for a status line.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LiveProgress {
    /// Whether the pipeline has started (model, hour, origin, trajectory known).
    pub running: bool,
    /// Data packets handed to the cloud writer.
    pub packets_written: u64,
    /// Points handed to the cloud writer.
    pub points_written: u64,
    /// Data packets waiting for the trajectory (or for the start).
    pub packets_held: usize,
    /// Delay between the receipt of the oldest packet of the last task
    /// written and its points reaching the writer (as the feeding side
    /// learns it), seconds (host clock).
    pub last_latency_s: Option<f64>,
    /// The largest such delay so far, seconds.
    pub max_latency_s: Option<f64>,
    /// Mean of those delays so far (one per push that saw tasks written), seconds.
    pub mean_latency_s: Option<f64>,
}

/// What a live run did.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveSummary {
    /// The run, as `convert` reports it.
    pub convert: ConvertSummary,
    /// Trajectory rebuilds while running.
    pub rebuilds: u64,
    /// Data packets let through before the trajectory covered them (held
    /// longer than `max_held_packets`): their points may lack a pose
    /// `convert` would give them (reported as a divergence when so).
    pub released_uncovered: u64,
    /// Where the live cloud may not equal `convert` on the recorded
    /// session, and why; empty when it equals it.
    pub divergences: Vec<String>,
    /// Latency and throughput counts.
    pub progress: LiveProgress,
}

/// The live georeferencer: fed every message as it is written to the
/// session, it writes the cloud `convert --session` would write.
pub struct LiveGeoreferencer {
    rig: Rig,
    options: LiveOptions,
    output: PathBuf,
    navigation: SessionNavigation,
    scanner: CaptureScanner,
    counts: InputCounts,
    held: VecDeque<HeldPacket>,
    running: Option<Running>,
    messages: u64,
    first_data_host_ns: Option<i64>,
    last_rebuild_host_ns: Option<i64>,
    rebuilds: u64,
    released_uncovered: u64,
    uncovered_spans: Vec<(f64, f64)>,
    divergences: Vec<String>,
    progress: LiveProgress,
    latency_sum_s: f64,
    latency_chunks: u64,
    now_ns: Box<dyn Fn() -> i64 + Send>,
}

impl LiveGeoreferencer {
    /// A live run of `rig` into `output`. `now_ns` is the host clock (ns
    /// since the UNIX epoch, the clock the receive times come from), for
    /// the latency counts. Errors: a rig that cannot be georeferenced live
    /// (`time.* = "host"`).
    pub fn new(
        rig: Rig,
        options: LiveOptions,
        output: &Path,
        now_ns: Box<dyn Fn() -> i64 + Send>,
    ) -> Result<Self> {
        for (key, source) in [
            ("time.lidar", rig.time.lidar),
            ("time.imu", rig.time.imu),
            ("time.gnss", rig.time.gnss),
        ] {
            if source == ClockSource::Host {
                return Err(Error::RigValue {
                    key: key.into(),
                    message: "\"host\" needs the whole stream for the clock sync: live \
                              georeferencing needs \"gps\" clocks (record the session and \
                              run convert afterwards)"
                        .into(),
                });
            }
        }
        rig.validate()?;
        Ok(LiveGeoreferencer {
            rig,
            options,
            output: output.to_owned(),
            navigation: SessionNavigation::new(),
            scanner: CaptureScanner::new(),
            counts: InputCounts::default(),
            held: VecDeque::new(),
            running: None,
            messages: 0,
            first_data_host_ns: None,
            last_rebuild_host_ns: None,
            rebuilds: 0,
            released_uncovered: 0,
            uncovered_spans: Vec::new(),
            divergences: Vec::new(),
            progress: LiveProgress::default(),
            latency_sum_s: 0.0,
            latency_chunks: 0,
            now_ns,
        })
    }

    /// Where the live cloud stands.
    pub fn progress(&self) -> LiveProgress {
        let mut p = self.progress;
        p.running = self.running.is_some();
        p.packets_held = self.held.len();
        p
    }

    /// Feeds one message as written to the session: its stream, bytes and
    /// host receive time (ns since the UNIX epoch).
    pub fn push(&mut self, stream: &SessionStream, data: &[u8], host_ns: u64) -> Result<()> {
        let record_index = self.messages;
        self.messages += 1;
        self.counts.frames += 1;
        let host = i64::try_from(host_ns).unwrap_or(i64::MAX);
        let kind = match stream {
            SessionStream::VelodyneData => PayloadKind::Data,
            SessionStream::VelodynePosition => PayloadKind::Position,
            other => {
                self.counts.other_ports += 1;
                self.navigation.push(other, data, 0, host_ns);
                return self.advance(host, false);
            }
        };
        let size_ok = match kind {
            PayloadKind::Data => data.len() == DATA_PACKET_SIZE,
            PayloadKind::Position => data.len() == POSITION_PACKET_SIZE,
        };
        if !size_ok {
            self.counts.wrong_size += 1;
            return Ok(());
        }
        let payload = VelodynePayload {
            kind,
            bytes: data,
            host_time_ns: Some(host),
            record_index,
            offset: 0,
        };
        self.scanner.push(&payload);
        match kind {
            PayloadKind::Position => {
                self.counts.position_payloads += 1;
                self.advance(host, false)
            }
            PayloadKind::Data => {
                self.counts.data_payloads += 1;
                self.first_data_host_ns.get_or_insert(host);
                let time_s = match self.running.as_mut() {
                    Some(r) => packet_time(&mut r.timer, data, host, record_index)?,
                    None => None,
                };
                self.held.push_back(HeldPacket {
                    bytes: data.to_vec(),
                    host_ns: host,
                    record_index,
                    time_s,
                });
                self.advance(host, true)
            }
        }
    }

    /// Starts the pipeline when everything it needs is known, releases the
    /// packets the trajectory covers, and rebuilds the trajectory when the
    /// oldest held packet waits for it.
    fn advance(&mut self, host_ns: i64, data: bool) -> Result<()> {
        if self.running.is_none() {
            let due = self
                .last_rebuild_host_ns
                .is_none_or(|t| host_ns - t >= (self.options.rebuild_interval_s * 1e9) as i64);
            if data && due && !self.held.is_empty() {
                self.last_rebuild_host_ns = Some(host_ns);
                self.try_start()?;
            }
            if self.running.is_none() {
                if self.held.len() > self.options.max_held_packets {
                    return Err(Error::NoData(format!(
                        "live georeferencing could not start within {} data packets: {}",
                        self.options.max_held_packets,
                        self.waiting_for()
                    )));
                }
                return Ok(());
            }
        }
        self.release_covered()?;
        let waiting = self.held.front().is_some_and(|p| p.time_s.is_some());
        let due = self
            .last_rebuild_host_ns
            .is_none_or(|t| host_ns - t >= (self.options.rebuild_interval_s * 1e9) as i64);
        if waiting && due {
            self.last_rebuild_host_ns = Some(host_ns);
            if let Some(track) = self.track_of_snapshot()? {
                self.replace_track(track);
                self.rebuilds += 1;
                self.release_covered()?;
            }
        }
        while self.held.len() > self.options.max_held_packets {
            let p = self.held.pop_front().expect("held is not empty");
            if let Some(t) = p.time_s {
                self.released_uncovered += 1;
                match self.uncovered_spans.last_mut() {
                    Some(s) if t <= s.1 + 1.0 => s.1 = s.1.max(t + PACKET_SPAN_S),
                    _ => self.uncovered_spans.push((t, t + PACKET_SPAN_S)),
                }
            }
            self.release(p)?;
        }
        Ok(())
    }

    fn first_data_host_s(&self) -> Result<f64> {
        self.first_data_host_ns
            .map(|ns| ns as f64 * 1e-9)
            .ok_or_else(|| Error::NoData("no Velodyne data packets in the session".into()))
    }

    fn waiting_for(&self) -> String {
        let mut what = Vec::new();
        if self.model().is_none() {
            what.push("the model (first 1000 data packets)");
        }
        if self.rig.time.lidar == ClockSource::Gps && self.scanner.settled_hour().is_none() {
            what.push(if self.scanner.has_fix() {
                "the data packets that place the first $GPRMC"
            } else {
                "a valid $GPRMC in the position packets (the hour of the LiDAR clock)"
            });
        }
        if what.is_empty() {
            what.push("an ENU origin and a trajectory (attitude and RTK fixes that overlap)");
        }
        what.join(", ")
    }

    fn model(&self) -> Option<::velodyne::Model> {
        self.options
            .convert
            .model
            .or_else(|| crate::convert::rig_model(self.rig.lidar.model))
            .or(self.scanner.model().map(|e| e.model))
    }

    /// The trajectory of the navigation so far, when there is one.
    fn track_of_snapshot(&self) -> Result<Option<PoseTrack>> {
        let Some(r) = self.running.as_ref() else {
            return Ok(None);
        };
        let nav = self.navigation.snapshot()?;
        let timed = timed_navigation(&self.rig, &nav)?;
        Ok(PoseTrack::new(&r.config, &timed.attitudes, &timed.positions).ok())
    }

    fn try_start(&mut self) -> Result<()> {
        let Some(model) = self.model() else {
            return Ok(());
        };
        let hour = match self.rig.time.lidar {
            ClockSource::Gps => match self.scanner.settled_hour() {
                Some(h) => Some(h),
                None => return Ok(()),
            },
            _ => None,
        };
        let nav = self.navigation.snapshot()?;
        let Ok(origin) = enu_origin(&self.rig, &nav) else {
            return Ok(());
        };
        let timed = timed_navigation(&self.rig, &nav)?;
        let config = crate::convert::track_config(&self.rig, &self.options.convert, origin)?;
        let Ok(track) = PoseTrack::new(&config, &timed.attitudes, &timed.positions) else {
            return Ok(());
        };
        let (hour_source, hour_start_unix, clock) = match hour {
            Some(h) => crate::convert::gps_packet_clock(
                &self.rig,
                HourSource::Gprmc,
                h.first_packet_hour_unix,
            ),
            None => crate::convert::received_packet_clock(&self.rig, self.first_data_host_s()?),
        };
        self.start(
            model,
            hour_source,
            hour_start_unix,
            clock,
            origin,
            config,
            track,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn start(
        &mut self,
        model: ::velodyne::Model,
        hour_source: HourSource,
        hour_start_unix: f64,
        clock: PacketClock,
        origin: Geodetic,
        config: TrackConfig,
        track: PoseTrack,
    ) -> Result<()> {
        let setup = LidarSetup::new(&self.rig, &self.options.convert, model, origin)?;
        let track = Arc::new(track);
        let stage = GeorefStage {
            track: Arc::clone(&track),
            chain: setup.chain.clone(),
        };
        let pipeline = PacketPipeline::new(
            setup.decoder.clone(),
            clock.clone(),
            stage,
            setup.cloud_options.clone(),
            &self.output,
        )?;
        let mut timer = PacketTimer::new(clock);
        for p in &mut self.held {
            p.time_s = packet_time(&mut timer, &p.bytes, p.host_ns, p.record_index)?;
        }
        self.running = Some(Running {
            pipeline,
            timer,
            decisions: Decisions {
                model,
                hour_source,
                hour_start_unix,
                origin,
            },
            config,
            track,
            frame_name: setup.chain.frame.name(),
        });
        Ok(())
    }

    fn replace_track(&mut self, track: PoseTrack) {
        let Some(r) = self.running.as_mut() else {
            return;
        };
        if !track.extends(&r.track) {
            self.divergences.push(format!(
                "the trajectory changed inside its earlier span (GPS {:.3} – {:.3} s): a \
                 stream's gap limit moved with its median interval, or a measurement arrived \
                 late; points already written may differ from convert's",
                r.track.start_s(),
                r.track.end_s()
            ));
        }
        let track = Arc::new(track);
        let chain = r.pipeline.stage().chain.clone();
        r.pipeline.replace_stage(GeorefStage {
            track: Arc::clone(&track),
            chain,
        });
        r.track = track;
    }

    fn release_covered(&mut self) -> Result<()> {
        loop {
            let Some(r) = self.running.as_ref() else {
                return Ok(());
            };
            let covered = match self.held.front() {
                None => return Ok(()),
                Some(p) => p
                    .time_s
                    .is_none_or(|t| t + PACKET_SPAN_S + POSE_SPAN_S < r.track.end_s()),
            };
            if !covered {
                return Ok(());
            }
            let p = self.held.pop_front().expect("front exists");
            self.release(p)?;
        }
    }

    fn release(&mut self, p: HeldPacket) -> Result<()> {
        let Some(r) = self.running.as_mut() else {
            return Ok(());
        };
        let decoded = r.pipeline.push(&VelodynePayload {
            kind: PayloadKind::Data,
            bytes: &p.bytes,
            host_time_ns: Some(p.host_ns),
            record_index: p.record_index,
            offset: 0,
        })?;
        if let Some(d) = decoded {
            self.note_decoded(d);
        }
        Ok(())
    }

    fn note_decoded(&mut self, d: DecodedPackets) {
        self.progress.packets_written += d.packets as u64;
        self.progress.points_written += d.points;
        if let Some(h) = d.oldest_host_ns {
            let latency = ((self.now_ns)() - h) as f64 * 1e-9;
            self.progress.last_latency_s = Some(latency);
            self.progress.max_latency_s = Some(
                self.progress
                    .max_latency_s
                    .map_or(latency, |m| m.max(latency)),
            );
            self.latency_sum_s += latency;
            self.latency_chunks += 1;
            self.progress.mean_latency_s = Some(self.latency_sum_s / self.latency_chunks as f64);
        }
    }

    /// The session has ended: the trajectory becomes the whole navigation's,
    /// the packets still held go through, the cloud is finished; the early
    /// decisions are checked against what `convert` decides on the whole
    /// session.
    pub fn finish(mut self) -> Result<LiveSummary> {
        let navigation = std::mem::take(&mut self.navigation).finish()?;
        let scan = std::mem::take(&mut self.scanner).finish(&InputWalk {
            container: Container::Mcap,
            counts: self.counts,
            container_error: None,
        });
        let timed = timed_navigation(&self.rig, &navigation)?;
        let origin = enu_origin(&self.rig, &navigation)?;
        let config = crate::convert::track_config(&self.rig, &self.options.convert, origin)?;
        let track = PoseTrack::new(&config, &timed.attitudes, &timed.positions)?;
        let model = self
            .model()
            .ok_or_else(|| Error::NoData("no Velodyne data packets in the session".into()))?;
        let (hour_source, hour_start_unix, clock) = crate::convert::lidar_packet_clock(
            &self.rig,
            &scan,
            (track.start_s(), track.end_s()),
            || self.first_data_host_s(),
        )?;
        let decisions = Decisions {
            model,
            hour_source,
            hour_start_unix,
            origin,
        };
        match self.running.as_ref() {
            None => self.start(
                model,
                hour_source,
                hour_start_unix,
                clock,
                origin,
                config,
                track,
            )?,
            Some(r) => {
                if r.decisions != decisions {
                    self.divergences.push(format!(
                        "decided live: {:?}; convert decides on the whole session: {decisions:?}",
                        r.decisions
                    ));
                }
                self.replace_track(track);
            }
        }
        while let Some(p) = self.held.pop_front() {
            self.release(p)?;
        }
        let r = self.running.take().expect("started above");
        for &(a, b) in &self.uncovered_spans {
            if r.track.has_pose_between(a, b + POSE_SPAN_S) {
                self.divergences.push(format!(
                    "data packets between GPS {a:.3} and {b:.3} s went through before the \
                     trajectory covered them (more than {} held); convert gives some of \
                     their points a pose",
                    self.options.max_held_packets
                ));
            }
        }
        let track = Arc::clone(&r.track);
        let decisions = r.decisions;
        let frame_name = r.frame_name.clone();
        let result = r.pipeline.finish(None)?;
        let progress = self.progress();
        Ok(LiveSummary {
            convert: ConvertSummary {
                sensor: SensorCounts::Velodyne(VelodyneConvertCounts {
                    model: decisions.model,
                    counts: result.counts,
                    bad_packets: result.bad_packets,
                    hour_source: decisions.hour_source,
                    hour_start_unix: decisions.hour_start_unix,
                    container_error: None,
                }),
                no_pose: result.stage_drops,
                leap_seconds: self.rig.time.leap_seconds,
                time_span_s: result.time_span_s,
                trajectory_span_s: (track.start_s(), track.end_s()),
                track: *track.stats(),
                origin: decisions.origin,
                crs: frame_name,
                cloud: result.cloud,
                trajectory_rows: None,
                clocks: Vec::new(),
            },
            rebuilds: self.rebuilds,
            released_uncovered: self.released_uncovered,
            divergences: self.divergences,
            progress: LiveProgress {
                running: true,
                packets_held: 0,
                ..progress
            },
        })
    }
}

/// The first firing of a data packet on the pipeline's scale, feeding the
/// timer exactly as the pipeline does (None for a packet that does not
/// parse: the pipeline skips it too).
fn packet_time(
    timer: &mut PacketTimer,
    bytes: &[u8],
    host_ns: i64,
    record_index: u64,
) -> Result<Option<f64>> {
    let Ok(packet) = DataPacket::from_bytes(bytes) else {
        return Ok(None);
    };
    let us = packet.timestamp_us();
    let base = timer.base_of(us, Some(host_ns), record_index, 0)?;
    Ok(Some(base + f64::from(us) * 1e-6))
}

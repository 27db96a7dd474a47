//! The Velodyne side of the sensor-neutral pipeline: its decoded batch
//! ([`velodyne::PointBatch`]) as [`SensorPoints`], and the packet pipeline
//! shared by `decode` and `convert`.
//!
//! Data packets are gathered in order; every [`TASK_PACKETS`] packets
//! (with their neighbours as context for the rotor fit, so results do not
//! depend on task boundaries) become one task of the streaming engine
//! ([`crate::pipeline`]) that rayon runs while the feeding thread goes on
//! gathering. Each task hands its points to a [`PointStage`] (sensor frame
//! for `decode`, the georeferencing chain for `convert`), and one writer
//! thread writes the slabs strictly in input order. At most
//! [`TASKS_IN_FLIGHT`] tasks are ahead of the writer: memory stays bounded
//! whatever the input length.

use std::path::Path;
use std::sync::Arc;

use ::velodyne::decoder::MAX_FIT_PACKETS;
use ::velodyne::packet::DATA_PACKET_SIZE;
use ::velodyne::{DataPacket, DecodeCounts, Decoder, PointBatch};

use crate::error::{Error, Result};
use crate::pipeline::{PointStage, PoseDrops, TASKS_IN_FLIGHT, TaskStream, time_span};
use crate::points::{PointFrame, SensorPoints};
use crate::time_sync::MappedPacketClock;
use crate::velodyne_input::{PayloadKind, VelodyneInputOptions, VelodynePayload, for_each_payload};
use las_io::extra_bytes::{AZIMUTH, ExtraDimension, RANGE, RING};
use las_io::packer::{FORMAT6_RECORD_LEN, PackedSlab, PointFields, RecordPacker};
use las_io::writer::{CloudOptions, CloudSummary};

/// Packets decoded per parallel task (the slabs' boundaries: the cloud does
/// not depend on them, but they stay fixed so that runs are reproducible).
pub const TASK_PACKETS: usize = 256;
/// Packet buffers of finished tasks kept for reuse by the feeding thread.
const SPARE_ARENAS: usize = TASKS_IN_FLIGHT + 2;

/// What the pipeline did.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineSummary {
    /// Decoder counts (packets, points, zero distances, out of range, ...).
    pub counts: DecodeCounts,
    /// Points the stage dropped, by reason.
    pub stage_drops: PoseDrops,
    /// Data packets skipped as corrupt (bad block flag or azimuth).
    pub bad_packets: u64,
    /// The first corrupt packet in input order: record index, byte offset,
    /// reason.
    pub first_bad_packet: Option<(u64, u64, String)>,
    /// First and last firing time of the decoded points, seconds on the
    /// pipeline's time scale.
    pub time_span_s: Option<(f64, f64)>,
    /// The cloud written.
    pub cloud: CloudSummary,
    /// Damage at the end of the container (decoding stopped there), if any.
    pub container_error: Option<String>,
}

impl PipelineSummary {
    fn empty() -> PipelineSummary {
        PipelineSummary {
            counts: DecodeCounts::default(),
            stage_drops: PoseDrops::default(),
            bad_packets: 0,
            first_bad_packet: None,
            time_span_s: None,
            cloud: CloudSummary {
                points: 0,
                min: [f64::NAN; 3],
                max: [f64::NAN; 3],
            },
            container_error: None,
        }
    }
}

/// Where a gathered data packet came from, and its hour.
#[derive(Debug, Clone, Copy)]
struct PacketOrigin {
    /// Position among the data payloads pushed (corrupt ones included).
    seq: u64,
    record_index: u64,
    offset: u64,
    host_time_ns: Option<i64>,
    hour_base_s: f64,
}

/// A corrupt data packet: its position among the data payloads pushed, and
/// what the summary reports (record index, byte offset, reason).
type BadPacket = (u64, (u64, u64, String));

/// Data packets gathered for decoding, copied into one buffer (MCAP payloads
/// live in a decompression buffer that the next message reuses). Each task
/// takes the buffer of its packets (with the rotor fit's context on both
/// sides) and hands it back when decoded.
#[derive(Debug, Default)]
struct PacketArena {
    bytes: Vec<u8>,
    origins: Vec<PacketOrigin>,
}

impl PacketArena {
    fn push(&mut self, packet: &[u8], origin: PacketOrigin) {
        self.bytes.extend_from_slice(packet);
        self.origins.push(origin);
    }

    fn len(&self) -> usize {
        self.origins.len()
    }

    fn clear(&mut self) {
        self.bytes.clear();
        self.origins.clear();
    }

    /// Appends the packets of `other` from index `from` on.
    fn extend_from(&mut self, other: &PacketArena, from: usize) {
        let from = from.min(other.len());
        self.bytes
            .extend_from_slice(other.bytes.get(from * DATA_PACKET_SIZE..).unwrap_or(&[]));
        self.origins.extend_from_slice(&other.origins[from..]);
    }

    fn views(&self) -> Vec<&DataPacket> {
        self.bytes
            .chunks_exact(DATA_PACKET_SIZE)
            .map(|b| DataPacket::from_bytes(b).expect("validated when gathered"))
            .collect()
    }
}

/// How the packets' µs-past-the-hour counters become the pipeline's time.
#[derive(Debug, Clone)]
pub enum PacketClock {
    /// The start of the first packet's hour on the pipeline's time scale
    /// (GPS seconds, or 0 for seconds past the hour); the hour advances at
    /// each top-of-hour wrap of the counters.
    Hour(f64),
    /// The LiDAR clock synchronised to the host clock (`host` mode).
    Mapped(MappedPacketClock),
    /// Each packet at its host receive time (`receive` mode, for comparison).
    Received {
        /// GPS − UTC, seconds.
        leap_seconds: i32,
        /// Fixed extra offset, seconds (rig `time.lidar_offset_s`).
        offset_s: f64,
    },
}

/// The pipeline's time base of each data packet, from its µs-past-the-hour
/// counter: one per stream, fed every valid data packet in stream order (the
/// hour advances at the counters' top-of-hour wraps). The pipeline keeps
/// one; a live driver keeps its own on the same packets to know a packet's
/// time before it hands it over.
#[derive(Debug, Clone)]
pub struct PacketTimer {
    clock: PacketClock,
    tracker: ::velodyne::clock::HourTracker,
}

impl PacketTimer {
    /// A timer starting at `clock`.
    pub fn new(clock: PacketClock) -> PacketTimer {
        let tracker = ::velodyne::clock::HourTracker::new(match &clock {
            PacketClock::Hour(first_hour_s) => *first_hour_s,
            PacketClock::Mapped(_) | PacketClock::Received { .. } => 0.0,
        });
        PacketTimer { clock, tracker }
    }

    /// The base (seconds on the pipeline's scale) that the next data packet's
    /// counter `counter_us` is added to; `host_time_ns` is its receive time
    /// (needed in `receive` mode; the error names `record_index`/`offset`).
    pub fn base_of(
        &mut self,
        counter_us: u32,
        host_time_ns: Option<i64>,
        record_index: u64,
        offset: u64,
    ) -> Result<f64> {
        Ok(match &mut self.clock {
            PacketClock::Hour(_) => self.tracker.hour_of(counter_us),
            PacketClock::Mapped(m) => m.base_for(counter_us),
            PacketClock::Received {
                leap_seconds,
                offset_s,
            } => {
                let host_ns = host_time_ns.ok_or_else(|| {
                    Error::NoData(format!(
                        "data packet at record {record_index} (byte {offset}) has no host receive time \
                         (time.lidar = \"receive\" needs a pcap or MCAP capture)"
                    ))
                })?;
                crate::time_sync::received_packet_base(
                    host_ns,
                    counter_us,
                    *leap_seconds,
                    *offset_s,
                )
            }
        })
    }
}

/// Data packets a [`PacketPipeline::push`] saw written to the cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodedPackets {
    /// How many.
    pub packets: usize,
    /// Points of theirs the stage kept.
    pub points: u64,
    /// Host receive time of the oldest of them, ns since the UNIX epoch, if known.
    pub oldest_host_ns: Option<i64>,
}

/// What a task needs besides its packets and the stage.
struct TaskContext {
    decoder: Decoder,
    /// Packet buffers of decoded tasks, back to the feeding thread.
    spare_arenas: crossbeam_channel::Sender<PacketArena>,
}

/// What a task counted, sent on by the writer once its slab is written.
#[derive(Debug)]
struct TaskTally {
    packets: usize,
    points: u64,
    counts: DecodeCounts,
    drops: PoseDrops,
    span: Option<(f64, f64)>,
    bad: u64,
    first_bad: Option<BadPacket>,
    oldest_host_ns: Option<i64>,
}

/// The pipeline, fed one payload at a time: data packets are gathered, and
/// every [`TASK_PACKETS`] (plus the rotor fit's context on each side) are
/// handed to the thread pool as one task while the feeding thread goes on
/// gathering (at most [`TASKS_IN_FLIGHT`] tasks ahead of the writer); each
/// task decodes its packets and hands the points to the stage, and one
/// writer thread writes the slabs strictly in input order. The cloud does
/// not depend on how the payloads arrive (one by one, from a file walk,
/// live): task boundaries count packets.
///
/// ```
/// use las_io::writer::CloudOptions;
/// use georef::pipeline::SensorFrame;
/// use georef::velodyne::{PacketClock, PacketPipeline};
/// use georef::velodyne_input::{PayloadKind, VelodynePayload};
/// use ::velodyne::{Decoder, DecoderConfig, Model};
/// let dir = std::env::temp_dir().join(format!("pipeline-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let out = dir.join("one.las");
/// let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
/// let mut pipeline = PacketPipeline::new(
///     decoder, PacketClock::Hour(0.0), SensorFrame, CloudOptions::default(), &out,
/// ).unwrap();
/// let packet = ::velodyne::encode::DataPacketBuilder::new(Model::Vlp16, ::velodyne::ReturnMode::Strongest)
///     .to_bytes();
/// pipeline.push(&VelodynePayload {
///     kind: PayloadKind::Data, bytes: &packet, host_time_ns: None, record_index: 0, offset: 0,
/// }).unwrap();
/// let summary = pipeline.finish(None).unwrap();
/// assert_eq!(summary.counts.packets, 1);
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub struct PacketPipeline<S: PointStage<PointBatch> + 'static> {
    tasks: Arc<TaskContext>,
    stage: Arc<S>,
    timer: PacketTimer,
    context: usize,
    /// The packets of the next task, after the context it keeps from the
    /// previous one.
    pending: PacketArena,
    first_undecoded: usize,
    /// Data payloads pushed so far (the input order of corrupt packets).
    pushed: u64,
    summary: PipelineSummary,
    first_bad_seq: Option<u64>,
    /// Written since the last [`push`](Self::push) returned.
    fresh: Option<DecodedPackets>,
    spare_arenas: crossbeam_channel::Receiver<PacketArena>,
    stream: TaskStream<TaskTally>,
}

impl<S: PointStage<PointBatch> + 'static> PacketPipeline<S> {
    /// Starts a pipeline writing its cloud to `output` (a temporary file
    /// until [`finish`](Self::finish) renames it).
    pub fn new(
        decoder: Decoder,
        clock: PacketClock,
        stage: S,
        cloud_options: CloudOptions,
        output: &Path,
    ) -> Result<Self> {
        let context = decoder
            .config()
            .azimuth_fit_packets
            .clamp(1, MAX_FIT_PACKETS)
            / 2
            + 1;
        let (spare_sender, spare_arenas) = crossbeam_channel::unbounded::<PacketArena>();
        Ok(PacketPipeline {
            tasks: Arc::new(TaskContext {
                decoder,
                spare_arenas: spare_sender,
            }),
            stage: Arc::new(stage),
            timer: PacketTimer::new(clock),
            context,
            pending: PacketArena::default(),
            first_undecoded: 0,
            pushed: 0,
            summary: PipelineSummary::empty(),
            first_bad_seq: None,
            fresh: None,
            spare_arenas,
            stream: TaskStream::new(cloud_options, output)?,
        })
    }

    /// The stage the next tasks get.
    pub fn stage(&self) -> &S {
        &self.stage
    }

    /// Replaces the stage (e.g. a live stage on a longer trajectory): the
    /// packets not yet handed to the pool go through `stage`; tasks already
    /// handed over keep the stage they were given, so each packet meets the
    /// stage that was current when its task was complete, whatever the
    /// pool's timing.
    pub fn replace_stage(&mut self, stage: S) {
        self.stage = Arc::new(stage);
    }

    /// Counts of the tasks written so far and of the corrupt packets pushed
    /// (the cloud's are filled in by [`finish`](Self::finish)).
    pub fn summary(&self) -> &PipelineSummary {
        &self.summary
    }

    /// Feeds one payload (position packets are ignored; a corrupt data
    /// packet is counted and skipped). Returns the packets whose points the
    /// writer wrote since the last call, if any. Blocks only while
    /// [`TASKS_IN_FLIGHT`] tasks wait for the writer.
    pub fn push(&mut self, payload: &VelodynePayload<'_>) -> Result<Option<DecodedPackets>> {
        if payload.kind != PayloadKind::Data {
            return Ok(None);
        }
        let seq = self.pushed;
        self.pushed += 1;
        let packet = match DataPacket::from_bytes(payload.bytes) {
            Ok(p) => p,
            Err(e) => {
                self.summary.bad_packets += 1;
                self.note_bad((seq, (payload.record_index, payload.offset, e.to_string())));
                return self.take_written();
            }
        };
        let hour_base_s = self.timer.base_of(
            packet.timestamp_us(),
            payload.host_time_ns,
            payload.record_index,
            payload.offset,
        )?;
        self.pending.push(
            payload.bytes,
            PacketOrigin {
                seq,
                record_index: payload.record_index,
                offset: payload.offset,
                host_time_ns: payload.host_time_ns,
                hour_base_s,
            },
        );
        if self.pending.len() >= self.first_undecoded + TASK_PACKETS + self.context {
            self.submit(TASK_PACKETS)?;
        }
        self.take_written()
    }

    /// Hands the next `own` gathered packets (fewer at the end) to the pool
    /// as one task, with the context around them; the context the next
    /// task needs stays gathered.
    fn submit(&mut self, own: usize) -> Result<()> {
        let start = self.first_undecoded;
        let end = start.saturating_add(own).min(self.pending.len());
        if start >= end {
            return Ok(());
        }
        while self.stream.in_flight() >= TASKS_IN_FLIGHT as u64 {
            let note = self.stream.wait_for_note()?;
            self.merge(note);
        }
        let keep_from = end - self.context.min(end);
        let mut next = self.spare_arenas.try_recv().unwrap_or_default();
        next.clear();
        next.extend_from(&self.pending, keep_from);
        let packets = std::mem::replace(&mut self.pending, next);
        self.first_undecoded = end - keep_from;
        let tasks = Arc::clone(&self.tasks);
        let stage = Arc::clone(&self.stage);
        self.stream.submit(move |packer, slab| {
            let output = decode_task(&tasks, &*stage, &packets, start..end, packer, slab);
            if tasks.spare_arenas.len() < SPARE_ARENAS {
                let _ = tasks.spare_arenas.send(packets);
            }
            output
        })
    }

    /// Adds the tallies the writer sent and returns what was written since
    /// the last call.
    fn take_written(&mut self) -> Result<Option<DecodedPackets>> {
        while let Some(note) = self.stream.try_note()? {
            self.merge(note);
        }
        Ok(self.fresh.take())
    }

    /// Adds a written task's tally (tallies come in input order).
    fn merge(&mut self, t: TaskTally) {
        let s = &mut self.summary;
        s.counts.merge(&t.counts);
        s.bad_packets += t.bad;
        s.stage_drops.merge(&t.drops);
        crate::pipeline::widen_span(&mut s.time_span_s, t.span);
        if let Some(bad) = t.first_bad {
            self.note_bad(bad);
        }
        let fresh = self.fresh.get_or_insert(DecodedPackets {
            packets: 0,
            points: 0,
            oldest_host_ns: t.oldest_host_ns,
        });
        fresh.packets += t.packets;
        fresh.points += t.points;
    }

    /// Keeps `bad` as the first corrupt packet if it came before the one
    /// kept (corrupt packets are found by the feeding thread when they do
    /// not parse, by the tasks when they do not decode).
    fn note_bad(&mut self, (seq, bad): BadPacket) {
        if self.first_bad_seq.is_none_or(|first| seq < first) {
            self.first_bad_seq = Some(seq);
            self.summary.first_bad_packet = Some(bad);
        }
    }

    /// Decodes what is left, finishes the cloud (renamed into place) and
    /// returns what the pipeline did; `container_error` is the input's
    /// damage at its end, if any, for the summary.
    pub fn finish(mut self, container_error: Option<String>) -> Result<PipelineSummary> {
        while self.first_undecoded < self.pending.len() {
            if let Err(e) = self.submit(TASK_PACKETS) {
                return Err(self.fail(e));
            }
        }
        let mut notes = Vec::new();
        let written = self.stream.finish(|note| notes.push(note));
        for note in notes {
            self.merge(note);
        }
        let mut summary = std::mem::replace(&mut self.summary, PipelineSummary::empty());
        summary.cloud = written?;
        summary.container_error = container_error;
        Ok(summary)
    }

    /// Stops without a cloud (the partial file is removed) after the
    /// feeding side's error `e`, and returns the error to report: the
    /// writer's own (a coordinate out of range, I/O, a task's panic) when
    /// it had one — it is why the writer stopped, if it did — else `e`.
    pub fn fail(mut self, e: Error) -> Error {
        self.stream.fail(e)
    }
}

/// Data payloads copied out of the container by the reading thread of
/// [`run`], handed to the pipeline in order (the buffers come back for
/// reuse).
#[derive(Debug, Default)]
struct PayloadBatch {
    bytes: Vec<u8>,
    /// (end in `bytes`, host time, record index, byte offset) of each payload.
    payloads: Vec<(usize, Option<i64>, u64, u64)>,
}

impl PayloadBatch {
    fn push(&mut self, payload: &VelodynePayload<'_>) {
        self.bytes.extend_from_slice(payload.bytes);
        self.payloads.push((
            self.bytes.len(),
            payload.host_time_ns,
            payload.record_index,
            payload.offset,
        ));
    }

    fn len(&self) -> usize {
        self.payloads.len()
    }

    fn clear(&mut self) {
        self.bytes.clear();
        self.payloads.clear();
    }

    fn for_each(&self, mut f: impl FnMut(VelodynePayload<'_>) -> Result<()>) -> Result<()> {
        let mut start = 0;
        for &(end, host_time_ns, record_index, offset) in &self.payloads {
            f(VelodynePayload {
                kind: PayloadKind::Data,
                bytes: &self.bytes[start..end],
                host_time_ns,
                record_index,
                offset,
            })?;
            start = end;
        }
        Ok(())
    }
}

/// Data payloads per batch from the reading thread to the pipeline.
const READ_BATCH_PAYLOADS: usize = TASK_PACKETS;
/// Batches the reading thread may be ahead of the pipeline (about 2.5 MB).
const READ_AHEAD_BATCHES: usize = 8;

/// Runs the pipeline over the data packets of `bytes` into a cloud at
/// `output`, timing packets by `clock`: [`PacketPipeline::push`] for every
/// data payload of the walk, then [`PacketPipeline::finish`]. `progress` is
/// told the byte offset reached whenever tasks were written.
///
/// The container is walked (and MCAP chunks decompressed and checked) on a
/// thread of its own, a few batches ahead, so that reading overlaps the
/// parallel decoding instead of alternating with it.
#[allow(clippy::too_many_arguments)]
pub fn run<S: PointStage<PointBatch> + 'static>(
    bytes: &[u8],
    input: VelodyneInputOptions,
    decoder: &Decoder,
    clock: PacketClock,
    stage: S,
    cloud_options: CloudOptions,
    output: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<PipelineSummary> {
    let mut pipeline = PacketPipeline::new(decoder.clone(), clock, stage, cloud_options, output)?;
    let (full_sender, full) = crossbeam_channel::bounded::<PayloadBatch>(READ_AHEAD_BATCHES);
    let (spare_sender, spare) = crossbeam_channel::unbounded::<PayloadBatch>();
    std::thread::scope(|scope| {
        let reader = scope.spawn(move || {
            let mut batch = PayloadBatch::default();
            let stopped = || Error::NoData("the pipeline stopped reading".into());
            let walk = for_each_payload(bytes, input, |payload| {
                if payload.kind != PayloadKind::Data {
                    return Ok(());
                }
                batch.push(&payload);
                if batch.len() >= READ_BATCH_PAYLOADS {
                    let mut next = spare.try_recv().unwrap_or_default();
                    next.clear();
                    let ready = std::mem::replace(&mut batch, next);
                    full_sender.send(ready).map_err(|_| stopped())?;
                }
                Ok(())
            })?;
            if batch.len() > 0 {
                full_sender.send(batch).map_err(|_| stopped())?;
            }
            Ok(walk)
        });
        let mut failure = None;
        for batch in &full {
            let pushed = batch.for_each(|payload| {
                if pipeline.push(&payload)?.is_some() {
                    progress(payload.offset);
                }
                Ok(())
            });
            if let Err(e) = pushed {
                failure = Some(e);
                break;
            }
            let _ = spare_sender.send(batch);
        }
        // The reader, if still walking, fails its next send and stops.
        drop(full);
        let walk = reader
            .join()
            .unwrap_or_else(|_| Err(Error::NoData("the reading thread panicked".into())));
        match (failure, walk) {
            (Some(e), _) | (None, Err(e)) => Err(pipeline.fail(e)),
            (None, Ok(walk)) => {
                let summary = pipeline.finish(walk.container_error)?;
                progress(bytes.len() as u64);
                Ok(summary)
            }
        }
    })
}

/// Decodes the packets `own` of `packets` (the others are the rotor fit's
/// context) and hands their points to `stage`: the task's slab and tally.
fn decode_task<S: PointStage<PointBatch> + ?Sized>(
    tasks: &TaskContext,
    stage: &S,
    packets: &PacketArena,
    own: std::ops::Range<usize>,
    packer: &RecordPacker,
    mut points: PackedSlab,
) -> (PackedSlab, TaskTally) {
    let views = packets.views();
    let origins = &packets.origins;
    // Each worker thread keeps its batch: its pages stay mapped from task
    // to task (a fresh 3 MB batch per task cost ~10 % of the run in page
    // faults and page clearing).
    let mut batch = TASK_BATCH.with(|cell| cell.take());
    batch.clear();
    let mut tally = TaskTally {
        packets: own.len(),
        points: 0,
        counts: DecodeCounts::default(),
        drops: PoseDrops::default(),
        span: None,
        bad: 0,
        first_bad: None,
        oldest_host_ns: origins.get(own.start).and_then(|o| o.host_time_ns),
    };
    for i in own {
        let Some(origin) = origins.get(i) else {
            break;
        };
        match tasks
            .decoder
            .decode_in_context(&views, i, origin.hour_base_s, &mut batch)
        {
            Ok(c) => tally.counts.merge(&c),
            Err(e) => {
                tally.bad += 1;
                tally.first_bad.get_or_insert((
                    origin.seq,
                    (origin.record_index, origin.offset, e.to_string()),
                ));
            }
        }
    }
    tally.span = time_span(&batch.time_s);
    stage.process(&batch, packer, &mut points, &mut tally.drops);
    tally.points = points.len() as u64;
    TASK_BATCH.with(|cell| cell.replace(batch));
    (points, tally)
}

std::thread_local! {
    /// The decoded points of the task a worker thread runs, reused.
    static TASK_BATCH: std::cell::RefCell<PointBatch> = std::cell::RefCell::new(PointBatch::default());
}

/// The columns of a decoded batch, each cut to the batch's length, so that
/// the per-point loops of the stages index them without bounds checks.
#[derive(Debug, Clone, Copy)]
pub struct BatchColumns<'a> {
    len: usize,
    x: &'a [f32],
    y: &'a [f32],
    z: &'a [f32],
    time_s: &'a [f64],
    intensity: &'a [u8],
    ring: &'a [u16],
    azimuth_deg: &'a [f32],
    range_m: &'a [f32],
    return_number: &'a [u8],
    number_of_returns: &'a [u8],
}

impl<'a> BatchColumns<'a> {
    /// The columns of `batch` (a batch whose columns differ in length is
    /// cut to the shortest).
    #[inline(always)]
    pub fn new(batch: &'a PointBatch) -> BatchColumns<'a> {
        let len = [
            batch.x.len(),
            batch.y.len(),
            batch.z.len(),
            batch.time_s.len(),
            batch.intensity.len(),
            batch.ring.len(),
            batch.azimuth_deg.len(),
            batch.range_m.len(),
            batch.return_number.len(),
            batch.number_of_returns.len(),
        ]
        .into_iter()
        .min()
        .unwrap_or(0);
        BatchColumns {
            len,
            x: &batch.x[..len],
            y: &batch.y[..len],
            z: &batch.z[..len],
            time_s: &batch.time_s[..len],
            intensity: &batch.intensity[..len],
            ring: &batch.ring[..len],
            azimuth_deg: &batch.azimuth_deg[..len],
            range_m: &batch.range_m[..len],
            return_number: &batch.return_number[..len],
            number_of_returns: &batch.number_of_returns[..len],
        }
    }

    /// Number of points.
    #[inline(always)]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Point `i` in the LiDAR frame, metres; `i` below [`len`](Self::len).
    #[inline(always)]
    pub fn sensor_xyz(&self, i: usize) -> [f64; 3] {
        [
            f64::from(self.x[i]),
            f64::from(self.y[i]),
            f64::from(self.z[i]),
        ]
    }

    /// Firing time of point `i`, seconds on the pipeline's time scale.
    #[inline(always)]
    pub fn time_s(&self, i: usize) -> f64 {
        self.time_s[i]
    }

    /// The LAS fields of point `i`: intensity ×256 (8 → 16 bit), scan
    /// angle = azimuth in (−180, 180] degrees, user data = ring.
    #[inline(always)]
    pub fn fields(&self, i: usize, point_source_id: u16) -> PointFields {
        let azimuth = self.azimuth_deg[i];
        PointFields {
            time_s: self.time_s[i],
            intensity: u16::from(self.intensity[i]) << 8,
            return_number: self.return_number[i],
            number_of_returns: self.number_of_returns[i],
            classification: 0,
            scan_angle_deg: if azimuth > 180.0 {
                azimuth - 360.0
            } else {
                azimuth
            },
            user_data: self.ring[i].min(255) as u8,
            point_source_id,
        }
    }

    /// Writes the world frame's extra bytes (`ring`, `range`) for point `i`
    /// into `extra` (6 bytes).
    #[inline(always)]
    pub fn write_ring_range(&self, i: usize, extra: &mut [u8]) {
        if let Some(e) = extra.get_mut(..6) {
            e[0..2].copy_from_slice(&self.ring[i].to_le_bytes());
            e[2..6].copy_from_slice(&self.range_m[i].to_le_bytes());
        }
    }

    /// Writes the sensor frame's extra bytes (`ring`, `azimuth`, `range`) for
    /// point `i` into `extra` (10 bytes).
    #[inline(always)]
    pub fn write_ring_azimuth_range(&self, i: usize, extra: &mut [u8]) {
        if let Some(e) = extra.get_mut(..10) {
            e[0..2].copy_from_slice(&self.ring[i].to_le_bytes());
            e[2..6].copy_from_slice(&self.azimuth_deg[i].to_le_bytes());
            e[6..10].copy_from_slice(&self.range_m[i].to_le_bytes());
        }
    }
}

/// The extra-bytes dimensions of Velodyne points in `frame` (those of
/// [`SensorPoints::extra_dimensions`] for the Velodyne batch).
pub fn extra_dimensions(frame: PointFrame) -> Vec<ExtraDimension> {
    <PointBatch as SensorPoints>::extra_dimensions(frame)
}

/// The Velodyne's points, in the LiDAR frame (x forward, y left, z up):
/// LAS fields per [`BatchColumns::fields`]; extra bytes `ring`, `azimuth`
/// (degrees), `range` (metres) in the sensor frame (DESIGN §4), `ring`,
/// `range` in a world frame (the azimuth is the scan angle already).
impl SensorPoints for PointBatch {
    fn extra_dimensions(frame: PointFrame) -> Vec<ExtraDimension> {
        match frame {
            PointFrame::Sensor => vec![RING, AZIMUTH, RANGE],
            PointFrame::World => vec![RING, RANGE],
        }
    }

    fn len(&self) -> usize {
        PointBatch::len(self)
    }

    fn times_s(&self) -> &[f64] {
        &self.time_s
    }

    #[inline(always)]
    fn pack_placed<F>(
        &self,
        frame: PointFrame,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        point_source_id: u16,
        mut place: F,
    ) where
        F: FnMut(f64, [f64; 3]) -> Option<[f64; 3]>,
    {
        let columns = BatchColumns::new(self);
        match frame {
            PointFrame::Sensor => {
                let mut filler = packer.filler::<{ FORMAT6_RECORD_LEN + 10 }>(out, columns.len());
                for i in 0..columns.len() {
                    if let Some(xyz) = place(columns.time_s(i), columns.sensor_xyz(i)) {
                        filler.push(xyz, &columns.fields(i, point_source_id), |e| {
                            columns.write_ring_azimuth_range(i, e)
                        });
                    }
                }
            }
            PointFrame::World => {
                let mut filler = packer.filler::<{ FORMAT6_RECORD_LEN + 6 }>(out, columns.len());
                for i in 0..columns.len() {
                    if let Some(xyz) = place(columns.time_s(i), columns.sensor_xyz(i)) {
                        filler.push(xyz, &columns.fields(i, point_source_id), |e| {
                            columns.write_ring_range(i, e)
                        });
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::SensorFrame;
    use ::velodyne::encode::{Echo, Rotor, encode_rotation};
    use ::velodyne::{DecoderConfig, Model, ReturnMode};
    use las_io::writer::CloudWriter;
    use sensors::pcap::{LinkType, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};

    #[test]
    fn payloads_pushed_one_at_a_time_make_the_cloud_run_makes() {
        // 14 tasks of packets, a corrupt one in the middle.
        const CHUNK: usize = 4 * TASK_PACKETS;
        let cal = ::velodyne::Calibration::builtin(Model::Vlp16);
        let rotor = Rotor {
            azimuth_at_zero_deg: 0.0,
            rpm: 600.0,
        };
        let mut packets = encode_rotation(
            Model::Vlp16,
            &cal,
            ReturnMode::Dual,
            rotor,
            0.0,
            CHUNK * 7 / 2,
            |f| {
                [
                    Some(Echo {
                        range_m: 10.0 + f.rotor_azimuth_deg / 36.0,
                        reflectivity: 50,
                    }),
                    None,
                ]
            },
        );
        packets[1500][100] = 0; // a broken block flag
        let mut pcap = PcapWriter::new(
            Vec::new(),
            TimestampResolution::Microsecond,
            LinkType::ETHERNET,
        )
        .unwrap();
        let src = "192.168.1.201:2368".parse().unwrap();
        let dst = "192.168.1.100:2368".parse().unwrap();
        for (i, p) in packets.iter().enumerate() {
            let frame = udp_ipv4_ethernet_frame(src, dst, None, p).unwrap();
            pcap.write_frame(1_000_000 * i as i64, &frame).unwrap();
        }
        let bytes = pcap.into_inner();
        let dir = std::env::temp_dir().join(format!("pipeline-push-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
        let whole = dir.join("run.las");
        let a = run(
            &bytes,
            VelodyneInputOptions::default(),
            &decoder,
            PacketClock::Hour(0.0),
            SensorFrame,
            CloudOptions::default(),
            &whole,
            &|_| {},
        )
        .unwrap();
        let pushed = dir.join("push.las");
        let mut pipeline = PacketPipeline::new(
            decoder.clone(),
            PacketClock::Hour(0.0),
            SensorFrame,
            CloudOptions::default(),
            &pushed,
        )
        .unwrap();
        let mut decoded = 0;
        for (i, p) in packets.iter().enumerate() {
            let payload = VelodynePayload {
                kind: PayloadKind::Data,
                bytes: p,
                host_time_ns: Some(i as i64),
                record_index: i as u64,
                offset: 0,
            };
            if let Some(d) = pipeline.push(&payload).unwrap() {
                assert!(d.packets > 0 && d.packets % TASK_PACKETS == 0, "{d:?}");
                decoded += d.packets;
            }
        }
        // Whole tasks handed over while pushing (the last one waits for the
        // context after it), all but the last TASKS_IN_FLIGHT written.
        let context = DecoderConfig::default().azimuth_fit_packets / 2 + 1;
        let handed_over = (packets.len() - 1 - context) / TASK_PACKETS;
        assert!(decoded <= handed_over * TASK_PACKETS, "{decoded}");
        assert!(
            decoded >= (handed_over - TASKS_IN_FLIGHT) * TASK_PACKETS,
            "{decoded}"
        );
        let b = pipeline.finish(None).unwrap();
        assert_eq!(a.counts, b.counts);
        assert_eq!(a.cloud, b.cloud);
        assert_eq!(a.bad_packets, 1);
        assert_eq!(b.bad_packets, 1);
        assert!(a.cloud.points > 500_000, "{} points", a.cloud.points);
        assert!(std::fs::read(&whole).unwrap() == std::fs::read(&pushed).unwrap());
        // Dropped unfinished: no cloud left behind.
        let dropped = dir.join("dropped.las");
        let mut pipeline = PacketPipeline::new(
            decoder,
            PacketClock::Hour(0.0),
            SensorFrame,
            CloudOptions::default(),
            &dropped,
        )
        .unwrap();
        pipeline
            .push(&VelodynePayload {
                kind: PayloadKind::Data,
                bytes: &packets[0],
                host_time_ns: None,
                record_index: 0,
                offset: 0,
            })
            .unwrap();
        drop(pipeline);
        assert!(!dropped.exists());

        // A capture cut inside its last record: the reading thread's walk
        // reports the damage, and every packet before it is in the cloud,
        // as when the packets are pushed by hand.
        let cut = &bytes[..bytes.len() - 300];
        let cut_run = dir.join("cut.las");
        let c = run(
            cut,
            VelodyneInputOptions::default(),
            &Decoder::new(Model::Vlp16, DecoderConfig::default()),
            PacketClock::Hour(0.0),
            SensorFrame,
            CloudOptions::default(),
            &cut_run,
            &|_| {},
        )
        .unwrap();
        assert!(c.container_error.is_some());
        assert_eq!(c.counts.packets, a.counts.packets - 1);
        assert!(c.cloud.points < a.cloud.points && c.cloud.points > 500_000);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn payload_batches_hand_back_what_was_pushed() {
        let mut batch = PayloadBatch::default();
        let payloads: Vec<Vec<u8>> = (0..5u8).map(|i| vec![i; usize::from(i) * 3]).collect();
        for (i, p) in payloads.iter().enumerate() {
            batch.push(&VelodynePayload {
                kind: PayloadKind::Data,
                bytes: p,
                host_time_ns: (i % 2 == 0).then_some(i as i64 * 7),
                record_index: i as u64 + 10,
                offset: i as u64 * 100,
            });
        }
        let mut seen = Vec::new();
        batch
            .for_each(|p| {
                seen.push((p.bytes.to_vec(), p.host_time_ns, p.record_index, p.offset));
                Ok(())
            })
            .unwrap();
        let expected: Vec<_> = payloads
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let host = (i % 2 == 0).then_some(i as i64 * 7);
                (p.clone(), host, i as u64 + 10, i as u64 * 100)
            })
            .collect();
        assert_eq!(seen, expected);
        batch.clear();
        assert_eq!(batch.len(), 0);
    }

    /// A rotation of `n` single-return packets on a cylinder of 10 to 20 m.
    fn rotation_packets(n: usize) -> Vec<[u8; DATA_PACKET_SIZE]> {
        let cal = ::velodyne::Calibration::builtin(Model::Vlp16);
        let rotor = Rotor {
            azimuth_at_zero_deg: 0.0,
            rpm: 600.0,
        };
        encode_rotation(
            Model::Vlp16,
            &cal,
            ReturnMode::Strongest,
            rotor,
            0.0,
            n,
            |f| {
                [
                    Some(Echo {
                        range_m: 10.0 + f.rotor_azimuth_deg / 36.0,
                        reflectivity: 50,
                    }),
                    None,
                ]
            },
        )
    }

    fn data_payload(bytes: &[u8], i: usize, host_time_ns: Option<i64>) -> VelodynePayload<'_> {
        VelodynePayload {
            kind: PayloadKind::Data,
            bytes,
            host_time_ns,
            record_index: i as u64,
            offset: 1206 * i as u64,
        }
    }

    /// Pushes `packets` one by one into a pipeline writing `out`.
    fn push_all<S: PointStage<PointBatch> + 'static>(
        packets: &[[u8; DATA_PACKET_SIZE]],
        clock: PacketClock,
        stage: S,
        out: &Path,
        host: impl Fn(usize) -> Option<i64>,
    ) -> Result<PipelineSummary> {
        let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
        let mut pipeline =
            PacketPipeline::new(decoder, clock, stage, CloudOptions::default(), out)?;
        for (i, p) in packets.iter().enumerate() {
            if let Err(e) = pipeline.push(&data_payload(p, i, host(i))) {
                return Err(pipeline.fail(e));
            }
        }
        pipeline.finish(None)
    }

    #[test]
    fn slabs_of_many_tasks_with_bad_packets_are_written_in_input_order() {
        // 10.5 tasks; corrupt packets in five of them, of both kinds: a bad
        // azimuth (found by the task decoding it) first, then a bad block
        // flag (found when pushed, before that task ran).
        let mut packets = rotation_packets(TASK_PACKETS * 21 / 2);
        let bad_azimuth = [10usize, 700, 2300];
        let bad_flag = [100usize, 1500];
        for &i in &bad_azimuth {
            packets[i][3 * 100 + 2..3 * 100 + 4].copy_from_slice(&40_000u16.to_le_bytes());
        }
        for &i in &bad_flag {
            packets[i][5 * 100] = 0;
        }
        // The truth: every packet that parses decoded in one pass over them
        // all, into one slab, written by the cloud writer directly.
        let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
        let views: Vec<&DataPacket> = packets
            .iter()
            .filter_map(|p| DataPacket::from_bytes(p).ok())
            .collect();
        assert_eq!(views.len(), packets.len() - bad_flag.len());
        let mut batch = PointBatch::default();
        let mut counts = DecodeCounts::default();
        let mut failed = 0;
        for i in 0..views.len() {
            match decoder.decode_in_context(&views, i, 0.0, &mut batch) {
                Ok(c) => counts.merge(&c),
                Err(_) => failed += 1,
            }
        }
        assert_eq!(failed, bad_azimuth.len());
        let packer = RecordPacker::new(&CloudOptions::default());
        let mut slab = packer.slab(0);
        SensorFrame.process(&batch, &packer, &mut slab, &mut PoseDrops::default());
        let dir = std::env::temp_dir().join(format!("pipeline-order-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let truth = dir.join("truth.las");
        let mut writer = CloudWriter::create(&truth, CloudOptions::default()).unwrap();
        writer.write_packed(&slab).unwrap();
        let truth_cloud = writer.finish().unwrap();
        let truth_bytes = std::fs::read(&truth).unwrap();

        let check = |s: &PipelineSummary, out: &Path| {
            assert_eq!(s.counts, counts);
            assert_eq!(s.bad_packets, 5);
            let (record, offset, reason) = s.first_bad_packet.clone().unwrap();
            assert_eq!((record, offset), (10, 1206 * 10), "{reason}");
            assert!(reason.contains("zimuth"), "{reason}");
            assert_eq!(s.time_span_s, time_span(&batch.time_s));
            assert_eq!(s.cloud, truth_cloud);
            assert!(std::fs::read(out).unwrap() == truth_bytes);
        };
        let pushed = dir.join("pushed.las");
        let s = push_all(
            &packets,
            PacketClock::Hour(0.0),
            SensorFrame,
            &pushed,
            |_| None,
        )
        .unwrap();
        check(&s, &pushed);
        // Fed from inside a one-thread pool: the feeding thread runs the
        // tasks itself.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let inside = dir.join("inside.las");
        let s = pool
            .install(|| {
                push_all(
                    &packets,
                    PacketClock::Hour(0.0),
                    SensorFrame,
                    &inside,
                    |_| None,
                )
            })
            .unwrap();
        check(&s, &inside);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// [`SensorFrame`], plus a point far outside the cloud's range in every
    /// batch after `after_s`.
    struct FailingAfter {
        after_s: f64,
    }

    impl PointStage<PointBatch> for FailingAfter {
        fn process(
            &self,
            batch: &PointBatch,
            packer: &RecordPacker,
            out: &mut PackedSlab,
            drops: &mut PoseDrops,
        ) {
            SensorFrame.process(batch, packer, out, drops);
            if batch.time_s.first().is_some_and(|&t| t > self.after_s) {
                let fields = BatchColumns::new(batch).fields(0, 0);
                packer.push(out, [1e13, 0.0, 0.0], &fields, &vec![0; packer.extra_len()]);
            }
        }
    }

    /// [`SensorFrame`] until `after_s`, then a bug.
    struct PanickingAfter {
        after_s: f64,
    }

    impl PointStage<PointBatch> for PanickingAfter {
        fn process(
            &self,
            batch: &PointBatch,
            packer: &RecordPacker,
            out: &mut PackedSlab,
            drops: &mut PoseDrops,
        ) {
            assert!(
                batch.time_s.first().is_none_or(|&t| t <= self.after_s),
                "a stage's bug (expected by the test)"
            );
            SensorFrame.process(batch, packer, out, drops);
        }
    }

    #[test]
    fn a_run_failing_part_way_leaves_no_file() {
        let packets = rotation_packets(TASK_PACKETS * 12);
        let dir = std::env::temp_dir().join(format!("pipeline-fail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("cloud.las");
        // The writer refuses a slab half way (a point out of range) while
        // later tasks are in flight.
        let half_s = TASK_PACKETS as f64 * 6.0 * 1.327e-3;
        let e = push_all(
            &packets,
            PacketClock::Hour(0.0),
            FailingAfter { after_s: half_s },
            &out,
            |_| None,
        )
        .unwrap_err();
        let Error::Cloud(las_io::Error::CoordinateOutOfRange { index, axis, .. }) = e else {
            panic!("{e}");
        };
        assert_eq!(axis, "x");
        // Every point of the tasks before it was written first.
        assert!(index > 6 * TASK_PACKETS as u64 * 300, "{index}");
        assert!(!out.exists());
        // The feeding side fails half way: a packet without its receive
        // time in `receive` mode; the error names it.
        let clock = PacketClock::Received {
            leap_seconds: 18,
            offset_s: 0.0,
        };
        let missing = TASK_PACKETS * 7 + 5;
        let e = push_all(&packets, clock, SensorFrame, &out, |i| {
            (i != missing).then_some(1_700_000_000_000_000_000 + i as i64 * 1_327_000)
        })
        .unwrap_err();
        assert!(e.to_string().contains(&format!("record {missing} ")), "{e}");
        assert!(!out.exists());
        // A task panics half way: the run reports it instead of aborting.
        let e = push_all(
            &packets,
            PacketClock::Hour(0.0),
            PanickingAfter { after_s: half_s },
            &out,
            |_| None,
        )
        .unwrap_err();
        assert!(matches!(e, Error::Panicked { .. }), "{e}");
        assert!(!out.exists());
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            0,
            "temporary files left"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// [`SensorFrame`] with `point_source_id` = the tag.
    struct Tagged(u16);

    impl PointStage<PointBatch> for Tagged {
        fn process(
            &self,
            batch: &PointBatch,
            packer: &RecordPacker,
            out: &mut PackedSlab,
            _drops: &mut PoseDrops,
        ) {
            batch.pack_placed(PointFrame::Sensor, packer, out, self.0, |_, p| Some(p));
        }
    }

    #[test]
    fn a_replaced_stage_applies_to_the_tasks_handed_over_after() {
        let packets = rotation_packets(TASK_PACKETS * 6);
        let context = DecoderConfig::default().azimuth_fit_packets / 2 + 1;
        let dir = std::env::temp_dir().join(format!("pipeline-stage-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("tagged.las");
        let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
        let mut pipeline = PacketPipeline::new(
            decoder,
            PacketClock::Hour(0.0),
            Tagged(1),
            CloudOptions::default(),
            &out,
        )
        .unwrap();
        // The third task is handed over with the packet after its context.
        let before = 3 * TASK_PACKETS + context;
        for (i, p) in packets.iter().enumerate() {
            if i == before {
                pipeline.replace_stage(Tagged(2));
            }
            pipeline.push(&data_payload(p, i, None)).unwrap();
        }
        let summary = pipeline.finish(None).unwrap();
        // Every firing of these packets is a point (384 a packet).
        assert_eq!(summary.cloud.points, packets.len() as u64 * 384);
        let mut reader = las::Reader::from_path(&out).unwrap();
        let tags: Vec<u16> = reader
            .read_all()
            .unwrap()
            .points()
            .map(|p| p.unwrap().point_source_id)
            .collect();
        let first = 3 * TASK_PACKETS * 384;
        assert!(tags[..first].iter().all(|&t| t == 1));
        assert!(tags[first..].iter().all(|&t| t == 2));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

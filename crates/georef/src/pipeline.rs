//! The parallel packet pipeline shared by `decode` and `convert`.
//!
//! Data packets are gathered in order into a reused buffer; every
//! [`CHUNK_PACKETS`] packets the chunk is split into tasks of
//! [`TASK_PACKETS`] that rayon decodes in parallel, each with its neighbours
//! as context for the rotor fit (so results do not depend on chunking). Each
//! task hands its points to a [`PointStage`] (sensor frame for `decode`, the
//! georeferencing chain for `convert`), and the ordered slabs go through a
//! bounded channel to one writer thread: memory stays bounded whatever the
//! input length.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;
use vlp16::decoder::MAX_FIT_PACKETS;
use vlp16::packet::DATA_PACKET_SIZE;
use vlp16::{DataPacket, DecodeCounts, Decoder, PointBatch};

use crate::error::{Error, Result};
use crate::las_output::{
    CloudOptions, CloudSummary, CloudWriter, FORMAT6_RECORD_LEN, PackedSlab, PointFields,
    RecordPacker,
};
use crate::time_sync::MappedPacketClock;
use crate::velodyne_input::{InputOptions, PayloadKind, VelodynePayload, for_each_payload};

/// Packets decoded per parallel task.
pub const TASK_PACKETS: usize = 256;
/// Packets gathered before the tasks are handed to the thread pool.
pub const CHUNK_PACKETS: usize = 4 * TASK_PACKETS;
/// Written slabs kept for reuse by the tasks.
const RECYCLED_SLABS: usize = 16;

/// Counters a [`PointStage`] keeps: points it dropped, by reason index.
pub type StageDrops = [u64; 4];

/// What happens to decoded sensor-frame points before they are written.
pub trait PointStage: Sync {
    /// Packs the points of `batch` that survive the stage into `out` with
    /// `packer` (made from the cloud's options), counting the others in
    /// `drops` (indices are the stage's own reasons).
    fn process(
        &self,
        batch: &PointBatch,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut StageDrops,
    );
}

impl<T: PointStage + ?Sized> PointStage for &T {
    fn process(
        &self,
        batch: &PointBatch,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut StageDrops,
    ) {
        (**self).process(batch, packer, out, drops)
    }
}

/// What the pipeline did.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineSummary {
    /// Decoder counts (packets, points, zero distances, out of range, ...).
    pub counts: DecodeCounts,
    /// Points the stage dropped, by its reasons.
    pub stage_drops: StageDrops,
    /// Data packets skipped as corrupt (bad block flag or azimuth).
    pub bad_packets: u64,
    /// The first corrupt packet: record index, byte offset, reason.
    pub first_bad_packet: Option<(u64, u64, String)>,
    /// First and last firing time of the decoded points, seconds on the
    /// pipeline's time scale.
    pub time_span_s: Option<(f64, f64)>,
    /// The cloud written.
    pub cloud: CloudSummary,
    /// Damage at the end of the container (decoding stopped there), if any.
    pub container_error: Option<String>,
}

/// Where a gathered data packet came from, and its hour.
#[derive(Debug, Clone, Copy)]
struct PacketOrigin {
    record_index: u64,
    offset: u64,
    host_time_ns: Option<i64>,
    hour_base_s: f64,
}

/// Data packets gathered for decoding, copied into one reused buffer (MCAP
/// payloads live in a decompression buffer that the next message reuses).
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

    fn drop_front(&mut self, n: usize) {
        self.bytes.drain(..n * DATA_PACKET_SIZE);
        self.origins.drain(..n);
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
    tracker: vlp16::clock::HourTracker,
}

impl PacketTimer {
    /// A timer starting at `clock`.
    pub fn new(clock: PacketClock) -> PacketTimer {
        let tracker = vlp16::clock::HourTracker::new(match &clock {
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

/// Data packets a [`PacketPipeline::push`] handed to the cloud writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodedPackets {
    /// How many.
    pub packets: usize,
    /// Points of theirs the stage kept.
    pub points: u64,
    /// Host receive time of the oldest of them, ns since the UNIX epoch, if known.
    pub oldest_host_ns: Option<i64>,
}

/// The pipeline, fed one payload at a time: data packets are gathered and
/// every [`CHUNK_PACKETS`] (plus the rotor fit's context) decoded in
/// parallel tasks, handed to the stage, and the slabs written in order by a
/// writer thread. The cloud does not depend on how the payloads arrive (one
/// by one, from a file walk, live): chunk and task boundaries count packets.
///
/// ```
/// use georef::las_output::CloudOptions;
/// use georef::pipeline::{PacketClock, PacketPipeline, SensorFrame};
/// use georef::velodyne_input::{PayloadKind, VelodynePayload};
/// use vlp16::{Decoder, DecoderConfig, Model};
/// let dir = std::env::temp_dir().join(format!("pipeline-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let out = dir.join("one.las");
/// let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
/// let mut pipeline = PacketPipeline::new(
///     decoder, PacketClock::Hour(0.0), SensorFrame, CloudOptions::default(), &out,
/// ).unwrap();
/// let packet = vlp16::encode::DataPacketBuilder::new(Model::Vlp16, vlp16::ReturnMode::Strongest)
///     .to_bytes();
/// pipeline.push(&VelodynePayload {
///     kind: PayloadKind::Data, bytes: &packet, host_time_ns: None, record_index: 0, offset: 0,
/// }).unwrap();
/// let summary = pipeline.finish(None).unwrap();
/// assert_eq!(summary.counts.packets, 1);
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub struct PacketPipeline<S: PointStage> {
    decoder: Decoder,
    stage: S,
    timer: PacketTimer,
    context: usize,
    packer: RecordPacker,
    pending: PacketArena,
    first_undecoded: usize,
    summary: PipelineSummary,
    sender: Option<crossbeam_channel::Sender<Vec<PackedSlab>>>,
    recycle: crossbeam_channel::Receiver<PackedSlab>,
    complete: Arc<AtomicBool>,
    writer_thread: Option<std::thread::JoinHandle<Result<CloudSummary>>>,
}

impl<S: PointStage> PacketPipeline<S> {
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
        let packer = RecordPacker::new(&cloud_options);
        let (sender, receiver) = crossbeam_channel::bounded::<Vec<PackedSlab>>(2);
        // Written slabs go back to the tasks, their buffers reused (no page
        // faults on fresh allocations).
        let (recycle_sender, recycle) = crossbeam_channel::unbounded::<PackedSlab>();
        // Set only when every packet was read and sent: a run that fails part
        // way leaves no half cloud behind (the unfinished writer removes its
        // partial file when dropped).
        let complete = Arc::new(AtomicBool::new(false));
        let mut writer = CloudWriter::create(output, cloud_options)?;
        let writer_thread = {
            let complete = Arc::clone(&complete);
            std::thread::spawn(move || -> Result<CloudSummary> {
                for slabs in receiver {
                    for slab in slabs {
                        writer.write_packed(&slab)?;
                        if recycle_sender.len() < RECYCLED_SLABS {
                            let _ = recycle_sender.send(slab);
                        }
                    }
                }
                if complete.load(Ordering::Acquire) {
                    writer.finish()
                } else {
                    drop(writer);
                    Err(Error::NoData(
                        "the run stopped before the end of the input; no cloud written".into(),
                    ))
                }
            })
        };
        Ok(PacketPipeline {
            decoder,
            stage,
            timer: PacketTimer::new(clock),
            context,
            packer,
            pending: PacketArena::default(),
            first_undecoded: 0,
            summary: PipelineSummary {
                counts: DecodeCounts::default(),
                stage_drops: [0; 4],
                bad_packets: 0,
                first_bad_packet: None,
                time_span_s: None,
                cloud: CloudSummary {
                    points: 0,
                    min: [f64::NAN; 3],
                    max: [f64::NAN; 3],
                },
                container_error: None,
            },
            sender: Some(sender),
            recycle,
            complete,
            writer_thread: Some(writer_thread),
        })
    }

    /// The stage (e.g. to give a live stage a longer trajectory).
    pub fn stage(&self) -> &S {
        &self.stage
    }

    /// Counts so far (the cloud's are filled in by [`finish`](Self::finish)).
    pub fn summary(&self) -> &PipelineSummary {
        &self.summary
    }

    /// Feeds one payload (position packets are ignored; a corrupt data
    /// packet is counted and skipped). Returns the packets this call
    /// decoded and handed to the writer, when a chunk was complete.
    pub fn push(&mut self, payload: &VelodynePayload<'_>) -> Result<Option<DecodedPackets>> {
        if payload.kind != PayloadKind::Data {
            return Ok(None);
        }
        let packet = match DataPacket::from_bytes(payload.bytes) {
            Ok(p) => p,
            Err(e) => {
                self.summary.bad_packets += 1;
                self.summary.first_bad_packet.get_or_insert((
                    payload.record_index,
                    payload.offset,
                    e.to_string(),
                ));
                return Ok(None);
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
                record_index: payload.record_index,
                offset: payload.offset,
                host_time_ns: payload.host_time_ns,
                hour_base_s,
            },
        );
        let context = self.context;
        if self.pending.len() < self.first_undecoded + CHUNK_PACKETS + context {
            return Ok(None);
        }
        let end = self.pending.len() - context;
        let decoded = self.decode_until(end)?;
        let keep_from = end - context.min(end);
        self.pending.drop_front(keep_from);
        self.first_undecoded = end - keep_from;
        Ok(decoded)
    }

    fn decode_until(&mut self, end: usize) -> Result<Option<DecodedPackets>> {
        let start = self.first_undecoded;
        if start >= end {
            return Ok(None);
        }
        let sender = self
            .sender
            .as_ref()
            .ok_or_else(|| Error::NoData("the cloud writer stopped early".into()))?;
        let points = decode_range(
            &self.decoder,
            &self.stage,
            &self.packer,
            &self.recycle,
            &self.pending,
            start,
            end,
            &mut self.summary,
            sender,
        )?;
        Ok(Some(DecodedPackets {
            packets: end - start,
            points,
            oldest_host_ns: self.pending.origins[start].host_time_ns,
        }))
    }

    /// Decodes what is left, finishes the cloud (renamed into place) and
    /// returns what the pipeline did; `container_error` is the input's
    /// damage at its end, if any, for the summary.
    pub fn finish(mut self, container_error: Option<String>) -> Result<PipelineSummary> {
        let end = self.pending.len();
        if let Err(e) = self.decode_until(end) {
            return Err(self.fail(e));
        }
        self.complete.store(true, Ordering::Release);
        self.sender = None;
        let written = self.join_writer()?;
        let mut summary = std::mem::replace(
            &mut self.summary,
            PipelineSummary {
                counts: DecodeCounts::default(),
                stage_drops: [0; 4],
                bad_packets: 0,
                first_bad_packet: None,
                time_span_s: None,
                cloud: CloudSummary {
                    points: 0,
                    min: [f64::NAN; 3],
                    max: [f64::NAN; 3],
                },
                container_error: None,
            },
        );
        summary.cloud = written?;
        summary.container_error = container_error;
        Ok(summary)
    }

    /// Stops without a cloud (the partial file is removed) after the
    /// feeding side's error `e`, and returns the error to report: the
    /// writer's own (a coordinate out of range, I/O) when it had one — it
    /// is why a send failed, if one did — else `e`.
    pub fn fail(mut self, e: Error) -> Error {
        self.sender = None;
        match self.join_writer() {
            Ok(Err(writer_error)) if !matches!(writer_error, Error::NoData(_)) => writer_error,
            Err(panicked) => panicked,
            _ => e,
        }
    }

    fn join_writer(&mut self) -> Result<Result<CloudSummary>> {
        match self.writer_thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| Error::NoData("the cloud writer thread panicked".into())),
            None => Err(Error::NoData("the cloud writer already stopped".into())),
        }
    }
}

impl<S: PointStage> Drop for PacketPipeline<S> {
    fn drop(&mut self) {
        // Unfinished: the writer sees the channel close without `complete`
        // and removes its partial file.
        self.sender = None;
        if let Some(t) = self.writer_thread.take() {
            let _ = t.join();
        }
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
/// told the byte offset reached after each chunk.
///
/// The container is walked (and MCAP chunks decompressed and checked) on a
/// thread of its own, a few batches ahead, so that reading overlaps the
/// parallel decoding instead of alternating with it.
#[allow(clippy::too_many_arguments)]
pub fn run(
    bytes: &[u8],
    input: InputOptions,
    decoder: &Decoder,
    clock: PacketClock,
    stage: &dyn PointStage,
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

/// Decodes `pending[start..end]` in parallel tasks and sends the slabs, in
/// order; tasks pack into slabs from `recycle` when there is one.
#[allow(clippy::too_many_arguments)]
fn decode_range(
    decoder: &Decoder,
    stage: &dyn PointStage,
    packer: &RecordPacker,
    recycle: &crossbeam_channel::Receiver<PackedSlab>,
    pending: &PacketArena,
    start: usize,
    end: usize,
    summary: &mut PipelineSummary,
    sender: &crossbeam_channel::Sender<Vec<PackedSlab>>,
) -> Result<u64> {
    if start >= end {
        return Ok(0);
    }
    let views = pending.views();
    let origins = &pending.origins;
    let tasks: Vec<(usize, usize)> = (start..end)
        .step_by(TASK_PACKETS)
        .map(|a| (a, (a + TASK_PACKETS).min(end)))
        .collect();
    struct TaskOutput {
        points: PackedSlab,
        counts: DecodeCounts,
        drops: StageDrops,
        span: Option<(f64, f64)>,
        bad: u64,
        first_bad: Option<(u64, u64, String)>,
    }
    let results: Vec<TaskOutput> = tasks
        .par_iter()
        .map(|&(a, b)| {
            // Each worker thread keeps its batch: its pages stay mapped from
            // task to task (a fresh 3 MB batch per task cost ~10 % of the
            // run in page faults and page clearing).
            let mut batch = TASK_BATCH.with(|cell| cell.take());
            batch.clear();
            let mut out = TaskOutput {
                points: recycle.try_recv().unwrap_or_else(|_| packer.slab(0)),
                counts: DecodeCounts::default(),
                drops: [0; 4],
                span: None,
                bad: 0,
                first_bad: None,
            };
            for i in a..b {
                match decoder.decode_in_context(&views, i, origins[i].hour_base_s, &mut batch) {
                    Ok(c) => out.counts.merge(&c),
                    Err(e) => {
                        out.bad += 1;
                        out.first_bad.get_or_insert((
                            origins[i].record_index,
                            origins[i].offset,
                            e.to_string(),
                        ));
                    }
                }
            }
            out.points.clear();
            out.span = time_span(&batch.time_s);
            stage.process(&batch, packer, &mut out.points, &mut out.drops);
            TASK_BATCH.with(|cell| cell.replace(batch));
            out
        })
        .collect();
    let mut slabs = Vec::with_capacity(results.len());
    let mut points = 0u64;
    for r in results {
        points += r.points.len() as u64;
        summary.counts.merge(&r.counts);
        summary.bad_packets += r.bad;
        for (total, d) in summary.stage_drops.iter_mut().zip(r.drops) {
            *total += d;
        }
        if summary.first_bad_packet.is_none() {
            summary.first_bad_packet = r.first_bad;
        }
        if let Some((a, b)) = r.span {
            let s = summary.time_span_s.get_or_insert((a, b));
            s.0 = s.0.min(a);
            s.1 = s.1.max(b);
        }
        slabs.push(r.points);
    }
    sender
        .send(slabs)
        .map_err(|_| Error::NoData("the cloud writer stopped early".into()))?;
    Ok(points)
}

std::thread_local! {
    /// The decoded points of the task a worker thread runs, reused.
    static TASK_BATCH: std::cell::RefCell<PointBatch> = std::cell::RefCell::new(PointBatch::default());
}

/// First and last of `times` (NaN ignored), over four lanes without
/// branches.
fn time_span(times: &[f64]) -> Option<(f64, f64)> {
    let mut lo = [f64::INFINITY; 4];
    let mut hi = [f64::NEG_INFINITY; 4];
    let mut lanes = times.chunks_exact(4);
    for quad in &mut lanes {
        for k in 0..4 {
            lo[k] = if quad[k] < lo[k] { quad[k] } else { lo[k] };
            hi[k] = if quad[k] > hi[k] { quad[k] } else { hi[k] };
        }
    }
    for &t in lanes.remainder() {
        lo[0] = if t < lo[0] { t } else { lo[0] };
        hi[0] = if t > hi[0] { t } else { hi[0] };
    }
    let lo = lo.into_iter().fold(f64::INFINITY, f64::min);
    let hi = hi.into_iter().fold(f64::NEG_INFINITY, f64::max);
    (lo <= hi).then_some((lo, hi))
}

/// Which extra-bytes dimensions a stage writes after the LAS fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExtraLayout {
    /// `ring` u16, `azimuth` f32, `range` f32 (`decode`, DESIGN §4).
    RingAzimuthRange,
    /// `ring` u16, `range` f32 (`convert`: the azimuth is the scan angle already).
    RingRange,
}

impl ExtraLayout {
    /// The dimensions, for the cloud's Extra Bytes VLR.
    pub fn dimensions(self) -> Vec<crate::las_output::ExtraDimension> {
        use crate::las_output::{AZIMUTH, RANGE, RING};
        match self {
            ExtraLayout::RingAzimuthRange => vec![RING, AZIMUTH, RANGE],
            ExtraLayout::RingRange => vec![RING, RANGE],
        }
    }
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

    /// Writes the extra bytes of [`ExtraLayout::RingRange`] for point `i`
    /// into `extra` (6 bytes).
    #[inline(always)]
    pub fn write_ring_range(&self, i: usize, extra: &mut [u8]) {
        if let Some(e) = extra.get_mut(..6) {
            e[0..2].copy_from_slice(&self.ring[i].to_le_bytes());
            e[2..6].copy_from_slice(&self.range_m[i].to_le_bytes());
        }
    }

    /// Writes the extra bytes of [`ExtraLayout::RingAzimuthRange`] for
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

/// The `decode` stage: points stay in the LiDAR frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct SensorFrame;

impl PointStage for SensorFrame {
    fn process(
        &self,
        batch: &PointBatch,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        _drops: &mut StageDrops,
    ) {
        let columns = BatchColumns::new(batch);
        let mut filler = packer.filler::<{ FORMAT6_RECORD_LEN + 10 }>(out, columns.len());
        for i in 0..columns.len() {
            filler.push(columns.sensor_xyz(i), &columns.fields(i, 0), |e| {
                columns.write_ring_azimuth_range(i, e)
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sensors::pcap::{LinkType, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};
    use vlp16::encode::{Echo, Rotor, encode_rotation};
    use vlp16::{DecoderConfig, Model, ReturnMode};

    #[test]
    fn payloads_pushed_one_at_a_time_make_the_cloud_run_makes() {
        // 3.5 chunks of packets, a corrupt one in the middle.
        let cal = vlp16::Calibration::builtin(Model::Vlp16);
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
            CHUNK_PACKETS * 7 / 2,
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
            InputOptions::default(),
            &decoder,
            PacketClock::Hour(0.0),
            &SensorFrame,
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
                assert_eq!(d.packets, CHUNK_PACKETS);
                decoded += d.packets;
            }
        }
        assert_eq!(decoded, 3 * CHUNK_PACKETS);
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
            InputOptions::default(),
            &Decoder::new(Model::Vlp16, DecoderConfig::default()),
            PacketClock::Hour(0.0),
            &SensorFrame,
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
    fn time_span_is_the_smallest_and_largest_time() {
        assert_eq!(time_span(&[]), None);
        assert_eq!(time_span(&[f64::NAN]), None);
        for n in 1..12 {
            let times: Vec<f64> = (0..n)
                .map(|i| {
                    if i == 2 {
                        f64::NAN
                    } else {
                        1e9 + ((i * 7) % 5) as f64 * 1e-6 - i as f64
                    }
                })
                .collect();
            let known = times.iter().filter(|t| !t.is_nan());
            let lo = known.clone().copied().reduce(f64::min);
            let hi = known.copied().reduce(f64::max);
            assert_eq!(time_span(&times), lo.zip(hi), "{times:?}");
        }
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
}

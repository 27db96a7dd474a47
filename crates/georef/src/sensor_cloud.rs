//! `decode`: a capture's Velodyne packets to a LAS/LAZ cloud in the LiDAR
//! frame, with per-firing time, in parallel chunks and one ordered writer.

use std::borrow::Cow;
use std::path::Path;

use rayon::prelude::*;
use vlp16::decoder::MAX_FIT_PACKETS;
use vlp16::{Calibration, DataPacket, DecodeCounts, Decoder, DecoderConfig, Model, PointBatch};

use crate::capture_scan::CaptureScan;
use crate::error::{Error, Result};
use crate::las_output::{
    AZIMUTH, CloudOptions, CloudPoints, CloudSummary, CloudWriter, LasTime, RANGE, RING,
};
use crate::velodyne_input::{InputOptions, PayloadKind, open};

/// Packets decoded per parallel task.
const TASK_PACKETS: usize = 256;
/// Packets gathered before the tasks are handed to the thread pool.
const CHUNK_PACKETS: usize = 8 * TASK_PACKETS;

/// How a capture is decoded.
#[derive(Debug, Clone, Default)]
pub struct DecodeOptions {
    /// Where the streams are in the capture.
    pub input: InputOptions,
    /// Forces a model instead of the detected one.
    pub model: Option<Model>,
    /// A calibration file's contents instead of the model's built-in one.
    pub calibration: Option<Calibration>,
    /// Decoder options (ranges, returns, azimuth fit).
    pub decoder: DecoderConfig,
    /// GPS − UTC, seconds; None: from the leap-second table at the capture's date.
    pub leap_seconds: Option<i32>,
    /// UTC hour start (UNIX seconds) to use when the capture has no $GPRMC.
    pub hour_start_unix: Option<f64>,
}

/// Which time the cloud's GPS-time field holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CloudTime {
    /// Absolute: GPS time (LAS adjusted standard GPS time).
    Gps {
        /// UTC start of the first packet's hour, UNIX seconds.
        hour_start_unix: f64,
        /// GPS − UTC applied, seconds.
        leap_seconds: i32,
    },
    /// Relative: seconds past the top of the first packet's hour (no $GPRMC).
    PastTheHour,
}

/// What `decode` did.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeSummary {
    /// The model decoded (and why).
    pub model: Model,
    /// How the model was decided.
    pub model_reason: String,
    /// The product byte named another model than the one decoded.
    pub product_byte_disagrees: bool,
    /// Decoder counts (points, zero distances, out of range, ...).
    pub counts: DecodeCounts,
    /// Data packets skipped as corrupt (bad block flag or azimuth).
    pub bad_packets: u64,
    /// The first corrupt packet: record index, byte offset, reason.
    pub first_bad_packet: Option<(u64, u64, String)>,
    /// The time written.
    pub time: CloudTime,
    /// First and last point time, seconds on the written scale (GPS or past the hour).
    pub time_span_s: Option<(f64, f64)>,
    /// The cloud written.
    pub cloud: CloudSummary,
}

/// A data packet in a chunk: its bytes, where it came from, its hour.
struct ChunkPacket<'a> {
    bytes: Cow<'a, [u8]>,
    record_index: u64,
    offset: u64,
    hour_base_s: f64,
}

/// Decodes the data packets of `bytes` (a whole capture) into a cloud at
/// `output`. `scan` is the capture's [`crate::capture_scan::scan_capture`];
/// `progress` is told the byte offset reached after each chunk.
pub fn decode_to_cloud(
    bytes: &[u8],
    scan: &CaptureScan,
    options: &DecodeOptions,
    output: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<DecodeSummary> {
    let evidence = scan.model.as_ref();
    let model = options
        .model
        .or(evidence.map(|e| e.model))
        .ok_or_else(|| Error::NoData("no Velodyne data packets in the input".into()))?;
    let decoder = match &options.calibration {
        Some(c) => Decoder::with_calibration(model, c.clone(), options.decoder)?,
        None => Decoder::new(model, options.decoder),
    };
    let (time, first_hour_s) = match (scan.hour, options.hour_start_unix) {
        (Some(h), _) => {
            let leap = options.leap_seconds.unwrap_or_else(|| {
                sensors::time::leap_seconds_at_unix(h.first_packet_hour_unix as i64)
            });
            (
                CloudTime::Gps {
                    hour_start_unix: h.first_packet_hour_unix,
                    leap_seconds: leap,
                },
                sensors::time::gps_from_unix(h.first_packet_hour_unix, leap),
            )
        }
        (None, Some(hour)) => {
            let leap = options
                .leap_seconds
                .unwrap_or_else(|| sensors::time::leap_seconds_at_unix(hour as i64));
            (
                CloudTime::Gps {
                    hour_start_unix: hour,
                    leap_seconds: leap,
                },
                sensors::time::gps_from_unix(hour, leap),
            )
        }
        (None, None) => (CloudTime::PastTheHour, 0.0),
    };
    let cloud_options = CloudOptions {
        time: match time {
            CloudTime::Gps { .. } => LasTime::AdjustedStandardGps,
            CloudTime::PastTheHour => LasTime::WeekOrRelative,
        },
        extra: vec![RING, AZIMUTH, RANGE],
        system_identifier: model.name().to_owned(),
        ..CloudOptions::default()
    };

    let context = decoder
        .config()
        .azimuth_fit_packets
        .clamp(1, MAX_FIT_PACKETS)
        / 2
        + 1;
    let mut summary = DecodeSummary {
        model,
        model_reason: match (options.model, evidence) {
            (Some(m), _) => format!("{m} given by --model"),
            (None, Some(e)) => e.reason.clone(),
            (None, None) => String::new(),
        },
        product_byte_disagrees: options.model.is_none()
            && evidence.is_some_and(|e| e.product_byte_disagrees),
        counts: DecodeCounts::default(),
        bad_packets: 0,
        first_bad_packet: None,
        time,
        time_span_s: None,
        cloud: CloudSummary {
            points: 0,
            min: [f64::NAN; 3],
            max: [f64::NAN; 3],
        },
    };

    let (sender, receiver) = crossbeam_channel::bounded::<Vec<CloudPoints>>(2);
    let writer_thread = {
        let mut writer = CloudWriter::create(output, cloud_options)?;
        std::thread::spawn(move || -> Result<CloudSummary> {
            for slabs in receiver {
                for slab in &slabs {
                    writer.write(slab)?;
                }
            }
            writer.finish()
        })
    };

    let outcome = (|| -> Result<()> {
        let mut tracker = vlp16::clock::HourTracker::new(first_hour_s);
        let mut pending: Vec<ChunkPacket<'_>> = Vec::with_capacity(CHUNK_PACKETS + 2 * context);
        // Index in `pending` of the first packet not yet decoded.
        let mut first_undecoded = 0usize;
        for payload in open(bytes, options.input)? {
            let payload = match payload {
                Ok(p) => p,
                Err(_) => break, // reported by the scan; decode what came before
            };
            if payload.kind != PayloadKind::Data {
                continue;
            }
            let packet = match DataPacket::from_bytes(&payload.bytes) {
                Ok(p) => p,
                Err(e) => {
                    summary.bad_packets += 1;
                    summary.first_bad_packet.get_or_insert((
                        payload.record_index,
                        payload.offset,
                        e.to_string(),
                    ));
                    continue;
                }
            };
            let hour_base_s = tracker.hour_of(packet.timestamp_us());
            let offset = payload.offset;
            pending.push(ChunkPacket {
                bytes: payload.bytes,
                record_index: payload.record_index,
                offset: payload.offset,
                hour_base_s,
            });
            if pending.len() >= first_undecoded + CHUNK_PACKETS + context {
                let end = pending.len() - context;
                decode_range(
                    &decoder,
                    &pending,
                    first_undecoded,
                    end,
                    &mut summary,
                    &sender,
                )?;
                // Keep `context` packets before the next undecoded one.
                let keep_from = end - context.min(end);
                pending.drain(..keep_from);
                first_undecoded = end - keep_from;
                progress(offset);
            }
        }
        let end = pending.len();
        decode_range(
            &decoder,
            &pending,
            first_undecoded,
            end,
            &mut summary,
            &sender,
        )?;
        progress(bytes.len() as u64);
        Ok(())
    })();
    drop(sender);
    let written = writer_thread
        .join()
        .map_err(|_| Error::NoData("the cloud writer thread panicked".into()))?;
    outcome?;
    summary.cloud = written?;
    Ok(summary)
}

/// Decodes `pending[start..end]` in parallel tasks and sends the slabs, in order.
fn decode_range(
    decoder: &Decoder,
    pending: &[ChunkPacket<'_>],
    start: usize,
    end: usize,
    summary: &mut DecodeSummary,
    sender: &crossbeam_channel::Sender<Vec<CloudPoints>>,
) -> Result<()> {
    if start >= end {
        return Ok(());
    }
    let views: Vec<&DataPacket> = pending
        .iter()
        .map(|p| DataPacket::from_bytes(&p.bytes).expect("validated when gathered"))
        .collect();
    let tasks: Vec<(usize, usize)> = (start..end)
        .step_by(TASK_PACKETS)
        .map(|a| (a, (a + TASK_PACKETS).min(end)))
        .collect();
    // Per task: points, counts, time span, corrupt packets (count, first).
    type TaskOutput = (
        CloudPoints,
        DecodeCounts,
        Option<(f64, f64)>,
        u64,
        Option<(u64, u64, String)>,
    );
    let results: Vec<TaskOutput> = tasks
        .par_iter()
        .map(|&(a, b)| {
            let mut batch = PointBatch::with_capacity((b - a) * 384);
            let mut counts = DecodeCounts::default();
            let (mut bad, mut first_bad) = (0u64, None);
            for i in a..b {
                match decoder.decode_in_context(&views, i, pending[i].hour_base_s, &mut batch) {
                    Ok(c) => counts.merge(&c),
                    Err(e) => {
                        bad += 1;
                        first_bad.get_or_insert((
                            pending[i].record_index,
                            pending[i].offset,
                            e.to_string(),
                        ));
                    }
                }
            }
            let span = time_span(&batch.time_s);
            (to_cloud_points(&batch), counts, span, bad, first_bad)
        })
        .collect();
    let mut slabs = Vec::with_capacity(results.len());
    for (points, counts, span, bad, first_bad) in results {
        summary.counts.merge(&counts);
        summary.bad_packets += bad;
        if summary.first_bad_packet.is_none() {
            summary.first_bad_packet = first_bad;
        }
        if let Some((a, b)) = span {
            let s = summary.time_span_s.get_or_insert((a, b));
            s.0 = s.0.min(a);
            s.1 = s.1.max(b);
        }
        slabs.push(points);
    }
    sender
        .send(slabs)
        .map_err(|_| Error::NoData("the cloud writer stopped early".into()))?;
    Ok(())
}

fn time_span(times: &[f64]) -> Option<(f64, f64)> {
    times
        .iter()
        .fold(None, |acc: Option<(f64, f64)>, &t| match acc {
            None => Some((t, t)),
            Some((a, b)) => Some((a.min(t), b.max(t))),
        })
}

/// Sensor-frame points as LAS columns: intensity ×256 (8 → 16 bit), scan
/// angle = azimuth in (−180, 180], user data = ring, extra bytes ring,
/// azimuth, range.
pub fn to_cloud_points(batch: &PointBatch) -> CloudPoints {
    let n = batch.len();
    let mut out = CloudPoints {
        x: batch.x.iter().map(|&v| f64::from(v)).collect(),
        y: batch.y.iter().map(|&v| f64::from(v)).collect(),
        z: batch.z.iter().map(|&v| f64::from(v)).collect(),
        time_s: batch.time_s.clone(),
        intensity: batch.intensity.iter().map(|&i| u16::from(i) << 8).collect(),
        return_number: batch.return_number.clone(),
        number_of_returns: batch.number_of_returns.clone(),
        classification: vec![0; n],
        scan_angle_deg: batch
            .azimuth_deg
            .iter()
            .map(|&a| if a > 180.0 { a - 360.0 } else { a })
            .collect(),
        user_data: batch.ring.iter().map(|&r| r.min(255) as u8).collect(),
        point_source_id: vec![0; n],
        extra: Vec::with_capacity(n * 10),
    };
    for i in 0..n {
        out.extra.extend_from_slice(&batch.ring[i].to_le_bytes());
        out.extra
            .extend_from_slice(&batch.azimuth_deg[i].to_le_bytes());
        out.extra.extend_from_slice(&batch.range_m[i].to_le_bytes());
    }
    out
}

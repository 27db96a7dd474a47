//! `decode`: a capture's Velodyne packets to a LAS/LAZ cloud in the LiDAR
//! frame, with per-firing time, in parallel chunks and one ordered writer.

use std::path::Path;

use vlp16::{Calibration, DecodeCounts, Decoder, DecoderConfig, Model};

use crate::capture_scan::CaptureScan;
use crate::error::{Error, Result};
use crate::pipeline::{self, SensorFrame};
use crate::velodyne_input::InputOptions;
use las_io::extra_bytes::{AZIMUTH, RANGE, RING};
use las_io::writer::{CloudOptions, CloudSummary, LasTime};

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
    /// Damage at the end of the container (decoding stopped there), if any.
    pub container_error: Option<String>,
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

    let result = pipeline::run(
        bytes,
        options.input,
        &decoder,
        pipeline::PacketClock::Hour(first_hour_s),
        SensorFrame,
        cloud_options,
        output,
        progress,
    )?;
    Ok(DecodeSummary {
        model,
        model_reason: match (options.model, evidence) {
            (Some(m), _) => format!("{m} given by --model"),
            (None, Some(e)) => e.reason.clone(),
            (None, None) => String::new(),
        },
        product_byte_disagrees: options.model.is_none()
            && evidence.is_some_and(|e| e.product_byte_disagrees),
        counts: result.counts,
        bad_packets: result.bad_packets,
        first_bad_packet: result.first_bad_packet,
        time,
        time_span_s: result.time_span_s,
        cloud: result.cloud,
        container_error: result.container_error,
    })
}

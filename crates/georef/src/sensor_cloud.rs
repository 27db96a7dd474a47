//! `decode`: a LiDAR input to a LAS/LAZ cloud in the sensor frame — one
//! entry point ([`decode`], a [`DecodeJob`]) for both sensors: Velodyne
//! packets with per-firing time on the streaming pipeline, Ibeo LUX scans
//! by [`crate::ibeo_cloud`].

use std::path::Path;

use ::velodyne::{Calibration, DecodeCounts, Decoder, DecoderConfig, Model};

use crate::capture_scan::CaptureScan;
use crate::error::{Error, Result};
use crate::ibeo_cloud::{IbeoDecodeOptions, IbeoDecodeSummary};
use crate::ibeo_input::IbeoContainer;
use crate::pipeline::SensorFrame;
use crate::velodyne;
use crate::velodyne_input::VelodyneInputOptions;
use las_io::extra_bytes::{AZIMUTH, RANGE, RING};
use las_io::writer::{CloudOptions, CloudSummary, LasTime};

/// How a capture of Velodyne packets is decoded.
#[derive(Debug, Clone, Default)]
pub struct VelodyneDecodeOptions {
    /// Where the streams are in the capture.
    pub input: VelodyneInputOptions,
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

/// The former name of [`VelodyneDecodeOptions`].
pub type DecodeOptions = VelodyneDecodeOptions;

/// What `decode` did with Velodyne packets.
#[derive(Debug, Clone, PartialEq)]
pub struct VelodyneDecodeSummary {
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

/// The LiDAR input of a `decode` job, by sensor.
#[derive(Debug, Clone)]
pub enum DecodeInput<'a> {
    /// Velodyne packets: a whole capture and its
    /// [`crate::capture_scan::scan_capture`].
    Velodyne {
        /// The capture's bytes.
        bytes: &'a [u8],
        /// What the capture holds (model, hour).
        scan: &'a CaptureScan,
        /// How the packets are read and decoded.
        options: VelodyneDecodeOptions,
    },
    /// Ibeo LUX scans (`.idc`, pcap/pcapng of the TCP stream, MCAP).
    Ibeo {
        /// The input's bytes.
        bytes: &'a [u8],
        /// Which container they are.
        container: IbeoContainer,
        /// How the scans are read and made points.
        options: IbeoDecodeOptions,
    },
}

/// What `decode` did, by sensor.
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeSummary {
    /// Velodyne packets.
    Velodyne(VelodyneDecodeSummary),
    /// Ibeo LUX scans.
    Ibeo(IbeoDecodeSummary),
}

impl DecodeSummary {
    /// The cloud written.
    pub fn cloud(&self) -> &CloudSummary {
        match self {
            DecodeSummary::Velodyne(v) => &v.cloud,
            DecodeSummary::Ibeo(i) => &i.cloud,
        }
    }
}

/// A `decode` job: a LiDAR input and the cloud to write, run by
/// [`DecodeJob::run`] (or [`decode`]).
pub struct DecodeJob<'a> {
    input: DecodeInput<'a>,
    output: &'a Path,
    progress: &'a (dyn Fn(u64) + Sync),
}

impl<'a> DecodeJob<'a> {
    /// Decodes `input` into the cloud `output` (`.las` or `.laz`), in the
    /// sensor frame; no progress.
    pub fn new(input: DecodeInput<'a>, output: &'a Path) -> DecodeJob<'a> {
        DecodeJob {
            input,
            output,
            progress: &|_| {},
        }
    }

    /// Tells `progress` the byte offset of the input reached, now and then.
    pub fn progress(mut self, progress: &'a (dyn Fn(u64) + Sync)) -> DecodeJob<'a> {
        self.progress = progress;
        self
    }

    /// Runs the job.
    pub fn run(self) -> Result<DecodeSummary> {
        decode(self)
    }
}

/// Runs a `decode` job.
pub fn decode(job: DecodeJob<'_>) -> Result<DecodeSummary> {
    match &job.input {
        DecodeInput::Velodyne {
            bytes,
            scan,
            options,
        } => decode_velodyne(bytes, scan, options, job.output, job.progress)
            .map(DecodeSummary::Velodyne),
        DecodeInput::Ibeo {
            bytes,
            container,
            options,
        } => crate::ibeo_cloud::decode_ibeo_to_cloud(
            bytes,
            *container,
            options,
            job.output,
            job.progress,
        )
        .map(DecodeSummary::Ibeo),
    }
}

/// Decodes the data packets of `bytes` (a whole capture) into a cloud at
/// `output`. `scan` is the capture's [`crate::capture_scan::scan_capture`];
/// `progress` is told the byte offset reached after each chunk.
fn decode_velodyne(
    bytes: &[u8],
    scan: &CaptureScan,
    options: &VelodyneDecodeOptions,
    output: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<VelodyneDecodeSummary> {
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

    let result = velodyne::run(
        bytes,
        options.input,
        &decoder,
        velodyne::PacketClock::Hour(first_hour_s),
        SensorFrame,
        cloud_options,
        output,
        progress,
    )?;
    Ok(VelodyneDecodeSummary {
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

//! From data packets to sensor-frame points with per-firing time and azimuth.
//!
//! Each firing gets its own time from the model's timing table and its own
//! azimuth, interpolated along the rotor's turn: the packet's block azimuths
//! (rounded to 0.01° by the sensor) are unwrapped, the typical step between
//! blocks is taken robustly (median, then the mean of the steps near it, so
//! a field-of-view gap inside a packet does not bend every firing), and the
//! next packet's first azimuth extends the last block. When a packet has no
//! gap, a least-squares line through its block azimuths also removes most of
//! the 0.01° rounding of each block.

use crate::calibration::Calibration;
use crate::error::{Error, Result};
use crate::model::{Model, ReturnMode};
use crate::packet::{BLOCKS_PER_PACKET, CHANNELS_PER_BLOCK, DataPacket};
use crate::points::{PointBatch, SensorPoint};

const CDEG_TO_RAD: f64 = std::f64::consts::PI / 18_000.0;
const US_PER_HOUR: f64 = 3_600e6;
/// Most packets a rotation fit spans.
pub const MAX_FIT_PACKETS: usize = 9;
const MAX_FIT_POINTS: usize = BLOCKS_PER_PACKET * (MAX_FIT_PACKETS + 1) + 1;

fn valid_azimuths(packet: &DataPacket) -> bool {
    packet.blocks.iter().all(|b| b.azimuth_cdeg() <= 36_000)
}

/// Which returns of a dual-return packet to keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ReturnSelection {
    /// The strongest return of each firing.
    Strongest,
    /// The last return of each firing.
    Last,
    /// Every distinct return (a firing whose two returns are equal gives one point).
    #[default]
    Both,
}

/// Where each firing's beam points along the rotor's turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FiringAzimuth {
    /// On the rotor line fitted over [`DecoderConfig::azimuth_fit_packets`]
    /// packets, at the firing's own time (the default and the most exact).
    #[default]
    Rotor,
    /// Block azimuths as the sensor rounded them (0.01°), each firing turned
    /// from its block by its own time (the Velodyne manual's interpolation).
    Blocks,
    /// Every firing of a sequence at the sequence's first azimuth, as if the
    /// 16 (32) lasers fired at once: the seed's simplification, for
    /// comparison only (error d·√(2(1−cos α)), α = ω·k·2.304 µs).
    PerSequence,
}

/// Which time each point carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum FiringTime {
    /// Each firing's own time from the model's timing table (the default).
    #[default]
    PerFiring,
    /// Every point of a packet at the packet's timestamp (its first firing):
    /// the seed's per-packet time, for comparison only.
    PerPacket,
}

/// Decoding options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecoderConfig {
    /// Returns nearer than this are dropped (and counted), metres.
    pub min_range_m: f64,
    /// Returns farther than this are dropped (and counted), metres.
    pub max_range_m: f64,
    /// Which returns to keep in dual-return mode.
    pub returns: ReturnSelection,
    /// Packets over which the rotor's turn is fitted (1–9, odd): more
    /// packets average away more of the block azimuths' 0.01° rounding.
    pub azimuth_fit_packets: usize,
    /// Where each firing points along the turn.
    pub firing_azimuth: FiringAzimuth,
    /// Which time each point carries.
    pub firing_time: FiringTime,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        DecoderConfig {
            min_range_m: 0.0,
            max_range_m: f64::INFINITY,
            returns: ReturnSelection::Both,
            azimuth_fit_packets: 5,
            firing_azimuth: FiringAzimuth::Rotor,
            firing_time: FiringTime::PerFiring,
        }
    }
}

/// What decoding one or more packets produced and dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecodeCounts {
    /// Packets decoded.
    pub packets: u64,
    /// Points appended.
    pub points: u64,
    /// Channel records with distance 0 (no return): not points.
    pub zero_distance: u64,
    /// Returns outside [min_range, max_range].
    pub out_of_range: u64,
    /// Dual-return pairs whose two records were identical, kept once.
    pub merged_duplicates: u64,
    /// Returns not selected by [`ReturnSelection`].
    pub unselected: u64,
    /// Packets whose azimuth steps had a gap (field-of-view limit or loss).
    pub packets_with_azimuth_gap: u64,
}

impl DecodeCounts {
    /// Adds another set of counts to these.
    pub fn merge(&mut self, o: &DecodeCounts) {
        self.packets += o.packets;
        self.points += o.points;
        self.zero_distance += o.zero_distance;
        self.out_of_range += o.out_of_range;
        self.merged_duplicates += o.merged_duplicates;
        self.unselected += o.unselected;
        self.packets_with_azimuth_gap += o.packets_with_azimuth_gap;
    }
}

/// One firing's beam direction and time, shared by its returns.
struct Firing<'a> {
    laser: &'a LaserTerms,
    cos_a: f64,
    sin_a: f64,
    time_s: f64,
    azimuth_deg: f32,
}

#[derive(Debug, Clone, Copy)]
struct LaserTerms {
    cos_elevation: f64,
    sin_elevation: f64,
    vertical_offset_m: f64,
    horizontal_offset_m: f64,
    distance_offset_m: f64,
    azimuth_correction_rad: f64,
    ring: u16,
}

/// Decodes data packets of one model with one calibration.
///
/// The decoder holds no state between packets: pass each packet with the
/// one that follows it, so chunks of a capture decode in parallel.
///
/// ```
/// use velodyne::{Decoder, DecoderConfig, Model, PointBatch};
/// use velodyne::encode::{DataPacketBuilder, FiringRecord};
///
/// // A packet whose every firing sees a wall 10 m away.
/// let mut builder = DataPacketBuilder::new(Model::Vlp16, velodyne::ReturnMode::Strongest);
/// for block in 0..12 {
///     builder.set_block_azimuth(block, (block as u16) * 40);
///     for ch in 0..32 {
///         builder.set_record(block, ch, FiringRecord { distance: 5000, reflectivity: 10 });
///     }
/// }
/// builder.set_timestamp_us(1_000);
/// let bytes = builder.to_bytes();
/// let packet = velodyne::DataPacket::from_bytes(&bytes).unwrap();
///
/// let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
/// let mut batch = PointBatch::default();
/// let counts = decoder.decode_packet(packet, None, 0.0, &mut batch).unwrap();
/// assert_eq!(counts.points, 384);
/// assert!((batch.range_m[0] - 10.0).abs() < 1e-6);
/// assert!((batch.time_s[0] - 0.001).abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct Decoder {
    model: Model,
    calibration: Calibration,
    config: DecoderConfig,
    lasers: Vec<LaserTerms>,
    /// Per channel: laser index.
    channel_laser: [usize; CHANNELS_PER_BLOCK],
    /// Per channel: firing offset from its block's first firing, seconds.
    channel_offset_s: [f64; CHANNELS_PER_BLOCK],
    /// Per channel: that offset as a fraction of the block period.
    channel_fraction: [f64; CHANNELS_PER_BLOCK],
    /// Per channel: its sequence's start as a fraction of the block period.
    sequence_fraction: [f64; CHANNELS_PER_BLOCK],
    block_period_us: f64,
}

impl Decoder {
    /// A decoder with the model's built-in calibration.
    pub fn new(model: Model, config: DecoderConfig) -> Decoder {
        Decoder::with_calibration(model, Calibration::builtin(model), config)
            .expect("built-in calibrations fit their models")
    }

    /// A decoder with a calibration read from a file; it must have as many
    /// lasers as the model.
    pub fn with_calibration(
        model: Model,
        calibration: Calibration,
        config: DecoderConfig,
    ) -> Result<Decoder> {
        if calibration.lasers.len() != model.lasers() {
            return Err(Error::ModelMismatch(format!(
                "{model} has {} lasers, the calibration {}",
                model.lasers(),
                calibration.lasers.len()
            )));
        }
        let timing = model.timing();
        let lasers = calibration
            .lasers
            .iter()
            .zip(&calibration.rings)
            .map(|(l, &ring)| LaserTerms {
                cos_elevation: l.elevation_rad.cos(),
                sin_elevation: l.elevation_rad.sin(),
                vertical_offset_m: l.vertical_offset_m,
                horizontal_offset_m: l.horizontal_offset_m,
                distance_offset_m: l.distance_offset_m,
                azimuth_correction_rad: l.azimuth_correction_rad,
                ring,
            })
            .collect();
        let block_period_us = timing.block_period_us();
        let mut channel_laser = [0; CHANNELS_PER_BLOCK];
        let mut channel_offset_s = [0.0; CHANNELS_PER_BLOCK];
        let mut channel_fraction = [0.0; CHANNELS_PER_BLOCK];
        let mut sequence_fraction = [0.0; CHANNELS_PER_BLOCK];
        for ch in 0..CHANNELS_PER_BLOCK {
            channel_laser[ch] = timing.laser_of_channel(ch);
            channel_offset_s[ch] = timing.channel_offset_us(ch) * 1e-6;
            channel_fraction[ch] = timing.channel_offset_us(ch) / block_period_us;
            sequence_fraction[ch] =
                (ch / timing.lasers) as f64 * timing.sequence_us / block_period_us;
        }
        Ok(Decoder {
            model,
            calibration,
            config,
            lasers,
            channel_laser,
            channel_offset_s,
            channel_fraction,
            sequence_fraction,
            block_period_us,
        })
    }

    /// The model decoded.
    pub fn model(&self) -> Model {
        self.model
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The options in use.
    pub fn config(&self) -> &DecoderConfig {
        &self.config
    }

    /// Whether a packet is in dual-return mode: by its mode byte, or, for old
    /// firmware that writes none, by every block pair sharing its azimuth.
    pub fn is_dual(packet: &DataPacket) -> bool {
        match ReturnMode::from_byte(packet.return_mode) {
            ReturnMode::Dual => true,
            ReturnMode::Strongest | ReturnMode::Last => false,
            ReturnMode::Unknown(_) => packet
                .blocks
                .chunks(2)
                .all(|p| p[0].azimuth == p[1].azimuth),
        }
    }

    /// Decodes one packet, appending its points to `out`.
    ///
    /// `next` is the packet that follows in the stream, used for the last
    /// block's azimuth step (ignored when it does not follow within 1.5
    /// packet periods). `time_base_s` is added to the packet's µs past the
    /// hour: the start of the hour in the caller's time scale, or 0.
    pub fn decode_packet(
        &self,
        packet: &DataPacket,
        next: Option<&DataPacket>,
        time_base_s: f64,
        out: &mut PointBatch,
    ) -> Result<DecodeCounts> {
        match next {
            Some(next) => self.decode_in_context(&[packet, next], 0, time_base_s, out),
            None => self.decode_in_context(&[packet], 0, time_base_s, out),
        }
    }

    /// Decodes `packets[index]`, fitting the rotor's turn over up to
    /// [`DecoderConfig::azimuth_fit_packets`] contiguous neighbours around it
    /// (the packets of the slice are consecutive in the stream). Neighbours
    /// after a gap in time or azimuth are not used.
    pub fn decode_in_context(
        &self,
        packets: &[&DataPacket],
        index: usize,
        time_base_s: f64,
        out: &mut PointBatch,
    ) -> Result<DecodeCounts> {
        let packet = *packets
            .get(index)
            .ok_or_else(|| Error::ModelMismatch("packet index beyond the slice".into()))?;
        let dual = Decoder::is_dual(packet);
        let azimuth_blocks = if dual {
            BLOCKS_PER_PACKET / 2
        } else {
            BLOCKS_PER_PACKET
        };
        let stride = if dual { 2 } else { 1 };
        for (b, block) in packet.blocks.iter().enumerate() {
            // 36000 is 0 (some firmware reports it); anything above is corrupt.
            if block.azimuth_cdeg() > 36_000 {
                return Err(Error::Azimuth {
                    block: b,
                    found: block.azimuth_cdeg(),
                });
            }
        }

        // The window of contiguous packets around this one, and each one's
        // start relative to this packet, in block periods.
        let half = self.config.azimuth_fit_packets.clamp(1, MAX_FIT_PACKETS) / 2;
        let mut first = index;
        let mut start_of = [0.0f64; MAX_FIT_PACKETS + 2];
        let mut back = 0.0;
        while first > 0 && index - first < half {
            match self.follows(packets[first - 1], packets[first], dual) {
                Some(dt) if valid_azimuths(packets[first - 1]) => {
                    back -= dt / self.block_period_us;
                    first -= 1;
                }
                _ => break,
            }
        }
        let mut last = index;
        let mut forward = 0.0;
        // One packet of look-ahead always; more when the window asks for it.
        while last + 1 < packets.len() && last - index < half.max(1) {
            match self.follows(packets[last], packets[last + 1], dual) {
                Some(dt) if valid_azimuths(packets[last + 1]) => {
                    forward += dt / self.block_period_us;
                    last += 1;
                    start_of[last - first] = forward;
                }
                _ => break,
            }
        }
        // Positions of earlier packets, accumulated backwards.
        let mut t = back;
        start_of[0] = back;
        for j in first..index {
            if let Some(dt) = self.follows(packets[j], packets[j + 1], dual) {
                t += dt / self.block_period_us;
            }
            start_of[j + 1 - first] = t;
        }

        // Unwrapped azimuths of every block of the window.
        let mut position = [0.0f64; MAX_FIT_POINTS];
        let mut unwrapped = [0.0f64; MAX_FIT_POINTS];
        let mut n = 0usize;
        let mut previous: Option<u16> = None;
        let mut this_first_point = 0usize;
        for j in first..=last {
            if j == index {
                this_first_point = n;
            }
            for k in 0..azimuth_blocks {
                let az = packets[j].blocks[k * stride].azimuth_cdeg();
                unwrapped[n] = match previous {
                    None => f64::from(az),
                    Some(p) => unwrapped[n - 1] + f64::from(step_cdeg(p, az)),
                };
                position[n] = start_of[j - first] + k as f64;
                previous = Some(az);
                n += 1;
            }
        }
        let mut rotation = fit_rotation(&position[..n], &unwrapped[..n]);
        if rotation.gap && n > azimuth_blocks + 1 {
            // A gap somewhere in the window: fall back to this packet and its
            // successor alone, block azimuths as read.
            let end = (this_first_point + azimuth_blocks + 1).min(n); // with the next packet's first block
            rotation = fit_rotation(
                &position[this_first_point..end],
                &unwrapped[this_first_point..end],
            );
        }
        let unwrapped_this = &unwrapped[this_first_point..this_first_point + azimuth_blocks];

        let mut counts = DecodeCounts {
            packets: 1,
            ..DecodeCounts::default()
        };
        if rotation.gap {
            counts.packets_with_azimuth_gap = 1;
        }

        // Per channel: the rotation from the block's azimuth to the firing's
        // beam direction (rotor turn during the block, minus the laser's
        // azimuth correction).
        let step = rotation.step_cdeg;
        let mut channel_cos = [0.0f64; CHANNELS_PER_BLOCK];
        let mut channel_sin = [0.0f64; CHANNELS_PER_BLOCK];
        let mut channel_turn_cdeg = [0.0f64; CHANNELS_PER_BLOCK];
        for ch in 0..CHANNELS_PER_BLOCK {
            let laser = &self.lasers[self.channel_laser[ch]];
            let fraction = match self.config.firing_azimuth {
                FiringAzimuth::PerSequence => self.sequence_fraction[ch],
                FiringAzimuth::Rotor | FiringAzimuth::Blocks => self.channel_fraction[ch],
            };
            channel_turn_cdeg[ch] = step * fraction;
            let angle = channel_turn_cdeg[ch] * CDEG_TO_RAD - laser.azimuth_correction_rad;
            (channel_sin[ch], channel_cos[ch]) = angle.sin_cos();
        }

        let packet_time_s = time_base_s + f64::from(packet.timestamp_us()) * 1e-6;
        let start = out.len();
        let Some(mut staged) = PacketPoints::new(out, start) else {
            out.truncate(start);
            return Err(Error::ModelMismatch(
                "no room for a packet's returns in the batch".into(),
            ));
        };

        let returns = self.config.returns;
        for k in 0..azimuth_blocks {
            let block_azimuth =
                if rotation.gap || self.config.firing_azimuth == FiringAzimuth::Blocks {
                    unwrapped_this[k]
                } else {
                    rotation.at(k as f64)
                };
            let (sin_block, cos_block) = (block_azimuth * CDEG_TO_RAD).sin_cos();
            let block_azimuth_deg = (block_azimuth * 0.01).rem_euclid(360.0);
            let block_time_s = packet_time_s + (k as f64 * self.block_period_us) * 1e-6;
            let first = &packet.blocks[k * stride];
            let second = &packet.blocks[(k * stride + 1).min(BLOCKS_PER_PACKET - 1)];
            for ch in 0..CHANNELS_PER_BLOCK {
                let a = first.channels[ch];
                let b = second.channels[ch];
                // No return at all: no firing to place.
                if a.distance.get() == 0 && (!dual || b.distance.get() == 0) {
                    counts.zero_distance += if dual { 2 } else { 1 };
                    continue;
                }
                let laser = &self.lasers[self.channel_laser[ch]];
                let mut azimuth_deg = block_azimuth_deg + channel_turn_cdeg[ch] * 0.01;
                if azimuth_deg >= 360.0 {
                    azimuth_deg -= 360.0;
                }
                let firing = Firing {
                    laser,
                    cos_a: cos_block * channel_cos[ch] - sin_block * channel_sin[ch],
                    sin_a: sin_block * channel_cos[ch] + cos_block * channel_sin[ch],
                    time_s: match self.config.firing_time {
                        FiringTime::PerFiring => block_time_s + self.channel_offset_s[ch],
                        FiringTime::PerPacket => packet_time_s,
                    },
                    azimuth_deg: azimuth_deg as f32,
                };
                if !dual {
                    let raw = a.distance.get();
                    self.emit(&firing, raw, a.reflectivity, 1, 1, &mut staged, &mut counts);
                    continue;
                }
                // First block of a pair: last return; second: strongest
                // (or second-strongest when the strongest is the last).
                let (d_last, i_last) = (a.distance.get(), a.reflectivity);
                let (d_strong, i_strong) = (b.distance.get(), b.reflectivity);
                counts.zero_distance += u64::from(d_last == 0) + u64::from(d_strong == 0);
                if d_last != 0 && (d_last, i_last) == (d_strong, i_strong) {
                    // One echo reported twice: one point.
                    counts.merged_duplicates += 1;
                    self.emit(&firing, d_last, i_last, 1, 1, &mut staged, &mut counts);
                    continue;
                }
                let both = d_last != 0 && d_strong != 0;
                let n = if both { 2 } else { 1 };
                // Return numbers by range, nearer = 1 (ties: strongest first).
                let (last_number, strong_number) = match (both, d_last >= d_strong) {
                    (true, true) => (2, 1),
                    (true, false) => (1, 2),
                    (false, _) => (1, 1),
                };
                if d_last != 0 {
                    if returns != ReturnSelection::Strongest {
                        self.emit(
                            &firing,
                            d_last,
                            i_last,
                            last_number,
                            n,
                            &mut staged,
                            &mut counts,
                        );
                    } else {
                        counts.unselected += 1;
                    }
                }
                if d_strong != 0 {
                    if returns != ReturnSelection::Last {
                        self.emit(
                            &firing,
                            d_strong,
                            i_strong,
                            strong_number,
                            n,
                            &mut staged,
                            &mut counts,
                        );
                    } else {
                        counts.unselected += 1;
                    }
                }
            }
        }
        let written = staged.written;
        out.truncate(start + written);
        Ok(counts)
    }

    /// Appends one return of a firing, unless its range is outside the limits.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn emit(
        &self,
        firing: &Firing<'_>,
        raw: u16,
        reflectivity: u8,
        return_number: u8,
        number_of_returns: u8,
        out: &mut PacketPoints<'_>,
        counts: &mut DecodeCounts,
    ) {
        let laser = firing.laser;
        let range =
            f64::from(raw) * self.calibration.distance_resolution_m + laser.distance_offset_m;
        if range < self.config.min_range_m || range > self.config.max_range_m {
            counts.out_of_range += 1;
            return;
        }
        let xy = range * laser.cos_elevation - laser.vertical_offset_m * laser.sin_elevation;
        let z = range * laser.sin_elevation + laser.vertical_offset_m * laser.cos_elevation;
        let ho = laser.horizontal_offset_m;
        out.push(SensorPoint {
            x: (xy * firing.cos_a + ho * firing.sin_a) as f32,
            y: (-xy * firing.sin_a + ho * firing.cos_a) as f32,
            z: z as f32,
            time_s: firing.time_s,
            intensity: reflectivity,
            ring: laser.ring,
            azimuth_deg: firing.azimuth_deg,
            range_m: range as f32,
            return_number,
            number_of_returns,
        });
        counts.points += 1;
    }

    /// The time from `packet` to `next`, µs, if `next` follows closely
    /// enough (0.5–1.5 packet periods, same mode) to extend its rotation.
    fn follows(&self, packet: &DataPacket, next: &DataPacket, dual: bool) -> Option<f64> {
        let period_us = self.model.timing().packet_period_us(dual);
        let mut dt = f64::from(next.timestamp_us()) - f64::from(packet.timestamp_us());
        if dt < -US_PER_HOUR / 2.0 {
            dt += US_PER_HOUR; // top-of-hour wrap
        }
        (dt > 0.5 * period_us && dt < 1.5 * period_us && Decoder::is_dual(next) == dual)
            .then_some(dt)
    }
}

/// Clockwise step from one azimuth to the next, centidegrees in [0, 36000).
#[inline]
fn step_cdeg(from: u16, to: u16) -> u16 {
    ((u32::from(to) + 36_000 - u32::from(from)) % 36_000) as u16
}

/// The rotor's turn over a packet: a line through the block azimuths.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rotation {
    /// Azimuth of block 0 on the line, centidegrees (unwrapped).
    start_cdeg: f64,
    /// Turn per block period, centidegrees.
    step_cdeg: f64,
    /// Some step is far from the typical one: use block azimuths as read.
    gap: bool,
}

impl Rotation {
    fn at(&self, position: f64) -> f64 {
        self.start_cdeg + self.step_cdeg * position
    }
}

/// Fits the rotation to unwrapped block azimuths (at least one) at their
/// positions along the packet (block periods).
fn fit_rotation(positions: &[f64], azimuths: &[f64]) -> Rotation {
    let n = azimuths.len();
    if n < 2 {
        return Rotation {
            start_cdeg: azimuths.first().copied().unwrap_or(0.0),
            step_cdeg: 0.0,
            gap: false,
        };
    }
    let mut steps = [0.0f64; MAX_FIT_POINTS];
    let steps = &mut steps[..n - 1];
    for (i, s) in steps.iter_mut().enumerate() {
        *s = (azimuths[i + 1] - azimuths[i]) / (positions[i + 1] - positions[i]);
    }
    let mut sorted = [0.0f64; MAX_FIT_POINTS];
    let sorted = &mut sorted[..n - 1];
    sorted.copy_from_slice(steps);
    let len = sorted.len();
    let mid = len / 2;
    let (below, upper, _) = sorted.select_nth_unstable_by(mid, f64::total_cmp);
    let upper = *upper;
    let median = if len % 2 == 1 {
        upper
    } else {
        // The lower middle is the largest of the elements below.
        let lower = below.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        0.5 * (lower + upper)
    };
    let tolerance = (0.25 * median).max(3.0);
    let (mut sum, mut count) = (0.0, 0usize);
    for &s in steps.iter() {
        if (s - median).abs() <= tolerance {
            sum += s;
            count += 1;
        }
    }
    let mean_step = if count > 0 {
        sum / count as f64
    } else {
        median
    };
    if count < steps.len() {
        return Rotation {
            start_cdeg: azimuths[0] - mean_step * positions[0],
            step_cdeg: mean_step,
            gap: true,
        };
    }
    // Least squares a + b·x.
    let nf = n as f64;
    let mean_k = positions.iter().sum::<f64>() / nf;
    let mean_a = azimuths.iter().sum::<f64>() / nf;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (&x, &a) in positions.iter().zip(azimuths) {
        let dk = x - mean_k;
        sxy += dk * (a - mean_a);
        sxx += dk * dk;
    }
    let slope = sxy / sxx;
    Rotation {
        start_cdeg: mean_a - slope * mean_k,
        step_cdeg: slope,
        gap: false,
    }
}

/// Most returns of one packet: 12 blocks of 32 single returns, or 6 pairs
/// of blocks of 32 firings with two returns each.
const PACKET_POINTS: usize = BLOCKS_PER_PACKET * CHANNELS_PER_BLOCK;

/// The returns of one packet, written in place into the batch's columns:
/// each column grows by room for a whole packet once, the returns go into
/// that room (one store per column, no growth check per point), and
/// [`PointBatch::truncate`] then cuts the columns to the returns written.
struct PacketPoints<'b> {
    x: &'b mut [f32; PACKET_POINTS],
    y: &'b mut [f32; PACKET_POINTS],
    z: &'b mut [f32; PACKET_POINTS],
    time_s: &'b mut [f64; PACKET_POINTS],
    intensity: &'b mut [u8; PACKET_POINTS],
    ring: &'b mut [u16; PACKET_POINTS],
    azimuth_deg: &'b mut [f32; PACKET_POINTS],
    range_m: &'b mut [f32; PACKET_POINTS],
    return_number: &'b mut [u8; PACKET_POINTS],
    number_of_returns: &'b mut [u8; PACKET_POINTS],
    written: usize,
}

/// Room for a packet's returns at the end of a column.
fn packet_room<T: Clone>(
    column: &mut Vec<T>,
    start: usize,
    fill: T,
) -> Option<&mut [T; PACKET_POINTS]> {
    column.resize(start + PACKET_POINTS, fill);
    column.get_mut(start..)?.first_chunk_mut()
}

impl<'b> PacketPoints<'b> {
    /// Room at the end of `batch` (whose length is `start`).
    fn new(batch: &'b mut PointBatch, start: usize) -> Option<PacketPoints<'b>> {
        // Filled with patterns that are not one repeated byte where it
        // matters: loops of vector stores rather than byte-counted memsets.
        Some(PacketPoints {
            x: packet_room(&mut batch.x, start, f32::NAN)?,
            y: packet_room(&mut batch.y, start, f32::NAN)?,
            z: packet_room(&mut batch.z, start, f32::NAN)?,
            time_s: packet_room(&mut batch.time_s, start, f64::NAN)?,
            intensity: packet_room(&mut batch.intensity, start, 0)?,
            ring: packet_room(&mut batch.ring, start, 0)?,
            azimuth_deg: packet_room(&mut batch.azimuth_deg, start, f32::NAN)?,
            range_m: packet_room(&mut batch.range_m, start, f32::NAN)?,
            return_number: packet_room(&mut batch.return_number, start, 0)?,
            number_of_returns: packet_room(&mut batch.number_of_returns, start, 0)?,
            written: 0,
        })
    }

    #[inline(always)]
    fn push(&mut self, p: SensorPoint) {
        let i = self.written;
        if i >= PACKET_POINTS {
            return; // a packet has no more returns than that
        }
        self.x[i] = p.x;
        self.y[i] = p.y;
        self.z[i] = p.z;
        self.time_s[i] = p.time_s;
        self.intensity[i] = p.intensity;
        self.ring[i] = p.ring;
        self.azimuth_deg[i] = p.azimuth_deg;
        self.range_m[i] = p.range_m;
        self.return_number[i] = p.return_number;
        self.number_of_returns[i] = p.number_of_returns;
        self.written += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_decoded_into_one_batch_are_the_packets_decoded_alone() {
        // Dual and single packets with returns missing here and there, so
        // that each leaves part of its room unused.
        use crate::encode::{DataPacketBuilder, FiringRecord};
        use crate::model::ReturnMode;
        let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
        let mut packets = Vec::new();
        for (p, mode) in [ReturnMode::Dual, ReturnMode::Strongest, ReturnMode::Dual]
            .into_iter()
            .enumerate()
        {
            let mut b = DataPacketBuilder::new(Model::Vlp16, mode);
            for block in 0..12 {
                let az = (p * 480 + block / 2 * 40) as u16;
                b.set_block_azimuth(
                    block,
                    if mode == ReturnMode::Dual {
                        az
                    } else {
                        az + (block % 2 * 20) as u16
                    },
                );
                for ch in 0..32 {
                    let d = ((block * 7 + ch * 3 + p) % 5) as u16 * 1000;
                    b.set_record(
                        block,
                        ch,
                        FiringRecord {
                            distance: d,
                            reflectivity: ch as u8,
                        },
                    );
                }
            }
            b.set_timestamp_us(1_000 + 1_327 * p as u32);
            packets.push(b.to_bytes());
        }
        let views: Vec<&DataPacket> = packets
            .iter()
            .map(|b| DataPacket::from_bytes(b).unwrap())
            .collect();
        let mut together = PointBatch::default();
        let mut alone = PointBatch::default();
        for i in 0..views.len() {
            decoder
                .decode_in_context(&views, i, 0.0, &mut together)
                .unwrap();
            let mut one = PointBatch::default();
            let counts = decoder.decode_in_context(&views, i, 0.0, &mut one).unwrap();
            assert_eq!(counts.points as usize, one.len());
            assert!(!one.is_empty() && one.len() < PACKET_POINTS);
            assert!(one.time_s.iter().all(|t| t.is_finite()));
            alone.extend_from(&one);
        }
        assert_eq!(together, alone);
    }

    #[test]
    fn steps_wrap_at_36000() {
        assert_eq!(step_cdeg(35_990, 20), 30);
        assert_eq!(step_cdeg(100, 140), 40);
    }

    #[test]
    fn rotation_fit_recovers_a_rounded_line() {
        let exact: Vec<f64> = (0..13).map(|k| 1234.567 + 39.81 * k as f64).collect();
        let rounded: Vec<f64> = exact.iter().map(|a| a.round()).collect();
        let x: Vec<f64> = (0..13).map(|k| k as f64).collect();
        let r = fit_rotation(&x, &rounded);
        assert!(!r.gap);
        assert!((r.step_cdeg - 39.81).abs() < 0.05, "{r:?}");
        for k in 0..13 {
            assert!((r.at(k as f64) - exact[k]).abs() < 0.35);
        }
    }

    #[test]
    fn rotation_fit_flags_a_field_of_view_gap() {
        let mut az: Vec<f64> = (0..12).map(|k| 40.0 * k as f64).collect();
        for a in az.iter_mut().skip(6) {
            *a += 9_000.0; // the sensor skipped a quarter turn
        }
        let x: Vec<f64> = (0..12).map(|k| k as f64).collect();
        let r = fit_rotation(&x, &az);
        assert!(r.gap);
        assert_eq!(r.step_cdeg, 40.0);
    }
}

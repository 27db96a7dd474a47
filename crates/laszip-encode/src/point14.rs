//! The POINT14 item, version 3: a LAS 1.4 point format 6 record (30 bytes)
//! coded in nine layers, with one set of models per scanner channel.

use crate::arith::{ArithmeticEncoder, SymbolModel};
use crate::integer::{IntegerCompressor16, IntegerCompressor32};

/// Bytes of a point format 6 record.
pub(crate) const POINT14_LEN: usize = 30;

/// GPS time multipliers coded directly, up to this.
const GPS_MULTI: i32 = 500;
/// Negative GPS time multipliers coded directly, down to this.
const GPS_MULTI_MINUS: i32 = -10;
/// The GPS time symbol for "a new sequence starts (full 64 bits)".
const GPS_MULTI_CODE_FULL: i32 = GPS_MULTI - GPS_MULTI_MINUS + 1;
/// Symbols of the GPS time multiplier model.
const GPS_MULTI_TOTAL: u32 = (GPS_MULTI - GPS_MULTI_MINUS + 5) as u32;

/// The return-map context (6 values) by number of returns and return number.
const NUMBER_RETURN_MAP_6CTX: [[u8; 16]; 16] = [
    [0, 1, 2, 3, 4, 5, 3, 4, 4, 5, 5, 5, 5, 5, 5, 5],
    [1, 0, 1, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3],
    [2, 1, 2, 4, 4, 4, 4, 4, 4, 4, 4, 3, 3, 3, 3, 3],
    [3, 3, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4],
    [4, 3, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4],
    [5, 3, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4],
    [3, 3, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4],
    [4, 3, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4],
    [4, 3, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4],
    [5, 3, 4, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4],
    [5, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4],
    [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 4, 4, 4],
    [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 4, 4],
    [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 4],
    [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5],
    [5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5],
];

/// The return-level context (8 values) by number of returns and return number.
const NUMBER_RETURN_LEVEL_8CT: [[u8; 16]; 16] = [
    [0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7, 7, 7, 7],
    [1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7, 7, 7],
    [2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7, 7],
    [3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7],
    [4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7],
    [5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7],
    [6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7],
    [7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7],
    [7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7],
    [7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6],
    [7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5],
    [7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4],
    [7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3],
    [7, 7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2],
    [7, 7, 7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1],
    [7, 7, 7, 7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0],
];

/// A point format 6 record, unpacked.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Point14 {
    pub(crate) x: i32,
    pub(crate) y: i32,
    pub(crate) z: i32,
    pub(crate) intensity: u16,
    /// Byte 14: return number (bits 0–3), number of returns (bits 4–7).
    pub(crate) returns: u8,
    /// Byte 15: classification flags (0–3), scanner channel (4–5), scan
    /// direction (6), edge of flight line (7).
    pub(crate) flags: u8,
    pub(crate) classification: u8,
    pub(crate) user_data: u8,
    pub(crate) scan_angle: i16,
    pub(crate) point_source: u16,
    /// The GPS time's IEEE 754 bits.
    pub(crate) gps_time: i64,
    /// Whether the GPS time changed from the point before (same channel).
    pub(crate) gps_time_changed: bool,
}

impl Point14 {
    /// Unpacks the spec's little-endian layout.
    #[inline]
    pub(crate) fn unpack(r: &[u8; POINT14_LEN]) -> Point14 {
        Point14 {
            x: i32::from_le_bytes([r[0], r[1], r[2], r[3]]),
            y: i32::from_le_bytes([r[4], r[5], r[6], r[7]]),
            z: i32::from_le_bytes([r[8], r[9], r[10], r[11]]),
            intensity: u16::from_le_bytes([r[12], r[13]]),
            returns: r[14],
            flags: r[15],
            classification: r[16],
            user_data: r[17],
            scan_angle: i16::from_le_bytes([r[18], r[19]]),
            point_source: u16::from_le_bytes([r[20], r[21]]),
            gps_time: i64::from_le_bytes([r[22], r[23], r[24], r[25], r[26], r[27], r[28], r[29]]),
            gps_time_changed: false,
        }
    }

    #[inline]
    fn return_number(&self) -> u8 {
        self.returns & 0x0F
    }

    #[inline]
    fn number_of_returns(&self) -> u8 {
        self.returns >> 4
    }

    #[inline]
    pub(crate) fn scanner_channel(&self) -> usize {
        usize::from((self.flags >> 4) & 3)
    }

    /// Classification flags, scan direction (bit 4) and edge (bit 5).
    #[inline]
    fn coded_flags(&self) -> u8 {
        (self.flags & 0x0F) | ((self.flags >> 2) & 0x30)
    }

    /// Single (3) / first (1) / last (2) / intermediate (0) return, plus 4
    /// when the GPS time changed: the context of the next point's change mask.
    #[inline]
    fn return_context(&self) -> usize {
        let r = self.return_number();
        usize::from(r == 1)
            + 2 * usize::from(r >= self.number_of_returns())
            + 4 * usize::from(self.gps_time_changed)
    }
}

/// LASzip's streaming median of the last five values (an approximation:
/// the insertion keeps a sorted window that drifts up or down).
#[derive(Debug, Clone, Copy)]
struct Median5 {
    values: [i32; 5],
    high: bool,
}

impl Default for Median5 {
    fn default() -> Median5 {
        Median5 {
            values: [0; 5],
            high: true,
        }
    }
}

impl Median5 {
    #[inline]
    fn get(&self) -> i32 {
        self.values[2]
    }

    #[inline]
    fn add(&mut self, v: i32) {
        let s = &mut self.values;
        if self.high {
            if v < s[2] {
                s[4] = s[3];
                s[3] = s[2];
                if v < s[0] {
                    s[2] = s[1];
                    s[1] = s[0];
                    s[0] = v;
                } else if v < s[1] {
                    s[2] = s[1];
                    s[1] = v;
                } else {
                    s[2] = v;
                }
            } else {
                if v < s[3] {
                    s[4] = s[3];
                    s[3] = v;
                } else {
                    s[4] = v;
                }
                self.high = false;
            }
        } else if s[2] < v {
            s[0] = s[1];
            s[1] = s[2];
            if s[4] < v {
                s[2] = s[3];
                s[3] = s[4];
                s[4] = v;
            } else if s[3] < v {
                s[2] = s[3];
                s[3] = v;
            } else {
                s[2] = v;
            }
        } else {
            if s[1] < v {
                s[0] = s[1];
                s[1] = v;
            } else {
                s[0] = v;
            }
            self.high = true;
        }
    }
}

/// The GPS time sequences of one channel: up to four interleaved
/// sequences, each with its last time and last difference.
#[derive(Debug, Clone, Copy, Default)]
struct GpsSequences {
    last: usize,
    next: usize,
    times: [i64; 4],
    diffs: [i32; 4],
    extreme_counter: [i32; 4],
}

/// Everything one scanner channel's points are coded with.
#[derive(Debug, Clone)]
struct ChannelContext {
    unused: bool,
    changed_values: Vec<SymbolModel<128>>,
    scanner_channel: SymbolModel<4>,
    number_of_returns: Vec<SymbolModel<16>>,
    return_number: Vec<SymbolModel<16>>,
    return_number_gps_same: SymbolModel<16>,
    classification: Vec<SymbolModel<256>>,
    flags: Vec<SymbolModel<64>>,
    user_data: Vec<SymbolModel<256>>,
    gps_multi: SymbolModel<1024>,
    gps_no_diff: SymbolModel<8>,
    dx: IntegerCompressor32,
    dy: IntegerCompressor32,
    z: IntegerCompressor32,
    intensity: IntegerCompressor16,
    scan_angle: IntegerCompressor16,
    point_source: IntegerCompressor16,
    gps_time: IntegerCompressor32,
    gps: GpsSequences,
    last_intensity: [u16; 8],
    /// By return map context and GPS time change (12 used; 16 for masking).
    x_median: [Median5; 16],
    y_median: [Median5; 16],
    last_z: [i32; 8],
}

fn models<const N: usize>(n: usize, symbols: u32) -> Vec<SymbolModel<N>> {
    (0..n).map(|_| SymbolModel::new(symbols)).collect()
}

impl ChannelContext {
    fn new() -> ChannelContext {
        ChannelContext {
            unused: true,
            changed_values: models(8, 128),
            scanner_channel: SymbolModel::new(3),
            number_of_returns: models(16, 16),
            return_number: models(16, 16),
            return_number_gps_same: SymbolModel::new(13),
            classification: models(64, 256),
            flags: models(64, 64),
            user_data: models(64, 256),
            gps_multi: SymbolModel::new(GPS_MULTI_TOTAL),
            gps_no_diff: SymbolModel::new(5),
            dx: IntegerCompressor32::new(2),
            dy: IntegerCompressor32::new(22),
            z: IntegerCompressor32::new(20),
            intensity: IntegerCompressor16::new(4),
            scan_angle: IntegerCompressor16::new(2),
            point_source: IntegerCompressor16::new(1),
            gps_time: IntegerCompressor32::new(9),
            gps: GpsSequences::default(),
            last_intensity: [0; 8],
            x_median: [Median5::default(); 16],
            y_median: [Median5::default(); 16],
            last_z: [0; 8],
        }
    }

    /// Fresh models (those of the layers `changes` leaves out stay as
    /// they are: nothing is coded with them), the running state seeded
    /// from `last`.
    fn start_from(&mut self, last: &Point14, changes: Point14Changes) {
        fn reset<const N: usize>(models: &mut [SymbolModel<N>]) {
            models.iter_mut().for_each(SymbolModel::reset);
        }
        reset(&mut self.changed_values);
        self.scanner_channel.reset();
        reset(&mut self.number_of_returns);
        reset(&mut self.return_number);
        self.return_number_gps_same.reset();
        if changes.classification {
            reset(&mut self.classification);
        }
        if changes.flags {
            reset(&mut self.flags);
        }
        if changes.user_data {
            reset(&mut self.user_data);
        }
        self.gps_multi.reset();
        self.gps_no_diff.reset();
        self.dx.reset();
        self.dy.reset();
        self.z.reset();
        if changes.intensity {
            self.intensity.reset();
        }
        self.scan_angle.reset();
        self.point_source.reset();
        self.gps_time.reset();
        self.gps = GpsSequences::default();
        self.gps.times[0] = last.gps_time;
        self.last_intensity = [last.intensity; 8];
        self.x_median = [Median5::default(); 16];
        self.y_median = [Median5::default(); 16];
        self.last_z = [last.z; 8];
        self.unused = false;
    }
}

/// The contexts of the four scanner channels, each made when a chunk first
/// codes a point in its channel: most chunks use one channel, and a context
/// is ~0.9 MB of models whose making and first touch cost more than coding
/// a thousand points.
#[derive(Debug, Default)]
struct ChannelContexts {
    slots: [Option<Box<ChannelContext>>; 4],
}

impl ChannelContexts {
    /// The context of `channel` (masked to 0..4), made if it was not yet.
    #[inline]
    fn get(&mut self, channel: usize) -> &mut ChannelContext {
        self.slots[channel & 3].get_or_insert_with(|| Box::new(ChannelContext::new()))
    }

    /// Whether `channel`'s context codes points in this chunk.
    #[inline]
    fn in_use(&self, channel: usize) -> bool {
        self.slots[channel & 3].as_ref().is_some_and(|c| !c.unused)
    }

    /// At a chunk's start: no context is in use.
    fn mark_unused(&mut self) {
        for context in self.slots.iter_mut().flatten() {
            context.unused = true;
        }
    }
}

/// The layers of the POINT14 item, in chunk order.
#[derive(Debug)]
pub(crate) struct Point14Layers {
    pub(crate) channel_returns_xy: ArithmeticEncoder,
    pub(crate) z: ArithmeticEncoder,
    pub(crate) classification: ArithmeticEncoder,
    pub(crate) flags: ArithmeticEncoder,
    pub(crate) intensity: ArithmeticEncoder,
    pub(crate) scan_angle: ArithmeticEncoder,
    pub(crate) user_data: ArithmeticEncoder,
    pub(crate) point_source: ArithmeticEncoder,
    pub(crate) gps_time: ArithmeticEncoder,
}

/// Which optional layers carry information (a field that never changes in
/// a chunk is left out: the decoder repeats the first point's value).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Point14Changes {
    pub(crate) classification: bool,
    pub(crate) flags: bool,
    pub(crate) intensity: bool,
    pub(crate) scan_angle: bool,
    pub(crate) user_data: bool,
    pub(crate) point_source: bool,
    pub(crate) gps_time: bool,
}

/// The POINT14 v3 coder of one chunk.
#[derive(Debug)]
pub(crate) struct Point14Encoder {
    pub(crate) layers: Point14Layers,
    pub(crate) changes: Point14Changes,
    /// The channel of the last point.
    current: usize,
    /// The context handed to the items after POINT14 for the last point.
    item_context: usize,
    contexts: ChannelContexts,
    /// The last point of each channel.
    last: [Point14; 4],
}

impl Point14Encoder {
    pub(crate) fn new() -> Point14Encoder {
        let layer = ArithmeticEncoder::new;
        Point14Encoder {
            layers: Point14Layers {
                channel_returns_xy: layer(),
                z: layer(),
                classification: layer(),
                flags: layer(),
                intensity: layer(),
                scan_angle: layer(),
                user_data: layer(),
                point_source: layer(),
                gps_time: layer(),
            },
            changes: Point14Changes::default(),
            current: 0,
            item_context: 0,
            contexts: ChannelContexts::default(),
            last: [Point14::default(); 4],
        }
    }

    /// Starts a chunk with its first point (stored raw by the caller).
    /// `changes` says which of classification, flags, intensity and user
    /// data change in the chunk; the others are found while coding.
    pub(crate) fn start(&mut self, first: &Point14, changes: Point14Changes) {
        let l = &mut self.layers;
        for layer in [
            &mut l.channel_returns_xy,
            &mut l.z,
            &mut l.classification,
            &mut l.flags,
            &mut l.intensity,
            &mut l.scan_angle,
            &mut l.user_data,
            &mut l.point_source,
            &mut l.gps_time,
        ] {
            layer.reset();
        }
        self.changes = Point14Changes {
            scan_angle: false,
            point_source: false,
            gps_time: false,
            ..changes
        };
        self.contexts.mark_unused();
        self.current = first.scanner_channel();
        self.item_context = self.current;
        self.contexts
            .get(self.current)
            .start_from(first, self.changes);
        self.last[self.current] = *first;
    }

    /// The context the items after POINT14 code the last point in: its
    /// channel for the first point of a chunk and when the channel just
    /// changed, else 0 (version 3 passes the channel on only when it
    /// changes — LASzip's behaviour, which the decoders mirror).
    #[inline]
    pub(crate) fn item_context(&self) -> usize {
        self.item_context
    }

    /// Codes the next point of the chunk.
    #[inline]
    pub(crate) fn encode(&mut self, point: &Point14) {
        let previous = self.current;
        let lpr = self.last[previous].return_context();
        let channel = point.scanner_channel();
        let channel_changed = channel != previous;
        let last_index = if channel_changed && self.contexts.in_use(channel) {
            channel
        } else {
            previous
        };
        let last = &self.last[last_index];

        let changed_values = (u32::from(channel_changed) << 6) | change_mask(last, point);
        let point_source_changed = changed_values & (1 << 5) != 0;
        let gps_time_changed = changed_values & (1 << 4) != 0;
        let scan_angle_changed = changed_values & (1 << 3) != 0;
        let xy = &mut self.layers.channel_returns_xy;
        xy.encode_symbol(
            &mut self.contexts.get(previous).changed_values[lpr],
            changed_values,
        );

        if channel_changed {
            let diff = channel as i32 - previous as i32;
            let symbol = if diff > 0 { diff - 1 } else { diff + 3 };
            xy.encode_symbol(
                &mut self.contexts.get(previous).scanner_channel,
                symbol as u32,
            );
            if !self.contexts.in_use(channel) {
                let seed = self.last[previous];
                self.contexts.get(channel).start_from(&seed, self.changes);
                self.last[channel] = seed;
            }
            self.current = channel;
            self.item_context = channel;
        } else {
            self.item_context = 0;
        }
        // From here on the last point is that of the current channel.
        let ctx = self.contexts.get(self.current);
        let last = &mut self.last[self.current & 3];

        let traits = ctx.code_returns_and_xy(xy, last, point, changed_values);
        let l = traits.level();
        let cpr = traits.cpr();
        ctx.z.compress(
            &mut self.layers.z,
            ctx.last_z[l],
            point.z,
            u32::from(traits.z_context),
        );
        ctx.last_z[l] = point.z;

        if self.changes.classification {
            let ccc = (usize::from(last.classification & 0x1F) << 1) + usize::from(cpr == 3);
            self.layers.classification.encode_symbol(
                &mut ctx.classification[ccc],
                u32::from(point.classification),
            );
        }
        if self.changes.flags {
            self.layers.flags.encode_symbol(
                &mut ctx.flags[usize::from(last.coded_flags())],
                u32::from(point.coded_flags()),
            );
        }
        if self.changes.intensity {
            let index = ((cpr << 1) | u32::from(gps_time_changed)) as usize & 7;
            ctx.intensity.compress(
                &mut self.layers.intensity,
                i32::from(ctx.last_intensity[index]),
                i32::from(point.intensity),
                cpr,
            );
            ctx.last_intensity[index] = point.intensity;
        }
        if scan_angle_changed {
            self.changes.scan_angle = true;
            ctx.scan_angle.compress(
                &mut self.layers.scan_angle,
                i32::from(last.scan_angle),
                i32::from(point.scan_angle),
                u32::from(gps_time_changed),
            );
        }
        if self.changes.user_data {
            self.layers.user_data.encode_symbol(
                &mut ctx.user_data[usize::from(last.user_data / 4)],
                u32::from(point.user_data),
            );
        }
        if point_source_changed {
            self.changes.point_source = true;
            ctx.point_source.compress(
                &mut self.layers.point_source,
                i32::from(last.point_source),
                i32::from(point.point_source),
                0,
            );
        }
        *last = *point;
        last.gps_time_changed = gps_time_changed;
        if gps_time_changed {
            self.changes.gps_time = true;
            encode_gps_time(ctx, &mut self.layers.gps_time, point.gps_time);
        }
    }
}

/// What the XY layer's pass finds out about a point that the later
/// layers' contexts need.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PointTraits {
    /// The Z context: single return, plus the mean bit length of the X and
    /// Y correctors (even, capped at 18).
    z_context: u8,
    /// Bits 0–2: return level (Z's last value index); 3–4: the return
    /// context `cpr` (first ×2 + last); 5: GPS time changed; 6: scan angle
    /// changed; 7: point source changed.
    bits: u8,
}

impl PointTraits {
    const GPS_TIME_CHANGED: u8 = 1 << 5;
    const SCAN_ANGLE_CHANGED: u8 = 1 << 6;
    const POINT_SOURCE_CHANGED: u8 = 1 << 7;

    #[inline]
    fn level(self) -> usize {
        usize::from(self.bits & 7)
    }

    #[inline]
    fn cpr(self) -> u32 {
        u32::from((self.bits >> 3) & 3)
    }

    #[inline]
    fn gps_time_changed(self) -> bool {
        self.bits & Self::GPS_TIME_CHANGED != 0
    }
}

/// The change mask of `point` against the point before in its channel,
/// bits 0–5: return number (1: +1, 2: −1, 3: other), number of returns,
/// scan angle, GPS time, point source (bit 6, the channel, is the
/// caller's).
#[inline(always)]
fn change_mask(last: &Point14, point: &Point14) -> u32 {
    let (last_n, last_r) = (last.number_of_returns(), last.return_number());
    let (n, r) = (point.number_of_returns(), point.return_number());
    let mut mask = (u32::from(last.point_source != point.point_source) << 5)
        | (u32::from(last.gps_time != point.gps_time) << 4)
        | (u32::from(last.scan_angle != point.scan_angle) << 3)
        | (u32::from(n != last_n) << 2);
    if r != last_r {
        mask |= if r == (last_r + 1) % 16 {
            1
        } else if r == (last_r + 15) % 16 {
            2
        } else {
            3
        };
    }
    mask
}

impl ChannelContext {
    /// Codes, after the change mask `changed_values`, the returns that
    /// changed and X and Y of `point` (the channel's last point `last`),
    /// and says what the later layers' contexts need of it.
    #[inline(always)]
    fn code_returns_and_xy(
        &mut self,
        xy: &mut ArithmeticEncoder,
        last: &Point14,
        point: &Point14,
        changed_values: u32,
    ) -> PointTraits {
        let (last_n, last_r) = (last.number_of_returns(), last.return_number());
        let (n, r) = (point.number_of_returns(), point.return_number());
        let gps_time_changed = changed_values & (1 << 4) != 0;
        if changed_values & (1 << 2) != 0 {
            xy.encode_symbol(
                &mut self.number_of_returns[usize::from(last_n)],
                u32::from(n),
            );
        }
        if changed_values & 3 == 3 {
            if gps_time_changed {
                xy.encode_symbol(&mut self.return_number[usize::from(last_r)], u32::from(r));
            } else {
                let diff = i32::from(r) - i32::from(last_r);
                let symbol = if diff > 1 { diff - 2 } else { diff + 14 };
                xy.encode_symbol(&mut self.return_number_gps_same, symbol as u32);
            }
        }
        let m = usize::from(NUMBER_RETURN_MAP_6CTX[usize::from(n)][usize::from(r)]);
        let l = NUMBER_RETURN_LEVEL_8CT[usize::from(n)][usize::from(r)] & 7;
        let cpr = 2 * u8::from(r == 1) + u8::from(r >= n);
        let single = u32::from(n == 1);
        let median_index = ((m << 1) | usize::from(gps_time_changed)) & 15;

        let dx = point.x.wrapping_sub(last.x);
        self.dx
            .compress(xy, self.x_median[median_index].get(), dx, single);
        self.x_median[median_index].add(dx);
        let k = self.dx.k();
        let dy = point.y.wrapping_sub(last.y);
        let context = single + if k < 20 { k & !1 } else { 20 };
        self.dy
            .compress(xy, self.y_median[median_index].get(), dy, context);
        self.y_median[median_index].add(dy);
        let k = (self.dx.k() + self.dy.k()) / 2;
        let z_context = single + if k < 18 { k & !1 } else { 18 };
        PointTraits {
            z_context: z_context as u8,
            // Bits 3–5 of the mask are scan angle, GPS time and point
            // source changed: bits 6, 5 and 7 here.
            bits: l
                | (cpr << 3)
                | (u8::from(gps_time_changed) << 5)
                | (u8::from(changed_values & (1 << 3) != 0) << 6)
                | (u8::from(changed_values & (1 << 5) != 0) << 7),
        }
    }
}

/// The point format 6 part of each whole record of `records`.
#[inline]
fn point_records(records: &[u8], record_len: usize) -> impl Iterator<Item = &[u8; POINT14_LEN]> {
    records
        .chunks_exact(record_len)
        .filter_map(|r| r.first_chunk::<POINT14_LEN>())
}

impl Point14Encoder {
    /// Codes the points of `records` (whole records of `record_len` bytes,
    /// each starting with a point format 6 record), all in the channel of
    /// the chunk's first point: the same streams as [`Self::encode`] point
    /// after point, written layer after layer. Every layer is a stream of
    /// its own with models of its own, so the order across layers does not
    /// matter; within each, one coder lives in registers for the whole
    /// chunk. `traits` is scratch space (one entry per point).
    pub(crate) fn encode_one_channel(
        &mut self,
        records: &[u8],
        record_len: usize,
        traits: &mut Vec<PointTraits>,
    ) {
        let channel = self.current & 3;
        let first = self.last[channel];
        let ctx = self.contexts.get(channel);
        let layers = &mut self.layers;
        traits.clear();

        // Layer 1: the change mask, returns, X and Y.
        let mut xy = layers.channel_returns_xy.take();
        let mut last = first;
        let mut any = PointTraits::default().bits;
        for r in point_records(records, record_len) {
            let point = Point14::unpack(r);
            let lpr = last.return_context();
            let changed_values = change_mask(&last, &point);
            xy.encode_symbol(&mut ctx.changed_values[lpr & 7], changed_values);
            let t = ctx.code_returns_and_xy(&mut xy, &last, &point, changed_values);
            any |= t.bits;
            traits.push(t);
            last = point;
            last.gps_time_changed = t.gps_time_changed();
        }
        layers.channel_returns_xy = xy;
        if !traits.is_empty() {
            // What `encode` leaves behind after a point in the same channel.
            self.item_context = 0;
        }
        let last_point = last;
        let points = || point_records(records, record_len).zip(traits.iter().copied());

        // Layer 2: Z.
        let mut coder = layers.z.take();
        for (r, t) in points() {
            let z = i32::from_le_bytes([r[8], r[9], r[10], r[11]]);
            let l = t.level();
            ctx.z
                .compress(&mut coder, ctx.last_z[l], z, u32::from(t.z_context));
            ctx.last_z[l] = z;
        }
        layers.z = coder;

        // Layers 3 and 4: classification and flags, against the point before.
        if self.changes.classification {
            let mut coder = layers.classification.take();
            let mut last = first.classification;
            for (r, t) in points() {
                let ccc = (usize::from(last & 0x1F) << 1) + usize::from(t.cpr() == 3);
                coder.encode_symbol(&mut ctx.classification[ccc & 63], u32::from(r[16]));
                last = r[16];
            }
            layers.classification = coder;
        }
        if self.changes.flags {
            let mut coder = layers.flags.take();
            let mut last = first.coded_flags();
            for r in point_records(records, record_len) {
                let flags = (r[15] & 0x0F) | ((r[15] >> 2) & 0x30);
                coder.encode_symbol(&mut ctx.flags[usize::from(last) & 63], u32::from(flags));
                last = flags;
            }
            layers.flags = coder;
        }

        // Layer 5: intensity, by return context and GPS time change.
        if self.changes.intensity {
            let mut coder = layers.intensity.take();
            for (r, t) in points() {
                let intensity = u16::from_le_bytes([r[12], r[13]]);
                let cpr = t.cpr();
                let index = ((cpr << 1) | u32::from(t.gps_time_changed())) as usize & 7;
                ctx.intensity.compress(
                    &mut coder,
                    i32::from(ctx.last_intensity[index]),
                    i32::from(intensity),
                    cpr,
                );
                ctx.last_intensity[index] = intensity;
            }
            layers.intensity = coder;
        }

        // Layer 6: the scan angle, where it changed.
        if any & PointTraits::SCAN_ANGLE_CHANGED != 0 {
            self.changes.scan_angle = true;
            let mut coder = layers.scan_angle.take();
            let mut last = first.scan_angle;
            for (r, t) in points() {
                let angle = i16::from_le_bytes([r[18], r[19]]);
                if t.bits & PointTraits::SCAN_ANGLE_CHANGED != 0 {
                    ctx.scan_angle.compress(
                        &mut coder,
                        i32::from(last),
                        i32::from(angle),
                        u32::from(t.gps_time_changed()),
                    );
                }
                last = angle;
            }
            layers.scan_angle = coder;
        }

        // Layer 7: user data, by the last value's quarter.
        if self.changes.user_data {
            let mut coder = layers.user_data.take();
            let mut last = first.user_data;
            for r in point_records(records, record_len) {
                coder.encode_symbol(&mut ctx.user_data[usize::from(last / 4)], u32::from(r[17]));
                last = r[17];
            }
            layers.user_data = coder;
        }

        // Layer 8: the point source ID, where it changed.
        if any & PointTraits::POINT_SOURCE_CHANGED != 0 {
            self.changes.point_source = true;
            let mut coder = layers.point_source.take();
            let mut last = first.point_source;
            for (r, t) in points() {
                let source = u16::from_le_bytes([r[20], r[21]]);
                if t.bits & PointTraits::POINT_SOURCE_CHANGED != 0 {
                    ctx.point_source
                        .compress(&mut coder, i32::from(last), i32::from(source), 0);
                }
                last = source;
            }
            layers.point_source = coder;
        }

        // Layer 9: the GPS time, where it changed.
        if any & PointTraits::GPS_TIME_CHANGED != 0 {
            self.changes.gps_time = true;
            let mut coder = layers.gps_time.take();
            for (r, t) in points() {
                if t.gps_time_changed() {
                    let time = i64::from_le_bytes([
                        r[22], r[23], r[24], r[25], r[26], r[27], r[28], r[29],
                    ]);
                    encode_gps_time(ctx, &mut coder, time);
                }
            }
            layers.gps_time = coder;
        }
        self.last[channel] = last_point;
    }
}

/// Whether `v` fits 32 bits, as the sequences' difference.
#[inline]
fn as_i32(v: i64) -> Option<i32> {
    i32::try_from(v).ok()
}

/// LASzip's rounding of the multiplier.
#[inline]
fn quantize(v: f32) -> i32 {
    if v >= 0.0 {
        (v + 0.5) as i32
    } else {
        (v - 0.5) as i32
    }
}

/// Codes a changed GPS time (its IEEE bits as an integer) against the
/// channel's sequences.
#[inline(always)]
fn encode_gps_time(ctx: &mut ChannelContext, layer: &mut ArithmeticEncoder, time: i64) {
    // At most one switch to another sequence, then the time is coded.
    loop {
        let seq = &mut ctx.gps;
        let last = seq.last;
        let diff64 = time.wrapping_sub(seq.times[last]);
        if seq.diffs[last] == 0 {
            if let Some(diff) = as_i32(diff64) {
                layer.encode_symbol(&mut ctx.gps_no_diff, 0);
                ctx.gps_time.compress(layer, 0, diff, 0);
                seq.diffs[last] = diff;
                seq.extreme_counter[last] = 0;
            } else if let Some(i) = other_sequence(seq, time) {
                layer.encode_symbol(&mut ctx.gps_no_diff, (i + 1) as u32);
                seq.last = (last + i) & 3;
                continue;
            } else {
                layer.encode_symbol(&mut ctx.gps_no_diff, 1);
                start_sequence(ctx, layer, time);
            }
        } else if let Some(diff) = as_i32(diff64) {
            let last_diff = seq.diffs[last];
            let multi = quantize(diff as f32 / last_diff as f32);
            let (symbol, prediction, context, extreme) = if multi == 1 {
                (1, last_diff, 1, None)
            } else if multi > 0 {
                if multi < GPS_MULTI {
                    let context = if multi < 10 { 2 } else { 3 };
                    (multi, multi.wrapping_mul(last_diff), context, None)
                } else {
                    (GPS_MULTI, GPS_MULTI.wrapping_mul(last_diff), 4, Some(()))
                }
            } else if multi < 0 {
                if multi > GPS_MULTI_MINUS {
                    (GPS_MULTI - multi, multi.wrapping_mul(last_diff), 5, None)
                } else {
                    (
                        GPS_MULTI - GPS_MULTI_MINUS,
                        GPS_MULTI_MINUS.wrapping_mul(last_diff),
                        6,
                        Some(()),
                    )
                }
            } else {
                (0, 0, 7, Some(()))
            };
            layer.encode_symbol(&mut ctx.gps_multi, symbol as u32);
            ctx.gps_time.compress(layer, prediction, diff, context);
            if multi == 1 {
                seq.extreme_counter[last] = 0;
            } else if extreme.is_some() {
                seq.extreme_counter[last] += 1;
                if seq.extreme_counter[last] > 3 {
                    seq.diffs[last] = diff;
                    seq.extreme_counter[last] = 0;
                }
            }
        } else if let Some(i) = other_sequence(seq, time) {
            layer.encode_symbol(&mut ctx.gps_multi, (GPS_MULTI_CODE_FULL + i as i32) as u32);
            seq.last = (last + i) & 3;
            continue;
        } else {
            layer.encode_symbol(&mut ctx.gps_multi, GPS_MULTI_CODE_FULL as u32);
            start_sequence(ctx, layer, time);
        }
        let seq = &mut ctx.gps;
        seq.times[seq.last] = time;
        return;
    }
}

/// The first of the other three sequences `time` is within 32 bits of, as
/// an offset 1..=3 from the current one.
fn other_sequence(seq: &GpsSequences, time: i64) -> Option<usize> {
    (1..4).find(|i| as_i32(time.wrapping_sub(seq.times[(seq.last + i) & 3])).is_some())
}

/// Codes `time` in full (high half predicted from the current sequence,
/// low half raw) as the start of the next sequence.
fn start_sequence(ctx: &mut ChannelContext, layer: &mut ArithmeticEncoder, time: i64) {
    let seq = &mut ctx.gps;
    let high = (seq.times[seq.last] >> 32) as i32;
    ctx.gps_time.compress(layer, high, (time >> 32) as i32, 8);
    layer.write_int(time as u32);
    seq.next = (seq.next + 1) & 3;
    seq.last = seq.next;
    seq.diffs[seq.last] = 0;
    seq.extreme_counter[seq.last] = 0;
}

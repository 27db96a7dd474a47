//! The BYTE14 item, version 3: the extra bytes of a LAS 1.4 record, each
//! byte its own layer, coded as the difference to the same byte of the last
//! point, with one set of models per scanner channel.

use crate::arith::{ArithmeticEncoder, SymbolModel};

/// Everything one extra byte is coded with.
#[derive(Debug)]
pub(crate) struct ByteLane {
    /// The byte's layer.
    pub(crate) layer: ArithmeticEncoder,
    /// Whether the byte changes in the chunk (else its layer is left out).
    pub(crate) changed: bool,
    /// Models by channel.
    models: [SymbolModel<256>; 4],
    /// The last value by channel.
    last: [u8; 4],
}

/// The BYTE14 v3 coder of one chunk.
#[derive(Debug)]
pub(crate) struct Byte14Encoder {
    /// One lane per extra byte, in record order.
    pub(crate) lanes: Vec<ByteLane>,
    /// Indices of the lanes that change in the chunk.
    active: Vec<usize>,
    unused: [bool; 4],
    last_channel: usize,
    /// Scratch: the chunk's runs of points in one channel (channel, points).
    runs: Vec<(usize, usize)>,
}

impl Byte14Encoder {
    /// A coder of `count` extra bytes.
    pub(crate) fn new(count: usize) -> Byte14Encoder {
        Byte14Encoder {
            lanes: (0..count)
                .map(|_| ByteLane {
                    layer: ArithmeticEncoder::new(),
                    changed: false,
                    models: std::array::from_fn(|_| SymbolModel::new(256)),
                    last: [0; 4],
                })
                .collect(),
            active: Vec::with_capacity(count),
            unused: [true; 4],
            last_channel: 0,
            runs: Vec::new(),
        }
    }

    /// Starts a chunk with the first point's bytes, coded in `channel`;
    /// `changed(i)` says whether byte `i` ever differs from `first[i]`.
    pub(crate) fn start(&mut self, first: &[u8], channel: usize, changed: impl Fn(usize) -> bool) {
        let channel = channel & 3;
        self.active.clear();
        for (i, (lane, &byte)) in self.lanes.iter_mut().zip(first).enumerate() {
            lane.layer.reset();
            lane.changed = changed(i);
            if lane.changed {
                lane.models[channel].reset();
                self.active.push(i);
            }
            lane.last[channel] = byte;
        }
        self.unused = [true; 4];
        self.unused[channel] = false;
        self.last_channel = channel;
    }

    /// Codes the bytes of `records` (whole records of `record_len` bytes,
    /// the extra bytes after the first [`crate::POINT14_RECORD_LEN`]), the
    /// `i`-th in channel `channels[i]`, the context POINT14 handed on.
    ///
    /// Lane by lane: each byte's layer is its own stream with its own
    /// models, so coding one lane over the whole chunk, then the next,
    /// writes the same streams as coding point by point, with one coder's
    /// state in registers at a time.
    pub(crate) fn encode_lanes(&mut self, records: &[u8], record_len: usize, channels: &[u8]) {
        // The runs of points in one channel: (channel, points).
        self.runs.clear();
        let mut rest = channels;
        while let Some(&first) = rest.first() {
            let channel = usize::from(first) & 3;
            let run = rest
                .iter()
                .position(|&c| usize::from(c) & 3 != channel)
                .unwrap_or(rest.len());
            self.runs.push((channel, run));
            rest = rest.get(run..).unwrap_or_default();
        }
        let start_channel = self.last_channel;
        let start_unused = self.unused;
        for &i in &self.active {
            let lane = &mut self.lanes[i];
            let mut coder = lane.layer.take();
            let mut last_channel = start_channel;
            let mut unused = start_unused;
            let mut last = lane.last;
            // Index of byte `i` of the next point's extra bytes.
            let mut at = crate::POINT14_RECORD_LEN + i;
            for &(channel, points) in &self.runs {
                // The run's first point switches channel.
                let mut last_index = last_channel;
                if channel != last_channel {
                    if unused[channel] {
                        lane.models[channel].reset();
                        last[channel] = last[last_index];
                        unused[channel] = false;
                        // Version 3 keeps coding against the previous
                        // channel's bytes when it returns to a channel
                        // already seen (LASzip's own behaviour, which the
                        // decoder mirrors).
                        last_index = channel;
                    }
                    last_channel = channel;
                }
                let end = (at + points * record_len).min(records.len());
                let model = &mut lane.models[channel];
                if let Some(&byte) = records.get(at) {
                    let diff = byte.wrapping_sub(last[last_index]);
                    last[last_index] = byte;
                    coder.encode_symbol(model, u32::from(diff));
                    at += record_len;
                }
                // The others code against the point before, in this channel.
                let mut previous = last[channel];
                while at < end {
                    let byte = records[at];
                    coder.encode_symbol(model, u32::from(byte.wrapping_sub(previous)));
                    previous = byte;
                    at += record_len;
                }
                last[channel] = previous;
            }
            lane.layer = coder;
            lane.last = last;
        }
    }
}

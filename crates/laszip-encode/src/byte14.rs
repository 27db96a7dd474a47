//! The BYTE14 item, version 3: the extra bytes of a LAS 1.4 record, each
//! byte its own layer, coded as the difference to the same byte of the last
//! point, with one set of models per scanner channel.

use crate::arith::{ArithmeticEncoder, SymbolModel};

/// The BYTE14 v3 coder of one chunk.
#[derive(Debug)]
pub(crate) struct Byte14Encoder {
    /// One layer per extra byte.
    pub(crate) layers: Vec<ArithmeticEncoder>,
    /// Whether byte `i` changes in the chunk (else its layer is left out).
    pub(crate) changed: Vec<bool>,
    /// Models by channel, then byte.
    models: [Vec<SymbolModel>; 4],
    unused: [bool; 4],
    /// The last bytes by channel.
    last: [Vec<u8>; 4],
    last_channel: usize,
}

impl Byte14Encoder {
    /// A coder of `count` extra bytes.
    pub(crate) fn new(count: usize) -> Byte14Encoder {
        Byte14Encoder {
            layers: (0..count).map(|_| ArithmeticEncoder::new()).collect(),
            changed: vec![false; count],
            models: std::array::from_fn(|_| (0..count).map(|_| SymbolModel::new(256)).collect()),
            unused: [true; 4],
            last: std::array::from_fn(|_| vec![0; count]),
            last_channel: 0,
        }
    }

    /// Starts a chunk with the first point's bytes, coded in `channel`;
    /// `changed[i]` says whether byte `i` ever differs from `first[i]`.
    pub(crate) fn start(&mut self, first: &[u8], channel: usize, changed: &[bool]) {
        self.layers.iter_mut().for_each(ArithmeticEncoder::reset);
        self.changed.copy_from_slice(changed);
        self.unused = [true; 4];
        self.start_channel(channel);
        self.last[channel].copy_from_slice(first);
        self.last_channel = channel;
    }

    fn start_channel(&mut self, channel: usize) {
        self.models[channel]
            .iter_mut()
            .for_each(SymbolModel::invalidate);
        self.unused[channel] = false;
    }

    /// Codes the next point's bytes in `channel`, the context POINT14
    /// hands on.
    #[inline]
    pub(crate) fn encode(&mut self, bytes: &[u8], channel: usize) {
        let mut last_index = self.last_channel;
        if channel != self.last_channel {
            if self.unused[channel] {
                self.start_channel(channel);
                let mut seeded = std::mem::take(&mut self.last[channel]);
                seeded.copy_from_slice(&self.last[last_index]);
                self.last[channel] = seeded;
                // Version 3 keeps coding against the previous channel's
                // bytes when it returns to a channel already seen (LASzip's
                // own behaviour, which the decoder mirrors).
                last_index = channel;
            }
            self.last_channel = channel;
        }
        let last = &mut self.last[last_index];
        let models = &mut self.models[channel];
        for (i, (&byte, last)) in bytes.iter().zip(last.iter_mut()).enumerate() {
            if self.changed[i] {
                let diff = byte.wrapping_sub(*last);
                self.layers[i].encode_symbol(&mut models[i], u32::from(diff));
                *last = byte;
            }
        }
    }
}

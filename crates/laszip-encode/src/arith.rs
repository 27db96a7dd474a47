//! The LASzip range coder (after Amir Said's FastAC: 32-bit interval,
//! periodic model updates) writing straight into a reusable byte vector, and
//! its adaptive symbol and bit models.
//!
//! The decoder side (the `laz` crate, LASzip) defines the arithmetic: the
//! model update schedule, the 15-bit (symbols) and 13-bit (bits)
//! probability precision, the carry and renormalisation rules and the
//! bytes `done` appends, all reproduced here exactly so that the streams
//! decode bit for bit.

/// Renormalise when the interval length falls below this.
const AC_MIN_LENGTH: u32 = 0x0100_0000;
/// Interval length at the start of a stream.
const AC_MAX_LENGTH: u32 = u32::MAX;
/// Probability bits of a symbol model's cumulative distribution.
const DM_LENGTH_SHIFT: u32 = 15;
/// Halve a symbol model's counts above this total.
const DM_MAX_COUNT: u32 = 1 << DM_LENGTH_SHIFT;
/// Probability bits of a bit model.
const BM_LENGTH_SHIFT: u32 = 13;
/// Halve a bit model's counts above this total.
const BM_MAX_COUNT: u32 = 1 << BM_LENGTH_SHIFT;

/// An adaptive model of an alphabet of 2..=`N` symbols, `N` a power of
/// two: the tables are fixed arrays of `N` entries, so that a symbol
/// masked to `N - 1` indexes them without a bounds check.
///
/// Created in its initial state (every symbol counted once); the coders
/// [`SymbolModel::reset`] their models at the start of every chunk.
#[derive(Debug, Clone)]
#[repr(C)]
pub(crate) struct SymbolModel<const N: usize> {
    // The fields every coding step touches first, then the table: a step
    // reads one header line and (mostly) one line of entries.
    until_update: u32,
    last_symbol: u32,
    /// Symbols in the alphabet (≤ `N`).
    symbols: u32,
    total_count: u32,
    update_cycle: u32,
    /// By symbol: its cumulative distribution (scaled to
    /// `1 << DM_LENGTH_SHIFT`) beside its count since the last halving,
    /// so that `distribution[s]`, `distribution[s + 1]` and `count[s]`
    /// share a cache line.
    entries: [SymbolEntry; N],
}

/// One symbol of a [`SymbolModel`].
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
struct SymbolEntry {
    distribution: u32,
    count: u32,
}

impl<const N: usize> SymbolModel<N> {
    /// A model of `symbols` symbols in its initial state.
    pub(crate) fn new(symbols: u32) -> SymbolModel<N> {
        const { assert!(N.is_power_of_two() && N <= 2048) };
        debug_assert!(symbols >= 2 && symbols as usize <= N);
        let mut model = SymbolModel {
            until_update: 0,
            last_symbol: symbols - 1,
            symbols,
            total_count: 0,
            update_cycle: 0,
            entries: [SymbolEntry::default(); N],
        };
        model.reset();
        model
    }

    /// Back to the initial state: every symbol counted once.
    pub(crate) fn reset(&mut self) {
        let symbols = self.symbols;
        for entry in &mut self.entries[..symbols as usize] {
            entry.count = 1;
        }
        self.total_count = 0;
        self.update_cycle = symbols;
        self.update();
        self.update_cycle = (symbols + 6) >> 1;
        self.until_update = self.update_cycle;
    }

    #[cold]
    #[inline(never)]
    fn update(&mut self) {
        let n = self.symbols as usize;
        self.total_count += self.update_cycle;
        if self.total_count > DM_MAX_COUNT {
            self.total_count = 0;
            for entry in &mut self.entries[..n] {
                entry.count = (entry.count + 1) >> 1;
                self.total_count += entry.count;
            }
        }
        let scale = 0x8000_0000u32 / self.total_count;
        let mut sum = 0u32;
        for entry in &mut self.entries[..n] {
            entry.distribution = scale.wrapping_mul(sum) >> (31 - DM_LENGTH_SHIFT);
            sum += entry.count;
        }
        self.update_cycle = ((5 * self.update_cycle) >> 2).min((self.symbols + 6) << 3);
        self.until_update = self.update_cycle;
    }
}

/// An adaptive model of one bit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BitModel {
    bit_0_count: u32,
    bit_count: u32,
    bit_0_prob: u32,
    until_update: u32,
    update_cycle: u32,
}

impl Default for BitModel {
    fn default() -> BitModel {
        BitModel {
            bit_0_count: 1,
            bit_count: 2,
            bit_0_prob: 1 << (BM_LENGTH_SHIFT - 1),
            until_update: 4,
            update_cycle: 4,
        }
    }
}

impl BitModel {
    #[cold]
    #[inline(never)]
    fn update(&mut self) {
        self.bit_count += self.update_cycle;
        if self.bit_count > BM_MAX_COUNT {
            self.bit_count = (self.bit_count + 1) >> 1;
            self.bit_0_count = (self.bit_0_count + 1) >> 1;
            if self.bit_0_count == self.bit_count {
                self.bit_count += 1;
            }
        }
        let scale = 0x8000_0000u32 / self.bit_count;
        self.bit_0_prob = (self.bit_0_count * scale) >> (31 - BM_LENGTH_SHIFT);
        self.update_cycle = ((5 * self.update_cycle) >> 2).min(64);
        self.until_update = self.update_cycle;
    }
}

/// One arithmetic-coded layer: the interval and the bytes written so far.
///
/// The bytes go into a zero-filled buffer at a write position (`buffer`
/// only ever grows; `written` is the layer's length), and the buffer is
/// grown by value: nothing takes the coder's address, so a loop that owns
/// one (see [`ArithmeticEncoder::take`]) keeps all of it in registers.
#[derive(Debug)]
pub(crate) struct ArithmeticEncoder {
    buffer: Vec<u8>,
    written: usize,
    base: u32,
    length: u32,
}

impl ArithmeticEncoder {
    /// An empty layer.
    pub(crate) fn new() -> ArithmeticEncoder {
        ArithmeticEncoder {
            buffer: Vec::new(),
            written: 0,
            base: 0,
            length: AC_MAX_LENGTH,
        }
    }

    /// Starts a new stream, keeping the byte buffer's allocation.
    pub(crate) fn reset(&mut self) {
        self.written = 0;
        self.base = 0;
        self.length = AC_MAX_LENGTH;
    }

    /// Moves the layer out (leaving an empty one), so that a loop over a
    /// whole chunk holds its interval in registers; put it back after.
    pub(crate) fn take(&mut self) -> ArithmeticEncoder {
        std::mem::replace(self, ArithmeticEncoder::new())
    }

    /// The layer's bytes (complete after [`ArithmeticEncoder::done`]).
    pub(crate) fn bytes(&self) -> &[u8] {
        self.buffer.get(..self.written).unwrap_or_default()
    }

    /// Appends one byte.
    #[inline(always)]
    fn put(&mut self, byte: u8) {
        if self.written >= self.buffer.len() {
            self.buffer = grown(std::mem::take(&mut self.buffer));
        }
        if let Some(slot) = self.buffer.get_mut(self.written) {
            *slot = byte;
        }
        self.written += 1;
    }

    /// Adds the carry out of `base` into the bytes already written.
    #[inline(always)]
    fn carry(&mut self) {
        propagate_carry(self.buffer.get_mut(..self.written).unwrap_or_default());
    }

    /// Encodes `symbol` (< the model's symbol count) and adapts the model.
    #[inline(always)]
    pub(crate) fn encode_symbol<const N: usize>(
        &mut self,
        model: &mut SymbolModel<N>,
        symbol: u32,
    ) {
        debug_assert!(symbol < model.symbols);
        let s = symbol as usize & (N - 1);
        let base = self.base;
        let mut length = self.length;
        let x = if symbol == model.last_symbol {
            let x = model.entries[s].distribution * (length >> DM_LENGTH_SHIFT);
            length -= x;
            x
        } else {
            length >>= DM_LENGTH_SHIFT;
            let x = model.entries[s].distribution * length;
            // s < last_symbol < N: s + 1 is in the alphabet.
            length = model.entries[(s + 1) & (N - 1)].distribution * length - x;
            x
        };
        let new_base = base.wrapping_add(x);
        self.base = new_base;
        self.length = length;
        if new_base < base {
            self.carry();
        }
        if length < AC_MIN_LENGTH {
            self.renormalise();
        }
        model.entries[s].count += 1;
        model.until_update -= 1;
        if model.until_update == 0 {
            model.update();
        }
    }

    /// Encodes one bit (0 or 1) and adapts the model.
    #[inline(always)]
    pub(crate) fn encode_bit(&mut self, model: &mut BitModel, bit: u32) {
        let x = model.bit_0_prob * (self.length >> BM_LENGTH_SHIFT);
        if bit == 0 {
            self.length = x;
            model.bit_0_count += 1;
        } else {
            let init_base = self.base;
            self.base = self.base.wrapping_add(x);
            self.length -= x;
            if init_base > self.base {
                self.carry();
            }
        }
        if self.length < AC_MIN_LENGTH {
            self.renormalise();
        }
        model.until_update -= 1;
        if model.until_update == 0 {
            model.update();
        }
    }

    /// Writes the low `bits` (≤ 32) bits of `value` without a model.
    #[inline]
    pub(crate) fn write_bits(&mut self, mut bits: u32, mut value: u32) {
        debug_assert!(bits <= 32 && (bits == 32 || value < (1u32 << bits)));
        if bits > 19 {
            self.write_short(value & 0xFFFF);
            value >>= 16;
            bits -= 16;
        }
        self.write_raw(bits, value);
    }

    /// Writes a 32-bit value without a model (low half first).
    pub(crate) fn write_int(&mut self, value: u32) {
        self.write_short(value & 0xFFFF);
        self.write_short(value >> 16);
    }

    #[inline]
    fn write_short(&mut self, value: u32) {
        self.write_raw(16, value);
    }

    #[inline]
    fn write_raw(&mut self, bits: u32, value: u32) {
        let init_base = self.base;
        self.length >>= bits;
        self.base = self.base.wrapping_add(value.wrapping_mul(self.length));
        if init_base > self.base {
            self.carry();
        }
        if self.length < AC_MIN_LENGTH {
            self.renormalise();
        }
    }

    /// Ends the stream: the final interval bytes and the padding the
    /// decoder's 4-byte look-ahead reads.
    pub(crate) fn done(&mut self) {
        let init_base = self.base;
        let another_byte = if self.length > 2 * AC_MIN_LENGTH {
            self.base = self.base.wrapping_add(AC_MIN_LENGTH);
            self.length = AC_MIN_LENGTH >> 1;
            true
        } else {
            self.base = self.base.wrapping_add(AC_MIN_LENGTH >> 1);
            self.length = AC_MIN_LENGTH >> 9;
            false
        };
        if init_base > self.base {
            self.carry();
        }
        self.renormalise();
        self.put(0);
        self.put(0);
        if another_byte {
            self.put(0);
        }
    }

    #[inline]
    fn renormalise(&mut self) {
        loop {
            self.put((self.base >> 24) as u8);
            self.base <<= 8;
            self.length <<= 8;
            if self.length >= AC_MIN_LENGTH {
                break;
            }
        }
    }
}

/// Adds the carry out of `base` into the bytes already written.
#[cold]
#[inline(never)]
fn propagate_carry(bytes: &mut [u8]) {
    for byte in bytes.iter_mut().rev() {
        if *byte == 0xFF {
            *byte = 0;
        } else {
            *byte += 1;
            return;
        }
    }
}

/// `buffer` with twice the room (at least 4 KiB), zero-filled.
#[cold]
#[inline(never)]
fn grown(mut buffer: Vec<u8>) -> Vec<u8> {
    let len = (2 * buffer.len()).max(4096);
    buffer.resize(len, 0);
    buffer
}

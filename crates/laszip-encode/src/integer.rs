//! LASzip's integer compressor: a value coded as its corrector (real −
//! prediction) — first the corrector's bit length `k` in a per-context
//! model, then the corrector within its interval (one model per `k`, the
//! bits below the top 8 written raw).

use crate::arith::{ArithmeticEncoder, BitModel, SymbolModel};

/// Correctors of `k` bits above this are split: the top `BITS_HIGH` bits
/// modelled, the rest raw.
const BITS_HIGH: u32 = 8;

/// The integer compressor of one quantity (every LAS 1.4 field uses the
/// default range, i.e. correctors of `bits` bits); `K` is the capacity of
/// the models of `k` (≥ bits + 1, a power of two).
#[derive(Debug, Clone)]
pub(crate) struct IntegerCompressor<const K: usize> {
    /// Bit length of the last corrector (read by the next field's context).
    k: u32,
    corr_range: u32,
    corr_min: i32,
    corr_max: i32,
    /// Contexts in use (≤ [`MAX_CONTEXTS`]).
    contexts: usize,
    /// Model of `k`, one per context (the first `contexts` used); fixed
    /// arrays, so that a masked index needs no bounds check.
    k_models: Box<[SymbolModel<K>; MAX_CONTEXTS]>,
    /// Model of the corrector when `k` = 0 (the corrector is 0 or 1).
    corrector_0: BitModel,
    /// Model of the corrector for `k` = 1..=corr_bits (at index `k - 1`).
    correctors: Box<[SymbolModel<256>; 32]>,
}

/// `M` models made by `model`, on the heap (a fixed-size type, so that a
/// masked index needs no bounds check, built without a stack copy).
fn boxed_models<const N: usize, const M: usize>(
    model: impl FnMut(usize) -> SymbolModel<N>,
) -> Box<[SymbolModel<N>; M]> {
    let models: Box<[SymbolModel<N>]> = (0..M).map(model).collect();
    match models.try_into() {
        Ok(models) => models,
        Err(_) => unreachable!("exactly M models were collected"),
    }
}

/// Contexts of the integer compressor with the most (LAS 1.4 Y: 22).
const MAX_CONTEXTS: usize = 32;

/// The compressor of 32-bit quantities (coordinates, GPS time).
pub(crate) type IntegerCompressor32 = IntegerCompressor<64>;
/// The compressor of 16-bit quantities (intensity, scan angle, source ID).
pub(crate) type IntegerCompressor16 = IntegerCompressor<32>;

impl<const K: usize> IntegerCompressor<K> {
    /// Corrector bits: 32 for `K` = 64, 16 for `K` = 32.
    const BITS: u32 = if K == 64 { 32 } else { 16 };

    /// A compressor of [`Self::BITS`]-bit correctors in `contexts` contexts.
    pub(crate) fn new(contexts: u32) -> IntegerCompressor<K> {
        const { assert!(K == 32 || K == 64) };
        let bits = Self::BITS;
        let (corr_bits, corr_range, corr_min, corr_max) = if (1..32).contains(&bits) {
            let range = 1u32 << bits;
            let min = -((range / 2) as i32);
            (bits, range, min, min + (range - 1) as i32)
        } else {
            (32, 0, i32::MIN, i32::MAX)
        };
        IntegerCompressor {
            k: 0,
            corr_range,
            corr_min,
            corr_max,
            contexts: (contexts as usize).min(MAX_CONTEXTS),
            k_models: boxed_models(|_| SymbolModel::new(corr_bits + 1)),
            corrector_0: BitModel::default(),
            // Models beyond `corr_bits` are never coded with.
            correctors: boxed_models(|i| {
                SymbolModel::new(1 << (i as u32 + 1).min(corr_bits).min(BITS_HIGH))
            }),
        }
    }

    /// Back to the initial state, keeping the allocations.
    pub(crate) fn reset(&mut self) {
        self.k = 0;
        self.corrector_0 = BitModel::default();
        self.k_models[..self.contexts]
            .iter_mut()
            .for_each(SymbolModel::reset);
        self.correctors[..Self::BITS as usize]
            .iter_mut()
            .for_each(SymbolModel::reset);
    }

    /// Bit length of the last corrector.
    #[inline]
    pub(crate) fn k(&self) -> u32 {
        self.k
    }

    /// Codes `real` as its difference to `prediction`, in `context`.
    #[inline(always)]
    pub(crate) fn compress(
        &mut self,
        encoder: &mut ArithmeticEncoder,
        prediction: i32,
        real: i32,
        context: u32,
    ) {
        let mut c = real.wrapping_sub(prediction);
        // Fold into [corr_min, corr_max] (32-bit correctors need none).
        if Self::BITS < 32 {
            if c < self.corr_min {
                c = c.wrapping_add(self.corr_range as i32);
            } else if c > self.corr_max {
                c = c.wrapping_sub(self.corr_range as i32);
            }
        }
        // The tightest interval [-(2^k - 1), 2^k] holding c.
        let magnitude = if c <= 0 {
            c.wrapping_neg() as u32
        } else {
            (c - 1) as u32
        };
        let k = 32 - magnitude.leading_zeros();
        self.k = k;
        debug_assert!((context as usize) < self.contexts);
        encoder.encode_symbol(&mut self.k_models[context as usize & (MAX_CONTEXTS - 1)], k);
        if k == 0 {
            // c is 0 or 1.
            encoder.encode_bit(&mut self.corrector_0, c as u32);
        } else if k < 32 {
            // Into [0, 2^k - 1].
            let c = if c >= 0 {
                (c - 1) as u32
            } else {
                c.wrapping_add(((1u32 << k) - 1) as i32) as u32
            };
            let model = &mut self.correctors[(k - 1) as usize & 31];
            if k <= BITS_HIGH {
                encoder.encode_symbol(model, c);
            } else {
                let low_bits = k - BITS_HIGH;
                encoder.encode_symbol(model, c >> low_bits);
                encoder.write_bits(low_bits, c & ((1u32 << low_bits) - 1));
            }
        }
        // k = 32: c is i32::MIN, fully described by k.
    }
}

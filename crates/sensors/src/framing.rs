//! The resynchronising scan shared by the framers: [`seek_sync`] for the
//! binary ones (MIP, SBP), and [`Resync`] for the text-and-binary ones (NMEA,
//! NovAtel): find a start byte, ask the protocol what is there, and keep the
//! byte accounting of [`FramingStats`] (frames, bad checksums, skipped bytes,
//! a truncated tail) in one place.

use crate::stats::FramingStats;

/// What a protocol's parser finds at a start byte.
pub(crate) enum Candidate<F> {
    /// A valid frame of this many bytes.
    Frame(F, usize),
    /// A complete frame whose checksum does not match.
    BadChecksum,
    /// A frame that the input ends inside of.
    Incomplete,
    /// Not a frame at all (a stray start byte).
    NotAFrame,
}

/// A scan over a whole stream, one start byte at a time.
#[derive(Debug, Clone)]
pub(crate) struct Resync<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// Where the bytes not yet counted as skipped begin (end of the last frame).
    skip_start: usize,
    /// The first incomplete frame since the last frame, if any.
    tail_start: Option<usize>,
    stats: FramingStats,
    done: bool,
    /// Stop at the first incomplete frame (more bytes are coming).
    incremental: bool,
}

impl<'a> Resync<'a> {
    /// A scan from the start of `bytes`.
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Resync {
            bytes,
            pos: 0,
            skip_start: 0,
            tail_start: None,
            stats: FramingStats::default(),
            done: false,
            incremental: false,
        }
    }

    /// A scan of bytes that more will follow: it stops at the first
    /// incomplete frame (the tail), rather than looking for frames inside it.
    pub(crate) fn incremental(bytes: &'a [u8]) -> Self {
        Resync {
            incremental: true,
            ..Resync::new(bytes)
        }
    }

    /// Counts so far (final once [`Resync::next_frame`] returned `None`).
    pub(crate) fn stats(&self) -> FramingStats {
        self.stats
    }

    /// The next valid frame: from each start byte (`is_start`) on, `parse`
    /// is given the whole input, the position and the frames found so far;
    /// after anything but a frame the scan moves on by one byte. At the end
    /// the bytes after the last frame are counted as skipped, or as a
    /// truncated tail from the first incomplete frame on.
    pub(crate) fn next_frame<F>(
        &mut self,
        is_start: impl Fn(u8) -> bool,
        mut parse: impl FnMut(&'a [u8], usize, u64) -> Candidate<F>,
    ) -> Option<F> {
        while self.pos < self.bytes.len() {
            let Some(found) = self.bytes[self.pos..].iter().position(|&b| is_start(b)) else {
                self.pos = self.bytes.len();
                break;
            };
            self.pos += found;
            match parse(self.bytes, self.pos, self.stats.frames) {
                Candidate::Frame(frame, len) => {
                    self.tail_start = None;
                    self.stats.skipped_bytes += (self.pos - self.skip_start) as u64;
                    self.stats.frames += 1;
                    self.pos += len;
                    self.skip_start = self.pos;
                    return Some(frame);
                }
                Candidate::BadChecksum => {
                    self.stats.bad_checksums += 1;
                    self.pos += 1;
                }
                Candidate::Incomplete => {
                    self.tail_start.get_or_insert(self.pos);
                    if self.incremental {
                        self.pos = self.bytes.len();
                        break;
                    }
                    self.pos += 1;
                }
                Candidate::NotAFrame => self.pos += 1,
            }
        }
        if !self.done {
            self.done = true;
            let len = self.bytes.len();
            match self.tail_start {
                Some(t) if t >= self.skip_start => {
                    self.stats.skipped_bytes += (t - self.skip_start) as u64;
                    self.stats.truncated_tail_bytes += (len - t) as u64;
                }
                _ => self.stats.skipped_bytes += len.saturating_sub(self.skip_start) as u64,
            }
        }
        None
    }
}

/// Moves `pos` to the next `sync` byte of `data`, counting the bytes passed
/// over as skipped; `false` (with `pos` at the end) when there is none.
pub(crate) fn seek_sync(data: &[u8], pos: &mut usize, sync: u8, stats: &mut FramingStats) -> bool {
    match data
        .get(*pos..)
        .and_then(|rest| rest.iter().position(|&b| b == sync))
    {
        Some(k) => {
            stats.skipped_bytes += k as u64;
            *pos += k;
            true
        }
        None => {
            stats.skipped_bytes += data.len().saturating_sub(*pos) as u64;
            *pos = data.len();
            false
        }
    }
}

/// The reflected CRC-32 polynomial (NovAtel's CRC: init 0, no final xor).
const CRC32_POLY: u32 = 0xEDB8_8320;

/// `a·b` modulo the CRC-32 polynomial, in the reflected bit order (zlib's `multmodp`).
const fn crc32_mul(a: u32, mut b: u32) -> u32 {
    if a == 0 {
        return 0;
    }
    let mut m = 1u32 << 31;
    let mut p = 0;
    loop {
        if a & m != 0 {
            p ^= b;
            if a & (m - 1) == 0 {
                break;
            }
        }
        m >>= 1;
        b = if b & 1 != 0 {
            (b >> 1) ^ CRC32_POLY
        } else {
            b >> 1
        };
    }
    p
}

/// `x^(2^k)` modulo the CRC-32 polynomial, k = 0..32.
const CRC32_X2N: [u32; 32] = {
    let mut table = [0u32; 32];
    let mut p = 1u32 << 30;
    table[0] = p;
    let mut k = 1;
    while k < 32 {
        p = crc32_mul(p, p);
        table[k] = p;
        k += 1;
    }
    table
};

/// The CRC-32 register `crc` after `n` more zero bytes: `crc·x^(8n)`.
fn crc32_shift(crc: u32, n: usize) -> u32 {
    let mut n = n as u64;
    let mut k = 3;
    let mut x = 1u32 << 31;
    while n != 0 {
        if n & 1 != 0 {
            x = crc32_mul(CRC32_X2N[k & 31], x);
        }
        n >>= 1;
        k += 1;
    }
    crc32_mul(x, crc)
}

/// The CRC-16/XMODEM polynomial (SBP's: x^16 + x^12 + x^5 + 1, not reflected, init 0).
const CRC16_POLY: u32 = 0x1_1021;

/// `a·b` modulo the CRC-16/XMODEM polynomial (normal bit order).
const fn crc16_mul(a: u32, b: u32) -> u32 {
    let mut p = 0u32;
    let mut i = 0;
    while i < 16 {
        if (b >> i) & 1 != 0 {
            p ^= a << i;
        }
        i += 1;
    }
    let mut i = 31;
    while i >= 16 {
        if (p >> i) & 1 != 0 {
            p ^= CRC16_POLY << (i - 16);
        }
        i -= 1;
    }
    p
}

/// `x^(8·2^k)` modulo the CRC-16/XMODEM polynomial, k = 0..32.
const CRC16_X8N: [u32; 32] = {
    let mut table = [0u32; 32];
    let mut p = 1u32 << 8;
    let mut k = 0;
    while k < 32 {
        table[k] = p;
        p = crc16_mul(p, p);
        k += 1;
    }
    table
};

/// A CRC with a zero start and no final xor, so linear:
/// `crc(P‖S) = shift(crc(P), |S|) ⊕ crc(S)`.
pub(crate) trait LinearCrc {
    /// The register after one more byte.
    fn update(crc: u32, byte: u8) -> u32;
    /// The register after `n` more zero bytes.
    fn shift(crc: u32, n: usize) -> u32;
}

/// NovAtel's CRC-32 (reflected 0xEDB88320, init 0, no final xor).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct NovatelCrc32;

impl LinearCrc for NovatelCrc32 {
    fn update(crc: u32, byte: u8) -> u32 {
        (crc >> 8) ^ crate::novatel::CRC_TABLE[((crc ^ u32::from(byte)) & 0xFF) as usize]
    }
    fn shift(crc: u32, n: usize) -> u32 {
        crc32_shift(crc, n)
    }
}

/// SBP's CRC-16/XMODEM.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Xmodem16;

impl LinearCrc for Xmodem16 {
    fn update(crc: u32, byte: u8) -> u32 {
        let crc = crc as u16;
        u32::from((crc << 8) ^ crate::sbp::CRC_TABLE[usize::from(((crc >> 8) as u8) ^ byte)])
    }
    fn shift(crc: u32, n: usize) -> u32 {
        let mut n = n as u64;
        let mut k = 0;
        let mut x = 1u32;
        while n != 0 {
            if n & 1 != 0 {
                x = crc16_mul(x, CRC16_X8N[k & 31]);
            }
            n >>= 1;
            k += 1;
        }
        crc16_mul(x, crc)
    }
}

/// CRCs of segments of one input whose starts never decrease, each input
/// byte run through the CRC table once.
///
/// A candidate frame at every sync byte of noise (a dense `AA 44 12`)
/// declares a length of up to 64 KiB; checking each with its own CRC costs
/// the declared length per sync byte, quadratic in effect. Here the CRC of
/// `bytes[start..end]` comes from two prefix CRCs
/// (`crc(P‖S) = crc(P)·x^(8|S|) ⊕ crc(S)`, the CRC being linear with a zero
/// start), so a check costs O(log len) once the prefix has been computed,
/// and the prefix is kept only from the smallest start still to come.
#[derive(Debug, Clone, Default)]
pub(crate) struct SegmentCrc<C> {
    /// Input offset of `prefix[0]`.
    base: usize,
    /// `prefix[k]` is the CRC of `bytes[base..base + k]` (empty: nothing yet).
    prefix: Vec<u32>,
    /// Input bytes run through the CRC table so far.
    examined: u64,
    crc: std::marker::PhantomData<C>,
}

impl<C: LinearCrc> SegmentCrc<C> {
    /// The CRC of `bytes[start..end]` (`start <= end <= bytes.len()`); the
    /// same `bytes` on every call (a smaller `start` than before is only slower).
    pub(crate) fn crc(&mut self, bytes: &[u8], start: usize, end: usize) -> u32 {
        let computed_to = (self.base + self.prefix.len()).wrapping_sub(1);
        if self.prefix.is_empty() || start < self.base || start > computed_to {
            self.base = start;
            self.prefix.clear();
            self.prefix.push(0);
        } else if start - self.base >= 4096 && 2 * (start - self.base) >= self.prefix.len() {
            self.prefix.drain(..start - self.base);
            self.base = start;
        }
        let from = self.base + self.prefix.len() - 1;
        if end > from {
            let mut crc = self.prefix[self.prefix.len() - 1];
            self.prefix.reserve(end - from);
            for &b in &bytes[from..end] {
                crc = C::update(crc, b);
                self.prefix.push(crc);
            }
            self.examined += (end - from) as u64;
        }
        let head = self.prefix[start - self.base];
        let whole = self.prefix[end - self.base];
        whole ^ C::shift(head, end - start)
    }

    /// Input bytes run through the CRC table so far (each byte once while
    /// the starts do not decrease).
    pub(crate) fn examined(&self) -> u64 {
        self.examined
    }
}

#[cfg(test)]
mod tests {
    //! Framing is linear in the input on adversarial bytes: dense sync
    //! patterns of every protocol, counted in bytes examined (never in wall time).

    use super::*;

    /// `period` repeated to `len` bytes.
    fn dense(period: &[u8], len: usize) -> Vec<u8> {
        period.iter().copied().cycle().take(len).collect()
    }

    const MB: usize = 1 << 20;

    #[test]
    fn segment_crcs_equal_the_direct_crcs() {
        let mut state = 0x1234_5678_u64;
        let bytes: Vec<u8> = (0..20_000)
            .map(|_| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1);
                (state >> 56) as u8
            })
            .collect();
        let mut crc32 = SegmentCrc::<NovatelCrc32>::default();
        let mut crc16 = SegmentCrc::<Xmodem16>::default();
        let mut start = 0;
        for k in 0..2_000usize {
            start += (k * 7) % 13;
            let end = (start + (k * 7919) % 9_000).min(bytes.len());
            let got = crc32.crc(&bytes, start, end);
            assert_eq!(
                got,
                crate::novatel::crc32(&bytes[start..end]),
                "{start}..{end}"
            );
            let got = crc16.crc(&bytes, start, end);
            assert_eq!(
                got,
                u32::from(crate::sbp::crc16_xmodem(&bytes[start..end])),
                "{start}..{end}"
            );
        }
        assert!(crc32.examined() <= bytes.len() as u64);
        assert!(crc16.examined() <= bytes.len() as u64);
    }

    fn novatel_frames_and_work(bytes: &[u8]) -> (u64, u64) {
        let mut framer = crate::novatel::Framer::new(bytes);
        let frames = framer.by_ref().count() as u64;
        (frames, framer.bytes_examined())
    }

    #[test]
    fn novatel_framing_quadratic_on_dense_sync_bytes() {
        // Each `AA 44 12` declares a long header whose length field runs to
        // a CRC 43 kB away: checked one by one, 14 GB of CRC per MB.
        for period in [
            &[0xAA, 0x44, 0x12][..],
            &[0xAA, 0x44, 0x12, 0x1C],
            &[0xAA, 0x44, 0x13],
        ] {
            let bytes = dense(period, MB);
            let (frames, work) = novatel_frames_and_work(&bytes);
            assert_eq!(frames, 0);
            assert!(
                work <= 2 * MB as u64,
                "{period:02X?}: {work} bytes examined for {MB}"
            );
        }
        // ASCII: `#` then a long printable run that never closes.
        let mut ascii = dense(b"#", MB / 2);
        ascii.extend(dense(b"BESTPOSA,COM1,0,", MB / 2));
        let (_, work) = novatel_frames_and_work(&ascii);
        assert!(work <= 2 * MB as u64, "ASCII: {work}");
    }

    #[test]
    fn novatel_real_log_framed_around_dense_sync_bytes() {
        let real = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/sensors/novatel_bestpos_bestvel_psrdop2.bin"
        ))
        .unwrap();
        let (real_frames, _) = novatel_frames_and_work(&real);
        assert!(real_frames > 0);
        let mut bytes = real.clone();
        bytes.extend(dense(&[0xAA, 0x44, 0x12], 512 * 1024));
        bytes.extend(&real);
        let (frames, work) = novatel_frames_and_work(&bytes);
        // The pattern's candidates run into the second copy: none may hide a frame.
        assert_eq!(frames, 2 * real_frames);
        assert!(work <= 3 * bytes.len() as u64, "{work} for {}", bytes.len());
    }

    #[test]
    fn mip_framing_linear_on_dense_sync_bytes() {
        // `75 65 set FF`: every sync word declares the longest payload.
        for period in [&[0x75, 0x65, 0x80, 0xFF][..], &[0x75, 0x65], &[0x75]] {
            let bytes = dense(period, MB);
            let mut framer = crate::mip::MipFramer::new(&bytes);
            assert_eq!(framer.by_ref().count(), 0);
            // At most one checksum of the longest packet (259 bytes) per sync word.
            let bound = 259 * (MB / period.len().max(2)) as u64;
            assert!(
                framer.bytes_examined() <= bound,
                "{period:02X?}: {}",
                framer.bytes_examined()
            );
        }
    }

    #[test]
    fn sbp_framing_linear_on_dense_sync_bytes() {
        for period in [
            &[0x55][..],
            &[0x55, 0xFF],
            &[0x55, 0x02, 0x02, 0x00, 0x00, 0xFF],
        ] {
            let bytes = dense(period, MB);
            let mut framer = crate::sbp::SbpFramer::new(&bytes);
            assert_eq!(framer.by_ref().count(), 0);
            assert!(
                framer.bytes_examined() <= 2 * MB as u64,
                "{period:02X?}: {}",
                framer.bytes_examined()
            );
        }
    }

    #[test]
    fn nmea_framing_linear_on_dense_sync_bytes() {
        for period in [
            &b"$"[..],
            b"$G",
            b"$GPGGA,1*",
            b"!AIVDM,1,1,,A,",
            b"$GPGGA,120000.00,,,,,0,00,,,M,,M,,*00\r\n",
        ] {
            let bytes = dense(period, MB);
            let mut framer = crate::nmea::Framer::new(&bytes);
            let _ = framer.by_ref().count();
            assert!(
                framer.bytes_examined() <= 3 * MB as u64,
                "{period:?}: {}",
                framer.bytes_examined()
            );
        }
    }
}

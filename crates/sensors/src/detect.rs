//! Recognising a capture or log by its content, never by its file name.
//!
//! The order of the checks:
//! 1. Container magics at the start of the input: classic pcap (µs and ns,
//!    either byte order), pcapng (section header block), MCAP
//!    (`\x89MCAP0\r\n`), Ibeo IDC/LUX (magic word `AF FE C0 C2`).
//! 2. Device streams: each framer (MIP `75 65`, SBP `55`, NovAtel `AA 44 12`
//!    and `#`, NMEA `$`) runs over the first [`PROBE_BYTES`]; the format whose
//!    checksum-valid frames cover the largest share of the bytes wins, if it
//!    has at least [`MIN_FRAMES`] frames covering at least [`MIN_COVERAGE`] of
//!    the bytes the framer could judge (the probe less a frame cut at its
//!    end). Random bytes, and the wrong framer on a real log, fall far short.
//! 3. SBET: a non-empty whole number of 136-byte records whose first records
//!    are plausible ([`crate::sbet::looks_like`]).
//! 4. CSV trajectory: text whose first non-comment line is the documented
//!    header row ([`crate::csv::looks_like`]).
//!
//! [`detect_with_evidence`] also returns what each check saw, so that a
//! caller can say why nothing fitted.
//!
//! ```
//! use sensors::detect::{detect, Format};
//! let mut log = b"noise before the first frame".to_vec();
//! for _ in 0..5 {
//!     sensors::sbp::encode_frame(0x0102, 1, &[0; 11], &mut log).unwrap();
//! }
//! assert_eq!(detect(&log), Some(Format::Sbp));
//! assert_eq!(detect(&[0xD4, 0xC3, 0xB2, 0xA1, 2, 0, 4, 0]), Some(Format::Pcap));
//! assert_eq!(detect(b"hello, world"), None);
//! ```

use std::fmt;

use crate::{csv, mip, nmea, novatel, sbet, sbp};

/// Bytes at the start of the input that the device-stream framers judge.
pub const PROBE_BYTES: usize = 64 * 1024;

/// Fewest checksum-valid frames a device stream needs to be recognised.
pub const MIN_FRAMES: u64 = 3;

/// Least share (0–1) of the judged bytes that valid frames must cover.
pub const MIN_COVERAGE: f64 = 0.5;

/// Magic word at the start of every Ibeo message (big-endian `0xAFFEC0C2`).
pub const IBEO_MAGIC: [u8; 4] = [0xAF, 0xFE, 0xC0, 0xC2];

/// A format recognised by content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Format {
    /// Classic pcap capture (µs or ns timestamps, either byte order).
    Pcap,
    /// pcapng capture.
    Pcapng,
    /// MCAP recording (a `lidar-georef record` session or a ROS 2 bag).
    Mcap,
    /// LORD MicroStrain MIP binary stream.
    Mip,
    /// Swift Navigation SBP stream.
    Sbp,
    /// NovAtel OEM logs, binary and/or ASCII.
    Novatel,
    /// NMEA 0183 sentences.
    Nmea,
    /// Applanix SBET trajectory (136-byte records).
    Sbet,
    /// CSV trajectory with the documented header row.
    Csv,
    /// Ibeo IDC file or LUX message stream.
    IbeoIdc,
}

impl Format {
    /// Every format, in the order the checks try them.
    pub const ALL: [Format; 10] = [
        Format::Pcap,
        Format::Pcapng,
        Format::Mcap,
        Format::IbeoIdc,
        Format::Mip,
        Format::Sbp,
        Format::Novatel,
        Format::Nmea,
        Format::Sbet,
        Format::Csv,
    ];

    /// The device streams, judged by framing coverage.
    pub const DEVICE_STREAMS: [Format; 4] =
        [Format::Mip, Format::Sbp, Format::Novatel, Format::Nmea];

    /// Lower-case name, as `lidar-georef info` prints it (`pcap`, `mip`,
    /// `ibeo-idc`, …); the same as [`crate::LogSummary::format`] for logs.
    pub fn name(self) -> &'static str {
        match self {
            Format::Pcap => "pcap",
            Format::Pcapng => "pcapng",
            Format::Mcap => "mcap",
            Format::Mip => "mip",
            Format::Sbp => "sbp",
            Format::Novatel => "novatel",
            Format::Nmea => "nmea",
            Format::Sbet => "sbet",
            Format::Csv => "csv",
            Format::IbeoIdc => "ibeo-idc",
        }
    }

    /// Whether this is a container recognised by a magic number at the start.
    pub fn is_container(self) -> bool {
        matches!(
            self,
            Format::Pcap | Format::Pcapng | Format::Mcap | Format::IbeoIdc
        )
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What one device-stream framer found in the probed bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramerEvidence {
    /// The format whose framer ran.
    pub format: Format,
    /// Checksum-valid frames found.
    pub frames: u64,
    /// Candidate frames with a bad checksum.
    pub bad_checksums: u64,
    /// Bytes inside valid frames.
    pub covered_bytes: u64,
    /// Bytes the framer could judge: the probe less an incomplete frame at
    /// its end.
    pub judged_bytes: u64,
}

impl FramerEvidence {
    /// Share (0–1) of the judged bytes inside valid frames (0 when none judged).
    pub fn coverage(&self) -> f64 {
        if self.judged_bytes == 0 {
            0.0
        } else {
            self.covered_bytes as f64 / self.judged_bytes as f64
        }
    }

    /// Whether this evidence is enough to recognise the format.
    pub fn is_sufficient(&self) -> bool {
        self.frames >= MIN_FRAMES && self.coverage() >= MIN_COVERAGE
    }
}

/// The outcome of [`detect_with_evidence`]: the format, why, and what every
/// check saw.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// The format recognised, if any.
    pub format: Option<Format>,
    /// Why it was chosen, or why nothing fitted, in words.
    pub reason: String,
    /// Input length, bytes.
    pub input_bytes: u64,
    /// Bytes the device-stream framers judged (at most [`PROBE_BYTES`]);
    /// 0 when a container magic decided first.
    pub probed_bytes: u64,
    /// Each device-stream framer's counts (empty when a magic decided).
    pub framers: Vec<FramerEvidence>,
}

impl fmt::Display for Detection {
    /// The reason, followed by each framer's counts when the framers ran.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.reason)?;
        if !self.framers.is_empty() {
            write!(f, "; framers over the first {} bytes:", self.probed_bytes)?;
            for (i, e) in self.framers.iter().enumerate() {
                let sep = if i == 0 { " " } else { ", " };
                write!(
                    f,
                    "{sep}{} {} valid frame{} covering {:.1} %",
                    e.format,
                    e.frames,
                    if e.frames == 1 { "" } else { "s" },
                    e.coverage() * 100.0
                )?;
            }
        }
        Ok(())
    }
}

/// The format of `bytes`, recognised by content, or `None` when nothing
/// fits (see [`detect_with_evidence`] for why).
pub fn detect(bytes: &[u8]) -> Option<Format> {
    detect_with_evidence(bytes).format
}

/// The container whose magic number starts `bytes`, if any.
pub fn container_magic(bytes: &[u8]) -> Option<Format> {
    match bytes.get(..4) {
        Some(
            [0xD4, 0xC3, 0xB2, 0xA1]
            | [0xA1, 0xB2, 0xC3, 0xD4]
            | [0x4D, 0x3C, 0xB2, 0xA1]
            | [0xA1, 0xB2, 0x3C, 0x4D],
        ) => return Some(Format::Pcap),
        // pcapng section header block; the byte-order magic at offset 8 is
        // checked when present (a shorter file is a truncated pcapng).
        Some([0x0A, 0x0D, 0x0D, 0x0A]) => {
            return match bytes.get(8..12) {
                None | Some([0x1A, 0x2B, 0x3C, 0x4D]) | Some([0x4D, 0x3C, 0x2B, 0x1A]) => {
                    Some(Format::Pcapng)
                }
                Some(_) => None,
            };
        }
        Some(m) if m == IBEO_MAGIC => return Some(Format::IbeoIdc),
        _ => {}
    }
    (bytes.get(..8) == Some(&crate::mcap::MAGIC[..])).then_some(Format::Mcap)
}

/// Runs one device-stream framer over `head`.
fn frame_evidence(format: Format, head: &[u8]) -> FramerEvidence {
    let mut covered = 0u64;
    let stats = match format {
        Format::Mip => {
            let mut f = mip::MipFramer::new(head);
            covered = f.by_ref().map(|p| p.as_bytes().len() as u64).sum();
            f.stats()
        }
        Format::Sbp => {
            let mut f = sbp::SbpFramer::new(head);
            covered = f.by_ref().map(|p| p.as_bytes().len() as u64).sum();
            f.stats()
        }
        Format::Novatel => {
            let mut f = novatel::Framer::new(head);
            covered = f.by_ref().map(|m| m.raw.len() as u64).sum();
            f.stats()
        }
        Format::Nmea => {
            let mut f = nmea::Framer::new(head);
            covered = f.by_ref().map(|s| s.raw.len() as u64).sum();
            f.stats()
        }
        _ => crate::FramingStats::default(),
    };
    FramerEvidence {
        format,
        frames: stats.frames,
        bad_checksums: stats.bad_checksums,
        covered_bytes: covered,
        judged_bytes: (head.len() as u64).saturating_sub(stats.truncated_tail_bytes),
    }
}

/// Recognises `bytes` and tells what every check saw.
///
/// ```
/// use sensors::detect::detect_with_evidence;
/// let d = detect_with_evidence(&[0x42; 1000]);
/// assert_eq!(d.format, None);
/// assert_eq!(d.framers.len(), 4);
/// assert!(d.to_string().contains("sbp 0 valid frames"));
/// ```
pub fn detect_with_evidence(bytes: &[u8]) -> Detection {
    let input_bytes = bytes.len() as u64;
    if bytes.is_empty() {
        return Detection {
            format: None,
            reason: "the input is empty".into(),
            input_bytes,
            probed_bytes: 0,
            framers: Vec::new(),
        };
    }
    if let Some(format) = container_magic(bytes) {
        return Detection {
            format: Some(format),
            reason: format!(
                "{format} magic {:02x?} at the start",
                &bytes[..bytes.len().min(4)]
            ),
            input_bytes,
            probed_bytes: 0,
            framers: Vec::new(),
        };
    }

    let head = &bytes[..bytes.len().min(PROBE_BYTES)];
    let framers: Vec<FramerEvidence> = Format::DEVICE_STREAMS
        .iter()
        .map(|&f| frame_evidence(f, head))
        .collect();
    let best =
        framers
            .iter()
            .filter(|e| e.is_sufficient())
            .fold(None::<&FramerEvidence>, |best, e| match best {
                Some(b) if b.coverage() >= e.coverage() => Some(b),
                _ => Some(e),
            });
    let probed_bytes = head.len() as u64;
    if let Some(e) = best {
        return Detection {
            format: Some(e.format),
            reason: format!(
                "{}: {} valid frames cover {:.1} % of the first {} bytes",
                e.format,
                e.frames,
                e.coverage() * 100.0,
                probed_bytes
            ),
            input_bytes,
            probed_bytes,
            framers,
        };
    }

    let (format, reason) = if sbet::looks_like(bytes) {
        (
            Some(Format::Sbet),
            format!(
                "sbet: {} plausible 136-byte records",
                bytes.len() / sbet::RECORD_LEN
            ),
        )
    } else if csv::looks_like(bytes) {
        (
            Some(Format::Csv),
            "csv: the first non-comment line is the trajectory header row".to_owned(),
        )
    } else {
        let sbet_note = if bytes.len().is_multiple_of(sbet::RECORD_LEN) {
            "records implausible"
        } else {
            "size not a multiple of 136"
        };
        (
            None,
            format!(
                "no pcap, pcapng, MCAP or Ibeo magic (first bytes {:02x?}); \
                 no device stream with at least {MIN_FRAMES} valid frames covering \
                 {:.0} % of the bytes; not an SBET ({sbet_note}); no CSV trajectory header",
                &bytes[..bytes.len().min(8)],
                MIN_COVERAGE * 100.0
            ),
        )
    };
    Detection {
        format,
        reason,
        input_bytes,
        probed_bytes,
        framers,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_pcap_magic_is_a_pcap() {
        for m in [
            [0xD4, 0xC3, 0xB2, 0xA1],
            [0xA1, 0xB2, 0xC3, 0xD4],
            [0x4D, 0x3C, 0xB2, 0xA1],
            [0xA1, 0xB2, 0x3C, 0x4D],
        ] {
            assert_eq!(container_magic(&m), Some(Format::Pcap), "{m:02x?}");
        }
    }

    #[test]
    fn pcapng_needs_its_byte_order_magic_when_present() {
        let mut shb = vec![0x0A, 0x0D, 0x0D, 0x0A, 28, 0, 0, 0, 0x4D, 0x3C, 0x2B, 0x1A];
        assert_eq!(container_magic(&shb), Some(Format::Pcapng));
        shb[8] = 0;
        assert_eq!(container_magic(&shb), None);
        assert_eq!(container_magic(&shb[..6]), Some(Format::Pcapng));
    }

    #[test]
    fn format_names_are_unique() {
        let mut names: Vec<&str> = Format::ALL.iter().map(|f| f.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Format::ALL.len());
    }
}

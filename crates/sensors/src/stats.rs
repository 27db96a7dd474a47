//! Counts that every framer reports, so that nothing is dropped silently.

/// What a framer saw while cutting a byte stream into frames.
///
/// A framer never stops at noise: it counts what it could not use and
/// resynchronises one byte at a time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FramingStats {
    /// Frames with a valid checksum that were handed out.
    pub frames: u64,
    /// Candidate frames whose checksum did not match.
    pub bad_checksums: u64,
    /// Bytes skipped while looking for the next sync word (noise, bad frames).
    pub skipped_bytes: u64,
    /// Bytes of an incomplete frame at the end of the input (0 when clean).
    pub truncated_tail_bytes: u64,
}

impl FramingStats {
    /// Adds another stream's counts to these.
    pub fn merge(&mut self, other: &FramingStats) {
        self.frames += other.frames;
        self.bad_checksums += other.bad_checksums;
        self.skipped_bytes += other.skipped_bytes;
        self.truncated_tail_bytes += other.truncated_tail_bytes;
    }
}

use std::collections::BTreeMap;

use crate::records::{FixQuality, TimeBase};

/// Count and time range of one message type in a log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MessageStats {
    /// Messages of this type with a valid checksum.
    pub count: u64,
    /// Time of the first message that carried a time, seconds in the log's [`TimeBase`].
    pub first_s: Option<f64>,
    /// Time of the last message that carried a time.
    pub last_s: Option<f64>,
}

impl MessageStats {
    /// Mean message rate in Hz over the time range, when it has one.
    pub fn rate_hz(&self) -> Option<f64> {
        match (self.first_s, self.last_s) {
            (Some(a), Some(b)) if b > a && self.count > 1 => {
                Some((self.count - 1) as f64 / (b - a))
            }
            _ => None,
        }
    }
}

/// A stretch of a log with no measurement for longer than expected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeGap {
    /// Time of the last measurement before the gap, seconds.
    pub from_s: f64,
    /// Time of the first measurement after the gap, seconds.
    pub to_s: f64,
}

/// What `lidar-georef info` reports about an IMU or GNSS log.
///
/// Each protocol module fills one with its `summarize` function.
#[derive(Debug, Clone, PartialEq)]
pub struct LogSummary {
    /// Format name: `mip`, `sbp`, `novatel`, `nmea`, `sbet`, `csv`.
    pub format: &'static str,
    /// Framing counts over the whole input.
    pub framing: FramingStats,
    /// Counts by message name (SBP by libsbp name, e.g. `MSG_POS_LLH_DEP_A`;
    /// MIP by field, e.g. `0x80/0x0C`; NovAtel by log name; NMEA by sentence,
    /// e.g. `GNGGA`).
    pub messages: BTreeMap<String, MessageStats>,
    /// Position fixes by quality.
    pub fix_quality: BTreeMap<FixQuality, u64>,
    /// Clock of the times below.
    pub time_base: Option<TimeBase>,
    /// First and last measurement time, seconds in `time_base`.
    pub time_span_s: Option<(f64, f64)>,
    /// Gaps in the measurement stream (longer than 5× its median interval).
    pub gaps: Vec<TimeGap>,
}

impl LogSummary {
    /// An empty summary for a format.
    pub fn new(format: &'static str) -> Self {
        LogSummary {
            format,
            framing: FramingStats::default(),
            messages: BTreeMap::new(),
            fix_quality: BTreeMap::new(),
            time_base: None,
            time_span_s: None,
            gaps: Vec::new(),
        }
    }

    /// Counts one message of type `name`, valid at `time_s` when it has a time.
    pub fn count_message(&mut self, name: &str, time_s: Option<f64>) {
        let entry = match self.messages.get_mut(name) {
            Some(e) => e,
            None => self.messages.entry(name.to_owned()).or_default(),
        };
        entry.count += 1;
        if let Some(t) = time_s {
            entry.first_s.get_or_insert(t);
            entry.last_s = Some(t);
            let span = self.time_span_s.get_or_insert((t, t));
            span.0 = span.0.min(t);
            span.1 = span.1.max(t);
        }
    }

    /// Counts one position fix of a quality.
    pub fn count_fix(&mut self, quality: FixQuality) {
        *self.fix_quality.entry(quality).or_default() += 1;
    }

    /// Total valid messages.
    pub fn total_messages(&self) -> u64 {
        self.messages.values().map(|m| m.count).sum()
    }

    /// Finds gaps in a sorted series of measurement times: intervals longer
    /// than 5× the median interval (and than `min_gap_s`).
    pub fn find_gaps(times_s: &[f64], min_gap_s: f64) -> Vec<TimeGap> {
        if times_s.len() < 3 {
            return Vec::new();
        }
        let mut dts: Vec<f64> = times_s
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d > 0.0)
            .collect();
        if dts.is_empty() {
            return Vec::new();
        }
        dts.sort_by(f64::total_cmp);
        let limit = (dts[dts.len() / 2] * 5.0).max(min_gap_s);
        times_s
            .windows(2)
            .filter(|w| w[1] - w[0] > limit)
            .map(|w| TimeGap {
                from_s: w[0],
                to_s: w[1],
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_long_intervals_only() {
        let mut t: Vec<f64> = (0..100).map(|i| i as f64 * 0.01).collect();
        t.extend((0..10).map(|i| 2.0 + i as f64 * 0.01));
        let gaps = LogSummary::find_gaps(&t, 0.0);
        assert_eq!(gaps.len(), 1);
        assert!((gaps[0].from_s - 0.99).abs() < 1e-9 && gaps[0].to_s == 2.0);
    }

    #[test]
    fn message_rate_from_span() {
        let mut s = LogSummary::new("sbp");
        for i in 0..11 {
            s.count_message("MSG_POS_LLH", Some(100.0 + i as f64 * 0.1));
        }
        let m = &s.messages["MSG_POS_LLH"];
        assert_eq!(m.count, 11);
        assert!((m.rate_hz().unwrap() - 10.0).abs() < 1e-9);
        assert_eq!(s.time_span_s, Some((100.0, 101.0)));
    }
}

//! Absolute time for packets that count µs past the hour.
//!
//! A PPS-synced Velodyne counts µs past the top of the UTC hour; the hour
//! itself comes from the NMEA sentence ($GPRMC) in the position packets, from
//! another sensor, or from the caller. [`HourTracker`] turns µs past the hour
//! into seconds on the caller's scale, following the wrap at the top of the
//! hour inside a capture.

/// Microseconds in an hour.
pub const US_PER_HOUR: u32 = 3_600_000_000;

/// The start of the UTC hour (UNIX seconds) a position packet belongs to,
/// from the UTC time of its NMEA fix and its own µs past the hour.
///
/// The NMEA time and the packet's counter refer to (nearly) the same instant,
/// so `fix − counter` lands within seconds of an hour boundary; rounding to
/// the nearest hour absorbs the NMEA latency.
///
/// ```
/// use velodyne::clock::hour_start_unix;
/// // $GPRMC at 22:02:43 UTC, counter at 164.475 s past the hour.
/// let fix = 1_355_263_363.0; // 2012-12-11T22:02:43Z
/// assert_eq!(hour_start_unix(fix, 164_475_540), 1_355_263_200.0);
/// ```
pub fn hour_start_unix(nmea_fix_unix_s: f64, counter_us: u32) -> f64 {
    ((nmea_fix_unix_s - f64::from(counter_us) * 1e-6) / 3600.0).round() * 3600.0
}

/// Follows the hour of a stream of µs-past-the-hour counters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HourTracker {
    hour_start_s: f64,
    last_us: Option<u32>,
    wraps: u32,
}

impl HourTracker {
    /// Starts at the hour beginning at `hour_start_s` (any scale: UNIX UTC,
    /// GPS seconds, or 0 for relative time).
    pub fn new(hour_start_s: f64) -> Self {
        HourTracker {
            hour_start_s,
            last_us: None,
            wraps: 0,
        }
    }

    /// Time on the caller's scale of the start of the hour a counter falls
    /// in, advancing an hour when the counter wraps and stepping back for a
    /// late packet from before the wrap.
    pub fn hour_of(&mut self, counter_us: u32) -> f64 {
        let half = US_PER_HOUR / 2;
        match self.last_us {
            Some(last) if last > half && counter_us < last - half => {
                self.hour_start_s += 3600.0;
                self.wraps += 1;
                self.last_us = Some(counter_us);
                self.hour_start_s
            }
            Some(last) if last < half && counter_us > last + half => {
                // A straggler from the previous hour: do not move the tracker.
                self.hour_start_s - 3600.0
            }
            _ => {
                self.last_us = Some(counter_us);
                self.hour_start_s
            }
        }
    }

    /// Times the counter wrapped so far.
    pub fn wraps(&self) -> u32 {
        self.wraps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_advances_the_hour_once() {
        let mut t = HourTracker::new(7200.0);
        assert_eq!(t.hour_of(3_599_998_000), 7200.0);
        assert_eq!(t.hour_of(500), 10_800.0);
        assert_eq!(t.hour_of(3_599_999_500), 7200.0); // late straggler
        assert_eq!(t.hour_of(2_000), 10_800.0);
        assert_eq!(t.wraps(), 1);
    }

    #[test]
    fn hour_from_a_fix_just_after_the_hour() {
        // Fix at 23:00:00.5 while the counter has already wrapped to 0.2 s.
        let hour = 1_700_002_800.0; // a whole hour
        assert_eq!(hour_start_unix(hour + 0.5, 200_000), hour);
        // Fix at 22:59:59.9 reported while the counter shows 3599.95 s.
        assert_eq!(hour_start_unix(hour - 0.1, 3_599_950_000), hour - 3600.0);
    }
}

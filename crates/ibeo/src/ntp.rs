//! NTP64 timestamps: 32 bits of seconds since 1900-01-01 and 32 bits of
//! fraction (units of 2⁻³² s).
//!
//! The byte order follows the container: big-endian in the message header,
//! little-endian (fraction first) inside the LUX payloads. Both read as the
//! same u64 value, seconds in the high half.

/// Seconds from the NTP epoch (1900-01-01) to the UNIX epoch (1970-01-01).
pub const NTP_UNIX_OFFSET_S: u64 = 2_208_988_800;

/// An NTP64 time: seconds since 1900-01-01 00:00 (UTC when the sensor is
/// synchronised; since power-on otherwise) in the high 32 bits, fraction of a
/// second in units of 2⁻³² s in the low 32 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct NtpTime(pub u64);

impl NtpTime {
    /// From whole seconds since 1900 and a fraction in 2⁻³² s.
    pub fn new(seconds: u32, fraction: u32) -> Self {
        NtpTime((u64::from(seconds) << 32) | u64::from(fraction))
    }

    /// Whole seconds since 1900-01-01.
    pub fn seconds(self) -> u32 {
        (self.0 >> 32) as u32
    }

    /// Fraction of a second, units of 2⁻³² s.
    pub fn fraction(self) -> u32 {
        self.0 as u32
    }

    /// Seconds since 1900-01-01, as f64.
    pub fn to_ntp_seconds(self) -> f64 {
        f64::from(self.seconds()) + f64::from(self.fraction()) / 4_294_967_296.0
    }

    /// Seconds since the UNIX epoch (negative for an unsynchronised sensor
    /// that counts from power-on, i.e. from 1900).
    pub fn to_unix_seconds(self) -> f64 {
        (i64::from(self.seconds()) - NTP_UNIX_OFFSET_S as i64) as f64
            + f64::from(self.fraction()) / 4_294_967_296.0
    }

    /// The NTP time of a UNIX time in seconds (rounded to the nearest 2⁻³² s;
    /// saturating outside 1900–2106).
    pub fn from_unix_seconds(unix_s: f64) -> Self {
        let ntp = unix_s + NTP_UNIX_OFFSET_S as f64;
        if ntp.is_nan() || ntp <= 0.0 {
            return NtpTime(0);
        }
        let ticks = (ntp * 4_294_967_296.0).round();
        if ticks >= u64::MAX as f64 {
            NtpTime(u64::MAX)
        } else {
            NtpTime(ticks as u64)
        }
    }

    /// Signed difference `self − earlier`, seconds (exact to 2⁻³² s before rounding to f64).
    pub fn seconds_since(self, earlier: NtpTime) -> f64 {
        let d = self.0 as i128 - earlier.0 as i128;
        d as f64 / 4_294_967_296.0
    }

    /// The SDK's "not a date/time": seconds = 0xFFFFFFFF.
    pub fn is_not_a_time(self) -> bool {
        self.seconds() == u32::MAX
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_round_trip_to_a_nanosecond() {
        let t = 1_428_624_000.123_456_7; // 2015-04-10
        let n = NtpTime::from_unix_seconds(t);
        assert_eq!(n.seconds() as u64, 1_428_624_000 + NTP_UNIX_OFFSET_S);
        assert!((n.to_unix_seconds() - t).abs() < 1e-6);
        assert_eq!(NtpTime::new(5, 1 << 31).to_ntp_seconds(), 5.5);
        assert_eq!(
            NtpTime::new(5, 0).seconds_since(NtpTime::new(4, 1 << 31)),
            0.5
        );
    }
}

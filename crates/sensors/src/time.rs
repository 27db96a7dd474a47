//! Time scales: GPS time, UTC, GPS week and time of week, leap seconds.
//!
//! The pipeline's time is GPS time in seconds since the GPS epoch
//! (1980-01-06T00:00:00 UTC), as `f64`. Devices report GPS week + time of
//! week (SBP, NovAtel, MIP), UTC date and time (NMEA), or seconds past the
//! UTC hour (Velodyne); the functions here convert between them.

/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;

/// The GPS epoch, 1980-01-06T00:00:00 UTC, in seconds since the UNIX epoch.
pub const GPS_EPOCH_UNIX_S: i64 = 315_964_800;

/// Offset between GPS seconds and LAS "adjusted standard GPS time".
pub const LAS_ADJUSTED_GPS_OFFSET_S: f64 = 1.0e9;

/// GPS − UTC in seconds from each UTC instant on (UNIX seconds, leap seconds).
const LEAP_TABLE: [(i64, i32); 18] = [
    (362_793_600, 1),    // 1981-07-01
    (394_329_600, 2),    // 1982-07-01
    (425_865_600, 3),    // 1983-07-01
    (489_024_000, 4),    // 1985-07-01
    (567_993_600, 5),    // 1988-01-01
    (631_152_000, 6),    // 1990-01-01
    (662_688_000, 7),    // 1991-01-01
    (709_948_800, 8),    // 1992-07-01
    (741_484_800, 9),    // 1993-07-01
    (773_020_800, 10),   // 1994-07-01
    (820_454_400, 11),   // 1996-01-01
    (867_715_200, 12),   // 1997-07-01
    (915_148_800, 13),   // 1999-01-01
    (1_136_073_600, 14), // 2006-01-01
    (1_230_768_000, 15), // 2009-01-01
    (1_341_100_800, 16), // 2012-07-01
    (1_435_708_800, 17), // 2015-07-01
    (1_483_228_800, 18), // 2017-01-01
];

/// GPS − UTC (leap seconds) in force at a UTC instant given in UNIX seconds.
///
/// Before 1981-07-01 this is 0; from 2017-01-01 on it is 18 (no leap second
/// has been announced since). Pipelines that must follow a future leap second
/// take the count from the rig file instead.
///
/// ```
/// use sensors::time::leap_seconds_at_unix;
/// assert_eq!(leap_seconds_at_unix(1_500_000_000), 18); // 2017-07-14
/// assert_eq!(leap_seconds_at_unix(1_400_000_000), 16); // 2014-05-13
/// ```
pub fn leap_seconds_at_unix(unix_s: i64) -> i32 {
    LEAP_TABLE
        .iter()
        .rev()
        .find(|(from, _)| unix_s >= *from)
        .map_or(0, |(_, leap)| *leap)
}

/// GPS seconds from a GPS week number (full, not modulo 1024) and time of week.
///
/// ```
/// use sensors::time::gps_seconds_from_week_tow;
/// assert_eq!(gps_seconds_from_week_tow(1, 0.5), 604_800.5);
/// ```
pub fn gps_seconds_from_week_tow(week: u32, tow_s: f64) -> f64 {
    f64::from(week) * SECONDS_PER_WEEK + tow_s
}

/// GPS week and time of week (seconds) of a GPS time.
pub fn week_tow_from_gps_seconds(gps_s: f64) -> (u32, f64) {
    let week = (gps_s / SECONDS_PER_WEEK).floor();
    (week as u32, gps_s - week * SECONDS_PER_WEEK)
}

/// GPS seconds of a UTC instant in UNIX seconds, with `leap_s` = GPS − UTC.
///
/// ```
/// use sensors::time::gps_from_unix;
/// // 2017-01-01T00:00:00 UTC is GPS week 1930, TOW 18 s.
/// assert_eq!(gps_from_unix(1_483_228_800.0, 18), 1930.0 * 604_800.0 + 18.0);
/// ```
pub fn gps_from_unix(unix_s: f64, leap_s: i32) -> f64 {
    unix_s - GPS_EPOCH_UNIX_S as f64 + f64::from(leap_s)
}

/// UNIX seconds (UTC) of a GPS time, with `leap_s` = GPS − UTC.
pub fn unix_from_gps(gps_s: f64, leap_s: i32) -> f64 {
    gps_s + GPS_EPOCH_UNIX_S as f64 - f64::from(leap_s)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (month 1–12, day 1–31).
///
/// ```
/// use sensors::time::days_from_civil;
/// assert_eq!(days_from_civil(1970, 1, 1), 0);
/// assert_eq!(days_from_civil(2000, 3, 1), 11_017);
/// ```
pub fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    // Howard Hinnant's algorithm: years start on March 1 so that the leap day
    // is the last day of the year.
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// UNIX seconds of a UTC date and time of day (seconds may carry a fraction).
///
/// ```
/// use sensors::time::unix_from_utc;
/// assert_eq!(unix_from_utc(2017, 1, 1, 0, 0, 0.0), 1_483_228_800.0);
/// ```
pub fn unix_from_utc(year: i32, month: u32, day: u32, hour: u32, minute: u32, second: f64) -> f64 {
    let days = days_from_civil(year, month, day);
    (days * 86_400 + i64::from(hour) * 3600 + i64::from(minute) * 60) as f64 + second
}

/// Date (year, month, day) of a count of days since 1970-01-01.
pub fn civil_from_days(days: i64) -> (i32, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = (yoe + era * 400 + i64::from(month <= 2)) as i32;
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leap_table_dates_match_civil_dates() {
        let dates = [
            (1981, 7),
            (1982, 7),
            (1983, 7),
            (1985, 7),
            (1988, 1),
            (1990, 1),
            (1991, 1),
            (1992, 7),
            (1993, 7),
            (1994, 7),
            (1996, 1),
            (1997, 7),
            (1999, 1),
            (2006, 1),
            (2009, 1),
            (2012, 7),
            (2015, 7),
            (2017, 1),
        ];
        for ((from, leap), (y, m)) in LEAP_TABLE.iter().zip(dates) {
            assert_eq!(*from, days_from_civil(y, m, 1) * 86_400, "{y}-{m}");
            assert_eq!(leap_seconds_at_unix(*from), *leap);
            assert_eq!(leap_seconds_at_unix(*from - 1), *leap - 1);
        }
    }

    #[test]
    fn gps_epoch_is_1980_01_06() {
        assert_eq!(days_from_civil(1980, 1, 6) * 86_400, GPS_EPOCH_UNIX_S);
        assert_eq!(gps_from_unix(GPS_EPOCH_UNIX_S as f64, 0), 0.0);
    }

    #[test]
    fn civil_round_trip_over_two_centuries() {
        for days in (-25_000..60_000).step_by(7) {
            let (y, m, d) = civil_from_days(days);
            assert_eq!(days_from_civil(y, m, d), days);
        }
    }

    #[test]
    fn week_tow_round_trip() {
        let t = gps_seconds_from_week_tow(2259, 345_600.25);
        assert_eq!(week_tow_from_gps_seconds(t), (2259, 345_600.25));
        assert_eq!(unix_from_gps(gps_from_unix(1.6e9, 18), 18), 1.6e9);
    }
}

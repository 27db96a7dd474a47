//! NMEA 0183 sentences: `$` or `!`, address, comma-separated fields, `*hh`
//! checksum (XOR of the characters between the start and `*`), line end.
//!
//! The [`Framer`] cuts a byte stream into checksum-valid [`Sentence`]s that
//! borrow from the input (any talker: GP, GN, GL, GA, BD, proprietary `P…`),
//! resynchronising one byte at a time and counting in [`FramingStats`].
//! [`decode`] parses GGA, RMC, ZDA, VTG and GST; other sentences (GSA, GSV, …)
//! are counted by their full address (`GNGSA`).
//!
//! Fields are parsed by a small zero-allocation splitter over the sentence
//! text rather than the `nmea` crate: the framing and checksum must be ours
//! anyway (to count noise and never lose a valid sentence), only five
//! sentence types are needed, and the crate's parser keeps per-sentence state
//! that does not borrow from the input.
//!
//! Time: GGA and GST carry only the UTC time of day. The date comes from the
//! latest RMC or ZDA ([`DateTracker`]); a time of day more than 12 h before
//! (after) the dated sentence's time of day is taken as the next (previous)
//! day, which handles midnight in either order. UTC → GPS adds the leap
//! seconds of [`crate::time::leap_seconds_at_unix`].
//!
//! Heights: GGA gives the altitude above mean sea level and the geoid
//! separation (geoid above the ellipsoid); the ellipsoidal height is their
//! sum. A GGA without a separation yields no [`PositionFix`] (its height
//! would be unknown), and is counted in [`Navigation::incomplete_fixes`].
//!
//! ```
//! use sensors::nmea::{Framer, decode, Nmea};
//! let bytes = b"$GNGGA,052345.77,4210.472433,N,02445.362882,E,1,12,0.7,171.9,M,36.9,M,,*71\r\n";
//! let sentence = Framer::new(bytes).next().unwrap();
//! assert_eq!(sentence.address, "GNGGA");
//! let Some(Nmea::Gga(gga)) = decode(&sentence).unwrap() else { panic!() };
//! assert!((gga.lat_deg.unwrap() - (42.0 + 10.472433 / 60.0)).abs() < 1e-12);
//! assert_eq!(gga.ellipsoidal_height_m(), Some(171.9 + 36.9));
//! ```

use crate::error::{Error, Result};
use crate::framing::Resync;
use crate::records::{FixPosition, FixQuality, PositionFix, TimeBase, Timestamp};
use crate::stats::{FramingStats, LogSummary};
use crate::time::{days_from_civil, gps_from_unix, leap_seconds_at_unix};

/// Longest sentence accepted, bytes from the start character to `*`.
/// (NMEA says 82 with the line end; receivers exceed it, so allow more.)
pub const MAX_SENTENCE_LEN: usize = 256;

/// One checksum-valid sentence, borrowing from the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sentence<'a> {
    /// Byte offset of the start character in the input.
    pub offset: u64,
    /// Zero-based index of the sentence among the valid sentences of the stream.
    pub index: u64,
    /// The start character, `$` or `!`.
    pub start: u8,
    /// The address: talker and sentence formatter, e.g. `GNGGA`, or a
    /// proprietary address (`PQGSV`).
    pub address: &'a str,
    /// The data fields: the text after the address's comma, up to `*`.
    pub data: &'a str,
    /// The whole sentence as framed, start character to the line end when present.
    pub raw: &'a [u8],
}

impl<'a> Sentence<'a> {
    /// The sentence formatter: the last three characters of the address (`GGA`).
    pub fn formatter(&self) -> &'a str {
        self.address
            .get(self.address.len().saturating_sub(3)..)
            .unwrap_or("")
    }

    /// The talker id (`GN`), or `P` for proprietary sentences.
    pub fn talker(&self) -> &'a str {
        if self.address.starts_with('P') {
            "P"
        } else {
            self.address.get(..2).unwrap_or("")
        }
    }

    /// The data fields, split at commas (no allocation).
    pub fn fields(&self) -> std::str::Split<'a, char> {
        self.data.split(',')
    }
}

/// XOR checksum of the characters between the start character and `*`.
pub fn checksum(text: &[u8]) -> u8 {
    text.iter().fold(0, |a, b| a ^ b)
}

type Candidate<'a> = crate::framing::Candidate<Sentence<'a>>;

fn hex_digit(b: u8) -> Option<u8> {
    (b as char).to_digit(16).map(|d| d as u8)
}

/// `examined` counts the bytes looked at (the scan for `*`, the checksum).
fn candidate<'a>(bytes: &'a [u8], pos: usize, index: u64, examined: &mut u64) -> Candidate<'a> {
    let rest = &bytes[pos..];
    let mut star = None;
    for (i, &b) in rest.iter().enumerate().skip(1) {
        *examined += 1;
        if i > MAX_SENTENCE_LEN {
            return Candidate::NotAFrame;
        }
        if b == b'*' {
            star = Some(i);
            break;
        }
        if !(0x20..=0x7E).contains(&b) || b == b'$' || b == b'!' {
            return Candidate::NotAFrame;
        }
    }
    let Some(star) = star else {
        return Candidate::Incomplete;
    };
    let (hi, lo) = match (rest.get(star + 1), rest.get(star + 2)) {
        (Some(&h), Some(&l)) => (h, l),
        (Some(&h), None) if hex_digit(h).is_some() => return Candidate::Incomplete,
        (None, _) => return Candidate::Incomplete,
        _ => return Candidate::NotAFrame,
    };
    let (Some(hi), Some(lo)) = (hex_digit(hi), hex_digit(lo)) else {
        return Candidate::NotAFrame;
    };
    let text = &rest[1..star];
    *examined += text.len() as u64 + 2;
    if checksum(text) != (hi << 4 | lo) {
        return Candidate::BadChecksum;
    }
    // Printable ASCII only, so this cannot fail.
    let Ok(text) = std::str::from_utf8(text) else {
        return Candidate::NotAFrame;
    };
    let (address, data) = text.split_once(',').unwrap_or((text, ""));
    if !(2..=8).contains(&address.len()) || !address.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Candidate::NotAFrame;
    }
    let mut total = star + 3;
    if rest.get(total..total + 2) == Some(b"\r\n") {
        total += 2;
    } else if rest.get(total) == Some(&b'\n') {
        total += 1;
    }
    let s = Sentence {
        offset: pos as u64,
        index,
        start: rest[0],
        address,
        data,
        raw: &rest[..total],
    };
    Candidate::Frame(s, total)
}

/// Cuts a byte stream into checksum-valid sentences, resynchronising one
/// byte at a time. [`Framer::stats`] is final once the iterator returned `None`.
///
/// Line ends, and anything else between sentences, count as skipped bytes
/// except the `\r\n` (or `\n`) right after a sentence, which is part of it.
#[derive(Debug, Clone)]
pub struct Framer<'a> {
    scan: Resync<'a>,
    /// Bytes the candidates looked at.
    examined: u64,
}

impl<'a> Framer<'a> {
    /// A framer over a whole stream.
    pub fn new(bytes: &'a [u8]) -> Self {
        Framer {
            scan: Resync::new(bytes),
            examined: 0,
        }
    }

    /// A framer over bytes that more will follow: it stops at the first
    /// incomplete frame instead of looking for frames inside it.
    pub(crate) fn incremental(bytes: &'a [u8]) -> Self {
        Framer {
            scan: Resync::incremental(bytes),
            examined: 0,
        }
    }

    /// Counts so far (final once iteration has ended).
    pub fn stats(&self) -> FramingStats {
        self.scan.stats()
    }

    /// Work done so far: bytes looked at by the candidates (linear in the
    /// input whatever it holds).
    pub fn bytes_examined(&self) -> u64 {
        self.examined
    }
}

impl<'a> Iterator for Framer<'a> {
    type Item = Sentence<'a>;

    fn next(&mut self) -> Option<Sentence<'a>> {
        let examined = &mut self.examined;
        self.scan.next_frame(
            |b| b == b'$' || b == b'!',
            |bytes, pos, index| candidate(bytes, pos, index, examined),
        )
    }
}

/// GGA: fix data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// UTC time of day, seconds.
    pub time_of_day_s: Option<f64>,
    /// Latitude, degrees north.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees east.
    pub lon_deg: Option<f64>,
    /// Fix quality indicator (0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 dead reckoning, 9 SBAS…).
    pub quality: u8,
    /// Satellites in use.
    pub satellites: Option<u8>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
    /// Antenna altitude above mean sea level, metres.
    pub altitude_msl_m: Option<f64>,
    /// Geoid separation (geoid above the WGS84 ellipsoid), metres.
    pub geoid_separation_m: Option<f64>,
    /// Age of differential corrections, seconds.
    pub dgps_age_s: Option<f64>,
    /// Differential reference station id.
    pub station_id: Option<u16>,
}

impl Gga {
    /// Height above the WGS84 ellipsoid (altitude + separation), metres.
    pub fn ellipsoidal_height_m(&self) -> Option<f64> {
        Some(self.altitude_msl_m? + self.geoid_separation_m?)
    }

    /// The pipeline's fix quality of the quality indicator.
    pub fn fix_quality(&self) -> FixQuality {
        fix_quality_of_indicator(self.quality)
    }

    /// The normalised fix at `time`, when position and ellipsoidal height are present.
    pub fn position_fix(&self, time: Timestamp) -> Option<PositionFix> {
        Some(PositionFix {
            time,
            host_receive_ns: None,
            position: FixPosition::Geodetic {
                lat_deg: self.lat_deg?,
                lon_deg: self.lon_deg?,
                height_m: self.ellipsoidal_height_m()?,
            },
            quality: self.fix_quality(),
            sigma_horizontal_m: None,
            sigma_vertical_m: None,
            satellites: self.satellites,
            velocity_ned_m_s: None,
        })
    }
}

/// Fix quality of a GGA quality indicator: 0 none, 1 SPP, 2 DGNSS, 3 (PPS) SPP,
/// 4 RTK fixed, 5 RTK float, 6 dead reckoning, 9 SBAS (NMEA 4.x); 7 (manual
/// input), 8 (simulator) and unknown values none.
pub fn fix_quality_of_indicator(q: u8) -> FixQuality {
    match q {
        1 | 3 => FixQuality::Spp,
        2 => FixQuality::Dgnss,
        4 => FixQuality::RtkFixed,
        5 => FixQuality::RtkFloat,
        6 => FixQuality::DeadReckoning,
        9 => FixQuality::Sbas,
        _ => FixQuality::None,
    }
}

/// A UTC calendar date.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Date {
    /// Year (four digits).
    pub year: i32,
    /// Month, 1–12.
    pub month: u32,
    /// Day, 1–31.
    pub day: u32,
}

/// RMC: recommended minimum data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// UTC time of day, seconds.
    pub time_of_day_s: Option<f64>,
    /// Status `A` (valid).
    pub valid: bool,
    /// Latitude, degrees north.
    pub lat_deg: Option<f64>,
    /// Longitude, degrees east.
    pub lon_deg: Option<f64>,
    /// Speed over ground, knots.
    pub speed_knots: Option<f64>,
    /// Course over ground, degrees clockwise from true north.
    pub course_deg: Option<f64>,
    /// UTC date (two-digit years taken as 1980–2079).
    pub date: Option<Date>,
    /// Magnetic variation, degrees, east positive.
    pub magnetic_variation_deg: Option<f64>,
    /// Mode indicator (`A` autonomous, `D` differential, `R`/`F` RTK…), NMEA 2.3+.
    pub mode: Option<char>,
}

/// ZDA: UTC date and time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zda {
    /// UTC time of day, seconds.
    pub time_of_day_s: Option<f64>,
    /// UTC date.
    pub date: Option<Date>,
    /// Local zone hours.
    pub zone_hours: Option<i8>,
    /// Local zone minutes.
    pub zone_minutes: Option<u8>,
}

/// VTG: course and speed over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vtg {
    /// Course, degrees from true north.
    pub course_true_deg: Option<f64>,
    /// Course, degrees from magnetic north.
    pub course_magnetic_deg: Option<f64>,
    /// Speed, knots.
    pub speed_knots: Option<f64>,
    /// Speed, km/h.
    pub speed_kmh: Option<f64>,
    /// Mode indicator, NMEA 2.3+.
    pub mode: Option<char>,
}

/// GST: pseudorange error statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gst {
    /// UTC time of day, seconds.
    pub time_of_day_s: Option<f64>,
    /// RMS of the pseudorange residuals, metres.
    pub rms_m: Option<f64>,
    /// σ of the error ellipse's semi-major axis, metres.
    pub semi_major_m: Option<f64>,
    /// σ of the semi-minor axis, metres.
    pub semi_minor_m: Option<f64>,
    /// Orientation of the semi-major axis, degrees from true north.
    pub orientation_deg: Option<f64>,
    /// Latitude σ, metres.
    pub lat_sigma_m: Option<f64>,
    /// Longitude σ, metres.
    pub lon_sigma_m: Option<f64>,
    /// Altitude σ, metres.
    pub alt_sigma_m: Option<f64>,
}

/// A decoded sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Nmea {
    /// GGA.
    Gga(Gga),
    /// RMC.
    Rmc(Rmc),
    /// ZDA.
    Zda(Zda),
    /// VTG.
    Vtg(Vtg),
    /// GST.
    Gst(Gst),
}

struct Fields<'a, 's> {
    it: std::str::Split<'a, char>,
    index: usize,
    s: &'s Sentence<'a>,
}

impl<'a> Fields<'a, '_> {
    fn err(&self, why: &str) -> Error {
        Error::Record {
            what: "NMEA sentence",
            record: self.s.index,
            offset: self.s.offset,
            reason: format!("{} field {}: {why}", self.s.address, self.index),
        }
    }
    /// The next field, `None` when empty or absent (trailing fields are optional).
    fn next(&mut self) -> Option<&'a str> {
        self.index += 1;
        self.it.next().map(str::trim).filter(|s| !s.is_empty())
    }
    fn num<T: std::str::FromStr>(&mut self) -> Result<Option<T>> {
        match self.next() {
            None => Ok(None),
            Some(s) => s.parse().map(Some).map_err(|_| self.err("not a number")),
        }
    }
    fn char(&mut self) -> Result<Option<char>> {
        match self.next() {
            None => Ok(None),
            Some(s) if s.len() == 1 => Ok(s.chars().next()),
            Some(_) => Err(self.err("not a single character")),
        }
    }
    fn time_of_day(&mut self) -> Result<Option<f64>> {
        let Some(s) = self.next() else {
            return Ok(None);
        };
        let bad = || self.err("not a time hhmmss.ss");
        let b = s.as_bytes();
        if b.len() < 6 || !b[..6].iter().all(u8::is_ascii_digit) {
            return Err(bad());
        }
        let d = |i: usize| u32::from(b[i] - b'0');
        let (h, m) = (d(0) * 10 + d(1), d(2) * 10 + d(3));
        let sec: f64 = s.get(4..).and_then(|x| x.parse().ok()).ok_or_else(bad)?;
        if h > 23 || m > 59 || !(0.0..61.0).contains(&sec) {
            return Err(bad());
        }
        Ok(Some(f64::from(h * 3600 + m * 60) + sec))
    }
    /// `ddmm.mmmm,N` (or `dddmm.mmmm,E`) → signed degrees.
    fn angle(&mut self, positive: char, negative: char, max_deg: f64) -> Result<Option<f64>> {
        let value = self.next();
        let hemi = self.char()?;
        let (Some(v), Some(h)) = (value, hemi) else {
            return Ok(None);
        };
        let v: f64 = v.parse().map_err(|_| self.err("not a coordinate"))?;
        let deg = (v / 100.0).trunc();
        let min = v - deg * 100.0;
        let a = deg + min / 60.0;
        if !(0.0..60.0).contains(&min) || !(0.0..=max_deg).contains(&a) {
            return Err(self.err("coordinate out of range"));
        }
        if h == positive {
            Ok(Some(a))
        } else if h == negative {
            Ok(Some(-a))
        } else {
            Err(self.err("bad hemisphere"))
        }
    }
    fn date_ddmmyy(&mut self) -> Result<Option<Date>> {
        let Some(s) = self.next() else {
            return Ok(None);
        };
        let b = s.as_bytes();
        if b.len() != 6 || !b.iter().all(u8::is_ascii_digit) {
            return Err(self.err("not a date ddmmyy"));
        }
        let d = |i: usize| u32::from(b[i] - b'0') * 10 + u32::from(b[i + 1] - b'0');
        let yy = d(4) as i32;
        let date = Date {
            year: if yy < 80 { 2000 + yy } else { 1900 + yy },
            month: d(2),
            day: d(0),
        };
        check_date(date)
            .map(Some)
            .ok_or_else(|| self.err("date out of range"))
    }
}

fn check_date(d: Date) -> Option<Date> {
    ((1..=12).contains(&d.month) && (1..=31).contains(&d.day) && (1900..=2200).contains(&d.year))
        .then_some(d)
}

/// Decodes GGA, RMC, ZDA, VTG and GST; `Ok(None)` for other sentences.
///
/// Empty fields are `None`; a field that is present but malformed is an
/// [`Error::Record`] naming the sentence index and byte offset.
pub fn decode(s: &Sentence<'_>) -> Result<Option<Nmea>> {
    if s.address.starts_with('P') {
        return Ok(None);
    }
    let mut f = Fields {
        it: s.fields(),
        index: 0,
        s,
    };
    Ok(Some(match s.formatter() {
        "GGA" => Nmea::Gga(Gga {
            time_of_day_s: f.time_of_day()?,
            lat_deg: f.angle('N', 'S', 90.0)?,
            lon_deg: f.angle('E', 'W', 180.0)?,
            quality: f.num()?.unwrap_or(0),
            satellites: f.num()?,
            hdop: f.num()?,
            altitude_msl_m: {
                let a = f.num()?;
                f.next();
                a
            },
            geoid_separation_m: {
                let g = f.num()?;
                f.next();
                g
            },
            dgps_age_s: f.num()?,
            station_id: f.num()?,
        }),
        "RMC" => {
            let time_of_day_s = f.time_of_day()?;
            let valid = f.char()? == Some('A');
            let lat_deg = f.angle('N', 'S', 90.0)?;
            let lon_deg = f.angle('E', 'W', 180.0)?;
            let speed_knots = f.num()?;
            let course_deg = f.num()?;
            let date = f.date_ddmmyy()?;
            let var: Option<f64> = f.num()?;
            let var_dir = f.char()?;
            let magnetic_variation_deg = var.map(|v| if var_dir == Some('W') { -v } else { v });
            Nmea::Rmc(Rmc {
                time_of_day_s,
                valid,
                lat_deg,
                lon_deg,
                speed_knots,
                course_deg,
                date,
                magnetic_variation_deg,
                mode: f.char()?,
            })
        }
        "ZDA" => {
            let time_of_day_s = f.time_of_day()?;
            let day: Option<u32> = f.num()?;
            let month: Option<u32> = f.num()?;
            let year: Option<i32> = f.num()?;
            let date = match (year, month, day) {
                (Some(year), Some(month), Some(day)) => Some(
                    check_date(Date { year, month, day })
                        .ok_or_else(|| f.err("date out of range"))?,
                ),
                _ => None,
            };
            Nmea::Zda(Zda {
                time_of_day_s,
                date,
                zone_hours: f.num()?,
                zone_minutes: f.num()?,
            })
        }
        "VTG" => {
            let course_true_deg = f.num()?;
            f.next();
            let course_magnetic_deg = f.num()?;
            f.next();
            let speed_knots = f.num()?;
            f.next();
            let speed_kmh = f.num()?;
            f.next();
            Nmea::Vtg(Vtg {
                course_true_deg,
                course_magnetic_deg,
                speed_knots,
                speed_kmh,
                mode: f.char()?,
            })
        }
        "GST" => Nmea::Gst(Gst {
            time_of_day_s: f.time_of_day()?,
            rms_m: f.num()?,
            semi_major_m: f.num()?,
            semi_minor_m: f.num()?,
            orientation_deg: f.num()?,
            lat_sigma_m: f.num()?,
            lon_sigma_m: f.num()?,
            alt_sigma_m: f.num()?,
        }),
        _ => return Ok(None),
    }))
}

/// Tracks the UTC date from RMC/ZDA to time the sentences that carry only a
/// time of day.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DateTracker {
    /// Days since 1970-01-01 of the latest date, and the time of day it came with.
    latest: Option<(i64, f64)>,
}

impl DateTracker {
    /// Records a date seen with a time of day (seconds).
    pub fn set(&mut self, date: Date, time_of_day_s: f64) {
        self.latest = Some((
            days_from_civil(date.year, date.month, date.day),
            time_of_day_s,
        ));
    }

    /// Records the date of a decoded sentence, when it has one.
    pub fn observe(&mut self, sentence: &Nmea) {
        let (date, tod) = match sentence {
            Nmea::Rmc(r) => (r.date, r.time_of_day_s),
            Nmea::Zda(z) => (z.date, z.time_of_day_s),
            _ => return,
        };
        if let (Some(d), Some(t)) = (date, tod) {
            self.set(d, t);
        }
    }

    /// UTC UNIX seconds of a time of day, on the tracked date (rolling over
    /// midnight when the time of day is more than 12 h from the dated one).
    pub fn unix_s(&self, time_of_day_s: f64) -> Option<f64> {
        let (days, tod) = self.latest?;
        let days = if time_of_day_s < tod - 43_200.0 {
            days + 1
        } else if time_of_day_s > tod + 43_200.0 {
            days - 1
        } else {
            days
        };
        Some((days * 86_400) as f64 + time_of_day_s)
    }

    /// GPS time of a UTC time of day on the tracked date (leap seconds from the table).
    pub fn gps_time(&self, time_of_day_s: f64) -> Option<Timestamp> {
        let unix = self.unix_s(time_of_day_s)?;
        Some(Timestamp::gps(gps_from_unix(
            unix,
            leap_seconds_at_unix(unix.floor() as i64),
        )))
    }
}

fn first_date(bytes: &[u8]) -> DateTracker {
    let mut d = DateTracker::default();
    for s in Framer::new(bytes) {
        if let Ok(Some(n)) = decode(&s) {
            d.observe(&n);
            if d.latest.is_some() {
                break;
            }
        }
    }
    d
}

/// Positions of a whole NMEA log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Navigation {
    /// One fix per GGA with a position and ellipsoidal height, timed in GPS
    /// seconds; sigmas from the GST of the same epoch when present.
    pub positions: Vec<PositionFix>,
    /// GGA sentences with a position but no date yet, no time, or no geoid
    /// separation: no fix could be made.
    pub incomplete_fixes: u64,
    /// Framing counts.
    pub framing: FramingStats,
}

/// Frames and decodes a whole stream into position fixes.
///
/// Sentences before the first RMC/ZDA are dated from that first date (the
/// log is scanned for it first). Fails on the first checksum-valid sentence
/// with a malformed field.
pub fn read_navigation(bytes: &[u8]) -> Result<Navigation> {
    let mut nav = Navigation::default();
    let mut dates = first_date(bytes);
    let mut framer = Framer::new(bytes);
    let mut last_fix_tod = None;
    for s in framer.by_ref() {
        let Some(n) = decode(&s)? else { continue };
        dates.observe(&n);
        match n {
            Nmea::Gga(g) => {
                let fix = g
                    .time_of_day_s
                    .and_then(|t| dates.gps_time(t))
                    .and_then(|t| g.position_fix(t));
                match fix {
                    Some(fix) => {
                        nav.positions.push(fix);
                        last_fix_tod = g.time_of_day_s;
                    }
                    None if g.lat_deg.is_some() => nav.incomplete_fixes += 1,
                    None => {}
                }
            }
            Nmea::Gst(g) if g.time_of_day_s.is_some() && g.time_of_day_s == last_fix_tod => {
                if let Some(last) = nav.positions.last_mut() {
                    if let (Some(a), Some(b)) = (g.lat_sigma_m, g.lon_sigma_m) {
                        last.sigma_horizontal_m = Some(a.hypot(b));
                    }
                    last.sigma_vertical_m = g.alt_sigma_m.or(last.sigma_vertical_m);
                }
            }
            _ => {}
        }
    }
    nav.framing = framer.stats();
    Ok(nav)
}

/// What `lidar-georef info` reports about an NMEA log (format `nmea`).
///
/// Sentences are counted by full address (`GNGGA`, `GPGSV`, `PQGSA`), with
/// GPS times for the timed ones once a date is known; GGA fix qualities are
/// counted; gaps are found in the GGA times. A checksum-valid sentence with
/// a malformed field counts as a bad frame.
pub fn summarize(bytes: &[u8]) -> LogSummary {
    let mut s = LogSummary::new("nmea");
    let mut dates = first_date(bytes);
    let mut framer = Framer::new(bytes);
    let mut fix_times = Vec::new();
    let mut malformed = 0;
    for sentence in framer.by_ref() {
        let decoded = decode(&sentence);
        let mut time = None;
        match decoded {
            Ok(Some(n)) => {
                dates.observe(&n);
                let tod = match n {
                    Nmea::Gga(g) => g.time_of_day_s,
                    Nmea::Rmc(r) => r.time_of_day_s,
                    Nmea::Zda(z) => z.time_of_day_s,
                    Nmea::Gst(g) => g.time_of_day_s,
                    Nmea::Vtg(_) => None,
                };
                time = tod.and_then(|t| dates.gps_time(t)).map(|t| t.seconds);
                if let Nmea::Gga(g) = n {
                    s.count_fix(g.fix_quality());
                    fix_times.extend(time);
                }
            }
            Ok(None) => {}
            Err(_) => malformed += 1,
        }
        s.count_message(sentence.address, time);
    }
    s.framing = framer.stats();
    s.framing.bad_checksums += malformed;
    if s.time_span_s.is_some() {
        s.time_base = Some(TimeBase::Gps);
    }
    s.gaps = LogSummary::find_gaps(&fix_times, 0.0);
    s
}

/// Whether `bytes` look like NMEA: at least two checksum-valid sentences in
/// the first 64 KiB (or one sentence and nothing else).
pub fn looks_like(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(64 * 1024)];
    let mut framer = Framer::new(head);
    let n = framer.by_ref().take(2).count();
    n >= 2 || (n == 1 && framer.stats().skipped_bytes == 0)
}

// ---------------------------------------------------------------- encoders

/// Finishes a sentence: `$` + body + `*hh\r\n`.
pub fn finish_sentence(body: &str, out: &mut Vec<u8>) {
    out.push(b'$');
    out.extend_from_slice(body.as_bytes());
    out.extend_from_slice(format!("*{:02X}\r\n", checksum(body.as_bytes())).as_bytes());
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn fmt_tod(t: Option<f64>) -> String {
    let Some(t) = t else { return String::new() };
    let cs = (t * 100.0).round() as u64; // centiseconds
    let (h, rem) = (cs / 360_000, cs % 360_000);
    let (m, sc) = (rem / 6000, rem % 6000);
    format!("{h:02}{m:02}{:02}.{:02}", sc / 100, sc % 100)
}

fn fmt_angle(a: Option<f64>, deg_digits: usize, pos: char, neg: char) -> String {
    let Some(a) = a else { return ",".to_owned() };
    let hemi = if a < 0.0 { neg } else { pos };
    let a = a.abs();
    let mut deg = a.trunc();
    let mut min = ((a - deg) * 60.0 * 1e7).round() / 1e7;
    if min >= 60.0 {
        deg += 1.0;
        min -= 60.0;
    }
    format!("{:0w$}{:010.7},{hemi}", deg as u32, min, w = deg_digits)
}

/// Appends a GGA sentence with talker `talker` (e.g. `GN`). Time of day to
/// 0.01 s, coordinates to 1e-7 minute, altitude and separation to 1 mm.
pub fn encode_gga(talker: &str, g: &Gga, out: &mut Vec<u8>) {
    let body = format!(
        "{talker}GGA,{},{},{},{},{},{},{},M,{},M,{},{}",
        fmt_tod(g.time_of_day_s),
        fmt_angle(g.lat_deg, 2, 'N', 'S'),
        fmt_angle(g.lon_deg, 3, 'E', 'W'),
        g.quality,
        opt(g.satellites.map(|n| format!("{n:02}"))),
        opt(g.hdop),
        opt(g.altitude_msl_m.map(|a| format!("{a:.3}"))),
        opt(g.geoid_separation_m.map(|a| format!("{a:.3}"))),
        opt(g.dgps_age_s),
        opt(g.station_id.map(|n| format!("{n:04}"))),
    );
    finish_sentence(&body, out);
}

fn fmt_date(d: Option<Date>) -> String {
    d.map(|d| format!("{:02}{:02}{:02}", d.day, d.month, d.year.rem_euclid(100)))
        .unwrap_or_default()
}

/// Appends an RMC sentence (NMEA 2.3 form with the mode indicator when set).
pub fn encode_rmc(talker: &str, r: &Rmc, out: &mut Vec<u8>) {
    let var = r.magnetic_variation_deg.map_or(",".to_owned(), |v| {
        format!("{},{}", v.abs(), if v < 0.0 { 'W' } else { 'E' })
    });
    let mut body = format!(
        "{talker}RMC,{},{},{},{},{},{},{},{var}",
        fmt_tod(r.time_of_day_s),
        if r.valid { 'A' } else { 'V' },
        fmt_angle(r.lat_deg, 2, 'N', 'S'),
        fmt_angle(r.lon_deg, 3, 'E', 'W'),
        opt(r.speed_knots),
        opt(r.course_deg),
        fmt_date(r.date),
    );
    if let Some(m) = r.mode {
        body.push(',');
        body.push(m);
    }
    finish_sentence(&body, out);
}

/// Appends a ZDA sentence.
pub fn encode_zda(talker: &str, z: &Zda, out: &mut Vec<u8>) {
    let (d, m, y) = match z.date {
        Some(d) => (
            format!("{:02}", d.day),
            format!("{:02}", d.month),
            format!("{:04}", d.year),
        ),
        None => Default::default(),
    };
    let body = format!(
        "{talker}ZDA,{},{d},{m},{y},{},{}",
        fmt_tod(z.time_of_day_s),
        opt(z.zone_hours.map(|h| format!("{h:02}"))),
        opt(z.zone_minutes.map(|h| format!("{h:02}")))
    );
    finish_sentence(&body, out);
}

/// Appends a VTG sentence (NMEA 2.3 form with the mode indicator when set).
pub fn encode_vtg(talker: &str, v: &Vtg, out: &mut Vec<u8>) {
    let mut body = format!(
        "{talker}VTG,{},T,{},M,{},N,{},K",
        opt(v.course_true_deg),
        opt(v.course_magnetic_deg),
        opt(v.speed_knots),
        opt(v.speed_kmh)
    );
    if let Some(m) = v.mode {
        body.push(',');
        body.push(m);
    }
    finish_sentence(&body, out);
}

//! CSV trajectories: a documented text layout for users of other INS
//! software.
//!
//! Layout:
//! - UTF-8 text, one record per line, fields separated by `,`, surrounding
//!   spaces ignored, line ends `\n` or `\r\n`.
//! - Lines whose first non-blank character is `#` are comments; blank lines
//!   are ignored.
//! - The first other line is the header row (required). It names the columns;
//!   each name at most once; an unknown name is an error (a typo must not
//!   silently drop a column).
//! - Required columns, written first and in this order by the writer:
//!
//!   | column | meaning |
//!   | ------ | ------- |
//!   | `time_gps_s` | GPS time, seconds since 1980-01-06T00:00:00 UTC |
//!   | `lat_deg` | WGS84 latitude, degrees north |
//!   | `lon_deg` | WGS84 longitude, degrees east |
//!   | `height_m` | height above the WGS84 ellipsoid, metres |
//!   | `roll_deg` | roll, degrees (right side down positive) |
//!   | `pitch_deg` | pitch, degrees (nose up positive) |
//!   | `yaw_deg` | yaw (heading), degrees clockwise from true north |
//!
//!   Roll, pitch and yaw are the 3-2-1 Euler angles of the FRD body (x
//!   forward, y right, z down) in NED, as MIP, NovAtel and SBET report them.
//! - Optional columns, in any order after the required ones: `sigma_h_m`,
//!   `sigma_v_m` (metres), `sigma_roll_deg`, `sigma_pitch_deg`,
//!   `sigma_yaw_deg` (degrees), and `fix` (one of `none`, `dead-reckoning`,
//!   `spp`, `sbas`, `dgnss`, `rtk-float`, `rtk-fixed`). An empty optional
//!   cell means "not given". Without a `fix` column (or with an empty cell)
//!   a record is taken as `rtk-fixed`: a CSV trajectory is normally a final,
//!   post-processed solution.
//!
//! Errors are [`Error::Record`] with the zero-based line index as `record`
//! and the 1-based line number in the message.
//!
//! ```
//! let text = "# exported by some INS\n\
//!             time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg,fix\n\
//!             1300000000.5,50.0755,14.4378,250.0,0.5,-1.0,90.0,rtk-float\n";
//! let records = sensors::csv::read(text.as_bytes()).unwrap();
//! assert_eq!(records.len(), 1);
//! assert_eq!(records[0].fix, Some(sensors::FixQuality::RtkFloat));
//! ```

use crate::error::{Error, Result};
use crate::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, TimeBase, Timestamp,
    attitude_from_ned_frd_euler,
};
use crate::stats::{FramingStats, LogSummary};

/// The required columns, in the writer's order.
pub const REQUIRED_COLUMNS: [&str; 7] = [
    "time_gps_s",
    "lat_deg",
    "lon_deg",
    "height_m",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
];
/// The optional columns, in the writer's order.
pub const OPTIONAL_COLUMNS: [&str; 6] = [
    "sigma_h_m",
    "sigma_v_m",
    "sigma_roll_deg",
    "sigma_pitch_deg",
    "sigma_yaw_deg",
    "fix",
];

const WHAT: &str = "CSV trajectory";

/// One trajectory record, in the file's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRecord {
    /// GPS seconds since the GPS epoch.
    pub time_gps_s: f64,
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub height_m: f64,
    /// Roll, degrees (FRD in NED, 3-2-1).
    pub roll_deg: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// Yaw, degrees clockwise from north.
    pub yaw_deg: f64,
    /// Horizontal σ, metres.
    pub sigma_h_m: Option<f64>,
    /// Vertical σ, metres.
    pub sigma_v_m: Option<f64>,
    /// Roll σ, degrees.
    pub sigma_roll_deg: Option<f64>,
    /// Pitch σ, degrees.
    pub sigma_pitch_deg: Option<f64>,
    /// Yaw σ, degrees.
    pub sigma_yaw_deg: Option<f64>,
    /// Fix quality, when given.
    pub fix: Option<FixQuality>,
}

impl TrajectoryRecord {
    /// The attitude (valid).
    pub fn attitude(&self) -> AttitudeSample {
        AttitudeSample {
            time: Timestamp::gps(self.time_gps_s),
            host_receive_ns: None,
            orientation: attitude_from_ned_frd_euler(
                self.roll_deg.to_radians(),
                self.pitch_deg.to_radians(),
                self.yaw_deg.to_radians(),
            ),
            valid: true,
            angular_rate_flu_rad_s: None,
        }
    }

    /// The position; quality `rtk-fixed` when the record gives none.
    pub fn position_fix(&self) -> PositionFix {
        PositionFix {
            time: Timestamp::gps(self.time_gps_s),
            host_receive_ns: None,
            position: FixPosition::Geodetic {
                lat_deg: self.lat_deg,
                lon_deg: self.lon_deg,
                height_m: self.height_m,
            },
            quality: self.fix.unwrap_or(FixQuality::RtkFixed),
            sigma_horizontal_m: self.sigma_h_m,
            sigma_vertical_m: self.sigma_v_m,
            satellites: None,
            velocity_ned_m_s: None,
        }
    }
}

const ALL_QUALITIES: [FixQuality; 7] = [
    FixQuality::None,
    FixQuality::DeadReckoning,
    FixQuality::Spp,
    FixQuality::Sbas,
    FixQuality::Dgnss,
    FixQuality::RtkFloat,
    FixQuality::RtkFixed,
];

/// The fix quality of its rig-file name (`rtk-fixed`, …).
pub fn fix_quality_from_name(name: &str) -> Option<FixQuality> {
    ALL_QUALITIES.into_iter().find(|q| q.name() == name)
}

type Lines<'a> = std::iter::Enumerate<std::slice::Split<'a, u8, fn(&u8) -> bool>>;

/// Reads records one line at a time; the header is parsed by [`Reader::new`].
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    lines: Lines<'a>,
    offset: u64,
    /// Column of each header field: index into REQUIRED ++ OPTIONAL.
    columns: Vec<usize>,
    stats: FramingStats,
}

fn is_newline(b: &u8) -> bool {
    *b == b'\n'
}

fn record_err(line: usize, offset: u64, reason: String) -> Error {
    Error::Record {
        what: WHAT,
        record: line as u64,
        offset,
        reason: format!("line {}: {reason}", line + 1),
    }
}

fn line_text(line: usize, offset: u64, raw: &[u8]) -> Result<&str> {
    let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
    std::str::from_utf8(raw).map_err(|_| record_err(line, offset, "not UTF-8".into()))
}

fn is_skippable(text: &str) -> bool {
    let t = text.trim_start();
    t.is_empty() || t.starts_with('#')
}

impl<'a> Reader<'a> {
    /// Parses the header row; errors if it is missing, names an unknown or
    /// repeated column, or lacks a required one.
    pub fn new(bytes: &'a [u8]) -> Result<Self> {
        let mut lines = bytes.split(is_newline as fn(&u8) -> bool).enumerate();
        let mut offset = 0u64;
        loop {
            let Some((i, raw)) = lines.next() else {
                return Err(record_err(0, 0, "no header row".into()));
            };
            let here = offset;
            offset += raw.len() as u64 + 1;
            let text = line_text(i, here, raw)?;
            if is_skippable(text) {
                continue;
            }
            let mut columns = Vec::new();
            for name in text.split(',').map(str::trim) {
                let Some(c) = REQUIRED_COLUMNS
                    .iter()
                    .chain(&OPTIONAL_COLUMNS)
                    .position(|n| *n == name)
                else {
                    return Err(record_err(i, here, format!("unknown column {name:?}")));
                };
                if columns.contains(&c) {
                    return Err(record_err(i, here, format!("column {name:?} repeated")));
                }
                columns.push(c);
            }
            if let Some(missing) = (0..REQUIRED_COLUMNS.len()).find(|c| !columns.contains(c)) {
                return Err(record_err(
                    i,
                    here,
                    format!("required column {:?} missing", REQUIRED_COLUMNS[missing]),
                ));
            }
            return Ok(Reader {
                lines,
                offset,
                columns,
                stats: FramingStats::default(),
            });
        }
    }

    /// Counts so far: one frame per record.
    pub fn stats(&self) -> FramingStats {
        self.stats
    }

    fn parse(&self, i: usize, here: u64, text: &str) -> Result<TrajectoryRecord> {
        let mut v = [None::<f64>; 12];
        let mut fix = None;
        let mut n = 0;
        for (cell, &col) in text
            .split(',')
            .map(str::trim)
            .zip(self.columns.iter().chain(std::iter::repeat(&usize::MAX)))
        {
            n += 1;
            if col == usize::MAX {
                return Err(record_err(
                    i,
                    here,
                    format!("more than {} fields", self.columns.len()),
                ));
            }
            if cell.is_empty() {
                if col < REQUIRED_COLUMNS.len() {
                    return Err(record_err(
                        i,
                        here,
                        format!("{} is empty", REQUIRED_COLUMNS[col]),
                    ));
                }
                continue;
            }
            if col == 12 {
                fix = Some(
                    fix_quality_from_name(cell)
                        .ok_or_else(|| record_err(i, here, format!("unknown fix {cell:?}")))?,
                );
                continue;
            }
            let name = REQUIRED_COLUMNS
                .iter()
                .chain(&OPTIONAL_COLUMNS)
                .nth(col)
                .copied()
                .unwrap_or("?");
            let x: f64 = cell
                .parse()
                .map_err(|_| record_err(i, here, format!("{name}: {cell:?} is not a number")))?;
            if !x.is_finite() {
                return Err(record_err(i, here, format!("{name}: not finite")));
            }
            v[col] = Some(x);
        }
        if n < self.columns.len() {
            return Err(record_err(
                i,
                here,
                format!("{n} fields, {} expected", self.columns.len()),
            ));
        }
        let req = |c: usize| v[c].unwrap_or(f64::NAN);
        let rec = TrajectoryRecord {
            time_gps_s: req(0),
            lat_deg: req(1),
            lon_deg: req(2),
            height_m: req(3),
            roll_deg: req(4),
            pitch_deg: req(5),
            yaw_deg: req(6),
            sigma_h_m: v[7],
            sigma_v_m: v[8],
            sigma_roll_deg: v[9],
            sigma_pitch_deg: v[10],
            sigma_yaw_deg: v[11],
            fix,
        };
        if !(-90.0..=90.0).contains(&rec.lat_deg) || !(-360.0..=360.0).contains(&rec.lon_deg) {
            return Err(record_err(
                i,
                here,
                "latitude or longitude out of range".into(),
            ));
        }
        Ok(rec)
    }
}

impl Iterator for Reader<'_> {
    type Item = Result<TrajectoryRecord>;

    fn next(&mut self) -> Option<Result<TrajectoryRecord>> {
        loop {
            let (i, raw) = self.lines.next()?;
            let here = self.offset;
            self.offset += raw.len() as u64 + 1;
            let text = match line_text(i, here, raw) {
                Ok(t) => t,
                Err(e) => {
                    self.stats.bad_checksums += 1;
                    return Some(Err(e));
                }
            };
            if is_skippable(text) {
                continue;
            }
            let r = self.parse(i, here, text);
            match r {
                Ok(_) => self.stats.frames += 1,
                Err(_) => self.stats.bad_checksums += 1,
            }
            return Some(r);
        }
    }
}

/// Reads a whole CSV trajectory; fails on the first bad line.
pub fn read(bytes: &[u8]) -> Result<Vec<TrajectoryRecord>> {
    Reader::new(bytes)?.collect()
}

/// Positions and attitudes of a CSV trajectory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Navigation {
    /// One fix per record.
    pub positions: Vec<PositionFix>,
    /// One attitude per record.
    pub attitudes: Vec<AttitudeSample>,
}

/// Reads a whole CSV trajectory into normalised records.
pub fn read_navigation(bytes: &[u8]) -> Result<Navigation> {
    let records = read(bytes)?;
    Ok(Navigation {
        positions: records.iter().map(TrajectoryRecord::position_fix).collect(),
        attitudes: records.iter().map(TrajectoryRecord::attitude).collect(),
    })
}

/// Writes a header and the records. Optional columns are written when any
/// record has a value for them; numbers in Rust's shortest round-trip form.
pub fn write(records: &[TrajectoryRecord], out: &mut String) {
    use std::fmt::Write;
    let opt = |r: &TrajectoryRecord| -> [Option<f64>; 5] {
        [
            r.sigma_h_m,
            r.sigma_v_m,
            r.sigma_roll_deg,
            r.sigma_pitch_deg,
            r.sigma_yaw_deg,
        ]
    };
    let mut used = [false; 6];
    for r in records {
        for (u, v) in used.iter_mut().zip(opt(r)) {
            *u |= v.is_some();
        }
        used[5] |= r.fix.is_some();
    }
    out.push_str(&REQUIRED_COLUMNS.join(","));
    for (name, u) in OPTIONAL_COLUMNS.iter().zip(used) {
        if u {
            out.push(',');
            out.push_str(name);
        }
    }
    out.push('\n');
    for r in records {
        let _ = write!(
            out,
            "{},{},{},{},{},{},{}",
            r.time_gps_s, r.lat_deg, r.lon_deg, r.height_m, r.roll_deg, r.pitch_deg, r.yaw_deg
        );
        for (v, u) in opt(r).into_iter().zip(used) {
            if u {
                out.push(',');
                if let Some(v) = v {
                    let _ = write!(out, "{v}");
                }
            }
        }
        if used[5] {
            out.push(',');
            out.push_str(r.fix.map_or("", FixQuality::name));
        }
        out.push('\n');
    }
}

/// What `lidar-georef info` reports about a CSV trajectory (format `csv`).
///
/// Records are counted as `RECORD` with their GPS times; lines that fail to
/// parse count as bad frames; fixes by quality; gaps in the record times.
/// Without a valid header the summary is empty but for one bad frame.
pub fn summarize(bytes: &[u8]) -> LogSummary {
    let mut s = LogSummary::new("csv");
    let Ok(mut reader) = Reader::new(bytes) else {
        s.framing.bad_checksums = 1;
        return s;
    };
    let mut times = Vec::new();
    for r in reader.by_ref().flatten() {
        s.count_message("RECORD", Some(r.time_gps_s));
        s.count_fix(r.fix.unwrap_or(FixQuality::RtkFixed));
        times.push(r.time_gps_s);
    }
    s.framing = reader.stats();
    if s.time_span_s.is_some() {
        s.time_base = Some(TimeBase::Gps);
    }
    s.gaps = LogSummary::find_gaps(&times, 0.0);
    s
}

/// Whether `bytes` look like a CSV trajectory: the first non-comment line
/// of the first 64 KiB is a valid header row.
pub fn looks_like(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(64 * 1024)];
    Reader::new(head).is_ok()
}

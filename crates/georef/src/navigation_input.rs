//! A drive's navigation read from its files: an MCAP session, or an IMU
//! log and a GNSS log, each recognised by content or by the format the rig
//! names, merged into one [`Navigation`].
//!
//! The merge rule: the IMU log gives the attitudes (and may give positions,
//! an INS solution); when the GNSS log is another file and holds positions,
//! they replace the IMU log's positions (the GNSS receiver's fixes are the
//! ones the rig's antenna lever arm and fix requirement describe). The GNSS
//! log's attitudes, if any, join the IMU log's.
//!
//! Files are opened through a [`LogOpener`], so that a caller may map them
//! into memory and release the pages behind the reading point
//! ([`LogFile::release_before`]); [`ReadWholeFile`] reads them whole.
//!
//! ```
//! use georef::navigation_input::{NavigationSettings, NavigationSource, ReadWholeFile, load_navigation};
//! let dir = std::env::temp_dir().join(format!("navigation_input_doc_{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let imu = dir.join("imu.csv");
//! std::fs::write(&imu, "time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg\n\
//!                       1300000000.0,50.0,14.0,250.0,0.0,0.0,90.0\n").unwrap();
//! let source = NavigationSource::Logs { imu: &imu, gnss: &imu };
//! let nav = load_navigation(source, &NavigationSettings::default(), &ReadWholeFile).unwrap();
//! assert_eq!((nav.attitudes.len(), nav.positions.len()), (1, 1));
//! assert_eq!(nav.formats["imu"], "csv");
//! # std::fs::remove_dir_all(&dir).unwrap();
//! ```

use std::path::Path;

use sensors::detect::Format;

use crate::error::{Error, Result};
use crate::navigation::{Navigation, read_log, read_session_with_progress};
use crate::rig::{GnssFormat, ImuFormat, Rig};

/// Bytes read from the navigation's resident set are released this far
/// behind the reading point of a session (its decoding context).
const RELEASE_LAG_BYTES: u64 = 16 << 20;

/// The bytes of one opened log or session file.
pub trait LogFile {
    /// The whole file.
    fn bytes(&self) -> &[u8];

    /// Says that the bytes before `upto` will not be read again soon (a
    /// memory-mapped file may drop those pages); the default does nothing.
    fn release_before(&self, upto: u64) {
        let _ = upto;
    }
}

impl LogFile for Vec<u8> {
    fn bytes(&self) -> &[u8] {
        self
    }
}

/// Opens the files the navigation is read from.
pub trait LogOpener {
    /// An opened file.
    type File: LogFile;

    /// Opens `path`.
    fn open(&self, path: &Path) -> std::io::Result<Self::File>;
}

/// Opens a file by reading it whole into memory.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadWholeFile;

impl LogOpener for ReadWholeFile {
    type File = Vec<u8>;

    fn open(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        std::fs::read(path)
    }
}

/// Where a drive's navigation is recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavigationSource<'a> {
    /// An MCAP session (DESIGN §6 raw channels, or a ROS 2 bag) holding the
    /// IMU and GNSS streams.
    Session(&'a Path),
    /// An IMU log and a GNSS log (the same path when one file holds both).
    Logs {
        /// The IMU log: attitudes, and an INS's positions if it has them.
        imu: &'a Path,
        /// The GNSS log: position fixes.
        gnss: &'a Path,
    },
}

/// How the navigation files are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NavigationSettings {
    /// The IMU log's format (rig `imu.format`); `None` = recognised by content.
    pub imu_format: Option<ImuFormat>,
    /// The GNSS log's format (rig `gnss.format`); `None` = recognised by content.
    pub gnss_format: Option<GnssFormat>,
    /// The GPS week of SBET logs (SBET counts seconds of the week only).
    pub sbet_week: Option<u32>,
}

impl NavigationSettings {
    /// The rig's log formats, with the GPS week of SBET logs.
    pub fn from_rig(rig: &Rig, sbet_week: Option<u32>) -> NavigationSettings {
        NavigationSettings {
            imu_format: rig.imu.format,
            gnss_format: rig.gnss.format,
            sbet_week,
        }
    }
}

/// The container or device format of an IMU log in the rig's format.
pub fn imu_log_format(format: ImuFormat) -> Format {
    match format {
        ImuFormat::Mip => Format::Mip,
        ImuFormat::Csv => Format::Csv,
        ImuFormat::Sbet => Format::Sbet,
        ImuFormat::Ros2 => Format::Mcap,
    }
}

/// The container or device format of a GNSS log in the rig's format.
pub fn gnss_log_format(format: GnssFormat) -> Format {
    match format {
        GnssFormat::Sbp => Format::Sbp,
        GnssFormat::Novatel => Format::Novatel,
        GnssFormat::Nmea => Format::Nmea,
        GnssFormat::Sbet => Format::Sbet,
        GnssFormat::Csv => Format::Csv,
        GnssFormat::Ros2 => Format::Mcap,
    }
}

/// Reads the navigation of one file: an MCAP session when `format` is
/// [`Format::Mcap`] or the file starts with the MCAP magic, otherwise a
/// device log in `format` (recognised by content when `None`).
///
/// Errors are [`Error::Open`] when the file cannot be opened and
/// [`Error::NavigationFile`] (naming the file) when it cannot be read.
pub fn read_navigation_file<O: LogOpener>(
    path: &Path,
    format: Option<Format>,
    sbet_week: Option<u32>,
    opener: &O,
) -> Result<Navigation> {
    let file = opener.open(path).map_err(|source| Error::Open {
        path: path.to_owned(),
        source,
    })?;
    let bytes = file.bytes();
    let nav = if format == Some(Format::Mcap)
        || sensors::detect::container_magic(bytes) == Some(Format::Mcap)
    {
        read_session_with_progress(bytes, &|done| {
            file.release_before(done.saturating_sub(RELEASE_LAG_BYTES))
        })
    } else {
        read_log(bytes, format, sbet_week)
    };
    nav.map_err(|source| Error::NavigationFile {
        path: path.to_owned(),
        source: Box::new(source),
    })
}

/// Reads a drive's navigation: the session's IMU and GNSS streams, or the
/// IMU log and the GNSS log merged by [`merge_imu_and_gnss`].
pub fn load_navigation<O: LogOpener>(
    source: NavigationSource<'_>,
    settings: &NavigationSettings,
    opener: &O,
) -> Result<Navigation> {
    match source {
        NavigationSource::Session(session) => {
            read_navigation_file(session, Some(Format::Mcap), settings.sbet_week, opener)
        }
        NavigationSource::Logs { imu, gnss } => {
            let imu_nav = read_navigation_file(
                imu,
                settings.imu_format.map(imu_log_format),
                settings.sbet_week,
                opener,
            )?;
            if gnss == imu {
                return Ok(imu_nav);
            }
            let gnss_nav = read_navigation_file(
                gnss,
                settings.gnss_format.map(gnss_log_format),
                settings.sbet_week,
                opener,
            )?;
            Ok(merge_imu_and_gnss(imu_nav, gnss_nav))
        }
    }
}

/// The navigation of an IMU log and of a separate GNSS log: the GNSS log's
/// positions, when it has any, replace the IMU log's (an INS's); everything
/// else (attitudes, formats, framing counts, untimed counts) is combined.
pub fn merge_imu_and_gnss(imu: Navigation, gnss: Navigation) -> Navigation {
    let mut nav = imu;
    if !gnss.positions.is_empty() {
        nav.positions.clear();
    }
    nav.merge(gnss);
    nav
}

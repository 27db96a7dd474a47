//! Scan data 0x2202: the 44-byte scan header and the 10-byte points, as a
//! zero-copy view ([`Scan`]) and as plain values ([`ScanFields`],
//! [`ScanPoint`]).

use zerocopy::FromBytes;

use crate::error::{Error, Result};
use crate::ntp::NtpTime;
use crate::raw::{SCAN_HEADER_SIZE, SCAN_POINT_SIZE, ScanHeader, ScanPointRecord};

/// Scanner status bits (scan header offset 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ScannerStatus(pub u16);

impl ScannerStatus {
    /// Motor on.
    pub const MOTOR_ON: u16 = 0x0001;
    /// Laser on.
    pub const LASER_ON: u16 = 0x0002;
    /// Set frequency reached.
    pub const FREQUENCY_REACHED: u16 = 0x0008;
    /// External sync signal detected.
    pub const EXTERNAL_SYNC: u16 = 0x0010;
    /// Sync OK.
    pub const SYNC_OK: u16 = 0x0020;
    /// Sync master (not slave).
    pub const SYNC_MASTER: u16 = 0x0040;
    /// Echo pulse width compensation on.
    pub const EPW_COMPENSATION: u16 = 0x0100;
    /// System compensation on.
    pub const SYSTEM_COMPENSATION: u16 = 0x0200;
    /// Start-pulse compensation on.
    pub const START_PULSE_COMPENSATION: u16 = 0x0400;
    /// Mounted upside down (FPGA 0x9604 and later).
    pub const UPSIDE_DOWN: u16 = 0x8000;

    /// Whether all bits of `mask` are set.
    pub fn has(self, mask: u16) -> bool {
        self.0 & mask == mask
    }
}

/// Mirror side of a scan (scan flag bit 10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MirrorSide {
    /// Front side (8-layer scanners: mirror tilted down).
    Front,
    /// Rear side (8-layer scanners: mirror tilted up).
    Rear,
}

/// Scan flags (scan header offset 42).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ScanFlags(pub u16);

impl ScanFlags {
    /// Ground labelling was run.
    pub const GROUND_LABELLED: u16 = 0x0001;
    /// Dirt labelling was run.
    pub const DIRT_LABELLED: u16 = 0x0002;
    /// Rain labelling was run.
    pub const RAIN_LABELLED: u16 = 0x0004;
    /// Mirror side bit (0 front, 1 rear).
    pub const MIRROR_SIDE: u16 = 0x0400;

    /// Whether all bits of `mask` are set.
    pub fn has(self, mask: u16) -> bool {
        self.0 & mask == mask
    }

    /// The mirror side that produced the scan.
    pub fn mirror_side(self) -> MirrorSide {
        if self.has(Self::MIRROR_SIDE) {
            MirrorSide::Rear
        } else {
            MirrorSide::Front
        }
    }
}

/// Point flags (point offset 1). Reserved bits are kept as they came.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct PointFlags(pub u8);

impl PointFlags {
    /// Transparent point (more echoes behind it).
    pub const TRANSPARENT: u8 = 0x01;
    /// Clutter: atmospheric (rain, fog, snow, spray).
    pub const CLUTTER: u8 = 0x02;
    /// Ground.
    pub const GROUND: u8 = 0x04;
    /// Dirt on the cover.
    pub const DIRT: u8 = 0x08;

    /// Transparent point.
    pub fn transparent(self) -> bool {
        self.0 & Self::TRANSPARENT != 0
    }
    /// Clutter (rain, fog).
    pub fn clutter(self) -> bool {
        self.0 & Self::CLUTTER != 0
    }
    /// Ground.
    pub fn ground(self) -> bool {
        self.0 & Self::GROUND != 0
    }
    /// Dirt.
    pub fn dirt(self) -> bool {
        self.0 & Self::DIRT != 0
    }
}

/// One scan point as plain values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ScanPoint {
    /// Layer, 0-based (0–3 on a 4-layer LUX; 0 is the lowest beam by default).
    pub layer: u8,
    /// Echo, 0-based (0–2).
    pub echo: u8,
    /// Point flags.
    pub flags: PointFlags,
    /// Horizontal angle in the scanner frame, ticks (positive = left).
    pub angle_ticks: i16,
    /// Radial distance, cm.
    pub distance_cm: u16,
    /// Echo pulse width, cm.
    pub echo_width_cm: u16,
    /// Reserved field (kept for a byte-exact round trip).
    pub reserved: u16,
}

impl ScanPoint {
    /// Plain values of a wire record.
    #[inline]
    pub fn from_record(r: &ScanPointRecord) -> Self {
        ScanPoint {
            layer: r.layer_echo & 0x0F,
            echo: r.layer_echo >> 4,
            flags: PointFlags(r.flags),
            angle_ticks: r.angle.get(),
            distance_cm: r.distance.get(),
            echo_width_cm: r.echo_pulse_width.get(),
            reserved: r.reserved.get(),
        }
    }

    /// The wire record (layer and echo are masked to their nibbles).
    pub fn to_record(&self) -> ScanPointRecord {
        ScanPointRecord {
            layer_echo: (self.layer & 0x0F) | (self.echo << 4),
            flags: self.flags.0,
            angle: self.angle_ticks.into(),
            distance: self.distance_cm.into(),
            echo_pulse_width: self.echo_width_cm.into(),
            reserved: self.reserved.into(),
        }
    }
}

/// A scan header as plain values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ScanFields {
    /// Scan number.
    pub scan_number: u16,
    /// Scanner status bits.
    pub status: ScannerStatus,
    /// Sync phase offset, units of 409.6 ns.
    pub sync_phase_offset: u16,
    /// Time of the first measurement.
    pub start_time: NtpTime,
    /// Time of the last measurement.
    pub end_time: NtpTime,
    /// Angle ticks per rotation (11520 on a LUX).
    pub ticks_per_rotation: u16,
    /// Start angle, ticks.
    pub start_angle: i16,
    /// End angle, ticks.
    pub end_angle: i16,
    /// Mounting yaw, pitch, roll, ticks (informative).
    pub mounting_ypr_ticks: [i16; 3],
    /// Mounting x, y, z in the vehicle frame, cm (informative).
    pub mounting_xyz_cm: [i16; 3],
    /// Scan flags.
    pub flags: ScanFlags,
}

impl ScanFields {
    /// Plain values of a wire header; the point count is not part of them.
    pub fn from_header(h: &ScanHeader) -> Self {
        ScanFields {
            scan_number: h.scan_number.get(),
            status: ScannerStatus(h.scanner_status.get()),
            sync_phase_offset: h.sync_phase_offset.get(),
            start_time: NtpTime(h.start_time.get()),
            end_time: NtpTime(h.end_time.get()),
            ticks_per_rotation: h.ticks_per_rotation.get(),
            start_angle: h.start_angle.get(),
            end_angle: h.end_angle.get(),
            mounting_ypr_ticks: [
                h.mounting_yaw.get(),
                h.mounting_pitch.get(),
                h.mounting_roll.get(),
            ],
            mounting_xyz_cm: [h.mounting_x.get(), h.mounting_y.get(), h.mounting_z.get()],
            flags: ScanFlags(h.flags.get()),
        }
    }

    /// The wire header for `point_count` points.
    pub fn to_header(&self, point_count: u16) -> ScanHeader {
        ScanHeader {
            scan_number: self.scan_number.into(),
            scanner_status: self.status.0.into(),
            sync_phase_offset: self.sync_phase_offset.into(),
            start_time: self.start_time.0.into(),
            end_time: self.end_time.0.into(),
            ticks_per_rotation: self.ticks_per_rotation.into(),
            start_angle: self.start_angle.into(),
            end_angle: self.end_angle.into(),
            point_count: point_count.into(),
            mounting_yaw: self.mounting_ypr_ticks[0].into(),
            mounting_pitch: self.mounting_ypr_ticks[1].into(),
            mounting_roll: self.mounting_ypr_ticks[2].into(),
            mounting_x: self.mounting_xyz_cm[0].into(),
            mounting_y: self.mounting_xyz_cm[1].into(),
            mounting_z: self.mounting_xyz_cm[2].into(),
            flags: self.flags.0.into(),
        }
    }
}

/// A scan (0x2202 payload): header and point list, borrowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scan<'a> {
    header: &'a ScanHeader,
    points: &'a [ScanPointRecord],
}

impl<'a> Scan<'a> {
    /// Views a 0x2202 payload, checking `payload.len() == 44 + 10·N` and a
    /// non-zero tick count. `offset` is where the payload starts in the input.
    ///
    /// ```
    /// let cut = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
    ///     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_payload_cut139.bin")).unwrap();
    /// let err = ibeo::Scan::parse(&cut, 0).unwrap_err();
    /// assert!(err.to_string().contains("740 points need 7444"));
    /// ```
    pub fn parse(payload: &'a [u8], offset: u64) -> Result<Self> {
        let (header, rest) =
            ScanHeader::ref_from_prefix(payload).map_err(|_| Error::Truncated {
                what: "scan header",
                offset,
                needed: SCAN_HEADER_SIZE,
                available: payload.len(),
            })?;
        let n = header.point_count.get();
        let expected = SCAN_HEADER_SIZE + SCAN_POINT_SIZE * usize::from(n);
        if payload.len() != expected {
            let have = rest.len();
            let detail = if payload.len() < expected {
                let whole = have / SCAN_POINT_SIZE;
                let cut_at = offset + (SCAN_HEADER_SIZE + whole * SCAN_POINT_SIZE) as u64;
                if have % SCAN_POINT_SIZE == 0 {
                    format!("the payload ends after point {whole}, at byte {cut_at}")
                } else {
                    format!(
                        "the payload ends inside point {whole} ({} of its 10 bytes, from byte {cut_at})",
                        have % SCAN_POINT_SIZE
                    )
                }
            } else {
                format!(
                    "{} bytes follow the last point, from byte {}",
                    payload.len() - expected,
                    offset + expected as u64
                )
            };
            return Err(Error::ScanSize {
                offset,
                scan_number: header.scan_number.get(),
                points: n,
                expected,
                found: payload.len(),
                detail,
            });
        }
        if header.ticks_per_rotation.get() == 0 {
            return Err(Error::ZeroTicksPerRotation {
                offset,
                scan_number: header.scan_number.get(),
            });
        }
        let points = <[ScanPointRecord]>::ref_from_bytes(rest).map_err(|_| Error::Truncated {
            what: "scan points",
            offset: offset + SCAN_HEADER_SIZE as u64,
            needed: expected - SCAN_HEADER_SIZE,
            available: rest.len(),
        })?;
        Ok(Scan { header, points })
    }

    /// The raw scan header.
    pub fn header(&self) -> &'a ScanHeader {
        self.header
    }

    /// The raw point records.
    pub fn records(&self) -> &'a [ScanPointRecord] {
        self.points
    }

    /// The header as plain values.
    pub fn fields(&self) -> ScanFields {
        ScanFields::from_header(self.header)
    }

    /// Scan number.
    pub fn scan_number(&self) -> u16 {
        self.header.scan_number.get()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the scan has no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points as plain values, in wire order.
    pub fn points(&self) -> impl ExactSizeIterator<Item = ScanPoint> + 'a {
        self.points.iter().map(ScanPoint::from_record)
    }

    /// The point at `i`, if any.
    pub fn point(&self, i: usize) -> Option<ScanPoint> {
        self.points.get(i).map(ScanPoint::from_record)
    }
}

//! One Ibeo message: the 24-byte header and the payload it frames, borrowed
//! from the input, and the typed payloads a LUX sends.

use zerocopy::{FromBytes, IntoBytes};

use crate::error::{Error, Result};
use crate::ntp::NtpTime;
use crate::raw::{MAGIC, MESSAGE_HEADER_SIZE, MessageHeader};
use crate::scan::Scan;
use crate::status::{ErrorWarning, VehicleState};

/// Data type ids (header offset 14) this crate names.
pub mod data_type {
    /// Command, host → LUX.
    pub const COMMAND: u16 = 0x2010;
    /// Command reply, LUX → host.
    pub const COMMAND_REPLY: u16 = 0x2020;
    /// Errors and warnings (LUX).
    pub const ERROR_WARNING: u16 = 0x2030;
    /// Scan data (LUX, SICK LD-MRS).
    pub const SCAN: u16 = 0x2202;
    /// Object data (LUX).
    pub const OBJECTS: u16 = 0x2221;
    /// Vehicle state, basic (LUX).
    pub const VEHICLE_STATE: u16 = 0x2805;
    /// `.idc` trailer.
    pub const IDC_TRAILER: u16 = 0x6120;
    /// `.idc` frame index.
    pub const IDC_FRAME_INDEX: u16 = 0x6130;

    /// A short name for a data type, for summaries.
    pub fn name(id: u16) -> &'static str {
        match id {
            COMMAND => "command 0x2010",
            COMMAND_REPLY => "command reply 0x2020",
            ERROR_WARNING => "errors/warnings 0x2030",
            SCAN => "scan 0x2202",
            0x2204 | 0x2205 | 0x2208 | 0x2209 => "scan (ECU/Scala)",
            OBJECTS => "objects 0x2221",
            VEHICLE_STATE => "vehicle state 0x2805",
            IDC_TRAILER => "idc trailer 0x6120",
            IDC_FRAME_INDEX => "idc frame index 0x6130",
            _ => "other",
        }
    }
}

/// A framed message: header and payload, borrowed from the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Message<'a> {
    header: &'a MessageHeader,
    payload: &'a [u8],
    offset: u64,
}

impl<'a> Message<'a> {
    /// Views the message at the start of `bytes`: checks the magic word and
    /// that the declared payload is present; bytes after it are ignored.
    /// `offset` is where `bytes` starts in the input (for error messages).
    ///
    /// ```
    /// let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
    ///     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
    /// let msg = ibeo::Message::parse(&bytes, 0).unwrap();
    /// assert_eq!(msg.data_type(), ibeo::data_type::SCAN);
    /// assert_eq!(msg.scan().unwrap().scan_number(), 936);
    /// ```
    pub fn parse(bytes: &'a [u8], offset: u64) -> Result<Self> {
        let (header, rest) =
            MessageHeader::ref_from_prefix(bytes).map_err(|_| Error::Truncated {
                what: "message header",
                offset,
                needed: MESSAGE_HEADER_SIZE,
                available: bytes.len(),
            })?;
        if header.magic.get() != MAGIC {
            return Err(Error::BadMagic {
                offset,
                found: header.magic.get(),
            });
        }
        let declared = header.size.get();
        let payload = usize::try_from(declared)
            .ok()
            .and_then(|n| rest.get(..n))
            .ok_or(Error::MessageCut {
                offset,
                declared,
                available: rest.len(),
            })?;
        Ok(Message {
            header,
            payload,
            offset,
        })
    }

    /// The raw header.
    pub fn header(&self) -> &'a MessageHeader {
        self.header
    }

    /// The 24 header bytes as they were in the input (big-endian).
    pub fn header_bytes(&self) -> &'a [u8] {
        self.header.as_bytes()
    }

    /// The payload (the header's `size` bytes after it).
    pub fn payload(&self) -> &'a [u8] {
        self.payload
    }

    /// Byte offset of the header in the input.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// Byte offset of the payload in the input.
    pub fn payload_offset(&self) -> u64 {
        self.offset + MESSAGE_HEADER_SIZE as u64
    }

    /// Header plus payload, bytes.
    pub fn len(&self) -> usize {
        MESSAGE_HEADER_SIZE + self.payload.len()
    }

    /// Whether the payload is empty.
    pub fn is_empty(&self) -> bool {
        self.payload.is_empty()
    }

    /// The data type (0x2202 scan, ...; see [`data_type`]).
    pub fn data_type(&self) -> u16 {
        self.header.data_type.get()
    }

    /// The device id (0 from a bare LUX).
    pub fn device_id(&self) -> u8 {
        self.header.device_id
    }

    /// Payload size of the previous message as recorded in this header, bytes.
    pub fn previous_size(&self) -> u32 {
        self.header.previous_size.get()
    }

    /// When the message was created (not when its scan was measured).
    pub fn ntp_time(&self) -> NtpTime {
        NtpTime(self.header.ntp_time.get())
    }

    /// The payload as a scan (0x2202), checking `size == 44 + 10·N`.
    pub fn scan(&self) -> Result<Scan<'a>> {
        self.expect_type(data_type::SCAN)?;
        Scan::parse(self.payload, self.payload_offset())
    }

    /// The payload as errors and warnings (0x2030).
    pub fn error_warning(&self) -> Result<ErrorWarning> {
        self.expect_type(data_type::ERROR_WARNING)?;
        ErrorWarning::parse(self.payload, self.payload_offset())
    }

    /// The payload as a vehicle state (0x2805).
    pub fn vehicle_state(&self) -> Result<VehicleState> {
        self.expect_type(data_type::VEHICLE_STATE)?;
        VehicleState::parse(self.payload, self.payload_offset())
    }

    /// The payload decoded by its data type; unknown types are
    /// [`Payload::Other`] (skipped by their size).
    pub fn decode(&self) -> Result<Payload<'a>> {
        Ok(match self.data_type() {
            data_type::SCAN => Payload::Scan(self.scan()?),
            data_type::ERROR_WARNING => Payload::ErrorWarning(self.error_warning()?),
            data_type::VEHICLE_STATE => Payload::VehicleState(self.vehicle_state()?),
            other => Payload::Other(other),
        })
    }

    fn expect_type(&self, expected: u16) -> Result<()> {
        let found = self.data_type();
        if found == expected {
            Ok(())
        } else {
            Err(Error::WrongDataType {
                offset: self.offset,
                expected,
                found,
            })
        }
    }
}

/// A message's payload decoded by its data type.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Payload<'a> {
    /// Scan data 0x2202.
    Scan(Scan<'a>),
    /// Errors and warnings 0x2030.
    ErrorWarning(ErrorWarning),
    /// Vehicle state 0x2805.
    VehicleState(VehicleState),
    /// Any other data type (its id); the payload is left as bytes.
    Other(u16),
}

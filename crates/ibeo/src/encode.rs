//! Encoders for every message this crate decodes, for round-trip tests, the
//! simulator and `.idc` writing.

use zerocopy::IntoBytes;

use crate::error::{Error, Result};
use crate::message::data_type;
use crate::ntp::NtpTime;
use crate::raw::{MAGIC, MESSAGE_HEADER_SIZE, MessageHeader};
use crate::scan::{ScanFields, ScanPoint};
use crate::status::{ErrorWarning, VehicleState};

/// The header fields of a message other than magic and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct HeaderFields {
    /// Payload size of the previous message (0 in live data).
    pub previous_size: u32,
    /// Reserved byte (0).
    pub reserved: u8,
    /// Device id (0 from a bare LUX).
    pub device_id: u8,
    /// Data type.
    pub data_type: u16,
    /// When the message was created.
    pub ntp_time: NtpTime,
}

impl HeaderFields {
    /// The fields of a decoded header.
    pub fn from_header(h: &MessageHeader) -> Self {
        HeaderFields {
            previous_size: h.previous_size.get(),
            reserved: h.reserved,
            device_id: h.device_id,
            data_type: h.data_type.get(),
            ntp_time: NtpTime(h.ntp_time.get()),
        }
    }
}

/// Appends a message (24-byte header, then `payload`) to `out`.
pub fn encode_message(out: &mut Vec<u8>, fields: &HeaderFields, payload: &[u8]) -> Result<()> {
    let size = u32::try_from(payload.len())
        .map_err(|_| Error::Encode(format!("payload of {} bytes", payload.len())))?;
    let header = MessageHeader {
        magic: MAGIC.into(),
        previous_size: fields.previous_size.into(),
        size: size.into(),
        reserved: fields.reserved,
        device_id: fields.device_id,
        data_type: fields.data_type.into(),
        ntp_time: fields.ntp_time.0.into(),
    };
    out.reserve(MESSAGE_HEADER_SIZE + payload.len());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(payload);
    Ok(())
}

/// Appends a 0x2202 scan payload (44-byte header, 10 bytes per point) to `out`.
pub fn encode_scan_payload(
    out: &mut Vec<u8>,
    fields: &ScanFields,
    points: &[ScanPoint],
) -> Result<()> {
    let n = u16::try_from(points.len())
        .map_err(|_| Error::Encode(format!("{} points in one scan (max 65535)", points.len())))?;
    out.extend_from_slice(fields.to_header(n).as_bytes());
    for p in points {
        out.extend_from_slice(p.to_record().as_bytes());
    }
    Ok(())
}

/// Appends a 0x2030 payload to `out`.
pub fn encode_error_warning_payload(out: &mut Vec<u8>, e: &ErrorWarning) {
    out.extend_from_slice(e.to_record().as_bytes());
}

/// Appends a 0x2805 payload to `out`.
pub fn encode_vehicle_state_payload(out: &mut Vec<u8>, v: &VehicleState) {
    out.extend_from_slice(v.to_record().as_bytes());
}

/// Writes a chain of messages as an `.idc` file does: each header records
/// the previous payload size.
#[derive(Debug, Clone, Default)]
pub struct MessageChain {
    previous_size: u32,
    device_id: u8,
    live: bool,
    payload: Vec<u8>,
}

impl MessageChain {
    /// A chain for a file: previous sizes recorded.
    pub fn file(device_id: u8) -> Self {
        MessageChain {
            device_id,
            ..Default::default()
        }
    }

    /// A chain for a live stream: previous sizes 0, as a LUX sends them.
    pub fn live(device_id: u8) -> Self {
        MessageChain {
            device_id,
            live: true,
            ..Default::default()
        }
    }

    fn push(&mut self, out: &mut Vec<u8>, data_type: u16, time: NtpTime) -> Result<()> {
        let fields = HeaderFields {
            previous_size: if self.live { 0 } else { self.previous_size },
            reserved: 0,
            device_id: self.device_id,
            data_type,
            ntp_time: time,
        };
        encode_message(out, &fields, &self.payload)?;
        self.previous_size = self.payload.len() as u32;
        self.payload.clear();
        Ok(())
    }

    /// Appends a scan message, stamped `time` (its send time).
    pub fn scan(
        &mut self,
        out: &mut Vec<u8>,
        time: NtpTime,
        fields: &ScanFields,
        points: &[ScanPoint],
    ) -> Result<()> {
        let mut payload = std::mem::take(&mut self.payload);
        encode_scan_payload(&mut payload, fields, points)?;
        self.payload = payload;
        self.push(out, data_type::SCAN, time)
    }

    /// Appends an errors-and-warnings message.
    pub fn error_warning(
        &mut self,
        out: &mut Vec<u8>,
        time: NtpTime,
        e: &ErrorWarning,
    ) -> Result<()> {
        encode_error_warning_payload(&mut self.payload, e);
        self.push(out, data_type::ERROR_WARNING, time)
    }

    /// Appends a vehicle-state message.
    pub fn vehicle_state(
        &mut self,
        out: &mut Vec<u8>,
        time: NtpTime,
        v: &VehicleState,
    ) -> Result<()> {
        encode_vehicle_state_payload(&mut self.payload, v);
        self.push(out, data_type::VEHICLE_STATE, time)
    }
}

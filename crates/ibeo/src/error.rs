//! The crate's one error type.

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong while viewing, framing, decoding or encoding Ibeo data.
///
/// Every offset is a byte offset into the input the caller handed over (the
/// `.idc` file, the reassembled TCP stream, or the payload itself when a
/// payload was parsed on its own).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Fewer bytes than a fixed-size structure needs.
    #[error("{what} at byte {offset}: {available} bytes, needs {needed}")]
    Truncated {
        /// The structure: "message header", "scan header", ...
        what: &'static str,
        /// Byte offset of the structure.
        offset: u64,
        /// Bytes the structure needs.
        needed: usize,
        /// Bytes present.
        available: usize,
    },
    /// A message header does not start with the magic word 0xAFFEC0C2.
    #[error("message header at byte {offset}: magic word {found:#010x}, expected 0xaffec0c2")]
    BadMagic {
        /// Byte offset of the header.
        offset: u64,
        /// The first four bytes, big-endian.
        found: u32,
    },
    /// A message's payload is shorter than its header's size field says.
    #[error(
        "message at byte {offset}: header declares a {declared}-byte payload, only {available} bytes follow"
    )]
    MessageCut {
        /// Byte offset of the message header.
        offset: u64,
        /// Payload size from the header, bytes.
        declared: u32,
        /// Bytes after the header.
        available: usize,
    },
    /// A scan's payload size disagrees with its point count (`44 + 10·N`).
    #[error(
        "scan {scan_number} (payload at byte {offset}): {found} bytes, but {points} points need {expected}; {detail}"
    )]
    ScanSize {
        /// Byte offset of the scan payload.
        offset: u64,
        /// Scan number from the scan header.
        scan_number: u16,
        /// Point count from the scan header.
        points: u16,
        /// `44 + 10·points`, bytes.
        expected: usize,
        /// Payload size, bytes.
        found: usize,
        /// Where the payload ends relative to the point list.
        detail: String,
    },
    /// A scan header says 0 angle ticks per rotation.
    #[error("scan {scan_number} (payload at byte {offset}): 0 angle ticks per rotation")]
    ZeroTicksPerRotation {
        /// Byte offset of the scan payload.
        offset: u64,
        /// Scan number from the scan header.
        scan_number: u16,
    },
    /// A fixed-size payload (0x2030, 0x2805) has another size.
    #[error("{what} payload at byte {offset}: {found} bytes, expected {expected}")]
    PayloadSize {
        /// The message: "errors and warnings 0x2030", ...
        what: &'static str,
        /// Byte offset of the payload.
        offset: u64,
        /// Required size, bytes.
        expected: usize,
        /// Size found, bytes.
        found: usize,
    },
    /// A message is not of the data type the caller asked for.
    #[error("message at byte {offset}: data type {found:#06x}, expected {expected:#06x}")]
    WrongDataType {
        /// Byte offset of the message header.
        offset: u64,
        /// The type wanted.
        expected: u16,
        /// The type found.
        found: u16,
    },
    /// Something cannot be encoded (too many points, a payload over 4 GiB, ...).
    #[error("cannot encode: {0}")]
    Encode(String),
}

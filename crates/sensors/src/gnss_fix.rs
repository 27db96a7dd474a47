//! The fix quality one recorded GNSS message reports, for status displays
//! of a live recording (the last fix seen), without assembling epochs.

use crate::mcap::SessionStream;
use crate::nmea::{self, Nmea};
use crate::records::FixQuality;
use crate::sbp::{self, SbpFrame, SbpNavMessage};

/// The fix quality of one message of a session's GNSS `stream`: an SBP
/// `MSG_POS_LLH` or `MSG_BASELINE_NED` frame (its current flags), or an
/// NMEA GGA sentence; `None` for any other message, stream, or bytes that
/// do not parse.
///
/// ```
/// use sensors::gnss_fix::fix_quality;
/// use sensors::mcap::SessionStream;
/// let gga = b"$GPGGA,120000.00,5000.0000,N,01400.0000,E,4,12,0.8,250.0,M,0.0,M,,*56\r\n";
/// assert_eq!(fix_quality(&SessionStream::Nmea, gga), Some(sensors::FixQuality::RtkFixed));
/// assert_eq!(fix_quality(&SessionStream::Sbp, gga), None);
/// ```
pub fn fix_quality(stream: &SessionStream, message: &[u8]) -> Option<FixQuality> {
    match stream {
        SessionStream::Sbp => {
            let frame = SbpFrame::parse(message, 0).ok()?;
            match SbpNavMessage::decode(&frame).ok()?? {
                SbpNavMessage::PosLlh(m) => sbp::fix_quality_current(m.flags),
                SbpNavMessage::BaselineNed(m) => sbp::fix_quality_current(m.flags),
                _ => None,
            }
        }
        SessionStream::Nmea => {
            let sentence = nmea::Framer::new(message).next()?;
            match nmea::decode(&sentence).ok()?? {
                Nmea::Gga(g) => Some(g.fix_quality()),
                _ => None,
            }
        }
        _ => None,
    }
}

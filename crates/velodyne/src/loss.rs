//! Packet loss and spin rate of a live data packet stream, from the packets
//! themselves: each data packet carries the time of its first firing (µs past
//! the hour), and consecutive packets of a sensor are one packet period apart
//! ([`crate::FiringTiming::packet_period_us`]), so a longer step between two
//! timestamps reveals the packets lost in between (in the network, the
//! kernel or the receiver).
//!
//! ```
//! use velodyne::Model;
//! use velodyne::loss::PacketStreamMonitor;
//! let mut monitor = PacketStreamMonitor::new(Model::Vlp16);
//! let period = 1327.104; // VLP-16, single return, µs
//! for i in [0u32, 1, 2, 5, 6] {
//!     // Packets 3 and 4 never arrived.
//!     monitor.observe((f64::from(i) * period) as u32, 0x37, 100 * i as u16);
//! }
//! assert_eq!(monitor.lost_packets(), 2);
//! assert_eq!(monitor.packets(), 5);
//! ```

use crate::clock::US_PER_HOUR;
use crate::model::{Model, ReturnMode};

/// Counts lost packets and estimates the spin rate from data packet headers.
#[derive(Debug, Clone)]
pub struct PacketStreamMonitor {
    model: Model,
    last: Option<(u32, u16)>,
    packets: u64,
    lost: u64,
    gaps: u64,
    out_of_order: u64,
    /// Sum of azimuth advance (centidegrees) and time (µs) for the rpm estimate.
    azimuth_sum_cdeg: f64,
    time_sum_us: f64,
}

impl PacketStreamMonitor {
    /// A monitor for a sensor model (its firing timing gives the packet period).
    pub fn new(model: Model) -> Self {
        PacketStreamMonitor {
            model,
            last: None,
            packets: 0,
            lost: 0,
            gaps: 0,
            out_of_order: 0,
            azimuth_sum_cdeg: 0.0,
            time_sum_us: 0.0,
        }
    }

    /// Takes the next packet's timestamp (µs past the hour), return mode
    /// byte and first block azimuth (centidegrees).
    pub fn observe(&mut self, timestamp_us: u32, return_mode_byte: u8, azimuth_cdeg: u16) {
        self.packets += 1;
        let dual = ReturnMode::from_byte(return_mode_byte).is_dual();
        let period = self.model.timing().packet_period_us(dual);
        if let Some((t0, a0)) = self.last {
            // Step forward across the top of the hour.
            let step = if timestamp_us >= t0 {
                f64::from(timestamp_us - t0)
            } else {
                f64::from(US_PER_HOUR - t0) + f64::from(timestamp_us)
            };
            if step > 0.5 * f64::from(US_PER_HOUR) {
                // Far more than any gap: a packet from the past.
                self.out_of_order += 1;
            } else {
                let missing = (step / period).round() - 1.0;
                if missing >= 1.0 {
                    self.lost += missing as u64;
                    self.gaps += 1;
                } else if step > 0.0 {
                    let advance = (i32::from(azimuth_cdeg) - i32::from(a0)).rem_euclid(36_000);
                    self.azimuth_sum_cdeg += f64::from(advance);
                    self.time_sum_us += step;
                }
            }
        }
        self.last = Some((timestamp_us, azimuth_cdeg));
    }

    /// Packets observed.
    pub fn packets(&self) -> u64 {
        self.packets
    }

    /// Packets missing between the observed ones (from timestamp gaps).
    pub fn lost_packets(&self) -> u64 {
        self.lost
    }

    /// Gaps (one or more packets missing in a row).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Packets whose timestamp went back (reordered or repeated).
    pub fn out_of_order_packets(&self) -> u64 {
        self.out_of_order
    }

    /// Spin rate from the azimuth advance per time between consecutive
    /// packets, revolutions per minute (`None` before two packets).
    pub fn rpm(&self) -> Option<f64> {
        (self.time_sum_us > 0.0)
            .then(|| self.azimuth_sum_cdeg / 36_000.0 / (self.time_sum_us * 1e-6) * 60.0)
    }
}

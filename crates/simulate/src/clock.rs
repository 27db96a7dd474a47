//! Sensor clocks and the transport of messages to the host.

use crate::rng::SplitMix64;
use crate::scene::{HostClockConfig, SensorClockConfig};

/// A sensor clock: `reading(τ) = τ + offset + skew·τ`, τ the true time since
/// the start of the simulation, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorClock {
    /// Offset at τ = 0, seconds.
    pub offset_s: f64,
    /// Rate error (dimensionless; 1 ppm = 1e-6).
    pub skew: f64,
}

impl SensorClock {
    /// The clock of a `[clocks.*]` table.
    pub fn from_config(c: &SensorClockConfig) -> Self {
        SensorClock {
            offset_s: c.offset_s,
            skew: c.skew_ppm * 1e-6,
        }
    }

    /// What the clock reads at true time τ (seconds since the start, on the
    /// GPS scale: add the start's GPS time for absolute readings).
    pub fn reading(&self, tau: f64) -> f64 {
        tau + self.offset_s + self.skew * tau
    }

    /// The true time τ at which the clock reads `reading`.
    pub fn true_time(&self, reading: f64) -> f64 {
        (reading - self.offset_s) / (1.0 + self.skew)
    }
}

/// Delivery of one stream's messages to the host: latency, jitter, FIFO
/// order, host clock; yields host receive times in ns since the UNIX epoch.
#[derive(Debug, Clone)]
pub struct Transport {
    latency_s: f64,
    jitter_mean_s: f64,
    host: HostClockConfig,
    /// UNIX time of τ = 0 in ns (true UTC).
    unix_start_ns: i64,
    rng: SplitMix64,
    last_ns: i64,
}

impl Transport {
    /// A transport for one stream.
    pub fn new(
        c: &SensorClockConfig,
        host: HostClockConfig,
        unix_start_ns: i64,
        rng: SplitMix64,
    ) -> Self {
        Transport {
            latency_s: c.latency_s,
            jitter_mean_s: c.jitter_mean_s,
            host,
            unix_start_ns,
            rng,
            last_ns: i64::MIN,
        }
    }

    /// Host receive time (ns since the UNIX epoch, host clock) of a message
    /// that left the sensor at true time `tau_emit`.
    pub fn receive_ns(&mut self, tau_emit: f64) -> i64 {
        let tau = tau_emit + self.latency_s + self.rng.exponential(self.jitter_mean_s);
        let host = tau + self.host.offset_s + self.host.skew_ppm * 1e-6 * tau;
        let ns = self.unix_start_ns + (host * 1e9).round() as i64;
        let ns = ns.max(self.last_ns);
        self.last_ns = ns;
        ns
    }
}

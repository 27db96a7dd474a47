//! The simulated Ibeo LUX 4 (scene `[lux]`, see [`LuxSimConfig`]): every
//! layer firing of the mirror's sweep cast against the world at its exact
//! time from the exact pose, encoded as 0x2202 scans with the `ibeo`
//! crate's encoder.

use ibeo::encode::MessageChain;
use ibeo::{NtpTime, PointFlags, ScanFields, ScanFlags, ScanPoint, ScannerStatus};
use nalgebra::{UnitQuaternion, Vector3};

use super::{Simulation, TimedMessage, TruthPoint, v3};
use crate::clock::SensorClock;
use crate::error::{Error, Result};
use crate::rng::SplitMix64;
use crate::scene::LuxSimConfig;
use crate::world::Ray;

/// Angle ticks per mirror rotation (1/32°).
pub const LUX_TICKS_PER_ROTATION: u16 = 11_520;
/// Layers 2 and 3 fire only at angles within this range, ticks (+35°…−50°).
pub const LUX_FOUR_LAYER_TICKS: (i32, i32) = (1120, -1600);
/// Elevation of a LUX layer (0 lowest), radians: (layer − 1.5) · 0.8°.
pub fn lux_elevation_rad(layer: u8) -> f64 {
    ((f64::from(layer) - 1.5) * ibeo::points::LAYER_SPACING_DEG).to_radians()
}

const STREAM_LUX: u64 = 9;
const STREAM_LUX_LINK: u64 = 10;

/// One simulated scan.
#[derive(Debug, Clone, PartialEq)]
pub struct LuxScan {
    /// Its header fields (NTP times on the LUX clock).
    pub fields: ScanFields,
    /// Its points, in firing order (falling angle).
    pub points: Vec<ScanPoint>,
    /// When the message was sent (header time): the scan's end, LUX clock.
    pub sent: NtpTime,
    /// Host receive time, ns since the UNIX epoch (host clock).
    pub host_receive_ns: i64,
    /// True GPS time of its last measurement, seconds.
    pub end_gps_s: f64,
}

/// What the LUX produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LuxLogs {
    /// The scans, in order.
    pub scans: Vec<LuxScan>,
    /// The true point of every return: `laser` = layer, the key (layer, time).
    pub truth: Vec<TruthPoint>,
    /// Layer firings cast (returned or not).
    pub firings: u64,
}

impl LuxLogs {
    /// The scans as an `.idc` file: one message each, previous sizes chained.
    pub fn idc_bytes(&self) -> Result<Vec<u8>> {
        let mut chain = MessageChain::file(0);
        let mut out = Vec::new();
        for s in &self.scans {
            chain
                .scan(&mut out, s.sent, &s.fields, &s.points)
                .map_err(|e| Error::Truth(format!("LUX scan encoding: {e}")))?;
        }
        Ok(out)
    }

    /// The scans as the LUX sends them over TCP (previous sizes 0), one
    /// message each with its host receive time.
    pub fn messages(&self) -> Result<Vec<TimedMessage>> {
        let mut chain = MessageChain::live(0);
        self.scans
            .iter()
            .map(|s| {
                let mut bytes = Vec::new();
                chain
                    .scan(&mut bytes, s.sent, &s.fields, &s.points)
                    .map_err(|e| Error::Truth(format!("LUX scan encoding: {e}")))?;
                Ok(TimedMessage {
                    host_receive_ns: s.host_receive_ns,
                    true_time_gps_s: s.end_gps_s,
                    bytes,
                })
            })
            .collect()
    }
}

impl Simulation {
    /// The true LUX optical centre and orientation (LUX frame → ENU) at `tau`.
    pub fn true_lux_pose(&self, tau: f64) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
        let lux = self.scene.lux.as_ref()?;
        let pose = self.true_pose(tau);
        let mount = georef::rig::mount_rotation(lux.mount_rpy_deg);
        Some((
            pose.to_world(&v3(lux.lever_arm_m)),
            pose.orientation * UnitQuaternion::from_rotation_matrix(&mount),
        ))
    }

    /// NTP time of a LUX clock reading (seconds after the start, GPS scale
    /// offset by the clock's error): UTC of the start + reading.
    fn lux_ntp(&self, reading_s: f64) -> NtpTime {
        let whole = self.unix_start_ns.div_euclid(1_000_000_000);
        let rest = self.unix_start_ns.rem_euclid(1_000_000_000) as f64 * 1e-9 + reading_s;
        let extra = rest.floor();
        let seconds = whole + extra as i64 + ibeo::ntp::NTP_UNIX_OFFSET_S as i64;
        let fraction = ((rest - extra) * 4_294_967_296.0)
            .round()
            .min(4_294_967_295.0);
        NtpTime::new(
            seconds.clamp(0, i64::from(u32::MAX)) as u32,
            fraction as u32,
        )
    }

    /// Simulates the LUX: one scan per mirror revolution, every layer pair
    /// fired at its angle step, the true point of every return.
    pub fn simulate_lux(&self) -> LuxLogs {
        let Some(cfg) = self.scene.lux else {
            return LuxLogs::default();
        };
        self.simulate_lux_with(&cfg)
    }

    fn simulate_lux_with(&self, cfg: &LuxSimConfig) -> LuxLogs {
        let clock = SensorClock::from_config(&cfg.clock);
        let mut link = crate::clock::Transport::new(
            &cfg.clock,
            self.scene.clocks.host,
            self.unix_start_ns,
            SplitMix64::for_stream(self.scene.seed, STREAM_LUX_LINK),
        );
        let mut rng = SplitMix64::for_stream(self.scene.seed, STREAM_LUX);
        let tpr = f64::from(LUX_TICKS_PER_ROTATION);
        let rate = cfg.scan_rate_hz;
        let step = (8.0 * rate / 12.5).round() as i32; // ticks between firings
        let start = (cfg.start_angle_deg * 32.0).round() as i32;
        let end = (cfg.end_angle_deg * 32.0).round() as i32;
        let mount = georef::rig::mount_rotation(cfg.mount_rpy_deg);
        let mount_q = UnitQuaternion::from_rotation_matrix(&mount);
        let lever = v3(cfg.lever_arm_m);
        let elevations: [(f64, f64); 4] = [0u8, 1, 2, 3].map(|l| lux_elevation_rad(l).sin_cos());
        let status = ScannerStatus(
            ScannerStatus::MOTOR_ON
                | ScannerStatus::LASER_ON
                | ScannerStatus::FREQUENCY_REACHED
                | ScannerStatus::EPW_COMPENSATION
                | ScannerStatus::SYSTEM_COMPENSATION,
        );
        let mounting_ypr_ticks = [2, 1, 0].map(|k| {
            (cfg.mount_rpy_deg[k] * 32.0)
                .round()
                .clamp(-32768.0, 32767.0) as i16
        });
        let mounting_xyz_cm = [0, 1, 2].map(|k| {
            (cfg.lever_arm_m[k] * 100.0)
                .round()
                .clamp(-32768.0, 32767.0) as i16
        });
        let mut logs = LuxLogs::default();
        // Scan k starts when the clock reads k / rate (seconds after the
        // start): every whole sweep between the start and the end of the drive.
        let sweep_s = f64::from(start - end) / tpr / rate;
        let mut k = (clock.reading(0.0) * rate).ceil().max(0.0) as u64;
        loop {
            let scan_start = k as f64 / rate;
            let tau_end = clock.true_time(scan_start + sweep_s);
            if tau_end >= self.scene.duration_s {
                break;
            }
            let mut points = Vec::new();
            let mut j = 0i32;
            loop {
                let a = start - j * step;
                if a < end {
                    break;
                }
                let reading = scan_start + f64::from(start - a) / tpr / rate;
                let tau = clock.true_time(reading);
                let pose = self.trajectory.pose(tau);
                let origin = pose.to_world(&lever);
                let h = f64::from(a) * std::f64::consts::TAU / tpr;
                let (sh, ch) = h.sin_cos();
                let pair: [u8; 2] = if j % 2 == 0 { [0, 1] } else { [2, 3] };
                let inner = (LUX_FOUR_LAYER_TICKS.1..=LUX_FOUR_LAYER_TICKS.0).contains(&a);
                if pair[0] == 0 || inner {
                    for layer in pair {
                        logs.firings += 1;
                        let (se, ce) = elevations[usize::from(layer)];
                        let d_lux = Vector3::new(ce * ch, ce * sh, se);
                        let direction = pose.orientation * (mount_q * d_lux);
                        let ray = Ray { origin, direction };
                        let Some(hit) = self.world.cast(&ray, cfg.max_range_m) else {
                            continue;
                        };
                        if hit.distance_m < cfg.min_range_m {
                            continue;
                        }
                        let measured = hit.distance_m + rng.gaussian(cfg.range_noise_m);
                        let cm = (measured * 100.0).round();
                        if !(1.0..=65535.0).contains(&cm) {
                            continue;
                        }
                        logs.truth.push(TruthPoint {
                            time_gps_s: self.start_gps_s + tau,
                            position: ray.at(hit.distance_m),
                            laser: u16::from(layer),
                            surface: hit.surface,
                            ghost: false,
                        });
                        points.push(ScanPoint {
                            layer,
                            echo: 0,
                            flags: PointFlags(0),
                            angle_ticks: a as i16,
                            distance_cm: cm as u16,
                            // A stand-in for the return energy: wider for brighter surfaces.
                            echo_width_cm: 40 + u16::from(hit.reflectivity),
                            reserved: 0,
                        });
                    }
                }
                j += 1;
            }
            let last = start - (j - 1) * step;
            let end_reading = scan_start + f64::from(start - last) / tpr / rate;
            let fields = ScanFields {
                scan_number: (k % 65_536) as u16,
                status,
                sync_phase_offset: 0,
                start_time: self.lux_ntp(scan_start),
                end_time: self.lux_ntp(end_reading),
                ticks_per_rotation: LUX_TICKS_PER_ROTATION,
                start_angle: start as i16,
                end_angle: last as i16,
                mounting_ypr_ticks,
                mounting_xyz_cm,
                flags: ScanFlags(if k % 2 == 1 {
                    ScanFlags::MIRROR_SIDE
                } else {
                    0
                }),
            };
            let tau_last = clock.true_time(end_reading);
            logs.scans.push(LuxScan {
                fields,
                points,
                sent: self.lux_ntp(end_reading),
                host_receive_ns: link.receive_ns(tau_last),
                end_gps_s: self.start_gps_s + tau_last,
            });
            k += 1;
        }
        logs
    }
}

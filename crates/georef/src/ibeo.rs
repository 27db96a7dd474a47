//! The Ibeo LUX side of the sensor-neutral pipeline: its scan points
//! ([`::ibeo::LuxPointBatch`]) as [`SensorPoints`], and the scan pipeline
//! that feeds them to the streaming engine ([`crate::pipeline`]).
//!
//! Points in a world frame carry the LUX's own LAS fields (written straight
//! into the records, no intermediate Velodyne layout): intensity = echo
//! pulse width (cm), return number = echo + 1, number of returns = the
//! highest echo + 1 among the points of the same layer at the same angle
//! (neighbours in the scan), classification from the point flags (clutter
//! or dirt → 7 noise, ground → 2, others 0), scan angle = horizontal angle
//! (degrees, positive to the left), user data = layer; extra bytes `echo`
//! (u8), `echo_width` (u16, cm), `layer` (u8).

use std::path::Path;
use std::sync::Arc;

use ::ibeo::{LuxPointBatch, PointFlags};

use crate::clock_sync::ClockMapping;
use crate::error::Result;
use crate::ibeo_cloud::{CLASS_GROUND, CLASS_NOISE};
use crate::pipeline::{PointStage, PoseDrops, TASKS_IN_FLIGHT, TaskStream, time_span, widen_span};
use crate::points::{PointFrame, SensorPoints};
use las_io::extra_bytes::{ECHO, ECHO_WIDTH, ExtraDimension, LAYER};
use las_io::packer::{FORMAT6_RECORD_LEN, PackedSlab, PointFields, RecordPacker};
use las_io::writer::{CloudOptions, CloudSummary};

/// Scans per task handed to the thread pool (the slabs' boundaries: the
/// cloud does not depend on them).
pub const TASK_SCANS: usize = 64;

/// The ASPRS class of a LUX point from its flags: clutter (rain, fog) or
/// dirt → 7 (noise), ground → 2, others 0 (never classified).
#[inline(always)]
pub fn class_of_flags(flags: PointFlags) -> u8 {
    if flags.clutter() || flags.dirt() {
        CLASS_NOISE
    } else if flags.ground() {
        CLASS_GROUND
    } else {
        0
    }
}

/// Number of returns of point `i` of one scan: the highest echo + 1 among
/// the points of its layer at its angle, looked for among its six
/// neighbours on each side (a layer pair's echoes are consecutive).
#[inline(always)]
fn returns_of(angle_deg: &[f32], layer: &[u8], echo: &[u8], i: usize) -> u8 {
    let n = angle_deg.len().min(layer.len()).min(echo.len());
    let (a, l) = (angle_deg[i], layer[i]);
    let mut highest = echo[i];
    for j in (i.saturating_sub(6)..(i + 7).min(n)).filter(|&j| j != i) {
        if angle_deg[j] == a && layer[j] == l {
            highest = highest.max(echo[j]);
        }
    }
    highest.saturating_add(1)
}

/// One LUX scan's points (a batch holds one scan: the number of returns
/// looks at neighbours in the batch). Times are on the pipeline's scale.
impl SensorPoints for LuxPointBatch {
    fn extra_dimensions(_frame: PointFrame) -> Vec<ExtraDimension> {
        vec![ECHO, ECHO_WIDTH, LAYER]
    }

    fn len(&self) -> usize {
        LuxPointBatch::len(self)
    }

    fn times_s(&self) -> &[f64] {
        &self.time_s
    }

    #[inline(always)]
    fn pack_placed<F>(
        &self,
        _frame: PointFrame,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        point_source_id: u16,
        mut place: F,
    ) where
        F: FnMut(f64, [f64; 3]) -> Option<[f64; 3]>,
    {
        let n = [
            self.x.len(),
            self.y.len(),
            self.z.len(),
            self.time_s.len(),
            self.angle_deg.len(),
            self.layer.len(),
            self.echo.len(),
            self.flags.len(),
            self.echo_width_cm.len(),
        ]
        .into_iter()
        .min()
        .unwrap_or(0);
        let (x, y, z) = (&self.x[..n], &self.y[..n], &self.z[..n]);
        let (time_s, angle_deg) = (&self.time_s[..n], &self.angle_deg[..n]);
        let (layer, echo) = (&self.layer[..n], &self.echo[..n]);
        let (flags, width) = (&self.flags[..n], &self.echo_width_cm[..n]);
        let mut filler = packer.filler::<{ FORMAT6_RECORD_LEN + 4 }>(out, n);
        for i in 0..n {
            let p = [f64::from(x[i]), f64::from(y[i]), f64::from(z[i])];
            let Some(xyz) = place(time_s[i], p) else {
                continue;
            };
            let fields = PointFields {
                time_s: time_s[i],
                intensity: width[i],
                return_number: echo[i].saturating_add(1),
                number_of_returns: returns_of(angle_deg, layer, echo, i),
                classification: class_of_flags(PointFlags(flags[i])),
                scan_angle_deg: angle_deg[i],
                user_data: layer[i],
                point_source_id,
            };
            filler.push(xyz, &fields, |e| {
                if let Some(e) = e.get_mut(..4) {
                    e[0] = echo[i];
                    e[1..3].copy_from_slice(&width[i].to_le_bytes());
                    e[3] = layer[i];
                }
            });
        }
    }
}

/// How one scan's sensor times (UNIX seconds on the LUX's NTP clock)
/// become the pipeline's GPS seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScanClock {
    /// `gps = sensor + shift_s`.
    Shift(f64),
    /// `gps = gps_from_unix(mapping.to_host(sensor), leap_seconds) + offset_s`.
    Mapped {
        /// The sensor clock mapped to the host's.
        mapping: ClockMapping,
        /// GPS − UTC, seconds.
        leap_seconds: i32,
        /// Fixed extra offset, seconds (rig `time.lidar_offset_s`).
        offset_s: f64,
    },
}

impl ScanClock {
    /// Puts every time of `points` on the GPS scale.
    fn apply(self, points: &mut LuxPointBatch) {
        match self {
            ScanClock::Shift(shift_s) => {
                for t in &mut points.time_s {
                    *t += shift_s;
                }
            }
            ScanClock::Mapped {
                mapping,
                leap_seconds,
                offset_s,
            } => {
                for t in &mut points.time_s {
                    *t = sensors::time::gps_from_unix(mapping.to_host(*t), leap_seconds) + offset_s;
                }
            }
        }
    }
}

/// What a scan task counted, sent on by the writer once its slab is written.
#[derive(Debug)]
struct ScanTally {
    drops: PoseDrops,
    span: Option<(f64, f64)>,
}

/// What the scan pipeline did.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanPipelineSummary {
    /// Points the stage dropped, by reason.
    pub stage_drops: PoseDrops,
    /// First and last point time of the scans pushed, GPS seconds.
    pub time_span_s: Option<(f64, f64)>,
    /// The cloud written.
    pub cloud: CloudSummary,
}

/// The LUX's scans through the streaming engine: scans are gathered with
/// their clock, every [`TASK_SCANS`] become one task (times put on the GPS
/// scale, each scan through the stage), and one writer thread writes the
/// slabs in input order, at most [`TASKS_IN_FLIGHT`] tasks ahead of it.
pub struct ScanPipeline<S: PointStage<LuxPointBatch> + 'static> {
    stage: Arc<S>,
    pending: Vec<(LuxPointBatch, ScanClock)>,
    stage_drops: PoseDrops,
    time_span_s: Option<(f64, f64)>,
    stream: TaskStream<ScanTally>,
}

impl<S: PointStage<LuxPointBatch> + 'static> ScanPipeline<S> {
    /// Starts a pipeline writing its cloud to `output` (a temporary file
    /// until [`finish`](Self::finish) renames it).
    pub fn new(stage: S, cloud_options: CloudOptions, output: &Path) -> Result<Self> {
        Ok(ScanPipeline {
            stage: Arc::new(stage),
            pending: Vec::with_capacity(TASK_SCANS),
            stage_drops: PoseDrops::default(),
            time_span_s: None,
            stream: TaskStream::new(cloud_options, output)?,
        })
    }

    /// Feeds one scan's sensor-frame points (times on the sensor clock)
    /// with its clock. Blocks only while [`TASKS_IN_FLIGHT`] tasks wait for
    /// the writer.
    pub fn push(&mut self, points: LuxPointBatch, clock: ScanClock) -> Result<()> {
        self.pending.push((points, clock));
        if self.pending.len() >= TASK_SCANS {
            self.submit()?;
        }
        while let Some(note) = self.stream.try_note()? {
            self.merge(note);
        }
        Ok(())
    }

    fn submit(&mut self) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        while self.stream.in_flight() >= TASKS_IN_FLIGHT as u64 {
            let note = self.stream.wait_for_note()?;
            self.merge(note);
        }
        let scans = std::mem::replace(&mut self.pending, Vec::with_capacity(TASK_SCANS));
        let stage = Arc::clone(&self.stage);
        self.stream.submit(move |packer, mut slab| {
            let mut tally = ScanTally {
                drops: PoseDrops::default(),
                span: None,
            };
            for (mut points, clock) in scans {
                clock.apply(&mut points);
                widen_span(&mut tally.span, time_span(&points.time_s));
                stage.process(&points, packer, &mut slab, &mut tally.drops);
            }
            (slab, tally)
        })
    }

    fn merge(&mut self, tally: ScanTally) {
        self.stage_drops.merge(&tally.drops);
        widen_span(&mut self.time_span_s, tally.span);
    }

    /// Georeferences what is left, finishes the cloud (renamed into place)
    /// and returns what the pipeline did.
    pub fn finish(mut self) -> Result<ScanPipelineSummary> {
        if let Err(e) = self.submit() {
            return Err(self.fail(e));
        }
        let mut notes = Vec::new();
        let cloud = self.stream.finish(|note| notes.push(note))?;
        for note in notes {
            self.merge(note);
        }
        Ok(ScanPipelineSummary {
            stage_drops: self.stage_drops,
            time_span_s: self.time_span_s,
            cloud,
        })
    }

    /// Stops without a cloud (the partial file is removed) after the
    /// feeding side's error `e`, and returns the error to report (the
    /// writer's own when it had one).
    pub fn fail(mut self, e: crate::Error) -> crate::Error {
        self.stream.fail(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::SensorFrame;
    use las_io::writer::{CloudWriter, LasTime};

    /// Scan `k` of a made-up sweep: `n` points, two echoes of the same
    /// layer at every other angle, flags cycling through none, clutter,
    /// ground, dirt, transparent; times 100 s + k + i ms on the sensor clock.
    fn scan(k: usize, n: usize) -> LuxPointBatch {
        let mut b = LuxPointBatch::default();
        for i in 0..n {
            let pair = i / 2;
            b.x.push(10.0 + i as f32 * 0.25);
            b.y.push(-(k as f32) - 0.5);
            b.z.push(0.125 * (i % 4) as f32);
            b.time_s.push(100.0 + k as f64 + i as f64 * 1e-3);
            b.angle_deg.push(50.0 - pair as f32 * 0.25);
            b.range_m.push(10.0 + i as f32);
            b.layer.push((pair % 4) as u8);
            // Every other pair is a double echo (echo 0 then 1), the others
            // two single echoes of neighbouring layers.
            let double = pair % 2 == 0;
            b.echo.push(if double { (i % 2) as u8 } else { 0 });
            if !double {
                *b.layer.last_mut().unwrap() = ((pair + i % 2) % 4) as u8;
            }
            b.flags.push([0x00, 0x02, 0x04, 0x08, 0x01][i % 5]);
            b.echo_width_cm.push(30 + (i * 7 % 300) as u16);
            b.scan_number.push(k as u16);
        }
        b
    }

    /// What the LAS fields of point `i` of `b` must be, from the rules in
    /// the module's documentation: (class, return number, number of
    /// returns, intensity, user data, extra bytes).
    fn expected(b: &LuxPointBatch, i: usize) -> (u8, u8, u8, u16, u8, Vec<u8>) {
        let class = match b.flags[i] {
            0x02 | 0x08 => 7,
            0x04 => 2,
            _ => 0,
        };
        let same = |j: usize| b.angle_deg[j] == b.angle_deg[i] && b.layer[j] == b.layer[i];
        let highest = (0..b.len())
            .filter(|&j| same(j))
            .map(|j| b.echo[j])
            .max()
            .unwrap();
        let w = b.echo_width_cm[i].to_le_bytes();
        (
            class,
            b.echo[i] + 1,
            highest + 1,
            b.echo_width_cm[i],
            b.layer[i],
            vec![b.echo[i], w[0], w[1], b.layer[i]],
        )
    }

    #[test]
    fn lux_points_carry_their_own_las_fields_in_order_across_tasks() {
        // 2.5 tasks of scans, each shifted by its own clock.
        let scans: Vec<LuxPointBatch> = (0..TASK_SCANS * 5 / 2).map(|k| scan(k, 24)).collect();
        let shift = |k: usize| 1000.0 + k as f64 * 0.5;
        let dir = std::env::temp_dir().join(format!("ibeo-scan-pipeline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("lux.las");
        let options = CloudOptions {
            time: LasTime::WeekOrRelative,
            extra: LuxPointBatch::extra_dimensions(PointFrame::Sensor),
            ..CloudOptions::default()
        };
        let mut pipeline = ScanPipeline::new(SensorFrame, options, &out).unwrap();
        for (k, s) in scans.iter().enumerate() {
            pipeline
                .push(s.clone(), ScanClock::Shift(shift(k)))
                .unwrap();
        }
        let summary = pipeline.finish().unwrap();
        let total: usize = scans.iter().map(LuxPointBatch::len).sum();
        assert_eq!(summary.cloud.points, total as u64);
        assert_eq!(summary.stage_drops, PoseDrops::default());
        let last = scans.len() - 1;
        assert_eq!(
            summary.time_span_s,
            Some((100.0 + shift(0), 100.0 + last as f64 + 23e-3 + shift(last)))
        );
        // Read back by the `las` crate: every point in input order.
        let points: Vec<las::Point> = las::Reader::from_path(&out)
            .unwrap()
            .read_all()
            .unwrap()
            .points()
            .map(|p| p.unwrap())
            .collect();
        assert_eq!(points.len(), total);
        let mut p = points.iter();
        for (k, s) in scans.iter().enumerate() {
            for i in 0..s.len() {
                let q = p.next().unwrap();
                let (class, ret, returns, intensity, user, extra) = expected(s, i);
                assert_eq!(u8::from(q.classification), class, "scan {k} point {i}");
                assert_eq!(q.return_number, ret);
                assert_eq!(q.number_of_returns, returns, "scan {k} point {i}");
                assert_eq!(q.intensity, intensity);
                assert_eq!(q.user_data, user);
                assert_eq!(q.extra_bytes, extra);
                assert!((q.scan_angle - s.angle_deg[i]).abs() < 0.006);
                assert!((q.x - f64::from(s.x[i])).abs() < 6e-4);
                assert!((q.y - f64::from(s.y[i])).abs() < 6e-4);
                assert!((q.z - f64::from(s.z[i])).abs() < 6e-4);
                assert_eq!(q.gps_time, Some(s.time_s[i] + shift(k)));
            }
        }
        // The same scans packed by hand into one slab and written directly.
        let packer = RecordPacker::new(&CloudOptions {
            time: LasTime::WeekOrRelative,
            extra: LuxPointBatch::extra_dimensions(PointFrame::Sensor),
            ..CloudOptions::default()
        });
        let mut slab = packer.slab(0);
        for (k, s) in scans.iter().enumerate() {
            let mut s = s.clone();
            ScanClock::Shift(shift(k)).apply(&mut s);
            s.pack_placed(PointFrame::Sensor, &packer, &mut slab, 0, |_, p| Some(p));
        }
        let one = dir.join("one.las");
        let mut writer = CloudWriter::create(
            &one,
            CloudOptions {
                time: LasTime::WeekOrRelative,
                extra: LuxPointBatch::extra_dimensions(PointFrame::Sensor),
                ..CloudOptions::default()
            },
        )
        .unwrap();
        writer.write_packed(&slab).unwrap();
        assert_eq!(writer.finish().unwrap(), summary.cloud);
        assert!(std::fs::read(&one).unwrap() == std::fs::read(&out).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mapped_scan_clock_is_the_host_mapping_plus_leap_seconds_and_offset() {
        let mapping = ClockMapping {
            offset_s: 37.0,
            skew: 40e-6,
            reference_s: 1.7e9,
        };
        let mut b = scan(0, 3);
        b.time_s = vec![1.7e9, 1.7e9 + 0.04, 1.7e9 + 0.08];
        let before = b.time_s.clone();
        ScanClock::Mapped {
            mapping,
            leap_seconds: 18,
            offset_s: 0.25,
        }
        .apply(&mut b);
        for (t, s) in b.time_s.iter().zip(before) {
            // host = s + offset + skew·(s − reference); GPS = host − 315964800 + 18.
            let host = s + 37.0 + 40e-6 * (s - 1.7e9);
            let gps = host - 315_964_800.0 + 18.0 + 0.25;
            assert!((t - gps).abs() < 1e-6, "{t} {gps}");
        }
    }

    #[test]
    fn lux_point_out_of_the_las_range_fails_the_run_instead_of_vanishing() {
        // The Velodyne-layout detour (LuxRepacker) ignored the packer's
        // refusal of a coordinate beyond the LAS integers and silently
        // dropped the point; now the writer refuses the slab, as for a
        // Velodyne point, and no cloud is left behind.
        let dir = std::env::temp_dir().join(format!("ibeo-out-of-range-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("lux.las");
        let options = CloudOptions {
            extra: LuxPointBatch::extra_dimensions(PointFrame::Sensor),
            ..CloudOptions::default()
        };
        let mut pipeline = ScanPipeline::new(SensorFrame, options, &out).unwrap();
        let mut far = scan(0, 4);
        far.x[2] = 3e7; // 3·10¹⁰ mm: beyond an i32
        pipeline.push(far, ScanClock::Shift(0.0)).unwrap();
        let e = pipeline.finish().unwrap_err();
        assert!(
            matches!(
                e,
                crate::Error::Cloud(las_io::Error::CoordinateOutOfRange {
                    index: 2,
                    axis: "x",
                    ..
                })
            ),
            "{e}"
        );
        assert!(!out.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

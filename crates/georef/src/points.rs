//! The sensor-neutral view of decoded points that the pipeline, its stages
//! and the georeferencing chain work on: a batch of sensor-frame points,
//! each with a time, its LAS fields and its extra bytes.
//!
//! Every sensor's batch implements [`SensorPoints`] in its own module
//! ([`crate::velodyne`], [`crate::ibeo`]); the stages are generic over it, so
//! the per-point loops are monomorphised per sensor (no dynamic dispatch,
//! no per-point allocation), and each sensor packs its own fields and extra
//! bytes straight into the cloud's records.

use las_io::extra_bytes::ExtraDimension;
use las_io::packer::{PackedSlab, RecordPacker};

/// Which frame the packed points are in: it decides the extra bytes a
/// sensor writes (a Velodyne writes its azimuth only in the sensor frame,
/// where it is not the scan angle of a world frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointFrame {
    /// The sensor's own frame (`decode`).
    Sensor,
    /// A world frame (`convert`): ENU, UTM or ECEF.
    World,
}

/// A batch of decoded points in the sensor frame (x forward, y left, z up,
/// metres), each with a time on the pipeline's scale (seconds; GPS seconds
/// once the sensor's clock is mapped).
pub trait SensorPoints: Send + Sync + Default + 'static {
    /// The extra-bytes dimensions [`SensorPoints::pack_placed`] writes for
    /// points in `frame`, for the cloud's Extra Bytes VLR.
    fn extra_dimensions(frame: PointFrame) -> Vec<ExtraDimension>;

    /// Number of points.
    fn len(&self) -> usize;

    /// Whether the batch holds no point.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every point's time, seconds on the pipeline's scale.
    fn times_s(&self) -> &[f64];

    /// Packs the points into `out` with `packer` (a cloud laid out with
    /// [`SensorPoints::extra_dimensions`] of `frame`), each at the
    /// coordinates `place(t, p)` gives for its time `t` (seconds) and its
    /// sensor-frame position `p` (metres); a point `place` gives `None` is
    /// left out. `point_source_id` goes into every record.
    fn pack_placed<F>(
        &self,
        frame: PointFrame,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        point_source_id: u16,
        place: F,
    ) where
        F: FnMut(f64, [f64; 3]) -> Option<[f64; 3]>;
}

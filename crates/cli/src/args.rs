//! Option values shared by several commands, and their library settings.

use clap::ValueEnum;
use georef::trajectory::{OrientationInterp, PositionInterp};
use velodyne::{FiringAzimuth, FiringTime};

/// Orientation interpolation.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum InterpArg {
    /// SLERP of the attitude between the two samples around each point.
    Slerp,
    /// The point rotated by each of the two attitudes around it, the two
    /// results blended linearly (an approximation, to measure what SLERP
    /// corrects).
    Linear,
}

impl From<InterpArg> for OrientationInterp {
    fn from(arg: InterpArg) -> OrientationInterp {
        match arg {
            InterpArg::Slerp => OrientationInterp::Slerp,
            InterpArg::Linear => OrientationInterp::LinearBlendOfRotatedPoints,
        }
    }
}

/// Position interpolation.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PositionArg {
    /// Straight line between fixes.
    Linear,
    /// Cubic Hermite where fixes carry velocity.
    Hermite,
}

impl From<PositionArg> for PositionInterp {
    fn from(arg: PositionArg) -> PositionInterp {
        match arg {
            PositionArg::Linear => PositionInterp::Linear,
            PositionArg::Hermite => PositionInterp::CubicHermite,
        }
    }
}

/// Where each firing's beam points.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FiringAzimuthArg {
    /// On the rotor line fitted over neighbouring packets, at each firing's time.
    Rotor,
    /// Block azimuths as rounded by the sensor (0.01°), firings turned from them.
    Blocks,
    /// Every firing of a sequence at the sequence's azimuth, as if the rotor
    /// stood still during it (to measure what the per-firing azimuth corrects).
    Sequence,
}

impl From<FiringAzimuthArg> for FiringAzimuth {
    fn from(arg: FiringAzimuthArg) -> FiringAzimuth {
        match arg {
            FiringAzimuthArg::Rotor => FiringAzimuth::Rotor,
            FiringAzimuthArg::Blocks => FiringAzimuth::Blocks,
            FiringAzimuthArg::Sequence => FiringAzimuth::PerSequence,
        }
    }
}

/// Which time each point carries.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FiringTimeArg {
    /// Each firing's own time.
    Firing,
    /// The packet's timestamp for all its points (to measure what the
    /// per-firing time corrects).
    Packet,
}

impl From<FiringTimeArg> for FiringTime {
    fn from(arg: FiringTimeArg) -> FiringTime {
        match arg {
            FiringTimeArg::Firing => FiringTime::PerFiring,
            FiringTimeArg::Packet => FiringTime::PerPacket,
        }
    }
}

/// Which Ibeo layer is the lowest beam.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LayerOrderArg {
    /// Layer 0 at −1.2° (as the Ibeo SDK, SICK and snark number them).
    Layer0Lowest,
    /// Layer 0 at +1.2°.
    Layer0Highest,
}

impl From<LayerOrderArg> for ibeo::LayerOrder {
    fn from(arg: LayerOrderArg) -> ibeo::LayerOrder {
        match arg {
            LayerOrderArg::Layer0Lowest => ibeo::LayerOrder::Layer0Lowest,
            LayerOrderArg::Layer0Highest => ibeo::LayerOrder::Layer0Highest,
        }
    }
}

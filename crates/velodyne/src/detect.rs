//! Which model sent these packets: the product byte, checked against the
//! packets' own timing.
//!
//! The product byte alone is not enough: early VLP-16 firmware writes 0x21,
//! the HDL-32E's byte. The packet period is: a VLP-16 in single-return mode
//! sends a packet every 12 × 110.592 µs = 1327 µs, an HDL-32E every
//! 12 × 46.08 µs = 553 µs (half of each in dual mode), whatever the rpm.

use crate::decoder::Decoder;
use crate::model::{Model, ReturnMode};
use crate::packet::DataPacket;

/// How the firing architecture of a model shows in its packet timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TimingFamily {
    /// 16 lasers, two sequences per block (VLP-16, Puck LITE, Puck Hi-Res).
    Puck16,
    /// HDL-32E: one 46.08 µs sequence per block.
    Hdl32,
    /// VLP-32C: one 55.296 µs sequence per block, lasers in pairs.
    Vlp32,
}

impl TimingFamily {
    fn of(model: Model) -> TimingFamily {
        match model {
            Model::Vlp16 | Model::PuckLite | Model::PuckHiRes => TimingFamily::Puck16,
            Model::Hdl32e => TimingFamily::Hdl32,
            Model::Vlp32c => TimingFamily::Vlp32,
        }
    }

    fn representative(self) -> Model {
        match self {
            TimingFamily::Puck16 => Model::Vlp16,
            TimingFamily::Hdl32 => Model::Hdl32e,
            TimingFamily::Vlp32 => Model::Vlp32c,
        }
    }
}

/// What the packets say about the sensor, and the model decided from it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelEvidence {
    /// The product byte of the first packet.
    pub product_byte: u8,
    /// The model that byte names, if any.
    pub by_product_byte: Option<Model>,
    /// Return mode of the first packet.
    pub return_mode: ReturnMode,
    /// Median time between consecutive packets' timestamps, µs.
    pub packet_period_us: Option<f64>,
    /// The firing architecture that period fits (within 3 %).
    pub by_timing: Option<TimingFamily>,
    /// Median azimuth step between blocks of different azimuth, centidegrees.
    pub azimuth_step_cdeg: Option<f64>,
    /// Rotation rate of the decided model, revolutions per minute.
    pub rpm: Option<f64>,
    /// The model decided.
    pub model: Model,
    /// How it was decided, in words (for `info` and warnings).
    pub reason: String,
    /// The product byte names another model than the timing shows.
    pub product_byte_disagrees: bool,
}

/// Decides the model of a run of consecutive data packets (a few hundred
/// suffice), or `None` for an empty slice or unknown bytes with no timing.
///
/// ```
/// use velodyne::detect::detect_model;
/// use velodyne::encode::{encode_rotation, Echo, Rotor};
/// use velodyne::{Calibration, DataPacket, Model, ReturnMode};
/// // Packets of a VLP-16 whose firmware writes the HDL-32E's product byte.
/// let cal = Calibration::builtin(Model::Vlp16);
/// let rotor = Rotor { azimuth_at_zero_deg: 0.0, rpm: 600.0 };
/// let mut packets = encode_rotation(Model::Vlp16, &cal, ReturnMode::Strongest, rotor, 0.0, 20, |_| [None, None]);
/// for p in &mut packets { p[1205] = 0x21; }
/// let views: Vec<&DataPacket> = packets.iter().map(|p| DataPacket::from_bytes(p).unwrap()).collect();
/// let e = detect_model(&views).unwrap();
/// assert_eq!(e.model, Model::Vlp16);
/// assert!(e.product_byte_disagrees);
/// assert!((e.rpm.unwrap() - 600.0).abs() < 5.0);
/// ```
pub fn detect_model(packets: &[&DataPacket]) -> Option<ModelEvidence> {
    let first = packets.first()?;
    let product_byte = first.product;
    let by_product_byte = Model::from_product_byte(product_byte);
    let return_mode = ReturnMode::from_byte(first.return_mode);
    let dual = Decoder::is_dual(first);

    let mut periods: Vec<f64> = packets
        .windows(2)
        .filter_map(|w| {
            let mut dt = f64::from(w[1].timestamp_us()) - f64::from(w[0].timestamp_us());
            if dt < -1_800e6 {
                dt += 3_600e6;
            }
            (dt > 0.0).then_some(dt)
        })
        .collect();
    let packet_period_us = median(&mut periods);

    let stride = if dual { 2 } else { 1 };
    let mut steps: Vec<f64> = packets
        .iter()
        .flat_map(|p| {
            (0..(12 / stride - 1)).filter_map(move |k| {
                let a = p.blocks[k * stride].azimuth_cdeg();
                let b = p.blocks[(k + 1) * stride].azimuth_cdeg();
                // Corrupt azimuths (beyond a full turn) say nothing of the rotation.
                (a <= 36_000 && b <= 36_000)
                    .then(|| f64::from((u32::from(b) + 36_000 - u32::from(a)) % 36_000))
            })
        })
        .collect();
    let azimuth_step_cdeg = median(&mut steps);

    let by_timing = packet_period_us.and_then(|period| {
        [
            TimingFamily::Puck16,
            TimingFamily::Hdl32,
            TimingFamily::Vlp32,
        ]
        .into_iter()
        .filter(|f| {
            let expected = f.representative().timing().packet_period_us(dual);
            (period - expected).abs() <= 0.03 * expected
        })
        // VLP-16 dual and VLP-32C single share a period; the product byte
        // breaks that tie below.
        .min_by_key(|f| match by_product_byte {
            Some(m) if TimingFamily::of(m) == *f => 0,
            _ => 1,
        })
    });

    let (model, reason, disagrees) = match (by_product_byte, by_timing) {
        (Some(m), Some(f)) if TimingFamily::of(m) == f => (
            m,
            format!("product byte {product_byte:#04x} ({m}), packet timing agrees"),
            false,
        ),
        (Some(m), Some(f)) => {
            let decided = f.representative();
            (
                decided,
                format!(
                    "product byte {product_byte:#04x} says {m}, but packets arrive every {:.0} µs as a {decided}'s do \
                     (early VLP-16 firmware writes 0x21); decoding as {decided}",
                    packet_period_us.unwrap_or(0.0)
                ),
                true,
            )
        }
        (Some(m), None) => (
            m,
            format!("product byte {product_byte:#04x} ({m}); too few packets to check timing"),
            false,
        ),
        (None, Some(f)) => {
            let decided = f.representative();
            (
                decided,
                format!("unknown product byte {product_byte:#04x}; packet timing fits a {decided}"),
                false,
            )
        }
        (None, None) => return None,
    };
    let rpm = azimuth_step_cdeg.map(|step| {
        let block_period_s = model.timing().block_period_us() * 1e-6;
        step / 100.0 / 360.0 / block_period_s * 60.0
    });
    Some(ModelEvidence {
        product_byte,
        by_product_byte,
        return_mode,
        packet_period_us,
        by_timing,
        azimuth_step_cdeg,
        rpm,
        model,
        reason,
        product_byte_disagrees: disagrees,
    })
}

fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, m, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

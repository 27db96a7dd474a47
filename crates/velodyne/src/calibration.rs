//! Per-laser calibration: elevation, azimuth correction, offsets, ring order.
//!
//! Built-in tables come from the manuals (VLP-16 / Puck LITE / Puck Hi-Res:
//! elevations and the vertical offset of each laser from the optical centre)
//! and, where the manuals give none, from the focal-point geometry used by the
//! reference decoders (HDL-32E, VLP-32C). Files: the ROS `velodyne_pointcloud`
//! YAML and Velodyne's `db.xml`.

use crate::error::{Error, Result};
use crate::model::Model;

/// Calibration of one laser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaserCalibration {
    /// Elevation of the beam above the sensor's xy plane, radians.
    pub elevation_rad: f64,
    /// Azimuth correction, radians: the beam points at `azimuth − correction`.
    pub azimuth_correction_rad: f64,
    /// Offset of the beam origin along the sensor's z axis, metres.
    pub vertical_offset_m: f64,
    /// Horizontal offset of the beam origin, metres (0 for most models).
    pub horizontal_offset_m: f64,
    /// Added to every measured distance, metres.
    pub distance_offset_m: f64,
}

impl LaserCalibration {
    fn new(elevation_deg: f64, azimuth_correction_deg: f64, vertical_offset_m: f64) -> Self {
        LaserCalibration {
            elevation_rad: elevation_deg.to_radians(),
            azimuth_correction_rad: azimuth_correction_deg.to_radians(),
            vertical_offset_m,
            horizontal_offset_m: 0.0,
            distance_offset_m: 0.0,
        }
    }
}

/// Calibration of a whole sensor, lasers in firing (laser id) order.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The lasers, indexed by laser id.
    pub lasers: Vec<LaserCalibration>,
    /// Size of one distance unit, metres.
    pub distance_resolution_m: f64,
    /// Ring of each laser: its rank by elevation, 0 = lowest (as the ROS driver).
    pub rings: Vec<u16>,
}

/// VLP-16 elevations (degrees) and vertical offsets (mm), VLP-16 manual.
const VLP16_TABLE: [(f64, f64); 16] = [
    (-15.0, 11.2),
    (1.0, -0.7),
    (-13.0, 9.7),
    (3.0, -2.2),
    (-11.0, 8.1),
    (5.0, -3.7),
    (-9.0, 6.6),
    (7.0, -5.1),
    (-7.0, 5.1),
    (9.0, -6.6),
    (-5.0, 3.7),
    (11.0, -8.1),
    (-3.0, 2.2),
    (13.0, -9.7),
    (-1.0, 0.7),
    (15.0, -11.2),
];

/// Puck Hi-Res elevations (degrees) and vertical offsets (mm), its manual.
const PUCK_HI_RES_TABLE: [(f64, f64); 16] = [
    (-10.0, 7.4),
    (0.667, -0.9),
    (-8.667, 6.5),
    (2.0, -1.8),
    (-7.333, 5.5),
    (3.333, -2.7),
    (-6.0, 4.6),
    (4.667, -3.7),
    (-4.667, 3.7),
    (6.0, -4.6),
    (-3.333, 2.7),
    (7.333, -5.5),
    (-2.0, 1.8),
    (8.667, -6.5),
    (-0.667, 0.9),
    (10.0, -7.4),
];

/// HDL-32E elevations (degrees) and vertical offsets (mm).
const HDL32E_TABLE: [(f64, f64); 32] = [
    (-30.67, 17.17),
    (-9.33, 4.76),
    (-29.33, 16.27),
    (-8.0, 4.07),
    (-28.0, 15.4),
    (-6.67, 3.38),
    (-26.67, 14.54),
    (-5.33, 2.7),
    (-25.33, 13.71),
    (-4.0, 2.02),
    (-24.0, 12.89),
    (-2.67, 1.35),
    (-22.67, 12.09),
    (-1.33, 0.67),
    (-21.33, 11.31),
    (0.0, 0.0),
    (-20.0, 10.54),
    (1.33, -0.67),
    (-18.67, 9.78),
    (2.67, -1.35),
    (-17.33, 9.04),
    (4.0, -2.02),
    (-16.0, 8.3),
    (5.33, -2.7),
    (-14.67, 7.58),
    (6.67, -3.38),
    (-13.33, 6.86),
    (8.0, -4.07),
    (-12.0, 6.15),
    (9.33, -4.76),
    (-10.67, 5.45),
    (10.67, -5.45),
];

/// VLP-32C elevations and azimuth corrections (degrees), its manual.
const VLP32C_TABLE: [(f64, f64); 32] = [
    (-25.0, -1.4),
    (-1.0, 4.2),
    (-1.667, -1.4),
    (-15.639, 1.4),
    (-11.31, -1.4),
    (0.0, 1.4),
    (-0.667, -4.2),
    (-8.843, 1.4),
    (-7.254, -1.4),
    (0.333, 4.2),
    (-0.333, -1.4),
    (-6.148, 1.4),
    (-5.333, -4.2),
    (1.333, 1.4),
    (0.667, -4.2),
    (-4.0, 1.4),
    (-4.667, -1.4),
    (1.667, 4.2),
    (1.0, -1.4),
    (-3.667, 4.2),
    (-3.333, -4.2),
    (3.333, 1.4),
    (2.333, -1.4),
    (-2.667, 1.4),
    (-3.0, -1.4),
    (7.0, 1.4),
    (4.667, -1.4),
    (-2.333, 4.2),
    (-2.0, -4.2),
    (15.0, 1.4),
    (10.333, -1.4),
    (-1.333, 1.4),
];

/// Distance from the VLP-32C's optical centre to the beams' focal point, m.
const VLP32C_FOCAL_DISTANCE_M: f64 = 0.0424;

impl Calibration {
    /// Builds a calibration from lasers in id order, computing the rings.
    pub fn new(lasers: Vec<LaserCalibration>, distance_resolution_m: f64) -> Calibration {
        let mut order: Vec<usize> = (0..lasers.len()).collect();
        order.sort_by(|&a, &b| {
            lasers[a]
                .elevation_rad
                .total_cmp(&lasers[b].elevation_rad)
                .then(a.cmp(&b))
        });
        let mut rings = vec![0u16; lasers.len()];
        for (rank, &laser) in order.iter().enumerate() {
            rings[laser] = rank as u16;
        }
        Calibration {
            lasers,
            distance_resolution_m,
            rings,
        }
    }

    /// The built-in calibration of a model.
    ///
    /// ```
    /// use velodyne::{Calibration, Model};
    /// let c = Calibration::builtin(Model::Vlp16);
    /// assert_eq!(c.lasers.len(), 16);
    /// assert_eq!(c.rings[0], 0); // laser 0 points lowest (−15°)
    /// assert_eq!(c.rings[1], 8); // laser 1 (+1°) is the ninth from the bottom
    /// assert!((c.lasers[0].vertical_offset_m - 0.0112).abs() < 1e-12);
    /// ```
    pub fn builtin(model: Model) -> Calibration {
        let lasers = match model {
            Model::Vlp16 | Model::PuckLite => VLP16_TABLE
                .iter()
                .map(|&(elev, off_mm)| LaserCalibration::new(elev, 0.0, off_mm * 1e-3))
                .collect(),
            Model::PuckHiRes => PUCK_HI_RES_TABLE
                .iter()
                .map(|&(elev, off_mm)| LaserCalibration::new(elev, 0.0, off_mm * 1e-3))
                .collect(),
            Model::Hdl32e => HDL32E_TABLE
                .iter()
                .map(|&(elev, off_mm)| LaserCalibration::new(elev, 0.0, off_mm * 1e-3))
                .collect(),
            Model::Vlp32c => VLP32C_TABLE
                .iter()
                .map(|&(elev, rot)| {
                    let offset = -VLP32C_FOCAL_DISTANCE_M * elev.to_radians().tan();
                    LaserCalibration::new(elev, rot, offset)
                })
                .collect(),
        };
        Calibration::new(lasers, model.distance_resolution_m())
    }

    /// Reads a calibration file, ROS YAML or Velodyne `db.xml`, by content.
    pub fn from_file_text(text: &str) -> Result<Calibration> {
        if text.trim_start().starts_with('<') {
            Calibration::from_db_xml(text)
        } else {
            Calibration::from_ros_yaml(text)
        }
    }

    /// Parses a ROS `velodyne_pointcloud` calibration YAML (block or flow
    /// style laser entries; angles in radians, lengths in metres).
    ///
    /// ```
    /// use velodyne::Calibration;
    /// let yaml = "lasers:\n- {laser_id: 1, rot_correction: 0.0, vert_correction: 0.5}\n\
    ///             - {laser_id: 0, rot_correction: 0.0, vert_correction: -0.5}\n\
    ///             num_lasers: 2\ndistance_resolution: 0.002\n";
    /// let c = Calibration::from_ros_yaml(yaml).unwrap();
    /// assert_eq!(c.lasers[0].elevation_rad, -0.5);
    /// assert_eq!(c.rings, vec![0, 1]);
    /// ```
    pub fn from_ros_yaml(text: &str) -> Result<Calibration> {
        let mut resolution = 0.002;
        let mut num_lasers: Option<usize> = None;
        let mut entries: Vec<(usize, Vec<(String, f64)>)> = Vec::new();
        let mut in_lasers = false;
        for (index, raw_line) in text.lines().enumerate() {
            let line_no = index + 1;
            let line = raw_line.split('#').next().unwrap_or("").trim_end();
            if line.trim().is_empty() {
                continue;
            }
            let indented = line.starts_with(' ') || line.starts_with('\t');
            let content = line.trim();
            if let Some(item) = content
                .strip_prefix("- ")
                .or_else(|| (content == "-").then_some(""))
            {
                if !in_lasers {
                    return Err(cal_err(line_no, "list item outside `lasers:`"));
                }
                entries.push((line_no, Vec::new()));
                let item = item.trim();
                if let Some(flow) = item.strip_prefix('{') {
                    let flow = flow.strip_suffix('}').ok_or_else(|| {
                        cal_err(
                            line_no,
                            "unclosed `{` (multi-line flow maps are not supported)",
                        )
                    })?;
                    for pair in flow.split(',').filter(|p| !p.trim().is_empty()) {
                        let kv = parse_key_value(pair, line_no)?;
                        if let Some(last) = entries.last_mut() {
                            last.1.push(kv);
                        }
                    }
                } else if !item.is_empty() {
                    let kv = parse_key_value(item, line_no)?;
                    if let Some(last) = entries.last_mut() {
                        last.1.push(kv);
                    }
                }
                continue;
            }
            if indented && in_lasers {
                let kv = parse_key_value(content, line_no)?;
                match entries.last_mut() {
                    Some(last) => last.1.push(kv),
                    None => return Err(cal_err(line_no, "laser field before the first `-` item")),
                }
                continue;
            }
            let (key, value) = content.split_once(':').ok_or_else(|| {
                cal_err(line_no, format!("expected `key: value`, found `{content}`"))
            })?;
            in_lasers = false;
            match key.trim() {
                "lasers" => in_lasers = true,
                "num_lasers" => num_lasers = Some(parse_number(value, line_no)? as usize),
                "distance_resolution" => resolution = parse_number(value, line_no)?,
                _ => {} // other top-level keys (e.g. comments by tools) are ignored
            }
        }
        let mut lasers: Vec<Option<LaserCalibration>> = vec![None; entries.len()];
        for (line_no, fields) in &entries {
            let mut laser = LaserCalibration::new(0.0, 0.0, 0.0);
            let mut id = None;
            let mut has_elevation = false;
            for (key, value) in fields {
                match key.as_str() {
                    "laser_id" => id = Some(*value as usize),
                    "vert_correction" => {
                        laser.elevation_rad = *value;
                        has_elevation = true;
                    }
                    "rot_correction" => laser.azimuth_correction_rad = *value,
                    "vert_offset_correction" => laser.vertical_offset_m = *value,
                    "horiz_offset_correction" => laser.horizontal_offset_m = *value,
                    "dist_correction" => laser.distance_offset_m = *value,
                    _ => {} // two-point and intensity corrections: not used by these models
                }
            }
            let id = id.ok_or_else(|| cal_err(*line_no, "laser without `laser_id`"))?;
            if !has_elevation {
                return Err(cal_err(
                    *line_no,
                    format!("laser {id} without `vert_correction`"),
                ));
            }
            let slot = lasers.get_mut(id).ok_or_else(|| {
                cal_err(
                    *line_no,
                    format!("laser_id {id} out of range 0..{}", entries.len()),
                )
            })?;
            if slot.is_some() {
                return Err(cal_err(*line_no, format!("laser_id {id} appears twice")));
            }
            *slot = Some(laser);
        }
        finish(lasers, num_lasers, resolution)
    }

    /// Parses a Velodyne `db.xml` calibration (angles in degrees, lengths in
    /// centimetres, `distLSB_` in centimetres).
    pub fn from_db_xml(text: &str) -> Result<Calibration> {
        let resolution = match xml_tag(text, "distLSB_") {
            Some((value, line)) => parse_number(value, line)? * 0.01,
            None => 0.002,
        };
        let mut lasers: Vec<Option<LaserCalibration>> = Vec::new();
        let mut rest = text;
        let mut consumed = 0usize;
        while let Some(start) = rest.find("<px>") {
            let end = rest[start..]
                .find("</px>")
                .map(|e| start + e)
                .ok_or_else(|| cal_err(line_of(text, consumed + start), "unclosed <px>"))?;
            let block = &rest[start..end];
            let base_line = line_of(text, consumed + start);
            let field = |tag: &str| -> Result<Option<f64>> {
                match xml_tag(block, tag) {
                    Some((v, l)) => parse_number(v, base_line + l - 1).map(Some),
                    None => Ok(None),
                }
            };
            let id =
                field("id_")?.ok_or_else(|| cal_err(base_line, "<px> without <id_>"))? as usize;
            let elevation = field("vertCorrection_")?.ok_or_else(|| {
                cal_err(base_line, format!("laser {id} without <vertCorrection_>"))
            })?;
            let mut laser =
                LaserCalibration::new(elevation, field("rotCorrection_")?.unwrap_or(0.0), 0.0);
            laser.vertical_offset_m = field("vertOffsetCorrection_")?.unwrap_or(0.0) * 0.01;
            laser.horizontal_offset_m = field("horizOffsetCorrection_")?.unwrap_or(0.0) * 0.01;
            laser.distance_offset_m = field("distCorrection_")?.unwrap_or(0.0) * 0.01;
            if lasers.len() <= id {
                if id > 255 {
                    return Err(cal_err(base_line, format!("laser id {id} out of range")));
                }
                lasers.resize(id + 1, None);
            }
            if lasers[id].is_some() {
                return Err(cal_err(base_line, format!("laser id {id} appears twice")));
            }
            lasers[id] = Some(laser);
            consumed += end;
            rest = &rest[end..];
        }
        finish(lasers, None, resolution)
    }
}

fn finish(
    lasers: Vec<Option<LaserCalibration>>,
    declared: Option<usize>,
    resolution: f64,
) -> Result<Calibration> {
    if lasers.is_empty() {
        return Err(cal_err(0, "no lasers found"));
    }
    if let Some(n) = declared
        && n != lasers.len()
    {
        return Err(cal_err(
            0,
            format!("num_lasers is {n} but {} lasers are listed", lasers.len()),
        ));
    }
    if !(resolution > 0.0 && resolution < 0.1) {
        return Err(cal_err(
            0,
            format!("distance resolution {resolution} m is implausible"),
        ));
    }
    let lasers = lasers
        .into_iter()
        .enumerate()
        .map(|(id, l)| l.ok_or_else(|| cal_err(0, format!("laser {id} is missing"))))
        .collect::<Result<Vec<_>>>()?;
    Ok(Calibration::new(lasers, resolution))
}

fn cal_err(line: usize, reason: impl Into<String>) -> Error {
    Error::Calibration {
        line,
        reason: reason.into(),
    }
}

fn parse_number(text: &str, line: usize) -> Result<f64> {
    let t = text.trim();
    t.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| cal_err(line, format!("`{t}` is not a number")))
}

fn parse_key_value(text: &str, line: usize) -> Result<(String, f64)> {
    let (key, value) = text.split_once(':').ok_or_else(|| {
        cal_err(
            line,
            format!("expected `key: value`, found `{}`", text.trim()),
        )
    })?;
    Ok((key.trim().to_owned(), parse_number(value, line)?))
}

/// Finds `<tag>value</tag>` and returns the value and its 1-based line.
fn xml_tag<'t>(text: &'t str, tag: &str) -> Option<(&'t str, usize)> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    let start = text.find(&open)? + open.len();
    let end = start + text[start..].find(&close)?;
    Some((&text[start..end], line_of(text, start)))
}

fn line_of(text: &str, byte: usize) -> usize {
    text.as_bytes()[..byte.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_rings_are_a_permutation_sorted_by_elevation() {
        for model in crate::model::MODELS {
            let c = Calibration::builtin(model);
            assert_eq!(c.lasers.len(), model.lasers());
            let mut by_ring = vec![f64::NAN; c.lasers.len()];
            for (laser, &ring) in c.rings.iter().enumerate() {
                by_ring[ring as usize] = c.lasers[laser].elevation_rad;
            }
            assert!(by_ring.windows(2).all(|w| w[0] <= w[1]), "{model}");
        }
    }

    #[test]
    fn vlp16_offsets_follow_focal_geometry() {
        // The manual's offsets are the beam origins' heights for beams that
        // cross one point 41.9 mm from the axis: offset ≈ −41.9 mm·tan(ω).
        for l in &Calibration::builtin(Model::Vlp16).lasers {
            let geometric = -0.04191 * l.elevation_rad.tan();
            assert!((l.vertical_offset_m - geometric).abs() < 0.1e-3);
        }
    }

    #[test]
    fn block_style_yaml_as_velodyne_decoder_writes_it() {
        let yaml = "distance_resolution: 0.004\nlasers:\n  - laser_id: 0\n    rot_correction: -0.02\n    \
                    vert_correction: -0.43\n    vert_offset_correction: 0.0197\n  - laser_id: 1\n    \
                    rot_correction: 0.07\n    vert_correction: -0.017\nnum_lasers: 2\n";
        let c = Calibration::from_ros_yaml(yaml).unwrap();
        assert_eq!(c.distance_resolution_m, 0.004);
        assert_eq!(c.lasers[0].azimuth_correction_rad, -0.02);
        assert_eq!(c.lasers[0].vertical_offset_m, 0.0197);
        assert_eq!(c.lasers[1].elevation_rad, -0.017);
    }

    #[test]
    fn yaml_errors_name_the_line() {
        let yaml = "lasers:\n- {laser_id: 0, vert_correction: abc}\n";
        match Calibration::from_ros_yaml(yaml) {
            Err(Error::Calibration { line: 2, reason }) => assert!(reason.contains("abc")),
            other => panic!("{other:?}"),
        }
        assert!(
            Calibration::from_ros_yaml("lasers:\n- {laser_id: 3, vert_correction: 0}\n").is_err()
        );
        assert!(
            Calibration::from_ros_yaml(
                "num_lasers: 2\nlasers:\n- {laser_id: 0, vert_correction: 0}\n"
            )
            .is_err()
        );
    }

    #[test]
    fn db_xml_units_are_degrees_and_centimetres() {
        let xml = "<?xml version=\"1.0\"?>\n<DB>\n<distLSB_>0.2</distLSB_>\n<points_>\n\
                   <item><px><id_>1</id_><rotCorrection_>-1.4</rotCorrection_><vertCorrection_>2</vertCorrection_>\
                   <distCorrection_>1.5</distCorrection_><vertOffsetCorrection_>1.12</vertOffsetCorrection_>\
                   <horizOffsetCorrection_>0</horizOffsetCorrection_></px></item>\n\
                   <item><px><id_>0</id_><vertCorrection_>-15</vertCorrection_></px></item>\n</points_></DB>\n";
        let c = Calibration::from_file_text(xml).unwrap();
        assert!((c.distance_resolution_m - 0.002).abs() < 1e-15);
        assert!((c.lasers[1].azimuth_correction_rad - (-1.4f64).to_radians()).abs() < 1e-15);
        assert!((c.lasers[1].vertical_offset_m - 0.0112).abs() < 1e-15);
        assert!((c.lasers[1].distance_offset_m - 0.015).abs() < 1e-15);
        assert_eq!(c.rings, vec![0, 1]);
        let broken = xml.replace("<id_>0</id_>", "<id_>x</id_>");
        match Calibration::from_db_xml(&broken) {
            Err(Error::Calibration { line: 6, .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}

//! The capture shipped in tests/fixtures, made by our own encoders, and the
//! test that proves it is reproducible.
//!
//! `tests/fixtures/vlp16_room.pcap`: a static VLP-16 in a 10 × 8 × 3 m room
//! with a pillar, 600 rpm, strongest return, 0.1 s, with $GPRMC position
//! packets (2024-05-17, from 10:15:30 UTC) so decoding gets absolute time.
//! Regenerate with `LIDAR_GEOREF_WRITE_FIXTURES=1 cargo test -p lidar-georef-cli --test end_to_end fixtures`.

use std::net::SocketAddrV4;

use sensors::nmea::{Date, Rmc, encode_rmc};
use sensors::pcap::{LinkType, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};
use velodyne::encode::{Echo, FiringGeometry, Rotor, encode_rotation, position_packet};
use velodyne::{Calibration, Model, ReturnMode};

use crate::support::fixture;

/// UNIX seconds of the first packet: 2024-05-17T10:15:30Z.
const START_UNIX_S: f64 = 1_715_940_930.0;
/// Data packets in the capture (0.1 s at 754 packets/s).
const PACKETS: usize = 75;

/// Distance along a ray from inside an axis-aligned box to its wall, and which wall.
fn exit_box(o: [f64; 3], d: [f64; 3], min: [f64; 3], max: [f64; 3]) -> (f64, usize) {
    let mut best = (f64::INFINITY, 0);
    for axis in 0..3 {
        if d[axis].abs() < 1e-12 {
            continue;
        }
        let bound = if d[axis] > 0.0 { max[axis] } else { min[axis] };
        let t = (bound - o[axis]) / d[axis];
        if t > 0.0 && t < best.0 {
            best = (t, axis);
        }
    }
    best
}

/// Distance along a ray to an axis-aligned box seen from outside (slab method).
fn enter_box(o: [f64; 3], d: [f64; 3], min: [f64; 3], max: [f64; 3]) -> Option<f64> {
    let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
    for axis in 0..3 {
        if d[axis].abs() < 1e-12 {
            if o[axis] < min[axis] || o[axis] > max[axis] {
                return None;
            }
            continue;
        }
        let (a, b) = (
            (min[axis] - o[axis]) / d[axis],
            (max[axis] - o[axis]) / d[axis],
        );
        near = near.max(a.min(b));
        far = far.min(a.max(b));
    }
    (near <= far && near > 0.0).then_some(near)
}

/// The room: what each firing sees.
fn room(g: &FiringGeometry) -> [Option<Echo>; 2] {
    let (o, d) = (g.origin, g.direction);
    let (wall, axis) = exit_box(o, d, [-4.0, -3.0, -1.2], [6.0, 5.0, 1.8]);
    let mut hit = (wall, [60u8, 60, if d[2] < 0.0 { 20 } else { 40 }][axis]);
    if let Some(t) = enter_box(o, d, [1.5, -1.0, -1.2], [2.1, -0.4, 1.8])
        && t < hit.0
    {
        hit = (t, 200);
    }
    [
        Some(Echo {
            range_m: hit.0,
            reflectivity: hit.1,
        }),
        None,
    ]
}

/// Builds the fixture capture's bytes.
pub fn room_capture() -> Vec<u8> {
    let model = Model::Vlp16;
    let calibration = Calibration::builtin(model);
    let hour_start = (START_UNIX_S / 3600.0).floor() * 3600.0;
    let start_us = (START_UNIX_S - hour_start) * 1e6;
    let rotor = Rotor {
        azimuth_at_zero_deg: 37.0,
        rpm: 600.0,
    };
    let packets = encode_rotation(
        model,
        &calibration,
        ReturnMode::Strongest,
        rotor,
        start_us,
        PACKETS,
        room,
    );
    let sensor: SocketAddrV4 = "192.168.1.201:2368".parse().expect("address");
    let host: SocketAddrV4 = "255.255.255.255:2368".parse().expect("address");
    let host_position: SocketAddrV4 = "255.255.255.255:8308".parse().expect("address");
    let mut writer = PcapWriter::new(
        Vec::new(),
        TimestampResolution::Microsecond,
        LinkType::ETHERNET,
    )
    .expect("pcap writer");
    let period_us = model.timing().packet_period_us(false);
    for (i, packet) in packets.iter().enumerate() {
        let stamp_us = start_us + i as f64 * period_us;
        // The packet leaves after its last firing, then 0.2 ms of network.
        let host_ns = ((hour_start * 1e6 + stamp_us + period_us + 200.0) * 1e3) as i64;
        let frame = udp_ipv4_ethernet_frame(sensor, host, None, packet).expect("frame");
        writer.write_frame(host_ns, &frame).expect("write");
        if i % 25 == 10 {
            // A position packet with the $GPRMC of the last whole second.
            let now = hour_start + stamp_us * 1e-6;
            let second = now.floor();
            let seconds_of_day = second - (second / 86_400.0).floor() * 86_400.0;
            let rmc = Rmc {
                time_of_day_s: Some(seconds_of_day),
                valid: true,
                lat_deg: Some(50.0755),
                lon_deg: Some(14.4378),
                speed_knots: Some(0.0),
                course_deg: Some(0.0),
                date: Some(Date {
                    year: 2024,
                    month: 5,
                    day: 17,
                }),
                magnetic_variation_deg: None,
                mode: Some('A'),
            };
            let mut sentence = Vec::new();
            encode_rmc("GP", &rmc, &mut sentence);
            let payload = position_packet((stamp_us as u64 % 3_600_000_000) as u32, 2, &sentence);
            let frame =
                udp_ipv4_ethernet_frame(sensor, host_position, None, &payload).expect("frame");
            writer.write_frame(host_ns + 50_000, &frame).expect("write");
        }
    }
    writer.into_inner()
}

#[test]
fn shipped_room_capture_is_reproducible_from_our_encoders() {
    let bytes = room_capture();
    let path = fixture("vlp16_room.pcap");
    if std::env::var("LIDAR_GEOREF_WRITE_FIXTURES").as_deref() == Ok("1") {
        std::fs::write(&path, &bytes).expect("write fixture");
    }
    let shipped = std::fs::read(&path).expect("tests/fixtures/vlp16_room.pcap exists");
    assert!(
        shipped == bytes,
        "tests/fixtures/vlp16_room.pcap differs from what the encoders make now"
    );
}

//! `lidar-georef replay`: sends a recorded session back out, each message
//! as it was recorded (one UDP datagram per Velodyne packet, the device
//! messages as a byte stream to a serial port, a pseudo-terminal, UDP or a
//! TCP client), paced by the messages' host receive times at 1× or N×, or as
//! fast as possible.

use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use sensors::mcap::{SessionReader, SessionStream};
use serde_json::json;

use crate::endpoints::{parse_addr, parse_ibeo_addr, parse_serial};
use crate::input::InputBytes;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The session to send (MCAP, DESIGN §6).
    pub session: PathBuf,
    /// Where Velodyne data packets go, `HOST:PORT`.
    #[arg(long, default_value = "127.0.0.1:2368")]
    pub lidar_udp: String,
    /// Where Velodyne position packets go, `HOST:PORT` or `PORT` (on the data host).
    #[arg(long, default_value = "8308")]
    pub position_udp: String,
    /// Serve the Ibeo LUX stream (`/lidar/ibeo`) on TCP: listen on
    /// `HOST:PORT` and send to the first client (as the sensor does on port 12002).
    #[arg(long, value_name = "ADDR")]
    pub lidar_tcp: Option<String>,
    /// Serial port or pseudo-terminal for the IMU stream, `PATH[@BAUD]`.
    #[arg(long, value_name = "PATH[@BAUD]")]
    pub imu_serial: Option<String>,
    /// Serial port or pseudo-terminal for the GNSS stream, `PATH[@BAUD]`.
    #[arg(long, value_name = "PATH[@BAUD]")]
    pub gnss_serial: Option<String>,
    /// Send the IMU messages as UDP datagrams to `HOST:PORT` (one per message).
    #[arg(long, value_name = "ADDR")]
    pub imu_udp: Option<String>,
    /// Serve the GNSS stream on TCP: listen on `HOST:PORT` and send to the
    /// first client (as a receiver streaming over Ethernet does).
    #[arg(long, value_name = "ADDR")]
    pub gnss_tcp: Option<String>,
    /// Replay speed: a factor of real time (`1`, `4`, `0.5`) or `max`.
    #[arg(long, default_value = "1")]
    pub speed: String,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A destination for one group of streams.
enum Sink {
    Udp(UdpSocket, SocketAddr),
    Bytes(Box<dyn Write>),
}

#[derive(Default, Clone, Copy)]
struct Sent {
    messages: u64,
    bytes: u64,
    errors: u64,
}

/// Listens on `addr` and waits for the first client (as a sensor serving its stream does).
fn serve_tcp(what: &str, addr: SocketAddr) -> Result<Sink> {
    let listener = TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr}"))?;
    eprintln!("replay: waiting for a {what} client on {addr}");
    let (client, _): (TcpStream, _) = listener.accept()?;
    client.set_nodelay(true)?;
    Ok(Sink::Bytes(Box::new(client)))
}

pub fn run(args: ReplayArgs) -> Result<()> {
    let speed: Option<f64> = match args.speed.as_str() {
        "max" => None,
        s => match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => Some(v),
            _ => bail!("--speed: expected a positive number or `max`, got `{s}`"),
        },
    };
    let lidar = parse_addr(&args.lidar_udp, None).context("--lidar-udp")?;
    let position = parse_addr(&args.position_udp, Some(lidar.ip())).context("--position-udp")?;
    let socket = UdpSocket::bind(if lidar.is_ipv4() {
        "0.0.0.0:0"
    } else {
        "[::]:0"
    })
    .context("cannot open a UDP socket")?;
    let _ = socket2::SockRef::from(&socket).set_send_buffer_size(4 << 20);
    let udp = |addr| -> Result<Sink> { Ok(Sink::Udp(socket.try_clone()?, addr)) };
    let serial = |spec: &str| -> Result<Sink> {
        let (path, baud) = parse_serial(spec)?;
        let port = serialport::new(path.to_string_lossy(), baud)
            .timeout(Duration::from_secs(5))
            .open_native()
            .with_context(|| format!("cannot open serial port {}", path.display()))?;
        Ok(Sink::Bytes(Box::new(port)))
    };
    let mut imu = match (&args.imu_serial, &args.imu_udp) {
        (Some(s), _) => Some(serial(s)?),
        (None, Some(a)) => Some(udp(parse_addr(a, None).context("--imu-udp")?)?),
        (None, None) => None,
    };
    let mut gnss = match (&args.gnss_serial, &args.gnss_tcp) {
        (Some(s), _) => Some(serial(s)?),
        (None, Some(a)) => Some(serve_tcp(
            "GNSS",
            parse_addr(a, None).context("--gnss-tcp")?,
        )?),
        (None, None) => None,
    };
    let mut lux = match &args.lidar_tcp {
        Some(a) => Some(serve_tcp(
            "LiDAR",
            parse_ibeo_addr(a).context("--lidar-tcp")?,
        )?),
        None => None,
    };
    let mut lidar_sink = udp(lidar)?;
    let mut position_sink = udp(position)?;

    let input = InputBytes::open(&args.session)?;
    let mut reader = SessionReader::new(input.bytes())
        .with_context(|| format!("{}: not an MCAP session", args.session.display()))?;
    let mut sent: std::collections::BTreeMap<String, Sent> = Default::default();
    let mut skipped: std::collections::BTreeMap<String, u64> = Default::default();
    let start = Instant::now();
    let mut first_log: Option<u64> = None;
    let mut latest_log = 0u64;
    let mut max_late_s: f64 = 0.0;
    while let Some(m) = reader.next_message() {
        let sink = match m.channel.stream {
            SessionStream::VelodyneData => Some(&mut lidar_sink),
            SessionStream::VelodynePosition => Some(&mut position_sink),
            SessionStream::Ibeo => lux.as_mut(),
            SessionStream::Mip => imu.as_mut(),
            SessionStream::Sbp | SessionStream::Novatel | SessionStream::Nmea => gnss.as_mut(),
            _ => None,
        };
        let Some(sink) = sink else {
            *skipped.entry(m.channel.topic.clone()).or_default() += 1;
            continue;
        };
        // Pace by log time: message i leaves at start + (t_i − t_0) / speed.
        latest_log = latest_log.max(m.log_time_ns);
        let t0 = *first_log.get_or_insert(m.log_time_ns);
        if let Some(speed) = speed {
            let due = Duration::from_secs_f64((latest_log - t0) as f64 * 1e-9 / speed);
            let now = start.elapsed();
            if due > now {
                std::thread::sleep(due - now);
            } else {
                max_late_s = max_late_s.max((now - due).as_secs_f64());
            }
        }
        let entry = sent.entry(m.channel.topic.clone()).or_default();
        let ok = match sink {
            Sink::Udp(socket, addr) => socket.send_to(m.data, *addr).is_ok(),
            Sink::Bytes(w) => w.write_all(m.data).is_ok(),
        };
        if ok {
            entry.messages += 1;
            entry.bytes += m.data.len() as u64;
        } else {
            entry.errors += 1;
        }
    }
    for sink in [imu.as_mut(), gnss.as_mut(), lux.as_mut()]
        .into_iter()
        .flatten()
    {
        if let Sink::Bytes(w) = sink {
            w.flush()?;
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let total: u64 = sent.values().map(|s| s.messages).sum();
    let errors: u64 = sent.values().map(|s| s.errors).sum();
    let recovery = reader.report();
    // A damaged session is said, as convert says it: what came before the
    // damage was sent; nothing at all is an error.
    let damage = recovery.damage();
    if let Some(damage) = &damage {
        if total == 0 {
            bail!("{}: {damage}; nothing replayed", args.session.display());
        }
        eprintln!(
            "warning: {}: {damage}; replayed what came before",
            args.session.display()
        );
    }
    let summary = json!({
        "session": args.session.display().to_string(),
        "speed": speed.map_or(json!("max"), |s| json!(s)),
        "messages_sent": total,
        "send_errors": errors,
        "wall_time_s": wall_s,
        "messages_per_s": if wall_s > 0.0 { total as f64 / wall_s } else { 0.0 },
        "session_span_s": first_log.map(|t0| (latest_log - t0) as f64 * 1e-9),
        "max_late_s": max_late_s,
        "topics": sent.iter().map(|(t, s)| (t.clone(), json!({"messages": s.messages, "bytes": s.bytes, "errors": s.errors}))).collect::<serde_json::Map<_, _>>(),
        "not_sent": skipped,
        "session_complete": recovery.complete,
        "session_unreadable_bytes": recovery.unreadable_bytes,
        "container_error": damage,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "replayed {total} messages in {wall_s:.3} s ({:.0} messages/s, speed {}), {errors} send errors",
            if wall_s > 0.0 {
                total as f64 / wall_s
            } else {
                0.0
            },
            speed.map_or("max".to_owned(), |s| format!("{s}x")),
        );
        for (topic, s) in &sent {
            println!(
                "  {topic:<28} {:>9} messages {:>12} bytes",
                s.messages, s.bytes
            );
        }
        for (topic, n) in &skipped {
            println!("  {topic:<28} {n:>9} not sent (no destination)");
        }
        if max_late_s > 0.01 {
            println!("  fell behind the schedule by up to {max_late_s:.3} s");
        }
    }
    if errors > 0 {
        bail!("{errors} messages could not be sent");
    }
    Ok(())
}

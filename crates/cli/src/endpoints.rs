//! Network and serial endpoints as given on the command line (`record`,
//! `replay`).

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

/// `HOST:PORT`, or a bare `PORT` on `default_ip` (0.0.0.0 when none).
pub fn parse_addr(s: &str, default_ip: Option<IpAddr>) -> Result<SocketAddr> {
    if let Ok(port) = s.parse::<u16>() {
        return Ok(SocketAddr::new(
            default_ip.unwrap_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED)),
            port,
        ));
    }
    use std::net::ToSocketAddrs;
    s.to_socket_addrs()
        .with_context(|| format!("`{s}` is not HOST:PORT"))?
        .next()
        .with_context(|| format!("`{s}` resolves to no address"))
}

/// `PATH[@BAUD]` (115200 baud when not given).
pub fn parse_serial(s: &str) -> Result<(PathBuf, u32)> {
    match s.rsplit_once('@') {
        Some((path, baud)) if !path.is_empty() => {
            let baud: u32 =
                baud.parse().ok().filter(|b| *b > 0).with_context(|| {
                    format!("`{s}`: baud rate `{baud}` is not a positive integer")
                })?;
            Ok((PathBuf::from(path), baud))
        }
        _ if !s.is_empty() => Ok((PathBuf::from(s), 115_200)),
        _ => bail!("empty serial port"),
    }
}

/// The Ibeo LUX's TCP port when the address gives none.
pub const IBEO_TCP_PORT: u16 = 12002;

/// `HOST[:PORT]` of an Ibeo LUX (port [`IBEO_TCP_PORT`] when not given).
pub fn parse_ibeo_addr(s: &str) -> Result<SocketAddr> {
    if let Ok(ip) = s.parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, IBEO_TCP_PORT));
    }
    if !s.contains(':') && s.parse::<u16>().is_err() {
        return parse_addr(&format!("{s}:{IBEO_TCP_PORT}"), None);
    }
    parse_addr(s, None)
}

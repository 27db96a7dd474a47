//! Link layers: from a captured frame to the IP packet inside it.
//!
//! Header layouts from tcpdump.org's link-layer header types list:
//! - Ethernet (1): destination MAC, source MAC, EtherType; 802.1Q (0x8100),
//!   802.1ad (0x88A8) and pre-standard QinQ (0x9100) tags of 4 bytes each
//!   (TCI, inner EtherType), any number of them;
//! - Linux cooked SLL (113): packet type, ARPHRD type, address length
//!   (u16 each), 8 address bytes, protocol (EtherType) — 16 bytes;
//! - Linux cooked SLL2 (276): protocol (EtherType, u16), reserved (u16),
//!   interface index (u32), ARPHRD type (u16), packet type (u8), address
//!   length (u8), 8 address bytes — 20 bytes;
//! - BSD null (0): 4-byte address family in the capturing host's byte order;
//!   BSD loopback (108): the same in network byte order (AF_INET = 2,
//!   AF_INET6 = 10, 24, 28 or 30 depending on the OS);
//! - raw IP (101, and the older 12/14), IPv4 (228), IPv6 (229).

use super::be_u16;

/// A pcap/pcapng link-layer header type (LINKTYPE_* number).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LinkType(pub u16);

impl LinkType {
    /// BSD loopback encapsulation, address family in host byte order.
    pub const NULL: LinkType = LinkType(0);
    /// IEEE 802.3 Ethernet.
    pub const ETHERNET: LinkType = LinkType(1);
    /// Raw IP (the DLT_RAW number some systems write).
    pub const RAW_LEGACY_12: LinkType = LinkType(12);
    /// Raw IP (the DLT_RAW number OpenBSD writes).
    pub const RAW_LEGACY_14: LinkType = LinkType(14);
    /// Raw IPv4 or IPv6, version from the first nibble.
    pub const RAW: LinkType = LinkType(101);
    /// OpenBSD loopback, address family in network byte order.
    pub const LOOP: LinkType = LinkType(108);
    /// Linux cooked capture v1 (SLL).
    pub const LINUX_SLL: LinkType = LinkType(113);
    /// Raw IPv4.
    pub const IPV4: LinkType = LinkType(228);
    /// Raw IPv6.
    pub const IPV6: LinkType = LinkType(229);
    /// Linux cooked capture v2 (SLL2).
    pub const LINUX_SLL2: LinkType = LinkType(276);
}

impl std::fmt::Display for LinkType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match *self {
            LinkType::NULL => "NULL",
            LinkType::ETHERNET => "ETHERNET",
            LinkType::RAW | LinkType::RAW_LEGACY_12 | LinkType::RAW_LEGACY_14 => "RAW",
            LinkType::LOOP => "LOOP",
            LinkType::LINUX_SLL => "LINUX_SLL",
            LinkType::IPV4 => "IPV4",
            LinkType::IPV6 => "IPV6",
            LinkType::LINUX_SLL2 => "LINUX_SLL2",
            _ => return write!(f, "LINKTYPE {}", self.0),
        };
        f.write_str(name)
    }
}

pub(crate) const ETHERTYPE_IPV4: u16 = 0x0800;
pub(crate) const ETHERTYPE_IPV6: u16 = 0x86DD;
pub(crate) const ETHERTYPE_VLAN: u16 = 0x8100;
pub(crate) const ETHERTYPE_QINQ: u16 = 0x88A8;
const ETHERTYPE_QINQ_OLD: u16 = 0x9100;

/// What a frame's link layer carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NetworkLayer<'a> {
    /// An IPv4 packet (possibly followed by link padding).
    Ipv4(&'a [u8]),
    /// An IPv6 packet (possibly followed by link padding).
    Ipv6(&'a [u8]),
    /// Another protocol (ARP, LLC, ...).
    NotIp,
    /// The frame is shorter than its link header.
    Short,
    /// A link type this reader does not decode.
    UnsupportedLink,
}

/// Strips the link-layer header of `frame`.
pub(crate) fn network_layer(link: LinkType, frame: &[u8]) -> NetworkLayer<'_> {
    match link {
        LinkType::ETHERNET => match be_u16(frame, 12) {
            Some(ethertype) => after_ethertype(ethertype, frame.get(14..).unwrap_or(&[])),
            None => NetworkLayer::Short,
        },
        LinkType::LINUX_SLL => match be_u16(frame, 14) {
            Some(ethertype) => after_ethertype(ethertype, frame.get(16..).unwrap_or(&[])),
            None => NetworkLayer::Short,
        },
        LinkType::LINUX_SLL2 => match (be_u16(frame, 0), frame.get(20..)) {
            (Some(ethertype), Some(rest)) => after_ethertype(ethertype, rest),
            _ => NetworkLayer::Short,
        },
        LinkType::NULL | LinkType::LOOP => {
            let (Some(family), Some(rest)) = (frame.get(..4), frame.get(4..)) else {
                return NetworkLayer::Short;
            };
            // NULL is in the writer's byte order: accept the value either way round.
            let family = match family {
                [f, 0, 0, 0] | [0, 0, 0, f] => *f,
                _ => return NetworkLayer::NotIp,
            };
            match family {
                2 => NetworkLayer::Ipv4(rest),
                10 | 24 | 28 | 30 => NetworkLayer::Ipv6(rest),
                _ => NetworkLayer::NotIp,
            }
        }
        LinkType::RAW | LinkType::RAW_LEGACY_12 | LinkType::RAW_LEGACY_14 => {
            match frame.first().map(|b| b >> 4) {
                Some(4) => NetworkLayer::Ipv4(frame),
                Some(6) => NetworkLayer::Ipv6(frame),
                Some(_) => NetworkLayer::NotIp,
                None => NetworkLayer::Short,
            }
        }
        LinkType::IPV4 => NetworkLayer::Ipv4(frame),
        LinkType::IPV6 => NetworkLayer::Ipv6(frame),
        _ => NetworkLayer::UnsupportedLink,
    }
}

/// Follows VLAN tags from an EtherType to the network layer.
fn after_ethertype(mut ethertype: u16, mut rest: &[u8]) -> NetworkLayer<'_> {
    loop {
        match ethertype {
            ETHERTYPE_IPV4 => return NetworkLayer::Ipv4(rest),
            ETHERTYPE_IPV6 => return NetworkLayer::Ipv6(rest),
            ETHERTYPE_VLAN | ETHERTYPE_QINQ | ETHERTYPE_QINQ_OLD => {
                // tag: TCI (u16), inner EtherType (u16)
                match (be_u16(rest, 2), rest.get(4..)) {
                    (Some(inner), Some(after)) => {
                        ethertype = inner;
                        rest = after;
                    }
                    _ => return NetworkLayer::Short,
                }
            }
            _ => return NetworkLayer::NotIp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_family_either_byte_order() {
        assert_eq!(
            network_layer(LinkType::NULL, &[2, 0, 0, 0, 0x45]),
            NetworkLayer::Ipv4(&[0x45])
        );
        assert_eq!(
            network_layer(LinkType::LOOP, &[0, 0, 0, 30, 0x60]),
            NetworkLayer::Ipv6(&[0x60])
        );
        assert_eq!(
            network_layer(LinkType::NULL, &[7, 0, 0, 0]),
            NetworkLayer::NotIp
        );
        assert_eq!(network_layer(LinkType::NULL, &[2, 0]), NetworkLayer::Short);
    }

    #[test]
    fn cut_vlan_tag_is_short() {
        let mut frame = vec![0u8; 12];
        frame.extend_from_slice(&[0x81, 0x00, 0x00]);
        assert_eq!(
            network_layer(LinkType::ETHERNET, &frame),
            NetworkLayer::Short
        );
        assert_eq!(
            network_layer(LinkType(9999), &frame),
            NetworkLayer::UnsupportedLink
        );
    }
}

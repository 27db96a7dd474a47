//! Live sources for recording: one receive thread per source (a UDP socket,
//! a TCP connection, a serial port), each message framed
//! ([`crate::stream::StreamFramer`] for device streams, an
//! [`ExternalStreamFramer`] the binary supplies for protocols `sensors` does
//! not know, such as an Ibeo LUX's TCP stream, one datagram per message for
//! Velodyne UDP), stamped with the host receive time right after
//! the read returned, and sent to a bounded queue that one writer drains.
//!
//! Nothing is dropped silently: [`SourceCounters`] count the messages and
//! bytes received, the messages the full queue refused, datagrams of the
//! wrong size, and the framer's bad checksums and skipped bytes.
//!
//! Host receive times are UTC from the system clock, ns since the UNIX
//! epoch, and never go back within a source: a clock step back is held at
//! the last time and counted ([`SourceCounters::clock_steps_back`]).

use std::io::Read;
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use crossbeam_channel::{Sender, TrySendError};

use crate::error::{Error, Result};
use crate::mcap::SessionStream;
use crate::stream::{DeviceProtocol, StreamFramer};

/// How often a blocked receive wakes up to look at the stop flag.
const POLL_INTERVAL: Duration = Duration::from_millis(50);

/// Largest datagram read, bytes.
const MAX_DATAGRAM: usize = 65_536;

/// One received message: its stream, host receive time and bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReceivedMessage {
    /// The session stream it is recorded on.
    pub stream: SessionStream,
    /// Host receive time, ns since the UNIX epoch (UTC).
    pub host_receive_ns: u64,
    /// The message: one datagram payload or one framed device message.
    pub data: Vec<u8>,
}

/// Where a source's bytes come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// A UDP socket bound to this address.
    Udp {
        /// Local address to bind (`0.0.0.0:2368`).
        bind: SocketAddr,
        /// Kernel receive buffer asked for, bytes (the kernel may grant less).
        receive_buffer_bytes: usize,
    },
    /// A TCP connection to a receiver that streams its output.
    Tcp {
        /// The receiver's address.
        connect: SocketAddr,
    },
    /// A serial port (or a pseudo-terminal) in raw mode.
    Serial {
        /// Device path (`/dev/ttyACM0`, `/dev/pts/3`).
        path: PathBuf,
        /// Baud rate, bits per second.
        baud: u32,
    },
}

/// A framer for a byte stream in a protocol `sensors` does not know (an
/// Ibeo LUX's TCP stream): the binary supplies it, the receive thread runs
/// it. One framer per connection, fed the bytes as they arrive.
pub trait ExternalStreamFramer {
    /// Takes the next bytes of the stream and hands each complete message
    /// (header included, as recorded) to `emit`.
    fn push(&mut self, chunk: &[u8], emit: &mut dyn FnMut(&[u8]));
    /// Ends the stream: hands out what is still complete; the rest counts
    /// as skipped.
    fn finish(&mut self, emit: &mut dyn FnMut(&[u8]));
    /// What was rejected or skipped so far.
    fn counts(&self) -> ExternalFramingCounts;
}

/// What an [`ExternalStreamFramer`] rejected or skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExternalFramingCounts {
    /// Frame candidates rejected (a header with an impossible size, ...).
    pub rejected_frames: u64,
    /// Bytes skipped between messages, including an incomplete tail.
    pub skipped_bytes: u64,
}

/// An externally supplied framing: a protocol name and how to make its
/// framer. Two are equal when their protocol names are.
#[derive(Clone, Copy)]
pub struct ExternalFraming {
    /// Protocol name (`ibeo`), shown in `Debug` output and errors.
    pub protocol: &'static str,
    /// Makes a fresh framer (one per connection).
    pub make: fn() -> Box<dyn ExternalStreamFramer>,
}

impl std::fmt::Debug for ExternalFraming {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ExternalFraming")
            .field("protocol", &self.protocol)
            .finish_non_exhaustive()
    }
}

impl PartialEq for ExternalFraming {
    fn eq(&self, other: &Self) -> bool {
        self.protocol == other.protocol
    }
}

impl Eq for ExternalFraming {}

/// How a source's bytes become messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Framing {
    /// One UDP datagram is one message; datagrams of another size than
    /// `size` (when given) are counted and skipped.
    Datagram {
        /// The only payload size accepted, bytes.
        size: Option<usize>,
    },
    /// A device byte stream framed by its protocol.
    Device(DeviceProtocol),
    /// A byte stream framed by a framer the caller supplies (Ibeo).
    External(ExternalFraming),
}

/// One live source.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveSource {
    /// Name in status lines and summaries (`lidar`, `position`, `imu`, `gnss`).
    pub name: String,
    /// The stream its messages are recorded on.
    pub stream: SessionStream,
    /// Where the bytes come from.
    pub endpoint: Endpoint,
    /// How they are framed.
    pub framing: Framing,
}

/// Counts of one source, updated by its receive thread (relaxed atomics).
#[derive(Debug, Default)]
pub struct SourceCounters {
    /// Messages put on the queue.
    pub messages: AtomicU64,
    /// Bytes of those messages.
    pub bytes: AtomicU64,
    /// Messages dropped because the queue was full.
    pub queue_overflows: AtomicU64,
    /// Datagrams skipped because of their size.
    pub wrong_size_datagrams: AtomicU64,
    /// Frame candidates with a bad checksum.
    pub bad_checksums: AtomicU64,
    /// Bytes skipped between frames (noise, bad frames).
    pub skipped_bytes: AtomicU64,
    /// Frame candidates an external framer rejected (Ibeo headers with an
    /// impossible size).
    pub rejected_frames: AtomicU64,
    /// Times the host clock stepped back (held at the last time).
    pub clock_steps_back: AtomicU64,
    /// The source has stopped (stop flag, end of stream or error).
    pub finished: AtomicBool,
}

impl SourceCounters {
    /// Messages put on the queue so far.
    pub fn messages(&self) -> u64 {
        self.messages.load(Ordering::Relaxed)
    }
}

/// A running receive thread.
#[derive(Debug)]
pub struct RunningSource {
    /// The source.
    pub source: LiveSource,
    /// Its counters.
    pub counters: Arc<SourceCounters>,
    /// The local address of a UDP socket (useful when bound to port 0).
    pub local_addr: Option<SocketAddr>,
    handle: JoinHandle<Result<()>>,
}

impl RunningSource {
    /// Waits for the thread; returns the error that ended it, if any.
    pub fn join(self) -> Result<()> {
        self.handle
            .join()
            .unwrap_or_else(|_| Err(Error::Io(std::io::Error::other("receive thread panicked"))))
    }
}

/// Host receive time now, ns since the UNIX epoch.
pub fn host_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Non-decreasing host times of one source.
struct HostClock {
    last: u64,
    counters: Arc<SourceCounters>,
}

impl HostClock {
    fn now(&mut self) -> u64 {
        let t = host_now_ns();
        if t < self.last {
            self.counters
                .clock_steps_back
                .fetch_add(1, Ordering::Relaxed);
            return self.last;
        }
        self.last = t;
        t
    }
}

/// Puts messages on the queue, counting what the full queue refuses.
struct Outlet {
    stream: SessionStream,
    sender: Sender<ReceivedMessage>,
    counters: Arc<SourceCounters>,
    disconnected: bool,
}

impl Outlet {
    fn send(&mut self, host_receive_ns: u64, data: &[u8]) {
        let message = ReceivedMessage {
            stream: self.stream.clone(),
            host_receive_ns,
            data: data.to_vec(),
        };
        match self.sender.try_send(message) {
            Ok(()) => {
                self.counters.messages.fetch_add(1, Ordering::Relaxed);
                self.counters
                    .bytes
                    .fetch_add(data.len() as u64, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) => {
                self.counters
                    .queue_overflows
                    .fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => self.disconnected = true,
        }
    }
}

fn io_error(what: &str, e: std::io::Error) -> Error {
    Error::Io(std::io::Error::new(e.kind(), format!("{what}: {e}")))
}

/// Opens a source's socket or port and starts its receive thread. The
/// thread runs until `stop` is set, the stream ends, or the queue's
/// receiver is gone.
pub fn spawn(
    source: LiveSource,
    sender: Sender<ReceivedMessage>,
    stop: Arc<AtomicBool>,
) -> Result<RunningSource> {
    let counters = Arc::new(SourceCounters::default());
    let outlet = Outlet {
        stream: source.stream.clone(),
        sender,
        counters: Arc::clone(&counters),
        disconnected: false,
    };
    let clock = HostClock {
        last: 0,
        counters: Arc::clone(&counters),
    };
    let framing = source.framing;
    let name = source.name.clone();
    let (reader, local_addr): (Box<dyn FnOnce() -> Result<()> + Send>, _) = match &source.endpoint {
        Endpoint::Udp {
            bind,
            receive_buffer_bytes,
        } => {
            let socket = udp_socket(*bind, *receive_buffer_bytes)
                .map_err(|e| io_error(&format!("{name}: UDP {bind}"), e))?;
            let local = socket.local_addr().ok();
            let c = Arc::clone(&counters);
            let stop = Arc::clone(&stop);
            (
                Box::new(move || udp_loop(socket, framing, outlet, clock, &c, &stop)),
                local,
            )
        }
        Endpoint::Tcp { connect } => {
            let stream = TcpStream::connect_timeout(connect, Duration::from_secs(5))
                .map_err(|e| io_error(&format!("{name}: TCP {connect}"), e))?;
            stream
                .set_read_timeout(Some(POLL_INTERVAL))
                .map_err(|e| io_error(&name, e))?;
            let c = Arc::clone(&counters);
            let stop = Arc::clone(&stop);
            (
                Box::new(move || byte_loop(stream, framing, outlet, clock, &c, &stop)),
                None,
            )
        }
        Endpoint::Serial { path, baud } => {
            let port = serialport::new(path.to_string_lossy(), *baud)
                .timeout(POLL_INTERVAL)
                .open_native()
                .map_err(|e| {
                    Error::Io(std::io::Error::other(format!(
                        "{name}: serial port {}: {e}",
                        path.display()
                    )))
                })?;
            let c = Arc::clone(&counters);
            let stop = Arc::clone(&stop);
            (
                Box::new(move || byte_loop(port, framing, outlet, clock, &c, &stop)),
                None,
            )
        }
    };
    let thread_counters = Arc::clone(&counters);
    let handle = std::thread::Builder::new()
        .name(format!("recv-{}", source.name))
        .spawn(move || {
            let result = reader();
            thread_counters.finished.store(true, Ordering::Relaxed);
            result
        })
        .map_err(Error::Io)?;
    Ok(RunningSource {
        source,
        counters,
        local_addr,
        handle,
    })
}

fn udp_socket(bind: SocketAddr, receive_buffer_bytes: usize) -> std::io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::for_address(bind), Type::DGRAM, Some(Protocol::UDP))?;
    // No SO_REUSEADDR/SO_REUSEPORT: a second socket on the same port (another
    // recorder) must fail to bind, not share the datagrams and leave this
    // one with nothing. UDP has no TIME_WAIT, so a restart rebinds at once.
    if receive_buffer_bytes > 0 {
        // The kernel caps this at net.core.rmem_max; what it grants is enough to try.
        let _ = socket.set_recv_buffer_size(receive_buffer_bytes);
    }
    socket.bind(&bind.into())?;
    let socket: UdpSocket = socket.into();
    socket.set_read_timeout(Some(POLL_INTERVAL))?;
    Ok(socket)
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::Interrupted
    )
}

/// The framer of a byte stream: a device protocol's or an external one.
enum ByteFramer {
    Device(StreamFramer),
    External(Box<dyn ExternalStreamFramer>),
}

impl ByteFramer {
    fn new(framing: Framing) -> Option<ByteFramer> {
        match framing {
            Framing::Device(p) => Some(ByteFramer::Device(StreamFramer::new(p))),
            Framing::External(e) => Some(ByteFramer::External((e.make)())),
            Framing::Datagram { .. } => None,
        }
    }

    fn push(&mut self, bytes: &[u8], t: u64, outlet: &mut Outlet) {
        match self {
            ByteFramer::Device(f) => f.push(bytes, |frame| outlet.send(t, frame)),
            ByteFramer::External(f) => f.push(bytes, &mut |frame| outlet.send(t, frame)),
        }
    }

    /// The receive timed out: a device framer hands out a frame it holds
    /// back for want of the next start byte.
    fn idle(&mut self, t: u64, outlet: &mut Outlet) {
        if let ByteFramer::Device(f) = self {
            f.flush_idle(|frame| outlet.send(t, frame));
        }
    }

    fn finish(&mut self, t: u64, outlet: &mut Outlet) {
        match self {
            ByteFramer::Device(f) => f.finish(|frame| outlet.send(t, frame)),
            ByteFramer::External(f) => f.finish(&mut |frame| outlet.send(t, frame)),
        }
    }

    fn store_counts(&self, counters: &SourceCounters) {
        let (bad_checksums, skipped, rejected) = match self {
            ByteFramer::Device(f) => {
                let s = f.stats();
                (s.bad_checksums, s.skipped_bytes + s.truncated_tail_bytes, 0)
            }
            ByteFramer::External(f) => {
                let c = f.counts();
                (0, c.skipped_bytes, c.rejected_frames)
            }
        };
        counters
            .bad_checksums
            .store(bad_checksums, Ordering::Relaxed);
        counters.skipped_bytes.store(skipped, Ordering::Relaxed);
        counters.rejected_frames.store(rejected, Ordering::Relaxed);
    }
}

fn udp_loop(
    socket: UdpSocket,
    framing: Framing,
    mut outlet: Outlet,
    mut clock: HostClock,
    counters: &SourceCounters,
    stop: &AtomicBool,
) -> Result<()> {
    let mut buffer = vec![0u8; MAX_DATAGRAM];
    let mut framer = ByteFramer::new(framing);
    while !stop.load(Ordering::Relaxed) && !outlet.disconnected {
        let n = match socket.recv(&mut buffer) {
            Ok(n) => n,
            Err(e) if is_timeout(&e) => {
                if let Some(f) = framer.as_mut() {
                    f.idle(clock.now(), &mut outlet);
                }
                continue;
            }
            Err(e) => return Err(Error::Io(e)),
        };
        let t = clock.now();
        let Some(datagram) = buffer.get(..n) else {
            continue;
        };
        match (&mut framer, framing) {
            (Some(f), _) => {
                f.push(datagram, t, &mut outlet);
                f.store_counts(counters);
            }
            (None, Framing::Datagram { size: Some(size) }) if n != size => {
                counters
                    .wrong_size_datagrams
                    .fetch_add(1, Ordering::Relaxed);
            }
            (None, _) => outlet.send(t, datagram),
        }
    }
    if let Some(f) = framer.as_mut() {
        f.finish(clock.now(), &mut outlet);
        f.store_counts(counters);
    }
    Ok(())
}

fn byte_loop(
    mut input: impl Read,
    framing: Framing,
    mut outlet: Outlet,
    mut clock: HostClock,
    counters: &SourceCounters,
    stop: &AtomicBool,
) -> Result<()> {
    let Some(mut framer) = ByteFramer::new(framing) else {
        return Err(Error::Unsupported {
            what: "live source",
            offset: 0,
            reason: "datagram framing on a byte stream".to_owned(),
        });
    };
    let mut buffer = vec![0u8; 16 * 1024];
    let mut result = Ok(());
    while !stop.load(Ordering::Relaxed) && !outlet.disconnected {
        match input.read(&mut buffer) {
            Ok(0) => break,
            Ok(n) => {
                let t = clock.now();
                if let Some(bytes) = buffer.get(..n) {
                    framer.push(bytes, t, &mut outlet);
                }
                framer.store_counts(counters);
            }
            Err(e) if is_timeout(&e) => framer.idle(clock.now(), &mut outlet),
            Err(e) => {
                result = Err(Error::Io(e));
                break;
            }
        }
    }
    framer.finish(clock.now(), &mut outlet);
    framer.store_counts(counters);
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::net::TcpListener;

    /// Lines ending in `\n` are messages; a line longer than 8 bytes is rejected.
    #[derive(Default)]
    struct LineFramer {
        held: Vec<u8>,
        counts: ExternalFramingCounts,
    }

    impl ExternalStreamFramer for LineFramer {
        fn push(&mut self, chunk: &[u8], emit: &mut dyn FnMut(&[u8])) {
            for &b in chunk {
                self.held.push(b);
                if b == b'\n' {
                    if self.held.len() > 8 {
                        self.counts.rejected_frames += 1;
                        self.counts.skipped_bytes += self.held.len() as u64;
                    } else {
                        emit(&self.held);
                    }
                    self.held.clear();
                }
            }
        }
        fn finish(&mut self, _emit: &mut dyn FnMut(&[u8])) {
            self.counts.skipped_bytes += self.held.len() as u64;
            self.held.clear();
        }
        fn counts(&self) -> ExternalFramingCounts {
            self.counts
        }
    }

    #[test]
    fn an_external_framer_frames_a_tcp_stream_and_counts_its_skips() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let framing = ExternalFraming {
            protocol: "lines",
            make: || Box::new(LineFramer::default()),
        };
        assert_eq!(
            format!("{framing:?}"),
            r#"ExternalFraming { protocol: "lines", .. }"#
        );
        let source = LiveSource {
            name: "lidar".into(),
            stream: SessionStream::Ibeo,
            endpoint: Endpoint::Tcp { connect: addr },
            framing: Framing::External(framing),
        };
        let (sender, receiver) = crossbeam_channel::bounded(16);
        let stop = Arc::new(AtomicBool::new(false));
        let running = spawn(source, sender, stop).unwrap();
        let (mut peer, _) = listener.accept().unwrap();
        // Cut mid-message: the framer joins the pieces.
        peer.write_all(b"one\ntw").unwrap();
        peer.flush().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        peer.write_all(b"o\nmuch too long\nthree\ncut").unwrap();
        drop(peer);
        let counters = Arc::clone(&running.counters);
        running.join().unwrap();
        let got: Vec<ReceivedMessage> = receiver.iter().collect();
        let data: Vec<&[u8]> = got.iter().map(|m| m.data.as_slice()).collect();
        assert_eq!(data, [&b"one\n"[..], b"two\n", b"three\n"]);
        assert!(got.iter().all(|m| m.stream == SessionStream::Ibeo));
        assert!(
            got.windows(2)
                .all(|w| w[0].host_receive_ns <= w[1].host_receive_ns)
        );
        assert_eq!(counters.messages(), 3);
        assert_eq!(counters.rejected_frames.load(Ordering::Relaxed), 1);
        assert_eq!(counters.skipped_bytes.load(Ordering::Relaxed), 14 + 3);
    }
}

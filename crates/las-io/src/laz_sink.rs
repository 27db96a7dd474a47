//! The LAZ sink: chunks of packed records (LASzip layered compression,
//! [`LAZ_CHUNK_POINTS`](crate::writer::LAZ_CHUNK_POINTS) points each)
//! compressed on the rayon pool while the next ones are packed, and written
//! to the file in order with their chunk table. Our own
//! `laszip_encode::ChunkEncoder` compresses the items it writes (POINT14 v3
//! and BYTE14 v3); the `laz` crate's compressor any other item list.

use std::collections::VecDeque;
use std::fs::File;
use std::io::Write;
use std::ops::Range;
use std::sync::{Arc, Mutex, mpsc};

use laszip_encode::ChunkEncoder;
use laz::LazItemType;
use laz::LazVlr;
use laz::laszip::{ChunkTable, ChunkTableEntry};

/// A compressed LAZ job: the bytes of whole chunks, or what went wrong.
type CompressedChunk = std::result::Result<Vec<u8>, String>;

/// How chunks are compressed.
pub(crate) enum ChunkCoder {
    /// Our own monomorphic encoder (`laszip-encode`), for the LASzip items
    /// it writes: POINT14 v3 and BYTE14 v3. Idle encoders and output
    /// buffers are kept for the next jobs.
    Own(Arc<ChunkCoderPool>),
    /// The `laz` crate's compressor, for any other item list.
    Laz,
}

/// Encoders and chunk buffers shared by the compression jobs.
pub(crate) struct ChunkCoderPool {
    extra_bytes: usize,
    encoders: Mutex<Vec<ChunkEncoder>>,
    buffers: Mutex<Vec<Vec<u8>>>,
}

impl ChunkCoderPool {
    /// Compresses one chunk of whole records with an idle (or new) encoder.
    fn compress(&self, records: &[u8]) -> CompressedChunk {
        let idle = self.encoders.lock().ok().and_then(|mut e| e.pop());
        let mut encoder = idle.unwrap_or_else(|| ChunkEncoder::new(self.extra_bytes));
        let buffer = self.buffers.lock().ok().and_then(|mut b| b.pop());
        let mut out = buffer.unwrap_or_else(|| Vec::with_capacity(records.len() / 3));
        out.clear();
        let encoded = encoder.encode_chunk(records, &mut out);
        if let Ok(mut idle) = self.encoders.lock() {
            idle.push(encoder);
        }
        encoded.map(|_| out).map_err(|e| e.to_string())
    }

    /// Keeps a written chunk's buffer for a later job.
    fn recycle(&self, buffer: Vec<u8>) {
        if let Ok(mut buffers) = self.buffers.lock()
            && buffers.len() < 8
        {
            buffers.push(buffer);
        }
    }
}

/// Whether `vlr` lists exactly the items [`ChunkEncoder`] writes for
/// records with `extra_bytes` extra bytes, in fixed-size chunks.
pub(crate) fn own_coder_fits(vlr: &LazVlr, extra_bytes: usize) -> bool {
    let items = vlr.items();
    let point = items
        .first()
        .is_some_and(|i| i.item_type() == LazItemType::Point14 && i.version() == 3);
    let bytes = match items.get(1) {
        None => extra_bytes == 0,
        Some(i) => {
            usize::from(i.size()) == extra_bytes
                && i.item_type() == LazItemType::Byte14(i.size())
                && i.version() == 3
        }
    };
    point && bytes && items.len() <= 2 && !vlr.uses_variable_size_chunks()
}

/// LAZ state: the LASzip VLR and the chunks being compressed.
pub(crate) struct LazSink {
    pub(crate) vlr: Arc<LazVlr>,
    pub(crate) coder: ChunkCoder,
    /// Bytes of one full chunk of records.
    pub(crate) chunk_bytes: usize,
    /// Jobs in submission order, each with its point count.
    pub(crate) in_flight: VecDeque<(u64, mpsc::Receiver<CompressedChunk>)>,
    /// Jobs allowed in flight before the writer waits for the oldest.
    pub(crate) max_in_flight: usize,
    /// Chunks written so far.
    pub(crate) table: ChunkTable,
    /// Record buffers whose chunks are compressed, handed back by the last
    /// job that read each: the writer fills them again instead of fresh
    /// allocations (whose first touch, page by page, cost as much as
    /// compressing a tenth of the points).
    pub(crate) spare_records: Arc<Mutex<Vec<Vec<u8>>>>,
}

/// Spare record buffers kept at most (each holds about a chunk).
const SPARE_RECORD_BUFFERS: usize = 8;

impl LazSink {
    /// The sink of records of `record_len` bytes (`extra_len` of them extra
    /// bytes) compressed as `vlr` lists, with at most 2 × threads + 1 chunks
    /// in flight.
    pub(crate) fn new(vlr: LazVlr, extra_len: usize, record_len: usize) -> LazSink {
        let threads = rayon::current_num_threads().max(1);
        let coder = if own_coder_fits(&vlr, extra_len) {
            ChunkCoder::Own(Arc::new(ChunkCoderPool {
                extra_bytes: extra_len,
                encoders: Mutex::new(Vec::new()),
                buffers: Mutex::new(Vec::new()),
            }))
        } else {
            ChunkCoder::Laz
        };
        LazSink {
            coder,
            chunk_bytes: vlr.chunk_size() as usize * record_len,
            vlr: Arc::new(vlr),
            in_flight: VecDeque::new(),
            max_in_flight: 2 * threads + 1,
            table: ChunkTable::default(),
            spare_records: Arc::new(Mutex::new(Vec::new())),
        }
    }

    /// Starts compressing `records[range]` (whole records of `record_len`
    /// bytes) as one chunk.
    pub(crate) fn submit(&mut self, records: Arc<Vec<u8>>, range: Range<usize>, record_len: usize) {
        let count = (range.len() / record_len) as u64;
        let (sender, receiver) = mpsc::sync_channel(1);
        let vlr = Arc::clone(&self.vlr);
        let pool = match &self.coder {
            ChunkCoder::Own(pool) => Some(Arc::clone(pool)),
            ChunkCoder::Laz => None,
        };
        let spare_records = Arc::clone(&self.spare_records);
        rayon::spawn_fifo(move || {
            let compressed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                if let Some(pool) = pool {
                    return pool.compress(&records[range]);
                }
                let mut out = Vec::with_capacity(range.len() / 3);
                laz::laszip::parallel::par_compress(&mut out, &records[range], &vlr)
                    .map(|_| out)
                    .map_err(|e| e.to_string())
            }))
            .unwrap_or_else(|_| Err("the LAZ compressor panicked".into()));
            // The last job reading these records hands the buffer back.
            if let Ok(buffer) = Arc::try_unwrap(records)
                && let Ok(mut spare) = spare_records.lock()
                && spare.len() < SPARE_RECORD_BUFFERS
            {
                spare.push(buffer);
            }
            // The writer may have been dropped after an error: nobody waits.
            let _ = sender.send(compressed);
        });
        self.in_flight.push_back((count, receiver));
    }

    /// Writes compressed chunks to `file` in order: those ready (all when
    /// `all`), and waits for the oldest while too many are in flight.
    pub(crate) fn write_compressed(&mut self, all: bool, file: &mut File) -> std::io::Result<()> {
        loop {
            let must_wait = all || self.in_flight.len() > self.max_in_flight;
            let Some((count, receiver)) = self.in_flight.front() else {
                return Ok(());
            };
            let count = *count;
            let outcome = if must_wait {
                receiver.recv().map_err(|_| ())
            } else {
                match receiver.try_recv() {
                    Ok(c) => Ok(c),
                    Err(mpsc::TryRecvError::Empty) => return Ok(()),
                    Err(mpsc::TryRecvError::Disconnected) => Err(()),
                }
            };
            self.in_flight.pop_front();
            let bytes = match outcome {
                Ok(Ok(bytes)) => bytes,
                Ok(Err(message)) => return Err(std::io::Error::other(message)),
                Err(()) => {
                    return Err(std::io::Error::other("a LAZ compression job vanished"));
                }
            };
            self.table.push(ChunkTableEntry {
                point_count: count,
                byte_count: bytes.len() as u64,
            });
            file.write_all(&bytes)?;
            if let ChunkCoder::Own(pool) = &self.coder {
                pool.recycle(bytes);
            }
        }
    }

    /// The chunk table of the chunks written, as LASzip stores it.
    pub(crate) fn table_bytes(&self) -> std::io::Result<Vec<u8>> {
        let mut table = Vec::new();
        self.table.write_to(&mut table, &self.vlr)?;
        Ok(table)
    }
}

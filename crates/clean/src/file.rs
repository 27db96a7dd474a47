//! Filtering a LAS/LAZ file tile by tile, so that memory stays bounded
//! whatever the cloud's size, with the answer of the untiled filter.
//!
//! 1. **Read**: the selection filters and the ghost stream (in time order,
//!    one window per ring) run on each slab; points left for the spatial
//!    filters are spilled (index and position, 32 bytes) to the file of
//!    their tile (a square of the x/y grid) in a temporary folder beside
//!    the output, and, for the neighbour filters, to the margin file of
//!    each of the 8 tiles around whose window holds them. Records are
//!    staged per slab and appended in bulk; the columns, selection and
//!    tiles of a slab are decided in parallel while the ordered pass (ghost
//!    stream, spill) runs over the previous slab.
//! 2. **Neighbours**: each tile's own file and its margin file (the points
//!    of its 8 neighbours within the margin) make one window; k-NN mean
//!    distances and radius counts of the tile's own points are answered
//!    on its sorted-cell grid ([`crate::cell_grid::CellGrid`]), in
//!    parallel, while the next tile's window is read and its grid built.
//!    A radius query is exact when the margin is ≥ the radius (enforced);
//!    a k-NN answer is exact when the k-th neighbour is nearer than the
//!    window's edge, and the points for which that is not proven are
//!    counted ([`FilterSummary::statistical_unproven`]).
//! 3. **Threshold**: mean + n·σ of the mean distances of all points, summed
//!    in file order (the same sum as in memory).
//! 4. **Voxels**: tiles are aligned on the voxel grid, so each voxel lies in
//!    one tile; as many tiles as threads are decimated at a time. In
//!    `first` mode with a neighbour filter, each tile's points were written
//!    in voxel order (8 bytes a point) while its window was built, and this
//!    stage only walks that order: the first point of each voxel still
//!    kept stays, the others are decimated.
//! 5. **Write**: the input is read again and the kept points (and with
//!    `--classify` the noise, re-classed) written in their original order.
//!
//! Memory: two windows and their grids (the one answered, the next one
//! built; about 100 bytes per window point at the peak of a build), two
//! slabs (about 80 bytes per point each, with the staged records), plus
//! 1 byte per point of the cloud (verdict), 4 more with the statistical
//! filter (mean distance), and one entry per voxel in centroid mode. Disk:
//! 32 bytes per spilled point, plus the margins' copies (and 8 per point of
//! the voxel order, see 4).

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use las_io::extra_bytes::{AZIMUTH, ExtraBytesField, ExtraDimension, RANGE, RING};
use las_io::packer::CloudPoints;
use las_io::reader::{CloudReader, Dimension};
use las_io::writer::{CloudOptions, CloudWriter, LasTime};
use rayon::prelude::*;

use crate::cell_grid::CellGrid;
use crate::config::VoxelMode;
use crate::config::{FilterConfig, NoiseAction};
use crate::error::{Error, Result};
use crate::ghost::GhostStream;
use crate::memory::{Attributes, FilterOutcome, check_dimensions, finish_summary, select};
use crate::neighbours::{WindowEdges, grid_answers, statistical_threshold};
use crate::verdict::{FilterSummary, Verdict};
use crate::voxel::{VoxelPick, decimate, voxel_key, voxel_runs};

/// Points per slab read from the input.
pub const SLAB_POINTS: usize = 262_144;

/// Verdicts reserved before the first point is read, at most.
const VERDICTS_RESERVED_MAX: u64 = 1 << 26;

/// How the cloud is cut into tiles.
#[derive(Debug, Clone, PartialEq)]
pub struct TileOptions {
    /// Edge of a tile, metres; `None` chooses about a million points per
    /// tile from the header (at most 16 × 16 tiles).
    pub tile_m: Option<f64>,
    /// Neighbours are looked for this far beyond a tile, metres (raised to
    /// the radius filter's radius).
    pub margin_m: f64,
}

impl Default for TileOptions {
    fn default() -> Self {
        TileOptions {
            tile_m: None,
            margin_m: 2.0,
        }
    }
}

/// The stage a progress report is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Reading, selection filters, ghosts, spilling: points read.
    Read,
    /// Neighbour queries: tiles done.
    Neighbours,
    /// Writing the output: points read again.
    Write,
}

/// The x/y grid of tiles.
#[derive(Debug, Clone, Copy)]
struct Grid {
    origin: [f64; 2],
    tile_m: f64,
    n: [usize; 2],
    margin_m: f64,
}

impl Grid {
    fn new(
        min: [f64; 3],
        max: [f64; 3],
        points: u64,
        config: &FilterConfig,
        tiles: &TileOptions,
    ) -> Grid {
        let finite = min.iter().chain(&max).all(|c| c.is_finite());
        let (min, max) = if finite {
            (min, max)
        } else {
            ([0.0; 3], [0.0; 3])
        };
        let extent = [(max[0] - min[0]).max(0.0), (max[1] - min[1]).max(0.0)];
        let mut margin = tiles.margin_m.max(0.0);
        if let Some(r) = config.radius {
            margin = margin.max(r.radius_m);
        }
        let mut tile = match tiles.tile_m {
            Some(t) => t,
            None => {
                let area = (extent[0] * extent[1]).max(1.0);
                (area * 1.0e6 / points.max(1) as f64).sqrt()
            }
        };
        tile = tile.max(extent[0] / 16.0).max(extent[1] / 16.0);
        tile = tile.max(margin).max(0.01);
        let mut origin = [min[0], min[1]];
        if let Some(v) = config.voxel {
            tile = (tile / v.size_m).ceil() * v.size_m;
            origin = origin.map(|o| (o / v.size_m).floor() * v.size_m);
        }
        let n = [0, 1].map(|a| (((max[a] - origin[a]) / tile).floor() as usize + 1).clamp(1, 4096));
        Grid {
            origin,
            tile_m: tile,
            n,
            margin_m: margin,
        }
    }

    fn cell(&self, p: &[f64; 3]) -> [usize; 2] {
        [0, 1].map(|a| {
            // Truncation is the floor of what is ≥ 0 (NaN and < 0: tile 0).
            let c = (p[a] - self.origin[a]) / self.tile_m;
            if c >= 0.0 {
                (c as usize).min(self.n[a] - 1)
            } else {
                0
            }
        })
    }

    fn id(&self, c: [usize; 2]) -> usize {
        c[1] * self.n[0] + c[0]
    }

    /// The tiles around tile `c` (up to 8), row by row.
    fn around(&self, c: [usize; 2]) -> impl Iterator<Item = [usize; 2]> + '_ {
        let (n0, n1) = (self.n[0], self.n[1]);
        (c[1].saturating_sub(1)..=(c[1] + 1).min(n1 - 1))
            .flat_map(move |ny| {
                (c[0].saturating_sub(1)..=(c[0] + 1).min(n0 - 1)).map(move |nx| [nx, ny])
            })
            .filter(move |&n| n != c)
    }

    /// Per axis and tile column (row): the open interval of coordinates
    /// that no window of the tiles before or after reaches (their window
    /// edges facing the tile), so that a point of the tile strictly inside
    /// on both axes is in no other tile's margin.
    fn margin_free(&self) -> [Vec<(f64, f64)>; 2] {
        [0, 1].map(|a| {
            (0..self.n[a])
                .map(|c| {
                    let at = |c: usize| {
                        let mut t = [0, 0];
                        t[a] = c;
                        self.edges(t)
                    };
                    let lo = if c > 0 {
                        at(c - 1).max[a]
                    } else {
                        f64::NEG_INFINITY
                    };
                    let hi = if c + 1 < self.n[a] {
                        at(c + 1).min[a]
                    } else {
                        f64::INFINITY
                    };
                    (lo, hi)
                })
                .collect()
        })
    }

    /// The window of a tile: its box widened by the margin, unbounded on
    /// the sides where the grid ends.
    fn edges(&self, c: [usize; 2]) -> WindowEdges {
        let mut e = WindowEdges::UNBOUNDED;
        for a in 0..2 {
            let lo = self.origin[a] + c[a] as f64 * self.tile_m;
            if c[a] > 0 {
                e.min[a] = lo - self.margin_m;
            }
            if c[a] + 1 < self.n[a] {
                e.max[a] = lo + self.tile_m + self.margin_m;
            }
        }
        e
    }
}

/// Which of a tile's two spill files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Part {
    /// The tile's own points.
    Own,
    /// The points of the 8 tiles around that lie in the tile's window.
    Margin,
}

/// The flag of a voxel file's record that starts a voxel (indices are
/// below 2^63).
const VOXEL_START: u64 = 1 << 63;

/// Bytes of one spilled point: index (u64), x, y, z (f64 metres), little-endian.
const RECORD: usize = 32;

fn encode(index: u64, p: &[f64; 3]) -> [u8; RECORD] {
    let mut rec = [0u8; RECORD];
    rec[0..8].copy_from_slice(&index.to_le_bytes());
    for a in 0..3 {
        rec[8 + 8 * a..16 + 8 * a].copy_from_slice(&p[a].to_le_bytes());
    }
    rec
}

fn decode(rec: &[u8]) -> (u64, [f64; 3]) {
    let g = |i: usize| {
        let mut b = [0u8; 8];
        if let Some(s) = rec.get(i..i + 8) {
            b.copy_from_slice(s);
        }
        b
    };
    (
        u64::from_le_bytes(g(0)),
        [0, 1, 2].map(|a| f64::from_le_bytes(g(8 + 8 * a))),
    )
}

/// Spill files of the tiles. Records are staged per slab in memory, one
/// buffer per file, and appended to the files in bulk at the slab's end.
struct Spill {
    dir: tempfile::TempDir,
    files: HashMap<(usize, Part), File>,
    /// The staged records of each file written to in this slab.
    staged: Vec<((usize, Part), Vec<u8>)>,
    /// Where each file's buffer is in `staged`, by `2·tile + part`
    /// (`u32::MAX`: none yet; grown to the highest tile spilled to).
    slots: Vec<u32>,
    /// The last buffer written to of each part: consecutive points share
    /// their tile.
    last: [Option<((usize, Part), usize)>; 2],
}

impl Spill {
    fn path(&self, tile: usize, part: Part) -> PathBuf {
        let kind = match part {
            Part::Own => "tile",
            Part::Margin => "margin",
        };
        self.dir.path().join(format!("{kind}-{tile}.bin"))
    }

    fn push(&mut self, tile: usize, part: Part, index: u64, p: &[f64; 3]) {
        let key = (tile, part);
        let last = &mut self.last[part as usize];
        let at = match *last {
            Some((k, at)) if k == key => at,
            _ => {
                let slot = 2 * tile + part as usize;
                if slot >= self.slots.len() {
                    self.slots.resize(slot + 1, u32::MAX);
                }
                if self.slots[slot] == u32::MAX {
                    self.slots[slot] = self.staged.len() as u32;
                    self.staged.push((key, Vec::new()));
                }
                let at = self.slots[slot] as usize;
                *last = Some((key, at));
                at
            }
        };
        self.staged[at].1.extend_from_slice(&encode(index, p));
    }

    /// Appends the staged records to their files.
    fn flush(&mut self) -> Result<()> {
        for (key, buf) in &mut self.staged {
            if buf.is_empty() {
                continue;
            }
            let path = self.dir.path().join(match key.1 {
                Part::Own => format!("tile-{}.bin", key.0),
                Part::Margin => format!("margin-{}.bin", key.0),
            });
            let file = match self.files.entry(*key) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => {
                    e.insert(File::create(&path).map_err(|source| Error::Io {
                        path: path.clone(),
                        source,
                    })?)
                }
            };
            file.write_all(buf)
                .map_err(|source| Error::Io { path, source })?;
            buf.clear();
        }
        Ok(())
    }

    fn close(&mut self) -> Result<()> {
        self.flush()?;
        self.staged = Vec::new();
        self.slots = Vec::new();
        self.last = [None; 2];
        self.files.clear();
        Ok(())
    }

    /// The records of a file, in the order written, whole (empty when
    /// the tile got none).
    fn read(&self, tile: usize, part: Part) -> Result<Vec<u8>> {
        let path = self.path(tile, part);
        let mut file = match File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => return Err(Error::Io { path, source }),
        };
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)
            .map_err(|source| Error::Io { path, source })?;
        Ok(bytes)
    }

    fn voxel_path(&self, tile: usize) -> PathBuf {
        self.dir.path().join(format!("voxels-{tile}.bin"))
    }

    /// Writes the voxel file of a tile: the input indices of its points
    /// `index` (positions `position`, metres, in increasing index order)
    /// voxel by voxel (voxels of `size_m`), each voxel's in index order,
    /// u64 little-endian, the top bit set on the first of each voxel.
    fn write_voxels(
        &self,
        tile: usize,
        index: &[u64],
        position: &[[f64; 3]],
        size_m: f64,
    ) -> Result<()> {
        let path = self.voxel_path(tile);
        let Some((order, starts)) = voxel_runs(index.len(), |at| voxel_key(&position[at], size_m))
        else {
            return Err(Error::InvalidOption {
                name: "tile",
                message: format!("{} points in one tile, more than {}", index.len(), u32::MAX),
            });
        };
        if index.last().is_some_and(|&i| i >= VOXEL_START) {
            return Err(Error::InvalidOption {
                name: "voxel",
                message: format!("point index {} beyond 2^63", index[index.len() - 1]),
            });
        }
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let mut out = std::io::BufWriter::with_capacity(1 << 20, File::create(&path).map_err(io)?);
        for w in starts.windows(2) {
            let run = order.get(w[0] as usize..w[1] as usize).unwrap_or(&[]);
            for (j, &at) in run.iter().enumerate() {
                let flag = if j == 0 { VOXEL_START } else { 0 };
                out.write_all(&(index[at as usize] | flag).to_le_bytes())
                    .map_err(io)?;
            }
        }
        out.flush().map_err(io)
    }

    /// First-mode voxel decimation of a tile from its voxel file: the
    /// points that `keep` accepts but the first of each voxel (in index
    /// order) that it accepts.
    fn decimated(&self, tile: usize, keep: impl Fn(u64) -> bool) -> Result<Vec<u64>> {
        let path = self.voxel_path(tile);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => return Err(Error::Io { path, source }),
        };
        let mut out = Vec::new();
        let mut picked = false;
        for rec in bytes.chunks_exact(8) {
            let v = u64::from_le_bytes([
                rec[0], rec[1], rec[2], rec[3], rec[4], rec[5], rec[6], rec[7],
            ]);
            if v & VOXEL_START != 0 {
                picked = false;
            }
            let i = v & !VOXEL_START;
            if keep(i) {
                if picked {
                    out.push(i);
                }
                picked = true;
            }
        }
        Ok(out)
    }

    /// The (index, position) of a file's records for which `keep(index)`
    /// holds, in file order, decoded in parallel.
    fn points(
        &self,
        tile: usize,
        part: Part,
        keep: impl Fn(u64) -> bool + Sync,
    ) -> Result<Vec<(u64, [f64; 3])>> {
        let bytes = self.read(tile, part)?;
        Ok(records(&bytes).filter(|(i, _)| keep(*i)).collect())
    }
}

/// The (index, position) of spilled records, in order, decoded in parallel.
fn records(bytes: &[u8]) -> impl IndexedParallelIterator<Item = (u64, [f64; 3])> + '_ {
    bytes
        .par_chunks_exact(RECORD)
        .with_min_len(4096)
        .map(decode)
}

/// One tile's window: the grid of its points (the tile's own first, then
/// the margin's) and the input index of each own point.
struct Window {
    core_index: Vec<u64>,
    edges: WindowEdges,
    grid: CellGrid,
}

/// Builds the window of tile `c` from its spill files, with the points whose
/// verdict `in_set` accepts; `None` when the tile has none of its own.
///
/// With `first_voxels` (a voxel size, metres), the tile's own points are
/// also written to its voxel file in voxel order ([`Spill::write_voxels`]).
fn build_window(
    spill: &Spill,
    grid: &Grid,
    c: [usize; 2],
    in_set: &(dyn Fn(u64) -> bool + Sync),
    first_voxels: Option<f64>,
) -> Result<Option<Window>> {
    let tile = grid.id(c);
    let own = spill.read(tile, Part::Own)?;
    let (core_index, mut window): (Vec<u64>, Vec<[f64; 3]>) =
        records(&own).filter(|(i, _)| in_set(*i)).unzip();
    drop(own);
    if core_index.is_empty() {
        return Ok(None);
    }
    if let Some(size_m) = first_voxels {
        spill.write_voxels(tile, &core_index, &window, size_m)?;
    }
    let margin = spill.read(tile, Part::Margin)?;
    window.par_extend(records(&margin).filter(|(i, _)| in_set(*i)).map(|(_, p)| p));
    drop(margin);
    Ok(Some(Window {
        core_index,
        edges: grid.edges(c),
        grid: CellGrid::new(&window)?,
    }))
}

/// One slab decoded: positions (metres), times (s) and what was decided
/// of each point.
struct Slab {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    times: Vec<f64>,
    decided: Vec<SlabPoint>,
}

/// What the parallel pass over a slab decides of one point.
struct SlabPoint {
    verdict: Verdict,
    /// Laser ring (extra bytes), when the cloud has it.
    ring: Option<f64>,
    /// Range, metres, when the cloud has it.
    range: Option<f32>,
    /// Tile (grid cell) of a kept point.
    tile: [usize; 2],
    /// Which of the tiles around (in `Grid::around` order) take the point
    /// in their margin, one bit each.
    margin: u8,
}

/// What a cloud file holds that the filters read.
struct Layout {
    ring: Option<ExtraBytesField>,
    range: Option<ExtraBytesField>,
    has_time: bool,
    time_offset_s: f64,
    base_len: usize,
}

fn layout(reader: &CloudReader) -> Layout {
    let field = |name: &str| match reader.dimension(name) {
        Ok(Dimension::Extra(f)) => Some(f),
        _ => None,
    };
    let header = reader.header();
    Layout {
        ring: field("ring"),
        range: field("range"),
        has_time: header.point_format().has_gps_time,
        time_offset_s: if header.gps_time_type().is_standard() {
            1.0e9
        } else {
            0.0
        },
        base_len: reader.base_record_len(),
    }
}

/// Decides every point of a cloud file (stages 1–4), tile by tile.
pub fn classify_file(
    input: &Path,
    config: &FilterConfig,
    tiles: &TileOptions,
    progress: &dyn Fn(Stage, u64),
) -> Result<FilterOutcome> {
    config.validate()?;
    if !(tiles.margin_m.is_finite() && tiles.margin_m >= 0.0)
        || tiles.tile_m.is_some_and(|t| !(t.is_finite() && t > 0.0))
    {
        return Err(Error::InvalidOption {
            name: "tile",
            message: "tile size and margin must be finite, the size > 0".into(),
        });
    }
    let mut reader = CloudReader::open(input)?;
    let info = reader.info().clone();
    let lay = layout(&reader);
    check_dimensions(
        config,
        input.to_path_buf(),
        lay.has_time,
        lay.ring.is_some(),
        lay.range.is_some(),
    )?;
    let grid = Grid::new(info.min, info.max, info.points, config, tiles);
    let spatial = config.needs_neighbours() || config.voxel.is_some();
    let margins = config.needs_neighbours();
    let spill_parent = input
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut spill = Spill {
        dir: tempfile::Builder::new()
            .prefix(".lidar-georef-filter-")
            .tempdir_in(spill_parent)
            .or_else(|_| tempfile::tempdir())
            .map_err(|source| Error::Io {
                path: spill_parent.to_path_buf(),
                source,
            })?,
        files: HashMap::new(),
        staged: Vec::new(),
        slots: Vec::new(),
        last: [None; 2],
    };
    // One verdict per point read; the header's count reserves at most
    // VERDICTS_RESERVED_MAX ahead (a LAZ's count is not bounded by its bytes).
    let reserved = info.points.min(VERDICTS_RESERVED_MAX);
    let mut verdicts: Vec<Verdict> = Vec::with_capacity(usize::try_from(reserved).unwrap_or(0));
    let mut ghost_stream = config.ghosts.map(GhostStream::new);
    let mut ghosts: Vec<u64> = Vec::new();
    let mut index = 0u64;
    // Reading and decoding a slab (in the pool) overlap the ordered pass
    // over the previous one (ghost stream, spill) on a thread of its own.
    let clear = grid.margin_free();
    let read_slab = |reader: &mut CloudReader, base: u64| -> Result<Option<Slab>> {
        let d = reader.read_slab(SLAB_POINTS)?;
        if d.is_empty() {
            return Ok(None);
        }
        let len = d.record_len().max(1);
        // The columns are decoded in parallel, then each point's selection
        // and tiles; only the ghost stream and the spill run in order.
        let (((x, y), z), ((intensity, class), times)) = rayon::join(
            || {
                rayon::join(
                    || {
                        rayon::join(
                            || d.x().collect::<Vec<f64>>(),
                            || d.y().collect::<Vec<f64>>(),
                        )
                    },
                    || d.z().collect::<Vec<f64>>(),
                )
            },
            || {
                rayon::join(
                    || {
                        rayon::join(
                            || d.intensity().collect::<Vec<u16>>(),
                            || d.classification().collect::<Vec<u8>>(),
                        )
                    },
                    || match d.gps_time() {
                        Some(t) => t.map(|t| t + lay.time_offset_s).collect::<Vec<f64>>(),
                        None => Vec::new(),
                    },
                )
            },
        );
        let records = d.raw_bytes();
        let n = [x.len(), y.len(), z.len(), intensity.len(), class.len()]
            .into_iter()
            .fold(records.len() / len, usize::min);
        let position = |k: usize| [x[k], y[k], z[k]];
        if let Some(k) = (0..n)
            .into_par_iter()
            .position_first(|k| position(k).iter().any(|c| !c.is_finite()))
        {
            return Err(Error::NonFinite {
                path: input.to_path_buf(),
                index: base + k as u64,
            });
        }
        let extra_of = |rec: &[u8], f: &Option<ExtraBytesField>| {
            f.as_ref()
                .and_then(|f| rec.get(lay.base_len..).and_then(|e| f.decode(e)))
        };
        let decided: Vec<SlabPoint> = (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .map(|k| {
                let rec = records.get(k * len..(k + 1) * len).unwrap_or(&[]);
                let ring = extra_of(rec, &lay.ring);
                let range = extra_of(rec, &lay.range).map(|r| r as f32);
                let v = select(
                    config,
                    &Attributes {
                        range_m: range,
                        intensity: Some(intensity[k]),
                        time_s: times.get(k).copied(),
                        class: Some(class[k]),
                    },
                );
                let (mut c, mut margin) = ([0, 0], 0u8);
                if v == Verdict::Keep && spatial {
                    let p = position(k);
                    c = grid.cell(&p);
                    let inside = |a: usize| {
                        let (lo, hi) = clear[a][c[a]];
                        p[a] > lo && p[a] < hi
                    };
                    if margins && !(inside(0) && inside(1)) {
                        for (b, around) in grid.around(c).enumerate() {
                            if grid.edges(around).holds(&p) {
                                margin |= 1 << b;
                            }
                        }
                    }
                }
                SlabPoint {
                    verdict: v,
                    ring,
                    range,
                    tile: c,
                    margin,
                }
            })
            .collect();
        Ok(Some(Slab {
            x,
            y,
            z,
            times,
            decided,
        }))
    };
    let mut next = read_slab(&mut reader, 0)?;
    while let Some(slab) = next.take() {
        let base = index + slab.decided.len() as u64;
        let (ordered, read) = std::thread::scope(|scope| {
            let pass = scope.spawn(|| -> Result<()> {
                let Slab {
                    x,
                    y,
                    z,
                    times,
                    decided,
                } = slab;
                let position = |k: usize| [x[k], y[k], z[k]];
                for (k, sp) in decided.iter().enumerate() {
                    let (v, ring, range, c, margin) =
                        (sp.verdict, sp.ring, sp.range, sp.tile, sp.margin);
                    verdicts.push(v);
                    if v == Verdict::Keep {
                        if let (Some(s), Some(ring), Some(t), Some(r)) =
                            (&mut ghost_stream, ring, times.get(k).copied(), range)
                        {
                            s.push(index, ring as u16, t, r, &mut |g| ghosts.push(g));
                        }
                        if spatial {
                            let p = position(k);
                            spill.push(grid.id(c), Part::Own, index, &p);
                            if margin != 0 {
                                for (b, around) in grid.around(c).enumerate() {
                                    if margin & 1 << b != 0 {
                                        spill.push(grid.id(around), Part::Margin, index, &p);
                                    }
                                }
                            }
                        }
                    }
                    index += 1;
                }
                for g in ghosts.drain(..) {
                    verdicts[g as usize] = Verdict::Ghost;
                }
                spill.flush()
            });
            let read = read_slab(&mut reader, base);
            (pass.join(), read)
        });
        match ordered {
            Ok(done) => done?,
            Err(panic) => std::panic::resume_unwind(panic),
        }
        progress(Stage::Read, index);
        next = read?;
    }
    let mut summary = FilterSummary {
        points_in: index,
        tiles: (grid.n[0] * grid.n[1]) as u64,
        ..FilterSummary::default()
    };
    if let Some(s) = &mut ghost_stream {
        s.finish(&mut |g| ghosts.push(g));
        summary.ghost_unordered = s.unordered();
        for g in ghosts.drain(..) {
            verdicts[g as usize] = Verdict::Ghost;
        }
    }
    spill.close()?;

    // First-mode voxels with the neighbour filters: each tile's points are
    // written in voxel order while its window is built (they are in memory
    // then, and the sort runs beside the answers of the window before),
    // so that the voxel stage only reads that order.
    let first_voxels = match config.voxel {
        Some(v) if v.mode == VoxelMode::First && config.needs_neighbours() => Some(v.size_m),
        _ => None,
    };
    if config.needs_neighbours() {
        let mut mean_distance: Vec<f32> = if config.statistical.is_some() {
            vec![f32::NAN; verdicts.len()]
        } else {
            Vec::new()
        };
        let in_set = |v: Verdict| matches!(v, Verdict::Keep | Verdict::Radius);
        // Radius verdicts set by a window stay in the set: the next
        // window's build does not depend on this window's answers, so it
        // runs while they are computed (two windows in flight).
        let coords: Vec<[usize; 2]> = (0..grid.n[1])
            .flat_map(|cy| (0..grid.n[0]).map(move |cx| [cx, cy]))
            .collect();
        let mut pending = {
            let verdicts = &verdicts;
            let keep = move |i: u64| verdicts.get(i as usize).is_some_and(|&v| in_set(v));
            build_window(&spill, &grid, coords[0], &keep, first_voxels)?
        };
        for (done, at) in (1..=coords.len() as u64).zip(1..) {
            let current = pending.take();
            let (answers, next) = {
                let verdicts = &verdicts;
                let keep = move |i: u64| verdicts.get(i as usize).is_some_and(|&v| in_set(v));
                rayon::join(
                    || {
                        current.as_ref().map(|w| {
                            grid_answers(
                                &w.grid,
                                w.core_index.len(),
                                w.edges,
                                config.statistical,
                                config.radius,
                            )
                        })
                    },
                    || match coords.get(at) {
                        Some(&c) => build_window(&spill, &grid, c, &keep, first_voxels),
                        None => Ok(None),
                    },
                )
            };
            pending = next?;
            if let (Some(w), Some(answers)) = (current, answers) {
                summary.statistical_unproven += answers.unproven;
                for (at, &i) in w.core_index.iter().enumerate() {
                    if config.statistical.is_some() {
                        mean_distance[i as usize] = answers.mean_distance_m[at];
                    }
                    if answers.radius_outlier[at] {
                        verdicts[i as usize] = Verdict::Radius;
                    }
                }
            }
            progress(Stage::Neighbours, done);
        }
        if let Some(s) = config.statistical
            && let Some((mean, sigma, threshold)) = statistical_threshold(&mean_distance, s.n_sigma)
        {
            summary.statistical_mean_m = Some(mean);
            summary.statistical_sigma_m = Some(sigma);
            summary.statistical_threshold_m = Some(threshold);
            for (v, &m) in verdicts.iter_mut().zip(&mean_distance) {
                if in_set(*v) && f64::from(m) > threshold {
                    *v = Verdict::Statistical;
                }
            }
        }
    }
    let mut centroids = HashMap::new();
    if first_voxels.is_some() {
        let tiles: Vec<usize> = (0..grid.n[0] * grid.n[1]).collect();
        for batch in tiles.chunks(rayon::current_num_threads().max(1)) {
            let decided: Vec<Result<Vec<u64>>> = batch
                .par_iter()
                .with_max_len(1)
                .map(|&tile| {
                    spill.decimated(tile, |i| verdicts.get(i as usize) == Some(&Verdict::Keep))
                })
                .collect();
            for d in decided {
                for i in d? {
                    verdicts[i as usize] = Verdict::Decimated;
                }
            }
        }
    } else if let Some(vc) = config.voxel {
        // As many tiles at a time as threads: each voxel lies in one tile,
        // so tiles are decided independently.
        let tiles: Vec<usize> = (0..grid.n[0] * grid.n[1]).collect();
        for batch in tiles.chunks(rayon::current_num_threads().max(1)) {
            let decided: Vec<Result<(Vec<u64>, Vec<VoxelPick>)>> = batch
                .par_iter()
                .with_max_len(1)
                .map(|&tile| {
                    let keep = |i: u64| verdicts.get(i as usize) == Some(&Verdict::Keep);
                    let candidates = spill.points(tile, Part::Own, keep)?;
                    let picks = decimate(&candidates, vc);
                    Ok((candidates.into_iter().map(|(i, _)| i).collect(), picks))
                })
                .collect();
            for d in decided {
                let (candidates, picks) = d?;
                for i in candidates {
                    verdicts[i as usize] = Verdict::Decimated;
                }
                for pick in picks {
                    verdicts[pick.index as usize] = Verdict::Keep;
                    if let Some(c) = pick.centroid {
                        centroids.insert(pick.index, c);
                    }
                }
            }
        }
    }
    finish_summary(&mut summary, &verdicts, config);
    Ok(FilterOutcome {
        verdicts,
        centroids,
        summary,
    })
}

fn writer_extra(
    path: &Path,
    fields: &[ExtraBytesField],
    extra_bytes: usize,
) -> Result<Vec<ExtraDimension>> {
    let mut out = Vec::new();
    let mut len = 0;
    for f in fields {
        let known = [RING, AZIMUTH, RANGE].into_iter().find(|d| {
            d.name == f.name && d.kind.size() == f.size && f.scale == 1.0 && f.value_offset == 0.0
        });
        match known {
            Some(d) if f.offset == len => {
                len += d.kind.size();
                out.push(d);
            }
            _ => {
                return Err(Error::UnsupportedExtra {
                    path: path.to_path_buf(),
                    name: f.name.clone(),
                });
            }
        }
    }
    if len != extra_bytes {
        return Err(Error::UnsupportedExtra {
            path: path.to_path_buf(),
            name: format!("{} undescribed bytes", extra_bytes.saturating_sub(len)),
        });
    }
    Ok(out)
}

/// Writes the points of `input` that `outcome` keeps (and with
/// [`NoiseAction::Classify`] the noise, with its noise class) to `output`
/// (LAS or LAZ by extension; temporary file renamed on success), in their
/// original order, with the input's scale, offset, time type, CRS and extra
/// bytes. Returns the points written.
pub fn write_filtered(
    input: &Path,
    output: &Path,
    outcome: &FilterOutcome,
    action: NoiseAction,
    progress: &dyn Fn(Stage, u64),
) -> Result<u64> {
    let mut reader = CloudReader::open(input)?;
    let lay = layout(&reader);
    let header = reader.header().clone();
    let t = header.transforms();
    let extra = writer_extra(
        input,
        &reader.info().extra,
        usize::from(header.point_format().extra_bytes),
    )?;
    let options = CloudOptions {
        scale: [t.x.scale, t.y.scale, t.z.scale],
        offset: [t.x.offset, t.y.offset, t.z.offset],
        time: if header.gps_time_type().is_standard() {
            LasTime::AdjustedStandardGps
        } else {
            LasTime::WeekOrRelative
        },
        wkt: header
            .get_wkt_crs_bytes()
            .map(|b| String::from_utf8_lossy(b).trim_end_matches('\0').to_owned()),
        extra,
        system_identifier: header.system_identifier().to_owned(),
        file_source_id: header.file_source_id(),
    };
    let mut writer = CloudWriter::create(output, options)?;
    let mut points = CloudPoints::default();
    let mut index = 0usize;
    loop {
        let d = reader.read_slab(SLAB_POINTS)?;
        if d.is_empty() {
            break;
        }
        points.clear();
        let len = d.record_len().max(1);
        let mut times = d.gps_time().into_iter().flatten();
        let columns = d
            .x()
            .zip(d.y())
            .zip(d.z())
            .zip(d.intensity().zip(d.classification()))
            .zip(d.return_number().zip(d.number_of_returns()))
            .zip(d.scan_angle_degrees().zip(d.user_data()))
            .zip(d.point_source_id())
            .zip(d.raw_bytes().chunks_exact(len));
        for (((((((x, y), z), (intensity, class)), (rn, nr)), (angle, user)), source), rec) in
            columns
        {
            let time = times.next().map_or(0.0, |t| t + lay.time_offset_s);
            let v = outcome
                .verdicts
                .get(index)
                .copied()
                .unwrap_or(Verdict::Keep);
            let i = index;
            index += 1;
            let class = match (v, action) {
                (Verdict::Keep, _) => class,
                (v, NoiseAction::Classify) if v.is_noise() => v.noise_class().unwrap_or(class),
                _ => continue,
            };
            let p = outcome
                .centroids
                .get(&(i as u64))
                .copied()
                .unwrap_or([x, y, z]);
            points.x.push(p[0]);
            points.y.push(p[1]);
            points.z.push(p[2]);
            points.time_s.push(time);
            points.intensity.push(intensity);
            points.return_number.push(rn);
            points.number_of_returns.push(nr);
            points.classification.push(class);
            points.scan_angle_deg.push(angle);
            points.user_data.push(user);
            points.point_source_id.push(source);
            points
                .extra
                .extend_from_slice(rec.get(lay.base_len..).unwrap_or(&[]));
        }
        if !points.is_empty() {
            writer.write(&points)?;
        }
        progress(Stage::Write, index as u64);
    }
    Ok(writer.finish()?.points)
}

/// Filters a cloud file into another: [`classify_file`] then [`write_filtered`].
pub fn filter_file(
    input: &Path,
    output: &Path,
    config: &FilterConfig,
    tiles: &TileOptions,
    progress: &dyn Fn(Stage, u64),
) -> Result<FilterOutcome> {
    let mut outcome = classify_file(input, config, tiles, progress)?;
    let written = write_filtered(input, output, &outcome, config.action, progress)?;
    outcome.summary.points_out = written;
    Ok(outcome)
}

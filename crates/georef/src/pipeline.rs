//! The streaming pipeline engine every sensor runs on (`decode` and
//! `convert`, Velodyne packets and Ibeo scans alike).
//!
//! The feeding thread gathers a sensor's input into tasks; each task is
//! handed to rayon as soon as it is complete while the feeding thread goes
//! on gathering (the pool streams instead of waiting at a fork-join
//! barrier). A task decodes its input into a batch of [`SensorPoints`] and
//! hands it to a [`PointStage`] (sensor frame for `decode`, the
//! georeferencing chain for `convert`), and one writer thread writes the
//! slabs strictly in input order. At most [`TASKS_IN_FLIGHT`] tasks are
//! ahead of the writer: memory stays bounded whatever the input length.
//!
//! The sensors' own feeding sides are [`crate::velodyne::PacketPipeline`]
//! (packets with the rotor fit's context) and
//! [`crate::ibeo::ScanPipeline`] (scans with their clock mapping).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};
use crate::points::{PointFrame, SensorPoints};
use las_io::packer::{PackedSlab, RecordPacker};
use las_io::writer::{CloudOptions, CloudSummary, CloudWriter};

/// Tasks handed to the thread pool whose slabs are not written yet, at
/// most: enough to keep every worker busy while the feeding thread gathers
/// the next task and the writer writes, few enough that memory stays a few
/// slabs whatever the input length.
pub const TASKS_IN_FLIGHT: usize = 6;
/// Written slabs kept for reuse by the tasks.
const RECYCLED_SLABS: usize = 16;

/// Points a [`PointStage`] dropped, by reason: no pose at their time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PoseDrops {
    /// Outside the trajectory.
    pub outside_trajectory: u64,
    /// Across a gap longer than `max_gap_s`.
    pub gap: u64,
    /// No fix of the required quality.
    pub no_fix: u64,
}

impl PoseDrops {
    /// Adds the counts of `other`.
    pub fn merge(&mut self, other: &PoseDrops) {
        self.outside_trajectory += other.outside_trajectory;
        self.gap += other.gap;
        self.no_fix += other.no_fix;
    }

    /// All points dropped.
    pub fn total(&self) -> u64 {
        self.outside_trajectory + self.gap + self.no_fix
    }
}

/// What happens to a batch of decoded sensor-frame points `B` before they
/// are written. Stages run on the thread pool's workers, several tasks at
/// once.
pub trait PointStage<B: SensorPoints>: Send + Sync {
    /// Packs the points of `batch` that survive the stage into `out` with
    /// `packer` (made from the cloud's options), counting the others in
    /// `drops`.
    fn process(
        &self,
        batch: &B,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut PoseDrops,
    );
}

impl<B: SensorPoints, T: PointStage<B> + ?Sized> PointStage<B> for &T {
    fn process(
        &self,
        batch: &B,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut PoseDrops,
    ) {
        (**self).process(batch, packer, out, drops)
    }
}

/// The `decode` stage: points stay in the sensor frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct SensorFrame;

impl<B: SensorPoints> PointStage<B> for SensorFrame {
    fn process(
        &self,
        batch: &B,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        _drops: &mut PoseDrops,
    ) {
        batch.pack_placed(PointFrame::Sensor, packer, out, 0, |_, p| Some(p));
    }
}

/// A task's slab and tally (`Err` if it panicked), and its place in the
/// cloud.
struct TaskResult<T> {
    seq: u64,
    output: std::result::Result<(PackedSlab, T), ()>,
}

fn writer_stopped() -> Error {
    Error::NoData("the cloud writer stopped early".into())
}

/// The engine: tasks on the thread pool, their slabs written strictly in
/// the order they were submitted by one writer thread, and each task's
/// tally `T` handed back (in that order) once its slab is written.
pub(crate) struct TaskStream<T: Send + 'static> {
    packer: RecordPacker,
    /// Written slabs, for the tasks to pack into.
    recycle: crossbeam_channel::Receiver<PackedSlab>,
    results: Option<crossbeam_channel::Sender<TaskResult<T>>>,
    notes: crossbeam_channel::Receiver<T>,
    /// Tasks handed to the pool.
    submitted: u64,
    /// Tasks whose slab the writer wrote (and whose tally came back).
    noted: u64,
    complete: Arc<AtomicBool>,
    writer_thread: Option<std::thread::JoinHandle<Result<CloudSummary>>>,
}

impl<T: Send + 'static> TaskStream<T> {
    /// Starts the writer of a cloud at `output` (a temporary file until
    /// [`finish`](Self::finish) renames it).
    pub(crate) fn new(cloud_options: CloudOptions, output: &Path) -> Result<Self> {
        let packer = RecordPacker::new(&cloud_options);
        // Unbounded, but never holding more than the tasks in flight.
        let (results, receiver) = crossbeam_channel::unbounded::<TaskResult<T>>();
        let (note_sender, notes) = crossbeam_channel::unbounded::<T>();
        // Written slabs go back to the tasks, their buffers reused (no page
        // faults on fresh allocations).
        let (recycle_sender, recycle) = crossbeam_channel::unbounded::<PackedSlab>();
        // Set only when every input was read and handed over: a run that
        // fails part way leaves no half cloud behind (the unfinished writer
        // removes its partial file when dropped).
        let complete = Arc::new(AtomicBool::new(false));
        let mut writer = CloudWriter::create(output, cloud_options)?;
        let writer_thread = {
            let complete = Arc::clone(&complete);
            std::thread::spawn(move || -> Result<CloudSummary> {
                // Results that came before the one written next, by place.
                let mut waiting: std::collections::VecDeque<Option<(PackedSlab, T)>> =
                    std::collections::VecDeque::new();
                let mut next = 0u64;
                // Ends when the feeding side and every task let go.
                for result in receiver {
                    let Ok(output) = result.output else {
                        return Err(Error::Panicked {
                            what: "a decoding task",
                        });
                    };
                    // Below TASKS_IN_FLIGHT: no task is handed over before
                    // the one that many places earlier is written.
                    let place =
                        usize::try_from(result.seq.saturating_sub(next)).unwrap_or(usize::MAX);
                    if waiting.len() <= place {
                        waiting.resize_with(place + 1, || None);
                    }
                    waiting[place] = Some(output);
                    while let Some(Some(_)) = waiting.front() {
                        let Some(Some((slab, tally))) = waiting.pop_front() else {
                            break;
                        };
                        writer.write_packed(&slab)?;
                        next += 1;
                        if recycle_sender.len() < RECYCLED_SLABS {
                            let _ = recycle_sender.send(slab);
                        }
                        let _ = note_sender.send(tally);
                    }
                }
                if complete.load(Ordering::Acquire) && waiting.is_empty() {
                    Ok(writer.finish()?)
                } else {
                    drop(writer);
                    Err(Error::NoData(
                        "the run stopped before the end of the input; no cloud written".into(),
                    ))
                }
            })
        };
        Ok(TaskStream {
            packer,
            recycle,
            results: Some(results),
            notes,
            submitted: 0,
            noted: 0,
            complete,
            writer_thread: Some(writer_thread),
        })
    }

    /// Tasks handed over whose tally has not come back.
    pub(crate) fn in_flight(&self) -> u64 {
        self.submitted - self.noted
    }

    /// Hands `task` to the pool: it packs into the (empty, recycled) slab
    /// with the packer it is given and returns the slab and its tally.
    /// Call only with fewer than [`TASKS_IN_FLIGHT`] tasks in flight
    /// ([`wait_for_note`](Self::wait_for_note) first).
    pub(crate) fn submit<F>(&mut self, task: F) -> Result<()>
    where
        F: FnOnce(&RecordPacker, PackedSlab) -> (PackedSlab, T) + Send + 'static,
    {
        let results = self.results.clone().ok_or_else(writer_stopped)?;
        let recycle = self.recycle.clone();
        let packer = self.packer;
        let seq = self.submitted;
        self.submitted += 1;
        let job = move || {
            let output = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let mut slab = recycle.try_recv().unwrap_or_else(|_| packer.slab(0));
                slab.clear();
                task(&packer, slab)
            }))
            .map_err(|_| ());
            // The writer is gone only when the run failed.
            let _ = results.send(TaskResult { seq, output });
        };
        if rayon::current_thread_index().is_some() {
            // Fed from a worker of a pool (inside a parallel loop): waiting
            // for a task queued behind this very thread would never end, so
            // the task runs here.
            job();
        } else {
            rayon::spawn(job);
        }
        Ok(())
    }

    /// The next tally from the writer (tallies come in submission order),
    /// waiting for it.
    pub(crate) fn wait_for_note(&mut self) -> Result<T> {
        let note = self.notes.recv().map_err(|_| writer_stopped())?;
        self.noted += 1;
        Ok(note)
    }

    /// The next tally if the writer sent one already.
    pub(crate) fn try_note(&mut self) -> Result<Option<T>> {
        match self.notes.try_recv() {
            Ok(note) => {
                self.noted += 1;
                Ok(Some(note))
            }
            Err(crossbeam_channel::TryRecvError::Empty) => Ok(None),
            Err(crossbeam_channel::TryRecvError::Disconnected) => Err(writer_stopped()),
        }
    }

    /// Marks the input complete, hands every remaining tally to `merge`
    /// and finishes the cloud (renamed into place).
    pub(crate) fn finish(&mut self, mut merge: impl FnMut(T)) -> Result<CloudSummary> {
        self.complete.store(true, Ordering::Release);
        self.results = None;
        // The writer sends a tally per slab written and stops after the last.
        while self.noted < self.submitted {
            match self.wait_for_note() {
                Ok(note) => merge(note),
                Err(_) => break,
            }
        }
        self.join_writer()?
    }

    /// Stops without a cloud (the partial file is removed) after the
    /// feeding side's error `e`, and returns the error to report: the
    /// writer's own (a coordinate out of range, I/O, a task's panic) when
    /// it had one — it is why the writer stopped, if it did — else `e`.
    pub(crate) fn fail(&mut self, e: Error) -> Error {
        self.results = None;
        match self.join_writer() {
            Ok(Err(writer_error)) if !matches!(writer_error, Error::NoData(_)) => writer_error,
            Err(panicked) => panicked,
            _ => e,
        }
    }

    fn join_writer(&mut self) -> Result<Result<CloudSummary>> {
        match self.writer_thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| Error::NoData("the cloud writer thread panicked".into())),
            None => Err(Error::NoData("the cloud writer already stopped".into())),
        }
    }
}

impl<T: Send + 'static> Drop for TaskStream<T> {
    fn drop(&mut self) {
        // Unfinished: the writer sees the channel close (once the tasks in
        // flight are done) without `complete` and removes its partial file.
        self.results = None;
        if let Some(t) = self.writer_thread.take() {
            let _ = t.join();
        }
    }
}

/// First and last of `times` (NaN ignored), over four lanes without
/// branches.
pub(crate) fn time_span(times: &[f64]) -> Option<(f64, f64)> {
    let mut lo = [f64::INFINITY; 4];
    let mut hi = [f64::NEG_INFINITY; 4];
    let mut lanes = times.chunks_exact(4);
    for quad in &mut lanes {
        for k in 0..4 {
            lo[k] = if quad[k] < lo[k] { quad[k] } else { lo[k] };
            hi[k] = if quad[k] > hi[k] { quad[k] } else { hi[k] };
        }
    }
    for &t in lanes.remainder() {
        lo[0] = if t < lo[0] { t } else { lo[0] };
        hi[0] = if t > hi[0] { t } else { hi[0] };
    }
    let lo = lo.into_iter().fold(f64::INFINITY, f64::min);
    let hi = hi.into_iter().fold(f64::NEG_INFINITY, f64::max);
    (lo <= hi).then_some((lo, hi))
}

/// Widens `span` to hold `other`.
pub(crate) fn widen_span(span: &mut Option<(f64, f64)>, other: Option<(f64, f64)>) {
    if let Some((a, b)) = other {
        let s = span.get_or_insert((a, b));
        s.0 = s.0.min(a);
        s.1 = s.1.max(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_span_is_the_smallest_and_largest_time() {
        assert_eq!(time_span(&[]), None);
        assert_eq!(time_span(&[f64::NAN]), None);
        for n in 1..12 {
            let times: Vec<f64> = (0..n)
                .map(|i| {
                    if i == 2 {
                        f64::NAN
                    } else {
                        1e9 + ((i * 7) % 5) as f64 * 1e-6 - i as f64
                    }
                })
                .collect();
            let known = times.iter().filter(|t| !t.is_nan());
            let lo = known.clone().copied().reduce(f64::min);
            let hi = known.copied().reduce(f64::max);
            assert_eq!(time_span(&times), lo.zip(hi), "{times:?}");
        }
    }

    #[test]
    fn pose_drops_merge_and_total_add_up_by_reason() {
        let mut a = PoseDrops {
            outside_trajectory: 1,
            gap: 2,
            no_fix: 3,
        };
        a.merge(&PoseDrops {
            outside_trajectory: 10,
            gap: 20,
            no_fix: 30,
        });
        assert_eq!(
            a,
            PoseDrops {
                outside_trajectory: 11,
                gap: 22,
                no_fix: 33
            }
        );
        assert_eq!(a.total(), 66);
    }
}

//! Ghost detection along the beam, streaming in time order: per ring, a
//! window of the last few firings; a point is decided once a point more
//! than the window later has arrived, so memory holds one window.

use std::collections::VecDeque;

use crate::config::GhostConfig;

#[derive(Debug, Clone, Copy)]
struct Return {
    index: u64,
    time_s: f64,
    range_m: f32,
}

#[derive(Debug, Default)]
struct RingWindow {
    /// Returns in arrival order (time order for a well-formed cloud).
    returns: VecDeque<Return>,
    /// How many of `returns` (from the front) are decided.
    decided: usize,
    /// Latest time seen on this ring.
    latest_s: f64,
}

/// Streams `(index, ring, time, range)` of returns in file order and calls
/// back with the index of every ghost ([`GhostConfig`] says what one is).
///
/// ```
/// use clean::{GhostConfig, GhostStream};
/// let mut ghosts = Vec::new();
/// let mut stream = GhostStream::new(GhostConfig::default());
/// // One laser at 55 µs per firing: a wall at 10 m, one return at 25 m.
/// for i in 0..20u64 {
///     let range = if i == 10 { 25.0 } else { 10.0 };
///     stream.push(i, 0, i as f64 * 55.296e-6, range, &mut |g| ghosts.push(g));
/// }
/// stream.finish(&mut |g| ghosts.push(g));
/// assert_eq!(ghosts, vec![10]);
/// ```
#[derive(Debug)]
pub struct GhostStream {
    config: GhostConfig,
    rings: Vec<RingWindow>,
    unordered: u64,
}

impl GhostStream {
    /// An empty stream.
    pub fn new(config: GhostConfig) -> GhostStream {
        GhostStream {
            config,
            rings: Vec::new(),
            unordered: 0,
        }
    }

    /// Returns whose time went backwards by more than the window on their ring.
    pub fn unordered(&self) -> u64 {
        self.unordered
    }

    /// Adds one return: `time_s` in seconds, `range_m` in metres; `ghost`
    /// is called with the index of every point decided to be a ghost.
    pub fn push(
        &mut self,
        index: u64,
        ring: u16,
        time_s: f64,
        range_m: f32,
        ghost: &mut impl FnMut(u64),
    ) {
        if !(time_s.is_finite() && range_m.is_finite()) {
            return;
        }
        let ring = usize::from(ring);
        if ring >= self.rings.len() {
            self.rings.resize_with(ring + 1, RingWindow::default);
        }
        let window = self.config.window_s;
        let w = &mut self.rings[ring];
        if w.returns.is_empty() {
            w.latest_s = time_s;
        } else if time_s < w.latest_s - window {
            self.unordered += 1;
        }
        w.latest_s = w.latest_s.max(time_s);
        w.returns.push_back(Return {
            index,
            time_s,
            range_m,
        });
        let latest = w.latest_s;
        Self::decide(w, self.config, |t| t < latest - window, ghost);
    }

    /// Decides every remaining return.
    pub fn finish(&mut self, ghost: &mut impl FnMut(u64)) {
        let config = self.config;
        for w in &mut self.rings {
            Self::decide(w, config, |_| true, ghost);
            w.returns.clear();
            w.decided = 0;
        }
    }

    fn decide(
        w: &mut RingWindow,
        config: GhostConfig,
        ready: impl Fn(f64) -> bool,
        ghost: &mut impl FnMut(u64),
    ) {
        let (window, gap) = (config.window_s, config.min_gap_m);
        while w.decided < w.returns.len() && ready(w.returns[w.decided].time_s) {
            let i = w.decided;
            let p = w.returns[i];
            let far = f64::from(p.range_m) - gap;
            let nearer = |q: &Return| f64::from(q.range_m) < far;
            let before = w
                .returns
                .range(..i)
                .rev()
                .take_while(|q| p.time_s - q.time_s <= window)
                .any(|q| q.time_s < p.time_s && nearer(q));
            let after = before
                && w.returns
                    .range(i + 1..)
                    .take_while(|q| q.time_s - p.time_s <= window)
                    .any(|q| q.time_s > p.time_s && nearer(q));
            if before && after {
                ghost(p.index);
            }
            w.decided += 1;
        }
        // Forget what no undecided return can reach.
        let oldest_needed = w
            .returns
            .get(w.decided)
            .map_or(f64::INFINITY, |r| r.time_s - window);
        while w.decided > 0 && w.returns.front().is_some_and(|r| r.time_s < oldest_needed) {
            w.returns.pop_front();
            w.decided -= 1;
        }
    }
}

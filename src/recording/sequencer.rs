//! Puts the batches of a run's environments in the run's order, whatever threads they ran
//! on: environment k's batches go out as they come while k is the oldest unfinished one,
//! and are held until then otherwise. Its timelines continue across environments, so a
//! recording tells one story and the same seed gives the same logged data.

use std::collections::BTreeMap;

/// Receives batches in run order, with the simulated time at which their environment began.
pub trait BatchSink<B> {
    /// One batch of environment `order`, which began at `sim_offset` seconds of the run.
    fn emit(&mut self, order: u64, sim_offset: f64, batch: B);
}

/// The ordering state of one run.
#[derive(Debug)]
pub struct Sequencer<B> {
    current: u64,
    offset: f64,
    held: BTreeMap<u64, Vec<B>>,
    /// Environments that finished out of turn, with their simulated length.
    finished: BTreeMap<u64, f64>,
}

impl<B> Default for Sequencer<B> {
    fn default() -> Self {
        Self {
            current: 0,
            offset: 0.0,
            held: BTreeMap::new(),
            finished: BTreeMap::new(),
        }
    }
}

impl<B> Sequencer<B> {
    /// Hands in a batch of environment `order`.
    pub fn push(&mut self, order: u64, batch: B, sink: &mut impl BatchSink<B>) {
        if order == self.current {
            sink.emit(order, self.offset, batch);
        } else {
            self.held.entry(order).or_default().push(batch);
        }
    }

    /// Environment `order` is done after `sim_seconds` of simulated time.
    pub fn finish(&mut self, order: u64, sim_seconds: f64, sink: &mut impl BatchSink<B>) {
        self.finished.insert(order, sim_seconds);
        while let Some(len) = self.finished.remove(&self.current) {
            self.offset += len;
            self.current += 1;
            for b in self.held.remove(&self.current).unwrap_or_default() {
                sink.emit(self.current, self.offset, b);
            }
        }
    }

    /// Batches still held (environments that never finished), in order; for the end of a run.
    pub fn drain(&mut self, sink: &mut impl BatchSink<B>) {
        for (order, batches) in std::mem::take(&mut self.held) {
            for b in batches {
                sink.emit(order, self.offset, b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Default)]
    struct Log(Vec<(u64, f64, char)>);

    impl BatchSink<char> for Log {
        fn emit(&mut self, order: u64, sim_offset: f64, batch: char) {
            self.0.push((order, sim_offset, batch));
        }
    }

    #[test]
    fn batches_come_out_in_run_order_with_running_offsets() {
        let (mut seq, mut log) = (Sequencer::default(), Log::default());
        seq.push(1, 'c', &mut log);
        seq.push(0, 'a', &mut log);
        seq.push(2, 'e', &mut log);
        seq.push(1, 'd', &mut log);
        seq.finish(2, 5.0, &mut log);
        seq.push(0, 'b', &mut log);
        assert_eq!(log.0, vec![(0, 0.0, 'a'), (0, 0.0, 'b')]);
        seq.finish(0, 1.5, &mut log);
        assert_eq!(log.0[2..], [(1, 1.5, 'c'), (1, 1.5, 'd')]);
        seq.push(1, 'x', &mut log);
        seq.finish(1, 2.0, &mut log);
        assert_eq!(log.0[4..], [(1, 1.5, 'x'), (2, 3.5, 'e')]);
    }
}

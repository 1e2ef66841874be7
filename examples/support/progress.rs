//! Progress on long work: a bar with the time left when stderr is a terminal, one plain
//! line per step otherwise (CI logs, pipes). The libraries stay free of it: they report
//! through callbacks, and the examples draw.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// A counted task: `total` steps, optionally of unequal weights.
pub struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    total: u64,
    done: u64,
    start: Instant,
    /// Per step's weight (empty: every step weighs 1).
    weights: Vec<u64>,
}

impl Progress {
    /// A task of `total` steps named `label`.
    pub fn new(label: &str, total: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:32}] {pos}/{len} {elapsed_precise} (left {eta}) {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b.set_prefix(label.to_string());
            b
        });
        Self {
            bar,
            label: label.to_string(),
            total,
            done: 0,
            start: Instant::now(),
            weights: Vec::new(),
        }
    }

    /// A task of `weights.len()` steps whose expected durations are in the ratio of
    /// `weights` (measured): the time left is estimated from the weights done, not the
    /// step count, so one long step does not make it wrong.
    #[allow(dead_code)] // not every example has unequal steps
    pub fn weighted(label: &str, weights: &[u64]) -> Self {
        let mut p = Self::new(label, weights.len() as u64);
        p.weights = weights.iter().map(|w| (*w).max(1)).collect();
        if let Some(b) = &p.bar {
            b.set_length(p.weights.iter().sum());
        }
        p
    }

    /// The weight of step `i` (1 without weights).
    fn weight(&self, i: u64) -> u64 {
        self.weights.get(i as usize).copied().unwrap_or(1)
    }

    /// The weights done and in all.
    fn weighted_done(&self) -> (u64, u64) {
        if self.weights.is_empty() {
            (self.done, self.total)
        } else {
            let done = (0..self.done).map(|i| self.weight(i)).sum();
            (done, self.weights.iter().sum())
        }
    }

    /// Announces the step about to run.
    pub fn step(&mut self, what: &str) {
        match &self.bar {
            Some(b) => b.set_message(what.to_string()),
            None => {
                let t = self.start.elapsed().as_secs_f64();
                let (done, all) = self.weighted_done();
                let left = if done > 0 {
                    format!(
                        ", about {:.0} s left",
                        t / done as f64 * (all - done) as f64
                    )
                } else {
                    String::new()
                };
                eprintln!(
                    "[{t:6.1} s] {} {}/{}: {what}{left}",
                    self.label,
                    self.done + 1,
                    self.total
                );
            }
        }
    }

    /// Marks one step done.
    pub fn inc(&mut self) {
        let w = self.weight(self.done);
        self.done = (self.done + 1).min(self.total);
        if let Some(b) = &self.bar {
            b.inc(w);
        }
    }

    /// Ends the task with a closing message.
    pub fn finish(&self, msg: &str) {
        let t = self.start.elapsed().as_secs_f64();
        match &self.bar {
            Some(b) => b.finish_with_message(msg.to_string()),
            None => eprintln!("[{t:6.1} s] {} done: {msg}", self.label),
        }
    }
}

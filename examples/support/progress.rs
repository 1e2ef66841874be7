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
        self.done = (self.done + 1).min(self.total);
        if let Some(b) = &self.bar {
            // A position, not an increment: progress within the step may have moved it.
            b.set_position(self.weighted_done().0);
        }
    }

    /// A handle that moves the bar within the step now running, from any thread
    /// ([`StepProgress::set`] with the step's done fraction), so that a long step keeps
    /// the bar and the time left moving; off a terminal it prints a line at each quarter.
    #[allow(dead_code)] // not every example has a long step
    pub fn within_step(&self, what: &str) -> StepProgress {
        let (done, all) = self.weighted_done();
        StepProgress {
            bar: self.bar.clone(),
            label: format!("{} {}/{}: {what}", self.label, self.done + 1, self.total),
            base: done,
            weight: self.weight(self.done),
            all,
            start: self.start,
            quarters: std::sync::atomic::AtomicU64::new(0),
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

/// Progress inside one step of a [`Progress`] (see [`Progress::within_step`]).
#[allow(dead_code)] // not every example has a long step
pub struct StepProgress {
    bar: Option<ProgressBar>,
    label: String,
    base: u64,
    weight: u64,
    all: u64,
    start: Instant,
    /// Quarters of the step already reported on plain lines.
    quarters: std::sync::atomic::AtomicU64,
}

#[allow(dead_code)] // not every example has a long step
impl StepProgress {
    /// The step is `fraction` done (clamped to [0, 1]).
    pub fn set(&self, fraction: f64) {
        let fraction = if fraction.is_finite() {
            fraction.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let at = self.base + (fraction * self.weight as f64) as u64;
        match &self.bar {
            Some(b) => b.set_position(at),
            None => {
                let quarter = (fraction * 4.0).floor() as u64;
                let seen = self
                    .quarters
                    .fetch_max(quarter, std::sync::atomic::Ordering::Relaxed);
                if quarter > seen && quarter < 4 {
                    let t = self.start.elapsed().as_secs_f64();
                    let left = t / at.max(1) as f64 * (self.all - at) as f64;
                    eprintln!(
                        "[{t:6.1} s] {} ({}% of the step), about {left:.0} s left",
                        self.label,
                        quarter * 25
                    );
                }
            }
        }
    }
}

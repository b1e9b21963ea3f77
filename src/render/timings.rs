//! [`Timings`] of each stage of a render, what was drawn, and [`Progress`] reports for
//! stages that take over a second.

use std::fmt;
use std::time::{Duration, Instant};

/// Seconds spent per stage, in order, plus what was drawn.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Timings {
    /// (stage, time), in the order they ran; a stage that runs per tile or per pass is summed.
    pub stages: Vec<(&'static str, Duration)>,
    /// Atoms in the scene.
    pub atoms_total: u64,
    /// Atoms sent to the rasteriser after culling (summed over tiles). Where the device
    /// decides the culling (the hardware kernel form) and nothing is read back
    /// ([`super::Renderer::render_to`]), the atoms the passes may draw.
    pub atoms_drawn: u64,
    /// Occlusion-culling rounds, summed over tiles: render passes whose queries were read
    /// back, or, where the device decides the culling, the layers tested on the device.
    pub cull_rounds: u32,
    /// Tiles the image was rendered in.
    pub tiles: u32,
    /// Whether the lattice was ray cast by the lattice walk (else drawn as instances).
    pub lattice_walk: bool,
    /// The adapter that rendered.
    pub adapter: String,
}

impl Timings {
    /// Adds `d` to `stage` (appending it the first time).
    pub fn add(&mut self, stage: &'static str, d: Duration) {
        match self.stages.iter_mut().find(|(s, _)| *s == stage) {
            Some((_, t)) => *t += d,
            None => self.stages.push((stage, d)),
        }
    }

    /// Times `f` as `stage`.
    pub fn time<R>(&mut self, stage: &'static str, f: impl FnOnce() -> R) -> R {
        let t = Instant::now();
        let r = f();
        self.add(stage, t.elapsed());
        r
    }

    /// The time of `stage`, zero when it did not run.
    pub fn get(&self, stage: &str) -> Duration {
        self.stages
            .iter()
            .find(|(s, _)| *s == stage)
            .map_or(Duration::ZERO, |(_, t)| *t)
    }

    /// The sum of every stage.
    pub fn total(&self) -> Duration {
        self.stages.iter().map(|(_, t)| *t).sum()
    }

    /// Appends `other`'s stages and counts to this one.
    pub fn merge(&mut self, other: &Timings) {
        for (s, t) in &other.stages {
            self.add(s, *t);
        }
        self.atoms_total = self.atoms_total.max(other.atoms_total);
        self.atoms_drawn += other.atoms_drawn;
        self.cull_rounds += other.cull_rounds;
        self.tiles += other.tiles;
        self.lattice_walk |= other.lattice_walk;
        if self.adapter.is_empty() {
            self.adapter = other.adapter.clone();
        }
    }
}

impl fmt::Display for Timings {
    /// One line per stage, then the total and what was drawn.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (s, t) in &self.stages {
            writeln!(f, "  {s:<18} {:>9.3} s", t.as_secs_f64())?;
        }
        writeln!(f, "  {:<18} {:>9.3} s", "total", self.total().as_secs_f64())?;
        let adapter = if self.adapter.is_empty() { "?" } else { &self.adapter };
        if self.lattice_walk {
            return write!(
                f,
                "  {} atoms ray cast by the lattice walk (a ray per pixel through the cells it crosses), \
                 {} tile(s), on {adapter}",
                self.atoms_total, self.tiles
            );
        }
        write!(
            f,
            "  {} of {} atoms drawn as instances after culling, {} culling rounds, {} tile(s), on {adapter}",
            self.atoms_drawn, self.atoms_total, self.cull_rounds, self.tiles
        )
    }
}

/// A report on a long stage: `done` of `total` units (passes, tiles) so far.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress<'a> {
    /// The stage ("draw layers", "render tiles").
    pub stage: &'a str,
    /// Units done.
    pub done: u64,
    /// Units in all.
    pub total: u64,
}

/// A progress callback.
pub type ProgressFn = Box<dyn FnMut(&Progress) + Send>;

/// Calls the callback only once a stage has run for [`REPORT_AFTER`], then on every tick and
/// at its end, so short renders stay silent.
pub(crate) struct Reporter<'a> {
    sink: Option<&'a mut ProgressFn>,
    stage: &'static str,
    start: Instant,
    after: Duration,
    reported: bool,
}

/// How long a stage runs before it reports progress.
pub const REPORT_AFTER: Duration = Duration::from_secs(1);

impl<'a> Reporter<'a> {
    pub fn new(sink: Option<&'a mut ProgressFn>, stage: &'static str) -> Self {
        Self::after(sink, stage, REPORT_AFTER)
    }

    fn after(sink: Option<&'a mut ProgressFn>, stage: &'static str, after: Duration) -> Self {
        Reporter {
            sink,
            stage,
            start: Instant::now(),
            after,
            reported: false,
        }
    }

    pub fn tick(&mut self, done: u64, total: u64) {
        if let Some(f) = self.sink.as_mut() {
            if self.reported || self.start.elapsed() >= self.after {
                self.reported = true;
                f(&Progress {
                    stage: self.stage,
                    done,
                    total,
                });
            }
        }
    }

    pub fn finish(&mut self, total: u64) {
        if self.reported {
            if let Some(f) = self.sink.as_mut() {
                f(&Progress {
                    stage: self.stage,
                    done: total,
                    total,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_add_up_and_print() {
        let mut t = Timings::default();
        t.add("draw", Duration::from_millis(300));
        t.add("png", Duration::from_millis(50));
        t.add("draw", Duration::from_millis(200));
        assert_eq!(t.get("draw"), Duration::from_millis(500));
        assert_eq!(t.total(), Duration::from_millis(550));
        let s = t.to_string();
        assert!(
            s.contains("draw") && s.contains("0.500 s") && s.contains("total"),
            "{s}"
        );
    }

    #[test]
    fn short_stages_stay_silent_and_long_ones_report_to_the_end() {
        use std::sync::{Arc, Mutex};
        let calls = Arc::new(Mutex::new(Vec::new()));
        let c = calls.clone();
        let mut f: ProgressFn =
            Box::new(move |p: &Progress| c.lock().unwrap().push((p.stage.to_string(), p.done, p.total)));
        let mut quick = Reporter::new(Some(&mut f), "draw layers");
        quick.tick(1, 3);
        quick.finish(3);
        assert!(
            calls.lock().unwrap().is_empty(),
            "a stage under a second reports nothing"
        );
        let mut slow = Reporter::after(Some(&mut f), "render tiles", Duration::ZERO);
        slow.tick(1, 4);
        slow.tick(2, 4);
        slow.finish(4);
        let got = calls.lock().unwrap().clone();
        let want: Vec<(String, u64, u64)> = [1, 2, 4].iter().map(|&d| ("render tiles".to_string(), d, 4)).collect();
        assert_eq!(got, want);
    }
}

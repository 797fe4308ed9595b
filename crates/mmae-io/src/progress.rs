//! Progress for runs longer than a second, on stderr; silent when `enabled` is false. On a terminal an
//! indicatif bar; otherwise (a log file, a pipe, CI) plain lines: one every [`PLAIN_EVERY_S`] at most
//! while the work runs and one when it ends, so an hour-long run written to a file still says where
//! it is. Decision: indicatif draws nothing off a terminal, and `identify --model
//! wn+rw+gm+osc+ma > log 2>&1` on the ADIS16405 record ran for an hour without a line.
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Sender;
use std::sync::Mutex;
use std::time::Instant;

/// The terminal bars' indicatif templates: a count, and bytes read.
const BAR: &str = "{prefix:>8} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}";
const BYTES_BAR: &str = "{prefix} [{bar:40}] {bytes}/{total_bytes} {elapsed_precise} eta {eta}";

/// The indicatif style of `template` (the constant ones checked by the test `bar_templates_parse`).
fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template).expect("a valid indicatif template")
}

/// Seconds between plain progress lines.
pub const PLAIN_EVERY_S: f64 = 60.0;

/// One stage's progress: a bar on a terminal, plain lines every [`PLAIN_EVERY_S`] elsewhere, reports to the
/// run's sink where a caller gave one ([`crate::run::Run::progress_to`]), nothing when disabled or quiet.
pub struct Progress(Option<Kind>);

thread_local! {
    /// The labels of the [`Scope`]s entered on this thread, outermost first.
    static SCOPES: std::cell::RefCell<Vec<String>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A stage's context ("axis z", "pooled"), prefixed to the name of every progress line or bar started on
/// this thread while it lives ("axis z: ML fit wn+rw: done, ..."). Why: `identify` runs the
/// paper's bank pooled and on each axis, and the composite models on each axis, one after another, and
/// their lines all read `ML fit:` and `bank:`, so a log did not say which axis a line was for. Scoped
/// rather than passed down: the banks and ML fits that print are shared by every command, and only
/// `identify` knows the axis. Thread-local, as progress is started on the command's thread (the banks'
/// worker threads only advance it), so parallel tests do not label each other's lines.
#[must_use = "the label lasts as long as the Scope"]
pub struct Scope(());

impl Scope {
    /// Enters the scope `label` on this thread until the returned value is dropped.
    pub fn enter(label: &str) -> Scope {
        SCOPES.with(|s| s.borrow_mut().push(label.to_string()));
        Scope(())
    }

    /// Stages started on this thread while the returned value lives (and in the tasks that adopt its
    /// scopes, [`Adopted`]) print no line when they end, off a terminal: a progress started before it
    /// (`identify --model`'s one line over the whole selection) speaks for them. A stage running longer
    /// than [`PLAIN_EVERY_S`] still prints its periodic lines, so a log shows where an hour-long bank is,
    /// and a caller's sink ([`crate::run::Run::progress_to`]) still gets every report (the Python
    /// package's callback stops a fit by them). Why: the selection's 30 to 60 stages an axis each
    /// ended with a line, and a log of the selection was a page of them.
    pub fn within_one_line() -> Scope {
        SCOPES.with(|s| s.borrow_mut().push(WITHIN_ONE_LINE.to_string()));
        Scope(())
    }
}

/// The scope entry [`Scope::within_one_line`] pushes: no label (`labelled` leaves it out).
const WITHIN_ONE_LINE: &str = "\u{1}within one line";

/// Whether this thread is inside a [`Scope::within_one_line`].
fn within_one_line() -> bool {
    SCOPES.with(|s| s.borrow().iter().any(|l| l == WITHIN_ONE_LINE))
}

impl Drop for Scope {
    fn drop(&mut self) {
        SCOPES.with(|s| s.borrow_mut().pop());
    }
}

/// The labels of the scopes entered on this thread, for work handed to other threads ([`Adopted`]).
pub fn scopes() -> Vec<String> {
    SCOPES.with(|s| s.borrow().clone())
}

/// Another thread's scope labels ([`scopes`]) in place of this thread's while it lives: progress started
/// in a rayon task (the segment fits of `identify`'s segment test, one per worker) is labelled as the
/// command's thread would label it, whichever thread runs the task.
#[must_use = "the labels last as long as the Adopted"]
pub struct Adopted(Vec<String>);

impl Adopted {
    /// Takes `labels` ([`scopes`] of another thread) as this thread's until the returned value is dropped.
    pub fn new(labels: Vec<String>) -> Adopted {
        Adopted(SCOPES.with(|s| std::mem::replace(&mut *s.borrow_mut(), labels)))
    }
}

impl Drop for Adopted {
    fn drop(&mut self) {
        let old = std::mem::take(&mut self.0);
        SCOPES.with(|s| *s.borrow_mut() = old);
    }
}

/// `what` after the labels of the scopes entered on this thread.
fn labelled(what: &str) -> String {
    SCOPES.with(|s| s.borrow().iter().filter(|l| *l != WITHIN_ONE_LINE).map(|l| format!("{l}: ")).collect::<String>()) + what
}

enum Kind {
    Bar(ProgressBar),
    Plain(Plain),
}

/// Plain-line progress: what, the total (None for a counter), the unit, the position, the start and
/// the last line's time, the last message.
struct Plain {
    what: String,
    total: Option<u64>,
    unit: String,
    /// Counted units per printed one (1e6 for bytes shown in MB).
    per_unit: u64,
    /// Where the lines go instead of stderr ([`crate::run::Run::progress_to`]).
    sink: Option<Sender<Event>>,
    /// No line at the end: started inside a [`Scope::within_one_line`] with no sink.
    no_end_line: bool,
    pos: AtomicU64,
    start: Instant,
    last: Mutex<(Instant, String)>,
}

impl Plain {
    fn new(what: &str, total: Option<u64>, unit: &str) -> Plain {
        let now = Instant::now();
        Plain {
            what: what.into(),
            total,
            unit: unit.into(),
            per_unit: 1,
            no_end_line: sink().is_none() && within_one_line(),
            sink: sink(),
            pos: AtomicU64::new(0),
            start: now,
            last: Mutex::new((now, String::new())),
        }
    }
    fn line(&self, pos: u64, msg: &str, end: bool) -> String {
        let t = self.start.elapsed().as_secs_f64();
        let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
        let shown = |v: u64| v / self.per_unit;
        let done = match self.total {
            Some(n) if n > 0 => format!("{} / {}{unit} ({:.0} %)", shown(pos), shown(n), 100.0 * pos as f64 / n as f64),
            _ => format!("{}{unit}", shown(pos)),
        };
        let msg = if msg.is_empty() { String::new() } else { format!(", {msg}") };
        // the time left at this pace, once there is a pace
        let eta = match self.total {
            Some(n) if !end && pos > 0 && pos < n => format!("; about {} left at this pace", clock(t * (n - pos) as f64 / pos as f64)),
            _ => String::new(),
        };
        format!("{}: {}{done} after {t:.1} s{msg}{eta}", self.what, if end { "done, " } else { "" })
    }
    fn tick(&self, msg: Option<&str>) {
        let mut last = self.last.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(m) = msg {
            last.1 = m.to_string();
        }
        let every = if self.sink.is_some() { SINK_EVERY_S } else { PLAIN_EVERY_S };
        if last.0.elapsed().as_secs_f64() >= every {
            last.0 = Instant::now();
            self.emit(self.pos.load(Ordering::Relaxed), &last.1, false);
        }
    }
    /// The line at `pos` on stderr, or the event to the sink.
    fn emit(&self, pos: u64, msg: &str, end: bool) {
        let line = self.line(pos, msg, end);
        match &self.sink {
            Some(s) => {
                let _ = s.send(Event {
                    what: self.what.clone(),
                    done: pos / self.per_unit,
                    total: self.total.map(|n| n / self.per_unit),
                    unit: self.unit.clone(),
                    elapsed_s: self.start.elapsed().as_secs_f64(),
                    finished: end,
                    line,
                });
            }
            None => eprintln!("{line}"),
        }
    }
}

/// One progress report to a caller that shows progress itself ([`crate::run::Run::progress_to`]: the Python package's
/// `progress=` callback): what the stage is, how far it is (in `unit`, of `total` where known), and the
/// plain line the CLI would print.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// The stage ("axis z: bank").
    pub what: String,
    /// How far it is, in `unit`.
    pub done: u64,
    /// Where it ends, in `unit`, where known.
    pub total: Option<u64>,
    /// What `done` counts ("" for steps, "bytes").
    pub unit: String,
    /// Seconds since the stage began.
    pub elapsed_s: f64,
    /// The stage's last report.
    pub finished: bool,
    /// The plain line the CLI would print.
    pub line: String,
}

/// Seconds between a sink's reports of a stage while it runs.
pub const SINK_EVERY_S: f64 = 0.5;

/// Where the run this thread works for sends its progress ([`crate::run::Run::progress_to`]).
fn sink() -> Option<Sender<Event>> {
    crate::run::sink()
}

/// Plain progress (not a bar) where a sink takes the reports or stderr is not a terminal.
fn plain() -> bool {
    sink().is_some() || !std::io::stderr().is_terminal()
}

impl Progress {
    /// A stage of `total` steps named `what`; `enabled` false (or a quiet run) shows nothing.
    pub fn new(total: u64, what: &str, enabled: bool) -> Self {
        Self::start(enabled, what, |w| Plain::new(w, Some(total), ""), || (ProgressBar::new(total), style(BAR).progress_chars("=> ")))
    }
    /// Progress over `total` bytes (a file read), shown in MB.
    pub fn bytes(total: u64, what: &str, enabled: bool) -> Self {
        Self::start(
            enabled,
            what,
            |w| Plain { per_unit: 1_000_000, ..Plain::new(w, Some(total), "MB") },
            || (ProgressBar::new(total), style(BYTES_BAR).progress_chars("=> ")),
        )
    }
    /// A counter for work of unknown length (the ML fit's likelihood passes), with a message.
    pub fn counter(what: &str, unit: &str, enabled: bool) -> Self {
        let template = format!("{{prefix:>8}} {{spinner}} {{pos}} {unit} {{elapsed_precise}}  {{msg}}");
        Self::start(enabled, what, |w| Plain::new(w, None, unit), || (ProgressBar::new_spinner(), style(&template)))
    }
    /// Nothing where not `enabled`; else, named by `what` after the scopes' labels ([`Scope`]), plain lines
    /// where [`plain`] (`plain_kind` of the name) or a terminal bar (`bar`: the bar and its style).
    fn start(
        enabled: bool,
        what: &str,
        plain_kind: impl FnOnce(&str) -> Plain,
        bar: impl FnOnce() -> (ProgressBar, ProgressStyle),
    ) -> Self {
        // a quiet run shows none, whatever the caller asked
        if !enabled || crate::run::quiet() {
            return Progress(None);
        }
        let what = labelled(what);
        if plain() {
            return Progress(Some(Kind::Plain(plain_kind(&what))));
        }
        let (pb, style) = bar();
        pb.set_style(style);
        pb.set_prefix(what);
        Progress(Some(Kind::Bar(pb)))
    }
    /// Sets a counter's count and message.
    pub fn count(&self, v: u64, msg: &str) {
        match &self.0 {
            Some(Kind::Bar(p)) => {
                p.set_position(v);
                p.set_message(msg.to_string());
            }
            Some(Kind::Plain(p)) => {
                p.pos.fetch_max(v, Ordering::Relaxed);
                p.tick(Some(msg));
            }
            None => {}
        }
    }
    /// The position is `v`.
    pub fn set(&self, v: u64) {
        match &self.0 {
            Some(Kind::Bar(p)) => p.set_position(v),
            Some(Kind::Plain(p)) => {
                p.pos.store(v, Ordering::Relaxed);
                p.tick(None);
            }
            None => {}
        }
    }
    /// The position moves on by `v`.
    pub fn inc(&self, v: u64) {
        match &self.0 {
            Some(Kind::Bar(p)) => p.inc(v),
            Some(Kind::Plain(p)) => {
                p.pos.fetch_add(v, Ordering::Relaxed);
                p.tick(None);
            }
            None => {}
        }
    }
    /// Row `k` of a long pass (a record checked or written): the position set every
    /// [`ROWS_PROGRESS_EVERY`] rows, not at each.
    pub fn row(&self, k: usize) {
        if k.is_multiple_of(ROWS_PROGRESS_EVERY) {
            self.set(k as u64);
        }
    }
    /// The work is done at `total`: the position set there, then [`Progress::finish`].
    pub fn finish_at(&self, total: u64) {
        self.set(total);
        self.finish();
    }
    /// The stage is over: the bar cleared, the last plain line or report sent.
    pub fn finish(&self) {
        match &self.0 {
            Some(Kind::Bar(p)) => p.finish_and_clear(),
            Some(Kind::Plain(p)) if p.no_end_line => {}
            Some(Kind::Plain(p)) => {
                let last = p.last.lock().unwrap_or_else(|e| e.into_inner());
                p.emit(p.pos.load(Ordering::Relaxed), &last.1, true);
            }
            None => {}
        }
    }
}

/// Files at least this large show progress while they are read ([`Counted::file`]): about a second at the
/// readers' pace (BENCHMARKS.md, "Reading bags and flight logs"); smaller ones read in silence.
pub const READ_PROGRESS_MIN_BYTES: u64 = 32 << 20;

/// Records at least this long show progress while they are checked or written (a log's readings through
/// the CSV reader's checks, `convert`'s and `simulate`'s output): about a second on this project's 2-core
/// machine; shorter ones pass in silence.
pub const ROWS_PROGRESS_MIN: usize = 1 << 20;

/// Rows between two updates of a rows progress ([`Progress::row`]).
pub const ROWS_PROGRESS_EVERY: usize = 1 << 14;

/// A reader that advances a [`Progress`] by the bytes read through it (seeks pass through): a file read in
/// one pass, whatever the format's reader does with the bytes. It finishes at the file's end, or at
/// [`Counted::finish`] for a reader that stops before it (a ROS 1 bag's index is read first), once.
pub struct Counted<R> {
    inner: R,
    /// The bytes to read [B].
    len: u64,
    progress: Progress,
    done: std::sync::atomic::AtomicBool,
}

impl Counted<std::fs::File> {
    /// `path` opened for reading, with progress "reading FILE" over its length where `enabled` and the file is at
    /// least [`READ_PROGRESS_MIN_BYTES`].
    pub fn file(path: &std::path::Path, enabled: bool) -> std::io::Result<Self> {
        let f = std::fs::File::open(path)?;
        let len = f.metadata()?.len();
        let progress = Progress::bytes(len, &format!("reading {}", file_name(path)), enabled && len >= READ_PROGRESS_MIN_BYTES);
        Ok(Counted { inner: f, len, progress, done: false.into() })
    }
}

/// A file's name as a progress line names it (the path where it has none).
pub fn file_name(path: &std::path::Path) -> String {
    path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned())
}

impl<R> Counted<R> {
    /// The read is done, all of it that the reader needs: its last progress line (or the bar cleared).
    pub fn finish(&self) {
        if !self.done.swap(true, Ordering::Relaxed) {
            self.progress.finish_at(self.len);
        }
    }
}

impl<R: std::io::Read> std::io::Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        match n {
            0 if !buf.is_empty() => self.finish(),
            _ => self.progress.inc(n as u64),
        }
        Ok(n)
    }
}

impl<R: std::io::Seek> std::io::Seek for Counted<R> {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// Prints `line` on stderr once per process (a backend note repeated by every bank of a run says nothing
/// new), unless the run is quiet ([`crate::run::Run::quiet`]: the notes, which backend was chosen and why,
/// are not printed; the result, its warnings and errors still are).
pub fn note_once(line: &str) {
    if crate::run::quiet() {
        return;
    }
    static SEEN: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let mut seen = SEEN.lock().unwrap_or_else(|p| p.into_inner());
    if !seen.iter().any(|s| s == line) {
        eprintln!("{line}");
        seen.push(line.to_string());
    }
}

/// Seconds as a person reads them: `42 s`, `3 min 12 s`, `1 h 05 min`.
pub fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_reads_as_a_person_reads_it() {
        assert_eq!(
            (clock(42.4), clock(192.0), clock(3900.0), clock(-1.0)),
            ("42 s".into(), "3 min 12 s".into(), "1 h 05 min".into(), "0 s".into())
        );
    }

    /// The bars' templates parse (a bad one would panic on a terminal only, where no test runs).
    #[test]
    fn bar_templates_parse() {
        for t in [BAR, BYTES_BAR] {
            assert!(ProgressStyle::with_template(t).is_ok(), "{t}");
        }
    }

    /// A counted read advances its progress by the bytes read and finishes once, at the end or when told:
    /// the plain line then says the whole.
    #[test]
    fn counted_reads_advance_to_the_whole() {
        use std::io::Read;
        let mut c = Counted {
            inner: std::io::Cursor::new(vec![7u8; 10_000]),
            len: 10_000,
            progress: Progress(Some(Kind::Plain(Plain::new("reading x", Some(10_000), "")))),
            done: false.into(),
        };
        let pos = |c: &Counted<_>| match &c.progress.0 {
            Some(Kind::Plain(p)) => p.pos.load(Ordering::Relaxed),
            _ => unreachable!(),
        };
        let mut buf = [0u8; 4096];
        c.read_exact(&mut buf).unwrap();
        assert_eq!((pos(&c), c.done.load(Ordering::Relaxed)), (4096, false));
        c.read_to_end(&mut Vec::new()).unwrap();
        assert_eq!((pos(&c), c.done.load(Ordering::Relaxed)), (10_000, true));
        // a reader that stops before the end (a ROS 1 bag's index last) is finished at the whole
        let mut early = Counted { inner: std::io::Cursor::new(vec![0u8; 100]), len: 100, ..c };
        early.done = false.into();
        early.read_exact(&mut [0u8; 10]).unwrap();
        early.finish();
        assert_eq!((pos(&early), early.done.load(Ordering::Relaxed)), (100, true));
    }

    /// A sink gets the stages started while it is set, each ending with its finished report; a stage
    /// started after it is unset prints instead.
    #[test]
    fn a_sink_takes_the_reports() {
        let (tx, rx) = std::sync::mpsc::channel();
        let p = crate::run::Run::new().progress_to(tx).run(|| Progress::bytes(3_000_000, "sink test read", true));
        let after = Progress::new(5, "sink test after", true);
        p.inc(3_000_000);
        p.finish();
        after.finish();
        drop(p);
        let got: Vec<Event> = rx.try_iter().filter(|e| e.what.starts_with("sink test")).collect();
        assert_eq!(got.len(), 1, "{got:?}");
        let e = &got[0];
        assert_eq!((e.done, e.total, e.unit.as_str(), e.finished), (3, Some(3), "MB", true));
        assert!(e.line.starts_with("sink test read: done, 3 / 3 MB (100 %) after "), "{}", e.line);
    }

    /// Scopes label what starts inside them, nested outermost first, and end with their guard.
    #[test]
    fn scopes_label_the_lines_started_inside_them() {
        assert_eq!(labelled("bank"), "bank");
        {
            let _a = Scope::enter("axis z");
            assert_eq!(labelled("ML fit wn+rw"), "axis z: ML fit wn+rw");
            let _b = Scope::enter("pass 2");
            assert_eq!(labelled("bank"), "axis z: pass 2: bank");
        }
        assert_eq!(labelled("bank"), "bank");
        // another thread has its own scopes
        let _c = Scope::enter("axis x");
        assert_eq!(std::thread::spawn(|| labelled("bank")).join().unwrap(), "bank");
        let p = Plain::new(&labelled("bank"), Some(4), "");
        assert!(p.line(4, "", true).starts_with("axis x: bank: done, 4 / 4 (100 %) after "), "{}", p.line(4, "", true));
    }

    /// Inside `within_one_line` a stage keeps its label, ends without a line, and the tasks that adopt the
    /// scopes do the same; with a sink every report still goes to it.
    #[test]
    fn stages_within_one_line_end_without_a_line_but_reach_a_sink() {
        assert!(!Plain::new("outer", Some(1), "").no_end_line);
        let _scope = Scope::enter("axis y");
        let _one = Scope::within_one_line();
        assert_eq!(labelled("bank"), "axis y: bank");
        assert!(Plain::new(&labelled("bank"), Some(4), "").no_end_line);
        let labels = scopes();
        let adopted = std::thread::spawn(move || {
            let _a = Adopted::new(labels);
            Plain::new("fit", None, "passes").no_end_line
        });
        assert!(adopted.join().unwrap());
        let (tx, rx) = std::sync::mpsc::channel();
        let p = crate::run::Run::new().progress_to(tx).run(|| {
            // the run's own thread: the scope entered there
            let _one = Scope::within_one_line();
            let p = Progress::new(2, "sunk", true);
            p.finish_at(2);
            p
        });
        drop(p);
        let got: Vec<Event> = rx.try_iter().collect();
        assert!(got.iter().any(|e| e.finished && e.what == "sunk"), "{got:?}");
    }
}

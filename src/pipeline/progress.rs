//! Progress bars for runs longer than a second (indicatif, on stderr; silent when `enabled` is false).
use indicatif::{ProgressBar, ProgressStyle};

pub struct Progress(Option<ProgressBar>);

impl Progress {
    pub fn new(total: u64, what: &str, enabled: bool) -> Self {
        if !enabled {
            return Progress(None);
        }
        let pb = ProgressBar::new(total);
        pb.set_style(
            ProgressStyle::with_template("{prefix:>8} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}").unwrap().progress_chars("=> "),
        );
        pb.set_prefix(what.to_string());
        Progress(Some(pb))
    }
    /// A counter for work of unknown length (the ML fit's likelihood passes), with a message.
    pub fn counter(what: &str, unit: &str, enabled: bool) -> Self {
        if !enabled {
            return Progress(None);
        }
        let pb = ProgressBar::new_spinner();
        pb.set_style(
            ProgressStyle::with_template(&format!("{{prefix:>8}} {{spinner}} {{pos}} {unit} {{elapsed_precise}}  {{msg}}")).unwrap(),
        );
        pb.set_prefix(what.to_string());
        Progress(Some(pb))
    }
    /// Sets a counter's count and message.
    pub fn count(&self, v: u64, msg: &str) {
        if let Some(p) = &self.0 {
            p.set_position(v);
            p.set_message(msg.to_string());
        }
    }
    pub fn set(&self, v: u64) {
        if let Some(p) = &self.0 {
            p.set_position(v);
        }
    }
    pub fn inc(&self, v: u64) {
        if let Some(p) = &self.0 {
            p.inc(v);
        }
    }
    pub fn finish(&self) {
        if let Some(p) = &self.0 {
            p.finish_and_clear();
        }
    }
}

/// Prints `line` on stderr once per process (a backend note repeated by every bank of a run says nothing new).
pub fn note_once(line: &str) {
    static SEEN: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
    let mut seen = SEEN.lock().unwrap_or_else(|p| p.into_inner());
    if !seen.iter().any(|s| s == line) {
        eprintln!("{line}");
        seen.push(line.to_string());
    }
}

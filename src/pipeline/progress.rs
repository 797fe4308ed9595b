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

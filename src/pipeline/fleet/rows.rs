//! fleet.csv's rows: one per recording and axis, read off the recording's `identify` summary (a recording
//! that failed is one row with its error).
use mmae_core::model::AXIS_NAMES;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// One row of fleet.csv. Units: N \[rad/s/sqrt(Hz)\] = \[rad/sqrt(s)\], K \[rad/s^2/sqrt(Hz)\], B \[rad/s\], Q
/// \[(rad/s)^2 per step\], R \[(rad/s)^2\].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Row {
    /// The recording's path as the fleet found it.
    pub file: String,
    /// A bag's or ULog's gyro topic (empty for a CSV).
    pub topic: String,
    /// x, y or z (empty on a failed recording's row).
    pub axis: String,
    /// Readings in the recording.
    pub readings: Option<u64>,
    /// Median sample interval \[s\].
    pub dt_s: Option<f64>,
    pub duration_s: Option<f64>,
    /// The axis' MMAE bank (the pooled one with `--pooled-only`): N = sqrt(R dt), K = sqrt(Q / dt)
    /// ([`crate::io::export::densities`]); what the batch rule compares.
    pub n: Option<f64>,
    pub k: Option<f64>,
    /// The bank's posterior means of Q and R and their posterior standard deviations.
    pub q: Option<f64>,
    pub q_std: Option<f64>,
    pub r: Option<f64>,
    pub r_std: Option<f64>,
    /// The Allan deviation's IEEE 952 coefficients with their intervals (empty where the curve shows no
    /// such slope).
    pub allan_n: Option<f64>,
    pub allan_n_lo: Option<f64>,
    pub allan_n_hi: Option<f64>,
    pub allan_b: Option<f64>,
    pub allan_b_lo: Option<f64>,
    pub allan_b_hi: Option<f64>,
    pub allan_k: Option<f64>,
    pub allan_k_lo: Option<f64>,
    pub allan_k_hi: Option<f64>,
    /// The noise model's fit test: `consistent` or `rejected`, and its Ljung-Box p value.
    pub fit: String,
    pub ljung_box_p: Option<f64>,
    /// The composite model chosen for the axis (`--model`), else empty.
    pub model: String,
    /// The batch rule's robust z scores of ln N and ln K on this axis ([`super::outliers`]), empty where
    /// the batch is too small; `outlier` where either exceeds the threshold.
    pub n_z: Option<f64>,
    pub k_z: Option<f64>,
    pub outlier: bool,
    /// The recording's warnings, joined by " | ".
    pub warnings: String,
    /// Why the recording gave no result (empty where it did).
    pub error: String,
}

/// fleet.csv's header, in the order of [`Row::fields`].
pub const HEADER: &[&str] = &[
    "file",
    "topic",
    "axis",
    "readings",
    "dt_s",
    "duration_s",
    "n_rad_s_sqrt_hz",
    "k_rad_s2_sqrt_hz",
    "q_rad2_s2",
    "q_std",
    "r_rad2_s2",
    "r_std",
    "allan_n_rad_s_sqrt_hz",
    "allan_n_lo",
    "allan_n_hi",
    "allan_b_rad_s",
    "allan_b_lo",
    "allan_b_hi",
    "allan_k_rad_s2_sqrt_hz",
    "allan_k_lo",
    "allan_k_hi",
    "fit",
    "ljung_box_p",
    "model",
    "n_z",
    "k_z",
    "outlier",
    "warnings",
    "error",
];

/// A number as the shortest text that reads back to the same f64 (Rust's float formatting round-trips),
/// empty where there is none.
fn num(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite()).map(|v| format!("{v:e}")).unwrap_or_default()
}

/// A text field quoted as RFC 4180 asks where it holds a comma, a quote or a line break.
fn text(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

impl Row {
    /// The row's CSV fields, in [`HEADER`]'s order.
    pub fn fields(&self) -> Vec<String> {
        vec![
            text(&self.file),
            text(&self.topic),
            text(&self.axis),
            self.readings.map(|v| v.to_string()).unwrap_or_default(),
            num(self.dt_s),
            num(self.duration_s),
            num(self.n),
            num(self.k),
            num(self.q),
            num(self.q_std),
            num(self.r),
            num(self.r_std),
            num(self.allan_n),
            num(self.allan_n_lo),
            num(self.allan_n_hi),
            num(self.allan_b),
            num(self.allan_b_lo),
            num(self.allan_b_hi),
            num(self.allan_k),
            num(self.allan_k_lo),
            num(self.allan_k_hi),
            text(&self.fit),
            num(self.ljung_box_p),
            text(&self.model),
            num(self.n_z),
            num(self.k_z),
            if self.error.is_empty() { self.outlier.to_string() } else { String::new() },
            text(&self.warnings),
            text(&self.error),
        ]
    }

    /// The row of a recording that gave no result.
    pub fn failed(file: &str, error: &str) -> Row {
        Row { file: file.to_string(), error: error.to_string(), ..Row::default() }
    }
}

/// The three rows (x, y, z) of a recording's `identify` summary.json.
pub fn from_summary(file: &str, s: &Value) -> Vec<Row> {
    let f = |v: &Value| v.as_f64();
    let data = &s["data"];
    let dt = f(&data["dt_s"]);
    let ident = &s["identification"];
    let warnings: Vec<&str> = s["warnings"].as_array().map(|w| w.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
    (0..3)
        .map(|ax| {
            // the axis' own bank, or the pooled one with --pooled-only
            let bank = match ident["axes"].get(ax) {
                Some(b) => b,
                None => ident,
            };
            let (q, r) = (f(&bank["q_hat"]), f(&bank["r_hat"]));
            let (n, k) = match (q, r, dt) {
                (Some(q), Some(r), Some(dt)) => {
                    let (n, k) = crate::io::export::densities(q, r, dt);
                    (Some(n), Some(k))
                }
                _ => (None, None),
            };
            let allan = &s["allan"]["axes"][ax];
            let coef = |name: &str, part: &str| f(&allan["coefficients"][name][part]);
            let fit = &allan["fit"];
            let model = s["models"]["axes"]
                .as_array()
                .and_then(|m| m.iter().find(|a| a["axis"] == AXIS_NAMES[ax]))
                .and_then(|a| a["chosen"].as_str())
                .unwrap_or("");
            Row {
                file: file.to_string(),
                topic: data["topic"].as_str().unwrap_or("").to_string(),
                axis: AXIS_NAMES[ax].to_string(),
                readings: data["samples"].as_u64(),
                dt_s: dt,
                duration_s: f(&data["duration_s"]),
                n,
                k,
                q,
                q_std: f(&bank["q_std"]),
                r,
                r_std: f(&bank["r_std"]),
                allan_n: coef("n_rad_sqrt_s", "value"),
                allan_n_lo: coef("n_rad_sqrt_s", "lo"),
                allan_n_hi: coef("n_rad_sqrt_s", "hi"),
                allan_b: coef("b_rad_s", "value"),
                allan_b_lo: coef("b_rad_s", "lo"),
                allan_b_hi: coef("b_rad_s", "hi"),
                allan_k: coef("k_rad_s_sqrt_s", "value"),
                allan_k_lo: coef("k_rad_s_sqrt_s", "lo"),
                allan_k_hi: coef("k_rad_s_sqrt_s", "hi"),
                fit: match fit["rejected"].as_bool() {
                    Some(true) => "rejected".into(),
                    Some(false) => "consistent".into(),
                    None => String::new(),
                },
                ljung_box_p: f(&fit["ljung_box"]["p_value"]),
                model: model.to_string(),
                warnings: warnings.join(" | "),
                ..Row::default()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_round_trip_and_quote() {
        let r = Row { file: "a,b \"c\".csv".into(), n: Some(0.1 + 0.2), q: Some(1e-300), ..Row::default() };
        let f = r.fields();
        assert_eq!(f.len(), HEADER.len());
        assert_eq!(f[0], "\"a,b \"\"c\"\".csv\"");
        assert_eq!(f[6].parse::<f64>().unwrap(), 0.1 + 0.2, "the shortest text reads back to the same f64");
        assert_eq!(f[8].parse::<f64>().unwrap(), 1e-300);
        assert_eq!(f[7], "", "no value, an empty field");
        let failed = Row::failed("x.csv", "bad").fields();
        assert_eq!((failed[26].as_str(), failed[28].as_str()), ("", "bad"), "a failed row is neither in nor outside the batch");
    }
}

//! report.html: one self-contained page per run (the table, the warnings, every figure embedded as a
//! base64 PNG, the exports and CSV names), for a user to open or attach to an issue. Built from what the
//! command already wrote: its table rows and its summary.json's `warnings` and `files`.
use crate::io::out::OutDir;
use serde_json::Value;

/// The file name.
pub const REPORT: &str = "report.html";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            out.push(if i <= c.len() { T[((n >> shift) & 63) as usize] as char } else { '=' });
        }
    }
    out
}

/// The page's HTML.
pub fn render(out: &OutDir, title: &str, rows: &[(String, String)], summary: &Value) -> String {
    let mut h = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:sans-serif;max-width:1150px;margin:2em auto;color:#222}}table{{border-collapse:collapse}}td{{border-bottom:1px solid #ddd;padding:3px 10px;vertical-align:top}}td:first-child{{font-weight:bold;white-space:nowrap}}.warn{{background:#fff4e5;border-left:4px solid #e69500;padding:6px 10px;margin:4px 0}}pre{{background:#f6f6f6;padding:8px;overflow-x:auto}}img{{max-width:100%;border:1px solid #ccc}}</style></head><body>\n<h1>{t}</h1>\n<p>mmae {v}, {src}</p>\n",
        t = esc(title),
        v = env!("CARGO_PKG_VERSION"),
        src = esc(summary["source"].as_str().unwrap_or(""))
    );
    if let Some(w) = summary["warnings"].as_array().filter(|w| !w.is_empty()) {
        h += "<h2>Warnings</h2>\n";
        for x in w {
            h += &format!("<div class=\"warn\">{}</div>\n", esc(x.as_str().unwrap_or("")));
        }
    }
    h += "<h2>Results</h2>\n<table>\n";
    for (a, b) in rows {
        h += &format!("<tr><td>{}</td><td>{}</td></tr>\n", esc(a), esc(b));
    }
    h += "</table>\n";
    let files: Vec<&str> = summary["files"].as_array().map(|f| f.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
    let figures: Vec<&&str> = files.iter().filter(|f| f.ends_with(".png")).collect();
    if !figures.is_empty() {
        h += "<h2>Figures</h2>\n";
        for f in figures {
            if let Ok(bytes) = std::fs::read(out.path.join(f)) {
                h += &format!("<h3>{}</h3>\n<img alt=\"{0}\" src=\"data:image/png;base64,{}\">\n", esc(f), base64(&bytes));
            }
        }
    }
    let exports: Vec<&&str> = files.iter().filter(|f| f.ends_with(".yaml") || f.ends_with(".params") || f.ends_with(".param")).collect();
    if !exports.is_empty() {
        h += "<h2>Exports</h2>\n";
        for f in exports {
            if let Ok(text) = std::fs::read_to_string(out.path.join(f)) {
                h += &format!("<h3>{}</h3>\n<pre>{}</pre>\n", esc(f), esc(&text));
            }
        }
    }
    let data: Vec<&&str> = files.iter().filter(|f| f.ends_with(".csv")).collect();
    if !data.is_empty() {
        h += &format!(
            "<h2>Data files</h2>\n<p>{} and summary.json, beside this page.</p>\n",
            data.iter().map(|f| esc(f)).collect::<Vec<_>>().join(", ")
        );
    }
    h + "</body></html>\n"
}

/// Writes report.html into `out`.
pub fn write(out: &OutDir, title: &str, rows: &[(String, String)], summary: &Value) -> crate::Result<()> {
    out.text(REPORT, &render(out, title, rows, summary))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RFC 4648 section 10 test vectors.
    #[test]
    fn base64_matches_rfc4648() {
        for (i, o) in
            [("", ""), ("f", "Zg=="), ("fo", "Zm8="), ("foo", "Zm9v"), ("foob", "Zm9vYg=="), ("fooba", "Zm9vYmE="), ("foobar", "Zm9vYmFy")]
        {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }
}

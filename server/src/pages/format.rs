//! Number, time and CSV formatting shared by the pages.

use std::fmt::Write;

/// `0.4123` as `0.412` (three decimals, the paper's precision for AUC).
pub fn num3(v: f64) -> String {
    format!("{v:.3}")
}

/// A fraction as a percentage with one decimal.
pub fn pct(v: f64) -> String {
    format!("{:.1}%", v * 100.0)
}

pub fn opt_pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), pct)
}

pub fn opt_num3(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), num3)
}

/// A number for people: four significant digits (`29.999999999999996` -> `30`,
/// `1234.5678` -> `1235`, `0.000612345` -> `0.0006123`), integers as they are.
pub fn human(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    if v == v.trunc() && v.abs() < 1e15 {
        return format!("{}", v as i64);
    }
    let digits = 4 - 1 - v.abs().log10().floor() as i32;
    let rounded = format!("{:.*}", digits.max(0) as usize, v);
    // Trailing zeros after the point say nothing.
    let trimmed = if rounded.contains('.') {
        rounded.trim_end_matches('0').trim_end_matches('.')
    } else {
        &rounded
    };
    trimmed.to_string()
}

/// JSON with every non-integer number rounded by [`human`], for showing params.
pub fn human_json(v: &serde_json::Value) -> String {
    fn walk(v: &serde_json::Value, out: &mut String) {
        use serde_json::Value::*;
        match v {
            Number(n) if n.is_f64() => out.push_str(&human(n.as_f64().unwrap_or(f64::NAN))),
            Array(items) => {
                out.push('[');
                for (i, x) in items.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    walk(x, out);
                }
                out.push(']');
            }
            Object(map) => {
                out.push('{');
                for (i, (k, x)) in map.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    out.push_str(&serde_json::Value::String(k.clone()).to_string());
                    out.push(':');
                    walk(x, out);
                }
                out.push('}');
            }
            other => out.push_str(&other.to_string()),
        }
    }
    let mut out = String::new();
    walk(v, &mut out);
    out
}

/// Seconds as `850 ms`, `12.3 s`, `4 min 05 s` or `1 h 02 min`.
pub fn duration(seconds: Option<f64>) -> String {
    let Some(s) = seconds.filter(|s| s.is_finite() && *s >= 0.0) else {
        return "–".into();
    };
    if s < 1.0 {
        format!("{:.0} ms", s * 1000.0)
    } else if s < 60.0 {
        format!("{s:.1} s")
    } else if s < 3600.0 {
        format!("{} min {:02} s", (s / 60.0).floor(), (s % 60.0).floor())
    } else {
        format!(
            "{} h {:02} min",
            (s / 3600.0).floor(),
            ((s % 3600.0) / 60.0).floor()
        )
    }
}

/// Unix milliseconds as RFC 3339 UTC to the second.
pub fn epoch_ms(ms: i64) -> String {
    chrono::DateTime::from_timestamp_millis(ms)
        .map(|t| t.format("%Y-%m-%d %H:%M:%SZ").to_string())
        .unwrap_or_else(|| ms.to_string())
}

/// A stored RFC 3339 timestamp shown to the second.
pub fn stamp(s: &str) -> String {
    s.get(..19)
        .map(|d| format!("{}Z", d.replace('T', " ")))
        .unwrap_or_else(|| s.to_string())
}

/// A half-angle in degrees without a needless `.0`.
pub fn degrees(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}°", v.round() as i64)
    } else {
        format!("{v:.1}°")
    }
}

/// Percent-encode a query value.
pub fn url_encode(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                out.push(b as char)
            }
            _ => {
                let _ = write!(out, "%{b:02X}");
            }
        }
    }
    out
}

/// A query string from the non-empty pairs, e.g. `run=3&alpha=30`.
pub fn query(pairs: &[(&str, Option<String>)]) -> String {
    pairs
        .iter()
        .filter_map(|(k, v)| {
            v.as_ref()
                .filter(|v| !v.is_empty())
                .map(|v| format!("{k}={}", url_encode(v)))
        })
        .collect::<Vec<_>>()
        .join("&")
}

/// CSV with RFC 4180 quoting.
#[derive(Debug, Default)]
pub struct Csv(String);

impl Csv {
    pub fn new(header: &[&str]) -> Self {
        let mut c = Self(String::new());
        c.row(header.iter().map(|s| s.to_string()));
        c
    }

    pub fn row(&mut self, cells: impl IntoIterator<Item = String>) {
        let mut first = true;
        for cell in cells {
            if !first {
                self.0.push(',');
            }
            first = false;
            if cell.contains([',', '"', '\n', '\r']) {
                self.0.push('"');
                self.0.push_str(&cell.replace('"', "\"\""));
                self.0.push('"');
            } else {
                self.0.push_str(&cell);
            }
        }
        self.0.push('\n');
    }

    pub fn finish(self) -> String {
        self.0
    }
}

/// An optional number as a CSV cell (empty when absent).
pub fn cell(v: Option<f64>) -> String {
    v.map(|v| v.to_string()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_quotes_only_what_needs_it() {
        let mut c = Csv::new(&["a", "b"]);
        c.row(["x,y".to_string(), "say \"hi\"".to_string()]);
        assert_eq!(c.finish(), "a,b\n\"x,y\",\"say \"\"hi\"\"\"\n");
    }

    #[test]
    fn durations_read_naturally() {
        assert_eq!(duration(Some(0.25)), "250 ms");
        assert_eq!(duration(Some(12.34)), "12.3 s");
        assert_eq!(duration(Some(245.0)), "4 min 05 s");
        assert_eq!(duration(None), "–");
    }

    #[test]
    fn queries_skip_empty_values_and_encode() {
        assert_eq!(
            query(&[
                ("a", Some("1 2".into())),
                ("b", None),
                ("c", Some(String::new()))
            ]),
            "a=1%202"
        );
    }
}

#[cfg(test)]
mod human_tests {
    use super::*;

    #[test]
    fn numbers_are_rounded_for_people() {
        assert_eq!(human(29.999999999999996), "30");
        assert_eq!(human(1234.5678901234567), "1235");
        assert_eq!(human(0.145), "0.145");
        assert_eq!(human(0.000612345), "0.0006123");
        assert_eq!(human(200.0), "200");
        let shown = human_json(
            &serde_json::json!({"elapsed_ms": 1234.5678901234567, "n": 200,
            "cone": {"axis": [0.6000000000000001, 0.0, -0.7999999999999999], "half_angle_deg": 29.999999999999996}}),
        );
        assert!(
            !shown.contains("29.99") && !shown.contains("1234.56"),
            "{shown}"
        );
        assert_eq!(
            serde_json::from_str::<serde_json::Value>(&shown).unwrap(),
            serde_json::json!({"elapsed_ms": 1235, "n": 200,
                "cone": {"axis": [0.6, 0, -0.8], "half_angle_deg": 30}})
        );
    }
}

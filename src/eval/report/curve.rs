//! The speed/accuracy curve: `curve.csv` and the per-effect plot series.

use super::{CurvePoint, Report};
use crate::util::plot::{Series, PALETTE};
use std::fmt::Write as _;

impl Report {
    /// `effect,method,r0,gpu_ms,error`, one line per curve point.
    pub fn curve_csv(&self) -> String {
        let mut s = String::from("effect,method,r0,gpu_ms,error\n");
        for p in &self.curve {
            let _ = writeln!(
                s,
                "{},{},{},{},{}",
                csv_field(&p.effect),
                csv_field(&p.method),
                p.r0.map_or(String::new(), |r| r.to_string()),
                p.gpu_ms,
                p.error
            );
        }
        s
    }

    /// The effects of the curve, in order of first appearance.
    pub(super) fn curve_effects(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for p in &self.curve {
            if !v.contains(&p.effect) {
                v.push(p.effect.clone());
            }
        }
        v
    }

    /// One series per method of `effect` in order of first appearance, its
    /// points (labelled with their r0) sorted by GPU time. The plot picks
    /// log axes where the data spans a factor 10.
    pub(super) fn curve_series(&self, effect: &str) -> Vec<Series> {
        let mut series: Vec<Series> = Vec::new();
        let points: Vec<&CurvePoint> = self.curve.iter().filter(|p| p.effect == effect).collect();
        for p in &points {
            let name = series_name(&p.effect, &p.method);
            let i = match series.iter().position(|s| s.name == name) {
                Some(i) => i,
                None => {
                    series.push(Series::new(
                        name,
                        PALETTE[series.len() % PALETTE.len()],
                        Vec::new(),
                    ));
                    series.len() - 1
                }
            };
            series[i].points.push((p.gpu_ms, p.error));
            series[i]
                .labels
                .push(p.r0.map_or(String::new(), |r| format!("r0 {r:.3}")));
        }
        for s in &mut series {
            let mut pairs: Vec<((f64, f64), String)> =
                s.points.drain(..).zip(s.labels.drain(..)).collect();
            pairs.sort_by(|a, b| a.0 .0.total_cmp(&b.0 .0));
            (s.points, s.labels) = pairs.into_iter().unzip();
        }
        series
    }
}

fn series_name(effect: &str, method: &str) -> String {
    format!("{effect} {method}")
}

pub(super) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

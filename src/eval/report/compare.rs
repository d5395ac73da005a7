//! Wins and losses of ours against every other method ([`Comparison`]).

use super::{AccuracyRow, Report};

impl Report {
    /// Wins and losses of `ours` against every other method: one
    /// comparison per effect, metric (3D MSE, 2D MSE, DSSIM, FLIP of the
    /// scene means, temporal error) and method where both have a value.
    /// Ties (equal values) count as losses.
    pub fn comparisons(&self) -> Vec<Comparison> {
        type Col = fn(&AccuracyRow) -> Option<f64>;
        let cols: [(&str, Col); 4] = [
            ("3D MSE", |r| r.mse_3d),
            ("2D MSE", |r| Some(r.mse_2d)),
            ("DSSIM", |r| Some(r.dssim)),
            ("FLIP", |r| Some(r.flip)),
        ];
        let mut out = Vec::new();
        let means: Vec<&AccuracyRow> = self.accuracy.iter().filter(|r| r.scene.is_none()).collect();
        for ours in means.iter().filter(|r| r.method == OURS) {
            for other in means
                .iter()
                .filter(|r| r.effect == ours.effect && r.method != OURS)
            {
                for (metric, col) in cols {
                    if let (Some(a), Some(b)) = (col(ours), col(other)) {
                        out.push(Comparison::new(&ours.effect, &other.method, metric, a, b));
                    }
                }
            }
        }
        for ours in self.temporal.iter().filter(|r| r.method == OURS) {
            for other in self
                .temporal
                .iter()
                .filter(|r| r.effect == ours.effect && r.scene == ours.scene && r.method != OURS)
            {
                let metric = match &ours.scene {
                    Some(clip) => format!("temporal error ({clip})"),
                    None => "temporal error".into(),
                };
                out.push(Comparison::new(
                    &ours.effect,
                    &other.method,
                    &metric,
                    ours.temporal_error,
                    other.temporal_error,
                ));
            }
        }
        out
    }
}

/// The method whose wins `Report::comparisons` counts.
pub const OURS: &str = "ours";

/// One metric of ours against one other method.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub effect: String,
    pub other_method: String,
    pub metric: String,
    pub ours: f64,
    pub other: f64,
    pub ours_wins: bool,
}

impl Comparison {
    fn new(effect: &str, other_method: &str, metric: &str, ours: f64, other: f64) -> Self {
        Comparison {
            effect: effect.into(),
            other_method: other_method.into(),
            metric: metric.into(),
            ours,
            other,
            ours_wins: ours < other,
        }
    }

    /// `(ours - other) / other` (0 when both are 0).
    pub fn relative_difference(&self) -> f64 {
        if self.other == 0.0 {
            if self.ours == 0.0 {
                0.0
            } else {
                f64::INFINITY
            }
        } else {
            (self.ours - self.other) / self.other
        }
    }
}

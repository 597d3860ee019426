//! Bounds by reparameterisation: the solver works on an unbounded `z`, and
//! the model sees `x(z)` inside the bounds.
//! - two bounds (`lower < x < upper`): logit, `x = lower + (upper - lower) / (1 + exp(-z))`;
//! - a lower bound only (`x > lower`, e.g. a positive stiffness): log,
//!   `x = lower + exp(z)`, so a step in z is a relative step of `x - lower`.

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Transform {
    Logit { lower: f64, upper: f64 },
    Log { lower: f64 },
}

/// Which bound a fitted parameter ended at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Bound {
    Lower,
    Upper,
}

/// A parameter within this fraction of its range (two bounds) or of its
/// start's distance to the bound (one bound) is reported as at the bound.
pub const AT_BOUND: f64 = 1e-3;

impl Transform {
    pub fn new(lower: f64, upper: Option<f64>) -> Transform {
        match upper {
            Some(upper) => Transform::Logit { lower, upper },
            None => Transform::Log { lower },
        }
    }

    /// Whether `x` lies strictly inside the bounds.
    pub fn contains(&self, x: f64) -> bool {
        match *self {
            Transform::Logit { lower, upper } => x > lower && x < upper,
            Transform::Log { lower } => x > lower && x.is_finite(),
        }
    }

    /// z of x (x strictly inside the bounds).
    pub fn to_z(&self, x: f64) -> f64 {
        match *self {
            Transform::Logit { lower, upper } => {
                let p = (x - lower) / (upper - lower);
                (p / (1.0 - p)).ln()
            }
            Transform::Log { lower } => (x - lower).ln(),
        }
    }

    /// x of z, strictly inside the bounds even where the transform saturates
    /// in floating point (then the representable value next to the bound).
    pub fn to_x(&self, z: f64) -> f64 {
        match *self {
            Transform::Logit { lower, upper } => {
                (lower + (upper - lower) * sigmoid(z)).clamp(lower.next_up(), upper.next_down())
            }
            Transform::Log { lower } => (lower + z.exp()).max(lower.next_up()),
        }
    }

    /// dx/dz at z (positive).
    pub fn dx_dz(&self, z: f64) -> f64 {
        match *self {
            Transform::Logit { lower, upper } => {
                let s = sigmoid(z);
                (upper - lower) * s * (1.0 - s)
            }
            Transform::Log { .. } => z.exp(),
        }
    }

    /// The bound `x` is at, if any (see [`AT_BOUND`]); `start` sets the
    /// scale of a one-sided bound.
    pub fn at_bound(&self, x: f64, start: f64) -> Option<Bound> {
        match *self {
            Transform::Logit { lower, upper } => {
                let p = (x - lower) / (upper - lower);
                if p < AT_BOUND {
                    Some(Bound::Lower)
                } else if p > 1.0 - AT_BOUND {
                    Some(Bound::Upper)
                } else {
                    None
                }
            }
            Transform::Log { lower } => ((x - lower) < AT_BOUND * (start - lower)).then_some(Bound::Lower),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Transform::Logit { .. } => "logit",
            Transform::Log { .. } => "log",
        }
    }
}

fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

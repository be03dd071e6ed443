//! A pass: one inter-row centre line and the direction it is driven in.

use serde::{Deserialize, Serialize};

/// One pass: an inter-row centre polyline and the direction to drive it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pass {
    /// Centre line of the inter-row, from one row end to the other (≥ 2 points).
    pub centerline: Vec<[f64; 2]>,
    /// Drive from the last point to the first.
    pub reversed: bool,
}

impl Pass {
    /// The centre line in driving order.
    pub fn driving_line(&self) -> Vec<[f64; 2]> {
        let mut l = self.centerline.clone();
        if self.reversed {
            l.reverse();
        }
        l
    }
}

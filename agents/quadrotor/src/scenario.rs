//! A synthetic test block: four vine rows on a sloped terrain, the serpentine path through the
//! three inter-rows, and the map bounds. Used by the tests and the example; also handy for the
//! agent runtime's smoke tests.

use crate::reference::{InterRowPath, MapBounds, PassSpan};

/// The synthetic block.
#[derive(Debug, Clone)]
pub struct SyntheticBlock {
    /// Row footprints (canopy rectangles), ENU m.
    pub rows: Vec<Vec<[f64; 2]>>,
    /// The path through the inter-rows with its passes.
    pub path: InterRowPath,
    /// Home (take-off and landing spot).
    pub home: [f64; 2],
}

/// Terrain of the synthetic block: 12 % up the rows (east), 4 % across, with a gentle
/// 0.3 m undulation.
pub fn synthetic_terrain(x: f64, y: f64) -> f64 {
    200.0 + 0.12 * x + 0.04 * y + 0.3 * (x / 6.0).sin()
}

/// Four rows of `length` m along east, `spacing` m apart (centre to centre), canopy `width` m;
/// headlands of 4 m; the path enters each inter-row from its west or east end in turn.
pub fn synthetic_block(length: f64, spacing: f64, width: f64) -> SyntheticBlock {
    let rows: Vec<Vec<[f64; 2]>> = (0..4)
        .map(|i| {
            let yc = i as f64 * spacing;
            vec![
                [0.0, yc - width / 2.0],
                [length, yc - width / 2.0],
                [length, yc + width / 2.0],
                [0.0, yc + width / 2.0],
            ]
        })
        .collect();
    let lanes: Vec<f64> = (0..3).map(|i| (i as f64 + 0.5) * spacing).collect();
    let head = 3.0;
    let mut points = Vec::new();
    let mut passes = Vec::new();
    for (k, &y) in lanes.iter().enumerate() {
        let (a, b) = if k % 2 == 0 {
            (0.0, length)
        } else {
            (length, 0.0)
        };
        let out = if k % 2 == 0 { length + head } else { -head };
        let inn = if k % 2 == 0 { -head } else { length + head };
        if k == 0 {
            points.push([inn, y]);
        }
        let s = points.len();
        points.push([a, y]);
        points.push([b, y]);
        passes.push(PassSpan {
            start: s,
            end: s + 1,
        });
        points.push([out, y]);
        if k + 1 < lanes.len() {
            points.push([out, lanes[k + 1]]);
        }
    }
    SyntheticBlock {
        rows,
        path: InterRowPath {
            points,
            passes,
            bounds: MapBounds {
                min: [-15.0, -10.0],
                max: [length + 15.0, 3.0 * spacing + 10.0],
            },
        },
        home: [-8.0, 0.5 * spacing],
    }
}

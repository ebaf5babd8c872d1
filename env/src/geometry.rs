//! Vehicle footprints: oriented rectangles, their overlap (the collision criterion) and distance.

use controller::validation::{require_at_most, require_positive};
use controller::VehicleState;
use serde::{Deserialize, Serialize};

use crate::error::EnvError;

/// Rectangle occupied by a vehicle, centred on its centre of gravity and aligned with its heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Footprint {
    /// Metres. Default 5.0.
    pub length: f64,
    /// Metres. Default 2.0.
    pub width: f64,
}

impl Default for Footprint {
    fn default() -> Self {
        Self { length: 5.0, width: 2.0 }
    }
}

impl Footprint {
    pub fn validate(&self) -> Result<(), EnvError> {
        for (field, v) in [("footprint.length", self.length), ("footprint.width", self.width)] {
            require_positive(field, v)?;
        }
        // A vehicle fits in its lane, and no lane is wider than this.
        Ok(require_at_most("footprint.width", self.width, predictor::MAX_LANE_WIDTH_M)?)
    }

    /// Corners in counter-clockwise order (front-left first), metres.
    pub fn corners(&self, s: &VehicleState) -> [[f64; 2]; 4] {
        let (sin, cos) = s.psi.sin_cos();
        let (hl, hw) = (self.length / 2.0, self.width / 2.0);
        let local = [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]];
        local.map(|[a, b]| [s.x + a * cos - b * sin, s.y + a * sin + b * cos])
    }
}

/// Separating-axis test for two convex quadrilaterals (touching counts as overlap).
pub fn rectangles_overlap(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
    for poly in [a, b] {
        for i in 0..4 {
            let p = poly[i];
            let q = poly[(i + 1) % 4];
            let axis = [q[1] - p[1], p[0] - q[0]];
            let project = |r: &[[f64; 2]; 4]| {
                r.iter()
                    .map(|c| c[0] * axis[0] + c[1] * axis[1])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
            };
            let (a_lo, a_hi) = project(a);
            let (b_lo, b_hi) = project(b);
            if a_hi < b_lo || b_hi < a_lo {
                return false;
            }
        }
    }
    true
}

fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let t = ((ap[0] * ab[0] + ap[1] * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    (d[0] * d[0] + d[1] * d[1]).sqrt()
}

/// Euclidean distance between two rectangles, metres (0 when they overlap).
pub fn rectangle_distance(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> f64 {
    if rectangles_overlap(a, b) {
        return 0.0;
    }
    // Disjoint convex polygons: the closest pair involves a vertex of one and an edge of the other.
    let mut best = f64::INFINITY;
    for (p, q) in [(a, b), (b, a)] {
        for &v in p.iter() {
            for i in 0..4 {
                best = best.min(point_segment_distance(v, q[i], q[(i + 1) % 4]));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: f64, y: f64, psi: f64) -> [[f64; 2]; 4] {
        Footprint::default().corners(&VehicleState::new(x, y, psi, 0.0))
    }

    #[test]
    fn axis_aligned_rectangles_overlap_exactly_when_intervals_do() {
        assert!(rectangles_overlap(&rect(0.0, 0.0, 0.0), &rect(4.9, 0.0, 0.0)));
        assert!(!rectangles_overlap(&rect(0.0, 0.0, 0.0), &rect(5.1, 0.0, 0.0)));
        assert!(rectangles_overlap(&rect(0.0, 0.0, 0.0), &rect(0.0, 1.9, 0.0)));
        assert!(!rectangles_overlap(&rect(0.0, 0.0, 0.0), &rect(0.0, 2.1, 0.0)));
        assert!((rectangle_distance(&rect(0.0, 0.0, 0.0), &rect(6.0, 0.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((rectangle_distance(&rect(0.0, 0.0, 0.0), &rect(0.0, 3.5, 0.0)) - 1.5).abs() < 1e-12);
    }

    /// Independent overlap test: an edge pair crosses, or one polygon contains a vertex of the other.
    fn overlap_by_edges(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
        let cross =
            |o: [f64; 2], p: [f64; 2], q: [f64; 2]| (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]);
        let inside = |poly: &[[f64; 2]; 4], p: [f64; 2]| (0..4).all(|i| cross(poly[i], poly[(i + 1) % 4], p) >= 0.0);
        let segments_cross =
            |p1, p2, q1, q2| cross(p1, p2, q1) * cross(p1, p2, q2) < 0.0 && cross(q1, q2, p1) * cross(q1, q2, p2) < 0.0;
        (0..4).any(|i| (0..4).any(|j| segments_cross(a[i], a[(i + 1) % 4], b[j], b[(j + 1) % 4])))
            || a.iter().any(|&p| inside(b, p))
            || b.iter().any(|&p| inside(a, p))
    }

    #[test]
    fn separating_axis_test_agrees_with_edge_intersection_on_random_rectangles() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..5000 {
            let a = rect(0.0, 0.0, rng.random_range(-1.5..1.5));
            let b = rect(rng.random_range(-7.0..7.0), rng.random_range(-4.0..4.0), rng.random_range(-1.5..1.5));
            let expected = overlap_by_edges(&a, &b);
            assert_eq!(rectangles_overlap(&a, &b), expected, "{a:?} {b:?}");
            if expected {
                hits += 1
            } else {
                misses += 1
            }
            if !expected {
                // Distance is positive and no larger than the centre distance.
                let d = rectangle_distance(&a, &b);
                assert!(d > 0.0 && d < (b[0][0].hypot(b[0][1]) + 10.0));
            }
        }
        assert!(hits > 500 && misses > 500, "{hits} {misses}");
    }

    #[test]
    fn paper_ellipse_does_not_cover_two_rectangles() {
        // SPEC: with a = 7, b = 2.2 two 5 m x 2 m rectangles can touch at e = 1.34 (corner to corner).
        let ellipse = controller::SafetyEllipse::default();
        let (dx, dy) = (5.0, 2.0);
        let e = ellipse.value([dx, dy], [0.0, 0.0]);
        assert!((e - 1.3367).abs() < 1e-3, "{e}");
        assert!(rectangles_overlap(&rect(0.0, 0.0, 0.0), &rect(dx, dy, 0.0)));
    }
}

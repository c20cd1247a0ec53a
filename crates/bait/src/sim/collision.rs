//! Oriented-rectangle overlap by the separating axis theorem (SPEC §1).

use super::vehicle::VehicleState;

/// An oriented rectangle: centre, heading and full length/width.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedRect {
    /// Centre x (m).
    pub cx: f64,
    /// Centre y (m).
    pub cy: f64,
    /// Heading (rad).
    pub theta: f64,
    /// Full length along the heading (m).
    pub length: f64,
    /// Full width across the heading (m).
    pub width: f64,
}

impl OrientedRect {
    /// The footprint of a car.
    pub fn of_car(s: &VehicleState, length: f64, width: f64) -> Self {
        Self {
            cx: s.x,
            cy: s.y,
            theta: s.theta,
            length,
            width,
        }
    }

    fn axes(&self) -> [(f64, f64); 2] {
        let (s, c) = self.theta.sin_cos();
        [(c, s), (-s, c)]
    }

    /// Half-extent of the projection of this rectangle onto a unit axis.
    fn projected_radius(&self, axis: (f64, f64)) -> f64 {
        let [u, w] = self.axes();
        0.5 * self.length * (u.0 * axis.0 + u.1 * axis.1).abs()
            + 0.5 * self.width * (w.0 * axis.0 + w.1 * axis.1).abs()
    }

    /// Whether the two rectangles overlap (touching counts as no overlap).
    pub fn overlaps(&self, other: &OrientedRect) -> bool {
        let d = (other.cx - self.cx, other.cy - self.cy);
        self.axes().into_iter().chain(other.axes()).all(|axis| {
            let dist = (d.0 * axis.0 + d.1 * axis.1).abs();
            dist < self.projected_radius(axis) + other.projected_radius(axis)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(cx: f64, cy: f64, theta: f64) -> OrientedRect {
        OrientedRect {
            cx,
            cy,
            theta,
            length: 8.0,
            width: 4.0,
        }
    }

    #[test]
    fn aligned_cases() {
        assert!(rect(0.0, 0.0, 0.0).overlaps(&rect(7.9, 0.0, 0.0)));
        assert!(!rect(0.0, 0.0, 0.0).overlaps(&rect(8.1, 0.0, 0.0)));
        assert!(
            !rect(0.0, 0.0, 0.0).overlaps(&rect(8.0, 0.0, 0.0)),
            "touching is not overlap"
        );
        assert!(rect(0.0, 0.0, 0.0).overlaps(&rect(0.0, 3.9, 0.0)));
        assert!(!rect(0.0, 0.0, 0.0).overlaps(&rect(0.0, 4.1, 0.0)));
    }

    #[test]
    fn rotated_cases_need_the_other_axes() {
        // A car turned 90°: its long side spans y ∈ [-4, 4] around its centre.
        let turned = rect(5.9, 0.0, std::f64::consts::FRAC_PI_2);
        assert!(rect(0.0, 0.0, 0.0).overlaps(&turned));
        assert!(!rect(0.0, 0.0, 0.0).overlaps(&rect(6.1, 0.0, std::f64::consts::FRAC_PI_2)));
        // Diagonal near miss: the turned car's bounding box (half extents 4.24 m) overlaps the
        // other footprint, but its own long axis separates them (8.84 m > 4.24 m + 4 m).
        let diag = rect(7.0, 5.5, std::f64::consts::FRAC_PI_4);
        assert!(!rect(0.0, 0.0, 0.0).overlaps(&diag));
        assert!(rect(0.0, 0.0, 0.0).overlaps(&rect(6.0, 4.5, std::f64::consts::FRAC_PI_4)));
    }

    #[test]
    fn overlap_is_symmetric() {
        let a = rect(1.0, 2.0, 0.3);
        let b = rect(6.0, 4.0, -0.4);
        assert_eq!(a.overlaps(&b), b.overlaps(&a));
    }
}

//! Oriented-rectangle overlap by the separating axis theorem (SPEC §1).

use super::trig::{sin_cos_branchless, SIN_COS_LIMIT};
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

    /// Circumradius ½·√(L² + W²).
    #[inline]
    pub fn radius(&self) -> f64 {
        0.5 * (self.length * self.length + self.width * self.width).sqrt()
    }

    /// Whether the two rectangles overlap (touching counts as no overlap). The circumradius
    /// test of [`OrientedBox::overlaps`] runs before either box's axes are evaluated.
    #[inline]
    pub fn overlaps(&self, other: &OrientedRect) -> bool {
        if OrientedBox::apart(
            other.cx - self.cx,
            other.cy - self.cy,
            self.radius(),
            other.radius(),
        ) {
            return false;
        }
        OrientedBox::new(self).axes_overlap(&OrientedBox::new(other))
    }
}

/// An [`OrientedRect`] with its axes evaluated once, for repeated overlap tests against it
/// (one sine and cosine per rectangle instead of per axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    cx: f64,
    cy: f64,
    half_length: f64,
    half_width: f64,
    /// Unit axes along and across the heading.
    axes: [(f64, f64); 2],
    /// Circumradius ½·√(L² + W²).
    radius: f64,
}

impl OrientedBox {
    /// The box of a rectangle (its axes by [`sin_cos`](super::trig::sin_cos)).
    #[inline]
    pub fn new(r: &OrientedRect) -> Self {
        Self::new_lanes(&[*r])[0]
    }

    /// [`OrientedBox::new`] of L rectangles side by side, bit for bit the result one at a
    /// time: the branch-free sines and cosines and the circumradii in loops over the lanes, so
    /// they vectorise; a heading beyond [`SIN_COS_LIMIT`] (or NaN) is repaired with the
    /// library's, as [`sin_cos`](super::trig::sin_cos) does.
    #[inline(always)]
    pub fn new_lanes<const L: usize>(r: &[OrientedRect; L]) -> [Self; L] {
        let mut sin = [0.0; L];
        let mut cos = [0.0; L];
        for i in 0..L {
            (sin[i], cos[i]) = sin_cos_branchless(r[i].theta);
        }
        for i in 0..L {
            if r[i].theta.abs() < SIN_COS_LIMIT {
                continue;
            }
            (sin[i], cos[i]) = r[i].theta.sin_cos();
        }
        let radius = crate::lanes::map(r, |r| r.radius());
        crate::lanes::from_fn(|i| {
            let (s, c) = (sin[i], cos[i]);
            Self {
                cx: r[i].cx,
                cy: r[i].cy,
                half_length: 0.5 * r[i].length,
                half_width: 0.5 * r[i].width,
                axes: [(c, s), (-s, c)],
                radius: radius[i],
            }
        })
    }

    /// The box of a car's footprint.
    #[inline]
    pub fn of_car(s: &VehicleState, length: f64, width: f64) -> Self {
        Self::new(&OrientedRect::of_car(s, length, width))
    }

    /// Whether a car's footprint overlaps this box; the car's axes are evaluated only when
    /// the circumradius test does not already separate them. Same result as
    /// [`OrientedBox::overlaps`] with [`OrientedBox::of_car`].
    #[inline]
    pub fn overlaps_car(&self, car: &VehicleState, length: f64, width: f64) -> bool {
        let rect = OrientedRect::of_car(car, length, width);
        self.within_reach(rect.cx, rect.cy, rect.radius()) && self.axes_overlap(&Self::new(&rect))
    }

    /// Whether a rectangle of circumradius `radius` centred at (`x`, `y`) can overlap this
    /// box: false when the centres are farther apart than the sum of the circumradii (the
    /// early exit of [`OrientedBox::overlaps_car`], branch-free, so a loop over many cars
    /// vectorises).
    #[inline(always)]
    pub fn within_reach(&self, x: f64, y: f64, radius: f64) -> bool {
        !Self::apart(x - self.cx, y - self.cy, self.radius, radius)
    }

    /// [`OrientedBox::overlaps_car`] for a car already found [within
    /// reach](OrientedBox::within_reach): the separating axis test alone.
    #[inline]
    pub fn reached_car_overlaps(&self, car: &VehicleState, length: f64, width: f64) -> bool {
        self.axes_overlap(&Self::new(&OrientedRect::of_car(car, length, width)))
    }

    /// Half extents (along x, along y) of the axis-aligned bounding box of this rectangle.
    #[inline]
    pub fn aabb_half_extents(&self) -> (f64, f64) {
        let (c, s) = self.axes[0];
        (
            self.half_length * c.abs() + self.half_width * s.abs(),
            self.half_length * s.abs() + self.half_width * c.abs(),
        )
    }

    /// Clearance between the axis-aligned bounding boxes of the two rectangles (m): the
    /// larger of the longitudinal and lateral gaps, negative when the boxes overlap.
    #[inline]
    pub fn aabb_clearance(&self, other: &OrientedBox) -> f64 {
        let (ax, ay) = self.aabb_half_extents();
        let (bx, by) = other.aabb_half_extents();
        let dx = (self.cx - other.cx).abs() - ax - bx;
        let dy = (self.cy - other.cy).abs() - ay - by;
        dx.max(dy)
    }

    /// Centres (dx, dy) apart farther than the sum of the circumradii, with a 10⁻⁶ relative
    /// margin far above rounding: the rectangles cannot overlap.
    #[inline(always)]
    fn apart(dx: f64, dy: f64, radius_a: f64, radius_b: f64) -> bool {
        let reach = (radius_a + radius_b) * (1.0 + 1e-6);
        dx * dx + dy * dy > reach * reach
    }

    /// Half-extent of the projection of this rectangle onto a unit axis.
    #[inline]
    fn projected_radius(&self, axis: (f64, f64)) -> f64 {
        let [u, w] = self.axes;
        self.half_length * (u.0 * axis.0 + u.1 * axis.1).abs()
            + self.half_width * (w.0 * axis.0 + w.1 * axis.1).abs()
    }

    /// Whether the two rectangles overlap (touching counts as no overlap), by the separating
    /// axis theorem on the four edge normals. Centres farther apart than the sum of the
    /// circumradii (with a 10⁻⁶ relative margin, far above rounding) cannot overlap and skip
    /// the axis tests.
    #[inline]
    pub fn overlaps(&self, other: &OrientedBox) -> bool {
        !Self::apart(other.cx - self.cx, other.cy - self.cy, self.radius, other.radius)
            && self.axes_overlap(other)
    }

    /// The separating axis test proper: no edge normal of either rectangle separates them.
    #[inline]
    fn axes_overlap(&self, other: &OrientedBox) -> bool {
        let d = (other.cx - self.cx, other.cy - self.cy);
        self.axes.into_iter().chain(other.axes).all(|axis| {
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

    /// The SAT test written out directly, axes recomputed for every projection.
    fn reference_overlap(a: &OrientedRect, b: &OrientedRect) -> bool {
        let axes = |r: &OrientedRect| [(r.theta.cos(), r.theta.sin()), (-r.theta.sin(), r.theta.cos())];
        let radius = |r: &OrientedRect, ax: (f64, f64)| {
            let [u, w] = axes(r);
            0.5 * r.length * (u.0 * ax.0 + u.1 * ax.1).abs() + 0.5 * r.width * (w.0 * ax.0 + w.1 * ax.1).abs()
        };
        let d = (b.cx - a.cx, b.cy - a.cy);
        axes(a)
            .into_iter()
            .chain(axes(b))
            .all(|ax| (d.0 * ax.0 + d.1 * ax.1).abs() < radius(a, ax) + radius(b, ax))
    }

    proptest::proptest! {
        #[test]
        fn boxed_test_with_early_exit_matches_the_plain_sat(
            x in -12.0f64..12.0, y in -12.0f64..12.0, ta in -3.2f64..3.2, tb in -3.2f64..3.2,
            la in 1.0f64..9.0, wa in 0.5f64..5.0,
        ) {
            let a = OrientedRect { cx: 0.0, cy: 0.0, theta: ta, length: la, width: wa };
            let b = rect(x, y, tb);
            proptest::prop_assert_eq!(a.overlaps(&b), reference_overlap(&a, &b));
        }
    }

    #[test]
    fn overlap_is_symmetric() {
        let a = rect(1.0, 2.0, 0.3);
        let b = rect(6.0, 4.0, -0.4);
        assert_eq!(a.overlaps(&b), b.overlaps(&a));
    }
}

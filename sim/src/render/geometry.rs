//! Ray geometry for the renderer: oriented boxes (the landmark's parts, the drones) and the
//! room around them (floor, four walls, ceiling), each hit reporting where and on which face.

use nalgebra::{Rotation3, Vector3};

/// A ray `o + t d`, `d` not necessarily unit (t is then in units of |d|).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ray {
    pub o: Vector3<f64>,
    pub d: Vector3<f64>,
}

/// Where a ray met a surface.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Outward unit normal in W.
    pub normal: Vector3<f64>,
    /// The hit point in the object's own frame (box: centred, axes of the box; room: W).
    pub local: Vector3<f64>,
    /// Which face: 0..6 = −x, +x, −y, +y, −z, +z.
    pub face: u8,
}

/// A box with its own axes: `rot` maps box coordinates to W.
#[derive(Debug, Clone, Copy)]
pub(crate) struct OrientedBox {
    pub centre: Vector3<f64>,
    pub half: Vector3<f64>,
    pub rot: Rotation3<f64>,
}

impl OrientedBox {
    /// The nearest hit with t in (t_min, t_max), slab test in the box frame.
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let inv = self.rot.inverse();
        let o = inv * (ray.o - self.centre);
        let d = inv * ray.d;
        let hit = self.slab(&o, &d, &d.map(|x| 1.0 / x), t_min, t_max)?;
        Some(Hit { normal: self.rot * hit.normal, ..hit })
    }

    /// [`Self::intersect`] for a box whose axes are W's (`rot` the identity: the landmark's
    /// parts), with the ray's 1/d given: several such boxes share one ray's divisions. The
    /// same hit, bit for bit (the identity's products are exact).
    pub fn intersect_aligned(
        &self,
        ray: &Ray,
        inv_d: &Vector3<f64>,
        t_min: f64,
        t_max: f64,
    ) -> Option<Hit> {
        self.slab(&(ray.o - self.centre), &ray.d, inv_d, t_min, t_max)
    }

    /// The slab test of a ray o + t d in the box frame; the normal in that frame.
    #[inline(always)]
    fn slab(
        &self,
        o: &Vector3<f64>,
        d: &Vector3<f64>,
        inv_d: &Vector3<f64>,
        t_min: f64,
        t_max: f64,
    ) -> Option<Hit> {
        let (mut t0, mut t1) = (t_min, t_max);
        let mut face_in = 0u8;
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                if o[a].abs() > self.half[a] {
                    return None;
                }
                continue;
            }
            let mut near = (-self.half[a] - o[a]) * inv_d[a];
            let mut far = (self.half[a] - o[a]) * inv_d[a];
            // Entering through the −a face when the ray runs along +a.
            let mut face = 2 * a as u8;
            if near > far {
                std::mem::swap(&mut near, &mut far);
                face += 1;
            }
            if near > t0 {
                t0 = near;
                face_in = face;
            }
            t1 = t1.min(far);
            if t0 > t1 {
                return None;
            }
        }
        if t0 <= t_min {
            // The origin is inside the box (or the hit is behind): the camera sits in it.
            return None;
        }
        let mut n = Vector3::zeros();
        let axis = usize::from(face_in / 2);
        n[axis] = if face_in.is_multiple_of(2) { -1.0 } else { 1.0 };
        Some(Hit { t: t0, normal: n, local: o + d * t0, face: face_in })
    }

    /// The eight corners in W.
    pub fn corners(&self) -> [Vector3<f64>; 8] {
        let mut out = [Vector3::zeros(); 8];
        for (i, c) in out.iter_mut().enumerate() {
            let s = |bit: usize| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
            let local = Vector3::new(s(0) * self.half.x, s(1) * self.half.y, s(2) * self.half.z);
            *c = self.centre + self.rot * local;
        }
        out
    }
}

/// The room: an axis-aligned box seen from inside, floor at `floor_z`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Room {
    pub half_x: f64,
    pub half_y: f64,
    pub floor_z: f64,
    pub ceiling_z: f64,
}

impl Room {
    /// The far side of the room along the ray (always hit from inside; `None` for a ray
    /// starting outside or a zero direction).
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let lo = Vector3::new(-self.half_x, -self.half_y, self.floor_z);
        let hi = Vector3::new(self.half_x, self.half_y, self.ceiling_z);
        let mut best: Option<Hit> = None;
        for a in 0..3 {
            if ray.d[a].abs() < 1e-12 {
                continue;
            }
            let (bound, face, sign) = if ray.d[a] > 0.0 {
                (hi[a], 2 * a as u8 + 1, -1.0)
            } else {
                (lo[a], 2 * a as u8, 1.0)
            };
            let t = (bound - ray.o[a]) / ray.d[a];
            if t > 0.0 && best.is_none_or(|b| t < b.t) {
                let mut n = Vector3::zeros();
                n[a] = sign;
                best = Some(Hit { t, normal: n, local: ray.o + ray.d * t, face });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_hit_from_front_reports_face_and_distance() {
        let b = OrientedBox {
            centre: Vector3::new(0.0, 0.0, 0.0),
            half: Vector3::new(0.5, 0.25, 0.1),
            rot: Rotation3::identity(),
        };
        let ray = Ray { o: Vector3::new(0.0, -3.0, 0.0), d: Vector3::new(0.0, 1.0, 0.0) };
        let hit = b.intersect(&ray, 1e-9, f64::INFINITY).expect("hits");
        assert!((hit.t - 2.75).abs() < 1e-12);
        assert_eq!(hit.face, 2);
        assert!((hit.normal - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let miss = Ray { o: Vector3::new(0.6, -3.0, 0.0), d: Vector3::new(0.0, 1.0, 0.0) };
        assert!(b.intersect(&miss, 1e-9, f64::INFINITY).is_none());
    }

    #[test]
    fn rotated_box_normal_is_in_world() {
        let b = OrientedBox {
            centre: Vector3::zeros(),
            half: Vector3::new(1.0, 0.1, 0.1),
            rot: Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        };
        // Rotated 90°: the long axis now runs along W's y, so a ray along +x hits at 0.1.
        let ray = Ray { o: Vector3::new(-2.0, 0.5, 0.0), d: Vector3::new(1.0, 0.0, 0.0) };
        let hit = b.intersect(&ray, 1e-9, f64::INFINITY).expect("hits");
        assert!((hit.t - 1.9).abs() < 1e-12);
        assert!((hit.normal - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn room_floor_and_wall() {
        let room = Room { half_x: 5.0, half_y: 5.0, floor_z: -0.14, ceiling_z: 3.0 };
        let down = Ray { o: Vector3::new(0.0, 0.0, 1.0), d: Vector3::new(0.0, 0.0, -1.0) };
        let hit = room.intersect(&down).expect("floor");
        assert_eq!(hit.face, 4);
        assert!((hit.t - 1.14).abs() < 1e-12);
        let side = Ray { o: Vector3::new(0.0, 0.0, 1.0), d: Vector3::new(1.0, 0.0, 0.0) };
        assert_eq!(room.intersect(&side).expect("wall").face, 1);
    }
}

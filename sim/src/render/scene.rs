//! What the renderer draws: the room, the landmark (body and four wheels, centred on the origin
//! of W like the oracle's landmark point) and the other drones as oriented boxes, and how a hit
//! on each is lit.

use advswarm_agent::camera::PinholeCamera;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::geometry::{Hit, OrientedBox, Ray, Room};
use super::material::{self, Rgb, Style};
use super::{RenderConfig, View};

/// Length of the landmark's body along W's y, m (its width along x and height are the oracle's
/// `landmark_size`; seen from the front, as the experiments' drones see it, the width is what
/// the box shows).
pub const LANDMARK_LENGTH_M: f64 = 0.32;

/// Wheel height as a fraction of the landmark's height.
const WHEEL_FRACTION: f64 = 0.43;

/// Another drone's pose, as the renderer draws it.
#[derive(Debug, Clone, Copy)]
pub struct DronePose {
    /// Position in W, m.
    pub position: Vector3<f64>,
    /// Attitude (body→world).
    pub attitude: UnitQuaternion<f64>,
}

/// The floor rectangle a box's shadow falls in: its corners slid along the light onto the
/// floor. `None` when the sun is at or below the horizon (then nothing casts a shadow).
fn shadow_rect(b: &OrientedBox, to_sun: &Vector3<f64>, floor_z: f64) -> Option<[f64; 4]> {
    if to_sun.z <= 1e-6 {
        return None;
    }
    let mut r = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for c in b.corners() {
        let q = c - to_sun * ((c.z - floor_z).max(0.0) / to_sun.z);
        r = [r[0].min(q.x), r[1].min(q.y), r[2].max(q.x), r[3].max(q.y)];
    }
    Some(r)
}

/// Which object a pixel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ObjectId {
    Room,
    Landmark,
    Drone(usize),
}

/// One frame's geometry and look.
pub(crate) struct Scene<'a> {
    style: &'a Style,
    room: Room,
    /// Body first, then the four wheels.
    landmark: [OrientedBox; 5],
    drones: Vec<OrientedBox>,
    poses: &'a [DronePose],
    to_sun: Vector3<f64>,
    /// Each occluder (landmark body, then the drones) with the floor rectangle its shadow can
    /// fall in (x0, y0, x1, y1): only floor points inside it cast a shadow ray at it.
    shadows: Vec<(OrientedBox, [f64; 4])>,
}

impl<'a> Scene<'a> {
    pub fn new(
        cfg: &RenderConfig,
        style: &'a Style,
        landmark_size: [f64; 2],
        drone_size: [f64; 2],
        poses: &'a [DronePose],
    ) -> Self {
        let [width, height] = landmark_size;
        let floor_z = -height / 2.0;
        let wheel_h = WHEEL_FRACTION * height;
        let body_bottom = floor_z + 0.3 * height;
        let body = OrientedBox {
            centre: Vector3::new(0.0, 0.0, (body_bottom + height / 2.0) / 2.0),
            half: Vector3::new(
                width / 2.0,
                LANDMARK_LENGTH_M / 2.0,
                (height / 2.0 - body_bottom) / 2.0,
            ),
            rot: Rotation3::identity(),
        };
        let wheel = |sx: f64, sy: f64| OrientedBox {
            centre: Vector3::new(
                sx * width * 0.4,
                sy * LANDMARK_LENGTH_M * 0.3,
                floor_z + wheel_h / 2.0,
            ),
            half: Vector3::new(width * 0.09, LANDMARK_LENGTH_M * 0.2, wheel_h / 2.0),
            rot: Rotation3::identity(),
        };
        let landmark =
            [body, wheel(-1.0, -1.0), wheel(1.0, -1.0), wheel(-1.0, 1.0), wheel(1.0, 1.0)];
        let drones: Vec<OrientedBox> = poses
            .iter()
            .map(|p| OrientedBox {
                centre: p.position,
                half: Vector3::new(drone_size[0] / 2.0, drone_size[0] / 2.0, drone_size[1] / 2.0),
                rot: p.attitude.to_rotation_matrix(),
            })
            .collect();
        let room = Room {
            half_x: cfg.room_half_m[0],
            half_y: cfg.room_half_m[1],
            floor_z,
            ceiling_z: floor_z + cfg.ceiling_m,
        };
        let to_sun = style.to_sun();
        let shadows = std::iter::once(landmark[0])
            .chain(drones.iter().copied())
            .filter_map(|b| shadow_rect(&b, &to_sun, floor_z).map(|r| (b, r)))
            .collect();
        Self { style, room, landmark, drones, poses, to_sun, shadows }
    }

    /// The occluders whose shadows can fall on the floor, each with its floor rectangle, and
    /// the direction to the sun — or none, with the sun at or below the horizon (no floor
    /// point is then shadowed: [`Self::floor_in_shadow`]).
    pub fn shadow_casters(&self) -> (&[(OrientedBox, [f64; 4])], Vector3<f64>) {
        let sunlit = self.face_light(4) > self.style.ambient;
        (if sunlit { &self.shadows } else { &[] }, self.to_sun)
    }

    pub fn drones(&self) -> &[DronePose] {
        self.poses
    }

    /// The point the landmark's label is centred on: the origin of W, as for the oracle.
    pub fn landmark_centre(&self) -> Vector3<f64> {
        Vector3::zeros()
    }

    /// Each object's bounding rectangle in pixels (x0, y0, x1, y1), index 0 the landmark, 1 + j
    /// drone j; `None` when part of it is behind the camera (then every pixel tests it).
    pub fn screen_rects(&self, camera: &PinholeCamera, view: &View) -> Vec<Option<[f64; 4]>> {
        let r_cw = view.r_wc.inverse();
        let rect = |corners: &mut dyn Iterator<Item = Vector3<f64>>| {
            let mut r = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
            for p in corners {
                let p_c = r_cw * (p - view.position);
                let (x, y) = camera.project(&p_c).filter(|_| p_c.z > 1e-3)?;
                r = [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)];
            }
            // One pixel of margin for the silhouette's extra rays.
            Some([r[0] - 1.0, r[1] - 1.0, r[2] + 1.0, r[3] + 1.0])
        };
        let mut out = vec![rect(&mut self.landmark.iter().flat_map(|b| b.corners()))];
        out.extend(self.drones.iter().map(|b| rect(&mut b.corners().into_iter())));
        out
    }

    /// Each object's bounding rectangle in pixels (x0, y0, x1, y1) over the part of it in front
    /// of z_C = 1e-6 — where a ray's hit can be (the ray caster's t_min): its corners there and
    /// where its edges cross that plane, projected; one pixel of margin. Index 0 the landmark,
    /// 1 + j drone j; `None` when no part of it is in front (no pixel shows it). Unlike
    /// [`Scene::screen_rects`] it bounds an object that straddles the camera's plane too.
    pub fn visible_rects(&self, camera: &PinholeCamera, view: &View) -> Vec<Option<[f64; 4]>> {
        const NEAR: f64 = 1e-6;
        let r_cw = view.r_wc.inverse();
        let rect = |boxes: &mut dyn Iterator<Item = &OrientedBox>| {
            let mut r = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
            let mut add = |p: Vector3<f64>| {
                let (x, y) = (camera.cx + camera.fx * p.x / p.z, camera.cy + camera.fy * p.y / p.z);
                r = [r[0].min(x), r[1].min(y), r[2].max(x), r[3].max(y)];
            };
            for b in boxes {
                let c = b.corners().map(|p| r_cw * (p - view.position));
                for (i, p) in c.iter().enumerate() {
                    if p.z >= NEAR {
                        add(*p);
                    }
                    for bit in 0..3 {
                        let q = c[i | (1 << bit)];
                        if (p.z < NEAR) != (q.z < NEAR) {
                            add(p + (q - p) * ((NEAR - p.z) / (q.z - p.z)));
                        }
                    }
                }
            }
            (r[0] <= r[2]).then(|| [r[0] - 1.0, r[1] - 1.0, r[2] + 1.0, r[3] + 1.0])
        };
        let mut out = vec![rect(&mut self.landmark.iter())];
        out.extend(self.drones.iter().map(|b| rect(&mut std::iter::once(b))));
        out
    }

    /// The nearest surface along the ray; `consider(i)` says whether object i (0 = landmark,
    /// 1 + j = drone j) can be hit at all (its screen rectangle holds the pixel).
    pub fn trace(&self, ray: &Ray, consider: impl Fn(usize) -> bool) -> (Option<Hit>, ObjectId) {
        let mut best = self.room.intersect(ray);
        let mut id = ObjectId::Room;
        let mut t_max = best.map_or(f64::INFINITY, |h| h.t);
        if consider(0) {
            // The landmark's parts are axis-aligned: one 1/d for all five.
            let inv_d = ray.d.map(|x| 1.0 / x);
            for (part, b) in self.landmark.iter().enumerate() {
                if let Some(mut h) = b.intersect_aligned(ray, &inv_d, 1e-6, t_max) {
                    t_max = h.t;
                    // Wheels are told apart from the body by a face code above 5.
                    if part > 0 {
                        h.face += 6;
                    }
                    best = Some(h);
                    id = ObjectId::Landmark;
                }
            }
        }
        for (j, b) in self.drones.iter().enumerate() {
            if consider(j + 1)
                && let Some(h) = b.intersect(ray, 1e-6, t_max)
            {
                t_max = h.t;
                best = Some(h);
                id = ObjectId::Drone(j);
            }
        }
        (best, id)
    }

    /// Whether the sun is blocked above a floor point (the landmark's body or a drone).
    fn in_shadow(&self, p: &Vector3<f64>) -> bool {
        let ray = Ray { o: *p + Vector3::new(0.0, 0.0, 1e-6), d: self.to_sun };
        self.shadows.iter().any(|(b, r)| {
            p.x >= r[0]
                && p.x <= r[2]
                && p.y >= r[1]
                && p.y <= r[3]
                && b.intersect(&ray, 1e-6, f64::INFINITY).is_some()
        })
    }

    /// The room's box: lower and upper corners in W (floor, walls, ceiling).
    pub fn room_bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        let r = &self.room;
        (
            Vector3::new(-r.half_x, -r.half_y, r.floor_z),
            Vector3::new(r.half_x, r.half_y, r.ceiling_z),
        )
    }

    /// Where a ray from inside the room leaves it ([`Room::intersect`]: `local` is the W point).
    pub fn room_exit(&self, ray: &Ray) -> Option<Hit> {
        self.room.intersect(ray)
    }

    /// The smooth parts of the room's texture at W point `p` on face `face` (0..6 = −x, +x,
    /// −y, +y walls, floor, ceiling): the floor's grain factor, or a wall's mottling and panel
    /// noise ([`material::wall_fields`]); zeros on the ceiling.
    pub fn room_fields(&self, p: &Vector3<f64>, face: u8) -> [f64; 2] {
        match face {
            4 => [material::floor_grain(self.style, p.x, p.y), 0.0],
            5 => [0.0; 2],
            _ => material::wall_fields(self.style, p, face),
        }
    }

    /// What [`Scene::lit`] gives a room hit at W point `p` on face `face`, seen from inside
    /// (face 2a's normal is +e_a, 2a + 1's −e_a), with the texture's smooth parts given
    /// ([`Scene::room_fields`], exact or interpolated): for engines that find the face without a
    /// [`Hit`].
    #[inline(always)]
    pub fn room_colour(&self, p: &Vector3<f64>, face: u8, fields: [f64; 2]) -> Rgb {
        let s = self.style;
        let albedo = match face {
            4 => material::floor_albedo_with(s, p.x, p.y, fields[0]),
            5 => material::ceiling(),
            _ => material::wall_with(s, p, fields[0], fields[1]),
        };
        let light = self.face_light(face);
        if face == 4 && self.floor_in_shadow(p) {
            albedo * self.shadow_light()
        } else {
            albedo * light
        }
    }

    /// The light on a room face seen from inside, unshadowed: ambient + sun · max(0, n·l).
    pub fn face_light(&self, face: u8) -> f64 {
        let a = usize::from(face / 2);
        let facing = if face.is_multiple_of(2) { self.to_sun[a] } else { -self.to_sun[a] };
        self.style.ambient + self.style.sun * facing.max(0.0)
    }

    /// The light on the floor in an occluder's shadow (ambient only).
    pub fn shadow_light(&self) -> f64 {
        self.style.ambient
    }

    /// Whether the sun is blocked above floor point `p` (with the sun above the horizon).
    pub fn floor_in_shadow(&self, p: &Vector3<f64>) -> bool {
        self.face_light(4) > self.style.ambient && self.in_shadow(p)
    }

    /// Lambertian shading of a hit: albedo × (ambient + sun · max(0, n·l) · unshadowed).
    pub fn lit(&self, hit: &Hit, id: ObjectId) -> Rgb {
        let s = self.style;
        let albedo = match id {
            // A room hit's local point is its W point: the room's look is said once.
            ObjectId::Room => {
                let fields = self.room_fields(&hit.local, hit.face);
                return self.room_colour(&hit.local, hit.face, fields);
            }
            ObjectId::Landmark if hit.face >= 6 => material::wheel(s, &hit.local),
            ObjectId::Landmark => material::body(s, &hit.local, &self.landmark[0].half, hit.face),
            ObjectId::Drone(j) => material::drone(&hit.local, &self.drones[j].half),
        };
        // Objects cast shadows on the floor only, so an object's face is lit or turned away.
        let facing = hit.normal.dot(&self.to_sun).max(0.0);
        albedo * (s.ambient + s.sun * facing)
    }
}

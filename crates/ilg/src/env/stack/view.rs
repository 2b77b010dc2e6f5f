//! Outwardview's occlusion test: is any pixel of a cube in the outward camera's image? Rays
//! are cast from the camera through the centre of every pixel of the cube's projected box, as
//! a segmentation render samples them; the cube is visible if some ray's first hit is one of
//! its geoms. The geoms tested are those robosuite's offscreen renderer draws (groups 1 and
//! 2: collision meshes hidden), static ones included.

use super::mj::Data;

/// Image size the test samples (the paper's 84 × 84 camera observations).
pub const SIZE: usize = 84;
/// The geom groups robosuite's offscreen renderer draws: visual (1) and 2; collision
/// meshes (group 0) hidden.
const GROUPS: [u8; 6] = [0, 1, 1, 0, 0, 0];

/// Buffers a test reuses: ray directions, first hits, distances.
#[derive(Debug, Clone, Default)]
pub struct Rays {
    dirs: Vec<f64>,
    hits: Vec<i32>,
    dist: Vec<f64>,
}

/// The camera and image the test uses.
#[derive(Debug, Clone)]
pub struct Camera {
    /// Camera id in the model.
    pub id: usize,
    /// Focal length in pixels.
    pub focal: f64,
    /// The body whose geoms hold the camera (a render culls their back faces, so the camera
    /// does not see them; a ray would hit them from inside).
    pub inside: Option<usize>,
}

/// Why the camera cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("the outward camera sits inside geoms of {0} bodies; the occlusion test can skip one")]
pub struct CameraError(pub usize);

impl Camera {
    /// A square `SIZE` image of camera `id` with vertical field of view `fovy` degrees, in the
    /// scene `d` (positions computed). The camera is static, so the geoms around it are found
    /// once, by their bounding boxes.
    pub fn new(d: &Data, id: usize, fovy: f64) -> Result<Self, CameraError> {
        let m = d.model();
        let p = d.cam_xpos(id);
        let mut bodies: Vec<usize> = Vec::new();
        for g in 0..m.ngeom() {
            if m.geom_group()[g] > 2 {
                continue;
            }
            let (gp, gm, b) = (d.geom_xpos(g), d.geom_xmat(g), m.geom_aabb(g));
            let rel = [p[0] - gp[0], p[1] - gp[1], p[2] - gp[2]];
            let inside = (0..3).all(|k| {
                let local = gm[k] * rel[0] + gm[3 + k] * rel[1] + gm[6 + k] * rel[2];
                (local - b[k]).abs() <= b[3 + k]
            });
            let body = m.geom_body()[g] as usize;
            if inside && !bodies.contains(&body) {
                bodies.push(body);
            }
        }
        if bodies.len() > 1 {
            return Err(CameraError(bodies.len()));
        }
        Ok(Camera {
            id,
            focal: 0.5 * SIZE as f64 / (fovy.to_radians() / 2.0).tan(),
            inside: bodies.first().copied(),
        })
    }

    /// Does the camera see any pixel of the box geom `geom` (half-sizes `half`), owned by
    /// `body`? `rays` holds reused buffers.
    pub fn sees(
        &self,
        d: &mut Data,
        geom: usize,
        half: [f64; 3],
        body: usize,
        rays: &mut Rays,
    ) -> bool {
        let Rays { dirs, hits, dist } = rays;
        let (cp, cm) = (d.cam_xpos(self.id), d.cam_xmat(self.id));
        let (gp, gm) = (d.geom_xpos(geom), d.geom_xmat(geom));
        // The image box of the geom's 8 corners.
        let (mut u0, mut u1, mut v0, mut v1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let c = SIZE as f64 / 2.0;
        for k in 0..8 {
            let s = [
                if k & 1 == 0 { -half[0] } else { half[0] },
                if k & 2 == 0 { -half[1] } else { half[1] },
                if k & 4 == 0 { -half[2] } else { half[2] },
            ];
            let mut rel = [0.0; 3];
            for i in 0..3 {
                rel[i] =
                    gp[i] + gm[3 * i] * s[0] + gm[3 * i + 1] * s[1] + gm[3 * i + 2] * s[2] - cp[i];
            }
            // Camera frame: columns of cam_xmat are its axes; it looks along −z.
            let x = cm[0] * rel[0] + cm[3] * rel[1] + cm[6] * rel[2];
            let y = cm[1] * rel[0] + cm[4] * rel[1] + cm[7] * rel[2];
            let z = cm[2] * rel[0] + cm[5] * rel[1] + cm[8] * rel[2];
            if z >= -1e-9 {
                // A corner at or behind the camera plane: the box may cover the whole image.
                (u0, u1, v0, v1) = (0.0, SIZE as f64, 0.0, SIZE as f64);
                break;
            }
            let (u, v) = (c + self.focal * x / -z, c - self.focal * y / -z);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
        // Pixels whose centre (i + ½) lies inside the box.
        let range = |lo: f64, hi: f64| {
            let first = (lo - 0.5).ceil().max(0.0) as usize;
            let last = ((hi - 0.5).floor()).min(SIZE as f64 - 1.0);
            if last < 0.0 || (first as f64) > last {
                None
            } else {
                Some((first, last as usize))
            }
        };
        let (Some((i0, i1)), Some((j0, j1))) = (range(u0, u1), range(v0, v1)) else {
            return false;
        };
        // The pixel nearest the box's centre first: a visible cube is usually seen there,
        // and one ray decides it; only if it misses are the others cast.
        let (ci, cj) = ((i0 + i1) / 2, (j0 + j1) / 2);
        let model = d.model().clone();
        let owner = model.geom_body();
        let seen = |hits: &[i32]| {
            hits.iter()
                .any(|&g| g >= 0 && owner[g as usize] as usize == body)
        };
        dirs.clear();
        self.push_ray(dirs, ci, cj, &cm, c);
        d.rays(cp, dirs, &GROUPS, self.inside, hits, dist);
        if seen(hits) {
            return true;
        }
        dirs.clear();
        for j in j0..=j1 {
            for i in i0..=i1 {
                if (i, j) != (ci, cj) {
                    self.push_ray(dirs, i, j, &cm, c);
                }
            }
        }
        d.rays(cp, dirs, &GROUPS, self.inside, hits, dist);
        seen(hits)
    }

    /// The world direction of the ray through the centre of pixel (i, j).
    fn push_ray(&self, dirs: &mut Vec<f64>, i: usize, j: usize, cm: &[f64; 9], c: f64) {
        let x = (i as f64 + 0.5 - c) / self.focal;
        let y = (c - (j as f64 + 0.5)) / self.focal;
        for r in 0..3 {
            dirs.push(cm[3 * r] * x + cm[3 * r + 1] * y - cm[3 * r + 2]);
        }
    }
}

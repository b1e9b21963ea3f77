//! Crystallographic view directions ([`View`]), projections and the [`Camera`] that frames
//! a scene.

use super::error::RenderError;
use glam::{DMat4, DVec4};

use super::geom::{frac_to_cart, normalize, v};

type V3 = [f64; 3];
/// A 4×4 matrix, column-major as WGSL's `mat4x4<f32>` (m[column][row]).
type M4 = [[f64; 4]; 4];

/// A direction of view \[uvw\] in the basis of a cell's vectors a, b, c: the camera sits on
/// the side `u·a + v·b + w·c` points to and looks back along it. "001" looks down the c axis
/// with b up, as a crystallographer draws it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The indices u, v, w (not necessarily integers).
    pub uvw: [f64; 3],
}

impl View {
    /// Parses "111", "001", "1-10", "-110" (one digit per index, each with an optional
    /// minus), "1 -1 0", "-1,1,0" or "[1 1 0]" (any numbers, separated by spaces or commas).
    ///
    /// # Errors
    /// [`RenderError::View`] naming the text and what a valid direction looks like.
    pub fn parse(text: &str) -> Result<View, RenderError> {
        let fail = |why: &str| RenderError::View {
            text: text.to_string(),
            why: why.to_string(),
        };
        let t = text.trim();
        let t = t
            .strip_prefix('[')
            .and_then(|s| s.strip_suffix(']'))
            .unwrap_or(t)
            .trim();
        let numbers: Vec<f64> = if t.contains(|c: char| c.is_whitespace() || c == ',') {
            t.split(|c: char| c.is_whitespace() || c == ',')
                .filter(|s| !s.is_empty())
                .map(|s| s.parse::<f64>().map_err(|_| fail(&format!("`{s}` is not a number"))))
                .collect::<Result<_, _>>()?
        } else {
            let mut out = Vec::new();
            let mut negative = false;
            for c in t.chars() {
                match c {
                    '-' if !negative => negative = true,
                    '0'..='9' => {
                        let d = c.to_digit(10).unwrap_or(0) as f64;
                        out.push(if negative { -d } else { d });
                        negative = false;
                    }
                    _ => return Err(fail(&format!("unexpected `{c}`"))),
                }
            }
            if negative {
                return Err(fail("a minus sign must come before a digit"));
            }
            out
        };
        let uvw: [f64; 3] = numbers
            .try_into()
            .map_err(|v: Vec<f64>| fail(&format!("it has {} indices, a direction has 3", v.len())))?;
        if uvw.iter().any(|x| !x.is_finite()) {
            return Err(fail("the indices must be finite numbers"));
        }
        if uvw == [0.0; 3] {
            return Err(fail("the direction [0 0 0] has no length"));
        }
        Ok(View { uvw })
    }

    /// The unit vector from the scene towards the camera, in Cartesian coordinates.
    pub fn towards_camera(&self, cell: &[V3; 3]) -> Option<V3> {
        normalize(frac_to_cart(cell, self.uvw)).map(|u| u.to_array())
    }

    /// The up direction for this view: the c axis as seen from the camera, or b when looking
    /// along c.
    pub fn up(&self, cell: &[V3; 3]) -> V3 {
        let back = v(self.towards_camera(cell).unwrap_or([0.0, 0.0, 1.0]));
        for axis in [cell[2], cell[1], cell[0]] {
            let Some(a) = normalize(v(axis)) else { continue };
            if let Some(u) = normalize(a - back * a.dot(back)) {
                if a.dot(back).abs() < 0.999 {
                    return u.to_array();
                }
            }
        }
        [0.0, 1.0, 0.0]
    }
}

impl std::str::FromStr for View {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        View::parse(s)
    }
}

impl std::fmt::Display for View {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [u, v, w] = self.uvw;
        write!(f, "[{u} {v} {w}]")
    }
}

/// How the camera projects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Parallel projection: lattice rows stay parallel, as in crystallography figures.
    Orthographic,
    /// Perspective with this vertical field of view, degrees.
    Perspective {
        /// Vertical field of view, degrees (0, 180).
        fov_y: f64,
    },
}

/// A camera: where it is, where it looks, how it projects, and the depth range it covers.
///
/// View space is right-handed with x right, y up and the camera looking down −z; depth in
/// [0, 1] grows away from the camera (WebGPU's convention).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The projection.
    pub projection: Projection,
    /// Position of the eye (perspective) or of the centre of the near plane (orthographic).
    pub eye: V3,
    /// Unit direction the camera looks along.
    pub forward: V3,
    /// Unit up direction, perpendicular to `forward`.
    pub up: V3,
    /// Orthographic only: half the height of the view, scene units.
    pub ortho_half_height: f64,
    /// Distance to the near plane along `forward`.
    pub near: f64,
    /// Distance to the far plane along `forward`.
    pub far: f64,
    /// The distances along `forward` that the framed scene spans (nearest, farthest): where
    /// depth fog starts and ends.
    pub scene_range: [f64; 2],
}

impl Camera {
    /// The camera that looks along `forward` with `up` (made perpendicular) and sees every
    /// one of `points`, each grown to a sphere of radius `pad`, with `margin` (a fraction of
    /// the image, e.g. 0.04) to spare on the tighter side, in an image of `aspect` = width /
    /// height. The scene is centred in the image.
    ///
    /// # Errors
    /// [`RenderError::EmptyScene`] without points, [`RenderError::Camera`] for a zero or
    /// non-finite direction, an `up` along `forward`, or a field of view outside (0°, 180°).
    pub fn frame(
        points: &[V3],
        pad: f64,
        forward: V3,
        up: V3,
        projection: Projection,
        aspect: f64,
        margin: f64,
    ) -> Result<Camera, RenderError> {
        if points.is_empty() {
            return Err(RenderError::EmptyScene);
        }
        let bad = |why: &str| RenderError::Camera(why.to_string());
        let forward = normalize(v(forward)).ok_or_else(|| bad("the view direction has no length"))?;
        let up = normalize(v(up) - forward * v(up).dot(forward))
            .ok_or_else(|| bad("the up direction is parallel to the view direction"))?;
        let right = forward.cross(up);
        let pad = pad.max(0.0);
        let shrink = 1.0 / (1.0 + 2.0 * margin.max(0.0));
        // Scene coordinates in the camera's frame: x right, y up, z forward.
        let local: Vec<V3> = points
            .iter()
            .map(|&p| [v(p).dot(right), v(p).dot(up), v(p).dot(forward)])
            .collect();
        let zmin = local.iter().map(|p| p[2]).fold(f64::INFINITY, f64::min) - pad;
        let zmax = local.iter().map(|p| p[2]).fold(f64::NEG_INFINITY, f64::max) + pad;
        let depth = (zmax - zmin).max(1e-6);
        let (eye_local, half_height) = match projection {
            Projection::Orthographic => {
                let span = |a: usize| {
                    let lo = local.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - pad;
                    let hi = local.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + pad;
                    ((lo + hi) / 2.0, (hi - lo) / 2.0)
                };
                let ((cx, hx), (cy, hy)) = (span(0), span(1));
                let half = (hy.max(hx / aspect) / shrink).max(1e-6);
                // The near plane sits a little in front of the scene.
                ([cx, cy, zmin - 0.05 * depth - 1e-3], half)
            }
            Projection::Perspective { fov_y } => {
                if !(fov_y > 0.0 && fov_y < 180.0) {
                    return Err(bad(&format!("the field of view {fov_y}° must lie between 0° and 180°")));
                }
                let ty = (fov_y.to_radians() / 2.0).tan() * shrink;
                let tx = ty * aspect;
                // For each side, a sphere at (x, z) is inside when x − ex + pad·√(1+t²) ≤
                // t·(z − ez); the eye that allows the largest ez on both sides of an axis sits
                // midway, which also centres the scene.
                let fit = |a: usize, t: f64| {
                    let p = pad * (1.0 + t * t).sqrt();
                    let lo = local
                        .iter()
                        .map(|q| q[2] - (q[a] + p) / t)
                        .fold(f64::INFINITY, f64::min);
                    let hi = local
                        .iter()
                        .map(|q| q[2] + (q[a] - p) / t)
                        .fold(f64::INFINITY, f64::min);
                    (t * (hi - lo) / 2.0, (lo + hi) / 2.0)
                };
                let ((ex, ezx), (ey, ezy)) = (fit(0, tx), fit(1, ty));
                ([ex, ey, ezx.min(ezy)], 0.0)
            }
        };
        let to_world = |l: V3| right * l[0] + up * l[1] + forward * l[2];
        let eye = to_world(eye_local).to_array();
        let nearest = zmin - eye_local[2];
        let farthest = zmax - eye_local[2];
        // Perspective: sphere impostors are drawn on planes in front of their spheres, so keep
        // the near plane well before the scene; depth precision is ample at this ratio.
        let near = match projection {
            Projection::Orthographic => 0.5 * nearest,
            Projection::Perspective { .. } => (0.5 * nearest).max(1e-4 * farthest),
        };
        let camera = Camera {
            projection,
            eye,
            forward: forward.to_array(),
            up: up.to_array(),
            ortho_half_height: half_height,
            near,
            far: farthest * 1.01 + 1e-3,
            scene_range: [nearest, farthest],
        };
        if !(camera.eye.iter().all(|x| x.is_finite()) && camera.near > 0.0 && camera.far > camera.near) {
            return Err(bad("the scene's extent is not finite"));
        }
        Ok(camera)
    }

    /// The distances the scene spans along the view, as [`scene_range`](Self::scene_range).
    pub fn scene_depths(&self) -> (f64, f64) {
        (self.scene_range[0], self.scene_range[1])
    }

    /// The unit right direction, `forward × up`.
    pub fn right(&self) -> V3 {
        v(self.forward).cross(v(self.up)).to_array()
    }

    /// `p` in view space (x right, y up, −z forward).
    pub fn to_view(&self, p: V3) -> V3 {
        let d = v(p) - v(self.eye);
        [d.dot(v(self.right())), d.dot(v(self.up)), -d.dot(v(self.forward))]
    }

    /// The world → view matrix for positions given relative to `origin` (the renderer sends
    /// positions relative to the scene's centre, where f32 is most precise).
    pub fn view_matrix(&self, origin: V3) -> M4 {
        let r = v(self.right());
        let (u, f) = (v(self.up), v(self.forward));
        let e = v(self.eye) - v(origin);
        DMat4::from_cols(
            DVec4::new(r.x, u.x, -f.x, 0.0),
            DVec4::new(r.y, u.y, -f.y, 0.0),
            DVec4::new(r.z, u.z, -f.z, 0.0),
            DVec4::new(-r.dot(e), -u.dot(e), f.dot(e), 1.0),
        )
        .to_cols_array_2d()
    }

    /// Half-extents of the view at unit distance (perspective) or at any distance
    /// (orthographic), for an image of `aspect` = width / height.
    pub fn half_extent(&self, aspect: f64) -> [f64; 2] {
        let hy = match self.projection {
            Projection::Orthographic => self.ortho_half_height,
            Projection::Perspective { fov_y } => (fov_y.to_radians() / 2.0).tan(),
        };
        [hy * aspect, hy]
    }

    /// Whether the projection is a perspective one.
    pub fn is_perspective(&self) -> bool {
        matches!(self.projection, Projection::Perspective { .. })
    }

    /// The view → clip matrix.
    pub fn projection_matrix(&self, aspect: f64) -> M4 {
        let [hx, hy] = self.half_extent(aspect);
        let (n, f) = (self.near, self.far);
        if self.is_perspective() {
            [
                [1.0 / hx, 0.0, 0.0, 0.0],
                [0.0, 1.0 / hy, 0.0, 0.0],
                [0.0, 0.0, f / (n - f), -1.0],
                [0.0, 0.0, n * f / (n - f), 0.0],
            ]
        } else {
            [
                [1.0 / hx, 0.0, 0.0, 0.0],
                [0.0, 1.0 / hy, 0.0, 0.0],
                [0.0, 0.0, -1.0 / (f - n), 0.0],
                [0.0, 0.0, -n / (f - n), 1.0],
            ]
        }
    }

    /// Depth in [0, 1] of a view-space point at distance `d` along the view direction.
    pub fn depth(&self, d: f64) -> f64 {
        let (n, f) = (self.near, self.far);
        if self.is_perspective() {
            f * (d - n) / (d * (f - n))
        } else {
            (d - n) / (f - n)
        }
    }

    /// `p` projected: normalised device x and y in [−1, 1] when in view (y up), and depth.
    pub fn project(&self, p: V3, aspect: f64) -> V3 {
        let v = self.to_view(p);
        let [hx, hy] = self.half_extent(aspect);
        let d = -v[2];
        if self.is_perspective() {
            [v[0] / (hx * d), v[1] / (hy * d), self.depth(d)]
        } else {
            [v[0] / hx, v[1] / hy, self.depth(d)]
        }
    }

    /// The view-space ray (origin, unit direction) through normalised device coordinates
    /// `ndc`, as the impostor shaders compute it.
    pub fn view_ray(&self, ndc: [f64; 2], aspect: f64) -> (V3, V3) {
        let [hx, hy] = self.half_extent(aspect);
        if self.is_perspective() {
            let d = [ndc[0] * hx, ndc[1] * hy, -1.0];
            ([0.0; 3], normalize(v(d)).map_or([0.0, 0.0, -1.0], |u| u.to_array()))
        } else {
            ([ndc[0] * hx, ndc[1] * hy, 0.0], [0.0, 0.0, -1.0])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_parse_in_every_style() {
        for (text, uvw) in [
            ("111", [1.0, 1.0, 1.0]),
            ("001", [0.0, 0.0, 1.0]),
            ("1-10", [1.0, -1.0, 0.0]),
            ("-110", [-1.0, 1.0, 0.0]),
            ("-1 1 0", [-1.0, 1.0, 0.0]),
            ("[1, 1, 0]", [1.0, 1.0, 0.0]),
            (" 4 3 2.5 ", [4.0, 3.0, 2.5]),
        ] {
            assert_eq!(View::parse(text).unwrap().uvw, uvw, "{text}");
        }
        for bad in ["", "11", "1111", "000", "1 x 0", "1--10", "11-", "1 1 inf"] {
            let e = View::parse(bad).unwrap_err().to_string();
            assert!(e.contains(&format!("`{bad}`")) && e.contains("111"), "{bad}: {e}");
        }
    }

    #[test]
    fn looking_down_c_has_a_right_and_b_up() {
        let cell = [[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 4.0]];
        let view = View::parse("001").unwrap();
        let back = view.towards_camera(&cell).unwrap();
        let up = view.up(&cell);
        assert_eq!((back, up), ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0]));
        let cam = Camera::frame(
            &[[0.0; 3], [2.0, 3.0, 4.0]],
            0.0,
            back.map(|x| -x),
            up,
            Projection::Orthographic,
            1.0,
            0.0,
        )
        .unwrap();
        assert!((cam.right()[0] - 1.0).abs() < 1e-12);
        assert!((cam.ortho_half_height - 1.5).abs() < 1e-9, "{}", cam.ortho_half_height);
    }

    #[test]
    fn framing_keeps_every_point_inside_and_is_tight() {
        let pts: Vec<V3> = (0..8)
            .map(|i| [(i & 1) as f64 * 10.0, (i >> 1 & 1) as f64 * 7.0, (i >> 2) as f64 * 3.0])
            .collect();
        for projection in [Projection::Orthographic, Projection::Perspective { fov_y: 30.0 }] {
            for dir in [[1.0, 2.0, 3.0], [-1.0, 0.3, 0.0], [0.0, 0.0, -1.0]] {
                let up = if dir[0] == 0.0 {
                    [0.0, 1.0, 0.0]
                } else {
                    [0.0, 0.0, 1.0]
                };
                let cam = Camera::frame(&pts, 0.5, dir, up, projection, 16.0 / 9.0, 0.0).unwrap();
                let mut extreme: f64 = 0.0;
                for p in &pts {
                    let q = cam.project(*p, 16.0 / 9.0);
                    assert!(q[0].abs() <= 1.0 && q[1].abs() <= 1.0, "{projection:?} {dir:?}: {q:?}");
                    assert!(q[2] > 0.0 && q[2] < 1.0, "depth {q:?}");
                    extreme = extreme.max(q[0].abs()).max(q[1].abs());
                }
                assert!(extreme > 0.8, "{projection:?} {dir:?}: the scene fills only {extreme}");
            }
        }
    }

    #[test]
    fn rays_and_depth_agree_with_the_matrices() {
        let pts = [[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]];
        for projection in [Projection::Orthographic, Projection::Perspective { fov_y: 40.0 }] {
            let cam = Camera::frame(&pts, 0.0, [-1.0, -0.5, -0.2], [0.0, 0.0, 1.0], projection, 1.5, 0.05).unwrap();
            let p = [1.0, 2.0, 3.0];
            let m = DMat4::from_cols_array_2d(&cam.projection_matrix(1.5))
                * DMat4::from_cols_array_2d(&cam.view_matrix([0.0; 3]));
            let clip = m * DVec4::new(p[0], p[1], p[2], 1.0);
            let ndc = [clip[0] / clip[3], clip[1] / clip[3], clip[2] / clip[3]];
            let q = cam.project(p, 1.5);
            for a in 0..3 {
                assert!((ndc[a] - q[a]).abs() < 1e-9, "{projection:?} {ndc:?} {q:?}");
            }
            let (o, d) = cam.view_ray([q[0], q[1]], 1.5);
            let v = cam.to_view(p);
            let t = (v[2] - o[2]) / d[2];
            for a in 0..3 {
                assert!((o[a] + t * d[a] - v[a]).abs() < 1e-9);
            }
        }
    }
}

//! A camera with VTK's conventions (vtkCamera, vtkRenderer::ResetCamera), and the primary rays.
//!
//! The view direction is `focal_point - position`; `view_up` is orthogonalised against it when rays
//! are made. `view_angle_deg` is the full *vertical* field of view (VTK's default,
//! `UseHorizontalViewAngle` off). Pixel `(x, y)` counts from the top-left corner of the image and
//! its ray goes through the pixel centre, `ndc = ((x + 0.5) / W · 2 - 1, 1 - (y + 0.5) / H · 2)`.

use crate::error::{Error, Result};
use crate::math::{self, Vec3};

#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub focal_point: Vec3,
    pub view_up: Vec3,
    /// Vertical field of view, degrees (perspective only).
    pub view_angle_deg: f64,
    pub parallel_projection: bool,
    /// Half the height of the view in world units (parallel projection only).
    pub parallel_scale: f64,
}

impl Default for Camera {
    /// vtkCamera's defaults: at (0, 0, 1) looking at the origin, +y up, 30 degrees.
    fn default() -> Self {
        Camera {
            position: [0.0, 0.0, 1.0],
            focal_point: [0.0; 3],
            view_up: [0.0, 1.0, 0.0],
            view_angle_deg: 30.0,
            parallel_projection: false,
            parallel_scale: 1.0,
        }
    }
}

/// The camera frame used to make rays: unit `right`, `up` and view direction `forward`.
#[derive(Clone, Copy, Debug)]
pub struct CameraFrame {
    pub position: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub forward: Vec3,
}

impl Camera {
    pub fn validate(&self) -> Result<()> {
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        if !(finite(&self.position) && finite(&self.focal_point) && finite(&self.view_up)) {
            return Err(Error::Camera(format!(
                "position {:?}, focal point {:?} and view up {:?} must be finite",
                self.position, self.focal_point, self.view_up
            )));
        }
        if !(self.view_angle_deg.is_finite() && self.view_angle_deg > 0.0 && self.view_angle_deg < 180.0) {
            return Err(Error::Camera(format!("view angle {} must lie in (0, 180) degrees", self.view_angle_deg)));
        }
        if !(self.parallel_scale.is_finite() && self.parallel_scale > 0.0) {
            return Err(Error::Camera(format!("parallel scale {} must be finite and > 0", self.parallel_scale)));
        }
        self.frame().map(|_| ())
    }

    /// Distance from the position to the focal point.
    pub fn distance(&self) -> f64 {
        math::norm(math::sub(self.focal_point, self.position))
    }

    /// Unit direction of projection (position → focal point).
    pub fn direction_of_projection(&self) -> Result<Vec3> {
        math::normalize(math::sub(self.focal_point, self.position)).ok_or_else(|| {
            Error::Camera(format!("position {:?} is at the focal point; the camera has no view direction", self.position))
        })
    }

    /// The orthonormal frame (rows of VTK's view matrix).
    pub fn frame(&self) -> Result<CameraFrame> {
        let forward = self.direction_of_projection()?;
        let right = math::normalize(math::cross(forward, self.view_up))
            .ok_or_else(|| Error::Camera(format!("view up {:?} is parallel to the view direction {forward:?}", self.view_up)))?;
        let up = math::cross(right, forward);
        Ok(CameraFrame { position: self.position, right, up, forward })
    }

    /// vtkRenderer::ResetCamera(bounds): look at the centre of `bounds` along the current view
    /// direction, from far enough that the bounding sphere fits the view. `aspect` = width / height.
    pub fn reset(&mut self, bounds: [f64; 6], aspect: f64) -> Result<()> {
        let vpn = math::scale(self.direction_of_projection()?, -1.0);
        self.view_angle_deg = 30.0;
        let center = [(bounds[0] + bounds[1]) / 2.0, (bounds[2] + bounds[3]) / 2.0, (bounds[4] + bounds[5]) / 2.0];
        let diag = [bounds[1] - bounds[0], bounds[3] - bounds[2], bounds[5] - bounds[4]];
        let mut radius = 0.5 * math::norm(diag);
        if radius == 0.0 {
            radius = 1.0;
        }
        let half_angle = if aspect >= 1.0 {
            self.view_angle_deg.to_radians() / 2.0
        } else {
            ((self.view_angle_deg.to_radians() / 2.0).tan() * aspect).atan()
        };
        let distance = radius / half_angle.sin();
        if math::dot(self.view_up, vpn).abs() > 0.999 * math::norm(self.view_up) {
            let u = self.view_up;
            self.view_up = [-u[2], u[0], u[1]];
        }
        self.focal_point = center;
        self.position = math::add(center, math::scale(vpn, distance));
        self.parallel_scale = if aspect >= 1.0 { radius } else { radius / aspect };
        Ok(())
    }

    /// Rotates the position about the view up vector through the focal point (vtkCamera::Azimuth).
    pub fn azimuth(&mut self, angle_deg: f64) -> Result<()> {
        let axis = math::normalize(self.view_up).ok_or_else(|| Error::Camera("view up is zero".into()))?;
        let rel = math::sub(self.position, self.focal_point);
        self.position = math::add(self.focal_point, math::rotate(rel, axis, angle_deg));
        Ok(())
    }

    /// Rotates the position about the camera's left axis through the focal point
    /// (vtkCamera::Elevation). Like VTK, the view up is left as it is; see
    /// [`Camera::elevation_orthogonal`] for the usual Elevation + OrthogonalizeViewUp pair.
    pub fn elevation(&mut self, angle_deg: f64) -> Result<()> {
        let f = self.frame()?;
        let rel = math::sub(self.position, self.focal_point);
        self.position = math::add(self.focal_point, math::rotate(rel, math::scale(f.right, -1.0), angle_deg));
        Ok(())
    }

    /// Elevation followed by OrthogonalizeViewUp, done as one rotation of both the position and
    /// the view up, so that it stays defined at ±90 degrees (where VTK's pair degenerates).
    pub fn elevation_orthogonal(&mut self, angle_deg: f64) -> Result<()> {
        let f = self.frame()?;
        let axis = math::scale(f.right, -1.0);
        let rel = math::sub(self.position, self.focal_point);
        self.position = math::add(self.focal_point, math::rotate(rel, axis, angle_deg));
        self.view_up = math::rotate(f.up, axis, angle_deg);
        Ok(())
    }

    /// Rotates the view up about the direction of projection (vtkCamera::Roll).
    pub fn roll(&mut self, angle_deg: f64) -> Result<()> {
        let dop = self.direction_of_projection()?;
        // A right-handed turn about the direction of projection: Roll(90) turns the default up
        // (0, 1, 0) into (1, 0, 0), as VTK's does.
        self.view_up = math::rotate(self.view_up, dop, angle_deg);
        Ok(())
    }

    /// Divides the view angle (perspective) or the parallel scale by `factor` (vtkCamera::Zoom).
    pub fn zoom(&mut self, factor: f64) -> Result<()> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(Error::Camera(format!("zoom factor {factor} must be finite and > 0")));
        }
        if self.parallel_projection {
            self.parallel_scale /= factor;
        } else {
            self.view_angle_deg /= factor;
        }
        Ok(())
    }

    /// Moves the position towards the focal point, dividing the distance by `factor`
    /// (vtkCamera::Dolly).
    pub fn dolly(&mut self, factor: f64) -> Result<()> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(Error::Camera(format!("dolly factor {factor} must be finite and > 0")));
        }
        let dop = self.direction_of_projection()?;
        let d = self.distance() / factor;
        self.position = math::sub(self.focal_point, math::scale(dop, d));
        Ok(())
    }

    /// Sets the view up to the orthogonalised one (row 1 of the view matrix).
    pub fn orthogonalize_view_up(&mut self) -> Result<()> {
        self.view_up = self.frame()?.up;
        Ok(())
    }
}

/// Primary rays for one image size: origin and unit direction per pixel, in world space.
#[derive(Clone, Debug)]
pub struct RayGenerator {
    frame: CameraFrame,
    parallel: bool,
    /// Half extents of the view at unit distance (perspective) or in world units (parallel).
    half_w: f64,
    half_h: f64,
    width: usize,
    height: usize,
}

impl RayGenerator {
    pub fn new(camera: &Camera, width: usize, height: usize) -> Result<Self> {
        camera.validate()?;
        let aspect = width as f64 / height as f64;
        let half_h =
            if camera.parallel_projection { camera.parallel_scale } else { (camera.view_angle_deg.to_radians() / 2.0).tan() };
        Ok(RayGenerator {
            frame: camera.frame()?,
            parallel: camera.parallel_projection,
            half_w: half_h * aspect,
            half_h,
            width,
            height,
        })
    }

    /// `(origin, unit direction)` of the ray through the centre of pixel `(x, y)`.
    #[inline]
    pub fn ray(&self, x: usize, y: usize) -> (Vec3, Vec3) {
        let ndc_x = (x as f64 + 0.5) / self.width as f64 * 2.0 - 1.0;
        let ndc_y = 1.0 - (y as f64 + 0.5) / self.height as f64 * 2.0;
        let f = &self.frame;
        let offset = math::add(math::scale(f.right, ndc_x * self.half_w), math::scale(f.up, ndc_y * self.half_h));
        if self.parallel {
            (math::add(f.position, offset), f.forward)
        } else {
            let d = math::add(f.forward, offset);
            (f.position, math::scale(d, 1.0 / math::norm(d)))
        }
    }

    /// Where the world point `p` appears: `(x, y, depth, distance)`, with `x`, `y` in pixel units
    /// such that pixel `(i, j)`'s ray ([`RayGenerator::ray`]) passes through the points at
    /// `(i, j)`, `depth` the distance in front of the camera along the view direction and
    /// `distance` the `t` at which a ray through `p` meets it. So `depth <= t = distance`: both
    /// equal the depth for parallel rays; perspective rays (unit directions from the camera) meet
    /// `p` at its distance from the camera. `None` (perspective only) for a point not in front of
    /// the camera.
    pub fn project(&self, p: Vec3) -> Option<(f64, f64, f64, f64)> {
        let f = &self.frame;
        let q = math::sub(p, f.position);
        let depth = math::dot(q, f.forward);
        let (mut ndc_x, mut ndc_y) = (math::dot(q, f.right) / self.half_w, math::dot(q, f.up) / self.half_h);
        let mut distance = depth;
        if !self.parallel {
            distance = math::norm(q);
            if depth <= 1e-12 {
                return None;
            }
            ndc_x /= depth;
            ndc_y /= depth;
        }
        let x = (ndc_x + 1.0) * 0.5 * self.width as f64 - 0.5;
        let y = (1.0 - ndc_y) * 0.5 * self.height as f64 - 0.5;
        Some((x, y, depth, distance))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < tol)
    }

    /// A point on pixel (i, j)'s ray projects back to (i, j), at the depth along the view direction.
    #[test]
    fn project_inverts_ray() {
        for parallel in [false, true] {
            let mut c = Camera::default();
            c.reset([0.0, 63.0, 0.0, 40.0, 0.0, 31.0], 1.5).expect("reset");
            c.parallel_projection = parallel;
            let rays = RayGenerator::new(&c, 120, 80).expect("rays");
            let f = c.frame().expect("frame");
            for (i, j) in [(0, 0), (119, 79), (37, 61), (60, 40)] {
                let (o, d) = rays.ray(i, j);
                for t in [5.0, 150.0, 400.0] {
                    let p = math::add(o, math::scale(d, t));
                    let (x, y, depth, distance) = rays.project(p).expect("in front");
                    assert!((x - i as f64).abs() < 1e-9 && (y - j as f64).abs() < 1e-9, "{parallel} {i} {j}: {x} {y}");
                    assert!((depth - math::dot(math::sub(p, f.position), f.forward)).abs() < 1e-9);
                    assert!(depth <= t + 1e-9, "t is at least the depth");
                    assert!((distance - t).abs() < 1e-9, "the ray meets p at its distance: {distance} vs {t}");
                }
            }
            if !parallel {
                assert!(rays.project(math::sub(f.position, f.forward)).is_none(), "behind the camera");
            }
        }
    }

    #[test]
    fn reset_matches_vtk_experiment() {
        // VTK-SEMANTICS.md §8: bounds (0,63,0,63,0,31) gave position (31.5, 31.5, 197.740), scale 47.167.
        let mut c = Camera::default();
        c.reset([0.0, 63.0, 0.0, 63.0, 0.0, 31.0], 1.0).expect("reset");
        assert!(close(c.position, [31.5, 31.5, 197.740], 1e-3), "{:?}", c.position);
        assert!((c.parallel_scale - 47.167).abs() < 1e-3);
        // A tall 200x400 window and the cube [-1, 1]^3: distance 13.044, scale 3.464.
        let mut t = Camera::default();
        t.reset([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0], 0.5).expect("reset");
        assert!((t.distance() - 13.044).abs() < 1e-3 && (t.parallel_scale - 3.464).abs() < 1e-3);
    }

    #[test]
    fn azimuth_elevation_roll_follow_vtk() {
        let mut c = Camera::default();
        c.azimuth(90.0).expect("azimuth");
        assert!(close(c.position, [1.0, 0.0, 0.0], 1e-12));
        let mut e = Camera::default();
        e.elevation(90.0).expect("elevation");
        assert!(close(e.position, [0.0, 1.0, 0.0], 1e-12));
        assert_eq!(e.view_up, [0.0, 1.0, 0.0]);
        let mut r = Camera::default();
        r.roll(90.0).expect("roll");
        assert!(close(r.view_up, [1.0, 0.0, 0.0], 1e-12), "{:?}", r.view_up);
    }

    #[test]
    fn camera_at_focal_point_is_an_error() {
        let c = Camera { position: [1.0, 2.0, 3.0], focal_point: [1.0, 2.0, 3.0], ..Camera::default() };
        assert!(c.validate().unwrap_err().to_string().contains("at the focal point"));
    }

    #[test]
    fn centre_pixel_looks_at_focal_point() {
        let c = Camera::default();
        let g = RayGenerator::new(&c, 3, 3).expect("rays");
        let (o, d) = g.ray(1, 1);
        assert!(close(o, [0.0, 0.0, 1.0], 1e-12) && close(d, [0.0, 0.0, -1.0], 1e-12));
        // The top row looks up (+y), the left column looks left (-x).
        assert!(g.ray(1, 0).1[1] > 0.0 && g.ray(0, 1).1[0] < 0.0);
    }
}

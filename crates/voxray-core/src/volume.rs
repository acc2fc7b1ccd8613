//! The volume model: a 3D grid of scalars kept in its own type, and its placement in the world.
//!
//! # Conventions (stated once, used everywhere)
//! - Voxel `(i, j, k)` is a *point sample* at index coordinates `(i, j, k)`, as in VTK and ITK. The
//!   volume's extent in index space is `[0, n_i - 1] × [0, n_j - 1] × [0, n_k - 1]` (point bounds);
//!   nothing is drawn in the half voxel outside it (VTK's GPU mapper does the same).
//! - Memory order: `i` (x) fastest, then `j`, then `k`; a numpy array of shape `(n_k, n_j, n_i)` in C
//!   order, which is what SimpleITK's `GetArrayFromImage` returns.
//! - `world_from_index = world_from_volume · T(origin) · D · S(spacing)`, i.e.
//!   `p_world = world_from_volume · (origin + D · (spacing ⊙ ijk))`. `D` is the 3x3 direction matrix
//!   whose column `c` is the world direction of index axis `c` (ITK/SimpleITK/NIfTI-as-read-by-ITK).
//!   `world_from_volume` is the user's optional 4x4 (VTK's vtkVolume user matrix), identity by default.

use crate::error::{Error, Result};
use crate::math::{Mat3, Mat4, Vec3};
use crate::voxel::{value_range, VoxelSlice};
use crate::{math, with_voxels};

/// Largest number of voxels along one axis (index coordinates stay exact in f32 arithmetic far
/// beyond any real volume, and fit an i32).
pub const MAX_AXIS_VOXELS: usize = 1 << 24;

/// Where a grid of voxels sits in the world. See the module docs for the conventions.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Number of points along (i, j, k).
    pub dims: [usize; 3],
    /// Distance between neighbouring points along each index axis, in world units before
    /// `world_from_volume`.
    pub spacing: Vec3,
    /// World position of voxel (0, 0, 0) before `world_from_volume`.
    pub origin: Vec3,
    /// Column `c` is the unit world direction of index axis `c`.
    pub direction: Mat3,
    /// The user's affine transform on top of the image geometry (identity by default).
    pub world_from_volume: Mat4,
}

impl Grid {
    pub fn new(dims: [usize; 3]) -> Self {
        Grid {
            dims,
            spacing: [1.0; 3],
            origin: [0.0; 3],
            direction: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            world_from_volume: math::IDENTITY4,
        }
    }

    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Checks that the grid is well formed and the transform invertible.
    pub fn validate(&self) -> Result<()> {
        for (axis, &n) in self.dims.iter().enumerate() {
            if n == 0 {
                return Err(Error::Volume(format!("axis {axis} has size 0 (dims {:?})", self.dims)));
            }
        }
        if let Some(axis) = self.dims.iter().position(|&n| n > MAX_AXIS_VOXELS) {
            return Err(Error::Volume(format!(
                "axis {axis} has {} voxels; at most {MAX_AXIS_VOXELS} per axis are supported",
                self.dims[axis]
            )));
        }
        if self.dims.iter().try_fold(1usize, |acc, &n| acc.checked_mul(n)).is_none() {
            return Err(Error::Volume(format!("dims {:?} overflow the address space", self.dims)));
        }
        for (axis, &s) in self.spacing.iter().enumerate() {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::Volume(format!("spacing[{axis}] = {s}; spacing must be finite and > 0")));
            }
        }
        if self.origin.iter().any(|v| !v.is_finite()) {
            return Err(Error::Volume(format!("origin {:?} is not finite", self.origin)));
        }
        if self.direction.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Volume("direction matrix has non-finite entries".into()));
        }
        if math::det3(&self.direction).abs() < 1e-6 {
            return Err(Error::Volume(format!("direction matrix {:?} is singular", self.direction)));
        }
        if self.world_from_volume.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Volume("world_from_volume has non-finite entries".into()));
        }
        if !math::is_affine(&self.world_from_volume) {
            return Err(Error::Volume(format!(
                "world_from_volume must be affine (last row 0 0 0 1), got {:?}",
                self.world_from_volume[3]
            )));
        }
        if math::inverse_affine(&self.world_from_volume).is_none() {
            return Err(Error::Volume("world_from_volume is singular".into()));
        }
        Ok(())
    }

    /// `volume_from_index = T(origin) · D · S(spacing)` (the image geometry alone).
    pub fn volume_from_index(&self) -> Mat4 {
        let mut m = math::IDENTITY4;
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] = self.direction[r][c] * self.spacing[c];
            }
            m[r][3] = self.origin[r];
        }
        m
    }

    /// The one mapping from continuous voxel index `(i, j, k)` to world coordinates.
    pub fn world_from_index(&self) -> Mat4 {
        math::mat4_mul(&self.world_from_volume, &self.volume_from_index())
    }

    /// `None` when the grid is degenerate (use [`Grid::validate`] first for a reason).
    pub fn index_from_world(&self) -> Option<Mat4> {
        math::inverse_affine(&self.world_from_index())
    }

    /// World length of one index step along each axis (spacing scaled by `world_from_volume`).
    pub fn world_spacing(&self) -> Vec3 {
        let m = self.world_from_index();
        let mut out = [0.0; 3];
        for (c, o) in out.iter_mut().enumerate() {
            *o = math::norm([m[0][c], m[1][c], m[2][c]]);
        }
        out
    }

    /// Axis-aligned world bounds `[xmin, xmax, ymin, ymax, zmin, zmax]` of the point bounds (the
    /// 8 corners transformed), as `vtkImageData::GetBounds` gives them.
    pub fn world_bounds(&self) -> [f64; 6] {
        let m = self.world_from_index();
        let mut b = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for corner in 0..8 {
            let ijk = [
                if corner & 1 != 0 { (self.dims[0] - 1) as f64 } else { 0.0 },
                if corner & 2 != 0 { (self.dims[1] - 1) as f64 } else { 0.0 },
                if corner & 4 != 0 { (self.dims[2] - 1) as f64 } else { 0.0 },
            ];
            let p = math::transform_point(&m, ijk);
            for a in 0..3 {
                b[2 * a] = b[2 * a].min(p[a]);
                b[2 * a + 1] = b[2 * a + 1].max(p[a]);
            }
        }
        b
    }
}

/// How stored voxels map to the values that transfer functions, iso values and gradient-opacity
/// functions are written in: `value = slope · stored + intercept` (NIfTI's `scl_slope` and
/// `scl_inter`, DICOM's RescaleSlope and RescaleIntercept, `vtkNIFTIImageReader`'s
/// `GetRescaleSlope`).
///
/// A CT stored as bytes with a slope is rendered from its bytes (a quarter of the memory of the
/// decoded float32 array, and a quarter of the bytes each cell read brings in): the renderer never
/// decodes a voxel. It maps the user's values into stored units once per render instead (the
/// tables' domain, the iso values, the gradient magnitudes), which gives the decoded volume's image
/// up to the rounding of those few constants: trilinear interpolation commutes with an affine map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub slope: f64,
    pub intercept: f64,
}

impl Rescale {
    /// `value = stored`.
    pub const IDENTITY: Rescale = Rescale { slope: 1.0, intercept: 0.0 };

    /// Finite, with a positive slope. A negative slope would turn every ordering the skipping
    /// relies on around (a block's largest stored value would hold its smallest value); a reader
    /// that meets one keeps the decoded values instead.
    pub fn validate(&self) -> Result<()> {
        if !(self.slope.is_finite() && self.slope > 0.0) {
            return Err(Error::Volume(format!("rescale slope = {}; it must be finite and > 0", self.slope)));
        }
        if !self.intercept.is_finite() {
            return Err(Error::Volume(format!("rescale intercept = {}; it must be finite", self.intercept)));
        }
        Ok(())
    }

    pub fn is_identity(&self) -> bool {
        *self == Rescale::IDENTITY
    }

    /// The value of a stored number.
    #[inline]
    pub fn value(&self, stored: f64) -> f64 {
        self.slope * stored + self.intercept
    }

    /// The stored number of a value (not rounded: thresholds and table domains move with it).
    #[inline]
    pub fn stored(&self, value: f64) -> f64 {
        (value - self.intercept) / self.slope
    }
}

impl Default for Rescale {
    fn default() -> Self {
        Rescale::IDENTITY
    }
}

/// A volume: a grid and its voxels, borrowed in their native type, with the finite value range.
#[derive(Clone, Debug)]
pub struct Volume<'a> {
    pub grid: Grid,
    pub data: VoxelSlice<'a>,
    /// `(min, max)` of the stored voxels (in stored units: see [`Volume::value_range`]).
    pub range: (f64, f64),
    /// What the stored voxels mean (identity unless the caller sets one with
    /// [`Volume::with_rescale`]).
    pub rescale: Rescale,
}

impl<'a> Volume<'a> {
    /// Validates the grid and the data (length, finite values) and computes the value range.
    pub fn new(grid: Grid, data: VoxelSlice<'a>) -> Result<Self> {
        grid.validate()?;
        if data.len() != grid.voxel_count() {
            return Err(Error::Volume(format!(
                "{} voxels given for dims {:?} ({} expected)",
                data.len(),
                grid.dims,
                grid.voxel_count()
            )));
        }
        let range = with_voxels!(data, d => value_range(d, grid.dims))?;
        Ok(Volume { grid, data, range, rescale: Rescale::IDENTITY })
    }

    /// Builds a volume with a range computed earlier by [`value_range`] (no second pass).
    pub fn with_range(grid: Grid, data: VoxelSlice<'a>, range: (f64, f64)) -> Result<Self> {
        grid.validate()?;
        if data.len() != grid.voxel_count() {
            return Err(Error::Volume(format!("{} voxels given for dims {:?}", data.len(), grid.dims)));
        }
        Ok(Volume { grid, data, range, rescale: Rescale::IDENTITY })
    }
}

impl Volume<'_> {
    /// The same voxels read through `rescale` (validated).
    pub fn with_rescale(mut self, rescale: Rescale) -> Result<Self> {
        rescale.validate()?;
        self.rescale = rescale;
        Ok(self)
    }

    /// `(min, max)` of the voxel values, after the rescale.
    pub fn value_range(&self) -> (f64, f64) {
        (self.rescale.value(self.range.0), self.rescale.value(self.range.1))
    }
}

#[cfg(test)]
mod tests {
    use crate::math;

    use super::*;
    #[test]
    fn world_from_index_applies_direction_spacing_origin_and_user_matrix() {
        let mut g = Grid::new([4, 5, 6]);
        g.spacing = [2.0, 3.0, 0.5];
        g.origin = [10.0, 20.0, 30.0];
        g.direction = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        g.world_from_volume[0][3] = 100.0;
        let p = math::transform_point(&g.world_from_index(), [1.0, 2.0, 4.0]);
        assert_eq!(p, [100.0 + 10.0 - 2.0, 20.0 - 6.0, 30.0 + 2.0]);
        assert_eq!(g.world_spacing(), [2.0, 3.0, 0.5]);
    }

    #[test]
    fn zero_axis_is_rejected() {
        assert!(Grid::new([4, 0, 2]).validate().unwrap_err().to_string().contains("axis 1 has size 0"));
    }
}

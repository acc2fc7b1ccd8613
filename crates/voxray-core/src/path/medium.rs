//! The participating medium a path travels through: per layer, the extinction and albedo from its
//! transfer function, a majorant per skip block, and the walk of a ray through those blocks.
//!
//! # From VTK's opacity to extinction
//! VTK's scalar opacity `a` is the opacity of a slab one `opacity_unit_distance` `u` thick, so the
//! transmittance over a length `l` is `(1 - a)^(l/u) = exp(-σ_t l)` with
//! `σ_t = -ln(1 - a) / u` (per world unit). `a` is clamped to `1 - 1e-4` (`σ_t ≤ 9.2 / u`): fully
//! opaque material is a very dense one, not an infinite one. The ray caster composites with the
//! same law (`correct_opacity`), so a slab has the same transmittance in both modes.
//!
//! # Majorants
//! Each block of the skip grid's finest level ([`MinMaxGrid::finest`]) covers a range of voxel
//! values (with a voxel of margin); the largest `σ_t` the table gives anywhere in that range bounds
//! `σ_t` at every point of the block, whatever the interpolation. A block whose values are all
//! transparent has majorant 0, and free-path sampling crosses it at the cost of one DDA step.

use crate::error::Result;
use crate::math::{self, inverse, slab, Mat4, Vec3};
use crate::plan::LayerPlan;
use crate::property::{Interpolation, Layer, RenderSettings};
use crate::sample::labels::label_weights;
use crate::sample::{trilinear_gradient, Sampler};
use crate::skip::MinMaxGrid;
use crate::transfer::{Classifier, ScalarLut};
use crate::voxel::Voxel;
use crate::with_voxels;
use std::sync::Arc;

/// The largest opacity per unit distance turned into an extinction (see the module docs).
pub const MAX_OPACITY: f64 = 1.0 - 1e-4;

/// `σ_t` for VTK opacity `a` per `inv_unit = 1 / opacity_unit_distance`.
#[inline]
pub fn extinction(a: f64, inv_unit: f64) -> f64 {
    if a <= 0.0 {
        0.0
    } else {
        -(1.0 - a.min(MAX_OPACITY)).ln() * inv_unit
    }
}

/// The medium at one point of one layer.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    /// Extinction, per world unit.
    pub sigma: f64,
    /// Single-scattering albedo per channel (the transfer function's or label's colour).
    pub albedo: [f64; 3],
}

/// One layer's ray in its index space: `p(t) = origin + t · dir` for the world distance `t`,
/// inside the point box for `t` in `[t0, t1]`.
#[derive(Clone, Copy, Debug)]
pub struct LayerRay {
    pub origin: [f64; 3],
    pub dir: [f64; 3],
    pub t0: f64,
    pub t1: f64,
}

/// What the path tracer asks of a layer; one implementation per voxel type.
pub trait Field: Sync {
    /// The layer's ray for the world ray `origin + t dir`, clipped to its box; `None` if it misses.
    fn ray(&self, origin: Vec3, dir: Vec3) -> Option<LayerRay>;
    fn majorants(&self) -> &Majorants {
        &self.medium().majorants
    }
    /// The medium's numbers apart from the voxels (what the GPU port uploads).
    fn medium(&self) -> &LayerMedium;
    /// The medium at the index-space point `p` (world point `world`).
    fn at(&self, p: [f64; 3], world: Vec3) -> Point;
    /// The world-space gradient of the opacity field at `p` and the magnitude of its change per
    /// mean voxel spacing (the hybrid model's surface strength).
    fn opacity_gradient(&self, p: [f64; 3]) -> (Vec3, f64);
}

/// The per-block majorants of a layer: `σ_t` bounds on the blocks of its finest skip grid.
#[derive(Clone, Debug)]
pub struct Majorants {
    pub block: usize,
    pub blocks: [usize; 3],
    pub sigma: Vec<f64>,
}

impl Majorants {
    /// The majorants of `grid` under `lut` (stored units), with extinction scale `inv_unit`.
    pub fn new(grid: &MinMaxGrid, lut: &ScalarLut, inv_unit: f64) -> Self {
        let g = grid.finest();
        let (lo, scale, labels) = lut.domain();
        let entries = lut.entries();
        let last = (entries.len() - 1) as f32;
        // The largest opacity of the entries `[v_min, v_max]` reads (linear lookups also read the
        // entry after the last index).
        let max_alpha = |v_min: f32, v_max: f32| -> f32 {
            if v_min > v_max {
                return 0.0;
            }
            let x0 = ((v_min - lo) * scale).clamp(0.0, last);
            let x1 = ((v_max - lo) * scale).clamp(0.0, last);
            let (i0, i1) = if labels {
                ((x0 + 0.5) as usize, ((x1 + 0.5) as usize).min(entries.len() - 1))
            } else {
                (x0 as usize, (x1.ceil() as usize).min(entries.len() - 1))
            };
            entries[i0..=i1].iter().fold(0f32, |m, e| m.max(e.alpha))
        };
        let sigma = g.ranges.iter().map(|r| extinction(f64::from(max_alpha(r[0], r[1])), inv_unit)).collect();
        Majorants { block: g.block, blocks: g.blocks, sigma }
    }

    pub fn max(&self) -> f64 {
        self.sigma.iter().fold(0.0, |m: f64, &s| m.max(s))
    }
}

/// A layer's medium apart from its voxels: the table, the placement, the clipping and the
/// majorants. The CPU's [`LayerField`] samples its voxels with it; the GPU port packs the same
/// numbers into its records, so both engines trace the same medium.
#[derive(Clone, Debug)]
pub struct LayerMedium {
    pub lut: ScalarLut,
    /// A label field (label weights per cell) rather than a scalar one.
    pub labels: bool,
    /// Nearest-neighbour sampling.
    pub nearest: bool,
    /// `1 / opacity_unit_distance`, per world unit.
    pub inv_unit: f64,
    pub index_from_world: Mat4,
    pub world_grad_from_index_grad: [[f32; 3]; 3],
    pub mean_spacing: f64,
    pub dims: [usize; 3],
    /// The crop box in index coordinates `[x0, x1, y0, y1, z0, z1]`.
    pub crop: Option<[f64; 6]>,
    /// World-space clipping planes as `(origin, normal)`: a point is kept where `n·(p − o) ≥ 0`.
    pub clip_planes: Vec<(Vec3, Vec3)>,
    pub majorants: Majorants,
}

/// One layer of a path-traced scene, over voxels of type `T`.
pub struct LayerField<'a, T: Voxel> {
    sampler: Sampler<'a, T>,
    medium: LayerMedium,
    hi: [f64; 3],
}

/// Builds the field of `layer` cast with `settings` (its planes and crop, see
/// [`crate::plan::layer_settings`]).
pub fn layer_field<'a>(layer: &Layer<'a>, settings: &RenderSettings) -> Result<Box<dyn Field + 'a>> {
    let plan = LayerPlan::new(&layer.volume, &layer.property, settings)?;
    let lut = plan.table.build()?;
    let dims = plan.dims;
    let labels = matches!(layer.property.classifier, Classifier::Labels(_));
    let nearest = layer.property.interpolation == Interpolation::Nearest;
    let inv_unit = f64::from(plan.inv_unit);
    let skip = layer.skip;
    Ok(with_voxels!(layer.volume.data, data => {
        let grid: Arc<MinMaxGrid> = skip.map_or_else(|| Arc::new(MinMaxGrid::build(data, dims)), |c| c.grid(data, dims));
        let majorants = Majorants::new(&grid, &lut, inv_unit);
        let medium = LayerMedium {
            labels,
            nearest,
            inv_unit,
            index_from_world: plan.index_from_world,
            world_grad_from_index_grad: plan.world_grad_from_index_grad,
            mean_spacing: f64::from(plan.mean_spacing),
            dims,
            crop: settings.crop,
            clip_planes: settings.clip_planes.iter().map(|p| (p.origin, p.normal)).collect(),
            majorants,
            lut,
        };
        Box::new(LayerField { sampler: Sampler::new(data, dims), hi: dims.map(|n| (n - 1) as f64), medium }) as Box<dyn Field + 'a>
    }))
}

impl<T: Voxel> LayerField<'_, T> {
    /// Whether the crop box and the clipping planes keep the point.
    fn kept(&self, p: [f64; 3], world: Vec3) -> bool {
        if let Some(c) = self.medium.crop {
            if (0..3).any(|a| p[a] < c[2 * a] || p[a] > c[2 * a + 1]) {
                return false;
            }
        }
        self.medium.clip_planes.iter().all(|(o, n)| math::dot(*n, math::sub(world, *o)) >= 0.0)
    }

    fn entry(&self, v: f32) -> Point {
        let e = self.medium.lut.lookup(v);
        Point { sigma: extinction(f64::from(e.alpha), self.medium.inv_unit), albedo: e.rgb.map(f64::from) }
    }
}

impl<T: Voxel> Field for LayerField<'_, T> {
    fn ray(&self, origin: Vec3, dir: Vec3) -> Option<LayerRay> {
        let o = math::transform_point(&self.medium.index_from_world, origin);
        let d = math::transform_vector(&self.medium.index_from_world, dir);
        let (t0, t1) = slab(o, d, d.map(inverse), [0.0; 3], self.hi)?;
        let t0 = t0.max(0.0);
        (t0 < t1).then_some(LayerRay { origin: o, dir: d, t0, t1 })
    }

    fn medium(&self) -> &LayerMedium {
        &self.medium
    }

    fn at(&self, p: [f64; 3], world: Vec3) -> Point {
        if !self.kept(p, world) {
            return Point::default();
        }
        let pf = p.map(|x| x as f32);
        if self.medium.nearest {
            return self.entry(self.sampler.nearest(pf));
        }
        if !self.medium.labels {
            return self.entry(self.sampler.trilinear(pf));
        }
        // Labels: the trilinear mix of the corner labels' media (smooth boundaries, no colour
        // that belongs to neither neighbour within a cell's weight).
        let cell = self.sampler.cell(pf);
        let (ids, weights, n) = label_weights(&cell);
        let mut out = Point::default();
        for l in 0..n {
            let m = self.entry(ids[l]);
            let s = f64::from(weights[l]) * m.sigma;
            out.sigma += s;
            for c in 0..3 {
                out.albedo[c] += s * m.albedo[c];
            }
        }
        if out.sigma > 0.0 {
            out.albedo = out.albedo.map(|a| a / out.sigma);
        }
        out
    }

    fn opacity_gradient(&self, p: [f64; 3]) -> (Vec3, f64) {
        let cell = self.sampler.cell(p.map(|x| x as f32));
        let alphas = cell.values.map(|v| self.medium.lut.lookup_alpha(v));
        let g = trilinear_gradient(&alphas, cell.frac);
        let m = &self.medium.world_grad_from_index_grad;
        let world = [0, 1, 2].map(|j| f64::from(m[j][0] * g[0] + m[j][1] * g[1] + m[j][2] * g[2]));
        (world, math::norm(world) * self.medium.mean_spacing)
    }
}

/// A walk along one layer's ray through its majorant blocks (3D DDA in index space, `t` in world
/// units): the majorant `sigma` holds until `t_next`.
#[derive(Clone, Copy, Debug)]
pub struct Walk {
    ray: LayerRay,
    cell: [i64; 3],
    step: [i64; 3],
    t_max: [f64; 3],
    t_delta: [f64; 3],
    pub sigma: f64,
    pub t_next: f64,
    /// Inside the box (else before it, with `sigma` 0 until `t_next = t0`, or `done`).
    inside: bool,
    done: bool,
}

impl Walk {
    /// The walk from `t_start` (world distance along the ray).
    pub fn new(ray: LayerRay, t_start: f64, m: &Majorants) -> Self {
        let mut w = Walk {
            ray,
            cell: [0; 3],
            step: [0; 3],
            t_max: [f64::INFINITY; 3],
            t_delta: [f64::INFINITY; 3],
            sigma: 0.0,
            t_next: f64::INFINITY,
            inside: false,
            done: false,
        };
        if t_start >= ray.t1 {
            w.done = true;
        } else if t_start < ray.t0 {
            w.t_next = ray.t0;
        } else {
            w.locate(t_start, m);
        }
        w
    }

    /// Places the walk in the block at `t` (in the box) and reads its majorant.
    fn locate(&mut self, t: f64, m: &Majorants) {
        self.inside = true;
        let b = m.block as f64;
        for a in 0..3 {
            let p = self.ray.origin[a] + t * self.ray.dir[a];
            let c = ((p / b).floor() as i64).clamp(0, m.blocks[a] as i64 - 1);
            self.cell[a] = c;
            let d = self.ray.dir[a];
            (self.step[a], self.t_max[a], self.t_delta[a]) = if d > 0.0 {
                (1, ((c + 1) as f64 * b - self.ray.origin[a]) / d, b / d)
            } else if d < 0.0 {
                (-1, (c as f64 * b - self.ray.origin[a]) / d, -b / d)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            };
        }
        self.read(m);
    }

    fn read(&mut self, m: &Majorants) {
        let [i, j, k] = self.cell.map(|c| c as usize);
        self.sigma = m.sigma[i + m.blocks[0] * (j + m.blocks[1] * k)];
        self.t_next = self.t_max[0].min(self.t_max[1]).min(self.t_max[2]).min(self.ray.t1);
    }

    fn finish(&mut self) {
        self.done = true;
        self.sigma = 0.0;
        self.t_next = f64::INFINITY;
    }

    /// Moves past `t_next` into the next segment.
    pub fn advance(&mut self, m: &Majorants) {
        if self.done {
            return;
        }
        if !self.inside {
            self.locate(self.t_next, m);
            return;
        }
        if self.t_next >= self.ray.t1 {
            self.finish();
            return;
        }
        let a = if self.t_max[0] <= self.t_max[1] && self.t_max[0] <= self.t_max[2] {
            0
        } else if self.t_max[1] <= self.t_max[2] {
            1
        } else {
            2
        };
        self.cell[a] += self.step[a];
        self.t_max[a] += self.t_delta[a];
        if self.cell[a] < 0 || self.cell[a] >= m.blocks[a] as i64 {
            self.finish();
            return;
        }
        self.read(m);
    }

    /// Whether `t` lies in the layer's box.
    pub fn covers(&self, t: f64) -> bool {
        t >= self.ray.t0 && t <= self.ray.t1
    }

    pub fn index_point(&self, t: f64) -> [f64; 3] {
        [0, 1, 2].map(|a| self.ray.origin[a] + t * self.ray.dir[a])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// VTK's slab law: the transmittance `exp(-σ_t l)` over `l = u` is `1 - a`, and over `l` it is
    /// `(1 - a)^(l/u)`.
    #[test]
    fn extinction_reproduces_vtk_opacity() {
        for (a, u) in [(0.1, 1.0), (0.5, 2.5), (0.99, 0.3)] {
            let s = extinction(a, 1.0 / u);
            assert!(((-s * u).exp() - (1.0 - a)).abs() < 1e-12);
            assert!(((-s * 3.7).exp() - (1.0f64 - a).powf(3.7 / u)).abs() < 1e-12);
        }
        assert_eq!(extinction(0.0, 1.0), 0.0);
        assert!((extinction(1.0, 1.0) - (1e4f64).ln()).abs() < 1e-9);
    }
}

//! Ray geometry in index space: a ray's entry into the volume box, its clipped span
//! ([`Span`]); the slab test is [`math::slab`].

use crate::math::{self, inverse, slab, Vec3};
use crate::render::RayCaster;
use crate::voxel::Voxel;

impl<T: Voxel> RayCaster<'_, T> {
    /// The ray's index-space origin and direction, anchor and clipped interval `[t_a, t_b]`.
    #[inline(always)]
    pub(crate) fn clip_ray(&self, origin: Vec3, dir: Vec3) -> Option<Span> {
        if let Some(partial) = &self.partial {
            return self.partial_span(partial, origin, dir);
        }
        let entry = self.entry(origin, dir)?;
        self.span_from(&entry, origin, dir, entry.t0.max(0.0))
    }

    /// Where the ray meets the volume's (unclipped) point bounds.
    #[inline(always)]
    pub(crate) fn entry(&self, origin: Vec3, dir: Vec3) -> Option<Entry> {
        let oi = math::transform_point(&self.index_from_world, origin);
        let di = math::transform_vector(&self.index_from_world, dir);
        let inv_di = di.map(inverse);
        let (t0, t1) = slab(oi, di, inv_di, self.box_lo, self.box_hi)?;
        Some(Entry { oi, di, inv_di, t0, t1 })
    }

    /// The drawn interval of a ray that met the box: from the entry (or the camera) to the exit,
    /// cut by the cropping box and the clipping planes. Samples lie on `anchor + k·step`; a scene
    /// gives every volume the same anchor so that their samples coincide.
    #[inline(always)]
    pub(crate) fn span_from(&self, entry: &Entry, origin: Vec3, dir: Vec3, anchor: f64) -> Option<Span> {
        let Entry { oi, di, inv_di, t0, t1 } = *entry;
        let (mut ta, mut tb) = (t0.max(0.0), t1);
        if let Some(c) = self.crop {
            let (c0, c1) = slab(oi, di, inv_di, [c[0], c[2], c[4]], [c[1], c[3], c[5]])?;
            ta = ta.max(c0);
            tb = tb.min(c1);
        }
        for (p, n) in &self.clip_planes {
            // Keep n·(o + t d - p) >= 0.
            let base = math::dot(*n, math::sub(origin, *p));
            let rate = math::dot(*n, dir);
            if rate > 0.0 {
                ta = ta.max(-base / rate);
            } else if rate < 0.0 {
                tb = tb.min(-base / rate);
            } else if base < 0.0 {
                return None;
            }
        }
        if tb - ta <= 1e-9 * self.step.max(1.0) {
            return None;
        }
        Some(Span { oi, di, inv_di, anchor, ta, tb, sample_origin: oi, sample_offset: [0.0; 3], ends: [ta, tb] })
    }
}

/// Where a ray meets a volume's point bounds: index-space origin `oi` and direction `di` (per
/// world unit of `t`) and the interval `[t0, t1]` (`t0` may be behind the camera).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    pub(crate) oi: [f64; 3],
    pub(crate) di: [f64; 3],
    /// `1 / di` per axis (see [`math::inverse`]).
    pub(crate) inv_di: [f64; 3],
    pub(crate) t0: f64,
    pub(crate) t1: f64,
}

/// A ray clipped to what is drawn: index-space origin `oi` and direction `di` (per world unit of
/// `t`), the sample grid's `anchor`, and the interval `[ta, tb]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Span {
    pub(crate) oi: [f64; 3],
    pub(crate) di: [f64; 3],
    /// `1 / di` per axis (see [`math::inverse`]).
    pub(crate) inv_di: [f64; 3],
    pub(crate) anchor: f64,
    pub(crate) ta: f64,
    pub(crate) tb: f64,
    /// Where the samples are placed from: sample `k` sits at `sample_origin + t_k·di`, less
    /// `sample_offset` after the cast to f32. `oi` and no offset, except for a box's partial
    /// ray ([`partial`](crate::render::partial)), whose samples are the whole volume's: placed in
    /// the whole volume's index space, then moved by the box's whole-voxel offset, which is exact
    /// in f32, so that they read the same cells with the same weights.
    pub(crate) sample_origin: [f64; 3],
    pub(crate) sample_offset: [f32; 3],
    /// The interval whose ends the first and last samples' segments reach: `[ta, tb]`, except
    /// for a partial ray, which owns a run of the whole ray's samples, with their segments.
    pub(crate) ends: [f64; 2],
}

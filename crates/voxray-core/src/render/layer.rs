//! The interface the scene renderer ([`crate::scene`]) drives each layer through, and its
//! implementation by [`RayCaster`].

use crate::mask::{MaskGrid, MaskRay};
use crate::math::{self, Vec3};
use crate::property::BlendMode;
use crate::render::ray::{Entry, Span};
use crate::render::samples::{RunCursor, SampleGrid};
use crate::render::RayCaster;
use crate::volume::Rescale;
use crate::voxel::Voxel;

/// What the scene integrator needs from one layer's [`RayCaster`], with its voxel type erased.
pub(crate) trait LayerCaster: Sync {
    fn blend(&self) -> BlendMode;
    fn entry(&self, origin: Vec3, dir: Vec3) -> Option<Entry>;
    fn span_from(&self, entry: &Entry, origin: Vec3, dir: Vec3, anchor: f64) -> Option<Span>;
    /// The layer's index-space origin and direction of a world ray (for masks).
    fn index_ray(&self, origin: Vec3, dir: Vec3) -> ([f64; 3], [f64; 3]);
    fn sample_grid(&self, span: &Span) -> SampleGrid;
    fn composite_cursor(&self, grid: &SampleGrid) -> RunCursor;
    fn next_composite_run(&self, grid: &SampleGrid, cursor: &mut RunCursor) -> Option<(i64, i64)>;
    fn composite_run(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        mask: Option<&MaskRay<'_>>,
    ) -> bool;
    fn classify_sample(&self, grid: &SampleGrid, k: i64, to_eye: [f32; 3]) -> Option<([f32; 3], f32)>;
    fn extreme(&self, span: &Span, maximum: bool, mask: Option<&MaskRay<'_>>) -> Option<[f32; 4]>;
    fn accumulate_parts(&self, span: &Span, additive: bool, mask: Option<&MaskRay<'_>>) -> (f32, u32);
    fn iso_hits(
        &self,
        span: &Span,
        to_eye: [f32; 3],
        mask: Option<&MaskRay<'_>>,
        hit: &mut dyn FnMut(f64, [f32; 3], f32) -> bool,
    );
    fn mask_grid(&self, labels: &[i64], show_inside: bool, rescale: Rescale) -> MaskGrid;
    /// The premultiplied pixel of a MIP/MinIP extreme value (a partial's, classified after).
    fn classify_extreme(&self, value: f32) -> [f32; 4];
}

// A box's partial caster ([`crate::render::partial`]) answers with the whole volume's rays: its
// entry into the whole volume, the owned part of the whole span, the whole index space for masks.

impl<T: Voxel> LayerCaster for RayCaster<'_, T> {
    fn blend(&self) -> BlendMode {
        self.property.blend
    }

    fn entry(&self, origin: Vec3, dir: Vec3) -> Option<Entry> {
        match &self.partial {
            Some(p) => self.whole_entry(p, origin, dir),
            None => RayCaster::entry(self, origin, dir),
        }
    }

    fn span_from(&self, entry: &Entry, origin: Vec3, dir: Vec3, anchor: f64) -> Option<Span> {
        match &self.partial {
            Some(p) => self.owned_span(p, entry, origin, dir, anchor),
            None => RayCaster::span_from(self, entry, origin, dir, anchor),
        }
    }

    fn index_ray(&self, origin: Vec3, dir: Vec3) -> ([f64; 3], [f64; 3]) {
        let index_from_world = self.partial.as_ref().map_or(&self.index_from_world, |p| &p.index_from_world);
        (math::transform_point(index_from_world, origin), math::transform_vector(index_from_world, dir))
    }

    fn sample_grid(&self, span: &Span) -> SampleGrid {
        RayCaster::sample_grid(self, span)
    }

    fn composite_cursor(&self, grid: &SampleGrid) -> RunCursor {
        self.cursor(grid, self.composite_skip())
    }

    fn next_composite_run(&self, grid: &SampleGrid, cursor: &mut RunCursor) -> Option<(i64, i64)> {
        self.next_run(grid, cursor, self.composite_skip())
    }

    fn composite_run(
        &self,
        grid: &SampleGrid,
        from: i64,
        to: i64,
        to_eye: [f32; 3],
        acc: &mut [f32; 4],
        mask: Option<&MaskRay<'_>>,
    ) -> bool {
        self.composite_run_any(grid, from, to, to_eye, acc, mask)
    }

    fn classify_sample(&self, grid: &SampleGrid, k: i64, to_eye: [f32; 3]) -> Option<([f32; 3], f32)> {
        RayCaster::classify_sample(self, grid, k, to_eye)
    }

    fn extreme(&self, span: &Span, maximum: bool, mask: Option<&MaskRay<'_>>) -> Option<[f32; 4]> {
        RayCaster::extreme(self, span, maximum, mask)
    }

    fn accumulate_parts(&self, span: &Span, additive: bool, mask: Option<&MaskRay<'_>>) -> (f32, u32) {
        RayCaster::accumulate_parts(self, span, additive, mask)
    }

    fn iso_hits(
        &self,
        span: &Span,
        to_eye: [f32; 3],
        mask: Option<&MaskRay<'_>>,
        hit: &mut dyn FnMut(f64, [f32; 3], f32) -> bool,
    ) {
        RayCaster::iso_hits(self, span, to_eye, mask, hit)
    }

    fn mask_grid(&self, labels: &[i64], show_inside: bool, rescale: Rescale) -> MaskGrid {
        let grid = MaskGrid::build(self.data, self.dims, labels, show_inside, rescale);
        match &self.partial {
            Some(p) => grid.in_box(p.offset_voxels, p.full_dims),
            None => grid,
        }
    }

    fn classify_extreme(&self, value: f32) -> [f32; 4] {
        RayCaster::classify_extreme(self, value)
    }
}

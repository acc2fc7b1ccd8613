//! Masks: a label layer's per-voxel "hidden" bits ([`MaskGrid`]) and their reading along a ray
//! ([`MaskRay`]).

use crate::volume::Rescale;
use crate::voxel::Voxel;

/// Per-voxel "hidden" bits of a mask, built once per render from the label layer.
pub struct MaskGrid {
    /// The bits' voxels per axis (a box's array in a partial render, else the label layer's).
    dims: [usize; 3],
    /// Where the bits' first voxel sits in the label layer, and the layer's voxels per axis: a
    /// box's partial render ([`crate::render::partial`]) reads the labels its samples need from
    /// the box's array, with the whole layer's nearest-voxel rule.
    offset: [usize; 3],
    full_dims: [usize; 3],
    hidden: Vec<u64>,
    /// Outside the label layer no label is in the set.
    outside_hidden: bool,
}

impl MaskGrid {
    /// The bits of a label layer whose stored voxels `data` mean `rescale`d values (the ids).
    pub fn build<T: Voxel>(data: &[T], dims: [usize; 3], labels: &[i64], show_inside: bool, rescale: Rescale) -> Self {
        let mut hidden = vec![0u64; data.len().div_ceil(64)];
        for (n, is_hidden) in mask_hides(data, labels, show_inside, rescale).enumerate() {
            if is_hidden {
                hidden[n / 64] |= 1 << (n % 64);
            }
        }
        MaskGrid { dims, offset: [0; 3], full_dims: dims, hidden, outside_hidden: show_inside }
    }

    /// The same bits as those of a box's array at `offset` in a label layer of `full_dims`
    /// voxels: rays then give positions in the whole layer's index space.
    pub(crate) fn in_box(self, offset: [usize; 3], full_dims: [usize; 3]) -> Self {
        MaskGrid { offset, full_dims, ..self }
    }
}

/// Per stored voxel of a mask's label layer: whether the mask hides it, i.e. whether its value
/// (after `rescale`) is an id in `labels`, or for `show_inside` whether it is not. Shared with
/// the GPU port, which uploads these bits.
pub fn mask_hides<'d, T: Voxel>(
    data: &'d [T],
    labels: &[i64],
    show_inside: bool,
    rescale: Rescale,
) -> impl Iterator<Item = bool> + 'd {
    let mut set = labels.to_vec();
    set.sort_unstable();
    data.iter().map(move |v| {
        let v = rescale.value(v.to_f64());
        let inside = v.fract() == 0.0 && set.binary_search(&(v as i64)).is_ok();
        inside != show_inside
    })
}

/// A mask along one ray: the label layer's index-space ray and its bits.
pub struct MaskRay<'m> {
    pub(crate) oi: [f64; 3],
    pub(crate) di: [f64; 3],
    pub(crate) grid: &'m MaskGrid,
}

impl MaskRay<'_> {
    /// Is the point at `t` hidden? The label is the nearest voxel's; the label layer's voxels
    /// reach half a voxel beyond its point bounds.
    #[inline]
    pub fn hidden(&self, t: f64) -> bool {
        let mut index = 0usize;
        let mut stride = 1usize;
        for a in 0..3 {
            let x = (self.oi[a] + t * self.di[a] + 0.5).floor();
            if !(x >= 0.0 && x < self.grid.full_dims[a] as f64) {
                return self.grid.outside_hidden;
            }
            // In a box's array (offset 0 otherwise). A box's owned samples have their nearest
            // voxels in its array (the apron); any other point is outside the bits, as outside
            // the layer.
            let local = (x as usize).wrapping_sub(self.grid.offset[a]);
            if local >= self.grid.dims[a] {
                return self.grid.outside_hidden;
            }
            index += local * stride;
            stride *= self.grid.dims[a];
        }
        self.grid.hidden[index / 64] >> (index % 64) & 1 == 1
    }
}

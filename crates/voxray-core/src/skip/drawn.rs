//! The drawn cell groups of a table: per 2x2x2 group of cells, whether any sample in it may be
//! drawn, the composite batches' per-sample skip test.

use crate::sample::Sampler;
use crate::skip::cell_bounds::CELL_GROUP;
use crate::skip::{CellBounds, FINE_BLOCK};
use crate::transfer::ScalarLut;
use crate::voxel::{Voxel, BATCH};

/// Per group of 2x2x2 cells (the groups of [`CellBounds`]: voxels `2g ..= 2g + 2` along each
/// axis), one bit: may any value of its voxels be drawn? A composite sample whose cell is in
/// a group without the bit is transparent (its value lies between its cell's corners), so a
/// batch tests its samples with one gather instead of reading their 8 corners each. The grid is
/// 64 times finer than the fine blocks' and leaves out most of the transparent samples of the
/// drawn blocks (measured, see docs/performance.md); it costs a bit per 8 voxels, per table.
#[derive(Debug, PartialEq)]
pub struct DrawnGroups {
    /// Groups along (i, j, k) ([`CellBounds::groups_for`]).
    pub groups: [usize; 3],
    /// Bit `n % 32` of word `n / 32`: group `n`, i fastest.
    pub bits: Vec<u32>,
}

impl DrawnGroups {
    /// The groups of `data` (`dims` voxels) that `lut` may draw, given the drawn fine blocks
    /// (`fine`, over `fine_blocks` blocks): a group lies in one fine block, so only the groups of
    /// drawn blocks read their voxels.
    pub fn build<T: Voxel>(fine: &[bool], fine_blocks: [usize; 3], lut: &ScalarLut, data: &[T], dims: [usize; 3]) -> Self {
        const { assert!(FINE_BLOCK == 4 && super::cell_bounds::CELL_GROUP == 2) };
        let groups = CellBounds::groups_for(dims);
        let [gx, gy, gz] = groups;
        let mut bits = vec![0u32; (gx * gy * gz).div_ceil(32)];
        // Group g lies in fine block g / 2 along each axis; a layer of groups whose layer of fine
        // blocks draws nothing is not read.
        let [fx, fy, _] = fine_blocks;
        let layer_drawn: Vec<bool> = fine.chunks(fx * fy).map(|layer| layer.contains(&true)).collect();
        super::cell_bounds::fold_groups(
            data,
            dims,
            |gk| layer_drawn[gk / 2],
            |gk, lo, hi| {
                for gj in 0..gy {
                    let blocks = &fine[(gk / 2 * fy + gj / 2) * fx..][..fx];
                    for gi in 0..gx {
                        let g = gj * gx + gi;
                        if blocks[gi / 2] && lut.any_visible(lo[g].to_f32(), hi[g].to_f32()) {
                            let n = (gk * gy + gj) * gx + gi;
                            bits[n / 32] |= 1 << (n % 32);
                        }
                    }
                }
            },
        );
        DrawnGroups { groups, bits }
    }
}

impl<T: Voxel> Sampler<'_, T> {
    /// Which of the first `n` lanes' cells (the ones [`Sampler::cells`] finds for `p`) lie in a
    /// drawn group of `groups`, as a bit mask (bit `l`: lane `l`). A sample whose bit is clear is
    /// transparent: its value lies between its cell's corners, all in a hidden group.
    ///
    /// # Panics
    /// If a cell's group lies outside `groups` (groups of another grid).
    #[inline(always)]
    pub fn cells_drawn(&self, groups: &DrawnGroups, p: &[[f32; BATCH]; 3], n: usize, avx2: bool) -> u32 {
        debug_assert!(n <= BATCH);
        // The renderer builds both from one volume; the indices below are checked in any case.
        debug_assert_eq!(groups.groups, CellBounds::groups_for(self.dims), "groups of another grid");
        #[cfg(target_arch = "x86_64")]
        if avx2 && groups.bits.len() < (i32::MAX / 32) as usize {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: callers pass `avx2` only where the CPU has it; the length was checked
            // here, and the kernel checks its indices.
            #[allow(unsafe_code)]
            return unsafe { super::avx2::cells_drawn(&self.geometry, groups, p, n) };
        }
        let _ = avx2;
        let [gx, gy, _] = groups.groups;
        (0..n).fold(0, |mask, l| {
            let group = self.cell_base(p, l).map(|c| c / CELL_GROUP);
            let g = (group[2] * gy + group[1]) * gx + group[0];
            mask | ((groups.bits[g / 32] >> (g % 32)) & 1) << l
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::skip::tests::table;
    use crate::skip::{CellBounds, MinMaxGrid};

    /// The drawn cell groups against a brute-force classification of every group's voxels, and
    /// `Sampler::cells_drawn`, AVX2 and portable, on batches of positions in and around grids
    /// with odd and one-voxel axes (clamped the way the cells are): both give the same lanes,
    /// and every lane left out has a cell whose 8 corners (so its blend too) are transparent.
    /// Both kinds of lane occur.
    #[test]
    fn drawn_groups_are_exact_on_both_paths() {
        use crate::sample::Sampler;
        use crate::voxel::BATCH;
        let mut unit = crate::test_rng::units_f32(99);
        for dims in [[23, 17, 11], [9, 1, 6], [1, 1, 1], [5, 13, 2], [2, 2, 35]] {
            // Values rise along i and j and have a spike, so the table hides some groups and
            // draws others, some of them alone in their block.
            let data: Vec<f32> = (0..dims.iter().product::<usize>())
                .map(|n| if n == 40 { 90.0 } else { ((n % dims[0]) * 4 + (n / dims[0] % dims[1]) * 3) as f32 })
                .collect();
            let grid = MinMaxGrid::build(&data, dims);
            let lut = table(&[(0.0, 0.0), (40.0, 0.0), (41.0, 0.5)], 0.0);
            let visibility = grid.visibility(&lut);
            let groups = visibility.drawn_groups(&grid, &lut, &data, dims);
            assert!(std::ptr::eq(groups, grid.visibility(&lut).built_groups().expect("kept")), "built once");
            let [gx, gy, gz] = CellBounds::groups_for(dims);
            assert_eq!((groups.groups, groups.bits.len()), ([gx, gy, gz], (gx * gy * gz).div_ceil(32)));
            for n in 0..gx * gy * gz {
                let g = [n % gx, n / gx % gy, n / (gx * gy)];
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for (i, &v) in data.iter().enumerate() {
                    let ijk = [i % dims[0], i / dims[0] % dims[1], i / (dims[0] * dims[1])];
                    if (0..3).all(|a| (2 * g[a]..=2 * g[a] + 2).contains(&ijk[a])) {
                        (lo, hi) = (lo.min(v), hi.max(v));
                    }
                }
                assert_eq!(groups.bits[n / 32] >> (n % 32) & 1 == 1, lut.any_visible(lo, hi), "{dims:?} group {g:?}");
            }
            let mut sampler = Sampler::new(&data, dims);
            sampler.use_gathers(true);
            let mut lanes_seen = [0usize; 2];
            for _ in 0..3000 {
                let p: [[f32; BATCH]; 3] =
                    std::array::from_fn(|a| std::array::from_fn(|_| unit() * (dims[a] as f32 + 2.0) - 1.0));
                let n = 1 + (unit() * (BATCH as f32 - 0.01)) as usize;
                let portable = sampler.cells_drawn(groups, &p, n, false);
                let fast = sampler.cells_drawn(groups, &p, n, crate::simd::has_avx2());
                assert_eq!(portable, fast, "{dims:?} {p:?} n {n}");
                assert_eq!(portable >> n, 0, "only the first n lanes");
                let cells = sampler.cells(&p);
                for l in 0..n {
                    let drawn = portable & (1 << l) != 0;
                    lanes_seen[usize::from(drawn)] += 1;
                    if !drawn {
                        for c in 0..8 {
                            let corner = cells.values[c][l];
                            assert!(!lut.any_visible(corner, corner), "{dims:?} lane {l} of {p:?}: corner {corner}");
                        }
                    }
                }
            }
            if dims != [1, 1, 1] {
                assert!(lanes_seen.iter().all(|&a| a > 100), "{dims:?}: {lanes_seen:?}");
            }
        }
    }
}

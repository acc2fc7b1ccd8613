//! The drawn cell groups of a table: per 2x2x2 group of cells, whether any sample in it may be
//! drawn, the composite batches' per-sample skip test.

use crate::sample::Sampler;
use crate::skip::cell_bounds::CELL_GROUP;
use crate::skip::{CellBounds, FINE_BLOCK};
use crate::transfer::ScalarLut;
use crate::voxel::{Voxel, VoxelKind, BATCH};

/// Per group of 2x2x2 cells (the groups of [`CellBounds`]: voxels `2g ..= 2g + 2` along each
/// axis), one bit: may any value of its voxels be drawn? A composite sample whose cell is in
/// a group without the bit is transparent (its value lies between its cell's corners), so a
/// batch tests its samples with one gather instead of reading their 8 corners each. The grid is
/// 64 times finer than the fine blocks' and leaves out most of the transparent samples of the
/// drawn blocks (measured, see docs/performance.md); it costs a bit per 8 voxels, per table.
///
/// Beside it a second bit, "one id": the group is drawn and all its voxels hold one value (only
/// for integer voxels). Every cell of such a group has 8 equal corners, so a classify-first batch
/// whose drawn lanes all lie in such groups reads one corner per lane and takes its entry, as
/// nearest does, instead of gathering 8 corners to find that they agree: the inside of a label
/// region. Both bits come with the same gather.
#[derive(Debug, PartialEq)]
pub struct DrawnGroups {
    /// Groups along (i, j, k) ([`CellBounds::groups_for`]).
    pub groups: [usize; 3],
    /// Group `n` (i fastest): bit `2 (n % 16)` of word `n / 16` is drawn, the next one one-id.
    pub bits: Vec<u32>,
    /// Whether any group has the one-id bit.
    pub one_id: bool,
}

impl DrawnGroups {
    /// The groups of `data` (`dims` voxels) that `lut` may draw, given the drawn fine blocks
    /// (`fine`, over `fine_blocks` blocks): a group lies in one fine block, so only the groups of
    /// drawn blocks read their voxels.
    pub fn build<T: Voxel>(fine: &[bool], fine_blocks: [usize; 3], lut: &ScalarLut, data: &[T], dims: [usize; 3]) -> Self {
        const { assert!(FINE_BLOCK == 4 && super::cell_bounds::CELL_GROUP == 2) };
        let groups = CellBounds::groups_for(dims);
        let [gx, gy, gz] = groups;
        let mut bits = vec![0u32; (gx * gy * gz).div_ceil(16)];
        // A float group's min and max may be equal with a NaN between them (the fold's `<`
        // passes over it), and -0 equals 0 in other bits: only integers get the one-id bit.
        let integer = !matches!(T::KIND, VoxelKind::F32 | VoxelKind::F64);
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
                            let one = u32::from(integer && lo[g] == hi[g]);
                            bits[n / 16] |= (1 | one << 1) << (2 * (n % 16));
                        }
                    }
                }
            },
        );
        let one_id = bits.iter().any(|&w| w & ONE_ID_BITS != 0);
        DrawnGroups { groups, bits, one_id }
    }

    /// Whether group `n` may be drawn.
    #[inline(always)]
    pub fn drawn(&self, n: usize) -> bool {
        self.bits[n / 16] >> (2 * (n % 16)) & 1 == 1
    }

    /// Whether group `n` is drawn and all its voxels hold one value.
    #[inline(always)]
    pub fn single_id(&self, n: usize) -> bool {
        self.bits[n / 16] >> (2 * (n % 16) + 1) & 1 == 1
    }

    /// These groups without the one-id bits: every drawn batch then reads its cells' 8 corners
    /// (the straddling path), the same image.
    pub fn without_one_id(mut self) -> Self {
        for w in &mut self.bits {
            *w &= !ONE_ID_BITS;
        }
        DrawnGroups { one_id: false, ..self }
    }
}

/// The one-id bits of a word of [`DrawnGroups::bits`].
const ONE_ID_BITS: u32 = 0xAAAA_AAAA;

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
        if avx2 && groups.bits.len() < (i32::MAX / 16) as usize {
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
            mask | u32::from(groups.drawn((group[2] * gy + group[1]) * gx + group[0])) << l
        })
    }

    /// [`Sampler::cells_drawn`], and which of those lanes' cells lie in a one-id group
    /// ([`DrawnGroups::single_id`]): `(drawn, one_id)` bit masks, the second within the first. A
    /// one-id lane's cell has 8 equal corners.
    ///
    /// # Panics
    /// As [`Sampler::cells_drawn`].
    #[inline(always)]
    pub fn cells_drawn_one_id(&self, groups: &DrawnGroups, p: &[[f32; BATCH]; 3], n: usize, avx2: bool) -> (u32, u32) {
        debug_assert!(n <= BATCH);
        debug_assert_eq!(groups.groups, CellBounds::groups_for(self.dims), "groups of another grid");
        #[cfg(target_arch = "x86_64")]
        if avx2 && groups.bits.len() < (i32::MAX / 16) as usize {
            debug_assert!(crate::simd::has_avx2());
            // SAFETY: as in cells_drawn.
            #[allow(unsafe_code)]
            return unsafe { super::avx2::cells_drawn_one_id(&self.geometry, groups, p, n) };
        }
        let [gx, gy, _] = groups.groups;
        (0..n).fold((0, 0), |(drawn, one), l| {
            let group = self.cell_base(p, l).map(|c| c / CELL_GROUP);
            let g = (group[2] * gy + group[1]) * gx + group[0];
            (drawn | u32::from(groups.drawn(g)) << l, one | u32::from(groups.single_id(g)) << l)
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
            assert_eq!((groups.groups, groups.bits.len()), ([gx, gy, gz], (gx * gy * gz).div_ceil(16)));
            for n in 0..gx * gy * gz {
                let g = [n % gx, n / gx % gy, n / (gx * gy)];
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for (i, &v) in data.iter().enumerate() {
                    let ijk = [i % dims[0], i / dims[0] % dims[1], i / (dims[0] * dims[1])];
                    if (0..3).all(|a| (2 * g[a]..=2 * g[a] + 2).contains(&ijk[a])) {
                        (lo, hi) = (lo.min(v), hi.max(v));
                    }
                }
                assert_eq!(groups.drawn(n), lut.any_visible(lo, hi), "{dims:?} group {g:?}");
                assert!(!groups.single_id(n), "{dims:?} group {g:?}: float voxels get no one-id bits");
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
            assert!(!groups.one_id, "float voxels get no one-id bits");
        }
    }

    /// The one-id bits of integer label regions against a brute-force check of every group's
    /// voxels (set exactly where the group is drawn and all its voxels are equal), and
    /// `Sampler::cells_drawn_one_id` and `first_corners`, AVX2 and portable, on batches in and
    /// around the grid: the same lanes both ways, the drawn mask `cells_drawn`'s, every one-id
    /// lane's cell with 8 equal corners, and the first corners `cells`' corner 0, in the same bits.
    /// Lanes of one-id groups, of drawn groups that straddle ids and of hidden ones all occur.
    #[test]
    fn one_id_groups_are_exact_on_both_paths() {
        use crate::sample::Sampler;
        use crate::voxel::BATCH;
        let mut unit = crate::test_rng::units_f32(7);
        for dims in [[26, 19, 13], [9, 1, 6], [11, 5, 4], [12, 13, 3]] {
            // Slabs of ids 0 (hidden), 3 and 6 along i, with a few single-voxel specks of 9.
            let data: Vec<u8> = (0..dims.iter().product::<usize>())
                .map(|n| if n % 53 == 7 { 9 } else { [0, 3, 6][(n % dims[0]) / 5 % 3] })
                .collect();
            let grid = MinMaxGrid::build(&data, dims);
            let lut = table(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.5)], 0.0);
            let visibility = grid.visibility(&lut);
            let groups = visibility.drawn_groups(&grid, &lut, &data, dims);
            assert!(groups.one_id, "{dims:?}: one-id groups");
            let [gx, gy, gz] = CellBounds::groups_for(dims);
            for n in 0..gx * gy * gz {
                let g = [n % gx, n / gx % gy, n / (gx * gy)];
                let mut voxels = data.iter().enumerate().filter(|&(i, _)| {
                    let ijk = [i % dims[0], i / dims[0] % dims[1], i / (dims[0] * dims[1])];
                    (0..3).all(|a| (2 * g[a]..=2 * g[a] + 2).contains(&ijk[a]))
                });
                let first = *voxels.next().expect("a voxel").1;
                let one = voxels.all(|(_, &v)| v == first);
                assert_eq!(groups.single_id(n), groups.drawn(n) && one, "{dims:?} group {g:?}");
            }
            let mut lanes_seen = [0usize; 3];
            for gathers in [false, true] {
                let mut sampler = Sampler::new(&data, dims);
                sampler.use_gathers(gathers);
                for _ in 0..2000 {
                    let p: [[f32; BATCH]; 3] =
                        std::array::from_fn(|a| std::array::from_fn(|_| unit() * (dims[a] as f32 + 2.0) - 1.0));
                    let n = 1 + (unit() * (BATCH as f32 - 0.01)) as usize;
                    let portable = sampler.cells_drawn_one_id(groups, &p, n, false);
                    let fast = sampler.cells_drawn_one_id(groups, &p, n, crate::simd::has_avx2());
                    assert_eq!(portable, fast, "{dims:?} {p:?} n {n}");
                    let (drawn, one) = portable;
                    assert_eq!(drawn, sampler.cells_drawn(groups, &p, n, false), "{dims:?} {p:?} n {n}");
                    assert_eq!(one & !drawn, 0, "one-id lanes are drawn");
                    let cells = sampler.cells(&p);
                    let firsts = sampler.first_corners(&p);
                    for l in 0..BATCH {
                        assert_eq!(firsts[l].to_bits(), cells.values[0][l].to_bits(), "{dims:?} lane {l} of {p:?}");
                    }
                    for l in 0..n {
                        let kind = if one & (1 << l) != 0 {
                            0
                        } else if drawn & (1 << l) != 0 {
                            1
                        } else {
                            2
                        };
                        lanes_seen[kind] += 1;
                        if kind == 0 {
                            assert!(cells.uniform(l), "{dims:?} lane {l} of {p:?}: {:?}", cells.lane(l).values);
                        }
                    }
                }
            }
            assert!(lanes_seen.iter().all(|&a| a > 100), "{dims:?}: {lanes_seen:?}");
        }
        let floats: Vec<f32> = vec![3.0; 27];
        let grid = MinMaxGrid::build(&floats, [3, 3, 3]);
        let lut = table(&[(0.0, 0.5), (100.0, 0.5)], 0.0);
        assert!(!grid.visibility(&lut).drawn_groups(&grid, &lut, &floats, [3, 3, 3]).one_id, "float voxels");
    }
}

//! Classify-first label fields without gradients read one corner per lane where a batch's drawn
//! cells all lie in one-id cell groups (`DrawnGroups::one_id`), and the 8 corners elsewhere. A
//! field of single-id boxes, a boundary plane between two of them and single-voxel specks
//! renders to the same bits with the one-id bits and without them (every drawn batch then takes
//! the straddling path), as with SIMD off; down an index axis the opacity is the closed form.

use std::sync::Arc;

use voxray_core::plan::LayerPlan;
use voxray_core::skip::{DrawnGroups, MinMaxGrid, SkipCache};
use voxray_core::transfer::MissingLabel;
use voxray_core::{
    Classifier, ClassifyOrder, Grid, Interpolation, LabelTable, Layer, RenderSettings, SceneOptions, Volume, VolumeProperty,
    VoxelSlice,
};

use crate::simd::{down_camera, oblique_camera, settings, Diffs, Pixels};

const DIMS: [usize; 3] = [40, 36, 30];

/// Each box's id and voxel ranges (inclusive); later boxes overwrite earlier ones.
const BOXES: [(u8, [[usize; 2]; 3]); 3] =
    [(1, [[4, 15], [5, 30], [6, 23]]), (2, [[16, 33], [5, 30], [6, 23]]), (3, [[10, 28], [12, 24], [24, 27]])];

/// Opacity of ids 2 and 3 (faint: the closed form stays well below early termination).
const ALPHA: [f32; 2] = [0.05, 0.1];

/// [`BOXES`] over background 0, with a speck of id 4 at every 97th voxel of box 1.
fn field() -> Vec<u8> {
    let mut out = vec![0u8; DIMS.iter().product()];
    for (id, range) in BOXES {
        for k in range[2][0]..=range[2][1] {
            for j in range[1][0]..=range[1][1] {
                for i in range[0][0]..=range[0][1] {
                    let n = i + DIMS[0] * (j + DIMS[1] * k);
                    out[n] = if id == 1 && n % 97 == 0 { 4 } else { id };
                }
            }
        }
    }
    out
}

fn render(volume: &Volume<'_>, property: &VolumeProperty, settings: &RenderSettings, cache: &SkipCache) -> Pixels {
    let layer = Layer { skip: Some(cache), ..Layer::new(volume.clone(), property.clone()) };
    voxray_cpu::render_scene(&[layer], settings, &SceneOptions::default(), Some(2)).expect("render").rgba
}

#[test]
fn one_id_groups_give_the_same_bits_as_the_straddling_path() {
    let data = field();
    let volume = Volume::new(Grid::new(DIMS), VoxelSlice::U8(&data)).expect("volume");
    let table = LabelTable::new(
        vec![
            (0, [0.0; 4]),
            (1, [0.9, 0.2, 0.1, 0.3]),
            (2, [0.2, 0.8, 0.3, ALPHA[0]]),
            (3, [0.1, 0.3, 0.9, ALPHA[1]]),
            (4, [1.0, 1.0, 0.2, 0.9]),
        ],
        MissingLabel::Hidden,
    )
    .expect("valid");
    let mut property = VolumeProperty::new(Classifier::Labels(table));
    property.classify_order = ClassifyOrder::ClassifyFirst;
    property.interpolation = Interpolation::Linear;
    let size = (33, 29);
    let bounds = volume.grid.world_bounds();
    let cameras =
        [("oblique", oblique_camera(bounds, size.0 as f64 / size.1 as f64), Some(0.6)), ("down -z", down_camera(bounds), None)];
    let mut diffs = Diffs::default();
    for (name, camera, step) in &cameras {
        let s = settings(camera, size, *step);
        let with_bits = SkipCache::default();
        let image = render(&volume, &property, &s, &with_bits);
        diffs.expect_drawn(name, &image);

        // The groups that render built: both kinds of drawn group occur.
        let lut = LayerPlan::new(&volume, &property, &s).expect("plan").table.build().expect("table");
        let grid = with_bits.grid(&data, DIMS);
        let visibility = grid.visibility(&lut);
        let groups = visibility.built_groups().expect("built by the render");
        assert!(groups.one_id, "{name}: one-id groups");
        let all = groups.groups.iter().product::<usize>();
        let ones = (0..all).filter(|&n| groups.single_id(n)).count();
        let straddling = (0..all).filter(|&n| groups.drawn(n) && !groups.single_id(n)).count();
        assert!(ones > 100 && straddling > 100, "{name}: {ones} one-id groups, {straddling} straddling");

        // The same table's groups without the bits, kept in a fresh cache before its render.
        let bare = Arc::new(MinMaxGrid::build(&data, DIMS));
        let bare_visibility = bare.visibility(&lut);
        let without = DrawnGroups::build(&bare_visibility.fine, bare.finest().blocks, &lut, &data, DIMS).without_one_id();
        bare_visibility.keep_drawn_groups(without).expect("no groups yet");
        let straddling_path = render(&volume, &property, &s, &SkipCache::with_grid(bare.clone()));
        assert!(!bare.visibility(&lut).built_groups().expect("kept").one_id, "{name}: the render kept the bare groups");
        diffs.compare(&format!("{name}: without the one-id bits"), size.0, &image, &straddling_path);
        let portable =
            voxray_cpu::render(&volume, &property, &RenderSettings { simd: false, ..s.clone() }, Some(2)).expect("render");
        diffs.compare(&format!("{name}: SIMD off"), size.0, &image, &portable.rgba);

        if name.starts_with("down") {
            // The centre ray runs down (19.5, 17.5) at whole k: 4 samples of id 3 and 18 of id 2,
            // each its id's opacity (unit steps, unit opacity distance); the samples on a box's
            // lowest layer have all their weight there.
            let expected = 1.0 - (1.0 - ALPHA[1]).powi(4) * (1.0 - ALPHA[0]).powi(18);
            let centre = image[(size.1 / 2) * size.0 + size.0 / 2];
            assert!((centre[3] - expected).abs() < 1e-4, "{name}: alpha {} against {expected}", centre[3]);
        }
    }
    diffs.finish();
}

//! Parity on real data: the VTK textbook frog's tissue labels (tests/data/vtk-frogtissue-labels),
//! subsampled to 125x118x68, with the colours of its table and a hashed fallback for the stray
//! ids. Skipped, with a message, when the data folder is not there (a failure under CI).

use crate::common::*;
use std::io::Read;
use voxray_core::{Classifier, ClassifyOrder, Grid, LabelTable, MissingLabel, Volume, VolumeProperty, VoxelSlice};

/// The MetaImage header's `key = value` lines.
fn header(text: &str, key: &str) -> String {
    text.lines().find_map(|l| l.split_once('=').filter(|(k, _)| k.trim() == key).map(|(_, v)| v.trim().to_string())).expect(key)
}

#[test]
fn frog_tissue_labels() {
    let Some(dir) = data_dir("vtk-frogtissue-labels") else { return };
    let mhd = std::fs::read_to_string(dir.join("frogtissue.mhd")).expect("frogtissue.mhd");
    let mut r = gpu_or_skip!();
    let dims: Vec<usize> = header(&mhd, "DimSize").split_whitespace().map(|v| v.parse().expect("dim")).collect();
    let spacing: Vec<f64> = header(&mhd, "ElementSpacing").split_whitespace().map(|v| v.parse().expect("spacing")).collect();
    assert_eq!(header(&mhd, "ElementType"), "MET_UCHAR");
    let compressed = std::fs::read(dir.join(header(&mhd, "ElementDataFile"))).expect("zraw");
    let mut full = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    // The header's CompressedDataSize is not exact (README): read the zlib stream to its end.
    flate2::read::ZlibDecoder::new(&compressed[..]).read_to_end(&mut full).expect("zlib");
    assert_eq!(full.len(), dims[0] * dims[1] * dims[2]);

    // Every 4th voxel in x and y, every 2nd in z (labels are subsampled, never averaged).
    let step = [4, 4, 2];
    let small = [dims[0].div_ceil(step[0]), dims[1].div_ceil(step[1]), dims[2].div_ceil(step[2])];
    let mut data = Vec::with_capacity(small[0] * small[1] * small[2]);
    for k in 0..small[2] {
        for j in 0..small[1] {
            for i in 0..small[0] {
                data.push(full[(i * step[0]) + (j * step[1]) * dims[0] + (k * step[2]) * dims[0] * dims[1]]);
            }
        }
    }
    let mut grid = Grid::new(small);
    grid.spacing = [spacing[0] * step[0] as f64, spacing[1] * step[1] as f64, spacing[2] * step[2] as f64];

    let csv = std::fs::read_to_string(dir.join("frogtissue_labels.csv")).expect("csv");
    let entries: Vec<(i64, [f32; 4])> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let id: i64 = f[0].parse().expect("id");
            let c = |n: usize| f[n].trim().parse::<f32>().expect("rgb") / 255.0;
            // Skin (id 14 in this table) translucent, the organs more opaque, background hidden.
            let alpha = match id {
                0 => 0.0,
                14 => 0.05,
                _ => 0.4,
            };
            (id, [c(3), c(4), c(5), alpha])
        })
        .collect();
    let table = LabelTable::new(entries, MissingLabel::HashedColor { opacity: 0.4 }).expect("table");
    let volume = Volume::new(grid, VoxelSlice::U8(&data)).expect("volume");
    let mut property = VolumeProperty::new(Classifier::Labels(table));
    property.classify_order = ClassifyOrder::ClassifyFirst;
    property.shading.enabled = true;
    let mut settings = settings(&volume, 96);
    settings.camera = camera(&volume, 20.0, -60.0);
    check_parity("frog labels (125x118x68)", &mut r, &volume, &property, &settings);
    property.interpolation = voxray_core::Interpolation::SmoothLabels;
    check_parity("frog smooth labels", &mut r, &volume, &property, &settings);
}

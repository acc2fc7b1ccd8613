//! Parity on real data: the VTK textbook frog's tissue labels (tests/data/vtk-frogtissue-labels),
//! subsampled to 125x118x68, with the colours of its table and a hashed fallback for the stray
//! ids. Skipped, with a message, when the data folder is not there (a failure under CI).

use crate::common::*;
use voxray_core::{Classifier, ClassifyOrder, Grid, LabelTable, MissingLabel, Volume, VolumeProperty, VoxelSlice};

#[test]
fn frog_tissue_labels() {
    let Some(frog) = frog_labels() else { return };
    let mut r = gpu_or_skip!();
    let mut grid = Grid::new(frog.dims);
    grid.spacing = frog.spacing;
    let (data, entries) = (frog.data, frog.entries);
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

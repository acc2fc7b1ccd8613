"""Derives the small label field that the CT overlay example draws over the CT angiogram.

Not a clinical segmentation: the CT is shrunk by 2 in every axis (so the labels live on their own,
coarser grid, as segmentations often do) and split by SimpleITK's three-level Otsu thresholds into
"soft tissue" (1) and "vessels and bone" (2). The output is committed as
``examples/data/CT_AVM_labels.nii.gz`` with ``CT_AVM_labels.txt``; rerun this script to remake it.

Run: python examples/make_ct_labels.py
"""

from pathlib import Path

import numpy as np
import SimpleITK as sitk

DATA = Path(__file__).resolve().parent / "data"


def main() -> None:
    ct = sitk.ReadImage(str(DATA / "CT_AVM.nii.gz"))
    small = sitk.BinShrink(ct, [2, 2, 2])
    otsu = sitk.OtsuMultipleThresholdsImageFilter()
    otsu.SetNumberOfThresholds(3)
    classes = sitk.GetArrayFromImage(otsu.Execute(small))
    labels = np.zeros_like(classes, dtype=np.uint8)
    labels[classes == 2] = 1
    labels[classes == 3] = 2
    out = sitk.GetImageFromArray(labels)
    out.CopyInformation(small)
    sitk.WriteImage(out, str(DATA / "CT_AVM_labels.nii.gz"), useCompression=True)
    # index,name,R,G,B,A (0-255): soft tissue barely there, vessels and bone strong.
    (DATA / "CT_AVM_labels.txt").write_text(
        "0,background,0,0,0,0\n1,soft tissue,230,190,150,6\n2,vessels and bone,220,40,40,160\n"
    )
    print(f"thresholds {otsu.GetThresholds()}; wrote {DATA / 'CT_AVM_labels.nii.gz'} {small.GetSize()}")


if __name__ == "__main__":
    main()

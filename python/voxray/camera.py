"""A camera with VTK's conventions (``vtkCamera``)."""

from __future__ import annotations

from typing import Sequence

from . import _core
from .errors import VoxrayError

__all__ = ["Camera"]


class Camera(_core.Camera):
    """A camera with VTK's conventions: position, focal point, view up, vertical view angle.

    Parameters
    ----------
    position, focal_point, view_up : (x, y, z)
        World coordinates; the view direction is ``focal_point - position``.
    view_angle : float
        Full vertical field of view in degrees (perspective).
    parallel_projection : bool
        Orthographic projection; ``parallel_scale`` is then half the view height in world units.

    Notes
    -----
    Methods ``reset(bounds, aspect)``, ``azimuth``, ``elevation``, ``roll``, ``zoom``, ``dolly`` and
    ``orthogonalize_view_up`` do what vtkCamera's and vtkRenderer.ResetCamera do.

    Examples
    --------
    >>> cam = Camera()
    >>> cam.azimuth(90)
    >>> [round(v, 6) for v in cam.position]
    [1.0, 0.0, 0.0]
    """

    @classmethod
    def looking_at(cls, bounds: Sequence[float], *, aspect: float = 1.0, azimuth: float = 0.0, elevation: float = 0.0,
                   roll: float = 0.0, zoom: float = 1.0, dolly: float = 1.0, parallel: bool = False,
                   anatomical: bool = False) -> "Camera":
        """VTK's default view of ``bounds``: ResetCamera, then azimuth, elevation (with the view
        up kept orthogonal), roll, zoom and dolly.

        With ``anatomical`` (a patient's LPS world, :attr:`voxray.Volume.anatomical`), 3D Slicer's
        default view instead of VTK's: Slicer's camera node starts at RAS ``(0, 500, 0)`` looking
        at the origin with view up ``(0, 0, 1)`` (vtkMRMLCameraNode), that is from the patient's
        anterior (the face) with superior up; in LPS the camera is on the ``-y`` side. ResetCamera
        then centres it on the bounds, keeping that direction.

        Examples
        --------
        >>> cam = Camera.looking_at((0, 63, 0, 63, 0, 31))
        >>> [round(v, 3) for v in cam.position]
        [31.5, 31.5, 197.74]
        >>> front = Camera.looking_at((0, 63, 0, 63, 0, 31), anatomical=True)
        >>> [round(v, 3) for v in front.position], [round(v, 3) for v in front.view_up]
        ([31.5, -150.74, 15.5], [0.0, 0.0, 1.0])
        """
        if anatomical:
            cam = cls(position=(0.0, -1.0, 0.0), focal_point=(0.0, 0.0, 0.0), view_up=(0.0, 0.0, 1.0),
                      parallel_projection=parallel)
        else:
            cam = cls(parallel_projection=parallel)
        cam.reset(list(bounds), aspect)
        return cam.orbit(azimuth=azimuth, elevation=elevation, roll=roll, zoom=zoom, dolly=dolly)

    def orbit(self, *, azimuth: float = 0.0, elevation: float = 0.0, roll: float = 0.0, zoom: float = 1.0,
              dolly: float = 1.0) -> "Camera":
        """Applies azimuth, elevation (keeping the view up orthogonal), roll, zoom and dolly, in that
        order, as VTK users chain them; returns the camera.

        Examples
        --------
        >>> [round(v, 6) for v in Camera().orbit(azimuth=90).position]
        [1.0, 0.0, 0.0]
        """
        if azimuth:
            self.azimuth(azimuth)
        if elevation:
            self.elevation_orthogonal(elevation)
        if roll:
            self.roll(roll)
        # A zoom or dolly the camera cannot take fails on the angle or distance it would give:
        # name the argument the user wrote.
        for name, factor, apply in (("zoom", zoom, self.zoom), ("dolly", dolly, self.dolly)):
            if factor != 1.0:
                try:
                    apply(factor)
                    self.validate()
                except VoxrayError as exc:
                    raise VoxrayError(f"{name}={factor:g}: {exc}") from None
        return self

    def copy(self) -> "Camera":
        return Camera(position=self.position, focal_point=self.focal_point, view_up=self.view_up,
                      view_angle=self.view_angle, parallel_projection=self.parallel_projection,
                      parallel_scale=self.parallel_scale)

    def __repr__(self) -> str:
        p = ", ".join(f"{v:.4g}" for v in self.position)
        f = ", ".join(f"{v:.4g}" for v in self.focal_point)
        u = ", ".join(f"{v:.4g}" for v in self.view_up)
        kind = f"parallel_scale={self.parallel_scale:.4g}" if self.parallel_projection else f"view_angle={self.view_angle:.4g}"
        return f"Camera(position=({p}), focal_point=({f}), view_up=({u}), {kind})"

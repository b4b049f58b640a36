"""Non-destructive edits of a shot's viseme track, written only into ``edits.usda``.

Every edit goes through the stage's edit target set to the edits layer, so
the generated ``track.usda`` is never touched and regenerating the line keeps
the edits. An edit is checked against the composed track before it is saved
(the edits layer is left as it was when the result would be invalid), and
the shot is re-baked after each saved edit::

    editor = ShotEditor("shot/shot.usda")
    editor.retime("w001_p00", start=0.52)
    editor.delete("w002_p01")
    editor.save()
"""

from __future__ import annotations

import os
import re
from dataclasses import replace

from pxr import Sdf, Usd

from .. import schema
from ..errors import EditError
from ..expressions import ExpressionKey
from ..visemes.markers import VisemeMarker
from .bake import BakeResult, bake, check_markers
from .layers import save_layer
from .shot import TRACK_PRIM, ShotPaths, open_shot
from .track_prims import ComposedTrack, read_track, write_expression_key, write_marker

_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class ShotEditor:
    """Edits of one shot, collected in memory and saved together with :meth:`save`."""

    def __init__(self, shot: str | os.PathLike[str]) -> None:
        self.paths = ShotPaths.of(shot)
        self.stage = open_shot(self.paths.shot)
        edits = self.stage.GetLayerStack(includeSessionLayers=False)
        matching = [layer for layer in edits if layer.realPath and os.path.samefile(layer.realPath, self.paths.edits)]
        if not matching:
            raise EditError(f"{self.paths.shot} does not sublayer {self.paths.edits.name}")
        self.layer: Sdf.Layer = matching[0]
        self.stage.SetEditTarget(Usd.EditTarget(self.layer))

    # -- queries -----------------------------------------------------------
    def track(self) -> ComposedTrack:
        """The composed track as it stands with the unsaved edits."""
        return read_track(self.stage, generated_layer=str(self.paths.track.resolve()))

    def _marker_prim(self, name: str) -> Usd.Prim:
        prim = self.stage.GetPrimAtPath(TRACK_PRIM.AppendChild(name)) if _IDENTIFIER.match(name) else None
        if not prim or prim.GetTypeName() != schema.VISEME_MARKER:
            known = [c.marker.name for c in self.track().markers]
            close = [n for n in known if n.split("_")[0] == name.split("_")[0]][:8]
            hint = f"; markers of the same word: {', '.join(close)}" if close else ""
            raise EditError(f"no marker named {name!r} on the track{hint}")
        return prim

    # -- edits -------------------------------------------------------------
    def retime(self, name: str, start: float | None = None, duration: float | None = None, trim: bool = False) -> None:
        """Move a marker and/or change how long it is held.

        With ``trim`` the neighbours it would overlap are shortened to make
        room (their overrides go into the edits layer too); without it an
        overlap is reported by :meth:`save`.
        """
        prim = self._marker_prim(name)
        if start is not None:
            if start < 0:
                raise EditError(f"start must be >= 0 s; got {start}")
            prim.GetAttribute("start").Set(float(start))
        if duration is not None:
            if duration <= 0:
                raise EditError(f"duration must be > 0 s; got {duration} (delete the marker instead)")
            prim.GetAttribute("duration").Set(float(duration))
        if trim:
            self._trim_neighbours(name)

    def _trim_neighbours(self, name: str) -> None:
        baked = [m for m in self.track().active_markers() if m.reduction != "dropped" and m.duration > 0]
        moved = next(m for m in baked if m.name == name)
        end = moved.start + moved.duration
        for other in baked:
            if other.name == name:
                continue
            other_end = other.start + other.duration
            if other.start < moved.start < other_end:
                self._marker_prim(other.name).GetAttribute("duration").Set(moved.start - other.start)
            elif moved.start <= other.start < end:
                if other_end <= end:
                    raise EditError(f"{name} would cover all of {other.name}; delete {other.name} instead")
                other_prim = self._marker_prim(other.name)
                other_prim.GetAttribute("start").Set(end)
                other_prim.GetAttribute("duration").Set(other_end - end)

    def delete(self, name: str) -> None:
        """Deactivate a marker (it stays in the generated layer; ``restore`` brings it back)."""
        self._marker_prim(name).SetActive(False)

    def restore(self, name: str) -> None:
        """Undo a delete, and un-drop a marker the reduction pass dropped."""
        path = TRACK_PRIM.AppendChild(name)
        spec = self.layer.GetPrimAtPath(path)
        if spec is not None and spec.HasInfo("active"):
            spec.ClearInfo("active")
        prim = self._marker_prim(name)
        if prim.GetAttribute("reduction").Get() == "dropped":
            prim.GetAttribute("reduction").Set("kept")
            prim.GetAttribute("reason").Set("restored by hand")

    def replace_viseme(self, name: str, viseme: str) -> None:
        """Show a different viseme for a marker."""
        self._marker_prim(name).GetAttribute("viseme").Set(viseme)

    def set_intensity(self, name: str, intensity: float) -> None:
        """Scale a marker's articulation (0 = none, 1 = full)."""
        if not 0.0 <= intensity <= 1.0:
            raise EditError(f"intensity must be within 0..1; got {intensity}")
        self._marker_prim(name).GetAttribute("intensity").Set(float(intensity))

    def insert(self, marker: VisemeMarker) -> None:
        """Define a new marker in the edits layer."""
        if not _IDENTIFIER.match(marker.name):
            raise EditError(f"marker name {marker.name!r} is not a valid USD identifier")
        if self.stage.GetPrimAtPath(TRACK_PRIM.AppendChild(marker.name)):
            raise EditError(f"a prim named {marker.name!r} is already on the track")
        if marker.duration <= 0 or marker.start < 0:
            raise EditError(f"an inserted marker needs start >= 0 and duration > 0; got {marker.start}, {marker.duration}")
        write_marker(self.layer, replace(marker, reduction="inserted", reason=marker.reason or "inserted by hand"))

    def add_expression(self, key: ExpressionKey) -> None:
        """Add a hand-set expression key (a smile, a brow raise, ...)."""
        if not _IDENTIFIER.match(key.name):
            raise EditError(f"expression key name {key.name!r} is not a valid USD identifier")
        if self.stage.GetPrimAtPath(TRACK_PRIM.AppendChild(key.name)):
            raise EditError(f"a prim named {key.name!r} is already on the track")
        if key.duration <= 0 or key.start < 0 or not 0.0 <= key.weight <= 1.0:
            raise EditError(f"expression key needs start >= 0, duration > 0, weight 0..1; got {key}")
        write_expression_key(self.layer, replace(key, origin="manual"))

    # -- saving ------------------------------------------------------------
    def save(self, rebake: bool = True) -> BakeResult | None:
        """Check the composed result, write ``edits.usda`` atomically, re-bake.

        On an invalid result (overlap, unknown viseme, ...) the error is
        raised and the edits layer on disk is left unchanged.
        """
        check_markers(self.track())
        save_layer(self.layer, self.paths.edits)
        return bake(self.paths.shot) if rebake else None


def unique_name(stage: Usd.Stage, stem: str) -> str:
    """``stem`` or ``stem_2``, ``stem_3`` ... : the first name free under the track."""
    candidate, counter = stem, 1
    while stage.GetPrimAtPath(TRACK_PRIM.AppendChild(candidate)):
        counter += 1
        candidate = f"{stem}_{counter}"
    return candidate

"""The ``--joint-map`` option: which robot joint each of the data's columns is.

One meaning wherever the option appears (``lsdp export``/``publish`` with
``--urdf``, ``lsdp train``/``compare``/``segment``/``replay`` reading bags,
``lsdp serve``): **the data's joint names -> the robot's joints**.

* ``"data_a=robot_a,data_b=robot_b"``: the column named ``data_a`` in the
  data (a model file, a bag's JointState names, a CSV header) is the robot's
  joint ``robot_a``. Joints the map does not name keep their own name.
* ``"robot_a,robot_b"``: a plain list, the robot's (URDF's) joints in the
  data's column order (for data without usable names; ``--urdf`` only).
* a path to a JSON file holding either form (an object or a list).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["parse_joint_map"]


def parse_joint_map(spec: str | Mapping[str, str] | Sequence[str] | None) -> dict[str, str] | list[str] | None:
    """Parse a ``--joint-map`` option.

    Parameters
    ----------
    spec : str, mapping, sequence or None
        ``"rec_a=urdf_a,rec_b=urdf_b"`` (recording name = URDF joint name, in
        recording order), ``"urdf_a,urdf_b"`` (URDF joint names in recording
        order), a path to a JSON file holding either form, or an already
        parsed mapping / sequence.

    Returns
    -------
    dict, list or None
        What :func:`load_robot` accepts as ``joint_map``.
    """
    if spec is None or isinstance(spec, Mapping):
        return None if spec is None else {str(k): str(v) for k, v in spec.items()}
    if not isinstance(spec, str):
        return [str(s) for s in spec]
    text = spec.strip()
    if text.endswith(".json") or (os.path.sep in text and Path(text).is_file()):
        try:
            data = json.loads(Path(text).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"{text}: cannot read the joint map ({err})") from None
        if not isinstance(data, (dict, list)):
            raise ValueError(f"{text}: a joint map must be a JSON object or list, got {type(data).__name__}")
        return parse_joint_map(data)  # type: ignore[arg-type]
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ValueError("empty joint map: expected 'recording_name=urdf_joint,...' or 'urdf_joint,...'")
    if all("=" in s for s in items):
        pairs = [s.split("=", 1) for s in items]
        return {a.strip(): b.strip() for a, b in pairs}
    if any("=" in s for s in items):
        raise ValueError(f"joint map {spec!r}: mix of 'a=b' and plain names; use one form")
    return items

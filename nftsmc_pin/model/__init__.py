"""Robots: loading and checking a URDF, its dynamics, perturbed plants, robots by name.

* :mod:`.loader`: :func:`load_model` (the checks of :mod:`.urdf_checks`, locked joints);
* :mod:`.mesh_paths`: the one resolver of mesh files, confined to the robot's folders;
* :mod:`.dynamics`: M, C, G from Pinocchio;
* :mod:`.perturb`: plants that differ from the nominal model (mass scale, payload);
* :mod:`.robots`: example-robot-data's robots by name;
* :mod:`.configuration`: unit (cos, sin) pairs of continuous joints, and their angles;
* :mod:`.cache`: models loaded once per process, keyed by the file's content.
"""

from .loader import check_xml, load_model, load_unlocked, lock_configuration, read_unlocked

__all__ = ["check_xml", "load_model", "load_unlocked", "lock_configuration", "read_unlocked"]

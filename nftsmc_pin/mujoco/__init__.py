"""MuJoCo as the plant (the optional extra ``mujoco``): imported only where it is used.

* :mod:`.plant`: :class:`~.plant.MujocoPlant`, a URDF or MJCF robot compiled by MuJoCo;
* :mod:`.urdf`: the URDF made ready for MuJoCo's compiler;
* :mod:`.loop`: the closed loop with MuJoCo stepping the robot, from the run core.
"""

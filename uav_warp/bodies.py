"""Per-env views of the Newton model and state that the kernels take as ``@wp.struct`` bundles.

* :class:`FreeBodies`: which body of the model is env e's UAV (or platform), and where its free joint's
  coordinates start in ``joint_q`` (7: position, quaternion xyzw) and ``joint_qd`` (6: COM linear, angular velocity;
  world frame). Read from the finalized model by label and world (:meth:`uav_warp.world.World._index_bodies`).
* :class:`BodyStates`: the arrays of one ``newton.State`` that the kernels read and write.
* :class:`BodyInertials`: the Newton model's inertial arrays that a drawn airframe writes.
"""

from __future__ import annotations

import newton
import warp as wp

from .cfg_struct import bundle


@wp.struct
class FreeBodies:
    """Per-env index of one free body and of its joint's first coordinates (N,) each."""

    body: wp.array[wp.int32]
    q_start: wp.array[wp.int32]
    qd_start: wp.array[wp.int32]


@wp.struct
class BodyStates:
    """Body and joint coordinates of one Newton state, and its body wrenches (world frame)."""

    body_q: wp.array[wp.transform]
    body_qd: wp.array[wp.spatial_vector]
    body_f: wp.array[wp.spatial_vector]
    joint_q: wp.array[float]
    joint_qd: wp.array[float]


@wp.struct
class BodyInertials:
    """The Newton model's per-body mass, inertia (body frame, about the COM) and centre of mass (body frame)."""

    mass: wp.array[float]
    inv_mass: wp.array[float]
    inertia: wp.array[wp.mat33]
    inv_inertia: wp.array[wp.mat33]
    com: wp.array[wp.vec3]


def body_states(state: newton.State) -> BodyStates:
    return bundle(BodyStates, body_q=state.body_q, body_qd=state.body_qd, body_f=state.body_f, joint_q=state.joint_q,
                  joint_qd=state.joint_qd)


def body_inertials(model: newton.Model) -> BodyInertials:
    return bundle(BodyInertials, mass=model.body_mass, inv_mass=model.body_inv_mass, inertia=model.body_inertia,
                  inv_inertia=model.body_inv_inertia, com=model.body_com)


@wp.func
def body_pose(s: BodyStates, bodies: FreeBodies, e: int) -> wp.transform:
    """Env ``e``'s body pose (origin = COM; world frame)."""
    return s.body_q[bodies.body[e]]


@wp.func
def body_twist(s: BodyStates, bodies: FreeBodies, e: int) -> wp.spatial_vector:
    """Env ``e``'s body velocity (COM linear, angular; world frame)."""
    return s.body_qd[bodies.body[e]]


@wp.func
def write_free_body(s: BodyStates, bodies: FreeBodies, e: int, pose: wp.transform, lin_vel: wp.vec3,
                    ang_vel: wp.vec3):
    """Write env ``e``'s free body pose (origin = COM) and world-frame velocity into body and joint coordinates."""
    b = bodies.body[e]
    qs = bodies.q_start[e]
    qds = bodies.qd_start[e]
    s.body_q[b] = pose
    s.body_qd[b] = wp.spatial_vector(lin_vel, ang_vel)
    p = wp.transform_get_translation(pose)
    r = wp.transform_get_rotation(pose)
    for i in range(3):
        s.joint_q[qs + i] = p[i]
        s.joint_qd[qds + i] = lin_vel[i]
        s.joint_qd[qds + 3 + i] = ang_vel[i]
    for i in range(4):
        s.joint_q[qs + 3 + i] = r[i]


__all__ = ["BodyInertials", "BodyStates", "FreeBodies", "body_inertials", "body_pose", "body_states", "body_twist",
           "write_free_body"]

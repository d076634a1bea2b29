"""Warp kernels of the masked reset: one launch per piece of state, taking the [N] bool mask of the envs
that reset, in place of one torch op per buffer.

A policy step resets by mask at every step (no host sync, fixed shapes), so whatever the reset costs is
paid at every step, and on a GPU the loop is bound by the host's launches: a piece written with a dozen
`torch.where` / `masked_fill_` writes cost a dozen launches, these cost one. They only copy and fill
(no arithmetic), so their results are those of the torch writes bit for bit, on the CPU as on a GPU.
"""

from __future__ import annotations

import warp as wp


@wp.kernel(enable_backward=False)
def place_terrain_masked_kernel(mask: wp.array(dtype=wp.bool), ref: wp.array(dtype=wp.int64),
                                box_pos: wp.array3d(dtype=wp.float32), box_size: wp.array3d(dtype=wp.float32),
                                box_rbound: wp.array2d(dtype=wp.float32), sized_boxes: int,
                                box_geoms: wp.array(dtype=wp.int64), floor_geom: int, floor_height: float,
                                geom_pos: wp.array3d(dtype=wp.float32), geom_size: wp.array3d(dtype=wp.float32),
                                geom_aabb: wp.array4d(dtype=wp.float32), geom_rbound: wp.array2d(dtype=wp.float32),
                                geom_xpos: wp.array3d(dtype=wp.float32)):
    """Per env of `mask`: the terrain boxes of its reference `ref[b]` from the per-reference tables [R, K]
    (TrackedGo2._terrain_tables), as Go2Sim.set_terrain writes them: the first `sized_boxes` get their
    position, size, bounding box and radius, the others (parked) their position only; the floor plane at
    `floor_height`; the world poses of these static geoms equal to their local ones."""
    b = wp.tid()
    if not mask[b]:
        return
    r = ref[b]
    for i in range(box_geoms.shape[0]):
        g = box_geoms[i]
        for j in range(3):
            geom_pos[b, g, j] = box_pos[r, i, j]
            geom_xpos[b, g, j] = box_pos[r, i, j]
        if i < sized_boxes:
            for j in range(3):
                geom_size[b, g, j] = box_size[r, i, j]
                geom_aabb[b, g, 0, j] = 0.0
                geom_aabb[b, g, 1, j] = box_size[r, i, j]
            geom_rbound[b, g] = box_rbound[r, i]
    geom_pos[b, floor_geom, 2] = floor_height
    for j in range(3):
        geom_xpos[b, floor_geom, j] = geom_pos[b, floor_geom, j]


@wp.kernel(enable_backward=False)
def controller_reset_masked_kernel(mask: wp.array(dtype=wp.bool), foot_pos: wp.array3d(dtype=wp.float32),
                                   qp_active_set: wp.array(dtype=wp.int64),
                                   time_in_state: wp.array2d(dtype=wp.float32), started: wp.array(dtype=wp.bool),
                                   last_forces: wp.array3d(dtype=wp.float32), landed: wp.array2d(dtype=wp.bool),
                                   liftoff_pos: wp.array3d(dtype=wp.float32), liftoff_set: wp.array(dtype=wp.bool)):
    """Per env of `mask`: the Warp controller's state as a new episode starts (WarpLocoJumpController.reset):
    no QP warm start, gait timers at 0, not started, no last forces, every foot landed, the swing lift-off
    points at the feet `foot_pos` [B, 4, 3] (world)."""
    b = wp.tid()
    if not mask[b]:
        return
    qp_active_set[b] = wp.int64(0)
    started[b] = False
    liftoff_set[b] = True
    for leg in range(4):
        time_in_state[b, leg] = 0.0
        landed[b, leg] = True
        for j in range(3):
            last_forces[b, leg, j] = 0.0
            liftoff_pos[b, leg, j] = foot_pos[b, leg, j]

# mypy: disable-error-code="attr-defined,index,misc"
# (mypy reads Warp's kernel annotations as Python types: wp.tid() and array indexing do not check.)
"""Our Warp kernels, launched inside the captured graphs of `BatchedSim`."""

import warp as wp


# The worlds marked in reset_in take qpos_in and qvel_in; one thread per (world, coordinate).
@wp.kernel
def set_state(
    # In:
    reset_in: wp.array[bool],
    qpos_in: wp.array2d[float],
    qvel_in: wp.array2d[float],
    # Data out:
    qpos_out: wp.array2d[float],
    qvel_out: wp.array2d[float],
):
    worldid, i = wp.tid()
    if not reset_in[worldid]:
        return
    if i < qpos_out.shape[1]:
        qpos_out[worldid, i] = qpos_in[worldid, i]
    if i < qvel_out.shape[1]:
        qvel_out[worldid, i] = qvel_in[worldid, i]

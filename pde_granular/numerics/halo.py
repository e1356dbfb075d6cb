"""Ghost cells across the cuts of an MPI decomposition, exchanged without deadlock.

Under py-pde's ``solver="explicit_mpi"`` a sub-grid's sides at a cut carry ``_MPIBC``
conditions, and py-pde's numba_mpi backend (0.59) fills their ghost cells by a *blocking*
``MPI_Send`` of the face to the neighbour on both sides of the cut, followed by the
matching ``MPI_Recv``. A blocking send returns only once the message is buffered by the
MPI library (the eager protocol) or received. MPICH's shared-memory transport buffers a
message that fits one cell of its queue (``MPIR_CVAR_CH4_SHM_POSIX_IQUEUE_CELL_SIZE``,
8192 bytes by default, a header included); a larger face switches to the rendezvous
protocol, and then both ranks sit in ``MPI_Send`` waiting for the other to receive: the
run hangs with every rank at 100 % CPU.

Measured with the free-surface chute on its (x, y, ξ) grid, split in x on 2 ranks (face
ny × nξ doubles): 160 × 128 × 4 (512 doubles, 4 KiB) runs; 160 × 128 × 8 (1024 doubles,
8 KiB) never finishes a step. A 2D (x, z) order-parameter layer deeper than ~1000 cells
hangs the same way.

:func:`make_ghost_cell_setter` returns py-pde's own setter where no side is a cut, and
otherwise one that, axis by axis, posts non-blocking receives (``MPI_Irecv``) for the cut
sides' ghost faces and non-blocking sends (``MPI_Isend``) of the faces next to them, waits
for all of them, writes the received faces into the ghost cells, and then sets the other
sides with py-pde's local rules. Every rank can post all its messages before waiting for
any, so no order of ranks can block (also periodic rings and 2D decompositions), whatever
the face size. The values are py-pde's (same faces, same tags, same neighbours): the
serial ≡ distributed tests of ``tests/test_mpi.py`` check them.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

__all__ = ["make_ghost_cell_setter", "has_cuts"]


def _is_cut(side) -> bool:
    from pde.grids.boundaries.local import _MPIBC

    return isinstance(side, _MPIBC)


def has_cuts(bcs) -> bool:
    """True if any side of the boundary conditions `bcs` is a cut between MPI ranks."""
    return any(_is_cut(s) for axis in bcs for s in (axis.low, axis.high))


def _face(num_axes: int, axis: int):
    """A compiled ``face(a, i)``: the view of `a` at index `i` of `axis` without the
    other axes' ghost cells (the cells a cut exchanges), for a padded array `a`."""
    if num_axes == 1:

        def face(a, i):
            return a[..., i : i + 1]

    elif num_axes == 2:
        if axis == 0:

            def face(a, i):
                return a[..., i, 1:-1]

        else:

            def face(a, i):
                return a[..., 1:-1, i]

    elif num_axes == 3:
        if axis == 0:

            def face(a, i):
                return a[..., i, 1:-1, 1:-1]

        elif axis == 1:

            def face(a, i):
                return a[..., 1:-1, i, 1:-1]

        else:

            def face(a, i):
                return a[..., 1:-1, 1:-1, i]

    else:
        raise NotImplementedError(f"grids with {num_axes} axes")
    return register_jitable(face)


def _axis_setter(backend, bc_axis):
    """The ghost-cell setter of one axis whose low and/or high side is a cut."""
    from numba_mpi import irecv, isend, wait

    low, high = bc_axis.low, bc_axis.high
    grid = bc_axis.grid
    n = grid.shape[bc_axis.axis]
    face = _face(grid.num_axes, bc_axis.axis)
    cut_lo, cut_hi = _is_cut(low), _is_cut(high)
    nb_lo = low._neighbor_id if cut_lo else -1
    nb_hi = high._neighbor_id if cut_hi else -1
    tag_lo = low._mpi_flag if cut_lo else -1
    tag_hi = high._mpi_flag if cut_hi else -1

    set_lo = None if cut_lo else backend._make_local_ghost_cell_setter(low)
    set_hi = None if cut_hi else backend._make_local_ghost_cell_setter(high)

    @register_jitable
    def post(data_full, buf, row, i_send, neighbour, tag):
        """Post the receive into ``buf[row]`` and the send of face `i_send` from
        ``buf[row + 2]`` (a buffer that lives until the waits)."""
        _, received = irecv(buf[row], neighbour, tag)
        buf[row + 2] = face(data_full, i_send).copy().ravel()
        _, sent = isend(buf[row + 2], neighbour, tag)
        return received, sent

    @register_jitable
    def finish(data_full, buf, row, i_ghost, received, sent) -> None:
        wait(received)
        wait(sent)
        face(data_full, i_ghost)[...] = buf[row].reshape(face(data_full, i_ghost).shape)

    @register_jitable
    def buffers(data_full):
        # rows: 0 received low ghosts, 1 received high ghosts, 2 / 3 the faces sent
        return np.empty((4, face(data_full, 1).size), dtype=data_full.dtype)

    if cut_lo and cut_hi:

        @register_jitable
        def setter(data_full, args=None) -> None:
            buf = buffers(data_full)
            r_lo, s_lo = post(data_full, buf, 0, 1, nb_lo, tag_lo)
            r_hi, s_hi = post(data_full, buf, 1, n, nb_hi, tag_hi)
            finish(data_full, buf, 0, 0, r_lo, s_lo)
            finish(data_full, buf, 1, n + 1, r_hi, s_hi)

    elif cut_lo:

        @register_jitable
        def setter(data_full, args=None) -> None:
            buf = buffers(data_full)
            r_lo, s_lo = post(data_full, buf, 0, 1, nb_lo, tag_lo)
            finish(data_full, buf, 0, 0, r_lo, s_lo)
            set_hi(data_full, args=args)

    else:

        @register_jitable
        def setter(data_full, args=None) -> None:
            buf = buffers(data_full)
            r_hi, s_hi = post(data_full, buf, 1, n, nb_hi, tag_hi)
            finish(data_full, buf, 1, n + 1, r_hi, s_hi)
            set_lo(data_full, args=args)

    return setter


def make_ghost_cell_setter(backend, bcs):
    """A compiled ``set_ghosts(data_full, args=None)`` for the boundary conditions `bcs`
    (a py-pde ``BoundariesList`` of a grid or MPI sub-grid) on a padded array: py-pde's
    ``backend.make_ghost_cell_setter(bcs)`` where no side is a cut, else the same
    conditions with the cuts exchanged by non-blocking messages (module docstring).
    Axes are set in py-pde's order (first to last)."""
    if not has_cuts(bcs):
        return backend.make_ghost_cell_setter(bcs)
    setters = [
        _axis_setter(backend, ax)
        if (_is_cut(ax.low) or _is_cut(ax.high))
        else backend._make_axis_ghost_cell_setter(ax)
        for ax in bcs
    ]
    if len(setters) == 1:
        (s0,) = setters

        @register_jitable
        def set_ghosts(data_full, args=None) -> None:
            s0(data_full, args=args)

    elif len(setters) == 2:
        s0, s1 = setters

        @register_jitable
        def set_ghosts(data_full, args=None) -> None:
            s0(data_full, args=args)
            s1(data_full, args=args)

    elif len(setters) == 3:
        s0, s1, s2 = setters

        @register_jitable
        def set_ghosts(data_full, args=None) -> None:
            s0(data_full, args=args)
            s1(data_full, args=args)
            s2(data_full, args=args)

    else:
        raise NotImplementedError(f"grids with {len(setters)} axes")
    return set_ghosts

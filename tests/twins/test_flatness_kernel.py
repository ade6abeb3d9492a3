"""The compiled flatness map is ``autopilot.control.flatness.flat_state``, bit for bit.

Every float of the compiled :func:`autopilot.control.flatness_kernel.flat_state` has the 64 bits
of the reference's, over hypothesis-drawn wanted accelerations (tilts up to ~80 deg), jerks,
snaps and yaws; where the reference raises (free fall, a non-finite acceleration) the kernel
says ``ok = False``.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control import flatness, flatness_kernel

M, G = 0.5, 9.81
fin = st.floats(-30.0, 30.0, allow_nan=False)
vec = st.tuples(fin, fin, fin)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _flat(x):
    if isinstance(x, tuple):
        for y in x:
            yield from _flat(y)
    else:
        yield x


@settings(max_examples=400, deadline=None)
@given(a=st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-25.0, 5.0)), j=vec,
       s=vec, psi=st.tuples(st.floats(-7.0, 7.0), st.floats(-3.0, 3.0), st.floats(-5.0, 5.0)))
def test_compiled_flat_state_is_the_reference_bit_for_bit(a, j, s, psi):
    try:
        ref = flatness.flat_state(a, j, s, psi, M, G)
    except ValueError:
        assert not flatness_kernel.flat_state(a, j, s, psi, M, G)[0]
        return
    got = flatness_kernel.flat_state(a, j, s, psi, M, G)
    assert got[0]
    want = (ref.t_z_N, ref.t_z_dot_N_s, ref.t_z_ddot_N_s2, ref.rotation, ref.eta_rad,
            ref.omega_frd_rad_s, ref.omega_dot_frd_rad_s2, ref.eta_dot_rad_s, ref.eta_ddot_rad_s2)
    wf, gf = list(_flat(want)), list(_flat(got[1:]))
    assert len(wf) == len(gf) == 27
    assert [_bits(x) for x in gf] == [_bits(x) for x in wf]


@pytest.mark.parametrize("accel", [(0.0, 0.0, G), (math.nan, 0.0, 0.0), (math.inf, 0.0, 0.0)])
def test_where_the_reference_raises_the_kernel_is_not_ok(accel):
    z = (0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        flatness.flat_state(accel, z, z, z, M, G)
    assert flatness_kernel.flat_state(accel, z, z, z, M, G)[0] is False

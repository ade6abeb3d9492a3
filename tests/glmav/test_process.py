"""glmav.process: CPU placement of the lockstep pair and the frozen collector."""

from __future__ import annotations

import os

import pytest

from glmav.process import available_cpus, cpu_for_instance, pin_to_cpu

linux_only = pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="Linux affinity")


@pytest.mark.parametrize(("cpus", "instance", "cpu"), [
    ([0, 1], 0, 0), ([0, 1], 1, 1), ([0, 1], 2, 0), ([0, 1], 17, 1), ([3, 5, 7], 4, 5), ([2], 9, 2),
])
def test_instances_go_round_the_cpus(cpus, instance, cpu):
    assert cpu_for_instance(instance, cpus) == cpu


def test_no_cpu_is_an_error():
    with pytest.raises(ValueError, match="no CPU"):
        cpu_for_instance(0, [])


@linux_only
def test_a_cpu_outside_the_mask_is_refused_with_one_line():
    bad = max(available_cpus()) + 1000
    with pytest.raises(ValueError, match=rf"^--cpu {bad}: not one of this process's CPUs"):
        pin_to_cpu(bad)

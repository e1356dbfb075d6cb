"""parallel_map: the Dask path used by the parameter-scanning scenes."""

import math

import pytest

from pde_granular.errors import ParameterError
from pde_granular.parallel import parallel_map
from pde_granular.theory import existence_thickness


def test_parallel_map_on_local_cluster_equals_serial():
    deltas = [0.6, 0.8, 1.2, 1.6]
    serial = parallel_map(existence_thickness, deltas, workers=1)
    on_dask = parallel_map(existence_thickness, deltas, workers=2)
    assert on_dask == serial  # same function, same inputs: bit-identical, same order
    assert all(math.isfinite(h) for h in serial)


def test_parallel_map_reraises_point_errors_and_checks_workers():
    with pytest.raises(ParameterError, match="delta"):
        parallel_map(existence_thickness, [0.8, 0.4], workers=2)
    with pytest.raises(ParameterError, match="workers"):
        parallel_map(existence_thickness, [0.8, 0.9], workers=-1)

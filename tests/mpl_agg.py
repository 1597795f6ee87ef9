"""A module-scoped autouse fixture that draws with matplotlib's Agg backend and restores the
previous backend afterwards: the tests pick the backend, never the library. Import it into a
test module (``from mpl_agg import agg_backend  # noqa: F401``) to apply it there."""

from __future__ import annotations

import matplotlib
import pytest


@pytest.fixture(scope="module", autouse=True)
def agg_backend():
    """Agg for every test of the importing module, the old backend restored after them."""
    old = matplotlib.get_backend()
    matplotlib.use("Agg")
    yield
    matplotlib.use(old)

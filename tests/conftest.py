import json
from pathlib import Path

import pytest

from atlas.model import GRM

EXAMPLES = Path(__file__).resolve().parent.parent / "atlas" / "data" / "examples"


@pytest.fixture(params=["fig1", "fig3"])
def example(request):
    return request.param, GRM.from_text((EXAMPLES / f"{request.param}.json").read_text())


def example_json(name):
    return json.loads((EXAMPLES / f"{name}.json").read_text())


@pytest.fixture(autouse=True)
def _collector_settings_restored():
    """No test leaves atlas.runtime.fewer_collections entered: its depth counter once stayed
    above 0 in the suite, and every later use in the process did nothing."""
    import atlas.runtime as R

    yield
    assert R._GC_DEPTH == [0], f"fewer_collections' depth counter left at {R._GC_DEPTH[0]}"

import sys
from pathlib import Path

import pytest

# Test helpers (naive reference models) live beside the tests.
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(autouse=True, scope="session")
def _compile_cache(tmp_path_factory):
    """One content-hashed C build cache per test session, never the user's ~/.cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("WNCHL_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "wnchl-cache"))
    yield
    mp.undo()

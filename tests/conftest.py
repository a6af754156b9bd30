import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_kernel():
    """Compile (or load from numba's cache) the kernel once per test process."""
    from drill_env.simulate import warm_up

    warm_up()

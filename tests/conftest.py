import warnings

import pytest
import torch

# One intra-op thread per process: the second core runs a second test worker or seed.
torch.set_num_threads(1)


@pytest.fixture
def check_small_image_env():
    """
    Run an env checker and allow only SB3's "minimal resolution for an image is 36x36" warning: our tasks use
    small channel-per-feature images on purpose (docs/design.md), read by SmallCNN.
    """

    def check(checker, env) -> None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            checker(env)
        messages = [str(w.message) for w in caught]
        assert all("minimal resolution for an image is 36x36" in m for m in messages), messages

    return check


@pytest.fixture(scope="session")
def postgres():
    """A PostgreSQL server of the test session's own (``services`` tests); never skipped: without the server's
    binaries the tests that need it fail, saying how to install them."""
    from postgres_server import INSTALL_HINT, PostgresServer, postgres_bindir

    bindir = postgres_bindir()
    if bindir is None:
        pytest.fail(f"no PostgreSQL server binaries (initdb, pg_ctl): {INSTALL_HINT}")
    server = PostgresServer(bindir)
    server.start()
    yield server
    server.stop()

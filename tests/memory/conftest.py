"""Fixtures of the store tests: every test that takes ``backend`` runs against SQLite and against PostgreSQL.

The PostgreSQL cases need a real server: the session starts one (:mod:`tests.memory.pg_cluster`,
Debian's ``postgresql`` binaries, a temporary folder, a free loopback port) the first time a
test asks for it, and every test gets databases of its own. Where psycopg or the server
binaries are missing, the PostgreSQL cases are skipped with the reason (``.ci/run`` installs
both, so there they run).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.memory.pg_cluster import why_unavailable
from tests.memory.store_backends import StoreBackend


@pytest.fixture(scope="session")
def pg_cluster() -> Iterator[object]:
    """The session's PostgreSQL test server (skips the test when it cannot exist here)."""
    reason = why_unavailable()
    if reason is not None:
        pytest.skip(f"PostgreSQL store tests skipped: {reason}")
    from tests.memory.pg_cluster import Cluster

    cluster = Cluster()
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture(params=["sqlite", "postgres"])
def backend(request, tmp_path) -> Iterator[StoreBackend]:
    """The store backend of this run of the test (see :class:`tests.memory.store_backends.StoreBackend`)."""
    cluster = request.getfixturevalue("pg_cluster") if request.param == "postgres" else None
    harness = StoreBackend(request.param, tmp_path, cluster)
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def pg_backend(pg_cluster, tmp_path) -> Iterator[StoreBackend]:
    """The PostgreSQL backend alone (the tests of what only it does)."""
    harness = StoreBackend("postgres", tmp_path, pg_cluster)
    try:
        yield harness
    finally:
        harness.close()

"""A throwaway PostgreSQL cluster for the tests, made with Debian's binaries in a temporary folder.

``initdb`` and ``pg_ctl`` come from ``/usr/lib/postgresql/<version>/bin`` (the newest version
installed; ``TOGRASP_PG_BINDIR`` names another folder). The server listens on a free loopback
port and on a Unix socket inside the folder, with password (SCRAM) logins over TCP. PostgreSQL
refuses to run as root, so under root the cluster belongs to the system user ``tograsp_pg``
(created with ``useradd`` when missing) and its commands run through ``runuser``.

Durability settings are off (``fsync``, ``synchronous_commit``, ``full_page_writes``): the
cluster lives for one test session and is deleted after it.
"""

from __future__ import annotations

import glob
import os
import secrets
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

#: The system user that owns the cluster when the tests run as root.
CLUSTER_USER = "tograsp_pg"
#: The cluster's superuser (a database role, logged in with a password over TCP).
SUPERUSER = "tograsp"


def find_bindir() -> Path | None:
    """The folder holding initdb and pg_ctl (the newest Debian version), or None."""
    named = os.environ.get("TOGRASP_PG_BINDIR")
    if named:
        return Path(named) if (Path(named) / "initdb").is_file() else None

    def version(path: str) -> tuple[int, ...]:
        try:
            return tuple(int(p) for p in Path(path).parents[1].name.split("."))
        except ValueError:
            return (0,)

    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=version)
    if found:
        return Path(found[-1]).parent
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


def why_unavailable() -> str | None:
    """Why the PostgreSQL tests cannot run here (None when they can)."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        return "psycopg is not installed (pip install 'tograsp[postgres]')"
    if find_bindir() is None:
        return ("PostgreSQL's server binaries are not installed (apt-get install postgresql: "
                "/usr/lib/postgresql/<version>/bin/initdb and pg_ctl)")
    if os.geteuid() == 0 and (shutil.which("runuser") is None or
                              (shutil.which("useradd") is None and not _user_exists(CLUSTER_USER))):
        return "running as root without runuser/useradd to run the server as an ordinary user"
    return None


def _user_exists(name: str) -> bool:
    import pwd

    try:
        pwd.getpwnam(name)
    except KeyError:
        return False
    return True


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """One PostgreSQL server in a temporary folder (see the module docstring); :meth:`stop` deletes it."""

    def __init__(self) -> None:
        bindir = find_bindir()
        if bindir is None:
            raise RuntimeError(why_unavailable() or "no PostgreSQL binaries")
        self.bindir = bindir
        self.password = secrets.token_hex(12)
        self.root = Path(tempfile.mkdtemp(prefix="tograsp-pg-"))
        self.data = self.root / "data"
        self.log = self.root / "server.log"
        self.port = 0
        self._as: list[str] = []
        if os.geteuid() == 0:
            if not _user_exists(CLUSTER_USER):
                subprocess.run(["useradd", "--system", "--no-create-home", "--shell", "/usr/sbin/nologin",
                                CLUSTER_USER], check=True, capture_output=True)
            import pwd

            owner = pwd.getpwnam(CLUSTER_USER)
            os.chown(self.root, owner.pw_uid, owner.pw_gid)
            self._as = ["runuser", "-u", CLUSTER_USER, "--"]
        self.root.chmod(0o755)
        try:
            self._initdb()
            self._start()
        except BaseException:
            self.stop()
            raise

    def _run(self, *command: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
        done = subprocess.run([*self._as, *command], capture_output=True, text=True, timeout=timeout,
                              cwd=self.root, env={**os.environ, "LC_ALL": "C.UTF-8"})
        if done.returncode != 0:
            log = self.log.read_text(errors="replace")[-3000:] if self.log.exists() else ""
            raise RuntimeError(f"{' '.join(command)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}\n{log}")
        return done

    def _initdb(self) -> None:
        pwfile = self.root / "password"
        pwfile.write_text(self.password + "\n")
        if self._as:
            os.chown(pwfile, self.root.stat().st_uid, self.root.stat().st_gid)
        pwfile.chmod(0o600)
        try:
            self._run(str(self.bindir / "initdb"), "-D", str(self.data), "-U", SUPERUSER, f"--pwfile={pwfile}",
                      "--auth-host=scram-sha-256", "--auth-local=trust", "-E", "UTF8", "--locale=C.UTF-8",
                      "--no-sync", "--no-instructions")
        finally:
            pwfile.unlink(missing_ok=True)

    def _start(self) -> None:
        last: Exception | None = None
        for _ in range(3):  # another program may take the free port between the look and the start
            self.port = _free_port()
            options = (f"-c listen_addresses=127.0.0.1 -p {self.port} -k {self.root} -c fsync=off "
                       "-c synchronous_commit=off -c full_page_writes=off -c max_connections=150 "
                       "-c shared_buffers=32MB")
            try:
                self._run(str(self.bindir / "pg_ctl"), "-D", str(self.data), "-l", str(self.log), "-w", "-t", "60",
                          "-o", options, "start")
                return
            except RuntimeError as exc:
                last = exc
                time.sleep(0.2)
        raise RuntimeError(f"the PostgreSQL test server did not start: {last}")

    def url(self, dbname: str, user: str = SUPERUSER, password: str | None = None) -> str:
        """The URL of database ``dbname`` on this server (the superuser's password by default)."""
        return f"postgresql://{user}:{password or self.password}@127.0.0.1:{self.port}/{dbname}"

    def connect(self, dbname: str = "postgres"):
        """An autocommit psycopg connection as the superuser (the caller closes it)."""
        import psycopg

        return psycopg.connect(self.url(dbname), autocommit=True)

    def create_database(self, name: str) -> str:
        """A new, empty UTF8 database; returns its URL."""
        with self.connect() as admin:
            admin.execute(f'CREATE DATABASE "{name}" TEMPLATE template0 ENCODING \'UTF8\'')
        return self.url(name)

    def drop_database(self, name: str) -> None:
        with self.connect() as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    def stop(self) -> None:
        """Stop the server (immediately) and delete its folder."""
        try:
            if (self.data / "postmaster.pid").exists():
                self._run(str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", "immediate", "-w", "stop",
                          timeout=60)
        finally:
            shutil.rmtree(self.root, ignore_errors=True)

"""Hardening that needs real processes or files: the compiled-loop cache, Ctrl-C, concurrent writers,
escaping of user text, a batch that stops early, the one traceback a bug may print."""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from remus_control.cli import main
from remus_control.fileio import MANIFEST

ROOT = Path(__file__).resolve().parents[1]
HEADING_PID = ROOT / "designs/heading_pid.toml"
# One open-loop simulation: compiles (or loads) exactly the open-loop RK4 library.
SIMULATE = (
    "import numpy as np, remus_control as rc; v = rc.load_vehicle(); x0 = np.zeros(12); x0[0] = 1.5; "
    "print(rc.simulate(v, x0, np.arange(0, 1.0001, 0.01), np.array([0, 0, v.X_prop, v.K_prop])).z[-1])"
)


def _python(code: str, cache: Path, **env) -> subprocess.CompletedProcess:
    e = dict(os.environ, REMUS_CONTROL_CACHE=str(cache), MPLBACKEND="Agg", **env)
    e.pop("REMUS_CONTROL_NO_COMPILE", None)
    return subprocess.run([sys.executable, "-W", "always", "-c", code], capture_output=True, text=True, env=e, timeout=300)


def _libraries(cache: Path) -> list[Path]:
    return sorted(cache.glob("remus_loop_*.so"))


@pytest.fixture(scope="module")
def fresh_cache(tmp_path_factory):
    """A cache holding the open-loop library, built once by a clean process."""
    cache = tmp_path_factory.mktemp("cache") / "remus"
    r = _python(SIMULATE, cache)
    assert r.returncode == 0, r.stderr
    assert "SlowFallbackWarning" not in r.stderr
    return cache, float(r.stdout)


def _copy_cache(src: Path, dst: Path) -> Path:
    dst.mkdir(mode=0o700)
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
        os.chmod(dst / p.name, p.stat().st_mode & 0o777)
    return dst


@pytest.mark.xdist_group("hardening-fresh-cache")
def test_cache_is_private_and_every_library_has_its_checksum(fresh_cache):
    cache, _ = fresh_cache
    assert cache.stat().st_mode & 0o077 == 0
    libs = _libraries(cache)
    assert len(libs) == 1
    assert (cache / (libs[0].name + ".sha256")).read_text().split()[0] == "sha256"


@pytest.mark.xdist_group("hardening-fresh-cache")
@pytest.mark.parametrize("damage", ["truncated", "foreign", "zero-bytes", "no-checksum"])
def test_damaged_cache_entry_is_rebuilt_with_one_warning_never_loaded(fresh_cache, tmp_path, damage):
    """A truncated file used to kill every run with SIGBUS; now it is detected by its checksum and rebuilt."""
    src, z_ref = fresh_cache
    cache = _copy_cache(src, tmp_path / "c")
    lib = _libraries(cache)[0]
    blob = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(blob[: len(blob) // 3])
    elif damage == "foreign":
        lib.write_bytes(
            Path("/lib/x86_64-linux-gnu/libm.so.6").read_bytes()
            if Path("/lib/x86_64-linux-gnu/libm.so.6").exists()
            else b"\x7fELF" + b"\0" * 999
        )
    elif damage == "zero-bytes":
        lib.write_bytes(b"")
    else:
        (cache / (lib.name + ".sha256")).unlink()
    r = _python(SIMULATE, cache)
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout) == z_ref  # the same trajectory, from the rebuilt library
    warned = [ln for ln in r.stderr.splitlines() if "SlowFallbackWarning" in ln]
    assert len(warned) == 1 and "damaged or not ours" in warned[0]
    assert lib.read_bytes() == blob  # rebuilt to the same bytes
    again = _python(SIMULATE, cache)
    assert again.returncode == 0 and "Warning" not in again.stderr  # and now trusted again


@pytest.mark.xdist_group("hardening-fresh-cache")
def test_library_without_the_loop_symbols_is_rebuilt(fresh_cache, tmp_path):
    """A library whose checksum matches but that lacks the driver's symbols (a forged entry) is rebuilt."""
    import hashlib

    src, z_ref = fresh_cache
    cache = _copy_cache(src, tmp_path / "c")
    lib = _libraries(cache)[0]
    empty = tmp_path / "empty.c"
    empty.write_text("int nothing_here(void) { return 0; }\n")
    subprocess.run(["gcc", "-shared", "-fPIC", str(empty), "-o", str(lib)], check=True)
    os.chmod(lib, 0o700)
    (cache / (lib.name + ".sha256")).write_text(f"sha256 {hashlib.sha256(lib.read_bytes()).hexdigest()}\n")
    r = _python(SIMULATE, cache)
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout) == z_ref
    assert "lacks the loop symbols; rebuilding" in r.stderr


@pytest.mark.parametrize("where", ["a-file", "not-creatable", "others-write", "group-writable", "world-writable"])
def test_unusable_cache_compiles_into_a_temporary_folder_and_says_so(tmp_path, where):
    """An unusable cache is left exactly as it was: no folder the user already had is made private.

    (``REMUS_CONTROL_CACHE=/tmp`` chmod-ed /tmp to 700, and as root ``/proc`` too.)
    """
    mode = {"group-writable": 0o775, "world-writable": 0o1777}.get(where)
    if mode is not None:
        cache = tmp_path / "shared"
        cache.mkdir()
        os.chmod(cache, mode)
    elif where == "a-file":
        cache = tmp_path / "cache-file"
        cache.write_text("not a folder")
    elif where == "not-creatable":
        cache = Path("/proc/remus-control-cache")
    else:
        cache = tmp_path / "shared"
        cache.mkdir()
        os.chown(cache, 12345, 12345)  # owned by someone else (the tests run as root in CI; skip otherwise)
    if where == "others-write" and os.geteuid() != 0:
        pytest.skip("needs root to make a folder that belongs to another user")
    r = _python(SIMULATE, cache)
    assert r.returncode == 0, r.stderr[-2000:]
    warned = [ln for ln in r.stderr.splitlines() if "SlowFallbackWarning" in ln]
    assert len(warned) == 1 and "cannot be used" in warned[0] and "temporary folder" in warned[0]
    if mode is not None:
        assert "others can write in it" in warned[0] and stat.S_IMODE(cache.stat().st_mode) == mode  # not changed
        assert list(cache.iterdir()) == []  # nothing written there


def test_an_existing_readable_cache_is_used_as_it_is(tmp_path):
    """A folder of the user's that others may read but not write is used, and its mode is not changed."""
    cache = tmp_path / "mine"
    cache.mkdir()
    os.chmod(cache, 0o755)
    r = _python(SIMULATE, cache)
    assert r.returncode == 0 and "SlowFallbackWarning" not in r.stderr, r.stderr[-2000:]
    assert stat.S_IMODE(cache.stat().st_mode) == 0o755 and _libraries(cache)


def test_no_compiler_says_what_it_costs(tmp_path):
    r = _python(SIMULATE, tmp_path / "c", CC="/nonexistent/cc", PATH="/nonexistent")
    assert r.returncode == 0, r.stderr[-2000:]
    warned = [ln for ln in r.stderr.splitlines() if "SlowFallbackWarning" in ln]
    assert len(warned) == 1 and "no C compiler" in warned[0] and "100x slower" in warned[0]


TRAJECTORY = SIMULATE.replace("print(", "import hashlib; print(hashlib.sha256(").replace(".z[-1])", ".x.tobytes()).hexdigest())")


def test_a_compiler_without_the_inlining_flag_compiles_the_same_states_without_it(tmp_path):
    """The loops are compiled with ``-fno-semantic-interposition``; a compiler that rejects it compiles without it.

    Both libraries give the same trajectory bit for bit: inlining casadi's helpers changes no arithmetic.
    """
    log = tmp_path / "asked.txt"
    strict = tmp_path / "strict-cc"
    strict.write_text(
        f'#!/bin/sh\necho "$*" >> {log}\n'
        'for a in "$@"; do [ "$a" = -fno-semantic-interposition ] && { echo "unknown option $a" >&2; exit 1; }; done\n'
        'exec gcc "$@"\n'
    )
    strict.chmod(0o755)
    shipped = _python(TRAJECTORY, tmp_path / "shipped")
    without = _python(TRAJECTORY, tmp_path / "without", CC=str(strict))
    assert shipped.returncode == 0 and without.returncode == 0, (shipped.stderr + without.stderr)[-2000:]
    assert "SlowFallbackWarning" not in shipped.stderr + without.stderr
    asked = log.read_text().splitlines()
    assert len(asked) == 2 and "-fno-semantic-interposition" in asked[0] and "-fno-semantic-interposition" not in asked[1]
    assert len(_libraries(tmp_path / "without")) == 1
    assert shipped.stdout == without.stdout and len(shipped.stdout.strip()) == 64


@pytest.mark.xdist_group("hardening-fresh-cache")
def test_a_compiler_that_fails_with_and_without_the_flag_says_so_once_and_the_loop_still_runs(fresh_cache, tmp_path):
    _, z_ref = fresh_cache
    r = _python(SIMULATE, tmp_path / "c", CC=shutil.which("false") or "/bin/false")
    assert r.returncode == 0, r.stderr[-2000:]
    warned = [ln for ln in r.stderr.splitlines() if "SlowFallbackWarning" in ln]
    assert len(warned) == 1 and "failed" in warned[0] and "virtual machine" in warned[0]
    assert abs(float(r.stdout) - z_ref) <= 1e-9 * max(1.0, abs(z_ref))


def test_two_processes_compiling_the_same_loop_at_once(tmp_path):
    cache = tmp_path / "c"
    env = dict(os.environ, REMUS_CONTROL_CACHE=str(cache), MPLBACKEND="Agg")
    procs = [
        subprocess.Popen([sys.executable, "-c", SIMULATE], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1][-500:] for o in outs]
    assert len({o[0] for o in outs}) == 1  # the same result in each
    assert all(b"Warning" not in o[1] for o in outs)
    libs = _libraries(cache)
    assert len(libs) == 1 and not list(cache.glob(".*.tmp")) and not list(cache.glob(".*.sha256"))


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


POOL_INTERRUPTED = """
import os, signal, sys, time
import multiprocessing.process as mpp
from remus_control.executors import process_pool
stop = getattr(signal, sys.argv[2])
def raise_interrupt(signum, frame):  # as the command line's SIGTERM handler does
    raise KeyboardInterrupt
if stop != signal.SIGINT:
    signal.signal(stop, raise_interrupt)
start = mpp.BaseProcess.start
def started(self):  # Ctrl-C as the first worker has been forked, before the second
    start(self)
    os.kill(os.getpid(), stop)
    time.sleep(0.05)
mpp.BaseProcess.start = started
try:
    process_pool(2)
    print("not interrupted")
except KeyboardInterrupt:
    print("interrupted")
"""


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads processes from /proc")
@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_ctrl_c_while_the_pool_is_made_stops_it_and_orphans_no_worker(tmp_path, stop):
    """A Ctrl-C that lands while the pool's workers are forked (the first started, the second not): it waits for the
    pool, stops it and is raised, and no process of it is left. Raised between the forks, it would leave the first
    worker waiting for work and the interpreter's exit waiting for it; with ``multiprocessing.Pool``, used before,
    raised inside ``Pool.__init__``, its worker-handler thread forked replacements, orphaned with the caller's pipes
    (``verify --jobs 2`` never ended for its caller)."""
    marker = f"pool-interrupted-{os.getpid()}"
    out = tmp_path / "out.txt"
    with out.open("w") as f:  # a file, not a pipe: an orphan holding a pipe would hang this test instead of failing it
        p = subprocess.Popen([sys.executable, "-c", POOL_INTERRUPTED, marker, stop], stdout=f, stderr=subprocess.STDOUT)
        try:
            p.wait(timeout=60)
            hung = False
        except subprocess.TimeoutExpired:  # its exit waited for a worker left behind
            p.kill()
            p.wait()
            hung = True
    time.sleep(1.0)  # time for a worker handler left running to fork its replacements

    def ours() -> list[int]:
        found = []
        for proc in Path("/proc").iterdir():
            try:
                if proc.name.isdigit() and marker.encode() in (proc / "cmdline").read_bytes():
                    found.append(int(proc.name))
            except OSError:
                pass
        return found

    left = ours()
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert out.read_text().strip().endswith("interrupted") and "not interrupted" not in out.read_text(), out.read_text()
    assert not left, f"{len(left)} orphaned pool worker(s) left"
    assert not hung and p.returncode == 0, p.returncode


@contextmanager
def _two_job_campaign(design: str, json_out: Path):
    """A ``verify --monte-carlo 20000 --jobs 2`` under way: yields its process and its workers' pids; never leaves
    the campaign running behind a failed test."""
    cmd = [sys.executable, "-m", "remus_control.cli", "verify", str(ROOT / "designs" / design)]
    cmd += ["--monte-carlo", "20000", "--jobs", "2", "--quiet", "--json", str(json_out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ, MPLBACKEND="Agg"))
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = _children(p.pid)
            assert p.poll() is None, p.communicate()
        assert len(workers) >= 2, "the pool did not start"
        time.sleep(1.5)  # the campaign is under way
        yield p, workers
        time.sleep(0.5)
        assert not [w for w in workers if _alive(w)], "a worker outlived the campaign"
        assert not json_out.exists()  # nothing half-written
    finally:
        for pid in [p.pid, *workers]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.wait()


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads child processes from /proc")
@pytest.mark.parametrize(
    "stop, code, line",
    [
        ("SIGINT", 130, "remus-control: interrupted"),
        # a batch scheduler's stop (Slurm, kill): the command died at once and its workers flew on, orphaned,
        # until their chunk ended, then each printed a broken pipe's traceback
        ("SIGTERM", 143, "remus-control: terminated (SIGTERM)"),
    ],
)
def test_ctrl_c_during_a_two_job_campaign_stops_at_once_and_leaves_no_worker(tmp_path, stop, code, line):
    # an MPC design: each chunk in flight takes many seconds, so only terminating the pool stops it at once
    with _two_job_campaign("heading_mpc.toml", tmp_path / "r.json") as (p, _):
        t0 = time.monotonic()
        p.send_signal(getattr(signal, stop))
        out, err = p.communicate(timeout=30)
        waited = time.monotonic() - t0
        assert p.returncode == code, err.decode()[-2000:]
        assert waited < 5.0, waited
        assert err.decode().strip().splitlines() == [line]


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads child processes from /proc")
def test_a_campaign_whose_worker_is_killed_ends_with_one_line(tmp_path):
    """A worker killed during ``verify --jobs 2`` (the out-of-memory killer): before, the pool replaced it and the
    command waited for ever for the chunk it lost; now it ends at once, one line, exit 2, nothing written."""
    with _two_job_campaign("depth_lqr.toml", tmp_path / "r.json") as (p, workers):
        os.kill(workers[0], signal.SIGKILL)
        out, err = p.communicate(timeout=30)
        assert p.returncode == 2, err.decode()[-2000:]
        (line,) = err.decode().strip().splitlines()
        assert line.startswith("remus-control: a worker process was lost: killed by SIGKILL"), line


def test_four_processes_writing_one_report_all_end_well(tmp_path):
    out = tmp_path / "R"
    env = dict(os.environ, MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "remus_control.cli", "report", str(HEADING_PID), "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env) for _ in range(4)]
    results = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0, 0], [r[1].decode()[-800:] for r in results]
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "heading_pid"]  # no temporary folder left
    m = json.loads((out / "heading_pid" / "metrics.json").read_text())
    assert m["design"]["name"] == "heading_pid"
    assert (out / "heading_pid" / "index.html").stat().st_size > 10000


def test_user_text_is_escaped_in_html_and_markdown(tmp_path):
    hostile = '<script>alert("x")</script> **bold** [link](http://evil) | pipe & amp'
    text = HEADING_PID.read_text().replace('description = "', f'description = "{hostile.replace(chr(34), chr(92) + chr(34))} ', 1)
    d = tmp_path / "designs"
    d.mkdir()
    (d / "h.toml").write_text(text)
    assert main(["report", str(d), "--out", str(tmp_path / "R")]) == 0
    for page in (tmp_path / "R" / "heading_pid" / "index.html", tmp_path / "R" / "index.html"):
        html = page.read_text()
        assert "<script" not in html
    html = (tmp_path / "R" / "heading_pid" / "index.html").read_text()
    assert "&lt;script&gt;alert(&#34;x&#34;)&lt;/script&gt;" in html and "&amp; amp" in html
    md = (tmp_path / "R" / "heading_pid" / "report.md").read_text()
    assert "<script" not in md and r"\*\*bold\*\*" in md and r"\[link\]\(http://evil\)" in md and r"\|" in md


def test_a_batch_stopped_by_a_bug_rewrites_the_index_truthfully(tmp_path, monkeypatch, capsys):
    """An error outside the package used to leave the previous index.html claiming a complete batch."""
    from remus_control import report

    d = tmp_path / "designs"
    d.mkdir()
    for name in ("heading_pid", "heading_lqr"):
        (d / f"{name}.toml").write_text((ROOT / f"designs/{name}.toml").read_text())
    out = tmp_path / "R"
    assert main(["report", str(d), "--out", str(out)]) == 0
    real = report.build_report

    def second_fails(path, target, **kw):
        if Path(path).stem == "heading_pid":
            raise RuntimeError("simulated bug")
        return real(path, target, **kw)

    monkeypatch.setattr(report, "build_report", second_fails)
    assert main(["report", str(d), "--out", str(out), "--rebuild"]) == 3
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith(
        "remus-control: internal error (RuntimeError): this is a bug"
    )
    index = (out / "index.html").read_text()
    assert "not rebuilt: the batch stopped (RuntimeError: simulated bug)" in index
    assert (out / "heading_lqr" / "metrics.json").exists()

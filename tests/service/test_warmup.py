"""Worker warm-up and the embedded broker's polling interval (no running stack needed)."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import kombu
import pytest

from service.core import broker
from service.core.config import Settings
from service.worker import tasks, warmup
from solver import build_problem, compile_lagrangian
from solver.derivation.kernels import libraries_cached

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_warm_compiles_each_example_lagrangian_once(tmp_path) -> None:
    examples = tmp_path / "examples"
    examples.mkdir()
    shutil.copy(EXAMPLES / "msd-m1.json", examples / "a.json")
    spec = json.loads((EXAMPLES / "msd-m1.json").read_text())
    spec["duration"] = 2.0  # another problem, the same Lagrangian: compiled once
    (examples / "b.json").write_text(json.dumps(spec))
    (examples / "broken.json").write_text("{not json")  # skipped, never stops a worker
    (examples / "wrong.json").write_text(json.dumps({"model": {"type": "planar2"}}))
    cache = tmp_path / "cache"
    keys = warmup.warm(str(cache), examples)
    problem = build_problem(json.loads((EXAMPLES / "msd-m1.json").read_text()))
    start = time.perf_counter()
    compiled = compile_lagrangian(problem.lagrangian, problem.jet, problem.m, str(cache))
    assert time.perf_counter() - start < 0.5  # nothing left to compile
    assert keys == [compiled.key] and compiled.kernels is not None
    assert len(list(cache.glob("armopt_*.py"))) == 1  # left for the next processes


@pytest.mark.slow
def test_first_start_on_an_empty_cache_does_not_wait_for_the_compilation(tmp_path) -> None:
    """An empty cache: the warm-up runs in the background (the worker takes jobs at once)
    and fills the cache; the next start finds it present and warms in its own process."""
    examples = tmp_path / "examples"
    examples.mkdir()
    shutil.copy(EXAMPLES / "msd-m1.json", examples / "a.json")
    cache = tmp_path / "cache"
    begin = time.perf_counter()
    process = warmup.start(str(cache), examples)
    assert process is not None and time.perf_counter() - begin < 1.0
    assert process.wait(timeout=600) == 0
    assert libraries_cached(str(cache)) and len(list(cache.glob("armopt_*.py"))) == 1
    assert warmup.start(str(cache), examples) is None  # cache present: warmed in-process


def test_worker_warms_up_before_the_pool_starts() -> None:
    from celery import signals

    receivers = [r[1]() for r in signals.worker_init.receivers]
    assert tasks._warm_up in receivers


def test_embedded_broker_polls_every_tenth_of_a_second(tmp_path) -> None:
    url = f"sqla+sqlite:///{tmp_path}/broker.sqlite"
    assert broker.is_embedded(url) and not broker.is_embedded("redis://127.0.0.1:6379/0")
    assert not broker.is_embedded("sqlite:///x.db")
    settings = Settings(broker_url=url, database_url=f"sqlite:///{tmp_path}/db.sqlite")
    app = tasks.create_celery(settings)
    with app.connection_for_write() as connection:
        assert connection.transport.polling_interval == 0.1
        assert isinstance(connection.transport, broker.Transport)
        # the interval is not a transport option: the engine is created, messages flow
        queue = connection.SimpleQueue("warmup-test")
        queue.put({"x": 1})
        assert queue.get(timeout=5).payload == {"x": 1}
        queue.close()
    slow = Settings(broker_url=url, database_url=settings.database_url, broker_polling_interval=1.0)
    tasks.create_celery(slow)
    with kombu.Connection(url) as connection:
        assert connection.transport.polling_interval == 1.0
    tasks.create_celery(settings)  # leave the default installed for the other tests

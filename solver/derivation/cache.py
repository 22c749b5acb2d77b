"""The derivation cache: a model and cost's Lagrangian derived once, read back without SymPy.

Deriving ``F`` of a spec (:func:`solver.formulation.costs.build_lagrangian`), its expression key
and its
lambdified source takes SymPy: a third of a second to import and a tenth to derive, most of
a cold start whose numba kernels are cached. :func:`derive` keeps, per model and cost, a
:class:`Record` of what the solver needs of them: the
:class:`~solver.formulation.problem.Derivation`
(expression key, ``n``, ``m``, the lambdified ``F``, the pickled ``(F, jet)`` for what
really needs SymPy, unpickled only then) and the lambdified hand position of the model. It
keeps them in the process and in the cache directory of the numba kernels
(:mod:`solver.derivation.kernels`), under the same rules: a directory owned by this user and
writable
by nobody else, a content-addressed name ``armoptdrv_<key>_<sha256 of the text>.json``, the
key on the first line, both checked on load; a record that fails is ignored (derived again).

The key hashes the model and cost JSON with everything a record depends on: the layout
(:data:`RECORD_FORMAT`, :data:`solver.derivation.kernels.FORMAT`), the sources of the solver package
and its kernel libraries, the SymPy and Python versions. An edited cost or model, or
another SymPy, never loads an old record. Deleting the files clears the cache.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import pickle
import sys
import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

from pydantic import TypeAdapter

from solver.contract.spec import CostSpec, ModelSpec
from solver.derivation.autodiff import lambdify_source
from solver.derivation.euler_lagrange import _compile_source
from solver.derivation.kernels import (
    FORMAT,
    _find,
    _libraries_key,
    _usable,
    _verified,
    _write,
    default_cache_dir,
    expression_key,
)
from solver.formulation.costs import Lagrangian, build_lagrangian
from solver.formulation.models import MODELS
from solver.formulation.problem import Derivation, check_symbols
from solver.support.resources import SOLVER_DIR

if TYPE_CHECKING:
    import sympy as sp
else:
    from solver.support.lazy import sympy as sp

__all__ = ["MODEL_SPEC", "RECORD_FORMAT", "Record", "derive", "hand_source", "lagrangian"]

#: Version of the record layout (part of every key).
RECORD_FORMAT = 1

_PREFIX, _SUFFIX = "armoptdrv_", ".json"

#: Validator of a model spec alone (the caches key on JSON).
MODEL_SPEC: TypeAdapter[ModelSpec] = TypeAdapter(ModelSpec)
_COST_SPEC: TypeAdapter[CostSpec] = TypeAdapter(CostSpec)


@lru_cache(maxsize=64)
def lagrangian(model_json: str, cost_json: str) -> Lagrangian:
    """The symbolic Lagrangian of a model and cost, built once per process."""
    return build_lagrangian(
        MODEL_SPEC.validate_json(model_json), _COST_SPEC.validate_json(cost_json)
    )


@dataclass(frozen=True)
class Record:
    """What a solve needs of a model and cost, without SymPy.

    Attributes
    ----------
    derivation : Derivation
        The Lagrangian (key, sizes, lambdified source, pickled expression).
    hand : str or None
        Lambdified source of the model's hand position in the joint angles
        (:func:`hand_source`); None for a model without a hand.
    """

    derivation: Derivation
    hand: str | None


def hand_source(model: Any) -> str | None:
    """Lambdified source of the hand position of a model spec (None without a hand), run
    with :func:`solver.derivation.autodiff.lambdified` (on Taylor series for the analysis)."""
    entry = MODELS[model.type]
    if entry.dim == 0:
        return None
    q = sp.symbols(f"q0:{entry.n(model)}", real=True)
    return lambdify_source(q, entry.hand_expr(model, q))


@lru_cache(maxsize=1)
def _sources_key() -> str:
    """Hash of the solver package's sources and of the SymPy and Python versions (what a
    record's expressions and lambdified code depend on)."""
    root = SOLVER_DIR
    digest = hashlib.sha256(f"{version('sympy')}|{sys.version_info[:2]}".encode())
    for path in sorted(root.rglob("*.py")):
        digest.update(f"|{path.relative_to(root)}|".encode() + path.read_bytes())
    return digest.hexdigest()


def record_key(model_json: str, cost_json: str) -> str:
    """The key of the record of a model and cost (their JSON and the versions)."""
    text = "|".join(
        [str(RECORD_FORMAT), str(FORMAT), _libraries_key(), _sources_key(), model_json, cost_json]
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _text(key: str, record: Record) -> str:
    d = record.derivation
    body = {
        "key": d.key,
        "n": d.n,
        "m": d.m,
        "source": d.source,
        "payload": base64.b64encode(d.payload).decode(),
        "hand": record.hand,
    }
    return f"# armopt derivation, key {key}\n{json.dumps(body)}\n"


def _load(directory: str, key: str) -> Record | None:
    """The verified record ``key`` in ``directory``, if any."""
    path = _find(directory, key, _PREFIX, _SUFFIX)
    text = _verified(path, key, _PREFIX, _SUFFIX) if path else None
    if text is None:
        return None
    try:
        data = json.loads(text.split("\n", 1)[1])
        derivation = Derivation(
            data["key"], data["n"], data["m"], data["source"], base64.b64decode(data["payload"])
        )
        return Record(derivation, data["hand"])
    except (ValueError, KeyError, TypeError):
        return None


def _derived(model_json: str, cost_json: str) -> Record:
    """The record of a model and cost, derived with SymPy."""
    lag = lagrangian(model_json, cost_json)
    check_symbols(lag.expr, lag.jet, lag.m)
    derivation = Derivation(
        expression_key(lag.expr, lag.n, lag.m),
        lag.n,
        lag.m,
        _compile_source(lag.expr, lag.jet, lag.m),
        pickle.dumps((lag.expr, lag.jet)),
    )
    return Record(derivation, hand_source(MODEL_SPEC.validate_json(model_json)))


_MEMO: OrderedDict[tuple[str, str], Record] = OrderedDict()
_MEMO_MAX = 128
_MEMO_LOCK = threading.Lock()


def derive(model_json: str, cost_json: str, cache_dir: str | None = None) -> Record:
    """The record of a model and cost (JSON of their specs): from this process, else from
    ``cache_dir`` (default :func:`solver.derivation.kernels.default_cache_dir`), else derived and
    left there.

    Raises
    ------
    ValueError
        As :func:`solver.formulation.costs.build_lagrangian` and
        :func:`solver.formulation.problem.check_symbols`
        (a record is written only for a Lagrangian that passed them).
    """
    with _MEMO_LOCK:
        record = _MEMO.get((model_json, cost_json))
    directory = _usable(cache_dir or default_cache_dir())
    key = record_key(model_json, cost_json) if directory else ""
    stored = False
    if record is None and directory:
        record = _load(directory, key)
        stored = record is not None
    if record is None:
        record = _derived(model_json, cost_json)
    if directory and not stored and _find(directory, key, _PREFIX, _SUFFIX) is None:
        with contextlib.suppress(OSError):  # a record not written is derived again next time
            _write(directory, key, _text(key, record), _PREFIX, _SUFFIX)
    with _MEMO_LOCK:
        _MEMO[(model_json, cost_json)] = record
        _MEMO.move_to_end((model_json, cost_json))
        if len(_MEMO) > _MEMO_MAX:
            _MEMO.popitem(last=False)
    return record

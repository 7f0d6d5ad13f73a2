"""What a model file holds: one table of fields, and saving, loading and checking made from it.

:data:`FIELDS` lists every entry of the file (a ``NAME.npy`` array or a ``meta.json`` key)
with its kind, its shape in the dimensions of :data:`DIMENSIONS`, the learned attribute of
:class:`~oc_imitation.model.TaskModel` it holds and the format version that added it.
:func:`save_model` writes the table's fields of a fitted model; :func:`load_model` reads them
back, refusing a file (:class:`~oc_imitation.exceptions.ModelFileError`) whose entries are
missing, of the wrong kind, or whose shapes disagree with each other (a file with a valid
checksum may still have been written by something else than :func:`save_model`). The
container itself (ZIP layout, version, checksum, size bounds) is :mod:`oc_imitation.modelfile`.

To store a new learned attribute, add its row (with ``since`` the new
:data:`~oc_imitation.modelfile.VERSION`) and, if it is made of several entries, its
:data:`COMPOSITES` entry; the README's field list follows the table (a test checks it).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from .demonstrations.dataset import TASK_OBJECT, Signal
from .demonstrations.names import printable_spec, unprintable
from .encoding.motion import MOTION_BLOCKS
from .encoding.offset import Complement
from .encoding.recognition import Recognizer, recognition_hmm
from .encoding.retrieval import KeyPoints
from .encoding.space import GestureSpace
from .exceptions import ModelFileError
from .hmm.dwell import DwellChain
from .hmm.engine import check_parameters
from .hmm.full import as_gaussian_hmm
from .metric.weights import Representation
from .modelfile import read_model_file, write_model_file

if TYPE_CHECKING:
    from .model import TaskModel

    Model = TypeVar("Model", bound=TaskModel)


class Kind(NamedTuple):
    """How one kind of entry is stored.

    ``encode`` maps the learned value to what is written, ``decode`` what is read back to the
    learned value (raising TypeError or ValueError on a wrong type); ``dtype`` is the NumPy kind
    letters an array may have (None: a ``meta.json`` entry).
    """

    encode: Callable[[Any], Any]
    decode: Callable[[Any], Any]
    dtype: str | None


def _of(types: type | tuple[type, ...], what: str) -> Callable[[Any], Any]:
    def check(value: Any) -> Any:
        if isinstance(value, bool) or not isinstance(value, types):  # JSON's true is no number
            raise TypeError(f"expected {what}, got {type(value).__name__}")
        return value
    return check


def _texts(value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise TypeError("expected a list of strings")
    return tuple(value)


#: Most characters of a "text" entry.
MAX_TEXT = 256


def _text(value: Any) -> str:
    """Check a "text" entry: a string of printable characters, at most :data:`MAX_TEXT` of them."""
    text = _of(str, "a string")(value)
    if len(text) > MAX_TEXT:
        raise ValueError(f"{len(text)} characters, more than {MAX_TEXT}")
    bad = unprintable(text)
    if bad is not None:
        raise ValueError(f"holds the control character {bad}")
    return text


def _representation(r: dict[str, Any]) -> Representation:
    return Representation(r["hand"], tuple(r["absolute"]), tuple(r["relative"]), r["chosen"],
                          r.get("object", TASK_OBJECT))


#: The kinds of :attr:`Field.kind`.
KINDS: dict[str, Kind] = {
    # arrays
    "float": Kind(lambda v: np.asarray(v, dtype=np.float64),
                  lambda a: a.astype(np.float64, copy=False), "f"),
    "int": Kind(lambda v: np.asarray(v, dtype=np.int64),
                lambda a: a.astype(np.int64, copy=False), "iu"),
    "bool": Kind(lambda v: np.asarray(v, dtype=bool), lambda a: a, "b"),
    "scalar": Kind(lambda v: np.array([float(v)]), lambda a: float(a[0]), "f"),  # shape (1,)
    # meta.json
    "number": Kind(float, lambda v: float(_of((int, float), "a number")(v)), None),
    "integer": Kind(int, _of(int, "an integer"), None),
    "text": Kind(_text, _text, None),
    "texts": Kind(lambda v: [str(x) for x in v], _texts, None),
    "signals": Kind(lambda v: [s.spec() for s in v],
                    lambda v: tuple(Signal(**printable_spec(s)) for s in _of(list, "a list")(v)),
                    None),
    "representations": Kind(lambda v: [r._asdict() for r in v],
                            lambda v: [_representation(r) for r in _of(list, "a list")(v)], None),
    "params": Kind(dict, _of(dict, "an object"), None),
    "record": Kind(dict, _of(dict, "an object"), None),
}


class Field(NamedTuple):
    """One entry of the model file.

    Attributes
    ----------
    name : str
        The array ``NAME.npy``, or the ``meta.json`` key.
    kind : str
        One of :data:`KINDS`: arrays are "float" (float64), "int" (int64), "bool", "scalar"
        (a float stored as shape (1,)); metadata is "number", "integer", "text" (printable, at
        most :data:`MAX_TEXT` characters), "texts",
        "signals", "representations", "params" (the estimator's parameters) or "record" (a
        JSON object, e.g. the robot of the demonstrations).
    shape : tuple of str or int
        Dimensions (names of :data:`DIMENSIONS`, or sizes) of an array, or the length of a
        list; () for a number.
    attribute : str
        The learned attribute it holds, ``"attr.part"`` for a part of one made of several
        entries (:data:`COMPOSITES`); "get_params()" for the estimator's parameters.
    since : int
        The format version that added it.
    rule : str
        A check on the values beyond the shape, one of :data:`RULES`, or "".
    default : float or None
        What a file without it reads as (filled to its shape); None: required.
    """

    name: str
    kind: str
    shape: tuple[str | int, ...]
    attribute: str
    since: int
    rule: str = ""
    default: float | None = None

    @property
    def in_meta(self) -> bool:
        """Whether the entry is a ``meta.json`` key (not an array)."""
        return KINDS[self.kind].dtype is None


#: Dimensions of the shapes in :data:`FIELDS`. ``n_states``, ``n_kept``, ``n_motion`` and
#: ``n_dropped`` are values in the file (:data:`_VALUED`); each of the others is set by the
#: first entry of the table that has it, and every other entry must agree.
DIMENSIONS = {
    "n_signals": "signals recorded",
    "n_kept": "signals the HMM encodes (true entries of `kept`)",
    "n_dropped": "n_signals - n_kept",
    "n_states": "states of the fully-connected HMM (`n_states`)",
    "n_components": "principal components of the gesture space",
    "n_motion": "features recognition reads: every signal, its velocity and acceleration (3 n_signals)",
    "n_rec_components": "principal components of the recognition HMM's gesture space",
    "n_rec_states": "states of the left-right recognition HMM (Sec. 2.1's, capped by the shortest demonstration)",
    "n_phases": "phases of W(t): as many as the left-right HMM of Sec. 2.1 has states",
    "n_phase_keys": "key-points of the phases on W(t)'s reference demonstration",
    "n_demos": "training demonstrations",
    "n_candidates": "numbers of states scored by BIC",
    "n_keys": "key-points of the reference demonstration's Viterbi path",
    "n_paths": "Viterbi paths the key-points come from (1)",
    "n_curve": "samples of the time-normalised mean curve",
    "n_objects": "objects of the demonstrations",
    "n_hands": "hands described (one representation each)",
    "n_end_effectors": "end effectors the hand signals describe",
}

#: The model file: every entry, in the order it is checked.
FIELDS: tuple[Field, ...] = (
    # meta.json
    Field("params", "params", (), "get_params()", 1),
    Field("signals", "signals", ("n_signals",), "signals_", 1),
    Field("n_states", "integer", (), "n_states_", 1, rule="positive"),
    Field("log_likelihood", "number", (), "log_likelihood_", 1),
    Field("threshold", "number", (), "threshold_", 1),
    Field("offset_threshold", "number", (), "offset_threshold_", 7),
    Field("representations", "representations", ("n_hands",), "representations_", 1),
    Field("end_effectors", "texts", ("n_end_effectors",), "end_effectors_", 3),
    Field("objects", "texts", ("n_objects",), "objects_.names", 3),
    Field("rate_hz", "number", (), "rate_hz_", 3, rule="finite positive"),
    Field("duration_s", "number", (), "duration_", 3, rule="finite positive"),
    Field("robot", "record", (), "robot_", 10),
    Field("run_id", "text", (), "run_id_", 10),
    # arrays: what to imitate (Sec. 2.1, Eq. 2 and 5)
    Field("variability", "float", ("n_signals",), "variability_", 1),
    Field("variability_naive", "float", ("n_signals",), "variability_naive_", 2,
          default=np.nan),
    Field("weight", "float", ("n_signals",), "weights_", 1),
    Field("kept", "bool", ("n_signals",), "kept_", 1),
    Field("controller_weight", "float", ("n_signals",), "controller_weights_", 1),
    # the gesture space and the HMM on it (Sec. 2.2)
    Field("space_scale", "float", ("n_kept",), "space_.scale", 2),
    Field("space_projection", "float", ("n_kept", "n_components"), "space_.projection", 2),
    Field("space_residual_var", "scalar", (1,), "space_.residual_var", 2, rule="positive"),
    Field("startprob", "float", ("n_states",), "hmm_.startprob_", 1),
    Field("transmat", "float", ("n_states", "n_states"), "hmm_.transmat_", 1),
    Field("means", "float", ("n_states", "n_components"), "hmm_.means_", 1),
    Field("covars", "float", ("n_states", "n_components", "n_components"), "hmm_.covars_", 1),
    Field("bic_states", "int", ("n_candidates",), "bic_.states", 1),
    Field("bic_scores", "float", ("n_candidates",), "bic_.scores", 1),
    # recognition
    Field("dropped_std", "float", ("n_dropped",), "complement_.dropped_std", 2),
    Field("offset_loc", "float", ("n_signals",), "complement_.offset_loc", 2),
    Field("offset_scale", "float", ("n_signals",), "complement_.offset_scale", 2),
    Field("offset_dof", "scalar", (1,), "complement_.offset_dof", 2, rule="positive"),
    Field("loo_scores", "float", ("n_demos",), "loo_scores_", 2),
    # the recognition HMM on every signal, its velocity and acceleration, its phases' dwell laws
    Field("rec_space_scale", "float", ("n_motion",), "recognizer_.scale", 11, rule="positive"),
    Field("rec_space_projection", "float", ("n_motion", "n_rec_components"),
          "recognizer_.projection", 7),
    Field("rec_space_residual_var", "scalar", (1,), "recognizer_.residual_var", 7,
          rule="positive"),
    Field("rec_startprob", "float", ("n_rec_states",), "recognizer_.startprob_", 9),
    Field("rec_transmat", "float", ("n_rec_states", "n_rec_states"), "recognizer_.transmat_", 9),
    Field("rec_means", "float", ("n_rec_states", "n_rec_components"), "recognizer_.means_", 9),
    Field("rec_covars", "float", ("n_rec_states", "n_rec_components", "n_rec_components"),
          "recognizer_.covars_", 9),
    Field("rec_dwell_stages", "int", ("n_rec_states",), "recognizer_.stages", 10,
          rule="positive"),
    Field("rec_dwell_stay", "float", ("n_rec_states",), "recognizer_.stay", 10),
    # retrieval (Fig. 9)
    Field("state_means", "float", ("n_states", "n_kept"), "state_means_", 2),
    Field("object_motion_means", "float", ("n_states", "n_signals"), "object_motion_means_", 2),
    Field("key_s", "float", ("n_keys",), "keypoints_.s", 1),
    Field("key_state", "int", ("n_keys",), "keypoints_.state", 1, rule="state index"),
    Field("key_lengths", "int", ("n_paths",), "keypoints_.lengths", 1, rule="splits n_keys"),
    Field("mean_curve", "float", ("n_curve", "n_signals"), "mean_curve_", 1),
    Field("object_positions", "float", ("n_objects", 3), "objects_.positions", 3),
    # the time-varying weights W(t)
    Field("state_weights", "float", ("n_phases", "n_signals"), "state_weights_", 5),
    Field("state_measured", "bool", ("n_phases",), "state_measured_", 5),
    Field("phase_means", "float", ("n_phases", "n_signals"), "phase_means_", 6),
    Field("phase_key_s", "float", ("n_phase_keys",), "phase_keypoints_.s", 6),
    Field("phase_key_state", "int", ("n_phase_keys",), "phase_keypoints_.state", 6,
          rule="phase index"),
    Field("phase_covariances", "float", ("n_phases", "n_signals", "n_signals"),
          "phase_covariances_", 8),
)

#: Dimensions that are values in the file: name -> (the entries giving it, its size).
_VALUED: dict[str, tuple[str, Callable[[dict[str, Any]], int]]] = {
    "n_states": ("'n_states'", lambda v: v["n_states"]),
    "n_kept": ("'kept'", lambda v: int(np.count_nonzero(v["kept"]))),
    "n_motion": ("'signals'", lambda v: MOTION_BLOCKS * len(v["signals"])),
    "n_dropped": ("'signals' and 'kept'",
                  lambda v: len(v["signals"]) - int(np.count_nonzero(v["kept"]))),
}

#: Checks of :attr:`Field.rule`: (value, size of a dimension) -> what is wrong, or "".
RULES: dict[str, Callable[[Any, Callable[[str], int]], str]] = {
    "positive": lambda v, size: "" if np.all(np.asarray(v) > 0) else "must be > 0",
    "finite positive": lambda v, size: ("" if np.all(np.isfinite(v) & (np.asarray(v) > 0))
                                        else "must be a finite number > 0"),
    "state index": lambda v, size: ("" if np.all((v >= 0) & (v < size("n_states")))
                                    else f"must be state indices in [0, {size('n_states')})"),
    "phase index": lambda v, size: ("" if np.all((v >= 0) & (v < size("n_phases")))
                                    else f"must be phase indices in [0, {size('n_phases')})"),
    "splits n_keys": lambda v, size: ("" if len(v) and np.all(v >= 0)
                                      and int(v.sum()) == size("n_keys")
                                      else f"must be >= 1 lengths summing to {size('n_keys')}"),
}


class Composite(NamedTuple):
    """A learned attribute stored as several entries (``"attr.part"`` in :data:`FIELDS`).

    ``parts`` maps its value to the parts by name, ``build`` the parts (and the model, its simple
    attributes set) back to its value.
    """

    parts: Callable[[Any], dict[str, Any]]
    build: Callable[[dict[str, Any], Any], Any]


def _hmm(p: dict[str, Any], model: Any) -> Any:
    hmm = as_gaussian_hmm(p["startprob_"], p["transmat_"], p["means_"], p["covars_"])
    check_parameters(hmm)  # hmmlearn's own checks: stochastic rows
    return hmm


def _recognition_hmm(p: dict[str, Any]) -> Any:
    hmm = recognition_hmm(p["startprob_"], p["transmat_"], p["means_"], p["covars_"])
    check_parameters(hmm)
    return hmm


def _hmm_parts(h: Any) -> dict[str, Any]:
    return {"startprob_": h.startprob_, "transmat_": h.transmat_, "means_": h.means_,
            "covars_": h.covars_}


def _keypoint_parts(keypoints: list[KeyPoints]) -> dict[str, Any]:
    return {"s": np.concatenate([k.s for k in keypoints]),
            "state": np.concatenate([k.state for k in keypoints]),
            "lengths": [len(k.s) for k in keypoints]}


def _keypoints(p: dict[str, Any], model: Any) -> list[KeyPoints]:
    bounds = np.cumsum(np.r_[0, p["lengths"]])
    return [KeyPoints(p["s"][i:j], p["state"][i:j]) for i, j in zip(bounds[:-1], bounds[1:])]


COMPOSITES: dict[str, Composite] = {
    "space_": Composite(lambda s: s._asdict(), lambda p, m: GestureSpace(**p)),
    "hmm_": Composite(lambda h: _hmm_parts(h), _hmm),
    "bic_": Composite(lambda b: {"states": sorted(b), "scores": [b[k] for k in sorted(b)]},
                      lambda p, m: {int(k): float(v) for k, v in zip(p["states"], p["scores"])}),
    "complement_": Composite(lambda c: c._asdict(), lambda p, m: Complement(kept=m.kept_, **p)),
    "recognizer_": Composite(
        lambda r: {**_hmm_parts(r.hmm), **r.space._asdict(), **r.dwell._asdict()},
        lambda p, m: Recognizer(_recognition_hmm(p), GestureSpace(p["scale"], p["projection"],
                                                                  p["residual_var"]),
                                DwellChain(p["stages"], p["stay"]))),
    "keypoints_": Composite(_keypoint_parts, _keypoints),
    "phase_keypoints_": Composite(lambda k: k._asdict(), lambda p, m: KeyPoints(**p)),
    "objects_": Composite(
        lambda o: {"names": list(o), "positions": np.array(list(o.values()), dtype=float).reshape(-1, 3)},
        lambda p, m: {n: np.asarray(x, dtype=float) for n, x in zip(p["names"], p["positions"],
                                                                      strict=True)}),
}


def save_model(model: TaskModel, path: str | os.PathLike) -> None:
    """Write every field of a fitted ``model`` to ``path`` (atomic, checksummed)."""
    parts = {attr: c.parts(getattr(model, attr)) for attr, c in COMPOSITES.items()}
    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, object] = {}
    for f in FIELDS:
        attr, _, part = f.attribute.partition(".")
        value = (model.get_params() if f.kind == "params"
                 else parts[attr][part] if part else getattr(model, attr))
        (meta if f.in_meta else arrays)[f.name] = KINDS[f.kind].encode(value)
    write_model_file(path, arrays, meta)


def load_model(cls: type[Model], path: str | os.PathLike) -> Model:
    """Read a model written by :func:`save_model`; a bad file is a :class:`ModelFileError`."""
    arrays, meta = read_model_file(path)
    try:
        values = _checked_values(arrays, meta)
        model = cls(**values["params"])
        parts: dict[str, dict[str, Any]] = {}
        for f in FIELDS:
            attr, _, part = f.attribute.partition(".")
            if part:
                parts.setdefault(attr, {})[part] = values[f.name]
            elif f.kind != "params":
                setattr(model, attr, values[f.name])
        for attr, p in parts.items():
            setattr(model, attr, COMPOSITES[attr].build(p, model))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ModelFileError(path, f"model file is missing or has malformed content ({exc}); "
                             "re-run `oc-imitation learn`") from None
    return model


def _checked_values(arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> dict[str, Any]:
    """Every field decoded, its kind, shape and rule checked; ValueError or TypeError if not."""
    values: dict[str, Any] = {}
    dims: dict[str, int] = {}
    bound_by: dict[str, str] = {}
    for f in FIELDS:
        stored = meta if f.in_meta else arrays
        kind = KINDS[f.kind]
        if f.name not in stored:
            if f.default is None:
                where = "metadata entry" if f.in_meta else "array"
                raise ValueError(f"no {where} {f.name!r}, stored since format version {f.since}")
            stored = {f.name: np.full(tuple(_known(d, dims, values) for d in f.shape), f.default)}
        raw = stored[f.name]
        if kind.dtype is not None and raw.dtype.kind not in kind.dtype:
            raise TypeError(f"array {f.name!r} has dtype {raw.dtype}, expected {f.kind}")
        if kind.dtype is None and f.shape and not isinstance(raw, list):
            raise TypeError(f"metadata entry {f.name!r} is not a list")
        shape = np.shape(raw) if kind.dtype is not None else (len(raw),) if f.shape else ()
        if len(shape) != len(f.shape):
            raise ValueError(f"array shapes do not agree with each other: {f.name!r} has "
                             f"shape {shape}, expected {_spelled(f.shape)}")
        for size, dim in zip(shape, f.shape):
            expected = _size(dim, dims, values)
            if expected is None:
                dims[str(dim)], bound_by[str(dim)] = size, f.name
            elif size != expected:
                source = (f"in {bound_by[str(dim)]!r}" if str(dim) in bound_by
                          else f"by {_VALUED[str(dim)][0]}" if str(dim) in _VALUED
                          else "always")
                raise ValueError(f"array shapes do not agree with each other: {dim} is "
                                 f"{expected} {source} but {size} in {f.name!r}")
        try:
            values[f.name] = kind.decode(raw)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{f.name!r}: {exc}") from None
        problem = RULES[f.rule](values[f.name], lambda d: _known(d, dims, values)) if f.rule else ""
        if problem:
            raise ValueError(f"{f.name!r} {problem}")
    return values


def _size(dim: str | int, dims: dict[str, int], values: dict[str, Any]) -> int | None:
    """Return the size of ``dim`` so far, None while no entry has set it."""
    if isinstance(dim, int):
        return dim
    if dim in _VALUED:
        return _VALUED[dim][1](values)
    return dims.get(dim)


def _known(dim: str | int, dims: dict[str, int], values: dict[str, Any]) -> int:
    size = _size(dim, dims, values)
    if size is None:  # the table's order sets every dimension a default or a rule uses first
        raise ValueError(f"{dim} is not known yet")
    return size


def _spelled(shape: tuple[str | int, ...]) -> str:
    return "(" + ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "") + ")"

"""Recognition on the public recordings of ``tests/data`` against 1-NN Euclidean distance.

The recognition HMM alone (:func:`~oc_imitation.encoding.recognition.fit_recognizer`, no
leave-one-out thresholds), learnt one model a class from each class's folder of CSVs as
``oc-imitation learn`` reads it, on the archive's own train/test split.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from oc_imitation.demonstrations.io import load_demo_folder
from oc_imitation.encoding.offset import fit_complement
from oc_imitation.encoding.recognition import fit_recognizer, log_likelihood
from oc_imitation.hmm.left_right import left_right_states

DATA = Path(__file__).parent / "data"


def _class_folder(recordings: list[np.ndarray], folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """Write one class's recordings as CSVs, read them back: default ranges and resolutions."""
    folder.mkdir(parents=True)
    names = ",".join(f"c{k}" for k in range(recordings[0].shape[1]))
    for k, X in enumerate(recordings):
        np.savetxt(folder / f"{k:04d}.csv", X, delimiter=",", header=names, comments="")
    demo_set = load_demo_folder(folder)
    return (np.array([s.range for s in demo_set.signals]),
            np.array([s.resolution for s in demo_set.signals]))


@pytest.mark.parametrize("name", ["GunPoint", "BasicMotions"])
def test_argmax_errs_at_most_half_as_often_as_1nn_euclidean(name: str, tmp_path: Path) -> None:
    """Argmax errs at most half as often as 1-NN Euclidean distance.

    The maximum-likelihood class over one model a class against the nearest training
    recording (all recordings have the same length): on GunPoint, whose two gestures differ
    in a brief dip and overshoot, 1-NN Euclidean misses some 9 %; the recogniser at most half
    of that. Fails if the phases, features or densities stop telling the gestures apart.
    """
    with np.load(DATA / f"{name}.npz") as z:
        Xtr, ytr = z["X_train"], z["y_train"].astype(str)
        Xte, yte = z["X_test"], z["y_test"].astype(str)
    classes = sorted(set(ytr))
    models = []
    for c in classes:
        demos = [x.T for x, y in zip(Xtr, ytr, strict=True) if y == c]
        ranges, res = _class_folder(demos, tmp_path / c)
        n_phases = left_right_states([len(d) for d in demos])
        models.append((fit_recognizer(demos, ranges, res, n_phases),
                       fit_complement(demos, np.ones(len(ranges), dtype=bool), res)))
    scores = np.array([[log_likelihood(r, c, x.T).total for r, c in models] for x in Xte])
    ours = int(np.sum(np.array(classes)[scores.argmax(axis=1)] != yte))
    flat_tr, flat_te = Xtr.reshape(len(Xtr), -1), Xte.reshape(len(Xte), -1)
    d = ((flat_te[:, None, :] - flat_tr[None, :, :]) ** 2).sum(axis=2)
    euclid = int(np.sum(ytr[d.argmin(axis=1)] != yte))
    assert ours <= euclid / 2, (ours, euclid)

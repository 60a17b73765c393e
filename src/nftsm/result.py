"""Result of one simulation: named time series, the scenario that made them, provenance.

A Result is data only; metrics (:mod:`nftsm.metrics`) and figures (:mod:`nftsm.outputs.plots`) are
functions of it. It saves to and loads from a folder of plain files: ``timeseries.csv``,
``scenario.toml`` and ``provenance.json``, each written atomically.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nftsm.scenario.schema import Scenario, load_scenario

CORE_PACKAGES = ("nftsm", "numpy", "scipy", "numba")


def package_versions(*extra: str) -> dict[str, str]:
    """Installed versions of the core packages and of ``extra`` ones (``"unknown"`` if absent)."""
    from importlib import metadata

    versions = {}
    for package in CORE_PACKAGES + extra:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "unknown"
    return versions


def temporary_beside(path: str | Path, suffix: str = ".tmp") -> Path:
    """An empty temporary file in ``path``'s folder (created if missing), ending in ``suffix``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    return Path(name)


def move_into_place(tmp: str | Path, path: str | Path) -> None:
    """Flush ``tmp`` to disk, give it the mode a new file would get, and rename it to ``path``."""
    with open(tmp, "rb+") as handle:
        os.fsync(handle.fileno())
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600
    os.replace(tmp, path)


def write_atomic(path: str | Path, text: str | bytes) -> None:
    """Write a file so that it is either absent, old, or complete: temp file, fsync, rename."""
    tmp = temporary_beside(path)
    try:
        tmp.write_bytes(text.encode() if isinstance(text, str) else text)
        move_into_place(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@dataclass(frozen=True)
class Result:
    """Time series of one run.

    Attributes
    ----------
    signals : dict of numpy.ndarray
        Each of shape ``(n_t,)``: ``t, x, y, theta, x_r, y_r, theta_r, v_r, w_r, x_e, y_e,
        theta_e, v, w, v_c, w_c, e1, e2, tau1, tau2, delta1, delta2, delta_hat1, delta_hat2, s1,
        s2, xi1`` (SI units; ``theta_r`` unwrapped).
    weights : numpy.ndarray
        RBF weights, shape ``(n_t, 2, nodes)``.
    scenario : Scenario
        The resolved scenario that produced the run.
    provenance : dict
        Package versions, seed, wall time.
    """

    signals: dict[str, np.ndarray]
    weights: np.ndarray
    scenario: Scenario
    provenance: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; signals: {', '.join(self.signals)}") from None

    @property
    def t(self) -> np.ndarray:
        """Time grid (s), shape ``(n_t,)``."""
        return self.signals["t"]

    def columns(self) -> dict[str, np.ndarray]:
        """All signals plus the weights as ``W1_1 .. W1_n, W2_1 .. W2_n`` columns."""
        cols = dict(self.signals)
        for i in range(self.weights.shape[1]):
            for j in range(self.weights.shape[2]):
                cols[f"W{i + 1}_{j + 1}"] = self.weights[:, i, j]
        return cols

    def save(self, folder: str | Path) -> Path:
        """Write ``timeseries.csv``, ``scenario.toml`` and ``provenance.json`` into ``folder``."""
        folder = Path(folder)
        cols = self.columns()
        table = np.column_stack(list(cols.values()))
        lines = [",".join(cols)]
        lines += [",".join(repr(float(v)) for v in row) for row in table]
        write_atomic(folder / "timeseries.csv", "\n".join(lines) + "\n")
        write_atomic(folder / "scenario.toml", self.scenario.to_toml())
        write_atomic(folder / "provenance.json", json.dumps(self.provenance, indent=2, sort_keys=True) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """Read a folder written by :meth:`save` (bit-exact round trip)."""
        folder = Path(folder)
        scenario = load_scenario(folder / "scenario.toml")
        with open(folder / "timeseries.csv") as handle:
            header = handle.readline().strip().split(",")
        data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
        cols = {name: data[:, i].copy() for i, name in enumerate(header)}
        nodes = scenario.estimator.nodes
        weights = np.stack(
            [np.stack([cols.pop(f"W{i + 1}_{j + 1}") for j in range(nodes)], axis=-1) for i in range(2)], axis=1
        )
        provenance_path = folder / "provenance.json"
        provenance = json.loads(provenance_path.read_text()) if provenance_path.exists() else {}
        return cls(signals=cols, weights=weights, scenario=scenario, provenance=provenance)


def result_from_trace(scenario: Scenario, trace: np.ndarray, weight_trace: np.ndarray, provenance: dict[str, Any],
                      copy: bool = True) -> Result:
    """The :class:`Result` of a kernel trace: every path that simulates builds its Result here.

    Parameters
    ----------
    scenario : Scenario
        The scenario simulated.
    trace : numpy.ndarray
        Shape ``(n, N_SIGNALS)``: one row per output time, the columns of :data:`nftsm.kernel.layout.SIGNALS`.
    weight_trace : numpy.ndarray
        Shape ``(n, 2 * nodes)``: the RBF weights ``W1, W2`` at those times.
    provenance : dict
        The run's provenance.
    copy : bool
        Copy the columns (default); ``False`` keeps views of ``trace`` (a batch reusing its buffers
        copies later or consumes the Result at once).

    Returns
    -------
    Result
        Signals named as :data:`~nftsm.kernel.layout.SIGNALS`, ``theta_r`` unwrapped; weights of
        shape ``(n, 2, nodes)``.
    """
    from nftsm.kernel.layout import SIGNALS

    signals = {name: (trace[:, i].copy() if copy else trace[:, i]) for i, name in enumerate(SIGNALS)}
    signals["theta_r"] = np.unwrap(signals["theta_r"])
    weights = weight_trace.reshape(trace.shape[0], 2, scenario.estimator.nodes)
    return Result(signals=signals, weights=weights, scenario=scenario, provenance=provenance)

"""n-slack structural SVM over on-disk working sets: cutting planes + block-coordinate Frank-Wolfe.

Same objective as :mod:`cog_ros.core.cog.ssvm` (thesis Eq. 3.1, ``lam = 1 / C``), solved the
cutting-plane way (Joachims et al. 2009) so that memory does not grow with the data:

* Each example ``i`` keeps a working set of at most ``max_constraints`` constraint vectors
  ``ψ_ik = φ(y_i) − φ(y_k)`` with losses ``Δ_ik``, found by exact loss-augmented inference over
  the whole frame (:mod:`cog_ros.core.cog.mining`) in mining rounds. The vectors live on disk
  (one float16 ``.npy`` per example, rewritten under a new generation name when they change).
* The dual block of example ``i`` is a convex combination of its corners
  ``(ψ_ik / (lam n), Δ_ik / n)`` and the zero corner of the truth itself, so it is stored as the
  weights ``alpha[i, :count[i]]`` only (the truth's weight is ``1 − Σ alpha``). In memory: ``w``,
  ``ell`` and these small (n, max_constraints) tables — a few bytes per example.
* :meth:`WorkingSetSsvm.solve_epoch` visits the examples in a random order and takes
  ``steps_per_visit`` BCFW steps with exact line search on the working set of each.

Because the dual variables are feasible for the full problem, ``dual = ell − lam/2 ||w||²`` is a
lower bound of the optimum; with the exact hinges of a mining pass, ``primal − dual`` is a true
duality gap. Checkpoints (:meth:`save`) are atomic and name the generation of every example file,
so a run killed anywhere resumes from the last checkpoint exactly. A solver holds an exclusive
lock on its directory (``.lock``, released when the solver or its process goes away), so a
second run pointed at the same folder stops with an error instead of deleting the first one's
files.
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
from typing import IO, Any

import numpy as np

from cog_ros.core.errors import DatasetError, InputError

_STATE = 'solver.npz'
_TABLES = ('count', 'generation', 'loss', 'key', 'alpha')


def atomic_save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    with open(tmp, 'wb') as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def _lock_directory(directory: Path) -> IO[bytes]:
    """An open ``directory/.lock`` holding an exclusive lock (created with the directory)."""
    directory.mkdir(parents=True, exist_ok=True)
    handle = open(directory / '.lock', 'wb')  # noqa: SIM115 - held for the solver's life
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        handle.close()
        raise InputError(
            f'{directory}: another training run is using this folder (it holds .lock); '
            'wait for it or use another work folder'
        ) from exc
    return handle


class WorkingSetSsvm:
    """The solver state of one category (module docstring). Create with :meth:`create` or
    :meth:`open`; :attr:`info` is a JSON-serialisable dict saved with every checkpoint."""

    def __init__(
        self,
        directory: Path,
        *,
        num_examples: int,
        dim: int,
        lam: float,
        max_constraints: int,
    ) -> None:
        if num_examples < 1:
            raise InputError(f'num_examples: expected >= 1, got {num_examples}')
        if not lam > 0:
            raise InputError(f'lam: expected > 0, got {lam}')
        if max_constraints < 2:
            raise InputError(f'max_constraints: expected >= 2, got {max_constraints}')
        self.directory = Path(directory)
        self.n, self.dim, self.lam, self.cap = num_examples, dim, float(lam), max_constraints
        self.w = np.zeros(dim)
        self.ell = 0.0
        self.count = np.zeros(num_examples, np.int64)
        self.generation = np.zeros(num_examples, np.int64)
        self.loss = np.zeros((num_examples, max_constraints))
        self.key = np.zeros((num_examples, max_constraints), np.int64)
        self.alpha = np.zeros((num_examples, max_constraints))
        self.info: dict[str, Any] = {}
        self._stale: list[Path] = []
        self._lock: IO[bytes] | None = None

    # --- persistence -------------------------------------------------------------------------

    @classmethod
    def create(
        cls, directory: Path, *, num_examples: int, dim: int, lam: float, max_constraints: int
    ) -> WorkingSetSsvm:
        """A fresh solver in ``directory`` (created; any older state in it is discarded)."""
        directory = Path(directory)
        lock = _lock_directory(directory)
        (directory / 'examples').mkdir(parents=True, exist_ok=True)
        for old in (directory / 'examples').glob('*.npy'):
            old.unlink()
        (directory / _STATE).unlink(missing_ok=True)
        solver = cls(
            directory,
            num_examples=num_examples,
            dim=dim,
            lam=lam,
            max_constraints=max_constraints,
        )
        solver._lock = lock
        return solver

    @classmethod
    def open(cls, directory: Path) -> WorkingSetSsvm:
        """The solver as of its last checkpoint in ``directory``."""
        path = Path(directory) / _STATE
        lock = _lock_directory(Path(directory))
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError) as exc:
            lock.close()
            raise DatasetError(f'{path}: no readable solver checkpoint ({exc})') from exc
        solver = cls(
            Path(directory),
            num_examples=len(data['count']),
            dim=len(data['w']),
            lam=float(data['lam']),
            max_constraints=data['loss'].shape[1],
        )
        solver.w = data['w'].astype(np.float64)
        solver.ell = float(data['ell'])
        for name in _TABLES:
            setattr(solver, name, data[name].copy())
        solver.info = json.loads(str(data['info']))
        solver._lock = lock
        for i in np.flatnonzero(solver.count):
            if not solver._path(int(i)).exists():
                raise DatasetError(f'{solver._path(int(i))}: working-set file missing')
        solver._remove_unreferenced()
        return solver

    def close(self) -> None:
        """Release the directory lock (the state stays on disk; :meth:`open` resumes it)."""
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self) -> WorkingSetSsvm:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def save(self) -> None:
        """Atomic checkpoint; files of older generations are deleted afterwards."""
        arrays = {name: getattr(self, name) for name in _TABLES}
        arrays.update(
            w=self.w,
            ell=np.array(self.ell),
            lam=np.array(self.lam),
            info=np.array(json.dumps(self.info)),
        )
        atomic_save_npz(self.directory / _STATE, arrays)
        for path in self._stale:
            path.unlink(missing_ok=True)
        self._stale.clear()

    def _path(self, i: int, generation: int | None = None) -> Path:
        gen = self.generation[i] if generation is None else generation
        return self.directory / 'examples' / f'ex{i:07d}_g{int(gen)}.npy'

    def _remove_unreferenced(self) -> None:
        live = {self._path(int(i)).name for i in np.flatnonzero(self.count)}
        for path in (self.directory / 'examples').glob('*.npy'):
            if path.name not in live:
                path.unlink()

    def psi(self, i: int) -> np.ndarray:
        """(count, D) float32 constraint vectors of example ``i``."""
        c = int(self.count[i])
        if c == 0:
            return np.zeros((0, self.dim), np.float32)
        return np.load(self._path(i), allow_pickle=False)[:c].astype(np.float32)

    # --- working sets --------------------------------------------------------------------------

    def add(self, i: int, psi: np.ndarray, losses: np.ndarray, keys: np.ndarray) -> int:
        """Add constraints (rows of ``psi`` (m, D), ``losses``, ``keys``) to example ``i``'s
        working set; keys already there are skipped. When the set is full, constraints with
        zero weight and the smallest violation under the current ``w`` make room (never one
        with weight). Returns how many were added."""
        psi = np.asarray(psi, np.float32).reshape(-1, self.dim)
        losses, keys = np.asarray(losses, np.float64), np.asarray(keys, np.int64)
        c = int(self.count[i])
        fresh = ~np.isin(keys, self.key[i, :c])
        psi, losses, keys = psi[fresh], losses[fresh], keys[fresh]
        if not len(keys):
            return 0
        old = self.psi(i)
        keep = np.arange(c)
        room = self.cap - c
        if len(keys) > room:
            free = np.flatnonzero(self.alpha[i, :c] == 0)
            violation = self.loss[i, free] - old[free].astype(np.float64) @ self.w
            evict = free[np.argsort(violation)][: len(keys) - room]
            keep = np.setdiff1d(keep, evict)
            room += len(evict)
        psi, losses, keys = psi[:room], losses[:room], keys[:room]
        if not len(keys):
            return 0
        rows = np.concatenate([old[keep], psi]).astype(np.float16)
        total = len(rows)
        for table, new in ((self.loss, losses), (self.key, keys), (self.alpha, 0.0)):
            kept = table[i, keep].copy()
            table[i] = 0
            table[i, : len(keep)] = kept
            table[i, len(keep) : total] = new
        if c:
            self._stale.append(self._path(i))
        self.generation[i] += 1
        self.count[i] = total
        path = self._path(i)
        tmp = path.with_name(f'.{path.name}.tmp')
        with open(tmp, 'wb') as f:
            np.save(f, rows)
        os.replace(tmp, path)
        return len(keys)

    # --- solver ----------------------------------------------------------------------------------

    def block(self, i: int, psi: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Example ``i``'s dual block ``(w_i, ell_i)``."""
        psi = self.psi(i) if psi is None else psi
        c = int(self.count[i])
        a = self.alpha[i, :c]
        return (a @ psi.astype(np.float64)) / (self.lam * self.n), float(
            a @ self.loss[i, :c]
        ) / self.n

    def recompute(self) -> None:
        """``w`` and ``ell`` summed afresh from every block (removes accumulated rounding)."""
        w, ell = np.zeros(self.dim), 0.0
        for i in np.flatnonzero(self.count):
            w_i, l_i = self.block(int(i))
            w += w_i
            ell += l_i
        self.w, self.ell = w, ell

    def dual(self) -> float:
        return self.ell - 0.5 * self.lam * float(self.w @ self.w)

    def primal(self, hinges: np.ndarray) -> float:
        """``lam/2 ||w||² + 1/n Σ H_i`` given every example's exact hinge under ``w``."""
        hinges = np.asarray(hinges, np.float64)
        if hinges.shape != (self.n,):
            raise InputError(f'hinges: expected shape ({self.n},), got {hinges.shape}')
        return 0.5 * self.lam * float(self.w @ self.w) + float(hinges.mean())

    def _visit(self, i: int, steps: int) -> float:
        c = int(self.count[i])
        psi = self.psi(i).astype(np.float64)
        w_i, l_i = self.block(i, psi)
        scale = self.lam * self.n
        first_gap = 0.0
        for step in range(steps):
            violation = self.loss[i, :c] - psi @ self.w
            s = int(np.argmax(violation))
            if violation[s] > 0:
                w_s, l_s = psi[s] / scale, self.loss[i, s] / self.n
            else:  # the truth's own zero corner
                s, w_s, l_s = -1, np.zeros(self.dim), 0.0
            d = w_i - w_s
            gap = self.lam * float(d @ self.w) - l_i + l_s
            if step == 0:
                first_gap = gap
            denom = self.lam * float(d @ d)
            gamma = 1.0 if denom <= 0 else min(max(gap / denom, 0.0), 1.0)
            if gamma == 0.0:
                break
            self.alpha[i, :c] *= 1.0 - gamma
            if s >= 0:
                self.alpha[i, s] += gamma
            self.w -= gamma * d
            self.ell += gamma * (l_s - l_i)
            w_i = (1.0 - gamma) * w_i + gamma * w_s
            l_i = (1.0 - gamma) * l_i + gamma * l_s
        return first_gap

    def solve_epoch(self, rng: np.random.Generator, *, steps_per_visit: int = 3) -> float:
        """One BCFW pass over the working sets (random order from ``rng``); returns the sum of
        the block gaps seen (a gap of the problem restricted to the working sets)."""
        if steps_per_visit < 1:
            raise InputError(f'steps_per_visit: expected >= 1, got {steps_per_visit}')
        total = 0.0
        for i in rng.permutation(self.n):
            if self.count[i]:
                total += self._visit(int(i), steps_per_visit)
        return total

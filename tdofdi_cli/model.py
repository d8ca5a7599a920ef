"""The nominal robot model: M̂(q) and n̂(q, v) of eq. (1)-(2), from Pinocchio.

A :class:`NominalModel` is a Pinocchio model reduced to the joints the log carries (the others
are locked at their neutral position), in the order the log gives them. Its terms are what the
observer needs:

- ``inertia``: M̂(q) (crba, with the built-in robot's reflected rotor inertia as armature);
- ``gravity``: g(q); ``nonlinear``: C(q, v) v + g(q) (rnea with zero acceleration).

Friction is not part of the nominal model (the paper's δ collects it). The batch evaluation
(:meth:`NominalModel.batch_terms`) runs Pinocchio's ``rneaInParallel`` over a whole log, with
no per-sample Python loop.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from tdofdi_cli.errors import BadModel

if TYPE_CHECKING:
    import pinocchio

Dynamics = Literal["gravity", "full", "none"]
Inertia = Literal["diagonal", "full"]

# Samples per rneaInParallel call: bounds the memory of the batch path (about 40 MB a chunk
# for a 7-joint arm) while keeping the per-call overhead negligible.
_CHUNK = 32768


@dataclass(frozen=True)
class BatchTerms:
    """Nominal terms at every sample of a batch.

    ``inertia`` is (N, n) when only the diagonal is kept, (N, n, n) otherwise; ``bias`` is
    n̂ restricted to the selected terms, (N, n), in N m.
    """

    inertia: np.ndarray
    bias: np.ndarray


class NominalModel:
    """A Pinocchio model of the observed joints, in log order."""

    def __init__(self, model: pinocchio.Model, name: str, digest: str, urdf_path: str | None):
        self.model = model
        self.name = name
        self.urdf_path = urdf_path
        self.digest = digest
        self.joints: tuple[str, ...] = tuple(model.names[1:])
        self.n = model.nv
        self._data = model.createData()
        # Continuous joints are stored by Pinocchio as (cos q, sin q): remember where.
        self._continuous = [j.nq == 2 for j in model.joints[1:]]

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def load(
        cls,
        robot: str | None = None,
        urdf: str | os.PathLike[str] | None = None,
        joints: list[str] | tuple[str, ...] | None = None,
    ) -> NominalModel:
        """Load a built-in robot (``robot``) or a URDF file, reduced to ``joints``.

        Raises :class:`BadModel` for an unreadable URDF, an unknown robot or joint name, or a
        selected joint with more than one degree of freedom.
        """
        import pinocchio as pin

        from tdofdi_cli.robots import BUILTIN_ROBOTS, DEFAULT_ROBOT, builtin_urdf_text

        if robot is not None and urdf is not None:
            raise BadModel("give either --robot or --urdf, not both")
        armature: tuple[float, ...] | None = None
        if urdf is None:
            robot = robot or DEFAULT_ROBOT
            if robot not in BUILTIN_ROBOTS:
                raise BadModel(
                    f"unknown robot {robot!r}; built-in robots: {', '.join(sorted(BUILTIN_ROBOTS))}"
                )
            spec = BUILTIN_ROBOTS[robot]
            text = builtin_urdf_text(spec)
            armature = spec.armature
            name, urdf_path = robot, None
        else:
            try:
                text = Path(urdf).read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as err:
                raise BadModel(f"cannot read URDF {urdf}: {err}") from err
            name, urdf_path = Path(urdf).stem, str(urdf)
        try:
            full = pin.buildModelFromXML(text)
        except Exception as err:  # pinocchio raises ValueError/RuntimeError on bad XML
            msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise BadModel(f"cannot parse URDF {urdf or name}: {msg}") from err
        if armature is not None:
            full.armature[:] = np.asarray(armature)

        movable = [nm for nm, j in zip(full.names[1:], full.joints[1:]) if j.nv > 0]
        if joints is None:
            wanted = list(movable)
        else:
            wanted = list(joints)
            unknown = [j for j in wanted if j not in full.names[1:]]
            if unknown:
                raise BadModel(
                    f"unknown joint{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                    f"the model's joints are: {', '.join(movable)}"
                )
            dup = sorted({j for j in wanted if wanted.count(j) > 1})
            if dup:
                raise BadModel(f"joint listed twice: {', '.join(dup)}")
        for jn in wanted:
            jm = full.joints[full.getJointId(jn)]
            if jm.nv != 1:
                raise BadModel(
                    f"joint {jn} has {jm.nv} degrees of freedom ({jm.shortname()}); "
                    "tdofdi handles revolute, continuous and prismatic joints only"
                )
        lock = [full.getJointId(nm) for nm in movable if nm not in wanted]
        if lock:
            reduced = pin.buildReducedModel(full, lock, pin.neutral(full))
        else:
            reduced = full
        # Pinocchio orders joints by the tree; the log's order is ``wanted``.
        model_order = list(reduced.names[1:])
        perm = [model_order.index(j) for j in wanted]
        digest = hashlib.sha256(
            b"\0".join(
                [
                    text.encode(),
                    np.asarray(full.armature).tobytes(),
                    ",".join(wanted).encode(),
                ]
            )
        ).hexdigest()[:16]
        obj = cls(reduced, name, digest, urdf_path)
        obj._perm = np.asarray(perm)  # log column i is model joint perm[i]
        obj.joints = tuple(wanted)
        return obj

    _perm: np.ndarray

    @cached_property
    def _inv_perm(self) -> np.ndarray:
        inv = np.empty_like(self._perm)
        inv[self._perm] = np.arange(len(self._perm))
        return inv

    # -- conversions ----------------------------------------------------------------------
    def configuration(self, q: np.ndarray) -> np.ndarray:
        """Joint angles in log order, (n,) or (N, n) -> Pinocchio configuration (nq[, N])."""
        q = np.asarray(q, dtype=float)
        qm = q[..., self._inv_perm]  # model order
        if not any(self._continuous):
            return qm.T
        cols = []
        for i, cont in enumerate(self._continuous):
            if cont:
                cols += [np.cos(qm[..., i]), np.sin(qm[..., i])]
            else:
                cols.append(qm[..., i])
        return np.stack(cols, axis=-1).T

    def _to_model(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)[..., self._inv_perm]

    def _to_log(self, x: np.ndarray) -> np.ndarray:
        return x[..., self._perm]

    # -- single-sample terms (reference path) ------------------------------------------------
    def inertia(self, q: np.ndarray) -> np.ndarray:
        """M̂(q), (n, n), kg m^2 (or kg), in log order."""
        import pinocchio as pin

        M = pin.crba(self.model, self._data, self.configuration(q))
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        return M[np.ix_(self._perm, self._perm)]

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q), (n,), N m."""
        import pinocchio as pin

        g = pin.computeGeneralizedGravity(self.model, self._data, self.configuration(q))
        return self._to_log(np.array(g))

    def nonlinear(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v + g(q), (n,), N m (no friction)."""
        import pinocchio as pin

        nle = pin.nonLinearEffects(self.model, self._data, self.configuration(q), self._to_model(v))
        return self._to_log(np.array(nle))

    def bias(self, q: np.ndarray, v: np.ndarray, dynamics: Dynamics) -> np.ndarray:
        """n̂(q, v) restricted to the terms ``dynamics`` selects, (n,), N m."""
        if dynamics == "gravity":
            return self.gravity(q)
        if dynamics == "full":
            return self.nonlinear(q, v)
        return np.zeros(self.n)

    # -- batch terms -------------------------------------------------------------------------
    @cached_property
    def _pool(self) -> pinocchio.ModelPool:
        import pinocchio as pin

        return pin.ModelPool(self.model, self.threads)

    @cached_property
    def threads(self) -> int:
        return max(1, min(len(os.sched_getaffinity(0)), 8))

    def _rnea(self, qc: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """rnea over columns: qc (nq, B), v and a (nv, B), Fortran order; -> (nv, B)."""
        import pinocchio as pin

        out = np.empty((self.n, qc.shape[1]), order="F")
        pin.rneaInParallel(self.threads, self._pool, qc, v, a, out)
        return out

    def batch_terms(
        self,
        q: np.ndarray,
        v: np.ndarray | None,
        dynamics: Dynamics,
        inertia: Inertia,
    ) -> BatchTerms:
        """M̂ and n̂ at every sample of q (N, n) [and v (N, n)], in log order.

        One ``rneaInParallel`` pass gives n̂ (zero acceleration) and n more give M̂'s columns
        (M̂ e_i = rnea(q, 0, e_i) - g(q)); armature is included by Pinocchio's rnea.
        """
        q = np.asarray(q, dtype=float)
        N, n = q.shape
        diag = inertia == "diagonal"
        Mout = np.empty((N, n) if diag else (N, n, n))
        bias = np.zeros((N, n))
        eye = np.eye(n)
        for s in range(0, N, _CHUNK):
            e = min(N, s + _CHUNK)
            B = e - s
            qc = np.asfortranarray(self.configuration(q[s:e]))
            zero = np.zeros((n, B), order="F")
            g = self._rnea(qc, zero, zero)  # model order
            if dynamics == "gravity":
                bias[s:e] = self._to_log(g.T)
            elif dynamics == "full":
                assert v is not None
                vm = np.asfortranarray(self._to_model(v[s:e]).T)
                bias[s:e] = self._to_log(self._rnea(qc, vm, zero).T)
            # All n unit accelerations in one call: columns grouped by joint.
            qrep = np.asfortranarray(np.tile(qc, (1, n)))
            acc = np.asfortranarray(np.repeat(eye, B, axis=1))
            cols = self._rnea(qrep, np.zeros((n, n * B), order="F"), acc)
            cols = cols.reshape(n, n, B) - g[:, None, :]  # [row, col j, sample]
            Mm = np.transpose(cols, (2, 0, 1))  # (B, n, n) model order
            Mlog = Mm[:, self._perm][:, :, self._perm]
            if diag:
                Mout[s:e] = np.diagonal(Mlog, axis1=1, axis2=2)
            else:
                Mout[s:e] = Mlog
        return BatchTerms(inertia=Mout, bias=bias)

    # -- description ---------------------------------------------------------------------------
    def describe(self) -> dict:
        """What identifies the model in a thresholds file."""
        return {
            "name": self.name,
            "urdf": self.urdf_path,
            "hash": self.digest,
            "joints": list(self.joints),
        }

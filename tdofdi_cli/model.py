"""The nominal robot model: M̂(q) and n̂(q, v) of eq. (1)-(2), from Pinocchio.

A :class:`NominalModel` is a Pinocchio model reduced to the joints the log carries (the others
are locked at their neutral position), in the order the log gives them. Its terms are what the
observer needs:

- ``inertia``: M̂(q) (crba, with the built-in robot's reflected rotor inertia as armature);
- ``gravity``: g(q); ``nonlinear``: C(q, v) v + g(q) (rnea with zero acceleration);
- ``friction``: the URDF's joint friction τ_f(v) = B v + F_c tanh(v / v_ε)
  (``<dynamics damping friction>``, :mod:`tdofdi_cli.friction`, the simulator's definition).

n̂ is the sum of the terms ``dynamics`` selects and, with ``friction="urdf"`` or ``"fit"``,
τ_f: the paper's n(q, q̇) includes the viscous F q̇ (eq. 1), real joints have Coulomb friction
too; with ``friction="none"`` (the paper's experiment) the paper's δ collects it. With "fit"
B, F_c and v_ε are the ones calibration identified from fault-free logs
(:func:`tdofdi_cli.friction.identify_friction`, :meth:`NominalModel.with_friction`), zero for
joints the logs did not identify and before any calibration. The batch evaluation
(:meth:`NominalModel.batch_terms`) runs Pinocchio's ``rneaInParallel`` over a whole log, with
no per-sample Python loop.
"""

from __future__ import annotations

import hashlib
import logging
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from tdofdi_cli.errors import BadModel
from tdofdi_cli.friction import FRICTION_VELOCITY, FrictionFit, joint_friction, smooth_sign

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    import pinocchio

Dynamics = Literal["gravity", "full", "none"]
Inertia = Literal["diagonal", "full"]
# The ``friction`` setting (its default is the settings table's): which friction n̂ holds and
# where its coefficients come from, :meth:`NominalModel.friction_law`.
Friction = Literal["none", "urdf", "fit"]
# The setting whose coefficients calibration identifies and the thresholds carry.
IDENTIFIED: Friction = "fit"


def identified(friction: object) -> bool:
    """Whether the ``friction`` setting takes coefficients calibration identified
    (:data:`IDENTIFIED`, kept in the thresholds), not the URDF's ("urdf") or none ("none")."""
    return friction == IDENTIFIED


# Samples per rneaInParallel call: bounds the memory of the batch path (about 40 MB a chunk
# for a 7-joint arm) while keeping the per-call overhead negligible.
_CHUNK = 32768
# Samples per chunk of the composite-rigid-body pass: its nine (9, B) work arrays stay in cache.
_CRB_CHUNK = 4096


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
        self.data = model.createData()  # Pinocchio workspace of the single-sample terms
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
            from tdofdi_cli.files import read_small

            try:
                text = read_small(urdf, "URDF", BadModel).decode("utf-8")
            except UnicodeDecodeError as err:
                raise BadModel(f"cannot read URDF {urdf}: not UTF-8 text ({err.reason})") from err
            # Absolute, so that a thresholds file names a model that detect can find again.
            name, urdf_path = Path(urdf).stem, str(Path(urdf).resolve())
        try:
            with _captured_stderr() as said:  # urdfdom prints its diagnostics on fd 2
                full = pin.buildModelFromXML(text)
        except Exception as err:  # pinocchio raises ValueError/RuntimeError on bad XML
            msg = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            cause = _urdfdom_error(said)
            raise BadModel(
                f"cannot parse URDF {urdf or name}: {msg}" + (f" ({cause})" if cause else "")
            ) from err
        if said and (cause := _urdfdom_error(said)):
            log.warning("URDF %s: %s", urdf or name, cause)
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
        obj.perm = np.asarray(perm)  # log column i is model joint perm[i]
        obj.joints = tuple(wanted)
        return obj

    # log column i is model joint perm[i]; :meth:`to_model` and :meth:`to_log` reorder by it
    perm: np.ndarray

    @cached_property
    def _inv_perm(self) -> np.ndarray:
        inv = np.empty_like(self.perm)
        inv[self.perm] = np.arange(len(self.perm))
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

    def to_model(self, x: np.ndarray) -> np.ndarray:
        """Per-joint values in log order (last axis) -> the model's joint order."""
        return np.asarray(x, dtype=float)[..., self._inv_perm]

    def to_log(self, x: np.ndarray) -> np.ndarray:
        """Per-joint values in the model's joint order (last axis) -> log order."""
        return x[..., self.perm]

    # -- single-sample terms (reference path) ------------------------------------------------
    def inertia(self, q: np.ndarray) -> np.ndarray:
        """M̂(q), (n, n), kg m^2 (or kg), in log order."""
        import pinocchio as pin

        M = pin.crba(self.model, self.data, self.configuration(q))
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        return M[np.ix_(self.perm, self.perm)]

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q), (n,), N m."""
        import pinocchio as pin

        g = pin.computeGeneralizedGravity(self.model, self.data, self.configuration(q))
        return self.to_log(np.array(g))

    def nonlinear(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v + g(q), (n,), N m (no friction)."""
        import pinocchio as pin

        nle = pin.nonLinearEffects(self.model, self.data, self.configuration(q), self.to_model(v))
        return self.to_log(np.array(nle))

    # Identified friction (``--friction fit``, :meth:`with_friction`); None: none identified.
    friction_fit: FrictionFit | None = None

    @cached_property
    def friction_coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Viscous B (N m s/rad) and Coulomb F_c (N m) per joint, log order: the URDF's
        ``<dynamics damping friction>`` (zero where the URDF gives none)."""
        viscous = self.to_log(np.asarray(self.model.damping, dtype=float))
        coulomb = self.to_log(np.asarray(self.model.friction, dtype=float))
        return viscous, coulomb

    def with_friction(self, fit: FrictionFit | None) -> NominalModel:
        """This model with the joint friction calibration identified (used with
        ``friction="fit"``; None: none identified, n̂ then has no friction); the rigid-body
        model and its pools are shared, not copied."""
        import copy

        if fit is not None and len(fit.viscous) != self.n:
            raise BadModel(f"friction for {len(fit.viscous)} joints, the model has {self.n}")
        other = copy.copy(self)
        other.friction_fit = fit
        return other

    def identified_friction(self, friction: Friction) -> FrictionFit | None:
        """The identified friction n̂ holds for this ``friction`` setting: :attr:`friction_fit`
        with "fit", None with the other settings or before friction was identified."""
        return self.friction_fit if identified(friction) else None

    def friction_law(
        self, friction: Friction
    ) -> tuple[np.ndarray, np.ndarray, float | np.ndarray] | None:
        """The coefficients of n̂'s friction term for this ``friction`` setting, (B, F_c, v_ε):
        "urdf" the URDF's B and F_c (zero where it gives none), v_ε =
        :data:`FRICTION_VELOCITY`; "fit" the identified ones (:meth:`identified_friction`).
        None: n̂ holds no friction ("none", or "fit" before friction was identified)."""
        if friction == "urdf":
            viscous, coulomb = self.friction_coefficients
            return viscous, coulomb, FRICTION_VELOCITY
        fit = self.identified_friction(friction)
        return None if fit is None else fit.coefficients()

    def has_friction(self, friction: Friction) -> bool:
        """Whether n̂ holds a friction term for this ``friction`` setting
        (:meth:`friction_law`)."""
        return self.friction_law(friction) is not None

    def friction(
        self,
        v: np.ndarray,
        source: Friction,
        sign_velocity: np.ndarray | None = None,
    ) -> np.ndarray:
        """τ_f(v) = B v + F_c tanh(v_s / v_ε), (n,) or (N, n) like ``v``, N m, with the
        coefficients of the ``source`` setting (:meth:`friction_law`; zero when n̂ holds no
        friction); v_s, the velocity the Coulomb term's sign is read from, is
        ``sign_velocity`` (default v)."""
        law = self.friction_law(source)
        if law is None:
            return np.zeros(np.shape(v))
        viscous, coulomb, eps = law
        if sign_velocity is None:
            return joint_friction(v, viscous, coulomb, eps)
        return viscous * np.asarray(v, dtype=float) + coulomb * smooth_sign(sign_velocity, eps)

    def bias(
        self, q: np.ndarray, v: np.ndarray, dynamics: Dynamics, friction: Friction
    ) -> np.ndarray:
        """n̂(q, v): the terms ``dynamics`` selects, plus the τ_f(v) of the ``friction``
        setting (:meth:`friction_law`; "none": the rigid-body terms only), (n,), N m."""
        if dynamics == "gravity":
            out = self.gravity(q)
        elif dynamics == "full":
            out = self.nonlinear(q, v)
        else:
            out = np.zeros(self.n)
        if self.has_friction(friction):
            out = out + self.friction(v, source=friction)
        return out

    # -- batch terms -------------------------------------------------------------------------
    @cached_property
    def _pool(self) -> pinocchio.ModelPool:
        import pinocchio as pin

        return pin.ModelPool(self.model, self.threads)

    @cached_property
    def _free_model(self) -> pinocchio.Model:
        """The model without gravity: rnea(q, 0, x) on it is M̂(q) x, aba(q, 0, u) is M̂⁻¹ u."""
        free = self.model.copy()
        free.gravity.linear[:] = 0.0
        return free

    @cached_property
    def free_pool(self) -> pinocchio.ModelPool:
        """Pinocchio's thread pool of the gravity-free model (:meth:`rnea` with it: M̂ x)."""
        import pinocchio as pin

        return pin.ModelPool(self._free_model, self.threads)

    @cached_property
    def composite(self) -> CompositeDiagonal | None:
        """The fast diagonal of M̂ (:class:`CompositeDiagonal`), None where it does not apply."""
        return CompositeDiagonal.build(self.model)

    @cached_property
    def threads(self) -> int:
        return max(1, min(len(os.sched_getaffinity(0)), 8))

    def rnea(
        self, qc: np.ndarray, v: np.ndarray, a: np.ndarray, pool: pinocchio.ModelPool | None = None
    ) -> np.ndarray:
        """rnea over columns: qc (nq, B), v and a (nv, B), Fortran order; -> (nv, B)."""
        import pinocchio as pin

        out = np.empty((self.n, qc.shape[1]), order="F")
        pin.rneaInParallel(self.threads, pool or self._pool, qc, v, a, out)
        return out

    def columns(self, x: np.ndarray) -> np.ndarray:
        """(B, n) in log order -> (n, B) in model order, Fortran order (Pinocchio's batch)."""
        return np.asfortranarray(self.to_model(x).T)

    def batch_terms(
        self,
        q: np.ndarray,
        v: np.ndarray | None,
        dynamics: Dynamics,
        inertia: Inertia,
        friction: Friction,
    ) -> BatchTerms:
        """M̂ and n̂ at every sample of q (N, n) [and v (N, n)], in log order; n̂ includes
        the τ_f(v) of the ``friction`` setting (:meth:`friction_law`; v then required).

        Full M̂: one ``rneaInParallel`` pass gives g and n more give M̂'s columns
        (M̂ e_i = rnea(q, 0, e_i) - g(q)); armature is included by Pinocchio's rnea.
        Diagonal M̂ (the paper's): diag(M̂) and g(q) by a vectorised composite-rigid-body pass
        (:class:`CompositeDiagonal`, checked against ``pin.crba``), n̂ = C v + g by one
        ``rneaInParallel`` pass when ``dynamics`` is full; models with other joint types fall
        back to the n + 1 rnea passes.
        """
        terms = self._batch_rigid_terms(q, v, dynamics, inertia)
        if self.has_friction(friction):
            assert v is not None
            terms.bias[...] += self.friction(v, source=friction)
        return terms

    def _batch_rigid_terms(
        self,
        q: np.ndarray,
        v: np.ndarray | None,
        dynamics: Dynamics,
        inertia: Inertia,
    ) -> BatchTerms:
        """:meth:`batch_terms` without friction."""
        q = np.asarray(q, dtype=float)
        N, n = q.shape
        diag = inertia == "diagonal"
        crb = self.composite if diag else None
        if crb is None:
            return self._batch_terms_rnea(q, v, dynamics, inertia)
        Mout = np.empty((N, n))
        bias = np.zeros((N, n))
        grav = dynamics == "gravity"
        qm = self.to_model(q)

        def chunk(s: int) -> None:
            e = min(N, s + _CRB_CHUNK)
            d, g = crb(qm[s:e])
            Mout[s:e] = self.to_log(d)
            if grav:
                bias[s:e] = self.to_log(g)

        starts = range(0, N, _CRB_CHUNK)
        if self.threads > 1 and N > 4 * _CRB_CHUNK:
            # numpy releases the GIL in its loops and gemms: chunks run side by side.
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(self.threads) as ex:
                list(ex.map(chunk, starts))
        else:
            for s in starts:
                chunk(s)
        if dynamics == "full":
            assert v is not None
            zero = np.zeros((n, min(N, _CHUNK)), order="F")
            for s in range(0, N, _CHUNK):
                e = min(N, s + _CHUNK)
                qc = np.asfortranarray(self.configuration(q[s:e]))
                bias[s:e] = self.to_log(self.rnea(qc, self.columns(v[s:e]), zero[:, : e - s]).T)
        return BatchTerms(inertia=Mout, bias=bias)

    def _batch_terms_rnea(
        self,
        q: np.ndarray,
        v: np.ndarray | None,
        dynamics: Dynamics,
        inertia: Inertia,
    ) -> BatchTerms:
        """:meth:`batch_terms` by rnea passes only (full M̂, or joints the composite pass does
        not handle)."""
        N, n = q.shape
        diag = inertia == "diagonal"
        Mout = np.empty((N, n) if diag else (N, n, n))
        bias = np.zeros((N, n))
        B0 = min(N, _CHUNK)
        zero = np.zeros((n, B0), order="F")
        unit = np.zeros((n, B0), order="F")
        for s in range(0, N, _CHUNK):
            e = min(N, s + _CHUNK)
            B = e - s
            qc = np.asfortranarray(self.configuration(q[s:e]))
            z = zero[:, :B]
            g = self.rnea(qc, z, z)  # model order
            if dynamics == "gravity":
                bias[s:e] = self.to_log(g.T)
            elif dynamics == "full":
                assert v is not None
                bias[s:e] = self.to_log(self.rnea(qc, self.columns(v[s:e]), z).T)
            Mm = np.empty((B, n) if diag else (B, n, n))  # diag(M̂) or M̂, model order
            for i in range(n):  # M̂ e_i = rnea(q, 0, e_i) - g
                a = unit[:, :B]
                a[:] = 0.0
                a[i] = 1.0
                col = self.rnea(qc, z, a)
                col -= g
                if diag:
                    Mm[:, i] = col[i]
                else:
                    Mm[:, :, i] = col.T
            if diag:
                Mout[s:e] = self.to_log(Mm)
            else:
                Mout[s:e] = Mm[:, self.perm][:, :, self.perm]
        return BatchTerms(inertia=Mout, bias=bias)

    def batch_acceleration(
        self,
        q: np.ndarray,
        v: np.ndarray,
        u: np.ndarray,
        dynamics: Dynamics,
        friction: Friction,
    ) -> np.ndarray:
        """M̂(q)⁻¹ (u - n̂(q, v)) at every sample, full M̂, (N, n) log order, rad/s².

        Pinocchio's ``abaInParallel``: aba(q, v, u) for full n̂, aba(q, 0, u) for gravity only,
        and the same on the gravity-free model for none; with friction in n̂
        (:meth:`friction_law`) on u - τ_f(v).
        """
        import pinocchio as pin

        q = np.asarray(q, dtype=float)
        N, n = q.shape
        if self.has_friction(friction):
            u = np.asarray(u, dtype=float) - self.friction(v, source=friction)
        pool = self.free_pool if dynamics == "none" else self._pool
        out = np.empty((N, n))
        for s in range(0, N, _CHUNK):
            e = min(N, s + _CHUNK)
            qc = np.asfortranarray(self.configuration(q[s:e]))
            vc = self.columns(v[s:e]) if dynamics == "full" else np.zeros((n, e - s), order="F")
            acc = np.empty((n, e - s), order="F")
            pin.abaInParallel(self.threads, pool, qc, vc, self.columns(u[s:e]), acc)
            out[s:e] = self.to_log(acc.T)
        return out

    def batch_inertia_product(self, q: np.ndarray, x: np.ndarray) -> np.ndarray:
        """M̂(q) x at every sample, full M̂ (armature included), (N, n) log order: one rnea
        pass on the gravity-free model with zero velocity."""
        q = np.asarray(q, dtype=float)
        N, n = q.shape
        out = np.empty((N, n))
        for s in range(0, N, _CHUNK):
            e = min(N, s + _CHUNK)
            qc = np.asfortranarray(self.configuration(q[s:e]))
            zero = np.zeros((n, e - s), order="F")
            out[s:e] = self.to_log(self.rnea(qc, zero, self.columns(x[s:e]), self.free_pool).T)
        return out

    # -- description ---------------------------------------------------------------------------
    def describe(self) -> dict:
        """What identifies the model in a thresholds file."""
        return {
            "name": self.name,
            "urdf": self.urdf_path,
            "hash": self.digest,
            "joints": list(self.joints),
        }


# -- batched diagonal of M̂ and g(q) by composite rigid bodies --------------------------------
# Component order of the 9-vector of a subtree in the canonical frame of its joint (z = the
# joint axis): u = (Jxx + Jyy)/2, Jzz, hz, w = (Jxx - Jyy)/2, Jxy, Jxz, Jyz, hx, hy, where J is
# the rotational inertia about the joint origin and h the first moment of mass (kg m).
# A rotation Rz(q) about the axis leaves u, Jzz, hz alone and turns (w, Jxy) by 2q and
# (Jxz, Jyz) and (hx, hy) by q: that is all the per-sample work besides two small gemms.
_SYM = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]


def _to_rot_coords() -> np.ndarray:
    """S with y = S x, x = (Jxx, Jyy, Jzz, Jxy, Jxz, Jyz, hx, hy, hz)."""
    S = np.zeros((9, 9))
    S[0, [0, 1]] = 0.5
    S[1, 2] = 1.0
    S[2, 8] = 1.0
    S[3, 0], S[3, 1] = 0.5, -0.5
    S[4, 3] = S[5, 4] = S[6, 5] = S[7, 6] = S[8, 7] = 1.0
    return S


def _rigid_map(Q: np.ndarray, t: np.ndarray, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """The affine map x -> A x + b taking a subtree's (J, h) to a frame rotated by Q and
    shifted by t (point r -> Q r + t): J' = Q J Qᵀ + m(|t|² I - t tᵀ) + 2 (t·h') I
    - (t h'ᵀ + h' tᵀ), h' = Q h + m t."""
    A = np.zeros((9, 9))
    for k, (r, c) in enumerate(_SYM):
        E = np.zeros((3, 3))
        E[r, c] = E[c, r] = 1.0
        QE = Q @ E @ Q.T
        A[:6, k] = [QE[i, j] for i, j in _SYM]
    for k in range(3):
        hp = Q[:, k]  # h' per unit h_k
        D = 2 * (t @ hp) * np.eye(3) - (np.outer(t, hp) + np.outer(hp, t))
        A[:6, 6 + k] = [D[i, j] for i, j in _SYM]
        A[6:, 6 + k] = hp
    D = mass * ((t @ t) * np.eye(3) - np.outer(t, t))
    b = np.concatenate([[D[i, j] for i, j in _SYM], mass * t])
    return A, b


def _basis(axis: np.ndarray) -> np.ndarray:
    """A rotation P with P e_z = axis."""
    a = axis / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(a)))]
    x = np.cross(helper, a)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(a, x), a])


class CompositeDiagonal:
    """diag(M̂(q)) and g(q) at every sample by a vectorised composite-rigid-body pass.

    Pinocchio has no batched CRBA in its Python bindings, and getting diag(M̂) from
    ``rneaInParallel`` costs n passes (M̂ e_i = rnea(q, 0, e_i) - g). Here, for revolute
    joints: M̂_ii = a_iᵀ J_i a_i + armature_i, with J_i the rotational inertia of the subtree
    of joint i about the joint's origin (the composite rigid body of CRBA, Featherstone 2008,
    sec. 6.2); and g_i = -a_i · (h_i × γ_i), h_i the subtree's first moment of mass about the
    joint origin and γ_i gravity, both in joint i's frame (g = ∂V/∂q, V = -Σ m_l γ·c_l).
    One backward pass over the tree gives every J_i and h_i, one forward pass every γ_i.

    :meth:`build` returns None for a model it does not handle (a joint other than revolute
    or continuous); the caller then uses rnea passes. It also checks itself against
    ``pin.crba`` and ``computeGeneralizedGravity`` on a few configurations.
    """

    def __init__(self, model: pinocchio.Model):
        S = _to_rot_coords()
        Sinv = np.linalg.inv(S)
        n = model.nv
        self.n = n
        self.parents = [int(p) for p in model.parents]
        self.v_index = [int(model.joints[i].idx_v) for i in range(1, model.njoints)]
        self.armature = np.asarray(model.armature, dtype=float).copy()
        P = [np.eye(3)] * (n + 1)  # canonical basis of each joint frame (universe: I)
        data = model.createData()
        import pinocchio as pin

        pin.forwardKinematics(model, data, pin.neutral(model))
        for i in range(1, n + 1):
            Sj = np.asarray(data.joints[i].S).reshape(6)
            P[i] = _basis(Sj[3:])
        # mass of each subtree
        mass = np.array([float(model.inertias[i].mass) for i in range(n + 1)])
        sub = mass.copy()
        for i in range(n, 0, -1):
            sub[self.parents[i]] += sub[i]
        self.body = np.zeros((n + 1, 9))
        self.up_A = [np.eye(9)] * (n + 1)
        self.up_b = [np.zeros(9)] * (n + 1)
        self.down = [np.eye(3)] * (n + 1)  # γ_i^c = Rz(-q_i) down_i γ_parent^c
        for i in range(1, n + 1):
            Y = model.inertias[i]
            c = np.asarray(Y.lever, dtype=float)
            Jb = np.asarray(Y.inertia, dtype=float) + Y.mass * (
                (c @ c) * np.eye(3) - np.outer(c, c)
            )
            Jc = P[i].T @ Jb @ P[i]
            hc = P[i].T @ (Y.mass * c)
            self.body[i] = S @ np.concatenate([[Jc[a, b] for a, b in _SYM], hc])
            lam = self.parents[i]
            pl = model.jointPlacements[i]
            Q = P[lam].T @ np.asarray(pl.rotation) @ P[i]
            t = P[lam].T @ np.asarray(pl.translation)
            A, b = _rigid_map(Q, t, float(sub[i]))
            self.up_A[i] = np.ascontiguousarray(S @ A @ Sinv)
            self.up_b[i] = S @ b
            self.down[i] = Q.T
        self.gravity0 = np.asarray(model.gravity.linear, dtype=float).copy()

    @classmethod
    def build(cls, model: pinocchio.Model) -> CompositeDiagonal | None:
        import pinocchio as pin

        for j in model.joints[1:]:
            # revolute about a principal or any fixed axis, bounded or continuous
            if not (j.shortname().startswith(("JointModelR", "JointModelRevolute")) and j.nv == 1):
                return None
        self = cls(model)
        rng = np.random.default_rng(12345)
        data = model.createData()
        qs = rng.uniform(-np.pi, np.pi, (4, self.n))
        diag, g = self(qs)
        for k in range(len(qs)):
            qc = _configuration(model, qs[k])
            M = pin.crba(model, data, qc)
            gp = pin.computeGeneralizedGravity(model, data, qc)
            scale = 1.0 + np.abs(np.diag(M)).max()
            if not (
                np.allclose(diag[k], np.diag(M), rtol=1e-9, atol=1e-9 * scale)
                and np.allclose(g[k], gp, rtol=1e-9, atol=1e-9 * (1 + np.abs(gp).max()))
            ):
                return None
        return self

    def __call__(self, qm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """qm (B, n) joint angles in model order -> diag(M̂) and g, (B, n) each."""
        n = self.n
        B = qm.shape[0]
        qT = np.ascontiguousarray(qm.T)  # rows contiguous
        c, s = np.cos(qT), np.sin(qT)
        c2 = c * c - s * s
        s2 = 2.0 * c * s
        vi = self.v_index
        # forward: gravity in each joint's canonical frame
        gam = [np.broadcast_to(self.gravity0[:, None], (3, B))] * (n + 1)  # [0]: the base
        for i in range(1, n + 1):
            k = vi[i - 1]
            gp = self.down[i] @ gam[self.parents[i]]
            x = c[k] * gp[0] + s[k] * gp[1]  # Rz(-q)
            y = c[k] * gp[1] - s[k] * gp[0]
            gp[0], gp[1] = x, y
            gam[i] = gp
        # backward: composite (J, h) of each subtree, in rot coordinates
        Y: list[np.ndarray | None] = [None] * (n + 1)
        diag = np.empty((B, n))
        g = np.empty((B, n))
        for i in range(n, 0, -1):
            k = vi[i - 1]
            yi = Y[i]
            if yi is None:
                yi = np.broadcast_to(self.body[i][:, None], (9, B))
            diag[:, k] = yi[1] + self.armature[k]
            g[:, k] = gam[i][0] * yi[8] - gam[i][1] * yi[7]
            lam = self.parents[i]
            if lam == 0:
                continue
            r = np.empty((9, B))
            r[0:3] = yi[0:3]
            ck, sk, c2k, s2k = c[k], s[k], c2[k], s2[k]
            r[3] = c2k * yi[3] - s2k * yi[4]
            r[4] = s2k * yi[3] + c2k * yi[4]
            for a in (5, 7):
                r[a] = ck * yi[a] - sk * yi[a + 1]
                r[a + 1] = sk * yi[a] + ck * yi[a + 1]
            up = self.up_A[i] @ r
            up += self.up_b[i][:, None]
            y_lam = Y[lam]
            if y_lam is None:
                up += self.body[lam][:, None]
                Y[lam] = up
            else:
                y_lam += up
        return diag, g


def _configuration(model: pinocchio.Model, q: np.ndarray) -> np.ndarray:
    cols = []
    for j, qi in zip(model.joints[1:], q):
        if j.nq == 2:
            cols += [np.cos(qi), np.sin(qi)]
        else:
            cols.append(qi)
    return np.asarray(cols)


@contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """What C++ code writes on file descriptor 2 meanwhile (urdfdom's "Error: ..." lines),
    collected instead of leaking to the terminal."""
    said: list[str] = []
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (a test runner): as is
        yield said
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield said
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            said.append(tmp.read(65536).decode("utf-8", errors="replace"))


def _urdfdom_error(said: list[str]) -> str:
    """The first diagnostic line urdfdom printed, without its source location."""
    for line in "".join(said).splitlines():
        line = line.strip()
        if line and not line.startswith("at line "):
            return line.removeprefix("Error:").strip()
    return ""

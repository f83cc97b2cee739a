"""Design evaluation without recompiling: ONE compiled model of a design space's template,
edited in place per design (:class:`ModelEditor`), and ONE model holding S copies of its
kinematic tree, each edited to its own design (:class:`SlotModel`).

What is written comes from the one body-layout rule of :mod:`mjmanip.model.layout`, batched over
the designs (:meth:`ModelEditor.states`); ``tests/test_design.py`` checks the edited models against
fresh compiles of the decoded robots.
"""
from __future__ import annotations

import uuid
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..kinematics.site import jacobian_from_cdof
from ..model.dh import DHRobot
from ..model.layout import chain_layout, link_transforms
from ..model.mjcf import to_mjcf, to_model
from ..util.checks import number
from ..util.compat import full_inertia
from .space import DesignSpace

__all__ = ["ModelState", "ModelEditor", "SlotModel"]

_FRAME_EPS = 1e-6  # MuJoCo's kFrameEps: poses closer than this are "the same frame"
_QUNIT = np.array([1.0, 0.0, 0.0, 0.0])


def _same_quat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.all(np.abs(a - b) < _FRAME_EPS, axis=-1) | np.all(np.abs(a + b) < _FRAME_EPS, axis=-1)


def _same_vec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.all(np.abs(a - b) < _FRAME_EPS, axis=-1)


def _sameframe_body(ipos: np.ndarray, iquat: np.ndarray) -> np.ndarray:
    """MuJoCo's body_sameframe rule: BODY if the inertial frame is the body frame, BODYROT if only
    its orientation is, else NONE (user_model.cc, CopyTree)."""
    rot = _same_quat(iquat, _QUNIT)
    pos = _same_vec(ipos, np.zeros(3))
    return np.where(rot & pos, int(mujoco.mjtSameFrame.mjSAMEFRAME_BODY),
                    np.where(rot, int(mujoco.mjtSameFrame.mjSAMEFRAME_BODYROT),
                             int(mujoco.mjtSameFrame.mjSAMEFRAME_NONE)))


def _sameframe_site(pos, quat, ipos, iquat) -> np.ndarray:
    """MuJoCo's site_sameframe rule: BODY, BODYROT, INERTIA, INERTIAROT or NONE, in that order."""
    sf = mujoco.mjtSameFrame
    rot_b = _same_quat(quat, _QUNIT)
    pos_b = _same_vec(pos, np.zeros(3))
    rot_i = _same_quat(quat, iquat)
    pos_i = _same_vec(pos, ipos)
    out = np.full(rot_b.shape, int(sf.mjSAMEFRAME_NONE))
    out = np.where(rot_i, int(sf.mjSAMEFRAME_INERTIAROT), out)
    out = np.where(rot_i & pos_i, int(sf.mjSAMEFRAME_INERTIA), out)
    out = np.where(rot_b, int(sf.mjSAMEFRAME_BODYROT), out)
    return np.where(rot_b & pos_b, int(sf.mjSAMEFRAME_BODY), out)


@dataclass(frozen=True)
class ModelState:
    """Model arrays of k designs, computed in one vectorised pass (:meth:`ModelEditor.states`).

    Leading axis: design. Bodies are ``[base, link1 … linkn]``.
    """

    body_pos: np.ndarray        # (k, n+1, 3)
    body_quat: np.ndarray       # (k, n+1, 4)
    body_ipos: np.ndarray       # (k, n+1, 3)
    body_iquat: np.ndarray      # (k, n+1, 4)
    body_mass: np.ndarray       # (k, n+1)
    body_inertia: np.ndarray    # (k, n+1, 3)
    body_sameframe: np.ndarray  # (k, n+1)
    subtreemass: np.ndarray     # (k, n+2) world, base, links
    site_pos: np.ndarray        # (k, 3)
    site_quat: np.ndarray       # (k, 4)
    site_sameframe: np.ndarray  # (k,)
    token: str = field(default_factory=lambda: uuid.uuid4().hex)

    @property
    def k(self) -> int:
        return len(self.body_pos)


class ModelEditor:
    """ONE compiled MuJoCo model of a design space's template, edited in place per design.

    The model is :func:`mjmanip.model.mjcf.to_model` of the template (``scene=False`` and the other
    keywords by default), so its layout is mjmanip's: bodies ``world, base, link1 … linkn``, body i
    at the origin of DH frame i-1 carrying joint i, the inertial of link i mapped through X_i, site
    ``ee`` = X_n · tool in the last body. :meth:`apply` writes what depends on the design —
    ``body_pos``, ``body_quat``, ``body_ipos``, ``body_iquat``, ``body_mass``, ``body_inertia``,
    ``body_sameframe``, ``body_subtreemass``, ``site_pos``, ``site_quat``, ``site_sameframe`` (joint
    axes are always the local z, so ``jnt_axis`` never changes); :meth:`set` also runs
    ``mj_setConst`` (``body/dof_invweight0``, ``dof_M0``, ``stat.meaninertia`` …), which the
    kinematics, Jacobians and mass matrix do not read. Visual geoms are not moved: render with
    ``to_model(space.decode(x))``.
    """

    def __init__(self, space: DesignSpace, **mjcf_kwargs) -> None:
        if not isinstance(space, DesignSpace):
            raise ValueError(f"space must be a DesignSpace, got {type(space).__name__}")
        self.space = space
        kw = {"scene": False, **mjcf_kwargs}
        self.model = to_model(space.robot(space._values), **kw)
        self.data = mujoco.MjData(self.model)
        m = self.model
        n = space.n
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, nm) for nm in ["base"] + [f"link{i + 1}" for i in range(n)]]
        if ids != list(range(ids[0], ids[0] + n + 1)) or ids[0] != 1:
            raise ValueError(f"model: expected bodies base, link1…link{n} at ids 1…{n + 1}, got {ids}")
        self._b = slice(1, n + 2)
        self.site_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._base_quat = np.array(m.body_quat[1])
        self._tool = np.asarray(space.template.tool)
        self._applied: tuple[str, int] | None = None
        b, s = self._b, self.site_id
        # (model view, ModelState field) pairs written by apply; views stay valid: MjModel arrays never move
        self._writes = [(m.body_pos[b], "body_pos"), (m.body_quat[b], "body_quat"), (m.body_ipos[b], "body_ipos"),
                        (m.body_iquat[b], "body_iquat"), (m.body_mass[b], "body_mass"),
                        (m.body_inertia[b], "body_inertia"), (m.body_sameframe[b], "body_sameframe"),
                        (m.body_subtreemass[: b.stop], "subtreemass"), (m.site_pos[s], "site_pos"),
                        (m.site_quat[s], "site_quat"), (m.site_sameframe[s: s + 1], "site_sameframe")]

    def states(self, X) -> ModelState:
        """Model arrays of decision vectors X (k, dim) (or (dim,)), vectorised over the designs."""
        sp = self.space
        X = np.atleast_2d(sp.check(X))
        F = sp.full(X)
        K, n = len(F), sp.n
        L = F[:, : 8 * n].reshape(K, n, 8)
        Xf = link_transforms(L[..., 0], L[..., 1], L[..., 2], L[..., 3])  # (K, n, 4, 4): X_i [D 2.2.1]
        lay = chain_layout(Xf, L[..., 4:7], sp.link_inertia(F), L[..., 7], self._tool)
        base_pos = F[:, None, -3:]
        body_pos = np.concatenate([base_pos, lay.body_pos], axis=1)
        body_quat = np.concatenate([np.broadcast_to(self._base_quat, (K, 1, 4)), lay.body_quat], axis=1)
        # the base is massless: MuJoCo 4 stores its inertial offset equal to its own pos
        b_ipos = np.concatenate([base_pos, lay.ipos], axis=1)
        b_iquat = np.concatenate([np.tile(_QUNIT, (K, 1, 1)), lay.iquat], axis=1)
        mass = np.concatenate([np.zeros((K, 1)), lay.mass], axis=1)
        inertia = np.concatenate([np.zeros((K, 1, 3)), lay.inertia], axis=1)
        sub = np.cumsum(mass[:, ::-1], axis=1)[:, ::-1]  # subtree masses of base, link1 … linkn
        subtree = np.concatenate([sub[:, :1], sub], axis=1)
        site_pos, site_quat = lay.site_pos, lay.site_quat
        return ModelState(
            body_pos=body_pos, body_quat=body_quat, body_ipos=b_ipos, body_iquat=b_iquat, body_mass=mass,
            body_inertia=inertia, body_sameframe=_sameframe_body(b_ipos, b_iquat), subtreemass=subtree,
            site_pos=site_pos, site_quat=site_quat,
            site_sameframe=_sameframe_site(site_pos, site_quat, lay.ipos[:, -1], lay.iquat[:, -1]))

    def apply(self, state: ModelState, k: int = 0) -> None:
        """Write design ``k`` of ``state`` into the model (no-op if it is the one applied last)."""
        key = (state.token, k)
        if self._applied == key:
            return
        for dst, name in self._writes:
            dst[...] = getattr(state, name)[k]
        self._applied = key

    def set(self, x) -> mujoco.MjModel:
        """Edit the model to design ``x`` (dim,), including the ``mj_setConst`` constants."""
        x = self.space.check(x)
        if x.ndim != 1:
            raise ValueError(f"x must be one decision vector of shape ({self.space.dim},), got {x.shape}")
        self.apply(self.states(x))
        m = self.model
        m.stat.meanmass = float(np.mean(m.body_mass[1:]))  # compiler statistic, not set by mj_setConst
        mujoco.mj_setConst(m, self.data)
        return m

    def set_robot(self, robot: DHRobot) -> mujoco.MjModel:
        """Edit the model to ``robot`` (same structure and pinned values as the space)."""
        return self.set(self.space.encode(robot))


def _slots_model(robot: DHRobot, slots: int) -> mujoco.MjModel:
    """``slots`` copies of ``robot``'s kinematic tree side by side under the world (names prefixed
    ``s{k}_``), with MuJoCo's model editor (:class:`mujoco.MjSpec`): bodies, joints, inertials and
    the site — no geoms (none enters kinematics, J or M), actuators or keyframes."""
    def bare() -> mujoco.MjSpec:
        spec = mujoco.MjSpec.from_string(to_mjcf(robot, scene=False, marker=False))
        for kind in ("geoms", "actuators", "keys", "sensors", "tendons", "equalities"):
            for el in list(getattr(spec, kind)):
                spec.delete(el)
        return spec

    tree = bare()
    if len(tree.worldbody.bodies) != 1:
        raise ValueError(f"expected one kinematic tree under the world, got {len(tree.worldbody.bodies)}")
    spec = bare()
    for b in list(spec.worldbody.bodies):
        spec.delete(b)
    copies = [tree.copy() for _ in range(slots)]  # alive until compiled: attach_body keeps references
    for k, c in enumerate(copies):
        spec.worldbody.add_frame().attach_body(c.worldbody.bodies[0], f"s{k}_", "")
    return spec.compile()


class SlotModel:
    """``slots`` copies of a design space's template in ONE compiled model, each edited in place to
    any design: the kinematics of up to ``slots`` configurations — each of its own design — in one
    ``mj_kinematics`` + ``mj_comPos`` (+ ``mj_crb``) call, instead of one per configuration.

    The copies are independent kinematic trees, and MuJoCo computes poses, COM quantities and
    composite inertias tree by tree, so each copy's poses and M are those of the one-robot
    :class:`ModelEditor` model bit for bit (tested). The site Jacobian is formed from ``cdof``
    with ``mj_jac``'s arithmetic (:func:`mjmanip.kinematics.site.jacobian_from_cdof`; equal to ``mj_jacSite`` to the last bit
    where MuJoCo is built without FMA contraction, as here), M with ``mj_fullM`` on the whole model.
    ``st`` arguments are :meth:`ModelEditor.states` of the same space.

    Parameters
    ----------
    space : the :class:`DesignSpace`.
    slots : number of copies (configurations per MuJoCo pass).
    """

    def __init__(self, space: DesignSpace, slots: int = 64) -> None:
        self.space = space
        self.slots = S = number(slots, "slots", integer=True, minimum=1)
        self.model = m = _slots_model(space.robot(space._values), S)
        self.data = mujoco.MjData(m)
        n = space.n
        self._check_layout(S, n)

        def per_slot(arr: np.ndarray) -> np.ndarray:  # (slots, -1) view of a per-body array
            return arr[1:].reshape(S, -1)

        # (ModelState field, its columns or None, (slots, -1) view of the model) written per slot
        layout = [("body_pos", None, per_slot(m.body_pos)), ("body_quat", None, per_slot(m.body_quat)),
                  ("body_ipos", None, per_slot(m.body_ipos)), ("body_iquat", None, per_slot(m.body_iquat)),
                  ("body_mass", None, per_slot(m.body_mass)), ("body_inertia", None, per_slot(m.body_inertia)),
                  ("body_sameframe", None, per_slot(m.body_sameframe)),
                  ("subtreemass", slice(1, None), per_slot(m.body_subtreemass)),  # not the world's
                  ("site_pos", None, m.site_pos), ("site_quat", None, m.site_quat),
                  ("site_sameframe", None, m.site_sameframe.reshape(S, 1))]
        self._fields = [(f, c) for f, c, _ in layout]
        widths = np.cumsum([0] + [v.shape[1] for _, _, v in layout])
        self._writes = [(v, slice(a, b)) for (_, _, v), a, b in zip(layout, widths[:-1], widths[1:])]
        self._root = m.body_rootid[m.site_bodyid]
        self._full_m = np.zeros((m.nv, m.nv))
        self._packed: tuple[str, np.ndarray] = ("", np.zeros((0, widths[-1])))
        self._loaded: tuple[str, bytes] = ("", b"")  # token and owner bytes of the designs in the slots
        # views of the data arrays a pass reads (MjData arrays never move)
        d = self.data
        self._qpos, self._site_xpos, self._site_xmat = d.qpos, d.site_xpos, d.site_xmat.reshape(S, 3, 3)
        self._cdof, self._root_com = d.cdof.reshape(S, n, 6), d.subtree_com

    def _check_layout(self, S: int, n: int) -> None:
        """Slot k = bodies 1 + k(n+1) … (k+1)(n+1), dofs kn … (k+1)n − 1 in a chain, site k at its end."""
        m, nb = self.model, n + 1
        if m.nbody != 1 + S * nb or m.nsite != S or m.nv != S * n or m.nq != m.nv:
            raise ValueError(f"slot model: expected {S} copies of {nb} bodies, one site and {n} dofs")
        dofs = np.arange(m.nv).reshape(S, n)
        parent = m.dof_parentid.reshape(S, n)
        last = m.body_dofadr[m.site_bodyid] + m.body_dofnum[m.site_bodyid] - 1
        roots = m.body_rootid[1:].reshape(S, nb)
        if not (np.all(parent[:, 0] == -1) and np.all(parent[:, 1:] == dofs[:, :-1])
                and np.array_equal(last, dofs[:, -1]) and np.all(roots == roots[:, :1])
                and np.array_equal(roots[:, 0], 1 + nb * np.arange(S))):
            raise ValueError("slot model: each copy must be a serial chain of its own bodies ending at its site")

    def _load(self, st: ModelState, owner: np.ndarray) -> None:
        """Write design ``owner[s]`` of ``st`` into slot s (skipped if already there)."""
        key = owner.tobytes()
        token, loaded = self._loaded
        if token == st.token and loaded[: len(key)] == key:
            return
        if self._packed[0] != st.token:  # every slot field of every design in one row: one gather per load
            cols = [getattr(st, f) if c is None else getattr(st, f)[:, c] for f, c in self._fields]
            self._packed = (st.token, np.concatenate([a.reshape(st.k, -1) for a in cols], axis=1))
        rows = self._packed[1][owner]
        c = len(owner)
        for dst, cols in self._writes:
            dst[:c] = rows[:, cols]
        # slots past c keep what they hold, valid for this token only
        self._loaded = (st.token, key + (loaded[len(key):] if token == st.token else b""))

    def kinematics(self, st: ModelState, owner: np.ndarray, Q: np.ndarray, *, mass: bool = False):
        """Site positions (C, 3), rotations (C, 3, 3), Jacobians ``[v; ω]`` (C, 6, n) and, with
        ``mass``, M (C, n, n) of configurations Q (C, n) of designs ``owner`` (C,) of ``st``."""
        m, d, S = self.model, self.data, self.slots
        C, n = Q.shape
        P, R, J = np.empty((C, 3)), np.empty((C, 3, 3)), np.empty((C, 6, n))
        M = np.empty((C, n, n)) if mass else None
        cdof, offset = np.empty((C, n, 6)), np.empty((C, 3))
        Q = np.ascontiguousarray(Q)
        qpos, xpos, xmat, cd, com, root = self._qpos, self._site_xpos, self._site_xmat, self._cdof, self._root_com, self._root
        for a in range(0, C, S):
            b = min(a + S, C)
            c = b - a
            self._load(st, owner[a:b])
            qpos[: c * n] = Q[a:b].ravel()
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            P[a:b] = xpos[:c]
            R[a:b] = xmat[:c]
            cdof[a:b] = cd[:c]
            np.subtract(xpos[:c], com[root[:c]], out=offset[a:b])
            if mass:
                mujoco.mj_crb(m, d)
                full = full_inertia(m, d, self._full_m)[: c * n, : c * n].reshape(c, n, c, n)
                k = np.arange(c)
                M[a:b] = full[k, :, k, :]
        return P, R, jacobian_from_cdof(cdof, offset, J), M

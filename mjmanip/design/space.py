"""The decision variables of a robot design [D §3.3.1]: :class:`DesignSpace` around a template robot.

The joint-type sequence of the template is fixed; per link the DH constants (θ-offset, d, a, α), the
COM (mx, my, mz, in frame i, the thesis' convention) and the mass, plus the base position, are free
within bounds or pinned. ``encode`` / ``decode`` map a :class:`~mjmanip.model.dh.DHRobot` to a
decision vector and back.

Inertia of a designed link (the thesis gives masses and COMs only): ``"rod"`` (default) — a solid
cylinder between the frame origins, about the COM; ``"point"`` — a sphere of radius max(1 % of the
link length, 5 mm), the convention of :mod:`mjmanip.model.robots`; ``"scaled"`` — the template's
tensor × m / m_template (exact for an unmodified template).
"""
from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import numpy as np

from ..model.dh import DHRobot, Link
from ..model.layout import link_transforms
from ..util.checks import choice

__all__ = ["LINK_FIELDS", "BASE_FIELDS", "INERTIA_MODELS", "DesignParameter", "DesignSpace"]

#: Per-link parameter fields, in decision-vector order. For a revolute joint ``theta`` is the
#: θ offset and ``d`` the constant d; for a prismatic joint ``theta`` is the constant θ and ``d``
#: the d offset. ``mx, my, mz`` is the COM in DH frame i, ``m`` the mass [D Tables 4.2.2–4.4.24].
LINK_FIELDS = ("theta", "d", "a", "alpha", "mx", "my", "mz", "m")
#: Base-position parameters (world ← frame 0 translation; the base rotation stays the template's).
BASE_FIELDS = ("base_x", "base_y", "base_z")
INERTIA_MODELS = ("point", "rod", "scaled")
_UNITS = {"theta": "rad", "d": "m", "a": "m", "alpha": "rad", "mx": "m", "my": "m", "mz": "m", "m": "kg"}


@dataclass(frozen=True)
class DesignParameter:
    """One design parameter.

    Attributes
    ----------
    name : e.g. ``"a2"``, ``"alpha1"``, ``"mx3"``, ``"m3"``, ``"base_z"``.
    link : 0-based link index, or ``None`` for a base parameter.
    field : one of :data:`LINK_FIELDS` or :data:`BASE_FIELDS`.
    value : the template's value (or the pinned value).
    lower, upper : bounds when free (``nan`` when pinned).
    free : whether the parameter is in the decision vector.
    unit : ``"m"``, ``"rad"`` or ``"kg"``.
    """

    name: str
    link: int | None
    field: str
    value: float
    lower: float
    upper: float
    free: bool
    unit: str


class DesignSpace:
    """Decision variables of a robot design [D §3.3.1] around a template robot.

    Parameters
    ----------
    template : the robot whose structure is kept: number and types of joints, flips, joint limits,
        base rotation, tool transform, friction/armature, home pose.
    free : ``{pattern: (lower, upper)}`` — the free parameters and their bounds. Patterns are
        shell-style (:mod:`fnmatch`): ``"a?"`` = every ``a1 … a9``, ``"alpha*"``, ``"m?"`` = the
        masses, ``"m[xyz]?"`` = the COMs, ``"base_z"``. Later entries override earlier ones.
        Parameters matched by no pattern are pinned at the template's value.
    pin : names/patterns pinned at the template's value, or ``{pattern: value}`` pinned at a value;
        applied after ``free``.
    inertia : inertia model of a link as its parameters change: ``"rod"`` (default: a solid
        cylinder between the frame origins, :func:`mjmanip.model.dh.rod_inertia`, about the COM),
        ``"point"`` (the thesis' point masses as a sphere of radius max(1 % of the link length,
        5 mm), the convention of :mod:`mjmanip.model.robots`) or ``"scaled"`` (the template's tensor ×
        m / m_template). With ``"point"`` and free COMs an optimiser can put every COM on a joint
        axis and drive M towards 0 (dynamic manipulability → ∞); the rod keeps at least m L²/12.
    name : name of decoded robots (default ``template.name + "_design"``).

    Parameter names: per link i = 1..n ``theta{i} d{i} a{i} alpha{i} mx{i} my{i} mz{i} m{i}``
    (see :data:`LINK_FIELDS`), then ``base_x base_y base_z``.

    Raises
    ------
    ValueError : a pattern that matches nothing, bounds that are not finite ``lower < upper``, a mass
        bound or pinned mass <= 0, an unknown inertia model.
    """

    def __init__(self, template: DHRobot, free: Mapping[str, tuple[float, float]] | None = None, *,
                 pin: Mapping[str, float] | Iterable[str] = (), inertia: str = "rod",
                 name: str | None = None) -> None:
        if not isinstance(template, DHRobot):
            raise ValueError(f"template must be a mjmanip.DHRobot, got {type(template).__name__}")
        self.template = template
        self.inertia = choice(inertia, "inertia", INERTIA_MODELS)
        self.name = name or f"{template.name}_design"
        DHRobot([Link()], name=self.name)  # validates the name with DHRobot's own rule
        n = template.n
        self.n = n
        self.kinds = template.kinds
        self.all_names: tuple[str, ...] = tuple(f"{f}{i + 1}" for i in range(n) for f in LINK_FIELDS) + BASE_FIELDS
        self._index = {nm: k for k, nm in enumerate(self.all_names)}
        values = self._values_of(template)
        lower = np.full(len(values), np.nan)
        upper = np.full(len(values), np.nan)
        is_free = np.zeros(len(values), bool)
        for pattern, bnd in dict(free or {}).items():
            hits = self._match("free", pattern)
            try:
                lo, hi = (float(b) for b in bnd)
            except (TypeError, ValueError):
                raise ValueError(f"free[{pattern!r}] must be a (lower, upper) pair of numbers, got {bnd!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"free[{pattern!r}] must be finite bounds with lower < upper, got ({lo}, {hi})")
            for k in hits:
                if self._field(k) == "m" and lo <= 0:
                    raise ValueError(f"free[{pattern!r}]: the mass {self.all_names[k]} needs a lower bound > 0 kg "
                                     f"(MuJoCo needs mass on every moving link), got {lo}")
                lower[k], upper[k], is_free[k] = lo, hi, True
        pins = pin.items() if isinstance(pin, Mapping) else ((p, None) for p in pin)
        for pattern, val in pins:
            if not isinstance(pattern, str):
                raise ValueError(f"pin must hold parameter names or patterns, got {pattern!r}")
            for k in self._match("pin", pattern):
                if val is not None:
                    v = float(val)
                    if not math.isfinite(v):
                        raise ValueError(f"pin[{pattern!r}] must be finite, got {val!r}")
                    values[k] = v
                is_free[k] = False
                lower[k] = upper[k] = np.nan
        for k in range(len(values)):
            if self._field(k) == "m" and not is_free[k] and values[k] <= 0:
                raise ValueError(f"{self.all_names[k]} is pinned at {values[k]} kg; a moving link needs mass > 0 "
                                 "(give the template a mass or free/pin the parameter at a positive value)")
        self._values = values
        self._values.setflags(write=False)
        self._free = is_free
        self._lower, self._upper = lower, upper
        self._template_inertia = np.array([l.inertia for l in template.links])
        self._template_mass = np.array([l.mass for l in template.links])
        self._revolute = np.array([l.is_revolute for l in template.links])

    # -- description ------------------------------------------------------------------------------
    def _field(self, k: int) -> str:
        return LINK_FIELDS[k % len(LINK_FIELDS)] if k < len(LINK_FIELDS) * self.n else self.all_names[k]

    def _match(self, what: str, pattern: str) -> list[int]:
        hits = [self._index[nm] for nm in fnmatch.filter(self.all_names, pattern)]
        if not hits:
            raise ValueError(f"{what}: pattern {pattern!r} matches no parameter; parameters are "
                             f"{', '.join(self.all_names)}")
        return hits

    @staticmethod
    def _link_values(link: Link) -> list[float]:
        theta, d = (link.offset, link.d) if link.is_revolute else (link.theta, link.offset)
        return [theta, d, link.a, link.alpha, *link.com, link.mass]

    def _values_of(self, robot: DHRobot) -> np.ndarray:
        vals = [v for l in robot.links for v in self._link_values(l)]
        return np.array(vals + list(robot.base[:3, 3]), dtype=float)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the free parameters, in decision-vector order."""
        return tuple(nm for nm, f in zip(self.all_names, self._free) if f)

    @property
    def dim(self) -> int:
        return int(self._free.sum())

    @property
    def bounds(self) -> np.ndarray:
        """(dim, 2) bounds of the decision vector."""
        return np.stack([self._lower[self._free], self._upper[self._free]], axis=1)

    @property
    def parameters(self) -> tuple[DesignParameter, ...]:
        """Every parameter, free and pinned."""
        out = []
        for k, nm in enumerate(self.all_names):
            f = self._field(k)
            link = k // len(LINK_FIELDS) if k < len(LINK_FIELDS) * self.n else None
            out.append(DesignParameter(nm, link, f, float(self._values[k]), float(self._lower[k]),
                                       float(self._upper[k]), bool(self._free[k]), _UNITS.get(f, "m")))
        return tuple(out)

    def describe(self) -> str:
        """A markdown table of the parameters (value, bounds, free/pinned)."""
        lines = ["| parameter | template value | bounds | |", "|---|---|---|---|"]
        for p in self.parameters:
            b = f"[{p.lower:.4g}, {p.upper:.4g}] {p.unit}" if p.free else "—"
            lines.append(f"| {p.name} | {p.value:.4g} {p.unit} | {b} | {'free' if p.free else 'pinned'} |")
        return "\n".join(lines)

    # -- vectors ------------------------------------------------------------------------------------
    def check(self, x, name: str = "x") -> np.ndarray:
        """Validate decision vector(s): shape (dim,) or (k, dim), finite, inside the bounds."""
        try:
            X = np.array(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric ({self.dim},) or (k, {self.dim}) array, got {x!r}") from None
        if X.ndim not in (1, 2) or X.shape[-1] != self.dim:
            raise ValueError(f"{name} must have shape ({self.dim},) or (k, {self.dim}) — one value per free "
                             f"parameter ({', '.join(self.names) or 'none'}) — got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name} must be finite (no NaN or inf)")
        b = self.bounds
        bad = (X < b[:, 0]) | (X > b[:, 1])
        if np.any(bad):
            j = int(np.flatnonzero(bad.reshape(-1, self.dim).any(axis=0))[0])
            v = X.reshape(-1, self.dim)[:, j]
            raise ValueError(f"{name}: parameter {self.names[j]} = {v[bad.reshape(-1, self.dim)[:, j]][0]:.6g} is "
                             f"outside its bounds [{b[j, 0]:.6g}, {b[j, 1]:.6g}]")
        return X

    def full(self, X) -> np.ndarray:
        """All parameters (k, n_all) (or (n_all,)) with the free ones taken from ``X``."""
        X = np.asarray(X, dtype=float)
        single = X.ndim == 1
        X2 = np.atleast_2d(X)
        F = np.broadcast_to(self._values, (len(X2), len(self._values))).copy()
        F[:, self._free] = X2
        return F[0] if single else F

    def encode(self, robot: DHRobot, *, clip: bool = False, strict: bool = True) -> np.ndarray:
        """Decision vector of ``robot``.

        ``robot`` must have the template's structure (joint types, flips, base rotation, tool).
        With ``strict`` a pinned parameter that differs from the robot's value raises (encoding
        would lose it). Values outside the bounds raise, or are clipped with ``clip=True``.
        """
        if not isinstance(robot, DHRobot):
            raise ValueError(f"robot must be a mjmanip.DHRobot, got {type(robot).__name__}")
        if robot.kinds != self.kinds or [l.flip for l in robot.links] != [l.flip for l in self.template.links]:
            raise ValueError(f"robot: joint structure {robot.kinds} (flips {[l.flip for l in robot.links]}) differs "
                             f"from the design space's {self.kinds} (flips {[l.flip for l in self.template.links]})")
        if not np.allclose(robot.base[:3, :3], self.template.base[:3, :3], atol=1e-12):
            raise ValueError("robot: base rotation differs from the template's (only the base position is designable)")
        if not np.allclose(robot.tool, self.template.tool, atol=1e-12):
            raise ValueError("robot: tool transform differs from the template's (it is not a design parameter)")
        vals = self._values_of(robot)
        if strict:
            diff = ~self._free & ~np.isclose(vals, self._values, rtol=1e-12, atol=1e-12)
            if diff.any():
                k = int(np.flatnonzero(diff)[0])
                raise ValueError(f"robot: {self.all_names[k]} = {vals[k]:.6g} differs from its pinned value "
                                 f"{self._values[k]:.6g} (pass strict=False to ignore pinned parameters)")
        x = vals[self._free]
        if clip:
            return np.clip(x, self.bounds[:, 0], self.bounds[:, 1])
        return self.check(x, "robot")

    def clipped(self, robot: DHRobot) -> dict[str, tuple[float, float]]:
        """Free parameters of ``robot`` outside the bounds: ``{name: (value, clipped value)}``."""
        x = self._values_of(robot)[self._free]
        c = np.clip(x, self.bounds[:, 0], self.bounds[:, 1])
        return {nm: (float(a), float(b)) for nm, a, b in zip(self.names, x, c) if a != b}

    def link_inertia(self, F: np.ndarray) -> np.ndarray:
        """Inertia about the COM in frame i, (k, n, 3, 3), of full parameter rows F (k, n_all)."""
        F = np.atleast_2d(F)
        L = F[:, : len(LINK_FIELDS) * self.n].reshape(len(F), self.n, len(LINK_FIELDS))
        mass = L[..., 7]
        if self.inertia == "scaled":
            return self._template_inertia[None] * (mass / self._template_mass)[..., None, None]
        X = link_transforms(L[..., 0], L[..., 1], L[..., 2], L[..., 3])
        t = X[..., :3, 3]
        if self.inertia == "point":  # the rule of mjmanip.model.robots._thesis_link
            r = np.maximum(0.01 * np.linalg.norm(t, axis=-1), 0.005)
            return np.eye(3) * (0.4 * mass * r * r)[..., None, None]
        # rod: mjmanip.model.dh.rod_inertia(m, p0, 0) with p0 = origin of frame i-1 in frame i = -Rᵀt
        axis = np.einsum("...ji,...j->...i", X[..., :3, :3], t)
        length = np.linalg.norm(axis, axis=-1)
        r = np.maximum(length / 20.0, 0.005)
        u = axis / np.where(length > 1e-9, length, 1.0)[..., None]
        i_ax = 0.5 * mass * r * r
        i_tr = mass * (3 * r * r + length * length) / 12.0
        rod = i_tr[..., None, None] * np.eye(3) + (i_ax - i_tr)[..., None, None] * (u[..., :, None] * u[..., None, :])
        sphere = np.eye(3) * (0.4 * mass * 0.05 ** 2)[..., None, None]
        return np.where((length < 1e-9)[..., None, None], sphere, rod)

    def robot(self, F: np.ndarray, name: str | None = None) -> DHRobot:
        """The :class:`DHRobot` of one full parameter row (n_all,)."""
        F = np.asarray(F, dtype=float)
        I = self.link_inertia(F[None])[0]
        links = []
        for i, tl in enumerate(self.template.links):
            th, d, a, al, mx, my, mz, m = F[i * 8:(i + 1) * 8]
            geo = dict(offset=th, d=d) if tl.is_revolute else dict(theta=th, offset=d)
            links.append(tl.with_(a=a, alpha=al, com=(mx, my, mz), mass=m, inertia=I[i], **geo))
        base = np.array(self.template.base)
        base[:3, 3] = F[-3:]
        return self.template.replace(links=links, base=base, name=name or self.name)

    def decode(self, x, name: str | None = None) -> DHRobot:
        """The robot of decision vector ``x`` (dim,)."""
        x = self.check(x)
        if x.ndim != 1:
            raise ValueError(f"x must be one decision vector of shape ({self.dim},), got shape {x.shape}")
        return self.robot(self.full(x), name)

    def table(self, x) -> list[dict[str, Any]]:
        """DH table rows of decision vector ``x`` (the thesis' columns), one dict per link."""
        F = self.full(self.check(x))
        rows = []
        for i, tl in enumerate(self.template.links):
            th, d, a, al, mx, my, mz, m = (float(v) for v in F[i * 8:(i + 1) * 8])
            var = f"{'-' if tl.flip else ''}q{i + 1}"
            rows.append({"joint": i + 1, "type": "R" if tl.is_revolute else "P",
                         "theta": f"{var}{th:+.6g}" if tl.is_revolute else th,
                         "d": d if tl.is_revolute else f"{var}{d:+.6g}",
                         "a": a, "alpha": al, "mx": mx, "my": my, "mz": mz, "m": m})
        return rows

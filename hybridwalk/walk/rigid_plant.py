"""hybridwalk's physical plant: the floating biped on rigid ground with a contact state machine.

Implements :class:`hybridwalk.walk.physical.PhysicalPlant` over the constrained dynamics of
:mod:`hybridwalk.walk.contact`. Each foot is ``flat``, on its ``heel`` or ``toe`` edge, or in the
``air``; the contact set changes only as the physics says. The rule is the rigid contact
complementarity problem, solved by enumerating the contact sets the sole points on the ground
allow (at most 16; :meth:`RigidContactPlant._resolve`): every held foot pushes (F_z >= 0, and a flat
foot's centre of pressure on its sole, i.e. both its heel and toe push) and every sole point on the
ground that is released leaves it (its z'' >= 0 for forces, z' >= 0 after an impulse); the set
with most constraints that meets them is taken. It is solved

* **when the current set's reactions stop holding** at a substep's start (F_z <= 0, or a flat
  foot's centre of pressure leaves its sole): a foot lifts off (``lift_off``), or a flat foot
  turns about the edge its centre of pressure crossed (``rotate_toe``/``rotate_heel``: that edge
  stays held, the foot frame is released);
* **at touchdown**, when a sole point its foot does not hold reaches z <= 0 moving down
  (``touchdown_heel``/``touchdown_toe``, ``touchdown_flat`` for both points; a foot on one edge
  whose other point arrives comes down flat, its angle back at 0): q is projected onto the new
  set's constraints (the touchdown is detected at the end of a substep, up to its speed times the
  substep late), the rigid impact map of :meth:`ContactDynamics.impact` gives the links' rates
  (motors unchanged) with the impulse version of the conditions (a foot whose impulse would pull
  is released), then the force version settles the points left at rest on the ground.

A set that meets the conditions within ``COMPLEMENTARITY_TOLERANCE`` is taken; if none does, the
closest is taken and an ``unresolved_settle``/``unresolved_impact`` violation is logged.

**Friction** is Coulomb's, with stick-slip complementarity at substep boundaries like the contact
changes. A held foot sticks (its tangential row, ankle x or the edge's x, held) while its reaction
is inside the cone, |F_x| <= mu F_z. When a substep starts with |F_x| > mu F_z the foot slides
(``slip_start``): the tangential row is released and the friction force F_x = -mu F_z sign(v)
acts through that row's Jacobian (v: the row's rate, the slip velocity; at the start, v = 0 and
the slide goes the way the sticking force fails, sign(v) = -sign(F_x)); its normal constraints
(z, and the foot angle if flat) stay held (the non-symmetric KKT system of
:mod:`hybridwalk.walk.contact`). A sliding foot keeps its slide when it turns about an edge. When a
substep starts with the slip velocity at 0 or reversed, or reaching 0 within the substep (sign(v),
or of v + h v' with v' the slip acceleration under the slide, against the slide's), the foot sticks
(``stick``) if its sticking reaction there is inside the cone: its x is anchored where it is and the
slip velocity left (at most |v'| h) is removed by the impact map; else it slides the way that
reaction fails. The look-ahead keeps a slide from being held past its stop: a sliding reaction can
be several times the sticking one, and an impact can leave a foot that was at rest sliding at um/s,
which v' ~ 100 m/s^2 stops within microseconds (held for the substep, one reported F_z = 500.7 N on
the COMAN walk, 104.9 N sticking, and reversed to 0.19 m/s). Impacts: the rigid (sticking) map,
unless a foot's impulse would leave the cone (|Lambda_x| > mu Lambda_z): that foot then gets the
sliding impulse Lambda_x = -mu sign(v-) Lambda_z against its tangential velocity before the impact,
and slides on, unless that impulse would reverse the velocity (the foot stops within the impact: the
sticking impulse is kept; :meth:`ContactDynamics.friction_impact`). The sample's ``slipping`` is
"sliding". A sticking or sliding foot has mu F_z - |F_x| >= 0 at every sample where F_z >= 0
(sliding: = 0); a held foot's F_z can only be negative at a contact problem left unresolved (then,
as it slides, mu F_z - |F_x| = -2 mu |F_z|; -0.027 N on the COMAN walk).

The Baumgarte terms (:class:`RigidPlantOptions` ``baumgarte``) pull held sites back to their anchors
(z = 0 at a sole point, the sole height and angle 0 for a flat foot; x where the contact was made
or the foot stuck); the reported reactions include their (small) forces.

Integration: classical Runge-Kutta 4 at a fixed substep with the voltages held and the contact set
fixed within the substep, one CasADi function per contact set and number of substeps (the
sliding feet an input of it; optionally compiled and called through ctypes,
:func:`hybridwalk.walk.jit.native_function`; compiled, every contact set's is built at
construction, :meth:`RigidContactPlant.prepare`, so no walk compiles inside its loop). One call
advances a whole control period optimistically, returning the reactions, the sole points and the
contact checks (pull, landing, friction: :meth:`RigidContactPlant._checks_sx`) at every substep;
the substeps up to the first at which the set or the stick-slip must change are kept, the change
is made, and the rest of the period is advanced from there (a period without a change costs one
call).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import casadi as ca
import numpy as np

from hybridwalk.errors import OptionError
from hybridwalk.model.biped import SIDES, site_index
from hybridwalk.walk.contact import CONTACT_SITES, Baumgarte, ContactDynamics, constraint_rows, tangential_rows
from hybridwalk.walk.jit import BufferedFunction, native_function
from hybridwalk.walk.physical import CONTACT_STATES, PlantSample, sample_by

if TYPE_CHECKING:
    from hybridwalk.derivation.floating import FloatingFunctions

__all__ = ["RigidPlantOptions", "ContactEvent", "RigidContactPlant", "HELD_POINTS"]

#: (m, m/s): a sole point this close to the ground (and, for the forces, this slow) is on it.
GROUND_TOLERANCE = (1e-6, 1e-6)
#: Per unit mass, what counts as no pull and no approach: 1 mm/s for impulses and rates (1 um over
#: a 1 ms substep: below what the plant resolves; without it a stance whose feet cannot both be flat
#: rocks between them at every substep), 1 mm/s^2 for forces and accelerations
#: (:meth:`RigidContactPlant._complementarity_miss`).
COMPLEMENTARITY_TOLERANCE = {"impact": 1e-3, "settle": 1e-3}
#: The sole points a contact state keeps on the ground.
HELD_POINTS = {"flat": frozenset({"heel", "toe"}), "heel": frozenset({"heel"}), "toe": frozenset({"toe"}),
               "air": frozenset()}


@dataclass(frozen=True)
class RigidPlantOptions:
    """substep (s): RK4 step; mu: Coulomb friction coefficient (module docstring); baumgarte: the
    constraint stabilisation (1/s); touch_tolerance (m): at reset, a sole point this close to the
    ground touches it; compiled: compile each contact set's step to machine code (called through
    ctypes)."""

    substep: float = 0.001
    mu: float = 0.8
    baumgarte: Baumgarte = field(default_factory=lambda: Baumgarte(alpha=40.0, beta=40.0))
    touch_tolerance: float = 1e-4
    compiled: bool = False

    def __post_init__(self):
        for name in ("substep", "mu", "touch_tolerance"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionError(f"RigidPlantOptions.{name} must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class ContactEvent:
    """At time t, a change of a foot's contact or a broken condition (``event``); foot "left",
    "right", or "both" for the contact problem as a whole."""

    t: float
    foot: str
    event: str


class RigidContactPlant:
    """The floating biped on rigid ground (module docstring); a :class:`PhysicalPlant`.

    ``events`` logs the contact changes (lift_off, rotate_*, touchdown_*) and the stick-slip
    changes (slip_start, stick), ``violations`` every unresolved contact problem (module
    docstring)."""

    def __init__(self, functions: "FloatingFunctions", options: RigidPlantOptions = RigidPlantOptions()):
        self.options = options
        self.biped = functions.biped
        self.dynamics = ContactDynamics(functions, options.baumgarte)
        self._n, self._m = self.biped.n_q, len(self.biped.joints)
        self._periods: dict[tuple[tuple[str, str], int], Callable] = {}
        self._impulse_checks: dict[tuple[str, str], BufferedFunction] = {}
        self._sole_rows = [site_index(side, f"{p}_{a}") for side in SIDES for p in ("heel", "toe") for a in "xz"]
        self._sole_z = [site_index(side, f"{p}_z") for side in SIDES for p in ("heel", "toe")]
        # a first state with the base lifted clear of the ground (every body's offset summed): no
        # contact to resolve before the caller's reset (at q = 0 the straight legs would stand
        # below the ground in a singular posture)
        # the state and the voltages, only ever changed in place: the periods share them
        self.x, self._u = np.zeros(2 * (self._n + self._m)), np.zeros(self._m)
        q = np.zeros(self._n)
        q[1] = self.biped.foot.sole_height + sum(abs(b.origin[0]) + abs(b.origin[1]) for b in self.biped.bodies) + 1.0
        self.reset(q, np.zeros(self._n), np.zeros(self._m), np.zeros(self._m))
        if options.compiled:
            self.prepare()

    @property
    def q(self) -> np.ndarray:
        return self.x[:self._n]

    @property
    def dq(self) -> np.ndarray:
        return self.x[self._n + self._m:2 * self._n + self._m]

    # ---------------------------------------------------------------- the integrator
    def _period(self, contacts: tuple[str, str], k: int) -> Callable[..., list[np.ndarray]]:
        """``f(x, u, s_star, slide) -> [X, feet, soles, xdot, checks]`` (arrays): k RK4 substeps
        with the set (and which feet slide, ``slide`` as in :meth:`ContactDynamics.xdot_sx`) held;
        X (30 x k) the states after each, feet (6 x k+1), soles (heel x, z, toe x, z per foot, then
        the heels' and toes' z'; 12 x k+1), x' (30 x k+1) and the checks (6 x k+1: the
        :meth:`_checks_sx`) at the start state and after each: views of the function's buffers,
        valid until its next call. Its x and u buffers are the plant's own (shared: no copy)."""
        if (contacts, k) not in self._periods:
            f = self.dynamics.function(contacts)
            x0, u, s_star = ca.SX.sym("x", self.x.size), ca.SX.sym("u", self._m), ca.SX.sym("s_star", 14)
            slide = ca.SX.sym("slide", len(SIDES))
            h = self.options.substep
            tangents = [site_index(side, CONTACT_SITES[state][0]) for side, state in zip(SIDES, contacts)
                        if state != "air"]
            x, states, feet, soles, rates, checks = x0, [], [], [], [], []
            for j in range(k + 1):
                k1, _, r = f(x, u, s_star, slide)
                feet.append(r)
                rates.append(k1)
                site, rate, acc = self.dynamics.site_rates_sx(x, k1[self._n + self._m:2 * self._n + self._m],
                                                              self._sole_z + tangents)
                soles.append(ca.vertcat(site[self._sole_rows], rate[:len(self._sole_z)]))
                v = rate[len(self._sole_z):]  # the slip velocities, and one substep on (Euler): v + h v'
                checks.append(self._checks_sx(contacts, r, soles[-1], slide, v, v + h * acc[len(self._sole_z):]))
                if j == k:
                    break
                k2 = f(x + h / 2 * k1, u, s_star, slide)[0]
                k3 = f(x + h / 2 * k2, u, s_star, slide)[0]
                k4 = f(x + h * k3, u, s_star, slide)[0]
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                states.append(x)
            fun = ca.Function(f"rigid_period_{'_'.join(contacts)}_{k}", [x0, u, s_star, slide],
                              [ca.horzcat(*states), ca.horzcat(*feet), ca.horzcat(*soles), ca.horzcat(*rates),
                               ca.horzcat(*checks)], ["x", "u", "s_star", "slide"],
                              ["X", "feet", "soles", "xdot", "checks"])
            period = native_function(fun) if self.options.compiled else BufferedFunction(fun)
            period.share(0, self.x)
            period.share(1, self._u)
            self._periods[contacts, k] = period.call_views
        return self._periods[contacts, k]

    def _checks_sx(self, contacts: tuple[str, str], feet: ca.SX, soles: ca.SX, slide: ca.SX, slip: ca.SX,
                   ahead: ca.SX) -> ca.SX:
        """At one state of a period (its ``feet`` and ``soles`` columns, ``slip``: the held feet's
        tangential rates, ``ahead``: the same one substep on, v + h v'): (pull, landed, friction left,
        friction right, slip velocity left, right).
        pull: the pull at the held sole points per unit mass (a flat foot's F_z split between its
        heel and toe by its centre of pressure, an edge's F_z); landed: 1 if a sole point its foot
        does not hold is on the ground (z <= 0) moving down (z' < 0); friction: 1 if a sticking
        foot's |F_x| > mu F_z (it starts to slide) or a sliding foot's slip velocity v has reached
        0 or reaches it within the substep (sign(v) or sign(v + h v') != its slide's: it may
        stick); slip velocity: v of a held foot (ankle x' of a
        flat one, the edge's x'), 0 in the air."""
        pull, landed, friction, velocity, at = ca.SX(0.0), ca.SX(0.0), [], [], 0
        for i, state in enumerate(contacts):
            Fx, Fz, cop = feet[3 * i], feet[3 * i + 1], feet[3 * i + 2]
            if state == "flat":
                heel, toe = soles[4 * i], soles[4 * i + 2]
                share = ca.if_else(ca.fabs(cop) < ca.inf, (cop - heel) / (toe - heel), 0.5)
                pull = pull + (ca.fmax(0.0, -Fz * share) + ca.fmax(0.0, -Fz * (1.0 - share)))
            elif state != "air":
                pull = pull + ca.fmax(0.0, -Fz)
            for j, p in enumerate(("heel", "toe")):
                if p not in HELD_POINTS[state]:
                    down = ca.logic_and(soles[4 * i + 2 * j + 1] <= 0.0, soles[8 + 2 * i + j] < 0.0)
                    landed = ca.logic_or(landed, down)
            if state == "air":
                friction.append(ca.SX(0.0))
                velocity.append(ca.SX(0.0))
                continue
            stops = ca.fmin(slide[i] * slip[at], slide[i] * ahead[at]) <= 0.0
            friction.append(ca.if_else(slide[i] != 0, stops, ca.fabs(Fx) > self.options.mu * Fz))
            velocity.append(slip[at])
            at += 1
        return ca.vertcat(pull / self.biped.mass, landed, *friction, *velocity)

    def prepare(self, k: int = 1) -> None:
        """Build (and compile) the period of every contact set for k substeps now, not when a set
        first occurs (:meth:`step` needs k = its dt / the substep; k = 1 is the contact problem's),
        and the impacts' checks."""
        for contacts in itertools.product(CONTACT_STATES, repeat=len(SIDES)):
            self._period(contacts, k)
            self._impulse_check(contacts)
            self.dynamics.feet_function(contacts)

    # ---------------------------------------------------------------- the contact state machine
    def _resolve(self, kind: str) -> bool:
        """The contact set that solves the contact complementarity problem at this instant, by
        enumeration (``kind`` "settle": forces and accelerations; "impact": impulses and post-impact
        rates): every held foot pushes (F_z >= 0, a flat foot's cop on its sole) and every released
        point on the ground leaves it (z'' >= 0, resp. z' >= 0). On the ground: the held points and
        those within ``GROUND_TOLERANCE`` of it (at rest on it, for "settle"). Applies the first
        that does, most constraints first (an impact also projects q onto its constraints, then
        maps the rates); False if none does (an impact then applies the set with most constraints,
        a reported violation)."""
        n, m = self._n, self._m
        s = self.dynamics.sites(self.q)
        _, J, b = self.dynamics.site_values(self.q, self.dq)
        M = self.dynamics.mass_matrix(self.q) if kind == "impact" else None
        v = J @ self.dq
        z_tol, v_tol = GROUND_TOLERANCE
        on_ground = [HELD_POINTS[state] | {p for p in ("heel", "toe") if s[site_index(side, f"{p}_z")] <= z_tol
                                           and (kind == "impact" or abs(v[site_index(side, f"{p}_z")]) <= v_tol)}
                     for side, state in zip(SIDES, self.contacts)]
        v_held = max((abs(v[site_index(side, f"{p}_z")]) for side, state in zip(SIDES, self.contacts)
                      for p in HELD_POINTS[state]), default=0.0)
        # what the held points' stabilisation velocities alone cause counts as 0
        tol = COMPLEMENTARITY_TOLERANCE[kind] + (v_held if kind == "impact" else 0.0)
        best = None  # the contact sets the points on the ground allow, most constraints first
        for cand in itertools.product(*(["flat", "heel", "toe", "air"] if points == {"heel", "toe"}
                                        else sorted(points) + ["air"] for points in on_ground)):
            # a foot on the ground keeps its slide (its tangential velocity does not change when it
            # turns about an edge); the impacts decide theirs
            slide = np.where(np.array(cand) == "air", 0.0, self._slide)
            if kind == "settle":
                _, _, _, xdot, checks = self._period(cand, 1)(self.x, self._u, self._anchors_for(cand, s), slide)
                pull, rates = float(checks[0, 0]), J @ xdot[n + m:2 * n + m, 0] + b
            else:
                dq_plus, lam, slide = self.dynamics.friction_impact(cand, self.q, self.dq, self.options.mu, M, J)
                pull, rates = self._impulse_pull(cand, lam, s), J @ dq_plus
            miss = self._complementarity_miss(cand, on_ground, pull, rates)
            if best is None or miss < best[0] - 1e-15:
                best = (miss, cand, slide)
            if miss <= tol:
                break
        miss, cand, slide = best
        if miss > tol:
            self.violations.append(ContactEvent(self.t, "both", f"unresolved_{kind}"))
        self._apply(cand, kind, s, slide)
        return miss <= tol

    def _complementarity_miss(self, contacts, on_ground, pull: float, rates: np.ndarray) -> float:
        """How far a candidate set is from the complementarity conditions, per unit mass (m/s for
        impulses and rates, m/s^2 for forces and accelerations): the pull of its held points
        (:meth:`_checks_sx`) and the approach of each released point on the ground."""
        miss = pull
        for i, (side, state) in enumerate(zip(SIDES, contacts)):
            for p in on_ground[i] - HELD_POINTS[state]:
                miss += max(0.0, -rates[site_index(side, f"{p}_z")])
        return miss

    def _impulse_pull(self, contacts: tuple[str, str], lam: np.ndarray, s: np.ndarray) -> float:
        """The pull (:meth:`_checks_sx`) of an impact's impulses lam at the sites s."""
        soles = np.concatenate([s[self._sole_rows], np.zeros(4)])
        return float(self._impulse_check(contacts)(self.dynamics.feet(contacts, self.q, lam), soles, np.zeros(2),
                                                   np.zeros(len(tangential_rows(contacts))))[0][0, 0])

    def _impulse_check(self, contacts: tuple[str, str]) -> BufferedFunction:
        """``(feet, soles, slide, slip) -> pull`` of :meth:`_checks_sx` (built once)."""
        if contacts not in self._impulse_checks:
            feet, soles, slide = ca.SX.sym("feet", 6), ca.SX.sym("soles", 12), ca.SX.sym("slide", len(SIDES))
            slip = ca.SX.sym("slip", len(tangential_rows(contacts)))
            self._impulse_checks[contacts] = BufferedFunction(ca.Function(
                f"rigid_checks_{'_'.join(contacts)}", [feet, soles, slide, slip],
                [self._checks_sx(contacts, feet, soles, slide, slip, slip)[0]]))
        return self._impulse_checks[contacts]

    def _project(self) -> None:
        """Move q (not theta) onto the held sites' anchors, in the metric of M (Newton steps
        dq = -M^-1 J^T (J M^-1 J^T)^-1 (s - s*)): the sinking of a touchdown detected a substep late."""
        rows = list(constraint_rows(self.contacts))
        for i, t in reversed(tangential_rows(self.contacts)):
            if self._slide[i]:  # a sliding foot's x is free
                del rows[t]
        if not rows:
            return
        for _ in range(3):
            r = self.dynamics.sites(self.q)[rows] - self._anchor[rows]
            if np.abs(r).max() < 1e-12:
                return
            M = self.dynamics.mass_matrix(self.q)
            Jc = self.dynamics.site_values(self.q, self.dq)[1][rows]
            MiJt = np.linalg.solve(M, Jc.T)
            self.x[:self._n] -= MiJt @ np.linalg.solve(Jc @ MiJt, r)

    def _anchors_for(self, contacts: tuple[str, str], s: np.ndarray) -> np.ndarray:
        """The anchors of a contact set: kept for sites already held, else the current x and the ground."""
        anchor = self._anchor.copy()
        ground = {"ankle_z": self.biped.foot.sole_height, "foot_angle": 0.0, "heel_z": 0.0, "toe_z": 0.0}
        for side, old, new in zip(SIDES, self.contacts, contacts):
            for site in set(CONTACT_SITES[new]) - set(CONTACT_SITES[old]):
                k = site_index(side, site)
                anchor[k] = ground.get(site, s[k])
        return anchor

    def _apply(self, contacts: tuple[str, str], kind: str, s: np.ndarray, slide: np.ndarray) -> None:
        """Make ``contacts`` the set with these feet sliding (anchors, events); an impact projects q
        and maps the rates."""
        self._anchor = self._anchors_for(contacts, s)
        self._slide = slide
        for side, old, new in zip(SIDES, self.contacts, contacts):
            if new != old:
                event = "lift_off" if new == "air" else f"rotate_{new}" if old == "flat" else f"touchdown_{new}"
                self.events.append(ContactEvent(self.t, side, event))
        self.contacts = contacts
        if kind == "impact":
            self._project()
            n0 = self._n + self._m
            self.x[n0:n0 + self._n] = self.dynamics.impact(contacts, self.q, self.dq, slide=self._slide)[0]
        self._feet = None

    def _settle(self) -> bool:
        """Make the contact set and the stick-slip hold at this instant (module docstring): while
        a held point pulls, :meth:`_resolve` ("settle", not again once it failed); while a foot's
        friction check is set, :meth:`_stick_slip` (one foot at a time); at most 6 rounds. False
        if a contact problem was left unresolved. The next substep's friction checks at this
        instant are skipped."""
        resolved, n = True, len(SIDES)
        for _ in range(6):
            _, feet, _, _, checks = self._period(self.contacts, 1)(self.x, self._u, self._anchor, self._slide)
            c = checks[:, 0].tolist()
            if resolved and c[0] > COMPLEMENTARITY_TOLERANCE["settle"]:
                resolved = self._resolve("settle")  # if not, the stick-slip of the set it took
                continue
            i = next((i for i in range(n) if c[2 + i]), None)
            if i is None or not self._stick_slip(i, float(feet[3 * i, 0]), c[2 + n + i]):
                break
        self._feet = None
        self._friction_fresh = True
        return resolved

    def _stick_slip(self, i: int, F_x: float, v: float) -> bool:
        """The stick-slip change of foot i whose friction check is set (F_x: its reaction, v: its
        slip velocity): a sticking foot (|F_x| > mu F_z) slides against its sticking force (slide =
        -mu sign(F_x), ``slip_start``); a sliding foot whose slip velocity reached 0 or reaches it
        within the substep sticks if its sticking reaction is inside the cone (``stick``: its x
        anchored where it is, the slip velocity left removed by the impact map), else slides the
        way that reaction fails (``slip_start`` if that is the other way). False if nothing changed."""
        mu, side = self.options.mu, SIDES[i]
        site = site_index(side, CONTACT_SITES[self.contacts[i]][0])
        if self._slide[i]:
            trial, anchor = self._slide.copy(), self._anchor.copy()
            trial[i], anchor[site] = 0.0, self.dynamics.sites(self.q)[site]
            stuck = self._period(self.contacts, 1)(self.x, self._u, anchor, trial)[1][:, 0]
            F_x = float(stuck[3 * i])
            if abs(F_x) <= mu * stuck[3 * i + 1]:
                self._slide, self._anchor = trial, anchor
                n0 = self._n + self._m
                self.x[n0:n0 + self._n] = self.dynamics.impact(self.contacts, self.q, self.dq, slide=trial)[0]
                self.events.append(ContactEvent(self.t, side, "stick"))
                return True
        slide = self._slide.copy()
        slide[i] = -mu * (math.copysign(1.0, F_x) if F_x != 0.0 else math.copysign(1.0, -v))
        if slide[i] == self._slide[i]:  # at v = 0 still pushed the way it slides: it goes on
            return False
        self._slide = slide
        self.events.append(ContactEvent(self.t, side, "slip_start"))
        return True

    # ---------------------------------------------------------------- PhysicalPlant
    def reset(self, q: np.ndarray, dq: np.ndarray, theta: np.ndarray, dtheta: np.ndarray, t: float = 0.0) -> None:
        """Start here; sole points within ``touch_tolerance`` of the ground touch it (logged as
        touchdowns at t), q is projected onto them and the rates made consistent by the impact map
        (identity if they are)."""
        self.x[:] = np.concatenate([q, theta, dq, dtheta])
        self.t = float(t)
        self.events: list[ContactEvent] = []
        self.violations: list[ContactEvent] = []
        self._slide = np.zeros(len(SIDES))  # per foot: 0 sticking (or in the air), mu sign(v) sliding
        self._friction_fresh = False  # stick-slip settled at this instant (_settle)
        self._u[:] = 0.0
        self._anchor = np.zeros(14)
        self._feet: list[float] | None = None
        self._pull_now, self._friction_now = 0.0, False
        s = self.dynamics.sites(self.q)
        start = []
        for side in SIDES:
            down = {p for p in ("heel", "toe") if s[site_index(side, f"{p}_z")] <= self.options.touch_tolerance}
            start.append("flat" if len(down) == 2 else (down.pop() if down else "air"))
        self.contacts = ("air", "air")
        self._apply(tuple(start), "settle", s, self._slide)  # type: ignore[arg-type]
        if any(c != "air" for c in self.contacts):
            self._resolve("impact")
            self._resolve("settle")
            self._settle()

    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance dt (rounded to a whole number of substeps, at least one) with the voltages u held."""
        self._u[:] = u
        h, tol = self.options.substep, COMPLEMENTARITY_TOLERANCE["settle"]
        left, force = max(1, int(round(dt / h))), False
        while left > 0:
            X, feet, soles, _, checks = self._period(self.contacts, left)(self.x, self._u, self._anchor, self._slide)
            pull, landed, friction_left, friction_right = checks.tolist()[:4]
            done, event = left, None
            for j in range(left):
                if not (force and j == 0) and pull[j] > tol:
                    done, event = j, "settle"
                    break
                if (friction_left[j] or friction_right[j]) and not (j == 0 and self._friction_fresh):
                    done, event = j, "friction"
                    break
                self._friction_fresh = False
                self.t += h
                if landed[j + 1]:
                    done, event = j + 1, "impact"
                    break
            if done:
                self.x[:] = X[:, done - 1]
                self._feet = feet[:, done].tolist() if event is None else None
                self._pull_now, self._friction_now = pull[done], bool(friction_left[done] or friction_right[done])
            left -= done
            if event == "impact":  # the impulses, then the forces of the points left at rest on the ground
                self._resolve("impact")
                self._resolve("settle")
            # no consistent set: integrate one substep with this one
            force = event is not None and not self._settle()
        if self._feet is not None and (self._pull_now > tol or self._friction_now):
            self._settle()  # the next substep's checks, at the same instant: samples see the settled set

    def _feet_now(self) -> list[float]:
        """(F_x, F_z, cop) per foot of the current set at this instant (0, 0, nan in the air:
        :meth:`ContactDynamics.xdot_sx`)."""
        if self._feet is None:
            self._feet = self._period(self.contacts, 1)(self.x, self._u, self._anchor, self._slide)[1][:, 0].tolist()
        return self._feet

    def sample(self) -> PlantSample:
        """The state and the reactions of the current contact set (they do not depend on u), as
        :meth:`sample_into` writes them."""
        return sample_by(self.sample_into, self.biped)

    def sample_into(self, state: np.ndarray, feet: np.ndarray) -> float:
        """:meth:`sample` in place: the state [q; theta; q'; theta'] into ``state``, each foot's
        (F_x, F_z, cop, index of its state in CONTACT_STATES, slipping 0/1) into a row of ``feet``
        (2 x 5); returns t."""
        f = self._feet_now()
        state[:] = self.x
        for i, contact in enumerate(self.contacts):
            feet[i] = (f[3 * i], f[3 * i + 1], f[3 * i + 2], CONTACT_STATES.index(contact), float(self._slide[i] != 0.0))
        return self.t
